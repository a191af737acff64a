"""Time integrators of the block: implicit adaptive θ-scheme (default) and explicit central
difference (the reference).  Both yield a :class:`StepState` after every accepted step and
know nothing of observables or files.

Equations:  M v̇ = f_top(t) − K u − C v + R,  u̇ = v,  with R the base friction forces, the
base normal reactions (u_z = 0) and the rod reaction (u_x = U(t) on the rod nodes).

Implicit θ-scheme (``solver.integrator = "implicit"``)
------------------------------------------------------
    u₁ = u₀ + Δt[(1−θ) v₀ + θ v₁]
    M (v₁ − v₀)/Δt = (1−θ) F₀ + θ F₁ + R̄,   F = f_top − K u − C v

with R̄ the step-average constraint and friction forces.  θ = ½ is the trapezoidal rule
(Newmark's average acceleration, energy conserving); θ > ½ adds a little numerical damping
of the highest frequencies (default 0.55), which the energy budget reports as ``numerical``.
Eliminating u₁ leaves  A v₁ = b + R̄  with  A = M/Δt + θC + θ²Δt K, symmetric positive
definite and constant for a given Δt: it is factorised once per step size of the ladder
Δt = dt_max·2⁻ᵏ and reused.  Per step: one trial back-substitution with zero friction, the
condensed stick/slip solve on the base nodes (:mod:`.interface`, exact stick), one more
back-substitution.  Stick means v₁ = 0 at that node.

Step-size control: a step is rejected and halved when F_T/F_N changed by more than
rtol·μ_S, when a base velocity changed by more than 0.25·(max|v| + v_c), or when more than
``max_switch`` nodes changed stick/slip state (unless Δt is already below a quarter of
the shear-wave transit time of one element, below which fronts are resolved anyway); it is
doubled after a step that used less than half of every allowance.

Explicit central difference (``solver.integrator = "explicit"``)
-----------------------------------------------------------------
Lumped mass, velocities at half steps, the viscous force from the previous half-step
velocity; Δt = cfl × the stable step of the damped system.  The friction of each base node
is a local scalar problem (:func:`frictionfem.friction.local_slip_speed`), again with exact
stick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..friction import local_slip_speed
from .interface import InterfaceNotConverged, TensileContact, solve_contact_interface


def smoothstep(s):
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass
class Loading:
    """Time programme: P_ext ramped over ``preload_time``, held, then the rod pushed with a
    velocity ramped smoothly from 0 to V over ``ramp_time``."""

    P_ext: float
    V: float
    preload_time: float
    ramp_time: float

    @property
    def t_push(self) -> float:
        """Start of the push: the preload ramp plus an equal hold for viscous relaxation."""
        return 2.0 * self.preload_time

    def pressure(self, t: float) -> float:
        return self.P_ext * float(smoothstep(t / self.preload_time))

    def U(self, t: float) -> float:
        tau = t - self.t_push
        if tau <= 0.0:
            return 0.0
        if self.ramp_time <= 0.0:
            return self.V * tau
        s = tau / self.ramp_time
        if s < 1.0:
            return self.V * self.ramp_time * (s ** 3 - 0.5 * s ** 4)
        return self.V * self.ramp_time * (0.5 + (s - 1.0))

    def Udot(self, t: float) -> float:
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

    def __init__(self, ops, cfg, loading: Loading):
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
        self.M = sp.diags(ops.m).tocsr()
        self._cache: dict[int, dict] = {}
        # smallest step worth resolving stick/slip switches at: a quarter of the shear-wave
        # transit time of one element
        cs = math.sqrt(ops.mu / cfg.material.rho)
        self.dt_front = 0.25 * cfg.mesh.element_size / cs
        self.timing = {"factorise": 0.0, "condense": 0.0, "solve": 0.0, "interface": 0.0}
        self.n_factorisations = 0
        self.rejections = {"interface": 0, "ratio": 0, "velocity": 0, "switch": 0}

    # -- per step size ---------------------------------------------------------------
    def level(self, k: int) -> dict:
        if k in self._cache:
            return self._cache[k]
        import time
        dt = self.dt_max * 2.0 ** (-k)
        th = self.theta
        ops = self.ops
        t0 = time.perf_counter()
        A = (self.M / dt + th * ops.C + (th * th * dt) * ops.K).tocsr()
        AFF = A[self.F][:, self.F].tocsc()
        lu = spla.splu(AFF, permc_spec="MMD_AT_PLUS_A")
        t1 = time.perf_counter()
        bl = np.concatenate([self.b_loc, self.bz_loc])
        E = np.zeros((self.F.size, bl.size))
        E[bl, np.arange(bl.size)] = 1.0
        X = lu.solve(E)
        APF = A[self.P][:, self.F].tocsr()
        APP = A[self.P][:, self.P].tocsr()
        G2 = X[bl, :]
        G2 = 0.5 * (G2 + G2.T)
        t2 = time.perf_counter()
        self.timing["factorise"] += t1 - t0
        self.timing["condense"] += t2 - t1
        self.n_factorisations += 1
        lev = {"dt": dt, "lu": lu, "G2": G2, "APF": APF, "APP": APP}
        self._cache[k] = lev
        return lev

    # -- one step --------------------------------------------------------------------
    def step(self, k, t, u, v, f0, N0, s0):
        import time
        ops, th, L = self.ops, self.theta, self.loading
        lev = self.level(k)
        dt = lev["dt"]
        t1 = t + dt
        P0, P1 = L.pressure(t), L.pressure(t1)
        Ku = ops.K @ u
        F0 = P0 * ops.f_top - Ku - ops.C @ v
        b = ops.m * v / dt + (1 - th) * F0 + th * (P1 * ops.f_top - Ku - (dt * (1 - th)) * (ops.K @ v))
        vP = np.zeros(self.P.size)
        U0, U1 = L.U(t), L.U(t1)
        urod0 = u[ops.rod_x]
        vP[self.rod_locP] = (U1 - urod0 - dt * (1 - th) * v[ops.rod_x]) / (th * dt)
        bF = b[self.F] - lev["APF"].T @ vP
        ts = time.perf_counter()
        vF_tr = lev["lu"].solve(bF)
        ti = time.perf_counter()
        vx_tr = vF_tr[self.b_loc]
        vz_tr = vF_tr[self.bz_loc]
        uz0, vz0 = u[ops.base_z], v[ops.base_z]
        vz_target = -(uz0 + dt * (1 - th) * vz0) / (th * dt)
        law, mu_S, mu_K, v_c = _friction_args(self.cfg)
        s_in = np.where(s0 == 2, 0, s0).astype(np.int8)
        sol = solve_contact_interface(vx_tr, vz_tr, vz_target, lev["G2"], f0, N0, s_in, s0 != 2,
                                      law, mu_S, mu_K, v_c, unilateral=self.unilateral,
                                      tol=self.tol, max_iter=self.max_iter)
        tf = time.perf_counter()
        if not self.unilateral and np.any(sol.N < 0.0) and P1 > 0:
            i = int(np.argmin(sol.N))
            raise TensileContact(
                f"base normal force turned tensile at x = {ops.base_xcoord[i]:.4g} "
                f"(p = {sol.N[i] / ops.trib[i]:.3g} at t = {t1:.6g}); u_z = 0 would need adhesion there. "
                "Set friction.contact = 'unilateral' to let the base lift off, or lower geometry.h.")
        rhsF = bF.copy()
        rhsF[self.b_loc] += sol.f
        rhsF[self.bz_loc] += sol.N
        vF = lev["lu"].solve(rhsF)
        te = time.perf_counter()
        self.timing["solve"] += (ti - ts) + (te - tf)
        self.timing["interface"] += tf - ti
        v1 = np.zeros_like(v)
        v1[self.F] = vF
        v1[self.P] = vP
        R = lev["APF"] @ vF + lev["APP"] @ vP - b[self.P]
        F_T = float(R[self.rod_locP].sum())
        du = dt * ((1 - th) * v + th * v1)
        u1 = u + du
        u1[ops.rod_x] = U1  # exact (removes round-off drift)
        vb = v1[ops.base_x].copy()
        # energy increments (exact identity of the scheme, see docs)
        vth = du / dt
        dW_rod = float(R[self.rod_locP] @ du[ops.rod_x])
        dW_top = float(((1 - th) * P0 + th * P1) * (ops.f_top @ du))
        dD_visc = float(dt * (vth @ (ops.C @ vth)))
        # friction (and, when a lifted node lands, the contact impulse) dissipate
        dD_fric = float(-(sol.f @ du[ops.base_x]) - (sol.N @ du[ops.base_z]))
        dv = v1 - v
        dD_num = float((th - 0.5) * (du @ (ops.K @ du) + dv @ (ops.m * dv)))
        if self.unilateral:
            u1[ops.base_z] = np.where(sol.contact, 0.0, np.maximum(u1[ops.base_z], 0.0))
        return dict(t=t1, dt=dt, u=u1, v=v1, U=U1, F_T=F_T, P=P1, f=sol.f, N=sol.N, vb=vb,
                    s=sol.state, it=sol.iterations, dW_rod=dW_rod, dW_top=dW_top,
                    dD_visc=dD_visc, dD_fric=dD_fric, dD_num=dD_num)

    def run(self, t_end=math.inf):
        ops, cfg = self.ops, self.cfg
        n = ops.ndof
        u = np.zeros(n)
        v = np.zeros(n)
        nb = ops.base_x.size
        f = np.zeros(nb)
        N = np.zeros(nb)
        s = np.zeros(nb, dtype=np.int8)
        t = 0.0
        # start small: the pressure ramp begins smoothly, no need, but the first steps of the
        # push are resolved by the controller anyway
        k = 0
        kmax = max(0, int(math.ceil(math.log2(self.dt_max / self.dt_min))))
        FN = cfg.loading.P_ext * cfg.geometry.L
        mu_S, v_c = cfg.friction.mu_S, cfg.friction.v_c
        ratio0 = 0.0
        vb0 = np.zeros(nb)
        step = 0
        rejected = 0
        while t < t_end:
            try:
                r = self.step(k, t, u, v, f, N, s)
            except InterfaceNotConverged:
                if k >= kmax:
                    raise
                self.rejections["interface"] += 1
                k += 1
                rejected += 1
                continue
            ratio1 = r["F_T"] / FN
            dratio = abs(ratio1 - ratio0)
            vmax = max(np.max(np.abs(vb0), initial=0.0), np.max(np.abs(r["vb"]), initial=0.0))
            dvb = np.max(np.abs(r["vb"] - vb0), initial=0.0)
            nswitch = int(np.count_nonzero(r["s"] != s))
            lim_r = self.rtol * mu_S
            lim_v = 0.25 * (vmax + v_c)
            q = max(dratio / lim_r, dvb / lim_v)
            switch_ok = nswitch <= self.max_switch or r["dt"] <= self.dt_front
            if (q > 1.0 or not switch_ok) and k < kmax:
                if not switch_ok:
                    self.rejections["switch"] += 1
                elif dratio / lim_r > 1.0:
                    self.rejections["ratio"] += 1
                else:
                    self.rejections["velocity"] += 1
                k += 1
                rejected += 1
                continue
            step += 1
            t, u, v, f, N, s = r["t"], r["u"], r["v"], r["f"], r["N"], r["s"]
            ratio0, vb0 = ratio1, r["vb"]
            yield StepState(step=step, t=t, dt=r["dt"], u=u, v=v, U=r["U"], F_T=r["F_T"], P=r["P"],
                            f_base=f, N_base=r["N"], v_base=r["vb"], state=s,
                            dW_rod=r["dW_rod"], dW_top=r["dW_top"], dD_visc=r["dD_visc"],
                            dD_fric=r["dD_fric"], dD_num=r["dD_num"],
                            momentum_x=float(ops.m[ops.x_dofs] @ v[ops.x_dofs]),
                            iterations=r["it"], rejected=rejected)
            rejected = 0
            if q < 0.5 and nswitch <= self.max_switch // 2 and k > 0:
                k -= 1


class ExplicitStepper:
    """Central difference with lumped mass and exact node-wise stick (the reference)."""

    def __init__(self, ops, cfg, loading: Loading):
        self.ops, self.cfg, self.loading = ops, cfg, loading
        self.dt = cfg.solver.cfl * stable_dt(ops)
        self.timing = {"step": 0.0}

    def run(self, t_end=math.inf):
        ops, cfg, L = self.ops, self.cfg, self.loading
        law, mu_S, mu_K, v_c = _friction_args(cfg)
        n = ops.ndof
        dt = self.dt
        m = ops.m
        u = np.zeros(n)
        vh = np.zeros(n)          # v at t - dt/2
        t = 0.0
        nb = ops.base_x.size
        bx, bz, rx = ops.base_x, ops.base_z, ops.rod_x
        zfix = np.concatenate([bz, ops.fixed_z_extra])
        s = np.zeros(nb, dtype=np.int8)
        step = 0
        c = dt / m[bx]
        while t < t_end:
            P0 = L.pressure(t)
            Fint = P0 * ops.f_top - ops.K @ u - ops.C @ vh
            vn = vh + dt * Fint / m
            # base normal: keep v_z = 0; reaction R_z = -Fint_z
            N = -Fint[bz]
            vn[zfix] = 0.0
            # rod: exact displacement U(t+dt)
            U1 = L.U(t + dt)
            vrod = (U1 - u[rx]) / dt
            R_rod = m[rx] * (vrod - vh[rx]) / dt - Fint[rx]
            vn[rx] = vrod
            # base friction, node by node
            a = vn[bx]
            if np.any(N < 0.0) and P0 > 0:
                i = int(np.argmin(N))
                raise TensileContact(
                    f"base normal force turned tensile at x = {ops.base_xcoord[i]:.4g} (t = {t:.6g})")
            w = local_slip_speed(a, c, np.maximum(N, 0.0), law, mu_S, mu_K, v_c)
            vb = np.sign(a) * w
            fb = (vb - a) / c
            vn[bx] = vb
            s = np.where(w > 0.0, np.sign(a), 0).astype(np.int8)
            du = dt * vn
            vmid = 0.5 * (vh + vn)
            dW_rod = float(R_rod @ du[rx])
            dW_top = float(P0 * (ops.f_top @ du))
            dD_visc = float(dt * (vh @ (ops.C @ vn)))
            dD_fric = float(-(fb @ du[bx]))
            u = u + du
            t = t + dt
            step += 1
            yield StepState(step=step, t=t, dt=dt, u=u, v=vn, U=U1, F_T=float(R_rod.sum()), P=P0,
                            f_base=fb, N_base=N, v_base=vb, state=s,
                            dW_rod=dW_rod, dW_top=dW_top, dD_visc=dD_visc, dD_fric=dD_fric,
                            dD_num=0.0, momentum_x=float(m[ops.x_dofs] @ vn[ops.x_dofs]),
                            extra={"v_mid": vmid})
            vh = vn


def stable_dt(ops) -> float:
    """Stable step of central difference with lumped mass and Kelvin–Voigt damping taken
    explicitly: Δt ≤ 2/ω_max (√(1+ζ²) − ζ), with ω_max² = λ_max(M⁻¹K), ζ = λ_max(M⁻¹C)/(2ω_max)."""
    mi = 1.0 / np.sqrt(ops.m)
    Dm = sp.diags(mi)
    Ks = (Dm @ ops.K @ Dm).tocsr()
    Cs = (Dm @ ops.C @ Dm).tocsr()
    lk = float(spla.eigsh(Ks, k=1, which="LA", return_eigenvectors=False, tol=1e-3)[0])
    lc = float(spla.eigsh(Cs, k=1, which="LA", return_eigenvectors=False, tol=1e-3)[0]) if Cs.nnz else 0.0
    w = math.sqrt(max(lk, 1e-300))
    zeta = lc / (2.0 * w)
    return 2.0 / w * (math.sqrt(1.0 + zeta * zeta) - zeta)
