"""Closed forms for binary impacts (what the simulations are checked against).

Equation numbers refer to Schäfer, Dippel & Wolf, J. Phys. I France 6, 5–20 (1996); the forms
marked *derived* are worked out here (docs/granular_forces.md gives the derivations).
All for the relative motion of two grains with reduced mass ``m_eff``; ``q = I/(mR²)`` is the
inertia factor of two equal grains (2/5 sphere, 1/2 disk).
"""

from __future__ import annotations

import math

__all__ = ["HERTZ_TN_COEFF", "linear_restitution", "linear_contact_time", "linear_max_overlap",
           "linear_max_overlap_bound", "linear_abs_normal_impulse", "hertz_contact_time", "hertz_max_overlap",
           "kuwabara_kono_first_order", "hertz_damped_first_order", "walton_braun_restitution",
           "tangential_half_period", "coulomb_threshold", "viscous_tangential_restitution",
           "brake_failure_velocity", "hard_sphere_braking_efficiency", "inertia_factor"]

#: exact coefficient of eq. (7): t_n = c (m_eff/k̃)^(2/5) v^(-1/5), c = 2 (5/4)^(2/5) √π Γ(7/5)/Γ(9/10)
HERTZ_TN_COEFF = 2.0 * 1.25 ** 0.4 * math.sqrt(math.pi) * math.gamma(1.4) / math.gamma(0.9)


def inertia_factor(inertia: str) -> float:
    """q = I/(mR²): 2/5 for a sphere (eq. 19), 1/2 for a disk."""
    return {"sphere": 0.4, "disk": 0.5}[inertia]


def _beta_omega(k, gamma, m_eff):
    beta = gamma / (2.0 * m_eff)
    w2 = k / m_eff - beta ** 2
    if w2 <= 0:
        raise ValueError("overdamped linear contact (gamma_n^2 >= 4 k_n m_eff): no rebound")
    return beta, math.sqrt(w2)


def linear_restitution(k, gamma, m_eff):
    """Eq. (3): e_n = exp(−γ_n t_n/(2 m_eff))."""
    return math.exp(-gamma * linear_contact_time(k, gamma, m_eff) / (2.0 * m_eff))


def linear_contact_time(k, gamma, m_eff):
    """Eq. (4): t_n = π (k_n/m_eff − γ_n²/(4 m_eff²))^(−1/2)."""
    return math.pi / _beta_omega(k, gamma, m_eff)[1]


def linear_max_overlap(k, gamma, m_eff, v):
    """*Derived*: the maximum of ξ(t) = (v/ω) e^(−βt) sin ωt, at tan ωt* = ω/β (β = γ_n/2m_eff)."""
    beta, w = _beta_omega(k, gamma, m_eff)
    ts = math.atan2(w, beta) / w
    return v / w * math.exp(-beta * ts) * math.sin(w * ts)


def linear_max_overlap_bound(k, gamma, m_eff, v):
    """Eq. (5): ξ_max ≤ v t_n/π (equality for e_n = 1)."""
    return v * linear_contact_time(k, gamma, m_eff) / math.pi


def linear_abs_normal_impulse(k, gamma, m_eff, v):
    """*Derived*: ∫|F_n| dt over a linear spring-dashpot impact (F_n turns attractive at the end).

    F_n = −m_eff ξ̈ vanishes at ω t_c = π − arctan(2βω/(ω² − β²)); then
    ∫|F_n| dt = m_eff v (1 − e_n) + 2 m_eff |ξ̇(t_c)|.
    """
    beta, w = _beta_omega(k, gamma, m_eff)
    tc = (math.pi - math.atan2(2 * beta * w, w * w - beta * beta)) / w
    xid_c = v * math.exp(-beta * tc) * (math.cos(w * tc) - beta / w * math.sin(w * tc))
    e = linear_restitution(k, gamma, m_eff)
    return m_eff * v * (1.0 - e) + 2.0 * m_eff * abs(xid_c)


def hertz_contact_time(k, m_eff, v):
    """Eq. (7) with its exact coefficient :data:`HERTZ_TN_COEFF` (= 3.2181; the paper prints 3.21)."""
    return HERTZ_TN_COEFF * (m_eff / k) ** 0.4 * v ** -0.2


