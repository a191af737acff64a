"""DEM engine for a sheared 2D granular layer: frictional disks between a rough bottom wall
and a rough top plate, periodic in x; the plate carries a constant load W and is dragged through a
spring k whose far end moves at constant velocity v.  The spring force is the friction force.

Physics and units: docs/granular_shear.md.  Dimensionless units: lengths in ℓ₀ (the unit in which the
diameters are given, e.g. 0.2–2.0), masses in m₀ = the mass of a disk of diameter ℓ₀ (areal density
ρ = 4/π, so m = d²), forces in f₀ = the unit of W; k_n is then the contact stiffness in f₀/ℓ₀ and the
time unit is t₀ = (m₀ℓ₀/f₀)^(1/2).

Contact laws: the force-scheme module :mod:`frictionfem.granular.forces`, called from the
compiled loop through its dispatchers ``normal_force_kernel`` and ``tangential_force_kernel`` with a
per-contact history row (``forces.N_HISTORY`` values).  Adapter (this module): the packed parameter
vector of the normal law is rewritten per contact, because in a polydisperse packing the damping
that gives a fixed restitution depends on the pair's reduced mass (linear law:
γ_n = 2 L (k_n m_eff)^(1/2)/(π² + L²)^(1/2), L = −ln e_n, the inversion of eqs. 3–4) and the Hertz
stiffness on its reduced radius (k̃ = k_hertz (4R_eff)^(1/2), γ̃ = a (m_eff k̃)^(1/2)).

Numerics: velocity Verlet (kick–drift–kick); damping forces use the predicted velocity
v + Δt·a (as the force-scheme module's Verlet), the tangential displacement increment is
dζ = v_s(t + Δt/2)·Δt with the half-step velocities (the exact displacement of the step); a Verlet
neighbour list (cutoff R_i + R_j + skin) built from a cell list and rebuilt when any grain has moved
more than skin/2; the contact histories are carried across rebuilds.  Glued wall grains never
rotate; the plate grains move with the plate (x and y; no rotation: the plate is periodic).  Serial
loops (:func:`advance`, the reference engine): the result is bit-for-bit the same for the same input on
one platform, whatever the chunking of the run.  :mod:`.parallel` runs the same step on several threads
with the same bits (``Simulation(..., engine="parallel", threads=n)``).

Particle order: free grains [0, n_free), bottom-wall grains [n_free, n_free + n_bottom), plate grains
after them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from .. import forces as _f
from ..forces import N_HISTORY, normal_force_kernel, tangential_force_kernel
from ...numba_cache import drop_stale_cache
from .pairs import _kind, _min_image, _pair_geometry, _pair_law, _sort_merge_row, _unit_normal
from .plate import _NREC, REC_FIELDS, _plate_kick_drift, _walls_and_plate

drop_stale_cache(__file__, str(Path(__file__).parents[1] / "forces.py"), str(Path(__file__).with_name("pairs.py")),
                 str(Path(__file__).with_name("plate.py")))

__all__ = ["ENGINES", "NORMAL_LAWS", "TANGENTIAL_LAWS", "REC_FIELDS", "Laws", "Cell", "Simulation", "make_laws",
           "contact_time", "min_contact_time", "sample_diameters", "build_cell", "pack_cell", "benchmark",
           "build_neighbours", "advance"]

#: normal laws the engine supports (names of :data:`forces.NORMAL_LAWS`)
NORMAL_LAWS = ("linear", "kuwabara_kono")
#: tangential laws the engine supports (names of :data:`forces.TANGENTIAL_LAWS`)
TANGENTIAL_LAWS = ("cundall_strack", "coulomb_viscous", "walton_braun", "none")
#: step engines: the serial reference loop (:func:`advance`) and the parallel one
#: (:func:`frictionfem.granular.shear.parallel.advance_parallel`, the same bits on any number of threads)
ENGINES = ("serial", "parallel")


# ----------------------------------------------------------------------------- neighbour list
# (the pair kernels both engines share are in .pairs, the plate and walls in .plate)
@njit(cache=True)
def _apply_pair(fx, fy, tq, r, i, j, fn, fs, nx, ny):
    """Add the normal force fn and tangential force fs of contact (i, j) (normal n from i
    to j) to both grains, and their torques."""
    cfx = fn * nx + fs * ny
    cfy = fn * ny - fs * nx
    fx[j] += cfx
    fy[j] += cfy
    fx[i] -= cfx
    fy[i] -= cfy
    tq[i] += r[i] * fs
    tq[j] += r[j] * fs


@njit(cache=True)
def _scan_row(i, x, y, r, n_free, n_wall_end, Lx, skin, head, nxt, cxs, cys, ncx, ncy, offs, out, pos, write):
    """Partners j > i of grain i within the cutoff (written to out[pos:] if ``write``); returns their number."""
    ki = _kind(i, n_free, n_wall_end)
    n = 0
    for oy in range(-1, 2):
        cy = cys[i] + oy
        if cy < 0 or cy >= ncy:
            continue
        for ox in offs:
            cx = (cxs[i] + ox) % ncx
            j = head[cy * ncx + cx]
            while j >= 0:
                if j > i and (ki == 0 or _kind(j, n_free, n_wall_end) != ki):
                    dx = _min_image(x[j] - x[i], Lx)
                    dy = y[j] - y[i]
                    rc = r[i] + r[j] + skin
                    if dx * dx + dy * dy < rc * rc:
                        if write:
                            out[pos + n] = j
                        n += 1
                j = nxt[j]
    return n


@njit(cache=True)
def _cell_grid(x, y, r, Lx, skin):
    """The cell list of :func:`build_neighbours`: cells of side >= 2 R_max + skin, each listing its grains
    ascending (linked list head/nxt).  Returns (head, nxt, cxs, cys, ncx, ncy, offs)."""
    N = x.size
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
    head = -np.ones(ncx * ncy, np.int64)
    nxt = -np.ones(N, np.int64)
    cxs = np.empty(N, np.int64)
    cys = np.empty(N, np.int64)
    for i in range(N - 1, -1, -1):            # reverse insertion: each cell lists its grains ascending
        cx = min(int(x[i] / cw), ncx - 1)
        cy = min(int((y[i] - ymin) / c), ncy - 1)
        cxs[i] = cx
        cys[i] = cy
        k = cy * ncx + cx
        nxt[i] = head[k]
        head[k] = i
    offs = np.array([-1, 0, 1]) if ncx >= 3 else (np.array([0]) if ncx == 1 else np.array([0, 1]))
    return head, nxt, cxs, cys, ncx, ncy, offs


@njit(cache=True)
def build_neighbours(x, y, r, n_free, n_bottom, Lx, skin, start_old, nbr_old, hist_old):
    """Verlet list (CSR: row i holds the partners j > i, ascending, with |r_ij| < R_i + R_j + skin; no
    pairs of two grains of the same wall) from a cell list; the history rows of pairs already in the
    old list are carried over, new pairs start at zero.  Returns (start, nbr, hist)."""
    N = x.size
    n_wall_end = n_free + n_bottom
    head, nxt, cxs, cys, ncx, ncy, offs = _cell_grid(x, y, r, Lx, skin)
    count = np.zeros(N, np.int64)
    dummy = np.zeros(0, np.int64)
    for i in range(N):
        count[i] = _scan_row(i, x, y, r, n_free, n_wall_end, Lx, skin, head, nxt, cxs, cys, ncx, ncy, offs,
                             dummy, 0, False)
    start = np.zeros(N + 1, np.int64)
    for i in range(N):
        start[i + 1] = start[i] + count[i]
    nbr = np.empty(start[N], np.int64)
    for i in range(N):
        _scan_row(i, x, y, r, n_free, n_wall_end, Lx, skin, head, nxt, cxs, cys, ncx, ncy, offs, nbr, start[i],
                  True)
    hist = np.zeros((start[N], N_HISTORY))
    for i in range(N):
        _sort_merge_row(i, start, nbr, hist, start_old, nbr_old, hist_old)
    return start, nbr, hist


# ----------------------------------------------------------------------------- the step
@njit(cache=True)
def advance(nsteps, step0, dt, sample_every, x, y, vx, vy, w, ax, ay, aw, r, inv_m, inv_I, bx, by, n_free,
            n_bottom, plate, pp, xref, yref, start, nbr, hist, ncode, npar, gcoef, tcode, tpar, skin, Lx, gravity,
            rec, acc, counters):
    """Advance ``nsteps`` velocity-Verlet steps from step number ``step0`` (time step0·dt).

    Arrays of all N grains: x (wrapped into [0, Lx)), y, vx, vy, w (spin), ax, ay, aw (accelerations of
    the last force evaluation), r, inv_m, inv_I (0 for wall grains); bx, by: offsets of the plate grains
    from the plate reference (X, Y).  ``plate``: [X, Y, VX, VY, AX, AY] (X unwrapped); ``pp``: [mass, W, k,
    v, drive0, has_plate] — the spring's far end is at drive0 + v·t.  ``npar``/``tpar``: packed laws of
    :mod:`.forces` (npar[0], npar[1] are rewritten per contact from ``gcoef`` = (k_n or k_hertz, damping
    coefficient)).  ``rec``: (n_samples, len(REC_FIELDS)) rows written every ``sample_every`` steps
    (``counters[0]`` = rows written so far); ``acc``: running sums for the window means (reset at each
    sample); ``counters``: [rows written, list rebuilds, pair force evaluations].
    Returns (start, nbr, hist), the (possibly rebuilt) neighbour list.
    """
    N = x.size
    n_wall_end = n_free + n_bottom
    half = 0.5 * dt
    vpx = np.empty(N)
    vpy = np.empty(N)
    wp = np.empty(N)
    fx = np.empty(N)
    fy = np.empty(N)
    tq = np.empty(N)
    pl = npar.copy()
    hout = np.zeros(N_HISTORY)
    has_plate = pp[5] != 0.0
    Mp = pp[0]
    W = pp[1]
    ks = pp[2]
    vdrive = pp[3]
    skin2 = 0.25 * skin * skin
    linear = ncode == 0
    for step in range(nsteps):
        t = (step0 + step + 1) * dt
        # kick (half step) and drift
        for i in range(n_free):
            vx[i] += half * ax[i]
            vy[i] += half * ay[i]
            w[i] += half * aw[i]
            vpx[i] = vx[i] + half * ax[i]
            vpy[i] = vy[i] + half * ay[i]
            wp[i] = w[i] + half * aw[i]
            xn = x[i] + dt * vx[i]
            if xn >= Lx:
                xn -= Lx
            elif xn < 0.0:
                xn += Lx
            x[i] = xn
            y[i] += dt * vy[i]
        for i in range(n_free, n_wall_end):
            vpx[i] = 0.0
            vpy[i] = 0.0
            wp[i] = 0.0
        if has_plate:
            _plate_kick_drift(n_wall_end, N, half, dt, Lx, plate, bx, by, x, y, vx, vy, vpx, vpy, wp)
        # neighbour list
        need = False
        for i in range(N):
            dxr = _min_image(x[i] - xref[i], Lx)
            dyr = y[i] - yref[i]
            if dxr * dxr + dyr * dyr > skin2:
                need = True
                break
        if need:
            start, nbr, hist = build_neighbours(x, y, r, n_free, n_bottom, Lx, skin, start, nbr, hist)
            for i in range(N):
                xref[i] = x[i]
                yref[i] = y[i]
            counters[1] += 1
        # forces
        for i in range(N):
            fx[i] = 0.0
            fy[i] = 0.0
            tq[i] = 0.0
        ncontact = 0
        maxov = 0.0
        for i in range(N):
            for p in range(start[i], start[i + 1]):
                j = nbr[p]
                dx, dy, d2, rs = _pair_geometry(x, y, r, i, j, Lx)
                if d2 >= rs * rs:
                    if hist[p, 0] != 0.0 or hist[p, 1] != 0.0:
                        for h in range(N_HISTORY):
                            hist[p, h] = 0.0          # the contact opened: its history ends
                    continue
                d, nx, ny = _unit_normal(dx, dy, d2)
                xi = rs - d
                ncontact += 1
                ov = xi / (2.0 * min(r[i], r[j]))
                if ov > maxov:
                    maxov = ov
                _pair_law(pl, gcoef, linear, 1.0 / (inv_m[i] + inv_m[j]), r[i], r[j])
                rvx = vpx[j] - vpx[i]
                rvy = vpy[j] - vpy[i]
                xid = -(rvx * nx + rvy * ny)
                vs = rvx * ny - rvy * nx + wp[i] * r[i] + wp[j] * r[j]
                hx = vx[j] - vx[i]
                hy = vy[j] - vy[i]
                dz = dt * (hx * ny - hy * nx + w[i] * r[i] + w[j] * r[j])
                hrow = hist[p]
                fn = normal_force_kernel(ncode, pl, xi, xid, hrow, hout)
                hrow[0] = hout[0]
                fs = tangential_force_kernel(tcode, tpar, vs, fn, dz, 0.0, hrow, hout)
                for h in range(1, N_HISTORY):
                    hrow[h] = hout[h]
                _apply_pair(fx, fy, tq, r, i, j, fn, fs, nx, ny)
        counters[2] += ncontact
        # kick (second half)
        ke = 0.0
        for i in range(n_free):
            ax[i] = fx[i] * inv_m[i]
            ay[i] = fy[i] * inv_m[i] - gravity
            aw[i] = tq[i] * inv_I[i]
            vx[i] += half * ax[i]
            vy[i] += half * ay[i]
            w[i] += half * aw[i]
            ke += 0.5 * (vx[i] * vx[i] + vy[i] * vy[i]) / inv_m[i] + 0.5 * w[i] * w[i] / inv_I[i]
        fsp = _walls_and_plate(n_free, n_wall_end, N, has_plate, ks, pp, vdrive, t, Mp, W, half, fx, fy, vx, vy, plate, acc)
        if (step0 + step + 1) % sample_every == 0 and counters[0] < rec.shape[0]:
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
def _initial_forces(x, y, vx, vy, w, ax, ay, aw, r, inv_m, inv_I, n_free, n_bottom, start, nbr, hist, ncode,
                    npar, gcoef, tcode, tpar, Lx, gravity):
    """Accelerations of the free grains at the initial state (no history change: dζ = 0)."""
    N = x.size
    fx = np.zeros(N)
    fy = np.zeros(N)
    tq = np.zeros(N)
    pl = npar.copy()
    hcopy = np.zeros(N_HISTORY)
    hout = np.zeros(N_HISTORY)
    for i in range(N):
        for p in range(start[i], start[i + 1]):
            j = nbr[p]
            dx, dy, d2, rs = _pair_geometry(x, y, r, i, j, Lx)
            if d2 >= rs * rs:
                continue
            d, nx, ny = _unit_normal(dx, dy, d2)
            _pair_law(pl, gcoef, ncode == 0, 1.0 / (inv_m[i] + inv_m[j]), r[i], r[j])
            rvx = vx[j] - vx[i]
            rvy = vy[j] - vy[i]
            for h in range(N_HISTORY):
                hcopy[h] = hist[p, h]
            fn = normal_force_kernel(ncode, pl, rs - d, -(rvx * nx + rvy * ny), hcopy, hout)
            vs = rvx * ny - rvy * nx + w[i] * r[i] + w[j] * r[j]
            fs = tangential_force_kernel(tcode, tpar, vs, fn, 0.0, 0.0, hcopy, hout)
            _apply_pair(fx, fy, tq, r, i, j, fn, fs, nx, ny)
    for i in range(n_free):
        ax[i] = fx[i] * inv_m[i]
        ay[i] = fy[i] * inv_m[i] - gravity
        aw[i] = tq[i] * inv_I[i]
    return fx, fy


# ----------------------------------------------------------------------------- laws
@dataclass(frozen=True)
class Laws:
    """The contact laws of a cell, as the force-scheme module's law objects plus the per-pair rules.

    ``normal``: linear (k_n, restitution e_n for every pair) or kuwabara_kono (k_hertz for R_eff = 1/4,
    dimensionless damping a: γ̃ = a (m_eff k̃)^(1/2)); ``tangential``: a :class:`forces.TangentialLaw`.
    """

    normal_name: str
    k: float
    damping: float               # e_n (linear) or a (kuwabara_kono)
    tangential: _f.TangentialLaw
    no_attraction: bool = True

    def __post_init__(self):
        if self.normal_name not in NORMAL_LAWS:
            raise ValueError(f"normal law {self.normal_name!r} not supported here; allowed: {NORMAL_LAWS}")
        if self.tangential.name not in TANGENTIAL_LAWS:
            raise ValueError(f"tangential law {self.tangential.name!r} not supported here; allowed: {TANGENTIAL_LAWS}")

    @property
    def ncode(self) -> int:
        """Index of the normal law in :data:`frictionfem.granular.forces.NORMAL_LAWS`."""
        return _f.NORMAL_LAWS.index(self.normal_name)

    @property
    def gcoef(self) -> np.ndarray:
        """(stiffness, damping coefficient) the kernel turns into per-pair (k, γ)."""
        if self.normal_name == "linear":
            L = -math.log(self.damping)
            return np.array([self.k, 2.0 * L / math.sqrt(math.pi ** 2 + L * L)])
        return np.array([self.k, self.damping])

    def npar(self) -> np.ndarray:
        """Packed normal-law parameters for the kernel (those of :class:`frictionfem.granular.forces.NormalLaw`)."""
        if self.normal_name == "linear":
            law = _f.linear(self.k, 0.0, self.no_attraction)
        else:
            law = _f.kuwabara_kono_law(self.k, 0.0, self.no_attraction)
        return law.params

    def normal_law_for_pair(self, m_eff: float, r1: float, r2: float) -> _f.NormalLaw:
        """The force-scheme module's NormalLaw that this engine applies to a pair (m_eff, R₁, R₂)."""
        g = self.gcoef
        if self.normal_name == "linear":
            return _f.linear(self.k, g[1] * math.sqrt(self.k * m_eff), self.no_attraction)
        kh = self.k * math.sqrt(4.0 * r1 * r2 / (r1 + r2))
        return _f.kuwabara_kono_law(kh, g[1] * math.sqrt(m_eff * kh), self.no_attraction)


