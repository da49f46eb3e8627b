"""`pneugen firmware report`: the images' budgets, measured (limits: `pneugen.budgets.FIRMWARE`).

- flash: every allocated section stored in flash (vector table, id, code, constants, the
  initial values of .data); RAM: .data + .bss + .noinit + the stack the linker reserves;
- stack: the worst depth on the linked binary (`codegen.cost.binary_graph`: frames from each
  function's push/vpush/sub sp, calls from bl and tail branches; no recursion, no indirect call),
  from Reset_Handler, plus the deepest interrupt or fault handler and its exception frame
  (104 bytes with the FPU's extended frame, + 4 for alignment);
- instructions per loop iteration: the PIL image in QEMU (-icount shift=0; TIM2 counts
  instructions exactly, calibrated at boot) on the first EXCITATION_SECONDS of the Fig. 8
  scenario (harmonic) or Fig. 9 (chirp), from the sample's arrival to the end of the iteration
  (application, C API, generated code, the PIL HAL's accessors; not the semihosting transfer).
  The board HAL's ADC conversions add a wait that is not instructions: a 16-bit LVDT reading is
  256 conversions of the 12-bit ADC at 1.3 us, about 330 us of the 1 ms period;
- CPU load at the sample rate on a 168 MHz part, at one instruction per cycle (the M4 with the
  ART accelerator runs close to that on straight-line float code; flash wait states can add up
  to ~30 %);
- forbidden symbols (double-precision helpers, malloc/free, printf family) in either image, and
  semihosting (a BKPT 0xAB) in the board image: both must be empty.
"""

from __future__ import annotations

import dataclasses
import re
import tempfile
from pathlib import Path

import numpy as np

from ..budgets import FIRMWARE, STEP, instruction_budget
from ..codegen.cost import FORBIDDEN, binary_graph, link_image, worst_depth
from ..codegen.generate import generate
from ..errors import PneugenError
from ..model.rigfile import Rig
from ..toolchain import GENERATED, SCENARIOS, run, tool
from ..sim.excitation import build_excitation
from ..sim.scenario import load_scenario
from ..util import dumps
from .build import BUILD, build_image
from .pil import run_pil

EXCEPTION_FRAME = 104 + 4
EXCITATION_SECONDS = 20.0
FLASH = (0x08000000, 0x08000000 + 1024 * 1024)
RAM = (0x20000000, 0x20000000 + 128 * 1024)


def _elf_sections(elf: Path):
    from elftools.elf.elffile import ELFFile

    with open(elf, "rb") as fh:
        e = ELFFile(fh)
        secs = [(s.name, s["sh_addr"], s["sh_size"], s["sh_flags"], s["sh_type"])
                for s in e.iter_sections()]
        lma = {}
        for seg in e.iter_segments():
            if seg["p_type"] == "PT_LOAD":
                for s in e.iter_sections():
                    if seg.section_in_segment(s) and s["sh_type"] != "SHT_NOBITS":
                        lma[s.name] = seg["p_paddr"] + (s["sh_addr"] - seg["p_vaddr"])
        syms = set()
        st = e.get_section_by_name(".symtab")
        if st is not None:
            syms = {sym.name for sym in st.iter_symbols() if sym.name}
    return secs, lma, syms


def memory(elf: Path) -> dict:
    secs, lma, syms = _elf_sections(elf)
    flash = ram = 0
    parts = {}
    for name, addr, size, flags, typ in secs:
        if not flags & 0x2 or size == 0:  # SHF_ALLOC
            continue
        in_ram = RAM[0] <= addr < RAM[1]
        stored = typ != "SHT_NOBITS" and FLASH[0] <= lma.get(name, addr) < FLASH[1]
        if stored:
            flash += size
        if in_ram:
            ram += size
        parts[name] = size
    return {"flash_bytes": flash, "ram_bytes": ram, "sections": parts,
            "stack_reserved": parts.get(".stack", 0), "symbols": syms}


def semihosting_sites(elf: Path) -> list[str]:
    """Functions of an image that contain a semihosting trap (BKPT 0xAB)."""
    text = run([tool("arm-none-eabi-objdump", "gcc-arm-none-eabi"), "-d", "--no-show-raw-insn",
                str(elf)], "disassembling")
    sites, cur = set(), None
    for ln in text.splitlines():
        m = re.match(r"^[0-9a-f]+ <([^>]+)>:$", ln)
        if m:
            cur = m.group(1)
        elif re.search(r"\tbkpt\t(0x00ab|0xab)", ln):
            sites.add(cur)
    return sorted(s for s in sites if s)


def fpu_before_float(elf: Path) -> bool:
    """True when Reset_Handler writes CPACR before any floating-point instruction."""
    text = run([tool("arm-none-eabi-objdump", "gcc-arm-none-eabi"), "-d", "--no-show-raw-insn",
                str(elf)], "disassembling")
    body = text.split("<Reset_Handler>:", 1)
    if len(body) < 2:
        raise PneugenError(f"{elf}: no Reset_Handler")
    for ln in body[1].strip("\n").splitlines():
        if not ln.strip():
            break
        ins = ln.split("\t")
        op = ins[1].strip() if len(ins) > 1 else ""
        if op.startswith("v"):
            return False
        if op.startswith("str") and "#3464" in ln:  # 0xE000ED88 = 0xE000E000 + 3464
            return True
        if op.startswith(("bl", "b.", "b\t")):
            return False
    return False


