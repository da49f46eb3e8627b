"""The external tools (host gcc, arm-none-eabi-gcc, QEMU, openocd, valgrind) and the project's
paths, shared by `codegen/` and `firmware/`.

A missing tool is a `ToolMissingError` (exit 3) naming the Debian package to install; a tool that
fails is a one-line `PneugenError` with the first line it printed.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from .errors import PneugenError, ToolMissingError

PKG = Path(__file__).resolve().parent
ROOT = PKG.parent
GENERATED = ROOT / "generated"  # the committed generated C
API_DIR = ROOT / "firmware" / "api"  # the hand-written C API over the generated functions
FIRMWARE_DIR = ROOT / "firmware"
BUILD = ROOT / "build"  # every build product (SIL libraries, firmware images, reports)
SCENARIOS = ROOT / "models" / "scenarios"  # the shipped scenario files

# C flags shared by every build of the generated code (host and Cortex-M4F)
WARN = ["-Wall", "-Wextra", "-Werror", "-Wdouble-promotion", "-Wfloat-conversion"]
HOST_FLAGS = ["-std=c99", "-O2", "-ffp-contract=off", *WARN]
M4_FLAGS = ["-mthumb", "-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]


def tool(name: str, package: str) -> str:
    """The path of `name`, or a ToolMissingError naming the Debian package that provides it."""
    path = shutil.which(name)
    if path is None:
        raise ToolMissingError(f"{name} not found: install the Debian package {package} "
                               f"(sudo apt-get install -y {package})")
    return path


def run(cmd: list[str], what: str) -> str:
    """Run a tool; its stdout, or a one-line PneugenError with the first line it printed."""
    cp = subprocess.run(cmd, capture_output=True, text=True)
    if cp.returncode != 0:
        first = (cp.stderr or cp.stdout).strip().splitlines()
        raise PneugenError(f"{what} failed: {first[0] if first else 'rc ' + str(cp.returncode)}")
    return cp.stdout
