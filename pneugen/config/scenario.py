"""The tables of a scenario file (TOML, `models/scenarios/`): the excitation and the loop.

Loading and frequency names are in `sim.scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass

import re

from .schema import Rule, identifier, in_range, one_of, optional_identifier, param, text_line

MAX_DURATION = 3600.0  # s: one hour of rig time at most (memory and run time stay bounded)
F_RANGE = (0.01, 100.0)  # Hz: any frequency a scenario names
# a frequency by name: "peak:<pipe>" (that pipe's resonance) or "f_tr", times an optional factor
FREQUENCY_NAME = re.compile(r"^\s*(peak:(?P<pipe>[A-Za-z][A-Za-z0-9_]{0,31})|f_tr)\s*"
                            r"(\*\s*(?P<k>[0-9]+(\.[0-9]*)?([eE][+-]?[0-9]+)?))?\s*$")


def _frequency(v) -> str | None:
    if isinstance(v, str):
        m = FREQUENCY_NAME.match(v)
        if not m:
            return "must be a number (Hz), 'peak:<pipe>', 'f_tr' or '<name>*<factor>'"
        k = float(m.group("k") or 1.0)
        return None if 0.05 <= k <= 20 else "the factor must be in [0.05, 20]"
    return in_range(*F_RANGE)(v)


frequency: Rule = _frequency
frequency.text = (f"in [{F_RANGE[0]:g}, {F_RANGE[1]:g}] Hz, or 'peak:<pipe>', 'f_tr', "
                  f"'<name>*<factor>' with factor in [0.05, 20]")


def _loop_rate(v) -> str | None:
    return None if v == 0 or 50 <= v <= 50000 else "must be 0 or in [50, 50000]"


loop_rate: Rule = _loop_rate
loop_rate.text = "0, or in [50, 50000]"

KINDS = ("piecewise", "harmonic", "chirp", "csv", "road")
ROAD_CLASSES = "ABCDEFGH"


@dataclass(frozen=True)
class Segment:
    duration: float = param("s", in_range(1e-3, MAX_DURATION), doc="segment duration")
    amplitude: float = param("m", in_range(1e-7, 0.1), doc="segment amplitude")
    frequency: float | str = param("Hz", frequency, doc="Hz, or 'peak:<pipe>', 'f_tr', 'f_tr*<factor>'")


@dataclass(frozen=True)
class Excitation:
    kind: str = param("", one_of(*KINDS), doc="the excitation's signal model")
    noise_variance: float = param("m^2", in_range(0, 1e-4), default=0.0,
                                  doc="white noise added to the measured channel")
    seed: int = param("", in_range(0, 2**32 - 1), default=1, doc="random generator seed")
    segment: tuple[Segment, ...] = param("", default=())
    amplitude: float | None = param("m", in_range(1e-7, 0.1), default=None, doc="chirp amplitude")
    f_start: float | None = param("Hz", in_range(*F_RANGE), default=None, doc="chirp start")
    f_end: float | None = param("Hz", in_range(*F_RANGE), default=None, doc="chirp end")
    duration: float | None = param("s", in_range(1e-3, MAX_DURATION), default=None,
                                    doc="chirp or road duration")
    phase: float = param("rad", in_range(-100, 100), default=0.0, doc="initial phase")
    path: str | None = param("", default=None,
                            doc="csv: signal file (columns t,y), relative to the scenario")
    road_class: str | None = param("", one_of(*ROAD_CLASSES), default=None,
                                  doc="road: ISO 8608 class")
    speed: float | None = param("m/s", in_range(0.1, 100), default=None, doc="road: vehicle speed")
    f_low: float = param("Hz", in_range(*F_RANGE), default=0.5, doc="road: lowest frequency")
    f_high: float = param("Hz", in_range(*F_RANGE), default=20.0, doc="road: highest frequency")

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
        total = sum(s.duration for s in self.segment)
        if total > MAX_DURATION:
            return (f"the segments last {total:g} s in all: at most {MAX_DURATION:g} s "
                    f"(one hour of rig time)")
        return None


@dataclass(frozen=True)
class Switch:
    time: float = param("s", in_range(0, MAX_DURATION), doc="when the valves switch")
    pipe: str = param("", identifier, doc="the pipe opened then")


@dataclass(frozen=True)
class Loop:
    measured: str = param("", one_of("response", "excitation"), default="response",
                          doc="the estimator's channel: the LVDT on the sprung mass, or y")
    modes: tuple[str, ...] = param("", default=(), doc="modes run by default (see simulate)")
    initial_pipe: str = param("", optional_identifier, default="",
                              doc="scheduled/passive start ('' = the safe pipe)")
    switch: tuple[Switch, ...] = param("", default=())
    settle_time: float = param("s", in_range(0, MAX_DURATION), default=1.0,
                               doc="rms and peak of x are taken after this time")
    sample_rate: float = param("Hz", loop_rate, default=0.0,
                               doc="the loop's sample rate this scenario was made for "
                                   "(0: the model file's [estimator] sample_rate)")
    plant_valve_delay: float | None = param("s", in_range(0.0, 0.1), default=None,
                                            doc="the plant's true valve delay (absent: the "
                                                "model file's [valves] delay, the controller's)")


@dataclass(frozen=True)
class ScenarioFile:
    excitation: Excitation = param("")
    loop: Loop = param("", default=Loop())
    name: str = param("", text_line(64), default="", doc="scenario name (default: the file's)")
    description: str = param("", text_line(200), default="", doc="free text")
