"""Katano's two lines: the precursor front length against F_T/F_N, and how its break ell_c scales.

    python studies/katano_two_lines.py --quick --out /tmp/katano_quick   # 1D, 4 loads, < 60 s
    python studies/katano_two_lines.py --out runs/study_katano --jobs 2  # block, 4 loads, coarse mesh

Katano et al. (Sci. Rep. 4, 6324, 2014) observed that the length ell of the slipped (precursor)
region grows with the loading ratio F_T/F_N along two straight lines: slowly first, then steeply
just before the bulk slip.  The intersection of the two lines defines the critical length ell_c
(frictionfem.fronts.two_line_fit; column ell_c_two_line of a sweep).  Here, for each load of a
sweep, the first loading cycle's ell/L against F_T/F_N (from history.csv of the run folder) is
plotted with its two-line fit, and ell_c is fitted as a power of P_ext (frictionfem.fit with y0 = 0,
no range restriction).  The 1D theory (docs/oned.md) has ell_c ~ P_ext^(-1/2).

Writes ``results.csv``, ``two_lines.png``, ``ell_c_vs_P.png`` and ``fit.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem.fit import fit_rows  # noqa: E402
from frictionfem.fronts import two_line_fit  # noqa: E402
from frictionfem.sweep import run_sweep, sweep_from_dict  # noqa: E402

LOADS = [0.01, 0.02, 0.04, 0.08]


def sweep_def(quick: bool) -> dict:
    if quick:
        return {"base": str(ROOT / "models" / "oned_otsuki2013.toml"), "kind": "oned",
                "set": {"oned.n_nodes": 41, "loading.n_slip_events": 1, "output.plots": False, "loading.V": 1e-4,
                        "loading.ramp_time": 5.0},
                "grid": {"loading.P_ext": LOADS}}
    return {"base": str(ROOT / "models" / "otsuki2013_2d.toml"), "kind": "block",
            "set": {"mesh.element_size": 0.1, "loading.n_slip_events": 1, "output.plots": False, "loading.V": 1e-4,
                    "loading.ramp_time": 5.0, "loading.preload_time": 5.0},
            "grid": {"loading.P_ext": LOADS}}


def first_cycle_front(run_dir: Path, L: float):
    """(F_T/F_N, ell/L) of the first loading phase (cycle 0, before the bulk slip, pushing)."""
    with open(run_dir / "history.csv", newline="") as fh:
        rd = csv.DictReader(fh)
        r, e = [], []
        for row in rd:
            if float(row["cycle"]) == 0 and float(row["in_event"]) == 0 and float(row["U"]) > 0:
                r.append(float(row["ratio"]))
                e.append(float(row["ell"]) / L)
    return np.array(r), np.array(e)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--quick", action="store_true", help="1D sheet, 4 loads (< 60 s)")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    sw = sweep_from_dict(sweep_def(a.quick), origin="katano_two_lines")
    res = run_sweep(sw, jobs=a.jobs, out=a.out / "sweep", progress=True)
    shutil.copyfile(res.results_csv, a.out / "results.csv")
    ok = sorted((r for r in res.rows if r["status"] == "ok"), key=lambda r: r["P_ext"])

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for i, r in enumerate(ok):
        ratio, ell = first_cycle_front(Path(r["run_dir"]), r["L"])
        keep = ell > 0
        ax.plot(ratio, ell, ".", ms=2, color=f"C{i}", label=f"P_ext = {r['P_ext']:g}")
        f = two_line_fit(ratio[keep][:: max(1, keep.sum() // 400)], ell[keep][:: max(1, keep.sum() // 400)])
        if f:
            xc, yc, (a1, b1), (a2, b2) = f
            xx1 = np.linspace(ratio[keep].min(), xc, 10)
            xx2 = np.linspace(xc, ratio[keep].max(), 10)
            ax.plot(xx1, a1 * xx1 + b1, "-", color=f"C{i}", lw=1)
            ax.plot(xx2, a2 * xx2 + b2, "-", color=f"C{i}", lw=1)
            ax.plot([xc], [yc], "kx")
    ax.set_xlabel("$F_T/F_N$")
    ax.set_ylabel(r"precursor front $\ell/L$")
    ax.set_title(f"{sw.kind}: first loading cycle; x = two-line break")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out / "two_lines.png", dpi=120)
    plt.close(fig)

    rows = [dict(r, zero=0.0) for r in ok]
    fit = fit_rows(rows, x="P_ext", y="ell_c_two_line", y0="zero", xmin=0.0, n_boot=1000)
    g = fit["groups"][0]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.loglog([r["P_ext"] for r in ok], [r["ell_c_two_line"] for r in ok], "o", label="two-line ell_c")
    if all(r["ell_c_theory"] == r["ell_c_theory"] for r in ok):
        ax.loglog([r["P_ext"] for r in ok], [r["ell_c_theory"] for r in ok], "--", label="1D theory")
    if g.get("status") == "ok":
        pp = np.geomspace(ok[0]["P_ext"], ok[-1]["P_ext"], 20)
        ax.loglog(pp, g["C"] * pp ** g["a"], "-", label=f"fit: exponent {g['a']:.2f} "
                  f"[{g['a_ci'][0]:.2f}, {g['a_ci'][1]:.2f}]")
        print(f"ell_c ~ P_ext^a: a = {g['a']:.3f}, 95% CI [{g['a_ci'][0]:.3f}, {g['a_ci'][1]:.3f}]")
    else:
        print(f"no ell_c fit: {g.get('error')}")
    ax.set_xlabel("$P_{ext}/E$")
    ax.set_ylabel(r"$\ell_c/H$")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out / "ell_c_vs_P.png", dpi=120)
    plt.close(fig)
    from frictionfem.io.rundir import write_json_atomic
    write_json_atomic(a.out / "fit.json", fit)
    print(f"wrote {a.out}: results.csv, two_lines.png, ell_c_vs_P.png, fit.json")


if __name__ == "__main__":
    main()
