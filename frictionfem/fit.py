"""Exponent fits of sweep results: y = y0 + C x^a, per group.

* ``y0`` fixed (``"mu_K"``: the ``mu_K`` column of the data, i.e. each point's config; or a number)
  or free (``"free"``, fitted together with C and a).
* Groups (``by``): one fit per value of the given column(s); by default (``by="auto"``) the
  sweep's varied keys other than x (:func:`default_by`; the keys are read from ``sweep.json``
  next to ``results.csv``, else from its header: :func:`varied_keys`).  E.g. a sweep over
  ``geometry.L`` x ``loading.P_ext`` fitted against x = F_N gets one fit per ``geometry.L``.
* Weighted by the points' standard errors (column ``<y>_stderr``, e.g. ``mu_M_steady_stderr``) when
  every point in the range has a finite positive one (``weighted=None``: automatic); else unweighted.
* Range: ``xmin``/``xmax`` if given; otherwise, with an ``L`` column, only the points with
  ``ell < L/2`` (the curve has left the mu_S plateau, where y - y0 is flat and no power law
  applies).  The front column ``ell`` is by default (``ell="auto"``) the first of
  :data:`FRONT_COLUMNS` (``ell_c``, ``ell_c_two_line``, ``ell_c_theory``) that leaves enough
  fittable points in every group (:func:`choose_front`); when none does, each group takes the
  first that qualifies in it, and a group where none does is fitted over all its points (said
  so).  With y0 fixed, points with y - y0 <= 0 cannot enter the log-log fit and are dropped
  (counted).  The range used, the grouping and the front column, with why they were chosen, are
  reported (``range``, ``by_choice``, ``ell_choice``).
* Error of a: bootstrap (pairs resampling, seeded, ``n_boot`` = 1000 by default) 95 % percentile CI;
  also the least-squares standard error.  R² of ln(y - y0) against the fit.
* Local slope d ln(y - y0)/d ln x by finite differences between neighbouring x (all points), with
  propagated errors when standard errors exist.

:func:`fit_results` reads a results.csv and writes ``fit.json`` and ``fit.png`` (log-log).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["power_fit", "local_slopes", "select_range", "fit_rows", "fit_results", "FitError", "varied_keys",
           "default_by", "choose_front", "FRONT_COLUMNS"]


class FitError(ValueError):
    """Bad fit input (unknown column, no usable points, ...)."""


def _lin_fit(lx, ly, w):
    """Weighted least squares ly = b + a lx; returns a, b, se_a, r2."""
    W = np.sum(w)
    mx, my = np.sum(w * lx) / W, np.sum(w * ly) / W
    sxx = np.sum(w * (lx - mx) ** 2)
    if sxx <= 0:
        raise FitError("all x equal: no slope")
    a = np.sum(w * (lx - mx) * (ly - my)) / sxx
    b = my - a * mx
    res = ly - (b + a * lx)
    n = lx.size
    ss_res, ss_tot = np.sum(w * res ** 2), np.sum(w * (ly - my) ** 2)
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else math.nan
    se = math.sqrt(ss_res / (n - 2) / sxx) if n > 2 else math.nan
    return float(a), float(b), se, float(r2)


def _fit_once(x, y, y0, sigma, free: bool):
    """Return (a, C, y0, se_a, r2) or raise FitError."""
    if not free:
        d = y - y0
        if np.any(d <= 0):
            raise FitError("y - y0 <= 0 for some points")
        lx, ly = np.log(x), np.log(d)
        w = np.ones_like(lx) if sigma is None else (d / sigma) ** 2   # sigma_ln = sigma_y / (y - y0)
        a, b, se, r2 = _lin_fit(lx, ly, w)
        return a, math.exp(b), float(y0), se, r2
    from scipy.optimize import curve_fit
    if x.size < 4:
        raise FitError("y0 free needs >= 4 points")
    # start from the fixed-y0 fit with y0 just below the data
    y0s = max(0.0, float(np.min(y)) - 0.5 * (float(np.max(y)) - float(np.min(y)) + 1e-3)) \
        if y0 is None or not np.isfinite(y0) else min(max(float(y0), 0.0), float(np.min(y)) - 1e-6)
    a0, c0, *_ = _fit_once(x, y, y0s, None, False)

    def f(xx, yy0, lc, aa):
        return yy0 + np.exp(lc) * xx ** aa
    try:
        p, cov = curve_fit(f, x, y, p0=[y0s, math.log(c0), a0], sigma=sigma, absolute_sigma=sigma is not None,
                           bounds=([0.0, -np.inf, -10.0], [float(np.min(y)), np.inf, 10.0]), maxfev=20000)
    except (RuntimeError, ValueError) as e:
        raise FitError(f"free-y0 fit did not converge: {e}") from None
    yy0, lc, a = map(float, p)
    d = y - yy0
    pred = np.exp(lc) * x ** a
    r2 = math.nan
    if np.all(d > 0):
        ld, lp = np.log(d), np.log(pred)
        ss_tot = np.sum((ld - ld.mean()) ** 2)
        r2 = float(1 - np.sum((ld - lp) ** 2) / ss_tot) if ss_tot > 0 else math.nan
    se = float(math.sqrt(cov[2, 2])) if np.all(np.isfinite(cov)) else math.nan
    return a, math.exp(lc), yy0, se, r2


def power_fit(x, y, y0: float | None = None, sigma=None, n_boot: int = 1000, seed: int = 0,
              ci: float = 0.95) -> dict:
    """Fit y = y0 + C x^a.  ``y0=None`` fits it (free); ``sigma`` (std. errors of y) weights the fit.

    Parameters
    ----------
    x, y : array-like
        the data, x > 0 and y > y0.
    y0 : float or None
        the fixed offset (e.g. μ_K), or ``None`` to fit it.
    sigma : array-like or None
        standard errors of y (weights 1/σ² of the log-log fit).
    n_boot : int
        bootstrap resamples (pairs) for the CI of a.
    seed : int
        seed of the bootstrap.
    ci : float
        level of the percentile CI.

    Returns
    -------
    dict
        a, a_ci [lo, hi] (bootstrap percentile; NaN when fewer than 20 resamples could be fitted),
        a_se (least squares), C, y0, y0_free, r2, n, n_boot_ok, weighted.

    Raises
    ------
    FitError
        when y - y0 is not positive at every point or there are too few points.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    sig = None if sigma is None else np.asarray(sigma, float)
    free = y0 is None
    a, C, yy0, se, r2 = _fit_once(x, y, y0, sig, free)
    rng = np.random.default_rng(seed)
    boots = []
    n = x.size
    need = 4 if free else 2
    for _ in range(n_boot):
        idx = rng.integers(0, n, n)
        if np.unique(x[idx]).size < need:
            continue
        try:
            boots.append(_fit_once(x[idx], y[idx], y0 if not free else yy0, None if sig is None else sig[idx], free)[0])
        except (FitError, np.linalg.LinAlgError, FloatingPointError):
            continue
    q = (1 - ci) / 2
    a_ci = [float(np.quantile(boots, q)), float(np.quantile(boots, 1 - q))] if len(boots) >= 20 else [math.nan, math.nan]
    return {"a": a, "a_ci": a_ci, "ci_level": ci, "a_se": se, "C": C, "y0": yy0, "y0_free": free, "r2": r2,
            "n": int(n), "n_boot": int(n_boot), "n_boot_ok": len(boots), "seed": seed, "weighted": sig is not None}


