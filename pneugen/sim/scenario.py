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
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..config.scenario import FREQUENCY_NAME, ScenarioFile
from ..config.schema import build
from ..errors import ModelFileError
from ..model import numeric as N
from ..model.rigfile import Rig
from ..util import read_input

MAX_SCENARIO_BYTES = 2**20  # a scenario file larger than this is refused unread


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
        text = read_input(p, MAX_SCENARIO_BYTES, "scenario file", ModelFileError).decode("utf-8")
    except UnicodeDecodeError:
        raise ModelFileError(f"{p}: not a UTF-8 text file") from None
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ModelFileError(f"{p}: not valid TOML: {e}") from None
    f = build(ScenarioFile, table, str(p))
    return Scenario(f, str(p), p.parent)


# ------------------------------------------------------------------ frequencies by name
def resolve_frequency(value: float | str, rig: Rig, where: str) -> float:
    """A segment frequency: a number (Hz) or a name evaluated on the rig's derived model
    (the file's rule, `config.scenario.frequency`, has already checked its form)."""
    if isinstance(value, (int, float)):
        return float(value)
    m = FREQUENCY_NAME.match(value)
    if not m:
        raise ModelFileError(f"{where} = {value!r}: must be a number (Hz), 'peak:<pipe>', 'f_tr' "
                             f"or '<name>*<factor>'")
    if m.group("pipe"):
        f = N.peak(rig, rig.pipe(m.group("pipe")).restriction)[0] / (2 * math.pi)
    else:
        f = math.sqrt(N.value(rig, "omega_tr_sq")) / (2 * math.pi)
    return f * float(m.group("k") or 1.0)
