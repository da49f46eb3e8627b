"""The algebraic estimators derived symbolically (Sec. 4): Laplace, IC elimination, s^-nu,
inversion, filter chains and kernels, checked against the printed Eqs. (12)-(19) and ERRATA 2, 3.
"""

import math

import numpy as np
import pytest
import sympy as sp

from pneugen.estimators import derive as D
from pneugen.estimators import growing as GR
from pneugen.estimators.kernels import design
from pneugen.model import paper
from pneugen.model import units as U
from pneugen import signals as SG

t, tau, T, s = D.t, D.tau, D.T, D.s
A, ph, w = sp.symbols("A phi w", positive=True)


# ------------------------------------------------------------------ harmonic (Eqs. 12-13)
def test_harmonic_laplace():
    L, IC = D.laplace(D.harmonic_annihilator())
    w2 = D.harmonic_annihilator().unknowns[0]
    assert sp.simplify(L - (s**2 + w2) * D.Y(s)) == 0
    y0, y1 = D.ic_symbols(2)
    assert sp.simplify(IC - (s * y0 + y1)) == 0


def test_eq13_derived_chain_and_the_printed_sign_erratum2():
    """R(m=2, nu=2): w^2 II(t^2 y) = -(t^2 y - 4 I(t y) + 2 II(y)); the print has +4 t y."""
    rel = D.relation(D.harmonic_annihilator(), 2, 2)
    n_chain, d_chain = D.filter_chain(rel.rhs), D.filter_chain(rel.lhs[0])
    printed_n, printed_d = paper.eq13_chains()
    assert d_chain.stage_inputs == printed_d  # the denominator chain is printed right
    assert n_chain.stage_inputs[0] == printed_n[0] and n_chain.stage_inputs[2] == printed_n[2]
    assert n_chain.stage_inputs[1] == -printed_n[1]  # ERRATA 2: x1' = x2 - 4 t y
    # the derived chain is exact for any tone; the printed one is not
    y = A * sp.sin(w * t + ph)
    n_val = D.chain_value(n_chain, y)
    d_val = D.chain_value(d_chain, y)
    assert sp.simplify(n_val - w**2 * d_val) == 0
    printed = D.chain_value(D.FilterChain(printed_n), y)
    vals = {A: 1, ph: 0.3, w: 2 * math.pi * 2, T: 0.4}
    printed_w2 = float((printed / d_val).subs(vals))
    assert abs(printed_w2 - (2 * math.pi * 2) ** 2) > 1.0


def test_low_pass_g_adds_two_integrations():
    """Eq. (12) applies G(s) = 1/s^2 to n and d: R(2, 4) is R(2, 2) with every depth + 2."""
    r2, r4 = (D.relation(D.harmonic_annihilator(), 2, nu) for nu in (2, 4))
    shift = lambda F: {(a + 2, b): c for (a, b), c in F.terms.items()}  # noqa: E731
    assert shift(r2.rhs) == r4.rhs.terms and shift(r2.lhs[0]) == r4.lhs[0].terms
    assert r4.rhs.strictly_proper and not r2.rhs.strictly_proper  # no point value left


@pytest.mark.parametrize("m,nu", [(2, 3), (2, 4), (3, 4), (4, 5)])
def test_harmonic_relations_are_exact(m, nu):
    rel = D.relation(D.harmonic_annihilator(), m, nu)
    y = A * sp.sin(w * tau + ph)
    assert rel.residual({rel.unknowns[0]: w**2}, y) == 0


def test_relation_is_the_modulating_function_identity():
    """R(m, nu) <=> int phi y'' + w^2 int phi y = 0 with phi = (-tau)^m (T - tau)^(nu-1)/(nu-1)!."""
    for m, nu in [(2, 3), (3, 4), (4, 4)]:
        rel = D.relation(D.harmonic_annihilator(), m, nu)
        phi = (-tau) ** m * (T - tau) ** (nu - 1) / sp.factorial(nu - 1)
        assert sp.expand(rel.lhs[0].kernel() - phi) == 0
        assert sp.expand(rel.rhs.kernel() + sp.diff(phi, tau, 2)) == 0


