"""The one schema framework of every model's TOML configuration.

A model's ``config.py`` declares its keys, ``{section: {key: Key}}``, with the constructors
:func:`F` (float), :func:`I` (int), :func:`S` (str) and :func:`B` (bool), and wraps them in a
:class:`Schema` together with its own cross checks and its config class (a subclass of
:class:`SchemaConfig`).  The :class:`Schema` builds one frozen, validated dataclass per section
and turns the config class into a frozen dataclass of those sections; it provides everything
else once::

    validate(raw)            -> config      (every problem at once, as one ConfigError)
    load_config(path, sets)  -> config      (TOML file, then ``section.key=value`` overrides)
    apply_overrides(raw, sets), parse_override("section.key=value")
    describe()               -> the Markdown table of every key (``frictionfem keys``)
    schema(), defaults       -> machine-readable schema and nested defaults

and a config offers ``cfg.section.key``, ``cfg.get("section.key")``, ``cfg.replace(**{"a.b": v})``,
``cfg.to_dict()`` and ``cfg.to_toml()``; sections and configs are frozen, hashable and picklable,
and constructing one directly validates it too.

Every problem is reported as a :class:`ConfigError` naming the key as ``section.key``, the allowed
range or values and the offending value; unknown sections and keys are refused with the known ones
listed (and a "did you mean" hint when one is close).

Checks come in three layers: each key's own type and range (:class:`Key`); ``section_checks``, a
function per section that sees the valid keys of that section (it may fill in resolved defaults,
e.g. the block's ``geometry.h = 0.1*H``) and runs even when other sections have problems; and
``checks``, one function that sees every section's values and runs once all of them are valid.
Both return a list of problem messages; :func:`out_of_range` words the common one.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import os
import re
import reprlib
import sys
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, ClassVar, NamedTuple

import tomli_w

__all__ = ["ConfigError", "Key", "F", "I", "S", "B", "Schema", "SchemaConfig", "Section", "FieldSpec",
           "out_of_range", "compare", "plain"]


# ---------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------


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
        """Build one error from a list of problems (at least one); ``context`` prefixes it
        (e.g. the file name)."""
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


_short_repr = reprlib.Repr()
_short_repr.maxstring = 80
_short_repr.maxother = 80
_short_repr.maxlist = _short_repr.maxtuple = _short_repr.maxdict = 6
_short_repr.maxlevel = 3


def _show(value: Any) -> str:
    """Return ``"<type> <short repr>"`` for an error message."""
    return f"{type(value).__name__} {_short_repr.repr(value)}"


def _num(x: float) -> str:
    """Format a bound for a range text (``0.01``, ``1000``, ``1e-06``)."""
    return f"{x:g}"


def out_of_range(key: str, value: Any, allowed: str, context: str | None = None) -> str:
    """The message of a value out of its allowed range: ``key = value is out of range; allowed:
    allowed (context)``."""
    return f"{key} = {value!r} is out of range; allowed: {allowed}" + (f" ({context})" if context else "")


_OPS = {"<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b}


def compare(out: Mapping[str, Mapping[str, Any]], key: str, op: str, other: str) -> list[str]:
    """A cross check of two keys of the values ``out`` (``{section: {key: value}}``): no problem if
    ``key op other`` (``op``: ``<``, ``<=``, ``>``, ``>=``), else the one problem ``key = value is out
    of range; allowed: name op other (its value)``."""
    (s, k), (s2, k2) = key.split("."), other.split(".")
    a, b = out[s][k], out[s2][k2]
    return [] if _OPS[op](a, b) else [out_of_range(key, a, f"{k} {op} {other}", repr(b))]


def plain(text: str) -> str:
    """``text`` with ``|x|`` written ``abs(x)`` (a key's doc is a cell of a Markdown table)."""
    return re.sub(r"\|([^|]+)\|", r"abs(\1)", text)


# ---------------------------------------------------------------------------
# Keys
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Key:
    """One key: its kind, default, meaning and allowed values.

    ``gt``/``ge``/``lt``/``le`` bound a number; ``choices`` lists the allowed strings (any
    iterable, read when used, so a live registry such as :data:`frictionfem.friction.REGISTRY`
    stays current); ``optional`` accepts ``None`` (absent); ``allowed`` replaces the generated
    range text (for ranges that depend on other keys, checked by the model's cross checks);
    ``default_text`` is how the docs show the default; ``pathlike`` accepts an ``os.PathLike``
    for a string key.
    """

    kind: str  # "float" | "int" | "str" | "bool"
    default: Any
    doc: str
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: Any = None
    optional: bool = False
    allowed: str | None = None
    default_text: str | None = None
    pathlike: bool = False

    @property
    def options(self) -> tuple[str, ...] | None:
        """The allowed strings, or None (any string)."""
        return None if self.choices is None else tuple(self.choices)

    def allowed_text(self, name: str) -> str:
        """Return the human-readable allowed range / values of key ``name``."""
        if self.allowed is not None:
            return self.allowed
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            options = self.options
            return ("one of " + ", ".join(f'"{c}"' for c in options)) if options else "any string"
        lo = hi = ""
        if self.gt is not None:
            lo = f"{_num(self.gt)} < "
        elif self.ge is not None:
            lo = f"{_num(self.ge)} <= "
        if self.lt is not None:
            hi = f" < {_num(self.lt)}"
        elif self.le is not None:
            hi = f" <= {_num(self.le)}"
        if lo and not hi:  # one-sided: "E > 0" reads better than "0 < E"
            op = ">" if self.gt is not None else ">="
            text = f"{name} {op} {_num(self.gt if self.gt is not None else self.ge)}"
        else:
            text = f"{lo}{name}{hi}" if (lo or hi) else "any finite number"
        if self.kind == "int":
            text += " (integer)"
        return text

    @property
    def type_text(self) -> str:
        """Type name for the docs."""
        return f"{self.kind} (optional)" if self.optional else self.kind

    @property
    def default_doc(self) -> str:
        """The default as the docs show it (TOML spelling)."""
        value = self.default
        if self.default_text is not None:
            return self.default_text
        if value is None:
            return "absent"
        if isinstance(value, bool):
            return "true" if value else "false"
        if isinstance(value, str):
            return '""' if value == "" else f'"{value}"'
        return repr(value)

    def check(self, section: str, name: str, value: Any) -> Any:
        """Type-check, coerce and range-check one value.

        Returns the coerced value (``float``/``int``/``str``/``bool`` or
        ``None`` for an absent optional key).  Raises :class:`ConfigError`
        naming ``section.name`` on failure.
        """
        key = f"{section}.{name}"
        allowed = self.allowed_text(name)
        if value is None and self.optional:
            return None
        if self.kind in ("float", "int") and isinstance(value, bool):
            raise ConfigError(
                f"{key} must be {'a number' if self.kind == 'float' else 'an integer'}, got {_show(value)} "
                f"(booleans are not accepted as numbers); allowed: {allowed}"
            )
        if self.kind == "float":
            if not isinstance(value, numbers.Real):
                raise ConfigError(f"{key} must be a number (float), got {_show(value)}; allowed: {allowed}")
            try:
                x = float(value)
            except (OverflowError, ValueError, TypeError):
                raise ConfigError(
                    f"{key} = {_short_repr.repr(value)} cannot be represented as a float; allowed: {allowed}"
                ) from None
            if not math.isfinite(x):
                raise ConfigError(f"{key} must be a finite number, got {x!r}; allowed: {allowed}")
            return self._in_range(key, x, allowed)
        if self.kind == "int":
            if not isinstance(value, numbers.Integral):
                hint = " (non-integer types, including integral floats such as 3.0, are refused)"
                raise ConfigError(
                    f"{key} must be an integer, got {_show(value)}"
                    f"{hint if isinstance(value, numbers.Real) else ''}; allowed: {allowed}"
                )
            return self._in_range(key, int(value), allowed)
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{key} must be a boolean, got {_show(value)}; allowed: {allowed}")
            return bool(value)
        # str
        if self.pathlike and isinstance(value, os.PathLike):
            value = os.fspath(value)
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be a string, got {_show(value)}; allowed: {allowed}")
        s = str(value)
        options = self.options
        if options is not None and s not in options:
            near = difflib.get_close_matches(s, options, n=1)
            hint = f' (did you mean "{near[0]}"?)' if near else ""
            raise ConfigError(f"{key} = {_short_repr.repr(s)} is not allowed{hint}; allowed: {allowed}")
        return s

    def _in_range(self, key: str, x: float, allowed: str) -> float:
        ok = (
            (self.gt is None or x > self.gt)
            and (self.ge is None or x >= self.ge)
            and (self.lt is None or x < self.lt)
            and (self.le is None or x <= self.le)
        )
        if not ok:
            raise ConfigError(out_of_range(key, x, allowed))
        return x


def _bounds(lo, hi, lo_open, hi_open) -> dict:
    return {"gt" if lo_open else "ge": lo, "lt" if hi_open else "le": hi}


def F(default, doc, lo=None, hi=None, lo_open=False, hi_open=False, optional=False, **kw) -> Key:
    """A float key in ``[lo, hi]`` (``lo_open``/``hi_open``: strict bounds; None: unbounded)."""
    return Key("float", default, doc, optional=optional, **_bounds(lo, hi, lo_open, hi_open), **kw)


def I(default, doc, lo=None, hi=None, **kw) -> Key:  # noqa: E743
    """An integer key in ``[lo, hi]``."""
    return Key("int", default, doc, ge=lo, le=hi, **kw)


def S(default, doc, choices=None, **kw) -> Key:
    """A string key, one of ``choices`` (None: any string)."""
    return Key("str", default, doc, choices=choices, **kw)


def B(default, doc) -> Key:
    """A boolean key."""
    return Key("bool", default, doc)


class FieldSpec(NamedTuple):
    """Schema entry of one key, as returned by :meth:`Schema.schema`: its type (``"float"``,
    ``"float (optional)"``, ...), default, meaning and allowed range or values in words."""

    type: str
    default: Any
    description: str
    allowed: str


# ---------------------------------------------------------------------------
# Sections and configs
# ---------------------------------------------------------------------------


class Section:
    """Base of the section dataclasses a :class:`Schema` builds: validated on construction
    (every key, then the section's own cross check), frozen."""

    SECTION: ClassVar[str] = ""
    _check: ClassVar[Callable[[dict], list[str]] | None] = None

    def __post_init__(self) -> None:
        problems: list[str] = []
        clean: dict[str, Any] = {}
        for f in fields(self):  # type: ignore[arg-type]
            try:
                clean[f.name] = f.metadata["spec"].check(self.SECTION, f.name, getattr(self, f.name))
            except ConfigError as exc:
                problems.append(str(exc))
        if type(self)._check is not None:
            problems.extend(type(self)._check(clean))
        if problems:
            raise ConfigError.from_problems(problems)
        for name, value in clean.items():
            object.__setattr__(self, name, value)

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """Names of the keys of this section, in schema order."""
        return tuple(f.name for f in fields(cls))  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        """Return this section as a plain ``{key: value}`` dict (absent optional keys as None)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]


class SchemaConfig:
    """Base of a model's validated configuration (made a frozen dataclass of its sections by
    its :class:`Schema`): ``cfg.section.key``, :meth:`get`, :meth:`replace`, :meth:`to_dict`,
    :meth:`to_toml`.  Construct it with the model's ``validate`` or ``load_config``; direct
    construction from section instances is validated too."""

    _schema: ClassVar[Schema]

    def __post_init__(self) -> None:
        problems: list[str] = []
        for name, cls in self._schema.classes.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                problems.append(f"section [{name}] must be a {cls.__name__} instance, got {_show(value)}")
        if not problems and self._schema.checks is not None:
            problems += self._schema.checks({name: getattr(self, name).to_dict() for name in self._schema})
        if problems:
            raise ConfigError.from_problems(problems)

    def get(self, dotted_key: str) -> Any:
        """Return the value of ``"section.key"`` (or a section for ``"section"``); ConfigError if
        the key is malformed or unknown."""
        if isinstance(dotted_key, str) and dotted_key in self._schema:
            return getattr(self, dotted_key)
        section, key = self._schema.split_dotted(dotted_key, f"key {_short_repr.repr(dotted_key)}")
        return getattr(getattr(self, section), key)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Return a nested ``{section: {key: value}}`` dict of every key (absent optional keys are
        left out): TOML-compatible, and ``validate(cfg.to_dict()) == cfg``."""
        return {s: {k: v for k, v in getattr(self, s).to_dict().items() if v is not None} for s in self._schema}

    def to_toml(self) -> str:
        """Return the configuration as TOML text."""
        return tomli_w.dumps(self.to_dict())

    def replace(self, **changes: Any) -> SchemaConfig:
        """Return a re-validated copy with ``"section.key": value`` changes, e.g.
        ``cfg.replace(**{"friction.mu_K": 0.2})``.  Values are taken as Python values (strings are
        *not* parsed as TOML); ``None`` makes an optional key absent (re-resolved if the model
        resolves it)."""
        raw = self.to_dict()
        for dotted, value in changes.items():
            section, key = self._schema.split_dotted(dotted, f"replace() key {_short_repr.repr(dotted)}")
            raw[section][key] = value
        return self._schema.validate(raw)


