"""Junction laws and multi-asperity totals as functions of the separation d.

A junction of overlap z > 0 has area δA = C₁ z^α, load δW = C₂ z^β and maximum static
friction δF = C₃ z^γ.  Hertz: α = 1, β = 3/2, C₁ = πR, C₂ = (4/3) E* R^½.  The friction of one
junction is a shear strength times a power of its area, δF = τ (δA)^{γ/α}, so C₃ = τ C₁^{γ/α}:
γ = α (commensurate, δF ∝ δA) or γ = α/2 (incommensurate, δF ∝ δA^{1/2}).

:class:`Surface` is the summit-height distribution (Gaussian from σ₁, σ₂ of the two surfaces,
or an exponential tail with rate λ); :func:`totals` gives A_r, W, F and μ = F/W on an array of
separations, :func:`separation_for_load` inverts W(d); :func:`totals_lognormal_radii` integrates
over a joint (height, log-radius) Gaussian density by Gauss–Hermite quadrature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import gw

__all__ = ["JunctionLaw", "hertz_law", "single_junction", "Surface", "totals", "separation_for_load",
           "totals_lognormal_radii", "JUNCTIONS"]

JUNCTIONS = ("commensurate", "incommensurate")


@dataclass(frozen=True)
class JunctionLaw:
    """δA = C1 z^alpha, δW = C2 z^beta, δF = C3 z^gamma."""

    C1: float
    alpha: float
    C2: float
    beta: float
    C3: float
    gamma: float

    @property
    def coeffs(self):
        """(C1, C2, C3): the prefactors of δA, δW, δF, in the units of the overlap z."""
        return (self.C1, self.C2, self.C3)

    @property
    def exponents(self):
        """(alpha, beta, gamma): the exponents of δA, δW, δF in the overlap z."""
        return (self.alpha, self.beta, self.gamma)


def hertz_law(R: float = 1.0, E_star: float = 1.0, shear_strength: float = 0.1,
              junction: str = "commensurate", gamma: float | None = None,
              alpha: float = 1.0, beta: float = 1.5) -> JunctionLaw:
    """Hertz junction: C₁ = πR, C₂ = (4/3)E*R^½, C₃ = τ C₁^{γ/α}; γ from ``junction`` unless given."""
    if gamma is None:
        if junction not in JUNCTIONS:
            raise ValueError(f"junction must be one of {JUNCTIONS}, got {junction!r}")
        gamma = alpha if junction == "commensurate" else alpha / 2.0
    C1 = math.pi * R
    C2 = 4.0 / 3.0 * E_star * math.sqrt(R)
    return JunctionLaw(C1, alpha, C2, beta, shear_strength * C1 ** (gamma / alpha), gamma)


def single_junction(z, law: JunctionLaw):
    """(δA, δW, δF) of one junction at overlap z (zero for z ≤ 0)."""
    z = np.clip(np.asarray(z, dtype=float), 0.0, None)
    return law.C1 * z ** law.alpha, law.C2 * z ** law.beta, law.C3 * z ** law.gamma


@dataclass(frozen=True)
class Surface:
    """Summit heights: ``kind = "gaussian"`` (σ = √(σ₁²+σ₂²)) or ``"exponential"`` (rate ``lam``).

    ``N`` is the number of summits per unit nominal area.
    """

    kind: str = "gaussian"
    sigma1: float = 1.0
    sigma2: float = 0.0
    lam: float = 1.0
    N: float = 1.0

    @property
    def sigma(self) -> float:
        """Combined summit-height standard deviation σ = √(σ₁² + σ₂²) of the two surfaces."""
        return gw.combined_sigma(self.sigma1, self.sigma2)


def _tot(d, surface: Surface, coeffs, exponents):
    if surface.kind == "gaussian":
        return gw.gaussian_totals(d, surface.sigma, surface.N, coeffs, exponents)
    if surface.kind == "exponential":
        return gw.exponential_totals(d, surface.lam, surface.N, coeffs, exponents)
    raise ValueError(f"unknown surface kind {surface.kind!r}")


def totals(d, surface: Surface, law: JunctionLaw) -> dict:
    """A_r, W, F and mu = F/W at separations ``d`` (arrays of the shape of d)."""
    A, W, F = _tot(d, surface, law.coeffs, law.exponents)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = F / W
    return {"d": np.asarray(d, dtype=float), "A": A, "W": W, "F": F, "mu": mu}


def separation_for_load(W, surface: Surface, law: JunctionLaw, tol: float = 1e-12, max_iter: int = 100):
    """Invert W(d) (strictly decreasing where W > 0) for W > 0: safeguarded Newton on ln W, vectorised.

    dW/dd = −β N C₂ ∫ z^{β−1} P dz is the total with exponent β − 1; a step leaving the current
    bracket is replaced by bisection, so convergence is guaranteed.
    """
    W = np.asarray(W, dtype=float)
    if np.any(~(W > 0)):
        raise ValueError("separation_for_load needs W > 0")
    scale = surface.sigma if surface.kind == "gaussian" else 1.0 / surface.lam
    lnW = np.log(W)

    def lnw(d):
        (w,) = _tot(d, surface, (law.C2,), (law.beta,))
        with np.errstate(divide="ignore"):
            return np.log(w)

    def lnw_and_slope(d):
        w, dw = _tot(d, surface, (law.C2, -law.beta * law.C2), (law.beta, law.beta - 1.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log(w), dw / w

    lo = np.full_like(lnW, -scale)
    hi = np.full_like(lnW, scale)
    for _ in range(200):  # bracket: W(lo) >= W >= W(hi)
        bad = lnw(lo) < lnW
        if not bad.any():
            break
        lo = np.where(bad, 2 * lo, lo)
    for _ in range(200):
        bad = lnw(hi) > lnW
        if not bad.any():
            break
        hi = np.where(bad, 2 * hi, hi)
    x = 0.5 * (lo + hi)
    for _ in range(max_iter):
        f, g = lnw_and_slope(x)
        r = f - lnW
        lo = np.where(r > 0, x, lo)
        hi = np.where(r > 0, hi, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = x - r / g
        ok = np.isfinite(xn) & (xn >= lo) & (xn <= hi)
        xn = np.where(ok, xn, 0.5 * (lo + hi))
        done = np.all((np.abs(xn - x) <= tol * scale) | (np.abs(r) <= 1e-14 * np.maximum(1.0, np.abs(lnW)))
                      | (hi - lo <= tol * scale))
        x = xn
        if done:
            break
    return x if x.ndim else float(x)


def totals_lognormal_radii(d, sigma: float, N: float, R_median: float, s_lnR: float, rho: float = 0.0,
                           E_star: float = 1.0, shear_strength: float = 0.1, junction: str = "commensurate",
                           gamma: float | None = None, n_nodes: int = 40) -> dict:
    """Totals for a joint Gaussian density of summit height s and ln R (Hertz junctions).

    ln R = ln R_median + s_lnR u, u ~ N(0, 1); s | u ~ N(ρσu, σ√(1−ρ²)).  The u-integral is done
    by Gauss–Hermite quadrature, the s-integral in closed form (:func:`gw.F_n`).  For ρ = 0 the
    totals are the classic ones times E[C_i(R)]/C_i(R_median).
    """
    u, w = np.polynomial.hermite_e.hermegauss(n_nodes)
    w = w / math.sqrt(2.0 * math.pi)
    d = np.asarray(d, dtype=float)
    sc = sigma * math.sqrt(max(1.0 - rho * rho, 0.0))
    if sc <= 0:
        raise ValueError("need |rho| < 1")
    acc = None
    for uk, wk in zip(u, w):
        law = hertz_law(R_median * math.exp(s_lnR * uk), E_star, shear_strength, junction, gamma)
        parts = gw.gaussian_totals(d - rho * sigma * uk, sc, N, law.coeffs, law.exponents)
        acc = [wk * p for p in parts] if acc is None else [a + wk * p for a, p in zip(acc, parts)]
    A, W, F = acc
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = F / W
    return {"d": d, "A": A, "W": W, "F": F, "mu": mu}
