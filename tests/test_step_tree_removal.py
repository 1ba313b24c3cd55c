"""Kept trees across the removal of particles (sink accretion; integrate/step_tree.py): the
pruned tree holds exactly the remaining particles in every node, its refreshed boxes are tight,
neighbour sums through it equal a fresh tree's, it does not depend on how the removals were
grouped, and a state copied after removals (a restart: cache miss) rebuilds the same tree and
continues bit for bit."""

from __future__ import annotations

import copy

import numpy as np

from cloudsph.gravity import accelerations, direct_accelerations
from cloudsph.integrate import sink_step, step_tree, stepper
from cloudsph.integrate.stepper import HydroParams
from cloudsph.problems.evrard import evrard_particles
from cloudsph.sph.density import DensityParams, compute_density
from cloudsph.sph.eos import EOSParams
from cloudsph.tree.octree import build_octree


def _points(n=3000, seed=3):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)) * np.array([1.0, 0.5, 0.3])


def _current(n, gone):
    keep = np.ones(n, dtype=bool)
    keep[gone] = False
    cur = np.full(n, -1, dtype=np.int64)
    cur[keep] = np.arange(keep.sum())
    return keep, cur


def _walk_leaves(tree):
    """Slots of every leaf reached by the stackless walk that opens every node."""
    out, i, m = [], 0, tree.node_start.shape[0]
    while i < m:
        if tree.node_is_leaf[i]:
            out.extend(range(tree.node_start[i], tree.node_start[i] + tree.node_count[i]))
            i = tree.node_skip[i]
        else:
            i += 1
    return np.array(out)


def test_pruned_tree_holds_exactly_the_remaining_particles():
    pos = _points()
    tree = build_octree(pos, 8)
    rng = np.random.default_rng(4)
    gone = np.sort(rng.choice(pos.shape[0], size=900, replace=False))
    # and every particle of one leaf: that leaf (and maybe its parent) disappears
    leaf = int(np.flatnonzero(tree.node_is_leaf)[10])
    gone = np.union1d(gone, tree.order[tree.node_start[leaf]:tree.node_start[leaf]
                                       + tree.node_count[leaf]])
    keep, cur = _current(pos.shape[0], gone)
    pr = step_tree.prune_tree(tree, cur)
    n = int(keep.sum())
    assert np.array_equal(np.sort(pr.order), np.arange(n))
    assert np.all(pr.node_count > 0) and pr.node_start.shape[0] < tree.node_start.shape[0]
    # every kept node: the remaining particles of its node in the built tree, in tree order
    kept_nodes = [i for i in range(tree.node_start.shape[0])
                  if np.any(keep[tree.order[tree.node_start[i]:tree.node_start[i]
                                            + tree.node_count[i]]])]
    assert len(kept_nodes) == pr.node_start.shape[0]
    for j, i in enumerate(kept_nodes):
        old = tree.order[tree.node_start[i]:tree.node_start[i] + tree.node_count[i]]
        new = pr.order[pr.node_start[j]:pr.node_start[j] + pr.node_count[j]]
        assert np.array_equal(new, cur[old[keep[old]]])
        assert pr.node_is_leaf[j] == tree.node_is_leaf[i]
    # the stackless walk reaches every slot once, in order
    assert np.array_equal(_walk_leaves(pr), np.arange(n))
    # nothing removed: the tree itself
    assert step_tree.prune_tree(tree, np.arange(pos.shape[0])) is tree


