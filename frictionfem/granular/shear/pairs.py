"""Pair kernels both DEM step engines share (the serial :func:`~frictionfem.granular.shear.model.advance`
and the parallel :func:`~frictionfem.granular.shear.parallel.advance_parallel`): the minimum-image
separation of two grains, its unit normal, the kind of a grain (free, bottom wall, plate), the per-pair
normal-law parameters, and the sort and history merge of a row of the Verlet list.  One copy of each, so
the two engines do the same arithmetic, operation for operation.
"""

from __future__ import annotations

import math
from pathlib import Path

from numba import njit

from ..forces import N_HISTORY
from ...numba_cache import drop_stale_cache

drop_stale_cache(__file__, str(Path(__file__).parents[1] / "forces.py"))


@njit(cache=True)
def _min_image(dx, Lx):
    if dx > 0.5 * Lx:
        return dx - Lx
    if dx < -0.5 * Lx:
        return dx + Lx
    return dx


@njit(cache=True)
def _pair_geometry(x, y, r, i, j, Lx):
    """(dx, dy, d², r_i + r_j): the separation from grain i to grain j (minimum image in x), its square
    length and the contact distance."""
    dx = _min_image(x[j] - x[i], Lx)
    dy = y[j] - y[i]
    return dx, dy, dx * dx + dy * dy, r[i] + r[j]


@njit(cache=True)
def _unit_normal(dx, dy, d2):
    """(d, n_x, n_y): the distance and the unit normal from i to j of a separation (dx, dy), d² = d2."""
    d = math.sqrt(d2)
    return d, dx / d, dy / d


@njit(cache=True)
def _kind(i, n_free, n_wall_end):
    if i < n_free:
        return 0
    if i < n_wall_end:
        return 1
    return 2


@njit(cache=True)
def _pair_law(pl, gcoef, linear, meff, ri, rj):
    """Per-pair normal-law parameters (k, γ) into pl[0], pl[1]: linear (one k, restitution
    fixed by gcoef[1]) or Kuwabara–Kono (Hertz stiffness for the pair's radii)."""
    if linear:
        pl[0] = gcoef[0]
        pl[1] = gcoef[1] * math.sqrt(gcoef[0] * meff)
    else:
        kh = gcoef[0] * math.sqrt(4.0 * ri * rj / (ri + rj))
        pl[0] = kh
        pl[1] = gcoef[1] * math.sqrt(meff * kh)


@njit(cache=True)
def _sort_merge_row(i, start, nbr, hist, start_old, nbr_old, hist_old):
    """Sort row i of a new Verlet list ascending (insertion sort: rows are short) and carry the history
    rows of the pairs that were in the old list."""
    a = start[i]
    b = start[i + 1]
    for p in range(a + 1, b):
        v = nbr[p]
        q = p - 1
        while q >= a and nbr[q] > v:
            nbr[q + 1] = nbr[q]
            q -= 1
        nbr[q + 1] = v
    if i + 1 < start_old.size:                   # merge with the old row: carry the histories
        q = start_old[i]
        qe = start_old[i + 1]
        for p in range(a, b):
            while q < qe and nbr_old[q] < nbr[p]:
                q += 1
            if q < qe and nbr_old[q] == nbr[p]:
                for h in range(N_HISTORY):
                    hist[p, h] = hist_old[q, h]
