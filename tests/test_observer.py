"""The base-motion observer (control/observer.py): y reconstructed from the LVDT, the spring
pressure and the valve state, so that the frequency estimator does not follow the free ringing."""

import dataclasses
import importlib.util
import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla

from pneugen.control import remainder as RM
from pneugen.control.board import BoardFront
from pneugen.control.laws import loop_law
from pneugen.control.observer import BaseMotionObserver, augmented, design, steady_gain, van_loan
from pneugen.estimators.excitation import MoveAwareEstimator
from pneugen.estimators.windowed import CasadiOps, NumpyOps, WindowedEstimator
from pneugen.model.rigfile import load_rig
from pneugen.sim.excitation import build_excitation
from pneugen.sim.loop import board_front, controller_reference, fixed_schedule, run_fixed
from pneugen.sim.run import format_table, run_scenario
from pneugen.sim.scenario import load_scenario

from .helpers import ROOT, assert_one_line_error

SCEN = ROOT / "models" / "scenarios"


def test_van_loan_matches_the_matrix_exponential_and_a_fine_quadrature(rig):
    Aa = augmented(rig, rig.pipes[0].restriction)
    Qc = np.diag([1e-4] * 4 + [0.0, 100.0])
    dt = 1e-3
    Ad, Qd = van_loan(Aa, Qc, dt)
    assert np.allclose(Ad, sla.expm(Aa * dt), rtol=1e-10, atol=1e-12)
    s = np.linspace(0.0, dt, 2001)
    E = [sla.expm(Aa * v) for v in s]
    integrand = np.array([e @ Qc @ e.T for e in E])
    assert np.allclose(Qd, np.trapezoid(integrand, s, axis=0), rtol=1e-4, atol=1e-12)


def test_every_configuration_has_a_stable_steady_state_filter(rig):
    d = design(rig, [p.restriction for p in rig.pipes] + [0.0])
    H = np.zeros((2, 6))
    H[0, 0] = H[1, 2] = 1.0
    for k, (C_r, Ad) in enumerate(zip(d.restrictions, d.Ad)):
        K = steady_gain(d, k)
        err = (np.eye(6) - K @ H) @ Ad  # the estimation error's dynamics
        lam, vec = np.linalg.eig(err)
        if C_r == 0.0:  # all shut: the reservoir is cut off, p_r unobservable and constant
            keep = np.abs(vec[3]) < 0.99 * np.linalg.norm(vec, axis=0)
            assert np.sum(~keep) == 1 and np.isclose(lam[~keep][0], 1.0)
            lam = lam[keep]
        assert np.max(np.abs(lam)) < 1.0


@pytest.fixture(scope="module")
def switched_run(rig):
    """Fig. 10(a): the narrow pipe at its resonance, switched to the wide pipe at t = 2 s; the
    mass then rings at the wide configuration's 2.26 Hz on top of the 3.2 Hz excitation."""
    sc = load_scenario(SCEN / "fig10a.toml")
    ex = build_excitation(sc, rig, 1000.0)
    C, pipe = fixed_schedule(rig, len(ex.t), ex.t, "scheduled", sc.file.loop.switch, 0)
    r = run_fixed(rig, ex, C, pipe, "scheduled")
    x_meas = r.x + ex.noise[:len(r.x)]
    p_meas = r.pressures[:, 0] - rig.file.rig.atmospheric_pressure
    acting = np.append(pipe[1:], pipe[-1])  # the configuration acting from each sample on
    ob = BaseMotionObserver(rig, [p.restriction for p in rig.pipes])
    y_hat, _ = ob.run(x_meas, p_meas, controller_reference(rig), acting)
    return ex, r, x_meas, y_hat


def test_observer_reconstructs_the_base_motion(switched_run):
    ex, r, _, y_hat = switched_run
    late = r.t >= 4.0
    err = np.sqrt(np.mean((y_hat[late] - r.y[late]) ** 2))
    assert err < 0.1 * np.sqrt(np.mean(r.y[late] ** 2))


