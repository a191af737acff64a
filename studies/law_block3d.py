"""Does the 3D block's μ_M fall as pressure, length or width grows, and is that fall "scaled by the critical
area" of the precursor (Iwashita, Matsukawa & Otsuki, Sci. Rep. 13, 2023)?  The law study of the 3D block.

    python studies/law_block3d.py --quick --out /tmp/law3d_quick              # CI size: H/8, 6 points, ~2 min
    nice python studies/law_block3d.py --jobs 2 --out runs/law_block3d_h10     # the sweep (resumable)
    python studies/law_block3d.py --results docs/results/data --out runs/law_block3d_report   # redraw only
    python studies/law_block3d.py --front RUN_DIR --out DIR                    # the front map of one run

The sweep is ``models/sweep_law_block3d.toml`` (a resumable ``frictionfem sweep``, ``kind = "block3d"``): H/10
with the converged default, L/H = 1, 2, 4 at W/H = 1 and W/H = 0.5, 1, 2 at L/H = 2, six loads
P_ext = 0.002–0.032, 4 bulk slips a point.  ``--resume-from CSV`` (repeatable) takes finished points from
committed results.  ``--results`` reads ``law_block3d_h10.csv`` from a folder (or the CSV file given) and
draws everything below from it without running anything.  The 2D block at the same parameters, mesh and loads
is the plane-strain limit of the 3D block (``models/sweep_law_block3d_plane_strain.toml``: the 2D block with
the viscous form the plane-strain reduction of the 3D law keeps, ``material.viscous_form = "deviatoric3d"``;
the 3D block with ``geometry.plane_strain = true`` gives the same μ_M to round-off); its results
(``law_block3d_plane_strain_h10.csv`` in the same folder, or ``--compare2d CSV``) are drawn on the same axes
and set against every 3D point at the same L and P_ext (``--plane-strain`` runs that sweep too).  The
resolution check, H/20 against H/10 on the first cycle (``models/sweep_law_block3d_h20.toml``), is read from
``law_block3d_h20.csv`` in the same folder when it is there, with its noise floor (the same H/10 points with
the load perturbed by ±1e-6, ``models/sweep_law_block3d_h10_members.toml``) from ``law_block3d_h10_members.csv``,
the after-slip mean at H/20 (``models/sweep_law_block3d_h20_slips.toml``) from ``law_block3d_h20_slips.csv``, and
the widest block (W/H = 4, ``models/sweep_law_block3d_wide.toml``) from ``law_block3d_wide_h10.csv``.

Definitions:

* **excess** e = (μ_M − μ_K)/(μ_S − μ_K), of the first cycle (μ_M_first) or of the after-slip cycles'
  mean (μ_M_steady); **past the plateau**: e < 0.9.
* **exponent fits**: μ_M − μ_K = C F_N^a past the plateau, per shape (L, W) and over all shapes, weighted
  by the cycle standard errors, 95 % CI by a pairs bootstrap (:func:`law_block_report._fit`, as in 2D);
  F_N = P_ext·L·W.
* **the critical area**: A_c/(LW) by the front rule (column ``A_c_front_over_LW``,
  :func:`frictionfem.block3d.observables.front_rule`): the patch the front had swept at the latest time
  before the bulk slip from which it ran faster than 0.02 c_s (over a window of 5 H/c_s, to one element),
  from the switch times of the nodes; ``_lo``/``_hi`` its range over the rule's variants (threshold and
  window halved and doubled).  A point's area is **resolved** when that range is at most
  ``RESOLVED_SPREAD`` = 0.1 (on the μ_S plateau the whole base creeps at about the rod speed and flickers
  across the slip threshold, and the patch depends on the rule).  ℓ_c/L is the patch's front along x (the
  2D ℓ_c rule row by row: the leading run from x = 0, averaged over the rows of equal y; ``ell_c_front``).
  The slip-rate rule of the 2D block (``A_c_qs_over_LW``: the last step whose slip rate stayed below
  min(v_c, 10 V)) is kept for comparison: it counts fast fronts at low slip rate as quasi-static.  The
  claim μ_M = μ_K + (μ_S − μ_K)·A_c/(LW) is tested as the 2D ℓ_c law is: the mean and rms of
  ln(predicted excess / measured excess).
* **collapse candidates**: ln(μ_M − μ_K) past the plateau fitted by a quadratic in ln X, for X = F_N,
  F_N/W, A_c/(LW) and ℓ_c/L; ranked by the leave-one-out rms (each point predicted by the fit without it).

Output in ``--out``: ``report.md``, ``report.json``, ``law_block3d.png`` (μ_M against P_ext per shape,
with the 2D block), ``law_block3d_area.png`` (the excess against A_c/(LW)), ``cost.json`` while points are
unfinished (core-hours of the rest from a fit of the finished wall times to L^p W^r P_ext^q); with
``--front``: ``front_map.png`` and ``front.json`` (the switch times of the first bulk slip over the base,
its nucleation point and front speeds against c_s, c_R and c_p).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "studies"))

SWEEP = ROOT / "models" / "sweep_law_block3d.toml"
PLANE_STRAIN_SWEEP = ROOT / "models" / "sweep_law_block3d_plane_strain.toml"
DATA = ROOT / "docs" / "results" / "data"
FILE = "law_block3d_h10.csv"
#: the 2D block at the study's parameters: its plane-strain limit (models/sweep_law_block3d_plane_strain.toml)
FILE_2D = "law_block3d_plane_strain_h10.csv"
#: the widest block (models/sweep_law_block3d_wide.toml) and the resolution check (models/sweep_law_block3d_h20.toml)
FILE_WIDE = "law_block3d_wide_h10.csv"
FILE_H20 = "law_block3d_h20.csv"
#: the resolution check's noise floor: its H/10 points with the load perturbed by ±1e-6
#: (models/sweep_law_block3d_h10_members.toml)
FILE_MEMBERS = "law_block3d_h10_members.csv"
#: the resolution check of the after-slip mean: H/20 with 4 bulk slips (models/sweep_law_block3d_h20_slips.toml)
FILE_H20_SLIPS = "law_block3d_h20_slips.csv"
PLATEAU_CUT = 0.9
#: the largest range of A_c/(LW) over the front rule's variants at which a point's critical area counts as resolved
RESOLVED_SPREAD = 0.1
AREA = "A_c_front_over_LW"
QUICK = {"base": str(ROOT / "models" / "iwashita2023_3d.toml"), "kind": "block3d",
         "description": "law_block3d --quick: H/8, V = 1e-4, short ramps (a check of the pipeline, not physics)",
         "set": {"mesh.element_size": 0.125, "loading.V": 1e-4, "loading.ramp_time": 5.0, "loading.preload_time": 5.0,
                 "loading.n_slip_events": 3, "loading.U_max": 1.0, "output.plots": False},
         "grid": {"geometry.L": [1.0, 2.0], "geometry.W": [1.0], "loading.P_ext": [0.003, 0.006, 0.012]}}
CANDIDATES = (("F_N", "F_N"), ("F_N/W", "F_N/W"), ("A_c/(LW)", "A_c"), ("ell_c/L", "ell_c"))


# ---------------------------------------------------------------------------------------------- data

def read_rows(path: Path) -> list[dict]:
    """Every row of a 3D sweep's results (numbers as floats where they parse)."""
    from frictionfem.sweep import read_results
    rows = read_results(path)
    for r in rows:
        for k, v in list(r.items()):
            if k not in ("status", "error", "stop_reason", "hash", "run_dir"):
                try:
                    r[k] = float(v)
                except (TypeError, ValueError):
                    pass
    return rows


