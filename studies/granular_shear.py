"""Stick-slip of a sheared 2D granular layer: the talk's scans over k, W and v, P(S) and β′, F̄ against W.

    python studies/granular_shear.py [--quick] [--out runs/granular_shear] [--jobs 2]
                                     [--talk-length 400] [--v-kw 1e-3] [--drive 120] [--t-max 1.2e5]
    python studies/granular_shear.py --benchmark [--bench-n 2000] [--bench-repeats 5] [--bench-dmin 0.5]
                                     [--bench-threads 1,2]

Matsukawa's talk (its second half) scans, around k = 0.05, W = 4.5,
v = 2.5e-4 (power-law sizes 0.2–2.0):  k = 0.5, 0.25, 0.1, 0.05 (W = 4.5);  W = 0.5, 1.5, 3.5, 5.5
(k = 0.05);  v = 5e-5, 1e-4, 5e-4, 1e-3, 1e-2 (k = 0.05, W = 4.5).  Its units are not given in full; the
mapping assumed here (docs/granular_shear.md): natural DEM units (length = the diameter unit, mass = a
unit-diameter disk, k_n = 1), the talk's W and k are totals for a plate of length ``--talk-length``
L_ref = 400, so our cell of length Lx = 20 carries W·Lx/L_ref and k·Lx/L_ref (the same pressure and the
same spring per unit length), and v is taken as it is.  Forces are reported back in the talk's units
(divided by Lx/L_ref); plate slips in diameter units.

Cost: a big slip needs a drive of ~0.3 μ_eff W/k ≈ 8 diameters at the reference point, i.e. 3·10⁴ time
units at v = 2.5e-4; the k and W scans therefore run at ``--v-kw`` (default 1e-3, a velocity of the talk's
own v scan) and each run lasts min(``--drive``/v, ``--t-max``) time units; the slow end of the v scan gets
fewer events.  Runs go in parallel (``--jobs``, joblib).  ``--quick``: v_kw = 5e-3, drive 40, t_max 8000.

Writes ``results.csv`` (one row per run), ``events_<tag>.csv``, figures ``friction_k.png``,
``friction_W.png``, ``friction_v.png`` (F_fric(t)), ``pdf_k.png``, ``pdf_W.png``, ``pdf_v.png`` (P(S) of the
force drops and of the plate slips, ML fits), ``beta.png`` (β′ against k, W, v with the mean-field 1.5),
``friction_vs_W.png`` (F̄ and the mean maximum against W with line fits) and, last, ``summary.json`` (fits,
timings, the benchmark).  β′ uses the same cutoff in every run, s_min = 10 × the noise threshold (ΔF) or
that over k (ΔX); ``results.csv`` has the Kolmogorov–Smirnov-chosen cutoff as well (``*_ks``).  ``--quick`` (CI, < 1 min): a 60-grain cell, two values per scan.

``--benchmark``: particle-steps/s at 2,000 disks of the serial engine and of the parallel engine on 1 and 2
threads (``numba.set_num_threads``), in one process from the same packed state, their ratios, whether
they end in the same state bit for bit, and the load average (``os.getloadavg``) before and after — on
a shared machine the numbers mean little without it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem.granular import events as E  # noqa: E402
from frictionfem.granular.shear import model as S  # noqa: E402
from frictionfem.granular.shear.run import analyse, plot_pdf, save_fig, simulate, _fig  # noqa: E402
from frictionfem.granular.shear.config import load_config  # noqa: E402
from frictionfem.io import rundir  # noqa: E402

MODEL = ROOT / "models" / "granular_shear.toml"
BASE = {"k": 0.05, "W": 4.5, "v": 2.5e-4}
SCANS = {"k": [0.5, 0.25, 0.1, 0.05], "W": [0.5, 1.5, 2.5, 3.5, 4.5, 5.5], "v": [5e-5, 1e-4, 5e-4, 1e-3, 1e-2]}
LABEL = {"k": "spring constant k", "W": "load W", "v": "drive velocity v"}
BETA_YMAX = 2.2               # β′ axis of beta.png
MIN_EVENTS_SHOWN = 5          # P(S) of runs with fewer events is not drawn (one bin says nothing)


def plan(args) -> list[dict]:
    """The runs: one per distinct (k, W, v) of the three scans (talk units)."""
    scans = dict(SCANS)
    if args.quick:
        scans = {"k": [0.5, 0.05], "W": [1.5, 4.5], "v": [1e-3, 1e-2]}
    runs = {}
    for name, values in scans.items():
        for x in values:
            p = dict(BASE)
            if name != "v":
                p["v"] = args.v_kw
            p[name] = x
            key = (p["k"], p["W"], p["v"])
            runs.setdefault(key, {"k": p["k"], "W": p["W"], "v": p["v"], "scans": []})["scans"].append(name)
    out = []
    for i, r in enumerate(sorted(runs.values(), key=lambda r: (r["v"], r["k"], r["W"]))):
        r["tag"] = f"k{r['k']:g}_W{r['W']:g}_v{r['v']:g}"
        r["t_shear"] = float(min(args.drive / r["v"], args.t_max))
        out.append(r)
    return out


def config_for(run: dict, args):
    """The simulated cell's configuration of one run (talk units mapped to the cell, see the module doc)."""
    sets = [f"plate.k={run['k'] * args.scale!r}", f"plate.W={run['W'] * args.scale!r}", f"plate.v={run['v']!r}",
            f"run.t_shear={run['t_shear']!r}", f"run.t_transient={min(0.1 * run['t_shear'], 10.0 / run['v'])!r}",
            f"run.sample_dt={min(1.0, 0.02 / run['v'])!r}", "output.series=false"]
    if args.quick:
        sets += ["grains.n=60", "cell.Lx=10.0", "run.t_pack=800.0"]
    return load_config(MODEL, sets)


