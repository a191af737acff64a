"""Configuration of ``frictionfem impact`` (binary impacts of two grains): a validated schema.

Sections (every key optional; unknown sections/keys and out-of-range values are refused with a
:class:`frictionfem.schema.ConfigError` naming ``section.key`` and the allowed range, before
anything is computed)::

    [meta]         name, description, source
    [grains]       radius, mass, inertia
    [normal]       law, e_n, t_n, k_n, gamma_n, k_hertz, gamma_hertz, gamma_kk, k2, S, no_attraction
    [tangential]   law, mu, gamma_s, k_s, ks_over_kn, zeta0, cap_spring
    [impact]       v_min, v_max, n_v, v_rel, psi_max, n_angles
    [integration]  scheme, steps_per_tn, dt
    [output]       dir, plots

SI units throughout.  The linear stiffness of the linear and Walton–Braun laws comes either from
(normal.e_n, normal.t_n) through eqs. (3)–(4) or from (normal.k_n, normal.gamma_n), never both.
"""

from __future__ import annotations

import math

from ...schema import B, ConfigError, F, I, Key, S, Schema, SchemaConfig, compare
from .. import forces as _f

__all__ = ["ConfigError", "ImpactConfig", "SCHEMA", "validate", "load_config", "apply_overrides", "describe",
           "laws_from_config", "grains_from_config"]

class ImpactConfig(SchemaConfig):
    """A validated impact configuration: ``cfg.normal.law`` etc.; ``cfg.to_toml()``."""


KEYS: dict[str, dict[str, Key]] = {
    "meta": {"name": S("", "short name of the run"), "description": S("", "free text"),
             "source": S("", "where the parameters come from")},
    "grains": {
        "radius": F(3e-3, "grain radius R [m] (two equal grains)", 0.0, 1.0, lo_open=True),
        "mass": F(1.48e-4, "grain mass m [kg] (the reduced mass is m/2)", 0.0, 1e3, lo_open=True),
        "inertia": S("sphere", "moment of inertia: sphere I = 2mR^2/5 (the paper's, eq. 19) or disk I = mR^2/2",
                     ("sphere", "disk")),
    },
    "normal": {
        "law": S("linear", "normal force: linear (2), hertz (6), hertz_damped (8), kuwabara_kono (9), "
                 "walton_braun (10)", _f.NORMAL_LAWS),
        "e_n": F(None, "restitution the linear spring is tuned to (with t_n: sets k_n, gamma_n by eqs. 3-4)",
                 0.0, 1.0, lo_open=True, optional=True),
        "t_n": F(None, "contact time [s] the linear spring is tuned to (with e_n)", 0.0, 1.0, lo_open=True,
                 optional=True),
        "k_n": F(None, "linear stiffness [N/m] of laws linear and walton_braun (k1); instead of e_n, t_n",
                 0.0, 1e15, lo_open=True, optional=True),
        "gamma_n": F(None, "linear damping [kg/s] of law linear (with k_n; absent: 0)", 0.0, 1e9, optional=True),
        "k_hertz": F(9.0e7, "Hertz stiffness k~_n = (4/3) sqrt(R_eff) E_eff [N m^-3/2] (laws 6, 8, 9)", 0.0, 1e18,
                     lo_open=True),
        "gamma_hertz": F(0.35, "linear damping gamma_n [kg/s] of law hertz_damped (8)", 0.0, 1e9),
        "gamma_kk": F(190.0, "viscoelastic damping gamma~_n [kg m^-1/2 s^-1] of law kuwabara_kono (9)", 0.0, 1e12),
        "k2": F(None, "Walton-Braun unloading stiffness at F_max = 0 [N/m] (absent: k1; must be >= k1)", 0.0,
                1e15, lo_open=True, optional=True),
        "S": F(2e5, "Walton-Braun k2' = k2 + S F_max [1/m]", 0.0, 1e12),
        "no_attraction": B(False, "clip F_n at 0 (the paper does not: eqs. 3-4 assume the attractive end)"),
    },
    "tangential": {
        "law": S("coulomb", "tangential force: none, coulomb (13), viscous (14), coulomb_viscous (15), "
                 "cundall_strack (16-17), walton_braun (20-21), brilliantov (22)", _f.TANGENTIAL_LAWS),
        "mu": F(0.25, "friction coefficient", 0.0, 100.0),
        "gamma_s": F(3.0, "shear damping gamma_s [kg/s] (laws 14, 15)", 0.0, 1e9),
        "k_s": F(None, "tangential stiffness [N/m] (cundall_strack k_s, walton_braun k_s0); absent: "
                 "ks_over_kn * k_n", 0.0, 1e15, lo_open=True, optional=True),
        "ks_over_kn": F(2.0 / 7.0, "k_s/k_n when k_s is absent (needs a linear normal law); 2/7 makes t_s = t_n "
                        "for spheres (eq. 18)", 0.0, 100.0, lo_open=True),
        "zeta0": F(1e-8, "saw-tooth period zeta0 [m] of law brilliantov (22)", 0.0, 1.0, lo_open=True),
        "cap_spring": B(False, "truncate the Cundall-Strack elongation at mu*abs(F_n)/k_s while sliding (the paper "
                        "integrates zeta untruncated, eq. 17)"),
    },
    "impact": {
        "v_min": F(0.1, "smallest head-on impact velocity [m/s] of the e_n(v) sweep", 0.0, 1e4, lo_open=True),
        "v_max": F(100.0, "largest head-on impact velocity [m/s]", 0.0, 1e4, lo_open=True),
        "n_v": I(31, "velocities of the e_n(v) sweep (log-spaced)", 2, 100000),
        "v_rel": F(1.0, "relative speed v_rel = abs(v2 - v1) [m/s] of the oblique impacts", 0.0, 1e4, lo_open=True),
        "psi_max": F(4.0, "largest psi_i = tan(gamma) of the oblique sweep", 0.0, 1000.0, lo_open=True),
        "n_angles": I(41, "impact angles of the oblique sweep (uniform in psi_i from 0 to psi_max)", 2, 100000),
    },
    "integration": {
        "scheme": S("gear5", "integrator: gear5 (the paper's 5th-order predictor-corrector) or verlet",
                    ("gear5", "verlet")),
        "steps_per_tn": I(100, "time step dt = t_n/steps_per_tn (t_n: the contact's time scale; at least 10)",
                          10, 10 ** 7),
        "dt": F(None, "fixed time step [s] instead of steps_per_tn; refused above t_n/10 at the fastest impact",
                0.0, 1.0, lo_open=True, optional=True),
    },
    "output": {"dir": S("", "output folder (empty: chosen by the caller)"), "plots": B(True, "write plots")},
}


