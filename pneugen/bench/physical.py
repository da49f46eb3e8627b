"""Physical connection laws against the laminar one: damping vs stroke, and the fixed point.

1. Equivalent damping ratio per line (`damping_table`). The air-spring stroke is prescribed,
   z - z0 = x = a sin(omega t) (y = 0), and only the pressure lines of Eq. (1) are integrated
   (CVODES) with the line's flow law (Eq. 2, or `model.flow` for a physical pipe) between
   spring and reservoir. omega is the line's natural frequency, omega_peak of its linear
   transmissibility (Eq. 8 with the line's small-signal C_r). On the last of `cycles` cycles
   (periodic: the first ones let the mean pressures settle), with F the spring force on the
   sprung mass (gauge pressure x area) and F_1 = F_c cos + F_s sin its first harmonic:

       E_d = -oint F dx                       (energy dissipated per cycle, J)
       k_eff = -F_s / a                       (storage stiffness, in-phase part of F_1, N/m)
       E_max = k_eff a^2 / 2                  (peak elastic energy)
       zeta_eq = E_d / (4 pi E_max)           (equivalent viscous damping ratio)

   For a linear connection, complex stiffness k' + j k'', this is k'' / (2 k'), independent of a.

2. The fixed point under the nonlinear connection (`fixed_point_table`). The full model (Eq. 1,
   CVODES) driven by y = Y sin(omega_tr t), each pipe fully open, started on the linear
   periodic solution as `verify.small_signal` does; |X1/Y| is the least-squares first harmonic
   of x over the last ten cycles divided by Y. Eq. (8) gives the same |X/Y| for every C_r at
   omega_tr (the fixed point).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..model import numeric as N
from ..model.plant import equilibrium, physical_plant_expressions
from ..model.rigfile import Rig
from ..signal_io import write_columns
from ..util import save_figure
from ..verify.small_signal import periodic_state

AMPLITUDES = (0.05e-3, 0.5e-3, 1e-3, 2e-3, 5e-3, 10e-3)  # m, stroke a (damping)
BASE_AMPLITUDES = (0.3e-3, 1e-3, 3e-3)  # m, base Y (fixed point)
PER_CYCLE = 400  # output samples per cycle


@dataclass(frozen=True)
class DampingPoint:
    pipe: str
    amplitude: float  # m, stroke a
    omega: float  # rad/s
    zeta_eq: float
    k_eff: float  # N/m
    energy: float  # J, E_d per cycle
    periodic: float  # relative change of E_d between the last two cycles


@dataclass(frozen=True)
class FixedPoint:
    pipe: str
    amplitude: float  # m, base Y
    omega_tr: float  # rad/s
    gain: float  # |X1/Y|
    gain_linear: float  # Eq. (8) at omega_tr


def _opening(rig: Rig, pipe: int) -> np.ndarray:
    """w of `physical_plant_expressions`: this pipe fully open, no extra laminar C_r."""
    w = np.zeros(len(rig.pipes) + 1)
    w[pipe] = 1.0
    return w


def natural_frequency(rig: Rig, pipe: int) -> float:
    """omega_peak (rad/s) of the linear transmissibility (Eq. 8) through this line."""
    return float(N.peak(rig, rig.pipes[pipe].restriction)[0])


def _integrate(ode, state, t, t_end: float, n_out: int, x0, scale, rtol: float):
    """CVODES on a scaled state; returns (t[n_out], states[n_out, len(x0)])."""
    xs = ca.SX.sym("xs", state.numel())
    ode_s = ca.substitute(ode, state, xs * scale) / scale
    ts = np.linspace(0.0, t_end, n_out)
    opts = {"reltol": rtol, "abstol": rtol, "max_num_steps": 10**6}
    F = ca.integrator("bench_physical", "cvodes", {"x": xs, "t": t, "ode": ode_s}, 0.0, ts, opts)
    res = F(x0=np.asarray(x0, float) / scale)
    return ts, np.array(res["xf"]).T * scale


def stroke_cycle(rig: Rig, pipe: int, a: float, omega: float, cycles: int = 8,
                 rtol: float = 1e-9) -> DampingPoint:
    """zeta_eq (module doc, item 1) for stroke a at omega through one line."""
    xi, u, w, rhs, force = physical_plant_expressions(rig)
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", 2)  # (p_s, p_r)
    x, v = a * ca.sin(omega * t), a * omega * ca.cos(omega * t)
    args = ca.vertcat(xi, u, w)
    vals = ca.vertcat(x, v, p[0], p[1], 0.0, 0.0, ca.DM(_opening(rig, pipe)))
    ode = ca.substitute(rhs[2:4], args, vals)
    f_of = ca.Function("f", [t, p], [ca.substitute(force, args, vals)])
    p_eq = equilibrium(rig)[2:4]
    ts, ps = _integrate(ode, p, t, cycles * 2 * math.pi / omega, cycles * PER_CYCLE + 1, p_eq,
                        np.array([p_eq[0], p_eq[0]]), rtol)
    F = np.array(f_of(ts[None, :], ps.T)).ravel()
    xs = a * np.sin(omega * ts)

    def cycle(k):  # samples of cycle k counted from the end (k = 1: last)
        return slice(len(ts) - 1 - k * PER_CYCLE, len(ts) - (k - 1) * PER_CYCLE)

    e = [-np.trapezoid(F[cycle(k)], xs[cycle(k)]) for k in (1, 2)]
    last = cycle(1)
    ph = omega * ts[last][:-1]
    F_s = 2 * np.mean(F[last][:-1] * np.sin(ph))
    k_eff = -F_s / a
    zeta = e[0] / (2 * math.pi * k_eff * a**2)
    return DampingPoint(rig.pipes[pipe].name, a, omega, float(zeta), float(k_eff), float(e[0]),
                        float(abs(e[0] / e[1] - 1.0)))


def damping_table(rig: Rig, amplitudes=AMPLITUDES, cycles: int = 8) -> list[DampingPoint]:
    """zeta_eq for every line at each stroke amplitude (module doc, item 1)."""
    out = []
    for j in range(len(rig.pipes)):
        om = natural_frequency(rig, j)
        out.extend(stroke_cycle(rig, j, a, om, cycles) for a in amplitudes)
    return out


def fixed_point_gain(rig: Rig, pipe: int, Y: float, periods: int = 30,
                     rtol: float = 1e-9) -> FixedPoint:
    """|X1/Y| at omega_tr through one line, full model (module doc, item 2)."""
    om = math.sqrt(N.value(rig, "omega_tr_sq"))
    C_r = rig.pipes[pipe].restriction
    xi, u, w, rhs, _ = physical_plant_expressions(rig)
    t = ca.SX.sym("t")
    uy = ca.vertcat(Y * ca.sin(om * t), Y * om * ca.cos(om * t))
    ode = ca.substitute(rhs, ca.vertcat(u, w), ca.vertcat(uy, ca.DM(_opening(rig, pipe))))
    p_scale = float(equilibrium(rig)[2])
    scale = np.array([Y, Y * om, p_scale, p_scale])
    x0 = periodic_state(rig, C_r, Y, om)
    ts, xs = _integrate(ode, xi, t, periods * 2 * math.pi / om, periods * 200 + 1, x0, scale, rtol)
    sel = ts >= (periods - 10) * 2 * math.pi / om
    basis = np.column_stack([np.sin(om * ts[sel]), np.cos(om * ts[sel]), np.ones(sel.sum())])
    c = np.linalg.lstsq(basis, xs[sel, 0], rcond=None)[0]
    g_lin = float(N.transmissibility(rig, C_r, [om])[0])
    return FixedPoint(rig.pipes[pipe].name, Y, om, float(np.hypot(c[0], c[1]) / Y), g_lin)


def fixed_point_table(rig: Rig, amplitudes=BASE_AMPLITUDES, periods: int = 30) -> list[FixedPoint]:
    return [fixed_point_gain(rig, j, Y, periods)
            for j in range(len(rig.pipes)) for Y in amplitudes]


def format_damping(rows: list[DampingPoint]) -> str:
    lines = [f"{'pipe':<8} {'a mm':>6} {'f Hz':>6} {'zeta_eq':>9} {'k_eff N/m':>10} "
             f"{'E_d J':>10} {'periodic':>9}"]
    for r in rows:
        lines.append(f"{r.pipe:<8} {1e3 * r.amplitude:>6.2f} {r.omega / (2 * math.pi):>6.3f} "
                     f"{r.zeta_eq:>9.4g} {r.k_eff:>10.4g} {r.energy:>10.3e} {r.periodic:>9.1e}")
    return "\n".join(lines)


def format_fixed_point(rows: list[FixedPoint]) -> str:
    lines = [f"{'pipe':<8} {'Y mm':>6} {'f_tr Hz':>8} {'|X1/Y|':>8} {'Eq. 8':>8}"]
    for r in rows:
        lines.append(f"{r.pipe:<8} {1e3 * r.amplitude:>6.2f} {r.omega_tr / (2 * math.pi):>8.4f} "
                     f"{r.gain:>8.4f} {r.gain_linear:>8.4f}")
    return "\n".join(lines)


def write_outputs(damping: list[DampingPoint], fixed: list[FixedPoint], out: Path,
                  stem: str) -> list[Path]:
    """CSV of the tables (pipe_index: order of the [[pipe]] entries) and a PNG of zeta_eq
    against stroke amplitude, one curve per line."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    pipes = list(dict.fromkeys(r.pipe for r in damping))
    code = {p: float(i) for i, p in enumerate(pipes)}
    paths = [write_columns(out / f"{stem}_damping.csv",
                           ["pipe_index", "a_m", "omega_rad_s", "zeta_eq", "k_eff_N_m", "E_d_J"],
                           [np.array([code[r.pipe] for r in damping])]
                           + [np.array([getattr(r, k) for r in damping])
                              for k in ("amplitude", "omega", "zeta_eq", "k_eff", "energy")])]
    if fixed:
        paths.append(write_columns(out / f"{stem}_fixed_point.csv",
                                   ["pipe_index", "Y_m", "omega_tr_rad_s", "gain", "gain_eq8"],
                                   [np.array([code.get(r.pipe, -1.0) for r in fixed])]
                                   + [np.array([getattr(r, k) for r in fixed])
                                      for k in ("amplitude", "omega_tr", "gain", "gain_linear")]))
    fig, ax = plt.subplots(figsize=(6, 4))
    for p in pipes:
        rr = [r for r in damping if r.pipe == p]
        ax.loglog([1e3 * r.amplitude for r in rr], [r.zeta_eq for r in rr], "o-", label=p)
    ax.set_xlabel("stroke amplitude a (mm)")
    ax.set_ylabel("equivalent damping ratio zeta_eq")
    ax.set_title(f"{stem}: E_d / (4 pi E_max), at omega_peak per line")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    paths.append(save_figure(fig, out / f"{stem}_damping.png", bbox_inches="tight"))
    plt.close(fig)
    return paths


