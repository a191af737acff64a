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

from ..friction import dmu, mu


class InterfaceNotConverged(RuntimeError):
    """The stick/slip solve did not converge (the caller shortens the time step)."""


class TensileContact(RuntimeError):
    """The base normal force turned tensile somewhere (u_z = 0 would need adhesion)."""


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
    seen: set = set()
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
        release = c & (N < 0.0) if unilateral else np.zeros(n, bool)
        land = (~c) & (V[n:] < vz_target) if unilateral else np.zeros(n, bool)
        over = c & (s == 0) & (np.abs(f) > mu_S * np.maximum(N, 0.0) + tol * fscale)
        rev = c & (s != 0) & (s * V[:n] <= 0.0)
        changed = bool(release.any() or land.any() or over.any() or rev.any())
        if changed:
            key = (c.tobytes(), s.tobytes())
            if key in seen:
                # the set is cycling: change only the node that violates its law the most
                d = np.abs(np.diag(S))
                viol = np.zeros(n)
                viol[release] = -N[release] / fscale
                viol[land] = (vz_target[land] - V[n:][land]) * d[n:][land] / fscale
                viol[over] = (np.abs(f[over]) - mu_S * np.maximum(N[over], 0.0)) / fscale
                viol[rev] = -s[rev] * V[:n][rev] * d[:n][rev] / fscale
                keep = np.zeros(n, bool)
                keep[int(np.argmax(viol))] = True
                release, land, over, rev = release & keep, land & keep, over & keep, rev & keep
            seen.add(key)
            c = (c & ~release) | land
            s[land | release] = 0
            s[over] = -np.sign(f[over]).astype(np.int8)
            V[ix[over]] = 0.0
            s[rev] = 0
        if not changed:
            state = np.where(c, s, 2).astype(np.int8)
            return ContactSolution(f=f.copy(), N=N.copy(), v=V[:n].copy(), vz=V[n:].copy(), state=state,
                                   contact=c.copy(), iterations=it)
    raise InterfaceNotConverged(f"contact/stick/slip set did not settle in {max_iter} iterations")
