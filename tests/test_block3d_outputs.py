"""The 3D block's outputs: the run folder, the base maps, the precursor catalogue, the VTK base fields
and the plots (frictionfem.block3d.observables, .run, .plots)."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from frictionfem.block3d.config import validate
from frictionfem.block3d.observables import HISTORY_COLUMNS, LIFTED, PRECURSOR_COLUMNS, STUCK, Observer3D
from frictionfem.block3d.run import simulate

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "iwashita2023_3d.toml"
L, W = 1.0, 1.0
# a small symmetric block (4 x 4 x 4 elements, 25 friction nodes), one bulk slip, a fast programme
SETS = {"mesh.element_size": 0.25, "geometry.L": L, "geometry.W": W, "geometry.h": 0.25,
        "loading.n_slip_events": 1, "loading.preload_time": 5.0, "loading.ramp_time": 5.0, "loading.V": 1e-4,
        "output.vtk_interval": 50.0}
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One run of the small block through ``frictionfem run`` (every output on): (folder, CLI output)."""
    from frictionfem.cli import app
    out = tmp_path_factory.mktemp("b3") / "run"
    args = [a for k, v in SETS.items() for a in ("--set", f"{k}={v}")]
    r = CliRunner().invoke(app, ["run", str(MODEL), "--out", str(out), "--quiet", *args])
    assert r.exit_code == 0, r.output
    return out, r.output


def _summary(out):
    return json.loads((out / "summary.json").read_text())


def _history(out):
    h = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    return {k: h[k] for k in h.dtype.names}


def _maps(out):
    with np.load(out / "base_maps.npz") as z:
        return {k: z[k] for k in z.files}


