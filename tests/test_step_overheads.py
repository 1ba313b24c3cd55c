"""The compiled per-step checks of a run (diagnostics sums, crash check, sink proximity) against
the numpy expressions they replace."""

from types import SimpleNamespace

import numpy as np
import pytest

from cloudsph.boundaries import Box
from cloudsph.driver.crash import check_state
from cloudsph.errors import SimulationError
from cloudsph.io.diagnostic_sums import row_sums
from cloudsph.sinks.accretion import relative
from cloudsph.sinks.near import ball_members, near_sinks
from cloudsph.state import GasParticles, SinkParticles
from cloudsph.tree.neighbours import ball_neighbours


def _gas(rng, n):
    return GasParticles(position=rng.uniform(0.0, 2.0, (n, 3)), velocity=rng.normal(0, 1, (n, 3)),
                        mass=rng.uniform(0.5, 1.5, n), smoothing_length=rng.uniform(0.05, 0.1, n),
                        density=rng.lognormal(0, 2, n), internal_energy=rng.uniform(0.1, 1.0, n),
                        kind=np.zeros(n, dtype=np.int8), ids=np.arange(n))


def _sinks(rng, s):
    return SinkParticles(position=rng.uniform(0.0, 2.0, (s, 3)), velocity=rng.normal(0, 1, (s, 3)),
                         mass=rng.uniform(1, 5, s), radius=np.full(s, 0.3), spin=np.zeros((s, 3)),
                         formation_time=np.zeros(s), ids=np.arange(s))


def test_row_sums_equal_the_numpy_expressions_on_a_predicted_state():
    """E_kin, E_therm, p, L and rho_max of a block-step state (v~ = v + a (t - t_begin), u~
    likewise) to round-off: 1e-13 relative in the energies, 1e-13 of sum m|v| (resp. m|x||v|)
    in the momenta, rho_max exact."""
    rng = np.random.default_rng(3)
    n = 5003  # not a multiple of the block length
    gas, sinks = _gas(rng, n), _sinks(rng, 3)
    integ = SimpleNamespace(t_int=1000, tick=1e-4, t_begin=rng.integers(0, 1001, n),
                            acceleration=rng.normal(0, 50, (n, 3)), dudt=rng.normal(0, 2, n))
    e_kin, e_therm, p, ang, rho_max = row_sums(gas, sinks, integ)
    since = (integ.t_int - integ.t_begin) * integ.tick
    v = np.concatenate([gas.velocity + integ.acceleration * since[:, None], sinks.velocity])
    u = gas.internal_energy + integ.dudt * since
    m = np.concatenate([gas.mass, sinks.mass])
    x = np.concatenate([gas.position, sinks.position])
    ref_kin = 0.5 * np.sum(m * np.einsum("ij,ij->i", v, v))
    assert e_kin == pytest.approx(ref_kin, rel=1e-13)
    assert e_therm == pytest.approx(np.sum(gas.mass * u), rel=1e-13)
    scale_p = np.sum(m * np.linalg.norm(v, axis=1))
    np.testing.assert_allclose(p, (m[:, None] * v).sum(axis=0), rtol=0, atol=1e-13 * scale_p)
    scale_l = np.sum(m * np.linalg.norm(x, axis=1) * np.linalg.norm(v, axis=1))
    np.testing.assert_allclose(ang, (m[:, None] * np.cross(x, v)).sum(axis=0), rtol=0,
                               atol=1e-13 * scale_l)
    assert rho_max == gas.density.max()
    # without an integrator: the stored values
    e_kin0, e_therm0, *_ = row_sums(gas, SinkParticles.empty(0), None)
    assert e_kin0 == pytest.approx(0.5 * np.sum(gas.mass * np.einsum("ij,ij->i", gas.velocity,
                                                                    gas.velocity)), rel=1e-13)
    assert e_therm0 == pytest.approx(np.sum(gas.mass * gas.internal_energy), rel=1e-13)


