"""Numerics of the 1D viscoelastic sheet (derivation and assumptions: docs/oned.md).

    ρH ü = H ∂x(E' ∂x u + η' ∂x u̇) − τ_f,   u(0,t) = U(t),   σ(L,t) = 0,

linear finite elements in x (lumped mass), backward Euler in time with adaptive Δt, and at
every step an exact stick/slip solve: each friction node is either stuck (its velocity is 0,
a constraint; its reaction must satisfy |f| ≤ μ_S N) or slipping with f = −μ(|v|) N sgn v
(laws from :mod:`frictionfem.friction`).  The step is solved by an active-set loop around a
Newton solve of the slipping nodes on the banded system; a node leaves the stuck set when its
reaction exceeds μ_S N (its first velocity guess from :func:`frictionfem.friction.local_slip_speed`)
and enters it when its velocity would reverse.

Option ``oned.shear_lag``: two fields per node, the thickness-mean displacement u (the sheet)
and the base-layer displacement s (where friction acts), coupled by the interfacial
Kelvin–Voigt shear-lag stress k(u − s) + c(u̇ − ṡ), k = 3G/H, c = 3η1/H.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import solve_banded

from ..fronts import front_extent as _front
from ..fronts import two_line_front
from ..loading import ramp_displacement
from ..friction import dmu, law_index, local_slip_speed, mu
from ..result import Result
from .theory import sheet_modulus, sheet_viscosity

__all__ = ["simulate", "Result", "Sheet", "rod_displacement", "ENGINES"]


class TensileContact(RuntimeError):
    """The base pressure turned tensile (the 'moment' profile at a large F_T)."""


def rod_displacement(t: float, V: float, ramp: float) -> float:
    """U(t): velocity ramped smoothly (smoothstep) from 0 to V over ``ramp`` (as the block)."""
    return ramp_displacement(t, V, ramp)


class Sheet:
    """Discrete operators. Full dof vector: pure model [u_0..u_{N-1}]; shear lag
    [u_0, s_0, u_1, s_1, ...]. Dof 0 (u_0) is prescribed by the rod."""

    def __init__(self, cfg):
        g, m, o = cfg.geometry, cfg.material, cfg.oned
        self.cfg = cfg
        N = o.n_nodes
        self.N = N
        self.L, self.H = g.L, g.H
        self.x = np.linspace(0.0, g.L, N)
        dx = g.L / (N - 1)
        self.dx = dx
        w = np.full(N, dx)
        w[0] = w[-1] = 0.5 * dx
        self.w = w                                  # tributary lengths of the friction nodes
        self.E1 = sheet_modulus(m.E, m.nu)
        self.eta1 = o.eta_eff if o.eta_eff is not None else sheet_viscosity(m.eta1, m.eta2, m.nu, m.viscous_form)
        self.lag = bool(o.shear_lag)
        H = g.H
        if self.lag:
            nd = 2 * N
            iu = 2 * np.arange(N)
            isl = iu + 1
        else:
            nd = N
            iu = np.arange(N)
            isl = iu
        self.nd, self.iu, self.ifr = nd, iu, isl
        K = np.zeros((nd, nd))
        C = np.zeros((nd, nd))
        ke = self.E1 * H / dx
        ce = self.eta1 * H / dx
        for e in range(N - 1):
            a, b = iu[e], iu[e + 1]
            for M_, c in ((K, ke), (C, ce)):
                M_[a, a] += c
                M_[b, b] += c
                M_[a, b] -= c
                M_[b, a] -= c
        mass = np.zeros(nd)
        if self.lag:
            beta = o.base_mass_fraction
            mass[iu] = (1.0 - beta) * m.rho * H * w
            mass[isl] = beta * m.rho * H * w
            G = m.E / (2.0 * (1.0 + m.nu))
            ks, cs = 3.0 * G / H, 3.0 * m.eta1 / H
            for M_, c in ((K, ks), (C, cs)):
                M_[iu, iu] += c * w
                M_[isl, isl] += c * w
                M_[iu, isl] -= c * w
                M_[isl, iu] -= c * w
        else:
            mass[iu] = m.rho * H * w
        self.K, self.C, self.mass = K, C, mass
        self.bw = 2 if self.lag else 1
        # unknown dofs: all but 0; friction dofs among them
        self.unk = np.arange(1, nd)
        fr_full = isl if self.lag else isl[1:]
        self.fr = fr_full - 1                       # positions within the unknown vector
        self.fr_node = np.arange(N) if self.lag else np.arange(1, N)
        self.Kuu = K[1:, 1:]
        self.Cuu = C[1:, 1:]
        self.k0 = K[1:, 0]
        self.c0 = C[1:, 0]
        self.muu = mass[1:]
        self.Kband, self.Cband = _bands(self)      # Kuu, Cuu in band storage (the stiffness product of a step)

    def pressure(self, F_T: float) -> np.ndarray:
        """Base pressure p(x) at the nodes for the rod force ``F_T`` (units of E), by ``oned.pressure_profile``:
        uniform P_ext, linear 2 P_ext x/L, or P_ext plus the moment of the rod force at height h.

        Raises
        ------
        TensileContact
            when the moment-balanced profile turns tensile somewhere.
        """
        cfg = self.cfg
        P, L = cfg.loading.P_ext, self.L
        prof = cfg.oned.pressure_profile
        if prof == "uniform":
            p = np.full(self.N, P)
        elif prof == "linear":
            p = 2.0 * P * self.x / L
        else:
            a = 12.0 * F_T * cfg.geometry.h / L ** 3
            p = P + a * (self.x - 0.5 * L)
            if p.min() < 0.0:
                raise TensileContact(f"base pressure turned tensile at F_T/F_N = {F_T / (P * L):.3f}")
        return p

    def banded(self, dt: float) -> np.ndarray:
        """The step matrix M/Δt + C + Δt K of the free dofs in LAPACK banded storage, shape (2 bw + 1, n)."""
        return to_band(np.diag(self.muu / dt) + self.Cuu + dt * self.Kuu, self.bw)


def to_band(A: np.ndarray, bw: int) -> np.ndarray:
    """The square matrix ``A`` of half-bandwidth ``bw`` in LAPACK band storage (2bw+1, n):
    ``ab[bw + i − j, j] = A[i, j]``."""
    n = A.shape[0]
    ab = np.zeros((2 * bw + 1, n))
    for d in range(-bw, bw + 1):
        diag = np.diagonal(A, d)
        if d >= 0:
            ab[bw - d, d:] = diag
        else:
            ab[bw - d, :n + d] = diag
    return ab


def _matvec_banded(ab, bw, v):
    n = v.size
    out = ab[bw] * v
    for d in range(1, bw + 1):
        out[:-d] += ab[bw - d, d:] * v[d:]
        out[d:] += ab[bw + d, :n - d] * v[:-d]
    return out


class StepFailed(RuntimeError):
    pass


def _solve_step(sh: Sheet, ab, r, N, law, mS, mK, vc, stick, sign, v_guess, max_iter):
    """Solve A v = r + f(v) with exact stick. ``stick``/``sign`` over friction dofs, updated.
    Returns v (unknown dofs) and the friction forces f on the friction dofs."""
    bw = sh.bw
    fr = sh.fr
    n = r.size
    v = v_guess.copy()
    diag_idx = bw
    for outer in range(max_iter):
        slip = ~stick
        v[fr[stick]] = 0.0
        # Newton on the slipping dofs
        for it in range(40):
            f = np.zeros(n)
            vs = v[fr[slip]]
            f[fr[slip]] = -mu(vs, law, mS, mK, vc) * N[slip] * sign[slip]
            R = _matvec_banded(ab, bw, v) - r - f
            R[fr[stick]] = 0.0
            J = ab.copy()
            J[diag_idx, fr[slip]] += dmu(vs, law, mS, mK, vc) * N[slip]
            st = fr[stick]
            if st.size:
                for d in range(-bw, bw + 1):
                    cols = st + d
                    ok = (cols >= 0) & (cols < n)
                    J[bw - d, cols[ok]] = 0.0
                J[diag_idx, st] = 1.0
            dv = solve_banded((bw, bw), J, -R, check_finite=False)
            v += dv
            scale = max(np.max(np.abs(v)), 1e-30)
            if not np.all(np.isfinite(v)):
                raise StepFailed("non-finite velocity")
            if np.max(np.abs(dv)) <= 1e-11 * scale + 1e-18:
                break
        else:
            raise StepFailed("Newton did not converge")
        # reactions and sign checks
        vs = v[fr]
        react = _matvec_banded(ab, bw, v) - r           # = f at every dof
        fstick = react[fr]
        changed = False
        rev = slip & (vs * sign <= 0.0)
        if rev.any():
            stick = stick | rev
            changed = True
        thr = mS * N * (1.0 + 1e-10)
        rel = stick & ~rev & (np.abs(fstick) > thr)
        if rel.any():
            # release; sign opposite to the friction force the sticking node needs
            sign = np.where(rel, -np.sign(fstick), sign)
            Aii = ab[diag_idx, fr[rel]]
            w = local_slip_speed(-fstick[rel] / Aii, 1.0 / Aii, N[rel], law, mS, mK, vc)
            v[fr[rel]] = sign[rel] * np.maximum(w, 1e-6 * vc)
            stick = stick & ~rel
            changed = True
        if not changed:
            f = np.zeros(sh.fr.size)
            f[stick] = fstick[stick]
            f[~stick] = -mu(vs[~stick], law, mS, mK, vc) * N[~stick] * sign[~stick]
            return v, f, stick, sign
    raise StepFailed("active set did not converge")


@dataclass
class _Cycle:
    start_t: float
    start_U: float
    peak_ratio: float = -math.inf
    peak_t: float = math.nan
    peak_U: float = math.nan
    event_start_t: float = math.nan
    event_end_t: float = math.nan
    ell_qs: float = math.nan
    ratio_hist: list = field(default_factory=list)
    ell_hist: list = field(default_factory=list)


ENGINES = ("numba", "python")


def simulate(cfg, progress: bool = False, engine: str = "numba") -> Result:
    """Run the 1D sheet described by a validated :class:`frictionfem.oned.config.OnedConfig`.

    ``engine``: ``"numba"`` (default) runs the compiled time loop of :mod:`frictionfem.oned.kernel`;
    ``"python"`` the original Python loop (:func:`_simulate_python`, kept as the reference the
    compiled one is tested and benchmarked against).  Both give the same result to round-off.
    ``progress`` is accepted for symmetry with the block's simulate (no bar: runs take seconds)."""
    if engine == "numba":
        return _simulate_compiled(cfg)
    if engine == "python":
        return _simulate_python(cfg)
    raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")


