"""The sheared granular layer (frictionfem.granular.shear, .events, .shear_cli): collisions against the
force-scheme module, momentum balance, the stick-slip/steady-sliding transition, the power-law fitter,
determinism, the config and the command.

References are closed forms, conservation laws, the independent binary-impact integrator (frictionfem.granular.integrators)
(Gear 5th order with located contact ends) or synthetic data of known law — never numbers this engine
produced.  Tiny cells (60 grains) keep the whole file well under a minute.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from frictionfem.granular import events as E
from frictionfem.granular.shear import model as S
from frictionfem.granular.impact.model import Grains, binary_impact
from frictionfem.granular.shear.cli import shear_command
from frictionfem.granular.shear.run import analyse, simulate
from frictionfem.granular.shear.config import ConfigError, describe, load_config, validate

R, M = 0.5, 1.0                       # disk radius and mass of the collision tests


# ----------------------------------------------------------------------------- collisions
def _release(law, xi, xid):
    """> 0 while the contact carries force: the force-scheme module's criterion (
    integrators._release): ξ, or the unclipped force once the grains separate (no attraction)."""
    if xid >= 0 or xi <= 0:
        return xi
    if law.name == "linear":
        f = law.k * xi + law.gamma * xid
    else:
        f = law.k * xi ** 1.5 + law.gamma * math.sqrt(xi) * xid
    return min(f, xi)


def _collide(laws, sin_g, steps_per_tc, wall=False, v=0.1):
    """One impact in the engine, stepped one step at a time: returns (e_n, ψ_f, t_n) with the end located
    by linear interpolation of the release function between steps, and the pair's NormalLaw and m_eff.

    Two equal free disks (relative velocity v at angle γ), or a free disk falling onto a glued
    bottom-wall disk of the same radius (its partner is immovable: m_eff = m)."""
    cg = math.sqrt(1.0 - sin_g ** 2)
    if wall:      # n points from the free grain (index 0) down to the wall grain; s = (n_y, -n_x) = (-1, 0)
        cell = S.Cell(100.0, np.array([10.0, 10.0]), np.array([5.0 + 2 * R, 5.0]), np.array([R, R]),
                      np.array([M, M]), 1, 1, vx=np.array([v * sin_g, 0.0]), vy=np.array([-v * cg, 0.0]))
        meff = M
    else:         # n = (1, 0), s = (0, -1): v_s = +v sin γ as in impact.binary_impact
        vrel = v * np.array([-cg, -sin_g])
        cell = S.Cell(100.0, np.array([10.0, 10.0 + 2 * R]), np.array([5.0, 5.0]), np.array([R, R]),
                      np.array([M, M]), 2, 0, vx=np.array([-0.5 * vrel[0], 0.5 * vrel[0]]),
                      vy=np.array([-0.5 * vrel[1], 0.5 * vrel[1]]))
        meff = M / 2
    law = laws.normal_law_for_pair(meff, R, R)
    sim = S.Simulation(cell, laws, S.contact_time(laws, meff, R / 2) / steps_per_tc, skin=0.05)
    c = sim.cell

    def state():
        d = np.array([c.x[1] - c.x[0], c.y[1] - c.y[0]])
        dist = math.hypot(*d)
        n = d / dist
        s = np.array([n[1], -n[0]])
        vr = np.array([c.vx[1] - c.vx[0], c.vy[1] - c.vy[0]])
        return _release(law, 2 * R - dist, -(vr @ n)), vr @ n, vr @ s + R * (c.w[0] + c.w[1])

    prev = state()
    for k in range(20 * steps_per_tc):
        sim.run(1, 10 ** 9)
        cur = state()
        if k > 2 and cur[0] <= 0:
            break
        prev = cur
    else:
        raise AssertionError("the contact did not end")
    u = prev[0] / (prev[0] - cur[0])
    vn = prev[1] + u * (cur[1] - prev[1])
    vs = prev[2] + u * (cur[2] - prev[2])
    return np.array([vn / (v * cg), vs / (v * cg), (k + u) * sim.dt]), law, meff


@pytest.mark.parametrize("wall", [False, True], ids=["two grains", "grain on wall"])
@pytest.mark.parametrize("sin_g", [0.0, 0.3, 0.8])
def test_collisions_reproduce_the_binary_impacts_of_the_force_scheme_module(wall, sin_g):
    """Linear spring-dashpot (e_n = 0.7 for every pair) + Cundall–Strack (μ = 0.3, k_s = k_n/3, capped), disks.

    The engine's fixed-step Verlet misses part of the dashpot force that jumps on at contact: a first-order
    error of at most β·Δt in e_n (β = γ_n/2m_eff); at Δt = t_c/200 and t_c/400 it must be within that bound,
    halve with Δt, and the Richardson extrapolation 2r(Δt/2) − r(Δt) must meet the reference to O(Δt²).
    Reference: impact.binary_impact (Gear 5th order, contact end located by bisection) for the same law of
    the pair; a grain on a glued wall grain is the binary impact of two grains of twice the mass."""
    laws = S.make_laws(k_n=1.0, e_n=0.7, mu=0.3)
    r1, law, meff = _collide(laws, sin_g, 200, wall)
    r2, _, _ = _collide(laws, sin_g, 400, wall)
    ref = binary_impact(law, laws.tangential, Grains(R, 2 * meff, "disk"), 0.1, sin_g)
    want = np.array([ref.e_n, ref.psi_f, ref.t_n])
    dt2 = S.contact_time(laws, meff, R / 2) / 400
    beta = law.gamma / (2 * meff)
    assert abs(r2[0] - ref.e_n) <= beta * dt2                     # first-order onset bound
    assert abs(r2[0] - ref.e_n) == pytest.approx(0.5 * abs(r1[0] - ref.e_n), rel=0.05)   # first order
    rich = 2 * r2 - r1
    h2 = (math.pi / 200) ** 2                                    # O(Δt²) remainder, Δt/t_c = 1/200
    assert abs(rich[0] - want[0]) < h2
    assert abs(rich[1] - want[1]) < h2
    assert abs(rich[2] / want[2] - 1) < h2
    assert ref.e_n == pytest.approx(0.7, abs=0.03)              # clipped attraction: e_n a little above 0.7


@pytest.mark.parametrize("sin_g", [0.0, 0.5])
def test_hertzian_collision_matches_the_binary_impact(sin_g):
    """Kuwabara–Kono (viscoelastic Hertz, eq. 9): the damping ξ^½ξ̇ vanishes at contact, so there is no onset
    error; at Δt = t_c/200 the engine meets the reference to (Δt/t_c)² ≈ 2.5e-5·π² in e_n, ψ_f and t_n."""
    laws = S.make_laws(normal="kuwabara_kono", k_n=1.0, damping=0.2, mu=0.3)
    r, law, meff = _collide(laws, sin_g, 200)
    ref = binary_impact(law, laws.tangential, Grains(R, 2 * meff, "disk"), 0.1, sin_g)
    h2 = (math.pi / 200) ** 2
    assert abs(r[0] - ref.e_n) < h2
    assert abs(r[1] - ref.psi_f) < h2
    assert abs(r[2] / ref.t_n - 1) < h2
    assert ref.e_n < 1.0


def test_engine_uses_the_force_scheme_laws():
    """The per-pair law of the engine is the force-scheme module's: the linear damping inverts eqs. (3)-(4)
    to the configured e_n for any reduced mass."""
    from frictionfem.granular import theory as T
    laws = S.make_laws(k_n=2.0, e_n=0.6, mu=0.4, no_attraction=False)
    for meff in (0.01, 0.3, 4.0):
        law = laws.normal_law_for_pair(meff, 0.3, 0.7)
        assert T.linear_restitution(law.k, law.gamma, meff) == pytest.approx(0.6, rel=1e-12)
    assert laws.tangential.name == "cundall_strack" and laws.tangential.cap_spring
    assert laws.tangential.k_s == pytest.approx(2.0 / 3.0)


# ----------------------------------------------------------------------------- the cell
def _cfg(k, v, t_shear, t_transient, seed=1, **extra):
    raw = {"grains": {"n": 60, "seed": seed}, "cell": {"Lx": 10.0}, "plate": {"W": 0.1, "k": k, "v": v},
           "run": {"t_pack": 1000.0, "t_shear": t_shear, "t_transient": t_transient,
                   "sample_dt": min(1.0, 0.05 / v)},
           "events": {"threshold": 1e-2}}
    for key, val in extra.items():
        s, kk = key.split("__")
        raw.setdefault(s, {})[kk] = val
    return validate(raw)


def _run(cfg):
    res = simulate(cfg)
    return res, analyse(res["shear"], cfg, res["cell"].plate_mass)


def test_momentum_balance_bottom_wall_force_equals_spring_force_in_steady_shear():
    """Steady sliding (k = 0.1, v = 0.03: the plate never stops): the time average of the horizontal force
    on the bottom wall equals that of the spring within 2 % (they differ by the change of the total
    momentum over the window divided by its length)."""
    res, an = _run(_cfg(0.1, 0.03, 4000.0, 1000.0))
    assert an["stick_fraction"] == 0.0
    mb = an["momentum_balance"]
    assert mb["relative_difference"] < 0.02
    assert mb["F_bottom_y_mean"] == pytest.approx(-0.1, rel=0.02)     # the wall carries the load W


def test_impulse_identity_of_the_verlet_scheme():
    """Exact discrete momentum balance: with velocity Verlet, P_N − P_0 = Δt[Σ_{n=1..N} E_n − (E_N − E_0)/2]
    for the total x-momentum of grains and plate, E = spring force − force on the bottom wall (every
    internal force cancels pairwise).  Checks Newton's third law in the pair loop and the plate coupling."""
    from frictionfem.granular.shear.run import cell_from_config
    from frictionfem.granular.shear.config import laws_from_config
    cfg = _cfg(0.03, 0.1, 1000.0, 0.0)
    cell, laws = cell_from_config(cfg), laws_from_config(cfg)
    sim = S.Simulation(cell, laws, S.min_contact_time(cell, laws) / 20)
    S.pack_cell(sim, 500.0)
    sim.set_drive(v=0.1)
    sim.run(3000, 1000)

    def P():
        f = slice(0, cell.n_free)
        return float(np.sum(cell.m[f] * cell.vx[f]) + sim.pp[0] * cell.plate[2])

    r0 = sim.run(1, 1)
    E0 = r0["F_spring_mean"][0] - r0["F_bottom_x_mean"][0]
    p0 = P()
    rec = sim.run(4000, 1)
    p1 = P()
    En = rec["F_spring_mean"] - rec["F_bottom_x_mean"]
    lhs = p1 - p0
    rhs = sim.dt * (En.sum() - 0.5 * (En[-1] - E0))
    assert abs(lhs) > 1e-3                                      # the momentum does change
    assert lhs == pytest.approx(rhs, rel=1e-9, abs=1e-12)


