r"""The per-mode MPC of sections 5.1-5.5 and its condensing into an mpQP.

For mode ``j`` of a loop, with parameter :math:`\theta = [x_0;\ u_{prev};\ d]`
(section 5.8) and decision :math:`z = [\Delta u_0; \dots; \Delta u_{m-1}; \varepsilon]`:

.. math::

    \min_z\ & \sum_{i=1}^{p} x_i^\top Q x_i
      + \sum_{i=0}^{p-1} (u_i - u_{ss})^\top R_u (u_i - u_{ss})
      + \sum_{i=0}^{m-1} \Delta u_i^\top R_{\Delta u} \Delta u_i
      + \rho_\varepsilon \varepsilon^2
      + (\zeta_p - \zeta_{ss})^\top P (\zeta_p - \zeta_{ss}) \\
    \text{s.t.}\ & x_{i+1} = A_d x_i + B_d u_i + B_{dist} d, \qquad
      u_i = u_{prev} + \textstyle\sum_{l \le \min(i, m-1)} \Delta u_l, \\
    & u_{min} \le u_i \le u_{max} \quad (i = 0..m-1;\ u_i = u_{m-1} \text{ after } m), \\
    & x_{lo} - \varepsilon \le x_i \le x_{hi} + \varepsilon \quad (i = 1..p,
      \text{ bounded states only}), \qquad \varepsilon \ge 0,

with :math:`\zeta_p = [x_p; u_{p-1}]`, :math:`\zeta_{ss} = [0; u_{ss}]`,
:math:`u_{ss} = M_{ss} d` (D-20) and :math:`P` the LQ terminal weight of D-16 (absent with
``terminal_cost = "none"``). Eliminating the states gives the mpQP
``min 1/2 z'Hz + (f + F theta)'z  s.t.  G z <= w + S theta`` (constant terms dropped;
here ``f = 0`` because the modes are linear, D-6).

Constraint rows, in order:

1. soft state bounds: for prediction step ``i = 1..p``, for each bounded state in state
   order, the upper row ``x_i,s - eps <= hi_s`` then the lower row ``-x_i,s - eps <= -lo_s``;
2. hard input bounds: for step ``i = 0..m-1``, for each input, the upper row
   ``u_i,k <= u_max,k`` then the lower row ``-u_i,k <= -u_min,k``;
3. ``-eps <= 0``.

``ParameterLayout.constraint_names`` spells every row out.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from mpt import MPQP
from mpt.symmetry import Block, find_maps, image
from uqh_empc.config import Config
from uqh_empc.loops import loop_spec
from uqh_empc.pwa import Mode, mode as get_mode

__all__ = [
    "MpcSpec",
    "ParameterLayout",
    "mpc_spec",
    "condense",
    "condense_spec",
    "parameter_layout",
    "steady_state_input_map",
    "terminal_weight",
]


def _frozen(value) -> np.ndarray:
    array = np.array(value, dtype=np.float64)
    array.setflags(write=False)
    return array


# ------------------------------------------------------------------------------------------
# per-mode MPC data


def steady_state_input_map(B: np.ndarray, E: np.ndarray) -> np.ndarray:
    """``M_ss`` with ``u_ss = M_ss d``: the input that cancels ``d`` at the reference (D-20).

    Requires the inputs to act through the disturbance channels, ``B = E K`` (true for both
    loops: ``B = E diag(b1, b2, b3)`` and ``B = E c/m``); then ``M_ss = -K^{-1}`` and
    ``B u_ss + E d = 0`` for every ``d``, in continuous and (ZOH or Euler) discrete time.

    Parameters
    ----------
    B : (n_x, n_u) ndarray
        Continuous input matrix.
    E : (n_x, n_d) ndarray
        Continuous disturbance matrix, ``n_d == n_u``, full column rank.

    Returns
    -------
    (n_u, n_d) ndarray
    """
    B = np.asarray(B, dtype=np.float64)
    E = np.asarray(E, dtype=np.float64)
    if B.shape[1] != E.shape[1]:
        raise ValueError(f"B and E must have as many columns; got {B.shape} and {E.shape}")
    K = np.linalg.solve(E.T @ E, E.T @ B)
    if not np.array_equal(E @ K, B):
        raise ValueError("B must equal E K for a square K (inputs acting through the disturbance channels)")
    if not np.count_nonzero(K - np.diag(np.diag(K))):
        return _frozen(-np.diag(1.0 / np.diag(K)))  # exactly -diag(1/b) (D-20)
    return _frozen(-np.linalg.inv(K))


def terminal_weight(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R_u: np.ndarray, R_du: np.ndarray) -> np.ndarray:
    r"""LQ terminal weight of D-16: the DARE solution of the delta-u-augmented system.

    With :math:`\zeta = [x; u_{prev}]`, :math:`\zeta^+ = A_a\zeta + B_a\Delta u`,
    :math:`A_a = [[A, B], [0, I]]`, :math:`B_a = [B; I]`, and stage cost
    :math:`x^{+\top} Q x^+ + u^\top R_u u + \Delta u^\top R_{\Delta u}\Delta u`
    (:math:`u = u_{prev} + \Delta u`), i.e. weights

    .. math::

        Q_a = (C_x A_a)^\top Q C_x A_a + C_u^\top R_u C_u,\quad
        S_a = (C_x A_a)^\top Q C_x B_a + C_u^\top R_u,\quad
        R_a = (C_x B_a)^\top Q C_x B_a + R_u + R_{\Delta u}.

    Parameters
    ----------
    A : (n_x, n_x) ndarray
        Discrete state matrix.
    B : (n_x, n_u) ndarray
        Discrete input matrix.
    Q : (n_x, n_x) ndarray
    R_u, R_du : (n_u, n_u) ndarray

    Returns
    -------
    (n_x + n_u, n_x + n_u) ndarray
        Symmetric positive semidefinite ``P``.

    Raises
    ------
    ValueError
        If the Riccati equation has no stabilising solution for these weights.
    """
    from scipy.linalg import solve_discrete_are

    n_x, n_u = B.shape
    CA = np.hstack([A, B])  # C_x A_a
    CB = B  # C_x B_a
    C_u = np.hstack([np.zeros((n_u, n_x)), np.eye(n_u)])
    A_a = np.block([[A, B], [np.zeros((n_u, n_x)), np.eye(n_u)]])
    B_a = np.vstack([B, np.eye(n_u)])
    Q_a = CA.T @ Q @ CA + C_u.T @ R_u @ C_u
    S_a = CA.T @ Q @ CB + C_u.T @ R_u
    R_a = CB.T @ Q @ CB + R_u + R_du
    try:
        P = solve_discrete_are(A_a, B_a, 0.5 * (Q_a + Q_a.T), 0.5 * (R_a + R_a.T), s=S_a)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"terminal weight: the DARE has no stabilising solution ({exc})") from exc
    return _frozen(0.5 * (P + P.T))


@dataclass(frozen=True, eq=False)
class MpcSpec:
    """Everything that defines one mode's MPC problem (read-only arrays).

    Attributes
    ----------
    mode : Mode
        The PWA mode (its ``A_d``, ``B_d``, ``B_dist`` are the prediction model and
        ``theta_lo``, ``theta_hi`` the parameter box).
    p, m : int
        Prediction and control horizons.
    Q : (n_x, n_x) ndarray
    R_u, R_du : (n_u, n_u) ndarray
    rho_eps : float
    soft_lo, soft_hi : (n_x,) ndarray
        Soft state bounds, ``-inf``/``inf`` where a state is unbounded.
    u_ss_map : (n_u, n_d) ndarray
        ``u_ss = u_ss_map @ d`` (D-20).
    P : (n_x + n_u, n_x + n_u) ndarray or None
        Terminal weight on ``[x_p; u_{p-1}] - [0; u_ss]`` (None: no terminal cost).
    """

    mode: Mode
    p: int
    m: int
    Q: np.ndarray
    R_u: np.ndarray
    R_du: np.ndarray
    rho_eps: float
    soft_lo: np.ndarray
    soft_hi: np.ndarray
    u_ss_map: np.ndarray
    P: np.ndarray | None

    def __post_init__(self) -> None:
        for name in ("Q", "R_u", "R_du", "soft_lo", "soft_hi", "u_ss_map"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        if self.P is not None:
            object.__setattr__(self, "P", _frozen(self.P))

    @property
    def loop(self) -> str:
        """``"attitude"`` or ``"altitude"``."""
        return self.mode.loop

    @property
    def A_d(self) -> np.ndarray:
        """Discrete state matrix ``(n_x, n_x)``."""
        return self.mode.A_d

    @property
    def B_d(self) -> np.ndarray:
        """Discrete input matrix ``(n_x, n_u)``."""
        return self.mode.B_d

    @property
    def B_dist(self) -> np.ndarray:
        """Discrete disturbance matrix ``(n_x, n_d)``."""
        return self.mode.B_dist

    @property
    def u_min(self) -> np.ndarray:
        """Lower input bounds ``(n_u,)``."""
        return self.mode.u_min

    @property
    def u_max(self) -> np.ndarray:
        """Upper input bounds ``(n_u,)``."""
        return self.mode.u_max

    def u_ss(self, d) -> np.ndarray:
        """Steady-state input ``(n_u,)`` for the disturbance estimate ``d`` ``(n_d,)``."""
        return self.u_ss_map @ np.asarray(d, dtype=np.float64)


def mpc_spec(config: Config, loop: str, mode: int) -> MpcSpec:
    """The MPC of mode ``mode`` (1-based) of ``loop`` under ``config`` (sections 5.1-5.5)."""
    pwa_mode = get_mode(config, loop, mode)
    settings = config.loop(loop)
    P = None
    if config.terminal_cost == "lq":
        P = terminal_weight(pwa_mode.A_d, pwa_mode.B_d, settings.Q, settings.R_u, settings.R_du)
    return MpcSpec(
        mode=pwa_mode,
        p=settings.p,
        m=settings.m,
        Q=settings.Q,
        R_u=settings.R_u,
        R_du=settings.R_du,
        rho_eps=settings.rho_eps,
        soft_lo=settings.soft_lo,
        soft_hi=settings.soft_hi,
        u_ss_map=steady_state_input_map(pwa_mode.B, pwa_mode.E),
        P=P,
    )


# ------------------------------------------------------------------------------------------
# the parameter / decision / constraint layout


@dataclass(frozen=True, eq=False)
class ParameterLayout:
    """Names, units and box of the mpQP parameter, and the decision and row layout.

    Attributes
    ----------
    loop : str
    mode : int
    names, units : tuple of str
        Parameter components (section 5.8 order) and their units.
    lo, hi : (n_theta,) ndarray
        The mode's parameter box.
    n_x, n_u, n_d : int
        Sizes of the state, input and disturbance blocks of the parameter.
    decision_names : tuple of str
        ``delta_<input>[i]`` for ``i < m``, then ``eps``.
    input_names, input_units : tuple of str
    u_min, u_max : (n_u,) ndarray
        Bounds of the first move's input (``u_prev + du0``); ``input_range`` is their span,
        the scale for errors in the first move.
    constraint_names : tuple of str
        One label per constraint row.
    """

    loop: str
    mode: int
    names: tuple[str, ...]
    units: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray
    n_x: int
    n_u: int
    n_d: int
    decision_names: tuple[str, ...]
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    u_min: np.ndarray
    u_max: np.ndarray
    constraint_names: tuple[str, ...]

    def __post_init__(self) -> None:
        for name in ("lo", "hi", "u_min", "u_max"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        if len(self.names) != self.n_theta or self.lo.shape != (self.n_theta,) or self.hi.shape != (self.n_theta,):
            raise ValueError("ParameterLayout: names, lo and hi must have n_x + n_u + n_d entries")

    @property
    def n_theta(self) -> int:
        """Number of parameters."""
        return self.n_x + self.n_u + self.n_d

    @property
    def n_z(self) -> int:
        """Number of decision variables."""
        return len(self.decision_names)

    @property
    def n_constraints(self) -> int:
        """Number of constraint rows."""
        return len(self.constraint_names)

    def axis_blocks(self) -> tuple[Block, ...]:
        """The loop's axes as :class:`mpt.symmetry.Block` s: each axis's states, previous input and
        disturbance, and its input's moves ``delta_<input>[i]`` (the signals that move together)."""
        blocks = []
        for axis in loop_spec(self.loop).axes:
            params = [*axis.states, f"{axis.input}_prev", axis.disturbance]
            moves = [name for name in self.decision_names if name.startswith(f"delta_{axis.input}[")]
            blocks.append(Block(tuple(self.names.index(p) for p in params), tuple(self.decision_names.index(d) for d in moves)))
        return tuple(blocks)

    @property
    def state_slice(self) -> slice:
        """Indices of ``x0`` in theta."""
        return slice(0, self.n_x)

    @property
    def u_prev_slice(self) -> slice:
        """Indices of ``u_prev`` in theta."""
        return slice(self.n_x, self.n_x + self.n_u)

    @property
    def disturbance_slice(self) -> slice:
        """Indices of ``d`` in theta."""
        return slice(self.n_x + self.n_u, self.n_theta)

    @property
    def du0_slice(self) -> slice:
        """Indices of the first move ``du0`` in z."""
        return slice(0, self.n_u)

    @property
    def eps_index(self) -> int:
        """Index of the slack in z."""
        return self.n_z - 1

    @property
    def input_range(self) -> np.ndarray:
        """``u_max - u_min`` ``(n_u,)``."""
        return self.u_max - self.u_min

    def index(self, name: str) -> int:
        """Position of the parameter ``name`` in theta."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(f"unknown parameter {name!r}; known: {', '.join(self.names)}") from None

    def pack(self, x, u_prev, d) -> np.ndarray:
        """``theta = [x; u_prev; d]`` ``(n_theta,)``."""
        parts = [np.asarray(v, dtype=np.float64).reshape(-1) for v in (x, u_prev, d)]
        for name, part, n in zip(("x", "u_prev", "d"), parts, (self.n_x, self.n_u, self.n_d)):
            if part.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},); got {part.shape}")
        return np.concatenate(parts)

    def split(self, theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, u_prev, d)`` of ``theta`` ``(..., n_theta)``."""
        theta = np.asarray(theta, dtype=np.float64)
        return theta[..., self.state_slice], theta[..., self.u_prev_slice], theta[..., self.disturbance_slice]


