"""1D effective sheet model: numerics against its own theory (docs/oned.md), config, CLI.

Every comparison is between two independent computations: the time-stepped sheet
(frictionfem.oned.model) and the analytic/eigenvalue theory (frictionfem.oned.theory).
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest

from frictionfem.schema import ConfigError
from frictionfem.oned import theory as T
from frictionfem.oned.config import load_config, validate
from frictionfem.oned.model import ell_c_from_growth, fluctuation_growth, simulate

MODEL = "models/oned_otsuki2013.toml"


def _cfg(**kw):
    raw: dict = {}
    for dotted, v in kw.items():
        s, k = dotted.split("__")
        raw.setdefault(s, {})[k] = v
    return validate(raw)


# --------------------------------------------------------------------------- theory alone
def test_theory_closed_forms_match_eigenproblem():
    """The eigenvalue criterion reproduces the closed forms (π for uniform p, the Airy zero
    for the linear profile) in the adiabatic limit V → 0."""
    pr = T.params_from_config(validate({"loading": {"V": 1e-12}}))
    P = np.array([0.002, 0.02])
    for prof in ("uniform", "linear"):
        q = dict(pr, profile=prof, V=0.0)
        num = T.ell_c(P, 50.0, q, criterion="energy", n=200)
        assert np.allclose(num, T.ell_c_closed_form(P, 50.0, q), rtol=5e-3)
    # exponents: uniform -1/2, linear -1/3 in P
    q = dict(pr, V=0.0)
    lu = T.ell_c_closed_form(P, 50.0, dict(q, profile="uniform"))
    ll = T.ell_c_closed_form(P, 50.0, dict(q, profile="linear"))
    assert np.log(lu[1] / lu[0]) / np.log(10) == pytest.approx(-0.5, abs=1e-9)
    assert np.log(ll[1] / ll[0]) / np.log(10) == pytest.approx(-1 / 3, abs=1e-9)


def test_mu_M_theory_never_leaves_the_physical_range():
    """μ_M_theory stays in [μ_K, μ_S] and names the bound it hits.  Exact limits: the virgin linear
    theory is μ_S·ℓ_c/L in the adiabatic limit (V → 0), so it falls below μ_K exactly when
    ℓ_c < L·μ_K/μ_S (closed-form ℓ_c); there the bound is μ_K, elsewhere the formula itself.  The
    case: the default model at P = 0.064 (linear formula 0.093 < μ_K = 0.1)."""
    pr = dict(T.params_from_config(_cfg()), V=0.0)
    L = 4.0
    for P in np.geomspace(0.002, 0.3, 9):
        raw = float(T.mu_M(P, L, pr, criterion="energy", n=200))
        lc = float(T.ell_c_closed_form(P, L, pr))
        assert raw == pytest.approx(0.38 * min(lc, L) / L, rel=5e-3)     # μ_S ℓ_c/L
        val, bound, why = T.bound_mu_M(raw, pr)
        assert 0.1 <= val <= 0.38
        if lc < L * 0.1 / 0.38 * 0.99:
            assert bound == "mu_K" and val == 0.1 and "mu_K" in why
        elif lc > L * 0.1 / 0.38 * 1.01:
            assert bound is None and why is None and val == raw
    # what a run reports, over loads, lengths, profiles and initial states
    for prof in ("uniform", "moment"):
        for init in ("none", "kinetic"):
            q = T.params_from_config(_cfg(oned__pressure_profile=prof, oned__initial_stress=init))
            for P in (0.002, 0.02, 0.2, 0.6):
                for L in (2.0, 16.0):
                    val, bound, why = T.mu_M_theory_bound(P, L, q)
                    assert 0.1 <= val <= 0.38 and (bound is None) == (why is None), (prof, init, P, L, val)
    pr = T.params_from_config(load_config(MODEL, ["loading.P_ext=0.064"]))
    assert float(T.mu_M(0.064, 4.0, pr)) < 0.1
    assert T.bound_mu_M(float(T.mu_M(0.064, 4.0, pr)), pr)[:2] == (0.1, "mu_K")
    assert T.mu_M_theory_bound(0.064, 4.0, pr)[0] >= 0.1
    assert T.bound_mu_M(0.5, pr)[:2] == (0.38, "mu_S") and T.bound_mu_M(math.nan, pr)[1] == "nan"


# --------------------------------------------------------------------------- adiabatic limit
@pytest.mark.parametrize("profile", ["uniform", "linear"])
def test_adiabatic_front_matches_theory(profile):
    """Slow push (V/v_c = 0.01), virgin sheet, L < ℓ_c: ℓ(F_T/F_N) of the numerics against
    the analytic adiabatic ℓ(F_T) (μ = μ_S in the slipped zone, stuck zone unstrained)."""
    cfg = _cfg(geometry__L=2.0, loading__V=5e-6, loading__n_slip_events=1, loading__ramp_time=5.0,
               oned__n_nodes=201, oned__pressure_profile=profile, solver__dt_max=0.2, output__interface_every=1000)
    res = simulate(cfg)
    h = res.history
    pr = dict(T.params_from_config(cfg), V=0.0)     # the strict adiabatic limit: μ = μ_S in the zone
    pre = (h["cycle"] == 0) & (h["in_event"] == 0) & (h["ell"] > 0.5 * 2.0) & (h["ell"] < 0.95 * 2.0)
    assert pre.sum() > 50
    ell_th = T.adiabatic_ell(h["F_T"][pre], 0.006, 2.0, pr)
    rel = np.abs(h["ell"][pre] - ell_th) / ell_th
    assert rel.max() < 0.02, rel.max()


# --------------------------------------------------------------------------- critical length
@pytest.mark.parametrize("P,L", [(0.002, 8.0), (0.006, 4.0), (0.02, 4.0)])
def test_ell_c_numerics_vs_theory(P, L):
    """ℓ_c measured in the full numerics — where the energy of a kicked fluctuation first
    grows instead of decaying — against the linear-stability theory, over a decade of P."""
    base = _cfg(geometry__L=L, loading__P_ext=P)
    th = float(T.ell_c(P, L, T.params_from_config(base)))
    # stop once the zone is well past the predicted threshold (adiabatic U(ℓ) = ΔμPℓ²/2E'H + ramp)
    pr = T.params_from_config(base)
    U_stop = (0.38 - 0.1) * P * (1.2 * th) ** 2 / (2 * pr["E"]) + 2.83e-5 * 10.0
    cfg = _cfg(geometry__L=L, loading__P_ext=P, loading__n_slip_events=1, oned__initial_stress="kinetic",
               oned__n_nodes=201, oned__kick=0.05, oned__kick_interval=15.0,
               loading__U_max=U_stop, output__interface_every=1, output__plots=False)
    res = simulate(cfg)
    ell, sig = fluctuation_growth(res)
    num = ell_c_from_growth(ell, sig, sigma_sig=0.25 / 15.0)
    assert np.isfinite(num) and np.isfinite(th)
    assert abs(num - th) / th < 0.10, (num, th)


# --------------------------------------------------------------------------- μ_M relation
@pytest.mark.parametrize("P,L,init", [(0.006, 2.0, "kinetic"), (0.002, 4.0, "kinetic"), (0.006, 1.5, "none")])
def test_mu_M_matches_theory_when_stable(P, L, init):
    """Where the theory says the precursor stays stable up to ℓ = L (ℓ_c ≥ L), μ_M is the
    adiabatic F_T(L)/F_N: μ_K + (μ_S − μ_K)·min(ℓ_c, L)/L after a bulk slip (τ = μ_K p), μ_S from
    a virgin sheet, each with the creep correction μ(V(1 − x/ℓ)) of the theory."""
    cfg = _cfg(geometry__L=L, loading__P_ext=P, loading__n_slip_events=1, oned__initial_stress=init,
               oned__n_nodes=101, output__interface_every=1000)
    pr = T.params_from_config(cfg)
    assert float(T.ell_c(P, L, pr)) >= L
    s = simulate(cfg).summary
    th = float(T.mu_M(P, L, pr))
    assert abs(s["mu_M_first"] - th) / th < 0.02, (s["mu_M_first"], th)


def test_mu_M_above_linear_relation_when_unstable():
    """A finding, recorded (docs/oned.md §6): beyond the linear ℓ_c the 1D precursor saturates
    into slow oscillating pulses and the fast front starts later, at ℓ_f > ℓ_c, so μ_M lies
    clearly above μ_K + (μ_S − μ_K)·ℓ_c/L.  Fails if the simple relation starts to hold (or
    the saturation disappears), so either change is noticed."""
    P, L = 0.006, 6.0
    cfg = _cfg(geometry__L=L, loading__P_ext=P, loading__n_slip_events=1, oned__initial_stress="kinetic",
               oned__n_nodes=61, output__interface_every=1000)
    s = simulate(cfg).summary
    th = float(T.mu_M(P, L, T.params_from_config(cfg)))
    assert s["mu_M_first"] > 1.1 * th, (s["mu_M_first"], th)
    assert s["mu_M_first"] < cfg.friction.mu_S


# --------------------------------------------------------------------------- compiled loop
def _same_run(cfg):
    a = simulate(cfg, engine="numba").summary
    b = simulate(cfg, engine="python").summary
    assert a["n_steps"] == b["n_steps"] and a["rejected_steps"] == b["rejected_steps"]
    assert len(a["mu_M"]) == len(b["mu_M"]) >= 2
    assert np.max(np.abs(np.subtract(a["mu_M"], b["mu_M"]))) <= 1e-10, (a["mu_M"], b["mu_M"])
    for k in ("ell_c", "t_at_mu_M"):
        assert np.allclose(a[k], b[k], rtol=1e-10, atol=0, equal_nan=True), k
    assert len(a["precursors"]) == len(b["precursors"]) and a["stop_reason"] == b["stop_reason"]
    return a


@pytest.mark.parametrize("P", [0.004, 0.012, 0.036])
def test_compiled_loop_matches_python_loop(P):
    """The compiled time loop (frictionfem.oned.kernel) against the original Python loop
    (model._simulate_python), the same algorithm written twice: μ_M of every cycle to 1e-10 at
    three loads across the crossover from the μ_S plateau (P = 0.004: ℓ_c ≈ L) to pulse trains
    and fast fronts (P = 0.036: ℓ_c ≈ L/3).  Past ℓ_c the creeping zone is linearly unstable and
    amplifies round-off (a last-bit change in one product moves μ_M by ~1e-8 here), so this passes
    only because the kernel repeats the loop's arithmetic operation for operation (the tridiagonal
    solve is LAPACK's dgtsv, written out)."""
    cfg = _cfg(geometry__L=4.0, loading__P_ext=P, loading__n_slip_events=2, loading__V=1e-4,
               loading__ramp_time=5.0, oned__n_nodes=61, output__interface_every=100)
    _same_run(cfg)


