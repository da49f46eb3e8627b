"""Issue 13's targets on random board scenarios (what its hidden cases are described as: up- and
down-sweeps, piecewise tones near and away from f_tr, at the paper's amplitudes, measured on the
response, at structural damping 0 and 5 %), not only on the scenarios the law was tuned on.

Per seed, `--count` piecewise scenarios (three tones of 10-15 s: near f_tr, 2.0-3.3 Hz at 1-3
mm, or away from it, 0.9-1.9 Hz or 3.6-6.5 Hz, 0.8-1.5 mm above 4 Hz) and `--count` chirps
(0.7-1.3 Hz to 5-7.5 Hz or back, 60-150 s, 0.8-2 mm), each run with the adaptive transient
law, the oracle (the same law on the true frequency) and C_r,opt, and judged as `pneugen bench
laws` judges the board's scenarios (`bench.laws` board verdicts, limits `budgets.BOARD`). Prints
every verdict, then the targets met per class, with and without the chirp peaks.

    python scripts/board_sweep.py --seeds 101,202 --count 6 [--set controller.key=value]
        [--model FILE] [--jobs 2] [--json OUT.json] [--keep DIR]

About 1 s of CPU per 10 s of scenario and mode; 2 x 12 scenarios at both dampings: ~2 min.
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing as mp
import random
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's pneugen
sys.path.insert(0, str(Path(__file__).resolve().parent))

from observer_variants import _override  # noqa: E402

from pneugen.errors import PneugenError  # noqa: E402
from pneugen.bench.laws import _board_chirp, _board_piecewise, _row, board_stopped  # noqa: E402
from pneugen.identify.mass import startup_rig  # noqa: E402
from pneugen.model.rigfile import load_rig  # noqa: E402
from pneugen.sim.run import damping_for_ratio, run_scenario, with_damping  # noqa: E402
from pneugen.sim.scenario import load_scenario  # noqa: E402
from pneugen.util import dumps  # noqa: E402

MODES = ("passive:optimal", "adaptive:transient", "oracle:transient")
HEAD = 'name = "{name}"\n[excitation]\nkind = "{kind}"\nnoise_variance = 5.0e-9\nseed = {seed}\n'
TAIL = '[loop]\nmeasured = "response"\n'


def _tone(rnd: random.Random, near: bool) -> tuple[float, float, float]:
    """(duration s, amplitude m, frequency Hz) of one piecewise segment."""
    f = rnd.uniform(2.0, 3.3) if near else rnd.choice([rnd.uniform(0.9, 1.9),
                                                       rnd.uniform(3.6, 6.5)])
    a = rnd.uniform(1.0, 3.0) if f < 4.0 else rnd.uniform(0.8, 1.5)
    return rnd.choice([10.0, 12.0, 15.0]), a * 1e-3, f


def scenarios(count: int, seed: int, out: Path) -> list[tuple[str, str]]:
    """Write `count` piecewise and `count` chirp scenarios; [(name, kind)]."""
    rnd = random.Random(seed)
    made = []
    for i in range(count):
        near = rnd.random() < 0.5
        name = f"pw{'near' if near else 'far'}_{seed}_{i}"
        body = "".join(f"[[excitation.segment]]\nduration = {d}\namplitude = {a:.4e}\n"
                       f"frequency = {f:.3f}\n" for d, a, f in (_tone(rnd, near) for _ in range(3)))
        text = HEAD.format(name=name, kind="piecewise", seed=rnd.randint(1, 999)) + body + TAIL
        (out / f"{name}.toml").write_text(text)
        made.append((name, "piecewise"))
    for i in range(count):
        up = rnd.random() < 0.5
        lo, hi = rnd.uniform(0.7, 1.3), rnd.uniform(5.0, 7.5)
        f0, f1 = (lo, hi) if up else (hi, lo)
        name = f"ch{'up' if up else 'down'}_{seed}_{i}"
        body = (f"amplitude = {rnd.uniform(0.8, 2.0) * 1e-3:.4e}\nf_start = {f0:.3f}\n"
                f"f_end = {f1:.3f}\nduration = {rnd.choice([60.0, 90.0, 120.0, 150.0])}\n")
        text = HEAD.format(name=name, kind="chirp", seed=rnd.randint(1, 999)) + body + TAIL
        (out / f"{name}.toml").write_text(text)
        made.append((name, "chirp"))
    return made


def judge(task) -> dict:
    """One scenario at one damping: the rows and the verdicts."""
    model, settings, path, kind, zeta = task
    rig = _override(load_rig(model) if model else load_rig(), settings)
    prig = with_damping(rig, damping_for_ratio(rig, zeta)) if zeta else rig
    sc = load_scenario(Path(path))
    run = run_scenario(prig, sc, MODES, controller_rig=startup_rig(prig), progress=False,
                       design_rig=prig)
    rows = {m: _row(run, m, r) for m, r in run.results.items()}
    tag = f"{sc.name} zeta {zeta:.2f}"
    a = rows["adaptive:transient"]
    v = (_board_piecewise(a, rows["oracle:transient"], tag) if kind == "piecewise"
         else _board_chirp(a, rows["passive:optimal"], tag)) + board_stopped(a, tag)
    return {"scenario": sc.name, "damping_ratio": zeta, "kind": kind, "rows": rows, "verdicts": v}


def tally(results: list) -> collections.Counter:
    """{(class, met): count}; class: scenario family / target."""
    c = collections.Counter()
    for r in results:
        for v in r["verdicts"]:
            what = v.split(":", 2)[1].split("<=")[0].strip()
            c[f"{r['scenario'].split('_')[0]} {what}", v.startswith("PASS")] += 1
    return c


def _numbers(kind, lo: float, hi: float):
    """An argparse type: comma-separated numbers of `kind` in [lo, hi] (one-line error else)."""
    def parse(text: str) -> list:
        try:
            vals = [kind(v) for v in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: comma-separated {kind.__name__}s") from None
        bad = [v for v in vals if not lo <= v <= hi]
        if bad:
            raise argparse.ArgumentTypeError(f"{bad[0]!r} is not in [{lo:g}, {hi:g}]")
        return vals
    return parse


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=_numbers(int, 0, 2**31 - 1), default=[101, 202])
    ap.add_argument("--count", type=lambda t: _numbers(int, 1, 1000)(t)[0], default=6,
                    help="piecewise and chirps per seed")
    ap.add_argument("--set", action="append", default=[], help="table.key=value")
    ap.add_argument("--model", default="")
    ap.add_argument("--dampings", type=_numbers(float, 0.0, 0.9), default=[0.0, 0.05])
    ap.add_argument("--jobs", type=lambda t: _numbers(int, 1, 64)(t)[0], default=2)
    ap.add_argument("--json", help="write the verdicts and rows here")
    ap.add_argument("--keep", help="write the scenario files here (default: a temporary folder)")
    a = ap.parse_args()
    try:  # the model file and the overrides, once, before any worker starts
        _override(load_rig(a.model) if a.model else load_rig(), a.set)
    except (PneugenError, OSError) as e:
        ap.error(str(e))
    except (ValueError, AttributeError) as e:  # --set: not table.key=value, or no such key
        ap.error(f"--set {a.set}: {e}")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(a.keep) if a.keep else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        tasks = [(a.model, a.set, str(out / f"{name}.toml"), kind, z)
                 for seed in a.seeds
                 for name, kind in scenarios(a.count, seed, out)
                 for z in a.dampings]
        with mp.Pool(a.jobs) as pool:
            results = pool.map(judge, tasks, chunksize=1)
    for r in results:
        print("\n".join(r["verdicts"]))
    c = tally(results)
    print()
    for k in sorted({k for k, _ in c}):
        print(f"{k:30s} met {c[k, True]:3d} of {c[k, True] + c[k, False]}")
    met = sum(n for (k, ok), n in c.items() if ok)
    met_np = sum(n for (k, ok), n in c.items() if ok and "peak" not in k)
    total_np = sum(n for (k, _), n in c.items() if "peak" not in k)
    print(f"met {met} of {sum(c.values())}; without the chirp peaks {met_np} of {total_np}")
    if a.json:
        Path(a.json).write_text(dumps(results, indent=1))


if __name__ == "__main__":
    main()
