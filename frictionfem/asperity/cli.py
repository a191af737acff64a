"""``frictionfem gw CONFIG [--set ...] [--out DIR] [--force] [--quiet]``: the multi-asperity (GW) model.

:func:`gw_command` is the typer command body (a row of the command table in
:mod:`frictionfem.cli`); it can also be called directly.  The run and its run folder are
:func:`frictionfem.asperity.run.run_gw`.
"""

from __future__ import annotations

from ..cli_options import model_command


def _load():
    from .config import load_config
    return load_config


def _run(cfg, out, force, quiet):
    from .run import run_gw
    return run_gw(cfg, out, force=force)


def _report(s, quiet):
    yield (f"mu in [{s['mu_range'][0]:.4g}, {s['mu_range'][1]:.4g}]; log-log slopes vs W: A {s['slope_A_vs_W']:.4f}, "
           f"F {s['slope_F_vs_W']:.4f} (single junction: {s['single_junction_slope_F_vs_W']:.4f})")
    if not quiet:
        yield (f"W in [{s['W_range'][0]:.3g}, {s['W_range'][1]:.3g}]; {s['n_points']} separations; "
               f"wall time {s['wall_time_s'] * 1e3:.1f} ms")


gw_command = model_command(
    "gw_command", "models/gw_commensurate.toml", _load, _run, _report,
    "Greenwood–Williamson multi-asperity contact: A_r, W, F, mu against separation; writes a run folder.")
