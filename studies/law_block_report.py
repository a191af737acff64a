"""The 2D law study's report, drawn from the committed results: fits, the slopes at H/20 against H/10, the
fit-range test, the block's shape, and the verdict table.

    python studies/law_block.py --results docs/results/data --out runs/law_block_report   # this report
    python studies/law_block_report.py --data docs/results/data --out runs/law_block_report  # the same

It reads the small CSV files of the study (one row per point, the columns of a sweep's ``results.csv``)
from ``--data``; each file is optional and its part of the report is left out when it is missing:

* ``law_block_h10.csv``: H/10, L/H = 4, 8, 16, 13 bulk slips a point (``models/sweep_law_block_h10.toml``);
* ``law_block_h20_fit.csv``: H/20 with the converged default past the plateau, L/H = 4 and 8
  (``models/sweep_law_block_h20_fit.toml``);
* ``law_block_shape_h10.csv``: H/10, the shapes (L, H) = (0.5, 1), (1, 1), (2, 1), (2, 0.5), (2, 2), (1, 0.5)
  at 7 loads (``models/sweep_law_block_shape_h10.toml``).

Definitions used throughout (``y`` is μ_M_steady, the mean of the after-slip cycles, unless said):

* **The fit range rule.** At each length a point is fitted when ℓ_c,1D < L/2, with ℓ_c,1D the 1D sheet's
  linear-theory ℓ_c at the block's L, H and P_ext (after-slip state; a function of the parameters alone,
  column ``ell_c_1d``). *Shifted by one load*: the range gains the next lower load (``+1``) or loses its lowest
  (``−1``) at every length.
* **Exponent fits** are :func:`frictionfem.fit.fit_rows`: weighted least squares of ln(y − μ_K) on ln F_N,
  weights from the cycle standard errors, 95 % CI by a pairs bootstrap (2000 resamples, seed 0), per length
  and over all lengths together. Beside it, the half-width from the cycle noise alone (a parametric
  bootstrap: every point's y drawn from N(y, s.e.²) and refitted): the pairs bootstrap also carries the
  points' scatter about one power law, i.e. how much the curve bends over the range.
* **The H/20 − H/10 slope difference** at one length is fitted over the loads both meshes have in the range,
  its CI by a parametric bootstrap: every point's y drawn from N(y, s.e.²) at both meshes independently
  (the curvature is common to both meshes at the same loads, so what is left is the cycle noise).
* **Past the plateau** (the shape collapse): (μ_M − μ_K)/(μ_S − μ_K) < 0.9, the same cut for every candidate.
  The shape collapse uses μ_M_first: short and tall blocks slide steadily after the first bulk slip, so
  they have no after-slip cycles.
* **Collapse candidates**: ln(μ_M − μ_K) fitted by a quadratic in ln X (F_N alone, P_ext alone), or by a
  quadratic in ln F_N plus b ln Z (F_N with L, with H, with L/H). The ranking is by the leave-one-out rms
  (each point predicted by the fit without it), which charges the extra parameter; the in-sample rms is
  given beside it.

Output in ``--out``: ``report.md`` (every table), ``report.json``, and the figures ``law_block_h10.png``
(μ_M − μ_K against F_N per length, the fits), ``law_block_h20_vs_h10.png`` and ``law_block_shape.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "studies"))

DATA = ROOT / "docs" / "results" / "data"
FILES = {"h10": "law_block_h10.csv", "h20": "law_block_h20_fit.csv", "shape": "law_block_shape_h10.csv"}
ELEMENT = {"h10": 0.1, "h20": 0.05, "shape": 0.1}      # the element size of each file's sweep
PLATEAU_CUT = 0.9          # past the plateau: (mu_M - mu_K)/(mu_S - mu_K) below this
N_BOOT = 2000
CI_TARGET = 0.02           # the CI half-width asked of the exponents


# ---------------------------------------------------------------------------------------------- data

def load(data: Path) -> dict[str, list[dict]]:
    """The finished rows of every study file present in ``data``, with ``H`` (1 when the file does not vary
    it) and ``ell_c_1d`` added."""
    from frictionfem.sweep import read_results
    from law_block import add_ell_c_1d
    out = {}
    for key, name in FILES.items():
        p = Path(data) / name
        if not p.is_file():
            continue
        every = read_results(p)
        pending = [r for r in every if r.get("status") != "ok"]
        if pending:
            out.setdefault("_pending", {})[key] = every
        rows = [r for r in every if r.get("status") == "ok"]
        for r in rows:
            r["H"] = float(r.get("geometry.H", 1.0) if math.isfinite(float(r.get("geometry.H", 1.0))) else 1.0)
            r["L"] = float(r["L"])
            r["e"] = ELEMENT[key]
            # a front length outside [0, L] is no length (frictionfem.fronts.two_line_front): rows written
            # before that rule carry the raw intersection
            for c in ("ell_c", "ell_c_two_line"):
                v = float(r.get(c, math.nan))
                if math.isfinite(v) and not 0.0 <= v <= r["L"]:
                    r[c] = math.nan
        add_ell_c_1d(rows)
        out[key] = rows
    return out


def _in_range(rows, shift: int = 0) -> list[dict]:
    """The rows the fit range rule takes at each length (H = 1 rows), shifted by ``shift`` loads."""
    out = []
    for L in sorted({r["L"] for r in rows}):
        rr = sorted([r for r in rows if r["L"] == L], key=lambda r: float(r["P_ext"]))
        inr = [i for i, r in enumerate(rr) if float(r["ell_c_1d"]) < L / 2]
        if not inr:
            continue
        lo = min(inr) - shift
        lo = min(max(lo, 0), len(rr))
        out += rr[lo:]
    return out


def _d(rows, y):
    return np.array([float(r[y]) - float(r["mu_K"]) for r in rows])


def _fit(rows, y="mu_M_steady", n_boot=N_BOOT) -> dict | None:
    """One weighted power fit y - mu_K = C F_N^a over ``rows`` (pairs bootstrap CI); None below 3 loads."""
    from frictionfem.fit import power_fit, FitError
    rows = [r for r in rows if math.isfinite(float(r[y])) and float(r[y]) > float(r["mu_K"])]
    if len({float(r["F_N"]) for r in rows}) < 3:
        return None
    x = np.array([float(r["F_N"]) for r in rows])
    yy = np.array([float(r[y]) for r in rows])
    se = np.array([float(r.get(f"{y}_stderr", math.nan)) for r in rows])
    sig = se if np.all(np.isfinite(se) & (se > 0)) else None
    try:
        f = power_fit(x, yy, float(rows[0]["mu_K"]), sig, n_boot=n_boot, seed=0)
    except FitError:
        return None
    f["F_N_range"] = [float(x.min()), float(x.max())]
    f["P_ext"] = sorted({float(r["P_ext"]) for r in rows})
    f["half_width"] = (f["a_ci"][1] - f["a_ci"][0]) / 2
    # the CI from the cycle noise alone: every y drawn from N(y, s.e.²), refitted the same way (the pairs
    # bootstrap above also carries the points' scatter about one power law, i.e. the bend of the curve)
    if sig is not None:
        rng = np.random.default_rng(1)
        mk = float(rows[0]["mu_K"])
        boots = []
        for _ in range(n_boot):
            yb = yy + se * rng.standard_normal(yy.size)
            if np.all(yb > mk):
                try:
                    boots.append(power_fit(x, yb, mk, sig, n_boot=0)["a"])
                except FitError:
                    pass
        if len(boots) >= 20:
            lo, hi = np.quantile(boots, [0.025, 0.975])
            f["a_ci_noise"] = [float(lo), float(hi)]
            f["half_width_noise"] = float(hi - lo) / 2
    return f


def fits_by_L(rows, y="mu_M_steady", shift: int = 0) -> dict:
    """Per length and over all lengths, on the rule's range shifted by ``shift`` loads."""
    sel = _in_range([r for r in rows if r["H"] == 1.0], shift)
    out = {f"{L:g}": _fit([r for r in sel if r["L"] == L], y) for L in sorted({r["L"] for r in sel})}
    out["all"] = _fit(sel, y)
    return out