# ------------------------------------------------------------------------------------------
# condensing: one function per concern


@dataclass(frozen=True, eq=False)
class _Lifted:
    """Predicted inputs and states as affine maps of (z, theta): ``v = Vz z + Vt theta``."""

    U_z: tuple[np.ndarray, ...]  # u_0..u_{p-1}, each (n_u, n_z)
    U_t: tuple[np.ndarray, ...]  # each (n_u, n_theta)
    X_z: tuple[np.ndarray, ...]  # x_0..x_p, each (n_x, n_z)
    X_t: tuple[np.ndarray, ...]  # each (n_x, n_theta)
    D_z: tuple[np.ndarray, ...]  # du_0..du_{m-1}, each (n_u, n_z)
    e_z: np.ndarray  # eps, (1, n_z)
    Uss_t: np.ndarray  # u_ss, (n_u, n_theta)


def _lift(spec: MpcSpec) -> _Lifted:
    loop = loop_spec(spec.loop)
    n_x, n_u, n_d = loop.n_x, loop.n_u, loop.n_d
    p, m = spec.p, spec.m
    n_z = m * n_u + 1
    select_x = np.hstack([np.eye(n_x), np.zeros((n_x, n_u + n_d))])
    select_u = np.hstack([np.zeros((n_u, n_x)), np.eye(n_u), np.zeros((n_u, n_d))])
    select_d = np.hstack([np.zeros((n_d, n_x + n_u)), np.eye(n_d)])
    D_z = []
    for i in range(m):
        D = np.zeros((n_u, n_z))
        D[:, i * n_u : (i + 1) * n_u] = np.eye(n_u)
        D_z.append(D)
    U_z, U_t = [], []
    for i in range(p):
        U_z.append(sum(D_z[: min(i, m - 1) + 1]))
        U_t.append(select_u)
    X_z, X_t = [np.zeros((n_x, n_z))], [select_x]
    for i in range(p):
        X_z.append(spec.A_d @ X_z[i] + spec.B_d @ U_z[i])
        X_t.append(spec.A_d @ X_t[i] + spec.B_d @ U_t[i] + spec.B_dist @ select_d)
    e_z = np.zeros((1, n_z))
    e_z[0, -1] = 1.0
    return _Lifted(tuple(U_z), tuple(U_t), tuple(X_z), tuple(X_t), tuple(D_z), e_z, spec.u_ss_map @ select_d)


