"""Theory of the 1D sheet (derivation in docs/oned.md), vectorised over arrays of loads.

Model:  ρH ü = H ∂x(E' ∂x u + η' ∂x u̇) − τ,   u(0,t) = U(t),  σ(L) = 0,
        τ = μ(|u̇|) p sgn u̇ while slipping, |τ| ≤ μ_S p while stuck (frictionfem.friction).

* :func:`sheet_modulus`, :func:`sheet_viscosity` — the reduction of the 2D material.
* :func:`profile_coeffs` — p(x) = p0 + p1 x for the three pressure profiles.
* :func:`adiabatic_FT`, :func:`adiabatic_ell` — the quasi-static precursor: F_T(ℓ) and ℓ(F_T).
* :func:`ell_c` — the critical length: linear stability of a fluctuation δu about the
  adiabatic precursor (front held fixed), ``criterion="dynamic"`` (inertia, viscosity,
  elasticity and velocity weakening: quadratic eigenproblem) or ``"energy"`` (the damping
  operator −η'H∂² − p|μ'| loses positivity; exact for uniform c, Airy for linear p).
* :func:`ell_c_closed_form` — π√(η'H v_c/(Δμ P)) (uniform) and a₁'(η'H v_c L/(2Δμ P))^{1/3}
  (the talk's linear profile, a₁' the first zero of Ai(−ξ)Bi(0) − Bi(−ξ)Ai(0)).
* :func:`mu_M` — μ_M = F_T(ℓ_c)/F_N with ℓ_c capped at L (the linear theory).
* :func:`bound_mu_M`, :func:`mu_M_theory_bound` — the theory's μ_M kept inside [μ_K, μ_S], with the
  bound it hits and why (the run summary's ``mu_M_theory``, ``mu_M_theory_bound``,
  ``mu_M_theory_bound_reason``).

``params`` throughout: a dict from :func:`params_from_config` (or the same keys by hand).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import linalg, optimize, special

from ..friction import dmu, mu, weakening_rate

__all__ = ["sheet_modulus", "sheet_viscosity", "params_from_config", "profile_coeffs", "adiabatic_FT",
           "adiabatic_ell", "ell_c", "ell_c_closed_form", "mu_M", "airy_dirichlet_zero", "bound_mu_M",
           "mu_M_theory_bound", "BOUND_REASONS", "ell_front", "mu_M_past_ell_c", "KAPPA_AIRY", "KAPPA_ELL_C"]


# --------------------------------------------------------------------------- material
def sheet_modulus(E: float, nu: float) -> float:
    """E' = E/(1−ν²): plane strain (ε_yy = 0) with the thickness stress σ_zz held fixed."""
    return E / (1.0 - nu * nu)


def sheet_viscosity(eta1: float, eta2: float, nu: float, form: str = "deviatoric") -> float:
    """Quasi-static (low-frequency) reduction of the 2D viscous stress to the sheet.

    2D viscous stress σᵛ_xx = η_xx ε̇_xx + η_xz ε̇_zz, σᵛ_zz = η_xz ε̇_xx + η_xx ε̇_zz with
    ``deviatoric`` (σᵛ = η1(∇v+∇vᵀ−(∇·v)I) + η2(∇·v)I): η_xx = η1+η2, η_xz = η2−η1;
    ``full`` (σᵛ = η1(∇v+∇vᵀ) + η2(∇·v)I): η_xx = 2η1+η2, η_xz = η2.
    With σ_zz = const and the thickness strain following the elastic ratio ε_zz = −r ε_xx,
    r = ν/(1−ν), to first order in the strain rate: η' = η_xx(1 + r²) − 2 r η_xz.
    """
    if form == "deviatoric":
        exx, exz = eta1 + eta2, eta2 - eta1
    elif form == "full":
        exx, exz = 2.0 * eta1 + eta2, eta2
    else:
        raise ValueError(f"viscous_form must be 'deviatoric' or 'full', got {form!r}")
    r = nu / (1.0 - nu)
    return exx * (1.0 + r * r) - 2.0 * r * exz


def params_from_config(cfg) -> dict:
    """The theory's parameter dict from a validated :class:`frictionfem.oned.config.OnedConfig`."""
    m, g, f, ld, o = cfg.material, cfg.geometry, cfg.friction, cfg.loading, cfg.oned
    eta = o.eta_eff if o.eta_eff is not None else sheet_viscosity(m.eta1, m.eta2, m.nu, m.viscous_form)
    return {"E": sheet_modulus(m.E, m.nu), "eta": eta, "rho": m.rho, "H": g.H, "h": g.h,
            "law": f.law, "mu_S": f.mu_S, "mu_K": f.mu_K, "v_c": f.v_c, "V": ld.V,
            "profile": o.pressure_profile, "initial_stress": o.initial_stress}


