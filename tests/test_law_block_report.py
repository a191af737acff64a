"""The 2D law study's report (studies/law_block_report.py) against committed-style CSV files whose law is
known exactly: synthetic rows obeying mu_M - mu_K = C F_N^a (times L^b or H^b where said)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from frictionfem.sweep import RESULT_COLUMNS, write_results

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "studies"))

import law_block  # noqa: E402
import law_block_report as rep  # noqa: E402

MU_K, MU_S = 0.1, 0.38
LOADS = (0.0013, 0.002, 0.00307, 0.00471, 0.00723, 0.0111, 0.017, 0.0261, 0.04)


def rows_of(a=-0.3, shapes=((4.0, 1.0), (8.0, 1.0), (16.0, 1.0)), loads=LOADS, C=0.05, zexp=None, level=1.0,
            first=1.1):
    out = []
    for L, H in shapes:
        for P in loads:
            F = P * L
            d = level * C * F ** a * ({"L": L, "H": H}[zexp[0]] ** zexp[1] if zexp else 1.0)
            out.append({"geometry.L": L, "geometry.H": H, "loading.P_ext": P, "status": "ok", "L": L, "P_ext": P,
                        "F_N": F, "mu_K": MU_K, "mu_S": MU_S, "mu_M_steady": MU_K + d, "mu_M_steady_stderr": 1e-3 * d,
                        "mu_M_first": MU_K + first * d, "ell_c": 0.3 * L, "ell_c_two_line": 0.3 * L,
                        "n_slip_events": 13, "stop_reason": "n_slip_events", "hash": f"{L}-{H}-{P}", "run_dir": "",
                        "error": ""})
    return out


def write(path: Path, rows) -> Path:
    write_results(rows, path, ["geometry.L", "geometry.H", "loading.P_ext"], RESULT_COLUMNS)
    return path


def loaded(rows):
    for r in rows:
        r["H"] = r["geometry.H"]
    law_block.add_ell_c_1d(rows)
    return rows


def test_exact_exponent_per_length_and_globally_and_the_range_shift():
    rows = loaded(rows_of(a=-0.3))
    f0, fp, fm = (rep.fits_by_L(rows, "mu_M_steady", s) for s in (0, 1, -1))
    for L in ("4", "8", "16"):
        if f0.get(L) is None:
            continue
        assert f0[L]["a"] == pytest.approx(-0.3, abs=1e-9)
        # one more load below the rule's range, one fewer
        if fp.get(L):
            assert fp[L]["n"] in (f0[L]["n"], f0[L]["n"] + 1)
        if fm.get(L):
            assert fm[L]["n"] == f0[L]["n"] - 1
    assert f0["all"]["a"] == pytest.approx(-0.3, abs=1e-9)
    # the rule: fitted points have ell_c,1D < L/2, and at least one length gains a load with +1
    sel = rep._in_range(rows)
    assert sel and all(float(r["ell_c_1d"]) < r["L"] / 2 for r in sel)
    assert any(fp[k] and f0[k] and fp[k]["n"] == f0[k]["n"] + 1 for k in ("4", "8", "16"))


def test_slope_difference_is_zero_for_a_level_shift_and_finds_a_changed_exponent():
    coarse = loaded(rows_of(a=-0.3))
    fine = loaded(rows_of(a=-0.3, level=1.02))           # H/10 2 % low, same slope
    d = rep.slope_difference(fine, coarse, 8.0)
    assert d is not None and d["diff"] == pytest.approx(0.0, abs=1e-9)
    assert d["diff_ci"][0] < 0 < d["diff_ci"][1]
    # the level ratio: mu_M at H/10 against H/20, below zero where H/10 is lower
    assert all(v < 0 for v in d["level_h10_vs_h20"])
    steeper = loaded(rows_of(a=-0.36))
    d2 = rep.slope_difference(steeper, coarse, 8.0)
    assert d2["diff"] == pytest.approx(-0.06, abs=1e-9) and d2["diff_ci"][1] < 0


@pytest.mark.parametrize("zexp, winner", [(None, "F_N alone"), (("L", 0.4), "F_N with L"),
                                          (("H", -0.5), "F_N with H")])
def test_shape_collapse_ranks_the_variable_that_made_the_data(zexp, winner):
    shapes = ((0.5, 1.0), (1.0, 1.0), (2.0, 1.0), (2.0, 0.5), (2.0, 2.0), (1.0, 0.5), (4.0, 1.0))
    rows = loaded(rows_of(a=-0.3, shapes=shapes, loads=LOADS[3:], C=0.02, zexp=zexp))
    ranking = rep.collapse_shapes(rows, "mu_M_first")
    assert ranking[0]["candidate"] == winner, ranking
    assert ranking[0]["rms"] < 1e-9
    if zexp:
        assert ranking[0]["z_exponent"] == pytest.approx(zexp[1], abs=1e-9)
        alone = next(c for c in ranking if c["candidate"] == "F_N alone")
        assert alone["rms_loo"] > 1e-3


def test_the_report_from_files_writes_its_tables_and_figures(tmp_path):
    write(tmp_path / rep.FILES["h10"], rows_of(a=-0.3, C=0.02))
    write(tmp_path / rep.FILES["h20"], [r for r in rows_of(a=-0.3, shapes=((4.0, 1.0), (8.0, 1.0)), C=0.02, level=1.02)
                                        if r["P_ext"] >= 0.0111])
    shapes = ((0.5, 1.0), (1.0, 1.0), (2.0, 1.0), (2.0, 0.5), (2.0, 2.0), (1.0, 0.5))
    write(tmp_path / rep.FILES["shape"], rows_of(a=-0.3, shapes=shapes, loads=LOADS[3:], C=0.02))
    out = law_block.main(["--results", str(tmp_path), "--out", str(tmp_path / "o")])
    md = (tmp_path / "o" / "report.md").read_text()
    for head in ("Exponents at H/10", "Slopes at H/20", "The shape", "Collapse of ln", "Verdicts"):
        assert head in md
    for png in ("law_block_h10.png", "law_block_h20_vs_h10.png", "law_block_shape.png"):
        assert (tmp_path / "o" / png).stat().st_size > 10_000
    assert out["h10"][0]["all"]["a"] == pytest.approx(-0.3, abs=1e-9)
    assert out["collapse_first"][0]["candidate"] == "F_N alone"
    # a folder with none of the study's files is refused
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit):
        law_block.main(["--results", str(tmp_path / "empty"), "--out", str(tmp_path / "o2")])


@pytest.mark.parametrize("sweep, data", [("sweep_law_block_h10.toml", "law_block_h10.csv"),
                                         ("sweep_law_block_h20_fit.toml", "law_block_h20_fit.csv"),
                                         ("sweep_law_block_shape_h10.toml", "law_block_shape_h10.csv")])
def test_the_committed_results_resume_their_sweeps(sweep, data):
    """Every finished row of a committed study file is a point of its sweep as the package resolves it now
    (same hash): a sweep started with --resume-from on the file reruns none of them.  A changed default
    of the model changes the hashes, and this fails until the study is rerun or the file renewed."""
    from frictionfem.sweep import load_sweep, read_results, rows_from_csv
    sw = load_sweep(ROOT / "models" / sweep)
    path = ROOT / "docs" / "results" / "data" / data
    ok = [r for r in read_results(path) if r["status"] == "ok"]
    assert ok
    assert len(rows_from_csv(sw, [path])) == len(ok)
