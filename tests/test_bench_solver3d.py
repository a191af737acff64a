"""studies/bench_solver3d.py --quick: every installed solver solves the 3D step matrix to round-off, the matrix
is the one the 3D stepper factorises, and results.csv has the promised columns."""

from __future__ import annotations

import csv
import importlib.util
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "studies" / "bench_solver3d.py"


def _study():
    spec = importlib.util.spec_from_file_location("bench_solver3d", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bench_solver3d_quick(tmp_path):
    study = _study()
    res = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--out", str(tmp_path)], capture_output=True,
                         text=True, timeout=300, cwd=ROOT)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    with open(tmp_path / "results.csv", newline="") as f:
        reader = csv.DictReader(f)
        assert reader.fieldnames == study.COLUMNS
        rows = list(reader)
    cases = ["b4_h5", "s12_h5"]
    assert [(r["case"], r["solver"]) for r in rows] == [(c, s) for c in cases for s in study.SOLVERS]
    for r in rows:
        where = f"{r['case']} {r['solver']}"
        assert r["dt"] == "0.015" and int(r["n"]) < int(r["ndof"]) and int(r["n_base_dofs"]) > 0, where
        # the benchmarked matrix is the stepper's: ImplicitStepper3D.level's own factor solves it
        assert float(r["partition_residual"]) <= 1e-10, where
        installed = study.available(r["solver"])
        assert r["status"] == ("ok" if installed else "not installed"), (where, r["status"])
        if r["status"] == "ok":
            assert float(r["res1"]) <= 1e-10 and float(r["res100"]) <= 1e-10, where
            for key in ("t_factor", "cpu_factor", "t_solve1", "t_solve100", "cpu_solve100", "rss_peak_mib"):
                assert math.isfinite(float(r[key])) and float(r[key]) >= 0.0, (where, key)
        else:
            assert math.isnan(float(r["res1"])), where
            assert f"not installed ({study.SOLVERS[r['solver']][1]})" in res.stdout, where
    # SuperLU ships with scipy: the package's own factor is always measured
    assert {r["solver"] for r in rows if r["status"] == "ok"} >= {"splu_package", "splu_colamd"}
