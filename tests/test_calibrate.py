"""Calibration and replay (calibration/fit.py, replay.py, recording.py): the fit recovers
the parameters of a synthetic rig it does not know, replay measures the model, bad input is
one line (exit 2)."""

import json

import casadi as ca
import numpy as np
import pytest

from pneugen.bench.calibrate import TRUTH, excitation
from pneugen.calibration import fit as C
from pneugen.calibration.recording import (Recording, delayed_openings, openings, read_recording,
                                           synthesize, write_recording)
from pneugen.calibration import replay as R
from pneugen.calibration.replay import replay
from pneugen.model.rigfile import load_rig, parse_rig

from .helpers import ROOT, assert_one_line_error, calibrate_truth, run_cli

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
    back = read_recording(write_recording(tmp_path / "r.csv", rec), rig)
    r = replay(rig, back)
    assert r.rms_error_x < 1e-3 * r.rms_x and r.rms_error_p_s < 1e-3 * r.rms_p_s


@pytest.mark.parametrize("cut", [0.0, 2.5])
def test_replay_fits_its_initial_state_to_the_records_start(cut):
    """The model's own record with the LVDT noise the paper quotes (0.1 mm here; 70 um rms
    there) and 1 kPa on p_s replays within twice the noise: v from the first two samples (0.07
    m/s off) left a free oscillation, 12.9 % of x's rms on a 20 s record. Cut 2.5 s in (the
    record starts in motion, the reservoir off the spring's pressure) the same."""
    rig = load_rig(PHYS)
    t, y, yd, m = excitation(2, T=6.0, n_switch=2)
    rec = synthesize(rig, t, y, yd, m, noise_x=1e-4, noise_p=1000.0, seed=2)
    k = int(round(cut * 1000))
    rec = Recording(rec.t[k:] - rec.t[k], rec.y[k:], rec.x[k:], rec.p_s[k:], rec.valves[k:])
    r = replay(rig, rec)
    assert r.rms_error_x <= 2 * 1e-4 and r.rms_error_p_s <= 2 * 1000.0
    v0 = (rec.x[1] - rec.x[0]) / rec.dt
    xi0 = R.initial_state(rig, rec)
    xi_true = synthesize(rig, t, y, yd, m, seed=2)
    assert abs(xi0[1] - np.gradient(xi_true.x, 1e-3)[k]) < 0.2 * abs(v0 - np.gradient(xi_true.x, 1e-3)[k])


def test_the_laminar_model_calibrates_on_a_physical_record(model_text):
    """The paper's laminar law (Eq. 2) has its wide pipe's pressures equalise at ~6e3 1/s, far
    outside RK4's region at the fit's 2 ms step: the fit met NaN (a one-line error); with ROS2
    on the (p_s, p_r) block (`fit._stiff_pressures`) it converges, and the calibrated laminar
    file replays the physical rig's record within 10 % (x) and 15 % (p_s)."""
    lam = parse_rig(model_text)
    assert C._stiff_pressures(lam, 2e-3) == [2, 3] and C._stiff_pressures(load_rig(PHYS), 2e-3) == []
    t, y, yd, m = excitation(1, T=8.0, n_switch=2)
    rec = synthesize(load_rig(PHYS), t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=1)
    fit = C.calibrate(lam, rec)
    assert fit.converged
    # its damping and its wide restriction end at the floors of their variables (50 N s/m and
    # 1e-5 m^5/(N s), times e^-3): flagged, not fitted values
    low = {"damping": "lower", "wide.restriction": "lower"}
    assert fit.at_bound == low and fit.to_json()["at_bound"] == low
    assert fit.values["damping"] == pytest.approx(50.0 * np.exp(-C.ETA_MAX), rel=1e-3)
    r = replay(parse_rig(C.fitted_model_text(model_text, fit.values)), rec)
    assert r.rms_error_x <= 0.10 * r.rms_x and r.rms_error_p_s <= 0.15 * r.rms_p_s


@pytest.mark.slow
def test_calibration_recovers_a_rig_it_does_not_know(tmp_path):
    """The benchmark (pneugen.bench.calibrate): fit on one synthetic recording, replay another;
    errors within 10 % (x) and 15 % (p_s) of their rms; the paper's laminar law, as filed and
    calibrated the same way, replays worse (108 % and 17.5 % of x against 3.3 %)."""
    from pneugen.bench.calibrate import run

    r = run(tmp_path)
    # the truth has no friction (at its floor, 5 N e^-3) and n = 1, the lower end of n's range
    assert r["fit"]["at_bound"] == {"friction": "lower", "polytropic_exponent": "lower"}
    fit = r["replay"]["fitted"]
    assert fit["relative_error_x"] <= 0.10 and fit["relative_error_p_s"] <= 0.15
    assert r["replay"]["laminar (paper)"]["relative_error_x"] > fit["relative_error_x"]
    assert r["replay"]["laminar, calibrated"]["relative_error_x"] > 2 * fit["relative_error_x"]


