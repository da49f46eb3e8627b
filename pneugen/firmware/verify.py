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

from ..codegen.sil import CController
from ..config.timing import samples
from ..identify.mass import startup_rig
from ..model.rigfile import Rig
from ..sim.excitation import build_excitation
from ..sim.loop import c_rig, run_closed
from ..sim.scenario import load_scenario
from .build import pil_image
from .pil import run_pil


def verify_chain(rig: Rig, scenario: Path, elf: Path, seconds: float | None = None) -> dict:
    """elf: the PIL image of the model file (used where the scenario measures the response)."""
    sc = load_scenario(scenario)
    ex = build_excitation(sc, rig, rig.estimator.sample_rate)
    if seconds is not None:
        n = min(len(ex.t), samples(seconds, rig.estimator.sample_rate))
        ex = dataclasses.replace(ex, t=ex.t[:n], y=ex.y[:n], yd=ex.yd[:n], noise=ex.noise[:n],
                                 f_true=ex.f_true[:n])
    meas = sc.file.loop.measured
    # the generated C of the model file runs what the Python loop runs: on the board's
    # configuration the front end of [estimator] source (with "observer": the base-motion
    # observer, `control.board`); a scenario that measures the excitation estimates from that
    # channel, in Python and in the C and the image built for it (`sim.loop.c_rig`)
    cr = c_rig(rig, meas)
    py = run_closed(rig, ex, meas, False, startup_rig(rig), design_rig=rig)
    sil = CController(cr, "float").loop(ex, meas)
    sil_d = CController(cr, "double").loop(ex, meas)
    pil = run_pil(cr, ex, meas, elf if cr is rig else pil_image(cr))
    p = pil.result
    diff_ps = np.flatnonzero(p.pipe != sil.pipe)
    diff_dy = np.flatnonzero(sil_d.pipe != py.pipe)
    diff_sy = np.flatnonzero(sil.pipe != py.pipe)

    def rms(r):
        return float(np.sqrt(np.mean(r.x ** 2)))

    return {
        "scenario": sc.name, "samples": len(ex.t),
        # the same float code on the target and on the host: identical decisions
        "pil_sil_same_pipe_every_sample": diff_ps.size == 0,
        "pil_sil_f_hat_bit_identical": bool(np.array_equal(p.f_hat, sil.f_hat)),
        # the double C is the CasADi reference, operation for operation
        "sil_double_python_same_pipe_every_sample": diff_dy.size == 0,
        # float against double: a decision law may flip a near-tie differently (reported)
        "sil_python_same_pipe_every_sample": diff_sy.size == 0,
        "first_difference_pil_sil": None if diff_ps.size == 0 else float(ex.t[diff_ps[0]]),
        "first_difference_sil_python": None if diff_sy.size == 0 else float(ex.t[diff_sy[0]]),
        "switch_times": {"python": py.switch_times(), "sil": sil.switch_times(),
                         "pil": p.switch_times()},
        "rms_x": {"python": rms(py), "sil": rms(sil), "pil": rms(p)},
        "peak_x": {"python": float(np.max(np.abs(py.x))), "pil": float(np.max(np.abs(p.x)))},
        "instructions_per_step": {"median": int(np.median(pil.instructions)),
                                  "max": int(pil.instructions.max())},
        "pil_samples_per_second": pil.samples_per_second,
    }


def format_chain(v: dict) -> str:
    ok = v["pil_sil_same_pipe_every_sample"] and v["sil_double_python_same_pipe_every_sample"]
    st = v["switch_times"]
    same = v["sil_python_same_pipe_every_sample"]
    r = v["rms_x"]
    return "\n".join([
        f"{'PASS' if ok else 'FAIL'}  {v['scenario']} ({v['samples']} samples): the same valve "
        f"command at every sample in PIL and float SIL, and in double SIL and Python"
        + ("" if ok else f" (first difference PIL/SIL {v['first_difference_pil_sil']})"),
        "      float against double: "
        + ("the same command at every sample" if same else
           f"first different command at {v['first_difference_sil_python']} s; "
           f"{len(st['pil'])} against {len(st['python'])} moves, rms x {r['pil'] * 1e3:.4f} "
           f"against {r['python'] * 1e3:.4f} mm"),
        f"{'PASS' if v['pil_sil_f_hat_bit_identical'] else 'FAIL'}  PIL and SIL frequency "
        f"estimates bit-identical",
        f"      valve moves: Python {len(st['python'])}, SIL {len(st['sil'])}, PIL "
        f"{len(st['pil'])}; the first at (s) " + ", ".join(
            f"{k} {v[0] if v else '-'}" for k, v in (("Python", st["python"]), ("SIL", st["sil"]),
                                                      ("PIL", st["pil"]))),
        f"      PIL: {v['pil_samples_per_second']:.0f} samples/s, instructions per step median "
        f"{v['instructions_per_step']['median']}, max {v['instructions_per_step']['max']}"])
