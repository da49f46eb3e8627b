"""Reading and writing signal CSV files (columns t, y in s and m), with strict validation.

A signal file has a header row naming its columns; `t` and `y` must be present (others are
ignored), every value numeric and finite, t strictly increasing and uniformly spaced. Problems
are `SignalError`s naming the file, the line and the rule.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from .errors import SignalError
from .util import atomic_write, read_input

UNIFORM_TOLERANCE = 1e-3  # a time step may differ from the median step by this fraction
MAX_SIGNAL_BYTES = 256 * 2**20  # a signal file larger than this is refused unread


def read_header(path: str | Path) -> list[str] | None:
    """The column names of a CSV's first non-blank row (None if there is none or the file is
    not readable text: `read_signal` then says what is wrong)."""
    p = Path(path)
    raw = read_input(p, MAX_SIGNAL_BYTES, "signal file", SignalError)
    try:
        for r in csv.reader(io.StringIO(raw.decode("utf-8"), newline="")):
            if r and any(c.strip() for c in r):
                return [c.strip() for c in r]
    except (csv.Error, UnicodeDecodeError):
        pass
    return None


def read_signal(path: str | Path, min_samples: int = 2) -> tuple[np.ndarray, np.ndarray, float]:
    """(t, y, fs) from a CSV with columns t (s) and y (m)."""
    p = Path(path)
    raw = read_input(p, MAX_SIGNAL_BYTES, "signal file", SignalError)
    try:
        rows = list(csv.reader(io.StringIO(raw.decode("utf-8"), newline="")))
    except (csv.Error, UnicodeDecodeError) as e:
        raise SignalError(f"{p}: not a readable CSV file ({e})") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise SignalError(f"{p}: empty file (expected a header with columns t,y)")
    header = [c.strip() for c in rows[0]]
    repeated = sorted({c for c in header if header.count(c) > 1})
    if repeated:
        raise SignalError(f"{p}: column {', '.join(repeated)} appears more than once in the header "
                          f"({','.join(header)})")
    missing = [c for c in ("t", "y") if c not in header]
    if missing:
        raise SignalError(f"{p}: missing column {', '.join(missing)} (header is {','.join(header)}; "
                          f"expected columns t,y)")
    it, iy = header.index("t"), header.index("y")
    t = np.empty(len(rows) - 1)
    y = np.empty(len(rows) - 1)
    for k, r in enumerate(rows[1:]):
        line = k + 2
        if len(r) <= max(it, iy):
            raise SignalError(f"{p}: line {line}: {len(r)} values, expected {len(header)}")
        for arr, col, name in ((t, it, "t"), (y, iy, "y")):
            try:
                v = float(r[col])
            except ValueError:
                raise SignalError(f"{p}: line {line}: {name} = {r[col].strip()!r} is not a number") from None
            if not math.isfinite(v):
                raise SignalError(f"{p}: line {line}: {name} = {r[col].strip()}: must be finite "
                                  f"(NaN/inf samples are not accepted in a file)")
            arr[k] = v
    n = len(t)
    if n < max(min_samples, 2):
        raise SignalError(f"{p}: {n} samples, fewer than one estimator window ({min_samples})")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise SignalError(f"{p}: line {k + 3}: t = {t[k + 1]:g} s after t = {t[k]:g} s: time must "
                          f"increase strictly")
    step = float(np.median(dt))
    dev = np.abs(dt - step) > UNIFORM_TOLERANCE * step
    if np.any(dev):
        k = int(np.argmax(dev))
        raise SignalError(f"{p}: line {k + 3}: time step {dt[k]:.6g} s differs from the median "
                          f"step {step:.6g} s: the signal must be uniformly sampled (gap or jitter)")
    return t, y, 1.0 / step


def write_columns(path: str | Path, header: list[str], columns: list[np.ndarray]) -> Path:
    def write(fh):
        w = csv.writer(fh)
        w.writerow(header)
        for row in zip(*columns):
            w.writerow([f"{v:.10g}" for v in row])

    return atomic_write(Path(path), write, text=True)