def _cost_terms(spec: MpcSpec, lifted: _Lifted):
    """Yield ``(L_z, L_t, W)`` with cost ``sum (L_z z + L_t theta)' W (L_z z + L_t theta)``."""
    n_t = lifted.X_t[0].shape[1]
    for i in range(1, spec.p + 1):
        yield lifted.X_z[i], lifted.X_t[i], spec.Q
    for i in range(spec.p):
        yield lifted.U_z[i], lifted.U_t[i] - lifted.Uss_t, spec.R_u
    for i in range(spec.m):
        yield lifted.D_z[i], np.zeros((lifted.D_z[i].shape[0], n_t)), spec.R_du
    yield lifted.e_z, np.zeros((1, n_t)), np.array([[spec.rho_eps]])
    if spec.P is not None:
        last = spec.p - 1
        Z_z = np.vstack([lifted.X_z[spec.p], lifted.U_z[last]])
        Z_t = np.vstack([lifted.X_t[spec.p], lifted.U_t[last] - lifted.Uss_t])
        yield Z_z, Z_t, spec.P


def _cost(spec: MpcSpec, lifted: _Lifted) -> tuple[np.ndarray, np.ndarray]:
    """``H`` ``(n_z, n_z)`` and ``F`` ``(n_z, n_theta)``: cost = 1/2 z'Hz + theta'F'z + const."""
    n_z, n_t = lifted.e_z.shape[1], lifted.X_t[0].shape[1]
    H = np.zeros((n_z, n_z))
    F = np.zeros((n_z, n_t))
    for L_z, L_t, W in _cost_terms(spec, lifted):
        H += 2.0 * L_z.T @ W @ L_z
        F += 2.0 * L_z.T @ W @ L_t
    return 0.5 * (H + H.T), F


