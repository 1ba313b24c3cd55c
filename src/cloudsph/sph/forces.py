"""Hydrodynamic accelerations and internal-energy rates (thesis §3.3), gather form, ``prange``.

Hybrid scheme (thesis, default): pair terms use h_ij = (h_i + h_j)/2 and the kernel gradient
grad_i W_ij = F(r_ij, h_ij) r_ij (Thomas & Couchman gradient by default); the neighbours of i are
the j with r_ij < 2 h_ij (:func:`cloudsph.tree.neighbours.gather_pairs`)::

    dv_i/dt = - sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2 + Pi_ij) grad_i W_ij              (3.33)
    du_i/dt = P_i/rho_i^2 sum_j m_j v_ij . grad_i W_ij
              + 1/2 sum_j m_j Pi_ij v_ij . grad_i W_ij                          (3.37 + 3.42)

(``energy_form="standard"``, the default) or the thesis's symmetrised form
``energy_form="symmetric"``::

    du_i/dt = 1/2 sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2 + Pi_ij) v_ij . grad_i W_ij      (3.46 + AV)

Both are exactly energy-conserving together with eq. 3.33 (sum_i m_i (v_i . dv_i/dt + du_i/dt)
= 0 pair by pair). The symmetric one lets a cold particle next to an expanding hot one lose
energy it does not have (u < 0 within a few steps of the Sedov test); the standard one cannot,
hence the default. The viscous-heating term 1/2 Pi_ij v_ij.grad W_ij is the dissipative term of
eq. 3.42 (eq. 3.46 is printed "without the dissipation term").

Grad-h scheme (Price & Monaghan 2004, 2007): r_ij < 2 max(h_i, h_j) and::

    dv_i/dt = - sum_j m_j [P_i/(Omega_i rho_i^2) grad W(h_i) + P_j/(Omega_j rho_j^2) grad W(h_j)
                           + Pi_ij (grad W(h_i) + grad W(h_j))/2]
    du_i/dt = P_i/(Omega_i rho_i^2) sum_j m_j v_ij . grad W(h_i)
              + 1/2 sum_j m_j Pi_ij v_ij . (grad W(h_i) + grad W(h_j))/2

Every pair term is antisymmetric (the same expression with i <-> j and r_ij -> -r_ij), so the
total momentum is conserved to round-off (forces are summed per particle, in a fixed order).
Artificial conductivity (Price 2008) is added to du/dt when ``alpha_u > 0``
(:mod:`cloudsph.sph.conductivity`). Artificial viscosity: :mod:`cloudsph.sph.viscosity`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from cloudsph.errors import InputError
from cloudsph.sph.conductivity import conductivity_signal
from cloudsph.sph.kernel import dw_shape, dw_shape_tc
from cloudsph.sph.viscosity import ViscosityParams, balsara_factor
from cloudsph.tree.neighbours import (
    HYDRO_GROUP,
    active_slots,
    box_lo,
    group_box_perm,
    group_candidates_perm,
    group_slots,
    sorted_view,
    take,
    tree_order_reads,
)
from cloudsph.tree.octree import Octree

ENERGY_FORMS = ("symmetric", "standard")


@dataclass(frozen=True)
class ForceParams:
    """Options of the hydro force / energy evaluation.

    thomas_couchman : Thomas & Couchman (1992) kernel gradient (None: on for the hybrid scheme,
        off for grad-h, whose exact energy conservation needs the true gradient)
    energy_form : ``"standard"`` (eq. 3.37 + viscous heating, default) or ``"symmetric"``
        (thesis eq. 3.46 + viscous heating). Both conserve energy exactly; the symmetric form
        lets a cold particle next to an expanding hot one lose energy it does not have (u < 0
        in the Sedov test), so it is not the default.
    conductivity_alpha : alpha_u of the Price (2008) artificial conductivity (0 = off)
    viscosity : :class:`~cloudsph.sph.viscosity.ViscosityParams`
    signal_beta : beta of the pair signal velocity v_sig,ij = c_i + c_j - beta w_ij returned as
        ``max_vsig`` (Monaghan 1997; 3 as GADGET-2, Springel 2005 eq. 13); only the time-step
        criterion ``timestep.criterion = "signal_velocity"`` uses it
    """

    thomas_couchman: bool | None = None
    energy_form: str = "standard"
    conductivity_alpha: float = 0.0
    viscosity: ViscosityParams = field(default_factory=ViscosityParams)
    signal_beta: float = 3.0

    def __post_init__(self):
        if self.energy_form not in ENERGY_FORMS:
            raise InputError(f"ForceParams.energy_form: got {self.energy_form!r}; "
                             f"allowed: {', '.join(ENERGY_FORMS)}")
        if not (self.conductivity_alpha >= 0.0):
            raise InputError(f"ForceParams.conductivity_alpha: got {self.conductivity_alpha}; "
                             "allowed: >= 0")
        if not (self.signal_beta >= 0.0 and math.isfinite(self.signal_beta)):
            raise InputError(f"ForceParams.signal_beta: got {self.signal_beta}; allowed: finite >= 0")

    def tc_for(self, scheme: str) -> bool:
        if self.thomas_couchman is None:
            return scheme == "hybrid"
        return bool(self.thomas_couchman)


class ForceResult(NamedTuple):
    """Full-length arrays; only the active particles' entries are computed."""

    acceleration: np.ndarray  # (N, 3)
    dudt: np.ndarray  # (N,)
    max_mu: np.ndarray  # (N,) max_j |mu_ij| over approaching pairs (time-step criterion 3.50)
    max_vrel: np.ndarray  # (N,) max_j |v_ij| over neighbours (Galilean Courant criterion)
    n_pairs: np.ndarray  # (N,) number of pair neighbours (self excluded)
    # (N,) max_j v_sig,ij = c_i + c_j - beta min(0, v_ij . r_ij / r_ij) over neighbours
    # (Monaghan 1997 signal velocity; the signal-velocity time-step criterion)
    max_vsig: np.ndarray


