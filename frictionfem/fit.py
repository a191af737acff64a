"""Exponent fits of sweep results: y = y0 + C x^a, per group.

* ``y0`` fixed (``"mu_K"``: the ``mu_K`` column of the data, i.e. each point's config; or a number)
  or free (``"free"``, fitted together with C and a).
* Weighted by the points' standard errors (column ``<y>_stderr``, e.g. ``mu_M_steady_stderr``) when
  every point in the range has a finite positive one (``weighted=None``: automatic); else unweighted.
* Range: ``xmin``/``xmax`` if given; otherwise, when the data have an ``ell`` column (default
  ``ell_c``) and an ``L`` column, only the points with ``ell < L/2`` (the curve has left the
  mu_S plateau, where y - y0 is flat and no power law applies).  The range used is reported.
* Error of a: bootstrap (pairs resampling, seeded, ``n_boot`` = 1000 by default) 95 % percentile CI;
  also the least-squares standard error.  R² of ln(y - y0) against the fit.
* Local slope d ln(y - y0)/d ln x by finite differences between neighbouring x (all points), with
  propagated errors when standard errors exist.

:func:`fit_results` reads a results.csv and writes ``fit.json`` and ``fit.png`` (log-log).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["power_fit", "local_slopes", "select_range", "fit_rows", "fit_results", "FitError"]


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


def select_range(rows: Sequence[dict], x: str, xmin=None, xmax=None, ell: str = "ell_c") -> tuple[np.ndarray, dict]:
    """Boolean mask of the rows used and a description of the range rule."""
    xv = _col(rows, x)
    m = np.isfinite(xv) & (xv > 0)
    if xmin is not None or xmax is not None:
        if xmin is not None:
            m &= xv >= xmin
        if xmax is not None:
            m &= xv <= xmax
        rule = f"{xmin if xmin is not None else '-inf'} <= {x} <= {xmax if xmax is not None else 'inf'}"
    elif rows and ell in rows[0] and "L" in rows[0]:
        e, L = _col(rows, ell), _col(rows, "L")
        m &= np.isfinite(e) & (e < L / 2)
        rule = f"{ell} < L/2"
    else:
        rule = "all points (no xmin/xmax and no ell_c/L columns)"
    used = xv[m]
    info = {"rule": rule, "x_min_used": float(used.min()) if used.size else None,
            "x_max_used": float(used.max()) if used.size else None, "n_points": int(m.sum())}
    return m, info


def fit_rows(rows: Sequence[dict], x: str = "F_N", y: str = "mu_M_steady", by: str | None = None,
             y0: str | float = "mu_K", xmin=None, xmax=None, ell: str = "ell_c", weighted: bool | None = None,
             n_boot: int = 1000, seed: int = 0) -> dict:
    """Fit every group of result rows (only status == ok and finite y); see the module docstring.

    Parameters
    ----------
    rows : sequence of dict
        result rows (:func:`frictionfem.sweep.read_results`, ``SweepResult.rows``).
    x, y : str
        the columns of the fit y = y0 + C x^a (e.g. ``"F_N"``, ``"mu_M_steady"``).
    by : str or None
        a column to group by (e.g. ``"geometry.L"``): one fit per value.
    y0 : str or float
        ``"mu_K"`` (a column, constant per group), ``"free"`` or a number.
    xmin, xmax : float or None
        an explicit range of x; otherwise the range rule ``ell < L/2``.
    ell : str
        the front-length column of the range rule (``"ell_c"``, ``"ell_c_two_line"``, …).
    weighted : bool or None
        weight by the ``<y>_stderr`` column; ``None`` when every point in range has one.
    n_boot, seed : int
        bootstrap resamples and seed (:func:`power_fit`).

    Returns
    -------
    dict
        ``x``, ``y``, ``by``, ``y0``, ``ell``, ``model`` and ``groups``: per group ``group``,
        ``status`` (``"ok"`` or ``"failed"`` with ``error``), ``range`` (rule, x range, points
        used), ``points`` (x, y, in_range, stderr), the :func:`power_fit` results (a, a_ci, C,
        r2, …) and ``local_slopes``.

    Raises
    ------
    FitError
        when no row is finished, a column is unknown, or ``y0`` is neither ``"free"``, a number
        nor a column. A group with too few points in range is reported as failed instead.
    """
    rows = [r for r in rows if r.get("status", "ok") in ("ok", "")]
    if not rows:
        raise FitError("no finished (status ok) points")
    for c in [x, y] + ([by] if by else []):
        if c not in rows[0]:
            raise FitError(f"unknown column {c!r}; columns: {', '.join(rows[0])}")
    y0_mode = y0
    if isinstance(y0, str) and y0 not in ("free",):
        try:
            y0 = float(y0)
        except ValueError:
            if y0 not in rows[0]:
                raise FitError(f"y0 = {y0!r}: neither 'free', a number nor a column") from None
    groups: dict[Any, list] = {}
    for r in rows:
        groups.setdefault(r[by] if by else None, []).append(r)
    out = {"x": x, "y": y, "by": by, "y0": y0_mode, "ell": ell, "model": f"{y} = y0 + C * {x}^a", "groups": []}
    for g, grows in sorted(groups.items(), key=lambda kv: (kv[0] is None, kv[0])):
        grows = [r for r in grows if math.isfinite(_col([r], y)[0])]
        grows.sort(key=lambda r: _col([r], x)[0])
        res: dict[str, Any] = {"group": g, "n_total": len(grows)}
        xv, yv = _col(grows, x), _col(grows, y)
        if isinstance(y0, str) and y0 != "free":
            y0v = _col(grows, y0)
            if not np.all(np.isfinite(y0v)) or np.ptp(y0v) > 0:
                res.update(status="failed", error=f"column {y0!r} missing or not constant within the group")
                out["groups"].append(res)
                continue
            y0val = float(y0v[0])
        elif y0 == "free":
            y0val = None
        else:
            y0val = float(y0)
        sig_all = _col(grows, y + "_stderr") if grows and (y + "_stderr") in grows[0] else None
        m, rinfo = select_range(grows, x, xmin, xmax, ell)
        res["range"] = rinfo
        use_w = weighted
        if use_w is None:
            use_w = sig_all is not None and m.any() and bool(np.all(np.isfinite(sig_all[m]) & (sig_all[m] > 0)))
        if use_w and sig_all is None:
            res.update(status="failed", error=f"weighted fit asked but no column {y}_stderr")
            out["groups"].append(res)
            continue
        sig = sig_all[m] if use_w else None
        res["points"] = [{"x": float(a), "y": float(b), "in_range": bool(c),
                          "stderr": (float(sig_all[i]) if sig_all is not None and math.isfinite(sig_all[i]) else None)}
                         for i, (a, b, c) in enumerate(zip(xv, yv, m))]
        try:
            if m.sum() < (4 if y0val is None else 3):
                raise FitError(f"only {int(m.sum())} point(s) in the range ({rinfo['rule']}): too few to fit"
                               + ("; try another front column (ell='ell_c_two_line') or an explicit xmin/xmax"
                                  if rinfo["rule"].startswith("ell_c <") else ""))
            f = power_fit(xv[m], yv[m], y0val, sig, n_boot=n_boot, seed=seed)
            res.update(status="ok", **f)
        except FitError as e:
            res.update(status="failed", error=str(e))
            f = None
        y0_for_slopes = (f["y0"] if f else (y0val if y0val is not None else math.nan))
        res["local_slopes"] = local_slopes(xv, yv, y0_for_slopes, sig_all) if math.isfinite(y0_for_slopes) else []
        out["groups"].append(res)
    return out


def plot_fit(fit: dict, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.5))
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
        lab = "" if g["group"] is None else f"{fit['by']}={g['group']:g}: " if isinstance(g["group"], float) \
            else f"{fit['by']}={g['group']}: "
        ax.loglog(x[ok & inr], d[ok & inr], "o", color=col)
        ax.loglog(x[ok & ~inr], d[ok & ~inr], "o", mfc="none", color=col)
        xx = np.geomspace(x[inr].min(), x[inr].max(), 50)
        lo, hi = g["a_ci"]
        ax.loglog(xx, g["C"] * xx ** g["a"], "-", color=col,
                  label=f"{lab}a = {g['a']:.3f} [{lo:.3f}, {hi:.3f}]")
    # short plain tick labels (a range under a decade gets minor labels, which overlap in
    # scientific notation)
    from matplotlib.ticker import FuncFormatter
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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fit_results(results: str | Path, out: str | Path | None = None, **kw) -> dict:
    """Fit a results.csv; writes ``fit.json`` and ``fit.png`` into ``out`` (default: next to the csv)."""
    from .io import rundir
    from .sweep import read_results
    p = Path(results)
    if p.is_dir():
        p = p / "results.csv"
    if not p.is_file():
        raise FitError(f"results file not found: {p}")
    fit = fit_rows(read_results(p), **kw)
    fit["results"] = str(p)
    outd = Path(out) if out is not None else p.parent
    outd.mkdir(parents=True, exist_ok=True)
    rundir.write_json_atomic(outd / "fit.json", fit)
    if any(g.get("status") == "ok" for g in fit["groups"]):
        plot_fit(fit, outd / "fit.png")
    fit["fit_json"] = str(outd / "fit.json")
    return fit
