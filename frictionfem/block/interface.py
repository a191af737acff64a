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
    state: np.ndarray    # -1/+1 slipping, 0 stuck (meaningless where lifted)
    contact: np.ndarray  # True where the node touches the substrate
    iterations: int


def solve_contact_interface(vx_tr, vz_tr, vz_target, G2, f0, N0, state0, contact0, law, mu_S, mu_K, v_c,
                            unilateral=True, tol=1e-10, max_iter=100) -> ContactSolution:
    """Stick/slip *and* contact/lift-off of the base nodes in one step.

    Unknowns are the tangential and normal nodal forces ``F = [f; N]`` on the block; the
    base velocities respond as ``[v; v_z] = [v_tr; v_z,tr] + G2 F``.  A node in contact has
    ``v_z = vz_target`` (the velocity that closes its gap at the end of the step) and
    ``N >= 0``; a lifted node has ``N = 0, f = 0`` and a non-negative gap.  With
    ``unilateral=False`` no node may lift (the caller reports a tensile N).  The tangential
    law is that of :func:`solve_interface` with the normal force N of the same solve.
    """
    n = vx_tr.size
    F = np.concatenate([np.asarray(f0, float), np.asarray(N0, float)])
    s = np.array(state0, dtype=np.int8, copy=True)
    c = np.array(contact0, dtype=bool, copy=True)
    gd = np.diag(G2).copy()
    eye = np.eye(2 * n)
    v_all_tr = np.concatenate([vx_tr, vz_tr])
    ix = np.arange(n)
    iz = n + ix
    it = 0
    for outer in range(max_iter):
        for inner in range(30):
            it += 1
            V = v_all_tr + G2 @ F
            f, N = F[:n], F[n:]
            v, vz = V[:n], V[n:]
            fscale = mu_S * max(np.max(np.abs(N)), 1e-300)
            r = np.empty(2 * n)
            J = np.zeros((2 * n, 2 * n))
            # normal rows
            r[iz[c]] = (vz[c] - vz_target[c]) / gd[iz[c]]
            J[iz[c]] = G2[iz[c]] / gd[iz[c], None]
            r[iz[~c]] = N[~c]
            J[iz[~c]] = eye[iz[~c]]
            # tangential rows
            lift = ~c
            stk = c & (s == 0)
            slp = c & (s != 0)
            r[ix[lift]] = f[lift]
            J[ix[lift]] = eye[ix[lift]]
            r[ix[stk]] = v[stk] / gd[ix[stk]]
            J[ix[stk]] = G2[ix[stk]] / gd[ix[stk], None]
            if slp.any():
                w = np.maximum(s[slp] * v[slp], 0.0)
                if law == "amontons":
                    mus, dm = np.full(w.size, mu_K), np.zeros(w.size)
                else:
                    mus, dm = mu(w, law, mu_S, mu_K, v_c), dmu(w, law, mu_S, mu_K, v_c)
                r[ix[slp]] = f[slp] + s[slp] * mus * N[slp]
                J[ix[slp]] = eye[ix[slp]] + (dm * N[slp])[:, None] * G2[ix[slp]]
                J[ix[slp], iz[slp]] += s[slp] * mus
            if np.max(np.abs(r), initial=0.0) <= tol * fscale:
                break
            F = F + np.linalg.solve(J, -r)
            Vn = v_all_tr + G2 @ F
            if np.any(s[slp] * Vn[:n][slp] < 0.0):
                break
        else:
            raise InterfaceNotConverged("Newton did not converge for a fixed contact/stick/slip set")
        V = v_all_tr + G2 @ F
        f, N = F[:n], F[n:]
        v, vz = V[:n], V[n:]
        fscale = mu_S * max(np.max(np.abs(N)), 1e-300)
        changed = False
        if unilateral:
            release = c & (N < 0.0)
            close = (~c) & (vz < vz_target)          # the gap would close past zero
            if release.any() or close.any():
                changed = True
                c[release] = False
                c[close] = True
                s[close] = 0
                F[ix[release]] = 0.0
                F[iz[release]] = 0.0
        over = c & (s == 0) & (np.abs(f) > mu_S * np.maximum(N, 0.0) + tol * fscale)
        rev = c & (s != 0) & (s * v <= 0.0)
        if over.any() or rev.any():
            changed = True
            s[over] = -np.sign(f[over]).astype(np.int8)
            s[rev] = 0
        if not changed:
            s = np.where(c, s, 0).astype(np.int8)
            return ContactSolution(f=F[:n].copy(), N=F[n:].copy(), v=np.where(c & (s == 0), 0.0, v), vz=vz,
                                   state=np.where(c, s, 2).astype(np.int8), contact=c, iterations=it)
    raise InterfaceNotConverged(f"contact/stick/slip set did not settle in {max_iter} iterations")
