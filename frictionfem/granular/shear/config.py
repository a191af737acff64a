"""Configuration of ``frictionfem shear`` (stick-slip of a sheared 2D granular layer): a validated schema.

Sections (every key optional; unknown sections/keys and out-of-range values are refused with a
:class:`frictionfem.schema.ConfigError` naming ``section.key`` and the allowed range, before anything
is computed)::

    [meta]     name, description
    [grains]   n, distribution, d, d_min, d_max, exponent, density, seed
    [cell]     Lx, wall_diameter, wall_jitter, fill_fraction, gravity
    [contact]  normal, k_n, e_n, damping, tangential, mu, ks_over_kn, gamma_s, cap_spring, no_attraction
    [plate]    W, k, v, mass, preload
    [run]      t_pack, t_shear, t_transient, steps_per_tc, sample_dt, skin, engine, threads
    [events]   threshold, n_bins, cutoff, cutoff_factor, min_tail
    [output]   dir, plots, series

Dimensionless units (docs/granular_shear.md): lengths in ℓ₀ (the diameter unit), masses in m₀ (a disk
of diameter ℓ₀; areal density 4/π), forces in f₀ with the contact stiffness k_n in f₀/ℓ₀ (k_n = 1 makes
f₀ = k_n ℓ₀), time in t₀ = (m₀ℓ₀/f₀)^(1/2).  W, k and v are the simulated cell's (the study maps the
talk's values onto them).
"""

from __future__ import annotations

import math

from ...schema import B, ConfigError, F, I, Key, S, Schema, SchemaConfig, compare
from . import model as _sh

__all__ = ["ConfigError", "ShearConfig", "SCHEMA", "validate", "load_config", "apply_overrides", "describe",
           "laws_from_config", "mean_diameter", "grains_per_layer"]

class ShearConfig(SchemaConfig):
    """A validated shear configuration: ``cfg.plate.k`` etc.; ``cfg.to_toml()``."""


