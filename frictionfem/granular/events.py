"""Slip events of a friction-force signal F(t), their size distribution P(S) and its power-law exponent.

* :func:`turning_points` — the alternating maxima and minima of F with a noise threshold δ (a maximum is
  confirmed once F has fallen δ below it, a minimum once F has risen δ above it; wiggles smaller than δ
  are ignored, so a slip interrupted by a rise < δ counts as one event).
* :func:`find_events` — each drop from a confirmed maximum to the next confirmed minimum is a slip event:
  force drop ΔF, plate displacement ΔX = X(min) − X(max), duration, the force at the maximum.
* :func:`log_binned_pdf` — P(S) with logarithmic bins (density per unit S, Poisson errors).
* :func:`fit_power_law` — maximum-likelihood exponent β′ of P(S) ∝ S^(−β′) for S ≥ s_min (optionally
  truncated at s_max): the closed form β̂ = 1 + n/Σ ln(S_i/s_min) with σ = (β̂ − 1)/√n (Clauset, Shalizi &
  Newman, SIAM Rev. 51, 661 (2009), eqs. 3.1, 3.2), or the numerical maximum of the truncated likelihood
  with σ from its curvature; s_min may be chosen by minimising the Kolmogorov–Smirnov distance.
* :func:`bootstrap_power_law` — the same fit at a fixed s_min with a bootstrap percentile confidence interval
  of β′ (the events at or above s_min resampled with replacement).
* :func:`friction_averages` — the time-averaged friction force and the mean maximum friction force
  (the force at the onset of the slips, by default of those that end a stick).
* :func:`stick_fraction` — the fraction of the time the plate is at rest (|V| < tol·v); with the plate
  velocity, :func:`find_events` also flags the events that start from rest (``from_stick``): the slips
  of a stick-slip cycle, as opposed to the force fluctuations of a plate that never stops.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["turning_points", "find_events", "log_binned_pdf", "fit_power_law", "bootstrap_power_law", "power_law_sample",
           "friction_averages", "stick_fraction", "rest_mask", "STICK_TOL"]

#: the plate is "at rest" while |V| < STICK_TOL · v (v the drive velocity)
STICK_TOL = 0.1


@njit(cache=True)
def _zigzag(F, delta, out):
    """Indices of alternating confirmed extrema (+1 max, −1 min) into out (k, 2); returns k."""
    n = F.size
    k = 0
    if n == 0:
        return 0
    hi = 0          # candidate maximum while looking for one
    lo = 0          # candidate minimum while looking for one
    mode = 0        # 0: undecided, 1: looking for a maximum, -1: looking for a minimum
    for i in range(1, n):
        if mode == 0:
            if F[i] > F[hi]:
                hi = i
            if F[i] < F[lo]:
                lo = i
            if F[hi] - F[i] >= delta and hi < i:      # first swing down: hi is a maximum
                out[k, 0] = hi
                out[k, 1] = 1
                k += 1
                mode = -1
                lo = i
            elif F[i] - F[lo] >= delta and lo < i:    # first swing up: lo is a minimum
                out[k, 0] = lo
                out[k, 1] = -1
                k += 1
                mode = 1
                hi = i
        elif mode == 1:
            if F[i] > F[hi]:
                hi = i
            elif F[hi] - F[i] >= delta:
                out[k, 0] = hi
                out[k, 1] = 1
                k += 1
                mode = -1
                lo = i
        else:
            if F[i] < F[lo]:
                lo = i
            elif F[i] - F[lo] >= delta:
                out[k, 0] = lo
                out[k, 1] = -1
                k += 1
                mode = 1
                hi = i
    return k


def turning_points(F, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(indices, kinds) of the confirmed alternating extrema of F (kind +1 maximum, −1 minimum) with noise
    threshold δ = ``threshold`` > 0.  The last extremum is only listed once F has swung δ away from it."""
    F = np.ascontiguousarray(F, dtype=float)
    if not threshold > 0:
        raise ValueError(f"threshold must be > 0, got {threshold!r}")
    out = np.zeros((F.size, 2), np.int64)
    k = _zigzag(F, float(threshold), out)
    return out[:k, 0].copy(), out[:k, 1].copy()


