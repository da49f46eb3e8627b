"""The mass and f_tr error of a static reading at the equilibrium of 70-130 kg: the model
function (`static_reading_function`) against the regression map (`fit_mass_map`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import PneugenError
from ..model.formulas import formulas
from ..model.rigfile import Rig
from .common import error_stats, is_finite
from .regression import MassMap, fit_mass_map
from .static_reading import Plausibility, call_broadcast, identify, omega_of_mass_function
from .static_test import mass_reading_std, sensor_readings, simulate_static_test


@dataclass
class MassErrorReport:
    rows: list  # dicts, one per (mass, method)
    readings: int
    seed: int | None
    mass_map: dict
    plausibility: dict

    def table(self) -> str:
        head = (f"{'M kg':>6} {'method':>6} {'valid':>6} {'dM mean':>8} {'dM std':>7} {'dM max':>7}"
                f" {'std %':>6} {'max %':>6} {'sigma_M':>8} {'f_tr Hz':>8} {'df mean':>9}"
                f" {'df std':>8} {'df max':>8} {'df max %':>8}")
        out = [head, "-" * len(head)]
        for r in self.rows:
            out.append(f"{r['mass']:>6.1f} {r['method']:>6} {r['valid']:>6d} "
                       f"{r['mass_err_mean']:>+8.3f} {r['mass_err_std']:>7.3f} "
                       f"{r['mass_err_max']:>7.3f} {r['mass_err_std_pct']:>6.3f} "
                       f"{r['mass_err_max_pct']:>6.3f} {r['sigma_M_expected']:>8.3f} "
                       f"{r['f_tr_true']:>8.5f} {r['f_err_mean']:>+9.2e} {r['f_err_std']:>8.2e} "
                       f"{r['f_err_max']:>8.2e} {r['f_err_max_pct']:>8.4f}")
        return "\n".join(out)


def mass_error_report(rig: Rig, masses=range(70, 131, 5), readings: int = 200,
                      seed: int | None = 7, mass_map: MassMap | None = None,
                      plausibility: Plausibility | None = None) -> MassErrorReport:
    """Noisy static readings at the equilibrium of each true mass (inflated to p_g = m g / A_s(z0)
    at z0), identified with the model function and with the regression map (fitted to
    `simulate_static_test(rig, seed=seed + 1)` unless given). Errors: mass in kg and %, f_tr in Hz
    and % against formulas(rig.with_mass(m)).f_tr. sigma_M is the std expected from the sensors
    (`mass_reading_std`). The map's f_tr is Eq. (9) at the read (p, z) with the map's mass."""
    try:
        ms = [float(m) for m in masses]
    except (TypeError, ValueError):
        raise PneugenError(f"mass_error_report: masses = {masses!r}: not a list of numbers") from None
    if not ms:
        raise PneugenError("mass_error_report: the mass list is empty")
    if not all(is_finite(m) and m > 0 for m in ms):
        raise PneugenError(f"mass_error_report: masses = {ms}: each must be finite and > 0 kg")
    if not isinstance(readings, (int, np.integer)) or isinstance(readings, bool) or readings < 2:
        raise PneugenError(f"mass_error_report: readings = {readings!r}: must be an integer >= 2")
    plaus = plausibility or Plausibility()
    if mass_map is None:
        mass_map = fit_mass_map(simulate_static_test(rig, seed=None if seed is None else seed + 1))
    rng = np.random.default_rng(seed)
    f_map = omega_of_mass_function(rig)
    rows = []
    for m in ms:
        rm = rig.with_mass(m)
        f_true = formulas(rm).f_tr
        p0 = rm.static_gauge_pressure
        pm, zm = sensor_readings(rig, np.full(readings, p0), np.full(readings, rig.z0), rng)
        ident = identify(rig, pm, zm, plaus)
        sig = float(mass_reading_std(rig, p0, rig.z0))
        M_map = mass_map.predict(pm, zm)
        w_map = call_broadcast(f_map, pm, zm, M_map)[0]
        for method, Mh, fh, ok in (("model", ident.M, ident.f_tr, ident.valid),
                                   ("map", M_map, w_map / (2 * math.pi), np.isfinite(M_map))):
            sm = error_stats(Mh[ok] - m, np.full(int(ok.sum()), m)) if ok.any() else None
            sf = error_stats(fh[ok] - f_true, np.full(int(ok.sum()), f_true)) if ok.any() else None
            if sm is None:
                raise PneugenError(f"mass_error_report: no valid reading for {m:g} kg "
                                   f"({method}); check the plausibility limits")
            rows.append({"mass": m, "method": method, "valid": int(ok.sum()), "readings": readings,
                         "p_gauge": p0, "mass_err_mean": sm["mean"], "mass_err_std": sm["std"],
                         "mass_err_max": sm["max_abs"], "mass_err_mean_pct": sm["mean_pct"],
                         "mass_err_std_pct": sm["std_pct"], "mass_err_max_pct": sm["max_abs_pct"],
                         "sigma_M_expected": sig, "f_tr_true": f_true, "f_err_mean": sf["mean"],
                         "f_err_std": sf["std"], "f_err_max": sf["max_abs"],
                         "f_err_mean_pct": sf["mean_pct"], "f_err_std_pct": sf["std_pct"],
                         "f_err_max_pct": sf["max_abs_pct"]})
    return MassErrorReport(rows=rows, readings=int(readings), seed=seed, mass_map=mass_map.to_dict(),
                           plausibility=asdict(plaus))
