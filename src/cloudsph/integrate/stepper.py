"""Time integration: kick-drift-kick leapfrog (default) or the thesis's RK2, global or block steps.

State
-----
All integrator state lives in :class:`IntegratorState` (arrays and integers only) plus the
:class:`~cloudsph.state.GasParticles` arrays, so a checkpoint of both restarts bitwise. Time is an
integer number of ticks, tick = dt_max / 2^n_levels (thesis §3.4.2: integer time steps). Every
particle i has its current step [t_begin_i, t_end_i] (ticks) and level_i; between steps

* ``gas.position`` is the position at the current time ``state.t_int`` (all particles drifted),
* ``gas.velocity`` / ``gas.internal_energy`` are v_i, u_i at t_begin_i (synchronised values),
* ``state.acceleration`` / ``state.dudt`` are a_i, du_i/dt at t_begin_i,
* ``gas.density`` / ``gas.smoothing_length`` from the last density evaluation of i.

Leapfrog (KDK = velocity Verlet) on block steps, Delta_i = (t_end_i - t_begin_i) tick::

    drift (all):       x_i += (v_i + a_i Delta_i / 2) dt           (half-step velocity)
    predict (all):     v~_i = v_i + a_i (t - t_begin_i),  u~_i = u_i + du_i (t - t_begin_i)
    forces (active):   a_i', du_i' at t = t_end_i from (x, v~, u~)
    kick (active):     v_i += (a_i + a_i') Delta_i / 2,  u_i += (du_i + du_i') Delta_i / 2

which for a single level is exactly x_{n+1} = x_n + v_n dt + a_n dt^2/2, v_{n+1} = v_n +
(a_n + a_{n+1}) dt / 2. Only active particles get new densities and forces; inactive neighbours
enter with predicted v~, u~ and their last density.

RK2 (thesis §3.4.2, ``integrator="rk2"``, global steps): eqs. 3.51-3.55 are garbled as
printed (eq. 3.51 "v^{n-1} = v^{n-1}/2" and the two "half steps" of 3.52-3.55 which each advance
by a full dt). The scheme they describe, with one real step = two integer half steps and forces
recomputed at the half step, is the explicit midpoint method, which we implement::

    x_{n+1/2} = x_n + v_n dt/2,   v_{n+1/2} = v_n + a_n dt/2          (first half step)
    a_{n+1/2} = a(x_{n+1/2}, v_{n+1/2})                                (forces recomputed)
    x_{n+1} = x_n + v_{n+1/2} dt,  v_{n+1} = v_n + a_{n+1/2} dt        (second half step)

(two force evaluations per step; u is advanced like v).

RK2 on block steps (``integrator="rk2"`` with ``timestep.block``; thesis §3.4.3 uses RK2 with
the block hierarchy): every particle is evaluated at the midpoint t_begin + Delta_i/2 and at
the end of its own step (two force evaluations per step, the midpoint a block time of the next
finer level, so Delta_i >= 2 ticks). Between them every position follows the quadratic path

    x_i(t) = x_i + v_i s + a_i s^2 / 2,        s = t - t_begin_i     (:func:`drift_quadratic`)

which at s = Delta_i is the midpoint method's x_{n+1} = x_n + v_{n+1/2} Delta, and at the midpoint
differs from its predictor x_n + v_n Delta/2 by a_n Delta^2/8 (a second-order change: the scheme
stays second order). Midpoint (active "mids"): a_{n+1/2}, du_{n+1/2} from x(t_mid) and the
predicted v~, u~ (eqs. 3.52-3.53 as corrected). End ("ends"): v_{n+1} = v_n + a_{n+1/2} Delta,
u_{n+1} = u_n + du_{n+1/2} Delta (eq. 3.55), then a_{n+1} at the end for the next step's path and
new levels. A particle is never woken mid-step (the limiter bounds new levels only), and steps
are cut at an end time only while their midpoint is ahead and on the grid. Convergence:
tests/test_integrate_rk2_block.py (second order on a block hierarchy; with SPH pressure forces
the measured order on mixed levels is lower, ~1.3, than on one level, ~1.9, because the
densities and h of inactive neighbours are those of their last evaluation). The block RK2 takes
the same :class:`StepExtension` as :func:`step` (sinks: :mod:`cloudsph.integrate.sink_step`): the
block time is bounded by the extension's next time, its bodies drift after the gas and are extra
sources of every evaluation, and its post-kick hook runs after the ending steps' correctors and
new levels with the midpoints and ends as the active set (tests/test_integrate_rk2_sinks.py).

Gravity: an optional callback ``gravity(positions, masses, h, active_mask) -> (acc, pot)`` over
the self-gravitating particles only (``kind == KIND_CLOUD``; ICM particles neither feel nor
exert gravity, thesis §4.1.2). Its accelerations are added to the hydro ones.

One step, with extension points
-------------------------------
:func:`step` is the only block-step integrator. One evaluation of the right-hand sides
(:func:`derivatives`) returns a :class:`Derivatives` record (accelerations, du/dt, the
time-step inputs, the tree and its h_max). Other bodies plug in through a
:class:`StepExtension` (the sinks of :mod:`cloudsph.integrate.sink_step`):

* ``next_time(st)``: the earliest block time the extension needs (its own steps), so the block
  time is ``min(min_i t_end_i, next_time)``;
* ``drift(st, params, dt)``: advance its bodies to the new block time (after the gas drift);
* ``sources()``: extra gravitating point masses (positions, masses, softening h) at the new
  time, handed to the gravity callback as ``extra_sources``;
* ``after_kick(gas, st, params, active, dt, t_stop)``: the post-kick hook, after the closing
  kicks and new levels of the active gas (sink kick, creation, accretion, sink levels);
* ``cut(st, t_stop)``: its steps cut to end at ``t_stop`` (:func:`evolve`).

A block time with no active gas (only the extension's bodies are due, e.g. sinks on finer steps
than every gas particle) evaluates no gas derivatives: no tree, no density, no forces; the gas
is only drifted (one fused pass, :func:`drift_positions`) so that the state invariants above hold.

Drift is eager: every particle's position is current after each step (the invariant above). A lazy
drift (inactive positions predicted on demand) would save one fused O(N) pass per step but every
neighbour, tree-refresh and gravity kernel would then have to predict the positions it reads; the
refreshed trees need all current positions anyway. The trees are kept across sub-steps and
refreshed from the drifted positions (:mod:`cloudsph.integrate.step_tree`: the rebuild criterion,
and the fields ``tree_positions``, ``tree_work``, ``tree_age``, ``tree_gone_*`` that make
restarts bitwise; particles removed by accretion are pruned from the kept trees); with
every particle self-gravitating the hydro tree is derived from the gravity tree (one tree per
step), and the positions are copied into its order once per step for all passes. The C
allocator keeps the step's work arrays between steps instead of handing their pages back
(:mod:`cloudsph.integrate.allocator`: page faults were a third of a small sub-step's cost).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np
from numba import njit

from cloudsph.boundaries import Box, check_support, wrap_positions
from cloudsph.errors import InputError, NotImplementedPhysicsError, SimulationError
from cloudsph.integrate import step_tree
from cloudsph.integrate.allocator import tune_allocator
from cloudsph.integrate.timestep import (
    TimestepParams,
    levels_for,
    neighbour_limiter,
    particle_timesteps,
)
from cloudsph.sph import eos as eos_mod
from cloudsph.sph.density import DensityParams, DensityResult, compute_density
from cloudsph.sph.forces import ForceParams, balsara_factors, compute_forces
from cloudsph.sph.viscosity import mm97_update
from cloudsph.sph.volume_compensation import compensate_density
from cloudsph.state import KIND_CLOUD, GasParticles
from cloudsph.tree.neighbours import take
from cloudsph.tree.octree import Octree, build_octree, node_max

INTEGRATORS = ("kdk", "rk2")

GravityCallback = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                           tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class HydroParams:
    """Everything the hydro engine needs besides the particles.

    eos : :class:`cloudsph.sph.eos.EOSParams`
    density, forces, timestep : see their modules
    integrator : ``"kdk"`` (leapfrog, default) or ``"rk2"`` (thesis midpoint RK2, global or
        block steps)
    box : :class:`cloudsph.boundaries.Box` (open by default)
    leaf_size : octree leaf size (32: fastest neighbour walks in the benchmark)
    tree_rebuild_work, tree_rebuild_move, tree_max_age : when the kept trees of the step are
        rebuilt rather than refreshed (:mod:`cloudsph.integrate.step_tree`): after more than
        ``tree_rebuild_work`` N active-particle evaluations since the last rebuild (0: rebuild
        at every step), when a particle has moved more than ``tree_rebuild_move`` h since then,
        or after ``tree_max_age`` steps
    free_surface : volume compensation (thesis eqs. 3.12-3.16) when given: a callback
        ``gas -> FreeSurface`` with the free-surface spheres at the current positions; the
        density of active members within 2h of their sphere's surface is divided by W*
        (:mod:`cloudsph.sph.volume_compensation`). None (default): off
    """

    eos: eos_mod.EOSParams
    density: DensityParams = field(default_factory=DensityParams)
    forces: ForceParams = field(default_factory=ForceParams)
    timestep: TimestepParams = field(default_factory=TimestepParams)
    integrator: str = "kdk"
    box: Box = field(default_factory=Box)
    leaf_size: int = 32
    free_surface: Callable | None = None
    tree_rebuild_work: float = 0.1
    tree_rebuild_move: float = 0.5
    tree_max_age: int = 64

    def __post_init__(self):
        if self.integrator not in INTEGRATORS:
            raise InputError(f"integrator: got {self.integrator!r}; "
                             f"allowed: {', '.join(INTEGRATORS)}")
        if not (1 <= int(self.leaf_size) <= 64):
            raise InputError(f"leaf_size: got {self.leaf_size}; allowed: 1..64")
        if not (0.0 <= float(self.tree_rebuild_work) <= 1.0):
            raise InputError(f"tree_rebuild_work: got {self.tree_rebuild_work}; allowed: 0..1 "
                             "(fraction of N; 0 = rebuild the tree at every step)")
        if not float(self.tree_rebuild_move) > 0.0:
            raise InputError(f"tree_rebuild_move: got {self.tree_rebuild_move}; allowed: > 0 "
                             "(displacement in units of h)")
        if int(self.tree_max_age) < 1:
            raise InputError(f"tree_max_age: got {self.tree_max_age}; allowed: integer >= 1")


@dataclass
class RK2BlockState:
    """Per-particle state of RK2 on block steps: ``phase`` 0 before / 1 after the midpoint
    evaluation of the current step, and the midpoint derivatives a_{n+1/2}, du_{n+1/2}."""

    phase: np.ndarray  # int64[N]
    acc_mid: np.ndarray  # (N, 3)
    dudt_mid: np.ndarray  # (N,)

    @classmethod
    def zeros(cls, n: int) -> RK2BlockState:
        return cls(np.zeros(n, dtype=np.int64), np.zeros((n, 3)), np.zeros(n))

    def copy(self) -> RK2BlockState:
        return RK2BlockState(self.phase.copy(), self.acc_mid.copy(), self.dudt_mid.copy())


@dataclass
class IntegratorState:
    """Complete integrator state (arrays and integers; checkpoint it with the gas particles)."""

    t_int: int
    tick: float
    n_levels: int
    level: np.ndarray  # int64[N]
    t_begin: np.ndarray  # int64[N]
    t_end: np.ndarray  # int64[N]
    acceleration: np.ndarray  # (N, 3) total acceleration at t_begin
    dudt: np.ndarray  # (N,)
    potential: np.ndarray  # (N,) gravitational potential per unit mass (0 without gravity)
    omega: np.ndarray  # (N,) grad-h Omega (1 for hybrid)
    div_v: np.ndarray  # (N,)
    curl_v: np.ndarray  # (N,)
    alpha: np.ndarray  # (N,) viscosity alpha per particle (MM97; constant otherwise)
    max_mu: np.ndarray  # (N,)
    n_steps: int = 0  # number of (sub)steps taken
    n_force_evals: int = 0  # particle force evaluations (sum of active counts)
    # the kept trees (:mod:`cloudsph.integrate.step_tree`): positions at the last rebuild (none:
    # (0, 3)), active evaluations and steps since then
    tree_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    tree_work: int = 0
    tree_age: int = 0
    # particles removed since the rebuild (sink accretion): their numbers in the rebuild's order
    # and their positions then (the kept trees are pruned, :func:`step_tree.remove_particles`)
    tree_gone_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    tree_gone_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    # RK2 on block steps only (module docstring); None for the leapfrog
    rk2: RK2BlockState | None = None

    @property
    def time(self) -> float:
        return self.t_int * self.tick

    @property
    def dt_max(self) -> float:
        return self.tick * 2**self.n_levels

    def copy(self) -> IntegratorState:
        kw = {}
        for f in fields(self):
            v = getattr(self, f.name)
            kw[f.name] = v.copy() if isinstance(v, (np.ndarray, RK2BlockState)) else v
        return IntegratorState(**kw)

    def arrays(self) -> dict:
        """All fields as a dict of numpy arrays / Python scalars (for checkpoints)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


