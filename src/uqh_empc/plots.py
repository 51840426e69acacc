"""The paper-style figure of one closed-loop run, from the 10 Hz datalog (estimated states).

Panels: attitude angles, angular rates, altitude (with its set-point), the thrust ``U1``,
the moments ``U2..U4`` and, for the S5 scenarios, the active PWA modes over time (the last
panel of the paper's Fig. 8). matplotlib is imported when :func:`plot_result` is called and
drawn with its Agg canvas (no pyplot, no global backend change).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uqh_empc.sim.result import SimulationResult

__all__ = ["plot_result", "shows_modes"]

FIGURE_WIDTH = 8.0
"""Figure width (inches)."""

PANEL_HEIGHT = 1.7
"""Height of one panel (inches)."""

DPI = 120
"""Resolution of the written image."""


def shows_modes(result: SimulationResult) -> bool:
    """Whether the figure has the PWA-mode panel (the S5 scenarios)."""
    return result.scenario.startswith("S5")


def plot_result(result: SimulationResult, path: str | Path, title: str | None = None) -> Path:
    """Draw the paper-style figure of ``result`` into ``path`` (PNG, or any format matplotlib knows).

    Parameters
    ----------
    result : SimulationResult
    path : str or Path
    title : str, optional
        Default: scenario, controller and seed.

    Returns
    -------
    Path
        ``path``.
    """
    from matplotlib.figure import Figure

    log = result.datalog
    t = log.t
    panels = 6 if shows_modes(result) else 5
    fig = Figure(figsize=(FIGURE_WIDTH, PANEL_HEIGHT * panels), dpi=DPI, layout="constrained")
    axes = fig.subplots(panels, 1, sharex=True)
    for i, axis in ((0, "phi"), (2, "theta"), (4, "psi")):
        axes[0].plot(t, log.x_hat[:, i], label=rf"$\hat\{axis}$")
        axes[1].plot(t, log.x_hat[:, i + 1], label=rf"$\hat{{\dot\{axis}}}$")
    axes[0].set_ylabel("angle (rad)")
    axes[1].set_ylabel("rate (rad/s)")
    axes[2].plot(t, log.z_hat[:, 0], label=r"$\hat z$")
    axes[2].plot(t, log.z_ref, "k--", linewidth=0.8, label=r"$z_r$")
    axes[2].set_ylabel("altitude (m)")
    axes[3].plot(t, log.U[:, 0], label=r"$U_1$")
    axes[3].set_ylabel("thrust (N)")
    for k, label in ((1, r"$U_2$ (N)"), (2, r"$U_3$ (N)"), (3, r"$U_4$ (N m)")):
        axes[4].plot(t, log.U[:, k], label=label)
    axes[4].set_ylabel("moments")
    if shows_modes(result):
        axes[5].step(t, log.mode_att, where="post", label="attitude mode")
        if np.any(log.mode_alt > 0):
            axes[5].step(t, log.mode_alt, where="post", label="altitude mode")
        axes[5].set_ylabel("PWA mode")
        axes[5].set_yticks(range(1, result.config.attitude.n_modes + 1))
    for ax in axes:
        ax.grid(True, linewidth=0.3)
        ax.legend(loc="best", fontsize="small", ncol=3)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title or f"{result.scenario} ({result.controller} controller, seed {result.seed})")
    path = Path(path)
    fig.savefig(path)
    return path
