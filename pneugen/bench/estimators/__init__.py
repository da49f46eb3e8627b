"""Monte Carlo benchmark of the frequency estimators (ours, the paper's, four baselines).

`run(out_dir)` runs every case at fs = 1 kHz with a random phase per run (uniform in [0, 2 pi))
and seeded normal noise, all methods on the same noisy data, and writes

    out_dir/estimators.md     the report (tables, definitions, targets, figure links)
    out_dir/estimators.json   every number (NaN is written as null)
    out_dir/*.png             the figures (fig5, fig6, fig8b, fig9b, tradeoff, noise_sweep)

Cases (see the report for the definitions):
 1. Fig. 5 case (2 Hz, 1 mm, noise 5e-9 m^2, 3 s): settling, steady bias/std/RMSE over the last
    1.5 s, the Cramer-Rao bound of each method's data span, operations per sample;
 2. long run: ours on the Fig. 5 case for 600 s (a few runs in one batch);
 3. Fig. 8 piecewise: re-settling and wrong-side time (w.r.t. the rig's f_tr) after each step;
 4. Fig. 9 chirp (0.5 -> 10 Hz in 200 s): converged time, instantaneous-frequency errors;
 5. noise sweep on the Fig. 5 case (SNR 0..40 dB): where each method breaks down;
 6. trade-off curves of the baselines (their `tradeoff_grid`) and of ours (window_periods), and
    the tuning of each baseline used in the other tables (`select_tuning`);
 7. the paper's single-window chirp annihilator against the Cramer-Rao bound;
 8. figures reproducing the paper's Figs. 5, 6, 8(b), 9(b);
 9. targets, each computed as {"value", "limit", "pass"}.

The helpers (`settle_summary`, `select_tuning`, `settle_at_rmse`, `breakdown`, `crb_span`) are
small pure functions so that they can be unit tested.

Modules: `helpers` (constants, the tested helpers), `methods` (the compared methods, signal sets,
per-case metrics), `cases` (the Monte Carlo cases), `targets`, `tables` (formatting),
`markdown` (the report), `figures`, `runner` (`run`).
"""

from .cases import _chirp_windows
from .helpers import (ANF_KEYS, ARITHMETIC_OPS, BASELINE_KEYS, BASELINE_LABELS, BLOCK_KEYS,
                      BREAK_NEVER, BREAK_RMSE, FIG5, FIG9_A, FIG9_F0, FIG9_F1, FIG9_T, FS, TOL,
                      TUNING_FACTOR, breakdown, crb_span, ours_ops, select_tuning, settle_at_rmse,
                      settle_summary, target)
from .methods import Method, fig9_signal
from .runner import run
from .tables import _label

__all__ = ["ANF_KEYS", "ARITHMETIC_OPS", "BASELINE_KEYS", "BASELINE_LABELS", "BLOCK_KEYS",
           "BREAK_NEVER", "BREAK_RMSE", "FIG5", "FIG9_A", "FIG9_F0", "FIG9_F1", "FIG9_T", "FS",
           "Method", "TOL", "TUNING_FACTOR", "_chirp_windows", "_label", "breakdown",
           "crb_span", "fig9_signal", "ours_ops", "run", "select_tuning", "settle_at_rmse",
           "settle_summary", "target"]
