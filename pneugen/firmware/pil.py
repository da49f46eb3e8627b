"""Processor-in-the-loop: the PIL image in QEMU's netduinoplus2 (STM32F405), lock-step with the
Python plant.

Transport: semihosting file I/O on two named pipes in a temporary folder (QEMU's working
directory): `pil_to_fw` (16-byte samples) and `pil_from_fw` (type word + fixed frames), see
firmware/src/pil_protocol.h. Pipes keep bytes in order and never drop them; every read has a
timeout; QEMU's exit is seen as the pipe's end of file after everything it wrote (a fatal
frame) has been read, and QEMU is stopped in a `finally` (terminate, then
kill), so no run hangs or leaves a process behind.

Instruction counts: QEMU runs with `-icount shift=0`, one instruction per nanosecond of virtual
time, and the firmware reads TIM2 (a 1 GHz counter in QEMU's model) around each iteration. The
count is exact (the HELLO frame's calibration, 100 nops, must read 100 + the empty-interval
overhead, or the run is refused); it is of instructions, not cycles.
"""

from __future__ import annotations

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

from ..codegen.build import tool
from ..errors import PneugenError
from ..model.rigfile import Rig

PIL_HELLO, PIL_REPORT, PIL_WATCHDOG, PIL_FATAL = 0x4C454850, 0x50455250, 0x474457, 0x4C544146
STOP, HANG, TIGHT_DEADLINE, CPU_FAULT = 1, 2, 4, 8
HELLO = struct.Struct("<9I64s64s")
REPORT = struct.Struct("<IffBBBBIII")
SAMPLE = struct.Struct("<IiiIi")  # seq, lvdt, pressure, flags, measured (protocol 2)
PIL_VERSION = 2  # firmware/src/pil_protocol.h
BOOT_TIMEOUT = 30.0
SPIN = 0.002
STEP_TIMEOUT = 10.0
STATES = {0: "startup", 1: "run", 2: "refused"}
FAULTS = {0x01: "init_implausible", 0x02: "sensor_range", 0x04: "sensor_stuck",
          0x08: "nonfinite", 0x10: "deadline", 0x20: "watchdog_reset", 0x40: "pressure_range"}


class PilError(PneugenError):
    """The PIL run failed (QEMU died, a timeout, a protocol error)."""


@dataclass
class Hello:
    version: int
    sample_rate_hz: int
    n_pipes: int
    lvdt_bits: int
    pressure_bits: int
    startup_samples: int
    counter_overhead: int
    counter_100_nops: int
    boot_flags: int
    model_sha256: str
    generated_sha256: str


@dataclass
class Report:
    kind: str  # "report" or "watchdog"
    seq: int
    f_hat: float
    quality: float
    valid: bool
    pipe: int
    valves: int
    state: int
    faults: int
    fault_count: int
    instructions: int

    def fault_names(self) -> list[str]:
        return [n for b, n in FAULTS.items() if self.faults & b]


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


