"""Grouped tree walk with multipoles to hexadecapole order (p = 4), ``multipole_order=4``.

The walk of ``walk.walk_groups`` (groups, interaction lists, softening test, far-field local
expansion per group, pair sums with the softened kernel, thread-independent order), with accepted
nodes evaluated to fourth order in their size (moments4.py):

    Phi(x) = -(M/r + P_2/r^5 + P_3/r^7 + P_4/r^9),
    a(x)   = sum_n grad P_n / r^(2n+1) - x (M/r^3 + 5 P_2/r^7 + 7 P_3/r^9 + 9 P_4/r^11)

(x = target - centre of mass; P_n the harmonic polynomials of the traceless moments,
``P_2 = Q[x, x]/2`` of eq. 3.21). The first neglected term is of relative order ``(s/d)^5``
instead of the quadrupole's ``(s/d)^3`` (Salmon & Warren 1994, J. Comput. Phys. 111, 136), so the
same force error is reached at a larger opening angle: the bounds ``theta^5 = 0.45^3`` give
theta = 0.62; measured, theta = 0.9 already has a smaller 99th-percentile error than the
quadrupole walk at 0.45 (the bounds use the box diagonal, the error the mass distribution).
Opening criteria: ``"bh"`` (eq. 3.18, ``s/d < theta``), ``"relative"`` (as in walk.py) and
``"error"`` with the p = 4 bound ``G M s^5 / d^7 < alpha |a_old|`` under ``s/d < theta``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from cloudsph.gravity.moments4 import NGRAD
from cloudsph.gravity.walk import (
    CRIT_ERROR,
    CRIT_RELATIVE,
    F_COM,
    F_DIAG2,
    F_HMAX,
    F_LEAF,
    F_MASS,
    F_QUAD,
    I_COUNT,
    I_SKIP,
    I_START,
    PAIR_MEAN,
    _grow2,
    active_box,
    chunk_stride,
    count_active,
    local_add,
    local_eval,
    node_box_d2,
    point_box_d2,
    push_leaf,
    push_node,
    quadrupole_field,
    softened_leaf,
    target_buffers,
    write_targets,
)

NB = 4 + NGRAD  # interaction-list row: mass, centre of mass, gradient coefficients

#: a node enters a group's (quadrupole-order) local expansion only if ``s / d < FAR_QUAD_FRACTION
#: * theta`` (0.45 at theta 0.9, the quadrupole walk's angle), else it is opened: with the bound
#: ``theta^(5/3)`` (0.84) the local expansions' quadrupole truncation raised the 99th-percentile
#: error at N = 1e6 to 2.5e-4 (Plummer) / 7.4e-4 (uniform), 1.0e-4 without local expansions
FAR_QUAD_FRACTION = 0.5

#: accepted nodes with ``s / d < QUAD_FRACTION * theta`` are evaluated with quadrupoles only
#: (cheaper). Off: at N = 1e5 the fraction 0.55 with theta = 0.8 was ~10 % faster than theta =
#: 0.9 without it at a similar 99th-percentile error, but at N = 1e4 its error came within 10 %
#: of the theta = 0.45 quadrupole walk's (docs/performance.md)
QUAD_FRACTION = 0.0


@njit(cache=True, fastmath=False)
def _grow_cols(a, n):
    b = np.empty((a.shape[0], n), dtype=a.dtype)
    b[:, : a.shape[1]] = a
    return b


@njit(cache=True, fastmath=False)
def _grow1(a, n):
    b = np.empty(n, dtype=a.dtype)
    b[: a.shape[0]] = a
    return b


# The sums over a target's interaction lists are reductions over long, contiguous source lists.
# They vectorise only with reassociation: the grouping of the partial sums is fixed by the
# compiled code (vector width, unrolling), not by the thread count or the data, so the results
# are deterministic and thread-independent, but not bitwise those of a serial sum.
_FM = {"reassoc", "contract"}


@njit(cache=True, fastmath=_FM, error_model="numpy")
def sum_newton(pn, n, x, y, z):
    """Potential and acceleration at (x, y, z) (G = 1) of point masses ``pn[3, :n]`` at
    ``pn[0:3, :n]``: ``Phi = -sum m/r``, ``a = -sum m d / r^3``."""
    p = 0.0
    gx = 0.0
    gy = 0.0
    gz = 0.0
    for j in range(n):
        dx = x - pn[0, j]
        dy = y - pn[1, j]
        dz = z - pn[2, j]
        rinv2 = 1.0 / (dx * dx + dy * dy + dz * dz)
        rinv = np.sqrt(rinv2)
        mr = pn[3, j] * rinv
        mr3 = mr * rinv2
        p -= mr
        gx -= mr3 * dx
        gy -= mr3 * dy
        gz -= mr3 * dz
    return p, gx, gy, gz


@njit(cache=True, fastmath=_FM, error_model="numpy")
def sum_softened(ps, pslot, n, x, y, z, hu, slot):
    """The same for sources that may lie within the kernel (rows x, y, z, m, h), with the M4
    softening of eqs. 3.31-3.32 at ``h_ij = (h_u + h_j)/2`` (softening.py; every branch evaluated
    and one selected, so that the loop vectorises):

        q < 1:      phi'/r = (4/3 - 6/5 q^2 + 1/2 q^3) / h^3,
                    phi = (2/3 q^2 - 3/10 q^4 + 1/10 q^5 - 7/5) / h
        1 <= q < 2: phi'/r = (8/3 - 3 q + 6/5 q^2 - 1/6 q^3 - 1/(15 q^3)) / h^3,
                    phi = (4/3 q^2 - q^3 + 3/10 q^4 - 1/30 q^5 - 8/5 + 1/(15 q)) / h
        q >= 2:     phi'/r = 1/r^3,  phi = -1/r

    The self pair (``pslot == slot``) and coincident point masses contribute nothing."""
    p = 0.0
    gx = 0.0
    gy = 0.0
    gz = 0.0
    for j in range(n):
        dx = x - ps[0, j]
        dy = y - ps[1, j]
        dz = z - ps[2, j]
        r2 = dx * dx + dy * dy + dz * dz
        hij = 0.5 * (hu + ps[4, j])
        r = np.sqrt(r2)
        rinv = 1.0 / r
        hinv = 1.0 / hij
        q = r * hinv
        qi = rinv * hij
        q2 = q * q
        h3 = hinv * hinv * hinv
        if r2 >= 4.0 * hij * hij:
            f = rinv * rinv * rinv
            g = -rinv
        elif q < 1.0:
            f = (4.0 / 3.0 + q2 * (-1.2 + 0.5 * q)) * h3
            g = (q2 * (2.0 / 3.0 + q2 * (-0.3 + 0.1 * q)) - 1.4) * hinv
        else:
            f = (8.0 / 3.0 - 3.0 * q + 1.2 * q2 - q2 * q * (1.0 / 6.0)
                 - qi * qi * qi * (1.0 / 15.0)) * h3
            g = (q2 * (4.0 / 3.0 + q * (-1.0 + q * (0.3 - q * (1.0 / 30.0))))
                 - 1.6 + qi * (1.0 / 15.0)) * hinv
        ok = pslot[j] != slot and (r2 > 0.0 or hij > 0.0)
        mj = ps[3, j]
        mf = mj * f if ok else 0.0
        p += mj * g if ok else 0.0
        gx -= mf * dx
        gy -= mf * dy
        gz -= mf * dz
    return p, gx, gy, gz


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def sum_hexadecapoles(nbuf, nn, tx, ty, tz, nt, ax, ay, az, ph):
    """The p = 4 field (module docstring) of the nodes ``nbuf[:nn]`` (rows: mass, centre of
    mass, the 57 gradient coefficients of moments4) added at the targets ``(tx, ty, tz)[:nt]``:
    sources outer, targets inner (each node's numbers loaded once, the target loop vectorises)."""
    for t in range(nn):
        mj = nbuf[t, 0]
        cx = nbuf[t, 1]
        cy = nbuf[t, 2]
        cz = nbuf[t, 3]
        c0 = nbuf[t, 4]
        c1 = nbuf[t, 5]
        c2 = nbuf[t, 6]
        c3 = nbuf[t, 7]
        c4 = nbuf[t, 8]
        c5 = nbuf[t, 9]
        c6 = nbuf[t, 10]
        c7 = nbuf[t, 11]
        c8 = nbuf[t, 12]
        c9 = nbuf[t, 13]
        c10 = nbuf[t, 14]
        c11 = nbuf[t, 15]
        c12 = nbuf[t, 16]
        c13 = nbuf[t, 17]
        c14 = nbuf[t, 18]
        c15 = nbuf[t, 19]
        c16 = nbuf[t, 20]
        c17 = nbuf[t, 21]
        c18 = nbuf[t, 22]
        c19 = nbuf[t, 23]
        c20 = nbuf[t, 24]
        c21 = nbuf[t, 25]
        c22 = nbuf[t, 26]
        c23 = nbuf[t, 27]
        c24 = nbuf[t, 28]
        c25 = nbuf[t, 29]
        c26 = nbuf[t, 30]
        c27 = nbuf[t, 31]
        c28 = nbuf[t, 32]
        c29 = nbuf[t, 33]
        c30 = nbuf[t, 34]
        c31 = nbuf[t, 35]
        c32 = nbuf[t, 36]
        c33 = nbuf[t, 37]
        c34 = nbuf[t, 38]
        c35 = nbuf[t, 39]
        c36 = nbuf[t, 40]
        c37 = nbuf[t, 41]
        c38 = nbuf[t, 42]
        c39 = nbuf[t, 43]
        c40 = nbuf[t, 44]
        c41 = nbuf[t, 45]
        c42 = nbuf[t, 46]
        c43 = nbuf[t, 47]
        c44 = nbuf[t, 48]
        c45 = nbuf[t, 49]
        c46 = nbuf[t, 50]
        c47 = nbuf[t, 51]
        c48 = nbuf[t, 52]
        c49 = nbuf[t, 53]
        c50 = nbuf[t, 54]
        c51 = nbuf[t, 55]
        c52 = nbuf[t, 56]
        c53 = nbuf[t, 57]
        c54 = nbuf[t, 58]
        c55 = nbuf[t, 59]
        c56 = nbuf[t, 60]
        for u in range(nt):
            dx = tx[u] - cx
            dy = ty[u] - cy
            dz = tz[u] - cz
            m200 = dx * dx
            m110 = dy * dx
            m101 = dz * dx
            m020 = dy * dy
            m011 = dz * dy
            m002 = dz * dz
            m300 = m200 * dx
            m210 = m110 * dx
            m201 = m101 * dx
            m120 = m020 * dx
            m111 = m011 * dx
            m102 = m002 * dx
            m030 = m020 * dy
            m021 = m011 * dy
            m012 = m002 * dy
            m003 = m002 * dz
            g2x = (c0 * dx + c1 * dy + c2 * dz)
            g2y = (c3 * dx + c4 * dy + c5 * dz)
            g2z = (c6 * dx + c7 * dy + c8 * dz)
            g3x = (c9 * m200 + c10 * m110 + c11 * m101 + c12 * m020 + c13 * m011
                  + c14 * m002)
            g3y = (c15 * m200 + c16 * m110 + c17 * m101 + c18 * m020 + c19 * m011
                  + c20 * m002)
            g3z = (c21 * m200 + c22 * m110 + c23 * m101 + c24 * m020 + c25 * m011
                  + c26 * m002)
            g4x = (c27 * m300 + c28 * m210 + c29 * m201 + c30 * m120 + c31 * m111
                  + c32 * m102 + c33 * m030 + c34 * m021 + c35 * m012 + c36 * m003)
            g4y = (c37 * m300 + c38 * m210 + c39 * m201 + c40 * m120 + c41 * m111
                  + c42 * m102 + c43 * m030 + c44 * m021 + c45 * m012 + c46 * m003)
            g4z = (c47 * m300 + c48 * m210 + c49 * m201 + c50 * m120 + c51 * m111
                  + c52 * m102 + c53 * m030 + c54 * m021 + c55 * m012 + c56 * m003)
            rinv2 = 1.0 / (dx * dx + dy * dy + dz * dz)
            rinv = np.sqrt(rinv2)
            p2 = 0.5 * (dx * g2x + dy * g2y + dz * g2z)
            p3 = (dx * g3x + dy * g3y + dz * g3z) / 3.0
            p4 = 0.25 * (dx * g4x + dy * g4y + dz * g4z)
            rinv3 = rinv * rinv2
            rinv5 = rinv3 * rinv2
            # Phi = -(M/r + P2/r^5 + P3/r^7 + P4/r^9)
            ph[u] -= mj * rinv + rinv5 * (p2 + rinv2 * (p3 + rinv2 * p4))
            # a = sum_n grad P_n / r^(2n+1) - x (M/r^3 + sum_n (2n+1) P_n / r^(2n+3))
            cr = mj * rinv3 + rinv5 * rinv2 * (5.0 * p2 + rinv2 * (7.0 * p3 + rinv2 * 9.0 * p4))
            ax[u] += rinv5 * (g2x + rinv2 * (g3x + rinv2 * g4x)) - cr * dx
            ay[u] += rinv5 * (g2y + rinv2 * (g3y + rinv2 * g4y)) - cr * dy
            az[u] += rinv5 * (g2z + rinv2 * (g3z + rinv2 * g4z)) - cr * dz


@njit(cache=True, fastmath=False, inline="always")
def gather_pairs(lbuf, nl, fast_soft, spos, smass, sh, lo0, lo1, lo2, hi0, hi1, hi2, ghmax, pn, ps,
                 pslot):
    """The particles of the opened leaves ``lbuf[:nl]`` (rows start, end, softened flag) copied
    into contiguous source lists: Newtonian ``pn`` (rows x, y, z, m; a leaf beyond every kernel
    support, or a particle of a softened leaf whose distance to the targets' box
    ``[lo, hi]`` exceeds ``h_max,g + h_j``) and softened ``ps`` (x, y, z, m, h; slots in
    ``pslot``); softened leaves are skipped unless ``fast_soft``. Returns the (possibly grown)
    arrays and the two counts."""
    scap = pn.shape[1]
    nnw = 0
    nsf = 0
    for t in range(nl):
        newton = lbuf[t, 2] == 0
        if not (newton or fast_soft):
            continue
        cnt = lbuf[t, 1] - lbuf[t, 0]
        if max(nnw, nsf) + cnt > scap:
            while max(nnw, nsf) + cnt > scap:
                scap *= 2
            pn = _grow_cols(pn, scap)
            ps = _grow_cols(ps, scap)
            pslot = _grow1(pslot, scap)
        for j in range(lbuf[t, 0], lbuf[t, 1]):
            if not newton:
                bb2 = point_box_d2(spos[j, 0], spos[j, 1], spos[j, 2], lo0, lo1, lo2, hi0, hi1, hi2)
                rs = ghmax + sh[j]
                newton_j = bb2 > rs * rs
            else:
                newton_j = True
            if newton_j:
                pn[0, nnw] = spos[j, 0]
                pn[1, nnw] = spos[j, 1]
                pn[2, nnw] = spos[j, 2]
                pn[3, nnw] = smass[j]
                nnw += 1
            else:
                ps[0, nsf] = spos[j, 0]
                ps[1, nsf] = spos[j, 1]
                ps[2, nsf] = spos[j, 2]
                ps[3, nsf] = smass[j]
                ps[4, nsf] = sh[j]
                pslot[nsf] = j
                nsf += 1
    return pn, ps, pslot, nnw, nsf


@njit(cache=True, fastmath=False, parallel=True, error_model="numpy")
def walk_groups4(nodef, nodei, ncoef, spos, smass, sh, szo, use_zeta, sact,
                 samin, groups, crit, theta, alpha, mode, direct_leaf_max, theta_local,
                 theta_quad, out_acc, out_pot, out_nint):
    """``walk.walk_groups`` with multipoles to hexadecapole order (module docstring).

    ``ncoef[i]`` holds node i's 57 gradient coefficients (``moments4.gradient_coefficients4``).
    Accepted nodes are evaluated with the p = 4 field; nodes that go into a group's local
    expansion (quadrupole order, ``walk.local_add``) must in addition pass
    ``s < FAR_QUAD_FRACTION * theta * d`` (the quadrupole walk's angle at theta 0.9),
    else they are opened (leaves: evaluated per target). Accepted nodes with
    ``s < theta_quad d`` are evaluated with the quadrupole field of eqs. 3.21-3.22 alone (their
    error that of a ``theta_quad`` quadrupole walk; 0 = never). ``out_nint`` as in
    ``walk_groups``.
    """
    ngroups = groups.shape[0]
    m = nodei.shape[0]
    # Fixed blocks of consecutive groups. The prange splits its iterations into one contiguous
    # range per thread; iteration ch handles block (ch * stride) mod nchunk, stride coprime to
    # nchunk, so that every thread gets blocks from all over the tree (load balance). Which thread
    # computes a block does not change its result. The caller hands the iterations out dynamically
    # in small chunks (``numba.parallel_chunksize``, see ``gravity.accelerations``), so that a
    # thread slowed down by other processes on a shared machine does not hold up the others.
    nchunk, stride = chunk_stride(ngroups)
    theta2 = theta * theta
    thq2 = (FAR_QUAD_FRACTION * theta) ** 2
    thqn2 = theta_quad * theta_quad
    thl2 = theta_local * theta_local
    use_local = theta_local > 0.0
    for ch in prange(nchunk):
        blk = (ch * stride) % nchunk
        g0 = (blk * ngroups) // nchunk
        g1 = ((blk + 1) * ngroups) // nchunk
        ncap = 256
        lcap = 256
        nbuf = np.empty((ncap, NB))
        qcap = 256
        qbuf = np.empty((qcap, 10))
        scap = 1024
        pn = np.empty((4, scap))
        ps = np.empty((5, scap))
        pslot = np.empty(scap, dtype=np.int64)
        lbuf = np.empty((lcap, 3), dtype=np.int64)
        glo = np.empty(3)
        tcap = 64
        tx, ty, tz, th, tzo, tslot, ax, ay, az, ph = target_buffers(tcap)
        ghi = np.empty(3)
        gloc = np.empty(20)
        cg = np.empty(3)
        for gi in range(g0, g1):
            g = groups[gi]
            b = nodei[g, I_START]
            e = b + nodei[g, I_COUNT]
            _, ghmax, amin = active_box(b, e, sact, spos, sh, samin, glo, ghi)
            use_rel = crit == CRIT_RELATIVE and amin > 0.0 and amin < np.inf
            # taken literally: a group with a zero old acceleration accepts no massive node
            # (exact sum), not the loose geometric ceiling alone
            use_err = crit == CRIT_ERROR
            aerr2 = (alpha * amin) ** 2
            rg2 = 0.0
            for d in range(3):
                cg[d] = 0.5 * (glo[d] + ghi[d])
                rg2 += 0.25 * (ghi[d] - glo[d]) ** 2
            for q in range(20):
                gloc[q] = 0.0
            nfar = 0
            # ---- walk: build the interaction lists
            nn = 0
            nq = 0
            nl = 0
            i = 0
            lo0 = glo[0]
            lo1 = glo[1]
            lo2 = glo[2]
            hi0 = ghi[0]
            hi1 = ghi[1]
            hi2 = ghi[2]
            while i < m:
                # opening test first (most visits end there): d = distance from the group's box
                # to the node's centre of mass, s^2 = squared diagonal of the node's box
                cx = nodef[i, F_COM]
                cy = nodef[i, F_COM + 1]
                cz = nodef[i, F_COM + 2]
                d2 = point_box_d2(cx, cy, cz, lo0, lo1, lo2, hi0, hi1, hi2)
                s2 = nodef[i, F_DIAG2]
                if use_err:
                    # hexadecapole truncation bound M s^5 / d^7 < alpha |a_old|, squared (no
                    # roots), under the geometric ceiling s / d < theta
                    mn = nodef[i, F_MASS]
                    d4 = d2 * d2
                    s4 = s2 * s2
                    accept = (s2 < theta2 * d2
                              and mn * mn * s4 * s4 * s2 < aerr2 * d4 * d4 * d4 * d2)
                elif use_rel:
                    accept = s2 < d2 and nodef[i, F_MASS] * s2 < alpha * amin * d2 * d2
                else:
                    accept = s2 < theta2 * d2
                leaf = nodef[i, F_LEAF] != 0.0
                if not (accept or leaf):
                    i += 1
                    continue
                # softening test: minimum box-box distance against the largest pair support
                bb2 = node_box_d2(nodef, i, lo0, lo1, lo2, hi0, hi1, hi2)
                if mode == PAIR_MEAN:
                    rs = ghmax + nodef[i, F_HMAX]
                else:
                    rs = 2.0 * max(ghmax, nodef[i, F_HMAX])
                soft = bb2 <= rs * rs
                accept = accept and not soft
                j0 = nodei[i, I_START]
                j1 = j0 + nodei[i, I_COUNT]
                tiny = leaf and j1 - j0 <= direct_leaf_max
                if accept and use_local:
                    # far from the whole group: into the local expansion about c_g
                    far = True
                    if tiny:
                        for j in range(j0, j1):
                            r2c = 0.0
                            for d in range(3):
                                r2c += (cg[d] - spos[j, d]) ** 2
                            far = far and rg2 < thl2 * r2c
                    else:
                        r2c = 0.0
                        for d in range(3):
                            r2c += (cg[d] - nodef[i, F_COM + d]) ** 2
                        far = rg2 < thl2 * r2c
                        if far and not s2 < thq2 * d2:
                            # too close for the quadrupole-order expansion: open it
                            if not leaf:
                                i += 1
                                continue
                            far = False
                    if far:
                        if tiny:
                            for j in range(j0, j1):
                                local_add(gloc, smass[j], cg[0] - spos[j, 0], cg[1] - spos[j, 1],
                                          cg[2] - spos[j, 2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                                nfar += 1
                        else:
                            local_add(gloc, nodef[i, F_MASS], cg[0] - nodef[i, F_COM],
                                      cg[1] - nodef[i, F_COM + 1], cg[2] - nodef[i, F_COM + 2],
                                      nodef[i, F_QUAD], nodef[i, F_QUAD + 1],
                                      nodef[i, F_QUAD + 2], nodef[i, F_QUAD + 3],
                                      nodef[i, F_QUAD + 4], nodef[i, F_QUAD + 5])
                            nfar += 1
                        i = nodei[i, I_SKIP]
                        continue
                if accept and not tiny and s2 < thqn2 * d2:
                    # small enough for the quadrupole field alone (its truncation error
                    # (s/d)^3 below the theta_quad walk's): the cheaper evaluation
                    if nq >= qcap:
                        qcap *= 2
                        qbuf = _grow2(qbuf, qcap)
                    qbuf[nq, 0] = nodef[i, F_MASS]
                    for d in range(3):
                        qbuf[nq, 1 + d] = nodef[i, F_COM + d]
                    for q in range(6):
                        qbuf[nq, 4 + q] = nodef[i, F_QUAD + q]
                    nq += 1
                    i = nodei[i, I_SKIP]
                elif accept and not tiny:
                    nbuf, nn = push_node(nbuf, nn, nodef, i, ncoef, 0, NGRAD)
                    i = nodei[i, I_SKIP]
                elif accept or leaf:
                    lbuf, nl = push_leaf(lbuf, nl, j0, j1, soft)
                    i = nodei[i, I_SKIP]
                else:
                    i += 1  # an internal node inside a kernel: open it
            npairs = 0
            for t in range(nl):
                npairs += lbuf[t, 1] - lbuf[t, 0]
            # ---- gather the opened leaves' particles into contiguous source lists: Newtonian
            # (leaf beyond every kernel support) and softened (mean pair softening, no zeta;
            # other pair softenings keep the walk's per-leaf loops below)
            fast_soft = mode == PAIR_MEAN and not use_zeta
            pn, ps, pslot, nnw, nsf = gather_pairs(lbuf, nl, fast_soft, spos, smass, sh, lo0, lo1, lo2,
                                                   hi0, hi1, hi2, ghmax, pn, ps, pslot)
            # ---- evaluate: targets outer, each summing its lists in long loops
            # (sum_newton, sum_softened)
            nt = count_active(b, e, sact)
            if nt > tcap:
                tcap = nt
                tx, ty, tz, th, tzo, tslot, ax, ay, az, ph = target_buffers(tcap)
            nt = 0
            for k in range(b, e):
                if sact[k]:
                    x = spos[k, 0]
                    y = spos[k, 1]
                    z = spos[k, 2]
                    tx[nt] = x
                    ty[nt] = y
                    tz[nt] = z
                    th[nt] = sh[k]
                    tzo[nt] = szo[k] if use_zeta else 0.0
                    tslot[nt] = k
                    p2, gx2, gy2, gz2 = sum_newton(pn, nnw, x, y, z)
                    p3, gx3, gy3, gz3 = sum_softened(ps, pslot, nsf, x, y, z, sh[k], k)
                    ax[nt] = gx2 + gx3
                    ay[nt] = gy2 + gy3
                    az[nt] = gz2 + gz3
                    ph[nt] = p2 + p3
                    nt += 1
            # multipoles: sources outer, targets inner (each node's numbers are loaded once
            # and broadcast over the group's targets; the target loop vectorises)
            for t in range(nq):
                mj = qbuf[t, 0]
                cx = qbuf[t, 1]
                cy = qbuf[t, 2]
                cz = qbuf[t, 3]
                qxx = qbuf[t, 4]
                qyy = qbuf[t, 5]
                qzz = qbuf[t, 6]
                qxy = qbuf[t, 7]
                qxz = qbuf[t, 8]
                qyz = qbuf[t, 9]
                for u in range(nt):
                    p, gx, gy, gz = quadrupole_field(mj, tx[u] - cx, ty[u] - cy, tz[u] - cz,
                                                     qxx, qyy, qzz, qxy, qxz, qyz)
                    ph[u] += p
                    ax[u] += gx
                    ay[u] += gy
                    az[u] += gz
            sum_hexadecapoles(nbuf, nn, tx, ty, tz, nt, ax, ay, az, ph)
            for t in range(nl):
                if lbuf[t, 2] == 0 or fast_soft:
                    continue
                softened_leaf(lbuf[t, 0], lbuf[t, 1], spos, sh, smass, szo, use_zeta, mode, tx, ty,
                              tz, th, tzo, tslot, nt, ax, ay, az, ph)
            if nfar > 0:
                for u in range(nt):
                    p, gx, gy, gz = local_eval(gloc, tx[u] - cg[0], ty[u] - cg[1], tz[u] - cg[2])
                    ph[u] += p
                    ax[u] += gx
                    ay[u] += gy
                    az[u] += gz
            write_targets(tslot, nt, ax, ay, az, ph, nn + nq, npairs, nfar, out_acc, out_pot, out_nint)
