"""Sweeps (frictionfem.sweep), exponent fits (frictionfem.fit), their CLI bodies, and the
regression of the load exponent of mu_M - mu_K against tests/exponent_expectations.toml."""

from __future__ import annotations

import json
import math
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import typer

from frictionfem import sweep as sweep_mod
from frictionfem.schema import ConfigError
from frictionfem.fit import fit_results, fit_rows, local_slopes, power_fit
from frictionfem.sweep import expand_grid, load_sweep, point_hash, read_results, run_sweep, sweep_from_dict
from frictionfem.sweep_cli import fit_command, sweep_command

ROOT = Path(__file__).resolve().parents[1]
ONED = str(ROOT / "models" / "oned_otsuki2013.toml")
BLOCK = str(ROOT / "models" / "otsuki2013_2d.toml")
EXPECT = ROOT / "tests" / "exponent_expectations.toml"

TINY_ONED = {"oned.n_nodes": 21, "loading.n_slip_events": 1, "output.plots": False, "loading.V": 1e-4,
             "loading.ramp_time": 5.0, "geometry.L": 2.0}


def tiny(grid=None, points=None, **extra):
    varied = set(grid or {}) | {k for p in (points or []) for k in p}
    d = {"base": ONED, "kind": "oned", "set": {k: v for k, v in TINY_ONED.items() if k not in varied}}
    if grid is not None:
        d["grid"] = grid
    if points is not None:
        d["points"] = points
    d.update(extra)
    return d


def write_toml(path: Path, d: dict) -> Path:
    import tomli_w
    path.write_text(tomli_w.dumps(d), encoding="utf-8")
    return path


# --------------------------------------------------------------------------- machinery

def test_expand_grid_is_cartesian_product():
    g = expand_grid({"loading.P_ext": [1, 2, 3], "geometry.L": [4, 8]})
    assert len(g) == 6
    assert g[0] == {"loading.P_ext": 1, "geometry.L": 4} and g[1] == {"loading.P_ext": 1, "geometry.L": 8}
    sw = sweep_from_dict(tiny(grid={"loading.P_ext": [0.01, 0.02], "geometry.L": [2.0, 3.0]}))
    assert len(sw.points) == 4 and sw.varied == ["loading.P_ext", "geometry.L"]
    assert {p.config.geometry.L for p in sw.points} == {2.0, 3.0}


def test_points_table_and_hash():
    sw = sweep_from_dict(tiny(points=[{"loading.P_ext": 0.01}, {"loading.P_ext": 0.02, "geometry.L": 3.0}]))
    assert [p.config.loading.P_ext for p in sw.points] == [0.01, 0.02]
    assert sw.points[1].config.geometry.L == 3.0 and sw.points[0].config.geometry.L == 4.0  # base value
    h = [p.hash for p in sw.points]
    assert len(set(h)) == 2 and all(len(x) == 16 for x in h)
    # the hash is a function of (kind, resolved config) only
    again = sweep_from_dict(tiny(points=[{"loading.P_ext": 0.01, "geometry.L": 4.0}]))
    assert again.points[0].hash == h[0] == point_hash("oned", sw.points[0].config)
    assert point_hash("block", sw.points[0].config) != h[0]


@pytest.mark.parametrize("name, n", [("sweep_load.toml", 11), ("sweep_load_oned.toml", 18),
                                     ("sweep_reference_h40.toml", 12), ("sweep_accuracy_h20.toml", 12),
                                     ("sweep_law_block_h10.toml", 21), ("sweep_law_block_h20_fit.toml", 8),
                                     ("sweep_law_block_shape_h10.toml", 42)])
def test_shipped_sweep_files_validate(name, n):
    sw = load_sweep(ROOT / "models" / name)
    assert len(sw.points) == n and sw.out == Path("runs") / "sweeps" / Path(name).stem
    if sw.kind == "block":
        assert all(p.config.loading.n_slip_events >= 4 for p in sw.points)


