"""The benchmark's figures: the paper's Figs. 5, 6, 8(b), 9(b), the trade-off curves and the
noise sweep (matplotlib, Agg)."""

from __future__ import annotations

import numpy as np

from ... import signals
from ...estimators import growing
from .helpers import BASELINE_LABELS, BREAK_NEVER, BREAK_RMSE, FIG5, FS, TOL, TUNING_FACTOR
from .methods import _ours
from .tables import _label
from ...util import save_figure


def _figures(out_dir, res, traces, rng, var) -> list[str]:
    """Draw every figure into out_dir (in this order: the figures share `rng`); their names."""
    import matplotlib.pyplot as plt

    files = []

    def save(fig, name):
        fig.tight_layout()
        save_figure(fig, out_dir / name)
        plt.close(fig)
        files.append(name)

    save(_figure_fig5(plt, traces, rng, var), "fig5.png")
    save(_figure_fig6(plt, rng, var), "fig6.png")
    f_tr = res["config"]["f_tr"]
    save(_figure_fig8b(plt, traces["fig8"], res["fig8"]["ours"]["steps"], f_tr), "fig8b.png")
    save(_figure_fig9b(plt, traces["fig9"], f_tr), "fig9b.png")
    save(_figure_tradeoff(plt, res), "tradeoff.png")
    save(_figure_noise_sweep(plt, res), "noise_sweep.png")
    return files


def _figure_fig5(plt, traces, rng, var):
    """Fig. 5: (a) one noisy 2 Hz run, (b) ours and the paper's estimate with our 5-95 % band."""
    s = signals.fig5(FS, FIG5["duration"]).with_noise(var, rng)
    fo, vo = (a[0] for a in _ours("harmonic").runner(s.y[None]))
    fo = np.where(vo, fo, np.nan)
    trp = growing.run_harmonic(s.y, FS)
    fp = np.where(trp.valid, trp.f_hat, np.nan)
    fig, ax = plt.subplots(2, 1, figsize=(8, 6.5))
    sel = s.t <= 1.0
    ax[0].plot(s.t[sel], 1e3 * s.y[sel], lw=0.6, color="0.3")
    ax[0].set(xlabel="t (s)", ylabel="y (mm)",
              title="(a) Fig. 5 signal: 1 mm, 2 Hz, noise 0.005 mm$^2$")
    band, t5 = traces["fig5"]["band"], traces["fig5"]["t"]
    ax[1].fill_between(t5, band[0], band[1], color="C0", alpha=0.2, lw=0,
                       label="ours, 5-95 % over runs")
    ax[1].plot(s.t, fp, color="C3", lw=1, label="paper (growing, Eqs. 12-13)")
    ax[1].plot(s.t, fo, color="C0", label="ours (windowed)")
    ax[1].axhline(2.0, color="k", ls="--", lw=1, label="true")
    ax[1].axhspan(2 * (1 - TOL), 2 * (1 + TOL), color="0.85", zorder=0, label="$\\pm$2 %")
    ax[1].set(xlabel="t (s)", ylabel="f (Hz)", ylim=(1.0, 3.0), xlim=(0, FIG5["duration"]),
              title="(b) frequency estimate (phase 0 as in the paper; invalid samples not drawn)")
    ax[1].legend(loc="upper right", fontsize=8)
    return fig


