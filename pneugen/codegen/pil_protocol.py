"""The PIL protocol, defined once: message types, frame layouts, flags, firmware states and
fault bits. `pneugen generate` writes it as C (`generated/pneugen_pil_protocol.h`, used by the
firmware: hal_pil.c, app.c, hal.h); `firmware.pil` packs and unpacks frames from the same tables.

host -> firmware, one per sample: the SAMPLE frame.
firmware -> host: a 4-byte type word, then
  HELLO:    the HELLO frame after boot (before the first sample is read)
  REPORT:   the REPORT frame (hal_report_t), one per sample
  WATCHDOG: the REPORT frame of the stalled iteration, then the firmware resets (a new HELLO)
  FATAL:    uint32 fault code, then QEMU exits with code 3
Little-endian, fixed frames, no padding (every field is aligned by its position).
"""

from __future__ import annotations

import struct

VERSION = 2
TYPES = {"HELLO": 0x4C454850, "REPORT": 0x50455250, "WATCHDOG": 0x474457, "FATAL": 0x4C544146}
FLAGS = {  # SAMPLE.flags
    "STOP": (0x1, "end the run: the firmware exits QEMU with code 0"),
    "HANG": (0x2, "test: stall this iteration (the watchdog must reset)"),
    "TIGHT_DEADLINE": (0x4, "test: a 50-instruction deadline for this iteration"),
    "CPU_FAULT": (0x8, "test: execute an undefined instruction (HardFault)"),
}
STATES = {0: "startup", 1: "run", 2: "refused"}  # REPORT.state (APP_STARTUP, ...)
FAULTS = {  # REPORT.faults (APP_FAULT_*)
    0x01: ("init_implausible", "the static reading gave no plausible sprung mass"),
    0x02: ("sensor_range", "LVDT at an ADC rail (open or shorted sensor)"),
    0x04: ("sensor_stuck", "LVDT reading frozen (the estimator's stuck test)"),
    0x08: ("nonfinite", "NaN/inf out of a computation"),
    0x10: ("deadline", "the iteration overran its sample period"),
    0x20: ("watchdog_reset", "this boot followed a watchdog reset"),
    0x40: ("pressure_range", "pressure sensor at an ADC rail at start-up"),
}
# frames: (C struct name, [(field, C type, comment)])
SAMPLE = ("pil_sample_t", [
    ("seq", "uint32_t", ""), ("lvdt", "int32_t", "LVDT ADC counts"),
    ("pressure", "int32_t", "pressure ADC counts"), ("flags", "uint32_t", "PIL_STOP, ..."),
    ("measured", "int32_t", "the estimator's channel, LVDT counts (= lvdt on the rig)")])
HELLO = ("pil_hello_t", [
    ("version", "uint32_t", ""), ("sample_rate_hz", "uint32_t", ""), ("n_pipes", "uint32_t", ""),
    ("lvdt_bits", "uint32_t", ""), ("pressure_bits", "uint32_t", ""),
    ("startup_samples", "uint32_t", ""),
    ("counter_overhead", "uint32_t", "counter difference of an empty interval"),
    ("counter_100_nops", "uint32_t", "... of 100 nops: 100 + overhead when it counts instructions"),
    ("boot_flags", "uint32_t", "bit 0: this boot followed a watchdog reset"),
    ("model_sha256", "char[64]", ""), ("generated_sha256", "char[64]", "")])
REPORT = ("hal_report_t", [
    ("seq", "uint32_t", "iteration counter"), ("f_hat", "float", "estimated frequency, Hz"),
    ("quality", "float", "0..1"), ("valid", "uint8_t", "the estimate is trusted"),
    ("pipe", "uint8_t", "the configuration the controller wants"),
    ("valves", "uint8_t", "the valve mask driven (bit k: valve of pipe k open)"),
    ("state", "uint8_t", "APP_STARTUP, APP_RUN, APP_REFUSED"),
    ("faults", "uint32_t", "active fault bits (APP_FAULT_*)"),
    ("fault_count", "uint32_t", "fault onsets since power-on"),
    ("instructions", "uint32_t", "this iteration's length (PIL: instructions; board: cycles)")])

_CODES = {"uint32_t": "I", "int32_t": "i", "float": "f", "uint8_t": "B"}


def packer(frame) -> struct.Struct:
    """The frame's little-endian struct layout."""
    codes = []
    for _, ctype, _ in frame[1]:
        codes.append(f"{ctype[5:-1]}s" if ctype.startswith("char[") else _CODES[ctype])
    return struct.Struct("<" + "".join(codes))


def fault_names(bits: int) -> list[str]:
    return [name for b, (name, _) in FAULTS.items() if bits & b]


def _struct_c(frame) -> list[str]:
    name, fields = frame
    out = ["typedef struct {"]
    for f, ctype, doc in fields:
        decl = f"char {f}[{ctype[5:-1]}]" if ctype.startswith("char[") else f"{ctype} {f}"
        out.append(f"  {decl};" + (f" /* {doc} */" if doc else ""))
    out += [f"}} {name};", f"typedef char {name}_size_check[sizeof({name}) == "
            f"{packer(frame).size} ? 1 : -1];", ""]
    return out


def header() -> str:
    """generated/pneugen_pil_protocol.h (after the banner)."""
    lines = ["#ifndef PNEUGEN_PIL_PROTOCOL_H", "#define PNEUGEN_PIL_PROTOCOL_H", "",
             "#include <stdint.h>", "", f"#define PIL_VERSION {VERSION}u"]
    lines += [f"#define PIL_{k} 0x{v:X}u" for k, v in TYPES.items()]
    lines += ["", "/* pil_sample_t.flags */"]
    lines += [f"#define PIL_{k} 0x{v:X}u /* {doc} */" for k, (v, doc) in FLAGS.items()]
    lines += ["", "/* the firmware's state (hal_report_t.state) */",
              "enum { " + ", ".join(f"APP_{v.upper()} = {k}" for k, v in STATES.items()) + " };",
              "", "/* fault bits (hal_report_t.faults) */"]
    lines += [f"#define APP_FAULT_{n.upper()} 0x{b:02X}u /* {doc} */"
              for b, (n, doc) in FAULTS.items()]
    lines.append("")
    for frame in (SAMPLE, HELLO, REPORT):
        lines += _struct_c(frame)
    return "\n".join(lines + ["#endif /* PNEUGEN_PIL_PROTOCOL_H */", ""])