def _read_if_there(path: Path) -> list[dict]:
    """:func:`read_rows` of ``path``, or no rows when the file is not there."""
    return read_rows(path) if path.is_file() else []


def excess(r, y="mu_M_first") -> float:
    """(μ_M − μ_K)/(μ_S − μ_K) of a row (NaN when μ_S = μ_K)."""
    d = float(r["mu_S"]) - float(r["mu_K"])
    return (float(r[y]) - float(r["mu_K"])) / d if d > 0 else math.nan


def shapes(rows) -> list[tuple[float, float]]:
    """The (L, W) of the rows, sorted."""
    return sorted({(float(r["L"]), float(r["W"])) for r in rows})


def past_plateau(rows, y) -> list[dict]:
    """Rows with a finite y whose excess is positive and below the plateau cut."""
    return [r for r in rows if math.isfinite(float(r[y])) and 0 < excess(r, y) < PLATEAU_CUT]


# ---------------------------------------------------------------------------------------------- analysis

def fits(rows, y="mu_M_steady") -> dict:
    """Exponent fits past the plateau: per shape ``"L=…,W=…"`` and ``"all"``; None where < 3 loads."""
    from law_block_report import _fit
    sel = past_plateau(rows, y)
    out = {f"L={L:g},W={W:g}": _fit([r for r in sel if (r["L"], r["W"]) == (L, W)], y) for L, W in shapes(sel)}
    out["all"] = _fit(sel, y)
    return out


def _candidate(rows, name, area_col, ext_col) -> np.ndarray:
    if name == "F_N":
        return np.array([float(r["F_N"]) for r in rows])
    if name == "F_N/W":
        return np.array([float(r["F_N"]) / float(r["W"]) for r in rows])
    if name == "A_c":
        return np.array([float(r.get(area_col, math.nan)) for r in rows])
    return np.array([float(r.get(ext_col, math.nan)) / float(r["L"]) for r in rows])


def resolved(r) -> bool:
    """Is the front rule's critical area of a row resolved (its range over the rule's variants ≤ RESOLVED_SPREAD)?"""
    lo, hi = float(r.get(f"{AREA}_lo", math.nan)), float(r.get(f"{AREA}_hi", math.nan))
    return math.isfinite(lo) and math.isfinite(hi) and hi - lo <= RESOLVED_SPREAD


def collapse(rows, y="mu_M_first", area_col=AREA, ext_col="ell_c_front", only_resolved: bool = False) -> list[dict]:
    """ln(y − μ_K) past the plateau against each candidate (a quadratic in ln X), ranked by the
    leave-one-out rms; the points are those where every candidate is finite and positive (``only_resolved``:
    and the critical area resolved, :func:`resolved`)."""
    rr = [r for r in past_plateau(rows, y) if not only_resolved or resolved(r)]
    rr = [r for r in rr if all(np.all(np.isfinite(_candidate([r], c, area_col, ext_col)))
                               and _candidate([r], c, area_col, ext_col)[0] > 0 for _, c in CANDIDATES)]
    if len(rr) < 5:
        return []
    ly = np.log([float(r[y]) - float(r["mu_K"]) for r in rr])
    out = []
    from law_block_report import loo_fit
    for label, c in CANDIDATES:
        lx = np.log(_candidate(rr, c, area_col, ext_col))
        coef, rms, rms_loo = loo_fit(np.column_stack([np.ones_like(lx), lx, lx ** 2]), ly)
        out.append({"candidate": label, "n": len(rr), "rms": rms, "rms_loo": rms_loo,
                    "slope_mid": float(coef[1] + 2 * coef[2] * lx.mean())})
    out.sort(key=lambda e: e["rms_loo"])
    return out