# --------------------------------------------------------------------------- pressure
def profile_coeffs(P, L, profile: str, F_T=0.0, h: float = 0.0):
    """p(x) = p0 + p1·x (mean P for every profile). Returns (p0, p1), broadcast arrays."""
    P = np.asarray(P, float)
    L = np.asarray(L, float)
    if profile == "uniform":
        return P * 1.0, 0.0 * P
    if profile == "linear":
        return 0.0 * P, 2.0 * P / L
    if profile == "moment":
        a = 12.0 * np.asarray(F_T, float) * h / L ** 3
        return P - 0.5 * a * L, a + 0.0 * P
    raise ValueError(f"unknown pressure profile {profile!r}")


_GL_X, _GL_W = np.polynomial.legendre.leggauss(48)


def _int_mu_p(ell, p0, p1, V, law, mu_S, mu_K, v_c):
    """∫₀^ℓ μ(v₀(x)) p(x) dx with the adiabatic creep profile v₀ = V(1 − x/ℓ); split as
    (∫ μ dx-weight for p0, for p1) so that the moment profile (p linear in F_T) stays linear."""
    ell = np.asarray(ell, float)[..., None]
    x = 0.5 * ell * (_GL_X + 1.0)
    w = 0.5 * ell * _GL_W
    with np.errstate(invalid="ignore", divide="ignore"):
        v0 = np.where(ell > 0, V * (1.0 - x / np.where(ell > 0, ell, 1.0)), 0.0)
    m = mu(v0, law, mu_S, mu_K, v_c) if V > 0 else mu_S + 0 * x
    return np.sum(w * m, -1), np.sum(w * m * x, -1)


def adiabatic_FT(ell, P, L, params: dict):
    """Quasi-static rod force F_T when the slipped zone has length ℓ (0 ≤ ℓ ≤ L).

    F_T = ∫₀^ℓ μ(v₀) p dx + ∫_ℓ^L τ_res dx, with v₀ = V(1 − x/ℓ) (the creep profile of a
    growing zone, V = 0 for the strict adiabatic limit where μ = μ_S), τ_res = 0 for a virgin
    sheet and μ_K p_res for the state after a bulk slip (p_res: the profile at F_T = μ_K F_N).
    """
    ell, P, L = np.broadcast_arrays(np.asarray(ell, float), np.asarray(P, float), np.asarray(L, float))
    pr = params
    I0, I1 = _int_mu_p(ell, 0, 0, pr["V"], pr["law"], pr["mu_S"], pr["mu_K"], pr["v_c"])
    res = 0.0
    if pr["initial_stress"] == "kinetic":
        q0, q1 = profile_coeffs(P, L, pr["profile"], pr["mu_K"] * P * L, pr["h"])
        res = pr["mu_K"] * (q0 * (L - ell) + 0.5 * q1 * (L ** 2 - ell ** 2))
    if pr["profile"] == "moment":
        # p = P − a L/2 + a x, a = 12 F_T h / L³:  F_T = P I0 + a (I1 − L I0/2) + res
        b = 12.0 * pr["h"] / L ** 3 * (I1 - 0.5 * L * I0)
        return (P * I0 + res) / (1.0 - b)
    p0, p1 = profile_coeffs(P, L, pr["profile"])
    return p0 * I0 + p1 * I1 + res


def adiabatic_ell(F_T, P, L, params: dict):
    """Inverse of :func:`adiabatic_FT`: ℓ(F_T), vectorised (bisection); ℓ = 0 below the
    force of the unslipped sheet and L above F_T(L)."""
    F_T, P, L = np.broadcast_arrays(np.asarray(F_T, float), np.asarray(P, float), np.asarray(L, float))
    lo = np.zeros(F_T.shape)
    hi = L.copy()
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        f = adiabatic_FT(mid, P, L, params)
        up = f < F_T
        lo = np.where(up, mid, lo)
        hi = np.where(up, hi, mid)
    ell = 0.5 * (lo + hi)
    ell = np.where(F_T <= adiabatic_FT(0.0 * L, P, L, params), 0.0, ell)
    return np.where(F_T >= adiabatic_FT(L, P, L, params), L, ell)


# --------------------------------------------------------------------------- stability
def airy_dirichlet_zero() -> float:
    """First ξ > 0 with Ai(−ξ)Bi(0) − Bi(−ξ)Ai(0) = 0 (w'' + ξw = 0, w(0) = w(ξ) = 0)."""
    a0, _, b0, _ = special.airy(0.0)

    def g(xi):
        ai, _, bi, _ = special.airy(-xi)
        return ai * b0 - bi * a0
    return float(optimize.brentq(g, 2.0, 4.0, xtol=1e-14))


