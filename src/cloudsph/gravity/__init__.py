"""Self-gravity: kernel-softened Barnes-Hut tree with quadrupoles (thesis §3.2-3.2.3), G = 1.

Public API
----------
``accelerations(positions, masses, smoothing_lengths, theta=0.45, quadrupole=True, ...)``
    -> ``(accelerations (N, 3), potentials (N,))`` by the grouped tree walk (walk.py).
``direct_accelerations(positions, masses, smoothing_lengths, ...)``
    -> the same by O(N^2) direct summation with the same softening (direct.py).
``potential_energy(positions, masses, smoothing_lengths, ...)``
    -> ``W = 1/2 sum_i m_i Phi_i`` (self terms excluded).

``smoothing_lengths`` is the SPH h (kernel support 2h). ICM particles neither feel nor exert
gravity: pass ``gravitating = (kind != KIND_ICM)`` or only the gravitating particles. Sinks enter as
softened point masses through ``extra_sources=(positions, masses, softening_h)``: sources that
exert gravity but are not targets (call again with the sinks as targets for the force on them).
"""

from __future__ import annotations

import numpy as np
from numba import njit, parallel_chunksize

from cloudsph.errors import InputError
from cloudsph.gravity import walk4
from cloudsph.gravity.direct import direct_sum
from cloudsph.gravity.fmm import FMM_LEAF_SIZE, fmm_forces, pack_fmm_nodes
from cloudsph.gravity.moments import node_moments_sorted
from cloudsph.gravity.moments4 import gradient_coefficients4, raw_moments4_sorted
from cloudsph.gravity.taylor import KERNEL_ORDERS as LOCAL_ORDERS
from cloudsph.gravity.walk import (
    CRIT_BH,
    CRIT_ERROR,
    CRIT_RELATIVE,
    PAIR_GRADH,
    PAIR_MAX,
    PAIR_MEAN,
    make_groups,
    pack_nodes,
    walk_groups,
)
from cloudsph.gravity.walk4 import walk_groups4
from cloudsph.gravity.walkfmm import NEAR_BLOCK_SIZE, NEAR_GROUP_SIZE, THETA_M, walk_fmm
from cloudsph.tree.neighbours import take, tree_slots
from cloudsph.tree.octree import Octree, build_octree, node_max_sorted

__all__ = ["accelerations", "direct_accelerations", "potential_energy"]

#: mean (multipole interactions, particle pairs, sources in the group's local expansion) per
#: active target of the last ``accelerations`` call (a diagnostic for tuning and benchmarks)
last_interaction_counts = np.zeros(3)

#: (cell-cell expansions, multipole-particle evaluations, particle pairs, node pairs) per active target of
#: the last ``method="fmm"`` call
last_fmm_counts = np.zeros(4)

#: default ``theta_local`` of :func:`accelerations` (see its docstring and walk.py)
THETA_LOCAL = 0.1

_PAIR = {"mean": PAIR_MEAN, "max": PAIR_MAX, "gradh": PAIR_GRADH}
_CRIT = {"bh": CRIT_BH, "relative": CRIT_RELATIVE, "error": CRIT_ERROR}

#: solvers of :func:`accelerations`: the grouped tree walk, or the mutual cell-cell scheme
METHODS = ("walk", "fmm")


@njit(cache=True, fastmath=False)
def _scan(flat):
    """(all finite, smallest value) of a contiguous float64 array in one pass (no temporary
    boolean arrays: the checks of every call are O(N) and a sub-step pays them over all N)."""
    ok = True
    mn = np.inf
    for k in range(flat.shape[0]):
        x = flat[k]
        if not np.isfinite(x):
            ok = False
        elif x < mn:
            mn = x
    return ok, mn


def _as_f64(a, name, shape, nonnegative=False):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != shape:
        raise InputError(f"{name}: got shape {a.shape}; allowed: shape {shape}")
    ok, mn = _scan(a.reshape(-1))
    if not ok:
        raise InputError(f"{name}: got non-finite values; allowed: finite numbers")
    if nonnegative and mn < 0:
        raise InputError(f"{name}: got negative values; allowed: {name} >= 0")
    return a


def _mask(a, name, n, default):
    if a is None:
        return np.full(n, default, dtype=bool)
    a = np.asarray(a)
    if a.shape != (n,) or a.dtype != np.bool_:
        raise InputError(f"{name}: got {a.dtype} array of shape {a.shape}; allowed: bool[{n}]")
    return a


