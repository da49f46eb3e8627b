"""Processor-in-the-loop: the PIL image in QEMU's netduinoplus2 (STM32F405), lock-step with the
Python plant.

Transport: semihosting file I/O on two named pipes in a temporary folder (QEMU's working
directory): `pil_to_fw` (16-byte samples) and `pil_from_fw` (type word + fixed frames), see
`codegen.pil_protocol` (generated/pneugen_pil_protocol.h). Pipes keep bytes in order and never drop them; every read has a
timeout; QEMU's exit is seen as the pipe's end of file after everything it wrote (a fatal
frame) has been read, and QEMU is stopped in a `finally` (terminate, then
kill), so no run hangs or leaves a process behind.

Instruction counts: QEMU runs with `-icount shift=0`, one instruction per nanosecond of virtual
time, and the firmware reads TIM2 (a 1 GHz counter in QEMU's model) around each iteration. The
count is exact (the HELLO frame's calibration, 100 nops, must read 100 + the empty-interval
overhead, or the run is refused); it is of instructions, not cycles.
"""

from __future__ import annotations

import dataclasses
import math
import os
import select
import shutil
import struct
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..toolchain import tool
from ..control.laws import layout
from ..errors import PneugenError
from ..identify.mass import startup_counts
from ..model.rigfile import Rig
from ..sim.harness import run_loop
from ..sim.loop import loop_harness, loop_result
from ..codegen import pil_protocol as P

PIL_HELLO, PIL_REPORT, PIL_WATCHDOG, PIL_FATAL = (P.TYPES[k] for k in
                                                  ("HELLO", "REPORT", "WATCHDOG", "FATAL"))
STOP, HANG, TIGHT_DEADLINE, CPU_FAULT = (P.FLAGS[k][0] for k in
                                         ("STOP", "HANG", "TIGHT_DEADLINE", "CPU_FAULT"))
HELLO, REPORT, SAMPLE = P.packer(P.HELLO), P.packer(P.REPORT), P.packer(P.SAMPLE)
PIL_VERSION = P.VERSION
BOOT_TIMEOUT = 30.0
SPIN = 0.002
STEP_TIMEOUT = 10.0
EXIT_GRACE = 2.0  # s: a QEMU whose pipes closed is given this long to be reaped (`step`)
STATES = P.STATES


class PilError(PneugenError):
    """The PIL run failed (QEMU died, a timeout, a protocol error)."""


# the frames as records, their fields from `codegen.pil_protocol` (a report also says its kind:
# "report" or "watchdog")
Hello = dataclasses.make_dataclass("Hello", [f for f, _, _ in P.HELLO[1]])
Report = dataclasses.make_dataclass(
    "Report", ["kind", *(f for f, _, _ in P.REPORT[1])],
    namespace={"fault_names": lambda self: P.fault_names(self.faults)})


