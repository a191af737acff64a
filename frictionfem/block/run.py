"""Run the 2D block: wires operators, integrator, observables and writers; returns a Result.

>>> from frictionfem import load_config, simulate
>>> cfg = load_config("models/otsuki2013_2d.toml", ["loading.P_ext=0.004"])
>>> res = simulate(cfg, out="runs/p4")          # doctest: +SKIP
>>> res.summary["mu_M_first"]                    # doctest: +SKIP

Stages: (1) P_ext is ramped on smoothly over ``loading.preload_time`` and held for as long
again so that the block relaxes to static equilibrium (with friction active at the base);
(2) the rod pushes with a velocity ramped smoothly from 0 to V over ``loading.ramp_time``;
the run stops after ``loading.n_slip_events`` bulk-sliding events have ended, or when the
rod displacement reaches ``loading.U_max``.
"""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path

import numpy as np

from ..result import Result
from .accuracy import record as accuracy_record, resolve as resolve_accuracy
from .observables import Observer
from .operators import build_operators, stresses
from .steppers import ExplicitStepper, ImplicitStepper, Loading


class WaveWarning(UserWarning):
    """The start-up stress wave is not small against the frictional strength."""


#: the per-event front entries of summary.json (fronts.json holds every entry)
FRONT_SUMMARY_KEYS = ("kind", "index", "cycle", "nucleation_x", "nucleation_t", "direction", "mean_speed",
                      "max_speed", "class")

def wave_ratio(cfg) -> float:
    """ρ c_p V_eff / (μ_S P_ext): amplitude of the start-up stress wave against the strength.

    An abrupt start sends a wave of amplitude ρ·c_p·V; a smooth velocity ramp over
    ``ramp_time`` longer than the transit time L/c_p reduces it to ≈ ρ c_p V (L/c_p)/ramp_time."""
    from .operators import elastic_lame
    lam, mu = elastic_lame(cfg.material.E, cfg.material.nu, cfg.material.plane)
    cp = math.sqrt((lam + 2 * mu) / cfg.material.rho)
    transit = cfg.geometry.L / cp
    red = 1.0 if cfg.loading.ramp_time <= transit else transit / cfg.loading.ramp_time
    return cfg.material.rho * cp * cfg.loading.V * red / (cfg.friction.mu_S * cfg.loading.P_ext)


def check_wave(cfg) -> None:
    """Check the start-up stress wave against the frictional strength (``loading.wave_check``).

    Parameters
    ----------
    cfg : Config
        a validated block config.

    Raises
    ------
    ConfigError
        when ``loading.wave_check = "error"`` and :func:`wave_ratio` exceeds 0.1.

    Warns
    -----
    WaveWarning
        when ``loading.wave_check = "warn"`` (the default) and :func:`wave_ratio` exceeds 0.1.
    """
    mode = cfg.loading.wave_check
    if mode == "off":
        return
    r = wave_ratio(cfg)
    if r > 0.1:
        msg = (f"the start-up stress wave (≈ ρ·c·V = {r:.2g} × μ_S·P_ext) is not small against the "
               "frictional strength: the whole base may unstick at once. Raise loading.ramp_time "
               "or lower loading.V (loading.wave_check = 'off' silences this).")
        if mode == "error":
            from ..schema import ConfigError
            raise ConfigError("loading.ramp_time: " + msg)
        warnings.warn(msg, WaveWarning, stacklevel=3)


def _snapshot_fields(ops, cfg, s):
    st = stresses(ops, s.u, s.v, cfg)
    nn = ops.mesh.p.shape[1]
    base_state = -np.ones(nn, dtype=np.int8)
    node_of_xdof = np.empty(ops.ndof, dtype=int)
    node_of_xdof[ops.x_dofs] = np.arange(nn)
    base_nodes = node_of_xdof[ops.base_x]
    base_state[base_nodes] = (s.state == 0).astype(np.int8)
    disp = ops.nodal(s.u)
    rel = disp.copy()
    rel[:, 0] -= float(np.mean(s.u[ops.base_x]))   # without the rigid slide: warp this to see strain
    return {
        "displacement": disp,
        "displacement_rel": rel,
        "velocity": ops.nodal(s.v),
        "sigma_xx": st["sxx"], "sigma_zz": st["szz"], "sigma_xz": st["sxz"],
        "von_mises": st["von_mises"],
        "base_stuck": base_state,
    }


