"""Does mu_M = mu_K + C F_N^(-1/3) hold for the 2D block?  The law study of the block model.

    python studies/law_block.py --quick --out /tmp/law_block_quick            # a small check: H/8, 8 points, ~3-6 min
    nice python studies/law_block.py --sweep models/sweep_law_block_h10.toml --jobs 2 --out runs/law_block_h10
    nice python studies/law_block.py --jobs 2 --out runs/law_block            # the main grid: H/20, resolve_fronts
    python studies/law_block.py --results runs/law_block_h10/results.csv --out runs/law_block_h10   # analyse only
    nice python studies/law_block.py --jobs 2 --out runs/law_block --spot     # and the H/40 spot checks

The grid is a resumable sweep (``frictionfem sweep``; a rerun skips finished points): the default
``models/sweep_law_block.toml`` is the main grid (H/20, ``solver.resolve_fronts = true``, L/H = 2, 4, 8, 16,
8 loads over P_ext = 0.002-0.04, 7 bulk slips); ``models/sweep_law_block_h10.toml`` is the same grid at
H/10 with the adaptive default (the CI tier; at H/10 the default agrees in distribution with a fixed-step
reference at dt_front/2: ``studies/dt_convergence.py --ensemble 8 --mesh 0.1``).

Output in --out (besides the sweep's ``results.csv``, ``sweep.json`` and ``points/``):

* ``fits.json``: per L the exponent a of mu_M_steady - mu_K = C F_N^a with a bootstrap 95 % CI, R^2 and n,
  fitted where the front is short, ell_c < L/2 (``frictionfem.fit.fit_rows``), and one global fit over
  all L.  By default ell_c is the 1D sheet's linear-theory ell_c at the block's L and P_ext (after-slip
  state; column ``ell_c_1d``): it depends on the parameters only, it is the rule of the 1D study (so the
  exponents compare), and the measured front lengths of short blocks do not separate the mu_S plateau
  (ell_c,two-line ~ L/2 at every load at L/H = 2).  ``--ell auto`` uses the measured columns as
  ``frictionfem fit`` does;
  the same for mu_M_first;
* ``collapse.json``: for F_N, P_ext, L/ell_c (ell_c: the 1D theory's, ``ell_c_1d``) and
  F_N*L, the rms scatter of ln(mu_M_steady - mu_K) about one power law of that variable over the
  points of the per-L fits, ranked (smallest first);
* ``law_block.png``: mu_M_steady - mu_K against F_N, one colour per L with the fits drawn (filled: fitted,
  open: outside the range), and on the same axes the 1D sheet at the same L and P_ext (its numerics,
  crosses, from ``models/oned_otsuki2013.toml``; its linear theory, dashed) unless ``--no-oned``; other
  grids given by ``--compare CSV[:LABEL]`` as open squares and the spot checks as open stars;
* ``oned.csv``: those 1D points;
* ``table.md``: the fits and the collapse ranking as Markdown tables;
* ``cost.json`` (while points are unfinished): the projected core-hours of the rest, from a fit of the
  finished points' wall times to L^p P_ext^q (``cost_projection``);
* with ``--spot [SWEEP]``: the mesh spot checks.  The spot sweep (default
  ``models/sweep_law_block_h40.toml``: the same settings at H/40, 3 points) runs into ``OUT/spot/``
  (resumable too), and every spot point is set against the main grid's point at the same L and P_ext:
  the relative differences of mu_M_first and of the cycle mean mu_M_steady, the latter with the
  standard error of the difference, and the verdict against the 2 % bar on the cycle mean
  (``spot.json``, ``spot.md``, and a table in ``table.md``).

Everything is also printed.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "studies"))

SWEEP = ROOT / "models" / "sweep_law_block.toml"
SPOT_SWEEP = ROOT / "models" / "sweep_law_block_h40.toml"
SPOT_TOL = 0.02          # the agreement asked for on the cycle mean, relative
ONED_MODEL = ROOT / "models" / "oned_otsuki2013.toml"
COLLAPSE_VARS = ("F_N", "P_ext", "L/ell_c", "F_N*L")
QUICK = {"base": str(ROOT / "models" / "otsuki2013_2d.toml"), "kind": "block",
         "description": "law_block --quick: H/8, V = 1e-4 (a small check, not physics)",
         "set": {"mesh.element_size": 0.125, "loading.V": 1e-4, "loading.n_slip_events": 4, "loading.U_max": 1.0,
                 "output.vtk": False, "output.plots": False},
         "grid": {"geometry.L": [2.0, 4.0], "loading.P_ext": [0.004, 0.008, 0.016, 0.032]}}


def run_grid(sweep, out: Path, jobs: int) -> list[dict]:
    """Run (or resume) the sweep into ``out`` and return its rows."""
    from frictionfem.sweep import read_results, run_sweep
    res = run_sweep(sweep, jobs=jobs, out=out)
    return read_results(res.results_csv if hasattr(res, "results_csv") else out / "results.csv")


MIN_LOADS = 3      # a load exponent needs at least 3 loads at each length


def check_loads(sweep) -> None:
    """Refuse, before any run, a sweep that cannot give a load exponent: every length of its grid needs
    at least :data:`MIN_LOADS` distinct values of ``loading.P_ext``."""
    per_L: dict = {}
    for p in sweep.points:
        per_L.setdefault(float(p.config.geometry.L), set()).add(float(p.config.loading.P_ext))
    few = {L: sorted(v) for L, v in per_L.items() if len(v) < MIN_LOADS}
    if few:
        raise ValueError(f"loading.P_ext takes fewer than {MIN_LOADS} values at "
                         + ", ".join(f"geometry.L = {L:g} ({', '.join(f'{x:g}' for x in v)})" for L, v in few.items())
                         + f"; a load exponent needs at least {MIN_LOADS} loads per length in the sweep's grid")


def add_ell_c_1d(rows) -> None:
    """Add ``ell_c_1d``: the 1D sheet's linear-theory ell_c (after-slip state) at each row's L, H and P_ext,
    a front length that depends on the parameters only (``--ell ell_c_1d``)."""
    from frictionfem.oned import theory
    from frictionfem.oned.config import load_config
    for r in rows:
        try:
            L, P = float(r["L"]), float(r["P_ext"])
            H = float(r.get("H", r.get("geometry.H", 1.0)))
            H = H if math.isfinite(H) else 1.0
            cfg = load_config(ONED_MODEL, [f"geometry.L={L!r}", f"loading.P_ext={P!r}", f"geometry.H={H!r}"])
            pr = dict(theory.params_from_config(cfg), initial_stress="kinetic")
            r["ell_c_1d"] = float(theory.ell_c(P, L, pr))
        except Exception:  # noqa: BLE001 - a row the theory cannot take keeps NaN (outside every range)
            r["ell_c_1d"] = math.nan


def fits(rows, y: str = "mu_M_steady", ell: str = "auto") -> dict:
    """Per-L fits and one global fit of y - mu_K = C F_N^a in the short-front regime."""
    from frictionfem.fit import fit_rows
    ok = [r for r in rows if r.get("status") == "ok"]
    per_L = fit_rows(ok, x="F_N", y=y, by="geometry.L", y0="mu_K", ell=ell, n_boot=2000, seed=0)
    col = per_L.get("ell")
    if not isinstance(col, str):
        # chosen per group: the global fit takes the column most groups used
        used = [g.get("range", {}).get("front_column") for g in per_L["groups"]]
        used = [c for c in used if c]
        col = max(set(used), key=used.count) if used else "none"
    glob = fit_rows(ok, x="F_N", y=y, by=None, y0="mu_K", ell=col, n_boot=2000, seed=0)
    glob["groups"] = [dict(g, group="all L") for g in glob["groups"]]
    return {"y": y, "per_L": per_L, "global": glob}


def _front_col(fit: dict) -> str:
    e = fit["global"].get("ell") or fit["per_L"].get("ell")
    return e if isinstance(e, str) and e not in ("auto", "none") else "ell_c_two_line"


def fitted_rows(rows, fit: dict) -> list[dict]:
    """The rows inside the fit range of their L's per-L fit (what the collapse test ranks)."""
    out = []
    for L, g in _groups_by_L(fit).items():
        xs = {round(p["x"], 12) for p in g.get("points", []) if p.get("in_range")}
        out += [r for r in rows if r.get("status") == "ok" and float(r["L"]) == L
                and round(float(r["F_N"]), 12) in xs and float(r["mu_M_steady"]) > float(r["mu_K"])]
    return out


