"""Rig recordings for calibration and replay: CSV `t,y,x,p_s,valves`, and synthetic ones.

Columns (SI, in any order, more allowed; names may be quoted or padded): t (s, uniform: every
stamp within JITTER_MAX of an interval of its least-squares clock, which is what is used), y
(base displacement, m), x (sprung mass from its static position, m), p_s (air-spring gauge
pressure, Pa), valves (integer bitmask of the OPEN pipes, bit 0 = the model file's first
pipe). A bad file is one line (SignalError, exit 2). What a rig can have
recorded, checked on every value: a sample interval of DT_MIN-DT_MAX s (100 Hz-100 kHz: the
replay and the fit take one plant step per sample); |x| within the LVDT's full scale (`[sensors]
lvdt_range`); |y| within Y_MAX; p_s above vacuum (-`[rig] atmospheric_pressure`) and at most
the pressure sensor's full scale (`[sensors] pressure_range`). A recording to fit or replay
must also move the rig: x and p_s not constant (their rms about the mean is what the errors
are relative to).

The valves column is what the board commanded at each sample; the valves act `[valves] delay`
later (the same delay the loop's plant applies to a command). The plant's openings are the
column's openings shifted by the delay, linear between samples as the fixed-step plant ramps
them within a step (`delayed_openings`); `pneugen calibrate --fit valve_delay` fits the delay.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SignalError
from ..model.rigfile import Rig
from ..sim.plant import plant, simulate_fixed
from ..util import read_input, write_text

COLUMNS = ("t", "y", "x", "p_s", "valves")
BOARD_COLUMNS = ("t", "x", "p_s", "valves")  # what the board measures (no base motion y)
MAX_RECORDING_BYTES = 256 * 2**20
DT_MIN, DT_MAX = 1e-5, 1e-2  # s: the sample intervals a recording may have
Y_MAX = 1.0  # m: the largest base displacement a recording may have
JITTER_MAX = 0.05  # of a sample interval: a time stamp's largest distance from the uniform clock


@dataclass(frozen=True)
class Recording:
    t: np.ndarray
    y: np.ndarray
    x: np.ndarray
    p_s: np.ndarray  # gauge, Pa
    valves: np.ndarray  # int bitmask per sample

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    def ydot(self) -> np.ndarray:
        return np.gradient(self.y, self.dt)


def openings(rig: Rig, valves: np.ndarray) -> np.ndarray:
    """(n, n_pipes + 1) plant parameter w of a physical-form plant: bit j of the mask opens
    pipe j (`model.plant.physical_plant_expressions`; no extra laminar restriction)."""
    w = np.zeros((len(valves), len(rig.pipes) + 1))
    for j in range(len(rig.pipes)):
        w[:, j] = (np.asarray(valves, int) >> j) & 1
    return w


def delayed_openings(rig: Rig, valves: np.ndarray, dt: float, delay: float) -> np.ndarray:
    """`openings` of the mask acting `delay` s after it was recorded: w(t_k) = the openings at
    t_k - delay, linear between samples (any delay >= 0, not only whole samples), the first
    sample's before the record starts."""
    w = openings(rig, valves)
    if delay <= 0:
        return w
    k = np.arange(len(w)) - delay / dt
    return np.column_stack([np.interp(k, np.arange(len(w)), w[:, j]) for j in range(w.shape[1])])


def read_recording(path: str | Path, rig: Rig) -> Recording:
    """A recording to fit or replay on `rig` (module doc: its checks)."""
    cols = read_columns(path, rig, COLUMNS)
    for c in ("x", "p_s"):
        if np.ptp(cols[c]) == 0.0:
            raise SignalError(f"{path}: column {c} is constant ({cols[c][0]:g}): a recording to "
                              f"fit or replay must move the rig (README, \"Recording the rig\")")
    return Recording(cols["t"], cols["y"], cols["x"], cols["p_s"], cols["valves"])


def read_columns(path: str | Path, rig: Rig, columns=COLUMNS) -> dict:
    """{column: array} of a recording of `rig` with (at least) `columns` (t uniform, valves an
    integer bitmask of its pipes, every value in its range: module doc); a bad file is one line
    (SignalError). A UTF-8 byte-order mark (a spreadsheet's export) is skipped."""
    raw = read_input(path, MAX_RECORDING_BYTES, "recording", SignalError)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise SignalError(f"{path}: not a UTF-8 text file") from None
    first = text.split("\n", 1)[0].strip()
    header = [h.strip().strip("\"'").strip() for h in first.split(",")]
    missing = [c for c in columns if c not in header]
    if missing:
        sep = next((f" (the header is not comma-separated: {d!r})" for d in (";", "\t")
                    if len(header) == 1 and d in first), "")
        raise SignalError(f"{path}: missing column(s) {', '.join(missing)} (need "
                          f"{','.join(columns)}){sep}")
    try:
        data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    except ValueError as e:
        raise SignalError(f"{path}: not numeric CSV ({str(e).splitlines()[0]})") from None
    if data.shape[0] < 10 or data.shape[1] != len(header):
        raise SignalError(f"{path}: needs at least 10 rows of {len(header)} values")
    cols = {c: data[:, header.index(c)] for c in columns}
    bad = [c for c in columns if not np.all(np.isfinite(cols[c]))]
    if bad:
        raise SignalError(f"{path}: column {bad[0]} has a NaN or infinite value")
    _in_range(path, cols, rig)
    return _checked(path, cols, len(rig.pipes))


