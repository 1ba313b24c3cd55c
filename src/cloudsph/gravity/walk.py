"""Tree walk for kernel-softened self-gravity (thesis §3.2.1-3.2.3), grouped Barnes-Hut.

Targets are grouped: a group is a maximal tree node holding at most ``group_size`` particles (at
least one of them active). The tree is walked once per group and the resulting interaction list
(accepted nodes + opened leaves) is shared by all the group's active targets (Barnes 1990). All
tests of the walk use the tight bounding box of the group's active targets, so every decision is
conservative for each of them.

Node j is accepted as a multipole ("pseudo particle") only if

1. no target-source pair can be within the softening kernel: the minimum distance between the
   group's box and node j's tight box exceeds the largest possible pair support radius
   (``h_max,group + h_max,j`` for ``h_ij = (h_i + h_j)/2``; ``2 max(h_max,group, h_max,j)`` for
   the "max" and "gradh" pair softenings). The multipole field is Newtonian, so this makes the
   tree force converge to the softened direct sum as theta -> 0. It also forces the opening of a
   node whose box touches the group's box.
2. the opening criterion passes, with ``d`` the minimum distance from the group's box to the node's
   centre of mass and ``s`` the diagonal of the node's tight bounding box:

   * ``criterion="bh"`` (thesis eq. 3.18): ``s / d < theta_crit``;
   * ``criterion="relative"`` (GADGET-2, Springel 2005 eq. 18): ``G M s^2 / d^4 < alpha |a_old|``
     with ``|a_old|`` the smallest old acceleration modulus in the group, plus ``s < d`` as a
     geometric safety net.
   * ``criterion="error"``: the same idea with the truncation error of the quadrupole-order
     expansion, whose first neglected term (the octupole) scales as ``G M s^3 / d^5`` (the
     ``M/d^2 (b/d)^(p+1)`` error bound of order p, Salmon & Warren 1994, J. Comput. Phys. 111,
     136, with p = 2): accept if
     ``G M s^3 / d^5 < alpha |a_old|`` and ``s / d < theta`` (theta a geometric ceiling, e.g. 1).
     GADGET-2's ``s^2 / d^4`` is the monopole's bound; with quadrupoles it opens too many far,
     massive nodes and too few near, light ones. A group whose smallest ``|a_old|`` is 0 accepts
     no massive node (its sums are exact), unlike "relative", which falls back to "bh".

An accepted node contributes, with ``x = r_target - x_cm`` (its quadrupole ``Q`` from eq. 3.20)

    Phi = - G M / r - G (x.Q.x) / (2 r^5)                                   (eq. 3.21)
    a   = - G M x / r^3 + G Q.x / r^5 - (5/2) G (x.Q.x) x / r^7              (eq. 3.22, corrected)

(eq. 3.22 follows from ONE differentiation, a = -grad Phi; with unit vectors r_hat = x/r it reads
``-GM r_hat/r^2 + G (Q.r_hat)/r^4 - (5/2) G (r_hat.Q.r_hat) r_hat / r^4``; the thesis mixes the
local-region radius ``r_0`` with ``r``; see docs/numerics/gravity.md). Accepted leaves with at
most ``direct_leaf_max`` particles are summed particle by particle instead (exact and cheaper).

Far field (``theta_local > 0``): an accepted node whose centre of mass is farther than
``r_g / theta_local`` from the centre ``c_g`` of the group's box (``r_g`` = half its diagonal) is
not evaluated per target; its field is added once to a third-order Taylor expansion about
``c_g`` (``local_add``), which each target evaluates at its offset (``local_eval``). The
truncation error is of relative order ``theta_local^3`` (docs/numerics/gravity.md, §5).

Opened leaves are summed directly with kernel softening (softening.py), pair softening

* ``"mean"`` (thesis): ``phi(r, h_ij)`` with ``h_ij = (h_i + h_j) / 2``;
* ``"max"``: ``phi(r, max(h_i, h_j))`` (what pytreegrav does, for comparisons);
* ``"gradh"`` (Price & Monaghan 2007, eqs. 27/29): the mean of ``phi'(r, h_i)`` and
  ``phi'(r, h_j)``, plus, when ``zeta/Omega`` is given, the correction
  ``a_i -= (G/2) sum_j m_j [zeta_i/Omega_i grad_i W_ij(h_i) + zeta_j/Omega_j grad_i W_ij(h_j)]``
  with ``zeta_i = (dh_i/drho_i) sum_j m_j d phi(r_ij, h_i)/d h_i`` (computed by the hydro engine).

The self-interaction (j = i) is left out of the potential. The loop over groups is a ``prange``
over fixed chunks of groups; each target sums its own terms, so the result is bitwise independent
of the thread count.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from cloudsph.gravity.softening import force_over_r, potential_kernel
from cloudsph.sph.kernel import kernel_f

PAIR_MEAN = 0
PAIR_MAX = 1
PAIR_GRADH = 2
CRIT_BH = 0
CRIT_RELATIVE = 1
CRIT_ERROR = 2


@njit(cache=True, fastmath=False)
def make_groups(tree, sact, group_size):
    """Maximal nodes with ``node_count <= group_size`` that hold at least one active slot."""
    m = tree.node_start.shape[0]
    n = sact.shape[0]
    # prefix count of active slots to test "has an active target" in O(1)
    csum = np.zeros(n + 1, dtype=np.int64)
    for k in range(n):
        csum[k + 1] = csum[k] + (1 if sact[k] else 0)
    out = np.empty(m, dtype=np.int64)
    ng = 0
    i = 0
    while i < m:
        b = tree.node_start[i]
        c = tree.node_count[i]
        if csum[b + c] - csum[b] == 0:
            i = tree.node_skip[i]
        elif c <= group_size or tree.node_is_leaf[i]:
            out[ng] = i
            ng += 1
            i = tree.node_skip[i]
        else:
            i += 1
    return out[:ng].copy()


@njit(cache=True, fastmath=False)
def _grow2(a, n):
    b = np.empty((n, a.shape[1]), dtype=a.dtype)
    b[: a.shape[0]] = a
    return b


@njit(cache=True, fastmath=False)
def _grow1(a, n):
    b = np.empty(n, dtype=a.dtype)
    b[: a.shape[0]] = a
    return b


@njit(cache=True, fastmath=False)
def _pair(dx, dy, dz, r2, hi, hj, mj, zoi, zoj, mode, use_zeta):
    """Softened pair term: returns (factor f, potential p) with a -= f * dx, phi += p."""
    if mode == PAIR_MEAN:
        hij = 0.5 * (hi + hj)
        if r2 >= 4.0 * hij * hij:
            rinv = 1.0 / np.sqrt(r2)
            return mj * rinv * rinv * rinv, -mj * rinv
        r = np.sqrt(r2)
        return mj * force_over_r(r, hij), mj * potential_kernel(r, hij)
    if mode == PAIR_MAX:
        hij = max(hi, hj)
        if r2 >= 4.0 * hij * hij:
            rinv = 1.0 / np.sqrt(r2)
            return mj * rinv * rinv * rinv, -mj * rinv
        r = np.sqrt(r2)
        return mj * force_over_r(r, hij), mj * potential_kernel(r, hij)
    hm = max(hi, hj)
    if r2 >= 4.0 * hm * hm:
        rinv = 1.0 / np.sqrt(r2)
        return mj * rinv * rinv * rinv, -mj * rinv
    r = np.sqrt(r2)
    f = 0.5 * (force_over_r(r, hi) + force_over_r(r, hj))
    p = 0.5 * (potential_kernel(r, hi) + potential_kernel(r, hj))
    if use_zeta:
        f += 0.5 * (zoi * kernel_f(r, hi, False) + zoj * kernel_f(r, hj, False))
    return mj * f, mj * p


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def quadrupole_field(mj, dx, dy, dz, qxx, qyy, qzz, qxy, qxz, qyz):
    """Potential and acceleration (G = 1) of a node of mass mj and traceless quadrupole Q at
    offset d = target - centre of mass, eqs. 3.21-3.22:
    ``Phi = -M/r - (d.Q.d)/(2 r^5)``, ``a = -M d/r^3 + Q.d/r^5 - (5/2)(d.Q.d) d/r^7``."""
    rinv2 = 1.0 / (dx * dx + dy * dy + dz * dz)
    rinv = np.sqrt(rinv2)
    mr3 = mj * rinv * rinv2
    qx = qxx * dx + qxy * dy + qxz * dz
    qy = qxy * dx + qyy * dy + qyz * dz
    qz = qxz * dx + qyz * dy + qzz * dz
    xqx = dx * qx + dy * qy + dz * qz
    rinv5 = rinv2 * rinv2 * rinv
    c7 = 2.5 * xqx * rinv5 * rinv2 + mr3
    return (-(mj * rinv + 0.5 * xqx * rinv5), qx * rinv5 - c7 * dx, qy * rinv5 - c7 * dy,
            qz * rinv5 - c7 * dz)


@njit(cache=True, fastmath=False)
def _gcd(a, b):
    while b:
        a, b = b, a % b
    return a


@njit(cache=True, fastmath=False, inline="always")
def chunk_stride(ngroups):
    """(number of fixed blocks of consecutive groups, stride coprime to it) of the walks'
    prange: iteration ch handles block ``(ch * stride) mod nchunk`` (see :func:`walk_groups`)."""
    nchunk = min(ngroups, 2048)
    stride = 1
    if nchunk > 8:
        stride = nchunk // 2 + 1
        while _gcd(stride, nchunk) != 1:
            stride += 1
    return nchunk, stride


@njit(cache=True, fastmath=False, inline="always")
def active_box(b, e, sact, spos, sh, samin, glo, ghi):
    """Bounding box ``glo``, ``ghi`` of the active slots ``b:e`` (written in place); returns
    (any active, their largest h, their smallest ``samin``)."""
    first = True
    ghmax = 0.0
    amin = np.inf
    for k in range(b, e):
        if not sact[k]:
            continue
        for d in range(3):
            x = spos[k, d]
            if first or x < glo[d]:
                glo[d] = x
            if first or x > ghi[d]:
                ghi[d] = x
        first = False
        if sh[k] > ghmax:
            ghmax = sh[k]
        if samin[k] < amin:
            amin = samin[k]
    return not first, ghmax, amin


@njit(cache=True, fastmath=False, inline="always")
def target_buffers(n):
    """Per-target work arrays of a group (x, y, z, h, zeta/omega, slot, a_x, a_y, a_z, Phi)."""
    return (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
            np.empty(n, dtype=np.int64), np.empty(n), np.empty(n), np.empty(n), np.empty(n))


@njit(cache=True, fastmath=False, inline="always")
def count_active(b, e, sact):
    """Number of active slots in ``b:e``."""
    nt = 0
    for k in range(b, e):
        if sact[k]:
            nt += 1
    return nt


# ---- far field: local Taylor expansion about the group centre ------------------------------
# G[0] = Phi, G[1:4] = dPhi/dx_i, G[4:10] = d2Phi/dx_i dx_j (xx, yy, zz, xy, xz, yz),
# G[10:20] = d3Phi/dx_i dx_j dx_k (xxx, xxy, xxz, xyy, xyz, xzz, yyy, yyz, yzz, zzz).


@njit(cache=True, fastmath=False, inline="always")
def _g3(p, c, a5, b35, xi, xj, xk, qij, qik, qjk, qi, qj, qk, dij, dik, djk):
    """One component of d3Phi/dx_i dx_j dx_k (see ``local_add``); d.. are Kronecker deltas."""
    return (p * xi * xj * xk - c * (dij * xk + dik * xj + djk * xi)
            + a5 * (qij * xk + qik * xj + qjk * xi + qi * djk + qj * dik + qk * dij)
            - b35 * (qi * xj * xk + qj * xi * xk + qk * xi * xj))


@njit(cache=True, fastmath=False)
def local_add(G, mass, x, y, z, qxx, qyy, qzz, qxy, qxz, qyz):
    """Add one source's field to the local expansion ``G`` (layout above), G = 1.

    (x, y, z) = expansion centre - source centre of mass, Q the traceless quadrupole of eq. 3.20
    (zeros for a monopole). The source potential is the quadrupole-order field of eq. 3.21,
    ``Phi(X) = -M/r - (X.Q.X)/(2 r^5)``; G receives Phi and its first three Cartesian derivatives
    at X (the derivative tensors of 1/r, Dehnen 2002 §2), with ``q = Q.X``, ``s = X.Q.X``:

        dPhi/dX_i      = (M/r^3 + 5 s/(2 r^7)) X_i - q_i/r^5
        d2Phi/dX_i X_j = (M/r^3 + 5 s/(2 r^7)) d_ij - (3M/r^5 + 35 s/(2 r^9)) X_i X_j
                         - Q_ij/r^5 + 5 (q_i X_j + q_j X_i)/r^7
        d3Phi/dX_i X_j X_k = (15 M/r^7 + 315 s/(2 r^11)) X_i X_j X_k
                         - (3M/r^5 + 35 s/(2 r^9)) (d_ij X_k + d_ik X_j + d_jk X_i)
                         + 5/r^7 (Q_ij X_k + Q_ik X_j + Q_jk X_i + q_i d_jk + q_j d_ik + q_k d_ij)
                         - 35/r^9 (q_i X_j X_k + q_j X_i X_k + q_k X_i X_j)

    so that a target at offset delta from the centre gets the field to third order in delta
    (``local_eval``).
    """
    ri2 = 1.0 / (x * x + y * y + z * z)
    ri = np.sqrt(ri2)
    ri3 = ri * ri2
    ri5 = ri3 * ri2
    ri7 = ri5 * ri2
    ri9 = ri7 * ri2
    qx = qxx * x + qxy * y + qxz * z
    qy = qxy * x + qyy * y + qyz * z
    qz = qxz * x + qyz * y + qzz * z
    s = qx * x + qy * y + qz * z
    c1 = mass * ri3 + 2.5 * s * ri7
    c2 = 3.0 * mass * ri5 + 17.5 * s * ri9
    p = 15.0 * mass * ri7 + 157.5 * s * ri9 * ri2
    a5 = 5.0 * ri7
    b35 = 35.0 * ri9
    G[0] -= mass * ri + 0.5 * s * ri5
    G[1] += c1 * x - qx * ri5
    G[2] += c1 * y - qy * ri5
    G[3] += c1 * z - qz * ri5
    G[4] += c1 - c2 * x * x - qxx * ri5 + 10.0 * qx * x * ri7
    G[5] += c1 - c2 * y * y - qyy * ri5 + 10.0 * qy * y * ri7
    G[6] += c1 - c2 * z * z - qzz * ri5 + 10.0 * qz * z * ri7
    G[7] += -c2 * x * y - qxy * ri5 + a5 * (qx * y + qy * x)
    G[8] += -c2 * x * z - qxz * ri5 + a5 * (qx * z + qz * x)
    G[9] += -c2 * y * z - qyz * ri5 + a5 * (qy * z + qz * y)
    G[10] += _g3(p, c2, a5, b35, x, x, x, qxx, qxx, qxx, qx, qx, qx, 1.0, 1.0, 1.0)
    G[11] += _g3(p, c2, a5, b35, x, x, y, qxx, qxy, qxy, qx, qx, qy, 1.0, 0.0, 0.0)
    G[12] += _g3(p, c2, a5, b35, x, x, z, qxx, qxz, qxz, qx, qx, qz, 1.0, 0.0, 0.0)
    G[13] += _g3(p, c2, a5, b35, x, y, y, qxy, qxy, qyy, qx, qy, qy, 0.0, 0.0, 1.0)
    G[14] += _g3(p, c2, a5, b35, x, y, z, qxy, qxz, qyz, qx, qy, qz, 0.0, 0.0, 0.0)
    G[15] += _g3(p, c2, a5, b35, x, z, z, qxz, qxz, qzz, qx, qz, qz, 0.0, 0.0, 1.0)
    G[16] += _g3(p, c2, a5, b35, y, y, y, qyy, qyy, qyy, qy, qy, qy, 1.0, 1.0, 1.0)
    G[17] += _g3(p, c2, a5, b35, y, y, z, qyy, qyz, qyz, qy, qy, qz, 1.0, 0.0, 0.0)
    G[18] += _g3(p, c2, a5, b35, y, z, z, qyz, qyz, qzz, qy, qz, qz, 0.0, 0.0, 1.0)
    G[19] += _g3(p, c2, a5, b35, z, z, z, qzz, qzz, qzz, qz, qz, qz, 1.0, 1.0, 1.0)


@njit(cache=True, fastmath=False)
def local_eval(G, dx, dy, dz):
    """Potential and acceleration at offset (dx, dy, dz) from the expansion centre:
    ``Phi = G0 + G1.d + d.G2.d / 2 + G3[d,d,d] / 6``, ``a = -(G1 + G2.d + G3[.,d,d] / 2)``."""
    # G3 contracted twice with d, component by component
    h0 = (G[10] * dx * dx + G[13] * dy * dy + G[15] * dz * dz
          + 2.0 * (G[11] * dx * dy + G[12] * dx * dz + G[14] * dy * dz))
    h1 = (G[11] * dx * dx + G[16] * dy * dy + G[18] * dz * dz
          + 2.0 * (G[13] * dx * dy + G[14] * dx * dz + G[17] * dy * dz))
    h2 = (G[12] * dx * dx + G[17] * dy * dy + G[19] * dz * dz
          + 2.0 * (G[14] * dx * dy + G[15] * dx * dz + G[18] * dy * dz))
    s0 = G[4] * dx + G[7] * dy + G[8] * dz
    s1 = G[7] * dx + G[5] * dy + G[9] * dz
    s2 = G[8] * dx + G[9] * dy + G[6] * dz
    g0 = G[1] + s0 + 0.5 * h0
    g1 = G[2] + s1 + 0.5 * h1
    g2 = G[3] + s2 + 0.5 * h2
    phi = (G[0] + G[1] * dx + G[2] * dy + G[3] * dz + 0.5 * (s0 * dx + s1 * dy + s2 * dz)
           + (h0 * dx + h1 * dy + h2 * dz) / 6.0)
    return phi, -g0, -g1, -g2


@njit(cache=True, fastmath=False, inline="always")
def softened_leaf(j0, j1, spos, sh, smass, szo, use_zeta, mode, tx, ty, tz, th, tzo, tslot, nt, ax,
                  ay, az, ph):
    """The pairs of the sources ``j0:j1`` (a leaf that may lie within some kernels) with the
    targets ``[:nt]``, added to ``ax, ay, az, ph``: sources outer, targets inner; Newtonian
    where the pair is beyond its support, else the softened pair of eqs. 3.31-3.32 (``_pair``);
    no self pair."""
    for j in range(j0, j1):
        xj = spos[j, 0]
        yj = spos[j, 1]
        zj = spos[j, 2]
        hj = sh[j]
        mj = smass[j]
        # Newtonian part, vectorised; pairs inside a kernel (or the self pair) are
        # flagged and done below by the softened pair function.
        nnear = 0
        for u in range(nt):
            dx = tx[u] - xj
            dy = ty[u] - yj
            dz = tz[u] - zj
            r2 = dx * dx + dy * dy + dz * dz
            if mode == PAIR_MEAN:
                sup = th[u] + hj
            else:
                sup = 2.0 * max(th[u], hj)
            far = r2 >= sup * sup and r2 > 0.0
            rinv = 1.0 / np.sqrt(r2) if far else 0.0
            mr = mj * rinv
            mr3 = mr * rinv * rinv
            ph[u] -= mr
            ax[u] -= mr3 * dx
            ay[u] -= mr3 * dy
            az[u] -= mr3 * dz
            nnear += 0 if far else 1
        if nnear == 0:
            continue
        zoj = szo[j] if use_zeta else 0.0
        for u in range(nt):
            if tslot[u] == j:
                continue
            dx = tx[u] - xj
            dy = ty[u] - yj
            dz = tz[u] - zj
            r2 = dx * dx + dy * dy + dz * dz
            if mode == PAIR_MEAN:
                sup = th[u] + hj
            else:
                sup = 2.0 * max(th[u], hj)
            if r2 >= sup * sup and r2 > 0.0:
                continue
            if r2 == 0.0 and th[u] == 0.0 and hj == 0.0:
                continue
            f, p = _pair(dx, dy, dz, r2, th[u], hj, mj, tzo[u], zoj, mode, use_zeta)
            ax[u] -= f * dx
            ay[u] -= f * dy
            az[u] -= f * dz
            ph[u] += p


# Packed node records for the walk, one row per node. The opening test of a visit reads only the
# first five fields (40 bytes), instead of one cache line per array.
F_COM, F_DIAG2, F_LEAF, F_HMAX, F_LO, F_HI, F_MASS, F_QUAD = 0, 3, 4, 5, 6, 9, 12, 13
NODE_FIELDS = 20  # 19 used, one of padding (160-byte rows)
I_START, I_COUNT, I_SKIP = 0, 1, 2


@njit(cache=True, fastmath=False, inline="always")
def point_box_d2(x, y, z, lo0, lo1, lo2, hi0, hi1, hi2):
    """Squared distance of the point (x, y, z) from the box ``[lo, hi]`` (0 inside)."""
    u = max(lo0 - x, x - hi0, 0.0)
    d2 = u * u
    u = max(lo1 - y, y - hi1, 0.0)
    d2 += u * u
    u = max(lo2 - z, z - hi2, 0.0)
    d2 += u * u
    return d2


@njit(cache=True, fastmath=False, inline="always")
def node_box_d2(nodef, i, lo0, lo1, lo2, hi0, hi1, hi2):
    """Squared smallest distance between node i's box and the box ``[lo, hi]`` (0 if they
    overlap)."""
    u = max(nodef[i, F_LO] - hi0, lo0 - nodef[i, F_HI], 0.0)
    d2 = u * u
    u = max(nodef[i, F_LO + 1] - hi1, lo1 - nodef[i, F_HI + 1], 0.0)
    d2 += u * u
    u = max(nodef[i, F_LO + 2] - hi2, lo2 - nodef[i, F_HI + 2], 0.0)
    d2 += u * u
    return d2


@njit(cache=True, fastmath=False, inline="always")
def push_node(nbuf, nn, nodef, i, src, c0, nc):
    """Append node i to the multipole list ``nbuf[:nn]`` (mass, centre of mass, then ``nc``
    coefficients ``src[i, c0:c0 + nc]``), growing it if full; returns (nbuf, nn + 1)."""
    if nn >= nbuf.shape[0]:
        nbuf = _grow2(nbuf, 2 * nbuf.shape[0])
    nbuf[nn, 0] = nodef[i, F_MASS]
    for d in range(3):
        nbuf[nn, 1 + d] = nodef[i, F_COM + d]
    for q in range(nc):
        nbuf[nn, 4 + q] = src[i, c0 + q]
    return nbuf, nn + 1


@njit(cache=True, fastmath=False, inline="always")
def push_leaf(lbuf, nl, j0, j1, soft):
    """Append the opened leaf (slots ``j0:j1``, softened flag) to ``lbuf[:nl]``, growing it if
    full; returns (lbuf, nl + 1)."""
    if nl >= lbuf.shape[0]:
        lbuf = _grow2(lbuf, 2 * lbuf.shape[0])
    lbuf[nl, 0] = j0
    lbuf[nl, 1] = j1
    lbuf[nl, 2] = 1 if soft else 0
    return lbuf, nl + 1


@njit(cache=True, fastmath=False, inline="always")
def write_targets(tslot, nt, ax, ay, az, ph, n0, n1, n2, out_acc, out_pot, out_nint):
    """The group's results ``[:nt]`` into the slot-order outputs (with the counts n0, n1, n2)."""
    for u in range(nt):
        k = tslot[u]
        out_acc[k, 0] = ax[u]
        out_acc[k, 1] = ay[u]
        out_acc[k, 2] = az[u]
        out_pot[k] = ph[u]
        out_nint[k, 0] = n0
        out_nint[k, 1] = n1
        out_nint[k, 2] = n2


