"""Baseline frequency estimators: what a practitioner would use instead of the algebraic estimator.

Four classical single-tone frequency trackers, implemented so that a benchmark can compare them
fairly with the paper's algebraic estimator on y = A sin(2 pi f t + phase) + e(t):

    RegaliaANF         lattice adaptive notch filter (Regalia 1991): constrained second-order IIR
                       notch in lattice form, recursive Gauss-Newton (RLS-type, forgetting
                       factor) update of k0 = -cos(w0 T) with Regalia's simplified regressor
    HsuOrtegaDammANF   globally convergent continuous-time ANF (Hsu, Ortega, Damm 1999),
                       optionally amplitude-normalised, discretised per sample with a
                       semi-implicit Euler scheme (frequency read-out corrected for its warping)
    InterpolatedDFT    sliding-window DFT (Hann or rectangular window), peak bin, three-bin
                       interpolation (exact Jacobsen-type formula for the Hann window, Candan's
                       bias-corrected form for the rectangular one) and an iterative correction
                       of the negative-frequency image / mean removal of the real tone
    ZeroCrossing       zero-crossing counter: low-pass prefilter, Schmitt trigger with hysteresis
                       relative to a running amplitude, linearly interpolated crossing instants,
                       mean half-period over the crossings of the last `window` seconds

Common interface
----------------
- keyword-only constructor parameters with defaults for fs = 1 kHz and 0.5..10 Hz tones
  (there is no **kwargs: an unknown keyword raises TypeError); ``params()`` returns them;
- ``run(y, fs) -> EstimateTrace``: y is (n,) or (runs, n) in metres, fs in Hz.  A 2-D input is
  vectorised: the ANFs loop over time with numpy operations across runs, the DFT works on all
  frames of all runs at once, the zero-crossing counter evaluates its (causal) recursion
  vectorised over time, run by run.  Each row gives exactly the numbers that running it on its
  own gives.  ``f_hat`` (Hz) and ``valid`` have the shape of y; ``quality`` is None;
- ``f_hat`` is never NaN/inf.  Where ``valid`` is False, ``f_hat`` holds the last valid value
  (the initial guess ``f_init`` before the first valid one);
- a non-finite input sample is skipped: the recursive estimators hold their whole state for that
  sample, as if it had not arrived; the DFT replaces it in its buffer by the last finite sample
  (zero-order hold) and drops frames with more than ``max_missing`` of them.  That output
  sample is invalid;
- a dead signal -- one whose finite samples have not changed value for ``dead_time`` seconds
  (a signal counts as dead until its first change) -- is invalid.  The adaptive estimators
  (the ANFs) update their frequency parameter only on samples that differ from the previous
  finite one and are not dead, so a frozen signal cannot drag the estimate during the
  detection latency; their filters keep running;
- ``ops_per_sample(fs)``: floating-point operations per input sample of a straightforward scalar
  (embedded) implementation: +, -, *, / and comparisons count 1 each; sqrt, trig and exp count
  1 each (one call); a complex multiply counts 6, a complex divide 11.  The FFT counts
  5 M log2 M real flops per recomputation (M = transform length), divided by the hop.  Work done
  only at events (a zero crossing, a DFT update) is counted as if it ran every sample resp.
  divided by the hop.  Every estimator includes the same 4-op input guard (finite check, change
  check, dead-time counter update and comparison).  Loop/index bookkeeping is not counted.

``tradeoff_grid(name)`` gives 6 parameter sets per estimator, from fast/noisy to slow/accurate.
"""

from __future__ import annotations

import math

import numpy as np

from .base import EstimateTrace

__all__ = ["RegaliaANF", "HsuOrtegaDammANF", "InterpolatedDFT", "ZeroCrossing", "BASELINES",
           "tradeoff_grid"]

_GUARD_OPS = 4  # finite check, change check, dead counter update, dead comparison
_TWO_PI = 2.0 * math.pi


# ------------------------------------------------------------------------------------ helpers
def _positive(name: str, value, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound} and finite, got {value!r}")
    return v


def _prepare(y, fs):
    """(runs, n) float64 copy of y, its finite mask, whether y was 1-D, and fs as float."""
    fs = _positive("fs", fs)
    arr = np.asarray(y, dtype=float)
    if arr.ndim not in (1, 2):
        raise ValueError(f"y must be 1-D (n,) or 2-D (runs, n), got shape {arr.shape}")
    squeeze = arr.ndim == 1
    Y = np.array(arr.reshape(1, -1) if squeeze else arr, dtype=float, copy=True)
    finite = np.isfinite(Y)
    return Y, finite, squeeze, fs


def _activity(Y: np.ndarray, finite: np.ndarray, n_dead: int) -> tuple[np.ndarray, np.ndarray]:
    """(changed, dead) masks of a (runs, n) signal.

    changed: finite and different from the previous finite sample.
    dead:    the finite samples have not changed value during the last n_dead samples (a signal
             is dead until its first change; non-finite samples neither change nor reset it).
    """
    runs, n = Y.shape
    if n == 0:
        return np.zeros(Y.shape, dtype=bool), np.ones(Y.shape, dtype=bool)
    ar = np.arange(n)
    last_fin = np.maximum.accumulate(np.where(finite, ar, -1), axis=1)  # last finite index <= i
    prev_fin = np.concatenate([np.full((runs, 1), -1), last_fin[:, :-1]], axis=1)  # < i
    prev_val = np.take_along_axis(Y, np.maximum(prev_fin, 0), axis=1)
    changed = finite & (prev_fin >= 0) & (Y != prev_val)
    last_change = np.maximum.accumulate(np.where(changed, ar, -(n + n_dead + 1)), axis=1)
    return changed, (ar - last_change) >= n_dead


