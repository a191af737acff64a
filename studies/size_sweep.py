"""How does mu_M depend on the length L of the block at fixed pressure P_ext?

    python studies/size_sweep.py --quick --out /tmp/size_quick          # 1D sheet, 5 lengths, < 60 s
    python studies/size_sweep.py --out runs/study_size --jobs 2         # block, 5 lengths, coarse mesh

Amontons' law would make mu_M independent of L (and of F_N = P_ext L).  In the precursor picture
the bulk slips once the arrested front ell_c (set by P_ext, not by L) is a fixed fraction of L, so
at fixed P_ext mu_M falls with L: mu_M - mu_K ~ L^b.  We fit b (frictionfem.fit, x = L) over the
lengths where ell < L/2 and compare it with the load exponent of studies/load_sweep.py.

The grid spacing is kept fixed (dx = 0.1 H in 1D, element 0.125 H in the block), so the node
count grows with L: each point is given explicitly ([[points]]: geometry.L and oned.n_nodes).

Writes ``results.csv``, ``mu_M_vs_L.png``, ``fit.json``/``fit.png`` to ``--out``.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "studies"))

from frictionfem.fit import fit_results  # noqa: E402
from frictionfem.sweep import run_sweep, sweep_from_dict  # noqa: E402
from load_sweep import fit_line  # noqa: E402


def sweep_def(quick: bool, P: float) -> dict:
    if quick:
        Ls = [2.0, 3.0, 4.0, 6.0, 8.0]
        return {"base": str(ROOT / "models" / "oned_otsuki2013.toml"), "kind": "oned",
                "set": {"loading.n_slip_events": 1, "output.plots": False, "loading.V": 1e-4,
                        "loading.ramp_time": 5.0, "loading.P_ext": P},
                "points": [{"geometry.L": L, "oned.n_nodes": int(round(L / 0.1)) + 1} for L in Ls]}
    return {"base": str(ROOT / "models" / "otsuki2013_2d.toml"), "kind": "block",
            "set": {"mesh.element_size": 0.125, "loading.V": 1e-4, "loading.ramp_time": 5.0,
                    "loading.preload_time": 5.0, "loading.P_ext": P},
            "grid": {"geometry.L": [2.0, 3.0, 4.0, 6.0, 8.0]}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--quick", action="store_true", help="1D sheet, 5 lengths, first cycle (< 60 s)")
    ap.add_argument("--P", type=float, default=0.02, help="P_ext (default 0.02)")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    sw = sweep_from_dict(sweep_def(a.quick, a.P), origin="size_sweep")
    y = "mu_M_first" if a.quick else "mu_M_steady"
    res = run_sweep(sw, jobs=a.jobs, out=a.out / "sweep", progress=True)
    shutil.copyfile(res.results_csv, a.out / "results.csv")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ok = sorted((r for r in res.rows if r["status"] == "ok"), key=lambda r: r["L"])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot([r["L"] for r in ok], [r[y] for r in ok], "o-", label=y)
    ax[0].axhline(ok[0]["mu_S"], ls=":", color="k", lw=0.8, label=r"$\mu_S$")
    ax[0].axhline(ok[0]["mu_K"], ls="-.", color="k", lw=0.8, label=r"$\mu_K$")
    ax[0].set_xlabel("$L/H$")
    ax[0].set_ylabel(y)
    ax[0].set_title(f"{sw.kind}, P_ext = {a.P:g}")
    ax[0].legend(fontsize=8)
    ax[1].plot([r["L"] for r in ok], [r["ell_c_two_line"] for r in ok], "s-", label="ell_c (two-line)")
    ax[1].plot([r["L"] for r in ok], [r["ell_c"] for r in ok], "o-", label="ell_c (quasi-static)")
    ax[1].plot([r["L"] for r in ok], [r["L"] / 2 for r in ok], "k--", lw=0.8, label="L/2")
    ax[1].set_xlabel("$L/H$")
    ax[1].set_ylabel("front length at the bulk slip")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out / "mu_M_vs_L.png", dpi=120)
    plt.close(fig)

    # range rule ell < L/2: in 1D the two-line front length is noisy at fixed P (NaN where the fit
    # fails), so --quick uses the 1D theory's ell_c (independent of L at fixed P_ext)
    ell = "ell_c_theory" if a.quick else "ell_c_two_line"
    fit = fit_results(a.out / "results.csv", out=a.out, x="L", y=y, y0="mu_K", ell=ell)
    g = fit["groups"][0]
    print("size exponent " + fit_line(g, "b") if g.get("status") == "ok" else f"no size fit: {g.get('error')}")
    print(f"wrote {a.out}: results.csv, mu_M_vs_L.png, fit.json, fit.png")


if __name__ == "__main__":
    main()
