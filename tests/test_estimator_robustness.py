"""The estimator after garbage (issue 12, item 5): a sample is implausible against the sensor's
range, valid implies f_min <= f_hat <= f_max, and after 3 s of garbage a clean tone is tracked
again (the right pipe chosen) within 1 s (harmonic) or 3 s (chirp)."""

import math

import numpy as np
import pytest

from pneugen.control.switching import SwitchingController
from pneugen.estimators.windowed import WindowedEstimator

FS = 1000.0
KINDS = ("nan", "inf", "denormal", "huge", "stuck", "rail", "jumps", "bits", "uniform", "spike")


def _garbage(kind: str, n: int, R: float, rng) -> np.ndarray:
    k = np.arange(n)
    return {
        "nan": np.full(n, np.nan),
        "inf": np.where(k % 2, np.inf, -np.inf),
        "denormal": 1e-310 * rng.choice([-1.0, 1.0], n),
        "huge": rng.choice([-1e30, 1e30, 1e5, 1.0, 0.5], n),
        "stuck": np.full(n, 0.0123),
        "rail": np.full(n, R),
        "jumps": np.where((k // 7) % 2, R, -R),
        "bits": rng.integers(0, 2**32, n, dtype=np.uint64).astype(np.uint32).view(np.float32)
                   .astype(float),
        "uniform": rng.uniform(-R, R, n),
        "spike": np.where(k == n // 2, 1.0, 0.0),
    }[kind]


def _recovery(rig, est_kind: str, kind: str, f: float, seed: int = 1) -> tuple[float, int]:
    """(seconds after the garbage until the estimate stays valid, within 10 % of f and on the
    pipe the rule picks, samples reported valid outside [f_min, f_max])."""
    rng = np.random.default_rng(seed)
    r = rig.with_estimator(kind=est_kind)
    est = WindowedEstimator(r.estimator)
    n0, ng, n1 = int(5 * FS), int(3 * FS), int(8 * FS)
    t = np.arange(n0 + ng + n1) / FS
    y = 3e-3 * np.sin(2 * math.pi * f * t) + rng.normal(0, math.sqrt(5e-9), len(t))
    with np.errstate(invalid="ignore"):
        y[n0:n0 + ng] = _garbage(kind, ng, rig.file.sensors.lvdt_range, rng)
    tr = est.run_compiled(y)
    rule = SwitchingController(rig, sample_rate=FS)
    want = rule.best_pipe(f)
    pipe = np.array([rule.best_pipe(v) if ok else -1 for v, ok in zip(tr.f_hat, tr.valid)])
    ok = tr.valid & (pipe == want) & (np.abs(tr.f_hat - f) < 0.1 * f)
    bad = np.flatnonzero(~ok[n0 + ng:])
    out_of_band = tr.valid & ((tr.f_hat < r.estimator.f_min) | (tr.f_hat > r.estimator.f_max))
    return (bad[-1] + 1) / FS if len(bad) else 0.0, int(out_of_band.sum())


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("est_kind, limit", [("harmonic", 1.0), ("chirp", 3.0)])
def test_a_clean_tone_is_tracked_again_after_garbage(rig, est_kind, limit, kind):
    for f in (1.5, 4.5):  # one on each side of f_tr
        t_rec, oob = _recovery(rig, est_kind, kind, f)
        assert oob == 0
        assert t_rec <= limit, (est_kind, kind, f, t_rec)


def test_sample_limit_is_the_lvdt_range_unless_given(rig):
    assert rig.estimator.sample_limit == rig.file.sensors.lvdt_range
    assert rig.with_estimator(sample_limit=0.2).estimator.sample_limit == 0.2


def test_a_large_sample_is_a_fault_not_a_signal(rig):
    """One sample at 2x the LVDT range: a fault (the estimate is held, not corrupted), and the
    estimate is valid again after the holdoff, not after the noise estimate decays."""
    est = WindowedEstimator(rig.estimator)
    t = np.arange(int(12 * FS)) / FS
    y = 3e-3 * np.sin(2 * math.pi * 2.0 * t)
    y[6000] = 2 * rig.file.sensors.lvdt_range
    tr = est.run_compiled(y)
    assert not tr.valid[6000]
    back = 6000 + int(np.argmax(tr.valid[6000:]))
    assert (back - 6000) / FS < 0.6
    assert abs(tr.f_hat[back] - 2.0) < 0.05