def test_ics_must_be_eliminated_or_kept():
    with pytest.raises(ValueError, match="does not eliminate"):
        D.relation(D.harmonic_annihilator(), 1, 3)
    with pytest.raises(ValueError, match="improper"):
        D.relation(D.harmonic_annihilator(), 2, 1)


# ------------------------------------------------------------------ chirp (Eqs. 14-19)
def test_eq16_printed_is_wrong_and_the_third_order_annihilator_is_exact_erratum3():
    p0, p1, p2 = D.phi0, D.phi1, D.phi2
    phi = p0 + p1 * t + p2 * t**2
    y = A * sp.sin(phi)
    dphi, ddphi = sp.diff(phi, t), sp.diff(phi, t, 2)
    corrected = sp.diff(y, t, 3) + dphi**2 * sp.diff(y, t) + 3 * dphi * ddphi * y
    assert sp.simplify(corrected) == 0
    assert sp.simplify(paper.eq16(y, t, dphi, ddphi)) != 0
    # and dimensions: y'' [m/s^2] + phi'^2 y' [m/s^3] do not add
    yd, ydd, om = sp.symbols("yd ydd om")
    dims = {ydd: U.length / U.time**2, yd: U.length / U.time, om: 1 / U.time}
    with pytest.raises(U.DimensionMismatch):
        U.dimension(ydd + om**2 * yd, dims)


def test_eq17_laplace_of_the_chirp_annihilator():
    ann = D.chirp_annihilator()
    L, IC = D.laplace(ann)
    p1s, p2s, p3s = ann.unknowns
    y0, y1, y2 = D.ic_symbols(3)
    printed = paper.eq17(D.Y(s), s, D.phi1, D.phi2, y0, y1, y2)
    ours = (L - IC).subs({p1s: D.phi1**2, p2s: D.phi1 * D.phi2, p3s: D.phi2**2})
    assert sp.simplify(sp.expand(ours - printed)) == 0


def test_eq18_initial_condition_unknowns():
    defs = D.ic_definitions(D.chirp_annihilator())
    y0, y1, y2 = D.ic_symbols(3)
    p1s = D.chirp_annihilator().unknowns[0]
    th = list(defs)  # theta_ic0, 1, 2 = the paper's theta_1, theta_2, theta_3
    assert sp.expand(defs[th[0]] - (y2 + p1s * y0)) == 0
    assert defs[th[1]] == y1 and defs[th[2]] == y0
    # for y = A sin(phi0 + phi1 t + phi2 t^2) they equal the printed right-hand forms
    phi = D.phi0 + D.phi1 * t + D.phi2 * t**2
    y = A * sp.sin(phi)
    ics = {y0: y.subs(t, 0), y1: sp.diff(y, t).subs(t, 0), y2: sp.diff(y, t, 2).subs(t, 0)}
    printed = paper.eq18(A, D.phi0, D.phi1, D.phi2)
    for k in range(3):
        val = defs[th[k]].subs(ics).subs(p1s, D.phi1**2)
        assert sp.simplify(val - printed[k]) == 0


@pytest.mark.parametrize("k", range(6))
def test_eq19_each_k_matches_the_derived_relation(k):
    """The paper's six equations are s^-5 d^k/ds^k of Eq. (17) with the ICs kept as unknowns."""
    ann = D.chirp_annihilator()
    L, IC = D.laplace(ann)
    p1s, p2s, p3s = ann.unknowns
    th_ic = sp.symbols("theta_ic0:3", real=True)
    ic_poly = th_ic[0] + th_ic[1] * s + th_ic[2] * s**2
    ours = s ** (-5) * sp.diff(L - ic_poly, s, k)
    theta = (th_ic[0], th_ic[1], th_ic[2], -p1s, 2 * p2s, -4 * p3s)
    printed = paper.eq19(D.Y(s), s, theta, k)
    # Eq. (19) is "theta-terms = s^3 Y terms", ours "L - IC = 0": the same up to the sign
    assert sp.simplify(sp.expand(ours + printed)) == 0
    rel = D.relation(ann, k, 5, keep_ics=True)
    assert rel.unknowns == (p1s, p2s, p3s, *th_ic)


