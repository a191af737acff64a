"""Observables of a block run: they read each accepted step and never change the state.

Definitions (all per unit depth, F_N = P_ext·L the nominal normal load)
----------------------------------------------------------------------
ratio
    F_T/F_N, with F_T the rod reaction.
bulk-sliding event
    starts at the first step at which *every* friction node slips at once; ends when fewer
    than half of them slip.  Stick-slip cycle k runs from the end of event k−1 (the start
    of the push for k = 0) to the end of event k.
μ_M (per cycle)
    the largest F_T/F_N of the cycle; ``mu_M_first`` is cycle 0 (from the virgin state),
    ``mu_M_steady`` the mean over the later cycles (with its standard error).
precursor front ℓ(t)
    the extent, from the trailing edge x = 0, of the contiguous run of base nodes that have
    come unstuck (slipped, or lifted off: neither carries static friction) since the cycle
    began (ℓ = midpoint between the last unstuck and the first stuck node; 0 if the trailing
    node has not come unstuck, L if all have).  After a bulk slip the new cycle starts
    counting once the trailing node has stopped slipping (the base re-sticks from the
    leading edge, the trailing zone last).
instantaneous slip zone ℓ_inst(t)
    the same for the nodes unstuck *now*.
arrested precursor
    an episode of slip from the trailing edge (ℓ_inst grows from 0) that heals back below
    half of its largest extent before the whole base slips; it is catalogued with its
    time, U, F_T/F_N at arrest and its length = the largest ℓ_inst of the episode
    (episodes shorter than two elements are not catalogued).
ℓ_c (two definitions, per cycle)
    ``last_quasi_static``: ℓ at the last step before the bulk event's front leaves the
    quasi-static regime (max slip rate exceeding ``fast_rate`` = min(v_c, 10 V); the
    quasi-static precursor creeps at about V);
    ``two_line``: Katano's construction — ℓ/L against F_T/F_N over the loading part of
    the cycle fitted by two straight lines (least squares over every breakpoint); ℓ_c is ℓ at
    their intersection.
    Both are NaN for a cycle in which the trailing node never stuck (after a bulk slip it
    can keep creeping up to the next one): there is no stuck edge for a front to grow from.
energy budget
    work in by the rod and by the top pressure; elastic ½uᵀKu and kinetic ½vᵀMv energies;
    viscous and frictional dissipation; the integrator's own numerical dissipation (zero for
    θ = ½); ``residual_rel`` = (work in − stored − dissipated)/work in, where "dissipated"
    includes the numerical part, and ``residual_rel_physical`` leaves that part out.
rupture fronts
    every base node's stick→slip switch time (slip speed rising above ``fronts.threshold``)
    is recorded at the step it happens (explicit runs: inside the kernel's chunk); per arrested
    precursor and per bulk slip the front (its nodes' switch times), nucleation site, direction,
    speed v_f(x) and class against c_s, c_R, c_p (definitions in :mod:`.fronts`), plus τ and p
    along the base at the step before the front's first switch (``nuc``: how close to threshold
    the base ahead of the front already was), at the last quasi-static step and at the last
    step before each bulk slip.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..fronts import front_extent as _front
from ..fronts import two_line_front
from . import fronts as _fk


# the columns of history.csv, in order
HISTORY_COLUMNS = ("step", "t", "dt", "U", "F_T", "F_N", "N_sum", "ratio", "ell", "ell_inst", "n_stuck", "n_lifted",
                   "max_slip_rate", "work_in", "elastic", "kinetic", "viscous", "friction", "numerical",
                   "momentum_x", "force_balance", "in_event", "cycle", "wall")


@dataclass
class Cycle:
    """One stick-slip cycle of the run, from the end of a bulk slip (or the start of the push) to the end
    of the next: its start, its peak F_T/F_N (μ_M of the cycle, with t and U), the bulk event's start
    and end times, ``ell_qs`` the last quasi-static front before the fast one, ``armed`` (the trailing
    node was stuck at some step), and the F_T/F_N and ℓ histories of the loading phase.
    """
    start_step: int
    start_t: float
    start_U: float = 0.0
    peak_ratio: float = -math.inf
    peak_t: float = math.nan
    peak_U: float = math.nan
    event_start_t: float = math.nan
    event_end_t: float = math.nan
    ell_qs: float = math.nan          # last quasi-static ℓ before the fast front
    armed: bool = False               # the trailing node was stuck at some step of the cycle
    ratio_hist: list = field(default_factory=list)
    ell_hist: list = field(default_factory=list)


def add_step_work(W: dict, s) -> None:
    """Add a step's work in (rod, top pressure) and its dissipation (viscous, friction, numerical) to
    the running budget ``W`` (keys rod, top, viscous, friction, numerical)."""
    W["rod"] += s.dW_rod
    W["top"] += s.dW_top
    W["viscous"] += s.dD_visc
    W["friction"] += s.dD_fric
    W["numerical"] += s.dD_num


def steady_mu_M(mu_M) -> tuple[float, float]:
    """(mean, standard error) of μ_M over the cycles after the first (NaN where there are too few)."""
    steady = list(mu_M)[1:]
    if not steady:
        return math.nan, math.nan
    ms = float(np.mean(steady))
    se = float(np.std(steady, ddof=1) / math.sqrt(len(steady))) if len(steady) > 1 else math.nan
    return ms, se


def mu_M_flags(mu_M, mu_S: float) -> list[str]:
    """The cycles whose peak F_T/F_N exceeds the local static coefficient μ_S (by more than 0.1 %): such a
    peak carries inertia of the block and is not a static friction coefficient; it is flagged, not hidden
    (``summary["flags"]``, printed by ``frictionfem run``)."""
    return [f"cycle {i + 1}: F_T/F_N = {m:.4g} exceeds mu_S = {mu_S:g} (the rod force includes inertia of the "
            "block; not a static friction coefficient)" for i, m in enumerate(mu_M) if m > mu_S * (1 + 1e-3)]


class Observer:
    """Accumulates the observables of one run (see the module docstring)."""

    def __init__(self, ops, cfg, t_push: float, record_every: int | None = None):
        self.ops, self.cfg = ops, cfg
        self.t_push = t_push
        self.L = cfg.geometry.L
        self.F_N = cfg.loading.P_ext * cfg.geometry.L
        self.x = ops.base_xcoord
        self.nb = self.x.size
        # the quasi-static precursor creeps at about the rod speed; a front is "fast" once the
        # largest slip rate exceeds ten times that (or v_c, whichever is smaller)
        self.fast_rate = min(cfg.friction.v_c, 10.0 * cfg.loading.V)
        self.min_precursor = 2.0 * ops.L / ops.nx
        self.every = record_every or cfg.output.history_every
        self.xt_every = getattr(cfg.output, "xt_every", 1)
        # the x-t arrays grow as steps × base nodes: past xt_max_mb they are thinned (every
        # other row not recorded at an event dropped) and the stride doubled, so a long run
        # keeps a uniform, coarser x-t map instead of running out of memory
        self.xt_max_bytes = getattr(cfg.output, "xt_max_mb", math.inf) * 2 ** 20
        self._xt_stride = 1
        self._xt_event: list[bool] = []
        self._xt_row_bytes = self.nb * (4 * 8 + 2) + 8
        self._n_rec = 0
        self._rows: list[tuple] = []       # history rows, in the order of HISTORY_COLUMNS
        self._wall0 = time.perf_counter()
        self.iface: dict[str, list] = {k: [] for k in ("t", "slip", "slip_rate", "tau", "p", "stuck", "lifted")}
        self.cycles: list[Cycle] = []
        self.events: list[dict] = []
        self.precursors: list[dict] = []
        self.in_event = False
        self.armed = False
        self.slipped = np.zeros(self.nb, bool)
        self.ep_max = 0.0              # largest ℓ_inst of the current precursor episode
        self.ep_active = False
        self.W = {"rod": 0.0, "top": 0.0, "viscous": 0.0, "friction": 0.0, "numerical": 0.0}
        self.max_force_residual = 0.0
        self._prev_mom = 0.0
        self._prev_t = 0.0
        self.n_steps = 0
        # accepted steps by phase: preload (before the push), stuck (nothing slips), creep (slip
        # at most fast_rate), fast (a faster front), sliding (inside a bulk-slip event)
        self.steps_by_phase = {"preload": 0, "stuck": 0, "creep": 0, "fast": 0, "sliding": 0}
        self.new_events: list[str] = []   # names of events seen in the last step (for snapshots)
        self._init_fronts()

    @property
    def n_events(self) -> int:
        """Bulk-sliding events that have ended (the block stuck again)."""
        return sum(1 for e in self.events if not math.isnan(e["end_t"]))

    def observe(self, s) -> None:
        """Read one accepted step and update every observable; never changes the state.

        Parameters
        ----------
        s : frictionfem.block.steppers.StepState
            the step's state as the stepper yielded it.

        Afterwards ``new_events`` lists what this step started or ended (``"bulk_start"``,
        ``"bulk_end"``, ``"precursor"``), which the run loop uses to stop and to snapshot.
        """
        self.n_steps += 1
        self.new_events = []
        ep_was = self.ep_active
        force_res = self._balance(s)
        ex = s.extra
        ratio = s.F_T / self.F_N
        unstuck = s.state != 0                     # slipping or lifted off
        n_unstuck = int(np.count_nonzero(unstuck))
        n_lifted = int(np.count_nonzero(s.state == 2)) if n_unstuck else 0
        slipping0 = abs(int(s.state[0])) == 1      # the trailing node slips
        pushing = s.t > self.t_push
        if pushing:
            self._arm(s, unstuck, slipping0)
        ell = _front(self.slipped, self.x, self.L) if pushing else 0.0
        ell_inst = _front(unstuck, self.x, self.L)
        vmax = ex["max_slip_rate"] if "max_slip_rate" in ex else float(np.max(np.abs(s.v_base), initial=0.0))
        if pushing:
            ell = self._track_cycle(s, ratio, ell, ell_inst, vmax, n_unstuck, slipping0)
        self._count_phase(pushing, n_unstuck, n_lifted, vmax)
        if self.n_steps % self.every == 0 or self.new_events:
            self._record_row(s, ratio, ell, ell_inst, n_unstuck, n_lifted, vmax, force_res)
        stride = self.xt_every * self._xt_stride
        if (self.n_steps % self.every == 0 and self._n_rec % stride == 0) or self.new_events:
            self._record_xt(s, unstuck)
        self._observe_fronts(s, pushing, ep_was, vmax)

    def _balance(self, s) -> float:
        """Add the step's work and dissipation to the energy budget; returns the force residual of the
        step's x-momentum balance (and keeps its largest magnitude)."""
        add_step_work(self.W, s)
        dt = s.t - self._prev_t
        dmom = (s.momentum_x - self._prev_mom) / dt if dt > 0 else 0.0
        ex = s.extra
        if "force_residual" in ex:      # a chunk of explicit steps: its own impulse balance
            force_res = ex["force_residual"]
        elif "momentum_rate" in ex:     # d/dt of the x-momentum as the integrator discretises it
            f_sum = ex["f_sum"] if "f_sum" in ex else float(np.sum(s.f_base))
            force_res = s.F_T + f_sum - ex["momentum_rate"]
        else:
            force_res = s.F_T + float(np.sum(s.f_base)) - dmom
        self.max_force_residual = max(self.max_force_residual, abs(force_res))
        self._prev_mom, self._prev_t = s.momentum_x, s.t
        return force_res

    def _arm(self, s, unstuck, slipping0: bool) -> None:
        """While pushing: open the first cycle, arm the front and precursor counting once the trailing
        node sticks, and add the step's slipped nodes to the cycle's slipped zone."""
        if not self.cycles:
            self.cycles.append(Cycle(start_step=s.step, start_t=s.t, start_U=s.U))
            self.slipped[:] = False
            self.armed = not slipping0
        # after a bulk slip the base re-sticks from the leading edge; the new cycle's front
        # and precursor episodes start counting once the trailing node has stuck again
        if not self.armed and not self.in_event and not slipping0:
            self.armed = True
            self.slipped[:] = False
        if self.armed:
            self.slipped |= s.extra.get("slipped_any", unstuck)
            self.cycles[-1].armed = True

    def _track_cycle(self, s, ratio: float, ell: float, ell_inst: float, vmax: float, n_unstuck: int,
                     slipping0: bool) -> float:
        """While pushing: the cycle's peak, its quasi-static front, the precursor episodes and the start
        and end of a bulk slip.  Returns the front length to record (0 once a bulk slip has ended)."""
        ex = s.extra
        cyc = self.cycles[-1]
        if "F_T_max" in ex and ex["F_T_max"] / self.F_N > max(cyc.peak_ratio, ratio):
            cyc.peak_ratio, cyc.peak_t, cyc.peak_U = ex["F_T_max"] / self.F_N, ex["t_at_max"], ex["U_at_max"]
        if ratio > cyc.peak_ratio:
            cyc.peak_ratio, cyc.peak_t, cyc.peak_U = ratio, s.t, s.U
        bulk_now = n_unstuck == self.nb or bool(ex.get("all_slipped", False))
        if not self.in_event and self.armed:
            cyc.ratio_hist.append(ratio)
            cyc.ell_hist.append(ell / self.L)
            if vmax <= self.fast_rate and not bulk_now:
                cyc.ell_qs = ell
        if not self.in_event and self.armed:
            self._track_precursor(s, ratio, ell_inst)
        # bulk sliding: the whole base unstuck at once
        if not self.in_event and bulk_now:
            self.in_event = True
            cyc.event_start_t = s.t
            if math.isnan(cyc.ell_qs) and cyc.armed:
                cyc.ell_qs = ell
            self.events.append({"start_t": s.t, "start_U": s.U, "end_t": math.nan, "end_U": math.nan,
                                "ratio_at_start": ratio})
            self.new_events.append("bulk_start")
            self.ep_active, self.ep_max = False, 0.0
        elif self.in_event and n_unstuck < 0.5 * self.nb:
            self.in_event = False
            cyc.event_end_t = s.t
            self.events[-1]["end_t"], self.events[-1]["end_U"] = s.t, s.U
            self.new_events.append("bulk_end")
            self.cycles.append(Cycle(start_step=s.step, start_t=s.t, start_U=s.U))
            self.slipped[:] = False
            self.armed = not slipping0
            ell = 0.0
        return ell

    def _track_precursor(self, s, ratio: float, ell_inst: float) -> None:
        """A precursor episode from the trailing edge (it must grow from a stuck edge): catalogued when
        its slipped zone has shrunk below half its largest extent and that extent was long enough."""
        if ell_inst > 0.0:
            self.ep_active = True
            self.ep_max = max(self.ep_max, ell_inst)
        if self.ep_active and ell_inst < 0.5 * self.ep_max:
            if self.ep_max >= self.min_precursor:
                self.precursors.append({"t": s.t, "U": s.U, "ratio": ratio, "length": self.ep_max,
                                        "cycle": len(self.cycles) - 1})
                self.new_events.append("precursor")
            self.ep_active, self.ep_max = False, 0.0

    def _count_phase(self, pushing: bool, n_unstuck: int, n_lifted: int, vmax: float) -> None:
        """Count the step in its phase: preload, sliding, stuck, fast or creep."""
        if not pushing:
            phase = "preload"
        elif self.in_event:
            phase = "sliding"
        elif n_unstuck == n_lifted:               # no node slips (stuck or lifted off)
            phase = "stuck"
        else:
            phase = "fast" if vmax > self.fast_rate else "creep"
        self.steps_by_phase[phase] += 1

    def _record_row(self, s, ratio: float, ell: float, ell_inst: float, n_unstuck: int, n_lifted: int,
                    vmax: float, force_res: float) -> None:
        """Append the step's row of the history (:data:`HISTORY_COLUMNS`)."""
        ops, W, ex = self.ops, self.W, s.extra
        u, v = s.u, s.v
        Ku = ex.get("Ku")
        el = 0.5 * float(u @ (Ku if Ku is not None else ops.K @ u))
        ke = 0.5 * float((ops.m * v) @ v)
        self._rows.append((
            s.step, s.t, s.dt, s.U, s.F_T, s.P * self.L,
            ex["N_sum"] if "N_sum" in ex else float(np.sum(s.N_base)), ratio, ell, ell_inst,
            self.nb - n_unstuck, n_lifted, vmax, W["rod"] + W["top"], el, ke,
            W["viscous"], W["friction"], W["numerical"], s.momentum_x, force_res, int(self.in_event),
            max(len(self.cycles) - 1, 0), time.perf_counter() - self._wall0))
        self._n_rec += 1

    def _record_xt(self, s, unstuck) -> None:
        """Append the step's base fields to the x-t arrays (thinned when they outgrow ``xt_max_bytes``)."""
        ops, fi = self.ops, self.iface
        self._xt_event.append(bool(self.new_events))
        fi["t"].append(s.t)
        fi["slip"].append(s.u[ops.base_x].copy())
        fi["slip_rate"].append(s.v_base.copy())
        fi["tau"].append(-s.f_base / ops.trib)
        fi["p"].append(s.N_base / ops.trib)
        fi["stuck"].append(~unstuck)
        fi["lifted"].append(s.state == 2)
        if len(fi["t"]) * self._xt_row_bytes > self.xt_max_bytes:
            self._thin_xt()

    @property
    def hist(self) -> dict[str, list]:
        """The history as columns (lists), keyed by :data:`HISTORY_COLUMNS`."""
        cols = list(zip(*self._rows)) if self._rows else [()] * len(HISTORY_COLUMNS)
        return {k: list(c) for k, c in zip(HISTORY_COLUMNS, cols)}

    def _thin_xt(self) -> None:
        """Drop every other x-t row that was not recorded at an event; double the stride."""
        keep, k = [], 0
        for ev in self._xt_event:
            keep.append(ev or k % 2 == 0)
            if not ev:
                k += 1
        for key, rows in self.iface.items():
            self.iface[key] = [r for r, kp in zip(rows, keep) if kp]
        self._xt_event = [e for e, kp in zip(self._xt_event, keep) if kp]
        self._xt_stride *= 2

    # -- rupture fronts: read the step, never change it ---------------------
    def _init_fronts(self) -> None:
        self.front_threshold = float(self.cfg.fronts.threshold)
        self.front_smoothing = float(self.cfg.fronts.smoothing)
        try:
            self.wave_speeds = _fk.wave_speeds_of(self.cfg)
        except (AttributeError, ValueError):      # a config without a [material] section (tests)
            self.wave_speeds = {"c_s": math.nan, "c_R": math.nan, "c_p": math.nan}
        nb = self.nb
        self._on = np.zeros(nb, bool)             # slip speed above the threshold at the last step
        self._win = None                          # the front being collected (see _open_window)
        self._qs = None                           # (t, f_base, N_base) at the last quasi-static step
        self._before = None                       # (t, f_base, N_base) of the previous step
        self._bulk_open = False                   # the window belongs to a started bulk slip
        self.front_records: list[dict] = []
        self._mu_S = float(getattr(self.cfg.friction, "mu_S", math.nan))

    def _open_window(self, t, on) -> None:
        """A new front window from time t: the nodes slipping now are its pre-slipped zone (a node
        leaves it when it sticks again); the others get the time of their first stick→slip
        switch inside the window."""
        nb = self.nb
        self._win = {"t0": t, "pre": on.copy(), "pre0": on.copy(), "t": np.full(nb, np.nan),
                     "dt": np.full(nb, np.nan),
                     "q": np.full(nb, np.nan)}
        self._bulk_open = False

    def _observe_fronts(self, s, pushing: bool, ep_was: bool, vmax: float) -> None:
        """Front windows: one opens at the start of the push, after every arrested precursor
        and at the end of every bulk slip; an arrested precursor closes it, a bulk slip closes
        it once every node outside its pre-slipped zone has switched (or at the slip's end)."""
        on = np.abs(s.v_base) > self.front_threshold
        tsw = s.extra.get("t_switch")
        if tsw is None:                           # implicit: a switch at this accepted step
            new = on & ~self._on
            tsw = np.where(new, s.t, np.nan)
        else:                                     # explicit: recorded inside the chunk
            new = np.isfinite(tsw)
        self._on = on
        if pushing:
            if self._win is None and not self.in_event:
                self._open_window(s.t, on & ~new)
            w = self._win
            if w is not None:
                # a node slipping when the window opened joins the front once it has stuck again
                w["pre"] = w["pre"] & on
                fill = new & np.isnan(w["t"]) & ~w["pre"]
                if fill.any():
                    w["t"] = np.where(fill, tsw, w["t"])
                    w["dt"] = np.where(fill, s.dt, w["dt"])
                    if self._before is not None:      # |τ|/(μ_S p) at the step before the switch
                        f0, N0 = self._before[1], self._before[2]
                        with np.errstate(divide="ignore", invalid="ignore"):
                            q = np.abs(f0) / (self._mu_S * N0)
                        w["q"] = np.where(fill, q, w["q"])
                        if "q_nuc" not in w:          # the whole base just before the front started
                            w["q_nuc"] = q
                            w["nuc_profile"] = self._before
                if "precursor" in self.new_events and not self._bulk_open:
                    self._add_front("precursor", w, s.t)
                    self._open_window(s.t, on)
                    w = self._win
                if "bulk_start" in self.new_events:
                    self._bulk_open = True
                    w["t_start"] = s.t
                    w["profiles"] = {}
                    trib = getattr(self.ops, "trib", 1.0)
                    for name, rec in (("nuc", w.get("nuc_profile")), ("qs", self._qs), ("before", self._before)):
                        if rec is not None:
                            w["profiles"].update({f"t_{name}": rec[0], f"tau_{name}": -rec[1] / trib,
                                                  f"p_{name}": rec[2] / trib})
                if self._bulk_open and ("bulk_end" in self.new_events or np.isfinite(w["t"][~w["pre"]]).all()):
                    self._add_front("bulk", w, w["t_start"])
                    self._win = None
            if not self.in_event and vmax <= self.fast_rate:
                self._qs = (s.t, s.f_base, s.N_base)
            if "bulk_end" in self.new_events:
                self._qs = None
                self._open_window(s.t, on)
        self._before = (s.t, s.f_base, s.N_base)

    def _add_front(self, kind, w, t_ref) -> None:
        self.front_records.append(self._front_record(kind, w, t_ref))

    def _front_record(self, kind, w, t_ref) -> dict:
        t, dt = w["t"], w["dt"]
        a = _fk.analyse_front(self.x, t, self.front_smoothing, self.wave_speeds)
        ok = np.isfinite(t)
        rec = {k: v for k, v in a.items() if k != "velocity"}
        rec.update(kind=kind, index=sum(1 for r in self.front_records if r["summary"]["kind"] == kind),
                   cycle=max(len(self.cycles) - 1, 0) if kind == "precursor" else len(self.events) - 1,
                   t_window=w["t0"], t_ref=t_ref,
                   t_resolution_max=float(np.max(dt[ok])) if ok.any() else math.nan,
                   pre_slipped_extent=float(_front(w["pre0"], self.x, self.L)), n_pre_slipped=int(w["pre0"].sum()),
                   n_pre_slipped_throughout=int(w["pre"].sum()))
        qn = w.get("q_nuc", np.full(self.nb, np.nan))
        q = qn[ok]
        q = q[np.isfinite(q)]
        rec["tau_over_muS_p_at_nucleation_median"] = float(np.median(q)) if q.size else math.nan
        rec["tau_over_muS_p_at_nucleation_min"] = float(np.min(q)) if q.size else math.nan
        return {"summary": rec, "t_switch": t.copy(), "dt": dt.copy(), "velocity": a["velocity"],
                "pre": w["pre"].copy(), "q_before_switch": w["q"].copy(), "q_at_nucleation": qn.copy(),
                "profiles": dict(w.get("profiles", {}))}

    def fronts(self) -> dict:
        """The front observables so far: ``summary`` (for summary.json: wave speeds, settings
        and one entry per event), ``rows`` (fronts.csv columns) and ``records`` (per event the
        per-node arrays and the τ, p profiles).  Reads only; a bulk front still collecting
        switch times at the end of the run is analysed as it stands."""
        recs = list(self.front_records)
        if self._bulk_open and self._win is not None:
            recs.append(self._front_record("bulk", self._win, self._win["t_start"]))
        cols = {k: [] for k in ("event", "kind", "index", "x", "t_switch", "speed", "velocity", "t_resolution",
                                "tau_over_muS_p_at_nucleation")}
        for i, r in enumerate(recs):
            t = r["t_switch"]
            for k in np.flatnonzero(np.isfinite(t)):
                cols["event"].append(i)
                cols["kind"].append(r["summary"]["kind"])
                cols["index"].append(r["summary"]["index"])
                cols["x"].append(float(self.x[k]))
                cols["t_switch"].append(float(t[k]))
                cols["velocity"].append(float(r["velocity"][k]))
                cols["speed"].append(abs(float(r["velocity"][k])))
                cols["t_resolution"].append(float(r["dt"][k]))
                cols["tau_over_muS_p_at_nucleation"].append(float(r["q_at_nucleation"][k]))
        summ = {"wave_speeds": dict(self.wave_speeds), "threshold": self.front_threshold,
                "smoothing": self.front_smoothing,
                "events": [dict(r["summary"], event=i) for i, r in enumerate(recs)]}
        return {"summary": summ, "rows": cols, "records": recs}

    # -- results ---------------------------------------------------------------------
    def energy(self, u, v) -> dict:
        """The energy budget at the state (u, v), per unit depth in E·H².

        Returns
        -------
        dict
            ``work_in`` (rod + pressure), ``work_rod``, ``work_pressure``, ``elastic``, ``kinetic``,
            ``viscous``, ``friction``, ``numerical`` (the integrator's dissipation), ``residual_rel``
            and ``residual_rel_physical`` (the unbalance over ``work_in``, with and without the
            numerical term).
        """
        ops = self.ops
        el = 0.5 * float(u @ (ops.K @ u))
        ke = 0.5 * float(v @ (ops.m * v))
        W = self.W
        w_in = W["rod"] + W["top"]
        out = w_in - el - ke - W["viscous"] - W["friction"]
        scale = abs(w_in) if w_in != 0 else 1.0
        return {"work_in": w_in, "work_rod": W["rod"], "work_pressure": W["top"], "elastic": el,
                "kinetic": ke, "viscous": W["viscous"], "friction": W["friction"],
                "numerical": W["numerical"], "residual_rel": (out - W["numerical"]) / scale,
                "residual_rel_physical": out / scale}

    def summary(self) -> dict:
        """The run's observables for ``summary.json``: ``mu_M`` per cycle, ``mu_M_first``,
        ``mu_M_steady`` (+ ``_stderr``), ``ell_c`` and ``ell_c_two_line`` per cycle, ``precursors``,
        ``events``, ``n_slip_events``, ``F_N``, … (see the module docstring for the definitions).
        """
        done = [c for c in self.cycles if not math.isnan(c.event_end_t) or not math.isnan(c.event_start_t)]
        mu_M = [c.peak_ratio for c in done]
        ell_c_qs, ell_c_2l = [], []
        for c in done:
            ell_c_qs.append(c.ell_qs * 1.0 if not math.isnan(c.ell_qs) else math.nan)
            r, e = np.array(c.ratio_hist), np.array(c.ell_hist)
            keep = e > 0.0
            ell_c_2l.append(two_line_front(r[keep], e[keep]) * self.L if keep.sum() >= 6 else math.nan)
        flags = mu_M_flags(mu_M, float(getattr(self.cfg.friction, "mu_S", math.nan)))
        ms, se = steady_mu_M(mu_M)
        return {
            "mu_M": mu_M,
            "U_at_mu_M": [c.peak_U for c in done],
            "t_at_mu_M": [c.peak_t for c in done],
            "mu_M_first": mu_M[0] if mu_M else math.nan,
            "mu_M_steady": ms,
            "mu_M_steady_stderr": se,
            "ell_c": ell_c_qs,
            "ell_c_two_line": ell_c_2l,
            "precursors": list(self.precursors),
            "events": list(self.events),
            "n_slip_events": len(self.events),
            "n_slip_events_ended": self.n_events,
            "F_N": self.F_N,
            "max_force_residual_rel": self.max_force_residual / self.F_N,
            "steps_by_phase": dict(self.steps_by_phase),
            "flags": flags,
        }

    def arrays(self):
        """The recorded arrays: ``(history, interface)``, two dicts of numpy arrays — the history
        columns (one value per recorded step) and the base x–t arrays (``x``, ``t``, ``slip``,
        ``slip_rate``, ``tau``, ``p``, ``stuck``, ``lifted``).
        """
        h = {k: np.asarray(v) for k, v in self.hist.items()}
        fi = {k: np.asarray(v) for k, v in self.iface.items()}
        fi["x"] = self.x.copy()
        return h, fi
