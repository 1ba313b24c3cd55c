"""Step benchmark: a full self-gravitating SPH block step and sub-steps with few active particles.

Problem: the Evrard (1988) sphere (rho ~ 1/r, adiabatic gamma = 5/3, u = 0.05, at rest; the
``evrard`` preset's particles), hybrid SPH with N_neib = 50, the default gravity of the config
(grouped quadrupole tree walk, theta = 0.45, leaf 8, theta_local = 0.1), KDK block steps.

After :func:`cloudsph.integrate.stepper.init_state` (one full evaluation, not timed) the levels are
set by hand so that the next block step has a chosen fraction f of active particles (a random
subset, the others on a step 2^10 times longer): f = 100 % is a full step, f = 0.1 % .. 10 % are
sub-steps. Each case is timed on a fresh copy of the same state (least CPU time of ``--repeat``), wall
seconds (``time.perf_counter``) and CPU seconds of the process (``time.process_time``), for 1 and 2
numba threads. The per-pass split (CPU milliseconds; the machine is shared, so wall time is
noisy) wraps the engine's functions by name where they exist in the
integrator's module (tree build / refresh, density, forces, gravity callback, time-step limiter);
"other" is the rest of the step (drift, prediction, kick, levels, copies). Particle updates per
second = active particles / seconds.

Kept trees (engines that keep the step's trees across sub-steps,
:mod:`cloudsph.integrate.step_tree`): every case starts between two rebuilds (the trees of the
initial evaluation, no work counted since), i.e. a sub-step refreshes the trees; a step with more
than the rebuild fraction of N active rebuilds them (the 100 % row). The rebuild's cost spread
over the sub-steps between two rebuilds is small (one tree build per f_work N updates).

The script works unchanged on older versions of the code (run it with ``PYTHONPATH`` pointing at
another checkout's ``src`` to compare), which is how docs/performance.md's before/after tables are
made.

A last row per thread count ("sink only") times a block time at which only a sink is due (one
sink at the centre on the finest level, no gas active): the sink's N-body step with the gas field
on it (:mod:`cloudsph.integrate.sink_step`).

Usage: python benchmarks/bench_step.py [--n 10000 100000] [--big] [--threads 1 2] [--repeat 2]
[--gravity default order4 local6] [--leaf 8 16 32] [--error]
(--big adds N = 1e6; --gravity and --leaf pick the gravity solver settings and the gravity tree's
leaf size, the hydro tree of leaf 32 derived from it; --error adds each setting's force error
on the Evrard particles against the direct sum.)
"""

from __future__ import annotations

import argparse
import copy
import inspect
import time

import numba
import numpy as np

from cloudsph.gravity import accelerations
from cloudsph.integrate import stepper
from cloudsph.integrate.stepper import HydroParams
from cloudsph.problems.evrard import evrard_particles
from cloudsph.sph.density import DensityParams
from cloudsph.sph.eos import EOSParams

FRACTIONS = (0.001, 0.01, 0.1, 1.0)
#: names in the integrator's modules whose time is reported as its own pass
PASSES = {"tree": ("build_octree", "kept_tree"),
          "density": ("compute_density",), "forces": ("compute_forces",),
          "limiter": ("neighbour_limiter",)}


class Timers:
    """Wall and CPU seconds per pass, accumulated by wrapped functions."""

    def __init__(self):
        self.wall = {}
        self.cpu = {}
        self.depth = 0

    def wrap(self, name, fn):
        def timed(*args, **kwargs):
            if self.depth:  # a pass inside another pass counts for the outer one
                return fn(*args, **kwargs)
            self.depth += 1
            w0, c0 = time.perf_counter(), time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.wall[name] = self.wall.get(name, 0.0) + time.perf_counter() - w0
                self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c0
                self.depth -= 1
        return timed

    def reset(self):
        self.wall.clear()
        self.cpu.clear()


def _modules():
    mods = [stepper]
    for name in ("cloudsph.integrate.step_tree",):
        try:
            mods.append(__import__(name, fromlist=["x"]))
        except ImportError:
            pass
    return mods


def instrument(timers):
    for mod in _modules():
        for pas, names in PASSES.items():
            for name in names:
                if hasattr(mod, name):
                    setattr(mod, name, timers.wrap(pas, getattr(mod, name)))


#: ``--gravity`` choices: the solver settings of the gravity callback (``accelerations`` keywords)
GRAVITY = {"default": dict(theta=0.45, quadrupole=True, theta_local=0.1),
           "order4": dict(theta=0.9, multipole_order=4),
           "local6": dict(theta=0.9, multipole_order=4, local_order=6)}