def area_law(rows, y="mu_M_first", col=AREA, past: bool = False, only_resolved: bool = False) -> dict | None:
    """μ_M = μ_K + (μ_S − μ_K)·A_c/(LW) against y: mean and rms of ln(A_c/(LW) / excess) over the points with
    a finite critical area below the whole base (``past``: and past the plateau, where the law is not
    trivially met by A_c ≈ LW and μ_M ≈ μ_S; ``only_resolved``: and a resolved area, :func:`resolved`), and
    the fraction of them within ±10 %."""
    rr = [r for r in rows if math.isfinite(float(r.get(col, math.nan))) and 0 < float(r[col]) < 1
          and math.isfinite(float(r[y])) and excess(r, y) > 0 and (not past or excess(r, y) < PLATEAU_CUT)
          and (not only_resolved or resolved(r))]
    if len(rr) < 3:
        return None
    lr = np.log([float(r[col]) / excess(r, y) for r in rr])
    return {"n": len(rr), "column": col, "y": y, "past_plateau": past, "resolved_only": only_resolved,
            "mean_ln_ratio": float(lr.mean()),
            "rms_ln_ratio": float(np.sqrt(np.mean(lr ** 2))), "within_10pct": float(np.mean(np.abs(lr) <= math.log(1.1)))}


def trends(rows, y="mu_M_first") -> dict:
    """Does μ_M fall as P_ext, L or W grows?  Per family, the sign count of the change from one value to the
    next at fixed other keys: ``falls`` / ``rises`` / ``flat`` (|Δ| below 2 s.e. or 0.002)."""
    def stderr(r):
        # the first cycle is one peak a point: no standard error
        return float(r.get(f"{y}_stderr", math.nan)) if y == "mu_M_steady" else 0.0

    def step_signs(key, fixed_keys):
        out = {"falls": 0, "rises": 0, "flat": 0}
        groups = {}
        for r in rows:
            if math.isfinite(float(r[y])):
                groups.setdefault(tuple(float(r[k]) for k in fixed_keys), []).append(r)
        for g in groups.values():
            g = sorted(g, key=lambda r: float(r[key]))
            for a, b in zip(g, g[1:]):
                d = float(b[y]) - float(a[y])
                se = math.hypot(stderr(a), stderr(b))
                tol = max(0.002, 2 * se) if math.isfinite(se) else 0.002
                out["flat" if abs(d) <= tol else ("falls" if d < 0 else "rises")] += 1
        return out
    return {"P_ext": step_signs("P_ext", ("L", "W")), "L (W = 1)": step_signs("L", ("W", "P_ext")),
            "W (L = 2)": step_signs("W", ("L", "P_ext"))}


def plane_strain_limit(rows, rows2d) -> list[dict]:
    """Every 3D point against the 2D block (its plane-strain limit) at the same L and P_ext: μ_M,3D/μ_M,2D − 1
    of the first cycle and of the after-slip mean, with the width."""
    out = []
    for r in rows:
        m = [q for q in rows2d if float(q["L"]) == r["L"] and math.isclose(float(q["P_ext"]), r["P_ext"], rel_tol=1e-9)]
        if not m:
            continue
        q = m[0]
        e = {"L": r["L"], "W": r["W"], "P_ext": r["P_ext"]}
        for y in ("mu_M_first", "mu_M_steady"):
            e[f"{y}_2d"] = float(q[y])
            e[f"{y}_diff"] = r[y] / float(q[y]) - 1 if math.isfinite(r[y]) and math.isfinite(float(q[y])) else math.nan
        out.append(e)
    return sorted(out, key=lambda e: (e["L"], e["W"], e["P_ext"]))


def cost_projection(rows) -> dict | None:
    """Core-hours of the unfinished points from a least-squares fit of the finished wall times to
    L^p W^r P_ext^q; None when nothing is pending or fewer than 4 points finished."""
    done = [r for r in rows if r.get("status") == "ok" and math.isfinite(float(r.get("wall_time_s", math.nan)))]
    pend = [r for r in rows if r.get("status") != "ok"]
    if not pend or len(done) < 4:
        return None if not pend else {"pending": len(pend), "done": len(done), "note": "too few finished points to fit"}

    done = [r for r in done if float(r["wall_time_s"]) > 0]
    keys = ("L", "W", "P_ext")

    def X(rr, ks):
        return np.column_stack([np.ones(len(rr))] + [np.log([float(r[k]) for r in rr]) for k in ks])
    # only the keys the finished points vary can be fitted; the others get exponent NaN, and a pending point
    # at a value no finished point has is projected as if at the finished points' value (flagged)
    ks = [k for k in keys if len({float(r[k]) for r in done}) > 1]
    lw = np.log([float(r["wall_time_s"]) for r in done])
    coef, *_ = np.linalg.lstsq(X(done, ks), lw, rcond=None)
    res = lw - X(done, ks) @ coef
    proj = np.exp(X(pend, ks) @ coef)
    ex = {k: (float(coef[1 + ks.index(k)]) if k in ks else math.nan) for k in keys}
    seen = {k: {float(r[k]) for r in done} for k in keys}
    outside = sum(any(float(r[k]) not in seen[k] for k in keys if k not in ks) for r in pend)
    return {"done": len(done), "done_core_hours": float(np.exp(lw).sum() / 3600), "pending": len(pend),
            "pending_core_hours": float(proj.sum() / 3600), "p_L": ex["L"], "r_W": ex["W"],
            "q_P": ex["P_ext"], "rms_ln": float(np.sqrt(np.mean(res ** 2))), "pending_outside_fit": int(outside),
            "pending_points": [{"L": float(r["L"]), "W": float(r["W"]), "P_ext": float(r["P_ext"]), "hours": float(h / 3600)}
                               for r, h in zip(pend, proj)]}


# ---------------------------------------------------------------------------------------------- the front

