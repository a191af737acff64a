"""The base stick/slip/contact problem of one time step, condensed onto the base nodes.

After the bulk has been factorised for the step, the nodal forces that the substrate
exerts on the n base nodes (tangential friction f, normal reaction N) and the base
velocities are related by a dense symmetric positive definite "dynamic stiffness"::

    [f; N] = S ([v; v_z] − [v_tr; v_z,tr])

with (v_tr, v_z,tr) the base velocities the step would produce with no base forces.  Each
node must then satisfy the local Amontons law exactly (stick is a constraint, not a spring)
and, for unilateral contact, Signorini's conditions::

    contact, stick:  v = 0,  v_z closes the gap,  |f| <= μ_S N,  N >= 0
    contact, slip:   v_z closes the gap,  f = −μ(|v|) N sign(v)
    lifted:          f = 0,  N = 0,  the gap stays open

:func:`solve_contact_interface` solves this nonsmooth system by an active-set Newton method
in the velocities of the slipping and lifted nodes.  It knows nothing of how the step is
integrated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from numba import njit

from .. import friction
from ..numba_cache import drop_stale_cache

drop_stale_cache(__file__, friction.__file__)


class InterfaceNotConverged(RuntimeError):
    """The stick/slip solve did not converge (the caller shortens the time step).
    ``iterations``: the Newton iterations spent before giving up."""

    def __init__(self, message, iterations=0):
        super().__init__(message)
        self.iterations = iterations


# an active set that alternates between the same two states this many outer iterations in a
# row is locked: giving up at once costs what the remaining iterations up to max_iter would
# (measured over L/H = 4, 8, 16 runs: solves that converge never repeat a two-cycle more than
# once in a row; those that fail repeat it 70–98 times, until max_iter)
LOCKED_TWO_CYCLE = 8


class TensileContact(RuntimeError):
    """The base normal force turned tensile somewhere (u_z = 0 would need adhesion)."""


@dataclass
class ContactSolution:
    """The solved base of one step, per base node: friction force ``f`` on the block, normal force ``N``
    (compression > 0, 0 where lifted), tangential slip velocity ``v``, normal velocity ``vz``, ``state``
    (-1/+1 slipping, 0 stuck, 2 lifted off), ``contact`` (True where the node touches the substrate),
    and the Newton ``iterations`` taken. Forces per unit depth in E·H, velocities in √(E/ρ).
    """
    f: np.ndarray        # tangential friction force on the block per node
    N: np.ndarray        # normal force per node (compression > 0; 0 where lifted)
    v: np.ndarray        # tangential slip velocity per node
    vz: np.ndarray       # normal velocity per node
    state: np.ndarray    # -1/+1 slipping, 0 stuck, 2 lifted off
    contact: np.ndarray  # True where the node touches the substrate
    iterations: int


def solve_contact_interface(V_tr, vz_target, S, v0, state0, law, mu_S, mu_K, v_c,
                            unilateral=True, tol=1e-10, max_iter=100) -> ContactSolution:
    """Stick/slip *and* contact/lift-off of the n base nodes in one step, in velocity form.

    ``S`` (2n×2n, symmetric positive definite) is the step's dynamic stiffness of the base
    DOFs ``[x-DOFs; z-DOFs]``: the nodal forces on the block that produce base velocities
    ``V`` are ``F = S (V − V_tr)``, ``V_tr`` being the velocities with no base forces.
    Per node:

    * contact, stuck:   v = 0, v_z = vz_target (closes the gap at the end of the step),
      |f| <= μ_S N with N = F_z >= 0;
    * contact, slipping: v_z = vz_target, f = −μ(|v|) N sign(v);
    * lifted (``unilateral`` only): f = 0, N = 0, and the gap stays open (v_z >= vz_target).

    Only the velocities of slipping and lifted nodes are unknown, so each Newton iteration
    solves a system the size of the slipping zone (none at all while the base is stuck);
    the active sets are updated as in a return mapping: stuck nodes over μ_S N slip against
    their force, slipping nodes whose velocity reverses stick, contact nodes with N < 0 lift
    (unilateral), lifted nodes whose gap would close land (sliding the way they move).  ``v0`` is the warm start
    (previous slip velocities), ``state0`` the previous states (2 = lifted).
    """
    law_id = friction.law_index(law)
    st = np.asarray(state0, dtype=np.int8)
    out = _solve(np.ascontiguousarray(V_tr, dtype=np.float64), np.ascontiguousarray(vz_target, dtype=np.float64),
                 np.ascontiguousarray(S, dtype=np.float64), np.ascontiguousarray(v0, dtype=np.float64), st,
                 law_id, float(mu_S), float(mu_K), float(v_c), bool(unilateral), float(tol), int(max_iter))
    code, V, F, state, it = out
    raise_for_code(code, it, max_iter)
    n = vz_target.size
    return ContactSolution(f=F[:n].copy(), N=F[n:].copy(), v=V[:n].copy(), vz=V[n:].copy(), state=state,
                           contact=state != 2, iterations=int(it))


def raise_for_code(code: int, iterations: int, max_iter: int) -> None:
    """Raise :class:`InterfaceNotConverged` for a failure code of :func:`_solve` (1–3); 0 passes."""
    if code == 1:
        raise InterfaceNotConverged("Newton did not converge for a fixed contact/stick/slip set", iterations)
    if code == 2:
        raise InterfaceNotConverged(f"contact/stick/slip set did not settle in {max_iter} iterations", iterations)
    if code == 3:
        raise InterfaceNotConverged("contact/stick/slip set locked in a two-cycle (the step is too long "
                                    "for the velocity weakening)", iterations)


@njit(cache=True)
def _add_row(F, S, j, dv):
    """F += dv · S[j, :] (the change of S V when V_j changes by dv; S symmetric)."""
    Sj = S[j]
    for q in range(F.size):
        F[q] += dv * Sj[q]


@njit(cache=True)
def _solve(V_tr, vz_target, S, v0, state0, law, mu_S, mu_K, v_c, unilateral, tol, max_iter):
    """Compiled active-set Newton (see :func:`solve_contact_interface`).  Returns
    (code, V, F, state, iterations) with code 0 = converged, 1 = Newton failed, 2 = the set
    did not settle in max_iter, 3 = the set is locked in a two-cycle (LOCKED_TWO_CYCLE)."""
    n = vz_target.size
    s = np.zeros(n, np.int8)
    c = np.ones(n, np.bool_)
    for i in range(n):
        if state0[i] == 2:
            c[i] = False
        else:
            s[i] = state0[i]
    V = np.empty(2 * n)
    for i in range(n):
        V[i] = v0[i] if (s[i] != 0 or not c[i]) else 0.0
        V[n + i] = vz_target[i]
    # F = S (V − V_tr) is kept up to date incrementally: a change dV_j of one velocity adds
    # dV_j S[j, :] (S is symmetric), O(n) per changed unknown instead of O(n²) per product;
    # it is recomputed exactly before it is returned
    F = S @ (V - V_tr)
    seen = np.zeros(max_iter + 1, np.int64)
    nseen = 0
    two_cycle = 0  # outer iterations in a row whose set equals the one two iterations back
    it = 0
    U = np.empty(2 * n, np.int64)
    rows = np.empty(2 * n, np.int64)
    isslip = np.zeros(2 * n, np.bool_)
    for outer in range(max_iter):
        # unknown velocities: x of slipping and lifted nodes, z of lifted nodes
        nu = 0
        for i in range(n):
            if (c[i] and s[i] != 0) or not c[i]:
                U[nu] = i
                nu += 1
        for i in range(n):
            if not c[i]:
                U[nu] = n + i
                nu += 1
        for i in range(n):
            if c[i] and s[i] == 0 and V[i] != 0.0:
                _add_row(F, S, i, -V[i])
                V[i] = 0.0
            if c[i] and V[n + i] != vz_target[i]:
                _add_row(F, S, n + i, vz_target[i] - V[n + i])
                V[n + i] = vz_target[i]
        # equations: slip rows (x of slipping nodes), then x and z rows of lifted nodes
        nr = 0
        for i in range(n):
            if c[i] and s[i] != 0:
                rows[nr] = i
                isslip[nr] = True
                nr += 1
        for i in range(n):
            if not c[i]:
                rows[nr] = i
                isslip[nr] = False
                nr += 1
        for i in range(n):
            if not c[i]:
                rows[nr] = n + i
                isslip[nr] = False
                nr += 1
        if nu > 0:
            col_of = -np.ones(2 * n, np.int64)
            for a in range(nu):
                col_of[U[a]] = a
            converged = False
            for inner in range(40):
                it += 1
                fscale = 0.0
                for i in range(n):
                    fscale = max(fscale, abs(F[n + i]))
                fscale = mu_S * max(fscale, 1e-300)
                r = np.empty(nr)
                J = np.empty((nr, nu))
                rmax = 0.0
                for a in range(nr):
                    i = rows[a]
                    if isslip[a]:
                        si = float(s[i])
                        w = max(si * V[i], 0.0)
                        m, dm = friction.evaluate(law, w, mu_S, mu_K, v_c)
                        Fz = F[n + i]
                        r[a] = F[i] + si * m * Fz
                        for b in range(nu):
                            J[a, b] = S[i, U[b]] + si * m * S[n + i, U[b]]
                        J[a, col_of[i]] += dm * Fz
                    else:
                        r[a] = F[i]
                        for b in range(nu):
                            J[a, b] = S[i, U[b]]
                    rmax = max(rmax, abs(r[a]))
                if rmax <= tol * fscale:
                    converged = True
                    break
                dy = np.linalg.solve(J, -r)
                for b in range(nu):
                    V[U[b]] += dy[b]
                    _add_row(F, S, U[b], dy[b])
                rev_any = False
                for a in range(nr):
                    if isslip[a]:
                        i = rows[a]
                        if s[i] * V[i] < 0.0:
                            rev_any = True
                if rev_any:
                    converged = True
                    break
            if not converged:
                return 1, V, F, s, it
        fscale = 0.0
        for i in range(n):
            fscale = max(fscale, abs(F[n + i]))
        fscale = mu_S * max(fscale, 1e-300)
        release = np.zeros(n, np.bool_)
        land = np.zeros(n, np.bool_)
        over = np.zeros(n, np.bool_)
        rev = np.zeros(n, np.bool_)
        changed = False
        for i in range(n):
            N = F[n + i]
            if unilateral:
                release[i] = c[i] and N < 0.0
                land[i] = (not c[i]) and V[n + i] < vz_target[i]
            over[i] = c[i] and s[i] == 0 and abs(F[i]) > mu_S * max(N, 0.0) + tol * fscale
            rev[i] = c[i] and s[i] != 0 and s[i] * V[i] <= 0.0
            if release[i] or land[i] or over[i] or rev[i]:
                changed = True
        if not changed:
            F = S @ (V - V_tr)
            state = np.empty(n, np.int8)
            for i in range(n):
                state[i] = s[i] if c[i] else 2
            return 0, V, F, state, it
        h = np.int64(1469598103934665603)
        for i in range(n):
            h = (h ^ np.int64(3 * (s[i] + 1) + (1 if c[i] else 0))) * np.int64(1099511628211)
        repeated = False
        for k in range(nseen):
            if seen[k] == h:
                repeated = True
        seen[nseen] = h
        nseen += 1
        two_cycle = two_cycle + 1 if (nseen >= 3 and seen[nseen - 1] == seen[nseen - 3]) else 0
        if two_cycle >= LOCKED_TWO_CYCLE:
            return 3, V, F, s, it
        if repeated:
            # the set is cycling: change only the node that violates its law the most
            best, vbest = -1, -1.0
            for i in range(n):
                v = -1.0
                if release[i]:
                    v = -F[n + i] / fscale
                elif land[i]:
                    v = (vz_target[i] - V[n + i]) * abs(S[n + i, n + i]) / fscale
                elif over[i]:
                    v = (abs(F[i]) - mu_S * max(F[n + i], 0.0)) / fscale
                elif rev[i]:
                    v = -s[i] * V[i] * abs(S[i, i]) / fscale
                if v > vbest:
                    best, vbest = i, v
            for i in range(n):
                if i != best:
                    release[i] = False
                    land[i] = False
                    over[i] = False
                    rev[i] = False
        for i in range(n):
            if release[i]:
                c[i] = False
                s[i] = 0
            elif land[i]:
                # a node lands sliding the way it moves (landing it stuck would impose v = 0
                # at once, whose tangential impulse can pull it off again: a lift/land cycle)
                c[i] = True
                s[i] = 1 if V[i] > 0.0 else (-1 if V[i] < 0.0 else 0)
            if over[i]:
                s[i] = -1 if F[i] > 0 else 1
                if V[i] != 0.0:
                    _add_row(F, S, i, -V[i])
                    V[i] = 0.0
            if rev[i]:
                s[i] = 0
    return 2, V, F, s, it
