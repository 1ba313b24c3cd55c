"""The step's octrees, kept across sub-steps and refreshed (GADGET-2, Springel 2005 §3.1; SWIFT).

A block step with few active particles needs the tree only to find their neighbours and to sum
their gravity; building it anew over all N particles (O(N log N)) dominates such a sub-step. So
the trees of a step (the hydro octree over all particles, leaf 32, and the gravity tree over the
self-gravitating particles, the gravity solver's leaf size) are **kept**: their topology (which
particles share a node, in which order) stays that of the last rebuild, and every step
**refreshes** them from the drifted positions:

* the tight bounding box of every node, bottom-up in O(N + M) (:func:`refresh_bounds`): leaves
  from their particles, internal nodes from their children;
* h_max per node (:func:`cloudsph.tree.octree.node_max`), the multipole moments and the opening
  sizes (:func:`cloudsph.gravity.moments.node_moments`) are computed every step anyway, from the
  current positions and the refreshed boxes.

Every query uses only the tight boxes (neighbour pruning, the opening size s of eq. 3.18 = the
box diagonal), never the geometric cells, so a refreshed tree gives **exact** neighbour sets and a
gravity error controlled by the same criterion as a fresh tree: a node whose particles spread
apart gets a larger box and is opened sooner (the walk costs more, it does not err more). What a
stale topology costs is speed, and the tree is rebuilt when that cost outgrows the build's:

Rebuild criterion (checked after the drift, before the derivatives of a step)
    rebuild when  W + n_active > f_work N     (f_work = ``HydroParams.tree_rebuild_work``, 0.1)
    or            max_i |x_i - x_i^build| / h_i > f_move       (``tree_rebuild_move``, 0.5)
    or            the number of steps since the rebuild reaches ``tree_max_age`` (64),

W = the number of active-particle evaluations on the steps since the rebuild (GADGET-2's
``TreeDomainUpdateFrequency`` criterion: the O(N) rebuild is amortised over at least f_work N
particle updates), x^build the positions at the rebuild (the SWIFT-like displacement criterion:
no particle has moved by more than f_move of its smoothing length, so boxes have grown by at most
that). A step with more than f_work N active particles always rebuilds, with the tree that a
fresh build gives (such steps are bitwise those of an engine without tree reuse).
``tree_rebuild_work = 0`` rebuilds at every step (no reuse).

One tree per step: when every particle is self-gravitating and the gravity solver builds its
tree with smaller leaves than the hydro tree (leaf 8 against 32), the hydro tree is derived from
the kept gravity tree (:func:`collapse_tree`: the same nodes and boxes as a leaf-32 build, the
gravity tree's particle order), so one tree is refreshed per step and the positions are copied
into tree order once (:func:`shared_trees`; the copy serves the refresh, the hydro passes and the
gravity solver).

Removed particles (sink creation and accretion): the kept trees survive. The particles of a
rebuild are numbered 0..N_b-1 in their order then (the gas order, which removal keeps); a removal
records the numbers and the rebuild positions of the removed particles
(``tree_gone_index``, ``tree_gone_positions``) and the trees over all particles are **pruned**
(:func:`prune_tree`): the removed particles leave ``order``, every node keeps the rest of its
particles (``node_start``/``node_count`` recounted), nodes left empty are dropped with their
subtrees (``node_skip`` remapped). The pruned tree is a deterministic function of the tree of the
rebuild and the removed set, not of the sequence of removals, so it is the same after one removal
of k particles or k removals of one; the trees of the rebuild are kept next to the pruned ones and
every removal prunes them again, O(N + M), instead of building anew, O(N log N). Boxes are
refreshed as on every kept step; an internal node may now hold no more than a leaf's particles
(a fresh build would make it a leaf): the walks descend one level further, the sums are exact.

Restarts stay bitwise: the positions of the last rebuild, the work W and the age are part of the
:class:`~cloudsph.integrate.stepper.IntegratorState` (``tree_positions``, ``tree_work``,
``tree_age``, with the removed particles' ``tree_gone_index`` / ``tree_gone_positions``), and
the topology is a deterministic function of them (``build_octree`` of the rebuild's positions,
``tree_positions`` with the removed rows put back, then pruned); the built trees themselves are
a cache keyed by the identity of the ``tree_positions`` array, rebuilt from it on a miss (a
resumed run, a copied state). ``tree_positions`` holds the rows of the particles still present
(removal compacts it with every other array), so the displacement criterion reads it directly.
"""

