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
def _force_scale(F, zo, n, mu_S):
    """μ_S max_i |F[zo + i]| (at least μ_S·1e-300): the scale of the residual tolerance, from the
    normal block of F that starts at ``zo``."""
    fscale = 0.0
    for i in range(n):
        fscale = max(fscale, abs(F[zo + i]))
    return mu_S * max(fscale, 1e-300)


@njit(cache=True)
def _zero_velocity(F, S, V, j):
    """Set V[j] = 0 (a stuck component), keeping F = S (V − V_tr)."""
    if V[j] != 0.0:
        _add_row(F, S, j, -V[j])
        V[j] = 0.0


@njit(cache=True)
def _initial_sets(state0, n):
    """(s, c) from the previous states: s = state0 (0 stuck, ±1 slipping) where in contact, 0 where
    lifted; c False where lifted (state 2)."""
    s = np.zeros(n, np.int8)
    c = np.ones(n, np.bool_)
    for i in range(n):
        if state0[i] == 2:
            c[i] = False
        else:
            s[i] = state0[i]
    return s, c


@njit(cache=True)
def _column_of(U, nu, size):
    """The column of each unknown velocity in the Newton system (−1 for the known ones)."""
    col_of = -np.ones(size, np.int64)
    for a in range(nu):
        col_of[U[a]] = a
    return col_of


@njit(cache=True)
def _hold_normal(F, S, V, vz_target, zo, i):
    """Set the normal velocity of node i to its target (it is in contact), keeping F = S (V − V_tr)."""
    if V[zo + i] != vz_target[i]:
        _add_row(F, S, zo + i, vz_target[i] - V[zo + i])
        V[zo + i] = vz_target[i]


@njit(cache=True)
def _free_row(r, J, a, F, S, row, U, nu):
    """Equation a of the Newton system for a free velocity (a lifted node's): its force vanishes,
    r[a] = F[row], J[a, :] = S[row, U[:nu]]."""
    r[a] = F[row]
    for b in range(nu):
        J[a, b] = S[row, U[b]]


@njit(cache=True)
def _newton_step(J, r, nr, U, nu, V, F, S, rtol):
    """1 when the residual ``r[:nr]`` is within ``rtol`` (max norm); otherwise one Newton step on the
    unknown velocities ``V[U[:nu]]``, keeping F = S (V − V_tr), and 0.  −1 when the Newton system is
    singular in floating point or the step is not finite (V, F unchanged): the caller gives up this
    time step, which is then shortened.  This happens when a slipping node's tangential speed is tiny
    but not zero, where the μ/|v| stiffness across the slip direction swamps S."""
    rmax = 0.0
    for a in range(nr):
        rmax = max(rmax, abs(r[a]))
    if rmax <= rtol:
        return 1
    try:
        dy = np.linalg.solve(J, -r)
    except Exception:  # numpy.linalg.LinAlgError: singular to machine precision
        return -1
    for b in range(nu):
        if not np.isfinite(dy[b]):
            return -1
    for b in range(nu):
        V[U[b]] += dy[b]
        _add_row(F, S, U[b], dy[b])
    return 0


@njit(cache=True)
def _set_changes(F, V, vz_target, c, zo, n, unilateral, mu_S):
    """The force scale (:func:`_force_scale`) and the change flags of an outer iteration: (fscale, release,
    land, over, rev) with release the contact nodes whose normal force turned tensile and land the lifted
    nodes whose gap would close (both all False unless ``unilateral``); over (stuck nodes over their
    strength) and rev (slipping nodes that reversed) all False, for the caller to fill."""
    fscale = _force_scale(F, zo, n, mu_S)
    release = np.zeros(n, np.bool_)
    land = np.zeros(n, np.bool_)
    if unilateral:
        for i in range(n):
            release[i] = c[i] and F[zo + i] < 0.0
            land[i] = (not c[i]) and V[zo + i] < vz_target[i]
    return fscale, release, land, np.zeros(n, np.bool_), np.zeros(n, np.bool_)


@njit(cache=True)
def _most_violating(release, land, over, rev, viol, F, V, S, vz_target, zo, fscale):
    """The node whose flagged change answers the largest violation of its law (−1 for none): contact
    changes by :func:`_contact_violation`, stick/slip changes (``over``, ``rev``) by ``viol``."""
    best, vbest = -1, -1.0
    for i in range(release.size):
        v = -1.0
        if release[i] or land[i]:
            v = _contact_violation(i, release[i], F, V, S, vz_target, zo, fscale)
        elif over[i] or rev[i]:
            v = viol[i]
        if v > vbest:
            best, vbest = i, v
    return best


@njit(cache=True)
def _lift_or_land(i, release, land, c, s):
    """Apply a contact change to node i: lift it off (``release``) or bring it back in contact
    (``land``, its slip state left to the caller).  Returns True when it landed."""
    if release:
        c[i] = False
        s[i] = 0
        return False
    if land:
        c[i] = True
        return True
    return False


