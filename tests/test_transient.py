"""The transient-aware valve law (control/transient.py): its pieces against independent numerics,
its observer, its fallbacks, its limits, and the rig loop."""

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla

from pneugen.config.timing import Timing
from pneugen.control.laws import loop_law
from pneugen.control.transient import NZ, SCALE, W_SCALE, TransientLaw, pi_matrix
from pneugen.errors import ModelFileError
from pneugen.model import numeric as N
from pneugen.model.rigfile import load_rig, parse_rig
from pneugen.sim.excitation import build_excitation
from pneugen.sim.loop import controller_reference, run_closed
from pneugen.sim.plant import plant, simulate_fixed, valve_inputs
from pneugen.identify.mass import startup_rig
from pneugen.sim.run import damping_for_ratio, expand_modes, run_scenario, with_damping
from pneugen.sim.scenario import load_scenario

from .helpers import CHIRP, MODEL, ROOT, assert_one_line_error, run_cli



@pytest.fixture(scope="module")
def rig():
    return load_rig(MODEL)


@pytest.fixture(scope="module", params=["steady", "propagated"])
def law(rig, request):
    """The law with its own observer, both gains ([controller] observer_gain)."""
    return TransientLaw(rig, dataclasses.replace(rig.file.controller, observer_gain=request.param))


@pytest.fixture(scope="module")
def step(law):
    return law.step_function()


def test_forced_response_solves_the_sylvester_equation(rig, law):
    """Pi = [Re X, Im X] is the solution of A Pi - Pi S + B' = 0 for w = (y, ydot/omega)."""
    for k, c in enumerate(law.d.configs):
        A, B = N.linear_matrices(rig, c.C_r)
        for f in (0.3, 1.0, 2.627, 4.5, 12.0):
            w = 2 * math.pi * f
            S = np.array([[0.0, w], [-w, 0.0]])  # d/dt (y, ydot/w) = S (y, ydot/w)
            Bw = np.column_stack([B[:, 0], w * B[:, 1]])
            Pi = np.array(pi_matrix(law.d.polys[k], w))
            res = A @ Pi - Pi @ S + Bw
            assert np.max(np.abs(res)) <= 1e-6 * np.max(np.abs(A @ Pi)), (c.name, f)


def test_the_forced_response_polynomials_are_exact_where_the_structure_makes_them_zero(rig, law):
    """transient._ss2tf (det(sI - A) and adj(sI - A) b, exact on the double entries) on every
    configuration's A and both columns of B: the transfer functions equal a linear solve at a
    few s, and every coefficient that the sparsity of A and b makes zero (a sympy derivation on
    symbols at A's and b's nonzero entries) is exactly 0.0, not numpy.poly's round-off."""
    import sympy as sp

    from pneugen.control.transient import _ss2tf

    s = sp.Symbol("s")
    for c in law.d.configs:
        A, B = N.linear_matrices(rig, c.C_r)
        n = A.shape[0]
        As = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"a{i}{j}") if A[i, j] != 0 else 0)
        for col in range(B.shape[1]):
            b = B[:, col]
            num, den = _ss2tf(A, b)
            for sv in (0.3j, 2.0j, 1.0 + 5.0j):
                X = np.linalg.solve(sv * np.eye(n) - A, b)
                got = np.array([np.polyval(r, sv) for r in num]) / np.polyval(den, sv)
                assert np.allclose(got, X, rtol=1e-9, atol=1e-12 * np.max(np.abs(X))), (c.name, sv)
            bs = sp.Matrix([sp.Symbol(f"b{i}") if b[i] != 0 else 0 for i in range(n)])
            adj = (s * sp.eye(n) - As).adjugate() * bs
            for i in range(n):
                sym = sp.Poly(sp.expand(adj[i]), s).all_coeffs()[::-1]  # lowest power first
                for p, cf in enumerate(num[i][::-1]):
                    if p >= len(sym) or sp.expand(sym[p]) == 0:
                        assert cf == 0.0, (c.name, col, i, p, cf)


def test_forced_x_amplitude_is_the_transmissibility(rig, law):
    """The x row of Pi has modulus |X/Y| of Eq. (8) for every pipe (the derived transfer function)."""
    for k, c in enumerate(law.d.configs[:len(rig.pipes)]):
        om = 2 * math.pi * np.array([0.5, 2.0, 2.627, 3.2, 8.0])
        T = N.transmissibility(rig, c.C_r, om)
        for w, t in zip(om, T):
            re, im = pi_matrix(law.d.polys[k], w)[0]
            assert math.hypot(re, im) == pytest.approx(t, rel=1e-7)


def test_steady_state_is_invariant_under_the_observer_transition(rig, law):
    """With xi = Pi w, one exact step gives Pi R w: the (Pi R - Ad Pi) coupling is exact."""
    d = law.d
    w = 2 * math.pi * 2.0
    th = w * d.dt
    R = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
    for k in range(len(d.configs)):
        Pi = np.array(pi_matrix(d.polys[k], w, d.row_scale))
        G = Pi @ R - d.Ad[k] @ Pi
        wv = np.array([0.7, -1.1])
        assert np.allclose(d.Ad[k] @ (Pi @ wv) + G @ wv, Pi @ (R @ wv), rtol=1e-9, atol=1e-12)
        # and it matches the exact discretisation of the continuous system with w harmonic
        A, B = N.linear_matrices(rig, d.configs[k].C_r)
        As = np.diag(1 / SCALE) @ A @ np.diag(SCALE)
        Bs = np.diag(1 / SCALE) @ np.column_stack([B[:, 0], w * B[:, 1]]) * W_SCALE
        S = np.array([[0.0, w], [-w, 0.0]])
        M = np.block([[As, Bs], [np.zeros((2, 4)), S]])
        E = sla.expm(M * d.dt)
        assert np.allclose(E[:4, 4:], G, rtol=1e-6, atol=1e-9)
        assert np.allclose(E[4:, 4:], R, atol=1e-12)


