"""Does mu_M = mu_K + C F_N^(-1/3) hold for the 1D sheet?  The law study of the 1D model.

    python studies/law_oned.py --quick --out /tmp/law_oned_quick     # CI: < 60 s
    nice python studies/law_oned.py --jobs 2 --out runs/law_oned      # the full study

Grid: pressure profiles uniform and moment; L in {4, 8, 16, 32, 64}; at every L, 17 loads with
P_ext L^2 log-spaced over [0.03, 3] (8 per decade over 2 decades of F_N = P_ext L, the same range
of L/ell_c at every L, since the linear theory's ell_c/L depends on P_ext L^2 only for the
uniform profile); the reference parameters otherwise (models/oned_otsuki2013.toml); 400 nodes;
solver.dt_max = 0.05 up to P_ext L^2 = 0.5 and 0.05 P_ext L^2/0.5 above (dt_max_rule; --dt-max D for one
fixed value); 6 bulk slips per point, so that mu_M_steady is the mean of the 5 cycles after a bulk slip
(the virgin first peak is reported apart).

Output in --out:
* ``results.csv``: one row per point (profile, L, P_ext, F_N, mu_M per cycle, mu_M_steady and its
  standard error, the linear theory's ell_c and mu_M, the theory past ell_c, steps, wall time);
* ``law_oned.png``: mu_M_steady - mu_K against F_N, one colour per L, a panel per profile, the
  fits drawn over their range (filled: in the fit range ell_c < L/2, open: outside);
* ``fits.json``: per (profile, L) the exponent a of mu_M_steady - mu_K = C F_N^a, bootstrap 95 % CI,
  R², n, fit range (frictionfem.fit.fit_rows, range rule ell_c_theory < L/2);
* ``collapse.json``: for F_N, P_ext, L/ell_c (theory), F_N L, P_ext L^2 the rms scatter of
  ln(mu_M_steady - mu_K) about one power law of that variable (points with ell_c < L/2, all L
  pooled, per profile), ranked;
* ``convergence.json``: mu_M_steady at (dx, dt_max) and at (dx/2, dt_max/2) at two loads per profile
  (P_ext L^2 = 0.3 and 3, L = 16; quick: one), each from its own run of CONV_SLIP = 41 bulk slips (quick 21),
  with the relative change, its standard error, the first-cycle change and a verdict against the 0.5 %
  target at 95 % (``<= 0.5 %``, ``> 0.5 %`` or ``not resolved``), and the inverse-variance pooled change.
Everything is also printed.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "studies"))

MODEL = ROOT / "models" / "oned_otsuki2013.toml"
LENGTHS = (4.0, 8.0, 16.0, 32.0, 64.0)
PL2 = tuple(float(x) for x in np.geomspace(0.03, 3.0, 17))
N_NODES = 400
N_SLIP = 6
PROFILES = ("uniform", "moment")
DT_MAX_BASE = 0.05        # the model's solver.dt_max
DT_RULE_PL2 = 0.5         # above this P_ext L^2 the study's dt_max grows with it (dt_max_rule)
CONV_SLIP = 41            # bulk slips of a convergence pilot run: 40 steady cycles
CONV_SE = 0.002           # target standard error of the relative change (0.2 %): then a change of 0.1 % is
                          # resolved against the 0.5 % target at 95 % (0.1 + 1.96 x 0.2 <= 0.5)
CONV_SLIP_MAX = 1000      # cap on the bulk slips of a long convergence run (loading.n_slip_events <= 1000)
QUICK = {"lengths": (4.0, 8.0), "pl2": (0.6, 1.2, 2.4), "n_nodes": 101, "n_slip": 3, "conv_slip": 21}
COLLAPSE_VARS = ("F_N", "P_ext", "L/ell_c", "F_N*L", "P_ext*L^2")


def dt_max_rule(pl2: float) -> float:
    """The study's solver.dt_max at P_ext L^2 = pl2: the model default 0.05 up to P_ext L^2 = 0.5, then
    0.05 P_ext L^2 / 0.5 (0.1 at 1, 0.3 at 3).  The cycle's rod travel, hence its quasi-static time and
    its step count at the cap, grow with P_ext L^2; the cap acts only in the slow creep (the fast phases
    run at the rtol/CFL step), where it was measured not to move mu_M_steady (docs/oned.md §6)."""
    return DT_MAX_BASE * max(1.0, pl2 / DT_RULE_PL2)


def load_sets(profile: str, L: float, pl2: float, n_slip: int = N_SLIP, n_nodes: int = N_NODES,
              dt_max: float | None = None) -> list[str]:
    """The ``--set`` overrides of one study point (P_ext = pl2 / L^2); ``dt_max`` None: the model's
    default, 0.05 (the study's rule :func:`dt_max_rule` is passed explicitly by its callers)."""
    # U_max: 4x the rod travel of n_slip full reloads from zero force to mu_S F_N (mu_S P L^2/E'H each);
    # a sheet that keeps sliding (no end to a bulk event) stops there instead of running for ever
    u_max = max(0.2, 4.0 * n_slip * 0.38 * pl2 / (1.0 / (1.0 - 0.34 ** 2)))
    s = [f"geometry.L={L!r}", f"loading.P_ext={pl2 / L ** 2!r}", f"oned.pressure_profile={profile}",
         f"loading.n_slip_events={n_slip}", f"oned.n_nodes={n_nodes}", f"loading.U_max={u_max!r}",
         "solver.max_steps=20000000", "output.plots=false", "output.interface_every=100000"]
    if dt_max is not None:
        s.append(f"solver.dt_max={dt_max!r}")
    return s


def run_point(profile, L, pl2, n_slip, n_nodes, dt_max=None) -> dict:
    """Simulate one point (in a worker) and return its CSV row."""
    from frictionfem.oned import theory
    from frictionfem.oned.config import load_config
    from frictionfem.oned.model import simulate

    cfg = load_config(MODEL, load_sets(profile, L, pl2, n_slip, n_nodes, dt_max))
    t0 = time.perf_counter()
    s = simulate(cfg).summary
    wall = time.perf_counter() - t0
    P = cfg.loading.P_ext
    pr = dict(theory.params_from_config(cfg), initial_stress="kinetic")  # the steady (after-slip) cycles
    lc = float(theory.ell_c(P, L, pr))
    row = {"profile": profile, "L": L, "P_ext": P, "F_N": P * L, "P_ext_L2": pl2, "n_nodes": n_nodes,
           "dt_max": cfg.solver.dt_max, "mu_K": cfg.friction.mu_K, "mu_S": cfg.friction.mu_S,
           "n_cycles": len(s["mu_M"]), "mu_M_first": s["mu_M_first"], "mu_M_steady": s["mu_M_steady"],
           "mu_M_steady_stderr": s["mu_M_steady_stderr"],
           "mu_M_cycles": " ".join(f"{m:.6f}" for m in s["mu_M"]),
           "ell_c_theory": lc, "mu_M_linear_theory": float(theory.mu_M(P, L, pr)),
           "n_steps": s["n_steps"], "stop_reason": s["stop_reason"], "wall_s": wall,
           "status": "ok" if len(s["mu_M"]) >= n_slip and math.isfinite(s["mu_M_steady"]) else "incomplete"}
    for k, v in theory_columns(P, L, pr).items():
        row[k] = v
    return row


def theory_columns(P, L, pr) -> dict:
    """The theory past ell_c (frictionfem.oned.theory), as columns of the CSV."""
    from frictionfem.oned import theory
    out = {}
    if hasattr(theory, "mu_M_theory_bound"):
        val, bound, _why = theory.mu_M_theory_bound(P, L, pr)
        out["mu_M_theory"], out["mu_M_theory_bound"] = float(val), bound or ""
    return out


def _key(profile, L, pl2, n_slip, n_nodes, dt_max=None):
    return f"{profile}|{float(L)!r}|{float(pl2)!r}|{int(n_slip)}|{int(n_nodes)}|{dt_max!r}"


def run_grid(points, jobs: int, desc: str, journal: Path | None = None) -> list[dict]:
    """Run the points (joblib, ``jobs`` workers, the expensive ones first) with a tqdm bar; every
    finished row is appended to ``journal`` (JSON lines) and points already there are not rerun."""
    from joblib import Parallel, delayed
    from tqdm import tqdm
    done = {}
    if journal is not None and journal.is_file():
        for line in journal.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[r["key"]] = r
    todo = [p for p in points if _key(*p) not in done]
    cost = [p[2] * p[3] * p[4] / (p[5] if len(p) > 5 and p[5] else 0.05) for p in todo]
    order = sorted(range(len(todo)), key=lambda i: -cost[i])
    gen = Parallel(n_jobs=jobs, return_as="generator_unordered")(delayed(_run_keyed)(*todo[i]) for i in order)
    for row in tqdm(gen, total=len(todo), desc=desc, file=sys.stderr):
        done[row["key"]] = row
        if journal is not None:
            with open(journal, "a") as f:
                f.write(json.dumps(row) + "\n")
    return [done[_key(*p)] for p in points]


def _run_keyed(*p) -> dict:
    row = run_point(*p)
    row["key"] = _key(*p)
    return row


def write_csv(rows, path: Path):
    keys = list(rows[0])
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)


