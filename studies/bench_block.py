"""Benchmark of the block solver: implicit adaptive against the explicit baseline.

Run:  python studies/bench_block.py [--quick]

In one process (timings on a shared machine are noisy, so only ratios measured side by side
mean much):

1. the reference model (``models/otsuki2013_2d.toml``: L/H = 4, H/40, 3 stick-slip cycles)
   with the default implicit integrator — wall time and step count (target ≤ 60 s);
2. the explicit central-difference baseline and the implicit integrator on a case the
   explicit run can finish (L/H = 1, H/20, to the first bulk slip) — wall times, step counts,
   μ_M_first of both (they must agree within 1 % for the ratio to mean anything) and the
   speed ratio (target ≥ 100×).

``--quick`` runs the reference model to its first bulk slip only, on H/20.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem import load_config, simulate  # noqa: E402

MODEL = ROOT / "models" / "otsuki2013_2d.toml"
QUIET = ["output.vtk=false", "output.plots=false"]


def timed(sets):
    cfg = load_config(MODEL, QUIET + sets)
    t0 = time.perf_counter()
    res = simulate(cfg)
    return time.perf_counter() - t0, res.summary


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small cases only (CI)")
    args = ap.parse_args(argv)

    if args.quick:
        ref_sets = ["mesh.element_size=0.05", "loading.n_slip_events=1"]
        small = ["geometry.L=1", "mesh.element_size=0.1", "loading.n_slip_events=1"]
    else:
        ref_sets = []
        small = ["geometry.L=1", "mesh.element_size=0.05", "loading.n_slip_events=1"]

    print("1. reference model, implicit" + (" (quick: H/20, first bulk slip)" if args.quick else " (H/40, 3 cycles)"))
    w, s = timed(ref_sets)
    print(f"   wall {w:8.1f} s   steps {s['n_steps']:7d}   mu_M {['%.4f' % m for m in s['mu_M']]}"
          f"   timing {dict((k, round(v, 1)) for k, v in s['timing_s'].items())}")

    print("2. explicit baseline against implicit, L/H = 1" + (", H/10" if args.quick else ", H/20")
          + ", to the first bulk slip")
    # compile the explicit kernel first (numba), so that its time is not counted
    timed(["geometry.L=0.5", "mesh.element_size=0.125", "solver.integrator=explicit", "loading.preload_time=0.05",
           "loading.U_max=1e-9", "loading.wave_check=off"])
    we, se = timed(small + ["solver.integrator=explicit"])
    wi, si = timed(small)
    dmu = abs(si["mu_M_first"] - se["mu_M_first"]) / se["mu_M_first"]
    print(f"   explicit: wall {we:8.1f} s   steps {se['n_substeps']:9d} (dt = {se['dt']:.3g})   mu_M_first {se['mu_M_first']:.5f}")
    print(f"   implicit: wall {wi:8.1f} s   steps {si['n_steps']:9d}                   mu_M_first {si['mu_M_first']:.5f}")
    print(f"   mu_M difference {100 * dmu:.2f} %   speed ratio explicit/implicit = {we / wi:.1f}x"
          + ("" if dmu <= 0.01 else "   (WARNING: mu_M differ by more than 1 %: the ratio is not at equal accuracy)"))


if __name__ == "__main__":
    main()