@njit(cache=True, fastmath=False)
def pack_nodes(tree, nmass, ncom, nquad, ndiag, nhmax):
    """Float records (com, diag^2, is_leaf, h_max, lo, hi, mass, quadrupole; the F_* columns) and
    int records (start, count, skip) of every node, in the tree's depth-first order."""
    m = tree.node_start.shape[0]
    nodef = np.zeros((m, NODE_FIELDS))
    nodei = np.empty((m, 3), dtype=np.int64)
    for i in range(m):
        for d in range(3):
            nodef[i, F_LO + d] = tree.node_lo[i, d]
            nodef[i, F_HI + d] = tree.node_hi[i, d]
            nodef[i, F_COM + d] = ncom[i, d]
        nodef[i, F_HMAX] = nhmax[i]
        nodef[i, F_DIAG2] = ndiag[i] * ndiag[i]
        nodef[i, F_MASS] = nmass[i]
        nodef[i, F_LEAF] = 1.0 if tree.node_is_leaf[i] else 0.0
        for q in range(6):
            nodef[i, F_QUAD + q] = nquad[i, q]
        nodei[i, I_START] = tree.node_start[i]
        nodei[i, I_COUNT] = tree.node_count[i]
        nodei[i, I_SKIP] = tree.node_skip[i]
    return nodef, nodei