def test_stick_slip_at_soft_spring_and_slow_drive_steady_sliding_at_fast_drive():
    """The spring-block picture (docs/granular_shear.md): stick-slip needs a soft spring and a slow drive.

    * k = 0.003, v = 1e-3: stick-slip — the plate rests (|V| < 0.1 v for longer than a quarter of the
      plate–spring period) for much of the time and slip events end those sticks;
    * k = 0.003, v = 0.3 (several times the inertial bound v_c = (F_s − F_k)/(kM)^½ ≈ 0.04–0.1 of this
      cell): steady sliding — the plate never stops, no slip event ends a stick (the force still
      fluctuates: drops are found, but none from rest);
    * k = 1, v = 1e-3: a stiff spring suppresses the plate's stick-slip — it never rests — although the
      force now shows many drops (the layer's internal avalanches, transmitted by the stiff spring).
      The wording "k large and v small → stick-slip" holds only for those force drops.
    """
    _, slow = _run(_cfg(0.003, 1e-3, 20000.0, 2000.0))
    assert slow["stick_fraction"] > 0.3
    stick = slow["events"]["from_stick"]
    assert stick.sum() >= 2
    assert np.all(slow["events"]["dF"][stick] >= 0.1 * 0.1)       # slips of at least 10 % of W
    _, fast = _run(_cfg(0.003, 0.3, 3000.0, 1000.0))
    assert fast["stick_fraction"] == 0.0
    assert fast["events"]["from_stick"].sum() == 0
    _, stiff = _run(_cfg(1.0, 1e-3, 10000.0, 2000.0))
    assert stiff["stick_fraction"] < 0.05
    assert stiff["events"]["from_stick"].sum() == 0
    assert stiff["events"]["dF"].size > 10


