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
What it showed (docs/results/speed_accuracy.md, "Accuracy"): at H/20 the fixed-step runs converge (Δt = 0.01 and
0.005 agree to 1e-4) on a late peak, after the last large precursor has arrested, and the
explicit run agrees with them within 1 %; the adaptive default peaks earlier and lower,
because that precursor runs away instead, and a tighter rtol does not move it back.

With ``--ensemble N`` it asks the question statistically instead.  μ_M of one run sits near
thresholds (a precursor arrests or runs through), so one run against one run can differ by a
few per cent for reasons that have nothing to do with the time step.  Each setting is then run
N times with the top pressure per node perturbed by (1 + EPS·ξ), ξ ~ N(0, 1) seeded per member
(:func:`frictionfem.block.run.perturb_top_load`), and the study prints, per setting, the mean,
standard error and spread of μ_M of the first cycle, of the second, and of all later cycles
pooled, then the difference of each setting from the reference (fixed Δt = dt_front/2) in
units of the combined standard error.  A difference beyond 3 SE is a bias of the time step;
one within it is not resolved by N members.

Usage::

    python studies/dt_convergence.py [--mesh 0.05] [--explicit]
    python studies/dt_convergence.py --ensemble 8 [--eps 1e-6] [--mesh 0.1] [--slips 6] [--jobs 2]
    python studies/dt_convergence.py --quick          # CI: a 3-member ensemble at H/8, L/H = 2
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem import load_config, simulate  # noqa: E402