def test_fit_keys_follow_each_pipes_law(model_text):
    rig = load_rig(PHYS)
    rest = ["damping", "friction", "polytropic_exponent", C.DELAY_KEY, "air_spring.volume",
            "air_spring.effective_area_slope"]
    assert C.default_keys(rig) == ["narrow.valve_C", "wide.valve_C", *rest]
    assert "narrow.length" in C.fit_keys(rig) and "narrow.restriction" not in C.fit_keys(rig)
    lam = parse_rig(model_text)
    assert C.default_keys(lam) == ["narrow.restriction", "wide.restriction", *rest]
    assert "wide.valve_C" not in C.fit_keys(lam)


def test_step_openings_shift_the_mask_like_the_plant():
    """StepOpenings (the fit's valve openings per RK4 step, a logistic switch) moves each switch
    by the same time as the plant's delayed, sample-ramped openings (recording.
    delayed_openings): equal integrals, means within a few % of a step, whole and fractional
    delays; its d-slope is the finite difference's; symbolic = numeric."""
    rig = load_rig(PHYS)
    dt, n = 1e-3, 400
    mask = np.where(np.arange(n) < 120, 1, np.where(np.arange(n) < 250, 2, 3))
    steps = np.arange(0, n - 2 * C.RK4_STEP - 150, C.RK4_STEP, dtype=float)
    op = C.StepOpenings.of(openings(rig, mask), steps, dt)
    fine = 200  # points per sample: the piecewise-linear openings integrate exactly (trapezoid)
    tt = np.arange((n - 1) * fine + 1) / fine
    seg = C.RK4_STEP * fine
    for d in (0.0, 0.015, 0.0123, 0.0504):
        w = delayed_openings(rig, mask, dt, d)
        wf = np.column_stack([np.interp(tt, np.arange(n), w[:, j]) for j in range(w.shape[1])])
        mean = np.array([[np.trapezoid(wf[int(a) * fine:int(a) * fine + seg + 1, j], dx=1 / fine)
                          / C.RK4_STEP for a in steps] for j in range(w.shape[1])])
        W, dW = op.numeric(d)
        assert np.max(np.abs(W.sum(1) - mean.sum(1))) < 1e-6
        assert np.max(np.abs(W - mean)) < 0.1
        h = 1e-7
        fd = (op.numeric(d + h)[0] - op.numeric(d - h)[0]) / (2 * h)
        assert np.max(np.abs(dW - fd)) < 1e-4 * np.max(np.abs(dW))
        sym = np.array(ca.Function("W", [], [op.symbolic(ca.DM(d))])()["o0"])
        assert np.allclose(sym, W, atol=1e-12)


def test_calibration_recovers_the_valve_delay(capsys):
    """A synthetic recording whose valves act 15 ms after the recorded mask; the model file
    says 10 ms: `--fit valve_delay` recovers the 15 ms within 2 ms (with its standard error)."""
    rig = load_rig(PHYS)
    assert rig.file.valves.delay == 0.010
    t, y, yd, m = excitation(1, T=6.0, n_switch=2)
    rec = synthesize(rig, t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=1, delay=0.015)
    fit = C.calibrate(rig, rec, [C.DELAY_KEY], n_windows=2)
    d, se = fit.values[C.DELAY_KEY], fit.stderr[C.DELAY_KEY]
    with capsys.disabled():
        print(f"\nvalve delay: true 15.000 ms, fitted {1e3 * d:.3f} +- {1e3 * se:.3f} ms "
              f"(start 10 ms), {fit.iterations} iterations, {fit.seconds:.1f} s")
    assert abs(d - 0.015) < 0.002 and 0 < se < 0.002


def test_fitted_valve_delay_goes_to_the_valves_table(model_text):
    out = C.fitted_model_text(PHYS.read_text(), {C.DELAY_KEY: 0.0153, "damping": 80.0})
    rig = parse_rig(out)
    assert rig.file.valves.delay == 0.0153 and rig.file.air_spring.damping == 80.0
    bare = "\n".join(ln for ln in PHYS.read_text().split("\n")
                     if not ln.startswith(("[valves]", "delay", "travel", "allow_closed")))
    assert parse_rig(C.fitted_model_text(bare, {C.DELAY_KEY: 0.02})).file.valves.delay == 0.02


