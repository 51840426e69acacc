r"""The motor mixer of section 1.3: inputs ``U`` <-> squared rotor speeds, with saturation.

numpy-only: reused by the numpy runtime and by the simulator.

.. math::

    U_1 = b\sum_i \Omega_i^2,\quad U_2 = b(\Omega_4^2 - \Omega_2^2),\quad
    U_3 = b(\Omega_1^2 - \Omega_3^2),\quad U_4 = d(-\Omega_1^2 + \Omega_2^2 - \Omega_3^2 + \Omega_4^2),
    \qquad \Omega_r = -\Omega_1 + \Omega_2 - \Omega_3 + \Omega_4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uqh_empc.params import QuadrotorParams

__all__ = ["MixerResult", "omega_sq_from_inputs", "inputs_from_omega_sq", "mix"]


def _vector4(name: str, value) -> np.ndarray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real array of shape (4,); got {type(value).__name__}") from exc
    if array.shape != (4,):
        raise ValueError(f"{name} must have shape (4,); got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite; got {array.tolist()}")
    return array


def omega_sq_from_inputs(U, params: QuadrotorParams) -> np.ndarray:
    """Inverse mixer: squared rotor speeds that realise ``U`` exactly (no clipping).

    Parameters
    ----------
    U : (4,) array_like
        ``[U1, U2, U3, U4]`` in N, N, N, N m.
    params : QuadrotorParams

    Returns
    -------
    (4,) ndarray
        ``[Omega_1^2, ..., Omega_4^2]`` in rad^2/s^2 (may be negative or above
        ``Omega_max^2``: the input is then not realisable).
    """
    U1, U2, U3, U4 = _vector4("U", U)
    b, d = params.b, params.d
    common = U1 / (4.0 * b)
    return np.array(
        [
            common + U3 / (2.0 * b) - U4 / (4.0 * d),
            common - U2 / (2.0 * b) + U4 / (4.0 * d),
            common - U3 / (2.0 * b) - U4 / (4.0 * d),
            common + U2 / (2.0 * b) + U4 / (4.0 * d),
        ]
    )


def inputs_from_omega_sq(omega_sq, params: QuadrotorParams) -> np.ndarray:
    """Forward mixer: ``U = [U1, U2, U3, U4]`` produced by squared rotor speeds.

    Parameters
    ----------
    omega_sq : (4,) array_like
        ``[Omega_1^2, ..., Omega_4^2]`` (rad^2/s^2).
    params : QuadrotorParams

    Returns
    -------
    (4,) ndarray
    """
    w1, w2, w3, w4 = _vector4("omega_sq", omega_sq)
    b, d = params.b, params.d
    return np.array([b * (w1 + w2 + w3 + w4), b * (w4 - w2), b * (w1 - w3), d * (-w1 + w2 - w3 + w4)])


@dataclass(frozen=True, eq=False)
class MixerResult:
    """What the motors actually produce for a commanded ``U``.

    Attributes
    ----------
    U : (4,) ndarray
        Realised ``[U1, U2, U3, U4]`` after per-motor saturation (read-only).
    omega : (4,) ndarray
        Rotor speeds ``Omega_i >= 0`` (rad/s, read-only).
    omega_r : float
        Residual rotor speed ``-Omega_1 + Omega_2 - Omega_3 + Omega_4`` (rad/s).
    saturated : (4,) ndarray of bool
        Which motors were clipped to ``[0, Omega_max^2]`` (read-only).
    """

    U: np.ndarray
    omega: np.ndarray
    omega_r: float
    saturated: np.ndarray

    @property
    def any_saturated(self) -> bool:
        """True when at least one motor was clipped."""
        return bool(self.saturated.any())


def mix(U_cmd, params: QuadrotorParams) -> MixerResult:
    """Map commanded inputs to motor speeds, clip each motor, and recompute the realised inputs.

    Parameters
    ----------
    U_cmd : (4,) array_like
        Commanded ``[U1, U2, U3, U4]`` (N, N, N, N m); must be finite.
    params : QuadrotorParams

    Returns
    -------
    MixerResult

    Raises
    ------
    ValueError
        If ``U_cmd`` has the wrong shape or a non-finite entry (the message names ``U_cmd``).
    """
    U_cmd = _vector4("U_cmd", U_cmd)
    omega_sq = omega_sq_from_inputs(U_cmd, params)
    upper = params.omega_max_sq
    saturated = (omega_sq < 0.0) | (omega_sq > upper)
    clipped = np.clip(omega_sq, 0.0, upper)
    omega = np.sqrt(clipped)
    U = inputs_from_omega_sq(clipped, params)
    omega_r = float(-omega[0] + omega[1] - omega[2] + omega[3])
    for array in (U, omega, saturated):
        array.setflags(write=False)
    return MixerResult(U=U, omega=omega, omega_r=omega_r, saturated=saturated)
