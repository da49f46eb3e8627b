"""The simulated rig: plant integration against CVODES, the controller rule, scenarios, the loop,
the assumption checks, and Eq. (20)-(21) against the nonlinear simulation."""

import math

import casadi as ca
import numpy as np
import pytest

from pneugen.control.switching import SwitchingController
from pneugen.errors import ModelFileError
from pneugen.model import numeric as N
from pneugen.model.formulas import formulas
from pneugen.model.rigfile import parse_rig
from pneugen.sim.excitation import build_excitation
from pneugen.sim.integrator import stability_function
from pneugen.sim.plant import plant, simulate_fixed, simulate_reference
from pneugen.sim.run import damping_for_ratio, expand_modes, run_scenario
from pneugen.sim.scenario import load_scenario, resolve_frequency
from pneugen.sim.transients import analyse_switch

from .helpers import ROOT, assert_one_line_error, run_cli

SCEN = ROOT / "models" / "scenarios"
FS = 1000.0


# ------------------------------------------------------------------ integrator
def test_sdirk3_is_l_stable_and_barely_damps_the_mass_mode():
    assert abs(stability_function(-1e9)) < 1e-6
    assert abs(stability_function(-6.5)) < 0.2  # the wide pipe's pole at 1 kHz
    w_h = 2 * math.pi * 2.26 / FS
    assert 1 - abs(stability_function(1j * w_h)) < 1e-8  # numerical damping per step


@pytest.mark.parametrize("case", ["wide", "narrow", "switch"])
def test_fixed_step_plant_matches_cvodes(rig, case):
    """Fixed-step SDIRK3 at 1 kHz against CVODES (rtol 1e-9): within 0.5 % rms."""
    f, A = {"wide": (2.26, 1e-4), "narrow": (3.2, 1e-3), "switch": (2.5, 1e-3)}[case]
    t = np.arange(int(6 * FS) + 1) / FS
    w = 2 * math.pi * f
    y, yd = A * np.sin(w * t), A * w * np.cos(w * t)
    C = {"wide": np.full_like(t, 1e-5), "narrow": np.full_like(t, 1e-8),
         "switch": np.where(t < 2.0, 1e-8, 1e-5)}[case]
    ref = simulate_reference(rig, lambda ts: (A * ca.sin(w * ts), A * w * ca.cos(w * ts)), t, C)
    xs = simulate_fixed(plant(rig, 1 / FS), y, yd, C)
    err = np.sqrt(np.mean((xs[:, 0] - ref[:, 0]) ** 2)) / np.sqrt(np.mean(ref[:, 0] ** 2))
    assert err < 5e-3
    assert err < 1e-3 or case == "switch"


def test_plant_at_rest_stays_at_rest(rig):
    pl = plant(rig, 1 / FS)
    n = 2000
    xs = simulate_fixed(pl, np.zeros(n), np.zeros(n), np.full(n, 1e-5))
    assert np.max(np.abs(xs[:, 0])) < 1e-12


# ------------------------------------------------------------------ controller
def test_two_pipe_rule_is_the_fixed_point_rule(rig):
    ctl = SwitchingController(rig)
    f_tr = formulas(rig).f_tr
    fs_ = np.concatenate([np.linspace(0.3, f_tr * 0.999, 200), np.linspace(f_tr * 1.001, 20, 200)])
    narrow = [p.name for p in rig.pipes].index("narrow")
    wide = 1 - narrow
    for f in fs_:
        assert ctl.best_pipe(f) == (narrow if f < f_tr else wide)


def test_n_pipe_rule_picks_the_lowest_transmissibility(model_text):
    head = model_text.split("[[pipe]]")[0]
    tail = model_text.split("[estimator]")[1]
    pipes = "".join(f'[[pipe]]\nname = "{n}"\nrestriction = {c}\n\n'
                    for n, c in (("narrow", 1e-8), ("medium", 4e-8), ("wide", 1e-5)))
    rig = parse_rig(head + pipes + "[estimator]" + tail)
    assert [p.name for p in rig.pipes] == ["narrow", "medium", "wide"]
    ctl = SwitchingController(rig)
    picks = set()
    for f in np.geomspace(0.5, 20, 160):
        T = [N.transmissibility(rig, p.restriction, [2 * math.pi * f])[0] for p in rig.pipes]
        assert ctl.best_pipe(f) == int(np.argmin(T))
        picks.add(ctl.best_pipe(f))
    assert picks >= {0, 2}