def simulate(config, out=None, force: bool = False, progress: bool = False, perturbation=None) -> Result:
    """Run the block model described by a validated :class:`frictionfem.block.config.Config`.

    Parameters
    ----------
    config : Config
        from :func:`frictionfem.load_config` or :func:`frictionfem.validate`.
    out : path or None
        run folder to write (refused if it exists and is not empty, unless ``force``);
        ``None`` writes nothing.
    force : bool
        write into an existing non-empty run folder.
    progress : bool
        show a progress bar (tqdm) of bulk-slip events with t, U, F_T/F_N.
    perturbation : mapping or None
        ``{"eps": EPS, "seed": SEED}``: multiply the top load of every top node by
        (1 + EPS·ξ_i), ξ_i ~ N(0, 1) from ``numpy.random.default_rng(SEED)`` (:func:`perturb_top_load`;
        an ensemble member of :func:`simulate_ensemble`); recorded as ``summary["perturbation"]``.
        ``None`` (default): the uniform P_ext.

    Returns
    -------
    Result
        ``summary`` (``mu_M`` per cycle, ``mu_M_first``, ``mu_M_steady``, ``ell_c``, ``precursors``,
        ``events``, ``energy``, ``n_steps``, ``wall_time_s``, ``stop_reason``, …), ``history``
        (one value per recorded step: t, U, F_T, F_N, ratio = F_T/F_N, ell, …), ``interface`` (the
        base x–t arrays), ``run_dir``; plus ``fronts`` (the rupture fronts). Units: lengths in H,
        stresses in E, times in H√(ρ/E), forces per unit depth in E·H.

    Raises
    ------
    frictionfem.io.rundir.RunDirExists
        when ``out`` exists, is not empty and ``force`` is false.
    frictionfem.block.interface.TensileContact
        with ``friction.contact = "bilateral"``, when the base pressure turns tensile.
    frictionfem.block.interface.InterfaceNotConverged
        when the base solve fails at the smallest step size.
    ConfigError
        when ``loading.wave_check = "error"`` and the start-up wave is too strong (:func:`check_wave`).
    """
    user_cfg = config
    # the effective config: solver.accuracy's rule applied (frictionfem.block.accuracy); the run
    # folder keeps the config as given, which resolves to the same again
    cfg = resolve_accuracy(user_cfg)
    check_wave(cfg)
    run_dir, writer = _open_run(user_cfg, out, force)
    wall0 = time.perf_counter()
    ops = build_operators(cfg)
    pert = None
    if perturbation is not None:
        pert = perturb_top_load(ops, float(perturbation["eps"]), int(perturbation["seed"]))
    t_assembly = time.perf_counter() - wall0
    ld = Loading.from_config(cfg)
    if cfg.solver.integrator == "implicit":
        stepper = ImplicitStepper(ops, cfg, ld)
    else:
        stepper = ExplicitStepper(ops, cfg, ld)
    # explicit steps are tiny: the stepper reports chunks of ~0.05 time units, and what the
    # observables need from inside a chunk (peak F_T, slipped nodes) comes with each report
    obs = Observer(ops, cfg, ld.t_push)
    last, stop_reason, t_obs, t_out = _run_steps(stepper, obs, ops, cfg, writer, progress)
    summary = _run_summary(obs, stepper, ops, cfg, last, stop_reason, time.perf_counter() - wall0, pert)
    timing = dict(getattr(stepper, "timing", {}))
    timing.update({"assembly": t_assembly, "observables": t_obs, "output": t_out})
    summary["timing_s"] = timing
    summary["accuracy"] = accuracy_record(user_cfg, cfg)
    hist, iface = obs.arrays()
    fronts = obs.fronts()                  # rupture fronts per event: fronts.json, fronts.csv
    summary["fronts"] = {"wave_speeds": fronts["summary"]["wave_speeds"],
                         "events": [{k: ev.get(k) for k in FRONT_SUMMARY_KEYS} for ev in fronts["summary"]["events"]]}
    res = Result(config=user_cfg, summary=summary, history=hist, interface=iface, run_dir=run_dir, timing=timing)
    res.fronts = fronts                    # per event: switch times, speeds, τ/p profiles
    if run_dir is not None:
        write_run(res, run_dir)
    return res


