"""``frictionfem gw CONFIG [--set ...] [--out DIR] [--force] [--quiet]``: the multi-asperity (GW) model.

:func:`gw_command` is the typer command body (a row of the command table in
:mod:`frictionfem.cli`); it can also be called directly.  The run and its run folder are
:func:`frictionfem.asperity.run.run_gw`.
"""

from __future__ import annotations

from ..cli_options import model_command


def _report(s, quiet):
    mu, W = s["mu_range"], s["W_range"]
    lines = [f"mu in [{mu[0]:.4g}, {mu[1]:.4g}]; log-log slopes vs W: A {s['slope_A_vs_W']:.4f}, "
             f"F {s['slope_F_vs_W']:.4f} (single junction: {s['single_junction_slope_F_vs_W']:.4f})"]
    if not quiet:
        lines.append(f"W in [{W[0]:.3g}, {W[1]:.3g}]; {s['n_points']} separations; "
                     f"wall time {s['wall_time_s'] * 1e3:.1f} ms")
    return lines


gw_command = model_command(
    "gw", __package__, "run_gw", "models/gw_commensurate.toml", _report,
    "Greenwood–Williamson multi-asperity contact: A_r, W, F, mu against separation; writes a run folder.")