KEYS: dict[str, dict[str, Key]] = {
    "meta": {"name": S("", "short name of the run"), "description": S("", "free text")},
    "grains": {
        "n": I(220, "number of free grains; at least one layer across the cell, ceil(cell.Lx / mean diameter of the "
               "distribution)", 1, 10 ** 6),
        "distribution": S("power_law", "size distribution: monodisperse (all d), uniform on [d_min, d_max], "
                          "power_law n(D) ∝ D^-exponent on [d_min, d_max]", ("monodisperse", "uniform", "power_law")),
        "d": F(1.0, "diameter of the monodisperse grains", 0.0, 1e6, lo_open=True),
        "d_min": F(0.5, "smallest diameter (the talk: 0.2; the time step scales with it)", 0.0, 1e6, lo_open=True),
        "d_max": F(2.0, "largest diameter", 0.0, 1e6, lo_open=True),
        "exponent": F(3.0, "power-law exponent of the number density n(D) ∝ D^-exponent (3: equal area per "
                      "log-size class in 2D)", -10.0, 10.0),
        "density": F(4.0 / 3.141592653589793, "areal mass density (4/pi: a disk of diameter 1 has mass 1)", 0.0,
                     1e12, lo_open=True),
        "seed": I(1, "random seed of the sizes and the initial placement", 0, None),
    },
    "cell": {
        "Lx": F(20.0, "periodic length of the cell", 0.0, 1e6, lo_open=True),
        "wall_diameter": F(1.0, "diameter of the glued grains of the bottom wall and the top plate (touching "
                           "rows)", 0.0, 1e6, lo_open=True),
        "wall_jitter": F(0.2, "random height offsets of the wall grains, in wall radii (roughness)", 0.0, 1.0),
        "fill_fraction": F(0.5, "area fraction of the initial loose placement (compacted by the load)", 0.05,
                           0.7),
        "gravity": F(0.0, "gravity on the free grains (along -y)", 0.0, 1e6),
    },
    "contact": {
        "normal": S("linear", "normal force: linear spring-dashpot (eq. 2, e_n per pair) or kuwabara_kono "
                    "(viscoelastic Hertz, eq. 9)", _sh.NORMAL_LAWS),
        "k_n": F(1.0, "normal stiffness k_n (linear) or k_hertz, the Hertz stiffness of a pair with R_eff = 1/4",
                 0.0, 1e12, lo_open=True),
        "e_n": F(0.5, "coefficient of normal restitution of every pair (linear law; damping from eqs. 3-4 with "
                 "the pair's reduced mass)", 0.0, 1.0, lo_open=True),
        "damping": F(0.2, "kuwabara_kono damping a: gamma~ = a sqrt(m_eff k~)", 0.0, 100.0),
        "tangential": S("cundall_strack", "tangential force: cundall_strack (eqs. 16-17, spring with Coulomb "
                        "cap), coulomb_viscous (eq. 15), walton_braun (eqs. 20-21) or none", _sh.TANGENTIAL_LAWS),
        "mu": F(0.5, "Coulomb friction coefficient of the grains (static = kinetic)", 0.0, 100.0),
        "ks_over_kn": F(1.0 / 3.0, "tangential stiffness k_s/k_n (1/3: equal normal and tangential periods "
                        "for disks, eq. 18)", 0.0, 100.0, lo_open=True),
        "gamma_s": F(1.0, "viscous coefficient gamma_s of coulomb_viscous", 0.0, 1e9),
        "cap_spring": B(True, "truncate the Cundall-Strack elongation at mu*F_n/k_s while sliding (standard "
                        "DEM; without it zeta grows without bound in steady shear)"),
        "no_attraction": B(True, "clip the normal force at 0 (no attraction at the end of a contact)"),
    },
    "plate": {
        "W": F(0.225, "load on the top plate (total, along -y)", 0.0, 1e9, lo_open=True),
        "k": F(0.0025, "stiffness of the driving spring", 0.0, 1e9, lo_open=True),
        "v": F(1e-3, "velocity of the spring's far end", 0.0, 1e6, lo_open=True),
        "mass": F(None, "plate mass (absent: the sum of its glued grains' masses)", 0.0, 1e12, lo_open=True,
                  optional=True),
        "preload": F(0.3, "spring force at the start of shear, in units of W (shortens the first loading)",
                     0.0, 10.0),
    },
    "run": {
        "t_pack": F(2000.0, "longest compaction under the load, drive at rest (stops early once at rest)",
                    0.0, 1e9),
        "t_shear": F(50000.0, "duration of the driven run", 0.0, 1e12, lo_open=True),
        "t_transient": F(5000.0, "initial part of the driven run left out of the analysis", 0.0, 1e12),
        "steps_per_tc": I(20, "time step dt = t_c/steps_per_tc, t_c the shortest contact time (>= 10)", 10,
                          10 ** 6),
        "sample_dt": F(1.0, "sampling interval of the recorded series (rounded to whole steps)", 0.0, 1e9,
                       lo_open=True),
        "skin": F(0.1, "Verlet-list skin (neighbour list rebuilt after a displacement of skin/2)", 0.0, 100.0,
                  lo_open=True),
        "engine": S("parallel", "step engine: parallel (numba prange over pairs and grains on run.threads "
                    "threads, race-free; the same bits as serial on any thread count) or serial (the reference "
                    "loop)", _sh.ENGINES[::-1]),
        "threads": I(1, "threads of the parallel engine (0: numba's count, NUMBA_NUM_THREADS: the cores, or "
                     "cores/jobs in a joblib worker; more than that count runs that count). 1 by default: every "
                     "step synchronises the threads twice, which pays on an idle multi-core machine and costs a "
                     "lot on an oversubscribed one", 0, 4096),
    },
    "events": {
        "threshold": F(1e-4, "noise threshold of the slip-event detection, in units of W", 0.0, 1.0,
                       lo_open=True),
        "n_bins": I(12, "logarithmic bins of P(S)", 2, 1000),
        "cutoff": S("threshold", "lower cutoff s_min of the power-law fits: threshold (s_min = cutoff_factor * "
                    "the noise threshold for the force drops, that divided by k for the plate slips: the same "
                    "cutoff in every run) or ks (the Kolmogorov-Smirnov choice of Clauset et al.)",
                    ("threshold", "ks")),
        "cutoff_factor": F(10.0, "s_min in units of the noise threshold (cutoff = threshold)", 1.0, 1e6),
        "min_tail": I(10, "fewest events at or above s_min for a fit (either cutoff)", 2, 10 ** 6),
    },
    "output": {"dir": S("", "output folder (empty: chosen by the caller)"), "plots": B(True, "write plots"),
               "series": B(True, "write the sampled time series (series.csv)")},
}


