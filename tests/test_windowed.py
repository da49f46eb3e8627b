"""The practical windowed estimator: both realisations agree, it tracks, and it refuses bad input."""

import math

import numpy as np
import pytest

from pneugen import signals as SG
from pneugen.errors import ModelFileError, SignalError
from pneugen.config.estimator import EstimatorConfig
from pneugen.estimators.windowed import WindowedEstimator, flop_count
from pneugen.model.rigfile import parse_rig

from .helpers import MODEL

FS = 1000.0
NOISE = SG.PAPER_NOISE_VARIANCE
ARITH = {"add", "sub", "mul", "div", "neg", "sq", "twice", "inv", "sqrt", "fmin", "fmax", "floor",
         "fabs"}


@pytest.fixture(scope="module")
def harmonic():
    return WindowedEstimator(EstimatorConfig())


@pytest.fixture(scope="module")
def chirp():
    return WindowedEstimator(EstimatorConfig(kind="chirp"))


def _bench_signals():
    rng = np.random.default_rng(7)
    s5 = SG.fig5(duration=2.0, phase=0.9).with_noise(NOISE, rng)
    s8 = SG.fig8(segment=2.0, phase=2.1).with_noise(NOISE, rng)
    y8 = s8.y.copy()
    y8[3000:3040] = np.nan  # a fault in the middle
    s9 = SG.fig9(duration=200.0, phase=0.2)
    y9 = s9.y[:12000] + rng.normal(0, math.sqrt(NOISE), 12000)
    return {"fig5": s5.y, "fig8+nan": y8, "fig9": y9}


@pytest.mark.parametrize("kind", ["harmonic", "chirp"])
def test_numpy_reference_and_casadi_step_agree(kind, harmonic, chirp):
    est = harmonic if kind == "harmonic" else chirp
    for name, y in _bench_signals().items():
        a = est.run(y)
        b = est.run_compiled(y, block=3000)
        scale = np.maximum(np.abs(a.f_hat), 1.0)
        assert np.max(np.abs(a.f_hat - b.f_hat) / scale) <= 1e-9, name
        assert np.array_equal(a.valid, b.valid), name
        assert np.max(np.abs(a.quality - b.quality)) <= 1e-9, name
        if kind == "chirp":
            assert np.max(np.abs(a.extra["phi2"] - b.extra["phi2"])) <= 1e-9, name


def test_step_function_signature_and_cost(harmonic, chirp):
    f = harmonic.step_function()
    assert f.name_in() == ["state", "y"] and f.name_out()[:2] == ["state_next", "f_hat"]
    assert f.size1_in(0) == harmonic.layout.size == len(harmonic.initial_state())
    h = flop_count(f)
    c = flop_count(chirp.step_function())
    assert sum(v for k, v in h.items() if k in ARITH) <= 200
    assert c["total"] <= 1500
    # no free symbols, and evaluable at the initial state
    out = f(harmonic.initial_state(), 0.0)
    assert np.all(np.isfinite(np.array(out[0])))


def test_batch_rows_equal_single_runs(harmonic):
    rng = np.random.default_rng(3)
    Y = np.array([SG.fig5(duration=1.0, phase=p).with_noise(NOISE, rng).y for p in (0.1, 2.0, 4.0)])
    batch = harmonic.run(Y)
    for i in range(3):
        single = harmonic.run(Y[i])
        np.testing.assert_array_equal(batch.f_hat[i], single.f_hat)


@pytest.mark.parametrize("f0", [0.7, 2.0, 4.5, 10.0])
def test_noise_free_accuracy(harmonic, f0):
    """Trapezoid quadrature bias of the windows: O((omega / fs)^2), below 0.1 % up to 10 Hz."""
    s = SG.harmonic(1e-3, f0, 6.0, FS, phase=0.3)
    tr = harmonic.run_compiled(s.y)
    sel = s.t > 3.0
    assert tr.valid[sel].all()
    assert np.max(np.abs(tr.f_hat[sel] / f0 - 1)) < 1.2e-3


