"""Command line: thin wrappers around :mod:`frictionfem.config` and the simulators.

Commands
--------
``frictionfem run CONFIG [--set section.key=value ...] [--out DIR] [--force] [--quiet]``
    run the 2D block model and write a run folder (default ``runs/<config name>``).
``frictionfem keys``
    print every configuration key with its type, default, allowed range and meaning.
``frictionfem check CONFIG [--set ...]``
    validate a configuration and print the resolved TOML, without running anything.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional

import typer

from .config import ConfigError, describe, load_config

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="frictionfem: the breakdown of Amontons' law, from a locally Amontons interface.")

SET_HELP = "Override a config key, e.g. --set loading.P_ext=0.004 (repeatable; values are TOML)."


def _load(config: Path, sets: Optional[List[str]]):
    try:
        return load_config(config, sets or [])
    except ConfigError as e:
        typer.secho(f"error: {e}", fg=typer.colors.RED, err=True)
        raise typer.Exit(code=2)


@app.command()
def run(
    config: Path = typer.Argument(..., help="TOML model file, e.g. models/otsuki2013_2d.toml"),
    set_: Optional[List[str]] = typer.Option(None, "--set", help=SET_HELP),
    out: Optional[Path] = typer.Option(None, "--out", help="Run folder (default: output.dir, else runs/<config name>)."),
    force: bool = typer.Option(False, "--force", help="Replace the contents of an existing run folder."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
):
    """Run the 2D viscoelastic block with local Amontons friction and write a run folder."""
    from .block.interface import TensileContact
    from .block.simulate import simulate
    from .io.rundir import RunDirExists

    cfg = _load(config, set_)
    if out is None:
        out = Path(cfg.output.dir) if cfg.output.dir else Path("runs") / config.stem
    try:
        res = simulate(cfg, out=out, force=force, progress=not quiet)
    except RunDirExists as e:
        typer.secho(f"error: {e}", fg=typer.colors.RED, err=True)
        raise typer.Exit(code=2)
    except TensileContact as e:
        typer.secho(f"stopped: {e}", fg=typer.colors.RED, err=True)
        raise typer.Exit(code=3)
    s = res.summary
    mu = ", ".join(f"{m:.4f}" for m in s["mu_M"])
    typer.echo(f"run folder: {res.run_dir}")
    typer.echo(f"F_N = {s['F_N']:.4g}; mu_M per cycle = [{mu}]; mu_M_first = {s['mu_M_first']:.4f}; "
               f"mu_M_steady = {s['mu_M_steady']:.4f}")
    typer.echo(f"bulk slips: {s['n_slip_events']} (stop: {s['stop_reason']}); precursors catalogued: "
               f"{len(s['precursors'])}; steps: {s['n_steps']}; wall time: {s['wall_time_s']:.1f} s; "
               f"energy residual: {s['energy'].get('residual_rel_physical', float('nan')):.2e}")


@app.command()
def keys():
    """Print every configuration key: type, default, allowed range, meaning (Markdown)."""
    typer.echo(describe())


@app.command()
def check(
    config: Path = typer.Argument(..., help="TOML model file"),
    set_: Optional[List[str]] = typer.Option(None, "--set", help=SET_HELP),
):
    """Validate a configuration and print it resolved (every default filled in)."""
    cfg = _load(config, set_)
    typer.echo(cfg.to_toml())


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
