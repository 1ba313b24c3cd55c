"""RK2 on block steps with sinks (thesis §3.4.2-3.4.3 with §4.2.4; integrate/stepper.py, "RK2 on
block steps", and integrate/sink_step.py): the block RK2 goes through the stepper's extension
points, so the sinks plug into it as into the leapfrog. Without sinks it is the plain block RK2
bit for bit; a sink moving through a cold self-gravitating cloud converges at second order; a
collapse forms a sink, accretes, conserves mass and momentum and restarts bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from cloudsph import units
from cloudsph.errors import NotImplementedPhysicsError
from cloudsph.ics.standard_tests import cubic_lattice
from cloudsph.integrate import sink_step, stepper
from cloudsph.integrate.stepper import HydroParams
from cloudsph.integrate.timestep import TimestepParams
from cloudsph.sinks.params import SinkParams
from cloudsph.sinks.timestep import ETA_ORBIT, FORCE_FACTOR
from cloudsph.sph.eos import EOSParams
from cloudsph.sph.forces import ForceParams
from cloudsph.sph.viscosity import ViscosityParams
from cloudsph.state import GasParticles, SinkParticles
from test_sinks_integrate import direct_gravity  # exact softened gravity plus the sinks


def _cloud(spacing=0.25, jitter=0.02, seed=2):
    """A unit-mass, unit-radius lattice sphere, jittered, in solid rotation v = 0.3 z x r."""
    pos = cubic_lattice(8, 8, 8, spacing, lo=(-1, -1, -1))
    pos = pos[(pos ** 2).sum(1) < 1.0]
    pos = pos + np.random.default_rng(seed).normal(0, jitter, pos.shape)
    g = GasParticles.empty(len(pos))
    g.position[:] = pos
    g.mass[:] = 1.0 / len(pos)
    g.internal_energy[:] = 0.05
    g.velocity[:] = 0.3 * np.cross([0, 0, 1.0], pos)
    return g


def _sink(mass=0.2, r=0.5):
    """One sink on a roughly circular orbit at radius r in the cloud (M(<r) = r^3)."""
    s = SinkParticles.empty(1)
    s.mass[:] = mass
    s.position[0] = [r, 0.0, 0.0]
    s.velocity[0] = [0.0, np.sqrt(r ** 3 / r), 0.0]
    s.ids[:] = [1]
    return s


def _cold_params(integrator, f, dt_max=0.25):
    """Cold gas (T = 1e-8 K, no viscosity: gravity dominates), every gas time-step factor and
    dt_max scaled by f."""
    tp = TimestepParams(courant=0.3 * f, force=0.25 * f, viscous=0.3 * f, dt_max=dt_max * f)
    return HydroParams(eos=EOSParams(kind="isothermal", temperature_k=1e-8), timestep=tp,
                       integrator=integrator,
                       forces=ForceParams(viscosity=ViscosityParams(alpha=0.0, beta=0.0)))


def _run_sink_in_cloud(integrator, f, t_end=0.5, mass=0.2, softening=0.03):
    """The cold cloud with one sink of 0.2 (no creation, no accretion: rho_sink 1e30, R_sink
    1e-6; softening 0.03, so the gas passing near it takes finer steps), the sinks' step factors
    scaled by f like the gas's."""
    gas = _cloud()
    sinks = _sink(mass)
    sp = SinkParams(radius=1e-6, density=1e30, softening=softening)
    params = _cold_params(integrator, f)
    st, sst = sink_step.init_state(gas, sinks, params, sp, direct_gravity,
                                   eta=ETA_ORBIT * f, force_factor=FORCE_FACTOR * f)
    spread = []
    sink_step.evolve(gas, sinks, st, sst, params, sp, t_end, direct_gravity,
                     callback=lambda g, s, a, b: spread.append(int(a.level.max() - a.level.min())),
                     eta=ETA_ORBIT * f, force_factor=FORCE_FACTOR * f)
    return gas, sinks, st, max(spread)


