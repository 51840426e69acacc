"""Named constants and tolerances of the numpy runtime (one place)."""

from __future__ import annotations

RICCATI_RELATIVE_TOLERANCE = 1e-14
"""The doubling iteration for the steady-state Kalman covariance stops when
``max|P_{k+1} - P_k| <= tol * max|P_k|``."""

RICCATI_CHECK_TOLERANCE = 1e-10
"""The converged covariance must be a fixed point of one plain Riccati step to this relative accuracy."""

RICCATI_MAX_ITERATIONS = 100
"""Iteration limit of the doubling (each iteration doubles the number of Riccati steps)."""

ALTITUDE_INITIAL_SIGMA_W = 1e-3
"""Initial standard deviation of the vertical-speed estimate (m/s): the vehicle starts at rest, so
the speed is known to the process-noise level."""

ALTITUDE_INITIAL_SIGMA_D = 0.1
"""Initial standard deviation of the vertical disturbance estimate (m/s^2; the ``d_z`` box bound)."""

ALTITUDE_INITIAL_SIGMA_Z_NO_SONAR = 1.0
"""Initial standard deviation of the altitude estimate when the first tick has no sonar sample (m)."""

ATTITUDE_INITIAL_SIGMA_D = 0.05
"""Initial standard deviation of the attitude disturbance estimates at start-up (rad/s^2)."""

ATTITUDE_STARTUP_TOLERANCE = 1e-4
"""The attitude filter switches to its steady-state gains when the propagated covariance is
within this relative distance (max-abs) of the active mode's steady-state covariance."""
