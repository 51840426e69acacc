"""Physical parameters of the UPATcopter (seed paper, Table 2) and derived numbers.

numpy-free beyond :mod:`math`; imported by the numpy-only runtime.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

__all__ = ["QuadrotorParams"]


@dataclass(frozen=True)
class QuadrotorParams:
    """Rigid-body and rotor constants of the quadrotor (Table 2, SI units).

    Parameters
    ----------
    m : float
        Mass (kg).
    la : float
        Arm length, rotor centre to the centre of mass (m).
    Ixx, Iyy, Izz : float
        Principal moments of inertia (kg m^2).
    Jr : float
        Rotor inertia (kg m^2).
    b : float
        Thrust coefficient, ``F_i = b Omega_i^2`` (N s^2).
    d : float
        Drag-torque coefficient, ``tau_i = d Omega_i^2`` (N m s^2).
    g : float
        Gravitational acceleration (m/s^2).
    U1max : float
        Largest total thrust ``4 b Omega_max^2`` (N); it fixes ``Omega_max``.

    Raises
    ------
    TypeError
        If a field is not a real number.
    ValueError
        If a field is not finite and strictly positive, or if hover needs more
        thrust than ``U1max``.
    """

    m: float = 1.1
    la: float = 0.21
    Ixx: float = 0.32
    Iyy: float = 0.32
    Izz: float = 0.49
    Jr: float = 6.5e-4
    b: float = 4.9e-5
    d: float = 1.1e-6
    g: float = 9.81
    U1max: float = 19.775

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"QuadrotorParams.{field.name} must be a real number; got {type(value).__name__}")
            value = float(value)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"QuadrotorParams.{field.name} must be finite and > 0; got {value!r}")
            object.__setattr__(self, field.name, value)
        if self.hover_thrust > self.U1max:
            raise ValueError(
                f"QuadrotorParams.U1max must be at least the hover thrust m*g = {self.hover_thrust!r}; "
                f"got {self.U1max!r}"
            )

    # --- eq. 6 coefficients -------------------------------------------------------------
    @property
    def a1(self) -> float:
        """``(Iyy - Izz) / Ixx`` (roll gyroscopic coupling)."""
        return (self.Iyy - self.Izz) / self.Ixx

    @property
    def a2(self) -> float:
        """``Jr / Ixx`` (roll rotor-gyro coupling)."""
        return self.Jr / self.Ixx

    @property
    def a3(self) -> float:
        """``(Izz - Ixx) / Iyy`` (pitch gyroscopic coupling)."""
        return (self.Izz - self.Ixx) / self.Iyy

    @property
    def a4(self) -> float:
        """``Jr / Iyy`` (pitch rotor-gyro coupling)."""
        return self.Jr / self.Iyy

    @property
    def a5(self) -> float:
        """``(Ixx - Iyy) / Izz`` (yaw gyroscopic coupling; 0 for Table 2)."""
        return (self.Ixx - self.Iyy) / self.Izz

    @property
    def b1(self) -> float:
        """``la / Ixx`` (roll input gain, rad/s^2 per N)."""
        return self.la / self.Ixx

    @property
    def b2(self) -> float:
        """``la / Iyy`` (pitch input gain, rad/s^2 per N)."""
        return self.la / self.Iyy

    @property
    def b3(self) -> float:
        """``1 / Izz`` (yaw input gain, rad/s^2 per N m)."""
        return 1.0 / self.Izz

    # --- rotor and input limits (section 1.5) ---------------------------------------------
    @property
    def hover_thrust(self) -> float:
        """Hover thrust ``m g`` (N)."""
        return self.m * self.g

    @property
    def omega_hover(self) -> float:
        """Hover rotor speed ``sqrt(m g / 4b)`` (rad/s)."""
        return math.sqrt(self.hover_thrust / (4.0 * self.b))

    @property
    def omega_max_sq(self) -> float:
        """Largest squared rotor speed ``U1max / 4b`` (rad^2/s^2)."""
        return self.U1max / (4.0 * self.b)

    @property
    def omega_max(self) -> float:
        """Largest rotor speed ``sqrt(U1max / 4b)`` (rad/s)."""
        return math.sqrt(self.omega_max_sq)

    @property
    def U2max(self) -> float:
        """Largest roll force difference ``b Omega_max^2`` (N)."""
        return self.b * self.omega_max_sq

    @property
    def U3max(self) -> float:
        """Largest pitch force difference ``b Omega_max^2`` (N)."""
        return self.b * self.omega_max_sq

    @property
    def U4max(self) -> float:
        """Largest yaw torque ``2 d Omega_max^2`` (N m)."""
        return 2.0 * self.d * self.omega_max_sq

    @property
    def omega_r_max(self) -> float:
        """Bound of the residual rotor speed ``|Omega_r| <= 2 Omega_max`` (rad/s, eq. 14)."""
        return 2.0 * self.omega_max

    def to_dict(self) -> dict[str, float]:
        """Return the Table 2 fields as a plain ``{name: value}`` mapping."""
        return dataclasses.asdict(self)