def make_laws(normal: str = "linear", k_n: float = 1.0, e_n: float = 0.5, damping: float = 0.1,
              tangential: str = "cundall_strack", mu: float = 0.5, ks_over_kn: float = 1.0 / 3.0,
              gamma_s: float = 0.0, no_attraction: bool = True, cap_spring: bool = True) -> Laws:
    """Laws of the engine from a few numbers (k_s = ks_over_kn·k_n; for kuwabara_kono k_n is k_hertz)."""
    ks = ks_over_kn * k_n
    if tangential == "cundall_strack":
        t = _f.cundall_strack_law(ks, mu, cap_spring=cap_spring)
    elif tangential == "walton_braun":
        t = _f.walton_braun_tangential_law(ks, mu)
    elif tangential == "coulomb_viscous":
        t = _f.coulomb_viscous_law(mu, gamma_s)
    else:
        t = _f.no_friction()
    return Laws(normal, float(k_n), float(e_n if normal == "linear" else damping), t, no_attraction)


def contact_time(laws: Laws, m_eff: float, r_eff: float = 0.25, v: float = 1.0) -> float:
    """The time scale a step must resolve for a pair (m_eff, R_eff): the linear law's t_n (eq. 4, with the
    per-pair damping), the Hertz time eq. (7) at impact speed v for kuwabara_kono; and the Cundall–Strack
    tangential half-period of a disk contact if shorter (eq. 18 with mR²/I = 2)."""
    from .. import theory
    if laws.normal_name == "linear":
        law = laws.normal_law_for_pair(m_eff, 2 * r_eff, 2 * r_eff)
        tc = theory.linear_contact_time(law.k, law.gamma, m_eff)
    else:
        tc = theory.hertz_contact_time(laws.k * math.sqrt(4.0 * r_eff), m_eff, v)
    if laws.tangential.k_s > 0:
        tc = min(tc, math.pi / math.sqrt(3.0 * laws.tangential.k_s / m_eff))
    return tc


