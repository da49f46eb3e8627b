"""`pneugen generate`: the model file -> C sources through CasADi's CodeGenerator.

Emitted (one C file and header per group, prefix `pneugen_`):
    pneugen_estimator.c/.h   the four pieces of the windowed estimator's step (input, update,
                             evaluate, output; `WindowedEstimator.piece_functions`); with
                             [estimator] source = "observer" the update and evaluate, and the
                             board front end's three, whose input and output contain the
                             estimator's (front_input, front_output, front_commit:
                             `control.board.BoardFront.piece_functions`)
    pneugen_controller.c/.h  the switching controller's step, |X/Y|^2 coefficients as an input
    pneugen_init.c/.h        the start-up routine: static (p, z) reading -> M, omega_tr, f_tr,
                             T_tr, valid, the coefficients (`identify.mass`)
    pneugen_model.h          the rig's parameters, initial states, layout constants, and what the
                             sources were built from (model sha256, generator sha256, CasADi)
    pneugen_pil_protocol.h   the PIL protocol (`codegen.pil_protocol`): frames, flags, fault bits

The committed variant is float32 and float-clean in the source (`floatclean`); a double variant
(same functions, casadi_real = double) is generated for the SIL reference build only. Each file
starts with a "do not edit" banner. Generation writes to a temporary folder and replaces the
output folder in one rename, so an interrupted run never leaves half a `generated/`.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .. import __version__
from ..config.timing import Timing
from ..control import laws
from ..control.board import BoardFront
from ..errors import ModelFileError, PneugenError
from ..estimators.windowed import WindowedEstimator
from . import pil_protocol
from ..identify.mass import mod2_layout, static_reading_function
from ..model.formulas import formulas
from ..model.rigfile import Rig, check_static_reading
from ..toolchain import BUILD, GENERATED, PKG
from ..model.sensors import lvdt_adc, pressure_adc
from ..sim.loop import board_front
from .floatclean import float_clean, float_clean_problems, void_unused

DEFAULT_OUT = GENERATED
# the sources whose change changes what is generated (their hash goes into pneugen_model.h)
GENERATOR_SOURCES = ("config", "model", "estimators", "control", "identify", "codegen/generate.py",
                     "codegen/floatclean.py", "codegen/pil_protocol.py", "symbolic.py")


@dataclass(frozen=True)
class CodegenConfig:
    """How the C is emitted (SymForce-style typed configuration)."""

    real: str = "float"  # "float" (committed, firmware) or "double" (SIL reference build)
    prefix: str = "pneugen_"
    strip_null_checks: bool = True  # the C API always passes every argument

    def check(self) -> None:
        if self.real not in ("float", "double"):
            raise PneugenError(f"codegen: real = {self.real!r}: must be 'float' or 'double'")
        if not re.fullmatch(r"[A-Za-z_]\w*", self.prefix):
            raise PneugenError(f"codegen: prefix = {self.prefix!r}: must be a C identifier prefix")


def generator_hash() -> str:
    h = hashlib.sha256()
    files = []
    for src in GENERATOR_SOURCES:
        p = PKG / src
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    for f in files:
        h.update(str(f.relative_to(PKG)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def validate(rig: Rig) -> None:
    """Refuse, before writing anything, a model the generator cannot honour."""
    # every key is finite and in its range (config/); there window_max x sample_rate x 2 stays
    # below 2^24, where float32 stops counting the windows' samples exactly
    vals = rig.values()
    bad = [str(k) for k, v in vals.items() if not np.isfinite(v)]
    if bad:
        raise ModelFileError(f"{rig.source}: non-finite parameters: {', '.join(bad)}")
    check_static_reading(rig)  # the board's start-up reading within its sensor's range
    f = formulas(rig)  # also refuses a statically unstable spring
    if not np.isfinite(f.omega_tr):
        raise ModelFileError(f"{rig.source}: omega_tr is not finite")


def front_of(rig: Rig) -> BoardFront | None:
    """The board's front end the C runs ([estimator] source = "observer": the base-motion
    observer and the re-armed estimator, `sim.loop.board_front` of the board's configuration),
    or None (source = "direct": the estimator on the measured channel)."""
    return board_front(rig, laws.loop_law(rig, rig.estimator.sample_rate), "response")


def functions(rig: Rig, prefix: str = "pneugen_") -> dict[str, list[ca.Function]]:
    """The CasADi functions per output file stem."""
    est = WindowedEstimator(rig.estimator)
    front = front_of(rig)
    pieces = est.piece_functions(prefix)
    if front is not None:  # its input and output pieces contain the estimator's
        own = ("est_update", "est_evaluate") + (("est_input", "est_output") if front.check
                                                else ())
        # with the LVDT cross-check the estimator runs on the LVDT as well: its own pieces
        pieces = {**{k: pieces[k] for k in own}, **front.piece_functions(prefix)}
    pieces = list(pieces.values())
    return {
        f"{prefix}estimator": pieces,
        f"{prefix}controller": [laws.step_function(rig, f"{prefix}controller_step", front)],
        f"{prefix}init": [static_reading_function(rig, f"{prefix}init_reading")],
    }


def config_hash(rig: Rig) -> str:
    """sha256 of the tables the generated C depends on besides the model file's text: a rig
    changed in code (`Rig.with_estimator`, `sim.loop.c_rig`) generates other sources; the
    plant's own overrides (`Rig.with_damping`) do not (the C is generated from the model)."""
    f = rig.file
    text = repr((f.estimator, f.controller, f.valves, f.sensors, f.firmware))
    return hashlib.sha256(text.encode()).hexdigest()


