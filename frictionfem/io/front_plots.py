"""Figures of the rupture fronts: the x–t slip-rate map with the front tips drawn,
the front speed v_f/c_s against x per bulk slip with the c_R and c_p lines, and τ/p along the
base just before each bulk slip.

Same conventions as :mod:`frictionfem.io.plots` (matplotlib's object-oriented API on an Agg
canvas, never ``pyplot``; PNGs at 150 dpi written atomically).  The inputs are the front
records of :meth:`frictionfem.block.observables.Observer.fronts` (``res.fronts`` of a run).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from .plots import save_png

__all__ = ["plot_xt_fronts", "plot_front_speed", "plot_tau_p", "plot_run_fronts", "plot_front_check"]

DPI = 150
_TLABEL = r"$t$ ($H\sqrt{\rho/E}$)"
_COLORS = ("C3", "C1", "C6", "C2", "C4", "C5", "C7", "C8", "C9", "C0")


def _figure(figsize=(7.5, 5.0), nrows=1, ncols=1):
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _save(fig: Figure, path) -> Path:
    return save_png(fig, path, dpi=DPI)


def _finish_bulk(fig, ax, path, title: str, bulk, legend_loc: str, legend_size: float) -> Path:
    """Title, the "no bulk slip" note when there is none, legend, then the PNG."""
    if title:
        ax.set_title(title)
    if not bulk:
        ax.text(0.5, 0.5, "no bulk slip", transform=ax.transAxes, ha="center")
    ax.legend(loc=legend_loc, fontsize=legend_size)
    return _save(fig, path)


def _bulk(records):
    return [r for r in records if r["summary"]["kind"] == "bulk"]


def _xt_panel(ax, fig, x, t, rate, t0, t1, decades=6.0):
    sel = (t >= t0) & (t <= t1)
    if sel.sum() < 2:
        ax.text(0.5, 0.5, "fewer than two recorded rows here", transform=ax.transAxes, ha="center")
        return
    f = np.abs(np.asarray(rate, float)[sel])
    vmax = float(np.nanmax(f)) if np.isfinite(f).any() and np.nanmax(f) > 0 else 1.0
    fl = vmax * 10.0 ** (-decades)
    m = ax.pcolormesh(x, t[sel], np.maximum(f, fl), shading="nearest", norm=LogNorm(vmin=fl, vmax=vmax),
                      cmap="viridis", rasterized=True)
    cb = fig.colorbar(m, ax=ax)
    cb.set_label(r"|slip rate| ($\sqrt{E/\rho}$)")


def _draw_tips(ax, x, records, t0, t1, label_first=True):
    done = set()
    for i, r in enumerate(records):
        t = r["t_switch"]
        ok = np.isfinite(t) & (t >= t0) & (t <= t1)
        if not ok.any():
            continue
        kind = r["summary"]["kind"]
        c = "w" if kind == "bulk" else "C1"
        o = np.argsort(t[ok])
        lab = None
        if label_first and kind not in done:
            lab = "front tip, bulk slip" if kind == "bulk" else "front tip, arrested precursor"
            done.add(kind)
        ax.plot(x[ok], t[ok], ls="none", marker="o", ms=2.5, mfc=c, mec="k", mew=0.3, label=lab)
        s = r["summary"]
        ax.plot([s["nucleation_x"]], [s["nucleation_t"]], marker="*", ms=9, mfc="r", mec="k", mew=0.5,
                ls="none", label="nucleation" if "nuc" not in done else None)
        done.add("nuc")
        del o


def plot_xt_fronts(path, x, t, slip_rate, records, t0=None, t1=None, title: str = "") -> Path:
    """x–t map of |slip rate| over [t0, t1] with every recorded front tip (switch times)
    inside the window drawn over it (white: bulk slips, orange: arrested precursors, red star:
    nucleation)."""
    x = np.asarray(x, float)
    t = np.asarray(t, float)
    t0 = float(np.min(t)) if t0 is None else t0
    t1 = float(np.max(t)) if t1 is None else t1
    fig, axs = _figure()
    ax = axs[0, 0]
    _xt_panel(ax, fig, x, t, slip_rate, t0, t1)
    _draw_tips(ax, x, records, t0, t1)
    ax.set_xlim(x.min(), x.max())
    ax.set_ylim(t0, t1)
    ax.set_xlabel("$x/H$")
    ax.set_ylabel(_TLABEL)
    if title:
        ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    return _save(fig, path)


def _speed_axes(ax, ws, vmax_plot):
    ax.axhline(ws["c_R"] / ws["c_s"], color="k", ls="--", lw=1.0, label=r"$c_R$")
    ax.axhline(1.0, color="0.4", ls=":", lw=1.0, label=r"$c_s$")
    ax.axhline(ws["c_p"] / ws["c_s"], color="k", ls="-.", lw=1.0, label=r"$c_p$")
    ax.set_yscale("log")
    ax.set_ylabel(r"front speed $v_f/c_s$")
    ax.set_xlabel("$x/H$")
    ax.grid(True, alpha=0.3, which="both")


def _plot_speed(ax, x, r, ws, cap, color, label):
    v = np.abs(r["velocity"]) / ws["c_s"]
    fin = np.isfinite(v)
    ax.plot(x[fin], v[fin], marker="o", ms=3, lw=1.0, color=color, label=label)
    inf = np.isinf(v)
    if inf.any():
        ax.plot(x[inf], np.full(inf.sum(), cap), ls="none", marker="^", ms=5, color=color,
                label="simultaneous within a step (drawn at the top)" if label else None)


def plot_front_speed(path, x, records, wave_speeds: dict, title: str = "") -> Path:
    """v_f/c_s against x for each bulk slip (log scale), with the c_R, c_s and c_p lines;
    nodes whose window switched within one step (infinite apparent speed) are drawn as
    triangles at the top."""
    x = np.asarray(x, float)
    ws = wave_speeds
    bulk = _bulk(records)
    fig, axs = _figure((7.5, 4.5))
    ax = axs[0, 0]
    allv = np.concatenate([np.abs(r["velocity"]) for r in bulk]) / ws["c_s"] if bulk else np.array([])
    fin = allv[np.isfinite(allv) & (allv > 0)]
    top = max(float(fin.max()) if fin.size else 1.0, ws["c_p"] / ws["c_s"]) * 3.0
    for i, r in enumerate(bulk):
        s = r["summary"]
        _plot_speed(ax, x, r, ws, top, _COLORS[i % len(_COLORS)],
                    f"bulk slip {s['index']} ({s['direction']}, {s['class']})")
    _speed_axes(ax, ws, top)
    lo = min(float(fin.min()) if fin.size else 0.1, 0.1)
    ax.set_ylim(lo / 2.0, top * 2.0)
    ax.set_xlim(x.min(), x.max())
    return _finish_bulk(fig, ax, path, title, bulk, "best", 7)


def plot_tau_p(path, x, records, mu_S: float, mu_K: float, title: str = "") -> Path:
    """|τ|/p along the base for each bulk slip, at the step before the front's first switch
    (solid; circles: the nodes the front then crossed) and at the last step before the whole
    base slipped (dashed), with μ_S and μ_K.  A region already at μ_S before the front starts
    fails without needing a signal (a phase front); one well below it must be loaded by one."""
    x = np.asarray(x, float)
    bulk = _bulk(records)
    fig, axs = _figure((7.5, 4.5))
    ax = axs[0, 0]
    for i, r in enumerate(bulk):
        c = _COLORS[i % len(_COLORS)]
        pr = r["profiles"]
        s = r["summary"]
        front = np.isfinite(r["t_switch"])
        for key, ls, what in (("nuc", "-", "before the front's first switch"),
                              ("before", "--", "step before the whole base slipped")):
            if f"tau_{key}" not in pr:
                continue
            with np.errstate(divide="ignore", invalid="ignore"):
                q = np.where(pr[f"p_{key}"] > 0, np.abs(pr[f"tau_{key}"]) / pr[f"p_{key}"], np.nan)
            ax.plot(x, q, ls=ls, color=c, lw=1.1, label=f"bulk {s['index']}, t = {pr[f't_{key}']:.2f} ({what})")
            if key == "nuc" and front.any():
                ax.plot(x[front], q[front], ls="none", marker="o", ms=3.5, mfc="none", mec=c,
                        label="front nodes" if i == 0 else None)
    ax.axhline(mu_S, color="k", ls=":", lw=1.0, label=r"$\mu_S$")
    ax.axhline(mu_K, color="0.5", ls=":", lw=1.0, label=r"$\mu_K$")
    ax.set_xlabel("$x/H$")
    ax.set_ylabel(r"$|\tau|/p$ along the base")
    ax.set_ylim(0.0, 1.25 * mu_S)
    ax.set_xlim(x.min(), x.max())
    ax.grid(True, alpha=0.3)
    return _finish_bulk(fig, ax, path, title, bulk, "lower left", 6.5)


def _event_window(r, pad_min=1.0):
    t = r["t_switch"]
    ok = np.isfinite(t)
    t0, t1 = float(np.min(t[ok])), float(np.max(t[ok]))
    pad = max(0.5 * (t1 - t0), pad_min)
    return t0 - pad, t1 + pad


def plot_run_fronts(plot_dir, res, max_zoom: int = 3) -> list[Path]:
    """The front figures of a run into ``plot_dir``: ``slip_rate_xt_fronts.png`` (the push),
    ``slip_rate_xt_bulk{i}.png`` (zoom on the first ``max_zoom`` bulk slips),
    ``front_speed.png`` and ``tau_p_before_bulk.png``."""
    plot_dir = Path(plot_dir)
    plot_dir.mkdir(parents=True, exist_ok=True)
    cfg = res.config
    fr = res.fronts
    recs = fr["records"]
    ws = fr["summary"]["wave_speeds"]
    fi = res.interface
    x, t = np.asarray(fi["x"], float), np.asarray(fi["t"], float)
    title = f"L={cfg.geometry.L:g}, H={cfg.geometry.H:g}, P_ext={cfg.loading.P_ext:g}, {cfg.solver.integrator}"
    out = []
    tp = 2.0 * cfg.loading.preload_time
    if (t > tp).sum() >= 2:
        out.append(plot_xt_fronts(plot_dir / "slip_rate_xt_fronts.png", x, t, fi["slip_rate"], recs, t0=tp,
                                  title=title))
        for r in _bulk(recs)[:max_zoom]:
            if not np.isfinite(r["t_switch"]).any():
                continue
            t0, t1 = _event_window(r)
            out.append(plot_xt_fronts(plot_dir / f"slip_rate_xt_bulk{r['summary']['index']}.png", x, t,
                                      fi["slip_rate"], recs, t0=t0, t1=t1,
                                      title=title + f", bulk slip {r['summary']['index']}"))
    out.append(plot_front_speed(plot_dir / "front_speed.png", x, recs, ws, title=title))
    out.append(plot_tau_p(plot_dir / "tau_p_before_bulk.png", x, recs, cfg.friction.mu_S, cfg.friction.mu_K,
                          title=title))
    return out


def plot_front_check(path, cases: dict) -> Path:
    """The study figure of ``studies/front_check.py``: for the first bulk slip of each case
    (a) the switch times from the nucleation against x, (b) v_f/c_s against x with the wave
    speeds, (c) |τ|/(μ_S p) along the base just before the nucleation (from the recorded x–t
    rows when the case carries ``q_nuc_xt``, else from the observer), (d) the explicit run's x–t map around
    the event with its front tips."""
    fig, axs = _figure((12.0, 8.5), 2, 2)
    (a, b), (c, d) = axs
    ws = None
    styles = {"explicit": ("k", "o"), "implicit": ("C3", "s"), "resolve_fronts": ("C0", "^")}
    for name, rec in cases.items():
        bulk = _bulk(rec["fronts"]["records"])
        if not bulk:
            continue
        r = bulk[0]
        s = r["summary"]
        ws = rec["fronts"]["summary"]["wave_speeds"]
        x = np.asarray(rec["x"], float)
        col, mk = styles.get(name, ("C2", "d"))
        t = r["t_switch"] - np.nanmax(r["t_switch"])
        ok = np.isfinite(t)
        a.plot(x[ok], t[ok], marker=mk, ms=3.5, lw=0.8, color=col, mfc="none",
               label=f"{name}: nucleation x = {s['nucleation_x']:.2f}, t = {s['nucleation_t']:.1f}, "
                     f"last switch t = {np.nanmax(r['t_switch']):.1f}")
        top = ws["c_p"] / ws["c_s"] * 30.0
        _plot_speed(b, x, r, ws, top, col, f"{name}: mean {s['mean_speed'] / ws['c_s']:.2g} c_s, {s['class']}")
        qn = rec.get("q_nuc_xt") if rec.get("q_nuc_xt") is not None else r.get("q_at_nucleation")
        if qn is not None:
            c.plot(x, qn, lw=0.8, ls=":", color=col, label=f"{name}: before the nucleation")
        qf = rec.get("q_fast_xt")
        if qf is not None:
            fast = ok & (np.abs(r["velocity"]) > ws["c_p"])
            c.plot(x, qf, lw=1.2, color=col, label=f"{name}: t = {rec['t_fast_xt']:.2f}, before the region "
                                                   r"crossed faster than $c_p$ (markers)")
            c.plot(x[fast], qf[fast], ls="none", marker=mk, ms=4, mfc="none", mec=col)
        if name == "explicit":
            t0, t1 = _event_window(r, pad_min=0.5)
            _xt_panel(d, fig, x, np.asarray(rec["t"], float), rec["slip_rate"], t0, t1)
            _draw_tips(d, x, [r], t0, t1)
            d.set_ylim(t0, t1)
            d.set_xlim(x.min(), x.max())
            d.set_title("explicit: |slip rate| and front tips", fontsize=9)
            d.set_xlabel("$x/H$")
            d.set_ylabel(_TLABEL)
    a.set_xlabel("$x/H$")
    a.set_ylabel(r"switch time $-$ last switch time")
    a.set_ylim(-3.0, 0.2)
    a.set_title("(a) front tips of the first bulk slip, aligned on its last switch (the slow start is off-scale)",
                fontsize=9)
    a.grid(True, alpha=0.3)
    a.legend(fontsize=7)
    if ws is not None:
        _speed_axes(b, ws, None)
        b.set_title("(b) front speed, smoothed", fontsize=9)
        b.legend(fontsize=7)
    c.axhline(1.0, color="k", ls=":", lw=1.0)
    c.set_xlabel("$x/H$")
    c.set_ylabel(r"$|\tau|/(\mu_S p)$")
    c.set_title("(c) how close to threshold the base was before the front got there", fontsize=9)
    c.set_ylim(min(0.8, c.get_ylim()[0]), 1.03)
    c.grid(True, alpha=0.3)
    c.legend(fontsize=7)
    return _save(fig, path)