def collapse(rows, fit: dict) -> list[dict]:
    """Scatter of ln(mu_M_steady - mu_K) about one power law of each candidate variable, over the
    points of the per-L fits, ranked; L/ell_c uses the 1D theory's ell_c (``ell_c_1d``) when the rows
    carry it, else the measured ell_c_two_line of the first cycle."""
    from collapse import scatter_about_power_law
    col = "ell_c_1d" if "ell_c_1d" in (rows[0] if rows else {}) else "ell_c_two_line"
    rr = [r for r in fitted_rows(rows, fit) if math.isfinite(float(r.get(col, math.nan)))]
    if len(rr) < 3:
        return []
    c = lambda k: np.array([float(r[k]) for r in rr])  # noqa: E731
    L, F, P, lc = c("L"), c("F_N"), c("P_ext"), c(col)
    d = c("mu_M_steady") - c("mu_K")
    X = {"F_N": F, "P_ext": P, "L/ell_c": L / lc, "F_N*L": F * L}
    out = []
    for name in COLLAPSE_VARS:
        rms, slope = scatter_about_power_law(X[name], d)
        out.append({"variable": name, "rms_ln_residual": rms, "slope": slope, "n": len(rr),
                    "ell_c": col if name == "L/ell_c" else ""})
    out.sort(key=lambda e: (not math.isfinite(e["rms_ln_residual"]), e["rms_ln_residual"]))
    return out


