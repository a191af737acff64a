"""Standard PNG figures of a run.

Every function draws one figure with matplotlib's Agg (non-interactive)
canvas, writes it atomically as a PNG at 150 dpi (rendered to a temporary
file in the destination folder, then moved over the target with
:func:`os.replace`) and releases the figure.  The functions use the
object-oriented :class:`matplotlib.figure.Figure` API, never ``pyplot``, so
they neither change the user's global backend nor leak open figures.

Every ``plot_*`` function takes the output PNG ``path`` first and returns
it as a :class:`pathlib.Path`; ``title`` (optional) is the figure title and
the keyword-only ``xlabel``/``ylabel`` style arguments are the axis labels.
Default axis labels assume SI units (m, s).  :func:`new_figure` and
:func:`save_png` are the same machinery for a model's own figures.  This
module knows nothing about the physics: it plots the arrays it is given.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from .rundir import atomic_path

__all__ = ["plot_ratio_vs_U", "plot_front", "plot_xt", "plot_series", "new_figure", "save_png", "DPI"]

DPI = 150
_MAX_ANNOTATIONS = 30


def new_figure(figsize: tuple[float, float] = (7.0, 4.5), rows: int = 1) -> tuple[Figure, Any]:
    """A figure on the Agg canvas (no pyplot) and its axes: one ``Axes``, or a list of
    ``rows`` stacked ones when ``rows > 1``."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    if rows == 1:
        return fig, fig.add_subplot()
    return fig, [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]


def save_png(fig: Figure, path: str | os.PathLike, dpi: int = DPI) -> Path:
    """Write ``fig`` atomically as PNG to ``path`` and release it."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
    finally:
        fig.clear()
    return Path(path)


def _finish(fig: Figure, ax: Any, path, xlabel: str, ylabel: str, title: str, legend: bool = True) -> Path:
    """Axis labels, title, grid and legend of a line plot, then :func:`save_png`."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(loc="best", fontsize=8)
    return save_png(fig, path)


def _as_1d(name: str, values: Any) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {a.shape}")
    return a


def _same_length(**arrays: np.ndarray) -> None:
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"arrays must have the same length, got {lengths}")


def _paired(**arrays: Any) -> list[np.ndarray]:
    """The arrays as 1-D floats, checked to be of the same length (named in the errors)."""
    out = {k: _as_1d(k, v) for k, v in arrays.items()}
    _same_length(**out)
    return list(out.values())


def plot_ratio_vs_U(
    path: str | os.PathLike,
    U: Any,
    ratio: Any,
    peaks_U: Any = (),
    peaks_ratio: Any = (),
    mu_S: float | None = None,
    mu_K: float | None = None,
    title: str = "",
    *,
    xlabel: str = "rod displacement $U$ (m)",
    ylabel: str = "force ratio $F_T/F_N$ (–)",
) -> Path:
    """Plot the force ratio against the driving (rod) displacement.

    Parameters
    ----------
    U, ratio : array-like, shape (n,)
        Rod displacement and ``F_T/F_N``, drawn as a line.
    peaks_U, peaks_ratio : array-like, shape (p,), optional
        Peaks of the ratio (``mu_M`` of each stick-slip cycle), drawn as
        markers and annotated with their value (the first 30 only, to keep
        the figure readable).
    mu_S, mu_K : float, optional
        Static / kinetic friction coefficients, drawn as dashed horizontal
        lines.
    """
    U, ratio = _paired(U=U, ratio=ratio)
    pU, pr = _paired(peaks_U=peaks_U, peaks_ratio=peaks_ratio)

    fig, ax = new_figure()
    ax.plot(U, ratio, color="C0", lw=1.2, label="$F_T/F_N$")
    if len(pU):
        ax.plot(pU, pr, ls="none", marker="o", ms=6, mfc="none", mew=1.5,
                color="C3", label=r"peaks $\mu_M$", zorder=3)
        for i, (u, r) in enumerate(zip(pU, pr)):
            if i >= _MAX_ANNOTATIONS:
                break
            if np.isfinite(u) and np.isfinite(r):
                ax.annotate(f"{r:.3f}", (u, r), xytext=(0, 7), textcoords="offset points",
                            ha="center", va="bottom", fontsize=7, color="C3")
    if mu_S is not None:
        ax.axhline(mu_S, ls="--", lw=1.0, color="k", label=rf"$\mu_S$ = {mu_S:.3g}")
    if mu_K is not None:
        ax.axhline(mu_K, ls="--", lw=1.0, color="0.5", label=rf"$\mu_K$ = {mu_K:.3g}")
    ax.margins(y=0.1)  # room for the peak annotations
    return _finish(fig, ax, path, xlabel, ylabel, title)


def plot_front(path: str | os.PathLike, ratio: Any, ell_over_L: Any, precursors_ratio: Any = (),
               precursors_ell: Any = (), ell_c: Any = (), title: str = "", *,
               xlabel: str = "force ratio $F_T/F_N$ (–)", ylabel: str = r"slipped length $\ell/L$ (–)") -> Path:
    """Plot the extent of the slipping region against the force ratio.

    Parameters
    ----------
    ratio, ell_over_L : array-like, shape (n,)
        ``F_T/F_N`` (horizontal) and the normalised front position
        ``ell/L`` (vertical), drawn as a line.
    precursors_ratio, precursors_ell : array-like, shape (p,), optional
        Arrested precursors (ratio and ``ell/L`` at arrest), drawn as markers.
    ell_c : float or array-like, optional
        Critical length(s) ``ell_c/L``, drawn as dotted horizontal lines.
    """
    ratio, ell = _paired(ratio=ratio, ell_over_L=ell_over_L)
    pr, pe = _paired(precursors_ratio=precursors_ratio, precursors_ell=precursors_ell)
    ellc = np.atleast_1d(np.asarray(ell_c, dtype=float)).ravel()

    fig, ax = new_figure()
    ax.plot(ratio, ell, color="C0", lw=1.2, label=r"$\ell/L$")
    if len(pr):
        ax.plot(pr, pe, ls="none", marker="s", ms=6, color="C1",
                label="arrested precursors", zorder=3)
    for i, v in enumerate(ellc):
        ax.axhline(v, ls=":", lw=1.2, color="C2",
                   label=r"$\ell_c/L$" if i == 0 else None)
    top = np.nanmax(np.concatenate([ell, pe, ellc, [1.0]]))
    ax.set_ylim(0.0, 1.05 * top if np.isfinite(top) else 1.05)
    return _finish(fig, ax, path, xlabel, ylabel, title)