def test_paper_case_settles_and_stays(harmonic):
    rng = np.random.default_rng(11)
    Y = np.array([SG.fig5(duration=4.0, phase=p).with_noise(NOISE, rng).y
                  for p in rng.uniform(0, 2 * math.pi, 12)])
    tr = harmonic.run(Y)
    t = SG.time_base(4.0, FS)
    from pneugen.bench.metrics import settling_time

    st = [settling_time(t, tr.f_hat[i], np.full_like(t, 2.0)) for i in range(12)]
    assert np.nanmax(st) < 0.5
    assert np.max(np.abs(tr.f_hat[:, t > 1.0] / 2 - 1)) < 0.02


def test_follows_frequency_steps(harmonic):
    rng = np.random.default_rng(5)
    s = SG.fig8(segment=3.0, phase=0.5).with_noise(NOISE, rng)
    tr = harmonic.run_compiled(s.y)
    for t0, f in ((3.0, 4.5), (6.0, 2.0)):
        sel = (s.t > t0 + 0.6) & (s.t < t0 + 3.0)
        assert np.max(np.abs(tr.f_hat[sel] / f - 1)) < 0.02


def test_chirp_tracks_instantaneous_frequency_and_rate(chirp):
    s = SG.chirp(1.5e-3, 1.0, 5.0, 30.0, FS, phase=0.4).with_noise(NOISE, 2)
    tr = chirp.run_compiled(s.y)
    sel = s.t > 5.0
    assert np.max(np.abs(tr.f_hat[sel] / s.f_true[sel] - 1)) < 0.01
    phi2 = math.pi * 4.0 / 30.0
    assert np.median(tr.extra["phi2"][sel]) == pytest.approx(phi2, rel=0.05)
    # the harmonic estimator lags on the same chirp: the trend is what makes the difference
    h = WindowedEstimator(EstimatorConfig()).run_compiled(s.y)
    lag = np.median(np.abs(h.f_hat[sel] / s.f_true[sel] - 1))
    assert lag > 3 * np.median(np.abs(tr.f_hat[sel] / s.f_true[sel] - 1))


def test_fig9_chirp_converges_within_2s():
    """Issue 13: on the Fig. 9 chirp (1.5 mm, 0.5 -> 10 Hz in 200 s, the paper's noise; here its
    first 40 s, 8 phases) every run is within +-2 % of the instantaneous frequency (and valid)
    for >= 98 % of the samples after 2 s, and converges (stays within 2 % to the end) by 2 s.
    The windows at 0.5 Hz span about a period of a chirp whose frequency moves 10-20 % over
    one: the harmonic kernels alone are off by up to 2 % there (phase dependent) and the trend
    through them took 3.5 s (p95) to settle; the local chirp kernels at the trend's rate and the
    first-order points of the trend are what this checks."""
    from pneugen.bench import metrics

    est = WindowedEstimator(EstimatorConfig(kind="chirp"))
    rng = np.random.default_rng(9)
    # the first 40 s of Fig. 9: 0.5 -> 2.4 Hz (SG.fig9(duration=40) would sweep 0.5 -> 10 Hz)
    sigs = [SG.chirp(1.5e-3, 0.5, 0.5 + 9.5 * 40.0 / 200.0, 40.0, FS, p)
            for p in np.linspace(0, 2 * math.pi, 8, endpoint=False)]
    Y = np.stack([s.with_noise(NOISE, rng).y for s in sigs])
    t, f = sigs[0].t, sigs[0].f_true
    tr = est.run(Y)
    after = t >= 2.0
    outside = (np.abs(tr.f_hat[:, after] / f[after] - 1) > 0.02) | ~tr.valid[:, after]
    assert np.max(np.mean(outside, axis=1)) <= 0.02
    conv = [metrics.converged_time(t, tr.f_hat[r], f, 0.02, valid=tr.valid[r]) for r in range(8)]
    assert np.all(np.isfinite(conv)) and max(conv) <= 2.0, conv
    # the chirp rate (phi2 = pi x 9.5 / 200 rad/s^2) is known within 5 % after 5 s
    sel = t >= 5.0
    np.testing.assert_allclose(np.median(tr.extra["phi2"][:, sel], axis=1), math.pi * 9.5 / 200,
                               rtol=0.05)


