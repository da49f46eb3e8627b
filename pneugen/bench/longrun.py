"""`pneugen bench longrun`: hours of signal through the generated C, float against double.

Every period (an hour by default) of the signal, at the model's sample rate, is:
- a NaN burst (5 samples) at its start: the estimator stops every window and restarts them as at
  power-on, in both builds;
- the probe (350 s, identical every period, noise included): tones at 0.7, 2, 3.3, 6 and 9 Hz
  (30 s each, 3 mm) and a Fig. 9 chirp (0.5 -> 10 Hz in 200 s, 1.5 mm);
- then a phase-continuous mix of the paper's cases: Fig. 5 tones (random 0.5-10 Hz, 1-5 mm,
  5-60 s), Fig. 8 tone pairs around f_tr (10 s each) and Fig. 9 chirps, with a dead (constant)
  sensor for 1 s in the middle of the period;
with white measurement noise at 30 dB SNR. Both SIL libraries (float, the firmware's precision,
and double, the reference) run it in chunks, keeping their state.

Scored per period:
- non-finite outputs (must be 0) and the largest |f_hat| (no overflow);
- drift: the float build's probe output against the first period's probe output (same input,
  same restart: any growth of the error over time would show here) and the probe's float/double
  p99 relative difference;
- accuracy: float and double against the truth on steady tones (2 s after a change of
  frequency or a fault), median and p95 relative error: what float32 costs;
- over the whole mix, float/double median/p99/max where both are valid and the signal steady,
  and the fraction of samples whose validity differs (after a few hours the two builds' window
  schedules differ by a sample here and there, so they average different noise: this part is of
  the order of the estimator's own noise, not of the arithmetic).
Passes with no non-finite output, no overflow, the probe's truth error (p95) in every period within
DRIFT_MAX of the first period's, the probe's float/double p99 <= FLOAT_DOUBLE_P99, and float's
truth error within 5 % of double's. (The float/double difference is bimodal: about 1e-4 while the
two builds restart their windows on the same samples, about 2e-3 once a rounding difference has
moved a restart by a sample, until the next fault realigns them.)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..codegen.build import sil_library
from ..codegen.sil import CController, signal_rig
from ..model.formulas import formulas
from ..model.rigfile import Rig
from ..util import write_json, write_text

CHUNK_SECONDS = 600.0
SNR_DB = 30.0
SETTLE = 2.0
NAN_SAMPLES = 5
DEAD_SECONDS = 1.0
DRIFT_MAX = 1.25          # probe's truth error p95, any period over the first
FLOAT_DOUBLE_P99 = 5e-3   # probe's float/double p99: arithmetic (~1e-4) + window schedule shifts


@dataclass
class Segment:
    t0: float
    t1: float
    f0: float
    f1: float       # linear sweep f0 -> f1 (f1 == f0: a tone)
    amplitude: float
    probe: bool = False


PROBE = [(0.7, 0.7, 30.0, 3e-3), (2.0, 2.0, 30.0, 3e-3), (3.3, 3.3, 30.0, 3e-3),
         (6.0, 6.0, 30.0, 3e-3), (9.0, 9.0, 30.0, 3e-3), (0.5, 10.0, 200.0, 1.5e-3)]
PROBE_SECONDS = sum(p[2] for p in PROBE)


def schedule(hours: float, f_tr: float, seed: int, period: float = 3600.0) -> list[Segment]:
    """The signal's segments, covering [0, hours * 3600] s: per period the probe, then the mix."""
    if period <= PROBE_SECONDS + 10 * DEAD_SECONDS:
        raise ValueError(f"period = {period} s: must exceed the probe ({PROBE_SECONDS:g} s)")
    rng = np.random.default_rng(seed)
    T = hours * 3600.0
    segs: list[Segment] = []
    p0 = 0.0
    while p0 < T:
        t = p0
        for f0, f1, d, a in PROBE:
            segs.append(Segment(t, t + d, f0, f1, a, probe=True))
            t += d
        end = p0 + period
        while t < end:
            k = int(rng.integers(3))
            if k == 0:
                d = float(rng.uniform(5, 60))
                f = float(np.exp(rng.uniform(np.log(0.5), np.log(10.0))))
                new = [(f, f, d, float(rng.uniform(1e-3, 5e-3)))]
            elif k == 1:
                new = [(0.75 * f_tr, 0.75 * f_tr, 10.0, 3e-3), (1.25 * f_tr, 1.25 * f_tr, 10.0, 3e-3)]
            else:
                new = [(0.5, 10.0, 200.0, 1.5e-3)]
            for f0, f1, d, a in new:
                if t >= end:
                    break
                d_cut = min(d, end - t)
                f1_cut = f0 + (f1 - f0) * d_cut / d
                segs.append(Segment(t, t + d_cut, f0, f1_cut, a))
                t += d_cut
        p0 = end
    return segs


