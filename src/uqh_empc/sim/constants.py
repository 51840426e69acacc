"""The numbers of the simulation (physics-and-mpc.md sections 1.3, 6 and 7), in one place."""

from __future__ import annotations

import math

# --- timing (section 6.3) ------------------------------------------------------------------
PLANT_SUBSTEPS = 10
"""RK4 substeps per control tick (1 kHz plant at Ts = 0.01 s)."""

DATALOG_DECIMATION = 10
"""The datalog keeps every 10th control tick (10 Hz), no averaging."""

MOTOR_TIME_CONSTANT = 0.03
"""Optional first-order motor lag tau_m (s), robustness runs only (section 1.3)."""

# --- wind (section 6.1) ----------------------------------------------------------------------
MEAN_JET = (1.48, 2.69, 1.56)
"""Earth-frame mean jet (m/s, z up)."""

GUST_ONSET = 5.0
"""Start of the 1-cos onset ramp t_on (s)."""

GUST_RAMP = 1.0
"""Duration of the 1-cos onset ramp (s)."""

FLIGHT_ALTITUDE = 1.0
"""Altitude of the Dryden model (m); clamped to DRYDEN_MIN_ALTITUDE_FT."""

DRYDEN_MIN_ALTITUDE_FT = 10.0
"""Lower validity limit of the MIL-F-8785C low-altitude model (ft)."""

DRYDEN_MIN_SPEED = 1.0
"""Lower bound of the frozen-turbulence advection speed V (m/s)."""

DRYDEN_SIGMA_W_FACTOR = 0.1
"""sigma_w = 0.1 W20 (MIL-F-8785C low altitude)."""

FEET = 0.3048
"""Metres per foot."""

AIR_DENSITY = 1.225
"""rho (kg/m^3)."""

DRAG_AREA = (0.10, 0.10, 0.031)
"""Lumped CdA per earth axis (m^2), calibrated (section 6.1)."""

CENTRE_OF_PRESSURE = (0.0, 0.0, 0.045)
"""r_cp in the body frame (m)."""

# --- sensors (section 6.2) ---------------------------------------------------------------------
SIGMA_ANGLE = 0.0087
"""Roll/pitch noise (rad)."""

SIGMA_PSI = 0.0175
"""Yaw noise (rad)."""

SIGMA_GYRO = 0.0055
"""Gyro noise (rad/s)."""

SIGMA_ACCEL = 0.05
"""Vertical accelerometer noise (m/s^2)."""

SIGMA_SONAR = 0.01
"""Sonar range noise (m)."""

ANGLE_QUANTUM = math.radians(0.05)
"""AHRS roll/pitch quantisation (rad)."""

SONAR_QUANTUM = 0.01
"""Sonar quantisation (m)."""

SONAR_RANGE = (0.2, 6.0)
"""Valid sonar slant range (m)."""

SONAR_EVERY = 5
"""Sonar sample every 5th control tick (20 Hz)."""

AHRS_BIAS_SIGMA = math.radians(1.0)
"""Optional AHRS Gauss-Markov bias: stationary std (rad)."""

AHRS_BIAS_TAU = 30.0
"""Optional AHRS Gauss-Markov bias: time constant (s)."""