def test_same_seed_same_result_bit_for_bit_and_independent_of_chunking():
    cfg = _cfg(0.01, 1e-2, 600.0, 0.0, run__t_pack=300.0)
    a, b = simulate(cfg), simulate(cfg)
    for key in S.REC_FIELDS:
        assert np.array_equal(a["shear"][key], b["shear"][key]), key
    assert np.array_equal(a["cell"].x, b["cell"].x) and np.array_equal(a["cell"].w, b["cell"].w)
    c = simulate(_cfg(0.01, 1e-2, 600.0, 0.0, run__t_pack=300.0, grains__seed=2))
    assert not np.array_equal(a["shear"]["F_spring"], c["shear"]["F_spring"])
    # the chunks the run is cut into (progress updates) do not change a bit
    from frictionfem.granular.shear.run import cell_from_config
    from frictionfem.granular.shear.config import laws_from_config
    out = []
    for chunk in (5000, 137):
        cell = cell_from_config(cfg)
        laws = laws_from_config(cfg)
        sim = S.Simulation(cell, laws, S.min_contact_time(cell, laws) / 20)
        out.append((sim.run(3000, 10, chunk=chunk), cell))
    for key in S.REC_FIELDS:
        assert np.array_equal(out[0][0][key], out[1][0][key]), key
    assert np.array_equal(out[0][1].y, out[1][1].y)


def test_cell_construction():
    """Walls of touching glued grains spanning the periodic length, no initial overlaps, masses ρπd²/4."""
    rng = np.random.default_rng(3)
    d = S.sample_diameters(80, "power_law", 0.5, 2.0, 1.0, 3.0, rng)
    assert d.min() >= 0.5 and d.max() <= 2.0
    cell = S.build_cell(80, 12.0, d, 1.0, 0.0, rng)
    nb = cell.n_bottom
    assert nb == 12 and cell.n_plate == 12
    xb = np.sort(cell.x[cell.n_free:cell.n_free + nb])
    np.testing.assert_allclose(np.diff(xb), 1.0)
    np.testing.assert_allclose(cell.m, 4 / math.pi * math.pi * cell.r ** 2)
    dx = cell.x[:, None] - cell.x[None, :]
    dx -= cell.Lx * np.round(dx / cell.Lx)
    dist = np.hypot(dx, cell.y[:, None] - cell.y[None, :])
    gap = dist - (cell.r[:, None] + cell.r[None, :])
    np.fill_diagonal(gap, 1.0)
    f = slice(0, cell.n_free)
    assert gap[f].min() > -1e-12
    # power law n(D) ∝ D^-3 on [0.5, 2]: median D = (0.5^-2 - (0.5^-2 - 2^-2)/2)^(-1/2)
    big = S.sample_diameters(200000, "power_law", 0.5, 2.0, 1.0, 3.0, np.random.default_rng(0))
    assert np.median(big) == pytest.approx((4 - (4 - 0.25) / 2) ** -0.5, rel=5e-3)


