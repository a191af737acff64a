"""The command-line arguments every run command shares (typer), declared once."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

SET_HELP = "Override a config key, e.g. --set loading.P_ext=0.004 (repeatable; values are TOML)."

SetOpt = Annotated[Optional[List[str]], typer.Option("--set", help=SET_HELP)]
OutOpt = Annotated[Optional[Path], typer.Option(
    "--out", help="Run folder (default: output.dir, else runs/<config name>).")]
ForceOpt = Annotated[bool, typer.Option("--force", help="Replace the contents of an existing run folder.")]
QuietOpt = Annotated[bool, typer.Option("--quiet", help="No progress bar, less output.")]


def config_arg(example: str):
    """The positional CONFIG argument, with an example model file in its help."""
    return Annotated[Path, typer.Argument(help=f"TOML model file, e.g. {example}")]


def fail(message: str, code: int = 2):
    """Print an error in red on stderr and exit with ``code`` (2: bad input)."""
    typer.secho(message, fg=typer.colors.RED, err=True)
    raise typer.Exit(code=code)


def load_or_exit(loader, config: Path, sets):
    """Load and validate a config with ``loader(path, sets)``; a refusal exits with code 2."""
    from .schema import ConfigError
    try:
        return loader(Path(config), list(sets or []))
    except ConfigError as e:
        fail(f"error: {e}")


def run_folder(cfg, config: Path, out):
    """``--out``, else ``output.dir``, else ``runs/<config name>``."""
    if out is not None:
        return Path(out)
    return Path(cfg.output.dir) if cfg.output.dir else Path("runs") / Path(config).stem


def run_or_exit(runner, *args, stops=(), **kwargs):
    """Call ``runner(*args, **kwargs)`` for a command: an existing non-empty run folder exits
    with code 2 (bad input); an exception of a type in ``stops`` (the physics stopped the run,
    e.g. tensile contact) prints "stopped: ..." and exits with code 3."""
    from .io.rundir import RunDirExists
    try:
        return runner(*args, **kwargs)
    except RunDirExists as e:
        fail(f"error: {e}")
    except tuple(stops) as e:
        fail(f"stopped: {e}", code=3)