def _literal(v: float, real: str) -> str:
    if real == "float":
        s = f"{float(np.float32(v)):.9g}"
        if "e" not in s and "." not in s and "n" not in s:
            s += "."
        return s + "f"
    s = repr(float(v))
    return s if ("e" in s or "." in s) else s + "."


def _array(name: str, values, real: str, dims: str = "") -> str:
    a = np.asarray(values, float)
    if a.ndim == 2:
        vals = ", ".join("{" + ", ".join(_literal(v, real) for v in row) + "}" for row in a)
    else:
        vals = ", ".join(_literal(v, real) for v in np.ravel(a))
    return f"static const casadi_real {name}{dims} = {{{vals}}};"


def _provenance(rig: Rig, real: str, gen_hash: str, P: str) -> list[str]:
    return [f"#ifndef {P}MODEL_H", f"#define {P}MODEL_H", "",
            "#ifndef casadi_real", f"#define casadi_real {real}", "#endif", "",
            "/* what these sources were generated from */",
            f'#define {P}MODEL_NAME {c_string(rig.file.rig.name or Path(rig.source).stem)}',
            f'#define {P}MODEL_SHA256 "{rig.sha256}"',
            f'#define {P}GENERATOR_SHA256 "{gen_hash}"',
            f'#define {P}CONFIG_SHA256 "{config_hash(rig)}"',
            f'#define {P}CASADI_VERSION "{ca.__version__}"',
            f'#define {P}PNEUGEN_VERSION "{__version__}"', ""]


def _estimator_defines(est: WindowedEstimator, P: str) -> list[str]:
    lay = est.layout
    lines = ["/* estimator ([estimator]) */",
             f"#define {P}EST_CHIRP {1 if lay.chirp else 0}",
             f"#define {P}EST_CHAINS {est.cfg.chains}",
             f"#define {P}EST_CHAIN_SIZE {len(lay.chain_fields)}",
             f"#define {P}EST_GLOB_SIZE {len(lay.global_fields)}"]
    lines += [f"#define {P}EST_{fld.upper()}_INDEX {lay.chain_fields.index(fld)}"
              for fld in ("active", "w", "wf", "wq")]
    lines.append(f"#define {P}EST_NOISE_INDEX {lay.global_fields.index('noise')} "
                 "/* global: the input's noise variance */")
    return lines + ["/* chain fields: " + ", ".join(lay.chain_fields) + " */",
                    "/* global fields: " + ", ".join(lay.global_fields) + " */", ""]