def stick_fraction(t, V, v: float, tol: float = STICK_TOL, min_rest: float = 0.0) -> float:
    """Fraction of the samples with the plate at rest (see :func:`rest_mask`)."""
    V = np.asarray(V, float)
    return float(np.mean(rest_mask(t, V, v, tol, min_rest))) if V.size else float("nan")


def rest_mask(t, V, v: float, tol: float = STICK_TOL, min_rest: float = 0.0) -> np.ndarray:
    """Samples where the plate is at rest (|V| < tol·v) within a rest lasting at least ``min_rest``: a stick,
    not the instant an oscillating velocity passes through zero."""
    t = np.asarray(t, float)
    rest = np.abs(np.asarray(V, float)) < tol * v
    if min_rest <= 0 or not rest.any():
        return rest
    d = np.diff(np.r_[0, rest.astype(np.int8), 0])
    a, b = np.flatnonzero(d == 1), np.flatnonzero(d == -1)      # runs [a, b)
    keep = np.zeros_like(rest)
    for i, j in zip(a, b):
        if t[j - 1] - t[i] >= min_rest:
            keep[i:j] = True
    return keep


def find_events(t, F, X=None, threshold: float = 1e-3, V=None, v: float | None = None,
                tol: float = STICK_TOL, min_rest: float = 0.0) -> dict:
    """Slip events of the force signal F(t): every drop from a confirmed maximum to the next confirmed
    minimum (noise threshold δ, see :func:`turning_points`).

    Returns arrays ``i_start``, ``i_end`` (sample indices), ``t_start``, ``duration``, ``F_max`` (force at
    the maximum), ``dF`` (force drop, ≥ δ) and, when the plate position X is given, ``dX`` (plate
    displacement during the drop); plus ``threshold``.  With the plate velocity V and the drive velocity
    v: ``from_stick`` (the plate was at rest, |V| < tol·v for at least ``min_rest``, somewhere on the rise
    from the previous minimum to the maximum: the slip ends a stick).
    """
    t = np.asarray(t, float)
    F = np.asarray(F, float)
    idx, kind = turning_points(F, threshold)
    starts, ends, prev = [], [], []
    for a in range(idx.size - 1):
        if kind[a] == 1 and kind[a + 1] == -1:
            starts.append(idx[a])
            ends.append(idx[a + 1])
            prev.append(idx[a - 1] if a > 0 else 0)
    i0 = np.array(starts, np.int64)
    i1 = np.array(ends, np.int64)
    ev = {"i_start": i0, "i_end": i1, "t_start": t[i0], "duration": t[i1] - t[i0], "F_max": F[i0],
          "dF": F[i0] - F[i1], "threshold": float(threshold)}
    if X is not None:
        X = np.asarray(X, float)
        ev["dX"] = X[i1] - X[i0]
    if V is not None and v is not None:
        # at a maximum of F = k(vt − X) the plate moves at V = v; a slip ends a stick if the plate was at
        # rest somewhere on the rise that led to the maximum (from the previous minimum on)
        rest = np.r_[0, np.cumsum(rest_mask(t, V, v, tol, min_rest))]
        ip = np.array(prev, np.int64)
        ev["from_stick"] = rest[i0 + 1] - rest[ip] > 0
    return ev


