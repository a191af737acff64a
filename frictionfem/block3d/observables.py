"""Observables of a 3D block run: they read each accepted step and never change the state.

Definitions (forces are totals, F_N = P_ext·L·W; areas in H²)
-------------------------------------------------------------
ratio
    F_T/F_N, F_T the rod reaction.
unstuck node
    a base node lifted off, or slipping faster than :data:`SLIP_THRESHOLD` × V.  (A node can
    stay in the solver's slipping set while it creeps ever slower at its friction limit, e.g.
    the Poisson spreading of the base under the preload; it is not counted.)
base state
    per friction node 0 (stuck, or creeping below the threshold), 1 (slipping: unstuck and in
    contact), 2 (lifted off): the classification behind A, the history's ``n_stuck`` and
    ``n_lifted``, the base maps and the VTK field ``base_state``.
slipped area A
    the summed tributary area of the unstuck base nodes; its x- and y-extent are the spans
    (max − min) of those nodes' coordinates (0 for none or one node).  A is the area unstuck
    *now* (the 2D front ℓ counts the nodes unstuck at any time since the cycle began).
slip, slip rate
    per friction node the magnitude of its tangential displacement since the push began,
    |u_t(t) − u_t(t_push)| (0 before the push), and of its tangential velocity |v_t|.
bulk slip
    starts at the first step (after the push began) at which every friction node is unstuck;
    ends when fewer than half are.  Cycle k runs from the end of bulk slip k−1 (the start of
    the push for k = 0) to the end of bulk slip k; μ_M of a cycle is its largest F_T/F_N (as in
    2D, the bulk slip included: with a vector friction the base can start sliding while part of
    its friction still points across the push).  Its nucleation point (``nucleation_x``,
    ``nucleation_y``, ``nucleation_t`` in ``events`` and ``base_maps.npz``) is that of the
    precursor episode still open when it starts (below); NaN when none was open.
precursor episode
    as the 2D block's arrested precursor (:mod:`frictionfem.block.observables`), with the
    slipped area A in place of the slip zone ℓ_inst.  While pushing and outside bulk slips, an
    episode opens at a step at which nodes come unstuck that were not at the step before and A
    grows; the area unstuck at the step before is its pre-slipped area A_pre (a zone left
    slipping by the preload or by the last bulk slip, or creeping next to the rod), and its
    nucleation point is the mean (x, y) of the newly unstuck nodes.  Its growth is A − A_pre;
    it is arrested at the first step at which the growth has fallen below half of its largest
    value (for A_pre = 0 the 2D rule: A below half its largest value; complete healing
    included).  Arrested episodes whose largest growth is at least two element areas (2D: two
    element lengths) are catalogued as precursors, with their start and end (t, U), the largest
    A and its x- and y-extent, the F_T/F_N at the arrest, the largest slip rate and whether it
    stayed quasi-static (at most ``fast_rate`` = min(v_c, 10 V)), and the base (state, slip, slip
    rate per node) at the step of its largest A.  The episode
    still open when the whole base comes unstuck is the one that became the bulk slip: its
    nucleation point is the bulk slip's.
critical area A_c (per bulk slip)
    ``A_c``: the slipped area at the last step before the bulk slip starts (the area just before
    the whole base comes unstuck: usually most of it).  ``A_c_quasi_static``: the slipped area at
    the last step of the cycle, while pushing and before the bulk slip, at which the largest slip
    rate was at most ``fast_rate`` = min(v_c, 10 V): the rule of the 2D block's ℓ_c
    ``last_quasi_static``, and the 3D analogue of ℓ_c.  NaN when no step of the cycle was
    quasi-static (the 2D block then takes ℓ at the bulk start).  This slip-rate rule misses a fast
    front that runs at slip rates below ``fast_rate`` (common at low loads), so the front rule is the
    one to use: ``A_c_front``, the patch the front had swept at the latest time before the bulk slip
    at which it advanced slower than ``FRONT_SLOW``·c_s averaged over ``FRONT_WINDOW``·H/c_s
    (:func:`front_rule`, from the switch times of the nodes); ``ell_c_front`` its front along x.
energy budget and force balance
    as in 2D: work in by the rod and by the top pressure (``dW_rod``, ``dW_top`` of each step),
    viscous and frictional dissipation (``dD_visc``, ``dD_fric``), the θ-scheme's numerical
    dissipation (``dD_num``, zero for BDF2, whose own shows up in the residual), the elastic
    ½uᵀKu and kinetic ½vᵀMv energies (lumped M); ``residual_rel`` = (work in − stored −
    dissipated)/work in with the numerical part among the dissipated, ``residual_rel_physical``
    without it.  The x-force residual of a step is F_T + Σ f_x − d(momentum_x)/dt, Σ f_x the
    x-components of the base friction forces and d(momentum_x)/dt as the integrator discretises
    it.
"""

