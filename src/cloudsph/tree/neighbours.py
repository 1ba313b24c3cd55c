"""Neighbour queries over the shared :class:`~cloudsph.tree.octree.Octree` (numba, gather form).

Two queries, both stackless pre-order walks of the tree (``node_skip``) with pruning on the tight
node bounding boxes and minimum-image separations on periodic axes (``period[d] > 0``, see
:mod:`cloudsph.boundaries`; positions must be wrapped into the box before the tree is built):

* :func:`gather_ball` -- all particles j with |r_j - x| < R (gather radius R = 2 h_i when finding
  the neighbours of particle i at fixed h_i).
* :func:`gather_pairs` -- all particles j with r_ij < h_i + h_j = 2 h_ij (``mode=0``, the thesis's
  hybrid pair criterion, §3.1.3) or r_ij < 2 max(h_i, h_j) (``mode=1``, grad-h SPH). A node is
  opened when its box is closer than h_i + max_node(h) (resp. 2 max(h_i, max_node(h))), with
  max_node(h) from :func:`~cloudsph.tree.octree.node_max`. The relation is symmetric: j is a pair
  neighbour of i iff i is one of j, which gives pairwise antisymmetric forces.

The physics passes use the tree-ordered variants (``*_sorted``, arrays copied into Morton order
for locality; periodic images by shifted query points instead of per-pair minimum images) and
:func:`group_candidates`, one walk per leaf group followed by an exact per-particle filter. With
few active particles (:func:`tree_order_reads`) only the positions are copied and the other
arrays are read at ``array[tree.order[slot]]`` (the ``*_perm`` variants): the same values without
an O(N) copy per array.

Results are written into caller-owned buffers (index, squared distance) and the return value is
the total number found; when it exceeds the buffer length only the first ``len(buffer)`` are
stored and the caller must retry with a larger buffer (:func:`ensure_capacity`). Visiting order is
the tree order, so every result is deterministic. Each particle's query is independent, so the
callers run them in ``prange`` without races.
"""

from __future__ import annotations

import weakref

import numpy as np
from numba import njit, prange

from cloudsph.boundaries import Box, minimum_image
from cloudsph.errors import InputError
from cloudsph.tree.octree import Octree, build_octree, node_max

MODE_HYBRID = 0  #: r_ij < h_i + h_j
MODE_MAX = 1  #: r_ij < 2 max(h_i, h_j)


@njit(cache=True, fastmath=False)
def _axis_gap(x, lo, hi, L):
    """Distance from coordinate x to the interval [lo, hi], minimum image if L > 0."""
    if x < lo:
        g = lo - x
    elif x > hi:
        g = x - hi
    else:
        return 0.0
    if L > 0.0:
        # the nearest periodic image of x: x + L or x - L
        g1 = lo - (x - L) if x - L < lo else ((x - L) - hi if x - L > hi else 0.0)
        g2 = lo - (x + L) if x + L < lo else ((x + L) - hi if x + L > hi else 0.0)
        if g1 < g:
            g = g1
        if g2 < g:
            g = g2
    return g


@njit(cache=True, fastmath=False)
def node_gap2(tree, node, x, y, z, period):
    """Squared distance from point (x, y, z) to the tight box of ``node`` (minimum image)."""
    gx = _axis_gap(x, tree.node_lo[node, 0], tree.node_hi[node, 0], period[0])
    gy = _axis_gap(y, tree.node_lo[node, 1], tree.node_hi[node, 1], period[1])
    gz = _axis_gap(z, tree.node_lo[node, 2], tree.node_hi[node, 2], period[2])
    return gx * gx + gy * gy + gz * gz