def gravity_callback(timers, kind="default", leaf=8):
    """The engine's default gravity (config defaults; ``kind`` one of :data:`GRAVITY`, ``leaf``
    the gravity tree's leaf size); with ``build_tree`` where the engine has it (the stepper then
    keeps the gravity tree across sub-steps)."""
    opts = GRAVITY[kind]

    def gravity(positions, masses, smoothing_lengths, active_mask, extra_sources=None, **kw):
        return accelerations(positions, masses, smoothing_lengths, active=active_mask,
                             leaf_size=leaf, extra_sources=extra_sources, **opts, **kw)
    timed = timers.wrap("gravity", gravity)
    if "tree" in inspect.signature(accelerations).parameters:
        from cloudsph.tree.octree import build_octree
        timed.build_tree = lambda p: build_octree(p, leaf_size=leaf)
    return timed


def force_error(gas, kind, leaf, sample=1000, seed=5):
    """(median, 99th percentile) relative gravity error of ``kind`` on the particles of ``gas``
    against the direct sum over ``sample`` random targets (same pair softening)."""
    from cloudsph.gravity import direct_accelerations
    pos, m, h = gas.position, gas.mass, gas.smoothing_length
    sel = np.random.default_rng(seed).choice(gas.n, size=min(sample, gas.n), replace=False)
    ref, _ = direct_accelerations(pos, m, h, targets=sel)
    a, _ = accelerations(pos, m, h, leaf_size=leaf, **GRAVITY[kind])
    e = np.linalg.norm(a[sel] - ref, axis=1) / np.linalg.norm(ref, axis=1)
    return float(np.median(e)), float(np.percentile(e, 99))


def set_active(st, frac, rng, gas=None, select="central"):
    """Levels such that the next block step has a fraction ``frac`` of the particles active:
    the ``k`` particles nearest the centre (``select="central"``, where a collapse puts its
    short steps) or a random subset (``"random"``, the worst case for grouping)."""
    n = st.level.shape[0]
    k = max(int(round(frac * n)), 1)
    if k >= n:
        act = np.arange(n)
    elif select == "central":
        r2 = np.sum((gas.position - gas.position.mean(axis=0)) ** 2, axis=1)
        act = np.argsort(r2, kind="stable")[:k]
    else:
        act = rng.choice(n, size=k, replace=False)
    L = max(st.n_levels, 12)
    st.n_levels = L
    st.t_begin[:] = st.t_int
    st.level[:] = L - 10
    st.level[act] = L
    st.t_end[:] = st.t_int + np.left_shift(np.int64(1), (L - st.level).astype(np.int64))
    return k


def run_case(gas0, st0, params, gravity, frac, repeat, timers, seed=3, select="central"):
    best = None
    for _ in range(repeat):
        gas, st = copy.deepcopy(gas0), copy.deepcopy(st0)
        if hasattr(st, "tree_positions"):
            # between two rebuilds: the kept trees of st0 (same anchor array, so the cache of
            # built trees is warm after the first case), no work counted since the rebuild
            st.tree_positions, st.tree_work, st.tree_age = st0.tree_positions, 0, 0
        k = set_active(st, frac, np.random.default_rng(seed), gas, select)
        t_stop = int(st.t_end.max())
        timers.reset()
        w0, c0 = time.perf_counter(), time.process_time()
        stepper.step(gas, st, params, t_stop, gravity)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        if best is None or cpu < best[2]:  # best of the repeats in CPU time (reported)
            best = (k, wall, cpu, dict(timers.cpu))
    return best


