"""``frictionfem run CONFIG [--set ...] [--out DIR] [--force] [--quiet] [--ensemble N [--perturbation EPS] [--seed S] [--jobs J]]``:
the 2D block model.

:func:`block_command` is the typer command body (the ``run`` row of the command table in
:mod:`frictionfem.cli`); it can also be called directly.  The run and its run folder are
:func:`frictionfem.block.run.simulate`; with ``--ensemble N`` it runs N copies with seeded
perturbations of the top pressure per node (:func:`frictionfem.block.run.simulate_ensemble`) into
``DIR/member_000/`` … and writes ``DIR/ensemble.json`` and ``DIR/ensemble.csv``.
"""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from ..cli_options import (ForceOpt, OutOpt, QuietOpt, SetOpt, config_arg, fail, load_or_exit, model_command,
                           run_folder, run_or_exit)


def _preamble(cfg):
    """The accuracy setting the run will use (first line of the output)."""
    from .accuracy import describe, resolve
    yield describe(cfg, resolve(cfg))


def _report(s, quiet):
    mu = ", ".join(f"{m:.4f}" for m in s["mu_M"])
    yield (f"F_N = {s['F_N']:.4g}; mu_M per cycle = [{mu}]; mu_M_first = {s['mu_M_first']:.4f}; "
           f"mu_M_steady = {s['mu_M_steady']:.4f}")
    yield (f"bulk slips: {s['n_slip_events']} (stop: {s['stop_reason']}); precursors catalogued: "
           f"{len(s['precursors'])}; steps: {s['n_steps']}; wall time: {s['wall_time_s']:.1f} s; "
           f"energy residual: {s['energy'].get('residual_rel_physical', float('nan')):.2e}")
    for flag in s.get("flags") or []:
        yield "flag: " + flag
    acc = s.get("accuracy") or {}
    if acc.get("setting") == "survey":
        from .accuracy import survey_bias
        yield "accuracy: survey; " + survey_bias(acc.get("element_size", 0.025))


def _stops():
    from .interface import InterfaceNotConverged, TensileContact
    return {TensileContact: "{e}",
            InterfaceNotConverged: "{e}"}       # the stepper's message names the step and what to change


_DOC = "Run the 2D viscoelastic block with local Amontons friction and write a run folder."
_EXAMPLE = "models/otsuki2013_2d.toml"
_single_command = model_command("block", __package__, "simulate", _EXAMPLE, _report, _DOC, stops=_stops,
                                preamble=_preamble)

ConfigArg = config_arg(_EXAMPLE)

EnsembleOpt = Annotated[Optional[int], typer.Option(
    "--ensemble", help="Run N copies with tiny seeded perturbations of the top pressure per node (member_000/ ... "
                       "in the run folder) and report mean, std and standard error of mu_M_first, mu_M_steady, ...; "
                       "1 <= N <= 10000.")]
PerturbationOpt = Annotated[Optional[float], typer.Option(
    "--perturbation", help="Relative perturbation EPS of the top pressure per node, 0 <= EPS < 1e-2 "
                           "(default 1e-6; only with --ensemble).")]
SeedOpt = Annotated[Optional[int], typer.Option(
    "--seed", help="Member i draws its perturbation from numpy default_rng(seed + i); seed >= 0 "
                   "(default 0; only with --ensemble).")]
JobsOpt = Annotated[Optional[int], typer.Option(
    "--jobs", "-j", help="Ensemble members run in parallel on this machine (joblib; default 1; only with "
                         "--ensemble).")]


def _fmt(st: dict) -> str:
    return (f"mean {st['mean']:.6f}, std {st['std']:.2e}, sem {st['sem']:.2e}, range [{st['min']:.6f}, "
            f"{st['max']:.6f}] (n = {st['n']})")


def _ensemble_report(ens: dict, quiet: bool):
    st = ens["stats"]
    yield (f"ensemble of {ens['n']} (perturbation {ens['perturbation']:g} of the top pressure per node, "
           f"seed {ens['seed']}); stop: {', '.join(ens['stop_reasons'])}; wall time: {ens['wall_time_s']:.1f} s")
    yield "mu_M_first:  " + _fmt(st["mu_M_first"])
    yield "mu_M_steady: " + _fmt(st["mu_M_steady"])
    yield (f"bulk slips: mean {st['n_slip_events']['mean']:.3g} (range {st['n_slip_events']['min']:g}–"
           f"{st['n_slip_events']['max']:g}); first peak at t = {st['t_at_mu_M_first']['mean']:.4f} "
           f"± {st['t_at_mu_M_first']['std']:.2e} (std)")
    lp = st["ell_max_precursor_first"]
    if lp["n"]:
        yield (f"longest precursor before the first bulk slip: {lp['min']:.4g}–{lp['max']:.4g} "
               f"({lp['n']} of {ens['n']} members had one)")
    if not quiet:
        for m in ens["members"]:
            yield (f"  member {m['member']:3d} (seed {m['seed']}): mu_M_first = {m['mu_M_first']:.8f}, "
                   f"mu_M_steady = {m['mu_M_steady']:.8f}, bulk slips {m['n_slip_events']}, "
                   f"t_peak = {m['t_at_mu_M_first']:.4f}")


def block_command(config: ConfigArg, set_: SetOpt = None, out: OutOpt = None, force: ForceOpt = False,
                  quiet: QuietOpt = False, ensemble: EnsembleOpt = None, perturbation: PerturbationOpt = None,
                  seed: SeedOpt = None, jobs: JobsOpt = None):
    """Run the 2D viscoelastic block with local Amontons friction and write a run folder
    (with ``--ensemble N``: N perturbed copies and their statistics)."""
    if ensemble is None:
        if perturbation is not None or seed is not None or jobs is not None:
            fail("error: --perturbation, --seed and --jobs apply only to an ensemble; give --ensemble N "
                 "(1 <= N <= 10000)")
        return _single_command(config, set_, out, force, quiet)
    from ..schema import ConfigError
    from .config import load_config
    from .run import CLI_NAMES, DEFAULT_PERTURBATION, check_ensemble, simulate_ensemble
    eps = DEFAULT_PERTURBATION if perturbation is None else perturbation
    seed = 0 if seed is None else seed
    try:
        check_ensemble(ensemble, eps, seed, names=CLI_NAMES)
    except ConfigError as e:
        fail(f"error: {e}")
    jobs = 1 if jobs is None else jobs
    if jobs < 1:
        fail(f"error: --jobs = {jobs!r} is out of range; allowed: an integer >= 1")
    cfg = load_or_exit(load_config, config, set_)
    for line in _preamble(cfg):
        typer.echo(line)
    ens = run_or_exit(simulate_ensemble, cfg, ensemble, run_folder(cfg, config, out), perturbation=eps, seed=seed,
                      force=force, progress=not quiet, jobs=jobs, stops=_stops())
    typer.echo(f"run folder: {ens['run_dir']} (ensemble.json, ensemble.csv, member_000/ ...)")
    for line in _ensemble_report(ens, quiet):
        typer.echo(line)
    if cfg.solver.accuracy == "survey":
        from .accuracy import survey_bias
        typer.echo("accuracy: survey; " + survey_bias(cfg.mesh.element_size))
    return ens