def plot_xt(
    path: str | os.PathLike,
    x: Any,
    t: Any,
    field: Any,
    label: str = "|slip rate|",
    log: bool = True,
    title: str = "",
    *,
    unit: str | None = "m/s",
    floor: float | None = None,
    decades: float = 6.0,
    xlabel: str = "$x$ (m)",
    tlabel: str = "$t$ (s)",
    cmap: str = "viridis",
) -> Path:
    """Plot a space-time map of an interface field.

    The rows are sorted by time and the columns by position before drawing
    (``pcolormesh`` with nearest shading), so neither needs to be ordered.

    Parameters
    ----------
    x : array-like, shape (nx,)
        Positions along the interface (horizontal axis).  Need not be
        sorted or uniform.
    t : array-like, shape (nt,)
        Times of the rows (vertical axis, increasing upwards).  Need not be
        sorted or uniformly spaced; each row is drawn as a band reaching
        half-way to its neighbours.
    field : array-like, shape (nt, nx)
        ``field[i, j]`` is the value at time ``t[i]`` and position ``x[j]``.
        NaN values are left blank.
    label : str, default "|slip rate|"
        Colour-bar label (``unit`` is appended in parentheses).
    log : bool, default True
        Logarithmic colour scale.  Values ``<= floor`` (including zeros and
        negative values: pass magnitudes) are clipped to ``floor``.
    unit : str or None, default "m/s"
        Unit of the field, for the colour-bar label (keyword only).
    floor : float, optional
        Lower end of the log scale; default ``max(field) * 10**-decades``.
    decades : float, default 6
        Decades shown below the maximum when ``floor`` is not given.
    tlabel : str, optional
        Label of the time axis (keyword only).
    cmap : str, default "viridis"
        Colour map (keyword only).
    """
    x = _as_1d("x", x)
    t = _as_1d("t", t)
    f = np.asarray(field, dtype=float)
    if f.shape != (len(t), len(x)):
        raise ValueError(
            f"field must have shape (len(t), len(x)) = ({len(t)}, {len(x)}), got {f.shape}"
        )
    if len(x) == 0 or len(t) == 0:
        raise ValueError("plot_xt needs at least one position and one time")
    ix = np.argsort(x, kind="stable")
    it = np.argsort(t, kind="stable")
    x, t, f = x[ix], t[it], f[np.ix_(it, ix)]

    finite = f[np.isfinite(f)]
    if log:
        positive = finite[finite > 0]
        vmax = float(positive.max()) if positive.size else 1.0
        fl = float(floor) if floor is not None else vmax * 10.0 ** (-decades)
        if not fl > 0:
            raise ValueError(f"log scale needs a positive floor, got {fl}")
        vmax = max(vmax, fl * 10.0)
        shown = np.where(np.isfinite(f), np.maximum(f, fl), np.nan)
        norm = LogNorm(vmin=fl, vmax=vmax)
    else:
        shown = f
        lo = float(finite.min()) if finite.size else 0.0
        hi = float(finite.max()) if finite.size else 1.0
        norm = Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1.0)

    fig, ax = new_figure((7.5, 5.0))
    mesh = ax.pcolormesh(x, t, np.ma.masked_invalid(shown), shading="nearest",
                         norm=norm, cmap=cmap, rasterized=True)
    cb = fig.colorbar(mesh, ax=ax)
    cb.set_label(f"{label} ({unit})" if unit else label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(tlabel)
    if title:
        ax.set_title(title)
    return save_png(fig, path)


def plot_series(
    path: str | os.PathLike,
    t: Any,
    series: Mapping[str, Any],
    xlabel: str,
    ylabel: str,
    title: str = "",
    *,
    styles: Mapping[str, Mapping[str, Any]] | None = None,
) -> Path:
    """Plot several named series against a common abscissa (e.g. an energy budget).

    Parameters
    ----------
    t : array-like, shape (n,)
        Common abscissa.
    series : mapping of str to array-like, shape (n,)
        Label -> values; one line each, with a legend.
    xlabel, ylabel : str
        Axis labels (required here; include the units, e.g. ``"t (s)"``,
        ``"energy (J/m)"``).
    styles : mapping of str to dict, optional
        Extra ``Axes.plot`` keywords per label (keyword only), e.g.
        ``{"total": {"color": "k", "ls": "--"}}``.
    """
    t = _as_1d("t", t)
    fig, ax = new_figure()
    styles = styles or {}
    for name, values in series.items():
        v = _as_1d(str(name), values)
        if len(v) != len(t):
            fig.clear()
            raise ValueError(f"series '{name}' has {len(v)} values, t has {len(t)}")
        ax.plot(t, v, lw=1.2, label=str(name), **dict(styles.get(name, {})))
    return _finish(fig, ax, path, xlabel, ylabel, title, legend=bool(series))
