"""`pneugen flash`: check a firmware image offline, then program and verify it.

Before any probe is touched, the image must be (`check_image`):
- an ELF32 little-endian ARM executable built for a Cortex-M4 with the single-precision FPU
  (.ARM.attributes: v7E-M, VFPv4-D16, hard-float ABI);
- loaded only inside the STM32F405/F407's flash (0x08000000, 1 MB), with every uninitialised
  section in its SRAM (0x20000000, 128 KB);
- a vector table at the start of flash whose initial stack pointer is in RAM and whose reset
  vector is a Thumb address in flash (and is Reset_Handler);
- the board build (not the PIL image, whose semihosting would lock the CPU without a debugger);
- built from this model file and from the committed generated/: the hashes in its .pneugen_id
  section equal sha256(model file) and `build.generated_hash(generated/)`; a stale image is
  refused with both hashes.
Then openocd (Debian; target/stm32f4x.cfg covers the F405/F407) checks its configuration
offline (`-c shutdown`), and programs with `program ELF verify reset exit`. pyocd 0.46 has no
built-in STM32F405/F407 target (it needs a CMSIS pack that cannot be downloaded here), so
`--tool pyocd` is refused unless pyocd is installed and knows the target.
"""

from __future__ import annotations

import hashlib
import io
import struct
import subprocess
import warnings
from dataclasses import dataclass
from pathlib import Path

from ..errors import PneugenError, ToolMissingError
from ..model.rigfile import Rig
from ..toolchain import GENERATED, tool
from ..util import read_input
from .build import BUILD, generated_hash

FLASH = (0x08000000, 0x08000000 + 1024 * 1024)
RAM = (0x20000000, 0x20000000 + 128 * 1024)
PROBES = {"stlink": "interface/stlink.cfg", "cmsis-dap": "interface/cmsis-dap.cfg"}
TARGET_CFG = "target/stm32f4x.cfg"
ID_MAGIC = b"PNEUGEN-ID-1"
MAX_IMAGE_BYTES = 16 * 2**20  # an image larger than this cannot be an STM32F4 firmware


class ImageError(PneugenError):
    """The image must not be flashed."""


@dataclass
class ImageInfo:
    entry: int
    initial_sp: int
    reset_vector: int
    model_sha256: str
    generated_sha256: str
    build: str
    sample_rate_hz: int
    load_segments: list
    digest_checked: bool = False  # the image matches the digest its build wrote beside it


def _cstr(b: bytes) -> str:
    return b.split(b"\0", 1)[0].decode(errors="replace")


def read_image(elf: Path) -> ImageInfo:
    """Parse and check the image's structure (everything but the hashes). A truncated or
    corrupt file is an ImageError, whichever part of the ELF it breaks."""
    from elftools.common.exceptions import ELFError
    from elftools.elf.elffile import ELFFile

    elf = Path(elf)
    if not elf.is_file():
        raise ImageError(f"{elf}: no such image (run `pneugen firmware build`)")
    data = read_input(elf, MAX_IMAGE_BYTES, "firmware image", ImageError)
    try:
        e = ELFFile(io.BytesIO(data))
    except (ELFError, struct.error, ValueError) as exc:
        raise ImageError(f"{elf}: not an ELF file ({str(exc)[:80]})") from None
    try:
        return _structure(e, elf)
    except ImageError:
        raise
    except (ELFError, struct.error, ValueError, KeyError, IndexError, TypeError,
            AttributeError, UnicodeDecodeError, OverflowError) as exc:
        raise ImageError(f"{elf}: not a readable ELF image (truncated or corrupt: "
                         f"{type(exc).__name__}: {str(exc)[:80]})") from None


def _structure(e, elf: Path) -> ImageInfo:
    if e.elfclass != 32 or not e.little_endian:
        raise ImageError(f"{elf}: ELF{e.elfclass} {'little' if e.little_endian else 'big'}-"
                         "endian: the STM32F4 needs ELF32 little-endian")
    if e["e_machine"] != "EM_ARM":
        raise ImageError(f"{elf}: built for {e['e_machine']}, not ARM")
    if e["e_type"] != "ET_EXEC":
        raise ImageError(f"{elf}: {e['e_type']}: not an executable image")
    _check_attributes(e, elf)
    loads = _load_segments(e, elf)
    sp, rv = _vector_table(e, elf)
    model, gen, build, rate = _identity(e, elf)
    return ImageInfo(e["e_entry"], sp, rv, model, gen, build, rate, loads)


