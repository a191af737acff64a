"""Run configuration: schema, validation and TOML input/output.

A run of the block model is described by a TOML file with the sections
``[meta]``, ``[geometry]``, ``[material]``, ``[friction]``, ``[loading]``,
``[mesh]``, ``[solver]`` and ``[output]``.  Every section and every key is
optional; missing entries take their defaults.  Unknown sections and keys,
values of the wrong type and values out of range are refused with a
:class:`ConfigError` whose message names the key as ``section.key``, the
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
schema by :func:`schema`.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import os
import reprlib
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar, NamedTuple

import tomli_w

from ..friction import LAWS
from ..schema import ConfigError

__all__ = [
    "ConfigError",
    "Meta",
    "Geometry",
    "Material",
    "Friction",
    "Loading",
    "Mesh",
    "Solver",
    "Output",
    "Fronts",
    "Config",
    "SECTIONS",
    "DEFAULTS",
    "FieldSpec",
    "schema",
    "describe",
    "validate",
    "load_config",
    "apply_overrides",
    "parse_override",
]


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


# ---------------------------------------------------------------------------
# Field specifications
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Spec:
    """Internal description of one key (kept in the dataclass field metadata)."""

    kind: str  # "float" | "int" | "str" | "bool"
    doc: str
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple[str, ...] | None = None
    optional: bool = False  # None accepted (means "resolve the default")
    allowed: str | None = None  # explicit range text (cross-field ranges)
    default_text: str | None = None  # how the default is shown in the docs
    pathlike: bool = False  # os.PathLike accepted and converted to str

    def allowed_text(self, name: str) -> str:
        """Return the human-readable allowed range / values of key ``name``."""
        if self.allowed is not None:
            return self.allowed
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            if self.choices:
                return "one of " + ", ".join(f'"{c}"' for c in self.choices)
            return "any string"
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
        if self.kind == "float":
            if isinstance(value, bool):
                raise ConfigError(
                    f"{key} must be a number, got {_show(value)} (booleans are not "
                    f"accepted as numbers); allowed: {allowed}"
                )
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
            self._check_range(key, x, allowed)
            return x
        if self.kind == "int":
            if isinstance(value, bool):
                raise ConfigError(
                    f"{key} must be an integer, got {_show(value)} (booleans are not "
                    f"accepted as numbers); allowed: {allowed}"
                )
            if not isinstance(value, numbers.Integral):
                hint = " (non-integer types, including integral floats such as 3.0, are refused)"
                raise ConfigError(
                    f"{key} must be an integer, got {_show(value)}"
                    f"{hint if isinstance(value, numbers.Real) else ''}; allowed: {allowed}"
                )
            n = int(value)
            self._check_range(key, n, allowed)
            return n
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
        if self.choices is not None and s not in self.choices:
            near = difflib.get_close_matches(s, self.choices, n=1)
            hint = f' (did you mean "{near[0]}"?)' if near else ""
            raise ConfigError(f"{key} = {_short_repr.repr(s)} is not allowed{hint}; allowed: {allowed}")
        return s

    def _check_range(self, key: str, x: float, allowed: str) -> None:
        ok = (
            (self.gt is None or x > self.gt)
            and (self.ge is None or x >= self.ge)
            and (self.lt is None or x < self.lt)
            and (self.le is None or x <= self.le)
        )
        if not ok:
            raise ConfigError(f"{key} = {x!r} is out of range; allowed: {allowed}")


def _float(default: float | None, doc: str, **kw: Any) -> Any:
    return field(default=default, metadata={"spec": _Spec("float", doc, **kw)})


def _int(default: int, doc: str, **kw: Any) -> Any:
    return field(default=default, metadata={"spec": _Spec("int", doc, **kw)})


def _str(default: str, doc: str, **kw: Any) -> Any:
    return field(default=default, metadata={"spec": _Spec("str", doc, **kw)})


def _bool(default: bool, doc: str) -> Any:
    return field(default=default, metadata={"spec": _Spec("bool", doc)})


class _Section:
    """Mix-in validating a section dataclass on construction.

    Subclasses are frozen dataclasses whose fields carry a ``_Spec`` in their
    metadata; they may override :meth:`_cross_check` for checks between keys
    of the same section.
    """

    SECTION: ClassVar[str] = ""

    def __post_init__(self) -> None:
        problems: list[str] = []
        clean: dict[str, Any] = {}
        for f in fields(self):  # type: ignore[arg-type]
            spec: _Spec = f.metadata["spec"]
            try:
                clean[f.name] = spec.check(self.SECTION, f.name, getattr(self, f.name))
            except ConfigError as exc:
                problems.append(str(exc))
        problems.extend(self._cross_check(clean))
        if problems:
            raise ConfigError.from_problems(problems)
        for name, value in clean.items():
            object.__setattr__(self, name, value)

    @classmethod
    def _cross_check(cls, values: dict[str, Any]) -> list[str]:
        """Check keys against each other; ``values`` holds the valid keys only.

        May fill in resolved defaults in ``values``.  Returns problem messages.
        """
        return []

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """Names of the keys of this section, in schema order."""
        return tuple(f.name for f in fields(cls))  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        """Return this section as a plain ``{key: value}`` dict."""
        return {f.name: getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]


def _upper_bound_problem(key: str, value: float, allowed: str, bound_text: str, ok: bool) -> list[str]:
    if ok:
        return []
    return [f"{key} = {value!r} is out of range; allowed: {allowed} ({bound_text})"]


# ---------------------------------------------------------------------------
# Sections
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Meta(_Section):
    """``[meta]``: free-text information about the run (not used by the solver).

    Attributes
    ----------
    name : str
        Short name of the run.
    description : str
        Free-text description.
    source : str
        Where the parameters come from (paper, figure, experiment).
    """

    SECTION: ClassVar[str] = "meta"

    name: str = _str("", "short name of the run")
    description: str = _str("", "free-text description of the run")
    source: str = _str("", "where the parameters come from (paper, figure, experiment)")


@dataclass(frozen=True)
class Geometry(_Section):
    """``[geometry]``: the rectangular block ``[0, L] x [0, H]`` and the rod.

    Attributes
    ----------
    L : float
        Block length, ``0 < L <= 1000``.
    H : float
        Block height, ``0 < H <= 1000``.
    h : float
        Rod height on the trailing face ``x = 0``, ``0 <= h <= H``.  When
        absent (``None``) it resolves to ``0.1*H``; after construction it is
        always a float.
    rod_band : float
        Half-width of the band of trailing-face nodes around ``h`` pushed by
        the rod, ``0 <= rod_band <= H`` (0 = the single nearest node).
    """

    SECTION: ClassVar[str] = "geometry"

    L: float = _float(4.0, "block length", gt=0.0, le=1000.0)
    H: float = _float(1.0, "block height", gt=0.0, le=1000.0)
    # ``None`` means "resolve to 0.1*H"; always a float after __post_init__.
    h: float = _float(  # type: ignore[assignment]
        None,
        "rod height on the trailing face x=0 (absent: 0.1*H)",
        ge=0.0,
        optional=True,
        allowed="0 <= h <= geometry.H",
        default_text="0.1*H",
    )
    rod_band: float = _float(
        0.05,
        "half-width of the band of trailing-face nodes around h pushed by the rod (0 = the single nearest node; "
        "a point load makes F_T(U) mesh dependent, a band does not)",
        ge=0.0,
        allowed="0 <= rod_band <= geometry.H",
    )

    @classmethod
    def _cross_check(cls, values: dict[str, Any]) -> list[str]:
        problems: list[str] = []
        if "H" not in values:
            return problems
        H = values["H"]
        if "h" in values:
            if values["h"] is None:
                values["h"] = 0.1 * H
            h = values["h"]
            problems += _upper_bound_problem(
                "geometry.h", h, "0 <= h <= geometry.H", f"geometry.H = {H!r}", h <= H
            )
        if "rod_band" in values:
            rb = values["rod_band"]
            problems += _upper_bound_problem(
                "geometry.rod_band", rb, "0 <= rod_band <= geometry.H", f"geometry.H = {H!r}", rb <= H
            )
        return problems


@dataclass(frozen=True)
class Material(_Section):
    """``[material]``: linear viscoelastic solid (Kelvin-Voigt type).

    Attributes
    ----------
    E : float
        Young's modulus, ``E > 0``.
    nu : float
        Poisson's ratio, ``-1 < nu < 0.5``.
    rho : float
        Mass density, ``rho > 0``.
    eta1 : float
        Shear viscosity, ``eta1 >= 0``.
    eta2 : float
        Bulk (second) viscosity, ``eta2 >= 0``.
    viscous_form : {"deviatoric", "full"}
        Form of the viscous stress.
    plane : {"strain", "stress"}
        Plane-strain or plane-stress reduction.
    """

    SECTION: ClassVar[str] = "material"

    E: float = _float(1.0, "Young's modulus", gt=0.0)
    nu: float = _float(0.34, "Poisson's ratio", gt=-1.0, lt=0.5)
    rho: float = _float(1.0, "mass density", gt=0.0)
    eta1: float = _float(1.41, "shear viscosity", ge=0.0)
    eta2: float = _float(1.41, "bulk (second) viscosity", ge=0.0)
    viscous_form: str = _str("deviatoric", "form of the viscous stress", choices=("deviatoric", "full"))
    plane: str = _str("strain", "plane strain or plane stress", choices=("strain", "stress"))


@dataclass(frozen=True)
class Friction(_Section):
    """``[friction]``: local friction law at the base.

    Attributes
    ----------
    law : {"hyperbolic", "exponential", "amontons"}
        Velocity dependence of the local friction coefficient.
    mu_S : float
        Static friction coefficient, ``0 < mu_S <= 10``.
    mu_K : float
        Kinetic friction coefficient, ``0 <= mu_K <= mu_S``.
    v_c : float
        Characteristic slip velocity of the law, ``v_c > 0``.
    contact : {"unilateral", "bilateral"}
        Base contact: lift-off allowed (default) or u_z = 0 everywhere (stops on tension).
    """

    SECTION: ClassVar[str] = "friction"

    law: str = _str("hyperbolic", "local friction law mu(v) (frictionfem.friction)", choices=LAWS)
    mu_S: float = _float(0.38, "static friction coefficient", gt=0.0, le=10.0)
    mu_K: float = _float(0.1, "kinetic friction coefficient", ge=0.0, allowed="0 <= mu_K <= friction.mu_S")
    v_c: float = _float(4.81e-4, "characteristic slip velocity of the friction law", gt=0.0)
    contact: str = _str(
        "unilateral",
        "base contact: 'unilateral' lets a base node lift off where u_z = 0 would need tension; "
        "'bilateral' keeps u_z = 0 everywhere and stops the run with a message if the pressure turns tensile",
        choices=("unilateral", "bilateral"),
    )

    @classmethod
    def _cross_check(cls, values: dict[str, Any]) -> list[str]:
        if "mu_S" in values and "mu_K" in values:
            return _upper_bound_problem(
                "friction.mu_K",
                values["mu_K"],
                "0 <= mu_K <= friction.mu_S",
                f"friction.mu_S = {values['mu_S']!r}",
                values["mu_K"] <= values["mu_S"],
            )
        return []


@dataclass(frozen=True)
class Loading(_Section):
    """``[loading]``: normal load and rod push.

    Attributes
    ----------
    P_ext : float
        External normal pressure on the top face, ``0 < P_ext <= 0.1*E``.
    V : float
        Rod speed, ``0 < V <= 0.01``.
    n_slip_events : int
        Number of slip events to simulate, ``1 <= n <= 1000``.
    U_max : float
        Stop pushing when the rod displacement reaches this, ``U_max > 0``.
    ramp_time : float
        The rod velocity ramps smoothly from 0 to ``V`` over this time.
    preload_time : float
        ``P_ext`` is ramped on over this time before the push.
    wave_check : {"warn", "error", "off"}
        What to do when the loading is too fast for the quasi-static regime.
    """

    SECTION: ClassVar[str] = "loading"

    P_ext: float = _float(
        0.006, "external normal pressure on the top face", gt=0.0, allowed="0 < P_ext <= 0.1*material.E"
    )
    V: float = _float(2.83e-5, "rod speed", gt=0.0, le=0.01)
    n_slip_events: int = _int(3, "number of slip events to simulate", ge=1, le=1000)
    U_max: float = _float(0.2, "stop pushing when the rod displacement reaches U_max", gt=0.0)
    ramp_time: float = _float(20.0, "rod velocity ramps smoothly from 0 to V over this time", ge=0.0)
    preload_time: float = _float(20.0, "P_ext is ramped on over this time, before the push", gt=0.0)
    wave_check: str = _str(
        "warn", "action when the loading is too fast compared with the wave speed", choices=("warn", "error", "off")
    )


@dataclass(frozen=True)
class Mesh(_Section):
    """``[mesh]``: finite-element mesh.

    Attributes
    ----------
    element_size : float
        Target element size, ``0 < element_size <= min(H/4, L/2)``.
    """

    SECTION: ClassVar[str] = "mesh"

    element_size: float = _float(
        0.025,
        "target element size",
        gt=0.0,
        allowed="0 < element_size <= min(geometry.H/4, geometry.L/2)",
    )


@dataclass(frozen=True)
class Solver(_Section):
    """``[solver]``: time integration.

    Attributes
    ----------
    integrator : {"implicit", "explicit"}
        Time integrator.
    theta : float
        Implicit theta-method parameter, ``0.5 <= theta <= 1``.
    dt_max, dt_min : float
        Bounds of the adaptive step, ``0 < dt_min < dt_max``.
    adaptive : bool
        Implicit integrator: adapt the step; ``false`` runs at the constant step ``dt_max``
        (no rejections; a plain reference for the adaptive default).
    resolve_fronts : bool
        Implicit integrator: cap the step at a quarter of the shear-wave transit time of one
        element (``dt_front``).  μ_M converged in the time step needs it at the reference
        parameters (README, "Accuracy"); about ten times more steps.
    rtol : float
        Adaptive step tolerance, ``0 < rtol < 1``.
    friction_tol : float
        Stick/slip solve tolerance, ``0 < friction_tol < 1e-2``.
    max_iter : int
        Maximum stick/slip iterations, ``1 <= max_iter <= 10000``.
    cfl : float
        Explicit integrator: fraction of the stable step, ``0 < cfl <= 1``.
    max_steps : int
        Hard limit on the number of time steps, ``>= 1``.
    """

    SECTION: ClassVar[str] = "solver"

    integrator: str = _str("implicit", "time integrator", choices=("implicit", "explicit"))
    scheme: str = _str(
        "bdf2",
        "implicit scheme: 'bdf2' (second order, L-stable, default) or 'theta' (the θ-method with solver.theta)",
        choices=("bdf2", "theta"),
    )
    theta: float = _float(0.75, "theta-method parameter (implicit; 0.5 = trapezoidal, 1 = backward Euler)", ge=0.5, le=1.0)
    dt_max: float = _float(2.0, "largest time step", gt=0.0)
    dt_min: float = _float(1e-6, "smallest time step", gt=0.0, allowed="0 < dt_min < solver.dt_max")
    adaptive: bool = _bool(
        True, "implicit: adapt the step (false = every step is solver.dt_max, no step control: a reference run)"
    )
    resolve_fronts: bool = _bool(
        False, "implicit: cap the step at dt_front (a quarter of one element's shear-wave transit time): "
        "mu_M converged in the time step, ~10x more steps"
    )
    rtol: float = _float(5e-4, "adaptive step tolerance (F_T/F_N may change by rtol·mu_S per step)", gt=0.0, lt=1.0)
    friction_tol: float = _float(1e-10, "stick/slip solve tolerance", gt=0.0, lt=1e-2)
    max_iter: int = _int(100, "maximum stick/slip iterations per step", ge=1, le=10000)
    blas_threads: int = _int(1, "BLAS threads inside a run (small dense products: 1 is fastest)", ge=1, le=256)
    cfl: float = _float(0.5, "explicit: fraction of the stable time step", gt=0.0, le=1.0)
    max_steps: int = _int(5_000_000, "hard limit on the number of time steps", ge=1)

    @classmethod
    def _cross_check(cls, values: dict[str, Any]) -> list[str]:
        if "dt_min" in values and "dt_max" in values:
            return _upper_bound_problem(
                "solver.dt_min",
                values["dt_min"],
                "0 < dt_min < solver.dt_max",
                f"solver.dt_max = {values['dt_max']!r}",
                values["dt_min"] < values["dt_max"],
            )
        return []


@dataclass(frozen=True)
class Output(_Section):
    """``[output]``: what is written and where.

    Attributes
    ----------
    dir : str
        Output directory; empty means chosen by the caller.
    vtk : bool
        Write VTK snapshots.
    vtk_interval : float
        Time between VTK snapshots, ``> 0``.
    vtk_compression : {"zlib", "none"}
        Compression of the snapshot data.
    plots : bool
        Produce plots.
    xt_every : int
        Keep every n-th recorded step in ``interface.npz`` (x-t maps grow as steps × nodes).
    xt_max_mb : float
        Memory cap of the x-t arrays, ``> 0`` (thinned by two whenever it is passed).
    history_every : int
        Record every n-th step in the history, ``>= 1``.
    """

    SECTION: ClassVar[str] = "output"

    dir: str = _str("", "output directory (empty = chosen by the caller)", pathlike=True)
    vtk: bool = _bool(True, "write VTK snapshots")
    vtk_interval: float = _float(10.0, "time between VTK snapshots", gt=0.0)
    vtk_compression: str = _str(
        "zlib", "compression of the VTK snapshots: 'zlib' (smaller files) or 'none' (about 7x faster to write)",
        choices=("zlib", "none"),
    )
    plots: bool = _bool(True, "produce plots")
    history_every: int = _int(1, "record every n-th step in the history", ge=1)
    xt_every: int = _int(
        1, "record the base x-t arrays (interface.npz) every n-th recorded step (and at every event)", ge=1
    )
    xt_max_mb: float = _float(
        256.0, "memory cap of the x-t arrays: past it every other row (not at an event) is dropped and the "
        "stride doubled", gt=0.0,
    )


@dataclass(frozen=True)
class Fronts(_Section):
    """``[fronts]``: rupture-front kinematics.

    Attributes
    ----------
    threshold : float
        Slip speed above which a base node counts as unstuck for the rupture-front tip, ``> 0``.
    smoothing : float
        Window over which the front speed v_f(x) is smoothed, ``>= mesh.element_size``.
    """

    SECTION: ClassVar[str] = "fronts"

    threshold: float = _float(
        1e-6, "slip speed above which a base node counts as unstuck for the rupture-front tip, in sqrt(E/rho)",
        gt=0.0,
    )
    smoothing: float = _float(
        0.25, "window over which the front speed v_f(x) is smoothed, in H", gt=0.0,
        allowed="smoothing >= mesh.element_size",
    )


#: Section name -> section dataclass, in file order.
SECTIONS: Mapping[str, type[_Section]] = MappingProxyType(
    {
        "meta": Meta,
        "geometry": Geometry,
        "material": Material,
        "friction": Friction,
        "loading": Loading,
        "mesh": Mesh,
        "solver": Solver,
        "output": Output,
        "fronts": Fronts,
    }
)


# ---------------------------------------------------------------------------
# Whole configuration
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Config:
    """A validated run configuration.

    Construct it with :func:`validate` or :func:`load_config`; direct
    construction (``Config(friction=Friction(mu_K=0.2))``) is validated too.

    Attributes
    ----------
    meta, geometry, material, friction, loading, mesh, solver, output
        One frozen dataclass per section.
    """

    meta: Meta = field(default_factory=Meta)
    geometry: Geometry = field(default_factory=Geometry)
    material: Material = field(default_factory=Material)
    friction: Friction = field(default_factory=Friction)
    loading: Loading = field(default_factory=Loading)
    mesh: Mesh = field(default_factory=Mesh)
    solver: Solver = field(default_factory=Solver)
    output: Output = field(default_factory=Output)
    fronts: Fronts = field(default_factory=Fronts)

    def __post_init__(self) -> None:
        problems: list[str] = []
        for name, cls in SECTIONS.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                problems.append(f"section [{name}] must be a {cls.__name__} instance, got {_show(value)}")
        if problems:
            raise ConfigError.from_problems(problems)
        g, m = self.geometry, self.material
        p = self.loading.P_ext
        problems += _upper_bound_problem(
            "loading.P_ext",
            p,
            "0 < P_ext <= 0.1*material.E",
            f"0.1*material.E = {0.1 * m.E!r} with material.E = {m.E!r}; linear theory",
            p <= 0.1 * m.E,
        )
        es = self.mesh.element_size
        bound = min(g.H / 4.0, g.L / 2.0)
        problems += _upper_bound_problem(
            "mesh.element_size",
            es,
            "0 < element_size <= min(geometry.H/4, geometry.L/2)",
            f"= {bound!r} with geometry.H = {g.H!r}, geometry.L = {g.L!r}",
            es <= bound,
        )
        sm = self.fronts.smoothing
        problems += _upper_bound_problem(
            "fronts.smoothing",
            sm,
            "smoothing >= mesh.element_size",
            f"mesh.element_size = {es!r}",
            sm >= es,
        )
        if problems:
            raise ConfigError.from_problems(problems)

    # -- access -------------------------------------------------------------

    def get(self, dotted_key: str) -> Any:
        """Return the value of ``"section.key"`` (or a section for ``"section"``).

        Parameters
        ----------
        dotted_key : str
            E.g. ``"friction.mu_K"``.

        Returns
        -------
        Any

        Raises
        ------
        ConfigError
            If the key is malformed or unknown.
        """
        if isinstance(dotted_key, str) and dotted_key in SECTIONS:
            return getattr(self, dotted_key)
        section, key = _split_dotted(dotted_key, f"key {_short_repr.repr(dotted_key)}")
        return getattr(getattr(self, section), key)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Return a nested ``{section: {key: value}}`` dict with every key filled in.

        The result contains only TOML-compatible values (``geometry.h`` is the
        resolved float) and satisfies ``validate(cfg.to_dict()) == cfg``.
        """
        return {name: getattr(self, name).to_dict() for name in SECTIONS}

    def to_toml(self) -> str:
        """Return the configuration as TOML text (every key written)."""
        return tomli_w.dumps(self.to_dict())

    def replace(self, **changes: Any) -> Config:
        """Return a re-validated copy with some keys changed.

        Parameters
        ----------
        **changes
            ``"section.key": value`` pairs, e.g.
            ``cfg.replace(**{"friction.mu_K": 0.2})``.  Values are taken as
            Python values (strings are *not* parsed as TOML).  Since
            ``geometry.h`` is stored resolved, it does not follow a change of
            ``geometry.H``; pass ``"geometry.h": None`` to re-resolve it to
            ``0.1*H``.

        Returns
        -------
        Config

        Raises
        ------
        ConfigError
            Unknown key or invalid resulting configuration.
        """
        raw = self.to_dict()
        for dotted, value in changes.items():
            section, key = _split_dotted(dotted, f"replace() key {_short_repr.repr(dotted)}")
            raw[section][key] = value
        return validate(raw)


