"""Run the 3D block: operators, the implicit integrator, the observables and the run folder.

>>> from frictionfem.block3d.config import load_config
>>> from frictionfem.block3d.run import simulate
>>> cfg = load_config("models/iwashita2023_3d.toml", [])
>>> res = simulate(cfg, out="runs/iwashita2023_3d")     # doctest: +SKIP
>>> res.summary["mu_M_first"]                           # doctest: +SKIP

Stages as in 2D: P_ext ramped on over ``loading.preload_time`` and held as long again, then
the rod pushes with a velocity ramped from 0 to V over ``loading.ramp_time``; the run stops
after ``loading.n_slip_events`` bulk slips have ended, in steady sliding, at ``loading.U_max``
or at ``solver.max_steps``.

Observables
-----------
ratio, unstuck node, base state, slipped area A (and its x- and y-extent), slip and slip rate,
bulk slip, μ_M per cycle, precursor episodes, the critical area A_c and the energy budget are
defined in :mod:`frictionfem.block3d.observables` (:class:`~frictionfem.block3d.observables.Observer3D`
reads each accepted step); this module runs the steps and writes the run folder (with
:mod:`frictionfem.block3d.plots` and :mod:`frictionfem.io`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..block.accuracy import record as accuracy_record
from ..block.run import open_run, run_steps, snapshot_due, update_bar, write_history
from ..result import Result
# Observer3D, HISTORY_COLUMNS and SLIP_THRESHOLD live in .observables; imported here for the callers
# that take them from this module
from .observables import HISTORY_COLUMNS, SLIP_THRESHOLD, Observer3D  # noqa: F401
from .operators import build_operators
from .steppers import ImplicitStepper3D, Loading

__all__ = ["simulate"]


def _writer(run_dir):
    """The run's VTK series: the package's writer, with hexahedra; a snapshot at a repeated time is skipped."""
    from ..io.vtk import PVDWriter
    return PVDWriter(run_dir, name="fields", on_repeat="skip")


def _fields(ops, obs, s) -> dict:
    """The point fields of a snapshot: displacement, velocity and, on the friction nodes, the solver's
    sets (``base_stuck``, ``base_slipping``: 1 or 0; −1 elsewhere), the observer's ``base_state``
    (0 stuck, 1 slipping, 2 lifted; −1 elsewhere), ``slip`` and ``slip_rate`` (magnitudes; NaN elsewhere)."""
    nn = ops.mesh.p.shape[1]
    stuck = -np.ones(nn, dtype=np.int8)
    slipping = -np.ones(nn, dtype=np.int8)
    stuck[ops.base_nodes] = (s.state == 0).astype(np.int8)
    slipping[ops.base_nodes] = (s.state == 1).astype(np.int8)
    b = obs.base_fields(s)
    state = -np.ones(nn, dtype=np.int8)
    state[ops.base_nodes] = b["state"]
    slip = np.full(nn, np.nan)
    slip[ops.base_nodes] = b["slip"]
    rate = np.full(nn, np.nan)
    rate[ops.base_nodes] = b["slip_rate"]
    return {"displacement": ops.nodal(s.u), "velocity": ops.nodal(s.v), "base_stuck": stuck,
            "base_slipping": slipping, "base_state": state, "slip": slip, "slip_rate": rate}


def simulate(config, out=None, force: bool = False, progress: bool = False) -> Result:
    """Run the 3D block described by a validated :class:`frictionfem.block3d.config.Config`.

    Parameters
    ----------
    config : Config
        from :func:`frictionfem.block3d.config.load_config` or ``validate``.
    out : path or None
        run folder (refused if it exists and is not empty, unless ``force``); None writes nothing.
    force : bool
        write into an existing non-empty run folder.
    progress : bool
        show a progress bar (tqdm) of the bulk slips with t, U, F_T/F_N and Δt.

    Returns
    -------
    Result
        ``summary`` (``mu_M`` per cycle, ``mu_M_first``, ``F_N``, ``A_c``, ``A_c_quasi_static``,
        ``precursors``, ``events``, ``energy``, ``max_force_residual``, ``accuracy``, ``n_steps``,
        ``ndof``, ``wall_time_s``, ``stop_reason``, ``t_first_bulk_s`` the wall time to the first bulk
        slip, ...), ``history`` (:data:`~frictionfem.block3d.observables.HISTORY_COLUMNS`), ``run_dir``;
        and two attributes: ``precursors`` (the catalogue as columns,
        :data:`~frictionfem.block3d.observables.PRECURSOR_COLUMNS`) and ``base_maps`` (the base at the
        start and the end of every bulk slip, :meth:`~frictionfem.block3d.observables.Observer3D.base_maps`).

    Raises
    ------
    frictionfem.io.rundir.RunDirExists, frictionfem.block.interface.TensileContact, frictionfem.block.interface.InterfaceNotConverged
        as :func:`frictionfem.block.run.simulate` does: for a non-empty ``out`` without ``force``, a
        tensile base pressure under ``friction.contact = "bilateral"``, a base solve that fails at the
        smallest step.
    """
    cfg = config
    run_dir, writer = open_run(cfg, out, force, _writer)
    wall0 = time.perf_counter()
    ops = build_operators(cfg)
    t_assembly = time.perf_counter() - wall0
    ld = Loading.from_config(cfg)
    stepper = ImplicitStepper3D(ops, cfg, ld)
    obs = Observer3D(ops, cfg, ld.t_push)
    cells = ops.cells if writer is not None else None
    clock = {"next_snap": 0.0, "t_first": math.nan, "t_out": 0.0}
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=cfg.loading.n_slip_events, unit="event", desc="bulk slips", dynamic_ncols=True,
                   mininterval=0.5)

    def on_step(s):
        if "bulk_start" in obs.new_events and not math.isfinite(clock["t_first"]):
            clock["t_first"] = time.perf_counter() - wall0
        if writer is not None:
            t1 = time.perf_counter()
            due, clock["next_snap"] = snapshot_due(s.t, clock["next_snap"], cfg.output.vtk_interval, obs.new_events)
            if due:
                writer.write(s.t, ops.points, cells, _fields(ops, obs, s))
            clock["t_out"] += time.perf_counter() - t1
        if bar is not None:
            update_bar(bar, obs, s)

    # the steady-sliding rule measures the loading from U = 0 (this observer keeps no cycle starts)
    try:
        last, stop_reason, t_obs = run_steps(stepper, obs, cfg, on_step)
    finally:
        if bar is not None:
            bar.close()
    summary = obs.summary()
    summary.update({
        "energy": obs.energy(last.u, last.v) if last is not None else {},
        "wall_time_s": time.perf_counter() - wall0, "t_first_bulk_s": clock["t_first"], "stop_reason": stop_reason,
        "t_end": last.t if last else 0.0, "U_end": last.U if last else 0.0, "ndof": ops.ndof,
        "n_base_nodes": ops.n_base_nodes, "mesh": {"nx": ops.nx, "ny": ops.ny, "nz": ops.nz},
        "n_factorisations": stepper.n_factorisations, "rejected_steps": dict(stepper.rejections),
        "accuracy": accuracy_record(cfg, stepper.cfg),
    })
    timing = dict(stepper.timing)
    timing.update({"assembly": t_assembly, "observables": t_obs, "output": clock["t_out"]})
    summary["timing_s"] = timing
    res = Result(config=cfg, summary=summary, history=obs.history(), interface={}, run_dir=run_dir, timing=timing)
    res.precursors = obs.precursor_table()
    res.base_maps = obs.base_maps()
    if run_dir is not None:
        t1 = time.perf_counter()
        _write_run(res, run_dir, timing, t1)
    return res


def _write_run(res: Result, run_dir: Path, timing: dict, t_start: float) -> None:
    """history.csv and plots/ratio_vs_U.png (:func:`frictionfem.block.run.write_history`), precursors.csv,
    base_maps.npz, the other plots (:func:`frictionfem.block3d.plots.plot_run`) and, last, summary.json
    (with the time spent writing added to ``timing_s["output"]``)."""
    from ..io import rundir
    cfg = res.config
    g = cfg.geometry
    title = f"3D: L={g.L:g}, W={g.W:g}, H={g.H:g}, P_ext={cfg.loading.P_ext:g}"
    pdir = write_history(res, run_dir, title)
    rundir.write_csv_atomic(run_dir / "precursors.csv", res.precursors)
    rundir.save_npz_atomic(run_dir / "base_maps.npz", **res.base_maps)
    if pdir is not None:
        from . import plots
        plots.plot_run(pdir, res, title)
    timing["output"] += time.perf_counter() - t_start
    rundir.finish_run(run_dir, res.summary)
