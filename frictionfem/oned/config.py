"""Configuration of the 1D effective sheet model: a small validated schema of its own.

Sections (every key optional, defaults below; unknown sections/keys and out-of-range values
are refused with a :class:`frictionfem.schema.ConfigError` naming ``section.key`` and the
allowed range, before anything is computed)::

    [meta]      name, description, source
    [geometry]  L, H, h
    [material]  E, nu, rho, eta1, eta2, viscous_form
    [friction]  law, mu_S, mu_K, v_c
    [loading]   P_ext, V, n_slip_events, U_max, ramp_time
    [oned]      pressure_profile, n_nodes, shear_lag, initial_stress, eta_eff
    [solver]    dt_max, dt_min, dt_event_cfl, rtol, max_iter, max_steps
    [output]    dir, plots, interface_every

Units as in the block model: lengths in H, stresses in E, velocities in sqrt(E/rho),
times in H*sqrt(rho/E), viscosities in H*sqrt(rho*E).
"""

from __future__ import annotations

from ..friction import REGISTRY, laws_doc
from ..schema import B, ConfigError, F, I, Key, S, Schema, SchemaConfig, plain

__all__ = ["ConfigError", "OnedConfig", "SCHEMA", "validate", "load_config", "apply_overrides", "describe"]


class OnedConfig(SchemaConfig):
    """A validated 1D configuration: ``cfg.loading.P_ext`` etc.; ``cfg.to_toml()``."""


KEYS: dict[str, dict[str, Key]] = {
    "meta": {"name": S("", "short name of the run"), "description": S("", "free text"),
             "source": S("", "where the parameters come from")},
    "geometry": {
        "L": F(4.0, "sheet length", 0.0, 1000.0, lo_open=True),
        "H": F(1.0, "sheet thickness", 0.0, 1000.0, lo_open=True),
        "h": F(0.1, "rod height (enters the 'moment' pressure profile only)", 0.0, 1000.0),
    },
    "material": {
        "E": F(1.0, "Young's modulus", 0.0, None, lo_open=True),
        "nu": F(0.34, "Poisson's ratio", -1.0, 0.5, lo_open=True, hi_open=True),
        "rho": F(1.0, "mass density", 0.0, None, lo_open=True),
        "eta1": F(1.41, "2D shear viscosity", 0.0, None),
        "eta2": F(1.41, "2D bulk (second) viscosity", 0.0, None),
        "viscous_form": S("deviatoric", "form of the 2D viscous stress the sheet viscosity is reduced from",
                          ("deviatoric", "full")),
    },
    "friction": {
        "law": S("hyperbolic", "local friction law (frictionfem.friction): " + plain(laws_doc()), REGISTRY),
        "mu_S": F(0.38, "static friction coefficient", 0.0, 10.0, lo_open=True),
        "mu_K": F(0.1, "kinetic friction coefficient", 0.0, 10.0),
        "v_c": F(4.81e-4, "velocity scale of the weakening", 0.0, None, lo_open=True),
    },
    "loading": {
        "P_ext": F(0.006, "mean normal pressure (F_N = P_ext*L)", 0.0, 1.0, lo_open=True),
        "V": F(2.83e-5, "rod speed", 0.0, 0.01, lo_open=True),
        "n_slip_events": I(3, "number of bulk-slip events to simulate", 1, 1000),
        "U_max": F(0.2, "stop when the rod displacement reaches U_max", 0.0, None, lo_open=True),
        "ramp_time": F(20.0, "rod velocity ramps smoothly from 0 to V over this time", 0.0, 1e6),
    },
    "oned": {
        "pressure_profile": S("uniform", "base pressure p(x): uniform P_ext; linear 2 P_ext x/L (the talk's); "
                              "moment P_ext + 12 F_T h (x - L/2)/L^3 (updated with F_T)",
                              ("uniform", "linear", "moment")),
        "n_nodes": I(201, "grid nodes along x (including both ends)", 11, 5001),
        "shear_lag": B(False, "interfacial (shear-lag) compliance between the sheet and its base layer: "
                          "k = 3G/H, c = 3 eta1/H (lets the stuck zone carry stress over ~H)"),
        "base_mass_fraction": F(1.0 / 3.0, "shear_lag only: fraction of rho*H carried by the base layer",
                                0.0, 1.0, lo_open=True, hi_open=True),
        "initial_stress": S("none", "state before the push: none (virgin, unstrained) or kinetic (the "
                            "idealised state after a bulk slip: the base holds tau = mu_K p everywhere)",
                            ("none", "kinetic")),
        "kick": F(0.0, "seed of the instability: every kick_interval, the slipping base nodes get random velocity "
                  "kicks of relative size kick*V (0 = none: the fluctuation then grows from round-off only)",
                  0.0, 10.0),
        "kick_interval": F(5.0, "time between kicks", 0.0, None, lo_open=True),
        "seed": I(0, "random seed of the kicks", 0, None),
        "eta_eff": F(None, "sheet viscosity eta' (absent: the quasi-static thickness reduction of eta1, eta2, "
                     "see docs/oned.md)", 0.0, None, optional=True),
    },
    "solver": {
        "dt_max": F(0.05, "largest time step (backward Euler adds a numerical viscosity ~ dt*E')", 0.0, 100.0,
                    lo_open=True),
        "dt_min": F(1e-7, "smallest time step", 0.0, 1.0, lo_open=True),
        "dt_event_cfl": F(0.5, "during fast slip dt <= dt_event_cfl * dx / c", 0.0, 100.0, lo_open=True),
        "rtol": F(0.05, "adaptive step: largest relative change of the slip-rate field per step", 0.0, 1.0,
                  lo_open=True, hi_open=True),
        "max_iter": I(60, "active-set/Newton iterations per step", 2, 10000),
        "max_steps": I(2_000_000, "hard limit on time steps", 1, None),
    },
    "output": {
        "dir": S("", "output folder (empty: chosen by the caller)"),
        "plots": B(True, "write plots"),
        "interface_every": I(10, "store interface fields every n-th step (and at events)", 1, 100000),
    },
}


def _checks(out: dict[str, dict]) -> list[str]:
    """Checks between keys."""
    problems = []
    g, fr, so = out["geometry"], out["friction"], out["solver"]
    if g["h"] > g["H"]:
        problems.append(f"geometry.h = {g['h']!r} is out of range; allowed: 0 <= h <= geometry.H ({g['H']!r})")
    if fr["mu_K"] > fr["mu_S"]:
        problems.append(f"friction.mu_K = {fr['mu_K']!r} is out of range; allowed: 0 <= mu_K <= friction.mu_S "
                        f"({fr['mu_S']!r})")
    if so["dt_min"] >= so["dt_max"]:
        problems.append(f"solver.dt_min = {so['dt_min']!r} is out of range; allowed: 0 < dt_min < solver.dt_max")
    if out["oned"]["pressure_profile"] == "moment":
        # p(0) = P (1 - 6 F_T h /(P L^2)) must stay > 0 up to F_T = mu_S F_N
        m = 6.0 * fr["mu_S"] * g["h"] / g["L"]
        if m >= 1.0:
            problems.append(f"oned.pressure_profile = 'moment' would make p(0) tensile before F_T reaches "
                            f"mu_S F_N (6 mu_S h / L = {m:.3g}); allowed: geometry.h < L/(6 mu_S)")
    return problems


SCHEMA = Schema(KEYS, OnedConfig, checks=_checks)
validate, load_config, apply_overrides, describe = SCHEMA.api()