@njit(cache=True, fastmath=False)
def _dw(s, tc):
    if tc:
        return dw_shape_tc(s)
    return dw_shape(s)


#: the pair work array of :func:`_pair_terms`: the gathered neighbour values (rows
#: ``ROW_GATHER ..``) and the pair terms (rows ``ROW_TERMS ..``); the force chunk's candidates
#: and pair lists are in a second array (:func:`_force_chunk`)
ROW_GATHER = 0
N_GATHER = 11
ROW_TERMS = ROW_GATHER + N_GATHER
N_TERMS = 6
N_ROWS = ROW_TERMS + N_TERMS


@njit(cache=True)
def row_stride(cap):
    """Row length of the work arrays for ``cap`` entries: a multiple of 256 plus 24, so that
    the rows (read together in the pair loops) do not start at addresses a multiple of 4 KiB
    apart, which would map them to the same set of the 8-way L1 cache and evict each other."""
    return ((cap + 255) // 256) * 256 + 24


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _dw_select(s, tc):
    """:func:`~cloudsph.sph.kernel.dw_shape` (``tc``: :func:`~cloudsph.sph.kernel.dw_shape_tc`)
    with every branch's expression evaluated and the value selected (the same expressions, so
    the same bits; selects let the compiler vectorise a loop over pairs)."""
    t = 2.0 - s
    inner = -3.0 * s + 2.25 * s * s
    outer = -0.75 * t * t
    d = inner if s < 1.0 else (outer if s < 2.0 else 0.0)
    if tc:
        d = -1.0 if s <= 2.0 / 3.0 else d
    return d


@njit(cache=True, fastmath=False, error_model="numpy")
def _pair_terms(pk, idx, bx, by, bz, d2, n, tc, eform, eta2, sbeta_sig, want_sig, hi, rhoi, pri,
                ci, fi_b, ai, bi, vix, viy, viz, wk):
    """Pair terms of the default options' force loop (:func:`_force_one`) for the ``n`` pairs of
    one particle: eqs. 3.33-3.35 and 3.37 + 3.42 term by term with the general loop's
    expressions, written to the rows ``ROW_TERMS`` + 0 (m_j (P_i/rho_i^2 + P_j/rho_j^2 +
    Pi_ij) F_ij), 1 and 2 (the pressure and viscous du/dt terms), 3 (-mu_ij of approaching
    pairs, else 0), 4 (|v_ij|^2) and, with ``want_sig``, 5 (v_sig,ij). The neighbours' values
    (rows of the packed array ``pk``, :func:`pack_particles`) are first gathered into the rows
    ``ROW_GATHER ..`` of the pair work array ``wk``, so that the second loop reads contiguous
    memory only and vectorises (``error_model="numpy"``: no zero-division test per
    division)."""
    for k in range(n):
        j = idx[k]
        for f in range(N_GATHER):
            wk[ROW_GATHER + f, k] = pk[j, f]
    for k in range(n):
        dx = bx[k]
        dy = by[k]
        dz = bz[k]
        r2 = d2[k]
        r = math.sqrt(r2)
        vx = vix - wk[ROW_GATHER, k]
        vy = viy - wk[ROW_GATHER + 1, k]
        vz = viz - wk[ROW_GATHER + 2, k]
        vdotr = vx * dx + vy * dy + vz * dz
        v2 = vx * vx + vy * vy + vz * vz
        approach = vdotr < 0.0
        csum = ci + wk[ROW_GATHER + 4, k]
        hij = 0.5 * (hi + wk[ROW_GATHER + 3, k])
        mj = wk[ROW_GATHER + 5, k]
        prj = wk[ROW_GATHER + 6, k]
        hinv = 1.0 / hij
        h2 = hinv * hinv
        fi = _dw_select(r * hinv, tc) * (h2 * h2 / (math.pi * r))
        rhobar = 0.5 * (rhoi + wk[ROW_GATHER + 7, k])
        mu = 0.5 * (fi_b + wk[ROW_GATHER + 8, k]) * hij * vdotr / (r2 + eta2 * hij * hij)
        pi_ij = (-(0.5 * (ai + wk[ROW_GATHER + 9, k])) * (0.5 * csum) * mu
                 + 0.5 * (bi + wk[ROW_GATHER + 10, k]) * mu * mu) / rhobar
        visc = pi_ij if approach else 0.0
        fbar = 0.5 * (fi + fi)
        wk[ROW_TERMS, k] = mj * (pri * fi + prj * fi + visc * fbar)
        du_sym = 0.5 * mj * (pri + prj) * fi * vdotr
        du_std = pri * mj * fi * vdotr
        wk[ROW_TERMS + 1, k] = du_sym if eform == 0 else du_std
        wk[ROW_TERMS + 2, k] = 0.5 * mj * visc * fbar * vdotr
        wk[ROW_TERMS + 3, k] = -mu if approach else 0.0
        wk[ROW_TERMS + 4, k] = v2
    if want_sig:
        # signal velocity (Monaghan 1997): c_i + c_j - beta w_ij, w_ij = min(0, v_ij.r_ij / r)
        for k in range(n):
            dx = bx[k]
            dy = by[k]
            dz = bz[k]
            vx = vix - wk[ROW_GATHER, k]
            vy = viy - wk[ROW_GATHER + 1, k]
            vz = viz - wk[ROW_GATHER + 2, k]
            vdotr = vx * dx + vy * dy + vz * dz
            r = math.sqrt(d2[k])
            csum = ci + wk[ROW_GATHER + 4, k]
            w_sig = sbeta_sig * vdotr / r
            wk[ROW_TERMS + 5, k] = csum - w_sig if vdotr < 0.0 else csum


@njit(cache=True, fastmath=False)
def _force_one(ki, spos, svel, smass, sh, srho, somega, sp, sc, su, sfbal, salpha, sbeta, tree,
               hmax, lo, period, scheme, tc, eform, alpha_u, eta2, idx, bx, by, bz, d2, n,
               perm, use_perm, sbeta_sig, spr, have_pr, want_sig, wk, pk):
    """Pair sums of the particle in tree slot ``ki`` over its ``n`` pair neighbours (slots in
    ``idx``, separations ``bx, by, bz``, squared distances ``d2``). The per-particle arrays
    (all but ``spos``) are in tree order, or (``use_perm``) in particle order and read at
    ``perm[slot]``. ``have_pr``: ``spr`` holds P/(Omega rho^2) of every particle (the same
    expression, :func:`pressure_terms`), read instead of divided per pair. ``want_sig``: compute
    max_j v_sig,ij (else 0; only the signal-velocity time-step criterion reads it). ``wk``:
    the pair work array (:data:`N_ROWS` rows of at least ``n``) of the default options' loop
    (:func:`_pair_terms`), with ``pk`` the
    packed per-particle values (:func:`pack_particles`; used when ``have_pr``)."""
    ki0 = ki
    ki = perm[ki0] if use_perm else ki0
    hi = sh[ki]
    hinv_i = 1.0 / hi
    fnorm_i = hinv_i * hinv_i * hinv_i * hinv_i / math.pi
    rhoi = srho[ki]
    pri = sp[ki] / (somega[ki] * rhoi * rhoi)
    ci = sc[ki]
    fi_b = sfbal[ki]
    ai = salpha[ki]
    bi = sbeta[ki]
    ui = su[ki]
    pi_ = sp[ki]
    vix = svel[ki, 0]
    viy = svel[ki, 1]
    viz = svel[ki, 2]
    ax = 0.0
    ay = 0.0
    az = 0.0
    du_p = 0.0
    du_v = 0.0
    du_c = 0.0
    mumax = 0.0
    vrel = 0.0
    vsig = 0.0
    npair = 0
    if scheme == 0 and alpha_u == 0.0 and have_pr and not use_perm:
        # the full steps of the hybrid scheme (default options): the general loop below with
        # its per-pair option tests resolved -- the same terms in the same order, in three
        # loops: the neighbours' values gathered into contiguous rows, the pair terms of all
        # n pairs (no reduction and no branch: the compiler vectorises the square root and the
        # divisions), then the sums over the pairs in list order (the same additions as one
        # loop, so the same bits). The list holds no self pair (the caller's filter).
        _pair_terms(pk, idx, bx, by, bz, d2, n, tc, eform, eta2, sbeta_sig, want_sig, hi, rhoi,
                    pri, ci, fi_b, ai, bi, vix, viy, viz, wk)
        for k in range(n):
            s = wk[ROW_TERMS, k]
            ax -= s * bx[k]
            ay -= s * by[k]
            az -= s * bz[k]
            du_p += wk[ROW_TERMS + 1, k]
            du_v += wk[ROW_TERMS + 2, k]
            mneg = wk[ROW_TERMS + 3, k]
            if mneg > mumax:
                mumax = mneg
            v2 = wk[ROW_TERMS + 4, k]
            if v2 > vrel:
                vrel = v2
        if want_sig:
            for k in range(n):
                vs = wk[ROW_TERMS + 5, k]
                if vs > vsig:
                    vsig = vs
        npair = n
    else:
        for k in range(n):
            j = idx[k]
            if j == ki0:
                continue
            if use_perm:
                j = perm[j]
            npair += 1
            dx = bx[k]
            dy = by[k]
            dz = bz[k]
            r2 = d2[k]
            r = math.sqrt(r2)
            vx = vix - svel[j, 0]
            vy = viy - svel[j, 1]
            vz = viz - svel[j, 2]
            vdotr = vx * dx + vy * dy + vz * dz
            v2 = vx * vx + vy * vy + vz * vz
            if v2 > vrel:
                vrel = v2
            # the approaching pairs' terms are evaluated for every pair and selected (no
            # unpredictable branch; the selected values are the same expressions)
            approach = vdotr < 0.0
            csum = ci + sc[j]
            if want_sig:
                # signal velocity (Monaghan 1997): c_i + c_j - beta w_ij, w_ij = min(0, v_ij.r_ij / r)
                w_sig = sbeta_sig * vdotr / r
                vs = csum - w_sig if approach else csum
                if vs > vsig:
                    vsig = vs
            hj = sh[j]
            hij = 0.5 * (hi + hj)
            mj = smass[j]
            rhoj = srho[j]
            prj = spr[j] if have_pr else sp[j] / (somega[j] * rhoj * rhoj)
            if scheme == 0:
                hinv = 1.0 / hij
                h2 = hinv * hinv
                fi = _dw(r * hinv, tc) * (h2 * h2 / (math.pi * r))
                fj = fi
            else:
                fi = _dw(r * hinv_i, tc) * fnorm_i / r
                hinv = 1.0 / hj
                h2 = hinv * hinv
                fj = _dw(r * hinv, tc) * (h2 * h2 / (math.pi * r))
            fbar = 0.5 * (fi + fj)
            rhobar = 0.5 * (rhoi + rhoj)
            # artificial viscosity, eqs. 3.34-3.35 (viscous_pi's expressions, in its order)
            mu = 0.5 * (fi_b + sfbal[j]) * hij * vdotr / (r2 + eta2 * hij * hij)
            pi_ij = (-(0.5 * (ai + salpha[j])) * (0.5 * csum) * mu
                     + 0.5 * (bi + sbeta[j]) * mu * mu) / rhobar
            visc = pi_ij if approach else 0.0
            mneg = -mu if approach else 0.0
            if mneg > mumax:
                mumax = mneg
            # acceleration: - m_j [pri F_i + prj F_j + Pi Fbar] r_ij
            s = mj * (pri * fi + prj * fj + visc * fbar)
            ax -= s * dx
            ay -= s * dy
            az -= s * dz
            # energy
            if scheme == 0 and eform == 0:
                du_p += 0.5 * mj * (pri + prj) * fi * vdotr
            else:
                du_p += pri * mj * fi * vdotr
            du_v += 0.5 * mj * visc * fbar * vdotr
            if alpha_u > 0.0:
                vsu = conductivity_signal(pi_, sp[j], rhobar)
                du_c += mj * alpha_u * vsu * (ui - su[j]) / rhobar * fbar * r
    return ax, ay, az, du_p + du_v + du_c, mumax, math.sqrt(vrel), npair, vsig


#: groups handled one after the other by one prange iteration (their scratch arrays are
#: allocated once per chunk, not once per group)
GROUP_CHUNK = 16


@njit(parallel=True, cache=True, fastmath=False)
def _force_loop(spos, svel, smass, sh, srho, somega, sp, sc, su, sfbal, salpha, sbeta, tree,
                hmax, lo, period, slots, goff, scheme, tc, eform, alpha_u, eta2, perm, use_perm,
                acc, dudt, mumax, vrel, npair, vsig, beta_sig, spr, have_pr, want_sig, pk):
    """Forces of the active slots by chunks of ``GROUP_CHUNK`` groups in ``prange``
    (:func:`_force_chunk`; the chunk's work is a plain compiled function, which numba
    optimises better than a ``prange`` body)."""
    ng = goff.shape[0] - 1
    nchunk = (ng + GROUP_CHUNK - 1) // GROUP_CHUNK
    for ch in prange(nchunk):
        _force_chunk(ch, spos, svel, smass, sh, srho, somega, sp, sc, su, sfbal, salpha, sbeta,
                     tree, hmax, lo, period, slots, goff, scheme, tc, eform, alpha_u, eta2, perm,
                     use_perm, acc, dudt, mumax, vrel, npair, vsig, beta_sig, spr, have_pr,
                     want_sig, pk)


@njit(cache=True, fastmath=False, error_model="numpy")
def _pair_mask(x, y, z, hi, ki, ccx, ccy, ccz, cch, cidx, nc, mode, ok):
    """``ok[k]``: candidate k of the group is a pair neighbour of the particle in slot ``ki``
    at (x, y, z) with smoothing length ``hi``: r < h_i + h_j (``mode`` 0) or r < 2 max(h_i, h_j)
    (1), and not the particle itself (the tests of :func:`~cloudsph.tree.neighbours.gather_pairs`
    with the same expressions)."""
    if mode == 0:
        for k in range(nc):
            dx = x - ccx[k]
            dy = y - ccy[k]
            dz = z - ccz[k]
            q = dx * dx + dy * dy + dz * dz
            rr = hi + cch[k]
            ok[k] = (q < rr * rr) & (cidx[k] != ki)
    else:
        for k in range(nc):
            dx = x - ccx[k]
            dy = y - ccy[k]
            dz = z - ccz[k]
            q = dx * dx + dy * dy + dz * dz
            hj = cch[k]
            rr = 2.0 * (hi if hi > hj else hj)
            ok[k] = (q < rr * rr) & (cidx[k] != ki)


@njit(cache=True, fastmath=False)
def _force_scratch(cap):
    """The scratch rows of :func:`_force_chunk` for ``cap`` candidates, in arrays with padded rows
    (row_stride): the candidates and pair lists (8 float rows), their slots (3 int rows), the
    pair loop's work array (as long as the candidates, since a pair list is a subset of them)
    and the filter mask."""
    n = row_stride(cap)
    return (np.empty((8, n)), np.empty((3, n), dtype=np.int64), np.empty((N_ROWS, n)),
            np.empty(n, dtype=np.bool_))


@njit(cache=True, fastmath=False)
def _force_chunk(ch, spos, svel, smass, sh, srho, somega, sp, sc, su, sfbal, salpha, sbeta, tree,
                 hmax, lo, period, slots, goff, scheme, tc, eform, alpha_u, eta2, perm, use_perm,
                 acc, dudt, mumax, vrel, npair, vsig, beta_sig, spr, have_pr, want_sig, pk):
    """Forces of the groups ``ch * GROUP_CHUNK ..`` of the active slots, grouped by leaf
    (``goff``): one tree walk per group
    (:func:`~cloudsph.tree.neighbours.group_candidates_perm`), then an exact per-particle
    filter. ``use_perm``: the arrays other than ``spos`` are in particle order (read at
    ``perm[slot]``, :func:`_force_one`).

    The candidates' h are gathered once per group into a contiguous array, and the filter is a
    branch-free compaction (every candidate's number stored, the count advanced only for the
    pairs inside the reach), after which the separations of the selected pairs are recomputed
    (the same expressions): the same pair lists, in the same order and to the bit, as a test
    with conditional stores. ``GROUP_CHUNK`` consecutive groups share one set of scratch
    arrays.
    """
    mode = 0 if scheme == 0 else 1
    ng = goff.shape[0] - 1
    glo = np.empty(3)
    ghi = np.empty(3)
    gcap = 768
    wk, iw, pw, ok = _force_scratch(gcap)
    for g in range(ch * GROUP_CHUNK, min(ng, (ch + 1) * GROUP_CHUNK)):
        a0 = goff[g]
        a1 = goff[g + 1]
        hg = group_box_perm(slots, a0, a1, spos, sh, perm, use_perm, glo, ghi)
        while True:
            ccx = wk[0]
            ccy = wk[1]
            ccz = wk[2]
            cch = wk[3]
            bx = wk[4]
            by = wk[5]
            bz = wk[6]
            d2 = wk[7]
            cidx = iw[0]
            sel = iw[1]
            idx = iw[2]
            nc = group_candidates_perm(tree, spos, sh, perm, use_perm, hmax, glo, ghi, hg, lo,
                                       period, mode, cidx, ccx, ccy, ccz)
            if nc <= gcap:
                break
            # a particle's list is a subset of the group's candidates: size the buffers once
            gcap = nc
            wk, iw, pw, ok = _force_scratch(gcap)
        for k in range(nc):
            cch[k] = sh[perm[cidx[k]]] if use_perm else sh[cidx[k]]
        for a in range(a0, a1):
            ki = slots[a]
            hi = sh[perm[ki]] if use_perm else sh[ki]
            x = spos[ki, 0]
            y = spos[ki, 1]
            z = spos[ki, 2]
            # which candidates are pairs (a loop without stores to computed addresses: it
            # vectorises), then their numbers compacted
            _pair_mask(x, y, z, hi, ki, ccx, ccy, ccz, cch, cidx, nc, mode, ok)
            n = 0
            for k in range(nc):
                sel[n] = k
                n += ok[k]
            # the pair list (slots, separations, squared distances) of the n selected (the
            # particle itself is not in it)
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
            ax, ay, az, du, mm, vr, npr, vs = _force_one(
                ki, spos, svel, smass, sh, srho, somega, sp, sc, su, sfbal, salpha, sbeta,
                tree, hmax, lo, period, scheme, tc, eform, alpha_u, eta2, idx, bx, by, bz,
                d2, n, perm, use_perm, beta_sig, spr, have_pr, want_sig, pw, pk)
            acc[a, 0] = ax
            acc[a, 1] = ay
            acc[a, 2] = az
            dudt[a] = du
            mumax[a] = mm
            vrel[a] = vr
            npair[a] = npr
            vsig[a] = vs


@njit(cache=True, fastmath=False)
def pack_particles(svel, sh, sc, smass, spr, srho, sfbal, salpha, sbeta):
    """The per-particle values the default pair loop reads of a neighbour, one row per particle
    (tree order): v (3), h, c, m, P/(Omega rho^2), rho, Balsara f, alpha, beta. A neighbour's
    values then come from one or two cache lines instead of one per array."""
    n = sh.shape[0]
    pk = np.empty((n, N_GATHER))
    for k in range(n):
        pk[k, 0] = svel[k, 0]
        pk[k, 1] = svel[k, 1]
        pk[k, 2] = svel[k, 2]
        pk[k, 3] = sh[k]
        pk[k, 4] = sc[k]
        pk[k, 5] = smass[k]
        pk[k, 6] = spr[k]
        pk[k, 7] = srho[k]
        pk[k, 8] = sfbal[k]
        pk[k, 9] = salpha[k]
        pk[k, 10] = sbeta[k]
    return pk


@njit(cache=True, fastmath=False)
def pressure_terms(p, omega, rho):
    """P_i / (Omega_i rho_i^2) of every particle (eq. 3.33's pressure term; Omega = 1 in the
    hybrid scheme), evaluated as the pair loop does, ``p / (omega * rho * rho)``."""
    out = np.empty(p.shape[0])
    for i in range(p.shape[0]):
        out[i] = p[i] / (omega[i] * rho[i] * rho[i])
    return out


@njit(cache=True, fastmath=False)
def _balsara_all(div_v, curl_v, c, h, out):
    for i in range(out.shape[0]):
        out[i] = balsara_factor(div_v[i], curl_v[i], c[i], h[i])


def balsara_factors(div_v, curl_v, sound_speed, h):
    """Balsara (1995) f_i of every particle (thesis after eq. 3.36)."""
    out = np.empty(h.shape[0])
    _balsara_all(div_v, curl_v, sound_speed, h, out)
    return out


def compute_forces(positions, velocities, masses, h, density, omega, pressure, sound_speed,
                   internal_energy, tree: Octree, hmax_node, period, scheme: str = "hybrid",
                   params: ForceParams = ForceParams(), active=None, alpha=None,
                   balsara=None, out: ForceResult | None = None, lo=None,
                   sorted_positions=None, signal_velocity: bool = True) -> ForceResult:
    """Hydro accelerations, du/dt and time-step signals of the active particles.

    ``hmax_node`` = ``node_max(tree, h)``; ``alpha`` per-particle viscosity alpha (None: the
    constant ``params.viscosity.alpha``; beta then scales as beta/alpha); ``balsara`` per-particle
    Balsara factors (None: 1, or computed from div/curl by the caller). ``omega`` is 1 for the
    hybrid scheme. Arrays of ``out`` are updated in place for the active particles. ``lo``:
    lower corner of the periodic box (None: origin). ``sorted_positions``: ``positions`` in
    tree order (``positions[tree.order]``) when the caller has them (one copy per step).
    ``signal_velocity=False`` leaves ``max_vsig`` 0 (one division per pair less; only the
    signal-velocity time-step criterion reads it).

    With few active particles (fewer than ``LAZY_FRACTION`` N) the per-particle arrays are not
    copied into tree order (O(N) each): the kernel reads the neighbours' values through
    ``tree.order`` (:func:`~cloudsph.tree.neighbours.tree_order_reads`). The values, and so the
    results, are the same either way.
    """
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    n = pos.shape[0]
    vp = params.viscosity
    if alpha is None:
        alpha_arr = np.full(n, vp.alpha)
        beta_arr = np.full(n, vp.beta)
    else:
        alpha_arr = np.ascontiguousarray(alpha, dtype=np.float64)
        ratio = vp.beta / vp.alpha if vp.alpha > 0 else 2.0
        beta_arr = ratio * alpha_arr
    fbal = np.ones(n) if balsara is None else np.ascontiguousarray(balsara, dtype=np.float64)
    act = (np.arange(n, dtype=np.int64) if active is None
           else np.ascontiguousarray(active, dtype=np.int64))
    if out is None:
        out = ForceResult(np.zeros((n, 3)), np.zeros(n), np.zeros(n), np.zeros(n),
                          np.zeros(n, dtype=np.int64), np.zeros(n))
    u = (np.zeros(n) if internal_energy is None
         else np.ascontiguousarray(internal_energy, dtype=np.float64))
    per = np.asarray(period, dtype=np.float64)
    lo = box_lo(pos, per, lo)
    slots = active_slots(tree, act)
    na = slots.shape[0]
    lazy = tree_order_reads(na, n)
    spos = (take(pos, tree.order) if sorted_positions is None
            else np.ascontiguousarray(sorted_positions, dtype=np.float64))
    arrays = [np.ascontiguousarray(x, dtype=np.float64) for x in (
        velocities, masses, h, density, omega, pressure, sound_speed, u)]
    if lazy:
        sarr = [spos] + arrays + [fbal, alpha_arr, beta_arr]
    else:
        sarr = [spos] + list(sorted_view(tree, *arrays))
        # constant per-particle arrays need no reordering
        sarr.append(fbal if balsara is None else sorted_view(tree, fbal)[0])
        if alpha is None:
            sarr += [alpha_arr, beta_arr]
        else:
            sarr += list(sorted_view(tree, alpha_arr, beta_arr))
    res = (np.empty((na, 3)), np.empty(na), np.empty(na), np.empty(na),
           np.empty(na, dtype=np.int64), np.empty(na))
    goff, _ = group_slots(tree, slots, HYDRO_GROUP)
    # P/(Omega rho^2) once per particle (an O(N) pass: not on the few-active passes, which
    # divide per pair as before; the values are the same)
    spr = np.empty(0) if lazy else pressure_terms(sarr[6], sarr[5], sarr[4])
    pk = (np.empty((0, N_GATHER)) if lazy else
          pack_particles(sarr[1], sarr[3], sarr[7], sarr[2], spr, sarr[4], sarr[9], sarr[10],
                         sarr[11]))
    _force_loop(*sarr, tree, np.ascontiguousarray(hmax_node, dtype=np.float64), lo, per, slots,
                goff,
                0 if scheme == "hybrid" else 1, params.tc_for(scheme),
                0 if params.energy_form == "symmetric" else 1, float(params.conductivity_alpha),
                float(vp.eta2), tree.order, lazy, *res, float(params.signal_beta), spr, not lazy,
                bool(signal_velocity), pk)
    target = tree.order[slots]
    for arr, r in zip(out, res, strict=True):
        arr[target] = r
    return out