def log_binned_pdf(S, n_bins: int = 12, s_min: float | None = None, s_max: float | None = None) -> dict:
    """P(S) with ``n_bins`` logarithmic bins on [s_min, s_max] (default: the sample's range): density =
    count/(n·width), n the number of samples in the range; ``err`` = √count/(n·width); ``centre`` the
    geometric bin centres.  Empty bins have density 0."""
    S = np.asarray(S, float)
    S = S[np.isfinite(S) & (S > 0)]
    if S.size == 0:
        z = np.zeros(0)
        return {"edges": z, "centre": z, "density": z, "err": z, "count": np.zeros(0, np.int64), "n": 0}
    lo = float(S.min()) if s_min is None else float(s_min)
    hi = float(S.max()) if s_max is None else float(s_max)
    if hi <= lo:
        hi = lo * 1.000001
    edges = np.geomspace(lo, hi * (1 + 1e-12), n_bins + 1)
    sel = S[(S >= lo) & (S <= edges[-1])]
    count, _ = np.histogram(sel, edges)
    width = np.diff(edges)
    n = max(sel.size, 1)
    return {"edges": edges, "centre": np.sqrt(edges[:-1] * edges[1:]), "density": count / (n * width),
            "err": np.sqrt(count) / (n * width), "count": count, "n": int(sel.size)}


def _trunc_norm(beta, a, b):
    """ln Z(β), Z = ∫_a^b s^(−β) ds, and its first two derivatives in β (stable near β = 1)."""
    la, lb = math.log(a), math.log(b)
    g = 1.0 - beta
    if abs(g) < 1e-8:
        Z = lb - la
        d1 = -(lb ** 2 - la ** 2) / 2.0
        d2 = (lb ** 3 - la ** 3) / 3.0
        lnZ = math.log(Z)
        return lnZ, d1 / Z, d2 / Z - (d1 / Z) ** 2
    # Z = (b^g − a^g)/g; derivatives of Z in β (dZ/dβ = −∫ ln s s^−β ds, d²Z/dβ² = ∫ ln² s s^−β ds)
    ea, eb = math.exp(g * la), math.exp(g * lb)
    Z = (eb - ea) / g
    I1 = (eb * lb - ea * la) / g - (eb - ea) / g ** 2               # ∫ ln s s^−β ds
    I2 = (eb * lb ** 2 - ea * la ** 2) / g - 2.0 * I1 / g           # ∫ ln² s s^−β ds
    return math.log(Z), -I1 / Z, I2 / Z - (I1 / Z) ** 2


def _ks_distance(x, beta, s_min, s_max):
    x = np.sort(x)
    n = x.size
    if s_max is None:
        cdf = 1.0 - (x / s_min) ** (1.0 - beta)
    else:
        g = 1.0 - beta
        if abs(g) < 1e-12:
            cdf = np.log(x / s_min) / math.log(s_max / s_min)
        else:
            cdf = (x ** g - s_min ** g) / (s_max ** g - s_min ** g)
    emp_hi = np.arange(1, n + 1) / n
    emp_lo = np.arange(0, n) / n
    return float(max(np.max(np.abs(emp_hi - cdf)), np.max(np.abs(cdf - emp_lo))))


def _fit_fixed(x, s_min, s_max):
    n = x.size
    L = float(np.sum(np.log(x / s_min)))
    if s_max is None:
        if L <= 0:
            raise ValueError("all samples equal s_min: no exponent")
        beta = 1.0 + n / L
        return beta, (beta - 1.0) / math.sqrt(n)
    from scipy.optimize import brentq
    slog = float(np.mean(np.log(x)))

    def dlogl(b):                          # (1/n) d lnL/dβ = −d lnZ/dβ − <ln S>
        return -_trunc_norm(b, s_min, s_max)[1] - slog
    lo, hi = -10.0, 20.0
    if dlogl(lo) * dlogl(hi) > 0:
        raise ValueError("truncated power-law fit: no maximum of the likelihood in beta in [-10, 20]")
    beta = brentq(dlogl, lo, hi, xtol=1e-12)
    curv = _trunc_norm(beta, s_min, s_max)[2]           # −(1/n) d² lnL/dβ² = d² lnZ/dβ² = Var(ln S)
    return beta, 1.0 / math.sqrt(n * curv)