# ------------------------------------------------------------------------------------------
# derivatives
# ------------------------------------------------------------------------------------------
def _eos(params: HydroParams, rho, u):
    p, c = eos_mod.pressure_and_sound_speed(rho, u if not eos_mod.is_barotropic(params.eos)
                                            else None, params.eos)
    # the momentum equation's pressure (EOS-mod: less its uniform rho -> 0 floor, see sph/eos.py)
    p = eos_mod.force_pressure(p, params.eos)
    return np.ascontiguousarray(p), np.ascontiguousarray(c)


_EOS_LOCAL = threading.local()


def _eos_cache() -> dict:
    """The last barotropic evaluation of :func:`_eos_all` in this thread: {"eos", "rho", "p",
    "c"}. One per thread, so runs stepped in two threads of one process never share it."""
    cache = getattr(_EOS_LOCAL, "cache", None)
    if cache is None:
        cache = _EOS_LOCAL.cache = {}
    return cache


def _eos_all(params: HydroParams, rho, u):
    """:func:`_eos` of all particles. For a barotropic EOS (P and c functions of rho alone,
    evaluated element by element) only the rows whose density differs from the previous call's
    (same EOS parameters, same length) are evaluated anew and the others reused: the same values
    as evaluating all (a step with few active particles changes few densities)."""
    if not eos_mod.is_barotropic(params.eos):
        return _eos(params, rho, u)
    last = _eos_cache()
    old = last.get("rho")
    if old is None or last["eos"] is not params.eos or old.shape != rho.shape:
        p, c = _eos(params, rho, u)
        last.update(eos=params.eos, rho=np.array(rho, dtype=np.float64), p=p.copy(), c=c.copy())
        return p, c
    changed = np.flatnonzero(rho != old)
    if changed.size:
        pc, cc = _eos(params, rho[changed], None)
        last["p"][changed] = pc
        last["c"][changed] = cc
        old[changed] = rho[changed]
    return last["p"].copy(), last["c"].copy()


