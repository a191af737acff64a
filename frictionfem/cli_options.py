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
