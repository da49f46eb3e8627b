"""ADC models of the rig's LVDT and pressure sensor (Sec. 3 and 5); the `[sensors]` table is
`config.sensors.SensorsConfig`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.sensors import SensorsConfig


@dataclass(frozen=True)
class Adc:
    """One ADC channel: counts 0 .. 2^bits - 1 over [lo, lo + 2^bits lsb); SI = (counts - zero)
    lsb (the offset in integers first, as `pneugen_from_counts` in the C API does)."""

    lo: float
    lsb: float
    bits: int
    zero: int

    @property
    def top(self) -> int:
        return 2**self.bits - 1

    def counts(self, v, floor=np.floor, fmin=np.minimum, fmax=np.maximum):
        """The ADC formula, written once: clip and round to the LSB (numpy by default; pass
        casadi's floor, fmin, fmax for the symbolic harness, `sim.harness`). bits = 0: ideal,
        the value itself."""
        if self.bits <= 0:
            return v
        return fmin(fmax(floor((v - self.lo) / self.lsb + 0.5), 0.0), float(self.top))

    def to_si(self, q, if_else=None):
        """counts -> SI; a count on a rail (0 or top) is no reading: NaN (if_else given:
        symbolic, casadi.if_else)."""
        if self.bits <= 0:
            return q
        v = (q - self.zero) * self.lsb
        if if_else is None:
            return np.where((q <= 0) | (q >= self.top), np.nan, v)
        return if_else((q <= 0) + (q >= self.top), np.nan, v)


def lvdt_adc(cfg: SensorsConfig) -> Adc:
    lsb = 2 * cfg.lvdt_range / 2**cfg.lvdt_bits if cfg.lvdt_bits > 0 else 0.0
    return Adc(-cfg.lvdt_range, lsb, cfg.lvdt_bits, 2 ** (cfg.lvdt_bits - 1) if cfg.lvdt_bits else 0)


def pressure_adc(cfg: SensorsConfig) -> Adc:
    lsb = cfg.pressure_range / 2**cfg.pressure_bits if cfg.pressure_bits > 0 else 0.0
    return Adc(0.0, lsb, cfg.pressure_bits, 0)


def quantize(v, full_scale: float, bits: int, lo: float | None = None):
    """ADC: clip to [lo, lo + span] (default +-full_scale) and round to the LSB (bits = 0: ideal)."""
    if bits <= 0:
        return v
    lo = -full_scale if lo is None else lo
    span = 2 * full_scale if lo == -full_scale else full_scale
    adc = Adc(lo, span / (2**bits), bits, 0)
    return adc.counts(v) * adc.lsb + lo


def lvdt_counts(v, cfg: SensorsConfig):
    """The LVDT's ADC counts of a displacement v (m): 0 .. 2^bits - 1 over +-lvdt_range (what
    the firmware reads)."""
    return lvdt_adc(cfg).counts(np.asarray(v, float)).astype(np.int64)


def pressure_counts(p_gauge, cfg: SensorsConfig):
    """The pressure sensor's ADC counts of a gauge pressure (Pa): 0 .. 2^bits - 1 over
    0 .. pressure_range."""
    return pressure_adc(cfg).counts(np.asarray(p_gauge, float)).astype(np.int64)
