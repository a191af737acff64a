"""Compiled (numba) integrators for grain contacts: Gear's fifth-order predictor–corrector and
velocity Verlet.

Both keep the state as a *Nordsieck vector* ``X[j] = dt^j/j! · d^j q/dt^j`` (j = 0…5 for Gear,
0…2 for Verlet), so the solution inside a step is the Taylor polynomial
``q(t_k + u dt) = Σ_j X[j] u^j``; contact ends and overlap maxima are located on it (bisection)
instead of at the step ends, which is what lets a constant step reproduce e_n and t_n to the
integrator's own accuracy.

* :func:`binary_impact_kernel` — two disks, 3 degrees of freedom each (x, y, θ), one contact,
  from the moment of touching (ξ = 0) to the moment ξ returns to 0.
* :func:`column_kernel` — a 1D column of N grains hitting a wall (the detachment effect).

Gear (Allen & Tildesley, App. E; Gear 1971): predictor = Pascal-triangle Taylor step of the
Nordsieck vector; one force evaluation at the predicted state; corrector
``X[j] += c_j (dt²/2 · a − X_p[2])`` with c = (c₀, 251/360, 1, 11/18, 1/6, 1/60) and c₀ = 3/20
for forces of the positions only, 3/16 when they depend on the velocities (:func:`gear_coefficients`).
Velocity Verlet with velocity-dependent forces evaluates them at the predicted velocity
v_k + dt a_k (second order).  The tangential displacement ζ = ∫ v_s dt is integrated over each
step by Simpson's rule on the Gear polynomial (trapezoid for Verlet).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit

from .forces import (N_HISTORY, hertz_damped, kuwabara_kono, linear_spring_dashpot, normal_force_kernel,
                     tangential_force_kernel)

__all__ = ["SCHEMES", "gear_coefficients", "binary_impact_kernel", "column_kernel", "REC_FIELDS"]


from ..numba_cache import drop_stale_cache

drop_stale_cache(__file__, str(Path(__file__).with_name("forces.py")))

#: integration schemes, in the order of their integer codes
SCHEMES = ("gear5", "verlet")
#: columns of the trajectory record of :func:`binary_impact_kernel`
REC_FIELDS = ("t", "xi", "xidot", "vs", "zeta", "fn", "fs")
#: Gear start-up: first step dt/2^RAMP_LEVELS, doubled every RAMP_STEPS steps
RAMP_LEVELS = 8
RAMP_STEPS = 4


def gear_coefficients(velocity_dependent: bool) -> np.ndarray:
    """Gear's corrector coefficients for a second-order equation, six values (fifth order)."""
    return np.array([3.0 / 16.0 if velocity_dependent else 3.0 / 20.0, 251.0 / 360.0, 1.0, 11.0 / 18.0,
                     1.0 / 6.0, 1.0 / 60.0])


@njit(cache=True)
def _kinematics(q, qd, R):
    """Overlap ξ, rate ξ̇, tangential velocity v_s and the normal n of two disks."""
    dx = q[1, 0] - q[0, 0]
    dy = q[1, 1] - q[0, 1]
    dist = math.sqrt(dx * dx + dy * dy)
    nx = dx / dist
    ny = dy / dist
    rvx = qd[1, 0] - qd[0, 0]
    rvy = qd[1, 1] - qd[0, 1]
    xid = -(rvx * nx + rvy * ny)
    vs = rvx * ny - rvy * nx + qd[0, 2] * R[0] + qd[1, 2] * R[1]     # s = (n_y, -n_x)
    return R[0] + R[1] - dist, xid, vs, nx, ny