def open_run(cfg, out, force: bool, make_writer):
    """Start the run folder of a block run (2D or 3D): config.toml written here.

    Parameters
    ----------
    cfg : Config
        the validated configuration (its ``output.vtk`` decides on the writer).
    out : path or None
        the run folder; None writes nothing.
    force : bool
        write into an existing non-empty folder.
    make_writer : callable
        ``make_writer(run_dir)`` → the VTK snapshot writer.

    Returns
    -------
    tuple
        (run folder, VTK writer): both None when ``out`` is None; the writer None without ``output.vtk``.
    """
    if out is None:
        return None, None
    from ..io import rundir
    run_dir = rundir.start_run(out, cfg.to_toml(), force=force)
    return run_dir, (make_writer(run_dir) if cfg.output.vtk else None)


def _open_run(cfg, out, force: bool):
    """(run folder, VTK writer) of a 2D run (:func:`open_run` with the zlib or uncompressed PVD writer)."""
    def writer(run_dir):
        from ..io.vtk import PVDWriter
        return PVDWriter(run_dir, name="fields",
                         compression=None if cfg.output.vtk_compression == "none" else "zlib")
    return open_run(cfg, out, force, writer)


def snapshot_due(t: float, next_snap: float, interval: float, new_events) -> tuple[bool, float]:
    """Whether a VTK snapshot is due at time ``t`` (every ``interval``, and at every event) and the
    time of the next regular one.

    Parameters
    ----------
    t, next_snap, interval : float
        the step's time, the next regular snapshot time, ``output.vtk_interval``.
    new_events : list
        the events the step started or ended (a snapshot is taken at each).

    Returns
    -------
    tuple
        (due, next regular snapshot time).
    """
    if not (t >= next_snap or new_events):
        return False, next_snap
    if t >= next_snap:
        next_snap = (math.floor(t / interval) + 1) * interval
    return True, next_snap


def run_steps(stepper, obs, cfg, on_step=None, cycle_start_U=None):
    """Take a block stepper's steps, each observed and then handed to ``on_step``, until
    :func:`stop_reason` says stop; BLAS threads are held at ``solver.blas_threads`` meanwhile (the
    dense products of a step are small BLAS calls: threads only add synchronisation, measured 2×
    slower with two).

    Parameters
    ----------
    stepper : object
        with ``run()``, a generator of accepted steps.
    obs : object
        the observer (``observe(s)``, ``n_events``, ``events``, ``in_event``).
    cfg : Config
        the configuration.
    on_step : callable, optional
        ``on_step(s)`` after each observed step (snapshots, progress).
    cycle_start_U : callable, optional
        passed on to :func:`stop_reason`.

    Returns
    -------
    tuple
        (last state, stop reason, seconds spent observing).
    """
    from threadpoolctl import threadpool_limits
    reason, last, t_obs = "max_steps", None, 0.0
    limiter = threadpool_limits(limits=cfg.solver.blas_threads, user_api="blas")
    try:
        for s in stepper.run():
            last = s
            t0 = time.perf_counter()
            obs.observe(s)
            t_obs += time.perf_counter() - t0
            if on_step is not None:
                on_step(s)
            why = stop_reason(obs, s, cfg, cycle_start_U)
            if why is not None:
                reason = why
                break
    finally:
        limiter.restore_original_limits()
    return last, reason, t_obs


