"""Greenwood–Williamson multi-asperity module (frictionfem.asperity)."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from frictionfem.asperity import gw, junction as jn, montecarlo as mc
from frictionfem.asperity.config import ConfigError, load_config, validate

ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- exponential tail
@pytest.mark.parametrize("kind", ["commensurate", "incommensurate"])
def test_exponential_tail_ratios_constant_and_closed_form(kind):
    lam = 37.0
    law = jn.hertz_law(R=0.7, E_star=2.0, shear_strength=0.05, junction=kind)
    surf = jn.Surface("exponential", lam=lam, N=3.0)
    d = np.linspace(0.0, 20.0 / lam, 50)
    t = jn.totals(d, surf, law)
    FW, AW = t["F"] / t["W"], t["A"] / t["W"]
    FW_exact = math.gamma(law.gamma + 1) * law.C3 * lam ** (law.beta - law.gamma) / (math.gamma(law.beta + 1) * law.C2)
    AW_exact = math.gamma(law.alpha + 1) * law.C1 * lam ** (law.beta - law.alpha) / (math.gamma(law.beta + 1) * law.C2)
    assert np.ptp(FW) <= 1e-10 * FW_exact and np.ptp(AW) <= 1e-10 * AW_exact
    np.testing.assert_allclose(FW, FW_exact, rtol=1e-10)
    np.testing.assert_allclose(AW, AW_exact, rtol=1e-10)
    assert gw.exponential_ratio(law.C3, law.gamma, law.C2, law.beta, lam) == pytest.approx(FW_exact, rel=1e-14)
    # the totals themselves against direct quadrature of N ∫ C (s-d)^p λ e^{-λ s} ds
    d0 = 0.05
    W_q = 3.0 * quad(lambda s: law.C2 * (s - d0) ** law.beta * lam * math.exp(-lam * s), d0, np.inf)[0]
    assert jn.totals(d0, surf, law)["W"] == pytest.approx(W_q, rel=1e-9)
    # d < 0: all summits touch; the incomplete-gamma form still equals the quadrature
    dn = -0.02
    A_q = 3.0 * quad(lambda s: law.C1 * (s - dn) * lam * math.exp(-lam * s), 0.0, np.inf)[0]
    assert jn.totals(dn, surf, law)["A"] == pytest.approx(A_q, rel=1e-9)


# --------------------------------------------------------------------------- Gaussian F_n
@pytest.mark.parametrize("n", [0.0, 0.5, 1.0, 1.5, 2.3])
def test_F_n_against_independent_quadrature(n):
    phi = lambda s: math.exp(-0.5 * s * s) / math.sqrt(2 * math.pi)  # noqa: E731
    for h in (0.0, 1.0, 2.0, 3.0, 4.0):
        ref = quad(lambda s: (s - h) ** n * phi(s), h, h + 40.0, epsabs=0, epsrel=1e-13, limit=400)[0]
        assert gw.F_n(n, h) == pytest.approx(ref, rel=1e-8), (n, h)
    # vectorised = scalar
    hs = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(gw.F_n(n, hs), [gw.F_n(n, h) for h in hs], rtol=1e-14)


def test_classic_gw_matches_totals():
    surf, law = jn.Surface(sigma1=0.02, N=5.0), jn.hertz_law(R=0.3, E_star=1.7)
    d = np.linspace(0, 0.1, 7)
    A, W = gw.classic_gw(d, 0.02, 5.0, 0.3, 1.7)
    t = jn.totals(d, surf, law)
    np.testing.assert_allclose(t["A"], A, rtol=1e-13)
    np.testing.assert_allclose(t["W"], W, rtol=1e-13)
    assert A[0] == pytest.approx(math.pi * 5 * 0.3 * 0.02 / math.sqrt(2 * math.pi), rel=1e-13)  # F_1(0) = 1/√(2π)


def test_gaussian_A_over_W_nearly_constant_for_h_2_to_4():
    """Derived bound.  For h ≫ 1 the Gaussian tail over the junction range is exponential with local rate
    λ = d/σ² = h/σ, so A/W ∝ λ^{β−α} = (h/σ)^{1/2} (exponential-tail closed form); the next order
    (λ_eff = h + O(1/h), which grows more slowly than h) only slows this growth.  Over h ∈ [2, 4] A/W must
    therefore rise, by less than a factor √(4/2) (< 41 %), while W itself falls by orders of magnitude."""
    surf, law = jn.Surface(sigma1=1.0), jn.hertz_law()
    h = np.linspace(2.0, 4.0, 101)
    t = jn.totals(h, surf, law)
    r = t["A"] / t["W"]
    assert np.all(np.diff(r) > 0)
    growth = r[-1] / r[0]
    assert growth > 1.0 and growth < math.sqrt(4.0 / 2.0)
    assert t["W"][0] / t["W"][-1] > 100.0


def test_separation_grows_logarithmically_with_load():
    """W ∝ F_{3/2}(h) ≈ Γ(5/2) φ(h) h^{-5/2}, so d ln W/dh → −(h + (β+1)/h): d is logarithmic in W with
    slope dd/d ln W → −σ/(h + 5/(2h)) (−σ²/d to leading order)."""
    sigma = 0.3
    surf, law = jn.Surface(sigma1=sigma), jn.hertz_law()
    for h in (3.0, 4.0, 5.0):
        W0 = jn.totals(h * sigma, surf, law)["W"]
        assert jn.separation_for_load(W0, surf, law) == pytest.approx(h * sigma, rel=1e-10)
        lnW = math.log(W0) + np.linspace(-0.5, 0.5, 11)
        d = jn.separation_for_load(np.exp(lnW), surf, law)
        slope = np.polyfit(lnW, d, 1)[0]
        asym = -sigma / (h + 2.5 / h)
        assert abs(slope / asym - 1) < 0.10, (h, slope, asym)
    # and over a wide range: d is close to linear in ln W (curvature small compared to the slope)
    W = np.geomspace(1e-12, 1e-6, 7)
    d = jn.separation_for_load(W, surf, law)
    assert np.all(np.diff(d) < 0)
    np.testing.assert_allclose(jn.totals(d, surf, law)["W"], W, rtol=1e-9)


# --------------------------------------------------------------------------- single junction
@pytest.mark.parametrize("kind, slope", [("commensurate", 2.0 / 3.0), ("incommensurate", 1.0 / 3.0)])
def test_single_junction_friction_power_of_load(kind, slope):
    law = jn.hertz_law(R=2.0, E_star=3.0, shear_strength=0.2, junction=kind)
    z = np.geomspace(1e-6, 1e-1, 30)
    dA, dW, dF = jn.single_junction(z, law)
    assert np.polyfit(np.log(dW), np.log(dF), 1)[0] == pytest.approx(slope, abs=1e-10)
    np.testing.assert_allclose(dF / dW ** slope, (dF / dW ** slope)[0], rtol=1e-10)
    assert law.C1 == pytest.approx(2 * math.pi) and law.C2 == pytest.approx(4.0 / 3.0 * 3.0 * math.sqrt(2.0))
    # commensurate: dF = tau dA; incommensurate: dF = tau dA^{1/2}
    np.testing.assert_allclose(dF, 0.2 * dA ** (1.0 if kind == "commensurate" else 0.5), rtol=1e-12)
    assert jn.hertz_law(junction=kind, gamma=0.8).gamma == 0.8


def test_many_junctions_friction_nearly_linear_in_load():
    """Many junctions restore Amontons: F ∝ W^{≈1} for both junction kinds (vs 2/3, 1/3 for one)."""
    for kind in jn.JUNCTIONS:
        t = jn.totals(np.linspace(3.0, 4.0, 20), jn.Surface(sigma1=1.0), jn.hertz_law(junction=kind))
        s = np.polyfit(np.log(t["W"]), np.log(t["F"]), 1)[0]
        assert 0.85 < s <= 1.0, (kind, s)


# --------------------------------------------------------------------------- two surfaces
def test_two_surfaces_equal_one_with_combined_sigma():
    s1, s2 = 0.6, 0.8
    grid = np.linspace(-12.0, 12.0, 9601)  # Δs = 0.0025: interpolation error ~ Δs²h²/12 < 1e-5
    pdf = gw.convolve_pdfs(grid, gw.gaussian_pdf(grid, s1), gw.gaussian_pdf(grid, s2))
    law = jn.hertz_law(junction="incommensurate")
    d = np.array([0.0, 0.5, 1.0, 2.0])
    one = jn.totals(d, jn.Surface(sigma1=gw.combined_sigma(s1, s2)), law)
    two = jn.totals(d, jn.Surface(sigma1=s1, sigma2=s2), law)
    for key, c, p in zip(("A", "W", "F"), law.coeffs, law.exponents):
        numeric = c * gw.tail_integral(d, grid, pdf, p)
        np.testing.assert_allclose(numeric, one[key], rtol=1e-5)
        np.testing.assert_allclose(two[key], one[key], rtol=1e-14)
    assert gw.combined_sigma(s1, s2) == pytest.approx(1.0)


# --------------------------------------------------------------------------- joint (z, eta) density
def test_lognormal_radii_quadrature():
    """Independent log-normal radii: totals = GW at the median radius × E[(R/R_m)^q], q = 1 (A, F), 1/2 (W)."""
    sigma, s = 0.5, 0.4
    d = np.array([0.5, 1.0, 1.5])
    t = jn.totals_lognormal_radii(d, sigma, 2.0, 1.0, s, rho=0.0)
    ref = jn.totals(d, jn.Surface(sigma1=sigma, N=2.0), jn.hertz_law())
    np.testing.assert_allclose(t["A"], ref["A"] * math.exp(s * s / 2), rtol=1e-10)
    np.testing.assert_allclose(t["W"], ref["W"] * math.exp(s * s / 8), rtol=1e-10)
    np.testing.assert_allclose(t["mu"], ref["mu"] * math.exp(3 * s * s / 8), rtol=1e-10)
    # correlated heights/radii against a 2D brute-force quadrature at one separation
    rho, d0 = 0.5, 1.0
    tc = jn.totals_lognormal_radii(d0, sigma, 1.0, 1.0, s, rho=rho, n_nodes=60)
    from scipy.integrate import dblquad
    def integrand(z, u):  # u: standard normal of ln R; z: overlap
        R = math.exp(s * u)
        sh = sigma * math.sqrt(1 - rho ** 2)
        ph = math.exp(-0.5 * ((z + d0 - rho * sigma * u) / sh) ** 2) / (math.sqrt(2 * math.pi) * sh)
        return math.pi * R * z * ph * math.exp(-0.5 * u * u) / math.sqrt(2 * math.pi)
    A_ref = dblquad(integrand, -8, 8, 0, 8 * sigma, epsrel=1e-10)[0]
    assert float(tc["A"]) == pytest.approx(A_ref, rel=1e-6)


# --------------------------------------------------------------------------- Monte Carlo
def test_montecarlo_uncorrelated_matches_quadrature():
    sigma, law = 1.0, jn.hertz_law(junction="incommensurate")
    d = np.array([0.0, 1.0, 2.0])
    ens = mc.ensemble_totals(d, sigma, 1.0, law, corr_length=0.0, n=64, n_real=48, seed=1)
    ref = jn.totals(d, jn.Surface(sigma1=sigma), law)
    for k in ("A", "W", "F"):
        assert np.all(np.abs(ens[k] - ref[k]) < 3 * ens[k + "_se"]), (k, ens[k], ref[k], ens[k + "_se"])
        assert np.all(ens[k + "_se"] > 0)


def test_correlated_field_keeps_marginal_and_has_larger_fluctuations():
    rng = np.random.default_rng(3)
    f = np.stack([mc.gaussian_field(64, 4.0, rng) for _ in range(30)])
    assert f.var() == pytest.approx(1.0, rel=0.1)
    c4 = np.mean(f * np.roll(f, 4, axis=1))  # covariance exp(-r²/2ℓ²) at r = ℓ
    assert c4 == pytest.approx(math.exp(-0.5), abs=0.1)
    law = jn.hertz_law()
    e0 = mc.ensemble_totals([1.0], 1.0, 1.0, law, 0.0, n=32, n_real=40, seed=2)
    e4 = mc.ensemble_totals([1.0], 1.0, 1.0, law, 4.0, n=32, n_real=40, seed=2)
    assert e4["W_se"][0] > 2 * e0["W_se"][0]
    ref = jn.totals(1.0, jn.Surface(sigma1=1.0), law)["W"]
    assert abs(e4["W"][0] - ref) < 3 * e4["W_se"][0]


# --------------------------------------------------------------------------- BEM comparison
def test_gw_vs_bem_quick_both_linear_at_small_load():
    pytest.importorskip("tamaas")
    spec = importlib.util.spec_from_file_location("gw_vs_bem", ROOT / "studies" / "gw_vs_bem.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    r = mod.compare(n=64, seed=42)
    assert abs(r["slope_bem"] - 1) < 0.1 and abs(r["slope_gw"] - 1) < 0.1
    assert r["kappa_bem"] > 0 and r["kappa_gw"] > 0
    print(f"kappa_BEM = {r['kappa_bem']:.4f}, kappa_GW = {r['kappa_gw']:.4f}, "
          f"ratio GW/BEM = {r['ratio_gw_over_bem']:.4f}")
    # spectral moments are consistent with tamaas' rms slope (the surface is normalised to 1)
    assert r["gw"]["rms_slope"] == pytest.approx(1.0, rel=1e-10)


# --------------------------------------------------------------------------- config and CLI
def test_bad_input_refused_with_clear_message(tmp_path):
    with pytest.raises(ConfigError, match=r"surface\.sigma1 = -1.0 is out of range; allowed: 0 < sigma1"):
        validate({"surface": {"sigma1": -1.0}})
    with pytest.raises(ConfigError, match=r"unknown key junction\.kind"):
        validate({"junction": {"kind": "commensurate"}})
    with pytest.raises(ConfigError, match=r'junction\.type = .* allowed: one of "commensurate", "incommensurate"'):
        validate({"junction": {"type": "amorphous"}})
    with pytest.raises(ConfigError, match=r"sweep\.h_max"):
        validate({"sweep": {"h_min": 3.0, "h_max": 1.0}})
    with pytest.raises(ConfigError, match=r"unknown key surface\.sgima1"):
        load_config(ROOT / "models" / "gw_commensurate.toml", ["surface.sgima1=0.1"])
    cfg = load_config(ROOT / "models" / "gw_commensurate.toml", ["surface.sigma2=0.02", "junction.gamma=0.75"])
    assert cfg.surface.sigma2 == 0.02 and cfg.junction.gamma == 0.75

    import typer
    from frictionfem.asperity.cli import gw_command
    out = tmp_path / "bad"
    with pytest.raises(typer.Exit) as e:
        gw_command(ROOT / "models" / "gw_commensurate.toml", ["junction.R=0"], out, False, True)
    assert e.value.exit_code == 2
    assert not out.exists()  # refused before any compute / output


@pytest.mark.parametrize("model", ["gw_commensurate", "gw_incommensurate"])
def test_cli_body_writes_outputs(tmp_path, model):
    from frictionfem.asperity.cli import gw_command
    out = tmp_path / model
    s = gw_command(ROOT / "models" / f"{model}.toml", ["montecarlo.n_real=8", "montecarlo.n_grid=16"], out,
                   False, True)
    for f in ("gw_table.csv", "config.toml", "summary.json", "plots/A_vs_W.png", "plots/F_vs_W.png",
              "plots/mu_vs_W.png"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    header = (out / "gw_table.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["d", "W", "A_r", "F", "mu"]
    tab = np.genfromtxt(out / "gw_table.csv", delimiter=",", names=True)
    np.testing.assert_allclose(tab["mu"], tab["F"] / tab["W"], rtol=1e-12)
    summ = json.loads((out / "summary.json").read_text())
    assert summ["single_junction_slope_F_vs_W"] == pytest.approx(2 / 3 if model == "gw_commensurate" else 1 / 3)
    assert s["slope_F_vs_W"] == pytest.approx(summ["slope_F_vs_W"])
    # the resolved config reloads to the same config
    assert load_config(out / "config.toml") == load_config(ROOT / "models" / f"{model}.toml",
                                                           ["montecarlo.n_real=8", "montecarlo.n_grid=16"])


def test_gw_command_registers_with_typer(tmp_path):
    import typer
    from typer.testing import CliRunner

    from frictionfem.asperity.cli import gw_command
    app = typer.Typer()
    app.command("gw")(gw_command)
    app.command("noop")(lambda: None)  # two commands: "gw" is a sub-command, as in frictionfem.cli
    runner = CliRunner()
    cfg = str(ROOT / "models" / "gw_incommensurate.toml")
    r = runner.invoke(app, ["gw", cfg, "--set", "montecarlo.enabled=false", "--set", "output.plots=false",
                            "--out", str(tmp_path / "ok"), "--quiet"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "ok" / "gw_table.csv").is_file() and "run folder" in r.output
    r = runner.invoke(app, ["gw", cfg, "--set", "surface.sigma2=-0.1", "--out", str(tmp_path / "bad")])
    assert r.exit_code == 2
    assert "surface.sigma2" in r.output and "allowed: 0 <= sigma2" in r.output
    r = runner.invoke(app, ["gw", cfg, "--out", str(tmp_path / "ok")])  # exists, no --force
    assert r.exit_code == 2 and "--force" in r.output