def test_block_default_slip_events_and_no_vtk():
    sw = sweep_from_dict({"base": BLOCK, "kind": "block", "grid": {"loading.P_ext": [0.004]}})
    c = sw.points[0].config
    assert c.loading.n_slip_events >= 4 and c.output.vtk is False
    sw = sweep_from_dict({"base": BLOCK, "kind": "block", "set": {"loading.n_slip_events": 1},
                          "grid": {"loading.P_ext": [0.004]}})
    assert sw.points[0].config.loading.n_slip_events == 1


@pytest.mark.parametrize("data, needle", [
    ({"bogus": 1}, "bogus"),
    ({"grid": {"loading.Pext": [0.01]}}, "loading.Pext"),
    ({"grid": {"nosection.P": [0.01]}}, "nosection.P"),
    ({"grid": {"P_ext": [0.01]}}, "P_ext"),
    ({"grid": {"loading.P_ext": []}}, "loading.P_ext"),
    ({"grid": {"loading.P_ext": [0.01, -1.0]}}, "loading.P_ext"),   # a bad value in the 2nd point
    ({"kind": "three_d", "grid": {"loading.P_ext": [0.01]}}, "kind"),
    ({"grid": {"loading.P_ext": [0.01]}, "points": [{"loading.P_ext": 0.02}]}, "not both"),
])
def test_bad_sweep_files_are_refused_naming_the_key(data, needle):
    d = tiny()
    d.update(data)
    with pytest.raises(ConfigError, match=None) as ei:
        sweep_from_dict(d)
    assert needle in str(ei.value)


def test_bad_sweep_file_exits_2_before_any_compute(tmp_path):
    f = write_toml(tmp_path / "bad.toml", tiny(grid={"loading.P_ext": [0.01, 5.0]}))
    with pytest.raises(typer.Exit) as ei:
        sweep_command(f, jobs=1, scheduler=None, out=tmp_path / "o", quiet=True)
    assert ei.value.exit_code == 2
    assert not (tmp_path / "o").exists()
    with pytest.raises(typer.Exit) as ei:
        sweep_command(tmp_path / "missing.toml", jobs=1, scheduler=None, out=None, quiet=True)
    assert ei.value.exit_code == 2


def _fake_runner(calls, bad_P=None):
    """Stand-in for the 1D model: writes a run folder in ~1 ms; raises for P_ext == bad_P."""
    from frictionfem.io import rundir

    def run(cfg, out):
        calls.append(cfg.loading.P_ext)
        d = rundir.prepare_run_dir(out, force=True)
        if bad_P is not None and cfg.loading.P_ext == bad_P:
            raise RuntimeError("deliberately bad point")
        P, L = cfg.loading.P_ext, cfg.geometry.L
        rundir.write_json_atomic(d / "summary.json", {
            "F_N": P * L, "mu_M": [0.1 + 0.05 * (P * L) ** -0.3], "mu_M_first": 0.1 + 0.05 * (P * L) ** -0.3,
            "mu_M_steady": math.nan, "mu_M_steady_stderr": math.nan, "ell_c": [0.3 * L], "precursors": [{}, {}],
            "n_slip_events": 1, "wall_time_s": 0.001, "stop_reason": "n_slip_events"})
    return run


