"""The 1D law study (studies/law_oned.py --quick, the CI size): it runs end to end and its outputs
obey the physics every point must obey (checked against limits, not against numbers it produced)."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "studies"))


@pytest.mark.slow
def test_law_oned_quick(tmp_path, capsys):
    import law_oned
    law_oned.main(["--quick", "--out", str(tmp_path), "--jobs", "2"])
    out = capsys.readouterr().out
    for name in ("results.csv", "law_oned.png", "fits.json", "collapse.json", "convergence.json", "routes.json"):
        assert (tmp_path / name).is_file(), name
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    q = law_oned.QUICK
    assert len(rows) == len(law_oned.PROFILES) * len(q["lengths"]) * len(q["pl2"])
    for r in rows:
        assert r["status"] == "ok", r
        mus = [float(m) for m in r["mu_M_cycles"].split()]
        assert len(mus) == q["n_slip"]
        # every peak between the kinetic and the static coefficient; the linear theory a lower bound
        assert all(0.1 < m <= 0.38 + 1e-9 for m in mus), mus
        assert float(r["mu_M_linear_theory"]) < float(r["mu_M_steady"])
        assert 0.1 <= float(r["mu_M_theory"]) <= 0.38
        assert float(r["F_N"]) == pytest.approx(float(r["P_ext"]) * float(r["L"]))
        assert float(r["ell_c_theory"]) < float(r["L"]) / 2          # the quick grid is in the fit range
    # μ_M falls with the load at fixed L and profile (the plateau is left behind)
    for prof in law_oned.PROFILES:
        for L in q["lengths"]:
            s = sorted([r for r in rows if r["profile"] == prof and float(r["L"]) == L], key=lambda r: float(r["F_N"]))
            m = np.array([float(r["mu_M_steady"]) for r in s])
            assert np.all(np.diff(m) < 0), (prof, L, m)
    fits = json.loads((tmp_path / "fits.json").read_text())
    assert len(fits) == len(law_oned.PROFILES) * len(q["lengths"])
    for g in fits:
        assert g["status"] == "ok" and g["n"] == len(q["pl2"]) and g["range"]["rule"] == "ell_c_theory < L/2"
        assert g["a_ci"][0] <= g["a"] <= g["a_ci"][1] and g["a"] < 0
    col = json.loads((tmp_path / "collapse.json").read_text())
    for prof, res in col.items():
        assert [e["variable"] for e in res] and sorted(e["variable"] for e in res) == sorted(law_oned.COLLAPSE_VARS)
        rms = [e["rms_ln_residual"] for e in res]
        assert rms == sorted(rms)
    assert "resolution: mu_M_steady at (dx, dt_max) and at (dx/2, dt_max/2)" in out
    conv = json.loads((tmp_path / "convergence.json").read_text())
    assert conv and all(c["fine"]["n_nodes"] == 2 * (c["coarse"]["n_nodes"] - 1) + 1 for c in conv)
    for c in conv:
        # both resolutions from their own long runs, dt_max halved, every cycle counted
        assert c["fine"]["dt_max"] == pytest.approx(c["coarse"]["dt_max"] / 2)
        assert c["coarse"]["dt_max"] == pytest.approx(law_oned.dt_max_rule(c["P_ext_L2"]))
        assert c["coarse"]["n_cycles"] == c["fine"]["n_cycles"] == q["conv_slip"]
        m0, m1 = c["coarse"]["mu_M_steady"], c["fine"]["mu_M_steady"]
        assert c["rel_change"] == pytest.approx((m1 - m0) / m0)
        se = np.hypot(c["coarse"]["stderr"], c["fine"]["stderr"]) / m0
        assert c["rel_change_stderr"] == pytest.approx(se) and se > 0
        assert c["verdict"] == law_oned._verdict(c["rel_change"], se)
    assert "pooled (" in out


def test_dt_max_rule_and_verdict():
    """The study's dt_max: the model's 0.05 up to P_ext L^2 = 0.5, then proportional to P_ext L^2; the
    0.5 % verdict at 95 % (1.96 standard errors) on either side."""
    import law_oned
    from frictionfem.oned.config import load_config
    assert law_oned.DT_MAX_BASE == load_config(law_oned.MODEL).solver.dt_max
    for pl2 in (0.03, 0.1, 0.5):
        assert law_oned.dt_max_rule(pl2) == law_oned.DT_MAX_BASE
    assert law_oned.dt_max_rule(1.0) == pytest.approx(0.1)
    assert law_oned.dt_max_rule(3.0) == pytest.approx(0.3)
    assert law_oned._verdict(0.001, 0.001) == "<= 0.5 % (95 %)"
    assert law_oned._verdict(-0.008, 0.001) == "> 0.5 % (95 %)"
    assert law_oned._verdict(0.003, 0.002) == "not resolved at 0.5 %"
    pc = law_oned.pooled_change([{"rel_change": 0.01, "rel_change_stderr": 0.01},
                                 {"rel_change": 0.0, "rel_change_stderr": 0.01}])
    assert pc["rel_change"] == pytest.approx(0.005) and pc["rel_change_stderr"] == pytest.approx(0.01 / np.sqrt(2))
