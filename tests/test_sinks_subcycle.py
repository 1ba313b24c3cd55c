"""Sub-cycled sink integration (``SinkParams.subcycle``; cloudsph.integrate.sink_step,
"Sub-cycling"): the sink-sink gravity on its own KDK sub-steps inside each block step, the gas
field kicked at the outer level (RESPA; Phantom's substepping)."""

import numpy as np

from cloudsph import units
from cloudsph.gravity import accelerations
from cloudsph.ics.standard_tests import cubic_lattice
from cloudsph.integrate import sink_step
from cloudsph.integrate.stepper import HydroParams
from cloudsph.integrate.timestep import TimestepParams
from cloudsph.sinks.gravity import sink_sink_gravity
from cloudsph.sinks.params import SinkParams
from cloudsph.sph.eos import EOSParams
from cloudsph.state import GasParticles, SinkParticles

R_SINK = 0.00202


def grav(x, m, h, active, extra_sources=None):
    return accelerations(x, m, h, active=active, extra_sources=extra_sources)


def _demo_pair(subcycle, eta=0.02, t_myr=0.01, gas_far=True):
    """The demo's late pair: 18.66 + 8.29 Msun on a = 0.0011 pc, e = 0.6 (apocentre start),
    inside R_sink = 0.00202 pc and inside the softening kernel (2 h_s = R_sink); a negligible gas
    cube 10 pc away; dt_max = 0.05 Myr as in the demo. The orbital period is 6.6e-4 Myr:
    0.01 Myr is 15 orbits."""
    gas = GasParticles.empty(64)
    gas.position[:] = cubic_lattice(4, 4, 4, 0.1, lo=(10.0, 0.0, 0.0))
    gas.mass[:] = 1e-12
    gas.internal_energy[:] = 1.0
    m1, m2 = 18.66, 8.29
    M = m1 + m2
    a, ecc = 0.0011, 0.6
    r = a * (1 + ecc)
    v = np.sqrt(M * (1 - ecc) / r)
    s = SinkParticles.empty(2)
    s.mass[:] = [m1, m2]
    s.position[0] = [-r * m2 / M, 0, 0]
    s.position[1] = [r * m1 / M, 0, 0]
    s.velocity[0] = [0, -v * m2 / M, 0]
    s.velocity[1] = [0, v * m1 / M, 0]
    s.ids[:] = [1, 2]
    s.radius[:] = R_SINK
    sp = SinkParams(radius=R_SINK, subcycle=subcycle)
    params = HydroParams(eos=EOSParams(kind="isothermal", temperature_k=10.0),
                         timestep=TimestepParams(dt_max=0.05 / units.code_to_myr(1.0),
                                                 spare_levels=20))
    st, sst = sink_step.init_state(gas, s, params, sp, grav, eta=eta)
    e0, l0 = _energy(s, sp), _l_z(s)
    n = sink_step.evolve(gas, s, st, sst, params, sp, t_myr / units.code_to_myr(1.0), grav,
                         eta=eta)
    return n, s, sst, sp, e0, l0


def _energy(s, sp):
    _, pot = sink_sink_gravity(s.position, s.mass, sp.softening_length)
    return float(np.sum(s.mass * (0.5 * np.einsum("ij,ij->i", s.velocity, s.velocity)
                                  + 0.5 * pot)))


def _l_z(s):
    return float(np.sum(s.mass * np.cross(s.position, s.velocity)[:, 2]))


def test_subcycled_pair_takes_few_block_steps_and_conserves_energy():
    """Unsub-cycled: 4723 block steps in 0.01 Myr (the orbit criterion, ~2e-6 Myr rounded down
    to power-of-two levels, sets them); sub-cycled: the block step is set only by the gas field
    (negligible here), so one block step carries 3375 inner steps (eta t_orb itself, not rounded
    to a level). Over the 15 orbits the softened pair energy is kept to 3e-4 (measured 8.1e-5
    sub-cycled, 2.7e-5 not) and L_z to 1e-13 (measured 5e-15 both: KDK conserves it up to
    round-off)."""
    n0, s0, _, sp, e00, l00 = _demo_pair(False)
    n1, s1, sst, _, e01, l01 = _demo_pair(True)
    assert n0 == 4723
    assert n1 == 1
    assert 3000 < sst.n_substeps < 4000
    assert abs(_energy(s0, sp) / e00 - 1.0) < 3e-4
    assert abs(_energy(s1, sp) / e01 - 1.0) < 3e-4
    assert abs(_l_z(s0) / l00 - 1.0) < 1e-13
    assert abs(_l_z(s1) / l01 - 1.0) < 1e-13