def _extra_sources(extra_sources):
    """``(positions (K, 3), masses (K,), h (K,))`` validated as float64 arrays."""
    try:
        ep, em, eh = extra_sources
    except (TypeError, ValueError):
        raise InputError("extra_sources: got an object that is not (positions, masses, h); "
                         "allowed: a tuple of arrays (K, 3), (K,), (K,)") from None
    ep = np.asarray(ep, dtype=np.float64)
    k = ep.shape[0] if ep.ndim == 2 else -1
    ep = _as_f64(ep, "extra_sources positions", (max(k, 0), 3))
    em = _as_f64(em, "extra_sources masses", (k,))
    eh = _as_f64(eh, "extra_sources h", (k,))
    if np.any(eh < 0) or np.any(em < 0):
        raise InputError("extra_sources: got negative masses or h; allowed: >= 0")
    return ep, em, eh


def _prepare(positions, masses, smoothing_lengths, pair_softening, zeta, omega):
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise InputError(f"positions: got shape {pos.shape}; allowed: (N, 3)")
    n = pos.shape[0]
    pos = _as_f64(pos, "positions", (n, 3))
    m = _as_f64(masses, "masses", (n,), nonnegative=True)
    h = _as_f64(smoothing_lengths, "smoothing_lengths", (n,), nonnegative=True)
    if pair_softening not in _PAIR:
        raise InputError(f"pair_softening: got {pair_softening!r}; allowed: {sorted(_PAIR)}")
    mode = _PAIR[pair_softening]
    if zeta is None and omega is None:
        zo = np.zeros(n)
        use_zeta = False
    else:
        if mode != PAIR_GRADH:
            raise InputError(f"zeta/omega: given with pair_softening={pair_softening!r}; "
                             "allowed: only with pair_softening='gradh'")
        if zeta is None:
            raise InputError("zeta: got None with omega given; allowed: a float array of shape (N,)")
        z = _as_f64(zeta, "zeta", (n,))
        om = np.ones(n) if omega is None else _as_f64(omega, "omega", (n,))
        if np.any(om == 0):
            raise InputError("omega: got zeros; allowed: nonzero grad-h correction factors")
        zo = z / om
        use_zeta = True
    return pos, m, h, mode, zo, use_zeta


