"""The describing-function schedule the controller's observers and law share (issue 14,
deliverable 4): a physical line's restriction is its describing-function equivalent C_eq at
the estimated amplitude of p_s - p_r (`model.describing`), and every matrix that depends on it
is tabulated per configuration on one grid and interpolated.

- the amplitude: dp_hat = (pi / 2) times the low-pass of |p_s - p_r| of the observer's
  updated state, `low_pass`. With a time constant of several periods that is the tone's
  amplitude (the mean of |sin| is 2 / pi) and C_eq the describing function proper; with the
  default 0.03 s (shorter than the 0.2-1 s periods of the rig's tones) dp_hat follows
  (pi / 2) |p_s - p_r| within the cycle, and C_eq is a quasi-instantaneous equivalent of the
  line law. The short one is the default because the amplitude changes about tenfold at a
  move, and a slow estimate put the old line's model into y_hat for a second (docs/laws.md,
  "The observer's amplitude time constant");
- the grid: uniform in u = (dp_hat / dp_max)^(1/4) on [0, 1] (C_eq changes fastest at small
  dp_hat; two square roots on the target), dp_max the static absolute pressure, `coordinate`;
- the table: one linear `casadi.interpolant` over one axis on which configuration c's segment
  follows c - 1's, x = u + c (1 + h) (uniform: no search), `table`.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

POINTS = 16  # grid points per configuration


def grid(points: int = POINTS) -> np.ndarray:
    """The grid's u values of one configuration."""
    return np.linspace(0.0, 1.0, points)


def dp_at(u: float, dp_max: float) -> float:
    """The pressure-difference amplitude (Pa) of grid coordinate u."""
    return u**4 * dp_max


def dp_max(rig) -> float:
    """The amplitude of u = 1: the static absolute pressure (Pa)."""
    return rig.file.rig.atmospheric_pressure + rig.static_gauge_pressure


def alpha(dt: float, time_constant: float) -> float:
    """The low-pass coefficient per sample."""
    return min(1.0, dt / time_constant)


def low_pass(dpa, p_s, p_r, a: float):
    """The next low-passed |p_s - p_r| (Pa; p_s, p_r in Pa, SX)."""
    return dpa + a * (ca.fabs(p_s - p_r) - dpa)


def coordinate(dpa, dp_max_: float):
    """u of the low-passed |p_s - p_r| dpa (SX), clamped to the grid."""
    return ca.sqrt(ca.sqrt(ca.fmin(0.5 * math.pi * dpa / dp_max_, 1.0)))


def table(name: str, values: np.ndarray, points: int, n_configs: int) -> ca.Function:
    """The interpolant of values (rows: the tabulated entries; columns: points x
    configurations, configuration-major); evaluate at `at(u, c)`."""
    h = 1.0 / (points - 1)
    return ca.interpolant(name, "linear", [h * np.arange(points * n_configs)],
                          np.asarray(values).ravel(order="F"), {"lookup_mode": ["exact"]})


def at(u, config, points: int):
    """The table's axis coordinate of u in configuration `config` (SX or number)."""
    return u + config * (1.0 + 1.0 / (points - 1))
