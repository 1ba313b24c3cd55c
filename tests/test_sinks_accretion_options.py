"""The accretion options ``sinks.bound_potential`` (Phantom's point-mass test),
``sinks.inner_fraction``, ``sinks.inner_owner`` (BBP95's competing sinks) and ``sinks.bound_to``
(group-bound gas), and their config path."""

import math

import numpy as np
import pytest

from cloudsph.errors import InputError
from cloudsph.sinks.accretion import accrete
from cloudsph.sinks.params import SinkParams, inner_radius_of
from cloudsph.state import GasParticles, SinkParticles

R = 1.0


def _gas(x, v, m=1e-3, h=0.1):
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n = x.shape[0]
    return GasParticles(position=x, velocity=np.atleast_2d(np.asarray(v, dtype=float)),
                        mass=np.full(n, m), smoothing_length=np.full(n, h), density=np.ones(n),
                        internal_energy=np.zeros(n), kind=np.zeros(n, dtype=np.int8),
                        ids=np.arange(n))


def _sinks(x, v, m):
    x = np.atleast_2d(np.asarray(x, dtype=float))
    s = SinkParticles.empty(x.shape[0])
    s.position[:] = x
    s.velocity[:] = np.atleast_2d(v)
    s.mass[:] = m
    s.radius[:] = R
    s.ids[:] = 100 + np.arange(x.shape[0])
    return s


def test_point_mass_bound_test():
    """Sink M = 1 at the origin, softening 0.5 R (support R); a particle at r = 0.5 R with
    h = 0.5 R (pair softening 0.5 R, q = 1, where the M4 potential is 14/15 of -1/r,
    eq. 3.32). A speed between the two escape speeds, sqrt(-2 (M + m) phi_soft) < v <
    sqrt(2 (M + m) / r), is unbound in the softened potential (kept, the default) and bound in
    the point-mass one (Phantom's test: accreted)."""
    from cloudsph.gravity.softening import potential_kernel
    M, m, r = 1.0, 1e-3, 0.5 * R
    assert potential_kernel(r, 0.5 * R) * r == pytest.approx(-14.0 / 15.0, rel=1e-14)
    v_soft = math.sqrt(-2.0 * (M + m) * potential_kernel(r, 0.5 * R))
    v_kep = math.sqrt(2.0 * (M + m) / r)
    assert v_soft < v_kep
    v = 0.5 * (v_soft + v_kep)
    gas = _gas([[r, 0, 0]], [[0, v, 0]], m, h=0.5 * R)
    sinks = _sinks([0, 0, 0], [0, 0, 0], M)
    assert accrete(gas, sinks, SinkParams(radius=R)).keep.tolist() == [True]
    res = accrete(gas, sinks, SinkParams(radius=R, bound_potential="point_mass"))
    assert res.keep.tolist() == [False] and res.owner.tolist() == [0]
    with pytest.raises(InputError, match="bound_potential"):
        SinkParams(radius=R, bound_potential="kepler")


def test_inner_fraction_and_most_bound_owner():
    """Two sinks of M = 1 at x = 0 and x = 0.6 moving at (0, +-3, 0); a particle at x = 0.25
    (inside both inner radii 0.8 R) moving with the second sink: nearest is sink 0 (0.25 < 0.35),
    most bound is sink 1 (relative speed 0 there, 6 to sink 0). inner_fraction 0.8 gives
    inner radius 0.8 R; with inner_radius_pc as well it is refused."""
    class Section:
        inner_radius_pc = 0.0
        inner_fraction = 0.8
    assert inner_radius_of(Section, 2.0) == pytest.approx(1.6, rel=1e-15)
    Section.inner_radius_pc = 0.1
    with pytest.raises(InputError, match="inner_fraction"):
        inner_radius_of(Section, 2.0)
    gas = _gas([[0.25, 0, 0]], [[0, -3.0, 0]], 1e-3, h=0.1)
    sinks = _sinks([[0, 0, 0], [0.6, 0, 0]], [[0, 3.0, 0], [0, -3.0, 0]], 1.0)
    near = accrete(gas, sinks, SinkParams(radius=R, inner_radius=0.8 * R))
    assert near.owner.tolist() == [0]
    best = accrete(gas, sinks, SinkParams(radius=R, inner_radius=0.8 * R,
                                          inner_owner="most_bound"))
    assert best.owner.tolist() == [1]


