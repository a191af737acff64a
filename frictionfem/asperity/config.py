"""Configuration of the Greenwood–Williamson (multi-asperity) model: a small validated schema.

Sections (every key optional; unknown sections/keys and out-of-range values are refused with a
:class:`frictionfem.schema.ConfigError` naming ``section.key`` and the allowed range, before
anything is computed)::

    [meta]        name, description
    [surface]     distribution, sigma1, sigma2, lam, density
    [junction]    type, gamma, alpha, beta, R, E_star, shear_strength
    [radii]       s_lnR, rho, n_nodes          (log-normal summit radii, joint with the heights)
    [sweep]       h_min, h_max, n              (separations d = h * scale, scale = sigma or 1/lam)
    [montecarlo]  enabled, corr_length, n_grid, n_real, seed
    [output]      dir, plots

Dimensionless units: lengths in the summit radius scale, stresses in E*.
"""

from __future__ import annotations

from ..schema import B as _B, ConfigError, F as _F, I as _I, Key, S as _S, Schema, SchemaConfig, compare

__all__ = ["ConfigError", "GWConfig", "SCHEMA", "validate", "load_config", "apply_overrides", "describe"]


class GWConfig(SchemaConfig):
    """A validated GW configuration: ``cfg.surface.sigma1`` etc.; ``cfg.to_toml()``."""


KEYS: dict[str, dict[str, Key]] = {
    "meta": {"name": _S("", "short name of the run"), "description": _S("", "free text")},
    "surface": {
        "distribution": _S("gaussian", "summit-height density: gaussian (sigma = sqrt(sigma1^2+sigma2^2)) or "
                           "exponential tail lam*exp(-lam*s)", ("gaussian", "exponential")),
        "sigma1": _F(0.01, "rms summit height of surface 1", 0.0, 1e6, lo_open=True),
        "sigma2": _F(0.0, "rms summit height of surface 2", 0.0, 1e6),
        "lam": _F(100.0, "exponential tail rate (distribution = exponential)", 0.0, 1e12, lo_open=True),
        "density": _F(1.0, "number of summits per unit nominal area", 0.0, 1e12, lo_open=True),
    },
    "junction": {
        "type": _S("commensurate", "single-junction friction: commensurate (gamma = alpha, dF ∝ dA) or "
                   "incommensurate (gamma = alpha/2, dF ∝ dA^1/2)", ("commensurate", "incommensurate")),
        "gamma": _F(None, "explicit friction exponent (overrides junction.type)", 0.0, 10.0, lo_open=True,
                    optional=True),
        "alpha": _F(1.0, "area exponent dA = C1 z^alpha (Hertz 1)", 0.0, 10.0, lo_open=True),
        "beta": _F(1.5, "load exponent dW = C2 z^beta (Hertz 3/2)", 0.0, 10.0, lo_open=True),
        "R": _F(1.0, "summit radius (C1 = pi R, C2 = 4/3 E* R^1/2)", 0.0, 1e12, lo_open=True),
        "E_star": _F(1.0, "contact modulus E*", 0.0, 1e12, lo_open=True),
        "shear_strength": _F(0.1, "junction shear strength tau: C3 = tau C1^(gamma/alpha)", 0.0, 1e12,
                             lo_open=True),
    },
    "radii": {
        "s_lnR": _F(0.0, "standard deviation of ln R (log-normal radii; 0 = all radii equal to junction.R, "
                    "the median)", 0.0, 3.0),
        "rho": _F(0.0, "correlation of summit height and ln R", -1.0, 1.0, lo_open=True, hi_open=True),
        "n_nodes": _I(40, "Gauss-Hermite nodes over ln R", 2, 200),
    },
    "sweep": {
        "h_min": _F(0.0, "smallest separation d/scale (scale = sigma, or 1/lam)", -10.0, 100.0),
        "h_max": _F(5.0, "largest separation d/scale", -10.0, 100.0),
        "n": _I(200, "number of separations", 2, 1_000_000),
    },
    "montecarlo": {
        "enabled": _B(False, "also compute Monte Carlo ensemble means over correlated summit heights "
                      "(gaussian only; junction radii fixed at junction.R)"),
        "corr_length": _F(0.0, "correlation length of the summit heights, in summit spacings", 0.0, 1e3),
        "n_grid": _I(64, "summits per side of the periodic lattice", 4, 2048),
        "n_real": _I(32, "realisations", 2, 100000),
        "seed": _I(0, "random seed", 0, None),
        "n_points": _I(12, "separations (subset of the sweep) at which the ensemble is evaluated", 1, 1000),
    },
    "output": {"dir": _S("", "output folder (empty: chosen by the caller)"), "plots": _B(True, "write plots")},
}


def _checks(out: dict[str, dict]) -> list[str]:
    """Checks between keys."""
    problems = compare(out, "sweep.h_max", ">", "sweep.h_min")
    if out["montecarlo"]["enabled"] and out["surface"]["distribution"] != "gaussian":
        problems.append("montecarlo.enabled = true is not allowed with surface.distribution = "
                        "'exponential'; allowed: surface.distribution = 'gaussian'")
    if out["radii"]["s_lnR"] > 0 and out["surface"]["distribution"] != "gaussian":
        problems.append("radii.s_lnR > 0 is not allowed with surface.distribution = 'exponential'; "
                        "allowed: radii.s_lnR = 0")
    if out["radii"]["s_lnR"] > 0 and (out["junction"]["alpha"] != 1.0 or out["junction"]["beta"] != 1.5):
        problems.append("radii.s_lnR > 0 needs Hertz exponents; allowed: junction.alpha = 1, junction.beta = 1.5")
    return problems


SCHEMA = Schema(KEYS, GWConfig, checks=_checks)
validate, load_config, apply_overrides, describe = SCHEMA.api()
