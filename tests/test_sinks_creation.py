"""Sink creation: each criterion of issue 6 / thesis §4.2.4 rejects a hand-built clump that
violates it, the clump that satisfies all forms exactly one sink, and creation conserves mass,
momentum, centre of mass and angular momentum (gas + sinks) to round-off."""

import numpy as np
import pytest

from cloudsph.gravity import direct_accelerations, potential_energy
from cloudsph.sinks.creation import (
    GroupEnergies,
    acceleration_divergence_check,
    bound_check,
    collapsing_check,
    density_check,
    form_sinks,
    group_energies,
    group_potential_energy,
    neighbour_check,
    potential_minimum_check,
    separation_check,
    sph_divergence,
)
from cloudsph.sinks.params import SinkParams
from cloudsph.sph.kernel import kernel
from cloudsph.state import GasParticles, SinkParticles

R_SINK = 1.0e-3  # pc
R_CLUMP = 0.9 * R_SINK
N_SIDE = 4  # lattice spacing R_CLUMP / N_SIDE
M_CLUMP = 1.0  # Msun


def lattice_sphere(radius, n_side, centre=(0.0, 0.0, 0.0)):
    dx = radius / n_side
    g = np.arange(-n_side, n_side + 1) * dx
    x = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    x = x[np.einsum("ij,ij->i", x, x) <= radius**2 * (1 + 1e-12)]
    return x + np.asarray(centre), dx


def clump(alpha=0.2, kin=0.1, rot=0.0, expand=False, centre=(0.0, 0.0, 0.0), mass=M_CLUMP,
          id0=0, bulk=(0.0, 0.0, 0.0)):
    """A cold, dense, homologously collapsing, bound lattice clump (everything within R_sink).

    alpha = E_therm/|E_grav|; kin = radial infall energy / |E_grav|; rot = rigid-rotation energy /
    |E_grav| (about z).
    """
    x, dx = lattice_sphere(R_CLUMP, N_SIDE)
    n = x.shape[0]
    m = np.full(n, mass / n)
    h = np.full(n, 1.3 * dx)
    r2 = np.einsum("ij,ij->i", x, x)
    rho0 = mass / (4.0 / 3.0 * np.pi * R_CLUMP**3)
    rho = rho0 * (1.0 + 0.1 * (1.0 - r2 / R_CLUMP**2))  # unique maximum at the centre
    eg = abs(group_potential_energy(x, m, h))
    k = np.sqrt(2.0 * kin * eg / np.sum(m * r2))
    v = (k if expand else -k) * x
    if rot > 0:
        rxy2 = x[:, 0] ** 2 + x[:, 1] ** 2
        om = np.sqrt(2.0 * rot * eg / np.sum(m * rxy2))
        v = v + om * np.stack([-x[:, 1], x[:, 0], np.zeros(n)], axis=1)
    c2 = alpha * eg / (1.5 * mass)
    p = rho * c2
    gas = GasParticles(position=x + np.asarray(centre), velocity=v + np.asarray(bulk), mass=m,
                       smoothing_length=h, density=rho, internal_energy=np.full(n, 1.5 * c2),
                       kind=np.zeros(n, dtype=np.int8), ids=np.arange(id0, id0 + n))
    return gas, p


def forces(gas):
    acc, pot = direct_accelerations(gas.position, gas.mass, gas.smoothing_length)
    return acc, pot


def params(**kw):
    kw.setdefault("density", 0.5 * M_CLUMP / (4.0 / 3.0 * np.pi * R_CLUMP**3))
    return SinkParams(radius=R_SINK, **kw)


def totals(gas, sinks):
    m = np.concatenate([gas.mass, sinks.mass])
    x = np.concatenate([gas.position, sinks.position])
    v = np.concatenate([gas.velocity, sinks.velocity])
    mt = m.sum()
    p = (m[:, None] * v).sum(axis=0)
    com = (m[:, None] * x).sum(axis=0) / mt
    L = (m[:, None] * np.cross(x, v)).sum(axis=0) + sinks.spin.sum(axis=0)
    return mt, p, com, L


