"""Refactoring guard, a pinned-output test and named as one.

Every model's CLI command runs a small case and its summary must equal, to round-off, the one
recorded from the code *before* the refactor (tests/data/refactor_guard.json, written by
``python tests/refactor_guard_cases.py``; CHANGES.md names the commit of each recording).  It checks no physics: it says that
moving code did not change what the code computes.  The physics is checked elsewhere, against
exact solutions and limits.

Chaotic models (the sheared granular layer) are compared on a horizon short enough that the
rounding differences between CPUs and library builds have not grown past round-off: measured,
numpy with and without its AVX-512 kernels differ by 3e-13 at the guard's horizon (and by 10 % at
t = 3500).  ``test_the_shear_guard_sees_a_small_change`` shows that the short horizon still sees a
change of one contact parameter in the sixth digit.
"""

from __future__ import annotations

import json

import pytest

from refactor_guard_cases import CASES, DATA, close, run_case

RECORDED = json.loads(DATA.read_text())


@pytest.mark.parametrize("name", list(CASES))
def test_outputs_equal_those_recorded_before_the_refactor(name, tmp_path):
    new = run_case(name, tmp_path / name)
    bad = close(new, RECORDED[name])
    assert not bad, f"{name}: {len(bad)} differences, first: " + "; ".join(bad[:8])


def test_the_guard_can_fail():
    """The comparison flags a change in the 7th significant digit of a nested value."""
    rec = RECORDED["block_implicit"]
    changed = json.loads(json.dumps(rec))
    changed["mu_M"][0] *= 1 + 1e-7
    assert close(changed, rec) and not close(rec, rec)
    dropped = {k: v for k, v in rec.items() if k != "n_steps"}
    assert close(dropped, rec) and not close({**rec, "new_key": 1.0}, rec)      # additions only


def test_the_shear_guard_sees_a_small_change(tmp_path):
    """On the guard's short horizon, a restitution coefficient changed by 1e-6 (relative) moves the
    sheared layer's summary past the comparison's tolerance: the horizon is not too short to guard."""
    new = run_case("shear", tmp_path / "shear", extra=("contact.e_n=0.5000005",))
    assert close(new, RECORDED["shear"])
