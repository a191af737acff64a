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
