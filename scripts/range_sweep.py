"""Every numeric model-file key at both ends of its documented range, through the command line.

    python scripts/range_sweep.py [--jobs 2] [--json] [--model models/X.toml ...]

A value inside a key's documented range (docs/model-file.md) must be accepted, or refused in one
line where it contradicts another key (exit 2, e.g. a height range that excludes z0): never an
internal error, a traceback or a hang. Each case edits one key of a model file to its range's
end (an open end nudged inside it), or a scenario key (`scenario_cases`), and runs `pneugen formulas` and a 2 s `pneugen simulate` of
the adaptive mode and C_r,opt (--sil: and the adaptive mode on the generated float C, its rms
within SIL_RATIO of Python's). Prints one row per model file (tried, ran, refused in one line,
anything else) and every case that was neither.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import subprocess
import sys
import tempfile
import typing
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pneugen.config.rig import RigFile  # noqa: E402

TIMEOUT = 300
SCENARIO = ('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 2.0\n'
            'amplitude = 1e-3\nfrequency = 2.0\n')
SKIP = {("air_spring", "measured")}


def _ends(f: dataclasses.Field) -> list[float]:
    """The ends of a field's range rules, an open end nudged inside."""
    vals = []
    for rule in f.metadata.get("rules", ()):
        b = getattr(rule, "bounds", None)
        if b is None:
            continue
        lo, hi = b
        is_open = rule.text.startswith("in (")
        vals += [lo + (hi - lo) * 1e-9 if is_open else lo, hi]
    return vals


def keys() -> list[tuple[str, str, type, list[float]]]:
    """(table, key, type, values) of every numeric key with a range."""
    out = []
    hints = typing.get_type_hints(RigFile)
    for tf in dataclasses.fields(RigFile):
        tp = hints[tf.name]
        cls = typing.get_args(tp)[0] if typing.get_origin(tp) is tuple else tp
        th = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            kind = [a for a in (typing.get_args(th[f.name]) or (th[f.name],))
                    if a in (int, float)]
            if (tf.name, f.name) in SKIP or not kind:
                continue
            v = _ends(f)
            if v:
                out.append((tf.name, f.name, kind[0], v))
    return out


def _span(lines: list[str], table: str, nth: int) -> tuple[int, int] | None:
    head = f"[[{table}]]" if table == "pipe" else f"[{table}]"
    starts = [i for i, ln in enumerate(lines) if ln.strip() == head]
    if len(starts) <= nth:
        return None
    lo = starts[nth]
    hi = next((i for i in range(lo + 1, len(lines)) if lines[i].lstrip().startswith("[")),
              len(lines))
    return lo, hi


def edited(text: str, table: str, key: str, value, nth: int = 0) -> str:
    """The model text with `table.key = value` (set where it is, else added to the table,
    else the table added)."""
    lit = repr(int(value)) if isinstance(value, int) else repr(float(value))
    lines = text.splitlines()
    span = _span(lines, table, nth)
    if span is None:
        return text + f"\n[{table}]\n{key} = {lit}\n"
    lo, hi = span
    pat = re.compile(rf"^\s*{re.escape(key)}\s*=")
    for i in range(lo + 1, hi):
        if pat.match(lines[i]):
            lines[i] = f"{key} = {lit}"
            return "\n".join(lines) + "\n"
    lines.insert(lo + 1, f"{key} = {lit}")
    return "\n".join(lines) + "\n"


def cases(models: list[Path]):
    for m in models:
        text = m.read_text()
        for table, key, tp, vals in keys():
            for nth in ((0, 1) if table == "pipe" else (0,)):
                for v in vals:
                    v = int(round(v)) if tp is int else v
                    yield m.name, f"{table}{'' if table != 'pipe' else f'[{nth}]'}.{key} = {v:g}", \
                        edited(text, table, key, v, nth)


HARMONIC = '[excitation]\nkind = "harmonic"\n{x}[[excitation.segment]]\n{s}\n[loop]\n{l}\n'
CHIRP = '[excitation]\nkind = "chirp"\n{x}\n[loop]\n{l}\n'
ROAD = '[excitation]\nkind = "road"\nroad_class = "C"\n{x}\n[loop]\n{l}\n'
SEG = {"duration": 2.0, "amplitude": 1e-3, "frequency": 2.0}
CHIRP_KEYS = {"amplitude": 1e-3, "f_start": 1.0, "f_end": 5.0, "duration": 2.0, "phase": 0.0}
ROAD_KEYS = {"speed": 10.0, "duration": 2.0, "f_low": 0.5, "f_high": 20.0}


def _toml(d: dict) -> str:
    return "\n".join(f"{k} = {v!r}" for k, v in d.items())


