"""Benchmarks of the block solver, each measured in this one process (timings on a shared
machine are noisy: only ratios measured side by side mean much).

Run:  python studies/bench_block.py [--quick] [--only ref,acc,a,b,c,d,f,g,p]

ref  the reference model (``models/otsuki2013_2d.toml``: L/H = 4, H/40, 3 stick-slip cycles)
     as shipped (``solver.accuracy = "converged"``): wall time and steps.
acc  the reference model with ``solver.accuracy = "converged"`` (the default) against ``"survey"``,
     alternated in this process (survey, converged, survey, converged): μ_M per cycle, steps, the
     best wall time of each and their ratio (``--quick``: H/20, first bulk slip).
a    implicit default against the explicit central-difference baseline at equal μ_M (±1 %)
     on a case the explicit run can finish (L/H = 1, H/20, to the first bulk slip): wall
     times, steps and the speed ratio (target ≥ 300×).
b    cost per stick-slip cycle against the number of degrees of freedom, element sizes H/10,
     H/20, H/40, H/80 at L/H = 4 (two bulk slips each; the cost of the second cycle, from the
     end of the first slip to the end of the second), with the fitted exponent
     (target ≤ 1.2).
c    per-step cost of the reference run in units of one back-substitution of the factorised
     matrix, measured here (target ≤ 3; the floor of the scheme is 2: trial velocities and
     final field).
d    peak memory (resident set) of a run at L/H = 16, H/40 to its first bulk slip, in a
     fresh process (target < 2 GB).
g    the graded mesh (``mesh.z_growth``, both with ``solver.accuracy = "survey"``): the reference geometry (L/H = 4, H/40; ``--L 16`` for
     L/H = 16) to its first bulk slip with ``solver.resolve_fronts = true``, on the uniform mesh and
     graded above z = 0.2 H by 1.3 a row (``graded_mesh.GRADED``), back to back: μ_M_first of each, their
     difference, DOFs, steps, wall times and the speed ratio (not in the default set).
f    the fused compiled step (``ImplicitStepper.fused``, the default) against the same
     compiled parts called one by one (``fused = False``), alternated in this process (parts, fused,
     parts, fused): L/H = 4, H/20, P_ext = 0.006, ``resolve_fronts``, first bulk slip (``--quick``:
     H/10); wall times, steps, μ_M_first of each and the speed ratio of the better of each pair
     (not in the default set).
p    the case of a with the explicit scheme at the step the published runs used (Δt = 1e-6,
     PHYSICS.md), run in full, not projected: wall time, μ_M_first and the ratio to the
     implicit default timed in the same process (about 2 hours here; not in the default set).

``--quick`` shrinks every case (CI): the reference on H/20 to its first slip, a on H/10,
b over H/5, H/10, d at L/H = 8, H/5.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from frictionfem import load_config, simulate  # noqa: E402

MODEL = ROOT / "models" / "otsuki2013_2d.toml"
QUIET = ["output.vtk=false", "output.plots=false"]
#: the adaptive controller alone on the uniform mesh: the solver measured as such (b, f, g)
SURVEY = ["solver.accuracy=survey", "mesh.z_growth=1.0"]


def timed(sets, progress=False):
    cfg = load_config(MODEL, QUIET + sets)
    t0 = time.perf_counter()
    res = simulate(cfg, progress=progress)
    return time.perf_counter() - t0, res


def backsub_seconds(cfg, repeat: int = 30) -> float:
    """Best-of-5 time of one back-substitution with the factorised A of the largest step."""
    from frictionfem.block.accuracy import resolve
    from frictionfem.block.operators import build_operators
    from frictionfem.block.steppers import ImplicitStepper, Loading
    cfg = resolve(cfg)              # the mesh and steps the run itself used
    ops = build_operators(cfg)
    st = ImplicitStepper(ops, cfg, Loading.from_config(cfg))
    lu = st.level(0)["lu"]
    b = np.random.default_rng(0).normal(size=st.F.size)
    lu.solve(b)
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat):
            lu.solve(b)
        best = min(best, (time.perf_counter() - t0) / repeat)
    return best


def bench_ref(quick):
    sets = ["mesh.element_size=0.05", "loading.n_slip_events=1"] if quick else []
    print("ref. reference model, implicit" + (" (quick: H/20, first bulk slip)" if quick else " (H/40, 3 cycles)"))
    w, r = timed(sets)
    s = r.summary
    print(f"   wall {w:8.1f} s   steps {s['n_steps']:7d}   mu_M {['%.4f' % m for m in s['mu_M']]}")
    print(f"   steps by phase {s['steps_by_phase']}   rejected {s['rejected_steps']}")
    print(f"   timing {dict((k, round(v, 2)) for k, v in s['timing_s'].items())}")
    return sets, w, s


# the step of the published explicit runs (PHYSICS.md), far below the stable step
DT_PUBLISHED = 1e-6
# a run that ends within 0.35 time units (no bulk slip): for compiling and for code-path checks
SHORT = ["loading.preload_time=0.05", "loading.U_max=1e-9", "loading.wave_check=off"]


def case_a(quick):
    """The case of parts a and p: L/H = 1, H/20 (H/10 with --quick), to the first bulk slip."""
    return ["geometry.L=1", "mesh.element_size=" + ("0.1" if quick else "0.05"), "loading.n_slip_events=1"]


def compile_explicit():
    """Run a tiny explicit case so that numba's compilation is not counted in a timing."""
    timed(["geometry.L=0.5", "mesh.element_size=0.125", "solver.integrator=explicit"] + SHORT)