def accelerations(positions, masses, smoothing_lengths, theta=0.45, quadrupole=True, *,
                  criterion="bh", alpha=0.005, old_accelerations=None, pair_softening="mean",
                  zeta=None, omega=None, active=None, gravitating=None, extra_sources=None,
                  G=1.0, leaf_size=16, group_size=None, direct_leaf_max=2,
                  opening_size="bbox", theta_local=THETA_LOCAL, tree: Octree | None = None,
                  method="walk", fmm_leaf_size=FMM_LEAF_SIZE, multipole_order=2,
                  sorted_positions=None, local_order=None, theta_cell=THETA_M,
                  near_block=None):
    """Kernel-softened self-gravity by the grouped tree walk (thesis §3.2-3.2.3).

    Parameters
    ----------
    positions, masses, smoothing_lengths : (N, 3), (N,), (N,) float arrays
        Code units; h has kernel support 2h (h = 0: Newtonian point mass).
    theta : float
        Opening angle theta_crit of eq. 3.18 (s = cell diagonal, d = distance to the centre of
        mass); default 0.45 (thesis).
    quadrupole : bool
        Include the quadrupole terms of eqs. 3.21-3.22 (else monopole only).
    criterion : "bh" | "relative" | "error"
        "relative" is the GADGET-2 criterion ``G M s^2 / d^4 < alpha |a_old|``; "error" its
        quadrupole-order form ``G M s^3 / d^5 < alpha |a_old|`` with ``s / d < theta`` as a
        ceiling (walk.py; with ``theta=1, alpha=5e-4`` a 99th-percentile error no larger than
        "bh" at 0.45, with 40 % fewer interactions on a Plummer sphere of 1e5; see
        docs/numerics/gravity.md). Without ``old_accelerations`` (a run has last step's) a "bh"
        pass at ``theta`` provides them first, which doubles the cost.
    pair_softening : "mean" | "max" | "gradh"
        Near-field softening: thesis ``h_ij = (h_i+h_j)/2``; ``max(h_i, h_j)`` (pytreegrav's
        choice); or the grad-h mean of the two kernels (Price & Monaghan 2007), which also accepts
        ``zeta`` and ``omega`` (per-particle, from the hydro engine) for the zeta correction.
    active : bool[N], optional
        Only active particles are targets (block time steps); others get zeros.
    gravitating : bool[N], optional
        Particles with False (ICM) neither feel nor exert gravity (zeros returned).
    extra_sources : (positions (K, 3), masses (K,), h (K,)), optional
        Additional softened point masses (sinks) that exert gravity but are not targets.
    G : float
        Gravitational constant (1 in code units).
    leaf_size, group_size, direct_leaf_max : int
        Tree leaf size; maximal particles per target group (None: 512, with ``local_order``
        ``walkfmm.NEAR_GROUP_SIZE``); accepted leaves with at most this many particles are
        summed directly instead of by their multipoles.
    opening_size : "bbox" | "cell"
        The size s of eq. 3.18: diagonal of the node's tight bounding box (default; the smallest
        box holding the cell's particles) or of the geometric octree cell (``sqrt(3) * side``,
        literally the thesis's "diagonal of the cell"; more nodes opened at the same theta).
    theta_local : float
        Far-field local expansion: an accepted node whose centre of mass is farther than
        ``r_g / theta_local`` from the centre of a target group (``r_g`` = half the diagonal of
        the group's box) enters a third-order Taylor expansion of its multipole field about the
        group centre, evaluated once per target, instead of being summed for every target
        (Dehnen 2002; see walk.py). 0 turns it off (plain grouped Barnes-Hut).
    tree : Octree, optional
        A tree already built over ``positions`` (only without a ``gravitating`` mask). With
        ``extra_sources`` the sources are then summed directly for the active targets (not put
        into the tree): exact for the same pair softening, O(active x K) for K sources.
    sorted_positions : (N, 3) array, optional
        ``positions[tree.order]``, only with ``tree``: the caller's copy in tree order (the
        stepper gathers it once per step for its kept tree and shares it), so the solver does
        not gather again.
    method : "walk" | "fmm"
        "walk": the grouped Barnes-Hut walk above (with ``theta_local`` = 0: the thesis's plain
        theta walk). "fmm": a dual tree walk over pairs of nodes (fmm.py): a source node is used
        as a multipole when ``2 r_B < theta d`` (r_B the radius of the node about its centre of
        mass, d the smallest distance from it to the receiving node's particles) and enters the
        receiving node's third-order Taylor expansion when that node's radius is below
        ``theta_local`` times the distance of the centres (cell-cell interactions, Dehnen 2002),
        else it is evaluated particle by particle. Only ``criterion="bh"``; ``group_size``,
        ``direct_leaf_max``, ``opening_size`` and ``leaf_size`` do not apply.
    fmm_leaf_size : int
        Leaf size of the tree built for ``method="fmm"`` (the walk uses ``leaf_size``).
    multipole_order : 2 | 4
        Highest multipole order of the walk's accepted nodes: 2 = quadrupole (eqs. 3.20-3.22,
        the thesis), 4 = octupole and hexadecapole too (walk4.py, moments4.py), whose error
        ``(s/d)^5`` lets theta open wider (theta 0.9: a smaller 99th-percentile force error than
        the quadrupole walk's at 0.45, 1.3-1.65x less CPU time at N = 1e5).
        Only with ``method="walk"`` and ``quadrupole=True``.
    local_order : int, optional
        With ``multipole_order=4``: the far field of every target group as a Taylor expansion of
        this order (4, 5 or 6; 6 with ``theta=0.9`` recommended) built top-down through the tree by cell-cell (M2L) and
        re-centring (L2L) terms (walkfmm.py, taylor.py, after Dehnen 2002): a source node B
        enters the expansion of a node A when ``r_A + b_B < theta_cell |c_A - z_B|`` and no pair
        can be softened; the rest (the near field) is walked by each group as with
        ``multipole_order=4`` at ``theta``. ``theta_local`` does not apply. Only with
        ``criterion="bh"`` and ``pair_softening="mean"`` without zeta. None: off.
    theta_cell : float
        The cell-cell acceptance ratio of ``local_order`` (default ``walkfmm.THETA_M``).
    near_block : int, optional
        With ``local_order``: the near field of a group is walked per block of its targets, the
        nodes of the group's subtree with at most this many particles (or its leaves), each
        with its own box for the opening and softening tests (fewer pairs and softened pairs
        per target); 0 = the whole group. None: ``walkfmm.NEAR_BLOCK_SIZE``.

    Returns
    -------
    accelerations : (N, 3) float64, potentials : (N,) float64 (self term excluded).
    """
    if tree is not None and extra_sources is not None and gravitating is None:
        # a prebuilt (kept) tree over the particles; the extra sources (few sinks, moving) are
        # summed directly for the active targets instead of entering the tree (exact for the
        # same pair softening; O(active x K))
        acc, pot = accelerations(positions, masses, smoothing_lengths, theta, quadrupole,
                                 criterion=criterion, alpha=alpha,
                                 old_accelerations=old_accelerations,
                                 pair_softening=pair_softening, zeta=zeta, omega=omega,
                                 active=active, G=G, leaf_size=leaf_size,
                                 group_size=group_size, direct_leaf_max=direct_leaf_max,
                                 opening_size=opening_size, theta_local=theta_local, tree=tree,
                                 method=method, fmm_leaf_size=fmm_leaf_size,
                                 multipole_order=multipole_order,
                                 sorted_positions=sorted_positions, local_order=local_order,
                                 theta_cell=theta_cell, near_block=near_block)
        _add_extra_direct(acc, pot, positions, masses, smoothing_lengths, active, extra_sources,
                          pair_softening, zeta, omega, G)
        return acc, pot
    pos, m, h, mode, zo, use_zeta = _prepare(positions, masses, smoothing_lengths,
                                             pair_softening, zeta, omega)
    n = pos.shape[0]
    if method not in METHODS:
        raise InputError(f"method: got {method!r}; allowed: {list(METHODS)}")
    if method == "fmm" and criterion != "bh":
        raise InputError(f"criterion: got {criterion!r} with method='fmm'; allowed: 'bh' (the "
                         "mutual scheme has no per-target old acceleration)")
    if multipole_order not in (2, 4):
        raise InputError(f"multipole_order: got {multipole_order!r}; allowed: 2, 4")
    if multipole_order == 4 and (method != "walk" or not quadrupole):
        raise InputError(f"multipole_order: got 4 with method={method!r}, quadrupole="
                         f"{quadrupole}; allowed: 4 only with method='walk', quadrupole=True")
    if criterion not in _CRIT:
        raise InputError(f"criterion: got {criterion!r}; allowed: {sorted(_CRIT)}")
    if local_order is not None:
        if local_order not in LOCAL_ORDERS:
            raise InputError(f"local_order: got {local_order!r}; allowed: None or one of "
                             f"{list(LOCAL_ORDERS)}")
        if multipole_order != 4 or criterion != "bh" or mode != PAIR_MEAN or use_zeta:
            raise InputError(f"local_order: got {local_order} with multipole_order="
                             f"{multipole_order}, criterion={criterion!r}, pair_softening="
                             f"{pair_softening!r}{', zeta' if use_zeta else ''}; allowed: only "
                             "with multipole_order=4, criterion='bh', pair_softening='mean' "
                             "and no zeta")
        if not (0.0 < float(theta_cell) < 1.0):
            raise InputError(f"theta_cell: got {theta_cell}; allowed: 0 < theta_cell < 1")
    if group_size is None:
        group_size = 512 if local_order is None else NEAR_GROUP_SIZE
    if near_block is None:
        near_block = NEAR_BLOCK_SIZE
    elif int(near_block) < 0:
        raise InputError(f"near_block: got {near_block}; allowed: integer >= 0 (0 = the whole "
                         "group)")
    if not (0.0 < float(theta) <= 2.0):
        raise InputError(f"theta: got {theta}; allowed: 0 < theta <= 2 (s = cell diagonal)")
    if float(alpha) <= 0.0:
        raise InputError(f"alpha: got {alpha}; allowed: alpha > 0")
    for name, v in (("leaf_size", leaf_size), ("group_size", group_size),
                    ("fmm_leaf_size", fmm_leaf_size)):
        if int(v) < 1:
            raise InputError(f"{name}: got {v}; allowed: integer >= 1")
    if opening_size not in ("bbox", "cell"):
        raise InputError(f"opening_size: got {opening_size!r}; allowed: 'bbox', 'cell'")
    if not (0.0 <= float(theta_local) < 1.0):
        raise InputError(f"theta_local: got {theta_local}; allowed: 0 <= theta_local < 1 "
                         "(0 = no local expansion)")
    if int(direct_leaf_max) < 0:
        raise InputError(f"direct_leaf_max: got {direct_leaf_max}; allowed: integer >= 0")
    act = _mask(active, "active", n, True)
    grav = _mask(gravitating, "gravitating", n, True)

    acc = np.zeros((n, 3))
    pot = np.zeros(n)
    if criterion in ("relative", "error"):
        if old_accelerations is None:
            a0, _ = accelerations(pos, m, h, theta, quadrupole, pair_softening=pair_softening,
                                  zeta=zeta, omega=omega, active=act, gravitating=grav,
                                  extra_sources=extra_sources, G=1.0, leaf_size=leaf_size,
                                  group_size=group_size, direct_leaf_max=direct_leaf_max,
                                  opening_size=opening_size, theta_local=theta_local,
                                  tree=tree, sorted_positions=sorted_positions)
        else:
            a0 = _as_f64(old_accelerations, "old_accelerations", (n, 3)) / G
        amod = np.sqrt(np.sum(a0 * a0, axis=1))
    else:
        amod = None  # not read by the geometric criterion

    idx = np.flatnonzero(grav)
    if idx.shape[0] == n:  # all gravitate: the arrays themselves (no copies)
        src_pos, src_m, src_h, src_zo, src_act, src_amod = pos, m, h, zo, act, amod
    else:
        src_pos, src_m, src_h, src_zo = pos[idx], m[idx], h[idx], zo[idx]
        src_act, src_amod = act[idx], (None if amod is None else amod[idx])
    if extra_sources is not None:
        ep, em, eh = _extra_sources(extra_sources)
        k = em.shape[0]
        src_pos = np.concatenate([src_pos, ep])
        src_m = np.concatenate([src_m, em])
        src_h = np.concatenate([src_h, eh])
        src_zo = np.concatenate([src_zo, np.zeros(k)])
        src_act = np.concatenate([src_act, np.zeros(k, dtype=bool)])
        if src_amod is not None:
            src_amod = np.concatenate([src_amod, np.zeros(k)])
    if src_pos.shape[0] == 0 or not np.any(src_act):
        return acc, pot
    if tree is None:
        if sorted_positions is not None:
            raise InputError("sorted_positions: given without a tree; allowed: only together "
                             "with the prebuilt `tree` they are ordered by")
        tree = build_octree(src_pos, leaf_size=int(fmm_leaf_size if method == "fmm" else leaf_size))
    elif (gravitating is not None and not np.all(grav)) or extra_sources is not None:
        raise InputError("tree: got a prebuilt tree together with a gravitating mask or extra "
                         "sources; allowed: a prebuilt tree only over all of `positions`")
    elif tree.order.shape[0] != n:
        raise InputError(f"tree: got a tree over {tree.order.shape[0]} particles; allowed: {n}")
    order = tree.order
    # the sources in tree order, once (compiled gathers: numpy's fancy indexing costs several
    # times more, which a sub-step with few active targets pays over all N)
    ns = order.shape[0]
    if sorted_positions is None:
        spos = take(src_pos, order)
    elif np.shape(sorted_positions) != (ns, 3):
        raise InputError(f"sorted_positions: got shape {np.shape(sorted_positions)} for a tree over "
                         f"{ns} particles; allowed: ({ns}, 3), positions[tree.order]")
    else:
        spos = np.ascontiguousarray(sorted_positions, dtype=np.float64)
    sm, sh = take(src_m, order), take(src_h, order)
    # zero arrays need no gather, and the active mask is set from the active slots (O(active)
    # once the tree's slot index is cached, as for a tree kept across sub-steps)
    szo = take(src_zo, order) if use_zeta else np.zeros(ns)
    sact = np.zeros(ns, dtype=bool)
    sact[tree_slots(tree)[np.flatnonzero(src_act)]] = True
    nmass, ncom, nquad, ndiag = node_moments_sorted(tree, spos, sm)
    if method == "fmm":
        recf, reci = pack_fmm_nodes(tree, ncom, nquad, nmass, node_max_sorted(tree, sh), spos,
                                    sact)
        out_acc, out_pot, counts = fmm_forces(recf, reci, spos, sm, sh, szo, use_zeta, mode,
                                              float(theta), float(theta_local), bool(quadrupole))
        nt = max(int(sact.sum()), 1)
        last_fmm_counts[:] = counts / nt
        last_interaction_counts[:] = (counts[1] / nt, 2.0 * counts[2] / nt, 0.0)
        return _scatter(out_acc, out_pot, order, idx, sact, acc, pot, G)
    if opening_size == "cell":
        ndiag = np.sqrt(3.0) * tree.node_size
    nhmax = node_max_sorted(tree, sh)
    nodef, nodei = pack_nodes(tree, nmass, ncom, nquad, ndiag, nhmax)
    groups = make_groups(tree, sact, int(group_size))
    amod_sorted = take(src_amod, order) if src_amod is not None else np.zeros(ns)
    if local_order is not None:
        # every active slot's row is written (as for walk_groups below): no zeroing
        out_acc = np.empty((order.shape[0], 3))
        out_pot = np.empty(order.shape[0])
        out_nint = np.empty((order.shape[0], 3), dtype=np.int64)
        raw = raw_moments4_sorted(tree, spos, sm, nmass, ncom)
        with parallel_chunksize(4):
            nm2l = walk_fmm(nodef, nodei, gradient_coefficients4(raw), raw,
                            spos, sm, sh, sact, groups, float(theta), int(direct_leaf_max),
                            float(theta_cell), int(local_order), out_acc, out_pot, out_nint,
                            int(near_block))
        nt = max(int(sact.sum()), 1)
        last_interaction_counts[:] = out_nint[sact].sum(axis=0) / nt
        last_interaction_counts[2] = nm2l / nt
        return _scatter(out_acc, out_pot, order, idx, sact, acc, pot, G)
    if multipole_order == 4:
        # every active slot's row is written (as for walk_groups below): no zeroing
        out_acc = np.empty((order.shape[0], 3))
        out_pot = np.empty(order.shape[0])
        out_nint = np.empty((order.shape[0], 3), dtype=np.int64)
        ncoef = gradient_coefficients4(raw_moments4_sorted(tree, spos, sm, nmass, ncom))
        with parallel_chunksize(4):
            walk_groups4(nodef, nodei, ncoef, spos, sm, sh, szo, use_zeta, sact, amod_sorted,
                         groups, _CRIT[criterion], float(theta), float(alpha), mode,
                         int(direct_leaf_max), float(theta_local),
                         float(walk4.QUAD_FRACTION * theta), out_acc, out_pot, out_nint)
        last_interaction_counts[:] = out_nint[sact].sum(axis=0) / max(int(sact.sum()), 1)
        return _scatter(out_acc, out_pot, order, idx, sact, acc, pot, G)
    # the walk assigns every active slot's row, and only those rows are read (_scatter): no
    # zeroing of the N rows (a sub-step with few targets would pay it over all N)
    out_acc = np.empty((order.shape[0], 3))
    out_pot = np.empty(order.shape[0])
    out_nint = np.empty((order.shape[0], 3), dtype=np.int64)
    with parallel_chunksize(4):  # dynamic hand-out of group blocks (load balance)
        walk_groups(nodef, nodei, spos, sm, sh, szo, use_zeta, sact, amod_sorted,
                    groups, _CRIT[criterion],
                    float(theta), float(alpha), mode, bool(quadrupole), int(direct_leaf_max),
                    float(theta_local), out_acc, out_pot, out_nint)
    last_interaction_counts[:] = out_nint[sact].sum(axis=0) / max(int(sact.sum()), 1)
    return _scatter(out_acc, out_pot, order, idx, sact, acc, pot, G)


