"""Rupture-front kinematics of the block's base: pure functions of arrays.

Nothing here reads or changes a run's state; :class:`frictionfem.block.observables.Observer`
records the switch times and calls these functions.

Definitions
-----------
switch time t_k
    the end time of the step at which the slip speed of base node k rose above
    ``fronts.threshold`` (a stick→slip switch of the front tip).  Implicit runs: the accepted
    step (resolution: that step's Δt); explicit runs: the first such sub-step of each reported
    chunk, recorded inside the compiled kernel (resolution: the explicit Δt).
front of an event
    the nodes that left stick inside the event's window, with their first switch time there.
    A window opens at the start of the push, after every arrested precursor and at the end of
    every bulk slip; an arrested precursor closes it (its front), a bulk slip closes it once
    every node has switched (or at the slip's end).  The nodes slipping when the window opened
    (the *pre-slipped* zone) join the front only after they have stuck again.
nucleation
    the front node that switched first (ties: the one nearest the middle of the tied group).
direction
    ``"+x"`` (away from the pushed edge x = 0), ``"-x"`` (towards it), ``"bilateral"`` (both
    sides of the nucleation site run at least two node spacings) or ``"point"``.
front speed v_f(x)
    on each side of the nucleation site separately, the inverse of the least-squares slope
    dt/dx of the switch times of the nodes within ``smoothing``/2 of x (at least two nodes);
    ``inf`` where those nodes switched at the same time (the front crossed them within one
    time resolution).  ``mean_speed``: the same fit over a whole side (the side speeds
    averaged, weighted by their extents); ``max_speed``: the largest |v_f(x)|.
class
    against the wave speeds of the material: ``slow`` below ``slow_fraction``·c_R (0.1),
    ``sub-Rayleigh`` up to c_R, ``super-Rayleigh`` in (c_R, c_s] (the band in which a mode-II
    front has no steady solution), ``intersonic`` in (c_s, c_p], ``supersonic`` above c_p.
"""

from __future__ import annotations

import math

import numpy as np

CLASSES = ("slow", "sub-Rayleigh", "super-Rayleigh", "intersonic", "supersonic")


def rayleigh_speed(c_s: float, c_p: float) -> float:
    """Rayleigh wave speed: the root ξ = c_R/c_s in (0, 1) of
    (2 − ξ²)² − 4 √(1 − ξ²) √(1 − ξ² c_s²/c_p²) = 0 (bisection to round-off)."""
    k2 = (c_s / c_p) ** 2

    def f(x):
        x2 = x * x
        return (2.0 - x2) ** 2 - 4.0 * math.sqrt(1.0 - x2) * math.sqrt(1.0 - x2 * k2)

    # f < 0 for small ξ (≈ −2ξ²(1 − c_s²/c_p²)), f(1) = 1: the root lies in (0.874, 1) for
    # 0 ≤ ν < 0.5; bisect on (0.5, 1), widened should f(0.5) already be positive
    lo, hi = 0.5, 1.0
    if f(lo) > 0.0:
        lo = 1e-6
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0.0:
            hi = mid
        else:
            lo = mid
    return c_s * 0.5 * (lo + hi)


def wave_speeds(E: float, nu: float, rho: float, plane: str = "strain") -> dict:
    """c_s, c_R, c_p of the 2D elastic block (plane strain or plane stress, as configured)."""
    from .operators import elastic_lame
    lam, mu = elastic_lame(E, nu, plane)
    c_s = math.sqrt(mu / rho)
    c_p = math.sqrt((lam + 2.0 * mu) / rho)
    return {"c_s": c_s, "c_R": rayleigh_speed(c_s, c_p), "c_p": c_p}


def wave_speeds_of(cfg) -> dict:
    """:func:`wave_speeds` of a validated block config's ``[material]``."""
    m = cfg.material
    return wave_speeds(m.E, m.nu, m.rho, m.plane)


def classify(speed: float, speeds: dict, slow_fraction: float = 0.1) -> str:
    """The class of a front speed (magnitude) against c_s, c_R, c_p (module docstring)."""
    v = abs(speed)
    if not v == v:
        return "none"
    if v < slow_fraction * speeds["c_R"]:
        return "slow"
    if v <= speeds["c_R"]:
        return "sub-Rayleigh"
    if v <= speeds["c_s"]:
        return "super-Rayleigh"
    if v <= speeds["c_p"]:
        return "intersonic"
    return "supersonic"


def _slope(x: np.ndarray, t: np.ndarray) -> float:
    """Least-squares dt/dx; NaN with fewer than two distinct x."""
    if x.size < 2:
        return math.nan
    dx = x - x.mean()
    sxx = float(dx @ dx)
    if sxx <= 0.0:
        return math.nan
    return float(dx @ (t - t.mean())) / sxx


def _inv(s: float) -> float:
    if s != s:
        return math.nan
    return math.inf if s == 0.0 else 1.0 / s