def stack(elf: Path, kind: str) -> dict:
    objdump = tool("arm-none-eabi-objdump", "gcc-arm-none-eabi")
    frames, edges, indirect = binary_graph(elf, objdump)
    handlers = [h for h in frames if h.endswith("_Handler") and h != "Reset_Handler"]
    d = worst_depth(frames, edges, ["Reset_Handler", *handlers])
    worst_h = max(handlers, key=lambda h: d[h]["bytes"]) if handlers else None
    total = d["Reset_Handler"]["bytes"] + (d[worst_h]["bytes"] + EXCEPTION_FRAME if worst_h else 0)
    return {"stack_bytes": total, "main_path": d["Reset_Handler"]["path"],
            "main_bytes": d["Reset_Handler"]["bytes"], "worst_handler": worst_h,
            "handler_bytes": d[worst_h]["bytes"] if worst_h else 0,
            "indirect_calls": sorted(indirect), "unknown_frames": d["unknown_frames"]}


def instructions(rig: Rig, elf: Path, scenario: str) -> dict:
    sc = load_scenario(SCENARIOS / f"{scenario}.toml")
    ex = build_excitation(sc, rig, rig.estimator.sample_rate)
    n = min(len(ex.t), int(EXCITATION_SECONDS * rig.estimator.sample_rate))
    ex = dataclasses.replace(ex, t=ex.t[:n], y=ex.y[:n], yd=ex.yd[:n], noise=ex.noise[:n],
                             f_true=ex.f_true[:n])
    pr = run_pil(rig, ex, sc.file.loop.measured, elf)
    ins = pr.instructions
    return {"median": int(np.median(ins)), "max": int(ins.max()), "p99": int(np.percentile(ins, 99)),
            "samples": int(n), "scenario": scenario, "pil_samples_per_second": pr.samples_per_second}


def step_code(gen_dir: Path) -> dict:
    """The step's code on the Cortex-M4F (issue 13's budget, `budgets.STEP`): pneugen_step and all
    it calls, linked with --gc-sections from the generated C and the C API at -Os
    (`codegen.cost.link_image`, the step image `pneugen bench codegen` reports): code and
    constants."""
    with tempfile.TemporaryDirectory() as tmp:
        img = link_image(Path(gen_dir), Path(tmp), "m4", ("pneugen_step",))
        text, rodata = img.size((".text",)), img.size((".rodata",))
    return {"code_bytes": text + rodata, "text_bytes": text, "rodata_bytes": rodata}


def firmware_report(rig: Rig, build: Path = BUILD, gen_dir: Path = GENERATED,
                    with_chirp: bool = True) -> dict:
    imgs = {k: build_image(rig, k, gen_dir, build) for k in ("rig", "pil")}
    mem = {k: memory(i.elf) for k, i in imgs.items()}
    st = {k: stack(i.elf, k) for k, i in imgs.items()}
    kind = rig.estimator.kind
    ins = {kind: instructions(rig, imgs["pil"].elf, "fig8" if kind == "harmonic" else "fig9")}
    ins[kind]["step"] = step_code(gen_dir)
    if with_chirp:
        other = "chirp" if kind == "harmonic" else "harmonic"
        r2 = rig.with_estimator(kind=other)
        with tempfile.TemporaryDirectory() as tmp:
            g = Path(tmp) / "generated"
            generate(r2, g)
            img2 = build_image(r2, "pil", g, Path(tmp) / "build", check_generated=False)
            ins[other] = instructions(r2, img2.elf, "fig9" if other == "chirp" else "fig8")
            ins[other]["flash_bytes_pil"] = memory(img2.elf)["flash_bytes"]
            ins[other]["step"] = step_code(g)
    fs, clk = rig.estimator.sample_rate, rig.file.firmware.cpu_clock
    forbidden = sorted({s for m in mem.values() for s in m["symbols"] if FORBIDDEN.match(s)})
    r = mem["rig"]
    rep = {
        "flash_bytes": r["flash_bytes"],
        "ram_bytes": r["ram_bytes"],
        "stack_bytes": st["rig"]["stack_bytes"],
        "instructions_per_step": {"median": ins[kind]["median"], "max": ins[kind]["max"]},
        "cpu_load_1khz_168mhz": ins[kind]["max"] * 1000.0 / 168e6,
        "forbidden_symbols": forbidden,
        # beyond the required keys
        "estimator": kind,
        "law": rig.file.controller.law,
        "cpu_load_at_model_rate": ins[kind]["max"] * fs / clk,
        "stack_reserved": r["stack_reserved"],
        "ram_static_bytes": r["ram_bytes"] - r["stack_reserved"],
        "semihosting_in_rig_image": semihosting_sites(imgs["rig"].elf),
        "fpu_enabled_before_float": {k: fpu_before_float(i.elf) for k, i in imgs.items()},
        "images": {k: {"elf": str(i.elf), "flash_bytes": mem[k]["flash_bytes"],
                       "ram_bytes": mem[k]["ram_bytes"], "sections": mem[k]["sections"],
                       "stack": st[k], "memory_usage": i.memory_usage.strip()}
                   for k, i in imgs.items()},
        "instructions": ins,
        "model_sha256": rig.sha256, "generated_sha256": imgs["rig"].generated_sha256,
    }
    return rep