@dataclass
class PilSession:
    """One QEMU process running a PIL image; use as a context manager."""

    elf: Path
    timeout: float = STEP_TIMEOUT
    qemu: str = ""
    proc: subprocess.Popen | None = None
    tmp: Path | None = None
    fd_in: int = -1   # from the firmware
    fd_out: int = -1  # to the firmware
    hello: Hello | None = None
    samples: int = 0
    hellos: list = field(default_factory=list)
    _seq: int = 0

    def __enter__(self) -> "PilSession":
        self.qemu = tool("qemu-system-arm", "qemu-system-arm")
        if not Path(self.elf).is_file():
            raise PilError(f"{self.elf}: no PIL image (run `pneugen firmware build`)")
        self.tmp = Path(tempfile.mkdtemp(prefix="pneugen-pil-"))
        os.mkfifo(self.tmp / "pil_to_fw")
        os.mkfifo(self.tmp / "pil_from_fw")
        # our read end first (non-blocking open), so QEMU's open for writing does not block
        self.fd_in = os.open(self.tmp / "pil_from_fw", os.O_RDONLY | os.O_NONBLOCK)
        self.proc = subprocess.Popen(
            [self.qemu, "-M", "netduinoplus2", "-display", "none", "-monitor", "none",
             "-serial", "none", "-icount", "shift=0",
             "-semihosting-config", "enable=on,target=native", "-kernel", str(Path(self.elf).resolve())],
            cwd=self.tmp, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE)
        try:
            t_end = time.monotonic() + BOOT_TIMEOUT
            while True:
                try:
                    self.fd_out = os.open(self.tmp / "pil_to_fw", os.O_WRONLY | os.O_NONBLOCK)
                    break
                except OSError:  # ENXIO: QEMU has not opened its read end yet
                    self._alive("while booting")
                    if time.monotonic() > t_end:
                        raise PilError(f"QEMU did not open the PIL pipe within {BOOT_TIMEOUT:g} s")
                    time.sleep(0.005)
            os.set_blocking(self.fd_out, True)
            self.hello = self._read_hello(BOOT_TIMEOUT)
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- I/O
    def _alive(self, what: str) -> None:
        if self.proc is not None and self.proc.poll() is not None:
            err = self.proc.stderr.read().decode(errors="replace").strip().splitlines() if self.proc.stderr else []
            msg = err[0] if err else f"exit code {self.proc.returncode}"
            raise PilError(f"QEMU stopped {what} after {self.samples} samples ({msg})")

    def _read(self, n: int, timeout: float, at_least: int | None = None) -> bytes:
        """Up to n bytes (exactly n unless at_least is given: then at least that many).
        Spins on the non-blocking pipe for up to SPIN seconds (the answer usually comes within
        tens of microseconds; a sleeping select would add a wake-up to every sample), then
        waits in select until the timeout; at end of file (the firmware exited, its last frame
        read) reports QEMU's exit."""
        buf = b""
        need = n if at_least is None else at_least
        t_spin = time.perf_counter() + SPIN
        t_end = None
        while len(buf) < need:
            try:
                chunk = os.read(self.fd_in, n - len(buf))
            except BlockingIOError:
                chunk = None
            if chunk:
                buf += chunk
                continue
            if time.perf_counter() < t_spin:
                continue
            if t_end is None:
                t_end = time.monotonic() + timeout
            left = t_end - time.monotonic()
            if left <= 0:
                self._alive("mid-run")
                raise PilError(f"no answer from the firmware within {timeout:g} s "
                               f"after {self.samples} samples")
            if chunk == b"":  # end of file: no writer (yet, or any more)
                if self.proc is not None and self.proc.poll() is not None:
                    try:  # QEMU exited: read what it wrote before, then report its exit
                        chunk = os.read(self.fd_in, n - len(buf))
                    except BlockingIOError:
                        chunk = b""
                    if chunk:
                        buf += chunk
                        continue
                    self._alive("mid-run")
                time.sleep(0.001)
                continue
            # data or the writer's exit wake the select; a dead QEMU shows as end of file
            select.select([self.fd_in], [], [], min(left, 0.5))
        return buf

    def _read_hello(self, timeout: float) -> Hello:
        (typ,) = struct.unpack("<I", self._read(4, timeout))
        if typ != PIL_HELLO:
            raise PilError(f"expected the firmware's HELLO, got frame type 0x{typ:x}")
        v = HELLO.unpack(self._read(HELLO.size, timeout))
        h = Hello(*v[:9], v[9].decode(errors="replace"), v[10].decode(errors="replace"))
        if h.version != PIL_VERSION:
            raise PilError(f"the firmware speaks PIL protocol {h.version}, this host {PIL_VERSION}: "
                           f"rebuild it (`pneugen firmware build`)")
        if h.counter_100_nops - h.counter_overhead != 100:
            raise PilError(f"instruction counter check failed: 100 nops read "
                           f"{h.counter_100_nops - h.counter_overhead} (QEMU without -icount?)")
        self.hellos.append(h)
        self._seq = 0  # the firmware's iteration counter starts again with every boot
        return h

    def step(self, lvdt: int, pressure: int = 0, flags: int = 0,
             measured: int | None = None) -> Report:
        """One sample in, one report out (a watchdog report if the firmware reset instead).
        measured: the estimator's channel in LVDT counts (default: the LVDT, as on the rig)."""
        try:
            os.write(self.fd_out, SAMPLE.pack(self.samples & 0xFFFFFFFF, int(lvdt), int(pressure),
                                              flags, int(lvdt if measured is None else measured)))
        except BrokenPipeError:
            # the kernel closes a dying QEMU's pipes before its exit can be collected: give it
            # EXIT_GRACE to be reaped, so that the error says that QEMU stopped (under load the
            # write could fail while poll() still saw it running)
            if self.proc is not None:
                try:
                    self.proc.wait(timeout=EXIT_GRACE)
                except subprocess.TimeoutExpired:
                    pass
            self._alive("mid-run")
            raise PilError(f"the firmware closed its input after {self.samples} samples") from None
        head = self._read(4 + REPORT.size, self.timeout, at_least=4)
        (typ,) = struct.unpack_from("<I", head)
        if typ == PIL_FATAL:
            head += self._read(8 - len(head), self.timeout) if len(head) < 8 else b""
            (code,) = struct.unpack_from("<I", head, 4)
            raise PilError(f"firmware CPU fault (code 0x{code:x}) at sample {self.samples}; "
                           "the valves were set safe")
        if typ not in (PIL_REPORT, PIL_WATCHDOG):
            raise PilError(f"unexpected frame type 0x{typ:x} at sample {self.samples}")
        if len(head) < 4 + REPORT.size:
            head += self._read(4 + REPORT.size - len(head), self.timeout)
        r = Report("report" if typ == PIL_REPORT else "watchdog", *REPORT.unpack_from(head, 4))
        r.valid = bool(r.valid)
        if r.kind == "report" and r.seq != self._seq:
            raise PilError(f"report {r.seq} answers sample {self._seq}: bytes lost or reordered")
        self._seq += 1
        self.samples += 1
        if r.kind == "watchdog":
            self.hello = self._read_hello(BOOT_TIMEOUT)
        return r

    def close(self) -> None:
        """Stop the firmware (STOP frame), then QEMU (terminate, kill), and clean up."""
        try:
            if self.proc is not None and self.proc.poll() is None and self.fd_out >= 0:
                try:
                    os.write(self.fd_out, SAMPLE.pack(0, 0, 0, STOP, 0))
                    self.proc.wait(timeout=5)
                except (OSError, subprocess.TimeoutExpired):
                    pass
        finally:
            if self.proc is not None:
                if self.proc.poll() is None:
                    self.proc.terminate()
                    try:
                        self.proc.wait(timeout=5)
                    except subprocess.TimeoutExpired:
                        self.proc.kill()
                        self.proc.wait()
                if self.proc.stderr:
                    self.proc.stderr.close()
            for fd in (self.fd_in, self.fd_out):
                if fd >= 0:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self.fd_in = self.fd_out = -1
            if self.tmp is not None:
                shutil.rmtree(self.tmp, ignore_errors=True)
                self.tmp = None

    @property
    def exit_code(self) -> int | None:
        return None if self.proc is None else self.proc.poll()


