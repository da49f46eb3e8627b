"""The `[valves]` table: the solenoid valves as hardware (used by the plant's harness and by the
transient law's model of them). Moved from `[controller]` (issue 11)."""

from __future__ import annotations

from dataclasses import dataclass

from .schema import in_range, param

# [controller] keys that moved here: old key -> new key
MOVED = {"valve_delay": "delay", "valve_time": "travel", "allow_closed": "allow_closed"}


@dataclass(frozen=True)
class ValvesConfig:
    delay: float = param("s", in_range(0.0, 0.1), default=0.010,
                         doc="valve response delay: a command acts this much later")
    travel: float = param("s", in_range(0, 1), default=0.0,
                          doc="valve travel: C_r ramps linearly over this time (0 = instant)")
    allow_closed: bool = param("", default=True,
                               doc="the valves can all be shut (C_r = 0), a third configuration")


def moved_key_problem(controller_table: dict) -> str | None:
    """'[controller] valve_delay: moved to [valves] delay' for the first moved key, or None."""
    for old, new in MOVED.items():
        if old in controller_table:
            return f"[controller] {old}: moved to [valves] {new}"
    return None
