"""Is μ_M of the first slip converged in the time step?  The adaptive default against fixed
small steps, solver.resolve_fronts and (optionally) the explicit scheme.

The reference model at L/H = 4 is run to its first bulk slip at one mesh (default H/20) with

* the adaptive default and a tighter ``solver.rtol``;
* ``solver.resolve_fronts = true`` (every step at most dt_front, a quarter of one element's
  shear-wave transit time);
* plain fixed steps (``solver.adaptive = false``) at several Δt;
* with ``--explicit``, the explicit central-difference scheme at its stable step (about
  15 min at H/20).

For each it prints μ_M_first, the time of the peak, the accepted steps and the wall time.
What it showed (README, "Accuracy"): at H/20 the fixed-step runs converge (Δt = 0.01 and
0.005 agree to 1e-4) on a late peak, after the last large precursor has arrested, and the
explicit run agrees with them within 1 %; the adaptive default peaks earlier and lower,
because that precursor runs away instead, and a tighter rtol does not move it back.

Usage::

    python studies/dt_convergence.py [--mesh 0.05] [--explicit]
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mesh", type=float, default=0.05, help="mesh.element_size (default 0.05 = H/20)")
    ap.add_argument("--explicit", action="store_true", help="also the explicit scheme (slow)")
    ap.add_argument("--fixed", default="0.04,0.02,0.01,0.005", help="fixed steps to run (comma-separated)")
    args = ap.parse_args(argv)
    base = ["output.vtk=false", "output.plots=false", f"mesh.element_size={args.mesh}", "loading.n_slip_events=1"]
    cases = [("adaptive default", []), ("adaptive, rtol = 2.5e-4", ["solver.rtol=2.5e-4"]),
             ("resolve_fronts", ["solver.resolve_fronts=true"])]
    cases += [(f"fixed dt = {dt}", ["solver.adaptive=false", f"solver.dt_max={dt}"])
              for dt in args.fixed.split(",") if dt]
    if args.explicit:
        cases.append(("explicit (stable step)", ["solver.integrator=explicit"]))
    print(f"L/H = 4, element size {args.mesh}, to the first bulk slip")
    print(f"{'case':28s} {'mu_M_first':>10s} {'t at peak':>10s} {'steps':>9s} {'wall s':>8s}")
    for label, sets in cases:
        cfg = load_config(MODEL, base + sets)
        t0 = time.perf_counter()
        r = simulate(cfg)
        w = time.perf_counter() - t0
        s = r.summary
        steps = s.get("n_substeps") or s["n_steps"]
        print(f"{label:28s} {s['mu_M_first']:10.5f} {s['t_at_mu_M'][0]:10.1f} {steps:9d} {w:8.1f}", flush=True)


if __name__ == "__main__":
    main()
