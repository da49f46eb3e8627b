"""Fixed-step implicit integration for the stiff rig plant, as a CasADi Function.

Why this method: with the wide pipe the pressure-equalisation pole is near 6 500 rad/s, while the
mass mode is at 14 rad/s with a damping ratio of about 0.001. An explicit scheme at 1 kHz is
unstable (h |lambda| = 6.5); backward Euler is stable but damps the 2.3 Hz mode numerically by
more than the physics does; the trapezoidal rule keeps the mass mode but rings on the pipe mode.
Alexander's three-stage SDIRK (order 3, L-stable, stiffly accurate) damps the pipe mode in one
step and adds a numerical damping of order (omega h)^4 to the mass mode: negligible. Each stage is
solved by a fixed number of Newton iterations with the exact Jacobian (CasADi), so the step is a
plain expression graph that maps, compiles and code-generates.

Inputs between the step's end points: the excitation by the cubic Hermite interpolant of
(y0, ydot0, y1, ydot1) (its derivative for ydot), the restriction linearly (valve ramps).
"""

from __future__ import annotations

import math

import casadi as ca

GAMMA = 0.43586652150845899942  # root of x^3 - 3x^2 + 3x/2 - 1/6 in (1/6, 1/2): L-stability
C = (GAMMA, (1 + GAMMA) / 2, 1.0)
B1 = -(6 * GAMMA**2 - 16 * GAMMA + 1) / 4
B2 = (6 * GAMMA**2 - 20 * GAMMA + 5) / 4
A = ((GAMMA, 0.0, 0.0), ((1 - GAMMA) / 2, GAMMA, 0.0), (B1, B2, GAMMA))


def hermite(s, h, y0, yd0, y1, yd1):
    """(y, ydot) of the cubic Hermite interpolant at fraction s of a step of length h."""
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
    y = h00 * y0 + h10 * h * yd0 + h01 * y1 + h11 * h * yd1
    yd = (d00 * y0 + d01 * y1) / h + d10 * yd0 + d11 * yd1
    return y, yd


def solve_nopivot(A, b):
    """x = A^-1 b by Gaussian elimination without pivoting (SX; no square roots). For
    I - h gamma J, whose diagonal dominates for the stiff pressure modes and which is close to the
    identity otherwise; far cheaper in the generated code than CasADi's QR-based solve."""
    n = A.shape[0]
    M = [[A[i, j] for j in range(n)] + [b[i]] for i in range(n)]
    for k in range(n):
        inv = 1.0 / M[k][k]
        for i in range(k + 1, n):
            f = M[i][k] * inv
            for j in range(k + 1, n + 1):
                M[i][j] = M[i][j] - f * M[k][j]
    x = [None] * n
    for i in reversed(range(n)):
        acc = M[i][n]
        for j in range(i + 1, n):
            acc = acc - M[i][j] * x[j]
        x[i] = acc / M[i][i]
    return ca.vertcat(*x)


def sdirk3_step(rhs: ca.Function, h: float, newton: int = 2, name: str = "sdirk3",
                fJ: ca.Function | None = None, sym=ca.SX) -> ca.Function:
    """One step of Alexander's SDIRK3 for dx/dt = rhs(x, u, p), u = (y, ydot), p a parameter
    vector (C_r, or the valve openings of a physical rig) interpolated linearly over the step.
    fJ: (x, u, p) -> (rhs, d rhs/dx) when the Jacobian is known in a cheaper form than by
    differentiating rhs (`model.plant.physical_plant_jacobian`). sym: ca.SX (one flat expression
    graph: inlines, maps, code-generates) or ca.MX (rhs and fJ stay calls: compact C for
    `sim.native`, the same operations).

    Returns F(x0, y0, yd0, y1, yd1, p0, p1) -> x1.
    """
    nx, npar = rhs.size1_in(0), rhs.size1_in(2)
    x0 = sym.sym("x0", nx)
    y0, yd0, y1, yd1 = (sym.sym(n) for n in ("y0", "yd0", "y1", "yd1"))
    p0, p1 = sym.sym("p0", npar), sym.sym("p1", npar)
    xs = ca.SX.sym("xs", nx)
    us = ca.SX.sym("us", 2)
    ps = ca.SX.sym("ps", npar)
    if fJ is None:
        f_expr = rhs(xs, us, ps)
        fJ = ca.Function("fJ", [xs, us, ps], [f_expr, ca.jacobian(f_expr, xs)])
    K = []
    Z = x0
    for i in range(3):
        y_i, yd_i = hermite(C[i], h, y0, yd0, y1, yd1)
        u_i = ca.vertcat(y_i, yd_i)
        p_i = p0 + C[i] * (p1 - p0)
        base = x0
        for j in range(i):
            base = base + h * A[i][j] * K[j]
        # predictor: the explicit extrapolation from the previous stage
        Z = base + h * GAMMA * (K[-1] if K else rhs(x0, ca.vertcat(y0, yd0), p0))
        for _ in range(newton):
            fz, Jz = fJ(Z, u_i, p_i)
            G = Z - base - h * GAMMA * fz
            Z = Z - solve_nopivot(sym.eye(nx) - h * GAMMA * Jz, G)
        K.append((Z - base) / (h * GAMMA))
    return ca.Function(name, [x0, y0, yd0, y1, yd1, p0, p1], [Z],
                       ["x0", "y0", "yd0", "y1", "yd1", "p0", "p1"], ["x1"])


def stability_function(z: complex) -> complex:
    """R(z) of the method (for the docs/tests: |R(-oo)| = 0, |R(i w h)| ~ 1 - O((w h)^4))."""
    import numpy as np

    Am = np.array(A)
    b = Am[-1]
    Iz = np.eye(3) - z * Am
    return complex(1 + z * b @ np.linalg.solve(Iz, np.ones(3)))


assert abs(GAMMA**3 - 3 * GAMMA**2 + 1.5 * GAMMA - 1 / 6) < 1e-15 and not math.isnan(B1)