def _add_extra_direct(acc, pot, positions, masses, smoothing_lengths, active, extra_sources,
                      pair_softening, zeta, omega, G):
    """Add the field of ``extra_sources`` (positions, masses, h) at the active targets by direct
    summation with the tree's pair softening (eqs. 3.31-3.32)."""
    pos, m, h, mode, zo, use_zeta = _prepare(positions, masses, smoothing_lengths,
                                             pair_softening, zeta, omega)
    n = pos.shape[0]
    ep, em, eh = _extra_sources(extra_sources)
    k = em.shape[0]
    tidx = np.flatnonzero(_mask(active, "active", n, True))
    if k == 0 or tidx.size == 0:
        return
    a, p = direct_sum(np.ascontiguousarray(pos[tidx]), h[tidx], zo[tidx], ep, em, eh,
                      np.zeros(k), use_zeta, np.full(tidx.size, -1, dtype=np.int64), mode)
    acc[tidx] += G * a
    pot[tidx] += G * p


def _scatter(out_acc, out_pot, order, idx, sact, acc, pot, G):
    """Slot-order results back to the caller's particles (G applied, inactive ones zero).

    Only the active targets' slots are touched (O(active), not O(N): a sub-step with a few
    active particles pays nothing here for the others, which keep the zeros of ``acc``/``pot``)."""
    slots = np.flatnonzero(sact)  # active target slots (extra sources are never targets)
    who = order[slots]
    acc[idx[who]] = G * out_acc[slots]
    pot[idx[who]] = G * out_pot[slots]
    return acc, pot