def sink_only_case(gas0, st0, params, gravity, repeat, timers):
    """A block time at which only a sink is due: one sink of 1 % of the mass at the centre
    (R_sink = 1e-3, no gas inside it: no accretion) on the finest level, every gas particle on
    a step 2^10 times longer (module docstring). The first of ``repeat + 1`` runs warms up."""
    from cloudsph.integrate import sink_step
    from cloudsph.sinks.params import SinkParams
    from cloudsph.state import SinkParticles

    best = None
    for rep in range(repeat + 1):
        gas, st = copy.deepcopy(gas0), copy.deepcopy(st0)
        if hasattr(st, "tree_positions"):
            st.tree_positions, st.tree_work, st.tree_age = st0.tree_positions, 0, 0
        set_active(st, 0.001, np.random.default_rng(0), gas)
        st.level[:] = st.n_levels - 10
        st.t_end[:] = st.t_int + 2**10
        sinks = SinkParticles.empty(1)
        sinks.mass[:] = 0.01
        sinks.radius[:] = 1e-3
        sp = SinkParams(radius=1e-3, density=1e30)
        sst = sink_step.init_sink_state(gas, sinks, st, sp)
        sst.level[:] = st.n_levels
        sst.t_end[:] = st.t_int + 1
        timers.reset()
        w0, c0 = time.perf_counter(), time.process_time()
        sink_step.step(gas, sinks, st, sst, params, sp, int(st.t_end.max()), gravity)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        assert st.t_int == int(st0.t_int) + 1 and gas.n == gas0.n  # sink step, no accretion
        if rep and (best is None or cpu < best[2]):
            best = (0, wall, cpu, dict(timers.cpu))
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--big", action="store_true", help="add N = 1e6")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--fractions", type=float, nargs="+", default=list(FRACTIONS))
    ap.add_argument("--select", choices=("central", "random"), default="central",
                    help="which particles are active on a sub-step (default: nearest the centre)")
    ap.add_argument("--no-sinks", action="store_true", help="skip the sink-only step row")
    ap.add_argument("--gravity", nargs="+", choices=sorted(GRAVITY), default=["default"],
                    help="gravity solver settings (default: the config defaults; order4: "
                         "multipole_order 4, theta 0.9; local6: that + local_order 6)")
    ap.add_argument("--leaf", type=int, nargs="+", default=[8],
                    help="leaf sizes of the gravity tree (the hydro tree of leaf 32 is derived "
                         "from it)")
    ap.add_argument("--error", action="store_true",
                    help="also the gravity force error of every --gravity / --leaf on the state")
    args = ap.parse_args()
    sizes = list(args.n) + ([1_000_000] if args.big else [])
    timers = Timers()
    instrument(timers)
    params = HydroParams(eos=EOSParams(kind="adiabatic", gamma=5.0 / 3.0),
                         density=DensityParams(scheme="hybrid", n_neib=50))
    cols = ("N", "gravity", "leaf", "thr", "active", "wall ms", "cpu ms", "cpu: tree", "density",
            "forces", "gravity", "limiter", "other", "upd/cpu-s", "upd/wall-s", "cpu vs full")
    print(f"active particles: {args.select}; numba threads: {args.threads}")
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    errors = []
    for n in sizes:
        gas0 = evrard_particles(n)
        numba.set_num_threads(max(args.threads))
        # one initial state (compiles, converges h) with the default gravity, shared by all
        # the solver settings (their accelerations differ at the 1e-4 level)
        st0 = stepper.init_state(gas0, params, gravity_callback(timers))
        for kind in args.gravity:
            for leaf in args.leaf:
                gravity = gravity_callback(timers, kind, leaf)
                if args.error:
                    errors.append((n, kind, leaf) + force_error(gas0, kind, leaf))
                tag = f"{gas0.n} | {kind} | {leaf}"
                for thr in args.threads:
                    numba.set_num_threads(thr)
                    run_case(gas0, st0, params, gravity, 0.01, 1, timers)  # warm-up
                    full = None
                    for frac in sorted(args.fractions, reverse=True):
                        k, wall, cpu, split = run_case(gas0, st0, params, gravity, frac,
                                                       args.repeat, timers, select=args.select)
                        if frac == 1.0:
                            full = cpu
                        passes = [split.get(p, 0.0) for p in ("tree", "density", "forces",
                                                              "gravity", "limiter")]
                        other = cpu - sum(passes)
                        rel = f"{100 * cpu / full:.2f} %" if full else ""
                        print(f"| {tag} | {thr} | {k} | {1e3 * wall:.1f} | {1e3 * cpu:.1f} | "
                              + " | ".join(f"{1e3 * p:.1f}" for p in passes)
                              + f" | {1e3 * other:.1f} | {k / cpu:.3g} | {k / wall:.3g} | {rel} |",
                              flush=True)
                    if not args.no_sinks:
                        _, wall, cpu, split = sink_only_case(gas0, st0, params, gravity,
                                                             args.repeat, timers)
                        passes = [split.get(p, 0.0) for p in ("tree", "density", "forces",
                                                              "gravity", "limiter")]
                        rel = f"{100 * cpu / full:.2f} %" if full else ""
                        print(f"| {tag} | {thr} | sink only | {1e3 * wall:.1f} | {1e3 * cpu:.1f} | "
                              + " | ".join(f"{1e3 * p:.1f}" for p in passes)
                              + f" | {1e3 * (cpu - sum(passes)):.1f} | | | {rel} |", flush=True)
    if errors:
        print()
        print("| N | gravity | leaf | median rel. error | 99th pct (1000 targets vs direct sum) |")
        print("|---|---|---|---|---|")
        for n, kind, leaf, med, p99 in errors:
            print(f"| {n} | {kind} | {leaf} | {med:.2e} | {p99:.2e} |")


if __name__ == "__main__":
    main()