# ----------------------------------------------------------------------------- events and fits
@pytest.mark.parametrize("beta", [1.2, 1.5, 2.0])
def test_ml_fitter_recovers_the_exponent_of_synthetic_power_laws(beta):
    """β′ of 2000 samples of P(S) ∝ S^-β′ recovered within 0.05 (and within 3 σ of its own error), without
    upper cutoff (closed-form estimator) and truncated at 100 s_min (numerical likelihood)."""
    x = E.power_law_sample(2000, beta, 0.01, rng=11)
    f = E.fit_power_law(x, 0.01)
    assert abs(f["beta"] - beta) < 0.05 and abs(f["beta"] - beta) < 3 * f["err"]
    assert f["err"] == pytest.approx((f["beta"] - 1) / math.sqrt(2000))
    xt = E.power_law_sample(2000, beta, 0.01, 1.0, rng=12)
    ft = E.fit_power_law(xt, 0.01, 1.0)
    assert abs(ft["beta"] - beta) < 0.05 and abs(ft["beta"] - beta) < 3 * ft["err"]


def test_ml_fitter_error_is_the_scatter_and_auto_cutoff_finds_the_tail():
    rng = np.random.default_rng(5)
    fits = [E.fit_power_law(E.power_law_sample(200, 1.5, 1.0, rng=rng), 1.0) for _ in range(300)]
    b = np.array([f["beta"] for f in fits])
    assert b.std() == pytest.approx(np.mean([f["err"] for f in fits]), rel=0.15)
    assert b.mean() == pytest.approx(1.5 + 0.5 / 199, abs=0.01)          # E[β̂] = 1 + (β−1) n/(n−1)
    # a power-law tail (β = 1.5, S ≥ 1) above a uniform bulk on [0.05, 1): the KS choice of s_min finds it
    tail = E.power_law_sample(3000, 1.5, 1.0, rng=6)
    bulk = rng.uniform(0.05, 1.0, 3000)
    f = E.fit_power_law(np.r_[tail, bulk], "auto", min_tail=50)
    assert f["s_min"] == pytest.approx(1.0, rel=0.3)
    assert abs(f["beta"] - 1.5) < 0.05


@pytest.mark.parametrize("s_max", [None, 30.0])
def test_bootstrap_interval_of_beta_covers_the_true_exponent_at_its_level(s_max):
    """Coverage against the exact law: 95 % bootstrap intervals from 200 independent samples of 60 events
    drawn from P(S) ∝ S^-1.5 must contain 1.5 in 88–99 % of the cases (binomial sd 1.5 %).  An interval
    from the wrong spread (e.g. err/√n) or from a biased refit misses this."""
    rng = np.random.default_rng(7)
    hits, width = 0, []
    reps = 200 if s_max is None else 60
    for _ in range(reps):
        S = np.concatenate([E.power_law_sample(60, 1.5, 1.0, s_max, rng), rng.random(20) * 0.99 + 0.005])
        f = E.bootstrap_power_law(S, 1.0, s_max, n_boot=400 if s_max is None else 150, seed=int(rng.integers(1 << 30)))
        assert f["n"] == 60 and f["n_boot_ok"] == f["n_boot"]
        lo, hi = f["ci"]
        assert lo < f["beta"] < hi
        hits += lo <= 1.5 <= hi
        width.append(hi - lo)
    cover = hits / reps
    assert (0.88 if s_max is None else 0.85) <= cover <= 0.99, cover
    # the width agrees with the asymptotic error 2·1.96·(β−1)/√n (untruncated)
    if s_max is None:
        assert np.median(width) == pytest.approx(2 * 1.96 * 0.5 / math.sqrt(60), rel=0.15)


def test_exact_interval_of_beta_covers_at_its_level_on_short_tails():
    """The χ² interval (2(β−1)Σ ln(S/s_min) ~ χ²(2n)) is exact: 95 % coverage at n = 10 over 1000 samples
    (binomial sd 0.7 %), where the percentile bootstrap covers about 85 %."""
    rng = np.random.default_rng(11)
    hits = 0
    for _ in range(1000):
        f = E.bootstrap_power_law(E.power_law_sample(10, 1.5, 1.0, None, rng), 1.0, n_boot=1, min_tail=10)
        hits += f["ci_exact"][0] <= 1.5 <= f["ci_exact"][1]
    assert 0.93 <= hits / 1000 <= 0.97


def test_bootstrap_refuses_bad_arguments_and_too_short_tails():
    S = E.power_law_sample(30, 1.5, 1.0, None, 1)
    with pytest.raises(ValueError, match="level"):
        E.bootstrap_power_law(S, 1.0, level=1.0)
    with pytest.raises(ValueError, match="n_boot"):
        E.bootstrap_power_law(S, 1.0, n_boot=0)
    with pytest.raises(ValueError, match="min_tail"):
        E.bootstrap_power_law(S, 1.0, min_tail=40)


