"""Constants of the benchmark and its small pure helpers (unit tested): settling summaries, the
baseline tuning rule, settling at a given RMSE, noise breakdown, Cramer-Rao spans, operation
counts, targets."""

from __future__ import annotations

import math

import numpy as np

from ...config.estimator import EstimatorConfig
from ...estimators.windowed import WindowedEstimator, flop_count

FS = 1000.0
TOL = 0.02  # the +-2 % band of every settling / convergence measure
ARITHMETIC_OPS = ("add", "sub", "mul", "div", "neg", "sq", "twice", "inv", "sqrt", "fmin", "fmax",
                  "floor", "fabs")
BASELINE_KEYS = ("regalia", "hod", "idft", "zc")
BASELINE_LABELS = {"regalia": "Regalia lattice ANF", "hod": "Hsu-Ortega-Damm ANF",
                   "idft": "interpolated sliding DFT", "zc": "zero-crossing counter"}
ANF_KEYS = ("regalia", "hod")
BLOCK_KEYS = ("idft", "zc")  # the windowed classical ones
TUNING_FACTOR = 1.5  # baselines are tuned to settle within 1.5x our median settling time
BREAK_NEVER = 0.5  # a method "breaks down" at an SNR where more than 50 % of runs never settle
BREAK_RMSE = 0.02  # ... or its steady relative RMSE exceeds 2 %

FIG5 = dict(amplitude=1e-3, f=2.0, duration=3.0, steady_from=1.5)
FIG9_A, FIG9_F0, FIG9_F1, FIG9_T = 1.5e-3, 0.5, 10.0, 200.0


def _inf(x) -> np.ndarray:
    a = np.asarray(x, float)
    return np.where(np.isnan(a), np.inf, a)


def _fin(x: float) -> float:
    x = float(x)
    return x if math.isfinite(x) else math.nan


def settle_summary(times) -> dict:
    """Median, 95th percentile and share never settled of per-run settling times (NaN = never).

    A never-settled run counts as infinitely slow, so the median (p95) is NaN exactly when the
    quantile reaches a never-settled run (about half (5 %) of the runs or more never settled).
    """
    a = _inf(times)
    if a.size == 0:
        return {"median": math.nan, "p95": math.nan, "never": math.nan}
    return {"median": _quantile(a, 0.5), "p95": _quantile(a, 0.95),
            "never": float(np.mean(np.isinf(a)))}


def _quantile(a, q: float) -> float:
    """Linear-interpolation quantile (numpy's default) of values that may be +inf; NaN where it
    touches an infinite value."""
    a = np.sort(np.asarray(a, float).ravel())
    pos = q * (a.size - 1)
    lo, hi = int(math.floor(pos)), int(math.ceil(pos))
    w = pos - lo
    if w == 0.0 or lo == hi:
        return _fin(a[lo])
    return _fin(a[lo] + w * (a[hi] - a[lo])) if math.isfinite(a[hi]) else math.nan


def select_tuning(points: list[dict], ours_settle: float, factor: float = TUNING_FACTOR) -> int:
    """The tuning rule of the tables: among the grid points whose median settling time is within
    `factor` x ours, the one with the smallest steady RMSE; if none is that fast, the fastest
    point (ties: smaller RMSE). points: [{"settle": median s (NaN = never), "rmse": Hz}, ...].
    Returns the index into points."""
    if not points:
        raise ValueError("empty grid")
    s = _inf([p["settle"] for p in points])
    r = _inf([p["rmse"] for p in points])
    limit = factor * ours_settle * (1 + 1e-9)  # (boundary included, despite rounding)
    fast = np.flatnonzero(s <= limit) if math.isfinite(ours_settle) else \
        np.flatnonzero(np.isfinite(s))
    if fast.size:
        return int(fast[np.lexsort((s[fast], r[fast]))[0]])
    return int(np.lexsort((r, s))[0])