def _linear_stiffness(nrm: dict, m_eff: float):
    """(k_n, gamma_n) of the linear spring, or a problem string."""
    pair_e = (nrm["e_n"], nrm["t_n"])
    pair_k = (nrm["k_n"], nrm["gamma_n"])
    if any(x is not None for x in pair_e) and any(x is not None for x in pair_k):
        return ("normal.e_n/normal.t_n and normal.k_n/normal.gamma_n are both given; allowed: either "
                "(e_n, t_n) or (k_n [, gamma_n])")
    if all(x is not None for x in pair_e):
        law = _f.linear_from_restitution(pair_e[0], pair_e[1], m_eff)
        return law.k, law.gamma
    if any(x is not None for x in pair_e):
        return "normal.e_n and normal.t_n must be given together"
    if nrm["k_n"] is None:
        return (f"normal.law = {nrm['law']!r} needs a linear stiffness; allowed: normal.e_n and normal.t_n, or "
                "normal.k_n")
    return nrm["k_n"], nrm["gamma_n"] or 0.0


def grains_from_config(cfg):
    """The two grains of a validated impact config (its ``[grains]`` section).

    Returns
    -------
    frictionfem.granular.impact.model.Grains
        radius [m], mass [kg] and the moment-of-inertia kind; raises ``ValueError`` for a
        non-positive radius or mass or an unknown inertia kind.
    """
    from .model import Grains
    g = cfg.grains
    return Grains(g.radius, g.mass, g.inertia)


def laws_from_config(cfg):
    """(NormalLaw, TangentialLaw) of a validated configuration."""
    raw = {s: getattr(cfg, s).to_dict() for s in ("normal", "tangential", "grains")}
    normal, tangential, problems = _build_laws(raw)
    if problems:
        raise ConfigError.from_problems(problems)
    return normal, tangential


