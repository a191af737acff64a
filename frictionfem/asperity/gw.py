"""Greenwood–Williamson integrals: summit-height tails and the totals A_r, W, F(d).

Summit heights s (measured from the mean plane of the summits, combined for two rough
surfaces) have a density P(s); at separation d a summit with s > d makes a junction of
overlap z = s − d.  For a junction law ``δX = C z^p`` (see :mod:`.junction`) the total per
unit nominal area is

    X(d) = N ∫_d^∞ C (s − d)^p P(s) ds .

Two closed forms are provided, both vectorised over ``d``:

* Gaussian summits (standard deviation σ):  X = N C σ^p F_p(d/σ) with
  F_p(h) = ∫_h^∞ (s−h)^p φ(s) ds = Γ(p+1) e^{−h²/4} D_{−p−1}(h)/√(2π)
  (parabolic-cylinder function D, :func:`scipy.special.pbdv`), valid for any p > −1;
* an exponential tail P(s) = λ e^{−λ s} (s ≥ 0): X = N C Γ(p+1) λ^{−p} e^{−λ d} Q(p+1, −λd),
  Q the regularised upper incomplete gamma function (Q = 1 for d ≥ 0), so F/W and A/W
  are exactly independent of d for d ≥ 0.

:func:`tail_integral` does the same integral for any tabulated density (trapezoid), and
:func:`convolve_pdfs` builds the density of the sum of two independent surface heights.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

__all__ = [
    "F_n", "F_n_quad", "gaussian_totals", "exponential_totals", "exponential_ratio",
    "classic_gw", "tail_integral", "convolve_pdfs", "gaussian_pdf", "combined_sigma",
]

_SQRT2PI = math.sqrt(2.0 * math.pi)


def combined_sigma(sigma1: float, sigma2: float = 0.0) -> float:
    """σ = √(σ₁² + σ₂²): the two-surface problem is one rough surface on a flat."""
    return math.hypot(float(sigma1), float(sigma2))


def gaussian_pdf(s, sigma: float = 1.0):
    """Normal density of zero mean and standard deviation ``sigma``."""
    s = np.asarray(s, dtype=float)
    return np.exp(-0.5 * (s / sigma) ** 2) / (_SQRT2PI * sigma)


def F_n(n: float, h):
    """F_n(h) = ∫_h^∞ (s−h)^n φ(s) ds for the standard normal φ (n > −1), vectorised over h.

    Closed form Γ(n+1) e^{−h²/4} D_{−n−1}(h) / √(2π).  Beyond h ≈ 38 the result
    underflows to 0 (as does φ itself).
    """
    if not n > -1:
        raise ValueError(f"F_n needs n > -1, got {n!r}")
    h = np.asarray(h, dtype=float)
    n = float(n)
    if n in _FAST:
        out = _FAST[n](h)
    else:
        d, _ = special.pbdv(-n - 1.0, h)
        out = special.gamma(n + 1.0) * np.exp(-0.25 * h * h) * d / _SQRT2PI
    return out if out.ndim else float(out)


def _F0(h):
    return special.ndtr(-h)


def _F1(h):
    return np.exp(-0.5 * h * h) / _SQRT2PI - h * special.ndtr(-h)


def _half(h, n):
    """F_{1/2} and F_{3/2} through modified Bessel functions (D_{-1/2}, D_{-3/2}) for h > 0, pbdv else.

    D_{-1/2}(z) = √(z/2π) K_{1/4}(z²/4), D_{-3/2}(z) = z^{3/2}(K_{3/4} − K_{1/4})(z²/4)/√(2π), and
    F_{3/2} = F_{-1/2}/2 − h F_{1/2} (from φ' = −xφ: F_{n+1} = n F_{n−1} − h F_n).
    """
    out = np.empty_like(h)
    pos = h > 0
    if np.any(~pos):
        d, _ = special.pbdv(-n - 1.0, h[~pos])
        out[~pos] = special.gamma(n + 1.0) * np.exp(-0.25 * h[~pos] ** 2) * d / _SQRT2PI
    z = h[pos]
    x = 0.25 * z * z
    e = np.exp(-2.0 * x) / _SQRT2PI
    k14 = special.kve(0.25, x)
    f12 = 0.5 * math.sqrt(math.pi) * e * z ** 1.5 * (special.kve(0.75, x) - k14) / _SQRT2PI
    if n == 0.5:
        out[pos] = f12
    else:
        fm12 = math.sqrt(math.pi) * e * np.sqrt(z / (2 * math.pi)) * k14
        out[pos] = 0.5 * fm12 - z * f12
    return out


_FAST = {0.0: _F0, 1.0: _F1, 0.5: lambda h: _half(np.atleast_1d(h), 0.5).reshape(np.shape(h)),
         1.5: lambda h: _half(np.atleast_1d(h), 1.5).reshape(np.shape(h))}


def F_n_quad(n: float, h: float) -> float:
    """Independent check of :func:`F_n`: adaptive quadrature of ∫_0^∞ t^n φ(t+h) dt."""
    from scipy.integrate import quad
    h = float(h)
    scale = math.exp(-0.5 * h * h) / _SQRT2PI  # factor φ(h) out: φ(t+h) = φ(h) e^{−ht−t²/2}
    val, _ = quad(lambda t: t ** n * math.exp(-h * t - 0.5 * t * t), 0.0, np.inf,
                  epsabs=0.0, epsrel=1e-13, limit=200)
    return scale * val


def gaussian_totals(d, sigma: float, N: float, coeffs, exponents):
    """Totals N C_i σ^{p_i} F_{p_i}(d/σ) for Gaussian summits, one array per (C_i, p_i)."""
    h = np.asarray(d, dtype=float) / sigma
    cache = {p: F_n(p, h) for p in set(float(p) for p in exponents)}
    return tuple(N * c * sigma ** p * cache[float(p)] for c, p in zip(coeffs, exponents))


def exponential_totals(d, lam: float, N: float, coeffs, exponents):
    """Exact totals for the exponential tail P(s) = λ e^{−λ s}, s ≥ 0.

    X = N C Γ(p+1) λ^{−p} e^{−λ d} Q(p+1, max(−λd, 0)); for d ≥ 0 every total is ∝ e^{−λd}.
    """
    d = np.asarray(d, dtype=float)
    out = []
    for c, p in zip(coeffs, exponents):
        q = special.gammaincc(p + 1.0, np.maximum(-lam * d, 0.0))
        out.append(N * c * special.gamma(p + 1.0) * lam ** (-p) * np.exp(-lam * d) * q)
    return tuple(out)


def exponential_ratio(c_num: float, p_num: float, c_den: float, p_den: float, lam: float) -> float:
    """Closed form of X_num/X_den for the exponential tail, e.g. F/W = Γ(γ+1)C₃λ^{β−γ}/(Γ(β+1)C₂)."""
    return (math.gamma(p_num + 1.0) * c_num * lam ** (p_den - p_num)) / (math.gamma(p_den + 1.0) * c_den)


def classic_gw(d, sigma: float, N: float, R: float, E_star: float):
    """Greenwood & Williamson (1966): A = πNRσF₁(h), W = (4/3)N E* R^½ σ^{3/2} F_{3/2}(h), h = d/σ."""
    h = np.asarray(d, dtype=float) / sigma
    A = math.pi * N * R * sigma * F_n(1.0, h)
    W = (4.0 / 3.0) * N * E_star * math.sqrt(R) * sigma ** 1.5 * F_n(1.5, h)
    return A, W


def tail_integral(d, s, pdf, p: float):
    """∫_d^∞ (s'−d)^p P(s') ds' for a density tabulated on the grid ``s``.

    P is interpolated linearly between grid points and each cell is integrated exactly against
    (s'−d)^p, so the integrable kink of the weight at s' = d costs no accuracy (error O(Δs²)).
    """
    d = np.atleast_1d(np.asarray(d, dtype=float))[:, None]
    s = np.asarray(s, dtype=float)
    P = np.asarray(pdf, dtype=float)
    m = np.diff(P) / np.diff(s)                       # slope in each cell
    lo = np.clip(s[None, :-1] - d, 0.0, None)         # cell limits in t = s' − d, clipped at 0
    hi = np.clip(s[None, 1:] - d, 0.0, None)
    c0 = P[None, :-1] + m[None, :] * (d - s[None, :-1])  # P = c0 + m t on the cell
    val = c0 * (hi ** (p + 1) - lo ** (p + 1)) / (p + 1) + m[None, :] * (hi ** (p + 2) - lo ** (p + 2)) / (p + 2)
    return val.sum(axis=1)


def convolve_pdfs(s, pdf1, pdf2):
    """Density of s₁ + s₂ for independent s₁ ~ pdf1, s₂ ~ pdf2, all on the same uniform, symmetric grid ``s``."""
    s = np.asarray(s, dtype=float)
    ds = s[1] - s[0]
    if not np.allclose(np.diff(s), ds) or not math.isclose(s[0], -s[-1], rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError("convolve_pdfs needs a uniform grid symmetric about 0")
    conv = np.convolve(pdf1, pdf2, mode="same") * ds
    return conv
