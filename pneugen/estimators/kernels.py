"""From derived relations to window kernels, and the per-window estimate (shared by both
realisations: the numpy reference and the CasADi step).

A relation R(m, nu) of `derive.relation` is the modulating-function identity for
phi_(m,nu)(tau) = tau^m (T - tau)^(nu-1) / (nu-1)!: it vanishes to order m at the window start
and nu - 1 at the window end. With nu = a + 1 fixed and m = a, a+1, ..., a+P-1, linear
combinations of the P relations realise any modulating function u^a (1-u)^a q(u) with deg q < P;
we take q = the shifted Legendre polynomials P_j(2u - 1) (j = 0..P-1): for the harmonic that is a
symmetric and an antisymmetric kernel, an in-phase/quadrature pair whose least-squares
combination never has a vanishing denominator, whatever the phase of the signal in the window.

Evaluated over a window of length L, each functional is F = L^(d+1) int_0^1 k(u) y(uL) du, and
int_0^1 u^j y(uL) du = lambda^-(j+1) mu_j with the chain moments mu_j = (1/N) sum_i (i/N)^j y_i
(N the chain's planned length in samples, lambda = (n - 1)/N, n samples so far). The estimator
keeps the moments unnormalised (sum_i (i/N)^j y_i) and drops the common factor: its functionals
are N lambda times the integrals, which changes neither the LS solution nor rho. The unknowns
come out in window units (theta_i L^e_i) and are scaled back.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import sympy as sp

from . import derive as D


@dataclass(frozen=True)
class KernelDesign:
    """Window kernels of an estimator: P equations, columns = unknowns + right-hand side."""

    kind: str
    unknowns: tuple[str, ...]
    a: int  # kernels vanish to order a at both window ends
    P: int  # number of equations
    kernels: tuple  # kernels[eq][col]: np.ndarray of polynomial coefficients in u, lowest first
    scale: tuple[int, ...]  # theta_col = vartheta_col / L^scale[col]
    relations: tuple  # the derived relations used (for the record and the tests)
    ends: tuple = ()  # ends[eq][col] = (k(0), k(1)), exact (from the sympy kernels)
    # kernels with a known parameter r (the local chirp's relative rate): kernels[eq][col] + r
    # rate_kernels[eq][col] (every column is linear in r); empty without one
    rate_kernels: tuple = ()
    rate_ends: tuple = ()
    # rate_plan[eq][col]: () to evaluate rate_kernels[eq][col] from the moments, or
    # ((coefficient, part, eq', col'), ...): the exact combination of functionals computed before it
    # (part 0: kernels, 1: rate_kernels) that it equals (cheaper; `_combination_plan`)
    rate_plan: tuple = ()

    def unknown_kernel_energy(self) -> float:
        """sum over equations and unknowns of int_0^1 k(u)^2 du: white noise of variance s2 on
        n samples puts about s2 / n times this (x lambda^2) into the unknowns' functionals."""
        total = 0.0
        for row in self.kernels:
            for k in row[:-1]:
                sq = np.polynomial.polynomial.polymul(k, k)
                total += float(np.sum(sq / np.arange(1, len(sq) + 1)))
        return total

    def rhs_kernel_energy(self) -> float:
        """sum over equations of int_0^1 k(u)^2 du of the right-hand side's kernels (for the
        harmonic and the local chirp -phi'': the curvature, which carries the frequency)."""
        total = 0.0
        for row in self.kernels:
            sq = np.polynomial.polynomial.polymul(row[-1], row[-1])
            total += float(np.sum(sq / np.arange(1, len(sq) + 1)))
        return total

    @property
    def used_moments(self) -> tuple[int, ...]:
        """Indices j of the moments some kernel uses (the others need not be accumulated)."""
        return tuple(sorted({j for rows in (self.kernels, self.rate_kernels) for row in rows
                             for k in row for j, c in enumerate(k) if c != 0.0}))

    @property
    def needs_end_values(self) -> bool:
        """True if some kernel is non-zero at a window end (trapezoid corrections needed)."""
        return any(k0 != 0.0 or k1 != 0.0 for ends in (self.ends, self.rate_ends)
                   for row in ends for k0, k1 in row)

    def end_values(self) -> tuple:
        """(k(0), k(1)) per kernel: the trapezoid rule's end corrections (exact zeros stay zero)."""
        return self.ends


def _poly_u(expr: sp.Expr) -> np.ndarray:
    if expr == 0:
        return np.zeros(1)
    p = sp.Poly(sp.expand(expr), D.u)
    deg = p.degree()
    return np.array([float(p.coeff_monomial(D.u**j)) for j in range(deg + 1)])


