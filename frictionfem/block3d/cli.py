"""``frictionfem run CONFIG`` for a config with ``[meta] model = "block3d"``: the 3D block.

:func:`block3d_command` is the command body (``frictionfem run`` dispatches to it, see
:func:`is_block3d`); it can also be called directly.  The run and its folder are
:func:`frictionfem.block3d.run.simulate`.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..cli_options import model_command

__all__ = ["block3d_command", "is_block3d"]


def is_block3d(config, sets=None) -> bool:
    """True when the TOML file ``config`` (with the ``--set`` overrides ``sets``) selects the 3D block by
    ``[meta] model = "block3d"``; False for any other file, or one that cannot be read (the 2D
    command then reports the problem).

    Parameters
    ----------
    config : path
        the TOML model file.
    sets : list of str or None
        ``section.key=value`` overrides.

    Returns
    -------
    bool
        whether the 3D model is meant.
    """
    from .config import MODEL
    model = None
    try:
        model = tomllib.loads(Path(config).read_text(encoding="utf-8")).get("meta", {}).get("model")
    except (OSError, ValueError, AttributeError):
        pass
    for s in sets or []:
        key, sep, value = s.partition("=")
        if sep and key.strip() == "meta.model":
            try:
                model = tomllib.loads("v = " + value.strip())["v"]
            except ValueError:
                model = value.strip()
    return model == MODEL


def _report(s, quiet):
    mu = ", ".join(f"{m:.4f}" for m in s["mu_M"])
    ac = ", ".join(f"{a:.4g}" for a in s["A_c"])
    qs = ", ".join(f"{a:.4g}" for a in s["A_c_quasi_static"])
    yield (f"F_N = {s['F_N']:.4g}; mu_M per cycle = [{mu}]; mu_M_first = {s['mu_M_first']:.4f}; "
           f"A_c per bulk slip = [{ac}]; A_c_quasi_static = [{qs}]; precursors: {s['n_precursors']}")
    yield (f"bulk slips: {s['n_slip_events']} (stop: {s['stop_reason']}); DOFs: {s['ndof']}; steps: {s['n_steps']}; "
           f"wall time: {s['wall_time_s']:.1f} s")
    for flag in s.get("flags") or []:
        yield "flag: " + flag


def _stops():
    from ..block.interface import InterfaceNotConverged, TensileContact
    return {TensileContact: "{e}", InterfaceNotConverged: "{e}"}


_DOC = "Run the 3D viscoelastic block with a 2D frictional interface and write a run folder."
def _preamble(cfg):
    """The accuracy setting the run will use (first line of the output), as in 2D."""
    from ..block.accuracy import describe, resolve
    yield describe(cfg, resolve(cfg))


block3d_command = model_command("block3d", __package__, "simulate", "models/iwashita2023_3d.toml", _report, _DOC,
                                stops=_stops, preamble=_preamble)