@njit(cache=True, fastmath=False, parallel=True, error_model="numpy")
def walk_groups(nodef, nodei, spos, smass, sh, szo, use_zeta, sact,
                samin, groups, crit, theta, alpha, mode, quadrupole, direct_leaf_max, theta_local,
                out_acc, out_pot, out_nint):
    """Accelerations and potentials (G = 1) of the active slots, written in slot (tree) order.

    ``out_nint[k]`` receives (number of multipole interactions evaluated for the target, number
    of particle pairs, number of sources taken into the group's local expansion). With
    ``theta_local > 0`` an accepted node whose centre of mass lies at ``|x_cm - c_g| > r_g /
    theta_local`` from the group centre ``c_g`` (``r_g`` = half the diagonal of the group's box)
    goes into a third-order Taylor expansion of its field about ``c_g`` (``local_add``),
    evaluated once per target (``local_eval``), instead of being summed for every target.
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
    thl2 = theta_local * theta_local
    use_local = theta_local > 0.0
    for ch in prange(nchunk):
        blk = (ch * stride) % nchunk
        g0 = (blk * ngroups) // nchunk
        g1 = ((blk + 1) * ngroups) // nchunk
        ncap = 256
        lcap = 256
        nbuf = np.empty((ncap, 10))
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
                    # quadrupole truncation bound M s^3 / d^5 < alpha |a_old|, squared (no
                    # roots), under the geometric ceiling s / d < theta
                    mn = nodef[i, F_MASS]
                    d4 = d2 * d2
                    accept = (s2 < theta2 * d2
                              and mn * mn * s2 * s2 * s2 < aerr2 * d4 * d4 * d2)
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
                    if far:
                        if tiny:
                            for j in range(j0, j1):
                                local_add(gloc, smass[j], cg[0] - spos[j, 0], cg[1] - spos[j, 1],
                                          cg[2] - spos[j, 2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                                nfar += 1
                        else:
                            qf = 1.0 if quadrupole else 0.0
                            local_add(gloc, nodef[i, F_MASS], cg[0] - nodef[i, F_COM],
                                      cg[1] - nodef[i, F_COM + 1], cg[2] - nodef[i, F_COM + 2],
                                      qf * nodef[i, F_QUAD], qf * nodef[i, F_QUAD + 1],
                                      qf * nodef[i, F_QUAD + 2], qf * nodef[i, F_QUAD + 3],
                                      qf * nodef[i, F_QUAD + 4], qf * nodef[i, F_QUAD + 5])
                            nfar += 1
                        i = nodei[i, I_SKIP]
                        continue
                if accept and not tiny:
                    nbuf, nn = push_node(nbuf, nn, nodef, i, nodef, F_QUAD, 6)
                    i = nodei[i, I_SKIP]
                elif accept or leaf:
                    lbuf, nl = push_leaf(lbuf, nl, j0, j1, soft)
                    i = nodei[i, I_SKIP]
                else:
                    i += 1  # an internal node inside a kernel: open it
            npairs = 0
            for t in range(nl):
                npairs += lbuf[t, 1] - lbuf[t, 0]
            # ---- evaluate for every active target of the group. Loop order: sources outer,
            # targets inner (element-wise updates that the compiler vectorises; the sum for each
            # target is still taken in the fixed source order, so the result is deterministic).
            nt = count_active(b, e, sact)
            if nt > tcap:
                tcap = nt
                tx, ty, tz, th, tzo, tslot, ax, ay, az, ph = target_buffers(tcap)
            nt = 0
            for k in range(b, e):
                if sact[k]:
                    tx[nt] = spos[k, 0]
                    ty[nt] = spos[k, 1]
                    tz[nt] = spos[k, 2]
                    th[nt] = sh[k]
                    tzo[nt] = szo[k] if use_zeta else 0.0
                    tslot[nt] = k
                    ax[nt] = 0.0
                    ay[nt] = 0.0
                    az[nt] = 0.0
                    ph[nt] = 0.0
                    nt += 1
            if quadrupole:
                for t in range(nn):
                    mj = nbuf[t, 0]
                    cx = nbuf[t, 1]
                    cy = nbuf[t, 2]
                    cz = nbuf[t, 3]
                    qxx = nbuf[t, 4]
                    qyy = nbuf[t, 5]
                    qzz = nbuf[t, 6]
                    qxy = nbuf[t, 7]
                    qxz = nbuf[t, 8]
                    qyz = nbuf[t, 9]
                    for u in range(nt):
                        dx = tx[u] - cx
                        dy = ty[u] - cy
                        dz = tz[u] - cz
                        p, gx, gy, gz = quadrupole_field(mj, dx, dy, dz, qxx, qyy, qzz, qxy,
                                                         qxz, qyz)
                        ph[u] += p
                        ax[u] += gx
                        ay[u] += gy
                        az[u] += gz
            else:
                for t in range(nn):
                    mj = nbuf[t, 0]
                    cx = nbuf[t, 1]
                    cy = nbuf[t, 2]
                    cz = nbuf[t, 3]
                    for u in range(nt):
                        dx = tx[u] - cx
                        dy = ty[u] - cy
                        dz = tz[u] - cz
                        rinv2 = 1.0 / (dx * dx + dy * dy + dz * dz)
                        rinv = np.sqrt(rinv2)
                        mr3 = mj * rinv * rinv2
                        ph[u] -= mj * rinv
                        ax[u] -= mr3 * dx
                        ay[u] -= mr3 * dy
                        az[u] -= mr3 * dz
            for t in range(nl):
                if lbuf[t, 2] == 0:
                    # leaf box beyond every pair's kernel support: plain Newtonian pairs
                    for j in range(lbuf[t, 0], lbuf[t, 1]):
                        xj = spos[j, 0]
                        yj = spos[j, 1]
                        zj = spos[j, 2]
                        mj = smass[j]
                        for u in range(nt):
                            dx = tx[u] - xj
                            dy = ty[u] - yj
                            dz = tz[u] - zj
                            rinv2 = 1.0 / (dx * dx + dy * dy + dz * dz)
                            rinv = np.sqrt(rinv2)
                            mr = mj * rinv
                            mr3 = mr * rinv2
                            ph[u] -= mr
                            ax[u] -= mr3 * dx
                            ay[u] -= mr3 * dy
                            az[u] -= mr3 * dz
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
            write_targets(tslot, nt, ax, ay, az, ph, nn, npairs, nfar, out_acc, out_pot, out_nint)
