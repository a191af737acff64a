"""Local friction laws μ(|v|), their registry, and the node-wise stick/slip update: the one home
of every law.

Each law is written once, as a compiled (numba) function ``law(w, mu_S, mu_K, v_c) -> (μ, dμ/dw)``
of the slip speed ``w = |v| >= 0``, and entered once in :data:`REGISTRY`.  The compiled
integrators (the block's implicit base solve and explicit kernel, the 1D sheet) take the law by
its index in the registry (:func:`law_index`) and call :func:`evaluate` and
:func:`node_slip_speed`, whose dispatch over the laws is generated from the registry.  So a new
law needs no edit anywhere else: write the function, add a :class:`Law` entry, and the config
schemas, the key docs and every integrator accept it.

Conventions
-----------
``v`` is the slip velocity of a node (signed), ``N >= 0`` its normal force (or pressure),
``f`` the friction force *on the body* (opposes the slip).  A node sticks while
``|f| <= mu_S * N``; it slips with ``f = -mu(|v|) * N * sign(v)``.  Every law has μ(0) = μ_S
(the static threshold) and μ(w) -> μ_K as w grows.  A law function gives the *slipping*
value, the limit w -> 0⁺ at w = 0: μ_S for the smooth and linear laws, μ_K for the jump.  The
static threshold is μ_S for every law, applied by the stick tests.

Laws (the names of :data:`LAWS`)
--------------------------------
``"hyperbolic"`` (default)
    μ(v) = μ_K + (μ_S − μ_K) / (1 + |v|/v_c)
``"exponential"``
    μ(v) = μ_K + (μ_S − μ_K) · exp(−|v|/v_c)
``"amontons"``
    the plain Amontons jump: μ_S for the static threshold, μ_K for any |v| > 0.
``"linear"``
    linear weakening: μ falls linearly from μ_S at v = 0 to μ_K at |v| = v_c, then stays at μ_K.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit

#: Newton tolerance (relative to w + v_c) and iteration cap of the generic slip-speed update
NEWTON_TOL = 1e-14
NEWTON_MAX_ITER = 60


# ----------------------------------------------------------------------------- the laws
@njit(cache=True)
def hyperbolic(w, mu_S, mu_K, v_c):
    """μ = μ_K + (μ_S − μ_K)/(1 + w/v_c) and its derivative in w."""
    q = 1.0 + w / v_c
    return mu_K + (mu_S - mu_K) / q, -(mu_S - mu_K) / v_c / (q * q)


@njit(cache=True)
def exponential(w, mu_S, mu_K, v_c):
    """μ = μ_K + (μ_S − μ_K) exp(−w/v_c) and its derivative in w."""
    e = math.exp(-w / v_c)
    return mu_K + (mu_S - mu_K) * e, -(mu_S - mu_K) / v_c * e


@njit(cache=True)
def amontons(w, mu_S, mu_K, v_c):
    """The jump: μ_K at any slip speed (the limit w -> 0⁺ included; the threshold μ_S is the stick
    test's); derivative 0."""
    return mu_K, 0.0


@njit(cache=True)
def linear(w, mu_S, mu_K, v_c):
    """μ falls linearly from μ_S at w = 0 to μ_K at w = v_c, then stays at μ_K."""
    if w < v_c:
        return mu_S - (mu_S - mu_K) * (w / v_c), -(mu_S - mu_K) / v_c
    return mu_K, 0.0


# ----------------------------------------------------------------------------- slip-speed updates
# A slip-speed update solves the slipping branch of one node, ``w = a − c μ(w) N`` for ``w > 0``
# (``a`` = |frictionless trial speed|, ``c`` = compliance), given the law by its index in the
# registry; :func:`evaluate` (generated below) calls the law.
@njit(cache=True)
def newton_slip_speed(law_id, a, c, N, mu_S, mu_K, v_c):
    """The generic update: Newton from ``w = a − c μ_K N``.  The root is unique while
    ``c N |μ'| < 1``, true for the small steps where the update is used."""
    w = max(a - c * mu_K * N, 0.0)
    for _ in range(NEWTON_MAX_ITER):
        m, dm = evaluate(law_id, w, mu_S, mu_K, v_c)
        g = w - a + c * N * m
        dg = 1.0 + c * N * dm
        if dg < 1e-300:
            dg = 1e-300
        step = g / dg
        w = max(w - step, 0.0)
        if abs(step) <= NEWTON_TOL * (w + v_c):
            break
    return w


@njit(cache=True)
def hyperbolic_slip_speed(law_id, a, c, N, mu_S, mu_K, v_c):
    """Closed form of the update for the hyperbolic law: ``w (1 + w/v_c) = …`` is a quadratic,
    ``w²/v_c + w (1 − b/v_c) − (b − c N (μ_S − μ_K)) = 0`` with ``b = a − c N μ_K``."""
    b = a - c * N * mu_K
    B = 1.0 - b / v_c
    Cc = -(b - c * N * (mu_S - mu_K))
    disc = max(B * B - 4.0 * Cc / v_c, 0.0)
    return max((-B + math.sqrt(disc)) * v_c / 2.0, 0.0)


@njit(cache=True)
def amontons_slip_speed(law_id, a, c, N, mu_S, mu_K, v_c):
    """Closed form of the update for the jump: ``w = a − c μ_K N``."""
    return max(a - c * mu_K * N, 0.0)


# ----------------------------------------------------------------------------- the registry
@dataclass(frozen=True)
class Law:
    """One registered friction law.

    ``fn``: the compiled ``fn(w, mu_S, mu_K, v_c) -> (μ, dμ/dw)``; ``doc``: one line for the key
    docs; ``slip_speed``: the compiled slip-branch update ``(law_id, a, c, N, mu_S, mu_K, v_c) -> w``
    (the generic Newton unless the law has a closed form)."""

    fn: Callable
    doc: str
    slip_speed: Callable = newton_slip_speed


#: every law by name, the default first; a law's index here is its ``law_id`` in compiled code
REGISTRY: dict[str, Law] = {
    "hyperbolic": Law(hyperbolic, "mu_K + (mu_S - mu_K)/(1 + |v|/v_c)", hyperbolic_slip_speed),
    "exponential": Law(exponential, "mu_K + (mu_S - mu_K) exp(-|v|/v_c)"),
    "amontons": Law(amontons, "mu_S to stay stuck, mu_K at any slip speed", amontons_slip_speed),
    "linear": Law(linear, "mu_S - (mu_S - mu_K)|v|/v_c up to |v| = v_c, mu_K beyond"),
}
#: the law names a config accepts (``friction.law``)
LAWS = tuple(REGISTRY)


def get_law(name: str) -> Law:
    """The registered law ``name``; a clear error naming the choices otherwise."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"friction.law must be one of {LAWS}, got {name!r}") from None


def law_index(name: str) -> int:
    """``law_id`` of the registered law ``name``: what the compiled integrators take."""
    get_law(name)
    return LAWS.index(name)


def laws_doc() -> str:
    """``name: formula`` of every law, for the key docs."""
    return "; ".join(f"'{k}': {v.doc}" for k, v in REGISTRY.items())


# ----------------------------------------------------------------------------- compiled dispatch
# The integrators take the law as an integer (its index in REGISTRY), not as a function object:
# numba's disk cache keys a compiled function on its argument types, and a function-typed argument
# never matches across processes (every process would compile and append a new entry).  The two
# dispatchers below are generated from the registry, so a new law needs no edit here; kernels that
# call them inline friction.py's code and guard their cache with numba_cache.drop_stale_cache.
def _dispatcher(name: str, args: str, entries: list, pass_id: bool) -> Callable:
    call = ("law_id, " if pass_id else "") + args
    src = [f"def {name}(law_id, {args}):"]
    for i in range(len(entries)):
        src.append(f"    if law_id == {i}:\n        return _f{i}({call})")
    src.append(f"    return _f0({call})       # unreachable: ids come from law_index")
    ns = {f"_f{i}": f for i, f in enumerate(entries)}
    exec("\n".join(src), ns)
    fn = ns[name]
    fn.__module__ = __name__
    fn.__doc__ = f"Generated from REGISTRY: the law ``law_id``'s function ({args})."
    return njit(fn)


#: ``evaluate(law_id, w, mu_S, mu_K, v_c) -> (μ, dμ/dw)`` of the law ``law_id``
evaluate = _dispatcher("evaluate", "w, mu_S, mu_K, v_c", [law.fn for law in REGISTRY.values()], False)
#: ``slip_speed(law_id, a, c, N, mu_S, mu_K, v_c) -> w``: the law's slip-branch update
slip_speed = _dispatcher("slip_speed", "a, c, N, mu_S, mu_K, v_c", [law.slip_speed for law in REGISTRY.values()],
                         True)


@njit(cache=True)
def node_slip_speed(law_id, a, c, N, mu_S, mu_K, v_c):
    """|v| after the step of one node with frictionless trial speed ``a >= 0`` and compliance
    ``c > 0`` (``v = a + c f``): 0 where it sticks (``a <= c μ_S N``), else the law's slip-speed
    update.  This is the whole stick/slip update of a lumped-mass explicit step (``c = Δt/m``)
    and the first guess of the implicit ones."""
    if a <= c * mu_S * N:
        return 0.0
    return slip_speed(law_id, a, c, N, mu_S, mu_K, v_c)


# ----------------------------------------------------------------------------- numpy front ends
@njit(cache=True)
def _eval(law_id, s, mu_S, mu_K, v_c, which):
    out = np.empty(s.size)
    for i in range(s.size):
        m, dm = evaluate(law_id, s[i], mu_S, mu_K, v_c)
        out[i] = m if which == 0 else dm
    return out


@njit(cache=True)
def _slip_many(law_id, a, c, N, mu_S, mu_K, v_c):
    out = np.empty(a.size)
    for i in range(a.size):
        out[i] = node_slip_speed(law_id, a[i], c[i], N[i], mu_S, mu_K, v_c)
    return out


def _apply(speed, law: str, mu_S, mu_K, v_c, which):
    s = np.abs(np.asarray(speed, dtype=float))
    return _eval(law_index(law), s.ravel(), float(mu_S), float(mu_K), float(v_c), which).reshape(s.shape)[()]


def mu(speed, law: str, mu_S: float, mu_K: float, v_c: float):
    """Friction coefficient of a node slipping at speed ``|v|`` (array or scalar; at 0 the limit
    from above: μ_S for the smooth and linear laws, μ_K for the jump).

    Parameters
    ----------
    speed : float or array-like
        slip speed |v| >= 0 (units of √(E/ρ) in the block and sheet models).
    law : str
        a registered law (a name in :data:`LAWS`).
    mu_S, mu_K : float
        static and kinetic coefficients.
    v_c : float
        the law's characteristic speed (units of ``speed``).

    Returns
    -------
    float or numpy.ndarray
        μ, the shape of ``speed``.

    Raises
    ------
    ValueError
        for a law name that is not registered (the message lists the choices).
    """
    return _apply(speed, law, mu_S, mu_K, v_c, 0)


def dmu(speed, law: str, mu_S: float, mu_K: float, v_c: float):
    """Derivative dμ/d|v| (≤ 0: velocity weakening), in units of 1/``speed``, the shape of
    ``speed``; parameters and errors as for :func:`mu`."""
    return _apply(speed, law, mu_S, mu_K, v_c, 1)


def weakening_rate(law: str, mu_S: float, mu_K: float, v_c: float) -> float:
    """|dμ/dv| at v → 0⁺, the strongest weakening a slow slip feels ((μ_S−μ_K)/v_c for
    the smooth and linear laws, 0 for the jump)."""
    return float(-dmu(0.0, law, mu_S, mu_K, v_c))


def local_slip_speed(a, c, N, law: str, mu_S: float, mu_K: float, v_c: float):
    """Solve the scalar slip equation of one node, vectorised over nodes.

    A node whose velocity without friction would be ``a`` and whose velocity responds to
    its friction force with compliance ``c > 0`` (``v = a + c f``) slips, if it slips,
    with speed ``w = |v| > 0`` solving ``w = |a| − c μ(w) N``.  Returns ``w`` (0 where the
    node sticks, i.e. where ``|a| <= c μ_S N``): :func:`node_slip_speed` per node.
    """
    a = np.abs(np.asarray(a, dtype=float))
    c = np.broadcast_to(np.asarray(c, dtype=float), a.shape)
    N = np.broadcast_to(np.asarray(N, dtype=float), a.shape)
    w = _slip_many(law_index(law), np.ascontiguousarray(a.ravel()), np.ascontiguousarray(c.ravel()),
                   np.ascontiguousarray(N.ravel()), float(mu_S), float(mu_K), float(v_c))
    return w.reshape(a.shape)[()]
