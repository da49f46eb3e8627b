"""The `[sensors]` table of a model file: LVDT and pressure sensor of the rig (Sec. 3 and 5)."""

from __future__ import annotations

from dataclasses import dataclass

from .schema import in_range, param


@dataclass(frozen=True)
class SensorsConfig:
    lvdt_range: float = param("m", in_range(1e-3, 1), default=0.05,
                              doc="LVDT full scale +-range (Schaevitz core rod +-50 mm)")
    lvdt_bits: int = param("", in_range(1, 24), default=16, doc="ADC bits on the LVDT")
    lvdt_accuracy: float = param("m", in_range(0, 0.01), default=5e-5,
                                 doc="static height reading error (std)")
    pressure_range: float = param("Pa", in_range(1e4, 1e7), default=6e5,
                                  doc="pressure sensor full scale, gauge (Sensotec 0-6 bar)")
    pressure_bits: int = param("", in_range(1, 24), default=12, doc="ADC bits on the pressure")
    pressure_accuracy: float = param("Pa", in_range(0, 1e5), default=1500.0,
                                     doc="static pressure reading error (std, 0.25 % FS)")
    base_lvdt: bool = param("", default=False,
                            doc="the rig has a second LVDT on the actuator (the base motion y; "
                                "same range and bits as the sprung mass's): what the `*_base` "
                                "scenarios (measured = excitation) assume; the board has none")