def _rows(rows) -> list[dict]:
    return [dataclasses.asdict(r) for r in rows]


def run(physical: Rig, laminar: Rig, out: Path, cycles: int = 8, periods: int = 30,
        amplitudes=AMPLITUDES, base_amplitudes=BASE_AMPLITUDES) -> dict:
    """Both report items: zeta_eq per line for the laminar and the physical rig files, and
    |X1/Y| at omega_tr on the physical one; CSV + PNG in `out`. Returns tables, text, paths."""
    lam = damping_table(laminar, amplitudes, cycles)
    phy = damping_table(physical, amplitudes, cycles)
    fix = fixed_point_table(physical, base_amplitudes, periods)
    paths = (write_outputs(lam, [], out, laminar.file.rig.name)
             + write_outputs(phy, fix, out, physical.file.rig.name))
    text = [f"equivalent damping ratio, {laminar.file.rig.name} (laminar)\n" + format_damping(lam),
            f"equivalent damping ratio, {physical.file.rig.name}\n" + format_damping(phy),
            f"|X1/Y| at omega_tr, {physical.file.rig.name}\n" + format_fixed_point(fix)]
    return {"damping": {laminar.file.rig.name: _rows(lam), physical.file.rig.name: _rows(phy)},
            "fixed_point": _rows(fix), "paths": [str(p) for p in paths], "text": text}