def _homogeneous_degree(F: D.Functional) -> int:
    degs = {a - 1 + b if a >= 1 else b for (a, b) in F.terms}
    if len(degs) != 1:
        raise ValueError(f"functional not homogeneous in time: {F.terms}")
    return degs.pop()


def _modulating(a: int, j: int) -> sp.Expr:
    """u^a (1 - u)^a P_j(2u - 1) / a!: the j-th modulating function (shifted Legendre)."""
    return sp.expand(D.u**a * (1 - D.u) ** a * sp.legendre(j, 2 * D.u - 1) / sp.factorial(a))


def _local_chirp_design(a: int, P: int, blind: bool = False) -> KernelDesign:
    """The local chirp's kernels (`derive.local_chirp_annihilator`, unknown (w L)^2, known r L),
    by parts (`derive.modulated_kernels`) with the modulating functions of the harmonic design:
    the r^0 part is exactly the harmonic design's kernels (a test checks it)."""
    ann = D.local_chirp_annihilator()
    if blind:
        ann = D.constant_blind(ann)
    if a < ann.order:
        raise ValueError(f"local chirp: kernels must vanish to order >= {ann.order} (got a = {a})")
    (r,) = ann.known
    rows, ends, rrows, rends = [], [], [], []
    exact = {}  # (part, eq, col) -> sympy kernel
    for j in range(P):
        cols = D.modulated_kernels(ann, _modulating(a, j))
        row, end, rrow, rend = [], [], [], []
        for col, k in enumerate(cols):
            k = sp.expand(k)
            k0, k1 = k.coeff(r, 0), k.coeff(r, 1)
            if sp.expand(k - k0 - r * k1) != 0:
                raise ValueError("local chirp kernels must be linear in r")
            for part, (kp, out, oend) in enumerate(((k0, row, end), (k1, rrow, rend))):
                exact[(part, j, col)] = kp
                out.append(_poly_u(kp))
                oend.append((float(kp.subs(D.u, 0)), float(kp.subs(D.u, 1))))
        rows.append(tuple(row))
        ends.append(tuple(end))
        rrows.append(tuple(rrow))
        rends.append(tuple(rend))
    return KernelDesign("local_chirp", tuple(str(x) for x in ann.unknowns), a, P, tuple(rows),
                        (2,), (), tuple(ends), tuple(rrows), tuple(rends),
                        _combination_plan(exact, P, len(cols)))


def _combination_plan(exact: dict, P: int, ncols: int) -> tuple:
    """For each rate kernel (in order), the exact rational combination of the functionals
    already computed (every kernel of part 0, and the rate kernels evaluated from the moments)
    that equals it, if that costs fewer operations than its own dot product with the moments;
    else () (evaluated from the moments, and available to the later ones). The kernels are
    polynomials of bounded degree, so with P equations of 2 columns many are combinations of
    the others (for the local chirp e.g. 3 u^a (1-u)^a (u - 1/2) P_j is a combination of the
    neighbouring Legendre kernels)."""
    def vec(k):
        p = sp.Poly(k, D.u) if k != 0 else None
        deg = p.degree() if p is not None else 0
        return [p.coeff_monomial(D.u**i) if p is not None else 0 for i in range(deg + 1)]

    def cost(n_terms, ones=0):  # n products (minus the unit coefficients) and n - 1 sums
        return max(n_terms, 1) - ones + max(n_terms - 1, 0)

    avail = [(0, e, c) for e in range(P) for c in range(ncols)]
    plan = []
    for e in range(P):
        row = []
        for c in range(ncols):
            target = vec(exact[(1, e, c)])
            vecs = [vec(exact[key]) for key in avail]
            n = max(len(target), *(len(v) for v in vecs))
            A = sp.Matrix([[v[i] if i < len(v) else 0 for v in vecs] for i in range(n)])
            bvec = sp.Matrix([target[i] if i < len(target) else 0 for i in range(n)])
            combo = None
            try:
                sol, params = A.gauss_jordan_solve(bvec)
                if params.shape[0] == 0:  # unique (the available functionals are independent)
                    combo = [(sol[i], avail[i]) for i in range(len(avail)) if sol[i] != 0]
            except ValueError:  # not in their span
                pass
            direct = cost(sum(1 for x in target if x != 0), sum(1 for x in target if x == 1))
            if combo is not None and cost(len(combo), sum(1 for q, _ in combo if q == 1)) < direct:
                row.append(tuple((float(q), *key) for q, key in combo))
            else:
                row.append(())
                avail.append((1, e, c))
        plan.append(tuple(row))
    return tuple(plan)


