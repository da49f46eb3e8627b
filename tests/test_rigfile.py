"""Rig model files: loading, validation and the one-line errors (issue 2, item 2)."""

import math
import re
import warnings

import numpy as np
import pytest
import sympy as sp

from pneugen.errors import ModelFileError
from pneugen.model import symbols as S
from pneugen.model.rigfile import RigFileWarning, load_rig, parse_rig

from .helpers import MODEL, assert_one_line_error, run_cli


def _replace(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


@pytest.fixture
def model_text(model_text):
    """The paper's rig without the pipes' (assumed) diameters, so each test states its own."""
    return re.sub(r"\ndiameter = [0-9.e-]+ +#[^\n]*", "", model_text)


def test_paper_rig_loads_with_equilibrium_pressure(rig):
    assert rig.M == 115.0 and rig.z0 == 0.105
    assert [p.name for p in rig.pipes] == ["narrow", "wide"]
    assert rig.pipe("narrow").restriction == 1e-8
    # p_g = M g / A_s(z0)
    assert rig.static_gauge_pressure == pytest.approx(115 * 9.81 / 4.5e-3, rel=1e-12)
    vals = rig.values(1e-5)
    assert vals[S.P_gas] == pytest.approx(rig.static_gauge_pressure + 101325.0)
    assert vals[S.A_st] == 4.5e-3 and vals[S.kappa] == 9e-3 and vals[S.C_r] == 1e-5
    assert len(rig.sha256) == 64


def test_gauge_reading_sets_gas_pressure_to_gauge(model_text):
    rig = parse_rig(_replace(model_text, 'gas_pressure = "absolute"', 'gas_pressure = "gauge"'))
    vals = rig.values()
    assert vals[S.P_gas] == pytest.approx(vals[S.P_g]) and vals[S.p_0] == 101325.0


@pytest.mark.parametrize("old,new,fragments", [
    ("volume = 24.0e-3", "volume = -24.0e-3", ["[reservoir] volume = -0.024", "must be in [1e-05, 1]", "m^3"]),
    ("sprung_mass = 115.0", "sprung_mass = 0.0", ["[rig] sprung_mass = 0.0", "must be in [0.1, 5000]", "kg"]),
    ("sprung_mass = 115.0", 'sprung_mass = "115"',
     ["[rig] sprung_mass = '115'", "must be a number (got string)"]),
    ("sprung_mass = 115.0", "sprung_mass = true", ["sprung_mass = True", "must be a number"]),
    ("sprung_mass = 115.0", "sprung_mass = 115.0\nsprung_mas = 110.0",
     ["[rig] sprung_mas = 110.0", "unknown key"]),
    ("[reservoir]", "[reservoirs]", ["[reservoirs]", "unknown key"]),
    ("restriction = 1.0e-5", "restriction = -1.0e-5", ["[[pipe]] #2 restriction = -1e-05", "must be in [1e-13, 0.01]"]),
    ('gas_pressure = "absolute"', 'gas_pressure = "relative"',
     ["gas_pressure = 'relative'", "must be one of 'absolute', 'gauge'"]),
    ("polytropic_exponent = 1.0", "polytropic_exponent = 2.5", ["polytropic_exponent = 2.5", "[1, 1.67]"]),
    ("volume = 0.55e-3", "volume = nan", ["[air_spring] volume = nan", "must be finite"]),
    ('name = "wide"', 'name = "narrow"', ["pipe names must be unique", "narrow"]),
    ('restriction = 1.0e-5', 'restriction = 1.0e-5\nlength = 1.0',
     ["pipe 'wide'", "not both"]),
    ('restriction = 1.0e-5', 'restriction = 1.0e-5\ndiameter = 0.01\nlength = 1.0',
     ["pipe 'wide'", "over-determine"]),
    ('restriction = 1.0e-5', 'diameter = 0.01', ["pipe 'wide'", "both diameter and length"]),
    ("effective_area_slope = -9.0e-2", "", ["[air_spring]", "missing effective_area_slope"]),
    ("height = 0.105", "height = 0.150", ["[rig] height = 0.15", "valid range"]),
    ("volume_slope = 9.0e-3", "volume_slope = 3.0e-2", ["volume V_s(z)", "must stay > 0"]),
    ("height = 0.105", "height = 0.105\nheight = 0.2", ["not valid TOML"]),
    ('law = "transient"', 'law = "transient"\nestimate_settle = -0.1',
     ["[controller] estimate_settle = -0.1", "must be in [0, 10]", "(s)"]),
    ('law = "transient"', 'law = "transient"\nestimate_step = 2.0',
     ["[controller] estimate_step = 2.0", "must be in [0, 1]"]),
    ('law = "transient"', 'law = "transient"\nswitch_brake_time = nan',
     ["[controller] switch_brake_time = nan", "must be finite"]),
    ('law = "transient"', 'law = "transient"\nstroke_guard = -0.01',
     ["[controller] stroke_guard = -0.01", "must be in [0, 1]", "(m)"]),
    ('law = "transient"', 'law = "transient"\nstroke_guard_hold = inf',
     ["[controller] stroke_guard_hold = inf", "must be finite"]),
])
def test_bad_values_get_one_line_errors(model_text, old, new, fragments):
    with pytest.raises(ModelFileError) as ei:
        parse_rig(_replace(model_text, old, new), "bad.toml")
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith("bad.toml: ")
    for f in fragments:
        assert f in msg, (f, msg)


def test_missing_required_table(model_text):
    text = model_text.split("[reservoir]")[0] + "[[pipe]]\nname = 'a'\nrestriction = 1e-8\n"
    with pytest.raises(ModelFileError, match=r"\[reservoir\]: missing \(required\)"):
        parse_rig(text, "x.toml")


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(ModelFileError, match="model file not found"):
        load_rig(tmp_path / "nope.toml")
    with pytest.raises(ModelFileError, match="is a directory"):
        load_rig(tmp_path)


def test_mass_and_pressure_that_disagree_warn_with_both_numbers(model_text):
    text = _replace(model_text, "# static_gauge_pressure = 2.0e5", "static_gauge_pressure = 2.0e5")
    with pytest.warns(RigFileWarning) as rec:
        rig = parse_rig(text, "x.toml")
    (w,) = rec
    msg = str(w.message)
    assert "200000 Pa" in msg and "250700 Pa" in msg and "115 kg" in msg and "20.2 %" in msg
    # the operating point stays the equilibrium one
    assert rig.static_gauge_pressure == pytest.approx(250700.0)


def test_pressure_within_two_percent_does_not_warn(model_text):
    text = _replace(model_text, "# static_gauge_pressure = 2.0e5", "static_gauge_pressure = 2.5e5")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_rig(text)


def test_pipe_from_diameter_and_length_uses_eq2(model_text):
    text = _replace(model_text, "restriction = 1.0e-5", "diameter = 0.008\nlength = 1.5")
    rig = parse_rig(text)
    expected = math.pi * 0.008**4 / (128 * 1.81e-5 * 1.5)
    assert rig.pipe("wide").restriction == pytest.approx(expected, rel=1e-12)


def test_measured_curve_replaces_the_linear_one(model_text):
    """A measured (z, A_s, V_s) table is fitted; its value and slope at z0 feed the model."""
    z = np.linspace(0.075, 0.135, 13)
    area = 4.5e-3 - 9e-2 * (z - 0.105) + 0.4 * (z - 0.105) ** 2
    vol = 0.55e-3 + 9e-3 * (z - 0.105) + 0.02 * (z - 0.105) ** 2
    lines = model_text.split("[air_spring]")[0] + "[air_spring]\nheight_min = 0.08\nheight_max = 0.13\n"
    lines += "[air_spring.measured]\n"
    lines += "height = [" + ", ".join(f"{v:.6g}" for v in z) + "]\n"
    lines += "area = [" + ", ".join(f"{v:.9g}" for v in area) + "]\n"
    lines += "volume = [" + ", ".join(f"{v:.9g}" for v in vol) + "]\n"
    lines += "degree = 2\n[reservoir]" + model_text.split("[reservoir]")[1]
    rig = parse_rig(lines)
    ov = rig.characteristic.operating_values()
    assert ov[S.A_st] == pytest.approx(4.5e-3, rel=1e-6)
    assert ov[S.lam] == pytest.approx(-9e-2, rel=1e-5)
    assert ov[S.V_st] == pytest.approx(0.55e-3, rel=1e-6)
    assert ov[S.kappa] == pytest.approx(9e-3, rel=1e-5)
    # value and slope agree with sympy's derivative of the fitted curve
    zz = sp.Symbol("zz")
    a = rig.characteristic.area()(zz)
    assert float(sp.diff(a, zz).subs(zz, 0.105)) == pytest.approx(ov[S.lam], rel=1e-9)
    # the linear keys and the measured table are exclusive
    with pytest.raises(ModelFileError, match="not both"):
        parse_rig(lines.replace("[air_spring]\n", "[air_spring]\nvolume = 0.5e-3\n", 1))


def test_measured_curve_must_cover_the_range(model_text):
    text = model_text.split("[air_spring]")[0] + (
        "[air_spring]\n[air_spring.measured]\nheight = [0.09, 0.1, 0.11, 0.12]\n"
        "area = [4e-3, 4e-3, 4e-3, 4e-3]\nvolume = [5e-4, 5.5e-4, 6e-4, 6.5e-4]\ndegree = 1\n"
        "[reservoir]" + model_text.split("[reservoir]")[1])
    with pytest.raises(ModelFileError, match="must cover the valid range"):
        parse_rig(text, "m.toml")


def test_cli_bad_model_is_one_line_and_nonzero(write_model, model_text):
    bad = write_model(_replace(model_text, "volume = 24.0e-3", "volume = -24.0e-3"))
    cp = run_cli("formulas", "--model", bad)
    assert_one_line_error(cp, "[reservoir] volume = -0.024", "must be in [1e-05, 1]", code=2)
    cp = run_cli("formulas", "--model", bad.parent / "missing.toml")
    assert_one_line_error(cp, "model file not found", code=2)


def test_cli_prints_the_pressure_warning_in_one_line(write_model, model_text):
    p = write_model(_replace(model_text, "# static_gauge_pressure = 2.0e5", "static_gauge_pressure = 2.0e5"))
    cp = run_cli("formulas", "--model", p, "--json")
    assert cp.returncode == 0
    warn = [ln for ln in cp.stderr.splitlines() if ln]
    assert len(warn) == 1 and warn[0].startswith("pneugen: warning: ") and "250700 Pa" in warn[0]


def test_statically_unstable_rig_is_refused(write_model, model_text):
    # a strongly positive area slope makes K = K_AS + K_VSR negative (the spring buckles)
    p = write_model(_replace(model_text, "effective_area_slope = -9.0e-2", "effective_area_slope = 0.1"))
    cp = run_cli("formulas", "--model", p)
    assert_one_line_error(cp, "statically unstable", code=2)


def test_default_model_path_is_the_paper_rig():
    assert load_rig().source == str(MODEL)


@pytest.mark.parametrize("old, new", [("valve_delay = 0.01", "[valves] delay"),
                                      ("valve_time = 0.0", "[valves] travel"),
                                      ("allow_closed = true", "[valves] allow_closed")])
def test_moved_valve_keys_name_their_new_place(tmp_path, model_text, old, new):
    key = old.split()[0]
    p = tmp_path / "old.toml"
    p.write_text(model_text.replace("[controller]\n", f"[controller]\n{old}\n", 1))
    cp = run_cli("formulas", "--model", p)
    assert_one_line_error(cp, f"[controller] {key}: moved to {new}", code=2)


def test_valves_table_defaults_and_range(model_text):
    i = model_text.index("[valves]")
    rig = parse_rig(model_text[:i], "no_valves.toml")
    assert (rig.file.valves.delay, rig.file.valves.travel, rig.file.valves.allow_closed) == \
        (0.010, 0.0, True)
    with pytest.raises(ModelFileError, match=r"\[valves\] delay"):
        parse_rig(model_text.replace("delay = 0.010", "delay = 0.2"), "slow.toml")
