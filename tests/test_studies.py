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
