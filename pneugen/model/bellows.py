"""Bellows and guide forces beyond the paper's model: smooth Coulomb friction and elastic end stops.

Force on the sprung mass (N), z the air-spring height, z' its rate (sympy, then CasADi):

    f_b = -F_c tanh(z' / v_eps)                                  Coulomb friction, smoothed
          + k_stop s(z_min - z) - k_stop s(z - z_max)             bump stops at the valid range
          - c_stop z' (h(z_min - z) + h(z - z_max))               their damping
    s(d) = max(d, 0)^2 / (max(d, 0) + delta),  h(d) = max(d, 0) / (max(d, 0) + delta)

s is C1 (zero force and stiffness at first contact, k_stop d for d >> delta) and exactly zero
inside [z_min, z_max], so a rig without friction and stops keeps its numbers. The stops replace
stopping the run at the range (`sim.loop.height_violation`); the time on a stop is reported.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..symbolic import sympy_to_casadi

STOP_WIDTH = 1e-3  # m: delta, the contact length over which a stop's stiffness builds up

z, zd, F_c, v_eps, k_stop, c_stop, z_min, z_max = sp.symbols(
    "z zdot F_c v_eps k_stop c_stop z_min z_max", real=True)


def _pen(d):
    return sp.Max(d, 0)


def bellows_force() -> sp.Expr:
    """f_b(z, z'): friction and end stops on the sprung mass (module doc)."""
    lo, hi = _pen(z_min - z), _pen(z - z_max)
    spring = k_stop * (lo**2 / (lo + STOP_WIDTH) - hi**2 / (hi + STOP_WIDTH))
    damper = -c_stop * zd * (lo / (lo + STOP_WIDTH) + hi / (hi + STOP_WIDTH))
    return -F_c * sp.tanh(zd / v_eps) + spring + damper


def has_bellows(rig) -> bool:
    a = rig.file.air_spring
    return a.friction > 0 or a.stop_stiffness > 0


def bellows_force_ca(rig, height, height_rate, friction=None):
    """f_b of the rig (CasADi) at the air-spring height and its rate (friction: F_c instead of
    the file's, e.g. a symbol to calibrate)."""
    a, ch = rig.file.air_spring, rig.characteristic
    F = a.friction if friction is None else friction
    mp = {z: height, zd: height_rate, F_c: F, v_eps: a.friction_velocity,
          k_stop: a.stop_stiffness, c_stop: a.stop_damping, z_min: ch.z_min, z_max: ch.z_max}
    return sympy_to_casadi(bellows_force(), mp)


def time_on_stops(rig, t, x, y) -> float:
    """Seconds with the air-spring height outside the valid range (on a stop)."""
    ch = rig.characteristic
    hz = rig.z0 + np.asarray(x) - np.asarray(y)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    return float(np.count_nonzero((hz < ch.z_min) | (hz > ch.z_max)) * dt)