def local_slopes(x, y, y0, sigma=None) -> list[dict]:
    """d ln(y - y0)/d ln x between neighbouring points (sorted by x), at the geometric mean x."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    o = np.argsort(x)
    x, y = x[o], y[o]
    y0a = np.broadcast_to(np.asarray(y0, float), x.shape)[o] if np.ndim(y0) else np.full(x.shape, float(y0))
    s = None if sigma is None else np.asarray(sigma, float)[o]
    out = []
    for i in range(x.size - 1):
        d1, d2 = y[i] - y0a[i], y[i + 1] - y0a[i + 1]
        dl = math.log(x[i + 1]) - math.log(x[i])
        if d1 <= 0 or d2 <= 0 or dl == 0:
            continue
        slope = (math.log(d2) - math.log(d1)) / dl
        err = math.nan
        if s is not None and np.isfinite(s[i]) and np.isfinite(s[i + 1]):
            err = math.sqrt((s[i] / d1) ** 2 + (s[i + 1] / d2) ** 2) / abs(dl)
        out.append({"x": float(math.sqrt(x[i] * x[i + 1])), "x_lo": float(x[i]), "x_hi": float(x[i + 1]),
                    "slope": slope, "slope_err": err})
    return out


def _col(rows, name) -> np.ndarray:
    return np.array([float(r.get(name, math.nan)) if isinstance(r.get(name), (int, float)) else math.nan
                     for r in rows], float)


def select_range(rows: Sequence[dict], x: str, xmin=None, xmax=None,
                 ell: str | None = "ell_c") -> tuple[np.ndarray, dict]:
    """Boolean mask of the rows used and a description of the range rule.

    ``xmin``/``xmax`` win; else, with an ``ell`` column and an ``L`` column, the rows with
    ``ell < L/2``; else (``ell=None`` or a column missing) every row with finite x > 0.
    """
    xv = _col(rows, x)
    m = np.isfinite(xv) & (xv > 0)
    if xmin is not None or xmax is not None:
        if xmin is not None:
            m &= xv >= xmin
        if xmax is not None:
            m &= xv <= xmax
        rule = f"{xmin if xmin is not None else '-inf'} <= {x} <= {xmax if xmax is not None else 'inf'}"
    elif ell is not None and rows and ell in rows[0] and "L" in rows[0]:
        e, L = _col(rows, ell), _col(rows, "L")
        m &= np.isfinite(e) & (e < L / 2)
        rule = f"{ell} < L/2"
    elif ell is None:
        rule = "all points (no front-length rule)"
    else:
        rule = f"all points (no {ell}/L columns)"
    used = xv[m]
    info = {"rule": rule, "x_min_used": float(used.min()) if used.size else None,
            "x_max_used": float(used.max()) if used.size else None, "n_points": int(m.sum())}
    return m, info


# ---------------------------------------------------------------------------
# defaults: the grouping (the sweep's varied keys other than x) and the front column
# ---------------------------------------------------------------------------

#: front-length columns the automatic range rule (``ell="auto"``) tries, in this order
FRONT_COLUMNS = ("ell_c", "ell_c_two_line", "ell_c_theory")
#: x column -> varied keys that are the same control variable (besides the key named x itself and
#: keys ``section.<x>``): F_N = P_ext L is the load, so a varied ``loading.P_ext`` is x, while a
#: varied ``geometry.L`` stays a group (a second variable)
X_SOURCES = {"F_N": ("loading.P_ext",)}
#: words of ``--by`` / ``--ell`` that switch the grouping / the front rule off
OFF = ("none", "off", "")


def _result_columns() -> tuple[str, ...]:
    from .sweep import RESULT_COLUMNS
    return RESULT_COLUMNS


def varied_keys(columns: Sequence[str], sweep_json: str | Path | None = None) -> tuple[list[str], str]:
    """The sweep's varied keys and where they were read from.

    ``sweep.json`` (written by :func:`frictionfem.sweep.run_sweep` next to ``results.csv``) when it
    exists and every key it lists is a column; else the ``results.csv`` header: the dotted
    ``section.key`` columns that are not result columns (the sweep writes the varied keys first).

    Returns
    -------
    (list of str, str)
        the keys and a description of the source.
    """
    cols = list(columns)
    if sweep_json is not None and Path(sweep_json).is_file():
        import json
        try:
            v = json.loads(Path(sweep_json).read_text(encoding="utf-8")).get("varied")
        except (OSError, ValueError, AttributeError):
            v = None
        if isinstance(v, list) and all(isinstance(k, str) and k in cols for k in v):
            return list(v), f"{Path(sweep_json).name}"
    rc = set(_result_columns())
    return [c for c in cols if c not in rc and c.count(".") == 1], "the results header"


def _gval(v):
    """A group value: NaN becomes None (NaN != NaN would split a group per row)."""
    return None if isinstance(v, float) and math.isnan(v) else v


def _is_x(key: str, x: str) -> bool:
    return key == x or key.split(".")[-1] == x or key in X_SOURCES.get(x, ())


def default_by(rows: Sequence[dict], x: str, varied: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """The default grouping: the varied keys other than x.

    A varied key is left out when it is x (the key named x, ``section.<x>``, or x's load key,
    :data:`X_SOURCES`), when it takes one value only, or when each of its values comes with a
    single x (it moves together with x, e.g. ``oned.n_nodes`` scaled with L in a size sweep: one
    point a group).  Returns the keys and, per key left out, why.
    """
    keep, left_out = [], {}
    xv = _col(rows, x)
    for k in varied:
        if _is_x(k, x):
            left_out[k] = f"is the control variable x = {x}"
            continue
        per: dict[Any, set] = {}
        for r, xx in zip(rows, xv):
            if k in r and math.isfinite(xx):
                per.setdefault(_gval(r[k]), set()).add(float(xx))
        if len(per) < 2:
            left_out[k] = "takes one value only"
        elif all(len(s) == 1 for s in per.values()):
            left_out[k] = f"moves together with x = {x} (one {x} per value)"
        else:
            keep.append(k)
    return keep, left_out


def _usable(rows, x, y, y0val, free: bool, m=None) -> np.ndarray:
    """Rows that can enter a fit: finite x > 0, finite y and, with y0 fixed, y - y0 > 0 (within m)."""
    xv, yv = _col(rows, x), _col(rows, y)
    u = np.isfinite(xv) & (xv > 0) & np.isfinite(yv)
    if not free:
        u &= np.isfinite(yv - y0val) & (yv - y0val > 0)
    return u if m is None else u & m


def choose_front(groups: Sequence[tuple[Sequence[dict], Any]], columns: Sequence[str], x: str, y: str,
                 free: bool) -> tuple[str | None, dict]:
    """The automatic front column of the range rule ``ell < L/2``.

    A column *qualifies* in a group when it leaves enough fittable points there (3, 4 with y0 free;
    finite x > 0, finite y, y - y0 > 0) at ``ell < L/2``.  The choice is the first of
    :data:`FRONT_COLUMNS` present in the data that qualifies in every group (one rule for all
    groups); when none does, each group gets the first column that qualifies in it, and a group
    where none does is fitted over all its points.  ``groups`` holds (rows, y0 value) per group.

    Returns
    -------
    (str or None, dict)
        the column used by every group (None when the choice is per group or there is none) and the
        record of the choice: ``chosen``, ``per_group`` (the column of each group, None: all its
        points), ``candidates`` (per column the fittable points at ell < L/2 per group), ``n_min``
        and ``reason``.
    """
    n_min = 4 if free else 3
    ng = len(groups)
    cand = {}
    if "L" not in columns:
        return None, {"mode": "auto", "chosen": None, "per_group": [None] * ng, "n_min": n_min, "candidates": {},
                      "reason": "no L column: no front-length rule, every point fitted"}
    for c in FRONT_COLUMNS:
        if c not in columns:
            continue
        counts = []
        for grows, y0val in groups:
            m, _ = select_range(grows, x, ell=c)
            counts.append(int(_usable(grows, x, y, y0val, free, m).sum()))
        cand[c] = {"points_in_range": counts, "groups_ok": sum(n >= n_min for n in counts)}
    full = [c for c, v in cand.items() if v["groups_ok"] == ng]
    order = ", ".join(FRONT_COLUMNS)
    desc = ("fittable points at ell < L/2 per group: "
            + ", ".join(f"{c} {v['points_in_range']}" for c, v in cand.items())) if cand else \
        "no front column in the data"
    if full:
        chosen, per = full[0], [full[0]] * ng
        why = f"the first of {order} with >= {n_min} in every group"
    else:
        chosen = None
        per = [next((c for c, v in cand.items() if v["points_in_range"][i] >= n_min), None) for i in range(ng)]
        if any(per):
            why = (f"none of {order} has >= {n_min} in every group: each group uses the first that has"
                   + (", a group where none has is fitted over all its points" if None in per else ""))
        else:
            why = (f"none of {order} has >= {n_min} in any group: every point is fitted (the mu_S plateau "
                   "included, if the sweep reaches it)")
    return chosen, {"mode": "auto", "chosen": chosen, "per_group": per, "n_min": n_min, "candidates": cand,
                    "reason": f"{why}; {desc}"}


def _as_keys(by) -> list[str] | None:
    """``by`` -> a list of columns ([]: no grouping), or None for the automatic grouping."""
    if by is None:
        return []
    if isinstance(by, str) and by.strip().lower() == "auto":
        return None
    if isinstance(by, str):
        return [] if by.strip().lower() in OFF else [b.strip() for b in by.split(",") if b.strip()]
    return [str(b) for b in by]


def _label(by: list[str], g) -> str:
    if not by:
        return ""
    vals = g if len(by) > 1 else [g]
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in zip(by, vals))


def fit_rows(rows: Sequence[dict], x: str = "F_N", y: str = "mu_M_steady", by: str | Sequence[str] | None = "auto",
             y0: str | float = "mu_K", xmin=None, xmax=None, ell: str | None = "auto", weighted: bool | None = None,
             n_boot: int = 1000, seed: int = 0, varied: Sequence[str] | None = None,
             varied_source: str | None = None) -> dict:
    """Fit every group of result rows (only status == ok and finite y); see the module docstring.

    Parameters
    ----------
    rows : sequence of dict
        result rows (:func:`frictionfem.sweep.read_results`, ``SweepResult.rows``).
    x, y : str
        the columns of the fit y = y0 + C x^a (e.g. ``"F_N"``, ``"mu_M_steady"``).
    by : str, list of str or None
        the columns to group by, one fit per combination of values (a string may list several,
        comma-separated); ``"auto"`` (default): the sweep's varied keys other than x
        (:func:`default_by`); ``None`` or ``"none"``: no grouping.
    y0 : str or float
        ``"mu_K"`` (a column, constant per group), ``"free"`` or a number.
    xmin, xmax : float or None
        an explicit range of x; otherwise the range rule ``ell < L/2``.
    ell : str or None
        the front-length column of the range rule (``"ell_c"``, ``"ell_c_two_line"``, …);
        ``"auto"`` (default): :func:`choose_front`; ``None`` or ``"none"``: no rule, every point.
    weighted : bool or None
        weight by the ``<y>_stderr`` column; ``None`` when every point in range has one.
    n_boot, seed : int
        bootstrap resamples and seed (:func:`power_fit`).
    varied : sequence of str or None
        the sweep's varied keys for ``by="auto"``; None: the dotted columns that are not result
        columns (:func:`varied_keys`).
    varied_source : str or None
        where ``varied`` came from, for the record.

    Returns
    -------
    dict
        ``x``, ``y``, ``by`` (a column, a list of them, or None), ``by_keys`` (always a list),
        ``by_choice`` (how the grouping was chosen), ``y0``, ``ell`` (the front column used, or
        None), ``ell_choice`` (how it was chosen), ``model`` and ``groups``: per group ``group``
        (the value; a list with several keys), ``label``, ``status`` (``"ok"`` or ``"failed"``
        with ``error``), ``range`` (rule, x range, points used, points dropped), ``points`` (x,
        y, in_range, stderr), the :func:`power_fit` results (a, a_ci, C, r2, …) and
        ``local_slopes``.

    Raises
    ------
    FitError
        before any fit, when there are no rows or no finished row, a column named by ``x``,
        ``y``, ``by`` or ``ell`` is unknown (the message names the option and lists the
        columns), or ``y0`` is neither ``"free"``, a number nor a column. A group with too few
        points is reported as failed instead.
    """
    if not rows:
        raise FitError("no rows in the results")
    columns: list[str] = []
    for r in rows:
        columns += [k for k in r if k not in columns]
    by_keys = _as_keys(by)
    ell_auto = isinstance(ell, str) and ell.strip().lower() == "auto"
    ell_off = ell is None or (isinstance(ell, str) and ell.strip().lower() in OFF)
    checks = [("x", x), ("y", y)] + [("by", b) for b in (by_keys or [])] + \
        ([("ell", ell)] if not (ell_auto or ell_off) else [])
    for opt, c in checks:
        if c not in columns:
            raise FitError(f"--{opt}: unknown column {c!r}; available columns: {', '.join(columns)}")
    y0_mode = y0
    y0 = _parse_y0(y0, columns)
    rows = [r for r in rows if r.get("status", "ok") in ("ok", "")]
    if not rows:
        raise FitError("no finished (status ok) points")
    free = y0 == "free"
    by_keys, by_choice = _grouping(rows, columns, x, by_keys, varied, varied_source)
    prepared, n_rows = _prepare_groups(rows, by_keys, x, y, y0, free)
    explicit_range = xmin is not None or xmax is not None
    ell_col, ell_choice, group_ell = _front_choice(prepared, columns, x, y, free, ell, explicit_range, ell_auto,
                                                   ell_off)
    spec = _GroupFit(columns, x, y, free, xmin, xmax, explicit_range, group_ell is not None, ell_col, ell_choice,
                     weighted, n_boot, seed)
    one = len(by_keys) == 1
    out = {"x": x, "y": y, "by": (by_keys[0] if one else (by_keys or None)), "by_keys": by_keys,
           "by_choice": by_choice, "y0": y0_mode, "ell": ell_col, "ell_choice": ell_choice,
           "model": f"{y} = y0 + C * {x}^a", "groups": []}
    for gi, (g, grows, y0val, err) in enumerate(prepared):
        gv = (g[0] if one else list(g)) if by_keys else None
        res: dict[str, Any] = {"group": gv, "label": _label(by_keys, gv), "n_total": len(grows),
                               "n_rows": n_rows[g]}
        if err is not None:
            res.update(status="failed", error=err)
        else:
            g_ell = group_ell[gi] if group_ell is not None else ell_col
            _fit_group(res, grows, n_rows[g], y0val, g_ell, spec)
        out["groups"].append(res)
    return out


def _parse_y0(y0, columns: list[str]):
    """``y0`` of :func:`fit_rows` as used: ``"free"``, a column name, or a number (a numeric string
    converted); a string that is none of them is refused naming the columns."""
    if isinstance(y0, str) and y0 not in ("free",):
        try:
            y0 = float(y0)
        except ValueError:
            if y0 not in columns:
                raise FitError(f"--y0 {y0!r}: neither 'free', a number nor a column; available columns: "
                               f"{', '.join(columns)}") from None
    return y0


def _grouping(rows, columns: list[str], x: str, by_keys, varied, varied_source):
    """(group-by columns, how they were chosen) of :func:`fit_rows`: the given ones, or with ``by_keys``
    None the sweep's varied keys other than x (:func:`default_by`)."""
    if by_keys is None:
        if varied is None:
            varied, src = varied_keys(columns)
        else:
            src = varied_source or "given"
        varied = [v for v in varied if v in columns]
        by_keys, left_out = default_by(rows, x, varied)
        return by_keys, {"mode": "auto", "varied": list(varied), "varied_source": src, "by": by_keys,
                         "left_out": left_out}
    return by_keys, {"mode": "explicit" if by_keys else "none", "by": by_keys}