def test_event_detection_on_a_sawtooth_with_noise_below_threshold():
    """Linear loading at rate 1 for 10 time units, instantaneous drops of known sizes, plus a ±0.004
    ripple: with δ = 0.05 the events are exactly the drops; the plate slip is ΔF/k for X = vt − F/k."""
    t = np.linspace(0.0, 60.0, 60001)
    drops = [0.5, 2.0, 1.0, 4.0, 0.3]
    F = np.empty_like(t)
    base, k, v = 1.0, 2.0, 1.0
    for j in range(6):
        sel = (t >= 10 * j) & (t < 10 * (j + 1))
        F[sel] = base + (t[sel] - 10 * j) * 0.5
        if j < 5:
            base = base + 5.0 - drops[j]
    F[-1] = F[-2]
    F = F + 0.004 * np.sin(t * 37.0)
    X = v * t - F / k
    ev = E.find_events(t, F, X, threshold=0.05)
    np.testing.assert_allclose(ev["dF"], drops, atol=0.01)
    np.testing.assert_allclose(ev["dX"], np.array(drops) / k, atol=0.01)
    np.testing.assert_allclose(ev["t_start"], [10, 20, 30, 40, 50], atol=0.01)
    av = E.friction_averages(t, F, ev)
    peaks = [1.0 + 5.0 * (j + 1) - sum(drops[:j]) for j in range(5)]
    np.testing.assert_allclose(ev["F_max"], peaks, atol=0.01)
    assert av["F_max_mean"] == pytest.approx(np.mean(peaks), abs=0.01)
    means = [1.0 + 5.0 * j - sum(drops[:j]) + 2.5 for j in range(6)]      # cycle means, trapezoid
    assert av["F_mean"] == pytest.approx(np.mean(means), abs=0.01)
    assert E.find_events(t, 0.004 * np.sin(t * 37.0), None, 0.05)["dF"].size == 0      # ripple alone


def test_log_binned_pdf_is_normalised_and_follows_the_density():
    x = E.power_law_sample(20000, 1.5, 0.01, 10.0, rng=8)
    p = E.log_binned_pdf(x, 15)
    assert np.sum(p["density"] * np.diff(p["edges"])) == pytest.approx(1.0, rel=1e-12)
    g = 1 - 1.5
    Z = (10.0 ** g - 0.01 ** g) / g
    exact = np.array([(b ** g - a ** g) / g / Z / (b - a) for a, b in zip(p["edges"][:-1], p["edges"][1:])])
    assert np.all(np.abs(p["density"] - exact) < 4 * p["err"] + 1e-12)


# ----------------------------------------------------------------------------- config and command
def test_config_refuses_unknown_keys_and_out_of_range_values_naming_them():
    with pytest.raises(ConfigError, match=r"unknown key plate\.K"):
        validate({"plate": {"K": 1.0}})
    with pytest.raises(ConfigError, match=r"plate\.k = -1\.0 is out of range; allowed: 0 < k"):
        validate({"plate": {"k": -1.0}})
    with pytest.raises(ConfigError, match=r"run\.steps_per_tc = 5 is out of range; allowed: 10 <= steps_per_tc"):
        validate({"run": {"steps_per_tc": 5}})
    with pytest.raises(ConfigError, match=r"grains\.d_max = 0\.3 is out of range; allowed: d_max > grains\.d_min"):
        validate({"grains": {"d_max": 0.3}})
    with pytest.raises(ConfigError, match=r"unknown section \[plates\]"):
        validate({"plates": {}})
    with pytest.raises(ConfigError, match=r"contact\.tangential = 'coulomb' is not allowed"):
        validate({"contact": {"tangential": "coulomb"}})
    table = describe()
    assert "`plate.W`" in table and "`events.threshold`" in table
    cfg = load_config("models/granular_shear.toml")
    assert cfg.grains.distribution == "power_law"


@pytest.mark.slow
def test_shear_command_through_typer_writes_the_run_folder(tmp_path):
    app = typer.Typer()
    app.command()(shear_command)
    model = tmp_path / "m.toml"
    model.write_text('[meta]\nname = "tiny"\n[grains]\nn = 40\n[cell]\nLx = 8.0\n[plate]\nW = 0.1\nk = 0.01\n'
                     'v = 0.01\n[run]\nt_pack = 300.0\nt_shear = 1500.0\nt_transient = 200.0\n')
    out = tmp_path / "run"
    runner = CliRunner()
    r = runner.invoke(app, [str(model), "--out", str(out), "--quiet", "--set", "events.threshold=1e-3"])
    assert r.exit_code == 0, r.output
    for name in ("config.toml", "series.csv", "events.csv", "summary.json", "plots/friction.png", "plots/pdf.png"):
        assert (out / name).is_file(), name
    s = json.loads((out / "summary.json").read_text())
    assert s["n_free"] == 40 and s["threshold"] == pytest.approx(1e-4)
    assert "threshold = 0.001" in (out / "config.toml").read_text()
    series = np.genfromtxt(out / "series.csv", delimiter=",", names=True)
    np.testing.assert_allclose(series["F_spring"], 0.01 * (series["drive"] - series["X"]), rtol=1e-9, atol=1e-15)
    # a non-empty folder is refused without --force; a bad key is refused before anything runs
    r = runner.invoke(app, [str(model), "--out", str(out), "--quiet"])
    assert r.exit_code == 2 and "already exists" in r.output
    r = runner.invoke(app, [str(model), "--out", str(tmp_path / "bad"), "--set", "plate.v=-1"])
    assert r.exit_code == 2 and "plate.v" in r.output and not (tmp_path / "bad").exists()