def test_estimator_on_the_observer_ignores_the_free_ringing(rig, switched_run):
    """Fed the LVDT the estimate sits at the ringing (2.3 Hz); fed y_hat, at the excitation
    (median within 0.2 %). y_hat carries the start-up reading's quantisation as a constant
    (13 um), which puts 7 % of the samples off by more than 2 %; less its mean
    (`MoveAwareEstimator.dc_block`, `dc_time` 5 s, off by default) under 1.5 % once the mean has
    converged (8 s)."""
    ex, r, x_meas, y_hat = switched_run
    est = WindowedEstimator(rig.estimator)
    late = r.t >= 8.0
    f_true = ex.f_true[:len(r.t)][late]
    on_x = est.run_compiled(x_meas).f_hat[late]
    on_raw = est.run_compiled(y_hat).f_hat[late]
    on_y = est.run_compiled(_dc_blocked(rig, y_hat, 5.0)).f_hat[late]
    assert np.mean(np.abs(on_x / f_true - 1) > 0.02) > 0.9
    assert abs(np.median(on_raw / f_true) - 1) < 0.002
    assert np.mean(np.abs(on_raw / f_true - 1) > 0.02) < 0.1
    assert np.mean(np.abs(on_y / f_true - 1) > 0.02) < 0.015


def _dc_blocked(rig, y, dc_time: float):
    ma = MoveAwareEstimator(dataclasses.replace(rig.estimator, dc_time=dc_time))
    m, out = 0.0, np.empty(len(y))
    for i, v in enumerate(y):
        out[i], m = ma.dc_block(float(v), m)
    return out


def test_y_hat_less_its_mean_removes_a_constant_and_keeps_a_tone(rig):
    """The DC block: a constant in y_hat is gone after a few time constants; a tone's
    amplitude is kept within the high-pass's 1 / sqrt(1 + (omega tau)^-2); a NaN does not
    poison the mean; off at dc_time = 0 (the default)."""
    fs, tau = rig.estimator.sample_rate, 0.5
    t = np.arange(int(10 * tau * fs)) / fs
    w = 2 * np.pi * 3.0
    out = _dc_blocked(rig, 2e-5 + 1e-3 * np.sin(w * t), tau)
    late = t > 8 * tau
    assert abs(np.mean(out[late])) < 2e-7
    gain = 1.0 / np.sqrt(1.0 + (w * tau) ** -2)
    assert np.isclose(np.sqrt(2 * np.mean(out[late] ** 2)), 1e-3 * gain, rtol=2e-3)
    ma = MoveAwareEstimator(dataclasses.replace(rig.estimator, dc_time=tau))
    assert ma.dc_block(float("nan"), 0.25)[1] == 0.25
    assert rig.estimator.dc_time == 0.0
    assert MoveAwareEstimator(rig.estimator).dc_block(1.0, 0.25) == (1.0, 0.25)


def test_the_board_configuration_reads_through_the_observer(rig):
    law = loop_law(rig, 1000.0)
    assert board_front(rig, law, "response") is not None
    assert board_front(rig, law, "excitation") is None
    direct = dataclasses.replace(rig, file=dataclasses.replace(
        rig.file, estimator=dataclasses.replace(rig.file.estimator, source="direct")))
    assert board_front(direct, law, "response") is None


def _run_front_estimator(cfg, y, config, noise_floor=None):
    ma = MoveAwareEstimator(cfg, int(config[0]))
    X, yy, c = ca.SX.sym("X", ma.size), ca.SX.sym("y"), ca.SX.sym("c")
    new, outs = ma.step([X[i] for i in range(ma.size)], yy, c, CasadiOps, noise_floor)
    F = ca.Function("f", [X, yy, c], [ca.vertcat(*new), outs[0], outs[1]]).mapaccum(len(y))
    _, f, v = F(ma.initial_state(), np.asarray(y)[None, :], np.asarray(config, float)[None, :])
    return np.array(f).ravel(), np.array(v).ravel() > 0.5


