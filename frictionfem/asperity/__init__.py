"""Meso scale: many junctions (Greenwood–Williamson and its extensions).

Python API::

    from frictionfem.asperity import Surface, hertz_law, totals, separation_for_load
    law = hertz_law(R=1.0, E_star=1.0, shear_strength=0.1, junction="incommensurate")
    surf = Surface("gaussian", sigma1=0.01, sigma2=0.005, N=1.0)
    t = totals(d, surf, law)          # {"d", "A", "W", "F", "mu"} arrays over d
    d = separation_for_load(W, surf, law)

Modules: :mod:`.gw` (the tail integrals F_n, closed forms), :mod:`.junction` (laws, totals,
joint height/radius quadrature), :mod:`.montecarlo` (correlated summit heights),
:mod:`.config`, :mod:`.run` (config -> table, summary and run folder) and :mod:`.cli` (``frictionfem gw``).
"""

from .._lazy import lazy_exports as _lazy_exports

_HOMES = {**dict.fromkeys(["F_n", "classic_gw", "combined_sigma", "exponential_ratio", "exponential_totals",
                           "gaussian_totals"], ".gw"),
          **dict.fromkeys(["JUNCTIONS", "JunctionLaw", "Surface", "hertz_law", "separation_for_load",
                           "single_junction", "totals", "totals_lognormal_radii"], ".junction"),
          **dict.fromkeys(["ensemble_totals", "gaussian_field"], ".montecarlo")}
# the modules (scipy with them) load on first use of a name
__getattr__, __dir__ = _lazy_exports(__name__, _HOMES)

__all__ = list(_HOMES)
