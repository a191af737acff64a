"""Configuration of the Greenwood–Williamson (multi-asperity) model: a small validated schema.

Sections (every key optional; unknown sections/keys and out-of-range values are refused with a
:class:`frictionfem.config.ConfigError` naming ``section.key`` and the allowed range, before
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

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

from ..config import ConfigError

__all__ = ["ConfigError", "GWConfig", "SCHEMA", "validate", "load_config", "apply_overrides", "describe"]


@dataclass(frozen=True)
class Key:
    kind: str
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None
    optional: bool = False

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
            if ((self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo))
                    or (self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi))):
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


def _F(default, doc, lo=None, hi=None, lo_open=False, hi_open=False, optional=False):
    return Key("float", default, doc, lo, hi, lo_open, hi_open, optional=optional)


def _I(default, doc, lo=None, hi=None):
    return Key("int", default, doc, lo, hi)


def _S(default, doc, choices=None):
    return Key("str", default, doc, choices=choices)


def _B(default, doc):
    return Key("bool", default, doc)


SCHEMA: dict[str, dict[str, Key]] = {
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


class _NS:
    def __init__(self, d: dict):
        self.__dict__.update(d)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class GWConfig:
    """A validated GW configuration: ``cfg.surface.sigma1`` etc.; ``cfg.to_toml()``."""

    def __init__(self, data: dict[str, dict]):
        self._data = data
        for s, d in data.items():
            setattr(self, s, _NS(d))

    def to_dict(self) -> dict:
        return {s: {k: v for k, v in d.items() if v is not None} for s, d in self._data.items()}

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def __eq__(self, other):
        return isinstance(other, GWConfig) and self.to_dict() == other.to_dict()


def validate(raw: dict) -> GWConfig:
    """Validate ``{section: {key: value}}``; raises ConfigError listing every problem."""
    if not isinstance(raw, dict):
        raise ConfigError(f"configuration must be a table of sections, got {type(raw).__name__}")
    problems: list[str] = []
    out: dict[str, dict] = {}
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
    if not problems:
        sw = out["sweep"]
        if sw["h_max"] <= sw["h_min"]:
            problems.append(f"sweep.h_max = {sw['h_max']!r} is out of range; allowed: h_max > sweep.h_min "
                            f"({sw['h_min']!r})")
        if out["montecarlo"]["enabled"] and out["surface"]["distribution"] != "gaussian":
            problems.append("montecarlo.enabled = true is not allowed with surface.distribution = "
                            "'exponential'; allowed: surface.distribution = 'gaussian'")
        if out["radii"]["s_lnR"] > 0 and out["surface"]["distribution"] != "gaussian":
            problems.append("radii.s_lnR > 0 is not allowed with surface.distribution = 'exponential'; "
                            "allowed: radii.s_lnR = 0")
        if out["radii"]["s_lnR"] > 0 and (out["junction"]["alpha"] != 1.0 or out["junction"]["beta"] != 1.5):
            problems.append("radii.s_lnR > 0 needs Hertz exponents; allowed: junction.alpha = 1, junction.beta = 1.5")
    if problems:
        raise ConfigError.from_problems(problems)
    return GWConfig(out)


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
    """Apply ``section.key=value`` overrides (values parsed as TOML) to a raw config copy."""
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


def load_config(path, sets: list[str] | None = None) -> GWConfig:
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