def run(gas, p, par, sinks=None, acc=None, pot=None, **kw):
    a, ph = forces(gas)
    acc = a if acc is None else acc
    pot = ph if pot is None else pot
    sinks = SinkParticles.empty(0) if sinks is None else sinks
    return form_sinks(gas, sinks, par, pressure=p, acceleration=acc, potential=pot, **kw)


# --------------------------------------------------------------------------------------------
def test_clump_satisfying_all_checks_forms_one_sink_and_conserves():
    gas, p = clump(rot=0.05, bulk=(0.3, -0.2, 0.1))
    gas.position += np.array([0.2, 0.1, -0.3])  # away from the origin: L has an orbital part
    res = run(gas, p, params(), time=1.5)
    assert res.rejected == {}
    assert res.sinks.n == 1 and len(res.formed) == 1
    centre = int(np.argmax(gas.density))
    assert res.sinks.ids[0] == gas.ids[centre]
    assert res.formed[0] == (int(gas.ids[centre]),) * 2 + (gas.n,)
    assert not res.keep.any()  # the whole clump lies inside R_sink
    assert res.sinks.formation_time[0] == 1.5 and res.sinks.radius[0] == R_SINK
    before = totals(gas, SinkParticles.empty(0))
    after = totals(gas.subset(res.keep), res.sinks)
    assert after[0] == pytest.approx(before[0], rel=1e-13)
    scale_p = np.sum(gas.mass * np.linalg.norm(gas.velocity, axis=1))
    assert np.max(np.abs(after[1] - before[1])) < 1e-12 * scale_p
    assert np.max(np.abs(after[2] - before[2])) < 1e-12 * np.max(np.abs(gas.position))
    scale_l = np.sum(gas.mass * np.linalg.norm(np.cross(gas.position, gas.velocity), axis=1))
    assert np.max(np.abs(after[3] - before[3])) < 1e-12 * scale_l
    # the spin is the clump's internal angular momentum (rotation about z)
    assert res.sinks.spin[0, 2] > 0 and abs(res.sinks.spin[0, 0]) < 1e-10 * res.sinks.spin[0, 2]


def test_the_accepted_clump_has_the_intended_energies():
    gas, p = clump(alpha=0.2, kin=0.1)
    en = group_energies(gas.position, gas.velocity, gas.mass, gas.smoothing_length, p,
                        gas.density)
    assert en.alpha == pytest.approx(0.2, rel=1e-12)
    assert en.e_kin / abs(en.e_grav) == pytest.approx(0.1, rel=1e-12)
    assert en.beta == pytest.approx(0.0, abs=1e-12)  # pure infall has no rotation
    assert bound_check(en)


@pytest.mark.parametrize("expand, alpha, kin, rot, expected", [
    (True, 0.2, 0.1, 0.0, ["div_v"]),
    (False, 0.7, 0.1, 0.0, ["alpha"]),
    (False, 0.45, 0.05, 0.6, ["alpha_beta", "bound"]),
    (False, 0.2, 1.2, 0.0, ["bound"]),
])
def test_each_energy_check_rejects_its_violation(expand, alpha, kin, rot, expected):
    gas, p = clump(alpha=alpha, kin=kin, rot=rot, expand=expand)
    res = run(gas, p, params())
    assert res.sinks.n == 0 and res.keep.all()
    centre = int(gas.ids[np.argmax(gas.density)])
    assert res.rejected[centre] == expected


def test_density_and_neighbour_checks_select_no_candidate():
    gas, p = clump()
    rho_max = gas.density.max()
    assert not density_check(gas.density, rho_max).any()
    assert density_check(gas.density, 0.999 * rho_max).sum() == 1
    res = run(gas, p, params(density=rho_max))  # rho > rho_sink is strict
    assert res.sinks.n == 0 and res.rejected == {}
    hmax = gas.smoothing_length.copy()
    assert neighbour_check(hmax, 2.0 * hmax[0]).all()
    assert not neighbour_check(hmax * (1 + 1e-12), 2.0 * hmax[0]).any()
    gas.smoothing_length[:] = 0.51 * R_SINK
    res = run(gas, p, params())
    assert res.sinks.n == 0 and res.rejected == {}


