"""The event logic of the block observables on a hand-made sequence of steps.

A synthetic interface of 9 base nodes goes through: a precursor that grows from the pushed
edge and heals, a second one that reaches further, a bulk slip (every node unstuck), the
re-sticking from the leading edge with the trailing zone last, and a new loading.  Every
number asserted follows from the sequence itself.
"""

from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest
import scipy.sparse as sp

from frictionfem.block.observables import Observer
from frictionfem.block.steppers import StepState

NB = 9
L = 4.0
X = np.linspace(0.0, L, NB)


def _ops():
    n = 2 * NB
    return NS(base_xcoord=X, trib=np.full(NB, L / (NB - 1)), K=sp.eye(n, format="csr"), m=np.ones(n),
              base_x=np.arange(0, n, 2), x_dofs=np.arange(0, n, 2), L=L, nx=NB - 1, H=1.0, nz=2)


def _cfg():
    return NS(geometry=NS(L=L), loading=NS(P_ext=0.01, V=1e-4), friction=NS(v_c=1e-3),
              output=NS(history_every=1), fronts=NS(threshold=1e-6, smoothing=0.25))


def _step(k, t, ratio, unstuck, vmax=5e-5):
    F_N = 0.01 * L
    state = np.where(np.asarray(unstuck, bool), 1, 0).astype(np.int8)
    n = 2 * NB
    return StepState(step=k, t=t, dt=1.0, u=np.zeros(n), v=np.zeros(n), U=1e-4 * t, F_T=ratio * F_N, P=0.01,
                     f_base=np.zeros(NB), N_base=np.full(NB, 0.01 * L / NB),
                     v_base=np.where(state != 0, vmax, 0.0), state=state)


def _run():
    obs = Observer(_ops(), _cfg(), t_push=0.0)
    seq = []
    z = [0] * NB
    # cycle 0: stuck, then a precursor to node 3 that heals, then one to node 5 that heals
    seq += [(0.10, z)] * 2
    seq += [(0.15, [1, 0, 0, 0, 0, 0, 0, 0, 0]), (0.18, [1, 1, 1, 1, 0, 0, 0, 0, 0]), (0.19, [1, 0, 0, 0, 0, 0, 0, 0, 0])]
    seq += [(0.22, [1, 1, 1, 1, 1, 1, 0, 0, 0]), (0.25, [0] * NB)]
    # the peak, then bulk sliding
    seq += [(0.30, [1, 1, 1, 1, 1, 1, 1, 1, 0]), (0.32, [1] * NB), (0.20, [1] * NB)]
    # re-sticking from the leading edge: fewer than half unstuck ends the event, trailing last
    seq += [(0.15, [1, 1, 1, 1, 0, 0, 0, 0, 0]), (0.14, [1, 1, 0, 0, 0, 0, 0, 0, 0]), (0.14, [0] * NB)]
    # cycle 1: a precursor to node 2, then bulk again at a lower peak
    seq += [(0.20, [1, 1, 1, 0, 0, 0, 0, 0, 0]), (0.21, [0] * NB), (0.28, [1] * NB), (0.13, [0] * NB)]
    for k, (r, u) in enumerate(seq):
        obs.observe(_step(k + 1, float(k + 1), r, u))
    return obs


def test_cycles_peaks_and_events():
    s = _run().summary()
    assert s["n_slip_events"] == 2 and s["n_slip_events_ended"] == 2
    assert s["mu_M"] == pytest.approx([0.32, 0.28])
    assert s["mu_M_first"] == pytest.approx(0.32)
    assert s["mu_M_steady"] == pytest.approx(0.28)


def test_precursors_grow_from_the_pushed_edge_and_heal():
    s = _run().summary()
    pre = s["precursors"]
    # cycle 0: to nodes 3 and 5 (fronts at the midpoints 1.75 and 2.75); the healing tail after
    # the bulk slip is not a precursor; cycle 1: to node 2 (front 1.25)
    assert [(p["cycle"], p["length"]) for p in pre] == [(0, 1.75), (0, 2.75), (1, 1.25)]


