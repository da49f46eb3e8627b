"""Fig. 4(b) and the mass-identification report: the static test, both regressions, the
mass-error table and the 2 bar reading of Sec. 5 / ERRATA 6, written to a folder."""

from __future__ import annotations

import csv
import dataclasses
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..errors import PneugenError
from ..model import symbols as S
from ..model.formulas import formulas
from ..model.rigfile import Rig
from ..util import atomic_write, write_json
from .accuracy import MassErrorReport, mass_error_report
from .common import as_array, error_stats, exact_float
from .regression import MassMap, fit_mass_map
from .static_reading import call_broadcast, identify, omega_of_mass_function
from .static_test import StaticTest, mass_reading_std, simulate_static_test


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure4b(rig: Rig, out_path, data: StaticTest | None = None, mass_map: MassMap | None = None,
             heights=None) -> tuple[Path, Path]:
    """Fig. 4(b): the regression M(p, z) against pressure for several heights (lines) with the
    static test's points (coloured by height). Writes the PNG and a CSV beside it (same stem):
    kind = point (test readings) or line (map), z_m, p_gauge_Pa, mass_kg, ... Returns both paths."""
    png = Path(out_path)
    if png.suffix.lower() != ".png":
        raise PneugenError(f"figure4b: {png}: the figure is written as PNG (give a .png path)")
    if data is None:
        data = simulate_static_test(rig)
    if mass_map is None:
        mass_map = fit_mass_map(data)
    if heights is None:
        span = float(np.max(np.abs(data.z - data.z0)))
        heights = data.z0 + span * np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    heights = as_array(heights, "heights").ravel()
    if heights.size == 0 or not np.all(np.isfinite(heights)):
        raise PneugenError("figure4b: heights must be a non-empty list of finite heights (m)")
    plt = _plt()
    from matplotlib import cm, colors

    zlo, zhi = float(np.min(data.z_meas)), float(np.max(data.z_meas))
    norm = colors.Normalize(vmin=min(zlo, heights.min()) * 1e3, vmax=max(zhi, heights.max()) * 1e3)
    cmap = plt.get_cmap("viridis")
    fig, ax = plt.subplots(figsize=(7, 4.8))
    ax.scatter(data.p_meas / 1e5, data.mass, c=data.z_meas * 1e3, cmap=cmap, norm=norm, s=6,
               alpha=0.6, lw=0, label="static test readings (F/g)")
    pg = np.linspace(float(np.min(data.p_meas)), float(np.max(data.p_meas)), 100)
    lines = []
    for h in heights:
        Mh = mass_map.predict(pg, np.full_like(pg, h))
        ax.plot(pg / 1e5, Mh, color=cmap(norm(h * 1e3)), lw=1.8, label=f"z = {h * 1e3:.1f} mm")
        lines.append((h, Mh))
    sm = cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label="height z [mm]")
    ax.set_xlabel("gauge pressure $p_s$ [bar]")
    ax.set_ylabel("sprung mass M = F / g [kg]")
    ax.set_title(f"Fig. 4(b): mass regression ({mass_map.model}, degree {mass_map.degree}), "
                 f"{len(set(data.charge.tolist()))} charges")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="upper left")
    atomic_write(png, lambda fh: fig.savefig(fh, dpi=120, bbox_inches="tight", format="png"))
    plt.close(fig)
    csv_path = png.with_suffix(".csv")
    pred = mass_map.predict(data.p_meas, data.z_meas)

    def write(fh):
        w = csv.writer(fh)
        w.writerow(["kind", "charge", "sweep", "z_m", "p_gauge_Pa", "mass_kg", "z_true_m",
                    "p_true_Pa", "mass_map_kg"])
        for i in range(len(data)):
            w.writerow(["point", int(data.charge[i]), int(data.sweep[i])] +
                       [f"{v:.10g}" for v in (data.z_meas[i], data.p_meas[i], data.mass[i],
                                              data.z[i], data.p[i], pred[i])])
        for h, Mh in lines:
            for pv, mv in zip(pg, Mh):
                w.writerow(["line", -1, 0] + [f"{v:.10g}" for v in (h, pv, mv, h, pv, mv)])

    atomic_write(csv_path, write, text=True)
    return png, csv_path


# ========================================================================================= report
def _with_gas_reading(rig: Rig, reading: str) -> Rig:
    r = dataclasses.replace(rig.file.rig, gas_pressure=reading)
    return dataclasses.replace(rig, file=dataclasses.replace(rig.file, rig=r))