def _dead_mask(Y: np.ndarray, finite: np.ndarray, n_dead: int) -> np.ndarray:
    return _activity(Y, finite, n_dead)[1]


def _adapt_mask(Y: np.ndarray, finite: np.ndarray, n_dead: int) -> tuple[np.ndarray, np.ndarray]:
    """(adapt, valid) for the recursive estimators: the frequency parameter adapts only on
    samples that changed and are not in a dead stretch (so the dead-time detection latency does
    not let a frozen signal drag the estimate); validity needs a finite, live sample."""
    changed, dead = _activity(Y, finite, n_dead)
    return changed & ~dead, finite & ~dead


def _n_dead(dead_time: float, fs: float) -> int:
    return max(2, int(round(dead_time * fs)))


def _hold(f_est: np.ndarray, valid: np.ndarray, f_init: float) -> tuple[np.ndarray, np.ndarray]:
    """Hold f_est at its last valid value where invalid (f_init before the first valid one)."""
    valid = valid & np.isfinite(f_est)
    n = f_est.shape[1]
    idx = np.maximum.accumulate(np.where(valid, np.arange(n), -1), axis=1)
    held = np.take_along_axis(np.where(valid, f_est, f_init), np.maximum(idx, 0), axis=1)
    return np.where(idx >= 0, held, f_init), valid


def _trace(f, valid, squeeze) -> EstimateTrace:
    if squeeze:
        f, valid = f[0], valid[0]
    return EstimateTrace(f_hat=f, valid=valid, quality=None)


def _forward_fill(Y: np.ndarray, finite: np.ndarray) -> np.ndarray:
    """Replace non-finite samples by the last finite one (leading ones by the first finite one)."""
    runs, n = Y.shape
    ar = np.arange(n)
    idx = np.maximum.accumulate(np.where(finite, ar, -1), axis=1)
    first = np.argmax(finite, axis=1)  # 0 if none finite
    idx = np.where(idx >= 0, idx, first[:, None])
    out = np.take_along_axis(Y, idx, axis=1)
    return np.where(np.isfinite(out), out, 0.0)


class _Baseline:
    """Shared plumbing (parameters, repr); subclasses define __init__, run, ops_per_sample."""

    name = "baseline"
    _param_names: tuple[str, ...] = ()

    def params(self) -> dict:
        return {k: getattr(self, k) for k in self._param_names}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"

    def _common(self, f_init, f_min, f_max, dead_time):
        self.f_init = _positive("f_init", f_init)
        self.f_min = _positive("f_min", f_min)
        self.f_max = _positive("f_max", f_max)
        if not self.f_min < self.f_max:
            raise ValueError(f"need f_min < f_max, got {f_min!r}, {f_max!r}")
        self.dead_time = _positive("dead_time", dead_time)

    def _bounds(self, fs: float) -> tuple[float, float]:
        """Frequency bounds (Hz) actually used at fs (f_max capped below Nyquist)."""
        hi = min(self.f_max, 0.45 * fs)
        lo = min(self.f_min, 0.5 * hi)
        return lo, hi


def _rect_kernel(x, N):
    """sum_{n<N} exp(-j 2 pi x n / N) (x in bins)."""
    den = np.sin(np.pi * x / N)
    small = np.abs(den) < 1e-12
    r = np.where(small, float(N), np.sin(np.pi * x) / np.where(small, 1.0, den))
    return r * np.exp(-1j * np.pi * x * (N - 1) / N)


