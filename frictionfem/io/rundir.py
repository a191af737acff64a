"""Run folders and crash-safe file writers.

A simulation run writes everything it produces into one *run folder*.  This
module creates that folder (:func:`prepare_run_dir`) and provides writers
that never leave a half-written file behind:

* the ``*_atomic`` functions write to a temporary file in the destination
  directory, ``fsync`` it and move it over the target with :func:`os.replace`
  (atomic on POSIX and Windows when source and target share a file system),
  so a reader sees either the old or the new file, never a truncated one;
* :class:`CsvAppender` is for time series of long runs: every row is flushed
  as soon as it is appended, so an interrupted run keeps the rows so far.

Every ``*_atomic`` writer takes the destination file first (its directory
must exist) and returns it as a :class:`pathlib.Path`.  A model's run opens
its folder with :func:`start_run` (the resolved ``config.toml`` first) and
closes it with :func:`finish_run` (``summary.json`` last: its presence marks
a complete run).

This module knows nothing about the physics; it only moves bytes.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "RunDirExists",
    "prepare_run_dir",
    "start_run",
    "finish_run",
    "atomic_path",
    "write_text_atomic",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_csv_atomic",
    "save_npz_atomic",
    "CsvAppender",
    "to_jsonable",
    "format_csv_value",
]

# Prefix of the temporary files made by the atomic writers.  They are hidden
# files in the destination directory and are removed on failure.
TMP_PREFIX = ".tmp-"


# --------------------------------------------------------------------------
# run folder
# --------------------------------------------------------------------------
class RunDirExists(FileExistsError):
    """The requested run folder already exists and is not empty.

    Parameters
    ----------
    path : str or os.PathLike
        The offending folder.

    Attributes
    ----------
    path : pathlib.Path
        The offending folder.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        super().__init__(
            f"run folder '{self.path}' already exists and is not empty; "
            "pass --force to delete its contents and reuse it, "
            "or choose another --out"
        )

    def __reduce__(self):  # keep picklable (e.g. across multiprocessing)
        return (type(self), (self.path,))


def _check_safe_to_clear(path: Path) -> None:
    """Refuse to clear folders whose loss would be catastrophic.

    ``--out . --force`` or ``--out ~ --force`` is an easy typo; clearing the
    file-system root, the home folder, the current working directory (or one
    of its ancestors) or a git checkout is refused.
    """
    resolved = path.resolve()
    cwd = Path.cwd().resolve()
    forbidden = {Path(resolved.anchor)}
    with contextlib.suppress(RuntimeError, KeyError):
        forbidden.add(Path.home().resolve())
    if resolved in forbidden or resolved == cwd or resolved in cwd.parents:
        raise ValueError(
            f"refusing to delete the contents of '{path}' (resolves to "
            f"'{resolved}', the file-system root, the home folder or the "
            "current working directory or one of its parents); "
            "choose a dedicated --out folder"
        )
    if (resolved / ".git").exists():
        raise ValueError(
            f"refusing to delete the contents of '{path}': it is a git "
            "repository; choose a dedicated --out folder"
        )


def prepare_run_dir(path: str | os.PathLike, force: bool = False) -> Path:
    """Create a run folder, refusing to silently mix runs.

    Parameters
    ----------
    path : str or os.PathLike
        Folder to create (parents are created too).
    force : bool, default False
        If the folder exists and is not empty, delete its previous contents
        (only the contents of that folder: entries are removed one by one,
        symbolic links are unlinked, never followed) instead of refusing.

    Returns
    -------
    pathlib.Path
        The folder, existing and empty (or just created).

    Raises
    ------
    RunDirExists
        The folder exists, is not empty and ``force`` is False.
    NotADirectoryError
        ``path`` exists and is not a directory.
    ValueError
        ``force`` would clear a dangerous folder (file-system root, home
        folder, current working directory or one of its ancestors, a git
        repository).
    """
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise NotADirectoryError(f"run folder '{p}' exists and is not a directory")
    if p.is_dir():
        entries = list(p.iterdir())
        if entries:
            if not force:
                raise RunDirExists(p)
            _check_safe_to_clear(p)
            for entry in entries:
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
        return p
    p.mkdir(parents=True, exist_ok=True)
    return p


def start_run(path: str | os.PathLike, config_toml: str, force: bool = False) -> Path:
    """:func:`prepare_run_dir` and write ``config_toml`` (the resolved configuration) into it
    as ``config.toml``, the first file of a run folder; returns the folder."""
    run_dir = prepare_run_dir(path, force=force)
    write_text_atomic(run_dir / "config.toml", config_toml)
    return run_dir


def finish_run(run_dir: str | os.PathLike, summary: Any) -> Any:
    """Write ``summary`` as ``summary.json``, the last file of a run folder (its presence marks a
    complete run); returns ``summary``."""
    write_json_atomic(Path(run_dir) / "summary.json", summary)
    return summary


