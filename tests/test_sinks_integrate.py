"""Sinks in the integrator (cloudsph.integrate.sink_step, issue 6): a circular sink binary, a cold
uniform sphere forming one central sink, momentum exchange between sinks and gas, the no-sink path
equal to the stepper bit for bit, compaction of the integrator arrays and bitwise restarts."""

import numpy as np
import pytest

from cloudsph import units
from cloudsph.gravity import accelerations, direct_accelerations
from cloudsph.ics.standard_tests import cubic_lattice
from cloudsph.integrate import sink_step, stepper
from cloudsph.integrate.stepper import HydroParams
from cloudsph.integrate.timestep import TimestepParams
from cloudsph.sinks.params import SinkParams
from cloudsph.sph.eos import EOSParams
from cloudsph.state import GasParticles, SinkParticles


def tree_gravity(x, m, h, active, extra_sources=None):
    return accelerations(x, m, h, active=active, extra_sources=extra_sources)


def direct_gravity(x, m, h, active, extra_sources=None):
    idx = np.flatnonzero(active)
    a, p = direct_accelerations(x, m, h, targets=idx, extra_sources=extra_sources)
    acc = np.zeros((len(m), 3))
    pot = np.zeros(len(m))
    acc[idx] = a
    pot[idx] = p
    return acc, pot


def _gas(pos, m, u):
    g = GasParticles.empty(len(pos))
    g.position[:] = pos
    g.mass[:] = m
    g.internal_energy[:] = u
    return g


def _isothermal(sound_speed_sq):
    """Isothermal EOS with a0^2 = sound_speed_sq (code units)."""
    t = sound_speed_sq * units.VELOCITY_CM_S**2 * units.MEAN_PARTICLE_MASS_G / units.K_B_CGS
    return EOSParams(kind="isothermal", temperature_k=t)


def _binary(m1=1.0, m2=0.5, a=0.01):
    m = m1 + m2
    w = np.sqrt(m / a**3)
    s = SinkParticles.empty(2)
    s.mass[:] = [m1, m2]
    s.position[0] = [-a * m2 / m, 0.0, 0.0]
    s.position[1] = [a * m1 / m, 0.0, 0.0]
    s.velocity[0] = [0.0, -w * a * m2 / m, 0.0]
    s.velocity[1] = [0.0, w * a * m1 / m, 0.0]
    s.ids[:] = [1, 2]
    return s, 2.0 * np.pi / w


def test_circular_sink_binary_keeps_energy_over_ten_orbits():
    """m = 1 + 0.5 Msun, a = 0.01 pc, h_s = 1e-4 pc (exact Keplerian outside 2 h_s), through the
    block-step integrator with a distant 64-particle gas cube of negligible mass (1e-12 Msun
    each, 10 pc away). Issue 6: |dE/E| < 1e-3 over 10 orbits; measured 5.8e-10 (eta = 0.02,
    ~344 steps per orbit); angular momentum to 1e-14 (measured 1.6e-15)."""
    gas = _gas(cubic_lattice(4, 4, 4, 0.1, lo=(10.0, 0.0, 0.0)), 1e-12, 1.0)
    sinks, period = _binary()
    sp = SinkParams(radius=2e-4)
    sinks.radius[:] = sp.radius
    params = HydroParams(eos=EOSParams(kind="isothermal", temperature_k=10.0))
    st, sst = sink_step.init_state(gas, sinks, params, sp, tree_gravity)

    def e_binary():
        v2 = np.einsum("ij,ij->i", sinks.velocity, sinks.velocity)
        r = np.linalg.norm(sinks.position[0] - sinks.position[1])
        return 0.5 * float(np.sum(sinks.mass * v2)) - sinks.mass[0] * sinks.mass[1] / r

    def l_z():
        return float(np.sum(sinks.mass * np.cross(sinks.position, sinks.velocity)[:, 2]))

    e0, l0 = e_binary(), l_z()
    worst = 0.0
    for k in range(1, 11):
        sink_step.evolve(gas, sinks, st, sst, params, sp, k * period, tree_gravity)
        worst = max(worst, abs(e_binary() / e0 - 1.0))
    assert worst < 1e-3
    assert abs(l_z() / l0 - 1.0) < 1e-14
    assert 300 * 10 < st.n_steps < 400 * 10  # eta = 0.02: 2 pi / 0.02 = 314 steps per orbit
    assert sst.n_formed == 0 and gas.n == 64