def bench_a(quick):
    small = case_a(quick)
    print("a. explicit baseline against implicit, L/H = 1" + (", H/10" if quick else ", H/20")
          + ", to the first bulk slip")
    compile_explicit()
    we, re_ = timed(small + ["solver.integrator=explicit"])
    wi, ri = timed(small)
    se, si = re_.summary, ri.summary
    dmu = abs(si["mu_M_first"] - se["mu_M_first"]) / se["mu_M_first"]
    print(f"   explicit: wall {we:8.2f} s   steps {se['n_substeps']:9d} (dt = {se['dt']:.3g})   "
          f"mu_M_first {se['mu_M_first']:.5f}")
    print(f"   implicit: wall {wi:8.2f} s   steps {si['n_steps']:9d}                   mu_M_first {si['mu_M_first']:.5f}")
    print(f"   mu_M difference {100 * dmu:.2f} %   speed ratio explicit/implicit = {we / wi:.1f}x"
          + ("" if dmu <= 0.01 else "   (WARNING: mu_M differ by more than 1 %: the ratio is not at equal accuracy)"))
    # at the published step: time the same compiled kernel over a short window and project
    dt_pub = DT_PUBLISHED
    cfl_pub = dt_pub / (se["dt"] / cfl_of(small))       # dt = cfl × the stable step
    if cfl_pub < 1.0:
        per_pub = explicit_step_seconds(small + [f"solver.cfl={cfl_pub:.6g}"], n_steps=10000 if quick else 200000)
        proj = se["n_substeps"] * (se["dt"] / dt_pub) * per_pub
        print(f"   published step dt = {dt_pub:g}: explicit kernel {1e6 * per_pub:.1f} us/step (stable step: "
              f"{1e6 * we / se['n_substeps']:.1f}); projected explicit time to the first slip {proj:.0f} s = "
              f"{proj / wi:.0f}x the implicit run (projected from the measured step cost, not run)")
    return we / wi