def _section_doc(section: str, keys: Mapping[str, Key]) -> str:
    lines = [f"``[{section}]`` (validated on construction).", "", "Attributes", "----------"]
    for name, spec in keys.items():
        lines += [f"{name} : {spec.type_text}", f"    {spec.doc}; allowed: {spec.allowed_text(name)}."]
    return "\n".join(lines)


class Schema(dict):
    """A model's schema: ``{section: {key: Key}}`` (a dict, in file order) and everything built
    from it.

    Parameters
    ----------
    sections : dict
        ``{section: {key: Key}}``.
    config : type
        The model's config class, a subclass of :class:`SchemaConfig` defined in its module; it
        becomes a frozen dataclass with one field per section.
    section_checks : dict, optional
        ``{section: check(values) -> problems}``, run on construction of a section with its valid
        keys (``values`` may be completed in place, e.g. resolved defaults).
    checks : callable, optional
        ``checks({section: {key: value}}) -> problems``, run once every section is valid.

    The section classes (``Geometry`` for ``[geometry]``, ...) are set in the config's module
    (so that they pickle) and listed in :attr:`classes`.
    """

    def __init__(self, sections: Mapping[str, Mapping[str, Key]], config: type[SchemaConfig], *,
                 section_checks: Mapping[str, Callable[[dict], list[str]]] | None = None,
                 checks: Callable[[dict[str, dict]], list[str]] | None = None):
        super().__init__({s: dict(keys) for s, keys in sections.items()})
        self.checks = checks
        module = sys.modules[config.__module__]
        classes = {}
        section_checks = section_checks or {}
        for s, keys in self.items():
            name = s.title().replace("_", "")
            check = section_checks.get(s)
            cls = dataclasses.make_dataclass(
                name, [(k, Any, field(default=spec.default, metadata={"spec": spec})) for k, spec in keys.items()],
                bases=(Section,), frozen=True,
                namespace={"SECTION": s, "_check": None if check is None else staticmethod(check),
                           "__doc__": _section_doc(s, keys)})
            cls.__module__ = config.__module__
            existing = getattr(module, name, None)  # a section class of an earlier import may be replaced
            if existing is not None and not (isinstance(existing, type) and issubclass(existing, Section)):
                raise RuntimeError(f"{config.__module__}.{name} exists already: cannot name the section [{s}]")
            setattr(module, name, cls)
            classes[s] = cls
        #: section name -> section dataclass, in file order
        self.classes: Mapping[str, type[Section]] = MappingProxyType(classes)
        #: nested defaults ``{section: {key: default}}`` (None: absent, or resolved by a check)
        self.defaults: Mapping[str, Mapping[str, Any]] = MappingProxyType(
            {s: MappingProxyType({k: spec.default for k, spec in keys.items()}) for s, keys in self.items()})
        config._schema = self
        config.__annotations__ = {s: classes[s] for s in self}
        for s, cls in classes.items():
            setattr(config, s, field(default_factory=cls))
        self.config = dataclass(frozen=True)(config)

    def api(self) -> tuple[Callable, Callable, Callable, Callable]:
        """``(validate, load_config, apply_overrides, describe)``, a model module's functions."""
        return self.validate, self.load_config, self.apply_overrides, self.describe

    # -- docs -----------------------------------------------------------------

    def schema(self) -> dict[str, FieldSpec]:
        """``{"section.key": FieldSpec(type, default, description, allowed)}`` in file order."""
        return {f"{s}.{k}": FieldSpec(spec.type_text, spec.default, spec.doc, spec.allowed_text(k))
                for s, keys in self.items() for k, spec in keys.items()}

    def describe(self) -> str:
        """Markdown table of every key: ``key | type | default | allowed | meaning``."""

        def cell(text: str) -> str:
            return text.replace("|", "\\|").replace("\n", " ")

        lines = ["| key | type | default | allowed | meaning |", "|---|---|---|---|---|"]
        for s, keys in self.items():
            for k, spec in keys.items():
                row = (f"`{s}.{k}`", spec.type_text, f"`{spec.default_doc}`", spec.allowed_text(k), spec.doc)
                lines.append("| " + " | ".join(cell(x) for x in row) + " |")
        return "\n".join(lines) + "\n"

    # -- validation -----------------------------------------------------------

    def _unknown_section(self, section: str, origin: str = "") -> str:
        near = [s for s in self if s == section.lower()] or difflib.get_close_matches(section, list(self), n=1)
        hint = f" (did you mean [{near[0]}]?)" if near else ""
        return f"{origin}unknown section [{section}]{hint}; known sections: {', '.join(self)}"

    def _unknown_key(self, section: str, key: str, origin: str = "") -> str:
        known = list(self[section])
        near = [k for k in known if k.lower() == key.lower()] or difflib.get_close_matches(key, known, n=1)
        hint = f" (did you mean {section}.{near[0]}?)" if near else ""
        return f"{origin}unknown key {section}.{key}{hint}; known keys in [{section}]: {', '.join(known)}"

    def split_dotted(self, dotted: Any, origin: str) -> tuple[str, str]:
        """Split and check ``"section.key"``; ``origin`` describes it in messages."""
        if not isinstance(dotted, str):
            raise ConfigError(f"{origin}: expected a 'section.key' string, got {_show(dotted)}")
        parts = dotted.strip().split(".")
        if len(parts) != 2 or not parts[0].strip() or not parts[1].strip():
            raise ConfigError(f"{origin}: malformed key, expected 'section.key'")
        section, key = parts[0].strip(), parts[1].strip()
        if section not in self:
            raise ConfigError(self._unknown_section(section, f"{origin}: "))
        if key not in self[section]:
            raise ConfigError(self._unknown_key(section, key, f"{origin}: "))
        return section, key

    def validate(self, raw: Mapping[str, Any]) -> SchemaConfig:
        """Validate a raw nested dict ``{section: {key: value}}`` (as read from TOML).

        Missing sections and keys take their defaults.  Integers are accepted where floats are
        expected (and converted); booleans are never accepted as numbers; integer keys accept
        integers only.  Raises :class:`ConfigError` listing every problem found (unknown
        sections/keys, wrong types, out-of-range values, then the cross checks), each naming the
        key as ``section.key``, the allowed range and the offending value.
        """
        if not isinstance(raw, Mapping):
            raise ConfigError(f"configuration must be a table of sections (a mapping), got {_show(raw)}")
        problems: list[str] = []
        sections: dict[str, Section] = {}
        for section, body in raw.items():
            if not isinstance(section, str):
                problems.append(f"section names must be strings, got {_show(section)}")
                continue
            if section not in self:
                problems.append(self._unknown_section(section))
                continue
            if not isinstance(body, Mapping):
                problems.append(f"section [{section}] must be a table, got {_show(body)}; "
                                f"known keys in [{section}]: {', '.join(self[section])}")
                continue
            kwargs: dict[str, Any] = {}
            for key, value in body.items():
                if not isinstance(key, str):
                    problems.append(f"keys in [{section}] must be strings, got {_show(key)}")
                elif key not in self[section]:
                    problems.append(self._unknown_key(section, key))
                else:
                    kwargs[key] = value
            try:
                sections[section] = self.classes[section](**kwargs)
            except ConfigError as exc:
                problems.extend(exc.problems)
        if problems:
            raise ConfigError.from_problems(problems)
        return self.config(**sections)  # the cross-section checks

    # -- overrides and files --------------------------------------------------

    def parse_override(self, text: str) -> tuple[str, str, Any]:
        """Parse one ``"section.key=value"`` override (the CLI's ``--set``) into
        ``(section, key, value)``.

        The value is parsed as a TOML value; if that fails (or the key is a string key and the
        TOML value is not a string) the stripped raw text is used as a string.  Raises
        :class:`ConfigError` if the override has no ``=``, no ``section.key`` form, or names an
        unknown section or key; the value itself is checked later by :meth:`validate`.
        """
        if not isinstance(text, str):
            raise ConfigError(f"override must be a 'section.key=value' string, got {_show(text)}")
        origin = f"override {_short_repr.repr(text)}"
        if "=" not in text:
            raise ConfigError(f"{origin}: malformed, expected 'section.key=value'")
        dotted, value_text = text.split("=", 1)
        section, key = self.split_dotted(dotted, origin)
        s = value_text.strip()
        try:
            parsed = tomllib.loads("v = " + s)
        except tomllib.TOMLDecodeError:
            return section, key, s
        if set(parsed) != {"v"}:  # e.g. "1\nother = 2": not a single value
            return section, key, s
        value = parsed["v"]
        if self[section][key].kind == "str" and not isinstance(value, str):
            value = s  # e.g. meta.name=2024 or meta.name=true stays a string
        return section, key, value

    def apply_overrides(self, raw: Mapping[str, Any],
                        overrides: Iterable[str] | Mapping[str, Any] | None) -> dict[str, Any]:
        """Return a copy of ``raw`` (not modified) with overrides applied, not yet validated.

        ``overrides``: ``"section.key=value"`` strings (see :meth:`parse_override`) or a
        ``{"section.key": value}`` dict whose values are used as given; later entries win.
        Raises :class:`ConfigError` for a malformed override or an unknown key.
        """
        if not isinstance(raw, Mapping):
            raise ConfigError(f"configuration must be a table of sections (a mapping), got {_show(raw)}")
        out: dict[Any, Any] = {s: (dict(b) if isinstance(b, Mapping) else b) for s, b in raw.items()}
        if overrides is None:
            return out
        if isinstance(overrides, Mapping):
            items = [(*self.split_dotted(dotted, f"override key {_short_repr.repr(dotted)}"), value)
                     for dotted, value in overrides.items()]
        elif isinstance(overrides, (str, bytes)) or not isinstance(overrides, Iterable):
            raise ConfigError("overrides must be a list of 'section.key=value' strings or a "
                              f"{{'section.key': value}} dict, got {_show(overrides)}")
        else:
            items = [self.parse_override(text) for text in overrides]
        for section, key, value in items:
            body = out.setdefault(section, {})
            if not isinstance(body, dict):
                raise ConfigError(f"cannot apply override of {section}.{key}: section [{section}] is not a table "
                                  f"(got {_show(body)})")
            body[key] = value
        return out

    def load_config(self, path: str | os.PathLike[str],
                    overrides: Iterable[str] | Mapping[str, Any] | None = None) -> SchemaConfig:
        """Read a TOML file, apply overrides (``["section.key=value", ...]``, the CLI's ``--set``,
        or ``{"section.key": value}``) and validate.

        Overrides are applied before validation, so resolved defaults follow overridden keys.
        Raises :class:`ConfigError` if the file is missing or unreadable (the message names the
        path), on a TOML syntax error (with the parser's message), a malformed override, or an
        invalid configuration (the message names the path and the keys).
        """
        try:
            p = Path(path)
        except TypeError:
            raise ConfigError(f"config path must be a string or path-like, got {_show(path)}") from None
        try:
            data = p.read_bytes()
        except FileNotFoundError:
            raise ConfigError(f"config file not found: {p}") from None
        except IsADirectoryError:
            raise ConfigError(f"config path is a directory, not a file: {p}") from None
        except OSError as exc:
            raise ConfigError(f"cannot read config file {p}: {exc.strerror or exc}") from None
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{p}: not valid UTF-8 text ({exc})") from None
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: TOML syntax error: {exc}") from None
        raw = self.apply_overrides(raw, overrides)
        try:
            return self.validate(raw)
        except ConfigError as exc:
            raise ConfigError(f"{p}: {exc}", exc.problems) from None
