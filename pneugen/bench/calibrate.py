"""Calibration benchmark: synthetic recordings from a rig whose parameters the fit does not know,
fitted on one (60 s at 1 kHz with valve switches) and replayed on another (other excitation,
other switch times), both with the sensors' offsets (`SENSOR_OFFSETS`); the laminar model's
replay for comparison. Prints the numbers, writes the
recordings, the fitted model file and a JSON report.

    python -m pneugen.bench.calibrate [--out DIR] [--inertance]

--inertance: the narrow line inertive ([[pipe]] inertance = true) in the truth and in the fitted
model (the fit's ROS2 intervals, `calibration.fit.ros2_step`); the recordings then come from the
plant at INERTIVE_SUBSTEPS SDIRK3 steps per sample (at one, its own error on the stiff column
reads as a lower narrow valve_C to the fit).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ..calibration.fit import calibrate, current_value, fitted_model_text
from ..calibration.recording import Recording, read_recording, synthesize, write_recording
from ..calibration.replay import replay
from ..model.rigfile import DEFAULT_MODEL, load_rig, parse_rig
from ..util import dumps, write_text

PHYSICAL = DEFAULT_MODEL.parent / "nieto2011_physical.toml"
# the rig's sensors (both recordings, one LVDT and one gauge): the LVDT reads 0.4 mm at the
# static position, the gauge 1.5 kPa high (its [sensors] pressure_accuracy is 1.5 kPa)
SENSOR_OFFSETS = (4e-4, 1500.0)  # m, Pa
INERTIVE_SUBSTEPS = 4  # SDIRK3 steps per sample of an inertive truth's recordings
# the "rig" the recordings come from: every fitted parameter off the model file's value
TRUTH = {"narrow.valve_C": 3.25e-9, "wide.valve_C": 4.5e-8, "narrow.length": 0.625,
         "wide.length": 0.444, "damping": 120.0}


def excitation(seed: int, T: float = 60.0, fs: float = 1000.0, n_switch: int = 10):
    """A sum of six random tones (1-5 Hz, ~1 mm in all, 1 s fade-in) and random switches."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(T * fs) + 1) / fs
    fr, ph = rng.uniform(1.0, 5.0, 6), rng.uniform(0, 2 * np.pi, 6)
    amp = 1.0e-3 / np.sqrt(6) * rng.uniform(0.5, 1.5, 6)
    ramp = np.clip(t, 0, 1) ** 2 * (3 - 2 * np.clip(t, 0, 1))
    y = ramp * sum(a * np.sin(2 * np.pi * f * t + p) for a, f, p in zip(amp, fr, ph))
    mask = np.ones(len(t), int)
    for k, s in enumerate(np.sort(rng.uniform(2, T - 1, n_switch))):
        mask[t >= s] = 2 if k % 2 == 0 else 1
    return t, y, np.gradient(y, 1 / fs), mask


def inertive_text(text: str) -> str:
    """The model file's text with its first pipe (the narrow line) inertive."""
    return text.replace("valve_m = 0.5\n", "valve_m = 0.5\ninertance = true\n", 1)


def run(out: Path, reuse: bool = False, n_windows: int = 6, inertance: bool = False) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    text = inertive_text(PHYSICAL.read_text()) if inertance else PHYSICAL.read_text()
    start = out / "start.toml" if inertance else PHYSICAL
    if inertance:
        write_text(start, text)
    truth = parse_rig(fitted_model_text(text, TRUTH))
    sub = INERTIVE_SUBSTEPS if inertance else 1
    recs = {}
    for name, seed in (("fit", 1), ("replay", 2)):
        path = out / f"recording_{name}.csv"
        if reuse and path.exists():
            recs[name] = read_recording(path, truth)
            continue
        t, y, yd, m = excitation(seed)
        r = synthesize(truth, t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=seed, substeps=sub)
        recs[name] = Recording(r.t, r.y, r.x + SENSOR_OFFSETS[0], r.p_s + SENSOR_OFFSETS[1],
                               r.valves)
        write_recording(path, recs[name])
    fit = calibrate(load_rig(start), recs["fit"], n_windows=n_windows)
    print(dumps(fit.to_json()), flush=True)
    fitted = out / "fitted.toml"
    write_text(fitted, fitted_model_text(text, fit.values))
    # the paper's laminar law (Eq. 2) calibrated the same way: what the physical lines buy
    lam_text = DEFAULT_MODEL.read_text()
    rep = {"fitted": replay(load_rig(fitted), recs["replay"]).to_json(),
           "start (model file)": replay(load_rig(start), recs["replay"]).to_json(),
           "laminar (paper)": replay(load_rig(DEFAULT_MODEL), recs["replay"]).to_json()}
    lam = calibrate(load_rig(DEFAULT_MODEL), recs["fit"], n_windows=n_windows)
    rep["laminar, calibrated"] = replay(parse_rig(fitted_model_text(lam_text, lam.values)),
                                        recs["replay"]).to_json()
    report = {"truth": {**{k: current_value(truth, k) for k in fit.values}, **TRUTH},
              "fit": fit.to_json(), "laminar_fit": lam.to_json(), "replay": rep}
    write_text(out / "calibrate.json", dumps(report, indent=2) + "\n")
    return report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pneugen.bench.calibrate")
    ap.add_argument("--out", default="build/bench-calibrate")
    ap.add_argument("--reuse", action="store_true", help="read the recordings already in --out")
    ap.add_argument("--windows", type=int, default=6, help="fitted windows (0.5 s each)")
    ap.add_argument("--inertance", action="store_true", help="the narrow line inertive")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    r = run(Path(a.out), a.reuse, a.windows, a.inertance)
    f = r["fit"]
    print(f"fit: {f['seconds']:.1f} s, {f['iterations']} iterations, {f['windows']} windows")
    for k, v in f["parameters"].items():
        se = f["standard_errors"][k]
        side = f["at_bound"].get(k)
        print(f"  {k:31s} {v:.4g} " + (f"at its {side} bound" if side else
                                        f"+- {se:.2g}" if se is not None else "(not identified)")
              + f"  (truth {r['truth'][k]:.4g}, start {f['start'][k]:.4g})")
    z = f["lvdt_offset"]
    if z is not None:
        print(f"  LVDT offset (read at the start) {z['value']:.4g} m +- {z['standard_error']:.2g}"
              f"  (truth {SENSOR_OFFSETS[0]:.4g})")
    for name, d in r["replay"].items():
        print(f"replay {name:20s} x: {100 * d['relative_error_x']:.1f} % of rms, p_s: "
              f"{100 * d['relative_error_p_s']:.1f} % of rms")
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