@njit(cache=True, fastmath=False)
def gather_ball(tree, pos, x, y, z, radius, period, idx, d2):
    """Particles with |r_j - x| < radius; fills ``idx``/``d2`` (squared distances), returns count."""
    r2 = radius * radius
    m = tree.node_start.shape[0]
    cap = idx.shape[0]
    n = 0
    node = 0
    while node < m:
        if node_gap2(tree, node, x, y, z, period) < r2:
            if tree.node_is_leaf[node]:
                b = tree.node_start[node]
                for k in range(b, b + tree.node_count[node]):
                    j = tree.order[k]
                    dx = minimum_image(x - pos[j, 0], period[0])
                    dy = minimum_image(y - pos[j, 1], period[1])
                    dz = minimum_image(z - pos[j, 2], period[2])
                    q = dx * dx + dy * dy + dz * dz
                    if q < r2:
                        if n < cap:
                            idx[n] = j
                            d2[n] = q
                        n += 1
                node = tree.node_skip[node]
            else:
                node += 1
        else:
            node = tree.node_skip[node]
    return n


@njit(cache=True, fastmath=False)
def gather_pairs(tree, pos, h, hmax_node, i, period, mode, idx, d2):
    """Pair neighbours j of particle i (j = i included): r_ij < h_i + h_j (mode 0) or
    r_ij < 2 max(h_i, h_j) (mode 1). Fills ``idx``/``d2``, returns the count."""
    x = pos[i, 0]
    y = pos[i, 1]
    z = pos[i, 2]
    hi = h[i]
    m = tree.node_start.shape[0]
    cap = idx.shape[0]
    n = 0
    node = 0
    while node < m:
        hn = hmax_node[node]
        if mode == 0:
            reach = hi + hn
        else:
            reach = 2.0 * (hi if hi > hn else hn)
        if node_gap2(tree, node, x, y, z, period) < reach * reach:
            if tree.node_is_leaf[node]:
                b = tree.node_start[node]
                for k in range(b, b + tree.node_count[node]):
                    j = tree.order[k]
                    dx = minimum_image(x - pos[j, 0], period[0])
                    dy = minimum_image(y - pos[j, 1], period[1])
                    dz = minimum_image(z - pos[j, 2], period[2])
                    q = dx * dx + dy * dy + dz * dz
                    hj = h[j]
                    if mode == 0:
                        rr = hi + hj
                    else:
                        rr = 2.0 * (hi if hi > hj else hj)
                    if q < rr * rr:
                        if n < cap:
                            idx[n] = j
                            d2[n] = q
                        n += 1
                node = tree.node_skip[node]
            else:
                node += 1
        else:
            node = tree.node_skip[node]
    return n


@njit(cache=True, fastmath=False)
def _image_shifts(x, y, z, reach, lo, period, shifts):
    """Periodic image shifts of a query point whose sphere of radius ``reach`` crosses a face.

    Positions are wrapped into [lo, lo + L); a neighbour across the upper face of axis d is
    found by querying at x - L (and across the lower face at x + L). Requires reach < L / 2.
    Fills ``shifts`` (8, 3) and returns their number (1 for an interior point).
    """
    ns = 1
    shifts[0, 0] = 0.0
    shifts[0, 1] = 0.0
    shifts[0, 2] = 0.0
    q = (x, y, z)
    for d in range(3):
        L = period[d]
        if L <= 0.0:
            continue
        s = 0.0
        if q[d] + reach > lo[d] + L:
            s = -L
        elif q[d] - reach < lo[d]:
            s = L
        if s != 0.0:
            for k in range(ns):
                shifts[ns + k, 0] = shifts[k, 0]
                shifts[ns + k, 1] = shifts[k, 1]
                shifts[ns + k, 2] = shifts[k, 2]
                shifts[ns + k, d] = s
            ns *= 2
    return ns