@njit(cache=True)
def _pair_accel(q, qd, R, minv, ncode, npar, tcode, tpar, dzeta, h, h_out, acc):
    """Accelerations (2, 3) of the two disks; returns (ξ, ξ̇, v_s, F_n, F_s)."""
    xi, xid, vs, nx, ny = _kinematics(q, qd, R)
    fn = 0.0
    fs = 0.0
    if xi > 0.0 or (xi == 0.0 and xid > 0.0):
        fn = normal_force_kernel(ncode, npar, xi, xid, h, h_out)
        # F_s that keeps v_s constant: dv_s/dt = M F_s + G, G = -((v2-v1).s)((v2-v1).n)/d from the
        # rotation of n, M = 1/m1 + 1/m2 + R1^2/I1 + R2^2/I2
        rvx = qd[1, 0] - qd[0, 0]
        rvy = qd[1, 1] - qd[0, 1]
        G = -(rvx * ny - rvy * nx) * (rvx * nx + rvy * ny) / (R[0] + R[1] - xi)
        M = minv[0, 0] + minv[1, 0] + R[0] * R[0] * minv[0, 2] + R[1] * R[1] * minv[1, 2]
        fs = tangential_force_kernel(tcode, tpar, vs, fn, dzeta, -G / M, h, h_out)
    else:
        for i in range(N_HISTORY):
            h_out[i] = h[i]
    fx = fn * nx + fs * ny
    fy = fn * ny - fs * nx
    acc[1, 0] = fx * minv[1, 0]
    acc[1, 1] = fy * minv[1, 1]
    acc[1, 2] = R[1] * fs * minv[1, 2]
    acc[0, 0] = -fx * minv[0, 0]
    acc[0, 1] = -fy * minv[0, 1]
    acc[0, 2] = R[0] * fs * minv[0, 2]
    return xi, xid, vs, fn, fs


@njit(cache=True)
def _poly(X, nt, u, dt, q, qd):
    """q and dq/dt at t_k + u dt from the Nordsieck vector X (nt terms)."""
    for a in range(2):
        for b in range(3):
            s = 0.0
            sd = 0.0
            p = 1.0
            for j in range(nt):
                s += X[j, a, b] * p
                if j + 1 < nt:
                    sd += (j + 1) * X[j + 1, a, b] * p
                p *= u
            q[a, b] = s
            qd[a, b] = sd / dt


@njit(cache=True)
def _release(xi, xid, ncode, npar, h):
    """Positive while the contact carries force, ≤ 0 once it is over: ξ itself, except for the
    Walton–Braun law (unloading, ξ − ξ₀) and clipped laws (no attraction: ξ̇ < 0 and the unclipped
    F_n ≤ 0 end it; the grains then fly apart)."""
    if ncode == 4:
        if xi < h[0]:
            k2e = npar[2] + npar[3] * npar[0] * h[0]
            return xi - h[0] * (1.0 - npar[0] / k2e)
        return xi
    if npar[4] != 0.0 and xid < 0.0 and xi > 0.0:
        if ncode == 0:
            f = linear_spring_dashpot(xi, xid, npar[0], npar[1])
        elif ncode == 2:
            f = hertz_damped(xi, xid, npar[0], npar[1])
        elif ncode == 3:
            f = kuwabara_kono(xi, xid, npar[0], npar[1])
        else:
            f = xi
        return min(f, xi)
    return xi


@njit(cache=True)
def _bisect(X, nt, dt, R, which, q, qd, ncode, npar, h):
    """Root u in [0, 1] on the step polynomial of the release function (which = 0,
    :func:`_release`), of ξ̇ (which = 1) or of v_s (which = 2), positive (ξ̇) or nonzero at u = 0."""
    lo = 0.0
    hi = 1.0
    sgn = 1.0
    if which == 2:
        _poly(X, nt, 0.0, dt, q, qd)
        sgn = 1.0 if _kinematics(q, qd, R)[2] > 0.0 else -1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        _poly(X, nt, mid, dt, q, qd)
        r = _kinematics(q, qd, R)
        if which == 0:
            val = _release(r[0], r[1], ncode, npar, h)
        elif which == 1:
            val = r[1]
        else:
            val = r[2] * sgn
        if val > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@njit(cache=True)
def _rescale(X, f):
    """Nordsieck vector for a step f times the current one: X[j] *= f^j."""
    p = 1.0
    for j in range(1, 6):
        p *= f
        X[j] *= p


@njit(cache=True)
def _gear_predict(X, Xp):
    """Gear's predictor: the Taylor (Pascal-triangle) shift of the six scaled derivatives,
    Xp_i = Σ_{j ≥ i} C(j, i) X_j."""
    for i in range(6):
        Xp[i] = X[i]
        binom = 1.0
        for j in range(i + 1, 6):
            binom = binom * j / (j - i)
            Xp[i] += binom * X[j]