@functools.cache
def design(kind: str, a: int, P: int, blind: bool = False) -> KernelDesign:
    """Kernels for `kind` ("harmonic" | "chirp" | "local_chirp"): P equations with vanishing
    order a; blind: of the annihilator of the signal plus any constant
    (`derive.constant_blind`)."""
    if kind == "local_chirp":
        return _local_chirp_design(a, P, blind)
    ann = {"harmonic": D.harmonic_annihilator, "chirp": D.chirp_annihilator}[kind]()
    if blind:
        ann = D.constant_blind(ann)
    if a < ann.order:
        raise ValueError(f"{kind}: kernels must vanish to order >= {ann.order} (got a = {a})")
    nu = a + 1
    rels = [D.relation(ann, a + i, nu) for i in range(P)]
    # R(m, nu) is int_0^T phi (ODE expression) dtau = 0 with the modulating function
    # phi_m = (-tau)^m (T - tau)^(nu-1) / (nu-1)!  (inverse Laplace of s^-nu d^m/ds^m). The target
    # u^a (1-u)^a q_j(u) / a! = sum_i c_ji u^(a+i) (1-u)^a / a! is sum_i c_ji (-1)^(a+i) phi_(a+i).
    rows, ends = [], []
    for j in range(P):
        q = sp.expand(sp.legendre(j, 2 * D.u - 1))
        coeffs = [q.coeff(D.u, i) for i in range(P)]
        cols, end = [], []
        for col in range(len(ann.unknowns) + 1):
            k = 0
            for i, c in enumerate(coeffs):
                F = rels[i].lhs[col] if col < len(ann.unknowns) else rels[i].rhs
                if not F.strictly_proper or F.poly:
                    raise ValueError("kernel relations must be strictly proper, without ICs")
                k += c * (-1) ** (a + i) * D.kernel_in_u(F)
            cols.append(_poly_u(k))
            end.append((float(sp.expand(k).subs(D.u, 0)), float(sp.expand(k).subs(D.u, 1))))
        rows.append(tuple(cols))
        ends.append(tuple(end))
    # theta_col F_col = F_rhs with F of time degree d: vartheta = theta L^(d_col - d_rhs)
    d_rhs = _homogeneous_degree(rels[0].rhs)
    scale = tuple(_homogeneous_degree(F) - d_rhs for F in rels[0].lhs)
    return KernelDesign(kind, tuple(str(x) for x in ann.unknowns), a, P, tuple(rows), scale,
                        tuple(rels), tuple(ends))


# ------------------------------------------------------------------ backend-neutral formulas
class NumpyOps:
    where = staticmethod(np.where)
    sqrt = staticmethod(np.sqrt)
    fmax = staticmethod(np.maximum)
    fmin = staticmethod(np.minimum)
    fabs = staticmethod(np.abs)
    floor = staticmethod(np.floor)

    @staticmethod
    def land(a, b):
        return np.logical_and(a, b)

    @staticmethod
    def lor(a, b):
        return np.logical_or(a, b)

    @staticmethod
    def lnot(a):
        return np.logical_not(a)


def scaled_moments(used, mu, inv_lam) -> dict:
    """lambda^-j mu_j for the used j (the common factor 1/lambda is dropped: every use of the
    functionals is scale invariant)."""
    scaled = {}
    p = 1.0
    for j in range(max(used) + 1):
        if j > 0:
            p = inv_lam if j == 1 else p * inv_lam
        if j in used:
            scaled[j] = mu[j] if j == 0 else p * mu[j]
    return scaled


def functionals(des: KernelDesign, scaled: dict, y_start, y_now, half_du, ops=NumpyOps,
                rate: bool = False):
    """G[eq][col] = c int_0^1 k(u) y du from the scaled moments (`scaled_moments`), trapezoid end
    corrections included; c is the common factor the moments carry (rectangle sums of
    k(u_i) y_i with weight c du): half_du = c du / 2 (0.5 for the estimator's unnormalised
    moments, 1/(2N) for moments with a 1/N). The LS solution and rho do not depend on c.
    rate: the kernels' parts proportional to the known parameter (`rate_kernels`).
    """
    ends = des.rate_ends if rate else des.end_values()
    return [[_functional(k, ends[eq][col], scaled, y_start, y_now, half_du)
             for col, k in enumerate(row)]
            for eq, row in enumerate(des.rate_kernels if rate else des.kernels)]


def _functional(k, end, scaled: dict, y_start, y_now, half_du):
    """One kernel's functional from the scaled moments (see `functionals`)."""
    acc = 0.0
    for j, c in enumerate(k):
        if c == 1.0:
            acc = acc + scaled[j]
        elif c != 0.0:
            acc = acc + c * scaled[j]
    k0, k1 = end
    if k0 != 0.0 or k1 != 0.0:
        acc = acc - half_du * (k0 * y_start + k1 * y_now)
    return acc


