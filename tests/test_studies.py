"""The studies' --quick modes run end to end (CI runs them) and write what they promise."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(script, out, *extra):
    res = subprocess.run([sys.executable, str(ROOT / "studies" / script), "--quick", "--out", str(out), *extra],
                         capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    return res


def test_oned_vs_fem_quick(tmp_path):
    _run("oned_vs_fem.py", tmp_path)
    rows = list(csv.DictReader(open(tmp_path / "mu_M_vs_FN.csv")))
    assert len(rows) >= 2
    for r in rows:
        for key in ("mu_M_1d_none", "mu_M_2d_first"):
            assert 0.1 - 1e-9 <= float(r[key]) <= 0.38 + 1e-9
    assert (tmp_path / "mu_M_vs_FN.png").stat().st_size > 1000


@pytest.mark.parametrize("script", ["load_sweep.py", "size_sweep.py", "collapse.py", "katano_two_lines.py",
                                    "gw_vs_bem.py", "scales.py", "force_schemes.py",
                                    "granular_shear.py"])
def test_study_quick_mode_writes_figures_and_a_table(tmp_path, script):
    _run(script, tmp_path)
    written = [p for p in tmp_path.rglob("*") if p.is_file()]
    pngs = [p for p in written if p.suffix == ".png" and p.stat().st_size > 1000]
    tables = [p for p in written if p.suffix in (".csv", ".json") and p.stat().st_size > 0]
    assert pngs, f"{script} wrote no figure"
    assert tables, f"{script} wrote no table"


def test_graded_mesh_quick(tmp_path):
    """studies/graded_mesh.py --quick: both cases run, in the physical range, with fewer DOFs graded."""
    import json
    _run("graded_mesh.py", tmp_path / "rows.json")
    rows = json.loads((tmp_path / "rows.json").read_text())
    assert [r["case"] for r in rows] == ["uniform_rf", "graded_rf"]
    for r in rows:
        assert 0.1 - 1e-9 <= r["mu_M_first"] <= 0.38 + 1e-9
    assert rows[1]["ndof"] < rows[0]["ndof"]


@pytest.mark.slow
def test_exponent_sensitivity_quick_shows_the_regression_can_fail(tmp_path):
    """studies/exponent_sensitivity.py --quick: the coarse block entry reproduces its reviewed exponent
    as it is, and with friction.v_c doubled the regression test's band no longer holds."""
    import json
    _run("exponent_sensitivity.py", tmp_path)
    rep = json.loads((tmp_path / "block" / "sensitivity.json").read_text())
    base, vc = rep["cases"]
    assert base["case"] == "baseline" and base["status"] == "ok" and base["test_passes"]
    assert abs(base["a"] - rep["expected"]["a"]) < 1e-3      # deterministic runs: the reviewed value
    assert vc["case"] == "friction.v_c x 2" and vc["status"] == "ok" and not vc["test_passes"]
    assert (tmp_path / "block" / "sensitivity.png").stat().st_size > 1000


@pytest.mark.parametrize("args, needle", [
    (["--entry", "nope"], "not in tests/exponent_expectations.toml"),
    (["--scale", "friction.v_c"], "expected KEY=FACTOR"),
    (["--scale", "friction.v_c=-1"], "must be finite and > 0"),
    (["--scale", "friction.nope=2"], "no key 'friction.nope'"),
    (["--jobs", "0"], "--jobs 0"),
])
def test_exponent_sensitivity_refuses_bad_arguments(tmp_path, args, needle):
    res = subprocess.run([sys.executable, str(ROOT / "studies" / "exponent_sensitivity.py"), "--out", str(tmp_path),
                          "--entry", "block", *args], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 2 and needle in res.stderr, res.stderr[-1000:]
    assert not any(tmp_path.iterdir())