def _constraints(spec: MpcSpec, lifted: _Lifted, loop) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
    """``G z <= w + S theta`` rows in the documented order, with their labels."""
    G_rows, S_rows, w_rows, names = [], [], [], []

    def row(g, s, w, name):
        G_rows.append(g)
        S_rows.append(s)
        w_rows.append(w)
        names.append(name)

    eps = lifted.e_z[0]
    for i in range(1, spec.p + 1):
        for s, state in enumerate(loop.state_names):
            lo, hi = spec.soft_lo[s], spec.soft_hi[s]
            if math.isinf(lo) and math.isinf(hi):
                continue
            gz, gt = lifted.X_z[i][s], lifted.X_t[i][s]
            if not math.isinf(hi):
                row(gz - eps, -gt, hi, f"x[{i}].{state} <= {float(hi)!r} + eps")
            if not math.isinf(lo):
                row(-gz - eps, gt, -lo, f"x[{i}].{state} >= {float(lo)!r} - eps")
    for i in range(spec.m):
        for k, name in enumerate(loop.input_names):
            gz, gt = lifted.U_z[i][k], lifted.U_t[i][k]
            row(gz, -gt, spec.u_max[k], f"u[{i}].{name} <= {float(spec.u_max[k])!r}")
            row(-gz, gt, -spec.u_min[k], f"u[{i}].{name} >= {float(spec.u_min[k])!r}")
    row(-eps, np.zeros(loop.n_theta), 0.0, "eps >= 0")
    return np.array(G_rows), np.array(w_rows), np.array(S_rows), tuple(names)