def eos_rows_removed(keep) -> None:
    """Particles with ``keep == False`` left the gas (sink accretion): the kept EOS values of
    :func:`_eos_all` lose the same rows, so the next call still reuses the others."""
    cache = _eos_cache()
    old = cache.get("rho")
    if old is not None and old.shape == keep.shape:
        for k in ("rho", "p", "c"):
            cache[k] = cache[k][keep]


@dataclass
class Derivatives:
    """Right-hand sides of one evaluation (:func:`derivatives`); only the rows of the active
    particles are new.

    acceleration : (N, 3) hydro (eq. 3.40 with viscosity, eq. 3.41) plus self-gravity
        (§3.2, with the extra sources) of the active particles
    dudt : (N,) du/dt (eq. 3.43); max_mu, max_vrel : (N,) inputs of the viscous and Courant
        time-step criteria (eqs. 3.48-3.49); sound_speed : (N,) c_i from the EOS; max_vsig :
        (N,) max_j v_sig,ij (the signal-velocity criterion, :mod:`.timestep`)
    tree : the octree of this evaluation; hmax : (M,) max h per node (the limiter reuses both)
    sorted_positions : the positions in the tree's order at the evaluation (the limiter reuses
        them while the positions are unchanged, i.e. in the same step)
    """

    acceleration: np.ndarray
    dudt: np.ndarray
    max_mu: np.ndarray
    max_vrel: np.ndarray
    sound_speed: np.ndarray
    tree: Octree
    hmax: np.ndarray
    sorted_positions: np.ndarray | None = None
    max_vsig: np.ndarray | None = None


def derivatives(gas: GasParticles, st: IntegratorState, params: HydroParams, active, vpred,
                upred, gravity: GravityCallback | None, extra_sources=None) -> Derivatives:
    """Densities, then accelerations and du/dt of the ``active`` particles at the current
    positions. Updates gas.smoothing_length/density and st.omega/div_v/curl_v/potential in
    place. ``extra_sources`` (positions, masses, softening lengths of other bodies, e.g. sinks)
    is passed on to the gravity callback as a keyword when given."""
    pos = gas.position
    n = gas.n
    period = params.box.period_array()
    tree, spos, entry, fresh, gtree = _step_tree(gas, st, params, len(active), gravity)
    dres = DensityResult(gas.smoothing_length, gas.density, st.omega, st.div_v, st.curl_v,
                         np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64))
    lo = params.box.lo_array()
    compute_density(pos, vpred, gas.mass, gas.smoothing_length, tree, period, params.density,
                    active=active, out=dres, lo=lo,
                    velocity_derivatives=(params.forces.viscosity.balsara
                                          or params.forces.viscosity.switch == "mm97"),
                    sorted_positions=spos)
    if params.free_surface is not None:
        compensate_density(pos, gas.density, gas.smoothing_length, active, params.free_surface(gas))
    if params.density.scheme == "gradh" and np.any(dres.status[active] == 1):
        bad = active[dres.status[active] == 1]
        raise SimulationError(f"smoothing length: the grad-h iteration did not converge for "
                              f"{bad.size} particles", quantity="smoothing_length", particles=bad,
                              config_keys=("sph.smoothing", "sph.grad_h_eta"),
                              advice="the hybrid scheme fixes N_neib exactly and always converges")
    check_support(gas.smoothing_length, params.box)
    p, c = _eos_all(params, gas.density, upred)
    hmax = node_max(tree, gas.smoothing_length)
    fp = params.forces
    bal = (balsara_factors(st.div_v, st.curl_v, c, gas.smoothing_length)
           if fp.viscosity.balsara else None)
    alpha = st.alpha if fp.viscosity.switch == "mm97" else None
    fres = compute_forces(pos, vpred, gas.mass, gas.smoothing_length, gas.density, st.omega, p, c,
                          upred, tree, hmax, period, params.density.scheme, fp, active=active,
                          alpha=alpha, balsara=bal, lo=lo, sorted_positions=spos,
                          signal_velocity=params.timestep.criterion == "signal_velocity")
    acc = fres.acceleration
    if gravity is not None:
        _add_gravity(gas, st, active, acc, gravity, extra_sources, entry, fresh, gtree,
                     spos if gtree is not None else None)
    st.n_force_evals += int(len(active))
    return Derivatives(acc, fres.dudt, fres.max_mu, fres.max_vrel, c, tree, hmax,
                       sorted_positions=spos, max_vsig=fres.max_vsig)