def _gauss_legendre_integral(F: D.Functional, yfun, Tv, n=400):
    x, wq = np.polynomial.legendre.leggauss(n)
    tt = 0.5 * Tv * (x + 1)
    k = sp.lambdify((tau, T), F.kernel(), "numpy")
    val = 0.5 * Tv * np.sum(wq * np.asarray(k(tt, Tv)) * yfun(tt))
    if F.point() != 0:
        val += float(F.point().subs(T, Tv)) * yfun(np.array([Tv]))[0]
    return val + float(F.t_polynomial().subs(T, Tv)) if F.poly else val


def test_chirp_relations_are_exact_and_recover_phi():
    """Six relations (k = 0..5, nu = 5, ICs kept) on a noise-free chirp, integrated to machine
    precision: solving them gives phi1, phi2 to 1e-6 relative."""
    p0, p1, p2, Av, Tv = 0.7, 2 * math.pi * 1.0, 0.8, 1e-3, 1.5
    yfun = lambda tt: Av * np.sin(p0 + p1 * tt + p2 * tt**2)  # noqa: E731
    ann = D.chirp_annihilator()
    rows, rhs = [], []
    for k in range(6):
        rel = D.relation(ann, k, 5, keep_ics=True)
        row = []
        for F in rel.lhs:
            if F.poly:  # kept-IC columns are polynomials in T only
                row.append(float(F.t_polynomial().subs(T, Tv)))
            else:
                row.append(_gauss_legendre_integral(F, yfun, Tv))
        rows.append(row)
        rhs.append(_gauss_legendre_integral(rel.rhs, yfun, Tv))
    x = np.linalg.solve(np.array(rows), np.array(rhs))
    phi1 = math.sqrt(x[0])
    phi2 = x[1] / phi1
    assert phi1 == pytest.approx(p1, rel=1e-6)
    assert phi2 == pytest.approx(p2, rel=1e-6)
    assert x[2] == pytest.approx(p2**2, rel=1e-5)
    # the IC unknowns are the printed theta_1..3 (Eq. 18)
    assert x[3] == pytest.approx(2 * p2 * Av * math.cos(p0), rel=1e-6)
    assert x[5] == pytest.approx(Av * math.sin(p0), rel=1e-6)


# ------------------------------------------------------------------ the paper's estimators, numerically
def test_growing_harmonic_is_exact_on_a_clean_tone():
    """Eqs. (12)-(13) corrected, from t = 0: 1e-6 relative once sampled finely (the error is the
    trapezoid rule's, O(dt^2))."""
    for fs in (4000.0, 16000.0):
        sig = SG.harmonic(1e-3, 2.0, 0.5, fs, phase=0.4)
        tr = GR.run_harmonic(sig.y, fs)
        i = int(0.3 * fs)
        err = abs(tr.f_hat[i] / 2.0 - 1)
        if fs == 16000.0:
            assert err < 1e-6
        else:
            err4 = err
    assert err4 / err > 10  # second-order convergence


def test_growing_chirp_recovers_fig6_noise_free():
    sig = SG.fig6(fs=1000.0, duration=3.0)
    tr = GR.run_chirp(sig.y, 1000.0)
    assert tr.extra["phi1"][-1] == pytest.approx(0.5, rel=1e-3)
    assert tr.extra["phi2"][-1] == pytest.approx(0.25, rel=1e-3)
    assert tr.f_hat[-1] == pytest.approx(sig.f_true[-1], rel=1e-3)


