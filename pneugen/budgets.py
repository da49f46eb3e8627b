"""The project's numeric targets, kept in one place (reports print against them; tests assert the
ones that are met, and regression ceilings for the ones that are not).

Sources: the code-generation issue (step code and RAM on Cortex-M4, SIL speed, generation time)
and the firmware issue (loop instructions, image size, PIL speed).
"""

from __future__ import annotations

# code generation: the estimator + controller step on Cortex-M4 (code incl. constants; RAM
# incl. the worst stack depth of pneugen_step)
CODEGEN = {
    "harmonic": {"code_bytes": 2048, "ram_bytes": 512},
    "chirp": {"code_bytes": 8192, "ram_bytes": 2048},
}
# regression ceilings for the code-size targets that are not met (see docs/codegen.md): a change
# that grows the step beyond these fails the tests
CODEGEN_CEILING = {
    "harmonic": {"code_bytes": 6144, "ram_bytes": 1024},
    "chirp": {"code_bytes": 8192, "ram_bytes": 2048},
}
SIL_SPEEDUP_MIN = 1000.0      # C rig loop, 200 s chirp at 1 kHz, times faster than real time
GENERATE_SECONDS_MAX = 20.0   # pneugen generate from a clean checkout

# the transient law (control/transient.py) adds an observer and a predictive decision: its
# code-size ceilings (regression limits; the paper law's 2 KiB target does not apply to it)
CODEGEN_CEILING_TRANSIENT = {"code_bytes": 32768, "ram_bytes": 4096}

# firmware (STM32F405/F407, 168 MHz); instructions per loop iteration per [controller] law
FIRMWARE = {
    "flash_bytes": 32 * 1024,
    "ram_bytes": 8 * 1024,          # .data + .bss + stack
    "instructions_per_step": {"harmonic": 1500, "chirp": 6000},
    "instructions_per_step_transient": {"harmonic": 5000, "chirp": 5000},
    "cpu_clock_hz": 168e6,
}


# regression ceilings for the firmware targets the board front end in C does not meet (issue
# 13: the base-motion observer's update and covariance propagation next to the transient law's
# own filter; see docs/firmware.md): a change that grows the firmware beyond these fails the tests
FIRMWARE_CEILING = {
    "instructions_per_step_transient": {"harmonic": 7500, "chirp": 8150},
    "flash_bytes": 32 * 1024 + 512,
}  # the cross-check (a second windowed estimator on the LVDT, `[estimator] lvdt_check`) added
# ~1,400 / 1,770 instructions (harmonic / chirp) to 5,087 / 5,374, the stroke guard and the way
# back from a brake ~90 to 6,665 / 7,312, the nonlinear prediction (`[estimator]
# observer_prediction`, Eq. 1's remainder) ~300 to 6,961 / 7,612, and the estimator's file at
# -Os (which keeps the flash within FIRMWARE's 32 KiB: 33,780 -> 31,740 B) ~130 to 7,081 /
# 7,748 (`firmware.build.FILE_OPT`, docs/firmware.md), the wait for a complete window after
# moves faster than a window ~45 to 7,128 / 7,786, the cross-check's start-up hold (power-on a
# move for the check, y_hat's mean square; `control.lvdt_check`) ~100 to 7,228 / 7,884, the
# broadband fallback (`[controller] broadband_level`: two low-passes, a compare, the safe pipe
# as target) ~75 to 7,316 / 7,963, the timed move to the target (`[controller] move_timing`:
# the move's J kept a sample, a wait counter, three compares) ~105 to 7,419 / 8,061 and the
# board image 32,660 -> 33,128 B: over the firmware issue's 32 KiB (the STM32F405 has 1 MiB),
# for the chirp peaks (docs/laws.md, "The move to the target at its minimum in time")


