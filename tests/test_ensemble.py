"""Ensembles of the block: ``frictionfem run --ensemble N`` and ``ensemble = N`` in a sweep.

N copies of one run, member i with its top pressure per node multiplied by (1 + EPS·ξ_i),
ξ ~ N(0, 1) from default_rng(seed + i).  Checked: one member at EPS = 0 is the plain run, bit for
bit; members at EPS = 1e-6 differ, by tiny amounts; the statistics in ensemble.json are those of the
members' own summary.json files (recomputed here with the statistics module); bad input is refused
before anything runs, naming the option and its range; a sweep of ensembles writes the means and
their standard errors and resumes without redoing finished members.
"""

from __future__ import annotations

import csv
import json
import math
import statistics
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from frictionfem.block.config import load_config
from frictionfem.block.operators import build_operators
from frictionfem.block.run import perturb_top_load, simulate, simulate_ensemble
from frictionfem.cli import app
from frictionfem.schema import ConfigError
from frictionfem.sweep import read_results, run_sweep, sweep_from_dict

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "otsuki2013_2d.toml"
TINY = {"geometry.L": 2.0, "mesh.element_size": 0.125, "loading.n_slip_events": 2, "loading.V": 1e-4,
        "loading.ramp_time": 5.0, "loading.preload_time": 5.0, "output.vtk": False, "output.plots": False}
