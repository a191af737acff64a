"""Speed of the 1D sheet: the compiled time loop (frictionfem.oned.kernel) against the original
Python loop, in the same process.

    python studies/bench_oned.py --quick     # ~1-2 min: one ratio, the study's extreme loads
    python studies/bench_oned.py             # the reference runs (P = 0.008, 0.064, 3 cycles, 201 nodes)
                                             # on both paths; every load (P L^2) of studies/law_oned.py
                                             # at L = 8 and the largest at every L, compiled, 400 nodes,
                                             # at the study's solver.dt_max (law_oned.dt_max_rule)

Prints, per case, the wall time of each path, the ratio python/numba (same process, compiled code
warmed up first: the compile time is printed on its own) and whether μ_M of every cycle agrees;
for the compiled study runs also the process CPU time (on this shared machine the wall time of a
run grows with the other jobs' load, printed at the start and the end, the CPU time much less).
Targets: a 3-cycle, 400-node run in <= 2 s at every load of the study, and >= 20x
faster than the Python loop.  The verdict is over the runs that complete their 3 cycles; the
points that slide steadily after their first bulk slip (P_ext L^2 = 0.03 at L = 8) run to U_max
instead and are listed on their own.  Speed is measured here, never asserted in a test.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "studies"))

from frictionfem.oned.config import load_config  # noqa: E402
from frictionfem.oned.model import simulate  # noqa: E402

MODEL = ROOT / "models" / "oned_otsuki2013.toml"


def _cfg(sets):
    return load_config(MODEL, ["output.plots=false", "output.interface_every=100000"] + list(sets))


def _time(cfg, engine):
    t0, c0 = time.perf_counter(), time.process_time()
    r = simulate(cfg, engine=engine)
    return time.perf_counter() - t0, time.process_time() - c0, r.summary


def _load():
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def compare(label, sets):
    cfg = _cfg(sets)
    tn, _, sn = _time(cfg, "numba")
    tp, _, sp = _time(cfg, "python")
    same = len(sn["mu_M"]) == len(sp["mu_M"]) and np.max(np.abs(np.subtract(sn["mu_M"], sp["mu_M"]))) <= 1e-10
    print(f"{label:62s} steps {sn['n_steps']:7d}  python {tp:8.2f} s  numba {tn:6.3f} s  ratio {tp / tn:7.1f}x  "
          f"mu_M equal to 1e-10: {same}", flush=True)
    return tp / tn, tn


def compiled_only(label, sets, n_cycles):
    cfg = _cfg(sets)
    tn, cn, sn = _time(cfg, "numba")
    full = len(sn["mu_M"]) >= n_cycles
    print(f"{label:62s} steps {sn['n_steps']:7d}  numba {tn:6.3f} s (cpu {cn:6.3f} s)  cycles {len(sn['mu_M'])}  "
          f"({('<= 2 s' if tn <= 2.0 else '> 2 s') if full else 'slides to ' + sn['stop_reason']})", flush=True)
    return tn, cn, full


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    from law_oned import LENGTHS, PL2, N_NODES, PROFILES, dt_max_rule, load_sets

    t0 = time.perf_counter()
    for law in ("hyperbolic",):
        simulate(_cfg(["geometry.L=1", "oned.n_nodes=21", "loading.n_slip_events=1", f"friction.law={law}"]))
    print(f"compile (once per process and law): {time.perf_counter() - t0:.1f} s; {_load()}")
    ratios, runs = [], []
    if a.quick:
        ratios.append(compare("P=0.008, L=4, 201 nodes, 1 cycle", ["loading.P_ext=0.008", "loading.n_slip_events=1"]))
        cases = [(prof, L, pl2) for prof in PROFILES for L in (LENGTHS[0], LENGTHS[-1]) for pl2 in (PL2[0], PL2[-1])]
    else:
        for P in (0.008, 0.064):
            ratios.append(compare(f"reference run: P={P}, L=4, 201 nodes, 3 cycles", [f"loading.P_ext={P}"]))
        ratios.append(compare("P=0.064, L=4, 400 nodes, 3 cycles", ["loading.P_ext=0.064", f"oned.n_nodes={N_NODES}"]))
        # every load of the study (P L^2 sets the run length; the per-step cost is the node count's),
        # at L = 8, and the largest load at every L
        cases = [(prof, 8.0, pl2) for prof in PROFILES for pl2 in PL2]
        cases += [(prof, L, PL2[-1]) for prof in PROFILES for L in LENGTHS if L != 8.0]
    for prof, L, pl2 in cases:
        dt = dt_max_rule(pl2)   # the study's solver.dt_max at this load
        runs.append(compiled_only(f"study load: {prof}, L={L:g}, P L^2={pl2:.3g}, dt_max {dt:.3g}, 3 cycles",
                                  load_sets(prof, L, pl2, n_slip=3, dt_max=dt) + [f"oned.n_nodes={N_NODES}"], 3))
    r = np.array([x[0] for x in ratios])
    print(f"ratio python/numba: min {r.min():.1f}x, max {r.max():.1f}x (target >= 20x)")
    full = [(tn, cn) for tn, cn, ok in runs if ok]
    wall, cpu = max(t for t, _ in full), max(c for _, c in full)
    n_over = sum(t > 2.0 for t, _ in full)
    print(f"slowest 3-cycle {N_NODES}-node study run: {wall:.2f} s wall, {cpu:.2f} s cpu (target <= 2 s); "
          f"{n_over} of {len(full)} over 2 s wall, {sum(c > 2.0 for _, c in full)} over 2 s cpu; {_load()}")
    print("verdict: " + ("<= 2 s at every load that completes its cycles" if n_over == 0 else
                         f"target missed at {n_over} of {len(full)} runs (wall time)"))
    slides = [(tn, cn) for tn, cn, ok in runs if not ok]
    if slides:
        print(f"{len(slides)} steady-sliding point(s) (no 3 cycles, run to U_max): "
              + ", ".join(f"{t:.1f} s (cpu {c:.1f} s)" for t, c in slides))


if __name__ == "__main__":
    main()
