"""The `[controller]` table of a model file: the valve law's parameters.

Two laws (`law`): "paper" (Sec. 2.2: the pipe with the lowest |X/Y| at the estimated frequency,
`control.switching`) and "transient" (`control.transient`: the same steady-state choice, plus
valve moves that damp the free oscillation a switch leaves behind). The valve model (delay,
travel, all shut allowed) is hardware: the `[valves]` table, `pneugen.config.valves`.
"""

from __future__ import annotations

from dataclasses import dataclass

from .schema import in_range, one_of, optional_identifier, param

LAWS = ("paper", "transient")
LAW_PREDICTIONS = ("lines", "nonlinear", "linear")  # `observer_prediction`


@dataclass(frozen=True)
class ControllerConfig:
    law: str = param("", one_of(*LAWS), default="transient",
                     doc="valve law: 'paper' (Sec. 2.2) or 'transient' (control/transient.py)")
    hysteresis: float = param("", in_range(0.0, 0.5), default=0.03,
                              doc="relative frequency margin around a decision boundary")
    min_dwell: float = param("s", in_range(0, 60), default=0.5,
                             doc="paper law: shortest time between switches")
    safe_pipe: str = param("", optional_identifier, default="",
                           doc="pipe at start-up ('' = lowest resonance peak)")
    # the transient law
    target_hysteresis: float = param("", in_range(0.0, 0.5), default=0.01,
                                     doc="transient law: hysteresis of its target (the paper's "
                                         "choice); the law itself handles chatter")
    horizon: float = param("s", in_range(0.002, 1.0), default=0.05,
                           doc="transient law: prediction horizon after the valve delay")
    band: float = param("", in_range(0.0, 0.9), default=0.05,
                        doc="transient law: a move must cut the predicted free energy this much")
    free_threshold: float = param("", in_range(0.0, 1.0), default=0.01,
                                  doc="transient law: free energy below this fraction of the "
                                      "forced response's is left to the target configuration")
    significance: float = param("", in_range(0, 1e6), default=10.0,
                                doc="transient law: a move must gain this many times the free "
                                    "energy of the observer's own state uncertainty")
    away_rule: str = param("", one_of("braking", "until_small"), default="braking",
                           doc="transient law: how long a configuration other than the target "
                               "is kept: 'braking', while it is predicted to remove free energy "
                               "(J a horizon later below J when a command would act); "
                               "'until_small', until the free energy is small or another move "
                               "gains (the rule before, which at small excitation could hold "
                               "the wrong pipe for good)")
    min_gap: float = param("s", in_range(0, 10), default=0.02,
                           doc="transient law: shortest time between two valve moves")
    max_switch_rate: float = param("1/s", in_range(0.01, 1000), default=4.0,
                                   doc="transient law: long-run average valve moves per second")
    switch_burst: float = param("", in_range(2.0, 100.0), default=20.0,
                                doc="transient law: moves allowed in a burst (token bucket)")
    observer_model_noise: float = param("", in_range(1e-12, 1e6), default=1.0e-4,
                                        doc="observer: plant process noise, scaled units^2/s")
    observer_excitation_noise: float = param("", in_range(1e-12, 1e6), default=1.0e-2,
                                             doc="observer: excitation phasor drift, mm^2/s")
    observer_nis_limit: float = param("", in_range(1, 1e6), default=30.0,
                                      doc="observer: filtered normalised innovation above this "
                                          "= diverged (fall back to the paper law)")
    observer_nis_time: float = param("s", in_range(1e-3, 100), default=0.1,
                                     doc="observer: memory of the innovation filter")
    observer_recover_time: float = param("s", in_range(0, 60), default=0.2,
                                         doc="observer: healthy this long before the transient "
                                             "law takes over again")
    frequency_uncertainty: float = param("", in_range(0.0, 0.5), default=0.02,
                                         doc="transient law: relative error of the estimated "
                                             "frequency the significance test allows for (the "
                                             "forced response it shifts is no free energy)")
    estimate_step: float = param("", in_range(0.0, 1.0), default=0.01,
                                 doc="transient law: a change of the estimated frequency from "
                                     "one sample to the next larger than this (relative) is a "
                                     "step of the estimate (a new window's), after which moves "
                                     "away from the target wait `estimate_settle`")
    estimate_settle: float = param("s", in_range(0.0, 10.0), default=0.2,
                                   doc="transient law: after a step of the estimate, the time "
                                       "during which no move away from the target is made (the "
                                       "forced response Pi(omega) w jumps with the estimate, "
                                       "and the law's filter reads the jump as free energy "
                                       "until it has re-converged; 0: no wait)")
    switch_brake_time: float = param("s", in_range(0.0, 60.0), default=2.0,
                                     doc="transient law: for this long after a change of the "
                                         "target, moves away from it do not wait "
                                         "`estimate_settle` (the switch's free response is real "
                                         "and damping it is the law's purpose)")
    phasor_check: float = param("", in_range(0.0, 1.0), default=0.1,
                                doc="transient law, its own observer: the rate at which the "
                                    "filter's excitation phasor w turns is a second reading of "
                                    "the frequency, between the estimator's windows; where its "
                                    "low-pass differs from the estimate by more than this "
                                    "(relative) the estimate is contradicted and no move away "
                                    "from the target is made (a brake on a wrong frequency "
                                    "removes free energy that is not there); 0: off")
    phasor_check_time: float = param("s", in_range(1e-3, 10.0), default=0.3,
                                     doc="transient law: time constant of the low-pass of the "
                                         "phasor's turn per sample (`phasor_check`)")
    phasor_check_stroke: float = param("m", in_range(0.0, 1.0), default=0.005,
                                       doc="transient law: the phasor check applies while the "
                                           "target's forced stroke (its |X/Y| times the "
                                           "phasor's amplitude) is below this: at a larger "
                                           "stroke the linearisation's error turns the phasor "
                                           "as a frequency error would")
    broadband_level: float = param("", in_range(0.0, 1.0), default=0.6,
                                   doc="transient law: the excitation is no tone (a random road) "
                                       "while the larger of two shares is below this: the "
                                       "samples on which the law's filter (a tone model) passes "
                                       "its innovation test, and those on which the estimate is "
                                       "valid, each low-passed over `broadband_time`; the law "
                                       "then holds the safe pipe and makes no move of its own "
                                       "(its frequency rule and its brakes rest on a tone); "
                                       "0: off")
    broadband_release: float = param("", in_range(0.0, 1.0), default=0.8,
                                     doc="transient law: the excitation is a tone again once "
                                         "the larger share is above this (at least "
                                         "broadband_level: a lower value is refused)")
    broadband_time: float = param("s", in_range(0.01, 100.0), default=2.0,
                                  doc="transient law: time constant of the low-passes of the "
                                      "two shares (`broadband_level`)")
    move_timing: float = param("s", in_range(0.0, 10.0), default=1.0,
                               doc="transient law: for this long after a change of the target, "
                                   "while the estimate is within `move_timing_band` of f_tr, a "
                                   "move to the target waits while the free energy it would "
                                   "leave still falls from one sample to the next (each wait at "
                                   "most half a period of the excitation): the switch at the "
                                   "phase that leaves the least, and a brake's end where "
                                   "returning leaves the least; 0: off")
    move_timing_band: float = param("", in_range(0.0, 1.0), default=0.1,
                                    doc="transient law: the moves to the target are timed "
                                        "(`move_timing`) while the estimate is within this "
                                        "(relative) of f_tr, where both pipes transmit alike")
    stroke_guard: float = param("m", in_range(0.0, 1.0), default=0.015,
                                doc="transient law: an LVDT reading farther than this from the "
                                    "start-up reading, off the safe pipe, moves to the safe pipe "
                                    "and holds it `stroke_guard_hold` (on any estimate, valid or "
                                    "not, healthy observer or not): the energy sink when the "
                                    "estimate or the observer fails at large stroke; 0: off")
    stroke_guard_hold: float = param("s", in_range(0.0, 60.0), default=0.5,
                                     doc="transient law: how long the stroke guard holds the "
                                         "safe pipe before the law decides again")
    line_model: str = param("", one_of("describing", "small_signal"), default="describing",
                            doc="transient law: a physical (nonlinear) line's restriction in the "
                                "law's model (observer, forced responses, free energies): "
                                "'describing', the describing-function C_eq of the line law "
                                "dp = R_l Q + R_q Q|Q| at the estimated amplitude of p_s - p_r "
                                "(tabulated; with the propagated gain only); 'small_signal', "
                                "1 / R_l. Laminar pipes: Eq. (2) either way")
    describing_time: float = param("s", in_range(0.01, 10.0), default=0.03,
                                   doc="transient law: time constant of the low-pass of "
                                       "|p_s - p_r| the describing function is evaluated at "
                                       "(short, as the observer's: docs/laws.md)")
    observer_gain: str = param("", one_of("steady", "propagated"), default="propagated",
                               doc="transient law, its own observer of (xi, w): 'steady': the "
                                   "steady-state Kalman gain of the configuration acting at the "
                                   "estimated frequency (the discrete Riccati equation on a "
                                   "grid of frequencies, precomputed, interpolated); "
                                   "'propagated': the covariance is propagated every sample "
                                   "(21 more numbers of state, about 5 times the operations of "
                                   "the observer) and restarted when the observer diverges")
    observer_prediction: str = param("", one_of(*LAW_PREDICTIONS), default="lines",
                                     doc="transient law, its own observer's prediction to the "
                                         "next sample (`control.remainder`): 'lines', the "
                                         "linear step plus Eq. (1)'s remainder in a "
                                         "configuration with a physical line (its own flow "
                                         "law beyond the describing function; a laminar "
                                         "configuration: the linear step); 'nonlinear', the "
                                         "remainder in every configuration (the gas law, the "
                                         "area and volume at the deflection, Eq. (2)); "
                                         "'linear', the linear step alone (docs/laws.md)")
    shared_observer: bool = param("", default=False,
                                  doc="transient law: take the rig state from the base-motion "
                                      "observer (control/observer.py, the one the board's "
                                      "estimator reads) and the excitation phasor from a tone "
                                      "filter on its y_hat, instead of running the law's own "
                                      "Kalman filter of (xi, w) (cheaper, worse in the closed "
                                      "loop: docs/laws.md)")
    observer_tone_time: float = param("s", in_range(0.005, 2.0), default=0.1,
                                      doc="transient law, shared observer: time constant of the "
                                          "tone filter that follows the excitation phasor w in "
                                          "the observer's y_hat at the estimated frequency")
    observer_tone_tolerance: float = param("", in_range(0.0, 1.0), default=0.05,
                                           doc="transient law, shared observer: the tone "
                                               "filter's innovation is normalised by the "
                                               "observer's y error variance plus (this x the "
                                               "tone's amplitude)^2 (the linearisation's error "
                                               "grows with the stroke)")
    observer_tone_hold: float = param("s", in_range(0.0, 1.0), default=0.1,
                                      doc="transient law, shared observer: after a valve move "
                                          "acts the tone filter coasts this long (the "
                                          "observer's y_hat carries the move's transient; the "
                                          "excitation does not change because the valves "
                                          "moved)")

    def check(self) -> str | None:
        """The rules that involve several keys."""
        if self.broadband_level > 0.0 and self.broadband_release < self.broadband_level:
            return (f"need broadband_release >= broadband_level (the fallback's hysteresis): "
                    f"{self.broadband_release:g} < {self.broadband_level:g}")
        return None
