"""The result of one run, shared by every model kind (block, 1D sheet): sweeps, plots and the
CLI treat them alike."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Result:
    """Everything a run produced (the run folder holds the same): the resolved config, the
    summary (``mu_M``, ``mu_M_first``, ``ell_c``, ``precursors``, …), the history columns and
    the base x–t arrays."""

    config: object
    summary: dict
    history: dict
    interface: dict
    run_dir: Path | None = None
    timing: dict = field(default_factory=dict)