def scenario_cases() -> list[tuple[str, str]]:
    """(label, scenario text): each scenario key at its range's ends (a duration only at its
    low end: MAX_DURATION's hour is a run time, not a numerical edge)."""
    out = []
    def add(label, kind, x=None, s=None, l=None):
        tpl = {"harmonic": HARMONIC, "chirp": CHIRP, "road": ROAD}[kind]
        out.append((label, tpl.format(x=_toml(x or {}) + ("\n" if x else ""),
                                      s=_toml(s or SEG), l=_toml(l or {}))))
    for k, v in [("duration", 1e-3), ("amplitude", 1e-7), ("amplitude", 0.1),
                 ("frequency", 0.01), ("frequency", 100.0), ("frequency", "f_tr*0.05"),
                 ("frequency", "f_tr*20"), ("frequency", "peak:wide*20")]:
        add(f"segment.{k} = {v}", "harmonic", s={**SEG, k: v})
    for k, v in [("noise_variance", 1e-4), ("seed", 2**32 - 1)]:
        add(f"excitation.{k} = {v}", "harmonic", x={k: v})
    for k, v in [("amplitude", 1e-7), ("amplitude", 0.1), ("f_start", 0.01), ("f_start", 100.0),
                 ("f_end", 0.01), ("f_end", 100.0), ("duration", 1e-3), ("phase", -100.0),
                 ("phase", 100.0)]:
        add(f"chirp.{k} = {v}", "chirp", x={**CHIRP_KEYS, k: v})
    for k, v in [("speed", 0.1), ("speed", 100.0), ("f_low", 0.01), ("f_high", 100.0),
                 ("duration", 1e-3)]:
        add(f"road.{k} = {v}", "road", x={**ROAD_KEYS, k: v})
    for k, v in [("settle_time", 0.0), ("settle_time", 3600.0), ("sample_rate", 50.0),
                 ("sample_rate", 50000.0), ("plant_valve_delay", 0.0),
                 ("plant_valve_delay", 0.1), ("measured", "excitation")]:
        add(f"loop.{k} = {v}", "harmonic", l={k: v})
    return out


def run_case(case, tmp: Path) -> tuple[str, str, str]:
    model, label, text = case[:3]
    d = Path(tempfile.mkdtemp(dir=tmp))
    (d / "m.toml").write_text(text)
    (d / "s.toml").write_text(case[3] if len(case) > 3 else SCENARIO)
    env = {**os.environ, "PNEUGEN_DEBUG": ""}
    sim = ["simulate", "--model", "m.toml", "--scenario", "s.toml", "--json"]
    out = {}
    for name, cmd in (("formulas", ["formulas", "--model", "m.toml"]),
                      ("python", sim + ["--modes", "adaptive,passive:optimal"]),
                      ("c", sim + ["--modes", "adaptive", "--controller", "c"])):
        if name == "c" and not SIL:
            break
        try:
            cp = subprocess.run([sys.executable, "-m", "pneugen", *cmd], cwd=d, env=env,
                                capture_output=True, text=True, timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            return model, label, f"{cmd[0]}: time-out after {TIMEOUT} s"
        err = [ln for ln in cp.stderr.splitlines() if ln.strip() and "warning" not in ln.lower()]
        if cp.returncode == 2 and len(err) == 1 and "Traceback" not in cp.stderr:
            return model, label, "refused: " + err[0]
        if cp.returncode != 0 or "Traceback" in cp.stderr:
            return model, label, f"{name}: exit {cp.returncode}: {' | '.join(err)[:300]}"
        out[name] = cp.stdout
    return model, label, "ran" + (_sil_agreement(out) if SIL else "")


SIL = False  # --sil: the adaptive mode on the generated float C too
SIL_RATIO = (0.8, 1.25)  # C / Python rms of the adaptive mode outside this: "differs"


def _sil_agreement(out: dict) -> str:
    """'' where the float C's adaptive run agrees with Python's, else ' (differs: ...)'."""
    py, c = (json.loads(out[k])["modes"]["adaptive"] for k in ("python", "c"))
    a, b = py.get("rms_x"), c.get("rms_x")
    if a is None and b is None:
        return ""
    if a is None or b is None or not SIL_RATIO[0] <= b / a <= SIL_RATIO[1]:
        return f" (differs: C rms {b}, Python {a}; moves {c['switches']} / {py['switches']})"
    return ""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--model", action="append", default=None)
    ap.add_argument("--only", default="", help="the cases whose label contains this")
    ap.add_argument("--sil", action="store_true", help="the adaptive mode on the float C too")
    a = ap.parse_args()
    global SIL
    SIL = a.sil
    models = [Path(m) for m in (a.model or [ROOT / "models" / "nieto2011.toml",
                                            ROOT / "models" / "nieto2011_physical.toml"])]
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(a.jobs) as ex:
        todo = list(cases(models)) + [(m.name, "scenario " + lbl, m.read_text(), sc)
                                      for m in models for lbl, sc in scenario_cases()]
        res = list(ex.map(lambda c: run_case(c, Path(tmp)), [c for c in todo if a.only in c[1]]))
    if a.json:
        print(json.dumps(res, indent=1))
    for m in models:
        r = [x for x in res if x[0] == m.name]
        bad = [x for x in r if not (x[2] == "ran" or x[2].startswith("refused: "))]
        bad_sil = [x for x in r if x[2].startswith("ran (differs")]
        print(f"{m.name}: {len(r)} cases, {sum(x[2] == 'ran' for x in r)} ran, "
              f"{sum(x[2].startswith('refused: ') for x in r)} refused in one line, "
              f"{len(bad)} else" + (f" ({len(bad_sil)} where the C differs)" if SIL else ""))
    for x in res:
        if x[2] != "ran":
            print(f"  {x[0]}: {x[1]}: {x[2]}")
    return int(any(not (x[2] == "ran" or x[2].startswith("refused: ")) for x in res))


if __name__ == "__main__":
    sys.exit(main())