def _oned_point(L: float, P: float, n_slip: int) -> dict:
    """The 1D sheet at the block's L and P_ext: its numerics (steady cycles) and linear theory."""
    from frictionfem.oned import theory
    from frictionfem.oned.config import load_config
    from frictionfem.oned.model import simulate
    u_max = max(0.2, 4.0 * n_slip * 0.38 * P * L * L)
    cfg = load_config(ONED_MODEL, [f"geometry.L={L!r}", f"loading.P_ext={P!r}", f"loading.n_slip_events={n_slip}",
                                   f"loading.U_max={u_max!r}", "output.plots=false"])
    t0 = time.perf_counter()
    s = simulate(cfg).summary
    pr = dict(theory.params_from_config(cfg), initial_stress="kinetic")
    val, bound, _why = theory.mu_M_theory_bound(P, L, pr)
    return {"L": L, "P_ext": P, "F_N": P * L, "mu_K": cfg.friction.mu_K, "mu_M_first": s["mu_M_first"],
            "mu_M_steady": s["mu_M_steady"], "mu_M_steady_stderr": s["mu_M_steady_stderr"],
            "mu_M_linear_theory": float(val), "theory_bound": bound or "", "n_cycles": len(s["mu_M"]),
            "wall_s": time.perf_counter() - t0}


def oned_rows(rows, jobs: int, n_slip: int = 7, have=()) -> list[dict]:
    """The 1D points at every (L, P_ext) of ``rows``; those in ``have`` (an earlier oned.csv) are kept."""
    from joblib import Parallel, delayed
    known = {(q["L"], q["P_ext"]): q for q in have}
    pts = sorted({(float(r["L"]), float(r["P_ext"])) for r in rows if r.get("status") == "ok"})
    todo = [p for p in pts if p not in known]
    for q in Parallel(n_jobs=jobs)(delayed(_oned_point)(L, P, n_slip) for L, P in todo):
        known[(q["L"], q["P_ext"])] = q
    return [known[p] for p in pts]


def _read_oned(path: Path) -> list[dict]:
    """The 1D points of an earlier run of the study (``oned.csv``), or none."""
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return [{k: (v if k == "theory_bound" else float(v)) for k, v in r.items()} for r in csv.DictReader(fh)]