def bench_p(quick):
    """The explicit scheme at the published step Δt = 1e-6, run to the first bulk slip."""
    from frictionfem.block.operators import build_operators
    from frictionfem.block.steppers import stable_dt
    small = case_a(quick)
    dt_pub = DT_PUBLISHED
    cfg = load_config(MODEL, QUIET + small)
    dt_stable = stable_dt(build_operators(cfg))
    cfl_pub = dt_pub / dt_stable
    print(f"p. explicit at the published step dt = {dt_pub:g} (cfl = {cfl_pub:.4g} of the stable {dt_stable:.4g}), "
          f"run in full; L/H = 1, {'H/10' if quick else 'H/20'}, to the first bulk slip")
    if quick:
        # CI: the same code path over a short window only (the full run takes hours)
        small = small + SHORT
        print("   (quick: the code path over 0.35 time units only; no bulk slip, so no mu_M)")
    compile_explicit()
    wi0, ri0 = timed(small)
    sys.stdout.flush()
    we, re_ = timed(small + ["solver.integrator=explicit", f"solver.cfl={cfl_pub:.10g}"], progress=not quick)
    wi1, ri1 = timed(small)
    se, si = re_.summary, ri1.summary
    wi = min(wi0, wi1)
    dmu = abs(si["mu_M_first"] - se["mu_M_first"]) / se["mu_M_first"]
    print(f"   explicit: wall {we:9.1f} s   steps {se['n_substeps']:10d} (dt = {se['dt']:.3g}, "
          f"{1e6 * we / se['n_substeps']:.1f} us/step)   mu_M_first {se['mu_M_first']:.5f}")
    print(f"   implicit: wall {wi0:.2f} s before, {wi1:.2f} s after   steps {si['n_steps']}   "
          f"mu_M_first {si['mu_M_first']:.5f}")
    print(f"   mu_M difference {100 * dmu:.2f} %   speed ratio explicit/implicit = {we / wi:.0f}x (measured)"
          + ("" if dmu <= 0.01 else "   (WARNING: mu_M differ by more than 1 %)"))
    return we / wi


def cfl_of(sets):
    return load_config(MODEL, QUIET + sets).solver.cfl


def explicit_step_seconds(sets, n_steps):
    """Wall seconds per step of the explicit kernel over about n_steps steps (after the first
    chunk, which may include compilation)."""
    from frictionfem.block.operators import build_operators
    from frictionfem.block.steppers import ExplicitStepper, Loading
    cfg = load_config(MODEL, QUIET + sets + ["solver.integrator=explicit"])
    ops = build_operators(cfg)
    st = ExplicitStepper(ops, cfg, Loading.from_config(cfg))
    gen = st.run()
    next(gen)
    n0, t0 = st.n_substeps, time.perf_counter()
    while st.n_substeps - n0 < n_steps:
        next(gen)
    return (time.perf_counter() - t0) / (st.n_substeps - n0)


def second_cycle(res):
    """(wall seconds, steps) of the second stick-slip cycle: from the end of bulk slip 1 to
    the end of bulk slip 2, read from the history's wall-clock column (None without it)."""
    h = res.history
    ev = res.summary["events"]
    if len(ev) < 2 or not (ev[1]["end_t"] == ev[1]["end_t"]):
        return None
    i0 = int(np.searchsorted(h["t"], ev[0]["end_t"]))
    i1 = int(np.searchsorted(h["t"], ev[1]["end_t"]))
    return float(h["wall"][i1] - h["wall"][i0]), int(h["step"][i1] - h["step"][i0])


def bench_b(quick):
    sizes = [0.2, 0.1] if quick else [0.1, 0.05, 0.025, 0.0125]
    print("b. cost per stick-slip cycle against DOFs, L/H = 4 (second cycle)")
    nd, cost = [], []
    for h in sizes:
        w, r = timed(SURVEY + [f"mesh.element_size={h}", "loading.n_slip_events=2"])
        c = second_cycle(r)
        s = r.summary
        if c is None:
            print(f"   H/{1 / h:.0f}: ndof {s['ndof']:7d}   no second cycle (stop: {s['stop_reason']})")
            continue
        sec, nsteps = c
        nd.append(s["ndof"])
        cost.append(sec)
        tm = s["timing_s"]
        tb = backsub_seconds(load_config(MODEL, QUIET + SURVEY + [f"mesh.element_size={h}"]), repeat=10)
        print(f"   H/{1 / h:.0f}: ndof {s['ndof']:7d}   cycle {sec:8.2f} s   steps/cycle {nsteps:6d}   "
              f"{1e3 * sec / nsteps:.3f} ms/step   run wall {w:.1f} s   mu_M {['%.4f' % m for m in s['mu_M']]}")
        print(f"          whole run: back-substitutions {100 * tm['solve'] / w:.0f} %, base solve "
              f"{100 * tm['interface'] / w:.0f} %, factorise+condense {100 * (tm['factorise'] + tm['condense']) / w:.0f} %"
              f"   one back-substitution {1e3 * tb:.3f} ms")
    if len(nd) >= 2:
        a = np.polyfit(np.log(nd), np.log(cost), 1)[0]
        print(f"   cost per cycle ∝ DOF^{a:.2f}" + (
            f"   (local exponents {[round(float(x), 2) for x in np.diff(np.log(cost)) / np.diff(np.log(nd))]})"
            if len(nd) > 2 else ""))
        return a
    return None


