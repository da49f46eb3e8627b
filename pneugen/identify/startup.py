"""The firmware's start-up reading: the summed ADC counts of the pressure sensor and the LVDT at
power-on, the static reading (p, z) from them, and the rig the controller knows afterwards."""

from __future__ import annotations

from ..model.rigfile import Rig
from ..model.sensors import lvdt_counts, pressure_counts
from .static_reading import identify


def startup_counts(rig: Rig, p_gauge: float | None = None, x: float = 0.0,
                   n: int | None = None) -> tuple[int, int, int]:
    """What the firmware sums at power-on (`[firmware] startup_time`): n readings of the
    pressure sensor and the LVDT, as ADC counts, of the rig at rest (default: at its operating
    point, the LVDT at its zero). Returns (pressure_sum, lvdt_sum, n)."""
    s = rig.file.sensors
    n = n or max(1, int(round(rig.file.firmware.startup_time * rig.estimator.sample_rate)))
    p = rig.static_gauge_pressure if p_gauge is None else p_gauge
    return int(pressure_counts(p, s)) * n, int(lvdt_counts(x, s)) * n, n


def reading_from_counts(rig: Rig, pressure_sum: int, lvdt_sum: int, n: int) -> tuple[float, float]:
    """(p_gauge, z) from summed counts, as the firmware's `pneugen_init_counts` computes them
    (here in double): height = z0 + the LVDT's displacement."""
    s = rig.file.sensors
    p = pressure_sum / n * (s.pressure_range / 2**s.pressure_bits)
    x = (lvdt_sum - n * 2 ** (s.lvdt_bits - 1)) / n * (2 * s.lvdt_range / 2**s.lvdt_bits)
    return p, rig.z0 + x


def startup_rig(rig: Rig) -> Rig:
    """The rig as the firmware's controller knows it after start-up: the model file with the
    sprung mass of the quantised static reading (the rig itself if that reading is refused)."""
    p, z = reading_from_counts(rig, *startup_counts(rig))
    ident = identify(rig, p, z)
    return rig.with_mass(float(ident.M)) if bool(ident.valid) else rig