def read_rows(path: Path) -> list[dict]:
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            for k, v in r.items():
                if k in ("profile", "status", "stop_reason", "mu_M_cycles", "mu_M_theory_bound"):
                    continue
                try:
                    r[k] = float(v)
                except (TypeError, ValueError):
                    pass
            rows.append(r)
    return rows


def fits(rows) -> list[dict]:
    from frictionfem.fit import fit_rows
    out = []
    for prof in sorted({r["profile"] for r in rows}):
        rr = [dict(r, ell_c=r["ell_c_theory"]) for r in rows if r["profile"] == prof and r["status"] == "ok"]
        f = fit_rows(rr, x="F_N", y="mu_M_steady", by="L", y0="mu_K", ell="ell_c_theory", weighted=False,
                     n_boot=1000, seed=0)
        for g in f["groups"]:
            g["profile"] = prof
            out.append(g)
    return out


def collapse(rows) -> dict:
    from collapse import scatter_about_power_law
    rep = {}
    for prof in sorted({r["profile"] for r in rows}):
        rr = [r for r in rows if r["profile"] == prof and r["status"] == "ok" and r["ell_c_theory"] < r["L"] / 2]
        if len(rr) < 3:
            continue
        c = lambda k: np.array([float(r[k]) for r in rr])  # noqa: E731
        L, F, P, lc = c("L"), c("F_N"), c("P_ext"), c("ell_c_theory")
        d = c("mu_M_steady") - c("mu_K")
        X = {"F_N": F, "P_ext": P, "L/ell_c": L / lc, "F_N*L": F * L, "P_ext*L^2": P * L ** 2}
        res = []
        for name in COLLAPSE_VARS:
            rms, slope = scatter_about_power_law(X[name], d)
            res.append({"variable": name, "rms_ln_residual": rms, "slope": slope, "n": int(len(rr))})
        res.sort(key=lambda e: e["rms_ln_residual"])
        rep[prof] = res
    return rep