def test_subcycled_orbit_matches_the_unsubcycled_and_a_converged_one():
    """After 15 orbits the sub-cycled separation vector agrees with the block-step integration's
    and with a converged one (eta = 0.002, sub-cycled, 33 725 inner steps) to 0.5 % of the
    semi-major axis (measured: sub-cycled vs converged 0.063 %, unsub-cycled vs converged
    0.081 %, sub-cycled vs unsub-cycled 0.076 %)."""
    _, s0, _, _, _, _ = _demo_pair(False)
    _, s1, _, _, _, _ = _demo_pair(True)
    _, sref, _, _, _, _ = _demo_pair(True, eta=0.002)
    sep = [s.position[1] - s.position[0] for s in (s0, s1, sref)]
    a = 0.0011
    assert np.linalg.norm(sep[1] - sep[2]) < 0.005 * a
    assert np.linalg.norm(sep[0] - sep[2]) < 0.005 * a
    assert np.linalg.norm(sep[1] - sep[0]) < 0.005 * a


def test_inner_loop_is_kdk_of_the_pair_force():
    """One inner step with dt_in > span is the plain KDK step of the sink-sink force:
    x' = x + v dt + a dt^2 / 2, v' = v + (a + a') dt / 2 (to round-off)."""
    pos = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    vel = np.array([[0.0, -1.0, 0.0], [0.0, 2.0, 0.0]])
    m = np.array([2.0, 1.0])
    a0, _ = sink_sink_gravity(pos, m, 1e-4)
    dt = 1e-7
    x, v = pos.copy(), vel.copy()
    a1, _, k = sink_step.subcycle_sinks(x, v, m, 1e-4, dt)
    assert k == 1
    np.testing.assert_allclose(x, pos + vel * dt + 0.5 * a0 * dt * dt, rtol=0, atol=1e-18)
    np.testing.assert_allclose(v, vel + 0.5 * (a0 + a1) * dt, rtol=1e-14, atol=1e-14)


def test_subcycled_momentum_exchange_with_gas_on_global_steps():
    """A sink passing a gas blob on global steps with direct-summation gravity: the outer kicks
    are the same pair forces at the same times for gas and sink, so gas + sink momentum is
    conserved to round-off also when sub-cycled (asserted 1e-13)."""
    from cloudsph.gravity import direct_accelerations

    def direct_gravity(x, m, h, active, extra_sources=None):
        idx = np.flatnonzero(active)
        a, p = direct_accelerations(x, m, h, targets=idx, extra_sources=extra_sources)
        acc = np.zeros((len(m), 3))
        pot = np.zeros(len(m))
        acc[idx] = a
        pot[idx] = p
        return acc, pot

    pos = cubic_lattice(7, 7, 7, 0.1, lo=(-0.3, -0.3, -0.3))
    gas = GasParticles.empty(len(pos))
    gas.position[:] = pos
    gas.mass[:] = 1.0 / len(pos)
    sinks = SinkParticles.empty(2)
    sinks.mass[:] = [0.5, 0.2]
    sinks.position[0] = [-1.0, 0.7, 0.0]
    sinks.position[1] = [-1.0, 0.75, 0.0]
    sinks.velocity[0] = [2.0, 0.0, 0.0]
    sinks.velocity[1] = [2.0, 0.0, 0.0]
    sinks.velocity[1, 2] = 1.0
    sinks.ids[:] = [7, 8]
    sp = SinkParams(radius=0.2, density=1e30, subcycle=True)
    sinks.radius[:] = sp.radius
    t_iso = 0.05 * units.VELOCITY_CM_S**2 * units.MEAN_PARTICLE_MASS_G / units.K_B_CGS
    params = HydroParams(eos=EOSParams(kind="isothermal", temperature_k=t_iso),
                         timestep=TimestepParams(block=False))
    st, sst = sink_step.init_state(gas, sinks, params, sp, direct_gravity)

    def momentum():
        return ((gas.mass[:, None] * gas.velocity).sum(0)
                + (sinks.mass[:, None] * sinks.velocity).sum(0))

    p0 = momentum()
    sink_step.evolve(gas, sinks, st, sst, params, sp, 0.15, direct_gravity)
    assert np.max(np.abs(momentum() - p0)) < 1e-13
    assert sst.n_substeps > 2 * st.n_steps  # the pair's orbit was sub-cycled
    assert sinks.n == 2 and gas.n == len(pos)


