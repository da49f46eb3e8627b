"""Connection flow laws (model/flow.py): laminar limit = Eq. 2, ISO 6358 choking, Mach <= 1."""

import math

import casadi as ca
import numpy as np
import pytest
import scipy.optimize as so
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from pneugen.model import flow as F
from pneugen.model import symbols as S
from pneugen.model.pipe import derive_restriction

RT = F.R_AIR * 293.15
MU = 1.81e-5
LINES = {"narrow": (0.0014, 0.521, 2.5e-9), "wide": (0.008, 0.555, 6.0e-8)}


def _fn(kind, name, K=1.5):
    D, L, Cv = LINES[name]
    geo, valve = (MU, D, L, 1.5e-6, K), (Cv, 0.35, 0.5)
    pa, pb = ca.SX.sym("pa"), ca.SX.sym("pb")
    expr = {"pipe": lambda: F.pipe_mass_flow(pa, pb, RT, geo),
            "valve": lambda: F.valve_mass_flow_ca(pa, pb, RT, valve),
            "series": lambda: F.series_mass_flow(pa, pb, RT, geo, valve)}[kind]()
    return ca.Function(kind, [pa, pb], [expr, ca.jacobian(expr, pa)])


def test_pipe_laminar_limit_is_eq2_symbolically():
    """f Re -> 64 (Churchill at Re -> 0) and G -> 0: the pipe law solved for G is Eq. (2)."""
    assert sp.limit(F.churchill_fre(F.Re, sp.Rational(1, 10**4)), F.Re, 0) == 64
    res = F.pipe_residual(fre=64).subs({F.K: 0, F.lnr: 0})
    res = res.subs(sp.sqrt(F.G**2 + (F.RE_EPS * F.mu / F.D) ** 2), 0)
    g = sp.solve(res, F.G)[0]
    p1, p2 = sp.symbols("p_1 p_2", positive=True)
    q = F.RT * g * sp.pi * F.D**2 / 4  # R T mdot
    eq2 = derive_restriction().subs({S.D_p: F.D, S.l_p: F.L, S.mu: F.mu}) / 2 * (p1**2 - p2**2)
    assert sp.simplify(q.subs(F.D2, p1**2 - p2**2) - eq2) == 0


@pytest.mark.parametrize("name", ["narrow", "wide"])
def test_pipe_small_flow_equals_eq2_numerically(name):
    D, L, _ = LINES[name]
    Cr = math.pi * D**4 / (128 * MU * L)
    f = _fn("pipe", name, K=0.0)
    for dp in (1e-3, -1e-3, 0.1):
        pa, pb = 3.51e5 + dp, 3.51e5
        lam = Cr / 2 * (pa**2 - pb**2) / RT
        assert float(f(pa, pb)[0]) == pytest.approx(lam, rel=1e-5)
    # the slope at exactly equal pressures (the static state) is Eq. (2)'s, not zero
    assert float(f(3.51e5, 3.51e5)[1]) == pytest.approx(Cr * 3.51e5 / RT, rel=1e-5)


@pytest.mark.parametrize("name", ["narrow", "wide"])
def test_pipe_solves_its_implicit_law(name):
    """Unchoked points: mdot from Newton equals an independent root of the sympy residual."""
    D, L, _ = LINES[name]
    res = sp.lambdify((F.G, F.D2, F.lnr), F.pipe_residual().subs(
        {F.RT: RT, F.mu: MU, F.D: D, F.L: L, F.rough: 1.5e-6, F.K: 1.5}))
    f = _fn("pipe", name)
    for pa, pb in ((3.6e5, 3.5e5), (3.5e5, 3.0e5), (2.0e5, 3.0e5)):
        g = so.brentq(lambda x: res(x, pa**2 - pb**2, math.log(pa / pb)), -1e4, 1e4, xtol=1e-12)
        assert float(f(pa, pb)[0]) == pytest.approx(g * math.pi * D**2 / 4, rel=1e-8)


@pytest.mark.parametrize("name", ["narrow", "wide"])
def test_valve_choked_flow_is_iso6358(name):
    _, _, Cv = LINES[name]
    f = _fn("valve", name)
    for p1 in (3.0e5, 6.0e5, 1.0e6):
        for x in (0.1, 0.3):
            choked = Cv * F.RHO_0 * p1 * math.sqrt(F.T_0 / 293.15)
            assert float(f(p1, x * p1)[0]) == pytest.approx(choked, rel=1e-4)
            assert float(f(x * p1, p1)[0]) == pytest.approx(-choked, rel=1e-4)
    # subsonic point of the standard's formula
    p1, x = 5e5, 0.7
    iso = Cv * F.RHO_0 * p1 * (1 - ((x - 0.35) / 0.65) ** 2) ** 0.5
    assert float(f(p1, x * p1)[0]) == pytest.approx(iso, rel=1e-4)