def parameter_layout(spec: MpcSpec, constraint_names: tuple[str, ...]) -> ParameterLayout:
    """The :class:`ParameterLayout` of ``spec``."""
    loop = loop_spec(spec.loop)
    decisions = tuple(f"delta_{u}[{i}]" for i in range(spec.m) for u in loop.input_names) + ("eps",)
    return ParameterLayout(
        loop=spec.loop,
        mode=spec.mode.j,
        names=loop.parameter_names,
        units=loop.parameter_units,
        lo=spec.mode.theta_lo,
        hi=spec.mode.theta_hi,
        n_x=loop.n_x,
        n_u=loop.n_u,
        n_d=loop.n_d,
        decision_names=decisions,
        input_names=loop.input_names,
        input_units=loop.input_units,
        u_min=spec.u_min,
        u_max=spec.u_max,
        constraint_names=constraint_names,
    )


def condense_spec(spec: MpcSpec) -> tuple[MPQP, ParameterLayout]:
    """Condense an :class:`MpcSpec` into ``(mpt.MPQP, ParameterLayout)`` (see the module docstring)."""
    loop = loop_spec(spec.loop)
    if np.count_nonzero(getattr(spec.mode, "offset", np.zeros(1))):
        raise ValueError("condense: the mode has an affine term c != 0; only linear modes are supported (D-6)")
    lifted = _lift(spec)
    H, F = _cost(spec, lifted)
    G, w, S, names = _constraints(spec, lifted, loop)
    problem = MPQP(
        H=H,
        f=np.zeros(H.shape[0]),
        F=F,
        G=G,
        w=w,
        S=S,
        theta_lo=spec.mode.theta_lo,
        theta_hi=spec.mode.theta_hi,
    )
    return problem, parameter_layout(spec, names)


