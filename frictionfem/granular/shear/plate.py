"""The plate and the walls in both DEM step engines (the serial
:func:`~frictionfem.granular.shear.model.advance` and the parallel
:func:`~frictionfem.granular.shear.parallel.advance_parallel`): the plate's half-kicks and drift, the
wall and spring sums of a step, and the columns of the sampled record the engines write.
"""

from __future__ import annotations

import math

from numba import njit

#: columns of the sampled record
REC_FIELDS = ("t", "drive", "X", "Y", "VX", "F_spring", "F_spring_mean", "F_bottom_x_mean", "F_bottom_y_mean",
              "F_plate_y_mean", "kinetic", "n_contacts", "max_overlap")
_NREC = len(REC_FIELDS)


@njit(cache=True)
def _plate_kick_drift(n_wall_end, N, half, dt, Lx, plate, bx, by, x, y, vx, vy, vpx, vpy, wp):
    """The plate's first half-kick and drift (both engines): plate = [X, Y, VX, VY, AX, AY], and every
    plate grain placed at its glued offset (bx, by) from it, moving with it (predicted velocity for the
    tangential law in vpx, vpy; no rotation)."""
    plate[2] += half * plate[4]
    plate[3] += half * plate[5]
    pvx = plate[2] + half * plate[4]
    pvy = plate[3] + half * plate[5]
    plate[0] += dt * plate[2]
    plate[1] += dt * plate[3]
    X = plate[0]
    ox = X - Lx * math.floor(X / Lx)
    for i in range(n_wall_end, N):
        xn = bx[i] + ox
        if xn >= Lx:
            xn -= Lx
        x[i] = xn
        y[i] = by[i] + plate[1]
        vx[i] = plate[2]
        vy[i] = plate[3]
        vpx[i] = pvx
        vpy[i] = pvy
        wp[i] = 0.0


@njit(cache=True)
def _walls_and_plate(n_free, n_wall_end, N, has_plate, ks, pp, vdrive, t, Mp, W, half, fx, fy, vx, vy, plate, acc):
    """The second half-kick of the plate and the step's wall sums (both engines): the force on the
    bottom wall, the spring force on the plate, its acceleration and velocity (given to every plate
    grain), accumulated into ``acc`` = [spring, bottom x, bottom y, plate y, steps]; returns the spring force."""
    fbx = 0.0
    fby = 0.0
    for i in range(n_free, n_wall_end):
        fbx += fx[i]
        fby += fy[i]
    fsp = 0.0
    fpy = 0.0
    if has_plate:
        fpx = 0.0
        for i in range(n_wall_end, N):
            fpx += fx[i]
            fpy += fy[i]
        fsp = ks * (pp[4] + vdrive * t - plate[0])
        plate[4] = (fsp + fpx) / Mp
        plate[5] = (fpy - W) / Mp
        plate[2] += half * plate[4]
        plate[3] += half * plate[5]
        for i in range(n_wall_end, N):
            vx[i] = plate[2]
            vy[i] = plate[3]
    acc[0] += fsp
    acc[1] += fbx
    acc[2] += fby
    acc[3] += fpy
    acc[4] += 1.0
    return fsp
