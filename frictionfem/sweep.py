"""Load/size sweeps: many runs of one model, resumable, in parallel (joblib or dask.distributed).

A sweep file (TOML)::

    base = "models/otsuki2013_2d.toml"   # the model file every point starts from
    kind = "block"                       # "block" (2D FEM), "block3d" (3D FEM), "oned" (1D sheet) or "shear"
    out = "runs/sweeps/load"             # optional; the CLI's --out wins
    description = "free text"            # optional
    ensemble = 4                         # optional, block only: every point an ensemble of 4 runs
    perturbation = 1e-6                  # optional (default 1e-6): relative top-pressure perturbation
    ensemble_seed = 0                    # optional (default 0): member i uses default_rng(seed + i)

    [set]                                # fixed overrides (dotted keys, TOML values)
    "mesh.element_size" = 0.1

    [grid]                               # Cartesian product of the varied keys ...
    "loading.P_ext" = [0.002, 0.004, 0.008]
    "geometry.L" = [4.0, 8.0]

    # ... or an explicit list instead of [grid]:
    # [[points]]
    # "loading.P_ext" = 0.002
    # "geometry.L" = 4.0

Defaults added by the sweep unless the sweep file sets the key itself (in ``[set]``, ``[grid]``
or ``[[points]]``): for ``kind = "block"`` and ``"block3d"`` ``loading.n_slip_events = max(base value, 4)`` (so
that ``mu_M_steady`` averages >= 3 cycles) and ``output.vtk = false``; for the other kinds nothing.

``kind = "block3d"`` (the 3D block, :mod:`frictionfem.block3d`): the keys are the 3D model's; a row holds
:data:`BLOCK3D_COLUMNS` (F_N = P_ext·L·W, μ_M first and steady, the critical area A_c/(LW) of the first bulk
slip, its quasi-static analogue and that area's extent along x over L, of the first cycle and averaged over
the cycles after it (``_steady``, as ``mu_M_steady``), ``ell_c`` the front along x at that step (the 2D
ℓ_c rule row by row, in lengths; the front column of ``frictionfem fit``'s range rule) and ``ell_c_steady``,
the critical patch by the front rule (:func:`frictionfem.block3d.observables.front_rule`, from the run's
``base_maps.npz``): ``A_c_front_over_LW`` of the first bulk slip with ``_lo``/``_hi`` its least and largest
value over the rule's variants (threshold and window halved and doubled), ``_steady`` the mean over the
cycles after the first, ``ell_c_front`` (``_steady``) its front along x in lengths;
and the first bulk slip's nucleation point).
Every point's resolved configuration is validated before anything runs.

``kind = "shear"`` (the sheared granular layer, :mod:`frictionfem.granular.shear`): the keys are the
shear model's (``plate.W``, ``plate.k``, ``grains.seed``, ...) and a row holds its observables
(:data:`SHEAR_COLUMNS`: the number of slip events, β′ of the force drops and of the plate slips
with their errors, the mean and mean-peak friction force, F/W, the stick fraction).

``ensemble = N`` (block only) runs every point as an ensemble of N copies whose top pressure per
node is perturbed by a relative ``perturbation`` (:func:`frictionfem.block.run.simulate_ensemble`):
the point folder holds ``member_000/`` … and ``ensemble.json`` (written last: it marks the point
done), and a row gets :data:`ENSEMBLE_COLUMNS` (``mu_M_first_mean``, ``_std``, ``_sem``, ``_min``,
``_max``, the same of ``mu_M_steady``, ...) besides the usual columns, which then hold the ensemble
means (``mu_M_steady_stderr``: the mean over members of each member's cycle standard error, as in a
plain sweep, so fits weigh alike).  The ensemble settings are part of the point's hash.

Layout of the output folder ``DIR``::

    DIR/sweep.json                 the sweep: base, kind, set, varied keys, points (hash + params)
    DIR/points/<hash>/             one run folder per point (config.toml ... summary.json last)
    DIR/points/<hash>/failed.json  written instead when the run raised (error + traceback)
    DIR/results.csv                one row per point, rewritten atomically after each completion

A point is keyed by ``sha256(kind + "\\n" + cfg.to_toml())`` (first 16 hex digits; an ensemble
appends its size, perturbation and seed), so a rerun skips points whose ``summary.json`` (ensemble:
``ensemble.json``) exists and retries failed or unfinished ones (an unfinished ensemble keeps its
finished members).

Committed results resume a sweep on another machine: ``resume_from`` (CLI ``--resume-from CSV``, repeatable)
names earlier ``results.csv`` files (e.g. the small CSV files under ``docs/results/data/``); a point whose hash
has a row with ``status = ok`` there is taken as finished (the row is copied into ``results.csv``, not rerun).
The hash covers the point's whole resolved configuration, so a row counts only for exactly the same
configuration: a changed key or a changed default of the model reruns the point.

Python API::

    from frictionfem.sweep import load_sweep, run_sweep
    sw = load_sweep("models/sweep_load.toml")        # validates everything, computes nothing
    res = run_sweep(sw, jobs=2)                      # or scheduler="tcp://host:8786"
    res.rows                                         # list of dicts (the results.csv rows)
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import time
import tomllib
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from .schema import ConfigError
from .io import rundir

__all__ = ["Sweep", "Point", "SweepResult", "load_sweep", "sweep_from_dict", "run_sweep", "rows_from_csv",
           "point_hash", "expand_grid", "read_results", "result_columns", "RESULT_COLUMNS", "ENSEMBLE_COLUMNS", "SHEAR_COLUMNS",
           "BLOCK3D_COLUMNS",
           "KINDS"]

KINDS = ("block", "block3d", "oned", "shear")
TOP_KEYS = ("base", "kind", "out", "description", "set", "grid", "points", "ensemble", "perturbation",
            "ensemble_seed")
#: result columns after the varied parameters
RESULT_COLUMNS = ("F_N", "P_ext", "L", "mu_S", "mu_K", "mu_M_first", "mu_M_steady", "mu_M_steady_stderr",
                  "ell_c", "ell_c_two_line", "ell_c_theory", "mu_M_theory", "n_precursors", "n_slip_events",
                  "stop_reason", "status", "error", "wall_time_s", "hash", "run_dir")
#: extra columns of an ensemble sweep: statistics over the members of each point
ENSEMBLE_COLUMNS = ("ensemble_n", "perturbation",
                    "mu_M_first_mean", "mu_M_first_std", "mu_M_first_sem", "mu_M_first_min", "mu_M_first_max",
                    "mu_M_steady_mean", "mu_M_steady_std", "mu_M_steady_sem", "mu_M_steady_min", "mu_M_steady_max",
                    "n_slip_events_mean", "n_slip_events_std", "t_at_mu_M_first_mean", "t_at_mu_M_first_std")
#: result columns of a shear sweep (after the varied parameters)
SHEAR_COLUMNS = ("W", "k", "v", "n_free", "n_events", "n_events_from_stick", "stick_fraction", "stick_slip",
                 "beta_force", "beta_force_err", "beta_force_n", "beta_displacement", "beta_displacement_err",
                 "beta_displacement_n", "F_mean", "F_mean_sem", "F_max_mean", "F_max_sem", "friction_coefficient",
                 "status", "error", "wall_time_s", "hash", "run_dir")
#: result columns of a 3D block sweep (after the varied parameters)
BLOCK3D_COLUMNS = ("F_N", "P_ext", "L", "W", "H", "mu_S", "mu_K", "mu_M_first", "mu_M_steady", "mu_M_steady_stderr",
                   "A_c_over_LW", "A_c_qs_over_LW", "A_c_qs_x_extent", "A_c_qs_over_LW_steady", "A_c_qs_x_extent_steady",
                   "ell_c", "ell_c_steady", "A_c_front_over_LW", "A_c_front_over_LW_lo", "A_c_front_over_LW_hi",
                   "A_c_front_over_LW_steady", "ell_c_front", "ell_c_front_steady",
                   "nucleation_x", "nucleation_y", "n_precursors", "n_slip_events", "n_steps", "stop_reason", "status",
                   "error", "wall_time_s", "hash", "run_dir")
BLOCK_MIN_SLIP_EVENTS = 4
#: columns of results.csv that are always text
TEXT_COLUMNS = ("status", "error", "stop_reason", "hash", "run_dir")


# ---------------------------------------------------------------------------
# configs of either kind
# ---------------------------------------------------------------------------

def _validate(kind: str, raw: dict):
    if kind == "block":
        from .block.config import validate
    elif kind == "block3d":
        from .block3d.config import validate
    elif kind == "shear":
        from .granular.shear.config import validate
    else:
        from .oned.config import validate
    return validate(raw)


def _known_keys(kind: str) -> dict[str, tuple[str, ...]]:
    if kind in ("block", "block3d"):
        from dataclasses import fields
        if kind == "block":
            from .block.config import SECTIONS
        else:
            from .block3d.config import SECTIONS
        return {s: tuple(f.name for f in fields(c)) for s, c in SECTIONS.items()}
    if kind == "shear":
        from .granular.shear.config import SCHEMA
    else:
        from .oned.config import SCHEMA
    return {s: tuple(k) for s, k in SCHEMA.items()}


def _get(cfg, dotted: str):
    s, k = dotted.split(".")
    return getattr(getattr(cfg, s), k)


def _check_dotted(kind: str, dotted: Any, where: str) -> str:
    if not isinstance(dotted, str) or dotted.count(".") != 1:
        raise ConfigError(f"{where}: key {dotted!r} must be a dotted 'section.key' string "
                          "(quote it in TOML: \"loading.P_ext\" = ...)")
    s, k = dotted.split(".")
    known = _known_keys(kind)
    if s not in known:
        raise ConfigError(f"{where}: unknown key {dotted!r}: no section [{s}] in a {kind} model; "
                          f"known sections: {', '.join(known)}")
    if k not in known[s]:
        raise ConfigError(f"{where}: unknown key {dotted!r}; known keys in [{s}]: {', '.join(known[s])}")
    return dotted


def point_hash(kind: str, cfg, ensemble: tuple | None = None) -> str:
    """Key of a point: first 16 hex digits of sha256(kind + newline + resolved TOML), with
    ``ensemble = (n, perturbation, seed)`` appended as a last line for an ensemble point."""
    text = kind + "\n" + cfg.to_toml()
    if ensemble is not None:
        n, eps, seed = ensemble
        text += f"\nensemble n={int(n)} perturbation={float(eps)!r} seed={int(seed)}"
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def expand_grid(grid: Mapping[str, list]) -> list[dict]:
    """Cartesian product of ``{key: [values]}``, in key order, last key fastest."""
    keys = list(grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]


# ---------------------------------------------------------------------------
# the sweep
# ---------------------------------------------------------------------------

@dataclass
class Point:
    """One point of a sweep: the varied keys' values, its validated config and its hash.

    The point runs into ``<out>/points/<hash>/`` (:meth:`run_dir`).
    """
    params: dict                 # the varied keys -> values
    config: Any                  # the validated resolved config
    hash: str

    def run_dir(self, out: Path) -> Path:
        """The point's run folder under the sweep folder ``out``: ``out/points/<hash>``."""
        return Path(out) / "points" / self.hash


