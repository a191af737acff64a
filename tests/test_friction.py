"""The local friction laws and the condensed stick/slip/contact solve, against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from frictionfem.block.interface import LOCKED_TWO_CYCLE, InterfaceNotConverged, solve_contact_interface
from frictionfem.friction import LAWS, dmu, local_slip_speed, mu

P = dict(mu_S=0.38, mu_K=0.1, v_c=4.8e-4)


@pytest.mark.parametrize("law", ["hyperbolic", "exponential"])
def test_law_limits_and_derivative(law):
    assert mu(0.0, law, **P) == pytest.approx(0.38)
    assert mu(1e3, law, **P) == pytest.approx(0.1, abs=1e-6)
    v = np.geomspace(1e-7, 1e-1, 50)
    h = 1e-6 * v
    fd = (mu(v + h, law, **P) - mu(v - h, law, **P)) / (2 * h)
    assert np.allclose(dmu(v, law, **P), fd, rtol=1e-5, atol=1e-8)
    slow = v < 20 * P["v_c"]                                # beyond, μ = μ_K to round-off
    assert np.all(np.diff(mu(v[slow], law, **P)) < 0)      # velocity weakening


def test_amontons_jump():
    """The jump: the kinetic value at any slip speed (the slipping branch, w -> 0⁺ included),
    while the static threshold μ_S decides stick: a node driven just below c μ_S N sticks, just
    above it slips at once with the kinetic friction, w = a − c μ_K N."""
    assert np.all(mu([0.0, 1e-12, 1.0], "amontons", **P) == 0.1)
    c, N = 1.0, 1e-2
    a_th = c * P["mu_S"] * N
    w = local_slip_speed(np.array([0.999 * a_th, 1.001 * a_th]), c, N, "amontons", **P)
    assert w[0] == 0.0 and w[1] == pytest.approx(1.001 * a_th - c * P["mu_K"] * N, rel=1e-14)


def test_linear_weakening_law():
    """μ falls linearly from μ_S to μ_K at |v| = v_c, then stays at μ_K; dμ/dv = −(μ_S − μ_K)/v_c
    below v_c and 0 beyond."""
    vc = P["v_c"]
    v = np.array([0.0, 0.25 * vc, 0.5 * vc, 0.999 * vc, vc, 2 * vc, 1.0])
    expect = np.where(v < vc, 0.38 - 0.28 * v / vc, 0.1)
    assert np.allclose(mu(v, "linear", **P), expect, rtol=0, atol=1e-15)
    assert np.allclose(mu(-v, "linear", **P), expect, rtol=0, atol=1e-15)     # even in v
    assert np.allclose(dmu(v, "linear", **P), np.where(v < vc, -0.28 / vc, 0.0), rtol=1e-15)


@pytest.mark.parametrize("law", LAWS)
def test_local_slip_speed_solves_the_node_equation(law):
    rng = np.random.default_rng(0)
    a = rng.uniform(-1e-2, 1e-2, 200)
    c = rng.uniform(0.1, 2.0, 200)
    N = rng.uniform(1e-4, 1e-2, 200)
    w = local_slip_speed(a, c, N, law, **P)
    stick = np.abs(a) <= c * P["mu_S"] * N
    assert np.all(w[stick] == 0.0)
    sl = ~stick
    assert np.all(w[sl] > 0.0)
    # w = |a| - c mu(w) N  (the friction force of a slipping node is mu(w) N)
    resid = w[sl] - (np.abs(a[sl]) - c[sl] * mu(w[sl], law, **P) * N[sl])
    assert np.max(np.abs(resid)) < 1e-12


def _two_node_S():
    G = np.array([[2.0, 0.3, 0.1, 0.0], [0.3, 2.0, 0.0, 0.1], [0.1, 0.0, 1.0, 0.2], [0.0, 0.1, 0.2, 1.0]])
    return np.linalg.inv(G), G


def test_contact_solve_stick_and_slip():
    S, G = _two_node_S()
    # base pressed down, no tangential drive: both stick with N > 0
    sol = solve_contact_interface(np.concatenate([[0.0, 0.0], [-1.0, -1.0]]), np.zeros(2), S, np.zeros(2),
                                  np.zeros(2, np.int8), "hyperbolic", **P)
    assert np.all(sol.state == 0) and np.all(sol.N > 0) and np.allclose(sol.v, 0)
    assert np.allclose(sol.vz, 0)
    # a strong tangential drive (|v_tr| >> v_c): both slip, with f = -mu(|v|) N sign(v).  The
    # step is well posed while the weakening |mu'| N stays below the stiffness S_xx, as in
    # the solver, where too long a step is halved
    V_tr = np.array([1e-2, 1e-2, -1e-4, -1e-4])
    sol = solve_contact_interface(V_tr, np.zeros(2), S, np.zeros(2), np.zeros(2, np.int8), "hyperbolic", **P)
    assert np.all(sol.state == 1)
    assert np.all(np.sign(sol.v) == sol.state)                  # slip along the drive
    assert np.allclose(sol.f, -mu(np.abs(sol.v), "hyperbolic", **P) * sol.N * np.sign(sol.v), rtol=1e-9)
    assert np.all(sol.f < 0)                                    # friction opposes the slip
    # consistency with the stiffness relation
    F = np.concatenate([sol.f, sol.N])
    assert np.allclose(S @ (np.concatenate([sol.v, sol.vz]) - V_tr), F, atol=1e-12)


def test_locked_stick_slip_cycle_is_reported_at_once():
    """One node over its static threshold, with the velocity weakening at slip onset steeper
    than the step's stiffness, |mu'(0)| N > S_xx (too long a step): Newton from rest reverses
    the slip, so the node sticks, is over its threshold again, slips, ...  The solver must say
    so after a few cycles (the stepper then halves the step), not spin to max_iter.  With
    S_xx > |mu'(0)| N (a shorter step) the same overload converges to slip,
    f = -mu(|v|) N sign(v), with the stiffness relation satisfied."""
    weakening = (P["mu_S"] - P["mu_K"]) / P["v_c"]           # |mu'(0)| of the hyperbolic law, N = 1
    for fac, ok in [(0.5, False), (0.9, False), (1.1, True), (10.0, True)]:
        S = np.diag([fac * weakening, 1.0])
        V_tr = np.array([-1.05 * P["mu_S"] / S[0, 0], -1.0])  # stuck force 1.05 mu_S N, N = 1
        args = (V_tr, np.zeros(1), S, np.zeros(1), np.zeros(1, np.int8), "hyperbolic")
        if not ok:
            with pytest.raises(InterfaceNotConverged, match="two-cycle") as err:
                solve_contact_interface(*args, max_iter=1000, **P)
            assert err.value.iterations <= 2 * LOCKED_TWO_CYCLE
            continue
        sol = solve_contact_interface(*args, max_iter=1000, **P)
        assert sol.state[0] == -1 and sol.v[0] < 0 and sol.N[0] == pytest.approx(1.0)
        assert sol.f[0] == pytest.approx(mu(-sol.v[0], "hyperbolic", **P) * sol.N[0], rel=1e-9)
        F = np.concatenate([sol.f, sol.N])
        assert np.allclose(S @ (np.concatenate([sol.v, sol.vz]) - V_tr), F, atol=1e-12)


def test_singular_newton_system_gives_up_the_step():
    """A Newton system singular in floating point (a slipping 3D node with a tiny but non-zero speed: the
    μ/|v| stiffness across the slip direction swamps S and its two rows coincide to the last bit) must make
    the base solve give up the time step, so that the stepper shortens it, not raise LinAlgError and end
    the run.  Also a step that is not finite.  Neither may touch V or F."""
    from frictionfem.block.interface import _newton_step
    big = 4e29                                 # μ N / |v| at |v| ~ 1e-30, N ~ 1
    S = np.eye(2)
    singular = np.array([[big / 2 + 1.0, -big / 2], [-big / 2, big / 2 + 1.0]])
    assert np.linalg.matrix_rank(singular) == 1          # the premise: S is lost in the rounding
    for J in (singular, np.array([[np.nan, 0.0], [0.0, 1.0]])):
        V, F = np.array([0.1, 0.2]), np.array([0.3, 0.4])
        code = _newton_step(J, np.array([1.0, -1.0]), 2, np.array([0, 1]), 2, V, F, S, 1e-12)
        assert code == -1
        assert V.tolist() == [0.1, 0.2] and F.tolist() == [0.3, 0.4]
    # a regular system still steps (0), and a residual within tolerance reports convergence (1)
    V, F = np.zeros(2), np.zeros(2)
    assert _newton_step(2 * np.eye(2), np.array([1.0, -1.0]), 2, np.array([0, 1]), 2, V, F, S, 1e-12) == 0
    assert V.tolist() == [-0.5, 0.5] and F.tolist() == [-0.5, 0.5]
    assert _newton_step(2 * np.eye(2), np.array([1e-13, 0.0]), 2, np.array([0, 1]), 2, V, F, S, 1e-12) == 1


def test_contact_solve_lift_off():
    S, G = _two_node_S()
    # node 1 pulled up: it lifts (N = 0, f = 0) and opens a gap; node 0 stays in contact
    V_tr = np.array([0.0, 0.0, -1.0, 1.0])
    sol = solve_contact_interface(V_tr, np.zeros(2), S, np.zeros(2), np.zeros(2, np.int8), "hyperbolic", **P)
    assert sol.contact.tolist() == [True, False]
    assert sol.state[1] == 2
    assert abs(sol.N[1]) < 1e-12 and abs(sol.f[1]) < 1e-12
    assert sol.vz[1] > 0 and sol.N[0] > 0
    bil = solve_contact_interface(V_tr, np.zeros(2), S, np.zeros(2), np.zeros(2, np.int8), "hyperbolic",
                                  unilateral=False, **P)
    assert bil.N[1] < 0          # bilateral: the tension the caller must report


def test_lifted_sliding_node_lands_sliding():
    """A lifted node that moves tangentially and would penetrate must land *sliding*: with a
    tangential-normal coupling S_xz, landing it stuck (v = 0) would pull it off again (N < 0),
    a lift/land cycle without a consistent state.  The one consistent state is contact with
    slip, f = -mu(|v|) N sign(v), N > 0 (this cycle stopped the H/40 sweep at P = 0.03)."""
    S = np.array([[100.0, 10.0], [10.0, 100.0]])
    V_tr = np.array([1e-2, -5e-5])            # sliding at 1e-2, penetrating if left free
    stuck_N = (S @ (np.array([0.0, 0.0]) - V_tr))[1]
    assert stuck_N < 0                        # the premise: stuck contact would be tensile
    sol = solve_contact_interface(V_tr, np.zeros(1), S, np.array([1e-2]), np.array([2], np.int8),
                                  "hyperbolic", **P)
    assert sol.contact[0] and sol.state[0] == 1
    assert sol.N[0] > 0 and sol.v[0] > 0 and abs(sol.vz[0]) < 1e-15
    assert sol.f[0] == pytest.approx(-mu(sol.v[0], "hyperbolic", **P) * sol.N[0], rel=1e-9)
    F = np.concatenate([sol.f, sol.N])
    assert np.allclose(S @ (np.concatenate([sol.v, sol.vz]) - V_tr), F, atol=1e-13)


@pytest.mark.parametrize("band_fraction", [0.1, 0.0])
def test_spd_factorisation_solves(band_fraction):
    """Banded Cholesky (narrow band) and the sparse-LU fallback both solve A x = b."""
    import scipy.sparse as sp

    from frictionfem.block.linsolve import BandedCholesky, SparseLU, factorise_spd
    rng = np.random.default_rng(1)
    n, bw = 300, 7
    B = sp.diags([rng.uniform(-1, 1, n - k) for k in range(1, bw + 1)], list(range(1, bw + 1)), shape=(n, n))
    A = (B + B.T + sp.eye(n) * (2 * bw + 1)).tocsr()
    b = rng.normal(size=(n, 3))
    solver = factorise_spd(A, max_band_fraction=band_fraction)
    assert isinstance(solver, BandedCholesky if band_fraction > 0 else SparseLU)
    x = solver.solve(b)
    assert np.allclose(A @ x, b, atol=1e-10)


@pytest.mark.parametrize("n", [300, 301, 7])
def test_blocked_banded_solve_many_solves_every_column(n):
    """BandedCholesky.solve_many (block products, used for the base condensation) solves
    A X = B for every column, including unit vectors whose leading zero rows it skips and a
    size that is not a multiple of the block, and n smaller than one block."""
    import scipy.sparse as sp

    from frictionfem.block.linsolve import BandedCholesky
    rng = np.random.default_rng(2)
    bw = min(7, n - 1)
    B = sp.diags([rng.uniform(-1, 1, n - k) for k in range(1, bw + 1)], list(range(1, bw + 1)), shape=(n, n))
    A = (B + B.T + sp.eye(n) * (2 * bw + 1)).tocsr()
    chol = BandedCholesky(A)
    rhs = rng.normal(size=(n, 5))
    rhs[: n // 2, 2] = 0.0                      # a column with leading zeros
    E = np.zeros((n, 3))
    E[[n - 1, n // 2, 3 % n], [0, 1, 2]] = 1.0  # unit vectors, late first
    for R in (rhs, E):
        X = chol.solve_many(R)
        assert np.abs(A @ X - R).max() < 1e-12 * np.abs(R).max() * (2 * bw + 1)
        assert np.allclose(X, chol.solve(R), rtol=0, atol=1e-13)


@pytest.mark.parametrize("n", [300, 7, 1])
def test_compiled_band_solve_solves_and_equals_lapack(n):
    """linsolve.band_solve (LAPACK's pbtrs called from compiled code, as the fused step does)
    solves A x = b, and returns exactly what BandedCholesky.solve (the same LAPACK routine via
    scipy) returns."""
    import scipy.sparse as sp

    from frictionfem.block.linsolve import BandedCholesky, band_solve
    rng = np.random.default_rng(3)
    bw = min(7, n - 1)
    diags = [rng.uniform(-1, 1, n - k) for k in range(1, bw + 1)]
    B = sp.diags(diags, list(range(1, bw + 1)), shape=(n, n)) if bw else sp.csr_matrix((n, n))
    A = (B + B.T + sp.eye(n) * (2 * bw + 1)).tocsr()
    chol = BandedCholesky(A)
    b = rng.normal(size=n)
    x, info = band_solve(chol.cb, b)
    assert info == 0
    assert np.abs(A @ x - b).max() < 1e-12 * np.abs(b).max() * (2 * bw + 1)
    assert np.array_equal(x, chol.solve(b))


def test_two_line_fit_recovers_a_kink():
    from frictionfem.fronts import two_line_fit
    x = np.linspace(0.1, 0.35, 80)
    y = np.where(x < 0.27, 0.5 * x, 0.135 + 4.0 * (x - 0.27))
    xc, yc, (a1, b1), (a2, b2) = two_line_fit(x, y)
    assert xc == pytest.approx(0.27, abs=2e-3) and yc == pytest.approx(0.135, abs=2e-3)
    assert a1 == pytest.approx(0.5, rel=1e-2) and a2 == pytest.approx(4.0, rel=1e-2)


def test_front_is_the_leading_run_of_the_trailing_edge():
    from frictionfem.fronts import front_extent as _front
    x = np.linspace(0, 4, 9)
    assert _front(np.array([0, 1, 1, 0, 0, 0, 0, 0, 0], bool), x, 4.0) == 0.0   # edge stuck: no front
    assert _front(np.array([1, 1, 1, 0, 1, 0, 0, 0, 0], bool), x, 4.0) == pytest.approx(1.25)
    assert _front(np.ones(9, bool), x, 4.0) == 4.0