# ----------------------------------------------------------------------------- the parallel engine
def _random_packing(n=400, seed=7, Lx=16.0, phi=0.9):
    """Disks (d = 0.5-1.2) at random in a periodic strip at area fraction phi (many overlaps, some deep),
    random velocities and spins: a state with contacts of every kind for the force tests."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.5, 1.2, n)
    H = float(np.sum(np.pi * d ** 2 / 4)) / (phi * Lx)
    x, y = rng.random(n) * Lx, rng.random(n) * H
    m = 4 / math.pi * np.pi * d ** 2 / 4
    return S.Cell(Lx, x, y, 0.5 * d, m, n, 0, vx=0.1 * rng.standard_normal(n), vy=0.1 * rng.standard_normal(n),
                  w=0.1 * rng.standard_normal(n))


def _pair_forces_both(cell, laws, sim, rng):
    """(serial, parallel 1 thread, parallel 2 threads) contact forces of the state of ``sim``, with random
    tangential springs ζ in the histories (some beyond the Coulomb cap)."""
    import numba
    from frictionfem.granular.shear import parallel as SP
    sim.hist[:, 1] = 2.0 * rng.standard_normal(sim.hist.shape[0]) * 0.05
    c = cell
    ax, ay, aw = np.zeros(c.N), np.zeros(c.N), np.zeros(c.N)
    fx, fy = S._initial_forces(c.x, c.y, c.vx, c.vy, c.w, ax, ay, aw, c.r, sim.inv_m, sim.inv_I, c.n_free, c.n_bottom,
                               sim.start, sim.nbr, sim.hist, sim.ncode, sim.npar, sim.gcoef, sim.tcode, sim.tpar, c.Lx,
                               0.0)
    ref = (fx, fy, aw)                             # (the serial loop gives the torques as aw = tq/I)
    out = []
    for nt in (1, 2):
        nt = min(nt, numba.config.NUMBA_NUM_THREADS)
        numba.set_num_threads(nt)
        px, py, tq = SP.pair_forces(nt, c.x, c.y, c.vx, c.vy, c.w, c.r, sim.inv_m, c.n_free, c.n_bottom, sim.start,
                                    sim.nbr, sim.hist, sim.ncode, sim.npar, sim.gcoef, sim.tcode, sim.tpar, c.Lx)
        out.append((px, py, tq * sim.inv_I))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return ref, out


@pytest.mark.parametrize("normal", ["linear", "kuwabara_kono"])
def test_parallel_pair_forces_equal_the_serial_loop_on_a_random_packing(normal):
    """The parallel passes (pair pass + per-grain gather, 1 and 2 threads) give the serial loop's forces and
    torques on a dense random packing: to 1e-12 relative (the requirement), and in fact bit for bit (each
    grain's force is the same sum in the same order).  The packing has a few thousand contacts."""
    cell = _random_packing()
    laws = S.make_laws(normal=normal, k_n=1.0, e_n=0.5, damping=0.2, mu=0.5)
    sim = S.Simulation(cell, laws, 0.01)
    ref, out = _pair_forces_both(cell, laws, sim, np.random.default_rng(3))
    n_contacts = int(np.sum(np.abs(ref[0]) > 0))
    assert n_contacts > 300
    for got in out:
        for a, b in zip(got, ref):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * float(np.max(np.abs(b))))
            assert np.array_equal(a, b)


def test_parallel_engine_conserves_momentum_in_a_closed_periodic_box():
    """No walls, no plate, no gravity, periodic in x: the contact forces (serial loop, parallel passes on 1
    and 2 threads) sum to zero to round-off, and the total momentum of the grains stays what it was over 150
    steps of the parallel engine, to round-off of the sum of |m v|, while the packing relaxes (the momentum
    of single grains changes by O(1)).  (The run on one thread: the thread count does not change a bit,
    see the next test, and two threads on a busy machine wait for each other at every step.)"""
    cell = _random_packing(300, seed=11, phi=0.85)
    laws = S.make_laws(k_n=1.0, e_n=0.5, mu=0.5)
    dt = S.min_contact_time(cell, laws) / 20
    sim = S.Simulation(cell, laws, dt, engine="parallel", threads=1)
    ref, out = _pair_forces_both(cell, laws, sim, np.random.default_rng(5))
    for fx, fy, _ in (ref, *out):
        tot = float(np.sum(np.abs(fx)) + np.sum(np.abs(fy)))
        assert tot > 1.0
        assert abs(float(np.sum(fx))) < 1e-13 * tot and abs(float(np.sum(fy))) < 1e-13 * tot
    sim.hist[:] = 0.0
    m = cell.m

    def momentum():
        return np.array([np.sum(m * cell.vx), np.sum(m * cell.vy)]), float(np.sum(m * np.hypot(cell.vx, cell.vy)))

    p0, s0 = momentum()
    v0 = cell.vx.copy()
    sim.run(150, 50)
    p1, s1 = momentum()
    assert np.max(np.abs(m * (cell.vx - v0))) > 0.05 * np.max(m * np.abs(v0))       # the grains did collide
    assert np.all(np.abs(p1 - p0) < 1e-12 * max(s0, s1))
    assert sim.n_rebuilds > 0


