"""The tree field at a few target points (gravity/points.py) against the direct sum of
sinks/gravity.py (the sinks' gas field)."""

import numpy as np
import pytest

from cloudsph.errors import InputError
from cloudsph.gravity.points import point_field
from cloudsph.sinks.gravity import gas_on_sinks
from cloudsph.tree.octree import build_octree


def _plummer(n, seed=0):
    rng = np.random.default_rng(seed)
    r = 1.0 / np.sqrt(rng.uniform(size=n) ** (-2.0 / 3.0) - 1.0)
    u = rng.normal(size=(n, 3))
    x = r[:, None] * u / np.linalg.norm(u, axis=1)[:, None]
    return x, np.full(n, 1.0 / n), 0.01 * (1.0 + r)


def _field(x, m, h, t, th, theta, moved=None):
    tree = build_octree(x, 8)
    xs = x if moved is None else moved
    o = tree.order
    return point_field(tree, xs[o], m[o], h[o], t, th, theta)


def test_point_field_converges_to_the_direct_sum():
    """Plummer sphere of 20 000: targets inside the core, at particles (their neighbourhood
    within the pair kernel) and outside (not at the centre, where the net force nearly cancels
    and a relative error means little). Max relative force error (measured 1.8e-4 / 1.5e-3 /
    2.4e-3) asserted < 5e-4, 3e-3, 5e-3 at theta 0.3 / 0.45 / 0.6; potentials < 1e-4;
    theta -> 0 opens every node: the direct sum, 1e-12."""
    x, m, h = _plummer(20_000)
    t = np.vstack([[0.1, 0.05, 0.0], [0.3, -0.1, 0.2], x[5] + 1e-4, x[17], [4.0, 1.0, 0.0]])
    th = np.full(len(t), 0.003)
    ad, pd = gas_on_sinks(t, np.ones(len(t)), th, x, m, h)
    for theta, tol in ((0.3, 5e-4), (0.45, 3e-3), (0.6, 5e-3)):
        a, p, nint = _field(x, m, h, t, th, theta)
        err = np.linalg.norm(a - ad, axis=1) / np.linalg.norm(ad, axis=1)
        assert err.max() < tol, (theta, err)
        assert np.abs(p / pd - 1.0).max() < 1e-4
        assert np.all(nint < len(x))
    a, p, nint = _field(x, m, h, t, th, 1e-6)
    np.testing.assert_allclose(a, ad, rtol=1e-12, atol=0)
    np.testing.assert_allclose(p, pd, rtol=1e-12)


def test_point_field_with_a_tree_of_earlier_positions():
    """The topology of a tree built at other positions (the kept tree of an earlier step): the
    boxes and moments are refreshed from the current positions, so the error stays bounded."""
    x, m, h = _plummer(20_000, seed=3)
    rng = np.random.default_rng(1)
    moved = x + rng.normal(size=x.shape) * 0.01
    t = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0]])
    th = np.full(2, 0.003)
    ad, _ = gas_on_sinks(t, np.ones(2), th, moved, m, h)
    a, _, _ = _field(x, m, h, t, th, 0.45, moved=moved)
    err = np.linalg.norm(a - ad, axis=1) / np.linalg.norm(ad, axis=1)
    assert err.max() < 4e-3


def test_point_field_rejects_bad_input():
    x, m, h = _plummer(100)
    tree = build_octree(x, 8)
    with pytest.raises(InputError, match="spos"):
        point_field(tree, x[:50], m, h, x[:1], 0.01)
    with pytest.raises(InputError, match="theta"):
        point_field(tree, x[tree.order], m, h, x[:1], 0.01, theta=0.0)