def probe_noise(fs: float, seed: int) -> np.ndarray:
    """The probe's unit noise, the same every period."""
    return np.random.default_rng(seed + 7).standard_normal(int(round(PROBE_SECONDS * fs)))


def chunk(segs: list[Segment], k0: int, n: int, fs: float, phase0: float, rng,
          period: float = 3600.0, pnoise: np.ndarray | None = None):
    """Samples k0..k0+n-1: (y, f_true, steady, tone, probe index (-1 outside), phase at the end).
    steady: SETTLE s after the segment's start; tone: steady on a tone. The probe restarts its
    phase at 0 every period, so its samples are the same every period."""
    t = (k0 + np.arange(n)) / fs
    f = np.empty(n)
    A = np.empty(n)
    steady = np.zeros(n, bool)
    tone = np.zeros(n, bool)
    in_probe = np.zeros(n, bool)
    starts = np.array([s.t0 for s in segs])
    idx = np.searchsorted(starts, t, side="right") - 1
    for j in np.unique(idx):
        s = segs[j]
        m = idx == j
        f[m] = s.f0 + (s.f1 - s.f0) * (t[m] - s.t0) / (s.t1 - s.t0)
        A[m] = s.amplitude
        steady[m] = t[m] >= s.t0 + SETTLE
        in_probe[m] = s.probe
        if s.f0 == s.f1:
            tone[m] = steady[m]
    kp = int(round(period * fs))
    pidx = np.where(in_probe, (k0 + np.arange(n)) % kp, -1)
    # the phase accumulates over the mix, and restarts at 0 with every probe
    ph = phase0 + np.cumsum(2 * np.pi * f / fs)
    for r in np.flatnonzero(pidx == 0):
        ph[r:] -= ph[r]
    sigma = A / math.sqrt(2) / 10 ** (SNR_DB / 20)
    z = rng.standard_normal(n)
    if pnoise is not None:
        z[in_probe] = pnoise[pidx[in_probe]]
    y = A * np.sin(ph) + sigma * z
    return y, f, steady, tone, pidx, float(ph[-1] % (2 * np.pi))