def test_estimate_is_held_through_a_move_and_its_transient(rig):
    """A 3 Hz tone with a 4.6 Hz burst in the 80 ms after each of a few moves (what a move's
    transient does to y_hat): re-armed, the estimate stays valid and on the tone; the plain
    estimator is pulled off it."""
    fs = 1000.0
    t = np.arange(int(12 * fs)) / fs
    y = 1e-3 * np.sin(2 * np.pi * 3.0 * t)
    config = np.zeros_like(t)
    for k, tm in enumerate((4.0, 6.0, 8.0)):
        config[t >= tm] = (k + 1) % 2
        burst = (t >= tm) & (t < tm + 0.08)
        y[burst] += 0.5e-3 * np.sin(2 * np.pi * 4.6 * (t[burst] - tm))
    f_plain = WindowedEstimator(rig.estimator).run_compiled(y).f_hat
    f, v = _run_front_estimator(rig.estimator, y, config)
    after = (t >= 4.0) & (t < 10.0)
    assert np.all(v[after])
    assert np.max(np.abs(f[after] / 3.0 - 1)) < 0.02
    assert np.max(np.abs(f_plain[after] / 3.0 - 1)) > 0.02


def test_a_move_episode_ends_with_the_first_estimate_of_its_own(rig):
    """Held across a move until a window planned after it is usable; once the estimator has
    answered, a later invalid gap of its own is invalid: the move's held estimate (3 Hz) is not
    issued again in place of the fresh one (2.5 Hz)."""
    ma = MoveAwareEstimator(rig.estimator, 0)
    g = {"f_out": 0.0, "valid": 0.0, "since_valid": 0.0}
    # long after the move (windows planned after it are complete), a fresh valid estimate
    extra = [1.0, 10_000.0, 3.0, 1.0, 0.0, 0.0]
    g1, extra, outs = ma.post(dict(g), extra, [2.5, 1.0, 0.9], NumpyOps)
    assert outs[:2] == [2.5, 1.0]
    # then the windowed estimator has nothing usable for a sample: invalid, not 3 Hz
    g2, extra, outs = ma.post(dict(g1), extra, [2.5, 0.0, 0.0], NumpyOps)
    assert outs[1] == 0.0 and outs[0] == 2.5
    # a new move holds the estimate of its moment again
    _, extra, _, _ = ma.pre(dict(g1, f_out=2.5, valid=1.0), extra, 0.0, 0.0, NumpyOps)
    _, _, outs = ma.post(dict(g1), extra, [2.5, 0.0, 0.0], NumpyOps)
    assert outs[:2] == [2.5, 1.0]


def test_moves_faster_than_a_window_leave_the_estimate_invalid_not_short(rig):
    """Moves every 0.3 s, each after the settling shorter than a planned window (0.5 s at 3 Hz):
    the estimate of the first move's moment is held for move_hold, then the output is invalid
    until a window after the last move is complete; never the short windows' estimate (here
    4 Hz). On a closed-loop up-chirp such a 4.02 Hz for 2.81 Hz, then 2.47 Hz for 2.88, were
    each held through the next moves, on the wrong pipe."""
    ma = MoveAwareEstimator(rig.estimator, 0)
    fs = rig.estimator.sample_rate
    hold, full = int(ma.hold), int(ma.settle + rig.estimator.window_periods * fs / 3.0)
    moves = list(range(0, 1801, 300))
    g = {"f_out": 3.0, "valid": 1.0, "since_valid": 0.0}
    extra = [0.0, 1e9, 0.0, 0.0, 0.0, 0.0]  # long after power-on, a fresh 3 Hz estimate
    config, out = 0.0, []
    for k in range(2600):
        if k in moves:
            config = 1.0 - config
        g1, extra, settling, _ = ma.pre(dict(g), extra, config, 0.0, NumpyOps)
        v_est = 0.0 if settling else 1.0  # the windowed estimator: short windows, 4 Hz
        g, extra, o = ma.post(dict(g1, f_out=4.0, valid=v_est), extra, [4.0, v_est, 0.9],
                              NumpyOps)
        out.append((float(o[0]), float(o[1])))
    f, v = np.array(out).T
    assert np.all(v[:hold] == 1.0) and np.all(f[:hold] == 3.0)
    assert np.all(v[hold:moves[-1] + full] == 0.0)
    assert np.all(v[moves[-1] + full:] == 1.0) and np.all(f[moves[-1] + full:] == 4.0)


