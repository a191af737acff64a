"""Run the binary impacts of two grains: config -> both sweeps and summary, and the run folder.

For the configured normal and tangential laws :func:`run_impact` runs head-on impacts over
impact.v_min–v_max (e_n(v), t_n(v)) and oblique impacts at impact.v_rel (ψ_f(ψ_i), e_t,
e(sin γ)).  The run folder holds ``config.toml`` (resolved), ``normal_impacts.csv``,
``oblique_impacts.csv``, ``plots/en_vs_v.png``, ``plots/psi_f_vs_psi_i.png``,
``plots/e_vs_sin_gamma.png`` and, last, ``summary.json``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np


def _kw(cfg) -> dict:
    i = cfg.integration
    return {"scheme": i.scheme, "steps_per_tn": i.steps_per_tn, "dt": i.dt}


def normal_theory(normal, m_eff: float, v: np.ndarray) -> dict:
    """Closed-form e_n(v) and t_n(v) where the paper (or its consistency) gives them; NaN elsewhere."""
    from .. import theory as th
    e = np.full(v.size, np.nan)
    t = np.full(v.size, np.nan)
    if normal.name == "linear" and not normal.no_attraction:
        e[:] = th.linear_restitution(normal.k, normal.gamma, m_eff)
        t[:] = th.linear_contact_time(normal.k, normal.gamma, m_eff)
    elif normal.name == "hertz":
        e[:] = 1.0
        t = th.hertz_contact_time(normal.k, m_eff, v)
    elif normal.name == "walton_braun":
        e = np.array([th.walton_braun_restitution(normal.k, normal.k2, normal.S, m_eff, x) for x in v])
        t = 0.5 * math.pi * math.sqrt(m_eff / normal.k) * (1 + e)
    return {"e_n": e, "t_n": t}


def compute(cfg) -> dict:
    """Both sweeps of a validated config: {"normal": {...}, "oblique": {...}, "timing": {...}}."""
    from .config import grains_from_config, laws_from_config
    from .model import normal_sweep, oblique_sweep
    normal, tangential = laws_from_config(cfg)
    g = grains_from_config(cfg)
    im = cfg.impact
    v = np.geomspace(im.v_min, im.v_max, im.n_v)
    from .model import binary_impact
    binary_impact(normal, tangential, g, im.v_rel, 0.5, **_kw(cfg))    # load the compiled kernel before timing
    t0 = time.perf_counter()
    ns = normal_sweep(normal, v, g, **_kw(cfg))
    t1 = time.perf_counter()
    psi = np.linspace(0.0, im.psi_max, im.n_angles)
    sg = np.unique(np.r_[psi / np.sqrt(1 + psi ** 2), np.linspace(0.0, 0.99, im.n_angles)])
    ob = oblique_sweep(normal, tangential, sg, im.v_rel, g, **_kw(cfg))
    t2 = time.perf_counter()
    ns["theory"] = normal_theory(normal, g.m_eff, v)
    return {"normal": ns, "oblique": ob, "laws": (normal, tangential), "grains": g,
            "timing": {"normal_s": t1 - t0, "oblique_s": t2 - t1, "n_impacts": int(v.size + sg.size),
                       "per_impact_ms": 1e3 * (t2 - t0) / (v.size + sg.size)}}


def _loglog_slope(x, y):
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0]) if ok.sum() >= 2 else float("nan")


def coulomb_threshold_fit(psi_i, psi_f, min_psi_f: float = 0.05):
    """Fit ψ_f = a ψ_i + b on the sliding branch (ψ_f > min_psi_f); returns (a, ψ* = −b/a)."""
    sel = np.isfinite(psi_f) & (psi_f > min_psi_f)
    if sel.sum() < 2:
        return float("nan"), float("nan")
    a, b = np.polyfit(psi_i[sel], psi_f[sel], 1)
    return float(a), float(-b / a)


def summarise(res: dict) -> dict:
    """Summary of the impacts computed by :func:`compute`: the laws, grains and the measured coefficients.

    Parameters
    ----------
    res : dict
        what :func:`compute` returned (the laws, the grains, the normal and oblique sweeps).

    Returns
    -------
    dict
        the laws and grains, e_n and t_n over the velocity range against the closed forms, the
        oblique-impact fit (Coulomb threshold) and the log–log slopes; written as ``summary.json``.
    """
    from .. import theory as th
    normal, tangential = res["laws"]
    g = res["grains"]
    ns, ob = res["normal"], res["oblique"]
    ok = np.isfinite(ns["e_n"])
    s = {"normal_law": {"name": normal.name, "k": normal.k, "gamma": normal.gamma, "k2": normal.k2, "S": normal.S,
                        "no_attraction": normal.no_attraction},
         "tangential_law": {"name": tangential.name, "mu": tangential.mu, "gamma_s": tangential.gamma_s,
                            "k_s": tangential.k_s, "zeta0": tangential.zeta0, "cap_spring": tangential.cap_spring},
         "grains": {"radius": g.radius, "mass": g.mass, "inertia": g.inertia, "m_eff": g.m_eff},
         "n_normal": int(ns["v"].size), "n_normal_separated": int(ok.sum()),
         "e_n_range": [float(np.nanmin(ns["e_n"])), float(np.nanmax(ns["e_n"]))],
         "t_n_range": [float(np.nanmin(ns["t_n"])), float(np.nanmax(ns["t_n"]))],
         "slope_tn_vs_v": _loglog_slope(ns["v"], ns["t_n"]),
         "slope_1_minus_en_vs_v": _loglog_slope(ns["v"], 1.0 - ns["e_n"]) if np.nanmax(ns["e_n"]) < 1 - 1e-9
         else float("nan")}
    th_e, th_t = ns["theory"]["e_n"], ns["theory"]["t_n"]
    if np.isfinite(th_e).any():
        s["e_n_max_rel_error_vs_closed_form"] = float(np.nanmax(np.abs(ns["e_n"] / th_e - 1)))
        s["t_n_max_rel_error_vs_closed_form"] = float(np.nanmax(np.abs(ns["t_n"] / th_t - 1)))
    sel = np.isfinite(ob["psi_f"])
    s["n_oblique"] = int(ob["sin_gamma"].size)
    s["e_range"] = [float(np.nanmin(ob["e"])), float(np.nanmax(ob["e"]))]
    neg = sel & (ob["e_t"] < -1e-3) & (ob["psi_i"] > 0)        # reversal of v_s (not rounding noise)
    s["psi_i_max_with_e_t_negative"] = float(ob["psi_i"][neg].max()) if neg.any() else None
    if tangential.name == "coulomb":
        a, ps = coulomb_threshold_fit(ob["psi_i"][sel], ob["psi_f"][sel])
        s["coulomb_sliding_slope"] = a
        s["coulomb_threshold_fit"] = ps
        ratio = None          # ∫|F_n| dt/(m_eff |v_n^i|), known in closed form for these laws
        if normal.name == "linear" and not normal.no_attraction:
            ratio = th.linear_abs_normal_impulse(normal.k, normal.gamma, g.m_eff, 1.0) / g.m_eff
        elif normal.name == "hertz":
            ratio = 2.0
        elif normal.name == "walton_braun" and normal.S == 0:
            ratio = 1.0 + math.sqrt(normal.k / normal.k2)
        if ratio is not None:
            s["coulomb_threshold_closed_form"] = th.coulomb_threshold(tangential.mu, ratio, g.inertia)
    s["timing"] = res["timing"]
    return s


def _save_plot(fig, ax, path, xlabel: str, ylabel: str, title: str, which: str = "major") -> None:
    """Labels, title, grid, legend of one impact plot, then write it (150 dpi PNG)."""
    from ...io.plots import save_png
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which=which, alpha=0.3)
    ax.legend()
    save_png(fig, path)


def _plots(res: dict, run_dir: Path, psi_max: float, v_rel: float) -> None:
    from ...io.plots import new_figure
    pdir = run_dir / "plots"
    pdir.mkdir(exist_ok=True)
    normal, tangential = res["laws"]
    ns, ob = res["normal"], res["oblique"]
    fig, ax = new_figure((6.0, 4.5))
    ax.semilogx(ns["v"], ns["e_n"], "o-", ms=3, label=f"simulation ({normal.name})")
    if np.isfinite(ns["theory"]["e_n"]).any():
        ax.semilogx(ns["v"], ns["theory"]["e_n"], "k--", lw=1, label="closed form")
    lo, hi = np.nanmin(ns["e_n"]), np.nanmax(ns["e_n"])
    pad = max(0.05 * (hi - lo), 0.02)                  # a constant e_n (linear law) is a flat line
    ax.set_ylim(lo - pad, hi + pad)
    ax.ticklabel_format(axis="y", useOffset=False)
    _save_plot(fig, ax, pdir / "en_vs_v.png", "impact velocity $v_n^i$ [m/s]",
               "coefficient of normal restitution $e_n$", f"head-on impacts, normal law {normal.name}", "both")
    title = f"normal {normal.name}, tangential {tangential.name}, |v| = {v_rel:g} m/s"
    sel = ob["psi_i"] <= psi_max + 1e-12
    fig, ax = new_figure((6.0, 4.5))
    ax.plot(ob["psi_i"][sel], ob["psi_f"][sel], "o-", ms=3, label=f"{tangential.name}")
    ax.plot([0, psi_max], [0, psi_max], ":", color="0.5", lw=1, label=r"$e_t = 1$")
    ax.axhline(0, color="0.5", lw=0.8)
    _save_plot(fig, ax, pdir / "psi_f_vs_psi_i.png", r"$\psi_i = v_s^i/|v_n^i|$", r"$\psi_f = v_s^f/|v_n^i|$",
               title)
    fig, ax = new_figure((6.0, 4.5))
    ax.plot(ob["sin_gamma"], ob["e"], "o-", ms=3, label=tangential.name)
    _save_plot(fig, ax, pdir / "e_vs_sin_gamma.png", r"impact offset $\sin\gamma$",
               r"coefficient of total restitution $e$", title)


def run_impact(cfg, out: Path, force: bool = False, progress: bool = False) -> dict:
    """Run both sweeps of a validated config and write the run folder; returns the summary.

    The folder holds ``config.toml``, ``normal_impacts.csv`` (e_n, t_n against the impact velocity,
    with the closed forms), ``oblique_impacts.csv`` (ψ_f(ψ_i), e_t, e(sin γ)), the plots and
    ``summary.json``; SI units.

    ``cfg`` is a validated config; ``out``, ``force`` and ``progress`` are the runner contract that
    every model's command calls (:func:`frictionfem.cli_options.model_command`): the run folder,
    whether an existing non-empty one may be written into (else
    :class:`frictionfem.io.rundir.RunDirExists`), and a progress bar (unused: the sweeps take
    seconds). Returns the summary written last as ``summary.json`` (:func:`summarise`), with
    ``run_dir``.
    """
    from ...io import rundir
    run_dir = rundir.start_run(out, cfg.to_toml(), force=force)
    t0 = time.perf_counter()
    res = compute(cfg)
    wall = time.perf_counter() - t0
    ns, ob = res["normal"], res["oblique"]
    rundir.write_csv_atomic(run_dir / "normal_impacts.csv", {
        "v": ns["v"], "e_n": ns["e_n"], "t_n": ns["t_n"], "xi_max": ns["xi_max"],
        "e_n_closed_form": ns["theory"]["e_n"], "t_n_closed_form": ns["theory"]["t_n"]})
    rundir.write_csv_atomic(run_dir / "oblique_impacts.csv", {
        "sin_gamma": ob["sin_gamma"], "psi_i": ob["psi_i"], "psi_f": ob["psi_f"], "e_t": ob["e_t"], "e": ob["e"],
        "e_n": ob["e_n"], "t_n": ob["t_n"]})
    s = summarise(res)
    s["v_rel_oblique"] = cfg.impact.v_rel
    s["integration"] = {"scheme": cfg.integration.scheme, "steps_per_tn": cfg.integration.steps_per_tn,
                        "dt": cfg.integration.dt}
    s["wall_time_s"] = wall
    s["run_dir"] = str(run_dir)
    if cfg.output.plots:
        _plots(res, run_dir, cfg.impact.psi_max, cfg.impact.v_rel)
    return rundir.finish_run(run_dir, s)
