"""What the generated C costs per step: operations, work vectors, code size, stack, time.

`pneugen bench codegen` prints, for each generated function:
- ``ops``: CasADi operations of the SX function (`estimators.windowed.flop_count`), and the work
  vector sizes from CasADi (sz_arg, sz_res, sz_iw, sz_w, in elements);
- the code size after linking with ``--gc-sections`` from the step (and init) entry points, on the
  host (x86-64, -O2) and for Cortex-M4F (-Os -fno-math-errno), read from the linker map, so what is
  counted is what a firmware image would hold (the CasADi metadata functions are dropped);
- the instructions per call on the host, counted by valgrind's callgrind (exact, not timed);
and for the whole step: the host time per step (SIL library, median of repeats), the RAM (.data +
.bss) and the worst stack depth on Cortex-M4 (`-fcallgraph-info=su`, library leaves from their
prologue).
"""

from __future__ import annotations

import re
import shutil
import statistics
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..budgets import CODEGEN, verdict
from ..errors import PneugenError
from ..estimators.windowed import flop_count
from ..model.rigfile import Rig
from ..toolchain import API_DIR, M4_FLAGS, WARN, run, tool
from .build import CSRC, GENERATED_C
from .generate import emit, functions
from .sil import CController

M4_SIZE_FLAGS = ["-std=c99", "-Os", "-fno-math-errno", "-ffunction-sections", "-fdata-sections"]
HOST_SIZE_FLAGS = ["-std=c99", "-O2", "-fno-math-errno", "-ffunction-sections", "-fdata-sections"]
# double-precision helpers and heap/stdio symbols that must never be in a target image
FORBIDDEN = re.compile(r"^(__aeabi_d\w+|__aeabi_[fil]2d|__aeabi_d2\w+|__(add|sub|mul|div)df3|"
                       r"__extendsfdf2|__truncdfsf2|malloc|free|calloc|realloc|_malloc_r|_free_r|"
                       r"printf|puts|putchar|fprintf|sprintf|snprintf|fwrite|_write_r|abort)$")


# ---------------------------------------------------------------------------- linker map

@dataclass(frozen=True)
class Section:
    output: str  # .text, .rodata, .data, .bss
    name: str    # the input section (.text.pneugen_step)
    size: int
    obj: str     # object file (basename) or archive member


_MAP_ENTRY = re.compile(r"^ (\.[\w.$]+)\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S.*)$")


def parse_map(text: str) -> list[Section]:
    """The input sections kept in a GNU ld map (after "Linker script and memory map")."""
    start = text.find("Linker script and memory map")
    if start < 0:
        raise PneugenError("linker map: no 'Linker script and memory map' part")
    lines = text[start:].splitlines()
    out, cur = [], None
    i = 0
    while i < len(lines):
        ln = lines[i]
        m = re.match(r"^(\.\w+)\s", ln) or re.match(r"^(\.\w+)$", ln)
        if m:
            cur = m.group(1)
        e = _MAP_ENTRY.match(ln)
        if e is None and re.match(r"^ \.[\w.$]+$", ln) and i + 1 < len(lines):
            e = _MAP_ENTRY.match(ln + " " + lines[i + 1].strip())
            if e is not None:
                i += 1
        if e is not None and cur is not None:
            size = int(e.group(3), 16)
            if size:
                obj = e.group(4).strip()
                am = re.search(r"\(([^)]+)\)$", obj)
                out.append(Section(cur, e.group(1), size, am.group(1) if am else Path(obj).name))
        i += 1
    return out


# ---------------------------------------------------------------------------- stack depth