# ---------------------------------------------------------------------------
# Schema and documentation
# ---------------------------------------------------------------------------


class FieldSpec(NamedTuple):
    """Schema entry of one key, as returned by :func:`schema`.

    Attributes
    ----------
    type : str
        ``"float"``, ``"int"``, ``"str"``, ``"bool"`` or ``"float (optional)"``.
    default : Any
        Default value (``None`` for ``geometry.h``: resolved to ``0.1*H``).
    description : str
        Meaning of the key.
    allowed : str
        Allowed range or values, in words.
    """

    type: str
    default: Any
    description: str
    allowed: str


def _specs() -> Iterable[tuple[str, str, dataclasses.Field, _Spec]]:
    for section, cls in SECTIONS.items():
        for f in fields(cls):
            yield section, f.name, f, f.metadata["spec"]


def schema() -> dict[str, FieldSpec]:
    """Return the schema: ``{"section.key": FieldSpec(type, default, description, allowed)}``.

    Keys are in file order.  Used to generate documentation.
    """
    return {
        f"{section}.{name}": FieldSpec(spec.type_text, f.default, spec.doc, spec.allowed_text(name))
        for section, name, f, spec in _specs()
    }


#: Read-only nested defaults ``{section: {key: default}}``.  ``geometry.h`` is
#: ``None`` here, meaning "resolved to 0.1*geometry.H" by :func:`validate`.
DEFAULTS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        section: MappingProxyType({f.name: f.default for f in fields(cls)})
        for section, cls in SECTIONS.items()
    }
)