from __future__ import annotations

import weakref

import numpy as np
from numba import njit

from cloudsph.errors import InputError
from cloudsph.tree.neighbours import take
from cloudsph.tree.octree import Octree, build_octree

#: cache: id(tree_positions array) -> (weakref to it, {key: Octree}); see the module docstring
_CACHE: dict[int, tuple] = {}

#: the :class:`IntegratorState` fields of the kept trees that removal handles itself (they are
#: not per-particle arrays of the current particles: ``tree_gone_*`` have a row per removed one)
STATE_FIELDS = ("tree_positions", "tree_gone_index", "tree_gone_positions")

#: cache-entry key of the rebuild's trees when particles were removed since (:class:`_Base`)
_BASE = "_base"

#: tree keys over all particles (pruned on removal); other keys (the gravity tree over the
#: cloud subset when there are ICM particles) are built from the compacted anchor on a miss
_PRUNED_KINDS = ("hydro", "gravity")


class _Base:
    """The trees of the last rebuild over all its particles (``trees``, built on demand from
    ``anchor``, the rebuild's positions) and ``current``, the current index of every rebuild
    particle (-1: removed)."""

    __slots__ = ("trees", "anchor", "current")

    def __init__(self, trees: dict, anchor: np.ndarray, current: np.ndarray):
        self.trees, self.anchor, self.current = trees, anchor, current


def _current_of_build(n_build: int, gone: np.ndarray) -> np.ndarray:
    """int64[n_build]: the current index of every particle of the rebuild (-1 when removed;
    removal keeps the order, so the others are numbered in turn)."""
    present = np.ones(n_build, dtype=bool)
    present[gone] = False
    cur = np.full(n_build, -1, dtype=np.int64)
    cur[present] = np.arange(n_build - gone.size, dtype=np.int64)
    return cur


@njit(cache=True, fastmath=False)
def _prune(order, node_start, node_count, current):
    """New order (current indices of the present particles, tree order kept), the prefix count
    of present particles before every slot, and the pre-order indices of the non-empty nodes."""
    nb = order.shape[0]
    before = np.empty(nb + 1, dtype=np.int64)
    new_order = np.empty(nb, dtype=np.int64)
    j = 0
    for k in range(nb):
        before[k] = j
        c = current[order[k]]
        if c >= 0:
            new_order[j] = c
            j += 1
    before[nb] = j
    m = node_start.shape[0]
    keep = np.empty(m, dtype=np.int64)
    nk = 0
    for i in range(m):
        if before[node_start[i] + node_count[i]] > before[node_start[i]]:
            keep[nk] = i
            nk += 1
    return new_order[:j].copy(), before, keep[:nk].copy()


def prune_tree(tree: Octree, current: np.ndarray) -> Octree:
    """The tree without the particles whose ``current`` index is -1 (module docstring): the
    others renumbered to ``current``, in the same tree order; empty nodes dropped. A node's
    subtree loses only removed particles, so an empty node's whole subtree is empty and the
    kept nodes keep their pre-order and parent/child relations; ``node_skip`` points to the
    first kept node at or after the old one. Boxes and cells are those of ``tree`` (refresh
    them). Every particle present: ``tree`` itself."""
    current = np.asarray(current, dtype=np.int64)
    if current.shape != tree.order.shape:
        raise InputError(f"current: got shape {current.shape}; allowed: {tree.order.shape} "
                         "(one entry per particle of the tree)")
    if bool(np.all(current >= 0)):
        return tree
    order, before, nmap = _prune(tree.order, tree.node_start, tree.node_count, current)
    start = before[tree.node_start[nmap]]
    count = before[tree.node_start[nmap] + tree.node_count[nmap]] - start
    skip = np.searchsorted(nmap, tree.node_skip[nmap]).astype(np.int64)
    return Octree(order, start, count, tree.node_is_leaf[nmap].copy(), skip,
                  tree.node_lo[nmap], tree.node_hi[nmap], tree.node_center[nmap],
                  tree.node_size[nmap])


def _lookup(anchor: np.ndarray):
    hit = _CACHE.get(id(anchor))
    if hit is not None and hit[0]() is anchor:
        return hit[1]
    return None


