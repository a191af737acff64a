"""frictionfem: why Amontons' law of friction breaks down, from junctions to blocks.

Python API of the block model::

    from frictionfem import load_config, simulate
    cfg = load_config("models/otsuki2013_2d.toml", ["loading.P_ext=0.004"])
    result = simulate(cfg, out="runs/p4")
    result.summary["mu_M_first"]
"""

from ._lazy import lazy_exports as _lazy_exports
from .schema import ConfigError

__version__ = "0.1.0"

# the block's config (and with it the friction laws and numba) loads on first use
__getattr__, __dir__ = _lazy_exports(__name__, {"Config": ".block.config", "load_config": ".block.config",
                                               "validate": ".block.config"})


def simulate(config, out=None, force=False, progress=False):
    """Run the 2D block model and return its :class:`~frictionfem.result.Result`.

    Parameters
    ----------
    config : Config
        a validated block config (:func:`load_config`).
    out : path or None
        run folder to write; ``None`` writes nothing.
    force : bool
        write into an existing non-empty run folder.
    progress : bool
        show a progress bar of the bulk slips.

    Returns
    -------
    Result
        summary, history, base x–t arrays and run folder; see :func:`frictionfem.block.run.simulate`,
        which this calls, for the contents and the exceptions it raises.
    """
    from .block.run import simulate as _simulate
    return _simulate(config, out=out, force=force, progress=progress)


__all__ = ["Config", "ConfigError", "load_config", "validate", "simulate", "__version__"]
