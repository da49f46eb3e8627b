"""Linearisation of the nonlinear model at the static point, and the transfer functions.

Everything here is derived from `nonlinear_model()` by Jacobians and Laplace algebra; nothing is
typed in. The results are compared with the paper's printed Eqs. (3)-(8) in the tests.

    Eq. (3): Laplace transform of the Jacobian system        -> `LinearModel.laplace_solution`
    Eq. (4): stiffness F/Z of the pneumatic element          -> `stiffness_tf`
    Eq. (5)-(7): K_AS, K_VS, K_VSR from the limits of F/Z    -> `stiffness_groups`
    Eq. (8): transmissibility X/Y                            -> `LinearModel.transmissibility`
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import symbols as S
from .nonlinear import NonlinearModel, nonlinear_model, taylor_characteristic


def operating_point() -> dict:
    """Static equilibrium: x = v = y = ydot = 0, p_s = p_r = p_atm + P_g (absolute)."""
    p_abs = S.p_atm + S.P_g
    return {S.x: 0, S.v: 0, S.y: 0, S.ydot: 0, S.p_s: p_abs, S.p_r: p_abs}


def _at_operating_point(expr):
    """Evaluate at the static point, and name the gas-law pressure P_gas = p_atm + P_g - p_0."""
    e = expr.subs(operating_point())
    return sp.expand(e.subs(S.p_0, S.p_atm + S.P_g - S.P_gas))


@dataclass(frozen=True)
class LinearModel:
    """d/dt xi = A xi + B (y, ydot); x = C xi. xi = deviations of (x, v, p_s, p_r)."""

    A: sp.Matrix
    B: sp.Matrix
    C: sp.Matrix
    force_gradient: sp.Matrix  # d f / d (x, v, p_s, p_r, y, ydot) at the static point

    def transmissibility(self) -> sp.Expr:
        """X/Y (Eq. 8): C (sI - A)^-1 (B_y + s B_ydot), as one cancelled rational function of s."""
        rhs = self.B[:, 0] + S.s * self.B[:, 1]
        sol = (S.s * sp.eye(4) - self.A).LUsolve(rhs)
        return sp.factor(sp.cancel((self.C * sol)[0]))

    def laplace_solution(self) -> dict:
        """Laplace transforms of the four states for input Y(s) = 1, zero initial conditions."""
        rhs = self.B[:, 0] + S.s * self.B[:, 1]
        sol = (S.s * sp.eye(4) - self.A).LUsolve(rhs)
        return {name: sp.cancel(sol[i]) for i, name in enumerate(("X", "V", "P_s", "P_r"))}

    def input_free_realization(self):
        """(A, B1, C, D1) with the ydot input removed: xi~ = xi - B_ydot y.

        d/dt xi~ = A xi~ + (A B_ydot + B_y) y,  x = C xi~ + C B_ydot y. Same transfer function.
        """
        b_y, b_yd = self.B[:, 0], self.B[:, 1]
        return self.A, self.A * b_yd + b_y, self.C, self.C * b_yd


def linearize(model: NonlinearModel | None = None) -> LinearModel:
    """Jacobian of Eq. (1) at the static point (A_s, V_s general; only value and slope survive)."""
    model = model or nonlinear_model()
    area, volume = taylor_characteristic()
    m = model.with_characteristic(area, volume)
    xs, us = sp.Matrix(m.states), sp.Matrix(m.inputs)
    A = _at_operating_point(m.rhs.jacobian(xs))
    B = _at_operating_point(m.rhs.jacobian(us))
    # the equilibrium removes gravity: (P_abs - p_atm) A_s_st = M g
    A, B = (sp.simplify(mat.subs(S.g, S.P_g * S.A_st / S.M)) for mat in (A, B))
    C = sp.Matrix([[1, 0, 0, 0]])
    fg = _at_operating_point(sp.Matrix([m.force]).jacobian(sp.Matrix([*m.states, *m.inputs])))
    return LinearModel(A=A, B=B, C=C, force_gradient=fg)


def stiffness_tf(lin: LinearModel) -> sp.Expr:
    """F/Z (Eq. 4): force on the mass per unit spring extension, base fixed (y = 0, so z = x).

    The pressures obey their two rows of the Jacobian driven by x and v = s X; the force is the
    linearised f = (p_s - p_atm) A_s(z) - c_s z'.
    """
    A_pp = lin.A[2:4, 2:4]
    drive = lin.A[2:4, 0] + S.s * lin.A[2:4, 1]
    P = (S.s * sp.eye(2) - A_pp).LUsolve(drive)
    fg = lin.force_gradient
    F = fg[0] + fg[1] * S.s + fg[2] * P[0] + fg[3] * P[1]
    return sp.factor(sp.cancel(F))


@dataclass(frozen=True)
class StiffnessGroups:
    """K_AS, K_VS, K_VSR, W, K_S, K as derived expressions of the rig parameters (Eqs. 4-7, 9)."""

    K_AS: sp.Expr
    K_VS: sp.Expr
    K_VSR: sp.Expr
    W: sp.Expr
    K_S: sp.Expr
    K: sp.Expr


def stiffness_groups(lin: LinearModel) -> StiffnessGroups:
    """Read the paper's stiffness groups off the derived stiffness F/Z (no damping, c_s = 0).

    K_S = -F/Z at s -> oo (pipe closed), K = -F/Z at s -> 0 (pipe open), K_AS = the part due to the
    area slope (-df/dz at constant pressure), K_VS = K_S - K_AS, K_VSR = K - K_AS (Eqs. 5-7), and
    W = the reservoir's pressure relaxation rate from its row of the Jacobian.
    """
    fz = stiffness_tf(LinearModel(lin.A.subs(S.c_s, 0), lin.B.subs(S.c_s, 0), lin.C,
                                  lin.force_gradient.subs(S.c_s, 0)))
    K_S = sp.simplify(-sp.limit(fz, S.s, sp.oo))
    K = sp.simplify(-fz.subs(S.s, 0))
    K_AS = sp.simplify(-lin.force_gradient[0])
    W = sp.simplify(-lin.A[3, 3])
    return StiffnessGroups(K_AS=K_AS, K_VS=sp.simplify(K_S - K_AS), K_VSR=sp.simplify(K - K_AS),
                           W=W, K_S=K_S, K=K)