def test_sums_through_a_pruned_refreshed_tree_equal_a_fresh_tree():
    """Density (exact neighbour sets: 1e-12, the summation order differs) and gravity (99th
    percentile error against the direct sum within 50 % of a fresh tree's, as for any kept
    tree) of the remaining particles, moved by h/2 after the build."""
    gas = evrard_particles(2000)
    pos0 = gas.position
    d = compute_density(pos0, np.zeros_like(pos0), gas.mass, np.zeros(gas.n),
                        build_octree(pos0, 32), np.zeros(3), DensityParams(n_neib=50),
                        velocity_derivatives=False)
    rng = np.random.default_rng(2)
    gone = np.sort(rng.choice(gas.n, size=300, replace=False))
    keep, cur = _current(gas.n, gone)
    stepv = rng.normal(size=pos0.shape)
    pos1 = (pos0 + stepv * (0.5 * d.h / np.linalg.norm(stepv, axis=1))[:, None])[keep]
    m1, h1 = gas.mass[keep], d.h[keep]
    vel = np.zeros_like(pos1)
    fresh = compute_density(pos1, vel, m1, h1.copy(), build_octree(pos1, 32), np.zeros(3),
                            DensityParams(n_neib=50), velocity_derivatives=False)
    pruned = step_tree.refresh_bounds(step_tree.prune_tree(build_octree(pos0, 32), cur), pos1)
    for i in range(pruned.node_start.shape[0]):
        p = pruned.order[pruned.node_start[i]:pruned.node_start[i] + pruned.node_count[i]]
        assert np.array_equal(pruned.node_lo[i], pos1[p].min(axis=0))
        assert np.array_equal(pruned.node_hi[i], pos1[p].max(axis=0))
    kept = compute_density(pos1, vel, m1, h1.copy(), pruned, np.zeros(3),
                           DensityParams(n_neib=50), velocity_derivatives=False)
    np.testing.assert_allclose(kept.h, fresh.h, rtol=1e-12)
    np.testing.assert_allclose(kept.density, fresh.density, rtol=1e-12)
    ref, _ = direct_accelerations(pos1, m1, h1)

    def p99(tree):
        a, _ = accelerations(pos1, m1, h1, tree=tree)
        return np.percentile(np.linalg.norm(a - ref, axis=1) / np.linalg.norm(ref, axis=1), 99)

    g = step_tree.refresh_bounds(step_tree.prune_tree(build_octree(pos0, 8), cur), pos1)
    assert p99(build_octree(pos1, 8)) < 1e-3 and p99(g) < 1.5 * p99(build_octree(pos1, 8))


def _grav(positions, masses, h, active_mask, extra_sources=None, **kw):
    return accelerations(positions, masses, h, theta=0.45, active=active_mask, leaf_size=8,
                         extra_sources=extra_sources, **kw)


_BUILDS: list = []  # sizes of the solver trees built (the cache keys on this function)


def _build(p):
    _BUILDS.append(p.shape[0])
    return build_octree(p, 8)


_grav.build_tree = _build


def _substep_state(n=1500, n_fast=30):
    gas = evrard_particles(n)
    # rebuilt only after N active evaluations: the sub-steps here keep their tree
    params = HydroParams(eos=EOSParams(kind="adiabatic"), density=DensityParams(n_neib=50),
                         tree_rebuild_work=1.0)
    st = stepper.init_state(gas, params, _grav)
    L = st.n_levels
    st.t_begin[:] = st.t_int
    st.level[:] = L - 3
    st.level[:n_fast] = L
    st.t_end[:] = st.t_int + np.left_shift(1, L - st.level)
    return gas, st, params


def _trees(gas, st, params):
    return stepper._step_tree(gas, st, params, 1, _grav)