def _in_range(path, cols: dict, rig: Rig) -> None:
    """Every value a rig can have recorded (module doc), else one line naming the first."""
    f = rig.file
    lim = {"y": (-Y_MAX, Y_MAX, "the base displacement's +-%g m" % Y_MAX),
           "x": (-f.sensors.lvdt_range, f.sensors.lvdt_range,
                 "the LVDT's full scale +-%g m ([sensors] lvdt_range)" % f.sensors.lvdt_range),
           "p_s": (-f.rig.atmospheric_pressure, f.sensors.pressure_range,
                   "%g (vacuum) to %g Pa gauge (the pressure sensor's full scale)"
                   % (-f.rig.atmospheric_pressure, f.sensors.pressure_range))}
    for c, (lo, hi, what) in lim.items():
        if c not in cols:
            continue
        v = cols[c]
        bad = (v < lo) | (v > hi) if c != "p_s" else (v <= lo) | (v > hi)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise SignalError(f"{path}: line {k + 2}: {c} = {v[k]:g} at t = {cols['t'][k]:g} s: "
                              f"outside {what}")


def _clock(path, t: np.ndarray) -> np.ndarray:
    """The uniform sample clock of column t: its least-squares line t0 + k dt, where every time
    stamp is within JITTER_MAX of an interval of it (a logger's rounding, float32 stamps, a
    DAQ's timestamp jitter); else one line."""
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise SignalError(f"{path}: line {k + 2}: t = {t[k]:g} s does not increase (the previous "
                          f"is {t[k - 1]:g} s)")
    k = np.arange(len(t), dtype=float)
    dt, t0 = np.polyfit(k, t - t[0], 1)
    dev = np.abs(t - t[0] - t0 - dt * k)
    if dev.max() > JITTER_MAX * dt:
        i = int(np.argmax(dev))
        raise SignalError(f"{path}: line {i + 2}: t = {t[i]:g} s is {dev[i] / dt:.2g} sample "
                          f"intervals off a uniform clock of {dt:g} s (at most {JITTER_MAX:g}): "
                          f"column t must be uniformly sampled")
    return t[0] + t0 + dt * k


def _checked(path, cols: dict, n_pipes: int) -> dict:
    mask = cols["valves"]
    t = _clock(path, cols["t"])
    dt = np.diff(t)
    if not DT_MIN <= dt.mean() <= DT_MAX:
        raise SignalError(f"{path}: sample interval {dt.mean():g} s: must be {DT_MIN:g} to "
                          f"{DT_MAX:g} s (100 Hz to 100 kHz)")
    if np.any(mask != np.round(mask)) or mask.min() < 0 or mask.max() >= 2**n_pipes:
        k = int(np.argmax((mask != np.round(mask)) | (mask < 0) | (mask >= 2**n_pipes)))
        raise SignalError(f"{path}: line {k + 2}: valves = {mask[k]:g} at t = {t[k]:g} s: must "
                          f"be an integer bitmask of the {n_pipes} pipes (0..{2**n_pipes - 1})")
    return {**cols, "t": t, "valves": mask.astype(int)}


def write_recording(path: str | Path, rec: Recording) -> Path:
    lines = ["t,y,x,p_s,valves"]
    lines += [f"{a:.6f},{b:.9e},{c:.9e},{d:.6f},{int(e)}"
              for a, b, c, d, e in zip(rec.t, rec.y, rec.x, rec.p_s, rec.valves)]
    return write_text(Path(path), "\n".join(lines) + "\n")


def travelled(w: np.ndarray, dt: float, travel: float) -> np.ndarray:
    """Openings that move toward `w` by at most dt / travel per sample (a valve's travel after
    its delay, as the loop's plant moves it: `sim.harness`); travel 0: w itself."""
    if travel <= 0:
        return w
    out, rate = np.array(w, float), min(1.0, dt / travel)
    for k in range(1, len(out)):
        out[k] = out[k - 1] + np.clip(w[k] - out[k - 1], -rate, rate)
    return out


def synthesize(rig: Rig, t: np.ndarray, y: np.ndarray, yd: np.ndarray, valves: np.ndarray,
               noise_x: float = 0.0, noise_p: float = 0.0, seed: int = 0,
               delay: float | None = None, substeps: int = 1) -> Recording:
    """A recording of `rig` (the fixed-step plant, `sim.plant`, `substeps` SDIRK3 steps per
    sample) from rest, with white noise of the given standard deviations on x (m) and p_s (Pa);
    the valves act `delay` s after the recorded mask (default the rig's [valves] delay) and
    move over the rig's [valves] travel (`travelled`)."""
    if not rig.physical:
        raise ValueError("synthesize needs a physical-form rig (flow != laminar on a pipe)")
    dt = float(t[1] - t[0])
    delay = rig.file.valves.delay if delay is None else delay
    w = travelled(delayed_openings(rig, valves, dt, delay), dt, rig.file.valves.travel)
    xi = simulate_fixed(plant(rig, dt, substeps), y, yd, w)
    rng = np.random.default_rng(seed)
    x = xi[:, 0] + noise_x * rng.standard_normal(len(t))
    p = xi[:, 2] - rig.file.rig.atmospheric_pressure + noise_p * rng.standard_normal(len(t))
    return Recording(t, y, x, p, np.asarray(valves, int))


def motion_and_noise(s: np.ndarray) -> tuple[float, float]:
    """(the rms of a record window's motion beyond its white noise, the noise's rms): the noise
    variance from the first differences (var(diff) / 2: a 1-7 Hz motion sampled at 1 kHz adds
    ~1e-4 of its own variance there), the motion's as what is left of the window's variance."""
    s = np.asarray(s, float)
    noise = float(np.var(np.diff(s))) / 2 if len(s) > 1 else 0.0
    return math.sqrt(max(0.0, float(np.var(s)) - noise)), math.sqrt(noise)