def test_diverging_acceleration_is_rejected():
    gas, p = clump()
    tidal = 1.0e9 * gas.position  # a = +g x: div a = +3 g > 0
    res = run(gas, p, params(), acc=tidal)
    centre = int(gas.ids[np.argmax(gas.density)])
    assert res.rejected[centre] == ["div_a"]
    k = int(np.argmax(gas.density))
    assert sph_divergence(k, gas.position, gas.mass, tidal, gas.smoothing_length[k],
                          gas.density[k]) > 0
    assert acceleration_divergence_check(-1e-30) and not acceleration_divergence_check(0.0)


def test_candidate_off_the_potential_minimum_is_rejected():
    gas, p = clump()
    acc, pot = forces(gas)
    g = np.array([0.0, 0.0, 5.0 * (pot.max() - pot.min()) / R_CLUMP])  # external uniform field
    pot2 = pot + gas.position @ g
    res = run(gas, p, params(), acc=acc - g, pot=pot2)
    centre = int(np.argmax(gas.density))
    assert res.rejected[int(gas.ids[centre])] == ["potential_minimum"]
    assert not potential_minimum_check(pot2, centre) and potential_minimum_check(pot, centre)
    # the check can be switched off; without a potential array the group's own is used
    assert run(gas, p, params(potential_minimum=False), acc=acc - g, pot=pot2).sinks.n == 1
    res = form_sinks(gas, SinkParticles.empty(0), params(), pressure=p, acceleration=acc)
    assert res.sinks.n == 1


def _sinks_at(positions, radius):
    s = SinkParticles.empty(len(positions))
    s.position[:] = positions
    s.mass[:] = 0.1
    s.radius[:] = radius
    s.ids[:] = 1000 + np.arange(len(positions))
    return s


def test_existing_sinks_block_formation():
    gas, p = clump()
    h = gas.smoothing_length[0]
    centre = int(np.argmax(gas.density))
    c = gas.position[centre]
    # within 2 h of the candidate (tiny accretion radius)
    near = _sinks_at([c + [1.5 * h, 0, 0]], 0.1 * h)
    res = run(gas, p, params(), sinks=near)
    assert res.rejected[int(gas.ids[centre])] == ["separation"] and res.sinks.n == 1
    # beyond 2 h, but the candidate lies inside that sink's accretion radius
    inside = _sinks_at([c + [3.0 * h, 0, 0]], 4.0 * h)
    assert not separation_check(c, h, inside.position, inside.radius)
    res = run(gas, p, params(), sinks=inside)
    assert res.rejected[int(gas.ids[centre])] == ["separation"]
    far = _sinks_at([c + [3.0 * h, 0, 0]], 2.9 * h)
    assert separation_check(c, h, far.position, far.radius)
    assert not separation_check(c, h, far.position, far.radius, min_separation_h=3.01)


def test_densest_candidate_first_and_two_clumps_two_sinks():
    a, pa = clump(centre=(0.0, 0.0, 0.0), id0=0)
    b, pb = clump(centre=(10 * R_SINK, 0.0, 0.0), id0=10_000, mass=1.5 * M_CLUMP)
    gas = GasParticles(*(np.concatenate([getattr(a, f), getattr(b, f)]) for f in
                         ("position", "velocity", "mass", "smoothing_length", "density",
                          "internal_energy", "kind", "ids")))
    p = np.concatenate([pa, pb])
    res = run(gas, p, params())
    assert res.sinks.n == 2
    assert res.sinks.ids[0] == b.ids[np.argmax(b.density)]  # the denser clump forms first
    assert res.sinks.ids[1] == a.ids[np.argmax(a.density)]
    assert res.sinks.mass == pytest.approx([1.5 * M_CLUMP, M_CLUMP], rel=1e-13)
    assert not res.keep.any()


def test_ineligible_gas_is_neither_candidate_nor_swallowed():
    gas, p = clump()
    elig = np.ones(gas.n, dtype=bool)
    centre = int(np.argmax(gas.density))
    edge = int(np.argmax(np.linalg.norm(gas.position, axis=1)))
    elig[edge] = False
    res = run(gas, p, params(), eligible=elig)
    assert res.sinks.n == 1 and res.keep[edge] and res.keep.sum() == 1
    elig[:] = True
    elig[centre] = False  # the densest particle may be neither candidate nor swallowed
    res = run(gas, p, params(), eligible=elig)
    assert int(gas.ids[centre]) not in res.rejected and res.keep[centre]
    assert int(gas.ids[centre]) not in set(res.sinks.ids.tolist())