def test_power_on_is_a_move_no_window_spans_the_observers_start(rig):
    """At power-on the observer converges from its initial state; its y_hat's transient is a
    move's: no chain runs for move_settle, and the first estimate comes from a window started
    after it (a 50 ms window of that transient read 5-17 Hz on Fig. 8's 2 Hz; pw_near's 3.6 Hz
    for 2.3 Hz made the law move 16 times on it)."""
    ma = MoveAwareEstimator(rig.estimator, 0)
    fs = rig.estimator.sample_rate
    t = np.arange(int(0.6 * fs)) / fs
    y = 2e-3 * np.sin(2 * np.pi * 2.3 * t) + 4e-4 * np.exp(-t / 0.02) * np.sin(2 * np.pi * 17 * t)
    state, valid, active = ma.initial_state(), [], []
    for yk in y:
        state, o = ma.step(state, yk, 0.0, NumpyOps)
        valid.append(o[1] > 0.5)
        active.append(max(state[i] for i in ma._active))
    settle = int(ma.settle)
    assert settle == round(rig.estimator.move_settle * fs) and settle > 0
    assert not any(active[:settle]) and any(active[settle:])
    first = int(np.argmax(valid))
    assert valid[first] and first > settle


def test_noise_floor_keeps_filtered_noise_from_being_a_frequency(rig):
    """y_hat of an unexcited rig is smooth filtered noise: its second differences say "no
    noise", so without the observer's floor the estimator reports frequencies from it."""
    d = design(rig, [p.restriction for p in rig.pipes])
    assert all(v > 0 for v in d.y_noise)
    ob = BaseMotionObserver(rig, [p.restriction for p in rig.pipes])
    rng = np.random.default_rng(7)
    n = 20000
    x = rng.normal(0.0, np.sqrt(5e-9), n)
    p = np.full(n, rig.static_gauge_pressure)
    ref = (0.0, rig.static_gauge_pressure)
    cfg = np.zeros(n)
    y_hat, _ = ob.run(x, p, ref, cfg)
    _, v_floor = _run_front_estimator(rig.estimator, y_hat, cfg, d.y_noise[0])
    _, v_none = _run_front_estimator(rig.estimator, y_hat, cfg)
    assert np.mean(v_floor[5000:]) < 0.05
    assert np.mean(v_none[5000:]) > np.mean(v_floor[5000:])


def test_front_end_propagates_the_configuration_acting_after_the_valve_delay(rig):
    fr = BoardFront(rig, [p.restriction for p in rig.pipes], 0, rig.estimator, 10)
    S = ca.SX.sym("S", fr.size)
    c = ca.SX.sym("c")
    ctx, _, _ = fr.sense(S, 0.0, rig.static_gauge_pressure, (0.0, rig.static_gauge_pressure))
    step = ca.Function("s", [S, c], [fr.commit(S, ctx, c)])
    st = np.array(fr.initial_state())
    last = fr.est.size + fr.observer.size - 1  # the configuration the observer propagated with
    seen = []
    for k in range(15):
        st = np.array(step(st, 1.0)).ravel()
        seen.append(st[last])
    assert seen[:10] == [0.0] * 10 and seen[10:] == [1.0] * 5


def test_a_base_motion_scenario_says_it_needs_an_actuator_lvdt(rig):
    run = run_scenario(rig, load_scenario(SCEN / "fig8_base.toml"), ["passive:narrow"],
                       progress=False)
    assert any("base_lvdt" in n for n in run.notes) and "base_lvdt" in format_table(run)
    with_lvdt = dataclasses.replace(rig, file=dataclasses.replace(
        rig.file, sensors=dataclasses.replace(rig.file.sensors, base_lvdt=True)))
    run = run_scenario(with_lvdt, load_scenario(SCEN / "fig8_base.toml"), ["passive:narrow"],
                       progress=False)
    assert not run.notes


def _with(rig, table, **kw):
    t = dataclasses.replace(getattr(rig.file, table), **kw)
    return dataclasses.replace(rig, file=dataclasses.replace(rig.file, **{table: t}))