def one_run(run: dict, args) -> dict:
    cfg = config_for(run, args)
    t0 = time.perf_counter()
    res = simulate(cfg)
    an = analyse(res["shear"], cfg, res["cell"].plate_mass)
    rec = res["shear"]
    stride = max(1, rec["t"].size // 20000)                   # enough points for the figures
    keep = {k: rec[k][::stride].copy() for k in ("t", "F_spring", "X", "Y", "VX")}
    return {"run": run, "cfg": cfg.to_dict(), "an": an, "series": keep, "wall_s": time.perf_counter() - t0,
            "rate": res["particle_steps_per_s"], "n_free": res["cell"].n_free, "dt": res["dt"],
            "plate_mass": res["cell"].plate_mass}


# ----------------------------------------------------------------------------- fits and tables
def line_fit(x, y, err=None) -> dict:
    """Weighted least squares y = a + b x (weights 1/err² when every err is finite and > 0); a, b with
    standard errors (scaled by the reduced χ² when weighted, as numpy.polyfit(cov=True))."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    w = None
    if err is not None:
        e = np.asarray(err, float)[ok]
        if np.all(np.isfinite(e) & (e > 0)):
            w = 1.0 / e
    if x.size < 2:
        return {"slope": float("nan"), "intercept": float("nan"), "slope_err": float("nan"),
                "intercept_err": float("nan"), "n": int(x.size)}
    if x.size > 2:
        p, cov = np.polyfit(x, y, 1, w=w, cov=True)
        se = np.sqrt(np.diag(cov))
    else:
        p, se = np.polyfit(x, y, 1, w=w), np.array([np.nan, np.nan])
    return {"slope": float(p[0]), "intercept": float(p[1]), "slope_err": float(se[0]), "intercept_err": float(se[1]),
            "n": int(x.size), "weighted": w is not None}


def row(r: dict, args) -> dict:
    an, run = r["an"], r["run"]
    s = args.scale
    av = an["averages"]
    out = {"tag": run["tag"], "scans": "+".join(run["scans"]), "k": run["k"], "W": run["W"], "v": run["v"],
           "k_cell": run["k"] * s, "W_cell": run["W"] * s, "t_shear": run["t_shear"],
           "n_events": int(an["events"]["dF"].size), "n_from_stick": int(an["events"]["from_stick"].sum()),
           "stick_fraction": an["stick_fraction"]}
    for name, short in (("force", "F"), ("displacement", "X")):
        for cut, suffix in (("threshold", ""), ("ks", "_ks")):
            f = an["fits_by_cutoff"][cut][name]
            out[f"beta_{short}{suffix}"] = f.get("beta")
            out[f"beta_{short}{suffix}_err"] = f.get("err")
            out[f"n_fit_{short}{suffix}"] = f.get("n")
            sm = f.get("s_min")
            out[f"s_min_{short}{suffix}"] = None if sm is None else (sm / s if name == "force" else sm)
    out.update({"F_mean": av["F_mean"] / s, "F_mean_sem": av["F_mean_sem"] / s, "F_max_mean": av["F_max_mean"] / s,
                "F_max_sem": av["F_max_sem"] / s, "F_max_all_mean": av["F_max_all_mean"] / s, "mu_eff": av["F_mean"] / (run["W"] * s),
                "momentum_balance_rel": an["momentum_balance"]["relative_difference"],
                "wall_s": r["wall_s"], "particle_steps_per_s": r["rate"]})
    return out


# ----------------------------------------------------------------------------- figures
def _figure(h, w):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _sorted(results, name, args):
    sel = [r for r in results if name in r["run"]["scans"]]
    return sorted(sel, key=lambda r: -r["run"][name] if name == "k" else r["run"][name])


def fig_friction(results, name, args, path):
    sel = _sorted(results, name, args)
    fig, axes = _fig(1.6 * len(sel) + 1.0, 8.0, len(sel))
    for ax, r in zip(axes, sel):
        ser, an = r["series"], r["an"]
        ax.plot(ser["t"], ser["F_spring"] / args.scale, lw=0.6, color="C0")
        ax.axvline(an["window"][0], color="0.5", ls=":", lw=0.8)
        ax.text(0.01, 0.95, f"{name} = {r['run'][name]:g}: F̄ = {an['averages']['F_mean'] / args.scale:.3g}, "
                f"{an['events']['dF'].size} events", transform=ax.transAxes, va="top", fontsize=8)
        ax.set_ylabel(r"$F_{fric}$")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time since the start of shear")
    fixed = ", ".join(f"{p} = {sel[0]['run'][p]:g}" for p in ("k", "W", "v") if p != name)
    axes[0].set_title(f"friction force against time, {LABEL[name]} scan ({fixed}; talk units)")
    save_fig(fig, path)


def fig_pdf(results, name, args, path):
    sel = _sorted(results, name, args)
    fig = _figure(5.0, 11.0)
    a0, a1 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for i, r in enumerate(sel):
        an = r["an"]
        for ax, key, scale in ((a0, "force", args.scale), (a1, "displacement", 1.0)):
            p = dict(an["pdfs"][key])
            f = dict(an["fits"][key])
            if scale != 1.0 and p["n"]:               # force sizes back in talk units
                p["centre"] = p["centre"] / scale
                p["edges"] = p["edges"] / scale
                p["density"] = p["density"] * scale
                p["err"] = p["err"] * scale
                if f.get("s_min") is not None:
                    f["s_min"] = f["s_min"] / scale
                    f["s_max"] = None if f.get("s_max") is None else f["s_max"] / scale
            if p["n"] < MIN_EVENTS_SHOWN:
                ax.plot([], [], " ", label=f"{name} = {r['run'][name]:g}: {p['n']} events (not shown)")
                continue
            lab = f"{name} = {r['run'][name]:g}: " + (f"β′ = {f['beta']:.2f} ± {f['err']:.2f} (n={f['n']})"
                                                     if f.get("beta") is not None else "no fit")
            plot_pdf(ax, p, f, lab, color=f"C{i}", marker="osD^v<>"[i % 7])
    for ax, xl in ((a0, r"force drop $S = \Delta F$ (talk units)"), (a1, r"plate slip $S = \Delta X$")):
        if ax.containers:
            ax.set_xscale("log")
            ax.set_yscale("log")
        else:
            ax.text(0.5, 0.5, "no slip events", transform=ax.transAxes, ha="center")
        ax.set_xlabel(xl)
        ax.set_ylabel("P(S)")
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fixed = ", ".join(f"{p} = {sel[0]['run'][p]:g}" for p in ("k", "W", "v") if p != name)
    a0.set_title(f"P(S), {LABEL[name]} scan ({fixed})", fontsize=9)
    a1.set_title("lines: maximum-likelihood power laws over the fitted range", fontsize=9)
    save_fig(fig, path)


def fig_beta(results, args, path):
    fig = _figure(4.2, 12.0)
    for j, name in enumerate(("k", "W", "v")):
        ax = fig.add_subplot(1, 3, j + 1)
        sel = _sorted(results, name, args)
        x = np.array([r["run"][name] for r in sel])
        for key, mk, lab in (("force", "o", r"force drops $\Delta F$"),
                             ("displacement", "s", r"plate slips $\Delta X$")):
            b = np.array([np.nan if r["an"]["fits"][key].get("beta") is None else r["an"]["fits"][key]["beta"]
                          for r in sel])
            e = np.array([np.nan if r["an"]["fits"][key].get("err") is None else r["an"]["fits"][key]["err"]
                          for r in sel])
            ax.errorbar(x, b, yerr=e, fmt=mk + "-", ms=4, capsize=2, label=lab + r", $S \geq 10\,\delta$")
        ks = [r["an"]["fits_by_cutoff"]["ks"]["force"] for r in sel]
        b = np.array([np.nan if f.get("beta") is None else f["beta"] for f in ks])
        e = np.array([np.nan if f.get("err") is None else f["err"] for f in ks])
        off = int(np.sum(b > BETA_YMAX))
        b[b > BETA_YMAX] = np.nan
        ax.errorbar(x, b, yerr=e, fmt="o:", ms=5, mfc="none", capsize=2, color="0.45",
                    label=r"$\Delta F$, KS-chosen cutoff" + (f" ({off} off scale, > {BETA_YMAX:g})" if off else ""))
        ax.set_ylim(0.9, BETA_YMAX)
        ax.axhline(1.5, color="k", ls="--", lw=0.8, label="mean field 1.5")
        if name != "W":
            ax.set_xscale("log")
            ax.set_xlim(x.min() / 1.5, x.max() * 1.5)
            ax.set_xticks(x, [f"{v:g}" for v in x], fontsize=7)
            ax.minorticks_off()
        else:
            ax.set_xlim(0, x.max() * 1.1)
        ax.set_xlabel(LABEL[name] + " (talk units)")
        ax.set_ylabel(r"$\beta'$")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, loc="lower right")
    save_fig(fig, path)


def fig_friction_vs_W(results, fits, args, path):
    sel = _sorted(results, "W", args)
    W = np.array([r["run"]["W"] for r in sel])
    fig, (ax,) = _fig()
    for key, sem, mk, lab in (("F_mean", "F_mean_sem", "o", "time-averaged friction force"),
                              ("F_max_mean", "F_max_sem", "s", "mean maximum friction force")):
        y = np.array([r["an"]["averages"][key] for r in sel]) / args.scale
        e = np.array([r["an"]["averages"][sem] for r in sel]) / args.scale
        line = ax.errorbar(W, y, yerr=e, fmt=mk, ms=5, capsize=2, label=lab)
        f = fits[key]
        if np.isfinite(f["slope"]):
            xx = np.linspace(0.0, W.max() * 1.05, 50)
            ax.plot(xx, f["intercept"] + f["slope"] * xx, "-", lw=1, color=line[0].get_color(),
                    label=f"fit {f['intercept']:.3f} + {f['slope']:.3f} W")
    f = fits["F_mean"]
    if np.isfinite(f["slope"]):
        mu0 = float(np.sum(W * np.array([r['an']['averages']['F_mean'] for r in sel]) / args.scale) / np.sum(W * W))
        ax.plot([0, W.max() * 1.05], [0, mu0 * W.max() * 1.05], ":", color="0.4", lw=1,
                label=f"Amontons F = μW (μ = {mu0:.3f}, best proportional)")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("load W (talk units)")
    ax.set_ylabel("friction force (talk units)")
    ax.set_title(f"k = {sel[0]['run']['k']:g}, v = {sel[0]['run']['v']:g}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    save_fig(fig, path)


# ----------------------------------------------------------------------------- main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="tiny cell, two values per scan (CI)")
    ap.add_argument("--out", default=str(ROOT / "runs" / "granular_shear"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--talk-length", type=float, default=400.0, help="L_ref: the talk's plate length assumed")
    ap.add_argument("--v-kw", type=float, default=1e-3, help="drive velocity of the k and W scans (talk: 2.5e-4)")
    ap.add_argument("--drive", type=float, default=120.0, help="drive distance per run (diameters)")
    ap.add_argument("--t-max", type=float, default=1.2e5, help="longest run (time units)")
    ap.add_argument("--force", action="store_true", help="replace the contents of a non-empty output folder")
    ap.add_argument("--benchmark", action="store_true", help="only print particle-steps/s at --bench-n disks")
    ap.add_argument("--bench-n", type=int, default=2000)
    ap.add_argument("--bench-repeats", type=int, default=5)
    ap.add_argument("--bench-dmin", type=float, default=0.5, help="smallest diameter of the benchmark cell "
                    "(0.2: the talk's sizes, models/granular_shear_talk.toml)")
    ap.add_argument("--bench-threads", default="1,2", help="thread counts of the parallel engine, e.g. 1,2")
    args = ap.parse_args(argv)
    threads = tuple(int(t) for t in args.bench_threads.split(","))
    if args.benchmark:
        S.benchmark(args.bench_n, 2000, args.bench_repeats, threads=threads, d_min=args.bench_dmin)
        return                                    # (the full study also ends with it)
    if args.quick:
        args.drive, args.t_max, args.v_kw = 40.0, 8000.0, 5e-3
    t_start = time.perf_counter()
    out = rundir.prepare_run_dir(args.out, force=args.force)
    Lx = 10.0 if args.quick else load_config(MODEL).cell.Lx
    args.scale = Lx / args.talk_length
    runs = plan(args)
    print(f"{len(runs)} runs, cell Lx = {Lx:g} (talk values x {args.scale:g}); jobs = {args.jobs}", flush=True)
    from joblib import Parallel, delayed
    from tqdm import tqdm
    order = sorted(runs, key=lambda r: -r["t_shear"])          # longest first: better load balance
    results = []
    par = Parallel(n_jobs=min(args.jobs, len(order)), return_as="generator_unordered")
    with tqdm(total=len(order), desc="runs", unit="run") as bar:
        for res in par(delayed(one_run)(r, args) for r in order):
            results.append(res)
            bar.set_postfix_str(f"{res['run']['tag']} {res['wall_s']:.0f}s")
            bar.update(1)
    t_runs = time.perf_counter() - t_start
    results.sort(key=lambda r: (r["run"]["v"], r["run"]["k"], r["run"]["W"]))
    rows = [row(r, args) for r in results]
    rundir.write_csv_atomic(out / "results.csv", {k: [rw[k] for rw in rows] for k in rows[0]})
    for r in results:
        ev = r["an"]["events"]
        rundir.write_csv_atomic(out / f"events_{r['run']['tag']}.csv",
                                {"t_start": ev["t_start"], "duration": ev["duration"],
                                 "F_max": ev["F_max"] / args.scale, "dF": ev["dF"] / args.scale, "dX": ev["dX"],
                                 "from_stick": ev["from_stick"]})
    for name in ("k", "W", "v"):
        fig_friction(results, name, args, out / f"friction_{name}.png")
        fig_pdf(results, name, args, out / f"pdf_{name}.png")
    fig_beta(results, args, out / "beta.png")
    selW = _sorted(results, "W", args)
    fits = {}
    for key, sem in (("F_mean", "F_mean_sem"), ("F_max_mean", "F_max_sem")):
        fits[key] = line_fit([r["run"]["W"] for r in selW], [r["an"]["averages"][key] / args.scale for r in selW],
                             [r["an"]["averages"][sem] / args.scale for r in selW])
    fig_friction_vs_W(results, fits, args, out / "friction_vs_W.png")

    def pick(name, best, fitted=False):
        sel = [rw for rw in rows if name in rw["scans"].split("+") and (not fitted or rw["beta_F"] is not None)]
        return min(sel, key=lambda rw: best * rw[name]) if sel else None

    bench = (S.benchmark(300, 300, 2, pack_steps=2000, threads=threads) if args.quick else
             S.benchmark(args.bench_n, 2000, args.bench_repeats, threads=threads, d_min=args.bench_dmin))
    summary = {"quick": args.quick, "talk_length": args.talk_length, "cell_Lx": Lx, "scale": args.scale,
               "v_kw": args.v_kw, "drive": args.drive, "t_max": args.t_max, "n_runs": len(rows),
               "weakest_spring": pick("k", 1), "largest_load": pick("W", -1), "slowest_drive": pick("v", 1),
               "slowest_drive_with_fit": pick("v", 1, True),
               "F_vs_W_fit": fits, "runs_wall_s": t_runs, "benchmark": bench,
               "n_free": results[0]["n_free"], "dt": results[0]["dt"], "plate_mass": results[0]["plate_mass"]}
    summary["total_wall_s"] = time.perf_counter() - t_start
    rundir.write_json_atomic(out / "summary.json", summary)
    f = fits["F_mean"]
    print(f"F_mean = ({f['intercept']:.4f} ± {f['intercept_err']:.4f}) + ({f['slope']:.4f} ± {f['slope_err']:.4f}) W")
    for lab in ("weakest_spring", "largest_load", "slowest_drive", "slowest_drive_with_fit"):
        rw = summary[lab]
        if rw:
            print(f"{lab}: k={rw['k']:g} W={rw['W']:g} v={rw['v']:g}: beta'(dF) = {rw['beta_F']} ± {rw['beta_F_err']} "
                  f"(n={rw['n_fit_F']}), beta'(dX) = {rw['beta_X']} ± {rw['beta_X_err']} (n={rw['n_fit_X']}); "
                  f"{rw['n_events']} events")
    print(f"runs {t_runs:.0f} s, total {summary['total_wall_s']:.0f} s; results in {out}")


if __name__ == "__main__":
    main()
