"""numba's on-disk cache, kept honest across modules.

``@njit(cache=True)`` keys a compiled function on its own source file only.  A kernel that
inlines functions of another module (the friction laws of :mod:`frictionfem.friction` in the
block and 1D kernels, the contact laws of :mod:`frictionfem.granular.forces` in the DEM) would
keep running stale machine code after that module changed.  :func:`drop_stale_cache`, called at
the import of the kernel's module, deletes its cache files when they are older than the module
or any module it depends on.
"""

from __future__ import annotations

from pathlib import Path


def drop_stale_cache(module_file: str, *depends_on: str) -> None:
    """Delete the numba cache files of ``module_file`` older than it or than any of ``depends_on``
    (paths of the source files whose functions its kernels inline)."""
    here = Path(module_file).resolve()
    try:
        newest = max(Path(p).resolve().stat().st_mtime for p in (here, *depends_on))
        for f in (here.parent / "__pycache__").glob(f"{here.stem}.*.nb[ic]"):
            if f.stat().st_mtime < newest:
                f.unlink()
    except OSError:          # no cache yet, or another process removed it first
        pass
