"""Every sample count of a model file at one sample rate, discretised once.

`Timing.of(rig_file, sample_rate)` (a `RigFile`, a `Rig` or any object with its tables) rounds
each time of the file to samples as n = round(t fs) (half away from zero for these non-negative
times), with the floors each user needs: the valve delay (the controller's belief, `[valves]
delay`), the transient law's horizon, min gap and observer recovery, the paper law's min dwell,
the firmware's start-up and recovery.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def samples(seconds: float, sample_rate: float) -> int:
    """round(seconds * fs) as the code base always did (Python's round, to even on .5)."""
    return int(round(seconds * sample_rate))


@dataclass(frozen=True)
class Timing:
    sample_rate: float
    valve_delay: int  # the controller's valve delay ([valves] delay)
    horizon: int  # transient law: prediction horizon after the delay (>= 1)
    min_gap: int  # transient law: shortest interval between two moves (>= delay, >= 1)
    observer_recover: int  # transient law: healthy this long before it acts again
    min_dwell: int  # paper law: shortest interval between two switches (floor(t fs + 0.5))
    estimate_settle: int  # transient law: no move away from the target after an estimate step
    switch_brake: int  # transient law: after a target change, brakes do not wait that long
    guard_hold: int  # transient law: the stroke guard holds the safe pipe that long
    move_timing: int  # transient law: after a target change, moves to it are timed that long
    startup: int  # firmware: readings summed at power-on (>= 1)
    fw_recover: int  # firmware: clean samples with safe valves after a fault (>= 1)

    @classmethod
    def of(cls, tables, sample_rate: float | None = None, controller=None) -> "Timing":
        """controller: another [controller] table than the file's (e.g. law changed)."""
        f = getattr(tables, "file", tables)  # a Rig carries its RigFile
        fs = float(sample_rate if sample_rate is not None else f.estimator.sample_rate)
        c, fw = controller or f.controller, f.firmware
        delay = samples(valve_delay_of(f), fs)
        return cls(fs, delay, max(1, samples(c.horizon, fs)),
                   max(delay, samples(c.min_gap, fs), 1), samples(c.observer_recover_time, fs),
                   math.floor(c.min_dwell * fs + 0.5), samples(c.estimate_settle, fs),
                   samples(c.switch_brake_time, fs), samples(c.stroke_guard_hold, fs),
                   samples(c.move_timing, fs),
                   max(1, samples(fw.startup_time, fs)),
                   max(1, samples(fw.recover_time, fs)))


def valve_delay_of(f) -> float:
    """The model file's valve delay (s)."""
    return f.valves.delay