def _fmt_default(value: Any, spec: _Spec) -> str:
    if spec.default_text is not None:
        return spec.default_text
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '""' if value == "" else f'"{value}"'
    return repr(value)


def describe() -> str:
    """Return a Markdown table of every key.

    Columns: ``key | type | default | allowed | meaning``, keys as
    ``section.key`` in file order.
    """

    def cell(text: str) -> str:
        return text.replace("|", "\\|").replace("\n", " ")

    lines = ["| key | type | default | allowed | meaning |", "|---|---|---|---|---|"]
    for section, name, f, spec in _specs():
        lines.append(
            "| "
            + " | ".join(
                cell(x)
                for x in (
                    f"`{section}.{name}`",
                    spec.type_text,
                    f"`{_fmt_default(f.default, spec)}`",
                    spec.allowed_text(name),
                    spec.doc,
                )
            )
            + " |"
        )
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------


def _known_keys_text(section: str) -> str:
    return ", ".join(SECTIONS[section].keys())


def _unknown_section_problem(section: str, origin: str = "") -> str:
    near = [s for s in SECTIONS if s == section.lower()]
    near = near or difflib.get_close_matches(section, list(SECTIONS), n=1)
    hint = f" (did you mean [{near[0]}]?)" if near else ""
    return f"{origin}unknown section [{section}]{hint}; known sections: {', '.join(SECTIONS)}"