def fit_power_law(S, s_min: float | str | None = None, s_max: float | None = None, min_tail: int = 10) -> dict:
    """Maximum-likelihood exponent β′ of P(S) ∝ S^(−β′) on [s_min, s_max] (s_max None: no upper cutoff).

    ``s_min``: a number, None (the smallest sample) or ``"auto"`` (the sample value minimising the KS
    distance between the data ≥ s_min and the fitted law, over candidates leaving ≥ ``min_tail`` samples;
    Clauset et al. 2009 §3.3).  Fewer than ``min_tail`` samples at or above s_min: ValueError.  Returns {beta, err, n, s_min, s_max, ks}; ``err`` is the asymptotic
    standard error (β̂ − 1)/√n without upper cutoff, the inverse curvature of the likelihood with one.
    """
    S = np.asarray(S, float)
    S = S[np.isfinite(S) & (S > 0)]
    if s_max is not None:
        S = S[S <= s_max]
    if S.size < 2:
        raise ValueError(f"power-law fit needs at least 2 positive samples, got {S.size}")
    if isinstance(s_min, str):
        if s_min != "auto":
            raise ValueError(f"s_min must be a number, None or 'auto', got {s_min!r}")
        xs = np.unique(np.sort(S))
        cands = xs[: max(1, xs.size - min_tail + 1)]
        best = None
        for c in cands:
            x = S[S >= c]
            if x.size < max(2, min_tail):
                continue
            try:
                b, e = _fit_fixed(x, float(c), s_max)
            except ValueError:
                continue
            D = _ks_distance(x, b, float(c), s_max)
            if best is None or D < best[0]:
                best = (D, float(c), b, e, x.size)
        if best is None:
            raise ValueError("no admissible s_min (too few samples)")
        D, c, b, e, n = best
        return {"beta": b, "err": e, "n": int(n), "s_min": c, "s_max": s_max, "ks": D}
    c = float(S.min()) if s_min is None else float(s_min)
    x = S[S >= c]
    if x.size < max(2, min_tail):
        raise ValueError(f"{x.size} samples at or above s_min = {c:.4g}, fewer than min_tail = {max(2, min_tail)}")
    b, e = _fit_fixed(x, c, s_max)
    return {"beta": b, "err": e, "n": int(x.size), "s_min": c, "s_max": s_max, "ks": _ks_distance(x, b, c, s_max)}



