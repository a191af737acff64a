"""``frictionfem impact CONFIG [--set ...] [--out DIR] [--force] [--quiet]``: binary impacts of two grains.

:func:`impact_command` is the typer command body (a row of the command table in
:mod:`frictionfem.cli`); it can also be called directly.  The run and its run folder are
:func:`frictionfem.granular.impact.run.run_impact`.
"""

from __future__ import annotations

from ...cli_options import model_command


def _report(s, quiet):
    line = (f"normal law {s['normal_law']['name']}: e_n in [{s['e_n_range'][0]:.4f}, {s['e_n_range'][1]:.4f}], "
            f"t_n in [{s['t_n_range'][0]:.4g}, {s['t_n_range'][1]:.4g}] s")
    if "e_n_max_rel_error_vs_closed_form" in s:
        line += (f"; vs closed form: e_n {s['e_n_max_rel_error_vs_closed_form']:.1e}, "
                 f"t_n {s['t_n_max_rel_error_vs_closed_form']:.1e}")
    yield line
    line = f"tangential law {s['tangential_law']['name']}: e in [{s['e_range'][0]:.4f}, {s['e_range'][1]:.4f}]"
    if "coulomb_threshold_fit" in s:
        line += f"; rolling threshold psi* = {s['coulomb_threshold_fit']:.4f}"
        if "coulomb_threshold_closed_form" in s:
            line += f" (closed form {s['coulomb_threshold_closed_form']:.4f})"
    if s["psi_i_max_with_e_t_negative"] is not None:
        line += f"; e_t < 0 up to psi_i = {s['psi_i_max_with_e_t_negative']:.3f}"
    yield line
    if not quiet:
        t = s["timing"]
        yield f"{t['n_impacts']} impacts, {t['per_impact_ms']:.3f} ms each; wall time {s['wall_time_s']:.2f} s"


impact_command = model_command(
    "impact", __package__, "run_impact", "models/cellulose_acetate.toml", _report,
    "Binary impacts of two grains: e_n(v) and psi_f(psi_i), e(sin gamma) for the configured laws.")