def rebuild_positions(st) -> np.ndarray:
    """The positions of the last rebuild of every particle then present: ``tree_positions``
    with the removed rows (``tree_gone_index``, ``tree_gone_positions``) put back."""
    gone = np.asarray(st.tree_gone_index, dtype=np.int64)
    n_build = st.tree_positions.shape[0] + gone.size
    full = np.empty((n_build, 3), dtype=np.float64)
    present = np.ones(n_build, dtype=bool)
    present[gone] = False
    full[present] = st.tree_positions
    full[gone] = st.tree_gone_positions
    return full


def remove_particles(st, keep: np.ndarray) -> None:
    """Particles with ``keep == False`` leave the kept trees (module docstring): their rebuild
    numbers and positions join ``st.tree_gone_*``, ``st.tree_positions`` is compacted, and the
    cache entry of the new anchor keeps the rebuild's trees to prune. Call before the other
    per-particle arrays are compacted; without a kept anchor for these particles, nothing."""
    keep = np.asarray(keep, dtype=bool)
    anchor = st.tree_positions
    n = keep.shape[0]
    if anchor.shape != (n, 3) or keep.all():
        return
    old = _lookup(anchor)
    gone_old = np.asarray(st.tree_gone_index, dtype=np.int64)
    n_build = n + gone_old.size
    build_of_current = np.delete(np.arange(n_build, dtype=np.int64), gone_old)
    idx = np.concatenate([gone_old, build_of_current[~keep]])
    pos = np.concatenate([np.asarray(st.tree_gone_positions, dtype=np.float64).reshape(-1, 3),
                          anchor[~keep]])
    srt = np.argsort(idx, kind="stable")
    st.tree_gone_index = np.ascontiguousarray(idx[srt])
    st.tree_gone_positions = np.ascontiguousarray(pos[srt])
    st.tree_positions = np.ascontiguousarray(anchor[keep])
    if old is None:
        return  # no trees built yet: a later miss builds and prunes them (as a restart does)
    base = old.get(_BASE)
    if base is None:  # the old entry's trees are the rebuild's own
        trees = {k: v for k, v in old.items()
                 if isinstance(k, tuple) and k[0] in _PRUNED_KINDS}
        full = anchor
    else:
        trees, full = base.trees, base.anchor
    entry = _entry(st.tree_positions)
    entry[_BASE] = _Base(trees, full, _current_of_build(n_build, st.tree_gone_index))


@njit(cache=True, fastmath=False)
def _refresh(node_start, node_count, node_is_leaf, node_skip, order, pos, in_tree_order, lo, hi):
    """Tight boxes bottom-up; leaves from their particles (``pos`` in tree order when
    ``in_tree_order``, else read through ``order``), internal nodes from their children. The
    min/max run in locals (stores to ``lo``/``hi`` in the inner loop would be repeated)."""
    m = node_start.shape[0]
    for i in range(m - 1, -1, -1):
        if node_is_leaf[i]:
            b = node_start[i]
            p = b if in_tree_order else order[b]
            x0 = pos[p, 0]
            y0 = pos[p, 1]
            z0 = pos[p, 2]
            x1 = x0
            y1 = y0
            z1 = z0
            for k in range(b + 1, b + node_count[i]):
                p = k if in_tree_order else order[k]
                x = pos[p, 0]
                y = pos[p, 1]
                z = pos[p, 2]
                if x < x0:
                    x0 = x
                if x > x1:
                    x1 = x
                if y < y0:
                    y0 = y
                if y > y1:
                    y1 = y
                if z < z0:
                    z0 = z
                if z > z1:
                    z1 = z
        else:
            c = i + 1
            x0 = lo[c, 0]
            y0 = lo[c, 1]
            z0 = lo[c, 2]
            x1 = hi[c, 0]
            y1 = hi[c, 1]
            z1 = hi[c, 2]
            c = node_skip[c]
            end = node_skip[i]
            while c < end:
                if lo[c, 0] < x0:
                    x0 = lo[c, 0]
                if lo[c, 1] < y0:
                    y0 = lo[c, 1]
                if lo[c, 2] < z0:
                    z0 = lo[c, 2]
                if hi[c, 0] > x1:
                    x1 = hi[c, 0]
                if hi[c, 1] > y1:
                    y1 = hi[c, 1]
                if hi[c, 2] > z1:
                    z1 = hi[c, 2]
                c = node_skip[c]
        lo[i, 0] = x0
        lo[i, 1] = y0
        lo[i, 2] = z0
        hi[i, 0] = x1
        hi[i, 1] = y1
        hi[i, 2] = z1


