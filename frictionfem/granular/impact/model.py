"""Binary impacts and the two generic problems of soft-sphere simulations.

* :func:`binary_impact` — two grains (3 degrees of freedom each, 2D as in the paper) from touching
  to separation: e_n, t_n, ξ_max, ψ_i, ψ_f, e_t, e.
* :func:`normal_sweep`, :func:`oblique_sweep` — e_n(v) and (ψ_f(ψ_i), e(sin γ)).
* :func:`column_restitution` — a column of N grains hitting a wall (detachment effect).
* :func:`braking_efficiency` — Δv_z/v of a grazing impact (brake failure).

Measured quantities (Schäfer, Dippel & Wolf 1996): e_n = −v_n^f/v_n^i; t_n the contact duration;
ψ_i = v_s^i/|v_n^i|, ψ_f = v_s^f/|v_n^i| (= tan γ and e_t tan γ with zero initial spins),
e_t = v_s^f/v_s^i; e = (E^f/E^i)^(1/2) with E the kinetic energy in the centre-of-mass frame,
translational plus rotational.  Velocities at the end are taken at the instant ξ returns to 0,
with n at that instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import theory
from ..forces import NormalLaw, TangentialLaw, moment_of_inertia, no_friction, reduced_mass
from ..integrators import REC_FIELDS, SCHEMES, binary_impact_kernel, column_kernel, gear_coefficients

__all__ = ["Grains", "ImpactResult", "binary_impact", "contact_time_estimate", "normal_sweep", "oblique_sweep",
           "column_restitution", "braking_efficiency", "MIN_STEPS_PER_CONTACT"]

#: the largest step allowed is t_n/10
MIN_STEPS_PER_CONTACT = 10


@dataclass(frozen=True)
class Grains:
    """Two equal grains: radius [m], mass [kg], moment of inertia "sphere" (2mR²/5, the paper's)
    or "disk" (mR²/2)."""

    radius: float = 3e-3
    mass: float = 1.48e-4
    inertia: str = "sphere"

    def __post_init__(self):
        for k in ("radius", "mass"):
            x = getattr(self, k)
            if not (math.isfinite(x) and x > 0):
                raise ValueError(f"grain {k} must be > 0, got {x!r}")
        moment_of_inertia(self.mass, self.radius, self.inertia)   # validates the kind

    @property
    def m_eff(self) -> float:
        """Reduced mass of the two equal grains, m/2 [kg]."""
        return reduced_mass(self.mass)

    @property
    def moment(self) -> float:
        """Moment of inertia of one grain about its centre [kg m²] (sphere, shell, …: ``inertia``)."""
        return moment_of_inertia(self.mass, self.radius, self.inertia)


@dataclass
class ImpactResult:
    """What one binary impact measured (SI units); ``trajectory`` when recorded."""

    v: float
    sin_gamma: float
    ended: bool
    t_n: float
    e_n: float
    xi_max: float
    psi_i: float
    psi_f: float
    e_t: float
    e: float
    energy_i: float
    energy_f: float
    dt: float
    steps: int
    v_rel_i: np.ndarray
    v_rel_f: np.ndarray
    omega_f: np.ndarray
    trajectory: dict = field(default_factory=dict)


def contact_time_estimate(normal: NormalLaw, m_eff: float, v_n: float) -> float:
    """The time scale the step must resolve, at normal velocity v_n: π√(m_eff/k) for the linear
    spring (eq. 4 with γ_n = 0), π√(m_eff/k₂') for Walton–Braun (its stiffest, unloading spring,
    k₂' = k₂ + S v_n √(m_eff k₁)), eq. (7) for the Hertz family."""
    if normal.name == "linear":
        return math.pi * math.sqrt(m_eff / normal.k)
    if normal.name == "walton_braun":
        return math.pi * math.sqrt(m_eff / (normal.k2 + normal.S * v_n * math.sqrt(m_eff * normal.k)))
    return theory.hertz_contact_time(normal.k, m_eff, max(v_n, 1e-300))


def _time_step(normal, grains, v, cos_g, steps_per_tn, dt):
    """(dt, t_c): t_c = min(t_n estimate, free crossing time 2(R₁+R₂)cos γ/v)."""
    t_c = contact_time_estimate(normal, grains.m_eff, v * cos_g)
    if cos_g < 1.0:
        t_c = min(t_c, 4.0 * grains.radius * cos_g / v)
    if dt is None:
        if steps_per_tn < MIN_STEPS_PER_CONTACT:
            raise ValueError(f"steps_per_tn = {steps_per_tn!r} is below {MIN_STEPS_PER_CONTACT}: "
                             f"the time step must be at most t_n/{MIN_STEPS_PER_CONTACT}")
        return t_c / steps_per_tn, t_c
    dt = float(dt)
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be > 0, got {dt!r}")
    if dt > t_c / MIN_STEPS_PER_CONTACT * (1 + 1e-12):
        raise ValueError(f"dt = {dt:.3e} s is above t_n/{MIN_STEPS_PER_CONTACT} = "
                         f"{t_c / MIN_STEPS_PER_CONTACT:.3e} s for this impact (t_n ≈ {t_c:.3e} s)")
    return dt, t_c


def binary_impact(normal: NormalLaw, tangential: TangentialLaw | None = None, grains: Grains = Grains(),
                  v: float = 1.0, sin_gamma: float = 0.0, scheme: str = "gear5", steps_per_tn: int = 100,
                  dt: float | None = None, record: bool = False, max_contact_times: float = 50.0) -> ImpactResult:
    """One impact of two equal grains with relative speed ``v`` [m/s] at impact angle γ
    (sin γ = impact offset b/(R₁+R₂); 0 = head-on), zero initial spins, starting at contact.

    The step is ``dt`` or t_c/``steps_per_tn`` with t_c = :func:`contact_time_estimate` (capped by
    the free crossing time); a ``dt`` above t_c/10 or ``steps_per_tn`` < 10 is refused.
    ``scheme``: "gear5" (the paper's) or "verlet".
    """
    tangential = no_friction() if tangential is None else tangential
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    v = float(v)
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"impact velocity must be > 0, got {v!r}")
    if not (0.0 <= sin_gamma < 1.0):
        raise ValueError(f"sin_gamma must be in [0, 1), got {sin_gamma!r}")
    cos_g = math.sqrt(1.0 - sin_gamma ** 2)
    dt, t_c = _time_step(normal, grains, v, cos_g, steps_per_tn, dt)
    R = grains.radius
    m, I = grains.mass, grains.moment
    Rv = np.array([R, R])
    minv = np.array([[1 / m, 1 / m, 1 / I]] * 2)
    vrel = v * np.array([-cos_g, -sin_gamma])           # n = (1, 0), s = (0, -1): v_s = +v sin γ
    q0 = np.zeros((2, 3))
    q0[1, 0] = 2 * R
    qd0 = np.zeros((2, 3))
    qd0[0, :2] = -0.5 * vrel
    qd0[1, :2] = 0.5 * vrel
    max_steps = int(max_contact_times * t_c / dt) + 100
    rec = np.zeros((max_steps if record else 0, len(REC_FIELDS)))
    q_end = np.zeros((2, 3))
    qd_end = np.zeros((2, 3))
    c = gear_coefficients(normal.velocity_dependent or tangential.velocity_dependent)
    ended, t_end, xi_max, steps = binary_impact_kernel(
        SCHEMES.index(scheme), q0, qd0, Rv, minv, normal.code, normal.params, tangential.code,
        tangential.params, dt, max_steps, c, rec, q_end, qd_end)
    d = q_end[1, :2] - q_end[0, :2]
    n = d / np.hypot(*d)
    s = np.array([n[1], -n[0]])
    vrel_f = qd_end[1, :2] - qd_end[0, :2]
    vn_i, vs_i = -v * cos_g, v * sin_gamma
    vn_f = float(vrel_f @ n)
    vs_f = float(vrel_f @ s + R * (qd_end[0, 2] + qd_end[1, 2]))
    meff = grains.m_eff
    E_i = 0.5 * meff * v * v
    E_f = 0.5 * meff * float(vrel_f @ vrel_f) + 0.5 * I * float(qd_end[0, 2] ** 2 + qd_end[1, 2] ** 2)
    traj = {}
    if record:
        traj = {k: rec[:steps, i].copy() for i, k in enumerate(REC_FIELDS)}
    return ImpactResult(
        v=v, sin_gamma=float(sin_gamma), ended=bool(ended), t_n=float(t_end), e_n=-vn_f / vn_i,
        xi_max=float(xi_max), psi_i=vs_i / abs(vn_i), psi_f=vs_f / abs(vn_i),
        e_t=vs_f / vs_i if vs_i != 0 else float("nan"), e=math.sqrt(E_f / E_i), energy_i=E_i, energy_f=E_f,
        dt=dt, steps=int(steps), v_rel_i=vrel, v_rel_f=vrel_f, omega_f=qd_end[:, 2].copy(), trajectory=traj)


def normal_sweep(normal: NormalLaw, velocities, grains: Grains = Grains(), **kw) -> dict:
    """Head-on impacts over ``velocities``: arrays v, e_n, t_n, xi_max (NaN where no separation)."""
    v = np.asarray(velocities, float)
    out = {k: np.full(v.size, np.nan) for k in ("e_n", "t_n", "xi_max")}
    for i, vi in enumerate(v):
        r = binary_impact(normal, None, grains, vi, 0.0, **kw)
        if r.ended:
            out["e_n"][i], out["t_n"][i], out["xi_max"][i] = r.e_n, r.t_n, r.xi_max
    out["v"] = v
    return out


def oblique_sweep(normal: NormalLaw, tangential: TangentialLaw, sin_gammas, v: float = 1.0,
                  grains: Grains = Grains(), **kw) -> dict:
    """Oblique impacts at fixed |v_rel| over ``sin_gammas``: arrays sin_gamma, psi_i, psi_f, e_t, e."""
    sg = np.asarray(sin_gammas, float)
    out = {k: np.full(sg.size, np.nan) for k in ("psi_i", "psi_f", "e_t", "e", "e_n", "t_n")}
    for i, x in enumerate(sg):
        r = binary_impact(normal, tangential, grains, v, x, **kw)
        if r.ended:
            for k in out:
                out[k][i] = getattr(r, k)
    out["sin_gamma"] = sg
    return out


def column_restitution(normal: NormalLaw, grains: Grains, N: int, v0: float, t0_over_tn: float,
                       steps_per_tn: int = 100, max_contact_times: float | None = None) -> dict:
    """The detachment effect: N grains, gaps s₀ = v₀ t₀ (t₀ = s₀/v₀), moving at v₀ onto a wall.

    t_n is the grain–grain contact time of the (linear) law, eq. (4); the wall is a contact of the
    same law with an infinitely heavy partner (effective mass m).  Returns e_tot =
    (Σ v_f²/Σ v_i²)^(1/2), the measured time and steps, and ``ended``.
    """
    if N < 1:
        raise ValueError(f"N must be >= 1, got {N!r}")
    if steps_per_tn < MIN_STEPS_PER_CONTACT:
        raise ValueError(f"steps_per_tn must be >= {MIN_STEPS_PER_CONTACT}, got {steps_per_tn!r}")
    t_n = contact_time_estimate(normal, grains.m_eff, v0)
    if normal.name == "linear":
        t_n = theory.linear_contact_time(normal.k, normal.gamma, grains.m_eff)
    dt = t_n / steps_per_tn
    t0 = t0_over_tn * t_n
    if max_contact_times is None:
        max_contact_times = 2000.0 * N * N + 1000.0     # contact time only: free flights are jumped
    max_steps = int(max_contact_times * steps_per_tn)
    v_end = np.zeros(N)
    c = gear_coefficients(normal.velocity_dependent)
    ended, t, steps = column_kernel(int(N), grains.radius, grains.mass, normal.code, normal.params, v0 * t0,
                                    float(v0), dt, max_steps, c, v_end)
    return {"e_tot": float(math.sqrt(np.sum(v_end ** 2) / (N * v0 * v0))), "ended": bool(ended), "time": float(t),
            "steps": int(steps), "t_n": t_n, "v_end": v_end}


def braking_efficiency(normal: NormalLaw, tangential: TangentialLaw, grains: Grains, v: float,
                       gamma_deg: float, **kw) -> float:
    """Δv_z/v: the loss of the relative translational velocity along its initial direction z in an
    impact at angle γ (brake failure, §4 of the paper)."""
    r = binary_impact(normal, tangential, grains, v, math.sin(math.radians(gamma_deg)), **kw)
    if not r.ended:
        return float("nan")
    z = r.v_rel_i / np.hypot(*r.v_rel_i)
    return float((r.v_rel_i - r.v_rel_f) @ z) / v
