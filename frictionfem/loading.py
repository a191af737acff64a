"""The loading programme shared by the models: smooth ramps of pressure and rod velocity."""

from __future__ import annotations

import numpy as np
from numba import njit


def smoothstep(s):
    """0 for s <= 0, 1 for s >= 1, s²(3 − 2s) between (C¹)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


@njit(cache=True)
def ramp_displacement(tau: float, V: float, ramp: float) -> float:
    """Rod displacement τ after the start when its velocity rises as V·smoothstep(τ/ramp)
    (compiled, so that the explicit kernel calls the same function)."""
    if tau <= 0.0:
        return 0.0
    if ramp <= 0.0:
        return V * tau
    s = tau / ramp
    if s < 1.0:
        return V * ramp * (s ** 3 - 0.5 * s ** 4)
    return V * ramp * (0.5 + (s - 1.0))
