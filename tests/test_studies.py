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
                                    pytest.param("granular_shear.py", marks=pytest.mark.slow)])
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
    _run("exponent_sensitivity.py", tmp_path, "--members", "2")
    rep = json.loads((tmp_path / "block" / "sensitivity.json").read_text())
    base, vc = rep["cases"]
    # two perturbed members, fitted as the test fits: a first-cycle fit moves by far less than the band
    mem = rep["members"]
    assert mem["status"] == "ok" and mem["n"] == 2 and mem["all_pass"]
    assert all(abs(m["a"] - base["a"]) < 0.01 for m in mem["members"])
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
    (["--members", "-1"], "--members -1"),
])
def test_exponent_sensitivity_refuses_bad_arguments(tmp_path, args, needle):
    res = subprocess.run([sys.executable, str(ROOT / "studies" / "exponent_sensitivity.py"), "--out", str(tmp_path),
                          "--entry", "block", *args], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 2 and needle in res.stderr, res.stderr[-1000:]
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_step_cap_quick_caps_the_step_and_resumes(tmp_path):
    """studies/step_cap.py --quick: rf, a cap of 0.03 and the default at L/H = 2, H/10; every step of the capped
    run is within its cap, every μ_M lies in [μ_K, μ_S], the table and figure are written, and a second call
    reuses every finished run (same numbers); a run folder of another configuration is then refused."""
    import json

    import numpy as np
    _run("step_cap.py", tmp_path)
    rep = json.loads((tmp_path / "step_cap.json").read_text())
    rows = {r["setting"]: r for r in rep["rows"]}
    assert list(rows) == ["half", "rf", "cap_0.03", "default"]
    for r in rows.values():
        assert r["stop_reason"] == "n_slip_events" and all(0.1 <= m <= 0.38 for m in r["mu_M"])
    dt = np.genfromtxt(tmp_path / "h10_L2_P0.006" / "cap_0.03" / "history.csv", delimiter=",", names=True)["dt"]
    assert dt.max() <= 0.03 * (1 + 1e-12)
    assert (tmp_path / "step_cap.png").stat().st_size > 1000 and "| cap_0.03 |" in (tmp_path / "step_cap.md").read_text()
    _run("step_cap.py", tmp_path)
    again = json.loads((tmp_path / "step_cap.json").read_text())["rows"]
    assert all(r["reused"] for r in again) and [r["mu_M"] for r in again] == [r["mu_M"] for r in rep["rows"]]
    cfg = tmp_path / "h10_L2_P0.006" / "default" / "config.toml"
    cfg.write_text(cfg.read_text().replace("P_ext = 0.006", "P_ext = 0.007"))
    res = subprocess.run([sys.executable, str(ROOT / "studies" / "step_cap.py"), "--quick", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 2 and "another configuration" in res.stderr


@pytest.mark.parametrize("args, needle", [
    (["--cases", "nope"], "--cases: unknown"),
    (["--caps", "0"], "every cap must be a number > 0"),
    (["--caps", "x"], "not a comma-separated list"),
    (["--jobs", "0"], "--jobs must be >= 1"),
])
def test_step_cap_refuses_bad_arguments(tmp_path, args, needle):
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, str(ROOT / "studies" / "step_cap.py"), "--out", str(out), *args],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 2 and needle in res.stderr, res.stderr[-1000:]
    assert not out.exists()
