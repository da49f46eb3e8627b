"""Transmissibility figures: Fig. 2 (both pipes, C_r,opt, the fixed point) and Fig. 4(a) (masses).

Each figure is written with its curves as CSV beside it (same stem, .csv).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..model import numeric as N
from ..model.characteristic import LinearCharacteristic
from ..model.formulas import formulas
from ..model.rigfile import Rig
from ..signal_io import write_columns
from ..util import atomic_write


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def frequency_grid(f_min: float = 0.3, f_max: float = 30.0, n: int = 2000) -> np.ndarray:
    return np.geomspace(f_min, f_max, n)


def curves(rig: Rig, f_hz: np.ndarray) -> dict[str, np.ndarray]:
    """|X/Y| for every pipe of the rig and for C_r,opt ('optimal')."""
    w = 2 * math.pi * f_hz
    out = {p.name: N.transmissibility(rig, p.restriction, w) for p in rig.pipes}
    out["optimal"] = N.transmissibility(rig, N.value(rig, "Cr_opt"), w)
    return out


def figure2(rig: Rig, out: Path, f_min: float = 0.3, f_max: float = 30.0) -> tuple[Path, Path]:
    """Fig. 2: |X/Y| of each pipe and of C_r,opt, with the fixed point A. Returns (png, csv)."""
    plt = _plt()
    f = frequency_grid(f_min, f_max)
    cs = curves(rig, f)
    fm = formulas(rig)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    styles = {"optimal": dict(color="k", lw=1.2, ls="--")}
    for name, T in cs.items():
        C_r = fm.Cr_opt if name == "optimal" else rig.pipe(name).restriction
        label = f"{name}: $C_r$ = {C_r:.3g} m$^5$/(N s)"
        ax.loglog(f, T, label=label, **styles.get(name, {}))
    ax.plot([fm.f_tr], [fm.T_tr], "o", mfc="none", mec="r", ms=9,
            label=f"A: $f_{{tr}}$ = {fm.f_tr:.3f} Hz, |X/Y| = {fm.T_tr:.3f}")
    ax.axvline(fm.f_tr, color="r", lw=0.6, ls=":")
    ax.set_xlabel("excitation frequency [Hz]")
    ax.set_ylabel("transmissibility |X/Y|")
    ax.set_title(f"Suspension transmissibility ({rig.file.rig.name or Path(rig.source).stem}, "
                 f"{rig.M:g} kg, {fm.gas_pressure} gas pressure)")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    png = Path(out)
    atomic_write(png, lambda fh: fig.savefig(fh, dpi=120, bbox_inches="tight", format="png"))
    plt.close(fig)
    csv_path = png.with_suffix(".csv")
    write_columns(csv_path, ["f_Hz", *[f"T_{k}" for k in cs]], [f, *cs.values()])
    return png, csv_path


def figure4a(rig: Rig, masses: list[float], out: Path, f_min: float = 0.3,
             f_max: float = 30.0) -> tuple[Path, Path]:
    """Fig. 4(a): |X/Y| of the narrowest and widest pipe for several sprung masses, with each
    mass's fixed point: omega_tr moves with M, |X/Y|_tr does not (Eqs. 9-10)."""
    plt = _plt()
    f = frequency_grid(f_min, f_max)
    narrow = min(rig.pipes, key=lambda p: p.restriction)
    wide = max(rig.pipes, key=lambda p: p.restriction)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    header, cols = ["f_Hz"], [f]
    for i, m in enumerate(masses):
        r = rig.with_mass(m)
        fm = formulas(r)
        color = f"C{i}"
        for p, ls in ((narrow, "-"), (wide, "--")):
            T = N.transmissibility(r, p.restriction, 2 * math.pi * f)
            ax.loglog(f, T, color=color, ls=ls, lw=1, label=f"{m:g} kg, {p.name}")
            header.append(f"T_{m:g}kg_{p.name}")
            cols.append(T)
        ax.plot([fm.f_tr], [fm.T_tr], "o", mfc="none", mec=color, ms=8)
    ax.set_xlabel("excitation frequency [Hz]")
    ax.set_ylabel("transmissibility |X/Y|")
    ax.set_title("Influence of the sprung mass (circles: fixed point A of each mass)")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7, ncol=2)
    png = Path(out)
    atomic_write(png, lambda fh: fig.savefig(fh, dpi=120, bbox_inches="tight", format="png"))
    plt.close(fig)
    csv_path = png.with_suffix(".csv")
    write_columns(csv_path, header, cols)
    return png, csv_path


