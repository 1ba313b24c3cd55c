"""Multipoles to hexadecapole order in the group walk (``multipole_order=4``, walk4.py, moments4.py).

The field of a node truncated after order 4 has a relative error of order ``(s/d)^5``; checked on a
cluster seen from increasing distances (error / 32 per doubling, against / 8 for the quadrupole),
the moments against sums over the particles, the order-2 part against the quadrupole of eq. 3.20,
and the forces against the direct sum on Plummer and uniform spheres (numbers measured
2026-12-19), softened pairs, masks, sinks, determinism and input checks.
"""

import numpy as np
import pytest

import cloudsph.gravity as grav
from cloudsph.config import GravitySection
from cloudsph.errors import InputError
from cloudsph.gravity import accelerations, direct_accelerations, walk4
from cloudsph.gravity.moments import node_moments
from cloudsph.gravity.moments4 import RAW, gradient_coefficients4, raw_moments4
from cloudsph.tree.octree import build_octree
from gravity_cases import adaptive_h, on_1_and_2_threads, plummer, rel_err, uniform_sphere


def _cluster_errors(order, leaf_size):
    """Relative acceleration and potential errors of one accepted node (40 particles of a random
    cluster, G = 1, no softening) at a target at distance d = 10, 20, 40 cluster radii."""
    rng = np.random.default_rng(3)
    k = 40
    cl = rng.normal(size=(k, 3)) * 0.3
    cm = rng.random(k)
    out = []
    for d in (10.0, 20.0, 40.0):
        pos = np.vstack([cl, [[d, 0.3 * d, -0.2 * d]]])
        m = np.concatenate([cm, [0.0]])
        h = np.zeros(k + 1)
        act = np.zeros(k + 1, dtype=bool)
        act[-1] = True
        ref, pr = direct_accelerations(pos, m, h, targets=np.array([k]))
        a, p = accelerations(pos, m, h, theta=1.0, active=act, multipole_order=order,
                             theta_local=0.0, leaf_size=leaf_size, direct_leaf_max=0)
        assert grav.last_interaction_counts[0] == 1  # the cluster was one multipole
        out.append((np.linalg.norm(a[-1] - ref[0]) / np.linalg.norm(ref[0]),
                    abs(p[-1] / pr[0] - 1)))
    return np.array(out)


def test_hexadecapole_error_falls_as_fifth_power(monkeypatch):
    """Error ratios per doubling of d: measured 32.6, 32.3 (acceleration) and 32.4, 32.2
    (potential) at order 4; 7.0, 7.6 at order 2. The cluster as one leaf (leaf_size 40) and as an
    internal node over leaves of 4 (moments shifted up the tree) agree to 1e-6 (errors of 1e-9
    carry roundoff). The quadrupole tier for small s/d is switched off here; with it, the far
    cluster (s/d < 0.55 theta) is a quadrupole: the order-2 errors."""
    monkeypatch.setattr(walk4, "QUAD_FRACTION", 0.0)
    e4 = _cluster_errors(4, 40)
    e2 = _cluster_errors(2, 40)
    r4 = e4[:-1] / e4[1:]
    r2 = e2[:-1] / e2[1:]
    assert np.all((r4 > 28) & (r4 < 36)), r4
    assert np.all((r2[:, 0] > 6) & (r2[:, 0] < 9)), r2
    assert np.all(e4 < e2 / 15)
    e4_tree = _cluster_errors(4, 4)
    np.testing.assert_allclose(e4_tree, e4, rtol=1e-6)
    monkeypatch.setattr(walk4, "QUAD_FRACTION", 0.55)
    np.testing.assert_allclose(_cluster_errors(4, 40), e2, rtol=1e-6)


def test_raw_moments_and_quadrupole_part():
    """Raw moments of every node equal the sums over its particles (to 1e-12 of the scale), and
    grad P_2 = Q.x with Q the traceless quadrupole of eq. 3.20 (``node_moments``)."""
    rng = np.random.default_rng(7)
    n = 3000
    pos = plummer(n, rng)
    m = rng.random(n) / n
    tree = build_octree(pos, leaf_size=8)
    nmass, ncom, nquad, _ = node_moments(tree, pos, m)
    raw = raw_moments4(tree, pos, m, nmass, ncom)
    for i in (0, 1, 5, 40, tree.node_start.shape[0] - 1):
        b, c = tree.node_start[i], tree.node_count[i]
        sl = tree.order[b:b + c]
        y = pos[sl] - ncom[i]
        for q, (ea, eb, ec) in enumerate(RAW):
            if ea + eb + ec == 1:
                continue
            want = np.sum(m[sl] * y[:, 0] ** ea * y[:, 1] ** eb * y[:, 2] ** ec)
            scale = np.sum(m[sl] * np.sum(y * y, axis=1) ** ((ea + eb + ec) / 2)) + 1e-300
            assert abs(raw[i, q] - want) <= 1e-12 * scale, (i, q)
    g = gradient_coefficients4(raw)
    qxx, qyy, qzz, qxy, qxz, qyz = nquad.T
    want = np.stack([qxx, qxy, qxz, qxy, qyy, qyz, qxz, qyz, qzz], axis=1)
    np.testing.assert_allclose(g[:, :9], want, rtol=1e-12, atol=1e-14 * np.abs(want).max())


