"""The regression of the sprung mass on the static test's readings, M(p, z) (Fig. 4(b))."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import PneugenError
from .common import as_array, error_stats
from .static_test import StaticTest


@dataclass(frozen=True)
class MassMap:
    """A fitted regression M(p, z) (Fig. 4(b)).

    model 'physics': M = p (a_0 + a_1 dz + ... + a_d dz^d) / g, dz = z - z_ref: the form static
        equilibrium M g = p A_s(z) dictates, with A_s(z) a polynomial; M(0, z) = 0 exactly and
        the a_k estimate A_s's Taylor coefficients (a_0 = A_s(z_ref), a_1 = lambda).
    model 'poly': M = sum c_ij (p / p_scale)^i (dz / z_scale)^j over i + j <= d, a plain bivariate
        polynomial (what a regression "of the force as a function of P_s0 and z" would be without
        the physics).
    """

    model: str
    degree: int
    z_ref: float
    gravity: float
    p_scale: float
    z_scale: float
    terms: tuple  # (i, j): power of p and of dz
    coeffs: np.ndarray
    residuals: dict  # statistics of (fitted - measured mass) on the fitting data, kg
    n_points: int

    def predict(self, p, z) -> np.ndarray:
        p = as_array(p, "p")
        dz = as_array(z, "z") - self.z_ref
        out = np.zeros(np.broadcast_shapes(p.shape, dz.shape))
        for (i, j), c in zip(self.terms, self.coeffs):
            if self.model == "physics":
                out = out + c * p * dz**j / self.gravity
            else:
                out = out + c * (p / self.p_scale) ** i * (dz / self.z_scale) ** j
        return out

    @property
    def area_coefficients(self) -> np.ndarray | None:
        """Physics model: a_k, the fitted A_s(z) = sum a_k (z - z_ref)^k (m^(2-k))."""
        return np.array(self.coeffs) if self.model == "physics" else None

    def formula(self) -> str:
        if self.model == "physics":
            parts = [f"{c:+.6g}" + (f" dz^{j}" if j > 1 else " dz" if j == 1 else "")
                     for (_, j), c in zip(self.terms, self.coeffs)]
            return f"M = p ({' '.join(parts)}) / {self.gravity:g},  dz = z - {self.z_ref:g} m"
        parts = []
        for (i, j), c in zip(self.terms, self.coeffs):
            f = f"{c:+.6g}"
            if i:
                f += " P" + (f"^{i}" if i > 1 else "")
            if j:
                f += " Z" + (f"^{j}" if j > 1 else "")
            parts.append(f)
        return (f"M = {' '.join(parts)},  P = p / {self.p_scale:.6g} Pa, "
                f"Z = (z - {self.z_ref:g}) / {self.z_scale:g} m")

    def to_dict(self) -> dict:
        return {"model": self.model, "degree": self.degree, "z_ref": self.z_ref,
                "gravity": self.gravity, "p_scale": self.p_scale, "z_scale": self.z_scale,
                "terms": [list(t) for t in self.terms], "coeffs": [float(c) for c in self.coeffs],
                "formula": self.formula(), "residuals": self.residuals, "n_points": self.n_points}


def fit_mass_map(data: StaticTest, model: str = "physics", degree: int | None = None,
                 z_ref: float | None = None) -> MassMap:
    """Least-squares regression of the measured mass F/g on the readings (p_meas, z_meas), Fig. 4(b).

    model 'physics' (default, degree 2): M = p (a0 + a1 dz + a2 dz^2) / g. It has the form of the
    static balance, is exact for any A_s(z) polynomial of that degree, passes through M = 0 at
    p = 0 and has few parameters (3); 'poly' (default degree 2): the plain bivariate polynomial with
    (d+1)(d+2)/2 terms, for comparison. See `MassMap`.
    """
    if not isinstance(data, StaticTest):
        raise PneugenError("fit_mass_map: data must be a StaticTest (from simulate_static_test)")
    if model not in ("physics", "poly"):
        raise PneugenError(f"fit_mass_map: model = {model!r}: must be 'physics' or 'poly'")
    d = 2 if degree is None else degree
    if not isinstance(d, (int, np.integer)) or isinstance(d, bool) or not 0 <= d <= 6:
        raise PneugenError(f"fit_mass_map: degree = {degree!r}: must be an integer 0..6")
    zr = data.z0 if z_ref is None else float(z_ref)
    p = data.p_meas
    dz = data.z_meas - zr
    y = data.mass
    ok = np.isfinite(p) & np.isfinite(dz) & np.isfinite(y)
    p, dz, y = p[ok], dz[ok], y[ok]
    terms = [(1, j) for j in range(d + 1)] if model == "physics" else \
        [(i, j) for i in range(d + 1) for j in range(d + 1 - i)]
    if len(y) <= len(terms):
        raise PneugenError(f"fit_mass_map: {len(y)} usable points for {len(terms)} coefficients")
    p_scale = float(np.max(np.abs(p))) or 1.0
    z_scale = float(np.max(np.abs(dz))) or 1.0
    if model == "physics":
        X = np.column_stack([p * dz**j / data.gravity for _, j in terms])
    else:
        X = np.column_stack([(p / p_scale) ** i * (dz / z_scale) ** j for i, j in terms])
    norms = np.linalg.norm(X, axis=0)
    norms[norms == 0] = 1.0
    sol, *_ = np.linalg.lstsq(X / norms, y, rcond=None)
    coeffs = sol / norms
    m = MassMap(model=model, degree=int(d), z_ref=zr, gravity=data.gravity, p_scale=p_scale,
                z_scale=z_scale, terms=tuple(terms), coeffs=coeffs, residuals={}, n_points=len(y))
    res = error_stats(m.predict(p, dz + zr) - y, y)
    object.__setattr__(m, "residuals", res)
    return m