def checks(rep: dict) -> list[tuple[str, bool, str]]:
    """(what, ok, figure) for every limit in `budgets.FIRMWARE`."""
    B = FIRMWARE
    kind = rep["estimator"]
    IB = instruction_budget(rep.get("law", "paper"))
    out = [
        (f"flash <= {B['flash_bytes']} B", rep["flash_bytes"] <= B["flash_bytes"], f"{rep['flash_bytes']} B"),
        (f"RAM incl. stack <= {B['ram_bytes']} B", rep["ram_bytes"] <= B["ram_bytes"], f"{rep['ram_bytes']} B"),
        ("worst stack depth <= the reserved stack", rep["stack_bytes"] <= rep["stack_reserved"],
         f"{rep['stack_bytes']} of {rep['stack_reserved']} B"),
        (f"{kind} loop iteration <= {IB[kind]} instructions ({rep.get('law', 'paper')} law)",
         rep["instructions_per_step"]["max"] <= IB[kind],
         f"max {rep['instructions_per_step']['max']}, median {rep['instructions_per_step']['median']}"),
        ("no double helper, heap or stdio symbol", not rep["forbidden_symbols"],
         ", ".join(rep["forbidden_symbols"]) or "none"),
        ("no semihosting in the board image", not rep["semihosting_in_rig_image"],
         ", ".join(rep["semihosting_in_rig_image"]) or "none"),
        ("FPU enabled before the first float instruction", all(rep["fpu_enabled_before_float"].values()),
         str(rep["fpu_enabled_before_float"])),
    ]
    for k, v in rep["instructions"].items():
        if k != kind and k in IB:
            out.append((f"{k} loop iteration <= {IB[k]} instructions ({rep.get('law', 'paper')} law)",
                        v["max"] <= IB[k], f"max {v['max']}, median {v['median']}"))
    out += step_checks(rep)
    return out


def step_checks(rep: dict) -> list[tuple[str, bool, str]]:
    """(what, ok, figure) for the step's budget of issue 13 (`budgets.STEP`), per estimator kind:
    the instructions per sample (PIL, max) and the step's code incl. constants."""
    out = []
    for k, v in rep["instructions"].items():
        n = STEP["instructions_per_sample"]
        out.append((f"{k} step <= {n} instructions per sample (PIL, max; issue 13)",
                    v["max"] <= n, f"max {v['max']}"))
        if "step" in v:
            c = STEP["code_bytes"]
            s = v["step"]
            out.append((f"{k} step code incl. constants <= {c} B (issue 13)", s["code_bytes"] <= c,
                        f"{s['code_bytes']} B ({s['text_bytes']} B code + {s['rodata_bytes']} B "
                        f"constants)"))
    return out


def format_report(rep: dict) -> str:
    r = rep["images"]["rig"]
    lines = [f"firmware for {rep['estimator']} estimation (model sha256 {rep['model_sha256'][:16]}..., "
             f"generated/ sha256 {rep['generated_sha256'][:16]}...)",
             f"board image {r['elf']}: flash {rep['flash_bytes']} B, RAM {rep['ram_bytes']} B "
             f"({rep['ram_static_bytes']} B static + {rep['stack_reserved']} B reserved stack)",
             f"worst stack {rep['stack_bytes']} B: {' -> '.join(r['stack']['main_path'])} "
             f"({r['stack']['main_bytes']} B) + {r['stack']['worst_handler']} "
             f"({r['stack']['handler_bytes']} B) + exception frame {EXCEPTION_FRAME} B",
             f"PIL image {rep['images']['pil']['elf']}: flash {rep['images']['pil']['flash_bytes']} B, "
             f"worst stack {rep['images']['pil']['stack']['stack_bytes']} B"]
    for k, v in rep["instructions"].items():
        lines.append(f"instructions per iteration ({k}, PIL on {v['samples']} samples of {v['scenario']}): "
                     f"median {v['median']}, p99 {v['p99']}, max {v['max']}; PIL "
                     f"{v['pil_samples_per_second']:.0f} samples/s")
    lines.append(f"CPU load at 1 kHz on 168 MHz (1 instruction per cycle): "
                 f"{100 * rep['cpu_load_1khz_168mhz']:.2f} %")
    for what, ok, fig in checks(rep):
        lines.append(f"{'PASS' if ok else 'FAIL'}  {what}: {fig}")
    return "\n".join(lines)


def to_json(rep: dict) -> str:
    return dumps(rep, indent=1, default=str)