def _step_tree(gas, st, params, n_active, gravity=None):
    """The hydro octree of this evaluation: rebuilt, or kept and refreshed
    (:mod:`cloudsph.integrate.step_tree`). Returns (tree, the positions in tree order, cache
    entry or None, rebuilt, the gravity tree or None); the tree-ordered positions are gathered
    once and shared by the refresh, the density, force and limiter passes and, when every
    particle gravitates and the solver builds its tree with ``build_tree``, by the gravity
    solver: the hydro tree is then derived from the kept gravity tree
    (:func:`~cloudsph.integrate.step_tree.shared_trees`, one tree refreshed per step)."""
    pos = gas.position
    if params.tree_rebuild_work <= 0.0:
        tree = build_octree(pos, params.leaf_size)
        return tree, take(pos, tree.order), None, True, None
    rebuild = step_tree.needs_rebuild(st, params, pos, gas.smoothing_length, n_active)
    entry = step_tree.step_trees(st, params, pos, gas.smoothing_length, n_active, rebuild)
    build = getattr(gravity, "build_tree", None) if gravity is not None else None
    if build is not None and bool(np.all(gas.kind == KIND_CLOUD)):
        shared = step_tree.shared_trees(entry, st.tree_positions, pos, build, params.leaf_size,
                                        rebuild)
        if shared is not None:
            tree, spos, gtree = shared
            return tree, spos, entry, rebuild, gtree
    tree, spos = step_tree.hydro_tree(entry, st.tree_positions, pos, params.leaf_size, rebuild)
    return tree, spos, entry, rebuild, None


def _add_gravity(gas, st, active, acc, gravity, extra_sources, entry=None, fresh=True,
                 gtree=None, gtree_positions=None):
    """Self-gravity of the cloud particles (ICM: none, thesis §4.1.2) added to ``acc``; the
    potential of the active ones stored in ``st.potential``. A callback with a ``build_tree``
    attribute (the engine's) gets the kept gravity tree of the step (``tree=``;
    :mod:`cloudsph.integrate.step_tree`), with the extra sources summed directly, and the
    positions in that tree's order (``sorted_positions=``, gathered once per step by the
    stepper; ``gtree_positions`` for the step's shared tree ``gtree``)."""
    n = gas.n
    cloud = gas.kind == KIND_CLOUD
    idx = np.nonzero(cloud)[0]
    if idx.size == 0:
        return
    amask = np.zeros(n, dtype=bool)
    amask[active] = True
    pos = gas.position
    if idx.size == n:  # no ICM: the arrays themselves
        args = (np.ascontiguousarray(pos), np.ascontiguousarray(gas.mass),
                np.ascontiguousarray(gas.smoothing_length), amask)
    else:
        args = (np.ascontiguousarray(pos[idx]), np.ascontiguousarray(gas.mass[idx]),
                np.ascontiguousarray(gas.smoothing_length[idx]), np.ascontiguousarray(amask[idx]))
    build = getattr(gravity, "build_tree", None)
    kw = {} if extra_sources is None else {"extra_sources": extra_sources}
    if gtree is not None:  # the step's shared tree (all particles gravitate), refreshed
        kw["tree"], kw["sorted_positions"] = gtree, gtree_positions
    elif build is not None and entry is not None:
        # the kept gravity tree over the cloud particles; extra sources (sinks) are then summed
        # directly by the solver (gravity.accelerations)
        kw["tree"], kw["sorted_positions"] = step_tree.kept_tree(entry, ("gravity-cloud", build),
                                         lambda: np.ascontiguousarray(st.tree_positions[idx]),
                                         args[0], build, fresh)
    if getattr(gravity, "uses_old_accelerations", False) and st.n_force_evals > 0:
        # a relative opening criterion: the accelerations at the targets' step starts (GADGET-2);
        # before the first evaluation (init_state) there are none: the solver does a theta pass
        kw["old_accelerations"] = (st.acceleration if idx.size == n
                                   else np.ascontiguousarray(st.acceleration[idx]))
    ga, gp = gravity(*args, **kw)
    sel = amask[idx]
    acc[idx[sel]] += ga[sel]
    st.potential[idx[sel]] = gp[sel]


def _timesteps(gas, st, params, active, d: Derivatives, vel):
    """Particle time steps of the active particles (eqs. 3.48-3.50, :mod:`.timestep`)."""
    acc, max_mu, max_vrel, c = d.acceleration, d.max_mu, d.max_vrel, d.sound_speed
    vp = params.forces.viscosity
    if vp.switch == "mm97":
        alpha = st.alpha[active]
        beta = alpha * (vp.beta / vp.alpha if vp.alpha > 0 else 2.0)
    else:
        alpha, beta = vp.alpha, vp.beta
    vsig = None if d.max_vsig is None else d.max_vsig[active]
    return particle_timesteps(gas.smoothing_length[active], c[active], vel[active], acc[active],
                              max_mu[active], max_vrel[active], alpha, beta, params.timestep,
                              max_vsig=vsig)


