"""SPH density, smoothing lengths and velocity derivatives (gather pass, numba ``prange``).

rho_i = sum_j m_j W(r_ij, h_i)                           (thesis §3.1.1, eq. 3.28; gather, h_i)
(div v)_i = -1/(Omega_i rho_i) sum_j m_j v_ij . grad_i W(r_ij, h_i)        (eq. 3.41)
(curl v)_i = 1/(Omega_i rho_i) sum_j m_j v_ij x grad_i W(r_ij, h_i)
with v_ij = v_i - v_j, Omega_i = 1 in the hybrid scheme and the grad-h Omega_i otherwise
(:mod:`cloudsph.sph.smoothing`). The derivative sums use the true kernel gradient.

The smoothing length of each active particle is found first (:mod:`cloudsph.sph.smoothing`):
candidates within a gather radius R are collected from the octree, R growing until the solution
is covered. The density then follows in the same pass, with no neighbour list kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from numba import njit, prange

from cloudsph.errors import InputError
from cloudsph.sph.kernel import dw_shape, w_shape
from cloudsph.sph.smoothing import ETA_DEFAULT, N_NEIB_DEFAULT, solve_h_exact_buf, solve_h_gradh
from cloudsph.tree.neighbours import (
    HYDRO_GROUP,
    active_slots,
    gather_ball_sorted,
    group_candidates,
    group_slots,
    sorted_view,
    take,
    tree_order_reads,
)
from cloudsph.tree.neighbours import box_lo as _box_lo
from cloudsph.tree.octree import Octree

SCHEMES = ("hybrid", "gradh")
SCHEME_HYBRID = 0
SCHEME_GRADH = 1


@dataclass(frozen=True)
class DensityParams:
    """Smoothing-length / density options.

    scheme : ``"hybrid"`` (thesis §3.1.3: exactly ``n_neib`` neighbours within 2h, pair terms
        with h_ij) or ``"gradh"`` (Price & Monaghan 2004/2007, h = eta (m/rho)^(1/3))
    n_neib : neighbour number of the hybrid scheme, the particle itself included (thesis: 50)
    eta : grad-h eta (1.2 gives ~58 neighbours with the M4 kernel)
    tol : relative tolerance on h of the grad-h iteration
    """

    scheme: str = "hybrid"
    n_neib: int = N_NEIB_DEFAULT
    eta: float = ETA_DEFAULT
    tol: float = 1e-10

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise InputError(f"DensityParams.scheme: got {self.scheme!r}; allowed: {', '.join(SCHEMES)}")
        if int(self.n_neib) < 2:
            raise InputError(f"DensityParams.n_neib: got {self.n_neib}; allowed: integer >= 2")
        if not (self.eta > 0.5):
            raise InputError(f"DensityParams.eta: got {self.eta}; allowed: > 0.5 (typically 1.2)")
        if not (0 < self.tol < 1e-2):
            raise InputError(f"DensityParams.tol: got {self.tol}; allowed: 0 < tol < 1e-2")

    @property
    def scheme_id(self) -> int:
        return SCHEME_HYBRID if self.scheme == "hybrid" else SCHEME_GRADH


class DensityResult(NamedTuple):
    """Per-particle output of :func:`compute_density` (full-length arrays; only the active
    particles' entries are new, the others are copies of the inputs / zeros)."""

    h: np.ndarray
    density: np.ndarray
    omega: np.ndarray
    div_v: np.ndarray
    curl_v: np.ndarray  # |curl v|
    n_neighbours: np.ndarray
    status: np.ndarray  # 0 exact/converged, 1 degenerate distances (hybrid) / not converged


@njit(cache=True, fastmath=False)
def guess_h(tree, x, y, z, n_neib):
    """Initial h from the smallest octree cell around (x, y, z) holding >= n_neib particles."""
    node = 0
    while True:
        if tree.node_is_leaf[node] or tree.node_count[node] <= 2 * n_neib:
            break
        c = node + 1
        found = -1
        while c < tree.node_skip[node]:
            if (tree.node_lo[c, 0] <= x <= tree.node_hi[c, 0]
                    and tree.node_lo[c, 1] <= y <= tree.node_hi[c, 1]
                    and tree.node_lo[c, 2] <= z <= tree.node_hi[c, 2]):
                found = c
                break
            c = tree.node_skip[c]
        if found < 0 or tree.node_count[found] < n_neib:
            break
        node = found
    size = tree.node_size[node]
    cnt = max(tree.node_count[node], 1)
    return 0.5 * size * (3.0 * n_neib / (4.0 * math.pi * cnt)) ** (1.0 / 3.0)


#: rows of the scratch array of :func:`_hybrid_terms`
N_TERMS = 9


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _w_select(s):
    """:func:`~cloudsph.sph.kernel.w_shape` with both branches' expressions evaluated and the
    value selected (the same expressions, so the same bits; a loop of selects vectorises)."""
    t = 2.0 - s
    inner = 1.0 - 1.5 * s * s + 0.75 * s * s * s
    outer = 0.25 * t * t * t
    return inner if s < 1.0 else (outer if s < 2.0 else 0.0)


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _dw_select(s):
    """:func:`~cloudsph.sph.kernel.dw_shape` in select form (as :func:`_w_select`)."""
    t = 2.0 - s
    inner = -3.0 * s + 2.25 * s * s
    outer = -0.75 * t * t
    return inner if s < 1.0 else (outer if s < 2.0 else 0.0)


@njit(cache=True, fastmath=False, error_model="numpy")
def _hybrid_terms(ki, svel, smass, idx, bx, by, bz, d2, n, r2max, hinv, vix, viy, viz, perm,
                  use_perm, derivs, pt):
    """Terms of the hybrid scheme's sums (eqs. 3.28, 3.41) for the ``n`` candidates of the
    particle in slot ``ki``: ``pt`` row 0 m_j w(r/h) (0 outside 2h), rows 1-4 (with
    ``derivs``) m_j v_ij . w'(s) r_ij / r and the three components of m_j v_ij x w'(s) r_ij / r
    (0 outside 2h and for the particle itself); rows 5-8 hold the gathered m_j, v_j. The
    expressions are those of the general loop of :func:`_one_particle`; the second loop reads
    contiguous rows only and has no branch, so it vectorises."""
    for k in range(n):
        j = idx[k]
        pj = perm[j] if use_perm else j
        pt[5, k] = smass[pj]
        pt[6, k] = svel[pj, 0]
        pt[7, k] = svel[pj, 1]
        pt[8, k] = svel[pj, 2]
    if not derivs:
        for k in range(n):
            q = d2[k]
            w = pt[5, k] * _w_select(math.sqrt(q) * hinv)
            pt[0, k] = w if q < r2max else 0.0
        return
    for k in range(n):
        q = d2[k]
        inside = q < r2max
        r = math.sqrt(q)
        sq = r * hinv
        mj = pt[5, k]
        w = mj * _w_select(sq)
        pt[0, k] = w if inside else 0.0
        f = _dw_select(sq) / r
        gx = f * bx[k]
        gy = f * by[k]
        gz = f * bz[k]
        vx = vix - pt[6, k]
        vy = viy - pt[7, k]
        vz = viz - pt[8, k]
        use = inside & (idx[k] != ki)
        t1 = mj * (vx * gx + vy * gy + vz * gz)
        t2 = mj * (vy * gz - vz * gy)
        t3 = mj * (vz * gx - vx * gz)
        t4 = mj * (vx * gy - vy * gx)
        pt[1, k] = t1 if use else 0.0
        pt[2, k] = t2 if use else 0.0
        pt[3, k] = t3 if use else 0.0
        pt[4, k] = t4 if use else 0.0


@njit(cache=True, fastmath=False)
def _one_particle(ki, spos, svel, smass, sh, tree, lo, period, scheme, n_neib, eta, tol,
                  derivs, idx, bx, by, bz, d2, hi, n_pre, perm, use_perm, sbuf, pt):
    """h, rho, Omega, div v, |curl v|, count, status of the particle in tree slot ``ki``.

    ``hi`` is the initial h; when ``n_pre >= 0`` the buffers already hold the ``n_pre``
    candidates within 2.2 hi (from a group walk), otherwise they are gathered here.
    ``spos`` is in tree order; ``svel``/``smass`` too, or (``use_perm``, hybrid scheme only)
    in particle order, read at ``perm[slot]``. ``sbuf``: scratch of the selection (as long as
    ``idx``; all the buffers are reallocated together when a re-gather outgrows them). ``pt``:
    scratch rows of the hybrid scheme's terms (:func:`_hybrid_terms`; returned, reallocated
    when too short).
    """
    x = spos[ki, 0]
    y = spos[ki, 1]
    z = spos[ki, 2]
    radius = 2.2 * hi
    status = 0
    n = 0
    hn = hi
    for attempt in range(200):
        if attempt == 0 and n_pre >= 0:
            n = n_pre
        else:
            n = gather_ball_sorted(tree, spos, x, y, z, radius, lo, period, idx, bx, by, bz, d2)
        if n > idx.shape[0]:
            idx = np.empty(2 * n, dtype=np.int64)
            bx = np.empty(2 * n)
            by = np.empty(2 * n)
            bz = np.empty(2 * n)
            d2 = np.empty(2 * n)
            sbuf = np.empty(2 * n)
            n = gather_ball_sorted(tree, spos, x, y, z, radius, lo, period, idx, bx, by, bz, d2)
        if scheme == 0:
            hn, status = solve_h_exact_buf(d2, n, n_neib, hi, radius, sbuf)
            if status == -1:
                f = 1.26
                if n > 0 and n < n_neib:
                    f = max(f, 1.1 * (n_neib / n) ** (1.0 / 3.0))
                radius *= f
                continue
            break
        else:
            hn, _rho, _drho, status = solve_h_gradh(d2, idx, n, smass, smass[ki], eta, hi,
                                                    radius, tol)
            if status == -1:
                radius = max(2.2 * hn, 1.26 * radius)
                hi = hn
                continue
            break
    # density and velocity derivatives over the particles inside 2h
    r2max = 4.0 * hn * hn
    rho_sum = 0.0
    drho_sum = 0.0
    dv = 0.0
    cx = 0.0
    cy = 0.0
    cz = 0.0
    cnt = 0
    pi = perm[ki] if use_perm else ki
    vix = svel[pi, 0]
    viy = svel[pi, 1]
    viz = svel[pi, 2]
    hinv = 1.0 / hn
    wnorm = hinv * hinv * hinv / math.pi
    fnorm = wnorm * hinv
    if scheme == 0:
        # the hybrid scheme's sums (the general loop below with its branches resolved: the
        # same terms, added in the same order): the terms of all n candidates first, those
        # outside 2h (and the particle's own derivative terms) as +0.0, which leaves every
        # sum's bits unchanged (a sum that starts at +0.0 never is -0.0), then the sums
        if pt.shape[1] < n:
            pt = np.empty((N_TERMS, n))
        _hybrid_terms(ki, svel, smass, idx, bx, by, bz, d2, n, r2max, hinv, vix, viy, viz, perm,
                      use_perm, derivs, pt)
        for k in range(n):
            rho_sum += pt[0, k]
        cnt = 0
        for k in range(n):
            cnt += d2[k] < r2max
        if derivs:
            for k in range(n):
                dv += pt[1, k]
                cx += pt[2, k]
                cy += pt[3, k]
                cz += pt[4, k]
    else:
        for k in range(n):
            q = d2[k]
            if q < r2max:
                j = idx[k]
                cnt += 1
                r = math.sqrt(q)
                sq = r * hinv
                pj = perm[j] if use_perm else j
                mj = smass[pj]
                w = w_shape(sq)
                rho_sum += mj * w
                if j != ki and (derivs or scheme == 1):
                    dw = dw_shape(sq)
                    if scheme == 1:
                        drho_sum -= mj * (3.0 * w + sq * dw)
                    if not derivs:
                        continue
                    f = dw / r
                    gx = f * bx[k]
                    gy = f * by[k]
                    gz = f * bz[k]
                    vx = vix - svel[pj, 0]
                    vy = viy - svel[pj, 1]
                    vz = viz - svel[pj, 2]
                    dv += mj * (vx * gx + vy * gy + vz * gz)
                    cx += mj * (vy * gz - vz * gy)
                    cy += mj * (vz * gx - vx * gz)
                    cz += mj * (vx * gy - vy * gx)
                elif scheme == 1:
                    drho_sum -= mj * 3.0 * w
    rho_sum *= wnorm
    drho_sum *= fnorm
    dv *= fnorm
    cx *= fnorm
    cy *= fnorm
    cz *= fnorm
    if scheme == 0:
        omega = 1.0
    else:
        omega = 1.0 + hn / (3.0 * rho_sum) * drho_sum
    norm = 1.0 / (omega * rho_sum)
    return (hn, rho_sum, omega, -dv * norm, math.sqrt(cx * cx + cy * cy + cz * cz) * norm,
            cnt, status, idx, bx, by, bz, d2, sbuf, pt)


#: groups handled one after the other by one prange iteration (their scratch arrays are
#: allocated once per chunk, not once per group)
GROUP_CHUNK = 16


@njit(cache=True, fastmath=False, error_model="numpy")
def _ball_mask(x, y, z, r2, ccx, ccy, ccz, nc, ok):
    """``ok[k]``: candidate k of the group lies closer than sqrt(r2) to (x, y, z) (squared
    distance with the expressions of the per-particle filter)."""
    for k in range(nc):
        dx = x - ccx[k]
        dy = y - ccy[k]
        dz = z - ccz[k]
        q = dx * dx + dy * dy + dz * dz
        ok[k] = q < r2


@njit(parallel=True, cache=True, fastmath=False)
def _density_loop(spos, svel, smass, sh, tree, lo, period, slots, goff, scheme, n_neib, eta,
                  tol, derivs, perm, use_perm, h_out, rho_out, omega_out, divv_out, curl_out,
                  nn_out, st_out):
    """Results for the active tree slots ``slots`` (sorted), written at positions 0..na-1,
    by chunks of ``GROUP_CHUNK`` groups in ``prange`` (:func:`_density_chunk`; the chunk's work
    is a plain compiled function, which numba optimises better than a ``prange`` body)."""
    ng = goff.shape[0] - 1
    nchunk = (ng + GROUP_CHUNK - 1) // GROUP_CHUNK
    for ch in prange(nchunk):
        _density_chunk(ch, spos, svel, smass, sh, tree, lo, period, slots, goff, scheme, n_neib,
                       eta, tol, derivs, perm, use_perm, h_out, rho_out, omega_out, divv_out,
                       curl_out, nn_out, st_out)


@njit(cache=True, fastmath=False)
def _density_chunk(ch, spos, svel, smass, sh, tree, lo, period, slots, goff, scheme, n_neib, eta,
                   tol, derivs, perm, use_perm, h_out, rho_out, omega_out, divv_out, curl_out,
                   nn_out, st_out):
    """The groups ``ch * GROUP_CHUNK ..`` of :func:`_density_loop`.

    ``goff``: offsets of the groups of slots sharing a leaf; each group's candidates come from
    one tree walk (:func:`~cloudsph.tree.neighbours.group_candidates`) and are then filtered
    per particle: a branch-free compaction (every candidate's number is stored, the count
    advances only for those inside the radius), then the separations of the selected ones are
    recomputed (the same expressions), so the list is the same, in the same order and to the
    bit, as with a test and conditional stores. ``GROUP_CHUNK`` consecutive groups share one
    set of scratch arrays.
    """
    ng = goff.shape[0] - 1
    cap = 4 * n_neib + 64
    idx = np.empty(cap, dtype=np.int64)
    bx = np.empty(cap)
    by = np.empty(cap)
    bz = np.empty(cap)
    d2 = np.empty(cap)
    sbuf = np.empty(cap)
    sel = np.empty(cap, dtype=np.int64)
    pt = np.empty((N_TERMS, cap))
    gcap = 1024
    cidx = np.empty(gcap, dtype=np.int64)
    ccx = np.empty(gcap)
    ccy = np.empty(gcap)
    ccz = np.empty(gcap)
    ok = np.empty(gcap, dtype=np.bool_)
    glo = np.empty(3)
    ghi = np.empty(3)
    hstart = np.empty(64)
    for g in range(ch * GROUP_CHUNK, min(ng, (ch + 1) * GROUP_CHUNK)):
        a0 = goff[g]
        a1 = goff[g + 1]
        if a1 - a0 > hstart.shape[0]:
            hstart = np.empty(a1 - a0)
        hg = 0.0
        for a in range(a0, a1):
            ki = slots[a]
            hi = sh[perm[ki]] if use_perm else sh[ki]
            if not (hi > 0.0):
                hi = guess_h(tree, spos[ki, 0], spos[ki, 1], spos[ki, 2], n_neib)
            hstart[a - a0] = hi
            if 2.2 * hi > hg:
                hg = 2.2 * hi
            for d in range(3):
                if a == a0 or spos[ki, d] < glo[d]:
                    glo[d] = spos[ki, d]
                if a == a0 or spos[ki, d] > ghi[d]:
                    ghi[d] = spos[ki, d]
        nc = group_candidates(tree, spos, sh, sh, glo, ghi, hg, lo, period, -1, cidx, ccx,
                              ccy, ccz)
        if nc > gcap:
            gcap = nc
            cidx = np.empty(gcap, dtype=np.int64)
            ccx = np.empty(gcap)
            ccy = np.empty(gcap)
            ccz = np.empty(gcap)
            ok = np.empty(gcap, dtype=np.bool_)
            nc = group_candidates(tree, spos, sh, sh, glo, ghi, hg, lo, period, -1, cidx,
                                  ccx, ccy, ccz)
        if nc > idx.shape[0]:
            # a particle's list is a subset of the group's candidates (grow outside the hot
            # loop: reallocating inside it defeats numba's optimisation)
            idx = np.empty(nc, dtype=np.int64)
            bx = np.empty(nc)
            by = np.empty(nc)
            bz = np.empty(nc)
            d2 = np.empty(nc)
            sbuf = np.empty(nc)
        if nc > sel.shape[0]:  # (idx and the others may have grown in a re-gather)
            sel = np.empty(nc, dtype=np.int64)
        for a in range(a0, a1):
            ki = slots[a]
            hi = hstart[a - a0]
            r2 = (2.2 * hi) ** 2
            x = spos[ki, 0]
            y = spos[ki, 1]
            z = spos[ki, 2]
            # which candidates lie within 2.2 h (a loop that vectorises), then their numbers
            # compacted
            _ball_mask(x, y, z, r2, ccx, ccy, ccz, nc, ok)
            n = 0
            for k in range(nc):
                sel[n] = k
                n += ok[k]
            # slots, separations and squared distances of the n selected
            for t in range(n):
                k = sel[t]
                dx = x - ccx[k]
                dy = y - ccy[k]
                dz = z - ccz[k]
                idx[t] = cidx[k]
                bx[t] = dx
                by[t] = dy
                bz[t] = dz
                d2[t] = dx * dx + dy * dy + dz * dz
            hn, rho, om, dv, cv, cnt, st, idx, bx, by, bz, d2, sbuf, pt = _one_particle(
                ki, spos, svel, smass, sh, tree, lo, period, scheme, n_neib, eta, tol,
                derivs, idx, bx, by, bz, d2, hi, n, perm, use_perm, sbuf, pt)
            h_out[a] = hn
            rho_out[a] = rho
            omega_out[a] = om
            divv_out[a] = dv
            curl_out[a] = cv
            nn_out[a] = cnt
            st_out[a] = st


def compute_density(positions, velocities, masses, h, tree: Octree, period,
                    params: DensityParams = DensityParams(), active=None,
                    out: DensityResult | None = None, lo=None,
                    velocity_derivatives: bool = True, sorted_positions=None) -> DensityResult:
    """Smoothing lengths, densities, Omega, div v and |curl v| of the active particles.

    Parameters
    ----------
    positions, velocities : (N, 3) float64 (positions wrapped into the box if periodic)
    masses, h : (N,) float64; ``h`` is the initial guess (<= 0: guessed from the tree)
    tree : octree of ``positions``
    period : float64[3], box side on periodic axes, 0 on open ones (:mod:`cloudsph.boundaries`)
    params : :class:`DensityParams`
    active : int64 indices of the particles to update (None: all)
    out : a previous :class:`DensityResult` whose arrays are updated in place (inactive
        particles keep their values); None: new arrays (inactive entries copied from ``h``)
    lo : float64[3], lower corner of the periodic box (positions must lie in [lo, lo + L) on
        periodic axes); None: the origin
    velocity_derivatives : compute div v and |curl v| (needed by the Balsara and MM97
        switches); False leaves them 0 and saves ~15 % of the pass
    sorted_positions : ``positions[tree.order]`` when the caller has them (one copy per step)

    With few active particles (:func:`~cloudsph.tree.neighbours.tree_order_reads`, hybrid
    scheme) velocities, masses and h are read through ``tree.order`` instead of being copied
    into tree order (O(N) each); the values and the results are the same.
    """
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    n = pos.shape[0]
    vel = np.ascontiguousarray(velocities, dtype=np.float64)
    m = np.ascontiguousarray(masses, dtype=np.float64)
    hh = np.ascontiguousarray(h, dtype=np.float64)
    per = np.asarray(period, dtype=np.float64)
    lo = _box_lo(pos, per, lo)
    act = (np.arange(n, dtype=np.int64) if active is None
           else np.ascontiguousarray(active, dtype=np.int64))
    if out is None:
        out = DensityResult(hh.copy(), np.zeros(n), np.ones(n), np.zeros(n), np.zeros(n),
                            np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64))
    if n < params.n_neib and params.scheme == "hybrid":
        raise InputError(f"sph.n_neib: got {params.n_neib} with only {n} particles; "
                         "allowed: n_neib <= number of particles")
    slots = active_slots(tree, act)
    na = slots.shape[0]
    spos = (take(pos, tree.order) if sorted_positions is None
            else np.ascontiguousarray(sorted_positions, dtype=np.float64))
    # grad-h: the h solver reads masses by slot (smoothing.solve_h_gradh): always copied
    lazy = params.scheme == "hybrid" and tree_order_reads(na, n)
    svel, sm, sh = (vel, m, hh) if lazy else sorted_view(tree, vel, m, hh)
    res = (np.empty(na), np.empty(na), np.empty(na), np.empty(na), np.empty(na),
           np.empty(na, dtype=np.int64), np.empty(na, dtype=np.int64))
    goff, _ = group_slots(tree, slots, HYDRO_GROUP)
    _density_loop(spos, svel, sm, sh, tree, lo, per, slots, goff, params.scheme_id,
                  int(params.n_neib), float(params.eta), float(params.tol),
                  bool(velocity_derivatives), tree.order, lazy, *res)
    target = tree.order[slots]
    for arr, r in zip(out, res, strict=True):
        arr[target] = r
    return out


def set_threads(n: int) -> None:
    """Number of numba threads used by the prange loops (results do not depend on it)."""
    numba.set_num_threads(int(n))