def _prepare_groups(rows, by_keys, x: str, y: str, y0, free: bool):
    """The groups of :func:`fit_rows` in order: ([(group value, rows with finite y sorted by x, y0 value
    or None, error or None)], {group value: rows before the finite-y filter})."""
    groups: dict[Any, list] = {}
    for r in rows:
        groups.setdefault(tuple(_gval(r.get(b)) for b in by_keys), []).append(r)

    def skey(kv):
        return tuple((v is None, isinstance(v, str), v if v is not None else 0) for v in kv[0])

    prepared = []   # (group value, rows, y0 value or error)
    n_rows = {}
    for g, grows in sorted(groups.items(), key=skey):
        n_rows[g] = len(grows)
        grows = [r for r in grows if math.isfinite(_col([r], y)[0])]
        grows.sort(key=lambda r: _col([r], x)[0])
        y0val, err = None, None
        if isinstance(y0, str) and y0 != "free":
            y0v = _col(grows, y0)
            if not grows or not np.all(np.isfinite(y0v)) or np.ptp(y0v) > 0:
                err = f"column {y0!r} missing or not constant within the group"
            else:
                y0val = float(y0v[0])
        elif not free:
            y0val = float(y0)
        prepared.append((g, grows, y0val, err))
    return prepared, n_rows