@njit(cache=True, fastmath=False)
def gather_ball_sorted(tree, spos, x, y, z, radius, lo, period, idx, dxb, dyb, dzb, d2b):
    """Like :func:`gather_ball` on tree-ordered positions ``spos = pos[tree.order]``.

    Periodic axes are handled by querying the image points (:func:`_image_shifts`), so the
    inner loop is plain Euclidean. Returns tree slots in ``idx`` and the separation vectors
    x - x_j (minimum image) in ``dxb, dyb, dzb``, squared distances in ``d2b``.
    """
    r2 = radius * radius
    m = tree.node_start.shape[0]
    cap = idx.shape[0]
    shifts = np.empty((8, 3))
    ns = _image_shifts(x, y, z, radius, lo, period, shifts)
    n = 0
    for si in range(ns):
        qx = x + shifts[si, 0]
        qy = y + shifts[si, 1]
        qz = z + shifts[si, 2]
        node = 0
        while node < m:
            gx = tree.node_lo[node, 0] - qx
            if gx < 0.0:
                gx = qx - tree.node_hi[node, 0]
                if gx < 0.0:
                    gx = 0.0
            gy = tree.node_lo[node, 1] - qy
            if gy < 0.0:
                gy = qy - tree.node_hi[node, 1]
                if gy < 0.0:
                    gy = 0.0
            gz = tree.node_lo[node, 2] - qz
            if gz < 0.0:
                gz = qz - tree.node_hi[node, 2]
                if gz < 0.0:
                    gz = 0.0
            if gx * gx + gy * gy + gz * gz < r2:
                if tree.node_is_leaf[node]:
                    b = tree.node_start[node]
                    for k in range(b, b + tree.node_count[node]):
                        dx = qx - spos[k, 0]
                        dy = qy - spos[k, 1]
                        dz = qz - spos[k, 2]
                        q = dx * dx + dy * dy + dz * dz
                        if q < r2:
                            if n < cap:
                                idx[n] = k
                                dxb[n] = dx
                                dyb[n] = dy
                                dzb[n] = dz
                                d2b[n] = q
                            n += 1
                    node = tree.node_skip[node]
                else:
                    node += 1
            else:
                node = tree.node_skip[node]
    return n


@njit(cache=True, fastmath=False)
def gather_pairs_sorted(tree, spos, sh, hmax_node, ki, lo, period, mode, idx, dxb, dyb, dzb,
                        d2b):
    """Like :func:`gather_pairs` for the particle in tree slot ``ki`` on tree-ordered arrays
    (``spos``, ``sh``); returns slots and minimum-image separations (see
    :func:`gather_ball_sorted`)."""
    return gather_pairs_sorted_perm(tree, spos, sh, tree.order, False, hmax_node, ki, lo,
                                    period, mode, idx, dxb, dyb, dzb, d2b)


@njit(cache=True, fastmath=False)
def gather_pairs_sorted_perm(tree, spos, sh, perm, use_perm, hmax_node, ki, lo, period, mode,
                             idx, dxb, dyb, dzb, d2b):
    """:func:`gather_pairs_sorted` with ``sh`` in particle order when ``use_perm`` (read at
    ``sh[perm[slot]]``, see :func:`group_candidates_perm`)."""
    x = spos[ki, 0]
    y = spos[ki, 1]
    z = spos[ki, 2]
    hi = sh[perm[ki]] if use_perm else sh[ki]
    hroot = hmax_node[0]
    if mode == 0:
        reach_all = hi + hroot
    else:
        reach_all = 2.0 * (hi if hi > hroot else hroot)
    m = tree.node_start.shape[0]
    cap = idx.shape[0]
    shifts = np.empty((8, 3))
    ns = _image_shifts(x, y, z, reach_all, lo, period, shifts)
    n = 0
    for si in range(ns):
        qx = x + shifts[si, 0]
        qy = y + shifts[si, 1]
        qz = z + shifts[si, 2]
        node = 0
        while node < m:
            hn = hmax_node[node]
            if mode == 0:
                reach = hi + hn
            else:
                reach = 2.0 * (hi if hi > hn else hn)
            gx = tree.node_lo[node, 0] - qx
            if gx < 0.0:
                gx = qx - tree.node_hi[node, 0]
                if gx < 0.0:
                    gx = 0.0
            gy = tree.node_lo[node, 1] - qy
            if gy < 0.0:
                gy = qy - tree.node_hi[node, 1]
                if gy < 0.0:
                    gy = 0.0
            gz = tree.node_lo[node, 2] - qz
            if gz < 0.0:
                gz = qz - tree.node_hi[node, 2]
                if gz < 0.0:
                    gz = 0.0
            if gx * gx + gy * gy + gz * gz < reach * reach:
                if tree.node_is_leaf[node]:
                    b = tree.node_start[node]
                    for k in range(b, b + tree.node_count[node]):
                        dx = qx - spos[k, 0]
                        dy = qy - spos[k, 1]
                        dz = qz - spos[k, 2]
                        q = dx * dx + dy * dy + dz * dz
                        hj = sh[perm[k]] if use_perm else sh[k]
                        if mode == 0:
                            rr = hi + hj
                        else:
                            rr = 2.0 * (hi if hi > hj else hj)
                        if q < rr * rr:
                            if n < cap:
                                idx[n] = k
                                dxb[n] = dx
                                dyb[n] = dy
                                dzb[n] = dz
                                d2b[n] = q
                            n += 1
                    node = tree.node_skip[node]
                else:
                    node += 1
            else:
                node = tree.node_skip[node]
    return n