def test_removal_prunes_the_kept_trees_and_a_copied_state_rebuilds_them_bitwise():
    """Two removals between sub-steps: no build of the solver's tree after the first step
    (the rebuild's tree is pruned), the state records the removed rebuild numbers and
    positions, the tree equals the one after a single removal of the union, and a deep copy of
    the state (cache miss, as after a restart) gives identical tree arrays and continues the
    sub-steps bit for bit."""
    gas, st, params = _substep_state()
    t_sync = st.t_int + 8
    stepper.step(gas, st, params, t_sync, _grav)
    n0 = gas.n
    anchor0 = st.tree_positions.copy()
    ids0 = gas.ids.copy()
    # the same state, to remove the union in one go
    g_one, s_one = copy.deepcopy(gas), copy.deepcopy(st)
    del _BUILDS[:]
    _trees(gas, st, params)  # the kept tree into this state's cache entry
    k1 = np.ones(gas.n, dtype=bool)
    k1[[3, 40, 41, 700]] = False
    sink_step.compact(gas, st, k1)
    stepper.step(gas, st, params, t_sync, _grav)
    k2 = np.ones(gas.n, dtype=bool)
    k2[[0, 5, 699, gas.n - 1]] = False
    sink_step.compact(gas, st, k2)
    stepper.step(gas, st, params, t_sync, _grav)
    assert st.tree_age > 0 and _BUILDS == [], _BUILDS
    gone_ids = np.setdiff1d(ids0, gas.ids)
    assert np.array_equal(st.tree_gone_index, np.flatnonzero(np.isin(ids0, gone_ids)))
    assert np.array_equal(st.tree_gone_positions, anchor0[st.tree_gone_index])
    assert np.array_equal(step_tree.rebuild_positions(st), anchor0)
    assert st.tree_positions.shape == (n0 - 8, 3)
    # the union in one removal, from a copy (a miss: its trees built from the anchor)
    sink_step.compact(g_one, s_one, ~np.isin(g_one.ids, gone_ids))
    s_one.t_int = st.t_int  # only the topology is compared here
    g_one.position[:] = gas.position
    a = _trees(gas, st, params)
    b = _trees(g_one, s_one, params)
    for ta, tb in ((a[0], b[0]), (a[4], b[4])):
        for name in ta._fields:
            assert np.array_equal(getattr(ta, name), getattr(tb, name)), name
    # a deep copy continues bit for bit
    g_c, s_c = copy.deepcopy(gas), copy.deepcopy(st)
    while st.t_int < t_sync:
        stepper.step(gas, st, params, t_sync, _grav)
        stepper.step(g_c, s_c, params, t_sync, _grav)
    for f in ("position", "velocity", "internal_energy", "density", "smoothing_length"):
        assert getattr(gas, f).tobytes() == getattr(g_c, f).tobytes(), f
    for k, v in st.arrays().items():
        w = s_c.arrays()[k]
        assert (v.tobytes() == w.tobytes()) if isinstance(v, np.ndarray) else v == w, k


def test_a_rebuild_forgets_the_removed_particles():
    gas, st, params = _substep_state()
    stepper.step(gas, st, params, st.t_int + 8, _grav)
    keep = np.ones(gas.n, dtype=bool)
    keep[[1, 2]] = False
    sink_step.compact(gas, st, keep)
    assert st.tree_gone_index.size == 2
    step_tree.step_trees(st, params, gas.position, gas.smoothing_length, gas.n, True)
    assert st.tree_gone_index.size == 0 and st.tree_gone_positions.shape == (0, 3)
    assert np.array_equal(st.tree_positions, gas.position)


def test_dual_tree_walk_through_a_pruned_tree():
    """The dual tree walk (``method="fmm"``) on a pruned, refreshed tree (400 of 3 000 particles
    removed, the rest moved): 99th percentile error against the direct sum within 1.5x a fresh
    tree's (measured 7.0e-5 against 4.9e-5)."""
    from cloudsph.gravity.fmm import FMM_LEAF_SIZE

    gas = evrard_particles(3000)
    pos0, h = gas.position, np.full(gas.n, 0.05)
    rng = np.random.default_rng(2)
    gone = np.sort(rng.choice(gas.n, 400, replace=False))
    keep, cur = _current(gas.n, gone)
    pos1 = (pos0 + rng.normal(size=pos0.shape) * 0.01)[keep]
    m1, h1 = gas.mass[keep], h[keep]
    ref, _ = direct_accelerations(pos1, m1, h1)

    def p99(tree):
        a, _ = accelerations(pos1, m1, h1, tree=tree, method="fmm", leaf_size=FMM_LEAF_SIZE)
        return np.percentile(np.linalg.norm(a - ref, axis=1) / np.linalg.norm(ref, axis=1), 99)

    fresh = p99(build_octree(pos1, FMM_LEAF_SIZE))
    pruned = step_tree.refresh_bounds(
        step_tree.prune_tree(build_octree(pos0, FMM_LEAF_SIZE), cur), pos1)
    assert fresh < 1e-3 and p99(pruned) < 1.5 * fresh