@pytest.fixture(scope="module", params=["plummer", "uniform"])
def sphere_1e4(request):
    rng = np.random.default_rng(12)
    n = 10_000
    pos = plummer(n, rng) if request.param == "plummer" else uniform_sphere(n, rng)
    m = np.full(n, 1.0 / n)
    h = adaptive_h(pos)
    ad, pd = direct_accelerations(pos, m, h)
    return request.param, pos, m, h, ad, pd


def test_order4_against_direct_and_quadrupole(sphere_1e4):
    """At theta = 0.9 the 99th-percentile force error of order 4 is below the theta = 0.45
    quadrupole walk's (measured at N = 1e4: Plummer 5.9e-5 against 1.24e-4, uniform 5.7e-5 against
    1.79e-4), with fewer multipoles + pairs per target (3 603 against 5 640, 1 948 against 3 317);
    at theta 0.45 order 4 is > 5x more accurate than order 2."""
    name, pos, m, h, ad, pd = sphere_1e4
    a2, _ = accelerations(pos, m, h, theta=0.45)
    e2 = np.percentile(rel_err(a2, ad), 99)
    n2 = grav.last_interaction_counts[:2].sum()
    a, p = accelerations(pos, m, h, theta=0.9, multipole_order=4)
    e = np.percentile(rel_err(a, ad), 99)
    n4 = grav.last_interaction_counts[:2].sum()
    print(name, e2, e, n2, n4)
    assert e < e2
    assert e < 1.5e-4
    assert n4 < 0.7 * n2
    assert np.percentile(np.abs(p / pd - 1), 99) < 3e-5
    a45, _ = accelerations(pos, m, h, theta=0.45, multipole_order=4)
    assert np.percentile(rel_err(a45, ad), 99) < e2 / 5


def test_order4_softened_pairs_momentum_masks_threads():
    rng = np.random.default_rng(5)
    n = 3000
    pos = plummer(n, rng)
    m = rng.random(n) / n
    h = adaptive_h(pos)
    kw = dict(theta=0.9, multipole_order=4)
    a, _ = accelerations(pos, m, h, **kw)
    ma = m[:, None] * a
    # one-way multipole evaluations: momentum to the level of the theta 0.45 walk's (2e-5)
    assert np.linalg.norm(ma.sum(0)) / np.linalg.norm(ma, axis=1).sum() < 2e-5
    # a clump whose pairs all overlap in softening: exactly the direct softened sums
    clump = rng.random((300, 3))
    mc = rng.random(300) / 300
    hc = 1.0 + rng.random(300)
    ac, pc = accelerations(clump, mc, hc, **kw)
    acd, pcd = direct_accelerations(clump, mc, hc)
    np.testing.assert_allclose(ac, acd, rtol=1e-10, atol=1e-13 * np.abs(acd).max())
    np.testing.assert_allclose(pc, pcd, rtol=1e-13)
    # masks and a sink
    gmask = rng.random(n) > 0.2
    active = rng.random(n) > 0.5
    sink = (np.array([[0.5, 0.1, -0.2]]), np.array([0.3]), np.array([0.05]))
    am, pm = accelerations(pos, m, h, active=active, gravitating=gmask, extra_sources=sink, **kw)
    ad, _ = direct_accelerations(pos, m, h, gravitating=gmask, extra_sources=sink)
    feel = active & gmask
    assert np.all(am[~feel] == 0) and np.all(pm[~feel] == 0)
    assert np.percentile(rel_err(am[feel], ad[feel]), 99) < 1e-3
    # the error criterion with the p = 4 bound: below the geometric walk's error at its ceiling
    a0, _ = accelerations(pos, m, h)
    ad_all, _ = direct_accelerations(pos, m, h)
    ae, _ = accelerations(pos, m, h, theta=1.2, multipole_order=4, criterion="error",
                          alpha=1e-4, old_accelerations=a0)
    ag, _ = accelerations(pos, m, h, theta=1.2, multipole_order=4)
    assert (np.percentile(rel_err(ae, ad_all), 99)
            < np.percentile(rel_err(ag, ad_all), 99))
    # the other pair softenings take the walk's per-leaf softened loops
    for ps in ("max", "gradh"):
        ax_, _ = accelerations(pos, m, h, pair_softening=ps, **kw)
        adx, _ = direct_accelerations(pos, m, h, pair_softening=ps)
        assert np.percentile(rel_err(ax_, adx), 99) < 1.5e-4, ps
    # bitwise identical for 1 and 2 threads
    (a1, p1), (a2, p2) = on_1_and_2_threads(lambda: accelerations(pos, m, h, **kw))
    assert np.array_equal(a1, a2) and np.array_equal(p1, p2) and np.array_equal(a1, a)