def front(run_dir: Path, event: int = 0) -> dict:
    """The switch times of a bulk slip over the base (``base_maps.npz``), its nucleation point, and the
    speed of its front: least squares of the distance from where the dynamic front starts against the
    switch time, over the nodes it reached (switch time after the critical time of the front rule, when the
    episode crept before); and along x on the row of nodes nearest y = W/2.  ``speed_episode``: the same fit
    from the episode's nucleation over every node the episode reached (its quasi-static creep included).  Wave speeds from the run's material: c_s, c_p and the Rayleigh
    speed c_R (Viktorov's approximation (0.862 + 1.14ν)/(1 + ν)·c_s)."""
    run_dir = Path(run_dir)
    z = np.load(run_dir / "base_maps.npz")
    s = json.loads((run_dir / "summary.json").read_text())
    cfg = json.loads((run_dir / "config.json").read_text()) if (run_dir / "config.json").is_file() else None
    if "switch_t" not in z.files:
        raise SystemExit(f"{run_dir}/base_maps.npz has no switch_t (written by an older version): rerun the point")
    ev = s["events"][event]
    x, y, ts = z["x"], z["y"], z["switch_t"][event]

    def num(v):
        return float(v) if v is not None else math.nan
    x0, y0, t0 = num(ev.get("nucleation_x")), num(ev.get("nucleation_y")), num(ev.get("nucleation_t"))
    if cfg is None:
        import tomllib
        cfg = tomllib.loads((run_dir / "config.toml").read_text())
    m = cfg["material"]
    E, nu, rho = float(m["E"]), float(m["nu"]), float(m["rho"])
    mu, lam = E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))
    cs, cp = math.sqrt(mu / rho), math.sqrt((lam + 2 * mu) / rho)
    cR = (0.862 + 1.14 * nu) / (1 + nu) * cs
    # the dynamic front: the nodes that came unstuck after the critical time of the front rule (the episode
    # may have crept quasi-statically before); it starts where the earliest of them are
    from frictionfem.block3d.observables import front_rule
    g = cfg["geometry"]
    dx = float(np.min(np.diff(np.unique(np.round(x, 12)))))
    patch, t_c = front_rule(ts, z["trib"], float(g["W"]), float(g.get("H", 1.0)), float(z["t_start"][event]), cs, dx)
    t_dyn = t_c if math.isfinite(t_c) else (t0 if math.isfinite(t0) else -math.inf)
    dyn = np.isfinite(ts) & (ts > t_dyn)
    out = {"nucleation": [x0, y0], "nucleation_t": t0, "start_t": ev["start_t"], "t_critical": t_dyn,
           "A_c_over_LW": float(z["trib"][patch].sum() / z["trib"].sum()),
           "c_s": cs, "c_p": cp, "c_R": cR, "n_dynamic": int(dyn.sum()), "n_nodes": int(ts.size)}
    if dyn.any():
        first = dyn & (ts == ts[dyn].min())
        out["dynamic_start"] = [float(x[first].mean()), float(y[first].mean())]
        out["dynamic_start_t"] = float(ts[dyn].min())
        x0, y0 = out["dynamic_start"]
    r = np.hypot(x - x0, y - y0)
    if dyn.sum() >= 3 and np.ptp(ts[dyn]) > 0:
        v = float(np.polyfit(ts[dyn], r[dyn], 1)[0])
        out.update(speed=v, speed_over_c_s=v / cs, speed_over_c_R=v / cR, speed_over_c_p=v / cp)
    mid = np.isclose(y, y[np.argmin(np.abs(y - 0.5 * (y.min() + y.max())))])
    dm = dyn & mid
    if dm.sum() >= 3 and np.ptp(ts[dm]) > 0:
        vx = float(np.polyfit(ts[dm], np.abs(x[dm] - x0), 1)[0])
        out.update(speed_x=vx, speed_x_over_c_s=vx / cs, speed_x_over_c_R=vx / cR, speed_x_over_c_p=vx / cp)
    # the whole episode that became the bulk slip (quasi-static creep included), from its nucleation
    ep = np.isfinite(ts) & (ts >= t0) if math.isfinite(t0) else np.zeros(ts.size, bool)
    out["n_episode"] = int(ep.sum())
    if ep.sum() >= 3 and np.ptp(ts[ep]) > 0:
        re = np.hypot(x - ev.get("nucleation_x", 0.0), y - ev.get("nucleation_y", 0.0))
        ve = float(np.polyfit(ts[ep], re[ep], 1)[0])
        out.update(speed_episode=ve, speed_episode_over_c_s=ve / cs, speed_episode_over_c_R=ve / cR,
                   speed_episode_over_c_p=ve / cp)
    out["_maps"] = (x, y, ts)
    out["_patch"] = patch
    return out


