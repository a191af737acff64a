"""Correlated asperities: Monte Carlo over a correlated Gaussian random field of summit heights.

One summit sits on every site of an n×n periodic lattice (spacing a = 1/√N, so N summits per
unit area).  Summit heights are a stationary Gaussian field of standard deviation σ with a
Gaussian covariance exp(−r²/(2ℓ²)) (ℓ = ``corr_length`` in lattice spacings; ℓ = 0 is white
noise, i.e. the independent summits of GW).  The field is built by filtering white noise in
Fourier space and normalised with the filter's exact variance, so every site is N(0, σ²) and
only the correlations change.  Each realisation gives A_r, W, F per unit area; the ensemble
mean and its standard error (std/√n_real) are returned.  The mean of a linear functional is
independent of ℓ; the fluctuations grow with ℓ (fewer independent summits).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .junction import JunctionLaw

__all__ = ["gaussian_field", "ensemble_totals"]


def gaussian_field(n: int, corr_length: float, rng: np.random.Generator) -> np.ndarray:
    """Unit-variance stationary Gaussian field on an n×n periodic lattice, Gaussian covariance of length ℓ."""
    white = rng.standard_normal((n, n))
    if corr_length <= 0:
        return white
    k = 2 * np.pi * np.fft.fftfreq(n)
    k2 = k[:, None] ** 2 + k[None, :] ** 2
    # covariance exp(-r²/2ℓ²) ⇔ spectrum ∝ exp(-k²ℓ²/2); the filter is its square root
    filt = np.exp(-0.25 * k2 * corr_length ** 2)
    field = np.fft.ifft2(np.fft.fft2(white) * filt).real
    return field / math.sqrt(np.mean(filt ** 2))


def ensemble_totals(d, sigma: float, N: float, law: JunctionLaw, corr_length: float = 0.0,
                    n: int = 64, n_real: int = 64, seed: int = 0) -> dict:
    """Ensemble means and standard errors of A_r, W, F (per unit area) and of μ = F/W.

    Returns ``{"d", "A", "A_se", "W", "W_se", "F", "F_se", "mu", "mu_se"}``; ``mu`` is the ratio of
    the ensemble means and ``mu_se`` the standard error of the per-realisation ratio F/W.
    """
    d = np.atleast_1d(np.asarray(d, dtype=float))
    rng = np.random.default_rng(seed)
    samples = np.empty((3, n_real, d.size))
    for r in range(n_real):
        s = sigma * gaussian_field(n, corr_length, rng).ravel()
        z = np.clip(s[None, :] - d[:, None], 0.0, None)
        for i, (c, p) in enumerate(zip(law.coeffs, law.exponents)):
            samples[i, r] = N * c * np.mean(z ** p, axis=1)
    mean = samples.mean(axis=1)
    se = samples.std(axis=1, ddof=1) / math.sqrt(n_real)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no contact in any realisation: NaN
        ratio = samples[2] / samples[1]
        mu = mean[2] / mean[1]
        mu_se = np.nanstd(ratio, axis=0, ddof=1) / np.sqrt(np.sum(np.isfinite(ratio), axis=0))
    return {"d": d, "A": mean[0], "A_se": se[0], "W": mean[1], "W_se": se[1], "F": mean[2], "F_se": se[2],
            "mu": mu, "mu_se": mu_se}
