"""Small helpers of the identification modules: exact sympy floats, finiteness checks, array
arguments and error statistics (kg and %)."""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from ..errors import PneugenError


def exact_float(x: float) -> sp.Float:
    """A sympy Float that converts back to exactly the same double."""
    return sp.Float(float(x), precision=53)


def is_finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def as_array(x, what: str) -> np.ndarray:
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise PneugenError(f"{what}: not a number or array of numbers: {x!r}") from None


def error_stats(err: np.ndarray, ref: np.ndarray | None = None) -> dict:
    err = np.asarray(err, float)
    out = {"n": int(err.size), "mean": float(np.mean(err)), "std": float(np.std(err, ddof=1))
           if err.size > 1 else 0.0, "rms": float(np.sqrt(np.mean(err**2))),
           "max_abs": float(np.max(np.abs(err)))}
    if ref is not None:
        rel = 100 * err / np.asarray(ref, float)
        out.update(mean_pct=float(np.mean(rel)), std_pct=float(np.std(rel, ddof=1))
                   if err.size > 1 else 0.0, max_abs_pct=float(np.max(np.abs(rel))))
    return out
