"""Fuzzing the generated C and the C API under AddressSanitizer and UndefinedBehaviorSanitizer.

For one rig (and its estimator kind and valve law) the float C is generated into a build folder,
compiled with the C API and `csrc/fuzz_driver.c` using `-fsanitize=address,undefined
-fno-sanitize-recover=all`, and run for N steps of hostile input (random ADC counts, rails,
stuck and jumping sensors, spikes, any int32, random float bits, NaN and inf through the float
entry point, interleaved with clean tones). The driver checks after each step that the outputs
are finite, the configuration and its valve mask valid, and that valid implies f_min <= f_hat <=
f_max; a sanitizer report or a broken check ends the run with the step and the inputs.

    pneugen bench fuzz [--steps N] [--seed S]      every estimator kind x law of the model file
"""

from __future__ import annotations

import dataclasses
import subprocess
import tempfile
import time
from pathlib import Path

from ..errors import PneugenError
from ..model.rigfile import Rig
from ..toolchain import API_DIR, BUILD, WARN, run, tool
from .build import CSRC, GENERATED_C
from .generate import CodegenConfig, emit

SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]
DEFAULT_STEPS = 10_000_000


@dataclasses.dataclass
class FuzzResult:
    kind: str
    law: str
    steps: int
    valid_steps: int
    faults: int
    seconds: float

    def line(self) -> str:
        return (f"{self.kind:9s} {self.law:10s} {self.steps:>11,d} steps  valid {self.valid_steps:>11,d}"
                f"  faults {self.faults:>11,d}  {self.seconds:6.1f} s  ok")


def variants(rig: Rig) -> list[tuple[str, str, Rig]]:
    """(estimator kind, law, rig) for every estimator kind and valve law."""
    return [(k, law, rig.with_estimator(kind=k).with_controller(law=law))
            for k in ("harmonic", "chirp") for law in ("paper", "transient")]


def fuzz_binary(rig: Rig, out_dir: Path | None = None) -> Path:
    """Generate the rig's float C and build the sanitised fuzz driver; returns its path."""
    cc = tool("gcc", "gcc")
    out_dir = Path(out_dir or BUILD / "fuzz" / rig.sha256[:16] / f"{rig.estimator.kind}-"
                   f"{rig.file.controller.law}")
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp)
        emit(rig, src, CodegenConfig(real="float"))
        sources = [*(src / g for g in GENERATED_C), API_DIR / "pneugen.c", CSRC / "fuzz_driver.c"]
        exe = out_dir / "fuzz_driver"
        run([cc, "-std=c99", "-O1", "-g", "-ffp-contract=off", *WARN, *SANITIZE, f"-I{src}",
             f"-I{API_DIR}", *map(str, sources), "-lm", "-o", str(exe)], "building the fuzz driver")
    return exe


def fuzz(rig: Rig, steps: int = DEFAULT_STEPS, seed: int = 1) -> FuzzResult:
    """Run the sanitised driver on the rig's own estimator kind and law."""
    exe = fuzz_binary(rig)
    est = rig.estimator
    t0 = time.perf_counter()
    cp = subprocess.run([str(exe), str(steps), str(seed), repr(est.f_min), repr(est.f_max)],
                        capture_output=True, text=True,
                        env={"ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0",
                             "UBSAN_OPTIONS": "print_stacktrace=1"})
    secs = time.perf_counter() - t0
    if cp.returncode != 0:
        lines = [ln for ln in cp.stderr.splitlines() if ln.strip()]
        first = next((ln for ln in lines if "runtime error" in ln or "ERROR" in ln
                      or "failed" in ln), lines[0] if lines else f"exit {cp.returncode}")
        raise PneugenError(f"fuzz ({est.kind}, {rig.file.controller.law}): {first.strip()}")
    n, valid, faults = (int(v) for v in cp.stdout.split())
    return FuzzResult(est.kind, rig.file.controller.law, n, valid, faults, secs)


def fuzz_all(rig: Rig, steps: int = DEFAULT_STEPS, seed: int = 1, log=print) -> list[FuzzResult]:
    out = []
    for _, _, r in variants(rig):
        res = fuzz(r, steps, seed)
        log(res.line())
        out.append(res)
    return out
