"""The two-parameter line law and its describing-function equivalent restriction.

A physical line (model/flow.py) is summarised for a controller by dp = R_l Q + R_q Q|Q| (Q the
volume flow at the mean pressure, R T mdot / p_mean), inverted in closed form
Q = 2 dp / (R_l + sqrt(R_l^2 + 4 R_q |dp|)). For a harmonic flow Q = Q_hat sin(w t) the first
harmonic of Q|Q| is (8 / (3 pi)) Q_hat Q, so the line acts on the fundamental like a laminar
restriction (Eq. 2, C_r = Q / dp) of

    C_eq(Q_hat) = 1 / (R_l + 8/(3 pi) R_q Q_hat)          (m^5/(N s))
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np
import sympy as sp

from ..symbolic import sympy_to_casadi
from .flow import R_AIR, Connection

theta, Q_hat, R_l, R_q = sp.symbols("theta Q_hat R_l R_q", positive=True)


def first_harmonic_factor() -> sp.Expr:
    """(1/pi) int_0^2pi sin|sin| sin dtheta: the fundamental of Q|Q| per Q_hat^2 (= 8/(3 pi))."""
    half = sp.integrate(sp.sin(theta) ** 3, (theta, 0, sp.pi))  # |sin| sin = sin^2 on (0, pi)
    return sp.simplify(2 * half / sp.pi)


def equivalent_restriction() -> sp.Expr:
    """C_eq(Q_hat) = 1 / (R_l + 8/(3 pi) R_q Q_hat)."""
    return 1 / (R_l + first_harmonic_factor() * R_q * Q_hat)


def line_volume_flow(conn: Connection, p_mean: float, mu: float, temperature: float,
                     dp: np.ndarray) -> np.ndarray:
    """Q = R T mdot / p_mean (m^3/s) of the physical line `conn` at the pressure differences dp
    (Pa, about the mean pressure), by its own law (`model.flow`)."""
    RT = R_AIR * temperature
    pa, pb = ca.SX.sym("pa"), ca.SX.sym("pb")
    f = ca.Function("q", [pa, pb], [RT * conn.mass_flow(pa, pb, RT, mu) / p_mean])
    dp = np.asarray(dp, float)
    return np.array(f.map(len(dp))(p_mean + dp / 2, p_mean - dp / 2)).ravel()


def fit_line_law(conn: Connection, p_mean: float, mu: float, temperature: float,
                 dp_min: float = 1.0, dp_max: float = 5e4) -> tuple[float, float, float]:
    """(R_l, R_q, worst relative flow error) of the least-squares two-parameter law over
    dp_min..dp_max (log-spaced, relative weights) at the mean pressure, both directions."""
    dp = np.geomspace(dp_min, dp_max, 60)
    q = line_volume_flow(conn, p_mean, mu, temperature, dp)
    A = np.column_stack([q, q * np.abs(q)]) / dp[:, None]
    (rl, rq), *_ = np.linalg.lstsq(A, np.ones(len(dp)), rcond=None)
    secant = sp.lambdify(dp_hat, line_secant().subs({R_l: rl, R_q: rq}), "numpy")
    q_law = dp * secant(dp)  # the fitted law's flow (`line_secant`)
    return float(rl), float(rq), float(np.max(np.abs(q_law / q - 1)))


dp_hat = sp.Symbol("dp_hat", positive=True)


@functools.lru_cache(maxsize=1)
def equivalent_restriction_at_pressure() -> sp.Expr:
    """C_eq as a function of the amplitude dp_hat of the pressure difference across the line:
    the positive root of C = C_eq(Q_hat = C dp_hat), i.e. of k R_q dp_hat C^2 + R_l C - 1 = 0
    (k = 8 / (3 pi)), derived here: C = 2 / (R_l + sqrt(R_l^2 + 4 k R_q dp_hat)); R_q = 0 gives
    1 / R_l (the laminar restriction of Eq. 2)."""
    C = sp.Symbol("C", positive=True)
    roots = sp.solve(sp.Eq(C, equivalent_restriction().subs(Q_hat, C * dp_hat)), C)
    (root,) = [r for r in roots if r.subs({R_l: 1, R_q: 1, dp_hat: 1}).evalf() > 0]
    # rationalised: the form without cancellation as R_q dp_hat -> 0 (float32 on the board)
    k = first_harmonic_factor()
    closed = 2 / (R_l + sp.sqrt(R_l**2 + 4 * k * R_q * dp_hat))
    if sp.simplify(root - closed) != 0:  # the derivation's own check (not an assert: -O)
        raise ArithmeticError(f"C_eq: the fixed point's root {root} is not {closed}")
    return closed


@functools.lru_cache(maxsize=1)
def line_secant() -> sp.Expr:
    """Q / dp of the line law dp = R_l Q + R_q Q|Q| at |dp| = dp_hat (its flow is odd in dp):
    the positive root of R_q Q^2 + R_l Q - dp = 0, derived here, per dp, rationalised:
    2 / (R_l + sqrt(R_l^2 + 4 R_q |dp|)); R_q = 0 gives 1 / R_l (Eq. 2's restriction). The
    quasi-static flow the observer predicts with on a physical line (`control.observer`)."""
    Qs = sp.Symbol("Q", positive=True)
    roots = sp.solve(sp.Eq(R_l * Qs + R_q * Qs**2, dp_hat), Qs)
    (root,) = [r for r in roots if r.subs({R_l: 1, R_q: 1, dp_hat: 1}).evalf() > 0]
    closed = 2 / (R_l + sp.sqrt(R_l**2 + 4 * R_q * dp_hat))
    if sp.simplify(root / dp_hat - closed) != 0:  # the derivation's own check
        raise ArithmeticError(f"line law: the root {root} is not dp_hat {closed}")
    return closed


@functools.lru_cache(maxsize=64)
def _c_eq_function(rl: float, rq: float) -> ca.Function:
    d = ca.SX.sym("dp")
    return ca.Function("C_eq", [d], [sympy_to_casadi(equivalent_restriction_at_pressure(),
                                                     {R_l: rl, R_q: rq, dp_hat: d})])


@dataclass(frozen=True)
class LineLaw:
    """dp = R_l Q + R_q Q|Q| of one line (Pa, m^3/s at the static pressure): fitted to the
    physical law (`fit_line_law`), or Eq. (2) for a laminar pipe (R_l = 1 / C_r, R_q = 0)."""

    R_l: float
    R_q: float

    @property
    def small_signal(self) -> float:
        """The restriction as dp -> 0 (m^5/(N s))."""
        return 1.0 / self.R_l

    @property
    def nonlinear(self) -> bool:
        return self.R_q > 0.0

    def secant(self, dp_abs):
        """Q / dp at |dp| = dp_abs (SX; Pa): the line's quasi-static law (`line_secant`)."""
        return sympy_to_casadi(line_secant(), {R_l: self.R_l, R_q: self.R_q, dp_hat: dp_abs})

    def C_eq(self, dp_amplitude):
        """C_eq at the pressure-difference amplitude dp_amplitude (Pa; CasADi SX, or numbers /
        numpy arrays: then a numpy array), from `equivalent_restriction_at_pressure`."""
        if isinstance(dp_amplitude, (ca.SX, ca.MX)):
            return sympy_to_casadi(equivalent_restriction_at_pressure(),
                                   {R_l: self.R_l, R_q: self.R_q, dp_hat: dp_amplitude})
        f = _c_eq_function(self.R_l, self.R_q)
        a = np.asarray(dp_amplitude, float)
        return np.array(f(a.ravel()[None, :] if a.ndim else a)).reshape(a.shape)


def line_laws(rig) -> tuple:
    """The LineLaw of every pipe of the rig, at the static absolute pressure and the air
    temperature: fitted for a physical line, Eq. (2) for a laminar one."""
    f = rig.file.rig
    p_mean = f.atmospheric_pressure + rig.static_gauge_pressure
    out = []
    for p in rig.pipes:
        if p.connection is None:
            out.append(LineLaw(1.0 / p.restriction, 0.0))
        else:
            rl, rq, _ = fit_line_law(p.connection, p_mean, f.air_viscosity, f.temperature)
            out.append(LineLaw(rl, rq))
    return tuple(out)
