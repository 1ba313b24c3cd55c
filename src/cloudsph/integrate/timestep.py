"""Time-step criteria (thesis §3.4.1) and hierarchical block time steps (§3.4.3).

Per-particle criteria, each with its own safety factor::

    dt_CFL = C_cfl h_i / (v_i + c_i)                                  (3.48)
    dt_a   = C_a sqrt(h_i / |a_i|)                                    (3.49)
    dt_V   = C_v h_i / (v_i + 1.2 (alpha c_i + beta max_j mu_ij))     (3.50)
    dt_i   = min(dt_CFL, dt_a, dt_V)

The thesis uses v_i = |v_i| (not Galilean invariant: a cloud moving at Mach 10 gets ten times
smaller steps than one at rest) and one common prefactor, dt = 0.02 min(...), unit factors inside.
Defaults here: v_i = max_j |v_i - v_j| over the pair neighbours (``velocity="relative"``,
Galilean invariant) and C_cfl = 0.3, C_a = 0.25, C_v = 0.3 (Monaghan 1989/1992 values; stable in
the Sod, Sedov and colliding-blob tests). ``velocity="absolute"`` and ``thesis_prefactor=True``
(C_cfl = C_a = C_v = 1, then times 0.02) reproduce the thesis exactly.

Signal-velocity criterion (``criterion="signal_velocity"``; Monaghan 1997, as GADGET-2, Springel
2005 eq. 16, and Phantom, Price et al. 2018 eq. 72, use it)::

    dt_sig = C_cfl h_i / max_j v_sig,ij,   v_sig,ij = c_i + c_j - beta w_ij,
    w_ij = min(0, v_ij . r_ij / |r_ij|)                                 (approaching pairs only)
    dt_i   = min(dt_sig, dt_a)

with beta = 3 (``ForceParams.signal_beta``, GADGET-2's value; Monaghan's signal velocity with a
free beta) and the max over the pair neighbours from the force loop
(:func:`cloudsph.sph.forces.compute_forces`, ``max_vsig``). It replaces eqs. 3.48 and 3.50: the
signal velocity already carries the viscous term (the mu_ij of eq. 3.50 is w_ij scaled by
h/r), and unlike max_j |v_ij| it does not count the shear of pairs that recede or move past each
other (a Keplerian disc around a sink, whose opposite sides move at 2 v_orb relative to each
other within one smoothing length). With h the half support radius (as here and in Phantom;
GADGET's h is the full support) C_cfl = 0.3 is the anchors' value.

Block steps (McMillan & Aarseth 1993): dt_max is divided into 2^n_levels integer ticks, where
n_levels is the number of levels needed by the initial steps plus ``spare_levels`` (thesis: 15
spare levels, eq. 3.56); a particle on level k has the step dt_max / 2^k = 2^(n_levels - k)
ticks, the largest power-of-two fraction of dt_max not exceeding its dt_i. A particle may move to
a finer level at the end of any of its steps, to a coarser one (one level at a time) only when the
current time is a multiple of the coarser step, which keeps the hierarchy synchronised. Neighbour
limiter (Saitoh & Makino 2009): pair neighbours may differ by at most ``limiter_levels`` (2)
levels; an inactive particle whose neighbour drops to a much finer level is woken early
(its step is shortened to the next tick of the allowed level, with the position and kick
corrected as if that step had been taken from its start, cf. Durier & Dalla Vecchia 2012).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from cloudsph.errors import InputError, SimulationError
from cloudsph.tree.neighbours import (
    HYDRO_GROUP,
    active_slots,
    box_lo,
    gather_pairs_sorted_perm,
    group_box_perm,
    group_candidates_perm,
    group_slots,
    sorted_view,
    take,
    tree_order_reads,
)

VELOCITY_MODES = ("relative", "absolute")
CRITERIA = ("thesis", "signal_velocity")
#: criterion codes of :func:`particle_timesteps` (``which=True``)
CRITERION_NAMES = ("courant 3.48", "force 3.49", "viscous 3.50", "signal velocity")


@dataclass(frozen=True)
class TimestepParams:
    """Time-step options (see module docstring).

    courant, force, viscous : safety factors C_cfl, C_a, C_v of eqs. 3.48-3.50
    thesis_prefactor : use the thesis's dt = 0.02 min(dt_CFL, dt_a, dt_V) with unit factors
    velocity : ``"relative"`` (max_j |v_ij|, default) or ``"absolute"`` (|v_i|, thesis)
    block : hierarchical block steps (True) or one global step (False)
    spare_levels : block levels below the finest one needed at the start (thesis §3.4.3:
        "fifteen spare levels"); the hierarchy has n_levels = ceil(log2(dt_max / min dt_i)) +
        spare_levels levels in all (at most 50)
    dt_max : the largest step [code time]; None: the smallest power of two >= the largest
        initial particle step
    neighbour_limiter, limiter_levels : Saitoh & Makino (2009) limiter and its level difference
    criterion : ``"thesis"`` (eqs. 3.48-3.50, default) or ``"signal_velocity"`` (dt_sig and
        eq. 3.49, module docstring)
    """

    courant: float = 0.3
    force: float = 0.25
    viscous: float = 0.3
    thesis_prefactor: bool = False
    velocity: str = "relative"
    block: bool = True
    spare_levels: int = 15
    dt_max: float | None = None
    neighbour_limiter: bool = True
    limiter_levels: int = 2
    criterion: str = "thesis"

    def __post_init__(self):
        for name in ("courant", "force", "viscous"):
            v = getattr(self, name)
            if not (0.0 < v <= 2.0):
                raise InputError(f"TimestepParams.{name}: got {v}; allowed: 0 < value <= 2")
        if self.criterion not in CRITERIA:
            raise InputError(f"TimestepParams.criterion: got {self.criterion!r}; "
                             f"allowed: {', '.join(CRITERIA)}")
        if self.velocity not in VELOCITY_MODES:
            raise InputError(f"TimestepParams.velocity: got {self.velocity!r}; "
                             f"allowed: {', '.join(VELOCITY_MODES)}")
        if not (0 <= int(self.spare_levels) <= 40):
            raise InputError(f"TimestepParams.spare_levels: got {self.spare_levels}; allowed: 0..40")
        if self.dt_max is not None and not (self.dt_max > 0 and math.isfinite(self.dt_max)):
            raise InputError(f"TimestepParams.dt_max: got {self.dt_max}; allowed: > 0 or None")
        if int(self.limiter_levels) < 1:
            raise InputError(f"TimestepParams.limiter_levels: got {self.limiter_levels}; "
                             "allowed: >= 1")


def particle_timesteps(h, sound_speed, velocity, acceleration, max_mu, max_vrel, alpha, beta,
                       params: TimestepParams, max_vsig=None, which: bool = False):
    """dt_i = min of the criteria 3.48-3.50 (arrays; ``alpha`` may be per particle), or with
    ``params.criterion == "signal_velocity"`` min(dt_sig, dt_a) with ``max_vsig`` = max_j
    v_sig,ij (module docstring). ``which``: also return the index of the limiting criterion
    per particle (:data:`CRITERION_NAMES`)."""
    if params.criterion == "signal_velocity":
        return _signal_timesteps(h, acceleration, max_vsig, params, which)
    if params.velocity == "relative":
        v = np.asarray(max_vrel, dtype=np.float64)
    else:
        v = np.sqrt(np.einsum("ij,ij->i", velocity, velocity))
    if params.thesis_prefactor:
        cc = ca = cv = 1.0
        pre = 0.02
    else:
        cc, ca, cv, pre = params.courant, params.force, params.viscous, 1.0
    c = np.asarray(sound_speed, dtype=np.float64)
    amag = np.sqrt(np.einsum("ij,ij->i", acceleration, acceleration))
    with np.errstate(divide="ignore"):
        dt_cfl = cc * h / (v + c)
        dt_a = np.where(amag > 0, ca * np.sqrt(h / np.where(amag > 0, amag, 1.0)), np.inf)
        dt_v = cv * h / (v + 1.2 * (alpha * c + beta * max_mu))
    dt = pre * np.minimum(np.minimum(dt_cfl, dt_a), dt_v)
    if which:
        return dt, np.argmin(np.stack([dt_cfl, dt_a, dt_v]), axis=0)
    return dt


def _force_criterion(h, acceleration, factor):
    """dt_a = C_a sqrt(h_i / |a_i|) (eq. 3.49); inf where a = 0."""
    amag = np.sqrt(np.einsum("ij,ij->i", acceleration, acceleration))
    with np.errstate(divide="ignore"):
        return np.where(amag > 0, factor * np.sqrt(h / np.where(amag > 0, amag, 1.0)), np.inf)


def _signal_timesteps(h, acceleration, max_vsig, params: TimestepParams, which: bool):
    """min(C_cfl h_i / max_j v_sig,ij, C_a sqrt(h_i / |a_i|)) (Monaghan 1997; GADGET-2, Springel
    2005 eq. 16; Phantom, Price et al. 2018 eqs. 72-73); module docstring."""
    if max_vsig is None:
        raise InputError("particle_timesteps: got criterion 'signal_velocity' without max_vsig; "
                         "allowed: the force loop's max_vsig array")
    if params.thesis_prefactor:
        cc, ca, pre = 1.0, 1.0, 0.02
    else:
        cc, ca, pre = params.courant, params.force, 1.0
    vs = np.asarray(max_vsig, dtype=np.float64)
    h = np.asarray(h, dtype=np.float64)
    with np.errstate(divide="ignore"):
        dt_sig = np.where(vs > 0, cc * h / np.where(vs > 0, vs, 1.0), np.inf)
    dt_a = _force_criterion(h, np.asarray(acceleration, dtype=np.float64), ca)
    dt = pre * np.minimum(dt_sig, dt_a)
    if which:
        return dt, np.where(dt_sig <= dt_a, 3, 1)
    return dt


def levels_for(dt, dt_max: float, n_levels: int) -> np.ndarray:
    """Smallest level k with dt_max / 2^k <= dt (int64); raises if finer than ``n_levels``."""
    with np.errstate(divide="ignore"):
        ratio = dt_max / np.asarray(dt, dtype=np.float64)
    if np.any(~np.isfinite(dt)) and np.any(np.isnan(dt)):
        raise SimulationError("time step: got NaN", quantity="time step",
                              particles=np.nonzero(np.isnan(dt))[0],
                              config_keys=("timestep.courant_factor", "timestep.viscous_factor"),
                              advice="NaN steps come from NaN densities, energies or forces")
    k = np.ceil(np.log2(np.maximum(ratio, 1.0)) - 1e-12).astype(np.int64)
    k = np.maximum(k, 0)
    if np.any(k > n_levels):
        worst = float(np.min(dt))
        raise SimulationError(
            f"no time-step level left: a particle needs dt = {worst:.3e} < dt_max / "
            f"2^{n_levels} = {dt_max / 2 ** n_levels:.3e} (code time)", quantity="time step",
            particles=np.nonzero(k > n_levels)[0],
            config_keys=("timestep.spare_levels", "timestep.courant_factor", "timestep.dt_max_myr"),
            advice="more spare levels, or a smaller dt_max_myr")
    return k


#: groups handled one after the other by one prange iteration of the limiter (their scratch
#: arrays are allocated once per chunk, not once per group)
LIMITER_CHUNK = 16


@njit(parallel=True, cache=True, fastmath=False)
def _limiter_gather(tree, spos, sh, hmax, lo, period, mode, slots, goff, sact, stent, slevel,
                    nlim, perm, use_perm, final, min_inactive):
    """Per active slot: max(tentative, max_j level_j - nlim) over its pair neighbours (active
    neighbours with their tentative level) and the minimum level of its inactive neighbours.
    One tree walk per leaf group (``spos`` in tree order; the other arrays too, or
    (``use_perm``) in particle order, read at ``perm[slot]``), by chunks of ``LIMITER_CHUNK``
    groups (:func:`_limiter_chunk`)."""
    ng = goff.shape[0] - 1
    nchunk = (ng + LIMITER_CHUNK - 1) // LIMITER_CHUNK
    for ch in prange(nchunk):
        _limiter_chunk(ch, tree, spos, sh, hmax, lo, period, mode, slots, goff, sact, stent,
                       slevel, nlim, perm, use_perm, final, min_inactive)


@njit(cache=True, fastmath=False, error_model="numpy")
def _limiter_mask(x, y, z, hi, cx, cy, cz, ch, nc, mode, ok):
    """``ok[k]``: candidate k is a pair neighbour of the point (x, y, z) with smoothing length
    ``hi`` (r < h_i + h_j, ``mode`` 0; r < 2 max(h_i, h_j), 1): the pair test of
    :func:`_limiter_chunk`, in a loop without stores to computed addresses (it vectorises)."""
    for k in range(nc):
        dx = x - cx[k]
        dy = y - cy[k]
        dz = z - cz[k]
        hj = ch[k]
        if mode == 0:
            rr = hi + hj
        else:
            rr = 2.0 * (hi if hi > hj else hj)
        ok[k] = dx * dx + dy * dy + dz * dz < rr * rr


@njit(cache=True, fastmath=False)
def _limiter_scratch(cap):
    """The per-group scratch of :func:`_limiter_chunk` for ``cap`` candidates: their numbers,
    positions, h, levels, activity, the pair mask and the selected slots."""
    return (np.empty(cap, dtype=np.int64), np.empty(cap), np.empty(cap), np.empty(cap),
            np.empty(cap), np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.bool_),
            np.empty(cap, dtype=np.bool_), np.empty(cap, dtype=np.int64))


@njit(cache=True, fastmath=False)
def _limiter_chunk(ch, tree, spos, sh, hmax, lo, period, mode, slots, goff, sact, stent, slevel,
                   nlim, perm, use_perm, final, min_inactive):
    """The groups ``ch * LIMITER_CHUNK ..`` of :func:`_limiter_gather`: one walk per group, the
    candidates' h, activity and levels gathered once per group, then per particle a mask of its
    pair neighbours (:func:`_limiter_mask`), their compaction, and the level maxima and minima
    over them (the same neighbours as a test per candidate, so the same levels)."""
    ng = goff.shape[0] - 1
    glo = np.empty(3)
    ghi = np.empty(3)
    gcap = 1024
    cidx, cx, cy, cz, chh, clev, cact, ok, sel = _limiter_scratch(gcap)
    for g in range(ch * LIMITER_CHUNK, min(ng, (ch + 1) * LIMITER_CHUNK)):
        a0 = goff[g]
        a1 = goff[g + 1]
        hg = group_box_perm(slots, a0, a1, spos, sh, perm, use_perm, glo, ghi)
        nc = group_candidates_perm(tree, spos, sh, perm, use_perm, hmax, glo, ghi, hg, lo,
                                   period, mode, cidx, cx, cy, cz)
        if nc > gcap:
            gcap = nc
            cidx, cx, cy, cz, chh, clev, cact, ok, sel = _limiter_scratch(gcap)
            nc = group_candidates_perm(tree, spos, sh, perm, use_perm, hmax, glo, ghi, hg,
                                       lo, period, mode, cidx, cx, cy, cz)
        # per candidate: h, and the level it counts with (active: tentative; inactive: current)
        for k in range(nc):
            j = perm[cidx[k]] if use_perm else cidx[k]
            chh[k] = sh[j]
            act = sact[j]
            cact[k] = act
            clev[k] = stent[j] if act else slevel[j]
        for a in range(a0, a1):
            ki = slots[a]
            pi = perm[ki] if use_perm else ki
            _limiter_mask(spos[ki, 0], spos[ki, 1], spos[ki, 2], sh[pi], cx, cy, cz, chh, nc,
                          mode, ok)
            m = 0
            for k in range(nc):
                sel[m] = k
                m += ok[k]
            lv = stent[pi]
            mn = 1 << 30
            for t in range(m):
                k = sel[t]
                lj = clev[k]
                if not cact[k] and lj < mn:
                    mn = lj
                if lj - nlim > lv:
                    lv = lj - nlim
            final[a] = lv
            min_inactive[a] = mn


@njit(cache=True, fastmath=False)
def _limiter_scatter(tree, spos, sh, hmax, lo, period, mode, slots, sact, final, min_inactive,
                     nlim, perm, use_perm, required):
    """Serial scatter (rare): inactive neighbours of active slots whose final level exceeds
    theirs by more than nlim get ``required`` (tree order; particle order when ``use_perm``,
    like ``sh`` and ``sact``) raised."""
    cap = 512
    idx = np.empty(cap, dtype=np.int64)
    bx = np.empty(cap)
    by = np.empty(cap)
    bz = np.empty(cap)
    d2 = np.empty(cap)
    for a in range(slots.shape[0]):
        need = final[a] - nlim
        if need <= min_inactive[a]:
            continue
        ki = slots[a]
        n = gather_pairs_sorted_perm(tree, spos, sh, perm, use_perm, hmax, ki, lo, period, mode,
                                     idx, bx, by, bz, d2)
        if n > idx.shape[0]:
            idx = np.empty(2 * n, dtype=np.int64)
            bx = np.empty(2 * n)
            by = np.empty(2 * n)
            bz = np.empty(2 * n)
            d2 = np.empty(2 * n)
            n = gather_pairs_sorted_perm(tree, spos, sh, perm, use_perm, hmax, ki, lo, period,
                                         mode, idx, bx, by, bz, d2)
        for k in range(n):
            j = perm[idx[k]] if use_perm else idx[k]
            if not sact[j] and need > required[j]:
                required[j] = need


def neighbour_limiter(tree, positions, h, hmax, period, mode, active, tentative, level, nlim,
                      lo=None, sorted_positions=None):
    """Saitoh & Makino (2009) limiter.

    Returns (final levels [full-length array; only the active entries are meaningful],
    required minimum level of every inactive particle [-1: no constraint]).
    ``sorted_positions``: ``positions[tree.order]`` when the caller has them. With few active
    particles (:func:`~cloudsph.tree.neighbours.tree_order_reads`) h and the levels are read
    through ``tree.order`` instead of being copied into tree order (same values, same result).
    """
    n = positions.shape[0]
    lo = box_lo(positions, period, lo)
    is_active = np.zeros(n, dtype=np.bool_)
    is_active[active] = True
    slots = active_slots(tree, active)
    lazy = tree_order_reads(slots.size, n)
    spos = (take(positions, tree.order) if sorted_positions is None
            else np.ascontiguousarray(sorted_positions, dtype=np.float64))
    if lazy:
        sh, sact, stent, slevel = (np.ascontiguousarray(a) for a in (h, is_active, tentative,
                                                                     level))
    else:
        sh, sact, stent, slevel = sorted_view(tree, h, is_active, tentative, level)
    goff, _ = group_slots(tree, slots, HYDRO_GROUP)
    fin = np.empty(slots.size, dtype=np.int64)
    mn = np.empty(slots.size, dtype=np.int64)
    per = np.asarray(period, dtype=np.float64)
    _limiter_gather(tree, spos, sh, hmax, lo, per, mode, slots, goff, sact, stent, slevel,
                    int(nlim), tree.order, lazy, fin, mn)
    sreq = np.full(n, -1, dtype=np.int64)
    _limiter_scatter(tree, spos, sh, hmax, lo, per, mode, slots, sact, fin, mn, int(nlim),
                     tree.order, lazy, sreq)
    final = tentative.copy()
    final[tree.order[slots]] = fin
    if lazy:
        return final, sreq
    required = np.empty(n, dtype=np.int64)
    required[tree.order] = sreq
    return final, required
