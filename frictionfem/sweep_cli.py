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
    resume_from: Optional[list[Path]] = typer.Option(None, "--resume-from",
                                                     help="An earlier results.csv (repeatable): its ok rows of the "
                                                          "same configuration count as finished points."),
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
        res = run_sweep(sw, jobs=jobs, scheduler=scheduler, progress=not quiet, resume_from=resume_from if isinstance(resume_from, (list, tuple)) else ())
    except ConfigError as e:
        raise _err(str(e))
    except OSError as e:  # e.g. dask scheduler unreachable
        raise _err(f"{type(e).__name__}: {e}")
    typer.echo(f"results: {res.results_csv} ({res.n_ok} ok, {res.n_failed} failed, {res.n_skipped} skipped as "
               f"already done, {res.n_from_csv} of them from --resume-from; {res.wall_time_s:.1f} s)")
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
    by: Optional[str] = typer.Option(None, "--by", help="Fit each value of this column (or of these "
                                                         "comma-separated columns) separately, e.g. geometry.L; "
                                                         "'none': one fit of every point. Default: the sweep's "
                                                         "varied keys other than x (from sweep.json next to "
                                                         "the results, else the results header; a key that "
                                                         "is x, e.g. loading.P_ext for x = F_N, or moves "
                                                         "with it is left out)."),
    y0: str = typer.Option("mu_K", "--y0", help="Offset: a column (mu_K), a number, or 'free'."),
    out: Optional[Path] = typer.Option(None, "--out", help="Folder for fit.json and fit.png (default: next to "
                                                           "the results)."),
    xmin: Optional[float] = typer.Option(None, "--xmin", help="Fit only x >= xmin (replaces the ell < L/2 rule)."),
    xmax: Optional[float] = typer.Option(None, "--xmax", help="Fit only x <= xmax (replaces the ell < L/2 rule)."),
    ell: str = typer.Option("auto", "--ell", help="Front-length column of the range rule ell < L/2, e.g. "
                                                  "ell_c_two_line; 'none': no rule, every point. Default "
                                                  "'auto': the first of ell_c, ell_c_two_line, ell_c_theory "
                                                  "leaving >= 3 fittable points (4 with --y0 free) in every "
                                                  "group; else per group the first that qualifies there, and "
                                                  "a group where none does is fitted over all its points. The "
                                                  "choice is printed and recorded in fit.json (ell, ell_choice, "
                                                  "range.front_column)."),
):
    """Fit y = y0 + C x^a (bootstrap 95 % CI of a) and write fit.json and a log-log plot.

    With no options it fits mu_M_steady - mu_K against F_N, one fit per value of the sweep's
    varied keys other than the load, over the points whose front is short (the automatic front
    column); it prints which grouping and which front column it used.  Unknown columns in --x,
    --y, --by, --ell or --y0 exit with code 2 (listing the columns) before any fit; no group
    fittable (fewer than 3 points with finite y - y0 > 0) exits with code 1, saying why.
    """
    from .fit import FitError, fit_results

    try:
        fit = fit_results(Path(results), out=out, x=x, y=y, by="auto" if by is None else by, y0=y0,
                          xmin=xmin, xmax=xmax, ell=ell)
    except FitError as e:
        raise _err(str(e))
    typer.echo(f"fit: {fit['model']}  (written: {fit['fit_json']})")
    bc, ec = fit["by_choice"], fit["ell_choice"]
    if bc["mode"] == "auto":
        left = "; ".join(f"{k} {why}" for k, why in bc["left_out"].items())
        typer.echo(f"grouping: {', '.join(bc['by']) or 'none (one fit)'} (default: the varied keys "
                   f"{', '.join(bc['varied']) or '(none)'} from {bc['varied_source']} other than x"
                   f"{'; ' + left if left else ''}; override with --by)")
    else:
        typer.echo(f"grouping: {', '.join(bc['by']) or 'none (one fit)'} (--by)")
    if ec["mode"] == "auto":
        if ec["chosen"] or not any(ec["per_group"]):
            what = ec["chosen"] or "none: every point fitted"
        else:
            what = "per group: " + ", ".join(
                f"{g['label'] or 'all'}: {g['range']['front_column'] or 'none (all points)'}"
                for g in fit["groups"] if "range" in g)
        typer.echo(f"front column: {what} (automatic: {ec['reason']}; override with --ell)")
    elif ec["mode"] == "explicit":
        typer.echo(f"front column: {ec['chosen']} (--ell)")
    else:
        typer.echo(f"front column: none ({ec['reason']})")
    for g in fit["groups"]:
        lab = f"{g['label']}: " if g.get("label") else ""
        rng = g.get("range", {})
        if g.get("status") != "ok":
            typer.secho(f"{lab}no fit: {g.get('error')}", fg=typer.colors.YELLOW)
            continue
        lo, hi = g["a_ci"]
        drop = f", {rng['n_dropped']} dropped ({rng['dropped']})" if rng.get("n_dropped") else ""
        typer.echo(f"{lab}a = {g['a']:.4f}  95% CI [{lo:.4f}, {hi:.4f}]  C = {g['C']:.4g}  y0 = {g['y0']:.4g}"
                   f"{' (free)' if g['y0_free'] else ''}  R2 = {g['r2']:.4f}  n = {g['n']} of {g['n_total']}"
                   f"{' weighted' if g['weighted'] else ''}; range: {rng.get('rule')} -> "
                   f"[{rng.get('x_min_used')}, {rng.get('x_max_used')}]{drop}")
    if not any(g.get("status") == "ok" for g in fit["groups"]):
        typer.secho("error: no group could be fitted (see the lines above)", fg=typer.colors.RED, err=True)
        raise typer.Exit(code=1)
    return fit