def mean_diameter(distribution: str, d: float, d_min: float, d_max: float, exponent: float) -> float:
    """The number-mean diameter of a size distribution (that of :func:`frictionfem.granular.shear.model.
    sample_diameters`): d, (d_min + d_max)/2, or ∫D·D^-a dD / ∫D^-a dD on [d_min, d_max] (a = exponent)."""
    if distribution == "monodisperse":
        return float(d)
    if distribution == "uniform":
        return 0.5 * (d_min + d_max)
    a = exponent

    def moment(q):                      # ∫ D^(q - a) dD on [d_min, d_max]
        e = q - a + 1.0
        if abs(e) < 1e-12:
            return math.log(d_max / d_min)
        return (d_max ** e - d_min ** e) / e

    return moment(1.0) / moment(0.0)


def grains_per_layer(cfg_or_sections) -> tuple[int, float]:
    """(n, d̄): the fewest free grains that fill one layer across the cell, n = ceil(Lx / d̄) with d̄ the
    mean diameter of the configured distribution (disks side by side along the periodic length)."""
    g, c = (cfg_or_sections["grains"], cfg_or_sections["cell"]) if isinstance(cfg_or_sections, dict) else \
        (cfg_or_sections.grains.to_dict(), cfg_or_sections.cell.to_dict())
    dbar = mean_diameter(g["distribution"], g["d"], g["d_min"], g["d_max"], g["exponent"])
    return int(math.ceil(c["Lx"] / dbar - 1e-9)), dbar


def _checks(out: dict[str, dict]) -> list[str]:
    """Checks between keys."""
    problems = []
    g, c = out["grains"], out["cell"]
    sizes_ok = g["distribution"] == "monodisperse" or g["d_max"] > g["d_min"]
    if not sizes_ok:
        problems.append(f"grains.d_max = {g['d_max']!r} is out of range; allowed: d_max > grains.d_min "
                        f"({g['d_min']!r}) for a {g['distribution']} distribution")
    else:
        n_layer, dbar = grains_per_layer(out)
        if g["n"] < n_layer:
            problems.append(f"grains.n = {g['n']!r} is out of range; allowed: n >= {n_layer}, the grains of one "
                            f"layer across the cell: ceil(cell.Lx / mean diameter) = ceil({c['Lx']:g} / "
                            f"{dbar:.4g}), the mean of the {g['distribution']} distribution")
    dmax = g["d"] if g["distribution"] == "monodisperse" else g["d_max"]
    if c["Lx"] < 3 * max(dmax, c["wall_diameter"]):
        problems.append(f"cell.Lx = {c['Lx']!r} is out of range; allowed: Lx >= 3 * max(largest diameter, "
                        f"cell.wall_diameter) = {3 * max(dmax, c['wall_diameter']):g}")
    problems += compare(out, "run.t_transient", "<", "run.t_shear")
    ct = out["contact"]
    if ct["tangential"] == "coulomb_viscous" and ct["gamma_s"] <= 0:
        problems.append(f"contact.gamma_s = {ct['gamma_s']!r} is out of range for contact.tangential = "
                        "'coulomb_viscous'; allowed: gamma_s > 0")
    if ct["tangential"] != "none" and ct["mu"] <= 0:
        problems.append(f"contact.mu = {ct['mu']!r} is out of range for contact.tangential = "
                        f"{ct['tangential']!r}; allowed: mu > 0")
    return problems


SCHEMA = Schema(KEYS, ShearConfig, checks=_checks)
validate, load_config, apply_overrides, describe = SCHEMA.api()


def laws_from_config(cfg) -> "_sh.Laws":
    """The contact laws of a validated shear config (its ``[contact]`` section).

    Returns
    -------
    frictionfem.granular.shear.model.Laws
        the normal law, stiffness, damping and tangential law the DEM kernel takes; raises
        ``ValueError`` for a law the DEM does not support.
    """
    c = cfg.contact
    return _sh.make_laws(normal=c.normal, k_n=c.k_n, e_n=c.e_n, damping=c.damping, tangential=c.tangential,
                         mu=c.mu, ks_over_kn=c.ks_over_kn, gamma_s=c.gamma_s, no_attraction=c.no_attraction,
                         cap_spring=c.cap_spring)
