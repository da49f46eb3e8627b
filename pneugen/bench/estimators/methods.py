"""The compared methods (ours, the paper's growing estimators, the baselines) as runners on a
batch of records, the signal sets, and the per-case metrics over runs."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ... import signals
from ...estimators import growing
from ...estimators.baselines import BASELINES
from ...config.estimator import EstimatorConfig
from ...estimators.windowed import WindowedEstimator
from .. import metrics
from .helpers import BASELINE_LABELS, FIG9_A, FIG9_F0, FIG9_F1, FIG9_T, FS, TOL, settle_summary


@dataclass
class Method:
    key: str
    label: str
    runner: Callable  # Y (runs, n) -> (f_hat, valid) arrays (runs, n)
    params: dict = field(default_factory=dict)
    ops: dict | None = None  # {"arithmetic", "total"}


def _ours(kind: str = "harmonic", **kw) -> Method:
    cfg = EstimatorConfig(kind=kind, **kw)
    est = WindowedEstimator(cfg)

    def runner(Y):
        tr = est.run(Y, FS)
        return tr.f_hat, tr.valid

    key = "ours" if kind == "harmonic" else "ours-chirp"
    return Method(key, f"ours ({kind})", runner, {"window_periods": cfg.window_periods, **kw})


def _baseline(key: str, params: dict) -> Method:
    est = BASELINES[key](**params)
    ops = est.ops_per_sample(FS)

    def runner(Y):
        tr = est.run(Y, FS)
        return tr.f_hat, tr.valid

    return Method(key, BASELINE_LABELS[key], runner, {**est.params(), **params},
                  {"arithmetic": ops, "total": ops})


def _paper_harmonic() -> Method:
    def runner(Y):
        tr = growing.run_harmonic(Y, FS)
        return tr.f_hat, tr.valid

    return Method("paper", "paper (growing, Eqs. 12-13)", runner)


def _paper_chirp(batch: int = 4) -> Method:
    def runner(Y):
        F = np.empty_like(Y)
        V = np.empty(Y.shape, bool)
        for i in range(0, Y.shape[0], batch):
            tr = growing.run_chirp(Y[i:i + batch], FS)
            F[i:i + batch], V[i:i + batch] = tr.f_hat, tr.valid
        return F, V

    return Method("paper-chirp", "paper (growing chirp, Eqs. 17-19)", runner)


def _band(F, V, q=(0.05, 0.95)):
    """Per-sample quantiles over runs of the valid estimates (NaN where none is valid)."""
    with np.errstate(all="ignore"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanquantile(np.where(V, F, np.nan), q, axis=0)


# ================================================================================ signal sets
def _phases(rng, runs):
    return rng.uniform(0.0, 2 * math.pi, runs)


def _batch(make, variance, rng, runs):
    """(t, Y (runs, n), f_true, first signal) from make(phase), noise of `variance`."""
    ph = _phases(rng, runs)
    sigs = [make(p) for p in ph]
    Y = np.stack([s.with_noise(variance, rng).y for s in sigs])
    return sigs[0].t, Y, sigs[0].f_true, sigs[0]


def fig9_signal(duration: float, phase: float = 0.0) -> signals.Signal:
    """The Fig. 9 chirp (1.5 mm, 0.5 -> 10 Hz in 200 s), its first `duration` seconds."""
    f_end = FIG9_F0 + (FIG9_F1 - FIG9_F0) * duration / FIG9_T
    return signals.chirp(FIG9_A, FIG9_F0, f_end, duration, FS, phase)


# ============================================================================ per-case metrics
def _settle_runs(t, F, V, f_true, t_start=0.0, t_end=None):
    return np.array([metrics.settling_time(t, F[r], f_true, TOL, t_start=t_start, t_end=t_end,
                                           valid=V[r]) for r in range(F.shape[0])])


def _steady(t, F, f_true, t_from, t_to=None):
    st = [metrics.steady_stats(t, F[r], f_true, t_from, t_to) for r in range(F.shape[0])]
    bias = float(np.mean([s["bias"] for s in st]))
    rmse = float(math.sqrt(np.mean([s["rmse"] ** 2 for s in st])))
    runs = [s["rmse"] for s in st]
    return {"bias": bias, "std": math.sqrt(max(rmse**2 - bias**2, 0.0)), "rmse": rmse,
            "max_rel": float(np.max([s["max_rel"] for s in st])),
            "run_rmse_median": float(np.median(runs)), "run_rmse_max": float(np.max(runs))}


def _harmonic_case(t, F, V, f, steady_from):
    settle = _settle_runs(t, F, V, np.full_like(t, f))
    out = {**settle_summary(settle), **_steady(t, F, np.full_like(t, f), steady_from)}
    out["rel_rmse"] = out["rmse"] / f
    return out, settle
