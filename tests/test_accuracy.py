"""solver.accuracy: the rule of "converged" by element size, "survey", explicit keys winning, and
bad values refused before anything runs."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from frictionfem import load_config, simulate
from frictionfem.block import accuracy
from frictionfem.block.operators import build_operators
from frictionfem.schema import ConfigError

MODEL = "models/otsuki2013_2d.toml"


def cfg_of(*sets):
    return load_config(MODEL, ["output.vtk=false", "output.plots=false", *sets])


@pytest.mark.parametrize("es, dt_max, front_steps, z_growth", [
    (0.1, 2.0, None, 1.0),         # H/10: the adaptive controller alone
    (0.0625, 0.03, None, 1.0),     # between H/10 and H/20: the H/20 row
    (0.05, 0.03, None, 1.0),       # H/20: a cap in time units
    (0.025, 2.0, 5.0, 1.3),        # H/40: 5 dt_front on the graded mesh
    (0.0125, 2.0, 5.0, 1.3),       # finer: the last row
])
def test_converged_follows_the_rule_by_element_size(es, dt_max, front_steps, z_growth):
    eff = accuracy.resolve(cfg_of(f"mesh.element_size={es}"))
    assert eff.solver.dt_max == dt_max
    assert eff.solver.front_steps == front_steps
    assert eff.mesh.z_growth == z_growth
    if z_growth > 1.0:
        assert (eff.mesh.z_fine, eff.mesh.max_aspect) == (0.2, 8.0)


def test_survey_is_the_adaptive_controller_on_the_mesh_as_given():
    for es in (0.1, 0.05, 0.025):
        eff = accuracy.resolve(cfg_of(f"mesh.element_size={es}", "solver.accuracy=survey"))
        assert (eff.solver.dt_max, eff.solver.front_steps, eff.mesh.z_growth) == (2.0, None, 1.0)


def test_resolve_is_idempotent_and_explicit_keys_win():
    for sets in ([], ["mesh.element_size=0.05"], ["mesh.element_size=0.1"]):
        eff = accuracy.resolve(cfg_of(*sets))
        assert accuracy.resolve(eff) == eff
    # front_steps given: it replaces the rule's cap; z_growth given: the mesh as given
    eff = accuracy.resolve(cfg_of("solver.front_steps=0.5", "mesh.z_growth=1.0"))
    assert eff.solver.front_steps == 0.5 and eff.mesh.z_growth == 1.0
    # a tighter dt_max is kept, a looser one capped
    assert accuracy.resolve(cfg_of("mesh.element_size=0.05", "solver.dt_max=0.01")).solver.dt_max == 0.01
    assert accuracy.resolve(cfg_of("mesh.element_size=0.05", "solver.dt_max=0.5")).solver.dt_max == 0.03
    # a rod above the default base layer: the layer grows to hold it
    eff = accuracy.resolve(cfg_of("geometry.h=0.3"))
    assert eff.mesh.z_fine == pytest.approx(0.35)
    # the explicit scheme's step is set by stability: nothing changes
    eff = accuracy.resolve(cfg_of("solver.integrator=explicit"))
    assert (eff.solver.front_steps, eff.mesh.z_growth) == (None, 1.0)


def test_the_default_h40_mesh_is_graded_and_keeps_the_base():
    """The converged default at H/40 builds the graded mesh: fewer DOFs, the same base nodes."""
    conv = build_operators(cfg_of("geometry.L=1"))
    unif = build_operators(cfg_of("geometry.L=1", "mesh.z_growth=1.0"))
    assert conv.ndof < 0.6 * unif.ndof
    assert np.array_equal(conv.base_xcoord, unif.base_xcoord)
    cfg = cfg_of("geometry.L=1")
    line = accuracy.describe(cfg, accuracy.resolve(cfg))
    assert "H/40 row" in line and "graded" in line and "5 dt_front" in line


def test_converged_caps_every_step_at_h20():
    """Under the default at H/20 no step exceeds 0.03; under survey they do."""
    base = ["geometry.L=1", "mesh.element_size=0.05", "loading.n_slip_events=1"]
    conv = simulate(cfg_of(*base))
    surv = simulate(cfg_of(*base, "solver.accuracy=survey"))
    assert conv.history["dt"].max() <= 0.03 * (1 + 1e-12)
    assert surv.history["dt"].max() > 0.03
    assert conv.summary["accuracy"]["setting"] == "converged"
    assert surv.summary["accuracy"]["setting"] == "survey"
    assert conv.summary["n_steps"] > surv.summary["n_steps"]


@pytest.mark.parametrize("key, value, words", [
    ("solver.accuracy", "'fast'", 'one of "converged", "survey"'),
    ("solver.front_steps", "0", "0 < front_steps <= 64"),
    ("solver.front_steps", "-1", "0 < front_steps <= 64"),
])
def test_bad_accuracy_keys_are_refused_naming_the_key(key, value, words):
    with pytest.raises(ConfigError) as e:
        load_config(MODEL, [f"{key}={value}"])
    assert key in str(e.value) and words in str(e.value)
    from frictionfem.cli import app
    r = CliRunner().invoke(app, ["run", MODEL, "--set", f"{key}={value}", "--out", "/nonexistent/never"])
    assert r.exit_code == 2 and key in r.output


def test_the_run_says_which_accuracy_ran_first(tmp_path):
    from frictionfem.cli import app
    sets = ["--set", "geometry.L=1", "--set", "mesh.element_size=0.1", "--set", "loading.n_slip_events=1",
            "--set", "output.vtk=false", "--set", "output.plots=false", "--quiet"]
    r = CliRunner().invoke(app, ["run", MODEL, *sets, "--out", str(tmp_path / "a")])
    assert r.exit_code == 0, r.output
    assert r.output.splitlines()[0].startswith("accuracy: converged (H/10 row")
    r = CliRunner().invoke(app, ["run", MODEL, *sets, "--set", "solver.accuracy=survey", "--out", str(tmp_path / "b")])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    assert lines[0].startswith("accuracy: survey")
    assert "measured bias" in lines[-1]


def test_the_3d_block_takes_the_same_rule_without_a_graded_mesh():
    """The 3D block has no graded mesh: its steps follow the rule's rows, and the line it prints
    says so (no grading mentioned)."""
    from frictionfem.block3d.config import load_config as load3d
    base = ["output.vtk=false", "output.plots=false"]
    c20 = load3d("models/iwashita2023_3d.toml", base + ["mesh.element_size=0.05"])
    assert accuracy.resolve(c20).solver.dt_max == 0.03
    c40 = load3d("models/iwashita2023_3d.toml", base + ["mesh.element_size=0.025"])
    eff = accuracy.resolve(c40)
    assert eff.solver.front_steps == 5.0 and not hasattr(eff.mesh, "z_growth")
    line = accuracy.describe(c40, eff)
    assert line.startswith("accuracy: converged (H/40 row") and "graded" not in line
    survey = load3d("models/iwashita2023_3d.toml", base + ["solver.accuracy=survey"])
    assert accuracy.resolve(survey).solver.dt_max == survey.solver.dt_max