from __future__ import annotations

import math

import numpy as np

from ..block.fronts import wave_speeds
from ..block.observables import Observer as _Observer2D, add_step_work, mu_M_flags, steady_mu_M
from ..fronts import critical_patch, rows_by_y, rows_front_x

__all__ = ["Observer3D", "HISTORY_COLUMNS", "PRECURSOR_COLUMNS", "SLIP_THRESHOLD", "STUCK", "SLIPPING", "LIFTED",
           "FRONT_SLOW", "FRONT_WINDOW", "FRONT_RULE_VARIANTS", "front_rule", "front_rule_of_maps"]

#: a slipping node counts as unstuck above this fraction of the rod speed loading.V
SLIP_THRESHOLD = 0.1

#: the front rule of the critical patch (:func:`front_rule`): a front slower than FRONT_SLOW·c_s, averaged over
#: FRONT_WINDOW·H/c_s, counts as quasi-static.  The creeping precursor advances at ~0.003 c_s, the bulk slip's
#: front at ~0.6 c_s; over the window the threshold is ~10 element areas per unit width at H/10 (a single
#: node switching does not make a front fast).
FRONT_SLOW = 0.02
FRONT_WINDOW = 5.0
#: the rule's sensitivity: (FRONT_SLOW, FRONT_WINDOW) halved and doubled one at a time
FRONT_RULE_VARIANTS = ((0.5 * FRONT_SLOW, FRONT_WINDOW), (2.0 * FRONT_SLOW, FRONT_WINDOW),
                       (FRONT_SLOW, 0.5 * FRONT_WINDOW), (FRONT_SLOW, 2.0 * FRONT_WINDOW))

#: base state of a stuck node (or one creeping below the threshold), in the maps and the VTK field
#: ``base_state`` (which is −1 off the friction base)
STUCK = 0
#: base state of a slipping node (unstuck and in contact)
SLIPPING = 1
#: base state of a node lifted off the base
LIFTED = 2

#: the columns of history.csv
HISTORY_COLUMNS = ("step", "t", "dt", "U", "F_T", "F_N", "ratio", "A", "A_x_extent", "A_y_extent", "n_stuck",
                   "n_lifted", "max_slip_rate", "in_event", "cycle", "work_in", "elastic", "kinetic", "viscous",
                   "friction", "numerical", "momentum_x", "force_balance")