def plot(rows, fit_groups, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    profs = sorted({r["profile"] for r in rows})
    fig, axs = plt.subplots(1, len(profs), figsize=(6.2 * len(profs), 4.8), squeeze=False)
    Ls = sorted({r["L"] for r in rows})
    for ax, prof in zip(axs[0], profs):
        for i, L in enumerate(Ls):
            col = f"C{i}"
            rr = sorted([r for r in rows if r["profile"] == prof and r["L"] == L and r["status"] == "ok"],
                        key=lambda r: r["F_N"])
            if not rr:
                continue
            F = np.array([r["F_N"] for r in rr])
            d = np.array([r["mu_M_steady"] - r["mu_K"] for r in rr])
            e = np.array([r["mu_M_steady_stderr"] for r in rr])
            inr = np.array([r["ell_c_theory"] < L / 2 for r in rr])
            ax.errorbar(F[inr], d[inr], yerr=e[inr], fmt="o", color=col, ms=4, capsize=2)
            ax.errorbar(F[~inr], d[~inr], yerr=e[~inr], fmt="o", mfc="none", color=col, ms=4, capsize=2)
            g = next((g for g in fit_groups if g["profile"] == prof and g["group"] == L), None)
            lab = f"L = {L:g}"
            if g is not None and g.get("status") == "ok":
                xx = np.geomspace(g["range"]["x_min_used"], g["range"]["x_max_used"], 20)
                ax.plot(xx, g["C"] * xx ** g["a"], "-", color=col)
                lab += f": a = {g['a']:.3f} [{g['a_ci'][0]:.3f}, {g['a_ci'][1]:.3f}]"
            ax.plot([], [], "o-", color=col, label=lab)
        pts = [(r["F_N"], r["mu_M_steady"] - r["mu_K"]) for r in rows
               if r["profile"] == prof and r["status"] == "ok" and r["ell_c_theory"] < r["L"] / 2]
        if pts:
            F0 = float(np.exp(np.mean(np.log([q[0] for q in pts]))))
            d0 = float(np.exp(np.mean(np.log([q[1] for q in pts]))))
            xx = np.geomspace(min(q[0] for q in pts), max(q[0] for q in pts), 10)
            ax.plot(xx, 0.8 * d0 * (xx / F0) ** (-1 / 3), "k:", lw=1, label=r"slope $-1/3$ (reference)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$F_N = P_{ext} L$")
        ax.set_ylabel(r"$\mu_M - \mu_K$ (steady cycles, mean $\pm$ s.e.)")
        ax.set_title(f"1D sheet, {prof} pressure; filled: $\\ell_c < L/2$ (fitted)", fontsize=10)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def convergence(profiles, L, pl2s, n_slip, n_nodes, jobs, journal=None, dt_max=None,
                se_target: float | None = CONV_SE, max_slip: int = CONV_SLIP_MAX) -> list[dict]:
    """mu_M_steady at (dx, dt_max) against (dx/2, dt_max/2), both from runs of ``n_slip`` bulk slips
    (their own, longer than the grid's: the cycle-to-cycle scatter, 2-5 % of mu_M, has to be averaged
    down before a 0.5 % change can be seen). ``dt_max`` None: the study's rule (:func:`dt_max_rule`).

    ``se_target``: where the pilot's standard error of the relative change exceeds it, both runs of that
    point are repeated with the bulk slips the pilot's cycle scatter says are needed to reach it
    (se ~ 1/sqrt(cycles)), at most ``max_slip``; the longer runs replace the pilot. None: pilot only."""
    def points(ns_of):
        pts = []
        for prof in profiles:
            for pl2 in pl2s:
                dt = dt_max if dt_max is not None else dt_max_rule(pl2)
                ns = ns_of(prof, pl2)
                pts.append((prof, L, pl2, ns, n_nodes, dt))
                pts.append((prof, L, pl2, ns, 2 * (n_nodes - 1) + 1, dt / 2))
        return pts

    pts = points(lambda prof, pl2: n_slip)
    res = run_grid(pts, jobs, "convergence", journal)
    if se_target is not None:
        need = {}
        for i in range(0, len(pts), 2):
            br, fr = res[i], res[i + 1]
            side = max(br["mu_M_steady_stderr"] ** 2 * (br["n_cycles"] - 1),
                       fr["mu_M_steady_stderr"] ** 2 * (fr["n_cycles"] - 1)) / br["mu_M_steady"] ** 2
            cyc = math.ceil(2.0 * side / se_target ** 2)        # cycles per run for se(rel) = se_target
            need[(pts[i][0], pts[i][2])] = n_slip if cyc + 1 <= n_slip else min(max_slip, cyc + 1)
        if any(v > n_slip for v in need.values()):
            pts = points(lambda prof, pl2: need[(prof, pl2)])
            res = run_grid(pts, jobs, "convergence (long runs)", journal)
    out = []
    for i in range(0, len(pts), 2):
        br, fr = res[i], res[i + 1]
        m0 = br["mu_M_steady"]
        rel = (fr["mu_M_steady"] - m0) / m0
        rel_se = math.hypot(br["mu_M_steady_stderr"], fr["mu_M_steady_stderr"]) / m0
        side = lambda r: {"n_nodes": r["n_nodes"], "dt_max": r["dt_max"], "n_cycles": r["n_cycles"],  # noqa: E731
                          "mu_M_steady": r["mu_M_steady"], "stderr": r["mu_M_steady_stderr"],
                          "mu_M_first": r["mu_M_first"], "wall_s": r["wall_s"]}
        out.append({"profile": pts[i][0], "L": L, "P_ext": br["P_ext"], "F_N": br["F_N"], "P_ext_L2": br["P_ext_L2"],
                    "n_slip": pts[i][3], "coarse": side(br), "fine": side(fr), "rel_change": rel,
                    "rel_change_stderr": rel_se,
                    "first_rel_change": (fr["mu_M_first"] - br["mu_M_first"]) / br["mu_M_first"],
                    "within_0.5%": bool(abs(rel) <= 0.005), "verdict": _verdict(rel, rel_se)})
    return out


def _verdict(rel, se) -> str:
    """The 0.5 % target against a measured change rel +- se (1.96 se: 95 %)."""
    if abs(rel) + 1.96 * se <= 0.005:
        return "<= 0.5 % (95 %)"
    if abs(rel) - 1.96 * se > 0.005:
        return "> 0.5 % (95 %)"
    return "not resolved at 0.5 %"


def pooled_change(conv) -> dict:
    """Inverse-variance mean of the relative changes of ``conv`` (one resolution bias for all points)."""
    r = np.array([c["rel_change"] for c in conv])
    w = 1.0 / np.array([c["rel_change_stderr"] for c in conv]) ** 2
    m, se = float(np.sum(w * r) / np.sum(w)), float(1.0 / math.sqrt(np.sum(w)))
    return {"rel_change": m, "rel_change_stderr": se, "n_points": int(r.size), "verdict": _verdict(m, se)}


def route_table(rows) -> list[dict]:
    """Per point: the effective length ell_eff that the adiabatic force balance needs for the measured
    mu_M_steady (F_T(ell_eff) = mu_M_steady F_N, after-slip state), against the linear theory's
    ell_c and the Airy length of the linear profile (docs/oned.md §3, with the sheet's L)."""
    from frictionfem.oned import theory
    from frictionfem.oned.config import load_config
    out = []
    for r in rows:
        if r["status"] != "ok":
            continue
        cfg = load_config(MODEL, load_sets(r["profile"], r["L"], r["P_ext_L2"], 1, 11))
        pr = dict(theory.params_from_config(cfg), initial_stress="kinetic")
        P, L = r["P_ext"], r["L"]
        ell_eff = float(theory.adiabatic_ell(r["mu_M_steady"] * P * L, P, L, pr))
        ell_a = float(theory.ell_c_closed_form(P, L, dict(pr, profile="linear")))
        out.append({"profile": r["profile"], "L": L, "P_ext": P, "F_N": P * L, "ell_c": r["ell_c_theory"],
                    "ell_eff": ell_eff, "ell_airy": ell_a, "eff_over_airy": ell_eff / ell_a,
                    "eff_over_ell_c": ell_eff / r["ell_c_theory"], "in_range": r["ell_c_theory"] < L / 2})
    return out


def _resolution_check(a, Ls, pl2s, nn, t0):
    """Run (or, with --analyse, re-read) the resolution check, write convergence.json, print it."""
    # resolution: halve dx and dt_max at two loads of the middle length (quick: one load), runs of
    # CONV_SLIP slips (their own: the grid's 5 cycles cannot resolve 0.5 %)
    Lc = Ls[len(Ls) // 2] if not a.quick else Ls[0]
    cl = (pl2s[0],) if a.quick else (pl2s[len(pl2s) // 2], pl2s[-1])
    if a.analyse:
        conv = json.loads((a.out / "convergence.json").read_text()) if (a.out / "convergence.json").is_file() else []
    else:
        conv = convergence(("uniform",) if a.quick else PROFILES, Lc, cl, QUICK["conv_slip"] if a.quick else CONV_SLIP,
                           nn, a.jobs, a.out / "rows.jsonl", a.dt_max,
                           se_target=None if (a.quick or a.conv_se <= 0) else a.conv_se)
    (a.out / "convergence.json").write_text(json.dumps(conv, indent=1) + "\n")
    print("\nresolution: mu_M_steady at (dx, dt_max) and at (dx/2, dt_max/2), mean +- s.e. of the steady cycles:")
    for c in conv:
        print(f"  {c['profile']:8s} L={c['L']:g} P_ext={c['P_ext']:.4g}: {c['coarse']['mu_M_steady']:.5f} "
              f"(+-{c['coarse']['stderr']:.5f}, {c['coarse']['n_cycles'] - 1} cycles, {c['coarse']['n_nodes']} nodes, "
              f"dt_max {c['coarse']['dt_max']:g}) -> {c['fine']['mu_M_steady']:.5f} (+-{c['fine']['stderr']:.5f}, "
              f"{c['fine']['n_cycles'] - 1} cycles, {c['fine']['n_nodes']} nodes, dt_max {c['fine']['dt_max']:g}): "
              f"change {c['rel_change'] * 100:+.2f} +- {c['rel_change_stderr'] * 100:.2f} %: {c['verdict']}; "
              f"first cycle {c['first_rel_change'] * 100:+.2f} %")
    if conv:
        pc = pooled_change(conv)
        print(f"  pooled ({pc['n_points']} points, inverse-variance mean): change {pc['rel_change'] * 100:+.2f} +- "
              f"{pc['rel_change_stderr'] * 100:.2f} %: {pc['verdict']}")
    return conv


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--quick", action="store_true", help="CI size: 2 lengths x 3 loads x 2 profiles, 101 nodes")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--lengths", type=float, nargs="*", default=None)
    ap.add_argument("--dt-max", type=float, default=None,
                    help="one solver.dt_max at every load (default: the rule dt_max_rule, 0.05 up to P_ext L^2 = 0.5)")
    ap.add_argument("--analyse", action="store_true",
                    help="no runs: re-read --out/results.csv, recompute the theory columns, fits, collapse, figure")
    ap.add_argument("--conv-se", type=float, default=CONV_SE,
                    help=f"target standard error of the resolution check's relative change (default {CONV_SE}: "
                         f"longer runs where the {CONV_SLIP}-slip pilot does not reach it, at most {CONV_SLIP_MAX} "
                         "slips; 0: the pilot only; --quick: the pilot only)")
    ap.add_argument("--convergence-only", action="store_true",
                    help="run only the resolution check (no grid, fits or figure); writes convergence.json")
    a = ap.parse_args(argv)
    if a.conv_se < 0 or a.conv_se >= 0.05:
        ap.error(f"--conv-se must be in [0, 0.05), got {a.conv_se}")
    a.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if a.quick:
        Ls, pl2s, nn, ns = QUICK["lengths"], QUICK["pl2"], QUICK["n_nodes"], QUICK["n_slip"]
    else:
        Ls, pl2s, nn, ns = LENGTHS, PL2, N_NODES, N_SLIP
    if a.lengths:
        Ls = tuple(a.lengths)
    if a.convergence_only:
        _resolution_check(a, Ls, pl2s, nn, t0)
        return 0
    if a.analyse:
        rows = read_rows(a.out / "results.csv")
        for r in rows:
            from frictionfem.oned import theory
            from frictionfem.oned.config import load_config
            cfg = load_config(MODEL, load_sets(r["profile"], r["L"], r["P_ext_L2"], 1, 11))
            pr = dict(theory.params_from_config(cfg), initial_stress="kinetic")
            r.update(theory_columns(r["P_ext"], r["L"], pr))
        write_csv(rows, a.out / "results.csv")
    else:
        points = [(prof, L, pl2, ns, nn, a.dt_max or dt_max_rule(pl2)) for prof in PROFILES for L in Ls for pl2 in pl2s]
        rows = run_grid(points, a.jobs, "law study", a.out / "rows.jsonl")
        write_csv(rows, a.out / "results.csv")
    fg = fits(rows)
    (a.out / "fits.json").write_text(json.dumps(fg, indent=1, default=str) + "\n")
    col = collapse(rows)
    (a.out / "collapse.json").write_text(json.dumps(col, indent=1) + "\n")
    plot(rows, fg, a.out / "law_oned.png")
    print(f"\nexponent a of mu_M_steady - mu_K = C F_N^a, fit range ell_c(theory) < L/2, bootstrap 95 % CI:")
    print(f"{'profile':8s} {'L':>5s} {'F_N range':>19s} {'a':>7s} {'95 % CI':>18s} {'R2':>6s} {'n':>3s}")
    for g in fg:
        if g.get("status") == "ok":
            rg = g["range"]
            print(f"{g['profile']:8s} {g['group']:5g} {rg['x_min_used']:9.4g}-{rg['x_max_used']:<9.4g} {g['a']:7.3f} "
                  f"[{g['a_ci'][0]:7.3f}, {g['a_ci'][1]:7.3f}] {g['r2']:6.3f} {g['n']:3d}")
        else:
            print(f"{g['profile']:8s} {g['group']:5g}  fit failed: {g.get('error')}")
    print("\ncollapse: rms scatter of ln(mu_M_steady - mu_K) about one power law (ell_c < L/2, all L), ranked")
    for prof, res in col.items():
        for i, e in enumerate(res):
            print(f"  {prof:8s} {i + 1}. {e['variable']:10s} rms {e['rms_ln_residual']:.4f}  slope {e['slope']:.3f}  "
                  f"(n = {e['n']})")
    if "mu_M_theory" in rows[0]:
        print("\ntheory past ell_c (mu_M_theory) against the numerics (mu_M_steady), points with ell_c < L/2:")
        for prof in PROFILES:
            rr = [r for r in rows if r["profile"] == prof and r["status"] == "ok" and r["ell_c_theory"] < r["L"] / 2]
            if rr:
                err = np.array([(r["mu_M_theory"] - r["mu_M_steady"]) / r["mu_M_steady"] for r in rr])
                print(f"  {prof:8s} max |error| {np.max(np.abs(err)) * 100:.2f} %, rms {np.sqrt(np.mean(err ** 2)) * 100:.2f} % "
                      f"(n = {len(rr)})")
                for L in Ls:
                    q = sorted([r for r in rr if r["L"] == L], key=lambda r: r["F_N"])
                    if q:
                        print(f"    L={L:4g}: error in % at F_N = " + ", ".join(
                            f"{r['F_N']:.3g}: {(r['mu_M_theory'] - r['mu_M_steady']) / r['mu_M_steady'] * 100:+.1f}"
                            for r in q))
                lin = np.array([(r["mu_M_linear_theory"] - r["mu_M_steady"]) / r["mu_M_steady"] for r in rr])
                print(f"    the linear theory (a bound): error {lin.min() * 100:+.1f} % to {lin.max() * 100:+.1f} %; "
                      f"below the numerics at {int(np.sum(lin < 0))} of {lin.size} points")
    rt = route_table(rows)
    (a.out / "routes.json").write_text(json.dumps(rt, indent=1) + "\n")
    print("\nell_eff (adiabatic length for the measured mu_M_steady) over the Airy length and over ell_c, "
          "points with ell_c < L/2:")
    for prof in PROFILES:
        for L in Ls:
            q = [e for e in rt if e["profile"] == prof and e["L"] == L and e["in_range"]]
            if q:
                ra = np.array([e["eff_over_airy"] for e in q])
                rc = np.array([e["eff_over_ell_c"] for e in q])
                print(f"  {prof:8s} L={L:4g}: ell_eff/ell_airy {ra.min():.3f}-{ra.max():.3f} (mean {ra.mean():.3f}); "
                      f"ell_eff/ell_c {rc.min():.3f}-{rc.max():.3f} (mean {rc.mean():.3f}); n = {len(q)}")
    _resolution_check(a, Ls, pl2s, nn, t0)
    print(f"\nwrote {a.out}: results.csv, law_oned.png, fits.json, collapse.json, convergence.json "
          f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