def _groups_by_L(fit: dict) -> dict:
    out = {}
    for g in fit["per_L"]["groups"]:
        key = g["group"]
        key = key.get("geometry.L") if isinstance(key, dict) else key
        key = key[0] if isinstance(key, (tuple, list)) and key else key
        try:
            out[float(key)] = g
        except (TypeError, ValueError):
            pass
    return out


def plot(rows, fit: dict, oned: list[dict], path: Path, overlays=()) -> Path:
    """The figure ``law_block.png``; ``overlays`` are (label, rows, marker) of other grids drawn with the
    same colour per L (``--compare``, the spot checks), the marker given."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    by_L = _groups_by_L(fit)
    fitted = fitted_rows(rows, fit)
    fig, ax = plt.subplots(figsize=(7.4, 5.4))
    Ls = sorted({float(r["L"]) for r in rows if r.get("status") == "ok"})
    for i, L in enumerate(Ls):
        col = f"C{i}"
        rr = sorted([r for r in rows if float(r["L"]) == L and r.get("status") == "ok"
                     and float(r["mu_M_steady"]) > float(r["mu_K"])], key=lambda r: float(r["F_N"]))
        if rr:
            F = np.array([float(r["F_N"]) for r in rr])
            d = np.array([float(r["mu_M_steady"]) - float(r["mu_K"]) for r in rr])
            e = np.array([float(r.get("mu_M_steady_stderr") or 0.0) for r in rr])
            e = np.where(np.isfinite(e), e, 0.0)
            inr = np.array([any(r is q for q in fitted) for r in rr], dtype=bool)
            ax.errorbar(F[inr], d[inr], yerr=e[inr], fmt="o", color=col, ms=5, capsize=2)
            ax.errorbar(F[~inr], d[~inr], yerr=e[~inr], fmt="o", mfc="none", color=col, ms=5, capsize=2)
        lab = f"2D, L/H = {L:g}"
        g = by_L.get(L)
        if g is not None and g.get("status") == "ok":
            xx = np.geomspace(g["range"]["x_min_used"], g["range"]["x_max_used"], 20)
            ax.plot(xx, g["C"] * xx ** g["a"], "-", color=col)
            lab += f": a = {g['a']:.3f} [{g['a_ci'][0]:.3f}, {g['a_ci'][1]:.3f}]"
        ax.plot([], [], "o-", color=col, label=lab)
        o = sorted([q for q in oned if q["L"] == L], key=lambda q: q["F_N"])
        if o:
            F1 = np.array([q["F_N"] for q in o])
            ax.plot(F1, [q["mu_M_steady"] - q["mu_K"] for q in o], "x", color=col, ms=6)
            th = np.array([q["mu_M_linear_theory"] - q["mu_K"] for q in o])
            m = th > 0
            ax.plot(F1[m], th[m], "--", color=col, lw=1)
    for label, orows, marker in overlays:
        for i, L in enumerate(Ls):
            rr = [r for r in orows if r.get("status") == "ok" and float(r["L"]) == L
                  and float(r["mu_M_steady"]) > float(r["mu_K"])]
            if rr:
                ax.plot([float(r["F_N"]) for r in rr], [float(r["mu_M_steady"]) - float(r["mu_K"]) for r in rr],
                        marker, color=f"C{i}", ms=7, mfc="none", alpha=0.8)
        ax.plot([], [], marker, color="k", mfc="none", label=label)
    if oned:
        ax.plot([], [], "kx", label="1D sheet, numerics (steady cycles)")
        ax.plot([], [], "k--", lw=1, label="1D linear theory (bounded to [μ_K, μ_S])")
    # the guide spans the fitted points, or all points past mu_K when fewer than 3 are fitted
    ok = fitted if len({float(r["F_N"]) for r in fitted}) >= 3 else [
        r for r in rows if r.get("status") == "ok" and float(r["mu_M_steady"]) > float(r["mu_K"])]
    if ok:
        F = np.array([float(r["F_N"]) for r in ok])
        d = np.array([float(r["mu_M_steady"]) - float(r["mu_K"]) for r in ok])
        F0, d0 = float(np.exp(np.mean(np.log(F)))), float(np.exp(np.mean(np.log(d))))
        xx = np.geomspace(F.min(), F.max(), 10)
        ax.plot(xx, 0.85 * d0 * (xx / F0) ** (-1 / 3), "k:", lw=1, label=r"slope $-1/3$ (guide)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$F_N = P_{ext} L$  (units of $E H$)")
    ax.set_ylabel(r"$\mu_M - \mu_K$  (steady cycles, mean $\pm$ s.e.)")
    ax.set_title("2D block, steady cycles: filled = in the per-L fit, open = outside its range", fontsize=10)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    from frictionfem.io.plots import save_png
    save_png(fig, path, dpi=130)          # atomic
    plt.close(fig)
    return path


def table_md(f: dict, cl: list[dict]) -> str:
    """The fits and the collapse ranking as Markdown (``table.md``)."""
    lines = [f"Exponent a of {f['y']} - mu_K = C F_N^a (bootstrap 95 % CI):", "",
             "| L/H | F_N fit range | rule | a | 95 % CI | R² | n |", "|---|---|---|---|---|---|---|"]
    for g in list(f["per_L"]["groups"]) + list(f["global"]["groups"]):
        if g.get("status") != "ok":
            lines.append(f"| {g['group']} | – | – | no fit | {g.get('error', '')[:60]} | | |")
            continue
        rg = g["range"]
        lines.append(f"| {g['group']} | {rg['x_min_used']:.3g}–{rg['x_max_used']:.3g} | {rg.get('rule', '')} | "
                     f"{g['a']:.3f} | [{g['a_ci'][0]:.3f}, {g['a_ci'][1]:.3f}] | {g['r2']:.3f} | {g['n']} |")
    if cl:
        lines += ["", "Collapse (rms of ln(mu_M_steady - mu_K) about one power law, smallest first): "
                  + "; ".join(f"{c['variable']} {c['rms_ln_residual']:.3f} (slope {c['slope']:+.3f})" for c in cl)
                  + f" (n = {cl[0]['n']})."]
    return "\n".join(lines) + "\n"


def _write_json(path: Path, obj) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, default=float), encoding="utf-8")
    tmp.replace(path)


def _print_fit(f: dict) -> None:
    print(f"{f['y']} - mu_K = C F_N^a ({f['per_L'].get('ell_choice', {}).get('reason', '')}):")
    print(f"  {'group':>14s} {'a':>8s} {'95 % CI':>20s} {'R2':>6s} {'n':>3s}  F_N range, rule")
    for g in list(f["per_L"]["groups"]) + list(f["global"]["groups"]):
        if g.get("status") != "ok":
            print(f"  {str(g['group']):>14s}  no fit: {g.get('error', g.get('status'))}")
            continue
        rg = g["range"]
        print(f"  {str(g['group']):>14s} {g['a']:8.3f} [{g['a_ci'][0]:7.3f}, {g['a_ci'][1]:7.3f}] {g['r2']:6.3f} "
              f"{g['n']:3d}  {rg['x_min_used']:.3g}-{rg['x_max_used']:.3g}, {rg.get('rule', '')}")


def cost_projection(rows) -> dict | None:
    """What the unfinished points of the grid will cost, from the finished ones: a least-squares fit of
    ln(wall time) = c + p ln L + q ln P_ext over the finished points with stick-slip cycles (mu_M_steady
    below 0.99 mu_S: the plateau points slide steadily and cost far less), then the projection of every
    pending point.  None when fewer than 3 such points, or a single length, are finished (p undetermined).
    The wall times are those of this machine at its load during the sweep."""
    timed = [r for r in rows if r.get("status") == "ok" and math.isfinite(float(r.get("wall_time_s") or math.nan))]
    done = [r for r in timed if float(r["mu_M_steady"]) < 0.99 * float(r["mu_S"])]
    pending = [r for r in rows if r.get("status") != "ok"]
    Ls = {float(r["L"]) for r in done}
    if len(done) < 3 or len(Ls) < 2:
        return None
    X = np.array([[1.0, math.log(float(r["L"])), math.log(float(r["P_ext"]))] for r in done])
    y = np.array([math.log(float(r["wall_time_s"])) for r in done])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ coef
    proj = []
    for r in pending:
        L, P = float(r["geometry.L"]), float(r["loading.P_ext"])
        proj.append({"L": L, "P_ext": P, "wall_s": float(math.exp(coef[0] + coef[1] * math.log(L)
                                                                   + coef[2] * math.log(P)))})
    per_L: dict = {}
    for q in proj:
        per_L[q["L"]] = per_L.get(q["L"], 0.0) + q["wall_s"]
    # the same with p fixed at 2 (DOFs ~ L times a cycle's duration ~ F_N = P_ext L): a lower estimate
    # when the measured p is larger
    c2, *_ = np.linalg.lstsq(X[:, [0, 2]], y - 2.0 * X[:, 1], rcond=None)
    p2 = sum(math.exp(c2[0] + 2.0 * math.log(q["L"]) + c2[1] * math.log(q["P_ext"])) for q in proj)
    return {"p_L": float(coef[1]), "q_P": float(coef[2]), "rms_ln": float(np.sqrt(np.mean(res ** 2))),
            "pending_core_hours_p2": p2 / 3600,
            "n_fit": len(done), "done_core_hours": sum(float(r["wall_time_s"]) for r in timed) / 3600,
            "pending": proj, "pending_core_hours_by_L": {str(k): v / 3600 for k, v in sorted(per_L.items())},
            "pending_core_hours": sum(per_L.values()) / 3600}


def spot_compare(rows, spot_rows, tol: float = SPOT_TOL) -> list[dict]:
    """Each finished spot point against the main grid's finished point at the same (L, P_ext).

    Returns one dict a pair: L, P_ext, both meshes' mu_M_first and mu_M_steady (with its standard
    error), the relative differences d_first = first_spot/first - 1 and d_steady (likewise), the
    standard error of d_steady from the two cycle means' errors, and ``ok``: |d_steady| <= tol.  A
    spot point whose partner has not finished is reported with ``ok = None``."""
    def key(r):
        return (round(float(r["L"]), 9), round(float(r["P_ext"]), 12))

    main = {key(r): r for r in rows if r.get("status") == "ok"}
    out = []
    for q in spot_rows:
        if q.get("status") != "ok":
            continue
        r = main.get(key(q))
        e = {"L": float(q["L"]), "P_ext": float(q["P_ext"]), "F_N": float(q["F_N"]),
             "mu_M_first_spot": float(q["mu_M_first"]), "mu_M_steady_spot": float(q["mu_M_steady"]),
             "mu_M_steady_stderr_spot": float(q.get("mu_M_steady_stderr") or math.nan),
             "n_slip_events_spot": float(q.get("n_slip_events") or math.nan)}
        if r is None:
            out.append(dict(e, ok=None))
            continue
        f0, s0 = float(r["mu_M_first"]), float(r["mu_M_steady"])
        se0 = float(r.get("mu_M_steady_stderr") or math.nan)
        d_st = e["mu_M_steady_spot"] / s0 - 1.0
        se = math.hypot(e["mu_M_steady_stderr_spot"], se0) / s0
        out.append(dict(e, mu_M_first=f0, mu_M_steady=s0, mu_M_steady_stderr=se0,
                        d_first=e["mu_M_first_spot"] / f0 - 1.0, d_steady=d_st, d_steady_se=se,
                        ok=bool(abs(d_st) <= tol)))
    return out


def spot_md(pairs: list[dict], tol: float = SPOT_TOL, spot_mesh: str = "H/40") -> str:
    """The spot checks as a Markdown table (``spot_mesh``: the spot sweep's element size, for the labels)."""
    lines = [f"Mesh spot checks: {spot_mesh} against the main grid at the same L and P_ext (agreement asked: "
             f"{100 * tol:g} % on the cycle mean):", "",
             f"| L/H | P_ext | mu_M_first grid → {spot_mesh} | d_first | mu_M_steady grid → {spot_mesh} | "
             "d_steady ± s.e. | within |", "|---|---|---|---|---|---|---|"]
    for p in pairs:
        if p["ok"] is None:
            lines.append(f"| {p['L']:g} | {p['P_ext']:g} | – → {p['mu_M_first_spot']:.4f} | | "
                         f"– → {p['mu_M_steady_spot']:.4f} | | H/20 point not finished |")
            continue
        lines.append(f"| {p['L']:g} | {p['P_ext']:g} | {p['mu_M_first']:.4f} → {p['mu_M_first_spot']:.4f} | "
                     f"{100 * p['d_first']:+.2f} % | {p['mu_M_steady']:.4f} → {p['mu_M_steady_spot']:.4f} | "
                     f"{100 * p['d_steady']:+.2f} ± {100 * p['d_steady_se']:.2f} % | {'yes' if p['ok'] else 'NO'} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="sweep and study folder")
    ap.add_argument("--sweep", type=Path, default=SWEEP, help=f"sweep TOML (default {SWEEP.relative_to(ROOT)})")
    ap.add_argument("--quick", action="store_true", help="a small check: H/8, V = 1e-4, L/H = 2 and 4, 4 loads, 4 slips")
    ap.add_argument("--results", type=Path, default=None,
                    help="analyse an existing results.csv instead of running; a folder (docs/results/data): the "
                         "whole report from the study's committed CSV files (studies/law_block_report.py)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-oned", action="store_true", help="leave out the 1D sheet on the figure")
    ap.add_argument("--ell", default="ell_c_1d",
                    help="front-length column of the range rule ell < L/2: ell_c_1d (default: the 1D linear theory's "
                         "ell_c at the block's L and P_ext, the rule of studies/law_oned.py), auto (as frictionfem "
                         "fit), ell_c, ell_c_two_line, or none")
    ap.add_argument("--spot", nargs="?", type=Path, const=SPOT_SWEEP, default=None, metavar="SWEEP",
                    help="also run the mesh spot checks: the spot sweep (default "
                         f"{SPOT_SWEEP.relative_to(ROOT)}, H/40) into OUT/spot, each point against the main grid's "
                         f"at the same L and P_ext ({100 * SPOT_TOL:g} %% on the cycle mean)")
    ap.add_argument("--compare", action="append", default=None, metavar="CSV[:LABEL]",
                    help="draw another grid's results.csv on the figure (open squares, same colour per L), "
                         "e.g. the H/10 study's; repeatable")
    a = ap.parse_args(argv)
    if a.results is not None and a.results.is_dir():
        # the committed study files (docs/results/data): the whole report (studies/law_block_report.py)
        import law_block_report
        return law_block_report.main(["--data", str(a.results), "--out", str(a.out)])
    for path_label in a.compare or []:
        if not Path(path_label.partition(":")[0]).is_file():
            ap.error(f"--compare: no such results file: {path_label.partition(':')[0]}")
    spot_sw = None
    if a.spot is not None:
        from frictionfem.sweep import load_sweep
        try:
            spot_sw = load_sweep(a.spot)            # validated before any run
        except (ValueError, OSError) as e:
            ap.error(f"--spot {a.spot}: {e}")
    if a.jobs < 1:
        ap.error(f"--jobs {a.jobs}: must be >= 1")
    sw = None
    if a.results is None:
        from frictionfem.sweep import load_sweep, sweep_from_dict
        try:
            sw = sweep_from_dict(QUICK, origin="law_block --quick", base_dir=ROOT) if a.quick else load_sweep(a.sweep)
            check_loads(sw)
        except (ValueError, OSError) as e:      # ConfigError is a ValueError
            ap.error(f"--sweep {a.sweep}: {e}")
    a.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if a.results is not None:
        from frictionfem.sweep import read_results
        if a.results.resolve() != (a.out / "results.csv").resolve():
            shutil.copyfile(a.results, a.out / "results.csv")
        rows = read_results(a.out / "results.csv")
    else:
        rows = run_grid(sw, a.out, a.jobs)
    t_grid = time.perf_counter() - t0
    done = [r for r in rows if r.get("status") == "ok"]
    print(f"{len(done)} of {len(rows)} points finished ({t_grid:.0f} s)")
    if len(done) < 3:
        raise SystemExit("law_block: fewer than 3 finished points: nothing to fit yet (rerun to resume the sweep)")
    add_ell_c_1d(rows)
    if a.ell not in ("auto", "none") and a.ell not in rows[0]:
        raise SystemExit(f"--ell {a.ell!r}: no such column; allowed: auto, none, ell_c, ell_c_two_line, ell_c_1d")
    f_st, f_first = fits(rows, "mu_M_steady", a.ell), fits(rows, "mu_M_first", a.ell)
    _print_fit(f_st)
    _print_fit(f_first)
    col = _front_col(f_st)
    cl = collapse(rows, f_st)
    print("collapse of ln(mu_M_steady - mu_K) onto one power law (rms of the residuals, smallest first):")
    for c in cl:
        print(f"  {c['variable']:>8s}: rms {c['rms_ln_residual']:.4f}, slope {c['slope']:+.3f} (n = {c['n']})")
    oned = []
    if not a.no_oned:
        oned = oned_rows(rows, a.jobs, n_slip=4 if a.quick else 7, have=_read_oned(a.out / "oned.csv"))
        keys = list(oned[0]) if oned else []
        tmp = a.out / "oned.csv.tmp"
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, keys)
            w.writeheader()
            w.writerows(oned)
        tmp.replace(a.out / "oned.csv")
    cost = cost_projection(rows)
    if cost is not None and cost["pending"]:
        print(f"cost: {cost['done_core_hours']:.2f} core-hours so far; the {len(cost['pending'])} unfinished points "
              f"need about {cost['pending_core_hours']:.1f} core-hours more ("
              + ", ".join(f"L/H = {float(k):g}: {v:.1f}" for k, v in cost["pending_core_hours_by_L"].items())
              + f"), from wall ~ L^{cost['p_L']:.2f} P_ext^{cost['q_P']:.2f} fitted to {cost['n_fit']} finished "
              f"stick-slip points (rms {cost['rms_ln']:.2f} in ln); {cost['pending_core_hours_p2']:.1f} core-hours "
              "if the cost grew only as L^2 (DOFs x cycle duration)")
        _write_json(a.out / "cost.json", cost)
    _write_json(a.out / "fits.json", {"mu_M_steady": f_st, "mu_M_first": f_first, "front_column": col})
    _write_json(a.out / "collapse.json", {"front_column": col, "ranking": cl})
    md = table_md(f_st, cl) + "\n" + table_md(f_first, [])
    from frictionfem.sweep import read_results as read_csv
    overlays = []
    for path_label in a.compare or []:
        cpath, _, clabel = path_label.partition(":")
        overlays.append((clabel or Path(cpath).parent.name, read_csv(cpath), "s"))
    pairs = None
    if spot_sw is not None:
        from frictionfem.io.rundir import write_text_atomic
        spot_rows = run_grid(spot_sw, a.out / "spot", a.jobs)
        mesh = f"H/{1.0 / float(spot_sw.points[0].config.mesh.element_size):g}"
        overlays.append((f"{mesh} spot checks", spot_rows, "*"))
        pairs = spot_compare(rows, spot_rows)
        _write_json(a.out / "spot.json", {"sweep": str(a.spot), "spot_mesh": mesh, "tolerance": SPOT_TOL,
                                          "pairs": pairs})
        smd = spot_md(pairs, spot_mesh=mesh)
        print(smd)
        write_text_atomic(a.out / "spot.md", smd)
        md += "\n" + smd
    png = plot(rows, f_st, oned, a.out / "law_block.png", overlays)
    tmp = a.out / "table.md.tmp"
    tmp.write_text(md, encoding="utf-8")
    tmp.replace(a.out / "table.md")
    print(f"wrote {a.out / 'fits.json'}, {a.out / 'collapse.json'}, {png} ({time.perf_counter() - t0:.0f} s)")
    return {"fits": f_st, "fits_first": f_first, "collapse": cl, "rows": rows, "oned": oned, "spot": pairs}


if __name__ == "__main__":
    main()
