"""The valve laws behind one interface, for the rig loop (`sim.loop`) and the code generator.

A law maps, per sample, (its state, f_hat, valid, LVDT displacement, spring gauge pressure) to a
configuration index; `valves[k]` is the valve mask of configuration k and `restrictions[k]` its
C_r. "paper": the pipe with the lowest |X/Y| (`control.switching`, configurations = the pipes);
"transient": `control.transient` (the pipes, then all shut when allowed).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..estimators.windowed import CasadiOps
from ..model.rigfile import Rig
from ..config.controller import ControllerConfig
from .switching import SwitchingController
from .transient import TransientLaw


@dataclass
class LoopLaw:
    name: str
    state0: list
    valves: list  # per configuration
    restrictions: list
    safe: int
    step: object  # (state, f, valid, x_meas, p_meas[, shared]) -> (state_next, config, healthy)
    # (SX); shared: the base-motion observer's update, when it runs (`control.observer`)


def loop_law(rig: Rig, sample_rate: float, law: str | None = None,
             cfg: ControllerConfig | None = None, reference: tuple | None = None,
             design_rig: Rig | None = None) -> LoopLaw:
    """The law of `cfg` (default: the rig file's [controller]) for a loop at sample_rate, on the
    controller's rig (the start-up mass: the target's |X/Y|^2 coefficients). reference: (x,
    p_gauge) of the start-up reading; design_rig: the rig the transient law's matrices are
    generated for (the model file's, as in the firmware; default `rig`)."""
    cfg = cfg or rig.file.controller
    law = law or cfg.law
    if law == "paper":
        ctl = SwitchingController(rig, cfg, sample_rate)

        def step(cs, f, v, xm, pm, shared=None):
            new, pipe = ctl.step([cs[0], cs[1]], f, v, CasadiOps)
            return ca.vertcat(*new), pipe, 1.0

        return LoopLaw("paper", ctl.initial_state(), [1 << k for k in range(len(rig.pipes))],
                       [p.restriction for p in rig.pipes], ctl.safe, step)
    if law != "transient":
        raise ValueError(f"unknown law {law!r}")
    tl = TransientLaw(design_rig or rig, cfg, sample_rate)
    ref = reference if reference is not None else (0.0, rig.static_gauge_pressure)
    mod2 = ca.DM(SwitchingController(rig, cfg, sample_rate).coefficient_vector())

    def step_t(cs, f, v, xm, pm, shared=None):
        use = shared if cfg.shared_observer else None
        st, c, diag = tl.step(cs, f, v, xm, pm, ca.DM(list(ref)), mod2, 1.0, use)
        return st, c, diag[0]

    return LoopLaw("transient", tl.initial_state(), [c.valves for c in tl.d.configs],
                   list(tl.restrictions()), tl.paper.safe, step_t)


def valve_targets(valves: list, config, n_pipes: int):
    """Per pipe 1.0/0.0: is its valve open in the (symbolic) configuration?"""
    out = []
    for j in range(n_pipes):
        v = 0.0
        for k, mask in enumerate(valves):
            if mask & (1 << j):
                v = v + ca.if_else(config == k, 1.0, 0.0)
        out.append(v)
    return out