def test_hysteresis_dwell_and_invalid_hold(rig):
    ctl = SwitchingController(rig)
    f_tr = formulas(rig).f_tr
    n = 3000
    f = np.full(n, 2.0)
    f[1000:] = f_tr * 1.01  # inside the hysteresis band: no switch
    f[1500:] = f_tr * 1.2  # clearly above: switch to wide
    f[1600:] = 1.5  # back below, but within the dwell (0.5 s): wait
    valid = np.ones(n, bool)
    valid[2500:] = False
    f[2500:] = 6.0  # invalid estimates are ignored
    pipe = ctl.run(f, valid)
    wide = [p.name for p in rig.pipes].index("wide")
    assert pipe[0] == ctl.safe and np.all(pipe[:1500] == ctl.safe)
    assert pipe[1500] == wide
    k = np.flatnonzero(pipe[1500:] != wide)[0] + 1500
    assert k == 1500 + ctl.dwell  # switched back exactly when the dwell ended
    assert np.all(pipe[2500:] == pipe[2499])


def test_controller_step_function_matches_numpy(rig):
    ctl = SwitchingController(rig)
    f = ctl.step_function()
    rng = np.random.default_rng(2)
    fh = np.abs(rng.normal(2.6, 0.5, 4000))
    va = rng.uniform(size=4000) > 0.1
    st = np.array(ctl.initial_state())
    out = []
    for a, b in zip(fh, va):
        st2, p = f(st, a, float(b))
        st = np.array(st2).ravel()
        out.append(float(p))
    np.testing.assert_array_equal(np.array(out, int), ctl.run(fh, va))


# ------------------------------------------------------------------ scenarios
def test_paper_scenarios_load(rig):
    for name in ("fig8", "fig9", "fig10a", "fig10b", "iso8608_c", "road_rig"):
        sc = load_scenario(SCEN / f"{name}.toml")
        ex = build_excitation(sc, rig, FS)
        assert len(ex.t) > 1000 and np.all(np.isfinite(ex.y))
    sc = load_scenario(SCEN / "fig10a.toml")
    assert resolve_frequency("peak:narrow", rig, "x") == pytest.approx(formulas(rig).pipes[0].f_peak)
    assert resolve_frequency("f_tr*1.5", rig, "x") == pytest.approx(1.5 * formulas(rig).f_tr)


@pytest.mark.parametrize("body,fragment", [
    ('[excitation]\nkind = "square"\n', "must be one of"),
    ('[excitation]\nkind = "piecewise"\n[[excitation.segment]]\nduration = -1.0\namplitude = 1e-3\n'
     'frequency = 2.0\n', "duration = -1.0: must be in [0.001, 3600]"),
    ('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 1.0\namplitude = 1e-3\n'
     'frequency = 600.0\n', "frequency = 600.0: must be in [0.01, 100]"),
    ('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 1.0\namplitude = 1e-3\n'
     'frequency = "f_tr*-1"\n', "must be a number (Hz)"),
    ('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 1.0\namplitude = 1e-3\n'
     'frequency = "f_tr*1.2.3"\n', "must be a number (Hz)"),
    ('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 1.0\namplitude = 1e300\n'
     'frequency = 2.0\n', "amplitude = 1e+300: must be in [1e-07, 0.1]"),
    ('[excitation]\nkind = "harmonic"\nseed = -1\n[[excitation.segment]]\nduration = 1.0\n'
     'amplitude = 1e-3\nfrequency = 2.0\n', "seed = -1: must be in [0, 4.29497e+09]"),
    ('[excitation]\nkind = "road"\nroad_class = "C"\nspeed = 10.0\nduration = 1e9\n',
     "duration = 1000000000.0: must be in [0.001, 3600]"),
    ('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 1.0\namplitude = 1e-3\n'
     'frequency = "peak:medium"\n', "no pipe named 'medium'"),
    ('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 1.0\namplitude = 1e-3\n'
     'frequency = "fast"\n', "must be a number (Hz)"),
    ('[excitation]\nkind = "chirp"\namplitude = 1e-3\n', "needs f_start, f_end, duration"),
    ('[excitation]\nkind = "csv"\npath = "gappy.csv"\n', "uniformly sampled"),
    ('[excitation]\nkind = "road"\nroad_class = "Z"\nspeed = 10.0\nduration = 5.0\n', "must be one of"),
    ('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 1.0\namplitude = 1e-3\n'
     'frequency = 2.0\n[loop]\nmeasured = "acceleration"\n', "must be one of 'response'"),
])
def test_bad_scenarios_are_refused(tmp_path, rig, body, fragment):
    t = np.arange(3000) / FS
    (tmp_path / "gappy.csv").write_text("t,y\n" + "".join(
        f"{a:.6f},{b:.6e}\n" for a, b in zip(np.delete(t, 100), np.delete(np.sin(t), 100))))
    p = tmp_path / "s.toml"
    p.write_text(body)
    with pytest.raises(ModelFileError) as ei:
        sc = load_scenario(p)
        build_excitation(sc, rig, FS)
    assert fragment in str(ei.value), str(ei.value)
    assert "\n" not in str(ei.value)