def _simulate(rig, law, step, n, f=2.0, amp=2e-3, pressure=None, valid=1.0, f_hat=None):
    """The linear plant (narrow pipe held by the valves the law picks) under y = amp sin; returns
    the law's states and configurations per sample."""
    d = law.d
    w = 2 * math.pi * f
    Pis = [np.array(pi_matrix(p, w, d.row_scale)) for p in d.polys]
    X = np.array(law.initial_state())
    mod2 = law.paper.coefficient_vector()
    ref = [0.0, rig.static_gauge_pressure]
    cfg = int(law.paper.safe)
    xi = Pis[cfg] @ np.array([0.0, amp / W_SCALE])  # start on the forced response
    states, cfgs = [], []
    for k in range(n):
        t = k * d.dt
        wv = np.array([amp * math.sin(w * t), amp * math.cos(w * t)]) / W_SCALE
        x_m = xi[0] * SCALE[0]
        p_m = ref[1] + xi[2] * SCALE[2] if pressure is None else pressure(k, ref[1] + xi[2] * SCALE[2])
        v = valid(k) if callable(valid) else valid
        out = step(X, f if f_hat is None else f_hat, v, x_m, p_m, ref, mod2, 1.0)
        X = np.array(out[0]).ravel()
        cfg = int(round(float(out[1])))
        states.append(X)
        cfgs.append(cfg)
        # the plant: exact step of the acting configuration (the law's own delay bookkeeping)
        since = X[law.layout.index("since")]
        acting = int(X[law.layout.index("cmd")]) if since >= d.delay else int(X[law.layout.index("prev")])
        Pi = Pis[acting]
        th = w * d.dt
        R = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
        xi = d.Ad[acting] @ xi + (Pi @ R - d.Ad[acting] @ Pi) @ wv
    return np.array(states), np.array(cfgs)


def test_observer_converges_on_the_linear_plant(rig, law, step):
    S, _ = _simulate(rig, law, step, 3000)
    z = S[:, :NZ]
    # the excitation phasor: amplitude 2 mm, recovered within 2 % after 2 s
    amp = np.hypot(z[2000:, 4], z[2000:, 5])
    assert np.all(np.abs(amp - 2.0) < 0.04)
    assert np.all(S[2000:, law.layout.index("healthy_for")] > law.d.recover)


@pytest.mark.parametrize("f_hat", [2.0, 2.1, 2.4, 1.7])
def test_the_phasor_turn_reads_the_frequency_the_estimate_misses(rig, law, step, f_hat):
    """`TransientLaw._phasor`: the law's filter on a 2 Hz tone, told f_hat. Its update turns the
    phasor by what the measurements ask beyond omega_hat dt, so the low-passed turn `slip`
    reads the truth: (f_w - f_hat) / f_hat = 2 / f_hat - 1 within 0.015 after 2 s (within
    0.002 when told the truth), for both the propagated and the steady filter."""
    S, _ = _simulate(rig, law, step, 3000, f_hat=f_hat)
    slip = S[2000:, law.layout.index("slip")]
    rel = -slip / (2 * math.pi * f_hat * law.d.dt)
    tol = 0.002 if f_hat == 2.0 else 0.015
    assert np.all(np.abs(rel - (2.0 / f_hat - 1.0)) < tol), (rel.min(), rel.max())


def _with_controller(rig, **kw):
    cfg = dataclasses.replace(rig.file.controller, **kw)
    return dataclasses.replace(rig, file=dataclasses.replace(rig.file, controller=cfg))


def _start_on_a_wrong_first_estimate(tmp_path, check: float):
    """(adaptive, oracle) on a 6.4 Hz tone of 1.13 mm from rest, 5 % damping, the board's
    configuration (a random board scenario's first segment, `scripts/board_sweep.py` seed 101:
    the first window reads 7.72 Hz and is held 1.2 s while moves keep windows from ending)."""
    rig = load_rig(MODEL)
    rig = with_damping(_with_controller(rig, phasor_check=check), damping_for_ratio(rig, 0.05))
    path = tmp_path / "tone_6p4.toml"
    path.write_text(TONE.format(name="tone_6p4", seed=456, duration=5.0, amplitude=1.127e-3,
                                frequency=6.399))
    run = run_scenario(rig, load_scenario(path), ("adaptive:transient", "oracle:transient"),
                       controller_rig=startup_rig(rig), progress=False, design_rig=rig)
    out = []
    for m in ("adaptive:transient", "oracle:transient"):
        r = run.results[m]
        late = r.t >= 2.0
        out.append((len(r.switch_times()), float(np.sqrt(np.mean(r.x[late] ** 2)))))
    return out


def test_no_brake_storm_on_a_first_estimate_the_phasor_contradicts(tmp_path):
    """Without the phasor check the law brakes on 7.72 Hz for a 6.4 Hz tone: every brake
    removes free energy that is not there, starts a transient, and keeps the estimator from a
    new window (25 moves against the oracle's 11; 1.9 x its rms after 2 s). With it (the
    default) the phasor reads 6.4 Hz, the estimate is contradicted, and the law waits: the
    oracle's moves and rms."""
    (mv0, rms0), (mvo, rmso) = _start_on_a_wrong_first_estimate(tmp_path, 0.0)
    (mv, rms), _ = _start_on_a_wrong_first_estimate(tmp_path, 0.1)
    assert mv0 >= 2 * mvo and rms0 > 1.5 * rmso, (mv0, rms0, mvo, rmso)  # the failure
    assert mv <= mvo + 3 and rms <= 1.1 * rmso, (mv, rms, mvo, rmso)


@pytest.mark.parametrize("key,value", [("phasor_check", -0.1), ("phasor_check", 2.0),
                                       ("phasor_check", "nan"), ("phasor_check", "inf"),
                                       ("phasor_check", '"x"'), ("phasor_check_time", 0.0),
                                       ("phasor_check_time", 100.0), ("phasor_check_time", "nan"),
                                       ("phasor_check_stroke", -0.001),
                                       ("phasor_check_stroke", 2.0),
                                       ("broadband_level", -0.1), ("broadband_level", 1.5),
                                       ("broadband_level", "nan"), ("broadband_release", "inf"),
                                       ("broadband_release", '"x"'), ("broadband_time", 0.0),
                                       ("broadband_time", 1000.0), ("broadband_time", "nan"),
                                       ("broadband_release", 0.5),
                                       ("move_timing", -0.1), ("move_timing", 100.0),
                                       ("move_timing", "nan"), ("move_timing", '"1"'),
                                       ("move_timing_band", -0.01), ("move_timing_band", 2.0),
                                       ("move_timing_band", "inf")])
