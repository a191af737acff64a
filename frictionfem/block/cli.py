"""``frictionfem run CONFIG [--set ...] [--out DIR] [--force] [--quiet]``: the 2D block model.

:func:`block_command` is the typer command body (registered as ``run`` in the command table
of :mod:`frictionfem.cli`); the run itself is :func:`frictionfem.block.run.simulate`.
"""

from __future__ import annotations

import typer

from ..cli_options import ForceOpt, OutOpt, QuietOpt, SetOpt, config_arg, fail, load_or_exit, run_folder, run_or_exit

BlockConfigArg = config_arg("models/otsuki2013_2d.toml")


def block_command(
    config: BlockConfigArg,
    set_: SetOpt = None,
    out: OutOpt = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
):
    """Run the 2D viscoelastic block with local Amontons friction and write a run folder."""
    from .. import load_config
    from .interface import InterfaceNotConverged, TensileContact
    from .run import simulate

    cfg = load_or_exit(load_config, config, set_)
    out = run_folder(cfg, config, out)
    try:
        res = run_or_exit(simulate, cfg, out=out, force=force, progress=not quiet, stops=(TensileContact,))
    except InterfaceNotConverged as e:
        fail(f"stopped: the base stick/slip solve did not converge even at solver.dt_min ({e}); "
             "lower solver.dt_min or raise solver.max_iter", code=3)
    s = res.summary
    mu = ", ".join(f"{m:.4f}" for m in s["mu_M"])
    typer.echo(f"run folder: {res.run_dir}")
    typer.echo(f"F_N = {s['F_N']:.4g}; mu_M per cycle = [{mu}]; mu_M_first = {s['mu_M_first']:.4f}; "
               f"mu_M_steady = {s['mu_M_steady']:.4f}")
    typer.echo(f"bulk slips: {s['n_slip_events']} (stop: {s['stop_reason']}); precursors catalogued: "
               f"{len(s['precursors'])}; steps: {s['n_steps']}; wall time: {s['wall_time_s']:.1f} s; "
               f"energy residual: {s['energy'].get('residual_rel_physical', float('nan')):.2e}")
    return res