def _initial_state(cfg, sh):
    """Initial displacement (the kinetic pre-stress), pressure and first step: shared by both engines."""
    ld, so = cfg.loading, cfg.solver
    mK = cfg.friction.mu_K
    n = sh.nd - 1
    u = np.zeros(n)
    p = sh.pressure(0.0)
    kinetic = cfg.oned.initial_stress == "kinetic"
    if kinetic:
        p = sh.pressure(mK * (ld.P_ext * sh.L))
        f_res = np.zeros(n)
        f_res[sh.fr] = -mK * p[sh.fr_node] * sh.w[sh.fr_node]
        u = np.linalg.solve(sh.Kuu, f_res)
    dt_event = so.dt_event_cfl * sh.dx / math.sqrt(sh.E1 / cfg.material.rho)
    dt = min(so.dt_max, 0.1 * max(ld.ramp_time, 1.0), dt_event * 4)
    return u, p, kinetic, dt_event, dt


def _simulate_python(cfg) -> Result:
    """The original time loop in Python (reference of the compiled one, :mod:`frictionfem.oned.kernel`)."""
    wall0 = time.perf_counter()
    sh = Sheet(cfg)
    fr_, ld, so = cfg.friction, cfg.loading, cfg.solver
    law, mS, mK, vc = fr_.law, fr_.mu_S, fr_.mu_K, fr_.v_c
    L, P = sh.L, ld.P_ext
    F_N = P * L
    x = sh.x
    nfr = sh.fr.size
    n = sh.nd - 1
    v = np.zeros(n)
    u0 = v0 = 0.0
    stick = np.ones(nfr, bool)
    sign = np.ones(nfr)
    F_T = 0.0
    u, p, kinetic, dt_event, dt = _initial_state(cfg, sh)
    fast_rate = min(vc, 10.0 * ld.V)
    t = 0.0
    ab_cache: dict = {}
    hist = {k: [] for k in ("step", "t", "dt", "U", "F_T", "F_N", "ratio", "ell", "ell_inst", "n_stuck",
                            "max_slip_rate", "in_event", "cycle")}
    iface = {k: [] for k in ("t", "slip", "slip_rate", "tau", "p", "stuck")}
    cycles = [_Cycle(0.0, 0.0)]
    events, precursors, onsets = [], [], []
    slipped = np.zeros(sh.N, bool)
    in_event = False
    ep_active, ep_max = False, 0.0
    was_fast = False
    last_qs = None
    min_prec = 2.0 * sh.dx
    n_steps = 0
    n_rej = 0
    stop_reason = "max_steps"

    def node_state(stick_):
        s_all = np.zeros(sh.N, bool)
        s_all[sh.fr_node] = ~stick_
        if not sh.lag:
            s_all[0] = v0 > 0.0
        return s_all

    rng = np.random.default_rng(cfg.oned.seed)
    next_kick = cfg.oned.kick_interval
    kicks: list = []
    while n_steps < so.max_steps:
        if cfg.oned.kick > 0.0 and t >= next_kick:
            next_kick += cfg.oned.kick_interval
            if not in_event and not was_fast:
                sl = ~stick
                kick = cfg.oned.kick * ld.V * rng.uniform(-1.0, 1.0, sl.sum())
                v[sh.fr[sl]] = np.maximum(v[sh.fr[sl]] * sign[sl] + kick, 0.0) * sign[sl]
                kicks.append({"t": t, "ell": _front(slipped, x, L)})
        t1 = t + dt
        U1 = rod_displacement(t1, ld.V, ld.ramp_time)
        v01 = (U1 - u0) / dt
        key = round(dt, 15)
        ab = ab_cache.get(key)
        if ab is None:
            if len(ab_cache) > 64:
                ab_cache.clear()
            ab = ab_cache[key] = sh.banded(dt)
        r = sh.muu * v / dt - _matvec_banded(sh.Kband, sh.bw, u) - sh.k0 * U1 - sh.c0 * v01
        Nf = p[sh.fr_node] * sh.w[sh.fr_node]
        try:
            v1, f1, st1, sg1 = _solve_step(sh, ab, r, Nf, law, mS, mK, vc, stick.copy(), sign.copy(), v,
                                           so.max_iter)
        except StepFailed:
            n_rej += 1
            if dt <= so.dt_min * 1.0001:
                stop_reason = "dt_min"
                break
            dt = max(0.3 * dt, so.dt_min)
            continue
        vfr_old = v[sh.fr]
        vfr = v1[sh.fr]
        err = np.max(np.abs(vfr - vfr_old)) / (so.rtol * max(np.max(np.abs(vfr)), vc))
        if err > 1.0 and dt > so.dt_min * 1.0001:
            n_rej += 1
            dt = max(so.dt_min, dt * max(0.2, 0.9 / err))
            continue
        # accept
        u = u + dt * v1
        a0 = (v01 - v0) / dt
        v, u0, v0, t = v1, U1, v01, t1
        stick, sign = st1, sg1
        n_steps += 1
        # rod reaction
        full_u = np.concatenate([[u0], u])
        full_v = np.concatenate([[v0], v])
        F_T = sh.mass[0] * a0 + float(sh.K[0] @ full_u + sh.C[0] @ full_v)
        if not sh.lag:
            f0 = -mu(v0, law, mS, mK, vc) * p[0] * sh.w[0] if v0 > 0 else (-mK * p[0] * sh.w[0] if kinetic else 0.0)
            F_T -= f0
        ratio = F_T / F_N
        slipping = node_state(stick)
        slipped |= slipping
        ell = _front(slipped, x, L)
        ell_inst = _front(slipping, x, L)
        vmax = float(np.max(np.abs(vfr), initial=0.0))   # base nodes only (the rod node moves at U̇)
        cyc = cycles[-1]
        new_event = False
        if ratio > cyc.peak_ratio:
            cyc.peak_ratio, cyc.peak_t, cyc.peak_U = ratio, t, u0
        fast = vmax > fast_rate
        if not in_event:
            cyc.ratio_hist.append(ratio)
            cyc.ell_hist.append(ell / L)
            if not fast:
                cyc.ell_qs = ell
                last_qs = (t, u0, ratio, ell)
            if fast and not was_fast and last_qs is not None:
                onsets.append({"t": last_qs[0], "U": last_qs[1], "ratio": last_qs[2], "ell": last_qs[3],
                               "cycle": len(cycles) - 1})
            if ell_inst > 0.0 and t > 0:
                ep_active = True
                ep_max = max(ep_max, ell_inst)
            if ep_active and ell_inst < 0.5 * ep_max:
                if ep_max >= min_prec:
                    precursors.append({"t": t, "U": u0, "ratio": ratio, "length": ep_max, "cycle": len(cycles) - 1})
                    new_event = True
                ep_active, ep_max = False, 0.0
            if slipping.all():
                in_event = True
                new_event = True
                cyc.event_start_t = t
                events.append({"start_t": t, "start_U": u0, "end_t": math.nan, "end_U": math.nan,
                               "ratio_at_start": ratio})
                ep_active, ep_max = False, 0.0
        elif np.count_nonzero(slipping) < 0.5 * sh.N:
            in_event = False
            new_event = True
            cyc.event_end_t = t
            events[-1]["end_t"], events[-1]["end_U"] = t, u0
            cycles.append(_Cycle(t, u0))
            slipped[:] = slipping
            ell = _front(slipped, x, L)
        was_fast = fast
        for k, val in (("step", n_steps), ("t", t), ("dt", dt), ("U", u0), ("F_T", F_T), ("F_N", F_N),
                       ("ratio", ratio), ("ell", ell), ("ell_inst", ell_inst),
                       ("n_stuck", int(np.count_nonzero(~slipping))), ("max_slip_rate", vmax),
                       ("in_event", int(in_event)), ("cycle", len(cycles) - 1)):
            hist[k].append(val)
        if n_steps % cfg.output.interface_every == 0 or new_event:
            slip = np.zeros(sh.N)
            rate = np.zeros(sh.N)
            tau = np.zeros(sh.N)
            full_u_fr = full_u[sh.ifr]
            full_v_fr = full_v[sh.ifr]
            slip[:] = full_u_fr
            rate[:] = full_v_fr
            tau[sh.fr_node] = -f1 / sh.w[sh.fr_node]
            if not sh.lag:
                tau[0] = mu(v0, law, mS, mK, vc) * p[0] if v0 > 0 else 0.0
            iface["t"].append(t)
            iface["slip"].append(slip)
            iface["slip_rate"].append(rate)
            iface["tau"].append(tau)
            iface["p"].append(p.copy())
            iface["stuck"].append(~slipping)
        if cfg.oned.pressure_profile == "moment":
            p = sh.pressure(max(F_T, 0.0))
        # stopping
        n_ended = sum(1 for e in events if not math.isnan(e["end_t"]))
        if n_ended >= ld.n_slip_events:
            stop_reason = "n_slip_events"
            break
        if len(events) >= ld.n_slip_events and in_event:
            ev = events[-1]
            if u0 - ev["start_U"] >= max(ev["start_U"] - cycles[-1].start_U, 1e-12):
                stop_reason = "steady_sliding"
                break
        if u0 >= ld.U_max:
            stop_reason = "U_max"
            break
        # next step size
        dt_new = dt * min(1.5, 0.9 / max(err, 1e-3))
        if fast or in_event:
            dt_new = min(dt_new, dt_event)
        dt = float(min(max(dt_new, so.dt_min), so.dt_max))
    return _finish(cfg, sh, cycles, events, precursors, onsets, kicks, hist, iface, n_steps, n_rej, stop_reason,
                   t, u0, wall0)


