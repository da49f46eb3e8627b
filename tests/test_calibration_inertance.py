"""Calibration of a model with an inertive line (calibration/fit.py: ROS2 steps in the shooting
intervals): the interval map follows the plant through a valve switch where RK4 at the same
step cannot follow the tube's node; a short fit recovers a perturbed valve_C and damping; the
CLI fits and replays an inertive model."""

import json

import casadi as ca
import numpy as np
import pytest

from pneugen.bench.calibrate import excitation
from pneugen.calibration import fit as C
from pneugen.calibration.recording import (delayed_openings, openings, synthesize,
                                           write_recording)
from pneugen.model.rigfile import load_rig, parse_rig
from pneugen.sim.plant import plant, simulate_fixed

from .helpers import ROOT, run_cli

PHYS = ROOT / "models" / "nieto2011_physical.toml"
TEXT = PHYS.read_text().replace("valve_m = 0.5\n", "valve_m = 0.5\ninertance = true\n", 1)
TRUTH = {"wide.valve_C": 4.5e-8, "damping": 120.0}  # the start: 6e-8 (the file), 80 N s/m


def _rig(values=None):
    """The physical model file with the narrow line inertive, `values` written in."""
    return parse_rig(C.fitted_model_text(TEXT, values or {}))


def _intervals(Phi, rig, y, yd, m, xi0, s0, n):
    """X at the end of n shooting intervals from sample s0 (the fit's openings at the rig's
    delay, eta = 0)."""
    S = C.RK4_STEP * C.INTERVAL
    steps = np.arange(s0, s0 + n * S, C.RK4_STEP, dtype=float)
    W = C.StepOpenings.of(openings(rig, m), steps, 1e-3).numeric(rig.file.valves.delay)[0]
    x, out = xi0, []
    for k in range(n):
        a = s0 + k * S
        x = np.array(Phi(x, np.vstack([y[a:a + S + 1], yd[a:a + S + 1]]),
                         W[:, k * C.INTERVAL:(k + 1) * C.INTERVAL], ca.DM(0, 1))).ravel()
        out.append(x)
    return np.array(out)


def test_ros2_intervals_follow_the_plant_where_rk4_cannot(capsys):
    """15 shooting intervals (150 ms) through the switch that opens the inertive narrow line,
    from the plant's state: ROS2 (the default for this rig) within 0.2 % of the swing of x and
    p_s of the plant's SDIRK3 (10 steps per sample), and within 30 % of the tube node's swing
    (it jumps within 0.1 ms of the switch); RK4 at the same 2 ms steps leaves the node (its
    ~1e4 1/s mode, h lambda ~ -20, far outside RK4's region; the valve law's saturation keeps it
    finite) and misses p_s several times more."""
    rig = _rig()
    t, y, yd, m = excitation(1, T=5.0, n_switch=2)
    n = 2700
    t, y, yd, m = t[:n], y[:n], yd[:n], m[:n]
    assert list(np.flatnonzero(np.diff(m)) + 1) == [2407, 2525]  # 2 -> 1 at 2.525 s (+ 10 ms)
    W = delayed_openings(rig, m, 1e-3, rig.file.valves.delay)
    xi = simulate_fixed(plant(rig, 1e-3, 10), y, yd, W)
    s0, k = 2480, 15
    ref = xi[s0 + 10:s0 + 10 * k + 1:10]
    swing = np.ptp(xi[s0:s0 + 10 * k + 1], axis=0)
    err = {}
    for method in ("ros2", "rk4"):
        Phi = C.interval_function(rig, [], np.zeros(0), 1e-3, method)
        got = _intervals(Phi, rig, y, yd, m, xi[s0], s0, k)
        err[method] = np.nanmax(np.abs(got - ref), axis=0) / swing
    with capsys.disabled():
        for method, e in err.items():
            print(f"\n{method}: max error / swing over 150 ms: x {e[0]:.2e}, p_s {e[2]:.2e}, "
                  f"mdot {e[4]:.2e}, p_m {e[5]:.2e}")
    ros2, rk4 = err["ros2"], err["rk4"]
    assert np.all(np.isfinite(ros2)) and ros2[0] < 2e-3 and ros2[2] < 2e-3 and ros2[5] < 0.3
    assert not rk4[5] < 1.0 and not rk4[2] < 3 * ros2[2]