# ------------------------------------------------------------------------ Regalia lattice ANF
class RegaliaANF(_Baseline):
    """Regalia's lattice adaptive notch filter (P. A. Regalia, IEEE Trans. SP 39(9), 1991).

    Notch  H(z) = (1 + A(z))/2 = (1+k2)/2 (1 + 2 k0 z^-1 + z^-2) / (1 + k0 (1+k2) z^-1 + k2 z^-2),
    A(z) a two-stage lattice all-pass with reflection coefficients k0 (inner, = -cos w0 T) and k2
    (outer, sets the -3 dB notch bandwidth B: k2 = (1 - tan(pi B/fs)) / (1 + tan(pi B/fs)),
    pole radius sqrt(k2)).  Per sample, u the input:
        f1 = u - k2 b1[n-1];  f0 = f1 - k0 b0[n-1];  b0 = f0;  b1 = k0 f0 + b0[n-1]
        b2 = k2 f1 + b1[n-1]  (all-pass output);     e = (u + b2)/2  (notch output)
    The gradient de/dk0 = (1-k2^2)/2 z^-1 (1 - z^-2) u / D(z)^2 equals (1+k2) z^-1 u / D(z) at the
    notch frequency (where (1 - z^-2)/D = 2/(1-k2) is real), i.e. Regalia's simplified regressor
    phi = (1+k2) b0[n-1] taken from inside the lattice.  Update (recursive Gauss-Newton with
    forgetting factor lam, memory ~ 1/(1-lam) samples):
        R <- lam R + phi^2;   g = phi e / R;   k0 <- k0 - clip(g, +-tr),
    tr = trust (1 - k2) sqrt(1 - k0^2) -- `trust` notch widths expressed in k0 (a trust region
    that only acts in start-up transients, when R is still tiny).  k0 is clipped to
    [-cos(2 pi f_min/fs), -cos(2 pi f_max/fs)], strictly inside (-1, 1);
    f_hat = fs/(2 pi) arccos(-k0).

    Parameters: bandwidth (notch -3 dB bandwidth, Hz), forgetting (lam, 0 < lam < 1), trust,
    f_init, f_min, f_max (Hz), dead_time (s).  A narrow notch with a long memory is accurate but
    tracks steps slowly: after a step the regressor power drops and R keeps the old, larger
    power for ~ln(ratio)/(1-lam) samples.

    ops_per_sample = 34: lattice 8, notch output 2, regressor 1, R update 3, Gauss-Newton step 3
    (phi e, + tiny, /), trust bound 4 (k0^2, 1 -, sqrt, *), its clip 3 (negate, 2 compares),
    k0 update 1, k0 bounds 2, read-out 3 (negate, arccos, scale), input guard 4.
    """

    name = "regalia"
    _param_names = ("bandwidth", "forgetting", "trust", "f_init", "f_min", "f_max", "dead_time")

    def __init__(self, *, bandwidth: float = 2.0, forgetting: float = 0.997,
                 trust: float = 0.01, f_init: float = 5.0, f_min: float = 0.1,
                 f_max: float = 100.0, dead_time: float = 0.1):
        self.bandwidth = _positive("bandwidth", bandwidth)
        self.forgetting = float(forgetting)
        if not 0.0 < self.forgetting < 1.0:
            raise ValueError(f"forgetting must be in (0, 1), got {forgetting!r}")
        self.trust = _positive("trust", trust)
        self._common(f_init, f_min, f_max, dead_time)

    def ops_per_sample(self, fs: float = 1000.0) -> int:
        _positive("fs", fs)
        return 8 + 2 + 1 + 3 + 3 + 4 + 3 + 1 + 2 + 3 + _GUARD_OPS

    def run(self, y, fs: float) -> EstimateTrace:
        Y, finite, squeeze, fs = _prepare(y, fs)
        runs, n = Y.shape
        lo, hi = self._bounds(fs)
        if not self.bandwidth < 0.5 * fs:
            raise ValueError("bandwidth must be below fs/2")
        t = math.tan(math.pi * self.bandwidth / fs)
        k2 = (1.0 - t) / (1.0 + t)
        c = 1.0 + k2
        lam = self.forgetting
        width = self.trust * (1.0 - k2)
        k_lo, k_hi = -math.cos(_TWO_PI * lo / fs), -math.cos(_TWO_PI * hi / fs)
        k0 = np.full(runs, -math.cos(_TWO_PI * min(max(self.f_init, lo), hi) / fs))
        b0p = np.zeros(runs)
        b1p = np.zeros(runs)
        R = np.zeros(runs)
        adapt, live = _adapt_mask(Y, finite, _n_dead(self.dead_time, fs))
        U = np.where(finite, Y, 0.0)
        K = np.empty((runs, n))
        tiny = np.finfo(float).tiny
        for i in range(n):
            u = U[:, i]
            ok = finite[:, i]
            ad = adapt[:, i]
            f1 = u - k2 * b1p
            f0 = f1 - k0 * b0p
            b1 = k0 * f0 + b0p
            b2 = k2 * f1 + b1p
            e = 0.5 * (u + b2)
            phi = c * b0p
            R_new = lam * R + phi * phi
            g = phi * e / (R_new + tiny)  # recursive Gauss-Newton step
            tr = width * np.sqrt(1.0 - k0 * k0)  # trust region: `trust` notch widths in k0
            k_new = np.clip(k0 - np.clip(g, -tr, tr), k_lo, k_hi)
            R = np.where(ad, R_new, R)
            k0 = np.where(ad, k_new, k0)
            b0p = np.where(ok, f0, b0p)
            b1p = np.where(ok, b1, b1p)
            K[:, i] = k0
        f_est = np.arccos(-K) * (fs / _TWO_PI)
        f, valid = _hold(f_est, live, self.f_init)
        return _trace(f, valid, squeeze)