@dataclass
class Sweep:
    """A validated sweep (from :func:`load_sweep` or :func:`sweep_from_dict`): the base model, the kind,
    the fixed overrides (``[set]`` plus the defaults the sweep added) and the points.
    """
    base: Path
    kind: str
    fixed: dict                  # [set] plus the sweep defaults
    varied: list[str]
    points: list[Point]
    out: Path | None = None
    description: str = ""
    origin: str = ""
    defaults: dict = field(default_factory=dict)   # what the sweep added by default
    ensemble: tuple | None = None                  # (n, perturbation, seed) of an ensemble sweep, else None

    def to_dict(self) -> dict:
        """The sweep as written to ``sweep.json``: base, kind, description, set, defaults added, varied keys,
        the ensemble (n, perturbation, seed; null for single runs), points."""
        ens = None if self.ensemble is None else dict(zip(("n", "perturbation", "seed"), self.ensemble))
        return {"base": str(self.base), "kind": self.kind, "description": self.description, "set": self.fixed,
                "defaults_added": self.defaults, "varied": self.varied, "ensemble": ens,
                "points": [{"hash": p.hash, **p.params} for p in self.points]}


def _resolve_base(base: str, origin_dir: Path) -> Path:
    b = Path(base)
    if b.is_absolute():
        cands = [b]
    else:
        cands = [Path.cwd() / b, origin_dir / b] + [p / b for p in origin_dir.resolve().parents]
    for c in cands:
        if c.is_file():
            return c
    raise ConfigError(f"base model file {base!r} not found (looked relative to the current folder and to "
                      f"{origin_dir} and its parents)")