def _figure_fig6(plt, rng, var):
    """Fig. 6: the paper's growing chirp estimator on the Fig. 6 chirp."""
    s = signals.fig6(FS, 5.0).with_noise(var, rng)
    tr = growing.run_chirp(s.y, FS)
    m = s.meta
    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5))
    ax = ax.ravel()
    ax[0].plot(s.t, 1e3 * s.y, lw=0.6, color="0.3")
    ax[0].set(xlabel="t (s)", ylabel="y (mm)", title="(a) Fig. 6 chirp, noise 0.005 mm$^2$")
    for a, est, true, lab, lim in ((ax[1], tr.extra["phi1"], m["phi1"], "$\\varphi_1$ (rad/s)",
                                    (-0.5, 1.5)),
                                   (ax[2], tr.extra["phi2"], m["phi2"], "$\\varphi_2$ (rad/s$^2$)",
                                    (-0.25, 0.75))):
        a.plot(s.t, np.where(tr.valid, est, np.nan), color="C3", label="paper (growing)")
        a.axhline(true, color="k", ls="--", lw=1, label="true")
        a.set(xlabel="t (s)", ylabel=lab, ylim=lim)
        a.legend(fontsize=8)
    ax[1].set_title("(b) $\\varphi_1$")
    ax[2].set_title("(c) $\\varphi_2$")
    ax[3].plot(s.t, np.where(tr.valid, tr.f_hat, np.nan), color="C3", label="paper (growing)")
    ax[3].plot(s.t, s.f_true, "k--", lw=1, label="true")
    ax[3].set(xlabel="t (s)", ylabel="f (Hz)", ylim=(0, 0.5),
              title=f"(d) instantaneous frequency ({s.f_true[0]:.2f}-{s.f_true[-1]:.2f} Hz "
                    f"in {s.t[-1] + 1 / FS:g} s)")
    ax[3].legend(fontsize=8)
    return fig


def _figure_fig8b(plt, d, steps, f_tr):
    """Fig. 8(b): the piecewise signal's estimate (run-0 traces d), whole record and around each
    step."""
    fig, ax = plt.subplots(2, 1, figsize=(9, 6.5))
    ax[0].plot(d["t"], d["paper"], color="C3", lw=1, label="paper (growing)")
    ax[0].plot(d["t"], d["ours_held"], color="C0", lw=0.8, alpha=0.45,
               label="ours, held while invalid")
    ax[0].plot(d["t"], d["ours"], color="C0", label="ours (valid)")
    ax[0].plot(d["t"], d["f_true"], "k--", lw=1, label="true")
    ax[0].axhline(f_tr, color="C2", ls=":", label=f"f_tr = {f_tr:.3g} Hz")
    ax[0].set(xlabel="t (s)", ylabel="f (Hz)", ylim=(0, 6),
              title="Fig. 8(b): frequency estimate, piecewise harmonic input (one run)")
    ax[0].legend(fontsize=8, loc="upper right", ncol=2)
    for i, st in enumerate(steps):
        ts = st["t_step"]
        sel = (d["t"] >= ts - 0.5) & (d["t"] <= ts + 1.5)
        tt = d["t"][sel] - ts + (0 if i == 0 else 2.2)
        ax[1].plot(tt, d["ours_held"][sel], color="C0", lw=0.8, alpha=0.45,
                   label="ours, held while invalid" if i == 0 else None)
        ax[1].plot(tt, d["ours"][sel], color="C0", label="ours (valid)" if i == 0 else None)
        ax[1].plot(tt, d["paper"][sel], color="C3", lw=1,
                   label="paper (growing)" if i == 0 else None)
        ax[1].plot(tt, d["f_true"][sel], "k--", lw=1)
        ax[1].axvline(0 if i == 0 else 2.2, color="0.6", lw=0.8)
    ax[1].axhline(f_tr, color="C2", ls=":")
    ax[1].set(ylim=(0, 6), ylabel="f (Hz)",
              xlabel="time from step (s): step 1 (2 -> 4.5 Hz) left, step 2 (4.5 -> 2 Hz) "
                     "right (offset 2.2 s)")
    ax[1].legend(fontsize=8)
    return fig


