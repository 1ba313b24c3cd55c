"""The global sums of a diagnostics row in one compiled pass over the particles.

A diagnostics row is written after every step (``output.diagnostics_every_steps = 1`` in the
collision presets), and most steps of a run with sinks move a few particles of many: there the
row's numpy expressions (predicted velocities, concatenations with the sinks, a cross product,
five reductions over N) cost several times the step itself. :func:`row_sums` computes the same
quantities in one pass without temporaries:

* E_kin = 1/2 sum m |v~|^2 over gas and sinks, E_therm = sum m u~ over the gas (thesis eq. 3.47),
* p = sum m v~, L = sum m x x v~ (gas and sinks), rho_max over the gas,

with v~_i = v_i + a_i (t - t_begin_i) and u~_i = u_i + (du/dt)_i (t - t_begin_i), the block-step
prediction of :func:`cloudsph.io.diagnostics.predicted_gas_state`. The sums run over blocks of
:data:`BLOCK` particles whose partial sums are then added, so the round-off grows like that of a
pairwise sum (numpy's), not like that of one long running sum.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: particles per partial sum
BLOCK = 256


@njit(cache=True, fastmath=False)
def _gas_sums(mass, position, velocity, acceleration, energy, dudt, since, out):
    """Add the terms of particles (gas, or sinks with u = 0) to ``out`` = [2 E_kin, E_therm,
    p_x, p_y, p_z, L_x, L_y, L_z]. ``since`` (t - t_begin per particle) of length 0: the stored,
    unpredicted v and u."""
    n = mass.shape[0]
    predicted = since.shape[0] == n
    part = np.zeros(8)
    for start in range(0, n, BLOCK):
        part[:] = 0.0
        for i in range(start, min(start + BLOCK, n)):
            m = mass[i]
            vx, vy, vz = velocity[i, 0], velocity[i, 1], velocity[i, 2]
            u = energy[i]
            if predicted:
                s = since[i]
                vx = vx + acceleration[i, 0] * s
                vy = vy + acceleration[i, 1] * s
                vz = vz + acceleration[i, 2] * s
                u = u + dudt[i] * s
            x, y, z = position[i, 0], position[i, 1], position[i, 2]
            part[0] += m * (vx * vx + vy * vy + vz * vz)
            part[1] += m * u
            part[2] += m * vx
            part[3] += m * vy
            part[4] += m * vz
            part[5] += m * (y * vz - z * vy)
            part[6] += m * (z * vx - x * vz)
            part[7] += m * (x * vy - y * vx)
        for k in range(8):
            out[k] += part[k]


@njit(cache=True, fastmath=False)
def _max(values):
    best = -np.inf
    for i in range(values.shape[0]):
        if values[i] > best:
            best = values[i]
    return best


def row_sums(gas, sinks, integrator=None):
    """(E_kin, E_therm, p (3,), L (3,), rho_max) of gas + sinks at the row's time (module doc), in
    code units. ``integrator`` None: the stored v and u (a problem without block steps)."""
    out = np.zeros(8)
    if integrator is None:
        since = np.zeros(0)
        acc = np.zeros((0, 3))
        dudt = np.zeros(0)
    else:
        since = (integrator.t_int - integrator.t_begin) * integrator.tick
        acc, dudt = integrator.acceleration, integrator.dudt
    _gas_sums(np.ascontiguousarray(gas.mass, dtype=np.float64),
              np.ascontiguousarray(gas.position, dtype=np.float64),
              np.ascontiguousarray(gas.velocity, dtype=np.float64),
              np.ascontiguousarray(acc, dtype=np.float64),
              np.ascontiguousarray(gas.internal_energy, dtype=np.float64),
              np.ascontiguousarray(dudt, dtype=np.float64),
              np.ascontiguousarray(since, dtype=np.float64), out)
    if sinks.n:  # point masses: no thermal energy (u = 0 adds exact zeros), no prediction
        _gas_sums(np.ascontiguousarray(sinks.mass, dtype=np.float64),
                  np.ascontiguousarray(sinks.position, dtype=np.float64),
                  np.ascontiguousarray(sinks.velocity, dtype=np.float64), np.zeros((0, 3)),
                  np.zeros(sinks.n), np.zeros(0), np.zeros(0), out)
    rho_max = float(_max(np.ascontiguousarray(gas.density, dtype=np.float64))) if gas.n else 0.0
    return 0.5 * out[0], out[1], out[2:5].copy(), out[5:8].copy(), rho_max
