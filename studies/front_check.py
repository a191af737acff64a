"""Rupture-front check: the explicit kernel against the implicit integrator on the
first bulk slip of the reference model at L/H = 4, H/20.

Each case runs to its first bulk slip with the stick→slip switch time of every base node
recorded at every step (implicit: every accepted step; explicit: every sub-step, inside the
compiled kernel).  For each case the study reports the bulk slip's nucleation site and time,
direction, mean and largest front speed and class against c_s, c_R, c_p, and compares the
switch times with the explicit run's, aligned on each run's last switch (the runs reach their
first bulk slip at different times: they take different branches of the last precursors,
docs/results/speed_accuracy.md, "Accuracy"), in units of the explicit step and of one element's shear-wave transit
h/c_s.  Where a front runs faster than c_p it shows |τ|/(μ_S p) along the base at the last
recorded step before that region's first switch (and before the nucleation): was the region at
threshold?

It also computes the reach of the Kelvin–Voigt viscous diffusion: the block's viscosity makes
every wavelength below ≈ π η/(ρ c) overdamped, and a viscous stress has no finite signal speed.

Cases: ``explicit`` (stable step), ``implicit`` (adaptive BDF2 default) and ``resolve_fronts``
(the implicit scheme with every step ≤ dt_front).  Runs are cached in DIR (a pickle per case);
``--replot`` redoes the figures and the table from the cache.

Usage::

    python studies/front_check.py --out DIR [--quick] [--cases explicit,implicit,resolve_fronts]

``--quick``: H/10, L/H = 2 (about a minute), for a smoke test of the pipeline.
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem import load_config, simulate  # noqa: E402

MODEL = ROOT / "models" / "otsuki2013_2d.toml"
CASES = {"explicit": ["solver.integrator=explicit"], "implicit": [], "resolve_fronts": ["solver.resolve_fronts=true"]}


def base_sets(quick: bool) -> list[str]:
    s = ["output.vtk=false", "output.plots=false", "loading.n_slip_events=1"]
    if quick:
        return s + ["mesh.element_size=0.1", "geometry.L=2", "fronts.smoothing=0.25"]
    return s + ["mesh.element_size=0.05", "geometry.L=4"]


def run_case(name: str, sets: list[str], out: Path) -> dict:
    path = out / f"{name}.pkl"
    if path.exists():
        return pickle.loads(path.read_bytes())
    cfg = load_config(MODEL, sets + CASES[name])
    t0 = time.perf_counter()
    res = simulate(cfg)
    wall = time.perf_counter() - t0
    s = res.summary
    fi = res.interface
    keep = {k: np.asarray(fi[k], np.float32) for k in ("slip_rate", "tau", "p")}
    rec = {"name": name, "sets": sets + CASES[name], "wall_s": wall, "fronts": res.fronts,
           "mu_M_first": s["mu_M_first"], "t_at_mu_M": s["t_at_mu_M"], "events": s["events"],
           "precursors": s["precursors"], "n_steps": s["n_steps"], "n_substeps": s.get("n_substeps"),
           "dt": s.get("dt"), "x": np.asarray(fi["x"]), "t": np.asarray(fi["t"]), **keep,
           "element_size": cfg.mesh.element_size, "mu_S": cfg.friction.mu_S, "mu_K": cfg.friction.mu_K,
           "eta": (cfg.material.eta1, cfg.material.eta2), "rho": cfg.material.rho, "L": cfg.geometry.L,
           "t_push": 2.0 * cfg.loading.preload_time}
    path.write_bytes(pickle.dumps(rec))
    print(f"{name}: {wall:.0f} s, mu_M_first {s['mu_M_first']:.5f}, steps {s['n_steps']}"
          + (f" ({s['n_substeps']} substeps)" if s.get("n_substeps") else ""), flush=True)
    return rec


def first_bulk(rec):
    for r in rec["fronts"]["records"]:
        if r["summary"]["kind"] == "bulk":
            return r
    return None


def q_at_nucleation(rec, b, t_at=None):
    """|τ|/(μ_S p) along the base at the last recorded x–t row before the nucleation time (or
    before ``t_at``; rows at every accepted implicit step, every explicit chunk of 0.05)."""
    t = np.asarray(rec["t"], float)
    i = np.flatnonzero(t < (b["summary"]["nucleation_t"] if t_at is None else t_at))
    if not i.size:
        return None, math.nan
    k = int(i[-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(rec["p"][k] > 0, np.abs(rec["tau"][k]) / (rec["mu_S"] * rec["p"][k]), np.nan)
    return q.astype(float), float(t[k])


def analyse(recs: dict, out: Path) -> dict:
    from frictionfem.io import front_plots
    res = {}
    ex = recs.get("explicit")
    ws = next(iter(recs.values()))["fronts"]["summary"]["wave_speeds"]
    h = next(iter(recs.values()))["element_size"]
    transit = h / ws["c_s"]
    dt_ex = ex["dt"] if ex else math.nan
    for name, rec in recs.items():
        b = first_bulk(rec)
        if b is None:
            res[name] = {"bulk": None}
            continue
        sm = dict(b["summary"])
        t = b["t_switch"]
        ok = np.isfinite(t)
        row = {k: sm[k] for k in ("nucleation_x", "nucleation_t", "direction", "mean_speed", "max_speed", "class",
                                  "class_mean", "n_nodes", "pre_slipped_extent", "t_window", "t_resolution_max")}
        row["mu_M_first"] = rec["mu_M_first"]
        row["steps"] = rec["n_substeps"] or rec["n_steps"]
        row["wall_s"] = rec["wall_s"]
        # where the front ran faster than c_p: was the base there at threshold before the front
        # started?  (|τ|/(μ_S p) at the last recorded row before the nucleation)
        v = np.abs(b["velocity"])
        q, tq = q_at_nucleation(rec, b)
        rec["q_nuc_xt"] = q
        row["t_profile_before_nucleation"] = tq
        fast = ok & (v > ws["c_p"])
        row["n_nodes_faster_than_cp"] = int(fast.sum())
        row["x_faster_than_cp"] = [float(xx) for xx in np.asarray(rec["x"])[fast]]
        if q is not None:
            row["q_nuc_front_min"] = float(np.nanmin(q[ok]))
            row["q_nuc_front_median"] = float(np.nanmedian(q[ok]))
            row["q_nuc_where_faster_than_cp_min"] = float(np.nanmin(q[fast])) if fast.any() else math.nan
            row["q_nuc_where_slower_than_cs_min"] = (float(np.nanmin(q[ok & (v < ws["c_s"])]))
                                                      if (ok & (v < ws["c_s"])).any() else math.nan)
        if fast.any():
            # the region crossed faster than c_p, just before its first node switched
            ts = b["t_switch"]
            ta, tb = float(np.min(ts[fast])), float(np.max(ts[fast]))
            qf, tqf = q_at_nucleation(rec, b, t_at=ta)
            rec["q_fast_xt"], rec["t_fast_xt"] = qf, tqf
            xs = np.asarray(rec["x"])[fast]
            row["fast_region"] = {"x0": float(xs.min()), "x1": float(xs.max()), "t_first": ta, "t_last": tb,
                                  "duration": tb - ta, "p_wave_transit": float((xs.max() - xs.min()) / ws["c_p"]),
                                  "t_profile": tqf,
                                  "q_min": float(np.nanmin(qf[fast])) if qf is not None else math.nan,
                                  "q_median": float(np.nanmedian(qf[fast])) if qf is not None else math.nan}
        if ex is not None and name != "explicit":
            be = first_bulk(ex)
            if be is not None:
                te = be["t_switch"] - be["summary"]["nucleation_t"]
                ti = t - sm["nucleation_t"]
                both = np.isfinite(te) & np.isfinite(ti)
                d = np.abs(te - ti)[both]
                row["nodes_in_both_fronts"] = int(both.sum())
                row["max_rel_switch_diff"] = float(d.max()) if d.size else math.nan
                row["max_rel_switch_diff_in_transits"] = float(d.max() / transit) if d.size else math.nan
                row["max_rel_switch_diff_in_explicit_steps"] = float(d.max() / dt_ex) if d.size else math.nan
                row["median_rel_switch_diff_in_transits"] = float(np.median(d) / transit) if d.size else math.nan
                row["nucleation_dx_vs_explicit"] = float(sm["nucleation_x"] - be["summary"]["nucleation_x"])
                row["nucleation_dt_vs_explicit"] = float(sm["nucleation_t"] - be["summary"]["nucleation_t"])
                # the dynamic end of the front, aligned on each run's last switch (the runs reach
                # their first bulk slip at different times and after different slow phases)
                te_l = be["t_switch"] - np.nanmax(be["t_switch"])
                ti_l = t - np.nanmax(t)
                fast_e = np.isfinite(te_l) & (np.abs(be["velocity"]) > ws["c_p"])
                for tag, sel in (("last_1", np.isfinite(te_l) & (te_l >= -1.0)),
                                 ("last_2", np.isfinite(te_l) & (te_l >= -2.0)),
                                 ("explicit_faster_than_cp", fast_e)):
                    sel = sel & np.isfinite(ti_l)
                    if not sel.any():
                        continue
                    d = np.abs(ti_l - te_l)[sel]
                    xs = np.asarray(rec["x"])[sel]
                    row[f"aligned_{tag}"] = {"x0": float(xs.min()), "x1": float(xs.max()), "n": int(sel.sum()),
                                             "max_abs_diff": float(d.max()), "median_abs_diff": float(np.median(d)),
                                             "max_in_transits": float(d.max() / transit),
                                             "max_in_explicit_steps": float(d.max() / dt_ex),
                                             "step_of_this_run_max": float(np.nanmax(b["dt"][sel]))}
        res[name] = row
    # the viscous (Kelvin–Voigt) scales of the material
    r0 = next(iter(recs.values()))
    eta1, eta2 = r0["eta"]
    D_s, D_p = eta1 / r0["rho"], (eta1 + eta2) / r0["rho"]
    res["material"] = {**ws, "element_transit_h_over_cs": transit, "explicit_dt": dt_ex,
                       "D_shear": D_s, "D_p": D_p,
                       "overdamped_below_wavelength_shear": math.pi * D_s / ws["c_s"],
                       "overdamped_below_wavelength_p": math.pi * D_p / ws["c_p"]}
    (out / "front_check.json").write_text(json.dumps(res, indent=1, default=float))
    front_plots.plot_front_check(out / "front_check.png", recs)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--replot", action="store_true", help="only the analysis and figure, from the cache")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    sets = base_sets(args.quick)
    recs = {}
    for name in args.cases.split(","):
        if args.replot and not (args.out / f"{name}.pkl").exists():
            continue
        recs[name] = run_case(name, sets, args.out)
    res = analyse(recs, args.out)
    print(json.dumps(res, indent=1, default=float))


if __name__ == "__main__":
    main()