def report(rig: Rig, out_dir, seed: int = 2011, readings: int = 200, masses=range(70, 131, 5),
           verbose: bool = True) -> dict:
    """Static test, regression (physics and plain polynomial), Fig. 4(b), the mass-error table,
    and the 2 bar reading of Sec. 5 / ERRATA 6. Writes mass_identification.md / .json and
    figure4b.png / .csv to out_dir; prints the table; returns the JSON content."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise PneugenError(f"report: {out} exists and is not a folder")
    data = simulate_static_test(rig, seed=seed)
    maps = {m: fit_mass_map(data, m) for m in ("physics", "poly")}
    held = simulate_static_test(rig, seed=seed + 1000)
    held_err = {k: error_stats(m.predict(held.p_meas, held.z_meas) - held.mass, held.mass)
                for k, m in maps.items()}
    sigma_held = float(np.sqrt(np.mean(mass_reading_std(rig, held.p, held.z) ** 2)))
    table = mass_error_report(rig, masses=masses, readings=readings, seed=seed + 1,
                              mass_map=maps["physics"])
    png, csv_path = figure4b(rig, out / "figure4b.png", data, maps["physics"])
    r = rig.file.rig
    z0 = rig.z0
    two = identify(rig, 2.0e5, z0)
    two_map = float(maps["physics"].predict(2.0e5, z0))
    w_two_map = float(call_broadcast(omega_of_mass_function(rig), np.array(2.0e5), np.array(z0),
                                np.array(two_map))[0])
    w_mixed = float(call_broadcast(omega_of_mass_function(rig), np.array(2.0e5), np.array(z0),
                              np.array(115.0))[0])
    A0 = float(rig.characteristic.area()(exact_float(z0)))
    p115 = rig.with_mass(115.0).static_gauge_pressure
    ops = rig.characteristic.operating_values()
    a = maps["physics"].area_coefficients
    f_vs_mass = {}
    for reading in ("absolute", "gauge"):
        rr = _with_gas_reading(rig, reading)
        f_vs_mass[reading] = {f"{m:g}": formulas(rr.with_mass(m)).f_tr for m in (70.0, 115.0, 130.0)}
    seconds = time.perf_counter() - t0
    result = {
        "rig": rig.source, "rig_sha256": rig.sha256, "gas_pressure": r.gas_pressure, "seed": seed,
        "static_test": {"charges_Pa": sorted(set(map(float, data.charge_pressure))),
                        "readings": len(data), "z_span_m": float(np.max(np.abs(data.z - z0))),
                        "exponent": data.exponent},
        "sensors": asdict(rig.file.sensors),
        "regression": {k: m.to_dict() for k, m in maps.items()},
        "regression_held_out": held_err, "sigma_M_expected_held_out_rms": sigma_held,
        "area_fit_vs_rig": {"a0": float(a[0]), "A_s_st": float(ops[S.A_st]),
                            "a1": float(a[1]), "lambda": float(ops[S.lam]), "a2": float(a[2])},
        "error_table": table.rows, "error_table_text": table.table(),
        "two_bar_at_z0": {"p_gauge": 2.0e5, "z": z0, "M_model": float(two.M), "valid": bool(two.valid),
                          "f_tr_model": float(two.f_tr), "omega_tr_model": float(two.omega_tr),
                          "M_map": two_map, "f_tr_map": w_two_map / (2 * math.pi),
                          "p_for_115kg": p115, "A_s_z0": A0,
                          "f_tr_115kg_with_2bar": w_mixed / (2 * math.pi)},
        "f_tr_vs_mass": f_vs_mass,
        "figure": png.name, "figure_csv": csv_path.name, "seconds": seconds,
    }
    md = _markdown(rig, result, maps, table)
    atomic_write(out / "mass_identification.md", lambda fh: fh.write(md), text=True)
    write_json(out / "mass_identification.json", result)
    if verbose:
        print(table.table())
    return result


def _markdown(rig: Rig, res: dict, maps: dict, table: MassErrorReport) -> str:
    two = res["two_bar_at_z0"]
    s = rig.file.sensors
    af = res["area_fit_vs_rig"]
    lines = [
        "# Sprung-mass identification (Sec. 3, Fig. 4(b))", "",
        f"Rig `{res['rig']}` (sha256 {res['rig_sha256'][:12]}), gas pressure: "
        f"{res['gas_pressure']} (ERRATA 4), seed {res['seed']}.", "",
        "Static equilibrium: M g = p_g A_s(z) (gauge pressure times effective area), so a pressure "
        "and a height reading give M, and with it omega_tr (Eq. 9) at that operating point.", "",
        "## Sensors (rig file `[sensors]`)", "",
        f"- pressure gauge: 0..{s.pressure_range:g} Pa, {s.pressure_bits} bits, "
        f"std {s.pressure_accuracy:g} Pa",
        f"- LVDT: +-{s.lvdt_range:g} m about z0, {s.lvdt_bits} bits, std {s.lvdt_accuracy:g} m", "",
        "## Static test and regression (Fig. 4(b))", "",
        f"{len(res['static_test']['charges_Pa'])} charges at z0 "
        f"({', '.join(f'{c / 1e5:.3f}' for c in res['static_test']['charges_Pa'])} bar: "
        f"70..130 kg at z0), height swept z0 +- {res['static_test']['z_span_m'] * 1e3:.1f} mm up "
        f"and down, gas exponent {res['static_test']['exponent']:g}, "
        f"{res['static_test']['readings']} readings.", "",
        "| model | formula | fit rms kg | fit max kg | held-out rms kg | held-out max kg |",
        "|---|---|---|---|---|---|"]
    for k, m in maps.items():
        h = res["regression_held_out"][k]
        lines.append(f"| {k} | `{m.formula()}` | {m.residuals['rms']:.3f} | "
                     f"{m.residuals['max_abs']:.3f} | {h['rms']:.3f} | {h['max_abs']:.3f} |")
    lines += [
        "", f"Expected rms mass error of one reading from the sensors over the held-out test: "
        f"{res['sigma_M_expected_held_out_rms']:.3f} kg. The physics model is used as the map: it "
        f"has the balance's form (exact for a quadratic A_s(z)), 3 parameters, and M(0, z) = 0. "
        f"Its coefficients re-identify the characteristic: a0 = {af['a0']:.6g} m^2 "
        f"(A_s_st = {af['A_s_st']:.6g}), a1 = {af['a1']:.6g} m (lambda = {af['lambda']:.6g}), "
        f"a2 = {af['a2']:.4g} (dimensionless, 0 for the linear Table 1 characteristic).", "",
        f"![Fig. 4(b)]({res['figure']}) (data: [{res['figure_csv']}]({res['figure_csv']}))", "",
        f"## Mass and f_tr error at the static equilibrium ({table.readings} readings per mass)", "",
        "model = `static_reading_function` (M = p A_s(z)/g, Eq. 9 at (p, z)); map = the physics "
        "regression, f_tr from Eq. 9 at (p, z) with the map's mass. dM in kg, df in Hz; sigma_M = "
        "std expected from the sensors.", "", "```", table.table(), "```", "",
        "## The 2 bar reading of Sec. 5 (ERRATA 6)", "",
        f"The paper says 2 bar gauge at z0 = {two['z'] * 1e3:g} mm lifts 115 kg. With Table 1's "
        f"A_s = {two['A_s_z0']:.4g} m^2 that is 2e5 Pa x {two['A_s_z0']:.4g} m^2 = "
        f"{2e5 * two['A_s_z0']:.0f} N, not 115 kg x g = {115 * rig.file.rig.gravity:.0f} N; "
        f"115 kg needs {two['p_for_115kg'] / 1e5:.4f} bar. ERRATA 6: the operating point is computed "
        f"from static equilibrium, and a file stating both numbers gets a warning.", "",
        f"Identification of a 2 bar reading at z0: M = {two['M_model']:.3f} kg (valid = "
        f"{int(two['valid'])}), f_tr = {two['f_tr_model']:.5f} Hz (omega_tr = "
        f"{two['omega_tr_model']:.4f} rad/s); the regression map gives {two['M_map']:.3f} kg, "
        f"f_tr = {two['f_tr_map']:.5f} Hz. The inconsistency matters when the two numbers are "
        f"mixed: Eq. (9) with the stiffnesses of a 2 bar reading and the paper's 115 kg gives "
        f"f_tr = {two['f_tr_115kg_with_2bar']:.4f} Hz "
        f"({100 * (two['f_tr_115kg_with_2bar'] / two['f_tr_model'] - 1):+.1f} % against the "
        f"consistent {two['f_tr_model']:.4f} Hz).", "",
        "## How much the mass matters for f_tr", "",
        "True f_tr (formulas(rig.with_mass(m))) for 70 / 115 / 130 kg:", ""]
    for reading, d in res["f_tr_vs_mass"].items():
        lines.append(f"- {reading} gas pressure: " +
                     ", ".join(f"{m} kg: {f:.5f} Hz" for m, f in d.items()))
    lines += [
        "", "With absolute pressure in the gas law the stiffnesses grow more slowly than M "
        "(K_VS ~ (p_g + p_atm)), so omega_tr falls slightly with mass; in the literal gauge "
        "reading every stiffness is proportional to p_g = M g / A_s and omega_tr does not depend "
        "on M at all at fixed z0.", "",
        f"Runtime: {res['seconds']:.2f} s.", ""]
    return "\n".join(lines)