def test_a_value_at_a_bound_of_its_variable_is_flagged():
    """`_at_bounds`: a parameter within AT_BOUND of either bound of its IPOPT variable (the
    delay's too) is flagged with the side; one inside is not."""
    lo, hi = np.array([-3.0, -3.0, -1.0]), np.array([3.0, 0.5, 9.0])
    par = np.array([-3.0 + 1e-4, 0.5 - 1e-4, 2.0])
    assert C._at_bounds(["friction", "polytropic_exponent", C.DELAY_KEY], par, lo, hi) == {
        "friction": "lower", "polytropic_exponent": "upper"}
    assert C._at_bounds(["damping"], np.array([-2.9]), lo[:1], hi[:1]) == {}


def test_a_fitted_value_stays_in_its_keys_documented_range():
    """eta's bounds are the key's range (`key_bounds`, from the model file's rules): n in
    [1, 1.67] from a start at 1 (a fit once wrote n = 0.978, a file the loader refuses)."""
    lo, hi = C._eta_bounds(["polytropic_exponent", "narrow.valve_C", "damping"],
                           np.array([1.0, 2.5e-9, 50.0]))
    assert lo[0] == 0.0 and hi[0] == pytest.approx(np.log(1.67))
    a, b = C.key_bounds("narrow.valve_C")
    assert (a, b) == (1e-12, 1e-5) and hi[1] == pytest.approx(min(C.ETA_MAX, np.log(b / 2.5e-9)))
    assert lo[2] == -C.ETA_MAX and C.key_bounds("damping")[0] == 0.0


@pytest.mark.slow
def test_the_default_fit_covers_a_rig_off_in_n_friction_delay_and_its_spring():
    """A rig off the model file in its valves, lines and damping (the benchmark's truth) and
    also in n (1.3 against 1.0), Coulomb friction (5 N against 0), the valve delay (15 against
    10 ms), the spring's volume (10 % larger) and its area slope (30 % flatter): the fit
    converges with n within 5 %, the volume, the slope and n / V_s within 3 %, the friction
    within 10 %, the delay within 1 ms and the damping within 10 % (the valve conductances
    absorb the unfitted line lengths, docs/model.md), every standard error positive, and
    replays another recording within 10 % (x) and 15 % (p_s); the valves and the damping alone
    (the default before) replayed such rigs at 31-107 %, the keys before the spring's at 49 %
    and 119 % (docs/model.md, "What the default fit covers"; scripts/calibration_variants.py);
    the model file as it was replays far off."""
    V, lam = 0.605e-3, -6.3e-2
    fit, r, r0 = calibrate_truth({"polytropic_exponent": 1.3, "friction": 5.0,
                                  C.DELAY_KEY: 0.015, "air_spring.volume": V,
                                  "air_spring.effective_area_slope": lam})
    v = fit.values
    assert all(e is None or e > 0 for e in fit.to_json()["standard_errors"].values())
    assert fit.converged and fit.status == "Solve_Succeeded" and abs(v["polytropic_exponent"] / 1.3 - 1) < 0.05
    assert abs(v["air_spring.volume"] / V - 1) < 0.03
    assert abs(v["polytropic_exponent"] / v["air_spring.volume"] / (1.3 / V) - 1) < 0.03
    assert abs(v["air_spring.effective_area_slope"] / lam - 1) < 0.03
    assert abs(v["friction"] / 5.0 - 1) < 0.1 and abs(v[C.DELAY_KEY] - 0.015) < 0.001
    assert abs(v["damping"] / TRUTH["damping"] - 1) < 0.1
    assert r.rms_error_x <= 0.10 * r.rms_x and r.rms_error_p_s <= 0.15 * r.rms_p_s
    assert r0.rms_error_x > 0.5 * r0.rms_x


def test_the_sprung_mass_is_identified_from_the_recordings_static_pressure():
    """A rig 5 % heavier than its model file (inflated to the same height): Sec. 3's static
    identification at the recording's mean pressure gives its mass within 0.5 %; the fit and
    the file it writes take it (`identified_mass`)."""
    heavy = parse_rig(PHYS.read_text().replace("sprung_mass = 115.0", "sprung_mass = 120.75"))
    t, y, yd, m = excitation(1, T=4.0, n_switch=2)
    rec = synthesize(heavy, t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=1)
    rig = load_rig(PHYS)
    fit_rig, (M, se, M0) = C.identified_mass(rig, rec)
    assert M0 == 115.0 and abs(M / 120.75 - 1) < 0.005 and 0 < se < 0.01 * M
    assert fit_rig.M == pytest.approx(M)
    text = C.fitted_model_text(PHYS.read_text(), {C.MASS_KEY: M})
    assert parse_rig(text).M == pytest.approx(M, rel=1e-5)
    assert "identified from the recording's start" in text