# --------------------------------------------------------------------------
# atomic writers
# --------------------------------------------------------------------------
def _fsync_dir(directory: Path) -> None:
    """Best-effort fsync of a directory so a rename survives a power loss."""
    if os.name != "posix":
        return
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Context manager giving a temporary path that replaces ``path`` on success.

    The temporary file lives in the destination directory (so the final
    :func:`os.replace` is atomic).  Inside the ``with`` block, write the
    complete file to the yielded path by any means (e.g. a third-party
    writer that wants a file name).  On normal exit the file is fsynced and
    moved over ``path``; if the block raises, the temporary file is deleted
    and ``path`` is left untouched.

    Parameters
    ----------
    path : str or os.PathLike
        Final destination.  Its directory must exist.

    Yields
    ------
    pathlib.Path
        Temporary path to write to (the file exists and is empty).

    Examples
    --------
    >>> with atomic_path("out.vtu") as tmp:          # doctest: +SKIP
    ...     meshio.write(tmp, mesh, file_format="vtu")
    """
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    fd, tmp_name = tempfile.mkstemp(
        prefix=f"{TMP_PREFIX}{target.name}.", suffix=".tmp", dir=directory
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        # fsync what the caller wrote (it may have used its own file handle)
        with open(tmp, "rb+") as fh:
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates files with mode 0600; give the usual umask permissions
        umask = os.umask(0)
        os.umask(umask)
        with contextlib.suppress(OSError):
            os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    _fsync_dir(directory)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Atomically write the complete file contents ``data`` to ``path``."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Atomically write the complete ``text`` as UTF-8, verbatim (no newline translation)."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` recursively into plain JSON-compatible Python objects.

    numpy scalars become ``int``/``float``/``bool``, arrays become (nested)
    lists, tuples and sets become lists, :class:`os.PathLike` becomes
    ``str``, mapping keys that are numpy scalars become Python scalars.
    Non-finite floats (NaN, +inf, -inf) become ``None`` (strict JSON has no
    representation for them).

    Parameters
    ----------
    obj : object
        Object to convert.

    Returns
    -------
    object
        JSON-serialisable equivalent.

    Raises
    ------
    TypeError
        An object of an unsupported type was found.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "US":
            return obj.tolist()
        return to_jsonable(obj.tolist())  # nested lists of Python scalars
    if isinstance(obj, np.generic):
        if isinstance(obj, np.complexfloating):
            raise TypeError("complex numbers are not JSON serialisable")
        return to_jsonable(obj.item())
    if isinstance(obj, complex):
        raise TypeError("complex numbers are not JSON serialisable")
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if isinstance(k, np.generic):
                k = k.item()
            if isinstance(k, os.PathLike):
                k = os.fspath(k)
            if not isinstance(k, (str, int, float, bool)) and k is not None:
                raise TypeError(f"JSON object keys must be scalars, got {type(k).__name__}")
            out[k] = to_jsonable(v)
        return out
    if isinstance(obj, (list, tuple, set, frozenset)):
        items = sorted(obj, key=repr) if isinstance(obj, (set, frozenset)) else obj
        return [to_jsonable(v) for v in items]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def write_json_atomic(path: str | os.PathLike, obj: Any) -> Path:
    """Atomically write ``obj`` as indented (2 spaces) strict JSON.

    The object is converted with :func:`to_jsonable` first (numpy scalars and
    arrays to plain Python, NaN/inf to ``null``) and fully serialised before
    the destination is touched, so a serialisation error (``TypeError``:
    ``obj`` holds something JSON cannot represent) leaves an existing file
    unchanged.
    """
    text = json.dumps(to_jsonable(obj), indent=2, allow_nan=False, ensure_ascii=False)
    return write_text_atomic(path, text + "\n")


def format_csv_value(value: Any) -> str:
    """Format one CSV cell so that floats round-trip exactly.

    Floats use :func:`repr` (shortest string that reads back to the same
    double, ``nan``/``inf`` for non-finite values), integers are written as
    integers, booleans as ``1``/``0``, ``None`` as an empty cell, anything
    else with :class:`str`.

    Parameters
    ----------
    value : object
        Cell value.

    Returns
    -------
    str
        Text of the cell.
    """
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return format_csv_value(value.item())
    return str(value)


def write_csv_atomic(path: str | os.PathLike, columns: Mapping[str, Any]) -> Path:
    """Atomically write ``columns`` (name -> 1-D values, all of the same length) as a CSV file.

    The header row holds the names in mapping order; row ``i`` holds element
    ``i`` of every column.  Floats are written with full precision (see
    :func:`format_csv_value`), so ``np.genfromtxt(path, delimiter=",",
    names=True)`` or ``np.loadtxt(path, delimiter=",", skiprows=1)`` gives
    back the identical numbers.  ``ValueError``: a column is not
    one-dimensional, lengths differ, or there are no columns.
    """
    if not columns:
        raise ValueError("write_csv_atomic needs at least one column")
    names = [str(k) for k in columns]
    cols = []
    for name, values in columns.items():
        arr = np.asarray(values)
        if arr.ndim != 1:
            raise ValueError(f"column '{name}' must be one-dimensional, got shape {arr.shape}")
        cols.append(arr)
    lengths = {len(c) for c in cols}
    if len(lengths) != 1:
        detail = ", ".join(f"{n}={len(c)}" for n, c in zip(names, cols))
        raise ValueError(f"CSV columns have different lengths: {detail}")
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    cells = [_csv_cells(c) for c in cols]
    if all(c.dtype.kind in _NUMERIC_KINDS for c in cols):
        # numbers never need quoting: the rows joined directly are the csv module's text
        buf.write("".join(line + "\n" for line in map(",".join, zip(*cells))))
    else:
        writer.writerows(zip(*cells))
    return write_text_atomic(path, buf.getvalue())


#: dtype kinds whose cells :func:`_csv_cells` formats without :func:`format_csv_value`
_NUMERIC_KINDS = "fiub"


def _csv_cells(column: np.ndarray) -> list[str]:
    """The cells of one column, each :func:`format_csv_value` of its element (a numeric column formatted
    by its dtype in one pass, the same text)."""
    values = column.tolist()
    kind = column.dtype.kind
    if kind == "f":
        return list(map(repr, values))
    if kind in "iu":
        return list(map(str, values))
    if kind == "b":
        return ["1" if v else "0" for v in values]
    return [format_csv_value(v) for v in values]


def save_npz_atomic(path: str | os.PathLike, **arrays: Any) -> Path:
    """Atomically save ``arrays`` by name to an uncompressed ``.npz`` archive (read back with
    ``np.load(path)[name]``).

    Unlike :func:`numpy.savez` called with a file name, no ``.npz`` suffix is
    appended: the archive is written to exactly ``path``.
    """
    with atomic_path(path) as tmp:
        # an open file object: numpy does not touch the name
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
    return Path(path)


# --------------------------------------------------------------------------
# incremental CSV
# --------------------------------------------------------------------------
class CsvAppender:
    """CSV file written one row at a time, flushed after every row.

    Meant for time series of long runs: if the run is interrupted, all rows
    appended so far are in the file.

    Parameters
    ----------
    path : str or os.PathLike
        CSV file.  If it does not exist or is empty it is created with a
        header row; if it exists with the same header, rows are appended to
        it (resuming); a different header raises ``ValueError``.
    fieldnames : sequence of str
        Column names, in order.
    fsync : bool, default False
        Also ``os.fsync`` after every row (survives a power loss, slower).
        Flushing alone already survives the process being killed.

    Examples
    --------
    >>> with CsvAppender("series.csv", ["t", "F_T"]) as out:   # doctest: +SKIP
    ...     out.append({"t": 0.0, "F_T": 1.5})
    """

    def __init__(
        self, path: str | os.PathLike, fieldnames: Sequence[str], fsync: bool = False
    ) -> None:
        self.path = Path(path)
        self.fieldnames = [str(f) for f in fieldnames]
        if not self.fieldnames:
            raise ValueError("CsvAppender needs at least one field name")
        if len(set(self.fieldnames)) != len(self.fieldnames):
            raise ValueError(f"duplicate field names: {self.fieldnames}")
        self.fsync = bool(fsync)
        new = not self.path.exists() or self.path.stat().st_size == 0
        if not new:
            with open(self.path, newline="", encoding="utf-8") as fh:
                header = next(csv.reader(fh), [])
            if header != self.fieldnames:
                raise ValueError(
                    f"'{self.path}' exists with header {header}, "
                    f"expected {self.fieldnames}"
                )
        self._fh = open(self.path, "a", newline="", encoding="utf-8")
        self._writer = csv.writer(self._fh, lineterminator="\n")
        if new:
            self._writer.writerow(self.fieldnames)
            self._sync()
        self.n_rows = 0

    def _sync(self) -> None:
        self._fh.flush()
        if self.fsync:
            os.fsync(self._fh.fileno())

    @property
    def closed(self) -> bool:
        """bool: True once :meth:`close` has been called."""
        return self._fh.closed

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row and flush it to disk.

        Parameters
        ----------
        row : mapping of str to object
            Values by field name; missing fields are written as empty cells.
            Floats keep full precision (see :func:`format_csv_value`).

        Raises
        ------
        ValueError
            ``row`` has keys that are not field names, or the appender is
            closed.
        """
        if self._fh.closed:
            raise ValueError(f"CsvAppender for '{self.path}' is closed")
        extra = set(row) - set(self.fieldnames)
        if extra:
            raise ValueError(f"unknown CSV fields {sorted(extra)}; expected {self.fieldnames}")
        self._writer.writerow([format_csv_value(row.get(f)) for f in self.fieldnames])
        self._sync()
        self.n_rows += 1

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if not self._fh.closed:
            self._sync()
            self._fh.close()

    def __enter__(self) -> "CsvAppender":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        with contextlib.suppress(Exception):
            self.close()
