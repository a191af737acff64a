"""Soft-sphere contact force laws of Schäfer, Dippel & Wolf, J. Phys. I France 6, 5–20 (1996).

Equation numbers ``(n)`` refer to that paper.  Conventions (one for every law):

* ``xi``     overlap ξ = max(0, R₁ + R₂ − |r₂ − r₁|)                     [m]
* ``xidot``  overlap rate ξ̇ = −(v₂ − v₁)·n  (> 0 while the grains approach) [m/s]
* ``vs``     relative tangential velocity v_s = (v₂ − v₁)·s + ω₁R₁ + ω₂R₂,
             n = (r₂ − r₁)/|r₂ − r₁|, s = (n_y, −n_x)                      [m/s]
* ``zeta``   tangential displacement ζ = ∫ v_s dt since the contact began, eq. (17) [m]
* ``fn``     normal force, **positive = repulsive**; grain 2 feels +F_n n, grain 1 −F_n n [N]
* ``fs``     tangential force on grain 2 along +s (grain 1 feels −F_s s; both grains the
             torque +R_i F_s), so friction has the sign opposite to v_s             [N]

The paper writes F_n = −k_n ξ − γ_n ξ̇ with the opposite sign (the force in the equation
of motion of ξ); the magnitudes are the same.  The laws act on the *relative* motion: the
reduced mass m_eff = m₁m₂/(m₁+m₂) enters through the dynamics, never as a prefactor of a
force (the paper's choice, §2 end).

Three layers, from the inside out:

1. **scalar kernels** — one small ``@njit`` function per law (``linear_spring_dashpot``,
   ``hertz``, …, ``brilliantov``).  Pure functions of scalars, numba-callable, cached.
2. **dispatchers** — :func:`normal_force_kernel` and :func:`tangential_force_kernel` take an
   integer law code, a packed parameter vector and a per-contact *history* vector ``h`` of
   length :data:`N_HISTORY` and write the updated history to ``h_out`` (the integrators and the
   sheared DEM of :mod:`frictionfem.granular.shear` keep one such row per contact):

   ====  =====================================================================
   h[0]  ξ_max, the largest overlap of this contact (Walton–Braun normal law)
   h[1]  ζ, tangential displacement since the contact began (eq. 17)
   h[2]  T, Walton–Braun tangential force along the initial slip direction (eq. 20)
   h[3]  T*, the value of T at the last reversal of v_s (eq. 21)
   h[4]  d₀, sign of the initial v_s (0 until the contact first slides)
   h[5]  sign of the last tangential increment dζ (reversal detection)
   h[6]  1 while a Coulomb (13) contact rolls (v_s reached 0), else 0
   ====  =====================================================================

   Coulomb's law (13) is discontinuous at v_s = 0.  Once v_s has reached 0 the exact solution
   rolls: F_s is then whatever keeps v_s = 0 (``f_stick``, supplied by the integrator: in a
   binary impact only the rotation of n changes v_s), as long as |f_stick| ≤ μ|F_n|.  The
   integrator detects the zero crossing and sets h[6]; evaluated naively, the sign flips every
   step and the Gear corrector keeps a residual of |ψ_f| ~ 0.02 at Δt = t_n/100.

3. **laws** — :class:`NormalLaw` and :class:`TangentialLaw` (frozen dataclasses built by the
   factory functions below, with argument checks) that pack themselves for the kernels and
   evaluate vectorised over numpy arrays (``law.force(...)``).

Helpers: :func:`linear_from_restitution` (k_n, γ_n from e_n, t_n by inverting eqs. 3–4),
:func:`tangential_stiffness_for_period` (eq. 24) and :func:`paper_laws` (the paper's
cellulose-acetate parameter set, also ``models/cellulose_acetate.toml``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

__all__ = [
    "NORMAL_LAWS", "TANGENTIAL_LAWS", "N_HISTORY", "NormalLaw", "TangentialLaw",
    "linear", "linear_from_restitution", "hertz_law", "hertz_damped_law", "kuwabara_kono_law",
    "walton_braun_law", "no_friction", "coulomb_law", "viscous_law", "coulomb_viscous_law",
    "cundall_strack_law", "walton_braun_tangential_law", "brilliantov_law",
    "tangential_stiffness_for_period", "reduced_mass", "moment_of_inertia", "paper_laws",
    "linear_spring_dashpot", "hertz", "hertz_damped", "kuwabara_kono", "walton_braun",
    "coulomb", "viscous", "coulomb_viscous", "cundall_strack", "walton_braun_stiffness", "brilliantov",
    "normal_force_kernel", "tangential_force_kernel",
]

#: normal laws, in the order of their integer codes
NORMAL_LAWS = ("linear", "hertz", "hertz_damped", "kuwabara_kono", "walton_braun")
#: tangential laws, in the order of their integer codes
TANGENTIAL_LAWS = ("none", "coulomb", "viscous", "coulomb_viscous", "cundall_strack", "walton_braun",
                   "brilliantov")
#: length of the per-contact history vector
N_HISTORY = 7

# packed normal parameters (NormalLaw.params): p[0] = stiffness (k_n, k̃_n or k₁), p[1] = damping
# (γ_n or γ̃_n), p[2] = k₂ (Walton–Braun unloading stiffness at F_max = 0), p[3] = S, p[4] = 1 if
# the normal force is clipped at 0 (no attraction), else 0.
# packed tangential parameters (TangentialLaw.params): p[0] = μ, p[1] = γ_s, p[2] = k_s (or k_s⁰),
# p[3] = ζ₀, p[4] = 1 if the Cundall–Strack spring is truncated at the Coulomb limit, else 0.


# ----------------------------------------------------------------------------- scalar kernels
@njit(cache=True)
def linear_spring_dashpot(xi, xidot, k_n, gamma_n):
    """Linear spring-dashpot, eq. (2): F_n = k_n ξ + γ_n ξ̇.

    Closed forms (initial conditions ξ(0) = 0, ξ̇(0) = v): e_n = exp(−γ_n t_n/(2 m_eff)), eq. (3);
    t_n = π (k_n/m_eff − γ_n²/(4 m_eff²))^(−1/2), eq. (4); ξ_max ≤ v t_n/π, eq. (5).
    """
    return k_n * xi + gamma_n * xidot


@njit(cache=True)
def hertz(xi, k):
    """Hertz, eq. (6): F_n = k̃_n ξ^(3/2), k̃_n = (4/3) √R_eff E_eff (elastic, e_n = 1).

    Contact time eq. (7): t_n = c (m_eff/k̃_n)^(2/5) v^(−1/5), c = 2 (5/4)^(2/5) √π Γ(7/5)/Γ(9/10)
    = 3.2181 (the paper prints 3.21).
    """
    return k * xi * math.sqrt(xi)


@njit(cache=True)
def hertz_damped(xi, xidot, k, gamma):
    """Hertz plus linear damping, eq. (8): F_n = k̃_n ξ^(3/2) + γ_n ξ̇ (e_n grows with v)."""
    return k * xi * math.sqrt(xi) + gamma * xidot


@njit(cache=True)
def kuwabara_kono(xi, xidot, k, gamma):
    """Kuwabara–Kono / Brilliantov viscoelastic Hertz, eq. (9): F_n = k̃_n ξ^(3/2) + γ̃_n ξ^(1/2) ξ̇.

    For small γ̃_n, 1 − e_n ∝ v^(1/5).
    """
    r = math.sqrt(xi)
    return k * xi * r + gamma * r * xidot


@njit(cache=True)
def walton_braun(xi, xi_max, k1, k2, S):
    """Walton–Braun loading/unloading springs, eq. (10).

    Loading (ξ ≥ ξ_max, the largest overlap so far): F_n = k₁ ξ.  Unloading or reloading
    (ξ < ξ_max): F_n = k₂' (ξ − ξ₀) ≥ 0 with k₂' = k₂ + S F_max, F_max = k₁ ξ_max (the paper:
    k₂ = k₁ + S F_max, i.e. ``k2 = k1``) and ξ₀ = ξ_max (1 − k₁/k₂') the overlap where the
    unloading line meets the abscissa (the permanent plastic deformation).  Then
    e_n = √(k₁/k₂'), and with k₂ = k₁: e_n = (1 + S v √(m_eff/k₁))^(−1/2).
    Using ξ ≥ ξ_max instead of the sign of ξ̇ for "loading" is the same for a binary impact and
    keeps the law a function of (ξ, history) for long-lasting contacts.
    """
    if xi >= xi_max:
        return k1 * xi
    k2e = k2 + S * k1 * xi_max
    xi0 = xi_max * (1.0 - k1 / k2e)
    return max(0.0, k2e * (xi - xi0))


@njit(cache=True)
def _sign(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(cache=True)
def coulomb(vs, fn, mu):
    """Coulomb dynamic friction, eq. (13): F_s = −μ |F_n| sign(v_s) (sign(0) = 0)."""
    return -mu * abs(fn) * _sign(vs)


@njit(cache=True)
def viscous(vs, gamma_s):
    """Viscous friction, eq. (14): F_s = −γ_s v_s."""
    return -gamma_s * vs


@njit(cache=True)
def coulomb_viscous(vs, fn, mu, gamma_s):
    """Viscous friction capped by Coulomb, eq. (15): F_s = −min(γ_s |v_s|, μ |F_n|) sign(v_s)."""
    return -min(gamma_s * abs(vs), mu * abs(fn)) * _sign(vs)


@njit(cache=True)
def cundall_strack(zeta, fn, k_s, mu):
    """Cundall–Strack tangential spring with a Coulomb cap, eq. (16):
    F_s = −min(k_s |ζ|, μ |F_n|) sign(ζ), ζ = ∫ v_s dt since the contact began, eq. (17).

    Half-period of the tangential oscillation, eq. (18): t_s = π (k_s (1 + m R²/I)/m_eff)^(−1/2)
    for two equal grains; with spheres (I = 2mR²/5, eq. 19) t_s = t_n when k_s/k_n = 2/7.
    """
    return -min(k_s * abs(zeta), mu * abs(fn)) * _sign(zeta)


@njit(cache=True)
def walton_braun_stiffness(T, T_star, fn, mu, k0, forward):
    """Walton–Braun variable tangential stiffness, eq. (21).

    ``T`` is the tangential force measured along the initial slip direction (positive when it
    resists the initial slip), ``T_star`` its value at the last reversal of v_s, ``forward``
    whether v_s points in the initial direction:

        k_s = k_s⁰ (1 − (T − T*)/(μF_n − T*))^(1/3)     (v_s in the initial direction)
        k_s = k_s⁰ (1 − (T* − T)/(μF_n + T*))^(1/3)     (v_s opposite)

    The bracket is clipped at 0 (k_s = 0 at the Coulomb limit |T| = μF_n).  Mindlin's elastic
    theory gives k_s⁰/k_n = 2(1 − ν)/(2 − ν) ≈ 2/3 for ν ≈ 1/3.
    """
    lim = mu * abs(fn)
    if forward:
        den = lim - T_star
        x = 1.0 - (T - T_star) / den if den > 0.0 else 0.0
    else:
        den = lim + T_star
        x = 1.0 - (T_star - T) / den if den > 0.0 else 0.0
    if x <= 0.0:
        return 0.0
    return k0 * x ** (1.0 / 3.0)


@njit(cache=True)
def brilliantov(zeta, fn, mu, zeta0):
    """Brilliantov et al. saw-tooth (asperity) friction, eq. (22):
    F_s = −μ |F_n| (ζ/ζ₀ − [ζ/ζ₀]), [x] the integer truncation of x: a saw-tooth of period ζ₀."""
    x = zeta / zeta0
    return -mu * abs(fn) * (x - float(int(x)))


# ----------------------------------------------------------------------------- dispatchers
@njit(cache=True)
def normal_force_kernel(code, p, xi, xidot, h, h_out):
    """Normal force of law ``code`` (index in :data:`NORMAL_LAWS`) with packed parameters ``p``.

    ``h``/``h_out``: contact history (only h[0] = ξ_max is read and written here).  Returns
    F_n (clipped at 0 if p[4] = 1).  Call only while ξ > 0 (or ξ = 0 and ξ̇ > 0).
    """
    xm = h[0]
    if code == 0:
        f = linear_spring_dashpot(xi, xidot, p[0], p[1])
    elif code == 1:
        f = hertz(xi, p[0])
    elif code == 2:
        f = hertz_damped(xi, xidot, p[0], p[1])
    elif code == 3:
        f = kuwabara_kono(xi, xidot, p[0], p[1])
    else:
        f = walton_braun(xi, xm, p[0], p[2], p[3])
    h_out[0] = max(xm, xi)
    if p[4] != 0.0 and f < 0.0:
        f = 0.0
    return f


@njit(cache=True)
def tangential_force_kernel(code, p, vs, fn, dzeta, f_stick, h, h_out):
    """Tangential force of law ``code`` (index in :data:`TANGENTIAL_LAWS`), packed parameters ``p``.

    ``vs`` is the current tangential velocity, ``fn`` the current normal force, ``dzeta`` the
    tangential displacement since the history ``h`` was committed (the integrator's step);
    ``f_stick`` the tangential force that would keep v_s constant (used only by a rolling Coulomb
    contact, h[6] = 1; pass 0 if unknown).  The new history (ζ = h[1] + dζ, possibly truncated;
    the Walton–Braun state; the rolling flag) goes to ``h_out[1:]``.  Returns F_s (on grain 2,
    along +s).
    """
    for i in range(1, N_HISTORY):
        h_out[i] = h[i]
    zeta = h[1] + dzeta
    mu = p[0]
    if code == 0:
        f = 0.0
    elif code == 1:
        if h[6] != 0.0 and abs(f_stick) <= mu * abs(fn):
            f = f_stick                                  # rolling: v_s stays 0
        else:
            # sliding: the sign of the slip over the step (dζ), which is the sign of v_s except in
            # the step that ends exactly where v_s reaches 0 (the integrator's split)
            f = coulomb(dzeta if dzeta != 0.0 else vs, fn, mu)
            if h[6] != 0.0:                              # the rolling contact breaks loose
                f = mu * abs(fn) * _sign(f_stick)
                h_out[6] = 0.0
    elif code == 2:
        f = viscous(vs, p[1])
    elif code == 3:
        f = coulomb_viscous(vs, fn, mu, p[1])
    elif code == 4:
        if p[4] != 0.0 and p[2] * abs(zeta) > mu * abs(fn):
            zeta = _sign(zeta) * mu * abs(fn) / p[2]   # the spring slips: truncated elongation
        f = cundall_strack(zeta, fn, p[2], mu)
    elif code == 5:
        d0 = h[4]
        if d0 == 0.0:
            d0 = _sign(dzeta) if dzeta != 0.0 else _sign(vs)
        T = h[2]
        T_star = h[3]
        step = _sign(dzeta * d0)
        if step != 0.0 and h[5] != 0.0 and step != h[5]:
            T_star = T                                   # v_s reversed: F* := F_s (eq. 21)
        ks = walton_braun_stiffness(T, T_star, fn, mu, p[2], step >= 0.0)
        T = T + ks * dzeta * d0                          # eq. (20), along the initial direction
        lim = mu * abs(fn)
        T = min(max(T, -lim), lim)
        f = -d0 * T
        h_out[2] = T
        h_out[3] = T_star
        h_out[4] = d0
        if step != 0.0:
            h_out[5] = step
    else:
        f = brilliantov(zeta, fn, mu, p[3])
    h_out[1] = zeta
    return f


@njit(cache=True)
def _normal_array(code, p, xi, xidot, xmax, out):
    h = np.zeros(N_HISTORY)
    ho = np.zeros(N_HISTORY)
    for i in range(xi.size):
        if xi[i] > 0.0:
            h[0] = xmax[i]
            out[i] = normal_force_kernel(code, p, xi[i], xidot[i], h, ho)
        else:
            out[i] = 0.0


@njit(cache=True)
def _tangential_array(code, p, vs, fn, zeta, tstate, out):
    h = np.zeros(N_HISTORY)
    ho = np.zeros(N_HISTORY)
    for i in range(vs.size):
        h[2] = tstate[i, 0]
        h[3] = tstate[i, 1]
        h[4] = tstate[i, 2]
        h[5] = tstate[i, 3]
        out[i] = tangential_force_kernel(code, p, vs[i], fn[i], zeta[i], 0.0, h, ho)


# ----------------------------------------------------------------------------- laws
def _positive(name, x, allow_zero=False):
    x = float(x)
    if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        raise ValueError(f"{name} must be {'>= 0' if allow_zero else '> 0'} and finite, got {x!r}")
    return x


@dataclass(frozen=True)
class NormalLaw:
    """A normal force law: ``name`` in :data:`NORMAL_LAWS` and its parameters (SI units).

    ``k``: k_n [N/m] (linear), k̃_n [N m^-3/2] (Hertz family) or k₁ (Walton–Braun);
    ``gamma``: γ_n [kg/s] (linear, hertz_damped) or γ̃_n [kg m^-1/2 s^-1] (kuwabara_kono);
    ``k2``, ``S``: Walton–Braun unloading stiffness k₂' = k2 + S F_max; ``no_attraction``: clip
    F_n at 0 (the paper does not; eqs. 3–4 hold without clipping).  Build with the factories.
    """

    name: str
    k: float
    gamma: float = 0.0
    k2: float = 0.0
    S: float = 0.0
    no_attraction: bool = False

    def __post_init__(self):
        if self.name not in NORMAL_LAWS:
            raise ValueError(f"unknown normal law {self.name!r}; known: {', '.join(NORMAL_LAWS)}")
        _positive("stiffness k", self.k)
        _positive("damping gamma", self.gamma, allow_zero=True)
        _positive("S", self.S, allow_zero=True)
        if self.name == "walton_braun" and not self.k2 >= self.k:
            raise ValueError(f"Walton-Braun unloading stiffness k2 = {self.k2!r} must be >= k1 = {self.k!r} "
                             "(else e_n > 1)")

    @property
    def code(self) -> int:
        """Index of the law in :data:`NORMAL_LAWS`, as the compiled kernels take it."""
        return NORMAL_LAWS.index(self.name)

    @property
    def params(self) -> np.ndarray:
        """Packed parameters for the kernels: [k, gamma, k2, S, no_attraction (1.0 or 0.0)], SI units."""
        return np.array([self.k, self.gamma, self.k2, self.S, 1.0 if self.no_attraction else 0.0])

    @property
    def linear_stiffness(self) -> bool:
        """True for the laws with a linear spring (k in N/m): linear, walton_braun."""
        return self.name in ("linear", "walton_braun")

    @property
    def velocity_dependent(self) -> bool:
        """True when the force depends on the overlap rate (a damped law with gamma > 0)."""
        return self.name in ("linear", "hertz_damped", "kuwabara_kono") and self.gamma > 0

    def force(self, xi, xidot=0.0, xi_max=None):
        """F_n over numpy arrays (broadcast); ``xi_max`` is the Walton–Braun history (default ξ:
        the loading branch).  F_n = 0 where ξ ≤ 0."""
        xi, xidot = np.broadcast_arrays(np.asarray(xi, float), np.asarray(xidot, float))
        xm = xi if xi_max is None else np.broadcast_to(np.asarray(xi_max, float), xi.shape)
        a, b, c = (np.ascontiguousarray(x, dtype=float).ravel() for x in (xi, xidot, xm))
        out = np.empty(a.size)
        _normal_array(self.code, self.params, a, b, c, out)
        return out.reshape(xi.shape) if xi.ndim else float(out[0])


@dataclass(frozen=True)
class TangentialLaw:
    """A tangential force law: ``name`` in :data:`TANGENTIAL_LAWS` and its parameters (SI units).

    ``mu`` friction coefficient; ``gamma_s`` [kg/s] (viscous, coulomb_viscous); ``k_s`` [N/m]
    (Cundall–Strack k_s, Walton–Braun k_s⁰); ``zeta0`` [m] (Brilliantov period);
    ``cap_spring``: truncate the Cundall–Strack elongation at μ|F_n|/k_s while sliding (standard
    in DEM codes; the paper's eq. 17 integrates ζ without truncation, the default).
    """

    name: str
    mu: float = 0.0
    gamma_s: float = 0.0
    k_s: float = 0.0
    zeta0: float = 0.0
    cap_spring: bool = False

    def __post_init__(self):
        if self.name not in TANGENTIAL_LAWS:
            raise ValueError(f"unknown tangential law {self.name!r}; known: {', '.join(TANGENTIAL_LAWS)}")
        _positive("friction coefficient mu", self.mu, allow_zero=True)
        _positive("gamma_s", self.gamma_s, allow_zero=True)
        _positive("k_s", self.k_s, allow_zero=True)
        _positive("zeta0", self.zeta0, allow_zero=True)
        need = {"coulomb": ("mu",), "viscous": ("gamma_s",), "coulomb_viscous": ("mu", "gamma_s"),
                "cundall_strack": ("mu", "k_s"), "walton_braun": ("mu", "k_s"), "brilliantov": ("mu", "zeta0")}
        for key in need.get(self.name, ()):
            if getattr(self, key) <= 0:
                raise ValueError(f"tangential law {self.name!r} needs {key} > 0, got {getattr(self, key)!r}")

    @property
    def code(self) -> int:
        """Index of the law in :data:`TANGENTIAL_LAWS`, as the compiled kernels take it."""
        return TANGENTIAL_LAWS.index(self.name)

    @property
    def params(self) -> np.ndarray:
        """Packed parameters for the kernels: [mu, gamma_s, k_s, zeta0, cap_spring (1.0 or 0.0)], SI units."""
        return np.array([self.mu, self.gamma_s, self.k_s, self.zeta0, 1.0 if self.cap_spring else 0.0])

    @property
    def velocity_dependent(self) -> bool:
        """True when the force depends on the tangential velocity directly (Coulomb and viscous laws)."""
        return self.name in ("coulomb", "viscous", "coulomb_viscous")

    def force(self, vs=0.0, fn=0.0, zeta=0.0, wb_state=None):
        """F_s over numpy arrays (broadcast), for a contact whose committed history is ζ = 0 and
        which has moved by ``zeta`` since (so ``zeta`` is the tangential displacement).
        ``wb_state`` (…, 4): Walton–Braun (T, T*, d₀, last step sign), default all zero."""
        vs, fn, zeta = np.broadcast_arrays(*(np.asarray(x, float) for x in (vs, fn, zeta)))
        shape = vs.shape
        a, b, c = (np.ascontiguousarray(x, dtype=float).ravel() for x in (vs, fn, zeta))
        st = np.zeros((a.size, 4)) if wb_state is None else np.ascontiguousarray(
            np.broadcast_to(np.asarray(wb_state, float), shape + (4,)).reshape(a.size, 4))
        out = np.empty(a.size)
        _tangential_array(self.code, self.params, a, b, c, st, out)
        return out.reshape(shape) if len(shape) else float(out[0])


# ----------------------------------------------------------------------------- factories
def linear(k_n: float, gamma_n: float = 0.0, no_attraction: bool = False) -> NormalLaw:
    """Linear spring-dashpot, eq. (2)."""
    return NormalLaw("linear", k_n, gamma_n, no_attraction=no_attraction)


def linear_from_restitution(e_n: float, t_n: float, m_eff: float, no_attraction: bool = False) -> NormalLaw:
    """Linear spring-dashpot with k_n, γ_n set from (e_n, t_n) by inverting eqs. (3)–(4):
    γ_n = −2 m_eff ln(e_n)/t_n,  k_n = m_eff (π²/t_n² + γ_n²/(4 m_eff²)).

    The paper's e_n = 0.87, t_n = 1e-5 s, m_eff = m/2 = 7.4e-5 kg give k_n = 7.32e6 N/m,
    γ_n = 2.06 kg/s.  Refuses e_n outside (0, 1], t_n ≤ 0 and m_eff ≤ 0.
    """
    e_n, t_n, m_eff = float(e_n), float(t_n), float(m_eff)
    if not (0.0 < e_n <= 1.0):
        raise ValueError(f"e_n must be in (0, 1], got {e_n!r}")
    _positive("t_n", t_n)
    _positive("m_eff", m_eff)
    g = -2.0 * m_eff * math.log(e_n) / t_n
    k = m_eff * (math.pi ** 2 / t_n ** 2 + g ** 2 / (4 * m_eff ** 2))
    return linear(k, g, no_attraction)


def hertz_law(k: float) -> NormalLaw:
    """Hertz, eq. (6) (k̃_n in N m^-3/2)."""
    return NormalLaw("hertz", k)


def hertz_damped_law(k: float, gamma_n: float, no_attraction: bool = False) -> NormalLaw:
    """Hertz + linear damping, eq. (8)."""
    return NormalLaw("hertz_damped", k, gamma_n, no_attraction=no_attraction)


def kuwabara_kono_law(k: float, gamma: float, no_attraction: bool = False) -> NormalLaw:
    """Kuwabara–Kono / Brilliantov, eq. (9) (γ̃_n in kg m^-1/2 s^-1)."""
    return NormalLaw("kuwabara_kono", k, gamma, no_attraction=no_attraction)


def walton_braun_law(k1: float, k2: float | None = None, S: float = 0.0) -> NormalLaw:
    """Walton–Braun, eq. (10): unloading stiffness k₂' = k2 + S F_max (k2 defaults to k1, the paper's
    k₂ = k₁ + S F_max)."""
    return NormalLaw("walton_braun", k1, 0.0, float(k1 if k2 is None else k2), S)


def no_friction() -> TangentialLaw:
    """The frictionless tangential law (``"none"``): F_s = 0."""
    return TangentialLaw("none")


def coulomb_law(mu: float) -> TangentialLaw:
    """Coulomb, eq. (13)."""
    return TangentialLaw("coulomb", mu=mu)


def viscous_law(gamma_s: float) -> TangentialLaw:
    """Viscous, eq. (14)."""
    return TangentialLaw("viscous", gamma_s=gamma_s)


def coulomb_viscous_law(mu: float, gamma_s: float) -> TangentialLaw:
    """min(viscous, Coulomb), eq. (15)."""
    return TangentialLaw("coulomb_viscous", mu=mu, gamma_s=gamma_s)


def cundall_strack_law(k_s: float, mu: float, cap_spring: bool = False) -> TangentialLaw:
    """Cundall–Strack spring with Coulomb cap, eqs. (16)–(17)."""
    return TangentialLaw("cundall_strack", mu=mu, k_s=k_s, cap_spring=cap_spring)


def walton_braun_tangential_law(k_s0: float, mu: float) -> TangentialLaw:
    """Walton–Braun variable tangential stiffness, eqs. (20)–(21)."""
    return TangentialLaw("walton_braun", mu=mu, k_s=k_s0)


def brilliantov_law(mu: float, zeta0: float) -> TangentialLaw:
    """Brilliantov saw-tooth, eq. (22)."""
    return TangentialLaw("brilliantov", mu=mu, zeta0=zeta0)


# ----------------------------------------------------------------------------- helpers
def reduced_mass(m1: float, m2: float | None = None) -> float:
    """m_eff = m₁m₂/(m₁+m₂) (m/2 for two equal grains)."""
    m2 = m1 if m2 is None else m2
    return m1 * m2 / (m1 + m2)


def moment_of_inertia(mass: float, radius: float, kind: str = "sphere") -> float:
    """I = (2/5) m R² for a sphere (eq. 19, the paper's choice), (1/2) m R² for a disk."""
    q = {"sphere": 0.4, "disk": 0.5}.get(kind)
    if q is None:
        raise ValueError(f"inertia must be 'sphere' or 'disk', got {kind!r}")
    return q * mass * radius ** 2


def tangential_stiffness_for_period(t_n: float, m_eff: float, c: float = 1.0, inertia: str = "sphere") -> float:
    """k_s giving t_s/t_n = c for two equal grains, eq. (24): k_s = m_eff π²/((c t_n)² (1 + mR²/I))
    (= (2/7) m_eff π²/(t_n c)² for spheres)."""
    q = 0.4 if inertia == "sphere" else 0.5
    return m_eff * math.pi ** 2 / ((c * t_n) ** 2 * (1.0 + 1.0 / q))


@dataclass(frozen=True)
class PaperLaws:
    """The paper's cellulose-acetate parameter set (R = 3 mm, m = 1.48e-4 kg): laws by name."""

    radius: float
    mass: float
    normal: dict = field(default_factory=dict)
    tangential: dict = field(default_factory=dict)


def paper_laws() -> PaperLaws:
    """Every law with the paper's parameters (exponents lost in the OCR reconstructed, see
    docs/granular_forces.md): linear e_n = 0.87, t_n = 1e-5 s (k_n = 7.32e6 N/m, γ_n = 2.06 kg/s);
    Hertz k̃_n = 9.0e7 N m^-3/2; Hertz + damping γ_n = 0.35 kg/s; Kuwabara–Kono γ̃_n = 190;
    Walton–Braun k₁ = 7.32e6 N/m, S = 2e5 m^-1; μ = 0.25, γ_s = 3 kg/s, k_s/k_n = 2/7,
    k_s⁰/k_n = 2/3, ζ₀ = 1e-8 m."""
    R, m = 3e-3, 1.48e-4
    meff = reduced_mass(m)
    lin = linear_from_restitution(0.87, 1e-5, meff)
    normal = {"linear": lin, "hertz": hertz_law(9.0e7), "hertz_damped": hertz_damped_law(9.0e7, 0.35),
              "kuwabara_kono": kuwabara_kono_law(9.0e7, 190.0), "walton_braun": walton_braun_law(lin.k, S=2e5)}
    mu = 0.25
    tang = {"coulomb": coulomb_law(mu), "viscous": viscous_law(3.0), "coulomb_viscous": coulomb_viscous_law(mu, 3.0),
            "cundall_strack": cundall_strack_law(2.0 / 7.0 * lin.k, mu),
            "walton_braun": walton_braun_tangential_law(2.0 / 3.0 * lin.k, mu), "brilliantov": brilliantov_law(mu, 1e-8)}
    return PaperLaws(R, m, normal, tang)
