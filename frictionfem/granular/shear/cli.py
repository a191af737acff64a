"""``frictionfem shear CONFIG [--set ...] [--out DIR] [--force] [--quiet]``: stick-slip of a sheared 2D granular layer.

:func:`shear_command` is the typer command body (a row of the command table in
:mod:`frictionfem.cli`); it can also be called directly.  The run and its run folder are
:func:`frictionfem.granular.shear.run.run_shear`.
"""

from __future__ import annotations

from ...cli_options import model_command


def _fmt_fit(f) -> str:
    if f.get("beta") is None:
        return f"no fit ({f.get('reason', 'too few events')})"
    return f"{f['beta']:.3f} ± {f['err']:.3f} (n = {f['n']}, S >= {f['s_min']:.3g})"


def _report(s, quiet):
    yield (f"{s['n_events']} slip events; beta' (force drops) {_fmt_fit(s['fits']['force'])}; "
           f"(plate slips) {_fmt_fit(s['fits']['displacement'])}")
    mb = s["momentum_balance"]
    yield (f"F_fric mean {s['F_mean']:.5g}, mean maximum {s['F_max_mean']:.5g}, F/W = "
           f"{s['friction_coefficient']:.4f}; bottom-wall force {mb['F_bottom_x_mean']:.5g} "
           f"(relative difference {mb['relative_difference']:.2e})")
    if not quiet:
        yield (f"{s['n_free']} grains, {s['steps']} steps of dt = {s['dt']:.4g}: {s['shear_wall_s']:.1f} s, "
               f"{s['particle_steps_per_s']:.3e} particle-steps/s ({s.get('engine', 'serial')} engine, "
               f"{s.get('threads', 1)} thread{'s' if s.get('threads', 1) != 1 else ''})")


shear_command = model_command(
    "shear", __package__, "run_shear", "models/granular_shear.toml", _report,
    "Sheared 2D granular layer: stick-slip of a spring-driven plate, slip events, P(S) and beta'.")
