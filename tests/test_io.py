"""Tests of the I/O layer: run folders, atomic writers, VTK output, plots."""

from __future__ import annotations

import csv
import json
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from frictionfem.io import plots
from frictionfem.io.rundir import (
    CsvAppender,
    RunDirExists,
    prepare_run_dir,
    save_npz_atomic,
    write_csv_atomic,
    write_json_atomic,
    write_text_atomic,
)
from frictionfem.io.vtk import PVDWriter, write_vtu

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def quad_mesh(nx: int = 4, nz: int = 2, L: float = 2.0, H: float = 0.5):
    """Structured Q1 mesh of [0, L] x [0, H], counter-clockwise quads."""
    x, z = np.meshgrid(np.linspace(0.0, L, nx + 1), np.linspace(0.0, H, nz + 1))
    points = np.column_stack([x.ravel(), z.ravel()])
    cells = []
    for j in range(nz):
        for i in range(nx):
            n0 = j * (nx + 1) + i
            cells.append([n0, n0 + 1, n0 + nx + 2, n0 + nx + 1])
    return points, np.array(cells)


# --------------------------------------------------------------------------
# prepare_run_dir
# --------------------------------------------------------------------------
def test_prepare_run_dir_creates_nested(tmp_path):
    out = prepare_run_dir(tmp_path / "a" / "b" / "run")
    assert out == tmp_path / "a" / "b" / "run"
    assert out.is_dir() and listing(out) == []


def test_prepare_run_dir_accepts_empty_existing(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    assert prepare_run_dir(run) == run
    assert run.is_dir()


def test_prepare_run_dir_refuses_non_empty(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "old.txt").write_text("keep me")
    with pytest.raises(RunDirExists) as info:
        prepare_run_dir(run)
    assert isinstance(info.value, FileExistsError)
    msg = str(info.value)
    assert "--force" in msg and "--out" in msg and str(run) in msg
    assert (run / "old.txt").read_text() == "keep me"


def test_prepare_run_dir_force_clears_only_that_folder(tmp_path):
    run = tmp_path / "run"
    (run / "sub" / "deeper").mkdir(parents=True)
    (run / "old.txt").write_text("x")
    (run / "sub" / "deeper" / "f.bin").write_bytes(b"\0")
    (run / ".hidden").write_text("h")
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "precious.txt").write_text("do not delete")
    sibling = tmp_path / "sibling.txt"
    sibling.write_text("sibling")
    (run / "link").symlink_to(outside, target_is_directory=True)

    assert prepare_run_dir(run, force=True) == run
    assert run.is_dir() and listing(run) == []
    assert (outside / "precious.txt").read_text() == "do not delete"
    assert sibling.read_text() == "sibling"


def test_prepare_run_dir_force_refuses_cwd(tmp_path, monkeypatch):
    (tmp_path / "important.txt").write_text("x")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError):
        prepare_run_dir(".", force=True)
    assert (tmp_path / "important.txt").exists()


def test_prepare_run_dir_rejects_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(NotADirectoryError):
        prepare_run_dir(f, force=True)
    assert f.read_text() == "x"


# --------------------------------------------------------------------------
# atomic writers
# --------------------------------------------------------------------------
def test_write_text_atomic_roundtrip(tmp_path):
    p = tmp_path / "notes.txt"
    text = "μ_S = 0.5\nline 2\r\nno newline at end"
    assert write_text_atomic(p, text) == p
    assert p.read_bytes().decode("utf-8") == text
    write_text_atomic(p, "second")
    assert p.read_text() == "second"
    assert listing(tmp_path) == ["notes.txt"]


