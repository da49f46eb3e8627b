"""A corpus of hostile inputs through the command line, run as a user would run them.

    python scripts/hostile_corpus.py [--jobs 2] [--json]

Each case is one `pneugen ...` command on a file built for it, with the outcome it must have:
"refuse" (exit 2, one line on stderr naming the problem, nothing destroyed) or "accept" (exit 0).
Prints one row per class: tried, clean refusals, accepted and correct, anything else (an exit
70, a traceback, a time-out, a wrong outcome, a destroyed file), and the failures.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODEL = (ROOT / "models" / "nieto2011.toml").read_text()
TIMEOUT = 300


def model(old: str, new: str) -> str:
    assert old in MODEL, old
    return MODEL.replace(old, new, 1)


MODEL_VALUES = [
    ("sprung_mass = 115.0", v) for v in
    ["sprung_mass = 1e300", "sprung_mass = 1e-300", "sprung_mass = " + "9" * 400,
     "sprung_mass = 1000000000000000000000000000000", "sprung_mass = -115.0", "sprung_mass = 0",
     "sprung_mass = nan", "sprung_mass = inf", 'sprung_mass = "115"', "sprung_mass = [115.0]"]
] + [
    ("restriction = 1.0e-5", "restriction = 1e300"), ("restriction = 1.0e-5", "restriction = 0.0"),
    ("volume = 24.0e-3", "volume = 1e-300"), ("volume = 24.0e-3", "volume = 1e6"),
    ("height = 0.105", "height = 1e-9"), ("damping = 0.0", "damping = -1.0"),
    ("effective_area = 4.5e-3", "effective_area = 1e300"),
    ("effective_area_slope = -9.0e-2", "effective_area_slope = 1e10"),
    ("lvdt_bits = 16", "lvdt_bits = 0"), ("lvdt_bits = 16", "lvdt_bits = 32"),
    ("cpu_clock = 168.0e6", "cpu_clock = 1"), ("cpu_clock = 168.0e6", "cpu_clock = 1e30"),
    ("sample_rate = 1000.0", "sample_rate = 5e6"), ("sample_rate = 1000.0", "sample_rate = 0.001"),
    ("f_max = 25.0", "f_max = 1e9"), ("window_min = 0.08", "window_min = 1e-9"),
    ("polytropic_exponent = 1.0", "polytropic_exponent = 0.0"),
    ("atmospheric_pressure = 101325.0", "atmospheric_pressure = 1e12"),
]
NAMES = ['na*/rrow', 'na\\"rrow', "nar\\nrow", "", "1abc", "x" * 40, "a b", "\\u00e9t\\u00e9",
         "narrow\\u202e"]
SCENARIO_HEAD = '[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 2.0\n'


def scenario(seg_extra: str = 'amplitude = 1e-3\nfrequency = 2.0\n', rest: str = "") -> str:
    return SCENARIO_HEAD + seg_extra + rest


SCENARIOS = [
    ("frequency 0", scenario('amplitude = 1e-3\nfrequency = 0.0\n')),
    ("frequency negative", scenario('amplitude = 1e-3\nfrequency = -2.0\n')),
    ("f_tr*-1", scenario('amplitude = 1e-3\nfrequency = "f_tr*-1"\n')),
    ("f_tr*1.2.3", scenario('amplitude = 1e-3\nfrequency = "f_tr*1.2.3"\n')),
    ("peak:unknown", scenario('amplitude = 1e-3\nfrequency = "peak:medium"\n')),
    ("amplitude 1e300", scenario('amplitude = 1e300\nfrequency = 2.0\n')),
    ("amplitude 0", scenario('amplitude = 0.0\nfrequency = 2.0\n')),
    ("duration 1e9", '[excitation]\nkind = "road"\nroad_class = "C"\nspeed = 10.0\nduration = 1e9\n'),
    ("seed -1", scenario(rest="").replace('kind = "harmonic"', 'kind = "harmonic"\nseed = -1')
     + 'amplitude = 1e-3\nfrequency = 2.0\n'),
    ("unknown initial_pipe", scenario(rest='[loop]\ninitial_pipe = "medium"\n')),
    ("switch after the end", scenario(rest='[loop]\nmodes = ["scheduled"]\n[[loop.switch]]\n'
                                      'time = 50.0\npipe = "wide"\n')),
    ("csv path /dev/zero", '[excitation]\nkind = "csv"\npath = "/dev/zero"\n'),
    ("csv path a folder", '[excitation]\nkind = "csv"\npath = "."\n'),
    ("road 600 s (must finish)", '[excitation]\nkind = "road"\nroad_class = "C"\nspeed = 10.0\n'
                                 'duration = 600.0\n[loop]\nmodes = ["passive:narrow"]\n'),
    ("plant valve delay 1 s", scenario(rest="[loop]\nplant_valve_delay = 1.0\n")),
]
CSVS = [
    ("header t,t,y", "t,t,y\n" + "".join(f"{k / 1e3},{k / 1e3},0\n" for k in range(800))),
    ("no y column", "t,x\n0,0\n0.001,0\n"),
    ("NaN cell", "t,y\n0,0\n0.001,nan\n"),
    ("text cell", "t,y\n0,0\n0.001,abc\n"),
    ("time backwards", "t,y\n0,0\n0.002,0\n0.001,0\n"),
    ("empty", ""),
    ("binary", "\x00\x01\x02\xff"),
    ("huge values", "t,y\n" + "".join(f"{k / 1e3},1e300\n" for k in range(800))),
    ("clean tone", "t,y\n" + "".join(f"{k / 1e3},{0.003 * __import__('math').sin(k / 100):.6g}\n"
                                     for k in range(2000))),
]
PHYSICAL = ROOT / "models" / "nieto2011_physical.toml"


def recording(dt=1e-3, n=1500, y=1e-3, x=5e-4, p=1e3, p0=2.5e5, valves="1") -> str:
    """A t,y,x,p_s,valves recording (tones about the physical model's static pressure)."""
    m = __import__("math")
    return "t,y,x,p_s,valves\n" + "".join(
        f"{k * dt!r},{y * m.sin(k / 50):.6g},{x * m.sin(k / 50):.6g},{p0 + p * m.sin(k / 50):.6g},"
        f"{valves if k < n // 2 else 2}\n" for k in range(n))


def stamped(offset: float = 60.0, back: int | None = None) -> str:
    """`recording()` with its time stamps moved by `offset` s and rounded to float32 (a
    logger's), or with stamp `back` repeated (a clock that went back)."""
    rows = recording().splitlines()
    out = [rows[0]]
    for k, r in enumerate(rows[1:]):
        t, rest = r.split(",", 1)
        t = float(np.float32(float(t) + offset)) if back is None else float(t) - 1e-3 * (k == back)
        out.append(f"{t!r},{rest}")
    return "\n".join(out) + "\n"


RECORDINGS = [
    ("x beyond the LVDT", recording(x=1.0)), ("y 1e300", recording(y=1e300)),
    ("p_s below vacuum", recording(p0=-5e5)), ("p_s beyond the sensor", recording(p0=1e8)),
    ("1 s samples", recording(dt=1.0, n=40)), ("1 ns samples", recording(dt=1e-9)),
    ("x constant", recording(x=0.0)), ("valves 1.5", recording(valves="1.5")),
    ("spreadsheet BOM (must replay)", "\ufeff" + recording()),
    ("float32 time stamps at 60 s (must replay)", stamped()),
    ("a time stamp repeated", stamped(0.0, back=700)), ("semicolons", recording().replace(",", ";")),
]


def cases(tmp: Path) -> list[tuple[str, str, list[str], str]]:
    """(class, label, argv, expected)."""
    out = []

    def write(name: str, text: str, binary: bool = False) -> Path:
        p = tmp / name
        p.write_bytes(text.encode("utf-8", "surrogatepass")) if not binary else p.write_bytes(text)
        return p

    for i, (old, new) in enumerate(MODEL_VALUES):
        out.append(("model-file numbers", new, ["formulas", "--model", write(f"m{i}.toml", model(old, new))], "refuse"))
    for i, n in enumerate(NAMES):
        p = write(f"n{i}.toml", model('name = "narrow"', f'name = "{n}"'))
        out.append(("names that reach C", repr(n), ["generate", "--model", p, "--out", tmp / f"g{i}"], "refuse"))
    out.append(("names that reach C", "rig name injection",
                ["generate", "--model", write("rn.toml", model('name = "nieto2011"', 'name = "x */ int y;"')),
                 "--out", tmp / "grn"], "refuse"))
    out.append(("names that reach C", "safe_pipe injection",
                ["generate", "--model", write("sp.toml", model('safe_pipe = "narrow"', 'safe_pipe = "wide\\" */"')),
                 "--out", tmp / "gsp"], "refuse"))
    for i, path in enumerate(["/dev/zero", "/dev/null", "/tmp", str(tmp / "missing.toml")]):
        out.append(("files that are not files", path, ["formulas", "--model", path], "refuse"))
    big = write("big.toml", MODEL + "#" * (3 * 2**20))
    out.append(("files that are not files", "3 MiB model", ["formulas", "--model", big], "refuse"))
    for i, (label, text) in enumerate(SCENARIOS):
        sc = write(f"s{i}.toml", text)
        want = "accept" if label.startswith("road 600") else "refuse"
        modes = ["--modes", "passive:narrow"] if "scheduled" not in text else []
        out.append(("scenario values", label, ["simulate", "--scenario", sc, *modes, "--json"], want))
    for i, (label, text) in enumerate(CSVS):
        sig = write(f"c{i}.csv", text)
        want = "accept" if label == "clean tone" else "refuse"
        out.append(("signal files", label, ["estimate", "--kind", "harmonic", "--input", sig,
                                            "--output", tmp / f"o{i}.csv"], want))
    for i, (label, text) in enumerate(RECORDINGS):
        want = "accept" if "must" in label else "refuse"
        out.append(("recordings", label, ["replay", "--model", PHYSICAL, "--recording",
                                          write(f"r{i}.csv", text), "--json"], want))
    for i, (label, text, more) in enumerate([
            ("--fit a pipe never opened", recording().replace(",2\n", ",1\n"), ["--fit", "wide.valve_C"]),
            ("another load (p_s 0 gauge)", recording(p0=0.0), []),
            ("not at rest at its start (must fit at the file's mass)", recording(p=2e4),
             ["--fit", "damping"]),
            ("--time-limit nan", recording(), ["--time-limit", "nan"])]):
        out.append(("recordings", label, ["calibrate", "--model", PHYSICAL, "--recording",
                                          write(f"rc{i}.csv", text), "--out", tmp / f"cal{i}.toml", *more],
                    "accept" if "must" in label else "refuse"))
    sig = write("keep.csv", CSVS[-1][1])
    out.append(("nothing destroyed", "estimate --output = --input",
                ["estimate", "--kind", "harmonic", "--input", sig, "--output", sig], "refuse"))
    out.append(("nothing destroyed", "estimate --output a folder",
                ["estimate", "--kind", "harmonic", "--input", sig, "--output", tmp], "refuse"))
    mine = tmp / "mine"
    mine.mkdir()
    (mine / "rig.toml").write_text(MODEL)
    out.append(("nothing destroyed", "generate --out a user's folder",
                ["generate", "--out", mine], "refuse"))
    out.append(("nothing destroyed", "transmissibility --out the model",
                ["transmissibility", "--model", mine / "rig.toml", "--out", mine / "rig.toml"], "refuse"))
    for argv in (["simulate", "--scenario", "models/scenarios/fig10a.toml", "--damping", "nan"],
                 ["simulate", "--scenario", "models/scenarios/fig10a.toml", "--damping", "-5"],
                 ["simulate", "--scenario", "models/scenarios/fig10a.toml", "--damping-ratio", "1e9"],
                 ["transmissibility", "--out", tmp / "t.png", "--f-min", "-1"],
                 ["transmissibility", "--out", tmp / "t.png", "--f-min", "10", "--f-max", "1"],
                 ["verify-model", "--amplitude", "0"], ["bench", "longrun", "--hours", "inf"],
                 ["bench", "longrun", "--hours", "1e9"], ["bench", "estimators", "--runs", "-3"],
                 ["bench", "fuzz", "--steps", "0"],
                 ["simulate", "--scenario", "models/scenarios/fig10a.toml", "--plant-valve-delay", "-1"]):
        out.append(("command-line numbers", " ".join(map(str, argv[:1] + argv[-2:])), argv, "refuse"))
    elf = ROOT / "firmware" / "build" / "pneugen-rig.elf"
    if elf.is_file():
        data = elf.read_bytes()
        for label, blob in (("truncated 100 B", data[:100]), ("truncated half", data[:len(data) // 2]),
                            ("header only", data[:52]), ("zeros", b"\0" * 4096),
                            ("text", b"hello"), ("flipped magic", b"\x7fELG" + data[4:])):
            p = tmp / f"{label.replace(' ', '_')}.elf"
            p.write_bytes(blob)
            out.append(("firmware images", label, ["flash", "--elf", p], "refuse"))
    out.append(("firmware images", "/dev/zero", ["flash", "--elf", "/dev/zero"], "refuse"))
    return out


def run_case(case, env):
    cls, label, argv, want = case
    snapshot = {p: p.read_bytes() for p in map(Path, argv) if isinstance(p, Path) and p.is_file()}
    try:
        cp = subprocess.run([sys.executable, "-m", "pneugen", *map(str, argv)], capture_output=True,
                            text=True, timeout=TIMEOUT, cwd=ROOT, env=env)
    except subprocess.TimeoutExpired:
        return cls, label, "other", f"timed out after {TIMEOUT} s"
    lines = [ln for ln in cp.stderr.splitlines() if ln.strip() and "warning" not in ln]
    destroyed = [str(p) for p, b in snapshot.items() if not p.is_file() or p.read_bytes() != b]
    if destroyed and "--output" not in argv:
        return cls, label, "other", f"changed {destroyed[0]}"
    if cp.returncode == 2 and len(lines) == 1 and "Traceback" not in cp.stderr:
        return cls, label, ("refused" if want == "refuse" else "other"), lines[0][:150]
    if cp.returncode == 0:
        return cls, label, ("accepted" if want == "accept" else "other"), "exit 0 (nonsense accepted)" \
            if want == "refuse" else "ok"
    return cls, label, "other", f"exit {cp.returncode}: {(lines or ['(no stderr)'])[-1][:150]}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        todo = cases(Path(tmp))
        with ThreadPoolExecutor(args.jobs) as ex:
            results = list(ex.map(lambda c: run_case(c, env), todo))
    table: dict = {}
    for cls, label, outcome, msg in results:
        row = table.setdefault(cls, {"tried": 0, "refused": 0, "accepted": 0, "other": 0, "bad": []})
        row["tried"] += 1
        row[outcome] += 1
        if outcome == "other":
            row["bad"].append(f"{label}: {msg}")
    if args.json:
        print(json.dumps(table, indent=1))
    else:
        print(f"{'class':<28} {'tried':>5} {'refused':>8} {'accepted':>9} {'other':>6}")
        for cls, r in table.items():
            print(f"{cls:<28} {r['tried']:>5} {r['refused']:>8} {r['accepted']:>9} {r['other']:>6}")
        tot = {k: sum(r[k] for r in table.values()) for k in ("tried", "refused", "accepted", "other")}
        print(f"{'total':<28} {tot['tried']:>5} {tot['refused']:>8} {tot['accepted']:>9} {tot['other']:>6}")
        for cls, r in table.items():
            for b in r["bad"]:
                print(f"  ! {cls}: {b}")
    return 0 if all(not r["bad"] for r in table.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
