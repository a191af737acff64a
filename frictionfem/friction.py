"""Local friction laws: μ(|v|) and the node-wise stick/slip update.

Every function here is pure and vectorised over nodes; nothing knows about meshes or time
stepping, so the 2D block, the 1D sheet and later models share one implementation.

Conventions
-----------
``v`` is the slip velocity of a node (signed), ``N >= 0`` its normal force (or pressure),
``f`` the friction force *on the body* (opposes the slip).  A node sticks while
``|f| <= mu_S * N``; it slips with ``f = -mu(|v|) * N * sign(v)``.

Laws (``law`` names accepted by :func:`mu`)
-------------------------------------------
``"hyperbolic"`` (default)
    μ(v) = μ_K + (μ_S − μ_K) / (1 + |v|/v_c)
``"exponential"``
    μ(v) = μ_K + (μ_S − μ_K) · exp(−|v|/v_c)
``"amontons"``
    the plain Amontons jump: μ_S for the static threshold, μ_K for any |v| > 0.

All three have μ(0⁺) = μ_S except the jump, whose kinetic value is reached at once.
"""

from __future__ import annotations

import numpy as np

LAWS = ("hyperbolic", "exponential", "amontons")


def _check_law(law: str) -> None:
    if law not in LAWS:
        raise ValueError(f"friction.law must be one of {LAWS}, got {law!r}")


def mu(speed, law: str, mu_S: float, mu_K: float, v_c: float):
    """Friction coefficient at slip speed ``|v|`` (array or scalar, |v| > 0 means slipping).

    For ``"amontons"`` the value at exactly zero speed is μ_S (the static threshold)
    and μ_K for any positive speed.
    """
    _check_law(law)
    s = np.abs(np.asarray(speed, dtype=float))
    d = mu_S - mu_K
    if law == "hyperbolic":
        return mu_K + d / (1.0 + s / v_c)
    if law == "exponential":
        return mu_K + d * np.exp(-s / v_c)
    return np.where(s > 0.0, mu_K, mu_S)


def dmu(speed, law: str, mu_S: float, mu_K: float, v_c: float):
    """Derivative dμ/d|v| (≤ 0: velocity weakening)."""
    _check_law(law)
    s = np.abs(np.asarray(speed, dtype=float))
    d = mu_S - mu_K
    if law == "hyperbolic":
        return -d / v_c / (1.0 + s / v_c) ** 2
    if law == "exponential":
        return -d / v_c * np.exp(-s / v_c)
    return np.zeros_like(s)


def weakening_rate(law: str, mu_S: float, mu_K: float, v_c: float) -> float:
    """|dμ/dv| at v → 0⁺, the strongest weakening a slow slip feels ((μ_S−μ_K)/v_c for
    the smooth laws, 0 for the jump)."""
    return float(-dmu(0.0, law, mu_S, mu_K, v_c))


def local_slip_speed(a, c, N, law: str, mu_S: float, mu_K: float, v_c: float,
                     tol: float = 1e-14, max_iter: int = 60):
    """Solve the scalar slip equation of one node, vectorised over nodes.

    A node whose velocity without friction would be ``a`` and whose velocity responds to
    its friction force with compliance ``c > 0`` (``v = a + c f``) slips, if it slips,
    with speed ``w = |v| > 0`` solving ``w = |a| − c μ(w) N``.  Returns ``w`` (0 where the
    node sticks, i.e. where ``|a| <= c μ_S N``).

    This is the whole stick/slip update for a lumped-mass explicit step (``c = Δt/m``)
    and the diagonal of the implicit one.  For the hyperbolic law the equation is a
    quadratic and solved in closed form; otherwise Newton from ``w = |a| − c μ_K N``
    (the root is unique while ``c N |μ'| < 1``, true for the small steps where it is used).
    """
    a = np.abs(np.asarray(a, dtype=float))
    c = np.broadcast_to(np.asarray(c, dtype=float), a.shape)
    N = np.broadcast_to(np.asarray(N, dtype=float), a.shape)
    stick = a <= c * mu_S * N
    w = np.zeros_like(a)
    if law == "amontons":
        w = np.maximum(a - c * mu_K * N, 0.0)
    elif law == "hyperbolic":
        # w (1 + w/v_c) = (a - c N mu_K)(1 + w/v_c) - c N (mu_S - mu_K)
        # => w^2/v_c + w (1 - b/v_c) - (b - c N dmu) = 0 with b = a - c N mu_K
        b = a - c * N * mu_K
        dm = mu_S - mu_K
        B = 1.0 - b / v_c
        Cc = -(b - c * N * dm)
        disc = np.maximum(B * B - 4.0 * Cc / v_c, 0.0)
        w = (-B + np.sqrt(disc)) * v_c / 2.0
    else:
        w = np.maximum(a - c * mu_K * N, 0.0)
        for _ in range(max_iter):
            g = w - a + c * N * mu(w, law, mu_S, mu_K, v_c)
            dg = 1.0 + c * N * dmu(w, law, mu_S, mu_K, v_c)
            step = g / np.where(dg > 1e-300, dg, 1e-300)
            w = np.maximum(w - step, 0.0)
            if np.all(np.abs(step) <= tol * (np.abs(w) + v_c)):
                break
    return np.where(stick, 0.0, np.maximum(w, 0.0))
