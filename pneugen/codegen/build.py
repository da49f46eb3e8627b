"""Compile the generated C: host shared libraries for SIL (float and double) and Cortex-M4 objects.

Host SIL libraries (cached under build/sil/<hash>/):
- float: the committed float-clean sources in generated/ + the C API + the SIL driver;
- double: the same functions generated again with casadi_real = double (not float-cleaned) +
  the same C API, the reference build;
the closed loop's rig side is the harness (`sim.harness`) generated in double, host only, in a
library of its own (`harness_library`: one per plant, valve delay and measured channel).

Flags: -std=c99 -O2 -Wall -Wextra -Werror -Wdouble-promotion -Wfloat-conversion, and
-ffp-contract=off everywhere results are compared bit for bit (no fused multiply-adds).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

import casadi as ca

from ..errors import PneugenError
from ..model.rigfile import Rig
from ..sim.harness import Harness
from ..toolchain import API_DIR, BUILD, HOST_FLAGS, M4_FLAGS, WARN, run, tool
from .generate import CodegenConfig, emit, model_sources

CSRC = Path(__file__).resolve().parent / "csrc"
GENERATED_C = ("pneugen_estimator.c", "pneugen_controller.c", "pneugen_init.c")


def harness_library(hs: Harness, cache: Path | None = None) -> Path:
    """The harness's sense and advance (`sim.harness`) as double C in a host shared library
    (cached under build/sil/harness/<hash>/); the SIL driver calls them through pointers."""
    cc = tool("gcc", "gcc")
    opts = {"casadi_real": "double", "casadi_int": "int", "with_header": True, "with_mem": False,
            "with_export": False, "include_math": True, "prefix": "pneugen_harness_",
            "verbose": False}
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("pneugen_harness.c", opts)
        cg.add(hs.sense)
        cg.add(hs.advance)
        cg.generate(tmp + os.sep)
        c = Path(tmp) / "pneugen_harness.c"
        out = Path(cache or BUILD / "sil" / "harness") / _key(c.read_bytes()) / \
            "libpneugen_harness.so"
        if out.exists():
            return out
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp_so = out.with_suffix(".so.tmp")
        run([cc, "-std=c99", "-O3", "-march=native", "-ffp-contract=off", "-fPIC", "-shared", "-w",
             str(c), "-lm", "-o", str(tmp_so)], "compiling the harness")
        os.replace(tmp_so, out)
        return out


def _key(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else str(p).encode())
    return h.hexdigest()[:16]


def sil_library(rig: Rig, real: str = "float", gen_dir: Path | None = None,
                cache: Path | None = None) -> Path:
    """Build (or reuse) the host SIL shared library; returns its path. gen_dir: the float
    sources (default: this model's, `generate.model_sources`)."""
    cc = tool("gcc", "gcc")
    cache = Path(cache or BUILD / "sil")
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp)
        if real == "float":
            gen = Path(gen_dir) if gen_dir is not None else model_sources(rig)
            if not all((gen / f).exists() for f in GENERATED_C):
                raise PneugenError(f"{gen}: the generated sources are missing (run pneugen generate)")
            for f in gen.iterdir():
                if f.suffix in (".c", ".h"):
                    shutil.copy(f, src / f.name)
        else:
            emit(rig, src, CodegenConfig(real="double"))
        files = sorted(p for p in src.iterdir() if p.suffix in (".c", ".h"))
        key = _key(real, *[p.read_bytes() for p in files],
                   *[p.read_bytes() for p in sorted(API_DIR.glob("*"))],
                   (CSRC / "sil_driver.c").read_bytes(), " ".join(HOST_FLAGS))
        out = cache / key / f"libpneugen_{real}.so"
        if out.exists():
            return out
        out.parent.mkdir(parents=True, exist_ok=True)
        objs = []
        for c in [*(src / g for g in GENERATED_C), API_DIR / "pneugen.c", CSRC / "sil_driver.c"]:
            o = src / (c.stem + ".o")
            flags = HOST_FLAGS if real == "float" else [f for f in HOST_FLAGS if f != "-Wdouble-promotion"]
            run([cc, *flags, "-fPIC", f"-I{src}", f"-I{API_DIR}", "-c", str(c), "-o", str(o)],
                f"compiling {c.name} ({real})")
            objs.append(str(o))
        tmp_so = out.with_suffix(".so.tmp")
        run([cc, "-shared", *objs, "-lm", "-o", str(tmp_so)], "linking the SIL library")
        os.replace(tmp_so, out)
        return out


def m4_objects(gen_dir: Path, out_dir: Path, opt: str = "-Os") -> dict[str, Path]:
    """Cortex-M4F objects of each generated file and the C API (for size and symbol checks)."""
    cc = tool("arm-none-eabi-gcc", "gcc-arm-none-eabi")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    res = {}
    for c in [*(Path(gen_dir) / g for g in GENERATED_C), API_DIR / "pneugen.c"]:
        o = out_dir / (c.stem + ".o")
        run([cc, "-std=c99", opt, "-ffunction-sections", "-fdata-sections", *WARN, *M4_FLAGS,
             f"-I{gen_dir}", f"-I{API_DIR}", "-c", str(c), "-o", str(o)],
            f"compiling {c.name} for Cortex-M4")
        res[c.stem] = o
    return res