def test_rk2_block_with_no_sinks_is_the_plain_block_rk2_bit_for_bit():
    """The extension of no sinks (and no gas above rho_sink) adds nothing to the block RK2: the
    isothermal sphere of the collapse test below, to 0.45 t_ff over several block levels."""
    a, _, params, t_ff = _collapse("rk2", 0.25)
    b, _, _, _ = _collapse("rk2", 0.25)
    st_a = stepper.init_state(a, params, direct_gravity)
    sinks = SinkParticles.empty(0)
    sp = SinkParams(radius=0.01, density=1e30)
    st_b, sst = sink_step.init_state(b, sinks, params, sp, direct_gravity)
    spread = []
    for t in (0.25, 0.5):
        stepper.evolve(a, st_a, params, t, gravity=direct_gravity,
                       callback=lambda g, s: spread.append(int(s.level.max() - s.level.min())))
        sink_step.evolve(b, sinks, st_b, sst, params, sp, t, direct_gravity)
    assert st_a.n_steps == st_b.n_steps > 10 and max(spread) >= 1
    assert st_a.rk2 is not None and st_b.rk2 is not None
    for f in ("position", "velocity", "internal_energy", "density", "smoothing_length"):
        assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), f
    for name in ("phase", "acc_mid", "dudt_mid"):
        assert getattr(st_a.rk2, name).tobytes() == getattr(st_b.rk2, name).tobytes(), name


def test_rk2_block_with_a_sink_converges_at_second_order():
    """RMS error of the gas positions and error of the sink position at t = 0.5 against the run
    with every step factor at f = 1/8, for f = 1 and 1/2: ratio 4 for a second-order scheme
    (required > 3.3, as the gas-only test). The gas spreads over four block levels (the gas near
    the sink on the finer ones). Measured: gas 1.0e-3, 2.4e-4 (ratio 4.2), sink 2.0e-4, 4.6e-5
    (4.4); at f = 1/4 the ratios are 5.0 and 5.9. The leapfrog on the same problem: gas 5.2e-4,
    1.2e-4, sink 2.3e-4, 5.3e-5."""
    ref_gas, ref_sinks, _, _ = _run_sink_in_cloud("rk2", 1 / 8)
    gas_err, sink_err = [], []
    for f in (1.0, 0.5):
        gas, sinks, st, spread = _run_sink_in_cloud("rk2", f)
        assert spread >= 1
        assert np.all(st.t_begin == st.t_int)  # synchronised at t_end
        gas_err.append(np.sqrt(np.mean(np.sum((gas.position - ref_gas.position) ** 2, axis=1))))
        sink_err.append(float(np.linalg.norm(sinks.position[0] - ref_sinks.position[0])))
    assert gas_err[0] / gas_err[1] > 3.3 and gas_err[1] < 5e-4, gas_err
    assert sink_err[0] / sink_err[1] > 3.3 and sink_err[1] < 5e-4, sink_err


def _collapse(integrator, dt_max=None):
    """The cold uniform sphere of tests/test_sinks_integrate.py (12^3 lattice, a0^2 = 0.02),
    rho_sink = 300 rho_0: it forms one central sink near t_ff."""
    d = 2.0 / 12
    pos = cubic_lattice(12, 12, 12, d, lo=(-1 + d / 2,) * 3)
    pos = pos[np.einsum("ij,ij->i", pos, pos) < 1.0]
    n = pos.shape[0]
    gas = GasParticles.empty(n)
    gas.position[:] = pos
    gas.mass[:] = 1.0 / n
    gas.internal_energy[:] = 0.03
    rho0 = 3.0 / (4.0 * np.pi)
    t_ff = np.sqrt(3.0 * np.pi / (32.0 * rho0))
    sp = SinkParams.from_resolution(50, 1.0, n, 300.0 * rho0 * units.DENSITY_G_CM3)
    temp = 0.02 * units.VELOCITY_CM_S ** 2 * units.MEAN_PARTICLE_MASS_G / units.K_B_CGS
    params = HydroParams(eos=EOSParams(kind="isothermal", temperature_k=temp),
                         integrator=integrator,
                         timestep=TimestepParams(dt_max=dt_max or DT_MAX))
    return gas, sp, params, t_ff


#: dt_max of the collapse runs: their end times are on its grid (block RK2 steps cannot be cut
#: past their midpoint)
DT_MAX = 1.0 / 32


def _totals(gas, sinks):
    m = gas.mass.sum() + sinks.mass.sum()
    p = (gas.mass[:, None] * gas.velocity).sum(0) + (sinks.mass[:, None] * sinks.velocity).sum(0)
    return m, p


