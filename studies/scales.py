"""Friction across scales in one figure: one junction, many junctions, a macroscopic block.

    python studies/scales.py [--quick] [--no-fem] [--out runs/scales]

(a) a single Hertz junction: F ∝ W^{γ/β}: W^{2/3} (commensurate), W^{1/3} (incommensurate) —
    Amontons' law fails;
(b) many junctions (Greenwood–Williamson, Gaussian summits; and the exponential tail, exactly
    linear): F ∝ W^{≈1} for both junction kinds — Amontons' law is restored;
(c) the macroscopic block (2D FEM, ``frictionfem.simulate`` on a coarse mesh, first bulk slip, plus
    the 1D-sheet theory ``frictionfem.oned.theory.mu_M``): μ_M falls with F_N — Amontons' law breaks
    down again, now through the precursor mechanics.
Writes ``scales.png`` and ``scales.json`` (every plotted number) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem.asperity import junction  # noqa: E402

FEM_SETS = ["mesh.element_size=0.125", "loading.n_slip_events=1", "output.vtk=false", "output.plots=false",
            "loading.V=1e-4", "loading.ramp_time=5", "loading.preload_time=5"]


def panel_single():
    z = np.geomspace(1e-4, 1e-1, 50)
    out = {"z": z}
    for kind in junction.JUNCTIONS:
        law = junction.hertz_law(junction=kind, shear_strength=0.1)
        dA, dW, dF = junction.single_junction(z, law)
        out[kind] = {"W": dW, "F": dF, "slope": float(np.polyfit(np.log(dW), np.log(dF), 1)[0]),
                     "expected": law.gamma / law.beta}
    return out


def panel_many(sigma=0.01):
    h = np.linspace(1.0, 4.5, 60)
    out = {"h": h}
    for kind in junction.JUNCTIONS:
        law = junction.hertz_law(junction=kind, shear_strength=0.1)
        t = junction.totals(h * sigma, junction.Surface(sigma1=sigma), law)
        te = junction.totals(h * sigma, junction.Surface("exponential", lam=3.0 / sigma), law)
        out[kind] = {"W": t["W"], "F": t["F"], "slope": float(np.polyfit(np.log(t["W"]), np.log(t["F"]), 1)[0]),
                     "W_exp": te["W"], "F_exp": te["F"],
                     "slope_exp": float(np.polyfit(np.log(te["W"]), np.log(te["F"]), 1)[0])}
    return out


def panel_block(loads, fem: bool = True):
    from frictionfem.oned import theory
    from frictionfem.oned.config import load_config as load_oned
    cfg1 = load_oned(ROOT / "models" / "oned_otsuki2013.toml")
    L = cfg1.geometry.L
    P_th = np.geomspace(min(loads) / 2, max(loads) * 2, 40)
    out = {"P_theory": P_th, "F_N_theory": P_th * L,
           "mu_M_theory": np.asarray(theory.mu_M(P_th, L, theory.params_from_config(cfg1)), float),
           "L_theory": L}
    if fem:
        from frictionfem import load_config, simulate
        mus, FN, walls = [], [], []
        for P in loads:
            t0 = time.perf_counter()
            cfg = load_config(ROOT / "models" / "otsuki2013_2d.toml", [f"loading.P_ext={P}", *FEM_SETS])
            res = simulate(cfg)
            mus.append(float(res.summary["mu_M_first"]))
            FN.append(float(P * cfg.geometry.L))
            walls.append(time.perf_counter() - t0)
            print(f"  FEM P_ext = {P:.4g}: mu_M_first = {mus[-1]:.4f} ({walls[-1]:.1f} s)", flush=True)
        out.update({"P_fem": np.asarray(loads), "F_N_fem": np.asarray(FN), "mu_M_fem": np.asarray(mus),
                    "wall_s": walls, "fem_overrides": FEM_SETS})
    return out


def plot(single, many, block, path: Path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(14, 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots(1, 3)
    for kind, c in zip(junction.JUNCTIONS, ("C0", "C3")):
        s = single[kind]
        ax[0].loglog(s["W"], s["F"], c, label=f"{kind}: slope {s['slope']:.3f} (γ/β = {s['expected']:.3f})")
        m = many[kind]
        ax[1].loglog(m["W"], m["F"], c, label=f"{kind}, Gaussian: slope {m['slope']:.3f}")
        ax[1].loglog(m["W_exp"], m["F_exp"], c + ":", label=f"{kind}, exponential tail: slope {m['slope_exp']:.3f}")
    ax[0].set_title("(a) one junction: $F \\propto W^{\\gamma/\\beta}$")
    ax[0].set_xlabel("junction load $\\delta W$")
    ax[0].set_ylabel("junction static friction $\\delta F$")
    ax[1].set_title("(b) many junctions (GW): $F \\propto W$")
    ax[1].set_xlabel("total load $W$")
    ax[1].set_ylabel("total static friction $F$")
    b = block
    ax[2].semilogx(b["F_N_theory"], b["mu_M_theory"], "k-", label=f"1D sheet theory (L = {b['L_theory']:g})")
    if "mu_M_fem" in b:
        ax[2].semilogx(b["F_N_fem"], b["mu_M_fem"], "o", color="C2", label="2D FEM, first bulk slip (coarse mesh)")
    ax[2].set_title("(c) macroscopic block: $\\mu_M$ falls with $F_N$")
    ax[2].set_xlabel("normal force $F_N = P_{ext}L$ (per unit depth)")
    ax[2].set_ylabel("macroscopic static friction $\\mu_M$")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.savefig(path, dpi=150)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 FEM loads instead of 6")
    ap.add_argument("--no-fem", action="store_true", help="theory only in panel (c)")
    ap.add_argument("--out", type=Path, default=Path("runs/scales"))
    a = ap.parse_args(argv)
    loads = [0.002, 0.006, 0.015] if a.quick else [0.001, 0.002, 0.004, 0.006, 0.01, 0.015]
    single, many = panel_single(), panel_many()
    block = panel_block(loads, fem=not a.no_fem)
    a.out.mkdir(parents=True, exist_ok=True)
    plot(single, many, block, a.out / "scales.png")
    from frictionfem.io.rundir import to_jsonable, write_json_atomic
    data = {"single": single, "many": many, "block": block}
    write_json_atomic(a.out / "scales.json", data)
    for kind in junction.JUNCTIONS:
        print(f"{kind}: single-junction slope {single[kind]['slope']:.4f} (expected {single[kind]['expected']:.4f}); "
              f"GW slope {many[kind]['slope']:.4f}; exponential-tail slope {many[kind]['slope_exp']:.6f}")
    if "mu_M_fem" in block:
        print("FEM mu_M_first vs F_N:", json.dumps(to_jsonable(dict(zip(block["F_N_fem"], block["mu_M_fem"])))))
    print(f"wrote {a.out / 'scales.png'}, {a.out / 'scales.json'}")


if __name__ == "__main__":
    main()