def _run_steps(stepper, obs, ops, cfg, writer, progress: bool):
    """Take the stepper's steps (:func:`run_steps`), each observed and written as a VTK snapshot when
    due.  Returns (last state, stop reason, seconds observing, seconds writing)."""
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=cfg.loading.n_slip_events, unit="event", desc="bulk slips", dynamic_ncols=True,
                   mininterval=0.5)
    clock = {"next_snap": 0.0, "t_out": 0.0}

    def on_step(s):
        t1 = time.perf_counter()
        if writer is not None:
            due, clock["next_snap"] = snapshot_due(s.t, clock["next_snap"], cfg.output.vtk_interval, obs.new_events)
            if due:
                writer.write(s.t, ops.points, ops.cells, point_data=_snapshot_fields(ops, cfg, s))
        clock["t_out"] += time.perf_counter() - t1
        if bar is not None:
            update_bar(bar, obs, s)

    try:
        last, reason, t_obs = run_steps(stepper, obs, cfg, on_step, _cycle_start_U)
    finally:
        if bar is not None:
            bar.close()
    return last, reason, t_obs, clock["t_out"]


def update_bar(bar, obs, s) -> None:
    """Advance a run's progress bar (tqdm, one tick per bulk slip ended) and show t, U, F_T/F_N and Δt
    every 25 steps and at every event."""
    if "bulk_end" in obs.new_events:
        bar.update(1)
    if s.step % 25 == 0 or obs.new_events:
        bar.set_postfix_str(f"t={s.t:.1f} U={s.U:.3e} F_T/F_N={s.F_T / obs.F_N:.3f} dt={s.dt:.1e}")


def _cycle_start_U(obs) -> float:
    return obs.cycles[-1].start_U


def stop_reason(obs, s, cfg, cycle_start_U=None):
    """Why a block run stops after the state ``s``, or None to go on.

    Parameters
    ----------
    obs : object
        the observer (``n_events``: bulk slips ended; ``events``: those started; ``in_event``).
    s : StepState
        the last accepted step.
    cfg : Config
        the configuration (``loading.n_slip_events``, ``loading.U_max``, ``solver.max_steps``).
    cycle_start_U : callable, optional
        ``cycle_start_U(obs)``: the rod displacement at the start of the current loading cycle; None
        measures the loading from U = 0.

    Returns
    -------
    str or None
        "n_slip_events" (enough bulk slips ended), "steady_sliding" (the last wanted bulk slip has
        lasted, in rod travel, as long as the loading that led to it), "U_max", "max_steps", or None.
    """
    n_target = cfg.loading.n_slip_events
    if obs.n_events >= n_target:
        return "n_slip_events"
    if len(obs.events) >= n_target and obs.in_event:
        # the last wanted bulk slip has not re-stuck: once it has lasted as long (in
        # rod travel) as the loading that led to it, call it steady sliding
        ev = obs.events[-1]
        cyc_U0 = cycle_start_U(obs) if cycle_start_U is not None else 0.0
        if s.U - ev["start_U"] >= max(ev["start_U"] - cyc_U0, 1e-12):
            return "steady_sliding"
    if s.U >= cfg.loading.U_max:
        return "U_max"
    if s.step >= cfg.solver.max_steps:
        return "max_steps"
    return None


def _run_summary(obs, stepper, ops, cfg, last, stop_reason: str, wall: float, pert) -> dict:
    """The observer's summary and the run's facts: energy budget, steps, wall time, stop reason, end
    state, mesh, perturbation, and the stepper's counts."""
    summary = obs.summary()
    summary.update({
        "energy": obs.energy(last.u, last.v) if last is not None else {},
        "n_steps": obs.n_steps,
        "wall_time_s": wall,
        "integrator": cfg.solver.integrator,
        "stop_reason": stop_reason,
        "t_end": last.t if last else 0.0,
        "U_end": last.U if last else 0.0,
        "ndof": ops.ndof,
        "n_base_nodes": int(ops.base_x.size),
        "mesh": {"nx": ops.nx, "nz": ops.nz},
    })
    if pert is not None:
        summary["perturbation"] = pert
    if cfg.solver.integrator == "implicit":
        summary["n_factorisations"] = stepper.n_factorisations
        summary["rejected_steps"] = dict(stepper.rejections)
    else:
        summary["dt"] = stepper.dt
        summary["n_substeps"] = stepper.n_substeps
    return summary