def bench_c(sets, s):
    tb = backsub_seconds(load_config(MODEL, QUIET + sets))
    tm = s["timing_s"]
    per = tm["step_total"] / s["n_steps"]
    withobs = (tm["step_total"] + tm["observables"]) / s["n_steps"]
    print("c. per-step cost of the reference run in back-substitutions")
    print(f"   one back-substitution {1e3 * tb:.3f} ms   step (incl. rejected) {1e3 * per:.3f} ms = {per / tb:.2f}x"
          f"   with observables {withobs / tb:.2f}x   (floor 2x)")
    return per / tb


MEM_CHILD = r"""
import json, resource, sys, time
from frictionfem import load_config, simulate
cfg = load_config(sys.argv[1], sys.argv[2:])
t0 = time.perf_counter()
r = simulate(cfg)
print(json.dumps({"rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "wall": time.perf_counter() - t0,
                  "ndof": r.summary["ndof"], "steps": r.summary["n_steps"], "mu_M": r.summary["mu_M"],
                  "stop": r.summary["stop_reason"]}))
"""


def bench_d(quick):
    sets = ["geometry.L=8", "mesh.element_size=0.2"] if quick else ["geometry.L=16"]
    sets = sets + ["loading.n_slip_events=1"]
    print("d. peak memory, " + ("L/H = 8, H/5" if quick else "L/H = 16, H/40") + ", to the first bulk slip")
    out = subprocess.run([sys.executable, "-c", MEM_CHILD, str(MODEL)] + QUIET + sets, capture_output=True,
                         text=True, cwd=ROOT)
    if out.returncode != 0:
        print("   FAILED:", out.stderr[-2000:])
        return None
    d = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"   peak RSS {d['rss_mb']:.0f} MB   ndof {d['ndof']}   steps {d['steps']}   wall {d['wall']:.1f} s   "
          f"mu_M {['%.4f' % m for m in d['mu_M']]}   stop {d['stop']}")
    return d["rss_mb"]


def bench_g(quick, L=4.0):
    """Uniform against graded mesh, both with resolve_fronts, to the first bulk slip."""
    sys.path.insert(0, str(ROOT / "studies"))
    from graded_mesh import GRADED          # the one home of the measured grading
    es = 0.1 if quick else 0.025
    base = SURVEY + [f"geometry.L={L!r}", f"mesh.element_size={es}", "loading.n_slip_events=1",
                     "solver.resolve_fronts=true"]
    print(f"g. graded mesh against uniform, L/H = {L:g}, H/{round(1 / es)}, resolve_fronts, first bulk slip")
    res = {}
    for name, extra in (("uniform", []), ("graded", GRADED)):
        w, r = timed(base + extra)
        s = r.summary
        res[name] = {"wall": w, "mu_M_first": s["mu_M_first"], "steps": s["n_steps"], "ndof": s["ndof"]}
        print(f"   {name:8s} ndof {s['ndof']:6d}  steps {s['n_steps']:7d}  wall {w:7.1f} s  mu_M_first "
              f"{s['mu_M_first']:.5f}", flush=True)
    u, g = res["uniform"], res["graded"]
    print(f"   graded/uniform: mu_M_first {(g['mu_M_first'] / u['mu_M_first'] - 1) * 100:+.2f} %, "
          f"DOFs {g['ndof'] / u['ndof']:.3f}, speed-up {u['wall'] / g['wall']:.2f}x")
    return res