def _build_laws(out: dict):
    problems: list[str] = []
    nrm, tan, gr = out["normal"], out["tangential"], out["grains"]
    m_eff = _f.reduced_mass(gr["mass"])
    name = nrm["law"]
    normal = None
    kn = None
    if name in ("linear", "walton_braun"):
        r = _linear_stiffness(nrm, m_eff)
        if isinstance(r, str):
            problems.append(r)
        else:
            kn, gn = r
            if name == "linear":
                if gn ** 2 >= 4 * kn * m_eff:
                    problems.append(f"normal.gamma_n = {gn!r} is out of range: the contact is overdamped (no rebound); "
                                    f"allowed: gamma_n < 2 sqrt(k_n m_eff) = {2 * math.sqrt(kn * m_eff):.4g}")
                else:
                    normal = _f.linear(kn, gn, nrm["no_attraction"])
            else:
                k2 = kn if nrm["k2"] is None else nrm["k2"]
                if k2 < kn:
                    problems.append(f"normal.k2 = {k2!r} is out of range; allowed: k2 >= k1 = {kn:.6g} (else e_n > 1)")
                else:
                    normal = _f.walton_braun_law(kn, k2, nrm["S"])
    else:                     # keys of the other laws are ignored, so one file can carry them all
        k = nrm["k_hertz"]
        normal = {"hertz": lambda: _f.hertz_law(k),
                  "hertz_damped": lambda: _f.hertz_damped_law(k, nrm["gamma_hertz"], nrm["no_attraction"]),
                  "kuwabara_kono": lambda: _f.kuwabara_kono_law(k, nrm["gamma_kk"], nrm["no_attraction"])}[name]()
    tangential = None
    tname = tan["law"]
    ks = tan["k_s"]
    if tname in ("cundall_strack", "walton_braun") and ks is None:
        if kn is None:
            problems.append(f"tangential.law = {tname!r} with normal.law = {name!r} needs tangential.k_s (ks_over_kn "
                            "needs a linear normal stiffness); allowed: tangential.k_s > 0")
        else:
            ks = tan["ks_over_kn"] * kn
    need_mu = tname in ("coulomb", "coulomb_viscous", "cundall_strack", "walton_braun", "brilliantov")
    if need_mu and tan["mu"] <= 0:
        problems.append(f"tangential.mu = {tan['mu']!r} is out of range for tangential.law = {tname!r}; allowed: mu > 0")
    if tname in ("viscous", "coulomb_viscous") and tan["gamma_s"] <= 0:
        problems.append(f"tangential.gamma_s = {tan['gamma_s']!r} is out of range for tangential.law = {tname!r}; "
                        "allowed: gamma_s > 0")
    if not problems:
        tangential = _f.TangentialLaw(tname, mu=tan["mu"] if need_mu else 0.0,
                                      gamma_s=tan["gamma_s"] if tname in ("viscous", "coulomb_viscous") else 0.0,
                                      k_s=ks or 0.0, zeta0=tan["zeta0"], cap_spring=tan["cap_spring"])
    return normal, tangential, problems


def _checks(out: dict[str, dict]) -> list[str]:
    """Checks between keys: the sweep's range, the force laws, the time step."""
    im = out["impact"]
    problems = compare(out, "impact.v_max", ">", "impact.v_min")
    normal, tangential, p2 = _build_laws(out)
    problems += p2
    dt = out["integration"]["dt"]
    if not problems and dt is not None:
        from .model import Grains, contact_time_estimate
        g = Grains(out["grains"]["radius"], out["grains"]["mass"], out["grains"]["inertia"])
        tn = min(contact_time_estimate(normal, g.m_eff, im["v_max"]),
                 contact_time_estimate(normal, g.m_eff, im["v_rel"]))
        if dt > tn / 10:
            problems.append(f"integration.dt = {dt!r} is out of range; allowed: dt <= t_n/10 = {tn / 10:.4g} s "
                            f"(t_n = {tn:.4g} s at the fastest impact)")
    return problems


SCHEMA = Schema(KEYS, ImpactConfig, checks=_checks)
validate, load_config, apply_overrides, describe = SCHEMA.api()