def test_config_keys_reach_the_engine():
    """The accretion keys reach SinkParams (inner_fraction: times R_sink); unset keys keep the
    defaults and stay out of the config dump (so the physics hash of existing configs is
    unchanged)."""
    from types import SimpleNamespace

    from cloudsph import engine
    from cloudsph.boundaries import Box
    from cloudsph.config import load_config

    state = SimpleNamespace(box=Box(), eos=None, gas=None,
                            sink=SimpleNamespace(radius=0.002, density=1e5))
    off = load_config("model8")
    assert not {"inner_fraction", "inner_owner", "bound_potential", "bound_to"} & set(
        off.model_dump(mode="json", exclude_none=True)["sinks"])
    e0 = engine.build_engine(off, state, gravity=lambda *a, **k: None)
    assert (e0.sinks.bound_potential, e0.sinks.inner_owner, e0.sinks.inner_radius) == (
        "softened", "nearest", 0.0)
    on = load_config("model8", ['sinks.bound_potential="point_mass"',
                                "sinks.inner_fraction=0.8", 'sinks.inner_owner="most_bound"'])
    e1 = engine.build_engine(on, state, gravity=lambda *a, **k: None)
    assert (e1.sinks.bound_potential, e1.sinks.inner_owner) == ("point_mass", "most_bound")
    assert e1.sinks.inner_radius == pytest.approx(0.0016, rel=1e-15)


def test_group_bound_gas_goes_to_its_most_bound_member():
    """Two sinks of M = 1 at x = -0.2 and +0.2 (0.4 R apart: one group) moving at -+2.5 in y
    (the test is instantaneous). A particle at rest at (0, 0.5, 0) has relative speed 2.5 to
    each sink: 1/2 2.5^2 = 3.125 > -G (M + m) phi_k = 1.857 (softened, h_pair = 0.3), unbound to
    each, but at rest in the group frame it is bound to the pair (e_G = -3.71): kept by default,
    accreted with bound_to = "group", by the member of smaller e (equal: the lower index). A
    particle moving at 10 in the group frame stays. Sinks 1.2 R apart are two groups."""
    from cloudsph.gravity.softening import potential_kernel
    from cloudsph.sinks.accretion import sink_groups
    M, m = 1.0, 1e-6
    vc = 2.5
    sinks = _sinks([[-0.2, 0, 0], [0.2, 0, 0]], [[0, -vc, 0], [0, vc, 0]], M)
    sinks.mass[:] = M
    x = [[0.0, 0.5, 0.0], [0.0, -0.5, 0.0]]
    gas = _gas(x, [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]], m, h=0.1)
    r = math.hypot(0.2, 0.5)
    phi = potential_kernel(r, 0.5 * (0.1 + 0.5 * R))  # one sink's softened potential
    assert 0.5 * vc**2 + (M + m) * phi > 0  # unbound to each member
    assert 2 * (M + m) * phi < 0  # bound to the pair at rest
    assert sink_groups(sinks.position, sinks.radius).tolist() == [0, 0]
    assert accrete(gas, sinks, SinkParams(radius=R)).keep.tolist() == [True, True]
    res = accrete(gas, sinks, SinkParams(radius=R, bound_to="group"))
    assert res.keep.tolist() == [False, True] and res.owner.tolist() == [0, -1]
    far = _sinks([[-0.6, 0, 0], [0.6, 0, 0]], [[0, -vc, 0], [0, vc, 0]], M)
    assert sink_groups(far.position, far.radius).tolist() == [0, 1]
    with pytest.raises(InputError, match="bound_to"):
        SinkParams(radius=R, bound_to="cluster")
