"""Accuracy metrics for frequency estimates (used by the estimator benchmark and the tests).

Definitions (stated once, used everywhere):
- settled at t_s: |f_hat/f_true - 1| <= tol at every sample of [t_s, t_s + hold], hold = 2 periods
  of the true frequency at t_s, and the estimate is valid there; settling time = t_s - t_start
  for the first such t_s (NaN: never settled).
- steady bias / std / RMSE: of f_hat - f_true over a steady interval.
- wrong-side time: time during which f_hat and f_true lie on different sides of f_tr.
- converged (chirp): the time after which the relative error stays within tol until the end.
"""

from __future__ import annotations

import math

import numpy as np


def crb_frequency_std(amplitude: float, noise_variance: float, n: int, fs: float) -> float:
    """Cramer-Rao bound of the frequency std (Hz) for a tone in white noise, N samples at fs.

    var f >= 12 fs^2 / ((2 pi)^2 eta N (N^2 - 1)),  eta = A^2 / (2 sigma^2).
    """
    eta = amplitude**2 / (2 * noise_variance)
    return math.sqrt(12 * fs**2 / ((2 * math.pi) ** 2 * eta * n * (n**2 - 1)))


def _ok(f_hat, f_true, tol, valid):
    ok = np.abs(f_hat / f_true - 1.0) <= tol
    return ok if valid is None else ok & valid


def settling_time(t, f_hat, f_true, tol=0.02, hold_periods=2.0, t_start=0.0, t_end=None,
                  valid=None) -> float:
    """First time (from t_start) after which the estimate stays within tol for hold_periods."""
    t = np.asarray(t)
    sel = (t >= t_start) & (t < (t_end if t_end is not None else np.inf))
    idx = np.flatnonzero(sel)
    if idx.size == 0:
        return math.nan
    ok = _ok(np.asarray(f_hat)[idx], np.asarray(f_true)[idx], tol,
             None if valid is None else np.asarray(valid)[idx])
    fs = 1.0 / (t[1] - t[0])
    hold = np.maximum(1, np.round(hold_periods / np.asarray(f_true)[idx] * fs).astype(int))
    # run[i]: number of consecutive ok samples starting at i
    n = idx.size
    pos = np.arange(n)
    nxt = np.minimum.accumulate(np.where(~ok, pos, n)[::-1])[::-1]
    run = nxt - pos
    # settled where the run covers the hold time, or (near the end) reaches the end
    good = np.flatnonzero((run >= hold) | ((run == n - pos) & ok))
    if good.size == 0:
        return math.nan
    return float(t[idx[int(good[0])]] - t_start)


def converged_time(t, f_hat, f_true, tol=0.02, valid=None) -> float:
    """Time after which the relative error stays within tol until the end (NaN: never)."""
    ok = _ok(np.asarray(f_hat), np.asarray(f_true), tol, valid)
    if not ok[-1]:
        return math.nan
    bad = np.flatnonzero(~ok)
    return float(t[0] if bad.size == 0 else t[bad[-1] + 1])


def steady_stats(t, f_hat, f_true, t_from, t_to=None) -> dict:
    sel = (t >= t_from) & (t < (t_to if t_to is not None else np.inf))
    e = np.asarray(f_hat)[sel] - np.asarray(f_true)[sel]
    return {"bias": float(e.mean()), "std": float(e.std()), "rmse": float(np.sqrt(np.mean(e**2))),
            "max_rel": float(np.max(np.abs(e / np.asarray(f_true)[sel])))}


def wrong_side_time(t, f_hat, f_true, f_tr, t_from=0.0, t_to=None) -> float:
    sel = (t >= t_from) & (t < (t_to if t_to is not None else np.inf))
    wrong = np.sign(np.asarray(f_hat)[sel] - f_tr) != np.sign(np.asarray(f_true)[sel] - f_tr)
    return float(np.count_nonzero(wrong) * (t[1] - t[0]))


def variance_for_snr(amplitude: float, snr: float) -> float:
    return amplitude**2 / (2 * 10 ** (snr / 10))
