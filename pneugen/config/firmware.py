"""The `[firmware]` table of a model file: the rig controller's timing and fault handling.

The wiring (pins, ADC channels) is fixed by the HAL (firmware/src/hal_stm32f4.c, README "Lab");
the sensor scaling comes from `[sensors]`.
"""

from __future__ import annotations

from dataclasses import dataclass

from .schema import in_range, param


@dataclass(frozen=True)
class FirmwareConfig:
    startup_time: float = param("s", in_range(1e-3, 10), default=0.1,
                                doc="static reading averaged at power-on (pressure and height)")
    recover_time: float = param("s", in_range(0.0, 60.0), default=0.2,
                                doc="valves stay safe this long after a fault has cleared")
    watchdog_timeout: float = param("s", in_range(0.002, 1.0), default=0.01,
                                    doc="independent watchdog: reset if the loop stalls this long")
    cpu_clock: float = param("Hz", in_range(1e6, 480e6), default=168e6,
                            doc="core clock (STM32F405/F407: 168 MHz)")
    stuck_fault_samples: int = param("", in_range(1, 1_000_000), default=1,
                                     doc="samples the estimator must flag stuck before the "
                                         "firmware calls it a sensor fault")