# ------------------------------------------------------------------------- the rig in the loop
def check_hello(rig: Rig, h: Hello, elf: Path) -> None:
    fs = rig.estimator.sample_rate
    if h.sample_rate_hz != round(fs):
        raise PilError(f"{elf}: the firmware runs at {h.sample_rate_hz} Hz, the model at {fs:g} Hz")
    if h.model_sha256 != rig.sha256:
        raise PilError(f"{elf}: built from model sha256 {h.model_sha256[:16]}..., "
                       f"{rig.source} is {rig.sha256[:16]}... (run `pneugen firmware build`)")


@dataclass
class PilRun:
    result: object  # sim.loop.LoopResult
    instructions: np.ndarray
    reports: list
    hello: Hello
    seconds: float
    samples_per_second: float


@dataclass
class PilController:
    """The firmware in QEMU behind the controller interface of `sim.harness.run_loop`: counts
    -> one PIL frame -> (valve mask the firmware drives, f_hat, valid, healthy: unknown)."""

    pil: PilSession
    flags_at: dict = field(default_factory=dict)
    reports: list = field(default_factory=list)

    def start(self, rig: Rig, static_reading=None) -> None:
        """The start-up frames of the rig at rest (default: at its operating point)."""
        ps, zs, ns = startup_counts(rig)
        p0, z0 = static_reading if static_reading is not None else (ps // ns, zs // ns)
        for _ in range(self.pil.hello.startup_samples):
            r = self.pil.step(z0, p0)
        if r.state != 1:
            raise PilError(f"the firmware refused to start: state {STATES.get(r.state)}, "
                           f"faults {', '.join(r.fault_names()) or 'none'}")

    def step(self, counts) -> tuple[int, float, bool, float]:
        k = len(self.reports)
        r = self.pil.step(int(counts[1]), int(counts[2]), self.flags_at.get(k, 0), int(counts[0]))
        self.reports.append(r)
        return r.valves, r.f_hat, r.valid, math.nan


def run_pil(rig: Rig, ex, measured: str, elf: Path, static_reading=None,
            flags_at: dict | None = None) -> PilRun:
    """The closed rig loop with the firmware in QEMU: the generic driver `sim.harness.run_loop`
    (harness sense -> ADC counts -> firmware -> valve mask -> harness advance, the same CasADi
    Functions the Python loop inlines and the SIL build generates).
    static_reading: (pressure counts, LVDT counts) of the start-up frames (default: the rig at
    rest at its operating point). flags_at: {sample index: PIL flags} (tests)."""
    _, valves, safe = layout(rig)
    hs = loop_harness(rig, measured)
    ch = rig.characteristic

    def left_range(k, h):  # the plant left its valid range: stop as the other loops do
        return not ch.z_min <= rig.z0 + float(h[0]) - float(ex.y[k]) <= ch.z_max

    with PilSession(elf) as pil:
        check_hello(rig, pil.hello, elf)
        ctl = PilController(pil, flags_at or {})
        ctl.start(rig, static_reading)
        t0 = time.perf_counter()
        rec = run_loop(hs, ctl, ex, valves[safe], left_range)
        secs = time.perf_counter() - t0
        hello = pil.hello
    res = loop_result(rig, ex, rec, "adaptive (PIL, QEMU netduinoplus2)", valves, safe, secs)
    res.healthy = None
    instr = np.array([r.instructions for r in ctl.reports[:len(res.t)]], np.int64)
    m = len(rec)
    return PilRun(res, instr, ctl.reports, hello, secs, m / secs if secs > 0 else math.inf)