def test_check_functions_on_hand_values():
    en = GroupEnergies(e_kin=0.2, e_therm=0.3, e_rot=0.1, e_grav=-1.0)
    assert collapsing_check(-1.0, en) == (True, True, True)
    assert collapsing_check(0.0, en) == (False, True, True)
    assert collapsing_check(-1.0, GroupEnergies(0.2, 0.51, 0.1, -1.0))[1] is False
    assert collapsing_check(-1.0, GroupEnergies(0.2, 0.5, 0.5, -1.0)) == (True, True, True)
    assert collapsing_check(-1.0, GroupEnergies(0.2, 0.5, 0.50001, -1.0))[2] is False
    assert bound_check(en) and not bound_check(GroupEnergies(0.5, 0.5, 0.0, -1.0))


def test_group_potential_energy_is_the_projects_softened_energy():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(60, 3)) * 1e-3
    m = rng.uniform(0.5, 1.5, 60)
    h = rng.uniform(2e-4, 8e-4, 60)
    w = group_potential_energy(x, m, h)
    ref = potential_energy(x, m, h, method="direct", pair_softening="mean")
    assert w == pytest.approx(ref, rel=1e-12)
    # Newtonian limit for a far pair
    assert group_potential_energy([[0, 0, 0], [1.0, 0, 0]], [2.0, 3.0], [1e-3, 1e-3]) == -6.0


def test_sph_divergence_of_a_linear_field():
    x, dx = lattice_sphere(R_CLUMP, 6)
    n = x.shape[0]
    m = np.full(n, 1.0 / n)
    h = 1.3 * dx
    i = int(np.argmin(np.einsum("ij,ij->i", x, x)))
    r = np.linalg.norm(x - x[i], axis=1)
    rho_i = float(np.sum(m * kernel(r, np.full(n, h))))
    div = sph_divergence(i, x, m, -2.0 * x, h, rho_i)
    assert div == pytest.approx(-6.0, rel=0.02)


def test_clump_across_a_periodic_boundary():
    from cloudsph.boundaries import Box, wrap
    box = Box.periodic_cuboid((0.0, 0.0, 0.0), (0.1, 0.1, 0.1))
    gas, p = clump()
    acc, pot = forces(gas)  # open-space forces of the unwrapped clump
    gas.position = wrap(gas.position + np.array([0.1 - 0.3 * R_CLUMP, 0.05, 0.05]), box)
    assert np.ptp(gas.position[:, 0]) > 0.09  # the clump straddles x = 0
    res = form_sinks(gas, SinkParticles.empty(0), params(), pressure=p, acceleration=acc,
                     potential=pot, box=box)
    assert res.sinks.n == 1 and not res.keep.any()
    assert res.sinks.mass[0] == pytest.approx(M_CLUMP, rel=1e-13)
    assert res.sinks.position[0] == pytest.approx([0.1 - 0.3 * R_CLUMP, 0.05, 0.05], abs=1e-15)
    # without the box the two halves are far apart: at most one half can be swallowed
    open_res = form_sinks(gas, SinkParticles.empty(0), params(), pressure=p, acceleration=acc,
                          potential=pot)
    assert open_res.keep.sum() >= 50  # the far cap (59 of 257 particles) stays gas


def test_no_sink_is_born_inside_another_sinks_accretion_radius():
    """A candidate just outside an existing sink's R_sink whose group's centre of mass (where
    the new sink would be placed) lies inside it is refused."""
    gas, p = clump(alpha=0.1, kin=0.1)
    k = int(np.argmin(np.linalg.norm(gas.position - [0.45 * R_CLUMP, 0, 0], axis=1)))
    gas.density[:] = gas.density.min()
    gas.density[k] *= 1.5  # the candidate: off the clump's centre, towards +x
    acc, pot = forces(gas)
    pot = pot.copy()
    pot[k] = pot.min() - 1.0  # and at the potential minimum, so only the position matters
    c = gas.position[k]
    old = _sinks_at([c - [1.02 * R_SINK, 0, 0]], R_SINK)  # candidate 1.02 R_sink away
    assert separation_check(c, gas.smoothing_length[k], old.position, old.radius)
    res = run(gas, p, params(), sinks=old, acc=acc, pot=pot)
    assert res.rejected[int(gas.ids[k])] == ["separation"]
    # every sink that did form lies outside the old one's accretion radius
    d = np.linalg.norm(res.sinks.position[1:] - old.position[0], axis=1)
    assert np.all(d >= R_SINK)
    # without the old sink the same candidate forms a sink at its group's centre of mass,
    # 0.72 R_sink from where the old one was
    free = run(gas, p, params(), acc=acc, pot=pot)
    assert free.sinks.ids[0] == gas.ids[k]
    assert np.linalg.norm(free.sinks.position[0] - old.position[0]) == pytest.approx(
        0.72 * R_SINK, abs=0.01 * R_SINK)