def direct_accelerations(positions, masses, smoothing_lengths, *, targets=None,
                         pair_softening="mean", zeta=None, omega=None, gravitating=None,
                         extra_sources=None, G=1.0):
    """O(N^2) direct summation with the tree's softening (reference; direct.py).

    ``targets``: optional integer indices of the particles whose acceleration is wanted; the
    returned arrays then have ``len(targets)`` rows. Other arguments as in ``accelerations``.
    """
    pos, m, h, mode, zo, use_zeta = _prepare(positions, masses, smoothing_lengths,
                                             pair_softening, zeta, omega)
    n = pos.shape[0]
    grav = _mask(gravitating, "gravitating", n, True)
    tidx = np.arange(n) if targets is None else np.asarray(targets, dtype=np.int64)
    if tidx.ndim != 1 or (tidx.size and (tidx.min() < 0 or tidx.max() >= n)):
        raise InputError(f"targets: got indices outside [0, {n}); allowed: indices of particles")
    src = np.flatnonzero(grav)
    spos, sm, sh, szo = pos[src], m[src], h[src], zo[src]
    where = np.full(n, -1, dtype=np.int64)
    where[src] = np.arange(src.size)
    self_index = where[tidx]
    if extra_sources is not None:
        ep, em, eh = (np.asarray(a, dtype=np.float64) for a in extra_sources)
        spos = np.concatenate([spos, ep.reshape(-1, 3)])
        sm = np.concatenate([sm, em])
        sh = np.concatenate([sh, eh])
        szo = np.concatenate([szo, np.zeros(em.shape[0])])
    acc, pot = direct_sum(np.ascontiguousarray(pos[tidx]), h[tidx], zo[tidx],
                          np.ascontiguousarray(spos), sm, sh, szo, use_zeta, self_index, mode)
    feel = grav[tidx]
    acc[~feel] = 0.0
    pot[~feel] = 0.0
    return G * acc, G * pot


