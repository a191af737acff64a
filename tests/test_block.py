"""Physics tests of the 2D block: exact solutions, limits and conservation laws.

Runs are kept small (coarse meshes, a faster rod, short ramps) so the module takes a few
minutes on two cores; each assertion checks physics that a defect in the solver would break.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from frictionfem import load_config, simulate
from frictionfem.block.operators import build_operators, stresses
from frictionfem.block.config import validate

MODEL = "models/otsuki2013_2d.toml"
QUIET = ["output.vtk=false", "output.plots=false"]
FAST = ["loading.V=1e-4", "loading.ramp_time=5", "loading.preload_time=5"]


def cfg_of(*sets):
    return load_config(MODEL, QUIET + list(sets))


# ---------------------------------------------------------------------------------------
# 1. exact uniform stress state


@pytest.mark.parametrize("mesh", [{"element_size": 0.125},
                                  {"element_size": 0.05, "z_growth": 1.25, "z_fine": 0.3, "max_aspect": 6.0}],
                         ids=["uniform", "graded"])
@pytest.mark.parametrize("plane", ["strain", "stress"])
def test_uniform_pressure_frictionless_base_is_exact(plane, mesh):
    """A block on a frictionless base under top pressure P: σ_zz = −P, σ_xx = σ_xz = 0, a linear
    lateral expansion u_x = ε_xx (x − x₀) and u_z = ε_zz z, reproduced by Q1 elements to round-off
    on any rectangular mesh (on the mesh graded in height too: a patch test of the grading)."""
    P = 0.006
    cfg = validate({"geometry": {"L": 3.0, "H": 1.0}, "mesh": mesh,
                    "material": {"plane": plane, "nu": 0.3, "E": 2.0}})
    ops = build_operators(cfg)
    if "z_growth" in mesh:
        assert ops.nz < 20                      # graded: fewer rows than the 20 of a uniform H/20 mesh
    n = ops.ndof
    f = P * ops.f_top
    fixed = np.concatenate([ops.base_z, ops.fixed_z_extra, ops.base_x[:1]])  # one x-DOF: no rigid drift
    free = np.setdiff1d(np.arange(n), fixed)
    u = np.zeros(n)
    K = ops.K.tocsr()
    u[free] = spla.spsolve(K[free][:, free].tocsc(), f[free])
    st = stresses(ops, u, None, cfg)
    assert np.max(np.abs(st["szz"] + P)) < 1e-9 * P
    assert np.max(np.abs(st["sxx"])) < 1e-9 * P
    assert np.max(np.abs(st["sxz"])) < 1e-9 * P
    E, nu = 2.0, 0.3
    exx = nu * (1 + nu) * P / E if plane == "strain" else nu * P / E
    x = ops.mesh.p[0]
    x0 = ops.base_xcoord[0]
    ux = ops.nodal(u)[:, 0]
    assert np.max(np.abs(ux - exx * (x - x0))) < 1e-9 * exx * 3.0
    ezz = -(1 - nu ** 2) * P / E if plane == "strain" else -P / E
    assert np.max(np.abs(ops.nodal(u)[:, 1] - ezz * ops.mesh.p[1])) < 1e-9 * abs(ezz)


# ---------------------------------------------------------------------------------------
# runs shared by several tests


@pytest.fixture(scope="module")
def ref_run():
    """The reference model (H/40) to the end of the first bulk slip."""
    cfg = cfg_of("loading.n_slip_events=1")
    return simulate(cfg)


@pytest.fixture(scope="module")
def small_runs():
    """L = 4 on an H/10 mesh with a faster rod: implicit and explicit to the first bulk slip.
    The arrest points of precursors are resolved to one element (5 % of ℓ here), so the
    implicit run uses a tolerance fine enough to place them as the explicit run does."""
    out = {}
    for integ, extra in (("implicit", ["solver.rtol=2.5e-4"]), ("explicit", [])):
        cfg = cfg_of("mesh.element_size=0.1", "loading.n_slip_events=1", f"solver.integrator={integ}", *FAST, *extra)
        out[integ] = simulate(cfg)
    return out


# ---------------------------------------------------------------------------------------
# 2. rigid limit, 3. constant friction


def test_rigid_limit_mu_M_is_mu_S():
    """Short block, low pressure: the whole base reaches μ_S before any precursor can run
    away, so μ_M_first → μ_S (within 2 %)."""
    cfg = cfg_of("geometry.L=0.5", "loading.P_ext=1e-3", "mesh.element_size=0.05", "loading.n_slip_events=1",
                 "loading.ramp_time=40")
    res = simulate(cfg)
    s = res.summary
    assert s["n_slip_events"] == 1
    assert abs(s["mu_M_first"] - 0.38) <= 0.02 * 0.38


def test_a_cut_of_the_step_at_the_start_of_the_push_leaves_no_spike_in_F_T():
    """A short block at H/10: at the start of the push the step control cuts Δt from 2 to 1e-6 (by 2e6)
    in one go.  The velocity the long step left at the rod differs from the push programme's by O(Δt²);
    divided by the new step it was an inertial force of the rod's own nodes of 0.93 F_N (F_T/F_N = 1.036,
    far above μ_S = 0.38, recorded as μ_M_first).  F_T is the force of the block's stresses on the rod:
    before the first bulk slip it stays below μ_S F_N, and the x-momentum balance (which leaves the
    rod's nodes out as F_T leaves out their inertia) closes at every step."""
    from frictionfem.block.steppers import ImplicitStepper, Loading
    from frictionfem.block.accuracy import resolve
    cfg = resolve(cfg_of("geometry.L=0.5", "loading.P_ext=0.00723", "mesh.element_size=0.1"))
    ops = build_operators(cfg)
    st = ImplicitStepper(ops, cfg, Loading.from_config(cfg))
    FN = st.normal_load()
    ratio, dt, bal = [], [], []
    for s in st.run(t_end=60.0):
        ratio.append(s.F_T / FN)
        dt.append(s.dt)
        bal.append(abs(s.F_T + float(np.sum(s.f_base)) - s.extra["momentum_rate"]))
    assert min(dt) <= 1e-5 * max(dt)                    # the cut happened
    assert max(ratio) <= cfg.friction.mu_S
    assert max(bal) <= 1e-9 * FN


def test_a_peak_above_mu_S_is_flagged():
    from frictionfem.block.observables import mu_M_flags
    assert mu_M_flags([0.30, 0.3801], 0.38) == []
    f = mu_M_flags([1.0355, 0.35, 0.39], 0.38)
    assert len(f) == 2 and f[0].startswith("cycle 1: F_T/F_N = 1.036 exceeds mu_S = 0.38") and f[1].startswith("cycle 3")


def test_constant_friction_no_overshoot():
    """μ_S = μ_K = μ (no weakening): at bulk sliding F_T/F_N = μ within 1 %, never above."""
    mu = 0.3
    cfg = cfg_of("friction.law=amontons", f"friction.mu_S={mu}", f"friction.mu_K={mu}", "geometry.L=1",
                 "mesh.element_size=0.1", "loading.n_slip_events=1", *FAST)
    res = simulate(cfg)
    h = res.history
    s = res.summary
    assert s["n_slip_events"] == 1
    ev = s["events"][0]
    end = ev["end_t"] if ev["end_t"] == ev["end_t"] else h["t"][-1]   # steady sliding: no re-stick
    during = (h["t"] >= ev["start_t"]) & (h["t"] <= end)
    assert during.sum() > 0
    assert np.all(np.abs(h["ratio"][during] - mu) <= 0.01 * mu)
    assert np.max(h["ratio"]) <= mu * 1.01


# ---------------------------------------------------------------------------------------
# 4. force balance, 5. energy budget, 8. nucleation and arrested precursors


def test_global_force_balance_every_step(ref_run):
    """F_T + Σ f_base − d/dt(x-momentum) = 0 at every recorded step (to 1e-3 F_N)."""
    fb = ref_run.history["force_balance"]
    assert fb.size > 100
    assert np.max(np.abs(fb)) <= 1e-3 * ref_run.summary["F_N"]


def test_energy_budget_closes(ref_run):
    """Work in = elastic + kinetic + viscous + friction within 1 % of the work in, with the
    integrator's numerical dissipation counted as a loss it does not hide."""
    e = ref_run.summary["energy"]
    assert e["work_in"] > 0
    assert e["friction"] > 0 and e["viscous"] > 0 and e["elastic"] > 0
    assert abs(e["residual_rel_physical"]) <= 0.01


def test_theta_scheme_energy_identity_is_exact():
    """The θ-scheme's discrete energy identity (its numerical dissipation included) holds to
    round-off: a check of every force the integrator books, friction and contact included."""
    cfg = cfg_of("solver.scheme=theta", "geometry.L=3", "mesh.element_size=0.1", "loading.n_slip_events=1", *FAST)
    e = simulate(cfg).summary["energy"]
    assert e["numerical"] > 0
    assert abs(e["residual_rel"]) <= 1e-8
    assert abs(e["residual_rel_physical"]) <= 0.01


def test_reference_precursors_start_at_trailing_edge_and_arrest(ref_run):
    """The first slip nucleates at the pushed edge; before the first bulk slip at least one
    precursor arrests with ℓ < L."""
    fi = ref_run.interface
    s = ref_run.summary
    t_push = 2 * ref_run.config.loading.preload_time
    push = fi["t"] > t_push
    stuck = fi["stuck"][push]
    # nodes already creeping when the push starts (the leading corner relaxes after the
    # preload) are not "the first slip"; look at the first nodes that newly start to slip
    new = ~stuck & stuck[0]
    first = int(np.argmax(new.any(axis=1)))
    nodes = np.flatnonzero(new[first])
    assert nodes.size > 0
    assert fi["x"][nodes].min() == pytest.approx(0.0, abs=0.1)
    assert fi["x"][nodes].max() < 0.25 * ref_run.config.geometry.L
    t_bulk = s["events"][0]["start_t"]
    early = [p for p in s["precursors"] if p["t"] < t_bulk and p["length"] < ref_run.config.geometry.L]
    assert len(early) >= 1


# ---------------------------------------------------------------------------------------
# 6. explicit against implicit


def test_explicit_and_implicit_agree(small_runs):
    imp, exp = small_runs["implicit"].summary, small_runs["explicit"].summary
    assert imp["n_slip_events"] == exp["n_slip_events"] == 1
    assert abs(imp["mu_M_first"] - exp["mu_M_first"]) <= 0.02 * exp["mu_M_first"]
    assert imp["precursors"] and exp["precursors"]
    li, le = imp["precursors"][0]["length"], exp["precursors"][0]["length"]
    assert abs(li - le) <= 0.02 * le + 1e-12
    assert exp["n_substeps"] > 20 * imp["n_steps"]


# ---------------------------------------------------------------------------------------
# 7. convergence


@pytest.fixture(scope="module")
def conv_runs():
    base = ["geometry.L=2", "loading.n_slip_events=1", *FAST]
    runs = {}
    for name, extra in (("h20", ["mesh.element_size=0.05"]), ("h40", ["mesh.element_size=0.025"]),
                        ("rtol", ["mesh.element_size=0.05", "solver.rtol=2.5e-4"]),
                        ("dtmax", ["mesh.element_size=0.05", "solver.dt_max=0.01"])):
        runs[name] = simulate(cfg_of(*base, *extra)).summary
    return runs


def test_mesh_refinement(conv_runs):
    a, b = conv_runs["h20"]["mu_M_first"], conv_runs["h40"]["mu_M_first"]
    assert abs(a - b) <= 0.02 * b


@pytest.mark.parametrize("which", ["rtol", "dtmax"])
def test_time_step_convergence(conv_runs, which):
    """Halving the tolerance, or capping Δt at 0.01 (well below most steps the controller
    takes), changes μ_M_first by ≤ 1 %."""
    a, b = conv_runs["h20"]["mu_M_first"], conv_runs[which]["mu_M_first"]
    assert conv_runs[which]["n_steps"] > 1.5 * conv_runs["h20"]["n_steps"]   # the runs really differ
    assert abs(a - b) <= 0.01 * b


def test_startup_wave_refused_when_asked():
    """An abrupt start at low pressure sends a stress wave ρ c V comparable with μ_S P_ext:
    with loading.wave_check = "error" the run is refused before any compute."""
    from frictionfem.schema import ConfigError
    cfg = cfg_of("loading.ramp_time=0", "loading.P_ext=1e-4", "loading.V=1e-3", "loading.wave_check=error")
    with pytest.raises(ConfigError, match="loading.ramp_time"):
        simulate(cfg)


def test_adaptive_stepping_matches_a_plain_fixed_step_run():
    """The adaptive default (step ladder, step control, reused factorisations) against a plain
    implicit run at a constant small step (solver.adaptive = false, Δt = 0.02, about six times
    more steps; Δt = 0.01 and 0.005 give the same μ_M to 1e-6): μ_M and both ℓ_c measures of
    the first slip agree within 1 %."""
    base = ["geometry.L=2", "mesh.element_size=0.1", "loading.n_slip_events=1"]
    fast = simulate(cfg_of(*base)).summary
    plain = simulate(cfg_of(*base, "solver.adaptive=false", "solver.dt_max=0.02")).summary
    assert plain["n_steps"] > 4 * fast["n_steps"]
    assert plain["rejected_steps"] == {"interface": 0, "ratio": 0, "velocity": 0, "switch": 0}
    assert fast["mu_M_first"] == pytest.approx(plain["mu_M_first"], rel=0.01)
    assert fast["ell_c"][0] == pytest.approx(plain["ell_c"][0], rel=0.01)
    assert fast["ell_c_two_line"][0] == pytest.approx(plain["ell_c_two_line"][0], rel=0.01)


@pytest.mark.parametrize("dense_X", [True, False], ids=["trial_from_dense_X", "trial_by_back_substitution"])
def test_compiled_bdf2_step_equals_the_numpy_step(dense_X):
    """The compiled BDF2 step (:mod:`frictionfem.block.step_kernels`: the fused one-call step,
    and its parts as separate calls) and the plain numpy step solve the same equations: along
    an adaptive run through precursors into bulk sliding, every step is taken all three ways
    from the same state and the new state, the rod force and the energy increments agree to
    round-off.  The viscous power is computed
    differently (from the step equation instead of C v), so a wrong identity there shows up."""
    from frictionfem.block.steppers import ImplicitStepper, Loading
    cfg = cfg_of("geometry.L=2", "mesh.element_size=0.2", *FAST, "loading.P_ext=0.01")
    ops = build_operators(cfg)
    ld = Loading.from_config(cfg)
    st = ImplicitStepper(ops, cfg, ld)
    if not dense_X:
        st.max_dense_bytes = 0     # the trial base velocities by a back-substitution, as on large meshes
    nb = ops.base_x.size
    Fs = cfg.loading.P_ext * cfg.geometry.L
    seen, compared = set(), [0]
    step = st.step

    def both(k, t, u, v, u_prev, v_prev, v0, s0, Ku=None, Ku_prev=None):
        fast = step(k, t, u, v, u_prev, v_prev, v0, s0, Ku, Ku_prev)
        st.fused = False          # the same compiled parts as separate calls
        parts = step(k, t, u, v, u_prev, v_prev, v0, s0, Ku, Ku_prev)
        st.fused = True
        slow = step(k, t, u, v, u_prev, v_prev, v0, s0, None, None)
        assert fast["control"] is not None and slow["control"] is None
        for key in ("u", "v", "Ku", "f", "N", "vb"):
            assert np.abs(fast[key] - parts[key]).max() <= 1e-12 * max(np.abs(parts[key]).max(), 1e-30), key
        assert np.array_equal(fast["s"], parts["s"]) and fast["control"][2:] == parts["control"][2:]
        assert np.abs(fast["u"] - slow["u"]).max() <= 1e-9 * max(np.abs(slow["u"]).max(), 1e-30)
        assert np.abs(fast["v"] - slow["v"]).max() <= 1e-8 * max(np.abs(slow["v"]).max(), 1e-30)
        assert np.abs(fast["Ku"] - slow["Ku"]).max() <= 1e-9 * max(np.abs(slow["Ku"]).max(), 1e-30)
        assert np.array_equal(fast["s"], slow["s"])
        assert fast["F_T"] == pytest.approx(slow["F_T"], rel=1e-8, abs=1e-12 * Fs)
        # round-off scales: F_N for forces, F_N times the step's displacement for works
        Es = Fs * np.abs(slow["u"] - u).max()
        assert fast["mom_rate"] == pytest.approx(slow["mom_rate"], rel=1e-6, abs=1e-9 * Fs)
        for key in ("dW_rod", "dW_top", "dD_visc", "dD_fric"):
            assert fast[key] == pytest.approx(slow[key], rel=1e-6, abs=1e-9 * Es), key
        vmax, dvb, nswitch, all0, all1 = fast["control"]
        assert vmax == pytest.approx(max(np.abs(v0).max(), np.abs(slow["vb"]).max()))
        assert dvb == pytest.approx(np.abs(slow["vb"] - v0).max())
        assert nswitch == np.count_nonzero(slow["s"] != s0)
        assert (all0, all1) == (bool(np.all(s0 != 0)), bool(np.all(slow["s"] != 0)))
        compared[0] += 1
        return fast

    st.step = both
    for state in st.run():
        n_slip = int(np.count_nonzero(state.state))
        seen.add("stuck" if n_slip == 0 else ("all" if n_slip == nb else "part"))
        if "all" in seen and n_slip < nb // 2:
            break
    assert seen == {"stuck", "part", "all"} and compared[0] > 100


def test_resolve_fronts_caps_every_step_at_dt_front():
    """solver.resolve_fronts caps the implicit step at a quarter of one element's shear-wave
    transit time (and the adaptive ladder below it still works): every recorded step obeys
    it, some steps are cut further, and μ_M of the first slip stays within 1 % of the
    default run on a case where the default is converged (L/H = 2, H/10)."""
    from frictionfem.block.steppers import ImplicitStepper, Loading
    base = ["geometry.L=2", "mesh.element_size=0.1", "loading.n_slip_events=1"]
    cfg = cfg_of(*base, "solver.resolve_fronts=true")
    ops = build_operators(cfg)
    dt_front = ImplicitStepper(ops, cfg, Loading.from_config(cfg)).dt_front
    capped = simulate(cfg)
    dts = capped.history["dt"]
    assert dts.max() <= dt_front * (1 + 1e-12) and dts.min() < 0.99 * dt_front
    default = simulate(cfg_of(*base)).summary
    assert capped.summary["n_steps"] > 2 * default["n_steps"]
    assert capped.summary["mu_M_first"] == pytest.approx(default["mu_M_first"], rel=0.01)


def test_front_steps_caps_every_step_at_a_multiple_of_dt_front():
    """solver.front_steps = K caps the implicit step at K·dt_front: every recorded step obeys it,
    the cap is reached, and K = 1 is the same run as resolve_fronts (bit for bit)."""
    from frictionfem.block.steppers import ImplicitStepper, Loading
    base = ["geometry.L=2", "mesh.element_size=0.1", "loading.n_slip_events=1"]
    cfg = cfg_of(*base, "solver.front_steps=3")
    dt_front = ImplicitStepper(build_operators(cfg), cfg, Loading.from_config(cfg)).dt_front
    dts = simulate(cfg).history["dt"]
    assert dts.max() <= 3 * dt_front * (1 + 1e-12)
    assert dts.max() >= 3 * dt_front * (1 - 1e-12)
    one = simulate(cfg_of(*base, "solver.front_steps=1")).summary
    rf = simulate(cfg_of(*base, "solver.resolve_fronts=true")).summary
    assert one["mu_M"] == rf["mu_M"] and one["n_steps"] == rf["n_steps"]


def test_explicit_stable_step_is_deterministic_and_matches_the_dense_eigenvalues():
    """Δt of the explicit scheme, 2/ω_max (√(1+ζ²) − ζ), from ARPACK with a fixed start vector:
    the same to the last bit on every call (a random start made identical explicit runs differ),
    and within ARPACK's tolerance (1e-3) of the value from dense eigenvalues of M⁻¹K and M⁻¹C."""
    import math

    from frictionfem.block.steppers import stable_dt
    ops = build_operators(cfg_of("geometry.L=1", "mesh.element_size=0.25"))
    dts = {stable_dt(ops) for _ in range(3)}
    assert len(dts) == 1
    mi = 1.0 / np.sqrt(ops.m)
    lk = np.linalg.eigvalsh(mi[:, None] * ops.K.toarray() * mi[None, :]).max()
    lc = np.linalg.eigvalsh(mi[:, None] * ops.C.toarray() * mi[None, :]).max()
    w = math.sqrt(lk)
    zeta = lc / (2 * w)
    assert dts.pop() == pytest.approx(2 / w * (math.sqrt(1 + zeta * zeta) - zeta), rel=1e-3)


@pytest.mark.parametrize("fused", [True, False], ids=["fused_step", "separate_calls"])
def test_bilateral_contact_reports_tension_at_the_trailing_edge(fused):
    """A rod high on a short block (h = 0.5, L/H = 1: 6 μ_S h / L > 1) tilts it before it slips; with
    bilateral contact the base pressure at the trailing edge must turn tensile first (the beam estimate
    p(0) = P(1 − 6 F_T h /(P L²))), and the step reports it, naming the place, in both step paths."""
    from frictionfem.block.interface import TensileContact
    from frictionfem.block.steppers import ImplicitStepper
    cfg = cfg_of("geometry.L=1", "geometry.h=0.5", "mesh.element_size=0.1", "friction.contact='bilateral'",
                 "loading.n_slip_events=1", *FAST)
    ImplicitStepper.fused = fused
    try:
        with pytest.raises(TensileContact, match=r"tensile at x = ") as err:
            simulate(cfg)
    finally:
        ImplicitStepper.fused = True
    x = float(str(err.value).split("x = ")[1].split(" ")[0])
    assert x <= 0.25, str(err.value)        # in the trailing quarter of the base
