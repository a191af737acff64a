"""Configuration of the 2D block model: its schema on :mod:`frictionfem.schema`.

A run of the block model is described by a TOML file with the sections
``[meta]``, ``[geometry]``, ``[material]``, ``[friction]``, ``[loading]``,
``[mesh]``, ``[solver]``, ``[output]`` and ``[fronts]``.  Every section and every key is
optional; missing entries take their defaults.  Unknown sections and keys,
values of the wrong type and values out of range are refused with a
:class:`~frictionfem.schema.ConfigError` whose message names the key as ``section.key``, the
allowed range or values, and the offending value.

Units are dimensionless: lengths in units of the block height scale ``H``,
stresses in units of Young's modulus ``E``, velocities in units of
``sqrt(E/rho)`` and times in units of ``H*sqrt(rho/E)``.

Example
-------
>>> cfg = validate({"friction": {"mu_K": 0.2}})
>>> cfg.friction.mu_K
0.2
>>> cfg.geometry.h            # resolved default 0.1*H
0.1
>>> validate(cfg.to_dict()) == cfg
True

The full table of keys is produced by :func:`describe`; the machine-readable
schema by :func:`schema`.  ``friction.law`` is any law of the registry
:data:`frictionfem.friction.REGISTRY`.
"""

from __future__ import annotations

from typing import Any

from ..friction import REGISTRY, laws_doc
from ..schema import B, ConfigError, F, FieldSpec, I, S, Schema, SchemaConfig, out_of_range, plain

__all__ = ["ConfigError", "Meta", "Geometry", "Material", "Friction", "Loading", "Mesh", "Solver", "Output",
           "Fronts", "Config", "SCHEMA", "SECTIONS", "DEFAULTS", "FieldSpec", "schema", "describe", "validate",
           "load_config", "apply_overrides", "parse_override"]