# ---------------------------------------------------------------------------------------------- H/20

def slope_difference(fine, coarse, L: float, y="mu_M_steady", n_boot=N_BOOT, seed=0) -> dict | None:
    """The slope at H/20 minus the slope at H/10 at length L, over the loads both have in the range (fine's
    rows at L with P_ext >= the coarse range's lowest load), each a weighted fit as :func:`_fit` weighs
    (1/σ of ln(y − μ_K) from the cycle standard errors), with a parametric-bootstrap 95 % CI."""
    lo = min((float(r["P_ext"]) for r in _in_range([r for r in coarse if r["L"] == L])), default=math.inf)
    key = lambda r: round(float(r["P_ext"]), 9)  # noqa: E731
    cf = {key(r): r for r in coarse if r["L"] == L}
    ff = {key(r): r for r in fine if r["L"] == L and float(r["P_ext"]) >= lo - 1e-12}
    common = sorted(set(cf) & set(ff))
    if len(common) < 3:
        return None
    A = [ff[k] for k in common]
    B = [cf[k] for k in common]

    def vals(rows):
        return np.array([float(r[y]) for r in rows]), np.array([float(r[f"{y}_stderr"]) for r in rows])

    (ya, ea), (yb, eb) = vals(A), vals(B)
    ea, eb = np.where(np.isfinite(ea), ea, 0.0), np.where(np.isfinite(eb), eb, 0.0)
    wa = (ya - float(A[0]["mu_K"])) / ea if np.all(ea > 0) else None     # weights as in the fits: 1/σ of ln(y − μ_K)
    wb = (yb - float(B[0]["mu_K"])) / eb if np.all(eb > 0) else None

    def slope(rows, yv, w):
        lx = np.log([float(r["F_N"]) for r in rows])
        return float(np.polyfit(lx, np.log(yv - float(rows[0]["mu_K"])), 1, w=w)[0])

    a_f, a_c = slope(A, ya, wa), slope(B, yb, wb)
    rng = np.random.default_rng(seed)
    diffs, sf, sc = [], [], []
    mk = float(A[0]["mu_K"])
    for _ in range(n_boot):
        y1 = ya + ea * rng.standard_normal(ya.size)
        y2 = yb + eb * rng.standard_normal(yb.size)
        if np.any(y1 <= mk) or np.any(y2 <= mk):
            continue
        s1, s2 = slope(A, y1, wa), slope(B, y2, wb)
        sf.append(s1)
        sc.append(s2)
        diffs.append(s1 - s2)
    q = lambda v: [float(np.quantile(v, 0.025)), float(np.quantile(v, 0.975))]  # noqa: E731
    lvl = np.array([float(ff[k][y]) / float(cf[k][y]) - 1 for k in common])
    return {"L": L, "P_ext": common, "n": len(common), "a_h20": a_f, "a_h10": a_c, "diff": a_f - a_c,
            "diff_ci": q(diffs), "a_h20_noise_ci": q(sf), "a_h10_noise_ci": q(sc),
            "level_h10_vs_h20": [float(-v / (1 + v)) for v in lvl]}


