"""The board's front end: what turns the LVDT, the spring pressure and the commanded valve state
into an excitation-frequency estimate (issue 13).

Per sample: the base-motion observer's measurement update (`control.observer`) gives y_hat; the
windowed estimator, re-armed at valve moves (`estimators.excitation.MoveAwareEstimator`), turns
it into (f_hat, valid); the law decides (it may use the same observer update: `shared`); the
observer is propagated under the configuration acting at the valves, which the front end tracks
from the configurations at the valves and the valve delay (a command acts `delay` samples after
it is issued): the law's commands, or what the firmware drove instead (`commit`'s `applied`: the
safe valves during a fault and its recovery).

State: [estimator, observer, cmd, prev, since] (SX or numbers), then with `[estimator]
lvdt_check` the LVDT cross-check's [LVDT estimator, check] (`control.lvdt_check`: a second
windowed estimator on the LVDT itself, which may hold the transient law's target back at a small
response). Without the estimate (`estimate=False`: a loop whose estimator reads another channel,
or the oracle) the front end is the observer alone, for a law that shares it: [observer, cmd,
prev, since].
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..config.estimator import EstimatorConfig
from ..estimators.excitation import EXTRA, MoveAwareEstimator
from ..estimators.windowed import CasadiOps, WindowedEstimator
from ..model.rigfile import Rig
from .lvdt_check import STATE as CHECK_STATE
from .lvdt_check import LvdtCheck, settle_samples
from .observer import BaseMotionObserver, ObserverUpdate
from .select import _sel, applied_config

BIG = 1e9


class BoardFront:
    """Observer + re-armed estimator + the acting configuration, for one law's configurations."""

    def __init__(self, design_rig: Rig, restrictions, safe: int, cfg: EstimatorConfig,
                 delay: int, valves=None, estimate: bool = True):
        """valves: the valve mask of each configuration (`laws.LoopLaw.valves`), which `commit`
        reads an applied mask against (None: `commit` takes no applied mask); estimate: False
        for the observer alone (no estimator)."""
        self.observer = BaseMotionObserver(design_rig, restrictions, cfg, cfg.sample_rate, safe)
        self.valves = None if valves is None else [int(v) for v in valves]
        self.est = MoveAwareEstimator(cfg, safe) if estimate else None
        self.cfg = self.est.cfg if estimate else cfg
        self.safe = float(safe)
        self.delay = int(delay)
        self._ne = self.est.size if estimate else 0
        self._no = self.observer.size
        self.xest = self.check = None
        if estimate and cfg.lvdt_check:
            self.xest = WindowedEstimator(self.cfg)
            self.check = LvdtCheck(self.cfg, settle_samples(design_rig, restrictions, self.cfg),
                                   safe, self.observer.d.y_noise, self.est.settle)
        self._nx = 0 if self.xest is None else self.xest.layout.size + len(CHECK_STATE)

    @property
    def size(self) -> int:
        return self._ne + self._no + 3 + self._nx

    def initial_state(self) -> list[float]:
        xc = [] if self.xest is None else self.xest.initial_state() + LvdtCheck.initial_state()
        return ((self.est.initial_state() if self.est is not None else [])
                + self.observer.initial_state() + [self.safe, self.safe, BIG] + xc)

    def sense(self, S, lvdt, p_meas, ref):
        """(context, f_hat, valid): the observer's update on the LVDT (m) and spring gauge
        pressure (Pa) against the start-up reading ref = (x, p), and the estimate on its y_hat."""
        ctx, outs = self._sense(S, lvdt, p_meas, ref)
        return ctx, outs[0], outs[1]

    def _sense(self, S, lvdt, p_meas, ref):
        """(context, [f_hat, valid, quality(, phi2), y_hat]); the context: (observer update,
        estimator's next state, the LVDT cross-check's (next state, f_lvdt, ok) or None)."""
        ne, no = self._ne, self._no
        upd, y_hat, last, floor = self._observe(S[ne:ne + no], lvdt, p_meas, ca.DM(list(ref)))
        if self.est is None:
            return (upd, [], None), [None, None, None, y_hat]
        es_next, outs = self.est.step([S[i] for i in range(ne)], y_hat, last, CasadiOps, floor)
        return (upd, es_next, self._check(S, lvdt, y_hat)), [*outs, y_hat]

    def _check(self, S, lvdt, y_hat):
        """The LVDT cross-check of one sample: (its next state, f_lvdt, ok), or None."""
        if self.xest is None:
            return None
        n, nw = self._ne + self._no, self.xest.layout.size
        xs = [S[n + 3 + i] for i in range(nw)]
        xs_next, xo, (noise, yv, good) = self.xest.step_with_input(xs, lvdt, CasadiOps)
        C = [S[n + 3 + nw + i] for i in range(len(CHECK_STATE))]
        c_next, f_l, ok = self.check.step(C, xo[0], xo[1], noise, yv, good, S[n], S[n + 2],
                                          y_hat, CasadiOps)
        return [*xs_next, *c_next], f_l, ok

    @staticmethod
    def lvdt_check(context):
        """(f_lvdt, ok) of the LVDT cross-check for the law (`TransientLaw.step`), or None."""
        chk = context[2]
        return None if chk is None else (chk[1], chk[2])

    def _observe(self, obs, lvdt, p_meas, ref):
        """(update, y_hat, configuration, noise floor): the observer's measurement update; a
        move, for the estimator, is a change of the configuration the observer last propagated
        with, and its noise floor is that configuration's."""
        upd, y_hat, _ = self.observer.update(obs, lvdt, p_meas, ref)
        last = obs[self._no - 1]
        return upd, y_hat, last, _sel(last, list(self.observer.d.y_noise))

    def shared(self, context):
        """The observer update, for a law that shares the observer."""
        return context[0]

    def commit(self, S, context, config, applied=-1.0):
        """The next state, once the law has commanded `config` (SX) and the valves were driven
        with the mask `applied` (default -1: the command; a mask that is no configuration of
        `valves` leaves the command)."""
        upd, es_next, chk = context
        n = self._ne + self._no
        track, acting = self._track([S[n], S[n + 1], S[n + 2]], config, self.delay,
                                    self._applied(applied))
        return ca.vertcat(*es_next, self.observer.predict(upd, acting), *track,
                          *([] if chk is None else chk[0]))

    def _applied(self, mask):
        """The configuration index of an applied valve mask, -1 for none."""
        if self.valves is None:
            if isinstance(mask, (int, float)) and mask == -1.0:
                return -1.0
            raise ValueError("BoardFront built without the configurations' valves: no applied mask")
        return applied_config(mask, self.valves)

    @staticmethod
    def _track(T, config, delay, applied=-1.0):
        """([cmd, prev, since] next, the configuration acting over the next sample): a command
        acts `delay` samples after it is issued. applied: the configuration at the valves when
        it is not the command (>= 0), which then replaces it."""
        cmd, prev, since = T
        at = ca.if_else(applied >= 0.0, applied, config)
        moved = at != cmd
        prev_n = ca.if_else(moved, cmd, prev)
        since_n = ca.if_else(moved, 0.0, ca.fmin(since + 1.0, BIG))
        return [at, prev_n, since_n], ca.if_else(since_n >= delay, at, prev_n)

    def replay_function(self, ref) -> ca.Function:
        """One sample of a recording: (state, lvdt (m), p_s gauge (Pa), configuration acting
        from this sample on) -> (state_next, [f_hat, valid, quality(, phi2), y_hat])."""
        S = ca.SX.sym("front", self.size)
        xm, pm, c = ca.SX.sym("x_meas"), ca.SX.sym("p_meas"), ca.SX.sym("config")
        ctx, outs = self._sense(S, xm, pm, ref)
        return ca.Function("pneugen_board_replay", [S, xm, pm, c],
                           [self.commit(S, ctx, c), ca.vertcat(*outs)])

    def replay(self, x_meas, p_meas, ref, config) -> np.ndarray:
        """The front end over a recording (numpy; config per sample: the configuration acting
        from that sample on, e.g. the recorded open valves; build with delay = 0): the outputs
        of `replay_function`, one row per output, one column per sample."""
        n = len(x_meas)
        f = self.replay_function(ref).mapaccum(n)
        _, outs = f(self.initial_state(), np.asarray(x_meas, float)[None, :],
                    np.asarray(p_meas, float)[None, :], np.asarray(config, float)[None, :])
        return np.array(outs)

    # ------------------------------------------------------------------ code generation
    # The C API (firmware/api/pneugen.c) composes, per sample: front_input (the observer's
    # update, `MoveAwareEstimator.pre`, the windowed input piece), the windowed estimator's
    # chain updates and evaluation (its own pieces), front_output (the windowed output piece,
    # `MoveAwareEstimator.post`), the chains' re-arming while settling, the law, front_commit
    # (the tracking of the acting configuration and the observer's prediction): the order of
    # `_sense` and `commit`. The observer's update passes between them (and to a law that
    # shares it) as one vector, `pack_update`. front_commit takes the valve mask driven at the
    # sample (`applied`, -1: the command); the C API runs it again from the same inputs when
    # the firmware reports another mask (pneugen_valves_applied).

    def update_layout(self) -> list[tuple]:
        """The shape of each part of the observer's update (`observer.ObserverUpdate`), as
        `pack_update` stores it: ("s",) a scalar, ("sym", n) a symmetric n x n matrix (its upper
        triangle, row by row), ("m", r, c) any other matrix (column by column); ("const",) a
        part that is no SX (with the steady gain the covariance: None, its design constants):
        not stored, restored by `unpack_update`."""
        if getattr(self, "_layout", None) is None:
            X = ca.SX.sym("obs", self._no)
            upd, _, _ = self.observer.update(X, ca.SX.sym("x"), ca.SX.sym("p"), ca.SX.sym("r", 2))
            self._consts = list(upd)
            self._layout = [("const",) if u is None or isinstance(u, tuple) else _shape(ca.SX(u))
                            for u in upd]
        return self._layout

    @property
    def update_size(self) -> int:
        return sum(_shape_size(s) for s in self.update_layout())

    def pack_update(self, upd) -> ca.SX:
        """The observer's update (`BaseMotionObserver.update`) as one column."""
        out = []
        for u, sh in zip(upd, self.update_layout()):
            if sh[0] == "const":
                continue
            M = ca.SX(u)
            if sh[0] == "s":
                out.append(M)
            elif sh[0] == "sym":
                out += [M[i, j] for i in range(sh[1]) for j in range(i, sh[1])]
            else:
                out += [M[i, j] for j in range(sh[2]) for i in range(sh[1])]
        return ca.vertcat(*out)

    def unpack_update(self, v) -> tuple:
        """The observer's update from its column (`pack_update`)."""
        parts, k = [], 0
        for n, sh in enumerate(self.update_layout()):
            if sh[0] == "const":
                parts.append(self._consts[n])
                continue
            if sh[0] == "s":
                parts.append(v[k])
                k += 1
                continue
            r, c = (sh[1], sh[1]) if sh[0] == "sym" else sh[1:]
            M = ca.SX(r, c)
            for i, j in (_tri(r) if sh[0] == "sym" else [(i, j) for j in range(c)
                                                         for i in range(r)]):
                M[i, j] = v[k]
                if sh[0] == "sym":
                    M[j, i] = v[k]
                k += 1
            parts.append(M)
        return ObserverUpdate(*parts)

    def piece_functions(self, prefix: str = "pneugen_") -> dict[str, ca.Function]:
        """front_input, front_output and front_commit as SX Functions (vectors in the field
        order of the windowed estimator's layout, then EXTRA): what code generation emits next
        to the windowed estimator's pieces."""
        west = self.est.est
        lay = west.layout
        G, E, K = len(lay.global_fields), len(EXTRA), lay.K
        obs, ref = ca.SX.sym("obs", self._no), ca.SX.sym("ref", 2)
        xm, pm = ca.SX.sym("x_meas"), ca.SX.sym("p_meas")
        gl, ex = ca.SX.sym("glob", G), ca.SX.sym("extra", E)
        gd = dict(zip(lay.global_fields, [gl[i] for i in range(G)]))
        exl = [ex[i] for i in range(E)]

        def vec_g(d):
            return ca.vertcat(*[d[f] for f in lay.global_fields])

        upd, y_hat, last, floor = self._observe(obs, xm, pm, ref)
        g1, ex1, settling, y_in = self.est.pre(gd, exl, last, y_hat, CasadiOps, floor)
        g2, yv, good = west.input_piece(g1, y_in, CasadiOps)
        out = {"front_input": ca.Function(
            f"{prefix}front_input", [obs, xm, pm, ref, gl, ex],
            ca.cse([self.pack_update(upd), vec_g(g2), ca.vertcat(*ex1), yv, good, settling,
                    y_hat]),
            ["obs", "x_meas", "p_meas", "ref", "glob", "extra"],
            ["update", "glob_next", "extra_next", "yv", "good", "settling", "y_hat"])}
        ws, wfs, wqs = (ca.SX.sym(n, K) for n in ("w", "wf", "wq"))
        w0, f0, L0 = ca.SX.sym("w0"), ca.SX.sym("f0"), ca.SX.sym("L0")
        g3, outs = west.output_piece([ws[k] for k in range(K)], [wfs[k] for k in range(K)],
                                     [wqs[k] for k in range(K)], w0, f0, L0, gd, CasadiOps)
        g4, ex4, outs = self.est.post(g3, exl, outs, CasadiOps)
        out["front_output"] = ca.Function(
            f"{prefix}front_output", [ws, wfs, wqs, w0, f0, L0, gl, ex],
            ca.cse([vec_g(g4), ca.vertcat(*ex4), *outs]),
            ["w", "wf", "wq", "w0", "f0", "L0", "glob", "extra"],
            ["glob_next", "extra_next", *west.output_names])
        u, T = ca.SX.sym("update", self.update_size), ca.SX.sym("track", 3)
        c, delay, a = ca.SX.sym("config"), ca.SX.sym("delay"), ca.SX.sym("applied")
        track, acting = self._track([T[0], T[1], T[2]], c, delay, self._applied(a))
        out["front_commit"] = ca.Function(
            f"{prefix}front_commit", [u, T, c, delay, a],
            ca.cse([self.observer.predict(self.unpack_update(u), acting), ca.vertcat(*track)]),
            ["update", "track", "config", "delay", "applied"], ["obs_next", "track_next"])
        if self.check is not None:
            out["front_check"] = self._check_function(prefix)
        return out

    def _check_function(self, prefix: str) -> ca.Function:
        """front_check: the LVDT cross-check's step after the LVDT estimator's (its own input
        and output pieces, `est_input` / `est_output` on a second state in the C API)."""
        C, T = ca.SX.sym("check", len(CHECK_STATE)), ca.SX.sym("track", 3)
        names = ("f_x", "valid_x", "noise_x", "yv", "good", "y_hat")
        fx, vx, nx, yv, good, y = (ca.SX.sym(n) for n in names)
        c_next, f_l, ok = self.check.step([C[i] for i in range(C.numel())], fx, vx, nx, yv, good,
                                          T[0], T[2], y, CasadiOps)
        return ca.Function(f"{prefix}front_check", [C, fx, vx, nx, yv, good, T, y],
                           [ca.vertcat(*c_next), f_l, ok],
                           ["check", *names[:5], "track", "y_hat"],
                           ["check_next", "f_lvdt", "lvdt_ok"])

    def initial_parts(self) -> dict[str, list[float]]:
        """The initial state's parts the C API owns besides the windowed estimator's: EXTRA
        (the re-arming), the observer's state, the tracking [cmd, prev, since]."""
        s = self.initial_state()
        n, m = self.est.est.layout.size, self._ne + self._no
        parts = {"extra": s[n:self._ne], "obs": s[self._ne:m], "track": s[m:m + 3]}
        if self.check is not None:
            parts["check"] = LvdtCheck.initial_state()
        return parts


def _shape(M: ca.SX) -> tuple:
    if M.is_scalar():
        return ("s",)
    r, c = M.shape
    if r == c and all(ca.is_equal(M[i, j], M[j, i], 1) for i in range(r) for j in range(i)):
        return ("sym", r)
    return ("m", r, c)


def _shape_size(sh: tuple) -> int:
    if sh[0] == "const":
        return 0
    return 1 if sh[0] == "s" else (sh[1] * (sh[1] + 1) // 2 if sh[0] == "sym" else sh[1] * sh[2])


def _tri(n: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(n) for j in range(i, n)]