# ----------------------------------------------------------------------------- cell
@dataclass
class Cell:
    """Grains of a shear cell (or any set of disks): positions, velocities, radii, masses, kinds.

    Order: ``n_free`` free grains, ``n_bottom`` bottom-wall grains, then plate grains (offsets
    ``bx, by`` from the plate reference (X, Y)).  ``plate``: [X, Y, VX, VY, AX, AY];
    ``plate_mass``, ``W`` (load), ``k`` (spring), ``v`` (drive velocity).  No plate: ``has_plate=False``.
    """

    Lx: float
    x: np.ndarray
    y: np.ndarray
    r: np.ndarray
    m: np.ndarray
    n_free: int
    n_bottom: int
    vx: np.ndarray = None
    vy: np.ndarray = None
    w: np.ndarray = None
    bx: np.ndarray = None
    by: np.ndarray = None
    has_plate: bool = False
    plate: np.ndarray = field(default_factory=lambda: np.zeros(6))
    plate_mass: float = 1.0
    W: float = 0.0
    k: float = 0.0
    v: float = 0.0
    gravity: float = 0.0

    def __post_init__(self):
        N = self.x.size
        for name in ("x", "y", "r", "m"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name), dtype=float))
        for name in ("vx", "vy", "w", "bx", "by"):
            a = getattr(self, name)
            setattr(self, name, np.zeros(N) if a is None else np.ascontiguousarray(a, dtype=float))
        self.x = np.mod(self.x, self.Lx)

    @property
    def N(self) -> int:
        """Number of grains: free grains, bottom-wall grains and plate grains."""
        return self.x.size

    @property
    def n_plate(self) -> int:
        """Number of grains glued to the top plate."""
        return self.N - self.n_free - self.n_bottom

    def copy(self) -> "Cell":
        """A deep copy of the cell (every array copied), e.g. to restart from a packed state."""
        c = Cell(self.Lx, self.x.copy(), self.y.copy(), self.r.copy(), self.m.copy(), self.n_free, self.n_bottom,
                 self.vx.copy(), self.vy.copy(), self.w.copy(), self.bx.copy(), self.by.copy(), self.has_plate,
                 self.plate.copy(), self.plate_mass, self.W, self.k, self.v, self.gravity)
        return c


