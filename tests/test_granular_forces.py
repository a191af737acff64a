"""Soft-sphere contact force schemes and binary impacts (frictionfem.granular), against closed forms.

Every reference value is an equation of Schäfer, Dippel & Wolf (1996) or a closed form derived from
the equations of motion (frictionfem/granular/theory.py, docs/granular_forces.md), never a number the
code produced.  Impacts start at contact; Gear 5th order at Δt = t_n/100 unless stated.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from frictionfem.cli import app
from frictionfem.granular import forces as F, theory as T
from frictionfem.granular.impact.config import ConfigError, load_config
from frictionfem.granular.impact.model import Grains, binary_impact, braking_efficiency, column_restitution, normal_sweep

G = Grains()                       # R = 3 mm, m = 1.48e-4 kg, spheres
M = G.m_eff
LIN = F.linear_from_restitution(0.87, 1e-5, M)
K_HERTZ = 9.0e7
MODEL = "models/cellulose_acetate.toml"


def _sin(psi):
    psi = np.asarray(psi, float)
    return psi / np.sqrt(1 + psi ** 2)


# ----------------------------------------------------------------------------- parameters of the paper
def test_linear_parameters_from_restitution_are_the_papers():
    """e_n = 0.87, t_n = 1e-5 s, m_eff = m/2 give the paper's k_n = 7.32e6 N/m, γ_n = 2.06 kg/s (eqs. 3-4)."""
    assert LIN.k == pytest.approx(7.32e6, rel=1e-3)
    assert LIN.gamma == pytest.approx(2.06, rel=1e-3)
    assert T.linear_restitution(LIN.k, LIN.gamma, M) == pytest.approx(0.87, rel=1e-12)
    assert T.linear_contact_time(LIN.k, LIN.gamma, M) == pytest.approx(1e-5, rel=1e-12)


def test_hertz_coefficient_and_the_papers_contact_time_at_100_m_per_s():
    """Eq. (7): the exact coefficient rounds to the printed 3.21; k̃_n = 9.0e7 N m^-3/2 gives the paper's
    t_n = 1.88e-5 s at 100 m/s (this fixes the exponent lost in the OCR)."""
    c = 2 * 1.25 ** 0.4 * math.sqrt(math.pi) * math.gamma(1.4) / math.gamma(0.9)
    assert T.HERTZ_TN_COEFF == pytest.approx(c, rel=1e-15)
    assert round(c, 2) == 3.22 and math.floor(c * 100) / 100 == 3.21
    assert T.hertz_contact_time(K_HERTZ, M, 100.0) == pytest.approx(1.88e-5, rel=3e-3)


# ----------------------------------------------------------------------------- normal laws
@pytest.mark.parametrize("v", [0.1, 1.0, 10.0])
def test_linear_spring_dashpot_matches_eqs_3_4_5(v):
    r = binary_impact(LIN, None, G, v, steps_per_tn=100)
    assert r.ended and r.dt == pytest.approx(math.pi * math.sqrt(M / LIN.k) / 100)
    assert r.e_n == pytest.approx(T.linear_restitution(LIN.k, LIN.gamma, M), rel=1e-4)
    assert r.t_n == pytest.approx(T.linear_contact_time(LIN.k, LIN.gamma, M), rel=1e-4)
    assert r.xi_max == pytest.approx(T.linear_max_overlap(LIN.k, LIN.gamma, M, v), rel=1e-4)
    assert r.xi_max < T.linear_max_overlap_bound(LIN.k, LIN.gamma, M, v)          # eq. (5), damped: strict
    el = F.linear(LIN.k, 0.0)
    r0 = binary_impact(el, None, G, v)
    assert r0.xi_max == pytest.approx(v * r0.t_n / math.pi, rel=1e-4)           # eq. (5), e_n = 1: equality
    assert r0.e_n == pytest.approx(1.0, abs=1e-6)


