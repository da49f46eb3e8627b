"""Excitation signals of the paper (Figs. 5, 6, 8, 9), with their true instantaneous frequency.

All signals are sampled uniformly at `fs` (Hz) from t = 0; amplitudes in metres. Noise is
normal, zero mean, of the given variance (m^2), from a seeded generator.

    harmonic      A sin(2 pi f t + phase)                                  Fig. 5 (1 mm, 2 Hz)
    piecewise     harmonic segments, phase-continuous                      Fig. 8a (3 mm @ 2 Hz,
                                                                           1.5 mm @ 4.5 Hz, 3 mm @ 2 Hz)
    chirp         A sin(phi0 + phi1 t + phi2 t^2)                          Fig. 6 / Fig. 9
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

PAPER_NOISE_VARIANCE = 0.005e-6  # 0.005 mm^2 in m^2 (Figs. 5, 6, 8)


@dataclass(frozen=True)
class Signal:
    t: np.ndarray  # s
    y: np.ndarray  # m (noisy, if noise was added)
    f_true: np.ndarray  # instantaneous frequency, Hz
    name: str = ""
    amplitude: np.ndarray | None = None  # instantaneous amplitude, m
    meta: dict = field(default_factory=dict)

    @property
    def fs(self) -> float:
        return 1.0 / (self.t[1] - self.t[0])

    def with_noise(self, variance: float, seed: int | np.random.Generator | None) -> "Signal":
        return Signal(self.t, self.y + noise(len(self.y), variance, seed), self.f_true, self.name,
                      self.amplitude, {**self.meta, "noise_variance": variance})


def time_base(duration: float, fs: float) -> np.ndarray:
    n = int(round(duration * fs))
    return np.arange(n) / fs


def noise(n: int, variance: float, seed: int | np.random.Generator | None) -> np.ndarray:
    """Normal noise, zero mean, `variance` in m^2, seeded."""
    if variance < 0:
        raise ValueError("noise variance must be >= 0")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return rng.normal(0.0, math.sqrt(variance), n) if variance > 0 else np.zeros(n)


def harmonic(amplitude: float, f: float, duration: float, fs: float, phase: float = 0.0) -> Signal:
    t = time_base(duration, fs)
    y = amplitude * np.sin(2 * math.pi * f * t + phase)
    return Signal(t, y, np.full_like(t, f), f"harmonic {f:g} Hz", np.full_like(t, amplitude))


def piecewise(segments: list[tuple[float, float, float]], fs: float, phase: float = 0.0) -> Signal:
    """Harmonic segments (duration s, amplitude m, frequency Hz), phase-continuous at the joins."""
    t = time_base(sum(d for d, _, _ in segments), fs)
    f = np.empty_like(t)
    a = np.empty_like(t)
    start = 0.0
    bounds = []
    for d, amp, freq in segments:
        sel = (t >= start - 1e-12) & (t < start + d - 1e-12)
        f[sel], a[sel] = freq, amp
        bounds.append(start)
        start += d
    ph = phase + 2 * math.pi * np.concatenate([[0.0], np.cumsum(f[:-1]) / fs])
    y = a * np.sin(ph)
    return Signal(t, y, f, "piecewise", a, {"steps": bounds[1:]})


def chirp_phi(amplitude: float, phi0: float, phi1: float, phi2: float, duration: float,
              fs: float) -> Signal:
    """A sin(phi0 + phi1 t + phi2 t^2) (Eq. 14); instantaneous frequency (phi1 + 2 phi2 t)/(2 pi)."""
    t = time_base(duration, fs)
    y = amplitude * np.sin(phi0 + phi1 * t + phi2 * t**2)
    return Signal(t, y, (phi1 + 2 * phi2 * t) / (2 * math.pi), "chirp", np.full_like(t, amplitude),
                  {"phi0": phi0, "phi1": phi1, "phi2": phi2})


def chirp_coefficients(f_start: float, f_end: float, duration: float,
                       phase: float = 0.0) -> tuple[float, float, float]:
    """(phi0, phi1, phi2) of Eq. (14) for a linear chirp from f_start to f_end (Hz) in
    `duration` s."""
    return phase, 2 * math.pi * f_start, math.pi * (f_end - f_start) / duration


def chirp(amplitude: float, f_start: float, f_end: float, duration: float, fs: float,
          phase: float = 0.0) -> Signal:
    """Linear chirp from f_start to f_end (Hz) in `duration` s (Fig. 9: 1.5 mm, 0.5 -> 10 Hz, 200 s)."""
    phi0, phi1, phi2 = chirp_coefficients(f_start, f_end, duration, phase)
    return chirp_phi(amplitude, phi0, phi1, phi2, duration, fs)


# ------------------------------------------------------------------------ the paper's cases
def fig5(fs: float = 1000.0, duration: float = 1.0, phase: float = 0.0) -> Signal:
    """Fig. 5: 1 mm, 2 Hz (noise added separately: 0.005 mm^2)."""
    return harmonic(1e-3, 2.0, duration, fs, phase)


def fig6(fs: float = 1000.0, duration: float = 5.0) -> Signal:
    """Fig. 6: A = 1 mm, phi0 = 1 rad, phi1 = 0.5 rad/s, phi2 = 0.25 rad/s^2 (0.08-0.32 Hz in 3 s)."""
    return chirp_phi(1e-3, 1.0, 0.5, 0.25, duration, fs)


def fig8(fs: float = 1000.0, segment: float = 10.0, phase: float = 0.0) -> Signal:
    """Fig. 8(a): 3 mm @ 2 Hz, 1.5 mm @ 4.5 Hz, 3 mm @ 2 Hz."""
    return piecewise([(segment, 3e-3, 2.0), (segment, 1.5e-3, 4.5), (segment, 3e-3, 2.0)], fs, phase)


def fig9(fs: float = 1000.0, duration: float = 200.0, phase: float = 0.0) -> Signal:
    """Fig. 9(a): 1.5 mm, 0.5 -> 10 Hz linearly in 200 s (ERRATA 8)."""
    return chirp(1.5e-3, 0.5, 10.0, duration, fs, phase)
