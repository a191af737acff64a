"""The hot loop of the explicit central-difference integrator, compiled with numba.

One call advances ``nsteps`` steps; the Python stepper around it (:class:`ExplicitStepper`)
reports one :class:`StepState` per call, together with what happened inside the chunk that
the observables must not miss (the largest rod force, which nodes slipped at all, whether
the whole base slipped at some step).  The physics is that of the module docstring of
:mod:`frictionfem.block.steppers`; the friction update is
:func:`frictionfem.friction.node_slip_speed` per node, the law given by its registry index
(:func:`frictionfem.friction.law_index`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import friction
from ..friction import node_slip_speed
from ..loading import ramp_displacement
from ..numba_cache import drop_stale_cache

drop_stale_cache(__file__, friction.__file__)


@njit(cache=True)
def _smooth(s):
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


@njit(cache=True)
def explicit_chunk(nsteps, t, dt, u, vh, m, Kp, Ki, Kx, Cp, Ci, Cx, f_top, P_ext, t_pre, V, t_push, ramp,
                   bx, bz, rx, zextra, law_id, mu_S, mu_K, v_c, unilateral, fb, N, state, slipped_any, acc,
                   thr, t_switch):
    """Advance ``nsteps`` steps in place.  ``acc`` (float64[9]) accumulates
    [W_rod, W_top, D_visc, D_fric, F_T_last, F_T_max, U_at_max, t_at_max, x-impulse of rod and friction];
    ``t_switch`` (float64[nb], NaN on entry) gets the end time of the first step of the chunk at
    which a base node's slip speed rose above ``thr`` (a stick->slip switch of the front tip; it
    only reads the state); returns (t, all_slipped_once, max slip rate, tensile node index or −1)."""
    n = u.size
    nb = bx.size
    Fint = np.empty(n)
    Cv = np.empty(n)
    vn = np.empty(n)
    all_once = False
    vmax = 0.0
    tensile = -1
    for _ in range(nsteps):
        P0 = P_ext * _smooth(t / t_pre)
        for i in range(n):
            ku = 0.0
            for j in range(Kp[i], Kp[i + 1]):
                ku += Kx[j] * u[Ki[j]]
            cv = 0.0
            for j in range(Cp[i], Cp[i + 1]):
                cv += Cx[j] * vh[Ci[j]]
            Cv[i] = cv
            Fint[i] = P0 * f_top[i] - ku - cv
            vn[i] = vh[i] + dt * Fint[i] / m[i]
        # base normal contact
        for k in range(nb):
            iz = bz[k]
            vz_c = -u[iz] / dt
            touch = True
            if unilateral and vn[iz] > vz_c:
                touch = False
            if touch:
                N[k] = m[iz] * (vz_c - vn[iz]) / dt
                vn[iz] = vz_c
            else:
                N[k] = 0.0
            if (not unilateral) and N[k] < 0.0 and P0 > 0.0 and tensile < 0:
                tensile = k
            state[k] = 0 if touch else 2
        for i in range(zextra.size):
            vn[zextra[i]] = 0.0
        # rod: exact displacement
        U1 = ramp_displacement(t + dt - t_push, V, ramp)
        FT = 0.0
        wrod = 0.0
        for i in range(rx.size):
            r = rx[i]
            vr = (U1 - u[r]) / dt
            R = m[r] * (vr - vh[r]) / dt - Fint[r]
            FT += R
            wrod += R * dt * vr
            vn[r] = vr
        # friction, node by node, exact stick
        nslip = 0
        wfric = 0.0
        for k in range(nb):
            ix = bx[k]
            a = vn[ix]
            c = dt / m[ix]
            Nk = N[k] if N[k] > 0.0 else 0.0
            w = node_slip_speed(law_id, abs(a), c, Nk, mu_S, mu_K, v_c)
            vb = math.copysign(w, a) if w > 0.0 else 0.0
            fb[k] = (vb - a) / c
            if abs(vb) > thr and abs(vh[ix]) <= thr and math.isnan(t_switch[k]):
                t_switch[k] = t + dt
            vn[ix] = vb
            if state[k] == 2:
                nslip += 1
                slipped_any[k] = True
            elif w > 0.0:
                state[k] = 1 if a > 0.0 else -1
                nslip += 1
                slipped_any[k] = True
            if abs(vb) > vmax:
                vmax = abs(vb)
            wfric += -fb[k] * dt * vb - N[k] * dt * vn[bz[k]]
        if nslip == nb:
            all_once = True
        wtop = 0.0
        dvis = 0.0
        for i in range(n):
            wtop += P0 * f_top[i] * dt * vn[i]
            dvis += dt * Cv[i] * vn[i]
            u[i] += dt * vn[i]
            vh[i] = vn[i]
        t += dt
        acc[0] += wrod
        acc[1] += wtop
        acc[2] += dvis
        acc[3] += wfric
        acc[4] = FT
        fsum = FT
        for k in range(nb):
            fsum += fb[k]
        acc[8] += fsum * dt
        if FT > acc[5]:
            acc[5] = FT
            acc[6] = U1
            acc[7] = t
        if tensile >= 0:
            break
    return t, all_once, vmax, tensile