def test_hertz_is_elastic_and_its_contact_time_follows_eq_7():
    v = np.geomspace(0.1, 100.0, 7)
    res = normal_sweep(F.hertz_law(K_HERTZ), v, G)
    np.testing.assert_allclose(res["e_n"], 1.0, atol=1e-6)
    np.testing.assert_allclose(res["t_n"], T.hertz_contact_time(K_HERTZ, M, v), rtol=1e-3)
    np.testing.assert_allclose(res["xi_max"], T.hertz_max_overlap(K_HERTZ, M, v), rtol=1e-4)
    slope = np.polyfit(np.log(v), np.log(res["t_n"]), 1)[0]
    assert slope == pytest.approx(-0.2, abs=1e-3)                                # t_n ∝ v^-1/5, three decades


def test_kuwabara_kono_small_damping_exponent_and_prefactor():
    """Eq. (9) with small γ̃: 1 − e_n ∝ v^(1/5); the prefactor is the first-order energy loss along the
    Hertz trajectory (theory.kuwabara_kono_first_order).  The next order is relative O(1 − e_n) < 0.3 %."""
    v = np.geomspace(0.1, 100.0, 7)
    law = F.kuwabara_kono_law(K_HERTZ, 1.0)
    one = 1.0 - normal_sweep(law, v, G)["e_n"]
    assert np.polyfit(np.log(v), np.log(one), 1)[0] == pytest.approx(0.2, abs=0.01)
    first = np.array([T.kuwabara_kono_first_order(K_HERTZ, 1.0, M, x) for x in v])
    np.testing.assert_allclose(one / first, 1.0, atol=5e-3)


def test_hertz_linear_damping_restitution_grows_with_velocity():
    v = np.geomspace(0.1, 100.0, 9)
    e = normal_sweep(F.hertz_damped_law(K_HERTZ, 0.35), v, G)["e_n"]
    assert np.all(np.diff(e) > 0)
    weak = 1.0 - normal_sweep(F.hertz_damped_law(K_HERTZ, 0.01), v, G)["e_n"]   # small damping: 1 − e_n ∝ v^-1/5
    assert np.polyfit(np.log(v), np.log(weak), 1)[0] == pytest.approx(-0.2, abs=0.01)
    first = np.array([T.hertz_damped_first_order(K_HERTZ, 0.01, M, x) for x in v])
    np.testing.assert_allclose(weak / first, 1.0, atol=1e-2)


@pytest.mark.parametrize("k2_over_k1, S", [(1.5, 0.0), (4.0, 0.0), (1.0, 2e5)])
def test_walton_braun_restitution_is_sqrt_k1_over_k2(k2_over_k1, S):
    law = F.walton_braun_law(LIN.k, k2_over_k1 * LIN.k, S)
    for v in (0.1, 1.0, 10.0):
        r = binary_impact(law, None, G, v)
        k2e = k2_over_k1 * LIN.k + S * LIN.k * v * math.sqrt(M / LIN.k)         # k2 + S F_max
        assert r.e_n == pytest.approx(math.sqrt(LIN.k / k2e), rel=1e-6)
        if S:
            assert r.e_n == pytest.approx((S * v * math.sqrt(M / LIN.k) + 1) ** -0.5, rel=1e-6)
        # the force acts for a quarter period on each spring
        assert r.t_n == pytest.approx(0.5 * math.pi * (math.sqrt(M / LIN.k) + math.sqrt(M / k2e)), rel=1e-6)