def potential_energy(positions, masses, smoothing_lengths, *, method="tree",
                     include_self=False, **kwargs):
    """Total gravitational potential energy ``W = 1/2 sum_i m_i Phi_i``.

    ``method``: "tree" (``accelerations`` with ``kwargs``) or "direct". ``include_self`` adds the
    self terms ``1/2 G sum_i m_i^2 phi(0, h_i) = -0.7 G sum_i m_i^2 / h_i`` (eq. 3.32 at r = 0),
    which belong to the energy that the grad-h scheme conserves (Price & Monaghan 2007) and vary
    when h does; they are a constant for fixed h.
    """
    m = np.asarray(masses, dtype=np.float64)
    if method == "tree":
        _, pot = accelerations(positions, masses, smoothing_lengths, **kwargs)
    elif method == "direct":
        _, pot = direct_accelerations(positions, masses, smoothing_lengths, **kwargs)
    else:
        raise InputError(f"method: got {method!r}; allowed: 'tree', 'direct'")
    grav = kwargs.get("gravitating")
    if grav is not None:
        m = np.where(grav, m, 0.0)
    w = 0.5 * float(np.sum(m * pot))
    if include_self:
        h = np.asarray(smoothing_lengths, dtype=np.float64)
        if np.any((m > 0) & (h <= 0)):
            raise InputError("include_self: got particles with h = 0; allowed: h > 0 (the self "
                             "energy of a point mass is infinite)")
        with np.errstate(divide="ignore", invalid="ignore"):
            w += kwargs.get("G", 1.0) * float(np.sum(np.where(m > 0, -0.7 * m * m / h, 0.0)))
    return w