def _finish(cfg, sh, cycles, events, precursors, onsets, kicks, hist, iface, n_steps, n_rej, stop_reason, t, u0,
            wall0) -> Result:
    """Summary, history and interface arrays of a run (shared by both engines)."""
    L, x = sh.L, sh.x
    F_N = cfg.loading.P_ext * L
    done = [c for c in cycles if not (math.isnan(c.event_end_t) and math.isnan(c.event_start_t))]
    mu_M = [c.peak_ratio for c in done]
    ell_c = [c.ell_qs for c in done]
    ell_2l = []
    for c in done:
        rr, ee = np.array(c.ratio_hist), np.array(c.ell_hist)
        keep = ee > 0
        frac = math.nan
        if keep.sum() >= 6:
            # subsample: the two-line fit is O(n²)
            idx = np.flatnonzero(keep)
            idx = idx[:: max(1, idx.size // 400)]
            frac = two_line_front(rr[idx], ee[idx])
        ell_2l.append(frac * L)
    steady = mu_M[1:]
    ms = float(np.mean(steady)) if steady else math.nan
    se = float(np.std(steady, ddof=1) / math.sqrt(len(steady))) if len(steady) > 1 else math.nan
    summary = {
        "mu_M": mu_M, "U_at_mu_M": [c.peak_U for c in done], "t_at_mu_M": [c.peak_t for c in done],
        "mu_M_first": mu_M[0] if mu_M else math.nan, "mu_M_steady": ms, "mu_M_steady_stderr": se,
        "ell_c": ell_c, "ell_c_two_line": ell_2l, "instability_onsets": onsets,
        "precursors": precursors, "kicks": kicks, "events": events, "n_slip_events": len(events),
        "n_slip_events_ended": sum(1 for e in events if not math.isnan(e["end_t"])),
        "F_N": F_N, "n_steps": n_steps, "rejected_steps": n_rej, "wall_time_s": time.perf_counter() - wall0,
        "integrator": "backward_euler_adaptive", "stop_reason": stop_reason, "t_end": t, "U_end": u0,
        "E_sheet": sh.E1, "eta_sheet": sh.eta1, "n_nodes": sh.N, "shear_lag": sh.lag,
    }
    history = {k: np.asarray(vv) for k, vv in hist.items()}
    interface = {k: np.asarray(vv) for k, vv in iface.items()}
    interface["x"] = x.copy()
    return Result(config=cfg, summary=summary, history=history, interface=interface)


def _bands(sh):
    """Kuu and Cuu of a Sheet in LAPACK band storage (2bw+1, n): ab[bw + i − j, j] = A[i, j]."""
    return [to_band(A, sh.bw) for A in (sh.Kuu, sh.Cuu)]


def _grow(a, axis=-1):
    """``a`` with its capacity along ``axis`` doubled (new entries zero)."""
    shape = list(a.shape)
    shape[axis] = max(shape[axis], 16)
    return np.concatenate([a, np.zeros(shape, a.dtype)], axis=axis)


def _simulate_compiled(cfg) -> Result:
    """The time loop of :func:`_simulate_python`, run by the compiled kernel (:func:`kernel.run`)."""
    from . import kernel as K_

    wall0 = time.perf_counter()
    sh = Sheet(cfg)
    fr_, ld, so, o = cfg.friction, cfg.loading, cfg.solver, cfg.oned
    law_id = law_index(fr_.law)
    mS, mK, vc = fr_.mu_S, fr_.mu_K, fr_.v_c
    L, P = sh.L, ld.P_ext
    F_N = P * L
    x = sh.x
    nfr = sh.fr.size
    n = sh.nd - 1
    N = sh.N
    u, p, kinetic, dt_event, dt = _initial_state(cfg, sh)
    v = np.zeros(n)
    stick = np.ones(nfr, bool)
    sign = np.ones(nfr)
    slipped = np.zeros(N, bool)
    Kb, Cb = sh.Kband, sh.Cband
    k0, c0 = np.ascontiguousarray(sh.k0), np.ascontiguousarray(sh.c0)
    K0row = np.ascontiguousarray(sh.K[0, :sh.bw + 1])
    C0row = np.ascontiguousarray(sh.C[0, :sh.bw + 1])
    prm = np.array([mS, mK, vc, ld.V, ld.ramp_time, F_N, L, P, cfg.geometry.h, so.dt_min, so.dt_max, dt_event,
                    so.rtol, ld.U_max, min(vc, 10.0 * ld.V), 2.0 * sh.dx, o.kick, L ** 3], float)
    iprm = np.array([sh.bw, int(sh.lag), int(kinetic), int(o.pressure_profile == "moment"), so.max_iter,
                     so.max_steps, ld.n_slip_events, cfg.output.interface_every], np.int64)
    fst = np.zeros(K_.N_FSTATE)
    fst[K_.DT_] = dt
    fst[K_.NEXTKICK_] = o.kick_interval
    ist = np.zeros(K_.N_ISTATE, np.int64)
    ist[K_.NCYC_] = 1
    cyc = np.full((ld.n_slip_events + 2, 8), math.nan)
    cyc[0, :3] = (0.0, 0.0, -math.inf)
    ev = np.full((ld.n_slip_events + 1, 5), math.nan)
    prec = np.zeros((64, 5))
    ons = np.zeros((64, 5))
    hcap = int(min(so.max_steps, 1 << 14))
    hist = np.zeros((K_.N_HIST, hcap))
    icap = int(min(so.max_steps // cfg.output.interface_every + 16, 1 << 10))
    if_t = np.zeros(icap)
    if_a = [np.zeros((icap, N)) for _ in range(4)]
    if_stuck = np.zeros((icap, N), bool)
    rng = np.random.default_rng(o.seed)
    kicks: list = []
    while True:
        code = K_.run(law_id, prm, iprm, Kb, Cb, sh.muu, k0, c0, K0row, C0row, float(sh.mass[0]),
                      sh.fr, sh.fr_node, sh.ifr, x, sh.w, p, u, v, stick, sign, slipped, fst, ist, cyc, ev, prec, ons,
                      hist, if_t, *if_a, if_stuck)
        if code == K_.DONE:
            break
        if code == K_.TENSILE:
            raise TensileContact(f"base pressure turned tensile at F_T/F_N = {fst[K_.F_T_] / (P * L):.3f}")
        if code == K_.GROW:
            if ist[K_.NHIST_] >= hist.shape[1]:
                hist = _grow(hist, 1)
            if ist[K_.NIFACE_] >= if_t.size:
                if_t = _grow(if_t, 0)
                if_a = [_grow(a, 0) for a in if_a]
                if_stuck = _grow(if_stuck, 0)
            if ist[K_.NPREC_] >= prec.shape[0]:
                prec = _grow(prec, 0)
            if ist[K_.NONS_] >= ons.shape[0]:
                ons = _grow(ons, 0)
            continue
        # KICK: the Python loop's kick, with the same random stream
        fst[K_.NEXTKICK_] += o.kick_interval
        if ist[K_.INEV_] == 0 and ist[K_.WASFAST_] == 0:
            sl = ~stick
            kick = o.kick * ld.V * rng.uniform(-1.0, 1.0, sl.sum())
            v[sh.fr[sl]] = np.maximum(v[sh.fr[sl]] * sign[sl] + kick, 0.0) * sign[sl]
            kicks.append({"t": float(fst[K_.T_]), "ell": _front(slipped, x, L)})
        ist[K_.SKIPKICK_] = 1
    nh, ni, nc = int(ist[K_.NHIST_]), int(ist[K_.NIFACE_]), int(ist[K_.NCYC_])
    h = hist[:, :nh]
    cycles = []
    for c in range(nc):
        cy = _Cycle(float(cyc[c, 0]), float(cyc[c, 1]), float(cyc[c, 2]), float(cyc[c, 3]), float(cyc[c, 4]),
                    float(cyc[c, 5]), float(cyc[c, 6]), float(cyc[c, 7]))
        sel = h[13] == c
        cy.ratio_hist = h[6][sel]
        cy.ell_hist = h[7][sel] / L
        cycles.append(cy)
    events = [{"start_t": float(e[0]), "start_U": float(e[1]), "end_t": float(e[2]), "end_U": float(e[3]),
               "ratio_at_start": float(e[4])} for e in ev[:ist[K_.NEV_]]]
    precursors = [{"t": float(q[0]), "U": float(q[1]), "ratio": float(q[2]), "length": float(q[3]),
                   "cycle": int(q[4])} for q in prec[:ist[K_.NPREC_]]]
    onsets = [{"t": float(q[0]), "U": float(q[1]), "ratio": float(q[2]), "ell": float(q[3]), "cycle": int(q[4])}
              for q in ons[:ist[K_.NONS_]]]
    hd = {}
    for i, k in enumerate(K_.HIST_COLS[:-1]):
        hd[k] = h[i].astype(np.int64) if k in ("step", "n_stuck", "in_event", "cycle") else h[i].copy()
    iface = {"t": if_t[:ni].copy(), "slip": if_a[0][:ni].copy(), "slip_rate": if_a[1][:ni].copy(),
             "tau": if_a[2][:ni].copy(), "p": if_a[3][:ni].copy(), "stuck": if_stuck[:ni].copy()}
    res = _finish(cfg, sh, cycles, events, precursors, onsets, kicks, hd, iface, int(ist[K_.NSTEP_]),
                  int(ist[K_.NREJ_]), K_.STOP_NAMES[int(ist[K_.STOP_])], float(fst[K_.T_]), float(fst[K_.U0_]), wall0)
    res.summary["integrator"] = "backward_euler_adaptive"
    return res


def fluctuation_growth(res, t_skip: float = 2.0, max_rel_amp: float = 0.5):
    """Growth rate σ of the fluctuation after each kick, measured from the full numerics.

    Needs ``oned.kick > 0`` and ``output.interface_every = 1``.  In each interval between
    kicks, the slip and slip-rate fields are detrended node by node (a straight line in time:
    the quasi-static creep), and the fluctuation energy e(t) = ½ δvᵀMδv + ½ δuᵀKδu of the
    sheet is fitted by e ∝ exp(2σt) over [t_k + t_skip, t_{k+1}).  Intervals where the
    fluctuation is no longer small (max |δv| > max_rel_amp·V) or a bulk event occurs are
    dropped.  Returns arrays (ell, sigma) with ℓ the slipped length at the kick.
    """
    cfg = res.config
    sh = Sheet(cfg)
    fi, s = res.interface, res.summary
    t = fi["t"]
    V = cfg.loading.V
    kt = [k["t"] for k in s["kicks"]]
    ells, sig = [], []
    Kfull = sh.K[np.ix_(sh.iu, sh.iu)] if not sh.lag else sh.K
    for j in range(len(kt) - 1):
        sel = (t > kt[j] + t_skip) & (t < kt[j + 1] - 1e-9)
        if sel.sum() < 10:
            continue
        tt = t[sel]
        vv = fi["slip_rate"][sel]
        uu = fi["slip"][sel]
        A = np.vstack([tt - tt.mean(), np.ones_like(tt)]).T
        dv = vv - A @ np.linalg.lstsq(A, vv, rcond=None)[0]
        du = uu - A @ np.linalg.lstsq(A, uu, rcond=None)[0]
        if np.max(np.abs(dv)) > max_rel_amp * V or np.any(fi["stuck"][sel].sum(1) == 0):
            continue
        if sh.lag:
            continue  # the energy below is the pure sheet's
        e = 0.5 * np.sum(sh.mass * dv * dv, 1) + 0.5 * np.einsum("ti,ij,tj->t", du, Kfull, du)
        ok = e > 0
        if ok.sum() < 10:
            continue
        c = np.polyfit(tt[ok], np.log(e[ok]), 1)
        ells.append(s["kicks"][j]["ell"])
        sig.append(0.5 * c[0])
    return np.asarray(ells), np.asarray(sig)


def ell_c_from_growth(ell, sigma, sigma_sig: float = 0.0):
    """ℓ where the measured growth rate crosses zero on the way to the first *significant*
    growth (σ > sigma_sig, e.g. 0.25/kick_interval: the energy grows by e^0.5 over an
    interval): linear interpolation between the last negative σ before it and the next point.
    Returns nan if there is no significant growth."""
    ell, sigma = np.asarray(ell), np.asarray(sigma)
    big = np.flatnonzero(sigma > sigma_sig)
    if big.size == 0:
        return math.nan
    i = int(big[0])
    neg = np.flatnonzero(sigma[:i] < 0)
    if neg.size == 0:
        return math.nan
    j = int(neg[-1])
    return float(ell[j] + (ell[j + 1] - ell[j]) * (-sigma[j]) / (sigma[j + 1] - sigma[j]))