def hertz_max_overlap(k, m_eff, v):
    """*Derived* (energy): ξ_max = (5 m_eff v²/(4 k̃))^(2/5)."""
    return (1.25 * m_eff * v * v / k) ** 0.4


def kuwabara_kono_first_order(k, gamma, m_eff, v):
    """*Derived*: 1 − e_n to first order in γ̃ for eq. (9):
    1 − e_n = (4/5) B(3/5, 3/2) γ̃ (5/(4k̃))^(3/5) m_eff^(−2/5) v^(1/5)."""
    B = math.gamma(0.6) * math.gamma(1.5) / math.gamma(2.1)
    return 0.8 * B * gamma * (1.25 / k) ** 0.6 * m_eff ** -0.4 * v ** 0.2


def hertz_damped_first_order(k, gamma, m_eff, v):
    """*Derived*: 1 − e_n to first order in γ_n for eq. (8):
    1 − e_n = (4/5) B(2/5, 3/2) γ_n (5/(4k̃))^(2/5) m_eff^(−3/5) v^(−1/5)."""
    B = math.gamma(0.4) * math.gamma(1.5) / math.gamma(1.9)
    return 0.8 * B * gamma * (1.25 / k) ** 0.4 * m_eff ** -0.6 * v ** -0.2


def walton_braun_restitution(k1, k2, S, m_eff, v):
    """Eq. (10) ff.: e_n = √(k₁/k₂'), k₂' = k₂ + S F_max, F_max = k₁ v √(m_eff/k₁)
    (k₂ = k₁: e_n = (1 + S v √(m_eff/k₁))^(−1/2))."""
    return math.sqrt(k1 / (k2 + S * v * math.sqrt(m_eff * k1)))


def tangential_half_period(k_s, m_eff, inertia="sphere"):
    """Eq. (18): t_s = π (k_s (1 + mR²/I)/m_eff)^(−1/2), two equal grains."""
    return math.pi / math.sqrt(k_s * (1.0 + 1.0 / inertia_factor(inertia)) / m_eff)


def coulomb_threshold(mu, normal_impulse_ratio, inertia="sphere"):
    """*Derived* (impulse balance) rolling threshold of Coulomb friction (13), two equal grains:
    v_s changes at the rate F_s (1 + mR²/I)/m_eff, so sliding stops within the contact iff
    ψ_i ≤ ψ* = μ (1 + mR²/I) ∫|F_n| dt/(m_eff |v_n^i|).  ``normal_impulse_ratio`` is
    ∫|F_n| dt/(m_eff |v_n^i|) (= 1 + e_n when F_n ≥ 0 throughout).  Above ψ*: ψ_f = ψ_i − ψ*
    (slope 1); below: ψ_f = 0 (rolling)."""
    return mu * (1.0 + 1.0 / inertia_factor(inertia)) * normal_impulse_ratio


def viscous_tangential_restitution(gamma_s, t_n, m_eff, inertia="sphere"):
    """*Derived*: viscous friction (14) on a contact of duration t_n:
    e_t = exp(−γ_s (1 + mR²/I) t_n/m_eff), independent of ψ_i."""
    return math.exp(-gamma_s * (1.0 + 1.0 / inertia_factor(inertia)) * t_n / m_eff)


def brake_failure_velocity(radius, gamma_deg, k_n, m_eff):
    """Eq. (25): v_b = (2R cos γ/π) √(k_n/m_eff) (t_n ≈ π√(m_eff/k_n) equated to 2R cos γ/v)."""
    return 2.0 * radius * math.cos(math.radians(gamma_deg)) / math.pi * math.sqrt(k_n / m_eff)


def hard_sphere_braking_efficiency(e_n, mu, gamma_deg):
    """*Derived*: Δv_z/v for an instantaneous sliding impact (ψ_i > ψ*) with Coulomb friction:
    (1 + e_n) cos γ (cos γ + μ sin γ), z along the initial relative velocity."""
    g = math.radians(gamma_deg)
    return (1.0 + e_n) * math.cos(g) * (math.cos(g) + mu * math.sin(g))