MODEL = ROOT / "models" / "otsuki2013_2d.toml"
#: every setting is named in full: the adaptive controller alone on the uniform mesh, plus the
#: setting's own keys (so the rule of solver.accuracy = "converged" adds nothing)
SURVEY = ["solver.accuracy=survey", "mesh.z_growth=1.0"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mesh", type=float, default=0.05, help="mesh.element_size (default 0.05 = H/20)")
    ap.add_argument("--explicit", action="store_true", help="also the explicit scheme (slow)")
    ap.add_argument("--fixed", default="0.04,0.02,0.01,0.005", help="fixed steps to run (comma-separated)")
    ap.add_argument("--ensemble", type=int, default=0, metavar="N",
                    help="compare ensembles of N perturbed runs per setting (default 0: single runs)")
    ap.add_argument("--eps", type=float, default=1e-6, help="relative perturbation of the top pressure per node")
    ap.add_argument("--slips", type=int, default=6, help="bulk slips per run in the ensemble mode")
    ap.add_argument("--jobs", type=int, default=2, help="members run in parallel (ensemble mode)")
    ap.add_argument("--cases", default="default,resolve_fronts,fixed",
                    help="ensemble settings to compare (comma-separated subset of default,resolve_fronts,fixed)")
    ap.add_argument("--quick", action="store_true", help="CI: a 3-member ensemble at H/8, L/H = 2, 3 slips")
    args = ap.parse_args(argv)
    if args.quick:
        return ensemble_study(3, args.eps, 0.125, 3, args.jobs, ["default", "fixed"],
                              extra=["geometry.L=2", "loading.V=1e-4"])
    if args.ensemble:
        return ensemble_study(args.ensemble, args.eps, args.mesh, args.slips, args.jobs, args.cases.split(","))
    base = ["output.vtk=false", "output.plots=false", f"mesh.element_size={args.mesh}", "loading.n_slip_events=1",
            *SURVEY]
    cases = [("adaptive (survey)", []), ("adaptive, rtol = 2.5e-4", ["solver.rtol=2.5e-4"]),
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



def _member(toml_text: str, eps: float, seed: int) -> dict:
    """One perturbed run from a resolved config (picklable for joblib): μ_M per cycle, steps, wall."""
    import tomllib
    from frictionfem import validate
    cfg = validate(tomllib.loads(toml_text))
    t0 = time.perf_counter()
    from frictionfem.block.run import simulate as simulate_block
    s = simulate_block(cfg, perturbation={"eps": eps, "seed": seed}).summary
    return {"seed": seed, "mu_M": list(s["mu_M"]), "steps": s["n_steps"], "wall": time.perf_counter() - t0}


def _stat(x):
    import numpy as np
    x = np.asarray([v for v in x if v == v], dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan, 0
    sd = float(x.std(ddof=1)) if x.size > 1 else math.nan
    return float(x.mean()), sd / math.sqrt(x.size) if x.size > 1 else math.nan, sd, int(x.size)


def ensemble_study(n, eps, mesh, slips, jobs, cases, extra=()):
    """Ensembles of ``n`` perturbed runs per setting; prints the statistics and the differences from
    the fixed-step reference (Δt = dt_front/2) in standard errors.  Returns {case: statistics}."""
    from joblib import Parallel, delayed
    from frictionfem.block.operators import build_operators
    from frictionfem.block.steppers import ImplicitStepper, Loading
    base = ["output.vtk=false", "output.plots=false", f"mesh.element_size={mesh}",
            f"loading.n_slip_events={slips}", "loading.U_max=1.0", *SURVEY, *extra]
    cfg0 = load_config(MODEL, base)
    dt_front = ImplicitStepper(build_operators(cfg0), cfg0, Loading.from_config(cfg0)).dt_front
    settings = {"default": [], "resolve_fronts": ["solver.resolve_fronts=true"],
                "fixed": ["solver.adaptive=false", f"solver.dt_max={0.5 * dt_front:.6g}"]}
    unknown = [c for c in cases if c not in settings]
    if unknown:
        raise SystemExit(f"--cases: unknown {unknown}; allowed: {', '.join(settings)}")
    print(f"ensembles of {n} runs, top pressure perturbed by (1 + {eps:g} xi); element {mesh}, "
          f"{slips} slips; dt_front = {dt_front:.4g}, reference: fixed dt = {0.5 * dt_front:.4g}", flush=True)
    out = {}
    for case in cases:
        cfg = load_config(MODEL, base + settings[case])
        text = cfg.to_toml()
        t0 = time.perf_counter()
        res = Parallel(n_jobs=min(jobs, n))(delayed(_member)(text, eps, seed) for seed in range(1, n + 1))
        wall = time.perf_counter() - t0
        first = [r["mu_M"][0] if r["mu_M"] else math.nan for r in res]
        second = [r["mu_M"][1] if len(r["mu_M"]) > 1 else math.nan for r in res]
        later = [m for r in res for m in r["mu_M"][1:]]
        out[case] = {"first": _stat(first), "second": _stat(second), "later": _stat(later),
                     "steps": sum(r["steps"] for r in res) / n, "wall": wall, "members": res}
        f, c2, lt = out[case]["first"], out[case]["second"], out[case]["later"]
        print(f"{case:15s} first {f[0]:.4f} ± {f[1]:.4f} (sd {f[2]:.4f})  second {c2[0]:.4f} ± {c2[1]:.4f} "
              f"(sd {c2[2]:.4f})  later {lt[0]:.4f} ± {lt[1]:.4f} (sd {lt[2]:.4f}, n = {lt[3]})  "
              f"steps {out[case]['steps']:.0f}  wall {wall:.1f} s", flush=True)
    if "fixed" in out:
        ref = out["fixed"]
        for case in cases:
            if case == "fixed":
                continue
            parts = []
            for q in ("first", "second", "later"):
                m, se = out[case][q][0], out[case][q][1]
                mr, ser = ref[q][0], ref[q][1]
                se2 = math.hypot(se, ser) if (se == se and ser == ser) else math.nan
                if not se2 == se2:
                    parts.append(f"{q} {100 * (m - mr) / mr:+.2f} %")
                elif se2 <= 1e-4 * abs(mr):
                    # both ensembles (nearly) deterministic: a z-score would only amplify round-off
                    parts.append(f"{q} {100 * (m - mr) / mr:+.2f} % (deterministic)")
                else:
                    parts.append(f"{q} {100 * (m - mr) / mr:+.2f} % ({(m - mr) / se2:+.1f} SE)")
            print(f"{case} against the fixed-step reference: " + ", ".join(parts)
                  + f"; steps {ref['steps'] / out[case]['steps']:.1f}x fewer", flush=True)
    return out


if __name__ == "__main__":
    main()
