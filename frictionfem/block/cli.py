"""``frictionfem run CONFIG [--set ...] [--out DIR] [--force] [--quiet]``: the 2D block model.

:func:`block_command` is the typer command body (the ``run`` row of the command table in
:mod:`frictionfem.cli`); it can also be called directly.  The run and its run folder are
:func:`frictionfem.block.run.simulate`.
"""

from __future__ import annotations

from ..cli_options import model_command


def _report(s, quiet):
    mu = ", ".join(f"{m:.4f}" for m in s["mu_M"])
    yield (f"F_N = {s['F_N']:.4g}; mu_M per cycle = [{mu}]; mu_M_first = {s['mu_M_first']:.4f}; "
           f"mu_M_steady = {s['mu_M_steady']:.4f}")
    yield (f"bulk slips: {s['n_slip_events']} (stop: {s['stop_reason']}); precursors catalogued: "
           f"{len(s['precursors'])}; steps: {s['n_steps']}; wall time: {s['wall_time_s']:.1f} s; "
           f"energy residual: {s['energy'].get('residual_rel_physical', float('nan')):.2e}")


def _stops():
    from .interface import InterfaceNotConverged, TensileContact
    return {TensileContact: "{e}",
            InterfaceNotConverged: "the base stick/slip solve did not converge even at solver.dt_min ({e}); "
                                   "lower solver.dt_min or raise solver.max_iter"}


block_command = model_command(
    "block", __package__, "simulate", "models/otsuki2013_2d.toml", _report,
    "Run the 2D viscoelastic block with local Amontons friction and write a run folder.", stops=_stops)
