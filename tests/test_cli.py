"""End to end through the command line, as a user runs it."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from typer.testing import CliRunner

from frictionfem.cli import app

MODEL = "models/otsuki2013_2d.toml"
SMALL = ["--set", "geometry.L=1", "--set", "mesh.element_size=0.125", "--set", "loading.n_slip_events=1",
         "--set", "loading.V=1e-4", "--set", "loading.ramp_time=5", "--set", "loading.preload_time=5",
         "--set", "output.vtk_interval=20"]

runner = CliRunner()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    res = runner.invoke(app, ["run", MODEL, *SMALL, "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    return out


def test_run_folder_contents(run_dir):
    for name in ("config.toml", "summary.json", "history.csv", "interface.npz", "fields.pvd",
                 "plots/ratio_vs_U.png", "plots/front_vs_ratio.png", "plots/slip_rate_xt.png"):
        assert (run_dir / name).is_file(), name
    s = json.loads((run_dir / "summary.json").read_text())
    for key in ("mu_M", "mu_M_first", "mu_M_steady", "ell_c", "precursors", "n_slip_events", "F_N",
                "energy", "n_steps", "wall_time_s", "integrator"):
        assert key in s, key
    assert s["n_slip_events"] == 1
    assert s["F_N"] == pytest.approx(0.006 * 1.0)
    for key in ("work_in", "elastic", "kinetic", "viscous", "friction", "residual_rel"):
        assert key in s["energy"]
    # rupture fronts per event: the bulk slip is there, nucleating on the base, and its
    # speed class agrees with its largest speed against the material's wave speeds
    fr = s["fronts"]
    c = fr["wave_speeds"]
    assert 0 < c["c_R"] < c["c_s"] < c["c_p"]
    bulk = [e for e in fr["events"] if e["kind"] == "bulk"]
    assert len(bulk) == 1 and 0.0 <= bulk[0]["nucleation_x"] <= 1.0 and bulk[0]["direction"] in ("+x", "-x")
    assert (bulk[0]["class"] == "supersonic") == (bulk[0]["max_speed"] >= c["c_p"])
    # resolved config carries the overrides and every default
    import tomllib
    cfg = tomllib.loads((run_dir / "config.toml").read_text())
    assert cfg["geometry"]["L"] == 1.0 and cfg["geometry"]["h"] == pytest.approx(0.1)
    assert cfg["solver"]["integrator"] == "implicit"
    # history columns
    h = np.genfromtxt(run_dir / "history.csv", delimiter=",", names=True)
    for col in ("t", "U", "F_T", "F_N", "ratio", "ell", "n_stuck"):
        assert col in h.dtype.names
    assert np.all(np.diff(h["t"]) > 0)
    # interface x-t arrays line up
    z = np.load(run_dir / "interface.npz")
    nt = z["t"].size
    for k in ("slip", "slip_rate", "tau", "p", "stuck"):
        assert z[k].shape == (nt, z["x"].size)
    # the pvd points at existing vtu files with 3-component displacement
    root = ET.parse(run_dir / "fields.pvd").getroot()
    files = [d.get("file") for d in root.iter("DataSet")]
    assert len(files) >= 2
    import meshio
    m = meshio.read(run_dir / files[-1])
    assert m.point_data["displacement"].shape[1] == 3
    assert "von_mises" in m.point_data and "base_stuck" in m.point_data


def test_existing_run_folder_refused(run_dir):
    before = (run_dir / "summary.json").read_bytes()
    res = runner.invoke(app, ["run", MODEL, *SMALL, "--out", str(run_dir), "--quiet"])
    assert res.exit_code == 2
    assert "--force" in res.output
    assert (run_dir / "summary.json").read_bytes() == before


@pytest.mark.parametrize("bad, key", [
    ("friction.mu_K=0.5", "friction.mu_K"),
    ("material.nu=0.5", "material.nu"),
    ("geometry.h=2", "geometry.h"),
    ("loading.P_ext=-1", "loading.P_ext"),
    ("mesh.element_size=0.5", "mesh.element_size"),
    ("solver.integrator=rk4", "solver.integrator"),
    ("loading.Pext=0.1", "loading.Pext"),
])
def test_bad_override_refused_before_compute(tmp_path, bad, key):
    out = tmp_path / "never"
    res = runner.invoke(app, ["run", MODEL, "--set", bad, "--out", str(out), "--quiet"])
    assert res.exit_code == 2
    assert key in res.output
    assert not out.exists()


def test_keys_documents_every_key():
    from frictionfem.block.config import schema
    res = runner.invoke(app, ["keys"])
    assert res.exit_code == 0
    for key in schema():
        assert key in res.output


@pytest.mark.parametrize("model, doc", [("block", "config_keys.md"), ("oned", "config_keys_oned.md"),
                                        ("gw", "config_keys_gw.md"), ("impact", "config_keys_impact.md"),
                                        ("shear", "config_keys_shear.md"), ("block3d", "config_keys_block3d.md")])
def test_config_key_docs_are_current(model, doc):
    """docs/config_keys*.md document every key exactly as `frictionfem keys --model` prints it."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / doc).read_text()
    res = runner.invoke(app, ["keys", "--model", model])
    assert res.exit_code == 0
    assert text == res.output


def test_oned_command_through_the_cli(tmp_path):
    out = tmp_path / "oned"
    res = runner.invoke(app, ["oned", "models/oned_otsuki2013.toml", "--set", "oned.n_nodes=41",
                              "--set", "loading.n_slip_events=1", "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    for key in ("mu_M", "mu_M_first", "ell_c", "precursors", "n_slip_events", "F_N", "ell_c_theory", "mu_M_theory"):
        assert key in s, key
    assert 0.1 <= s["mu_M_first"] <= 0.38 + 1e-9


def test_a_fixed_step_too_long_for_the_base_solve_stops_naming_the_step(tmp_path):
    """solver.adaptive = false cannot halve a step: when the stick/slip solve fails at the fixed step
    (Δt = 2 locks the active set in a two-cycle at the first slip) the run stops with exit code 3 and a
    message that names solver.dt_max, not solver.dt_min (which a fixed-step run never uses)."""
    res = runner.invoke(app, ["run", MODEL, "--set", "geometry.L=2", "--set", "mesh.element_size=0.2",
                              "--set", "solver.adaptive=false", "--set", "solver.dt_max=2.0",
                              "--set", "loading.n_slip_events=1", "--set", "output.vtk=false",
                              "--set", "output.plots=false", "--out", str(tmp_path / "run"), "--quiet"])
    assert res.exit_code == 3, res.output
    msg = " ".join(res.output.split())
    assert "fixed step solver.dt_max = 2" in msg and "lower solver.dt_max" in msg and "dt_min" not in msg