@njit(cache=True, fastmath=False)
def _box_gap(a_lo, a_hi, b_lo, b_hi):
    """Distance between the intervals [a_lo, a_hi] and [b_lo, b_hi] (0 if they overlap),
    branch-free: max(b_lo - a_hi, a_lo - b_hi, 0), which for a_lo <= a_hi and b_lo <= b_hi is
    the case analysis's value (at most one of the two gaps is positive)."""
    return max(max(b_lo - a_hi, a_lo - b_hi), 0.0)


@njit(cache=True, fastmath=False)
def group_candidates(tree, spos, sh, hmax_node, glo, ghi, hg, lo, period, mode, cidx, cx, cy,
                     cz):
    """Candidates for all the particles of a group (a leaf) in one walk
    (:func:`group_candidates_perm` with ``sh`` in tree order)."""
    return group_candidates_perm(tree, spos, sh, tree.order, False, hmax_node, glo, ghi, hg, lo,
                                 period, mode, cidx, cx, cy, cz)


@njit(cache=True, fastmath=False)
def group_box_perm(slots, a0, a1, spos, sh, perm, use_perm, glo, ghi):
    """The box (``glo``, ``ghi``, written in place) of the group's particles ``slots[a0:a1]``
    (rows of the tree-order positions ``spos``) and their largest h (``sh``, through ``perm``
    when ``use_perm``), returned: the group arguments of :func:`group_candidates_perm`."""
    hg = 0.0
    for a in range(a0, a1):
        ki = slots[a]
        hk = sh[perm[ki]] if use_perm else sh[ki]
        if hk > hg:
            hg = hk
        for d in range(3):
            if a == a0 or spos[ki, d] < glo[d]:
                glo[d] = spos[ki, d]
            if a == a0 or spos[ki, d] > ghi[d]:
                ghi[d] = spos[ki, d]
    return hg


