"""`pneugen bench codegen`: the cost of the generated C and the code-generation targets.

Prints (and writes build/bench/codegen.{md,json}):
- per generated function: operations, CasADi work sizes, code bytes host / Cortex-M4, host
  instructions per call (`codegen.cost`), for the harmonic and the chirp estimator;
- the step's code, RAM and stack on Cortex-M4 against the targets (`budgets.CODEGEN`);
- the host time per step of the float and double SIL libraries;
- `pneugen generate` from a clean checkout (no derivation cache), wall time;
- the C rig loop (float controller, double plant) on the 200 s Fig. 9 chirp: times real time.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..budgets import GENERATE_SECONDS_MAX, SIL_SPEEDUP_MIN, verdict
from ..codegen.cost import cost_report, format_report
from ..codegen.sil import CController
from ..model.rigfile import Rig
from ..sim.excitation import build_excitation
from ..sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


def generate_clean_seconds() -> float:
    """Wall time of `pneugen generate` in a fresh process with an empty derivation cache."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, XDG_CACHE_HOME=str(Path(tmp) / "cache"))
        t0 = time.perf_counter()
        cp = subprocess.run([sys.executable, "-m", "pneugen", "generate", "--out",
                             str(Path(tmp) / "generated")], env=env, capture_output=True, text=True)
        dt = time.perf_counter() - t0
        if cp.returncode != 0:
            raise RuntimeError(f"pneugen generate failed: {cp.stderr.strip()}")
        return dt


def sil_loop_speedup(rig: Rig, scenario: Path = ROOT / "models" / "scenarios" / "fig9.toml") -> dict:
    sc = load_scenario(scenario)
    ex = build_excitation(sc, rig, rig.estimator.sample_rate)
    c = CController(rig, "float")
    r = c.loop(ex, sc.file.loop.measured)
    dur = float(ex.t[-1] - ex.t[0])
    return {"scenario": scenario.stem, "seconds_simulated": dur, "seconds": r.seconds,
            "speedup": dur / r.seconds, "samples": len(ex.t)}


def run(rig: Rig, out: Path | None = None) -> dict:
    res = {"cost": {}, "text": []}
    for kind in ("harmonic", "chirp"):
        r = rig if rig.estimator.kind == kind else rig.with_estimator(kind=kind)
        gen = ROOT / "generated" if (r is rig and out is not None) else None
        rep = cost_report(r, gen, timing=(kind == rig.estimator.kind))
        res["cost"][kind] = rep
        res["text"].append(format_report(rep))
    res["generate_clean_seconds"] = generate_clean_seconds()
    res["sil_loop"] = sil_loop_speedup(rig)
    s = res["sil_loop"]
    res["text"].append(
        f"C rig loop ({s['scenario']}, {s['seconds_simulated']:.0f} s at "
        f"{rig.estimator.sample_rate:g} Hz): {s['seconds']:.3f} s, {s['speedup']:.0f}x real time\n"
        + verdict(f"SIL loop speed-up >= {SIL_SPEEDUP_MIN:g}x", s["speedup"], SIL_SPEEDUP_MIN,
                  at_least=True))
    res["text"].append(
        f"pneugen generate, clean (no derivation cache, fresh process): "
        f"{res['generate_clean_seconds']:.1f} s\n"
        + verdict(f"generate <= {GENERATE_SECONDS_MAX:g} s", res["generate_clean_seconds"],
                  GENERATE_SECONDS_MAX))
    text = "\n\n".join(res["text"])
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "codegen.md").write_text("# Cost of the generated C\n\n```\n" + text + "\n```\n")
        (out / "codegen.json").write_text(json.dumps({k: v for k, v in res.items() if k != "text"},
                                                     indent=1, default=str))
    return res