def test_failing_point_recorded_resume_skips_done_and_retries_failed(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setitem(sweep_mod.RUNNERS, "oned", _fake_runner(calls, bad_P=0.02))
    sw = sweep_from_dict(tiny(grid={"loading.P_ext": [0.01, 0.02, 0.04]}))
    res = run_sweep(sw, jobs=1, out=tmp_path / "s", progress=False)
    assert calls == [0.01, 0.02, 0.04]          # the failure did not stop the third point
    assert (res.n_ok, res.n_failed, res.n_skipped) == (2, 1, 0)
    rows = read_results(tmp_path / "s" / "results.csv")
    assert [r["loading.P_ext"] for r in rows] == [0.01, 0.02, 0.04]
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert "deliberately bad point" in rows[1]["error"] and rows[0]["error"] == ""
    bad_dir = Path(rows[1]["run_dir"])
    assert (bad_dir / "failed.json").is_file() and not (bad_dir / "summary.json").exists()
    assert rows[0]["F_N"] == pytest.approx(0.02) and rows[0]["n_precursors"] == 2
    assert rows[0]["ell_c"] == pytest.approx(0.6) and rows[0]["L"] == 2.0 and rows[0]["mu_K"] == 0.1
    for c in ("F_N", "mu_M_first", "mu_M_steady", "mu_M_steady_stderr", "ell_c", "n_precursors", "status",
              "error", "wall_time_s", "run_dir"):
        assert c in rows[0]
    assert json.loads((tmp_path / "s" / "sweep.json").read_text())["varied"] == ["loading.P_ext"]
    ok_summary = Path(rows[0]["run_dir"]) / "summary.json"
    mtime = ok_summary.stat().st_mtime_ns
    # rerun: finished points skipped, the failed one retried (now it works)
    calls.clear()
    monkeypatch.setitem(sweep_mod.RUNNERS, "oned", _fake_runner(calls))
    res = run_sweep(sw, jobs=1, out=tmp_path / "s", progress=False)
    assert calls == [0.02] and (res.n_skipped, res.n_ok, res.n_failed) == (2, 3, 0)
    assert ok_summary.stat().st_mtime_ns == mtime
    assert not (bad_dir / "failed.json").exists()
    assert [r["status"] for r in read_results(tmp_path / "s" / "results.csv")] == ["ok"] * 3
    # adding a point to the sweep runs only that one
    calls.clear()
    sw2 = sweep_from_dict(tiny(grid={"loading.P_ext": [0.01, 0.02, 0.04, 0.08]}))
    run_sweep(sw2, jobs=1, out=tmp_path / "s", progress=False)
    assert calls == [0.08]


def test_resume_from_committed_csv_runs_only_what_it_lacks(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setitem(sweep_mod.RUNNERS, "oned", _fake_runner(calls))
    sw = sweep_from_dict(tiny(grid={"loading.P_ext": [0.01, 0.02]}))
    run_sweep(sw, jobs=1, out=tmp_path / "a", progress=False)
    committed = tmp_path / "committed.csv"
    committed.write_bytes((tmp_path / "a" / "results.csv").read_bytes())
    first = read_results(committed)
    # a new machine: no point folders, the committed rows only; one more load and one changed config
    calls.clear()
    sw2 = sweep_from_dict(tiny(grid={"loading.P_ext": [0.01, 0.02, 0.04]}))
    res = run_sweep(sw2, jobs=1, out=tmp_path / "b", progress=False, resume_from=[committed])
    assert calls == [0.04] and (res.n_from_csv, res.n_skipped, res.n_ok) == (2, 2, 3)
    rows = read_results(tmp_path / "b" / "results.csv")
    assert [r["mu_M_first"] for r in rows[:2]] == [r["mu_M_first"] for r in first]
    assert [r["hash"] for r in rows[:2]] == [r["hash"] for r in first]
    calls.clear()
    changed = tiny(grid={"loading.P_ext": [0.01]})
    changed["set"]["loading.V"] = 2e-4                       # another configuration: its hash differs
    run_sweep(sweep_from_dict(changed), jobs=1, out=tmp_path / "c", progress=False, resume_from=[committed])
    assert calls == [0.01]
    with pytest.raises(ConfigError, match="resume_from"):
        run_sweep(sw, jobs=1, out=tmp_path / "d", progress=False, resume_from=[tmp_path / "missing.csv"])
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match="hash"):
        run_sweep(sw, jobs=1, out=tmp_path / "d", progress=False, resume_from=[tmp_path / "other.csv"])


def test_real_oned_points_with_cli_and_two_jobs(tmp_path):
    f = write_toml(tmp_path / "sw.toml", tiny(grid={"loading.P_ext": [0.01, 0.04]}))
    res = sweep_command(f, jobs=2, scheduler=None, out=tmp_path / "o", quiet=True)
    assert res.n_ok == 2
    rows = read_results(tmp_path / "o" / "results.csv")
    for r in rows:
        assert r["status"] == "ok" and 0.1 < r["mu_M_first"] < 0.39 and "ell_c_theory" in r
        assert (Path(r["run_dir"]) / "summary.json").is_file() and (Path(r["run_dir"]) / "config.toml").is_file()
    assert rows[1]["mu_M_first"] < rows[0]["mu_M_first"] and math.isfinite(rows[1]["ell_c_theory"])


def test_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    sw = sweep_from_dict(tiny(grid={"loading.P_ext": [0.01, 0.02]}))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        res = run_sweep(sw, scheduler=cluster.scheduler_address, out=tmp_path / "d", progress=False)
    assert (res.n_ok, res.n_failed) == (2, 0)
    rows = read_results(tmp_path / "d" / "results.csv")
    assert all(r["status"] == "ok" and math.isfinite(r["mu_M_first"]) for r in rows)


SHEAR = str(ROOT / "models" / "granular_shear.toml")
TINY_SHEAR = {"grains.n": 40, "cell.Lx": 8.0, "plate.k": 0.01, "plate.v": 0.01, "run.t_pack": 300.0,
              "run.t_shear": 3000.0, "run.t_transient": 200.0, "events.threshold": 1e-3, "events.min_tail": 2,
              "events.cutoff_factor": 1.0, "output.plots": False}


def test_shear_sweep_rows_from_the_summaries_and_resume(tmp_path):
    """kind = "shear": two loads of a tiny sheared layer through the CLI; each row holds the point's
    summary.json observables; a second run does no work; a shear key is checked like any other."""
    f = write_toml(tmp_path / "sw.toml", {"base": SHEAR, "kind": "shear", "set": TINY_SHEAR,
                                          "grid": {"plate.W": [0.1, 0.2]}})
    res = sweep_command(f, jobs=1, scheduler=None, out=tmp_path / "o", quiet=True)
    assert (res.n_ok, res.n_failed, res.n_run) == (2, 0, 2)
    rows = read_results(tmp_path / "o" / "results.csv")
    assert [r["plate.W"] for r in rows] == [0.1, 0.2]
    for r in rows:
        s = json.loads((Path(r["run_dir"]) / "summary.json").read_text())
        assert r["status"] == "ok" and r["W"] == s["W"] and r["k"] == 0.01
        assert r["n_events"] == s["n_events"] >= 2
        assert r["F_mean"] == s["F_mean"] and r["F_max_mean"] == s["F_max_mean"]
        assert r["friction_coefficient"] == s["friction_coefficient"]
        for name in ("force", "displacement"):
            assert s["fits"][name]["beta"] is not None            # the tiny run has enough events to fit
            assert r[f"beta_{name}"] == s["fits"][name]["beta"] and r[f"beta_{name}_err"] == s["fits"][name]["err"]
            assert r[f"beta_{name}_n"] == s["fits"][name]["n"]
    assert rows[1]["F_mean"] > rows[0]["F_mean"]                    # twice the load, more friction
    mtime = (Path(rows[0]["run_dir"]) / "summary.json").stat().st_mtime_ns
    text = (tmp_path / "o" / "results.csv").read_text()
    res = sweep_command(f, jobs=1, scheduler=None, out=tmp_path / "o", quiet=True)
    assert (res.n_run, res.n_skipped, res.n_ok) == (0, 2, 2)
    assert (Path(rows[0]["run_dir"]) / "summary.json").stat().st_mtime_ns == mtime
    assert (tmp_path / "o" / "results.csv").read_text() == text
    with pytest.raises(ConfigError, match="plate.Wx"):
        sweep_from_dict({"base": SHEAR, "kind": "shear", "grid": {"plate.Wx": [0.1]}})
    with pytest.raises(ConfigError, match="plate.W"):
        sweep_from_dict({"base": SHEAR, "kind": "shear", "grid": {"plate.W": [0.1, -1.0]}})


# --------------------------------------------------------------------------- fits (synthetic)

def synthetic(a=-1 / 3, y0=0.1, C=0.05, n=10, noise=0.002, seed=3):
    rng = np.random.default_rng(seed)
    x = np.geomspace(0.01, 1.0, n)
    s = np.full(n, noise)
    return x, y0 + C * x ** a + rng.normal(0.0, 1.0, n) * s, s


@pytest.mark.parametrize("weighted", [True, False])
def test_power_fit_recovers_exponent_y0_fixed(weighted):
    x, y, s = synthetic()
    f = power_fit(x, y, y0=0.1, sigma=s if weighted else None, n_boot=500)
    lo, hi = f["a_ci"]
    assert lo < -1 / 3 < hi and hi - lo < 0.05
    assert f["weighted"] is weighted and f["r2"] > 0.99 and f["C"] == pytest.approx(0.05, rel=0.1)


def test_power_fit_recovers_exponent_y0_free():
    x, y, s = synthetic(a=-0.5, noise=0.001)
    f = power_fit(x, y, y0=None, sigma=s, n_boot=300)
    lo, hi = f["a_ci"]
    assert f["y0_free"] and lo < -0.5 < hi
    assert f["y0"] == pytest.approx(0.1, abs=0.01)


def test_weights_matter():
    # one point with a large error bar and a big offset: the weighted fit ignores it
    x, y, s = synthetic(noise=1e-4)
    y, s = y.copy(), s.copy()
    y[3] += 0.05
    s[3] = 1.0
    fw = power_fit(x, y, 0.1, s, n_boot=50)
    fu = power_fit(x, y, 0.1, None, n_boot=50)
    assert abs(fw["a"] + 1 / 3) < 0.005 < abs(fu["a"] + 1 / 3)


def test_local_slopes_exact_power_law():
    x = np.geomspace(0.1, 10, 6)
    sl = local_slopes(x, 0.2 + 3 * x ** -0.4, 0.2, np.full(6, 1e-3))
    assert len(sl) == 5 and all(abs(d["slope"] + 0.4) < 1e-9 and d["slope_err"] > 0 for d in sl)


def test_fit_rows_range_rule_groups_and_files(tmp_path):
    rows = []
    for L in (4.0, 8.0):
        for P in np.geomspace(0.002, 0.05, 8):
            F = P * L
            plateau = P < 0.005       # on the plateau: y flat and ell_c = L
            rows.append({"geometry.L": L, "F_N": F, "L": L, "mu_K": 0.1, "status": "ok",
                         "mu_M_first": 0.37 if plateau else 0.1 + 0.05 * F ** -0.25,
                         "ell_c": L if plateau else 0.25 * L})
    fit = fit_rows(rows, x="F_N", y="mu_M_first", by="geometry.L", y0="mu_K", n_boot=200)
    assert [g["group"] for g in fit["groups"]] == [4.0, 8.0]
    for g in fit["groups"]:
        assert g["status"] == "ok" and g["range"]["rule"] == "ell_c < L/2"
        assert g["range"]["n_points"] == g["n"] < 8 and g["a"] == pytest.approx(-0.25, abs=1e-9)
        assert g["range"]["x_min_used"] > 0.005 * g["group"]
    # explicit range wins
    fit = fit_rows(rows, x="F_N", y="mu_M_first", y0=0.1, xmin=0.1, n_boot=50)
    assert fit["groups"][0]["range"]["x_min_used"] >= 0.1
    # files, through the CLI body
    from frictionfem.io.rundir import write_csv_atomic
    cols = list(rows[0])
    write_csv_atomic(tmp_path / "results.csv", {c: [r[c] for r in rows] for c in cols})
    fit = fit_command(tmp_path / "results.csv", x="F_N", y="mu_M_first", by="geometry.L", y0="mu_K",
                      out=tmp_path / "f", xmin=None, xmax=None, ell="ell_c")
    assert (tmp_path / "f" / "fit.json").is_file() and (tmp_path / "f" / "fit.png").is_file()
    with pytest.raises(typer.Exit) as ei:
        fit_command(tmp_path / "results.csv", x="F_N", y="nope", by=None, y0="mu_K", out=tmp_path / "f",
                    xmin=None, xmax=None, ell="ell_c")
    assert ei.value.exit_code == 2
    with pytest.raises(typer.Exit) as ei:
        fit_command(tmp_path / "missing.csv", x="F_N", y="mu_M_first", by=None, y0="mu_K", out=None,
                    xmin=None, xmax=None, ell="ell_c")
    assert ei.value.exit_code == 2


# --------------------------------------------------------------------------- exponent regression

EXPECTATIONS = tomllib.loads(EXPECT.read_text(encoding="utf-8"))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["oned", "block", "block_h10", "block3d",
                                  # the study's resolution (H/20, resolve_fronts): ~5 min on 2 idle cores,
                                  # so not in the default run; ``-m slow`` (or ``-m study``) runs it
                                  pytest.param("block_h20", marks=pytest.mark.study)])