def test_printed_sign_does_not_converge():
    """With the printed +4 t y the harmonic estimate is wrong at every time (ERRATA 2)."""
    sig = SG.harmonic(1e-3, 2.0, 1.0, 1000.0, phase=0.4)
    ts = sig.t
    y = sig.y
    # printed n = -(t^2 y + 4 I(t y) + 2 II(y)), d = II(t^2 y), each low-passed by G = 1/s^2
    I = lambda f: np.concatenate([[0], np.cumsum(0.5 * (f[1:] + f[:-1]) / 1000.0)])  # noqa: E731
    n = -(ts**2 * y + 4 * I(ts * y) + 2 * I(I(y)))
    d = I(I(ts**2 * y))
    with np.errstate(invalid="ignore", divide="ignore"):
        f_printed = np.sqrt(np.abs(I(I(n)) / I(I(d)))) / (2 * math.pi)
    sel = ts > 0.2
    assert np.median(np.abs(f_printed[sel] / 2 - 1)) > 0.05
    good = GR.run_harmonic(y, 1000.0).f_hat
    assert np.median(np.abs(good[sel] / 2 - 1)) < 1e-3


# ------------------------------------------------------------------ kernel design
@pytest.mark.parametrize("a,P", [(2, 2), (3, 2), (3, 3)])
def test_harmonic_kernels_are_legendre_modulated_and_rhs_is_minus_second_derivative(a, P):
    des = design("harmonic", a, P)
    u = D.u
    for j, row in enumerate(des.kernels):
        target = u**a * (1 - u) ** a * sp.legendre(j, 2 * u - 1) / sp.factorial(a)
        tc = np.array(sp.Poly(sp.expand(target), u).all_coeffs()[::-1], float)
        np.testing.assert_allclose(row[0][:len(tc)], tc, atol=1e-14)
        d2 = np.polynomial.polynomial.polyder(tc, 2)
        np.testing.assert_allclose(row[1][:len(d2)], -d2, atol=1e-12)
    assert des.scale == (2,)


def test_chirp_design_scales_and_rejects_low_order():
    des = design("chirp", 3, 4)
    assert des.scale == (2, 3, 4) and des.P == 4
    with pytest.raises(ValueError, match="order >= 3"):
        design("chirp", 2, 4)


# ------------------------------------------------------------------ the local chirp (windowed chirp kind)
def test_chirp_second_order_ode_is_exact():
    """phi' y'' - phi'' y' + phi'^3 y = 0 for y = A sin(phi0 + w t + beta t^2)."""
    beta, w_ = D.beta, D.w
    y = A * sp.sin(ph + w_ * t + beta * t**2)
    ode = D.chirp_second_order().subs(D.y(t), y).doit()
    assert sp.simplify(ode) == 0


def test_local_chirp_annihilator_is_exact_to_first_order_in_the_rate():
    """On y = A sin(phi0 + w t + (r w / 2) t^2) (t from the window centre) the residual of the
    local chirp's ODE is O(r^2); with r = 0 it is the harmonic annihilator."""
    ann = D.local_chirp_annihilator()
    (r,), (w2,) = ann.known, ann.unknowns
    wv = sp.Symbol("w", positive=True)
    y = A * sp.sin(ph + wv * t + r * wv / 2 * t**2)
    res = ann.ode.subs({D.y(t): y, w2: wv**2}).doit()
    ser = sp.series(res, r, 0, 2).removeO()
    assert sp.simplify(ser) == 0
    assert sp.expand(sp.series(res, r, 0, 3).removeO()) != 0  # only first order
    h = D.harmonic_annihilator()
    assert sp.expand(ann.ode.subs(r, 0) - h.ode.subs(h.unknowns[0], w2)) == 0
    with pytest.raises(ValueError, match="centre"):
        D.laplace(ann)