@njit(cache=True, fastmath=False)
def group_candidates_perm(tree, spos, sh, perm, use_perm, hmax_node, glo, ghi, hg, lo, period,
                          mode, cidx, cx, cy, cz):
    """Candidates for all the particles of a group (a leaf) in one walk.

    ``spos`` is in tree order; ``sh`` too, or (``use_perm``) in particle order, read as
    ``sh[perm[k]]`` for slot k (``perm = tree.order``: no copy of h into tree order is needed
    for a walk that visits few leaves).

    The group occupies the box [glo, ghi]. ``mode = -1``: gather within a fixed radius ``hg`` of
    any group point (nodes/particles closer than hg to the box); ``mode = 0``: pair candidates
    for r < h_i + h_j with h_i <= hg (reach hg + max_node(h)); ``mode = 1``: r < 2 max(h_i, h_j).
    Candidate positions are stored shifted to the periodic image nearest the group, so that
    r_i - c_k is the minimum-image separation. Returns the count (may exceed the buffers: then
    only the first len(cidx) are stored; retry with larger buffers).
    """
    m = tree.node_start.shape[0]
    cap = cidx.shape[0]
    hroot = hmax_node[0]
    if mode == -1:
        reach_all = hg
    elif mode == 0:
        reach_all = hg + hroot
    else:
        reach_all = 2.0 * (hg if hg > hroot else hroot)
    # periodic images of the group box
    shifts = np.empty((8, 3))
    ns = 1
    shifts[0, 0] = 0.0
    shifts[0, 1] = 0.0
    shifts[0, 2] = 0.0
    for d in range(3):
        L = period[d]
        if L <= 0.0:
            continue
        sft = 0.0
        if ghi[d] + reach_all > lo[d] + L:
            sft = -L
        elif glo[d] - reach_all < lo[d]:
            sft = L
        if sft != 0.0:
            for k in range(ns):
                shifts[ns + k, 0] = shifts[k, 0]
                shifts[ns + k, 1] = shifts[k, 1]
                shifts[ns + k, 2] = shifts[k, 2]
                shifts[ns + k, d] = sft
            ns *= 2
    n = 0
    for si in range(ns):
        sx = shifts[si, 0]
        sy = shifts[si, 1]
        sz = shifts[si, 2]
        lx = glo[0] + sx
        ly = glo[1] + sy
        lz = glo[2] + sz
        ux = ghi[0] + sx
        uy = ghi[1] + sy
        uz = ghi[2] + sz
        node = 0
        while node < m:
            hn = hmax_node[node]
            if mode == -1:
                reach = hg
            elif mode == 0:
                reach = hg + hn
            else:
                reach = 2.0 * (hg if hg > hn else hn)
            gx = _box_gap(lx, ux, tree.node_lo[node, 0], tree.node_hi[node, 0])
            gy = _box_gap(ly, uy, tree.node_lo[node, 1], tree.node_hi[node, 1])
            gz = _box_gap(lz, uz, tree.node_lo[node, 2], tree.node_hi[node, 2])
            if gx * gx + gy * gy + gz * gz < reach * reach:
                if tree.node_is_leaf[node]:
                    b = tree.node_start[node]
                    for k in range(b, b + tree.node_count[node]):
                        px = spos[k, 0]
                        py = spos[k, 1]
                        pz = spos[k, 2]
                        # distance to the group box per axis, branch-free (max of the two
                        # one-sided gaps and 0: the same value as the case analysis)
                        qx = max(max(lx - px, px - ux), 0.0)
                        qy = max(max(ly - py, py - uy), 0.0)
                        qz = max(max(lz - pz, pz - uz), 0.0)
                        if mode == -1:
                            rr = hg
                        else:
                            hk = sh[perm[k]] if use_perm else sh[k]
                            if mode == 0:
                                rr = hg + hk
                            else:
                                rr = 2.0 * (hg if hg > hk else hk)
                        # branch-free compaction: store, then count only the candidates
                        if n < cap:
                            cidx[n] = k
                            cx[n] = px - sx
                            cy[n] = py - sy
                            cz[n] = pz - sz
                        n += qx * qx + qy * qy + qz * qz < rr * rr
                    node = tree.node_skip[node]
                else:
                    node += 1
            else:
                node = tree.node_skip[node]
    return n


@njit(cache=True, fastmath=False)
def leaf_of_slot(tree):
    """int64[N]: the leaf node holding each tree slot."""
    n = tree.order.shape[0]
    out = np.empty(n, dtype=np.int64)
    for node in range(tree.node_start.shape[0]):
        if tree.node_is_leaf[node]:
            b = tree.node_start[node]
            for k in range(b, b + tree.node_count[node]):
                out[k] = node
    return out


