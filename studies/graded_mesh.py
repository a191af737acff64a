"""A mesh graded in height (``mesh.z_growth``): does it keep μ_M, and what does it save?

    python studies/graded_mesh.py                       # reference model: L/H = 4, H/40, 3 cycles
    python studies/graded_mesh.py --cases uniform_rf,graded_rf --mesh 0.025 --slips 3
    python studies/graded_mesh.py --quick               # CI size: L/H = 2, H/10, first slip, two cases

Each case is the reference model (``models/otsuki2013_2d.toml``, P_ext = 0.006) with:

* ``uniform_rf``       uniform mesh, ``solver.resolve_fronts = true`` (the converged reference);
* ``graded_rf``        graded mesh (``GRADED``: uniform up to z = 0.2 H, then each row 1.3× taller, at most
                       8 element sizes), ``resolve_fronts``;
* ``uniform_default``  uniform mesh, the adaptive controller alone (``solver.accuracy = "survey"``);
* ``graded_default``   graded mesh, the same;
* ``graded_dtK``       graded mesh, the same with the step capped at K × dt_front
                       (``solver.front_steps = K``, K = 2, 4; K = 4 is ``solver.accuracy = "converged"`` at H/40).

Every case sets ``solver.accuracy = "survey"`` and its mesh explicitly, so that the rule of
``"converged"`` adds nothing to what a case names.

Printed per case: μ_M of every cycle, μ_M_first, μ_M_steady (the mean after the first), steps, DOFs, wall
time; then every case against the first one (by default ``uniform_rf``): the relative change of each
cycle's μ_M and the speed ratio. The cases run one after the other in this process, so the wall-time
ratios are measured side by side.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODEL = ROOT / "models" / "otsuki2013_2d.toml"
QUIET = ["output.vtk=false", "output.plots=false"]
from frictionfem.block.accuracy import GRADING  # noqa: E402  (the one home of the measured grading)

GRADED = [f"mesh.{k}={v!r}" for k, v in GRADING.items()]
#: the solver measured as such: the adaptive controller, uniform unless graded here
SURVEY = ["solver.accuracy=survey", "mesh.z_growth=1.0"]
CASES = ("uniform_rf", "graded_rf", "uniform_default", "graded_default", "graded_dt2", "graded_dt4")


def case_sets(name: str, es: float) -> list[str]:
    """The ``--set`` overrides of one case."""
    if name not in CASES:
        raise SystemExit(f"--cases: unknown case {name!r}; allowed: {', '.join(CASES)}")
    mesh = SURVEY + (GRADED if name.startswith("graded") else [])
    if name.endswith("_rf"):
        return mesh + ["solver.resolve_fronts=true"]
    if name.startswith("graded_dt"):
        return mesh + [f"solver.front_steps={float(name[len('graded_dt'):])!r}"]
    return mesh


def run_case(name: str, es: float, slips: int, extra=()) -> dict:
    from frictionfem import load_config, simulate
    cfg = load_config(MODEL, QUIET + [f"mesh.element_size={es!r}", f"loading.n_slip_events={slips}"]
                      + case_sets(name, es) + list(extra))
    t0 = time.perf_counter()
    s = simulate(cfg).summary
    return {"case": name, "mu_M": list(s["mu_M"]), "mu_M_first": s["mu_M_first"], "mu_M_steady": s["mu_M_steady"],
            "steps": s["n_steps"], "ndof": s["ndof"], "wall_s": time.perf_counter() - t0}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default=None, help=f"comma-separated subset of {', '.join(CASES)}; the first is "
                    "the reference of the comparison (default: all; --quick: uniform_rf,graded_rf)")
    ap.add_argument("--mesh", type=float, default=None, help="mesh.element_size (default 0.025; --quick 0.1)")
    ap.add_argument("--slips", type=int, default=None, help="bulk slips per run (default 3; --quick 1)")
    ap.add_argument("--quick", action="store_true", help="CI size: L/H = 2, H/10, first slip, uniform_rf against graded_rf")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="one more model override for every case (repeatable), e.g. loading.P_ext=0.012")
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    a = ap.parse_args(argv)
    es = a.mesh or (0.1 if a.quick else 0.025)
    slips = a.slips or (1 if a.quick else 3)
    if not 0.0 < es <= 0.25:
        ap.error(f"--mesh must be in (0, 0.25], got {es}")
    if not 1 <= slips <= 50:
        ap.error(f"--slips must be in 1..50, got {slips}")
    names = (a.cases or ("uniform_rf,graded_rf" if a.quick else ",".join(CASES))).split(",")
    for n in names:
        case_sets(n, es)                       # unknown names refused before any run
    from frictionfem import load_config
    load_config(MODEL, QUIET + a.sets)         # bad --set refused before any run (names the key)
    rows = []
    for n in names:
        r = run_case(n, es, slips, (["geometry.L=2"] if a.quick else []) + a.sets)
        rows.append(r)
        print(f"{n:16s} ndof {r['ndof']:6d}  steps {r['steps']:7d}  wall {r['wall_s']:8.1f} s  mu_M "
              + " / ".join(f"{m:.4f}" for m in r["mu_M"])
              + f"  steady {r['mu_M_steady']:.4f}", flush=True)
    ref = rows[0]
    print(f"\nagainst {ref['case']}: relative change of mu_M per cycle (%), steady, speed-up")
    for r in rows[1:]:
        per = [(m / m0 - 1.0) * 100 for m, m0 in zip(r["mu_M"], ref["mu_M"])]
        st = (r["mu_M_steady"] / ref["mu_M_steady"] - 1.0) * 100 if math.isfinite(ref["mu_M_steady"]) else math.nan
        print(f"  {r['case']:16s} " + " / ".join(f"{p:+.2f}" for p in per) + f"   steady {st:+.2f}   "
              f"{ref['wall_s'] / r['wall_s']:.2f}x faster, {r['steps'] / ref['steps']:.2f} of the steps")
    if a.out:
        tmp = a.out.with_suffix(a.out.suffix + ".tmp")
        tmp.write_text(json.dumps(rows, indent=1) + "\n")
        tmp.replace(a.out)
    return rows


if __name__ == "__main__":
    main()