def sample_diameters(n: int, distribution: str, d_min: float, d_max: float, d: float, exponent: float,
                     rng: np.random.Generator) -> np.ndarray:
    """n diameters: ``monodisperse`` (all d), ``uniform`` on [d_min, d_max] or ``power_law`` with number
    density n(D) ∝ D^(−exponent) on [d_min, d_max] (inverse-CDF sampling)."""
    if distribution == "monodisperse":
        return np.full(n, float(d))
    u = rng.random(n)
    if distribution == "uniform":
        return d_min + (d_max - d_min) * u
    if distribution != "power_law":
        raise ValueError(f"unknown size distribution {distribution!r}")
    a = 1.0 - exponent
    if abs(a) < 1e-12:
        return d_min * (d_max / d_min) ** u
    return (d_min ** a + u * (d_max ** a - d_min ** a)) ** (1.0 / a)


def build_cell(n_free: int, Lx: float, diameters: np.ndarray, wall_diameter: float, wall_jitter: float,
               rng: np.random.Generator, fill_fraction: float = 0.35, plate_mass: float = 10.0, W: float = 1.0,
               k: float = 0.1, v: float = 1e-3, density: float = 4.0 / math.pi, gravity: float = 0.0) -> Cell:
    """A shear cell before compaction: a row of glued grains (diameter ``wall_diameter``, touching, centres at
    y = 0, heights jittered by ±wall_jitter·d/2 for roughness) as the bottom wall; the free grains placed at
    random without overlap (random sequential addition, largest first) in a box of area fraction
    ``fill_fraction``; the plate row at the top, just above the highest grain.  Masses m = ρπd²/4."""
    n_w = max(3, int(round(Lx / wall_diameter)))
    pitch = Lx / n_w
    rw = 0.5 * wall_diameter
    xw = (np.arange(n_w) + 0.5) * pitch
    yb = rw * wall_jitter * (2 * rng.random(n_w) - 1)
    yt = rw * wall_jitter * (2 * rng.random(n_w) - 1)
    d = np.sort(np.asarray(diameters, float))[::-1]
    area = float(np.sum(np.pi * d ** 2 / 4))
    H = area / (fill_fraction * Lx)
    y0 = rw * (1 + wall_jitter)
    xs = np.empty(n_free)
    ys = np.empty(n_free)
    placed = 0
    for i in range(n_free):
        ri = 0.5 * d[i]
        for attempt in range(100000):
            if attempt and attempt % 2000 == 0:
                H *= 1.05                               # too dense to place: make the box taller
            xc = rng.random() * Lx
            yc = y0 + ri + rng.random() * max(H - 2 * ri, 1e-9)
            if placed:
                dx = xs[:placed] - xc
                dx -= Lx * np.round(dx / Lx)
                dy = ys[:placed] - yc
                if np.any(dx * dx + dy * dy < (0.5 * d[:placed] + ri) ** 2):
                    continue
            dxw = xw - xc
            dxw -= Lx * np.round(dxw / Lx)
            if np.any(dxw ** 2 + (yb - yc) ** 2 < (rw + ri) ** 2):
                continue
            xs[placed] = xc
            ys[placed] = yc
            placed += 1
            break
        else:
            raise RuntimeError("could not place the grains; lower grains.n or raise cell.Lx")
    top = float(np.max(ys + 0.5 * d[:n_free])) if n_free else y0
    Y = top + rw * (1 + wall_jitter) + 1e-6
    x = np.r_[xs, xw, xw]
    y = np.r_[ys, yb, yt + Y]
    r = np.r_[0.5 * d[:n_free], np.full(2 * n_w, rw)]
    m = density * np.pi * r ** 2
    bx = np.r_[np.zeros(n_free + n_w), xw]
    by = np.r_[np.zeros(n_free + n_w), yt]
    plate = np.array([0.0, Y, 0.0, 0.0, 0.0, 0.0])
    return Cell(Lx, x, y, r, m, n_free, n_w, bx=bx, by=by, has_plate=True, plate=plate, plate_mass=plate_mass,
                W=W, k=k, v=v, gravity=gravity)