@njit(cache=True, fastmath=False)
def group_of_slot(tree, max_count):
    """int64[N]: for each tree slot the highest node holding it with at most ``max_count``
    particles (or its leaf, when every ancestor holds more): groups of whole subtrees,
    contiguous slot ranges in pre-order."""
    n = tree.order.shape[0]
    out = np.empty(n, dtype=np.int64)
    m = tree.node_start.shape[0]
    node = 0
    while node < m:
        if tree.node_is_leaf[node] or tree.node_count[node] <= max_count:
            b = tree.node_start[node]
            for k in range(b, b + tree.node_count[node]):
                out[k] = node
            node = tree.node_skip[node]
        else:
            node += 1
    return out


#: per-tree index arrays (:func:`tree_index`): (id(tree.order), id(tree.node_start)) ->
#: (weakref to order, weakref to node_start, [slot of each particle, leaf of each slot])
_INDEX_CACHE: dict[int, tuple] = {}


def _index_entry(tree: Octree) -> list:
    key = (id(tree.order), id(tree.node_start))
    hit = _INDEX_CACHE.get(key)
    if hit is not None and hit[0]() is tree.order and hit[1]() is tree.node_start:
        return hit[2]
    n = tree.order.shape[0]
    inv = np.empty(n, dtype=np.int64)
    inv[tree.order] = np.arange(n, dtype=np.int64)
    arrays = [inv, None]  # the leaf of every slot is made when first asked for
    _INDEX_CACHE[key] = (weakref.ref(tree.order, lambda _r, k=key: _INDEX_CACHE.pop(k, None)),
                         weakref.ref(tree.node_start,
                                     lambda _r, k=key: _INDEX_CACHE.pop(k, None)), arrays)
    return arrays


def tree_index(tree: Octree):
    """``(slot, leaf)``: the tree slot of every particle (the inverse of ``tree.order``) and
    the leaf holding every slot (:func:`leaf_of_slot`). Both depend only on the topology, so
    they are cached for the lifetime of the tree's ``order`` and ``node_start`` arrays: a tree
    kept across sub-steps and refreshed (same arrays) pays these O(N) passes once per rebuild
    instead of once per pass and step."""
    arrays = _index_entry(tree)
    if arrays[1] is None:
        arrays[1] = leaf_of_slot(tree)
    return arrays[0], arrays[1]


def tree_slots(tree: Octree) -> np.ndarray:
    """The tree slot of every particle (``tree_index(tree)[0]``, without the leaf array)."""
    return _index_entry(tree)[0]


def active_slots(tree: Octree, active) -> np.ndarray:
    """The sorted tree slots of the particles ``active`` (int64 indices), O(active log active)
    once the tree's index is cached (:func:`tree_index`); every particle active (``active`` =
    0..N-1, a full step): all the slots, without the sort."""
    act = np.asarray(active, dtype=np.int64)
    n = tree.order.shape[0]
    if act.shape[0] == n and n and act[0] == 0 and act[-1] == n - 1 and \
            np.array_equal(act, np.arange(n, dtype=np.int64)):
        return np.arange(n, dtype=np.int64)
    return np.sort(tree_slots(tree)[act])


#: passes with fewer active particles than this fraction of N read per-particle arrays through
#: ``tree.order`` instead of copying them into tree order (:func:`tree_order_reads`)
LAZY_FRACTION = 0.05


def tree_order_reads(n_active: int, n: int) -> bool:
    """Whether a pass over ``n_active`` of ``n`` particles should read its per-particle arrays
    at ``array[tree.order[slot]]`` (True) rather than copy them into tree order first.

    A copy costs O(N) per array (a gather over all particles, cache-missing at N >~ 1e5); the
    indirect reads cost one extra index load per neighbour access, only for the particles the
    active groups' walks visit. Below ``LAZY_FRACTION`` N active the reads are cheaper. Both
    read the same values, so the results do not depend on the choice."""
    return n_active < LAZY_FRACTION * n