def test_calibration_of_an_inertive_model_recovers_valve_C_and_damping(capsys):
    """8 s, four switches (two windows), noise 10 um and 100 Pa, the recording from the truth's
    plant at 4 SDIRK3 steps per sample (at one, the plant's own error on the stiff column reads
    as a 40 % lower narrow valve_C to the fit, noise-free and started at the truth); wide.valve_C
    started 33 % high, the damping 33 % low: both within 3 standard errors and 5 % of the truth,
    in a converged fit. (The narrow line's valve_C, in series with its inertive tube, is not
    identified by so short a record: 17-21 % standard error.)"""
    t, y, yd, m = excitation(1, T=8.0, n_switch=4)
    rec = synthesize(_rig(TRUTH), t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=1, substeps=4)
    fit = C.calibrate(_rig({"damping": 80.0}), rec, list(TRUTH), n_windows=3)
    with capsys.disabled():
        print()
        for k in fit.keys:
            v = fit.values[k]
            print(f"{k}: {v:.4g} +- {fit.stderr[k]:.2g} (truth {TRUTH[k]:.4g}, start "
                  f"{fit.start[k]:.4g})")
        print(f"{fit.iterations} iterations, {fit.seconds:.1f} s")
    assert fit.converged
    for k, v in TRUTH.items():
        assert abs(fit.values[k] - v) < 3 * fit.stderr[k] and abs(fit.values[k] / v - 1) < 0.05


def test_cli_calibrates_and_replays_an_inertive_model(tmp_path):
    """`pneugen calibrate` takes an inertive model (exit 0, no refusal): fits the damping of a
    2 s recording (one switch, noise 10 um, 100 Pa) from 80 to within 5 % of 120 N s/m and writes
    a model file that keeps the inertance; `pneugen replay` of it follows the noise-free record
    within 2 % (x) and 3 % (p_s) of their rms, the start's replay several times worse. (Replay
    starts at the first sample, its velocity a difference of x: on a 2 s noisy record that kick
    alone is ~40 % of x's rms, whatever the model.)"""
    t, y, yd, _ = (a[:2001] for a in excitation(3, T=3.0, n_switch=0))
    m = np.where(t < 1.2, 1, 2)
    recs = {name: write_recording(tmp_path / f"{name}.csv", synthesize(
        _rig(TRUTH), t, y, yd, m, noise_x=1e-5 * k, noise_p=100.0 * k, seed=3, substeps=4))
        for name, k in (("noisy", 1), ("clean", 0))}
    model = tmp_path / "m.toml"
    model.write_text(C.fitted_model_text(TEXT, {**TRUTH, "damping": 80.0}))
    out = tmp_path / "fitted.toml"
    cp = run_cli("calibrate", "--model", model, "--recording", recs["noisy"], "--out", out,
                 "--fit", "damping", "--json", check=True)
    fit = json.loads(cp.stdout)
    assert abs(fit["parameters"]["damping"] / 120.0 - 1) < 0.05, fit
    rig = load_rig(out)
    assert rig.pipe("narrow").connection.inertance
    assert rig.file.air_spring.damping == pytest.approx(fit["parameters"]["damping"], rel=1e-5)
    rep = {m: json.loads(run_cli("replay", "--model", m, "--recording", recs["clean"], "--json",
                                 check=True).stdout) for m in (out, model)}
    assert rep[out]["relative_error_x"] < 0.02 and rep[out]["relative_error_p_s"] < 0.03, rep
    assert rep[model]["relative_error_x"] > 3 * rep[out]["relative_error_x"], rep


def test_inertive_fit_recovers_the_valve_delay():
    """`--fit valve_delay` through the ROS2 intervals (each 2 ms step's mean openings,
    `StepOpenings`, for both of its ROS2 steps): valves acting 15 ms after the mask, the model
    file saying 10 ms; 6 s, two switches: within 1 ms, with its standard error."""
    rig = _rig()
    t, y, yd, m = excitation(1, T=6.0, n_switch=2)
    rec = synthesize(rig, t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=1, delay=0.015,
                     substeps=4)
    fit = C.calibrate(rig, rec, [C.DELAY_KEY], n_windows=2)
    d, se = fit.values[C.DELAY_KEY], fit.stderr[C.DELAY_KEY]
    assert fit.converged and abs(d - 0.015) < 0.001 and 0 < se < 0.001
