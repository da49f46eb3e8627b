"""The board's front end: what turns the LVDT, the spring pressure and the commanded valve state
into an excitation-frequency estimate (issue 13).

Per sample: the base-motion observer's measurement update (`control.observer`) gives y_hat; the
windowed estimator, re-armed at valve moves (`estimators.excitation.MoveAwareEstimator`), turns
it into (f_hat, valid); the law decides (it may use the same observer update: `shared`); the
observer is propagated under the configuration acting at the valves, which the front end tracks
from its own commands and the valve delay (a command acts `delay` samples after it is issued).

State: [estimator, observer, cmd, prev, since] (SX or numbers). Without the estimate
(`estimate=False`: a loop whose estimator reads another channel, or the oracle) the front end is
the observer alone, for a law that shares it: [observer, cmd, prev, since].
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..config.estimator import EstimatorConfig
from ..estimators.excitation import MoveAwareEstimator
from ..estimators.windowed import CasadiOps
from ..model.rigfile import Rig
from .observer import BaseMotionObserver
from .transient import _sel

BIG = 1e9


class BoardFront:
    """Observer + re-armed estimator + the acting configuration, for one law's configurations."""

    def __init__(self, design_rig: Rig, restrictions, safe: int, cfg: EstimatorConfig,
                 delay: int, estimate: bool = True):
        self.observer = BaseMotionObserver(design_rig, restrictions, cfg, cfg.sample_rate, safe)
        self.est = MoveAwareEstimator(cfg, safe) if estimate else None
        self.cfg = self.est.cfg if estimate else cfg
        self.safe = float(safe)
        self.delay = int(delay)
        self._ne = self.est.size if estimate else 0
        self._no = self.observer.size

    @property
    def size(self) -> int:
        return self._ne + self._no + 3

    def initial_state(self) -> list[float]:
        return ((self.est.initial_state() if self.est is not None else [])
                + self.observer.initial_state() + [self.safe, self.safe, BIG])

    def sense(self, S, lvdt, p_meas, ref):
        """(context, f_hat, valid): the observer's update on the LVDT (m) and spring gauge
        pressure (Pa) against the start-up reading ref = (x, p), and the estimate on its y_hat."""
        ctx, outs = self._sense(S, lvdt, p_meas, ref)
        return ctx, outs[0], outs[1]

    def _sense(self, S, lvdt, p_meas, ref):
        """(context, [f_hat, valid, quality(, phi2), y_hat])."""
        ne, no = self._ne, self._no
        obs = S[ne:ne + no]
        upd, y_hat, _ = self.observer.update(obs, lvdt, p_meas, ca.DM(list(ref)))
        if self.est is None:
            return (upd, []), [None, None, None, y_hat]
        # a move is a change of the configuration the observer last propagated with
        floor = _sel(obs[no - 1], list(self.observer.d.y_noise))
        es_next, outs = self.est.step([S[i] for i in range(ne)], y_hat, obs[no - 1], CasadiOps,
                                      floor)
        return (upd, es_next), [*outs, y_hat]

    def shared(self, context):
        """The observer update, for a law that shares the observer."""
        return context[0]

    def commit(self, S, context, config):
        """The next state, once the law has commanded `config` (SX)."""
        upd, es_next = context
        n = self._ne + self._no
        cmd, prev, since = S[n], S[n + 1], S[n + 2]
        moved = config != cmd
        prev_n = ca.if_else(moved, cmd, prev)
        since_n = ca.if_else(moved, 0.0, ca.fmin(since + 1.0, BIG))
        acting = ca.if_else(since_n >= self.delay, config, prev_n)
        return ca.vertcat(*es_next, self.observer.predict(upd, acting), config, prev_n, since_n)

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
