"""The gas field on the sinks after an accretion from the field before it
(integrate/sink_step.py ``_update_gas_field``): unmoved sinks lose the swallowed particles'
terms, moved sinks are summed anew; against a fresh direct sum over the remaining gas."""

import numpy as np

from cloudsph.integrate import sink_step
from cloudsph.integrate.sink_step import SinkIntegratorState
from cloudsph.sinks.gravity import gas_on_sinks, sink_sink_gravity
from cloudsph.sinks.params import SinkParams
from cloudsph.state import GasParticles, SinkParticles


def _setup(n=4000, seed=2):
    rng = np.random.default_rng(seed)
    gas = GasParticles.empty(n)
    gas.position[:] = rng.normal(size=(n, 3)) * 0.01
    gas.mass[:] = 1e-3
    gas.smoothing_length[:] = rng.uniform(5e-4, 2e-3, size=n)
    sinks = SinkParticles.empty(3)
    sinks.position[:] = [[0.0, 0.0, 0.0], [0.003, 0.0, 0.001], [-0.002, 0.004, 0.0]]
    sinks.mass[:] = [5.0, 2.0, 1.0]
    sp = SinkParams(radius=0.002, softening=0.001, subcycle=True)
    return gas, sinks, sp


def test_updated_field_equals_a_fresh_sum_over_the_remaining_gas():
    gas, sinks, sp = _setup()
    soft = np.full(3, sp.softening_length)
    a0, p0 = gas_on_sinks(sinks.position, sinks.mass, soft, gas.position, gas.mass,
                          gas.smoothing_length)
    sst = SinkIntegratorState.empty(3)
    sst.acc_gas = a0
    # the gas within R_sink of sink 0 is swallowed; sink 0 moves to the centre of mass
    d = np.linalg.norm(gas.position - sinks.position[0], axis=1)
    gone = d < sp.radius
    assert 5 < gone.sum() < 200
    removed = (gas.position[gone].copy(), gas.mass[gone].copy(),
               gas.smoothing_length[gone].copy())
    pos_before = sinks.position.copy()
    mg = gas.mass[gone].sum()
    sinks.position[0] = (sinks.mass[0] * sinks.position[0]
                         + (gas.mass[gone, None] * gas.position[gone]).sum(0)) / (sinks.mass[0] + mg)
    sinks.mass[0] += mg
    rest = gas.subset(~gone)
    sink_step._update_gas_field(rest, sinks, sst, sp, pos_before, p0, removed)
    a1, p1 = gas_on_sinks(sinks.position, sinks.mass, soft, rest.position, rest.mass,
                          rest.smoothing_length)
    # moved sink: the same fresh sum, bit for bit
    assert np.array_equal(sst.acc_gas[0], a1[0])
    # unmoved sinks: round-off of the subtraction (asserted 1e-13 of |a|)
    for k in (1, 2):
        assert np.linalg.norm(sst.acc_gas[k] - a1[k]) < 1e-13 * np.linalg.norm(a1[k])
    a_s, p_s = sink_sink_gravity(sinks.position, sinks.mass, soft)
    pot = p_s + p1
    assert np.all(np.abs(sst.potential - pot) < 1e-13 * np.abs(pot))
    np.testing.assert_allclose(sst.acceleration, a_s + a1, rtol=1e-12, atol=0)
