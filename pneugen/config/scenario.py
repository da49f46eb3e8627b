"""The tables of a scenario file (TOML, `models/scenarios/`): the excitation and the loop.

Loading and frequency names are in `sim.scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass

from .schema import nonnegative, one_of, param, positive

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


@dataclass(frozen=True)
class ScenarioFile:
    excitation: Excitation = param("")
    loop: Loop = param("", default=Loop())
    name: str = param("", default="")
    description: str = param("", default="")
