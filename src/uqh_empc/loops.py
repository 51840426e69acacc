"""The two control loops of the switching MPC and the names and units of their signals.

Pure data (no numpy): shared by the configuration, the condensing and the runtime, so that
every module spells a state, input or parameter the same way (ARCHITECTURE.md section 3).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Axis", "Loop", "ATTITUDE", "ALTITUDE", "LOOPS", "loop_spec"]


@dataclass(frozen=True)
class Axis:
    """The signals of one axis of a loop: they move together under the loop's symmetries.

    Attributes
    ----------
    states : tuple of str
        The axis's states (error coordinates).
    input : str
        Its input (the parameter ``<input>_prev`` and the decisions ``delta_<input>[i]``).
    disturbance : str
        Its disturbance-estimate component.
    """

    states: tuple[str, ...]
    input: str
    disturbance: str


@dataclass(frozen=True)
class Loop:
    """Names and units of one loop's MPC signals.

    Attributes
    ----------
    name : str
        ``"attitude"`` or ``"altitude"``.
    state_names, state_units : tuple of str
        Prediction-model states (error coordinates), in model order.
    input_names, input_units : tuple of str
        Manipulated inputs.
    disturbance_names, disturbance_units : tuple of str
        Disturbance-estimate components (accelerations, D-14).
    """

    name: str
    state_names: tuple[str, ...]
    state_units: tuple[str, ...]
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    disturbance_names: tuple[str, ...]
    disturbance_units: tuple[str, ...]
    axes: tuple[Axis, ...] = ()

    @property
    def n_x(self) -> int:
        """Number of states."""
        return len(self.state_names)

    @property
    def n_u(self) -> int:
        """Number of inputs."""
        return len(self.input_names)

    @property
    def n_d(self) -> int:
        """Number of disturbance components."""
        return len(self.disturbance_names)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """mpQP parameter names: states, previous inputs, disturbances (section 5.8)."""
        return self.state_names + tuple(f"{u}_prev" for u in self.input_names) + self.disturbance_names

    @property
    def parameter_units(self) -> tuple[str, ...]:
        """Units of :attr:`parameter_names`."""
        return self.state_units + self.input_units + self.disturbance_units

    @property
    def n_theta(self) -> int:
        """Number of mpQP parameters."""
        return self.n_x + self.n_u + self.n_d


ATTITUDE = Loop(
    name="attitude",
    state_names=("phi_e", "phi_dot", "theta_e", "theta_dot", "psi_e", "psi_dot"),
    state_units=("rad", "rad/s", "rad", "rad/s", "rad", "rad/s"),
    input_names=("U2", "U3", "U4"),
    input_units=("N", "N", "N m"),
    disturbance_names=("d_phi", "d_theta", "d_psi"),
    disturbance_units=("rad/s^2", "rad/s^2", "rad/s^2"),
    axes=(
        Axis(("phi_e", "phi_dot"), "U2", "d_phi"),
        Axis(("theta_e", "theta_dot"), "U3", "d_theta"),
        Axis(("psi_e", "psi_dot"), "U4", "d_psi"),
    ),
)

ALTITUDE = Loop(
    name="altitude",
    state_names=("z_e", "w_e", "iota"),
    state_units=("m", "m/s", "m s"),
    input_names=("dU1",),
    input_units=("N",),
    disturbance_names=("d_z",),
    disturbance_units=("m/s^2",),
    axes=(Axis(("z_e", "w_e", "iota"), "dU1", "d_z"),),
)

LOOPS = {"attitude": ATTITUDE, "altitude": ALTITUDE}


def loop_spec(loop: str) -> Loop:
    """Return the :class:`Loop` named ``loop`` (``"attitude"`` or ``"altitude"``)."""
    try:
        return LOOPS[loop]
    except (KeyError, TypeError):
        raise ValueError(f"loop must be one of {tuple(LOOPS)}; got {loop!r}") from None
