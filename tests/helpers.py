"""Helpers shared by the tests (subprocess CLI runs, one-line error checks, the
fault-override scenario, a calibration of the benchmark's truth)."""

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from pneugen.bench.calibrate import TRUTH, excitation
from pneugen.calibration import fit as C
from pneugen.calibration.recording import synthesize
from pneugen.calibration.replay import replay
from pneugen.model.rigfile import load_rig, parse_rig
from pneugen.sim.excitation import build_excitation
from pneugen.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "nieto2011.toml"
PHYSICAL = ROOT / "models" / "nieto2011_physical.toml"


CHIRP = """name = "{name}"
[excitation]
kind = "chirp"
noise_variance = 5.0e-9
seed = {seed}
amplitude = {amplitude}
f_start = {f_start}
f_end = {f_end}
duration = {duration}
"""  # a chirp scenario file (measured on the response, the default)


def calibrate_truth(values: dict, T: float = 30.0):
    """The physical model file fitted (the default keys) on a T s record (six switches, seed 1)
    of the calibration benchmark's truth with `values` also set: (the fit, the replay of a
    second record (seed 2) on the fitted file, its replay on the file itself)."""
    text = PHYSICAL.read_text()
    truth = parse_rig(C.fitted_model_text(text, {**TRUTH, **values}))
    recs = []
    for seed in (1, 2):
        t, y, yd, m = excitation(seed, T=T, n_switch=6)
        recs.append(synthesize(truth, t, y, yd, m, noise_x=1e-5, noise_p=100.0, seed=seed))
    rig = load_rig(PHYSICAL)
    fit = C.calibrate(rig, recs[0])
    return (fit, replay(parse_rig(C.fitted_model_text(text, fit.values)), recs[1]),
            replay(rig, recs[1]))


def run_cli(*args, check=False, timeout=600, env=None):
    """Run `python -m pneugen ARGS` in a subprocess; returns CompletedProcess (text)."""
    e = dict(os.environ)
    e.update(env or {})
    cp = subprocess.run([sys.executable, "-m", "pneugen", *map(str, args)], capture_output=True,
                        text=True, timeout=timeout, cwd=ROOT, env=e)
    if check and cp.returncode != 0:
        raise AssertionError(f"pneugen {' '.join(map(str, args))} failed ({cp.returncode}):\n"
                             f"{cp.stdout}\n{cp.stderr}")
    return cp


def assert_one_line_error(cp, *fragments, code=None):
    """A clean refusal: non-zero exit, one line on stderr naming the problem, no traceback."""
    assert cp.returncode != 0, cp.stdout
    if code is not None:
        assert cp.returncode == code, (cp.returncode, cp.stderr)
    lines = [ln for ln in cp.stderr.splitlines() if ln.strip() and "warning" not in ln]
    assert len(lines) == 1, cp.stderr
    assert "Traceback" not in cp.stderr
    for frag in fragments:
        assert frag in lines[0], (frag, lines[0])


# the fault-override tests (test_codegen, test_firmware): the valves forced to the safe
# configuration (the narrow pipe) from OVERRIDE_AT for OVERRIDE_SAMPLES samples, 3 s into a
# 4.5 Hz tone (the wide pipe's side of f_tr), measured as the board does
OVERRIDE_AT = 6000
OVERRIDE_SAMPLES = 250


def override_excitation(rig, tmp_path, seconds: float = 9.0):
    """fig8 (the board's configuration) shortened: 3 mm at 2 Hz for 3 s, then 1.5 mm at 4.5 Hz."""
    text = (ROOT / "models" / "scenarios" / "fig8.toml").read_text()
    head, s1, s2, _ = text.split("[[excitation.segment]]")
    loop = text[text.index("[loop]"):]
    text = "[[excitation.segment]]".join(
        [head, s1.replace("duration = 10.0", "duration = 3.0"),
         s2.replace("duration = 10.0", "duration = 7.0")]) + "\n" + loop
    p = tmp_path / "fig8_wide.toml"
    p.write_text(text)
    ex = build_excitation(load_scenario(p), rig, rig.estimator.sample_rate)
    n = int(round(seconds * rig.estimator.sample_rate))
    return dataclasses.replace(ex, t=ex.t[:n], y=ex.y[:n], yd=ex.yd[:n], noise=ex.noise[:n],
                               f_true=ex.f_true[:n])


def after_override(r, end: int, seconds: float = 2.0) -> dict:
    """Valve moves and the estimate's relative error in the `seconds` after sample `end` (the
    override's end) of a loop result."""
    sel = slice(end, end + int(round(seconds / (r.t[1] - r.t[0]))))
    err = np.abs(r.f_hat[sel] / r.f_true[sel] - 1)
    return {"moves": int(np.count_nonzero(np.diff(r.pipe[sel]) != 0)),
            "f_err_max": float(err.max()), "f_err_mean": float(err.mean()),
            "rms_x_mm": float(1e3 * np.sqrt(np.mean(r.x[sel] ** 2)))}