# ------------------------------------------------------------------ bad input
def _fault_case(y, harmonic, t_fault_end, f0=2.0):
    tr = harmonic.run_compiled(y)
    assert np.all(np.isfinite(tr.f_hat)) and np.all(np.isfinite(tr.quality))
    return tr


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e9])
def test_non_finite_samples_are_a_fault_with_recovery(harmonic, bad):
    s = SG.fig5(duration=5.0, phase=1.0).with_noise(NOISE, 1)
    y = s.y.copy()
    y[2000:2300] = bad
    tr = _fault_case(y, harmonic, 2.3)
    t = s.t
    assert not tr.valid[(t >= 2.0) & (t < 2.3)].any()
    assert tr.valid[t > 1.0][0]
    # recovers within one planned window (window_periods / f = 0.6 s) after the fault
    after = (t >= 2.3 + 0.6) & (t < 5.0)
    assert tr.valid[after].all()
    assert np.max(np.abs(tr.f_hat[after] / 2 - 1)) < 0.02
    # the held estimate during the fault is the last good one
    assert abs(tr.f_hat[2200] / 2 - 1) < 0.02


def test_single_nan_sample(harmonic):
    s = SG.fig5(duration=3.0, phase=1.0).with_noise(NOISE, 1)
    y = s.y.copy()
    y[1500] = np.nan
    tr = _fault_case(y, harmonic, 1.5)
    assert not tr.valid[1500]
    assert tr.valid[(s.t > 1.5 + 0.6)].all()


def test_dead_signal_then_recovery(harmonic):
    s = SG.fig5(duration=6.0, phase=1.0).with_noise(NOISE, 1)
    y = s.y.copy()
    y[1000:3000] = 0.00123  # stuck sensor
    tr = _fault_case(y, harmonic, 3.0)
    stuck = (s.t > 1.05) & (s.t < 3.0)
    assert not tr.valid[stuck].any()
    after = s.t > 3.0 + 0.6
    assert tr.valid[after].all() and np.max(np.abs(tr.f_hat[after] / 2 - 1)) < 0.02


@pytest.mark.parametrize("level", [0.5, 0.8])
def test_clipped_signal_is_invalid(harmonic, level):
    s = SG.fig5(duration=5.0, phase=1.0).with_noise(NOISE, 1)
    y = np.clip(s.y, -level * 1e-3, level * 1e-3)
    tr = _fault_case(y, harmonic, 0)
    assert tr.valid[s.t > 1.0].mean() < 0.01


@pytest.mark.parametrize("case", ["dc", "zero", "noise", "above_nyquist_4", "nyquist"])
def test_signals_outside_the_model_are_invalid(harmonic, case):
    t = SG.time_base(5.0, FS)
    rng = np.random.default_rng(4)
    y = {"dc": 1e-3 + rng.normal(0, 7e-5, t.size), "zero": np.zeros_like(t),
         "noise": rng.normal(0, 7e-5, t.size),
         "above_nyquist_4": 1e-3 * np.sin(2 * math.pi * 300.0 * t),
         "nyquist": 1e-3 * np.cos(math.pi * FS * t)}[case]
    tr = harmonic.run_compiled(y)
    assert np.all(np.isfinite(tr.f_hat))
    assert not tr.valid[t > 0.5].any()


def test_state_stays_bounded_over_a_long_run(harmonic):
    s = SG.fig8(segment=20.0).with_noise(NOISE, 9)
    f = harmonic.step_function()
    F = f.mapaccum(len(s.y))
    res = F(harmonic.initial_state(), s.y[None, :])
    xs = np.array(res[0])
    names = harmonic.layout.names()
    mu = [i for i, n in enumerate(names) if ".mu" in n]
    assert np.all(np.isfinite(xs))
    # moments: sums of at most N <= window_max fs samples of |y| <= 3 mm, times v^j with v ~ 1
    bound = 2 * harmonic.cfg.window_max * FS * np.max(np.abs(s.y))
    assert np.max(np.abs(xs[mu])) < bound


# ------------------------------------------------------------------ configuration
def test_estimator_table_in_the_model_file():
    rig = parse_rig(MODEL.read_text())
    assert rig.estimator.kind == "harmonic" and rig.estimator.sample_rate == 1000.0