# ----------------------------------------------------------------------------- simulation
class Simulation:
    """A cell, its laws and its time step; :meth:`run` advances it and returns the sampled record.

    ``dt``: the step; ``skin``: Verlet-list skin; ``engine``: ``"serial"`` (:func:`advance`, the reference)
    or ``"parallel"`` (:func:`frictionfem.granular.shear.parallel.advance_parallel` on ``threads`` numba
    threads, 0: numba's count).  Deterministic: the same inputs give the same bits, with either engine on
    any number of threads.
    """

    def __init__(self, cell: Cell, laws: Laws, dt: float, skin: float = 0.1, engine: str = "serial",
                 threads: int = 0):
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be > 0, got {dt!r}")
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        if int(threads) < 0:
            raise ValueError(f"threads must be >= 0 (0: numba's default), got {threads!r}")
        self.engine = engine
        self.threads = int(threads)
        self.cell = cell
        self.laws = laws
        self.dt = float(dt)
        self.skin = float(skin)
        c = cell
        N = c.N
        self.inv_m = np.zeros(N)
        self.inv_I = np.zeros(N)
        self.inv_m[:c.n_free] = 1.0 / c.m[:c.n_free]
        self.inv_I[:c.n_free] = 1.0 / (0.5 * c.m[:c.n_free] * c.r[:c.n_free] ** 2)   # disks: I = mR²/2
        self.ax = np.zeros(N)
        self.ay = np.zeros(N)
        self.aw = np.zeros(N)
        self.step = 0
        self.counters = np.zeros(3, np.int64)
        self.acc = np.zeros(5)
        self.ncode = laws.ncode
        self.npar = laws.npar()
        self.gcoef = laws.gcoef
        self.tcode = laws.tangential.code
        self.tpar = laws.tangential.params
        self.xref = c.x.copy()
        self.yref = c.y.copy()
        e = np.zeros(1, np.int64)
        self.start, self.nbr, self.hist = build_neighbours(c.x, c.y, c.r, c.n_free, c.n_bottom, c.Lx, self.skin, e,
                                                           e, np.zeros((0, N_HISTORY)))
        self.pp = np.array([c.plate_mass, c.W, c.k, c.v, 0.0, 1.0 if c.has_plate else 0.0])
        self.drive0 = 0.0
        _initial_forces(c.x, c.y, c.vx, c.vy, c.w, self.ax, self.ay, self.aw, c.r, self.inv_m, self.inv_I, c.n_free,
                        c.n_bottom, self.start, self.nbr, self.hist, self.ncode, self.npar, self.gcoef, self.tcode,
                        self.tpar, c.Lx, c.gravity)
        if c.has_plate:
            self._plate_accel()

    def _plate_accel(self):
        """Plate accelerations from the current contact forces (used at start and after a drive change)."""
        c = self.cell
        fx, fy = _initial_forces(c.x, c.y, c.vx, c.vy, c.w, self.ax, self.ay, self.aw, c.r, self.inv_m, self.inv_I,
                                 c.n_free, c.n_bottom, self.start, self.nbr, self.hist, self.ncode, self.npar,
                                 self.gcoef, self.tcode, self.tpar, c.Lx, c.gravity)
        s = c.n_free + c.n_bottom
        t = self.step * self.dt
        fsp = self.pp[2] * (self.pp[4] + self.pp[3] * t - c.plate[0])
        c.plate[4] = (fsp + fx[s:].sum()) / self.pp[0]
        c.plate[5] = (fy[s:].sum() - self.pp[1]) / self.pp[0]

    @property
    def n_threads(self) -> int:
        """Threads of the parallel engine: ``threads``, or numba's count (NUMBA_NUM_THREADS: the cores, or
        what a joblib worker is given) when 0; at most numba's count.  1 for the serial engine."""
        if self.engine != "parallel":
            return 1
        import numba
        nmax = numba.config.NUMBA_NUM_THREADS
        return min(self.threads, nmax) if self.threads else nmax

    def clone(self, engine: str | None = None, threads: int | None = None) -> "Simulation":
        """A deep copy of the simulation (cell, neighbour list, histories, accelerations, drive), optionally
        with another engine or thread count: continuing both gives the same bits."""
        import copy
        new = copy.copy(self)
        new.cell = self.cell.copy()
        for name in ("inv_m", "inv_I", "ax", "ay", "aw", "counters", "acc", "npar", "gcoef", "xref", "yref",
                     "start", "nbr", "hist", "pp"):
            setattr(new, name, getattr(self, name).copy())
        if engine is not None:
            if engine not in ENGINES:
                raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
            new.engine = engine
        if threads is not None:
            new.threads = int(threads)
        return new

    @property
    def time(self) -> float:
        """Simulated time: steps taken times Δt (simulation units)."""
        return self.step * self.dt

    def set_drive(self, k: float | None = None, v: float | None = None, W: float | None = None,
                  relax_spring: bool = True, force: float = 0.0) -> None:
        """Change the spring, the drive velocity or the load from now on; with ``relax_spring`` the far end
        is put where the spring force is ``force`` (0: unstretched) at the current time."""
        if k is not None:
            self.pp[2] = k
        if v is not None:
            self.pp[3] = v
        if W is not None:
            self.pp[1] = W
        if relax_spring:
            self.pp[4] = self.cell.plate[0] - self.pp[3] * self.time + force / self.pp[2]
        self._plate_accel()

    def run(self, nsteps: int, sample_every: int = 100, progress=None, chunk: int = 20000) -> dict:
        """Advance ``nsteps`` steps; returns the record {field: array} of the samples taken (every
        ``sample_every`` steps, counted from step 0; the ``*_mean`` fields average over the steps of this call
        since the previous sample).  ``progress``: a tqdm-like object (``update(n)``); ``chunk``: steps per
        compiled call (between progress updates; the result does not depend on it)."""
        nsteps = int(nsteps)
        sample_every = max(1, int(sample_every))
        n_rec = (self.step + nsteps) // sample_every - self.step // sample_every
        rec = np.zeros((n_rec, _NREC))
        self.counters[0] = 0
        self.acc[:] = 0.0                  # window means: over the steps of this call since the last sample
        c = self.cell
        done = 0
        step_fn = advance
        extra = ()
        threads0 = None
        if self.engine == "parallel":
            import numba
            from .parallel import advance_parallel, set_spin_count
            set_spin_count()                  # before numba starts its threads (libgomp reads it at load)
            threads0 = numba.get_num_threads()
            nt = self.n_threads
            numba.set_num_threads(nt)
            extra = (nt,)

            def step_fn(*a):
                return advance_parallel(*extra, *a)
        try:
            while done < nsteps:
                n = min(chunk, nsteps - done)
                self.start, self.nbr, self.hist = step_fn(
                    n, self.step, self.dt, sample_every, c.x, c.y, c.vx, c.vy, c.w, self.ax, self.ay, self.aw, c.r,
                    self.inv_m, self.inv_I, c.bx, c.by, c.n_free, c.n_bottom, c.plate, self.pp, self.xref, self.yref,
                    self.start, self.nbr, self.hist, self.ncode, self.npar, self.gcoef, self.tcode, self.tpar,
                    self.skin, c.Lx, c.gravity, rec, self.acc, self.counters)
                self.step += n
                done += n
                if progress is not None:
                    progress.update(n)
        finally:
            if threads0 is not None:
                import numba
                numba.set_num_threads(threads0)
        rec = rec[:self.counters[0]]
        return {name: rec[:, i].copy() for i, name in enumerate(REC_FIELDS)}

    @property
    def n_rebuilds(self) -> int:
        """How many times the neighbour list has been rebuilt."""
        return int(self.counters[1])

    def kinetic_energy(self) -> float:
        """Translational kinetic energy of the free grains, ½ Σ m v² (simulation units)."""
        c = self.cell
        f = slice(0, c.n_free)
        return float(0.5 * np.sum(c.m[f] * (c.vx[f] ** 2 + c.vy[f] ** 2))
                     + 0.5 * np.sum(0.5 * c.m[f] * c.r[f] ** 2 * c.w[f] ** 2))


