"""Which gas particles lie within a radius of some sink: one compiled pass over the gas.

The accretion check runs after every block step, and a step of a run with sinks often moves no gas
particle at all; the numpy form (a minimum-image difference array per sink, then its squared
norms) cost about a millisecond per step at N = 36 000, most of a sink-only step. This kernel does
the same arithmetic, particle by particle: ``d = x_i - X_s``, on periodic axes
``d -= L rint(d / L)`` (the minimum image of :func:`cloudsph.sinks.accretion.relative`), and
``d_x^2 + d_y^2 + d_z^2 < r_s^2``.

:func:`ball_members` is the search of the accretion step among those few particles: a direct
loop with the arithmetic of :func:`cloudsph.tree.neighbours.gather_ball` (``d = X_s - x_j``,
minimum image, ``|d|^2 < R^2``), so it returns the same particles as a tree search, without
building a tree for a handful of them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cloudsph.boundaries import minimum_image


@njit(cache=True, fastmath=False)
def _near(gas_pos, sink_pos, radius2, period, out):
    n, s = gas_pos.shape[0], sink_pos.shape[0]
    # the box around all the sinks' spheres on the open axes: a particle outside it on one
    # such axis is within no sink's radius (|d_axis| >= r for every sink), so it is skipped
    # with three comparisons instead of S distance tests; the box is widened by 1e-4 r (far more
    # than the rounding of X +- r), so the result is the same
    lo = np.full(3, -np.inf)
    hi = np.full(3, np.inf)
    if s:
        for a in range(3):
            if period[a] == 0.0:
                lo[a] = np.inf
                hi[a] = -np.inf
                for k in range(s):
                    r = 1.0001 * np.sqrt(radius2[k])
                    lo[a] = min(lo[a], sink_pos[k, a] - r)
                    hi[a] = max(hi[a], sink_pos[k, a] + r)
    for i in range(n):
        if (gas_pos[i, 0] <= lo[0] or gas_pos[i, 0] >= hi[0] or gas_pos[i, 1] <= lo[1]
                or gas_pos[i, 1] >= hi[1] or gas_pos[i, 2] <= lo[2] or gas_pos[i, 2] >= hi[2]):
            continue
        for k in range(s):
            dx = minimum_image(gas_pos[i, 0] - sink_pos[k, 0], period[0])
            dy = minimum_image(gas_pos[i, 1] - sink_pos[k, 1], period[1])
            dz = minimum_image(gas_pos[i, 2] - sink_pos[k, 2], period[2])
            if dx * dx + dy * dy + dz * dz < radius2[k]:
                out[i] = True
                break


def near_sinks(gas_pos, sink_pos, radius, period=None) -> np.ndarray:
    """bool[N]: gas within ``radius[s]`` of some sink s (module docstring); ``period`` (3,)
    with 0 on open axes, or None for an open box."""
    gas_pos = np.ascontiguousarray(gas_pos, dtype=np.float64)
    sink_pos = np.ascontiguousarray(sink_pos, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(radius, dtype=np.float64).reshape(-1)
    per = np.zeros(3) if period is None else np.asarray(period, dtype=np.float64).reshape(3)
    out = np.zeros(gas_pos.shape[0], dtype=np.bool_)
    _near(gas_pos, sink_pos, r * r, per, out)
    return out


@njit(cache=True, fastmath=False)
def _ball(pos, x, y, z, r2, period, out):
    n = 0
    for j in range(pos.shape[0]):
        dx = minimum_image(x - pos[j, 0], period[0])
        dy = minimum_image(y - pos[j, 1], period[1])
        dz = minimum_image(z - pos[j, 2], period[2])
        if dx * dx + dy * dy + dz * dz < r2:
            out[n] = j
            n += 1
    return n


def ball_members(positions, centre, radius, period=None) -> np.ndarray:
    """Ascending indices j of ``positions`` with |centre - x_j| < radius (module docstring)."""
    pos = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    per = np.zeros(3) if period is None else np.asarray(period, dtype=np.float64).reshape(3)
    out = np.empty(pos.shape[0], dtype=np.int64)
    n = _ball(pos, c[0], c[1], c[2], float(radius) ** 2, per, out)
    return out[:n].copy()