@pytest.mark.parametrize("periodic", [False, True])
def test_near_sinks_and_ball_members_equal_the_array_and_tree_searches(periodic):
    """The same particles (exactly) as the numpy minimum-image test and the tree's ball search,
    including particles across a periodic face."""
    rng = np.random.default_rng(11)
    gas, sinks = _gas(rng, 4000), _sinks(rng, 4)
    sinks.position[0] = [0.05, 1.0, 1.95]  # its ball crosses two faces of the box
    box = Box(lo=(0.0, 0.0, 0.0), size=(2.0, 2.0, 2.0), periodic=(True,) * 3) if periodic else None
    period = box.period_array() if periodic else None
    ref = np.zeros(gas.n, dtype=bool)
    for k in range(sinks.n):
        d = relative(gas.position, sinks.position[k], period)
        ref |= np.einsum("ij,ij->i", d, d) < sinks.radius[k] ** 2
    got = near_sinks(gas.position, sinks.position, sinks.radius, period)
    np.testing.assert_array_equal(got, ref)
    assert 0 < ref.sum() < gas.n
    for k in range(sinks.n):
        _, nb = ball_neighbours(gas.position, sinks.position[k], sinks.radius[k], box=box)
        np.testing.assert_array_equal(ball_members(gas.position, sinks.position[k],
                                                   sinks.radius[k], period), np.sort(nb))
    if periodic:
        wrapped = ball_members(gas.position, sinks.position[0], sinks.radius[0], period)
        assert np.any(gas.position[wrapped, 0] > 1.5)  # found across the x face


def test_check_state_finds_the_particles_at_fault():
    rng = np.random.default_rng(5)
    state = SimpleNamespace(gas=_gas(rng, 100), sinks=SinkParticles.empty(0))
    check_state(state)  # a good state passes
    state.gas.velocity[[7, 42], 1] = np.nan
    with pytest.raises(SimulationError, match="velocity: NaN or inf for 2 gas particles") as exc:
        check_state(state)
    assert list(exc.value.particles) == [7, 42]
    state.gas.velocity[[7, 42], 1] = 0.0
    state.gas.internal_energy[13] = -1e-3
    with pytest.raises(SimulationError, match="internal_energy: negative for 1 gas particles"):
        check_state(state)


def test_near_sinks_box_skip_keeps_the_particles_on_the_sphere():
    """Open box: particles just inside / on / just outside a sink's radius along each axis and
    diagonal (the bounding-box skip of ``_near`` must not drop any that the distance test takes)."""
    centre = np.array([0.3, -1.7, 12.5])
    r = 0.00202
    dirs = np.vstack([np.eye(3), -np.eye(3), np.ones((1, 3)) / np.sqrt(3.0)])
    pts = []
    for f in (1.0 - 4e-16, 1.0 - 1e-12, 1.0, 1.0 + 1e-12, 0.5):
        pts.append(centre + f * r * dirs)
    pos = np.vstack(pts + [centre[None, :] + 0.9 * r * dirs[:1], centre[None, :] + 5 * r])
    sinks = np.vstack([centre, centre + [0.1, 0.0, 0.0]])
    radius = np.array([r, 0.001])
    ref = np.zeros(len(pos), dtype=bool)
    for k in range(2):
        d = pos - sinks[k]
        ref |= np.einsum("ij,ij->i", d, d) < radius[k] ** 2
    assert 0 < ref.sum() < len(pos)
    np.testing.assert_array_equal(near_sinks(pos, sinks, radius), ref)


@pytest.mark.parametrize("kind", ["isothermal", "eos_b", "eos_mod"])
def test_eos_of_all_particles_reuses_the_unchanged_rows_bit_for_bit(kind):
    """stepper._eos_all (barotropic: only rows whose density changed are evaluated) against the
    full evaluation: identical pressures and sound speeds over a sequence of calls that change a
    few rows, none, all, and the number of particles (accretion)."""
    from cloudsph.integrate import stepper
    from cloudsph.sph.eos import EOSParams

    params = SimpleNamespace(eos=EOSParams(kind=kind))
    rng = np.random.default_rng(4)
    rho = 10.0 ** rng.uniform(0, 12, size=3000)
    for step in range(6):
        if step in (1, 3):
            rows = rng.choice(rho.size, 25, replace=False)
            rho[rows] *= rng.uniform(0.5, 2.0, size=25)
        elif step == 4:  # accretion: fewer particles, the kept values follow the compaction
            keep = rng.uniform(size=rho.size) > 0.01
            rho = rho[keep]
            stepper.eos_rows_removed(keep)
            assert stepper._eos_cache()["rho"].shape == rho.shape
        elif step == 5:
            rho = rho * 1.5
        p, c = stepper._eos_all(params, rho, None)
        p_ref, c_ref = stepper._eos(params, rho, None)
        assert np.array_equal(p, p_ref) and np.array_equal(c, c_ref)
        p[:] = 0.0  # a caller writing into the result does not change the kept values
    p, _ = stepper._eos_all(params, rho, None)
    assert np.array_equal(p, stepper._eos(params, rho, None)[0])
    # another thread keeps its own values: this thread's are untouched by its call
    import threading

    other = threading.Thread(target=stepper._eos_all, args=(params, rho[:100] * 3.0, None))
    other.start()
    other.join()
    assert np.array_equal(stepper._eos_cache()["rho"], rho)