@pytest.mark.parametrize("opts", [dict(oned__pressure_profile="moment"),
                                  dict(oned__kick=0.05, oned__initial_stress="kinetic", friction__law="exponential")])
def test_compiled_loop_matches_python_loop_options(opts):
    """The same for the moment profile (p updated from F_T every step) and for kicked runs (the
    random kicks are applied by Python between kernel calls) with another law."""
    cfg = _cfg(geometry__L=4.0, loading__P_ext=0.012, loading__n_slip_events=2, loading__V=1e-4,
               loading__ramp_time=5.0, oned__n_nodes=61, output__interface_every=100, **opts)
    a = _same_run(cfg)
    if "oned__kick" in opts:
        assert len(a["kicks"]) > 10


@pytest.mark.parametrize("pl2,n_nodes,dt_max", [(0.3, 101, 0.05), (1.2, 81, 0.12)])
def test_compiled_loop_matches_python_loop_bit_for_bit(pl2, n_nodes, dt_max):
    """The pure sheet's fast path (kernel._solve_tri: the Newton residual, the law and the Jacobian
    formed inside dgtsv's elimination, the reactions of the stuck tail reduced to K u, the step
    matrix and right-hand side formed only on the moving rows) against the Python loop at two loads
    of the law study (L = 8, P_ext·L² = 0.3 and 1.2, the second at the study's larger Δt_max rule):
    every history column and every interface snapshot (slip, rate, τ, p, stuck) equal to the last
    bit, not only μ_M to 1e-10."""
    cfg = _cfg(geometry__L=8.0, loading__P_ext=pl2 / 64.0, loading__n_slip_events=2, loading__V=1e-4,
               loading__ramp_time=5.0, loading__U_max=2.0, oned__n_nodes=n_nodes, solver__dt_max=dt_max,
               output__interface_every=50)
    a = simulate(cfg, engine="numba")
    b = simulate(cfg, engine="python")
    assert a.summary["mu_M"] == b.summary["mu_M"] and len(a.summary["mu_M"]) == 2
    for k in b.history:
        assert np.array_equal(a.history[k], b.history[k], equal_nan=True), k
    for k in b.interface:
        assert a.interface[k].shape == b.interface[k].shape and a.interface[k].size > 0, k
        assert np.array_equal(a.interface[k], b.interface[k], equal_nan=True), k