def ell_c_closed_form(P, L, params: dict):
    """Strict adiabatic limit (V → 0) of the energy criterion, closed forms:
    uniform p: ℓ_c = π √(η'H/(P|μ'(0)|)); linear p = 2Px/L: ℓ_c = ξ₁ (η'H L/(2P|μ'(0)|))^{1/3}.
    (The moment profile has no closed form here; use :func:`ell_c`.)"""
    P = np.asarray(P, float)
    L = np.asarray(L, float)
    k = weakening_rate(params["law"], params["mu_S"], params["mu_K"], params["v_c"])
    if k <= 0:
        return np.full(np.broadcast(P, L).shape, np.inf)
    eH = params["eta"] * params["H"]
    if params["profile"] == "uniform":
        return math.pi * np.sqrt(eH / (P * k)) + 0 * L
    if params["profile"] == "linear":
        return airy_dirichlet_zero() * (eH * L / (2.0 * P * k)) ** (1.0 / 3.0)
    raise ValueError("closed form only for the uniform and linear profiles")


def _growth(ell, P, L, params, criterion, n):
    """Largest growth rate (dynamic) or minus the smallest damping eigenvalue (energy) of a
    fluctuation about the adiabatic zone of length ℓ (Dirichlet at 0 and at the front)."""
    pr = params
    dx = ell / (n + 1)
    x = dx * np.arange(1, n + 1)
    FT = adiabatic_FT(ell, P, L, pr)
    p0, p1 = profile_coeffs(P, L, pr["profile"], FT, pr["h"])
    p = p0 + p1 * x
    c = -p * dmu(pr["V"] * (1.0 - x / ell), pr["law"], pr["mu_S"], pr["mu_K"], pr["v_c"])  # ≥ 0
    H = pr["H"]
    main = 2.0 / dx ** 2 * np.ones(n)
    off = -1.0 / dx ** 2 * np.ones(n - 1)
    if criterion == "energy":
        d = pr["eta"] * H * main - c
        ev = linalg.eigvalsh_tridiagonal(d, pr["eta"] * H * off, select="i", select_range=(0, 0))
        return -float(ev[0])
    D2 = np.diag(main) + np.diag(off, 1) + np.diag(off, -1)
    m = pr["rho"] * H
    K = pr["E"] * H * D2 / m
    D = (pr["eta"] * H * D2 - np.diag(c)) / m
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -D]])
    return float(np.max(linalg.eigvals(A).real))


def _ell_c_one(P, L, params, criterion, n, ell_max_factor):
    """ℓ_c of one (P, L), remembered per arguments (a run asks for the same ℓ_c several times: the
    summary, the bounded μ_M and the front length; the search is deterministic, so the same value)."""
    try:
        key = (P, L, tuple(sorted(params.items())), criterion, n, ell_max_factor)
        hash(key)
    except TypeError:                          # a parameter that cannot be a key: no memory
        return _ell_c_search(P, L, params, criterion, n, ell_max_factor)
    if key not in _ELL_C_MEMO:
        if len(_ELL_C_MEMO) >= 256:
            _ELL_C_MEMO.clear()
        _ELL_C_MEMO[key] = _ell_c_search(P, L, params, criterion, n, ell_max_factor)
    return _ELL_C_MEMO[key]


_ELL_C_MEMO: dict = {}


def _ell_c_search(P, L, params, criterion, n, ell_max_factor):
    k = weakening_rate(params["law"], params["mu_S"], params["mu_K"], params["v_c"])
    if k <= 0:
        return math.inf
    hi = ell_max_factor * L
    f = lambda e: _growth(e, P, L, params, criterion, n)  # noqa: E731
    if f(hi) <= 0:
        return math.inf
    lo = 1e-3 * L
    if f(lo) > 0:
        return lo
    return float(optimize.brentq(f, lo, hi, xtol=1e-4 * L, rtol=1e-4))


def ell_c(P, L, params: dict, criterion: str = "dynamic", n: int = 60, ell_max_factor: float = 1.0):
    """Critical length ℓ_c of the adiabatic precursor, vectorised over P and L.

    The smallest ℓ at which a fluctuation about the quasi-static zone [0, ℓ] grows. Searched
    in (0, ell_max_factor·L]; ``inf`` when the zone is stable up to there (then the whole base
    slips before any instability and μ_M = F_T(L)/F_N).  ``n`` interior grid points."""
    if criterion not in ("dynamic", "energy"):
        raise ValueError("criterion must be 'dynamic' or 'energy'")
    f = np.vectorize(lambda p, l: _ell_c_one(float(p), float(l), params, criterion, n, ell_max_factor))
    return f(np.asarray(P, float), np.asarray(L, float))


