"""The firmware's start-up reading: the summed ADC counts of the pressure sensor and the LVDT at
power-on, the static reading (p, z) from them, and the rig the controller knows afterwards."""

from __future__ import annotations

from ..config.timing import Timing
from ..model.rigfile import Rig
from ..model.sensors import lvdt_adc, lvdt_counts, pressure_adc, pressure_counts
from .static_reading import identify


def startup_counts(rig: Rig, p_gauge: float | None = None, x: float = 0.0,
                   n: int | None = None) -> tuple[int, int, int]:
    """What the firmware sums at power-on (`[firmware] startup_time`): n readings of the
    pressure sensor and the LVDT, as ADC counts, of the rig at rest (default: at its operating
    point, the LVDT at its zero). Returns (pressure_sum, lvdt_sum, n)."""
    s = rig.file.sensors
    n = n or Timing.of(rig).startup
    p = rig.static_gauge_pressure if p_gauge is None else p_gauge
    return int(pressure_counts(p, s)) * n, int(lvdt_counts(x, s)) * n, n


def reading_from_counts(rig: Rig, pressure_sum: int, lvdt_sum: int, n: int) -> tuple[float, float]:
    """(p_gauge, z) from summed counts, as the firmware's `pneugen_init_counts` computes them
    (here in double): height = z0 + the LVDT's displacement."""
    pa, la = pressure_adc(rig.file.sensors), lvdt_adc(rig.file.sensors)
    p = (pressure_sum - n * pa.zero) / n * pa.lsb
    x = (lvdt_sum - n * la.zero) / n * la.lsb
    return p, rig.z0 + x


def startup_rig(rig: Rig) -> Rig:
    """The rig as the firmware's controller knows it after start-up: the model file with the
    sprung mass of the quantised static reading (the rig itself if that reading is refused)."""
    p, z = reading_from_counts(rig, *startup_counts(rig))
    ident = identify(rig, p, z)
    return rig.with_mass(float(ident.M)) if bool(ident.valid) else rig
