"""VTK output of quad- and hexahedron-mesh fields for ParaView.

:func:`write_vtu` writes one unstructured-grid file (``.vtu``) of a Q1 quad
(2D block) or trilinear hexahedron (3D block) mesh with point and cell data; :class:`PVDWriter` writes a time series of
them plus a ParaView collection file (``.pvd``) that lists the snapshots with
their times::

    run_dir/
        fields.pvd                  # rewritten after every snapshot
        fields/fields_00000.vtu
        fields/fields_00001.vtu
        ...

Open ``fields.pvd`` in ParaView (or with ``pyvista.get_reader``) to step
through time.  Every file is written atomically, so an interrupted run
leaves a valid ``.pvd`` that lists only complete snapshots.

Conventions
-----------
* points are ``(N, 2)`` (x, z) or ``(N, 3)``; 2-D points get a zero third
  coordinate.
* cells are ``(M, 4)`` node indices of quadrilaterals (``VTK_QUAD``) in
  counter-clockwise order, or ``(M, 8)`` node indices of hexahedra
  (``VTK_HEXAHEDRON``, VTK's node order).
* 2-component vectors (``(N, 2)`` or ``(M, 2)``) are padded with a zero
  third component so that ParaView's *Warp By Vector* and glyph filters
  accept them; ``(N, 1)`` arrays become scalars; other widths are kept.
* bool arrays are stored as ``int8`` and integer arrays as ``int32``
  (``int64`` if the values do not fit), floats as ``float64`` (``float32``
  is kept), which ParaView reads without conversion.

This module knows nothing about the physics.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import meshio
import numpy as np

from .rundir import atomic_path, write_text_atomic

__all__ = ["write_vtu", "PVDWriter", "prepare_points", "prepare_array", "pvd_text"]


# --------------------------------------------------------------------------
# array preparation
# --------------------------------------------------------------------------
def prepare_points(points: Any) -> np.ndarray:
    """Return points as a C-contiguous ``(N, 3)`` float64 array.

    Parameters
    ----------
    points : array-like, shape (N, 2) or (N, 3)
        Node coordinates; 2-D points get ``z = 0`` as third coordinate.

    Returns
    -------
    numpy.ndarray, shape (N, 3)

    Raises
    ------
    ValueError
        Wrong shape or non-finite coordinates.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (N, 2) or (N, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points contain NaN or inf")
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    return np.ascontiguousarray(p)


#: meshio's cell type for each number of nodes per cell
CELL_TYPES = {4: "quad", 8: "hexahedron"}


def _prepare_cells(cells: Any, n_points: int) -> np.ndarray:
    c = np.asarray(cells)
    if c.ndim != 2 or c.shape[1] not in CELL_TYPES:
        raise ValueError(f"cells must have shape (M, 4) (quads) or (M, 8) (hexahedra), got {c.shape}")
    if c.size and c.dtype.kind not in "iu":
        if not np.all(np.asarray(c) == np.round(c)):
            raise ValueError("cells must hold integer node indices")
    c = c.astype(np.int64)
    if c.size and (c.min() < 0 or c.max() >= n_points):
        raise ValueError(
            f"cell node indices must lie in [0, {n_points - 1}], "
            f"got [{c.min()}, {c.max()}]"
        )
    return np.ascontiguousarray(c)


def _signed_areas(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Shoelace signed area of each quad in the x-y plane (positive if CCW)."""
    x = points[cells, 0]
    y = points[cells, 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)


def prepare_array(values: Any, n: int, name: str = "array") -> np.ndarray:
    """Convert a point/cell data array to what the VTU file stores.

    Parameters
    ----------
    values : array-like, shape (n,) or (n, k)
        Data, one entry (scalar or row) per point or per cell.
    n : int
        Number of points (for point data) or cells (for cell data).
    name : str
        Array name, for error messages.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` for scalars and ``(n, 1)`` input; ``(n, 3)`` for 2-component
        vectors (zero-padded); ``(n, k)`` otherwise.  bool -> int8, integer ->
        int32 (int64 if out of range), float16 -> float32, other floats kept.

    Raises
    ------
    ValueError
        Wrong leading dimension or more than two dimensions.
    TypeError
        Unsupported dtype (complex, object, strings...).
    """
    a = np.asarray(values)
    if a.ndim == 0 or a.ndim > 2:
        raise ValueError(f"data array '{name}' must have shape ({n},) or ({n}, k), got {a.shape}")
    if a.shape[0] != n:
        raise ValueError(
            f"data array '{name}' has {a.shape[0]} entries, expected {n} "
            f"(shape {a.shape})"
        )
    kind = a.dtype.kind
    if kind == "b":
        a = a.astype(np.int8)
    elif kind in "iu":
        info = np.iinfo(np.int32)
        if a.size == 0 or (a.min() >= info.min and a.max() <= info.max):
            a = a.astype(np.int32)
        else:
            a = a.astype(np.int64)
    elif kind == "f":
        if a.dtype == np.float16:
            a = a.astype(np.float32)
        elif a.dtype not in (np.float32, np.float64):
            a = a.astype(np.float64)
    else:
        raise TypeError(f"data array '{name}' has unsupported dtype {a.dtype}")
    if a.ndim == 2:
        if a.shape[1] == 1:
            a = a[:, 0]
        elif a.shape[1] == 2:
            a = np.column_stack([a, np.zeros(n, dtype=a.dtype)])
    return np.ascontiguousarray(a)


# --------------------------------------------------------------------------
# single file
# --------------------------------------------------------------------------
def write_vtu(
    path: str | os.PathLike,
    points: Any,
    cells: Any,
    point_data: Mapping[str, Any] | None = None,
    cell_data: Mapping[str, Any] | None = None,
    *,
    binary: bool = True,
    check_orientation: bool = True,
    compression: str | None = "zlib",
) -> Path:
    """Atomically write a quad or hexahedron mesh with data to a VTK ``.vtu`` file.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file (its directory must exist).  The format is always
        VTU XML, whatever the suffix.
    points : array-like, shape (N, 2) or (N, 3)
        Node coordinates.
    cells : array-like of int, shape (M, 4) or (M, 8)
        Quad connectivity, counter-clockwise, or hexahedron connectivity in VTK's order.
    point_data : mapping of str to array-like, optional
        Per-node arrays, ``(N,)`` or ``(N, k)``; see :func:`prepare_array`.
    cell_data : mapping of str to array-like, optional
        Per-cell arrays, ``(M,)`` or ``(M, k)``.
    binary : bool, default True
        Binary zlib-compressed data (ASCII if False; larger, readable).
    compression : {"zlib", None}, default "zlib"
        Compression of the binary data: zlib (about 1.8× smaller files, about 7× slower to
        write a 6,600-node snapshot) or none.
    check_orientation : bool, default True
        For planar meshes (all ``z == 0``), raise ``ValueError`` if a quad is
        clockwise or degenerate (signed area <= 0).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        Inconsistent shapes, bad indices, mis-oriented cells.
    """
    pts = prepare_points(points)
    quads = _prepare_cells(cells, len(pts))
    if check_orientation and quads.shape[1] == 4 and len(quads) and np.all(pts[:, 2] == 0.0):
        area = _signed_areas(pts, quads)
        bad = np.flatnonzero(area <= 0.0)
        if bad.size:
            raise ValueError(
                f"{bad.size} quad(s) are clockwise or degenerate (first: cell "
                f"{bad[0]}, nodes {quads[bad[0]].tolist()}); cells must be "
                "counter-clockwise"
            )
    pdata = {str(k): prepare_array(v, len(pts), str(k)) for k, v in (point_data or {}).items()}
    cdata = {
        str(k): [prepare_array(v, len(quads), str(k))] for k, v in (cell_data or {}).items()
    }
    mesh = meshio.Mesh(pts, [(CELL_TYPES[quads.shape[1]], quads)], point_data=pdata, cell_data=cdata)
    with atomic_path(path) as tmp:
        meshio.write(
            tmp,
            mesh,
            file_format="vtu",
            binary=binary,
            **({"compression": compression} if binary else {}),
        )
    return Path(path)


# --------------------------------------------------------------------------
# time series
# --------------------------------------------------------------------------
def pvd_text(entries: list[tuple[float, str]]) -> str:
    """Build the XML text of a ParaView collection file.

    Parameters
    ----------
    entries : list of (float, str)
        ``(time, relative file path)`` of each dataset, in order.

    Returns
    -------
    str
        Contents of the ``.pvd`` file.
    """
    root = ET.Element(
        "VTKFile", type="Collection", version="0.1", byte_order="LittleEndian"
    )
    coll = ET.SubElement(root, "Collection")
    for t, rel in entries:
        ET.SubElement(
            coll, "DataSet", timestep=repr(float(t)), group="", part="0", file=rel
        )
    ET.indent(root, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


class PVDWriter:
    """Write a time series of quad- or hexahedron-mesh snapshots for ParaView.

    Parameters
    ----------
    run_dir : str or os.PathLike
        Run folder (created if needed).  Snapshots go to
        ``run_dir/<name>/<name>_<index:05d>.vtu`` and the collection to
        ``run_dir/<name>.pvd``; existing files with those names are
        overwritten (use :func:`frictionfem.io.rundir.prepare_run_dir` to
        start from a clean folder).
    name : str, default "fields"
        Base name of the collection, its folder and its files.
    on_repeat : {"nudge", "skip", "error"}, default "nudge"
        What to do when a snapshot's time equals the previous one (to
        within ``1e-12`` relative), because a ``.pvd`` needs strictly
        increasing times: ``"nudge"`` stores it at the next representable
        double after the previous time (``numpy.nextafter``; the snapshot is
        kept and the time is unchanged for all practical purposes),
        ``"skip"`` writes nothing and returns the previous snapshot's path,
        ``"error"`` raises ``ValueError``.  A time clearly before the
        previous one always raises ``ValueError``.
    **vtu_kwargs
        Passed to :func:`write_vtu` (``binary``, ``check_orientation``, ``compression``).

    Attributes
    ----------
    pvd_path : pathlib.Path
        The collection file.
    times : list of float
        Times of the snapshots written so far (as stored in the ``.pvd``).
    files : list of pathlib.Path
        Their ``.vtu`` files.

    Examples
    --------
    >>> w = PVDWriter("runs/demo")                              # doctest: +SKIP
    >>> for t, u in history:                                    # doctest: +SKIP
    ...     w.write(t, points, cells, point_data={"displacement": u})
    """

    _REPEAT_POLICIES = ("nudge", "skip", "error")

    def __init__(
        self,
        run_dir: str | os.PathLike,
        name: str = "fields",
        on_repeat: str = "nudge",
        **vtu_kwargs: Any,
    ) -> None:
        if on_repeat not in self._REPEAT_POLICIES:
            raise ValueError(f"on_repeat must be one of {self._REPEAT_POLICIES}, got {on_repeat!r}")
        if not name or any(sep in name for sep in ("/", "\\")) or name in (".", ".."):
            raise ValueError(f"invalid collection name {name!r}")
        self.run_dir = Path(run_dir)
        self.name = name
        self.on_repeat = on_repeat
        self.vtu_kwargs = vtu_kwargs
        self.data_dir = self.run_dir / name
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.pvd_path = self.run_dir / f"{name}.pvd"
        self.times: list[float] = []
        self.files: list[Path] = []
        self._entries: list[tuple[float, str]] = []

    def __len__(self) -> int:
        return len(self.times)

    def _resolve_time(self, t: Any) -> float | None:
        """Time to store for a new snapshot, or None to skip it."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"snapshot time must be finite, got {t}")
        if not self.times:
            return t
        last = self.times[-1]
        if t > last:
            return t
        tol = 1e-12 * max(1.0, abs(last))
        if last - t > tol:
            raise ValueError(
                f"snapshot times must increase: got t={t!r} after t={last!r}"
            )
        if self.on_repeat == "skip":
            return None
        if self.on_repeat == "error":
            raise ValueError(f"snapshot time t={t!r} repeats the previous time {last!r}")
        return float(np.nextafter(last, math.inf))

    def write(
        self,
        t: float,
        points: Any,
        cells: Any,
        point_data: Mapping[str, Any] | None = None,
        cell_data: Mapping[str, Any] | None = None,
    ) -> Path:
        """Write one snapshot and update the ``.pvd`` collection.

        Parameters
        ----------
        t : float
            Time of the snapshot (see ``on_repeat`` for repeated times).
        points : array-like, shape (N, 2) or (N, 3)
            Node coordinates (reference configuration; displacements are
            best given as a point vector for ParaView's *Warp By Vector*).
        cells : array-like of int, shape (M, 4) or (M, 8)
            Quad or hexahedron connectivity (see :func:`write_vtu`).
        point_data, cell_data : mapping of str to array-like, optional
            Arrays per node / per cell; see :func:`write_vtu`.

        Returns
        -------
        pathlib.Path
            The ``.vtu`` file written (with ``on_repeat="skip"`` and a
            repeated time: the previous snapshot's file).
        """
        t_store = self._resolve_time(t)
        if t_store is None:
            return self.files[-1]
        index = len(self.times)
        fname = f"{self.name}_{index:05d}.vtu"
        vtu = self.data_dir / fname
        write_vtu(vtu, points, cells, point_data, cell_data, **self.vtu_kwargs)
        self.times.append(t_store)
        self.files.append(vtu)
        self._entries.append((t_store, f"{self.name}/{fname}"))
        write_text_atomic(self.pvd_path, pvd_text(self._entries))
        return vtu

    def close(self) -> None:
        """Nothing to flush (every snapshot is complete on disk); for symmetry."""

    def __enter__(self) -> "PVDWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