#: the hydro passes' walk groups: the highest tree nodes of at most this many particles
#: (:func:`group_of_slot`; larger than the leaves, so one walk serves more particles)
HYDRO_GROUP = 64


def group_nodes(tree: Octree, max_count: int) -> np.ndarray:
    """:func:`group_of_slot` of the tree, cached with its index arrays (:func:`tree_index`)."""
    arrays = _index_entry(tree)
    key = ("group", int(max_count))
    for k, v in arrays[2:]:
        if k == key:
            return v
    g = group_of_slot(tree, int(max_count))
    arrays.append((key, g))
    return g


def group_slots(tree, slots, max_count=None):
    """Split sorted active slots into groups by leaf (``max_count`` None) or by the highest
    nodes of at most ``max_count`` particles (:func:`group_nodes`): (group_offsets,
    group_node)."""
    if max_count is None:
        leaves = tree_index(tree)[1][slots]
    else:
        leaves = group_nodes(tree, max_count)[slots]
    if slots.size == 0:
        return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    brk = np.nonzero(np.diff(leaves))[0] + 1
    offsets = np.concatenate([[0], brk, [slots.size]]).astype(np.int64)
    return offsets, leaves[offsets[:-1]].astype(np.int64)


def box_lo(positions, period, lo=None) -> np.ndarray:
    """The lower box corner as float64[3] (None: origin), checking that the positions lie in
    [lo, lo + L) on every periodic axis (required by the image-point queries)."""
    lo_a = np.zeros(3) if lo is None else np.ascontiguousarray(lo, dtype=np.float64)
    per = np.asarray(period, dtype=np.float64)
    for d in range(3):
        if per[d] > 0.0:
            x = positions[:, d]
            if x.size and (x.min() < lo_a[d] or x.max() >= lo_a[d] + per[d]):
                raise InputError(f"positions[:, {d}]: got values outside the periodic box "
                                 f"[{lo_a[d]}, {lo_a[d] + per[d]}); allowed: wrapped positions "
                                 "(cloudsph.boundaries.wrap) and the box corner passed as lo")
    return lo_a


@njit(cache=True, fastmath=False)
def _take1(a, order):
    out = np.empty(order.shape[0], dtype=a.dtype)
    for k in range(order.shape[0]):
        out[k] = a[order[k]]
    return out


@njit(cache=True, fastmath=False)
def _take2(a, order):
    out = np.empty((order.shape[0], a.shape[1]), dtype=a.dtype)
    for k in range(order.shape[0]):
        for d in range(a.shape[1]):
            out[k, d] = a[order[k], d]
    return out


@njit(cache=True, fastmath=False)
def _take3(a, order):
    """``a[order]`` for (N, 3) arrays: the three columns unrolled (3x faster than the general
    loop of :func:`_take2`; numpy's fancy indexing is slower still)."""
    out = np.empty((order.shape[0], 3), dtype=a.dtype)
    for k in range(order.shape[0]):
        i = order[k]
        out[k, 0] = a[i, 0]
        out[k, 1] = a[i, 1]
        out[k, 2] = a[i, 2]
    return out


def take(a, order):
    """``a[order]`` (1-D or 2-D ``a``, int64 ``order``) as a new C-contiguous array, by a
    compiled gather (the same values as numpy's fancy indexing, several times faster)."""
    a = np.ascontiguousarray(a)
    if a.ndim == 1:
        return _take1(a, order)
    if a.shape[1] == 3:
        return _take3(a, order)
    return _take2(a, order)


def sorted_view(tree: Octree, *arrays):
    """Copies of per-particle arrays in tree order (``a[tree.order]``), C-contiguous."""
    return tuple(take(a, tree.order) for a in arrays)