def refine_levels(levels, t, n_levels, *, align=False, t_stop=None):
    """The coarsest levels >= ``levels`` (int64) whose steps, starting at tick ``t``, start on a
    multiple of their own length (``align``) and, while t < ``t_stop``, end no later than it.
    Both properties are kept by any finer level, so one upward pass finds them."""
    for _ in range(n_levels + 1):
        step = np.left_shift(np.int64(1), (n_levels - levels).astype(np.int64))
        bad = np.zeros(levels.shape, dtype=np.bool_)
        if align:
            bad |= t % step != 0
        if t_stop is not None and t < t_stop:
            bad |= t + step > t_stop
        if not bad.any():
            break
        levels = np.where(bad, levels + 1, levels)
    return levels


def _new_levels(st, params, active, dt, t_stop, tree, hmax, pos, h, initial=False, spos=None):
    """Levels (and t_begin/t_end) of the active particles for their next step (``spos``: the
    positions in tree order, when the caller has them)."""
    tp = params.timestep
    L = st.n_levels
    dt_max = st.dt_max
    try:
        tent_act = levels_for(dt, dt_max, L)
    except SimulationError as exc:  # indices of the active subset -> indices of the gas
        exc.particles = tuple(int(i) for i in active[list(exc.particles)])
        raise
    t = st.t_int
    if not initial:
        old = st.level[active]
        # coarser by at most one level at a time
        tent_act = np.maximum(tent_act, old - 1)
    # a step starts only at a multiple of its own length: coarser where t is a multiple of the
    # coarser step, and finer where t is not a multiple of the current one (after a step that
    # was cut to end at an output time off the power-of-two grid)
    tent_act = refine_levels(tent_act, t, L, align=True)
    required = None
    if tp.block and tp.neighbour_limiter:
        tent = st.level.copy()
        tent[active] = tent_act
    if tp.block and tp.neighbour_limiter and int(tent.max() - tent.min()) > tp.limiter_levels:
        # (when all levels lie within limiter_levels of each other the limiter is a no-op)
        mode = 0 if params.density.scheme == "hybrid" else 1
        for _ in range(L + 1 if initial else 1):
            final, required = neighbour_limiter(tree, pos, h, hmax, params.box.period_array(),
                                                mode, active, tent, st.level,
                                                int(tp.limiter_levels),
                                                lo=params.box.lo_array(), sorted_positions=spos)
            if initial:
                # at the start everybody is active: iterate until the limiter holds everywhere
                if np.array_equal(final[active], tent[active]):
                    break
                tent[active] = final[active]
        tent_act = final[active]
    if not tp.block:
        tent_act = np.full_like(tent_act, int(tent_act.max()))
    # never step past t_stop (at t_stop itself the next evolve() call cuts the steps)
    tent_act = refine_levels(tent_act, t, L, t_stop=t_stop)
    if np.any(tent_act > L):
        raise SimulationError(f"no time-step level left: all {L} levels used (a particle needs a "
                              "step below the finest level)", quantity="time step",
                              particles=active[tent_act > L],
                              config_keys=("timestep.spare_levels", "timestep.dt_max_myr"),
                              advice="more spare levels")
    st.level[active] = tent_act
    st.t_begin[active] = t
    st.t_end[active] = t + np.left_shift(np.int64(1), (L - tent_act).astype(np.int64))
    return required


def _shorten(gas, st, idx, new_end):
    """Cut the current steps of particles ``idx`` to end at ``new_end`` (ticks), correcting the
    position as if the shorter step had been drifted with its own half-step velocity."""
    if idx.size == 0:
        return
    t = st.t_int
    tb = st.t_begin[idx]
    old_len = st.t_end[idx] - tb
    new_len = new_end - tb
    corr = 0.5 * (new_len - old_len) * st.tick * (t - tb) * st.tick
    gas.position[idx] += st.acceleration[idx] * corr[:, None]
    st.t_end[idx] = new_end