def test_unknown_modes_are_refused(rig):
    sc = load_scenario(SCEN / "fig8.toml")
    with pytest.raises(ModelFileError, match="unknown mode 'magic'"):
        expand_modes(rig, sc, ["magic"])
    with pytest.raises(ModelFileError, match="no pipe named 'medium'"):
        expand_modes(rig, sc, ["passive:medium"])
    with pytest.raises(ModelFileError, match="needs \\[\\[loop.switch\\]\\]"):
        expand_modes(rig, sc, ["scheduled"])


def test_cli_refuses_a_bad_scenario(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[excitation]\nkind = "square"\n')
    assert_one_line_error(run_cli("simulate", "--scenario", p), "kind = 'square'", code=2)
    assert_one_line_error(run_cli("simulate", "--scenario", tmp_path / "no.toml"),
                          "scenario file not found", code=2)


# ------------------------------------------------------------------ the loop
def _short(tmp_path, body):
    p = tmp_path / "s.toml"
    p.write_text(body)
    return load_scenario(p)


def test_adaptive_loop_follows_the_oracle_on_a_step(tmp_path, rig):
    sc = _short(tmp_path, '[excitation]\nkind = "piecewise"\nnoise_variance = 5e-9\n'
                '[[excitation.segment]]\nduration = 4.0\namplitude = 2e-3\nfrequency = 1.8\n'
                '[[excitation.segment]]\nduration = 4.0\namplitude = 1e-3\nfrequency = 5.0\n'
                '[loop]\nmeasured = "excitation"\n')
    run = run_scenario(rig, sc, ["adaptive:paper", "oracle:paper", "adaptive:transient"],
                       progress=False)
    a, o = run.results["adaptive:paper"], run.results["oracle:paper"]
    delay = rig.file.valves.delay  # the valves act this much after the command
    assert o.switch_times() == [pytest.approx(4.0 + delay, abs=1e-9)]
    assert len(a.switch_times()) == 1 and abs(a.switch_times()[0] - 4.0 - delay) < 0.3
    ra, ro, rt = (run.summary()["modes"][m]["rms_x"]
                  for m in ("adaptive:paper", "oracle:paper", "adaptive:transient"))
    assert ra <= 1.15 * ro  # (the 1.05 target is for the paper's cases: the benchmark report)
    assert rt < ra  # the transient law damps the switch's ringing


def test_loop_stops_when_the_height_leaves_the_valid_range(tmp_path, rig):
    """The wide pipe excited at its resonance: |X/Y| ~ 420, 1 mm in -> the stroke is exceeded."""
    sc = _short(tmp_path, '[excitation]\nkind = "harmonic"\n[[excitation.segment]]\n'
                'duration = 60.0\namplitude = 1e-3\nfrequency = "peak:wide"\n')
    run = run_scenario(rig, sc, ["passive:wide"], progress=False)
    r = run.results["passive:wide"]
    assert r.stopped and "left the valid range" in r.stopped
    assert 0 < r.t[-1] < 60.0 and np.all(np.isfinite(r.x))
    z = rig.z0 + r.x - r.y
    assert z.min() >= rig.characteristic.z_min and z.max() <= rig.characteristic.z_max


def test_reynolds_check_flags_turbulent_pipe_flow(tmp_path, model_text):
    import re

    text = re.sub(r"\ndiameter = 0.0014 +#[^\n]*", "", model_text)  # narrow: diameter unknown
    rig = parse_rig(text)
    assert rig.pipe("wide").diameter == 0.008 and rig.pipe("narrow").diameter is None
    sc = _short(tmp_path, '[excitation]\nkind = "harmonic"\n[[excitation.segment]]\n'
                'duration = 5.0\namplitude = 3e-3\nfrequency = 2.0\n')
    run = run_scenario(rig, sc, ["passive:wide", "passive:narrow"], progress=False)
    msg = run.results["passive:wide"].assumptions.messages()
    assert any("not laminar" in m for m in msg), msg
    assert run.results["passive:narrow"].assumptions.laminar_ok is None  # diameter unknown


def test_damping_ratio_helper(rig):
    c = damping_for_ratio(rig, 0.05)
    assert c == pytest.approx(2 * 0.05 * math.sqrt(formulas(rig).K * rig.M))


def test_simulate_json(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[excitation]\nkind = "harmonic"\nnoise_variance = 5e-9\n[[excitation.segment]]\n'
                 'duration = 3.0\namplitude = 1e-3\nfrequency = 2.0\n[loop]\nmeasured = "excitation"\n')
    import json

    cp = run_cli("simulate", "--scenario", p, "--json", "--modes", "adaptive,passive:narrow",
                 check=True)
    obj = json.loads(cp.stdout)
    assert set(obj["modes"]) == {"adaptive", "passive:narrow"}
    for m in obj["modes"].values():
        assert set(m) >= {"rms_x", "peak_x", "switches", "switch_times", "wrong_side_time"}
        assert m["rms_x"] > 0 and m["peak_x"] >= m["rms_x"]


# ------------------------------------------------------------------ transients
@pytest.mark.parametrize("name", ["fig10a", "fig10b"])
def test_eq20_21_predict_the_simulated_transient(rig, name):
    sc = load_scenario(SCEN / f"{name}.toml")
    run = run_scenario(rig, sc, ["scheduled"], progress=False)
    tr = analyse_switch(rig, run.excitation, run.results["scheduled"], 2.0, name)
    rel = np.sqrt(np.mean((tr.x_eq20 - tr.x_sim) ** 2)) / np.sqrt(np.mean(tr.x_sim ** 2))
    assert rel < 0.02
    if name == "fig10b":  # the print's two initial conditions miss the pressure state
        rel_p = np.sqrt(np.mean((tr.x_eq20_printed - tr.x_sim) ** 2)) / np.sqrt(np.mean(tr.x_sim ** 2))
        assert rel_p > 10 * rel


def test_generic_driver_equals_the_python_fast_path():
    """harness + the Python controller one sample at a time (sim.harness.run_loop) == the
    mapaccum loop (sim.loop.run_closed), every sample."""
    import dataclasses

    from pneugen.identify.mass import startup_rig
    from pneugen.model.rigfile import load_rig
    from pneugen.sim.excitation import build_excitation
    from pneugen.sim.harness import run_loop
    from pneugen.sim.loop import PythonCounts, loop_harness, loop_result, run_closed
    from pneugen.sim.scenario import load_scenario

    rig = load_rig()
    for name in ("fig8_base", "fig8"):
        sc = load_scenario(ROOT / "models" / "scenarios" / f"{name}.toml")
        ex = build_excitation(sc, rig, rig.estimator.sample_rate)
        n = 3000
        ex = dataclasses.replace(ex, t=ex.t[:n], y=ex.y[:n], yd=ex.yd[:n], noise=ex.noise[:n],
                                 f_true=ex.f_true[:n])
        meas = sc.file.loop.measured
        fast = run_closed(rig, ex, meas, False, startup_rig(rig), design_rig=rig)
        pc = PythonCounts(rig, False, startup_rig(rig), design_rig=rig, measured=meas)
        rec = run_loop(loop_harness(rig, meas), pc, ex, pc.law.valves[pc.law.safe])
        slow = loop_result(rig, ex, rec, "generic", pc.law.valves, pc.law.safe, 0.0)
        np.testing.assert_array_equal(slow.pipe, fast.pipe)
        np.testing.assert_array_equal(slow.x, fast.x)
        np.testing.assert_array_equal(slow.C_r, fast.C_r)
        np.testing.assert_array_equal(slow.f_hat, fast.f_hat)
        np.testing.assert_array_equal(slow.healthy, fast.healthy)


def test_plant_valve_delay_from_scenario_and_cli(tmp_path):
    """The plant's own valve delay: `[loop] plant_valve_delay` and `--plant-valve-delay` give the
    same run, and a mismatch changes it; a bad value is one line."""
    import json

    text = (SCEN / "fig10a.toml").read_text().replace("[loop]\n", "[loop]\nplant_valve_delay = 0.0\n", 1)
    sc = tmp_path / "mismatch.toml"
    sc.write_text(text)
    base = ["simulate", "--modes", "adaptive", "--json"]
    a = json.loads(run_cli(*base, "--scenario", sc, check=True).stdout)["modes"]["adaptive"]
    b = json.loads(run_cli(*base, "--scenario", SCEN / "fig10a.toml", "--plant-valve-delay", "0",
                           check=True).stdout)["modes"]["adaptive"]
    c = json.loads(run_cli(*base, "--scenario", SCEN / "fig10a.toml", check=True).stdout)
    assert a == b
    assert a["switch_times"] != c["modes"]["adaptive"]["switch_times"] or \
        a["rms_x"] != c["modes"]["adaptive"]["rms_x"]
    cp = run_cli(*base, "--scenario", SCEN / "fig10a.toml", "--plant-valve-delay", "0.5")
    assert_one_line_error(cp, "plant valve delay", code=2)


def test_the_remainder_is_the_plant_less_its_linearisation_and_second_order(rig):
    """`model.plant.remainder_function` (the observer's nonlinear prediction) equals Eq. (1)'s
    right-hand side (`plant_function`, this rig has no bellows force inside its range) less its
    value at rest and its derived linearisation (`linear_matrices`), for both pipes; at a small
    deviation it is quadratic (doubling it quadruples g: no constant or linear part left)."""
    from pneugen.model.plant import equilibrium, plant_function, remainder_function
    g, f = remainder_function(rig), plant_function(rig)
    xs = equilibrium(rig)
    dxi, u = np.array([3e-3, 0.05, 2e3, -1e3]), np.array([1e-3, 0.02])
    for C in (p.restriction for p in rig.pipes):
        A, B = N.linear_matrices(rig, C)
        ref = (np.array(f(xs + dxi, u, C)).ravel() - np.array(f(xs, [0.0, 0.0], C)).ravel()
               - A @ dxi - B @ u)
        got = np.array(g(dxi, u, C)).ravel()
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())
        small, twice = (np.array(g(k * dxi, k * u, C)).ravel() for k in (1e-3, 2e-3))
        np.testing.assert_allclose(twice[1:], 4.0 * small[1:], rtol=0.005)  # quadratic
        assert got[0] == 0.0 and np.abs(got[1:]).min() > 0.0