def _front_choice(prepared, columns: list[str], x: str, y: str, free: bool, ell, explicit_range: bool,
                  ell_auto: bool, ell_off: bool):
    """(front column, how it was chosen, the automatic choice per group or None) of :func:`fit_rows`."""
    group_ell = None            # the automatic choice per group
    if explicit_range:
        ell_col, ell_choice = None, {"mode": "xmin/xmax", "chosen": None,
                                     "reason": "an explicit x range replaces the front-length rule"}
    elif ell_off:
        ell_col, ell_choice = None, {"mode": "none", "chosen": None, "reason": "front-length rule switched off"}
    elif ell_auto:
        ell_col, ell_choice = choose_front([(gr, yv) for _, gr, yv, e in prepared if e is None], columns, x, y, free)
        per = iter(ell_choice["per_group"])
        group_ell = [next(per) if e is None else None for *_, e in prepared]
    else:
        ell_col, ell_choice = ell, {"mode": "explicit", "chosen": ell, "reason": "given"}
    return ell_col, ell_choice, group_ell


@dataclass(frozen=True)
class _GroupFit:
    """What every group's fit in :func:`fit_rows` shares: the columns, the options, the front choice."""

    columns: list
    x: str
    y: str
    free: bool
    xmin: Any
    xmax: Any
    explicit_range: bool
    auto_ell: bool              # the front column was chosen per group (``ell = "auto"``)
    ell_col: Any
    ell_choice: dict
    weighted: Any
    n_boot: int
    seed: int


