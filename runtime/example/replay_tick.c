/*
 * Replays a recorded measurement sequence through the C controller tick and prints every command.
 *
 *   uqh-empc export-c --tables tables/seed --out build/tables
 *   cc -std=c99 -O2 -ffp-contract=off -Iruntime -Ibuild/tables -o replay_tick runtime/example/replay_tick.c \
 *      runtime/uqh_empc.c runtime/uqh_empc_tick.c build/tables/uqh_empc_*.c -lm
 *   ./replay_tick [--attitude-only] < measurements.txt > commands.txt
 *
 * Input (uqh_empc.sim.replay.write_replay): one record per line,
 *   r phi theta psi z                                                  set-points
 *   m phi theta psi phi_dot theta_dot psi_dot z_accel sonar has_sonar  one tick
 * with the reals as C99 hexadecimal (or decimal) literals. Output: one line per tick,
 *   status mode_att mode_alt region_att region_alt U1 U2 U3 U4
 * the inputs as hexadecimal literals of the double value (exact). Exit status 0, 2 on bad input,
 * 3 if the tick data are refused.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "uqh_empc_tick.h"
#include "uqh_empc_tick_data.h"

static int read_reals(char *line, double *out, int n)
{
    char *p = line;
    int i;
    for (i = 0; i < n; ++i) {
        char *end;
        out[i] = strtod(p, &end);
        if (end == p) {
            return 0;
        }
        p = end;
    }
    return 1;
}

int main(int argc, char **argv)
{
    static uqh_empc_tick_state state; /* static: no large frame on a small stack */
    uqh_empc_command cmd;
    char line[1024];
    const int altitude = !(argc > 1 && strcmp(argv[1], "--attitude-only") == 0);
    if (uqh_empc_controller_init(&state, &uqh_empc_tick, altitude) != UQH_EMPC_STATUS_OK) {
        fprintf(stderr, "replay_tick: the tick data were refused\n");
        return 3;
    }
    while (fgets(line, sizeof line, stdin) != NULL) {
        double v[9];
        if (line[0] == 'r') {
            if (!read_reals(line + 1, v, 4) ||
                uqh_empc_set_reference(&state, (uqh_empc_real)v[0], (uqh_empc_real)v[1], (uqh_empc_real)v[2],
                                       (uqh_empc_real)v[3]) != UQH_EMPC_STATUS_OK) {
                fprintf(stderr, "replay_tick: bad set-point line: %s", line);
                return 2;
            }
        } else if (line[0] == 'm') {
            uqh_empc_measurement m;
            int status;
            if (!read_reals(line + 1, v, 9)) {
                fprintf(stderr, "replay_tick: bad measurement line: %s", line);
                return 2;
            }
            m.phi = (uqh_empc_real)v[0];
            m.theta = (uqh_empc_real)v[1];
            m.psi = (uqh_empc_real)v[2];
            m.phi_dot = (uqh_empc_real)v[3];
            m.theta_dot = (uqh_empc_real)v[4];
            m.psi_dot = (uqh_empc_real)v[5];
            m.z_accel = (uqh_empc_real)v[6];
            m.sonar = (uqh_empc_real)v[7];
            m.has_sonar = v[8] != 0.0;
            status = uqh_empc_controller_step(&state, &m, &cmd);
            printf("%d %d %d %lld %lld %a %a %a %a\n", status, (int)cmd.mode_att, (int)cmd.mode_alt,
                   (long long)cmd.region_att, (long long)cmd.region_alt, (double)cmd.u[0], (double)cmd.u[1],
                   (double)cmd.u[2], (double)cmd.u[3]);
        } else if (line[0] != '#' && line[0] != '\n') {
            fprintf(stderr, "replay_tick: unknown record: %s", line);
            return 2;
        }
    }
    return 0;
}
