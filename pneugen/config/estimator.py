"""The `[estimator]` table of a model file: the windowed algebraic estimator's parameters."""

from __future__ import annotations

from dataclasses import dataclass

from .schema import in_range, one_of, param

KINDS = ("harmonic", "chirp")
SOURCES = ("observer", "direct")
LINE_MODELS = ("describing", "small_signal")
GAINS = ("steady", "propagated")
PREDICTIONS = ("nonlinear", "linear")
MIN_WINDOW_SAMPLES = 16  # a window shorter than this is too short for the kernels' moments


@dataclass(frozen=True)
class EstimatorConfig:
    kind: str = param("", one_of(*KINDS), default="harmonic",
                      doc="signal model: piecewise harmonic (Eq. 11) or linear chirp (Eq. 14)")
    sample_rate: float = param("Hz", in_range(50, 50000), default=1000.0,
                              doc="estimator (and loop) sample rate")
    chains: int = param("", in_range(2, 8), default=4, doc="staggered windows (chains)")
    kernel_order: int | None = param("", in_range(2, 6), default=None,
                                     doc="kernels vanish to this order at the window ends "
                                         "(3; 4 with offset_blind)")
    equations: int | None = param("", in_range(2, 8), default=None,
                                  doc="kernels per window (default 2 harmonic, 3 chirp)")
    offset_blind: bool = param("", default=False,
                               doc="the window kernels are those of the signal model plus an "
                                   "unknown constant (derive.constant_blind: Eq. 11 becomes "
                                   "y^(3) + w^2 y' = 0): an offset in the signal does not bias "
                                   "the estimate")
    window_periods: float = param("", in_range(0.3, 5.0), default=1.2,
                                  doc="planned window length in periods of the estimate")
    window_min: float = param("s", in_range(1e-3, 10), default=0.08, doc="shortest planned window")
    window_max: float = param("s", in_range(1e-3, 60), default=2.0, doc="longest planned window")
    window_initial: float | None = param("s", in_range(1e-3, 60), default=None,
                                        doc="window before any estimate: the chains start "
                                            "window_initial / chains apart (default 0.6 "
                                            "harmonic, 1.2 chirp)")
    min_periods: float = param("", in_range(0.1, 2.0), default=0.35,
                               doc="a window is used once it spans this many periods")
    min_window: float = param("s", in_range(1e-3, 10), default=0.05, doc="and is at least this long")
    consistency_max: float = param("", in_range(1e-6, 0.5), default=0.01,
                                   doc="largest normalised LS residual of a usable window")
    rate_time: float = param("s", in_range(0.01, 1000), default=10.0,
                             doc="chirp: memory of the chirp-rate average (phi2)")
    weight_exponent: float = param("", in_range(0.0, 12.0), default=3.0,
                                   doc="usable chains are averaged with weights window^this")
    snr_min: float = param("dB", in_range(0.0, 60.0), default=10.0,
                           doc="a window's signal projection must exceed its expected noise "
                               "projection by this much (noise from second differences)")
    noise_time: float = param("s", in_range(1e-3, 100), default=0.2,
                             doc="memory of the noise estimate")
    stuck_samples: int = param("", in_range(0, 1000), default=8,
                               doc="this many identical consecutive samples (clipped, stuck or "
                                   "dead sensor) count as a fault; 0 disables")
    fault_holdoff: float = param("s", in_range(0.0, 10.0), default=0.25,
                                 doc="the estimate stays invalid this long after a fault")
    f_min: float = param("Hz", in_range(0.01, 100), default=0.2,
                        doc="lowest frequency reported valid")
    f_max: float = param("Hz", in_range(0.1, 1000), default=25.0,
                        doc="highest frequency reported valid")
    sample_limit: float | None = param("m", in_range(1e-4, 10), default=None,
                                       doc="a sample with |y| above this is implausible (a "
                                           "fault), and so is a step between two samples "
                                           "larger than a tone of this amplitude at f_max can "
                                           "make (default: the [sensors] LVDT range)")

    source: str = param("", one_of(*SOURCES), default="observer",
                        doc="what the estimator reads when the loop measures the response (the "
                            "board): the base motion y reconstructed by the unknown-input "
                            "observer from the LVDT, the spring pressure and the valve state "
                            "(control/observer.py), or the LVDT itself (direct)")
    observer_base_noise: float = param("m^2/s^3", in_range(1e-9, 1e6), default=1.0e-2,
                                       doc="observer: spectral density of the white base "
                                           "acceleration y'' (y is integrated white noise, no "
                                           "frequency assumed); larger follows y faster")
    observer_model_noise: float = param("", in_range(0.0, 1e3), default=1.0e-4,
                                        doc="observer: process noise on the rig states (scaled "
                                            "mm, cm/s, kPa per s): room for model error")
    observer_move_uncertainty: float = param("", in_range(0.0, 100.0), default=0.0,
                                             doc="observer: after a valve move the reservoir "
                                                 "pressure's std grows by this times the "
                                                 "estimated p_s - p_r (the linearised "
                                                 "pressure equalisation is not trusted)")

    observer_line_model: str = param("", one_of(*LINE_MODELS), default="describing",
                                     doc="observer: a physical (nonlinear) line's restriction: "
                                         "'describing', its describing-function equivalent "
                                         "C_eq at the estimated amplitude of p_s - p_r (the line "
                                         "law dp = R_l Q + R_q Q|Q|; tabulated, with the "
                                         "propagated gain only); 'small_signal', its laminar "
                                         "limit 1 / R_l. Laminar pipes: Eq. (2) either way")
    observer_describing_time: float = param("s", in_range(0.01, 10.0), default=0.03,
                                            doc="observer: time constant of the low-pass of "
                                                "|p_s - p_r| the describing function is "
                                                "evaluated at (short: after a move the "
                                                "amplitude changes tenfold, and a slow estimate "
                                                "puts the old line's model into y_hat; 0.3 s "
                                                "cost Fig. 10(a) a wrong estimate on the "
                                                "calibrated plant)")
    observer_gain: str = param("", one_of(*GAINS), default="propagated",
                               doc="observer: 'propagated': the covariance is propagated every "
                                   "sample (28 numbers of state); 'steady': the steady-state "
                                   "Kalman gain of the configuration acting (precomputed per "
                                   "configuration, the discrete Riccati equation; 7 numbers of "
                                   "state, a quarter of the operations; worse after valve moves: "
                                   "docs/laws.md)")

    observer_prediction: str = param("", one_of(*PREDICTIONS), default="nonlinear",
                                     doc="observer: the state's prediction to the next sample: "
                                         "'nonlinear', the linear step plus Eq. (1)'s remainder "
                                         "beyond its linearisation (the gas law, the effective "
                                         "area and volume at the spring's deflection; "
                                         "exponential Euler); 'linear', the linearised model "
                                         "alone (y_hat's error then grows with the stroke: "
                                         "60 % at 13 mm on the narrow pipe at 2.9 Hz; "
                                         "docs/laws.md)")

    dc_time: float = param("s", in_range(0.0, 100.0), default=0.0,
                           doc="observer source: the estimator reads y_hat less its mean, a "
                               "low-pass of this time constant (0: y_hat itself, the default). "
                               "y_hat carries a constant (the start-up reading's quantisation "
                               "reads as a base offset), which the harmonic model (Eq. 11) has "
                               "not: at 0.1 mm of base motion it put the estimate 7 % low; but "
                               "a move's transient in y_hat then leaves a decaying constant "
                               "(after a forced safe pipe the estimate was 22 % off, against "
                               "6.5 % without; docs/estimators.md)")

    move_settle: float = param("s", in_range(0.0, 1.0), default=0.1,
                               doc="observer source: after a valve move, and after power-on, "
                                   "no window starts for this long (the move's transient in "
                                   "y_hat, the observer's start)")
    move_hold: float = param("s", in_range(0.0, 10.0), default=1.0,
                             doc="observer source: after a move the estimate of the moment of "
                                 "the move is held (valid) at most this long, until a window "
                                 "started after the move is usable; then, while moves come "
                                 "faster than a window, invalid until one is complete")

    lvdt_check: bool = param("", default=True,
                             doc="observer source: the LVDT cross-check of the transient law's "
                                 "target. At a response small against the LVDT's noise y_hat is "
                                 "no better than the noise it is reconstructed from (Fig. 10(b): "
                                 "its estimate 30 % off at p50); a second windowed estimator on "
                                 "the LVDT itself then has the last word while the acting "
                                 "configuration has settled: the target leaves its side only "
                                 "where the LVDT's estimate does not contradict it "
                                 "(control/board.py, docs/laws.md)")
    lvdt_check_level: float = param("", in_range(0.0, 1000.0), default=5.0,
                                    doc="LVDT cross-check: the response is small when its rms "
                                        "(low-passed over lvdt_check_rms_time) is below this "
                                        "many times the LVDT noise's std (the second estimator's "
                                        "own noise estimate)")
    lvdt_check_rms_time: float = param("s", in_range(1e-3, 100.0), default=1.0,
                                       doc="LVDT cross-check: time constant of the response's "
                                           "mean and mean square")
    lvdt_check_time: float = param("s", in_range(1e-3, 100.0), default=0.2,
                                   doc="LVDT cross-check: time constant of the low-pass of the "
                                       "LVDT's valid estimates")
    lvdt_check_clip: float = param("", in_range(1e-3, 10.0), default=0.1,
                                   doc="LVDT cross-check: each valid LVDT estimate moves the "
                                       "low-pass at most this fraction of its value (times "
                                       "the low-pass gain): a few dozen wild windows (10 Hz "
                                       "for 2.3 Hz at 0.05 mm) do not carry it across f_tr; a "
                                       "true change is followed at this fraction per "
                                       "lvdt_check_time (10: the plain low-pass)")
    lvdt_check_hold: float = param("s", in_range(0.0, 10.0), default=0.3,
                                   doc="LVDT cross-check: the LVDT's estimate counts this long "
                                       "after its last valid sample")
    lvdt_check_settle: float = param("", in_range(0.0, 100.0), default=3.0,
                                     doc="LVDT cross-check: the acting configuration has settled "
                                         "this many time constants of its slowest oscillatory "
                                         "mode after the last move (the linearisation's "
                                         "poles; before, the LVDT carries the move's free "
                                         "response). Power-on is a move, and until the safe "
                                         "configuration has settled a base motion small against "
                                         "y_hat's noise (lvdt_check_level times its std) holds "
                                         "the target where it is (at most "
                                         "lvdt_check_start_max)")
    lvdt_check_start_max: float = param("s", in_range(0.0, 100.0), default=5.0,
                                        doc="LVDT cross-check: the start-up hold lasts the safe "
                                            "configuration's settle (lvdt_check_settle) but at "
                                            "most this long: a barely damped safe pipe settles "
                                            "in minutes, one without a decaying mode never")
    lvdt_check_margin: float = param("", in_range(0.0, 0.5), default=0.02,
                                     doc="LVDT cross-check: the LVDT's estimate contradicts a "
                                         "target change unless it is on the new side at both "
                                         "f (1 - m) and f (1 + m)")

    def check(self) -> str | None:
        if not self.window_min <= self.initial_window <= self.window_max:
            return "need window_min <= window_initial <= window_max"
        if self.f_min >= self.f_max:
            return "need f_min < f_max"
        if self.f_max > self.sample_rate / 4:
            return (f"f_max = {self.f_max:g} Hz is above sample_rate / 4 = "
                    f"{self.sample_rate / 4:g} Hz")
        if self.window_min * self.sample_rate < MIN_WINDOW_SAMPLES:
            return (f"window_min = {self.window_min:g} s is only "
                    f"{self.window_min * self.sample_rate:.0f} samples at {self.sample_rate:g} Hz "
                    f"(need >= {MIN_WINDOW_SAMPLES})")
        if self.kind == "chirp" and self.order < 3:
            return "kind = \"chirp\": kernel_order must be >= 3 (its window kernels are third order)"
        if self.offset_blind and self.order < 3:
            return "offset_blind: kernel_order must be >= 3 (its annihilator is third order)"
        if self.n_equations < self.n_unknowns + 1:
            return (f"{self.kind}: equations must exceed the {self.n_unknowns} unknown(s) by one "
                    f"(to measure consistency)")
        return None

    @property
    def initial_window(self) -> float:
        """window_initial, or its default: 0.6 s (harmonic), 1.2 s (chirp: chains started
        0.3 s apart see the chirp's rate sooner, from more distinct window centres, and do not
        all restart within 0.45 s of each other two seconds later)."""
        if self.window_initial is not None:
            return self.window_initial
        return 0.6 if self.kind == "harmonic" else 1.2

    @property
    def order(self) -> int:
        """kernel_order, or its default: 3, and 4 with offset_blind (whose kernels are the
        derivatives of the plain ones: at 3 they do not vanish at the window ends, and at
        0.8 Hz with noise and an offset the p95 error was 107 % against 0.8 % at 4)."""
        if self.kernel_order is not None:
            return self.kernel_order
        return 4 if self.offset_blind else 3

    @property
    def n_unknowns(self) -> int:
        # every window solves for its centre frequency; a chirp's rate comes from the trend
        return 1

    @property
    def n_equations(self) -> int:
        return self.equations if self.equations is not None else (2 if self.kind == "harmonic" else 3)
