"""Front observables shared by every interface model (the 2D block, the 1D sheet, the 3D block).

Pure functions of arrays: the extent of a slipped zone from the pushed edge (and its mean over the
rows of a 2D interface), Katano's two-line construction of the critical length, and the critical
patch of a 2D interface from the times its nodes came unstuck.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def two_line_fit(x: np.ndarray, y: np.ndarray, min_points: int = 3):
    """Fit y(x) by two straight lines meeting anywhere (least squares over every split of the
    x-sorted points, each side with ≥ ``min_points``; O(n) with cumulative sums).  Returns
    (x_c, y_c, (a1, b1), (a2, b2)) with the intersection (x_c, y_c), or ``None`` when there
    are too few points, the slopes are equal or the lines meet outside the data."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    o = np.argsort(x, kind="stable")
    x, y = x[o], y[o]
    n = x.size
    if n < 2 * min_points:
        return None

    def sums(a, b):
        c = lambda v: np.concatenate([[0.0], np.cumsum(v)])
        return c(np.ones_like(a)), c(a), c(b), c(a * a), c(a * b), c(b * b)

    def fit(S, lo, hi):
        m = S[0][hi] - S[0][lo]
        sx, sy = S[1][hi] - S[1][lo], S[2][hi] - S[2][lo]
        sxx, sxy, syy = S[3][hi] - S[3][lo], S[4][hi] - S[4][lo], S[5][hi] - S[5][lo]
        vx = sxx - sx * sx / m
        cxy = sxy - sx * sy / m
        vy = syy - sy * sy / m
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.where(vx > 0, cxy / vx, np.nan)
            sse = np.where(vx > 0, vy - a * cxy, np.inf)
        b = (sy - a * sx) / m
        return a, b, sse

    S = sums(x, y)
    k = np.arange(min_points, n - min_points + 1)
    a1, b1, e1 = fit(S, np.zeros_like(k), k)
    a2, b2, e2 = fit(S, k, np.full_like(k, n))
    tot = e1 + e2
    if not np.isfinite(tot).any():
        return None
    i = int(np.nanargmin(np.where(np.isfinite(tot), tot, np.nan)))
    A1, B1, A2, B2 = float(a1[i]), float(b1[i]), float(a2[i]), float(b2[i])
    if A1 == A2:
        return None
    xc = (B2 - B1) / (A1 - A2)
    if not (x[0] <= xc <= x[-1]):
        return None
    return float(xc), float(A1 * xc + B1), (A1, B1), (A2, B2)


def two_line_front(ratio: np.ndarray, ell_frac: np.ndarray) -> float:
    """Katano's two-line ℓ_c as a fraction of L: the front length ``ell_frac`` (ℓ/L) at the intersection of
    the two lines :func:`two_line_fit` fits against F_T/F_N (``ratio``); NaN when there is no fit or when
    the intersection lies outside the physical range 0 ≤ ℓ/L ≤ 1 (the fitted lines can cross below zero
    while the ratio of the crossing is inside the data)."""
    fit = two_line_fit(ratio, ell_frac)
    if fit is None or not (0.0 <= fit[1] <= 1.0):
        return math.nan
    return fit[1]


@njit(cache=True)
def front_extent(flags: np.ndarray, x: np.ndarray, L: float) -> float:
    """Extent from x = 0 of the leading run of True flags (midpoint convention): 0 when the
    first flag is False, L when all are True, else midway between the last True of the run
    and the first False.  Compiled: the block's observer calls it twice a step."""
    n = flags.size
    if n == 0 or not flags[0]:
        return 0.0
    for j in range(1, n):
        if not flags[j]:
            return 0.5 * (x[j - 1] + x[j])
    return float(L)


def rows_by_y(x: np.ndarray, y: np.ndarray) -> list[np.ndarray]:
    """The nodes of a 2D interface by row of equal y (rounded to 1e-12), each row's indices sorted by x."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    yr = np.round(y, 12)
    return [idx[np.argsort(x[idx], kind="stable")] for idx in (np.flatnonzero(yr == v) for v in np.unique(yr))]


def rows_front_x(flags: np.ndarray, x: np.ndarray, rows: list[np.ndarray], L: float) -> float:
    """The front along x of the flagged nodes of a 2D interface: per row (:func:`rows_by_y`) the
    :func:`front_extent` of the leading run from x = 0, averaged over the rows."""
    flags = np.asarray(flags, bool)
    x = np.asarray(x, float)
    return float(np.mean([front_extent(flags[idx], x[idx], L) for idx in rows]))


def critical_patch(switch_t: np.ndarray, area: np.ndarray, width: float, t_start: float, v_slow: float,
                   window: float, dx: float = 0.0) -> tuple[np.ndarray, float]:
    """The critical patch of a bulk slip on a 2D interface, by the speed of its front.

    ``switch_t`` holds, per node, the time its unstuck spell that lasted into the bulk slip began (NaN if
    none), ``area`` its tributary area.  A(t), the area of the nodes with switch time ≤ t, is the area the
    front has swept by t.  The front is slow at t when the area it sweeps in the ``window`` after t is at
    most (``v_slow``·``window`` + ``dx``)·``width``: a mean advance along x below ``v_slow``, to within
    ``dx``, the node spacing along x (the front's position is known to one element; a creeping front
    advances by whole columns).  The critical time t_c is the latest time ≤ ``t_start`` at which the front
    is slow: from it on, the front ran faster until the whole base was unstuck.  The window looks ahead,
    so that the patch stops where the fast front starts (a window looking back would count the first
    v_slow·window + dx of the fast front in); windows end by ``t_start``.  Returns (the nodes with switch
    time ≤ t_c, t_c); the patch is empty when the whole base was swept by one fast front (t_c before its
    first switch, or −inf when no window ends by ``t_start``).  The swept area changes only where a switch
    time enters or leaves the window, so those are the times tried."""
    ts = np.asarray(switch_t, float)
    a = np.asarray(area, float)
    if ts.shape != a.shape:
        raise ValueError(f"critical_patch: switch_t {ts.shape} and area {a.shape} differ in shape")
    if not (width > 0 and window > 0 and v_slow >= 0 and dx >= 0):
        raise ValueError(f"critical_patch: width ({width}) and window ({window}) must be > 0, v_slow ({v_slow}) "
                         f"and dx ({dx}) >= 0")
    ok = np.isfinite(ts) & (ts <= t_start)
    none = (np.zeros(ts.size, bool), -math.inf)
    if not ok.any():
        return none
    t_ok = ts[ok]
    o = np.argsort(t_ok, kind="stable")
    t_sorted = t_ok[o]
    cum = np.concatenate([[0.0], np.cumsum(a[ok][o])])
    times = np.unique(t_sorted)
    # windows that end by t_start (after it the bulk slip has begun)
    cand = np.unique(np.concatenate([times, times - window, [t_start - window]]))
    cand = cand[cand <= t_start - window]

    def swept(t):
        return cum[np.searchsorted(t_sorted, t, side="right")]
    slow = np.flatnonzero(swept(cand + window) - swept(cand) <= (v_slow * window + dx) * width * (1.0 + 1e-12))
    if slow.size == 0:
        return none
    t_c = float(cand[slow[-1]])
    return ok & (ts <= t_c), t_c