def _ci_graph(ci_files) -> tuple[dict, dict]:
    frames, edges = {}, {}
    for f in ci_files:
        text = Path(f).read_text()
        for m in re.finditer(r'node: \{ title: "([^"]+)" label: "([^"]*)"', text):
            s = re.search(r"(\d+) bytes \((static|dynamic[^)]*)\)", m.group(2))
            if s:
                if not s.group(2).startswith("static"):
                    raise PneugenError(f"{m.group(1)}: dynamic stack frame ({s.group(2)})")
                frames[m.group(1)] = int(s.group(1))
        for m in re.finditer(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
            edges.setdefault(m.group(1), set()).add(m.group(2))
    return frames, edges


def _prologue_frames(elf: Path, objdump: str) -> dict[str, int]:
    """Stack bytes of each function in an ARM ELF: the sum of every push, vpush and sub sp in
    its body (prologues get scheduled among other instructions, and shrink-wrapping moves them
    into branches; the sum is an upper bound)."""
    text = run([objdump, "-d", "--no-show-raw-insn", str(elf)], "disassembling")
    frames, cur = {}, None
    for ln in text.splitlines():
        m = re.match(r"^[0-9a-f]+ <([^>]+)>:$", ln)
        if m:
            cur = m.group(1)
            frames[cur] = 0
            continue
        if cur is None:
            continue
        ins = ln.split("\t")[1:] if "\t" in ln else []
        if len(ins) < 2:
            continue
        op, arg = ins[0].strip(), ins[1].strip()
        if op.startswith(("push", "stmdb")) and ("sp!" in arg or op.startswith("push")):
            regs = arg[arg.find("{") + 1:arg.find("}")]
            frames[cur] += 4 * sum(_reg_count(r) for r in regs.split(","))
        elif op.startswith("vpush"):
            regs = arg[arg.find("{") + 1:arg.find("}")]
            frames[cur] += 4 * sum(_reg_count(r) for r in regs.split(","))
        elif op.startswith(("sub", "sub.w", "subw")) and arg.startswith("sp, "):
            imm = re.search(r"#(\d+)", arg)
            if imm:
                frames[cur] += int(imm.group(1))
    return frames


def _reg_count(r: str) -> int:
    r = r.strip()
    if "-" in r:
        a, b = r.split("-")
        return int(re.sub(r"\D", "", b)) - int(re.sub(r"\D", "", a)) + 1
    return 1 if r else 0


def binary_graph(elf: Path, objdump: str) -> tuple[dict, dict, set]:
    """(frames, call edges, functions with indirect calls) of a linked ARM ELF, from its
    disassembly: frames from each prologue, edges from `bl` and from branches to another
    function's start (tail calls). Sees what link-time optimisation inlined."""
    frames = _prologue_frames(elf, objdump)
    text = run([objdump, "-d", "--no-show-raw-insn", str(elf)], "disassembling")
    edges: dict = {}
    indirect = set()
    cur = None
    for ln in text.splitlines():
        m = re.match(r"^[0-9a-f]+ <([^>]+)>:$", ln)
        if m:
            cur = m.group(1)
            continue
        if cur is None or "\t" not in ln:
            continue
        parts = ln.split("\t")
        if len(parts) < 3:
            continue
        op, arg = parts[1].strip(), parts[2].strip()
        t = re.search(r"<([^>+]+)>", arg)
        if op in ("bl", "blx") and t:
            edges.setdefault(cur, set()).add(t.group(1))
        elif op.startswith("blx") or (op.startswith("bx") and not arg.startswith("lr")):
            indirect.add(cur)
        elif re.fullmatch(r"b(\.w|\.n)?|b(eq|ne|cs|cc|mi|pl|hi|ls|ge|lt|gt|le)(\.w|\.n)?", op) and t:
            if t.group(1) != cur and "+" not in arg[arg.find("<"):]:
                edges.setdefault(cur, set()).add(t.group(1))
    return frames, edges, indirect


def worst_depth(frames: dict, edges: dict, roots) -> dict:
    """Worst stack depth (bytes) from each root over a call graph {function: frame bytes}."""
    unknown = set()

    def frame(fn: str) -> int:
        if fn in frames:
            return frames[fn]
        short = fn.rsplit(":", 1)[-1]
        if short in frames:
            return frames[short]
        unknown.add(short)
        return 0

    memo: dict = {}

    def depth(fn: str, path: tuple) -> tuple[int, list]:
        if fn in path:
            raise PneugenError(f"recursion in the call graph: {' -> '.join(path + (fn,))}")
        if fn in memo:
            return memo[fn]
        best, chain = 0, []
        for g in sorted(edges.get(fn, ())):
            d, c = depth(g, path + (fn,))
            if d > best or not chain:
                best, chain = max(d, best), c if d >= best else chain
        memo[fn] = (frame(fn) + best, [fn.rsplit(":", 1)[-1], *chain])
        return memo[fn]

    out = {}
    for r in roots:
        d, chain = depth(r, ())
        out[r] = {"bytes": d, "path": chain}
    out["unknown_frames"] = sorted(unknown)
    return out


def stack_depth(ci_files, roots, elf: Path | None = None, objdump: str | None = None) -> dict:
    """Worst stack depth (bytes) from each root over the GCC call graph; functions without a
    call-graph node (library leaves such as floorf) take their frame from the ELF's prologue."""
    frames, edges = _ci_graph(ci_files)
    if elf is not None:
        for k, v in _prologue_frames(elf, objdump).items():
            frames.setdefault(k, v)
    return worst_depth(frames, edges, roots)


# ---------------------------------------------------------------------------- images

def _compile(cc: str, flags: list[str], sources, inc, out_dir: Path, extra=()) -> list[Path]:
    objs = []
    for c in sources:
        o = out_dir / (Path(c).stem + ".o")
        run([cc, *flags, *WARN, *extra, *[f"-I{d}" for d in inc], "-c", str(c), "-o", str(o)],
            f"compiling {Path(c).name}")
        objs.append(o)
    return objs


@dataclass
class Image:
    elf: Path
    sections: list[Section]
    symbols: set[str]
    ci_files: list[Path] = field(default_factory=list)

    def size(self, output: tuple[str, ...] = (".text", ".rodata")) -> int:
        return sum(s.size for s in self.sections if s.output in output)

    def function_bytes(self, obj: str, fn: str) -> int:
        return sum(s.size for s in self.sections
                   if s.obj == obj and s.output == ".text" and s.name == f".text.{fn}")


def link_image(gen_dir: Path, work: Path, target: str, entries: tuple[str, ...]) -> Image:
    """Compile the generated C and the C API, link from `entries` with --gc-sections."""
    work.mkdir(parents=True, exist_ok=True)
    sources = [*(Path(gen_dir) / g for g in GENERATED_C), API_DIR / "pneugen.c"]
    if target == "m4":
        cc, nm = tool("arm-none-eabi-gcc", "gcc-arm-none-eabi"), "arm-none-eabi-nm"
        flags = [*M4_SIZE_FLAGS, *M4_FLAGS]
        objs = _compile(cc, flags, sources, [gen_dir, API_DIR], work,
                        ["-fcallgraph-info=su", "-fstack-usage"])
        link = [cc, *M4_FLAGS, "-nostartfiles", "-nostdlib"]
        libs = ["-lm", "-lc", "-lgcc"]
    else:
        cc, nm = tool("gcc", "gcc"), "nm"
        objs = _compile(cc, HOST_SIZE_FLAGS, sources, [gen_dir, API_DIR], work)
        link = [cc, "-nostartfiles", "-nostdlib", "-static"]
        libs = ["-lm", "-lc"]
    elf = work / f"{'-'.join(entries)}.elf"
    mp = elf.with_suffix(".map")
    undef = [f"-Wl,-u,{e}" for e in entries[1:]]
    run([*link, "-Wl,--gc-sections", f"-Wl,-e,{entries[0]}", *undef, f"-Wl,-Map={mp}",
         *map(str, objs), *libs, "-o", str(elf)], f"linking the {target} image")
    syms = {ln.split()[-1] for ln in run([nm, str(elf)], "nm").splitlines() if ln.strip()}
    return Image(elf, parse_map(mp.read_text()), syms, sorted(work.glob("*.ci")))


# ---------------------------------------------------------------------------- callgrind

def callgrind_calls(path: Path) -> dict[str, tuple[int, int]]:
    """{function: (calls, inclusive Ir)} summed over every call site of a callgrind output."""
    names: dict[str, str] = {}
    out: dict[str, list[int]] = {}
    pending = None
    for ln in Path(path).read_text().splitlines():
        m = re.match(r"^c?fn=\((\d+)\)(?: (.*))?$", ln)
        if m:
            if m.group(2):
                names[m.group(1)] = m.group(2)
            if ln.startswith("cfn="):
                pending = [names.get(m.group(1), m.group(1)), None]
            continue
        if ln.startswith("calls=") and pending is not None:
            pending[1] = int(ln.split("=")[1].split()[0])
            continue
        if pending is not None and pending[1] is not None and ln and (ln[0] in "+-*" or ln[0].isdigit()):
            cost = int(ln.split()[1]) if len(ln.split()) > 1 else 0
            acc = out.setdefault(pending[0], [0, 0])
            acc[0] += pending[1]
            acc[1] += cost
            pending = None
    return {k: (v[0], v[1]) for k, v in out.items()}


def host_instructions(gen_dir: Path, work: Path, n: int, fs: float) -> dict[str, float] | None:
    """Host instructions per call of each function (callgrind), or None without valgrind."""
    vg = shutil.which("valgrind")
    if vg is None:
        return None
    cc = tool("gcc", "gcc")
    exe = work / "cost_driver"
    srcs = [*(Path(gen_dir) / g for g in GENERATED_C), API_DIR / "pneugen.c", CSRC / "cost_driver.c"]
    run([cc, "-std=c99", "-O2", "-ffp-contract=off", "-fno-math-errno", "-fno-inline-functions",
         "-D_DEFAULT_SOURCE", f"-I{gen_dir}", f"-I{API_DIR}", *map(str, srcs), "-lm", "-o", str(exe)],
        "compiling the cost driver")
    out = work / "callgrind.out"
    run([vg, "--tool=callgrind", f"--callgrind-out-file={out}", str(exe), str(n), repr(fs)],
        "valgrind callgrind")
    calls = callgrind_calls(out)
    return {k: c[1] / c[0] for k, c in calls.items() if c[0] and k.startswith("pneugen_")}


# ---------------------------------------------------------------------------- report

def host_ns_per_step(rig: Rig, seconds: float = 200.0, repeats: int = 5) -> dict:
    fs = rig.estimator.sample_rate
    t = np.arange(int(seconds * fs)) / fs
    y = 3e-3 * np.sin(2 * np.pi * (0.5 * t + 9.5 / (2 * seconds) * t**2))
    out = {}
    for real in ("float", "double"):
        c = CController(rig, real)
        ts = [c.run(y).seconds / len(y) * 1e9 for _ in range(repeats)]
        out[real] = statistics.median(ts)
    return out


def cost_report(rig: Rig, gen_dir: Path | None = None, timing: bool = True,
                callgrind_samples: int = 20000) -> dict:
    """The cost of the generated C for `rig` (generated afresh into a temporary folder when
    `gen_dir` is None)."""
    fns = functions(rig)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if gen_dir is None:
            gen_dir = tmp / "generated"
            gen_dir.mkdir()
            emit(rig, gen_dir)
        m4_step = link_image(gen_dir, tmp / "m4_step", "m4", ("pneugen_step",))
        m4_all = link_image(gen_dir, tmp / "m4_all", "m4", ("pneugen_step", "pneugen_init"))
        host_all = link_image(gen_dir, tmp / "host_all", "host", ("pneugen_step", "pneugen_init"))
        instr = host_instructions(gen_dir, tmp / "host_all", callgrind_samples,
                                  rig.estimator.sample_rate)
        stack = stack_depth(m4_all.ci_files, ["pneugen_step", "pneugen_init"], m4_all.elf,
                            tool("arm-none-eabi-objdump", "gcc-arm-none-eabi"))
        rows = []
        for stem, lst in fns.items():
            for f in lst:
                ops = flop_count(f)
                rows.append({
                    "function": f.name(), "file": f"{stem}.c", "ops": ops["total"],
                    "ops_by_kind": {k: v for k, v in ops.items() if k != "total"},
                    "sz_arg": int(f.sz_arg()), "sz_res": int(f.sz_res()),
                    "sz_iw": int(f.sz_iw()), "sz_w": int(f.sz_w()),
                    "host_bytes": host_all.function_bytes(f"{stem}.o", f.name()),
                    "m4_bytes": m4_all.function_bytes(f"{stem}.o", f.name()),
                    "host_instructions_per_call": None if instr is None else instr.get(f.name()),
                })
        api = [{"function": s.name.removeprefix(".text."), "m4_bytes": s.size}
               for s in m4_all.sections if s.obj == "pneugen.o" and s.output == ".text"]
        ours = {f"{st}.o" for st in fns} | {"pneugen.o"}
        lib = sorted(((s.name.removeprefix(".text."), s.obj, s.size) for s in m4_step.sections
                      if s.output == ".text" and s.obj not in ours), key=lambda x: -x[2])
        ram = m4_step.size((".data", ".bss"))
        rep = {
            "model": rig.file.rig.name or Path(rig.source).stem, "estimator": rig.estimator.kind,
            "sample_rate": rig.estimator.sample_rate,
            "functions": rows,
            "api_m4": api,
            "library_m4": [{"function": n, "object": o, "m4_bytes": b} for n, o, b in lib],
            "step": {
                "m4_code_bytes": m4_step.size((".text",)),
                "m4_rodata_bytes": m4_step.size((".rodata",)),
                "m4_flash_bytes": m4_step.size((".text", ".rodata", ".data")),
                "m4_ram_bytes": ram,
                "m4_stack_bytes": stack["pneugen_step"]["bytes"],
                "m4_stack_path": stack["pneugen_step"]["path"],
                "m4_ram_with_stack_bytes": ram + stack["pneugen_step"]["bytes"],
                "host_instructions": None if instr is None else instr.get("pneugen_step"),
            },
            "init": {"m4_stack_bytes": stack["pneugen_init"]["bytes"],
                     "m4_flash_bytes_with_init": m4_all.size((".text", ".rodata", ".data"))},
            "stack_unknown_frames": stack["unknown_frames"],
            "forbidden_symbols": sorted(s for s in m4_all.symbols if FORBIDDEN.match(s)),
        }
    if timing:
        rep["step"]["host_ns_per_step"] = host_ns_per_step(rig)
    return rep


def format_report(rep: dict) -> str:
    lines = [f"generated C cost: {rep['model']}, {rep['estimator']} estimator, "
             f"{rep['sample_rate']:g} Hz",
             f"{'function':28s} {'ops':>5s} {'arg':>4s} {'res':>4s} {'iw':>3s} {'w':>4s} "
             f"{'host B':>7s} {'M4 B':>6s} {'host instr/call':>16s}"]
    for r in rep["functions"]:
        hi = r["host_instructions_per_call"]
        lines.append(f"{r['function']:28s} {r['ops']:5d} {r['sz_arg']:4d} {r['sz_res']:4d} "
                     f"{r['sz_iw']:3d} {r['sz_w']:4d} {r['host_bytes']:7d} {r['m4_bytes']:6d} "
                     f"{'n/a' if hi is None else f'{hi:.0f}':>16s}")
    lines.append("C API (hand-written), M4 bytes: " + ", ".join(
        f"{a['function']} {a['m4_bytes']}" for a in rep["api_m4"]))
    lines.append("library code in the step image (newlib), M4 bytes: " + ", ".join(
        f"{a['object']} {a['m4_bytes']}" for a in rep["library_m4"]))
    s = rep["step"]
    lines.append(f"step image (pneugen_step and all it calls, Cortex-M4F -Os): code "
                 f"{s['m4_code_bytes']} B + const {s['m4_rodata_bytes']} B; RAM {s['m4_ram_bytes']} B "
                 f"+ stack {s['m4_stack_bytes']} B ({' -> '.join(s['m4_stack_path'])})")
    if s.get("host_instructions") is not None:
        lines.append(f"host instructions per step (callgrind): {s['host_instructions']:.0f}")
    if "host_ns_per_step" in s:
        lines.append("host time per step (SIL library, 200 s chirp, median of 5): " + ", ".join(
            f"{k} {v:.0f} ns" for k, v in s["host_ns_per_step"].items()))
    lines.append(f"with the start-up routine: flash {rep['init']['m4_flash_bytes_with_init']} B, "
                 f"init stack {rep['init']['m4_stack_bytes']} B")
    lines.append("forbidden symbols (double helpers, heap, stdio): "
                 + (", ".join(rep["forbidden_symbols"]) or "none"))
    if rep["stack_unknown_frames"]:
        lines.append("stack frames not found (counted as 0): " + ", ".join(rep["stack_unknown_frames"]))
    kind = rep["estimator"]
    b = CODEGEN[kind]
    lines.append(verdict(f"{kind} step code <= {b['code_bytes']} B", s["m4_code_bytes"] + s["m4_rodata_bytes"],
                         b["code_bytes"]))
    lines.append(verdict(f"{kind} step RAM incl. stack <= {b['ram_bytes']} B",
                         s["m4_ram_with_stack_bytes"], b["ram_bytes"]))
    return "\n".join(lines)