@pytest.mark.parametrize("n,Lx,skin,normal,tangential", [(60, 10.0, 0.02, "linear", "cundall_strack"),
                                                          (400, 24.0, 0.05, "linear", "cundall_strack"),
                                                          (60, 10.0, 0.02, "kuwabara_kono", "walton_braun")])
def test_parallel_engine_runs_the_serial_engines_trajectory_bit_for_bit(n, Lx, skin, normal, tangential):
    """Shear cell, packing then driven shear with list rebuilds every few steps (small skin): the parallel
    engine on 1 and 2 threads (the latter cut into other chunks) records the same series and ends in the
    same state as the serial engine, bit for bit — with the default laws (which the parallel pair pass
    writes out instead of calling the force-scheme dispatchers) and with others (which it calls).  (Few
    steps: two threads on a busy machine wait for each other at every step.)"""
    from frictionfem.granular.shear.run import cell_from_config
    from frictionfem.granular.shear.config import laws_from_config
    cfg = _cfg(0.01, 1e-2, 100.0, 0.0, grains__n=n, cell__Lx=Lx, run__skin=skin, cell__fill_fraction=0.7,
               plate__W=0.5, contact__normal=normal, contact__tangential=tangential)
    cell, laws = cell_from_config(cfg), laws_from_config(cfg)
    base = S.Simulation(cell, laws, S.min_contact_time(cell, laws) / 20, skin=skin)
    base.set_drive(v=0.0)
    base.run(2000, 50)                                        # compact: contacts everywhere
    base.set_drive(v=0.05, force=0.3 * cell.W)
    runs = []
    for eng, nt, chunk in (("serial", 1, 20000), ("parallel", 1, 20000), ("parallel", 2, 37)):
        s = base.clone(eng, nt)
        rec = s.run(150, 7, chunk=chunk)
        runs.append((rec, s))
    ref_rec, ref = runs[0]
    assert ref.n_rebuilds - base.n_rebuilds > 5 and ref_rec["n_contacts"].min() > n / 4
    for rec, s in runs[1:]:
        for key in S.REC_FIELDS:
            assert np.array_equal(rec[key], ref_rec[key]), key
        for a in ("x", "y", "vx", "vy", "w", "plate"):
            assert np.array_equal(getattr(s.cell, a), getattr(ref.cell, a)), a
        assert np.array_equal(s.hist, ref.hist) and np.array_equal(s.nbr, ref.nbr)
        assert s.n_rebuilds == ref.n_rebuilds


def test_parallel_neighbour_list_equals_the_serial_one():
    from frictionfem.granular.shear import parallel as SP
    cell = _random_packing(500, seed=2)
    e = np.zeros(1, np.int64)
    a = S.build_neighbours(cell.x, cell.y, cell.r, cell.n_free, 0, cell.Lx, 0.1, e, e, np.zeros((0, 7)))
    a[2][:] = np.random.default_rng(1).random(a[2].shape)
    cell.x = np.mod(cell.x + 0.03, cell.Lx)
    b = S.build_neighbours(cell.x, cell.y, cell.r, cell.n_free, 0, cell.Lx, 0.1, *a)
    c = SP.build_neighbours_parallel(2, cell.x, cell.y, cell.r, cell.n_free, 0, cell.Lx, 0.1, *a)
    for u, v in zip(b, c):
        assert np.array_equal(u, v)
    assert np.count_nonzero(b[2][:, 0]) > 0.5 * b[2].shape[0]           # histories carried over


def test_run_engine_and_threads_do_not_change_the_summary(tmp_path):
    """A short run of the default model's physics (tiny cell) with run.engine = serial (the old engine) and
    with the parallel engine on 2 threads: the same summary, key for key, apart from timings."""
    from frictionfem.granular.shear.run import run_shear
    out = []
    for eng, nt in (("serial", 1), ("parallel", 2)):
        cfg = load_config("models/granular_shear.toml", ["grains.n=60", "cell.Lx=10", "run.t_pack=100",
                                                         "run.t_shear=200", "run.t_transient=20",
                                                         f"run.engine={eng!r}", f"run.threads={nt}",
                                                         "output.plots=false", "output.series=false"])
        out.append(run_shear(cfg, tmp_path / eng))
    a, b = out
    assert a["engine"] == "serial" and b["engine"] == "parallel"
    timing = {"shear_wall_s", "pack_wall_s", "particle_steps_per_s", "run_dir", "engine", "threads"}
    assert set(a) == set(b)
    for key in set(a) - timing:
        assert json.dumps(a[key], sort_keys=True) == json.dumps(b[key], sort_keys=True), key


