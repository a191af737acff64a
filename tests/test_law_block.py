"""The analysis of studies/law_block.py against results whose law is known exactly.

Synthetic results.csv files, written the way a sweep writes them, obey mu_M_steady - mu_K = C X^a
with a chosen variable X (F_N alone, or F_N*L) and exponent a.  The study must fit a per L, find
the global exponent when the lengths collapse, and rank the variable that generated the data first
in the collapse test.  (The sweep that produces real results is covered by tests/test_fit_defaults.py.)
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from frictionfem.sweep import RESULT_COLUMNS, write_results

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "studies"))

import law_block  # noqa: E402

MU_K = 0.1


def synthetic(path: Path, a: float, variable: str, lengths=(2.0, 4.0, 8.0), noise: float = 0.0) -> Path:
    rng = np.random.default_rng(1)
    rows = []
    for L in lengths:
        for P in np.geomspace(0.002, 0.04, 8):
            F = P * L
            X = {"F_N": F, "F_N*L": F * L}[variable]
            d = 0.05 * X ** a * (1.0 + noise * rng.standard_normal())
            rows.append({"geometry.L": L, "loading.P_ext": P, "status": "ok", "L": L, "P_ext": P, "F_N": F,
                         "mu_K": MU_K, "mu_S": 0.38, "mu_M_steady": MU_K + d, "mu_M_steady_stderr": 1e-4 * d,
                         "mu_M_first": MU_K + 1.1 * d, "ell_c": 0.2 * L, "ell_c_two_line": 0.3 * L * (0.002 / P) ** 0.2,
                         "ell_c_theory": math.nan, "hash": f"{L}-{P}", "run_dir": "", "error": "",
                         "stop_reason": "n_slip_events"})
    write_results(rows, path, ["geometry.L", "loading.P_ext"], RESULT_COLUMNS)
    return path


def test_exact_power_law_of_F_N_is_recovered_per_length_and_globally(tmp_path):
    csv = synthetic(tmp_path / "results.csv", -1 / 3, "F_N")
    out = law_block.main(["--results", str(csv), "--out", str(tmp_path), "--no-oned", "--ell", "auto"])
    groups = out["fits"]["per_L"]["groups"]
    assert len(groups) == 3
    for g in groups:
        assert g["status"] == "ok" and g["n"] == 8
        assert g["a"] == pytest.approx(-1 / 3, abs=1e-9)
    glob = out["fits"]["global"]["groups"][0]
    assert glob["n"] == 24 and glob["a"] == pytest.approx(-1 / 3, abs=1e-9)
    # the data depend on F_N alone: it collapses them exactly, and ranks first
    ranking = out["collapse"]
    assert ranking[0]["variable"] == "F_N" and ranking[0]["rms_ln_residual"] < 1e-9
    assert all(c["rms_ln_residual"] > 1e-3 for c in ranking[1:])
    saved = json.loads((tmp_path / "fits.json").read_text())
    assert saved["mu_M_steady"]["per_L"]["groups"][0]["a"] == pytest.approx(-1 / 3, abs=1e-9)
    assert (tmp_path / "law_block.png").stat().st_size > 10_000


def test_collapse_ranks_the_generating_variable_first(tmp_path):
    csv = synthetic(tmp_path / "results.csv", -0.25, "F_N*L", noise=0.01)
    out = law_block.main(["--results", str(csv), "--out", str(tmp_path), "--no-oned", "--ell", "auto"])
    ranking = out["collapse"]
    by_var = {c["variable"]: c for c in ranking}
    # the 1D theory's ell_c (uniform pressure) hardly depends on L here (it is ~P^(-1/2)), so
    # L/ell_c ~ sqrt(F_N*L) is nearly the same variable, with nearly the same scatter (0.0054 both, to
    # 0.1 %): either may come first, nothing else
    assert ranking[0]["variable"] in ("F_N*L", "L/ell_c")
    assert by_var["L/ell_c"]["rms_ln_residual"] == pytest.approx(by_var["F_N*L"]["rms_ln_residual"], rel=0.05)
    assert by_var["F_N*L"]["slope"] == pytest.approx(-0.25, abs=0.02)
    # per L the exponent is the same, -0.25, within the bootstrap CI of 1 % noise
    for g in out["fits"]["per_L"]["groups"]:
        assert g["a_ci"][0] <= -0.25 <= g["a_ci"][1]
    # F_N alone does not collapse lengths whose law is in F_N*L: its scatter is much larger
    assert by_var["F_N"]["rms_ln_residual"] > 5 * by_var["F_N*L"]["rms_ln_residual"]


def test_too_few_points_is_a_clear_error(tmp_path):
    csv = synthetic(tmp_path / "results.csv", -1 / 3, "F_N", lengths=(2.0,))
    rows = (tmp_path / "results.csv").read_text().splitlines()
    (tmp_path / "results.csv").write_text("\n".join(rows[:3]) + "\n")    # header + 2 points
    with pytest.raises(SystemExit, match="fewer than 3 finished points"):
        law_block.main(["--results", str(csv), "--out", str(tmp_path), "--no-oned", "--ell", "auto"])


def test_a_sweep_with_too_few_loads_is_refused_before_any_run(tmp_path, capsys):
    """A grid with one load (or two) at some length cannot give a load exponent: exit 2 naming
    loading.P_ext and the length, and no output folder."""
    sweep = tmp_path / "few.toml"
    sweep.write_text(f'base = "{ROOT / "models" / "otsuki2013_2d.toml"}"\nkind = "block"\n[grid]\n'
                     '"geometry.L" = [2.0, 4.0]\n"loading.P_ext" = [0.006]\n', encoding="utf-8")
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as ex:
        law_block.main(["--sweep", str(sweep), "--out", str(out), "--no-oned"])
    assert ex.value.code == 2
    err = capsys.readouterr().err
    assert "loading.P_ext takes fewer than 3 values" in err and "geometry.L = 2 (0.006)" in err
    assert "geometry.L = 4 (0.006)" in err and not out.exists()


def _row(L, P, first, steady, se):
    return {"status": "ok", "L": L, "P_ext": P, "F_N": P * L, "mu_M_first": first, "mu_M_steady": steady,
            "mu_M_steady_stderr": se, "n_slip_events": 7.0}


def test_spot_checks_pair_points_and_judge_the_cycle_mean():
    """Each spot point meets the main grid's point at the same (L, P_ext); the relative differences and
    the verdict at 2 % follow from the numbers; an unmatched spot point has no verdict."""
    main = [_row(2.0, 0.0111, 0.350, 0.330, 0.002), _row(2.0, 0.017, 0.340, 0.320, 0.001),
            _row(4.0, 0.017, 0.300, 0.290, 0.001)]
    spot = [_row(2.0, 0.0111, 0.357, 0.3365, 0.0015),      # +1.97 % on the cycle mean: within
            _row(2.0, 0.017, 0.330, 0.3130, 0.0010),       # -2.19 %: outside
            _row(8.0, 0.017, 0.300, 0.290, 0.001),         # no partner
            dict(_row(4.0, 0.017, 0.3, 0.29, 0.001), status="failed")]
    pairs = law_block.spot_compare(main, spot)
    assert len(pairs) == 3
    a, b, c = pairs
    assert a["d_steady"] == pytest.approx(0.3365 / 0.330 - 1) and a["ok"] is True
    assert a["d_first"] == pytest.approx(0.357 / 0.350 - 1)
    assert a["d_steady_se"] == pytest.approx(math.hypot(0.0015, 0.002) / 0.330)
    assert b["d_steady"] == pytest.approx(0.3130 / 0.320 - 1) and b["ok"] is False
    assert c["ok"] is None and "L" in c
    md = law_block.spot_md(pairs)
    assert "| 2 | 0.0111 |" in md and "NO" in md and "not finished" in md


def test_cost_projection_recovers_an_exact_cost_law():
    """Wall times that follow 10 s * L^2 * (P/0.01)^1 exactly: the fit finds p = 2, q = 1 and projects
    the pending points exactly; plateau points (mu_M_steady ~ mu_S) stay out of the fit."""
    rows = []
    for L in (2.0, 4.0):
        for P in (0.005, 0.01, 0.02):
            rows.append({"status": "ok", "L": L, "P_ext": P, "geometry.L": L, "loading.P_ext": P, "mu_S": 0.38,
                         "mu_M_steady": 0.3, "wall_time_s": 10.0 * L ** 2 * (P / 0.01)})
    rows.append({"status": "ok", "L": 2.0, "P_ext": 0.002, "geometry.L": 2.0, "loading.P_ext": 0.002, "mu_S": 0.38,
                 "mu_M_steady": 0.378, "wall_time_s": 1.0})          # plateau: not in the fit
    rows.append({"status": "pending", "L": math.nan, "P_ext": math.nan, "geometry.L": 8.0, "loading.P_ext": 0.04,
                 "mu_S": math.nan, "mu_M_steady": math.nan, "wall_time_s": math.nan})
    c = law_block.cost_projection(rows)
    assert c["p_L"] == pytest.approx(2.0) and c["q_P"] == pytest.approx(1.0) and c["n_fit"] == 6
    assert c["pending"][0]["wall_s"] == pytest.approx(10.0 * 64 * 4)
    assert c["pending_core_hours"] == pytest.approx(2560 / 3600)
    assert c["pending_core_hours_p2"] == pytest.approx(2560 / 3600)     # the law has p = 2 exactly
    assert law_block.cost_projection(rows[:3]) is None           # one length: p undetermined
