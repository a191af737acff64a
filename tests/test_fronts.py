"""Rupture-front kinematics: the pure front analysis on synthetic switch times with a
known speed, the wave speeds against closed forms, the in-kernel recording of the explicit
switch times, and a head-on case whose front is carried by the P wave.

Head-on case (``_head_on``): a block L/H = 2, H/10, with a low viscosity (η1 = η2 = 0.01, so
that waves longer than π η/(ρ c) ≈ 0.03 H are underdamped: elastodynamics), preloaded by P_ext
over 20 time units (quasi-static: the base is stuck and below threshold everywhere except at
the edges), then pushed by a velocity *step* V = 0.01 of the rod (ramp_time = 0).  The step
sends a P wave of stress ≈ ρ c_p V = 5.4 μ_S P_ext; the base unsticks where it has arrived.
Elastodynamics puts the front no earlier than the first P arrival t_push + d/c_p (d: distance
from the rod's lowest node to the base node), and, carried by the rising pulse behind the
head, at a mean speed just below c_p.  Tolerances: a switch may come early by at most one
explicit step plus one element's P transit (h/c_p) — the discrete wave's foot; the mean speed
must lie in [0.7, 1.0] c_p (measured: 0.84 c_p explicit, 0.79 c_p implicit).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from frictionfem.block.fronts import (analyse_front, arrival_front, classify, front_velocity, nucleation_index,
                                      rayleigh_speed, wave_speeds)

MODEL = "models/otsuki2013_2d.toml"
WS = wave_speeds(1.0, 0.34, 1.0, "strain")


# -- wave speeds -------------------------------------------------------------------------
def test_wave_speeds_against_closed_forms():
    # plane strain, ν = 0.34: c_p = 1.24, c_s = 0.61
    assert WS["c_s"] == pytest.approx(math.sqrt(1 / (2 * 1.34)), rel=1e-14)
    assert WS["c_p"] == pytest.approx(math.sqrt(0.66 / (1.34 * 0.32)), rel=1e-14)
    # Rayleigh: ν = 0.25 (c_p = √3 c_s) gives c_R/c_s = √(2 − 2/√3) exactly
    assert rayleigh_speed(1.0, math.sqrt(3.0)) == pytest.approx(math.sqrt(2 - 2 / math.sqrt(3)), rel=1e-12)
    # ν → 0.5 (incompressible): (c_R/c_s)² is the root of ξ³ − 8ξ² + 24ξ − 16 = 0 in (0, 1)
    r = [z.real for z in np.roots([1.0, -8.0, 24.0, -16.0]) if abs(z.imag) < 1e-9 and 0 < z.real < 1]
    assert rayleigh_speed(1.0, 1e6) == pytest.approx(math.sqrt(r[0]), rel=1e-9)
    # plane stress: λ* = Eν/(1−ν²): c_p = √(E/(ρ(1−ν²)))
    ps = wave_speeds(2.0, 0.3, 1.5, "stress")
    assert ps["c_p"] == pytest.approx(math.sqrt(2.0 / (1.5 * (1 - 0.09))), rel=1e-14)
    assert ps["c_s"] == pytest.approx(math.sqrt(2.0 / (2 * 1.3 * 1.5)), rel=1e-14)
    assert ps["c_R"] < ps["c_s"] < ps["c_p"]


def test_classes_at_their_boundaries():
    c_s, c_R, c_p = WS["c_s"], WS["c_R"], WS["c_p"]
    assert classify(0.05 * c_R, WS) == "slow"
    assert classify(0.5 * c_R, WS) == "sub-Rayleigh"
    assert classify(c_R, WS) == "sub-Rayleigh"
    assert classify(0.5 * (c_R + c_s), WS) == "super-Rayleigh"
    assert classify(1.2 * c_s, WS) == "intersonic"
    assert classify(c_p, WS) == "intersonic"
    assert classify(1.01 * c_p, WS) == "supersonic"
    assert classify(math.inf, WS) == "supersonic"
    assert classify(-0.5 * c_R, WS) == "sub-Rayleigh"      # a magnitude
    assert classify(math.nan, WS) == "none"


# -- the analysis on synthetic switch times ----------------------------------------------
X = np.linspace(0.0, 4.0, 81)          # H/20 base


def test_constant_speed_front_recovered_exactly():
    v0 = 0.3
    t = 5.0 + X / v0
    a = analyse_front(X, t, 0.25, WS)
    assert a["nucleation_x"] == 0.0 and a["nucleation_t"] == 5.0
    assert a["direction"] == "+x"
    assert a["mean_speed"] == pytest.approx(v0, rel=1e-10)
    assert a["max_speed"] == pytest.approx(v0, rel=1e-10)
    assert np.allclose(a["velocity"], v0, rtol=1e-10)
    assert a["class"] == "sub-Rayleigh" and a["extent_plus"] == 4.0


def test_bilateral_front_from_the_middle_two_speeds():
    x0, vr, vl = 2.5, 1.0, 0.2             # intersonic to +x, sub-Rayleigh to −x
    t = np.where(X >= x0, (X - x0) / vr, (x0 - X) / vl) + 100.0
    t[:5] = np.nan                          # nodes that never switched are ignored
    a = analyse_front(X, t, 0.25, WS)
    assert a["nucleation_x"] == pytest.approx(x0) and a["direction"] == "bilateral"
    right, left = X > x0, (X < x0) & np.isfinite(t)
    assert np.allclose(a["velocity"][right], vr, rtol=1e-9)
    assert np.allclose(a["velocity"][left], -vl, rtol=1e-9)
    ext_r, ext_l = 4.0 - x0, x0 - X[5]
    assert a["mean_speed"] == pytest.approx((ext_r * vr + ext_l * vl) / (ext_r + ext_l), rel=1e-9)
    assert a["max_speed"] == pytest.approx(vr, rel=1e-9) and a["class"] == "intersonic"
    assert a["n_nodes"] == X.size - 5


def test_accelerating_front_smoothed_speed():
    # x = ½ a t²: v(x) = √(2 a x); a centred window of width w biases v by O((w/x)²)
    acc = 0.02
    t = np.sqrt(2 * X / acc)
    v = front_velocity(X, t, 0.25)
    exact = np.sqrt(2 * acc * X)
    inner = (X > 1.0) & (X < 3.8)
    assert np.allclose(v[inner], exact[inner], rtol=5e-3)
    a = analyse_front(X, t, 0.25, WS)
    assert a["max_speed"] == pytest.approx(np.sqrt(2 * acc * 4.0), rel=0.03)


def test_simultaneous_switch_is_infinitely_fast_and_reversed_front_is_minus_x():
    t = np.full(X.size, 7.0)
    a = analyse_front(X, t, 0.25, WS)
    assert math.isinf(a["max_speed"]) and a["class"] == "supersonic"
    assert nucleation_index(X, t) == 40     # the middle of the tied group
    t2 = 3.0 + (4.0 - X) / 0.5              # from the leading edge back to the pushed one
    b = analyse_front(X, t2, 0.25, WS)
    assert b["direction"] == "-x" and b["nucleation_x"] == 4.0
    assert b["mean_speed"] == pytest.approx(0.5, rel=1e-10)
    assert arrival_front(X, t2, 3.0 + 1.0 / 0.5) == pytest.approx(1.0)


def test_smoothing_window_must_be_positive():
    with pytest.raises(ValueError, match="smoothing"):
        front_velocity(X, X, 0.0)


# -- config keys -------------------------------------------------------------------------
@pytest.mark.parametrize("bad, key", [("fronts.threshold=0", "fronts.threshold"),
                                      ("fronts.threshold=-1e-6", "fronts.threshold"),
                                      ("fronts.smoothing=0.01", "fronts.smoothing")])
def test_bad_front_keys_refused_naming_the_key(bad, key):
    from frictionfem import load_config
    with pytest.raises(Exception) as e:
        load_config(MODEL, ["mesh.element_size=0.05", bad])
    assert key in str(e.value)


# -- recording inside the explicit kernel -------------------------------------------------
SMALL_EXPLICIT = ["geometry.L=1", "mesh.element_size=0.25", "loading.n_slip_events=1", "loading.V=1e-3",
                  "loading.ramp_time=2", "loading.preload_time=2", "solver.integrator=explicit",
                  "output.vtk=false", "output.plots=false", "loading.wave_check=off"]


def test_explicit_switch_times_recorded_inside_the_chunk(monkeypatch):
    """The switch times recorded inside a chunk of many explicit steps equal those seen with
    one step per chunk (the observer compares every step), and the run is unchanged."""
    from frictionfem import load_config, simulate
    from frictionfem.block import steppers
    cfg = load_config(MODEL, SMALL_EXPLICIT)
    a = simulate(cfg)
    dt = a.summary["dt"]
    assert 0.05 / dt > 5                    # the default chunk holds several steps
    monkeypatch.setattr(steppers.ExplicitStepper, "record_dt", 0.5 * dt)
    b = simulate(cfg)
    assert b.summary["mu_M_first"] == pytest.approx(a.summary["mu_M_first"], rel=1e-9)
    ra, rb = a.fronts["records"], b.fronts["records"]
    assert ra and len(ra) == len(rb)
    bulk_a = [r for r in ra if r["summary"]["kind"] == "bulk"][0]
    bulk_b = [r for r in rb if r["summary"]["kind"] == "bulk"][0]
    ta, tb = bulk_a["t_switch"], bulk_b["t_switch"]
    assert np.isfinite(ta).sum() >= 1
    assert np.array_equal(np.isfinite(ta), np.isfinite(tb))
    # the same sub-step: equal to the round-off of summing dt in a different loop
    assert np.allclose(ta[np.isfinite(ta)], tb[np.isfinite(tb)], rtol=0, atol=1e-9)
    # and finer than the chunk: not all on chunk ends
    assert bulk_a["summary"]["t_resolution_max"] == pytest.approx(dt)


# -- head-on case: a front carried by the P wave ------------------------------------------
HEAD_ON = ["geometry.L=2", "mesh.element_size=0.1", "material.eta1=0.01", "material.eta2=0.01",
           "loading.preload_time=20", "loading.ramp_time=0", "loading.V=0.01", "loading.wave_check=off",
           "loading.n_slip_events=1", "loading.U_max=0.03", "output.vtk=false", "output.plots=false"]


def _head_on(extra):
    from frictionfem import load_config, simulate
    cfg = load_config(MODEL, HEAD_ON + extra)
    res = simulate(cfg)
    bulk = [r for r in res.fronts["records"] if r["summary"]["kind"] == "bulk"]
    assert bulk, "the step load must unstick the whole base"
    return cfg, res, bulk[0]


@pytest.mark.parametrize("integrator", ["explicit", pytest.param("implicit", marks=pytest.mark.slow)])
def test_head_on_front_runs_behind_the_p_wave(integrator):
    cfg, res, b = _head_on([f"solver.integrator={integrator}"])
    ws = res.fronts["summary"]["wave_speeds"]
    s = b["summary"]
    x = np.asarray(res.interface["x"])
    t_push = 2.0 * cfg.loading.preload_time
    h = cfg.mesh.element_size
    # nucleation at the pushed edge, running to the leading edge over the whole base
    assert s["nucleation_x"] <= 2 * h + 1e-12 and s["direction"] == "+x"
    t = b["t_switch"] - t_push
    assert np.isfinite(t).all() and s["pre_slipped_extent"] == 0.0
    # causal: no node leaves stick before the P wave can reach it
    d = np.hypot(x, cfg.geometry.h - cfg.geometry.rod_band)
    dt = res.summary.get("dt") or s["t_resolution_max"]
    tol = dt + h / ws["c_p"]
    lead = np.max(d / ws["c_p"] - t)
    assert lead <= tol, f"a node unstuck {lead:.3g} before the P wave reached it (tolerance {tol:.3g})"
    # carried by the pulse: a mean speed just below c_p
    assert 0.7 * ws["c_p"] <= s["mean_speed"] <= ws["c_p"], s["mean_speed"] / ws["c_p"]
    assert s["class_mean"] == "intersonic"


def test_head_on_front_speed_scales_with_c_p():
    """The front speed follows c_p (not c_s or the plate speed) when ν changes."""
    out = {}
    for nu in (0.25, 0.45):
        cfg, res, b = _head_on(["solver.integrator=explicit", f"material.nu={nu}"])
        out[nu] = b["summary"]["mean_speed"] / res.fronts["summary"]["wave_speeds"]["c_p"]
    assert out[0.25] == pytest.approx(out[0.45], rel=0.1), out
    assert all(0.7 <= v <= 1.0 for v in out.values()), out


def test_reference_viscosity_makes_the_front_outrun_the_p_wave():
    """Kelvin–Voigt viscosity carries stress with no finite signal speed (ρ ü = ∇·(C:ε + η:ε̇) is
    parabolic, not hyperbolic).  At the reference η1 = η2 = 1.41 every wavelength below
    π η/(ρ c) ≈ 7 H is overdamped, and the same head-on step, in the explicit kernel, unsticks
    the base ahead of the P wave: the apparent front is supersonic by physics of the model, not
    by an implicit step coupling the base (measured: mean 8.0 c_p, nodes unstuck up to 1.4
    time units before the P wave could reach them; η = 0.1: 0.91 c_p; η = 0.01: 0.84 c_p)."""
    cfg, res, b = _head_on(["solver.integrator=explicit", "material.eta1=1.41", "material.eta2=1.41"])
    ws = res.fronts["summary"]["wave_speeds"]
    x = np.asarray(res.interface["x"])
    t = b["t_switch"] - 2.0 * cfg.loading.preload_time
    lead = np.max(np.hypot(x, cfg.geometry.h - cfg.geometry.rod_band) / ws["c_p"] - t)
    assert b["summary"]["mean_speed"] > 3.0 * ws["c_p"]
    assert lead > 0.5


@pytest.mark.slow
def test_front_check_study_quick(tmp_path):
    """studies/front_check.py --quick (H/10, L/H = 2) runs end to end: the explicit kernel and
    both implicit settings find the same nucleation site, and the figure is written."""
    import json
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, str(root / "studies" / "front_check.py"), "--quick", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=900, cwd=root)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    out = json.loads((tmp_path / "front_check.json").read_text())
    for name in ("implicit", "resolve_fronts"):
        assert out[name]["nucleation_dx_vs_explicit"] == 0.0
        assert out[name]["direction"] == out["explicit"]["direction"] == "+x"
    assert (tmp_path / "front_check.png").stat().st_size > 10000


def test_two_line_front_is_nan_outside_the_physical_range():
    """The two-line ℓ_c is a front length: inside [0, L] it is the intersection; where the fitted lines
    cross below ℓ = 0 (inside the ratio range of the data) it is NaN, not a negative length."""
    from frictionfem.fronts import two_line_fit, two_line_front
    r = np.linspace(0.1, 0.3, 40)
    knee = 0.2
    ell = np.where(r < knee, 0.1 + 0.2 * (r - 0.1), 0.12 + 8.0 * (r - knee))      # knee at ℓ/L = 0.12
    assert two_line_front(r, ell) == pytest.approx(0.12, abs=1e-9)
    low = np.where(r < knee, -0.05 + 0.01 * (r - 0.1), -0.049 + 8.0 * (r - knee))  # lines meet at ℓ/L < 0
    fit = two_line_fit(r, low)
    assert fit is not None and fit[1] < 0
    assert math.isnan(two_line_front(r, low))


# ------------------------------------------------------------------ the critical patch by the front rule

def _grid(nx=41, ny=11, L=4.0, W=1.0):
    x, y = np.meshgrid(np.linspace(0, L, nx), np.linspace(0, W, ny), indexing="ij")
    wx = np.full(nx, L / (nx - 1)); wx[[0, -1]] *= 0.5
    wy = np.full(ny, W / (ny - 1)); wy[[0, -1]] *= 0.5
    return x.ravel(), y.ravel(), np.outer(wx, wy).ravel()


def test_critical_patch_finds_where_a_creeping_front_turns_fast():
    """A straight front creeps from x = 0 at 0.002 to x_c = 1.5, then runs at 0.4 to x = L: the patch is the
    crept part (x ≤ x_c, to within one column dx = 0.1), and neither the threshold nor the window, varied
    between the two speeds, moves it; a shuffled node order gives the same patch."""
    from frictionfem.fronts import critical_patch
    x, y, a = _grid()
    x_c, v1, v2, dx = 1.5, 0.002, 0.4, 0.1
    t_star = x_c / v1
    ts = np.where(x <= x_c, x / v1, t_star + (x - x_c) / v2)
    t_start = ts.max()
    for v_slow, window in ((0.01, 5.0), (0.02, 5.0), (0.04, 5.0), (0.02, 2.5), (0.02, 10.0)):
        patch, tc = critical_patch(ts, a, 1.0, t_start, v_slow, window, dx)
        front = x[patch].max()
        assert x_c - dx - 1e-9 <= front <= x_c + 1e-9, (v_slow, window, front)
        assert np.array_equal(patch, x <= front + 1e-9)
        assert t_star - window - dx / v1 <= tc <= t_star, (v_slow, window, tc)
    ref, _ = critical_patch(ts, a, 1.0, t_start, 0.02, 5.0, dx)
    perm = np.random.default_rng(0).permutation(x.size)
    patch, _ = critical_patch(ts[perm], a[perm], 1.0, t_start, 0.02, 5.0, dx)
    assert np.array_equal(patch, ref[perm])


def test_critical_patch_keeps_a_patch_left_slipping_and_is_empty_for_one_fast_front():
    """Nodes unstuck together (left slipping by the last bulk slip) and quiet for longer than the window are a
    slow patch, though they switched at one instant; a base swept by one fast front from a stuck state has
    no patch (t_c = −inf); nodes switching after t_start, or never, are not in it."""
    from frictionfem.fronts import critical_patch
    x, y, a = _grid()
    ts = np.where(x <= 1.0, 100.0, 200.0 + (x - 1.0) / 0.4)
    patch, tc = critical_patch(ts, a, 1.0, ts.max(), 0.02, 5.0, 0.1)
    assert np.array_equal(patch, x <= 1.0 + 1e-9) and 100.0 <= tc < 200.0
    fast = 50.0 + x / 0.4
    patch, tc = critical_patch(fast, a, 1.0, fast.max(), 0.02, 5.0, 0.1)
    assert not patch.any() and tc < 50.0
    late = ts.copy()
    late[:5] = np.nan
    late[5] = ts.max() + 1.0
    patch, _ = critical_patch(late, a, 1.0, ts.max(), 0.02, 5.0, 0.1)
    assert not patch[:6].any() and patch[6:].sum() > 0


def test_critical_patch_refuses_bad_input():
    from frictionfem.fronts import critical_patch
    with pytest.raises(ValueError, match="shape"):
        critical_patch(np.zeros(3), np.ones(4), 1.0, 1.0, 0.01, 1.0)
    with pytest.raises(ValueError, match="window"):
        critical_patch(np.zeros(3), np.ones(3), 1.0, 1.0, 0.01, 0.0)
    with pytest.raises(ValueError, match="dx"):
        critical_patch(np.zeros(3), np.ones(3), 1.0, 1.0, 0.01, 1.0, -0.1)


def test_rows_front_x_is_the_mean_of_the_row_fronts():
    from frictionfem.fronts import rows_by_y, rows_front_x
    x, y, a = _grid(nx=5, ny=3, L=1.0, W=1.0)
    rows = rows_by_y(x, y)
    assert len(rows) == 3 and all(np.all(np.diff(x[r]) > 0) for r in rows)
    flags = (x <= 0.25 + 1e-9) | ((y == 1.0) & (x <= 0.75 + 1e-9))
    # rows y = 0, 0.5: run to x = 0.25 -> front 0.375; row y = 1: to 0.75 -> 0.875
    assert rows_front_x(flags, x, rows, 1.0) == pytest.approx((0.375 + 0.375 + 0.875) / 3)
