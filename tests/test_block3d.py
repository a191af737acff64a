"""The 3D block (frictionfem.block3d): operators, the vector base solve, limits and the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from frictionfem import friction
from frictionfem.block.interface import solve_contact_interface
from frictionfem.block3d.config import ConfigError, validate
from frictionfem.block3d.interface import solve_vector_interface
from frictionfem.block3d.operators import build_operators, cell_stress
from frictionfem.block3d.run import simulate

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "iwashita2023_3d.toml"

# a fast loading programme shared by the dynamic tests
FAST = {"loading": {"preload_time": 5.0, "ramp_time": 5.0, "V": 1e-4, "n_slip_events": 1},
        "output": {"vtk": False, "plots": False}}


def _cfg(**sections):
    raw = {"meta": {"model": "block3d"}, **{k: dict(v) for k, v in FAST.items()}}
    for sec, vals in sections.items():
        raw.setdefault(sec, {}).update(vals)
    return validate(raw)


# ----------------------------------------------------------------------------- operators
def test_patch_uniform_pressure_on_a_frictionless_base():
    """A unit-cube block under top pressure P on a frictionless bilateral base: uniaxial stress,
    σ_zz = −P and the other components 0 at every quadrature point, u linear (u_z = −P z/E,
    u_x = ν P x/E, u_y = ν P y/E)."""
    cfg = _cfg(geometry={"L": 1.0, "W": 1.5, "H": 1.0, "h": 0.5}, mesh={"element_size": 0.5}, material={"nu": 0.3, "E": 2.0})
    ops = build_operators(cfg)
    P = 0.004
    p = ops.mesh.p
    base = np.flatnonzero(np.abs(p[2]) < 1e-12)
    o = int(np.flatnonzero((np.abs(p[0]) < 1e-12) & (np.abs(p[1]) < 1e-12) & (np.abs(p[2]) < 1e-12))[0])
    a = int(np.flatnonzero((np.abs(p[0] - 1.0) < 1e-12) & (np.abs(p[1]) < 1e-12) & (np.abs(p[2]) < 1e-12))[0])
    xd, yd, zd = ops.basis.nodal_dofs
    fixed = np.unique(np.concatenate([zd[base], [xd[o], yd[o], yd[a]]]))
    free = np.setdiff1d(np.arange(ops.ndof), fixed)
    import scipy.sparse.linalg as spla
    u = np.zeros(ops.ndof)
    K = ops.K.tocsr()
    u[free] = spla.spsolve(K[free][:, free].tocsc(), P * ops.f_top[free])
    s = cell_stress(ops, u)
    assert np.max(np.abs(s[2, 2] + P)) <= 1e-9 * P
    off = [s[i, j] for i in range(3) for j in range(3) if (i, j) != (2, 2)]
    assert np.max(np.abs(off)) <= 1e-9 * P
    E, nu = 2.0, 0.3
    np.testing.assert_allclose(u[zd], -P * p[2] / E, atol=1e-9 * P)
    np.testing.assert_allclose(u[xd], nu * P * p[0] / E, atol=1e-9 * P)
    np.testing.assert_allclose(u[yd], nu * P * p[1] / E, atol=1e-9 * P)
    # the unit load sums to the top area; tributary areas sum to the base area (less the rod's nodes: none here)
    assert ops.f_top.sum() == pytest.approx(-1.5, rel=1e-12)
    assert ops.trib.sum() == pytest.approx(1.5, rel=1e-12)


@pytest.mark.parametrize("grid", ["equal boxes", "unequal boxes"])
def test_equal_box_assembly_equals_skfem(grid):
    """K and C scattered from one box's element matrices equal scikit-fem's element-by-element
    assembly to round-off (and a grid of unequal boxes takes scikit-fem's path)."""
    from skfem import Basis, ElementHex1, ElementVector, MeshHex, asm
    from skfem.models.elasticity import linear_elasticity
    from frictionfem.block3d.operators import elasticity_matrices
    x = np.linspace(0.0, 2.0, 7) if grid == "equal boxes" else np.array([0.0, 0.2, 0.5, 1.0, 1.6, 2.0])
    mesh = MeshHex.init_tensor(x, np.linspace(0.0, 1.0, 4), np.linspace(0.0, 1.0, 5))
    basis = Basis(mesh, ElementVector(ElementHex1()))
    pairs = [(0.79, 0.37), (0.47, 1.41)]
    for A, (lam, mu) in zip(elasticity_matrices(mesh, basis, pairs), pairs):
        ref = asm(linear_elasticity(lam, mu), basis).tocsr()
        assert A.shape == ref.shape
        assert abs(A - ref).max() <= 1e-13 * abs(ref).max()


def test_sparse_factor_solves_the_step_matrix_with_either_backend():
    """CHOLMOD (the default) and SuperLU solve an SPD step matrix of the block to round-off, one
    right-hand side or many; a matrix that is not positive definite falls back to SuperLU."""
    from frictionfem.block3d.operators import SparseFactor
    ops = build_operators(_cfg(geometry={"L": 1.0, "W": 0.5}, mesh={"element_size": 0.25}))
    import scipy.sparse as sp
    A = (ops.K * 0.01 + ops.C * 0.1 + sp.diags(ops.m)).tocsc()
    rng = np.random.default_rng(0)
    b, B = rng.standard_normal(A.shape[0]), rng.standard_normal((A.shape[0], 5))
    for backend in ("cholmod", "superlu"):
        f = SparseFactor(A, backend)
        assert f.backend == backend
        for rhs in (b, B, np.asfortranarray(B)):
            x = f.solve(rhs)
            assert x.shape == rhs.shape
            assert np.abs(A @ x - rhs).max() <= 1e-12 * np.abs(rhs).max()
    f = SparseFactor(-A)
    assert f.backend == "superlu" and np.abs(-A @ f.solve(b) - b).max() <= 1e-12 * np.abs(b).max()
    with pytest.raises(ValueError, match="backend"):
        SparseFactor(A, "pardiso")


def _step_matrix(cfg, dt=0.01):
    """The 3D stepper's free-DOF step matrix at Δt, its base DOFs and its stepper."""
    from frictionfem.block3d.steppers import ImplicitStepper3D, Loading
    ops = build_operators(cfg)
    st = ImplicitStepper3D(ops, cfg, Loading.from_config(cfg))
    aM, aC, cu = st.coefficients(dt)
    A = (aM * st.M + aC * ops.C + (aC * cu) * ops.K).tocsr()[st.F][:, st.F]
    return A, np.concatenate([st.b_loc, st.bz_loc]), st


@pytest.mark.parametrize("ordering", ["nested dissection", "amd"])
def test_base_last_cholesky_gives_the_condensed_base_and_the_step_exactly(ordering):
    """The base-last factor against the dense inverse of the step matrix: its Schur complement is
    S = (Eᵀ A⁻¹ E)⁻¹, the trial base velocities (A⁻¹ b)_B, and the split solve A⁻¹ (b + E F), to round-off."""
    from frictionfem.block3d.operators import BaseLastCholesky, dof_coordinates
    A, bl, st = _step_matrix(_cfg(geometry={"L": 1.0, "W": 0.5, "h": 0.25}, mesh={"element_size": 0.25}))
    coords = dof_coordinates(st.ops, st.F) if ordering == "nested dissection" else None
    f = BaseLastCholesky(A, bl, coords)
    assert sorted(f.perm) == list(range(A.shape[0])) and list(f.perm[-bl.size:]) == list(bl)
    Ai = np.linalg.inv(A.toarray())
    S = np.linalg.inv(Ai[np.ix_(bl, bl)])
    assert np.abs(f.schur() - S).max() <= 1e-12 * np.abs(S).max()
    rng = np.random.default_rng(0)
    b, F = rng.standard_normal(A.shape[0]), rng.standard_normal(bl.size)
    y = f.forward(b)
    x_tr = Ai @ b
    assert np.abs(f.base_trial(y) - x_tr[bl]).max() <= 1e-12 * np.abs(x_tr).max()
    bF = b.copy()
    bF[bl] += F
    x = Ai @ bF
    assert np.abs(f.finish(y, F) - x).max() <= 1e-12 * np.abs(x).max()
    assert np.abs(f.solve(b) - x_tr).max() <= 1e-12 * np.abs(x_tr).max()


def test_a_matrix_that_is_not_positive_definite_falls_back_to_the_plain_factor():
    from frictionfem.block3d.operators import BaseLastCholesky, SparseFactor, factorise_sparse
    A, bl, _ = _step_matrix(_cfg(geometry={"L": 1.0, "W": 0.5}, mesh={"element_size": 0.25}))
    with pytest.raises(ArithmeticError):
        BaseLastCholesky(-A, bl)
    assert isinstance(factorise_sparse(A, bl), BaseLastCholesky)
    f = factorise_sparse(-A, bl)
    assert isinstance(f, SparseFactor) and f.backend == "superlu"


def test_nested_dissection_orders_the_separator_last_and_cuts_the_fill():
    """On a 17×9×9 grid: a permutation; the last block is the middle plane normal to the longest side (x = 8);
    the Cholesky factor of the grid Laplacian in that order has a third fewer entries than in the
    lexicographic (banded) order (measured: 71 150 against 107 009)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    from frictionfem.block3d.operators import nested_dissection
    nx, ny, nz = 17, 9, 9
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    o = nested_dissection(g.astype(float), leaf=4)
    assert sorted(o) == list(range(g.shape[0]))
    assert set(map(tuple, g[o[-ny * nz:]])) == {(8, j, k) for j in range(ny) for k in range(nz)}

    def lap(n):
        return sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(n, n))
    I = [sp.identity(n) for n in (nx, ny, nz)]
    A = (sp.kron(sp.kron(lap(nx), I[1]), I[2]) + sp.kron(sp.kron(I[0], lap(ny)), I[2])
         + sp.kron(sp.kron(I[0], I[1]), lap(nz)) + 0.1 * sp.identity(g.shape[0])).tocsc()

    def fill(p):
        lu = spla.splu(A[p][:, p].tocsc(), permc_spec="NATURAL", diag_pivot_thresh=0.0)
        return lu.L.nnz
    assert fill(o) < 0.75 * fill(np.arange(g.shape[0]))


def test_the_base_last_factor_and_the_plain_factor_step_the_same(monkeypatch):
    """The stepper's two ways to the same equations (the base-last factor's split solves and Schur
    complement; a plain factor's two solves and condensation from the base unit vectors) run the same
    steps and give the same μ_M_first to 1e-9."""
    from frictionfem.block3d import steppers
    from frictionfem.block3d.operators import SparseFactor
    cfg = _cfg(geometry={"L": 1.0, "W": 0.5, "h": 0.25}, mesh={"element_size": 0.25})
    a = simulate(cfg).summary
    monkeypatch.setattr(steppers.ImplicitStepper3D, "factorise",
                        staticmethod(lambda A, bl=None, coords=None: SparseFactor(A)))
    b = simulate(cfg).summary
    assert a["n_steps"] == b["n_steps"]
    assert a["mu_M_first"] == pytest.approx(b["mu_M_first"], rel=1e-9)


@pytest.mark.parametrize("scheme", ["bdf2", "theta"])
def test_force_balance_and_energy_budget_of_a_3d_run(scheme):
    """To a bulk slip of a 2×0.5×1 block: F_T + Σ f_x − d/dt(x-momentum) = 0 at every recorded step (to
    1e-9 F_N); work in = elastic + kinetic + viscous + friction within 1 % (BDF2's own dissipation is the
    residual), and the θ-scheme's discrete energy identity, its numerical dissipation booked, to 1e-8."""
    cfg = _cfg(geometry={"L": 2.0, "W": 0.5, "h": 0.25}, mesh={"element_size": 0.25}, solver={"scheme": scheme})
    res = simulate(cfg)
    s, h = res.summary, res.history
    assert s["n_slip_events"] == 1
    assert h["force_balance"].size > 50
    assert np.max(np.abs(h["force_balance"])) <= 1e-9 * s["F_N"]
    e = s["energy"]
    assert e["work_in"] > 0 and e["friction"] > 0 and e["viscous"] > 0 and e["elastic"] > 0
    assert abs(e["residual_rel_physical"]) <= 0.01
    if scheme == "theta":
        assert e["numerical"] > 0
        assert abs(e["residual_rel"]) <= 1e-8


def test_viscous_pair_is_the_three_dimensional_deviator():
    """C is the elasticity operator of (λ_v, μ_v) = (η2 − (2/3)η1, η1), and of (η2, η1) for "full"."""
    cfg = _cfg(mesh={"element_size": 0.5}, geometry={"W": 1.0}, material={"eta1": 1.2, "eta2": 0.9})
    ops = build_operators(cfg)
    assert (ops.lam_v, ops.mu_v) == pytest.approx((0.9 - 0.8, 1.2))
    full = build_operators(cfg.replace(**{"material.viscous_form": "full"}))
    assert (full.lam_v, full.mu_v) == pytest.approx((0.9, 1.2))
    from skfem import asm
    from skfem.models.elasticity import linear_elasticity
    C = asm(linear_elasticity(0.9 - 0.8, 1.2), ops.basis)
    assert abs(C - ops.C).max() <= 1e-12 * abs(C).max()


def test_rod_spans_the_width_and_plane_strain_holds_every_y_dof():
    cfg = _cfg(geometry={"W": 1.0, "h": 0.3, "rod_band": 0.05, "plane_strain": True}, mesh={"element_size": 0.25})
    ops = build_operators(cfg)
    p = ops.mesh.p
    rod_nodes = np.flatnonzero(np.isin(ops.x_dofs, ops.rod_x))
    assert np.all(p[0, rod_nodes] == 0.0)
    assert np.all(np.abs(p[2, rod_nodes] - 0.25) < 1e-12)      # the one row within the band
    assert set(np.round(p[1, rod_nodes], 12)) == set(np.round(np.linspace(0, 1, 5), 12))
    assert set(ops.y_dofs) <= set(ops.fixed_z_extra)
    assert ops.n_tangential == 1 and ops.base_x.size == ops.n_base_nodes
    free = build_operators(cfg.replace(**{"geometry.plane_strain": False}))
    assert free.n_tangential == 2 and free.base_x.size == 2 * free.n_base_nodes


# ----------------------------------------------------------------------------- the vector base solve
def _spd(n, rng):
    A = rng.standard_normal((n, n))
    return A @ A.T + n * np.eye(n)


@pytest.mark.parametrize("seed", range(6))
def test_vector_solve_with_one_tangential_component_is_the_2d_solve(seed):
    """d = 1: the same stick/slip/contact solution as the 2D solver, on random problems."""
    rng = np.random.default_rng(seed)
    n = 6
    S = _spd(2 * n, rng) * 1e5
    V_tr = np.concatenate([rng.normal(0, 2e-5, n), rng.normal(-1e-5, 1e-5, n)])
    vz = np.zeros(n)
    args = ("hyperbolic", 0.38, 0.1, 4.81e-4)
    a = solve_contact_interface(V_tr, vz, S, np.zeros(n), np.zeros(n, np.int8), *args)
    b = solve_vector_interface(V_tr, vz, S, np.zeros(n), np.zeros(n, np.int8), *args)
    np.testing.assert_allclose(b.f, a.f, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(b.N, a.N, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(b.v, a.v, rtol=1e-7, atol=1e-14)
    assert np.array_equal(b.state == 0, a.state == 0) and np.array_equal(b.state == 2, a.state == 2)


@pytest.mark.parametrize("law", ["hyperbolic", "exponential", "linear"])
def test_vector_slip_of_one_isotropic_node_follows_the_law(law):
    """One node with S = k I: it slips along the trial velocity with |v| from the law's scalar update
    (friction.local_slip_speed), τ = −μ(|v|) N v/|v|; below threshold it sticks with τ = −k v_tr."""
    k, N_tr = 1e4, 0.3
    S = k * np.eye(3)
    mu_S, mu_K, v_c = 0.38, 0.1, 4.81e-4
    vtr = np.array([3e-3, -2e-3])
    V_tr = np.array([vtr[0], vtr[1], -N_tr / k])
    sol = solve_vector_interface(V_tr, np.zeros(1), S, np.zeros(2), np.zeros(1, np.int8), law, mu_S, mu_K, v_c,
                                 tol=1e-13)
    assert sol.state[0] == 1
    N = sol.N[0]
    assert N == pytest.approx(N_tr, rel=1e-12)
    w = friction.local_slip_speed(np.hypot(*vtr), 1.0 / k, N, law, mu_S, mu_K, v_c)
    v = sol.v
    assert np.hypot(*v) == pytest.approx(w, rel=1e-8)
    assert v[0] * vtr[1] - v[1] * vtr[0] == pytest.approx(0.0, abs=1e-12 * w * np.hypot(*vtr))
    m = friction.mu(np.hypot(*v), law, mu_S, mu_K, v_c)
    np.testing.assert_allclose(sol.f, -m * N * v / np.hypot(*v), rtol=1e-8)
    small = solve_vector_interface(np.array([5e-6, 5e-6, -N_tr / k]), np.zeros(1), S, np.zeros(2),
                                   np.zeros(1, np.int8), law, mu_S, mu_K, v_c)
    assert small.state[0] == 0 and np.all(small.v == 0.0)
    np.testing.assert_allclose(small.f, -k * np.array([5e-6, 5e-6]), rtol=1e-12)


def test_vector_solve_lifts_a_node_pulled_off():
    """Unilateral contact: a node whose trial normal force is tensile lifts off with τ = 0, N = 0."""
    S = 10.0 * np.eye(6)
    V_tr = np.array([1e-3, 0.0, 0.0, 0.0, 0.02, -0.02])     # node 0 pulled up (tensile), node 1 pressed
    sol = solve_vector_interface(V_tr, np.zeros(2), S, np.zeros(4), np.zeros(2, np.int8),
                                 "hyperbolic", 0.38, 0.1, 4.81e-4)
    assert sol.state[0] == 2 and sol.N[0] == pytest.approx(0.0, abs=1e-14)
    assert np.allclose(sol.f[[0, 2]], 0.0, atol=1e-14) and sol.N[1] == pytest.approx(0.2)


# ----------------------------------------------------------------------------- dynamics: limits
def test_equal_static_and_kinetic_friction_give_mu_M_equal_mu_K():
    """μ_S = μ_K = μ (no weakening): the peak F_T/F_N before the bulk slip is μ within 0.5 %, and the
    whole base slides at F_T/F_N = μ."""
    mu = 0.3
    cfg = _cfg(geometry={"L": 1.0, "W": 1.0, "h": 0.25}, mesh={"element_size": 0.25},
               friction={"law": "amontons", "mu_S": mu, "mu_K": mu},
               loading={"n_slip_events": 2, "U_max": 0.008})     # slide on until U_max
    res = simulate(cfg)
    s, h = res.summary, res.history
    assert len(s["events"]) >= 1
    assert s["mu_M_first"] == pytest.approx(mu, rel=5e-3)
    # the base starts sliding while part of its friction still points across the push (the Poisson
    # spreading of the preload); F_T/F_N then rises to μ, never above
    assert np.max(h["ratio"]) <= mu * 1.005
    assert abs(h["ratio"][-1] - mu) <= 5e-3 * mu


@pytest.mark.parametrize("P", [1e-3, 1e-4])
def test_rigid_limit_mu_M_is_mu_S(P):
    """The rigid limit: a short block (L = W/2 = H/4) at P_ext → 0 with the loading rate scaled with it
    (V ∝ P_ext, so that the start-up wave and the viscous stresses stay the same fraction of the
    friction) strains ever less before the whole base slips, and μ_M_first → μ_S.  With ν = 0: for ν > 0
    the preload's Poisson spreading, held by the stuck base, leaves a lateral friction ∝ ν P_ext that uses
    part of each node's friction cone at any P_ext (μ_M → 0.3755 at ν = 0.34), so the limit is taken
    without it.  Measured: 0.3792 at P_ext = 1e-3, 0.3801 at 1e-4."""
    mu_S = 0.38
    cfg = _cfg(geometry={"L": 0.25, "W": 0.5}, mesh={"element_size": 0.125}, material={"nu": 0.0},
               loading={"P_ext": P, "V": 2.83e-5 * P / 0.006, "ramp_time": 40.0})
    s = simulate(cfg).summary
    assert s["n_slip_events"] == 1
    assert s["mu_M_first"] == pytest.approx(mu_S, rel=5e-3 if P <= 1e-4 else 2e-2)


def test_a_bulk_slip_that_slides_on_to_steady_sliding_is_counted():
    """A short block at low pressure slides through its first bulk slip into steady sliding: the slip
    is counted as started (not ended), as in 2D, and its μ_M lies between μ_K and μ_S."""
    cfg = _cfg(geometry={"L": 0.5, "W": 0.5}, mesh={"element_size": 0.1},
               loading={"P_ext": 1e-3, "V": 2.83e-5, "ramp_time": 40.0})
    s = simulate(cfg).summary
    assert s["n_slip_events"] == 1 and s["n_slip_events_ended"] == 0
    assert 0.1 < s["mu_M_first"] < 0.38


def test_symmetry_about_the_mid_width():
    """The block and its loading are symmetric about y = W/2: so is the solution, to round-off
    (u_x, u_z even, u_y odd), up to and through the first bulk slip."""
    cfg = _cfg(geometry={"L": 1.0, "W": 1.0, "h": 0.25}, mesh={"element_size": 0.25})
    from frictionfem.block3d.steppers import ImplicitStepper3D, Loading
    ops = build_operators(cfg)
    st = ImplicitStepper3D(ops, cfg, Loading.from_config(cfg))
    p = ops.mesh.p
    key = {tuple(np.round(q, 9)): i for i, q in enumerate(p.T)}
    mirror = np.array([key[(round(x, 9), round(cfg.geometry.W - y, 9), round(z, 9))] for x, y, z in p.T])
    xd, yd, zd = ops.basis.nodal_dofs
    worst, slipped = 0.0, False
    for s in st.run():
        scale = max(np.max(np.abs(s.u)), 1e-30)
        d = max(np.max(np.abs(s.u[xd] - s.u[xd[mirror]])), np.max(np.abs(s.u[zd] - s.u[zd[mirror]])),
                np.max(np.abs(s.u[yd] + s.u[yd[mirror]])))
        worst = max(worst, d / scale)
        if s.U > 0 and np.all(s.state != 0):
            slipped = True
            break
        if s.step > 5000:
            break
    assert slipped
    assert worst <= 1e-9


def _first_slip(cfg):
    s = simulate(cfg).summary
    assert s["n_slip_events"] >= 1
    return s["mu_M_first"]


def test_the_fast_phase_default_agrees_with_steps_of_half_dt_front():
    """The fast phase (precursors and the bulk slip) against a reference with every step at most
    dt_front/2 (``solver.front_steps = 0.5``): μ_M_first within 1 % (measured: 0.34703 against 0.34706)."""
    geo, mesh = {"L": 1.0, "W": 1.0, "h": 0.25}, {"element_size": 0.25}
    default = _first_slip(_cfg(geometry=geo, mesh=mesh))
    ref = _first_slip(_cfg(geometry=geo, mesh=mesh, solver={"front_steps": 0.5}))
    assert default == pytest.approx(ref, rel=1e-2)


@pytest.mark.slow
def test_the_reference_model_default_agrees_with_steps_of_half_dt_front():
    """The same at the shipped 3D model (H/10, L/H = 1, W/H = 2, P_ext = 0.006, its loading): the first
    bulk slip's μ_M within 1 % of the run with every step at most dt_front/2."""
    from frictionfem.block3d.config import load_config
    sets = ["loading.n_slip_events=1", "output.vtk=false", "output.plots=false"]
    default = _first_slip(load_config(MODEL, sets))
    ref = _first_slip(load_config(MODEL, sets + ["solver.front_steps=0.5"]))
    assert default == pytest.approx(ref, rel=1e-2)


def _plane_strain_pair(es, dt=0.1, **extra):
    """μ_M_first of the 3D block under plane strain and of the 2D block with the d = 3 viscous form,
    same mesh (the 3D one two elements wide), parameters and fixed steps."""
    from frictionfem.block.config import validate as validate2d
    from frictionfem.block.run import simulate as simulate2d
    common = {"loading": dict(FAST["loading"]), "friction": {"contact": "unilateral"},
              "solver": {"adaptive": False, "dt_max": dt}}
    for k, v in extra.items():
        common.setdefault(k, {}).update(v)
    c3 = _cfg(geometry={"L": 2.0, "W": 2 * es, "h": 0.2, "plane_strain": True}, mesh={"element_size": es}, **common)
    raw2 = {k: dict(v) for k, v in common.items()}
    raw2.update({"geometry": {"L": 2.0, "h": 0.2}, "mesh": {"element_size": es}, "output": {"vtk": False, "plots": False},
                 "material": {"viscous_form": "deviatoric3d"}})
    raw2["loading"]["wave_check"] = "off"
    c2 = validate2d(raw2)
    return simulate(c3).summary["mu_M_first"], simulate2d(c2).summary["mu_M_first"]


def test_plane_strain_limit_equals_the_2d_block():
    m3, m2 = _plane_strain_pair(0.25)
    assert np.isfinite(m3) and m3 > 0.15
    assert m3 == pytest.approx(m2, rel=5e-3)


@pytest.mark.slow
def test_plane_strain_limit_equals_the_2d_block_at_h10():
    m3, m2 = _plane_strain_pair(0.1, dt=0.02)
    assert m3 == pytest.approx(m2, rel=5e-3)


def test_2d_deviatoric3d_form_has_the_d3_pair_and_the_default_is_unchanged():
    from frictionfem.block.config import validate as validate2d
    from frictionfem.block.operators import viscous_lame
    assert validate2d({}).material.viscous_form == "deviatoric"
    assert viscous_lame(1.41, 1.41, "deviatoric") == (0.0, 1.41)
    assert viscous_lame(1.2, 0.9, "deviatoric3d") == pytest.approx((0.9 - 0.8, 1.2))
    assert viscous_lame(1.2, 0.9, "deviatoric", dim=3) == pytest.approx((0.9 - 0.8, 1.2))


# ----------------------------------------------------------------------------- input and command line
@pytest.mark.parametrize("change, key", [
    ({"geometry": {"W": 0.0}}, "geometry.W"),
    ({"geometry": {"W": -1.0}}, "geometry.W"),
    ({"geometry": {"W": 0.4}, "mesh": {"element_size": 0.25}}, "mesh.element_size"),
    ({"geometry": {"rod_band": 1.5}}, "geometry.rod_band"),
    ({"geometry": {"h": 2.0}}, "geometry.h"),
    ({"geometry": {"depth": 1.0}}, "geometry.depth"),
    ({"material": {"plane": "stress"}}, "material.plane"),
    ({"meta": {"model": "block"}}, "meta.model"),
    ({"friction": {"mu_K": 0.5}}, "friction.mu_K"),
])
def test_bad_input_is_refused_naming_the_key(change, key):
    raw = {"meta": {"model": "block3d"}}
    for sec, vals in change.items():
        raw.setdefault(sec, {}).update(vals)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(raw)


def test_cli_runs_the_3d_model_and_writes_the_run_folder(tmp_path):
    from frictionfem.cli import app
    out = tmp_path / "run"
    sets = ["--set", "mesh.element_size=0.25", "--set", "geometry.W=1.0", "--set", "geometry.h=0.25", "--set", "loading.n_slip_events=1", "--set", "loading.preload_time=5.0",
            "--set", "loading.ramp_time=5.0", "--set", "loading.V=1e-4", "--set", "output.vtk_interval=50.0"]
    r = CliRunner().invoke(app, ["run", str(MODEL), "--out", str(out), "--quiet", *sets])
    assert r.exit_code == 0, r.output
    assert "mu_M_first" in r.output
    s = json.loads((out / "summary.json").read_text())
    assert s["F_N"] == pytest.approx(0.006 * 1.0 * 1.0)
    assert s["n_slip_events"] == 1 and 0.1 < s["mu_M_first"] < 0.38
    assert 0.0 < s["A_c_first"] < 1.0
    head = (out / "history.csv").read_text().splitlines()[0].split(",")
    for col in ("t", "U", "F_T", "F_N", "ratio", "A", "A_x_extent", "A_y_extent"):
        assert col in head
    assert (out / "fields.pvd").exists() and any((out / "fields").glob("*.vtu"))
    assert (out / "plots" / "ratio_vs_U.png").exists()
    import meshio
    m = meshio.read(next((out / "fields").glob("*.vtu")))
    assert m.cells[0].type == "hexahedron" and {"displacement", "velocity", "base_stuck"} <= set(m.point_data)
    # a non-empty folder is refused without --force, before anything runs
    r = CliRunner().invoke(app, ["run", str(MODEL), "--out", str(out), "--quiet", *sets])
    assert r.exit_code == 2


def test_cli_refuses_a_bad_3d_key_before_running(tmp_path):
    from frictionfem.cli import app
    r = CliRunner().invoke(app, ["run", str(MODEL), "--out", str(tmp_path / "x"), "--set", "geometry.W=0"])
    assert r.exit_code == 2 and "geometry.W" in r.output
    assert not (tmp_path / "x").exists()


def test_check_validates_a_3d_config_and_prints_it_resolved():
    import tomllib
    from frictionfem.cli import app
    r = CliRunner().invoke(app, ["check", str(MODEL), "--set", "geometry.W=1.5"])
    assert r.exit_code == 0, r.output
    cfg = tomllib.loads(r.output)
    assert cfg["meta"]["model"] == "block3d" and cfg["geometry"]["W"] == 1.5 and "plane_strain" in cfg["geometry"]
    r = CliRunner().invoke(app, ["check", str(MODEL), "--set", "geometry.W=0"])
    assert r.exit_code == 2 and "geometry.W" in r.output


def test_keys_doc_of_the_3d_model_is_current():
    from frictionfem.cli import app
    r = CliRunner().invoke(app, ["keys", "--model", "block3d"])
    assert r.exit_code == 0
    assert r.output == (ROOT / "docs" / "config_keys_block3d.md").read_text()


def test_the_reference_model_file_is_valid():
    from frictionfem.block3d.config import load_config
    cfg = load_config(MODEL, [])
    g = cfg.geometry
    assert (g.L, g.W, g.H, cfg.mesh.element_size, cfg.loading.P_ext) == (1.0, 2.0, 1.0, 0.1, 0.006)
    assert (cfg.material.nu, cfg.material.eta1, cfg.friction.mu_S, cfg.friction.mu_K) == (0.34, 1.41, 0.38, 0.1)