def test_the_law_keys_are_range_checked(tmp_path, key, value):
    text = MODEL.read_text().replace("[controller]", f"[controller]\n{key} = {value}", 1)
    with pytest.raises(ModelFileError, match=key):
        parse_rig(text, MODEL)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert_one_line_error(run_cli("formulas", "--model", bad), key, code=2)


def _road(tmp_path, seed: int, level: float):
    """(adaptive moves, adaptive rms, the safe pipe's rms) on the board's road (road_rig.toml,
    ISO 8608 class A at 1 m/s) with another seed, broadband_level = level."""
    rig = _with_controller(load_rig(MODEL), broadband_level=level)
    text = (ROOT / "models" / "scenarios" / "road_rig.toml").read_text()
    path = tmp_path / f"road_{seed}.toml"
    path.write_text(text.replace("seed = 5", f"seed = {seed}"))
    sc = load_scenario(path)
    safe = rig.pipes[TransientLaw(rig).paper.safe].name
    run = run_scenario(rig, sc, ("adaptive:transient", f"passive:{safe}"),
                       controller_rig=startup_rig(rig), progress=False, design_rig=rig)
    late = run.results["adaptive:transient"].t >= sc.file.loop.settle_time
    rms = {m: float(np.sqrt(np.mean(r.x[late] ** 2))) for m, r in run.results.items()}
    return (len(run.results["adaptive:transient"].switch_times()), rms["adaptive:transient"],
            rms[f"passive:{safe}"])


@pytest.mark.parametrize("seed", [1, 2])
def test_on_a_random_road_the_law_holds_the_safe_pipe(tmp_path, seed):
    """No tone: the estimate jumps over 1-9 Hz and is valid on about half the samples, the
    law's filter (a tone model) passes its innovation test on about half. Without the fallback
    (broadband_level = 0: the failure) the law moves several times a second, half the time on
    the barely damped wide pipe, 1.2 x the narrow pipe's rms; with it (the default) both shares
    fall below 0.6 within a few seconds and the law holds the narrow pipe."""
    mv0, rms0, safe0 = _road(tmp_path, seed, 0.0)
    assert mv0 > 60 and rms0 > 1.15 * safe0, (mv0, rms0, safe0)  # the failure
    mv, rms, safe = _road(tmp_path, seed, 0.6)
    assert mv <= 20 and rms < 1.03 * safe, (mv, rms, safe)


@pytest.mark.parametrize("name", ["fig10b", "pw_near", "pw_far"])
def test_the_broadband_fallback_never_fires_on_a_tone(name):
    """fig10b's estimate is valid on half its samples (a response at the LVDT's noise) and the
    law's filter passes on all of them; pw_near and pw_far change frequency twice (the filter
    fails for a while, the estimate is re-armed): at least one share stays above 0.6, and the
    closed loop is the one without the fallback, sample by sample."""
    rig = load_rig(MODEL)
    sc = load_scenario(ROOT / "models" / "scenarios" / f"{name}.toml")
    xs = []
    for level in (0.0, 0.6):
        r2 = _with_controller(rig, broadband_level=level)
        run = run_scenario(r2, sc, ("adaptive:transient",), controller_rig=startup_rig(r2),
                           progress=False, design_rig=r2)
        xs.append(run.results["adaptive:transient"].x)
    assert np.array_equal(xs[0], xs[1])


def test_the_broadband_flag_follows_the_larger_share_with_hysteresis(rig):
    """The rule on the law's own state (`TransientLaw._broadband`): below broadband_level the
    target is the safe pipe, and only above broadband_release again."""
    law = TransientLaw(rig, dataclasses.replace(rig.file.controller, broadband_time=0.01),
                       1000.0)
    g = {"tone": ca.SX.sym("t"), "tone_valid": ca.SX.sym("v"), "broadband": ca.SX.sym("b")}
    h, v, tgt = ca.SX.sym("h"), ca.SX.sym("valid"), ca.SX.sym("tgt")
    (tn, tv), b, t2 = law._broadband(g, h > 0.5, v, tgt)
    f = ca.Function("bb", [g["tone"], g["tone_valid"], g["broadband"], h, v, tgt], [tn, tv, b, t2])
    safe = float(law.paper.safe)
    other = 1.0 - safe
    # a = dt / time = 0.1: both shares move a tenth of the way to the sample's flags
    out = [float(o) for o in f(0.62, 0.5, 0.0, 0.0, 0.0, other)]
    assert out[0] == pytest.approx(0.558) and out[1] == pytest.approx(0.45)
    assert out[2] == 1.0 and out[3] == safe  # below 0.6: broadband, the safe pipe
    out = [float(o) for o in f(0.7, 0.2, 1.0, 1.0, 0.0, other)]
    assert out[2] == 1.0 and out[3] == safe  # 0.73: still broadband (release 0.8)
    out = [float(o) for o in f(0.79, 0.2, 1.0, 1.0, 0.0, other)]
    assert out[2] == 0.0 and out[3] == other  # 0.811: a tone again, the paper's target
    out = [float(o) for o in f(0.2, 0.7, 0.0, 0.0, 1.0, other)]
    assert out[2] == 0.0  # the valid share alone (0.73) keeps it a tone
    off = TransientLaw(rig, dataclasses.replace(rig.file.controller, broadband_level=0.0), 1000.0)
    (tn, tv), b, t2 = off._broadband(g, h > 0.5, v, tgt)
    assert str(b) == "b" and str(t2) == "tgt"