def test_the_lvdt_offset_is_read_at_the_records_start_and_removed():
    """A record from rest with its LVDT 0.5 mm off (the recording's x is from the static
    position): `lvdt_zero` reads the offset within its standard error (~1 um from 10 um of
    noise) and the replay of the offset record is the clean record's; cut 2.5 s in (in motion:
    p_s moves, or with the wide pipe open only x) nothing is read and the offset stays in the
    replay's error. Without the step a 0.5 mm
    offset in the benchmark's fit record left its replay at 23 % of x's rms (docs/model.md)."""
    rig = load_rig(PHYS)
    t, y, yd, m = excitation(2, T=6.0, n_switch=2)
    rec = synthesize(rig, t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=2)
    off = Recording(rec.t, rec.y, rec.x + 5e-4, rec.p_s, rec.valves)
    zeroed, (b, se) = R.lvdt_zero(rig, off)
    assert 0 < se < 5e-6 and abs(b - 5e-4) < 3 * se + 1e-6
    assert np.max(np.abs(zeroed.x - (rec.x + 5e-4 - b))) < 1e-12
    clean, offset = replay(rig, rec).to_json(), replay(rig, off).to_json()
    assert offset["lvdt_offset"] == pytest.approx(b, abs=1e-12) and abs(clean["lvdt_offset"]) < 3 * se
    assert offset["rms_error_x"] == pytest.approx(clean["rms_error_x"], rel=1e-3)
    assert offset["rms_error_x"] < 0.05 * offset["rms_x"]
    k = 2500
    moving = Recording(off.t[k:] - off.t[k], off.y[k:], off.x[k:], off.p_s[k:], off.valves[k:])
    assert R.lvdt_zero(rig, moving) == (moving, None)
    r = replay(rig, moving)
    assert r.lvdt_offset is None and r.rms_error_x > 0.5 * 5e-4
    # the wide pipe open throughout: cut 2.5 s in, p_s is quiet (0.3 % of its mean) but x is not
    wide = synthesize(rig, t, y, yd, np.full(len(t), 2), noise_x=1e-5, noise_p=100.0, seed=2)
    cut = Recording(wide.t[k:] - wide.t[k], wide.y[k:], wide.x[k:], wide.p_s[k:], wide.valves[k:])
    assert R.starts_at_rest(rig, cut) and R.lvdt_zero(rig, cut) == (cut, None)


def test_calibrate_reports_the_lvdt_offset_it_removed(tmp_path):
    """`pneugen calibrate --json` on the model file's own record with its LVDT 0.4 mm off: the
    offset it removed, with its standard error, and the file's narrow valve_C back within three
    standard errors (the clean record's fit gives the same value to 1e-14 relative: it sees the
    same x; without the step a 0.5 mm offset pulled the benchmark's narrow valve_C to 0.74e-9
    for 3.25e-9, docs/model.md); the offset is not a model-file key (the board takes its own
    zero at power-on)."""
    rig = load_rig(PHYS)
    t, y, yd, m = excitation(1, T=4.0, n_switch=2)
    rec = synthesize(rig, t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=1)
    path = tmp_path / "off.csv"
    write_recording(path, Recording(rec.t, rec.y, rec.x + 4e-4, rec.p_s, rec.valves))
    r = run_cli("calibrate", "--model", PHYS, "--recording", path, "--fit", "narrow.valve_C",
                "--json", "--out", tmp_path / "off.toml", timeout=600)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    z = out["lvdt_offset"]
    assert abs(z["value"] - 4e-4) < 3 * z["standard_error"] + 1e-6 and z["standard_error"] < 5e-6
    C_n, se = C.current_value(rig, "narrow.valve_C"), out["standard_errors"]["narrow.valve_C"]
    assert abs(out["parameters"]["narrow.valve_C"] - C_n) < 3 * se < 0.2 * C_n
    assert "offset" not in (tmp_path / "off.toml").read_text()