def test_write_json_atomic_numpy_and_nan(tmp_path):
    p = tmp_path / "meta.json"
    obj = {
        "f64": np.float64(0.1) + np.float64(0.2),
        "f32": np.float32(1.5),
        "i64": np.int64(2**40),
        "b": np.bool_(True),
        "nan": float("nan"),
        "np_nan": np.float64("nan"),
        "arr": np.array([[1.0, np.nan], [3.0, 4.0]]),
        "ints": np.arange(3, dtype=np.int32),
        "nested": {"t": (np.float64(1.0), [np.int8(3)])},
        "path": Path("a/b"),
        "none": None,
        "s": "text",
    }
    write_json_atomic(p, obj)
    text = p.read_text()
    back = json.loads(text)  # strict: no NaN literal allowed
    assert "NaN" not in text
    assert text.startswith('{\n  "')  # indent=2
    assert back["f64"] == 0.1 + 0.2  # full precision
    assert back["f32"] == 1.5
    assert back["i64"] == 2**40 and isinstance(back["i64"], int)
    assert back["b"] is True
    assert back["nan"] is None and back["np_nan"] is None
    assert back["arr"] == [[1.0, None], [3.0, 4.0]]
    assert back["ints"] == [0, 1, 2]
    assert back["nested"] == {"t": [1.0, [3]]}
    assert back["path"] == "a/b"
    assert back["none"] is None and back["s"] == "text"
    assert listing(tmp_path) == ["meta.json"]


def test_write_json_atomic_failure_keeps_existing(tmp_path):
    p = tmp_path / "meta.json"
    write_json_atomic(p, {"a": 1})
    before = p.read_bytes()
    with pytest.raises(TypeError):
        write_json_atomic(p, {"a": 2, "bad": object()})
    assert p.read_bytes() == before
    assert listing(tmp_path) == ["meta.json"]


def test_atomic_failure_during_write_keeps_existing(tmp_path, monkeypatch):
    """An error after the temp file is written (here: fsync) must not touch the target."""
    p = tmp_path / "data.csv"
    write_csv_atomic(p, {"a": [1.0, 2.0]})
    before = p.read_bytes()

    def broken_fsync(fd):
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="disk on fire"):
        write_csv_atomic(p, {"a": [3.0, 4.0, 5.0]})
    with pytest.raises(OSError, match="disk on fire"):
        write_json_atomic(tmp_path / "new.json", {"a": 1})
    monkeypatch.undo()
    assert p.read_bytes() == before
    assert listing(tmp_path) == ["data.csv"]