def _switch_on_a_new_target(rig, timing: float, f_rel: float):
    """(the sample of the move to the wide pipe, the law's states): the linear plant at
    f_rel f_tr, the estimate invalid for 2 s (the narrow pipe held, the observer converged on
    it), then valid and right: the target changes to the wide pipe at sample 2000."""
    law = TransientLaw(rig, dataclasses.replace(rig.file.controller, move_timing=timing))
    f_tr = math.sqrt(N.value(rig, "omega_tr_sq")) / (2 * math.pi)
    S, cfg = _simulate(rig, law, law.step_function(), 2500, f=f_rel * f_tr, amp=1.5e-3,
                       valid=lambda k: float(k >= 2000))
    L = law.layout.index
    assert np.all(cfg[:2000] == 0) and S[2000, L("paper_pipe")] == 1
    assert np.any(cfg[2000:] == 1)  # the move is made within the run
    return 2000 + int(np.argmax(cfg[2000:] == 1)), S, L, law


def test_the_move_to_a_new_target_waits_for_the_least_free_energy(rig):
    """`move_timing`: near f_tr the switch waits while the free energy it would leave (J of
    the target, the law's state `j_move`) still falls from one sample to the next, at most half
    a period, and is made where it stopped falling. Without it (0) the law moves at the first
    sample it wants the target (k0: the away rule keeps the narrow pipe while it removes free
    energy, 49 samples here); with it the same states up to k0, then one unbroken wait while J
    falls (25 samples, J 952 -> 873 mm^2 s when written). Outside `move_timing_band` the move
    does not wait."""
    k0, S0, L, law = _switch_on_a_new_target(rig, 0.0, 1.06)
    k, S, L, law = _switch_on_a_new_target(rig, 1.0, 1.06)
    J, waited = S[:, L("j_move")], S[:, L("waited")]
    half = 1.0 / (2 * 1.06 * law.d.omega_tr / (2 * math.pi) * law.d.dt)  # samples
    assert np.array_equal(S0[:k0, :L("j_move")], S[:k0, :L("j_move")])  # the same law before
    assert k0 + 2 <= k <= k0 + half + 1, (k0, k)
    assert np.array_equal(waited[k0:k], np.arange(1, k - k0 + 1))  # one wait, unbroken
    assert np.all(np.diff(J[k0 - 1:k]) < 0)  # the move's J fell throughout it
    assert J[k] >= J[k - 1] or waited[k - 1] >= half - 1  # ... and the move where it stopped
    assert J[k] < 0.95 * J[k0], (J[k], J[k0])
    assert waited[k] == 0
    # at 1.3 f_tr the move's J still falls where the law moves (the band alone holds the wait
    # back: with a band of 0.4 the move waits, 36 -> 62 samples after the change when written)
    k_far, *_ = _switch_on_a_new_target(rig, 0.0, 1.3)
    k_far_t, S_far, _, _ = _switch_on_a_new_target(rig, 1.0, 1.3)
    assert k_far_t == k_far
    assert S_far[k_far, L("j_move")] < S_far[k_far - 1, L("j_move")]
    k_wide, *_ = _switch_on_a_new_target(_with_controller(rig, move_timing_band=0.4), 1.0, 1.3)
    assert k_wide > k_far + 1, (k_wide, k_far)


UP_CHIRP = CHIRP.format(name="up_through_f_tr", seed=3, amplitude=1.5e-3, f_start=2.2,
                        f_end=3.2, duration=30.0)


def test_the_timed_switch_lowers_the_crossing_peak(tmp_path):
    """A 30 s up-chirp through f_tr at 5 % damping, the oracle (the law on the true frequency:
    the timing alone, without the estimate's scatter): its peak x C_r,opt's 1.48 without
    `move_timing` and 1.26 with it when written (docs/laws.md, "The move to the target at its
    minimum in time")."""
    path = tmp_path / "up.toml"
    path.write_text(UP_CHIRP)
    sc = load_scenario(path)
    base = load_rig(MODEL)
    peaks = []
    for timing in (0.0, 1.0):
        rig = _with_controller(base, move_timing=timing)
        run = run_scenario(rig, sc, ("passive:optimal", "oracle:transient"),
                           damping=damping_for_ratio(rig, 0.05), progress=False)
        pk = {m: float(np.abs(r.x[r.t >= 1.0]).max()) for m, r in run.results.items()}
        peaks.append(pk["oracle:transient"] / pk["passive:optimal"])
    assert peaks[1] < 0.92 * peaks[0], peaks


def test_missing_pressure_falls_back_to_the_paper_law_and_recovers(rig, law, step):
    bad = range(1500, 1600)
    S, cfg = _simulate(rig, law, step, 3500,
                       pressure=lambda k, p: float("nan") if k in bad else p)
    h = S[:, law.layout.index("healthy_for")]
    assert h[1550] == 0  # fault: diverged -> the paper law acts
    assert np.all(cfg[1500:1600] == int(S[1550, law.layout.index("paper_pipe")]))
    assert np.all(np.isfinite(S))  # NaN never enters the state
    assert h[-1] >= law.d.recover  # and it recovers


def test_a_wrong_pressure_reference_is_detected_as_divergence(rig, law, step):
    """A 5 kPa offset on the pressure (a wrong start-up reading, a drifting gauge): the innovation
    test trips, the covariance is reset, and the paper law acts until the observer is healthy."""
    S, _ = _simulate(rig, law, step, 4000, pressure=lambda k, p: p + (5e3 if k >= 2000 else 0.0))
    h = S[:, law.layout.index("healthy_for")]
    assert h[1999] >= law.d.recover
    assert np.min(h[2000:2300]) == 0
    # the offset is absorbed by the marginal (total air mass) mode: healthy again
    assert h[-1] >= law.d.recover


def test_no_valve_move_while_the_estimate_is_invalid(rig, law, step):
    # a frequency above f_tr: the paper law would switch, the transient law would move; invalid
    _, cfg = _simulate(rig, law, step, 1500, f=4.5, valid=0.0)
    assert np.all(cfg == law.paper.safe)