def refresh_bounds(tree: Octree, positions: np.ndarray, in_tree_order: bool = False) -> Octree:
    """The tree with the same topology and the tight boxes of ``positions`` (bottom-up, O(N+M));
    ``node_center``/``node_size`` (the geometric cells of the build) are kept. ``in_tree_order``:
    ``positions`` is already ``positions[tree.order]`` (read sequentially)."""
    lo = np.empty_like(tree.node_lo)
    hi = np.empty_like(tree.node_hi)
    _refresh(tree.node_start, tree.node_count, tree.node_is_leaf, tree.node_skip, tree.order,
             np.ascontiguousarray(positions, dtype=np.float64), bool(in_tree_order), lo, hi)
    return tree._replace(node_lo=lo, node_hi=hi)


@njit(cache=True, fastmath=False)
def max_move_over_h(pos, anchor, h):
    """max_i |x_i - x_i^build| / h_i (h_i > 0; particles with h_i <= 0 count as infinite)."""
    out = 0.0
    for i in range(pos.shape[0]):
        dx = pos[i, 0] - anchor[i, 0]
        dy = pos[i, 1] - anchor[i, 1]
        dz = pos[i, 2] - anchor[i, 2]
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        if h[i] <= 0.0:
            return np.inf
        q = r / h[i]
        if q > out:
            out = q
    return out


def _entry(anchor: np.ndarray) -> dict:
    key = id(anchor)
    hit = _CACHE.get(key)
    if hit is not None and hit[0]() is anchor:
        return hit[1]
    trees: dict = {}
    _CACHE[key] = (weakref.ref(anchor, lambda _r, k=key: _CACHE.pop(k, None)), trees)
    return trees


def needs_rebuild(st, params, positions, h, n_active: int) -> bool:
    """The rebuild criterion of the module docstring for this step."""
    n = positions.shape[0]
    anchor = st.tree_positions
    if params.tree_rebuild_work <= 0.0 or anchor.shape != (n, 3):
        return True
    if st.tree_work + n_active > params.tree_rebuild_work * n:
        return True
    if st.tree_age >= params.tree_max_age:
        return True
    return bool(max_move_over_h(positions, anchor, h) > params.tree_rebuild_move)


def step_trees(st, params, positions, h, n_active: int, rebuild: bool):
    """Begin the step's tree use: after a rebuild (``rebuild``) the anchor is the current
    positions (no particle removed since), else the work and age counters advance. Returns the
    cache entry of the anchor (on a miss with removed particles, one that rebuilds the trees of
    the last rebuild and prunes them, :func:`remove_particles`)."""
    if rebuild:
        st.tree_positions = np.array(positions, dtype=np.float64, copy=True)
        st.tree_gone_index = np.zeros(0, dtype=np.int64)
        st.tree_gone_positions = np.zeros((0, 3))
        st.tree_work = 0  # the rebuild step itself used a fresh tree
        st.tree_age = 0
    else:
        st.tree_work = int(st.tree_work) + int(n_active)
        st.tree_age = int(st.tree_age) + 1
    entry = _entry(st.tree_positions)
    gone = np.asarray(st.tree_gone_index)
    if gone.size and _BASE not in entry:  # a resumed or copied state: the rebuild's trees anew
        n_build = st.tree_positions.shape[0] + gone.size
        entry[_BASE] = _Base({}, rebuild_positions(st), _current_of_build(n_build, gone))
    return entry


def kept_tree(entry: dict, key, anchor_positions, positions: np.ndarray, build,
              fresh: bool):
    """The tree ``key`` of a cache entry refreshed to ``positions``; built with ``build`` from
    ``anchor_positions()`` (the positions of the rebuild) on a miss. ``fresh``: the anchor is the
    current positions (a rebuild step): the built tree is used as it is. Returns
    ``(tree, positions[tree.order])``, the tree-ordered positions (gathered once; the refresh
    then reads them sequentially, and the passes of the step and the gravity solver reuse them)."""
    tree = entry.get(key)
    if tree is None:
        base = entry.get(_BASE)
        if base is not None and key[0] in _PRUNED_KINDS:  # particles removed since the rebuild
            full = base.trees.get(key)
            if full is None:
                full = build(base.anchor)
                base.trees[key] = full
            tree = prune_tree(full, base.current)
            entry[key] = tree
        else:
            tree = build(anchor_positions())
            entry[key] = tree
            if fresh:
                return tree, take(positions, tree.order)
    spos = take(positions, tree.order)
    tree = refresh_bounds(tree, spos, in_tree_order=True)
    return tree, spos