def _unknown_key_problem(section: str, key: str, origin: str = "") -> str:
    known = SECTIONS[section].keys()
    near = [k for k in known if k.lower() == key.lower()]
    near = near or difflib.get_close_matches(key, known, n=1)
    hint = f" (did you mean {section}.{near[0]}?)" if near else ""
    return f"{origin}unknown key {section}.{key}{hint}; known keys in [{section}]: {_known_keys_text(section)}"


def _split_dotted(dotted: Any, origin: str) -> tuple[str, str]:
    """Split and check ``"section.key"``; ``origin`` describes it in messages."""
    if not isinstance(dotted, str):
        raise ConfigError(f"{origin}: expected a 'section.key' string, got {_show(dotted)}")
    parts = dotted.strip().split(".")
    if len(parts) != 2 or not parts[0].strip() or not parts[1].strip():
        raise ConfigError(f"{origin}: malformed key, expected 'section.key' (e.g. 'friction.mu_K')")
    section, key = parts[0].strip(), parts[1].strip()
    if section not in SECTIONS:
        raise ConfigError(_unknown_section_problem(section, f"{origin}: "))
    if key not in SECTIONS[section].keys():
        raise ConfigError(_unknown_key_problem(section, key, f"{origin}: "))
    return section, key


def validate(raw: Mapping[str, Any]) -> Config:
    """Validate a raw nested dict (as read from TOML) into a :class:`Config`.

    Parameters
    ----------
    raw : mapping
        ``{section: {key: value}}``.  Missing sections and keys take their
        defaults; ``geometry.h`` absent (or ``None``) resolves to
        ``0.1*geometry.H``.  Integers are accepted where floats are expected
        (and converted); booleans are never accepted as numbers; integer keys
        accept integers only.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        Listing every problem found (unknown sections/keys, wrong types,
        out-of-range values, then cross-field checks).  Each problem names the
        key as ``section.key``, the allowed range and the offending value.
    """
    if not isinstance(raw, Mapping):
        raise ConfigError(f"configuration must be a table of sections (a mapping), got {_show(raw)}")
    problems: list[str] = []
    sections: dict[str, _Section] = {}
    for section, body in raw.items():
        if not isinstance(section, str):
            problems.append(f"section names must be strings, got {_show(section)}")
            continue
        if section not in SECTIONS:
            problems.append(_unknown_section_problem(section))
            continue
        if not isinstance(body, Mapping):
            problems.append(
                f"section [{section}] must be a table, got {_show(body)}; "
                f"known keys in [{section}]: {_known_keys_text(section)}"
            )
            continue
        known = SECTIONS[section].keys()
        kwargs: dict[str, Any] = {}
        for key, value in body.items():
            if not isinstance(key, str):
                problems.append(f"keys in [{section}] must be strings, got {_show(key)}")
            elif key not in known:
                problems.append(_unknown_key_problem(section, key))
            else:
                kwargs[key] = value
        try:
            sections[section] = SECTIONS[section](**kwargs)
        except ConfigError as exc:
            problems.extend(exc.problems)
    if problems:
        raise ConfigError.from_problems(problems)
    return Config(**sections)  # type: ignore[arg-type]  # cross-section checks


