"""Calibration and replay (calibration/fit.py, replay.py, recording.py): the fit recovers
the parameters of a synthetic rig it does not know, replay measures the model, bad input is
one line (exit 2)."""

import numpy as np
import pytest

from pneugen.calibration import fit as C
from pneugen.calibration.recording import read_recording, synthesize, write_recording
from pneugen.calibration.replay import replay
from pneugen.model.rigfile import load_rig, parse_rig

from .helpers import ROOT, assert_one_line_error, run_cli

PHYS = ROOT / "models" / "nieto2011_physical.toml"


def _recording(tmp_path, rows=None, header="t,y,x,p_s,valves"):
    rows = rows or [f"{k / 1000:.3f},0,0,250000,1" for k in range(50)]
    p = tmp_path / "r.csv"
    p.write_text(header + "\n" + "\n".join(rows) + "\n")
    return p


@pytest.mark.parametrize("edit, fragment", [
    ({"header": "t,y,x,valves"}, "missing column(s) p_s"),
    ({"rows": [f"{k / 1000:.3f},0,{'nan' if k == 7 else 0},250000,1" for k in range(50)]},
     "column x has a NaN"),
    ({"rows": [f"{k / 1000:.3f},0,0,250000,{4 if k == 9 else 1}" for k in range(50)]},
     "valves = 4 at t = 0.009 s"),
    ({"rows": [f"{k / 1000:.3f},0,0,250000,1.5" for k in range(50)]}, "integer bitmask"),
])
def test_bad_recordings_are_one_line(tmp_path, edit, fragment):
    p = _recording(tmp_path, **edit)
    for cmd in (["replay", "--model", PHYS, "--recording", p],
                ["calibrate", "--model", PHYS, "--recording", p, "--out", tmp_path / "o.toml"]):
        assert_one_line_error(run_cli(*cmd), fragment, code=2)


def test_unknown_fit_key_is_one_line(tmp_path):
    cp = run_cli("calibrate", "--model", PHYS, "--recording", _recording(tmp_path), "--out",
                 tmp_path / "o.toml", "--fit", "damping,narrow.colour")
    assert_one_line_error(cp, "unknown key 'narrow.colour'", code=2)


def test_fitted_model_text_writes_the_values_and_loads(tmp_path):
    text = PHYS.read_text()
    out = C.fitted_model_text(text, {"narrow.valve_C": 3e-9, "wide.length": 0.4,
                                     "damping": 80.0, "friction": 4.0})
    rig = parse_rig(out)
    assert rig.pipe("narrow").connection.valve_C == 3e-9
    assert rig.pipe("wide").connection.length == 0.4
    assert rig.pipe("narrow").connection.length == 0.521
    assert rig.file.air_spring.damping == 80.0 and rig.file.air_spring.friction == 4.0


def test_recording_round_trip_and_replay_of_the_truth_is_exact(tmp_path):
    """A noise-free synthetic recording replays on its own model to round-off (the CSV's)."""
    rig = load_rig(PHYS)
    t = np.arange(1501) / 1000.0
    y = 1e-3 * np.sin(2 * np.pi * 3 * t) * np.clip(t, 0, 1)
    mask = np.where(t < 0.7, 1, 2)
    rec = synthesize(rig, t, y, np.gradient(y, 1e-3), mask)
    back = read_recording(write_recording(tmp_path / "r.csv", rec), 2)
    r = replay(rig, back)
    assert r.rms_error_x < 1e-3 * r.rms_x and r.rms_error_p_s < 1e-3 * r.rms_p_s


@pytest.mark.slow
def test_calibration_recovers_a_rig_it_does_not_know(tmp_path):
    """The benchmark (pneugen.bench.calibrate): fit on one synthetic recording, replay another;
    errors within 10 % (x) and 15 % (p_s) of their rms; the fit moves every parameter toward the
    truth."""
    from pneugen.bench.calibrate import run

    r = run(tmp_path)
    fit = r["replay"]["fitted"]
    assert fit["relative_error_x"] <= 0.10 and fit["relative_error_p_s"] <= 0.15
    assert r["replay"]["laminar (paper)"]["relative_error_x"] > fit["relative_error_x"]


def test_fit_keys_follow_each_pipes_law(model_text):
    rig = load_rig(PHYS)
    assert C.default_keys(rig) == ["narrow.valve_C", "wide.valve_C", "damping"]
    assert "narrow.length" in C.fit_keys(rig) and "narrow.restriction" not in C.fit_keys(rig)
    lam = parse_rig(model_text)
    assert C.default_keys(lam) == ["narrow.restriction", "wide.restriction", "damping"]
    assert "wide.valve_C" not in C.fit_keys(lam)