def test_steady_filter_is_the_fixed_point_of_the_propagated_covariance(rig):
    """Propagated long enough in one configuration, the covariance's gain is the steady gain."""
    d = design(rig, [p.restriction for p in rig.pipes])
    H = np.zeros((2, 6))
    H[0, 0] = H[1, 2] = 1.0
    for k in range(len(d.Ad)):
        P = np.eye(6)
        for _ in range(20000):
            S = H @ P @ H.T + np.diag(d.Rm)
            K = P @ H.T @ np.linalg.inv(S)
            P = d.Ad[k] @ ((np.eye(6) - K @ H) @ P) @ d.Ad[k].T + d.Qd[k]
        assert np.allclose(K, d.K[k], rtol=2e-2, atol=1e-5 * np.abs(d.K[k]).max())
        assert np.allclose(np.linalg.inv(S), d.S_inv[k], rtol=2e-2)


def test_steady_gain_observer_equals_the_propagated_one_after_convergence(rig):
    """The same recording (the first 12 s of Fig. 9 on either pipe) through both gains
    ([estimator] observer_gain): once the propagated covariance has settled (its slowest mode,
    the narrow configuration's total air mass, takes ~5 s) y_hat agrees to 1e-4 of y."""
    sc = load_scenario(SCEN / "fig9.toml")
    ex = build_excitation(sc, rig, 1000.0)
    n = 12000
    ex = dataclasses.replace(ex, t=ex.t[:n], y=ex.y[:n], yd=ex.yd[:n], noise=ex.noise[:n],
                             f_true=ex.f_true[:n])
    for k, pipe in enumerate(p.name for p in rig.pipes):
        C, pp = fixed_schedule(rig, n, ex.t, f"passive:{pipe}")
        r = run_fixed(rig, ex, C, pp, "p")
        x_meas = r.x + ex.noise[:len(r.x)]
        p_meas = r.pressures[:, 0] - rig.file.rig.atmospheric_pressure
        out = {}
        for gain in ("steady", "propagated"):
            ob = BaseMotionObserver(rig, [p.restriction for p in rig.pipes],
                                    dataclasses.replace(rig.file.estimator, observer_gain=gain),
                                    initial_config=k)
            assert ob.size == (7 if gain == "steady" else 28)
            out[gain], _ = ob.run(x_meas, p_meas, controller_reference(rig), np.full(len(r.x), k))
        late = r.t >= 8.0
        scale = np.sqrt(np.mean(r.y[late] ** 2))
        assert np.max(np.abs(out["steady"][late] - out["propagated"][late])) < 1e-4 * scale, pipe


def _shared_loop(rig, f, n, amp=2e-3, f_hat=None):
    """The shared law on the linear plant under y = amp sin(2 pi f t) (the narrow pipe held):
    the base-motion observer alone (`BoardFront(estimate=False)`) and the law sharing it;
    returns (y_hat, ydot_hat, w (tone filter), diag) per sample."""
    from pneugen.control.transient import TransientLaw
    from pneugen.control.kalman import SCALE, W_SCALE

    rig = _with(rig, "controller", shared_observer=True, max_switch_rate=0.01, switch_burst=2.0)
    law = TransientLaw(rig)
    fr = BoardFront(rig, list(law.restrictions()), 0, rig.estimator, law.d.delay, estimate=False)
    S = ca.SX.sym("S", fr.size)
    X = ca.SX.sym("X", law.layout.size)
    xm, pm, fh = ca.SX.sym("x"), ca.SX.sym("p"), ca.SX.sym("f")
    ref = (0.0, rig.static_gauge_pressure)
    ctx, _, _ = fr.sense(S, xm, pm, ref)
    upd = fr.shared(ctx)
    st, cfg, diag = law.step(X, fh, 1.0, xm, pm, ca.DM(list(ref)), ca.DM(
        law.paper.coefficient_vector()), 1.0, upd)
    step = ca.Function("s", [S, X, xm, pm, fh], [fr.commit(S, ctx, 0.0), st, upd.z, diag])
    d = law.d
    w = 2 * np.pi * f
    Pi = np.array([[re, im] for re, im in __import__("pneugen.control.transient", fromlist=["x"])
                   .pi_matrix(d.polys[0], w, d.row_scale)])
    th = w * d.dt
    R = np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])
    G = Pi @ R - d.Ad[0] @ Pi
    s, x_law = np.array(fr.initial_state()), np.array(law.initial_state())
    xi = Pi @ np.array([0.0, amp / W_SCALE])
    rows = []
    for k in range(n):
        t = k * d.dt
        wv = np.array([amp * np.sin(w * t), amp * np.cos(w * t)]) / W_SCALE
        s, x_law, z, dg = (np.array(v).ravel() for v in step(
            s, x_law, xi[0] * SCALE[0], ref[1] + xi[2] * SCALE[2], f if f_hat is None else f_hat))
        rows.append(np.concatenate([z[4:6], x_law[:2], wv, dg]))
        xi = d.Ad[0] @ xi + G @ wv
    return law, np.array(rows)


