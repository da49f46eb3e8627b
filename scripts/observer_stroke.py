"""The board's base-motion observer by stroke (docs/laws.md, "The observer at large stroke"): the
model file's plant in open loop on one configuration, a tone in y at each amplitude (2 s
fade-in, 12 s), what the board measures (x, p_s) fed to its front end (`control.board.
BoardFront.replay`, the observer and the move-aware estimator as in the firmware); after 6 s:
the peak stroke, y_hat's rms error relative to y's rms, the estimate's median error and the
95th percentile of |error| over the valid samples, and the valid fraction.

    python scripts/observer_stroke.py [--model FILE] [--cases 0:2.9,1:2.4]
        [--amplitudes 0.3,1,2,3] [--prediction linear|nonlinear] [--ekf]

A case is configuration:frequency (configuration: the law's index, 0 = the first pipe);
amplitudes in mm. --prediction: the observer's `[estimator] observer_prediction` (default:
the model file's). The linear prediction's error at a given stroke is what the plant's
nonlinearity (the gas law and the effective area at a large spring deflection) adds, times
the configuration's |Y/X| near its resonance: y_hat = x - deflection; the nonlinear
prediction carries Eq. (1)'s remainder (`control.observer`).

--ekf adds a prototype (measured, not shipped; the nonlinear prediction does better for less): an extended Kalman filter on the same nonlinear
plant (`sim.plant`'s rhs, RK4 at four steps per sample, its Jacobian from CasADi; y as the
board observer's integrated white noise, `[estimator] observer_base_noise`; the board
observer's measurement variances), its y_hat error in the last column.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's pneugen

from pneugen.control import observer as OB  # noqa: E402
from pneugen.control.board import BoardFront  # noqa: E402
from pneugen.control.laws import loop_law  # noqa: E402
from pneugen.errors import PneugenError  # noqa: E402
from pneugen.model.rigfile import load_rig  # noqa: E402
from pneugen.sim.loop import controller_reference  # noqa: E402
from pneugen.sim.plant import plant, simulate_fixed, valve_inputs  # noqa: E402

DURATION = 12.0  # s
FADE = 2.0  # s
SETTLE = 6.0  # s: the statistics after it


def _cases(text: str, n_configs: int) -> list[tuple[int, float]]:
    out = []
    for item in text.split(","):
        k, _, f = item.partition(":")
        k, f = int(k), float(f)
        if not (0 <= k < n_configs) or not (0.2 <= f <= 25.0):
            raise ValueError(f"{item!r}: configuration in 0..{n_configs - 1}, frequency 0.2-25 Hz")
        out.append((k, f))
    return out


def _amplitudes(text: str) -> list[float]:
    a = [float(v) * 1e-3 for v in text.split(",")]
    if any(not (0.0 < v <= 0.02) for v in a):
        raise ValueError(f"{text!r}: amplitudes in (0, 20] mm")
    return a


def with_prediction(rig, prediction: str | None):
    """The rig with `[estimator] observer_prediction` set (None: as it is)."""
    if prediction is None:
        return rig
    est = dataclasses.replace(rig.file.estimator, observer_prediction=prediction)
    return dataclasses.replace(rig, file=dataclasses.replace(rig.file, estimator=est))


def ekf_step(pl, C_r: float, dt: float) -> ca.Function:
    """z = (x, v, p_s, p_r, y, ydot) one sample ahead (RK4, 4 steps) and its Jacobian."""
    z = ca.SX.sym("z", 6)

    def fc(z):
        return ca.vertcat(pl.rhs(z[:4], ca.vertcat(z[4], z[5]), C_r), z[5], 0)
    h, zz = dt / 4, z
    for _ in range(4):
        k1 = fc(zz)
        k2 = fc(zz + h / 2 * k1)
        k3 = fc(zz + h / 2 * k2)
        zz = zz + h / 6 * (k1 + 2 * k2 + 2 * k3 + fc(zz + h * k3))
    return ca.Function("ekf_step", [z], [zz, ca.jacobian(zz, z)])


def ekf_y_hat(rig, restrictions, k: int, x: np.ndarray, p_abs: np.ndarray) -> np.ndarray:
    """The prototype EKF's y_hat (module doc) from x and the absolute p_s."""
    cfg, pl = rig.estimator, plant(rig, 1.0 / rig.estimator.sample_rate)
    dt = 1.0 / cfg.sample_rate
    F = ekf_step(pl, restrictions[k], dt)
    Rm = OB.design(rig, restrictions, cfg).Rm
    R = np.diag([Rm[0] * 1e-6, Rm[1] * 1e6])  # mm^2, kPa^2 -> SI
    Q = np.zeros((6, 6))
    Q[:4, :4] = np.diag([1e-12, 1e-10, 1.0, 1.0]) * dt  # a little model noise on the rig's states
    Q[4:, 4:] = cfg.observer_base_noise * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    H = np.zeros((2, 6))
    H[0, 0] = H[1, 2] = 1.0
    z = np.concatenate([np.asarray(pl.x0, float), [0.0, 0.0]])
    P = np.diag([1e-6, 1e-4, 1e6, 1e6, 1e-6, 1e-4])
    out = np.empty(len(x))
    for i in range(len(x)):
        K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
        z = z + K @ (np.array([x[i], p_abs[i]]) - H @ z)
        P = (np.eye(6) - K @ H) @ P
        out[i] = z[4]
        zn, J = F(z)
        z, J = np.array(zn).ravel(), np.array(J)
        P = J @ P @ J.T + Q
    return out