def min_contact_time(cell: Cell, laws: Laws, v_ref: float = 1.0) -> float:
    """The shortest contact time over the pair types present: the two smallest free grains, and the smallest
    free grain on a wall grain (m_eff = m)."""
    f = slice(0, cell.n_free)
    i = int(np.argmin(cell.m[f]))
    m0, r0 = cell.m[i], cell.r[i]
    ts = [contact_time(laws, 0.5 * m0, 0.5 * r0, v_ref)]
    if cell.N > cell.n_free:
        rw = float(cell.r[cell.n_free])
        ts.append(contact_time(laws, m0, r0 * rw / (r0 + rw), v_ref))
    return min(ts)


def pack_cell(sim: Simulation, t_settle: float, sample_every: int = 200, progress=None, ke_tol: float = 1e-10):
    """Compact the cell under its load with the drive at rest (v = 0, spring holding the plate) for at most
    ``t_settle`` time units, stopping early once the kinetic energy per grain is below ``ke_tol``·W·d̄.
    Returns the record."""
    v = sim.pp[3]
    sim.set_drive(v=0.0)
    nsteps = int(math.ceil(t_settle / sim.dt))
    recs = []
    c = sim.cell
    dbar = float(np.mean(2 * c.r[:c.n_free]))
    block = max(sample_every, int(math.ceil(50.0 / sim.dt / sample_every)) * sample_every)
    done = 0
    while done < nsteps:
        n = min(block, nsteps - done)
        recs.append(sim.run(n, sample_every, progress))
        done += n
        ke = recs[-1]["kinetic"]
        if ke.size and done * sim.dt > 0.25 * t_settle and ke[-1] < ke_tol * c.n_free * max(c.W, 1e-12) * dbar:
            if progress is not None:
                progress.update(nsteps - done)
            break
    sim.set_drive(v=v)
    return {k: np.concatenate([r[k] for r in recs]) for k in REC_FIELDS}