# ---------------------------------------------------------------- Hsu-Ortega-Damm global ANF
class HsuOrtegaDammANF(_Baseline):
    """Hsu-Ortega-Damm globally convergent adaptive notch filter (IEEE Trans. AC 44(4), 1999).

    Continuous time (theta in rad/s, x1 = x, x2 = x'):
        x'' + 2 zeta theta x' + theta^2 x = theta^2 y
        theta' = -g x1 eps,   eps = theta^2 y - 2 zeta theta x2   (= x'' + theta^2 x)
    normalize=False: g = gamma, the published law.  gamma then has units 1/m^2 and the rate of
        convergence scales with the squared amplitude: near lock theta' ~ -gamma w A^2/(4 zeta^2)
        (theta - w), so for A = 1 mm, zeta = 0.6, w = 4 pi the default gamma would be far too
        small -- pick gamma ~ rate * 4 zeta^2 / (w A^2).
    normalize=True (default): g = gamma / (theta E), E the bias-corrected running mean (time
        constant `power_tau`) of the oscillator energy x1^2 + (x2/theta)^2, which is the squared
        amplitude of x when locked.  Then theta' ~ -gamma (theta^2 - w^2)/(2 theta)
        ~ -gamma (theta - w): gamma (1/s) is an adaptation rate independent of amplitude and
        frequency.  The gain stays positive, so the structure of the HOD law is kept.

    Discretisation (h = 1/fs), per sample, semi-implicit Euler (damping implicit, position
    updated with the new velocity; stable for h theta < 2):
        x2 <- (x2 + h theta^2 (y - x1)) / (1 + 2 zeta theta h);   x1 <- x1 + h x2
        eps = theta^2 y - 2 zeta theta x2;   theta <- theta - h g x1 eps
    theta is clipped to [2 pi f_min, 2 pi min(f_max, fs/(4 pi))].  The discrete oscillator resonates at
    (2/h) arcsin(theta h/2), not at theta (relative error (theta h)^2/24, 1.6e-4 at 10 Hz and
    1 kHz), so the read-out is f_hat = (fs/pi) arcsin(theta h/2); this removes the bias.

    Parameters: zeta (damping ratio of the filter), gamma (adaptation gain), normalize,
    power_tau (s), f_init, f_min, f_max (Hz), dead_time (s).

    ops_per_sample = 39 (normalize=False: 26): theta^2 1, x2 update 7, x1 update 2, eps 4;
    normalisation 13 (x2/theta, decay power of the bias correction, energy mean 6, correction 2,
    gain theta E + tiny and division 3); theta update 3, clip 2, read-out 3 (theta h/2, arcsin,
    scale), input guard 4.
    """

    name = "hod"
    _param_names = ("zeta", "gamma", "normalize", "power_tau", "f_init", "f_min", "f_max",
                    "dead_time")

    def __init__(self, *, zeta: float = 0.6, gamma: float = 3.0, normalize: bool = True,
                 power_tau: float = 0.1, f_init: float = 5.0, f_min: float = 0.1,
                 f_max: float = 100.0, dead_time: float = 0.1):
        self.zeta = _positive("zeta", zeta)
        self.gamma = _positive("gamma", gamma)
        if not isinstance(normalize, (bool, np.bool_)):
            raise TypeError(f"normalize must be a bool, got {normalize!r}")
        self.normalize = bool(normalize)
        self.power_tau = _positive("power_tau", power_tau)
        self._common(f_init, f_min, f_max, dead_time)

    def ops_per_sample(self, fs: float = 1000.0) -> int:
        _positive("fs", fs)
        core = 1 + 7 + 2 + 4 + 3 + 2 + 3
        return core + (1 + 1 + 6 + 2 + 3 if self.normalize else 0) + _GUARD_OPS

    def run(self, y, fs: float) -> EstimateTrace:
        Y, finite, squeeze, fs = _prepare(y, fs)
        runs, n = Y.shape
        lo, hi = self._bounds(fs)
        hi = min(hi, fs / (4.0 * math.pi))  # keep theta h <= 1/2 (stable, accurate)
        lo = min(lo, 0.5 * hi)
        h = 1.0 / fs
        th_lo, th_hi = _TWO_PI * lo, _TWO_PI * hi
        th = np.full(runs, _TWO_PI * min(max(self.f_init, lo), hi))
        x1 = np.zeros(runs)
        x2 = np.zeros(runs)
        P = np.zeros(runs)
        ak = np.ones(runs)
        a = math.exp(-h / self.power_tau)
        zh2 = 2.0 * self.zeta * h
        z2 = 2.0 * self.zeta
        hg = h * self.gamma
        adapt, live = _adapt_mask(Y, finite, _n_dead(self.dead_time, fs))
        U = np.where(finite, Y, 0.0)
        TH = np.empty((runs, n))
        tiny = np.finfo(float).tiny
        for i in range(n):
            u = U[:, i]
            ok = finite[:, i]
            ad = adapt[:, i]
            th2 = th * th
            x2n = (x2 + h * th2 * (u - x1)) / (1.0 + zh2 * th)
            x1n = x1 + h * x2n
            eps = th2 * u - z2 * th * x2n
            if self.normalize:
                q = x2n / th
                ak_n = ak * a
                Pn = a * P + (1.0 - a) * (x1n * x1n + q * q)
                N_ = Pn / (1.0 - ak_n)  # bias-corrected running mean of the energy
                g = hg / (th * N_ + tiny)
                P = np.where(ok, Pn, P)
                ak = np.where(ok, ak_n, ak)
            else:
                g = hg
            th_new = np.clip(th - g * x1n * eps, th_lo, th_hi)
            th = np.where(ad, th_new, th)
            x1 = np.where(ok, x1n, x1)
            x2 = np.where(ok, x2n, x2)
            TH[:, i] = th
        f, valid = _hold(np.arcsin(0.5 * h * TH) * (2.0 * fs / _TWO_PI), live, self.f_init)
        return _trace(f, valid, squeeze)