def bench_f(quick, extra=()):
    """Fused one-call step against its parts called separately, alternated, best of two each."""
    from frictionfem.block.steppers import ImplicitStepper
    es = 0.1 if quick else 0.05
    sets = SURVEY + [f"mesh.element_size={es}", "loading.n_slip_events=1", "solver.resolve_fronts=true", *extra]
    print(f"f. fused compiled step against its parts, L/H = 4, H/{round(1 / es)}, resolve_fronts, first bulk slip")
    best = {}
    mu = {}
    try:
        for fused in (False, True, False, True):
            ImplicitStepper.fused = fused
            w, r = timed(sets)
            s = r.summary
            name = "fused" if fused else "parts"
            best[name] = min(best.get(name, math.inf), w)
            mu.setdefault(name, set()).add(s["mu_M_first"])
            print(f"   {name:6s} wall {w:7.1f} s  steps {s['n_steps']:7d}  mu_M_first {s['mu_M_first']:.6f}  "
                  f"step {1e3 * s['timing_s']['step_total'] / s['n_steps']:.3f} ms  observables "
                  f"{1e3 * s['timing_s']['observables'] / s['n_steps']:.3f} ms", flush=True)
    finally:
        ImplicitStepper.fused = True
    ratio = best["parts"] / best["fused"]
    print(f"   speed-up of the fused step (best of two each): {ratio:.2f}x; mu_M_first parts {sorted(mu['parts'])}, "
          f"fused {sorted(mu['fused'])}")
    return {"ratio": ratio, "best_s": best, "mu_M_first": {k: sorted(v) for k, v in mu.items()}}


def bench_acc(quick):
    """solver.accuracy converged (the default) against survey, alternated, best of two each."""
    sets = ["mesh.element_size=0.05", "loading.n_slip_events=1"] if quick else []
    print("acc. reference model, accuracy converged against survey" + (" (quick: H/20, first bulk slip)" if quick
                                                                      else " (H/40, 3 cycles)"))
    best, out = {}, {}
    for acc in ("survey", "converged", "survey", "converged"):
        w, r = timed(sets + [f"solver.accuracy={acc}"])
        s = r.summary
        best[acc] = min(best.get(acc, math.inf), w)
        out[acc] = {"mu_M": s["mu_M"], "steps": s["n_steps"], "ndof": s["ndof"]}
        print(f"   {acc:9s} wall {w:7.1f} s  steps {s['n_steps']:7d}  ndof {s['ndof']:6d}  mu_M "
              f"{['%.4f' % m for m in s['mu_M']]}", flush=True)
    ratio = best["converged"] / best["survey"]
    print(f"   converged/survey wall (best of two each): {ratio:.2f}x ({best['converged']:.1f} s against "
          f"{best['survey']:.1f} s)")
    return {"ratio": ratio, "best_s": best, **out}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small cases only (CI)")
    ap.add_argument("--only", default="ref,a,b,c,d", help="comma-separated subset of ref,acc,a,b,c,d,f,g,p")
    ap.add_argument("--L", type=float, default=4.0, help="g: block length L/H (default 4)")
    args = ap.parse_args(argv)
    which = set(args.only.split(","))
    bad = which - {"ref", "acc", "a", "b", "c", "d", "f", "g", "p"}
    if bad:
        ap.error(f"--only: unknown part(s) {sorted(bad)}; allowed: ref, acc, a, b, c, d, f, g, p")
    out = {}
    if "ref" in which or "c" in which:
        sets, w, s = bench_ref(args.quick)
        out["ref_wall"] = w
        if "c" in which:
            out["c_step_over_backsub"] = bench_c(sets, s)
    if "acc" in which:
        out["acc"] = bench_acc(args.quick)
    if "a" in which:
        out["a_ratio"] = bench_a(args.quick)
    if "b" in which:
        out["b_exponent"] = bench_b(args.quick)
    if "d" in which:
        out["d_rss_mb"] = bench_d(args.quick)
    if "f" in which:
        out["f"] = bench_f(args.quick)
    if "g" in which:
        out["g"] = bench_g(args.quick, args.L)
    if "p" in which:
        out["p_ratio"] = bench_p(args.quick)
    return out


if __name__ == "__main__":
    main()