def test_no_fallback_move_while_the_estimate_is_invalid(rig, law, step):
    """The observer diverged (a failed pressure reading) while the valves are off the paper's
    pipe: they go back to it on a valid estimate only."""
    S, _ = _simulate(rig, law, step, 2000, f=4.5)
    X = S[-1].copy()
    assert X[law.layout.index("paper_pipe")] == 1  # the paper's choice above f_tr: wide
    X[law.layout.index("cmd")] = X[law.layout.index("prev")] = 0.0  # the valves on the narrow pipe
    X[law.layout.index("since")] = 1e3
    X[law.layout.index("tokens")] = law.d.burst
    mod2 = law.paper.coefficient_vector()
    ref = [0.0, rig.static_gauge_pressure]
    nan = float("nan")
    for valid, expected in ((0.0, 0), (1.0, 1)):
        st, cfg, diag = step(X, 4.5, valid, 0.0, nan, ref, mod2, 1.0)
        assert float(diag[0]) == 0.0  # diverged: the paper law acts
        assert int(cfg) == expected, valid


def _off_target(law, X, cmd, away):
    """X with the valves on configuration `cmd`, settled, tokens full; away: the law's own move
    (a brake) put them there (1) or an override did (0)."""
    X = X.copy()
    L = law.layout.index
    X[L("cmd")] = X[L("prev")] = float(cmd)
    X[L("since")] = 1e3
    X[L("tokens")] = law.d.burst
    X[L("away")] = float(away)
    return X


def test_a_brake_returns_to_the_target_on_an_invalid_estimate(rig, law, step):
    """A brake (the law's own move away from the target) is undone on an invalid estimate too,
    healthy observer or not: the target is the paper law's last valid choice. Measured before
    (a 2.9 Hz tone of 3 mm, docs/laws.md "The way back from a brake, and a stroke guard"): the
    estimate went invalid during a brake to the narrow pipe and the valves stayed there, 4 -> 13
    mm in 0.6 s. After an override (away = 0: the firmware's safe valves) they still wait for a valid one."""
    S, _ = _simulate(rig, law, step, 2000, f=4.5)
    assert S[-1][law.layout.index("paper_pipe")] == 1  # the target above f_tr: wide
    mod2 = law.paper.coefficient_vector()
    ref = [0.0, rig.static_gauge_pressure]
    nan = float("nan")
    for p_m, healthy in ((rig.static_gauge_pressure, 1.0), (nan, 0.0)):
        for away, expected in ((1, 1), (0, 0)):
            X = _off_target(law, S[-1], 0, away)
            st, cfg, diag = step(X, 4.5, 0.0, 0.0, p_m, ref, mod2, 1.0)
            assert float(diag[0]) == healthy
            assert int(cfg) == expected, (healthy, away)
            if expected == 1:  # back on the target: no longer away
                assert float(st[law.layout.index("away")]) == 0.0


def test_the_stroke_guard_moves_to_the_safe_pipe_and_holds_it(rig, law, step):
    """An LVDT reading beyond `stroke_guard` off the safe pipe: the safe pipe, on an invalid
    estimate too, held `stroke_guard_hold`; on the safe pipe the guard does not fire (its
    forced response cannot hold it there); off (0), the law's own choice."""
    S, cfg = _simulate(rig, law, step, 2000, f=4.5)
    assert cfg[-1] == 1  # wide, the target
    mod2 = law.paper.coefficient_vector()
    ref = [0.0, rig.static_gauge_pressure]
    p = rig.static_gauge_pressure
    G, L = law.d.guard, law.layout.index
    assert G == rig.file.controller.stroke_guard > 0
    X = _off_target(law, S[-1], 1, 0)
    for x_m, valid, expected in ((0.9 * G, 1.0, 1), (1.1 * G, 0.0, 0), (-1.1 * G, 1.0, 0)):
        st, c, _ = step(X, 4.5, valid, x_m, p, ref, mod2, 1.0)
        assert int(c) == expected, (x_m, valid)
    # held: back inside the guard, the safe pipe stays for the hold, then the law decides
    Y = np.array(step(X, 4.5, 1.0, 1.1 * G, p, ref, mod2, 1.0)[0]).ravel()
    assert Y[L("cmd")] == law.paper.safe and Y[L("away")] == 1.0
    off = TransientLaw(rig, dataclasses.replace(law.cfg, stroke_guard=0.0)).step_function()
    held, free = [], []
    for _ in range(law.d.guard_hold + 50):
        st, c, _ = step(Y, 4.5, 1.0, 0.0, p, ref, mod2, 1.0)
        held.append(int(c))
        free.append(int(off(Y, 4.5, 1.0, 0.0, p, ref, mod2, 1.0)[1]))  # the law without it
        Y = np.array(st).ravel()
    h = law.d.guard_hold - 1  # samples after the firing one
    assert set(held[:h]) == {law.paper.safe} and 1 in free[:h]  # held against the law
    assert held[h:] == free[h:]  # then the law's own choice
    # on the safe pipe beyond the guard: no firing
    Z = _off_target(law, S[-1], law.paper.safe, 0)
    st, _, _ = step(Z, 4.5, 1.0, 1.5 * G, p, ref, mod2, 1.0)
    assert float(st[L("guard")]) == 1e9
    # off: the law's own choice, the wide pipe
    assert int(off(X, 4.5, 1.0, 1.1 * G, p, ref, mod2, 1.0)[1]) == 1


def test_rate_limit_and_law_choice_in_the_rig_loop(rig):
    rig = rig.with_valves(allow_closed=True)  # the third configuration, all valves shut
    sc = load_scenario(ROOT / "models" / "scenarios" / "fig8_base.toml")
    ex = build_excitation(sc, rig, rig.estimator.sample_rate)
    cc = rig.file.controller
    t = run_closed(rig, ex, sc.file.loop.measured, False, law="transient")
    p = run_closed(rig, ex, sc.file.loop.measured, False, law="paper")
    T = ex.t[-1]
    n = len(t.switch_times())
    assert n <= cc.max_switch_rate * T + cc.switch_burst
    gaps = np.diff(t.switch_times())
    assert gaps.size == 0 or gaps.min() >= cc.min_gap - 1.5e-3
    # the closed state is used and the wide-pipe segment is much quieter than with the paper law
    assert np.any(t.pipe == len(rig.pipes))
    seg = (t.t >= 11) & (t.t < 20)
    assert np.sqrt(np.mean(t.x[seg] ** 2)) < 0.5 * np.sqrt(np.mean(p.x[seg] ** 2))
    # the valve delay: the acting configuration lags the command by [valves] delay
    assert set(np.unique(p.pipe)) <= {0, 1}


