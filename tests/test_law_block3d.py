"""studies/law_block3d.py: the 3D law study's analysis on exact synthetic laws (fits, the collapse ranking, the
critical-area law, the cost projection, the front speed), its report from a CSV, and the --quick pipeline."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "studies" / "law_block3d.py"


def _study():
    sys.path.insert(0, str(ROOT / "studies"))
    spec = importlib.util.spec_from_file_location("law_block3d", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


MU_S, MU_K = 0.38, 0.1


def _rows(a=-0.3, C=0.05, area_law=False, rng=None):
    """Five shapes × six loads.  By default μ_M − μ_K = C F_N^a exactly, with A_c/(LW) and ℓ_c/L unrelated
    noise; with ``area_law`` the excess equals A_c/(LW), which is drawn at random, and F_N carries nothing."""
    rng = rng or np.random.default_rng(0)
    rows = []
    for L, W in ((1.0, 1.0), (2.0, 0.5), (2.0, 1.0), (2.0, 2.0), (4.0, 1.0)):
        for P in (0.002, 0.0035, 0.006, 0.01, 0.018, 0.032):
            F = P * L * W
            if area_law:
                A = float(rng.uniform(0.2, 0.85))
                ex = A
            else:
                ex = C * F ** a / (MU_S - MU_K)
                A = float(rng.uniform(0.3, 0.9))
            mu = MU_K + (MU_S - MU_K) * ex
            rows.append({"L": L, "W": W, "P_ext": P, "F_N": F, "mu_S": MU_S, "mu_K": MU_K, "mu_M_first": mu,
                         "mu_M_steady": mu, "mu_M_steady_stderr": 1e-4, "A_c_over_LW": A, "A_c_qs_over_LW": A,
                         "A_c_qs_x_extent": float(rng.uniform(0.3, 1.0)), "A_c_qs_over_LW_steady": A,
                         "A_c_qs_x_extent_steady": float(rng.uniform(0.3, 1.0)), "ell_c": float(rng.uniform(0.3, 1.0)) * L,
                         "ell_c_steady": float(rng.uniform(0.3, 1.0)) * L, "n_slip_events": 4.0,
                         "A_c_front_over_LW": A, "A_c_front_over_LW_lo": A - 0.02, "A_c_front_over_LW_hi": A + 0.03,
                         "A_c_front_over_LW_steady": A, "ell_c_front": float(rng.uniform(0.3, 1.0)) * L,
                         "ell_c_front_steady": float(rng.uniform(0.3, 1.0)) * L,
                         "wall_time_s": 100.0 * L ** 2 * W * (P / 0.006) ** 0.5, "status": "ok"})
    return rows


def test_fits_recover_an_exact_power_law_past_the_plateau():
    st = _study()
    rows = _rows(a=-0.3)
    f = st.fits(rows, "mu_M_steady")
    # the plateau cut removes the points with excess >= 0.9; each shape keeps >= 3 loads
    sel = st.past_plateau(rows, "mu_M_steady")
    assert 0 < len(sel) < len(rows)
    assert f["all"]["a"] == pytest.approx(-0.3, abs=1e-9)
    assert f["all"]["a_ci"][0] <= -0.3 <= f["all"]["a_ci"][1]
    for k, v in f.items():
        if v is not None:
            assert v["a"] == pytest.approx(-0.3, abs=1e-9), k


def test_the_collapse_ranks_the_carrying_variable_first():
    st = _study()
    by_F = st.collapse(_rows(a=-0.3), "mu_M_first")
    assert by_F[0]["candidate"] in ("F_N",) and by_F[0]["rms_loo"] < 1e-9
    assert {e["candidate"] for e in by_F} == {"F_N", "F_N/W", "A_c/(LW)", "ell_c/L"}
    assert by_F[-1]["rms_loo"] > 0.05
    by_A = st.collapse(_rows(area_law=True), "mu_M_first")
    assert by_A[0]["candidate"] == "A_c/(LW)" and by_A[0]["rms_loo"] < 1e-9
    assert [e for e in by_A if e["candidate"] == "F_N"][0]["rms_loo"] > 0.1


def test_the_area_law_is_exact_only_when_the_excess_is_the_area():
    st = _study()
    exact = st.area_law(_rows(area_law=True))
    assert exact["mean_ln_ratio"] == pytest.approx(0.0, abs=1e-12) and exact["within_10pct"] == 1.0
    other = st.area_law(_rows(a=-0.3))
    assert other["rms_ln_ratio"] > 0.2


def test_unresolved_areas_are_left_out_only_when_asked():
    """A point whose front-rule area spreads over more than RESOLVED_SPREAD across the rule's variants is not
    resolved: area_law(only_resolved=True) and the first-cycle collapse leave it out, the plain law keeps it."""
    st = _study()
    rows = _rows(area_law=True)
    for r in rows[:7]:
        r["A_c_front_over_LW_lo"], r["A_c_front_over_LW_hi"] = r["A_c_front_over_LW"] - 0.2, r["A_c_front_over_LW"]
    assert sum(st.resolved(r) for r in rows) == len(rows) - 7
    assert st.area_law(rows)["n"] == len(rows)
    assert st.area_law(rows, only_resolved=True)["n"] == len(rows) - 7
    n_all = st.collapse(rows, "mu_M_first")[0]["n"]
    assert st.collapse(rows, "mu_M_first", only_resolved=True)[0]["n"] == n_all - 7


def test_resolution_pairs_each_h20_point_with_its_h10_twin():
    st = _study()
    rows = _rows()
    fine = [dict(r, mu_M_first=r["mu_M_first"] * 1.01) for r in rows if (r["L"], r["W"]) == (1.0, 1.0)][:3]
    fine.append(dict(fine[0], L=8.0))          # no H/10 twin: left out
    res = st.resolution(rows, fine)
    assert len(res) == 3 and all(e["diff"] == pytest.approx(0.01) for e in res)
    assert [e["P_ext"] for e in res] == sorted(e["P_ext"] for e in res)
    assert all(e["n_members"] == 0 and math.isnan(e["members_lo"]) for e in res)
    # members: the load within 1e-5 of a twin's counts (on that twin's scale), another load or shape does not
    twin = fine[0]
    h10 = next(r for r in rows if (r["L"], r["W"]) == (1.0, 1.0) and r["P_ext"] == twin["P_ext"])
    members = [dict(h10, P_ext=h10["P_ext"] * (1 + 1e-6), mu_M_first=h10["mu_M_first"] * 0.98),
               dict(h10, P_ext=h10["P_ext"] * (1 - 1e-6), mu_M_first=h10["mu_M_first"] * 1.03),
               dict(h10, P_ext=h10["P_ext"] * 1.1, mu_M_first=h10["mu_M_first"] * 2.0),
               dict(h10, W=2.0, mu_M_first=h10["mu_M_first"] * 2.0),
               dict(h10, status="failed", mu_M_first=h10["mu_M_first"] * 2.0)]
    res = {e["P_ext"]: e for e in st.resolution(rows, fine, members)}
    e = res[twin["P_ext"]]
    assert e["n_members"] == 2
    assert (e["members_lo"], e["members_hi"]) == pytest.approx((-0.02, 0.03))
    assert sum(e["n_members"] for e in res.values()) == 2


def test_resolution_of_the_after_slip_mean_pairs_and_propagates_the_errors():
    st = _study()
    rows = [r for r in _rows() if math.isfinite(r["mu_M_steady"])]
    twin = next(r for r in rows if (r["L"], r["W"]) == (1.0, 1.0))
    fine = [dict(twin, mu_M_steady=twin["mu_M_steady"] * 1.02, mu_M_steady_stderr=0.0),
            dict(twin, L=8.0),                                   # no H/10 twin
            dict(twin, P_ext=twin["P_ext"] * 1.5, mu_M_steady=math.nan)]   # a steady slider at H/20
    res = st.resolution_steady(rows, fine)
    assert len(res) == 1
    assert res[0]["diff"] == pytest.approx(0.02)
    # with no H/20 error the s.e. is the H/10 one, on the ratio's scale
    assert res[0]["diff_stderr"] == pytest.approx(1.02 * twin["mu_M_steady_stderr"] / twin["mu_M_steady"])


def test_trends_count_the_falls():
    st = _study()
    t = st.trends(_rows(a=-0.3), "mu_M_first")
    # μ_M falls with F_N, so with P_ext at fixed shape, with L at fixed W and P, with W at fixed L and P
    # (except on the μ_S plateau where it is flat)
    assert t["P_ext"]["rises"] == 0 and t["P_ext"]["falls"] > 0
    assert t["L (W = 1)"]["rises"] == 0 and t["W (L = 2)"]["rises"] == 0


def test_cost_projection_of_an_exact_cost_law():
    st = _study()
    rows = _rows()
    for r in rows[-4:]:
        r["status"] = "pending"
    c = st.cost_projection(rows)
    assert (c["p_L"], c["r_W"], c["q_P"]) == pytest.approx((2.0, 1.0, 0.5), abs=1e-9)
    want = sum(100.0 * r["L"] ** 2 * r["W"] * (r["P_ext"] / 0.006) ** 0.5 for r in rows[-4:]) / 3600
    assert c["pending_core_hours"] == pytest.approx(want, rel=1e-9) and c["pending"] == 4
    # only one shape finished: its loads fit the P_ext exponent; L and W cannot be fitted, and the other shapes
    # are flagged as outside the fit
    for r in rows[6:]:
        r["status"] = "pending"
    c = st.cost_projection(rows)
    assert c["q_P"] == pytest.approx(0.5, abs=1e-9) and math.isnan(c["p_L"]) and math.isnan(c["r_W"])
    assert c["pending_outside_fit"] == len(rows) - 6


def test_front_speed_of_synthetic_switch_times(tmp_path):
    """A front that leaves (x0, y0) at t1 and runs at speed v over a 2×1 base: front() returns v, and its
    x-speed on the mid row, against the wave speeds of the material."""
    st = _study()
    x, y = [a.ravel() for a in np.meshgrid(np.linspace(0, 2, 21), np.linspace(0, 1, 11))]
    v, t1, (x0, y0) = 0.3, 50.0, (0.0, 0.5)
    ts = t1 + np.hypot(x - x0, y - y0) / v
    ts[(x < 0.15)] = 10.0          # crept earlier: the critical patch of the front rule
    trib = np.full(x.size, 0.01)
    np.savez(tmp_path / "base_maps.npz", x=x, y=y, switch_t=ts[None, :], trib=trib, t_start=np.array([ts.max()]))
    ev = {"nucleation_x": 0.0, "nucleation_y": 0.5, "nucleation_t": 10.0, "start_t": float(ts.max())}
    (tmp_path / "summary.json").write_text(json.dumps({"events": [ev]}))
    (tmp_path / "config.toml").write_text('[geometry]\nL = 2.0\nW = 1.0\nH = 1.0\n[material]\nE = 1.0\nnu = 0.25\nrho = 1.0\n')
    fr = st.front(tmp_path)
    assert fr["n_dynamic"] == int(np.sum(x >= 0.15))
    assert fr["A_c_over_LW"] == pytest.approx(np.mean(x < 0.15))
    assert 10.0 <= fr["t_critical"] < t1
    # the dynamic front's start: its earliest nodes, on the mid row at x = 0.2
    assert fr["dynamic_start"] == pytest.approx([0.2, 0.5])
    mu, lam = 1.0 / 2.5, 0.25 / (1.25 * 0.5)
    assert fr["c_s"] == pytest.approx(math.sqrt(mu)) and fr["c_p"] == pytest.approx(math.sqrt(lam + 2 * mu))
    assert fr["speed_x"] == pytest.approx(v, rel=1e-9)
    assert 0.8 * v < fr["speed"] < 1.2 * v        # distance from the front's start, not from (x0, y0)
    st.plot_front(fr, tmp_path / "front.png")
    assert (tmp_path / "front.png").stat().st_size > 1000


def test_report_from_a_csv_writes_every_table_and_figure(tmp_path):
    st = _study()
    from frictionfem.io.rundir import write_csv_atomic
    rows = _rows()
    rows[-1]["status"] = "pending"
    cols = list(rows[0])
    write_csv_atomic(tmp_path / "law_block3d_h10.csv", {c: [r[c] for r in rows] for c in cols})
    # the plane-strain limit: a 2D row at L = 2 and each load, 5 % below the 3D block of W = 1
    two = [dict(r, mu_M_first=r["mu_M_first"] / 1.05, mu_M_steady=r["mu_M_steady"] / 1.05) for r in rows
           if (r["L"], r["W"]) == (2.0, 1.0)]
    write_csv_atomic(tmp_path / "plane.csv", {c: [r[c] for r in two] for c in cols})
    rep = st.main(["--results", str(tmp_path), "--out", str(tmp_path / "out"), "--compare2d", str(tmp_path / "plane.csv")])
    assert rep["n_ok"] == len(rows) - 1 and rep["cost"]["pending"] == 1
    ps = [e for e in rep["plane_strain"] if e["W"] == 1.0]
    assert len(ps) == 6 and all(e["mu_M_first_diff"] == pytest.approx(0.05) for e in ps)
    # the other widths at L = 2 against the same 2D rows
    assert {e["W"] for e in rep["plane_strain"]} == {0.5, 1.0, 2.0}
    for f in ("report.md", "report.json", "law_block3d.png", "law_block3d_area.png", "cost.json"):
        assert (tmp_path / "out" / f).is_file(), f
    md = (tmp_path / "out" / "report.md").read_text()
    assert "Collapse" in md and "A_c/(LW)" in md


@pytest.mark.slow
def test_quick_pipeline_runs_the_3d_sweep_and_its_report(tmp_path):
    """--quick: a 3D sweep at H/8 through ``frictionfem.sweep`` (kind block3d), the report, and the front map of
    one point (its base maps carry the switch times)."""
    st = _study()
    rep = st.main(["--quick", "--out", str(tmp_path)])
    assert rep["n_ok"] == rep["n_points"] == 6
    assert all(0 < r["A_c_qs_over_LW"] <= 1 for r in rep["table"])
    assert all(r["A_c_front_over_LW_lo"] <= r["A_c_front_over_LW"] <= r["A_c_front_over_LW_hi"] <= 1 for r in rep["table"])
    assert all(r["mu_M_first"] <= MU_S for r in rep["table"])
    run = next((tmp_path / "points").iterdir())
    fr = st.main(["--front", str(run), "--out", str(tmp_path / "front")])
    assert fr["n_nodes"] > 0 and (tmp_path / "front" / "front_map.png").is_file()


@pytest.mark.parametrize("sweep, data", [("sweep_law_block3d_plane_strain.toml", "law_block3d_plane_strain_h10.csv"),
                                         ("sweep_law_block3d.toml", "law_block3d_h10.csv"),
                                         ("sweep_law_block3d_h20.toml", "law_block3d_h20.csv"),
                                         ("sweep_law_block3d_h10_members.toml", "law_block3d_h10_members.csv"),
                                         ("sweep_law_block3d_h20_slips.toml", "law_block3d_h20_slips.csv"),
                                         ("sweep_law_block3d_wide.toml", "law_block3d_wide_h10.csv")])
def test_the_committed_3d_study_results_resume_their_sweeps(sweep, data):
    """Every finished row of a committed file of the 3D study is a point of its sweep as the package resolves
    it now (same hash), so ``--resume-from`` on the file reruns none of them."""
    from frictionfem.sweep import load_sweep, read_results, rows_from_csv
    sw = load_sweep(ROOT / "models" / sweep)
    path = ROOT / "docs" / "results" / "data" / data
    ok = [r for r in read_results(path) if r["status"] == "ok"]
    assert ok
    assert len(rows_from_csv(sw, [path])) == len(ok)