def test_shared_law_w_is_the_observers_y_and_ydot_over_omega(rig):
    """Sharing the base-motion observer, the law's excitation phasor w (the tone filter on y_hat)
    equals the observer's reconstruction (y_hat, ydot_hat / omega) once converged, within the
    lag of the observer's ydot (a frequency-free base model; 1.3 degrees at 2 Hz on the narrow
    pipe), and the true (y, ydot / omega)."""
    from pneugen.control.kalman import W_SCALE, YD_SCALE

    f = 2.0
    law, rows = _shared_loop(rig, f, 3000)
    late = slice(2000, None)
    y_hat, yd_hat, w_law, w_true = rows[late, 0], rows[late, 1], rows[late, 2:4], rows[late, 4:6]
    direct = np.column_stack([y_hat, yd_hat * (YD_SCALE / W_SCALE) / (2 * np.pi * f)])
    amp = np.sqrt(np.mean(np.sum(w_true**2, 1)))
    assert np.sqrt(np.mean(np.sum((w_law - direct) ** 2, 1))) < 0.03 * amp
    assert np.sqrt(np.mean(np.sum((w_law - w_true) ** 2, 1))) < 0.01 * amp
    assert np.all(rows[late, 6] == 1.0)  # healthy


def test_shared_law_sees_a_wrong_frequency(rig):
    """The tone filter's innovation tells the health monitor what the law's own filter's does:
    a tone at 4.5 Hz read at an estimate of 2 Hz is not explained: unhealthy."""
    _, rows = _shared_loop(rig, 4.5, 1500, f_hat=2.0)
    assert np.mean(rows[500:, 6]) < 0.2


def _stroke_module():
    """scripts/observer_stroke.py as a module (its `one`, `with_prediction`, `load_rig`)."""
    spec = importlib.util.spec_from_file_location("observer_stroke",
                                                  ROOT / "scripts" / "observer_stroke.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _observer_stroke(*args):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "observer_stroke.py"), *args],
                          capture_output=True, text=True, timeout=600, cwd=ROOT)


@pytest.mark.parametrize("args, fragment", [
    (["--cases", "5:2.9"], "configuration in 0..1"),
    (["--cases", "0:99"], "frequency 0.2-25 Hz"),
    (["--amplitudes", "x"], "--amplitudes"),
    (["--amplitudes", "50"], "(0, 20] mm"),
    (["--model", "/nonexistent.toml"], "nonexistent"),
    (["--model", str(ROOT / "models" / "nieto2011_physical.toml"), "--ekf"], "laminar rig"),
])
def test_observer_stroke_refuses_bad_input_in_one_line(args, fragment):
    assert_one_line_error(_observer_stroke(*args), fragment, code=2)


def test_the_linear_prediction_loses_y_at_large_stroke_and_the_nonlinear_one_does_not():
    """docs/laws.md, "The observer at large stroke": a 2 mm tone at 2.9 Hz on the narrow pipe
    (8.6 mm of stroke) in open loop: with the linear prediction the board's observer
    reconstructs y within 39 %, with Eq. (1)'s remainder (the default) within 1 %, the
    prototype EKF within 1.5 %; the estimate follows (within 0.5 % at p95)."""
    mod = _stroke_module()
    rig = mod.load_rig(None)
    assert rig.estimator.observer_prediction == "nonlinear"
    law = loop_law(rig, rig.estimator.sample_rate, reference=controller_reference(rig))
    lin = mod.one(mod.with_prediction(rig, "linear"), law, 0, 2.9, 2e-3)
    r = mod.one(rig, law, 0, 2.9, 2e-3, ekf=True)
    assert r["stroke_mm"] > 8.0
    assert lin["y_hat_error"] > 0.25 and lin["f_p95_abs_error"] > 0.1, lin
    assert r["y_hat_error"] < 0.02 and r["ekf_y_hat_error"] < 0.03, r
    assert r["f_p95_abs_error"] < 0.01, r