def test_unknown_laws_and_options_are_refused(rig):
    with pytest.raises(ValueError, match="unknown law"):
        loop_law(rig, 1000.0, "fuzzy")
    sc = load_scenario(ROOT / "models" / "scenarios" / "fig8_base.toml")
    with pytest.raises(ModelFileError, match="no law named"):
        expand_modes(rig, sc, ["adaptive:fuzzy"])
    with pytest.raises(ModelFileError, match="law"):
        rig.with_controller(law="fuzzy")
    with pytest.raises(ModelFileError, match=r"\[controller\] horizn = 0.1: unknown key"):
        rig.with_controller(horizn=0.1)
    text = open(MODEL).read().replace('law = "transient"', 'law = "fuzzy"', 1)
    with pytest.raises(ModelFileError, match="law"):
        parse_rig(text, "bad.toml")
    text = open(MODEL).read().replace('[controller]\n', '[controller]\nhorizn = 0.1\n', 1)
    with pytest.raises(ModelFileError, match="unknown key"):
        parse_rig(text, "bad.toml")
    text = open(MODEL).read().replace('[controller]\n',
                                      '[controller]\nobserver_prediction = "quadratic"\n', 1)
    with pytest.raises(ModelFileError, match=r"observer_prediction.*'lines', 'nonlinear', "
                                             r"'linear'"):
        parse_rig(text, "bad.toml")


def test_step_function_is_float_safe_and_finite_on_nan_inputs(law, step):
    X = np.array(law.initial_state())
    mod2 = law.paper.coefficient_vector()
    for args in [(float("nan"), 1.0, 0.0, 2.5e5), (2.0, 1.0, float("nan"), 2.5e5),
                 (2.0, 1.0, 0.0, float("inf")), (2.0, float("nan"), 0.0, 2.5e5)]:
        f, v, x, p = args
        out = step(X, f, v, x, p, [0.0, 2.5e5], mod2, 1.0)
        assert np.all(np.isfinite(np.array(out[0]))), args
        assert int(out[1]) in range(law.n_configs)


def test_gain_table_is_the_steady_filter_at_its_grid_points_and_between(rig):
    """[controller] observer_gain = steady: the table holds the steady filter (the discrete
    Riccati equation per configuration and frequency) at its grid points, and the linear
    interpolation between them stays within 6 % of the gain, with a stable error dynamics."""
    from pneugen.control.transient import steady_filter

    law = TransientLaw(rig, dataclasses.replace(rig.file.controller, observer_gain="steady"))
    g = law.gains
    import casadi as ca
    om, cf = ca.SX.sym("om"), ca.SX.sym("c")
    K, S_inv, noise = law.gain_lookup(om, cf)
    look = ca.Function("look", [om, cf], [K, S_inv, ca.vertcat(*noise)])
    H = np.zeros((2, NZ))
    H[0, 0] = H[1, 2] = 1.0
    u = np.linspace(1.0, g.u_max, 2 * g.points - 1)  # grid points and midpoints
    for k in range(law.n_configs):
        for j, uk in enumerate(u):
            w = g.omega_lo * uk**4
            Kt, St, nt = (np.array(v) for v in look(w, k))
            Ke, Se, Pe = steady_filter(law.d, k, w)
            tol = 1e-5 if j % 2 == 0 else 0.06
            assert np.max(np.abs(Kt - Ke)) <= tol * np.max(np.abs(Ke)), (k, w)
            assert np.max(np.abs(St - Se)) <= tol * np.max(np.abs(Se)), (k, w)
            ne = [np.sum(Pt * Pe[:4, :4]) for Pt in law.d.P]
            assert np.allclose(nt.ravel(), ne, rtol=max(tol, 1e-4))
            th = w * law.d.dt
            R = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
            Pi = np.array(pi_matrix(law.d.polys[k], w, law.d.row_scale))
            F = np.block([[law.d.Ad[k], Pi @ R - law.d.Ad[k] @ Pi], [np.zeros((2, 4)), R]])
            assert np.max(np.abs(np.linalg.eigvals((np.eye(NZ) - Kt @ H) @ F))) < 1.0


def test_steady_and_propagated_own_observers_agree_after_convergence(rig):
    """The law's own observer with either gain on the same linear plant (2 Hz, no move): the
    excitation phasor and the free-response estimate agree once the propagated covariance has
    settled."""
    out = {}
    for gain in ("steady", "propagated"):
        law = TransientLaw(rig, dataclasses.replace(rig.file.controller, observer_gain=gain))
        S, cfg = _simulate(rig, law, law.step_function(), 4000)
        assert np.all(cfg == cfg[0])
        out[gain] = S[:, :NZ]
    late = slice(3000, None)
    amp = np.hypot(out["propagated"][late, 4], out["propagated"][late, 5])
    dw = np.hypot(*(out["steady"][late, 4:6] - out["propagated"][late, 4:6]).T)
    assert np.max(dw / amp) < 0.01
    dx = np.abs(out["steady"][late, 0] - out["propagated"][late, 0])
    assert np.max(dx) < 0.01 * np.max(np.abs(out["propagated"][late, 0]))