# ---------------------------------------------------------------------------------------------- shape

CANDIDATES = (("F_N alone", ("F_N",), None), ("P_ext alone", ("P_ext",), None),
              ("F_N with L", ("F_N",), "L"), ("F_N with H", ("F_N",), "H"), ("F_N with L/H", ("F_N",), "L/H"))


def _design(rows, xname, zname):
    def col(name):
        if name == "L/H":
            return np.array([r["L"] / r["H"] for r in rows])
        return np.array([float(r[name]) for r in rows])
    lx = np.log(col(xname))
    cols = [np.ones_like(lx), lx, lx ** 2]
    if zname is not None:
        cols.append(np.log(col(zname)))
    return np.column_stack(cols)


def loo_fit(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least squares of y on the columns of X: (coefficients, in-sample rms, leave-one-out rms, each point
    predicted by the fit without it)."""
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    loo = []
    for i in range(len(y)):
        m = np.arange(len(y)) != i
        c, *_ = np.linalg.lstsq(X[m], y[m], rcond=None)
        loo.append(y[i] - X[i] @ c)
    return coef, float(np.sqrt(np.mean((y - X @ coef) ** 2))), float(np.sqrt(np.mean(np.square(loo))))


def collapse_shapes(rows, y="mu_M_first") -> list[dict]:
    """The collapse of ln(y - mu_K) past the plateau onto each candidate, ranked by the leave-one-out rms."""
    rr = [r for r in rows if math.isfinite(float(r[y]))
          and (float(r[y]) - float(r["mu_K"])) / (float(r["mu_S"]) - float(r["mu_K"])) < PLATEAU_CUT]
    if len(rr) < 6:
        return []
    ly = np.log(_d(rr, y))
    out = []
    for name, (xname,), zname in CANDIDATES:
        X = _design(rr, xname, zname)
        coef, rms, rms_loo = loo_fit(X, ly)
        e = {"candidate": name, "n": len(rr), "params": X.shape[1], "rms": rms, "rms_loo": rms_loo}
        if zname is not None:
            e["z_exponent"] = float(coef[-1])
        out.append(e)
    out.sort(key=lambda e: (round(e["rms_loo"], 12), e["params"]))    # a tie at round-off: fewer parameters first
    return out


def shape_table(rows) -> list[dict]:
    """Per shape: the loads, mu_M_first and mu_M_steady (with s.e. and the number of bulk slips)."""
    out = []
    for (L, H) in sorted({(r["L"], r["H"]) for r in rows}):
        for r in sorted([q for q in rows if q["L"] == L and q["H"] == H], key=lambda q: float(q["P_ext"])):
            out.append({"L": L, "H": H, "P_ext": float(r["P_ext"]), "F_N": float(r["F_N"]),
                        "mu_M_first": float(r["mu_M_first"]), "mu_M_steady": float(r["mu_M_steady"]),
                        "se": float(r["mu_M_steady_stderr"]), "n_slip": int(float(r["n_slip_events"])),
                        "stop": r.get("stop_reason", ""), "ell_c": float(r.get("ell_c", math.nan)),
                        "ell_c_1d": float(r["ell_c_1d"])})
    return out


TALK_PAIR = ((0.5, 1.0), (1.0, 0.5))   # the tall and the flat block of Matsukawa's talk, (L, H)


def pair_at_equal_F_N(rows, a=TALK_PAIR[0], b=TALK_PAIR[1], ys=("mu_M_first", "mu_M_steady")) -> list[dict]:
    """Shape ``a`` against shape ``b`` at the same F_N: at each load of ``a`` inside b's F_N range, b's μ_M
    interpolated linearly in ln F_N between its neighbouring loads; the relative difference a/b − 1 per
    column of ``ys`` (NaN where either has no value)."""
    A = sorted([r for r in rows if (r["L"], r["H"]) == a], key=lambda r: float(r["F_N"]))
    B = sorted([r for r in rows if (r["L"], r["H"]) == b], key=lambda r: float(r["F_N"]))
    if len(B) < 2:
        return []
    fb = np.log([float(r["F_N"]) for r in B])
    out = []
    for r in A:
        f = math.log(float(r["F_N"]))
        if not fb[0] <= f <= fb[-1]:
            continue
        e = {"F_N": float(r["F_N"]), "P_ext_a": float(r["P_ext"])}
        for y in ys:
            yb = np.array([float(q[y]) for q in B])
            m = np.isfinite(yb)
            val = float(np.interp(f, fb[m], yb[m])) if m.sum() >= 2 and fb[m][0] <= f <= fb[m][-1] else math.nan
            e[f"{y}_a"], e[f"{y}_b"] = float(r[y]), val
            e[f"{y}_diff"] = float(r[y]) / val - 1 if math.isfinite(val) and math.isfinite(float(r[y])) else math.nan
        out.append(e)
    return out


# ---------------------------------------------------------------------------------------------- verdicts

def ell_c_law(rows, y="mu_M_first", col="ell_c") -> dict | None:
    """mu_M = mu_K + (mu_S - mu_K) ell_c/L with ell_c measured (``col``, the first cycle's) against y: the
    mean and rms of ln(predicted/measured) over the points with a measured front shorter than L."""
    rr = [r for r in rows if math.isfinite(float(r.get(col, math.nan))) and 0 < float(r[col]) < r["L"]
          and math.isfinite(float(r[y]))]
    if len(rr) < 3:
        return None
    pred = np.array([float(r["mu_K"]) + (float(r["mu_S"]) - float(r["mu_K"])) * float(r[col]) / r["L"] for r in rr])
    meas = np.array([float(r[y]) for r in rr])
    lr = np.log(pred / meas)
    dp, dm = pred - np.array([float(r["mu_K"]) for r in rr]), meas - np.array([float(r["mu_K"]) for r in rr])
    m = dm > 0
    ld = np.log(dp[m] / dm[m])
    return {"n": len(rr), "column": col, "y": y, "mean_ln_ratio": float(lr.mean()), "rms_ln_ratio": float(np.sqrt(np.mean(lr ** 2))),
            "excess_mean_ln_ratio": float(ld.mean()), "excess_rms_ln_ratio": float(np.sqrt(np.mean(ld ** 2)))}


def amontons(rows) -> dict:
    """The two Amontons limits, by the measured quasi-static front of the first cycle (column ``ell_c``):
    the points whose front spans the block before the bulk slip (ell_c >= L - 2 elements: ℓ_c > L, so
    μ_M_first should sit at μ_S, load-independent), and the points with short fronts (ell_c < L/4: ℓ_c ≪ L,
    where μ_M − μ_K should level off if Amontons' law returns)."""
    def ell(r):
        return float(r.get("ell_c", math.nan))
    long_ = [r for r in rows if ell(r) >= r["L"] - 2 * r.get("e", 0.1) and math.isfinite(float(r["mu_M_first"]))]
    short = [r for r in rows if 0 < ell(r) < r["L"] / 4 and math.isfinite(float(r["mu_M_steady"]))]
    fr = [ell(r) / r["L"] for r in rows if math.isfinite(ell(r)) and ell(r) > 0]
    out = {"min_front_fraction": min(fr) if fr else math.nan}
    if long_:
        v = np.array([float(r["mu_M_first"]) for r in long_])
        f = _fit(long_, "mu_M_first")
        out["long"] = {"n": len(long_), "min": float(v.min()), "max": float(v.max()),
                       "F_N": [min(float(r["F_N"]) for r in long_), max(float(r["F_N"]) for r in long_)],
                       "a": f["a"] if f else math.nan}
    if short:
        v = np.array([(float(r["mu_M_steady"]) - float(r["mu_K"])) / (float(r["mu_S"]) - float(r["mu_K"]))
                      for r in short])
        f = _fit(short, "mu_M_steady")
        out["short"] = {"n": len(short), "min_rel_excess": float(v.min()), "max_rel_excess": float(v.max()),
                        "F_N": [min(float(r["F_N"]) for r in short), max(float(r["F_N"]) for r in short)],
                        "a": f["a"] if f else math.nan}
    return out


# ---------------------------------------------------------------------------------------------- figures

def _save(fig, path):
    from frictionfem.io.plots import save_png
    save_png(fig, path, dpi=130)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


def plot_fits(rows, fits, path, y="mu_M_steady", title=""):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.2, 5.2))
    sel = {id(r) for r in _in_range(rows)}
    for i, L in enumerate(sorted({r["L"] for r in rows})):
        rr = sorted([r for r in rows if r["L"] == L and float(r[y]) > float(r["mu_K"])], key=lambda r: float(r["F_N"]))
        F, d = np.array([float(r["F_N"]) for r in rr]), _d(rr, y)
        e = np.array([float(r[f"{y}_stderr"]) for r in rr])
        inr = np.array([id(r) in sel for r in rr], bool)
        ax.errorbar(F[inr], d[inr], yerr=e[inr], fmt="o", color=f"C{i}", ms=5, capsize=2)
        ax.errorbar(F[~inr], d[~inr], yerr=e[~inr], fmt="o", mfc="none", color=f"C{i}", ms=5, capsize=2)
        f = fits.get(f"{L:g}")
        lab = f"L/H = {L:g}"
        if f:
            xx = np.geomspace(*f["F_N_range"], 20)
            ax.plot(xx, f["C"] * xx ** f["a"], "-", color=f"C{i}")
            lab += f": a = {f['a']:.3f} [{f['a_ci'][0]:.3f}, {f['a_ci'][1]:.3f}]"
        ax.plot([], [], "o-", color=f"C{i}", label=lab)
    g = fits.get("all")
    if g:
        xx = np.geomspace(*g["F_N_range"], 20)
        ax.plot(xx, g["C"] * xx ** g["a"], "k--", lw=1,
                label=f"all L: a = {g['a']:.3f} [{g['a_ci'][0]:.3f}, {g['a_ci'][1]:.3f}]")
        ax.plot(xx, g["C"] * xx[0] ** g["a"] * (xx / xx[0]) ** (-1 / 3), "k:", lw=1, label="slope −1/3 (guide)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$F_N = P_{ext} L$  (units of $E H$)")
    ax.set_ylabel(r"$\mu_M - \mu_K$  (after-slip cycles, mean $\pm$ s.e.)")
    ax.set_title(title + " (filled: in the fit range, open: outside)", fontsize=10)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return _save(fig, path)


def plot_h20(h20, h10, diffs, path, y="mu_M_steady"):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.2, 5.2))
    for i, L in enumerate(sorted({r["L"] for r in h20})):
        for rows, mk, lab in ((h20, "o", "H/20"), (h10, "s", "H/10")):
            rr = sorted([r for r in rows if r["L"] == L and float(r[y]) > float(r["mu_K"])],
                        key=lambda r: float(r["F_N"]))
            if not rr:
                continue
            ax.errorbar([float(r["F_N"]) for r in rr], _d(rr, y), yerr=[float(r[f"{y}_stderr"]) for r in rr],
                        fmt=mk + ("-" if lab == "H/20" else "--"), color=f"C{i}", ms=5, capsize=2,
                        mfc=None if lab == "H/20" else "none", lw=0.8, label=f"L/H = {L:g}, {lab}")
        dd = next((d for d in diffs if d["L"] == L), None)
        if dd:
            ax.plot([], [], " ", label=f"  slope H/20 − H/10 = {dd['diff']:+.3f} "
                                       f"[{dd['diff_ci'][0]:+.3f}, {dd['diff_ci'][1]:+.3f}]")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$F_N = P_{ext} L$")
    ax.set_ylabel(r"$\mu_M - \mu_K$  (after-slip cycles, mean $\pm$ s.e.)")
    ax.set_title("The block past the plateau at H/20 (converged default) and H/10", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def plot_shape(rows, ranking, path):
    """μ_M − μ_K (after-slip cycles, ± s.e.; crosses: μ_M_first of the blocks that slide on steadily after
    their first bulk slip) of every shape and length, against F_N and against P_ext."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter
    fig, axs = plt.subplots(1, 2, figsize=(11.5, 4.8), sharey=True)
    shapes = sorted({(r["L"], r["H"]) for r in rows})
    for ax, xname in zip(axs, ("F_N", "P_ext")):
        for i, (L, H) in enumerate(shapes):
            rr = sorted([r for r in rows if (r["L"], r["H"]) == (L, H)], key=lambda r: float(r["P_ext"]))
            col = f"C{i % 10}"
            st = [r for r in rr if math.isfinite(float(r["mu_M_steady"]))]
            x = [float(r[xname]) for r in st]
            rel = lambda r, y: (float(r[y]) - float(r["mu_K"])) / (float(r["mu_S"]) - float(r["mu_K"]))  # noqa: E731
            e = [float(r["mu_M_steady_stderr"]) / (float(r["mu_S"]) - float(r["mu_K"])) for r in st]
            ax.errorbar(x, [rel(r, "mu_M_steady") for r in st], yerr=e, fmt="o-", color=col, ms=4, lw=0.8, capsize=2,
                        mfc="none" if L / H < 2 else None, label=f"L = {L:g}, H = {H:g} (L/H = {L / H:g})")
            sl = [r for r in rr if not math.isfinite(float(r["mu_M_steady"]))]
            if sl:
                ax.plot([float(r[xname]) for r in sl], [rel(r, "mu_M_first") for r in sl], "x", color=col, ms=6)
        ax.axhline(PLATEAU_CUT, color="0.6", lw=0.6, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel({"F_N": r"$F_N = P_{ext} L$", "P_ext": r"$P_{ext}$"}[xname])
    axs[0].set_ylabel(r"$(\mu_M - \mu_K)/(\mu_S - \mu_K)$, after-slip cycles")
    axs[0].legend(fontsize=7, loc="lower left")
    if ranking:
        axs[1].set_title("collapse (leave-one-out rms of ln): " + ", ".join(
            f"{c['candidate']} {c['rms_loo']:.3f}" for c in ranking[:3]), fontsize=8)
    axs[0].set_title("every shape against F_N (x: first slip of a block that then slides steadily)", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------- report

def _ci(f):
    if not f:
        return "–"
    noise = f"; noise ±{f['half_width_noise']:.3f}" if "half_width_noise" in f else ""
    return f"{f['a']:.3f} [{f['a_ci'][0]:.3f}, {f['a_ci'][1]:.3f}] (±{f['half_width']:.3f}{noise}; n = {f['n']})"


def report(data: Path, out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    d = load(data)
    pending = d.pop("_pending", {})
    rep: dict = {"files": {k: FILES[k] for k in d}}
    md = ["# The 2D law study: the report from the committed results", ""]
    if pending:
        from law_block import cost_projection
        md += ["## Unfinished points", ""]
        for key, every in pending.items():
            todo = [r for r in every if r.get("status") != "ok"]
            cost = cost_projection(every)
            line = (f"* `{FILES[key]}`: {len(todo)} of {len(every)} points unfinished ("
                    + ", ".join(f"L/H = {float(r['geometry.L']):g}, P_ext = {float(r['loading.P_ext']):g}" for r in todo) + ")")
            if cost is not None:
                line += (f"; projected {cost['pending_core_hours']:.1f} core-hours from wall ~ L^{cost['p_L']:.2f} "
                         f"P_ext^{cost['q_P']:.2f} over {cost['n_fit']} finished points ({cost['pending_core_hours_p2']:.1f} "
                         "with the L exponent fixed at 2)")
            md.append(line)
            rep.setdefault("pending", {})[key] = cost
        md.append("")
    h10, h20, shape = d.get("h10", []), d.get("h20", []), d.get("shape", [])
    md += ["## Cost of the finished points (the sum of their wall times, one core each)", "",
           "| file | points | core-hours | longest point |", "|---|---|---|---|"]
    for key, rows in d.items():
        w = [float(r.get("wall_time_s", math.nan)) for r in rows]
        w = [x for x in w if math.isfinite(x)]
        if w:
            md.append(f"| `{FILES[key]}` | {len(rows)} | {sum(w) / 3600:.2f} | {max(w) / 60:.1f} min |")
            rep.setdefault("cost", {})[key] = {"points": len(rows), "core_hours": sum(w) / 3600, "longest_s": max(w)}
    md.append("")
    # the H/10 fits and the range test
    if h10:
        base = h10 + [r for r in shape if r["H"] == 1.0 and r["L"] not in {q["L"] for q in h10}]
        rep["h10"] = {s: fits_by_L(base, "mu_M_steady", s) for s in (0, 1, -1)}
        rep["h10_first"] = fits_by_L(base, "mu_M_first", 0)
        md += ["## Exponents at H/10 (μ_M_steady − μ_K = C·F_N^a, 95 % pairs-bootstrap CI, ± its half-width; "
               "noise: the half-width from the cycle noise alone)", "",
               "| L/H | rule's range | range + 1 load | range − 1 load | a of μ_M_first |", "|---|---|---|---|---|"]
        for k in rep["h10"][0]:
            md.append(f"| {k} | {_ci(rep['h10'][0][k])} | {_ci(rep['h10'][1].get(k))} | {_ci(rep['h10'][-1].get(k))} | "
                      f"{_ci(rep['h10_first'].get(k))} |")
        md.append("")
        plot_fits(base, rep["h10"][0], out / "law_block_h10.png", title="H/10")
    # H/20 against H/10
    if h20:
        rep["h20"] = fits_by_L(h20, "mu_M_steady", 0)
        diffs = [x for x in (slope_difference(h20, h10, L) for L in sorted({r["L"] for r in h20})) if x] if h10 else []
        rep["h20_vs_h10"] = diffs
        md += ["## Slopes at H/20 (converged default) against H/10, at the same loads", "",
               "| L/H | loads P_ext | a at H/20 | a at H/10 | H/20 − H/10 [95 % CI, cycle noise] | H/10 level vs H/20 |",
               "|---|---|---|---|---|---|"]
        for x in diffs:
            md.append(f"| {x['L']:g} | {', '.join(f'{p:g}' for p in x['P_ext'])} | {x['a_h20']:.3f} | {x['a_h10']:.3f} | "
                      f"{x['diff']:+.3f} [{x['diff_ci'][0]:+.3f}, {x['diff_ci'][1]:+.3f}] | "
                      + ", ".join(f"{100 * v:+.1f} %" for v in x["level_h10_vs_h20"]) + " |")
        md += ["", "H/20 fits on the rule's range: " + "; ".join(f"L/H = {k}: {_ci(v)}" for k, v in rep["h20"].items()), ""]
        plot_h20(h20, h10, diffs, out / "law_block_h20_vs_h10.png")
    # the shape
    if shape:
        allrows = shape + [r for r in h10 if (r["L"], r["H"]) not in {(q["L"], q["H"]) for q in shape}]
        rep["shape_table"] = shape_table(shape)
        rep["collapse_first"] = collapse_shapes(allrows, "mu_M_first")
        rep["collapse_steady"] = collapse_shapes([r for r in allrows if math.isfinite(float(r["mu_M_steady"]))],
                                                 "mu_M_steady")
        md += ["## The shape: μ_M_first of every shape", "",
               "| L | H | P_ext | F_N | μ_M_first | μ_M_steady ± s.e. | bulk slips (stop) | ℓ_c,1D |",
               "|---|---|---|---|---|---|---|---|"]
        for t in rep["shape_table"]:
            st = f"{t['mu_M_steady']:.4f} ± {t['se']:.4f}" if math.isfinite(t["mu_M_steady"]) else "– (steady sliding)"
            md.append(f"| {t['L']:g} | {t['H']:g} | {t['P_ext']:g} | {t['F_N']:.4g} | {t['mu_M_first']:.4f} | {st} | "
                      f"{t['n_slip']} ({t['stop']}) | {t['ell_c_1d']:.3g} |")
        for key, lab in (("collapse_first", "μ_M_first, all shapes and lengths"),
                         ("collapse_steady", "μ_M_steady, the points with after-slip cycles")):
            md += ["", f"**Collapse of ln(μ_M − μ_K) past the plateau, {lab}** (ranked by leave-one-out rms):", "",
                   "| candidate | leave-one-out rms | rms | parameters | exponent of the second variable | n |",
                   "|---|---|---|---|---|---|"]
            for c in rep[key]:
                md.append(f"| {c['candidate']} | {c['rms_loo']:.4f} | {c['rms']:.4f} | {c['params']} | "
                          f"{c.get('z_exponent', float('nan')):+.3f} | {c['n']} |".replace("+nan", "–"))
        rep["talk_pair"] = pair_at_equal_F_N(shape)
        if rep["talk_pair"]:
            (la, ha), (lb, hb) = TALK_PAIR
            md += ["", f"**The talk's pair at equal F_N**: the tall block (L = {la:g}, H = {ha:g}) against the flat one "
                   f"(L = {lb:g}, H = {hb:g}), the flat one's μ_M interpolated in ln F_N:", "",
                   "| F_N | μ_M_first tall / flat | difference | μ_M_steady tall / flat | difference |", "|---|---|---|---|---|"]
            for e in rep["talk_pair"]:
                def cell(y):
                    return (f"{e[y + '_a']:.4f} / {e[y + '_b']:.4f} | {100 * e[y + '_diff']:+.1f} %"
                            if math.isfinite(e[y + "_diff"]) else "– | –")
                md.append(f"| {e['F_N']:.4g} | {cell('mu_M_first')} | {cell('mu_M_steady')} |")
        plot_shape(allrows, rep["collapse_steady"], out / "law_block_shape.png")
    # the verdicts
    allr = h10 + shape
    if allr:
        rep["amontons"] = amontons([r for r in allr])
        rep["ell_c_law"] = {c: ell_c_law(allr, "mu_M_first", c) for c in ("ell_c", "ell_c_two_line")}
    if h20:
        rep["amontons_h20"] = amontons(h20)
        rep["ell_c_law_h20"] = {c: ell_c_law(h20, "mu_M_first", c) for c in ("ell_c", "ell_c_two_line")}
        rep["collapse_h20"] = collapse_shapes(h20, "mu_M_steady") if len({r["L"] for r in h20}) > 1 else []
    rep["verdicts"] = verdicts(rep)
    md += ["## Verdicts", "", "| claim | H/10 | H/20 |", "|---|---|---|"]
    for v in rep["verdicts"]:
        md.append(f"| {v['claim']} | {v['h10']} | {v['h20']} |")
    md.append("")
    from frictionfem.io.rundir import write_json_atomic, write_text_atomic
    write_json_atomic(out / "report.json", rep)
    write_text_atomic(out / "report.md", "\n".join(md) + "\n")
    print("\n".join(md))
    print(json.dumps({k: rep[k] for k in ("amontons", "ell_c_law") if k in rep}, indent=1, default=float))
    return rep


def _v_exponent(f) -> str:
    if not f:
        return "not measured"
    a, (lo, hi) = f["a"], f["a_ci"]
    if lo <= -1 / 3 <= hi:
        word = "**holds**: −1/3 is inside the CI"
    elif abs(a + 1 / 3) <= 0.05:
        word = "**close, but −1/3 is outside the CI**"
    else:
        word = "**does not hold**"
    return f"{word}; a = {a:.3f} [{lo:.3f}, {hi:.3f}] over F_N = {f['F_N_range'][0]:.3g}–{f['F_N_range'][1]:.3g} (n = {f['n']})"


def _v_collapse(ranking) -> str:
    if not ranking:
        return "not measured"
    best = ranking[0]
    alone = next(c for c in ranking if c["candidate"] == "F_N alone")
    others = ", ".join(f"{c['candidate']} {c['rms_loo']:.3f}" for c in ranking if c is not alone)
    if best is alone or alone["rms_loo"] <= 1.1 * best["rms_loo"]:
        word = "**holds**: F_N alone collapses the points as well as any pair"
    elif "z_exponent" in best and abs(best["z_exponent"]) < 0.1:
        word = (f"**nearly**: F_N carries it, with a weak second variable ({best['candidate']}, "
                f"{best['z_exponent']:+.3f}: a factor 2 in it moves μ_M − μ_K by {100 * (2 ** abs(best['z_exponent']) - 1):.1f} %)")
    else:
        word = f"**no**: {best['candidate']} collapses better"
    z = f" (exponent of the second variable {best['z_exponent']:+.2f})" if "z_exponent" in best and "nearly" not in word else ""
    return f"{word}{z}; leave-one-out rms of ln: F_N alone {alone['rms_loo']:.3f}, {others} (n = {alone['n']})"


def _v_amontons(am) -> str:
    parts = []
    lo = am.get("long")
    if lo:
        span = (lo["max"] - lo["min"]) / lo["max"]
        word = "**holds**" if span <= 0.03 else ("**approximately**" if span <= 0.1 else "**no**")
        parts.append(f"front spans the block (ℓ_c ≥ L − 2 elements): {word}, μ_M_first {lo['min']:.3f}–{lo['max']:.3f} (spread {100 * span:.1f} %, "
                     f"n = {lo['n']}, F_N {lo['F_N'][0]:.3g}–{lo['F_N'][1]:.3g}) against μ_S = {MU_S_REF}")
    sh = am.get("short")
    if not sh and math.isfinite(am.get("min_front_fraction", math.nan)):
        parts.append(f"ℓ_c ≪ L: **not reached**: the last quasi-static front before the bulk slip spans at least "
                     f"{am['min_front_fraction']:.2f} L at every point")
    if sh:
        still = math.isfinite(sh["a"]) and sh["a"] < -0.05
        word = "**not reached**: μ_M − μ_K still falls" if still else "**holds**: μ_M − μ_K has levelled off"
        parts.append(f"ℓ_c < L/4: {word} (slope {sh['a']:.2f}); (μ_M − μ_K)/(μ_S − μ_K) = "
                     f"{sh['min_rel_excess']:.2f}–{sh['max_rel_excess']:.2f} at F_N {sh['F_N'][0]:.3g}–{sh['F_N'][1]:.3g} "
                     f"(n = {sh['n']})")
    return "; ".join(parts) if any(k in am for k in ("long", "short")) else "not measured"


def _v_ell_c(law) -> str:
    got = [v for v in (law or {}).values() if v]
    if not got:
        return "not measured"
    out = []
    for v in got:
        ok = abs(v["excess_mean_ln_ratio"]) <= 0.1 and v["excess_rms_ln_ratio"] <= 0.2
        out.append(f"{v['column']}: {'**holds**' if ok else '**no**'}, predicted/measured μ_M − μ_K = "
                   f"{math.exp(v['excess_mean_ln_ratio']):.2f}× on average (rms of ln {v['excess_rms_ln_ratio']:.2f}, "
                   f"n = {v['n']})")
    return "; ".join(out)


MU_S_REF = 0.38


def verdicts(rep) -> list[dict]:
    """One row per claim of the study, with the verdict and its numbers at H/10 and at H/20."""
    h10 = rep.get("h10", {}).get(0, {})
    h20 = rep.get("h20", {})
    h20_exp = h20.get("all") if len([k for k, v in h20.items() if v and k != "all"]) > 1 else \
        next((v for k, v in h20.items() if v and k != "all"), None)
    return [
        {"claim": "μ_M = μ_K + C·F_N^(−1/3)", "h10": _v_exponent(h10.get("all")), "h20": _v_exponent(h20_exp)},
        {"claim": "F_N alone carries μ_M (every shape and length; after-slip cycles, and first cycles)",
         "h10": "after-slip cycles: " + _v_collapse(rep.get("collapse_steady")) + ". First cycles: "
                + _v_collapse(rep.get("collapse_first")),
         "h20": _v_collapse(rep.get("collapse_h20"))},
        {"claim": "Amontons' law is recovered for ℓ_c > L and for ℓ_c ≪ L",
         "h10": _v_amontons(rep.get("amontons", {})), "h20": _v_amontons(rep.get("amontons_h20", {}))},
        {"claim": "μ_M = μ_K + (μ_S − μ_K)·ℓ_c/L, ℓ_c measured from the fronts (first cycle)",
         "h10": _v_ell_c(rep.get("ell_c_law")), "h20": _v_ell_c(rep.get("ell_c_law_h20"))},
    ]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DATA, help=f"folder of the study's CSV files (default {DATA.relative_to(ROOT)})")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    if not a.data.is_dir():
        ap.error(f"--data {a.data}: not a folder")
    if not any((a.data / f).is_file() for f in FILES.values()):
        ap.error(f"--data {a.data}: none of {', '.join(FILES.values())} is there")
    return report(a.data, a.out)


if __name__ == "__main__":
    main()
