"""Do the mu_M curves of different lengths L collapse onto one curve of L/ell_c?

    python studies/collapse.py --quick --out /tmp/collapse_quick            # 1D, 2 lengths x 4 loads, < 60 s
    python studies/collapse.py --results runs/sweeps/X/results.csv --out D  # any sweep with several L

If the bulk slip happens when the arrested precursor front reaches a fixed fraction of the block,
mu_M depends on F_N and L only through L/ell_c, with ell_c set by the pressure P_ext = F_N/L.
Plotted against F_N the curves of different L are shifted; against L/ell_c they should lie on
one curve.  Two choices of ell_c are shown: the measured one (two-line fit of the front length
against F_T/F_N, column ell_c_two_line) and the 1D theory (column ell_c_theory, 1D runs only).

The quality of a collapse is measured by the scatter of ln(mu_M - mu_K) about one common
power law of the collapse variable (rms of residuals, printed and written to collapse.json).

Writes ``results.csv``, ``collapse.png`` and ``collapse.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem.sweep import read_results, run_sweep, sweep_from_dict  # noqa: E402

QUICK = {"base": str(ROOT / "models" / "oned_otsuki2013.toml"), "kind": "oned",
         "set": {"loading.n_slip_events": 1, "output.plots": False, "loading.V": 1e-4, "loading.ramp_time": 5.0},
         "points": [{"geometry.L": L, "oned.n_nodes": int(round(L / 0.1)) + 1, "loading.P_ext": P}
                    for L in (2.0, 4.0) for P in (0.01, 0.02, 0.04, 0.08)]}


def scatter_about_power_law(X, d):
    m = np.isfinite(X) & np.isfinite(d) & (X > 0) & (d > 0)
    if m.sum() < 3:
        return math.nan, math.nan
    lx, ly = np.log(X[m]), np.log(d[m])
    a, b = np.polyfit(lx, ly, 1)
    return float(np.sqrt(np.mean((ly - (a * lx + b)) ** 2))), float(a)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--results", type=Path, default=None, help="use an existing results.csv instead of running")
    ap.add_argument("--y", default=None, help="column (default mu_M_first with --quick, else mu_M_steady)")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.results is not None:
        shutil.copyfile(a.results, a.out / "results.csv")
    else:
        if not a.quick:
            ap.error("give --results (a sweep with several geometry.L) or --quick")
        res = run_sweep(sweep_from_dict(QUICK, origin="collapse --quick"), jobs=a.jobs, out=a.out / "sweep")
        shutil.copyfile(res.results_csv, a.out / "results.csv")
    y = a.y or ("mu_M_first" if a.quick else "mu_M_steady")
    rows = [r for r in read_results(a.out / "results.csv") if r["status"] == "ok" and r[y] == r[y]]
    Ls = sorted({r["L"] for r in rows})
    col = lambda name: np.array([float(r.get(name, math.nan)) for r in rows])  # noqa: E731
    L, F, mK = col("L"), col("F_N"), col("mu_K")
    d = col(y) - mK
    variables = {"F_N (no collapse expected)": F, "L / ell_c_two_line": L / col("ell_c_two_line")}
    if np.isfinite(col("ell_c_theory")).any():
        variables["L / ell_c_theory (1D)"] = L / col("ell_c_theory")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(1, len(variables), figsize=(4.6 * len(variables), 4))
    report = {"y": y, "lengths": Ls, "variables": {}}
    for ax, (name, X) in zip(np.atleast_1d(axs), variables.items()):
        for Lv in Ls:
            m = (L == Lv) & np.isfinite(X)
            o = np.argsort(X[m])
            ax.loglog(X[m][o], d[m][o], "o-", label=f"L = {Lv:g}")
        rms, slope = scatter_about_power_law(X, d)
        report["variables"][name] = {"rms_ln_residual": rms, "common_slope": slope}
        ax.set_xlabel(name)
        ax.set_ylabel(f"{y} - mu_K")
        ax.set_title(f"rms ln-scatter {rms:.3f}", fontsize=9)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out / "collapse.png", dpi=120)
    plt.close(fig)
    (a.out / "collapse.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    for name, v in report["variables"].items():
        print(f"{name:32s} rms scatter of ln({y}-mu_K) about one power law: {v['rms_ln_residual']:.3f} "
              f"(slope {v['common_slope']:.3f})")
    print(f"wrote {a.out}: results.csv, collapse.png, collapse.json")


if __name__ == "__main__":
    main()
