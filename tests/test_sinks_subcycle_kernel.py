"""The compiled sub-cycle loop (integrate/sink_step.py ``_subcycle_kernel``) against the former
Python loop (the reference below, written with numpy calls exactly as the loop was): the same
bits on random sink configurations, and the two norm emulations against numpy."""

import math

import numpy as np

from cloudsph.integrate import sink_step
from cloudsph.sinks.gravity import sink_sink_gravity
from cloudsph.sinks.timestep import (
    acceleration_timesteps,
    min_inner_timestep,
    norm3,
    norm3_einsum,
    orbit_timesteps,
)


def _python_subcycle(position, velocity, masses, softening, span, eta=0.02, force_factor=0.25):
    """The sub-cycle loop as numpy calls (the code the kernel replaced)."""
    soft = np.broadcast_to(np.asarray(softening, dtype=np.float64), (position.shape[0],))
    acc, pot = sink_sink_gravity(position, masses, soft)
    rem = float(span)
    n_steps = 0
    while rem > 0.0:
        dt = orbit_timesteps(position, masses, soft, eta)
        dt = np.minimum(dt, acceleration_timesteps(acc, soft, force_factor))
        dt_in = float(dt.min()) if dt.size else math.inf
        n = 1 if not math.isfinite(dt_in) else max(1, math.ceil(rem / dt_in))
        delta = rem / n
        velocity += acc * (0.5 * delta)
        position += velocity * delta
        acc, pot = sink_sink_gravity(position, masses, soft)
        velocity += acc * (0.5 * delta)
        rem = rem - delta if n > 1 else 0.0
        n_steps += 1
    return acc, pot, n_steps


def test_norms_have_numpys_bits():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(100_000, 3)) * 10.0 ** rng.uniform(-8, 3, size=(100_000, 1))
    ref = np.array([np.linalg.norm(x) for x in d[:20_000]])
    got = np.array([norm3(*x) for x in d[:20_000]])
    assert np.array_equal(got, ref)
    ref_e = np.sqrt(np.einsum("ij,ij->i", d, d))
    got_e = np.array([norm3_einsum(*x) for x in d])
    assert np.array_equal(got_e, ref_e)


def test_min_inner_timestep_equals_the_numpy_criteria():
    rng = np.random.default_rng(5)
    for s in (1, 2, 3, 7):
        pos = rng.normal(size=(s, 3)) * 1e-3
        m = rng.uniform(0.5, 20.0, size=s)
        h = np.full(s, 2e-4)
        acc, _ = sink_sink_gravity(pos, m, h)
        ref = np.minimum(orbit_timesteps(pos, m, h, 0.02),
                         acceleration_timesteps(acc, h, 0.25)).min()
        assert min_inner_timestep(pos, m, h, acc, 0.02, 0.25) == ref


def test_compiled_subcycle_is_bitwise_the_python_loop():
    """Triples and a 6-sink cluster, bound and inside each other's softening, 40 outer spans:
    positions, velocities, accelerations, potentials and step counts identical."""
    rng = np.random.default_rng(11)
    total = 0
    for s, scale in ((2, 3e-4), (3, 1e-3), (6, 2e-3)):
        pos = rng.normal(size=(s, 3)) * scale
        m = rng.uniform(1.0, 18.0, size=s)
        vel = rng.normal(size=(s, 3)) * np.sqrt(m.sum() / scale) * 0.3
        vel -= (m[:, None] * vel).sum(0) / m.sum()
        x1, v1, x2, v2 = pos.copy(), vel.copy(), pos.copy(), vel.copy()
        for _ in range(40):
            span = 2e-6 * rng.uniform(0.5, 4.0)
            a1, p1, k1 = _python_subcycle(x1, v1, m, 2e-4, span)
            a2, p2, k2 = sink_step.subcycle_sinks(x2, v2, m, 2e-4, span)
            assert k1 == k2
            total += k1
            for u, w in ((x1, x2), (v1, v2), (a1, a2), (p1, p2)):
                assert np.array_equal(u, w)
    assert total > 200  # the spans are sub-cycled, not single steps