def _fit_group(res: dict, grows, n_rows: int, y0val, g_ell, spec: _GroupFit) -> None:
    """Fit one group of :func:`fit_rows` into ``res``: its range (front column ``g_ell`` or the
    explicit x range), its points, the :func:`power_fit` results (or ``status = "failed"`` with the
    reason) and the local slopes.  ``n_rows``: the group's finished rows before the finite-y filter."""
    columns, x, y, free, xmin, xmax = spec.columns, spec.x, spec.y, spec.free, spec.xmin, spec.xmax
    explicit_range, auto_ell, ell_col, ell_choice = spec.explicit_range, spec.auto_ell, spec.ell_col, spec.ell_choice
    weighted, n_boot, seed = spec.weighted, spec.n_boot, spec.seed
    n_min = 4 if free else 3
    xv, yv = _col(grows, x), _col(grows, y)
    sig_all = _col(grows, y + "_stderr") if (y + "_stderr") in columns else None
    m, rinfo = select_range(grows, x, xmin, xmax, g_ell)
    rinfo["front_column"] = None if explicit_range else g_ell
    if auto_ell and g_ell is None:
        rinfo["rule"] = "all points (no front column qualifies in this group: see ell_choice)"
    # points that cannot enter the log-log fit
    u = _usable(grows, x, y, y0val, free, m)
    rinfo["n_dropped"] = int(m.sum() - u.sum())
    if rinfo["n_dropped"]:
        rinfo["dropped"] = "y - y0 <= 0" if not free else "non-finite"
    m = u
    used = xv[m]
    rinfo.update(n_points=int(m.sum()), x_min_used=float(used.min()) if used.size else None,
                 x_max_used=float(used.max()) if used.size else None)
    res["range"] = rinfo
    use_w = weighted
    if use_w is None:
        use_w = sig_all is not None and m.any() and bool(np.all(np.isfinite(sig_all[m]) & (sig_all[m] > 0)))
    if use_w and sig_all is None:
        res.update(status="failed", error=f"weighted fit asked but no column {y}_stderr")
        return
    sig = sig_all[m] if use_w else None
    res["points"] = [{"x": float(a), "y": float(b), "in_range": bool(c),
                      "stderr": (float(sig_all[i]) if sig_all is not None and math.isfinite(sig_all[i]) else None)}
                     for i, (a, b, c) in enumerate(zip(xv, yv, m))]
    try:
        if m.sum() < n_min:
            why = (f"only {int(m.sum())} point(s) with finite {x} > 0, finite {y}"
                   + ("" if free else f" and {y} - y0 > 0") + f" in the range ({rinfo['rule']})"
                   + (f", {rinfo['n_dropped']} dropped for {rinfo['dropped']}" if rinfo["n_dropped"] else "")
                   + f": a fit needs {n_min}"
                   + (f" ({n_rows - len(grows)} of the group's {n_rows} finished point(s) have no "
                      f"finite {y})" if n_rows > len(grows) else ""))
            if ell_choice.get("mode") == "explicit":
                alts = [c for c in FRONT_COLUMNS if c in columns and c != ell_col]
                why += (f"; try another front column (--ell {' / '.join(alts)}), the automatic one "
                        "(--ell auto), --ell none or an explicit --xmin/--xmax") if alts else ""
            raise FitError(why)
        if np.unique(xv[m]).size < 2:
            raise FitError(f"all {int(m.sum())} points in the range have the same {x}: no slope")
        f = power_fit(xv[m], yv[m], y0val, sig, n_boot=n_boot, seed=seed)
        res.update(status="ok", **f)
    except FitError as e:
        res.update(status="failed", error=str(e))
        f = None
    y0_for_slopes = (f["y0"] if f else (y0val if y0val is not None else math.nan))
    res["local_slopes"] = local_slopes(xv, yv, y0_for_slopes, sig_all) if math.isfinite(y0_for_slopes) else []