def solve_window(des: KernelDesign, G, ops=NumpyOps, tiny=1e-30):
    """Least squares over the P equations: (vartheta, rho, energy).

    rho = |G_x vartheta - g|^2 / |g|^2 in [0, 1] (0: the window is exactly the model; it is only
    compared with a small threshold, so it is not clamped);
    energy = trace of the normal matrix (a vanishing denominator shows as energy -> 0).
    """
    nu_ = len(des.unknowns)
    A = [[G[e][c] for c in range(nu_)] for e in range(des.P)]
    b = [G[e][nu_] for e in range(des.P)]
    bb = sum(b[e] * b[e] for e in range(des.P))
    if nu_ == 1:  # one unknown: the LS ratio itself (energy = its normal "matrix")
        M = sum(A[e][0] * A[e][0] for e in range(des.P))
        r = sum(A[e][0] * b[e] for e in range(des.P))
        x = r / ops.fmax(M, tiny)
        return [x], (bb - x * r) / ops.fmax(bb, tiny), M
    # normal equations
    M = [[sum(A[e][i] * A[e][j] for e in range(des.P)) for j in range(nu_)] for i in range(nu_)]
    r = [sum(A[e][i] * b[e] for e in range(des.P)) for i in range(nu_)]
    energy = sum(M[i][i] for i in range(nu_))
    x = _spd_solve(M, r, ops, tiny)
    # |A x - b|^2 = bb - x.r (at the LS solution)
    res = bb - sum(x[i] * r[i] for i in range(nu_))
    return x, res / ops.fmax(bb, tiny), energy


def rate_functionals(des: KernelDesign, G0, scaled: dict, y_start, y_now, half_du,
                     ops=NumpyOps):
    """The rate kernels' functionals (`functionals(..., rate=True)`), each either from the
    moments or as the exact combination of functionals computed before it (`rate_plan`)."""
    if not des.rate_plan:
        return functionals(des, scaled, y_start, y_now, half_du, ops, rate=True)
    G1 = [[None] * len(row) for row in des.rate_kernels]
    for e, row in enumerate(des.rate_plan):
        for c, combo in enumerate(row):
            if not combo:
                G1[e][c] = _functional(des.rate_kernels[e][c], des.rate_ends[e][c], scaled,
                                       y_start, y_now, half_du)
                continue
            acc = 0.0
            for q, part, e2, c2 in combo:
                v = (G0 if part == 0 else G1)[e2][c2]
                acc = acc + (v if q == 1.0 else q * v)
            G1[e][c] = acc
    return G1


def solve_window_rate(des: KernelDesign, G0, G1, r, ops=NumpyOps, tiny=1e-30):
    """One unknown with a known parameter r: least squares over the P equations of
    (G0 + r G1) (every column linear in r). Returns (vartheta, rho, energy, d vartheta / d r,
    rhs energy), rho and energy as in `solve_window`; the derivative is that of the LS solution
    at r; the rhs energy is sum b^2 (the right-hand side's functionals)."""
    if len(des.unknowns) != 1:
        raise ValueError("solve_window_rate: one unknown")
    A = [G0[e][0] + r * G1[e][0] for e in range(des.P)]
    b = [G0[e][1] + r * G1[e][1] for e in range(des.P)]
    M = sum(A[e] * A[e] for e in range(des.P))
    R = sum(A[e] * b[e] for e in range(des.P))
    bb = sum(b[e] * b[e] for e in range(des.P))
    inv_M = 1.0 / ops.fmax(M, tiny)
    x = R * inv_M
    # d/dr of R / M: (sum (A' b + A b') - x sum 2 A A') / M
    dR = sum(G1[e][0] * b[e] + A[e] * G1[e][1] for e in range(des.P))
    dM = sum(A[e] * G1[e][0] for e in range(des.P))
    dx = (dR - 2.0 * x * dM) * inv_M
    return x, (bb - x * R) / ops.fmax(bb, tiny), M, dx, bb


def _spd_solve(M, r, ops, tiny):
    """Cholesky solve of a small symmetric positive (semi)definite system, guarded."""
    n = len(r)
    Lm = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            acc = M[i][j]
            for k in range(j):
                acc = acc - Lm[i][k] * Lm[j][k]
            if i == j:
                Lm[i][i] = ops.sqrt(ops.fmax(acc, tiny))
            else:
                Lm[i][j] = acc / Lm[j][j]
    z = [0.0] * n
    for i in range(n):
        acc = r[i]
        for k in range(i):
            acc = acc - Lm[i][k] * z[k]
        z[i] = acc / Lm[i][i]
    x = [0.0] * n
    for i in reversed(range(n)):
        acc = z[i]
        for k in range(i + 1, n):
            acc = acc - Lm[k][i] * x[k]
        x[i] = acc / Lm[i][i]
    return x
