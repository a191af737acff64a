"""μ_M against F_N: 1D sheet numerics, 1D theory and the 2D FEM block.

    python studies/oned_vs_fem.py --out runs/study_oned_vs_fem            # 6 loads x 2 lengths
    python studies/oned_vs_fem.py --quick --out /tmp/oned_quick           # 2 loads x 1 length, < 60 s

Writes ``mu_M_vs_FN.csv`` and ``mu_M_vs_FN.png`` to the out dir, and prints the fitted
exponents of μ_M − μ_K against F_N (log-log least squares at fixed L, per method).  The
1D numerics is run twice per load: from a virgin sheet (``none``: compare with the 2D first
event) and from the post-slip state τ = μ_K p (``kinetic``: the talk's steady cycle).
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

from frictionfem.io.rundir import write_csv_atomic  # noqa: E402
from frictionfem.oned import theory as T  # noqa: E402
from frictionfem.oned.config import load_config as load_1d  # noqa: E402
from frictionfem.oned.model import simulate as simulate_1d  # noqa: E402


def run_2d(P, L, element_size):
    from frictionfem import load_config, simulate
    cfg = load_config(ROOT / "models/otsuki2013_2d.toml",
                      [f"loading.P_ext={P}", f"geometry.L={L}", "loading.n_slip_events=1", "output.vtk=false",
                       "output.plots=false", f"mesh.element_size={element_size}"])
    return float(simulate(cfg).summary["mu_M_first"])


def exponent(F, y):
    F, y = np.asarray(F, float), np.asarray(y, float)
    ok = np.isfinite(y) & (y > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(F[ok]), np.log(y[ok]), 1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/study_oned_vs_fem"))
    ap.add_argument("--quick", action="store_true", help="2 loads, 1 length, coarse grids (< 60 s)")
    ap.add_argument("--no-fem", action="store_true", help="skip the 2D FEM runs")
    ap.add_argument("--profile", default="uniform", choices=["uniform", "linear", "moment"])
    ap.add_argument("--asymptote", action="store_true",
                    help="1D only, L = 8, P_ext = 0.01..0.08 (l_c << L): the asymptotic exponent")
    a = ap.parse_args(argv)
    if a.asymptote:
        a.no_fem = True
        loads, lengths, nn, es = list(np.geomspace(0.01, 0.08, 4)), [8.0], 161, 0.1
    elif a.quick:
        loads, lengths, nn, es = [0.003, 0.01], [2.0], 61, 0.25
    else:
        loads, lengths, nn, es = list(np.geomspace(0.002, 0.02, 6)), [2.0, 4.0], 201, 0.1
    a.out.mkdir(parents=True, exist_ok=True)
    rows = {k: [] for k in ("L", "P_ext", "F_N", "mu_M_1d_none", "mu_M_1d_kinetic", "ell_f_1d_kinetic",
                            "mu_M_theory_none", "mu_M_theory_kinetic", "ell_c_theory", "mu_M_2d_first")}
    t0 = time.perf_counter()
    for L in lengths:
        for P in loads:
            sets = [f"loading.P_ext={P}", f"geometry.L={L}", "loading.n_slip_events=1",
                    f"oned.n_nodes={nn}", f"oned.pressure_profile={a.profile}", "output.interface_every=1000"]
            res = {}
            for init in ("none", "kinetic"):
                cfg = load_1d(ROOT / "models/oned_otsuki2013.toml", sets + [f"oned.initial_stress={init}"])
                res[init] = simulate_1d(cfg).summary
                pr = T.params_from_config(cfg)
                rows[f"mu_M_theory_{init}"].append(float(T.mu_M(P, L, pr)))
            rows["ell_c_theory"].append(float(T.ell_c(P, L, pr)))
            rows["mu_M_1d_none"].append(res["none"]["mu_M_first"])
            rows["mu_M_1d_kinetic"].append(res["kinetic"]["mu_M_first"])
            rows["ell_f_1d_kinetic"].append(res["kinetic"]["ell_c"][0] if res["kinetic"]["ell_c"] else math.nan)
            rows["mu_M_2d_first"].append(math.nan if a.no_fem else run_2d(P, L, es))
            rows["L"].append(L)
            rows["P_ext"].append(P)
            rows["F_N"].append(P * L)
            print(f"L={L:g} P={P:.4g}: 1D none {rows['mu_M_1d_none'][-1]:.4f} kinetic "
                  f"{rows['mu_M_1d_kinetic'][-1]:.4f} | theory none {rows['mu_M_theory_none'][-1]:.4f} "
                  f"kinetic {rows['mu_M_theory_kinetic'][-1]:.4f} (ell_c {rows['ell_c_theory'][-1]:.3g}) | "
                  f"2D {rows['mu_M_2d_first'][-1]:.4f}  [{time.perf_counter() - t0:.0f} s]", flush=True)
    write_csv_atomic(a.out / "mu_M_vs_FN.csv", rows)
    mu_K = 0.1
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5))
    Ls = np.asarray(rows["L"])
    F = np.asarray(rows["F_N"])
    styles = {"mu_M_1d_none": ("1D numerics, virgin", "o-"), "mu_M_1d_kinetic": ("1D numerics, after slip", "s-"),
              "mu_M_theory_none": ("1D theory, virgin", "o:"), "mu_M_theory_kinetic": ("1D theory, after slip", "s:"),
              "mu_M_2d_first": ("2D FEM, first event", "^--")}
    print("exponent of mu_M - mu_K against F_N at fixed L:")
    for i, L in enumerate(lengths):
        sel = Ls == L
        for k, (lab, st) in styles.items():
            y = np.asarray(rows[k])[sel] - mu_K
            ex = exponent(F[sel], y)
            print(f"  L={L:g} {k}: {ex:.3f}")
            if np.any(np.isfinite(y)):
                ax.loglog(F[sel], np.where(y > 0, y, np.nan), st, color=f"C{list(styles).index(k)}",
                          alpha=1.0 if i == 0 else 0.5, label=f"{lab}, L={L:g} (slope {ex:.2f})")
    ax.set_xlabel("$F_N = P_{ext} L$ ($EH$ per unit depth)")
    ax.set_ylabel(r"$\mu_M - \mu_K$")
    ax.set_title(f"1D sheet vs 2D block, pressure profile: {a.profile}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(a.out / "mu_M_vs_FN.png", dpi=130)
    print(f"wrote {a.out / 'mu_M_vs_FN.csv'} and {a.out / 'mu_M_vs_FN.png'} in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