def test_unknown_engine_refused():
    with pytest.raises(ValueError, match="engine"):
        simulate(_cfg(), engine="fortran")


# --------------------------------------------------------------------------- config and CLI
@pytest.mark.parametrize("raw,key", [
    ({"loading": {"P_ext": -1.0}}, "loading.P_ext"),
    ({"oned": {"n_nodes": 3}}, "oned.n_nodes"),
    ({"oned": {"pressure_profile": "cubic"}}, "oned.pressure_profile"),
    ({"oned": {"bogus": 1}}, "oned.bogus"),
    ({"friction": {"mu_K": 0.5}}, "friction.mu_K"),
    ({"mesh": {"element_size": 0.1}}, "[mesh]"),
    ({"geometry": {"L": 2000.0}}, "geometry.L"),
    # p(0) = P(1 - 6 F_T h/(P L^2)) turns tensile before F_T = mu_S F_N when 6 mu_S h/L >= 1, at any load
    ({"oned": {"pressure_profile": "moment"}, "geometry": {"L": 0.2, "h": 0.1}}, "oned.pressure_profile"),
])
def test_bad_config_refused_naming_key(raw, key):
    with pytest.raises(ConfigError) as e:
        validate(raw)
    assert key in str(e.value)
    assert "allowed" in str(e.value) or "known" in str(e.value)


