"""The practical algebraic estimator: staggered growing windows ("chains") with LS kernels.

Why: the printed estimators integrate from t = 0 with growing t^k weights, so in noise they drift
after about a period and cannot follow a change of frequency (ERRATA 9). Polynomial modulating
kernels are near the Cramer-Rao bound when the window spans about one period, and poor when it
spans many. So:

- K chains accumulate moments mu_j = sum_i (i/N)^j y_i of the signal from their own start
  (bounded: i <= N, so no t^k growth, no drift); N is the chain's planned length,
  window_periods / f_hat (clamped), set when it (re)starts;
- each step evaluates one chain (round robin; the chain list rotates, so in the C code this costs
  nothing): its P kernel equations (`kernels.design`) are solved by least squares over the window
  as it is so far (a growing window), giving an estimate, the normalised residual rho
  (consistency with the signal model) and an energy;
- a chain's estimate is usable when its window spans min_window, the frequency is inside
  [f_min, f_max], and its weight, window length^3 (the Cramer-Rao scaling) times soft gates that
  ramp in as rho falls below consistency_max and as the window grows past min_periods, is
  positive; the output is the weighted average of the usable chains, held when none is usable
  (valid = 0). quality in [0, 1] is the weighted consistency 1 - rho / consistency_max;
- a chain restarts when its window is complete (or, after the frequency rose, longer than the new
  planned length), at most one restart per N/K samples (staggering) unless overdue by that much;
  with no recent estimate (none usable for two planned windows), windows are planned window_max
  long (so low frequencies are found, and a wrong early estimate cannot trap the windows);
- a window is usable only if its signal projection exceeds the noise's by snr_min (noise variance
  tracked from second differences), so pure noise is never reported as a frequency;
- an implausible sample is a fault: non-finite, |y| above sample_limit (the sensor's range), a
  step from the previous sample larger than a full-range tone at f_max can make (SLEW_MARGIN x
  2 pi f_max sample_limit / fs: random bits, jumps), or the last of stuck_samples identical
  samples (clipping, a stuck or dead sensor). Then valid = 0 (and for fault_holdoff after it),
  the estimate is held, every chain stops (the chirp's trend is forgotten), and they restart
  staggered as at start-up, so the estimator recovers one window after the fault ends;
- valid implies f_min <= f_hat <= f_max (the chirp's extrapolated trend is checked too).

Chirp (`kind = "chirp"`): each window is solved for its centre frequency with the local chirp's
kernels (`derive.local_chirp_annihilator`: the harmonic kernels plus their first order in the
window's relative chirp rate r L = 2 phi2 L / omega, with phi2 from the trend), and gives the
trend a point that is linear in the unknown rate (`_solve_chirp`); a weighted least-squares line
through the points (`_trend`) is the frequency now and phi2. The harmonic kernels alone are off
by up to 2 % (depending on the phase) on windows of about a period of Fig. 9's chirp at 0.5 Hz,
whose frequency moves 10-20 % over one: the trend through them took 3.5 s (p95) to settle.

The step is written once, with backend-neutral operations, and run two ways: on numpy arrays
(`run`, vectorised across runs and chains: the reference) and on CasADi SX (`step_function`, the
function code generation turns into C). Both therefore share every formula.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import SignalError
from .base import EstimateTrace
from ..config.estimator import EstimatorConfig
from .kernels import (KernelDesign, NumpyOps, design, functionals, rate_functionals,
                      scaled_moments, solve_window, solve_window_rate)

TINY = 1e-30
BIG = 1e9  # counters saturate here (float32 keeps integers exact below 2^24 ~ 1.7e7... and
# saturated counters only need to stay large)
SPREAD = 0.05  # the trend line is used once the lags' weighted std exceeds 5 % of its memory
Y_BIG = 1e6  # |y| above this (m) is a fault, like NaN and inf, when no sample_limit is given
SLEW_MARGIN = 2.0  # a step between samples above SLEW_MARGIN x (2 pi f_max limit / fs) is a fault
R_MAX = 0.5  # chirp: the relative rate over a window, r L, used in its kernels is within +-R_MAX
REL_MAX = 0.5  # chirp: the window's relative sensitivity to it, F' / F, is within +-REL_MAX


class CasadiOps:
    @staticmethod
    def where(c, a, b):
        return ca.if_else(c, a, b)

    sqrt = staticmethod(ca.sqrt)
    fmax = staticmethod(ca.fmax)
    fmin = staticmethod(ca.fmin)
    fabs = staticmethod(ca.fabs)
    floor = staticmethod(ca.floor)
    land = staticmethod(ca.logic_and)
    lor = staticmethod(ca.logic_or)
    lnot = staticmethod(ca.logic_not)


@dataclass(frozen=True)
class Layout:
    """Names and positions of the state vector: per chain, then global."""

    K: int
    moments: tuple  # indices of the accumulated moments
    chirp: bool
    ends: bool  # kernels need the window's first sample (trapezoid end correction)

    @property
    def chain_fields(self) -> list[str]:
        f = ["active", "n", "N", "inv_N"] + (["y_start"] if self.ends else [])
        f += [f"mu{j}" for j in self.moments]
        f += ["w", "wf", "wq"]  # weight, weight x frequency, weight x quality
        return f

    @property
    def global_fields(self) -> list[str]:
        g = ["since_reset", "since_fault", "since_valid", "f_out", "valid", "q_out",
             "y1", "y2", "noise", "same", "primed"]  # last two samples, noise variance,
        # flat-run length, a plausible sample seen (the step test needs a previous sample)
        if self.chirp:  # forgetting sums of the trend regression f(lag) = a + b lag
            g += ["S0", "S1", "S2", "Sf", "Sfl", "phi2_out"]
        return g

    @property
    def size(self) -> int:
        return self.K * len(self.chain_fields) + len(self.global_fields)

    def names(self) -> list[str]:
        out = [f"c{k}.{f}" for k in range(self.K) for f in self.chain_fields]
        return out + self.global_fields

    def split(self, x: list):
        m = len(self.chain_fields)
        chains = [dict(zip(self.chain_fields, x[k * m:(k + 1) * m])) for k in range(self.K)]
        glob = dict(zip(self.global_fields, x[self.K * m:]))
        return chains, glob

    def join(self, chains: list[dict], glob: dict) -> list:
        out = []
        for c in chains:
            out += [c[f] for f in self.chain_fields]
        return out + [glob[g] for g in self.global_fields]


class WindowedEstimator:
    """The windowed algebraic estimator for one configuration (see module docstring)."""

    def __init__(self, cfg: EstimatorConfig | None = None, sample_rate: float | None = None):
        cfg = cfg or EstimatorConfig()
        if sample_rate is not None and sample_rate != cfg.sample_rate:
            import dataclasses

            cfg = dataclasses.replace(cfg, sample_rate=float(sample_rate))
            msg = cfg.check()
            if msg:
                raise SignalError(f"sample rate {sample_rate:g} Hz: {msg}")
        self.cfg = cfg
        # every window is solved for its centre frequency: with the harmonic kernels, or for a
        # chirp with the local chirp's (the harmonic ones plus their first order in the chirp
        # rate, which the trend supplies); for a chirp a trend regression over the windows moves
        # the centre frequencies to "now"
        self.design: KernelDesign = design("local_chirp" if cfg.kind == "chirp" else "harmonic",
                                           cfg.order, cfg.n_equations, cfg.offset_blind)
        self.layout = Layout(cfg.chains, self.design.used_moments, cfg.kind == "chirp",
                             self.design.needs_end_values)
        fs = cfg.sample_rate
        self.N_initial = float(math.floor(cfg.initial_window * fs + 0.5))
        self._noise_gain = 10 ** (cfg.snr_min / 10) * self.design.unknown_kernel_energy()
        # chirp: the right-hand side (the curvature, which carries the frequency) must stand out
        # of the noise too
        self._rhs_noise_gain = 10 ** (cfg.snr_min / 10) * self.design.rhs_kernel_energy()
        self._holdoff = max(float(cfg.chains), math.floor(cfg.fault_holdoff * fs + 0.5))
        limit = cfg.sample_limit
        self._y_limit = Y_BIG if limit is None else float(limit)
        # the largest step between two samples of a tone of amplitude `limit` at f_max
        self._slew = None if limit is None else SLEW_MARGIN * 2 * math.pi * cfg.f_max * limit / fs

    # ------------------------------------------------------------------ the step (single source)
    def initial_state(self) -> list[float]:
        chains = [{f: 0.0 for f in self.layout.chain_fields} for _ in range(self.cfg.chains)]
        for c in chains:
            c["N"], c["inv_N"] = self.N_initial, 1.0 / self.N_initial
        glob = {g: 0.0 for g in self.layout.global_fields}
        glob["since_reset"] = BIG  # the first chain may start at once
        glob["since_fault"] = BIG
        return self.layout.join(chains, glob)

    def _evaluate(self, c: dict, y_now, noise, g: dict, ops):
        """Estimate from one chain's window: (weight, frequency, quality, window length s, and
        for a chirp the trend's point (frequency, twice its lag s)).

        The frequency is the window's (for a chirp: the window centre's) frequency.
        """
        cfg, fs = self.cfg, self.cfg.sample_rate
        n1 = ops.fmax(c["n"] - 1.0, 1.0)  # samples spanned by the window, minus one
        inv_n1 = 1.0 / n1
        scaled = scaled_moments(self.layout.moments, {j: c[f"mu{j}"] for j in self.layout.moments},
                                c["N"] * inv_n1)
        G = functionals(self.design, scaled, c.get("y_start", 0.0), y_now, 0.5, ops)
        if self.layout.chirp:
            x, rho, energy, rel, rL, rhs = self._solve_chirp(G, scaled, c, y_now, g, n1, ops)
        else:
            x, rho, energy = solve_window(self.design, G, ops, TINY)
            x = x[0]
        wL = ops.sqrt(ops.fmax(x, 0.0))  # omega L
        f = wL * inv_n1 * (fs / (2.0 * math.pi))
        # chirp: the window's point for the trend (`_solve_chirp`): frequency, twice its lag
        point = (f * (1.0 - rel * rL), n1 * (1.0 / fs) * (1.0 + 2.0 * rel)) \
            if self.layout.chirp else None
        # the signal's projection must stand out of the noise's (white noise of variance s2 puts
        # s2 n1 per unit kernel energy into these unnormalised functionals): pure noise passes
        # the consistency test now and then, never this one
        noise_floor = self._noise_gain * noise * n1
        ok = ops.land(ops.land(c["active"] > 0.5, n1 >= cfg.min_window * fs),
                      ops.land(ops.land(f >= cfg.f_min, f <= cfg.f_max), energy > noise_floor))
        if self.layout.chirp:
            # a short window of a slow signal is a ramp: its projection on the kernels is large,
            # its curvature noise, and the ratio of the two any frequency (Fig. 9 at 0.5 Hz:
            # 60 ms windows read as 6 Hz now and then); the curvature must stand out as well
            ok = ops.land(ok, rhs > self._rhs_noise_gain * noise * n1)
        # in [0, 1] (rounding can make rho slightly negative); q < 0 has no weight anyway
        q = ops.fmin(ops.fmax(1.0 - rho * (1.0 / cfg.consistency_max), 0.0), 1.0)
        # soft gates: the weight ramps in as rho falls below consistency_max (full at half of it)
        # and as the window grows past min_periods (full at 1.5x), so that a rounding difference
        # (float32 against double) moves the output a little instead of flipping a window in/out
        s_rho = ops.fmin(ops.fmax(2.0 * q, 0.0), 1.0)
        s_per = ops.fmin(ops.fmax((wL * (1.0 / (2.0 * math.pi)) - cfg.min_periods)
                                  * (2.0 / cfg.min_periods), 0.0), 1.0)
        w = ok * (s_rho * s_per) * (n1 * (1.0 / (cfg.window_max * fs))) ** cfg.weight_exponent
        return w, f, q, n1 * (1.0 / fs), point

    def _solve_chirp(self, G, scaled, c: dict, y_now, g: dict, n1, ops):
        """The window solved with the local chirp's kernels at the trend's rate, and its point for
        the trend regression.

        The relative rate over the window, r L = 2 phi2 L / omega (phi2 and omega = 2 pi f from
        the last output; 0 until the trend has a rate), enters the kernels (G + r L G_r). The LS
        solution F(r) is the centre frequency if r is the true rate r*; to first order
        F(r*) = F(r) + F'(r) (r* - r). The trend fits f(lag) = a + b lag (b = -df/dt), and
        r* L = 2 phi2* L / omega = -b L / f, so the window's point is
            F - F' r   at the lag   L / 2 + F' L / f:
        linear in the unknown rate, whatever rate the window was solved at; the regression
        therefore never keeps the error of a rate it no longer has (a window solved before the
        trend had a rate is as good a point as a later one).
        Returns (vartheta, rho, energy, F' / F, r L, the right-hand side's energy).
        """
        fs = self.cfg.sample_rate
        Gr = rate_functionals(self.design, G, scaled, c.get("y_start", 0.0), y_now, 0.5, ops)
        # r L = 2 phi2 (n1 / fs) / (2 pi f_out), bounded where the first order holds
        rL = g["phi2_out"] * n1 * (1.0 / (math.pi * fs)) / ops.fmax(g["f_out"], self.cfg.f_min)
        rL = ops.fmin(ops.fmax(rL, -R_MAX), R_MAX)
        x, rho, energy, dx, rhs = solve_window_rate(self.design, G, Gr, rL, ops, TINY)
        # F' / F = (d x / d r) / (2 x), bounded (a window with no usable estimate has no weight,
        # but its point must stay finite)
        rel = ops.fmin(ops.fmax(dx * 0.5 / ops.fmax(x, TINY), -REL_MAX), REL_MAX)
        return x, rho, energy, rel, rL, rhs

    # The step is composed of four pieces, in this order: the input (fault and noise), the
    # update of every chain, the evaluation (and restart) of the chain in position 0, and the
    # output. Code generation emits each piece once and the C API (firmware/api/pneugen.c)
    # composes them exactly as `step` does, so the update, called once per chain, is emitted once.

    def input_piece(self, g: dict, y, ops=NumpyOps):
        """(g', yv, good): fault detection (NaN/inf/absurd, stuck), noise estimate, counters."""
        cfg, fs = self.cfg, self.cfg.sample_rate
        # not NaN, inf or absurd: a comparison with NaN is false (CasADi folds y == y to true, so
        # that test would be lost in the generated code; never build with -ffast-math)
        finite = ops.fabs(y) <= self._y_limit
        yv = ops.where(finite, y, 0.0)
        g2 = dict(g)
        # identical consecutive samples: clipped, stuck or dead sensor
        g2["same"] = ops.where(ops.land(finite, yv == g["y1"]), g["same"] + 1.0, 0.0)
        bad = ops.lnot(finite)
        if cfg.stuck_samples > 0:
            bad = ops.lor(bad, g2["same"] >= cfg.stuck_samples)
        if self._slew is not None:  # a step no plausible signal makes (random bits, jumps)
            jump = ops.land(g["primed"] > 0.5, ops.fabs(yv - g["y1"]) > self._slew)
            bad = ops.lor(bad, ops.land(finite, jump))
        g2["primed"] = ops.fmax(g["primed"], ops.where(finite, 1.0, 0.0))
        # noise variance from second differences (a tone's own second difference is
        # (omega dt)^2 A, negligible at the estimator's frequencies), updated on good samples
        d2 = yv - 2.0 * g["y1"] + g["y2"]
        alpha = 1.0 / (cfg.noise_time * fs)
        g2["noise"] = ops.where(ops.land(finite, ops.lnot(bad)),
                                g["noise"] + alpha * (d2 * d2 * (1.0 / 6.0) - g["noise"]),
                                g["noise"])
        g2["y2"] = ops.where(finite, g["y1"], g["y2"])
        g2["y1"] = ops.where(finite, yv, g["y1"])
        g2["since_fault"] = ops.where(bad, 0.0, ops.fmin(g["since_fault"] + 1.0, BIG))
        return g2, yv, ops.where(bad, 0.0, 1.0)

    def update_piece(self, c: dict, yv, good, ops=NumpyOps) -> dict:
        """One chain: accumulate mu_j += v^j y, v = n / N (every chain; an inactive one is
        cleared when it starts, and unused until then). A fault stops the chain."""
        lay = self.layout
        d = dict(c)
        d["active"] = ops.where(good > 0.5, c["active"], 0.0)
        v = c["n"] * c["inv_N"]
        p = yv
        for j in range(lay.moments[-1] + 1):
            if j > 0:
                p = p * v
            if j in lay.moments:
                d[f"mu{j}"] = c[f"mu{j}"] + p
        if lay.ends:
            d["y_start"] = ops.where(c["n"] < 0.5, yv, c["y_start"])
        d["n"] = c["n"] + 1.0
        return d

    def evaluate_piece(self, c: dict, yv, good, g: dict, ops=NumpyOps):
        """(c', g', w0, f0, L0): estimate from the chain in position 0, then its restart decision
        (from the previous output). With a recent estimate windows are planned window_periods
        long; without one (start-up, or nothing usable for two planned windows) window_max long,
        so low frequencies are found and a wrong early estimate cannot trap the windows, and
        started window_initial / K apart. A fault stopped every chain, so they restart staggered
        as at start-up and no window spans the fault. w0, f0, L0: the window's weight, centre
        frequency and length; for a chirp f0 and L0 are its point for the trend (`_solve_chirp`:
        the frequency to first order in the rate, twice its lag)."""
        cfg, lay = self.cfg, self.layout
        fs, K = cfg.sample_rate, cfg.chains
        c0 = dict(c)
        w0, f0, q0, L0, point = self._evaluate(c0, yv, g["noise"], g, ops)
        n_ref = ops.fmin(ops.fmax(cfg.window_periods * fs / ops.fmax(g["f_out"], TINY),
                                  cfg.window_min * fs), cfg.window_max * fs)
        fresh = ops.land(g["f_out"] > 0.0, g["since_valid"] < 2.0 * n_ref)
        N_new = ops.floor(ops.where(fresh, n_ref, cfg.window_max * fs) + 0.5)
        gap = ops.floor(ops.where(fresh, N_new, self.N_initial) * (1.0 / K))
        limit = ops.fmin(c0["N"], N_new)
        due = ops.lor(c0["active"] < 0.5, c0["n"] >= limit)
        # one restart per gap keeps the chains staggered; a chain overdue by a gap goes anyway
        allowed = ops.lor(g["since_reset"] >= gap,
                          ops.land(c0["active"] > 0.5, c0["n"] >= limit + gap))
        restart = ops.land(ops.land(due, allowed), good > 0.5)
        for k in [f"mu{j}" for j in lay.moments] + ["n"]:
            c0[k] = ops.where(restart, 0.0, c0[k])
        c0["active"] = ops.fmax(c0["active"], restart)
        c0["N"] = ops.where(restart, N_new, c0["N"])
        c0["inv_N"] = ops.where(restart, 1.0 / N_new, c0["inv_N"])
        w0 = ops.where(restart, 0.0, w0)
        c0["w"], c0["wf"], c0["wq"] = w0, w0 * f0, w0 * q0
        g2 = dict(g)
        g2["since_reset"] = ops.where(restart, 0.0, ops.fmin(g["since_reset"] + 1.0, BIG))
        if point is not None:  # chirp: the trend's point, (frequency, twice its lag)
            f0, L0 = point
        return c0, g2, w0, f0, L0

    def output_piece(self, ws, wfs, wqs, w0, f0, L0, g: dict, ops=NumpyOps):
        """(g', outputs): the weighted mean of the usable chains (weights ws, in position order),
        held while none is usable or just after a fault."""
        lay = self.layout
        W, Wf, Wq = 0.0, 0.0, 0.0
        for a, b, c in zip(ws, wfs, wqs):
            W, Wf, Wq = W + a, Wf + b, Wq + c
        cfg = self.cfg
        inv_W = 1.0 / ops.fmax(W, TINY)
        f_new = Wf * inv_W
        g2 = dict(g)
        if lay.chirp:
            f_new, phi2 = self._trend(g, g2, w0, f0, L0, f_new, ops)
        in_band = ops.land(f_new >= cfg.f_min, f_new <= cfg.f_max)
        valid = ops.land(ops.land(W > 0.0, g["since_fault"] >= self._holdoff), in_band)
        g2["f_out"] = ops.where(valid, f_new, g["f_out"])
        g2["valid"] = ops.where(valid, 1.0, 0.0)
        g2["since_valid"] = ops.where(valid, 0.0, ops.fmin(g["since_valid"] + 1.0, BIG))
        g2["q_out"] = ops.where(valid, Wq * inv_W, 0.0)
        outs = [g2["f_out"], g2["valid"], g2["q_out"]]
        if lay.chirp:
            g2["phi2_out"] = ops.where(valid, phi2, g["phi2_out"])
            outs.append(g2["phi2_out"])
        return g2, outs

    def step(self, state: list, y, ops=NumpyOps):
        """One sample: (new_state, outputs) with outputs = [f_hat, valid, quality(, phi2)]."""
        new_state, outs, _ = self.step_with_input(state, y, ops)
        return new_state, outs

    def step_with_input(self, state: list, y, ops=NumpyOps):
        """`step`, and the input piece's (global noise variance, sample used, good) as well."""
        lay = self.layout
        chains, g = lay.split(list(state))
        g, yv, good = self.input_piece(g, y, ops)
        new = [self.update_piece(c, yv, good, ops) for c in chains]
        new[0], g, w0, f0, L0 = self.evaluate_piece(new[0], yv, good, g, ops)
        g, outs = self.output_piece([c["w"] for c in new], [c["wf"] for c in new],
                                    [c["wq"] for c in new], w0, f0, L0, g, ops)
        new = new[1:] + new[:1]  # rotate: the next chain moves to position 0
        return lay.join(new, g), outs, (g["noise"], yv, good)

    def _trend(self, g: dict, g2: dict, w0, f0, L0, f_plain, ops):
        """Chirp: weighted least-squares line f(lag) = a + b lag through the windows' points
        (`_solve_chirp`: the centre frequency, to first order in the rate, at the lag L0 / 2 from
        the window centre to now), with forgetting over rate_time. Returns (f now = a,
        phi2 = -pi b); the plain average of the chains and 0 while the line is undetermined."""
        cfg = self.cfg
        dt = 1.0 / cfg.sample_rate
        lam = 1.0 - dt / cfg.rate_time
        # a fault (this sample) forgets the trend: no line through points from before it
        keep = ops.where(g["since_fault"] >= 0.5, lam, 0.0)
        S0, S1, S2, Sf, Sfl = (g[k] for k in ("S0", "S1", "S2", "Sf", "Sfl"))
        # every past point is one sample older
        lam = keep
        S2 = lam * (S2 + 2.0 * dt * S1 + dt * dt * S0)
        S1 = lam * (S1 + dt * S0)
        Sfl = lam * (Sfl + dt * Sf)
        S0, Sf = lam * S0, lam * Sf
        lag = 0.5 * L0
        wl = w0 * lag
        S0, S1, S2 = S0 + w0, S1 + wl, S2 + wl * lag
        Sf, Sfl = Sf + w0 * f0, Sfl + wl * f0
        for k, v in zip(("S0", "S1", "S2", "Sf", "Sfl"), (S0, S1, S2, Sf, Sfl)):
            g2[k] = v
        det = S0 * S2 - S1 * S1
        # determined once the weighted spread of the lags exceeds a tenth of rate_time... capped
        spread = (SPREAD * ops.fmin(cfg.rate_time, cfg.window_max)) ** 2
        determined = det > spread * S0 * S0
        inv_det = 1.0 / ops.fmax(det, TINY)
        a = (S2 * Sf - S1 * Sfl) * inv_det
        b = (S0 * Sfl - S1 * Sf) * inv_det
        return ops.where(determined, a, f_plain), ops.where(determined, -math.pi * b, 0.0)

    @property
    def output_names(self) -> list[str]:
        return ["f_hat", "valid", "quality"] + (["phi2"] if self.layout.chirp else [])

    # ------------------------------------------------------------------ numpy reference
    def run(self, y, fs: float | None = None) -> EstimateTrace:
        """Run over a signal: y (n,) or (runs, n). Vectorised across runs and chains."""
        if fs is not None and abs(fs - self.cfg.sample_rate) > 1e-9 * fs:
            return WindowedEstimator(self.cfg, fs).run(y)
        y = np.asarray(y, float)
        one = y.ndim == 1
        Y = y[None, :] if one else y
        R, n = Y.shape
        state = [np.full(R, v) for v in self.initial_state()]
        outs = np.empty((len(self.output_names), R, n))
        with np.errstate(all="ignore"):
            for i in range(n):
                state, o = self.step(state, Y[:, i], NumpyOps)
                for k, v in enumerate(o):
                    outs[k, :, i] = v
        sel = (lambda a: a[0]) if one else (lambda a: a)
        extra = {}
        if self.layout.chirp:
            extra["phi2"] = sel(outs[3])
        return EstimateTrace(f_hat=sel(outs[0]), valid=sel(outs[1] > 0.5), quality=sel(outs[2]),
                             extra=extra)

    def run_compiled(self, y, block: int = 8192) -> EstimateTrace:
        """The same run through the CasADi step function (mapaccum over blocks): about a hundred
        times faster than `run` on one long signal; agrees with it to rounding (tests: 1e-9)."""
        y = np.asarray(y, float)
        if y.ndim != 1:
            raise ValueError("run_compiled takes one signal (n,); use run for batches")
        n = len(y)
        f = self.step_function()
        F = f.mapaccum(block)
        state = np.array(self.initial_state())
        outs = np.empty((len(self.output_names), n))
        for i0 in range(0, n, block):
            chunk = y[i0:i0 + block]
            m = len(chunk)
            res = (F if m == block else f.mapaccum(m))(state, chunk[None, :])
            xs = np.array(res[0])
            state = xs[:, -1]
            for k in range(len(self.output_names)):
                outs[k, i0:i0 + m] = np.array(res[1 + k]).ravel()
        extra = {"phi2": outs[3]} if self.layout.chirp else {}
        return EstimateTrace(f_hat=outs[0], valid=outs[1] > 0.5, quality=outs[2], extra=extra)

    # ------------------------------------------------------------------ CasADi
    def piece_functions(self, prefix: str = "pneugen_") -> dict[str, ca.Function]:
        """The four pieces of `step` as SX Functions with vector inputs/outputs in the field order
        of `layout` (chain_fields, global_fields): what code generation emits."""
        lay = self.layout
        C, G, K = len(lay.chain_fields), len(lay.global_fields), self.cfg.chains
        ch = ca.SX.sym("chain", C)
        gl = ca.SX.sym("glob", G)
        y, yv, good = ca.SX.sym("y"), ca.SX.sym("yv"), ca.SX.sym("good")
        cd = dict(zip(lay.chain_fields, [ch[i] for i in range(C)]))
        gd = dict(zip(lay.global_fields, [gl[i] for i in range(G)]))
        vec_c = lambda d: ca.vertcat(*[d[f] for f in lay.chain_fields])  # noqa: E731
        vec_g = lambda d: ca.vertcat(*[d[f] for f in lay.global_fields])  # noqa: E731
        out = {}
        g1, yv1, good1 = self.input_piece(gd, y, CasadiOps)
        out["est_input"] = ca.Function(f"{prefix}est_input", [gl, y], [vec_g(g1), yv1, good1],
                                       ["glob", "y"], ["glob_next", "yv", "good"])
        c1 = self.update_piece(cd, yv, good, CasadiOps)
        out["est_update"] = ca.Function(f"{prefix}est_update", [ch, yv, good], [vec_c(c1)],
                                        ["chain", "yv", "good"], ["chain_next"])
        c2, g2, w0, f0, L0 = self.evaluate_piece(cd, yv, good, gd, CasadiOps)
        out["est_evaluate"] = ca.Function(
            f"{prefix}est_evaluate", [ch, yv, good, gl], [vec_c(c2), vec_g(g2), w0, f0, L0],
            ["chain", "yv", "good", "glob"], ["chain_next", "glob_next", "w0", "f0", "L0"])
        ws, wfs, wqs = (ca.SX.sym(n, K) for n in ("w", "wf", "wq"))
        w0s, f0s, L0s = ca.SX.sym("w0"), ca.SX.sym("f0"), ca.SX.sym("L0")
        g3, outs = self.output_piece([ws[k] for k in range(K)], [wfs[k] for k in range(K)],
                                     [wqs[k] for k in range(K)], w0s, f0s, L0s, gd, CasadiOps)
        out["est_output"] = ca.Function(
            f"{prefix}est_output", [ws, wfs, wqs, w0s, f0s, L0s, gl], [vec_g(g3), *outs],
            ["w", "wf", "wq", "w0", "f0", "L0", "glob"], ["glob_next", *self.output_names])
        return out

    def step_function(self, name: str = "pneugen_estimator_step") -> ca.Function:
        """(state, y) -> (state, f_hat, valid, quality[, phi2]) as a CasADi SX Function."""
        x = ca.SX.sym("state", self.layout.size)
        yy = ca.SX.sym("y")
        new, outs = self.step([x[i] for i in range(self.layout.size)], yy, CasadiOps)
        return ca.Function(name, [x, yy], [ca.vertcat(*new), *outs],
                           ["state", "y"], ["state_next", *self.output_names])


def flop_count(f: ca.Function) -> dict:
    """Count the operations of an SX Function by kind (every arithmetic, comparison, logic,
    conditional and math-library call counts as one; inputs, outputs, constants and copies do
    not)."""
    skip = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER, ca.OP_ASSIGN}
    names = {getattr(ca, k): k[3:].lower() for k in dir(ca) if k.startswith("OP_")}
    counts: dict = {}
    for i in range(f.n_instructions()):
        op = f.instruction_id(i)
        if op in skip:
            continue
        counts[names.get(op, str(op))] = counts.get(names.get(op, str(op)), 0) + 1
    counts["total"] = sum(counts.values())
    return counts