def _same_formation(a, b):
    assert a.formed == b.formed and a.rejected == b.rejected
    assert np.array_equal(a.keep, b.keep)
    for f in ("position", "velocity", "mass", "spin", "ids"):
        assert getattr(a.sinks, f).tobytes() == getattr(b.sinks, f).tobytes(), f


def two_clumps():
    """Two bound clumps 10 R_sink apart (the second heavier and warmer): gas and pressures."""
    a, pa = clump(centre=(0.0, 0.0, 0.0), id0=0)
    b, pb = clump(centre=(10 * R_SINK, 0.0, 0.0), id0=10_000, mass=1.5 * M_CLUMP, alpha=0.6)
    gas = GasParticles(*(np.concatenate([getattr(a, f), getattr(b, f)]) for f in
                         ("position", "velocity", "mass", "smoothing_length", "density",
                          "internal_energy", "kind", "ids")))
    return gas, np.concatenate([pa, pb])


def test_direct_group_search_gives_the_tree_search_result(monkeypatch):
    """Few candidates: groups by direct passes over the gas; many: through an octree. Both give
    the same groups, so the whole result is the same to the bit (two clumps, where the second
    candidate of a clump is rejected or swallowed, and a clump across a periodic boundary)."""
    from cloudsph.boundaries import Box, wrap
    from cloudsph.sinks import creation

    gas, p = two_clumps()
    box = Box.periodic_cuboid((0.0, 0.0, 0.0), (0.1, 0.1, 0.1))
    c, pc = clump()
    acc_c, pot_c = forces(c)
    c.position = wrap(c.position + np.array([0.1 - 0.3 * R_CLUMP, 0.05, 0.05]), box)
    cases = [(gas, p, {}), (c, pc, dict(box=box, acc=acc_c, pot=pot_c))]
    for g, pp, kw in cases:
        ncand = int(np.count_nonzero(g.density > params().density))
        assert ncand > 16  # the default takes the tree here
        monkeypatch.setattr(creation, "DIRECT_SEARCH_CANDIDATES", 0)
        tree = run(g, pp, params(), **kw)
        monkeypatch.setattr(creation, "DIRECT_SEARCH_CANDIDATES", 10**9)
        direct = run(g, pp, params(), **kw)
        _same_formation(tree, direct)
    assert tree.sinks.n == 1


def test_first_failure_mode_forms_the_same_sinks():
    """``first_failure=True`` (the integrator's mode) stops at the first failed check, cheap
    ones first: the same sinks, groups and rejected candidates, each with one reason that the
    full evaluation also reports; a callable pressure gives the array's result."""
    gas, p = two_clumps()
    full = run(gas, p, params())
    fast = run(gas, lambda idx: p[idx], params(), first_failure=True)
    assert full.sinks.n == 1 and len(full.rejected) > 10
    assert full.formed == fast.formed and np.array_equal(full.keep, fast.keep)
    for f in ("position", "velocity", "mass", "spin", "ids"):
        assert getattr(full.sinks, f).tobytes() == getattr(fast.sinks, f).tobytes(), f
    assert set(full.rejected) == set(fast.rejected)
    for cid, reasons in fast.rejected.items():
        assert len(reasons) == 1 and reasons[0] in full.rejected[cid]
    # off-centre candidates of the rejected clump fail the potential minimum first
    assert sum(r == ["potential_minimum"] for r in fast.rejected.values()) == len(fast.rejected) - 1
    same = run(gas, lambda idx: p[idx], params())
    assert same.rejected == full.rejected