def test_override_refused_before_compute(tmp_path):
    with pytest.raises(ConfigError, match="loading.V"):
        load_config(MODEL, ["loading.V=1.0"])
    cfg = load_config(MODEL, ["loading.P_ext=0.004"])
    assert cfg.loading.P_ext == 0.004 and validate(cfg.to_dict()) == cfg


def test_cli_smoke(tmp_path):
    from frictionfem.oned.cli import oned_command
    out = tmp_path / "run"
    oned_command(MODEL, ["geometry.L=1", "loading.n_slip_events=1", "oned.n_nodes=41", "loading.V=1e-4",
                         "loading.ramp_time=5"], out, False, True)
    for name in ("config.toml", "summary.json", "history.csv", "interface.npz", "plots/ratio_vs_U.png"):
        assert (out / name).is_file(), name
    s = json.loads((out / "summary.json").read_text())
    for k in ("mu_M", "mu_M_first", "mu_M_steady", "ell_c", "precursors", "n_slip_events", "F_N", "n_steps",
              "wall_time_s", "integrator", "ell_c_theory", "mu_M_theory", "mu_M_theory_bound",
              "mu_M_theory_bound_reason", "mu_M_linear_theory"):
        assert k in s, k
    assert s["n_slip_events"] == 1 and s["F_N"] == pytest.approx(0.006)
    assert 0.1 <= s["mu_M_first"] <= 0.38 + 1e-6
    cfg = tomllib.loads((out / "config.toml").read_text())
    assert cfg["geometry"]["L"] == 1.0 and cfg["oned"]["n_nodes"] == 41
    z = np.load(out / "interface.npz")
    for k in ("x", "t", "slip", "slip_rate", "tau", "p", "stuck"):
        assert k in z.files
    assert z["slip"].shape == (z["t"].size, 41)
    import typer
    with pytest.raises(typer.Exit):   # existing folder refused without --force
        oned_command(MODEL, ["loading.n_slip_events=1"], out, False, True)
