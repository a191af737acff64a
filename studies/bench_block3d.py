"""Benchmarks of the 3D block (``frictionfem.block3d``), each case in a fresh process.

Run:  python studies/bench_block3d.py [--quick] [--only first,scale] [--out DIR] [--shape L,W] [--steps N]

first  the reference parameters (``models/iwashita2023_3d.toml``) at L/H = 4, W/H = 1, H/10 with the
       default accuracy, to the first bulk slip: the wall time to it (``t_first_bulk_s``; target
       ≤ 5 min on 2 cores), μ_M_first, DOFs, steps, and where the time goes (``timing_s``: assembly,
       factorisations, the base condensation, the steps' solves and base solves, observables).
scale  the cost of a step against the number of DOFs: a block of ``--shape`` (default L = W = H) at
       H/5, H/10 and H/20, fixed Δt = 0.015 through the preload: the set-up of the step (factor and
       base condensation, done once per step size) and the mean time of the ``--steps`` steps after
       the first; the fitted exponent of the step time against DOFs; the peak resident memory of
       each size (each runs in its own process).

``--quick`` (CI size): first at L/H = 2, W/H = 1, H/5; scale at H/5 and H/10 with 20 steps.
Writes ``bench_block3d.json`` and ``bench_block3d.md`` into ``--out`` (default runs/bench_block3d).
Timings depend on the machine and its load; the step counts and μ_M do not (up to round-off).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODEL = ROOT / "models" / "iwashita2023_3d.toml"
QUIET = ["output.vtk=false", "output.plots=false"]


def first_case(L: float, W: float, es: float) -> dict:
    """The default run to its first bulk slip (in this process)."""
    from frictionfem.block3d.config import load_config
    from frictionfem.block3d.run import simulate
    cfg = load_config(MODEL, QUIET + [f"geometry.L={L!r}", f"geometry.W={W!r}", f"mesh.element_size={es!r}",
                                      "loading.n_slip_events=1"])
    t0 = time.perf_counter()
    s = simulate(cfg).summary
    wall = time.perf_counter() - t0
    return {"L": L, "W": W, "element_size": es, "wall_s": wall, "t_first_bulk_s": s["t_first_bulk_s"],
            "mu_M_first": s["mu_M_first"], "n_slip_events": s["n_slip_events"], "ndof": s["ndof"],
            "n_steps": s["n_steps"], "n_factorisations": s["n_factorisations"], "timing_s": s["timing_s"],
            "accuracy": s["accuracy"], "maxrss_MiB": _maxrss_mib()}


def scale_case(L: float, W: float, es: float, steps: int) -> dict:
    """Set-up and per-step time at a fixed step through the preload (in this process)."""
    from frictionfem.block3d.config import load_config
    from frictionfem.block3d.operators import build_operators
    from frictionfem.block3d.steppers import ImplicitStepper3D, Loading
    cfg = load_config(MODEL, QUIET + [f"geometry.L={L!r}", f"geometry.W={W!r}", f"mesh.element_size={es!r}",
                                      "solver.adaptive=false", "solver.dt_max=0.015", "solver.dt_min=0.0075",
                                      "solver.accuracy=survey"])
    t0 = time.perf_counter()
    ops = build_operators(cfg)
    t_asm = time.perf_counter() - t0
    st = ImplicitStepper3D(ops, cfg, Loading.from_config(cfg))
    it = st.run()
    t1 = time.perf_counter()
    next(it)                                  # the first step factorises and condenses
    t_first = time.perf_counter() - t1
    t2 = time.perf_counter()
    for _ in range(steps):
        next(it)
    per_step = (time.perf_counter() - t2) / steps
    return {"L": L, "W": W, "element_size": es, "ndof": int(ops.K.shape[0]), "n_base_dofs": int(ops.base_x.size
            + ops.base_z.size), "assembly_s": t_asm, "first_step_s": t_first, "factorise_s": st.timing["factorise"],
            "condense_s": st.timing["condense"], "step_s": per_step, "steps": steps, "maxrss_MiB": _maxrss_mib()}


def _maxrss_mib() -> float:
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _in_fresh_process(func: str, *args) -> dict:
    code = (f"import sys, json; sys.path.insert(0, {str(ROOT / 'studies')!r}); import bench_block3d as b; "
            f"print('RESULT', json.dumps(b.{func}(*{args!r})))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    if r.returncode != 0:
        raise RuntimeError(f"{func}{args} failed:\n{r.stderr[-2000:]}")
    line = [x for x in r.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def fit_exponent(ndof, t) -> float:
    import numpy as np
    return float(np.polyfit(np.log(ndof), np.log(t), 1)[0])


def report(out: dict) -> str:
    lines = ["# 3D block benchmarks", ""]
    if "first" in out:
        f = out["first"]
        tm = f["timing_s"]
        parts = ", ".join(f"{k} {tm[k]:.1f} s" for k in ("assembly", "factorise", "condense", "solve", "interface",
                                                          "observables", "output") if k in tm)
        lines += [f"first bulk slip, L/H = {f['L']:g}, W/H = {f['W']:g}, element {f['element_size']:g} "
                  f"(accuracy {f['accuracy']['setting']}): {f['t_first_bulk_s']:.1f} s to the first bulk slip "
                  f"({f['wall_s']:.1f} s in all), mu_M_first {f['mu_M_first']:.4f}, {f['ndof']} DOFs, "
                  f"{f['n_steps']} steps, {f['n_factorisations']} factorisations, peak RSS {f['maxrss_MiB']:.0f} MiB",
                  f"where the time goes: {parts}", ""]
    if "scale" in out:
        lines += ["| element | DOFs | base DOFs | assembly s | factor s | condensation s | step ms | peak RSS MiB |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in out["scale"]:
            lines.append(f"| {r['element_size']:g} | {r['ndof']} | {r['n_base_dofs']} | {r['assembly_s']:.2f} | "
                         f"{r['factorise_s']:.2f} | {r['condense_s']:.2f} | {1e3 * r['step_s']:.2f} | "
                         f"{r['maxrss_MiB']:.0f} |")
        if "step_exponent" in out:
            lines += ["", f"step time ∝ DOFs^{out['step_exponent']:.2f}; set-up (factor + condensation) ∝ "
                          f"DOFs^{out['setup_exponent']:.2f}"]
    return "\n".join(lines) + "\n"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", default="first,scale", help="comma-separated subset of first,scale")
    ap.add_argument("--quick", action="store_true", help="CI size (seconds)")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_block3d", help="output folder")
    ap.add_argument("--shape", default="1,1", help="L,W of the scale cases in units of H (default 1,1)")
    ap.add_argument("--steps", type=int, default=None, help="timed steps per scale case (default 40; quick 20)")
    a = ap.parse_args(argv)
    which = {w.strip() for w in a.only.split(",") if w.strip()}
    bad = which - {"first", "scale"}
    if bad or not which:
        ap.error(f"--only: unknown part(s) {sorted(bad) or 'none given'}; allowed: first, scale")
    try:
        L, W = (float(v) for v in a.shape.split(","))
    except ValueError:
        ap.error(f"--shape must be L,W (two numbers), got {a.shape!r}")
    if not (L > 0 and W > 0):
        ap.error(f"--shape: L and W must be > 0, got {a.shape!r}")
    steps = a.steps if a.steps is not None else (20 if a.quick else 40)
    if steps < 1:
        ap.error(f"--steps must be >= 1, got {steps}")
    from frictionfem.io.rundir import write_text_atomic
    out = {}
    if "first" in which:
        args = (2.0, 1.0, 0.2) if a.quick else (4.0, 1.0, 0.1)
        print(f"first: L/H = {args[0]:g}, W/H = {args[1]:g}, element {args[2]:g}, to the first bulk slip ...",
              flush=True)
        out["first"] = _in_fresh_process("first_case", *args)
        print(report({"first": out["first"]}), flush=True)
    if "scale" in which:
        sizes = (0.2, 0.1) if a.quick else (0.2, 0.1, 0.05)
        rows = []
        for es in sizes:
            print(f"scale: element {es:g} ...", flush=True)
            rows.append(_in_fresh_process("scale_case", L, W, es, steps))
            r = rows[-1]
            print(f"   {r['ndof']} DOFs: step {1e3 * r['step_s']:.2f} ms, set-up {r['first_step_s']:.1f} s, "
                  f"peak RSS {r['maxrss_MiB']:.0f} MiB", flush=True)
        out["scale"] = rows
        if len(rows) >= 2:
            nd = [r["ndof"] for r in rows]
            out["step_exponent"] = fit_exponent(nd, [r["step_s"] for r in rows])
            out["setup_exponent"] = fit_exponent(nd, [r["factorise_s"] + r["condense_s"] for r in rows])
    md = report(out)
    a.out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(a.out / "bench_block3d.md", md)
    write_text_atomic(a.out / "bench_block3d.json", json.dumps(out, indent=1, default=float))
    print(md)
    print(f"wrote {a.out / 'bench_block3d.md'}, bench_block3d.json")
    return out


if __name__ == "__main__":
    main()
