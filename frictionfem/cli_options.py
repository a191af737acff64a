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
    e.g. tensile contact) prints "stopped: ..." and exits with code 3.  ``stops`` is a tuple of
    exception types, or a mapping type -> message template (``{e}``: the exception)."""
    from .io.rundir import RunDirExists
    templates = dict(stops) if isinstance(stops, dict) else dict.fromkeys(stops, "{e}")
    try:
        return runner(*args, **kwargs)
    except RunDirExists as e:
        fail(f"error: {e}")
    except tuple(templates) as e:
        template = next(t for k, t in templates.items() if isinstance(e, k))
        fail("stopped: " + template.format(e=e), code=3)


def summary_of(res):
    """(summary dict, run folder) of what a model's run returns: a Result or a summary dict."""
    if isinstance(res, dict):
        return res, res["run_dir"]
    return res.summary, res.run_dir


def model_command(name: str, package: str, runner: str, example: str, report, doc: str, stops=(), preamble=None):
    """The typer command body ``<name>_command`` of the model package ``package`` (e.g.
    ``"frictionfem.oned"``): ``CONFIG [--set ...] [--out DIR] [--force] [--quiet]``.

    It loads the config with ``<package>.config.load_config(path, sets)`` (a refused config
    exits with code 2 before anything runs), calls ``<package>.run.<runner>(cfg, out,
    force=..., progress=not quiet)`` with the run folder of :func:`run_folder` (see
    :func:`run_or_exit` for ``stops``), prints ``run folder: ...`` and the lines of
    ``report(summary, quiet)``, and returns what the runner returned (a Result or a summary).
    ``preamble(cfg)``, when given, yields lines printed before the run starts.
    The model is imported (and ``stops`` called, when it is a function) only when the command
    runs.  The body can also be called directly (pass every argument).
    """
    import importlib

    def command(config, set_=None, out=None, force=False, quiet=False):
        cfg = load_or_exit(importlib.import_module(package + ".config").load_config, config, set_)
        for line in (preamble(cfg) if preamble else ()):
            typer.echo(line)
        run = getattr(importlib.import_module(package + ".run"), runner)
        res = run_or_exit(run, cfg, run_folder(cfg, config, out), force=force, progress=not quiet,
                          stops=stops() if callable(stops) else stops)
        summary, run_dir = summary_of(res)
        typer.echo(f"run folder: {run_dir}")
        for line in report(summary, quiet):
            typer.echo(line)
        return res

    command.__name__ = command.__qualname__ = name + "_command"
    command.__module__ = package + ".cli"
    command.__doc__ = doc
    command.__annotations__ = {"config": config_arg(example), "set_": SetOpt, "out": OutOpt, "force": ForceOpt,
                               "quiet": QuietOpt}
    return command
