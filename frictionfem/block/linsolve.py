"""Factorise-once, solve-many for the symmetric positive definite step matrices.

The block's DOFs are numbered node by node along the height first (scikit-fem's tensor
mesh), so every step matrix is banded with a half-bandwidth ≈ 2(n_z + 2), independent of
the length L.  A banded Cholesky factorisation (LAPACK ``pbtrf``/``pbtrs``) then solves in
O(n·b) with contiguous memory access — about 2× faster per solve than a general sparse LU
here — and is used whenever the band is narrow; otherwise SuperLU.
"""

from __future__ import annotations

import llvmlite.binding as llvm
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from numba import njit, types
from numba.extending import get_cython_function_address
from scipy.linalg.blas import dtrsm
from scipy.linalg.lapack import dpbtrs
import scipy.sparse.linalg as spla

# LAPACK's dpbtrs (scipy's copy) as an external symbol of compiled code: called by name, so the
# kernels that use it can be cached on disk (a ctypes pointer would be a per-process constant)
llvm.add_symbol("frictionfem_dpbtrs", get_cython_function_address("scipy.linalg.cython_lapack", "dpbtrs"))
_vp = types.voidptr
_dpbtrs = types.ExternalFunction("frictionfem_dpbtrs", types.void(_vp, _vp, _vp, _vp, _vp, _vp, _vp, _vp, _vp))


@njit(cache=True)
def band_solve(cb, b):
    """x = A⁻¹b from compiled code, with the banded Cholesky factor ``cb`` of
    :class:`BandedCholesky` (LAPACK lower band storage, Fortran order): the same LAPACK
    ``pbtrs`` call as :meth:`BandedCholesky.solve`, so the same numbers, without the Python.
    Returns x and LAPACK's ``info`` (0 = success)."""
    kd1, n = cb.shape
    x = b.copy()
    uplo = np.array([76], np.uint8)                 # 'L'
    nn = np.array([n], np.int32)
    kd = np.array([kd1 - 1], np.int32)
    nrhs = np.array([1], np.int32)
    ldab = np.array([kd1], np.int32)
    info = np.zeros(1, np.int32)
    _dpbtrs(uplo.ctypes, nn.ctypes, kd.ctypes, nrhs.ctypes, cb.ctypes, ldab.ctypes, x.ctypes, nn.ctypes,
            info.ctypes)
    return x, info[0]


class BandedCholesky:
    """Cholesky factor of an SPD matrix stored as its lower band."""

    def __init__(self, A: sp.spmatrix):
        C = sp.tril(A).tocoo()
        n = A.shape[0]
        self.bandwidth = int(np.max(C.row - C.col, initial=0))
        ab = np.zeros((self.bandwidth + 1, n))
        np.add.at(ab, (C.row - C.col, C.col), C.data)
        # Fortran order, as LAPACK (and :func:`band_solve`) reads it
        self.cb = np.asfortranarray(sla.cholesky_banded(ab, lower=True, check_finite=False))

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve A x = b with the stored factor (LAPACK ``pbtrs``).

        Parameters
        ----------
        b : numpy.ndarray
            right-hand side, shape (n,) or (n, k).

        Returns
        -------
        numpy.ndarray
            x, the same shape as ``b``. Raises ``RuntimeError`` when LAPACK reports an error.
        """
        # LAPACK pbtrs directly: scipy's cho_solve_banded wrapper costs ~10 µs a call, a
        # quarter of a whole solve on small meshes
        x, info = dpbtrs(self.cb, b, lower=1)
        if info != 0:
            raise ValueError(f"pbtrs failed (info = {info})")
        return x


    def _dense(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """L[r0:r1, c0:c1] as a dense array, read from the band storage (L[j+i, j] = cb[i, j])."""
        off = np.arange(r0, r1)[:, None] - np.arange(c0, c1)[None, :]
        cols = np.broadcast_to(np.arange(c0, c1)[None, :], off.shape)
        ok = (off >= 0) & (off <= self.bandwidth)
        blk = np.zeros(off.shape)
        blk[ok] = self.cb[off[ok], cols[ok]]
        return blk

    def dense_blocks(self):
        """The factor as a block bidiagonal matrix of dense blocks of the band's width:
        (starts, diagonal blocks L_kk, sub-diagonal blocks L_k,k−1; the latter's entry 0 is
        unused)."""
        w = max(self.bandwidth, 1)
        n = self.cb.shape[1]
        starts = list(range(0, n, w)) + [n]
        K = len(starts) - 1
        diag = [self._dense(starts[k], starts[k + 1], starts[k], starts[k + 1]) for k in range(K)]
        sub = [None] + [self._dense(starts[k], starts[k + 1], starts[k - 1], starts[k]) for k in range(1, K)]
        return starts, diag, sub

    def solve_many(self, B: np.ndarray, blocks=None) -> np.ndarray:
        """A⁻¹B for many right-hand sides at once, by blocks (matrix products and triangular
        solves with all columns together).  LAPACK's pbtrs solves column by column and so
        streams the whole factor from memory once per column; this streams it twice in all
        (measured at L/H = 16, H/40: ~5× faster for the base condensation).  Leading zero
        rows of B (unit vectors of late DOFs) are skipped in the forward sweep."""
        starts, diag, sub = blocks if blocks is not None else self.dense_blocks()
        X = np.array(B, dtype=float, order="C", copy=True)
        nz = np.flatnonzero(np.any(X != 0.0, axis=1))
        if nz.size == 0:
            return X
        K = len(starts) - 1
        k0 = int(np.searchsorted(starts, nz[0], side="right")) - 1
        for k in range(k0, K):                       # L Y = B
            r0, r1 = starts[k], starts[k + 1]
            Xk = X[r0:r1]
            if k > k0:
                Xk -= sub[k] @ X[starts[k - 1]:r0]
            # Xkᵀ ← Xkᵀ L_kk⁻ᵀ  (Xkᵀ is Fortran-ordered: no copy)
            X[r0:r1] = dtrsm(1.0, diag[k], Xk.T, side=1, lower=1, trans_a=1, overwrite_b=1).T
        for k in range(K - 1, -1, -1):               # Lᵀ X = Y
            r0, r1 = starts[k], starts[k + 1]
            Xk = X[r0:r1]
            if k < K - 1:
                Xk -= sub[k + 1].T @ X[r1:starts[k + 2]]
            X[r0:r1] = dtrsm(1.0, diag[k], Xk.T, side=1, lower=1, trans_a=0, overwrite_b=1).T
        return X


class SparseLU:
    """Sparse LU factor (SuperLU) of a matrix too wide in band for :class:`BandedCholesky`.

    Parameters
    ----------
    A : scipy.sparse matrix
        the square matrix to factorise (converted to CSC).
    """
    def __init__(self, A: sp.spmatrix):
        self.lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A")

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve A x = b with the stored LU factor; ``b`` of shape (n,) or (n, k), x the same shape."""
        return self.lu.solve(b)


def factorise_spd(A: sp.spmatrix, max_band_fraction: float = 0.1):
    """A solver object with ``.solve(b)`` for an SPD sparse matrix (banded when narrow)."""
    C = sp.tril(A).tocoo()
    bw = int(np.max(C.row - C.col, initial=0))
    if bw <= max_band_fraction * A.shape[0]:
        return BandedCholesky(A)
    return SparseLU(A)
