"""The softened gravity field of a particle tree at a few target points (sink particles).

A Barnes-Hut walk (thesis §3.2, eqs. 3.18-3.22) for targets that are not tree particles: for each
target X with softening h_t, the nodes of an octree over the sources are visited in pre-order
(stackless, ``node_skip``), and a node is accepted as a multipole when

    s / d < theta          (eq. 3.18; s the diagonal of the node's tight box, d = |X - x_cm|)
    and dist(X, box) >= h_t + h_max      (no source of the node within its pair kernel support)

with ``h_max`` the largest smoothing length in the node: under the pair rule
h_ts = (h_t + h_s) / 2 (the thesis's, :mod:`cloudsph.sinks.gravity`) the kernel support 2 h_ts
is at most h_t + h_max, so an accepted node's sources are all Newtonian for the target and the
monopole + quadrupole of eqs. 3.21-3.22 (:func:`cloudsph.gravity.walk.quadrupole_field`) is its
field; the error is the multipole truncation alone. Leaves that are not accepted are summed
directly with the softened pair terms of :func:`cloudsph.sinks.gravity.pair_terms`, so a target
whose neighbourhood is resolved gets exactly the direct sum's near field.

The moments are computed here from the sources in tree order (:func:`cloudsph.gravity.moments.
node_moments_sorted`, with the node boxes refreshed to the current positions by
:func:`cloudsph.integrate.step_tree.refresh_bounds`): a tree's topology from any earlier
positions is valid, only its efficiency depends on how far the particles moved. O(N) for the
moments (the tree's own pass), O(log N) per target for the walk.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cloudsph.errors import InputError
from cloudsph.gravity.moments import node_moments_sorted
from cloudsph.gravity.walk import quadrupole_field
from cloudsph.sinks.gravity import pair_terms


@njit(cache=True, fastmath=False)
def _node_hmax(tree, sh):
    """Largest smoothing length of each node's sources (``sh`` in tree order), bottom-up."""
    m = tree.node_start.shape[0]
    out = np.zeros(m)
    for i in range(m - 1, -1, -1):
        if tree.node_is_leaf[i]:
            b = tree.node_start[i]
            v = 0.0
            for k in range(b, b + tree.node_count[i]):
                if sh[k] > v:
                    v = sh[k]
            out[i] = v
        else:
            v = 0.0
            c = i + 1
            end = tree.node_skip[i]
            while c < end:
                if out[c] > v:
                    v = out[c]
                c = tree.node_skip[c]
            out[i] = v
    return out


@njit(cache=True, fastmath=False)
def _walk(tree, spos, sm, sh, nm, com, quad, diag, hmax, tpos, th, theta, quadrupole, out_acc,
          out_pot, out_nodes):
    m = tree.node_start.shape[0]
    for t in range(tpos.shape[0]):
        x = tpos[t, 0]
        y = tpos[t, 1]
        z = tpos[t, 2]
        ht = th[t]
        ax = 0.0
        ay = 0.0
        az = 0.0
        ph = 0.0
        nn = 0
        i = 0
        while i < m:
            if nm[i] == 0.0:
                i = tree.node_skip[i]
                continue
            dx = x - com[i, 0]
            dy = y - com[i, 1]
            dz = z - com[i, 2]
            d2 = dx * dx + dy * dy + dz * dz
            # distance from the target to the node's tight box
            bx = max(tree.node_lo[i, 0] - x, 0.0, x - tree.node_hi[i, 0])
            by = max(tree.node_lo[i, 1] - y, 0.0, y - tree.node_hi[i, 1])
            bz = max(tree.node_lo[i, 2] - z, 0.0, z - tree.node_hi[i, 2])
            b2 = bx * bx + by * by + bz * bz
            reach = ht + hmax[i]
            if (d2 > 0.0 and diag[i] * diag[i] < theta * theta * d2 and b2 >= reach * reach):
                if quadrupole:
                    p, fx, fy, fz = quadrupole_field(nm[i], dx, dy, dz, quad[i, 0], quad[i, 1],
                                                     quad[i, 2], quad[i, 3], quad[i, 4],
                                                     quad[i, 5])
                else:
                    rinv = 1.0 / np.sqrt(d2)
                    mr3 = nm[i] * rinv * rinv * rinv
                    p, fx, fy, fz = -nm[i] * rinv, -mr3 * dx, -mr3 * dy, -mr3 * dz
                ax += fx
                ay += fy
                az += fz
                ph += p
                nn += 1
                i = tree.node_skip[i]
            elif tree.node_is_leaf[i]:
                b = tree.node_start[i]
                for k in range(b, b + tree.node_count[i]):
                    ex = x - spos[k, 0]
                    ey = y - spos[k, 1]
                    ez = z - spos[k, 2]
                    f, pk = pair_terms(ex, ey, ez, 0.5 * (ht + sh[k]))
                    ax -= sm[k] * f * ex
                    ay -= sm[k] * f * ey
                    az -= sm[k] * f * ez
                    ph += sm[k] * pk
                nn += tree.node_count[i]
                i = tree.node_skip[i]
            else:
                i += 1
        out_acc[t, 0] = ax
        out_acc[t, 1] = ay
        out_acc[t, 2] = az
        out_pot[t] = ph
        out_nodes[t] = nn


def point_field(tree, spos, smass, sh, targets, target_h, theta=0.45, quadrupole=True, G=1.0,
                refresh=True):
    """Acceleration and potential ``(acc (T, 3), pot (T,))`` at ``targets`` (T, 3) with
    softening lengths ``target_h`` (scalar or (T,)) from the sources of ``tree`` (module
    docstring): ``spos``, ``smass``, ``sh`` are the sources' positions, masses (0 for sources
    that do not gravitate) and smoothing lengths *in tree order* (``x[tree.order]``).
    ``refresh``: recompute the node boxes from ``spos`` (needed unless the tree's boxes are
    those of ``spos``). Returns also the interactions per target (nodes + direct pairs)."""
    from cloudsph.integrate.step_tree import refresh_bounds

    spos = np.ascontiguousarray(spos, dtype=np.float64)
    n = spos.shape[0]
    if spos.ndim != 2 or spos.shape[1] != 3 or tree.order.shape[0] != n:
        raise InputError(f"spos: got shape {spos.shape}; allowed: ({tree.order.shape[0]}, 3), "
                         f"the tree's sources in tree order")
    sm = np.ascontiguousarray(smass, dtype=np.float64).reshape(n)
    shh = np.ascontiguousarray(sh, dtype=np.float64).reshape(n)
    tp = np.ascontiguousarray(targets, dtype=np.float64).reshape(-1, 3)
    th = np.ascontiguousarray(np.broadcast_to(np.asarray(target_h, dtype=np.float64),
                                              (tp.shape[0],)))
    if not (0.0 < float(theta) < 1.5):
        raise InputError(f"theta: got {theta}; allowed: 0 < theta < 1.5")
    if refresh:
        tree = refresh_bounds(tree, spos, in_tree_order=True)
    nm, com, quad, diag = node_moments_sorted(tree, spos, sm)
    hmax = _node_hmax(tree, shh)
    acc = np.zeros((tp.shape[0], 3))
    pot = np.zeros(tp.shape[0])
    nint = np.zeros(tp.shape[0], dtype=np.int64)
    _walk(tree, spos, sm, shh, nm, com, quad, diag, hmax, tp, th, float(theta), bool(quadrupole),
          acc, pot, nint)
    return G * acc, G * pot, nint