def plot_fit(fit: dict, path: Path) -> Path:
    """Log-log plot of y - y0 against x per fitted group of ``fit`` (:func:`fit_rows`): the points
    (filled: in the fit range), the fitted power law and its exponent with the CI; written atomically as
    a PNG at ``path`` (120 dpi) on the Agg canvas, without pyplot.  Returns ``path``."""
    from matplotlib.ticker import FuncFormatter

    from .io.plots import new_figure, save_png
    fig, ax = new_figure(figsize=(6, 4.5))
    for i, g in enumerate(fit["groups"]):
        col = f"C{i}"
        pts = g.get("points", [])
        y0 = g.get("y0") if g.get("status") == "ok" else None
        if y0 is None:
            continue
        x = np.array([p["x"] for p in pts])
        d = np.array([p["y"] for p in pts]) - y0
        inr = np.array([p["in_range"] for p in pts])
        ok = d > 0
        lab = f"{g['label']}: " if g.get("label") else ""
        ax.loglog(x[ok & inr], d[ok & inr], "o", color=col)
        ax.loglog(x[ok & ~inr], d[ok & ~inr], "o", mfc="none", color=col)
        xx = np.geomspace(x[inr].min(), x[inr].max(), 50)
        lo, hi = g["a_ci"]
        ax.loglog(xx, g["C"] * xx ** g["a"], "-", color=col,
                  label=f"{lab}a = {g['a']:.3f} [{lo:.3f}, {hi:.3f}]")
    # short plain tick labels (a range under a decade gets minor labels, which overlap in
    # scientific notation)
    def _short(val, _pos):
        if val <= 0:
            return ""
        lead = round(val / 10.0 ** np.floor(np.log10(val)), 6)
        return f"{val:.2g}" if lead in (1.0, 2.0, 3.0, 5.0) else ""

    ax.xaxis.set_major_formatter(FuncFormatter(_short))
    ax.xaxis.set_minor_formatter(FuncFormatter(_short))
    plain = FuncFormatter(lambda val, _pos: f"{val:.2g}")
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_formatter(plain)
    ax.set_xlabel(fit["x"])
    ax.set_ylabel(f"{fit['y']} - y0 (y0: {fit['y0']})")
    ax.set_title("filled: fit range; open: excluded")
    ax.legend(fontsize=8)
    save_png(fig, path, dpi=120)
    return path