@njit(cache=True)
def _step(scheme, X, Xo, Xp, hs, q, qd, acc, h, ho, R, minv, ncode, npar, tcode, tpar, c, vs_prev):
    """One predict–evaluate–correct step of size hs (Xo receives the state at the step start);
    returns (F_n, F_s) of the evaluation.  The new history is left in ``ho`` (not committed)."""
    Xo[:] = X
    if scheme == 0:
        _gear_predict(X, Xp)
    else:
        Xp[0] = X[0] + X[1] + X[2]
        Xp[1] = X[1] + 2.0 * X[2]
        Xp[2] = X[2]
    for a in range(2):
        for b in range(3):
            qd[a, b] = Xp[1, a, b] / hs
    vs1 = _kinematics(Xp[0], qd, R)[2]
    if scheme == 0:                                    # ζ increment: Simpson on the step polynomial
        _poly(Xo, 6, 0.5, hs, q, qd)
        dz = hs / 6.0 * (vs_prev + 4.0 * _kinematics(q, qd, R)[2] + vs1)
        for a in range(2):
            for b in range(3):
                qd[a, b] = Xp[1, a, b] / hs
    else:
        dz = 0.5 * hs * (vs_prev + vs1)
    r = _pair_accel(Xp[0], qd, R, minv, ncode, npar, tcode, tpar, dz, h, ho, acc)
    g = 0.5 * hs * hs
    if scheme == 0:
        for i in range(6):
            for a in range(2):
                for b in range(3):
                    X[i, a, b] = Xp[i, a, b] + c[i] * (g * acc[a, b] - Xp[2, a, b])
    else:
        for a in range(2):
            for b in range(3):
                X[0, a, b] = Xp[0, a, b]
                X[1, a, b] = Xo[1, a, b] + Xo[2, a, b] + g * acc[a, b]
                X[2, a, b] = g * acc[a, b]
    return r[3], r[4]