def test_order4_bad_input():
    pos = np.arange(12.0).reshape(4, 3)
    m, h = np.ones(4), np.ones(4)
    for kw in (dict(multipole_order=3), dict(multipole_order=4, method="fmm"),
               dict(multipole_order=4, quadrupole=False)):
        with pytest.raises(InputError, match="multipole_order"):
            accelerations(pos, m, h, **kw)
    with pytest.raises(InputError, match="gravity.multipole_order"):
        GravitySection(multipole_order=4, method="fmm")
    with pytest.raises(InputError, match="gravity.multipole_order"):
        GravitySection(multipole_order=4, quadrupole=False)
    assert GravitySection(multipole_order=4).multipole_order == 4


def test_run_with_multipole_order_4():
    """``[gravity] multipole_order = 4`` reaches the solver in a run (the stepper's kept tree,
    leaf size 8): its forces against the direct sum as accurate as the theta = 0.45 walk's
    (~1e-4 on such spheres; the bound of test_gravity_opening_run)."""
    import dataclasses

    import cloudsph

    sim = cloudsph.Simulation.from_preset(
        "evrard", n_gas=3000, overrides={"gravity.multipole_order": 4, "gravity.theta": 0.9})
    calls = []
    inner = sim.engine.gravity

    def gravity(*args, **kw):
        acc, pot = inner(*args, **kw)
        calls.append((args, acc))
        return acc, pot

    for name in ("build_tree", "uses_old_accelerations"):
        setattr(gravity, name, getattr(inner, name))
    sim.engine = dataclasses.replace(sim.engine, gravity=gravity)
    for _ in range(2):
        sim.step()
    (pos, mass, h, active), acc = calls[-1]
    idx = np.flatnonzero(active)
    ref, _ = direct_accelerations(pos, mass, h, targets=idx)
    assert np.percentile(rel_err(acc[idx], ref), 99) < 4e-4
    # the same call with order 2 at theta 0.9 is far less accurate: the key took effect
    a2, _ = accelerations(pos, mass, h, theta=0.9, active=active, leaf_size=8)
    assert (np.percentile(rel_err(a2[idx], ref), 99)
            > 3 * np.percentile(rel_err(acc[idx], ref), 99))


def test_generated_moment_kernels():
    """_moment_kernels.py is the generator's output, and the straight-line kernels give bitwise
    the raw moments and gradient coefficients of the index-table loops."""
    from pathlib import Path

    from cloudsph.gravity import _moment_kernels, moments4
    from cloudsph.gravity.moments import node_moments_sorted
    from cloudsph.tree.neighbours import take
    from cloudsph.tree.octree import build_octree

    assert Path(_moment_kernels.__file__).read_text(encoding="utf-8") == moments4.moment_kernel_source()
    rng = np.random.default_rng(8)
    pos = rng.normal(size=(3000, 3))
    m = rng.random(3000)
    tree = build_octree(pos, leaf_size=8)
    nmass, ncom, _, _ = node_moments_sorted(tree, take(pos, tree.order), take(m, tree.order))
    s_a, s_b, s_c, s_e = moments4.SHIFT_TABLE
    r1 = moments4._raw_moments_tables(tree, pos, m, nmass, ncom, s_a, s_b, s_c, s_e, moments4._EXP)
    r2 = moments4.raw_moments4(tree, pos, m, nmass, ncom)
    assert np.array_equal(r1, r2)
    # the solver's variant over the tree-order copies: bitwise the same
    r3 = moments4.raw_moments4_sorted(tree, take(pos, tree.order), take(m, tree.order), nmass, ncom)
    assert np.array_equal(r1, r3)
    g_row, g_raw, g_c = moments4.GRAD_TABLE
    assert np.array_equal(moments4._grad_coeffs(r1, g_row, g_raw, g_c, moments4.NGRAD),
                          moments4.gradient_coefficients4(r2))
