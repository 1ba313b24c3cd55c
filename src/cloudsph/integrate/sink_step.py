"""Sink particles in the block-step integrator (thesis §4.2.4; Bate, Bonnell & Price 1995).

The gas is advanced by :func:`cloudsph.integrate.stepper.step` itself (the KDK leapfrog, or the
midpoint RK2 on block steps through the same extension points); this module is the sink
physics plugged into it as a :class:`SinkExtension` (the stepper's extension points: the sinks'
next block time, their drift, the sinks as extra gravitating sources, and the post-kick hook with
the sink kick, creation, accretion and sink levels). With no sinks and no gas above rho_sink the
step is bitwise the stepper's (tested).

A block time at which only sinks are due (no active gas) costs what the sinks cost: the stepper
evaluates no gas derivatives (no tree, density or forces); the gas is drifted in one fused pass
and the sinks take their N-body step with the field of all the gravitating gas at its drifted
positions by direct summation, O(N_gas N_sink) with no tree, exact for the stated softening (no
multipole error), and the same sum as on steps with active gas.

Scheme
------
*Sinks are active on every block step.* Between steps all sinks are synchronised at the current
block time t (position, velocity and acceleration at t). A step goes from t to the next block time

    t' = min( min_i t_end_i (gas),  min_s t + Delta_s )

where Delta_s = dt_max / 2^k_s is the sink's own block step, k_s the level of the sink criteria of
:mod:`cloudsph.sinks.timestep` (force criterion C_a sqrt(h_s / |a_s|), eq. 3.49 with the sink
softening length, and the orbit criterion eta t_orb of every sink pair), aligned like a gas level
(t a multiple of Delta_s) and never past the output time. The third sink criterion, the smallest
step of the surrounding gas, holds automatically: every gas particle's step [t_begin_i, t_end_i]
contains [t, t'], so t' - t is never longer than any gas particle's step. Each sink takes the
velocity-Verlet (KDK) step of length dt = t' - t, the stepper's scheme for one level::

    X_s(t') = X_s + V_s dt + A_s dt^2 / 2                         (drift with V + A dt / 2)
    A_s'    = a_gas->s(t') + a_sinks->s(t')                       (direct sums, softened)
    V_s(t') = V_s + (A_s + A_s') dt / 2                           (closing kick)

Gravity (softened point masses, :mod:`cloudsph.sinks.gravity`, pair softening (h_i + h_s)/2):

* gas feels the sinks through the gravity callback's ``extra_sources=(X, M, h_s)`` (the tree walk
  treats them as softened point masses that are not targets), at the sink positions of t';
* sinks feel the gravitating gas (all of it at its drifted positions of t') and each other by
  direct summation, :func:`cloudsph.sinks.gravity.sink_accelerations`.

Creation and accretion (after the closing kicks, at t')
-------------------------------------------------------
1. creation: the *active* cloud gas particles with rho > rho_sink (their densities are current)
   that are not within ``min_separation_h`` h or R_sink of an existing sink are the candidates of
   :func:`cloudsph.sinks.creation.form_sinks` (all creation checks, densest first); every cloud
   gas particle may be in a group. Velocities are the gas velocities predicted to t'.
2. accretion: :func:`cloudsph.sinks.accretion.accrete` over all cloud gas within R_sink of a sink
   (bound, most-bound sink, inner radius), with predicted velocities.
3. the swallowed gas is removed from the gas arrays and from every per-particle array of the
   :class:`~cloudsph.integrate.stepper.IntegratorState` with one boolean mask (order preserved,
   deterministic);
4. merging (off by default): bound sink pairs closer than the merge radius become one sink
   (:func:`cloudsph.sinks.merging.merge_sinks`); the swallowed sinks leave the sink arrays and
   the :class:`SinkIntegratorState` arrays. Then the sinks' accelerations are recomputed for the
   new configuration and every sink gets its next level. With sub-cycling and
   ``SinkParams.gas_field_update`` (default) an accretion does not sum the gas field anew for
   every sink: the sinks that did not move lose the swallowed particles' terms, the moved ones
   are summed over the remaining gas (:func:`_update_gas_field`; exact up to round-off).

Sub-cycling (``SinkParams.subcycle``, config ``sinks.subcycle``)
-----------------------------------------------------------------
Without it the orbit criterion of a tight sink pair is one of the sinks' block-step criteria, and
because the sinks are active on every block step, a bound pair orbiting inside its softening
kernel sets the block steps of the whole run (the demo: 1.6e-6 Myr, 65 % of its steps). With it
the sinks' block step is bounded only by the force criterion with the *gas* field,
C_a sqrt(h_s / |a_gas->s|), and the sink-sink gravity is integrated on its own sub-steps inside
every block step (the reversible reference-system propagator, RESPA, of Tuckerman, Berne &
Martyna 1992, as Phantom's substepping of point-mass forces, Price et al. 2018 §2.3.3)::

    V_s += a_gas->s(t) Delta / 2                                   (outer opening kick)
    repeat until Delta is covered, delta = remaining / ceil(remaining / dt_in):
        V_s += a_ss(X) delta / 2;  X_s += V_s delta;  V_s += a_ss(X') delta / 2    (inner KDK)
    V_s += a_gas->s(t') Delta / 2                                  (outer closing kick)

with dt_in = min(eta t_orb, C_a sqrt(h_s / |a_ss|)) of the current sink configuration (the two
sink criteria of :mod:`cloudsph.sinks.timestep` with the sink-sink acceleration), re-evaluated at
every inner step. The gas feels the sinks at their positions of t' (block times) as before. The
gas field on the sinks of the current time is kept in :attr:`SinkIntegratorState.acc_gas`
(checkpointed; recomputed from the synchronised state when a checkpoint lacks it, which gives
the same bits). The inner loop is deterministic (a fixed sequence of float operations on the
sink arrays), so restarts stay bitwise.

Sink integrator state (:class:`SinkIntegratorState`): level, t_end (ticks), acceleration and
potential of each sink at the current time (and with sub-cycling the gas part of the
acceleration); :meth:`SinkIntegratorState.arrays` with the prefix ``sink_`` goes into a
checkpoint next to :meth:`IntegratorState.arrays`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from numba import njit

from cloudsph.boundaries import wrap_positions
from cloudsph.errors import InputError, NotImplementedPhysicsError, SimulationError
from cloudsph.integrate import step_tree, stepper
from cloudsph.integrate.stepper import GravityCallback, HydroParams, IntegratorState
from cloudsph.integrate.timestep import levels_for
from cloudsph.sinks.accretion import accrete, relative
from cloudsph.sinks.creation import form_sinks
from cloudsph.sinks.gravity import (
    _field_serial,
    gas_on_sinks,
    sink_accelerations,
    sink_sink_gravity,
)
from cloudsph.sinks.merging import merge_sinks
from cloudsph.sinks.near import near_sinks
from cloudsph.sinks.params import SinkParams
from cloudsph.sinks.timestep import (
    ETA_ORBIT,
    FORCE_FACTOR,
    acceleration_timesteps,
    min_inner_timestep,
    orbit_timesteps,
    sink_timesteps,
)
from cloudsph.sph import eos as eos_mod
from cloudsph.state import KIND_CLOUD, GasParticles, SinkParticles

PREFIX = "sink_"


@dataclass
class SinkIntegratorState:
    """Integrator state of the sinks (all synchronised at the current block time)."""

    level: np.ndarray  # int64[S]
    t_end: np.ndarray  # int64[S], end of the planned step (ticks)
    acceleration: np.ndarray  # (S, 3) at the current time
    potential: np.ndarray  # (S,) potential per unit mass (gas + other sinks)
    n_formed: int = 0  # sinks created by this integrator
    n_accreted: int = 0  # gas particles swallowed (creation + accretion)
    # sub-cycling only: gas -> sink acceleration at the current time ((0, 3): not computed)
    acc_gas: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    n_substeps: int = 0  # inner sink-sink steps taken (sub-cycling)

    @classmethod
    def empty(cls, s: int = 0) -> SinkIntegratorState:
        return cls(level=np.zeros(s, dtype=np.int64), t_end=np.zeros(s, dtype=np.int64),
                   acceleration=np.zeros((s, 3)), potential=np.zeros(s))

    def arrays(self) -> dict:
        """Fields as ``{"sink_<name>": value}`` (for checkpoints / ``RunState.integrator``)."""
        return {PREFIX + f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_arrays(cls, mapping: dict) -> SinkIntegratorState:
        names = {f.name for f in fields(cls)}
        kw = {k[len(PREFIX):]: v for k, v in mapping.items()
              if k.startswith(PREFIX) and k[len(PREFIX):] in names}
        out = cls(**kw)
        out.level = np.asarray(out.level, dtype=np.int64)
        out.t_end = np.asarray(out.t_end, dtype=np.int64)
        out.acceleration = np.asarray(out.acceleration, dtype=np.float64).reshape(-1, 3)
        out.potential = np.asarray(out.potential, dtype=np.float64)
        out.n_formed = int(out.n_formed)
        out.n_accreted = int(out.n_accreted)
        out.acc_gas = np.asarray(out.acc_gas, dtype=np.float64).reshape(-1, 3)
        out.n_substeps = int(out.n_substeps)
        return out


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------
def _softening(sinks: SinkParticles, sink_params: SinkParams) -> np.ndarray:
    return np.full(sinks.n, sink_params.softening_length)


def extra_sources(sinks: SinkParticles, sink_params: SinkParams):
    """The sinks as ``(positions, masses, h)`` for the gravity callback (None without sinks)."""
    if sinks.n == 0:
        return None
    return (np.ascontiguousarray(sinks.position), np.ascontiguousarray(sinks.mass),
            _softening(sinks, sink_params))


def sink_forces(gas: GasParticles, sinks: SinkParticles, sink_params: SinkParams):
    """(acc, pot) of every sink from the gravitating gas and the other sinks (module doc)."""
    cloud = gas.kind == KIND_CLOUD
    if cloud.all():  # no ICM: the arrays themselves, no copies
        return sink_accelerations(sinks.position, sinks.mass, _softening(sinks, sink_params),
                                  gas.position, gas.mass, gas.smoothing_length)
    return sink_accelerations(sinks.position, sinks.mass, _softening(sinks, sink_params),
                              gas.position[cloud], gas.mass[cloud], gas.smoothing_length[cloud])


def gas_forces(gas: GasParticles, sinks: SinkParticles, sink_params: SinkParams):
    """(acc, pot) of every sink from the gravitating gas alone (sub-cycling's outer kicks)."""
    cloud = gas.kind == KIND_CLOUD
    if cloud.all():
        return gas_on_sinks(sinks.position, sinks.mass, _softening(sinks, sink_params),
                            gas.position, gas.mass, gas.smoothing_length)
    return gas_on_sinks(sinks.position, sinks.mass, _softening(sinks, sink_params),
                        gas.position[cloud], gas.mass[cloud], gas.smoothing_length[cloud])


def _set_forces(gas, sinks, sst, sink_params):
    """sst.acceleration / potential (gas + sinks) at the current time; with sub-cycling also
    sst.acc_gas (the gas part), else acc_gas is marked as not computed."""
    if not sink_params.subcycle:
        sst.acceleration, sst.potential = sink_forces(gas, sinks, sink_params)
        sst.acc_gas = np.zeros((0, 3))
        return
    a_g, p_g = gas_forces(gas, sinks, sink_params)
    a_s, p_s = sink_sink_gravity(sinks.position, sinks.mass, _softening(sinks, sink_params))
    sst.acc_gas = a_g
    sst.acceleration, sst.potential = a_s + a_g, p_s + p_g


def _ensure_gas_field(gas, sinks, sst, sink_params):
    """Sub-cycling needs a_gas->s at the current time; a checkpoint written without it (or with
    sub-cycling off) lacks it: recompute it from the synchronised state (the same bits as the
    value the previous step would have stored)."""
    if sink_params.subcycle and sinks.n and sst.acc_gas.shape != (sinks.n, 3):
        _set_forces(gas, sinks, sst, sink_params)


def inner_timestep(positions, masses, softening, acc_ss, eta=ETA_ORBIT,
                   force_factor=FORCE_FACTOR) -> float:
    """dt_in = min over sinks of (eta t_orb, C_a sqrt(h_s / |a_ss|)): the step of the sub-cycled
    sink-sink integration (module docstring, "Sub-cycling"); inf for a single sink."""
    dt = orbit_timesteps(positions, masses, softening, eta)
    dt = np.minimum(dt, acceleration_timesteps(acc_ss, softening, force_factor))
    return float(dt.min()) if dt.size else math.inf


@njit(cache=True, fastmath=False)
def _subcycle_kernel(position, velocity, masses, soft, span, eta, force_factor):
    """The loop of :func:`subcycle_sinks`, compiled: the same float operations in the same order
    as the former Python loop (:func:`inner_timestep`'s criteria through
    :func:`cloudsph.sinks.timestep.min_inner_timestep`, the sink-sink field through
    :func:`cloudsph.sinks.gravity._field_serial`, the gather loop of ``sink_sink_gravity``), so
    the same bits (tested)."""
    acc, pot = _field_serial(position, soft, position, masses, soft, True, 0)
    rem = span
    n_steps = 0
    while rem > 0.0:
        dt_in = min_inner_timestep(position, masses, soft, acc, eta, force_factor)
        if not np.isfinite(dt_in):
            n = 1
        else:
            n = max(1, math.ceil(rem / dt_in))
        delta = rem / n
        half = 0.5 * delta
        for i in range(position.shape[0]):
            for k in range(3):
                velocity[i, k] += acc[i, k] * half
        for i in range(position.shape[0]):
            for k in range(3):
                position[i, k] += velocity[i, k] * delta
        acc, pot = _field_serial(position, soft, position, masses, soft, True, 0)
        for i in range(position.shape[0]):
            for k in range(3):
                velocity[i, k] += acc[i, k] * half
        rem = rem - delta if n > 1 else 0.0
        n_steps += 1
    return acc, pot, n_steps


def subcycle_sinks(position, velocity, masses, softening, span, eta=ETA_ORBIT,
                   force_factor=FORCE_FACTOR):
    """The inner loop of the sub-cycled sink integrator (module docstring): KDK steps of the
    sinks' mutual gravity alone over ``span`` (code time), in place on ``position`` and
    ``velocity``; each step delta = remaining / ceil(remaining / dt_in) with dt_in of the
    configuration at its start (:func:`inner_timestep`). One compiled kernel
    (:func:`_subcycle_kernel`, no Python per sub-step). Returns (acc_ss, pot_ss, steps) at the
    end."""
    s = position.shape[0]
    if not (float(eta) > 0):
        raise InputError(f"eta_orbit: got {eta}; allowed: > 0")
    soft = np.ascontiguousarray(np.broadcast_to(np.asarray(softening, dtype=np.float64), (s,)))
    m = np.ascontiguousarray(masses, dtype=np.float64)
    pos_c = position.flags.c_contiguous and position.dtype == np.float64
    vel_c = velocity.flags.c_contiguous and velocity.dtype == np.float64
    pos = position if pos_c else np.ascontiguousarray(position, dtype=np.float64)
    vel = velocity if vel_c else np.ascontiguousarray(velocity, dtype=np.float64)
    acc, pot, n_steps = _subcycle_kernel(pos, vel, m, soft, float(span), float(eta),
                                         float(force_factor))
    if not pos_c:
        position[...] = pos
    if not vel_c:
        velocity[...] = vel
    return acc, pot, int(n_steps)


def _sink_levels(st: IntegratorState, sst: SinkIntegratorState, sinks: SinkParticles,
                 sink_params: SinkParams, t_stop: int, eta: float, force_factor: float) -> None:
    """Next level and step end of every sink at the current time (module docstring; with
    sub-cycling only the force criterion with the gas field bounds the block step)."""
    s = sinks.n
    if s == 0:
        sst.level = np.zeros(0, dtype=np.int64)
        sst.t_end = np.zeros(0, dtype=np.int64)
        return
    if sink_params.subcycle:
        dt = acceleration_timesteps(sst.acc_gas, _softening(sinks, sink_params), force_factor)
    else:
        dt = sink_timesteps(sinks.position, sinks.mass, sinks.radius,
                            _softening(sinks, sink_params), accelerations=sst.acceleration,
                            eta=eta, force_factor=force_factor)
    L = st.n_levels
    dt = np.minimum(dt, st.dt_max)
    lev = levels_for(dt, st.dt_max, L)
    t = st.t_int
    # a step starts at a multiple of its own length, and never runs past t_stop
    lev = stepper.refine_levels(lev, t, L, align=True, t_stop=t_stop)
    if np.any(lev > L):
        raise SimulationError(f"no time-step level left for sink ids "
                              f"{[int(i) for i in sinks.ids[lev > L]]}: all {L} levels used",
                              quantity="sink time step",
                              config_keys=("timestep.spare_levels", "sinks.softening_pc"),
                              advice="more spare levels, or a larger sink softening")
    sst.level = lev.astype(np.int64)
    sst.t_end = t + np.left_shift(np.int64(1), (L - sst.level).astype(np.int64))


def _assign_sinks(dst: SinkParticles, src: SinkParticles) -> None:
    for f in fields(SinkParticles):
        setattr(dst, f.name, getattr(src, f.name))


@njit(cache=True)
def _compact_rows(a, keep):
    """Move the rows with ``keep`` to the front of ``a`` (2-D, C order), in order, in place;
    returns their number. Rows before the first removed one do not move."""
    n = keep.shape[0]
    j = 0
    while j < n and keep[j]:
        j += 1
    for i in range(j + 1, n):
        if keep[i]:
            for k in range(a.shape[1]):
                a[j, k] = a[i, k]
            j += 1
    return j


def _compacted(arrays: list, keep: np.ndarray) -> list:
    """The arrays without the rows ``~keep``: compacted in place and returned as views of their
    leading rows (no allocation: a copy of 20 arrays of 30 000 rows cost 6-8 ms per accretion
    event, the in-place move 1.3 ms), or as copies where an array cannot be moved in place (not
    writeable, not C-contiguous, or sharing memory with another one)."""
    m = int(np.count_nonzero(keep))
    # memory ranges of the arrays: overlapping ones are copied, not moved
    spans = sorted((a.__array_interface__["data"][0], a.nbytes, k) for k, a in enumerate(arrays))
    shared = set()
    end, last = -1, -1
    for start, size, k in spans:
        if start < end:
            shared.update((k, last))
        if start + size > end:
            end, last = start + size, k
    out = []
    for k, a in enumerate(arrays):
        if a.flags.writeable and a.flags.c_contiguous and k not in shared:
            _compact_rows(a.reshape(a.shape[0], -1), keep)
            out.append(a[:m])
        else:
            out.append(np.ascontiguousarray(a[keep]))
    return out


def compact(gas: GasParticles, st: IntegratorState, keep: np.ndarray,
            removed: list | None = None) -> None:
    """Remove the gas particles with ``keep == False`` from ``gas`` and from every per-particle
    array of ``st``, in order (one mask for all arrays; the arrays are compacted in place and
    become views of their leading rows, :func:`_compacted`); the kept trees lose them too
    (:func:`cloudsph.integrate.step_tree.remove_particles`: pruned, no rebuild)."""
    n = gas.n
    keep = np.asarray(keep, dtype=bool)
    if keep.shape != (n,):
        raise InputError(f"keep: got shape {keep.shape}; allowed: {(n,)}")
    if keep.all():
        return
    if removed is not None:  # the swallowed gravitating gas, for the field update
        gone = ~keep & (gas.kind == KIND_CLOUD)
        removed.append((gas.position[gone].copy(), gas.mass[gone].copy(),
                        gas.smoothing_length[gone].copy()))
    step_tree.remove_particles(st, keep)  # the kept trees are pruned, not rebuilt
    stepper.eos_rows_removed(keep)  # the EOS values kept for unchanged densities, likewise
    names = [(gas, f.name) for f in fields(GasParticles)]
    for f in fields(IntegratorState):
        if f.name in step_tree.STATE_FIELDS:
            continue
        v = getattr(st, f.name)
        if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == n:
            names.append((st, f.name))
    rk = st.rk2  # RK2 on block steps: the per-particle midpoint state
    if rk is not None and rk.phase.shape[0] == n:
        names += [(rk, "phase"), (rk, "acc_mid"), (rk, "dudt_mid")]
    for (obj, name), a in zip(names, _compacted([getattr(o, k) for o, k in names], keep),
                              strict=True):
        setattr(obj, name, a)


def _group_pressure(gas, st, params, idx):
    """EOS pressure of the particles ``idx`` at the current time (predicted u); elementwise,
    so the same values as the pressure of all particles taken at ``idx``."""
    u = None
    if not eos_mod.is_barotropic(params.eos):
        u = gas.internal_energy[idx] + st.dudt[idx] * ((st.t_int - st.t_begin[idx]) * st.tick)
    pres, _ = eos_mod.pressure_and_sound_speed(gas.density[idx], u, params.eos)
    return np.asarray(pres, dtype=np.float64)


def _predicted_velocities_of(gas, st, idx):
    """(N, 3) array whose rows ``idx`` are :func:`stepper.predicted_velocities` (the same
    arithmetic, element by element) and whose other rows are zero."""
    vel = np.zeros_like(gas.velocity)
    since = (st.t_int - st.t_begin[idx]) * st.tick
    vel[idx] = gas.velocity[idx] + st.acceleration[idx] * since[:, None]
    return vel


def _near_sinks(gas_pos, sinks: SinkParticles, radius_of, period):
    """bool[N]: gas within ``radius_of[s]`` of some sink s (direct distances; sinks are few)."""
    return near_sinks(gas_pos, sinks.position, radius_of, period)


def _too_close(gas_pos, gas_h, sinks: SinkParticles, sink_params: SinkParams, period, idx):
    """bool[len(idx)]: candidates that fail the separation check against existing sinks."""
    bad = np.zeros(idx.size, dtype=bool)
    for k in range(sinks.n):
        d = relative(gas_pos[idx], sinks.position[k], period)
        r = np.sqrt(np.einsum("ij,ij->i", d, d))
        lim = np.maximum(sink_params.min_separation_h * gas_h[idx], sinks.radius[k])
        bad |= r < lim
    return bad


def form_and_accrete(gas: GasParticles, sinks: SinkParticles, st: IntegratorState,
                     sst: SinkIntegratorState, params: HydroParams, sink_params: SinkParams,
                     active: np.ndarray, removed: list | None = None) -> bool:
    """Creation from the active gas, then accretion, then merging of bound sink pairs closer than
    the merge radius, at the current time (module docstring).
    Updates gas, st, sinks and sst in place; returns True when anything changed. ``removed``:
    a list that gets ``(positions, masses, h)`` of the swallowed cloud gas of each compaction."""
    if gas.n == 0:
        return False
    box = params.box
    period = box.period_array() if box.any_periodic else None
    cloud = gas.kind == KIND_CLOUD
    changed = False
    # 1. creation
    act = np.asarray(active, dtype=np.int64)
    act = act[cloud[act] & (gas.density[act] > sink_params.density)]
    if act.size and sinks.n:
        act = act[~_too_close(gas.position, gas.smoothing_length, sinks, sink_params, period, act)]
    if act.size:
        cand = np.zeros(gas.n, dtype=bool)
        cand[act] = True
        vel = stepper.predicted_velocities(gas, st)
        res = form_sinks(gas, sinks, sink_params,
                         pressure=lambda idx: _group_pressure(gas, st, params, idx),
                         acceleration=st.acceleration, potential=st.potential, div_v=None,
                         velocity=vel, eligible=cloud, candidates=cand, box=box, time=st.time,
                         first_failure=True)
        if res.formed:
            n_new = res.sinks.n - sinks.n
            _assign_sinks(sinks, res.sinks)
            sst.level = np.concatenate([sst.level, np.zeros(n_new, dtype=np.int64)])
            sst.t_end = np.concatenate([sst.t_end, np.full(n_new, st.t_int, dtype=np.int64)])
            sst.acceleration = np.concatenate([sst.acceleration, np.zeros((n_new, 3))])
            sst.potential = np.concatenate([sst.potential, np.zeros(n_new)])
            sst.n_formed += n_new
            sst.n_accreted += int(np.count_nonzero(~res.keep))
            compact(gas, st, res.keep, removed)
            cloud = gas.kind == KIND_CLOUD
            changed = True
    # 2. accretion
    if sinks.n and gas.n:
        elig = cloud & _near_sinks(gas.position, sinks, sinks.radius, period)
        if elig.any():
            # only the eligible rows are read by accrete: predict those (not all N)
            vel = _predicted_velocities_of(gas, st, np.flatnonzero(elig))
            res = accrete(gas, sinks, sink_params, velocity=vel, eligible=elig,
                          box=box if box.any_periodic else None)
            if not res.keep.all():
                _assign_sinks(sinks, res.sinks)
                sst.n_accreted += int(np.count_nonzero(~res.keep))
                compact(gas, st, res.keep, removed)
                changed = True
    # 3. merging of bound sink pairs closer than the merge radius
    if sinks.n >= 2 and sink_params.merge_radius_length > 0.0:
        res = merge_sinks(sinks, sink_params.merge_radius_length, _softening(sinks, sink_params),
                          box=box if box.any_periodic else None)
        if res.merged:
            _assign_sinks(sinks, res.sinks)
            keep = res.keep
            sst.level, sst.t_end = sst.level[keep], sst.t_end[keep]
            sst.acceleration, sst.potential = sst.acceleration[keep], sst.potential[keep]
            if sst.acc_gas.shape[0] == keep.shape[0]:
                sst.acc_gas = sst.acc_gas[keep]
            changed = True
    return changed


# ------------------------------------------------------------------------------------------
# public API
# ------------------------------------------------------------------------------------------
def init_sink_state(gas: GasParticles, sinks: SinkParticles, st: IntegratorState,
                    sink_params: SinkParams, t_stop_int: int | None = None,
                    eta: float = ETA_ORBIT, force_factor: float = FORCE_FACTOR
                    ) -> SinkIntegratorState:
    """Accelerations and first levels of the sinks at the current time of ``st``."""
    sst = SinkIntegratorState.empty(sinks.n)
    if sinks.n:
        _set_forces(gas, sinks, sst, sink_params)
    big = np.iinfo(np.int64).max // 4
    _sink_levels(st, sst, sinks, sink_params, big if t_stop_int is None else t_stop_int, eta,
                 force_factor)
    return sst


def init_state(gas: GasParticles, sinks: SinkParticles, params: HydroParams,
               sink_params: SinkParams, gravity: GravityCallback, t_start: float = 0.0,
               eta: float = ETA_ORBIT, force_factor: float = FORCE_FACTOR):
    """:func:`cloudsph.integrate.stepper.init_state` with sinks: the gas feels the sinks present
    at the start. Returns ``(IntegratorState, SinkIntegratorState)``."""
    _check(params, gravity)
    st = stepper.init_state(gas, params, gravity, t_start,
                            extra_sources=extra_sources(sinks, sink_params))
    return st, init_sink_state(gas, sinks, st, sink_params, None, eta, force_factor)


def _check(params: HydroParams, gravity):
    if params.integrator == "rk2" and not params.timestep.block:
        raise NotImplementedPhysicsError(
            "integrator: 'rk2' on global steps with sink particles is not implemented; allowed: "
            "timestep.block = true (RK2 on block steps) or integrator = 'kdk'")
    if gravity is None:
        raise InputError("sinks: got sink particles without self-gravity; allowed: a gravity "
                         "callback (gravity.enabled = true)")


def _update_gas_field(gas, sinks, sst, sink_params, pos_before, p_gas, removed) -> None:
    """The gas field on the sinks after an accretion, from the field before it (sub-cycling).

    What changed: the swallowed particles left the gas, and the sinks that swallowed them moved
    to the centre of mass of sink + gas (:func:`cloudsph.sinks.accretion.merge_into_sink`); the
    masses of the sinks do not enter the field *on* them. So a sink whose position is unchanged
    (bit for bit) gets the field before minus the terms of the swallowed particles (the same
    pair terms, :func:`cloudsph.sinks.gravity.gas_on_sinks`), and only a moved sink is summed
    anew over all the remaining gas: O(N S_moved + K S) instead of O(N S). Exact in exact
    arithmetic; the subtraction rounds differently from a fresh sum (relative differences of
    order 1e-16 |sum of the removed terms| / |a|, tested). The sink-sink part is recomputed (the
    masses and the moved positions changed)."""
    x_gone, m_gone, h_gone = removed
    soft = _softening(sinks, sink_params)
    moved = np.any(sinks.position != pos_before, axis=1)
    a_g = sst.acc_gas.copy()
    p_g = np.asarray(p_gas, dtype=np.float64).copy()
    still = np.flatnonzero(~moved)
    if still.size and x_gone.shape[0]:
        a_r, p_r = gas_on_sinks(sinks.position[still], sinks.mass[still], soft[still],
                                x_gone, m_gone, h_gone)
        a_g[still] -= a_r
        p_g[still] -= p_r
    go = np.flatnonzero(moved)
    if go.size:
        a_m, p_m = gas_forces(gas, _subset_sinks(sinks, go), sink_params)
        a_g[go] = a_m
        p_g[go] = p_m
    a_s, p_s = sink_sink_gravity(sinks.position, sinks.mass, soft)
    sst.acc_gas = a_g
    sst.acceleration, sst.potential = a_s + a_g, p_s + p_g


def _subset_sinks(sinks: SinkParticles, idx) -> SinkParticles:
    """The sinks ``idx`` (position and mass are what the field on them reads)."""
    out = SinkParticles.empty(len(idx))
    out.position[:] = sinks.position[idx]
    out.mass[:] = sinks.mass[idx]
    return out


class SinkExtension(stepper.StepExtension):
    """The sinks as an extension of :func:`cloudsph.integrate.stepper.step` (module docstring):
    next time = the earliest sink step end; drift ``X += (V + A dt/2) dt``; the sinks as extra
    sources of the gas's gravity; after the gas kicks: the sink forces at t' (gas by direct
    summation), the closing sink kick, creation and accretion, and the sinks' next levels."""

    def __init__(self, sinks: SinkParticles, sst: SinkIntegratorState, sink_params: SinkParams,
                 eta: float = ETA_ORBIT, force_factor: float = FORCE_FACTOR):
        self.sinks, self.sst, self.sink_params = sinks, sst, sink_params
        self.eta, self.force_factor = eta, force_factor

    def next_time(self, st):
        return int(self.sst.t_end.min()) if self.sinks.n else None

    def drift(self, st, params, dt):
        sinks, sst = self.sinks, self.sst
        if sinks.n and self.sink_params.subcycle:
            # outer opening kick with the gas field, then the sink-sink sub-steps
            sinks.velocity += sst.acc_gas * (0.5 * dt)
            _, _, k = subcycle_sinks(sinks.position, sinks.velocity, sinks.mass,
                                     _softening(sinks, self.sink_params), dt, self.eta,
                                     self.force_factor)
            sst.n_substeps += k
            if params.box.any_periodic:
                wrap_positions(sinks.position, params.box.lo_array(), params.box.period_array())
        elif sinks.n:
            sinks.position += (sinks.velocity + 0.5 * sst.acceleration * dt) * dt
            if params.box.any_periodic:
                wrap_positions(sinks.position, params.box.lo_array(), params.box.period_array())

    def sources(self):
        return extra_sources(self.sinks, self.sink_params)

    def after_kick(self, gas, st, params, active, dt, t_stop):
        sinks, sst, sp = self.sinks, self.sst, self.sink_params
        p_gas = None
        if sinks.n and sp.subcycle:
            # outer closing kick with the gas field of t' (the inner loop closed its own kicks)
            a_g, p_gas = gas_forces(gas, sinks, sp)
            a_s, p_s = sink_sink_gravity(sinks.position, sinks.mass, _softening(sinks, sp))
            sst.acc_gas = a_g
            sst.acceleration, sst.potential = a_s + a_g, p_s + p_gas
            sinks.velocity += sst.acc_gas * (0.5 * dt)
        elif sinks.n:
            a_new, p_new = sink_forces(gas, sinks, sp)
            sinks.velocity += (sst.acceleration + a_new) * (0.5 * dt)
            sst.acceleration, sst.potential = a_new, p_new
            sst.acc_gas = np.zeros((0, 3))
        n_before = sinks.n
        pos_before = sinks.position.copy()
        removed = [] if p_gas is not None else None
        if form_and_accrete(gas, sinks, st, sst, params, sp, active, removed) and sinks.n:
            if (p_gas is not None and sinks.n == n_before and len(removed) == 1
                    and sp.gas_field_update):
                _update_gas_field(gas, sinks, sst, sp, pos_before, p_gas, removed[0])
            else:
                _set_forces(gas, sinks, sst, sp)
        _sink_levels(st, sst, sinks, sp, t_stop, self.eta, self.force_factor)

    def cut(self, st, t_stop):
        if self.sinks.n:
            self.sst.t_end = np.minimum(self.sst.t_end, t_stop)  # sinks start at st.t_int


def step(gas: GasParticles, sinks: SinkParticles, st: IntegratorState, sst: SinkIntegratorState,
         params: HydroParams, sink_params: SinkParams, t_stop_int: int, gravity: GravityCallback,
         eta: float = ETA_ORBIT, force_factor: float = FORCE_FACTOR) -> None:
    """Advance gas and sinks to the next block time (module docstring), in place."""
    _check(params, gravity)
    _ensure_gas_field(gas, sinks, sst, sink_params)
    stepper.step(gas, st, params, t_stop_int, gravity,
                 SinkExtension(sinks, sst, sink_params, eta, force_factor))


def evolve(gas: GasParticles, sinks: SinkParticles, st: IntegratorState,
           sst: SinkIntegratorState, params: HydroParams, sink_params: SinkParams, t_end: float,
           gravity: GravityCallback, callback=None, max_steps: int | None = None,
           eta: float = ETA_ORBIT, force_factor: float = FORCE_FACTOR) -> int:
    """:func:`cloudsph.integrate.stepper.evolve` with sinks: advance to code time ``t_end``
    (rounded to the tick grid), where gas and sinks are synchronised. ``callback(gas, sinks,
    st, sst)`` after every step; returning True stops early. Returns the number of steps."""
    _check(params, gravity)
    _ensure_gas_field(gas, sinks, sst, sink_params)
    cb = None if callback is None else (lambda g, s: callback(g, sinks, s, sst))
    return stepper.evolve(gas, st, params, t_end, gravity, callback=cb, max_steps=max_steps,
                          extension=SinkExtension(sinks, sst, sink_params, eta, force_factor))


def total_energy(gas: GasParticles, sinks: SinkParticles, st: IntegratorState,
                 sst: SinkIntegratorState) -> float:
    """E = sum_gas m (v^2/2 + u) + sum_sinks M V^2/2 + W of a synchronised state, with
    W = 1/2 sum_gas m phi + 1/2 sum_sinks M Phi (phi of the gas includes the sinks, Phi of the
    sinks includes the gas and the other sinks, so every pair counts once; thesis eq. 3.47 plus
    the sinks)."""
    e = stepper.total_energy(gas, st)
    e += float(np.sum(sinks.mass * (0.5 * np.einsum("ij,ij->i", sinks.velocity, sinks.velocity)
                                    + 0.5 * sst.potential)))
    return e