def test_exponent_regression(name, tmp_path):
    """Run the small sweep recorded in tests/exponent_expectations.toml, fit, compare.  That each entry
    can fail when the physics changes (v_c or eta1 doubled) is shown by studies/exponent_sensitivity.py
    (the numbers are in the entries' comments)."""
    e = EXPECTATIONS[name]
    sw = sweep_from_dict({"base": str(ROOT / e["base"]), "kind": e["kind"], "set": dict(e["set"]),
                          "grid": dict(e["grid"])})
    t0 = time.perf_counter()
    res = run_sweep(sw, jobs=2, out=tmp_path / name, progress=False)
    assert res.n_failed == 0, [r["error"] for r in res.rows]
    fit = fit_results(tmp_path / name / "results.csv", x=e["fit"]["x"], y=e["fit"]["y"], y0=e["fit"]["y0"],
                      ell=e["fit"]["ell"], n_boot=1000, seed=0)
    g = fit["groups"][0]
    assert g["status"] == "ok", g.get("error")
    msg = (f"{name}: a = {g['a']:.4f} CI {g['a_ci']} over {g['range']} (expected {e['a']} +- {e['tolerance']}); "
           f"sweep {time.perf_counter() - t0:.1f} s")
    print(msg)
    assert g["range"]["n_points"] == e["n_points_in_range"], msg
    assert abs(g["a"] - e["a"]) <= e["tolerance"], msg