def test_walton_braun_unloading_line():
    """Unloading from ξ_max: F = k₂(ξ − ξ₀) meets the loading line at ξ_max and the abscissa at ξ₀ = ξ_max(1 − k₁/k₂)."""
    k1, k2, xm = 2.0, 5.0, 1e-3
    law = F.walton_braun_law(k1, k2)
    xi0 = xm * (1 - k1 / k2)
    np.testing.assert_allclose(law.force([xm, 0.5 * (xm + xi0), xi0, 0.5 * xi0], xi_max=xm),
                               [k1 * xm, k2 * 0.5 * (xm - xi0), 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(law.force([0.5e-3, 2e-3]), [k1 * 0.5e-3, k1 * 2e-3])   # loading branch


def test_vectorised_laws_are_the_formulas():
    xi = np.array([[0.0, 1e-6], [2e-6, 4e-6]])
    xd = np.array([0.3, -0.1])
    np.testing.assert_allclose(F.hertz_law(K_HERTZ).force(xi), np.where(xi > 0, K_HERTZ * xi ** 1.5, 0.0))
    np.testing.assert_allclose(F.kuwabara_kono_law(K_HERTZ, 190.0).force(xi, xd),
                               np.where(xi > 0, K_HERTZ * xi ** 1.5 + 190.0 * np.sqrt(xi) * xd, 0.0))
    np.testing.assert_allclose(LIN.force(xi, xd), np.where(xi > 0, LIN.k * xi + LIN.gamma * xd, 0.0))
    clipped = F.linear(LIN.k, LIN.gamma, no_attraction=True)
    assert clipped.force(1e-9, -1.0) == 0.0 and LIN.force(1e-9, -1.0) < 0
    vs = np.array([-2.0, -1e-3, 0.0, 1e-3, 2.0])
    np.testing.assert_allclose(F.coulomb_law(0.25).force(vs, 4.0), -0.25 * 4.0 * np.sign(vs))
    np.testing.assert_allclose(F.viscous_law(3.0).force(vs), -3.0 * vs)
    np.testing.assert_allclose(F.coulomb_viscous_law(0.25, 3.0).force(vs, 1.0),
                               -np.minimum(3.0 * np.abs(vs), 0.25) * np.sign(vs))
    z = np.array([-3e-6, -1e-7, 1e-7, 3e-6])
    np.testing.assert_allclose(F.cundall_strack_law(1e5, 0.25).force(0.0, 1.0, z),
                               -np.minimum(1e5 * np.abs(z), 0.25) * np.sign(z))
    b = F.brilliantov_law(0.5, 1e-8)
    zz = np.array([0.25e-8, 0.75e-8, 1.25e-8, 2.75e-8])
    np.testing.assert_allclose(b.force(0.0, 2.0, zz), -0.5 * 2.0 * np.array([0.25, 0.75, 0.25, 0.75]), rtol=1e-9)
    np.testing.assert_allclose(b.force(0.0, 2.0, -zz), -b.force(0.0, 2.0, zz))        # odd saw-tooth
    assert F.walton_braun_stiffness(0.0, 0.0, 1.0, 0.25, 7.0, True) == 7.0             # k_s⁰ at the start
    assert F.walton_braun_stiffness(0.25, 0.0, 1.0, 0.25, 7.0, True) == 0.0            # 0 at the Coulomb limit
    assert F.walton_braun_stiffness(0.1, 0.0, 1.0, 0.25, 8.0, True) == pytest.approx(8.0 * 0.6 ** (1 / 3))


# ----------------------------------------------------------------------------- tangential laws
@pytest.mark.parametrize("inertia", ["sphere", "disk"])
@pytest.mark.parametrize("normal", ["linear", "walton_braun"])
def test_coulomb_sliding_branch_and_rolling_threshold(inertia, normal):
    """Impulse balance: ψ_f = max(0, ψ_i − ψ*), ψ* = μ(1 + mR²/I)∫|F_n|dt/(m_eff|v_n^i|) (theory.coulomb_threshold).
    ∫|F_n| dt/(m_eff v) = 1 + e_n for Walton–Braun (F_n ≥ 0); the linear dashpot turns attractive at the end
    (theory.linear_abs_normal_impulse).  v = 0.01 m/s keeps the rotation of n during the contact negligible."""
    g = Grains(inertia=inertia)
    mu = 0.25
    if normal == "linear":
        law, ratio = LIN, T.linear_abs_normal_impulse(LIN.k, LIN.gamma, M, 1.0) / M
    else:
        law, ratio = F.walton_braun_law(LIN.k, LIN.k / 0.87 ** 2), 1.87
    ps = T.coulomb_threshold(mu, ratio, inertia)
    psi = np.r_[np.linspace(0.05, 0.97 * ps, 6), np.linspace(1.03 * ps, 4.0, 6)]
    res = [binary_impact(law, F.coulomb_law(mu), g, 0.01, s) for s in _sin(psi)]
    psi_f = np.array([r.psi_f for r in res])
    np.testing.assert_allclose([r.psi_i for r in res], psi, rtol=1e-12)
    np.testing.assert_allclose(psi_f, np.maximum(0.0, psi - ps), atol=1e-4)
    sl = psi > ps
    a, b = np.polyfit(psi[sl], psi_f[sl], 1)
    assert a == pytest.approx(1.0, abs=1e-4)                  # sliding-branch slope
    assert -b / a == pytest.approx(ps, abs=1e-4)             # rolling threshold


def test_viscous_friction_gives_a_constant_tangential_restitution():
    tn = T.linear_contact_time(LIN.k, LIN.gamma, M)
    for gs in (1.0, 3.0):
        et = [binary_impact(LIN, F.viscous_law(gs), G, 0.01, s).e_t for s in _sin([0.2, 1.0, 3.0])]
        np.testing.assert_allclose(et, T.viscous_tangential_restitution(gs, tn, M), rtol=1e-4)


@pytest.mark.parametrize("ratio", [2.0 / 7.0, 1.0])
def test_cundall_strack_tangential_half_period_eq_18(ratio):
    """Stick only (μ large, e_n = 1): v_s = v_s^i cos(πt/t_s), so v_s first vanishes at t_s/2; t_s from eq. (18).
    With k_s/k_n = 2/7 and spheres, t_s = t_n (eq. 4) and v_s is reversed exactly: e_t = −1."""
    el = F.linear(LIN.k, 0.0)
    cs = F.cundall_strack_law(ratio * LIN.k, 1e3)
    r = binary_impact(el, cs, G, 0.01, _sin(0.3), record=True)
    t, vs = r.trajectory["t"], r.trajectory["vs"]
    i = np.where((vs[:-1] > 0) & (vs[1:] <= 0))[0][0]
    t_half = t[i] + (t[i + 1] - t[i]) * vs[i] / (vs[i] - vs[i + 1])
    ts = T.tangential_half_period(cs.k_s, M)
    assert 2 * t_half == pytest.approx(ts, rel=1e-4)
    tn = T.linear_contact_time(el.k, 0.0, M)
    assert r.t_n == pytest.approx(tn, rel=1e-4)
    if ratio == 2.0 / 7.0:
        assert ts == pytest.approx(tn, rel=1e-12)
        assert r.e_t == pytest.approx(-1.0, abs=1e-4)
    else:
        assert r.e_t == pytest.approx(math.cos(math.pi * tn / ts), abs=1e-4)


def test_cundall_strack_reverses_small_angle_impacts_with_the_papers_parameters():
    cs = F.cundall_strack_law(2.0 / 7.0 * LIN.k, 0.25)
    et = np.array([binary_impact(LIN, cs, G, 1.0, s).e_t for s in _sin([0.05, 0.3, 0.6, 0.9])])
    assert np.all(et < 0)
    assert binary_impact(LIN, cs, G, 1.0, _sin(3.0)).e_t > 0          # sliding at large ψ_i


# ----------------------------------------------------------------------------- conservation, integrators
@pytest.mark.parametrize("case", ["linear head-on", "linear oblique", "hertz oblique", "linear + stick spring"])
def test_kinetic_energy_is_conserved_without_dissipation(case):
    el = F.linear(LIN.k, 0.0)
    normal, tang, psi = {"linear head-on": (el, None, 0.0), "linear oblique": (el, None, 1.0),
                         "hertz oblique": (F.hertz_law(K_HERTZ), None, 1.0),
                         # t_s = t_n: the spring is relaxed (ζ = 0) when the contact ends
                         "linear + stick spring": (el, F.cundall_strack_law(2.0 / 7.0 * el.k, 1e3), 0.3)}[case]
    r = binary_impact(normal, tang, G, 1.0, _sin(psi))
    assert r.ended
    assert abs(r.energy_f / r.energy_i - 1.0) < 1e-6


def test_verlet_is_second_order_and_gear_is_far_more_accurate():
    en, tn = T.linear_restitution(LIN.k, LIN.gamma, M), T.linear_contact_time(LIN.k, LIN.gamma, M)
    ver = {s: binary_impact(LIN, None, G, 1.0, scheme="verlet", steps_per_tn=s) for s in (100, 200, 400)}
    t_err = {s: abs(r.t_n / tn - 1) for s, r in ver.items()}
    e_err = {s: abs(r.e_n / en - 1) for s, r in ver.items()}
    assert 3.5 < t_err[100] / t_err[200] < 4.5 and 3.5 < t_err[200] / t_err[400] < 4.5     # second order
    assert e_err[400] < e_err[100] / 10
    gear = binary_impact(LIN, None, G, 1.0, scheme="gear5", steps_per_tn=100)
    assert abs(gear.e_n / en - 1) < 1e-3 * e_err[100] and abs(gear.t_n / tn - 1) < 1e-3 * t_err[100]


def test_gear_and_verlet_agree_on_an_oblique_spring_impact():
    cs = F.walton_braun_tangential_law(2.0 / 3.0 * LIN.k, 0.25)
    a = binary_impact(LIN, cs, G, 1.0, 0.5, scheme="gear5", steps_per_tn=400)
    b = binary_impact(LIN, cs, G, 1.0, 0.5, scheme="verlet", steps_per_tn=400)
    assert a.psi_f == pytest.approx(b.psi_f, abs=2e-3) and a.e == pytest.approx(b.e, abs=1e-4)


# ----------------------------------------------------------------------------- generic problems
def test_detachment_limits():
    """N = 1 is a wall impact (eq. 3 with m_eff = m); a column is much less elastic than a binary impact when the
    grains arrive one by one (t₀ ≫ t_n) and more elastic in the detachment regime (t₀ ≪ t_n/N)."""
    e_wall = T.linear_restitution(LIN.k, LIN.gamma, G.mass)
    r = column_restitution(LIN, G, 1, 1.0, 1.0)
    # the column uses a plain fixed step (no contact-end location): first-order error ~ γ_n Δt/m = 7e-4
    assert r["ended"] and r["e_tot"] == pytest.approx(e_wall, abs=1e-3)
    slow = column_restitution(LIN, G, 10, 1.0, 10.0)
    fast = column_restitution(LIN, G, 10, 1.0, 1e-3)
    assert slow["ended"] and fast["ended"]
    assert slow["e_tot"] < 0.5 * 0.87 and fast["e_tot"] > 0.87


def test_brake_failure_regimes_and_scaling():
    g_deg = math.degrees(math.asin(0.999))
    mu = F.coulomb_law(0.25)
    hard = braking_efficiency(LIN, mu, G, 0.1, g_deg)
    assert hard == pytest.approx(T.hard_sphere_braking_efficiency(0.87, 0.25, g_deg), rel=5e-3)
    el = F.linear(LIN.k, 0.0)
    e1, e2 = (braking_efficiency(el, mu, G, v, g_deg) for v in (1000.0, 3000.0))
    assert math.log(e2 / e1) / math.log(3.0) == pytest.approx(-2.0, abs=0.02)       # Δv_z ∝ 1/v
    soft = F.linear_from_restitution(0.87, 1e-4, M)                                  # k_n/100, t_n × 10
    for v in (1.0, 30.0, 300.0):
        assert braking_efficiency(soft, mu, G, v / 10, g_deg) == pytest.approx(braking_efficiency(LIN, mu, G, v, g_deg),
                                                                                rel=1e-6)
    assert T.brake_failure_velocity(G.radius, g_deg, LIN.k, M) == pytest.approx(27.0, rel=0.01)   # the paper's 27 m/s


# ----------------------------------------------------------------------------- bad input
def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="stiffness"):
        F.linear(-1.0, 0.0)
    with pytest.raises(ValueError, match="stiffness"):
        F.hertz_law(0.0)
    for e in (0.0, -0.1, 1.2):
        with pytest.raises(ValueError, match=r"e_n must be in \(0, 1\]"):
            F.linear_from_restitution(e, 1e-5, M)
    with pytest.raises(ValueError, match="k2"):
        F.walton_braun_law(2.0, 1.0)
    with pytest.raises(ValueError, match="k_s"):
        F.cundall_strack_law(0.0, 0.25)
    with pytest.raises(ValueError, match="t_n/10"):
        binary_impact(LIN, None, G, 1.0, dt=1.1e-6)
    with pytest.raises(ValueError, match="steps_per_tn"):
        binary_impact(LIN, None, G, 1.0, steps_per_tn=5)
    with pytest.raises(ValueError, match="radius"):
        Grains(radius=-1.0)


@pytest.mark.parametrize("sets, key", [
    (["normal.k_n=-1", "normal.e_n=0.5"], "normal.k_n"),
    (["normal.e_n=1.2"], "normal.e_n"),
    (["normal.e_n=0"], "normal.e_n"),
    (["integration.steps_per_tn=5"], "integration.steps_per_tn"),
    (["integration.dt=5e-6"], "integration.dt"),
    (["normal.foo=1"], "normal.foo"),
    (["normal.k_n=1e6"], "normal.k_n"),
    (["impact.v_max=0.01"], "impact.v_max"),
    (["normal.law='walton_braun'", "normal.k2=1e5"], "normal.k2"),
])
def test_config_refuses_bad_values_naming_the_key(sets, key):
    with pytest.raises(ConfigError) as ei:
        load_config(MODEL, sets)
    assert key in str(ei.value)


def test_config_hertz_with_cundall_strack_needs_an_absolute_k_s():
    from frictionfem.granular.impact.config import validate
    with pytest.raises(ConfigError, match="tangential.k_s"):
        validate({"normal": {"law": "hertz"}, "tangential": {"law": "cundall_strack"}})
    cfg = validate({"normal": {"law": "hertz"}, "tangential": {"law": "cundall_strack", "k_s": 9.43e4}})
    assert cfg.tangential.k_s == 9.43e4
    # the model file carries the parameters of every law; switching the law from the command line works
    assert load_config(MODEL, ["normal.law='kuwabara_kono'"]).normal.gamma_kk == 190.0


# ----------------------------------------------------------------------------- the command
def test_impact_command_writes_a_run_folder(tmp_path):
    out = tmp_path / "imp"
    res = CliRunner().invoke(app, ["impact", MODEL, "--set", "impact.n_v=4", "--set", "impact.n_angles=6",
                                   "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    for f in ("config.toml", "normal_impacts.csv", "oblique_impacts.csv", "plots/en_vs_v.png",
              "plots/psi_f_vs_psi_i.png", "plots/e_vs_sin_gamma.png", "summary.json"):
        assert (out / f).stat().st_size > 0, f
    s = json.loads((out / "summary.json").read_text())
    assert s["e_n_max_rel_error_vs_closed_form"] < 1e-4 and s["t_n_max_rel_error_vs_closed_form"] < 1e-4
    assert s["coulomb_threshold_closed_form"] == pytest.approx(
        T.coulomb_threshold(0.25, T.linear_abs_normal_impulse(LIN.k, LIN.gamma, M, 1.0) / M))
    assert "rolling threshold" in res.output
    bad = CliRunner().invoke(app, ["impact", MODEL, "--set", "normal.e_n=2", "--out", str(tmp_path / "no")])
    assert bad.exit_code == 2 and "normal.e_n" in bad.output and not (tmp_path / "no").exists()
