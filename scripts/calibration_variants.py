"""The calibration benchmark (pneugen.bench.calibrate) with its truth off the model file in one
more parameter at a time: what the default fit covers (docs/model.md, "What the default fit
covers").

    python scripts/calibration_variants.py [--keys K1,K2] [VARIANT ...]

Per variant: fit `models/nieto2011_physical.toml` (the default keys, or --keys) on one 60 s
synthetic recording of the truth, replay another (other tones, other switch times); prints the
fit's time and iterations, the replay error of x and of p_s (of their rms), the start model's,
and the fitted values.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's pneugen

from pneugen.bench.calibrate import PHYSICAL, TRUTH, excitation, inertive_text  # noqa: E402
from pneugen.calibration.fit import calibrate, fitted_model_text  # noqa: E402
from pneugen.calibration.recording import synthesize  # noqa: E402
from pneugen.calibration.replay import replay  # noqa: E402
from pneugen.model.rigfile import load_rig, parse_rig  # noqa: E402

NOISE = (1e-5, 100.0)  # the benchmark's recordings: x (m), p_s (Pa) white-noise std
VARIANTS = {  # name: (keys set in the truth besides TRUTH, an edit of the truth's text[, noise])
    "bench": ({}, None),
    "n=1.3": ({"polytropic_exponent": 1.3}, None),
    "friction 5 N": ({"friction": 5.0}, None),
    "delay 15 ms": ({"valve_delay": 0.015}, None),
    "valve b,m 0.25,0.65": ({}, lambda s: s.replace("valve_b = 0.35", "valve_b = 0.25")
                            .replace("valve_m = 0.5", "valve_m = 0.65")),
    "all + inertive narrow": ({"polytropic_exponent": 1.3, "friction": 5.0,
                               "valve_delay": 0.015}, inertive_text),
    "mass +5 %": ({}, lambda s: s.replace("sprung_mass = 115.0", "sprung_mass = 120.75")),
    "reservoir +10 %": ({}, lambda s: s.replace("volume = 24.0e-3", "volume = 26.4e-3")),
    "spring volume +10 %": ({}, lambda s: s.replace("volume = 0.55e-3", "volume = 0.605e-3")),
    "area slope -30 %": ({}, lambda s: s.replace("effective_area_slope = -9.0e-2",
                                                 "effective_area_slope = -6.3e-2")),
    # structure the fitted keys do not have: a valve that opens over 10 ms after its delay, a
    # wide line 30 % longer with sharper entry and exit losses, warmer air (the choked flow)
    "valve travel 10 ms": ({}, lambda s: s.replace("travel = 0.0 ", "travel = 0.010 ")),
    "wide +30 %, K 1 / 1.5": ({}, lambda s: s.replace("length = 0.555", "length = 0.7215")
                                 .replace("K_in = 0.5", "K_in = 1.0").replace("K_out = 1.0",
                                                                            "K_out = 1.5")),
    "air at 313 K": ({}, lambda s: s.replace("air_viscosity = 1.81e-5",
                                             "air_viscosity = 1.81e-5\ntemperature = 313.15")),
    "noise 0.1 mm, 1 kPa": ({}, None, (1e-4, 1000.0)),
    "all + noise 0.1 mm, 1 kPa": ({"polytropic_exponent": 1.3, "friction": 5.0,
                                   "valve_delay": 0.015}, None, (1e-4, 1000.0)),
}


def run_variant(name: str, keys: list[str] | None) -> str:
    extra, edit, *rest = VARIANTS[name]
    nx, npr = rest[0] if rest else NOISE
    base = PHYSICAL.read_text()
    truth = parse_rig(fitted_model_text(edit(base) if edit else base, {**TRUTH, **extra}))
    sub = 4 if edit is inertive_text else 1  # an inertive truth: bench.calibrate's substeps
    recs = []
    for seed in (1, 2):
        t, y, yd, m = excitation(seed)
        recs.append(synthesize(truth, t, y, yd, m, noise_x=nx, noise_p=npr, seed=seed,
                               substeps=sub))
    model = load_rig(PHYSICAL)
    t0 = time.perf_counter()
    fit = calibrate(model, recs[0], keys)
    sec = time.perf_counter() - t0
    r = replay(parse_rig(fitted_model_text(base, fit.values)), recs[1])
    r0 = replay(model, recs[1])
    vals = " ".join(f"{k}={v:.3g}" for k, v in fit.values.items())
    return (f"{name:22s} fit {sec:5.1f} s, {fit.iterations:2d} it, converged {fit.converged} | "
            f"replay x {100 * r.rms_error_x / r.rms_x:5.1f} %, p_s "
            f"{100 * r.rms_error_p_s / r.rms_p_s:5.1f} % | start x "
            f"{100 * r0.rms_error_x / r0.rms_x:5.1f} % | the noise alone x "
            f"{100 * nx / r.rms_x:4.1f} % | {vals}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--keys", default=None, help="keys to fit (default: the default keys)")
    ap.add_argument("variants", nargs="*", help=f"of: {', '.join(VARIANTS)} (default: all)")
    args = ap.parse_args()
    bad = [v for v in args.variants if v not in VARIANTS]
    if bad:
        ap.error(f"unknown variant {bad[0]!r} (variants: {', '.join(VARIANTS)})")
    keys = args.keys.split(",") if args.keys else None
    for name in args.variants or list(VARIANTS):
        print(run_variant(name, keys), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
