"""The piecewise-affine (PWA) modes of both loops: one linear prediction model per mode.

Attitude (section 2.2): one mode per cell pair of the rate grid, linearised at the cell's
point with ``psi_dot0 = Omega_r0 = 0`` (D-6), inputs ``[U2, U3, U4]`` (D-7), disturbance
``[d_phi, d_theta, d_psi]`` on the rate rows. Altitude (section 3): ``j = 1`` level
(``c = 1``) and ``j = 2`` tilted (``c = 0.722``, D-12).

Each mode carries its continuous and discrete models (the configured ``Ts`` and
``discretization``) and its mpQP parameter box (section 5.8): the loop's box, the
previous-input box equal to the mode's input bounds, and for attitude the rate box
intersected with the mode's rate cell (outer cells extend to the box edge, D-9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uqh_empc.config import Config
from uqh_empc.loops import ALTITUDE, ATTITUDE, loop_spec
from uqh_empc.model import altitude_model, attitude_disturbance_matrix, discretize, linearize_attitude

__all__ = ["Mode", "AttitudeMode", "AltitudeMode", "attitude_modes", "altitude_modes", "modes", "mode"]


def _frozen(value) -> np.ndarray:
    array = np.array(value, dtype=np.float64)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Mode:
    """What every mode provides to the MPC (read-only arrays).

    Attributes
    ----------
    loop : str
        ``"attitude"`` or ``"altitude"``.
    j : int
        Mode number (1-based, as in the spec's tables).
    A : (n_x, n_x) ndarray
        Continuous state matrix.
    B : (n_x, n_u) ndarray
        Continuous input matrix of the MPC inputs.
    E : (n_x, n_d) ndarray
        Continuous disturbance matrix.
    Ts : float
        Sample time (s).
    discretization : str
        ``"zoh"`` or ``"euler"``.
    A_d : (n_x, n_x) ndarray
    B_d : (n_x, n_u) ndarray
    B_dist : (n_x, n_d) ndarray
        Discrete prediction model ``x+ = A_d x + B_d u + B_dist d``.
    u_min, u_max : (n_u,) ndarray
        Hard input bounds.
    theta_lo, theta_hi : (n_theta,) ndarray
        The mode's mpQP parameter box, in the order of ``loop_spec(loop).parameter_names``.
    """

    loop: str
    j: int
    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    Ts: float
    discretization: str
    A_d: np.ndarray
    B_d: np.ndarray
    B_dist: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    theta_lo: np.ndarray
    theta_hi: np.ndarray

    def __post_init__(self) -> None:
        spec = loop_spec(self.loop)
        n_x, n_u, n_d = spec.n_x, spec.n_u, spec.n_d
        shapes = {
            "A": (n_x, n_x),
            "B": (n_x, n_u),
            "E": (n_x, n_d),
            "A_d": (n_x, n_x),
            "B_d": (n_x, n_u),
            "B_dist": (n_x, n_d),
            "u_min": (n_u,),
            "u_max": (n_u,),
            "theta_lo": (spec.n_theta,),
            "theta_hi": (spec.n_theta,),
        }
        for name, shape in shapes.items():
            array = _frozen(getattr(self, name))
            if array.shape != shape:
                raise ValueError(f"{name} must have shape {shape}; got {array.shape}")
            object.__setattr__(self, name, array)
        if np.any(self.theta_lo > self.theta_hi):
            raise ValueError("theta_lo must not exceed theta_hi")

    @property
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """``(theta_lo, theta_hi)``."""
        return self.theta_lo, self.theta_hi


@dataclass(frozen=True, eq=False)
class AttitudeMode(Mode):
    """An attitude mode (section 2.2).

    Attributes
    ----------
    cells : (int, int)
        ``(i_phi, i_theta)`` cell indices of the rate grid.
    labels : (str, str)
        Cell labels, e.g. ``("+", "0")``.
    rate_cell : ((float, float), (float, float))
        The cell's ``phi_dot`` and ``theta_dot`` intervals (``+-inf`` for outer cells).
    point : (float, float)
        Linearisation rates ``(phi_dot0, theta_dot0)`` (rad/s).
    B_full : (6, 5) ndarray
        Jacobian over ``[U1, U2, U3, U4, Omega_r]`` (eq. 10); ``B`` is its columns 2..4.
    offset : (6,) ndarray
        Affine term ``c`` of section 2.1 (zero under D-6).
    """

    cells: tuple[int, int]
    labels: tuple[str, str]
    rate_cell: tuple[tuple[float, float], tuple[float, float]]
    point: tuple[float, float]
    B_full: np.ndarray
    offset: np.ndarray

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "B_full", _frozen(self.B_full))
        object.__setattr__(self, "offset", _frozen(self.offset))


@dataclass(frozen=True, eq=False)
class AltitudeMode(Mode):
    """An altitude mode (section 3).

    Attributes
    ----------
    c : float
        Tilt factor ``cos(phi) cos(theta)`` of the model (``B = [0, c/m, 0]'``).
    description : str
        The region in words.
    """

    c: float
    description: str


def _attitude_mode(config: Config, j: int) -> AttitudeMode:
    att = config.attitude
    grid = att.grid
    i_phi, i_theta = grid.cells_of_mode(j)
    phi_dot0, theta_dot0 = grid.point_of_mode(j)
    lin = linearize_attitude(config.params, phi_dot0, theta_dot0, psi_dot0=0.0, omega_r0=0.0)
    B = lin.B[:, 1:4]  # D-7: [U2, U3, U4]
    E = attitude_disturbance_matrix()
    A_d, BE_d = discretize(lin.A, np.hstack([B, E]), config.Ts, config.discretization)
    cells = (grid.cell_interval(i_phi), grid.cell_interval(i_theta))
    lo = dict((name, b[0]) for name, b in att.box.items())
    hi = dict((name, b[1]) for name, b in att.box.items())
    for axis, (c_lo, c_hi) in zip(("phi_dot", "theta_dot"), cells):
        lo[axis], hi[axis] = max(lo[axis], c_lo), min(hi[axis], c_hi)
    for k, name in enumerate(ATTITUDE.input_names):
        lo[f"{name}_prev"], hi[f"{name}_prev"] = att.u_min[k], att.u_max[k]
    names = ATTITUDE.parameter_names
    return AttitudeMode(
        loop="attitude",
        j=j,
        A=lin.A,
        B=B,
        E=E,
        Ts=config.Ts,
        discretization=config.discretization,
        A_d=A_d,
        B_d=BE_d[:, :3],
        B_dist=BE_d[:, 3:],
        u_min=att.u_min,
        u_max=att.u_max,
        theta_lo=[lo[n] for n in names],
        theta_hi=[hi[n] for n in names],
        cells=(i_phi, i_theta),
        labels=(grid.cell_label(i_phi), grid.cell_label(i_theta)),
        rate_cell=cells,
        point=(phi_dot0, theta_dot0),
        B_full=lin.B,
        offset=lin.c,
    )


def _altitude_mode(config: Config, j: int) -> AltitudeMode:
    alt = config.altitude
    c = alt.c[j - 1]
    A, B, E = altitude_model(config.params, c)
    A_d, BE_d = discretize(A, np.hstack([B, E]), config.Ts, config.discretization)
    u_lo, u_hi = alt.input_bounds[j - 1]
    lo = {name: b[0] for name, b in alt.box.items()}
    hi = {name: b[1] for name, b in alt.box.items()}
    lo["dU1_prev"], hi["dU1_prev"] = u_lo, u_hi
    names = ALTITUDE.parameter_names
    limit = alt.tilt_limit
    description = (
        f"|phi| <= {limit} and |theta| <= {limit}" if j == 1 else f"|phi| > {limit} or |theta| > {limit}"
    )
    return AltitudeMode(
        loop="altitude",
        j=j,
        A=A,
        B=B,
        E=E,
        Ts=config.Ts,
        discretization=config.discretization,
        A_d=A_d,
        B_d=BE_d[:, :1],
        B_dist=BE_d[:, 1:],
        u_min=[u_lo],
        u_max=[u_hi],
        theta_lo=[lo[n] for n in names],
        theta_hi=[hi[n] for n in names],
        c=c,
        description=description,
    )


def attitude_modes(config: Config) -> tuple[AttitudeMode, ...]:
    """All attitude modes of ``config``, ``result[j - 1]`` is mode ``j``."""
    return tuple(_attitude_mode(config, j) for j in range(1, config.attitude.n_modes + 1))


def altitude_modes(config: Config) -> tuple[AltitudeMode, ...]:
    """Both altitude modes of ``config``, ``result[j - 1]`` is mode ``j``."""
    return tuple(_altitude_mode(config, j) for j in range(1, config.altitude.n_modes + 1))


def modes(config: Config, loop: str) -> tuple[Mode, ...]:
    """All modes of ``loop`` (``"attitude"`` or ``"altitude"``)."""
    loop_spec(loop)
    return attitude_modes(config) if loop == "attitude" else altitude_modes(config)


def mode(config: Config, loop: str, j: int) -> Mode:
    """Mode ``j`` (1-based) of ``loop``.

    Raises
    ------
    ValueError
        If ``loop`` is unknown or ``j`` is not a mode number of that loop.
    """
    loop_spec(loop)
    n = config.loop(loop).n_modes
    if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 1 <= j <= n:
        raise ValueError(f"mode must be an integer in 1..{n} for the {loop} loop; got {j!r}")
    j = int(j)
    return _attitude_mode(config, j) if loop == "attitude" else _altitude_mode(config, j)
