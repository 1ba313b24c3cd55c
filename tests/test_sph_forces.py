"""Hydro forces: pairwise antisymmetry (momentum), energy conservation, static lattice."""

import numpy as np
import pytest

from cloudsph.boundaries import Box
from cloudsph.sph.density import DensityParams, compute_density
from cloudsph.sph.forces import ForceParams, compute_forces
from cloudsph.sph.viscosity import ViscosityParams
from cloudsph.tree.octree import build_octree, node_max


def _setup(scheme, n=12, jitter=0.25, seed=4):
    rng = np.random.default_rng(seed)
    g = (np.arange(n) + 0.5) / n
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pos = (pos + rng.normal(0, jitter / n, pos.shape)) % 1.0
    N = len(pos)
    m = rng.uniform(0.5, 1.5, N) / N
    vel = rng.normal(0, 0.3, (N, 3))
    u = rng.uniform(1, 2, N)
    per = Box.periodic_cuboid((0, 0, 0), (1, 1, 1)).period_array()
    tree = build_octree(pos)
    d = compute_density(pos, vel, m, np.zeros(N), tree, per, DensityParams(scheme=scheme))
    p = 0.4 * d.density * u
    c = np.sqrt(1.4 * 0.4 * u)
    return pos, vel, m, u, per, tree, d, p, c


@pytest.mark.parametrize("scheme", ["hybrid", "gradh"])
@pytest.mark.parametrize("form", ["symmetric", "standard"])
def test_momentum_and_energy_conserved(scheme, form):
    pos, vel, m, u, per, tree, d, p, c = _setup(scheme)
    fp = ForceParams(energy_form=form, conductivity_alpha=1.0,
                     viscosity=ViscosityParams(balsara=True))
    from cloudsph.sph.forces import balsara_factors
    f = compute_forces(pos, vel, m, d.h, d.density, d.omega, p, c, u, tree, node_max(tree, d.h),
                       per, scheme, fp, balsara=balsara_factors(d.div_v, d.curl_v, c, d.h))
    mom = (m[:, None] * f.acceleration).sum(0)
    scale = (m[:, None] * np.abs(f.acceleration)).sum(0)
    assert np.all(np.abs(mom) < 1e-14 * scale)
    de = np.sum(m * f.dudt) + np.sum(m * np.einsum("ij,ij->i", vel, f.acceleration))
    assert abs(de) < 1e-13 * np.sum(m * np.abs(f.dudt))
    assert np.all(f.max_mu >= 0)


def test_static_lattice_has_no_force():
    n = 10
    g = (np.arange(n) + 0.5) / n
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    N = len(pos)
    m = np.full(N, 1.0 / N)
    per = np.ones(3)
    tree = build_octree(pos)
    d = compute_density(pos, np.zeros_like(pos), m, np.zeros(N), tree, per)
    p = d.density.copy()
    f = compute_forces(pos, np.zeros_like(pos), m, d.h, d.density, d.omega, p, np.ones(N), None,
                       tree, node_max(tree, d.h), per)
    # a single pressure term is ~ P/rho^2 m |grad W| ~ 1/h; the lattice sum cancels to round-off
    assert np.max(np.abs(f.acceleration)) < 1e-11
    assert np.max(np.abs(f.dudt)) == 0.0


def test_pressure_gradient_acceleration():
    """A linear pressure gradient P = P0 + g x (isothermal, rho uniform) gives a = -g/rho."""
    n = 14
    g_ = (np.arange(n) + 0.5) / n
    pos = np.stack(np.meshgrid(g_, g_, g_, indexing="ij"), -1).reshape(-1, 3)
    N = len(pos)
    m = np.full(N, 1.0 / N)
    tree = build_octree(pos)
    d = compute_density(pos, np.zeros_like(pos), m, np.zeros(N), tree, np.zeros(3))
    p = 10.0 + 0.5 * pos[:, 0]
    f = compute_forces(pos, np.zeros_like(pos), m, d.h, d.density, d.omega, p, np.ones(N), None,
                       tree, node_max(tree, d.h), np.zeros(3))
    inner = np.all(np.abs(pos - 0.5) < 0.2, axis=1)
    ax = f.acceleration[inner, 0] * d.density[inner]
    assert abs(np.mean(ax) + 0.5) < 0.02


@pytest.mark.parametrize("form", ["symmetric", "standard"])
def test_default_pair_loop_is_the_general_loop_bitwise(form, monkeypatch):
    """The full-step pair loop of the default options (hybrid, no conductivity:
    forces._force_one's first loop, vectorised pair terms) gives the general loop's results to
    the bit, max_vsig included; signal_velocity=False leaves only max_vsig (0) different; with
    the Balsara factors and per-particle alpha, on a random subset and on all particles. The
    general loop is the one of the passes that read through ``tree.order`` (forced here)."""
    from cloudsph.sph import forces as fmod
    from cloudsph.sph.forces import balsara_factors

    pos, vel, m, u, per, tree, d, p, c = _setup("hybrid")
    n = len(pos)
    hmax = node_max(tree, d.h)
    alpha = np.random.default_rng(3).uniform(0.1, 2.0, n)
    bal = balsara_factors(d.div_v, d.curl_v, c, d.h)
    fp = ForceParams(energy_form=form)
    for active in (None, np.arange(0, n, 3)):
        for kw in ({}, {"balsara": bal, "alpha": alpha}):
            fast = compute_forces(pos, vel, m, d.h, d.density, d.omega, p, c, u, tree, hmax, per,
                                  "hybrid", fp, active=active, **kw)
            nosig = compute_forces(pos, vel, m, d.h, d.density, d.omega, p, c, u, tree, hmax,
                                   per, "hybrid", fp, active=active, signal_velocity=False, **kw)
            with monkeypatch.context() as mp:
                mp.setattr(fmod, "tree_order_reads", lambda na, nn: True)
                ref = compute_forces(pos, vel, m, d.h, d.density, d.omega, p, c, u, tree, hmax,
                                     per, "hybrid", fp, active=active, **kw)
            for name in ("acceleration", "dudt", "max_mu", "max_vrel", "n_pairs", "max_vsig"):
                assert np.array_equal(getattr(ref, name), getattr(fast, name)), name
            for name in ("acceleration", "dudt", "max_mu", "max_vrel", "n_pairs"):
                assert np.array_equal(getattr(ref, name), getattr(nosig, name)), name
            assert np.all(nosig.max_vsig == 0.0)
            sel = slice(None) if active is None else active
            assert np.all(ref.max_vsig[sel] >= 2 * c.min())  # c_i + c_j at least