def condense(config: Config, loop: str, mode: int) -> tuple[MPQP, ParameterLayout]:
    """The mpQP of mode ``mode`` (1-based) of ``loop`` (``"attitude"`` or ``"altitude"``).

    The single source of the QP for the explicit tables and for the online reference.

    Parameters
    ----------
    config : Config
    loop : {"attitude", "altitude"}
    mode : int
        ``1..9`` (attitude, seed grid) or ``1..2`` (altitude).

    Returns
    -------
    problem : mpt.MPQP
        Attitude: 7 decisions, 12 parameters, 43 rows; altitude: 3, 5, 35 (seed config).
    layout : ParameterLayout

    Notes
    -----
    A mode whose mpQP is the image of an earlier mode's under a signed permutation of the loop's
    axes (:func:`mpt.symmetry.find_maps`, within ``Tolerances.image``) gets that image exactly,
    of the first such mode (the orbit's representative) under the first such map (decision S-2):
    the symmetric tables, a ``--symmetry off`` build and the online reference then solve the same
    numbers, which the condensing's rounding in another order would leave 1e-13 apart.
    """
    return _condensed(config, loop, int(mode))


@functools.lru_cache(maxsize=64)
def _condensed(config: Config, loop: str, mode: int) -> tuple[MPQP, ParameterLayout]:
    """:func:`condense` (cached: both results are immutable)."""
    problem, layout = condense_spec(mpc_spec(config, loop, mode))
    for earlier in range(1, mode):
        source, _ = _condensed(config, loop, earlier)
        maps = find_maps(source, problem, layout.axis_blocks())
        if maps:
            return image(source, maps[0]), layout
    return problem, layout