def plot_front(fr: dict, path: Path, title: str = "") -> Path:
    """Two x–y maps of the switch times: (left) every node, relative to the nucleation of the episode that
    became the bulk slip (negative: crept before it); (right) the episode alone, from 0 at its nucleation."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from frictionfem.io.plots import save_png
    x, y, ts = fr["_maps"]
    aspect = max(0.25, min(4.0, np.ptp(x) / max(np.ptp(y), 1e-12)))
    w = 2.0 + 3.0 * aspect ** 0.5
    fig = Figure(figsize=(2 * w, 1.4 + 3.0 / aspect ** 0.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    t_ref = fr["nucleation_t"] if math.isfinite(fr["nucleation_t"]) else np.nanmin(ts)
    tt = ts - t_ref
    ep = np.isfinite(tt) & (tt >= 0)
    for ax, sel, lab in ((axes[0], np.isfinite(tt), "switch time − nucleation time of the episode"),
                         (axes[1], ep, "switch time within the episode")):
        ax.scatter(x[~sel], y[~sel], c="0.85", s=18, marker="s")
        sc = ax.scatter(x[sel], y[sel], c=tt[sel], cmap="viridis", s=22, marker="s")
        fig.colorbar(sc, ax=ax, label=lab, shrink=0.9)
        if all(math.isfinite(v) for v in fr["nucleation"]):
            ax.plot(*fr["nucleation"], "r*", ms=14, label="nucleation of the episode")
        ax.set_aspect("equal")
        ax.set_xlabel("x / H")
        ax.set_ylabel("y / H")
    patch = fr.get("_patch")
    if patch is not None and np.any(patch):
        axes[0].scatter(x[patch], y[patch], facecolors="none", edgecolors="r", s=40, marker="s", lw=0.8,
                        label=f"critical patch, A_c = {fr['A_c_over_LW']:.2f} LW")
    axes[0].set_title("every node (negative: crept before the episode)", fontsize=9)
    sp, se = fr.get("speed"), fr.get("speed_episode")
    sub = []
    if se:
        sub.append(f"episode front {se:.2g} = {se / fr['c_s']:.2f} c_s = {se / fr['c_R']:.2f} c_R")
    if sp:
        sub.append(f"beyond the critical patch {sp:.3g} = {sp / fr['c_s']:.2f} c_s")
    axes[1].set_title("the episode that became the bulk slip" + ("\n" + "\n".join(sub) if sub else ""), fontsize=9)
    axes[0].legend(loc="upper right", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    return save_png(fig, path)


# ---------------------------------------------------------------------------------------------- figures

def _rows_2d(paths) -> list[dict]:
    """The finished rows of H = 1 of the 2D result files that exist among ``paths``."""
    out = []
    for p in paths:
        if Path(p).is_file():
            out += [r for r in read_rows(Path(p)) if r.get("status") == "ok" and r.get("geometry.H", 1.0) == 1.0]
    return out


def plot_mu(rows, rows2d, path: Path) -> Path:
    """μ_M against P_ext: (a) L/H = 1, 2, 4 at W/H = 1, (b) W/H = 0.5, 1, 2 at L/H = 2; filled the after-slip
    mean with its s.e., open the first cycle; the plane-strain limit (the 2D block) at the same L as dashed lines."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from frictionfem.io.plots import save_png
    fig = Figure(figsize=(11, 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharey=True)
    cmap = {1.0: "C0", 2.0: "C1", 4.0: "C2", 0.5: "C3"}
    for ax, fam in zip(axes, ("L", "W")):
        sel = [s for s in shapes(rows) if (s[1] == 1.0 if fam == "L" else s[0] == 2.0)]
        for L, W in sel:
            rr = sorted([r for r in rows if (r["L"], r["W"]) == (L, W)], key=lambda r: r["P_ext"])
            key = L if fam == "L" else W
            c = cmap.get(key, "k")
            P = [r["P_ext"] for r in rr]
            lab = f"L/H = {L:g}" if fam == "L" else f"W/H = {W:g}"
            ax.errorbar(P, [r["mu_M_steady"] for r in rr], yerr=[r["mu_M_steady_stderr"] if math.isfinite(r["mu_M_steady_stderr"]) else 0 for r in rr],
                        fmt="o-", color=c, label=lab + " (after-slip mean)", ms=5)
            ax.plot(P, [r["mu_M_first"] for r in rr], "o", mfc="none", color=c, ms=7)
            if fam == "L" or W == 1.0:
                r2 = sorted([r for r in rows2d if float(r["L"]) == L], key=lambda r: float(r["P_ext"]))
                if r2:
                    ax.plot([float(r["P_ext"]) for r in r2], [float(r["mu_M_steady"]) for r in r2], "--", color=c, lw=1,
                            label=f"plane strain (2D), L/H = {L:g}")
        ax.axhline(rows[0]["mu_S"], color="0.6", lw=0.8)
        ax.set_xscale("log")
        from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator
        loads = sorted({float(r["P_ext"]) for r in list(rows) + list(rows2d)})
        ax.xaxis.set_major_locator(FixedLocator(loads))
        ax.xaxis.set_major_formatter(lambda v, _: f"{v:g}")
        ax.xaxis.set_minor_locator(NullLocator())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("P_ext / E")
        ax.set_title("W/H = 1: length" if fam == "L" else "L/H = 2: width", fontsize=10)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("μ_M (filled: after-slip mean ± s.e.; open: first cycle)")
    return save_png(fig, path)


def plot_area(rows, path: Path) -> Path:
    """The excess of the first cycle against A_c/(LW) (the front rule's critical patch, with its range over
    the rule's variants; open markers: not resolved), one marker per shape, with the line
    μ_M = μ_K + (μ_S − μ_K)·A_c/(LW)."""
    from frictionfem.io.plots import new_figure, save_png
    fig, ax = new_figure(figsize=(6.4, 4.8))
    markers = "osD^vP"
    for i, (L, W) in enumerate(shapes(rows)):
        rr = [r for r in rows if (r["L"], r["W"]) == (L, W) and math.isfinite(float(r.get(AREA, math.nan)))]
        if not rr:
            continue
        a = np.array([r[AREA] for r in rr])
        e = np.array([excess(r) for r in rr])
        err = np.array([[r[AREA] - r.get(f"{AREA}_lo", r[AREA]), r.get(f"{AREA}_hi", r[AREA]) - r[AREA]] for r in rr]).T
        ok = np.array([resolved(r) for r in rr])
        c = f"C{i % 10}"
        ax.errorbar(a, e, xerr=err, fmt="none", ecolor=c, lw=0.8, alpha=0.6)
        ax.plot(a[ok], e[ok], markers[i % 6], color=c, label=f"L/H {L:g}, W/H {W:g}")
        ax.plot(a[~ok], e[~ok], markers[i % 6], color=c, mfc="none")
    ax.plot([0, 1], [0, 1], "k--", lw=0.8, label="μ_M = μ_K + (μ_S − μ_K) A_c/(LW)")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("A_c / (LW), front rule (bars: its variants; open: not resolved)")
    ax.set_ylabel("(μ_M,first − μ_K) / (μ_S − μ_K)")
    ax.legend(fontsize=7)
    return save_png(fig, path)


# ---------------------------------------------------------------------------------------------- report

def _h10_twin(rows, q, y: str) -> dict | None:
    """The H/10 row of the same L, W and P_ext as ``q`` with a finite ``y``, or None."""
    return next((r for r in rows if (r["L"], r["W"]) == (q["L"], q["W"])
                 and math.isclose(r["P_ext"], q["P_ext"], rel_tol=1e-9) and math.isfinite(r.get(y, math.nan))), None)


def resolution(rows, rows_h20, rows_members=()) -> list[dict]:
    """The H/20 points against the H/10 points of the same L, W and P_ext: μ_M_first at H/20 / at H/10 − 1,
    with the range of H/10 members whose load differs by a relative 1e-5 or less (``rows_members``) on the
    same scale (NaN without members): a difference inside that range is not a mesh error."""
    out = []
    for q in rows_h20:
        m = _h10_twin(rows, q, "mu_M_first") if q.get("status") == "ok" else None
        if m is None:
            continue
        mem = [e["mu_M_first"] / m["mu_M_first"] - 1 for e in rows_members
               if e.get("status") == "ok" and (e["L"], e["W"]) == (q["L"], q["W"])
               and math.isclose(e["P_ext"], q["P_ext"], rel_tol=1e-5) and math.isfinite(e["mu_M_first"])]
        out.append({"L": q["L"], "W": q["W"], "P_ext": q["P_ext"], "mu_M_first_h10": m["mu_M_first"],
                    "mu_M_first_h20": q["mu_M_first"], "diff": q["mu_M_first"] / m["mu_M_first"] - 1,
                    "members_lo": min(mem, default=math.nan), "members_hi": max(mem, default=math.nan),
                    "n_members": len(mem), "A_c_h10": m.get(AREA, math.nan), "A_c_h20": q.get(AREA, math.nan),
                    "wall_h20_s": q.get("wall_time_s", math.nan)})
    return sorted(out, key=lambda e: e["P_ext"])


def resolution_steady(rows, rows_h20) -> list[dict]:
    """The after-slip mean of the H/20 points with bulk slips after the first against the H/10 point of the
    same L, W and P_ext: μ_M_steady at H/20 / at H/10 − 1, and its standard error from the two cycle
    standard errors."""
    out = []
    for b in rows_h20:
        ok = b.get("status") == "ok" and math.isfinite(b.get("mu_M_steady", math.nan))
        a = _h10_twin(rows, b, "mu_M_steady") if ok else None
        if a is None:
            continue
        ratio = b["mu_M_steady"] / a["mu_M_steady"]
        se = ratio * math.hypot(a["mu_M_steady_stderr"] / a["mu_M_steady"], b["mu_M_steady_stderr"] / b["mu_M_steady"])
        out.append({"L": b["L"], "W": b["W"], "P_ext": b["P_ext"], "mu_M_steady_h10": a["mu_M_steady"],
                    "stderr_h10": a["mu_M_steady_stderr"], "mu_M_steady_h20": b["mu_M_steady"],
                    "stderr_h20": b["mu_M_steady_stderr"], "diff": ratio - 1, "diff_stderr": se,
                    "mu_M_first_h20": b["mu_M_first"], "wall_h20_s": b.get("wall_time_s", math.nan)})
    return sorted(out, key=lambda e: e["P_ext"])


def report(rows_all: list[dict], rows2d: list[dict], out: Path, rows_h20=(), rows_members=(), rows_h20_slips=()) -> dict:
    """Every table and figure of the study from its rows (finished and pending), with the resolution check
    (``rows_h20``, the H/20 points, ``rows_members``, its perturbed H/10 points, and ``rows_h20_slips``, H/20
    points with several bulk slips) when given."""
    from frictionfem.io import rundir
    out.mkdir(parents=True, exist_ok=True)
    rows = [r for r in rows_all if r.get("status") == "ok"]
    rep = {"n_points": len(rows_all), "n_ok": len(rows), "shapes": [list(s) for s in shapes(rows)]}
    if not rows:
        rep["note"] = "no finished points"
        return rep
    rep["fits_steady"] = fits(rows, "mu_M_steady")
    rep["fits_first"] = fits(rows, "mu_M_first")
    rep["collapse_first"] = collapse(rows, "mu_M_first", AREA, "ell_c_front", only_resolved=True)
    rep["collapse_steady"] = collapse(rows, "mu_M_steady", f"{AREA}_steady", "ell_c_front_steady")
    rep["n_resolved"] = sum(resolved(r) for r in rows)
    rep["area_law_first"] = area_law(rows, "mu_M_first", AREA)
    rep["area_law_first_resolved"] = area_law(rows, "mu_M_first", AREA, only_resolved=True)
    rep["area_law_first_past"] = area_law(rows, "mu_M_first", AREA, past=True)
    rep["area_law_steady_past"] = area_law(rows, "mu_M_steady", f"{AREA}_steady", past=True)
    rep["area_law_first_qs"] = area_law(rows, "mu_M_first", "A_c_qs_over_LW")
    rep["area_law_first_bulk_start"] = area_law(rows, "mu_M_first", "A_c_over_LW")
    rep["trends_first"] = trends(rows, "mu_M_first")
    rep["trends_steady"] = trends(rows, "mu_M_steady")
    rep["cost"] = cost_projection(rows_all)
    rep["plane_strain"] = plane_strain_limit(rows, rows2d)
    rep["resolution"] = resolution(rows, list(rows_h20), list(rows_members))
    rep["resolution_steady"] = resolution_steady(rows, list(rows_h20_slips))
    rep["core_hours"] = float(sum(float(r["wall_time_s"]) for r in rows if math.isfinite(float(r["wall_time_s"]))) / 3600)
    rep["figures"] = [str(plot_mu(rows, rows2d, out / "law_block3d.png")), str(plot_area(rows, out / "law_block3d_area.png"))]
    rep["table"] = [{k: r.get(k, math.nan) for k in ("L", "W", "P_ext", "F_N", "mu_M_first", "mu_M_steady", "mu_M_steady_stderr",
                                       "A_c_over_LW", "A_c_qs_over_LW", AREA, f"{AREA}_lo", f"{AREA}_hi",
                                       "ell_c_front", "n_slip_events", "wall_time_s")}
                    for r in sorted(rows, key=lambda r: (r["L"], r["W"], r["P_ext"]))]
    rundir.write_json_atomic(out / "report.json", rep)
    rundir.write_text_atomic(out / "report.md", markdown(rep))
    if rep["cost"] is not None:
        rundir.write_json_atomic(out / "cost.json", rep["cost"])
    return rep


def _ci(f) -> str:
    if not f:
        return "–"
    return f"{f['a']:+.3f} [{f['a_ci'][0]:+.3f}, {f['a_ci'][1]:+.3f}] (n = {f['n']})"


def markdown(rep: dict) -> str:
    """The report as Markdown tables."""
    L = [f"# 3D law study: {rep['n_ok']} of {rep['n_points']} points finished, {rep.get('core_hours', 0):.2f} core-hours", ""]
    if "table" not in rep:
        return "\n".join(L + [rep.get("note", "")]) + "\n"
    L += ["| L/H | W/H | P_ext | F_N | μ_M first | μ_M steady ± s.e. | A_c/(LW) [variants] | ℓ_c/L | A_c,qs/(LW) (slip-rate rule) | slips | wall s |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    def f(v, fmt):
        return format(v, fmt) if isinstance(v, float) and math.isfinite(v) else "–"
    for r in rep["table"]:
        st = (f"{f(r['mu_M_steady'], '.4f')} ± {f(r['mu_M_steady_stderr'], '.4f')}" if math.isfinite(r["mu_M_steady"])
              else "– (slides steadily)" if r["n_slip_events"] == 1 else "–")
        L.append(f"| {r['L']:g} | {r['W']:g} | {r['P_ext']:g} | {r['F_N']:.4g} | {f(r['mu_M_first'], '.4f')} | {st} | "
                 f"{f(r[AREA], '.2f')} [{f(r[AREA + '_lo'], '.2f')}, {f(r[AREA + '_hi'], '.2f')}]"
                 f"{'' if resolved(r) else ' (not resolved)'} | {f(r['ell_c_front'] / r['L'], '.2f')} | "
                 f"{f(r['A_c_qs_over_LW'], '.2f')} | "
                 f"{r['n_slip_events']:.0f} | {r['wall_time_s']:.0f} |")
    L += ["", "## Exponents a of μ_M − μ_K = C F_N^a past the plateau (95 % pairs-bootstrap CI)", "",
          "| shape | after-slip mean | first cycle |", "|---|---|---|"]
    for k in dict.fromkeys(list(rep["fits_steady"]) + list(rep["fits_first"])):
        L.append(f"| {k} | {_ci(rep['fits_steady'].get(k))} | {_ci(rep['fits_first'].get(k))} |")
    for which in ("first", "steady"):
        L += ["", f"## Collapse of ln(μ_M − μ_K), {which} (leave-one-out rms, smallest first)", "",
              "| candidate | n | rms (loo) | rms (in sample) |", "|---|---|---|---|"]
        for e in rep[f"collapse_{which}"]:
            L.append(f"| {e['candidate']} | {e['n']} | {e['rms_loo']:.3f} | {e['rms']:.3f} |")
    L += ["", "## μ_M = μ_K + (μ_S − μ_K)·A_c/(LW)", "",
          "| area | y | points | n | mean ln(pred/meas) | rms | within ±10 % |", "|---|---|---|---|---|---|---|"]
    for k in ("area_law_first", "area_law_first_resolved", "area_law_first_past", "area_law_steady_past",
              "area_law_first_qs", "area_law_first_bulk_start"):
        a = rep.get(k)
        if a:
            pts = ("past the plateau" if a.get("past_plateau") else "all") + (", resolved" if a.get("resolved_only") else "")
            L.append(f"| {a['column']} | {a['y']} | {pts} | {a['n']} | "
                     f"{a['mean_ln_ratio']:+.3f} | {a['rms_ln_ratio']:.3f} | {100 * a['within_10pct']:.0f} % |")
    L += ["", "## Does μ_M fall as P_ext, L or W grows? (steps between neighbouring values)", "",
          "| family | first: falls / rises / flat | steady: falls / rises / flat |", "|---|---|---|"]
    for k in rep["trends_first"]:
        a, b = rep["trends_first"][k], rep["trends_steady"][k]
        L.append(f"| {k} | {a['falls']} / {a['rises']} / {a['flat']} | {b['falls']} / {b['rises']} / {b['flat']} |")
    if rep.get("plane_strain"):
        L += ["", "## Against the plane-strain limit (the 2D block at the same L, P_ext): μ_M,3D / μ_M,2D − 1", "",
              "| L/H | W/H | P_ext | first | after-slip mean |", "|---|---|---|---|---|"]
        for e in rep["plane_strain"]:
            fs, ss = e["mu_M_first_diff"], e["mu_M_steady_diff"]
            L.append(f"| {e['L']:g} | {e['W']:g} | {e['P_ext']:g} | {100 * fs:+.1f} % | "
                     + (f"{100 * ss:+.1f} % |" if math.isfinite(ss) else "– |"))
    if rep.get("resolution"):
        L += ["", "## Resolution: H/20 against H/10, first cycle", "",
              "| L/H | W/H | P_ext | μ_M first H/10 | H/20 | H/20 / H/10 − 1 | H/10, load × (1 ± 1e-6) | "
              "A_c/(LW) H/10 | H/20 | H/20 wall s |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for e in rep["resolution"]:
            lo, hi = e.get("members_lo", math.nan), e.get("members_hi", math.nan)
            mem = f"{100 * lo:+.2f} … {100 * hi:+.2f} %" if math.isfinite(lo) else "–"
            L.append(f"| {e['L']:g} | {e['W']:g} | {e['P_ext']:g} | {e['mu_M_first_h10']:.4f} | {e['mu_M_first_h20']:.4f} | "
                     f"{100 * e['diff']:+.1f} % | {mem} | {e['A_c_h10']:.2f} | {e['A_c_h20']:.2f} | {e['wall_h20_s']:.0f} |")
    if rep.get("resolution_steady"):
        L += ["", "## Resolution: H/20 against H/10, after-slip mean", "",
              "| L/H | W/H | P_ext | μ_M steady H/10 | H/20 | H/20 / H/10 − 1 (± s.e.) | μ_M first H/20 | H/20 wall s |",
              "|---|---|---|---|---|---|---|---|"]
        for e in rep["resolution_steady"]:
            L.append(f"| {e['L']:g} | {e['W']:g} | {e['P_ext']:g} | {e['mu_M_steady_h10']:.4f} ± {e['stderr_h10']:.4f} | "
                     f"{e['mu_M_steady_h20']:.4f} ± {e['stderr_h20']:.4f} | {100 * e['diff']:+.1f} ± {100 * e['diff_stderr']:.1f} % | "
                     f"{e['mu_M_first_h20']:.4f} | {e['wall_h20_s']:.0f} |")
    c = rep.get("cost")
    if c and "pending_core_hours" in c:
        L += ["", f"Unfinished: {c['pending']} point{'s' if c['pending'] != 1 else ''}, about {c['pending_core_hours']:.1f} core-hours more "
              f"(wall ∝ L^{c['p_L']:.2f} W^{c['r_W']:.2f} P_ext^{c['q_P']:.2f}, rms {c['rms_ln']:.2f} in ln, "
              f"from {c['done']} finished points"
              + (f"; {c['pending_outside_fit']} of the unfinished points lie outside what the finished ones vary, "
                 "so their projection is a guess" if c.get('pending_outside_fit') else "") + "). "
              f"On one core per point (`frictionfem sweep --scheduler`) the wall time is the longest point's, "
              f"about {max(q['hours'] for q in c['pending_points']):.1f} hours."]
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a small sweep at H/8 (CI size) and its report")
    ap.add_argument("--sweep", type=Path, default=SWEEP, help="the sweep file (default models/sweep_law_block3d.toml)")
    ap.add_argument("--jobs", type=int, default=1, help="points run in parallel")
    ap.add_argument("--resume-from", type=Path, action="append", default=[], metavar="CSV",
                    help="committed results whose finished points are not rerun (repeatable)")
    ap.add_argument("--results", type=Path, help="draw the report from this CSV (or the folder holding " + FILE + ")")
    ap.add_argument("--compare2d", type=Path, action="append", default=None, metavar="CSV",
                    help="2D block results drawn on the same axes and compared (default: " + FILE_2D + " beside the 3D results)")
    ap.add_argument("--plane-strain", action="store_true",
                    help="also run the plane-strain limit (models/sweep_law_block3d_plane_strain.toml) into OUT/plane_strain")
    ap.add_argument("--front", type=Path, metavar="RUN_DIR", help="the front map of this 3D run's first bulk slip")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "law_block3d", help="output folder")
    a = ap.parse_args(argv)
    from frictionfem.io.rundir import write_json_atomic
    if a.front is not None:
        fr = front(a.front)
        a.out.mkdir(parents=True, exist_ok=True)
        plot_front(fr, a.out / "front_map.png", a.front.name)
        write_json_atomic(a.out / "front.json", {k: v for k, v in fr.items() if not k.startswith("_")})
        print(json.dumps({k: v for k, v in fr.items() if not k.startswith("_")}, indent=1))
        return fr
    data_dir = DATA
    if a.results is not None:
        csv = a.results / FILE if a.results.is_dir() else a.results
        data_dir = csv.parent
        rows = read_rows(csv) + _read_if_there(data_dir / FILE_WIDE)
    else:
        from frictionfem.sweep import load_sweep, run_sweep, sweep_from_dict
        sw = sweep_from_dict(QUICK, origin="law_block3d --quick") if a.quick else load_sweep(a.sweep)
        run_sweep(sw, jobs=a.jobs, out=a.out, resume_from=a.resume_from)
        rows = read_rows(a.out / "results.csv")
    if a.plane_strain and a.results is None:
        from frictionfem.sweep import load_sweep, run_sweep
        run_sweep(load_sweep(PLANE_STRAIN_SWEEP), jobs=a.jobs, out=a.out / "plane_strain", resume_from=a.resume_from)
        data_dir = a.out / "plane_strain"
        c2 = [data_dir / "results.csv"]
    else:
        c2 = a.compare2d if a.compare2d is not None else [data_dir / FILE_2D]
    rep = report(rows, _rows_2d(c2), a.out, *(_read_if_there(data_dir / f) for f in (FILE_H20, FILE_MEMBERS, FILE_H20_SLIPS)))
    print(markdown(rep))
    print(f"wrote {a.out}/report.md, report.json and the figures")
    return rep


if __name__ == "__main__":
    main()