def _load_segments(e, elf: Path) -> list:
    loads = []
    for seg in e.iter_segments():
        if seg["p_type"] != "PT_LOAD" or seg["p_memsz"] == 0:
            continue
        lo, fsz, msz = seg["p_paddr"], seg["p_filesz"], seg["p_memsz"]
        if fsz and not (FLASH[0] <= lo and lo + fsz <= FLASH[1]):
            raise ImageError(f"{elf}: a load segment at 0x{lo:08x} (+{fsz} B) lies outside the "
                             f"STM32F4's flash 0x{FLASH[0]:08x}-0x{FLASH[1]:08x}")
        va = seg["p_vaddr"]
        if not fsz and not (RAM[0] <= va and va + msz <= RAM[1]):
            raise ImageError(f"{elf}: an uninitialised segment at 0x{va:08x} lies outside "
                             "the STM32F4's SRAM")
        loads.append((lo, fsz, msz))
    if not loads:
        raise ImageError(f"{elf}: no load segment")
    start = min((lo for lo, f, _ in loads if f), default=None)
    if start != FLASH[0]:
        raise ImageError(f"{elf}: the image starts at {start if start is None else hex(start)}: "
                         f"the vector table must be at the start of flash (0x{FLASH[0]:08x})")
    return loads


def _vector_table(e, elf: Path) -> tuple[int, int]:
    vt = e.get_section_by_name(".isr_vector")
    if vt is None or vt["sh_addr"] != FLASH[0] or vt["sh_size"] < 8:
        raise ImageError(f"{elf}: no vector table (.isr_vector) at 0x{FLASH[0]:08x}")
    words = vt.data()
    if len(words) < 8:
        raise ImageError(f"{elf}: the vector table is truncated")
    sp = int.from_bytes(words[0:4], "little")
    rv = int.from_bytes(words[4:8], "little")
    if not RAM[0] < sp <= RAM[1]:
        raise ImageError(f"{elf}: initial stack pointer 0x{sp:08x} is not in SRAM")
    if not rv & 1:
        raise ImageError(f"{elf}: reset vector 0x{rv:08x} is not a Thumb address (bit 0 clear)")
    if not FLASH[0] <= (rv & ~1) < FLASH[1]:
        raise ImageError(f"{elf}: reset vector 0x{rv:08x} is not in flash")
    st = e.get_section_by_name(".symtab")
    if st is not None:
        rh = [s for s in st.iter_symbols() if s.name == "Reset_Handler"]
        if rh and (rh[0]["st_value"] & ~1) != (rv & ~1):
            raise ImageError(f"{elf}: the reset vector 0x{rv:08x} is not Reset_Handler")
    return sp, rv


def _identity(e, elf: Path) -> tuple[str, str, str, int]:
    ids = e.get_section_by_name(".pneugen_id")
    if ids is None:
        raise ImageError(f"{elf}: no .pneugen_id section: not a pneugen firmware image")
    d = ids.data()
    if not d.startswith(ID_MAGIC):
        raise ImageError(f"{elf}: the .pneugen_id section has no {ID_MAGIC.decode()} magic")
    off = 162 + (-162 % 4)
    if len(d) < off + 4:
        raise ImageError(f"{elf}: the .pneugen_id section is truncated")
    model, gen = _cstr(d[16:81]), _cstr(d[81:146])
    build = _cstr(d[146:162])
    return model, gen, build, int.from_bytes(d[off:off + 4], "little")


def _check_attributes(e, elf: Path) -> None:
    sec = e.get_section_by_name(".ARM.attributes")
    if sec is None:
        raise ImageError(f"{elf}: no .ARM.attributes: cannot tell which CPU it was built for")
    tags = {}
    for sub in sec.iter_subsections():
        for subsub in sub.iter_subsubsections():
            for a in subsub.iter_attributes():
                tags[a.tag] = a.value
    arch = tags.get("TAG_CPU_ARCH")
    if arch != 13:  # v7E-M
        raise ImageError(f"{elf}: built for CPU architecture {arch!r} "
                         f"({tags.get('TAG_CPU_NAME', '?')}), not ARMv7E-M (Cortex-M4)")
    fp = tags.get("TAG_FP_ARCH")
    if fp not in (5, 6):  # VFPv4, VFPv4-D16 (the M4's FPv4-SP); 0: none, 7/8: ARMv8 (an M7/M33)
        raise ImageError(f"{elf}: FP architecture {fp!r}: not the Cortex-M4's FPv4 "
                         "(-mfpu=fpv4-sp-d16)")
    if tags.get("TAG_ABI_VFP_ARGS", 0) != 1:
        raise ImageError(f"{elf}: not the hard-float ABI (-mfloat-abi=hard)")