def _refuse_shear_sweep(p: Path, columns: list[str], x: str) -> None:
    """A kind = "shear" sweep has no F_N and no mu_M: say what analyses it instead of a bare unknown column."""
    sj = p.parent / "sweep.json"
    kind = None
    if sj.is_file():
        try:
            kind = json.loads(sj.read_text(encoding="utf-8")).get("kind")
        except (OSError, ValueError):
            kind = None
    if kind == "shear" and x not in columns:
        raise FitError(f"{p} is a kind = 'shear' sweep (the granular layer): it has no {x!r} column, and fit's "
                       f"default fits mu_M - mu_K = C F_N^a of block and 1D sweeps.  Analyse it with "
                       f"'python studies/granular_scans.py {p.parent}' (beta' with bootstrap CIs, F against W "
                       f"and v, the talk's claims), or fit a column of it explicitly, e.g. "
                       f"--x W --y F_mean --y0 free --by none --ell none")


def fit_results(results: str | Path, out: str | Path | None = None, **kw) -> dict:
    """Fit a results.csv; writes ``fit.json`` and ``fit.png`` into ``out`` (default: next to the csv).

    Parameters
    ----------
    results : path
        a sweep's ``results.csv`` or its folder.
    out : path or None
        folder for ``fit.json`` and ``fit.png``.
    **kw
        :func:`fit_rows` arguments; with ``by="auto"`` (the default) the varied keys come from
        the ``sweep.json`` next to the csv when it matches the columns, else from the header.

    Returns
    -------
    dict
        :func:`fit_rows`' result plus ``results`` and ``fit_json`` (paths).

    Raises
    ------
    FitError
        the file is missing or :func:`fit_rows` refuses the input.
    """
    from .io import rundir
    from .sweep import read_results
    p = Path(results)
    if p.is_dir():
        p = p / "results.csv"
    if not p.is_file():
        raise FitError(f"results file not found: {p}")
    rows = read_results(p)
    if not rows:
        raise FitError(f"{p}: no rows (header only?)")
    _refuse_shear_sweep(p, list(rows[0]), kw.get("x", "F_N"))
    if kw.get("by", "auto") == "auto" and kw.get("varied") is None:
        kw["varied"], kw["varied_source"] = varied_keys(list(rows[0]), p.parent / "sweep.json")
    fit = fit_rows(rows, **kw)
    fit["results"] = str(p)
    outd = Path(out) if out is not None else p.parent
    outd.mkdir(parents=True, exist_ok=True)
    rundir.write_json_atomic(outd / "fit.json", fit)
    if any(g.get("status") == "ok" for g in fit["groups"]):
        plot_fit(fit, outd / "fit.png")
    fit["fit_json"] = str(outd / "fit.json")
    return fit
