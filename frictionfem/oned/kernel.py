"""The time loop of the 1D sheet, compiled with numba (the physics: :mod:`frictionfem.oned.model`).

:func:`run` advances the backward-Euler stepper of :func:`frictionfem.oned.model.simulate` step
by step, with the exact stick/slip active set and the banded Newton solve inside, and does the
per-step bookkeeping of the observables (cycles, bulk events, precursors, onsets, history and
interface snapshots) exactly as the Python loop (:func:`frictionfem.oned.model._simulate_python`)
does.  It returns to Python only when a buffer must grow, when a kick is due (the kicks use
numpy's Generator, kept in Python so that the random stream is the same), when the moment
profile turns tensile, or when the run stops.

The friction law enters by its registry index (:func:`frictionfem.friction.law_index`), through
:func:`frictionfem.friction.evaluate` and :func:`frictionfem.friction.node_slip_speed`: no law
formula is written here.  The linear solve is LAPACK's algorithm behind scipy's ``solve_banded``,
written out so that the compiled path and the Python one agree to the last bit: for the pure sheet
(tridiagonal) dgtsv, in :func:`_solve_tri` fused with the Newton residual, the update and the
active-set tests and restricted to the rows where the state can change (the comment above it says
why the result is the same bits); with shear lag (bandwidth 2) the banded LU dgbtf2/dgbtrs in
:func:`_solve_step`.

Caching: everything is cached on disk; the kernel inlines friction.py's code, so its cache is
dropped when friction.py changes (:func:`frictionfem.numba_cache.drop_stale_cache`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import friction
from ..loading import ramp_displacement
from ..numba_cache import drop_stale_cache

drop_stale_cache(__file__, friction.__file__)


# return codes of run()
DONE, GROW, KICK, TENSILE = 0, 1, 2, 3
# stop reasons (DONE)
STOP_NAMES = ("max_steps", "dt_min", "n_slip_events", "steady_sliding", "U_max")
# float state: indices
(F_T_, T_, DT_, U0_, V0_, EPMAX_, NEXTKICK_, LQS_T, LQS_U, LQS_R, LQS_E) = range(11)
N_FSTATE = 11
# int state: indices
(NSTEP_, NREJ_, INEV_, EPACT_, WASFAST_, NHIST_, NIFACE_, NEV_, NPREC_, NONS_, NCYC_, STOP_, SKIPKICK_,
 HAVEQS_) = range(14)
N_ISTATE = 14
# history rows
HIST_COLS = ("step", "t", "dt", "U", "F_T", "F_N", "ratio", "ell", "ell_inst", "n_stuck", "max_slip_rate",
             "in_event", "cycle", "qs")
N_HIST = len(HIST_COLS)


# --------------------------------------------------------------------------- banded algebra
@njit(cache=True)
def _matvec_banded(ab, bw, v, out):
    """out = A v for A in LAPACK band storage ab[bw + i − j, j] (diagonal, then the
    super-, then the sub-diagonals: the order of model._matvec_banded)."""
    n = v.size
    for i in range(n):
        out[i] = ab[bw, i] * v[i]
    for d in range(1, bw + 1):
        for i in range(n - d):
            out[i] += ab[bw - d, i + d] * v[i + d]
        for i in range(d, n):
            out[i] += ab[bw + d, i - d] * v[i - d]


@njit(cache=True)
def _gtsv(J, b, dl, d, du, n):
    """Solve the leading n × n block of the tridiagonal J x = b in place (b[:n] becomes x):
    LAPACK dgtsv with one right-hand side, statement by statement (the routine scipy's
    ``solve_banded`` calls for l = u = 1), so that the result is the same to the last bit.
    Returns False on a zero pivot."""
    for i in range(n):
        d[i] = J[1, i]
    for i in range(n - 1):
        du[i] = J[0, i + 1]
        dl[i] = J[2, i]
    for i in range(n - 1):
        last = i == n - 2                   # dgtsv's last elimination step keeps dl and du[i + 1]
        if abs(d[i]) >= abs(dl[i]):
            if d[i] != 0.0:
                fact = dl[i] / d[i]
                d[i + 1] = d[i + 1] - fact * du[i]
                b[i + 1] = b[i + 1] - fact * b[i]
            else:
                return False
            if not last:
                dl[i] = 0.0
        else:
            fact = d[i] / dl[i]
            d[i] = dl[i]
            temp = d[i + 1]
            d[i + 1] = du[i] - fact * temp
            if not last:
                dl[i] = du[i + 1]
                du[i + 1] = -fact * dl[i]
            du[i] = temp
            temp = b[i]
            b[i] = b[i + 1]
            b[i + 1] = temp - fact * b[i + 1]
    if d[n - 1] == 0.0:
        return False
    b[n - 1] = b[n - 1] / d[n - 1]
    if n > 1:
        b[n - 2] = (b[n - 2] - du[n - 2] * b[n - 1]) / d[n - 2]
    for i in range(n - 3, -1, -1):
        b[i] = (b[i] - du[i] * b[i + 1] - dl[i] * b[i + 2]) / d[i]
    return True


@njit(cache=True)
def _matvec_banded_rows(ab, bw, v, out, m):
    """Rows 0 .. m−1 of :func:`_matvec_banded` (the same operations in the same order)."""
    n = v.size
    for i in range(m):
        out[i] = ab[bw, i] * v[i]
    for d in range(1, bw + 1):
        for i in range(min(n - d, m)):
            out[i] += ab[bw - d, i + d] * v[i + d]
        for i in range(d, m):
            out[i] += ab[bw + d, i - d] * v[i - d]


@njit(cache=True)
def _solve_banded(J, bw, b, W, ipiv):
    """Solve J x = b in place (b becomes x) for the band J (2bw+1, n): LU with partial
    pivoting as LAPACK dgbtf2 + dgbtrs (kl = ku = bw).  W (n, 3bw+1) is work space holding
    the factors, W[j, kv + i − j] = A[i, j], kv = 2bw.  Returns False on a zero pivot."""
    n = b.size
    kl = bw
    ku = bw
    kv = ku + kl
    m = 3 * bw + 1
    for j in range(n):
        for r in range(m):
            W[j, r] = 0.0
        for r in range(2 * bw + 1):
            W[j, kl + r] = J[r, j]
    ju = 0
    for j in range(n):
        km = min(kl, n - 1 - j)
        jp = 0
        big = abs(W[j, kv])
        for q in range(1, km + 1):
            a = abs(W[j, kv + q])
            if a > big:
                big = a
                jp = q
        ipiv[j] = j + jp
        if W[j, kv + jp] == 0.0:
            return False
        ju = max(ju, min(j + ku + jp, n - 1))
        if jp != 0:
            # swap rows j and j + jp over the columns j .. ju
            for c in range(j, ju + 1):
                r1 = kv + j - c
                r2 = kv + j + jp - c
                tmp = W[c, r1]
                W[c, r1] = W[c, r2]
                W[c, r2] = tmp
        if km > 0:
            rp = 1.0 / W[j, kv]
            for q in range(1, km + 1):
                W[j, kv + q] *= rp
            for c in range(j + 1, ju + 1):
                ujc = W[c, kv + j - c]
                if ujc != 0.0:
                    for q in range(1, km + 1):
                        W[c, kv + j + q - c] -= W[j, kv + q] * ujc
    # forward: L with the row interchanges
    for j in range(n - 1):
        lm = min(kl, n - 1 - j)
        jp = ipiv[j]
        if jp != j:
            tmp = b[j]
            b[j] = b[jp]
            b[jp] = tmp
        bj = b[j]
        for q in range(1, lm + 1):
            b[j + q] -= W[j, kv + q] * bj
    # backward: U (kv superdiagonals), column oriented as dtbsv
    for j in range(n - 1, -1, -1):
        if b[j] != 0.0:
            b[j] = b[j] / W[j, kv]
            tmp = b[j]
            for i in range(max(0, j - kv), j):
                b[i] -= tmp * W[j, kv + i - j]
    return True


# --------------------------------------------------------------------------- one step
@njit(cache=True)
def _solve_step(law_id, ab, bw, r, fr, N, mS, mK, vc, stick, sign, v, max_iter, f_out,
                R, J, dv, react, W, ipiv, rev, T3):
    """Solve A v = r + f(v) with exact stick (the algorithm of model._solve_step).  ``stick``,
    ``sign``, ``v`` (unknown dofs) are updated in place; ``f_out`` gets the friction forces on
    the friction dofs.  Returns 0 on success, 1 if the step failed."""
    n = r.size
    nfr = fr.size
    for outer in range(max_iter):
        for k in range(nfr):
            if stick[k]:
                v[fr[k]] = 0.0
        # the active block: the pure sheet's stuck tail (every dof from m on stuck) is an identity
        # block with zero right-hand side, decoupled from the rows above it (their coupling
        # entries are the zeroed rows of the stuck dofs), and dgtsv never pivots into it; so
        # solving the leading m rows gives the same bits as the full solve (the tail: dv = 0).
        m = n
        if bw == 1:
            m = 0
            for k in range(nfr - 1, -1, -1):
                if not stick[k]:
                    m = fr[k] + 1
                    break
        ok = False
        for it in range(40):
            _matvec_banded_rows(ab, bw, v, R, m)
            for i in range(m):
                R[i] = R[i] - r[i]
            for q in range(2 * bw + 1):
                for c in range(m):
                    J[q, c] = ab[q, c]
            for k in range(nfr):
                i = fr[k]
                if i >= m:
                    break
                if stick[k]:
                    R[i] = 0.0
                else:
                    m_, dm_ = friction.evaluate(law_id, abs(v[i]), mS, mK, vc)
                    R[i] = R[i] - (-m_ * N[k] * sign[k])
                    J[bw, i] += dm_ * N[k]
            for k in range(nfr):
                if stick[k]:
                    st = fr[k]
                    if st >= m:
                        break
                    for d in range(-bw, bw + 1):
                        c = st + d
                        if c >= 0 and c < m:
                            J[bw - d, c] = 0.0
                    J[bw, st] = 1.0
            for i in range(m):
                dv[i] = -R[i]
            if bw == 1:
                if m > 0 and not _gtsv(J, dv, T3[0], T3[1], T3[2], m):
                    return 1
            elif not _solve_banded(J, bw, dv, W, ipiv):
                return 1
            scale = 0.0
            dmax = 0.0
            fin = True
            for i in range(m):          # dofs from m on: stuck, v = 0 and dv = 0
                v[i] += dv[i]
                a = abs(v[i])
                if not (a < math.inf):
                    fin = False
                if a > scale:
                    scale = a
                if abs(dv[i]) > dmax:
                    dmax = abs(dv[i])
            if scale < 1e-30:
                scale = 1e-30
            if not fin:
                return 1
            if dmax <= 1e-11 * scale + 1e-18:
                ok = True
                break
        if not ok:
            return 1
        _matvec_banded(ab, bw, v, react)
        for i in range(n):
            react[i] = react[i] - r[i]
        changed = False
        for k in range(nfr):
            if (not stick[k]) and v[fr[k]] * sign[k] <= 0.0:
                stick[k] = True
                rev[k] = True
                changed = True
            else:
                rev[k] = False
        for k in range(nfr):
            fs = react[fr[k]]
            if stick[k] and not rev[k] and abs(fs) > mS * N[k] * (1.0 + 1e-10):
                sign[k] = -1.0 if fs > 0.0 else 1.0
                Aii = ab[bw, fr[k]]
                w = friction.node_slip_speed(law_id, abs(-fs / Aii), 1.0 / Aii, N[k], mS, mK, vc)
                v[fr[k]] = sign[k] * max(w, 1e-6 * vc)
                stick[k] = False
                changed = True
        if not changed:
            for k in range(nfr):
                i = fr[k]
                if stick[k]:
                    f_out[k] = react[i]
                else:
                    m_, dm_ = friction.evaluate(law_id, abs(v[i]), mS, mK, vc)
                    f_out[k] = -m_ * N[k] * sign[k]
            return 0
    return 1


# --------------------------------------------------------------------------- one step, pure sheet
# The fast path of the pure sheet (bandwidth 1, friction dof k = unknown dof k): the same arithmetic as
# _solve_step + _gtsv, operation for operation, restricted to the rows where it can change anything.
#   * The Newton rows: the leading block 0 .. m-1 (m = last slipping dof + 1), as in _solve_step.  Its
#     residual, law evaluation and Jacobian row are formed inside dgtsv's forward elimination (row i+1
#     just before elimination step i), and the update v += dv and the convergence measures inside its
#     back substitution: one pass each way, and the independent work (the law's divisions) runs in
#     the shadow of the elimination's division chain.
#   * The reactions: exact (A v − r) on rows < hi = z + 1, where z bounds the dofs whose velocity may be
#     nonzero (this step's iterate and the last accepted one); on every row from hi on, v = +0 at the
#     row and its neighbours, and A v − r reduces exactly to Ku (the stiffness force, rows of k0 and c0
#     other than 0 are zero): +0 when Ku = ±0, else Ku itself, bit for bit.
#     The reactions, the reversal test and the release test run in one loop; the release test of the
#     rows from hi on is skipped where neither Ku nor the threshold μ_S N has changed since it last
#     failed there (bnd[B_TC]; the moment profile changes the threshold every step).
#   * The step matrix, the right-hand side and the stiffness force are formed only where needed: the
#     columns / rows < hi (extended when a release moves the block), and Ku only on the rows whose u moved.
#   * The iterate (v1, st1, sg1 in run) is kept equal to the state between steps instead of copied,
#     restored (on rejection) or copied back (on acceptance) only below z.
# bnd (int64): the bounds shared with run().
B_ABHI, B_RRHI, B_Z, B_HI, B_VO, B_TC = 0, 1, 2, 3, 4, 5


@njit(cache=True)
def _ensure_ab(ab, Kb, Cb, muu, dt, bnd, need):
    """Columns < need of the step matrix M/Δt + C + Δt K in band storage (the expression of run's full build)."""
    for c in range(bnd[B_ABHI], need):
        ab[0, c] = Cb[0, c] + dt * Kb[0, c]
        ab[1, c] = muu[c] / dt + Cb[1, c] + dt * Kb[1, c]
        ab[2, c] = Cb[2, c] + dt * Kb[2, c]
    if need > bnd[B_ABHI]:
        bnd[B_ABHI] = need


@njit(cache=True)
def _ensure_rr(rr, muu, vold, dt, Ku, k0, c0, U1, v01, bnd, need):
    """Rows < need of the step's right-hand side (the expression of run's full build)."""
    for i in range(bnd[B_RRHI], need):
        rr[i] = muu[i] * vold[i] / dt - Ku[i] - k0[i] * U1 - c0[i] * v01
    if need > bnd[B_RRHI]:
        bnd[B_RRHI] = need


@njit(cache=True)
def _solve_tri(law_id, ab, Kb, Cb, muu, dt, rr, Ku, k0, c0, vold, U1, v01, N, thr, mS, mK, vc, stick, sign, v,
               max_iter, react, d, dl, du, b, bnd):
    """_solve_step for the pure sheet (see the comment above): the same result to the last bit.
    On entry v == vold (bitwise) and v = +0 on the dofs from bnd[B_VO] on; on exit bnd[B_Z] bounds the
    dofs where v, stick or sign may have changed, bnd[B_HI] the rows of ``react`` that hold A v − r (from
    there on the reaction is Ku, or +0 where Ku = ±0).  Returns 0 on success, 1 if the step failed."""
    n = v.size
    z = bnd[B_VO]
    for outer in range(max_iter):
        for i in range(z):
            if stick[i]:
                v[i] = 0.0
        m = 0
        for i in range(z - 1, -1, -1):
            if not stick[i]:
                m = i + 1
                break
        hi = min(n, z + 1)
        _ensure_ab(ab, Kb, Cb, muu, dt, bnd, min(n, hi + 1))
        _ensure_rr(rr, muu, vold, dt, Ku, k0, c0, U1, v01, bnd, hi)
        ok = False
        for it in range(40):
            if m == 0:
                ok = True
                break
            # dgtsv (see _gtsv), forming row i of the Newton system (_solve_step's R and J; a stuck row
            # is the identity: R = 0, zeroed off-diagonals) just before elimination step i − 1; the
            # row being eliminated (cd, cdu, cb: d, du, b of row i − 1 after step i − 2) is carried in
            # registers, the rows are stored once final
            cd = 0.0
            cdu = 0.0
            cb = 0.0
            for i in range(m):
                if stick[i]:
                    R_ = 0.0
                    bi = -R_
                    di = 1.0
                    dui = 0.0
                    dlj = 0.0
                else:
                    s_ = ab[1, i] * v[i]
                    dui = 0.0
                    dlj = 0.0
                    if i < n - 1:
                        dui = ab[0, i + 1]
                        s_ += dui * v[i + 1]
                    if i >= 1:
                        dlj = ab[2, i - 1]
                        s_ += dlj * v[i - 1]
                    R_ = s_ - rr[i]
                    m_, dm_ = friction.evaluate(law_id, abs(v[i]), mS, mK, vc)
                    R_ = R_ - (-m_ * N[i] * sign[i])
                    bi = -R_
                    di = ab[1, i] + dm_ * N[i]
                if i > 0:
                    j = i - 1
                    last = i == m - 1
                    if abs(cd) >= abs(dlj):
                        if cd != 0.0:
                            fact = dlj / cd
                            di = di - fact * cdu
                            bi = bi - fact * cb
                        else:
                            bnd[B_Z] = z
                            return 1
                        d[j] = cd
                        du[j] = cdu
                        b[j] = cb
                        dl[j] = dlj if last else 0.0
                    else:
                        fact = cd / dlj
                        d[j] = dlj
                        temp = di
                        di = cdu - fact * temp
                        if not last:
                            dl[j] = dui
                            dui = -fact * dui
                        else:
                            dl[j] = dlj
                        du[j] = temp
                        b[j] = bi
                        bi = cb - fact * bi
                cd = di
                cdu = dui
                cb = bi
            d[m - 1] = cd
            du[m - 1] = cdu
            b[m - 1] = cb
            if d[m - 1] == 0.0:
                bnd[B_Z] = z
                return 1
            # back substitution (x1, x2: the two rows below, in registers), with v += dv and the
            # convergence measures of _solve_step (maxima: the order of the rows does not matter)
            x = b[m - 1] / d[m - 1]
            b[m - 1] = x
            vi = v[m - 1] + x
            v[m - 1] = vi
            a = abs(vi)
            fin = a < math.inf
            scale = a
            dmax = abs(x)
            if m > 1:
                x = (b[m - 2] - du[m - 2] * b[m - 1]) / d[m - 2]
                b[m - 2] = x
                vi = v[m - 2] + x
                v[m - 2] = vi
                a = abs(vi)
                if not (a < math.inf):
                    fin = False
                if a > scale:
                    scale = a
                if abs(x) > dmax:
                    dmax = abs(x)
            x1 = b[m - 2] if m > 1 else 0.0
            x2 = b[m - 1]
            for i in range(m - 3, -1, -1):
                t_ = b[i] - du[i] * x1
                t_ = t_ - dl[i] * x2
                x = t_ / d[i]
                b[i] = x
                x2 = x1
                x1 = x
                vi = v[i] + x
                v[i] = vi
                a = abs(vi)
                if not (a < math.inf):
                    fin = False
                if a > scale:
                    scale = a
                if abs(x) > dmax:
                    dmax = abs(x)
            if scale < 1e-30:
                scale = 1e-30
            if not fin:
                bnd[B_Z] = z
                return 1
            if dmax <= 1e-11 * scale + 1e-18:
                ok = True
                break
        if not ok:
            bnd[B_Z] = z
            return 1
        # reactions, reversals and releases (_solve_step's three loops, fused: the reaction of dof
        # k + 1 is formed before dof k may be released, a reversed dof is not tested for release).
        # Rows from hi on: stuck, reaction Ku (see above); those from bnd[B_TC] on are known to hold
        # |Ku| <= threshold (neither has changed since they were tested).
        changed = False
        tc = bnd[B_TC]
        kend = max(hi, tc)
        tail_rel = False
        rn = 0.0
        if hi > 0:
            rn = ab[1, 0] * v[0]
            if n > 1:
                rn += ab[0, 1] * v[1]
            rn = rn - rr[0]
        for k in range(kend):
            if k < hi:
                fs = rn
                react[k] = fs
                i = k + 1
                if i < hi:
                    s = ab[1, i] * v[i]
                    if i < n - 1:
                        s += ab[0, i + 1] * v[i + 1]
                    s += ab[2, i - 1] * v[i - 1]
                    rn = s - rr[i]
                if not stick[k]:
                    if v[k] * sign[k] <= 0.0:
                        stick[k] = True
                        changed = True
                    continue
            else:
                fs = Ku[k]                  # stuck (every dof from z on is), reaction Ku or +0
            if not abs(fs) > thr[k]:
                continue
            if k >= hi:
                tail_rel = True
            sign[k] = -1.0 if fs > 0.0 else 1.0
            Aii = ab[1, k] if k < bnd[B_ABHI] else muu[k] / dt + Cb[1, k] + dt * Kb[1, k]
            w = friction.node_slip_speed(law_id, abs(-fs / Aii), 1.0 / Aii, N[k], mS, mK, vc)
            v[k] = sign[k] * max(w, 1e-6 * vc)
            stick[k] = False
            changed = True
            if k + 1 > z:
                z = k + 1
        bnd[B_TC] = n if tail_rel else hi
        if not changed:
            bnd[B_Z] = z
            bnd[B_HI] = hi
            return 0
    bnd[B_Z] = z
    return 1


@njit(cache=True)
def _front(flags, x, L):
    """fronts.front_extent: extent from x = 0 of the leading run of True flags."""
    n = flags.size
    if n == 0 or not flags[0]:
        return 0.0
    for j in range(n):
        if not flags[j]:
            return 0.5 * (x[j - 1] + x[j])
    return L


# --------------------------------------------------------------------------- the loop
@njit(cache=True)
def _ku_rows(Kb, bw, u, Ku, m):
    """Rows 0 .. m−1 of Ku = K u (:func:`_matvec_banded`'s operations, row by row; bw = 1)."""
    n = u.size
    if bw != 1:
        _matvec_banded(Kb, bw, u, Ku)
        return
    for i in range(m):
        s = Kb[1, i] * u[i]
        if i < n - 1:
            s += Kb[0, i + 1] * u[i + 1]
        if i >= 1:
            s += Kb[2, i - 1] * u[i - 1]
        Ku[i] = s


@njit(cache=True)
def run(law_id, prm, iprm, Kb, Cb, muu, k0, c0, K0row, C0row, mass0, fr, fr_node, ifr, x, w, p,
        u, v, stick, sign, slipped, fst, ist, cyc, ev, prec, ons, hist, if_t, if_slip, if_rate, if_tau,
        if_p, if_stuck):
    """Advance the sheet until it stops or needs Python (see the module docstring); every array
    is updated in place; returns DONE, GROW, KICK or TENSILE.

    prm  = [mu_S, mu_K, v_c, V, ramp, F_N, L, P, h, dt_min, dt_max, dt_event, rtol, U_max,
            fast_rate, min_prec, kick, L**3]

    iprm = [bw, lag, kinetic, moment, max_iter, max_steps, n_slip_events, interface_every]
    cyc[c] = [start_t, start_U, peak_ratio, peak_t, peak_U, event_start_t, event_end_t, ell_qs]
    ev[e] = [start_t, start_U, end_t, end_U, ratio_at_start]; prec[k] = [t, U, ratio, length, cycle];
    ons[k] = [t, U, ratio, ell, cycle]; hist[:, step] = HIST_COLS."""
    mS, mK, vc, V, ramp, F_N, L, P, h = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6], prm[7], prm[8]
    dt_min, dt_max, dt_event, rtol, U_max = prm[9], prm[10], prm[11], prm[12], prm[13]
    fast_rate, min_prec, kick, L3 = prm[14], prm[15], prm[16], prm[17]
    bw, lag, kinetic, moment = iprm[0], iprm[1] != 0, iprm[2] != 0, iprm[3] != 0
    max_iter, max_steps, n_slip_events, iface_every = iprm[4], iprm[5], iprm[6], iprm[7]
    n = u.size
    nfr = fr.size
    Nn = x.size
    # the pure sheet's fast path (_solve_tri): bandwidth 1 and friction dof k = unknown dof k
    tri = bw == 1 and nfr == n
    if tri:
        for k in range(nfr):
            if fr[k] != k or fr_node[k] != k + 1:
                tri = False
    ab = np.empty((2 * bw + 1, n))
    J = np.empty((2 * bw + 1, n))
    W = np.empty((n, 3 * bw + 1))
    T3 = np.empty((3, n))
    ipiv = np.empty(n, np.int64)
    R = np.empty(n)
    dv = np.empty(n)
    react = np.empty(n)
    rr = np.empty(n)
    Ku = np.empty(n)
    v1 = np.empty(n)
    st1 = np.empty(nfr, np.bool_)
    rev = np.empty(nfr, np.bool_)
    sg1 = np.empty(nfr)
    f1 = np.empty(nfr)
    Nf = np.empty(nfr)
    thr = np.empty(nfr)
    slipping = np.zeros(Nn, np.bool_)
    bnd = np.zeros(6, np.int64)
    bnd[B_TC] = n
    # the iterate (v1, st1, sg1) equals the state (v, stick, sign) between steps; v = +0 from vo on;
    # Ku is K u except on the rows < ku_dirty; slipping is False from node sl_hi + 1 on
    for i in range(n):
        v1[i] = v[i]
    for k in range(nfr):
        st1[k] = stick[k]
        sg1[k] = sign[k]
        Nf[k] = p[fr_node[k]] * w[fr_node[k]]
        thr[k] = mS * Nf[k] * (1.0 + 1e-10)
    vo = n
    ku_dirty = n
    sl_hi = nfr
    ab_dt = -1.0
    hcap = hist.shape[1]
    icap = if_t.size
    pcap = prec.shape[0]
    ocap = ons.shape[0]
    t, dt, u0, v0, F_T = fst[T_], fst[DT_], fst[U0_], fst[V0_], fst[F_T_]
    while ist[NSTEP_] < max_steps:
        if ist[NHIST_] >= hcap or ist[NIFACE_] >= icap or ist[NPREC_] >= pcap or ist[NONS_] >= ocap:
            fst[T_], fst[DT_], fst[U0_], fst[V0_], fst[F_T_] = t, dt, u0, v0, F_T
            return GROW
        if ist[SKIPKICK_] != 0:
            ist[SKIPKICK_] = 0
        elif kick > 0.0 and t >= fst[NEXTKICK_]:
            fst[T_], fst[DT_], fst[U0_], fst[V0_], fst[F_T_] = t, dt, u0, v0, F_T
            return KICK
        t1 = t + dt
        U1 = ramp_displacement(t1, V, ramp)
        v01 = (U1 - u0) / dt
        if dt != ab_dt:
            bnd[B_ABHI] = 0
            if not tri:
                for q in range(2 * bw + 1):
                    for c in range(n):
                        ab[q, c] = Cb[q, c] + dt * Kb[q, c] if q != bw else muu[c] / dt + Cb[q, c] + dt * Kb[q, c]
                bnd[B_ABHI] = n
            ab_dt = dt
        if ku_dirty > 0:
            _ku_rows(Kb, bw, u, Ku, ku_dirty)
            if ku_dirty > bnd[B_TC]:
                bnd[B_TC] = ku_dirty
            ku_dirty = 0
        if tri:
            bnd[B_RRHI] = 0
            bnd[B_VO] = vo
            status = _solve_tri(law_id, ab, Kb, Cb, muu, dt, rr, Ku, k0, c0, v, U1, v01, Nf, thr, mS, mK, vc,
                                st1, sg1, v1, max_iter, react, T3[0], T3[1], T3[2], R, bnd)
            z = bnd[B_Z]
            zk = z
        else:
            for i in range(n):
                rr[i] = muu[i] * v[i] / dt - Ku[i] - k0[i] * U1 - c0[i] * v01
            status = _solve_step(law_id, ab, bw, rr, fr, Nf, mS, mK, vc, st1, sg1, v1, max_iter, f1,
                                 R, J, dv, react, W, ipiv, rev, T3)
            z = n
            zk = nfr
        if status != 0:
            for i in range(z):
                v1[i] = v[i]
            for k in range(zk):
                st1[k] = stick[k]
                sg1[k] = sign[k]
            ist[NREJ_] += 1
            if dt <= dt_min * 1.0001:
                ist[STOP_] = 1
                break
            dt = max(0.3 * dt, dt_min)
            continue
        vmx = 0.0
        dmx = 0.0
        for k in range(zk):             # from zk on v1 = v = +0
            a = abs(v1[fr[k]])
            if a > vmx:
                vmx = a
            d = abs(v1[fr[k]] - v[fr[k]])
            if d > dmx:
                dmx = d
        err = dmx / (rtol * max(vmx, vc))
        if err > 1.0 and dt > dt_min * 1.0001:
            for i in range(z):
                v1[i] = v[i]
            for k in range(zk):
                st1[k] = stick[k]
                sg1[k] = sign[k]
            ist[NREJ_] += 1
            dt = max(dt_min, dt * max(0.2, 0.9 / err))
            continue
        # accept
        for i in range(z):              # from z on v1 = +0: u unchanged
            u[i] = u[i] + dt * v1[i]
        a0 = (v01 - v0) / dt
        vo = 0
        for i in range(z):
            v[i] = v1[i]
            if v1[i] != 0.0 or math.copysign(1.0, v1[i]) < 0.0:
                vo = i + 1
        if not tri:
            vo = n
        ku_dirty = min(n, z + 1)
        u0, v0, t = U1, v01, t1
        for k in range(zk):
            stick[k] = st1[k]
            sign[k] = sg1[k]
        ist[NSTEP_] += 1
        nst = ist[NSTEP_]
        # rod reaction: m0 a0 + (K[0] · [u0, u] + C[0] · [v0, v])
        ku = K0row[0] * u0
        for j in range(1, K0row.size):
            ku += K0row[j] * u[j - 1]
        cv = C0row[0] * v0
        for j in range(1, C0row.size):
            cv += C0row[j] * v[j - 1]
        F_T = mass0 * a0 + (ku + cv)
        if not lag:
            if v0 > 0.0:
                m_, dm_ = friction.evaluate(law_id, abs(v0), mS, mK, vc)
                f0 = -m_ * p[0] * w[0]
            elif kinetic:
                f0 = -mK * p[0] * w[0]
            else:
                f0 = 0.0
            F_T -= f0
        ratio = F_T / F_N
        # node flags: every friction dof from zk on is stuck, so only nodes up to the last bound move
        kk = max(zk, sl_hi)
        if not tri:
            for j in range(Nn):
                slipping[j] = False
        for k in range(kk):
            slipping[fr_node[k]] = not stick[k]
        sl_hi = zk
        if not lag:
            slipping[0] = v0 > 0.0
        jhi = Nn if not tri else min(Nn, kk + 1)
        n_slipping = 0
        for j in range(jhi):
            if slipping[j]:
                slipped[j] = True
                n_slipping += 1
        ell = _front(slipped, x, L)
        ell_inst = _front(slipping, x, L)
        vmax = vmx
        c = ist[NCYC_] - 1
        new_event = False
        if ratio > cyc[c, 2]:
            cyc[c, 2], cyc[c, 3], cyc[c, 4] = ratio, t, u0
        fast = vmax > fast_rate
        qs = -1.0
        if ist[INEV_] == 0:
            qs = float(c)
            if not fast:
                cyc[c, 7] = ell
                fst[LQS_T], fst[LQS_U], fst[LQS_R], fst[LQS_E] = t, u0, ratio, ell
                ist[HAVEQS_] = 1
            if fast and ist[WASFAST_] == 0 and ist[HAVEQS_] != 0:
                k = ist[NONS_]
                ons[k, 0], ons[k, 1], ons[k, 2], ons[k, 3], ons[k, 4] = (fst[LQS_T], fst[LQS_U], fst[LQS_R],
                                                                         fst[LQS_E], float(c))
                ist[NONS_] += 1
            if ell_inst > 0.0 and t > 0:
                ist[EPACT_] = 1
                fst[EPMAX_] = max(fst[EPMAX_], ell_inst)
            if ist[EPACT_] != 0 and ell_inst < 0.5 * fst[EPMAX_]:
                if fst[EPMAX_] >= min_prec:
                    k = ist[NPREC_]
                    prec[k, 0], prec[k, 1], prec[k, 2], prec[k, 3], prec[k, 4] = t, u0, ratio, fst[EPMAX_], float(c)
                    ist[NPREC_] += 1
                    new_event = True
                ist[EPACT_] = 0
                fst[EPMAX_] = 0.0
            if n_slipping == Nn:
                ist[INEV_] = 1
                new_event = True
                cyc[c, 5] = t
                e = ist[NEV_]
                ev[e, 0], ev[e, 1], ev[e, 2], ev[e, 3], ev[e, 4] = t, u0, math.nan, math.nan, ratio
                ist[NEV_] += 1
                ist[EPACT_] = 0
                fst[EPMAX_] = 0.0
        elif n_slipping < 0.5 * Nn:
            ist[INEV_] = 0
            new_event = True
            cyc[c, 6] = t
            e = ist[NEV_] - 1
            ev[e, 2], ev[e, 3] = t, u0
            c1 = ist[NCYC_]
            cyc[c1, 0], cyc[c1, 1], cyc[c1, 2] = t, u0, -math.inf
            cyc[c1, 3], cyc[c1, 4], cyc[c1, 5], cyc[c1, 6], cyc[c1, 7] = math.nan, math.nan, math.nan, math.nan, math.nan
            ist[NCYC_] += 1
            for j in range(Nn):
                slipped[j] = slipping[j]
            ell = _front(slipped, x, L)
        ist[WASFAST_] = 1 if fast else 0
        hk = ist[NHIST_]
        hist[0, hk], hist[1, hk], hist[2, hk], hist[3, hk], hist[4, hk] = float(nst), t, dt, u0, F_T
        hist[5, hk], hist[6, hk], hist[7, hk], hist[8, hk] = F_N, ratio, ell, ell_inst
        hist[9, hk], hist[10, hk], hist[11, hk] = float(Nn - n_slipping), vmax, float(ist[INEV_])
        hist[12, hk], hist[13, hk] = float(ist[NCYC_] - 1), qs
        ist[NHIST_] += 1
        if nst % iface_every == 0 or new_event:
            s = ist[NIFACE_]
            if_t[s] = t
            for j in range(Nn):
                dof = ifr[j]
                if_slip[s, j] = u0 if dof == 0 else u[dof - 1]
                if_rate[s, j] = v0 if dof == 0 else v[dof - 1]
                if_tau[s, j] = 0.0
                if_p[s, j] = p[j]
                if_stuck[s, j] = not slipping[j]
            if tri:
                # the friction forces of the accepted solve (_solve_step's f_out): the reaction of a
                # stuck dof (A v − r below bnd[B_HI], Ku or +0 from there on), the law on a slipping one
                for k in range(nfr):
                    if stick[k]:
                        if k < bnd[B_HI]:
                            f1[k] = react[k]
                        else:
                            f1[k] = Ku[k] if Ku[k] != 0.0 else 0.0
                    else:
                        m_, dm_ = friction.evaluate(law_id, abs(v[k]), mS, mK, vc)
                        f1[k] = -m_ * Nf[k] * sign[k]
            for k in range(nfr):
                if_tau[s, fr_node[k]] = -f1[k] / w[fr_node[k]]
            if not lag:
                if v0 > 0.0:
                    m_, dm_ = friction.evaluate(law_id, abs(v0), mS, mK, vc)
                    if_tau[s, 0] = m_ * p[0]
                else:
                    if_tau[s, 0] = 0.0
            ist[NIFACE_] += 1
        if moment:
            a = 12.0 * max(F_T, 0.0) * h / L3
            pmin = math.inf
            for j in range(Nn):
                p[j] = P + a * (x[j] - 0.5 * L)
                pmin = min(pmin, p[j])
            if pmin < 0.0:
                fst[T_], fst[DT_], fst[U0_], fst[V0_], fst[F_T_] = t, dt, u0, v0, max(F_T, 0.0)
                return TENSILE
            for k in range(nfr):
                Nf[k] = p[fr_node[k]] * w[fr_node[k]]
                thr[k] = mS * Nf[k] * (1.0 + 1e-10)
            bnd[B_TC] = n
        # stopping
        n_ended = 0
        for e in range(ist[NEV_]):
            if not math.isnan(ev[e, 2]):
                n_ended += 1
        if n_ended >= n_slip_events:
            ist[STOP_] = 2
            break
        if ist[NEV_] >= n_slip_events and ist[INEV_] != 0:
            e = ist[NEV_] - 1
            if u0 - ev[e, 1] >= max(ev[e, 1] - cyc[ist[NCYC_] - 1, 1], 1e-12):
                ist[STOP_] = 3
                break
        if u0 >= U_max:
            ist[STOP_] = 4
            break
        dt_new = dt * min(1.5, 0.9 / max(err, 1e-3))
        if fast or ist[INEV_] != 0:
            dt_new = min(dt_new, dt_event)
        dt = min(max(dt_new, dt_min), dt_max)
    fst[T_], fst[DT_], fst[U0_], fst[V0_], fst[F_T_] = t, dt, u0, v0, F_T
    return DONE
