"""The two-parameter line law and its describing-function equivalent restriction.

A physical line (model/flow.py) is summarised for a controller by dp = R_l Q + R_q Q|Q| (Q the
volume flow at the mean pressure, R T mdot / p_mean), inverted in closed form
Q = 2 dp / (R_l + sqrt(R_l^2 + 4 R_q |dp|)). For a harmonic flow Q = Q_hat sin(w t) the first
harmonic of Q|Q| is (8 / (3 pi)) Q_hat Q, so the line acts on the fundamental like a laminar
restriction (Eq. 2, C_r = Q / dp) of

    C_eq(Q_hat) = 1 / (R_l + 8/(3 pi) R_q Q_hat)          (m^5/(N s))
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import sympy as sp

from .flow import R_AIR, Connection

theta, Q_hat, R_l, R_q = sp.symbols("theta Q_hat R_l R_q", positive=True)


def first_harmonic_factor() -> sp.Expr:
    """(1/pi) int_0^2pi sin|sin| sin dtheta: the fundamental of Q|Q| per Q_hat^2 (= 8/(3 pi))."""
    half = sp.integrate(sp.sin(theta) ** 3, (theta, 0, sp.pi))  # |sin| sin = sin^2 on (0, pi)
    return sp.simplify(2 * half / sp.pi)


def equivalent_restriction() -> sp.Expr:
    """C_eq(Q_hat) = 1 / (R_l + 8/(3 pi) R_q Q_hat)."""
    return 1 / (R_l + first_harmonic_factor() * R_q * Q_hat)


def fit_line_law(conn: Connection, p_mean: float, mu: float, temperature: float,
                 dp_min: float = 1.0, dp_max: float = 5e4) -> tuple[float, float, float]:
    """(R_l, R_q, worst relative flow error) of the least-squares two-parameter law over
    dp_min..dp_max (log-spaced, relative weights) at the mean pressure, both directions."""
    RT = R_AIR * temperature
    pa, pb = ca.SX.sym("pa"), ca.SX.sym("pb")
    f = ca.Function("q", [pa, pb], [RT * conn.mass_flow(pa, pb, RT, mu) / p_mean])
    dp = np.geomspace(dp_min, dp_max, 60)
    q = np.array(f.map(len(dp))(p_mean + dp / 2, p_mean - dp / 2)).ravel()
    A = np.column_stack([q, q * np.abs(q)]) / dp[:, None]
    (rl, rq), *_ = np.linalg.lstsq(A, np.ones(len(dp)), rcond=None)
    q_law = 2 * dp / (rl + np.sqrt(rl**2 + 4 * rq * dp))
    return float(rl), float(rq), float(np.max(np.abs(q_law / q - 1)))