def test_cold_uniform_sphere_forms_one_central_sink():
    """Uniform sphere M = 1, R = 1 (code units), 2103 lattice particles, isothermal with
    E_therm / |E_grav| = 0.05, rho_sink = 1000 rho_0, R_sink from eq. 4.23. Pressure-free
    collapse reaches the centre at t_ff = sqrt(3 pi / (32 G rho_0)) = 1.1107. Issue 6: exactly
    one sink, near the centre, formed within 20 % of t_ff, ending with most of the mass. Measured:
    formation at 0.980 t_ff at |x| = 4.5e-6 R, 0.795 of the mass in the sink at 1.1 t_ff."""
    d = 2.0 / 16
    pos = cubic_lattice(16, 16, 16, d, lo=(-1 + d / 2,) * 3)
    pos = pos[np.einsum("ij,ij->i", pos, pos) < 1.0]
    n = pos.shape[0]
    assert n == 2103
    gas = _gas(pos, 1.0 / n, 1.5 * 0.02)
    rho0 = 3.0 / (4.0 * np.pi)
    t_ff = np.sqrt(3.0 * np.pi / (32.0 * rho0))
    sp = SinkParams.from_resolution(50, 1.0, n, 1000.0 * rho0 * units.DENSITY_G_CM3)
    params = HydroParams(eos=_isothermal(0.05 / 2.5))
    sinks = SinkParticles.empty(0)
    st, sst = sink_step.init_state(gas, sinks, params, sp, tree_gravity)
    formed = []

    def watch(gas, sinks, st, sst):
        if sinks.n and not formed:
            formed.append((st.time, sinks.position[0].copy()))

    sink_step.evolve(gas, sinks, st, sst, params, sp, 1.1 * t_ff, tree_gravity, callback=watch)
    assert sinks.n == 1 and sst.n_formed == 1
    t_form, x_form = formed[0]
    assert abs(t_form / t_ff - 1.0) < 0.2
    assert np.linalg.norm(x_form) < 0.05  # within 5 % of the radius of the centre
    assert np.linalg.norm(sinks.position[0]) < 0.05
    assert sinks.mass[0] > 0.5  # most of the mass
    # creation and accretion conserve mass exactly (to round-off of the sums)
    assert abs(gas.mass.sum() + sinks.mass.sum() - 1.0) < 1e-14
    assert sst.n_accreted == n - gas.n
    # every per-particle integrator array was compacted with the gas
    for name, value in st.arrays().items():
        if isinstance(value, np.ndarray) and not name.startswith("tree_gone"):
            assert value.shape[0] == gas.n, name


def test_sink_gas_momentum_exchange_global_steps():
    """A sink moving past an isothermal gas blob, global steps and direct-summation gravity: the
    pair forces between sinks and gas are equal and opposite and (R_sink = 0.2, so the sink's own
    step is never finer than the gas step) both take the same KDK steps, so gas + sink momentum is
    conserved to round-off (asserted 1e-13; measured 1e-16) while the sink is deflected. (A sink
    on a finer step than its gas exchanges momentum at different times: not exact, as on any
    block-step hierarchy.)"""
    pos = cubic_lattice(7, 7, 7, 0.1, lo=(-0.3, -0.3, -0.3))
    gas = _gas(pos, 1.0 / len(pos), 0.0)
    sinks = SinkParticles.empty(1)
    sinks.mass[:] = 0.5
    sinks.position[0] = [-1.0, 0.7, 0.0]
    sinks.velocity[0] = [2.0, 0.0, 0.0]
    sinks.ids[:] = [7]
    sp = SinkParams(radius=0.2, density=1e30)
    sinks.radius[:] = sp.radius
    params = HydroParams(eos=_isothermal(0.05), timestep=TimestepParams(block=False))
    st, sst = sink_step.init_state(gas, sinks, params, sp, direct_gravity)

    def momentum():
        return (gas.mass[:, None] * gas.velocity).sum(0) + (sinks.mass[:, None] * sinks.velocity).sum(0)

    p0 = momentum()
    v0 = sinks.velocity[0].copy()
    sink_step.evolve(gas, sinks, st, sst, params, sp, 0.15, direct_gravity)
    assert np.max(np.abs(momentum() - p0)) < 1e-13 * 1.0
    assert np.linalg.norm(sinks.velocity[0] - v0) > 0.05  # the gas pulled on the sink
    assert sinks.n == 1 and gas.n == len(pos)


def _self_gravitating_sphere():
    rng = np.random.default_rng(8)
    pos = cubic_lattice(12, 12, 12, 1 / 6, lo=(-1, -1, -1))
    pos = pos[(pos**2).sum(1) < 1.0]
    pos += rng.normal(0, 0.01, pos.shape)
    return _gas(pos, 1.0 / len(pos), 0.05)


def test_no_sinks_is_the_stepper_bit_for_bit():
    """Without sinks (and no gas above rho_sink) the sink path is the stepper's block step."""
    eos = EOSParams(kind="adiabatic", gamma=5.0 / 3.0)
    params = HydroParams(eos=eos)
    a = _self_gravitating_sphere()
    b = _self_gravitating_sphere()
    st_a = stepper.init_state(a, params, tree_gravity)
    sinks = SinkParticles.empty(0)
    sp = SinkParams(radius=0.01, density=1e30)
    st_b, sst = sink_step.init_state(b, sinks, params, sp, tree_gravity)
    for t in (0.1, 0.3):
        stepper.evolve(a, st_a, params, t, gravity=tree_gravity)
        sink_step.evolve(b, sinks, st_b, sst, params, sp, t, tree_gravity)
    assert st_a.n_steps == st_b.n_steps > 10
    for f in ("position", "velocity", "internal_energy", "density", "smoothing_length"):
        assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), f
    for k, v in st_a.arrays().items():
        w = st_b.arrays()[k]
        assert (v.tobytes() == w.tobytes()) if isinstance(v, np.ndarray) else v == w, k