def hydro_tree(entry: dict, anchor: np.ndarray, positions: np.ndarray, leaf_size: int,
               fresh: bool):
    """The kept hydro octree (all particles, ``leaf_size``) at ``positions``, and the positions
    in its order: ``(tree, positions[tree.order])``."""
    return kept_tree(entry, ("hydro", int(leaf_size)), lambda: anchor, positions,
                     lambda p: build_octree(p, int(leaf_size)), fresh)


@njit(cache=True, fastmath=False)
def _collapse(node_count, node_is_leaf, node_skip, leaf_size):
    """Pre-order indices of the nodes kept when every node with at most ``leaf_size``
    particles becomes a leaf (its subtree dropped)."""
    m = node_count.shape[0]
    keep = np.empty(m, dtype=np.int64)
    j = 0
    i = 0
    while i < m:
        keep[j] = i
        j += 1
        if node_is_leaf[i] or node_count[i] <= leaf_size:
            i = node_skip[i]
        else:
            i += 1
    return keep[:j].copy()


def collapse_tree(tree: Octree, leaf_size: int):
    """The octree with leaves of up to ``leaf_size`` particles derived from a tree with smaller
    leaves over the same particles (the gravity tree, leaf 8): ``(tree, node_map)``, node_map
    giving for each node its node in ``tree``; None when ``tree`` has a leaf of more than
    ``leaf_size`` particles (a larger-leaf solver tree: nothing to derive).

    ``build_octree`` splits a cell exactly when it holds more than the leaf size and is neither
    coincident nor at the depth guard, so the nodes of ``build_octree(x, leaf_size)`` are the
    nodes of ``build_octree(x, 8)`` whose ancestors all hold more than ``leaf_size`` particles,
    with the same cells and tight boxes; only the order of the particles inside a leaf differs
    (the finer tree has sorted them further). The derived tree shares the finer tree's ``order``:
    one copy of the positions into tree order serves both trees."""
    big = tree.node_is_leaf & (tree.node_count > int(leaf_size))
    if np.any(big):
        return None
    nmap = _collapse(tree.node_count, tree.node_is_leaf, tree.node_skip, int(leaf_size))
    skip = np.searchsorted(nmap, tree.node_skip[nmap]).astype(np.int64)
    out = Octree(tree.order, tree.node_start[nmap], tree.node_count[nmap],
                 tree.node_is_leaf[nmap] | (tree.node_count[nmap] <= int(leaf_size)), skip,
                 tree.node_lo[nmap], tree.node_hi[nmap], tree.node_center[nmap],
                 tree.node_size[nmap])
    return out, nmap


def shared_trees(entry: dict, anchor: np.ndarray, positions: np.ndarray, build, leaf_size: int,
                 fresh: bool):
    """One tree for gravity and hydro: the kept gravity tree (``build``, over all particles, all
    self-gravitating) refreshed to ``positions``, and the hydro tree (``leaf_size``) derived from
    it (:func:`collapse_tree`) with the same boxes. Returns ``(hydro tree, positions in tree
    order, gravity tree)``, or None when the gravity tree's leaves are larger than
    ``leaf_size``. The tree-ordered positions are gathered once (the refresh reads them
    sequentially); the stepper hands them to the gravity solver (``sorted_positions=``)."""
    gkey = ("gravity", build)
    hkey = ("hydro-of", int(leaf_size), build)
    derived = entry.get(hkey)
    if derived is False:
        return None
    gtree, spos = kept_tree(entry, gkey, lambda: anchor, positions, build, fresh)
    if derived is None:
        derived = collapse_tree(entry[gkey], leaf_size)
        entry[hkey] = False if derived is None else derived
        if derived is None:
            return None
    htree, nmap = derived
    if gtree is not entry[gkey]:  # refreshed: the derived tree's boxes are the gravity tree's
        htree = htree._replace(node_lo=take(gtree.node_lo, nmap),
                               node_hi=take(gtree.node_hi, nmap))
    return htree, spos, gtree

