"""Configuration of the 1D effective sheet model: a small validated schema of its own.

Sections (every key optional, defaults below; unknown sections/keys and out-of-range values
are refused with a :class:`frictionfem.config.ConfigError` naming ``section.key`` and the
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

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

from ..config import ConfigError  # shared error type
from ..friction import LAWS

__all__ = ["ConfigError", "OnedConfig", "SCHEMA", "validate", "load_config", "describe"]


@dataclass(frozen=True)
class Key:
    kind: str                      # float | int | str | bool
    default: Any
    doc: str
    lo: float | None = None        # bounds
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None
    optional: bool = False         # None allowed

    def allowed(self, name: str) -> str:
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            return ("one of " + ", ".join(f'"{c}"' for c in self.choices)) if self.choices else "any string"
        lo = "" if self.lo is None else f"{self.lo:g} {'<' if self.lo_open else '<='} "
        hi = "" if self.hi is None else f" {'<' if self.hi_open else '<='} {self.hi:g}"
        txt = f"{lo}{name}{hi}" if (lo or hi) else "any finite number"
        if self.optional:
            txt += " (or absent)"
        return txt + (" (integer)" if self.kind == "int" else "")

    def check(self, key: str, name: str, v: Any) -> Any:
        allowed = self.allowed(name)
        if v is None and self.optional:
            return None
        if self.kind in ("float", "int"):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"{key} must be a number, got {type(v).__name__} {v!r}; allowed: {allowed}")
            if self.kind == "int" and not isinstance(v, int):
                raise ConfigError(f"{key} must be an integer, got {v!r}; allowed: {allowed}")
            x = int(v) if self.kind == "int" else float(v)
            if not math.isfinite(x):
                raise ConfigError(f"{key} must be finite, got {x!r}; allowed: {allowed}")
            bad = ((self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo))
                   or (self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi)))
            if bad:
                raise ConfigError(f"{key} = {x!r} is out of range; allowed: {allowed}")
            return x
        if self.kind == "bool":
            if not isinstance(v, bool):
                raise ConfigError(f"{key} must be a boolean, got {v!r}; allowed: {allowed}")
            return v
        if not isinstance(v, str):
            raise ConfigError(f"{key} must be a string, got {type(v).__name__} {v!r}; allowed: {allowed}")
        if self.choices and v not in self.choices:
            raise ConfigError(f"{key} = {v!r} is not allowed; allowed: {allowed}")
        return v


def F(default, doc, lo=None, hi=None, lo_open=False, hi_open=False, optional=False):
    return Key("float", default, doc, lo, hi, lo_open, hi_open, optional=optional)


def I(default, doc, lo=None, hi=None):  # noqa: E743
    return Key("int", default, doc, lo, hi)


def S(default, doc, choices=None):
    return Key("str", default, doc, choices=choices)


def B(default, doc):
    return Key("bool", default, doc)


SCHEMA: dict[str, dict[str, Key]] = {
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
        "law": S("hyperbolic", "local friction law (frictionfem.friction)", LAWS),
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


class _NS:
    """Attribute access to one validated section."""

    def __init__(self, d: dict):
        self.__dict__.update(d)

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    def __eq__(self, other):
        return isinstance(other, _NS) and self.__dict__ == other.__dict__


class OnedConfig:
    """A validated 1D configuration: ``cfg.loading.P_ext`` etc.; ``cfg.to_toml()``."""

    def __init__(self, data: dict[str, dict]):
        self._data = data
        for s, d in data.items():
            setattr(self, s, _NS(d))

    def to_dict(self) -> dict:
        return {s: {k: v for k, v in d.items() if v is not None} for s, d in self._data.items()}

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def replace(self, **changes) -> "OnedConfig":
        raw = self.to_dict()
        for dotted, v in changes.items():
            s, k = dotted.split(".")
            raw.setdefault(s, {})[k] = v
        return validate(raw)

    def __eq__(self, other):
        return isinstance(other, OnedConfig) and self.to_dict() == other.to_dict()


def validate(raw: dict) -> OnedConfig:
    """Validate ``{section: {key: value}}``; raises ConfigError listing every problem."""
    problems: list[str] = []
    out: dict[str, dict] = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"configuration must be a table of sections, got {type(raw).__name__}")
    for s in raw:
        if s not in SCHEMA:
            problems.append(f"unknown section [{s}]; known sections: {', '.join(SCHEMA)}")
        elif not isinstance(raw[s], dict):
            problems.append(f"section [{s}] must be a table")
    for s, keys in SCHEMA.items():
        body = raw.get(s, {}) if isinstance(raw.get(s, {}), dict) else {}
        for k in body:
            if k not in keys:
                problems.append(f"unknown key {s}.{k}; known keys in [{s}]: {', '.join(keys)}")
        d = {}
        for k, spec in keys.items():
            try:
                d[k] = spec.check(f"{s}.{k}", k, body.get(k, spec.default))
            except ConfigError as e:
                problems.append(str(e))
        out[s] = d
    if not problems:  # cross-field checks
        g, fr, so, ld = out["geometry"], out["friction"], out["solver"], out["loading"]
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
        _ = ld
    if problems:
        raise ConfigError.from_problems(problems)
    return OnedConfig(out)


def _parse_value(text: str, spec: Key):
    s = text.strip()
    try:
        v = tomllib.loads("v = " + s)["v"]
    except tomllib.TOMLDecodeError:
        return s
    if spec.kind == "str" and not isinstance(v, str):
        return s
    return v


def apply_overrides(raw: dict, sets: list[str] | None) -> dict:
    raw = {s: dict(b) if isinstance(b, dict) else b for s, b in raw.items()}
    for text in sets or []:
        if "=" not in text:
            raise ConfigError(f"override {text!r}: malformed, expected 'section.key=value'")
        dotted, val = text.split("=", 1)
        parts = dotted.strip().split(".")
        if len(parts) != 2 or parts[0] not in SCHEMA or parts[1] not in SCHEMA[parts[0]]:
            if len(parts) == 2 and parts[0] in SCHEMA:
                raise ConfigError(f"override {text!r}: unknown key {dotted.strip()}; known keys in "
                                  f"[{parts[0]}]: {', '.join(SCHEMA[parts[0]])}")
            raise ConfigError(f"override {text!r}: unknown key {dotted.strip()!r}; known sections: "
                              f"{', '.join(SCHEMA)}")
        s, k = parts
        raw.setdefault(s, {})[k] = _parse_value(val, SCHEMA[s][k])
    return raw


def load_config(path, sets: list[str] | None = None) -> OnedConfig:
    """Read a TOML file, apply ``section.key=value`` overrides and validate."""
    p = Path(path)
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: TOML syntax error: {e}") from None
    raw = apply_overrides(raw, sets)
    try:
        return validate(raw)
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}", e.problems) from None


def describe() -> str:
    """Markdown table of every key."""
    lines = ["| key | type | default | allowed | meaning |", "|---|---|---|---|---|"]
    for s, keys in SCHEMA.items():
        for k, spec in keys.items():
            lines.append(f"| `{s}.{k}` | {spec.kind} | `{spec.default!r}` | {spec.allowed(k)} | {spec.doc} |")
    return "\n".join(lines) + "\n"