def bootstrap_power_law(S, s_min: float, s_max: float | None = None, min_tail: int = 10, n_boot: int = 2000,
                        level: float = 0.95, seed: int = 0, keep_samples: bool = False) -> dict:
    """:func:`fit_power_law` at a fixed ``s_min`` with a bootstrap confidence interval of β′.

    The n samples at or above s_min (and ≤ s_max) are resampled with replacement ``n_boot`` times
    (``numpy.random.default_rng(seed)``) and refitted at the same s_min; ``ci`` is the
    ``level`` percentile interval of the refits and ``boot_se`` their standard deviation.  Without s_max
    the refit is the closed form 1 + n/Σ ln(S_i/s_min) (vectorised); a resample whose samples all equal
    s_min has no exponent and is left out (``n_boot_ok`` counts the others).  Fewer than ``min_tail``
    samples: ValueError, as :func:`fit_power_law`.  Returns the fit's keys plus ``ci``, ``boot_se``,
    ``n_boot``, ``n_boot_ok``, ``level`` (and ``samples``, the refitted β′ themselves, with ``keep_samples``).

    Without s_max it also gives ``ci_exact``, the exact interval of a pure power-law tail:
    2(β′ − 1)Σ ln(S_i/s_min) is χ² with 2n degrees of freedom, whatever n.  The percentile bootstrap
    covers less than its level on short tails (measured for P(S) ∝ S^−1.5, 400 samples each: 0.85 at
    n = 10, 0.88 at 20, 0.90 at 40, 0.945 at 60), the exact interval assumes the law; use both.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot!r}")
    fit = fit_power_law(S, float(s_min), s_max, min_tail)
    S = np.asarray(S, float)
    S = S[np.isfinite(S) & (S > 0)]
    if s_max is not None:
        S = S[S <= s_max]
    x = S[S >= fit["s_min"]]
    n = x.size
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n))
    if s_max is None:
        L = np.log(x / fit["s_min"])[idx].sum(axis=1)
        ok = L > 0
        betas = 1.0 + n / L[ok]
    else:
        out = []
        for row in idx:
            try:
                out.append(_fit_fixed(x[row], fit["s_min"], s_max)[0])
            except ValueError:
                pass
        betas = np.asarray(out, float)
    q = 0.5 * (1.0 - level)
    ci = [float(np.quantile(betas, q)), float(np.quantile(betas, 1.0 - q))] if betas.size else [math.nan, math.nan]
    out = {**fit, "ci": ci, "boot_se": float(betas.std(ddof=1)) if betas.size > 1 else math.nan,
           "n_boot": int(n_boot), "n_boot_ok": int(betas.size), "level": float(level)}
    if s_max is None:
        from scipy.stats import chi2
        L = float(np.sum(np.log(x / fit["s_min"])))
        out["ci_exact"] = [float(1.0 + chi2.ppf(q, 2 * n) / (2 * L)), float(1.0 + chi2.ppf(1.0 - q, 2 * n) / (2 * L))]
    if keep_samples:
        out["samples"] = betas
    return out


def power_law_sample(n: int, beta: float, s_min: float, s_max: float | None = None, rng=None) -> np.ndarray:
    """n samples of P(S) ∝ S^(−β) on [s_min, s_max] (inverse CDF; s_max None needs β > 1)."""
    rng = np.random.default_rng(rng)
    u = rng.random(n)
    g = 1.0 - beta
    if s_max is None:
        if beta <= 1:
            raise ValueError("an untruncated power law needs beta > 1")
        return s_min * (1.0 - u) ** (1.0 / g)
    if abs(g) < 1e-12:
        return s_min * (s_max / s_min) ** u
    return (s_min ** g + u * (s_max ** g - s_min ** g)) ** (1.0 / g)


def friction_averages(t, F, events: dict, select=None) -> dict:
    """Time average of F (trapezoid over t, standard error from 10 block means) and the mean maximum
    friction force: the mean of the maxima of the events in ``select`` (a boolean mask, e.g. the slips
    that end a stick: the static friction force of each stick-slip cycle; all events when None or when
    it selects none), with its standard error; ``F_max_all_mean`` over every event."""
    t = np.asarray(t, float)
    F = np.asarray(F, float)
    T = t[-1] - t[0]
    mean = float(np.sum(0.5 * (F[1:] + F[:-1]) * np.diff(t)) / T) if T > 0 else float(F.mean())
    fa = np.asarray(events.get("F_max", []), float)
    fm = fa
    if select is not None and np.any(select):
        fm = fa[np.asarray(select, bool)]
    out = {"F_mean": mean, "F_std": float(F.std()), "n_events": int(fa.size), "n_maxima": int(fm.size),
           "F_max_mean": float(fm.mean()) if fm.size else float("nan"),
           "F_max_sem": float(fm.std(ddof=1) / math.sqrt(fm.size)) if fm.size > 1 else float("nan"),
           "F_max_all_mean": float(fa.mean()) if fa.size else float("nan")}
    nb = 10
    if F.size >= 2 * nb:
        blocks = np.array_split(F, nb)
        bm = np.array([b.mean() for b in blocks])
        out["F_mean_sem"] = float(bm.std(ddof=1) / math.sqrt(nb))
    else:
        out["F_mean_sem"] = float("nan")
    return out