# -------------------------------------------------------------------- interpolated sliding DFT
class InterpolatedDFT(_Baseline):
    """Sliding-window DFT with peak picking, three-bin interpolation and image compensation.

    Every `hop` samples the last N = round(window fs) samples are mean-removed, windowed and
    transformed (rfft of length M = zero_pad N).  The largest |X|^2 between f_min and f_max is
    the coarse peak k (padded bins, nu0 = k/P unpadded bins, P = zero_pad); with the neighbours
    one *unpadded* bin away, X- = X[k-P], X+ = X[k+P], the offset (unpadded bins) is
        hann (periodic Hann):  delta = 2 Re[(X- - X+) / (2 X[k] - X- - X+)]
        rect:                  delta = tan(pi/N)/(pi/N) Re[(X- - X+) / (2 X[k] - X- - X+)]
    The Hann formula is exact for a complex tone (from X_hann = X/2 - X(nu-1)/4 - X(nu+1)/4 and
    X(nu) ~ 1/(kap - nu)); the rect one is Candan's bias-corrected version of Jacobsen's.
    A real tone also has an image at -kap (and the mean removal leaves a DC term), which biases
    delta badly when the window holds only a few periods (3.8 % at 2.3 Hz, 1 s Hann window).
    `image_iters` passes remove them: with kap = nu0 + delta, the complex amplitude a is solved
    from the peak bin using the exact model of the mean-removed windowed real tone
        X(nu) = a [W(nu - kap) - W(nu) D(-kap)/N] + conj(a) [W(nu + kap) - W(nu) D(kap)/N]
    (W the window's DTFT, D the rectangular one, nu in unpadded bins), the conj(a) and mean
    terms are subtracted from the three bins and delta is recomputed (fixed-point iteration;
    3 passes bring the 1 s Hann error at 2.3 Hz to ~1e-4).  delta is clipped to [-1, 1] and
    f = (nu0 + delta) fs / N, held until the next update.

    Before the first full window the output is f_init, invalid.  A frame with more than
    `max_missing` (fraction of N) non-finite samples is not used (estimate held, output invalid
    until the next good frame).  Works for windows holding >= ~1.5 periods (window >= 1.5/f).

    Parameters: window (s), hop (samples), zero_pad (integer >= 1), window_type ("hann" |
    "rect"), image_iters (>= 0), f_init, f_min, f_max (Hz), max_missing, dead_time (s).

    ops_per_sample = input guard 4 + [mean N + 1, subtraction N, window N (hann only),
    FFT 5 M log2 M, peak search 4 per searched bin (|X|^2 3, compare 1), three-bin formula 16
    (complex divide counted as its real part, 7), image pass 492 (hann) / 254 (rect) each
    (kernel evaluations: Dirichlet 11 = 2 sin, 2 scalings, divide, compare, phase, cos+sin,
    2 products; Hann kernel 3 Dirichlets + 12; 2x2 solve; three corrected bins; formula),
    clip 2, conversion 3] / hop.  Default (N = M = 1000, hop 10, 50 bins): 5457.
    """

    name = "idft"
    _param_names = ("window", "hop", "zero_pad", "window_type", "image_iters", "f_init",
                    "f_min", "f_max", "max_missing", "dead_time")

    def __init__(self, *, window: float = 1.0, hop: int = 10, zero_pad: int = 1,
                 window_type: str = "hann", image_iters: int = 3, f_init: float = 5.0,
                 f_min: float = 0.3, f_max: float = 50.0, max_missing: float = 0.1,
                 dead_time: float = 0.1):
        self.window = _positive("window", window)
        if not isinstance(hop, (int, np.integer)) or isinstance(hop, bool) or hop < 1:
            raise ValueError(f"hop must be an integer >= 1 (samples), got {hop!r}")
        self.hop = int(hop)
        if not isinstance(zero_pad, (int, np.integer)) or isinstance(zero_pad, bool) or zero_pad < 1:
            raise ValueError(f"zero_pad must be an integer >= 1, got {zero_pad!r}")
        self.zero_pad = int(zero_pad)
        if window_type not in ("hann", "rect"):
            raise ValueError(f"window_type must be 'hann' or 'rect', got {window_type!r}")
        self.window_type = window_type
        if (not isinstance(image_iters, (int, np.integer)) or isinstance(image_iters, bool)
                or image_iters < 0):
            raise ValueError(f"image_iters must be an integer >= 0, got {image_iters!r}")
        self.image_iters = int(image_iters)
        self.max_missing = float(max_missing)
        if not 0.0 <= self.max_missing < 1.0:
            raise ValueError(f"max_missing must be in [0, 1), got {max_missing!r}")
        self._common(f_init, f_min, f_max, dead_time)

    def _kernel(self, x, N):
        """DTFT of the window at offset x (unpadded bins): sum_n w[n] exp(-j 2 pi x n / N)."""
        if self.window_type == "hann":
            return (0.5 * _rect_kernel(x, N) - 0.25 * _rect_kernel(x - 1.0, N)
                    - 0.25 * _rect_kernel(x + 1.0, N))
        return _rect_kernel(x, N)

    def _image_step(self, Xm, X0, Xp, nu0, delta, N, scale):
        """One pass of negative-frequency (image) and mean-removal compensation.

        Model of the mean-removed, windowed real tone x = a e^{j 2 pi kap n/N} + conj(a) e^{-...}:
            X(nu) = a [W(nu - kap) - W(nu) D(-kap)/N] + conj(a) [W(nu + kap) - W(nu) D(kap)/N]
        (W the window kernel, D the rectangular one).  With kap = nu0 + delta, a is solved from
        the peak bin (a real-linear 2x2 system), the image and mean terms are removed from the
        three bins, and delta is recomputed with the three-bin formula.
        """
        kap = nu0 + delta
        Dm = _rect_kernel(-kap, N)
        Dp = _rect_kernel(kap, N)
        out = []
        Wnu = [self._kernel(nu0 + d, N) for d in (-1.0, 0.0, 1.0)]
        H = [self._kernel(nu0 + d + kap, N) - Wn * Dp / N for d, Wn in zip((-1.0, 0.0, 1.0), Wnu)]
        G0 = self._kernel(nu0 - kap, N) - Wnu[1] * Dm / N
        # X0 = a G0 + conj(a) H0 -> X0 = ar (G0 + H0) + ai j (G0 - H0)
        pv, qv = G0 + H[1], 1j * (G0 - H[1])
        det = pv.real * qv.imag - qv.real * pv.imag
        ar = (X0.real * qv.imag - qv.real * X0.imag) / det
        ai = (pv.real * X0.imag - X0.real * pv.imag) / det
        a = ar + 1j * ai
        ac = np.conj(a)
        for Xb, Hb, Wn in zip((Xm, X0, Xp), H, Wnu):
            out.append(Xb - ac * Hb + a * Wn * Dm / N)
        cm, c0, cp = out
        return scale * ((cm - cp) / (2.0 * c0 - cm - cp)).real

    def _sizes(self, fs: float):
        N = int(round(self.window * fs))
        if N < 8:
            raise ValueError(f"window too short: {N} samples (need >= 8)")
        M = self.zero_pad * N
        lo, hi = self._bounds(fs)
        P = self.zero_pad
        kmin = max(int(math.ceil(lo * M / fs)), P)
        kmax = min(int(math.floor(hi * M / fs)), M // 2 - P)
        if kmax < kmin:
            raise ValueError("no DFT bins between f_min and f_max for this window")
        return N, M, kmin, kmax

    def _image_ops(self) -> int:
        """Operations of one image-compensation pass (see the class docstring)."""
        kd = 11  # Dirichlet kernel
        kw = 3 * kd + 2 + 6 + 4 if self.window_type == "hann" else kd
        return (1 + 2 * kd + 3 * (kw + 1) + 3 * (kw + 2 + 8 + 2) + (kw + 1 + 8 + 2)
                + 4 + 3 + 8 + 1 + 3 * 24 + 16)

    def ops_per_sample(self, fs: float = 1000.0) -> float:
        fs = _positive("fs", fs)
        N, M, kmin, kmax = self._sizes(fs)
        nb = kmax - kmin + 1
        per_frame = ((N + 1) + N + (N if self.window_type == "hann" else 0)
                     + 5 * M * math.log2(M) + 4 * nb + 16
                     + self.image_iters * self._image_ops() + 2 + 3)
        return _GUARD_OPS + per_frame / self.hop

    def run(self, y, fs: float) -> EstimateTrace:
        Y, finite, squeeze, fs = _prepare(y, fs)
        runs, n = Y.shape
        N, M, kmin, kmax = self._sizes(fs)
        P = self.zero_pad
        dead = _dead_mask(Y, finite, _n_dead(self.dead_time, fs))
        f_est = np.full((runs, n), self.f_init)
        frame_ok_s = np.zeros((runs, n), dtype=bool)
        if n >= N:
            Yf = _forward_fill(Y, finite)
            ends = np.arange(N - 1, n, self.hop)
            nf = ends.size
            miss = np.concatenate([np.zeros((runs, 1)), np.cumsum(~finite, axis=1)], axis=1)
            missing = miss[:, ends + 1] - miss[:, ends + 1 - N]  # (runs, nf)
            if self.window_type == "hann":
                w = 0.5 - 0.5 * np.cos(_TWO_PI * np.arange(N) / N)
                scale = 2.0
            else:
                w = None
                x = math.pi / N
                scale = math.tan(x) / x
            frames = np.lib.stride_tricks.sliding_window_view(Yf, N, axis=1)[:, ::self.hop]
            f_fr = np.full((runs, nf), self.f_init)
            ok_fr = np.zeros((runs, nf), dtype=bool)
            chunk = max(1, int(4_000_000 // (M * runs)))
            bins = np.arange(kmin, kmax + 1)
            for j0 in range(0, nf, chunk):
                fr = np.array(frames[:, j0:j0 + chunk, :])  # (runs, c, N) copy
                fr -= fr.mean(axis=-1, keepdims=True)
                if w is not None:
                    fr *= w
                X = np.fft.rfft(fr, n=M, axis=-1)
                mag = X.real[..., kmin:kmax + 1] ** 2 + X.imag[..., kmin:kmax + 1] ** 2
                k = bins[np.argmax(mag, axis=-1)][..., None]
                Xm = np.take_along_axis(X, k - P, axis=-1)[..., 0]
                X0 = np.take_along_axis(X, k, axis=-1)[..., 0]
                Xp = np.take_along_axis(X, k + P, axis=-1)[..., 0]
                nu0 = k[..., 0] / P  # coarse peak, unpadded bins
                with np.errstate(all="ignore"):
                    delta = scale * ((Xm - Xp) / (2.0 * X0 - Xm - Xp)).real
                    for _ in range(self.image_iters):
                        delta = self._image_step(Xm, X0, Xp, nu0, np.clip(delta, -1, 1), N,
                                                 scale)
                    den = 2.0 * X0 - Xm - Xp
                good = (np.isfinite(delta) & (den != 0)
                        & (missing[:, j0:j0 + chunk] <= self.max_missing * N))
                delta = np.clip(np.where(good, delta, 0.0), -1.0, 1.0)
                f_fr[:, j0:j0 + chunk] = np.where(good, (k[..., 0] / P + delta) * (fs / N),
                                                  self.f_init)
                ok_fr[:, j0:j0 + chunk] = good
            # sample i >= N-1 uses the latest frame ending at or before i
            j = (np.arange(N - 1, n) - (N - 1)) // self.hop
            f_est[:, N - 1:] = f_fr[:, j]
            frame_ok_s[:, N - 1:] = ok_fr[:, j]
        f, valid = _hold(f_est, frame_ok_s & finite & ~dead, self.f_init)
        return _trace(f, valid, squeeze)


# ---------------------------------------------------------------------------- zero crossing
class ZeroCrossing(_Baseline):
    """Zero-crossing frequency counter with hysteresis.

    Per sample: optional 2nd-order Butterworth low-pass prefilter (cutoff `lowpass` Hz, bilinear,
    transposed direct form II; None = off), running amplitude a = sqrt(2 P), P an exponential mean
    of z^2 (time constant `amp_tau`, bias-corrected at start-up).  A Schmitt trigger with
    thresholds +-hysteresis*a decides the half-wave; the crossing instant is the last sign change
    before the trigger flips, linearly interpolated between the two samples around it:
    t_c = t_prev + (t - t_prev) z_prev / (z_prev - z).  f_hat = m / (2 (t_last - t_first)) over the
    m + 1 newest crossings, m + 1 = the number of crossings in the last `window` seconds but at
    least `min_crossings` (so a slow tone still gets an estimate).  Invalid until min_crossings
    crossings are seen, when the last crossing is older than 1/f_min, for dead input and for
    non-finite samples (skipped; interpolation then spans the gap).  The recursion is causal; it
    is evaluated vectorised over time (see _run_row).
    The hysteresis must clear the noise left after the prefilter: without it, the paper's noise
    (std 7 % of A) needs hysteresis >= 0.3, and 0.1 gives spurious crossings.

    Parameters: window (s), hysteresis (fraction of the amplitude), amp_tau (s), lowpass (Hz or
    None), min_crossings (>= 3), f_init, f_min (Hz), dead_time (s).

    ops_per_sample = 41 (32 without prefilter): prefilter 9 (5 *, 4 +), amplitude 10 (mean 4,
    bias correction 3 incl. the decay power, 2P/.. 1, sqrt, scale), sign change 2, crossing
    interpolation 5, Schmitt trigger 3, window bookkeeping 2 (t - W, compare with the oldest
    crossing in the window), estimate 4, stale check 2, input guard 4.
    """

    name = "zc"
    _param_names = ("window", "hysteresis", "amp_tau", "lowpass", "min_crossings", "f_init",
                    "f_min", "dead_time")

    def __init__(self, *, window: float = 1.0, hysteresis: float = 0.2, amp_tau: float = 0.5,
                 lowpass: float | None = 20.0, min_crossings: int = 3, f_init: float = 5.0,
                 f_min: float = 0.3, dead_time: float = 0.1):
        self.window = _positive("window", window)
        self.hysteresis = _positive("hysteresis", hysteresis, allow_zero=True)
        if self.hysteresis >= 1.0:
            raise ValueError("hysteresis must be < 1 (fraction of the amplitude)")
        self.amp_tau = _positive("amp_tau", amp_tau)
        self.lowpass = None if lowpass is None else _positive("lowpass", lowpass)
        if (not isinstance(min_crossings, (int, np.integer)) or isinstance(min_crossings, bool)
                or min_crossings < 3):
            raise ValueError(f"min_crossings must be an integer >= 3, got {min_crossings!r}")
        self.min_crossings = int(min_crossings)
        self.f_init = _positive("f_init", f_init)
        self.f_min = _positive("f_min", f_min)
        self.dead_time = _positive("dead_time", dead_time)

    def ops_per_sample(self, fs: float = 1000.0) -> int:
        _positive("fs", fs)
        return (9 if self.lowpass is not None else 0) + 10 + 2 + 5 + 3 + 2 + 4 + 2 + _GUARD_OPS

    def _biquad(self, fs: float):
        fc = self.lowpass
        if fc >= 0.5 * fs:
            raise ValueError("lowpass cutoff must be below fs/2")
        K = math.tan(math.pi * fc / fs)
        q = math.sqrt(2.0)
        norm = 1.0 / (1.0 + q * K + K * K)
        b0 = K * K * norm
        return b0, 2.0 * b0, b0, 2.0 * (K * K - 1.0) * norm, (1.0 - q * K + K * K) * norm

    def run(self, y, fs: float) -> EstimateTrace:
        Y, finite, squeeze, fs = _prepare(y, fs)
        runs, n = Y.shape
        dead = _dead_mask(Y, finite, _n_dead(self.dead_time, fs))
        bq = self._biquad(fs) if self.lowpass is not None else None
        F = np.full((runs, n), self.f_init)
        V = np.zeros((runs, n), dtype=bool)
        for r in range(runs):  # each run on its own: vectorised over time, identical per row
            F[r], V[r] = self._run_row(Y[r], finite[r], fs, bq)
        f, valid = _hold(F, V & ~dead, self.f_init)
        return _trace(f, valid, squeeze)

    def _run_row(self, y, finite, fs, bq):
        """Causal per-sample recursion of the class docstring, evaluated vectorised over time.

        The prefilter and the amplitude mean are linear recursions over the finite samples
        (lfilter on the compressed series = state held over non-finite samples).  The Schmitt
        trigger state after a sample is the sign of the latest threshold excursion; a flip from
        a known state confirms one crossing, whose instant is the last sign change at or
        before the flip (it is the wanted direction, since the signal went from beyond one
        threshold to beyond the other).
        """
        from scipy.signal import lfilter  # heavy: loaded on first use

        n = y.size
        F = np.full(n, self.f_init)
        V = np.zeros(n, dtype=bool)
        idx = np.flatnonzero(finite)
        if idx.size < 2:
            return F, V
        u = y[idx]
        z = lfilter([bq[0], bq[1], bq[2]], [1.0, bq[3], bq[4]], u) if bq is not None else u
        lam = math.exp(-1.0 / (self.amp_tau * fs))
        Pm = lfilter([1.0 - lam], [1.0, -lam], z * z)
        lamk = lam ** np.arange(1, idx.size + 1, dtype=float)
        h = self.hysteresis * np.sqrt(2.0 * Pm / (1.0 - lamk))
        tt = idx.astype(float)
        # sign changes between consecutive finite samples and their interpolated instants
        neg = z < 0
        sc = np.zeros(idx.size, dtype=bool)
        sc[1:] = neg[1:] != neg[:-1]
        j = np.arange(idx.size)
        last_sc = np.maximum.accumulate(np.where(sc, j, 0))
        # Schmitt trigger
        ev = np.where(z > h, 1, np.where(z < -h, -1, 0))
        jev = np.maximum.accumulate(np.where(ev != 0, j, -1))
        state = np.where(jev >= 0, ev[np.maximum(jev, 0)], 0)
        prev = np.concatenate([[0], state[:-1]])
        conf = (state != prev) & (prev != 0)
        jc = np.flatnonzero(conf)
        if jc.size == 0:
            return F, V
        k = last_sc[jc]  # sign change k: between compressed samples k-1 and k
        zp, zc = z[k - 1], z[k]
        T = tt[k - 1] + (tt[k] - tt[k - 1]) * zp / (zp - zc)  # crossing instants (samples)
        C = idx[jc]  # sample index at which each crossing is confirmed
        # per-sample estimate from the crossings confirmed so far
        ns = np.arange(n)
        jn = np.searchsorted(C, ns, side="right")  # crossings known at sample n
        older = np.minimum(np.searchsorted(T, ns - self.window * fs, side="left"), jn)
        c_use = np.minimum(np.maximum(jn - older, self.min_crossings), jn)
        m = c_use - 1
        est = jn >= self.min_crossings
        last = np.maximum(jn - 1, 0)
        t_last = T[last]
        span = t_last - T[np.maximum(last - m, 0)]
        est &= span > 0
        F = np.where(est, m * fs / (2.0 * np.where(est, span, 1.0)), self.f_init)
        V = est & finite & (ns - t_last <= fs / self.f_min)
        return F, V


# --------------------------------------------------------------------------------- registry
BASELINES = {"regalia": RegaliaANF, "hod": HsuOrtegaDammANF, "idft": InterpolatedDFT,
             "zc": ZeroCrossing}

_ALIASES = {cls.__name__.lower(): key for key, cls in BASELINES.items()}
_ALIASES.update({"hsuortegadamm": "hod", "dft": "idft", "zerocrossing": "zc"})


def _key(name: str) -> str:
    k = str(name).lower()
    k = _ALIASES.get(k, k)
    if k not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; choose from {sorted(BASELINES)} "
                         f"or the class names")
    return k


def tradeoff_grid(name: str) -> list[dict]:
    """Six parameter sets (constructor keywords), from fast/noisy to slow/accurate.

    name: "regalia" | "hod" | "idft" | "zc" or the class name (case-insensitive).  Measured on
    the paper's case (2 Hz, A = 1 mm, noise variance 5e-9 m^2, fs = 1 kHz, f_init = 5 Hz), the
    median 2 % settling time grows and the steady RMSE falls along each list, roughly:
        regalia  0.6 s / 6e-3 Hz  ...  1.6 s / 5e-4 Hz   (the narrow-notch, long-memory end is
                 slow to follow a 2 -> 4.5 Hz step with a halved amplitude: > 5 s)
        hod      0.7 s / 3e-3 Hz  ...  4 s / 5e-4 Hz      (first entry: fastest step tracking,
                 not the fastest start-up)
        idft     window = settling time (0.75 ... 4 s) / 6e-3 ... 4e-4 Hz
        zc       0.7 s start-up for all (needs one period), step response ~ window,
                 7e-3 ... 1.3e-3 Hz
    """
    k = _key(name)
    if k == "regalia":
        return [dict(bandwidth=b, forgetting=lam) for b, lam in
                [(4.0, 0.995), (3.0, 0.996), (2.0, 0.997), (1.5, 0.998), (1.0, 0.999),
                 (0.7, 0.9993)]]
    if k == "hod":
        return [dict(zeta=z, gamma=g) for z, g in
                [(0.7, 6.0), (0.6, 3.0), (0.4, 2.0), (0.3, 1.5), (0.3, 1.0), (0.3, 0.7)]]
    if k == "idft":
        return [dict(window=w) for w in (0.75, 1.0, 1.5, 2.0, 3.0, 4.0)]
    return [dict(window=w) for w in (0.25, 0.5, 1.0, 1.5, 2.0, 3.0)]
