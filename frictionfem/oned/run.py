"""Run the 1D sheet model (docs/oned.md): config -> Result with the theory, and the run folder.

:func:`run_oned` writes ``config.toml`` (resolved), ``history.csv``, ``interface.npz``,
``plots/`` and, last, ``summary.json``, like the block's run folder.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def run_oned(cfg, out: Path, force: bool = False, progress: bool = False):
    """Simulate a validated 1D config, add the theory, write the run folder; returns the Result."""
    from ..io import rundir
    from . import theory
    from .model import simulate

    run_dir = rundir.start_run(out, cfg.to_toml(), force=force)
    res = simulate(cfg, progress=progress)
    pr = theory.params_from_config(cfg)
    P, L = cfg.loading.P_ext, cfg.geometry.L
    lc = float(theory.ell_c(P, L, pr))
    s = res.summary
    s["ell_c_theory"] = lc
    s["mu_M_theory"], s["mu_M_theory_bound"], s["mu_M_theory_bound_reason"] = theory.mu_M_theory_bound(P, L, pr)
    s["mu_M_linear_theory"] = float(theory.mu_M(P, L, pr))   # the linear theory, unbounded (a lower bound past ell_c)
    s["theory_params"] = pr
    res.run_dir = run_dir
    rundir.write_csv_atomic(run_dir / "history.csv", res.history)
    rundir.save_npz_atomic(run_dir / "interface.npz", **res.interface)
    if cfg.output.plots:
        _plots(res, run_dir)
    rundir.finish_run(run_dir, s)
    return res


def _plots(res, run_dir: Path) -> None:
    from ..io import plots
    cfg, h, fi, s = res.config, res.history, res.interface, res.summary
    pdir = run_dir / "plots"
    pdir.mkdir(exist_ok=True)
    L = cfg.geometry.L
    title = f"1D sheet: L={L:g}, P_ext={cfg.loading.P_ext:g}, p={cfg.oned.pressure_profile}"
    plots.plot_ratio_vs_U(pdir / "ratio_vs_U.png", h["U"], h["ratio"], s["U_at_mu_M"], s["mu_M"],
                          mu_S=cfg.friction.mu_S, mu_K=cfg.friction.mu_K, title=title,
                          xlabel="rod displacement $U/H$", ylabel="$F_T/F_N$")
    ell_plot = np.where(h["in_event"] > 0, np.nan, h["ell"] / L)
    ellc = [e / L for e in s["ell_c"] if e == e] + ([s["ell_c_theory"] / L] if math.isfinite(s["ell_c_theory"]) else [])
    plots.plot_front(pdir / "front_vs_ratio.png", h["ratio"], ell_plot,
                     [p["ratio"] for p in s["precursors"]], [p["length"] / L for p in s["precursors"]], ellc,
                     title=title, xlabel="$F_T/F_N$", ylabel=r"precursor front $\ell/L$")
    if fi["t"].size >= 2:
        plots.plot_xt(pdir / "slip_rate_xt.png", fi["x"], fi["t"], np.abs(fi["slip_rate"]), label="|slip rate|",
                      unit=r"$\sqrt{E/\rho}$", xlabel="$x/H$", tlabel=r"$t$ ($H\sqrt{\rho/E}$)", title=title)
