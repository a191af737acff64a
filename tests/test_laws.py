"""Every registered friction law through every integrator: the implicit block, the
explicit block and the 1D sheet each run a small case with the law, and the base tractions they
record must obey that law node by node.

Where a base node slips (in contact, not stuck, |v| > 0) the integrator must give
|τ| = μ(|v|) p with μ the configured law, to the solver's tolerance (exact stick/slip: the
implicit base Newton converges to 1e-10 of μ_S N, the explicit and 1D updates are closed forms
or Newton to 1e-14); where it sticks, |τ| <= μ_S p.  The laws differ by ~1e-3 at the slip rates
these runs reach, so a run that used any other law fails, and the test checks that too.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from frictionfem import load_config, simulate
from frictionfem.friction import LAWS, mu
from frictionfem.oned.config import load_config as load_oned
from frictionfem.oned.model import simulate as simulate_oned

MU = dict(mu_S=0.38, mu_K=0.1, v_c=4.81e-4)
BLOCK = ["geometry.L=1", "mesh.element_size=0.25", "loading.n_slip_events=1", "loading.V=1e-4",
         "loading.ramp_time=2", "loading.preload_time=2", "output.vtk=false", "output.plots=false"]
ONED = ["geometry.L=1", "loading.n_slip_events=1", "oned.n_nodes=21", "loading.V=1e-4", "loading.ramp_time=5",
        "output.plots=false"]
#: |τ/p − μ(|v|)| allowed: the implicit base solve stops at 1e-10 μ_S N; the others are exact to round-off
TOL = {"implicit": 1e-8, "explicit": 1e-12, "oned": 1e-12}


def _run(integrator: str, law: str) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # the start-up wave warning of these short ramps
        if integrator == "oned":
            return simulate_oned(load_oned("models/oned_otsuki2013.toml", ONED + [f"friction.law={law}"])).interface
        cfg = load_config("models/otsuki2013_2d.toml", BLOCK + [f"friction.law={law}", f"solver.integrator={integrator}"])
        return simulate(cfg).interface


def _misfit(fi: dict, law: str) -> tuple[int, float, float]:
    """(slipping samples, max |τ/p − μ_law(|v|)|, max τ/p over stuck samples)."""
    v, tau, p = np.abs(fi["slip_rate"]), np.abs(fi["tau"]), fi["p"]
    stuck = fi["stuck"].astype(bool)
    lifted = fi["lifted"].astype(bool) if "lifted" in fi else np.zeros_like(stuck)
    slip = (v > 0) & (p > 0) & ~stuck & ~lifted
    err = np.abs(tau[slip] / p[slip] - mu(v[slip], law, **MU))
    hold = stuck & (p > 0)
    return int(slip.sum()), float(err.max()), float(np.max(tau[hold] / p[hold], initial=0.0))


@pytest.mark.parametrize("integrator", ["implicit", "explicit", "oned"])
@pytest.mark.parametrize("law", LAWS)
def test_every_integrator_obeys_every_registered_law_at_the_base(law, integrator):
    fi = _run(integrator, law)
    n, err, held = _misfit(fi, law)
    assert n >= 100, f"only {n} slipping samples: the case does not exercise the law"
    assert err <= TOL[integrator], f"{integrator}/{law}: slipping nodes off the law by {err:.3g}"
    assert held <= MU["mu_S"] * (1 + 1e-9), f"{integrator}/{law}: a stuck node carries tau/p = {held}"
    # the tractions discriminate between laws: read against any other law they fail
    for other in LAWS:
        if other != law:
            assert _misfit(fi, other)[1] > 100 * TOL[integrator], f"{law} indistinguishable from {other}"
