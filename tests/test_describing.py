"""The two-parameter line law of a physical line and its describing-function C_eq."""

import numpy as np
import pytest
import sympy as sp

from pneugen.model import describing as DF
from pneugen.model.rigfile import load_rig

from .helpers import ROOT


def test_first_harmonic_of_q_abs_q():
    assert DF.first_harmonic_factor() == sp.Rational(8, 3) / sp.pi
    # numerically: the fundamental of dp(t) for Q = Q_hat sin(w t) is Q_hat / C_eq
    rl, rq, qh = 1.1e6, 4.5e9, 2e-4
    th = np.linspace(0, 2 * np.pi, 20001)[:-1]
    q = qh * np.sin(th)
    dp = rl * q + rq * q * np.abs(q)
    fund = 2 * np.mean(dp * np.sin(th))
    ceq = float(DF.equivalent_restriction().subs({DF.R_l: rl, DF.R_q: rq, DF.Q_hat: qh}))
    assert fund == pytest.approx(qh / ceq, rel=1e-9)


@pytest.mark.parametrize("name, rl, rq", [("narrow", 1.2e8, 9e12), ("wide", 1.1e6, 4.5e9)])
def test_line_law_of_the_physical_rig(name, rl, rq):
    """Fitted to valve + pipe at the static pressure (1 Pa - 50 kPa): the values an independent
    prototype found (physics-facts), within 13-28 % of the law everywhere."""
    rig = load_rig(ROOT / "models" / "nieto2011_physical.toml")
    p = rig.file.rig.atmospheric_pressure + rig.static_gauge_pressure
    a, b, worst = DF.fit_line_law(rig.pipe(name).connection, p, 1.81e-5, 293.15)
    assert a == pytest.approx(rl, rel=0.15) and b == pytest.approx(rq, rel=0.15)
    assert worst < 0.3
    # C_eq at zero amplitude is below the tube's own Eq. (2) C_r: the valve adds resistance
    assert 1 / a < rig.pipe(name).restriction


# ------------------------------------------------- the describing function in the controller
def test_equivalent_restriction_at_pressure_is_the_root_of_the_fixed_point():
    """C = C_eq(Q_hat = C dp_hat): the closed form is the positive root, 1 / R_l at dp_hat = 0,
    and the fundamental of the line law's dp for Q = C dp_hat sin is dp_hat itself."""
    rl, rq = 1.1e6, 4.5e9
    law = DF.LineLaw(rl, rq)
    assert float(law.C_eq(0.0)) == pytest.approx(1 / rl, rel=1e-12)
    for dp in (10.0, 1e3, 1e5):
        C = float(law.C_eq(dp))
        th = np.linspace(0, 2 * np.pi, 40001)[:-1]
        q = C * dp * np.sin(th)
        fund = 2 * np.mean((rl * q + rq * q * np.abs(q)) * np.sin(th))
        assert fund == pytest.approx(dp, rel=1e-6)
    c = law.C_eq(np.geomspace(1, 1e5, 20))
    assert np.all(np.diff(c) < 0)  # more amplitude, less equivalent restriction
    assert DF.LineLaw(1e8, 0.0).nonlinear is False


def test_line_laws_of_a_laminar_rig_are_eq_2():
    rig = load_rig(ROOT / "models" / "nieto2011.toml")
    assert [law.small_signal for law in DF.line_laws(rig)] == [p.restriction for p in rig.pipes]
    assert not any(law.nonlinear for law in DF.line_laws(rig))


def test_line_secant_is_the_root_of_the_line_law_in_both_directions():
    """`line_secant` (derived by sympy): Q = secant(|dp|) dp satisfies dp = R_l Q + R_q Q|Q|
    for either sign of dp, and is 1 / R_l as R_q -> 0."""
    import casadi as ca
    law = DF.LineLaw(1.1e6, 4.6e9)
    d = ca.SX.sym("d")
    q = ca.Function("q", [d], [law.secant(ca.fabs(d)) * d])
    for dp in (-3e4, -700.0, -1.0, 0.5, 80.0, 2e5):
        Q = float(q(dp))
        assert law.R_l * Q + law.R_q * Q * abs(Q) == pytest.approx(dp, rel=1e-12)
    lam = ca.Function("s", [d], [DF.LineLaw(2e7, 0.0).secant(d)])
    assert float(lam(1e4)) == pytest.approx(1 / 2e7, rel=1e-15)
    assert sp.simplify(DF.line_secant().subs(DF.R_q, 0) - 1 / DF.R_l) == 0
