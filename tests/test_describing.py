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