def test_write_csv_atomic_full_precision(tmp_path):
    rng = np.random.default_rng(0)
    a = np.concatenate([[0.1 + 0.2, 1 / 3, math.pi * 1e10, 1e-300, -2.5e-7], rng.random(20)])
    b = rng.standard_normal(len(a)) * 1e5
    n = np.arange(len(a))
    p = tmp_path / "series.csv"
    write_csv_atomic(p, {"a": a, "b": list(b), "n": n})
    with open(p, newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["a", "b", "n"]
    data = np.loadtxt(p, delimiter=",", skiprows=1)
    assert data.shape == (len(a), 3)
    np.testing.assert_array_equal(data[:, 0], a)
    np.testing.assert_array_equal(data[:, 1], b)
    np.testing.assert_array_equal(data[:, 2], n)
    rec = np.genfromtxt(p, delimiter=",", names=True)
    np.testing.assert_array_equal(rec["a"], a)
    assert listing(tmp_path) == ["series.csv"]


def test_write_csv_atomic_rejects_ragged(tmp_path):
    p = tmp_path / "x.csv"
    with pytest.raises(ValueError):
        write_csv_atomic(p, {"a": [1, 2, 3], "b": [1, 2]})
    assert not p.exists() and listing(tmp_path) == []


@pytest.mark.parametrize("name", ["fields.npz", "fields", "fields.bin"])
def test_save_npz_atomic_exact_name(tmp_path, name):
    p = tmp_path / name
    u = np.random.default_rng(1).random((5, 2))
    ids = np.arange(4, dtype=np.int32)
    flags = np.array([True, False])
    assert save_npz_atomic(p, u=u, ids=ids, flags=flags) == p
    assert listing(tmp_path) == [name]
    with np.load(p) as d:
        assert sorted(d.files) == ["flags", "ids", "u"]
        np.testing.assert_array_equal(d["u"], u)
        assert d["ids"].dtype == np.int32 and d["flags"].dtype == bool
        np.testing.assert_array_equal(d["ids"], ids)
        np.testing.assert_array_equal(d["flags"], flags)


# --------------------------------------------------------------------------
# CsvAppender
# --------------------------------------------------------------------------
def read_rows(p: Path) -> list[list[str]]:
    with open(p, newline="") as fh:
        return list(csv.reader(fh))


def test_csv_appender_rows_visible_before_close(tmp_path):
    p = tmp_path / "log.csv"
    app = CsvAppender(p, ["t", "ratio", "n"])
    assert read_rows(p) == [["t", "ratio", "n"]]
    values = [(0.0, 0.1 + 0.2, 1), (1 / 3, 2 / 3, 2), (1e-9, np.float64(np.pi), np.int64(3))]
    for k, (t, r, n) in enumerate(values, start=1):
        app.append({"t": t, "ratio": r, "n": n})
        rows = read_rows(p)  # read through another handle, before close
        assert len(rows) == 1 + k
        assert float(rows[-1][0]) == float(t)
        assert float(rows[-1][1]) == float(r)
        assert int(rows[-1][2]) == int(n)
    assert not app.closed
    app.close()
    assert app.closed
    with pytest.raises(ValueError):
        app.append({"t": 9.0})


def test_csv_appender_context_missing_extra_and_resume(tmp_path):
    p = tmp_path / "log.csv"
    with CsvAppender(p, ["a", "b"]) as app:
        app.append({"a": 1.5})  # missing b -> empty cell
        with pytest.raises(ValueError):
            app.append({"a": 1.0, "c": 2.0})
    assert app.closed
    assert read_rows(p) == [["a", "b"], ["1.5", ""]]
    with CsvAppender(p, ["a", "b"]) as app:  # same header: resume
        app.append({"a": 2.0, "b": 3.0})
    assert read_rows(p) == [["a", "b"], ["1.5", ""], ["2.0", "3.0"]]
    with pytest.raises(ValueError):
        CsvAppender(p, ["x", "y"])


# --------------------------------------------------------------------------
# VTK
# --------------------------------------------------------------------------
def snapshot_data(points, cells, t):
    x, z = points[:, 0], points[:, 1]
    u = np.column_stack([0.01 * t * z, -0.005 * t * x])
    return {
        "displacement": u,
        "von_mises": t * x * (1.0 + z),
        "stuck": x < 1.0,
        "node_id": np.arange(len(points)),
    }, {
        "traction": np.column_stack([np.full(len(cells), t), np.arange(len(cells), dtype=float)]),
        "cell_flag": np.arange(len(cells)) % 2 == 0,
    }


@pytest.mark.parametrize("compression", ["zlib", None])
def test_pvd_writer_series(tmp_path, compression):
    import meshio

    points, cells = quad_mesh()
    times = [0.0, 0.125, 0.3, 1e-3 + 0.3]
    w = PVDWriter(tmp_path, compression=compression)
    written = []
    for k, t in enumerate(times):
        pdata, cdata = snapshot_data(points, cells, t)
        written.append(w.write(t, points, cells, point_data=pdata, cell_data=cdata))
        # after every snapshot the collection is valid and complete so far
        root = ET.parse(tmp_path / "fields.pvd").getroot()
        assert len(root.findall("./Collection/DataSet")) == k + 1

    assert w.pvd_path == tmp_path / "fields.pvd"
    assert [p.name for p in written] == [f"fields_{k:05d}.vtu" for k in range(len(times))]
    root = ET.parse(tmp_path / "fields.pvd").getroot()
    assert root.tag == "VTKFile"
    assert root.get("type") == "Collection" and root.get("version") == "0.1"
    ds = root.findall("./Collection/DataSet")
    assert len(ds) == len(times)
    assert [float(d.get("timestep")) for d in ds] == times
    for k, d in enumerate(ds):
        rel = d.get("file")
        assert rel == f"fields/fields_{k:05d}.vtu"
        assert not os.path.isabs(rel)
        assert (tmp_path / rel).is_file()
        assert d.get("part") == "0" and d.get("group") == ""
    # no stray temporary files
    assert listing(tmp_path) == ["fields", "fields.pvd"]
    assert listing(tmp_path / "fields") == [f"fields_{k:05d}.vtu" for k in range(len(times))]

    # read the last snapshot back with meshio: identical values, padded vectors
    m = meshio.read(written[-1])
    pdata, cdata = snapshot_data(points, cells, times[-1])
    assert m.points.shape == (len(points), 3)
    np.testing.assert_array_equal(m.points[:, :2], points)
    np.testing.assert_array_equal(m.points[:, 2], 0.0)
    np.testing.assert_array_equal(m.cells_dict["quad"], cells)
    disp = m.point_data["displacement"]
    assert disp.shape == (len(points), 3)
    np.testing.assert_array_equal(disp[:, :2], pdata["displacement"])
    np.testing.assert_array_equal(disp[:, 2], 0.0)
    np.testing.assert_array_equal(m.point_data["von_mises"], pdata["von_mises"])
    assert m.point_data["stuck"].dtype == np.int8
    np.testing.assert_array_equal(m.point_data["stuck"], pdata["stuck"].astype(np.int8))
    assert m.point_data["node_id"].dtype == np.int32
    tr = m.cell_data["traction"][0]
    assert tr.shape == (len(cells), 3)
    np.testing.assert_array_equal(tr[:, :2], cdata["traction"])
    np.testing.assert_array_equal(tr[:, 2], 0.0)
    assert m.cell_data["cell_flag"][0].dtype == np.int8


def test_pvd_readable_by_pyvista(tmp_path):
    import pyvista

    points, cells = quad_mesh()
    times = [0.0, 0.5, 2.0]
    w = PVDWriter(tmp_path, name="snap")
    for t in times:
        pdata, cdata = snapshot_data(points, cells, t)
        w.write(t, points, cells, point_data=pdata, cell_data=cdata)
    assert (tmp_path / "snap.pvd").is_file()
    reader = pyvista.get_reader(str(tmp_path / "snap.pvd"))
    np.testing.assert_array_equal(reader.time_values, times)
    reader.set_active_time_value(times[-1])
    block = reader.read()
    grid = block[0]
    assert grid.n_points == len(points) and grid.n_cells == len(cells)
    disp = np.asarray(grid.point_data["displacement"])
    assert disp.shape == (len(points), 3)
    pdata, _ = snapshot_data(points, cells, times[-1])
    np.testing.assert_array_equal(disp[:, :2], pdata["displacement"])
    assert np.asarray(grid.cell_data["traction"]).shape == (len(cells), 3)


def test_pvd_writer_repeated_and_decreasing_times(tmp_path):
    points, cells = quad_mesh(2, 1)
    w = PVDWriter(tmp_path / "nudge")
    w.write(1.0, points, cells)
    w.write(1.0, points, cells)  # repeated: nudged
    assert len(w) == 2 and w.times[1] > w.times[0] and w.times[1] == pytest.approx(1.0)
    stored = [float(d.get("timestep")) for d in
              ET.parse(w.pvd_path).getroot().iter("DataSet")]
    assert stored == w.times and stored[1] > stored[0]
    with pytest.raises(ValueError):
        w.write(0.5, points, cells)  # going back in time

    s = PVDWriter(tmp_path / "skip", on_repeat="skip")
    first = s.write(0.0, points, cells)
    assert s.write(0.0, points, cells) == first
    assert len(s) == 1 and len(ET.parse(s.pvd_path).getroot().findall("./Collection/DataSet")) == 1

    e = PVDWriter(tmp_path / "err", on_repeat="error")
    e.write(0.0, points, cells)
    with pytest.raises(ValueError):
        e.write(0.0, points, cells)


def test_write_vtu_validation(tmp_path):
    points, cells = quad_mesh(2, 1)
    with pytest.raises(ValueError, match="clockwise"):
        write_vtu(tmp_path / "cw.vtu", points, cells[:, ::-1])
    with pytest.raises(ValueError):
        write_vtu(tmp_path / "bad.vtu", points, cells, point_data={"u": np.zeros(len(points) + 1)})
    with pytest.raises(ValueError):
        write_vtu(tmp_path / "idx.vtu", points, cells + len(points))
    assert listing(tmp_path) == []


# --------------------------------------------------------------------------
# plots
# --------------------------------------------------------------------------
def assert_png(p: Path) -> None:
    import matplotlib.image as mpimg

    data = p.read_bytes()
    assert len(data) > 1000
    assert data[:8] == PNG_MAGIC
    img = mpimg.imread(p)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    assert 300 <= img.shape[0] <= 3000 and 300 <= img.shape[1] <= 3000
    assert float(np.ptp(img[..., :3])) > 0.1  # not a blank image
    assert not [q for q in p.parent.iterdir() if q.name.startswith(".")]


def test_plot_ratio_vs_U(tmp_path):
    U = np.linspace(0.0, 1e-3, 400)
    ratio = 0.4 + 0.1 * np.abs(np.sin(U * 2e4))
    peaks = np.argsort(ratio)[-4:]
    p = plots.plot_ratio_vs_U(tmp_path / "ratio.png", U, ratio, U[peaks], ratio[peaks],
                              mu_S=0.5, mu_K=0.3, title="stick-slip")
    assert p == tmp_path / "ratio.png"
    assert_png(p)
    assert_png(plots.plot_ratio_vs_U(tmp_path / "plain.png", U, ratio))


def test_plot_front(tmp_path):
    ratio = np.linspace(0.3, 0.5, 100)
    ell = np.clip((ratio - 0.3) / 0.2, 0, 1) ** 2
    p = plots.plot_front(tmp_path / "front.png", ratio, ell, [0.4, 0.45], [0.2, 0.5],
                         ell_c=[0.3, 0.6], title="front")
    assert_png(p)
    assert_png(plots.plot_front(tmp_path / "front1.png", ratio, ell, ell_c=0.25))


def test_plot_xt(tmp_path):
    x = np.linspace(0.0, 1.0, 30)
    t = np.cumsum(np.random.default_rng(2).random(40))  # non-uniform
    field = np.exp(-((x[None, :] - t[:, None] / t.max()) ** 2) / 0.01)
    field[:5] = 0.0  # zeros must be clipped to the floor on a log scale
    field[6, 3] = np.nan
    assert_png(plots.plot_xt(tmp_path / "xt.png", x, t, field, title="slip rate"))
    assert_png(plots.plot_xt(tmp_path / "xt_lin.png", x, t, field, label="slip", log=False))
    with pytest.raises(ValueError):
        plots.plot_xt(tmp_path / "bad.png", x, t, field.T)


def test_plot_series(tmp_path):
    t = np.linspace(0.0, 2.0, 50)
    series = {"kinetic": t**2, "elastic": np.sin(t) + 1, "dissipated": t}
    assert_png(plots.plot_series(tmp_path / "energy.png", t, series,
                                 "t (s)", "energy (J/m)", title="budget"))
    with pytest.raises(ValueError):
        plots.plot_series(tmp_path / "bad.png", t, {"x": t[:-1]}, "t (s)", "y")
    assert not (tmp_path / "bad.png").exists()
