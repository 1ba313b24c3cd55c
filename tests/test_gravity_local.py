"""Far-field local expansion of the tree walk (gravity/walk.py ``local_add``/``local_eval``).

The group walk may put a node far from the whole target group into a third-order Taylor
expansion of its multipole field about the group centre. These tests check the expansion
against the multipole field of eqs. 3.21-3.22 written out here, its convergence order, and its
effect on the tree forces (accuracy kept, far-field path really taken).
"""

import numpy as np
import pytest

import cloudsph.gravity as grav
from cloudsph.gravity import accelerations, direct_accelerations
from cloudsph.gravity.walk import local_add, local_eval
from gravity_cases import adaptive_h, plummer, rel_err


def multipole_field(mass, q6, x):
    """Potential and acceleration of eqs. 3.21-3.22 at x (relative to the centre of mass)."""
    q = np.array([[q6[0], q6[3], q6[4]], [q6[3], q6[1], q6[5]], [q6[4], q6[5], q6[2]]])
    r = np.linalg.norm(x)
    qx = q @ x
    xqx = x @ qx
    phi = -mass / r - 0.5 * xqx / r**5
    acc = -mass * x / r**3 + qx / r**5 - 2.5 * xqx * x / r**7
    return phi, acc


def traceless_quadrupole(rng, k=30):
    """Q_ij = sum m (3 x_i x_j - r^2 d_ij) of a random point set about its centre of mass."""
    p = rng.normal(size=(k, 3)) * np.array([1.0, 0.6, 0.3])
    w = rng.random(k)
    p -= (w[:, None] * p).sum(0) / w.sum()
    q = 3 * np.einsum("k,ki,kj->ij", w, p, p) - np.eye(3) * np.sum(w * np.sum(p * p, 1))
    return w.sum(), np.array([q[0, 0], q[1, 1], q[2, 2], q[0, 1], q[0, 2], q[1, 2]])


@pytest.mark.parametrize("with_quadrupole", [False, True])
def test_local_expansion_is_third_order(with_quadrupole):
    """Error of the expansion about c at offset eps * u: potential ~ eps^4, acceleration ~ eps^3.

    At eps = 0 it is the multipole field itself (to round-off)."""
    rng = np.random.default_rng(7)
    mass, q6 = traceless_quadrupole(rng)
    if not with_quadrupole:
        q6 = np.zeros(6)
    centre = np.array([7.0, -4.0, 3.0])  # expansion centre relative to the source's com
    G = np.zeros(20)
    local_add(G, mass, *centre, *q6)
    phi0, a0 = multipole_field(mass, q6, centre)
    p, ax, ay, az = local_eval(G, 0.0, 0.0, 0.0)
    assert p == pytest.approx(phi0, rel=1e-13)
    np.testing.assert_allclose([ax, ay, az], a0, rtol=1e-12)
    for u in rng.normal(size=(5, 3)):
        u /= np.linalg.norm(u)
        err = {}
        for eps in (0.4, 0.2):
            d = eps * u
            phi, acc = multipole_field(mass, q6, centre + d)
            p, ax, ay, az = local_eval(G, *d)
            err[eps] = (abs(p - phi), np.linalg.norm(np.array([ax, ay, az]) - acc))
        assert 12.0 < err[0.4][0] / err[0.2][0] < 20.0   # 2^4
        assert 6.0 < err[0.4][1] / err[0.2][1] < 10.0    # 2^3


def test_local_expansion_sums_sources():
    """The expansion is linear in the sources (two sources in one expansion = the sum of two
    expansions), and at a small offset it matches the sum of the exact fields to the
    third-order truncation (|d|/r)^3 ~ 3e-7 here."""
    rng = np.random.default_rng(8)
    m1, q1 = traceless_quadrupole(rng)
    m2, q2 = traceless_quadrupole(rng)
    c1, c2 = np.array([9.0, 1.0, -2.0]), np.array([-3.0, 8.0, 5.0])
    G, G1, G2 = np.zeros(20), np.zeros(20), np.zeros(20)
    local_add(G, m1, *c1, *q1)
    local_add(G, m2, *c2, *q2)
    local_add(G1, m1, *c1, *q1)
    local_add(G2, m2, *c2, *q2)
    np.testing.assert_allclose(G, G1 + G2, rtol=1e-14, atol=1e-14 * np.abs(G).max())
    d = np.array([0.05, -0.03, 0.02])
    p, ax, ay, az = local_eval(G, *d)
    f1, f2 = multipole_field(m1, q1, c1 + d), multipole_field(m2, q2, c2 + d)
    assert p == pytest.approx(f1[0] + f2[0], rel=1e-8)
    np.testing.assert_allclose([ax, ay, az], f1[1] + f2[1], rtol=3e-6)


def test_tree_with_local_expansion_keeps_its_accuracy():
    """N = 2e4 Plummer sphere, theta = 0.45 with quadrupoles: the default theta_local takes a
    large part of the far field into the group expansions and leaves the 99th-percentile error
    within 1.3x of the plain walk's (theta_local = 0); a cruder theta_local = 0.3 is visibly
    worse (measured: 1.12e-4, 1.12e-4, 3.1e-3; the truncation error grows as theta_local^3).
    The far-field path is really taken (sources counted in the expansions)."""
    rng = np.random.default_rng(9)
    n = 20_000
    pos = plummer(n, rng)
    m = np.full(n, 1.0 / n)
    h = adaptive_h(pos)
    sel = rng.choice(n, size=1500, replace=False)
    ref, pref = direct_accelerations(pos, m, h, targets=sel)
    p99 = {}
    far = {}
    for thl in (0.0, grav.THETA_LOCAL, 0.3):
        a, p = accelerations(pos, m, h, theta=0.45, theta_local=thl)
        far[thl] = grav.last_interaction_counts[2]
        p99[thl] = np.percentile(rel_err(a[sel], ref), 99)
        assert np.percentile(np.abs(p[sel] / pref - 1), 99) < p99[thl]
        ma = m[:, None] * a
        assert np.linalg.norm(ma.sum(0)) / np.linalg.norm(ma, axis=1).sum() < 1e-3
    assert far[0.0] == 0 and far[grav.THETA_LOCAL] > 100
    assert p99[grav.THETA_LOCAL] < 1.3 * p99[0.0]
    assert p99[0.3] > 3.0 * p99[0.0]