def benchmark(n_free: int = 2000, steps: int = 2000, repeats: int = 3, seed: int = 1, Lx: float | None = None,
              verbose: bool = True, pack_steps: int = 20000, threads=(1, 2), d_min: float = 0.5) -> dict:
    """Particle-steps per second of the compiled step at ``n_free`` disks: the serial engine and the parallel
    one on each thread count of ``threads``, run in the same process from the same packed state (best of
    ``repeats``, the cases interleaved: the machine is shared, so the best is the least disturbed).

    A power-law packing (d = ``d_min``–2, exponent 3, a layer about as high as wide) compacted for
    ``pack_steps`` steps under the pressure W/Lx = 0.01 k_n, then sheared (k = 0.05, v = 1e-3); Δt = t_c/20.
    Counts the free disks only (walls excluded); reports the contacts per grain of the timed steps, the
    process CPU time of each best run (one thread: what the wall time would be on an idle core; more:
    the threads' sum, spinning included), the load average (``os.getloadavg``) before and after, and
    whether every case ended in the same state, bit for bit (it must: the engines are the same
    arithmetic).
    """
    import os
    import numba
    load0 = os.getloadavg()
    rng = np.random.default_rng(seed)
    d = sample_diameters(n_free, "power_law", d_min, 2.0, 1.0, 3.0, rng)
    if Lx is None:
        Lx = float(round(math.sqrt(np.sum(d ** 2) * 2.0)))
    cell = build_cell(n_free, Lx, d, 1.0, 0.2, rng, fill_fraction=0.7, plate_mass=50.0, W=0.01 * Lx, k=0.05,
                      v=1e-3)
    laws = make_laws(k_n=1.0, e_n=0.5, mu=0.5)
    dt = min_contact_time(cell, laws) / 20
    nmax = numba.config.NUMBA_NUM_THREADS
    threads = [t for t in threads if t <= nmax]
    sim = Simulation(cell, laws, dt, skin=0.1, engine="parallel", threads=1)
    pack_cell(sim, pack_steps * dt)
    sim.set_drive(v=1e-3, force=0.3 * cell.W)
    sim.run(200, 100)
    cases = [("serial", 1)] + [("parallel", t) for t in threads]
    for eng, t in cases:                               # compile / load the cache, touch the code
        sim.clone(eng, t).run(20, 20)
    best = {c: math.inf for c in cases}
    cpu = {c: math.inf for c in cases}
    contacts = []
    rebuilds = {}
    finals = {}
    for _ in range(repeats):
        for c in cases:
            s = sim.clone(*c)
            c0 = int(s.counters[2])
            r0 = s.n_rebuilds
            t0 = time.perf_counter()
            p0 = time.process_time()
            s.run(steps, steps)
            if time.perf_counter() - t0 < best[c]:
                best[c] = time.perf_counter() - t0
                cpu[c] = time.process_time() - p0
            contacts.append((int(s.counters[2]) - c0) / steps / n_free)
            rebuilds[c] = s.n_rebuilds - r0
            finals[c] = (s.cell.x.copy(), s.cell.vx.copy(), s.cell.w.copy(), s.cell.plate.copy())
    ref = finals[cases[0]]
    same = all(all(np.array_equal(a, b) for a, b in zip(ref, f)) for f in finals.values())
    rate = {c: n_free * steps / best[c] for c in cases}
    serial = rate[cases[0]]
    rows = [{"engine": e, "threads": t, "best_s": best[(e, t)], "particle_steps_per_s": rate[(e, t)],
             "ratio_to_serial": rate[(e, t)] / serial, "cpu_s": cpu[(e, t)]} for e, t in cases]
    load1 = os.getloadavg()
    top = max(rows, key=lambda rw: rw["particle_steps_per_s"])
    out = {"n_free": n_free, "n_total": cell.N, "steps": steps, "repeats": repeats, "d_min": d_min,
           "best_s": top["best_s"], "particle_steps_per_s": top["particle_steps_per_s"], "cases": rows,
           "serial_particle_steps_per_s": serial, "identical_states": bool(same),
           "contacts_per_grain": float(np.mean(contacts)), "Lx": Lx, "rebuilds_per_run": rebuilds[cases[0]],
           "pack_steps": sim.step - 200, "loadavg_before": list(load0), "loadavg_after": list(load1),
           "cores": os.cpu_count()}
    if verbose:
        print(f"{n_free} free disks, d = {d_min:g}-2 ({cell.N} with walls, {out['contacts_per_grain']:.2f} contacts "
              f"per grain, {rebuilds[cases[0]]} list rebuilds), {steps} steps, best of {repeats}; "
              f"load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} on {os.cpu_count()} cores")
        for rw in rows:
            print(f"  {rw['engine']:8s} {rw['threads']} thread{'s' if rw['threads'] > 1 else ' '}: "
                  f"{rw['best_s']:.3f} s -> {rw['particle_steps_per_s']:.3e} particle-steps/s "
                  f"({rw['ratio_to_serial']:.2f} x serial; process CPU time {rw['cpu_s']:.3f} s)")
        print(f"  same final state in every case, bit for bit: {same}; load average after "
              f"{load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    return out