@njit(cache=True, fastmath=False)
def _ball_counts(tree, pos, centers, radius, period):
    n = centers.shape[0]
    counts = np.empty(n, dtype=np.int64)
    for c in prange(n):
        idx = np.empty(0, dtype=np.int64)
        d2 = np.empty(0)
        counts[c] = gather_ball(tree, pos, centers[c, 0], centers[c, 1], centers[c, 2],
                                radius[c], period, idx, d2)
    return counts


@njit(cache=True, fastmath=False)
def _ball_fill(tree, pos, centers, radius, period, offsets, out_idx):
    n = centers.shape[0]
    for c in prange(n):
        b = offsets[c]
        e = offsets[c + 1]
        idx = out_idx[b:e]
        d2 = np.empty(e - b)
        gather_ball(tree, pos, centers[c, 0], centers[c, 1], centers[c, 2], radius[c],
                    period, idx, d2)


@njit(cache=True, fastmath=False)
def _pair_counts(tree, pos, h, hmax, period, mode):
    n = pos.shape[0]
    counts = np.empty(n, dtype=np.int64)
    for i in prange(n):
        idx = np.empty(0, dtype=np.int64)
        d2 = np.empty(0)
        counts[i] = gather_pairs(tree, pos, h, hmax, i, period, mode, idx, d2)
    return counts


@njit(cache=True, fastmath=False)
def _pair_fill(tree, pos, h, hmax, period, mode, offsets, out_idx):
    n = pos.shape[0]
    for i in prange(n):
        b = offsets[i]
        e = offsets[i + 1]
        d2 = np.empty(e - b)
        gather_pairs(tree, pos, h, hmax, i, period, mode, out_idx[b:e], d2)


def _prepare(positions, box):
    box = box if box is not None else Box.open()
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise InputError(f"positions: got shape {pos.shape}; allowed: (N, 3)")
    period = box.period_array()
    if box.any_periodic:
        lo = box.lo_array()
        for d in range(3):
            if period[d] > 0 and (np.any(pos[:, d] < lo[d]) or
                                  np.any(pos[:, d] >= lo[d] + period[d])):
                raise InputError(f"positions[:, {d}]: got values outside the periodic box; "
                                 "allowed: wrapped into [lo, lo + L) (boundaries.wrap)")
    return pos, period


def ball_neighbours(positions, centers, radius, box: Box | None = None, tree: Octree | None = None):
    """Indices of the particles within ``radius`` of each centre, as CSR (offsets, indices).

    Python-level convenience (tests, analysis); the physics kernels call :func:`gather_ball`.
    Within each centre the indices are in tree order.
    """
    pos, period = _prepare(positions, box)
    cen = np.ascontiguousarray(np.atleast_2d(centers), dtype=np.float64)
    rad = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=np.float64),
                                               (cen.shape[0],)))
    tree = tree if tree is not None else build_octree(pos)
    counts = _ball_counts(tree, pos, cen, rad, period)
    offsets = np.zeros(cen.shape[0] + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    out = np.empty(offsets[-1], dtype=np.int64)
    _ball_fill(tree, pos, cen, rad, period, offsets, out)
    return offsets, out


def pair_neighbours(positions, h, box: Box | None = None, mode: int = MODE_HYBRID,
                    tree: Octree | None = None):
    """Symmetric pair neighbours of every particle (self included), as CSR (offsets, indices).

    ``mode=MODE_HYBRID``: r_ij < h_i + h_j; ``mode=MODE_MAX``: r_ij < 2 max(h_i, h_j).
    """
    pos, period = _prepare(positions, box)
    hh = np.ascontiguousarray(h, dtype=np.float64)
    tree = tree if tree is not None else build_octree(pos)
    hmax = node_max(tree, hh)
    counts = _pair_counts(tree, pos, hh, hmax, period, int(mode))
    offsets = np.zeros(pos.shape[0] + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    out = np.empty(offsets[-1], dtype=np.int64)
    _pair_fill(tree, pos, hh, hmax, period, int(mode), offsets, out)
    return offsets, out