#: the columns of precursors.csv (and the keys of each entry of ``summary["precursors"]``)
PRECURSOR_COLUMNS = ("index", "cycle", "start_t", "start_U", "end_t", "end_U", "A", "A_x_extent", "A_y_extent",
                     "A_pre", "ratio_end", "max_slip_rate", "quasi_static", "nucleation_x", "nucleation_y")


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
        self.LW = g.L * g.W
        self.F_N = cfg.loading.P_ext * self.LW
        self.nb = ops.n_base_nodes
        self.every = cfg.output.history_every
        self.rows: list[tuple] = []
        self.in_event = False
        self.cycle = 0
        self.peak = [-math.inf]
        self.peak_U = [math.nan]
        self.events: list[dict] = []
        self.precursors: list[dict] = []
        self.maps: list[dict] = []          # per bulk slip: the base just before, at its start and at its end
        self.precursor_maps: list[dict] = []    # per catalogued precursor: the base at its largest A
        self.A_prev = 0.0
        self._qs = (math.nan,) * 5      # (A, t, ratio, x-extent, y-extent) at the last quasi-static step
        # the quasi-static precursor creeps at about the rod speed (as in 2D)
        self.fast_rate = min(cfg.friction.v_c, 10.0 * cfg.loading.V)
        self.n_steps = 0
        self.new_events: list[str] = []
        self.v_threshold = SLIP_THRESHOLD * cfg.loading.V
        #: the smallest growth of a catalogued precursor, two element areas (two element lengths in 2D)
        self.min_precursor_area = 2.0 * (ops.L / ops.nx) * (ops.W / ops.ny)
        self._ep: dict | None = None        # the open precursor episode
        self._un_prev = np.zeros(self.nb, dtype=bool)
        self._since = np.full(self.nb, np.nan)
        self._ext_prev = (0.0, 0.0)
        # the friction nodes by row of equal y, each sorted by x: the front along x, row by row
        xy = ops.base_xy
        self._rows_x = rows_by_y(xy[:, 0], xy[:, 1])
        m = cfg.material
        self.c_s = wave_speeds(m.E, m.nu, m.rho)["c_s"]
        self._qs_front = math.nan
        self._s_prev = None                 # the step before (for the map just before a bulk slip)
        self._u0 = np.zeros(ops.base_x.size)    # base tangential displacement at the start of the push
        self.W = {"rod": 0.0, "top": 0.0, "viscous": 0.0, "friction": 0.0, "numerical": 0.0}
        self.max_force_residual = 0.0
        self._prev_mom, self._prev_t = 0.0, 0.0
        self.steps_by_phase = {"preload": 0, "stuck": 0, "creep": 0, "fast": 0, "sliding": 0}

    # -- per node ---------------------------------------------------------------------
    def front_x(self, un) -> float:
        """The front along x of the unstuck nodes ``un``: per row of equal y the extent from x = 0 of the leading
        run of unstuck nodes (:func:`frictionfem.fronts.front_extent`, the 2D block's ℓ rule), averaged over
        the rows."""
        return rows_front_x(un, self.ops.base_xy[:, 0], self._rows_x, self.ops.L)

    def slip_rate(self, s) -> np.ndarray:
        """Per base node the tangential speed |v_t| of the step ``s``."""
        vt = np.asarray(s.v_base).reshape(self.ops.n_tangential, -1)
        return np.sqrt(np.sum(vt * vt, axis=0))

    def slip(self, s) -> np.ndarray:
        """Per base node |u_t − u_t(t_push)|, the tangential displacement since the push began (0 before)."""
        du = (np.asarray(s.u)[self.ops.base_x] - self._u0).reshape(self.ops.n_tangential, -1)
        return np.sqrt(np.sum(du * du, axis=0))

    def unstuck(self, s, speed=None) -> np.ndarray:
        """Per base node: lifted off, or slipping faster than the threshold (see the module docstring)."""
        speed = self.slip_rate(s) if speed is None else speed
        return (s.state == 2) | ((s.state != 0) & (speed > self.v_threshold))

    def base_state(self, s, speed=None) -> np.ndarray:
        """Per base node :data:`STUCK` (0), :data:`SLIPPING` (1) or :data:`LIFTED` (2), as int8."""
        un = self.unstuck(s, speed)
        out = np.where(un, SLIPPING, STUCK).astype(np.int8)
        out[s.state == 2] = LIFTED
        return out

    def base_fields(self, s) -> dict:
        """``state``, ``slip`` and ``slip_rate`` per base node at the step ``s`` (for maps and snapshots)."""
        rate = self.slip_rate(s)
        return {"state": self.base_state(s, rate), "slip": self.slip(s), "slip_rate": rate}

    def _map(self, s) -> dict:
        """The base fields of the step ``s`` with its step, t and U (one base map)."""
        return dict(self.base_fields(s), t=s.t, U=s.U, step=s.step)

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

    # -- per step ---------------------------------------------------------------------
    def observe(self, s) -> None:
        """Take one accepted step ``s`` (a :class:`frictionfem.block.steppers.StepState`); afterwards
        ``new_events`` lists ``"bulk_start"``, ``"bulk_end"`` or ``"precursor"`` (an arrested precursor
        catalogued) for what the step started or ended."""
        self.n_steps += 1
        self.new_events = []
        force_res = self._balance(s)
        ratio = s.F_T / self.F_N
        speed = self.slip_rate(s)
        un = self.unstuck(s, speed)
        # the time each node's current unstuck spell began (NaN while stuck): the switch times of a front
        since = self._since
        since[un & ~np.isfinite(since)] = s.t
        since[~un] = np.nan
        A, ax, ay = self.slipped(un)
        n_un = int(np.count_nonzero(un))
        n_lifted = int(np.count_nonzero(s.state == 2))
        vmax = float(np.max(speed, initial=0.0))
        pushing = s.t > self.t_push
        if not pushing:
            self._u0 = np.asarray(s.u)[self.ops.base_x].copy()
        if pushing and ratio > self.peak[-1]:
            self.peak[-1], self.peak_U[-1] = ratio, s.U
        if pushing and not self.in_event:
            self._track_episode(s, un, A, ax, ay, ratio, vmax)
        if pushing and not self.in_event and n_un == self.nb:
            self._bulk_start(s, ratio)
        elif self.in_event and n_un < 0.5 * self.nb:
            self._bulk_end(s)
        if pushing and not self.in_event and vmax <= self.fast_rate:
            self._qs = (A, s.t, ratio, ax, ay)
            self._qs_front = self.front_x(un)
        self.A_prev = A
        self._ext_prev = (ax, ay)
        self._un_prev = un
        self._s_prev = s
        self._count_phase(pushing, n_un, n_lifted, vmax)
        if self.n_steps % self.every == 0 or self.new_events:
            self._record_row(s, ratio, A, ax, ay, n_un, n_lifted, vmax, force_res)

    def _balance(self, s) -> float:
        """Add the step's work and dissipation to the budget; returns its x-force residual (and keeps
        the largest magnitude)."""
        add_step_work(self.W, s)
        f_x = float(np.sum(np.asarray(s.f_base)[:self.nb]))     # [f_x; f_y] per node: the x-components
        ex = s.extra
        if "momentum_rate" in ex:
            res = s.F_T + f_x - ex["momentum_rate"]
        else:
            dt = s.t - self._prev_t
            res = s.F_T + f_x - ((s.momentum_x - self._prev_mom) / dt if dt > 0 else 0.0)
        self.max_force_residual = max(self.max_force_residual, abs(res))
        self._prev_mom, self._prev_t = s.momentum_x, s.t
        return res

    def _track_episode(self, s, un, A, ax, ay, ratio, vmax) -> None:
        """While pushing and outside bulk slips: open, grow and arrest the precursor episode (module
        docstring); an arrested one that grew by at least ``min_precursor_area`` is catalogued."""
        ep = self._ep
        if ep is not None:
            growth = A - ep["A_pre"]
            ep["max_slip_rate"] = max(ep["max_slip_rate"], vmax)
            if A > ep["A"]:
                ep.update(A=A, A_x_extent=ax, A_y_extent=ay, fields=self._map(s))
            ep["growth"] = max(ep["growth"], growth)
            if growth < 0.5 * ep["growth"]:
                if ep["growth"] >= self.min_precursor_area * (1.0 - 1e-9):
                    ep.update(end_t=s.t, end_U=s.U, ratio_end=ratio, quasi_static=ep["max_slip_rate"] <= self.fast_rate,
                              index=len(self.precursors))
                    self.precursors.append({k: ep[k] for k in PRECURSOR_COLUMNS})
                    self.precursor_maps.append(ep["fields"])
                    self.new_events.append("precursor")
                self._ep = None
            return
        new = un & ~self._un_prev
        if new.any() and A > self.A_prev:
            xy = self.ops.base_xy[new]
            self._ep = {"cycle": self.cycle, "start_t": s.t, "start_U": s.U, "A_pre": self.A_prev, "A": A,
                        "A_x_extent": ax, "A_y_extent": ay, "growth": A - self.A_prev, "max_slip_rate": vmax,
                        "fields": self._map(s),
                        "nucleation_x": float(np.mean(xy[:, 0])), "nucleation_y": float(np.mean(xy[:, 1]))}

    def _bulk_start(self, s, ratio) -> None:
        self.in_event = True
        ep = self._ep or {}
        A_qs, t_qs, r_qs, ax_qs, ay_qs = self._qs
        ax, ay = self._ext_prev
        ev = {"start_t": s.t, "start_U": s.U, "ratio_at_start": ratio, "A_c": self.A_prev,
              "A_c_x_extent": ax, "A_c_y_extent": ay,
              "A_c_quasi_static": A_qs, "t_A_c_quasi_static": t_qs, "ratio_at_A_c_quasi_static": r_qs,
              "A_c_quasi_static_x_extent": ax_qs, "A_c_quasi_static_y_extent": ay_qs,
              "A_c_front_x": self.front_x(self._un_prev), "A_c_quasi_static_front_x": self._qs_front,
              "cycle": self.cycle, "nucleation_x": ep.get("nucleation_x", math.nan),
              "nucleation_y": ep.get("nucleation_y", math.nan), "nucleation_t": ep.get("start_t", math.nan)}
        g = self.cfg.geometry
        patch, t_c = front_rule(self._since, self.ops.trib, g.W, g.H, s.t, self.c_s, self.ops.L / self.ops.nx)
        ev.update({"A_c_front": float(self.ops.trib[patch].sum()), "t_A_c_front": t_c,
                   "ell_c_front": self.front_x(patch)})
        fields = self.base_fields(s)
        ev.update(self._counts(fields["state"], "start"))
        self.events.append(ev)
        rec = {"start": dict(fields, t=s.t, U=s.U, step=s.step), "switch_t": self._since.copy()}
        if self._s_prev is not None:
            rec["before"] = self._map(self._s_prev)
        self.maps.append(rec)
        self._ep = None                     # the episode became the bulk slip
        self.new_events.append("bulk_start")

    def _bulk_end(self, s) -> None:
        self.in_event = False
        fields = self.base_fields(s)
        self.events[-1].update({"end_t": s.t, "end_U": s.U, **self._counts(fields["state"], "end")})
        self.maps[-1]["end"] = dict(fields, t=s.t, U=s.U, step=s.step)
        self.cycle += 1
        self._qs = (math.nan,) * 5
        self._qs_front = math.nan
        # a new cycle: the spells of nodes still unstuck after the bulk slip restart here (the next bulk
        # slip's switch times are of its own cycle)
        self._since[np.isfinite(self._since)] = s.t
        self.peak.append(-math.inf)
        self.peak_U.append(math.nan)
        self.new_events.append("bulk_end")

    @staticmethod
    def _counts(state, when: str) -> dict:
        return {f"n_stuck_{when}": int(np.count_nonzero(state == STUCK)),
                f"n_slipping_{when}": int(np.count_nonzero(state == SLIPPING)),
                f"n_lifted_{when}": int(np.count_nonzero(state == LIFTED))}

    def _count_phase(self, pushing: bool, n_un: int, n_lifted: int, vmax: float) -> None:
        """Count the step in its phase (as in 2D): preload, sliding, stuck, fast or creep."""
        if not pushing:
            phase = "preload"
        elif self.in_event:
            phase = "sliding"
        elif n_un == n_lifted:
            phase = "stuck"
        else:
            phase = "fast" if vmax > self.fast_rate else "creep"
        self.steps_by_phase[phase] += 1

    def _record_row(self, s, ratio, A, ax, ay, n_un, n_lifted, vmax, force_res) -> None:
        """Append the step's row of the history (:data:`HISTORY_COLUMNS`)."""
        Ku = s.extra.get("Ku")
        el = 0.5 * float(s.u @ (Ku if Ku is not None else self.ops.K @ s.u))
        ke = 0.5 * float((self.ops.m * s.v) @ s.v)
        W = self.W
        self.rows.append((s.step, s.t, s.dt, s.U, s.F_T, self.F_N, ratio, A, ax, ay, self.nb - n_un, n_lifted, vmax,
                          int(self.in_event), self.cycle, W["rod"] + W["top"], el, ke, W["viscous"], W["friction"],
                          W["numerical"], s.momentum_x, force_res))

    # -- results ----------------------------------------------------------------------
    def history(self) -> dict:
        """The recorded rows as ``{column: numpy array}`` (:data:`HISTORY_COLUMNS`)."""
        cols = list(zip(*self.rows)) if self.rows else [[] for _ in HISTORY_COLUMNS]
        return {k: np.asarray(v) for k, v in zip(HISTORY_COLUMNS, cols)}

    def precursor_table(self) -> dict:
        """The catalogued precursors as columns (:data:`PRECURSOR_COLUMNS`; ``quasi_static`` as 0/1)."""
        out = {}
        for k in PRECURSOR_COLUMNS:
            vals = [p[k] for p in self.precursors]
            if k in ("index", "cycle", "quasi_static"):
                out[k] = np.asarray(vals, dtype=np.int64)
            else:
                out[k] = np.asarray(vals, dtype=float)
        return out

    def energy(self, u, v) -> dict:
        """The energy budget at the state (u, v), in E·H³ (totals).

        Parameters
        ----------
        u, v : numpy.ndarray
            the displacement and velocity of the last step.

        Returns
        -------
        dict
            ``work_in`` (rod + pressure), ``work_rod``, ``work_pressure``, ``elastic`` (½uᵀKu),
            ``kinetic`` (½vᵀMv, lumped M), ``viscous``, ``friction``, ``numerical`` (the θ-scheme's
            dissipation; 0 for BDF2), ``residual_rel`` and ``residual_rel_physical`` (the unbalance
            over ``work_in``, with and without the numerical term): the 2D block's keys, computed
            by :meth:`frictionfem.block.observables.Observer.energy`.
        """
        return _Observer2D.energy(self, u, v)

    def base_maps(self) -> dict:
        """The base just before, at the start and at the end of every bulk slip, as arrays for
        ``base_maps.npz``.

        Returns
        -------
        dict
            ``x``, ``y``, ``trib`` per friction node; per bulk slip (first axis) ``cycle``,
            ``nucleation_x``, ``nucleation_y``, ``ended`` and, for ``before`` (the last step before
            the bulk slip started, whose slipped area is ``A_c``), ``start`` (its first step) and
            ``end`` (the step it ended): ``step_*``, ``t_*``, ``U_*``, ``state_*`` (int8, 0 stuck /
            1 slipping / 2 lifted), ``slip_*`` and ``slip_rate_*`` (per node; first axis the bulk
            slip).  A bulk slip that has not ended has step −1, NaN end values and end state −1.
            ``switch_t`` (per bulk slip and node): the time the node's unstuck spell that the bulk slip
            found began, i.e. when the front (precursor or bulk) passed it: an x–y map of front arrival.
            Per catalogued precursor (first axis, in the order of ``precursors``), the base at the
            step of its largest A: ``precursor_step``, ``precursor_t``, ``precursor_U``,
            ``precursor_state``, ``precursor_slip``, ``precursor_slip_rate``.
        """
        n, nb = len(self.maps), self.nb
        out = {"x": self.ops.base_xy[:, 0].copy(), "y": self.ops.base_xy[:, 1].copy(), "trib": self.ops.trib.copy(),
               "cycle": np.array([e["cycle"] for e in self.events], dtype=np.int64),
               "nucleation_x": np.array([e["nucleation_x"] for e in self.events], dtype=float),
               "nucleation_y": np.array([e["nucleation_y"] for e in self.events], dtype=float),
               "ended": np.array(["end" in m for m in self.maps], dtype=bool)}
        out["switch_t"] = np.full((n, nb), np.nan)
        for i, m in enumerate(self.maps):
            if "switch_t" in m:
                out["switch_t"][i] = m["switch_t"]
        for when in ("before", "start", "end"):
            out[f"step_{when}"] = np.full(n, -1, dtype=np.int64)
            out[f"t_{when}"] = np.full(n, np.nan)
            out[f"U_{when}"] = np.full(n, np.nan)
            out[f"state_{when}"] = np.full((n, nb), -1, dtype=np.int8)
            out[f"slip_{when}"] = np.full((n, nb), np.nan)
            out[f"slip_rate_{when}"] = np.full((n, nb), np.nan)
            for i, m in enumerate(self.maps):
                if when in m:
                    rec = m[when]
                    out[f"step_{when}"][i] = rec["step"]
                    out[f"t_{when}"][i], out[f"U_{when}"][i] = rec["t"], rec["U"]
                    out[f"state_{when}"][i] = rec["state"]
                    out[f"slip_{when}"][i] = rec["slip"]
                    out[f"slip_rate_{when}"][i] = rec["slip_rate"]
        pm = self.precursor_maps
        out["precursor_step"] = np.array([m["step"] for m in pm], dtype=np.int64)
        out["precursor_t"] = np.array([m["t"] for m in pm], dtype=float)
        out["precursor_U"] = np.array([m["U"] for m in pm], dtype=float)
        out["precursor_state"] = np.array([m["state"] for m in pm], dtype=np.int8).reshape(len(pm), nb)
        for f in ("slip", "slip_rate"):
            out[f"precursor_{f}"] = np.array([m[f] for m in pm], dtype=float).reshape(len(pm), nb)
        return out

    def summary(self) -> dict:
        """The observables for ``summary.json`` (definitions in the module docstring).

        Returns
        -------
        dict
            ``mu_M`` per cycle (cycles whose bulk slip started), ``mu_M_first``, ``mu_M_steady`` and
            ``mu_M_steady_stderr`` (the cycles after the first, as in 2D), ``U_at_mu_M``, ``F_N``;
            per bulk slip ``A_c``, ``A_c_over_A`` and ``A_c_over_LW`` (both A_c/(LW)),
            ``A_c_quasi_static`` (the 2D ℓ_c analogue), ``A_c_quasi_static_over_LW`` and
            ``A_c_quasi_static_x_extent`` (its extent along x: max − min x of its unstuck nodes); ``ell_c``
            and ``ell_c_bulk_start`` (the front along x, :meth:`front_x`, at the last quasi-static step and at
            the step before the bulk slip: the 2D ℓ_c rule row by row); ``A_c_front_over_LW`` and
            ``ell_c_front`` (the critical patch by the front rule, :func:`front_rule`); ``A_c_first``;
            ``precursors`` (:data:`PRECURSOR_COLUMNS`) and ``n_precursors``; ``events`` (per bulk slip
            its start and end, nucleation point and base-state counts); ``n_slip_events`` (started),
            ``n_slip_events_ended``, ``max_force_residual`` (and ``_rel``, over F_N),
            ``steps_by_phase``, ``fast_rate``, ``slip_threshold``, ``min_precursor_area``,
            ``n_steps``.
        """
        for e in self.events:
            e["mu_M"], e["U_at_mu_M"] = self.peak[e["cycle"]], self.peak_U[e["cycle"]]
        mu_M = [e["mu_M"] for e in self.events]
        A_c = [e["A_c"] for e in self.events]
        A_qs = [e["A_c_quasi_static"] for e in self.events]
        ms, se = steady_mu_M(mu_M)
        return {"mu_M": mu_M, "mu_M_first": mu_M[0] if mu_M else math.nan,
                "mu_M_steady": ms, "mu_M_steady_stderr": se,
                "A_c_quasi_static_x_extent": [e["A_c_quasi_static_x_extent"] for e in self.events],
                "ell_c": [e["A_c_quasi_static_front_x"] for e in self.events],
                "ell_c_bulk_start": [e["A_c_front_x"] for e in self.events],
                "U_at_mu_M": [e["U_at_mu_M"] for e in self.events], "F_N": self.F_N,
                "A_c": A_c, "A_c_first": A_c[0] if A_c else math.nan,
                "A_c_quasi_static": A_qs,
                "A_c_over_A": [a / self.LW for a in A_c], "A_c_over_LW": [a / self.LW for a in A_c],
                "A_c_quasi_static_over_LW": [a / self.LW for a in A_qs],
                "A_c_front_over_LW": [e["A_c_front"] / self.LW for e in self.events],
                "ell_c_front": [e["ell_c_front"] for e in self.events],
                "precursors": [dict(p) for p in self.precursors], "n_precursors": len(self.precursors),
                "n_slip_events": len(self.events), "n_slip_events_ended": self.n_events, "events": self.events,
                "max_force_residual": self.max_force_residual,
                "max_force_residual_rel": self.max_force_residual / self.F_N,
                "steps_by_phase": dict(self.steps_by_phase), "fast_rate": self.fast_rate,
                "slip_threshold": self.v_threshold, "min_precursor_area": self.min_precursor_area,
                "n_steps": self.n_steps, "flags": mu_M_flags(mu_M, float(getattr(self.cfg.friction, "mu_S", math.nan)))}


