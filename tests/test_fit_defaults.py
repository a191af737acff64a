"""`frictionfem fit RESULTS.csv` with no options works on every shipped sweep.

Each shipped sweep file (models/sweep_*.toml) is run in a quick form: the same base model, kind
and varied keys (so the same grouping question), with a coarse mesh / few nodes, a fast push, 3
slip events a point and 4 of its loads (all of them for the cheap 1D sheet); then `fit` is
invoked through the real command line with nothing but the results file.  The checks:

* exit code 0, a fit in every group with a finite exponent inside its finite CI, and a < 0
  (mu_M - mu_K falls with the load in every one of these sweeps);
* the grouping is the sweep's varied keys other than the load (read from sweep.json), printed;
* the front column is named (printed and in fit.json) and is the right one, recomputed here from
  the CSV: the first of ell_c, ell_c_two_line, ell_c_theory with >= 3 fittable points at ell < L/2
  in every group.

Plus synthetic-CSV tests (milliseconds) of the header fallback, the companion-key rule, the
"nothing qualifies: every point" fallback, the genuinely impossible fit, and unknown columns.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from frictionfem.cli import app
from frictionfem import fit as fit_mod
from frictionfem.fit import fit_rows
from frictionfem.io.rundir import write_csv_atomic
from frictionfem.sweep import load_sweep, read_results, run_sweep, sweep_from_dict

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ["sweep_load.toml", "sweep_accuracy_h20.toml", "sweep_reference_h40.toml", "sweep_load_oned.toml",
           "sweep_law_block.toml", "sweep_law_block_h10.toml", "sweep_law_block_h40.toml",
           "sweep_law_block_h20_fit.toml", "sweep_law_block_shape_h10.toml"]
#: the two-group block sweeps take 15-30 s each on a shared 2-core machine (8 quick points; h40 reuses
#: the 4 it shares with h20): marked slow, so ``-m "not slow"`` keeps this file near 30 s
SLOW = {"sweep_accuracy_h20.toml", "sweep_reference_h40.toml", "sweep_law_block.toml", "sweep_law_block_h10.toml",
        "sweep_law_block_h40.toml", "sweep_law_block_h20_fit.toml", "sweep_law_block_shape_h10.toml"}
LOAD_KEY = "loading.P_ext"
#: the documented order of the automatic front column (docs/sweeps.md), written out here so that a
#: change of it in frictionfem.fit fails the test
FRONT_COLUMNS = ("ell_c", "ell_c_two_line", "ell_c_theory")
#: the quick form's overrides per kind (only keys that are not varied in the shipped file)
QUICK_SET = {
    "block": {"mesh.element_size": 0.25, "loading.V": 1e-4, "loading.ramp_time": 5.0, "loading.preload_time": 5.0,
              "loading.n_slip_events": 3, "loading.U_max": 0.5, "output.vtk": False, "output.plots": False,
              "output.xt_every": 10},
    "oned": {"oned.n_nodes": 41, "loading.n_slip_events": 3, "loading.V": 1e-4, "loading.ramp_time": 5.0,
             "loading.U_max": 0.5, "output.plots": False},
}
QUICK_N_LOADS = {"block": 4, "oned": 5}
#: the quick form keeps at most this many lengths (the first ones) of a sweep over geometry.L
QUICK_N_LENGTHS = 2

runner = CliRunner()


def quick_sweep(name: str) -> dict:
    """The quick form of a shipped sweep file (same base, kind and varied keys)."""
    data = tomllib.loads((ROOT / "models" / name).read_text(encoding="utf-8"))
    kind = data.get("kind", "block")
    if "grid" in data:
        grid = dict(data["grid"])
    else:                      # a [[points]] list: the distinct values of each key, as a grid
        grid = {k: sorted({p[k] for p in data["points"]}) for k in data["points"][0]}
        # the lengths as for a grid, from L/H = 2 up (the fronts of shorter blocks do not fit inside them at
        # the quick resolution: no range to fit); any other key at its value nearest the reference (1.0: H)
        grid = {k: (v if k == LOAD_KEY else [x for x in v if x >= 2.0] if k == "geometry.L"
                    else [min(v, key=lambda x: abs(x - 1.0))]) for k, v in grid.items()}
    n = QUICK_N_LOADS[kind]
    if n is not None and len(grid[LOAD_KEY]) > n:
        vals = grid[LOAD_KEY]
        grid[LOAD_KEY] = [vals[i] for i in np.round(np.linspace(0, len(vals) - 1, n)).astype(int)]
    if len(grid.get("geometry.L", [])) > QUICK_N_LENGTHS:
        grid["geometry.L"] = grid["geometry.L"][:QUICK_N_LENGTHS]
    fixed = {**data.get("set", {}), **QUICK_SET[kind]}
    fixed = {k: v for k, v in fixed.items() if k not in grid}
    return {"base": str(ROOT / data["base"]), "kind": kind, "set": fixed, "grid": grid}


#: shipped kind = "shear" sweeps: no F_N, no mu_M; fit refuses them with a pointer to their analysis
#: (studies/granular_scans.py, whose quick mode tests/test_granular_scans.py runs)
SHIPPED_SHEAR = ["sweep_shear_talk.toml"]
#: shipped kind = "block3d" sweeps: analysed by studies/law_block3d.py, whose --quick pipeline (a 3D sweep through
#: frictionfem.sweep, its report and front map) tests/test_law_block3d.py runs
SHIPPED_3D = ["sweep_law_block3d.toml", "sweep_law_block3d_h20.toml", "sweep_law_block3d_wide.toml",
              "sweep_law_block3d_h10_members.toml", "sweep_law_block3d_h20_slips.toml"]
#: the 2D sweep of the 3D study's plane-strain limit: not fitted but compared point by point with the 3D
#: points (studies/law_block3d.py); tests/test_law_block3d.py checks that its committed results resume it
SHIPPED_PLANE_STRAIN = ["sweep_law_block3d_plane_strain.toml"]


def test_every_shipped_sweep_is_covered():
    """A sweep file added to models/ without a quick fit test here (or, for a shear or 3D sweep, the check
    below) fails."""
    assert sorted(SHIPPED + SHIPPED_SHEAR + SHIPPED_3D + SHIPPED_PLANE_STRAIN) == sorted(
        p.name for p in (ROOT / "models").glob("sweep_*.toml"))
    for name in SHIPPED_SHEAR:
        assert load_sweep(ROOT / "models" / name).kind == "shear"
    for name in SHIPPED_3D:
        assert load_sweep(ROOT / "models" / name).kind == "block3d"
    for name in SHIPPED_PLANE_STRAIN:
        sw = load_sweep(ROOT / "models" / name)
        assert sw.kind == "block" and all(p.config.material.viscous_form == "deviatoric3d" for p in sw.points)


def test_fit_on_a_shear_sweep_says_what_analyses_it(tmp_path):
    """No options on a kind = "shear" results.csv: exit 2 before any fit, naming the missing column and
    the study that analyses it; with explicit columns it fits."""
    W = [0.5, 1.5, 2.5, 3.5]
    write_csv_atomic(tmp_path / "results.csv", {"plate.W": W, "W": W, "F_mean": [0.1 + 0.3 * w for w in W],
                                                "status": ["ok"] * 4})
    (tmp_path / "sweep.json").write_text(json.dumps({"kind": "shear", "varied": ["plate.W"]}), encoding="utf-8")
    r = runner.invoke(app, ["fit", str(tmp_path / "results.csv")])
    assert r.exit_code == 2
    assert "kind = 'shear'" in r.output and "'F_N'" in r.output and "studies/granular_scans.py" in r.output
    assert not (tmp_path / "fit.json").exists()
    r = runner.invoke(app, ["fit", str(tmp_path / "results.csv"), "--x", "W", "--y", "F_mean", "--y0", "0",
                            "--by", "none", "--ell", "none"])
    assert r.exit_code == 0, r.output


def expected_front(rows, groups_key, x="F_N", y="mu_M_steady"):
    """The front column(s) the default must pick, recomputed from the rows: (one column for every
    group or None, the column of each group in group order)."""
    rows = [r for r in rows if r["status"] == "ok"]
    groups = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in groups_key), []).append(r)
    qualifies = {}
    for c in (c for c in FRONT_COLUMNS if c in rows[0]):
        qualifies[c] = [sum(1 for r in groups[g] if math.isfinite(r[c]) and r[c] < r["L"] / 2 and math.isfinite(r[y])
                            and r[y] - r["mu_K"] > 0 and r[x] > 0) >= 3 for g in sorted(groups)]
    for c, q in qualifies.items():
        if all(q):
            return c, [c] * len(groups)
    return None, [next((c for c, q in qualifies.items() if q[i]), None) for i in range(len(groups))]


@pytest.fixture(scope="module")
def shared_points(tmp_path_factory):
    """One points/ folder for every quick sweep: a point is keyed by the hash of its resolved config,
    so a point two sweeps share (h20's adaptive half is h40's L = 4 half here) runs once."""
    return tmp_path_factory.mktemp("points")


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in SHIPPED])
def test_fit_defaults_on_the_quick_shipped_sweep(name, tmp_path, shared_points):
    shipped = load_sweep(ROOT / "models" / name)
    q = quick_sweep(name)
    sw = sweep_from_dict(q)
    assert sw.varied == shipped.varied and sw.kind == shipped.kind
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "points").symlink_to(shared_points, target_is_directory=True)
    t0 = time.perf_counter()
    res = run_sweep(sw, jobs=1, out=tmp_path / "s", progress=False)   # in-process: no worker start-up
    t_sweep = time.perf_counter() - t0
    assert res.n_failed == 0, [r["error"] for r in res.rows if r["status"] != "ok"]
    csv = tmp_path / "s" / "results.csv"

    r = runner.invoke(app, ["fit", str(csv)])         # no options at all
    assert r.exit_code == 0, r.output
    fit = json.loads((tmp_path / "s" / "fit.json").read_text(encoding="utf-8"))
    print(f"{name}: {len(sw.points)} quick points ({res.n_skipped} done by an earlier sweep) in {t_sweep:.1f} s"
          f"\n{r.output}")

    # grouping: the varied keys other than the load
    want_by = [k for k in shipped.varied if k != LOAD_KEY and len(q["grid"][k]) > 1]   # a key at one value: no group
    assert fit["by_keys"] == want_by
    assert fit["by_choice"]["mode"] == "auto" and fit["by_choice"]["varied_source"] == "sweep.json"
    assert f"grouping: {', '.join(want_by) or 'none (one fit)'} " in r.output
    rows = read_results(csv)
    n_groups = len({tuple(rr[k] for k in want_by) for rr in rows})
    assert len(fit["groups"]) == n_groups == (2 if want_by else 1)

    # front column: named, recorded, and the right one
    want_ell, want_per_group = expected_front(rows, want_by)
    assert fit["ell"] == want_ell and fit["ell_choice"]["chosen"] == want_ell
    assert [g["range"]["front_column"] for g in fit["groups"]] == want_per_group
    assert all(want_per_group), "the quick data should let some front column qualify in every group"
    if want_ell:
        assert f"front column: {want_ell} (automatic" in r.output
    else:
        assert "front column: per group: " + ", ".join(f"{g['label']}: {c}" for g, c in
                                                      zip(fit["groups"], want_per_group)) in r.output

    for g in fit["groups"]:
        assert g["status"] == "ok", g.get("error")
        lo, hi = g["a_ci"]
        assert math.isfinite(g["a"]) and math.isfinite(lo) and math.isfinite(hi) and lo <= g["a"] <= hi
        assert g["a"] < 0, g
        assert g["n"] >= 3 and g["range"]["rule"] == f"{g['range']['front_column']} < L/2"
        if want_by:
            assert g["label"].startswith(want_by[0] + "=") and g["label"] in r.output
        assert f"a = {g['a']:.4f}" in r.output


# --------------------------------------------------------------------------- synthetic CSVs

def _rows(Ls=(4.0, 8.0), Ps=(0.002, 0.004, 0.008, 0.016, 0.032), ell_frac=0.25, extra=None):
    rows = []
    for L in Ls:
        for P in Ps:
            F = P * L
            r = {"geometry.L": L, "loading.P_ext": P, "F_N": F, "P_ext": P, "L": L, "mu_K": 0.1,
                 "mu_M_steady": 0.1 + 0.05 * F ** -0.25, "mu_M_steady_stderr": math.nan,
                 "ell_c": 0.9 * L, "ell_c_two_line": ell_frac * L, "status": "ok"}
            r.update((extra or {}).get((L, P), {}))
            rows.append(r)
    return rows


def _write(tmp_path, rows, varied=None) -> Path:
    d = tmp_path / "s"
    d.mkdir(exist_ok=True)
    cols = list(rows[0])
    write_csv_atomic(d / "results.csv", {c: [r[c] for r in rows] for c in cols})
    if varied is not None:
        (d / "sweep.json").write_text(json.dumps({"varied": varied}), encoding="utf-8")
    return d / "results.csv"


def test_front_columns_are_the_documented_ones():
    assert fit_mod.FRONT_COLUMNS == FRONT_COLUMNS


def test_header_fallback_groups_and_picks_a_qualifying_front(tmp_path):
    csv = _write(tmp_path, _rows())           # no sweep.json: varied keys from the header
    r = runner.invoke(app, ["fit", str(csv)])
    assert r.exit_code == 0, r.output
    fit = json.loads((csv.parent / "fit.json").read_text())
    assert fit["by_keys"] == ["geometry.L"] and fit["by_choice"]["varied_source"] == "the results header"
    assert fit["by_choice"]["left_out"] == {"loading.P_ext": "is the control variable x = F_N"}
    assert fit["ell"] == "ell_c_two_line"     # ell_c = 0.9 L never qualifies
    assert [g["group"] for g in fit["groups"]] == [4.0, 8.0]
    for g in fit["groups"]:
        assert g["a"] == pytest.approx(-0.25, abs=1e-9) and g["n"] == 5
    # --by / --ell stay overrides
    r = runner.invoke(app, ["fit", str(csv), "--by", "none", "--ell", "ell_c_two_line"])
    assert r.exit_code == 0, r.output
    fit = json.loads((csv.parent / "fit.json").read_text())
    assert fit["by_keys"] == [] and len(fit["groups"]) == 1 and fit["ell_choice"]["mode"] == "explicit"
    assert "grouping: none (one fit) (--by)" in r.output


def test_companion_key_is_not_a_group():
    # a size sweep: x = L, oned.n_nodes scaled with L -> one point per n_nodes value: no grouping
    rows = [{"geometry.L": L, "oned.n_nodes": int(L * 10) + 1, "F_N": 0.01 * L, "L": L, "mu_K": 0.1,
             "mu_M_steady": 0.1 + 0.05 * L ** -0.3, "ell_c": 0.2 * L, "status": "ok"} for L in (2.0, 4.0, 8.0)]
    fit = fit_rows(rows, x="L", n_boot=50)
    assert fit["by_keys"] == [] and set(fit["by_choice"]["left_out"]) == {"geometry.L", "oned.n_nodes"}
    assert fit["groups"][0]["status"] == "ok" and fit["groups"][0]["a"] == pytest.approx(-0.3, abs=1e-9)


def test_two_varied_keys_besides_x_group_together():
    rows = _rows()
    for r in rows:
        r["solver.resolve_fronts"] = 1.0
    rows += [dict(r, **{"solver.resolve_fronts": 0.0}) for r in rows]
    fit = fit_rows(rows, n_boot=50)
    assert fit["by_keys"] == ["geometry.L", "solver.resolve_fronts"] and len(fit["groups"]) == 4
    assert fit["groups"][0]["label"] == "geometry.L=4, solver.resolve_fronts=0"
    assert all(g["status"] == "ok" for g in fit["groups"])


def test_nothing_qualifies_fits_every_point_and_says_so(tmp_path):
    csv = _write(tmp_path, _rows(ell_frac=0.9), varied=["geometry.L", "loading.P_ext"])
    r = runner.invoke(app, ["fit", str(csv)])
    assert r.exit_code == 0, r.output
    fit = json.loads((csv.parent / "fit.json").read_text())
    assert fit["ell"] is None and "every point is fitted" in fit["ell_choice"]["reason"]
    assert "front column: none: every point fitted" in r.output
    for g in fit["groups"]:
        assert g["status"] == "ok" and g["n"] == 5 and g["range"]["rule"].startswith("all points")


def test_genuinely_impossible_fit_exits_1_naming_why(tmp_path):
    # y - y0 > 0 at two points only in each group (the others at or below mu_K)
    low = {(L, P): {"mu_M_steady": 0.09} for L in (4.0, 8.0) for P in (0.008, 0.016, 0.032)}
    csv = _write(tmp_path, _rows(extra=low), varied=["geometry.L", "loading.P_ext"])
    r = runner.invoke(app, ["fit", str(csv)])
    assert r.exit_code == 1
    assert "only 2 point(s)" in r.output and "mu_M_steady - y0 > 0" in r.output and "a fit needs 3" in r.output


@pytest.mark.parametrize("opt, value", [("--x", "FN"), ("--y", "mu_M"), ("--by", "geometry.H"),
                                        ("--by", "geometry.L,nope"), ("--ell", "ell_two")])
def test_unknown_column_names_the_option_and_lists_columns(tmp_path, opt, value):
    csv = _write(tmp_path, _rows(), varied=["geometry.L", "loading.P_ext"])
    r = runner.invoke(app, ["fit", str(csv), opt, value])
    assert r.exit_code == 2
    assert f"{opt}: unknown column" in r.output and "available columns: geometry.L, loading.P_ext, F_N" in r.output
    assert not (csv.parent / "fit.json").exists()          # refused before any fit


def test_front_column_per_group_when_none_fits_every_group(tmp_path):
    # L = 4: only ell_c_two_line is short; L = 8: only ell_c_theory (and ell_c_two_line at 2 points)
    rows = _rows()
    for r in rows:
        r["ell_c_theory"] = 0.2 * r["L"] if r["L"] == 8.0 else math.nan
        if r["L"] == 8.0 and r["P_ext"] > 0.005:
            r["ell_c_two_line"] = 0.9 * r["L"]
    csv = _write(tmp_path, rows, varied=["geometry.L", "loading.P_ext"])
    r = runner.invoke(app, ["fit", str(csv)])
    assert r.exit_code == 0, r.output
    fit = json.loads((csv.parent / "fit.json").read_text())
    assert fit["ell"] is None and fit["ell_choice"]["per_group"] == ["ell_c_two_line", "ell_c_theory"]
    assert "front column: per group: geometry.L=4: ell_c_two_line, geometry.L=8: ell_c_theory" in r.output
    assert [g["range"]["rule"] for g in fit["groups"]] == ["ell_c_two_line < L/2", "ell_c_theory < L/2"]
    assert [g["n"] for g in fit["groups"]] == [5, 5]
