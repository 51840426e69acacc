"""ctypes mirrors of the C controller tick's structs (``runtime/uqh_empc_tick.h``, double build).

The native library (:mod:`uqh_empc.runtime.native`) is compiled with :data:`SHIM`, which reports
every field offset and size of the four structs, so that :func:`check` compares the mirrors with
the compiler's layout instead of trusting them. Stdlib ``ctypes`` only.
"""

from __future__ import annotations

import ctypes

from uqh_empc import limits

__all__ = ["Switching", "TickData", "TickState", "Measurement", "Command", "STRUCTS", "SHIM", "check", "ATT_N", "ATT_NX"]

ATT_NX, ATT_ND, ATT_NU, ATT_NTHETA, ALT_NTHETA = 6, 3, 3, 12, 5
"""``UQH_EMPC_ATT_NX``, ``_ATT_ND``, ``_ATT_NU``, ``_ATT_NTHETA``, ``_ALT_NTHETA`` of the header."""
ATT_N = ATT_NX + ATT_ND
N_STATUS = 6
"""``UQH_EMPC_STATUS_UNCERTIFIED + 1``: the status counters."""

_D = ctypes.c_double
_I32 = ctypes.c_int32
_I64 = ctypes.c_int64
_U32 = ctypes.c_uint32
_P = ctypes.c_void_p


MAX_RATE_CELLS = limits.MAX_RATE_CELLS
"""``UQH_EMPC_MAX_RATE_CELLS`` of the compiled runtime (the header default; a test checks it)."""


class Switching(ctypes.Structure):
    """Mirror of ``uqh_empc_switching``."""

    _fields_ = [
        ("n_cells", _I32), ("edges", _D * (MAX_RATE_CELLS - 1)),
        ("mode_of_cells", ctypes.c_int16 * (MAX_RATE_CELLS * MAX_RATE_CELLS)),
        ("cells_of_mode", ctypes.c_int16 * (2 * MAX_RATE_CELLS * MAX_RATE_CELLS)),
        ("attitude_hysteresis", _D), ("tilt_limit", _D), ("altitude_hysteresis", _D),
    ]  # fmt: skip


class TickData(ctypes.Structure):
    """Mirror of ``uqh_empc_tick_data``."""

    _fields_ = [
        ("n_attitude_modes", _I32), ("attitude", _P), ("altitude", _P), ("switching", _P),
        ("att_a", _P), ("att_b", _P), ("att_gain", _P), ("att_steady", _P),
        ("att_q", _D * ATT_N), ("att_r", _D * ATT_NX), ("att_p0", _D * ATT_N),
        ("att_startup", _I32), ("att_startup_tol", _D),
        ("alt_a", _D * 9), ("alt_b", _D * 3), ("alt_q", _D * 3), ("alt_r_accel", _D), ("alt_r_sonar", _D),
        ("alt_p0_sonar", _D * 3), ("alt_p0_no_sonar", _D * 3),
        ("mass", _D), ("gravity", _D), ("hover_thrust", _D), ("u1_max", _D),
        ("thrust_coeff", _D), ("drag_coeff", _D), ("omega_max_sq", _D),
        ("u1_ff_min_cos", _D), ("iota_clamp", _D), ("ts", _D), ("config_hash", ctypes.c_char_p),
    ]  # fmt: skip


class Measurement(ctypes.Structure):
    """Mirror of ``uqh_empc_measurement``."""

    _fields_ = [(name, _D) for name in ("phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot", "z_accel", "sonar")]
    _fields_ += [("has_sonar", _I32)]


class Command(ctypes.Structure):
    """Mirror of ``uqh_empc_command``."""

    _fields_ = [
        ("u", _D * 4), ("mode_att", _I32), ("mode_alt", _I32), ("status", _I32), ("status_att", _I32),
        ("status_alt", _I32), ("u_cmd", _D * 4), ("u_mpc_att", _D * 3), ("du1_mpc", _D), ("u1_ff", _D),
        ("theta_att", _D * ATT_NTHETA), ("theta_alt", _D * ALT_NTHETA), ("clipped_att", _U32),
        ("clipped_alt", _U32), ("region_att", _I64), ("region_alt", _I64), ("saturated", _U32),
        ("has_estimate", _I32), ("estimate_att", _D * ATT_N), ("estimate_alt", _D * 3), ("estimate_iota", _D),
    ]  # fmt: skip


class TickState(ctypes.Structure):
    """Mirror of ``uqh_empc_tick_state``."""

    _fields_ = [
        ("data", _P), ("altitude_on", _I32), ("att_initialized", _I32), ("alt_initialized", _I32),
        ("att_transient", _I32), ("att_filter_mode", _I32), ("att_x", _D * ATT_N), ("att_p", _D * (ATT_N * ATT_N)),
        ("alt_x", _D * 3), ("alt_p", _D * 9), ("u_prev", _D * ATT_NU), ("du1_prev", _D), ("iota", _D),
        ("u_last", _D * 4), ("mode_att", _I32), ("mode_alt", _I32), ("reference", _D * 4), ("ticks", _I64),
        ("clip_counts_att", _I64 * ATT_NTHETA), ("clip_counts_alt", _I64 * ALT_NTHETA), ("clip_ticks_att", _I64),
        ("clip_ticks_alt", _I64), ("status_counts", _I64 * N_STATUS),
    ]  # fmt: skip


STRUCTS = (("uqh_empc_switching", Switching), ("uqh_empc_tick_data", TickData), ("uqh_empc_tick_state", TickState),
           ("uqh_empc_measurement", Measurement), ("uqh_empc_command", Command))  # fmt: skip
"""The C name and the mirror of each struct, in the order of the layout report."""

_ENTRIES = [f"offsetof({c_name}, {name})" for c_name, mirror in STRUCTS for name, _ in mirror._fields_]
_ENTRIES += [f"sizeof({c_name})" for c_name, _ in STRUCTS]
LAYOUT_ENTRIES = len(_ENTRIES)
SHIM = f"""
#include <stddef.h>
#include "uqh_empc_tick.h"

/* The offsets of every field of the tick's structs, then their sizes (uqh_empc.runtime.tick_layout). */
size_t uqh_empc_native_tick_layout(size_t *out, size_t n)
{{
    const size_t o[{LAYOUT_ENTRIES}] = {{{", ".join(_ENTRIES)}}};
    size_t i;
    for (i = 0; i < n && i < {LAYOUT_ENTRIES}; ++i) {{
        out[i] = o[i];
    }}
    return {LAYOUT_ENTRIES};
}}
"""


def check(lib: ctypes.CDLL) -> None:
    """Compare the mirrors with the compiled layout of ``lib``.

    Raises
    ------
    OSError
        If a field offset or a struct size differs (the library and the mirrors disagree).
    """
    fn = lib.uqh_empc_native_tick_layout
    fn.restype = ctypes.c_size_t
    fn.argtypes = [ctypes.POINTER(ctypes.c_size_t), ctypes.c_size_t]
    out = (ctypes.c_size_t * LAYOUT_ENTRIES)()
    if fn(out, LAYOUT_ENTRIES) != LAYOUT_ENTRIES:
        raise OSError("the compiled tick layout reports another number of fields than the ctypes mirrors")
    mirror = [getattr(m, name).offset for _, m in STRUCTS for name, _ in m._fields_]
    mirror += [ctypes.sizeof(m) for _, m in STRUCTS]
    if list(out) != mirror:
        raise OSError("the C controller tick's struct layout does not match the ctypes mirrors")
