"""Where the time of a block run goes.

Runs the reference model (``models/otsuki2013_2d.toml``: L/H = 4, H/40, 3 bulk slips) with
the usual output (VTK snapshots, history, plots) into a temporary folder and prints

* the wall-time split: assembly of the operators, factorisation and base condensation (once
  per step size of the ladder), back-substitutions, the stick/slip/contact solve on the base,
  the remaining vector work of the steps (with the default fused step these three are one row,
  "fused compiled steps"; ``--parts`` splits them, running the step as separate calls), the cost of rejected steps, observables and output;
* the number of accepted steps per phase (preload, stuck, creeping precursor, fast front,
  bulk sliding) and the rejected steps by cause;
* how many steps start with the whole base stuck, and the median number of base nodes not stuck;
* the cost of one back-substitution of the factorised matrix, measured here, and the
  per-step cost in units of it (the floor of an implicit step is two: trial velocities and
  the final field).

Usage::

    python studies/profile_block.py                      # the reference model
    python studies/profile_block.py --set mesh.element_size=0.05     # any override
    python studies/profile_block.py --quick              # L/H = 2, H/10, 1 slip (CI)
    python studies/profile_block.py --parts              # the step as separate calls, split by part
    python studies/profile_block.py --solves-only --set geometry.L=16   # the parts of one step, no run
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


from bench_block import backsub_seconds  # studies/ is on sys.path when this script runs

from frictionfem.block.run import simulate
from frictionfem.block.config import load_config

ROOT = Path(__file__).resolve().parents[1]


def profile(cfg) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = simulate(cfg, out=Path(tmp) / "run")
        wall = time.perf_counter() - t0
    sm = res.summary
    tm = dict(sm["timing_s"])
    # the steps that start with the whole base stuck (every base node stuck after the step before)
    import numpy as np
    n_stuck = np.asarray(res.history["n_stuck"])
    all_stuck = int(np.count_nonzero(n_stuck[:-1] == sm["n_base_nodes"])) if n_stuck.size > 1 else 0
    return {"wall": wall, "sim_wall": sm["wall_time_s"], "timing": tm, "phases": sm["steps_by_phase"],
            "rejected": sm.get("rejected_steps", {}), "n_steps": sm["n_steps"], "mu_M": sm["mu_M"],
            "ndof": sm["ndof"], "steps_from_all_stuck": all_stuck, "recorded_steps": int(n_stuck.size),
            "median_not_stuck": float(np.median(sm["n_base_nodes"] - n_stuck)) if n_stuck.size else float("nan"),
            "n_base_nodes": sm["n_base_nodes"]}


def report(p: dict, t_bs: float) -> str:
    tm = p["timing"]
    steps = p["n_steps"]
    # step_total includes the factorisation and condensation of each new ladder level (they
    # happen inside the first step at that size): take them out, they have their own rows
    fused = tm.get("fused", 0.0)
    vector = tm["step_total"] - tm["solve"] - tm["interface"] - fused - tm["factorise"] - tm["condense"]
    rows = [
        ("assembly (operators)", tm["assembly"]),
        ("factorisation", tm["factorise"]),
        ("base condensation (A⁻¹E, S)", tm["condense"]),
        ("back-substitutions", tm["solve"]),
        ("stick/slip/contact solve", tm["interface"]),
        ("fused compiled steps (all three)", fused),
        ("other vector work in steps", vector),
        ("observables", tm["observables"]),
        ("output (VTK snapshots)", tm["output"]),
    ]
    known = sum(v for _, v in rows)
    rows.append(("rest (loop, plots, files)", p["wall"] - known))
    lines = [f"ndof = {p['ndof']}, accepted steps = {steps}, mu_M = {[round(m, 4) for m in p['mu_M']]}",
             f"wall time {p['wall']:.2f} s (simulation {p['sim_wall']:.2f} s)", "",
             f"{'part':34s} {'s':>8s} {'share':>7s}"]
    for name, v in rows:
        lines.append(f"{name:34s} {v:8.2f} {100 * v / p['wall']:6.1f}%")
    lines.append(f"{'  of which rejected steps':34s} {tm['rejected']:8.2f} {100 * tm['rejected'] / p['wall']:6.1f}%")
    lines += ["", "accepted steps by phase: " + ", ".join(f"{k} {v}" for k, v in p["phases"].items()),
              "rejected steps by cause: " + ", ".join(f"{k} {v}" for k, v in p["rejected"].items()),
              f"steps that start with the whole base stuck: {p['steps_from_all_stuck']} of {p['recorded_steps']} "
              f"recorded; base nodes not stuck, median over the steps: {p['median_not_stuck']:g} of "
              f"{p['n_base_nodes']}", "",
              f"one back-substitution: {1e3 * t_bs:.3f} ms",
              f"per accepted step: {1e3 * tm['step_total'] / steps:.3f} ms = "
              f"{tm['step_total'] / steps / t_bs:.2f} back-substitutions "
              f"(floor 2; with observables and output "
              f"{(tm['step_total'] + tm['observables'] + tm['output']) / steps / t_bs:.2f}; without the "
              f"factorisations and condensations of new step sizes "
              f"{(tm['step_total'] - tm['factorise'] - tm['condense']) / steps / t_bs:.2f})"]
    return "\n".join(lines)


def solves_only(cfg) -> dict:
    """Time the parts of a step at the top of the ladder without running: the factorisation with the
    base condensation (``ImplicitStepper.level(0)``), one back-substitution (best of 5 × 30, as
    :func:`bench_block.backsub_seconds`) and one product with the dense base stiffness S."""
    import numpy as np
    from frictionfem.block.accuracy import resolve
    from frictionfem.block.operators import build_operators
    from frictionfem.block.steppers import ImplicitStepper, Loading
    cfg = resolve(cfg)
    ops = build_operators(cfg)
    st = ImplicitStepper(ops, cfg, Loading.from_config(cfg))
    t0 = time.perf_counter()
    lev = st.level(0)
    t_level = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    b = rng.normal(size=st.F.size)
    S = np.ascontiguousarray(lev["S"])
    x = rng.normal(size=S.shape[0])

    def best(f, repeat=30):
        f()
        out = float("inf")
        for _ in range(5):
            t1 = time.perf_counter()
            for _ in range(repeat):
                f()
            out = min(out, (time.perf_counter() - t1) / repeat)
        return out
    lu = lev["lu"]
    p = {"ndof": ops.ndof, "n_free": int(st.F.size), "band": int(getattr(lu, "bandwidth", -1)),
         "factor_MB": float(getattr(lu, "cb", np.zeros(0)).nbytes / 2 ** 20), "base_dofs": int(S.shape[0]),
         "level_s": t_level, "backsub_ms": 1e3 * best(lambda: lu.solve(b)), "S_product_ms": 1e3 * best(lambda: S @ x)}
    print(f"DOFs {p['ndof']} (free {p['n_free']}), half-bandwidth {p['band']}, banded factor {p['factor_MB']:.1f} MB, "
          f"base DOFs {p['base_dofs']}")
    print(f"factorisation + condensation of one step size: {p['level_s']:.2f} s; one back-substitution: "
          f"{p['backsub_ms']:.3f} ms (a step takes two); one product with S: {p['S_product_ms']:.3f} ms")
    return p


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=str(ROOT / "models" / "otsuki2013_2d.toml"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--quick", action="store_true", help="L/H = 2, H/10, one bulk slip")
    ap.add_argument("--json", type=Path, help="also write the numbers to this JSON file")
    ap.add_argument("--parts", action="store_true",
                    help="run the step as separate compiled calls (ImplicitStepper.fused = False), which "
                         "splits its time into back-substitutions, base solve and vector work")
    ap.add_argument("--solves-only", action="store_true",
                    help="no run: the parts of one step at the largest step size, timed on their own (one "
                         "back-substitution, one product with the dense base stiffness S, the condensation)")
    a = ap.parse_args(argv)
    if a.solves_only:
        return solves_only(load_config(a.model, list(a.set)))
    if a.parts:
        from frictionfem.block.steppers import ImplicitStepper
        ImplicitStepper.fused = False
    sets = list(a.set)
    if a.quick:
        sets = ["geometry.L=2", "mesh.element_size=0.1", "loading.n_slip_events=1"] + sets
    cfg = load_config(a.model, sets)
    p = profile(cfg)
    t_bs = backsub_seconds(cfg)
    print(report(p, t_bs))
    if a.json:
        p["backsub_s"] = t_bs
        a.json.write_text(json.dumps(p, indent=1))
    return p


if __name__ == "__main__":
    main()
