"""Parallel DEM step of the sheared layer: the serial engine's step of
:func:`frictionfem.granular.shear.model.advance`, run on all cores with numba ``prange``, with the same
bits.

How it stays race-free and bit-for-bit equal to the serial engine:

* **pair pass** (parallel over chunks of rows of the half Verlet list, each pair (i, j > i) once): every
  pair writes only its own slots — its history row, its contact force (``pcfx``, ``pcfy``) and tangential
  force ``pfs`` (zeros for a pair not in contact: the sums below start at +0.0, never reach −0.0, and
  adding +0.0 changes no bit), and an on/off flag.  The arithmetic of a pair is the serial loop's, operation for
  operation (the per-pair law parameters are computed once per list rebuild with the same expression).
* **gather pass** (parallel over chunks of grains): each grain sums the forces of its pairs itself — first
  the pairs in which it is the partner j (a reverse index, ascending in i), then its own row — which is
  the order in which the serial loop adds them to ``fx[j]`` and ``fx[i]``; so each grain's force is the
  same sum in the same order, the same bits.  No grain's force is written by two threads.  The second
  half-kick and the next step's half-kick and drift of the free grains are fused into this pass.
* reductions whose result depends on the order (the kinetic energy, the wall and plate forces) are summed
  serially in the serial order; counts and maxima (order-free) per chunk.
* the neighbour list is rebuilt with rows scanned in parallel (each row its own slice), giving the list
  :func:`~frictionfem.granular.shear.model.build_neighbours` gives.

Hence the trajectory of the parallel engine equals the serial one's for any number of threads (tested in
tests/test_granular_shear.py).  Chunks are balanced by pair count (static schedule: one chunk a thread).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numba import njit, prange

from ...numba_cache import drop_stale_cache
from .. import forces as _f
from ..forces import N_HISTORY, _sign, normal_force_kernel, tangential_force_kernel
from .pairs import _kind, _min_image, _pair_geometry, _pair_law, _sort_merge_row, _unit_normal
from .plate import _NREC, _plate_kick_drift, _walls_and_plate

drop_stale_cache(__file__, str(Path(__file__).parents[1] / "forces.py"), str(Path(__file__).with_name("pairs.py")),
                 str(Path(__file__).with_name("plate.py")))

__all__ = ["advance_parallel", "build_neighbours_parallel", "reverse_index", "pair_forces", "set_spin_count"]

assert _NREC == 13
assert _f.NORMAL_LAWS[0] == "linear" and _f.TANGENTIAL_LAWS[4] == "cundall_strack"


def set_spin_count() -> None:
    """Set ``GOMP_SPINCOUNT`` to 3e4 unless ``GOMP_SPINCOUNT`` or ``OMP_WAIT_POLICY`` is set already.

    Call it before the process starts numba's threads (``numba.get_num_threads``/``set_num_threads`` or the
    first parallel call; :meth:`~frictionfem.granular.shear.model.Simulation.run` does): libgomp reads the
    variable once, when it loads, so it must be in the environment before then and has no effect after.

    numba's OpenMP threads spin GOMP_SPINCOUNT times (default 3e5 pause instructions, ~0.1-1 ms) at every
    barrier before they sleep.  This step synchronises twice per step, ~100 µs apart.  On an idle 2-core
    machine (load 0.4-0.8, 2,000 grains, `studies/granular_shear.py --benchmark`) two threads gave 1.84e7
    particle-steps/s with 3e5 spins, 1.82e7 with 3e4 and 1.0e7 with 300 (one thread: 1.36e7): with too few
    spins the threads fall asleep between the parallel regions of a step and the wake-ups cost more than
    the second core gains.  On an oversubscribed machine a spinning thread eats the time slice its partner
    needs (load 4: 300 steps on 2 threads took 6.7 s with 3e5, 0.74 s with 3e4, 0.05-0.08 s with 0-300,
    against 0.06-0.08 s on one thread).  3e4 keeps the idle-machine speed and bounds the loss on a busy
    one; run.threads defaults to 1, where the setting does not matter.  Set GOMP_SPINCOUNT or
    OMP_WAIT_POLICY yourself to override (300 on a busy machine).
    """
    if "OMP_WAIT_POLICY" not in os.environ:
        os.environ.setdefault("GOMP_SPINCOUNT", "30000")


# ----------------------------------------------------------------------------- neighbour list
@njit(cache=True)
def _even_bounds(n, nch):
    b = np.empty(nch + 1, np.int64)
    for c in range(nch + 1):
        b[c] = (n * c) // nch
    return b


_ROW_CAP = 48      # partners a row holds in the one-pass scan (a longer row is scanned again)


@njit(cache=True)
def _scan_cells(i, x, y, r, n_free, n_wall_end, Lx, skin, cid, cstart, items, ncx, ncy, offs, out, cap):
    """Partners j > i of grain i within R_i + R_j + skin (no two grains of one wall), from the cell arrays
    (the test of ``model._scan_row``); the first ``cap`` go to out[0:cap].  Returns their number."""
    ki = _kind(i, n_free, n_wall_end)
    cxi = cid[i] % ncx
    cyi = cid[i] // ncx
    n = 0
    for oy in range(-1, 2):
        cy = cyi + oy
        if cy < 0 or cy >= ncy:
            continue
        for ox in offs:
            cell = cy * ncx + (cxi + ox) % ncx
            for q in range(cstart[cell + 1] - 1, cstart[cell] - 1, -1):     # a cell lists its grains ascending
                j = items[q]
                if j <= i:
                    break
                if ki == 0 or _kind(j, n_free, n_wall_end) != ki:
                    dx = _min_image(x[j] - x[i], Lx)
                    dy = y[j] - y[i]
                    rc = r[i] + r[j] + skin
                    if dx * dx + dy * dy < rc * rc:
                        if n < cap:
                            out[n] = j
                        n += 1
    return n


@njit(parallel=True, cache=True)
def build_neighbours_parallel(nthreads, x, y, r, n_free, n_bottom, Lx, skin, start_old, nbr_old, hist_old):
    """:func:`~frictionfem.granular.shear.model.build_neighbours` (the same (start, nbr, hist)) with the rows
    scanned, sorted and merged in parallel, ``nthreads`` chunks, each row writing only its own slice.  The
    cells are the serial list's (side >= 2 R_max + skin), held as arrays; one scan per row fills a
    buffer of ``_ROW_CAP`` partners (a longer row is scanned a second time)."""
    N = x.size
    n_wall_end = n_free + n_bottom
    rmax = 0.0
    ymin = y[0]
    ymax = y[0]
    for i in range(N):
        rmax = max(rmax, r[i])
        ymin = min(ymin, y[i])
        ymax = max(ymax, y[i])
    c = 2.0 * rmax + skin
    ncx = max(1, int(Lx / c))
    cw = Lx / ncx
    ncy = max(1, int((ymax - ymin) / c) + 1)
    ncell = ncx * ncy
    cid = np.empty(N, np.int64)
    cstart = np.zeros(ncell + 1, np.int64)
    for i in range(N):
        k = min(int((y[i] - ymin) / c), ncy - 1) * ncx + min(int(x[i] / cw), ncx - 1)
        cid[i] = k
        cstart[k + 1] += 1
    for k in range(ncell):
        cstart[k + 1] += cstart[k]
    fill = cstart[:ncell].copy()
    items = np.empty(N, np.int64)
    for i in range(N):
        items[fill[cid[i]]] = i
        fill[cid[i]] += 1
    offs = np.array([-1, 0, 1]) if ncx >= 3 else (np.array([0]) if ncx == 1 else np.array([0, 1]))
    nch = max(1, min(nthreads, N))
    b = _even_bounds(N, nch)
    count = np.zeros(N, np.int64)
    buf = np.empty((N, _ROW_CAP), np.int64)
    for ch in prange(nch):
        for i in range(b[ch], b[ch + 1]):
            count[i] = _scan_cells(i, x, y, r, n_free, n_wall_end, Lx, skin, cid, cstart, items, ncx, ncy, offs,
                                   buf[i], _ROW_CAP)
    start = np.zeros(N + 1, np.int64)
    for i in range(N):
        start[i + 1] = start[i] + count[i]
    nbr = np.empty(start[N], np.int64)
    hist = np.zeros((start[N], N_HISTORY))
    for ch in prange(nch):
        for i in range(b[ch], b[ch + 1]):
            a = start[i]
            n = count[i]
            if n <= _ROW_CAP:
                for q in range(n):
                    nbr[a + q] = buf[i, q]
            else:
                _scan_cells(i, x, y, r, n_free, n_wall_end, Lx, skin, cid, cstart, items, ncx, ncy, offs,
                            nbr[a:a + n], n)
            _sort_merge_row(i, start, nbr, hist, start_old, nbr_old, hist_old)
    return start, nbr, hist


@njit(cache=True)
def reverse_index(start, nbr, N):
    """For each grain k the pairs p (of the half list) whose partner nbr[p] is k, ascending in p (so in the
    row i): CSR (rstart, rpair)."""
    rcount = np.zeros(N + 1, np.int64)
    for p in range(nbr.size):
        rcount[nbr[p] + 1] += 1
    rstart = np.zeros(N + 1, np.int64)
    for k in range(N):
        rstart[k + 1] = rstart[k] + rcount[k + 1]
    fill = rstart[:N].copy()
    rpair = np.empty(nbr.size, np.int64)
    for i in range(N):
        for p in range(start[i], start[i + 1]):
            k = nbr[p]
            rpair[fill[k]] = p
            fill[k] += 1
    return rstart, rpair


@njit(cache=True)
def _balanced_bounds(weight_start, n, nch):
    """Chunk bounds of rows 0..n so that each chunk holds about the same total weight; weight_start is the
    cumulative weight (size n + 1), e.g. the CSR row starts, plus one per row."""
    b = np.empty(nch + 1, np.int64)
    b[0] = 0
    b[nch] = n
    tot = weight_start[n] + n
    i = 0
    for c in range(1, nch):
        target = (tot * c) // nch
        while i < n and weight_start[i] + i < target:
            i += 1
        b[c] = max(i, b[c - 1])
    return b


@njit(parallel=True, cache=True)
def _pair_laws(nch, start, nbr, r, inv_m, gcoef, linear, npar, pk, pg):
    """Per-pair normal-law parameters (k, γ) of every pair of the list (pairs._pair_law), in nch chunks."""
    N = start.size - 1
    b = _even_bounds(N, nch)
    for c in prange(nch):
        pl = npar.copy()
        for i in range(b[c], b[c + 1]):
            for p in range(start[i], start[i + 1]):
                j = nbr[p]
                _pair_law(pl, gcoef, linear, 1.0 / (inv_m[i] + inv_m[j]), r[i], r[j])
                pk[p] = pl[0]
                pg[p] = pl[1]


# ----------------------------------------------------------------------------- the two passes
@njit(parallel=True, cache=True)
def _pair_pass(cb, x, y, r, vx, vy, w, vpx, vpy, wp, start, nbr, hist, pk, pg, ncode, npar, tcode, tpar, Lx, dt,
               pcfx, pcfy, pfs, pon, cnt, mov, want_ov):
    """Forces of every pair of the half list into its own slots (see the module doc); contacts per chunk
    into cnt and, if ``want_ov`` (a sample step), the largest overlap per chunk into mov."""
    nch = cb.size - 1
    fast = ncode == 0 and tcode == 4          # forces.NORMAL_LAWS[0] = linear, TANGENTIAL_LAWS[4] = cundall_strack
    noatt = npar[4] != 0.0
    mu = tpar[0]
    kst = tpar[2]
    cap = tpar[4] != 0.0
    for c in prange(nch):
        pl = npar.copy()
        hout = np.zeros(N_HISTORY)
        nc = 0
        mo = 0.0
        for i in range(cb[c], cb[c + 1]):
            for p in range(start[i], start[i + 1]):
                j = nbr[p]
                dx, dy, d2, rs = _pair_geometry(x, y, r, i, j, Lx)
                if d2 >= rs * rs:
                    pon[p] = 0
                    pcfx[p] = 0.0                     # (adding +0.0 to a sum that starts at +0.0 changes no bit)
                    pcfy[p] = 0.0
                    pfs[p] = 0.0
                    if hist[p, 0] != 0.0 or hist[p, 1] != 0.0:
                        for h in range(N_HISTORY):
                            hist[p, h] = 0.0          # the contact opened: its history ends
                    continue
                d, nx, ny = _unit_normal(dx, dy, d2)
                xi = rs - d
                nc += 1
                if want_ov:
                    ov = xi / (2.0 * min(r[i], r[j]))
                    if ov > mo:
                        mo = ov
                pl[0] = pk[p]
                pl[1] = pg[p]
                rvx = vpx[j] - vpx[i]
                rvy = vpy[j] - vpy[i]
                xid = -(rvx * nx + rvy * ny)
                vs = rvx * ny - rvy * nx + wp[i] * r[i] + wp[j] * r[j]
                hx = vx[j] - vx[i]
                hy = vy[j] - vy[i]
                dz = dt * (hx * ny - hy * nx + w[i] * r[i] + w[j] * r[j])
                if fast:
                    # linear + Cundall-Strack, the default laws: the force-scheme module's dispatchers
                    # (linear_spring_dashpot, the capped cundall_strack) written out, operation for
                    # operation: the same bits (tested), about 2.5x faster than the calls
                    fn = pl[0] * xi + pl[1] * xid
                    hist[p, 0] = max(hist[p, 0], xi)
                    if noatt and fn < 0.0:
                        fn = 0.0
                    zeta = hist[p, 1] + dz
                    if cap and kst * abs(zeta) > mu * abs(fn):
                        zeta = _sign(zeta) * mu * abs(fn) / kst
                    fs = -min(kst * abs(zeta), mu * abs(fn)) * _sign(zeta)
                    hist[p, 1] = zeta
                else:
                    hrow = hist[p]
                    fn = normal_force_kernel(ncode, pl, xi, xid, hrow, hout)
                    hrow[0] = hout[0]
                    fs = tangential_force_kernel(tcode, tpar, vs, fn, dz, 0.0, hrow, hout)
                    for h in range(1, N_HISTORY):
                        hrow[h] = hout[h]
                pcfx[p] = fn * nx + fs * ny
                pcfy[p] = fn * ny - fs * nx
                pfs[p] = fs
                pon[p] = 1
        cnt[c] = nc
        mov[c] = mo


@njit(cache=True)
def _kick_drift_one(k, half, dt, Lx, x, y, vx, vy, w, ax, ay, aw, vpx, vpy, wp, xref, yref, skin2):
    """Free grain k: half-kick, predicted velocities, drift (periodic in x); True when it has moved
    farther than the skin from where the neighbour list was built."""
    vx[k] += half * ax[k]
    vy[k] += half * ay[k]
    w[k] += half * aw[k]
    vpx[k] = vx[k] + half * ax[k]
    vpy[k] = vy[k] + half * ay[k]
    wp[k] = w[k] + half * aw[k]
    xn = x[k] + dt * vx[k]
    if xn >= Lx:
        xn -= Lx
    elif xn < 0.0:
        xn += Lx
    x[k] = xn
    y[k] += dt * vy[k]
    dxr = _min_image(x[k] - xref[k], Lx)
    dyr = y[k] - yref[k]
    return dxr * dxr + dyr * dyr > skin2


@njit(parallel=True, cache=True)
def _gather_pass(gb, n_free, half, dt, Lx, gravity, next_step, want_ke, x, y, vx, vy, w, ax, ay, aw, vpx, vpy, wp, r, inv_m,
                 inv_I, xref, yref, skin2, start, rstart, rpair, pcfx, pcfy, pfs, pon, fx, fy, tq, kei, moved):
    """Each grain sums its pair forces (partner pairs first, then its own row: the serial order); the free
    grains get the second half-kick (and their kinetic energies into kei if ``want_ke``: a sample step)
    and, if ``next_step``, the next step's half-kick and drift (with the displacement test of the
    neighbour list, per chunk in ``moved``)."""
    nch = gb.size - 1
    for c in prange(nch):
        mv = 0
        for k in range(gb[c], gb[c + 1]):
            sx = 0.0
            sy = 0.0
            st = 0.0
            rk = r[k]
            for q in range(rstart[k], rstart[k + 1]):
                p = rpair[q]
                sx += pcfx[p]
                sy += pcfy[p]
                st += rk * pfs[p]
            for p in range(start[k], start[k + 1]):
                sx -= pcfx[p]
                sy -= pcfy[p]
                st += rk * pfs[p]
            fx[k] = sx
            fy[k] = sy
            tq[k] = st
            if k < n_free:
                ax[k] = sx * inv_m[k]
                ay[k] = sy * inv_m[k] - gravity
                aw[k] = st * inv_I[k]
                vx[k] += half * ax[k]
                vy[k] += half * ay[k]
                w[k] += half * aw[k]
                if want_ke:
                    kei[k] = 0.5 * (vx[k] * vx[k] + vy[k] * vy[k]) / inv_m[k] + 0.5 * w[k] * w[k] / inv_I[k]
                if next_step and _kick_drift_one(k, half, dt, Lx, x, y, vx, vy, w, ax, ay, aw, vpx, vpy, wp,
                                                 xref, yref, skin2):
                    mv = 1
        moved[c] = mv


@njit(parallel=True, cache=True)
def _kick_drift(n_free, half, dt, Lx, x, y, vx, vy, w, ax, ay, aw, vpx, vpy, wp, xref, yref, skin2, moved):
    """The first half-kick and the drift of the free grains (the first step of a call)."""
    nch = moved.size
    b = _even_bounds(n_free, nch)
    for c in prange(nch):
        mv = 0
        for i in range(b[c], b[c + 1]):
            if _kick_drift_one(i, half, dt, Lx, x, y, vx, vy, w, ax, ay, aw, vpx, vpy, wp, xref, yref, skin2):
                mv = 1
        moved[c] = mv


# ----------------------------------------------------------------------------- the step
@njit(cache=True)
def advance_parallel(nthreads, nsteps, step0, dt, sample_every, x, y, vx, vy, w, ax, ay, aw, r, inv_m, inv_I, bx, by, n_free,
                     n_bottom, plate, pp, xref, yref, start, nbr, hist, ncode, npar, gcoef, tcode, tpar, skin, Lx,
                     gravity, rec, acc, counters):
    """:func:`frictionfem.granular.shear.model.advance` (the same arguments after ``nthreads``, the same
    result, the same bits) with the pair forces, the force sums and the grain updates in ``nthreads`` chunks
    on the numba threads (set ``numba.set_num_threads(nthreads)`` before the call; a numba-compiled
    ``get_num_threads`` would stop the on-disk cache)."""
    N = x.size
    n_wall_end = n_free + n_bottom
    half = 0.5 * dt
    nch = max(1, min(nthreads, N))
    vpx = np.zeros(N)
    vpy = np.zeros(N)
    wp = np.zeros(N)                      # wall grains: 0 (plate grains: set each step)
    fx = np.empty(N)
    fy = np.empty(N)
    tq = np.empty(N)
    kei = np.zeros(N)
    moved = np.zeros(nch, np.int64)
    cnt = np.zeros(nch, np.int64)
    mov = np.zeros(nch)
    has_plate = pp[5] != 0.0
    Mp = pp[0]
    W = pp[1]
    ks = pp[2]
    vdrive = pp[3]
    skin2 = 0.25 * skin * skin
    linear = ncode == 0
    P = nbr.size
    rstart, rpair = reverse_index(start, nbr, N)
    pk = np.empty(P)
    pg = np.empty(P)
    _pair_laws(nch, start, nbr, r, inv_m, gcoef, linear, npar, pk, pg)
    pcfx = np.empty(P)
    pcfy = np.empty(P)
    pfs = np.empty(P)
    pon = np.zeros(P, np.int8)
    cb = _balanced_bounds(start, N, nch)
    gw = start + rstart
    gb = _balanced_bounds(gw, N, nch)
    if nsteps > 0:
        _kick_drift(n_free, half, dt, Lx, x, y, vx, vy, w, ax, ay, aw, vpx, vpy, wp, xref, yref, skin2, moved)
    for step in range(nsteps):
        t = (step0 + step + 1) * dt
        # (the free grains' half-kick and drift: done by the previous gather pass or _kick_drift)
        if has_plate:
            _plate_kick_drift(n_wall_end, N, half, dt, Lx, plate, bx, by, x, y, vx, vy, vpx, vpy, wp)
        # neighbour list
        need = False
        for c in range(nch):
            if moved[c] != 0:
                need = True
        if not need:
            for i in range(n_free, N):
                dxr = _min_image(x[i] - xref[i], Lx)
                dyr = y[i] - yref[i]
                if dxr * dxr + dyr * dyr > skin2:
                    need = True
                    break
        if need:
            start, nbr, hist = build_neighbours_parallel(nch, x, y, r, n_free, n_bottom, Lx, skin, start, nbr, hist)
            for i in range(N):
                xref[i] = x[i]
                yref[i] = y[i]
            counters[1] += 1
            P = nbr.size
            rstart, rpair = reverse_index(start, nbr, N)
            pk = np.empty(P)
            pg = np.empty(P)
            _pair_laws(nch, start, nbr, r, inv_m, gcoef, linear, npar, pk, pg)
            pcfx = np.empty(P)
            pcfy = np.empty(P)
            pfs = np.empty(P)
            pon = np.zeros(P, np.int8)
            cb = _balanced_bounds(start, N, nch)
            gw = start + rstart
            gb = _balanced_bounds(gw, N, nch)
        # forces
        sample = (step0 + step + 1) % sample_every == 0 and counters[0] < rec.shape[0]
        _pair_pass(cb, x, y, r, vx, vy, w, vpx, vpy, wp, start, nbr, hist, pk, pg, ncode, npar, tcode, tpar, Lx, dt,
                   pcfx, pcfy, pfs, pon, cnt, mov, sample)
        ncontact = 0
        maxov = 0.0
        for c in range(nch):
            ncontact += cnt[c]
            if mov[c] > maxov:
                maxov = mov[c]
        counters[2] += ncontact
        nxt = step + 1 < nsteps
        _gather_pass(gb, n_free, half, dt, Lx, gravity, nxt, sample, x, y, vx, vy, w, ax, ay, aw, vpx, vpy, wp, r, inv_m,
                     inv_I, xref, yref, skin2, start, rstart, rpair, pcfx, pcfy, pfs, pon, fx, fy, tq, kei, moved)
        fsp = _walls_and_plate(n_free, n_wall_end, N, has_plate, ks, pp, vdrive, t, Mp, W, half, fx, fy, vx, vy, plate, acc)
        if sample:
            ke = 0.0
            for i in range(n_free):
                ke += kei[i]
            k = counters[0]
            n = acc[4]
            rec[k, 0] = t
            rec[k, 1] = pp[4] + vdrive * t
            rec[k, 2] = plate[0]
            rec[k, 3] = plate[1]
            rec[k, 4] = plate[2]
            rec[k, 5] = fsp
            rec[k, 6] = acc[0] / n
            rec[k, 7] = acc[1] / n
            rec[k, 8] = acc[2] / n
            rec[k, 9] = acc[3] / n
            rec[k, 10] = ke
            rec[k, 11] = ncontact
            rec[k, 12] = maxov
            counters[0] += 1
            for a in range(5):
                acc[a] = 0.0
    return start, nbr, hist


@njit(cache=True)
def pair_forces(nthreads, x, y, vx, vy, w, r, inv_m, n_free, n_bottom, start, nbr, hist, ncode, npar, gcoef, tcode, tpar,
                Lx):
    """The contact forces and torques (fx, fy, tq) on every grain of a state, by the parallel passes (pair
    pass + gather; dζ = 0, the histories are not changed): the forces the parallel step uses, for the
    tests against the serial loop; ``nthreads`` chunks)."""
    N = x.size
    nch = max(1, min(nthreads, N))
    P = nbr.size
    rstart, rpair = reverse_index(start, nbr, N)
    pk = np.empty(P)
    pg = np.empty(P)
    _pair_laws(nch, start, nbr, r, inv_m, gcoef, ncode == 0, npar, pk, pg)
    pcfx = np.empty(P)
    pcfy = np.empty(P)
    pfs = np.empty(P)
    pon = np.zeros(P, np.int8)
    cnt = np.zeros(nch, np.int64)
    mov = np.zeros(nch)
    h = hist.copy()
    _pair_pass(_balanced_bounds(start, N, nch), x, y, r, vx, vy, w, vx, vy, w, start, nbr, h, pk, pg, ncode, npar,
               tcode, tpar, Lx, 0.0, pcfx, pcfy, pfs, pon, cnt, mov, True)
    fx = np.empty(N)
    fy = np.empty(N)
    tq = np.empty(N)
    z = np.zeros(N)
    _gather_pass(_balanced_bounds(start + rstart, N, nch), 0, 0.0, 0.0, Lx, 0.0, False, False, x, y, z.copy(), z.copy(),
                 z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), r, inv_m, inv_m, x, y, 0.0,
                 start, rstart, rpair, pcfx, pcfy, pfs, pon, fx, fy, tq, z.copy(), np.zeros(nch, np.int64))
    return fx, fy, tq
