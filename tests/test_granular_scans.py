"""studies/granular_scans.py: the analysis and its verdict rules against synthetic runs whose truth
is known exactly (power-law slip sizes of a given β′, friction forces on a given line), and the quick mode
end to end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "studies"))

import granular_scans as G  # noqa: E402
from frictionfem.granular import events as E  # noqa: E402

SCALE = 0.08
THRESH = 1e-4


def point(k, W, v, beta, n, seed=1, F=None, rng=None):
    """A synthetic finished run at talk-unit (k, W, v): n force drops from P(S) ∝ S^-beta above
    s_min = 10 δ (δ = 1e-4 W_cell), and a friction force F (talk units)."""
    rng = np.random.default_rng(rng)
    W_cell, k_cell = W * SCALE, k * SCALE
    s_min = 10 * THRESH * W_cell
    dF = E.power_law_sample(n, beta, s_min, None, rng)
    F = 0.3 * W if F is None else F
    return {"k": k, "W": W, "v": v, "scale": SCALE, "seed": seed, "k_cell": k_cell, "W_cell": W_cell,
            "dF": dF, "dX": dF / k_cell, "threshold": THRESH * W_cell, "cutoff_factor": 10.0, "min_tail": 10,
            "F_mean": F, "F_mean_sem": 0.01 * F, "F_max_mean": 1.2 * F, "stick_fraction": 0.5, "drive": 100.0,
            "rate": 4e6, "n_free": 2000, "dt": 0.0222, "core_s": 100.0, "run_dir": "-"}


def scans_of(points):
    groups = G.pool(points, 1000)
    return G.scan_of(groups)[0]


def test_pooled_fit_recovers_beta_and_its_intervals_cover_it():
    pts = [point(0.05, 4.5, 1e-2, 1.5, 200, seed=s, rng=s) for s in (1, 2)]
    g = G.pool(pts, 2000)[0]
    assert g["n_runs"] == 2 and g["n_tail_F"] == 400 and g["drive"] == 200.0
    assert abs(g["beta_F"] - 1.5) < 0.06
    for ci in (g["beta_F_ci"], g["beta_F_ci_exact"]):
        assert ci[0] < 1.5 < ci[1] and ci[1] - ci[0] < 0.15
    # ΔX = ΔF/k: the same law at s_min/k
    assert g["beta_X"] == pytest.approx(g["beta_F"], rel=1e-9)


@pytest.mark.parametrize("start, end, expected", [
    (1.2, 1.5, "reproduced"),      # β′ rises to 1.5 toward the claimed end
    (1.5, 1.2, "refuted"),         # it moves away from 1.5
    (1.25, 1.25, "refuted"),       # flat and off 1.5
])
def test_beta_verdict_on_exact_power_laws(start, end, expected):
    """The v scan: start = fast drive (1e-2), end = slow (1e-4); 400 events each decide the claim."""
    pts = [point(0.05, 4.5, 1e-2, start, 400, rng=1), point(0.05, 4.5, 1e-3, 0.5 * (start + end), 400, rng=2),
           point(0.05, 4.5, 1e-4, end, 400, rng=3)]
    vd = G.beta_verdict("v", scans_of(pts)["v"])
    assert vd["verdict"] == expected, vd
    assert vd["start"]["v"] == 1e-2 and vd["end"]["v"] == 1e-4


def test_beta_verdict_unresolved_with_few_events_or_a_short_fitted_span():
    few = [point(0.05, 4.5, 1e-2, 1.2, 15, rng=1), point(0.05, 4.5, 1e-4, 1.5, 15, rng=2)]
    assert G.beta_verdict("v", scans_of(few)["v"])["verdict"] == "unresolved"
    # three decades scanned, but only the two fastest velocities (a third of a decade) have a fit
    short = [point(0.05, 4.5, 1e-2, 1.2, 400, rng=1), point(0.05, 4.5, 5e-3, 1.3, 400, rng=2),
             point(0.05, 4.5, 1e-5, 1.5, 3, rng=3)]
    vd = G.beta_verdict("v", scans_of(short)["v"])
    assert vd["verdict"] == "unresolved" and "span" in vd["reason"]


def test_k_and_W_claims_run_in_their_own_directions():
    """k: the claimed end is the soft spring; W: the large load."""
    pts = [point(0.5, 4.5, 1e-2, 1.2, 400, rng=1), point(0.05, 4.5, 1e-2, 1.5, 400, rng=2),
           point(0.05, 0.5, 1e-2, 1.5, 400, rng=3)]
    sc = scans_of(pts)
    vk = G.beta_verdict("k", sc["k"])
    assert vk["verdict"] == "reproduced" and vk["end"]["k"] == 0.05
    vw = G.beta_verdict("W", sc["W"])        # W = 0.5 at 1.5 → W = 4.5 at 1.5: no approach, already there
    assert vw["end"]["W"] == 4.5 and vw["verdict"] != "refuted"


@pytest.mark.parametrize("a, expected", [(0.2, "reproduced"), (0.0, "refuted")])
def test_offset_verdict_on_exact_lines_with_noise(a, expected):
    rng = np.random.default_rng(4)
    W = np.repeat([0.5, 1.5, 2.5, 3.5, 4.5, 5.5], 2)
    F = a + 0.3 * W + rng.normal(0, 0.01, W.size)
    fit = G.line_ci(W, F)
    assert fit["b_ci"][0] < 0.3 < fit["b_ci"][1]
    assert G.offset_verdict(fit, 5.5)["verdict"] == expected


def test_offset_verdict_unresolved_when_noisy_and_line_ci_coverage():
    rng = np.random.default_rng(5)
    W = np.repeat([0.5, 1.5, 2.5, 3.5, 4.5, 5.5], 2)
    assert G.offset_verdict(G.line_ci(W, 0.3 * W + rng.normal(0, 0.3, W.size)), 5.5)["verdict"] == "unresolved"
    hits = 0
    for _ in range(400):                       # Student-t intervals of the intercept: 95 % coverage
        hits += (lambda f: f["a_ci"][0] <= 0.1 <= f["a_ci"][1])(G.line_ci(W, 0.1 + 0.3 * W + rng.normal(0, 0.05, W.size)))
    assert 0.91 <= hits / 400 <= 0.98


@pytest.mark.parametrize("slope, noise, expected", [(0.05, 0.005, "reproduced"), (-0.05, 0.005, "refuted"),
                                                    (0.0, 0.001, "refuted"), (0.0, 0.2, "unresolved")])
def test_slope_verdict(slope, noise, expected):
    rng = np.random.default_rng(6)
    lv = np.log10([1e-2, 1e-2, 3e-3, 1e-3, 1e-3])
    F = 1.0 + slope * lv + rng.normal(0, noise, lv.size)
    assert G.slope_verdict(G.line_ci(lv, F), 1.0)["verdict"] == expected


def test_cost_to_settle_scales_with_the_missing_events_and_the_velocity():
    g = G.pool([point(0.05, 4.5, 1e-2, 1.5, 20, rng=1)], 200)[0]
    c = G.cost_to_settle(g)
    assert c["drive_needed"] == pytest.approx(100 / (20 / 100.0))
    assert c["steps"] == pytest.approx(c["drive_needed"] / 1e-2 / 0.0222)
    assert c["core_hours"] == pytest.approx(c["steps"] * 2000 / 4e6 / 3600)
    assert c["core_hours_more"] == pytest.approx(c["core_hours"] * (500 - 100) / 500)


@pytest.mark.slow
def test_quick_mode_end_to_end(tmp_path):
    res = subprocess.run([sys.executable, str(ROOT / "studies" / "granular_scans.py"), "--quick", "--out",
                          str(tmp_path / "q"), "--n-boot", "200"], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    out = tmp_path / "q" / "analysis"
    vd = json.loads((out / "verdict.json").read_text())
    assert set(vd["verdicts"]) == {"beta_v", "beta_k", "beta_W", "offset", "F_v"}
    assert all(v["verdict"] in ("reproduced", "refuted", "unresolved") for v in vd["verdicts"].values())
    for name in ("beta.png", "friction.png", "pdf.png"):
        assert (out / name).stat().st_size > 1000
    assert "| claim | verdict |" in (out / "verdict.md").read_text()
    # a second run into the same, now non-empty folder is refused without --force
    again = subprocess.run([sys.executable, str(ROOT / "studies" / "granular_scans.py"), "--quick", "--out",
                            str(tmp_path / "q")], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert again.returncode != 0


def test_bad_arguments_are_refused():
    for extra in (["--n-boot", "5"], ["--talk-length", "0"], []):
        res = subprocess.run([sys.executable, str(ROOT / "studies" / "granular_scans.py"), *extra],
                             capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert res.returncode == 2


def test_line_ci_uses_the_points_own_errors_when_the_residuals_vanish():
    """Three points exactly on a line (zero residuals) but each with error 0.05: the slope's CI is the
    propagated ±1.96·0.05·√(1/Σ(x−x̄)²), not a zero-width interval."""
    x = np.array([0.0, 1.0, 2.0])
    f = G.line_ci(x, 1.0 + 0.1 * x, [0.05, 0.05, 0.05])
    half = 0.5 * (f["b_ci"][1] - f["b_ci"][0])
    assert half == pytest.approx(1.959964 * 0.05 / np.sqrt(2.0), rel=1e-6)
    assert G.slope_verdict(f, 1.0)["verdict"] == "reproduced"
    f0 = G.line_ci(x, 1.0 + 0.1 * x)
    assert f0["b_ci"][1] - f0["b_ci"][0] < 1e-9