def _resonant_record(rig, cut: float):
    """A 1 mm tone at the narrow configuration's resonance (3.2 Hz) from rest for 4.5 s, the
    wide pipe opened at 3.8 s, the first `cut` s removed."""
    t = np.arange(4501) / 1000.0
    y, yd = 1e-3 * np.sin(2 * np.pi * 3.2 * t), 2e-3 * np.pi * 3.2 * np.cos(2 * np.pi * 3.2 * t)
    m = np.where(t >= 3.8, 2, 1)
    rec = synthesize(rig, t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=1)
    k = int(round(cut * 1000))
    return Recording(rec.t[k:] - rec.t[k], rec.y[k:], rec.x[k:], rec.p_s[k:], rec.valves[k:])


def test_a_recording_that_does_not_start_at_rest_is_fitted_at_the_files_mass(tmp_path):
    """Cut 3 s into a resonance, the start window's spring pressure swings by ~28 % of its mean:
    the mass Sec. 3 would read there is not taken; the fit goes on at the model file's, with a
    one-line warning naming it (--keep-mass: the same, without the warning). From rest, the
    same record's mass is identified, and the motion the tone makes in its first 0.1 s counts
    in the mass's standard error (it is 0.9 % off there)."""
    rig = load_rig(PHYS)
    moving = _resonant_record(rig, 3.0)
    with pytest.warns(C.CalibrationWarning, match="does not start at rest"):
        assert C.identified_mass(rig, moving) == (rig, None)
    _, (M, se, _) = C.identified_mass(rig, _resonant_record(rig, 0.0))
    assert abs(M - rig.M) < 3 * se and se > 0.003 * M
    path = tmp_path / "r.csv"
    write_recording(path, moving)
    base = ["calibrate", "--model", PHYS, "--recording", path, "--fit", "damping", "--json"]
    for out, more in (("a.toml", []), ("b.toml", ["--keep-mass"])):
        r = run_cli(*base, "--out", tmp_path / out, *more, timeout=600)
        assert r.returncode == 0, r.stderr
        warned = [ln for ln in r.stderr.splitlines() if ln.startswith("pneugen: warning:")]
        assert warned == [] if more else (len(warned) == 1 and "does not start at rest" in
                                          warned[0] and "115 kg" in warned[0])
        assert set(json.loads(r.stdout)["parameters"]) == {"damping"}
        assert load_rig(tmp_path / out).M == rig.M
        assert "identified from" not in (tmp_path / out).read_text()


@pytest.mark.slow
def test_a_recording_at_another_load_is_fitted_at_its_own_mass():
    """The benchmark's truth 5 % heavier than the file: the default fit replays another
    recording within 10 % / 15 % (at the file's mass it was 177 %: docs/model.md)."""
    text = PHYS.read_text()
    truth = parse_rig(C.fitted_model_text(text.replace("sprung_mass = 115.0",
                                                       "sprung_mass = 120.75"), TRUTH))
    recs = []
    for seed in (1, 2):
        t, y, yd, m = excitation(seed, T=30.0, n_switch=6)
        recs.append(synthesize(truth, t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=seed))
    fit = C.calibrate(load_rig(PHYS), recs[0])
    assert abs(fit.values[C.MASS_KEY] / 120.75 - 1) < 0.005
    r = replay(parse_rig(C.fitted_model_text(text, fit.values)), recs[1])
    assert r.rms_error_x <= 0.10 * r.rms_x and r.rms_error_p_s <= 0.15 * r.rms_p_s


def test_a_fit_stops_at_its_time_limit_with_its_last_iterate(tmp_path, monkeypatch):
    """IPOPT's wall clock is bounded (default `TIME_LIMIT`, 240 s: the issue's 5 minutes of
    fitting): past it the fit returns its last iterate, not converged, with IPOPT's status; a
    limit outside its range is one line before any work. The limit here is 1 us (the range's
    floor lowered for the test), which no IPOPT iteration meets on any machine: the outcome does
    not depend on the machine's speed."""
    rig = load_rig(PHYS)
    t, y, yd, m = excitation(1, T=3.0, n_switch=1)
    rec = synthesize(rig, t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=1)
    monkeypatch.setattr(C, "TIME_LIMIT_RANGE", (1e-9, C.TIME_LIMIT_RANGE[1]))
    fit = C.calibrate(rig, rec, ["damping", "friction"], n_windows=1, time_limit=1e-6)
    assert not fit.converged and fit.status == "Maximum_WallTime_Exceeded"
    assert all(np.isfinite(v) for v in fit.values.values())
    for bad in ("0", "nan", "1e9"):
        cp = run_cli("calibrate", "--model", PHYS, "--recording", _recording(tmp_path), "--out",
                     tmp_path / "o.toml", "--time-limit", bad)
        assert_one_line_error(cp, "time limit", code=2)
        assert not (tmp_path / "o.toml").exists()