@pytest.mark.parametrize("m,nu", [(2, 3), (3, 4), (4, 4)])
def test_modulated_kernels_are_the_laplace_relations(m, nu):
    """By parts over the unit window = the Laplace route's R(m, nu) at T = 1."""
    rel = D.relation(D.harmonic_annihilator(), m, nu)
    phi = ((-tau) ** m * (T - tau) ** (nu - 1) / sp.factorial(nu - 1)).subs({tau: D.u, T: 1})
    k_w2, k_rhs = D.modulated_kernels(D.harmonic_annihilator(), phi)
    assert sp.expand(k_w2 - D.kernel_in_u(rel.lhs[0])) == 0
    assert sp.expand(k_rhs - D.kernel_in_u(rel.rhs)) == 0
    with pytest.raises(ValueError, match="vanish"):
        D.modulated_kernels(D.harmonic_annihilator(), D.u * (1 - D.u))


@pytest.mark.parametrize("P", [3, 4])
def test_local_chirp_design_extends_the_harmonic_one_and_its_plan_is_exact(P):
    loc, har = design("local_chirp", 3, P), design("harmonic", 3, P)
    for rl, rh in zip(loc.kernels, har.kernels):
        for kl, kh in zip(rl, rh):
            n = max(len(kl), len(kh))
            np.testing.assert_array_equal(np.pad(kl, (0, n - len(kl))), np.pad(kh, (0, n - len(kh))))
    assert not loc.needs_end_values and loc.scale == (2,)
    combos = 0
    for e, row in enumerate(loc.rate_plan):
        for c, combo in enumerate(row):
            if not combo:
                continue
            combos += 1
            acc = np.zeros(12)
            for q, part, e2, c2 in combo:
                k = (loc.kernels if part == 0 else loc.rate_kernels)[e2][c2]
                acc[:len(k)] += q * k
            k = loc.rate_kernels[e][c]
            np.testing.assert_allclose(acc[:len(k)], k, rtol=0, atol=1e-12 * np.abs(k).max())
            assert not acc[len(k):].any()
    assert combos >= P  # most rate functionals come from the others


def _window_estimates(des, Y, r_L):
    """(frequency in cycles per window, rho, d vartheta / d r) of noise-free windows Y (runs, n)."""
    from pneugen.estimators.kernels import (functionals, rate_functionals, scaled_moments,
                                            solve_window_rate)
    n = Y.shape[1]
    N = float(n)
    u = np.arange(n) / N
    mu = {j: (Y * u**j).sum(axis=1) for j in des.used_moments}
    sc = scaled_moments(des.used_moments, mu, N / (n - 1))
    G0 = functionals(des, sc, Y[:, 0], Y[:, -1], 0.5)
    G1 = rate_functionals(des, G0, sc, Y[:, 0], Y[:, -1], 0.5)
    x, rho, _, dx, _ = solve_window_rate(des, G0, G1, r_L)
    return np.sqrt(x) / (2 * math.pi), rho, dx


def test_local_chirp_kernels_remove_the_harmonic_bias_on_a_chirp():
    """Fig. 9's chirp at 0.6 Hz, windows of 0.8 to 2 s (0.5 to 1.2 periods): with r = 0 (the
    harmonic kernels) the centre frequency is off by up to 1-2 % depending on the phase; at the
    window's relative rate (first order) by less than 0.2 % and a fifth of that, and the
    consistency residual falls 20-fold; the LS solution's derivative in r is its finite
    difference."""
    des = design("local_chirp", 3, 3)
    fs, fc, beta = 1000.0, 0.6, math.pi * 9.5 / 200.0
    phases = np.linspace(0, 2 * math.pi, 24, endpoint=False)
    for L in (0.8, 1.5, 2.0):
        n = int(L * fs) + 1
        tt = (np.arange(n) - (n - 1) / 2) / fs
        Y = np.sin(phases[:, None] + 2 * math.pi * fc * tt + beta * tt**2)
        r_L = 2 * beta * L / (2 * math.pi * fc)
        f_h, rho_h, _ = _window_estimates(des, Y, 0.0)
        f_c, rho, dx = _window_estimates(des, Y, r_L)
        cycles = fc * (n - 1) / fs
        e_h, e_c = np.max(np.abs(f_h / cycles - 1)), np.max(np.abs(f_c / cycles - 1))
        assert e_h > 0.009 and e_c < min(0.002, e_h / 5), (L, e_h, e_c)
        assert np.max(rho) < np.max(rho_h) / 20, L  # and the window is consistent
        h = 1e-6
        fd = [(_window_estimates(des, Y, r_L + s * h)[0] * 2 * math.pi) ** 2 for s in (1, -1)]
        np.testing.assert_allclose(dx, (fd[0] - fd[1]) / (2 * h), rtol=1e-4)