def write_history(res: Result, run_dir: Path, title: str):
    """history.csv and, with ``output.plots``, plots/ratio_vs_U.png (F_T/F_N against U during the
    push, the peaks μ_M marked): what every block run folder holds.

    Parameters
    ----------
    res : Result
        the run's result (``history`` with U and ratio; ``summary`` with U_at_mu_M and mu_M).
    run_dir : pathlib.Path
        the run folder.
    title : str
        the plot title.

    Returns
    -------
    pathlib.Path or None
        the plots folder, None without ``output.plots``.
    """
    from ..io import rundir
    cfg = res.config
    rundir.write_csv_atomic(run_dir / "history.csv", res.history)
    if not cfg.output.plots:
        return None
    from ..io import plots
    pdir = run_dir / "plots"
    pdir.mkdir(exist_ok=True)
    h, sm = res.history, res.summary
    push = h["U"] > 0
    plots.plot_ratio_vs_U(pdir / "ratio_vs_U.png", h["U"][push], h["ratio"][push], sm["U_at_mu_M"], sm["mu_M"],
                          mu_S=cfg.friction.mu_S, mu_K=cfg.friction.mu_K, title=title,
                          xlabel="rod displacement $U/H$", ylabel="$F_T/F_N$")
    return pdir


def write_run(res: Result, run_dir: Path) -> None:
    """Write history.csv, interface.npz, plots/ and (last, as the completion mark) summary.json."""
    from ..io import rundir
    cfg = res.config
    title = f"L={cfg.geometry.L:g}, H={cfg.geometry.H:g}, P_ext={cfg.loading.P_ext:g}"
    pdir = write_history(res, run_dir, title)
    rundir.save_npz_atomic(run_dir / "interface.npz", **res.interface)
    if pdir is not None:
        from ..io import plots
        h, fi, sm = res.history, res.interface, res.summary
        push = h["U"] > 0
        pr = [p["ratio"] for p in sm["precursors"]]
        pl = [p["length"] / cfg.geometry.L for p in sm["precursors"]]
        ell_c = [e / cfg.geometry.L for e in sm["ell_c"] if e == e]
        # one line per loading phase: break it during bulk slips
        ell_plot = np.where(h["in_event"] > 0, np.nan, h["ell"] / cfg.geometry.L)
        plots.plot_front(pdir / "front_vs_ratio.png", h["ratio"][push], ell_plot[push],
                         pr, pl, ell_c, title=title, xlabel="$F_T/F_N$", ylabel=r"precursor front $\ell/L$")
        tp = fi["t"] > (2.0 * cfg.loading.preload_time)
        if tp.sum() >= 2:
            plots.plot_xt(pdir / "slip_rate_xt.png", fi["x"], fi["t"][tp], np.abs(fi["slip_rate"][tp]),
                          label="|slip rate|", unit=r"$\sqrt{E/\rho}$", xlabel="$x/H$",
                          tlabel=r"$t$ ($H\sqrt{\rho/E}$)", title=title)
        e = res.history
        plots.plot_series(pdir / "energy.png", e["t"], {
            "work in": e["work_in"], "elastic": e["elastic"], "kinetic": e["kinetic"],
            "viscous": e["viscous"], "friction": e["friction"], "numerical": e["numerical"],
            "residual": e["work_in"] - e["elastic"] - e["kinetic"] - e["viscous"] - e["friction"] - e["numerical"]},
            xlabel=r"$t$ ($H\sqrt{\rho/E}$)", ylabel="energy per unit depth ($EH^2$)", title=title)
    fronts = getattr(res, "fronts", None)
    if fronts is not None:
        rundir.write_json_atomic(run_dir / "fronts.json", fronts["summary"])
        rundir.write_csv_atomic(run_dir / "fronts.csv", fronts["rows"])
        if cfg.output.plots:
            from ..io import front_plots
            front_plots.plot_run_fronts(run_dir / "plots", res)
    rundir.finish_run(run_dir, res.summary)


# ---------------------------------------------------------------------------
# ensembles: N copies of one run with tiny seeded perturbations of the top load
# ---------------------------------------------------------------------------

