"""The base stick/slip problem of one time step, condensed onto the friction nodes.

After the bulk has been solved with zero friction ("trial"), the slip velocities and the
normal forces of the ``n`` friction nodes depend linearly on their friction forces ``f``::

    v = v_tr + G f          (G: n×n velocity compliance of the step, from the factorised bulk)
    N = N_tr + Q f          (Q: how tangential base forces change the normal reactions)

Each node must then satisfy the local Amontons law exactly::

    stick:  v_i = 0                              and |f_i| <= μ_S N_i
    slip:   f_i = -μ(|v_i|) N_i sign(v_i)        (v_i ≠ 0)

This module solves that nonsmooth system by an active-set Newton method: for a guessed
stick/slip set the equations are smooth and Newton converges in a few iterations; then
stuck nodes whose force exceeds μ_S N start slipping (opposite to their force) and slipping
nodes whose velocity reversed stick; repeat until the set is stable and the residual is
below ``tol`` (relative to μ_S·max N).  It knows nothing of how the step is integrated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..friction import dmu, mu


class InterfaceNotConverged(RuntimeError):
    """The stick/slip solve did not converge (the caller shortens the time step)."""


class TensileContact(RuntimeError):
    """The base normal force turned tensile somewhere (u_z = 0 would need adhesion)."""


@dataclass
class InterfaceSolution:
    f: np.ndarray       # friction force on the block per node
    v: np.ndarray       # slip velocity per node
    N: np.ndarray       # normal force per node (compression > 0)
    state: np.ndarray   # -1/+1 slipping in -x/+x, 0 stuck
    iterations: int


def solve_interface(v_tr, N_tr, G, Q, f0, state0, law, mu_S, mu_K, v_c,
                    tol=1e-10, max_iter=100) -> InterfaceSolution:
    """Solve the condensed stick/slip problem (see the module docstring).

    Parameters
    ----------
    v_tr, N_tr : (n,) trial slip velocities and normal forces (zero friction)
    G, Q : (n, n) compliance of v and of N to the friction forces (Q may be None)
    f0, state0 : warm start (previous step's forces and states)
    law, mu_S, mu_K, v_c : the friction law, see :mod:`frictionfem.friction`
    tol : relative tolerance on the residual (forces in units of μ_S·max N)
    """
    n = v_tr.size
    f = np.array(f0, dtype=float, copy=True)
    s = np.array(state0, dtype=np.int8, copy=True)
    Qm = np.zeros((n, n)) if Q is None else Q
    gdiag = np.diag(G).copy()
    eye = np.eye(n)
    it = 0
    for outer in range(max_iter):
        # Newton for the current active set
        for inner in range(30):
            it += 1
            v = v_tr + G @ f
            N = N_tr + Qm @ f
            fscale = mu_S * max(np.max(np.abs(N)), 1e-300)
            stuck = s == 0
            slip = ~stuck
            w = np.maximum(s * v, 0.0)
            r = np.empty(n)
            r[stuck] = v[stuck] / gdiag[stuck]
            mus = mu(w[slip], law, mu_S, mu_K, v_c) if law != "amontons" else np.full(slip.sum(), mu_K)
            r[slip] = f[slip] + s[slip] * mus * N[slip]
            if np.max(np.abs(r), initial=0.0) <= tol * fscale:
                break
            J = np.empty((n, n))
            J[stuck] = G[stuck] / gdiag[stuck, None]
            if slip.any():
                dm = dmu(w[slip], law, mu_S, mu_K, v_c) if law != "amontons" else np.zeros(slip.sum())
                J[slip] = eye[slip] + (dm * N[slip])[:, None] * G[slip] + (s[slip] * mus)[:, None] * Qm[slip]
            f = f + np.linalg.solve(J, -r)
            # a slipping node driven through zero velocity belongs to the stuck set: let the
            # outer loop switch it instead of creeping towards the kink of |v|
            if np.any(s * (v_tr + G @ f) < 0.0):
                break
        else:
            raise InterfaceNotConverged("Newton did not converge for a fixed stick/slip set")
        v = v_tr + G @ f
        N = N_tr + Qm @ f
        fscale = mu_S * max(np.max(np.abs(N)), 1e-300)
        # stuck nodes beyond the static threshold start to slip against their force;
        # slipping nodes whose velocity reversed (or vanished) stick
        over = (s == 0) & (np.abs(f) > mu_S * np.maximum(N, 0.0) + tol * fscale)
        rev = (s != 0) & (s * v <= 0.0)
        changed = bool(over.any() or rev.any())
        s[over] = -np.sign(f[over]).astype(np.int8)
        s[rev] = 0
        if not changed:
            return InterfaceSolution(f=f, v=np.where(s == 0, 0.0, v), N=N, state=s, iterations=it)
    raise InterfaceNotConverged(f"stick/slip active set did not settle in {max_iter} iterations")


@dataclass
class ContactSolution:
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
    (unilateral), lifted nodes whose gap would close land.  ``v0`` is the warm start
    (previous slip velocities), ``state0`` the previous states (2 = lifted).
    """
    n = vz_target.size
    s = np.where(state0 == 2, 0, state0).astype(np.int8)
    c = np.asarray(state0) != 2
    V = np.concatenate([np.where((s != 0) | ~c, v0, 0.0), vz_target])
    ix = np.arange(n)
    it = 0
    for outer in range(max_iter):
        slp = c & (s != 0)
        lift = ~c
        kx = np.flatnonzero(slp | lift)
        kz = np.flatnonzero(lift)
        U = np.concatenate([kx, n + kz])
        V[ix[c & (s == 0)]] = 0.0
        V[n + ix[c]] = vz_target[c]
        if U.size:
            rows_slip = np.flatnonzero(slp)
            rows = np.concatenate([rows_slip, np.flatnonzero(lift), n + kz])
            SU = S[:, U]
            # column of each slipping node's own x-velocity among the unknowns
            col_of = -np.ones(2 * n, dtype=int)
            col_of[U] = np.arange(U.size)
            cs = col_of[rows_slip]
            ss = s[rows_slip].astype(float)
            for inner in range(40):
                it += 1
                Fv = S @ (V - V_tr)
                Fz = Fv[n + rows_slip]
                w = np.maximum(ss * V[rows_slip], 0.0)
                if law == "amontons":
                    mus, dm = np.full(w.size, mu_K), np.zeros(w.size)
                else:
                    mus, dm = mu(w, law, mu_S, mu_K, v_c), dmu(w, law, mu_S, mu_K, v_c)
                r = np.concatenate([Fv[rows_slip] + ss * mus * Fz, Fv[rows[rows_slip.size:]]])
                fscale = mu_S * max(np.max(np.abs(Fv[n:])), 1e-300)
                if np.max(np.abs(r)) <= tol * fscale:
                    break
                J = SU[rows].copy()
                if rows_slip.size:
                    J[:rows_slip.size] += (ss * mus)[:, None] * SU[n + rows_slip]
                    J[np.arange(rows_slip.size), cs] += dm * Fz
                V[U] += np.linalg.solve(J, -r)
                if np.any(ss * V[rows_slip] < 0.0):
                    break
            else:
                raise InterfaceNotConverged("Newton did not converge for a fixed contact/stick/slip set")
        Fv = S @ (V - V_tr)
        f, N = Fv[:n], Fv[n:]
        fscale = mu_S * max(np.max(np.abs(N)), 1e-300)
        changed = False
        if unilateral:
            release = c & (N < 0.0)
            land = (~c) & (V[n:] < vz_target)
            if release.any() or land.any():
                changed = True
                c = (c & ~release) | land
                s[land | release] = 0
        over = c & (s == 0) & (np.abs(f) > mu_S * np.maximum(N, 0.0) + tol * fscale)
        rev = c & (s != 0) & (s * V[:n] <= 0.0)
        if over.any() or rev.any():
            changed = True
            s[over] = -np.sign(f[over]).astype(np.int8)
            V[ix[over]] = 0.0
            s[rev] = 0
        if not changed:
            state = np.where(c, s, 2).astype(np.int8)
            return ContactSolution(f=f.copy(), N=N.copy(), v=V[:n].copy(), vz=V[n:].copy(), state=state,
                                   contact=c.copy(), iterations=it)
    raise InterfaceNotConverged(f"contact/stick/slip set did not settle in {max_iter} iterations")