def _front_defines(rig: Rig, front: BoardFront | None, P: str) -> list[str]:
    lines = ["/* the board front end ([estimator] source): 1 = the base-motion observer on the",
             "   LVDT and the spring pressure, the estimator on its y_hat, re-armed at valve",
             "   moves (control/board.py); 0 = the estimator on the measured channel */",
             f"#define {P}FRONT_OBSERVER {0 if front is None else 1}",
             "/* the LVDT cross-check of the transient law's target ([estimator] lvdt_check,",
             "   control/lvdt_check.py): the estimator on the LVDT as well */",
             f"#define {P}LVDT_CHECK {0 if front is None or front.check is None else 1}"]
    if front is None:
        return lines + [""]
    parts = front.initial_parts()
    if "check" in parts:
        lines.append(f"#define {P}FRONT_CHECK_SIZE {len(parts['check'])}")
    return lines + [
        f"#define {P}FRONT_OBS_SIZE {len(parts['obs'])}",
        f"#define {P}FRONT_EXTRA_SIZE {len(parts['extra'])}",
        f"#define {P}FRONT_TRACK_SIZE {len(parts['track'])}",
        f"#define {P}FRONT_UPDATE_SIZE {front.update_size}",
        f"#define {P}FRONT_DELAY {front.delay} /* samples: a valve command acts this late */",
        f"#define {P}LAW_SHARED {1 if laws.shares_observer(rig, front) else 0}",
        f"#define {P}EST_STUCK_SAMPLES {front.cfg.stuck_samples}", ""]


def _controller_defines(rig: Rig, P: str) -> list[str]:
    ctl_init, ctl_valves, ctl_safe = laws.layout(rig)
    safe_pipe = laws.switching(rig, rig.estimator.sample_rate).safe
    return ["/* controller ([controller]) and pipes; a configuration is a valve state: the",
            "   paper law's are the pipes, the transient law's the pipes then all shut */",
            f"#define {P}N_PIPES {len(rig.pipes)}",
            f"#define {P}SAFE_PIPE {safe_pipe}",
            f"#define {P}LAW_TRANSIENT {1 if rig.file.controller.law == 'transient' else 0}",
            f"#define {P}N_CONFIGS {len(ctl_valves)}",
            f"#define {P}SAFE_CONFIG {ctl_safe}",
            f"#define {P}CTL_STATE_SIZE {len(ctl_init)}",
            f"#define {P}MOD2_SIZE {len(mod2_layout(rig))}",
            "/* mod2 layout: " + ", ".join(mod2_layout(rig)) + " */", ""]