#: what an ensemble member perturbs (written into ensemble.json and each member's summary.json)
PERTURBED = ("the top pressure per node, relative: f_top_i -> f_top_i (1 + eps xi_i), xi_i ~ N(0, 1) from "
             "numpy.random.default_rng(seed + member), one xi per top node")
#: largest ensemble size accepted, and the perturbation range [0, PERTURBATION_MAX)
ENSEMBLE_MAX = 10000
PERTURBATION_MAX = 1e-2
DEFAULT_PERTURBATION = 1e-6
#: per-member values of ensemble.json / ensemble.csv whose mean, std, sem, min, max are reported
ENSEMBLE_QUANTITIES = ("mu_M_first", "mu_M_steady", "mu_M_steady_stderr", "n_slip_events", "n_precursors",
                       "t_at_mu_M_first", "U_at_mu_M_first", "ell_max_precursor_first", "ell_last_precursor_first",
                       "ell_c_first", "ell_c_two_line_first")
#: the option names of the CLI and of a sweep file, for the messages of :func:`check_ensemble`
CLI_NAMES = ("--ensemble", "--perturbation", "--seed")
SWEEP_NAMES = ("ensemble", "perturbation", "ensemble_seed")


def check_ensemble(n, perturbation=DEFAULT_PERTURBATION, seed=0, names=CLI_NAMES) -> None:
    """Refuse a bad ensemble size, perturbation or seed before anything runs.

    Raises
    ------
    ConfigError
        naming the option (``names``: the words used for size, perturbation and seed) and its
        allowed range: 1 <= N <= ENSEMBLE_MAX (an integer), 0 <= EPS < PERTURBATION_MAX, seed an
        integer >= 0.
    """
    from ..schema import ConfigError
    n_name, e_name, s_name = names
    problems = []
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= ENSEMBLE_MAX:
        problems.append(f"{n_name} = {n!r} is out of range; allowed: an integer 1 <= {n_name} <= {ENSEMBLE_MAX}")
    ok = isinstance(perturbation, (int, float, np.floating, np.integer)) and not isinstance(perturbation, bool)
    if not ok or not math.isfinite(float(perturbation)) or not 0.0 <= float(perturbation) < PERTURBATION_MAX:
        problems.append(f"{e_name} = {perturbation!r} is out of range; allowed: 0 <= {e_name} < "
                        f"{PERTURBATION_MAX:g} (a relative perturbation of the top pressure per node)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        problems.append(f"{s_name} = {seed!r} is out of range; allowed: an integer >= 0")
    if problems:
        raise ConfigError.from_problems(problems)


def perturb_top_load(ops, eps: float, seed: int) -> dict:
    """Multiply the top load of every top node by (1 + eps·ξ_i), ξ_i ~ N(0, 1) from
    ``numpy.random.default_rng(seed)``, in place (``ops.f_top``, before a stepper is built).

    Only the top nodes carry a load (one z-component each), so there is one ξ per top node, in DOF
    order. ``eps = 0`` leaves ``f_top`` bit-identical. Returns what ``summary["perturbation"]`` records:
    eps, seed, the number of nodes, the relative change of the total top load and the description.
    """
    f = np.array(ops.f_top, dtype=float, copy=True)
    top = np.flatnonzero(f)
    xi = np.random.default_rng(seed).standard_normal(top.size)
    total0 = float(f.sum())
    f[top] *= 1.0 + eps * xi
    ops.f_top = f
    return {"eps": eps, "seed": seed, "n_nodes": int(top.size), "what": PERTURBED,
            "total_load_change_rel": float(f.sum() / total0 - 1.0) if total0 else 0.0}


def member_values(summary: dict) -> dict:
    """The per-member values of an ensemble (:data:`ENSEMBLE_QUANTITIES`) from a run's summary.

    ``t_at_mu_M_first`` / ``U_at_mu_M_first``: time and rod displacement of the first peak;
    ``ell_max_precursor_first`` / ``ell_last_precursor_first``: length of the longest / the last
    arrested precursor before the first bulk slip (NaN if none): whether the long precursor arrests
    just short of L or runs through decides on which branch μ_M_first lands near a threshold;
    ``ell_c_first`` / ``ell_c_two_line_first``: the first cycle's front lengths.
    """
    def first(key):
        v = summary.get(key) or []
        return _num(v[0]) if v else math.nan
    pre0 = [p for p in (summary.get("precursors") or []) if p.get("cycle", 0) == 0]
    return {"mu_M_first": _num(summary.get("mu_M_first")), "mu_M_steady": _num(summary.get("mu_M_steady")),
            "mu_M_steady_stderr": _num(summary.get("mu_M_steady_stderr")),
            "n_slip_events": int(summary.get("n_slip_events", 0)),
            "n_precursors": len(summary.get("precursors") or []),
            "t_at_mu_M_first": first("t_at_mu_M"), "U_at_mu_M_first": first("U_at_mu_M"),
            "ell_max_precursor_first": max(_num(p.get("length")) for p in pre0) if pre0 else math.nan,
            "ell_last_precursor_first": _num(pre0[-1].get("length")) if pre0 else math.nan,
            "ell_c_first": first("ell_c"), "ell_c_two_line_first": first("ell_c_two_line")}


def _num(x) -> float:
    try:
        return float(x) if x is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


def ensemble_stats(values) -> dict:
    """n (finite values), mean, std (ddof = 1), sem = std/√n, min, max of the finite values; std and
    sem are NaN below two values, everything NaN without any."""
    a = np.array([v for v in (_num(x) for x in values) if math.isfinite(v)], dtype=float)
    n = int(a.size)
    if n == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "sem": math.nan, "min": math.nan, "max": math.nan}
    std = float(np.std(a, ddof=1)) if n > 1 else math.nan
    return {"n": n, "mean": float(np.mean(a)), "std": std, "sem": std / math.sqrt(n) if n > 1 else math.nan,
            "min": float(a.min()), "max": float(a.max())}


