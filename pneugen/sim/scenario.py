"""Scenario files (TOML, `models/scenarios/`): the excitation and how the loop measures it.

    [excitation]
    kind = "piecewise" | "harmonic" | "chirp" | "csv" | "road"
    noise_variance = 5.0e-9     # m^2, added to the measured channel
    seed = 1
    [[excitation.segment]]      # piecewise / harmonic: duration (s), amplitude (m), frequency
    duration = 10.0             #   frequency in Hz, or "peak:<pipe>" (that pipe's resonance),
    amplitude = 3.0e-3          #   "f_tr" (the transition frequency), "f_tr*1.2" ...
    frequency = 2.0
    # chirp: amplitude, f_start, f_end, duration
    # csv:   path (columns t,y; relative to the scenario file)
    # road:  road_class ("A".."H", ISO 8608), speed (m/s), duration, f_low, f_high (Hz)
    [loop]
    measured = "response"       # "response" (LVDT on the sprung mass, x) or "excitation" (y)
    modes = ["adaptive", "oracle", "passive:narrow", "passive:wide", "passive:optimal"]
    initial_pipe = ""           # scheduled/passive start ("" = the controller's safe pipe)
    [[loop.switch]]             # a scheduled switch (Fig. 10): mode "scheduled"
    time = 2.0
    pipe = "wide"
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path


from ..errors import ModelFileError
from ..model import numeric as N
from ..model.rigfile import Rig
from ..schema import build, in_range, nonnegative, one_of, param, positive

KINDS = ("piecewise", "harmonic", "chirp", "csv", "road")
ROAD_CLASSES = "ABCDEFGH"


@dataclass(frozen=True)
class Segment:
    duration: float = param("s", positive)
    amplitude: float = param("m", positive)
    frequency: float | str = param("Hz", doc="Hz, or 'peak:<pipe>', 'f_tr', 'f_tr*<factor>'")


@dataclass(frozen=True)
class Excitation:
    kind: str = param("", one_of(*KINDS))
    noise_variance: float = param("m^2", nonnegative, default=0.0)
    seed: int = param("", default=1)
    segment: tuple[Segment, ...] = param("", default=())
    amplitude: float | None = param("m", positive, default=None)
    f_start: float | None = param("Hz", positive, default=None)
    f_end: float | None = param("Hz", positive, default=None)
    duration: float | None = param("s", positive, default=None)
    phase: float = param("rad", default=0.0)
    path: str | None = param("", default=None)
    road_class: str | None = param("", one_of(*ROAD_CLASSES), default=None)
    speed: float | None = param("m/s", positive, default=None)
    f_low: float = param("Hz", positive, default=0.5)
    f_high: float = param("Hz", positive, default=20.0)

    def check(self) -> str | None:
        need = {"piecewise": ["segment"], "harmonic": ["segment"],
                "chirp": ["amplitude", "f_start", "f_end", "duration"], "csv": ["path"],
                "road": ["road_class", "speed", "duration"]}[self.kind]
        missing = [k for k in need if not getattr(self, k)]
        if missing:
            return f"kind = {self.kind!r} needs " + ", ".join(missing)
        if self.kind == "harmonic" and len(self.segment) != 1:
            return "kind = 'harmonic' takes exactly one [[excitation.segment]]"
        if self.kind == "road" and not self.f_low < self.f_high:
            return "need f_low < f_high"
        return None


@dataclass(frozen=True)
class Switch:
    time: float = param("s", nonnegative)
    pipe: str = param("")


@dataclass(frozen=True)
class Loop:
    measured: str = param("", one_of("response", "excitation"), default="response")
    modes: tuple[str, ...] = param("", default=())
    initial_pipe: str = param("", default="")
    switch: tuple[Switch, ...] = param("", default=())
    settle_time: float = param("s", nonnegative, default=1.0,
                               doc="rms and peak of x are taken after this time")
    sample_rate: float = param("Hz", nonnegative, default=0.0,
                               doc="the loop's sample rate this scenario was made for "
                                   "(0: the model file's [estimator] sample_rate)")
    plant_valve_delay: float | None = param("s", in_range(0.0, 0.1), default=None,
                                            doc="the plant's true valve delay (absent: the "
                                                "model file's [valves] delay, the controller's)")


@dataclass(frozen=True)
class ScenarioFile:
    excitation: Excitation = param("")
    loop: Loop = param("", default=Loop())
    name: str = param("", default="")
    description: str = param("", default="")


@dataclass(frozen=True)
class Scenario:
    file: ScenarioFile
    source: str
    base_dir: Path

    @property
    def name(self) -> str:
        return self.file.name or Path(self.source).stem


def load_scenario(path: str | Path) -> Scenario:
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ModelFileError(f"scenario file not found: {p}") from None
    except (IsADirectoryError, UnicodeDecodeError):
        raise ModelFileError(f"{p}: not a readable scenario file") from None
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ModelFileError(f"{p}: not valid TOML: {e}") from None
    f = build(ScenarioFile, table, str(p))
    return Scenario(f, str(p), p.parent)


# ------------------------------------------------------------------ frequencies by name
_FREQ = re.compile(r"^\s*(peak:(?P<pipe>[\w-]+)|f_tr)\s*(\*\s*(?P<k>[0-9.eE+-]+))?\s*$")


def resolve_frequency(value: float | str, rig: Rig, where: str) -> float:
    """A segment frequency: a number (Hz) or a name evaluated on the rig's derived model."""
    if isinstance(value, (int, float)):
        return float(value)
    m = _FREQ.match(value)
    if not m:
        raise ModelFileError(f"{where} = {value!r}: must be a number (Hz), 'peak:<pipe>', 'f_tr' "
                             f"or '<name>*<factor>'")
    if m.group("pipe"):
        f = N.peak(rig, rig.pipe(m.group("pipe")).restriction)[0] / (2 * math.pi)
    else:
        f = math.sqrt(N.value(rig, "omega_tr_sq")) / (2 * math.pi)
    return f * float(m.group("k") or 1.0)