def inject_faults(y: np.ndarray, k0: int, fs: float, period: float = 3600.0) -> np.ndarray:
    """Every period: NaN_SAMPLES NaN at its start, and DEAD_SECONDS of a dead sensor (held value)
    in its middle. Returns the mask of the samples from a fault to SETTLE s after it."""
    kp = int(round(period * fs))
    n = len(y)
    disturbed = np.zeros(n, bool)
    first = (k0 // kp) * kp
    for base in (first - kp, first, first + kp):
        for a, b in ((base, base + NAN_SAMPLES), (base + kp // 2, base + kp // 2 + int(DEAD_SECONDS * fs))):
            ja, jb = a - k0, b - k0
            if jb + int(SETTLE * fs) > 0 and ja < n:
                disturbed[max(ja, 0):min(jb + int(SETTLE * fs), n)] = True
        ja = base - k0
        if ja < n and ja + NAN_SAMPLES > 0:
            y[max(ja, 0):min(ja + NAN_SAMPLES, n)] = np.nan
        ja = base + kp // 2 - k0
        jb = ja + int(DEAD_SECONDS * fs)
        if ja < n and jb > 0:
            hold = y[ja - 1] if ja >= 1 and np.isfinite(y[ja - 1]) else 0.0
            y[max(ja, 0):min(jb, n)] = hold
    return disturbed


def _q(a, p):
    return float(np.percentile(a, p)) if len(a) else math.nan


def run(rig: Rig, hours: float = 24.0, seed: int = 2026, out: Path | None = None,
        gen_dir: Path | None = None, progress=None, period: float = 3600.0) -> dict:
    fs = rig.estimator.sample_rate
    rig = signal_rig(rig)  # the estimator on the signal (the board front end needs a pressure)
    lib = sil_library(rig, "float", gen_dir) if gen_dir is not None else None
    cf = CController(rig, "float", lib=lib)
    cd = CController(rig, "double")
    segs = schedule(hours, formulas(rig).f_tr, seed, period)
    pnoise = probe_noise(fs, seed)
    rng = np.random.default_rng(seed + 1)
    n_total = int(round(hours * 3600 * fs))
    n_chunk = int(CHUNK_SECONDS * fs)
    kp = int(round(period * fs))
    rows: list[dict] = []
    probe_first = None
    acc: dict | None = None
    phase = 0.0
    t0 = time.perf_counter()
    c_seconds = 0.0
    first = True
    for k0 in range(0, n_total, n_chunk):
        n = min(n_chunk, n_total - k0, kp - k0 % kp)  # never across a period's end
        y, f_true, steady, tone, pidx, phase = chunk(segs, k0, n, fs, phase, rng, period, pnoise)
        disturbed = inject_faults(y, k0, fs, period)
        steady &= ~disturbed
        tone &= ~disturbed
        rf = cf.run(y, reset=first, init=first)
        rd = cd.run(y, reset=first, init=first)
        first = False
        c_seconds += rf.seconds + rd.seconds
        if acc is None:
            acc = _period_accumulator(len(pnoise))
        _accumulate(acc, rf, rd, f_true, steady, tone, pidx)
        if (k0 + n) % kp == 0 or k0 + n >= n_total:
            if probe_first is None:
                probe_first = acc["probe_f"].copy()
            rows.append(_period_row(len(rows) + 1, acc, probe_first))
            if progress:
                progress(rows[-1])
            acc = None
    res = {"model": rig.source, "estimator": rig.estimator.kind, "hours": hours, "period": period,
           "samples": n_total, "sample_rate": fs, "seed": seed,
           "wall_seconds": time.perf_counter() - t0, "c_seconds": c_seconds,
           "ns_per_step_float_and_double": c_seconds / n_total * 1e9,
           **_over_periods(rows)}
    res["pass"] = _passes(res)
    if out is not None:
        _write(out, res)
    return res


# keys of the per-sample error samples each period collects (float32 arrays)
_SAMPLES = ("rel", "err", "err_d", "p_rel", "p_err")


def _period_accumulator(n_probe: int) -> dict:
    """What one period collects, chunk by chunk (empty)."""
    acc: dict = {k: [] for k in _SAMPLES}
    acc.update(nonfinite=0, fmax=0.0, vdiff=0, n=0, valid=0, probe_f=np.full(n_probe, np.nan))
    return acc


def _accumulate(acc: dict, rf, rd, f_true, steady, tone, pidx) -> None:
    """Add one chunk of the float (rf) and double (rd) outputs to the period's accumulator."""
    both = rf.valid & rd.valid & steady
    rel = np.abs(rf.f_hat - rd.f_hat) / np.abs(np.where(rd.f_hat == 0, 1, rd.f_hat))
    acc["rel"].append(rel[both & (pidx < 0)].astype(np.float32))
    acc["p_rel"].append(rel[both & (pidx >= 0)].astype(np.float32))
    m, md = tone & rf.valid, tone & rd.valid
    mp = m & (pidx >= 0)
    acc["p_err"].append((np.abs(rf.f_hat[mp] - f_true[mp]) / f_true[mp]).astype(np.float32))
    acc["err"].append((np.abs(rf.f_hat[m] - f_true[m]) / f_true[m]).astype(np.float32))
    acc["err_d"].append((np.abs(rd.f_hat[md] - f_true[md]) / f_true[md]).astype(np.float32))
    p = pidx >= 0
    acc["probe_f"][pidx[p]] = np.where(rf.valid[p] & steady[p], rf.f_hat[p], np.nan)
    acc["nonfinite"] += int(np.sum(~np.isfinite(rf.f_hat)) + np.sum(~np.isfinite(rf.quality))
                            + np.sum(~np.isfinite(rd.f_hat)))
    fin = rf.f_hat[np.isfinite(rf.f_hat)]
    acc["fmax"] = max(acc["fmax"], float(np.max(np.abs(fin), initial=0.0)))
    acc["vdiff"] += int(np.sum(rf.valid != rd.valid))
    acc["valid"] += int(np.sum(rf.valid))
    acc["n"] += len(steady)


def _period_row(period: int, acc: dict, probe_first: np.ndarray) -> dict:
    """The scores of one finished period (its probe against the first period's probe)."""
    cat = {k: np.concatenate(acc[k]) for k in _SAMPLES}
    pf = acc["probe_f"]
    ok = np.isfinite(pf) & np.isfinite(probe_first)
    drift = np.abs(pf[ok] - probe_first[ok]) / probe_first[ok]
    return {
        "period": period, "samples": acc["n"], "nonfinite": acc["nonfinite"],
        "f_hat_abs_max": acc["fmax"], "valid_fraction": acc["valid"] / acc["n"],
        "probe_float_double_rel_p99": _q(cat["p_rel"], 99),
        "probe_truth_rel_err_p95": _q(cat["p_err"], 95),
        "probe_vs_first_rel_max": float(drift.max()) if drift.size else math.nan,
        "probe_vs_first_rel_p99": _q(drift, 99),
        "float_double_rel_median": _q(cat["rel"], 50),
        "float_double_rel_p99": _q(cat["rel"], 99),
        "float_double_rel_max": float(cat["rel"].max()) if cat["rel"].size else math.nan,
        "validity_differs_fraction": acc["vdiff"] / acc["n"],
        "truth_rel_err_median": _q(cat["err"], 50), "truth_rel_err_p95": _q(cat["err"], 95),
        "double_truth_rel_err_median": _q(cat["err_d"], 50),
        "double_truth_rel_err_p95": _q(cat["err_d"], 95)}


def _over_periods(rows: list[dict]) -> dict:
    """The worst of every period's scores, and the periods themselves."""
    r1 = rows[0]
    return {
        "faults_injected": 2 * len(rows),
        "nonfinite": sum(r["nonfinite"] for r in rows),
        "f_hat_abs_max": max(r["f_hat_abs_max"] for r in rows),
        "probe_float_double_p99_max": max(r["probe_float_double_rel_p99"] for r in rows),
        "probe_truth_p95_ratio": max(r["probe_truth_rel_err_p95"] / r1["probe_truth_rel_err_p95"]
                                     for r in rows),
        "probe_vs_first_rel_p99": max(r["probe_vs_first_rel_p99"] for r in rows),
        "float_double_rel_p99_max": max(r["float_double_rel_p99"] for r in rows),
        "float_over_double_truth_p95": max(r["truth_rel_err_p95"] / r["double_truth_rel_err_p95"]
                                           for r in rows),
        "periods": rows,
    }


def _passes(res: dict) -> bool:
    """The pass rule of the module docstring."""
    return bool(res["nonfinite"] == 0 and res["f_hat_abs_max"] < 1e3
                and res["probe_truth_p95_ratio"] <= DRIFT_MAX
                and res["probe_float_double_p99_max"] <= FLOAT_DOUBLE_P99
                and res["float_over_double_truth_p95"] <= 1.05)


def _write(out: Path, res: dict) -> None:
    write_json(out / "longrun.json", res, indent=1)
    write_text(out / "longrun.md", "# Long run of the generated C\n\n```\n" + format_result(res)
               + "\n```\n")

def format_result(res: dict) -> str:
    lines = [f"long run: {res['hours']:g} h at {res['sample_rate']:g} Hz = {res['samples']:.4g} "
             f"samples ({res['estimator']} estimator), float and double SIL builds; "
             f"{res['wall_seconds']:.0f} s wall, {res['c_seconds']:.0f} s in C",
             f"per period of {res['period']:g} s: probe (same input every period): float/double "
             f"p99, float vs the first period's probe (p99, steady part), float's truth error p95 on the "
             f"probe's tones; mix: float/double p99; steady tones: "
             f"truth error p95 float / double",
             f"{'per':>4s} {'valid':>6s} {'probe f/d':>9s} {'vs first':>9s} {'probe err':>9s} {'mix f/d':>9s} "
             f"{'v differs':>9s} {'float p95':>9s} {'dbl p95':>9s} {'nonfinite':>9s}"]
    for r in res["periods"]:
        lines.append(f"{r['period']:4d} {r['valid_fraction']:6.3f} "
                     f"{r['probe_float_double_rel_p99']:9.2e} {r['probe_vs_first_rel_p99']:9.2e} "
                     f"{r['probe_truth_rel_err_p95']:9.2e} "
                     f"{r['float_double_rel_p99']:9.2e} {r['validity_differs_fraction']:9.2e} "
                     f"{r['truth_rel_err_p95']:9.2e} {r['double_truth_rel_err_p95']:9.2e} "
                     f"{r['nonfinite']:9d}")
    lines.append(f"non-finite outputs: {res['nonfinite']} ({res['faults_injected']} faults injected); "
                 f"largest |f_hat| {res['f_hat_abs_max']:.3g} Hz; probe float/double p99 at most "
                 f"{res['probe_float_double_p99_max']:.1e}; probe truth error at most "
                 f"{res['probe_truth_p95_ratio']:.2f}x the first period's; probe output "
                 f"within {res['probe_vs_first_rel_p99']:.1e} (p99) of the first period's; float's p95 "
                 f"truth error at most {res['float_over_double_truth_p95']:.3f}x double's")
    lines.append(f"{'PASS' if res['pass'] else 'FAIL'}  no NaN/inf, no overflow, no drift (probe "
                 f"truth error within {DRIFT_MAX}x of the first period's), probe float/double p99 "
                 f"<= {FLOAT_DOUBLE_P99:g}, float as accurate as double (5 %)")
    return "\n".join(lines)