KEYS = {
    "meta": {
        "name": S("", "short name of the run"),
        "description": S("", "free-text description of the run"),
        "source": S("", "where the parameters come from (paper, figure, experiment)"),
    },
    "geometry": {
        "L": F(4.0, "block length", 0.0, 1000.0, lo_open=True),
        "H": F(1.0, "block height", 0.0, 1000.0, lo_open=True),
        # None means "resolve to 0.1*H" (geometry check); always a float in a Config
        "h": F(None, "rod height on the trailing face x=0 (absent: 0.1*H)", 0.0, optional=True,
               allowed="0 <= h <= geometry.H", default_text="0.1*H"),
        "rod_band": F(0.05, "half-width of the band of trailing-face nodes around h pushed by the rod (0 = the "
                      "single nearest node; a point load makes F_T(U) mesh dependent, a band does not)", 0.0,
                      allowed="0 <= rod_band <= geometry.H"),
    },
    "material": {
        "E": F(1.0, "Young's modulus", 0.0, lo_open=True),
        "nu": F(0.34, "Poisson's ratio", -1.0, 0.5, lo_open=True, hi_open=True),
        "rho": F(1.0, "mass density", 0.0, lo_open=True),
        "eta1": F(1.41, "shear viscosity", 0.0),
        "eta2": F(1.41, "bulk (second) viscosity", 0.0),
        "viscous_form": S("deviatoric", "form of the viscous stress: 'deviatoric' (lambda_v = eta2 - eta1, the d = 2 "
                           "deviator), 'deviatoric3d' (lambda_v = eta2 - (2/3) eta1, the d = 3 deviator: the plane-strain "
                           "limit of the 3D block) or 'full' (lambda_v = eta2)", ("deviatoric", "deviatoric3d", "full")),
        "plane": S("strain", "plane strain or plane stress", ("strain", "stress")),
    },
    "friction": {
        "law": S("hyperbolic", "local friction law mu(v) (frictionfem.friction): " + plain(laws_doc()), REGISTRY),
        "mu_S": F(0.38, "static friction coefficient", 0.0, 10.0, lo_open=True),
        "mu_K": F(0.1, "kinetic friction coefficient", 0.0, allowed="0 <= mu_K <= friction.mu_S"),
        "v_c": F(4.81e-4, "characteristic slip velocity of the friction law", 0.0, lo_open=True),
        "contact": S("unilateral", "base contact: 'unilateral' lets a base node lift off where u_z = 0 would need "
                     "tension; 'bilateral' keeps u_z = 0 everywhere and stops the run with a message if the pressure "
                     "turns tensile", ("unilateral", "bilateral")),
    },
    "loading": {
        "P_ext": F(0.006, "external normal pressure on the top face", 0.0, lo_open=True,
                   allowed="0 < P_ext <= 0.1*material.E"),
        "V": F(2.83e-5, "rod speed", 0.0, 0.01, lo_open=True),
        "n_slip_events": I(3, "number of slip events to simulate", 1, 1000),
        "U_max": F(0.2, "stop pushing when the rod displacement reaches U_max", 0.0, lo_open=True),
        "ramp_time": F(20.0, "rod velocity ramps smoothly from 0 to V over this time", 0.0),
        "preload_time": F(20.0, "P_ext is ramped on over this time, before the push", 0.0, lo_open=True),
        "wave_check": S("warn", "action when the loading is too fast compared with the wave speed",
                        ("warn", "error", "off")),
    },
    "mesh": {
        "element_size": F(0.025, "target element size", 0.0, lo_open=True,
                          allowed="0 < element_size <= min(geometry.H/4, geometry.L/2)"),
        "z_growth": F(None, "graded mesh: ratio of successive element heights above mesh.z_fine (1: uniform; the "
                      "elements along x and in the base layer stay element_size; absent: chosen by "
                      "solver.accuracy, graded at element sizes <= 0.0375 under 'converged', else uniform)", 1.0, 1.5,
                      optional=True, default_text="by solver.accuracy"),
        "z_fine": F(0.3, "graded mesh: height of the base layer meshed uniformly at element_size, in H", 0.0,
                    lo_open=True, allowed="geometry.h + geometry.rod_band <= z_fine <= geometry.H when z_growth > 1"),
        "max_aspect": F(8.0, "graded mesh: largest nominal element height, in units of element_size (the rows above "
                        "z_fine are then rescaled together to end at H, by at most 1.5x)", 1.0),
    },
    "solver": {
        "integrator": S("implicit", "time integrator", ("implicit", "explicit")),
        "scheme": S("bdf2", "implicit scheme: 'bdf2' (second order, L-stable, default) or 'theta' (the θ-method "
                    "with solver.theta)", ("bdf2", "theta")),
        "theta": F(0.75, "theta-method parameter (implicit; 0.5 = trapezoidal, 1 = backward Euler)", 0.5, 1.0),
        "dt_max": F(2.0, "largest time step", 0.0, lo_open=True),
        "dt_min": F(1e-6, "smallest time step", 0.0, lo_open=True, allowed="0 < dt_min < solver.dt_max"),
        "adaptive": B(True, "implicit: adapt the step (false = every step is solver.dt_max, no step control: a "
                      "reference run)"),
        "resolve_fronts": B(False, "implicit: cap the step at dt_front (a quarter of one element's shear-wave "
                            "transit time), ~10x more steps: mu_M converged in the time step at P_ext = 0.006 "
                            "(H/20, H/40), not at H/20, P_ext = 0.012 (docs/results/speed_accuracy.md, 'A step cap in time units')"),
        "accuracy": S("converged", "implicit: 'converged' steps as finely as mu_M needs to be converged in the time "
                      "step (a rule by element size: adaptive at >= H/10, dt <= 0.03 at H/20, dt <= 5 dt_front and a "
                      "mesh graded in height at H/40; frictionfem.block.accuracy) or 'survey' (the adaptive controller "
                      "alone on the mesh as given: fewer steps, a measured bias of a few per cent, for exploring)",
                      ("converged", "survey")),
        "front_steps": F(None, "implicit: cap the step at front_steps x dt_front (dt_front: a quarter of one element's "
                         "shear-wave transit time; resolve_fronts = true is a cap of 1; absent: chosen by "
                         "solver.accuracy)", 0.0, 64.0, lo_open=True, optional=True, default_text="by solver.accuracy"),
        "rtol": F(5e-4, "adaptive step tolerance (F_T/F_N may change by rtol·mu_S per step)", 0.0, 1.0,
                  lo_open=True, hi_open=True),
        "friction_tol": F(1e-10, "stick/slip solve tolerance", 0.0, 1e-2, lo_open=True, hi_open=True),
        "max_iter": I(100, "maximum stick/slip iterations per step", 1, 10000),
        "blas_threads": I(1, "BLAS threads inside a run (small dense products: 1 is fastest)", 1, 256),
        "cfl": F(0.5, "explicit: fraction of the stable time step", 0.0, 1.0, lo_open=True),
        "max_steps": I(5_000_000, "hard limit on the number of time steps", 1),
    },
    "output": {
        "dir": S("", "output directory (empty = chosen by the caller)", pathlike=True),
        "vtk": B(True, "write VTK snapshots"),
        "vtk_interval": F(10.0, "time between VTK snapshots", 0.0, lo_open=True),
        "vtk_compression": S("zlib", "compression of the VTK snapshots: 'zlib' (smaller files) or 'none' (about 7x "
                             "faster to write)", ("zlib", "none")),
        "plots": B(True, "produce plots"),
        "history_every": I(1, "record every n-th step in the history", 1),
        "xt_every": I(1, "record the base x-t arrays (interface.npz) every n-th recorded step (and at every event)",
                      1),
        "xt_max_mb": F(256.0, "memory cap of the x-t arrays: past it every other row (not at an event) is dropped "
                       "and the stride doubled", 0.0, lo_open=True),
    },
    "fronts": {
        "threshold": F(1e-6, "slip speed above which a base node counts as unstuck for the rupture-front tip, in "
                       "sqrt(E/rho)", 0.0, lo_open=True),
        "smoothing": F(0.25, "window over which the front speed v_f(x) is smoothed, in H", 0.0, lo_open=True,
                       allowed="smoothing >= mesh.element_size"),
    },
}


