"""The board's base-motion observer by stroke (docs/laws.md, "The observer at large stroke"): the
model file's plant in open loop on one configuration, a tone in y at each amplitude (2 s
fade-in, 12 s), what the board measures (x, p_s) fed to its front end (`control.board.
BoardFront.replay`, the observer and the move-aware estimator as in the firmware); after 6 s:
the peak stroke, y_hat's rms error relative to y's rms, the estimate's median error and the
95th percentile of |error| over the valid samples, and the valid fraction.

    python scripts/observer_stroke.py [--model FILE] [--cases 0:2.9,1:2.4]
        [--amplitudes 0.3,1,2,3]

A case is configuration:frequency (configuration: the law's index, 0 = the first pipe);
amplitudes in mm. The linear observer's error at a given stroke is what the plant's
nonlinearity (the gas law and the effective area at a large spring deflection) adds, times
the configuration's |Y/X| near its resonance: y_hat = x - deflection.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's pneugen

from pneugen.control.board import BoardFront  # noqa: E402
from pneugen.control.laws import loop_law  # noqa: E402
from pneugen.errors import PneugenError  # noqa: E402
from pneugen.model.rigfile import load_rig  # noqa: E402
from pneugen.sim.loop import controller_reference  # noqa: E402
from pneugen.sim.plant import plant, simulate_fixed  # noqa: E402

DURATION = 12.0  # s
FADE = 2.0  # s
SETTLE = 6.0  # s: the statistics after it


def _cases(text: str, n_configs: int) -> list[tuple[int, float]]:
    out = []
    for item in text.split(","):
        k, _, f = item.partition(":")
        k, f = int(k), float(f)
        if not (0 <= k < n_configs) or not (0.2 <= f <= 25.0):
            raise ValueError(f"{item!r}: configuration in 0..{n_configs - 1}, frequency 0.2-25 Hz")
        out.append((k, f))
    return out


def _amplitudes(text: str) -> list[float]:
    a = [float(v) * 1e-3 for v in text.split(",")]
    if any(not (0.0 < v <= 0.02) for v in a):
        raise ValueError(f"{text!r}: amplitudes in (0, 20] mm")
    return a


def one(rig, law, k: int, f: float, A: float) -> dict:
    """The statistics of one tone (module doc)."""
    cfg = rig.estimator
    dt = 1.0 / cfg.sample_rate
    t = np.arange(int(DURATION / dt)) * dt
    y = A * np.clip(t / FADE, 0.0, 1.0) * np.sin(2 * np.pi * f * t)
    X = simulate_fixed(plant(rig, dt), y, np.gradient(y, dt), np.full(len(t), law.restrictions[k]))
    x, p_g = X[:, 0], X[:, 2] - rig.file.rig.atmospheric_pressure
    o = BoardFront(rig, law.restrictions, k, cfg, 0).replay(x, p_g, controller_reference(rig),
                                                           np.full(len(t), k))
    s = t > SETTLE
    f_hat, valid = o[0][s], o[1][s] > 0.5
    err = f_hat[valid] / f - 1.0
    return {"stroke_mm": float(np.abs(x[s]).max() * 1e3),
            "y_hat_error": float(np.sqrt(np.mean((o[-1][s] - y[s]) ** 2) / np.mean(y[s] ** 2))),
            "f_median_error": float(np.median(err)) if err.size else float("nan"),
            "f_p95_abs_error": float(np.percentile(np.abs(err), 95)) if err.size else float("nan"),
            "valid": float(valid.mean())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", help="model file (default: models/nieto2011.toml)")
    ap.add_argument("--cases", default="0:2.9,0:2.0,1:2.4,1:3.5")
    ap.add_argument("--amplitudes", default="0.3,1,2,3")
    a = ap.parse_args()
    try:
        rig = load_rig(a.model)
        law = loop_law(rig, rig.estimator.sample_rate, reference=controller_reference(rig))
        cases, amps = _cases(a.cases, len(law.restrictions)), _amplitudes(a.amplitudes)
    except PneugenError as e:
        ap.error(str(e))
    except ValueError as e:
        ap.error(f"--cases/--amplitudes: {e}")
    print("configuration  f (Hz)  A (mm)  stroke (mm)  y_hat error  f_hat median  p95 |err|  valid")
    for k, f in cases:
        for A in amps:
            r = one(rig, law, k, f, A)
            print(f"{k:13d}  {f:6.2f}  {A * 1e3:6.2f}  {r['stroke_mm']:11.1f}  "
                  f"{100 * r['y_hat_error']:9.1f} %  {100 * r['f_median_error']:+10.2f} %  "
                  f"{100 * r['f_p95_abs_error']:7.2f} %  {r['valid']:5.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
