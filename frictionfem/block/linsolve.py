"""Factorise-once, solve-many for the symmetric positive definite step matrices.

The block's DOFs are numbered node by node along the height first (scikit-fem's tensor
mesh), so every step matrix is banded with a half-bandwidth ≈ 2(n_z + 2), independent of
the length L.  A banded Cholesky factorisation (LAPACK ``pbtrf``/``pbtrs``) then solves in
O(n·b) with contiguous memory access — about 2× faster per solve than a general sparse LU
here — and is used whenever the band is narrow; otherwise SuperLU.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg.lapack import dpbtrs
import scipy.sparse.linalg as spla


class BandedCholesky:
    """Cholesky factor of an SPD matrix stored as its lower band."""

    def __init__(self, A: sp.spmatrix):
        C = sp.tril(A).tocoo()
        n = A.shape[0]
        self.bandwidth = int(np.max(C.row - C.col, initial=0))
        ab = np.zeros((self.bandwidth + 1, n))
        np.add.at(ab, (C.row - C.col, C.col), C.data)
        self.cb = sla.cholesky_banded(ab, lower=True, check_finite=False)

    def solve(self, b: np.ndarray) -> np.ndarray:
        # LAPACK pbtrs directly: scipy's cho_solve_banded wrapper costs ~10 µs a call, a
        # quarter of a whole solve on small meshes
        x, info = dpbtrs(self.cb, b, lower=1)
        if info != 0:
            raise ValueError(f"pbtrs failed (info = {info})")
        return x


class SparseLU:
    def __init__(self, A: sp.spmatrix):
        self.lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A")

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self.lu.solve(b)


def factorise_spd(A: sp.spmatrix, max_band_fraction: float = 0.1):
    """A solver object with ``.solve(b)`` for an SPD sparse matrix (banded when narrow)."""
    C = sp.tril(A).tocoo()
    bw = int(np.max(C.row - C.col, initial=0))
    if bw <= max_band_fraction * A.shape[0]:
        return BandedCholesky(A)
    return SparseLU(A)
