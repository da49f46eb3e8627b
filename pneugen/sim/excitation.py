"""Excitation time series for a scenario: y(t), ydot(t), the true frequency and the noise.

Road excitation (ISO 8608): the displacement PSD of road class k is
G_d(n) = G_d(n0) (n / n0)^-2 with n0 = 0.1 cycles/m and G_d(n0) = 4^(k-1) x 16e-6 m^3 (class A:
16e-6, B: 64e-6, ...; the geometric means of the classes). At speed v the temporal PSD is
G(f) = G_d(f / v) / v; the profile is a sum of cosines with random phases on a fine frequency grid
in [f_low, f_high] (the usual spectral representation), evaluated by FFT (`road_profile`). Such an input has no single frequency:
it shows how a strategy built on a harmonic model behaves outside its assumptions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import signals as SG
from ..errors import ModelFileError, SignalError
from ..model.rigfile import Rig
from ..signal_io import read_signal
from .scenario import Scenario, resolve_frequency


@dataclass(frozen=True)
class ExcitationSeries:
    t: np.ndarray
    y: np.ndarray  # m
    yd: np.ndarray  # m/s
    f_true: np.ndarray  # Hz (NaN where the excitation has no single frequency)
    noise: np.ndarray  # m, to add to the measured channel
    steps: tuple  # times where the excitation changes (segment boundaries)


def _check_rate(f: np.ndarray, fs: float, where: str) -> None:
    fmax = float(np.nanmax(f)) if np.any(np.isfinite(f)) else 0.0
    if fmax >= fs / 2:
        raise ModelFileError(f"{where}: frequency {fmax:g} Hz is above the Nyquist frequency "
                             f"{fs / 2:g} Hz of the {fs:g} Hz loop")


def road_psd_coefficient(road_class: str) -> float:
    """G_d(n0) in m^3 for an ISO 8608 class (geometric mean of the class)."""
    k = "ABCDEFGH".index(road_class)
    return 16e-6 * 4.0**k


def road_profile(road_class: str, speed: float, duration: float, f_low: float, f_high: float,
                 fs: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """y(t), ydot(t) of an ISO 8608 road: sum_k a_k cos(w_k t + p_k) over f_k = f_low + k df,
    a_k = sqrt(2 G(f_k) df), random phases p_k (the spectral representation).

    Evaluated in O(n log n): with t_n = n / fs and L = fs / df samples per period of the grid,
    sum_k a_k e^{i(w_k t_n + p_k)} = e^{i 2 pi f_low t_n} * L * ifft(a_k e^{i p_k}, L)[n mod L]
    (exact where fs / df is an integer, as for every whole-millisecond duration at 1 kHz;
    otherwise df is rounded so that it is: a grid finer by less than one part in L)."""
    G0, n0 = road_psd_coefficient(road_class), 0.1
    L = max(1, int(round(fs * max(duration, 10.0))))
    df = fs / L
    freqs = np.arange(f_low, f_high + df / 2, df)
    G = G0 * (freqs / speed / n0) ** -2 / speed  # m^2/Hz
    amp = np.sqrt(2 * G * df)
    phases = rng.uniform(0, 2 * math.pi, len(freqs))
    n = np.arange(len(SG.time_base(duration, fs)))
    t = n / fs
    carrier = np.exp(2j * math.pi * f_low * t)
    c = amp * np.exp(1j * phases)
    z = L * np.fft.ifft(c, L)[n % L] * carrier  # sum_k a_k e^{i(w_k t + p_k)}
    zd = L * np.fft.ifft(c * 1j * 2 * math.pi * freqs, L)[n % L] * carrier
    return z.real, zd.real


MIN_SAMPLES = 10  # a run's fewest samples (a rate, a switch and a summary need more than one)


def build_excitation(sc: Scenario, rig: Rig, fs: float) -> ExcitationSeries:
    want = sc.file.loop.sample_rate
    if want and abs(want - fs) > 1e-9 * fs:
        raise ModelFileError(f"{sc.source}: [loop] sample_rate = {want:g} Hz, but the model "
                             f"(and the controller built from it) runs at {fs:g} Hz")
    return _build_excitation(sc, rig, fs)


def _build_excitation(sc: Scenario, rig: Rig, fs: float) -> ExcitationSeries:
    e = sc.file.excitation
    src = sc.source
    rng = np.random.default_rng(e.seed)
    steps: tuple = ()
    if e.kind in ("piecewise", "harmonic"):
        segs = []
        for i, s in enumerate(e.segment):
            f = resolve_frequency(s.frequency, rig, f"{src}: [[excitation.segment]] #{i + 1} "
                                                    f"frequency")
            segs.append((s.duration, s.amplitude, f))
        sig = SG.piecewise(segs, fs, e.phase)
        t, y, f_true = sig.t, sig.y, sig.f_true
        # phase-continuous: ydot = 2 pi f A cos(phase)
        ph = e.phase + 2 * math.pi * np.concatenate([[0.0], np.cumsum(f_true[:-1]) / fs])
        yd = sig.amplitude * 2 * math.pi * f_true * np.cos(ph)
        steps = tuple(sig.meta["steps"])
    elif e.kind == "chirp":
        sig = SG.chirp(e.amplitude, e.f_start, e.f_end, e.duration, fs, e.phase)
        t, y, f_true = sig.t, sig.y, sig.f_true
        phi1, phi2 = sig.meta["phi1"], sig.meta["phi2"]
        yd = e.amplitude * (phi1 + 2 * phi2 * t) * np.cos(e.phase + phi1 * t + phi2 * t**2)
    elif e.kind == "csv":
        path = (sc.base_dir / e.path) if not str(e.path).startswith("/") else e.path
        try:
            t, y, fs_file = read_signal(path)
        except SignalError as err:
            raise ModelFileError(f"{src}: [excitation] path: {err}") from None
        if abs(fs_file - fs) > 1e-6 * fs:
            raise ModelFileError(f"{src}: [excitation] path = {e.path!r} is sampled at "
                                 f"{fs_file:g} Hz; the loop runs at {fs:g} Hz")
        t = t - t[0]
        yd = np.gradient(y, 1.0 / fs)
        f_true = np.full_like(t, np.nan)
    else:  # road
        t = SG.time_base(e.duration, fs)
        y, yd = road_profile(e.road_class, e.speed, e.duration, e.f_low, e.f_high, fs, rng)
        f_true = np.full_like(t, np.nan)
        _check_rate(np.array([e.f_high]), fs, f"{src}: [excitation] f_high")
    _check_rate(f_true, fs, f"{src}: [excitation]")
    if len(t) < MIN_SAMPLES:
        raise ModelFileError(f"{src}: [excitation] lasts {len(t)} sample(s) at {fs:g} Hz: a "
                             f"scenario needs at least {MIN_SAMPLES} ({MIN_SAMPLES / fs:g} s)")
    noise = SG.noise(len(t), e.noise_variance, rng)
    return ExcitationSeries(t, y, yd, f_true, noise, steps)