def _sensor_firmware_defines(rig: Rig, real: str, P: str) -> list[str]:
    sens, fw, fs = rig.file.sensors, rig.file.firmware, rig.estimator.sample_rate
    la, pa = lvdt_adc(sens), pressure_adc(sens)  # counts -> SI: (counts - zero) lsb
    tm = Timing.of(rig)
    return ["/* sensors ([sensors]): ADC counts -> SI; the LVDT reads the sprung mass's",
            "   displacement, zero at the nominal height, height = HEIGHT_NOMINAL + x */",
            f"#define {P}LVDT_BITS {sens.lvdt_bits}",
            f"#define {P}LVDT_LSB {_literal(la.lsb, real)}",
            f"#define {P}LVDT_ZERO_COUNTS {la.zero}",
            f"#define {P}PRESSURE_BITS {sens.pressure_bits}",
            f"#define {P}PRESSURE_LSB {_literal(pa.lsb, real)}",
            "/* [sensors] base_lvdt: a second LVDT on the actuator (the base motion, same",
            "   range and bits), read by the board's HAL as the estimator's measured channel */",
            f"#define {P}BASE_LVDT {1 if sens.base_lvdt else 0}", "",
            "/* firmware ([firmware]) */",
            f"#define {P}FW_STARTUP_SAMPLES {tm.startup}",
            f"#define {P}FW_RECOVER_SAMPLES {tm.fw_recover}",
            f"#define {P}FW_WATCHDOG_MS {max(1, int(round(fw.watchdog_timeout * 1e3)))}",
            f"#define {P}FW_CPU_HZ {int(round(fw.cpu_clock))}u",
            f"#define {P}FW_SAMPLE_PERIOD_CYCLES {int(round(fw.cpu_clock / fs))}u",
            f"#define {P}FW_STUCK_FAULT_SAMPLES {fw.stuck_fault_samples}",
            f"#define {P}SAMPLE_RATE_HZ {int(round(fs))}", "",
            "/* the rig file's operating point (the nominal coefficients' start-up reading) */",
            f"#define {P}HEIGHT_NOMINAL {_literal(rig.z0, real)}",
            f"#define {P}P_GAUGE_NOMINAL {_literal(rig.static_gauge_pressure, real)}", ""]


def _initial_arrays(rig: Rig, est: WindowedEstimator, real: str, prefix: str,
                    front: BoardFront | None) -> list[str]:
    P = prefix.upper()
    lay = est.layout
    chains, glob = lay.split(est.initial_state())
    ctl_init, ctl_valves, _ = laws.layout(rig)
    ctl = laws.switching(rig, rig.estimator.sample_rate)
    return [_array(f"{prefix}est_chain_init", [[c[k] for k in lay.chain_fields] for c in chains],
                   real, f"[{P}EST_CHAINS][{P}EST_CHAIN_SIZE]"),
            _array(f"{prefix}est_glob_init", [glob[k] for k in lay.global_fields], real,
                   f"[{P}EST_GLOB_SIZE]"),
            _array(f"{prefix}ctl_state_init", ctl_init, real, f"[{P}CTL_STATE_SIZE]"),
            f"static const unsigned {prefix}config_valves[{P}N_CONFIGS] = {{"
            + ", ".join(f"{v}u" for v in ctl_valves) + "};",
            _array(f"{prefix}mod2_nominal", ctl.coefficient_vector(), real, f"[{P}MOD2_SIZE]"),
            *_front_arrays(front, real, prefix), ""]


def _front_arrays(front: BoardFront | None, real: str, prefix: str) -> list[str]:
    if front is None:
        return []
    P = prefix.upper()
    parts = front.initial_parts()
    return [_array(f"{prefix}front_{k}_init", parts[k], real, f"[{P}FRONT_{k.upper()}_SIZE]")
            for k in ("obs", "extra", "track", "check") if k in parts]


def model_header(rig: Rig, real: str, gen_hash: str, prefix: str = "pneugen_") -> str:
    """pneugen_model.h: provenance, then what the C API and the firmware read."""
    est = WindowedEstimator(rig.estimator)
    front = front_of(rig)
    P = prefix.upper()
    lines = (_provenance(rig, real, gen_hash, P) + _estimator_defines(est, P)
             + _front_defines(rig, front, P) + _controller_defines(rig, P)
             + _sensor_firmware_defines(rig, real, P)
             + _initial_arrays(rig, est, real, prefix, front) + [f"#endif /* {P}MODEL_H */", ""])
    return "\n".join(lines)


def c_string(text: str) -> str:
    """A C string literal of any text: printable ASCII as is (quote and backslash escaped),
    everything else as octal escapes of its UTF-8 bytes."""
    out = []
    for b in text.encode("utf-8"):
        ch = chr(b)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= b < 127 and ch != "?":  # '?' escaped too: no trigraphs
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def comment_text(text: str) -> str:
    """Any text made safe inside a C comment: printable ASCII only, no comment end."""
    s = "".join(ch if 32 <= ord(ch) < 127 else "?" for ch in text)
    return s.replace("*/", "* /")


