"""The block's mesh graded in z (``mesh.z_growth`` > 1): exact solutions and invariants that a
wrong node placement, connectivity or load vector would break."""

from __future__ import annotations

import numpy as np
import pytest

from frictionfem.block.config import validate
from frictionfem.block.operators import build_operators, z_nodes
from frictionfem.block.steppers import ImplicitStepper, Loading
from frictionfem.schema import ConfigError

GRADED = {"z_growth": 1.25, "z_fine": 0.3, "max_aspect": 6.0}


def test_z_nodes_uniform_is_linspace():
    assert np.array_equal(z_nodes(1.0, 0.05), np.linspace(0.0, 1.0, 21))
    assert np.array_equal(z_nodes(1.0, 0.05, 0.3, 1.0, 8.0), np.linspace(0.0, 1.0, 21))


@pytest.mark.parametrize("es, z_fine, growth, aspect", [(0.05, 0.3, 1.2, 8.0), (0.025, 0.2, 1.3, 8.0),
                                                        (0.025, 0.5, 1.1, 4.0), (0.1, 0.3, 1.5, 8.0)])
def test_z_nodes_graded(es, z_fine, growth, aspect):
    z = z_nodes(1.0, es, z_fine, growth, aspect)
    dz = np.diff(z)
    assert z[0] == 0.0 and z[-1] == 1.0 and np.all(dz > 0)
    n0 = int(round(z_fine / es))
    h0 = z_fine / n0
    assert np.allclose(dz[:n0], h0, rtol=1e-12, atol=0)               # the uniform base layer
    assert np.isclose(z[n0], z_fine)
    up = dz[n0:]
    # above the layer: heights grow by the factor until the cap, all rows rescaled together
    ratio = up[1:] / up[:-1]
    assert np.all((np.isclose(ratio, growth)) | (np.isclose(ratio, 1.0)) | (ratio < growth))
    assert np.all(ratio >= 1.0 - 1e-12)
    assert up.min() >= h0 * (1.0 - 1e-12)                               # never finer than the layer
    assert up.max() <= 1.5 * aspect * h0                                 # the cap, up to the rescaling
    assert z.size - 1 < int(round(1.0 / es))                             # fewer rows than uniform


# the exact uniform-pressure solution on the graded mesh (a patch test of the grading) is
# tests/test_block.py::test_uniform_pressure_frictionless_base_is_exact[graded]


def test_graded_mesh_keeps_the_base_the_rod_the_mass_and_the_load():
    """Same base nodes, tributary lengths, rod DOF count and front step as the uniform mesh of the
    same element size; total mass ρLH and total top load −L are kept."""
    base = {"geometry": {"L": 4.0, "H": 1.0}, "mesh": {"element_size": 0.05}}
    graded = {"geometry": {"L": 4.0, "H": 1.0}, "mesh": {"element_size": 0.05, **GRADED}}
    ou, og = build_operators(validate(base)), build_operators(validate(graded))
    assert og.ndof < 0.75 * ou.ndof
    assert np.array_equal(ou.base_xcoord, og.base_xcoord)
    assert np.allclose(ou.trib, og.trib, rtol=1e-13)
    assert ou.rod_x.size == og.rod_x.size
    rod_z = [np.sort(o.mesh.p[1, np.flatnonzero(np.isin(o.x_dofs, o.rod_x))]) for o in (ou, og)]
    assert np.allclose(rod_z[0], rod_z[1], rtol=0, atol=1e-12)          # the rod pushes the same nodes
    for o in (ou, og):
        assert np.isclose(o.m.sum() / 2.0, 4.0, rtol=1e-12)              # ρ L H per direction
        assert np.isclose(o.f_top.sum(), -4.0, rtol=1e-12)
    cu, cg = validate(base), validate(graded)
    su = ImplicitStepper(ou, cu, Loading.from_config(cu))
    sg = ImplicitStepper(og, cg, Loading.from_config(cg))
    assert sg.dt_front == pytest.approx(su.dt_front, rel=1e-12)


def test_graded_mesh_refuses_a_base_layer_below_the_rod():
    with pytest.raises(ConfigError, match=r"mesh\.z_fine"):
        validate({"mesh": {"z_growth": 1.2, "z_fine": 0.1}})          # h + rod_band = 0.15
    with pytest.raises(ConfigError, match=r"mesh\.z_growth"):
        validate({"mesh": {"z_growth": 2.0}})
    validate({"mesh": {"z_fine": 0.1}})                                  # uniform: z_fine unused
