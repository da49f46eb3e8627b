"""The nonlinear rig model: Eq. (1), corrected (ERRATA 1, 4, 5).

States (x, v, p_s, p_r): sprung-mass displacement from static equilibrium and velocity, absolute
spring and reservoir pressures. Inputs (y, ydot): base excitation and its rate. The air spring is
described by A_s(z) and V_s(z), undefined functions until `with_characteristic` substitutes a curve.

    z      = z_0 + x - y                                   air-spring height
    Q      = C_r/2 ((p_r - p_0)^2 - (p_s - p_0)^2)         pipe flow, Hagen-Poiseuille (Eq. 2), R T mdot
    p_s'   = n/V_s(z) (Q - (p_s - p_0) V_s'(z) z')         Eq. (1) line 1 (n = polytropic exponent)
    p_r'   = -n/V_r Q                                      Eq. (1) line 2
    M x''  = (p_s - p_atm) A_s(z) - c_s z' - M g           Eq. (1) line 3 in force form (ERRATA 1)

p_0 is the gas-law pressure datum: 0 for absolute pressure (physical), p_atm for the paper's
literal gauge reading (ERRATA 4). The force always uses gauge pressure p_s - p_atm.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import symbols as S


@dataclass(frozen=True)
class NonlinearModel:
    """Eq. (1), corrected: the symbolic right-hand side and the expressions it is built from."""

    rhs: sp.Matrix  # d/dt (x, v, p_s, p_r)
    height: sp.Expr  # z(x, y)
    height_rate: sp.Expr  # z'
    force: sp.Expr  # f: force of the air spring on the sprung mass (gauge pressure x area)
    flow: sp.Expr  # Q = R T mdot, from reservoir into spring
    states: tuple = S.STATES
    inputs: tuple = S.INPUTS

    def with_characteristic(self, area: sp.Lambda, volume: sp.Lambda) -> "NonlinearModel":
        """Replace A_s(z), V_s(z) by concrete curves (sympy Lambdas of one variable)."""
        rep = {S.A_s: area, S.V_s: volume}

        def sub(e):
            return e.subs(rep).doit()

        return NonlinearModel(rhs=sub(self.rhs), height=self.height, height_rate=self.height_rate,
                              force=sub(self.force), flow=self.flow)

    def force_rate(self) -> sp.Expr:
        """df/dt along trajectories (with c_s = 0): the right side the paper's Eq. (1) line 3 prints."""
        f = self.force.subs(S.c_s, 0)
        grad = sp.Matrix([f]).jacobian(sp.Matrix(self.states))
        return sp.expand((grad * self.rhs)[0] + sp.diff(f, S.y) * S.ydot)


def flow_term(C_r: sp.Expr, p_up: sp.Expr, p_down: sp.Expr, p_0: sp.Expr = S.p_0) -> sp.Expr:
    """Q = C_r/2 ((p_up - p_0)^2 - (p_down - p_0)^2): isothermal Hagen-Poiseuille, R T mdot (Eq. 1-2)."""
    return C_r / 2 * ((p_up - p_0) ** 2 - (p_down - p_0) ** 2)


def nonlinear_model(flow: sp.Expr | None = None) -> NonlinearModel:
    """Build Eq. (1), corrected, with general A_s(z), V_s(z).

    flow: Q = R T mdot from reservoir into spring; default Eq. (2) with C_r (`flow_term`), or
    e.g. the symbol S.Q for a physical connection law (`model.flow`) substituted later."""
    zeta = S.z_0 + S.x - S.y
    zeta_dot = S.v - S.ydot
    Vs = S.V_s(zeta)
    dVs = sp.diff(S.V_s(S.z), S.z).subs(S.z, zeta)
    Q = flow_term(S.C_r, S.p_r, S.p_s) if flow is None else flow
    dps = S.n / Vs * (Q - (S.p_s - S.p_0) * dVs * zeta_dot)
    dpr = -S.n / S.V_r * Q
    f = (S.p_s - S.p_atm) * S.A_s(zeta) - S.c_s * zeta_dot
    dv = f / S.M - S.g
    return NonlinearModel(rhs=sp.Matrix([S.v, dv, dps, dpr]), height=zeta, height_rate=zeta_dot,
                          force=f, flow=Q)


def taylor_characteristic() -> tuple[sp.Lambda, sp.Lambda]:
    """A_s, V_s written as value + slope at z_0 + an arbitrary second-order remainder.

    Substituted before linearising, this makes A_s(z0) = A_s_st, A_s'(z0) = lambda, V_s(z0) =
    V_s_st, V_s'(z0) = kappa exactly, for any curve (the remainder functions drop out of the
    Jacobian).
    """
    zeta = sp.Dummy("zeta")
    r_a, r_v = sp.Function("R_A"), sp.Function("R_V")
    area = sp.Lambda(zeta, S.A_st + S.lam * (zeta - S.z_0) + r_a(zeta) * (zeta - S.z_0) ** 2)
    volume = sp.Lambda(zeta, S.V_st + S.kappa * (zeta - S.z_0) + r_v(zeta) * (zeta - S.z_0) ** 2)
    return area, volume