def check_digest(elf: Path) -> bool:
    """The image against the digest `pneugen firmware build` wrote beside it (<elf>.sha256):
    True when it matches, False when there is none; an image changed since (a flipped byte in
    its code, which no structural check sees) is refused."""
    elf = Path(elf)
    rec = elf.with_name(elf.name + ".sha256")
    if not rec.is_file():
        return False
    want = read_input(rec, 4096, "image digest", ImageError).decode(errors="replace").split()[:1]
    have = hashlib.sha256(read_input(elf, MAX_IMAGE_BYTES, "firmware image", ImageError)).hexdigest()
    if want != [have]:
        raise ImageError(f"{elf} changed since `pneugen firmware build` wrote it (sha256 "
                         f"{have[:16]}..., the build recorded {(want or ['none'])[0][:16]}...): "
                         f"rebuild it")
    return True


def check_image(elf: Path, rig: Rig, gen_dir: Path = GENERATED) -> ImageInfo:
    info = read_image(elf)
    info.digest_checked = check_digest(elf)
    if info.build != "rig":
        raise ImageError(f"{elf}: a {info.build!r} image (semihosting, for QEMU): flash "
                         f"{BUILD / 'pneugen-rig.elf'}")
    if info.model_sha256 != rig.sha256:
        raise ImageError(f"{elf} is stale: built from model sha256 {info.model_sha256}, "
                         f"{rig.source} is {rig.sha256} (rebuild: pneugen firmware build)")
    g = generated_hash(gen_dir)
    if info.generated_sha256 != g:
        raise ImageError(f"{elf} is stale: built from generated/ sha256 {info.generated_sha256}, "
                         f"{gen_dir} is {g} (rebuild: pneugen firmware build)")
    if info.sample_rate_hz != round(rig.estimator.sample_rate):
        raise ImageError(f"{elf}: runs at {info.sample_rate_hz} Hz, the model at "
                         f"{rig.estimator.sample_rate:g} Hz")
    return info


def openocd_command(probe: str, *commands: str) -> list[str]:
    if probe not in PROBES:
        raise PneugenError(f"probe {probe!r}: must be one of {', '.join(PROBES)}")
    cmd = [tool("openocd", "openocd"), "-f", PROBES[probe], "-f", TARGET_CFG]
    for c in commands:
        cmd += ["-c", c]
    return cmd


def _last_error(text: str) -> str:
    errs = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("Error")]
    return errs[0] if errs else (text.strip().splitlines() or ["no output"])[-1]


def validate_openocd_config(probe: str) -> None:
    """Parse the openocd configuration without a probe (`-c shutdown`)."""
    cp = subprocess.run(openocd_command(probe, "shutdown"), capture_output=True, text=True,
                        timeout=60)
    if cp.returncode != 0:
        raise PneugenError(f"openocd configuration for {probe} + {TARGET_CFG} does not parse: "
                           f"{_last_error(cp.stderr + cp.stdout)}")


def flash(elf: Path, rig: Rig, probe: str = "stlink", tool_name: str = "openocd",
          gen_dir: Path = GENERATED) -> str:
    """Check, then program and verify; returns what was done (one line)."""
    if tool_name not in ("openocd", "pyocd"):
        raise PneugenError(f"--tool {tool_name!r}: must be openocd or pyocd")
    info = check_image(elf, rig, gen_dir)
    if not info.digest_checked:
        warnings.warn(f"{elf}: no build digest beside it ({Path(elf).name}.sha256): its bytes "
                      f"cannot be checked against the build (structure and hashes were)")
    if tool_name == "pyocd":
        try:
            import pyocd  # noqa: F401
        except ImportError:
            raise ToolMissingError("pyocd is not installed (pip install pyocd), and pyocd 0.46 "
                                   "has no built-in STM32F405/F407 target (it needs a CMSIS "
                                   "pack): use --tool openocd") from None
        from pyocd.core.helpers import ConnectHelper

        session = ConnectHelper.session_with_chosen_probe(blocking=False)
        if session is None:
            raise PneugenError("no debug probe found (pyocd): connect the probe and retry")
        raise PneugenError("pyocd found a probe but has no built-in STM32F405/F407 target: "
                           "use --tool openocd")
    validate_openocd_config(probe)
    cp = subprocess.run(openocd_command(probe, f"program {Path(elf).resolve()} verify reset exit"),
                        capture_output=True, text=True, timeout=300)
    out = cp.stderr + cp.stdout
    if cp.returncode != 0:
        err = _last_error(out)
        if "open failed" in err or "unable to find" in err or "No device" in err:
            raise PneugenError(f"no {probe} probe found ({err}): connect it and retry; the image "
                               f"{elf} passed every check")
        raise PneugenError(f"openocd failed to program {elf}: {err}")
    return (f"programmed and verified {elf} (model {info.model_sha256[:16]}..., generated "
            f"{info.generated_sha256[:16]}...) with openocd and {probe}")
