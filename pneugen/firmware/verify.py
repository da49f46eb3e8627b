"""The whole chain on one scenario: Python reference, generated C on the host (SIL), firmware in
QEMU (PIL), and the valve commands they give at every sample.

All three start from the same quantised static reading (`identify.mass.startup_rig` /
`pneugen_init_counts`) and see the same ADC counts. Expected: PIL and SIL bit-identical (the same
float C, -ffp-contract=off on both); SIL (float) and the Python reference (double) the same pipe
at every sample except within a few samples of a switch the float estimate reaches a hysteresis
edge earlier or later (none on the paper's scenarios).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..model.rigfile import Rig


def verify_chain(rig: Rig, scenario: Path, elf: Path, seconds: float | None = None) -> dict:
    from ..codegen.sil import CController
    from ..identify.mass import startup_rig
    from ..sim.excitation import build_excitation
    from ..sim.loop import run_closed
    from ..sim.scenario import load_scenario
    from .pil import run_pil

    sc = load_scenario(scenario)
    ex = build_excitation(sc, rig, rig.estimator.sample_rate)
    if seconds is not None:
        n = min(len(ex.t), int(round(seconds * rig.estimator.sample_rate)))
        ex = dataclasses.replace(ex, t=ex.t[:n], y=ex.y[:n], yd=ex.yd[:n], noise=ex.noise[:n],
                                 f_true=ex.f_true[:n])
    meas = sc.file.loop.measured
    py = run_closed(rig, ex, meas, False, startup_rig(rig), design_rig=rig)
    sil = CController(rig, "float").loop(ex, meas)
    pil = run_pil(rig, ex, meas, elf)
    p = pil.result
    diff_ps = np.flatnonzero(p.pipe != sil.pipe)
    diff_sy = np.flatnonzero(sil.pipe != py.pipe)
    return {
        "scenario": sc.name, "samples": len(ex.t),
        "pil_sil_same_pipe_every_sample": diff_ps.size == 0,
        "pil_sil_f_hat_bit_identical": bool(np.array_equal(p.f_hat, sil.f_hat)),
        "sil_python_same_pipe_every_sample": diff_sy.size == 0,
        "first_difference_pil_sil": None if diff_ps.size == 0 else float(ex.t[diff_ps[0]]),
        "first_difference_sil_python": None if diff_sy.size == 0 else float(ex.t[diff_sy[0]]),
        "switch_times": {"python": py.switch_times(), "sil": sil.switch_times(),
                         "pil": p.switch_times()},
        "rms_x": {"python": float(np.sqrt(np.mean(py.x ** 2))),
                  "sil": float(np.sqrt(np.mean(sil.x ** 2))),
                  "pil": float(np.sqrt(np.mean(p.x ** 2)))},
        "instructions_per_step": {"median": int(np.median(pil.instructions)),
                                  "max": int(pil.instructions.max())},
        "pil_samples_per_second": pil.samples_per_second,
    }


def format_chain(v: dict) -> str:
    ok = v["pil_sil_same_pipe_every_sample"] and v["sil_python_same_pipe_every_sample"]
    st = v["switch_times"]
    return "\n".join([
        f"{'PASS' if ok else 'FAIL'}  {v['scenario']} ({v['samples']} samples): the same valve "
        f"command at every sample in Python, SIL and PIL"
        + ("" if ok else f" (first difference PIL/SIL {v['first_difference_pil_sil']}, "
                         f"SIL/Python {v['first_difference_sil_python']})"),
        f"{'PASS' if v['pil_sil_f_hat_bit_identical'] else 'FAIL'}  PIL and SIL frequency "
        f"estimates bit-identical",
        f"      switch times (s): Python {st['python']}, SIL {st['sil']}, PIL {st['pil']}",
        f"      PIL: {v['pil_samples_per_second']:.0f} samples/s, instructions per step median "
        f"{v['instructions_per_step']['median']}, max {v['instructions_per_step']['max']}"])