def nucleation_index(x: np.ndarray, t: np.ndarray) -> int:
    """Index of the node that switched first (NaN times ignored); among nodes tied at the
    earliest time, the one nearest the middle of the tied group."""
    ok = np.isfinite(t)
    if not ok.any():
        raise ValueError("no node switched")
    tmin = np.min(t[ok])
    tied = np.flatnonzero(ok & (t == tmin))
    if tied.size == 1:
        return int(tied[0])
    xm = 0.5 * (x[tied].min() + x[tied].max())
    return int(tied[np.argmin(np.abs(x[tied] - xm))])


def front_velocity(x, t, smoothing: float, i_nuc: int | None = None) -> np.ndarray:
    """Signed front velocity v_f (along +x) at every node with a finite switch time: on each
    side of the nucleation node (included in both) the inverse least-squares slope of t(x)
    over the nodes within ``smoothing``/2; NaN for nodes without a switch time or with no
    neighbour inside the window, ±inf where the window's nodes switched at one time."""
    x = np.asarray(x, float)
    t = np.asarray(t, float)
    if smoothing <= 0.0:
        raise ValueError(f"smoothing must be > 0, got {smoothing!r}")
    v = np.full(x.size, np.nan)
    ok = np.isfinite(t)
    if not ok.any():
        return v
    if i_nuc is None:
        i_nuc = nucleation_index(x, t)
    xn = x[i_nuc]
    h = 0.5 * smoothing * (1.0 + 1e-9)
    for side in (1, -1):
        on = ok & (side * (x - xn) >= 0.0)
        idx = np.flatnonzero(on)
        for i in idx:
            if i == i_nuc:
                continue
            w = idx[np.abs(x[idx] - x[i]) <= h]
            s = _slope(x[w], t[w])
            if s != s:
                continue
            v[i] = math.copysign(math.inf, side) if s == 0.0 else 1.0 / s
    # the nucleation node: the speed of the side(s) leaving it (the slower one if both)
    near = [v[j] for j in (i_nuc - 1, i_nuc + 1) if 0 <= j < x.size and ok[j] and v[j] == v[j]]
    if near:
        v[i_nuc] = min(near, key=abs)
    return v


def analyse_front(x, t, smoothing: float, speeds: dict, slow_fraction: float = 0.1) -> dict:
    """Kinematics of one event's front from its switch times ``t`` (NaN: not in the front).

    Returns nucleation_x, nucleation_t, direction, extent (+x and −x of the nucleation site),
    mean_speed, max_speed, their classes, n_nodes and the signed ``velocity`` per node."""
    x = np.asarray(x, float)
    t = np.asarray(t, float)
    ok = np.isfinite(t)
    out = {"n_nodes": int(ok.sum()), "nucleation_x": math.nan, "nucleation_t": math.nan,
           "direction": "none", "extent_plus": 0.0, "extent_minus": 0.0, "duration": math.nan,
           "mean_speed": math.nan, "max_speed": math.nan, "class": "none", "class_mean": "none",
           "velocity": np.full(x.size, np.nan)}
    if not ok.any():
        return out
    i0 = nucleation_index(x, t)
    xn, tn = float(x[i0]), float(t[i0])
    dxn = float(np.min(np.diff(np.unique(x)))) if np.unique(x).size > 1 else 1.0
    vel = front_velocity(x, t, smoothing, i0)
    sides = {}
    for side, name in ((1, "plus"), (-1, "minus")):
        on = ok & (side * (x - xn) >= 0.0)
        ext = float(np.max(side * (x[on] - xn))) + 0.0
        out[f"extent_{name}"] = ext
        if on.sum() >= 2 and ext > 0.0:
            sides[name] = (ext, abs(_inv(_slope(x[on], t[on]))))
    big = [n for n, (e, _) in sides.items() if e >= 2.0 * dxn - 1e-12]
    if len(big) == 2:
        out["direction"] = "bilateral"
    elif big:
        out["direction"] = "+x" if big[0] == "plus" else "-x"
    elif sides:
        out["direction"] = "+x" if "plus" in sides else "-x"
    else:
        out["direction"] = "point"
    if sides:
        e = np.array([s[0] for s in sides.values()])
        sp = np.array([s[1] for s in sides.values()])
        out["mean_speed"] = math.inf if np.isinf(sp).any() else float((e * sp).sum() / e.sum())
    fin = np.abs(vel[np.isfinite(vel) | np.isinf(vel)])
    fin = fin[fin == fin]
    if fin.size:
        out["max_speed"] = float(fin.max())
    out.update(nucleation_x=xn, nucleation_t=tn, duration=float(np.max(t[ok]) - tn), velocity=vel,
               **{"class": classify(out["max_speed"], speeds, slow_fraction),
                  "class_mean": classify(out["mean_speed"], speeds, slow_fraction)})
    return out


def arrival_front(x, t, level: float) -> float:
    """Position reached by the front at time ``level``: the largest |x − x_nucleation| among the
    nodes that switched by then (0 before the nucleation)."""
    x = np.asarray(x, float)
    t = np.asarray(t, float)
    ok = np.isfinite(t)
    if not ok.any():
        return 0.0
    i0 = nucleation_index(x, t)
    hit = ok & (t <= level)
    return float(np.max(np.abs(x[hit] - x[i0]))) if hit.any() else 0.0
