"""The controller's model of a physical line: its describing-function equivalent restriction
at the estimated amplitude of p_s - p_r (issue 14, deliverable 4): the base-motion observer's
(`observer.LineSchedule`) and the transient law's (`transient.LawSchedule`) tables."""

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from pneugen.control import observer as OB
from pneugen.control import transient as TR
from pneugen.model import describing as DF
from pneugen.model.rigfile import load_rig

from .helpers import ROOT

PHYS = ROOT / "models" / "nieto2011_physical.toml"
LAM = ROOT / "models" / "nieto2011.toml"


@pytest.fixture(scope="module")
def phys():
    return load_rig(PHYS)


def _dpa_at(u: float, dp_max: float) -> float:
    """The low-passed |dp| whose dp_hat = (pi / 2) dpa sits at grid coordinate u."""
    return u**4 * dp_max / (0.5 * math.pi)


def test_laminar_rig_has_no_schedule():
    rig = load_rig(LAM)
    law = TR.TransientLaw(rig)
    assert law.d.schedule is None and not law.layout.describing
    obs = OB.BaseMotionObserver(rig, law.restrictions(), rig.file.estimator)
    assert obs.d.schedule is None


def test_law_schedule_is_the_design_at_the_line_law_c_eq(phys):
    """At every grid point the interpolated matrices are the ones designed at C_eq(dp_hat); at
    dp_hat = 0 the design's own (1 / R_l, the small-signal line); between points they lie
    between."""
    law = TR.TransientLaw(phys)
    sch = law.d.schedule
    assert sch is not None and law.layout.describing
    laws = DF.line_laws(phys)
    dpa = ca.SX.sym("dpa")
    m = TR.scheduled_matrices(law.d, law._schedule_fn, dpa)
    f = ca.Function("m", [dpa], [m.Ad[1], m.Eh[1], m.P[1], ca.vertcat(*m.polys[1].den_r)])
    for u in (0.0, 2 / (sch.points - 1), 7 / (sch.points - 1)):
        C = float(laws[1].C_eq(u**4 * sch.dp_max))
        ad, _, eh, pl, poly = TR._matrices(phys, C, law.d.dt, law.d.delay, law.d.horizon,
                                           law.d.polys[1].omega_ref, law.d.polys[1].norm)
        got = f(_dpa_at(u, sch.dp_max))
        for a, b in zip(got, (ad, eh, pl, np.array(poly.den_r))):
            np.testing.assert_allclose(np.array(a).reshape(np.shape(b)), b, rtol=1e-9,
                                       atol=1e-12)
    assert law.restrictions()[1] == pytest.approx(laws[1].small_signal)


def test_observer_schedule_follows_c_eq(phys):
    law = TR.TransientLaw(phys)
    obs = OB.BaseMotionObserver(phys, law.restrictions(), phys.file.estimator)
    sch = obs.d.schedule
    assert sch is not None
    dpa, c = ca.SX.sym("dpa"), ca.SX.sym("c")
    Ad, Qd = obs.scheduled(c, dpa)
    f = ca.Function("s", [c, dpa], [Ad, Qd])
    qm = phys.file.estimator.observer_model_noise
    Qc = np.diag([qm] * 4 + [0.0, phys.file.estimator.observer_base_noise / OB.YD_SCALE**2])
    for k in (0, 1):
        for u in (0.0, 5 / (sch.points - 1)):
            C = sch.restriction(k, u)
            ad, qd = OB.van_loan(OB.augmented(phys, C), Qc, obs.d.dt)
            a, q = f(k, _dpa_at(u, sch.dp_max))
            np.testing.assert_allclose(np.array(a), ad, rtol=1e-9, atol=1e-14)
            np.testing.assert_allclose(np.array(q), qd, rtol=1e-9, atol=1e-14)


def test_small_signal_keeps_the_design_constant(phys):
    rig = dataclasses.replace(phys, file=dataclasses.replace(
        phys.file, controller=dataclasses.replace(phys.file.controller, line_model="small_signal"),
        estimator=dataclasses.replace(phys.file.estimator, observer_line_model="small_signal")))
    law = TR.TransientLaw(rig)
    assert law.d.schedule is None
    assert OB.BaseMotionObserver(rig, law.restrictions(), rig.file.estimator).d.schedule is None
    # the small-signal restriction of a valve + tube line is the line law's, not the tube's
    assert law.restrictions()[1] < 0.2 * rig.pipes[1].restriction