def settle_at_rmse(points: list[dict], rmse: float) -> float:
    """Median settling time a method needs to reach a steady RMSE <= `rmse`, from its trade-off
    grid: the fastest grid point with RMSE <= rmse, improved by log-linear interpolation along
    the lower-left (Pareto) front between the neighbouring points that bracket `rmse`.
    inf when no grid point (and no interpolation) reaches that RMSE."""
    pts = [(float(p["settle"]), float(p["rmse"])) for p in points
           if math.isfinite(p["settle"]) and math.isfinite(p["rmse"]) and p["rmse"] > 0]
    best = min((s for s, r in pts if r <= rmse), default=math.inf)
    # Pareto front: sorted by settling time, keep strictly decreasing RMSE
    front = []
    for s, r in sorted(pts):
        if not front or r < front[-1][1]:
            front.append((s, r))
    for (s0, r0), (s1, r1) in zip(front, front[1:]):
        if r1 <= rmse <= r0:
            w = (math.log(r0) - math.log(rmse)) / (math.log(r0) - math.log(r1))
            best = min(best, s0 + w * (s1 - s0))
    return best


def breakdown(snrs, rel_rmse, never, rmse_limit: float = BREAK_RMSE,
              never_limit: float = BREAK_NEVER) -> dict:
    """Where a method breaks down in a noise sweep.

    broken at an SNR: share never settled > never_limit or relative steady RMSE > rmse_limit.
    works_down_to: the lowest SNR from which on (upwards) no tested SNR is broken (NaN: broken
    at the highest SNR); broken_at: the highest broken SNR (NaN: never broken).
    """
    snrs = np.asarray(snrs, float)
    order = np.argsort(snrs)
    snrs = snrs[order]
    bad = (_inf(rel_rmse)[order] > rmse_limit) | (np.asarray(never, float)[order] > never_limit)
    if not bad.any():
        return {"works_down_to": float(snrs[0]), "broken_at": math.nan,
                "broken": [bool(b) for b in bad]}
    last_bad = int(np.flatnonzero(bad)[-1])
    works = float(snrs[last_bad + 1]) if last_bad + 1 < snrs.size else math.nan
    return {"works_down_to": works, "broken_at": float(snrs[last_bad]),
            "broken": [bool(b) for b in bad[np.argsort(order)]]}


def crb_span(key: str, params: dict, f: float) -> tuple[float, str]:
    """Data span (s) used for a method's Cramer-Rao bound at frequency f, and how it is chosen.

    ours: its planned window, window_periods / f; idft: its window; zc: its window, but at least
    the (min_crossings - 1) half periods it always uses; the ANFs have no window, so an
    exponential memory of time constant tau is taken as equivalent to a rectangular window of
    2 tau (equal noise bandwidth): Regalia tau = 1/((1 - forgetting) fs) (its RLS forgetting),
    HOD tau = 1/gamma (its normalised adaptation law is theta' ~ -gamma (theta - w) near lock).
    """
    if key.startswith("ours"):
        return params.get("window_periods", 1.2) / f, "window_periods / f"
    if key == "idft":
        return params["window"], "DFT window"
    if key == "zc":
        w = max(params["window"], (params.get("min_crossings", 3) - 1) / (2 * f))
        return w, "max(window, (min_crossings - 1) half periods)"
    if key == "regalia":
        return 2.0 / ((1.0 - params["forgetting"]) * FS), "2 tau, tau = 1/((1 - lambda) fs)"
    if key == "hod":
        return 2.0 / params["gamma"], "2 tau, tau = 1/gamma"
    raise ValueError(key)


def ours_ops(kind: str) -> dict:
    """flop_count of our estimator's step: {"arithmetic", "total", "by_kind"}."""
    c = flop_count(WindowedEstimator(EstimatorConfig(kind=kind)).step_function())
    arith = sum(v for k, v in c.items() if k in ARITHMETIC_OPS)
    return {"arithmetic": int(arith), "total": int(c["total"]),
            "by_kind": {k: int(v) for k, v in c.items() if k != "total"}}


def target(value: float, limit: float, note: str = "") -> dict:
    """{"value", "limit", "pass": value <= limit} (NaN fails, inf fails)."""
    v = float(value)
    return {"value": v, "limit": float(limit), "pass": bool(v <= limit), "note": note}
