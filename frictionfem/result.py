"""The result of one run, shared by every model kind (block, 1D sheet): sweeps, plots and the
CLI treat them alike."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Result:
    """Everything a run produced (the run folder holds the same).

    Units: lengths in H, stresses in E, velocities in √(E/ρ), times in H√(ρ/E).

    Attributes
    ----------
    config : object
        the resolved, validated config of the run.
    summary : dict
        what ``summary.json`` holds: ``mu_M`` (per cycle), ``mu_M_first``, ``mu_M_steady``,
        ``ell_c``, ``ell_c_two_line``, ``precursors``, ``events``, ``F_N``, ``energy``,
        ``n_steps``, ``wall_time_s``, ``stop_reason``, …
    history : dict
        one numpy array per ``history.csv`` column, one value per recorded step (``t``, ``U``,
        ``F_T``, ``F_N``, ``ratio`` = F_T/F_N, ``ell``, ``in_event``, ``cycle``, energies, …).
    interface : dict
        the base x–t arrays of ``interface.npz``: ``x`` (nodes), ``t`` (rows), ``slip``,
        ``slip_rate``, ``tau``, ``p``, ``stuck``, ``lifted`` (rows × nodes).
    run_dir : pathlib.Path or None
        the run folder, or ``None`` for a run that wrote nothing.
    timing : dict
        wall time in seconds by phase (assembly, stepping, observables, output, …).
    """

    config: object
    summary: dict
    history: dict
    interface: dict
    run_dir: Path | None = None
    timing: dict = field(default_factory=dict)
