"""Order-4 walk with hierarchical local expansions of order p (``local_order=p``), G = 1.

The far field of every target group is an order-p Taylor expansion (taylor.py) about the
group's centre of mass, built top-down through the tree (one-sided cell-cell interactions, as
in the downward pass of a fast multipole method; Dehnen 2002, J. Comput. Phys. 179, 27, §2-3):

* every tree node A holding an active particle (above and down to the target groups, in the
  tree's depth-first order) inherits its parent's expansion, re-centred at its own centre of
  mass c_A (L2L, exact), and its parent's *pending list* of source nodes;
* each source B of that list (and each child of an opened B), with ``R = |c_A - z_B|`` and
  r_A, b_B the largest distances of A's / B's particles from their centres of mass (computed
  on first use, :func:`node_radius`):

      (r_A + b_B) < theta_m R and no pair can be softened      B's order-4 moments go into A's
          (box-box distance > h_max,A + h_max,B)               expansion (M2L, taylor.py T1)
      else, if B is not a leaf and b_B > r_A                   B is opened (its children tested)
      else                                                     B stays pending for A's children

  (the M2L terms of A's accepted sources are summed in one batch, ``m2lb``: vectorised over
  the sources);
* a target group's pending list is its near field: the group walks it with the order-4 walk
  (walk4.py: ``s/d < theta`` hexadecapoles evaluated per target, opened leaves gathered into
  Newtonian and softened pair lists) block by block of its targets (``near_block``: the
  subtree nodes of at most that many particles, each with its own box, so that the opening
  and softening tests see a small box: fewer pairs and fewer softened pairs per target), and
  every target adds the group's expansion at its offset from c_A (T4).

Truncation: an M2L term has a relative acceleration error ``~((r_A + b_B)/R)^p <= theta_m^p``
(the potential's ``^(p+1)``; tests/test_gravity_local_order.py); the
per-target hexadecapoles ``(s/d)^5`` as in walk4.py, d measured from the block's box.

Deterministic: the downward pass is serial in the tree order; the groups' evaluations are
independent (prange over fixed blocks, as in walk.py); the pair sums use walk4's ``sum_newton``
/ ``sum_softened`` and the batched M2L ``m2lb`` reassociates its sums over a node's sources
(both deterministic per machine and thread-independent, see walk4.py; ``M2L_BATCH = False``
gives the source-by-source sums), the rest runs without fastmath. Only the thesis pair
softening ``h_ij = (h_i + h_j)/2`` without the zeta correction and the geometric criterion are
supported.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from cloudsph.gravity._taylor_kernels import (
    field4,
    field5,
    field6,
    l2l4,
    l2l5,
    l2l6,
    m2l4,
    m2l5,
    m2l6,
    m2lb4,
    m2lb5,
    m2lb6,
)
from cloudsph.gravity.moments4 import NGRAD
from cloudsph.gravity.taylor import SOURCE_FACTORS
from cloudsph.gravity.walk import (
    F_COM,
    F_DIAG2,
    F_HI,
    F_HMAX,
    F_LEAF,
    F_LO,
    F_MASS,
    I_COUNT,
    I_SKIP,
    I_START,
    _grow1,
    _grow2,
    active_box,
    chunk_stride,
    count_active,
    node_box_d2,
    point_box_d2,
    push_leaf,
    push_node,
    target_buffers,
    write_targets,
)
from cloudsph.gravity.walk4 import NB, _grow_cols, gather_pairs, sum_hexadecapoles, sum_newton, sum_softened

#: default multipole-to-local acceptance ``(r_A + b_B) / R < THETA_M`` of :func:`downward`
THETA_M = 0.45

#: cell-cell terms with ``(r_A + b_B) / R < THETA_LOW`` are computed to order 4 only (their
#: truncation ``~ratio^4`` below the order-p terms' at the acceptance limit); 0 = never
THETA_LOW = 0.0

#: the M2L terms of a node's accepted sources in one vectorised batch (``m2lb``, sums
#: reassociated over the batch); False: one source at a time in list order (``m2l``)
M2L_BATCH = True

#: default expansion order of ``local_order``
LOCAL_ORDER = 6

#: default group size with ``local_order`` (the groups carry only the near field)
NEAR_GROUP_SIZE = 256

#: default ``near_block``: each group's near field is walked per block of at most this many
#: particles (0 = the whole group)
NEAR_BLOCK_SIZE = 0

#: (source tests, pending-list capacity) of the last downward pass (diagnostics)
LAST_TESTS = np.zeros(2, dtype=np.int64)


@njit(cache=True, fastmath=False)
def node_geometry(nodef):
    """(expansion centres = centres of mass (m, 3), radii (m,) set to -1: :func:`node_radius`
    fills them in where the downward pass needs them)."""
    m = nodef.shape[0]
    cen = np.empty((m, 3))
    rad = np.full(m, -1.0)
    for i in range(m):
        cen[i, 0] = nodef[i, F_COM]
        cen[i, 1] = nodef[i, F_COM + 1]
        cen[i, 2] = nodef[i, F_COM + 2]
    return cen, rad


@njit(cache=True, fastmath=False, inline="always")
def node_radius(nodef, nodei, spos, rad, i):
    """The largest distance of node i's particles from its centre of mass (r_A for a target,
    b_B for a source), computed on first use and kept in ``rad[i]`` (a sub-step's pass touches
    few nodes: no O(N x depth) sweep over all of them)."""
    r = rad[i]
    if r >= 0.0:
        return r
    c0 = nodef[i, F_COM]
    c1 = nodef[i, F_COM + 1]
    c2 = nodef[i, F_COM + 2]
    r2 = 0.0
    j0 = nodei[i, I_START]
    for j in range(j0, j0 + nodei[i, I_COUNT]):
        u = (spos[j, 0] - c0) ** 2 + (spos[j, 1] - c1) ** 2 + (spos[j, 2] - c2) ** 2
        if u > r2:
            r2 = u
    r = np.sqrt(r2)
    rad[i] = r
    return r


@njit(cache=True, fastmath=False)
def downward(nodef, nodei, spos, sact, isgroup, raw, fsrc, cen, rad, theta_m, p, nk, theta_low,
             batch):
    """The top-down pass (module docstring). The sources' factors of (T1) are
    ``raw[j] * fsrc`` (the raw moments times ``taylor.source_coefficients``' factors, formed here
    for the accepted sources only: bitwise that function's products, without its pass over all
    nodes). Returns (local expansions ``loc`` of the visited
    nodes, node i's in row ``lrow[i]`` (-1: not visited), valid for the target groups; the
    pending lists ``pend``, node i's in ``pend[pst[i]:pen[i]]``;
    the number of M2L terms)."""
    m = nodei.shape[0]
    n = sact.shape[0]
    csum = np.zeros(n + 1, dtype=np.int64)
    for k in range(n):
        csum[k + 1] = csum[k] + (1 if sact[k] else 0)
    # expansions only for the visited nodes (those with an active target), in visit order:
    # node i's is loc[lrow[i]] (a sub-step with few targets does not pay for all nodes)
    lrow = np.full(m, -1, dtype=np.int64)
    lcap = 64
    loc = np.empty((lcap, nk))
    nrow = 0
    pst = np.zeros(m, dtype=np.int64)
    pen = np.zeros(m, dtype=np.int64)
    pcap = 4096
    pend = np.empty(pcap, dtype=np.int64)
    npend = 0
    wcap = 256
    work = np.empty(wcap, dtype=np.int64)
    anc = np.empty(64, dtype=np.int64)
    sp = 0
    root = np.zeros(1, dtype=np.int64)
    # the accepted sources of the node being visited, batched for m2lb (columns)
    nmt = raw.shape[1]
    mrow = np.empty(nmt)
    bcap = 256
    bx = np.empty(bcap)
    by = np.empty(bcap)
    bz = np.empty(bcap)
    bm = np.empty((nmt, bcap))
    nb = 0
    nm2l = 0
    ntest = 0
    thm2 = theta_m * theta_m
    thl2 = theta_low * theta_low
    i = 0
    while i < m:
        b = nodei[i, I_START]
        c = nodei[i, I_COUNT]
        if csum[b + c] - csum[b] == 0:
            i = nodei[i, I_SKIP]
            continue
        while sp > 0 and nodei[anc[sp - 1], I_SKIP] <= i:
            sp -= 1
        # inherited expansion and pending list
        if nrow >= lcap:
            lcap *= 2
            loc = _grow2(loc, lcap)
        lrow[i] = nrow
        li = loc[nrow]
        nrow += 1
        nw = 0
        if sp == 0:
            li[:] = 0.0
            src_list = root
            s0 = 0
            s1 = 1
        else:
            par = anc[sp - 1]
            tx = cen[i, 0] - cen[par, 0]
            ty = cen[i, 1] - cen[par, 1]
            tz = cen[i, 2] - cen[par, 2]
            lp = loc[lrow[par]]
            if p == 4:
                l2l4(li, lp, tx, ty, tz)
            elif p == 5:
                l2l5(li, lp, tx, ty, tz)
            else:
                l2l6(li, lp, tx, ty, tz)
            src_list = pend
            s0 = pst[par]
            s1 = pen[par]
        # the work stack, in reverse so that sources are taken in list order
        if s1 - s0 > wcap:
            wcap = 2 * (s1 - s0)
            work = _grow1(work, wcap)
        for t in range(s1 - 1, s0 - 1, -1):
            work[nw] = src_list[t]
            nw += 1
        pst[i] = npend
        ax0 = nodef[i, F_LO]
        ax1 = nodef[i, F_LO + 1]
        ax2 = nodef[i, F_LO + 2]
        bx0 = nodef[i, F_HI]
        bx1 = nodef[i, F_HI + 1]
        bx2 = nodef[i, F_HI + 2]
        ha = nodef[i, F_HMAX]
        rai = node_radius(nodef, nodei, spos, rad, i)
        c0 = cen[i, 0]
        c1 = cen[i, 1]
        c2 = cen[i, 2]
        while nw > 0:
            nw -= 1
            j = work[nw]
            ntest += 1
            if nodef[j, F_MASS] == 0.0:
                continue
            rx = c0 - nodef[j, F_COM]
            ry = c1 - nodef[j, F_COM + 1]
            rz = c2 - nodef[j, F_COM + 2]
            r2 = rx * rx + ry * ry + rz * rz
            bbj = node_radius(nodef, nodei, spos, rad, j)
            w = rai + bbj
            ok = w * w < thm2 * r2
            if ok:
                d2 = node_box_d2(nodef, j, ax0, ax1, ax2, bx0, bx1, bx2)
                rs = ha + nodef[j, F_HMAX]
                ok = d2 > rs * rs
            if ok and (w * w < thl2 * r2 or not batch):
                for q in range(nmt):
                    mrow[q] = raw[j, q] * fsrc[q]
            if ok:
                if w * w < thl2 * r2:
                    # well inside the acceptance: the order-4 terms of (T1) suffice (the
                    # first 35 coefficients; the layouts of all orders share their start)
                    m2l4(li, mrow, rx, ry, rz)
                elif not batch:
                    # one source at a time (the reference order of the sums)
                    if p == 4:
                        m2l4(li, mrow, rx, ry, rz)
                    elif p == 5:
                        m2l5(li, mrow, rx, ry, rz)
                    else:
                        m2l6(li, mrow, rx, ry, rz)
                else:
                    if nb >= bcap:
                        bcap *= 2
                        bx = _grow1(bx, bcap)
                        by = _grow1(by, bcap)
                        bz = _grow1(bz, bcap)
                        bm = _grow_cols(bm, bcap)
                    bx[nb] = rx
                    by[nb] = ry
                    bz[nb] = rz
                    for q in range(nmt):
                        bm[q, nb] = raw[j, q] * fsrc[q]
                    nb += 1
                nm2l += 1
            elif nodef[j, F_LEAF] == 0.0 and bbj > rai:
                # open B: its children onto the stack (reverse order: taken in tree order)
                e = nodei[j, I_SKIP]
                nch = 0
                q = j + 1
                while q < e:
                    nch += 1
                    q = nodei[q, I_SKIP]
                if nw + nch > wcap:
                    wcap = 2 * (nw + nch)
                    work = _grow1(work, wcap)
                q = j + 1
                k = nw + nch - 1
                while q < e:
                    work[k] = q
                    k -= 1
                    q = nodei[q, I_SKIP]
                nw += nch
            else:
                if npend >= pcap:
                    pcap *= 2
                    pend = _grow1(pend, pcap)
                pend[npend] = j
                npend += 1
        if nb > 0:
            # the node's accepted sources, in list order, in one batch (T1)
            if p == 4:
                m2lb4(li, bm, bx, by, bz, nb)
            elif p == 5:
                m2lb5(li, bm, bx, by, bz, nb)
            else:
                m2lb6(li, bm, bx, by, bz, nb)
            nb = 0
        pen[i] = npend
        if isgroup[i]:
            i = nodei[i, I_SKIP]
        else:
            if sp >= anc.shape[0]:
                anc = _grow1(anc, 2 * anc.shape[0])
            anc[sp] = i
            sp += 1
            i += 1
    return loc, lrow, pend, pst, pen, nm2l, ntest


@njit(cache=True, fastmath=False, parallel=True, error_model="numpy")
def near_groups(nodef, nodei, ncoef, spos, smass, sh, sact, groups, theta, direct_leaf_max,
                loc, lrow, pend, pst, pen, cen, p, sub, out_acc, out_pot, out_nint):
    """Each group: its pending list walked with the order-4 criterion ``s/d < theta`` (walk4.py,
    distances from the group's active box), the pair lists summed, the group's local expansion
    ``loc[lrow[g]]`` added at each target's offset from ``cen[g]``. ``out_nint[k]`` = (multipoles,
    pairs, pending-list length) of the target's group."""
    ngroups = groups.shape[0]
    nchunk, stride = chunk_stride(ngroups)
    theta2 = theta * theta
    for ch in prange(nchunk):
        blk = (ch * stride) % nchunk
        g0 = (blk * ngroups) // nchunk
        g1 = ((blk + 1) * ngroups) // nchunk
        ncap = 256
        nbuf = np.empty((ncap, NB))
        lcap = 256
        lbuf = np.empty((lcap, 3), dtype=np.int64)
        scap = 1024
        pn = np.empty((4, scap))
        ps = np.empty((5, scap))
        pslot = np.empty(scap, dtype=np.int64)
        glo = np.empty(3)
        ghi = np.empty(3)
        tcap = 64
        tx, ty, tz, _, _, tslot, ax, ay, az, ph = target_buffers(tcap)
        for gi in range(g0, g1):
            g = groups[gi]
            # the group's near field, target block by target block: the group's subtree nodes
            # of at most `sub` particles (or its leaves; `sub` = 0: the group itself), each with
            # its own active box for the opening and softening tests
            sg = g
            send = nodei[g, I_SKIP]
            while sg < send:
                if sub > 0 and nodei[sg, I_COUNT] > sub and nodef[sg, F_LEAF] == 0.0:
                    sg += 1
                    continue
                b = nodei[sg, I_START]
                e = b + nodei[sg, I_COUNT]
                sg = nodei[sg, I_SKIP]
                anyact, ghmax, _ = active_box(b, e, sact, spos, sh, sh, glo, ghi)
                if not anyact:
                    continue  # no active target in this block
                lo0 = glo[0]
                lo1 = glo[1]
                lo2 = glo[2]
                hi0 = ghi[0]
                hi1 = ghi[1]
                hi2 = ghi[2]
                nn = 0
                nl = 0
                for it in range(pst[g], pen[g]):
                    i = pend[it]
                    iend = nodei[i, I_SKIP]
                    while i < iend:
                        cx = nodef[i, F_COM]
                        cy = nodef[i, F_COM + 1]
                        cz = nodef[i, F_COM + 2]
                        d2 = point_box_d2(cx, cy, cz, lo0, lo1, lo2, hi0, hi1, hi2)
                        accept = nodef[i, F_DIAG2] < theta2 * d2
                        leaf = nodef[i, F_LEAF] != 0.0
                        if not (accept or leaf):
                            i += 1
                            continue
                        bb2 = node_box_d2(nodef, i, lo0, lo1, lo2, hi0, hi1, hi2)
                        rs = ghmax + nodef[i, F_HMAX]
                        soft = bb2 <= rs * rs
                        accept = accept and not soft
                        j0 = nodei[i, I_START]
                        j1 = j0 + nodei[i, I_COUNT]
                        tiny = leaf and j1 - j0 <= direct_leaf_max
                        if accept and not tiny:
                            nbuf, nn = push_node(nbuf, nn, nodef, i, ncoef, 0, NGRAD)
                            i = nodei[i, I_SKIP]
                        elif accept or leaf:
                            lbuf, nl = push_leaf(lbuf, nl, j0, j1, soft)
                            i = nodei[i, I_SKIP]
                        else:
                            i += 1
                npairs = 0
                for t in range(nl):
                    npairs += lbuf[t, 1] - lbuf[t, 0]
                pn, ps, pslot, nnw, nsf = gather_pairs(lbuf, nl, True, spos, smass, sh, lo0, lo1, lo2,
                                                       hi0, hi1, hi2, ghmax, pn, ps, pslot)
                nt = count_active(b, e, sact)
                if nt > tcap:
                    tcap = nt
                    tx, ty, tz, _, _, tslot, ax, ay, az, ph = target_buffers(tcap)
                nt = 0
                lg = loc[lrow[g]]
                for k in range(b, e):
                    if sact[k]:
                        x = spos[k, 0]
                        y = spos[k, 1]
                        z = spos[k, 2]
                        tx[nt] = x
                        ty[nt] = y
                        tz[nt] = z
                        tslot[nt] = k
                        p2, gx2, gy2, gz2 = sum_newton(pn, nnw, x, y, z)
                        p3, gx3, gy3, gz3 = sum_softened(ps, pslot, nsf, x, y, z, sh[k], k)
                        if p == 4:
                            p1, gx1, gy1, gz1 = field4(lg, x - cen[g, 0], y - cen[g, 1], z - cen[g, 2])
                        elif p == 5:
                            p1, gx1, gy1, gz1 = field5(lg, x - cen[g, 0], y - cen[g, 1], z - cen[g, 2])
                        else:
                            p1, gx1, gy1, gz1 = field6(lg, x - cen[g, 0], y - cen[g, 1], z - cen[g, 2])
                        ax[nt] = gx1 + (gx2 + gx3)
                        ay[nt] = gy1 + (gy2 + gy3)
                        az[nt] = gz1 + (gz2 + gz3)
                        ph[nt] = p1 + (p2 + p3)
                        nt += 1
                sum_hexadecapoles(nbuf, nn, tx, ty, tz, nt, ax, ay, az, ph)
                write_targets(tslot, nt, ax, ay, az, ph, nn, npairs, pen[g] - pst[g], out_acc, out_pot, out_nint)


def walk_fmm(nodef, nodei, ncoef, raw, spos, smass, sh, sact, groups, theta, direct_leaf_max,
             theta_m, p, out_acc, out_pot, out_nint, near_block=0):
    """The downward pass and the groups' near fields (module docstring; ``raw`` the nodes' raw
    moments, moments4.py); returns the number of M2L terms."""
    nk = (p + 1) * (p + 2) * (p + 3) // 6
    cen, rad = node_geometry(nodef)
    isgroup = np.zeros(nodei.shape[0], dtype=np.bool_)
    isgroup[groups] = True
    loc, lrow, pend, pst, pen, nm2l, ntest = downward(nodef, nodei, spos, sact, isgroup, raw, SOURCE_FACTORS, cen, rad,
                                         float(theta_m), int(p), nk, float(THETA_LOW),
                                         bool(M2L_BATCH))
    near_groups(nodef, nodei, ncoef, spos, smass, sh, sact, groups, float(theta),
                int(direct_leaf_max), loc, lrow, pend, pst, pen, cen, int(p), int(near_block), out_acc,
                out_pot, out_nint)
    LAST_TESTS[0] = ntest
    LAST_TESTS[1] = pend.shape[0]
    return nm2l
