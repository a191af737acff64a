"""``frictionfem oned CONFIG [--set ...] [--out DIR] [--force] [--quiet]``: the 1D sheet model.

:func:`oned_command` is a typer-compatible command body (register it with
``app.command("oned")(oned_command)``); it can also be called directly.  It writes a run
folder like ``frictionfem run``: ``config.toml`` (resolved), ``history.csv``,
``interface.npz``, ``plots/`` and, last, ``summary.json``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import typer

from ..cli_options import ForceOpt, OutOpt, QuietOpt, SetOpt, config_arg, load_or_exit, run_folder, run_or_exit




OnedConfigArg = config_arg("models/oned_otsuki2013.toml")

def run_oned(cfg, out: Path, force: bool = False, progress: bool = False):
    """Simulate a validated 1D config, add the theory, write the run folder; returns the Result."""
    from ..io import rundir
    from . import theory
    from .model import simulate

    run_dir = rundir.prepare_run_dir(out, force=force)
    rundir.write_text_atomic(run_dir / "config.toml", cfg.to_toml())
    res = simulate(cfg, progress=progress)
    pr = theory.params_from_config(cfg)
    P, L = cfg.loading.P_ext, cfg.geometry.L
    lc = float(theory.ell_c(P, L, pr))
    s = res.summary
    s["ell_c_theory"] = lc
    s["mu_M_theory"] = float(theory.mu_M(P, L, pr))
    s["theory_params"] = pr
    res.run_dir = run_dir
    rundir.write_csv_atomic(run_dir / "history.csv", res.history)
    rundir.save_npz_atomic(run_dir / "interface.npz", **res.interface)
    if cfg.output.plots:
        _plots(res, run_dir)
    rundir.write_json_atomic(run_dir / "summary.json", s)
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


def oned_command(
    config: OnedConfigArg,
    set_: SetOpt = None,
    out: OutOpt = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
):
    """Run the 1D viscoelastic sheet with local friction and write a run folder."""
    from .config import load_config
    from .model import TensileContact

    cfg = load_or_exit(load_config, config, set_)
    res = run_or_exit(run_oned, cfg, Path(run_folder(cfg, config, out)), force=force, progress=not quiet,
                      stops=(TensileContact,))
    s = res.summary
    mus = ", ".join(f"{m:.4f}" for m in s["mu_M"])
    typer.echo(f"run folder: {res.run_dir}")
    typer.echo(f"F_N = {s['F_N']:.4g}; mu_M per cycle = [{mus}]; mu_M_first = {s['mu_M_first']:.4f}; "
               f"mu_M_steady = {s['mu_M_steady']:.4f}; theory: ell_c = {s['ell_c_theory']:.4g}, "
               f"mu_M = {s['mu_M_theory']:.4f}")
    if not quiet:
        typer.echo(f"bulk slips: {s['n_slip_events']} (stop: {s['stop_reason']}); ell_c (numerics) = "
                   f"{[round(e, 4) for e in s['ell_c']]}; steps: {s['n_steps']}; wall time: {s['wall_time_s']:.1f} s")
    return res