TINY_SETS = [f"{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in TINY.items()]
runner = CliRunner()


def tiny_cfg():
    return load_config(MODEL, TINY_SETS)


def members(out: Path, n: int) -> list[dict]:
    return [json.loads((out / f"member_{i:03d}" / "summary.json").read_text()) for i in range(n)]


@pytest.fixture(scope="module")
def ens3(tmp_path_factory):
    """A 3-member ensemble at the default EPS = 1e-6, seed 5."""
    out = tmp_path_factory.mktemp("ens") / "e3"
    ens = simulate_ensemble(tiny_cfg(), 3, out=out, perturbation=1e-6, seed=5)
    return out, ens


# --------------------------------------------------------------------------- the perturbation

def test_perturb_top_load_is_the_documented_one():
    cfg = tiny_cfg()
    ops = build_operators(cfg)
    f0 = ops.f_top.copy()
    rec = perturb_top_load(ops, 1e-3, 7)
    top = np.flatnonzero(f0)
    assert top.size == rec["n_nodes"] == int(round(cfg.geometry.L / cfg.mesh.element_size)) + 1  # one per top node
    assert np.array_equal(np.flatnonzero(ops.f_top), top)               # only the top nodes carry a load
    xi = np.random.default_rng(7).standard_normal(top.size)
    np.testing.assert_allclose(ops.f_top[top] / f0[top] - 1.0, 1e-3 * xi, rtol=1e-9, atol=1e-15)
    assert np.std(ops.f_top[top] / f0[top] - 1.0) > 1e-4                # it did change
    ops2 = build_operators(cfg)
    perturb_top_load(ops2, 0.0, 7)
    assert np.array_equal(ops2.f_top, f0)                               # EPS = 0: bit-identical


# --------------------------------------------------------------------------- members and statistics

def test_one_member_at_zero_perturbation_is_the_plain_run(tmp_path):
    cfg = tiny_cfg()
    plain = simulate(cfg, out=tmp_path / "plain")
    ens = simulate_ensemble(cfg, 1, out=tmp_path / "ens", perturbation=0.0, seed=3)
    m = tmp_path / "ens" / "member_000"
    s_plain = json.loads((tmp_path / "plain" / "summary.json").read_text())
    s_mem = json.loads((m / "summary.json").read_text())
    assert s_mem["perturbation"]["eps"] == 0.0 and "perturbation" not in s_plain
    for k in ("mu_M", "mu_M_first", "mu_M_steady", "t_at_mu_M", "U_at_mu_M", "n_steps", "n_slip_events",
              "precursors", "events", "energy", "ell_c", "ell_c_two_line", "fronts"):
        assert s_mem[k] == s_plain[k], k                                # exactly, not approximately
    h_plain = np.genfromtxt(tmp_path / "plain" / "history.csv", delimiter=",", names=True)
    h_mem = np.genfromtxt(m / "history.csv", delimiter=",", names=True)
    for c in h_plain.dtype.names:
        if c != "wall":
            assert np.array_equal(h_plain[c], h_mem[c], equal_nan=True), c
    with np.load(tmp_path / "plain" / "interface.npz") as a, np.load(m / "interface.npz") as b:
        for k in a.files:
            assert np.array_equal(a[k], b[k]), k
    assert ens["stats"]["mu_M_first"]["mean"] == plain.summary["mu_M_first"]
    assert math.isnan(ens["stats"]["mu_M_first"]["std"])               # one member: no spread
    assert (tmp_path / "ens" / "config.toml").read_text() == cfg.to_toml()


def test_members_differ_by_tiny_nonzero_amounts(ens3):
    out, ens = ens3
    s = members(out, 3)
    assert [m["perturbation"]["seed"] for m in s] == [5, 6, 7]
    first = [m["mu_M_first"] for m in s]
    steady = [m["mu_M_steady"] for m in s]
    for vals in (first, steady):
        assert len(set(vals)) == 3                                      # every member differs ...
        assert max(vals) - min(vals) < 1e-4 * abs(statistics.mean(vals))  # ... by a tiny amount
    assert all(m["n_slip_events"] == 2 for m in s)


def test_statistics_are_those_of_the_member_summaries(ens3):
    out, ens = ens3
    s = members(out, 3)
    on_disk = json.loads((out / "ensemble.json").read_text())
    for q, vals in (("mu_M_first", [m["mu_M_first"] for m in s]),
                    ("mu_M_steady", [m["mu_M_steady"] for m in s]),
                    ("n_slip_events", [m["n_slip_events"] for m in s]),
                    ("t_at_mu_M_first", [m["t_at_mu_M"][0] for m in s])):
        st = on_disk["stats"][q]
        assert st["n"] == 3
        assert st["mean"] == pytest.approx(statistics.fmean(vals), rel=1e-13, abs=1e-15), q
        sd = statistics.stdev(vals)
        if sd == 0.0:
            assert st["std"] == 0.0 and st["sem"] == 0.0, q
        else:
            assert st["std"] == pytest.approx(sd, rel=1e-9), q
            assert st["sem"] == pytest.approx(sd / math.sqrt(3), rel=1e-9), q
        assert (st["min"], st["max"]) == (min(vals), max(vals)), q
    assert on_disk["stats"]["mu_M_first"]["std"] > 0.0
    with open(out / "ensemble.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["mu_M_first"]) for r in rows] == [m["mu_M_first"] for m in s]
    assert [r["run_dir"] for r in rows] == [str(out / f"member_{i:03d}") for i in range(3)]
    assert on_disk["perturbation"] == 1e-6 and "top pressure per node" in on_disk["perturbed"]
    assert not list(out.glob(".tmp-*"))                                 # atomic writes leave nothing behind


def test_parallel_members_equal_sequential_ones(ens3):
    """jobs = 2 (joblib processes, no folder) gives the same members as the sequential fixture run."""
    out, ens = ens3
    par = simulate_ensemble(tiny_cfg(), 2, out=None, perturbation=1e-6, seed=5, jobs=2)
    for q in ("mu_M_first", "mu_M_steady", "t_at_mu_M_first", "n_slip_events"):
        assert [m[q] for m in par["members"]] == [m[q] for m in ens["members"][:2]], q


# --------------------------------------------------------------------------- the command line

@pytest.mark.parametrize("args, needle", [
    (["--ensemble", "0"], "--ensemble = 0 is out of range; allowed: an integer 1 <= --ensemble <= 10000"),
    (["--ensemble", "-2"], "--ensemble = -2 is out of range"),
    (["--ensemble", "2", "--perturbation", "-1e-9"], "--perturbation = -1e-09 is out of range; allowed: 0 <= "
                                                     "--perturbation < 0.01"),
    (["--ensemble", "2", "--perturbation", "0.01"], "--perturbation = 0.01 is out of range"),
    (["--ensemble", "2", "--seed", "-1"], "--seed = -1 is out of range; allowed: an integer >= 0"),
    (["--perturbation", "1e-6"], "--perturbation, --seed and --jobs apply only to an ensemble; give --ensemble N"),
    (["--jobs", "2"], "--perturbation, --seed and --jobs apply only to an ensemble"),
    (["--ensemble", "2", "--jobs", "0"], "--jobs = 0 is out of range; allowed: an integer >= 1"),
])
def test_bad_ensemble_options_are_refused_before_any_compute(tmp_path, args, needle):
    out = tmp_path / "never"
    res = runner.invoke(app, ["run", str(MODEL), "--out", str(out), "--quiet", *args])
    assert res.exit_code == 2
    assert needle in res.output
    assert not out.exists()


def test_cli_ensemble_writes_members_and_never_overwrites_silently(tmp_path):
    out = tmp_path / "e"
    sets = [a for s in TINY_SETS for a in ("--set", s)]
    res = runner.invoke(app, ["run", str(MODEL), *sets, "--out", str(out), "--quiet", "--ensemble", "2",
                              "--seed", "11"])
    assert res.exit_code == 0, res.output
    assert "mu_M_first:  mean" in res.output and "sem" in res.output
    e = json.loads((out / "ensemble.json").read_text())
    assert e["n"] == 2 and e["seed"] == 11 and e["perturbation"] == 1e-6
    assert [m["perturbation"]["seed"] for m in members(out, 2)] == [11, 12]
    before = (out / "ensemble.json").stat().st_mtime_ns
    res = runner.invoke(app, ["run", str(MODEL), *sets, "--out", str(out), "--quiet", "--ensemble", "2"])
    assert res.exit_code == 2 and "already exists and is not empty" in res.output
    assert (out / "ensemble.json").stat().st_mtime_ns == before


# --------------------------------------------------------------------------- sweeps of ensembles

def _sweep(loads=(0.006, 0.012), **extra):
    d = {"base": str(MODEL), "kind": "block", "set": {k: v for k, v in TINY.items() if k != "loading.P_ext"},
         "grid": {"loading.P_ext": list(loads)}}
    d.update(extra)
    return d


@pytest.mark.parametrize("extra, needle", [
    ({"ensemble": 0}, "ensemble = 0 is out of range; allowed: an integer 1 <= ensemble <= 10000"),
    ({"ensemble": 2.5}, "ensemble = 2.5 is out of range"),
    ({"ensemble": True}, "ensemble = True is out of range"),
    ({"ensemble": 2, "perturbation": 0.05}, "perturbation = 0.05 is out of range; allowed: 0 <= perturbation < 0.01"),
    ({"ensemble": 2, "perturbation": -1.0}, "perturbation = -1.0 is out of range"),
    ({"ensemble": 2, "ensemble_seed": -4}, "ensemble_seed = -4 is out of range"),
    ({"perturbation": 1e-6}, "'perturbation' given without 'ensemble'"),
    ({"ensemble": 2, "kind": "oned", "base": str(ROOT / "models" / "oned_otsuki2013.toml"),
      "set": {"loading.n_slip_events": 1}}, "'ensemble' is only for kind = 'block'"),
])
def test_bad_sweep_ensemble_keys_are_refused(extra, needle):
    with pytest.raises(ConfigError) as e:
        sweep_from_dict(_sweep(**extra))
    assert needle in str(e.value)


def test_sweep_of_ensembles_means_sems_and_resume(tmp_path):
    assert {p.hash for p in sweep_from_dict(_sweep(ensemble=2)).points}.isdisjoint(
        p.hash for p in sweep_from_dict(_sweep()).points)                # the ensemble is in the hash
    assert {p.hash for p in sweep_from_dict(_sweep(ensemble=2)).points}.isdisjoint(
        p.hash for p in sweep_from_dict(_sweep(ensemble=2, ensemble_seed=1)).points)
    sw = sweep_from_dict(_sweep(loads=(0.012,), ensemble=2, perturbation=1e-6, ensemble_seed=1))
    res = run_sweep(sw, out=tmp_path / "s", progress=False)
    assert (res.n_ok, res.n_failed, res.n_run) == (1, 0, 1)
    rows = read_results(tmp_path / "s" / "results.csv")
    for r in rows:
        rd = Path(r["run_dir"])
        s = members(rd, 2)
        first = [m["mu_M_first"] for m in s]
        steady = [m["mu_M_steady"] for m in s]
        assert r["ensemble_n"] == 2 and r["perturbation"] == 1e-6
        assert [(m["perturbation"]["eps"], m["perturbation"]["seed"]) for m in s] == [(1e-6, 1), (1e-6, 2)]
        assert r["mu_M_first"] == r["mu_M_first_mean"] == pytest.approx(statistics.fmean(first), rel=1e-13)
        assert r["mu_M_steady"] == r["mu_M_steady_mean"] == pytest.approx(statistics.fmean(steady), rel=1e-13)
        assert r["mu_M_first_sem"] == pytest.approx(statistics.stdev(first) / math.sqrt(2), rel=1e-9)
        assert r["mu_M_steady_sem"] == pytest.approx(statistics.stdev(steady) / math.sqrt(2), rel=1e-9)
        assert 0.0 < r["mu_M_first_sem"] < 1e-5
        assert r["F_N"] == pytest.approx(r["loading.P_ext"] * 2.0) and r["status"] == "ok"
    # rerun: nothing to do
    kept = Path(rows[0]["run_dir"]) / "member_001" / "summary.json"
    mtime = kept.stat().st_mtime_ns
    res = run_sweep(sw, out=tmp_path / "s", progress=False)
    assert (res.n_run, res.n_skipped) == (0, 1)
    # an interrupted ensemble (no ensemble.json, one member unfinished) reruns only the unfinished member
    # (member_001 keeps its file: not rerun)
    (Path(rows[0]["run_dir"]) / "ensemble.json").unlink()
    redo = Path(rows[0]["run_dir"]) / "member_000" / "summary.json"
    redo.unlink()
    res = run_sweep(sw, out=tmp_path / "s", progress=False)
    assert (res.n_run, res.n_skipped, res.n_ok) == (1, 0, 1)
    assert kept.stat().st_mtime_ns == mtime and redo.is_file()
    again = read_results(tmp_path / "s" / "results.csv")
    assert again[0]["mu_M_first_mean"] == rows[0]["mu_M_first_mean"]    # the same member rerun, the same values