@njit(cache=True)
def _contact_violation(i, release, F, V, S, vz_target, zo, fscale):
    """How far node i, flagged to lift off (``release``) or to land, violates its contact law, in
    units of ``fscale``."""
    if release:
        return -F[zo + i] / fscale
    return (vz_target[i] - V[zo + i]) * abs(S[zo + i, zo + i]) / fscale


@njit(cache=True)
def _track_set(seen, nseen, two_cycle, s, c):
    """Record the active set (s, c) of one outer iteration by its hash.  Returns (repeated: the set was
    seen before, the new count of recorded sets, the number of iterations in a row whose set equals the
    one two iterations back)."""
    h = np.int64(1469598103934665603)
    for i in range(s.size):
        h = (h ^ np.int64(3 * (s[i] + 1) + (1 if c[i] else 0))) * np.int64(1099511628211)
    repeated = False
    for k in range(nseen):
        if seen[k] == h:
            repeated = True
    seen[nseen] = h
    nseen += 1
    two_cycle = two_cycle + 1 if (nseen >= 3 and seen[nseen - 1] == seen[nseen - 3]) else 0
    return repeated, nseen, two_cycle


@njit(cache=True)
def _keep_only(best, release, land, over, rev):
    """Clear every change flag but those of node ``best`` (a cycling set changes one node at a time)."""
    for i in range(release.size):
        if i != best:
            release[i] = False
            land[i] = False
            over[i] = False
            rev[i] = False


@njit(cache=True)
def _node_states(s, c):
    """The state per node: s (0 stuck, ±1 slipping) where in contact, 2 where lifted."""
    state = np.empty(s.size, np.int8)
    for i in range(s.size):
        state[i] = s[i] if c[i] else 2
    return state


@njit(cache=True)
def _solve(V_tr, vz_target, S, v0, state0, law, mu_S, mu_K, v_c, unilateral, tol, max_iter):
    """Compiled active-set Newton (see :func:`solve_contact_interface`).  Returns
    (code, V, F, state, iterations) with code 0 = converged, 1 = Newton failed, 2 = the set
    did not settle in max_iter, 3 = the set is locked in a two-cycle (LOCKED_TWO_CYCLE)."""
    n = vz_target.size
    s, c = _initial_sets(state0, n)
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
            if c[i] and s[i] == 0:
                _zero_velocity(F, S, V, i)
            if c[i]:
                _hold_normal(F, S, V, vz_target, n, i)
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
            col_of = _column_of(U, nu, 2 * n)
            converged = False
            for inner in range(40):
                it += 1
                fscale = _force_scale(F, n, n, mu_S)
                r = np.empty(nr)
                J = np.empty((nr, nu))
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
                        _free_row(r, J, a, F, S, i, U, nu)
                step = _newton_step(J, r, nr, U, nu, V, F, S, tol * fscale)
                if step < 0:
                    return 1, V, F, s, it
                if step == 1:
                    converged = True
                    break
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
        fscale, release, land, over, rev = _set_changes(F, V, vz_target, c, n, n, unilateral, mu_S)
        for i in range(n):
            over[i] = c[i] and s[i] == 0 and abs(F[i]) > mu_S * max(F[n + i], 0.0) + tol * fscale
            rev[i] = c[i] and s[i] != 0 and s[i] * V[i] <= 0.0
        if not (release.any() or land.any() or over.any() or rev.any()):
            F = S @ (V - V_tr)
            return 0, V, F, _node_states(s, c), it
        repeated, nseen, two_cycle = _track_set(seen, nseen, two_cycle, s, c)
        if two_cycle >= LOCKED_TWO_CYCLE:
            return 3, V, F, s, it
        if repeated:
            # the set is cycling: change only the node that violates its law the most
            viol = np.zeros(n)
            for i in range(n):
                if over[i]:
                    viol[i] = (abs(F[i]) - mu_S * max(F[n + i], 0.0)) / fscale
                elif rev[i]:
                    viol[i] = -s[i] * V[i] * abs(S[i, i]) / fscale
            best = _most_violating(release, land, over, rev, viol, F, V, S, vz_target, n, fscale)
            _keep_only(best, release, land, over, rev)
        for i in range(n):
            if _lift_or_land(i, release[i], land[i], c, s):
                # a node lands sliding the way it moves (landing it stuck would impose v = 0
                # at once, whose tangential impulse can pull it off again: a lift/land cycle)
                s[i] = 1 if V[i] > 0.0 else (-1 if V[i] < 0.0 else 0)
            if over[i]:
                s[i] = -1 if F[i] > 0 else 1
                _zero_velocity(F, S, V, i)
            if rev[i]:
                s[i] = 0
    return 2, V, F, s, it