@njit(cache=True)
def binary_impact_kernel(scheme, q0, qd0, R, minv, ncode, npar, tcode, tpar, dt, max_steps, c, rec,
                         q_end, qd_end):
    """Integrate one binary impact of two disks from the moment they touch.

    scheme: 0 = Gear 5th order, 1 = velocity Verlet.  q0, qd0: (2, 3) positions (x, y, θ) and
    velocities (with |r₂ − r₁| = R₁ + R₂); R: radii (2,); minv: (2, 3) inverse masses and moments
    of inertia; ncode/npar, tcode/tpar: packed laws (:mod:`.forces`); c: Gear coefficients (6,);
    rec: (n, 7) trajectory record (:data:`REC_FIELDS`, one row per step; n = 0 records nothing);
    q_end, qd_end: (2, 3) outputs, the state at the end of the contact.

    Gear starts with dt/2^RAMP_LEVELS and doubles the step (rescaling the Nordsieck vector) every
    RAMP_STEPS steps until it reaches dt: the unknown higher derivatives at t = 0 (set to 0) would
    otherwise cost a second-order error.  With the Walton–Braun normal law, whose stiffness jumps
    at the maximum overlap, the step that contains the maximum is split there, and with Coulomb
    friction (13) the step in which v_s crosses 0 (the contact rolls from then on, see
    :mod:`.forces`).  All other steps have the constant size dt.

    Returns (ended, t_end, xi_max, n_steps): ``ended`` is 1 if ξ returned to 0 within
    ``max_steps`` steps (0 otherwise; q_end/qd_end then hold the last state).
    """
    nt = 6 if scheme == 0 else 3
    X = np.zeros((6, 2, 3))
    Xo = np.zeros((6, 2, 3))
    Xp = np.zeros((6, 2, 3))
    q = np.zeros((2, 3))
    qd = np.zeros((2, 3))
    acc = np.zeros((2, 3))
    h = np.zeros(N_HISTORY)
    ho = np.zeros(N_HISTORY)
    level = RAMP_LEVELS if scheme == 0 else 0
    hs = dt / 2.0 ** level
    X[0] = q0
    X[1] = hs * qd0
    r = _pair_accel(q0, qd0, R, minv, ncode, npar, tcode, tpar, 0.0, h, ho, acc)
    h[:] = ho
    X[2] = 0.5 * hs * hs * acc
    vs_prev = r[2]
    xid_prev = r[1]
    xi_max = 0.0
    t = 0.0
    nrec = rec.shape[0]
    n_at_level = 0
    wb_pending = ncode == 4
    hertzian = scheme == 0 and 1 <= ncode <= 3
    hmin = dt / 2.0 ** RAMP_LEVELS
    xi_prev = 0.0
    for k in range(max_steps):
        if level > 0 and n_at_level == RAMP_STEPS:
            level -= 1
            n_at_level = 0
            hs *= 2.0
            _rescale(X, 2.0)
        n_at_level += 1
        if hertzian and xid_prev < 0.0 and xi_prev < 2.0 * hs * -xid_prev and hs > hmin:
            # ξ^(3/2) is not smooth at ξ = 0: halve the step as the contact closes, as at its start
            hs *= 0.5
            _rescale(X, 0.5)
        if level == 0 and (wb_pending or (tcode == 1 and h[6] == 0.0 and vs_prev != 0.0)):
            # events inside the coming step, located on its predictor polynomial: the overlap
            # maximum of a Walton-Braun contact (its stiffness jumps there) and the zero crossing of
            # v_s under Coulomb friction (the contact starts rolling).  Step exactly to the first.
            _poly(X, nt, 1.0, hs, q, qd)
            r = _kinematics(q, qd, R)
            u = 2.0
            ev = 0
            if wb_pending and r[1] < 0.0:
                u = _bisect(X, nt, hs, R, 1, q, qd, ncode, npar, h)
                ev = 1
            if tcode == 1 and h[6] == 0.0 and vs_prev * r[2] < 0.0:
                u2 = _bisect(X, nt, hs, R, 2, q, qd, ncode, npar, h)
                if u2 < u:
                    u = u2
                    ev = 2
            if ev > 0:
                if 1e-6 < u < 1.0 - 1e-6:
                    _rescale(X, u)
                    _step(scheme, X, Xo, Xp, u * hs, q, qd, acc, h, ho, R, minv, ncode, npar, tcode, tpar, c,
                          vs_prev)
                    h[:] = ho
                    _rescale(X, 1.0 / u)
                    t += u * hs
                for a in range(2):
                    for b in range(3):
                        qd[a, b] = X[1, a, b] / hs
                xi_s, xid_s, vs_prev = _kinematics(X[0], qd, R)[:3]
                if ev == 1:
                    wb_pending = False
                    h[0] = max(h[0], xi_s)
                    xi_max = max(xi_max, xi_s)
                    xid_prev = 1.0                      # the maximum is now behind us
                else:
                    # the contact rolls from here on: F_s jumps from -mu|F_n| to ~0, which the
                    # Nordsieck history cannot follow; restart the integrator at this point.
                    h[6] = 1.0
                    q[:] = X[0]
                    _pair_accel(q, qd, R, minv, ncode, npar, tcode, tpar, 0.0, h, ho, acc)
                    if scheme == 0:
                        level = RAMP_LEVELS
                        n_at_level = 0
                        hs = dt / 2.0 ** level
                    X[3:] = 0.0
                    for a in range(2):
                        for b in range(3):
                            X[1, a, b] = hs * qd[a, b]
                            X[2, a, b] = 0.5 * hs * hs * acc[a, b]
        fn, fs = _step(scheme, X, Xo, Xp, hs, q, qd, acc, h, ho, R, minv, ncode, npar, tcode, tpar, c, vs_prev)
        h[:] = ho
        for a in range(2):
            for b in range(3):
                qd[a, b] = X[1, a, b] / hs
        xi_c, xid_c, vs_c, nx, ny = _kinematics(X[0], qd, R)
        if xid_prev > 0.0 and xid_c <= 0.0:            # overlap maximum inside this step
            u = _bisect(Xo, nt, hs, R, 1, q, qd, ncode, npar, h)
            _poly(Xo, nt, u, hs, q, qd)
            xi_max = max(xi_max, _kinematics(q, qd, R)[0])
        xi_max = max(xi_max, xi_c)
        if k < nrec:
            rec[k, 0] = t + hs
            rec[k, 1] = xi_c
            rec[k, 2] = xid_c
            rec[k, 3] = vs_c
            rec[k, 4] = h[1]
            rec[k, 5] = fn
            rec[k, 6] = fs
        if k > 0 and _release(xi_c, xid_c, ncode, npar, h) <= 0.0:    # the contact ended in this step
            _poly(Xo, nt, 1.0, hs, q, qd)
            r = _kinematics(q, qd, R)
            if _release(r[0], r[1], ncode, npar, h) > 0.0:
                u = 1.0
                q_end[:] = X[0]
                for a in range(2):
                    for b in range(3):
                        qd_end[a, b] = X[1, a, b] / hs
            else:
                u = _bisect(Xo, nt, hs, R, 0, q, qd, ncode, npar, h)
                _poly(Xo, nt, u, hs, q_end, qd_end)
            return 1, t + u * hs, xi_max, k + 1
        t += hs
        vs_prev = vs_c
        xid_prev = xid_c
        xi_prev = xi_c
    q_end[:] = X[0]
    for a in range(2):
        for b in range(3):
            qd_end[a, b] = X[1, a, b] / hs
    return 0, t, xi_max, max_steps


