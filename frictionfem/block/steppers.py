"""Time integrators of the block: implicit adaptive BDF2 / θ-scheme (default BDF2) and
explicit central difference (the reference).  Both yield a :class:`StepState` after every
accepted step and know nothing of observables or files.

Equations:  M v̇ = f_top(t) − K u − C v + R,  u̇ = v,  with R the base friction forces, the
base normal reactions (contact) and the rod reaction (u_x = U(t) on the rod nodes).

Implicit (``solver.integrator = "implicit"``)
---------------------------------------------
Both schemes eliminate u₁ = c_u v₁ + d and leave  A v₁ = b + R̄  with
A = a_M M + a_C (C + c_u K), symmetric positive definite and constant for a given Δt: it is
factorised once per step size of the ladder Δt = dt_max·2⁻ᵏ and reused.

``solver.scheme = "bdf2"`` (default): second-order, L-stable BDF2 on the first-order system,
    (3u₁ − 4u₀ + u₋₁)/(2Δt) = v₁,  M (3v₁ − 4v₀ + v₋₁)/(2Δt) = F₁ + R̄,  F = f_top − K u − C v;
    always at a constant step: after a change of step size the state one new step back is
    re-interpolated (Taylor with the finite-difference acceleration).  Its numerical
    dissipation is not booked separately: it is the residual of the energy budget.
``solver.scheme = "theta"``: u₁ = u₀ + Δt[(1−θ)v₀ + θv₁], M (v₁ − v₀)/Δt = (1−θ)F₀ + θF₁ + R̄.
    θ = ½ is the trapezoidal rule (Newmark's average acceleration) but rings at stick/slip
    switches; θ > ½ damps that and adds a numerical viscosity ≈ (θ−½)Δt K, reported in the
    energy budget as ``numerical`` (exact discrete identity).

Per step: the base velocities with no base forces (one back-substitution, or Xᵀb with
X = A⁻¹E kept per level when X is small), the condensed stick/slip/contact solve on the base
nodes (:mod:`.interface`, exact stick), one back-substitution for the whole field.  Stick
means v₁ = 0 at that node; contact means u_z,1 = 0.  A BDF2 step with a banded factor runs
in one compiled call up to its new state (:func:`.step_kernels.bdf2_fused_step`: the same LAPACK
back-substitutions, base solve and update, without the Python between them), then K u₁ (scipy) and
the compiled budget; ``ImplicitStepper.fused = False``
runs the parts as separate calls).  Per level of the
ladder: one banded Cholesky factorisation and the base condensation S = (EᵀA⁻¹E)⁻¹, the
latter by blocked solves for all base unit vectors at once
(:meth:`.linsolve.BandedCholesky.solve_many`).

Step-size control: a step is rejected and halved when F_T/F_N changed by more than
rtol·μ_S (``sliding_ratio_factor`` = 10 times that while the whole base slides: the peak is
past and the velocity limit resolves the slip; measured at L/H = 4, H/10 over three cycles,
μ_M of every cycle unchanged to 2e-4 and within 0.2 % of the explicit run), when a base velocity changed by more than 250·rtol·(max|v| + V), or when more than
``max_switch`` nodes changed stick/slip state (unless Δt is already below a quarter of the
shear-wave transit time of one element, below which fronts are resolved anyway); it is
doubled after ``grow_after`` steps in a row that used less than half of every allowance.

Explicit central difference (``solver.integrator = "explicit"``)
-----------------------------------------------------------------
Lumped mass, velocities at half steps, the viscous force from the previous half-step
velocity; Δt = cfl × the stable step of the damped system.  The friction of each base node
is a local scalar problem (:func:`frictionfem.friction.node_slip_speed`, called in
:mod:`.explicit_kernel`), again with exact stick; contact is node-wise too.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..loading import ramp_displacement, smoothstep
from .linsolve import factorise_spd
from .interface import InterfaceNotConverged, TensileContact, raise_for_code, solve_contact_interface
from .step_kernels import bdf2_budget, bdf2_fused_step, bdf2_rhs, bdf2_update


@dataclass
class Loading:
    """Time programme: P_ext ramped over ``preload_time``, held, then the rod pushed with a
    velocity ramped smoothly from 0 to V over ``ramp_time``."""

    P_ext: float
    V: float
    preload_time: float
    ramp_time: float

    @classmethod
    def from_config(cls, cfg) -> "Loading":
        """The time programme of a validated block config (its ``[loading]`` section)."""
        ld = cfg.loading
        return cls(ld.P_ext, ld.V, ld.preload_time, ld.ramp_time)

    @property
    def t_push(self) -> float:
        """Start of the push: the preload ramp plus an equal hold for viscous relaxation."""
        return 2.0 * self.preload_time

    def pressure(self, t: float) -> float:
        """Top pressure at time ``t``: P_ext times a smoothstep from 0 at t = 0 to 1 at ``preload_time`` (units of E)."""
        # the scalar smoothstep (numpy's costs ~10 µs a call, a tenth of a small step)
        q = min(max(t / self.preload_time, 0.0), 1.0)
        return self.P_ext * q * q * (3.0 - 2.0 * q)

    def U(self, t: float) -> float:
        """Rod displacement at time ``t`` (units of H): zero until :attr:`t_push`, then the smooth velocity ramp to V."""
        return ramp_displacement(t - self.t_push, self.V, self.ramp_time)

    def Udot(self, t: float) -> float:
        """Rod velocity at time ``t`` (units of √(E/ρ)): 0 before :attr:`t_push`, V · smoothstep over ``ramp_time``."""
        tau = t - self.t_push
        if tau <= 0.0:
            return 0.0
        if self.ramp_time <= 0.0:
            return self.V
        return self.V * float(smoothstep(tau / self.ramp_time))


@dataclass
class StepState:
    """What an integrator reports after an accepted step (the observables read it)."""

    step: int
    t: float
    dt: float
    u: np.ndarray
    v: np.ndarray
    U: float
    F_T: float
    P: float
    f_base: np.ndarray      # friction force on the block per base node
    N_base: np.ndarray      # normal force per base node
    v_base: np.ndarray      # slip velocity per base node
    state: np.ndarray       # -1/0/+1 per base node
    # energy increments of this step
    dW_rod: float = 0.0
    dW_top: float = 0.0
    dD_visc: float = 0.0
    dD_fric: float = 0.0
    dD_num: float = 0.0
    momentum_x: float = 0.0
    iterations: int = 0
    rejected: int = 0
    extra: dict = field(default_factory=dict)


def _friction_args(cfg):
    fr = cfg.friction
    return fr.law, fr.mu_S, fr.mu_K, fr.v_c


class ImplicitStepper:
    """Adaptive implicit θ-scheme with exact stick (see the module docstring)."""

    max_switch = 2
    grow_after = 3
    sliding_ratio_factor = 10.0
    # keep A⁻¹E for the trial velocities only when it is small: reading a dense X costs more
    # than a banded back-substitution once it passes a few MB (measured at H/40)
    max_dense_bytes = 4 * 2 ** 20
    # the base condensation solves for the base unit vectors in column blocks of at most this
    # size (two such arrays live at once): 64 MB keeps L/H = 16 at H/40 to 160 columns a block
    condense_bytes = 64 * 2 ** 20
    # the default BDF2 step runs in one compiled call up to K u1 (step_kernels.bdf2_fused_step) when the
    # step matrix has a banded factor; False keeps the parts as separate calls (the algorithm
    # before, kept for studies/bench_block.py --only f and for the tests)
    fused = True
    # the factorisation of the step matrix and the condensed base solve: a subclass with another
    # mesh or base layout (the 3D block) swaps these two
    factorise = staticmethod(factorise_spd)
    base_solve = staticmethod(solve_contact_interface)

    def __init__(self, ops, cfg, loading: Loading):
        from .accuracy import resolve
        cfg = resolve(cfg)              # the step caps of solver.accuracy (idempotent)
        self.ops, self.cfg, self.loading = ops, cfg, loading
        s = cfg.solver
        self.theta = s.theta
        self.dt_max, self.dt_min = s.dt_max, s.dt_min
        self.rtol, self.tol, self.max_iter = s.rtol, s.friction_tol, s.max_iter
        n = ops.ndof
        # prescribed: the rod's x-DOFs (and the z-DOF of a base node under the rod); the base
        # DOFs stay free and carry the contact and friction forces of the condensed problem
        presc = np.unique(np.concatenate([ops.fixed_z_extra, ops.rod_x]))
        self.unilateral = cfg.friction.contact == "unilateral"
        self.P = presc
        self.F = np.setdiff1d(np.arange(n), presc)
        pos = -np.ones(n, dtype=int)
        pos[self.F] = np.arange(self.F.size)
        self.b_loc = pos[ops.base_x]               # base x-DOFs inside F
        self.bz_loc = pos[ops.base_z]              # base z-DOFs inside F
        posP = -np.ones(n, dtype=int)
        posP[self.P] = np.arange(self.P.size)
        self.rod_locP = posP[ops.rod_x]
        self.zx_locP = posP[ops.fixed_z_extra]
        self.scheme = cfg.solver.scheme
        self.M = sp.diags(ops.m).tocsr()
        # the mass of the x-DOFs as a full-length vector (zero on z): x-momentum = m_x · v
        self.m_x = np.zeros(n)
        self.m_x[ops.x_dofs] = ops.m[ops.x_dofs]
        self._cache: dict[int, dict] = {}
        # smallest step worth resolving stick/slip switches at: a quarter of the shear-wave
        # transit time of one element
        cs = math.sqrt(ops.mu / cfg.material.rho)
        self.dt_front = 0.25 * min(ops.L / ops.nx, ops.min_element_height) / cs
        if s.resolve_fronts:
            # converged μ_M needs the mesh-scale front dynamics resolved (docs/results/speed_accuracy.md,
            # "Accuracy: μ_M of the first slip against the time step")
            self.dt_max = min(self.dt_max, self.dt_front)
            self.dt_min = min(self.dt_min, 0.5 * self.dt_max)
        if s.front_steps is not None and s.front_steps * self.dt_front < self.dt_max:
            # a cap of a few dt_front: on a mesh graded in height, 5 dt_front keeps μ_M converged in
            # distribution at the reference point (docs/results/speed_accuracy.md, "Converged by default")
            self.dt_max = s.front_steps * self.dt_front
            self.dt_min = min(self.dt_min, 0.5 * self.dt_max)
        # seconds: factorisation and condensation per ladder level, back-substitutions, the
        # base solve, every step() call in total (accepted and rejected) and the rejected ones
        self.timing = {"factorise": 0.0, "condense": 0.0, "solve": 0.0, "interface": 0.0, "fused": 0.0,
                       "step_total": 0.0, "rejected": 0.0}
        self.n_factorisations = 0
        self.rejections = {"interface": 0, "ratio": 0, "velocity": 0, "switch": 0}
        self._fargs = _friction_args(cfg)
        K = ops.K.tocsr()
        K.sort_indices()
        self._arr = {"K": K}

    def normal_load(self) -> float:
        """The nominal normal load F_N that the step control divides F_T by: P_ext·L per unit depth."""
        return self.cfg.loading.P_ext * self.cfg.geometry.L

    # -- per step size ---------------------------------------------------------------
    def coefficients(self, dt: float):
        """(a_M, a_C, c_u): A = a_M M + a_C (C + c_u K) and u₁ = c_u v₁ + d.

        θ-scheme: (1/Δt, θ, θΔt).  BDF2 at a constant step: (3/(2Δt), 1, 2Δt/3)."""
        if self.scheme == "theta":
            return 1.0 / dt, self.theta, self.theta * dt
        a0 = 1.5 / dt
        return a0, 1.0, 1.0 / a0

    def level(self, k: int) -> dict:
        """The factorised step matrices of step size Δt = dt_max · 2⁻ᵏ (built once, then cached).

        Parameters
        ----------
        k : int
            level of the step-size ladder (0 is ``solver.dt_max``).

        Returns
        -------
        dict
            the factor of the system matrix, the base condensation and the coefficients of that step size.
        """
        if k in self._cache:
            return self._cache[k]
        dt = self.dt_max * 2.0 ** (-k)
        aM, aC, cu = self.coefficients(dt)
        ops = self.ops
        t0 = time.perf_counter()
        A = (aM * self.M + aC * ops.C + (aC * cu) * ops.K).tocsr()
        bl = np.concatenate([self.b_loc, self.bz_loc])
        lu = self._factorise(A[self.F][:, self.F], bl)
        t1 = time.perf_counter()
        APF = A[self.P][:, self.F].tocsr()
        APP = A[self.P][:, self.P].tocsr()
        if hasattr(lu, "schur"):
            # a factor with the base last gives S as L_BB L_BBᵀ and its own split solves (no A⁻¹E)
            S = lu.schur()
            return self._keep_level(k, t0, t1, dict(dt=dt, lu=lu, S=S, APF=APF, APP=APP, X=None, bl=bl,
                                                    coef=(aM, aC, cu)))
        nbl = bl.size
        # G2 = Eᵀ A⁻¹ E, the base block of A⁻¹, from back-substitutions of the unit vectors of
        # the base DOFs; in column blocks, so the transient stays below 2·condense_bytes even
        # for long blocks (A⁻¹E in full is ndof × 2n_base: 0.5 GB at L/H = 16, H/40)
        keep = self.F.size * nbl * 8 <= self.max_dense_bytes
        X = np.zeros((self.F.size, nbl)) if keep else None
        G2 = np.empty((nbl, nbl))
        width = max(1, min(nbl, self.condense_bytes // (8 * self.F.size)))
        # banded factor: all columns of a block at once (matrix products instead of LAPACK's
        # column-by-column pbtrs, which streams the whole factor once per column)
        blocks = lu.dense_blocks() if hasattr(lu, "solve_many") else None
        for j0 in range(0, nbl, width):
            j1 = min(nbl, j0 + width)
            Eb = np.zeros((self.F.size, j1 - j0))
            Eb[bl[j0:j1], np.arange(j1 - j0)] = 1.0
            Xb = lu.solve_many(Eb, blocks) if blocks is not None else lu.solve(Eb)
            G2[:, j0:j1] = Xb[bl, :]
            if keep:
                X[:, j0:j1] = Xb
            del Eb, Xb
        del blocks
        G2 = 0.5 * (G2 + G2.T)
        S = np.linalg.inv(G2)
        S = 0.5 * (S + S.T)
        # keep A⁻¹E (dense) when small: then the trial base velocities are Xᵀb and a step
        # needs a single back-substitution
        return self._keep_level(k, t0, t1, dict(dt=dt, lu=lu, S=S, APF=APF, APP=APP, X=X, bl=bl,
                                                coef=(aM, aC, cu)))

    def _factorise(self, A_FF, bl):
        """The factor of the step matrix on the free DOFs (``bl``: the base DOFs in it, which a subclass's
        factor may order last)."""
        return self.factorise(A_FF)

    def _keep_level(self, k, t0, t1, lev):
        """Time, count and cache a ladder level (factorised at t0..t1, condensed up to now)."""
        t2 = time.perf_counter()
        self.timing["factorise"] += t1 - t0
        self.timing["condense"] += t2 - t1
        self.n_factorisations += 1
        lev["APF_T"] = lev["APF"].T.tocsr()
        self._cache[k] = lev
        return lev

    # -- one step --------------------------------------------------------------------
    def step(self, k, t, u, v, u_prev, v_prev, v0, s0, Ku=None, Ku_prev=None):
        """One step of size dt_max·2⁻ᵏ from (u, v); (u_prev, v_prev) is the state one step
        back (BDF2's history), v0/s0 the warm start of the base solve; Ku, Ku_prev (optional)
        are K u and K u_prev, kept from earlier steps so that BDF2 needs no product with K
        here.  The result carries K u₁ as ``Ku``."""
        lev = self.level(k)
        if self.scheme == "bdf2" and Ku is not None:
            return self._step_bdf2(lev, t, u, v, u_prev, v_prev, v0, s0, Ku, Ku_prev)
        ops, th, L = self.ops, self.theta, self.loading
        dt = lev["dt"]
        aM, aC, cu = lev["coef"]
        t1 = t + dt
        P0, P1 = L.pressure(t), L.pressure(t1)
        m = ops.m
        if self.scheme == "theta":
            d = u + dt * (1 - th) * v
            F0 = P0 * ops.f_top - ops.K @ u - ops.C @ v
            b = m * v / dt + (1 - th) * F0 + th * (P1 * ops.f_top - ops.K @ d)
        else:
            a1, a2 = -2.0 / dt, 0.5 / dt
            d = -(a1 * u + a2 * u_prev) / aM
            Kd = ops.K @ d
            b = P1 * ops.f_top - m * (a1 * v + a2 * v_prev) - Kd
        # u₁ = cu v₁ + d: the prescribed displacements fix the prescribed velocities
        vP = np.zeros(self.P.size)
        U1 = L.U(t1)
        vP[self.rod_locP] = (U1 - d[ops.rod_x]) / cu
        vP[self.zx_locP] = -d[ops.fixed_z_extra] / cu
        bF = b[self.F] - lev["APF_T"] @ vP
        sol, vF = self._solve_base(lev, bF, -d[ops.base_z] / cu, v0, s0, P1, t1)
        v1 = np.empty_like(v)
        v1[self.F] = vF
        v1[self.P] = vP
        R = lev["APF"] @ vF + lev["APP"] @ vP - b[self.P]
        rod_in = self._rod_inertia(dt, v1, v, v_prev)
        F_T = float(R[self.rod_locP].sum()) - rod_in
        u1 = cu * v1 + d
        u1[ops.rod_x] = U1  # exact (removes round-off drift)
        if self.unilateral:
            u1[ops.base_z] = np.where(sol.contact, 0.0, np.maximum(u1[ops.base_z], 0.0))
        vb = v1[ops.base_x].copy()
        Ku1 = ops.K @ u1
        du = u1 - u
        dW_rod = float(R[self.rod_locP] @ du[ops.rod_x])
        # friction (and, when a lifted node lands, the contact impulse) dissipate
        dD_fric = float(-(sol.f @ du[ops.base_x]) - (sol.N @ du[ops.base_z]))
        if self.scheme == "theta":
            # exact energy identity of the θ-scheme (see the docs)
            vth = du / dt
            dW_top = float(((1 - th) * P0 + th * P1) * (ops.f_top @ du))
            dD_visc = float(dt * (vth @ (ops.C @ vth)))
            dv = v1 - v
            dD_num = float((th - 0.5) * (du @ (ops.K @ du) + dv @ (m * dv)))
            mom_rate = float(self.m_x @ (v1 - v)) / dt - rod_in
        else:
            # BDF2: the physical powers over the step; its (small) numerical dissipation shows
            # up as the residual of the budget
            dW_top = float(P1 * (ops.f_top @ du))
            dD_visc = float(du @ (ops.C @ v1))
            dD_num = 0.0
            mom_rate = float(self.m_x @ (aM * v1 + a1 * v + a2 * v_prev)) - rod_in
        return dict(t=t1, dt=dt, u=u1, v=v1, U=U1, F_T=F_T, P=P1, f=sol.f, N=sol.N, vb=vb, mom_rate=mom_rate,
                    s=sol.state, it=sol.iterations, Ku=Ku1, dW_rod=dW_rod, dW_top=dW_top,
                    dD_visc=dD_visc, dD_fric=dD_fric, dD_num=dD_num, control=None)

    def _rod_inertia(self, dt, v1, v, v_prev) -> float:
        """The part of the rod's reaction that accelerates the nodes it holds: Σ m a over the rod's x-DOFs,
        with a the scheme's acceleration of the step.  F_T is the reaction without it, the force the block's
        stresses exert on the rod.  The rod moves on a smooth programme, so this part is m·Ü → 0; what the
        scheme makes of it is not: after a large cut of the step, the velocity the previous (long) step
        left at the rod differs from the programme's by O(Δt_prev²), and divided by the new step that
        difference became a spurious force spike in F_T (μ_M_first of 1.04 at L/H = 0.5, H/10, at the start
        of the push) and drove the step control down to solver.dt_min.  The energy budget keeps the whole
        reaction (the kinetic energy of those nodes is in the budget); the x-momentum balance leaves those
        nodes out of the momentum rate as F_T leaves out their inertia."""
        q = self.ops.rod_x
        m = self.ops.m[q]
        if self.scheme == "theta":
            acc = (v1[q] - v[q]) / dt
        else:
            acc = (1.5 * v1[q] - 2.0 * v[q] + 0.5 * v_prev[q]) / dt
        return float(m @ acc)

    def _solve_base(self, lev, bF, vz_target, v0, s0, P1, t1):
        """Trial base velocities, the condensed base solve, the final free velocities."""
        ts = time.perf_counter()
        lu = lev["lu"]
        split = hasattr(lu, "forward")
        if split:
            # one forward substitution now, one back substitution after the base solve
            y = lu.forward(bF)
            V_tr = lu.base_trial(y)
        elif lev["X"] is not None:
            V_tr = lev["X"].T @ bF
        else:
            V_tr = lu.solve(bF)[lev["bl"]]
        ti = time.perf_counter()
        law, mu_S, mu_K, v_c = self._fargs
        sol = self.base_solve(V_tr, vz_target, lev["S"], v0, s0, law, mu_S, mu_K, v_c,
                              unilateral=self.unilateral, tol=self.tol, max_iter=self.max_iter)
        tf = time.perf_counter()
        if not self.unilateral and P1 > 0 and np.any(sol.N < 0.0):
            self._tensile(int(np.argmin(sol.N)), sol.N, t1)
        if split:
            vF = lu.finish(y, np.concatenate([sol.f, sol.N]))
        else:
            rhsF = bF.copy()
            rhsF[self.b_loc] += sol.f
            rhsF[self.bz_loc] += sol.N
            vF = lu.solve(rhsF)
        te = time.perf_counter()
        self.timing["solve"] += (ti - ts) + (te - tf)
        self.timing["interface"] += tf - ti
        return sol, vF

    def _tensile(self, i, N, t1):
        """Raise :class:`TensileContact` for base node i (bilateral contact, N[i] < 0)."""
        ops = self.ops
        raise TensileContact(
            f"base normal force turned tensile at x = {ops.base_xcoord[i]:.4g} "
            f"(p = {N[i] / ops.trib[i]:.3g} at t = {t1:.6g}); u_z = 0 would need adhesion there. "
            "Set friction.contact = 'unilateral' to let the base lift off, or lower geometry.h.")

    def _fused_args(self, lev):
        """The constant arguments of :func:`.step_kernels.bdf2_fused_step` at this level (kept)."""
        fa = lev.get("fused")
        if fa is None:
            ops = self.ops
            X = lev["X"]
            use_X = X is not None
            law, mu_S, mu_K, v_c = self._fargs
            from ..friction import law_index
            apft, apf, app = lev["APF_T"], lev["APF"], lev["APP"]
            fa = (ops.m, ops.f_top, self.F, self.P, ops.rod_x, self.rod_locP, ops.fixed_z_extra,
                  self.zx_locP, ops.base_x, ops.base_z, self.b_loc, self.bz_loc, lev["bl"],
                  apft.indptr, apft.indices, apft.data, apf.indptr, apf.indices, apf.data,
                  app.indptr, app.indices, app.data, lev["lu"].cb,
                  X if use_X else np.zeros((0, 0)), use_X, np.ascontiguousarray(lev["S"]))
            fa = (fa, (law_index(law), float(mu_S), float(mu_K), float(v_c), bool(self.unilateral),
                       float(self.tol), int(self.max_iter)))
            lev["fused"] = fa
        return fa

    def _step_fused(self, lev, t, u, v, u_prev, v_prev, v0, s0, Ku, Ku_prev):
        """The default step in one compiled call up to the new state (:func:`.step_kernels.bdf2_fused_step`),
        then K u₁ and the budget: the same
        equations and parts as :meth:`_step_bdf2`, without the Python between them."""
        L = self.loading
        dt = lev["dt"]
        t1 = t + dt
        P1 = L.pressure(t1)
        U1 = L.U(t1)
        const, fr = self._fused_args(lev)
        ts = time.perf_counter()
        code, it, itens, u1, v1, f, N, state, F_T, b, Kd, R = bdf2_fused_step(
            dt, P1, U1, u, u_prev, v, v_prev, Ku, Ku_prev, *const, v0, s0, *fr)
        self.timing["fused"] += time.perf_counter() - ts
        if code == 4:
            self._tensile(itens, N, t1)
        if code == 5:
            raise ValueError("pbtrs failed in the fused step")
        raise_for_code(code, it, self.max_iter)
        rod_in = self._rod_inertia(dt, v1, v, v_prev)
        F_T -= rod_in
        ops = self.ops
        Ku1 = self._arr["K"] @ u1
        (dW_rod, dW_top, dD_visc, dD_fric, mom_rate, vb, vmax, dvb, nswitch, all0, all1, f_sum, N_sum,
         vb_max) = bdf2_budget(
            dt, P1, u, u1, v, v1, v_prev, b, Kd, Ku1, R, ops.m, self.m_x, ops.f_top, self.F, self.P,
            ops.rod_x, self.rod_locP, ops.base_x, ops.base_z, self.b_loc, self.bz_loc, f, N, s0, state, v0)
        return dict(t=t1, dt=dt, u=u1, v=v1, U=U1, F_T=F_T, P=P1, f=f, N=N, vb=vb, mom_rate=mom_rate - rod_in,
                    s=state, it=it, Ku=Ku1, dW_rod=dW_rod, dW_top=dW_top,
                    dD_visc=dD_visc, dD_fric=dD_fric, dD_num=0.0,
                    control=(vmax, dvb, nswitch, all0, all1),
                    sums={"f_sum": f_sum, "N_sum": N_sum, "max_slip_rate": vb_max})

    def _step_bdf2(self, lev, t, u, v, u_prev, v_prev, v0, s0, Ku, Ku_prev):
        """The default step (BDF2 with K u kept): the vector work in two compiled passes
        (:mod:`.step_kernels`), the same equations as the numpy path of :meth:`step`; with
        :attr:`fused` and a banded factor, the step up to its new state in one compiled call (:meth:`_step_fused`)."""
        if self.fused and hasattr(lev["lu"], "cb"):
            return self._step_fused(lev, t, u, v, u_prev, v_prev, v0, s0, Ku, Ku_prev)
        ops, L, a = self.ops, self.loading, self._arr
        dt = lev["dt"]
        t1 = t + dt
        P1 = L.pressure(t1)
        U1 = L.U(t1)
        apft, apf, app = lev["APF_T"], lev["APF"], lev["APP"]
        bF, b, d, Kd, vP = bdf2_rhs(dt, P1, U1, u, u_prev, v, v_prev, Ku, Ku_prev, ops.m, ops.f_top,
                                    self.F, self.P, ops.rod_x, self.rod_locP, ops.fixed_z_extra, self.zx_locP,
                                    apft.indptr, apft.indices, apft.data)
        vz_target = d[ops.base_z] * (-1.5 / dt)
        sol, vF = self._solve_base(lev, bF, vz_target, v0, s0, P1, t1)
        u1, v1, R, F_T = bdf2_update(dt, U1, vF, vP, b, d, self.F, self.P, apf.indptr, apf.indices, apf.data,
                                     app.indptr, app.indices, app.data, ops.rod_x, self.rod_locP, ops.base_z,
                                     sol.contact, self.unilateral)
        rod_in = self._rod_inertia(dt, v1, v, v_prev)
        F_T -= rod_in
        Ku1 = a["K"] @ u1
        (dW_rod, dW_top, dD_visc, dD_fric, mom_rate, vb, vmax, dvb, nswitch, all0, all1, f_sum, N_sum,
         vb_max) = bdf2_budget(
            dt, P1, u, u1, v, v1, v_prev, b, Kd, Ku1, R, ops.m, self.m_x, ops.f_top, self.F, self.P,
            ops.rod_x, self.rod_locP, ops.base_x, ops.base_z, self.b_loc, self.bz_loc, sol.f, sol.N,
            s0, sol.state, v0)
        return dict(t=t1, dt=dt, u=u1, v=v1, U=U1, F_T=F_T, P=P1, f=sol.f, N=sol.N, vb=vb, mom_rate=mom_rate - rod_in,
                    s=sol.state, it=sol.iterations, Ku=Ku1, dW_rod=dW_rod, dW_top=dW_top,
                    dD_visc=dD_visc, dD_fric=dD_fric, dD_num=0.0,
                    control=(vmax, dvb, nswitch, all0, all1),
                    sums={"f_sum": f_sum, "N_sum": N_sum, "max_slip_rate": vb_max})

    def run(self, t_end=math.inf):
        """Advance from rest, yielding a :class:`StepState` after every accepted step.

        Parameters
        ----------
        t_end : float
            time at which to stop (units of H√(ρ/E)); by default the caller stops the iteration.

        Yields
        ------
        StepState
            t, U, u, v, the base state, F_T, Δt of each accepted step.

        Raises
        ------
        frictionfem.block.interface.InterfaceNotConverged
            when the base solve fails at the smallest step size.
        frictionfem.block.interface.TensileContact
            when a base node turns tensile under bilateral contact (the message names the place and time).
        """
        ops, cfg = self.ops, self.cfg
        n = ops.ndof
        u = np.zeros(n)
        v = np.zeros(n)
        u_prev, v_prev = u, v
        Ku = Ku_prev = np.zeros(n)
        nb = ops.base_x.size
        f = np.zeros(nb)
        s = np.zeros(ops.base_z.size, dtype=np.int8)       # one state per base node
        t = 0.0
        h_prev = None
        k = 0
        # the ladder dt_max·2⁻ᵏ, k = 0..kmax; a fixed-step run has the top rung only
        kmax = max(0, int(math.ceil(math.log2(self.dt_max / self.dt_min)))) if cfg.solver.adaptive else 0
        FN = self.normal_load()
        mu_S = cfg.friction.mu_S
        ratio0 = 0.0
        vb0 = np.zeros(nb)
        step = 0
        rejected = 0
        easy = 0
        while t < t_end:
            h = self.dt_max * 2.0 ** (-k)
            # BDF2 always at a constant step: after a change of step size (and at the start)
            # the state one *new* step back is interpolated from the last two (Taylor with the
            # finite-difference acceleration), so each step size of the ladder needs one
            # factorisation and the scheme stays second order
            if h_prev is None or h != h_prev:
                acc = (v - v_prev) / h_prev if h_prev else np.zeros_like(v)
                u_hist = u - h * v + (0.5 * h * h) * acc
                v_hist = v - h * acc
                Ku_hist = self.ops.K @ u_hist
            else:
                u_hist, v_hist, Ku_hist = u_prev, v_prev, Ku_prev
            tic = time.perf_counter()
            try:
                r = self.step(k, t, u, v, u_hist, v_hist, vb0, s, Ku, Ku_hist)
            except InterfaceNotConverged as e:
                toc = time.perf_counter() - tic
                self.timing["step_total"] += toc
                self.timing["rejected"] += toc
                if k >= kmax:
                    if not cfg.solver.adaptive:
                        hint = (f"at the fixed step solver.dt_max = {self.dt_max:g} (solver.adaptive = false, "
                                "no step is halved): lower solver.dt_max")
                    else:
                        hint = (f"even at the smallest step {h:.3g} (solver.dt_min = {self.dt_min:g}): lower "
                                "solver.dt_min or raise solver.max_iter")
                    raise InterfaceNotConverged(f"the base stick/slip solve did not converge at t = {t:.6g} {hint} "
                                                f"({e})", e.iterations) from e
                self.rejections["interface"] += 1
                k += 1
                rejected += 1
                continue
            toc = time.perf_counter() - tic
            self.timing["step_total"] += toc
            ratio1 = r["F_T"] / FN
            dratio = abs(ratio1 - ratio0)
            if r["control"] is not None:
                vmax, dvb, nswitch, all0, all1 = r["control"]
            else:
                vmax = max(np.max(np.abs(vb0), initial=0.0), np.max(np.abs(r["vb"]), initial=0.0))
                dvb = np.max(np.abs(r["vb"] - vb0), initial=0.0)
                nswitch = int(np.count_nonzero(r["s"] != s))
                all0, all1 = bool(np.all(s != 0)), bool(np.all(r["s"] != 0))
            lim_r = self.rtol * mu_S
            if all0 and all1:
                # the whole base slides: the peak is behind us; the velocity limit resolves
                # the dynamics of the slip
                lim_r *= self.sliding_ratio_factor
            lim_v = 250.0 * self.rtol * (vmax + self.cfg.loading.V)
            q = max(dratio / lim_r, dvb / lim_v)
            switch_ok = nswitch <= self.max_switch or r["dt"] <= self.dt_front
            if (q > 1.0 or not switch_ok) and k < kmax:
                if not switch_ok:
                    self.rejections["switch"] += 1
                elif dratio / lim_r > 1.0:
                    self.rejections["ratio"] += 1
                else:
                    self.rejections["velocity"] += 1
                self.timing["rejected"] += toc
                k += 1
                rejected += 1
                continue
            step += 1
            u_prev, v_prev, Ku_prev = u, v, Ku
            Ku = r["Ku"]
            h_prev = r["dt"]
            t, u, v, f, s = r["t"], r["u"], r["v"], r["f"], r["s"]
            ratio0, vb0 = ratio1, r["vb"]
            yield StepState(step=step, t=t, dt=r["dt"], u=u, v=v, U=r["U"], F_T=r["F_T"], P=r["P"],
                            f_base=f, N_base=r["N"], v_base=r["vb"], state=s,
                            dW_rod=r["dW_rod"], dW_top=r["dW_top"], dD_visc=r["dD_visc"],
                            dD_fric=r["dD_fric"], dD_num=r["dD_num"],
                            momentum_x=float(self.m_x @ v),
                            iterations=r["it"], rejected=rejected,
                            extra={"momentum_rate": r["mom_rate"], "Ku": Ku, **r.get("sums", {})})
            rejected = 0
            # grow after a few easy steps in a row
            easy = easy + 1 if (q < 0.5 and nswitch <= self.max_switch // 2) else 0
            if easy >= self.grow_after and k > 0:
                k -= 1
                easy = 0


class ExplicitStepper:
    """Central difference with lumped mass and exact node-wise stick (the reference).

    The step loop runs compiled (:mod:`.explicit_kernel`) in chunks of about
    ``record_dt`` time units; one :class:`StepState` is reported per chunk, carrying in
    ``extra`` what the chunk saw (largest F_T, nodes that slipped, whole base slipping)."""

    record_dt = 0.05

    def __init__(self, ops, cfg, loading: Loading):
        self.ops, self.cfg, self.loading = ops, cfg, loading
        self.dt = cfg.solver.cfl * stable_dt(ops)
        self.chunk = max(1, int(round(self.record_dt / self.dt)))
        # slip speed above which a base node counts as unstuck for the front tip (only recorded)
        self.front_threshold = cfg.fronts.threshold
        self.timing = {"step": 0.0}
        self.n_substeps = 0

    def run(self, t_end=math.inf):
        """Advance from rest in compiled chunks of about :attr:`record_dt` up to ``t_end`` (as for
        :meth:`ImplicitStepper.run`), yielding one :class:`StepState` per chunk: the state at its end,
        with in ``extra`` what the chunk saw (largest F_T, nodes that slipped, whole base slipping).

        Raises
        ------
        frictionfem.block.interface.TensileContact
            when a base node turns tensile under bilateral contact.
        """
        from ..friction import law_index
        from .explicit_kernel import explicit_chunk
        ops, cfg, L = self.ops, self.cfg, self.loading
        fr = cfg.friction
        law_id = law_index(fr.law)
        n = ops.ndof
        dt = self.dt
        K, C = ops.K.tocsr(), ops.C.tocsr()
        K.sort_indices()
        C.sort_indices()
        u = np.zeros(n)
        vh = np.zeros(n)
        nb = ops.base_x.size
        fb = np.zeros(nb)
        N = np.zeros(nb)
        state = np.zeros(nb, dtype=np.int8)
        t = 0.0
        step = 0
        mx = ops.m[ops.x_dofs]
        mom0 = 0.0
        while t < t_end:
            slipped = np.zeros(nb, dtype=np.bool_)
            t_switch = np.full(nb, np.nan)
            acc = np.zeros(9)
            acc[5] = -np.inf
            t_start = t
            t0 = time.perf_counter()
            t, all_once, vmax, tensile = explicit_chunk(
                self.chunk, t, dt, u, vh, ops.m, K.indptr, K.indices, K.data, C.indptr, C.indices, C.data,
                ops.f_top, L.P_ext, L.preload_time, L.V, L.t_push, L.ramp_time,
                ops.base_x, ops.base_z, ops.rod_x, ops.fixed_z_extra, law_id, fr.mu_S, fr.mu_K, fr.v_c,
                fr.contact == "unilateral", fb, N, state, slipped, acc, self.front_threshold, t_switch)
            self.timing["step"] += time.perf_counter() - t0
            self.n_substeps += self.chunk
            if tensile >= 0:
                raise TensileContact(
                    f"base normal force turned tensile at x = {ops.base_xcoord[tensile]:.4g} (t = {t:.6g}); "
                    "set friction.contact = 'unilateral' to let the base lift off")
            step += 1
            mom = float(mx @ vh[ops.x_dofs])
            span = t - t_start
            yield StepState(step=step, t=t, dt=dt, u=u, v=vh, U=L.U(t), F_T=float(acc[4]), P=L.pressure(t),
                            f_base=fb.copy(), N_base=N.copy(), v_base=vh[ops.base_x].copy(), state=state.copy(),
                            dW_rod=float(acc[0]), dW_top=float(acc[1]), dD_visc=float(acc[2]),
                            dD_fric=float(acc[3]), dD_num=0.0, momentum_x=mom,
                            extra={"slipped_any": slipped, "all_slipped": bool(all_once), "t_switch": t_switch,
                                   "F_T_max": float(acc[5]), "U_at_max": float(acc[6]), "t_at_max": float(acc[7]),
                                   "force_residual": float(acc[8]) / span - (mom - mom0) / span,
                                   "max_slip_rate": float(vmax)})
            mom0 = mom


def stable_dt(ops) -> float:
    """Stable step of central difference with lumped mass and Kelvin–Voigt damping taken
    explicitly: Δt ≤ 2/ω_max (√(1+ζ²) − ζ), with ω_max² = λ_max(M⁻¹K), ζ = λ_max(M⁻¹C)/(2ω_max)."""
    mi = 1.0 / np.sqrt(ops.m)
    Dm = sp.diags(mi)
    Ks = (Dm @ ops.K @ Dm).tocsr()
    Cs = (Dm @ ops.C @ Dm).tocsr()
    # a fixed start vector: ARPACK's random one made Δt, and so an explicit run, differ between
    # identical runs (by ~1e-7 at H/20 with tol = 1e-3)
    v0 = np.random.default_rng(0).standard_normal(Ks.shape[0])
    lk = float(spla.eigsh(Ks, k=1, which="LA", return_eigenvectors=False, tol=1e-3, v0=v0)[0])
    lc = float(spla.eigsh(Cs, k=1, which="LA", return_eigenvectors=False, tol=1e-3, v0=v0)[0]) if Cs.nnz else 0.0
    w = math.sqrt(max(lk, 1e-300))
    zeta = lc / (2.0 * w)
    return 2.0 / w * (math.sqrt(1.0 + zeta * zeta) - zeta)
