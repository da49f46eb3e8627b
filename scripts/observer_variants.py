"""The closed-loop comparison of docs/laws.md, "Observers": the board's scenarios (fig8, fig9,
chirp_down, fig10b) at 0 and 5 % structural damping, over noise seeds, with model-file keys
overridden (e.g. --set estimator.observer_gain=steady --set controller.observer_gain=propagated);
rms / peak (mm), valve moves and wrong-side time per run, then the means over the seeds.

    python scripts/observer_variants.py --seeds 1,2,3,4 --set controller.observer_gain=propagated
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's pneugen

from pneugen.bench.laws import _row  # noqa: E402
from pneugen.config.schema import replace_checked  # noqa: E402
from pneugen.errors import PneugenError  # noqa: E402
from pneugen.identify.mass import startup_rig  # noqa: E402
from pneugen.model.rigfile import load_rig  # noqa: E402
from pneugen.sim.run import damping_for_ratio, run_scenario, with_damping  # noqa: E402
from pneugen.sim.scenario import load_scenario  # noqa: E402
from pneugen.toolchain import SCENARIOS  # noqa: E402


def _override(rig, settings):
    f = rig.file
    for s in settings:
        key, value = s.split("=", 1)
        table, name = key.split(".")
        t = getattr(f, table)
        old = getattr(t, name)
        v = value.lower() == "true" if isinstance(old, bool) else type(old)(value)
        # checked as loading checks it: a value outside its documented range is refused
        f = dataclasses.replace(f, **{table: replace_checked(t, f"[{table}]", "--set", **{name: v})})
    return dataclasses.replace(rig, file=f)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", action="append", default=[], help="table.key=value")
    ap.add_argument("--scenarios", default="fig8,fig9,chirp_down,fig10b")
    ap.add_argument("--dampings", default="0,0.05")
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--modes", default="adaptive:transient")
    ap.add_argument("--json", help="write the rows here")
    a = ap.parse_args()
    try:
        rig = _override(load_rig(), a.set)
    except PneugenError as e:
        ap.error(str(e))
    except (ValueError, AttributeError) as e:  # not table.key=value, or no such key
        ap.error(f"--set {a.set}: {e}")
    rows = []
    for zeta in map(float, a.dampings.split(",")):
        prig = with_damping(rig, damping_for_ratio(rig, zeta)) if zeta else rig
        for name in a.scenarios.split(","):
            sc0 = load_scenario(SCENARIOS / f"{name}.toml")
            for seed in map(int, a.seeds.split(",")):
                ex = dataclasses.replace(sc0.file.excitation, seed=seed)
                sc = dataclasses.replace(sc0, file=dataclasses.replace(sc0.file, excitation=ex))
                modes = [m for m in a.modes.split(",")
                         if not (name == "fig10b" and m.startswith("oracle"))]
                run = run_scenario(prig, sc, modes, controller_rig=startup_rig(prig),
                                   progress=False, design_rig=prig)
                for m, r in run.results.items():
                    row = _row(run, m, r)
                    row.update(damping_ratio=zeta, seed=seed, moves=len(r.switch_times()))
                    rows.append(row)
                    ws = "-" if row["wrong_side_s"] is None else f"{row['wrong_side_s']:.2f}"
                    print(f"{name:10s} zeta {zeta:.2f} seed {seed} {m:20s} rms {row['rms_mm']:.3f} "
                          f"peak {row['peak_mm']:.3f} moves {row['moves']:4d} wrong {ws}",
                          flush=True)
    print("\nmeans over the seeds: rms mm, peak mm, moves, wrong-side s")
    keys = sorted({(r["scenario"], r["damping_ratio"], r["mode"]) for r in rows})
    for k in keys:
        sel = [r for r in rows if (r["scenario"], r["damping_ratio"], r["mode"]) == k]
        v = np.mean([[r["rms_mm"], r["peak_mm"], r["moves"], r["wrong_side_s"] or 0.0]
                     for r in sel], axis=0)
        print(f"{k[0]:10s} zeta {k[1]:.2f} {k[2]:20s} {v[0]:.3f} / {v[1]:.2f} / {v[2]:.1f} / "
              f"{v[3]:.2f}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
