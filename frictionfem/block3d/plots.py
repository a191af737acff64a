"""The figures of a 3D block run folder (``plots/``), drawn with the package's Agg machinery
(:func:`frictionfem.io.plots.new_figure`, :func:`frictionfem.io.plots.save_png`: no pyplot, each PNG
written atomically).

* ``ratio_vs_U.png``: F_T/F_N against U with μ_M marked (:func:`frictionfem.block.run.write_history`,
  shared with the 2D block);
* ``area_vs_ratio.png``: the slipped area A/(LW) against F_T/F_N during the loading phases (broken
  at the bulk slips), the catalogued precursors at their arrest and A_c_quasi_static/(LW) per bulk slip;
* ``base_maps.png``: per bulk slip (a row each, at most :data:`MAX_MAP_ROWS`) the base state
  just before and at its start, and the slip and the slip rate at its start, the nucleation point marked;
* ``energy.png``: the energy budget against t (:func:`frictionfem.io.plots.plot_series`).

The definitions are those of :mod:`frictionfem.block3d.observables`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import BoundaryNorm, ListedColormap

from ..io.plots import new_figure, plot_series, save_png
from .observables import LIFTED, SLIPPING, STUCK

__all__ = ["plot_run", "plot_area_vs_ratio", "plot_base_maps", "MAX_MAP_ROWS"]

#: bulk slips drawn in base_maps.png (the first ones); base_maps.npz holds them all
MAX_MAP_ROWS = 6

_STATE_CMAP = ListedColormap(["0.85", "C0", "C3"])
_STATE_NORM = BoundaryNorm([-0.5, 0.5, 1.5, 2.5], 3)
_STATE_LABELS = {STUCK: "stuck", SLIPPING: "slipping", LIFTED: "lifted"}


def plot_run(plot_dir: Path, res, title: str) -> list[Path]:
    """Draw the run's figures other than ``ratio_vs_U.png`` into ``plot_dir``.

    Parameters
    ----------
    plot_dir : pathlib.Path
        the run's ``plots/`` folder (it exists).
    res : frictionfem.result.Result
        the result of :func:`frictionfem.block3d.run.simulate` (with its ``base_maps``).
    title : str
        the figures' title.

    Returns
    -------
    list of pathlib.Path
        the PNG files written.
    """
    g = res.config.geometry
    LW = g.L * g.W
    h, sm = res.history, res.summary
    out = [plot_area_vs_ratio(plot_dir / "area_vs_ratio.png", h, sm, LW, title)]
    if len(res.base_maps["cycle"]):
        out.append(plot_base_maps(plot_dir / "base_maps.png", res.base_maps, g.L, g.W, title))
    if len(h["t"]):
        residual = h["work_in"] - h["elastic"] - h["kinetic"] - h["viscous"] - h["friction"] - h["numerical"]
        out.append(plot_series(plot_dir / "energy.png", h["t"], {
            "work in": h["work_in"], "elastic": h["elastic"], "kinetic": h["kinetic"], "viscous": h["viscous"],
            "friction": h["friction"], "numerical": h["numerical"], "residual": residual},
            xlabel=r"$t$ ($H\sqrt{\rho/E}$)", ylabel="energy ($EH^3$)", title=title))
    return out


def plot_area_vs_ratio(path, history: dict, summary: dict, LW: float, title: str = "") -> Path:
    """A/(LW) against F_T/F_N while pushing (NaN in bulk slips, so each loading phase is its own line),
    the precursors (``summary["precursors"]``: ratio at the arrest, largest A) and
    ``A_c_quasi_static``/(LW) per bulk slip as dotted lines."""
    push = history["U"] > 0
    ratio = history["ratio"][push]
    a = np.where(history["in_event"][push] > 0, np.nan, history["A"][push] / LW)
    fig, ax = new_figure()
    ax.plot(ratio, a, color="C0", lw=1.2, label="$A/(LW)$")
    pre = summary.get("precursors", [])
    if pre:
        ax.plot([p["ratio_end"] for p in pre], [p["A"] / LW for p in pre], ls="none", marker="s", ms=5,
                color="C1", label="precursors (at arrest)", zorder=3)
    qs = [v / LW for v in summary.get("A_c_quasi_static", []) if v is not None and np.isfinite(v)]
    for i, v in enumerate(qs):
        ax.axhline(v, ls=":", lw=1.2, color="C2", label=r"$A_{c,\mathrm{qs}}/(LW)$" if i == 0 else None)
    ax.set_ylim(0.0, 1.05)
    ax.set_xlabel("$F_T/F_N$")
    ax.set_ylabel("slipped area $A/(LW)$")
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return save_png(fig, path)


def _grid(x, y, values):
    """The per-node ``values`` on the node grid (rows y, columns x; NaN where no friction node is)."""
    xu, xi = np.unique(np.round(x, 12), return_inverse=True)
    yu, yi = np.unique(np.round(y, 12), return_inverse=True)
    Z = np.full((yu.size, xu.size), np.nan)
    Z[yi, xi] = values
    return xu, yu, Z


def plot_base_maps(path, maps: dict, L: float, W: float, title: str = "") -> Path:
    """Per bulk slip (rows): the base state (stuck / slipping / lifted) at the last step before it
    and at its first step, and the slip and the slip rate at its first step, on the (x, y) base with
    the nucleation point marked (×).

    Parameters
    ----------
    path : path
        the PNG.
    maps : dict
        :meth:`frictionfem.block3d.observables.Observer3D.base_maps`.
    L, W : float
        the base's sides.
    title : str
        the figure's title.
    """
    n = min(len(maps["cycle"]), MAX_MAP_ROWS)
    x, y = maps["x"], maps["y"]
    aspect = W / L
    fig, _ = new_figure(figsize=(13.0, 0.6 + n * max(2.0, 2.8 * aspect)))
    fig.clear()
    axes = fig.subplots(n, 4, squeeze=False)
    panels = (("state_before", "state before"), ("state_start", "state at start"),
              ("slip_start", "slip at start ($H$)"), ("slip_rate_start", r"slip rate at start ($\sqrt{E/\rho}$)"))
    for i in range(n):
        for j, (key, label) in enumerate(panels):
            ax = axes[i, j]
            xu, yu, Z = _grid(x, y, maps[key][i])
            if key.startswith("state"):
                Z = np.where(Z < 0, np.nan, Z)
                im = ax.pcolormesh(xu, yu, Z, shading="nearest", cmap=_STATE_CMAP, norm=_STATE_NORM)
                cb = fig.colorbar(im, ax=ax, ticks=list(_STATE_LABELS))
                cb.ax.set_yticklabels(list(_STATE_LABELS.values()), fontsize=7)
            else:
                im = ax.pcolormesh(xu, yu, Z, shading="nearest", cmap="viridis")
                cb = fig.colorbar(im, ax=ax)
                cb.ax.tick_params(labelsize=7)
            nx_, ny_ = maps["nucleation_x"][i], maps["nucleation_y"][i]
            if np.isfinite(nx_) and np.isfinite(ny_):
                ax.plot([nx_], [ny_], marker="x", ms=8, mew=2, color="k")
            ax.set_aspect("equal")
            ax.set_xlim(0.0, L)
            ax.set_ylim(0.0, W)
            ax.tick_params(labelsize=7)
            if i == 0:
                ax.set_title(label, fontsize=9)
            if j == 0:
                ax.set_ylabel(f"bulk slip {i}\n$y/H$", fontsize=8)
            if i == n - 1:
                ax.set_xlabel("$x/H$", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return save_png(fig, path)
