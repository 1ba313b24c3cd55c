"""The signal-velocity time-step criterion (Monaghan 1997; GADGET-2, Springel 2005 eq. 16;
Phantom, Price et al. 2018 eq. 72): max_j v_sig,ij from the force loop against hand-computed pairs
and a brute-force sum, and dt = min(C h / max v_sig, C_a sqrt(h / |a|))."""

import math

import numpy as np
import pytest

from cloudsph.errors import InputError
from cloudsph.integrate.timestep import TimestepParams, particle_timesteps
from cloudsph.sph.forces import ForceParams, compute_forces
from cloudsph.tree.octree import build_octree, node_max


def _forces(pos, vel, h, c, beta=3.0):
    n = pos.shape[0]
    tree = build_octree(pos, 8)
    rho = np.ones(n)
    return compute_forces(pos, vel, np.full(n, 0.1), h, rho, np.ones(n), np.full(n, 0.5), c,
                          np.ones(n), tree, node_max(tree, h), np.zeros(3), "hybrid",
                          ForceParams(signal_beta=beta))


def test_two_approaching_particles_hand_computed():
    """x = (0, 0, 0) and (0.3, 0.4, 0) (r = 0.5 < 2 h = 2), v_1 = (1, 0, 0), v_2 = (0, -2, 0):
    v_12 . r_12 / r = ((1, 2, 0) . (-0.3, -0.4, 0)) / 0.5 = -2.2 (approaching), so
    v_sig = c_1 + c_2 + 3 * 2.2 = 0.2 + 0.5 + 6.6 = 7.3 for both; with beta = 1: 2.9."""
    pos = np.array([[0.0, 0.0, 0.0], [0.3, 0.4, 0.0]])
    vel = np.array([[1.0, 0.0, 0.0], [0.0, -2.0, 0.0]])
    h = np.array([1.0, 1.0])
    c = np.array([0.2, 0.5])
    res = _forces(pos, vel, h, c)
    assert res.max_vsig == pytest.approx([7.3, 7.3], rel=1e-14)
    assert _forces(pos, vel, h, c, beta=1.0).max_vsig == pytest.approx([2.9, 2.9], rel=1e-14)


def test_receding_pair_and_pair_out_of_reach():
    """Receding (v_12 . r_12 > 0): v_sig = c_1 + c_2 = 0.7 (the shear max|v_ij| = |(-1, -2, 0)| =
    2.236 of the thesis's criterion does not enter); beyond 2 h_ij: no neighbour, v_sig = 0."""
    pos = np.array([[0.0, 0.0, 0.0], [0.3, 0.4, 0.0]])
    vel = np.array([[-1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    c = np.array([0.2, 0.5])
    res = _forces(pos, vel, np.array([1.0, 1.0]), c)
    assert res.max_vsig == pytest.approx([0.7, 0.7], rel=1e-15)
    assert res.max_vrel == pytest.approx([math.sqrt(5.0)] * 2, rel=1e-15)
    far = _forces(pos, vel, np.array([0.2, 0.2]), c)  # 2 h_ij = 0.4 < r = 0.5
    assert far.max_vsig.tolist() == [0.0, 0.0]


def test_max_over_neighbours_equals_brute_force():
    """200 random particles, random velocities and sound speeds: the force loop's max_vsig
    equals the brute-force max over pairs with r < 2 h_ij (hybrid neighbours) to 1e-14."""
    rng = np.random.default_rng(3)
    n = 200
    pos = rng.random((n, 3))
    vel = rng.normal(size=(n, 3))
    h = 0.15 + 0.05 * rng.random(n)
    c = 0.1 + rng.random(n)
    res = _forces(pos, vel, h, c)
    d = pos[:, None, :] - pos[None, :, :]
    r = np.sqrt((d * d).sum(-1))
    w = np.einsum("ijk,ijk->ij", vel[:, None, :] - vel[None, :, :], d) / np.where(r > 0, r, 1.0)
    vs = c[:, None] + c[None, :] - 3.0 * np.minimum(w, 0.0)
    near = (r < h[:, None] + h[None, :]) & ~np.eye(n, dtype=bool)
    ref = np.where(near, vs, 0.0).max(1)
    assert near.sum() > 10 * n  # tens of neighbours each
    np.testing.assert_allclose(res.max_vsig, ref, rtol=1e-14, atol=0)


def test_signal_velocity_timesteps_hand_computed():
    """dt = min(0.3 h / v_sig, 0.25 sqrt(h / |a|)): h = 0.1, v_sig = 7.3, |a| = 5 -> Courant
    0.3 * 0.1 / 7.3 = 4.1096e-3 < force 0.25 sqrt(0.02) = 3.5355e-2; with |a| = 500 the force
    criterion 3.5355e-3 limits. The thesis criteria ignore max_vsig."""
    tp = TimestepParams(criterion="signal_velocity")
    h = np.array([0.1, 0.1])
    a = np.array([[3.0, 4.0, 0.0], [300.0, 400.0, 0.0]])
    vsig = np.array([7.3, 7.3])
    z = np.zeros(2)
    dt, which = particle_timesteps(h, z + 0.2, np.zeros((2, 3)), a, z, z, 1.0, 2.0, tp,
                                   max_vsig=vsig, which=True)
    assert dt == pytest.approx([0.3 * 0.1 / 7.3, 0.25 * math.sqrt(0.1 / 500.0)], rel=1e-15)
    assert which.tolist() == [3, 1]
    thesis = particle_timesteps(h, z + 0.2, np.zeros((2, 3)), a, z, z, 1.0, 2.0,
                                TimestepParams(), max_vsig=vsig)
    # eq. 3.48 with v = 0: 0.3 h / c = 0.15 > eq. 3.50: 0.3 h / (1.2 * 0.2) = 0.125 > force
    assert thesis == pytest.approx([0.25 * math.sqrt(0.02), 0.25 * math.sqrt(0.1 / 500.0)],
                                   rel=1e-15)


def test_bad_criterion_and_beta_raise():
    with pytest.raises(InputError, match="TimestepParams.criterion"):
        TimestepParams(criterion="cfl")
    with pytest.raises(InputError, match="ForceParams.signal_beta"):
        ForceParams(signal_beta=-1.0)
    with pytest.raises(InputError, match="max_vsig"):
        particle_timesteps(np.ones(1), np.ones(1), np.zeros((1, 3)), np.zeros((1, 3)),
                           np.zeros(1), np.zeros(1), 1.0, 2.0,
                           TimestepParams(criterion="signal_velocity"))


def test_config_keys_reach_the_engine():
    from cloudsph import engine
    from cloudsph.boundaries import Box
    from cloudsph.config import load_config

    # a config that does not set the keys: the thesis's criterion; the collision presets set them
    off = engine.hydro_params(load_config("boss-bodenheimer"), Box())
    assert off.timestep.criterion == "thesis" and off.forces.signal_beta == 3.0
    on = engine.hydro_params(load_config("model8"), Box())
    assert on.timestep.criterion == "signal_velocity" and on.forces.signal_beta == 2.0
    thesis = engine.hydro_params(load_config("model8", ['timestep.criterion="thesis"']), Box())
    assert thesis.timestep.criterion == "thesis"