def test_the_command_state_follows_the_valves_applied(rig, law, step):
    """`applied` (the valve mask driven at the sample: the firmware's safe valves during a fault)
    replaces the command in the law's state, not in its answer: a move the law did not command
    costs no token and restarts the gap; the law's own command (-1, its own mask) or a mask that
    is no configuration (all shut without allow_closed) leave the state as without the input."""
    fa = law.step_function(applied=True)
    S, cfg = _simulate(rig, law, step, 2000, f=4.5)
    X = S[-1]
    assert cfg[-1] == 1 and X[law.layout.index("since")] > law.d.gap  # wide, settled
    mod2 = law.paper.coefficient_vector()
    ref = [0.0, rig.static_gauge_pressure]
    x_m, p_m = 0.0, rig.static_gauge_pressure
    own = step(X, 4.5, 1.0, x_m, p_m, ref, mod2, 1.0)
    valves = [c.valves for c in law.d.configs]
    for mask in (-1.0, float(valves[1]), 0.0, 3.0):  # the command, its mask, no configuration
        out = fa(X, 4.5, 1.0, x_m, p_m, ref, mod2, 1.0, mask)
        for a, b in zip(out, own):
            np.testing.assert_array_equal(np.array(a), np.array(b))
    safe = float(valves[law.paper.safe])
    st, c, _ = fa(X, 4.5, 1.0, x_m, p_m, ref, mod2, 1.0, safe)
    st, st0 = np.array(st).ravel(), np.array(own[0]).ravel()
    assert int(c) == int(own[1]) == 1  # the answer is the law's own
    assert st[law.layout.index("cmd")] == law.paper.safe and st[law.layout.index("prev")] == 1
    assert st[law.layout.index("since")] == 0.0
    assert st[law.layout.index("tokens")] == st0[law.layout.index("tokens")]
    # the observer propagates under the configuration acting: still wide (the valve delay)
    np.testing.assert_array_equal(st[:NZ], st0[:NZ])
    # overridden while the law moves: no token spent, the gap runs from the override
    Y = st.copy()
    for _ in range(law.d.gap):
        Y = np.array(fa(Y, 4.5, 1.0, x_m, p_m, ref, mod2, 1.0, safe)[0]).ravel()
    assert Y[law.layout.index("cmd")] == law.paper.safe
    assert Y[law.layout.index("since")] == law.d.gap
    assert Y[law.layout.index("tokens")] >= st[law.layout.index("tokens")]


def _fig10b_on_the_calibrated_rig(away: str):
    """Fig. 10(b) (0.05 mm at the wide pipe's resonance, the target the narrow pipe) on the
    calibrated physical rig, the transient law with away_rule = away and without the LVDT
    cross-check (which would hold the wrong targets back: the away rule alone is tested):
    (rms, narrow pipe's rms, wrong-side time)."""
    cal = load_rig(ROOT / "models" / "nieto2011_calibrated.toml")
    cfg = dataclasses.replace(cal.file.controller, away_rule=away)
    est = dataclasses.replace(cal.file.estimator, lvdt_check=False)
    cal = dataclasses.replace(cal, file=dataclasses.replace(cal.file, controller=cfg,
                                                            estimator=est))
    sc = load_scenario(ROOT / "models" / "scenarios" / "fig10b.toml")
    s = run_scenario(cal, sc, ["adaptive", "passive:narrow"], progress=False).summary()["modes"]
    return (s["adaptive"]["rms_x"], s["passive:narrow"]["rms_x"],
            s["adaptive"]["wrong_side_time"])


def test_the_law_does_not_hold_a_configuration_away_from_the_target_for_good():
    """At small excitation the significance floor is as large as every predicted free energy:
    under the old rule (away_rule "until_small") a damping move to the wide pipe in the first
    0.3 s was kept for the rest of the run (29.7 s on the wrong side, rms 1.57 x the narrow
    pipe's). Away from the target the law now stays only while that configuration still removes
    free energy (`TransientLaw._stay_away`)."""
    rms, narrow, wrong = _fig10b_on_the_calibrated_rig("braking")
    old_rms, _, old_wrong = _fig10b_on_the_calibrated_rig("until_small")
    assert old_wrong > 25.0 and old_rms > 1.4 * narrow  # the failure this guards against
    assert wrong < 15.0, wrong
    assert rms < 1.3 * narrow, (rms, narrow)


TONE = """name = "{name}"
[excitation]
kind = "piecewise"
noise_variance = 5.0e-9
seed = {seed}
[[excitation.segment]]
duration = {duration}
amplitude = {amplitude}
frequency = {frequency}
[loop]
measured = "response"
"""


def _brakes_after_steps(tmp_path, settle: float, seed: int):
    """(moves, [time since the estimate last stepped at each move away from the target]) on a
    5.41 Hz tone far above f_tr (the target: the wide pipe once the estimate is valid), the
    board's configuration, no damping, `estimate_settle` = settle."""
    rig = load_rig(MODEL)
    # switch_brake_time 0: the wait everywhere, also in the 2 s after the target's change
    # from the safe pipe at the start (the exception's own guard: Fig. 8's middle segment in
    # tests/test_laws.py)
    # phasor_check 0: the wait alone (the phasor check holds most of these brakes back too)
    cfg = dataclasses.replace(rig.file.controller, estimate_settle=settle, switch_brake_time=0.0,
                              phasor_check=0.0)
    rig = dataclasses.replace(rig, file=dataclasses.replace(rig.file, controller=cfg))
    path = tmp_path / f"tone_{seed}.toml"
    path.write_text(TONE.format(name="tone_5p4", seed=seed, duration=15.0,
                                 amplitude=1.27e-3, frequency=5.41))
    r = run_scenario(rig, load_scenario(path), ("adaptive:transient",),
                     progress=False).results["adaptive:transient"]
    f = np.nan_to_num(r.f_hat)
    stepped = np.abs(np.diff(f)) > rig.file.controller.estimate_step * np.maximum(f[:-1], 0.05)
    f_tr = math.sqrt(N.value(rig, "omega_tr_sq")) / (2 * math.pi)
    delay = Timing.of(rig).valve_delay  # r.pipe: the configuration acting at the valves
    steps = np.flatnonzero(stepped) + 1  # the samples at which the law saw a step
    ages = []
    for k in np.flatnonzero(np.diff(r.pipe)) + 1:
        d = k - delay  # the sample of the command
        # a move to the narrow pipe where the estimate puts the target on the wide one
        if r.pipe[k] == 0 and f[d] > 1.1 * f_tr:
            before = steps[steps <= d]
            ages.append(r.t[d] - (r.t[before[-1]] if len(before) else -np.inf))
    return len(r.switch_times()), ages