def sweep_from_dict(data: Mapping[str, Any], origin: str | Path = "<sweep>", base_dir: Path | None = None) -> Sweep:
    """Validate a parsed sweep file and resolve (and validate) every point's configuration.

    Parameters
    ----------
    data : mapping
        what a sweep TOML holds: ``base`` (model file), ``kind`` (``"block"``, ``"oned"`` or
        ``"shear"``), optional ``out``, ``description``, ``set`` (fixed overrides
        ``{"section.key": value}``) and either ``grid`` (``{"section.key": [values]}``, Cartesian
        product) or ``points`` (a list of ``{"section.key": value}``); block only: ``ensemble``
        (N >= 1 runs a point), ``perturbation`` (0 <= EPS < 1e-2, default 1e-6), ``ensemble_seed``
        (>= 0, default 0).
    origin : str or path
        where the data came from, for messages.
    base_dir : path or None
        folder the ``base`` path is relative to (besides the current folder).

    Returns
    -------
    Sweep
        the points with their validated configs and hashes; nothing has run.

    Raises
    ------
    ConfigError
        naming every problem at once: an unknown top-level key or kind, a missing base file, an
        unknown or invalid key or value in any point, an ensemble size or perturbation out of range.
    """
    where = str(origin)
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: a sweep file must be a TOML table")
    unknown = [k for k in data if k not in TOP_KEYS]
    if unknown:
        raise ConfigError(f"{where}: unknown top-level key(s) {', '.join(map(repr, unknown))}; "
                          f"allowed: {', '.join(TOP_KEYS)}")
    if "base" not in data or not isinstance(data["base"], str):
        raise ConfigError(f"{where}: 'base' (the model file, a string) is required")
    kind = data.get("kind", "block")
    if kind not in KINDS:
        raise ConfigError(f"{where}: kind = {kind!r} is not allowed; allowed: {', '.join(map(repr, KINDS))}")
    ensemble = _ensemble_of(data, kind, where)
    base_dir = Path(base_dir) if base_dir is not None else Path(".")
    base = _resolve_base(data["base"], base_dir)
    try:
        raw_base = tomllib.loads(base.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{base}: TOML syntax error: {e}") from None
    fixed = data.get("set", {})
    if not isinstance(fixed, Mapping):
        raise ConfigError(f"{where}: [set] must be a table of dotted keys")
    fixed = {_check_dotted(kind, k, f"{where} [set]"): v for k, v in fixed.items()}
    if "grid" in data and "points" in data:
        raise ConfigError(f"{where}: give either [grid] or [[points]], not both")
    if "grid" in data:
        grid = data["grid"]
        if not isinstance(grid, Mapping) or not grid:
            raise ConfigError(f"{where}: [grid] must be a non-empty table of dotted key = [values]")
        for k, v in grid.items():
            _check_dotted(kind, k, f"{where} [grid]")
            if not isinstance(v, list) or not v:
                raise ConfigError(f"{where} [grid]: {k!r} must be a non-empty list of values, got {v!r}")
            if k in fixed:
                raise ConfigError(f"{where}: {k!r} is both in [set] and in [grid]")
        combos = expand_grid(grid)
        varied = list(grid)
    elif "points" in data:
        pts = data["points"]
        if not isinstance(pts, list) or not pts or not all(isinstance(p, Mapping) for p in pts):
            raise ConfigError(f"{where}: [[points]] must be a non-empty array of tables")
        varied = []
        for i, p in enumerate(pts):
            for k in p:
                _check_dotted(kind, k, f"{where} [[points]] #{i + 1}")
                if k in fixed:
                    raise ConfigError(f"{where}: {k!r} is both in [set] and in [[points]] #{i + 1}")
                if k not in varied:
                    varied.append(k)
        combos = [dict(p) for p in pts]
    else:
        combos, varied = [{}], []
    # defaults of the sweep (unless set explicitly anywhere in the sweep file)
    defaults: dict = {}
    if kind in ("block", "block3d"):
        if "loading.n_slip_events" not in fixed and "loading.n_slip_events" not in varied:
            n0 = raw_base.get("loading", {}).get("n_slip_events", 3)
            defaults["loading.n_slip_events"] = max(int(n0), BLOCK_MIN_SLIP_EVENTS)
        if "output.vtk" not in fixed and "output.vtk" not in varied:
            defaults["output.vtk"] = False
    points: list[Point] = []
    seen: dict[str, int] = {}
    problems = []
    for i, combo in enumerate(combos):
        raw = {s: dict(b) if isinstance(b, dict) else b for s, b in raw_base.items()}
        for dotted, v in {**defaults, **fixed, **combo}.items():
            s, k = dotted.split(".")
            raw.setdefault(s, {})[k] = v
        try:
            cfg = _validate(kind, raw)
        except ConfigError as e:
            problems.append(f"point #{i + 1} {combo}: {e}")
            continue
        h = point_hash(kind, cfg, ensemble)
        if h in seen:
            problems.append(f"point #{i + 1} {combo} resolves to the same configuration as point #{seen[h] + 1}")
            continue
        seen[h] = i
        points.append(Point(params=combo, config=cfg, hash=h))
    if problems:
        raise ConfigError.from_problems(problems, context=where)
    out = data.get("out")
    if out is not None and not isinstance(out, str):
        raise ConfigError(f"{where}: 'out' must be a string (a folder)")
    return Sweep(base=base, kind=kind, fixed={**defaults, **fixed}, varied=varied, points=points,
                 out=Path(out) if out else None, description=str(data.get("description", "")), origin=where,
                 defaults=defaults, ensemble=ensemble)


def _ensemble_of(data: Mapping[str, Any], kind: str, where: str) -> tuple | None:
    """(n, perturbation, seed) of the top-level ``ensemble``, ``perturbation``, ``ensemble_seed``, or None."""
    from .block.run import DEFAULT_PERTURBATION, SWEEP_NAMES, check_ensemble
    given = [k for k in SWEEP_NAMES if k in data]
    if not given:
        return None
    if "ensemble" not in data:
        raise ConfigError(f"{where}: {', '.join(map(repr, given))} given without 'ensemble' (the ensemble size N, "
                          "an integer 1 <= N <= 10000)")
    if kind != "block":
        raise ConfigError(f"{where}: 'ensemble' is only for kind = 'block' (got kind = {kind!r})")
    n, eps, seed = data["ensemble"], data.get("perturbation", DEFAULT_PERTURBATION), data.get("ensemble_seed", 0)
    try:
        check_ensemble(n, eps, seed, names=SWEEP_NAMES)
    except ConfigError as e:
        raise ConfigError.from_problems(e.problems, context=where) from None
    return int(n), float(eps), int(seed)


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file (every point's configuration too); runs nothing."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"sweep file not found: {p}") from None
    except IsADirectoryError:
        raise ConfigError(f"sweep path is a directory, not a file: {p}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: TOML syntax error: {e}") from None
    sw = sweep_from_dict(data, origin=p, base_dir=p.parent)
    if sw.out is None:
        sw.out = Path("runs") / "sweeps" / p.stem
    return sw


# ---------------------------------------------------------------------------
# running one point (a module-level function: picklable for joblib/dask)
# ---------------------------------------------------------------------------

def _run_block(cfg, out: Path):
    from .block.run import simulate
    return simulate(cfg, out=out, force=True, progress=False)


def _run_block3d(cfg, out: Path):
    from .block3d.run import simulate
    return simulate(cfg, out=out, force=True, progress=False)


def _run_oned(cfg, out: Path):
    from .oned.run import run_oned
    return run_oned(cfg, out, force=True, progress=False)


def _run_shear(cfg, out: Path):
    from .granular.shear.run import run_shear
    return run_shear(cfg, out, force=True, progress=False)


def _run_block_ensemble(cfg, out: Path, ensemble: tuple):
    from .block.run import simulate_ensemble
    n, eps, seed = ensemble
    return simulate_ensemble(cfg, n, out=out, perturbation=eps, seed=seed, resume=True, progress=False)


#: kind -> callable(cfg, run_dir) that writes the run folder (summary.json last); tests may patch it
RUNNERS: dict[str, Callable] = {"block": _run_block, "block3d": _run_block3d, "oned": _run_oned, "shear": _run_shear}
#: kind -> callable(cfg, run_dir, (n, perturbation, seed)) that writes an ensemble folder (ensemble.json last)
ENSEMBLE_RUNNERS: dict[str, Callable] = {"block": _run_block_ensemble}


def done_file(ensemble) -> str:
    """The file whose presence marks a finished point: ``summary.json``, or ``ensemble.json`` for an ensemble."""
    return "summary.json" if ensemble is None else "ensemble.json"


def run_point(kind: str, toml_text: str, run_dir: str, ensemble: tuple | None = None) -> dict:
    """Run one point into ``run_dir`` (an ensemble of ``ensemble = (n, perturbation, seed)``, if given);
    never raises: returns {"status": "ok"|"failed", ...}."""
    import warnings
    rd = Path(run_dir)
    t0 = time.perf_counter()
    marker = done_file(ensemble)
    try:
        cfg = _validate(kind, tomllib.loads(toml_text))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if ensemble is None:
                RUNNERS[kind](cfg, rd)
            else:
                ENSEMBLE_RUNNERS[kind](cfg, rd, tuple(ensemble))
        if not (rd / marker).is_file():
            raise RuntimeError(f"the run returned without writing {marker}")
        (rd / "failed.json").unlink(missing_ok=True)
        return {"status": "ok", "error": "", "run_dir": str(rd)}
    except Exception as e:  # noqa: BLE001 -- a failing point must not stop the others
        err = f"{type(e).__name__}: {e}"
        try:
            rd.mkdir(parents=True, exist_ok=True)
            (rd / marker).unlink(missing_ok=True)
            rundir.write_json_atomic(rd / "failed.json", {"error": err, "traceback": traceback.format_exc(),
                                                          "wall_time_s": time.perf_counter() - t0})
        except Exception:  # noqa: BLE001
            pass
        return {"status": "failed", "error": err, "run_dir": str(rd)}


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------

def _f(x) -> float:
    try:
        return float(x) if x is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


def result_columns(sw: Sweep) -> tuple[str, ...]:
    """The result columns of a sweep's rows (after the varied keys): :data:`RESULT_COLUMNS`, plus
    :data:`ENSEMBLE_COLUMNS` for an ensemble sweep; :data:`SHEAR_COLUMNS` for ``kind = "shear"``."""
    if sw.kind == "shear":
        return SHEAR_COLUMNS
    if sw.kind == "block3d":
        return BLOCK3D_COLUMNS
    return RESULT_COLUMNS + (ENSEMBLE_COLUMNS if sw.ensemble is not None else ())


def _failed_row(row: dict, rd: Path) -> dict:
    ffile = rd / "failed.json"
    if ffile.is_file():
        try:
            fj = json.loads(ffile.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            fj = {"error": "failed (unreadable failed.json)"}
        row.update(status="failed", error=str(fj.get("error", "")).replace("\n", " "),
                   wall_time_s=_f(fj.get("wall_time_s")))
    return row


def _finished(rd: Path, name: str, row: dict):
    """The point's finished marker ``name`` (summary.json, ensemble.json) read as a dict; None when it
    is missing (the row then carries failed.json's error, if there is one) or unreadable (the row is
    marked failed)."""
    f = rd / name
    if not f.is_file():
        _failed_row(row, rd)
        return None
    try:
        return json.loads(f.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        row.update(status="failed", error=f"unreadable {name}: {e}")
        return None


def _shear_row(sw: Sweep, p: Point, rd: Path, row: dict) -> dict:
    cfg = p.config
    row.update({c: math.nan for c in SHEAR_COLUMNS})
    row.update({"W": cfg.plate.W, "k": cfg.plate.k, "v": cfg.plate.v, "hash": p.hash, "run_dir": str(rd),
                "error": "", "status": "pending"})
    s = _finished(rd, "summary.json", row)
    if s is None:
        return row
    fits = s.get("fits") or {}
    for name in ("force", "displacement"):
        f = fits.get(name) or {}
        row.update({f"beta_{name}": _f(f.get("beta")), f"beta_{name}_err": _f(f.get("err")),
                    f"beta_{name}_n": _f(f.get("n"))})
    row.update({k: _f(s.get(k)) for k in ("n_free", "n_events", "n_events_from_stick", "stick_fraction", "F_mean",
                                          "F_mean_sem", "F_max_mean", "F_max_sem", "friction_coefficient")})
    row.update(stick_slip=_f(s.get("stick_slip")), status="ok",
               wall_time_s=_f(s.get("shear_wall_s")) + _f(s.get("pack_wall_s")))
    return row


def _block3d_row(p: Point, rd: Path, row: dict) -> dict:
    cfg = p.config
    g = cfg.geometry
    row.update({c: math.nan for c in BLOCK3D_COLUMNS})
    row.update({"P_ext": cfg.loading.P_ext, "L": g.L, "W": g.W, "H": g.H, "mu_S": cfg.friction.mu_S,
                "mu_K": cfg.friction.mu_K, "F_N": cfg.loading.P_ext * g.L * g.W, "hash": p.hash, "run_dir": str(rd),
                "error": "", "stop_reason": "", "status": "pending"})
    s = _finished(rd, "summary.json", row)
    if s is None:
        return row

    def values(key, scale=1.0):
        return [_f(x) / scale for x in (s.get(key) or [])]

    def first(v):
        return v[0] if v else math.nan

    def mean(v):
        v = [x for x in v if math.isfinite(x)]
        return sum(v) / len(v) if v else math.nan
    ev = (s.get("events") or [{}])[0]
    qa, qx = values("A_c_quasi_static_over_LW"), values("A_c_quasi_static_x_extent", g.L)
    row.update({"F_N": _f(s.get("F_N")), "mu_M_first": _f(s.get("mu_M_first")), "mu_M_steady": _f(s.get("mu_M_steady")),
                "mu_M_steady_stderr": _f(s.get("mu_M_steady_stderr")), "A_c_over_LW": first(values("A_c_over_LW")),
                "A_c_qs_over_LW": first(qa), "A_c_qs_x_extent": first(qx),
                # the cycles after the first, as mu_M_steady
                "A_c_qs_over_LW_steady": mean(qa[1:]), "A_c_qs_x_extent_steady": mean(qx[1:]),
                # the front along x at the first cycle's last quasi-static step, in lengths (the front column
                # frictionfem fit reads), and its mean over the cycles after the first
                "ell_c": first(values("ell_c")), "ell_c_steady": mean(values("ell_c")[1:]),
                **_front_rule_columns(rd, cfg),
                "nucleation_x": _f(ev.get("nucleation_x")), "nucleation_y": _f(ev.get("nucleation_y")),
                "n_precursors": _f(s.get("n_precursors")), "n_slip_events": _f(s.get("n_slip_events")),
                "n_steps": _f(s.get("n_steps")), "stop_reason": str(s.get("stop_reason", "")),
                "wall_time_s": _f(s.get("wall_time_s")), "status": "ok"})
    return row


def _front_rule_columns(rd: Path, cfg) -> dict:
    """The front-rule columns of a finished 3D point, from its ``base_maps.npz`` (so that points run before the
    rule existed get them too); NaN without the maps."""
    import numpy as np
    from .block3d.observables import FRONT_RULE_VARIANTS, FRONT_SLOW, FRONT_WINDOW, front_rule_of_maps
    nan = {k: math.nan for k in ("A_c_front_over_LW", "A_c_front_over_LW_lo", "A_c_front_over_LW_hi",
                                 "A_c_front_over_LW_steady", "ell_c_front", "ell_c_front_steady")}
    f = rd / "base_maps.npz"
    if not f.is_file():
        return nan
    from .block.fronts import wave_speeds
    g, m = cfg.geometry, cfg.material
    c_s = wave_speeds(m.E, m.nu, m.rho)["c_s"]
    with np.load(f) as z:
        per = front_rule_of_maps(z, g.W, g.H, g.L, c_s, ((FRONT_SLOW, FRONT_WINDOW),) + FRONT_RULE_VARIANTS)
    if not per[0]:
        return nan
    first = [v[0][0] for v in per]
    return {"A_c_front_over_LW": first[0], "A_c_front_over_LW_lo": min(first), "A_c_front_over_LW_hi": max(first),
            "A_c_front_over_LW_steady": float(np.mean([a for a, _ in per[0][1:]])) if len(per[0]) > 1 else math.nan,
            "ell_c_front": per[0][0][1],
            "ell_c_front_steady": float(np.mean([e for _, e in per[0][1:]])) if len(per[0]) > 1 else math.nan}


def _ensemble_row(rd: Path, row: dict) -> dict:
    e = _finished(rd, "ensemble.json", row)
    if e is None:
        return row
    st = e.get("stats") or {}

    def g(q, k):
        return _f((st.get(q) or {}).get(k))
    for q in ("mu_M_first", "mu_M_steady"):
        for k in ("mean", "std", "sem", "min", "max"):
            row[f"{q}_{k}"] = g(q, k)
    for q in ("n_slip_events", "t_at_mu_M_first"):
        for k in ("mean", "std"):
            row[f"{q}_{k}"] = g(q, k)
    members = e.get("members") or []
    row.update({"ensemble_n": e.get("n", len(members)), "perturbation": _f(e.get("perturbation")),
                "mu_M_first": g("mu_M_first", "mean"), "mu_M_steady": g("mu_M_steady", "mean"),
                "mu_M_steady_stderr": g("mu_M_steady_stderr", "mean"), "ell_c": g("ell_c_first", "mean"),
                "ell_c_two_line": g("ell_c_two_line_first", "mean"), "n_precursors": g("n_precursors", "mean"),
                "n_slip_events": g("n_slip_events", "mean"), "stop_reason": ";".join(e.get("stop_reasons") or []),
                "wall_time_s": _f(e.get("wall_time_s")), "status": "ok"})
    return row


def point_row(sw: Sweep, p: Point, out: Path) -> dict:
    """The results.csv row of a point, from its run folder (status ok/failed/pending)."""
    rd = p.run_dir(out)
    cfg = p.config
    row: dict[str, Any] = {k: v for k, v in p.params.items()}
    for k in sw.varied:
        row.setdefault(k, _get(cfg, k))
    if sw.kind == "shear":
        return _shear_row(sw, p, rd, row)
    if sw.kind == "block3d":
        return _block3d_row(p, rd, row)
    row.update({c: math.nan for c in result_columns(sw)})
    row.update({"P_ext": cfg.loading.P_ext, "L": cfg.geometry.L, "mu_S": cfg.friction.mu_S,
                "mu_K": cfg.friction.mu_K, "F_N": cfg.loading.P_ext * cfg.geometry.L, "hash": p.hash,
                "run_dir": str(rd), "error": "", "stop_reason": "", "status": "pending"})
    if sw.ensemble is not None:
        return _ensemble_row(rd, row)
    s = _finished(rd, "summary.json", row)
    if s is not None:
        ell = s.get("ell_c") or []
        e2 = s.get("ell_c_two_line") or []
        row.update({
            "F_N": _f(s.get("F_N")), "mu_M_first": _f(s.get("mu_M_first")), "mu_M_steady": _f(s.get("mu_M_steady")),
            "mu_M_steady_stderr": _f(s.get("mu_M_steady_stderr")), "ell_c": _f(ell[0]) if ell else math.nan,
            "ell_c_two_line": _f(e2[0]) if e2 else math.nan, "ell_c_theory": _f(s.get("ell_c_theory")),
            "mu_M_theory": _f(s.get("mu_M_theory")), "n_precursors": len(s.get("precursors") or []),
            "n_slip_events": s.get("n_slip_events", math.nan), "stop_reason": s.get("stop_reason", ""),
            "wall_time_s": _f(s.get("wall_time_s")), "status": "ok"})
    return row


def write_results(rows: list[dict], path: Path, varied: list[str], columns=RESULT_COLUMNS) -> Path:
    """Write the rows as ``results.csv`` (atomically): the varied keys, then ``columns``."""
    cols = list(varied) + [c for c in columns if c not in varied]
    return rundir.write_csv_atomic(path, {c: [r.get(c) for r in rows] for c in cols})


def read_results(path: str | Path) -> list[dict]:
    """Read a results.csv: numbers become floats, empty cells NaN, other text stays text."""
    import csv
    rows = []
    with open(path, newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            d = {}
            for k, v in r.items():
                if k in TEXT_COLUMNS:
                    d[k] = v or ""
                    continue
                if v is None or v == "":
                    d[k] = math.nan
                    continue
                try:
                    d[k] = float(v)
                except ValueError:
                    d[k] = v
            rows.append(d)
    return rows


@dataclass
class SweepResult:
    """What :func:`run_sweep` returns: the sweep folder, the ``results.csv`` rows, and how many points
    were run, skipped (finished before), succeeded and failed, with the wall time in seconds.
    """
    out: Path
    rows: list[dict]
    n_run: int
    n_skipped: int
    n_ok: int
    n_failed: int
    wall_time_s: float
    n_from_csv: int = 0

    @property
    def results_csv(self) -> Path:
        """Path of the sweep's ``results.csv``."""
        return self.out / "results.csv"


def rows_from_csv(sw: Sweep, paths) -> dict[str, dict]:
    """The finished rows (``status = ok``) of earlier ``results.csv`` files whose hash is a point of ``sw``,
    keyed by hash (a later file wins over an earlier one).

    Raises
    ------
    ConfigError
        when a file does not exist or has no ``hash`` and ``status`` columns.
    """
    hashes = {p.hash for p in sw.points}
    found: dict[str, dict] = {}
    for path in paths:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"resume_from: {path} is not a file (a results.csv of an earlier run of this sweep)")
        rows = read_results(path)
        if rows and not {"hash", "status"} <= set(rows[0]):
            raise ConfigError(f"resume_from: {path} has no 'hash' and 'status' columns; is it a sweep's results.csv?")
        for r in rows:
            if r.get("status") == "ok" and r.get("hash") in hashes:
                found[r["hash"]] = r
    return found


def run_sweep(sweep: Sweep | str | Path, jobs: int = 1, scheduler: str | None = None, out: str | Path | None = None,
              progress: bool = True, resume_from=()) -> SweepResult:
    """Run every unfinished point of a sweep; finished points (summary.json present) are skipped.

    ``jobs`` > 1 runs points in parallel with joblib (loky processes); ``scheduler`` (an address such
    as ``tcp://127.0.0.1:8786``) submits them to a dask.distributed cluster instead.  ``results.csv``
    is rewritten atomically after every completion and at the end.

    Parameters
    ----------
    sweep : Sweep or path
        a :class:`Sweep` (:func:`sweep_from_dict`, :func:`load_sweep`) or the path of a sweep TOML.
    jobs : int
        parallel worker processes (>= 1).
    scheduler : str or None
        address of a dask.distributed scheduler; wins over ``jobs``.
    out : path or None
        sweep folder; default the sweep's ``out``.
    progress : bool
        show a progress bar of the points.
    resume_from : sequence of paths
        earlier ``results.csv`` files: a point with an ``ok`` row of the same hash there counts as finished
        (:func:`rows_from_csv`); its folder's own result wins when it has one.

    Returns
    -------
    SweepResult
        ``rows`` (one dict per point: the varied keys, ``F_N``, ``mu_M_first``, ``mu_M_steady``,
        ``ell_c``, ``ell_c_two_line``, ``status``, ``wall_time_s``, ``run_dir``, …, the columns of
        ``results.csv``) and the counts of points run, skipped, ok and failed.

    Raises
    ------
    ConfigError
        when there is no output folder or ``jobs`` is not an integer >= 1. A point that fails
        does not raise: its row has ``status = "failed"`` and ``error``, and its folder a
        ``failed.json``.
    """
    sw = load_sweep(sweep) if isinstance(sweep, (str, Path)) else sweep
    if out is not None:
        sw.out = Path(out)
    if sw.out is None:
        raise ConfigError("no output folder: give out= (or 'out' in the sweep file)")
    if not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"jobs = {jobs!r} must be an integer >= 1")
    outd = Path(sw.out)
    (outd / "points").mkdir(parents=True, exist_ok=True)
    rundir.write_json_atomic(outd / "sweep.json", sw.to_dict())
    t0 = time.perf_counter()
    seeded = rows_from_csv(sw, resume_from) if resume_from else {}
    rows = {p.hash: point_row(sw, p, outd) for p in sw.points}
    n_csv = 0
    for p in sw.points:
        if rows[p.hash]["status"] != "ok" and p.hash in seeded:
            rows[p.hash] = {**seeded[p.hash], **p.params}
            n_csv += 1
    todo = [p for p in sw.points if rows[p.hash]["status"] != "ok"]
    n_skip = len(sw.points) - len(todo)
    csv_path = outd / "results.csv"

    def flush():
        write_results([rows[p.hash] for p in sw.points], csv_path, sw.varied, result_columns(sw))

    flush()
    by_hash = {p.hash: p for p in todo}
    tasks = [(sw.kind, p.config.to_toml(), str(p.run_dir(outd)), sw.ensemble, p.hash) for p in todo]
    n_ok = n_fail = 0
    bar = None
    if progress and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), unit="point", desc=f"sweep ({n_skip} done before)", dynamic_ncols=True)

    def done(h: str, rec: dict):
        nonlocal n_ok, n_fail
        rows[h] = point_row(sw, by_hash[h], outd)
        if rec.get("status") == "failed" and rows[h]["status"] != "failed":  # e.g. failed.json unwritable
            rows[h].update(status="failed", error=rec.get("error", ""))
        if rows[h]["status"] == "ok":
            n_ok += 1
        else:
            n_fail += 1
        flush()
        if bar is not None:
            bar.update(1)
            bar.set_postfix(ok=n_ok, failed=n_fail)

    try:
        if not tasks:
            pass
        elif scheduler:
            from dask.distributed import Client, as_completed
            with Client(scheduler) as client:
                futs = {}
                for kind, text, rd, ens, h in tasks:
                    futs[client.submit(run_point, kind, text, rd, ens, key=f"frictionfem-point-{h}", pure=False)] = h
                for fut in as_completed(list(futs)):
                    try:
                        rec = fut.result()
                    except Exception as e:  # noqa: BLE001 -- worker died etc.
                        rec = {"status": "failed", "error": f"{type(e).__name__}: {e}"}
                        _mark_failed(Path(dict((t[4], t[2]) for t in tasks)[futs[fut]]), rec["error"])
                    done(futs[fut], rec)
        elif jobs == 1 or len(tasks) == 1:
            for kind, text, rd, ens, h in tasks:
                done(h, run_point(kind, text, rd, ens))
        else:
            from joblib import Parallel, delayed

            def one(kind, text, rd, ens, h):
                return h, run_point(kind, text, rd, ens)
            par = Parallel(n_jobs=min(jobs, len(tasks)), return_as="generator_unordered")
            for h, rec in par(delayed(one)(*t) for t in tasks):
                done(h, rec)
    finally:
        if bar is not None:
            bar.close()
        flush()
    final = [rows[p.hash] for p in sw.points]
    return SweepResult(out=outd, rows=final, n_run=len(tasks), n_skipped=n_skip,
                       n_ok=sum(r["status"] == "ok" for r in final), n_failed=sum(r["status"] == "failed" for r in final),
                       wall_time_s=time.perf_counter() - t0, n_from_csv=n_csv)


def _mark_failed(rd: Path, err: str) -> None:
    try:
        rd.mkdir(parents=True, exist_ok=True)
        rundir.write_json_atomic(rd / "failed.json", {"error": err, "traceback": ""})
    except Exception:  # noqa: BLE001
        pass