# Fig. 3's two parameter sets (caption of Fig. 3): thick = Table 1, thin = the alternative
FIG3_SETS = {
    "thick (Table 1)": dict(V_r=24e-3, V_s=0.55e-3, A_s=4.5e-3, lam=-9e-2, kappa=9e-3),
    "thin": dict(V_r=2e-3, V_s=1.4e-3, A_s=1.05e-2, lam=0.1, kappa=0.01),
}


def fig3_rig(rig: Rig, V_r, V_s, A_s, lam, kappa) -> Rig:
    """The rig with Fig. 3's air spring and reservoir (same mass, height, pipes)."""
    ch = rig.characteristic
    a = dataclasses.replace(rig.file.air_spring, effective_area=A_s, effective_area_slope=lam,
                            volume=V_s, volume_slope=kappa, measured=None)
    f = dataclasses.replace(rig.file, air_spring=a,
                            reservoir=dataclasses.replace(rig.file.reservoir, volume=V_r))
    return dataclasses.replace(rig, file=f, characteristic=LinearCharacteristic(
        z0=ch.z0, z_min=ch.z_min, z_max=ch.z_max, area0=A_s, area_slope=lam, volume0=V_s,
        volume_slope=kappa))


def figure3(rig: Rig, out: Path, f_min: float = 0.3, f_max: float = 30.0) -> tuple[Path, Path, list]:
    """Fig. 3: (a) |F/Z| stiffness and (b) |X/Y| of both pipes for the two parameter sets.

    Returns (png, csv, notes): a set whose spring is statically unstable (K <= 0) is drawn with
    the sign of lambda flipped and noted (the caption's lambda = +0.1 m makes K < 0 at 115 kg).
    """
    plt = _plt()
    f = frequency_grid(f_min, f_max)
    w = 2 * math.pi * f
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    header, cols, notes = ["f_Hz"], [f], []
    narrow = min(rig.pipes, key=lambda p: p.restriction)
    wide = max(rig.pipes, key=lambda p: p.restriction)
    for (label, pars), lw in zip(FIG3_SETS.items(), (2.2, 0.9)):
        r = fig3_rig(rig, **pars)
        K = N.value(r, "groups.K")
        if K <= 0:
            notes.append(f"Fig. 3 {label} set: K = K_AS + K_VSR = {K:.0f} N/m <= 0 with lambda = "
                         f"{pars['lam']:+g} m at {rig.M:g} kg (statically unstable); drawn with "
                         f"lambda = {-pars['lam']:+g} m")
            r = fig3_rig(rig, **{**pars, "lam": -pars["lam"]})
            label += " (lambda sign flipped)"
        for p, ls in ((narrow, "-"), (wide, "--")):
            k = np.abs(N.frequency_response(r, "stiffness", p.restriction, w))
            T = N.transmissibility(r, p.restriction, w)
            a1.loglog(f, k, ls=ls, lw=lw, label=f"{label}, {p.name}")
            a2.loglog(f, T, ls=ls, lw=lw, label=f"{label}, {p.name}")
            header += [f"stiffness_{label.split()[0]}_{p.name}", f"T_{label.split()[0]}_{p.name}"]
            cols += [k, T]
    a1.set_ylabel("|F/Z| [N/m]")
    a2.set_ylabel("|X/Y|")
    for ax, t in ((a1, "(a) stiffness"), (a2, "(b) transmissibility")):
        ax.set_xlabel("frequency [Hz]")
        ax.set_title(t)
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=7)
    png = Path(out)
    atomic_write(png, lambda fh: fig.savefig(fh, dpi=110, bbox_inches="tight", format="png"))
    plt.close(fig)
    csv_path = png.with_suffix(".csv")
    write_columns(csv_path, header, cols)
    return png, csv_path, notes