def test_the_line_remainder_with_eq2_as_its_flow_is_the_laminar_remainder(rig):
    """`model.plant.line_remainder_function` (a physical line's remainder, its flow q given)
    with q = Eq. (2)'s flow at the state equals `remainder_function` at that restriction, for
    both pipes; with q = 0 and C = 0 the two agree as well (the flow's part is the same term)."""
    from pneugen.model.plant import line_remainder_function, remainder_function
    g, gl = remainder_function(rig), line_remainder_function(rig)
    p_star = rig.file.rig.atmospheric_pressure + rig.static_gauge_pressure
    p0 = rig.gas_datum
    dxi, u = np.array([3e-3, 0.05, 2e3, -1e3]), np.array([1e-3, 0.02])
    for C in [p.restriction for p in rig.pipes] + [0.0]:
        q = C / 2 * ((p_star + dxi[3] - p0) ** 2 - (p_star + dxi[2] - p0) ** 2)
        ref = np.array(g(dxi, u, C)).ravel()
        got = np.array(gl(dxi, u, q, C)).ravel()
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())
    # a flow beyond the linear model's shows in the pressure rows only
    extra = np.array(gl(dxi, u, 1.0, 0.0)).ravel() - np.array(gl(dxi, u, 0.0, 0.0)).ravel()
    assert extra[0] == extra[1] == 0.0 and extra[2] > 0.0 > extra[3]