# ---------------------------------------------------------------------------
# Overrides and files
# ---------------------------------------------------------------------------


def _parse_override_value(text: str, spec: _Spec) -> Any:
    """Parse the text of a ``--set`` value as a TOML value, else keep the string."""
    s = text.strip()
    try:
        parsed = tomllib.loads("v = " + s)
    except tomllib.TOMLDecodeError:
        return s
    if set(parsed) != {"v"}:  # e.g. "1\nother = 2": not a single value
        return s
    value = parsed["v"]
    if spec.kind == "str" and not isinstance(value, str):
        return s  # e.g. meta.name=2024 or meta.name=true stays a string
    return value


def parse_override(text: str) -> tuple[str, str, Any]:
    """Parse one ``"section.key=value"`` override (the CLI's ``--set``).

    Parameters
    ----------
    text : str
        E.g. ``"loading.P_ext=0.004"``, ``"friction.law=exponential"``,
        ``"output.vtk=false"``.  The value is parsed as a TOML value; if that
        fails (or the key is a string key and the TOML value is not a string)
        the stripped raw text is used as a string.

    Returns
    -------
    (section, key, value)

    Raises
    ------
    ConfigError
        If the override has no ``=``, no ``section.key`` form, or names an
        unknown section or key.  The value itself is checked later by
        :func:`validate`.
    """
    origin = f"override {_short_repr.repr(text)}"
    if not isinstance(text, str):
        raise ConfigError(f"override must be a 'section.key=value' string, got {_show(text)}")
    if "=" not in text:
        raise ConfigError(f"{origin}: malformed, expected 'section.key=value' (e.g. 'friction.mu_K=0.2')")
    dotted, value_text = text.split("=", 1)
    section, key = _split_dotted(dotted, origin)
    spec: _Spec = next(f.metadata["spec"] for f in fields(SECTIONS[section]) if f.name == key)
    return section, key, _parse_override_value(value_text, spec)


