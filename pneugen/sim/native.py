"""Native evaluation of a numeric CasADi Function: generated to C, compiled once per content.

`native(fn)` generates fn's C (casadi_real double), compiles it with the host gcc into a shared
library cached under build/native/<hash of the C>/ and loads it with `casadi.external`. The
flags keep IEEE arithmetic (`-O1 -ffp-contract=off`: no fused multiply-adds, no fast-math), so
the library computes the same operations as CasADi's virtual machine: the results agree to
round-off (about 1e-14 relative over a 3 s run, tests/test_physical_plant.py). Double only: `casadi.external` on a
float build crashes the process (docs/codegen.md, toolchain facts).

No host gcc, PNEUGEN_NATIVE=0 in the environment, or a cache folder that cannot be created:
None, and callers keep the virtual machine. A compiler that fails is a one-line PneugenError
(`toolchain.run`).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

import casadi as ca

from ..toolchain import BUILD, run

FLAGS = ["-O1", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared", "-w"]
CACHE = BUILD / "native"


def enabled() -> bool:
    return os.environ.get("PNEUGEN_NATIVE", "1") != "0" and shutil.which("gcc") is not None


def native(fn: ca.Function, cache: Path | None = None) -> ca.Function | None:
    """fn compiled to a host shared library (cached), loaded as a casadi.external; None when
    native evaluation is off or no gcc is installed."""
    if not enabled():
        return None
    opts = {"casadi_real": "double", "casadi_int": "long long int", "with_header": False,
            "verbose": False}
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", opts)
        cg.add(fn)
        cg.generate(tmp + os.sep)
        src = Path(tmp) / f"{name}.c"
        key = hashlib.sha256(src.read_bytes() + " ".join(FLAGS).encode()).hexdigest()[:16]
        out = Path(cache or CACHE) / key / f"lib{name}.so"
        if not out.exists():
            try:
                out.parent.mkdir(parents=True, exist_ok=True)
            except OSError:  # e.g. an installed, read-only tree: stay in the virtual machine
                return None
            part = out.with_name(f"{out.name}.{os.getpid()}.tmp")
            run([shutil.which("gcc"), *FLAGS, str(src), "-lm", "-o", str(part)],
                f"compiling {name} (sim.native)")
            os.replace(part, out)  # atomic: a parallel process sees all of it or nothing
    return ca.external(name, str(out))