def _figure_fig9b(plt, d, f_tr):
    """Fig. 9(b): the chirp's estimate (run-0 traces d), first 20 s, whole record, relative error
    of ours."""
    fig, ax = plt.subplots(3, 1, figsize=(9, 9))
    sel = d["t"] <= 20.0
    for a, s_ in ((ax[0], sel), (ax[1], slice(None))):
        a.plot(d["t"][s_], d["paper-chirp"][s_], color="C3", lw=0.6, alpha=0.6,
               label="paper (growing chirp)")
        a.plot(d["t"][s_], d["ours"][s_], color="C1", lw=1, label="ours (harmonic)")
        a.plot(d["t"][s_], d["ours-chirp"][s_], color="C0", lw=1.5, label="ours (chirp)")
        a.plot(d["t"][s_], d["f_true"][s_], "k--", lw=1, label="true")
        a.axhline(f_tr, color="C2", ls=":", label="f_tr")
        a.set(xlabel="t (s)", ylabel="f (Hz)")
    ax[0].set(ylim=(0, 2.5), title="Fig. 9(b): chirp 0.5 -> 10 Hz in 200 s, first 20 s "
                                   "(one run; invalid samples not drawn)")
    ax[0].legend(fontsize=8, ncol=3)
    ax[1].set(ylim=(0, 12), title=f"whole record ({d['t'][-1] + 1 / FS:g} s)")
    for k, col in (("ours-chirp", "C0"), ("ours", "C1")):
        ax[2].plot(d["t"], 100 * (d[k] / d["f_true"] - 1), color=col, lw=0.7, label=_label(k))
    ax[2].axhspan(-100 * TOL, 100 * TOL, color="0.85", zorder=0, label="$\\pm$2 %")
    ax[2].set(xlabel="t (s)", ylabel="relative error (%)", ylim=(-5, 5),
              title="relative error of ours")
    ax[2].legend(fontsize=8)
    return fig


def _figure_tradeoff(plt, res):
    """Median settling against steady RMSE of every tuning (circled: the selected ones)."""
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    fig, ax = plt.subplots(figsize=(8, 5.5))
    for i, (k, b) in enumerate(res["tradeoff"]["baselines"].items()):
        g = b["grid"]
        ax.plot([p["settle"] for p in g], [p["rmse"] for p in g], "o-", color=f"C{i + 1}",
                label=BASELINE_LABELS[k])
        p = g[b["selected"]]
        ax.plot(p["settle"], p["rmse"], "o", ms=13, mfc="none", color=f"C{i + 1}")
    o = res["tradeoff"]["ours"]
    ax.plot([p["settle"] for p in o], [p["rmse"] for p in o], "s-", color="C0", ms=7,
            label="ours (window_periods)")
    for p in o:
        ax.annotate(f"{p['window_periods']:g}", (p["settle"], p["rmse"]), fontsize=7,
                    xytext=(4, 4), textcoords="offset points")
    ax.axvline(TUNING_FACTOR * res["tradeoff"]["ours_settle"], color="0.6", ls=":",
               label=f"{TUNING_FACTOR:g}x our settling")
    ax.set(xscale="log", yscale="log", xlabel="median settling time to $\\pm$2 % (s)",
           ylabel="steady RMSE (Hz)",
           title="Trade-off, Fig. 5 case (circled: tuning used in the tables)")
    ax.xaxis.set_major_locator(FixedLocator([0.1, 0.15, 0.2, 0.3, 0.5, 0.7, 1, 1.5, 2, 3, 5, 7]))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _figure_noise_sweep(plt, res):
    """Relative RMSE, median settling and share never settled against the SNR."""
    fig, ax = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for i, (k, r) in enumerate(res["sweep"].items()):
        sn = [x["snr"] for x in r["rows"]]
        kw = dict(color=f"C{i}", marker="o", ms=4, label=_label(k))
        ax[0].plot(sn, [100 * x["rel_rmse"] for x in r["rows"]], **kw)
        if k == "ours":
            ax[0].plot(sn, [100 * x["typical_rel_rmse"] for x in r["rows"]], color=f"C{i}",
                       ls="--", lw=1, label="ours, median run")
        ax[1].plot(sn, [x["settle"] for x in r["rows"]], **kw)
        ax[2].plot(sn, [100 * x["never"] for x in r["rows"]], **kw)
    ax[0].axhline(100 * BREAK_RMSE, color="k", ls=":", lw=1, label="breakdown")
    ax[2].axhline(100 * BREAK_NEVER, color="k", ls=":", lw=1)
    ax[0].axvline(20, color="0.6", lw=0.8)
    ax[0].set(yscale="log", ylabel="steady rel. RMSE (%)",
              title="Noise sweep, Fig. 5 case (paper's noise = 20 dB)")
    ax[1].set(yscale="log", ylabel="median settling (s)")
    ax[2].set(ylabel="never settled (%)", xlabel="SNR (dB)")
    ax[0].legend(fontsize=7, ncol=2)
    for a in ax:
        a.grid(True, alpha=0.3)
    return fig