def _choke_flux(name, p_up):
    """G* from the choke equation, solved independently (scipy on the sympy residual)."""
    D, L, _ = LINES[name]
    h = sp.lambdify(F.r, F.choke_residual().subs(
        {F.p1: p_up, F.RT: RT, F.mu: MU, F.D: D, F.L: L, F.rough: 1.5e-6, F.K: 1.5}))
    return p_up / (so.brentq(h, 1.0 + 1e-9, 1e3, xtol=1e-14) * math.sqrt(RT))


@pytest.mark.parametrize("name", ["narrow", "wide"])
def test_pipe_chokes_at_isothermal_exit_mach(name):
    """Far below the critical exit pressure the pipe passes G* of the choke equation and no
    more; dmdot/dp_down -> 0 there."""
    D, _, _ = LINES[name]
    area = math.pi * D**2 / 4
    pa, pb = ca.SX.sym("pa"), ca.SX.sym("pb")
    e = F.pipe_mass_flow(pa, pb, RT, (MU, D, LINES[name][1], 1.5e-6, 1.5))
    f = ca.Function("f", [pa, pb], [e, ca.jacobian(e, pb)])
    for p_up in (3.5e5, 1.0e6):
        gstar = _choke_flux(name, p_up)
        m, dm = (float(v) for v in f(p_up, 0.2 * gstar * math.sqrt(RT)))
        assert m == pytest.approx(gstar * area, rel=1e-4)
        assert abs(dm) * p_up < 1e-3 * m
        m, _ = (float(v) for v in f(0.2 * gstar * math.sqrt(RT), p_up))
        assert m == pytest.approx(-gstar * area, rel=1e-4)


@settings(max_examples=60, deadline=None)
@given(pa=st.floats(1e5, 1e6), pb=st.floats(1e5, 1e6),
       name=st.sampled_from(["narrow", "wide"]))
def test_mach_at_most_one_and_flows_consistent(pa, pb, name):
    """Over 1-10 bar in both directions: the pipe's exit Mach number (at the larger of the
    downstream pressure and the choke pressure G* sqrt(R T)) stays <= 1/sqrt(gamma) < 1; a series
    line passes less than its valve or its pipe alone; flow goes from high to low pressure."""
    D, L, _ = LINES[name]
    area = math.pi * D**2 / 4
    mp, ms, mv = (float(_fn(k, name)(pa, pb)[0]) for k in ("pipe", "series", "valve"))
    p_up, p_dn = max(pa, pb), min(pa, pb)
    gstar = _choke_flux(name, p_up)
    assert abs(mp) / area <= gstar * (1 + 1e-6)
    mach = abs(mp) / area * RT / (max(p_dn, gstar * math.sqrt(RT)) * math.sqrt(1.4 * RT))
    assert mach <= 1 / math.sqrt(1.4) * (1 + 1e-6) < 1
    assert abs(ms) <= min(abs(mp), abs(mv)) * (1 + 1e-9)
    for m in (mp, ms, mv):
        assert m * (pa - pb) >= 0
    assert np.isfinite([mp, ms, mv]).all()


@pytest.mark.parametrize("name", ["narrow", "wide"])
def test_series_line_passes_one_mass_flow(name):
    """valve+pipe: the returned flow is the one at which valve and pipe pass the same mass flow
    (an independent bracketing root of the intermediate pressure), both directions, 1-10 bar."""
    fv, fp, fs = (_fn(k, name) for k in ("valve", "pipe", "series"))
    for pa, pb in ((1e6, 1e5), (1e5, 1e6), (4e5, 1e5), (3.6e5, 3.5e5), (3.5e5, 3.5e5 + 10)):
        pm = so.brentq(lambda x: float(fv(pa, x)[0]) - float(fp(x, pb)[0]), min(pa, pb),
                       max(pa, pb), xtol=1e-9)
        assert float(fs(pa, pb)[0]) == pytest.approx(float(fp(pm, pb)[0]), rel=1e-6)