def mu_M(P, L, params: dict, criterion: str = "dynamic", n: int = 60):
    """μ_M = F_T(min(ℓ_c, L))/F_N: the peak force ratio when the precursor turns unstable (or
    the whole base has slipped quasi-statically).  For ``initial_stress = "kinetic"`` and a
    uniform p in the adiabatic limit this is μ_K + (μ_S − μ_K)·ℓ_c/L."""
    P = np.asarray(P, float)
    L = np.asarray(L, float)
    lc = np.minimum(ell_c(P, L, params, criterion, n), L)
    return adiabatic_FT(lc, P, L, params) / (P * L)


# --------------------------------------------------------------------------- the physical range
#: why a formula's μ_M is replaced by a bound (the summary key ``mu_M_theory_bound_reason``)
BOUND_REASONS = {
    "mu_K": "the formula gives F_T/F_N below mu_K, where no bulk slip can happen: a sheet sliding as a whole "
            "needs F_T >= mu_K F_N (tau -> mu_K p at every slip speed >> v_c), so the instability the formula "
            "predicts cannot end in bulk sliding there and the lower bound mu_K is reported (e.g. the virgin "
            "linear theory mu_S ell_c/L once ell_c < L mu_K/mu_S)",
    "mu_S": "the formula gives F_T/F_N above mu_S, which no peak can exceed in the adiabatic force balance "
            "(every base point holds at most mu_S p); the upper bound mu_S is reported",
    "nan": "the formula gave no finite value; nan is reported",
}


def bound_mu_M(value: float, params: dict):
    """(value kept in [μ_K, μ_S], bound hit: "mu_K", "mu_S" or None, why or None)."""
    v = float(value)
    mK, mS = float(params["mu_K"]), float(params["mu_S"])
    if not math.isfinite(v):
        return math.nan, "nan", BOUND_REASONS["nan"]
    if v < mK:
        return mK, "mu_K", BOUND_REASONS["mu_K"]
    if v > mS:
        return mS, "mu_S", BOUND_REASONS["mu_S"]
    return v, None, None


def mu_M_theory_bound(P: float, L: float, params: dict, criterion: str = "dynamic", n: int = 60):
    """The theory's μ_M for one load, never outside [μ_K, μ_S]: returns (μ_M, bound, why), with
    bound = "mu_K" / "mu_S" when the formula left the range (μ_M is then that bound) and None
    otherwise (why: :data:`BOUND_REASONS`).  The formula: :func:`mu_M_past_ell_c` (the steady
    cycles; = the linear theory's F_T(L)/F_N where ℓ_c ≥ L)."""
    return bound_mu_M(float(mu_M_past_ell_c(float(P), float(L), params, criterion=criterion, n=n)), params)


# --------------------------------------------------------------------------- past ℓ_c
#: route "airy": the precursor length at which the fast front runs through, in units of the Airy
#: length ξ₁(η'H v_c L/(2(μ_S − μ_K)P))^{1/3} (docs/oned.md §3b).  Measured, not derived: the
#: geometric mean of ℓ_eff/ℓ_Airy over the 9 points with ℓ_c < L/2 at L = 16, uniform pressure, of
#: ``python studies/law_oned.py`` (steady cycles, 400 nodes); the other lengths test it
KAPPA_AIRY = 1.8106
#: route "ell_c": the same in units of the linear ℓ_c (measured the same way, not derived)
KAPPA_ELL_C = 2.7463
ROUTES = ("airy", "ell_c", "linear")


def ell_front(P, L, params: dict, route: str = "airy", criterion: str = "dynamic", n: int = 60):
    """ℓ_f: the precursor length when the fast front runs through (steady cycles), by ``route``:
    ``airy``: KAPPA_AIRY × the Airy length of docs/oned.md §3 with the sheet's L; ``ell_c``:
    KAPPA_ELL_C × ℓ_c; ``linear``: ℓ_c itself.  Never below ℓ_c, never above L."""
    P = float(P)
    L = float(L)
    lc = float(ell_c(P, L, params, criterion, n))
    if lc >= L:
        return L
    if route == "airy":
        lf = KAPPA_AIRY * float(ell_c_closed_form(P, L, dict(params, profile="linear")))
    elif route == "ell_c":
        lf = KAPPA_ELL_C * lc
    elif route == "linear":
        lf = lc
    else:
        raise ValueError(f"route must be one of {ROUTES}, got {route!r}")
    return min(max(lf, lc), L)


def mu_M_past_ell_c(P, L, params: dict, route: str = "airy", criterion: str = "dynamic", n: int = 60):
    """μ_M of the steady (after-slip) cycles: F_T(ℓ_f)/F_N in the after-slip state (τ = μ_K p ahead
    of the front), ℓ_f = :func:`ell_front`.  Where ℓ_c ≥ L this is the linear theory's F_T(L)/F_N."""
    pr = dict(params, initial_stress="kinetic")
    lf = ell_front(P, L, params, route, criterion, n)
    return float(adiabatic_FT(lf, float(P), float(L), pr)) / (float(P) * float(L))