def test_a_block3d_sweep_runs_resumes_and_writes_the_3d_columns(tmp_path):
    """kind = "block3d": the 3D model's keys are checked, the 2D block's defaults are added, the rows carry
    F_N = P_ext·L·W and the critical area, and a rerun skips the finished points."""
    from frictionfem.sweep import BLOCK3D_COLUMNS, result_columns
    data = {"base": str(ROOT / "models" / "iwashita2023_3d.toml"), "kind": "block3d",
            "set": {"mesh.element_size": 0.25, "geometry.L": 1.0, "geometry.W": 0.5, "loading.V": 1e-4,
                    "loading.ramp_time": 5.0, "loading.preload_time": 5.0, "loading.n_slip_events": 1,
                    "output.plots": False},
            "grid": {"loading.P_ext": [0.004, 0.008]}}
    sw = sweep_from_dict(data)
    assert sw.fixed["output.vtk"] is False and result_columns(sw) == BLOCK3D_COLUMNS
    res = run_sweep(sw, out=tmp_path, progress=False)
    assert res.n_failed == 0
    rows = read_results(tmp_path / "results.csv")
    assert len(rows) == 2
    for r in rows:
        assert float(r["F_N"]) == pytest.approx(float(r["P_ext"]) * 1.0 * 0.5)
        assert 0.1 < float(r["mu_M_first"]) <= 0.38
        assert 0 < float(r["A_c_over_LW"]) <= 1 and r["status"] == "ok"
    again = run_sweep(sw, out=tmp_path, progress=False)
    assert again.n_skipped == 2
    bad = dict(data, set=dict(data["set"], **{"geometry.depth": 1.0}))
    with pytest.raises(ConfigError, match="geometry.depth"):
        sweep_from_dict(bad)