def _collapse_to_first_sink(integrator):
    """Run the collapse until the first sink forms, then on to the dt_max grid (synchronised)."""
    gas, sp, params, t_ff = _collapse(integrator)
    sinks = SinkParticles.empty(0)
    st, sst = sink_step.init_state(gas, sinks, params, sp, direct_gravity)
    sink_step.evolve(gas, sinks, st, sst, params, sp, 1.3 * t_ff, direct_gravity,
                     callback=lambda g, s, a, b: s.n > 0)
    t_form = st.time
    sink_step.evolve(gas, sinks, st, sst, params, sp, np.ceil(st.time / DT_MAX) * DT_MAX,
                     direct_gravity)
    return gas, sinks, st, sst, sp, params, t_form


def test_rk2_block_collapse_forms_a_sink_conserves_and_restarts_bitwise():
    """With RK2 on block steps the collapse forms one sink near t_ff (as in the leapfrog's test
    of tests/test_sinks_integrate.py; here 0.987 t_ff with both integrators, required 0.9-1.2),
    accretion removes gas from every array, the midpoint state included, mass is conserved to
    round-off, and a restart from the checkpoint dicts continues bit for bit. Block steps do not
    conserve momentum exactly (inactive gas is not kicked while the sink feels it at every block
    time): 2 dt_max after the sink formed, |sum m v| / sum |m v| is 4.2e-3 for the RK2 and 1.8e-3
    for the leapfrog (both with 389 gas particles left and a sink of 0.567); required: the RK2's
    within 3x the leapfrog's."""
    n0 = _collapse("rk2")[0].n
    t_ff = _collapse("rk2")[3]
    gas, sinks, st, sst, sp, params, t_form = _collapse_to_first_sink("rk2")
    assert sinks.n == 1 and gas.n < n0
    assert 0.9 * t_ff < t_form < 1.2 * t_ff
    assert st.rk2.phase.shape == (gas.n,) and st.rk2.acc_mid.shape == (gas.n, 3)
    assert abs(gas.mass.sum() + sinks.mass.sum() - 1.0) < 1e-12
    saved_gas = gas.subset(np.ones(gas.n, dtype=bool))
    saved_sinks = SinkParticles(**{k: v.copy() for k, v in vars(sinks).items()})
    st_saved = st.copy()
    sst_arrays = {k: (v.copy() if isinstance(v, np.ndarray) else v)
                  for k, v in sst.arrays().items()}
    mass_at_save = float(sinks.mass[0])
    t_end = st.time + 2 * DT_MAX
    sink_step.evolve(gas, sinks, st, sst, params, sp, t_end, direct_gravity)
    assert sinks.mass[0] > mass_at_save  # it accreted after the "checkpoint"
    assert abs(gas.mass.sum() + sinks.mass.sum() - 1.0) < 1e-12
    sst2 = sink_step.SinkIntegratorState.from_arrays(sst_arrays)
    sink_step.evolve(saved_gas, saved_sinks, st_saved, sst2, params, sp, t_end, direct_gravity)
    for f in ("position", "velocity", "mass"):
        assert getattr(saved_sinks, f).tobytes() == getattr(sinks, f).tobytes(), f
    for f in ("position", "velocity", "density", "ids"):
        assert getattr(saved_gas, f).tobytes() == getattr(gas, f).tobytes(), f
    assert st_saved.rk2.acc_mid.tobytes() == st.rk2.acc_mid.tobytes()
    # the same to the same time with the leapfrog: the momentum errors compare
    kgas, ksinks, kst, ksst, _, kparams, _ = _collapse_to_first_sink("kdk")
    sink_step.evolve(kgas, ksinks, kst, ksst, kparams, sp, t_end, direct_gravity)
    rel = []
    for g, s in ((gas, sinks), (kgas, ksinks)):
        _, p = _totals(g, s)
        scale = float((g.mass * np.linalg.norm(g.velocity, axis=1)).sum()
                      + (s.mass * np.linalg.norm(s.velocity, axis=1)).sum())
        rel.append(float(np.linalg.norm(p)) / scale)
    assert rel[0] < 3.0 * rel[1] + 1e-12, rel


def test_rk2_with_sinks_needs_block_steps():
    gas, sp, _, _ = _collapse("rk2")
    params = HydroParams(eos=EOSParams(kind="isothermal", temperature_k=10.0), integrator="rk2",
                         timestep=TimestepParams(block=False))
    with pytest.raises(NotImplementedPhysicsError, match="timestep.block = true"):
        sink_step.init_state(gas, SinkParticles.empty(0), params, sp, direct_gravity)
