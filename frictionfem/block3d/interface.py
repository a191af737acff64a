"""The base stick/slip/contact problem of one time step of the 3D block, condensed onto the base nodes.

As in 2D (:mod:`frictionfem.block.interface`), the nodal forces of the substrate on the n base
nodes and their velocities are related by a dense symmetric positive definite dynamic stiffness::

    F = S (V − V_tr),   V = [v_1; …; v_d; v_z],  F = [τ_1; …; τ_d; N]

each block of length n (d = 2 tangential components x, y; d = 1 reproduces the 2D problem).
Per node, with v the tangential velocity d-vector and τ the tangential force on the block:

    contact, stick:  v = 0,  v_z closes the gap,  |τ| <= μ_S N,  N >= 0
    contact, slip:   v_z closes the gap,  τ = −μ(|v|) N v/|v|
    lifted:          τ = 0,  N = 0,  the gap stays open

Stick is a constraint (exact), not a penalty.  :func:`solve_vector_interface` solves this by an
active-set Newton in the velocities of the slipping and lifted nodes; the law μ(|v|) is
:func:`frictionfem.friction.evaluate`.  Activation is a return mapping: a stuck node whose
|τ| exceeds μ_S N starts slipping along −τ.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import friction
# the active-set bookkeeping shared with the 2D solve (compiled helpers of frictionfem.block.interface)
from ..block.interface import (LOCKED_TWO_CYCLE, ContactSolution, _column_of, _force_scale, _free_row,
                               _hold_normal, _initial_sets, _keep_only, _lift_or_land, _most_violating,
                               _newton_step, _node_states, _set_changes, _track_set, _zero_velocity,
                               raise_for_code)
from ..block import interface as _interface2d
from ..numba_cache import drop_stale_cache

drop_stale_cache(__file__, _interface2d.__file__, friction.__file__)

__all__ = ["solve_vector_interface"]


def solve_vector_interface(V_tr, vz_target, S, v0, state0, law, mu_S, mu_K, v_c,
                           unilateral=True, tol=1e-10, max_iter=100) -> ContactSolution:
    """Stick/slip with a vector slip velocity, and contact/lift-off, of the n base nodes in one step.

    Parameters
    ----------
    V_tr : numpy.ndarray
        trial base velocities with no base forces, ``[v_1; …; v_d; v_z]`` ((d+1)·n), d = 1 or 2.
    vz_target : numpy.ndarray
        normal velocity that closes the gap at the end of the step, per node (n).
    S : numpy.ndarray
        the step's dynamic stiffness of the base DOFs in the layout of ``V_tr`` (symmetric
        positive definite).
    v0 : numpy.ndarray
        warm start: the previous tangential velocities ``[v_1; …; v_d]`` (d·n).
    state0 : numpy.ndarray
        previous state per node (0 stuck, ±1 slipping, 2 lifted).
    law : str
        a friction law of :data:`frictionfem.friction.REGISTRY`.
    mu_S, mu_K, v_c : float
        its coefficients and characteristic speed.
    unilateral : bool
        let nodes lift off (Signorini); False keeps every node in contact.
    tol : float
        residual tolerance relative to μ_S max N.
    max_iter : int
        cap on the Newton iterations and on the active-set updates.

    Returns
    -------
    ContactSolution
        ``f`` the tangential forces ``[τ_1; …; τ_d]`` (d·n), ``N`` (n), ``v`` the tangential
        velocities (d·n), ``vz`` (n), ``state`` per node (1 slipping, 0 stuck, 2 lifted),
        ``contact``, ``iterations``.

    Raises
    ------
    frictionfem.block.interface.InterfaceNotConverged
        when the Newton iteration or the active set does not settle (the caller shortens the step).
    """
    n = int(np.asarray(vz_target).size)
    d = int(np.asarray(V_tr).size) // n - 1
    if d not in (1, 2) or (d + 1) * n != np.asarray(V_tr).size:
        raise ValueError(f"V_tr must hold 2n or 3n values for n = {n} base nodes, got {np.asarray(V_tr).size}")
    law_id = friction.law_index(law)
    st = np.ascontiguousarray(np.asarray(state0, dtype=np.int8)[:n])
    w0 = np.ascontiguousarray(v0, dtype=np.float64)
    if w0.size != d * n:
        w0 = np.zeros(d * n)
    code, V, F, state, it = _solve_vec(
        np.ascontiguousarray(V_tr, dtype=np.float64), np.ascontiguousarray(vz_target, dtype=np.float64),
        np.ascontiguousarray(S, dtype=np.float64), w0, st, d, law_id, float(mu_S), float(mu_K), float(v_c),
        bool(unilateral), float(tol), int(max_iter))
    raise_for_code(code, it, max_iter)
    return ContactSolution(f=F[:d * n].copy(), N=F[d * n:].copy(), v=V[:d * n].copy(), vz=V[d * n:].copy(),
                           state=state, contact=state != 2, iterations=int(it))


@njit(cache=True)
def _tnorm(X, i, n, d):
    """|(X[i], X[n+i], …)|: the tangential magnitude of node i."""
    s = 0.0
    for k in range(d):
        s += X[k * n + i] * X[k * n + i]
    return np.sqrt(s)


@njit(cache=True)
def _solve_vec(V_tr, vz_target, S, v0, state0, d, law, mu_S, mu_K, v_c, unilateral, tol, max_iter):
    """Compiled active-set Newton (see :func:`solve_vector_interface`).  Returns
    (code, V, F, state, iterations), code as :func:`frictionfem.block.interface.raise_for_code`."""
    n = vz_target.size
    zo = d * n                       # offset of the normal block
    s, c = _initial_sets(state0, n)
    s = np.abs(s)                    # 0 stuck, 1 slipping (in contact)
    # reference slip direction of each slipping node (unit), for reversal detection
    e = np.zeros(d * n)
    V = np.empty((d + 1) * n)
    for i in range(n):
        keep = s[i] != 0 or not c[i]
        for k in range(d):
            V[k * n + i] = v0[k * n + i] if keep else 0.0
        V[zo + i] = vz_target[i]
        w = _tnorm(V, i, n, d)
        if s[i] != 0:
            if w > 0.0:
                for k in range(d):
                    e[k * n + i] = V[k * n + i] / w
            else:
                s[i] = 0              # no direction known: let the return mapping decide
    F = S @ (V - V_tr)
    seen = np.zeros(max_iter + 1, np.int64)
    nseen = 0
    two_cycle = 0
    it = 0
    U = np.empty((d + 1) * n, np.int64)
    rowslip = np.empty((d + 1) * n, np.bool_)   # row belongs to a slipping node
    rownode = np.empty((d + 1) * n, np.int64)
    rowcomp = np.empty((d + 1) * n, np.int64)
    for outer in range(max_iter):
        # fix the known velocities: stuck -> v = 0; contact -> v_z = target
        for i in range(n):
            if c[i] and s[i] == 0:
                for k in range(d):
                    _zero_velocity(F, S, V, k * n + i)
            if c[i]:
                _hold_normal(F, S, V, vz_target, zo, i)
        # unknowns (= equation rows): tangential of slipping and lifted nodes, normal of lifted
        nu = 0
        for i in range(n):
            if (c[i] and s[i] != 0) or not c[i]:
                for k in range(d):
                    U[nu] = k * n + i
                    rowslip[nu] = c[i]
                    rownode[nu] = i
                    rowcomp[nu] = k
                    nu += 1
        for i in range(n):
            if not c[i]:
                U[nu] = zo + i
                rowslip[nu] = False
                rownode[nu] = i
                rowcomp[nu] = d
                nu += 1
        if nu > 0:
            col_of = _column_of(U, nu, (d + 1) * n)
            converged = False
            for inner in range(40):
                it += 1
                fscale = _force_scale(F, zo, n, mu_S)
                r = np.empty(nu)
                J = np.zeros((nu, nu))
                for a in range(nu):
                    i = rownode[a]
                    k = rowcomp[a]
                    row = U[a]
                    if rowslip[a]:
                        w = _tnorm(V, i, n, d)
                        m, dm = friction.evaluate(law, w, mu_S, mu_K, v_c)
                        Fz = F[zo + i]
                        # the current direction (the reference one while |v| = 0)
                        ek = V[row] / w if w > 0.0 else e[row]
                        r[a] = F[row] + m * Fz * ek
                        for b in range(nu):
                            J[a, b] = S[row, U[b]] + m * ek * S[zo + i, U[b]]
                        # d(μ e_k)/dv_j = μ' e_k e_j + μ (δ_kj − e_k e_j)/|v|
                        for q in range(d):
                            jq = q * n + i
                            eq = V[jq] / w if w > 0.0 else e[jq]
                            g = dm * ek * eq
                            if w > 0.0:
                                g += m * ((1.0 if q == k else 0.0) - ek * eq) / w
                            elif q != k or d > 1:
                                # |v| = 0: the direction is held at the reference one
                                g += m * ((1.0 if q == k else 0.0) - ek * eq) / (1e-12 * v_c)
                            J[a, col_of[jq]] += g * Fz
                    else:
                        _free_row(r, J, a, F, S, row, U, nu)
                step = _newton_step(J, r, nu, U, nu, V, F, S, tol * fscale)
                if step < 0:
                    state = np.empty(n, np.int8)
                    return 1, V, F, state, it
                if step == 1:
                    converged = True
                    break
                rev_any = False
                for i in range(n):
                    if c[i] and s[i] != 0:
                        dot = 0.0
                        for k in range(d):
                            dot += V[k * n + i] * e[k * n + i]
                        if dot <= 0.0:
                            rev_any = True
                        else:
                            w = _tnorm(V, i, n, d)
                            for k in range(d):
                                e[k * n + i] = V[k * n + i] / w
                if rev_any:
                    converged = True
                    break
            if not converged:
                state = np.empty(n, np.int8)
                return 1, V, F, state, it
        fscale, release, land, over, rev = _set_changes(F, V, vz_target, c, zo, n, unilateral, mu_S)
        for i in range(n):
            over[i] = c[i] and s[i] == 0 and _tnorm(F, i, n, d) > mu_S * max(F[zo + i], 0.0) + tol * fscale
            if c[i] and s[i] != 0:
                dot = 0.0
                for k in range(d):
                    dot += V[k * n + i] * e[k * n + i]
                rev[i] = dot <= 0.0
        if not (release.any() or land.any() or over.any() or rev.any()):
            F = S @ (V - V_tr)
            return 0, V, F, _node_states(s, c), it
        repeated, nseen, two_cycle = _track_set(seen, nseen, two_cycle, s, c)
        if two_cycle >= LOCKED_TWO_CYCLE:
            state = np.empty(n, np.int8)
            return 3, V, F, state, it
        if repeated:
            # the set is cycling: change only the node that violates its law the most
            viol = np.zeros(n)
            for i in range(n):
                if over[i]:
                    viol[i] = (_tnorm(F, i, n, d) - mu_S * max(F[zo + i], 0.0)) / fscale
                elif rev[i]:
                    viol[i] = _tnorm(V, i, n, d) * abs(S[i, i]) / fscale
            best = _most_violating(release, land, over, rev, viol, F, V, S, vz_target, zo, fscale)
            _keep_only(best, release, land, over, rev)
        for i in range(n):
            if _lift_or_land(i, release[i], land[i], c, s):
                # lands sliding the way it moves (see the 2D solve)
                w = _tnorm(V, i, n, d)
                if w > 0.0:
                    s[i] = 1
                    for k in range(d):
                        e[k * n + i] = V[k * n + i] / w
                else:
                    s[i] = 0
            if over[i]:
                # return mapping: slip along −τ_trial
                s[i] = 1
                ft = _tnorm(F, i, n, d)
                for k in range(d):
                    j = k * n + i
                    e[j] = -F[j] / ft
                    _zero_velocity(F, S, V, j)
            if rev[i]:
                s[i] = 0
    state = np.empty(n, np.int8)
    return 2, V, F, state, it