def test_no_brake_move_before_the_filter_settles_after_a_step_of_the_estimate(tmp_path):
    """A new window steps the estimate; the law's forced response Pi(omega) w jumps with it and
    its filter reads the jump as free energy until it re-converges. Without the wait
    (`estimate_settle` = 0) the law brakes on that (moves to the narrow pipe within the first
    0.2 s after a step); with the default it waits, and moves less."""
    moves0, ages0 = _brakes_after_steps(tmp_path, 0.0, seed=5)
    moves, ages = _brakes_after_steps(tmp_path, 0.2, seed=5)
    assert sum(a < 0.2 for a in ages0) >= 5, ages0  # the failure this guards against
    assert all(a >= 0.2 - 1e-9 for a in ages), [a for a in ages if a < 0.2]
    # 49 against 79 when written; 49 against 59 since the observer's nonlinear prediction
    # (without the wait the law brakes less on the better estimate)
    assert moves < 0.9 * moves0, (moves, moves0)


def test_a_large_tone_between_the_pipes_resonances_runs_to_its_end(tmp_path):
    """`scripts/board_sweep.py` seed 202's `pwnear_202_5` (its first segment: 3 mm at 2.92 Hz,
    between f_tr and the narrow pipe's resonance), no damping. Before the way back from a brake
    on an invalid estimate the run left the height range at 4.5 s (the estimate went invalid
    during a brake to the narrow pipe, 4 -> 13 mm in 0.6 s on it; the code before, on this
    file: stopped at 4.481 s). Now it runs to its end, with the stroke guard off too. Close to
    the range still (measured: peak 20.6 mm with the guard, 21.3 mm without, of +-25 mm): at
    12-20 mm the estimate on y_hat reads 1.8-2.2 Hz, the target is the narrow pipe, on which the
    guard does not fire (docs/laws.md, "The way back from a brake, and a stroke guard")."""
    rig = load_rig(MODEL)
    path = tmp_path / "near.toml"
    path.write_text(TONE.format(name="pwnear_202_5", seed=56, duration=8.0,
                                 amplitude=2.9812e-3, frequency=2.924))
    for guard in (rig.file.controller.stroke_guard, 0.0):
        cfg = dataclasses.replace(rig.file.controller, stroke_guard=guard)
        r = run_scenario(dataclasses.replace(rig, file=dataclasses.replace(rig.file,
                                                                           controller=cfg)),
                         load_scenario(path), ("adaptive:transient",),
                         progress=False).results["adaptive:transient"]
        assert r.stopped is None, (guard, r.stopped)
        assert r.t[-1] == pytest.approx(8.0, abs=2e-3), guard


def _own_observer_w_error(rig, prediction: str, k: int, f: float, amp: float,
                          plant_states=None) -> tuple[float, np.ndarray]:
    """The law's own observer (its own filter of (xi, w)) on the rig's plant (Eq. 1 through the
    file's lines) under a tone on configuration k held at the valves (`applied`), the true
    frequency: the rms error of w against (y, ydot / omega) after 4 s over the phasor's rms,
    and the plant's states (computed once per case)."""
    law = TransientLaw(rig, dataclasses.replace(rig.file.controller,
                                                observer_prediction=prediction))
    dt = law.d.dt
    t = np.arange(int(8.0 / dt)) * dt
    y = amp * np.clip(t / 2.0, 0.0, 1.0) * np.sin(2 * math.pi * f * t)
    yd = np.gradient(y, dt)
    if plant_states is None:
        W = valve_inputs(rig, np.full(len(t), law.restrictions()[k]), np.full(len(t), k))
        plant_states = simulate_fixed(plant(rig, dt), y, yd, W)
    x, pg = plant_states[:, 0], plant_states[:, 2] - rig.file.rig.atmospheric_pressure
    n = len(t)
    ones = np.ones((1, n))
    ref = np.array(controller_reference(rig), float)[:, None] * ones
    mod2 = np.array(law.paper.coefficient_vector(), float)[:, None] * ones
    S, _, _ = law.step_function(applied=True).mapaccum(n)(
        law.initial_state(), f * ones, ones, x[None, :], pg[None, :], ref, mod2, ones,
        float(law.d.configs[k].valves) * ones)
    w = np.array(S)[4:6] * W_SCALE
    s = t > 4.0
    ph = np.vstack([y, yd / (2 * math.pi * f)])[:, s]
    return float(np.sqrt(np.sum((w[:, s] - ph) ** 2) / np.sum(ph ** 2))), plant_states


@pytest.mark.slow
def test_the_law_observer_predicts_with_the_physical_lines_own_law():
    """`[controller] observer_prediction = "lines"` (the default): on a physical line the law's
    own observer adds Eq. (1)'s remainder through the line's own flow law (`control.remainder`,
    as the base-motion observer), and its excitation phasor w follows the base motion where
    the describing function alone does not (measured: narrow pipe at 2.75 Hz, 2 mm, 7.3 mm of
    stroke: 20.0 -> 1.9 %; wide pipe at 2.4 Hz, 1 mm, near its resonance: 111 -> 19 %)."""
    rig = load_rig(ROOT / "models" / "nieto2011_physical.toml")
    assert rig.file.controller.observer_prediction == "lines"
    for k, f, amp, lin_min, lines_max in ((0, 2.75, 2e-3, 0.12, 0.04),
                                          (1, 2.4, 1e-3, 0.8, 0.3)):
        e_lin, X = _own_observer_w_error(rig, "linear", k, f, amp)
        e_lines, _ = _own_observer_w_error(rig, "lines", k, f, amp, X)
        assert e_lin > lin_min and e_lines < lines_max, (k, e_lin, e_lines)


def test_the_law_observer_prediction_on_a_laminar_rig(rig):
    """On the laminar file "lines" is the linear step (nothing added: the generated code of the
    default file is unchanged), "nonlinear" adds Eq. (1)'s remainder in every configuration,
    and it is what makes w follow a large stroke (narrow pipe at 2.9 Hz, 3 mm, 13 mm of
    stroke: 91 -> 2.1 %, measured)."""
    cfg = rig.file.controller
    assert cfg.observer_prediction == "lines"
    assert TransientLaw(rig)._rem is None
    assert TransientLaw(rig, dataclasses.replace(cfg, observer_prediction="linear"))._rem is None
    e_lin, X = _own_observer_w_error(rig, "linear", 0, 2.9, 3e-3)
    e_nl, _ = _own_observer_w_error(rig, "nonlinear", 0, 2.9, 3e-3, X)
    assert e_lin > 0.5 and e_nl < 0.05, (e_lin, e_nl)