def test_on_a_physical_line_the_remainder_predicts_with_the_lines_own_law():
    """models/nieto2011_physical.toml, the narrow pipe at 2.9 Hz, 1 mm (5 mm of stroke): the
    linear prediction reconstructs y within 24 %; the nonlinear one, whose remainder on a
    physical line is `line_remainder_function` with the line's own quasi-static flow (not
    Eq. 2's, whose remainder is off there: `remainder_C` is 0), within 4 % (measured 1.7 %;
    5.4 % with no flow term)."""
    mod = _stroke_module()
    rig = mod.load_rig(ROOT / "models" / "nieto2011_physical.toml")
    law = loop_law(rig, rig.estimator.sample_rate, reference=controller_reference(rig))
    lin = mod.one(mod.with_prediction(rig, "linear"), law, 0, 2.9, 1e-3)
    r = mod.one(rig, law, 0, 2.9, 1e-3)
    assert lin["y_hat_error"] > 0.2 and r["y_hat_error"] < 0.04, (lin, r)
    assert BaseMotionObserver(rig, law.restrictions)._rem.remainder_C[0] == 0.0


@pytest.mark.slow
def test_at_the_wide_physical_lines_resonance_the_line_law_keeps_the_estimate():
    """The wide physical line at 2.4 Hz (near its 2.26 Hz resonance: 6 mm of stroke from 1 mm
    of base motion): with the linear prediction the estimate is lost (y_hat off by more than
    y, f_hat's p95 error above 100 %, valid a third of the time); the nonlinear prediction
    with the line's own law keeps f_hat within 3 % at p95, valid throughout (measured 24 % /
    1.6 % / 1.00)."""
    mod = _stroke_module()
    rig = mod.load_rig(ROOT / "models" / "nieto2011_physical.toml")
    law = loop_law(rig, rig.estimator.sample_rate, reference=controller_reference(rig))
    lin = mod.one(mod.with_prediction(rig, "linear"), law, 1, 2.4, 1e-3)
    r = mod.one(rig, law, 1, 2.4, 1e-3)
    assert lin["y_hat_error"] > 0.8 and lin["valid"] < 0.6, lin
    assert r["y_hat_error"] < 0.35 and r["f_p95_abs_error"] < 0.03 and r["valid"] > 0.95, r


def test_the_secant_ratio_makes_the_line_law_the_lines_own():
    """`remainder.secant_ratio`: the line law's secant times the tabulated ratio is the physical
    line's own flow (`describing.line_volume_flow`) within 2.5 % from 1 Pa to 300 kPa, for
    both lines of the physical rig, where the two-parameter fit alone is off by more than
    15 % (measured 0.9 / 2.3 % against 22.5 / 19.5 %)."""
    import casadi as ca
    from pneugen.control import schedule as SC
    from pneugen.model.describing import line_laws, line_volume_flow

    rig = load_rig(ROOT / "models" / "nieto2011_physical.toml")
    pm, fr = SC.dp_max(rig), rig.file.rig
    dp = np.geomspace(1.0, 3e5, 300)
    d = ca.SX.sym("d")
    for k, law in enumerate(line_laws(rig)):
        exact = line_volume_flow(rig.pipes[k].connection, pm, fr.air_viscosity, fr.temperature,
                                 dp)
        r = RM.secant_ratio(rig, k, law)
        at = SC.coordinate(d / (0.5 * math.pi), pm)
        both = ca.Function("q", [d], [law.secant(d) * r(at) * d, law.secant(d) * d]).map(len(dp))
        q, q_law = (np.array(v).ravel() for v in both(dp))
        assert np.max(np.abs(q / exact - 1)) < 0.025
        assert np.max(np.abs(q_law / exact - 1)) > 0.15
