"""How does the maximum static friction coefficient mu_M fall with the normal load F_N?

    python studies/load_sweep.py --quick --out /tmp/load_quick        # 1D sheet, 8 loads, ~30 s
    python studies/load_sweep.py --out runs/study_load --jobs 2       # block, models/sweep_load.toml
    python studies/load_sweep.py --model oned --out runs/study_load1d # 1D, models/sweep_load_oned.toml

Writes to ``--out``: ``results.csv`` (one row per point, frictionfem.sweep), ``mu_M_vs_FN.png``
(mu_M against F_N with mu_S, mu_K), ``fit.json`` + ``fit.png`` (y = mu_K + C F_N^a, bootstrap CI,
range "ell < L/2") and ``local_slope.png`` (d ln(mu_M - mu_K)/d ln F_N).

Story: at small F_N the block is Amontons-like, mu_M ~ mu_S (the precursor front runs the whole
length before the bulk slips); once the arrest length ell_c of the precursors is shorter than the
block (here: ell < L/2), mu_M - mu_K falls as a power of F_N.  The exponent is what we measure;
-1/3 is the value in the literature (Otsuki & Matsukawa 2013), not an input.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem.fit import fit_results  # noqa: E402
from frictionfem.sweep import load_sweep, run_sweep, sweep_from_dict  # noqa: E402

# quick: the 1D regression sweep of tests/exponent_expectations.toml (8 loads, first cycle)
QUICK = {"base": str(ROOT / "models" / "oned_otsuki2013.toml"), "kind": "oned",
         "set": {"oned.n_nodes": 41, "loading.n_slip_events": 1, "output.plots": False, "loading.V": 1e-4,
                 "loading.ramp_time": 5.0},
         "grid": {"loading.P_ext": [0.005, 0.0074, 0.011, 0.016, 0.024, 0.035, 0.052, 0.077]}}


def fit_line(g: dict, name: str = "a") -> str:
    """The exponent of a fitted group (frictionfem.fit) with its CI, R2 and range, on one line."""
    return (f"{name} = {g['a']:.3f} 95% CI [{g['a_ci'][0]:.3f}, {g['a_ci'][1]:.3f}], R2 = {g['r2']:.3f}, "
            f"range {g['range']}")


def plot_curve(rows, y, path: Path, title: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ok = [r for r in rows if r["status"] == "ok"]
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for L in sorted({r["L"] for r in ok}):
        rr = sorted((r for r in ok if r["L"] == L), key=lambda r: r["F_N"])
        ax.semilogx([r["F_N"] for r in rr], [r[y] for r in rr], "o-", label=f"L = {L:g}")
        if all(r.get("mu_M_theory") == r.get("mu_M_theory") for r in rr):   # no NaN: the 1D theory
            ax.semilogx([r["F_N"] for r in rr], [r["mu_M_theory"] for r in rr], "--", color="gray",
                        label=f"1D theory, L = {L:g}")
    if ok:
        ax.axhline(ok[0]["mu_S"], color="k", lw=0.8, ls=":", label=r"$\mu_S$")
        ax.axhline(ok[0]["mu_K"], color="k", lw=0.8, ls="-.", label=r"$\mu_K$")
    ax.set_xlabel("$F_N$ ($EH$)")
    ax.set_ylabel(y)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_slopes(fit, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for g in fit["groups"]:
        sl = g.get("local_slopes", [])
        if sl:
            ax.errorbar([s["x"] for s in sl], [s["slope"] for s in sl],
                        yerr=[0 if s["slope_err"] != s["slope_err"] else s["slope_err"] for s in sl], fmt="o-",
                        label=str(g["group"]) if g["group"] is not None else None)
    ax.axhline(-1 / 3, color="gray", ls="--", lw=0.8, label="-1/3")
    ax.set_xscale("log")
    ax.set_xlabel("$F_N$")
    ax.set_ylabel(r"local slope $d\ln(\mu_M-\mu_K)/d\ln F_N$")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--quick", action="store_true", help="1D sheet, 8 loads, first cycle only (< 60 s)")
    ap.add_argument("--model", choices=["block", "oned"], default="block")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.quick:
        sw, y, ell = sweep_from_dict(QUICK, origin="load_sweep --quick"), "mu_M_first", "ell_c_two_line"
    else:
        sw = load_sweep(ROOT / "models" / ("sweep_load.toml" if a.model == "block" else "sweep_load_oned.toml"))
        y, ell = "mu_M_steady", "ell_c_two_line"
    res = run_sweep(sw, jobs=a.jobs, out=a.out / "sweep", progress=True)
    shutil.copyfile(res.results_csv, a.out / "results.csv")
    plot_curve(res.rows, y, a.out / "mu_M_vs_FN.png", f"{sw.kind}: {y} against the load")
    fit = fit_results(a.out / "results.csv", out=a.out, x="F_N", y=y, y0="mu_K", ell=ell,
                      by="L" if len({r["L"] for r in res.rows}) > 1 else None)
    plot_slopes(fit, a.out / "local_slope.png")
    for g in fit["groups"]:
        print(f"L={g['group']}: " + (fit_line(g) if g.get("status") == "ok" else f"no fit ({g.get('error')})"))
    print(f"wrote {a.out}: results.csv, mu_M_vs_FN.png, fit.json, fit.png, local_slope.png")


if __name__ == "__main__":
    main()