def _banner(rig: Rig, gen_hash: str) -> str:
    return (f"/* DO NOT EDIT. Generated by pneugen {__version__} (`pneugen generate`) from "
            f"{comment_text(Path(rig.source).name)},\n   model sha256 {rig.sha256},\n   generator sha256 "
            f"{gen_hash}, CasADi {ca.__version__}.\n   Change the model file or the generator and "
            f"regenerate; `pneugen generate --check` detects a stale copy. */\n")


_NULL_ARG = re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_NULL_RES = re.compile(r"if \(res\[(\d+)\]!=0\) ")


def _postprocess(text: str, cfg: CodegenConfig, banner: str) -> str:
    if cfg.strip_null_checks:
        text = _NULL_ARG.sub(r"arg[\1][\2]", text)
        text = _NULL_RES.sub("", text)
    # CasADi's header line carries no date; drop its ownership blurb only, keep its version line
    if cfg.real == "float":
        text = float_clean(text)
    else:
        text = void_unused(text)
    return banner + text


def emit(rig: Rig, out_dir: Path, cfg: CodegenConfig | None = None) -> list[Path]:
    """Generate every file into out_dir (which is created; it should be empty)."""
    cfg = cfg or CodegenConfig()
    cfg.check()
    validate(rig)
    gen_hash = generator_hash()
    banner = _banner(rig, gen_hash)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for stem, fns in functions(rig, cfg.prefix).items():
        # CasADi's prefix names each file's internal symbols (casadi_version...): one per file
        opts = {"casadi_real": cfg.real, "casadi_int": "int", "with_header": True,
                "with_mem": False, "with_export": False, "include_math": cfg.real == "double",
                "static_aux": True, "avoid_stack": False, "prefix": f"{stem}_", "verbose": False}
        with tempfile.TemporaryDirectory() as tmp:
            cg = ca.CodeGenerator(f"{stem}.c", opts)
            for f in fns:
                cg.add(f)
            cg.generate(tmp + os.sep)
            for ext in (".c", ".h"):
                text = Path(tmp, stem + ext).read_text()
                text = _postprocess(text, cfg, banner)
                if ext == ".c":
                    text = text.replace("#ifdef __cplusplus", f'#include "{stem}.h"\n\n#ifdef __cplusplus', 1)
                if cfg.real == "float":
                    probs = float_clean_problems(text)
                    if probs:
                        raise PneugenError(f"codegen: {stem}{ext} is not float-clean: {probs[0]}")
                p = out_dir / f"{stem}{ext}"
                p.write_text(text)
                written.append(p)
    mh = out_dir / f"{cfg.prefix}model.h"
    mh.write_text(banner + model_header(rig, cfg.real, gen_hash, cfg.prefix))
    written.append(mh)
    ph = out_dir / f"{cfg.prefix}pil_protocol.h"
    ph.write_text(banner + pil_protocol.header())
    written.append(ph)
    readme = out_dir / "README.md"
    readme.write_text(
        "# Generated C (do not edit)\n\n"
        f"Generated by `pneugen generate` from `{Path(rig.source).name}` (model sha256 "
        f"`{rig.sha256[:16]}...`) with CasADi {ca.__version__}. The hand-written C API that "
        "owns the state and calls these functions is `firmware/api/pneugen.c`.\n\n"
        "Regenerate after changing the model or the generator: `pneugen generate`; check a "
        "committed copy: `pneugen generate --check`.\n")
    written.append(readme)
    written.append(_write_manifest(out_dir, written))
    return written


MANIFEST = "MANIFEST"
MANIFEST_HEAD = "pneugen generated folder: `pneugen generate` replaces it whole; sha256 and name"


def _write_manifest(out_dir: Path, files: list[Path]) -> Path:
    """The folder's manifest: it says that pneugen generated the folder, and which files."""
    lines = [MANIFEST_HEAD] + [f"{hashlib.sha256(f.read_bytes()).hexdigest()}  {f.name}"
                               for f in sorted(files)]
    p = Path(out_dir) / MANIFEST
    p.write_text("\n".join(lines) + "\n")
    return p


