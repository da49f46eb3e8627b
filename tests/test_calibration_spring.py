"""The air spring's volume and effective-area slope as calibration keys (`fit.fit_keys`,
`model.plant.SPRING_KEYS`): the symbolic plant with them as CasADi symbols is the plant of the
model file that states their values; bounds, writing, and which rigs offer them. (The fit of a
truth with both off: tests/test_calibrate.py, `test_the_default_fit_covers_a_rig_off_in_n_
friction_delay_and_its_spring`.)"""

import casadi as ca
import numpy as np
import pytest

from pneugen.calibration import fit as C
from pneugen.model.plant import SPRING_KEYS, physical_plant_expressions
from pneugen.model.rigfile import load_rig, parse_rig

from .helpers import ROOT

PHYS = ROOT / "models" / "nieto2011_physical.toml"
VOLUME, SLOPE = "air_spring.volume", "air_spring.effective_area_slope"


def _rhs(rig, theta=None):
    xi, u, w, rhs, _ = physical_plant_expressions(rig, theta)
    return xi, u, w, rhs


@pytest.mark.parametrize("values", [{VOLUME: 0.605e-3}, {SLOPE: -6.3e-2},
                                    {VOLUME: 0.5e-3, SLOPE: -0.11}])
def test_the_spring_keys_as_symbols_are_the_plant_of_the_file_that_states_them(values):
    """rhs(theta) with the keys as SX symbols, evaluated at their values, equals the rhs of the
    model file with those values written in (fitted_model_text), at an off-equilibrium state
    and input; and differs from the file's own."""
    text = PHYS.read_text()
    rig, edited = load_rig(PHYS), parse_rig(C.fitted_model_text(text, values))
    sym = {k: ca.SX.sym(k.replace(".", "_")) for k in values}
    xi, u, w, rhs = _rhs(rig, sym)
    f = ca.Function("f", [xi, u, w, ca.vertcat(*sym.values())], [rhs])
    state = np.array([2e-3, 0.05, 3.6e5, 3.5e5])
    inp, op = np.array([1e-3, -0.02]), np.array([1.0, 0.0, 0.0])
    got = np.array(f(state, inp, op, np.array(list(values.values())))).ravel()
    xe, ue, we, re = _rhs(edited)
    want = np.array(ca.Function("g", [xe, ue, we], [re])(state, inp, op)).ravel()
    xo, uo, wo, ro = _rhs(rig)
    own = np.array(ca.Function("h", [xo, uo, wo], [ro])(state, inp, op)).ravel()
    assert np.allclose(got, want, rtol=1e-12, atol=1e-9)
    assert not np.allclose(got, own, rtol=1e-6)


def test_the_spring_keys_are_offered_on_a_linear_characteristic_and_written_to_its_table():
    rig = load_rig(PHYS)
    assert set(SPRING_KEYS) <= set(C.fit_keys(rig))
    assert C.current_value(rig, VOLUME) == 0.55e-3 and C.current_value(rig, SLOPE) == -9.0e-2
    text = C.fitted_model_text(PHYS.read_text(), {VOLUME: 0.6e-3, SLOPE: -0.08})
    r2 = parse_rig(text)
    assert r2.file.air_spring.volume == 0.6e-3 and r2.file.air_spring.effective_area_slope == -0.08
    assert r2.file.reservoir.volume == rig.file.reservoir.volume


def test_a_negative_slope_keeps_its_sign_within_its_range():
    """theta = theta0 e^eta keeps the start's sign; the slope's range [-1, 1] bounds its
    magnitude: eta <= ln(1 / 0.09)."""
    lo, hi = C._eta_bounds([SLOPE, VOLUME], np.array([-0.09, 0.55e-3]))
    assert lo[0] == -C.ETA_MAX and hi[0] == pytest.approx(min(C.ETA_MAX, np.log(1 / 0.09)))
    assert hi[1] == C.ETA_MAX


def test_a_measured_characteristic_offers_no_spring_keys(model_text):
    """A polynomial A_s(z), V_s(z) (measured points) has no single volume or slope to fit."""
    z = np.linspace(0.08, 0.13, 6)
    text = model_text.split("[air_spring]")[0] + "[air_spring]\nheight_min = 0.08\nheight_max = 0.13\n"
    text += "[air_spring.measured]\nheight = [" + ", ".join(f"{v:.6g}" for v in z) + "]\n"
    text += "area = [" + ", ".join(f"{4.5e-3 - 9e-2 * (v - 0.105):.9g}" for v in z) + "]\n"
    text += "volume = [" + ", ".join(f"{0.55e-3 + 9e-3 * (v - 0.105):.9g}" for v in z) + "]\n"
    text += "degree = 1\n[reservoir]" + model_text.split("[reservoir]")[1]
    assert not set(SPRING_KEYS) & set(C.fit_keys(parse_rig(text)))
    with pytest.raises(C.PneugenError, match="unknown key 'air_spring.volume'"):
        C.check_keys(parse_rig(text), [VOLUME])