def _member_record(i: int, seed: int, summary: dict, run_dir) -> dict:
    return {"member": i, "seed": seed, **member_values(summary), "stop_reason": summary.get("stop_reason", ""),
            "wall_time_s": _num(summary.get("wall_time_s")), "run_dir": str(run_dir) if run_dir else ""}


def member_dir(out, i: int) -> Path:
    """The run folder of ensemble member ``i`` under the ensemble folder ``out``: ``out/member_000`` …"""
    return Path(out) / f"member_{i:03d}"


def _reusable_member(rd: Path, cfg_toml: str, eps: float, seed: int):
    """A finished member folder of the same config and perturbation (resume), else None."""
    import json
    try:
        if (rd / "config.toml").read_text(encoding="utf-8") != cfg_toml:
            return None
        s = json.loads((rd / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    p = s.get("perturbation") or {}
    return s if p.get("eps") == eps and p.get("seed") == seed else None


def _run_member(cfg_toml: str, eps: float, seed: int, out):
    """One member from the resolved TOML (picklable for joblib): its summary."""
    import tomllib
    from .config import validate
    cfg = validate(tomllib.loads(cfg_toml))
    return simulate(cfg, out=out, force=True, progress=False, perturbation={"eps": eps, "seed": seed}).summary


def simulate_ensemble(config, n: int, out=None, perturbation: float = DEFAULT_PERTURBATION, seed: int = 0,
                      force: bool = False, progress: bool = False, resume: bool = False, jobs: int = 1) -> dict:
    """Run ``n`` copies of a block model, member ``i`` with its top load perturbed by
    :func:`perturb_top_load` (``eps = perturbation``, seed ``seed + i``), and their statistics.

    Parameters
    ----------
    config : Config
        a validated block config.
    n : int
        ensemble size, 1 <= n <= ENSEMBLE_MAX.
    out : path or None
        ensemble folder: ``config.toml`` (the resolved config), ``member_000/`` … (each a normal run
        folder, summary.json last), ``ensemble.csv`` (one row per member) and, last, ``ensemble.json``
        (members and statistics; its presence marks a finished ensemble). Refused if it exists and is
        not empty, unless ``force`` (clears it) or ``resume``. ``None`` writes nothing.
    perturbation : float
        relative perturbation EPS of the top pressure per node, 0 <= EPS < 1e-2 (0: n identical runs).
    seed : int
        member ``i`` draws its ξ from ``numpy.random.default_rng(seed + i)``.
    force : bool
        clear an existing non-empty ensemble folder.
    progress : bool
        a progress bar over the members.
    resume : bool
        keep an existing folder and reuse members whose run folder is finished with the same config
        and perturbation (what a sweep does); the others are (re)run.
    jobs : int
        members run in parallel (joblib processes); 1: one after the other.

    Returns
    -------
    dict
        what ``ensemble.json`` holds: ``n``, ``perturbation``, ``seed``, ``perturbed`` (what is
        perturbed), ``members`` (per member: ``member``, ``seed``, ``mu_M_first``, ``mu_M_steady``,
        ``n_slip_events``, ``t_at_mu_M_first``, …, ``stop_reason``, ``run_dir``) and ``stats``
        (per quantity of :data:`ENSEMBLE_QUANTITIES`: ``n``, ``mean``, ``std`` (ddof = 1), ``sem``
        = std/√n, ``min``, ``max``), ``wall_time_s``, ``run_dir``.

    Raises
    ------
    ConfigError
        for a bad ``n``, ``perturbation`` or ``seed`` (:func:`check_ensemble`), before anything runs.
    frictionfem.io.rundir.RunDirExists
        when ``out`` exists, is not empty and neither ``force`` nor ``resume`` is given.
    """
    from ..io import rundir
    from ..schema import ConfigError
    check_ensemble(n, perturbation, seed, names=("n", "perturbation", "seed"))
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"jobs = {jobs!r} is out of range; allowed: an integer >= 1")
    cfg = config
    check_wave(cfg)
    eps, n, seed = float(perturbation), int(n), int(seed)
    text = cfg.to_toml()
    run_dir = None
    if out is not None:
        if resume:
            run_dir = Path(out)
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "ensemble.json").unlink(missing_ok=True)
            rundir.write_text_atomic(run_dir / "config.toml", text)
        else:
            run_dir = rundir.start_run(out, text, force=force)
    t0 = time.perf_counter()
    records: dict[int, dict] = {}
    todo = []
    for i in range(n):
        rd = member_dir(run_dir, i) if run_dir is not None else None
        old = _reusable_member(rd, text, eps, seed + i) if (resume and rd is not None) else None
        if old is not None:
            records[i] = _member_record(i, seed + i, old, rd)
        else:
            todo.append(i)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n, initial=n - len(todo), unit="member", desc="ensemble", dynamic_ncols=True)

    def done(i, summary):
        records[i] = _member_record(i, seed + i, summary, member_dir(run_dir, i) if run_dir is not None else None)
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"member {i}: mu_M_first={records[i]['mu_M_first']:.6f}")

    try:
        if jobs == 1 or len(todo) <= 1:
            for i in todo:
                done(i, _run_member(text, eps, seed + i, member_dir(run_dir, i) if run_dir is not None else None))
        else:
            from joblib import Parallel, delayed

            def one(i):
                return i, _run_member(text, eps, seed + i, member_dir(run_dir, i) if run_dir is not None else None)
            for i, summ in Parallel(n_jobs=min(jobs, len(todo)), return_as="generator_unordered")(
                    delayed(one)(i) for i in todo):
                done(i, summ)
    finally:
        if bar is not None:
            bar.close()
    members = [records[i] for i in range(n)]
    ens = {"n": n, "perturbation": eps, "seed": seed, "perturbed": PERTURBED, "members": members,
           "stats": {q: ensemble_stats([m[q] for m in members]) for q in ENSEMBLE_QUANTITIES},
           "stop_reasons": sorted({m["stop_reason"] for m in members}),
           "wall_time_s": time.perf_counter() - t0, "run_dir": str(run_dir) if run_dir is not None else None}
    if run_dir is not None:
        cols = [k for k in members[0] if k != "run_dir"] + ["run_dir"]
        rundir.write_csv_atomic(run_dir / "ensemble.csv", {c: [m[c] for m in members] for c in cols})
        rundir.write_json_atomic(run_dir / "ensemble.json", ens)      # last: marks a finished ensemble
    return ens