def test_front_restarts_after_the_trailing_zone_restuck():
    obs = _run()
    h = {k: np.asarray(v) for k, v in obs.hist.items()}
    # during the re-sticking tail (steps 11-12) the new cycle's front is not counted yet
    assert h["ell"][10] == 0.0 and h["ell"][11] == 0.0
    # in cycle 1 the front reaches 1.25 with the precursor, then L in the bulk slip
    assert h["ell"][13] == pytest.approx(1.25)
    assert h["in_event"].tolist().count(1) >= 3


def test_xt_arrays_thinned_to_their_memory_cap_keeping_event_rows():
    """Past output.xt_max_mb the x-t rows are thinned by two (event rows always kept), so the
    map stays inside its cap and covers the whole run at a uniform, coarser stride."""
    row_bytes = NB * (4 * 8 + 2) + 8
    cap_rows = 40
    cfg = _cfg()
    cfg.output = NS(history_every=1, xt_every=1, xt_max_mb=cap_rows * row_bytes / 2 ** 20)
    capped, full = Observer(_ops(), cfg, t_push=0.0), Observer(_ops(), _cfg(), t_push=0.0)
    n = 1000
    for k in range(n):
        # stuck loading with a short precursor (an event row) every 97 steps
        unstuck = [1, 1, 1, 0, 0, 0, 0, 0, 0] if k % 97 in (50, 51) else [0] * NB
        for obs in (capped, full):
            obs.observe(_step(k + 1, float(k + 1), 0.1 + 1e-4 * k, unstuck))
    t_full, t_cap = np.asarray(full.iface["t"]), np.asarray(capped.iface["t"])
    assert t_full.size == n
    event_t = {p["t"] for p in full.precursors}
    assert len(event_t) >= 9
    assert event_t <= set(t_cap.tolist())                       # event rows survive
    assert set(t_cap.tolist()) <= set(t_full.tolist())          # nothing invented
    assert np.all(np.diff(t_cap) > 0)
    assert t_cap.size * row_bytes <= (cap_rows + len(event_t)) * row_bytes
    assert t_cap[0] == t_full[0] and t_cap[-1] >= 0.9 * t_full[-1]  # the whole run is covered
    plain = np.array(sorted(set(t_cap.tolist()) - event_t))
    gaps = np.diff(plain)[1:]                # (the first row is step 1, then multiples of the stride)
    assert np.all(gaps == capped._xt_stride) and capped._xt_stride > 1
    # the rows kept are the rows recorded
    i = np.searchsorted(t_full, t_cap)
    assert np.array_equal(np.asarray(full.iface["stuck"])[i], np.asarray(capped.iface["stuck"]))


def test_ell_c_is_nan_when_the_trailing_node_never_sticks_in_a_cycle():
    """After a bulk slip the trailing node may keep creeping until the next one (seen at
    H/20 and H/40 in the reference model): that cycle has no front from a stuck edge, so its
    ℓ_c must be NaN (not 0), while μ_M is still its peak."""
    obs = Observer(_ops(), _cfg(), t_push=0.0)
    z = [0] * NB
    seq = [(0.10, z), (0.15, [1, 0, 0, 0, 0, 0, 0, 0, 0]), (0.20, [1, 1, 1, 0, 0, 0, 0, 0, 0]),
           (0.30, [1] * NB), (0.20, [1] * NB),
           # the event ends with the trailing node still slipping, and it never sticks again
           (0.15, [1, 1, 0, 0, 0, 0, 0, 0, 0]), (0.18, [1, 0, 0, 0, 0, 0, 0, 0, 0]),
           (0.22, [1, 1, 1, 1, 0, 0, 0, 0, 0]), (0.26, [1] * NB), (0.13, [1, 0, 0, 0, 0, 0, 0, 0, 0])]
    for k, (r, u) in enumerate(seq):
        obs.observe(_step(k + 1, float(k + 1), r, u))
    s = obs.summary()
    assert s["mu_M"] == pytest.approx([0.30, 0.26])
    assert s["ell_c"][0] == pytest.approx(0.5 * (X[2] + X[3]))
    assert np.isnan(s["ell_c"][1]) and np.isnan(s["ell_c_two_line"][1])
