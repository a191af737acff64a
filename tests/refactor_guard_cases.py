"""Cases of the refactoring guard (tests/test_refactor_guard.py): small runs of every model
through its CLI command, whose summaries were recorded from the code before a refactor.

``python tests/refactor_guard_cases.py`` rewrites ``tests/data/refactor_guard.json`` from the
current code; do that only when a change of the outputs is intended and reviewed.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "refactor_guard.json"

BLOCK_SMALL = ["geometry.L=2", "mesh.element_size=0.125", "loading.n_slip_events=2", "loading.V=1e-4",
               "loading.ramp_time=5", "loading.preload_time=5", "output.vtk=false", "output.plots=false"]
CASES = {
    "block_implicit": ["run", "models/otsuki2013_2d.toml", *BLOCK_SMALL],
    "block_exponential": ["run", "models/otsuki2013_2d.toml", *BLOCK_SMALL, "friction.law=exponential"],
    "block_explicit": ["run", "models/otsuki2013_2d.toml", "geometry.L=1", "mesh.element_size=0.25",
                       "loading.n_slip_events=1", "loading.V=1e-3", "loading.ramp_time=2",
                       "loading.preload_time=2", "solver.integrator=explicit", "output.vtk=false",
                       "output.plots=false"],
    "oned": ["oned", "models/oned_otsuki2013.toml", "geometry.L=1", "loading.n_slip_events=1",
             "oned.n_nodes=41", "loading.V=1e-4", "loading.ramp_time=5", "output.plots=false"],
    "oned_exponential": ["oned", "models/oned_otsuki2013.toml", "geometry.L=2", "loading.n_slip_events=1",
                         "oned.n_nodes=41", "friction.law=exponential", "output.plots=false"],
    "gw": ["gw", "models/gw_incommensurate.toml"],
    "impact": ["impact", "models/cellulose_acetate.toml", "impact.n_v=5", "impact.n_angles=5"],
    # the sheared layer is chaotic: a one-ulp difference (numpy's AVX-512 and AVX2 reductions round
    # differently) grows about tenfold every 10 time units, to 10 % by t = 3500.  The guard runs it on a
    # horizon where that difference is still ~3e-13, far below the comparison's 1e-9 (SHEAR_HORIZON).
    "shear": ["shear", "models/granular_shear.toml", "grains.n=60", "cell.Lx=10", "run.t_pack=30",
              "run.t_shear=30", "run.t_transient=5"],
}
#: summary keys that measure the machine, not the model
VOLATILE = {"run_dir", "wall_time_s", "timing", "wall_time", "elapsed_s", "steps_per_second", "particle_steps_per_s"}


def strip(obj):
    """The summary without its machine-dependent entries (recursively)."""
    if isinstance(obj, dict):
        return {k: strip(v) for k, v in obj.items() if k not in VOLATILE and "wall" not in k and "time_s" not in k and "timing" not in k}
    if isinstance(obj, list):
        return [strip(v) for v in obj]
    return obj


def run_case(name: str, out: Path, extra: tuple[str, ...] = ()) -> dict:
    """Run case ``name`` (with the ``extra`` ``--set`` items after its own) into ``out``; its summary."""
    from typer.testing import CliRunner

    from frictionfem.cli import app
    cmd, model, *sets = CASES[name]
    sets = [*sets, *extra]
    args = [cmd, str(ROOT / model)]
    for s in sets:
        args += ["--set", s]
    res = CliRunner().invoke(app, [*args, "--out", str(out), "--quiet"])
    if res.exit_code != 0:
        raise RuntimeError(f"{name}: exit {res.exit_code}\n{res.output}")
    return strip(json.loads((out / "summary.json").read_text()))


def close(a, b, path="", rel=1e-9, abs_=1e-12):
    """Differences of a new JSON tree ``a`` from the recorded ``b``, numbers compared to round-off.
    Outputs may change only by additions: a key only in ``a`` is no difference, one only in ``b``
    is."""
    bad = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(b):
            if k not in a:
                bad.append(f"{path}.{k}: recorded, missing now")
                continue
            bad += close(a[k], b[k], f"{path}.{k}", rel, abs_)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        for i, (x, y) in enumerate(zip(a, b)):
            bad += close(x, y, f"{path}[{i}]", rel, abs_)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if isinstance(a, float) or isinstance(b, float):
            if not (math.isnan(a) and math.isnan(b)) and not abs(a - b) <= abs_ + rel * abs(b):
                bad.append(f"{path}: {a!r} != {b!r}")
        elif a != b:
            bad.append(f"{path}: {a!r} != {b!r}")
    elif a != b:
        bad.append(f"{path}: {a!r} != {b!r}")
    return bad


if __name__ == "__main__":
    import tempfile
    import time
    rec = {}
    names = sys.argv[1:] or list(CASES)
    if DATA.exists():
        rec = json.loads(DATA.read_text())
    with tempfile.TemporaryDirectory() as d:
        for name in names:
            t0 = time.perf_counter()
            rec[name] = run_case(name, Path(d) / name)
            print(f"{name}: {time.perf_counter() - t0:.1f} s", flush=True)
    DATA.write_text(json.dumps(rec, indent=1, sort_keys=True) + "\n")