def front_rule(switch_t, area, W: float, H: float, t_start: float, c_s: float, dx: float, slow: float = FRONT_SLOW,
               window: float = FRONT_WINDOW):
    """The critical patch of a bulk slip by the front rule: :func:`frictionfem.fronts.critical_patch` with
    v_slow = ``slow``·c_s and a window of ``window``·H/c_s, the front's advance measured over the width
    ``W`` to one node spacing ``dx``.  Returns (the patch's nodes, its time t_c)."""
    return critical_patch(switch_t, area, W, t_start, slow * c_s, window * H / c_s, dx)


def front_rule_of_maps(maps, W: float, H: float, L: float, c_s: float, variants=((FRONT_SLOW, FRONT_WINDOW),)):
    """The front rule applied to every bulk slip of a run's ``base_maps.npz`` (its ``switch_t``, ``trib``,
    ``t_start``, ``x``, ``y``), once per (slow, window) of ``variants``.  Returns per variant a list over
    the bulk slips of (A_c/(LW), ℓ_c along x); an empty list when the maps hold no switch times."""
    if "switch_t" not in getattr(maps, "files", maps):
        return [[] for _ in variants]
    trib, x, y = np.asarray(maps["trib"]), np.asarray(maps["x"]), np.asarray(maps["y"])
    rows = rows_by_y(x, y)
    dx = float(np.min(np.diff(np.unique(np.round(x, 12)))))
    out = []
    for slow, window in variants:
        per = []
        for ts, t0 in zip(np.asarray(maps["switch_t"]), np.asarray(maps["t_start"])):
            patch, _ = front_rule(ts, trib, W, H, float(t0), c_s, dx, slow, window)
            per.append((float(trib[patch].sum()) / (L * W), rows_front_x(patch, x, rows, L)))
        out.append(per)
    return out