def apply_overrides(
    raw: Mapping[str, Any], overrides: Iterable[str] | Mapping[str, Any] | None
) -> dict[str, Any]:
    """Return a copy of ``raw`` with overrides applied (``raw`` is not modified).

    Parameters
    ----------
    raw : mapping
        Raw nested configuration, e.g. as read from TOML.
    overrides : list of str, or dict, or None
        Either ``"section.key=value"`` strings (see :func:`parse_override`) or
        a ``{"section.key": value}`` dict whose values are used as given.
        Later entries win.

    Returns
    -------
    dict
        The raw configuration with overrides applied; not yet validated.

    Raises
    ------
    ConfigError
        For a malformed override or an unknown key.
    """
    if not isinstance(raw, Mapping):
        raise ConfigError(f"configuration must be a table of sections (a mapping), got {_show(raw)}")
    out: dict[Any, Any] = {s: (dict(b) if isinstance(b, Mapping) else b) for s, b in raw.items()}
    if overrides is None:
        return out
    items: list[tuple[str, str, Any]] = []
    if isinstance(overrides, Mapping):
        for dotted, value in overrides.items():
            section, key = _split_dotted(dotted, f"override key {_short_repr.repr(dotted)}")
            items.append((section, key, value))
    elif isinstance(overrides, (str, bytes)) or not isinstance(overrides, Iterable):
        raise ConfigError(
            "overrides must be a list of 'section.key=value' strings or a "
            f"{{'section.key': value}} dict, got {_show(overrides)}"
        )
    else:
        items = [parse_override(text) for text in overrides]
    for section, key, value in items:
        body = out.setdefault(section, {})
        if not isinstance(body, dict):
            raise ConfigError(
                f"cannot apply override of {section}.{key}: section [{section}] is not a table "
                f"(got {_show(body)})"
            )
        body[key] = value
    return out


def load_config(
    path: str | os.PathLike[str], overrides: Iterable[str] | Mapping[str, Any] | None = None
) -> Config:
    """Read a TOML configuration file, apply overrides and validate it.

    Parameters
    ----------
    path : str or path-like
        The TOML file.
    overrides : list of str, or dict, optional
        ``["section.key=value", ...]`` (the CLI's ``--set``) or
        ``{"section.key": value}``; see :func:`apply_overrides`.  Overrides
        are applied before validation, so e.g. ``geometry.h`` still follows
        an overridden ``geometry.H`` when the file does not set it.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        File missing or unreadable (message names the path), TOML syntax
        error (message includes the parser's message), malformed override,
        or invalid configuration (message names the path and the keys).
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
    raw = apply_overrides(raw, overrides)
    try:
        return validate(raw)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}", exc.problems) from None