# issue 13, item 3: the step on the Cortex-M4F (estimator, board front end and law, all it calls):
# instructions per sample (PIL in QEMU, the max over the firmware report's scenario) and its
# code incl. constants (the step image: pneugen_step and what it calls, -Os, --gc-sections;
# `codegen.cost.link_image`), for either estimator kind
STEP = {"instructions_per_sample": 3000, "code_bytes": 16 * 1024}
# regression ceilings where STEP is not met (the model file: both observers with their
# covariance propagated, `observer_gain = "propagated"`: the steady gains cost closed-loop
# targets, docs/laws.md "Observers"; docs/firmware.md: the cost per piece and per variant)
STEP_CEILING = {"instructions_per_sample": {"harmonic": 7500, "chirp": 8150},
                "code_bytes": {"harmonic": 27 * 1024, "chirp": 29 * 1024}}
# (the start-up hold of the LVDT cross-check: 26,266 -> 26,682 B harmonic, 28,230 -> 28,646 B
# chirp; the clipped innovation of its low-pass, `lvdt_check_clip`: 26,766 and 28,730 B; the
# broadband fallback, `broadband_level`: 26,978 and 28,942 B, seven more values alive in the
# law's step, +390 B of spills; the timed move to the target, `move_timing`: 27,438 and
# 29,402 B)


def step_limits(kind: str) -> dict:
    """{"instructions_per_sample", "code_bytes"}: the step's budget for an estimator kind where it
    is met, else its regression ceiling (what the tests assert)."""
    return {k: max(STEP[k], STEP_CEILING.get(k, {}).get(kind, STEP[k])) for k in STEP}


def instruction_ceiling(law: str) -> dict:
    """{estimator kind: the regression ceiling of the instructions per loop iteration}."""
    b = instruction_budget(law)
    c = FIRMWARE_CEILING.get("instructions_per_step_transient" if law == "transient" else "", {})
    return {k: max(v, c.get(k, v)) for k, v in b.items()}


def flash_limit() -> int:
    """The board image's flash budget where it is met, else its regression ceiling."""
    return int(max(FIRMWARE["flash_bytes"], FIRMWARE_CEILING.get("flash_bytes", 0)))


def instruction_budget(law: str) -> dict:
    """{estimator kind: instructions per loop iteration} for a [controller] law."""
    return FIRMWARE["instructions_per_step_transient" if law == "transient"
                    else "instructions_per_step"]


# the transient law's closed-loop targets (issue 7: estimator-driven, 10 ms valves, no damping)
LAWS = {"fig9_rms_over_A": 0.70, "fig9_peak_over_A": 3.0, "fig8_segments_mm": (3.6, 0.5, 3.6),
        "switches_per_second": 5.0, "damped_peak_loss": 0.10}


def verdict(what: str, value: float, limit: float, at_least: bool = False) -> str:
    """One report line: PASS/FAIL, what was required, the figure."""
    ok = value >= limit if at_least else value <= limit
    return f"{'PASS' if ok else 'FAIL'}  {what}: {value:.4g}"

# the board's closed-loop targets (issue 13: estimator-driven from the LVDT and the pressure,
# measured on the response, 10 ms valves, structural damping 0 and 5 %): piecewise scenarios
# against the oracle (the same law on the true frequency), chirps against C_r,opt, the Fig. 10
# switching scenarios against the better of the rig's passive pipes
BOARD = {"piecewise_rms_over_oracle": 1.05, "piecewise_moves_factor": 1.5,
         "piecewise_moves_extra": 2, "piecewise_wrong_factor": 2.0,
         "piecewise_wrong_extra_s": 0.3, "chirp_rms_over_opt": 0.85, "chirp_peak_over_opt": 1.10,
         "chirp_moves_per_s": 5.0, "passive_rms_over_best_pipe": 1.0}
# relative round-off of an rms compared with another run's: an adaptive run that never moves is
# the pipe it starts on, summed in another order (the physical fig10b: 0 moves, 2.4e-14 above
# the narrow pipe's rms, which a strict <= failed)
RMS_ROUND_OFF = 1e-9