def _wide_pipe_recording(rig, seconds: float):
    """The physical plant on the wide pipe at the narrow line's resonance, 1 mm (Fig. 10a's
    input after its switch): the board's LVDT and pressure readings, and y."""
    from pneugen.bench.side_by_side import cut
    from pneugen.identify.mass import startup_rig
    from pneugen.model.sensors import lvdt_adc, pressure_adc
    from pneugen.sim.excitation import build_excitation
    from pneugen.sim.harness import run_loop
    from pneugen.sim.loop import PythonCounts, loop_harness
    from pneugen.sim.scenario import load_scenario

    sc = load_scenario(ROOT / "models" / "scenarios" / "fig10a.toml")
    ex = cut(build_excitation(sc, rig, rig.estimator.sample_rate), seconds)
    law = PythonCounts(rig, False, startup_rig(rig), None, rig, "response").law
    qs = []

    class Wide:
        def step(self, q):
            qs.append(np.array(q, float))
            return law.valves[1], 0.0, False, 1.0
    run_loop(loop_harness(rig, "response"), Wide(), ex, law.valves[1])
    q = np.array(qs)
    sens = rig.file.sensors
    x = np.array([lvdt_adc(sens).to_si(v, lambda c, a, b: a if c else b) for v in q[:, 1]])
    p = np.array([pressure_adc(sens).to_si(v, lambda c, a, b: a if c else b) for v in q[:, 2]])
    return ex, x, p, law


@pytest.mark.slow
def test_describing_observer_reconstructs_the_base_motion_on_the_physical_wide_line(phys):
    """The small-signal model of the valve + tube line is off by the turbulent and valve losses
    at 0.8 kPa of p_s - p_r. With the linear prediction y_hat's error is several times y
    itself, and the describing function brings it within a fraction of y (measured: 7.0 ->
    0.18 of y's rms). The nonlinear prediction (the default: the line's own law in the
    remainder, `observer.BaseMotionObserver.remainder_step`) brings either linear model
    within a tenth of y (measured 0.068 small-signal, 0.050 describing)."""
    from pneugen.sim.loop import controller_reference

    ex, x, p, law = _wide_pipe_recording(phys, 12.0)
    errs = {}
    for pred in ("linear", "nonlinear"):
        for lm in ("small_signal", "describing"):
            est = dataclasses.replace(phys.file.estimator, observer_line_model=lm,
                                      observer_prediction=pred)
            obs = OB.BaseMotionObserver(phys, law.restrictions, est)
            yh, _ = obs.run(x, p, controller_reference(phys), np.ones(len(x)))
            y = ex.y[:len(x)]
            sel = ex.t[:len(x)] > 4.0
            errs[pred, lm] = np.sqrt(np.mean((yh[sel] - y[sel]) ** 2) / np.mean(y[sel] ** 2))
    assert errs["linear", "describing"] < 0.35, errs
    assert errs["linear", "small_signal"] > 3 * errs["linear", "describing"], errs
    assert max(errs["nonlinear", "small_signal"], errs["nonlinear", "describing"]) < 0.1, errs
    assert errs["nonlinear", "describing"] < errs["linear", "describing"] / 2, errs


@pytest.mark.slow
def test_generated_c_carries_the_schedule_python_equals_double_c(phys):
    """The physical rig's generated C (both schedules: the law's and the observer's tables)
    against the Python loop, every sample of 5 s of Fig. 10(a) with its valve moves: same
    valves, validity, f_hat to 1e-12 (double C), and the float C builds and runs (SIL)."""
    from pneugen.bench.side_by_side import cut
    from pneugen.codegen.sil import CController
    from pneugen.identify.mass import startup_rig
    from pneugen.sim.excitation import build_excitation
    from pneugen.sim.loop import run_closed
    from pneugen.sim.scenario import load_scenario

    sc = load_scenario(ROOT / "models" / "scenarios" / "fig10a.toml")
    ex = cut(build_excitation(sc, phys, phys.estimator.sample_rate), 5.0)
    py = run_closed(phys, ex, "response", False, startup_rig(phys), design_rig=phys)
    c = CController(phys, "double").loop(ex, "response")
    assert py.switch_times() and c.switch_times() == py.switch_times()
    np.testing.assert_array_equal(c.valid, py.valid)
    np.testing.assert_allclose(c.f_hat, py.f_hat, rtol=1e-12, atol=0)
    fl = CController(phys, "float").loop(ex, "response")
    assert np.all(np.isfinite(fl.x)) and fl.switch_times()


@pytest.mark.parametrize("table, line, fragments", [
    ("[controller]", 'line_model = "turbulent"',
     ["[controller] line_model = 'turbulent'", "must be one of 'describing', 'small_signal'"]),
    ("[controller]", "describing_time = 0.0", ["[controller] describing_time = 0.0",
                                               "must be in [0.01, 10]"]),
    ("[estimator]", 'observer_line_model = 3', ["observer_line_model = 3", "must be"]),
    ("[estimator]", "observer_describing_time = -1.0",
     ["[estimator] observer_describing_time = -1.0", "must be in [0.01, 10]"]),
])
def test_describing_keys_out_of_range_are_one_line_errors(write_model, table, line, fragments):
    from .helpers import assert_one_line_error, run_cli

    text = PHYS.read_text().replace(f"{table}\n", f"{table}\n{line}\n", 1)
    cp = run_cli("formulas", "--model", write_model(text))
    assert_one_line_error(cp, *fragments, code=2)