# ------------------------------------------------------------------ the offset-blind kernels
def test_constant_blind_annihilators_cancel_a_constant():
    """D[(ann y) / b(t)]: the harmonic's annihilates A sin(w t + phi) + c exactly; the local
    chirp's annihilates c exactly and the chirp plus c to first order in r, as its own does."""
    c = sp.Symbol("c", real=True)
    h = D.constant_blind(D.harmonic_annihilator())
    (w2,) = h.unknowns
    assert h.order == 3 and sp.expand(h.ode - sp.diff(D.harmonic_annihilator().ode, t)) == 0
    res = h.ode.subs({D.y(t): A * sp.sin(w * t + ph) + c, w2: w**2}).doit()
    assert sp.simplify(res) == 0
    loc = D.constant_blind(D.local_chirp_annihilator())
    (r,), (w2,) = loc.known, loc.unknowns
    assert loc.order == 3 and loc.centred
    assert sp.expand(loc.ode.subs(D.y(t), c).doit()) == 0
    wv = sp.Symbol("w", positive=True)
    y = A * sp.sin(ph + wv * t + r * wv / 2 * t**2) + c
    res = loc.ode.subs({D.y(t): y, w2: wv**2}).doit()
    assert sp.simplify(sp.series(res, r, 0, 2).removeO()) == 0
    plain = D.local_chirp_annihilator()
    assert sp.expand(loc.ode.subs(r, 0) - h.ode.subs(h.unknowns[0], w2)) == 0
    assert sp.expand(plain.ode.subs(D.y(t), c).doit()) != 0
    with pytest.raises(ValueError, match="one unknown"):
        D.constant_blind(D.chirp_annihilator())


@pytest.mark.parametrize("kind", ["harmonic", "local_chirp"])
def test_offset_blind_kernels_integrate_a_constant_to_zero(kind):
    """Every blind kernel (and rate kernel) has int_0^1 k du = 0, the plain ones' symmetric
    kernels do not; the harmonic's blind kernels are the plain ones' derivatives, up to sign."""
    uu = np.linspace(0.0, 1.0, 2001)

    def integral(k):  # int_0^1 k du, relative to int_0^1 |k| du
        k = np.asarray(k)
        size = float(np.mean(np.abs(np.polynomial.polynomial.polyval(uu, k))))
        return 0.0 if size == 0.0 else float(np.sum(k / np.arange(1, len(k) + 1))) / size
    blind, plain = design(kind, 4, 3, True), design(kind, 4, 3)
    for rows in (blind.kernels, blind.rate_kernels):
        for row in rows:
            for k in row:
                assert abs(integral(k)) < 1e-9
    assert abs(integral(plain.kernels[0][0])) > 0.5
    assert not blind.needs_end_values
    if kind == "harmonic":
        for rb, rp in zip(blind.kernels, plain.kernels):
            for kb, kp in zip(rb, rp):
                d = np.polynomial.polynomial.polyder(kp)
                n = max(len(kb), len(d))
                kb, d = np.pad(kb, (0, n - len(kb))), np.pad(d, (0, n - len(d)))
                assert np.allclose(kb, d, atol=1e-12) or np.allclose(kb, -d, atol=1e-12)
