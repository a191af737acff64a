"""``frictionfem sweep SWEEP.toml`` and ``frictionfem fit RESULTS.csv``: typer-compatible command bodies.

Register with::

    from .sweep_cli import sweep_command, fit_command
    app.command("sweep", help="Run a load/size sweep (resumable).")(sweep_command)
    app.command("fit", help="Fit y = y0 + C x^a to sweep results.")(fit_command)

Both can also be called directly (pass every argument: the defaults are typer objects).
Bad input (unreadable/invalid sweep file, unknown column, ...) exits with code 2; a sweep with
failed points exits with code 1 after finishing the others.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .schema import ConfigError


def _err(msg: str) -> typer.Exit:
    typer.secho(f"error: {msg}", fg=typer.colors.RED, err=True)
    return typer.Exit(code=2)


def sweep_command(
    sweep_file: Path = typer.Argument(..., help="Sweep TOML file, e.g. models/sweep_load.toml"),
    jobs: int = typer.Option(1, "--jobs", "-j", help="Points run in parallel on this machine (joblib)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                            help="dask.distributed scheduler address, e.g. tcp://host:8786 "
                                                 "(instead of --jobs)."),
    out: Optional[Path] = typer.Option(None, "--out",
                                       help="Sweep folder (default: 'out' of the sweep file, else "
                                            "runs/sweeps/<sweep name>)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
):
    """Run every unfinished point of a sweep; finished points are skipped, failed ones retried."""
    from .sweep import load_sweep, run_sweep

    if not isinstance(jobs, int) or jobs < 1:
        raise _err(f"--jobs must be >= 1, got {jobs!r}")
    try:
        sw = load_sweep(Path(sweep_file))
    except ConfigError as e:
        raise _err(str(e))
    if out is not None:
        sw.out = Path(out)
    if not quiet:
        typer.echo(f"sweep: {len(sw.points)} point(s) of the {sw.kind} model {sw.base}; varied: "
                   f"{', '.join(sw.varied) or '(none)'}; folder: {sw.out}")
        if sw.defaults:
            typer.echo("sweep defaults added: " + ", ".join(f"{k}={v}" for k, v in sw.defaults.items()))
        if sw.ensemble is not None:
            n, eps, seed = sw.ensemble
            typer.echo(f"ensemble: {n} runs a point (perturbation {eps:g} of the top pressure per node, seed {seed}); "
                       "results.csv holds the means and <column>_mean/_std/_sem/_min/_max")
    try:
        res = run_sweep(sw, jobs=jobs, scheduler=scheduler, progress=not quiet)
    except ConfigError as e:
        raise _err(str(e))
    except OSError as e:  # e.g. dask scheduler unreachable
        raise _err(f"{type(e).__name__}: {e}")
    typer.echo(f"results: {res.results_csv} ({res.n_ok} ok, {res.n_failed} failed, {res.n_skipped} skipped as "
               f"already done; {res.wall_time_s:.1f} s)")
    for r in res.rows:
        if r["status"] == "failed":
            typer.secho(f"failed {r['hash']}: {r['error']}", fg=typer.colors.RED, err=True)
    if res.n_failed:
        raise typer.Exit(code=1)
    return res


def fit_command(
    results: Path = typer.Argument(..., help="results.csv of a sweep (or the sweep folder)"),
    x: str = typer.Option("F_N", "--x", help="Column of the control variable."),
    y: str = typer.Option("mu_M_steady", "--y", help="Column fitted (its std. errors: <y>_stderr)."),
    by: Optional[str] = typer.Option(None, "--by", help="Fit each value of this column separately, "
                                                         "e.g. geometry.L."),
    y0: str = typer.Option("mu_K", "--y0", help="Offset: a column (mu_K), a number, or 'free'."),
    out: Optional[Path] = typer.Option(None, "--out", help="Folder for fit.json and fit.png (default: next to "
                                                           "the results)."),
    xmin: Optional[float] = typer.Option(None, "--xmin", help="Fit only x >= xmin (replaces the ell < L/2 rule)."),
    xmax: Optional[float] = typer.Option(None, "--xmax", help="Fit only x <= xmax (replaces the ell < L/2 rule)."),
    ell: str = typer.Option("ell_c", "--ell", help="Front-length column of the automatic range rule ell < L/2 "
                                                   "(e.g. ell_c_two_line)."),
):
    """Fit y = y0 + C x^a (bootstrap 95 % CI of a) and write fit.json and a log-log plot."""
    from .fit import FitError, fit_results

    try:
        fit = fit_results(Path(results), out=out, x=x, y=y, by=by, y0=y0, xmin=xmin, xmax=xmax, ell=ell)
    except FitError as e:
        raise _err(str(e))
    typer.echo(f"fit: {fit['model']}  (written: {fit['fit_json']})")
    for g in fit["groups"]:
        lab = "" if g["group"] is None else f"{by}={g['group']}: "
        rng = g.get("range", {})
        if g.get("status") != "ok":
            typer.secho(f"{lab}no fit: {g.get('error')}", fg=typer.colors.YELLOW)
            continue
        lo, hi = g["a_ci"]
        typer.echo(f"{lab}a = {g['a']:.4f}  95% CI [{lo:.4f}, {hi:.4f}]  C = {g['C']:.4g}  y0 = {g['y0']:.4g}"
                   f"{' (free)' if g['y0_free'] else ''}  R2 = {g['r2']:.4f}  n = {g['n']}"
                   f"{' weighted' if g['weighted'] else ''}; range: {rng.get('rule')} -> "
                   f"[{rng.get('x_min_used')}, {rng.get('x_max_used')}]")
    if not any(g.get("status") == "ok" for g in fit["groups"]):
        raise typer.Exit(code=1)
    return fit
