"""Air-spring characteristic curves A_s(z) and V_s(z).

The symbolic model keeps A_s and V_s as undefined functions; a characteristic supplies them as
sympy Lambdas over the height range where they are valid. Two kinds:

- `LinearCharacteristic`: value and slope at z0 (the paper's Table 1: A_s, lambda, V_s, kappa);
- `PolynomialCharacteristic`: a least-squares polynomial through measured (z, A_s, V_s) points,
  for a rig whose bellows has been characterised on the bench.

Both give the operating-point values (A_s_st, lambda, V_s_st, kappa) by differentiating the curve
at z0, so the linear model never needs to know which kind it got.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from . import symbols as S


def _f(x: float) -> sp.Float:
    """A sympy Float that converts back to exactly the same double."""
    return sp.Float(x, precision=53)


@dataclass(frozen=True)
class _Curves:
    z0: float
    z_min: float
    z_max: float

    def area(self) -> sp.Lambda:
        raise NotImplementedError

    def volume(self) -> sp.Lambda:
        raise NotImplementedError

    def operating_values(self) -> dict:
        """{A_s_st, lambda, V_s_st, kappa}: value and slope of the curves at z0."""
        raise NotImplementedError

    def sample(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Numeric A_s(z), V_s(z) on an array of heights."""
        zz = sp.Dummy("z")
        fa = sp.lambdify(zz, self.area()(zz), "numpy")
        fv = sp.lambdify(zz, self.volume()(zz), "numpy")
        return np.broadcast_to(fa(z), np.shape(z)), np.broadcast_to(fv(z), np.shape(z))


@dataclass(frozen=True)
class LinearCharacteristic(_Curves):
    """A_s(z) = A0 + lambda (z - z0), V_s(z) = V0 + kappa (z - z0)."""

    area0: float = 0.0
    area_slope: float = 0.0
    volume0: float = 0.0
    volume_slope: float = 0.0

    def area(self) -> sp.Lambda:
        zz = sp.Dummy("z")
        return sp.Lambda(zz, _f(self.area0) + _f(self.area_slope) * (zz - _f(self.z0)))

    def volume(self) -> sp.Lambda:
        zz = sp.Dummy("z")
        return sp.Lambda(zz, _f(self.volume0) + _f(self.volume_slope) * (zz - _f(self.z0)))

    def operating_values(self) -> dict:
        return {S.A_st: self.area0, S.lam: self.area_slope, S.V_st: self.volume0,
                S.kappa: self.volume_slope}

    def symbolic(self) -> tuple[sp.Lambda, sp.Lambda]:
        """(A_s(z), V_s(z)) in the symbols of `operating_values` (what a calibration varies;
        `area`/`volume` carry the numbers)."""
        zz = sp.Dummy("z")
        return (sp.Lambda(zz, S.A_st + S.lam * (zz - _f(self.z0))),
                sp.Lambda(zz, S.V_st + S.kappa * (zz - _f(self.z0))))


@dataclass(frozen=True)
class PolynomialCharacteristic(_Curves):
    """A_s(z) = sum a_k (z - z0)^k, V_s(z) = sum b_k (z - z0)^k, fitted to measured points."""

    area_coeffs: tuple = ()
    volume_coeffs: tuple = ()

    @classmethod
    def fit(cls, z0: float, heights, areas, volumes, degree: int, z_min: float, z_max: float):
        h = np.asarray(heights, float) - z0
        a = np.polynomial.polynomial.polyfit(h, np.asarray(areas, float), degree)
        b = np.polynomial.polynomial.polyfit(h, np.asarray(volumes, float), degree)
        return cls(z0=z0, z_min=z_min, z_max=z_max, area_coeffs=tuple(map(float, a)),
                   volume_coeffs=tuple(map(float, b)))

    def _poly(self, coeffs) -> sp.Lambda:
        zz = sp.Dummy("z")
        d = zz - _f(self.z0)
        return sp.Lambda(zz, sum(_f(c) * d**k for k, c in enumerate(coeffs)))

    def operating_values(self) -> dict:
        a, b = self.area_coeffs, self.volume_coeffs
        return {S.A_st: a[0], S.lam: a[1], S.V_st: b[0], S.kappa: b[1]}

    def area(self) -> sp.Lambda:
        return self._poly(self.area_coeffs)

    def volume(self) -> sp.Lambda:
        return self._poly(self.volume_coeffs)
