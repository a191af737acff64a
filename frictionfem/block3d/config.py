"""Configuration of the 3D block model: its schema on :mod:`frictionfem.schema`.

A 3D run is described by a TOML file with ``[meta] model = "block3d"`` (the key that makes
``frictionfem run`` choose this model) and the sections ``[geometry]`` (L, W, H, h, rod_band,
plane_strain), ``[material]``, ``[friction]``, ``[loading]``, ``[mesh]``, ``[solver]`` and
``[output]``.  The keys shared with the 2D block (:mod:`frictionfem.block.config`) mean the
same; unknown sections and keys, wrong types and values out of range are refused with a
:class:`~frictionfem.schema.ConfigError` naming the key, before anything is computed.

Units as in 2D: lengths in H, stresses in E, velocities in √(E/ρ), times in H√(ρ/E);
forces are totals (not per unit depth), so F_N = P_ext·L·W.

Example
-------
>>> cfg = validate({"meta": {"model": "block3d"}, "geometry": {"W": 1.0}})
>>> cfg.geometry.W, cfg.geometry.plane_strain
(1.0, False)
>>> validate(cfg.to_dict()) == cfg
True
"""

from __future__ import annotations

from typing import Any

from ..block.config import KEYS as KEYS_2D
from ..block.config import SECTION_CHECKS, _load
from ..schema import B, ConfigError, F, I, S, Schema, SchemaConfig, out_of_range

__all__ = ["ConfigError", "Config", "SCHEMA", "SECTIONS", "DEFAULTS", "MODEL", "schema", "describe", "validate",
           "load_config", "apply_overrides", "parse_override"]

#: the value of ``meta.model`` that selects this model
MODEL = "block3d"

_SOLVER_KEYS = ("scheme", "theta", "dt_max", "dt_min", "adaptive", "resolve_fronts", "accuracy", "front_steps", "rtol",
                "friction_tol", "max_iter", "blas_threads", "max_steps")

KEYS = {
    "meta": {
        "model": S(MODEL, "the model: 'block3d' (this 3D block; ``frictionfem run`` dispatches on it)", (MODEL,)),
        **KEYS_2D["meta"],
    },
    "geometry": {
        "L": F(1.0, "block length (x, the push direction)", 0.0, 1000.0, lo_open=True),
        "W": F(2.0, "block width (y)", 0.0, 1000.0, lo_open=True),
        "H": F(1.0, "block height (z)", 0.0, 1000.0, lo_open=True),
        "h": KEYS_2D["geometry"]["h"],
        "rod_band": F(0.05, "half-width of the band of trailing-face nodes around h pushed by the rod, across the "
                      "whole width (0 = the single nearest row)", 0.0, allowed="0 <= rod_band <= geometry.H"),
        "plane_strain": B(False, "hold u_y = 0 everywhere (the plane-strain limit of the 2D block)"),
    },
    "material": {k: v for k, v in KEYS_2D["material"].items() if k not in ("viscous_form", "plane")} | {
        "viscous_form": S("deviatoric", "form of the viscous stress: 'deviatoric' (lambda_v = eta2 - (2/3) eta1, "
                          "the d = 3 deviator) or 'full' (lambda_v = eta2)", ("deviatoric", "full")),
    },
    "friction": dict(KEYS_2D["friction"]),
    "loading": {k: v for k, v in KEYS_2D["loading"].items() if k != "wave_check"},
    "mesh": {
        "element_size": F(0.1, "target element size (cubes)", 0.0, lo_open=True,
                          allowed="0 < element_size <= min(geometry.H/2, geometry.L/2, geometry.W/2)"),
    },
    "solver": {k: KEYS_2D["solver"][k] for k in _SOLVER_KEYS},
    "output": {
        "dir": KEYS_2D["output"]["dir"],
        "vtk": KEYS_2D["output"]["vtk"],
        "vtk_interval": KEYS_2D["output"]["vtk_interval"],
        "plots": KEYS_2D["output"]["plots"],
        "history_every": KEYS_2D["output"]["history_every"],
    },
}


def _config(c: dict[str, dict[str, Any]]) -> list[str]:
    """Between sections: the load within linear theory, the mesh within the block."""
    g, problems = c["geometry"], _load(c)
    es = c["mesh"]["element_size"]
    bound = min(g["H"] / 2.0, g["L"] / 2.0, g["W"] / 2.0)
    if es > bound:
        problems.append(out_of_range("mesh.element_size", es,
                                     "0 < element_size <= min(geometry.H/2, geometry.L/2, geometry.W/2)",
                                     f"= {bound!r} with geometry.H = {g['H']!r}, geometry.L = {g['L']!r}, "
                                     f"geometry.W = {g['W']!r}"))
    return problems


class Config(SchemaConfig):
    """A validated 3D block configuration: ``cfg.geometry.W``, ``cfg.get("friction.mu_K")``,
    ``cfg.replace(**{"geometry.W": 1.0})``, ``cfg.to_toml()``; construct it with :func:`validate`
    or :func:`load_config`."""


# the checks within geometry, friction and solver are the 2D block's
SCHEMA = Schema(KEYS, Config, section_checks=SECTION_CHECKS, checks=_config)

#: section name -> section dataclass, in file order; read-only nested defaults ``{section: {key: default}}``
SECTIONS, DEFAULTS = SCHEMA.classes, SCHEMA.defaults
validate, load_config, apply_overrides, parse_override, describe, schema = (
    SCHEMA.validate, SCHEMA.load_config, SCHEMA.apply_overrides, SCHEMA.parse_override, SCHEMA.describe,
    SCHEMA.schema)
