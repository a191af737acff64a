"""A small schema framework for the TOML configs of the secondary models (1D sheet, GW).

A model declares ``SCHEMA = {section: {key: Key}}`` with the constructors :func:`F` (float),
:func:`I` (int), :func:`S` (str) and :func:`B` (bool); :func:`check_sections` validates a raw
``{section: {key: value}}`` table against it (unknown sections and keys, types and ranges, every
problem reported with ``section.key`` and the allowed range); the model adds its cross-field
checks and wraps the result in a :class:`SchemaConfig`.  The block model's richer schema lives in
:mod:`frictionfem.config`; both raise the same :class:`frictionfem.config.ConfigError`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import tomli_w

from collections.abc import Iterable


class ConfigError(ValueError):
    """A configuration was refused.

    Parameters
    ----------
    message : str
        Human-readable message.  It names the offending key as
        ``section.key``, the allowed range or values and the offending value.
    problems : sequence of str, optional
        The individual problems when several were found at once; defaults to
        ``(message,)``.

    Attributes
    ----------
    problems : tuple of str
        One entry per problem found.
    """

    def __init__(self, message: str, problems: Iterable[str] | None = None):
        super().__init__(message)
        self.problems: tuple[str, ...] = tuple(problems) if problems else (message,)

    @classmethod
    def from_problems(cls, problems: Iterable[str], context: str | None = None) -> ConfigError:
        """Build one error from a list of problems.

        Parameters
        ----------
        problems : iterable of str
            Problem messages (at least one).
        context : str, optional
            Prefix such as the file name.

        Returns
        -------
        ConfigError
        """
        problems = tuple(problems)
        if len(problems) == 1:
            message = problems[0]
        else:
            message = f"invalid configuration ({len(problems)} problems):\n" + "\n".join(
                f"  - {p}" for p in problems
            )
        if context:
            message = f"{context}: {message}"
        return cls(message, problems)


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


class Section:
    """Attribute access to one validated section."""

    def __init__(self, d: dict):
        self.__dict__.update(d)

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    def __eq__(self, other):
        return isinstance(other, Section) and self.__dict__ == other.__dict__


class SchemaConfig:
    """A validated configuration: ``cfg.section.key``; ``to_dict()``, ``to_toml()``, ``replace()``.
    Subclasses set ``validator`` (a function raw dict → config)."""

    validator: Callable[[dict], "SchemaConfig"]

    def __init__(self, data: dict[str, dict]):
        self._data = data
        for s, d in data.items():
            setattr(self, s, Section(d))

    def to_dict(self) -> dict:
        return {s: {k: v for k, v in d.items() if v is not None} for s, d in self._data.items()}

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def replace(self, **changes) -> "SchemaConfig":
        raw = self.to_dict()
        for dotted, v in changes.items():
            s, k = dotted.split(".")
            raw.setdefault(s, {})[k] = v
        return type(self).validator(raw)

    def __eq__(self, other):
        return type(other) is type(self) and self.to_dict() == other.to_dict()


def check_sections(raw: dict, schema: dict[str, dict[str, Key]]) -> tuple[dict[str, dict], list[str]]:
    """Validate every section and key of ``raw``; returns (values with defaults, problems)."""
    problems: list[str] = []
    out: dict[str, dict] = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"configuration must be a table of sections, got {type(raw).__name__}")
    for s in raw:
        if s not in schema:
            problems.append(f"unknown section [{s}]; known sections: {', '.join(schema)}")
        elif not isinstance(raw[s], dict):
            problems.append(f"section [{s}] must be a table")
    for s, keys in schema.items():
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
    return out, problems


def parse_value(text: str, spec: Key):
    """A ``--set`` value as TOML (strings stay text for str keys)."""
    s = text.strip()
    try:
        v = tomllib.loads("v = " + s)["v"]
    except tomllib.TOMLDecodeError:
        return s
    if spec.kind == "str" and not isinstance(v, str):
        return s
    return v


def apply_overrides(raw: dict, sets: list[str] | None, schema: dict[str, dict[str, Key]]) -> dict:
    """Apply ``section.key=value`` overrides to a copy of ``raw``; unknown keys are refused."""
    raw = {s: dict(b) if isinstance(b, dict) else b for s, b in raw.items()}
    for text in sets or []:
        if "=" not in text:
            raise ConfigError(f"override {text!r}: malformed, expected 'section.key=value'")
        dotted, val = text.split("=", 1)
        parts = dotted.strip().split(".")
        if len(parts) != 2 or parts[0] not in schema or parts[1] not in schema[parts[0]]:
            if len(parts) == 2 and parts[0] in schema:
                raise ConfigError(f"override {text!r}: unknown key {dotted.strip()}; known keys in "
                                  f"[{parts[0]}]: {', '.join(schema[parts[0]])}")
            raise ConfigError(f"override {text!r}: unknown key {dotted.strip()!r}; known sections: "
                              f"{', '.join(schema)}")
        s, k = parts
        raw.setdefault(s, {})[k] = parse_value(val, schema[s][k])
    return raw


def load(path, sets: list[str] | None, schema: dict[str, dict[str, Key]], validate: Callable[[dict], Any]):
    """Read a TOML file, apply overrides and validate (errors name the file)."""
    p = Path(path)
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: TOML syntax error: {e}") from None
    raw = apply_overrides(raw, sets, schema)
    try:
        return validate(raw)
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}", e.problems) from None


def describe(schema: dict[str, dict[str, Key]]) -> str:
    """Markdown table of every key."""
    lines = ["| key | type | default | allowed | meaning |", "|---|---|---|---|---|"]
    for s, keys in schema.items():
        for k, spec in keys.items():
            lines.append(f"| `{s}.{k}` | {spec.kind} | `{spec.default!r}` | {spec.allowed(k)} | {spec.doc} |")
    return "\n".join(lines) + "\n"
