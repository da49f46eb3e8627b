"""A model-file value at an end of its documented range runs (scripts/range_sweep.py sweeps every
key): the four that reached internal errors, and the numerics that now carry them."""

import json

import numpy as np
import pytest
import scipy.linalg as sla

from pneugen.control import kalman, observer
from pneugen.model.rigfile import load_rig

from .helpers import MODEL, assert_one_line_error, run_cli

SCENARIO = ('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 2.0\n'
            'amplitude = 1e-3\nfrequency = 2.0\n')


@pytest.mark.parametrize("old, new", [
    ("window_max = 2.0", "window_max = 2.0\nobserver_model_noise = 1000.0"),  # Qd asymmetric
    ("volume = 24.0e-3", "volume = 1e-5"),                   # SciPy's Riccati solver fails
    ("restriction = 1.0e-5", "restriction = 1e-2"),          # Van Loan's e^(-A dt) overflows
    ("window_max = 2.0", "window_max = 2.0\nobserver_base_noise = 1e-9"),
])
def test_a_key_at_its_ranges_end_simulates(tmp_path, old, new):
    text = MODEL.read_text()
    assert old in text
    (tmp_path / "m.toml").write_text(text.replace(old, new, 1))
    (tmp_path / "s.toml").write_text(SCENARIO)
    cp = run_cli("simulate", "--model", tmp_path / "m.toml", "--scenario", tmp_path / "s.toml",
                 "--json", "--modes", "adaptive,passive:optimal")
    assert cp.returncode == 0, cp.stderr


@pytest.mark.parametrize("old, new", [("sprung_mass = 115.0", "sprung_mass = 5000.0"),
                                      ("gravity = 9.81", "gravity = 30.0")])
def test_a_static_pressure_beyond_the_pressure_sensor_is_one_line_where_the_board_runs(
        tmp_path, old, new):
    """5000 kg on Table 1's area needs 10.9 MPa, g = 30 needs 0.77 MPa, against the 0.6 MPa
    sensor: the firmware refused to start in PIL (init_implausible, pressure_range) while the
    Python loop ran. The closed loop and the generator refuse it in one line; the physics
    (formulas) and a passive run do not need the sensor and run."""
    m = tmp_path / "m.toml"
    m.write_text(MODEL.read_text().replace(old, new, 1))
    (tmp_path / "s.toml").write_text(SCENARIO)
    assert run_cli("formulas", "--model", m).returncode == 0
    sim = ["simulate", "--model", m, "--scenario", tmp_path / "s.toml", "--json", "--modes"]
    assert run_cli(*sim, "passive:narrow").returncode == 0
    for cmd in (sim + ["adaptive"], ["generate", "--model", m, "--out", tmp_path / "g"]):
        assert_one_line_error(run_cli(*cmd), "static gauge pressure", "pressure_range", code=2)
    assert not (tmp_path / "g").exists()


def test_riccati_doubling_equals_scipys_solution():
    rig = load_rig(MODEL)
    d = observer.design(rig, [1e-8, 1e-5])
    H = np.zeros((2, 6))
    H[0, 0] = H[1, 2] = 1.0
    R = np.diag(d.Rm)
    for k in range(2):
        Q = 0.5 * (d.Qd[k] + d.Qd[k].T)
        P = sla.solve_discrete_are(d.Ad[k].T, H.T, Q, R)
        Pd = kalman._doubling(d.Ad[k], H, Q, R)
        assert np.abs(Pd - P).max() <= 1e-8 * np.abs(P).max()


def test_van_loan_by_doubling_equals_the_direct_exponential(monkeypatch):
    Aa = observer.augmented(load_rig(MODEL), 1e-5)  # ||Aa|| dt = 6.6: the direct one is exact
    Qc = np.diag([1e-3] * 4 + [0.0, 1.0])
    Ad, Qd = observer.van_loan(Aa, Qc, 1e-3)
    monkeypatch.setattr(observer, "VAN_LOAN_MAX", 0.5)
    Ad2, Qd2 = observer.van_loan(Aa, Qc, 1e-3)
    assert np.abs(Ad2 - Ad).max() < 1e-12 and np.abs(Qd2 - Qd).max() < 1e-12 * np.abs(Qd).max()


def test_a_scenario_of_one_sample_is_one_line_and_a_run_stopped_at_once_reports(tmp_path):
    """A 1 ms scenario (one sample at 1 kHz: an IndexError in the summary before) is refused;
    a road from 0.01 Hz on the physical plant (hundreds of mm at its low end: the run stops at
    its first sample; CasADi's map of 0 samples failed before) reports the stop."""
    one = tmp_path / "one.toml"
    one.write_text(SCENARIO.replace("duration = 2.0", "duration = 0.001"))
    cp = run_cli("simulate", "--model", MODEL, "--scenario", one, "--json")
    assert_one_line_error(cp, "lasts 1 sample(s)", "at least 10", code=2)
    road = tmp_path / "road.toml"
    road.write_text('[excitation]\nkind = "road"\nroad_class = "C"\nspeed = 10.0\n'
                    'duration = 2.0\nf_low = 0.01\n')
    cp = run_cli("simulate", "--model", MODEL.parent / "nieto2011_physical.toml", "--scenario",
                 road, "--json", "--modes", "adaptive")
    assert cp.returncode == 0, cp.stderr
    assert "adaptive" in json.loads(cp.stdout)["modes"]


def test_json_output_is_strict_json_a_stopped_runs_rms_is_null():
    from pneugen.util import dumps
    s = dumps({"a": float("nan"), "b": [np.float32(1.5), np.inf], "c": np.arange(2),
               "d": np.bool_(True)})
    assert json.loads(s) == {"a": None, "b": [1.5, None], "c": [0, 1], "d": True}
