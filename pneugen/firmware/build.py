"""`pneugen firmware build`: the rig controller's images from generated/ and firmware/.

    firmware/build/pneugen-rig.elf   the real board (hal_stm32f4.c; no semihosting)
    firmware/build/pneugen-pil.elf   QEMU netduinoplus2 (hal_pil.c: semihosting pipes)

Both compile the same sources above the HAL (startup.c, main.c, app.c, fw_id.c, the C API and
the committed generated C) with the same flags, for Cortex-M4F (-mfpu=fpv4-sp-d16, hard float),
-O2 -flto (the generated pieces inline into the C API's step: 1,280 instead of 1,590
instructions per sample), -ffp-contract=off (bit-identical to the host SIL build),
-fno-math-errno (sqrtf is one instruction). Three generated files are compiled -Os
(`FILE_OPT`):
- the law's step (pneugen_controller.c, one straight block of ~1,800 float operations): at -O2
  its code is a quarter longer (more spills and branches); -Os runs ~220 fewer instructions
  per sample (PIL) and is 2.5 KiB smaller;
- the estimator and the board front end (pneugen_estimator.c): -Os saves 1,630 B of flash
  and costs ~120 instructions per sample (6,961 -> 7,081 harmonic, 7,612 -> 7,748 chirp, PIL
  max). With the observer's nonlinear prediction the image was 33,780 B at -O2, over the
  32 KiB budget; -O1 there is larger and slower, -Os on main.c or the C API saves less;
- the start-up reading (pneugen_init.c, run once): 412 B.
Stack depth is then measured on the linked binary (`firmware.report`), which sees what LTO
inlined. The image embeds the model file's sha256 and a sha256 of the committed generated/
(`generated_hash`), which `pneugen flash` checks. A stale generated/ is refused before building.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..codegen.generate import check, model_sources
from ..config.timing import Timing
from ..errors import ModelFileError, PneugenError
from ..model.rigfile import Rig
from ..toolchain import API_DIR, FIRMWARE_DIR, GENERATED, M4_FLAGS, WARN, run, tool

FW_DIR = FIRMWARE_DIR
SRC = FW_DIR / "src"
BUILD = FW_DIR / "build"
LDSCRIPT = SRC / "stm32f405.ld"
COMMON = ("startup.c", "main.c", "app.c", "fw_id.c")
HAL = {"rig": ("hal_stm32f4.c",), "pil": ("hal_pil.c",)}
OPT = ["-O2", "-flto", "-ffp-contract=off", "-fno-math-errno"]
# per source file (stem): replaces -O2 (the module docstring: what each saves and costs)
FILE_OPT = {"pneugen_controller": "-Os", "pneugen_estimator": "-Os", "pneugen_init": "-Os"}
CFLAGS = ["-std=c99", *OPT, "-ffunction-sections", "-fdata-sections", "-g", *WARN, *M4_FLAGS]
LDFLAGS = list(OPT)
TIMER_HZ = 84_000_000  # TIM2's clock on the board (APB1 x 2)


@dataclass
class Image:
    kind: str
    elf: Path
    map: Path
    objects: Path
    memory_usage: str
    generated_sha256: str
    model_sha256: str


def generated_hash(gen_dir: Path = GENERATED) -> str:
    """sha256 over the generated sources (file names and contents, sorted by name)."""
    h = hashlib.sha256()
    files = sorted(p for p in Path(gen_dir).iterdir() if p.suffix in (".c", ".h"))
    if not files:
        raise PneugenError(f"{gen_dir}: no generated sources (run pneugen generate)")
    for p in files:
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def validate(rig: Rig) -> None:
    """What the firmware needs from the model file, refused in one line otherwise."""
    s, fs = rig.file.sensors, rig.estimator.sample_rate
    if not 1 <= s.lvdt_bits <= 16:
        raise ModelFileError(f"{rig.source}: [sensors] lvdt_bits = {s.lvdt_bits}: the firmware "
                             "reads the LVDT with the STM32's 12-bit ADC, oversampled to 1..16 bits")
    if not 1 <= s.pressure_bits <= 12:
        raise ModelFileError(f"{rig.source}: [sensors] pressure_bits = {s.pressure_bits}: the "
                             "STM32's ADC gives 1..12 bits")
    if abs(fs - round(fs)) > 1e-9 or TIMER_HZ % round(fs):
        raise ModelFileError(f"{rig.source}: [estimator] sample_rate = {fs:g} Hz: the board's "
                             f"timer ({TIMER_HZ / 1e6:g} MHz) needs an integer divisor")
    n = Timing.of(rig).startup
    if n * 2**s.lvdt_bits >= 2**24:
        raise ModelFileError(f"{rig.source}: [firmware] startup_time = "
                             f"{rig.file.firmware.startup_time:g} s: {n} readings of "
                             f"{s.lvdt_bits} bits overflow float32's exact integers (2^24)")


def build_image(rig: Rig, kind: str, gen_dir: Path = GENERATED, out_dir: Path = BUILD,
                check_generated: bool = True) -> Image:
    """Compile and link one image (kind "rig" or "pil") into out_dir (atomically)."""
    if kind not in HAL:
        raise PneugenError(f"firmware kind {kind!r}: must be 'rig' or 'pil'")
    validate(rig)
    gen_dir = Path(gen_dir)
    if check_generated:
        diff = check(rig, gen_dir)
        if diff:
            raise PneugenError(f"{gen_dir} is stale for {rig.source}: run `pneugen generate` "
                               "first (the image must be built from the current model)")
    cc = tool("arm-none-eabi-gcc", "gcc-arm-none-eabi")
    gsha = generated_hash(gen_dir)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    objs_final = out_dir / f"obj-{kind}"
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        tmp = Path(tmp)
        objs = tmp / f"obj-{kind}"
        objs.mkdir()
        sources = [*(sorted(gen_dir.glob("*.c"))), API_DIR / "pneugen.c",
                   *(SRC / f for f in COMMON + HAL[kind])]
        defs = [f'-DPNEUGEN_GENERATED_SHA256="{gsha}"', f'-DPNEUGEN_BUILD_KIND="{kind}"']
        ofiles = []
        for c in sources:
            o = objs / (c.stem + ".o")
            fl = [FILE_OPT.get(c.stem, f) if f == "-O2" else f for f in CFLAGS]
            run([cc, *fl, *defs, f"-I{gen_dir}", f"-I{API_DIR}", f"-I{SRC}", "-c", str(c),
                 "-o", str(o)], f"compiling {c.name} for the {kind} image")
            ofiles.append(str(o))
        elf = tmp / f"pneugen-{kind}.elf"
        mp = tmp / f"pneugen-{kind}.map"
        usage = run([cc, *M4_FLAGS, *LDFLAGS, "-nostartfiles", "-nostdlib", f"-T{LDSCRIPT}",
                     "-Wl,--gc-sections", f"-Wl,-Map={mp}", "-Wl,--print-memory-usage",
                     *ofiles, "-lm", "-lc", "-lgcc", "-o", str(elf)], f"linking the {kind} image")
        if objs_final.exists():
            shutil.rmtree(objs_final)
        os.replace(objs, objs_final)
        digest = tmp / (elf.name + ".sha256")
        digest.write_text(f"{hashlib.sha256(elf.read_bytes()).hexdigest()}  {elf.name}\n")
        for p in (elf, mp, digest):
            os.replace(p, out_dir / p.name)
    return Image(kind, out_dir / elf.name, out_dir / mp.name, objs_final, usage, gsha, rig.sha256)


def pil_image(rig: Rig) -> Path:
    """The PIL image of this model: firmware/build/pneugen-pil.elf when generated/ is this
    model's (`pneugen firmware build`), else built once from the model's own generated sources
    (build/gen/<model sha>-<generator sha>/firmware/)."""
    gen = model_sources(rig)
    if gen == GENERATED:
        return BUILD / "pneugen-pil.elf"
    elf = gen / "firmware" / "pneugen-pil.elf"
    if not elf.exists():
        build_image(rig, "pil", gen, gen / "firmware", check_generated=False)
    return elf


def build_all(rig: Rig, gen_dir: Path = GENERATED, out_dir: Path = BUILD) -> dict[str, Image]:
    return {k: build_image(rig, k, gen_dir, out_dir) for k in ("rig", "pil")}
