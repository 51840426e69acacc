/*
 * The callgrind client requests of the benchmark harnesses (benchmarks/daqp_c/harness.c,
 * benchmarks/explicit_c/harness.c): CALLGRIND_ZERO_STATS and CALLGRIND_DUMP_STATS from valgrind's
 * header where it is installed, else no-ops (the harness then runs natively only);
 * HARNESS_REQUIRE_CALLGRIND makes a missing header an error.
 */
#ifndef CALLGRIND_BRACKET_H
#define CALLGRIND_BRACKET_H

#if defined(__has_include)
#if __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#endif
#endif
#ifndef CALLGRIND_ZERO_STATS
#ifdef HARNESS_REQUIRE_CALLGRIND
#error "<valgrind/callgrind.h> not found (install valgrind's headers, e.g. the valgrind package)"
#endif
#define CALLGRIND_ZERO_STATS
#define CALLGRIND_DUMP_STATS
#endif

#endif /* CALLGRIND_BRACKET_H */
