"""ADC models of the rig's LVDT and pressure sensor (Sec. 3 and 5); the `[sensors]` table is
`config.sensors.SensorsConfig`."""

from __future__ import annotations

import numpy as np

from ..config.sensors import SensorsConfig


def quantize(v, full_scale: float, bits: int, lo: float | None = None):
    """ADC: clip to [lo, lo + span] (default +-full_scale) and round to the LSB (bits = 0: ideal)."""
    if bits <= 0:
        return v
    lo = -full_scale if lo is None else lo
    span = 2 * full_scale if lo == -full_scale else full_scale
    lsb = span / (2**bits)
    return np.clip(np.floor((v - lo) / lsb + 0.5), 0, 2**bits - 1) * lsb + lo


def lvdt_counts(v, cfg: SensorsConfig):
    """The LVDT's ADC counts of a displacement v (m): 0 .. 2^bits - 1 over +-lvdt_range (what
    the firmware reads; `quantize` is counts * lsb - range)."""
    lsb = 2 * cfg.lvdt_range / 2**cfg.lvdt_bits
    return np.clip(np.floor((np.asarray(v, float) + cfg.lvdt_range) / lsb + 0.5), 0,
                   2**cfg.lvdt_bits - 1).astype(np.int64)


def pressure_counts(p_gauge, cfg: SensorsConfig):
    """The pressure sensor's ADC counts of a gauge pressure (Pa): 0 .. 2^bits - 1 over
    0 .. pressure_range."""
    lsb = cfg.pressure_range / 2**cfg.pressure_bits
    return np.clip(np.floor(np.asarray(p_gauge, float) / lsb + 0.5), 0,
                   2**cfg.pressure_bits - 1).astype(np.int64)
