"""Compiled vector work of one implicit BDF2 step (:class:`.steppers.ImplicitStepper`).

A step of the block is two back-substitutions with the factorised step matrix and a small
base solve; everything in between is O(ndof) vector work that numpy would spread over a few
dozen temporaries and calls.  The two kernels here do it in single passes:

``bdf2_rhs``
    the BDF2 right-hand side on the free DOFs, bF = b[F] − A_PFᵀ v_P, with
    d = −(a₁u + a₂u₋₁)/a_M, K d from the kept K u, b = P f_top − m(a₁v + a₂v₋₁) − K d, and
    the prescribed velocities v_P that make u₁ = c_u v₁ + d hit the rod displacement.
``bdf2_update``
    from the free velocities: v₁, u₁ (contact clamp) and the rod reaction;
``bdf2_budget``
    with K u₁ (one sparse product, left to scipy, which is 2× faster at it than a numba loop
    here): the energy increments of the step, the x-momentum rate and the step-control
    measures of the base (largest slip rate and its change, stick/slip switches).

The viscous power uses the step's own equation instead of a product with C:
A v₁ = b + ρ (ρ the base and rod reactions) with A = a_M M + C + c_u K gives
C v₁ = b + ρ − a_M m v₁ − (K u₁ − K d), exact up to round-off.

``bdf2_fused_step``
    the step up to its new state in one compiled call: the right-hand side, both back-substitutions with
    the banded Cholesky factor (:func:`frictionfem.block.linsolve.band_solve`: LAPACK's pbtrs,
    as in the separate calls), the base stick/slip/contact solve
    (:func:`frictionfem.block.interface._solve`) and the update, without the Python between them.
    K u₁ and :func:`bdf2_budget` follow as before: a CSR loop in numba took 258 against 98 µs for
    scipy's product at H/20 (620 against 338 µs at H/40, best of 5 × 500).

All are checked against the plain numpy step in ``tests/test_block.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import friction
from ..numba_cache import drop_stale_cache
from . import interface, linsolve
from .interface import _solve
from .linsolve import band_solve

# the fused step inlines the base solve (and, through it, the friction laws) and the band solve
drop_stale_cache(__file__, interface.__file__, friction.__file__, linsolve.__file__)


@njit(cache=True)
def bdf2_rhs(dt, P1, U1, u, u_prev, v, v_prev, Ku, Ku_prev, m, f_top, F, P,
             rod_x, rod_locP, fz_x, fz_locP, apft_ptr, apft_idx, apft_dat):
    """(bF, b, d, Kd, vP) of a BDF2 step of size dt (see the module docstring)."""
    n = u.size
    a1 = -2.0 / dt
    a2 = 0.5 / dt
    aM = 1.5 / dt
    cu = 1.0 / aM
    d = np.empty(n)
    Kd = np.empty(n)
    b = np.empty(n)
    for i in range(n):
        d[i] = -(a1 * u[i] + a2 * u_prev[i]) / aM
        Kd[i] = -(a1 * Ku[i] + a2 * Ku_prev[i]) / aM
        b[i] = P1 * f_top[i] - m[i] * (a1 * v[i] + a2 * v_prev[i]) - Kd[i]
    vP = np.zeros(P.size)
    for j in range(rod_x.size):
        vP[rod_locP[j]] = (U1 - d[rod_x[j]]) / cu
    for j in range(fz_x.size):
        vP[fz_locP[j]] = -d[fz_x[j]] / cu
    nF = F.size
    bF = np.empty(nF)
    for i in range(nF):
        s = b[F[i]]
        for k in range(apft_ptr[i], apft_ptr[i + 1]):
            s -= apft_dat[k] * vP[apft_idx[k]]
        bF[i] = s
    return bF, b, d, Kd, vP


@njit(cache=True)
def bdf2_update(dt, U1, vF, vP, b, d, F, P, apf_ptr, apf_idx, apf_dat, app_ptr, app_idx, app_dat,
                rod_x, rod_locP, base_z, contact, unilateral):
    """The new state of a BDF2 step from the free velocities vF: (u1, v1, R, F_T) with R the
    reactions on the prescribed DOFs and F_T the rod force."""
    n = d.size
    cu = dt / 1.5
    v1 = np.empty(n)
    for i in range(F.size):
        v1[F[i]] = vF[i]
    for i in range(P.size):
        v1[P[i]] = vP[i]
    # R = A_PF v_F + A_PP v_P − b_P
    R = np.empty(P.size)
    for i in range(P.size):
        s = -b[P[i]]
        for k in range(apf_ptr[i], apf_ptr[i + 1]):
            s += apf_dat[k] * vF[apf_idx[k]]
        for k in range(app_ptr[i], app_ptr[i + 1]):
            s += app_dat[k] * vP[app_idx[k]]
        R[i] = s
    F_T = 0.0
    for j in range(rod_locP.size):
        F_T += R[rod_locP[j]]
    u1 = np.empty(n)
    for i in range(n):
        u1[i] = cu * v1[i] + d[i]
    for j in range(rod_x.size):
        u1[rod_x[j]] = U1                    # exact (removes round-off drift)
    if unilateral:
        for j in range(base_z.size):
            q = base_z[j]
            u1[q] = 0.0 if contact[j] else max(u1[q], 0.0)
    return u1, v1, R, F_T


@njit(cache=True)
def bdf2_budget(dt, P1, u, u1, v, v1, v_prev, b, Kd, Ku1, R, m, m_x, f_top, F, P, rod_x, rod_locP,
                base_x, base_z, b_loc, bz_loc, f, N, state0, state1, vb0):
    """Energy increments, x-momentum rate and step-control measures of a BDF2 step:
    (dW_rod, dW_top, dD_visc, dD_fric, mom_rate, vb, vmax, dvb, nswitch, all0, all1, f_sum,
    N_sum, vb_max), with vmax = max(|v_b,0|, |v_b,1|), dvb = max |v_b,1 − v_b,0|, nswitch the
    nodes that changed state, all0/all1 whether every base node slipped before/after, the sums
    of the base friction and normal forces and vb_max = max |v_b,1| (for the observables)."""
    n = u.size
    a1 = -2.0 / dt
    a2 = 0.5 / dt
    aM = 1.5 / dt
    # ρ: the base forces (on free DOFs) and the prescribed-DOF reactions
    rho = np.zeros(n)
    for j in range(b_loc.size):
        rho[F[b_loc[j]]] += f[j]
        rho[F[bz_loc[j]]] += N[j]
    for i in range(P.size):
        rho[P[i]] += R[i]
    dW_top = 0.0
    dD_visc = 0.0
    mom = 0.0
    for i in range(n):
        du = u1[i] - u[i]
        dW_top += f_top[i] * du
        Cv = b[i] + rho[i] - aM * m[i] * v1[i] - (Ku1[i] - Kd[i])
        dD_visc += du * Cv
        mom += m_x[i] * (aM * v1[i] + a1 * v[i] + a2 * v_prev[i])
    dW_top *= P1
    dW_rod = 0.0
    for j in range(rod_locP.size):
        q = rod_x[j]
        dW_rod += R[rod_locP[j]] * (u1[q] - u[q])
    dD_fric = 0.0
    nb = base_x.size
    vb = np.empty(nb)
    vmax = 0.0
    dvb = 0.0
    nswitch = 0
    all0 = True
    all1 = True
    for j in range(nb):
        qx = base_x[j]
        qz = base_z[j]
        dD_fric -= f[j] * (u1[qx] - u[qx]) + N[j] * (u1[qz] - u[qz])
        vb[j] = v1[qx]
        vmax = max(vmax, abs(vb0[j]), abs(vb[j]))
        dvb = max(dvb, abs(vb[j] - vb0[j]))
        if state1[j] != state0[j]:
            nswitch += 1
        if state0[j] == 0:
            all0 = False
        if state1[j] == 0:
            all1 = False
    f_sum = 0.0
    N_sum = 0.0
    vb_max = 0.0
    for j in range(nb):
        f_sum += f[j]
        N_sum += N[j]
        vb_max = max(vb_max, abs(vb[j]))
    return (dW_rod, dW_top, dD_visc, dD_fric, mom, vb, vmax, dvb, nswitch, all0, all1, f_sum, N_sum,
            vb_max)


@njit(cache=True)
def bdf2_fused_step(dt, P1, U1, u, u_prev, v, v_prev, Ku, Ku_prev, m, f_top, F, P, rod_x, rod_locP,
                    fz_x, fz_locP, base_x, base_z, b_loc, bz_loc, bl, apft_ptr, apft_idx, apft_dat,
                    apf_ptr, apf_idx, apf_dat, app_ptr, app_idx, app_dat,
                    cb, X, use_X, S, v0, s0, law, mu_S, mu_K, v_c, unilateral, tol, max_iter):
    """A BDF2 step up to the new state (module docstring).  Returns (code, iterations, tensile node,
    u1, v1, f, N, state, F_T, b, Kd, R): code 0 = done, 1–3 = the base solve failed (the codes of
    :func:`frictionfem.block.interface._solve`), 4 = a base normal force turned tensile under
    bilateral contact at node ``tensile`` (N is returned), 5 = LAPACK's pbtrs failed; b, Kd, R are
    what :func:`bdf2_budget` needs with K u₁ (empty when code ≠ 0)."""
    bF, b, d, Kd, vP = bdf2_rhs(dt, P1, U1, u, u_prev, v, v_prev, Ku, Ku_prev, m, f_top, F, P,
                                rod_x, rod_locP, fz_x, fz_locP, apft_ptr, apft_idx, apft_dat)
    empty = np.empty(0)
    if use_X:
        V_tr = np.dot(X.T, bF)            # BLAS gemv, as X.T @ bF in numpy
    else:
        w, info = band_solve(cb, bF)
        if info != 0:
            return 5, 0, -1, empty, empty, empty, empty, np.zeros(0, np.int8), 0.0, empty, empty, empty
        V_tr = np.empty(bl.size)
        for j in range(bl.size):
            V_tr[j] = w[bl[j]]
    nb = base_z.size
    vz_target = np.empty(nb)
    for j in range(nb):
        vz_target[j] = d[base_z[j]] * (-1.5 / dt)
    code, V, Fo, state, it = _solve(V_tr, vz_target, S, v0, s0, law, mu_S, mu_K, v_c, unilateral, tol, max_iter)
    f = Fo[:nb].copy()
    N = Fo[nb:].copy()
    if code != 0:
        return code, it, -1, empty, empty, f, N, state, 0.0, empty, empty, empty
    if not unilateral and P1 > 0.0:
        imin = -1
        nmin = 0.0
        for j in range(nb):
            if N[j] < nmin:
                imin, nmin = j, N[j]
        if imin >= 0:
            return 4, it, imin, empty, empty, f, N, state, 0.0, empty, empty, empty
    rhsF = bF.copy()
    for j in range(nb):
        rhsF[b_loc[j]] += f[j]
        rhsF[bz_loc[j]] += N[j]
    vF, info = band_solve(cb, rhsF)
    if info != 0:
        return 5, it, -1, empty, empty, f, N, state, 0.0, empty, empty, empty
    contact = np.empty(nb, np.bool_)
    for j in range(nb):
        contact[j] = state[j] != 2
    u1, v1, R, F_T = bdf2_update(dt, U1, vF, vP, b, d, F, P, apf_ptr, apf_idx, apf_dat, app_ptr, app_idx,
                                 app_dat, rod_x, rod_locP, base_z, contact, unilateral)
    return 0, it, -1, u1, v1, f, N, state, F_T, b, Kd, R