def _wake(gas, st, params, required):
    """Wake inactive particles whose neighbours now sit more than limiter_levels finer."""
    if required is None:
        return
    L = st.n_levels
    t = st.t_int
    idx = np.nonzero(required > st.level)[0]
    idx = idx[st.t_end[idx] > t]
    if idx.size == 0:
        return
    lev = required[idx]
    step = np.left_shift(np.int64(1), (L - lev).astype(np.int64))
    new_end = (t // step + 1) * step
    # every woken particle takes the required level; its step is cut only if it would end
    # later than a step of that level started now
    st.level[idx] = lev
    keep = new_end < st.t_end[idx]
    _shorten(gas, st, idx[keep], new_end[keep])
    if params.box.any_periodic:
        wrap_positions(gas.position, params.box.lo_array(), params.box.period_array())


# ------------------------------------------------------------------------------------------
# public API
# ------------------------------------------------------------------------------------------
def init_state(gas: GasParticles, params: HydroParams, gravity: GravityCallback | None = None,
               t_start: float = 0.0, extra_sources=None) -> IntegratorState:
    """Compute densities and forces of all particles and assign their first steps.

    ``gas.smoothing_length`` is used as the initial guess (<= 0: guessed from the tree).
    ``t_start`` (code time) is rounded to the tick grid. ``extra_sources``: sinks present at the
    start, as (positions, masses, softening lengths) for the gravity callback (see
    :mod:`cloudsph.integrate.sink_step`).
    """
    if gas.n < 1:
        raise InputError("gas: got 0 particles; allowed: at least one")
    tune_allocator()
    if params.box.any_periodic:
        wrap_positions(gas.position, params.box.lo_array(), params.box.period_array())
    n = gas.n
    tp = params.timestep
    vp = params.forces.viscosity
    alpha0 = vp.alpha if vp.switch == "none" else min(max(vp.alpha, vp.alpha_min), vp.alpha_max)
    st = IntegratorState(
        t_int=0, tick=1.0, n_levels=0, level=np.zeros(n, dtype=np.int64),
        t_begin=np.zeros(n, dtype=np.int64), t_end=np.zeros(n, dtype=np.int64),
        acceleration=np.zeros((n, 3)), dudt=np.zeros(n), potential=np.zeros(n),
        omega=np.ones(n), div_v=np.zeros(n), curl_v=np.zeros(n), alpha=np.full(n, alpha0),
        max_mu=np.zeros(n))
    active = np.arange(n, dtype=np.int64)
    d = derivatives(gas, st, params, active, gas.velocity, gas.internal_energy, gravity,
                    extra_sources)
    st.acceleration[:] = d.acceleration
    st.dudt[:] = d.dudt if not eos_mod.is_barotropic(params.eos) else 0.0
    st.max_mu[:] = d.max_mu
    dt = _timesteps(gas, st, params, active, d, gas.velocity)
    if not np.all(dt > 0):
        raise SimulationError("time step: a non-positive or NaN particle step at the start "
                              "(check masses, energies and the EOS)", quantity="time step",
                              particles=np.nonzero(~(dt > 0))[0])
    dt_max = tp.dt_max if tp.dt_max is not None else 2.0 ** np.ceil(np.log2(np.max(dt)))
    needed = max(int(np.ceil(np.log2(dt_max / np.min(dt)) - 1e-12)), 0)
    st.n_levels = needed + int(tp.spare_levels)
    if st.n_levels > 50:
        raise InputError(f"timestep.spare_levels: got {tp.spare_levels} with {needed} levels "
                         "needed at start; allowed: at most 50 levels in all")
    st.tick = float(dt_max) / 2**st.n_levels
    st.t_int = int(round(t_start / st.tick))
    big = np.iinfo(np.int64).max // 4
    _new_levels(st, params, active, dt, big, d.tree, d.hmax, gas.position, gas.smoothing_length,
                initial=True, spos=d.sorted_positions)
    return st


class StepExtension:
    """Extension points of :func:`step` (module docstring); this base class adds nothing, so
    ``step(..., extension=StepExtension())`` is the plain gas step. Subclasses override what
    they need (:class:`cloudsph.integrate.sink_step.SinkExtension`)."""

    def next_time(self, st: IntegratorState) -> int | None:
        """Earliest block time (ticks) the extension's bodies need, or None."""
        return None

    def drift(self, st: IntegratorState, params: HydroParams, dt: float) -> None:
        """Advance the extension's bodies by ``dt`` (code time) to the new block time."""

    def sources(self):
        """Extra gravitating sources ``(positions, masses, h)`` at the current time, or None."""
        return None

    def after_kick(self, gas: GasParticles, st: IntegratorState, params: HydroParams,
                   active: np.ndarray, dt: float, t_stop: int) -> None:
        """Post-kick hook at the new block time (after the gas kicks, levels and wake-ups)."""

    def cut(self, st: IntegratorState, t_stop: int) -> None:
        """Cut the extension's steps to end no later than ``t_stop`` (ticks)."""


_NO_TIME = np.iinfo(np.int64).max // 4


@njit(cache=True)
def drift_positions(pos, vel, acc, t_begin, t_end, tick, dt):
    """x_i += (v_i + a_i Delta_i / 2) dt with Delta_i = (t_end_i - t_begin_i) tick: the KDK drift
    of every particle with its half-step velocity (module docstring), in one pass and in place
    (the same floating-point operations, in the same order, as the array expression)."""
    for i in range(pos.shape[0]):
        span = (t_end[i] - t_begin[i]) * tick
        for k in range(3):
            pos[i, k] += (vel[i, k] + 0.5 * acc[i, k] * span) * dt


@njit(cache=True)
def predict(vel, acc, u, dudt, t_begin, t, tick, with_u):
    """v~_i = v_i + a_i (t - t_begin_i), u~_i = u_i + du_i (t - t_begin_i) (the KDK prediction,
    module docstring) for every particle in one pass; u~ is a zero-length array unless
    ``with_u`` (same operations, in the same order, as the array expressions)."""
    n = vel.shape[0]
    vp = np.empty((n, 3))
    up = np.empty(n if with_u else 0)
    for i in range(n):
        since = (t - t_begin[i]) * tick
        for k in range(3):
            vp[i, k] = vel[i, k] + acc[i, k] * since
        if with_u:
            up[i] = u[i] + dudt[i] * since
    return vp, up


def _next_block_time(gas, st, extension, t_gas=None):
    """The earliest of the gas's next block time (``t_gas``; None: min t_end_i) and the
    extension's next time."""
    if t_gas is None:
        t_gas = int(st.t_end.min()) if gas.n else _NO_TIME
    t_ext = extension.next_time(st) if extension is not None else None
    t_next = t_gas if t_ext is None else min(t_gas, int(t_ext))
    if t_next == _NO_TIME:
        raise InputError("step: got no gas particles and no other bodies; allowed: at least one "
                         "particle")
    return t_next


def step(gas: GasParticles, st: IntegratorState, params: HydroParams, t_stop_int: int,
         gravity: GravityCallback | None = None, extension: StepExtension | None = None) -> None:
    """Advance to the next block time (the earliest t_end_i, or the extension's next time),
    updating gas, st (and through ``extension`` its bodies) in place: drift all, derivatives and
    closing kick of the active gas, new levels, limiter wake-ups, then the post-kick hook."""
    tune_allocator()  # once per process: the step's work arrays reused, not re-faulted
    if params.integrator == "rk2":
        if params.timestep.block:
            _step_rk2_block(gas, st, params, t_stop_int, gravity, extension)
        elif extension is not None:
            raise NotImplementedPhysicsError(
                "integrator: 'rk2' on global steps with extra bodies (sinks) is not "
                "implemented; allowed: timestep.block = true (RK2 on block steps) or "
                "integrator = 'kdk'")
        else:
            _step_rk2(gas, st, params, t_stop_int, gravity)
        return
    tick = st.tick
    barotropic = eos_mod.is_barotropic(params.eos)
    t_next = _next_block_time(gas, st, extension)
    if t_next > t_stop_int:
        raise InputError(f"t_stop: got {t_stop_int} ticks before the next block time {t_next}")
    # drift everybody with its half-step velocity
    dt = (t_next - st.t_int) * tick
    drift_positions(gas.position, gas.velocity, st.acceleration, st.t_begin, st.t_end, tick, dt)
    if extension is not None:
        extension.drift(st, params, dt)
    if params.box.any_periodic:
        wrap_positions(gas.position, params.box.lo_array(), params.box.period_array())
    st.t_int = t_next
    active = np.nonzero(st.t_end == t_next)[0].astype(np.int64)
    if active.size:
        _advance_active(gas, st, params, active, t_stop_int, gravity,
                        None if extension is None else extension.sources(), barotropic)
    if extension is not None:
        extension.after_kick(gas, st, params, active, dt, t_stop_int)
    st.n_steps += 1


def _advance_active(gas, st, params, active, t_stop_int, gravity, sources, barotropic):
    """Derivatives at the block time, closing kick and next levels of the ``active`` gas, then
    the limiter's wake-ups (module docstring)."""
    tick = st.tick
    t_next = st.t_int
    span_act = (st.t_end[active] - st.t_begin[active]) * tick
    vpred, upred = predict(gas.velocity, st.acceleration, gas.internal_energy, st.dudt,
                           st.t_begin, t_next, tick, not barotropic)
    if barotropic:
        upred = gas.internal_energy
    d = derivatives(gas, st, params, active, vpred, upred, gravity, sources)
    acc = d.acceleration
    # closing kick of the active particles
    half = 0.5 * span_act
    gas.velocity[active] += (st.acceleration[active] + acc[active]) * half[:, None]
    if not barotropic:
        gas.internal_energy[active] += (st.dudt[active] + d.dudt[active]) * half
        st.dudt[active] = d.dudt[active]
        _check_energy(gas, st, active)
    required = _end_of_step(gas, st, params, active, d, span_act, t_stop_int)
    _wake(gas, st, params, required)


def _end_of_step(gas, st, params, idx, d: Derivatives, span, t_stop_int):
    """For the particles ``idx`` whose step ends now: store a_i and max mu_ij of the new
    evaluation ``d``, update their viscosity alpha over their step ``span`` (MM97), and assign
    their next levels (eqs. 3.48-3.50, limiter). Returns the limiter's required levels."""
    st.acceleration[idx] = d.acceleration[idx]
    st.max_mu[idx] = d.max_mu[idx]
    vp = params.forces.viscosity
    if vp.switch == "mm97":
        mm97_update(st.alpha, st.div_v, d.sound_speed, gas.smoothing_length, span, vp, idx)
    dtp = _timesteps(gas, st, params, idx, d, gas.velocity)
    return _new_levels(st, params, idx, dtp, t_stop_int, d.tree, d.hmax, gas.position,
                       gas.smoothing_length, spos=d.sorted_positions)


def _check_energy(gas, st, idx):
    bad = ~(gas.internal_energy[idx] >= 0.0)
    if bad.any():
        raise SimulationError(
            f"internal energy: {int(bad.sum())} negative or NaN values at t = {st.time:.6g} "
            "(code time)", quantity="internal_energy", particles=idx[bad],
            config_keys=("timestep.courant_factor", "timestep.viscous_factor", "sph.energy_form"),
            advice="smaller safety factors, or sph.energy_form = 'standard'")


def _step_rk2(gas, st, params, t_stop_int, gravity):
    """Global midpoint RK2 step (thesis §3.4.2 as corrected, see module docstring)."""
    tick = st.tick
    barotropic = eos_mod.is_barotropic(params.eos)
    t_next = int(st.t_end.min())
    dt = (t_next - st.t_int) * tick
    allp = np.arange(gas.n, dtype=np.int64)
    x0 = gas.position.copy()
    v0 = gas.velocity.copy()
    u0 = gas.internal_energy.copy()
    # first half step
    gas.position += v0 * (0.5 * dt)
    if params.box.any_periodic:
        wrap_positions(gas.position, params.box.lo_array(), params.box.period_array())
    vh = v0 + st.acceleration * (0.5 * dt)
    uh = u0 if barotropic else u0 + st.dudt * (0.5 * dt)
    dh = derivatives(gas, st, params, allp, vh, uh, gravity)
    ah = dh.acceleration.copy()
    duh = dh.dudt.copy()
    # second half step from the start of the step
    gas.position[:] = x0 + vh * dt
    if params.box.any_periodic:
        wrap_positions(gas.position, params.box.lo_array(), params.box.period_array())
    gas.velocity[:] = v0 + ah * dt
    if not barotropic:
        gas.internal_energy[:] = u0 + duh * dt
        _check_energy(gas, st, allp)
    st.t_int = t_next
    d = derivatives(gas, st, params, allp, gas.velocity, gas.internal_energy, gravity)
    if not barotropic:
        st.dudt[:] = d.dudt
    _end_of_step(gas, st, params, allp, d, np.full(gas.n, dt), t_stop_int)
    st.n_steps += 1


@njit(cache=True)
def drift_quadratic(pos, vel, acc, t_begin, t0, t1, tick):
    """x_i += v_i (s1 - s0) + a_i (s1^2 - s0^2) / 2 with s = (t - t_begin_i) tick: the path
    x_n + v_n s + a_n s^2 / 2 of the block RK2 step (module docstring) from t0 to t1."""
    for i in range(pos.shape[0]):
        s0 = (t0 - t_begin[i]) * tick
        s1 = (t1 - t_begin[i]) * tick
        ds = s1 - s0
        dq = 0.5 * (s1 * s1 - s0 * s0)
        for k in range(3):
            pos[i, k] += vel[i, k] * ds + acc[i, k] * dq


def _cut_rk2(st, idx, t_stop):
    """Cut block RK2 steps to end at ``t_stop``: possible while the midpoint evaluation is still
    ahead and the shorter step has its midpoint on the tick grid, not before now (the path
    x_n + v_n s + a_n s^2/2 needs no correction)."""
    if idx.size == 0:
        return
    tb = st.t_begin[idx]
    new_len = t_stop - tb
    phase = st.rk2.phase[idx] if st.rk2 is not None else np.zeros(idx.size)
    ok = (phase == 0) & (new_len >= 2) & (new_len % 2 == 0) & (tb + new_len // 2 >= st.t_int)
    if not ok.all():
        raise NotImplementedPhysicsError(
            f"t_end: block RK2 steps of {int((~ok).sum())} particles cannot be cut to end at "
            f"tick {t_stop} (past or off-grid midpoint); use output times on the dt_max grid "
            "(the default) or integrator='kdk'")
    st.t_end[idx] = t_stop


def _rk2_next_time(gas, st, phase, extension=None):
    """Earliest block time of the block RK2: the midpoint of a step before its midpoint
    evaluation, else its end; or the extension's next time when that is earlier."""
    t_gas = _NO_TIME
    if phase.shape[0]:
        mid = st.t_begin + (st.t_end - st.t_begin) // 2
        t_gas = int(np.where(phase == 0, mid, st.t_end).min())
    return _next_block_time(gas, st, extension, t_gas)


def _step_rk2_block(gas, st, params, t_stop_int, gravity, extension=None):
    """Midpoint RK2 on block steps (thesis §3.4.2-3.4.3; module docstring, "RK2 on block
    steps"): every particle is evaluated at the midpoint and at the end of its own step. The
    ``extension``'s bodies (sinks) plug in at the same points as in :func:`step`: the block time
    is also bounded by their next time, they drift after the gas, they are extra gravitating
    sources of the gas evaluations, and the post-kick hook runs after the ending steps' correctors
    and new levels, with every particle evaluated at this block time (midpoints and ends) as
    ``active``."""
    n = gas.n
    if st.rk2 is None or st.rk2.phase.shape != (n,):
        st.rk2 = RK2BlockState.zeros(n)
    rk = st.rk2
    if np.any(st.t_end - st.t_begin < 2):
        bad = np.nonzero(st.t_end - st.t_begin < 2)[0]
        raise SimulationError("time step: a block RK2 step of one tick has no midpoint on the "
                              "tick grid", quantity="time step", particles=bad,
                              config_keys=("timestep.spare_levels",), advice="more spare levels")
    tick = st.tick
    barotropic = eos_mod.is_barotropic(params.eos)
    t_next = _rk2_next_time(gas, st, rk.phase, extension)
    if t_next > t_stop_int:
        raise InputError(f"t_stop: got {t_stop_int} ticks before the next block time {t_next}")
    dt = (t_next - st.t_int) * tick
    drift_quadratic(gas.position, gas.velocity, st.acceleration, st.t_begin, st.t_int, t_next,
                    tick)
    if extension is not None:
        extension.drift(st, params, dt)
    if params.box.any_periodic:
        wrap_positions(gas.position, params.box.lo_array(), params.box.period_array())
    st.t_int = t_next
    mid = st.t_begin + (st.t_end - st.t_begin) // 2
    mids = np.nonzero((rk.phase == 0) & (mid == t_next))[0].astype(np.int64)
    ends = np.nonzero((rk.phase == 1) & (st.t_end == t_next))[0].astype(np.int64)
    # corrector of the ending steps: v_{n+1} = v_n + a_{n+1/2} Delta (eq. 3.55 as corrected)
    span_end = (st.t_end[ends] - st.t_begin[ends]) * tick
    gas.velocity[ends] += rk.acc_mid[ends] * span_end[:, None]
    if not barotropic:
        gas.internal_energy[ends] += rk.dudt_mid[ends] * span_end
        _check_energy(gas, st, ends)
    st.t_begin[ends] = t_next  # their predictions now start from the corrected values
    active = np.sort(np.concatenate([mids, ends]))
    if active.size:
        vpred, upred = predict(gas.velocity, st.acceleration, gas.internal_energy, st.dudt,
                               st.t_begin, t_next, tick, not barotropic)
        if barotropic:
            upred = gas.internal_energy
        d = derivatives(gas, st, params, active, vpred, upred, gravity,
                        None if extension is None else extension.sources())
        # midpoints: a_{n+1/2} from the predicted state (eqs. 3.52-3.53 as corrected)
        rk.acc_mid[mids] = d.acceleration[mids]
        if not barotropic:
            rk.dudt_mid[mids] = d.dudt[mids]
        rk.phase[mids] = 1
        if ends.size:
            if not barotropic:
                st.dudt[ends] = d.dudt[ends]
            # a particle is never woken mid-step (its midpoint has passed); the limiter still
            # bounds the new levels against the neighbours' current ones
            _end_of_step(gas, st, params, ends, d, span_end, t_stop_int)
            rk.phase[ends] = 0
    if extension is not None:
        extension.after_kick(gas, st, params, active, dt, t_stop_int)
    st.n_steps += 1


def time_to_ticks(st: IntegratorState, t: float) -> int:
    """Code time -> integer ticks (rounded to the nearest tick)."""
    return int(round(t / st.tick))


def evolve(gas: GasParticles, st: IntegratorState, params: HydroParams, t_end: float,
           gravity: GravityCallback | None = None, callback=None, max_steps: int | None = None,
           extension: StepExtension | None = None):
    """Advance ``gas``/``st`` (and the ``extension``'s bodies) to code time ``t_end`` (rounded to
    the tick grid); all particles are synchronised there (velocities and energies are then the
    values at ``t_end``).

    ``callback(gas, st)`` is called after every (sub)step; returning True stops early.
    Returns the number of steps taken.
    """
    t_stop = time_to_ticks(st, t_end)
    if t_stop < st.t_int:
        raise InputError(f"t_end: got {t_end}; allowed: >= current time {st.time}")
    # steps running past t_stop are cut to end there
    over = np.nonzero(st.t_end > t_stop)[0]
    if params.integrator == "rk2" and params.timestep.block:
        _cut_rk2(st, over, t_stop)
    else:
        _shorten(gas, st, over, np.full(over.size, t_stop, dtype=np.int64))
    if extension is not None:
        extension.cut(st, t_stop)
    nsteps = 0
    while st.t_int < t_stop:
        step(gas, st, params, t_stop, gravity, extension)
        nsteps += 1
        if callback is not None and callback(gas, st):
            break
        if max_steps is not None and nsteps >= max_steps:
            break
    return nsteps


def predicted_velocities(gas: GasParticles, st: IntegratorState) -> np.ndarray:
    """Velocities of all particles predicted to the current time (equal to gas.velocity when
    all particles are synchronised)."""
    since = (st.t_int - st.t_begin) * st.tick
    return gas.velocity + st.acceleration * since[:, None]


def total_energy(gas: GasParticles, st: IntegratorState | None = None) -> float:
    """E = sum_i m_i (v_i^2/2 + u_i) (thesis eq. 3.47) of a synchronised state (+ 1/2 m phi
    when a gravitational potential is stored)."""
    e = float(np.sum(gas.mass * (0.5 * np.einsum("ij,ij->i", gas.velocity, gas.velocity)
                                 + gas.internal_energy)))
    if st is not None:
        e += 0.5 * float(np.sum(gas.mass * st.potential))
    return e