def test_subcycled_restart_is_bitwise():
    """The sub-cycled pair stopped after some block steps, rebuilt from the state dicts (with
    and without the stored gas field acc_gas, which is then recomputed), continues bit for bit."""
    gas = GasParticles.empty(64)
    gas.position[:] = cubic_lattice(4, 4, 4, 0.02, lo=(0.01, 0.0, 0.0))
    gas.mass[:] = 0.01
    gas.internal_energy[:] = 1.0
    s = SinkParticles.empty(2)
    s.mass[:] = [1.0, 0.5]
    s.position[:] = [[-0.001, 0, 0], [0.002, 0, 0]]
    s.velocity[:] = [[0, -10.0, 0], [0, 20.0, 0]]
    s.ids[:] = [1, 2]
    sp = SinkParams(radius=0.001, density=1e30, subcycle=True)
    s.radius[:] = sp.radius
    params = HydroParams(eos=EOSParams(kind="isothermal", temperature_k=10.0))
    st, sst = sink_step.init_state(gas, s, params, sp, grav)
    sink_step.evolve(gas, s, st, sst, params, sp, 1e-4, grav, max_steps=7)
    saved = (gas.subset(np.ones(gas.n, dtype=bool)),
             SinkParticles(**{k: v.copy() for k, v in vars(s).items()}),
             {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in st.arrays().items()},
             {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in sst.arrays().items()})
    t_end = st.time + 2e-4
    sink_step.evolve(gas, s, st, sst, params, sp, t_end, grav)
    assert sst.n_substeps > st.n_steps
    for drop_field in (False, True):
        g2 = saved[0].subset(np.ones(saved[0].n, dtype=bool))
        s2 = SinkParticles(**{k: v.copy() for k, v in vars(saved[1]).items()})
        st2 = type(st)(**{k: (v.copy() if isinstance(v, np.ndarray) else v)
                          for k, v in saved[2].items()})
        arrs = dict(saved[3])
        if drop_field:
            arrs.pop("sink_acc_gas")
        sst2 = sink_step.SinkIntegratorState.from_arrays(arrs)
        sink_step.evolve(g2, s2, st2, sst2, params, sp, t_end, grav)
        for f in ("position", "velocity", "mass"):
            assert getattr(s2, f).tobytes() == getattr(s, f).tobytes(), (f, drop_field)
        for f in ("position", "velocity", "density"):
            assert getattr(g2, f).tobytes() == getattr(gas, f).tobytes(), (f, drop_field)
        assert st2.n_steps == st.n_steps


def test_subcycle_is_off_by_default_and_reaches_the_engine():
    """Off in a config that does not set it (Boss-Bodenheimer); on in the collision presets."""
    from cloudsph import engine
    from cloudsph.config import load_config

    assert not engine.sink_params(load_config("boss-bodenheimer"), radius=0.002,
                                  density=1.0).subcycle
    assert engine.sink_params(load_config("model8"), radius=0.002, density=1.0).subcycle
    assert not engine.sink_params(load_config("model8", ["sinks.subcycle=false"]), radius=0.002,
                                  density=1.0).subcycle