def one(rig, law, k: int, f: float, A: float, ekf: bool = False) -> dict:
    """The statistics of one tone (module doc)."""
    cfg = rig.estimator
    dt = 1.0 / cfg.sample_rate
    t = np.arange(int(DURATION / dt)) * dt
    y = A * np.clip(t / FADE, 0.0, 1.0) * np.sin(2 * np.pi * f * t)
    pipe = k if k < len(rig.pipes) else -1  # configuration k < the pipes: pipe k alone
    W = valve_inputs(rig, np.full(len(t), law.restrictions[k]), np.full(len(t), pipe))
    X = simulate_fixed(plant(rig, dt), y, np.gradient(y, dt), W)
    x, p_g = X[:, 0], X[:, 2] - rig.file.rig.atmospheric_pressure
    o = BoardFront(rig, law.restrictions, k, cfg, 0).replay(x, p_g, controller_reference(rig),
                                                           np.full(len(t), k))
    s = t > SETTLE
    f_hat, valid = o[0][s], o[1][s] > 0.5
    err = f_hat[valid] / f - 1.0

    def rel(y_hat):
        return float(np.sqrt(np.mean((y_hat[s] - y[s]) ** 2) / np.mean(y[s] ** 2)))
    e = rel(ekf_y_hat(rig, law.restrictions, k, x, X[:, 2])) if ekf else float("nan")
    return {"stroke_mm": float(np.abs(x[s]).max() * 1e3), "y_hat_error": rel(o[-1]),
            "ekf_y_hat_error": e,
            "f_median_error": float(np.median(err)) if err.size else float("nan"),
            "f_p95_abs_error": float(np.percentile(np.abs(err), 95)) if err.size else float("nan"),
            "valid": float(valid.mean())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", help="model file (default: models/nieto2011.toml)")
    ap.add_argument("--cases", default="0:2.9,0:2.0,1:2.4,1:3.5")
    ap.add_argument("--amplitudes", default="0.3,1,2,3")
    ap.add_argument("--prediction", choices=("linear", "nonlinear"),
                    help="the observer's prediction (default: the model file's)")
    ap.add_argument("--ekf", action="store_true", help="add the prototype EKF's y_hat error")
    a = ap.parse_args()
    try:
        rig = with_prediction(load_rig(a.model), a.prediction)
        law = loop_law(rig, rig.estimator.sample_rate, reference=controller_reference(rig))
        cases, amps = _cases(a.cases, len(law.restrictions)), _amplitudes(a.amplitudes)
        if a.ekf and rig.physical:
            print("observer_stroke.py: error: --ekf: the prototype EKF takes a laminar rig (its "
                  "plant's C_r); this model file has a physical line", file=sys.stderr)
            return 2
    except PneugenError as e:  # one line, exit 2
        print(f"observer_stroke.py: error: {e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"observer_stroke.py: error: --cases/--amplitudes: {e}", file=sys.stderr)
        return 2
    print("configuration  f (Hz)  A (mm)  stroke (mm)  y_hat error  f_hat median  p95 |err|  valid"
          + "  EKF y_hat error" * a.ekf)
    for k, f in cases:
        for A in amps:
            r = one(rig, law, k, f, A, a.ekf)
            print(f"{k:13d}  {f:6.2f}  {A * 1e3:6.2f}  {r['stroke_mm']:11.1f}  "
                  f"{100 * r['y_hat_error']:9.1f} %  {100 * r['f_median_error']:+10.2f} %  "
                  f"{100 * r['f_p95_abs_error']:7.2f} %  {r['valid']:5.2f}"
                  + (f"  {100 * r['ekf_y_hat_error']:13.1f} %" if a.ekf else ""), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
