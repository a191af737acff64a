"""``frictionfem oned CONFIG [--set ...] [--out DIR] [--force] [--quiet]``: the 1D sheet model.

:func:`oned_command` is the typer command body (a row of the command table in
:mod:`frictionfem.cli`); it can also be called directly.  The run and its run folder are
:func:`frictionfem.oned.run.run_oned`.
"""

from __future__ import annotations

from ..cli_options import model_command


def _report(s, quiet):
    mus = ", ".join(f"{m:.4f}" for m in s["mu_M"])
    yield (f"F_N = {s['F_N']:.4g}; mu_M per cycle = [{mus}]; mu_M_first = {s['mu_M_first']:.4f}; "
           f"mu_M_steady = {s['mu_M_steady']:.4f}; theory: ell_c = {s['ell_c_theory']:.4g}, "
           f"mu_M = {s['mu_M_theory']:.4f}")
    if not quiet:
        yield (f"bulk slips: {s['n_slip_events']} (stop: {s['stop_reason']}); ell_c (numerics) = "
               f"{[round(e, 4) for e in s['ell_c']]}; steps: {s['n_steps']}; wall time: {s['wall_time_s']:.1f} s")


def _stops():
    from .model import TensileContact
    return (TensileContact,)


oned_command = model_command(
    "oned", __package__, "run_oned", "models/oned_otsuki2013.toml", _report,
    "Run the 1D viscoelastic sheet with local friction and write a run folder.",
    stops=_stops)