def test_the_run_folder_holds_every_output(run):
    out, text = run
    for name in ("config.toml", "summary.json", "history.csv", "precursors.csv", "base_maps.npz", "fields.pvd"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert any((out / "fields").glob("*.vtu"))
    for name in ("ratio_vs_U.png", "area_vs_ratio.png", "base_maps.png", "energy.png"):
        p = out / "plots" / name
        assert p.is_file() and p.stat().st_size > 1000 and p.read_bytes()[:8] == PNG, name
    # no temporary files left by the atomic writers
    assert not [p for p in out.rglob("*") if p.name.startswith(".") or p.suffix == ".tmp"]
    s = _summary(out)
    for key in ("mu_M", "mu_M_first", "A_c", "A_c_quasi_static", "A_c_over_LW", "precursors", "n_precursors",
                "events", "energy", "accuracy", "max_force_residual"):
        assert key in s, key
    assert s["n_slip_events"] == 1 and len(s["mu_M"]) == 1 and 0.1 < s["mu_M_first"] < 0.38
    ev = s["events"][0]
    for key in ("nucleation_x", "nucleation_y", "nucleation_t", "n_stuck_start", "n_stuck_end", "end_t"):
        assert key in ev, key
    assert 0.0 <= ev["nucleation_x"] <= L and 0.0 <= ev["nucleation_y"] <= W
    assert ev["nucleation_t"] < ev["start_t"]
    head = (out / "history.csv").read_text().splitlines()[0].split(",")
    assert head == list(HISTORY_COLUMNS)
    assert (out / "precursors.csv").read_text().splitlines()[0].split(",") == list(PRECURSOR_COLUMNS)
    assert len(s["precursors"]) == s["n_precursors"]
    assert "A_c_quasi_static" in text and "precursors" in text


def test_base_map_counts_and_areas_match_the_history(run):
    """At the step before, the first step and the last step of the bulk slip, the map's stuck and lifted
    counts are the history's n_stuck and n_lifted, and the history's A is the tributary area of the
    map's unstuck nodes; the map before the slip is A_c."""
    out, _ = run
    h, m, s = _history(out), _maps(out), _summary(out)
    assert m["state_start"].shape == (1, m["x"].size)
    assert m["precursor_state"].shape == (s["n_precursors"], m["x"].size)
    for when in ("before", "start", "end"):
        step = int(m[f"step_{when}"][0])
        row = np.flatnonzero(h["step"] == step)
        assert row.size == 1, when
        i = int(row[0])
        st = m[f"state_{when}"][0]
        assert set(np.unique(st)) <= {0, 1, 2}
        assert np.count_nonzero(st == STUCK) == h["n_stuck"][i], when
        assert np.count_nonzero(st == LIFTED) == h["n_lifted"][i], when
        assert h["A"][i] == pytest.approx(float(m["trib"][st != STUCK].sum()), rel=1e-12, abs=1e-15), when
        assert m[f"t_{when}"][0] == pytest.approx(h["t"][i], rel=1e-12)
    # the whole base is unstuck at the start; fewer than half of the nodes at the end
    assert np.all(m["state_start"][0] != STUCK)
    assert np.count_nonzero(m["state_end"][0] != STUCK) < 0.5 * m["x"].size
    assert s["A_c"][0] == pytest.approx(float(m["trib"][m["state_before"][0] != STUCK].sum()), rel=1e-12)
    ev = s["events"][0]
    assert ev["n_stuck_start"] == 0 and ev["n_stuck_end"] == np.count_nonzero(m["state_end"][0] == STUCK)
    assert m["nucleation_x"][0] == pytest.approx(ev["nucleation_x"])
    # slip is measured from the start of the push and grows through the bulk slip
    assert np.all(m["slip_end"][0] >= m["slip_start"][0] - 1e-15) and np.max(m["slip_end"][0]) > 0


def test_the_slipped_area_is_bounded_and_A_c_is_the_area_before_the_bulk_slip(run):
    out, _ = run
    h, s, m = _history(out), _summary(out), _maps(out)
    LW = L * W
    assert float(m["trib"].sum()) == pytest.approx(LW, rel=1e-12)
    assert np.all(h["A"] >= 0) and np.max(h["A"]) <= LW * (1 + 1e-12)
    assert np.all(h["A_x_extent"] <= L + 1e-12) and np.all(h["A_y_extent"] <= W + 1e-12)
    ev = s["events"][0]
    before = np.flatnonzero(h["t"] < ev["start_t"])[-1]
    assert s["A_c"][0] == pytest.approx(h["A"][before], rel=1e-12) and 0.0 < s["A_c"][0] <= LW
    assert s["A_c_over_LW"][0] == pytest.approx(s["A_c"][0] / LW)
    qs = s["A_c_quasi_static"][0]
    assert qs is not None and 0.0 <= qs <= s["A_c"][0] + 1e-15
    i = int(np.flatnonzero(h["t"] == ev["t_A_c_quasi_static"])[0])
    assert h["A"][i] == pytest.approx(qs, rel=1e-12) and h["max_slip_rate"][i] <= s["fast_rate"]
    # μ_M of the cycle is the largest ratio up to the end of its bulk slip
    cyc = h["t"] <= ev["end_t"]
    assert s["mu_M"][0] == pytest.approx(float(np.max(h["ratio"][cyc])), rel=1e-12)


def test_a_symmetric_push_gives_base_maps_symmetric_about_the_mid_width(run):
    """The rod spans the whole width: every base map is even in y − W/2, to round-off."""
    out, _ = run
    m = _maps(out)
    key = {(round(a, 9), round(b, 9)): i for i, (a, b) in enumerate(zip(m["x"], m["y"]))}
    mirror = np.array([key[(round(a, 9), round(W - b, 9))] for a, b in zip(m["x"], m["y"])])
    assert np.any(mirror != np.arange(mirror.size))
    for when in ("before", "start", "end"):
        assert np.array_equal(m[f"state_{when}"], m[f"state_{when}"][:, mirror]), when
        for f in ("slip", "slip_rate"):
            a = m[f"{f}_{when}"]
            assert np.max(np.abs(a - a[:, mirror])) <= 1e-9 * np.max(np.abs(a)), (f, when)
    assert m["nucleation_y"][0] == pytest.approx(W / 2, abs=1e-12)


def test_vtk_snapshots_carry_the_base_fields_of_the_maps(run):
    """The snapshot at the bulk-slip start holds base_state, slip and slip_rate on the friction nodes,
    equal to the base map at that step (−1 / NaN elsewhere)."""
    import meshio
    out, _ = run
    m = _maps(out)
    coll = ET.parse(out / "fields.pvd").getroot().find("Collection")
    files = {float(d.get("timestep")): d.get("file") for d in coll}
    t0 = float(m["t_start"][0])
    assert t0 in files
    mesh = meshio.read(out / files[t0])
    assert mesh.cells[0].type == "hexahedron"
    pd = mesh.point_data
    assert {"base_state", "slip", "slip_rate", "base_stuck", "base_slipping"} <= set(pd)
    p = mesh.points
    on = np.abs(p[:, 2]) < 1e-12
    idx = {(round(a, 9), round(b, 9)): i for i, (a, b) in enumerate(zip(m["x"], m["y"]))}
    nodes = np.flatnonzero(on)
    order = np.array([idx[(round(p[n, 0], 9), round(p[n, 1], 9))] for n in nodes])
    assert np.array_equal(np.asarray(pd["base_state"]).ravel()[nodes], m["state_start"][0][order])
    np.testing.assert_allclose(np.asarray(pd["slip"]).ravel()[nodes], m["slip_start"][0][order], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(pd["slip_rate"]).ravel()[nodes], m["slip_rate_start"][0][order],
                               rtol=1e-12)
    off = ~on
    assert np.all(np.asarray(pd["base_state"]).ravel()[off] == -1)
    assert np.all(np.isnan(np.asarray(pd["slip"]).ravel()[off]))


@pytest.fixture(scope="module")
def long_run(tmp_path_factory):
    """A longer, narrow block (L = 3, W = 0.5, H/4) with plots and VTK off, run from Python with the
    progress bar on: (result, folder, what went to stderr).  Its loading has arrested precursors."""
    import contextlib
    import io
    raw = {"meta": {"model": "block3d"}, "geometry": {"L": 3.0, "W": 0.5, "h": 0.25},
           "mesh": {"element_size": 0.25},
           "loading": {"preload_time": 5.0, "ramp_time": 5.0, "V": 1e-4, "n_slip_events": 1},
           "output": {"vtk": False, "plots": False}}
    out = tmp_path_factory.mktemp("b3long") / "run"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        res = simulate(validate(raw), out=out, progress=True)
    return res, out, err.getvalue()


def test_plots_and_vtk_off_write_neither_and_progress_shows_a_bar(long_run):
    res, out, err = long_run
    assert "bulk slips" in err
    assert not (out / "plots").exists()
    assert not (out / "fields.pvd").exists() and not (out / "fields").exists()
    for name in ("summary.json", "history.csv", "precursors.csv", "base_maps.npz", "config.toml"):
        assert (out / name).is_file(), name
    assert res.summary["n_slip_events"] == 1
    assert set(res.base_maps) >= {"state_start", "slip_rate_end", "precursor_state"}


def test_the_precursor_catalogue_of_a_run(long_run):
    """Each catalogued precursor: in precursors.csv as in summary.json, grown by at least two element
    areas, arrested before the bulk slip at the history's F_T/F_N, nucleated on the base, and its map's
    unstuck area is its largest A."""
    res, out, _ = long_run
    s, h, LW = _summary(out), _history(out), 3.0 * 0.5
    pre = s["precursors"]
    assert s["n_precursors"] == len(pre) >= 1
    rows = np.genfromtxt(out / "precursors.csv", delimiter=",", names=True, ndmin=1)
    assert len(rows) == len(pre)
    m = _maps(out)
    start = s["events"][0]["start_t"]
    for k, p in enumerate(pre):
        for col in PRECURSOR_COLUMNS:
            assert float(rows[col][k]) == pytest.approx(float(p[col]), rel=1e-12, abs=1e-300), col
        assert p["A"] - p["A_pre"] >= s["min_precursor_area"] * (1 - 1e-9)
        assert 0.0 < p["A"] <= LW and p["start_t"] < p["end_t"] < start
        assert 0.0 <= p["nucleation_x"] <= 3.0 and 0.0 <= p["nucleation_y"] <= 0.5
        i = int(np.flatnonzero(h["t"] == p["end_t"])[0])
        assert h["ratio"][i] == pytest.approx(p["ratio_end"], rel=1e-12)
        st = m["precursor_state"][k]
        assert float(m["trib"][st != STUCK].sum()) == pytest.approx(p["A"], rel=1e-12)
        j = int(np.flatnonzero(h["step"] == m["precursor_step"][k])[0])
        assert h["A"][j] == pytest.approx(p["A"], rel=1e-12)
    # without a folder nothing is written, and the result is the same
    again = simulate(res.config)
    assert again.run_dir is None and again.summary["mu_M"] == res.summary["mu_M"]
    assert again.summary["precursors"] == res.summary["precursors"]


# ----------------------------------------------------------------------------- the observer alone
def _fake_observer():
    """Observer3D on a 3 × 3 base of unit area (2 × 2 elements) with no FEM behind it."""
    xs = np.array([0.0, 0.5, 1.0])
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    xy = np.column_stack([X.ravel(), Y.ravel()])
    w = np.array([0.25, 0.5, 0.25])
    trib = np.outer(w, w).ravel()
    nb = xy.shape[0]
    import scipy.sparse as sp
    ops = SimpleNamespace(n_base_nodes=nb, n_tangential=2, base_xy=xy, trib=trib, base_x=np.arange(2 * nb),
                          L=1.0, W=1.0, nx=2, ny=2, K=sp.csr_matrix((2 * nb, 2 * nb)), m=np.ones(2 * nb))
    cfg = SimpleNamespace(geometry=SimpleNamespace(L=1.0, W=1.0, H=1.0), loading=SimpleNamespace(P_ext=0.01, V=1e-4),
                          output=SimpleNamespace(history_every=1), friction=SimpleNamespace(v_c=1e-3),
                          material=SimpleNamespace(E=1.0, nu=0.25, rho=1.0))
    return Observer3D(ops, cfg, t_push=1.0), xy


def _state(step, t, xy, unstuck=(), lifted=(), F_T=0.0, speed=5e-4):
    nb = xy.shape[0]
    st = np.zeros(nb, np.int8)
    vb = np.zeros(2 * nb)
    for i in unstuck:
        st[i] = 1
        vb[i] = speed
    for i in lifted:
        st[i] = 2
    u = np.zeros(2 * nb)
    u[:nb] = 0.01 * t
    return SimpleNamespace(step=step, t=t, dt=0.1, u=u, v=np.zeros(2 * nb), U=max(t - 1.0, 0.0), F_T=F_T,
                           state=st, v_base=vb, f_base=np.zeros(2 * nb), dW_rod=0.0, dW_top=0.0, dD_visc=0.0,
                           dD_fric=0.0, dD_num=0.0, momentum_x=0.0, extra={"momentum_rate": 0.0, "Ku": u * 0})


def test_observer_catalogues_a_precursor_and_locates_the_bulk_slip_nucleation():
    """A precursor from the x = 0 edge grows to the middle column and heals (catalogued, with its area,
    extents and nucleation point); then a patch at the centre grows into a bulk slip, which ends when
    fewer than half of the nodes are unstuck."""
    obs, xy = _fake_observer()
    col = {c: [i for i in range(9) if xy[i, 0] == c] for c in (0.0, 0.5, 1.0)}
    centre = [i for i in range(9) if xy[i, 0] == 0.5 and xy[i, 1] == 0.5]
    seq = [(0.5, (), (), 0.0),                                  # preload
           (1.5, col[0.0], (), 0.001),                          # the edge comes unstuck
           (1.6, col[0.0] + col[0.5], (), 0.002),              # grows to A = 0.75
           (1.7, (), (), 0.0025),                               # heals: arrested
           (1.8, centre, (), 0.0030),                           # a new patch at the centre
           (1.9, col[0.0] + col[0.5], col[1.0], 0.0035),       # everything unstuck (the far edge lifted)
           (2.0, centre, (), 0.0020)]                           # below half: the bulk slip ends
    for k, (t, un, li, F_T) in enumerate(seq):
        obs.observe(_state(k + 1, t, xy, un, li, F_T))
    s = obs.summary()
    assert s["n_precursors"] == 1
    p = s["precursors"][0]
    assert p["A"] == pytest.approx(0.75) and p["A_pre"] == 0.0
    assert (p["A_x_extent"], p["A_y_extent"]) == (0.5, 1.0)
    assert (p["nucleation_x"], p["nucleation_y"]) == (0.0, 0.5)
    assert p["start_t"] == 1.5 and p["end_t"] == 1.7 and p["quasi_static"]
    assert p["ratio_end"] == pytest.approx(0.0025 / 0.01)
    assert s["n_slip_events"] == s["n_slip_events_ended"] == 1
    ev = s["events"][0]
    assert (ev["nucleation_x"], ev["nucleation_y"], ev["nucleation_t"]) == (0.5, 0.5, 1.8)
    assert ev["A_c"] == pytest.approx(0.25) and ev["start_t"] == 1.9 and ev["end_t"] == 2.0
    assert s["mu_M"] == [pytest.approx(0.35)]
    assert (ev["n_stuck_start"], ev["n_slipping_start"], ev["n_lifted_start"]) == (0, 6, 3)
    m = obs.base_maps()
    assert m["step_before"][0] == 5 and m["step_start"][0] == 6 and m["step_end"][0] == 7
    assert np.count_nonzero(m["state_before"][0] != STUCK) == 1
    assert np.count_nonzero(m["state_start"][0] == LIFTED) == 3
    h = obs.history()
    assert len(h["t"]) == len(seq)
    np.testing.assert_allclose(h["A"], [0.0, 0.25, 0.75, 0.0, 0.25, 1.0, 0.25])
    assert list(h["n_stuck"]) == [9, 6, 3, 9, 8, 0, 8]
    # the slip counts from the start of the push (the last preload step)
    np.testing.assert_allclose(m["slip_before"][0], 0.01 * (1.8 - 0.5), rtol=1e-12)
    # the last quasi-static step before the bulk slip is the one before it (all slip here at 5e-4 ≤ v_c)
    assert s["A_c_quasi_static"][0] == pytest.approx(0.25) and not math.isnan(ev["t_A_c_quasi_static"])
    # the precursor's map is the base at its largest area
    assert m["precursor_step"].tolist() == [3] and m["precursor_state"].shape == (1, 9)
    assert float(m["trib"][m["precursor_state"][0] != STUCK].sum()) == pytest.approx(p["A"])
    assert np.count_nonzero(m["precursor_slip_rate"][0] > 0) == 6
    tbl = obs.precursor_table()
    assert list(tbl) == list(PRECURSOR_COLUMNS) and tbl["A"].tolist() == [pytest.approx(0.75)]


def test_front_x_is_the_2d_rule_row_by_row():
    """front_x: per row of equal y the leading run of unstuck nodes from x = 0 (midpoint convention), averaged
    over the rows; a detached unstuck node ahead of the run does not count (the x-extent would)."""
    obs, xy = _fake_observer()
    un = np.zeros(xy.shape[0], bool)
    assert obs.front_x(un) == 0.0
    # row y = 0: x = 0 and 0.5 unstuck -> 0.75; row y = 0.5: all -> L = 1; row y = 1: only x = 1 (detached) -> 0
    for x, y in ((0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5), (1.0, 0.5), (1.0, 1.0)):
        un[np.flatnonzero((xy[:, 0] == x) & (xy[:, 1] == y))] = True
    assert obs.front_x(un) == pytest.approx((0.75 + 1.0 + 0.0) / 3)
    A, ax, ay = obs.slipped(un)
    assert ax == 1.0          # the extent spans the detached node


def test_the_front_rule_of_the_summary_is_the_rule_applied_to_the_saved_switch_times(run):
    """summary.json's A_c_front_over_LW and ell_c_front are front_rule on the switch times base_maps.npz
    holds (the same numbers the sweep's rows compute from the maps), and lie in [0, 1]·(LW) and [0, L]."""
    from frictionfem.block3d.observables import FRONT_SLOW, FRONT_WINDOW, front_rule_of_maps
    out, _ = run
    s, z = _summary(out), _maps(out)
    c_s = math.sqrt(1.0 / (2.0 * 1.34))
    (per,) = front_rule_of_maps(z, W, 1.0, L, c_s, ((FRONT_SLOW, FRONT_WINDOW),))
    assert len(per) == s["n_slip_events"] == 1
    assert s["A_c_front_over_LW"] == pytest.approx([a for a, _ in per], abs=1e-12)
    assert s["ell_c_front"] == pytest.approx([e for _, e in per], abs=1e-12)
    assert 0.0 <= s["A_c_front_over_LW"][0] <= 1.0 + 1e-9 and 0.0 <= s["ell_c_front"][0] <= L
    ev = s["events"][0]
    assert ev["t_A_c_front"] <= ev["start_t"]