def test_compact_removes_the_same_particles_from_every_array():
    gas = _self_gravitating_sphere()
    params = HydroParams(eos=EOSParams(kind="adiabatic", gamma=5.0 / 3.0))
    st = stepper.init_state(gas, params, tree_gravity)
    keep = np.ones(gas.n, dtype=bool)
    keep[[0, 5, gas.n - 1]] = False
    ids = gas.ids[keep].copy()
    acc = st.acceleration[keep].copy()
    level = st.level[keep].copy()
    sink_step.compact(gas, st, keep)
    assert gas.n == keep.sum()
    assert np.array_equal(gas.ids, ids) and np.array_equal(st.acceleration, acc)
    assert np.array_equal(st.level, level)
    for name, value in st.arrays().items():
        if isinstance(value, np.ndarray) and not name.startswith("tree_gone"):
            assert value.shape[0] == gas.n and value.flags.c_contiguous, name
    # the kept trees remember the removed particles (their rebuild numbers and positions)
    assert np.array_equal(st.tree_gone_index, [0, 5, keep.size - 1])
    assert st.tree_gone_positions.shape == (3, 3)


def test_sink_state_round_trip_and_restart_bitwise():
    """A run interrupted after a sink formed, rebuilt from the checkpoint dicts
    (IntegratorState.arrays + SinkIntegratorState.arrays), continues bit for bit."""
    d = 2.0 / 12
    pos = cubic_lattice(12, 12, 12, d, lo=(-1 + d / 2,) * 3)
    pos = pos[np.einsum("ij,ij->i", pos, pos) < 1.0]
    n = pos.shape[0]
    rho0 = 3.0 / (4.0 * np.pi)
    t_ff = np.sqrt(3.0 * np.pi / (32.0 * rho0))
    sp = SinkParams.from_resolution(50, 1.0, n, 300.0 * rho0 * units.DENSITY_G_CM3)
    params = HydroParams(eos=_isothermal(0.02))
    gas = _gas(pos, 1.0 / n, 0.03)
    sinks = SinkParticles.empty(0)
    st, sst = sink_step.init_state(gas, sinks, params, sp, tree_gravity)
    sink_step.evolve(gas, sinks, st, sst, params, sp, 1.3 * t_ff, tree_gravity,
                     callback=lambda g, s, a, b: s.n > 0)
    assert sinks.n == 1
    sink_step.evolve(gas, sinks, st, sst, params, sp, st.time + 0.01 * t_ff, tree_gravity,
                     max_steps=5)
    # "checkpoint"
    saved_gas = gas.subset(np.ones(gas.n, dtype=bool))
    saved_sinks = SinkParticles(**{k: v.copy() for k, v in vars(sinks).items()})
    st_arrays = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in st.arrays().items()}
    sst_arrays = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in sst.arrays().items()}
    st_arrays_mass = float(sinks.mass[0])
    t_end = st.time + 0.05 * t_ff
    sink_step.evolve(gas, sinks, st, sst, params, sp, t_end, tree_gravity)
    st2 = stepper.IntegratorState(**st_arrays)
    sst2 = sink_step.SinkIntegratorState.from_arrays(sst_arrays)
    sink_step.evolve(saved_gas, saved_sinks, st2, sst2, params, sp, t_end, tree_gravity)
    assert saved_gas.n == gas.n < n
    assert sinks.mass[0] > st_arrays_mass  # the sink accreted after the "checkpoint"
    assert saved_sinks.mass.tobytes() == sinks.mass.tobytes()
    for f in ("position", "velocity", "mass", "spin"):
        assert getattr(saved_sinks, f).tobytes() == getattr(sinks, f).tobytes(), f
    for f in ("position", "velocity", "density", "ids"):
        assert getattr(saved_gas, f).tobytes() == getattr(gas, f).tobytes(), f
    assert st2.n_steps == st.n_steps and sst2.level.tobytes() == sst.level.tobytes()


def test_sinks_need_gravity_and_kdk():
    gas = _self_gravitating_sphere()
    sp = SinkParams(radius=0.01)
    with pytest.raises(Exception, match="gravity"):
        sink_step.init_state(gas, SinkParticles.empty(0), HydroParams(eos=_isothermal(0.02)), sp, None)
    with pytest.raises(Exception, match="rk2"):
        sink_step.init_state(gas, SinkParticles.empty(0),
                             HydroParams(eos=_isothermal(0.02), integrator="rk2",
                                         timestep=TimestepParams(block=False)), sp, tree_gravity)
