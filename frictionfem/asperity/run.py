"""Run the Greenwood–Williamson model: config -> GW table and summary, and the run folder.

:func:`run_gw` writes ``config.toml`` (resolved), ``gw_table.csv`` (d, W, A_r, F, mu [+ Monte
Carlo columns]), ``plots/A_vs_W.png``, ``plots/F_vs_W.png``, ``plots/mu_vs_W.png`` and, last,
``summary.json``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..io import rundir


def law_from_config(cfg):
    """The Hertz junction law of a validated GW config (its ``[junction]`` section).

    Returns
    -------
    JunctionLaw
        from :func:`frictionfem.asperity.junction.hertz_law`; raises ``ValueError`` for an unknown junction type.
    """
    from .junction import hertz_law
    j = cfg.junction
    return hertz_law(j.R, j.E_star, j.shear_strength, j.type, j.gamma, j.alpha, j.beta)


def surface_from_config(cfg):
    """The summit-height distribution of a validated GW config (its ``[surface]`` section).

    Returns
    -------
    Surface
        kind, σ₁, σ₂ (or the exponential rate) and the summit density N per unit nominal area.
    """
    from .junction import Surface
    s = cfg.surface
    return Surface(s.distribution, s.sigma1, s.sigma2, s.lam, s.density)


def compute(cfg) -> dict:
    """The GW table of a validated config: ``{"d", "A", "W", "F", "mu"}`` (+ ``mc_*`` when enabled)."""
    from . import junction, montecarlo
    surf, law = surface_from_config(cfg), law_from_config(cfg)
    scale = surf.sigma if surf.kind == "gaussian" else 1.0 / surf.lam
    d = scale * np.linspace(cfg.sweep.h_min, cfg.sweep.h_max, cfg.sweep.n)
    if cfg.radii.s_lnR > 0:
        j = cfg.junction
        tab = junction.totals_lognormal_radii(d, surf.sigma, surf.N, j.R, cfg.radii.s_lnR, cfg.radii.rho,
                                              j.E_star, j.shear_strength, j.type, j.gamma, cfg.radii.n_nodes)
    else:
        tab = junction.totals(d, surf, law)
    if cfg.montecarlo.enabled:
        mc = cfg.montecarlo
        idx = np.unique(np.linspace(0, d.size - 1, min(mc.n_points, d.size)).round().astype(int))
        ens = montecarlo.ensemble_totals(d[idx], surf.sigma, surf.N, law, mc.corr_length, mc.n_grid,
                                         mc.n_real, mc.seed)
        for k in ("A", "A_se", "W", "W_se", "F", "F_se", "mu", "mu_se"):
            col = np.full(d.size, np.nan)
            col[idx] = ens[k]
            tab["mc_" + k] = col
    return tab


def _loglog_slope(x, y):
    ok = (x > 0) & (y > 0) & np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def summarise(cfg, tab: dict) -> dict:
    """Summary of a GW table: ranges, log–log slopes of A, F and μ against W, the law's coefficients.

    Parameters
    ----------
    cfg : GWConfig
        the validated config the table was computed from.
    tab : dict
        the table of :func:`compute` (arrays ``d``, ``A``, ``W``, ``F``, ``mu``).

    Returns
    -------
    dict
        ``n_points``, ``W_range``, ``mu_range``, ``slope_A_vs_W``, ``slope_F_vs_W``, ``slope_mu_vs_W``,
        ``single_junction_slope_F_vs_W`` (γ/β), ``law`` and, for an exponential tail, the closed forms.
    """
    W, A, F, mu = tab["W"], tab["A"], tab["F"], tab["mu"]
    ok = W > 0
    law = law_from_config(cfg)
    s = {"n_points": int(W.size), "W_range": [float(W[ok].min()), float(W[ok].max())],
         "mu_range": [float(np.nanmin(mu[ok])), float(np.nanmax(mu[ok]))],
         "slope_A_vs_W": _loglog_slope(W, A), "slope_F_vs_W": _loglog_slope(W, F),
         "slope_mu_vs_W": _loglog_slope(W, mu),
         "single_junction_slope_F_vs_W": law.gamma / law.beta,
         "law": {"C1": law.C1, "alpha": law.alpha, "C2": law.C2, "beta": law.beta, "C3": law.C3,
                 "gamma": law.gamma}}
    if cfg.surface.distribution == "exponential":
        from .gw import exponential_ratio
        lam = cfg.surface.lam
        s["mu_exponential_closed_form"] = exponential_ratio(law.C3, law.gamma, law.C2, law.beta, lam)
        s["A_over_W_exponential_closed_form"] = exponential_ratio(law.C1, law.alpha, law.C2, law.beta, lam)
    else:
        s["sigma"] = math.hypot(cfg.surface.sigma1, cfg.surface.sigma2)
    if "mc_W" in tab:
        s["montecarlo"] = {"corr_length": cfg.montecarlo.corr_length, "n_real": cfg.montecarlo.n_real}
    return s


def _plots(tab: dict, run_dir: Path, title: str) -> None:
    from ..io import plots
    pdir = run_dir / "plots"
    pdir.mkdir(exist_ok=True)
    W = tab["W"]
    ok = W > 0
    for key, name, label in (("A", "A_vs_W", "real contact area $A_r$"), ("F", "F_vs_W", "static friction $F$"),
                             ("mu", "mu_vs_W", r"$\mu = F/W$")):
        fig, ax = plots.new_figure((6.0, 4.5))
        y = tab[key]
        sel = ok & (y > 0)
        ax.loglog(W[sel], y[sel], "-", label="quadrature / closed form")
        if "mc_" + key in tab:
            m = np.isfinite(tab["mc_" + key]) & (tab["mc_W"] > 0) & (tab["mc_" + key] > 0)
            ax.errorbar(tab["mc_W"][m], tab["mc_" + key][m], yerr=2 * tab[f"mc_{key}_se"][m], fmt="o", ms=3,
                        label="Monte Carlo (±2 s.e.)")
            ax.legend()
        ax.set_xlabel("load $W$ (per unit nominal area)")
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        plots.save_png(fig, pdir / f"{name}.png")


def run_gw(cfg, out: Path, force: bool = False, progress: bool = False) -> dict:
    """Compute the GW table of a validated config and write the run folder; returns the summary.

    The folder holds ``config.toml``, ``gw_table.csv`` (d, W, A_r, F, μ in the config's units), the
    log–log plots of A_r(W), F(W), μ(W) and ``summary.json``.

    ``cfg`` is a validated config; ``out``, ``force`` and ``progress`` are the runner contract that
    every model's command calls (:func:`frictionfem.cli_options.model_command`): the run folder,
    whether an existing non-empty one may be written into (else
    :class:`frictionfem.io.rundir.RunDirExists`), and a progress bar (unused: the table takes
    seconds). Returns the summary written last as ``summary.json`` (:func:`summarise`: ranges and
    log–log slopes), with ``run_dir``.
    """
    run_dir = rundir.start_run(out, cfg.to_toml(), force=force)
    t0 = time.perf_counter()
    tab = compute(cfg)
    wall = time.perf_counter() - t0
    cols = {"d": tab["d"], "W": tab["W"], "A_r": tab["A"], "F": tab["F"], "mu": tab["mu"]}
    for k in ("A", "A_se", "W", "W_se", "F", "F_se", "mu", "mu_se"):
        if "mc_" + k in tab:
            cols["mc_" + k] = tab["mc_" + k]
    rundir.write_csv_atomic(run_dir / "gw_table.csv", cols)
    s = summarise(cfg, tab)
    s["wall_time_s"] = wall
    s["run_dir"] = str(run_dir)
    if cfg.output.plots:
        _plots(tab, run_dir, f"GW: {cfg.surface.distribution}, {cfg.junction.type if cfg.junction.gamma is None else 'gamma=%g' % cfg.junction.gamma}")
    return rundir.finish_run(run_dir, s)