# ---------------------------------------------------------------------------
# Cross checks
# ---------------------------------------------------------------------------


# the checks below are shared with the 3D block (frictionfem.block3d.config)


def _geometry(v: dict[str, Any]) -> list[str]:
    """h (absent: 0.1*H) and rod_band at most H."""
    if "H" not in v:
        return []
    H, problems = v["H"], []
    if "h" in v:
        if v["h"] is None:
            v["h"] = 0.1 * H
        if v["h"] > H:
            problems.append(out_of_range("geometry.h", v["h"], "0 <= h <= geometry.H", f"geometry.H = {H!r}"))
    if "rod_band" in v and v["rod_band"] > H:
        problems.append(out_of_range("geometry.rod_band", v["rod_band"], "0 <= rod_band <= geometry.H",
                                     f"geometry.H = {H!r}"))
    return problems


def _friction(v: dict[str, Any]) -> list[str]:
    if "mu_S" in v and "mu_K" in v and v["mu_K"] > v["mu_S"]:
        return [out_of_range("friction.mu_K", v["mu_K"], "0 <= mu_K <= friction.mu_S",
                             f"friction.mu_S = {v['mu_S']!r}")]
    return []


def _solver(v: dict[str, Any]) -> list[str]:
    if "dt_min" in v and "dt_max" in v and not v["dt_min"] < v["dt_max"]:
        return [out_of_range("solver.dt_min", v["dt_min"], "0 < dt_min < solver.dt_max",
                             f"solver.dt_max = {v['dt_max']!r}")]
    return []


def _load(c: dict[str, dict[str, Any]]) -> list[str]:
    """The top pressure within linear theory: P_ext at most 0.1 E."""
    E, p = c["material"]["E"], c["loading"]["P_ext"]
    if p > 0.1 * E:
        return [out_of_range("loading.P_ext", p, "0 < P_ext <= 0.1*material.E",
                             f"0.1*material.E = {0.1 * E!r} with material.E = {E!r}; linear theory")]
    return []


def _config(c: dict[str, dict[str, Any]]) -> list[str]:
    """Checks between sections: the load within linear theory, the mesh within the block, the
    front-speed window at least one element."""
    g, problems = c["geometry"], _load(c)
    es = c["mesh"]["element_size"]
    bound = min(g["H"] / 4.0, g["L"] / 2.0)
    if es > bound:
        problems.append(out_of_range("mesh.element_size", es, "0 < element_size <= min(geometry.H/4, geometry.L/2)",
                                     f"= {bound!r} with geometry.H = {g['H']!r}, geometry.L = {g['L']!r}"))
    m = c["mesh"]
    if (m["z_growth"] or 1.0) > 1.0 and not g["h"] + g["rod_band"] <= m["z_fine"] <= g["H"]:
        problems.append(out_of_range("mesh.z_fine", m["z_fine"],
                                     "geometry.h + geometry.rod_band <= z_fine <= geometry.H when mesh.z_growth > 1",
                                     f"geometry.h + geometry.rod_band = {g['h'] + g['rod_band']!r}, "
                                     f"geometry.H = {g['H']!r}: the rod's nodes must lie in the uniform layer"))
    sm = c["fronts"]["smoothing"]
    if sm < es:
        problems.append(out_of_range("fronts.smoothing", sm, "smoothing >= mesh.element_size",
                                     f"mesh.element_size = {es!r}"))
    return problems


class Config(SchemaConfig):
    """A validated block-model configuration: ``cfg.friction.mu_K``, ``cfg.get("friction.mu_K")``,
    ``cfg.replace(**{"friction.mu_K": 0.2})``, ``cfg.to_toml()``.

    Construct it with :func:`validate` or :func:`load_config`; direct construction
    (``Config(friction=Friction(mu_K=0.2))``) is validated too.  Since ``geometry.h`` is stored
    resolved, it does not follow a :meth:`replace` of ``geometry.H``; pass ``"geometry.h": None``
    to re-resolve it to ``0.1*H``.
    """


#: the checks within a section (the 3D block's are the same)
SECTION_CHECKS = {"geometry": _geometry, "friction": _friction, "solver": _solver}
SCHEMA = Schema(KEYS, Config, section_checks=SECTION_CHECKS, checks=_config)

#: section name -> section dataclass, in file order
SECTIONS = SCHEMA.classes
Meta, Geometry, Material, Friction, Loading, Mesh, Solver, Output, Fronts = SECTIONS.values()
#: read-only nested defaults ``{section: {key: default}}``; ``geometry.h`` is None here, meaning
#: "resolved to 0.1*geometry.H" by :func:`validate`
DEFAULTS = SCHEMA.defaults

validate = SCHEMA.validate
load_config = SCHEMA.load_config
apply_overrides = SCHEMA.apply_overrides
parse_override = SCHEMA.parse_override
describe = SCHEMA.describe
schema = SCHEMA.schema
