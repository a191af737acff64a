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

Observables (forces are totals, F_N = P_ext·L·W)
------------------------------------------------
ratio
    F_T/F_N, F_T the rod reaction.
unstuck node
    a base node lifted off, or slipping faster than :data:`SLIP_THRESHOLD` × V.  (A node can
    stay in the solver's slipping set while it creeps ever slower at its friction limit, e.g.
    the Poisson spreading of the base under the preload; it is not counted.)
slipped area A
    the summed tributary area of the unstuck base nodes; its x- and y-extent are the spans
    (max − min) of those nodes' coordinates (0 for none or one node).
bulk slip
    starts at the first step (after the push began) at which every friction node is unstuck;
    ends when fewer than half are.  Cycle k runs from the end of bulk slip k−1 (the start of
    the push for k = 0) to the end of bulk slip k; μ_M of a cycle is its largest F_T/F_N (as in
    2D, the bulk slip included: with a vector friction the base can start sliding while part of
    its friction still points across the push).
critical area A_c
    the slipped area at the last step before a bulk slip starts; ``A_c_quasi_static`` the slipped
    area at the last step before it at which the largest slip speed was at most
    min(v_c, 10 V) (the quasi-static precursor, as the 2D block's ℓ_c "last_quasi_static").
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..block.run import open_run, run_steps, snapshot_due, write_history
from ..result import Result
from .operators import build_operators
from .steppers import ImplicitStepper3D, Loading

__all__ = ["Observer3D", "simulate", "HISTORY_COLUMNS"]

#: a slipping node counts as unstuck above this fraction of the rod speed loading.V
SLIP_THRESHOLD = 0.1

#: the columns of history.csv
HISTORY_COLUMNS = ("step", "t", "dt", "U", "F_T", "F_N", "ratio", "A", "A_x_extent", "A_y_extent", "n_stuck",
                   "n_lifted", "max_slip_rate", "in_event", "cycle")


class Observer3D:
    """The observables of one 3D run (see the module docstring); reads each accepted step.

    Parameters
    ----------
    ops : frictionfem.block3d.operators.Block3DOperators
        the operators.
    cfg : frictionfem.block3d.config.Config
        the configuration.
    t_push : float
        start of the push.
    """

    def __init__(self, ops, cfg, t_push: float):
        self.ops, self.cfg, self.t_push = ops, cfg, t_push
        g = cfg.geometry
        self.F_N = cfg.loading.P_ext * g.L * g.W
        self.nb = ops.n_base_nodes
        self.every = cfg.output.history_every
        self.rows: list[tuple] = []
        self.in_event = False
        self.cycle = 0
        self.peak = [-math.inf]
        self.peak_U = [math.nan]
        self.events: list[dict] = []
        self.A_prev = 0.0
        self.A_qs = math.nan
        self.fast_rate = min(cfg.friction.v_c, 10.0 * cfg.loading.V)
        self.n_steps = 0
        self.new_events: list[str] = []
        self.v_threshold = SLIP_THRESHOLD * cfg.loading.V

    def unstuck(self, s) -> np.ndarray:
        """Per base node: lifted off, or slipping faster than the threshold (see the module docstring)."""
        d = self.ops.n_tangential
        vt = np.asarray(s.v_base).reshape(d, -1)
        speed = np.sqrt(np.sum(vt * vt, axis=0))
        return (s.state == 2) | ((s.state != 0) & (speed > self.v_threshold))

    @property
    def n_events(self) -> int:
        """Bulk slips that have ended."""
        return sum(1 for e in self.events if "end_t" in e)

    def slipped(self, un):
        """(A, x-extent, y-extent) of the nodes flagged in ``un`` (bool per base node)."""
        if not un.any():
            return 0.0, 0.0, 0.0
        xy = self.ops.base_xy[un]
        return float(self.ops.trib[un].sum()), float(np.ptp(xy[:, 0])), float(np.ptp(xy[:, 1]))

    def observe(self, s) -> None:
        """Take one accepted step ``s`` (a :class:`frictionfem.block.steppers.StepState`); afterwards
        ``new_events`` lists ``"bulk_start"`` / ``"bulk_end"`` if the step started or ended a bulk slip."""
        self.n_steps += 1
        self.new_events = []
        ratio = s.F_T / self.F_N
        un = self.unstuck(s)
        A, ax, ay = self.slipped(un)
        n_un = int(np.count_nonzero(un))
        pushing = s.t > self.t_push
        if pushing and ratio > self.peak[-1]:
            self.peak[-1], self.peak_U[-1] = ratio, s.U
        if pushing and not self.in_event and n_un == self.nb:
            self.in_event = True
            self.events.append({"start_t": s.t, "start_U": s.U, "A_c": self.A_prev, "A_c_quasi_static": self.A_qs,
                                "cycle": self.cycle})
            self.new_events.append("bulk_start")
        elif self.in_event and n_un < 0.5 * self.nb:
            self.in_event = False
            self.events[-1].update({"end_t": s.t, "end_U": s.U})
            self.cycle += 1
            self.A_qs = math.nan
            self.peak.append(-math.inf)
            self.peak_U.append(math.nan)
            self.new_events.append("bulk_end")
        self.A_prev = A
        d = self.ops.n_tangential
        vt = np.asarray(s.v_base).reshape(d, -1)
        vmax = float(np.max(np.sqrt(np.sum(vt * vt, axis=0)), initial=0.0))
        if not self.in_event and vmax <= self.fast_rate:
            self.A_qs = A
        if self.n_steps % self.every == 0 or self.new_events:
            self.rows.append((s.step, s.t, s.dt, s.U, s.F_T, self.F_N, ratio, A, ax, ay, self.nb - n_un,
                              int(np.count_nonzero(s.state == 2)), vmax, int(self.in_event), self.cycle))

    def history(self) -> dict:
        """The recorded rows as ``{column: numpy array}`` (:data:`HISTORY_COLUMNS`)."""
        cols = list(zip(*self.rows)) if self.rows else [[] for _ in HISTORY_COLUMNS]
        return {k: np.asarray(v) for k, v in zip(HISTORY_COLUMNS, cols)}

    def summary(self) -> dict:
        """μ_M per cycle (cycles whose bulk slip started), μ_M_first, F_N, A_c per bulk slip and A_c_first,
        the bulk slips (``n_slip_events`` started, ``n_slip_events_ended`` ended, as in 2D), the number of
        accepted steps."""
        for e in self.events:
            e["mu_M"], e["U_at_mu_M"] = self.peak[e["cycle"]], self.peak_U[e["cycle"]]
        mu_M = [e["mu_M"] for e in self.events]
        A_c = [e["A_c"] for e in self.events]
        return {"mu_M": mu_M, "mu_M_first": mu_M[0] if mu_M else math.nan,
                "U_at_mu_M": [e["U_at_mu_M"] for e in self.events], "F_N": self.F_N,
                "A_c": A_c, "A_c_first": A_c[0] if A_c else math.nan,
                "A_c_quasi_static": [e["A_c_quasi_static"] for e in self.events],
                "A_c_over_A": [a / (self.cfg.geometry.L * self.cfg.geometry.W) for a in A_c],
                "n_slip_events": len(self.events), "n_slip_events_ended": self.n_events, "events": self.events,
                "n_steps": self.n_steps}


def _writer(run_dir):
    """The run's VTK series: the package's writer, with hexahedra; a snapshot at a repeated time is skipped."""
    from ..io.vtk import PVDWriter
    return PVDWriter(run_dir, name="fields", on_repeat="skip")


def _fields(ops, s) -> dict:
    nn = ops.mesh.p.shape[1]
    stuck = -np.ones(nn, dtype=np.int8)
    slipping = -np.ones(nn, dtype=np.int8)
    stuck[ops.base_nodes] = (s.state == 0).astype(np.int8)
    slipping[ops.base_nodes] = (s.state == 1).astype(np.int8)
    return {"displacement": ops.nodal(s.u), "velocity": ops.nodal(s.v), "base_stuck": stuck,
            "base_slipping": slipping}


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
        print a line of progress at every bulk slip and every 500 steps.

    Returns
    -------
    Result
        ``summary`` (``mu_M`` per cycle, ``mu_M_first``, ``F_N``, ``A_c``, ``A_c_first``, ``n_steps``,
        ``ndof``, ``wall_time_s``, ``stop_reason``, ``t_first_bulk_s`` the wall time to the first bulk
        slip, ...), ``history`` (t, U, F_T, F_N, ratio, A, A_x_extent, A_y_extent, ...), ``run_dir``.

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
    clock = {"next_snap": 0.0, "t_first": math.nan}

    def on_step(s):
        if "bulk_start" in obs.new_events and not math.isfinite(clock["t_first"]):
            clock["t_first"] = time.perf_counter() - wall0
        if writer is not None:
            due, clock["next_snap"] = snapshot_due(s.t, clock["next_snap"], cfg.output.vtk_interval, obs.new_events)
            if due:
                writer.write(s.t, ops.points, cells, _fields(ops, s))
        if progress and (obs.new_events or s.step % 500 == 0):
            print(f"step {s.step}: t = {s.t:.2f}, U = {s.U:.3e}, F_T/F_N = {s.F_T / obs.F_N:.4f}, "
                  f"dt = {s.dt:.2e} {' '.join(obs.new_events)}", flush=True)

    # the steady-sliding rule measures the loading from U = 0 (this observer keeps no cycle starts)
    last, stop_reason, _ = run_steps(stepper, obs, cfg, on_step)
    t_first = clock["t_first"]
    summary = obs.summary()
    summary.update({
        "wall_time_s": time.perf_counter() - wall0, "t_first_bulk_s": t_first, "stop_reason": stop_reason,
        "t_end": last.t if last else 0.0, "U_end": last.U if last else 0.0, "ndof": ops.ndof,
        "n_base_nodes": ops.n_base_nodes, "mesh": {"nx": ops.nx, "ny": ops.ny, "nz": ops.nz},
        "n_factorisations": stepper.n_factorisations, "rejected_steps": dict(stepper.rejections),
    })
    timing = dict(stepper.timing)
    timing["assembly"] = t_assembly
    summary["timing_s"] = timing
    hist = obs.history()
    res = Result(config=cfg, summary=summary, history=hist, interface={}, run_dir=run_dir, timing=timing)
    if run_dir is not None:
        _write_run(res, run_dir)
    return res


def _write_run(res: Result, run_dir: Path) -> None:
    """history.csv, plots/ratio_vs_U.png (:func:`frictionfem.block.run.write_history`) and, last, summary.json."""
    from ..io import rundir
    g = res.config.geometry
    write_history(res, run_dir, f"3D: L={g.L:g}, W={g.W:g}, H={g.H:g}, P_ext={res.config.loading.P_ext:g}")
    rundir.finish_run(run_dir, res.summary)