def run_pil(rig: Rig, ex, measured: str, elf: Path, static_reading=None,
            flags_at: dict | None = None) -> PilRun:
    """The closed rig loop with the firmware in QEMU, sample by sample as the SIL driver does
    (`codegen/csrc/sil_driver.c`): measured channel -> ADC counts -> firmware -> valves ramping
    toward the commanded pipe -> one step of the Python plant (`sim.plant`).
    static_reading: (pressure counts, LVDT counts) of the start-up frames (default: the rig at
    rest at its operating point). flags_at: {sample index: PIL flags} (tests)."""
    from ..codegen.generate import controller_layout
    from ..identify.mass import startup_counts
    from ..sim.loop import LoopResult, truncate_at_height_limit
    from ..sim.plant import equilibrium, plant

    s = rig.file.sensors
    fs = rig.estimator.sample_rate
    _, valves_of, safe = controller_layout(rig)
    cc = rig.file.controller
    n = len(ex.t)
    y = np.append(ex.y, ex.y[-1]).tolist()
    yd = np.append(ex.yd, ex.yd[-1]).tolist()
    noise = np.asarray(ex.noise, float).tolist()
    Cp = [p.restriction for p in rig.pipes]
    npipe = len(Cp)
    opening = [1.0 if valves_of[safe] & (1 << j) else 0.0 for j in range(npipe)]
    # the valves act `valve_delay` after the firmware drives them (the SIL loop's delay line)
    delay = int(round(cc.valve_delay * fs))
    line = [(valves_of[safe], safe)] * delay
    p_lsb = s.pressure_range / 2**s.pressure_bits
    p_top = 2**s.pressure_bits - 1
    p_atm = rig.file.rig.atmospheric_pressure
    vt = cc.valve_time
    rate = 1.0 if vt <= 0 else min(1.0, 1.0 / (fs * vt))
    # the ADC as `sim.sensors.lvdt_counts`, in scalar arithmetic (the same double operations)
    lsb = 2 * s.lvdt_range / 2**s.lvdt_bits
    top = 2**s.lvdt_bits - 1
    # the plant step (`sim.plant`, a CasADi Function) evaluated in place through its buffer
    buf, evaluate = plant(rig, 1.0 / fs).step.buffer()
    xi = np.array(equilibrium(rig), float)
    xn = np.zeros(4)
    ins = [np.zeros(1) for _ in range(6)]
    buf.set_arg(0, memoryview(xi))
    for i, a in enumerate(ins):
        buf.set_arg(i + 1, memoryview(a))
    buf.set_res(0, memoryview(xn))
    x, f, v, pipe, Cr, instr = ([0.0] * n, [0.0] * n, [False] * n, [0] * n, [0.0] * n, [0] * n)
    reports = []
    flags_at = flags_at or {}
    with PilSession(elf) as pil:
        check_hello(rig, pil.hello, elf)
        ps, zs, ns = startup_counts(rig)
        p0, z0 = static_reading if static_reading is not None else (ps // ns, zs // ns)
        for _ in range(pil.hello.startup_samples):
            r = pil.step(z0, p0)
        if r.state != 1:
            raise PilError(f"the firmware refused to start: state {STATES.get(r.state)}, "
                           f"faults {', '.join(r.fault_names()) or 'none'}")
        t0 = time.perf_counter()
        z_lo, z_hi = rig.characteristic.z_min, rig.characteristic.z_max
        m = n
        for k in range(n):
            zk = rig.z0 + float(xi[0]) - y[k]
            if not z_lo <= zk <= z_hi:  # the plant left its valid range: stop as the SIL loop
                x[k], m = float(xi[0]), k + 1
                break
            lv = float(xi[0]) + (noise[k] if measured == "response" else 0.0)
            q = math.floor((lv + s.lvdt_range) / lsb + 0.5)
            q = 0 if q < 0 else (top if q > top else q)
            qm = q
            if measured != "response":
                qm = math.floor((y[k] + noise[k] + s.lvdt_range) / lsb + 0.5)
                qm = 0 if qm < 0 else (top if qm > top else qm)
            qp = math.floor((float(xi[2]) - p_atm) / p_lsb + 0.5)
            qp = 0 if qp < 0 else (p_top if qp > p_top else qp)
            r = pil.step(q, qp, flags_at.get(k, 0), qm)
            reports.append(r)
            # the plant follows the valves the firmware drives (safe ones during a fault),
            # `delay` samples later
            if delay:
                acting_valves, acting = line[0]
                line = line[1:] + [(r.valves, r.pipe)]
            else:
                acting_valves, acting = r.valves, r.pipe
            Cs = Ce = 0.0
            for j in range(npipe):
                d = ((acting_valves >> j) & 1) - opening[j]
                d = -rate if d < -rate else (rate if d > rate else d)
                Cs += opening[j] * Cp[j]
                opening[j] += d
                Ce += opening[j] * Cp[j]
            x[k], f[k], v[k], pipe[k], Cr[k], instr[k] = (float(xi[0]), r.f_hat, r.valid, acting,
                                                          Cs, r.instructions)
            for a, val in zip(ins, (y[k], yd[k], y[k + 1], yd[k + 1], Cs, Ce)):
                a[0] = val
            evaluate()
            xi[:] = xn
        secs = time.perf_counter() - t0
        hello = pil.hello
    x, f, Cr = np.array(x), np.array(f), np.array(Cr)
    v, pipe, instr = np.array(v, bool), np.array(pipe, int), np.array(instr, np.int64)
    res = LoopResult(mode="adaptive (PIL, QEMU netduinoplus2)", t=ex.t[:m], y=ex.y[:m], x=x[:m],
                     pressures=np.full((m, 2), math.nan), C_r=Cr[:m], pipe=pipe[:m], f_hat=f[:m],
                     valid=v[:m], f_true=ex.f_true[:m], seconds=secs)
    res = truncate_at_height_limit(rig, res)
    instr = instr[:len(res.t)]
    return PilRun(res, instr, reports, hello, secs, m / secs if secs > 0 else math.inf)
