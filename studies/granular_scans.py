"""The talk's granular claims tested on its 2,000-grain cell: β′ with bootstrap CIs over the k, W and
v scans, F̄(W) with its intercept, F̄(v), the verdict claim by claim and what an unsettled claim would cost.

    frictionfem sweep models/sweep_shear_talk.toml --jobs 2 --out runs/shear_talk   # the runs (resumable)
    python studies/granular_scans.py runs/shear_talk [--out DIR] [--talk-length 400] [--n-boot 2000]
    python studies/granular_scans.py --quick --out DIR                              # CI: a 60-grain sweep, < 1 min

The runs are a ``kind = "shear"`` sweep (``frictionfem sweep``: resumable, in parallel, with progress);
this script only reads its folder: ``results.csv`` and, per point, ``config.toml``, ``summary.json`` and
``events.csv``.  Talk units: the cell's k, W and forces divided by Lx/L_ref (``--talk-length`` L_ref,
default 400; docs/granular_shear.md), v as it is.  Points with the same (k, W, v) and different
``grains.seed`` (packings) are pooled: their events in one sample, their F̄ averaged.

* **β′** of the force drops ΔF: maximum likelihood at s_min = ``events.cutoff_factor`` × the noise threshold
  δ (the same cutoff as every run), with a bootstrap 95 % percentile CI (the events at or above s_min
  resampled, :func:`frictionfem.granular.events.bootstrap_power_law`) and the exact χ² interval of a pure
  power-law tail; the same for the plate slips ΔX at s_min/k.  No fit below ``events.min_tail`` events.
  The percentile bootstrap undercovers on short tails (0.85 at 10 events), so every verdict uses the
  union of the two intervals: neither the bootstrap's small-sample bias nor the exact interval's
  assumption of a pure power law decides a verdict alone.
* **Scans**: the k scan is W = 4.5 at the k/W scans' velocity (the v with the most points), the W scan
  k = 0.05 at that velocity, the v scan k = 0.05, W = 4.5 (talk units).
* **F̄(W)**: least squares F̄ = a + bW over the runs of the W scan (one point per packing), 95 % CIs: the
  union of Student's t from the residuals and the interval the runs' own 10-block errors of F̄ give
  (:func:`line_ci`); **F̄(v)**: F̄ against log₁₀ v over the runs of the v scan, the slope with the same
  kind of 95 % CI.  Also μ_eff = F̄/W per W (a rate-dependent μ(I) at fixed v bends F̄(W) and shows up
  as an offset of the line).
* **Verdict** (written to ``verdict.json`` and ``verdict.md``), claim by claim:
  1. *β′ → 1.5 as v falls, as k falls, as W rises.*  d = |β′(end) − 1.5| − |β′(start) − 1.5| between the
     scan's fitted points nearest its two ends (end = slow v, soft k, large W), with a 95 % CI: the union
     of the interval from the two points' bootstrap resamples paired at random and that from draws of the
     exact law of β̂ at each point.  **reproduced**: d's CI below 0 and 1.5 inside β′(end)'s CI;
     **refuted**: d's CI above 0 (β′ moves away from 1.5), or d's CI within ±0.1 while β′(end)'s CI excludes
     1.5 (flat and off 1.5); **unresolved** otherwise, or when fewer than two points of the scan have a fit,
     or the fitted points span less than half of the scan (in log k, log v, or W).  For v the talk's own
     change over the fitted range is printed beside ours.
  2. *F̄ = a + bW with a ≠ 0.*  **reproduced**: a's CI excludes 0; **refuted**: it contains 0 and its
     half-width is below 5 % of F̄ at the largest W (the offset bounded to be negligible); else unresolved.
  3. *F̄ rises with v.*  **reproduced**: the slope's CI above 0; **refuted**: below 0, or containing 0 with
     a half-width below 2 % of F̄ per decade; else unresolved.
* **Cost to settle**: from each point's measured events per diameter of drive (at or above s_min) and
  particle-steps per second, the drive, steps and core-hours for 100 fitted events at each point of a
  claim that is not settled.

Writes to ``--out`` (default ``<sweep folder>/analysis``; a non-empty folder needs ``--force``):
``scans.csv`` (one row per (k, W, v)), ``beta.png`` (β′ with CIs against k, W, v, and the talk's values),
``friction.png`` (F̄ against W with the fit, and against v), ``pdf.png`` (P(S) of the pooled ΔF per scan),
``verdict.md`` and, last, ``verdict.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem.granular import events as E  # noqa: E402
from frictionfem.io import rundir  # noqa: E402
from granular_shear import _figure  # noqa: E402  (the sheared-layer study's figure helper, same folder)

BASE = {"k": 0.05, "W": 4.5}                   # the talk's reference point (talk units)
TARGET_EVENTS = 100                            # events per fit the study aims for
#: the talk's β′ (Matsukawa's talk, the slides "Spring constant k dependence",
#: "Load W dependence", "Driving velocity v dependence"; OCR of the legends, ± as printed there)
TALK_BETA = {"k": {0.5: (1.67, 0.43), 0.25: (1.50, 0.37), 0.1: (1.45, 0.38), 0.05: (1.37, 0.34)},
             "W": {0.5: (1.47, 0.26), 1.5: (1.40, 0.19), 3.5: (1.33, 0.41), 5.5: (1.28, 0.29)},
             "v": {5e-5: (1.53, 0.26), 1e-4: (1.45, 0.27), 5e-4: (1.29, 0.25), 1e-3: (1.19, 0.13), 1e-2: (0.96, 0.07)}}
#: the direction in which the talk says β′ approaches 1.5: +1 as the variable grows, −1 as it falls
CLAIM_DIR = {"v": -1, "k": -1, "W": +1}
LOG_AXIS = {"k": True, "W": False, "v": True}
LABEL = {"k": "spring constant k", "W": "load W", "v": "drive velocity v"}
FLAT = 0.1                                     # |d| bound of a "flat" β′ (refuted when off 1.5)
OFFSET_NEGLIGIBLE = 0.05                       # of F̄ at the largest W
SLOPE_NEGLIGIBLE = 0.02                        # of F̄ per decade of v


def _sig(x: float) -> float:
    return float(f"{x:.6g}")


# ----------------------------------------------------------------------------- reading the sweep
def load_points(sweep_dir: Path, talk_length: float) -> list[dict]:
    """One record per finished run of the sweep: talk-unit k, W, v, the events and the summary."""
    from frictionfem.sweep import read_results
    res = sweep_dir / "results.csv"
    if not res.is_file():
        raise SystemExit(f"{res}: no results.csv; run the sweep first "
                         f"(frictionfem sweep models/sweep_shear_talk.toml --out {sweep_dir})")
    out = []
    for row in read_results(res):
        if row.get("status") != "ok":
            continue
        rd = Path(row["run_dir"])
        if not rd.is_absolute() and not rd.exists():
            rd = sweep_dir / rd
        cfg = tomllib.loads((rd / "config.toml").read_text(encoding="utf-8"))
        summ = json.loads((rd / "summary.json").read_text(encoding="utf-8"))
        ev = np.genfromtxt(rd / "events.csv", delimiter=",", names=True, ndmin=1)
        scale = cfg["cell"]["Lx"] / talk_length
        p = cfg["plate"]
        win = summ["analysis_window"]
        out.append({"k": _sig(p["k"] / scale), "W": _sig(p["W"] / scale), "v": _sig(p["v"]), "scale": scale,
                    "seed": cfg["grains"]["seed"], "k_cell": p["k"], "W_cell": p["W"],
                    "dF": np.atleast_1d(ev["dF"]) if ev.size else np.zeros(0),
                    "dX": np.atleast_1d(ev["dX"]) if ev.size else np.zeros(0),
                    "threshold": summ["threshold"], "cutoff_factor": cfg["events"]["cutoff_factor"],
                    "min_tail": cfg["events"]["min_tail"], "F_mean": summ["F_mean"] / scale,
                    "F_mean_sem": (summ["F_mean_sem"] or math.nan) / scale,
                    "F_max_mean": (summ["F_max_mean"] or math.nan) / scale,
                    "stick_fraction": summ["stick_fraction"], "drive": p["v"] * (win[1] - win[0]),
                    "rate": summ["particle_steps_per_s"], "n_free": summ["n_free"], "dt": summ["dt"],
                    "core_s": (summ["shear_wall_s"] + summ["pack_wall_s"]) * max(1, summ.get("threads") or 1),
                    "run_dir": str(rd)})
    if not out:
        raise SystemExit(f"{res}: no finished point (status ok) yet")
    return out


def pool(points: list[dict], n_boot: int, seed: int = 0) -> list[dict]:
    """One group per talk-unit (k, W, v): pooled events, bootstrap β′, mean F̄ and its error."""
    groups: dict[tuple, list[dict]] = {}
    for p in points:
        groups.setdefault((p["k"], p["W"], p["v"]), []).append(p)
    out = []
    for i, ((k, W, v), ps) in enumerate(sorted(groups.items())):
        g = {"k": k, "W": W, "v": v, "n_runs": len(ps), "seeds": sorted(p["seed"] for p in ps),
             "drive": float(sum(p["drive"] for p in ps)), "n_events": int(sum(p["dF"].size for p in ps)),
             "stick_fraction": float(np.mean([p["stick_fraction"] for p in ps])),
             "rate": float(np.mean([p["rate"] for p in ps])), "n_free": ps[0]["n_free"], "dt": ps[0]["dt"],
             "core_s": float(sum(p["core_s"] for p in ps)), "runs": ps}
        F = np.array([p["F_mean"] for p in ps])
        g["F_mean"] = float(F.mean())
        block = math.sqrt(np.nanmean(np.array([p["F_mean_sem"] for p in ps]) ** 2) / len(ps))
        between = float(F.std(ddof=1) / math.sqrt(F.size)) if F.size > 1 else math.nan
        g["F_mean_sem_block"], g["F_mean_sem_between"] = block, between
        g["F_mean_err"] = float(np.nanmax([block, between]))
        g["F_max_mean"] = float(np.nanmean([p["F_max_mean"] for p in ps]))
        for key, name in (("dF", "F"), ("dX", "X")):
            S = np.concatenate([p[key] for p in ps])
            s_min = ps[0]["cutoff_factor"] * ps[0]["threshold"] / (1.0 if key == "dF" else ps[0]["k_cell"])
            n_tail = int(np.sum(S >= s_min))
            g[f"n_tail_{name}"] = n_tail
            g[f"s_min_{name}"] = s_min / (ps[0]["scale"] if key == "dF" else 1.0)
            g[f"tail_per_diameter_{name}"] = n_tail / g["drive"] if g["drive"] > 0 else math.nan
            try:
                f = E.bootstrap_power_law(S, s_min, None, ps[0]["min_tail"], n_boot, seed=seed + i, keep_samples=True)
                g[f"boot_{name}"] = f["samples"]                  # for the paired differences of the verdict
                g[f"beta_{name}"], g[f"beta_{name}_ci"], g[f"beta_{name}_ci_exact"] = f["beta"], f["ci"], f["ci_exact"]
                g[f"beta_{name}_ci_verdict"] = [min(f["ci"][0], f["ci_exact"][0]), max(f["ci"][1], f["ci_exact"][1])]
                # draws of the exact law of β̂ (1 + χ²(2n)/(2Σ ln(S/s_min))), for the verdict's d
                L = f["n"] / (f["beta"] - 1.0)
                g[f"exact_{name}"] = 1.0 + np.random.default_rng(seed + 1000 + i).chisquare(2 * f["n"], n_boot) / (2 * L)
            except ValueError:
                g[f"beta_{name}"], g[f"boot_{name}"], g[f"exact_{name}"] = None, None, None
                for c in ("ci", "ci_exact", "ci_verdict"):
                    g[f"beta_{name}_{c}"] = [math.nan, math.nan]
        out.append(g)
    return out


def scan_of(groups: list[dict]) -> dict[str, list[dict]]:
    """The groups of each scan (see the module doc), sorted along the scanned variable."""
    vs = [g["v"] for g in groups if not (g["k"] == BASE["k"] and g["W"] == BASE["W"])]
    v_kw = max(set(vs), key=vs.count) if vs else max((g["v"] for g in groups), key=[g["v"] for g in groups].count)
    scans = {"k": [g for g in groups if g["W"] == BASE["W"] and g["v"] == v_kw],
             "W": [g for g in groups if g["k"] == BASE["k"] and g["v"] == v_kw],
             "v": [g for g in groups if g["k"] == BASE["k"] and g["W"] == BASE["W"]]}
    return {n: sorted(s, key=lambda g: g[n]) for n, s in scans.items()}, v_kw


# ----------------------------------------------------------------------------- fits and verdicts
def line_ci(x, y, err=None, level=0.95) -> dict:
    """Least squares y = a + b x with CIs of a and b.

    The CI is Student's t with the residual scatter (n − 2 degrees of freedom).  With ``err`` (each
    point's own standard error, e.g. a run's 10-block error of F̄) it is the union of that interval and
    the one the errors alone give (normal, propagated through the same least squares): with few points
    the residuals can scatter less than the points' own errors by chance, and then the latter decide.
    """
    from scipy import stats
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = x.size
    if n < 3 or np.ptp(x) == 0:
        return {"n": int(n), "a": math.nan, "b": math.nan, "a_ci": [math.nan] * 2, "b_ci": [math.nan] * 2}
    X = np.c_[np.ones(n), x]
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ coef
    s2 = float(r @ r) / (n - 2)
    XtXi = np.linalg.inv(X.T @ X)
    t = stats.t.ppf(0.5 + level / 2, n - 2)
    se = np.sqrt(np.diag(s2 * XtXi))
    half = t * se
    out = {"n": int(n), "a": float(coef[0]), "b": float(coef[1]), "a_se": float(se[0]), "b_se": float(se[1]),
           "dof": int(n - 2)}
    if err is not None:
        e = np.asarray(err, float)
        if np.all(np.isfinite(e)):
            A = XtXi @ X.T                                   # coef = A y: cov = A diag(e²) Aᵀ
            se_e = np.sqrt(np.diag(A @ np.diag(e ** 2) @ A.T))
            out["a_se_points"], out["b_se_points"] = float(se_e[0]), float(se_e[1])
            half = np.maximum(half, stats.norm.ppf(0.5 + level / 2) * se_e)
    out["a_ci"] = [float(coef[0] - half[0]), float(coef[0] + half[0])]
    out["b_ci"] = [float(coef[1] - half[1]), float(coef[1] + half[1])]
    return out


def _axis(name, x):
    return np.log10(x) if LOG_AXIS[name] else np.asarray(x, float)


def beta_verdict(name: str, scan: list[dict], level=0.95, seed=0) -> dict:
    """The verdict on "β′ → 1.5" along one scan (rule in the module doc)."""
    fitted = [g for g in scan if g["beta_F"] is not None]
    xs = _axis(name, [g[name] for g in scan])
    out = {"claim": f"beta' -> 1.5 as {name} {'rises' if CLAIM_DIR[name] > 0 else 'falls'}",
           "n_points": len(scan), "n_fitted": len(fitted),
           "points": [{name: g[name], "beta": g["beta_F"], "ci": g["beta_F_ci"], "n_tail": g["n_tail_F"]}
                      for g in scan]}
    span = float(np.ptp(xs)) if xs.size else 0.0
    if len(fitted) < 2:
        out.update(verdict="unresolved", reason=f"{len(fitted)} of {len(scan)} points have >= min_tail events")
        return out
    fx = _axis(name, [g[name] for g in fitted])
    if span == 0 or np.ptp(fx) < 0.5 * span:
        out.update(verdict="unresolved", reason=f"the fitted points span {np.ptp(fx):.3g} of the scan's {span:.3g}"
                   f" ({'log10 ' if LOG_AXIS[name] else ''}{name})")
        return out
    start, end = (fitted[0], fitted[-1]) if CLAIM_DIR[name] > 0 else (fitted[-1], fitted[0])
    rng = np.random.default_rng(seed)
    q = 0.5 * (1 - level)
    d = abs(end["beta_F"] - 1.5) - abs(start["beta_F"] - 1.5)
    d_ci = [math.inf, -math.inf]
    for kind in ("boot_F", "exact_F"):               # the union of the bootstrap's and the exact law's interval
        bs, be = start[kind], end[kind]
        m = min(bs.size, be.size)
        dd = np.abs(rng.permutation(be)[:m] - 1.5) - np.abs(rng.permutation(bs)[:m] - 1.5)
        d_ci = [min(d_ci[0], float(np.quantile(dd, q))), max(d_ci[1], float(np.quantile(dd, 1 - q)))]
    end_has = end["beta_F_ci_verdict"][0] <= 1.5 <= end["beta_F_ci_verdict"][1]
    if d_ci[1] < 0 and end_has:
        v, why = "reproduced", "beta' moves toward 1.5 (d's CI below 0) and 1.5 is inside the end point's CI"
    elif d_ci[0] > 0:
        v, why = "refuted", "beta' moves away from 1.5 (d's CI above 0)"
    elif -FLAT <= d_ci[0] and d_ci[1] <= FLAT and not end_has:
        v, why = "refuted", f"beta' is flat (d's CI within +-{FLAT}) and the end point's CI excludes 1.5"
    else:
        v, why = "unresolved", "d's CI and the end point's CI allow both"
    out.update(verdict=v, reason=why, start={name: start[name], "beta": start["beta_F"], "ci": start["beta_F_ci_verdict"]},
               end={name: end[name], "beta": end["beta_F"], "ci": end["beta_F_ci_verdict"]}, d=float(d), d_ci=d_ci)
    if name == "v":                                  # the talk's own change over the same range (where it has data)
        tv = np.array(sorted(TALK_BETA["v"]))
        tb = np.array([TALK_BETA["v"][x][0] for x in tv])
        a, b = max(end["v"], tv[0]), min(start["v"], tv[-1])
        if a < b:
            lo, hi = np.interp(np.log10([a, b]), np.log10(tv), tb)
            out["talk_change"] = float(lo - hi)
            out["talk_range"] = [float(a), float(b)]
        out["our_change"] = float(end["beta_F"] - start["beta_F"])
    return out


def offset_verdict(fit: dict, W_max: float) -> dict:
    a, (lo, hi) = fit["a"], fit["a_ci"]
    F_top = fit["a"] + fit["b"] * W_max
    out = {"claim": "F = a + b W with a != 0", **fit, "F_at_W_max": F_top}
    if not np.isfinite(a):
        return {**out, "verdict": "unresolved", "reason": f"{fit['n']} runs in the W scan (3 needed)"}
    if lo > 0 or hi < 0:
        return {**out, "verdict": "reproduced", "reason": "a's CI excludes 0"}
    if 0.5 * (hi - lo) < OFFSET_NEGLIGIBLE * F_top:
        return {**out, "verdict": "refuted", "reason": f"a's CI contains 0 and is narrower than +-{OFFSET_NEGLIGIBLE:.0%}"
                f" of F at W = {W_max:g}"}
    return {**out, "verdict": "unresolved", "reason": "a's CI contains 0 but is too wide to exclude an offset"}


def slope_verdict(fit: dict, F_ref: float) -> dict:
    b, (lo, hi) = fit["b"], fit["b_ci"]
    out = {"claim": "F rises with v", **fit, "slope_per_decade": b}
    if not np.isfinite(b):
        return {**out, "verdict": "unresolved", "reason": f"{fit['n']} runs in the v scan at >= 2 velocities needed (3)"}
    if lo > 0:
        return {**out, "verdict": "reproduced", "reason": "the slope's CI is above 0"}
    if hi < 0:
        return {**out, "verdict": "refuted", "reason": "F falls with v (the slope's CI is below 0)"}
    if 0.5 * (hi - lo) < SLOPE_NEGLIGIBLE * F_ref:
        return {**out, "verdict": "refuted", "reason": f"the slope's CI contains 0 and is narrower than "
                f"+-{SLOPE_NEGLIGIBLE:.0%} of F per decade"}
    return {**out, "verdict": "unresolved", "reason": "the slope's CI contains 0 but is too wide"}


def cost_to_settle(g: dict, target=TARGET_EVENTS) -> dict:
    """Drive, steps and core-hours at the measured rates for ``target`` events at or above s_min at g."""
    per_d = g["tail_per_diameter_F"]
    if not (per_d > 0):
        per_d = 1.0 / g["drive"]                         # fewer than one: at most one per the drive run
        bound = "upper bound on the rate (no event above s_min)"
    else:
        bound = ""
    drive = target / per_d
    steps = drive / g["v"] / g["dt"]
    core_h = steps * g["n_free"] / g["rate"] / 3600.0
    more = max(drive - g["drive"], 0.0)
    return {"k": g["k"], "W": g["W"], "v": g["v"], "tail_events": g["n_tail_F"], "drive_done": g["drive"],
            "drive_needed": float(drive), "steps": float(steps), "core_hours": float(core_h),
            "core_hours_more": float(core_h * more / drive), "note": bound}


# ----------------------------------------------------------------------------- figures
def fig_beta(scans, path):
    from frictionfem.granular.shear.run import save_fig
    fig = _figure(4.3, 12.5)
    for j, name in enumerate(("k", "W", "v")):
        ax = fig.add_subplot(1, 3, j + 1)
        sel = scans[name]
        for key, mk, lab, off in (("F", "o", r"force drops $\Delta F$", 1.0), ("X", "s", r"plate slips $\Delta X$", 1.04)):
            pts = [g for g in sel if g[f"beta_{key}"] is not None]
            if pts:
                x = np.array([g[name] for g in pts]) * (off if LOG_AXIS[name] else 1.0)
                x = x if LOG_AXIS[name] else x + (off - 1.0) * 5
                b = np.array([g[f"beta_{key}"] for g in pts])
                ci = np.array([g[f"beta_{key}_ci"] for g in pts])
                line = ax.errorbar(x, b, yerr=[b - ci[:, 0], ci[:, 1] - b], fmt=mk + "-", ms=4, capsize=2,
                                   label=lab + " (95 % bootstrap CI)")
                if key == "F":                       # the verdict's interval: with the exact one (thin)
                    cv = np.array([g["beta_F_ci_verdict"] for g in pts])
                    ax.vlines(x, cv[:, 0], cv[:, 1], color=line[0].get_color(), lw=0.6, alpha=0.7,
                              label=r"$\Delta F$: union with the exact $\chi^2$ interval (used by the verdict)")
                for xi, bi, g in zip(x, b, pts):
                    ax.annotate(f"{g[f'n_tail_{key}']}", (xi, bi), textcoords="offset points", xytext=(4, 4), fontsize=6)
        none = [g for g in sel if g["beta_F"] is None]
        for g in none:
            ax.axvline(g[name], color="0.8", lw=6, alpha=0.5)
        tx = sorted(TALK_BETA[name])
        tb = np.array([TALK_BETA[name][x] for x in tx])
        ax.errorbar(tx, tb[:, 0], yerr=tb[:, 1], fmt="D:", mfc="none", color="0.4", ms=5, capsize=2,
                    label="the talk (its ± as printed)")
        ax.axhline(1.5, color="k", ls="--", lw=0.8, label="mean field 1.5")
        if LOG_AXIS[name]:
            ax.set_xscale("log")
            ticks = sorted(set(tx) | {g[name] for g in sel})
            ax.set_xticks(ticks, [f"{t:g}" for t in ticks], fontsize=7)
            ax.minorticks_off()
        ax.set_ylim(0.5, 2.6)
        ax.set_xlabel(LABEL[name] + " (talk units)")
        ax.set_ylabel(r"$\beta'$")
        ax.grid(True, which="both", alpha=0.3)
        fixed = {"k": f"W = 4.5, v = {sel[0]['v']:g}" if sel else "", "W": f"k = 0.05, v = {sel[0]['v']:g}" if sel else "",
                 "v": "k = 0.05, W = 4.5"}[name]
        ax.set_title(f"{LABEL[name]} scan ({fixed}); grey: no fit", fontsize=8)
        ax.legend(fontsize=6, loc="upper left")
    save_fig(fig, path)


def fig_friction(scans, fitW, fitv, path):
    from frictionfem.granular.shear.run import save_fig
    fig = _figure(4.3, 15.0)
    ax = fig.add_subplot(1, 3, 1)
    runs = [p for g in scans["W"] for p in g["runs"]]
    if runs:
        ax.plot([p["W"] for p in runs], [p["F_mean"] for p in runs], "o", ms=4, mfc="none", label="F̄, one run (packing)")
        ax.plot([p["W"] for p in runs], [p["F_max_mean"] for p in runs], "s", ms=4, mfc="none", color="C2",
                label="mean maximum F before a slip")
        if np.isfinite(fitW["a"]):
            xx = np.linspace(0, max(p["W"] for p in runs) * 1.05, 50)
            ax.plot(xx, fitW["a"] + fitW["b"] * xx, "-", color="C0",
                    label=f"F̄ = {fitW['a']:.3f} [{fitW['a_ci'][0]:.3f}, {fitW['a_ci'][1]:.3f}] + {fitW['b']:.4f} W")
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_xlim(left=0)
    ax.set_xlabel("load W (talk units)")
    ax.set_ylabel("friction force (talk units)")
    ax.set_title(f"F̄ against W (k = 0.05, v = {scans['W'][0]['v']:g})" if scans["W"] else "W scan: no runs", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax = fig.add_subplot(1, 3, 2)
    if runs:
        W = np.array([p["W"] for p in runs])
        ax.errorbar(W, [p["F_mean"] / p["W"] for p in runs], yerr=[p["F_mean_sem"] / p["W"] for p in runs], fmt="o",
                    ms=4, mfc="none", capsize=2, label="F̄/W, one run (± 10-block error)")
        for g in scans["W"]:
            if g["stick_fraction"] < 0.02:
                ax.annotate("steady sliding", (g["W"], g["F_mean"] / g["W"]), textcoords="offset points",
                            xytext=(4, 6), fontsize=6)
        if np.isfinite(fitW["a"]):
            xx = np.linspace(W.min() * 0.9, W.max() * 1.05, 50)
            ax.plot(xx, fitW["a"] / xx + fitW["b"], "-", lw=1, color="C0", label="the line of the left panel, over W")
    ax.set_xlim(left=0)
    ax.set_xlabel("load W (talk units)")
    ax.set_ylabel("effective friction coefficient F̄/W")
    ax.set_title("F̄/W against W: Amontons is a flat line", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax = fig.add_subplot(1, 3, 3)
    runs = [p for g in scans["v"] for p in g["runs"]]
    if runs:
        ax.errorbar([p["v"] for p in runs], [p["F_mean"] for p in runs], yerr=[p["F_mean_sem"] for p in runs],
                    fmt="o", ms=4, mfc="none", capsize=2, label="F̄, one run (± 10-block error)")
        if np.isfinite(fitv["b"]):
            xx = np.logspace(math.log10(min(p["v"] for p in runs)), math.log10(max(p["v"] for p in runs)), 20)
            ax.plot(xx, fitv["a"] + fitv["b"] * np.log10(xx), "-", color="C0",
                    label=f"slope {fitv['b']:.3f} [{fitv['b_ci'][0]:.3f}, {fitv['b_ci'][1]:.3f}] per decade")
        ax.set_xscale("log")
    ax.set_xlabel("drive velocity v")
    ax.set_ylabel("time-averaged friction force F̄ (talk units)")
    ax.set_title("F̄ against v (k = 0.05, W = 4.5)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    save_fig(fig, path)


def fig_pdf(scans, path):
    from frictionfem.granular.shear.run import plot_pdf, save_fig
    fig = _figure(4.3, 13.0)
    for j, name in enumerate(("k", "W", "v")):
        ax = fig.add_subplot(1, 3, j + 1)
        for i, g in enumerate(scans[name]):
            S = np.concatenate([p["dF"] for p in g["runs"]]) / g["runs"][0]["scale"]
            S = S[S > 0]
            if S.size < 3:
                ax.plot([], [], " ", label=f"{name} = {g[name]:g}: {S.size} events (not drawn)")
                continue
            pdf = E.log_binned_pdf(S, 10)
            fit = ({"beta": g["beta_F"], "s_min": g["s_min_F"], "s_max": None, "n": g["n_tail_F"]}
                   if g["beta_F"] is not None else {})
            lab = f"{name} = {g[name]:g}: " + (f"β′ = {g['beta_F']:.2f} (n = {g['n_tail_F']})" if fit else
                                              f"{g['n_tail_F']} above s_min, no fit")
            plot_pdf(ax, pdf, fit, lab, color=f"C{i}", marker="osD^v<>"[i % 7])
        if ax.containers:
            ax.set_xscale("log")
            ax.set_yscale("log")
        ax.set_xlabel(r"force drop $S = \Delta F$ (talk units)")
        ax.set_ylabel("P(S)")
        ax.set_title(f"{LABEL[name]} scan, events of all packings", fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    save_fig(fig, path)


# ----------------------------------------------------------------------------- report
def _fmt_ci(x, ci, nd=2):
    return "—" if x is None else f"{x:.{nd}f} [{ci[0]:.{nd}f}, {ci[1]:.{nd}f}]"


def _ci_only(ci, nd=2):
    return f"[{ci[0]:.{nd}f}, {ci[1]:.{nd}f}]"


def verdict_md(scans, verdicts, costs, groups, v_kw, wall) -> str:
    L = ["| k | W | v | runs | drive (ℓ₀) | events | ≥ s_min | β′(ΔF) [bootstrap 95 %] | exact 95 % | β′(ΔX) [bootstrap 95 %] | F̄ | F̄/W | stick |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for g in groups:
        L.append(f"| {g['k']:g} | {g['W']:g} | {g['v']:g} | {g['n_runs']} | {g['drive']:.0f} | {g['n_events']} | "
                 f"{g['n_tail_F']} | {_fmt_ci(g['beta_F'], g['beta_F_ci'])} | {_ci_only(g['beta_F_ci_exact']) if g['beta_F'] is not None else '—'} | "
                 f"{_fmt_ci(g['beta_X'], g['beta_X_ci'])} | "
                 f"{g['F_mean']:.3f} ± {g['F_mean_err']:.3f} | {g['F_mean'] / g['W']:.3f} | {g['stick_fraction']:.2f} |")
    L += ["", "| claim | verdict | evidence |", "|---|---|---|"]
    for key in ("beta_v", "beta_k", "beta_W", "offset", "F_v"):
        vd = verdicts[key]
        if key.startswith("beta"):
            ev = vd["reason"]
            if "d" in vd:
                ev = (f"β′ {_fmt_ci(vd['start']['beta'], vd['start']['ci'])} → {_fmt_ci(vd['end']['beta'], vd['end']['ci'])}; "
                      f"d = {vd['d']:+.2f} [{vd['d_ci'][0]:+.2f}, {vd['d_ci'][1]:+.2f}]; " + ev)
                if "talk_change" in vd:
                    ev += (f"; the talk's change over v = {vd['talk_range'][1]:g} → {vd['talk_range'][0]:g}: "
                           f"{vd['talk_change']:+.2f}, ours over the scan {vd['our_change']:+.2f}")
        elif key == "offset":
            ev = (f"a = {vd['a']:.3f} [{vd['a_ci'][0]:.3f}, {vd['a_ci'][1]:.3f}], b = {vd['b']:.4f} "
                  f"[{vd['b_ci'][0]:.4f}, {vd['b_ci'][1]:.4f}] ({vd['n']} runs); " + vd["reason"]) if np.isfinite(vd["a"]) else vd["reason"]
        else:
            ev = (f"dF̄/dlog₁₀v = {vd['b']:.3f} [{vd['b_ci'][0]:.3f}, {vd['b_ci'][1]:.3f}] ({vd['n']} runs); "
                  + vd["reason"]) if np.isfinite(vd["b"]) else vd["reason"]
        L.append(f"| {vd['claim']} | **{vd['verdict']}** | {ev} |")
    L += ["", "Cost to settle (100 events at or above s_min per point, at the measured rates):", "",
          "| claim | k | W | v | events ≥ s_min so far | drive done (ℓ₀) | drive needed (ℓ₀) | core-hours in all | core-hours more |",
          "|---|---|---|---|---|---|---|---|---|"]
    for key, cs in costs.items():
        for c in cs:
            L.append(f"| {key} | {c['k']:g} | {c['W']:g} | {c['v']:g} | {c['tail_events']} | {c['drive_done']:.0f} | "
                     f"{c['drive_needed']:.0f} | {c['core_hours']:.3g} | {c['core_hours_more']:.3g}{' (' + c['note'] + ')' if c['note'] else ''} |")
    L += ["", f"k and W scans at v = {v_kw:g}; analysis {wall:.1f} s."]
    return "\n".join(L) + "\n"


def analyse_sweep(sweep_dir: Path, out: Path, talk_length: float, n_boot: int) -> dict:
    t0 = time.perf_counter()
    points = load_points(sweep_dir, talk_length)
    groups = pool(points, n_boot)
    scans, v_kw = scan_of(groups)
    verdicts = {f"beta_{n}": beta_verdict(n, scans[n]) for n in ("v", "k", "W")}
    runsW = [p for g in scans["W"] for p in g["runs"]]
    fitW = line_ci([p["W"] for p in runsW], [p["F_mean"] for p in runsW], [p["F_mean_sem"] for p in runsW])
    verdicts["offset"] = offset_verdict(fitW, max([p["W"] for p in runsW], default=math.nan))
    runsv = [p for g in scans["v"] for p in g["runs"]]
    fitv = line_ci(np.log10([p["v"] for p in runsv]) if runsv else [], [p["F_mean"] for p in runsv],
                   [p["F_mean_sem"] for p in runsv])
    verdicts["F_v"] = slope_verdict(fitv, float(np.mean([p["F_mean"] for p in runsv])) if runsv else math.nan)
    costs = {}
    for key in ("beta_v", "beta_k", "beta_W"):
        if verdicts[key]["verdict"] == "unresolved":
            costs[key] = [cost_to_settle(g) for g in scans[key.split("_")[1]] if g["n_tail_F"] < TARGET_EVENTS]
    fig_beta(scans, out / "beta.png")
    fig_friction(scans, fitW, fitv, out / "friction.png")
    fig_pdf(scans, out / "pdf.png")
    cols = ["k", "W", "v", "n_runs", "drive", "n_events", "n_tail_F", "n_tail_X", "tail_per_diameter_F", "beta_F",
            "beta_F_lo", "beta_F_hi", "beta_F_exact_lo", "beta_F_exact_hi", "beta_X", "beta_X_lo", "beta_X_hi", "s_min_F", "s_min_X", "F_mean",
            "F_mean_err", "F_mean_sem_block", "F_mean_sem_between", "F_max_mean", "stick_fraction", "rate", "core_s"]
    table = {c: [] for c in cols}
    for g in groups:
        for c in cols:
            if c.endswith("_exact_lo") or c.endswith("_exact_hi"):
                table[c].append(g[c[:-9] + "_ci_exact"][0 if c.endswith("_lo") else 1])
            elif c.endswith("_lo") or c.endswith("_hi"):
                table[c].append(g[c[:-3] + "_ci"][0 if c.endswith("_lo") else 1])
            else:
                table[c].append(g[c])
    rundir.write_csv_atomic(out / "scans.csv", table)
    wall = time.perf_counter() - t0
    rundir.write_text_atomic(out / "verdict.md", verdict_md(scans, verdicts, costs, groups, v_kw, wall))
    clean = {"sweep": str(sweep_dir), "talk_length": talk_length, "n_boot": n_boot, "v_kw": v_kw,
             "n_runs": len(points), "core_hours": sum(p["core_s"] for p in points) / 3600.0,
             "verdicts": verdicts, "costs": costs,
             "scans": {n: [{k: g[k] for k in ("k", "W", "v", "n_runs", "n_events", "n_tail_F", "beta_F", "beta_F_ci",
                                             "beta_F_ci_exact", "beta_X", "beta_X_ci", "F_mean", "F_mean_err", "drive")} for g in s]
                       for n, s in scans.items()}}
    rundir.write_json_atomic(out / "verdict.json", clean)
    return clean


# ----------------------------------------------------------------------------- the quick sweep (CI)
def quick_sweep(out: Path):
    """A 60-grain cell (Lx = 10, so the talk's k and W times 10/400): two values per scan, one or two
    packings, five short runs.  Exercises the whole chain in < 1 min; says nothing physical."""
    from frictionfem.sweep import run_sweep, sweep_from_dict
    s = 10.0 / 400.0
    pts = [{"plate.W": 4.5 * s, "plate.k": 0.05 * s, "plate.v": 1e-2, "grains.seed": seed} for seed in (1, 2)]
    pts += [{"plate.W": 1.5 * s, "plate.k": 0.05 * s, "plate.v": 1e-2, "grains.seed": 1},
            {"plate.W": 4.5 * s, "plate.k": 0.5 * s, "plate.v": 1e-2, "grains.seed": 1},
            {"plate.W": 4.5 * s, "plate.k": 0.05 * s, "plate.v": 3e-2, "grains.seed": 1}]
    sw = sweep_from_dict({"base": str(ROOT / "models" / "granular_shear.toml"), "kind": "shear",
                          "set": {"grains.n": 60, "cell.Lx": 10.0, "run.t_pack": 600.0, "run.t_shear": 2000.0,
                                  "run.t_transient": 200.0, "events.min_tail": 5, "output.series": False},
                          "points": pts}, "<quick>")
    run_sweep(sw, jobs=2, out=out, progress=False)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sweep", nargs="?", help="folder of a finished (or partly finished) kind = 'shear' sweep")
    ap.add_argument("--out", help="analysis folder (default: SWEEP/analysis; with --quick: the quick sweep's folder)")
    ap.add_argument("--talk-length", type=float, default=400.0, help="L_ref: the talk's plate length assumed")
    ap.add_argument("--n-boot", type=int, default=2000, help="bootstrap resamples per fit")
    ap.add_argument("--quick", action="store_true", help="run a 60-grain sweep first, then analyse it (CI)")
    ap.add_argument("--force", action="store_true", help="replace the contents of a non-empty output folder")
    args = ap.parse_args(argv)
    if args.talk_length <= 0:
        ap.error(f"--talk-length must be > 0, got {args.talk_length}")
    if args.n_boot < 100:
        ap.error(f"--n-boot must be >= 100, got {args.n_boot}")
    if args.quick:
        if not args.out:
            ap.error("--quick needs --out")
        base = rundir.prepare_run_dir(args.out, force=args.force)
        sweep_dir, out = base / "sweep", base / "analysis"
        quick_sweep(sweep_dir)
        out.mkdir()
    else:
        if not args.sweep:
            ap.error("give the sweep folder (e.g. runs/shear_talk), or --quick")
        sweep_dir = Path(args.sweep)
        out = rundir.prepare_run_dir(args.out or sweep_dir / "analysis", force=args.force)
    res = analyse_sweep(sweep_dir, out, args.talk_length, args.n_boot)
    for key, vd in res["verdicts"].items():
        print(f"{vd['claim']}: {vd['verdict']} ({vd['reason']})")
    print(f"{res['n_runs']} runs, {res['core_hours']:.2f} core-hours; written to {out}")


if __name__ == "__main__":
    main()