@pytest.mark.parametrize("extra,fragment", [
    ("f_max = 300.0", "above sample_rate / 4"),
    ('kind = "sawtooth"', "must be one of 'harmonic', 'chirp'"),
    ("window_min = 0.001", "only 1 samples"),
    ("windows = 4", "unknown key"),
    ('kind = "chirp"\nkernel_order = 2', "third order"),
    ("chains = 1", "must be in [2, 8]"),
    ("sample_rate = -5.0", "must be in [50, 50000]"),
])
def test_bad_estimator_tables(extra, fragment):
    text = MODEL.read_text().split("[estimator]")[0] + "[estimator]\n" + extra + "\n"
    with pytest.raises(ModelFileError, match=None) as ei:
        parse_rig(text, "m.toml")
    assert fragment in str(ei.value), str(ei.value)


def test_python_api_rejects_unknown_options():
    with pytest.raises(TypeError):
        EstimatorConfig(window=0.5)


def test_sample_rate_from_a_file_too_low_is_refused():
    with pytest.raises(SignalError, match="sample rate 50 Hz"):
        WindowedEstimator(EstimatorConfig(), sample_rate=50.0)


def test_chirp_estimate_held_through_valve_moves_follows_the_rate():
    """The board's re-armed estimator (estimators.excitation) on a chirp of 0.1 Hz/s with valve
    moves (and a burst after each, what a move's transient does to y_hat): the estimate held
    through a move moves along the chirp's rate, so it stays within 2 % (held constant for the
    ~0.6 s until a window after the move is complete, it would fall 2-3 % behind)."""
    from pneugen.estimators.excitation import MoveAwareEstimator
    from pneugen.estimators.kernels import NumpyOps

    s = SG.chirp(1.5e-3, 1.5, 3.5, 20.0, FS, phase=0.3).with_noise(NOISE, 5)
    y, t = s.y.copy(), s.t
    config = np.zeros_like(t)
    for k, tm in enumerate((8.0, 8.05, 12.0, 16.0)):
        config[t >= tm] = (k + 1) % 2
        burst = (t >= tm) & (t < tm + 0.08)
        y[burst] += 0.5e-3 * np.sin(2 * np.pi * 4.6 * (t[burst] - tm))
    ma = MoveAwareEstimator(EstimatorConfig(kind="chirp"), 0)
    state = ma.initial_state()
    f = np.empty_like(t)
    v = np.empty(t.size, bool)
    for i in range(t.size):
        state, o = ma.step(state, y[i], config[i], NumpyOps)
        f[i], v[i] = o[0], o[1] > 0.5
    sel = t >= 6.0
    assert np.all(v[sel])
    assert np.max(np.abs(f[sel] / s.f_true[sel] - 1)) < 0.02


@pytest.mark.parametrize("kind", ["harmonic", "chirp"])
def test_an_offset_biases_the_plain_kernels_and_not_the_offset_blind_ones(kind):
    """A 50 um constant on a 0.3 mm tone at 2.9 Hz (what the observer's y_hat carries from the
    start-up reading, scaled up): the plain kernels' estimate is off by more than 1 % in the
    median; the offset-blind kernels' (`derive.constant_blind`) within 0.05 %, with and
    without the offset."""
    t = np.arange(int(8 * FS)) / FS
    tone = 0.3e-3 * np.sin(2 * math.pi * 2.9 * t + 0.4)
    late = t > 3.0
    plain = WindowedEstimator(EstimatorConfig(kind=kind))
    blind = WindowedEstimator(EstimatorConfig(kind=kind, offset_blind=True))
    assert blind.cfg.order == 4 and plain.cfg.order == 3

    def median_error(est, y):
        tr = est.run_compiled(y)
        assert np.mean(tr.valid[late]) > 0.95
        return abs(np.median(tr.f_hat[late][tr.valid[late]]) / 2.9 - 1)
    assert median_error(plain, tone + 50e-6) > 0.01
    assert median_error(blind, tone + 50e-6) < 5e-4
    assert median_error(blind, tone) < 5e-4
    with pytest.raises(ModelFileError, match="offset_blind"):
        parse_rig(MODEL.read_text().replace("[estimator]", "[estimator]\noffset_blind = true\n"
                                            "kernel_order = 2", 1))