@njit(cache=True)
def _column_accel(x, v, N, R, m, ncode, npar, h, h_out, acc):
    """Forces in a 1D column: contact 0 = wall (x = 0) – grain 0, contact i = grain i−1 – grain i.
    Returns the number of closed contacts."""
    for i in range(N):
        acc[i] = 0.0
    n_on = 0
    for c in range(N):
        if c == 0:
            xi = R - x[0]
            xid = -v[0]
        else:
            xi = 2.0 * R - (x[c] - x[c - 1])
            xid = -(v[c] - v[c - 1])
        if xi > 0.0 or (xi == 0.0 and xid > 0.0):
            f = normal_force_kernel(ncode, npar, xi, xid, h[c], h_out[c])
            n_on += 1
            acc[c] += f / m
            if c > 0:
                acc[c - 1] -= f / m
        else:
            for j in range(N_HISTORY):
                h_out[c, j] = 0.0                       # a reopened contact starts afresh
    return n_on


@njit(cache=True)
def _next_contact(x, v, N, R):
    """Time until the first open contact of the column closes in free flight (inf if none will)."""
    tmin = np.inf
    if v[0] < 0.0:
        tmin = (x[0] - R) / -v[0]
    for i in range(1, N):
        w = v[i - 1] - v[i]
        if w > 0.0:
            tmin = min(tmin, (x[i] - x[i - 1] - 2.0 * R) / w)
    return tmin


@njit(cache=True)
def column_kernel(N, R, m, ncode, npar, gap, v0, dt, max_steps, c, v_end):
    """A column of N equal grains (radius R, mass m) moving at −v0 towards a wall at x = 0, gaps
    ``gap`` between neighbours, grain 0 touching the wall at t = 0; Gear 5th order, constant dt.

    While every contact is open the grains fly freely, and the integrator jumps (exactly) to one
    step before the next contact closes; it stops when every contact is open and none will close
    again (0 ≤ v₀ ≤ v₁ ≤ …).  Writes the final velocities to ``v_end``; returns (ended, t, steps).
    """
    X = np.zeros((6, N))
    Xp = np.zeros((6, N))
    acc = np.zeros(N)
    v = np.zeros(N)
    h = np.zeros((N, N_HISTORY))
    ho = np.zeros((N, N_HISTORY))
    for i in range(N):
        X[0, i] = R + i * (2.0 * R + gap)
        X[1, i] = -v0 * dt
        v[i] = -v0
    _column_accel(X[0], v, N, R, m, ncode, npar, h, ho, acc)
    h[:, :] = ho
    X[2] = 0.5 * dt * dt * acc
    t = 0.0
    for k in range(max_steps):
        _gear_predict(X, Xp)
        for i in range(N):
            v[i] = Xp[1, i] / dt
        _column_accel(Xp[0], v, N, R, m, ncode, npar, h, ho, acc)
        for j in range(6):
            for i in range(N):
                X[j, i] = Xp[j, i] + c[j] * (0.5 * dt * dt * acc[i] - Xp[2, i])
        h[:, :] = ho
        t += dt
        for i in range(N):
            v[i] = X[1, i] / dt
        closed = X[0, 0] < R
        for i in range(1, N):
            closed = closed or X[0, i] - X[0, i - 1] < 2.0 * R
        if not closed:
            tau = _next_contact(X[0], v, N, R)
            if tau == np.inf:
                v_end[:] = v
                return 1, t, k + 1
            if tau > 2.0 * dt:                         # free flight: jump, no force acts
                for i in range(N):
                    X[0, i] += v[i] * (tau - dt)
                    X[1, i] = v[i] * dt
                X[2:] = 0.0
                t += tau - dt
    v_end[:] = v
    return 0, t, max_steps