def _check_replaceable(out_dir: Path) -> None:
    """Refuse to replace a folder pneugen did not generate: a non-empty folder must carry the
    manifest and nothing beyond the files it lists (nothing of the user's is deleted)."""
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise PneugenError(f"{out_dir} exists and is not a folder")
    present = {p.name for p in out_dir.iterdir()}
    if not present:
        return
    try:
        text = (out_dir / MANIFEST).read_text()
    except (OSError, UnicodeDecodeError):
        text = ""
    if not text.startswith(MANIFEST_HEAD):
        raise PneugenError(f"{out_dir} is not empty and was not generated by pneugen (no "
                           f"{MANIFEST}): refusing to replace it; give an empty or new folder")
    listed = {ln.split("  ", 1)[1] for ln in text.splitlines()[1:] if "  " in ln} | {MANIFEST}
    extra = sorted(present - listed)
    if extra:
        raise PneugenError(f"{out_dir} holds files pneugen did not generate ({', '.join(extra[:3])}"
                           f"{', ...' if len(extra) > 3 else ''}): refusing to replace it")


def generate(rig: Rig, out_dir: Path = DEFAULT_OUT, cfg: CodegenConfig | None = None) -> dict:
    """Generate into a temporary sibling folder, then swap it in (never half a generated/)."""
    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    _check_replaceable(out_dir)
    parent = out_dir.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise PneugenError(f"cannot create {parent}: {e.strerror}") from None
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=parent))
    try:
        files = emit(rig, tmp, cfg)
        old = None
        if out_dir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old.", dir=parent))
            os.replace(out_dir, old / "x")
        os.replace(tmp, out_dir)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"files": [str(out_dir / f.name) for f in files], "seconds": time.perf_counter() - t0}


def _header_hashes(gen_dir: Path) -> tuple[str | None, ...]:
    """(model sha256, generator sha256, configuration sha256) that gen_dir/pneugen_model.h was
    generated from."""
    try:
        text = (Path(gen_dir) / "pneugen_model.h").read_text()
    except OSError:
        return None, None, None
    found = [re.search(rf'_{k}_SHA256 "(\w+)"', text) for k in ("MODEL", "GENERATOR", "CONFIG")]
    return tuple(m.group(1) if m else None for m in found)


def model_sources(rig: Rig) -> Path:
    """The float sources of this model: generated/ when its header carries the model's, the
    generator's and the configuration's sha256, else generated once into
    build/gen/<model sha>-<generator sha>-<configuration sha>/."""
    want = (rig.sha256, generator_hash(), config_hash(rig))
    if _header_hashes(DEFAULT_OUT) == want:
        return DEFAULT_OUT
    out = BUILD / "gen" / f"{want[0][:16]}-{want[1][:8]}-{want[2][:8]}"
    if _header_hashes(out) != want:
        generate(rig, out)
    return out


def check(rig: Rig, out_dir: Path = DEFAULT_OUT) -> str:
    """'' if out_dir equals a fresh generation, else a unified diff (first differences)."""
    import difflib

    with tempfile.TemporaryDirectory() as tmp:
        fresh = emit(rig, Path(tmp))
        diffs = []
        names = {f.name for f in fresh} | ({f.name for f in Path(out_dir).iterdir()}
                                           if Path(out_dir).is_dir() else set())
        for name in sorted(names):
            a = Path(out_dir) / name
            b = Path(tmp) / name
            ta = a.read_text().splitlines(keepends=True) if a.exists() else []
            tb = b.read_text().splitlines(keepends=True) if b.exists() else []
            if ta != tb:
                diffs += list(difflib.unified_diff(ta, tb, f"committed/{name}", f"fresh/{name}",
                                                   n=1))[:40]
        return "".join(diffs)