def test_config_refuses_bad_sizes_too_few_grains_and_a_still_drive_naming_the_range():
    with pytest.raises(ConfigError, match=r"grains\.d_max = 0\.2 is out of range; allowed: d_max > grains\.d_min "
                                          r"\(0\.2\)"):
        validate({"grains": {"d_min": 0.2, "d_max": 0.2}})
    with pytest.raises(ConfigError, match=r"grains\.d_max = 1\.0 is out of range; allowed: d_max > grains\.d_min"):
        validate({"grains": {"d_min": 1.5, "d_max": 1.0, "distribution": "uniform"}})
    # one layer across Lx = 20 of the default power law on [0.5, 2] (mean diameter 0.8): 25 grains
    with pytest.raises(ConfigError, match=r"grains\.n = 24 is out of range; allowed: n >= 25, the grains of one "
                                          r"layer across the cell: ceil\(cell\.Lx / mean diameter\) = ceil\(20 / 0\.8\)"):
        validate({"grains": {"n": 24}})
    assert validate({"grains": {"n": 25}}).grains.n == 25
    with pytest.raises(ConfigError, match=r"grains\.n = 9 is out of range; allowed: n >= 10, .*ceil\(20 / 2\)"):
        validate({"grains": {"n": 9, "distribution": "monodisperse", "d": 2.0}})
    # the talk's sizes, 0.2-2 with n(D) ∝ D^-3: mean diameter (1/0.2 - 1/2) / ((1/0.2² - 1/2²)/2) = 4/11
    with pytest.raises(ConfigError, match=r"allowed: n >= 88, .*ceil\(32 / 0\.3636\)"):
        validate({"grains": {"n": 87, "d_min": 0.2}, "cell": {"Lx": 32.0}})
    for v in (0.0, -1e-3):
        with pytest.raises(ConfigError, match=r"plate\.v = .* is out of range; allowed: 0 < v"):
            validate({"plate": {"v": v}})
    with pytest.raises(ConfigError, match=r"run\.threads = -1 is out of range; allowed: 0 <= threads"):
        validate({"run": {"threads": -1}})
    with pytest.raises(ConfigError, match=r"run\.engine = 'gpu' is not allowed"):
        validate({"run": {"engine": "gpu"}})


def test_too_few_grains_refused_by_the_command_before_any_compute(tmp_path):
    app = typer.Typer()
    app.command()(shear_command)
    r = CliRunner().invoke(app, ["models/granular_shear_talk.toml", "--out", str(tmp_path / "bad"),
                                 "--set", "grains.n=50"])
    assert r.exit_code == 2 and "grains.n = 50" in r.output and "n >= 88" in r.output
    assert not (tmp_path / "bad").exists()


def test_talk_cell_model_file():
    """models/granular_shear_talk.toml: >= 2,000 grains of power-law sizes 0.2-2.0 on all cores; its
    sampled sizes follow n(D) ∝ D^-3 (number-mean diameter 4/11)."""
    from frictionfem.granular.shear.config import mean_diameter
    cfg = load_config("models/granular_shear_talk.toml")
    g = cfg.grains
    assert g.n >= 2000 and g.distribution == "power_law" and (g.d_min, g.d_max, g.exponent) == (0.2, 2.0, 3.0)
    assert cfg.run.engine == "parallel" and cfg.run.threads == 0
    d = S.sample_diameters(200000, "power_law", 0.2, 2.0, 1.0, 3.0, np.random.default_rng(4))
    assert d.min() >= 0.2 and d.max() <= 2.0
    assert mean_diameter("power_law", 1.0, 0.2, 2.0, 3.0) == pytest.approx(4.0 / 11.0, rel=1e-12)
    assert d.mean() == pytest.approx(4.0 / 11.0, rel=5e-3)
    for a in (1.0, 2.0, 0.0):          # the logarithmic cases and the uniform one of the power law
        big = S.sample_diameters(200000, "power_law", 0.2, 2.0, 1.0, a, np.random.default_rng(5))
        assert big.mean() == pytest.approx(mean_diameter("power_law", 1.0, 0.2, 2.0, a), rel=5e-3)


def test_benchmark_reports_both_engines_and_identical_states():
    out = S.benchmark(150, 50, 1, verbose=False, pack_steps=400, threads=(1, 2))
    assert out["identical_states"]
    assert [c["engine"] for c in out["cases"]][0] == "serial" and len(out["loadavg_before"]) == 3
    assert all(c["particle_steps_per_s"] > 0 for c in out["cases"])


@pytest.mark.slow
def test_talk_cell_packs_and_shears(tmp_path):
    """The talk's cell (2,000 grains, d = 0.2-2) through the command, briefly: it packs under the load
    without blowing up (the deepest overlap, a d = 0.2 grain under big ones, is 18 % of its diameter)."""
    from frictionfem.granular.shear.run import run_shear
    cfg = load_config("models/granular_shear_talk.toml", ["run.t_pack=300", "run.t_shear=200", "run.t_transient=50",
                                                          "output.plots=false"])
    s = run_shear(cfg, tmp_path / "talk")
    assert s["n_free"] == 2000 and s["max_overlap_over_diameter"] < 0.3      # 0.18: d = 0.2 under big grains
    assert s["contacts_per_grain"] > 1.0
