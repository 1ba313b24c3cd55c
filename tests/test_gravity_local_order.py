"""Hierarchical far-field Taylor expansions (``local_order``, walkfmm.py, taylor.py).

The derivative tensors of 1/r against closed forms and Laplace's equation, the generated kernels
against the index tables (and the generated file against its generator), the multipole-to-local
truncation error against the direct sum (falls as (size / distance)^(p+1)), the local-to-local
shift (exact), and the forces on Plummer and uniform spheres against the direct sum (numbers
measured 2026-12-20), softened pairs, masks, sinks, threads and input checks.
"""

import math
from pathlib import Path

import numpy as np
import pytest

import cloudsph.gravity as grav
from cloudsph.config import GravitySection
from cloudsph.errors import InputError
from cloudsph.gravity import _taylor_kernels as tk
from cloudsph.gravity import accelerations, direct_accelerations
from cloudsph.gravity.moments4 import RAW
from cloudsph.gravity.taylor import (
    derivatives,
    kernel_source,
    l2l,
    local_field,
    m2l,
    multi_indices,
    source_coefficients,
    tables,
)
from gravity_cases import adaptive_h, on_1_and_2_threads, plummer, rel_err, uniform_sphere

KW = dict(theta=0.9, multipole_order=4, local_order=6)


def _D(p, r):
    (ptr, src, axis, coef), *_, nk = tables(p)
    D = np.empty(nk)
    derivatives(D, r[0], r[1], r[2], ptr, src, axis, coef)
    return D, {k: i for i, k in enumerate(multi_indices(p))}


def test_derivative_tensors():
    """D_xx = 3x^2/r^5 - 1/r^3, D_xyz = -15 xyz/r^7, D_xxxx = 105 x^4/r^9 - 90 x^2/r^7 + 9/r^5
    to 1e-14; every D of order 2..8 traceless (Laplace) to 1e-13 of its scale."""
    r = np.array([0.7, -1.3, 0.4])
    x, y, z = r
    rr = np.linalg.norm(r)
    D, pos = _D(8, r)
    assert abs(D[pos[(2, 0, 0)]] - (3 * x * x / rr**5 - 1 / rr**3)) < 1e-14
    assert abs(D[pos[(1, 1, 1)]] + 15 * x * y * z / rr**7) < 1e-14
    assert abs(D[pos[(4, 0, 0)]] - (105 * x**4 / rr**9 - 90 * x * x / rr**7 + 9 / rr**5)) < 1e-13
    for m in multi_indices(6):
        lap = sum(D[pos[(m[0] + 2 * (d == 0), m[1] + 2 * (d == 1), m[2] + 2 * (d == 2))]]
                  for d in range(3))
        scale = math.factorial(sum(m) + 2) / rr ** (sum(m) + 3)
        assert abs(lap) < 1e-13 * scale, m


def test_generated_kernels_match_tables_and_generator():
    """_taylor_kernels.py is the generator's output; its m2l/l2l/field equal the table loops to
    roundoff (the kernels may fuse multiply-adds)."""
    path = Path(tk.__file__)
    assert path.read_text(encoding="utf-8") == kernel_source()
    rng = np.random.default_rng(2)
    mt = rng.normal(size=len(RAW))
    for p in (4, 5, 6):
        dtab, (mk, mn, mkn), (msrc, maxis, mdiv), (lj, lk, lkj), ev, nk = tables(p)
        L1 = np.zeros(nk)
        L2 = np.zeros(nk)
        D = np.empty(nk)
        m2l(L1, mt, 1.1, -0.8, 2.0, D, *dtab, mk, mn, mkn)
        getattr(tk, f"m2l{p}")(L2, mt, 1.1, -0.8, 2.0)
        np.testing.assert_allclose(L2, L1, rtol=1e-12, atol=1e-14 * np.abs(L1).max())
        S1 = np.empty(nk)
        S2 = np.empty(nk)
        T = np.empty(nk)
        l2l(S1, L1, 0.1, 0.2, -0.3, T, msrc, maxis, mdiv, lj, lk, lkj)
        getattr(tk, f"l2l{p}")(S2, L1, 0.1, 0.2, -0.3)
        np.testing.assert_allclose(S2, S1, rtol=1e-12, atol=1e-14 * np.abs(S1).max())
        f1 = np.array(local_field(L1, 0.05, -0.1, 0.07, T, msrc, maxis, mdiv, ev))
        f2 = np.array(getattr(tk, f"field{p}")(L1, 0.05, -0.1, 0.07))
        np.testing.assert_allclose(f2, f1, rtol=1e-12)
        # the batched M2L (sources in columns) equals the single-source terms summed in turn
        nb = 37
        mts = rng.normal(size=(nb, len(RAW)))
        R = rng.normal(size=(nb, 3)) + np.array([2.0, -1.5, 1.0])
        L3 = np.zeros(nk)
        for b in range(nb):
            getattr(tk, f"m2l{p}")(L3, mts[b], *R[b])
        L4 = np.zeros(nk)
        getattr(tk, f"m2lb{p}")(L4, np.ascontiguousarray(mts.T), *(np.ascontiguousarray(R[:, d])
                                                                  for d in range(3)), nb)
        np.testing.assert_allclose(L4, L3, rtol=1e-12, atol=1e-14 * np.abs(L3).max())


def _cluster_m2l_errors(p, dists):
    """Relative acceleration errors of one cluster (40 particles, radius ~0.3) expanded about a
    point at distance d and evaluated 0.3 from it, against the direct sum."""
    rng = np.random.default_rng(3)
    cl = rng.normal(size=(40, 3)) * 0.15
    cm = rng.random(40)
    z = (cm[:, None] * cl).sum(0) / cm.sum()
    y = cl - z
    raw = np.array([[np.sum(cm * y[:, 0] ** a * y[:, 1] ** b * y[:, 2] ** c)
                     for a, b, c in RAW]])
    mt = source_coefficients(raw)[0]
    dtab, (mk, mn, mkn), (msrc, maxis, mdiv), _, ev, nk = tables(p)
    u = np.array([1.0, 0.4, -0.3]) / np.linalg.norm([1.0, 0.4, -0.3])
    delta = np.array([-0.1, 0.2, 0.2])
    out = []
    for d in dists:
        c = z + d * u
        L = np.zeros(nk)
        m2l(L, mt, *(c - z), np.empty(nk), *dtab, mk, mn, mkn)
        _, gx, gy, gz = local_field(L, *delta, np.empty(nk), msrc, maxis, mdiv, ev)
        x = c + delta - cl
        ref = -(cm[:, None] * x / np.linalg.norm(x, axis=1)[:, None] ** 3).sum(0)
        out.append(np.linalg.norm(np.array([gx, gy, gz]) - ref) / np.linalg.norm(ref))
    return np.array(out)


@pytest.mark.parametrize("p", [4, 5, 6])
def test_m2l_truncation_order(p):
    """Doubling the distance divides the M2L acceleration error by ~2^q, q = min(p, 5): the
    local polynomial's gradient is truncated after order p - 1 (error ~(r_A/R)^p), the
    source's moments after order 4 (~(b_B/R)^5). Measured at d = 4, 8, 16: 15.8, 16.0 (p = 4),
    31.4, 31.8 (p = 5), 34.1, 32.7 (p = 6)."""
    e = _cluster_m2l_errors(p, (4.0, 8.0, 16.0))
    ratio = e[:-1] / e[1:]
    print(p, e, ratio)
    q = min(p, 5)
    assert np.all((ratio > 0.85 * 2 ** q) & (ratio < 1.15 * 2 ** q)), ratio


def test_l2l_is_exact():
    """The shifted polynomial evaluated at delta - t equals the original at delta (1e-13)."""
    rng = np.random.default_rng(4)
    for p in (4, 5, 6):
        *_, nk = tables(p)
        L = rng.normal(size=nk)
        S = np.empty(nk)
        getattr(tk, f"l2l{p}")(S, L, 0.2, -0.1, 0.15)
        f = getattr(tk, f"field{p}")
        a = np.array(f(L, 0.3, 0.1, -0.2))
        b = np.array(f(S, 0.1, 0.2, -0.35))
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-13)


@pytest.fixture(scope="module", params=["plummer", "uniform"])
def sphere_1e4(request):
    rng = np.random.default_rng(12)
    n = 10_000
    pos = plummer(n, rng) if request.param == "plummer" else uniform_sphere(n, rng)
    m = np.full(n, 1.0 / n)
    h = adaptive_h(pos)
    ad, pd = direct_accelerations(pos, m, h)
    return request.param, pos, m, h, ad, pd


def test_local_order_against_direct(sphere_1e4):
    """At theta = 0.9, local order 6, theta_cell 0.45 the 99th-percentile force error is below the
    theta = 0.45 quadrupole walk's by 20 % or more (measured at N = 1e4: Plummer 8.2e-5 against
    1.24e-4, uniform 1.15e-4 against 1.79e-4); the potential to 3e-5; at theta 0.5 and
    theta_cell 0.3 at least twice as accurate (convergence)."""
    name, pos, m, h, ad, pd = sphere_1e4
    a2, _ = accelerations(pos, m, h, theta=0.45)
    e2 = np.percentile(rel_err(a2, ad), 99)
    a, p = accelerations(pos, m, h, **KW)
    e = np.percentile(rel_err(a, ad), 99)
    print(name, e2, e, grav.last_interaction_counts)
    assert e < 0.8 * e2
    assert np.percentile(np.abs(p / pd - 1), 99) < 3e-5
    at, _ = accelerations(pos, m, h, theta=0.5, multipole_order=4, local_order=6, theta_cell=0.3)
    assert np.percentile(rel_err(at, ad), 99) < e / 2


def test_local_order_pairs_masks_sinks_threads():
    rng = np.random.default_rng(5)
    n = 4000
    pos = plummer(n, rng)
    m = rng.random(n) / n
    h = adaptive_h(pos)
    a, _ = accelerations(pos, m, h, group_size=64, **KW)
    ad_all, _ = direct_accelerations(pos, m, h)
    assert np.percentile(rel_err(a, ad_all), 99) < 2e-4
    # a clump whose pairs all overlap in softening: exactly the direct softened sums
    clump = rng.random((300, 3))
    mc = rng.random(300) / 300
    hc = 1.0 + rng.random(300)
    ac, pc = accelerations(clump, mc, hc, **KW)
    acd, pcd = direct_accelerations(clump, mc, hc)
    np.testing.assert_allclose(ac, acd, rtol=1e-10, atol=1e-13 * np.abs(acd).max())
    np.testing.assert_allclose(pc, pcd, rtol=1e-13)
    # masks and a sink
    gmask = rng.random(n) > 0.2
    active = rng.random(n) > 0.9
    sink = (np.array([[0.5, 0.1, -0.2]]), np.array([0.3]), np.array([0.05]))
    am, pm = accelerations(pos, m, h, active=active, gravitating=gmask, extra_sources=sink,
                           group_size=64, **KW)
    ad, _ = direct_accelerations(pos, m, h, gravitating=gmask, extra_sources=sink)
    feel = active & gmask
    assert np.all(am[~feel] == 0) and np.all(pm[~feel] == 0)
    assert np.percentile(rel_err(am[feel], ad[feel]), 99) < 2e-4
    # bitwise identical for 1 and 2 threads and repeated calls
    (a1, p1), (a2, p2) = on_1_and_2_threads(
        lambda: accelerations(pos, m, h, group_size=64, **KW))
    assert np.array_equal(a1, a2) and np.array_equal(p1, p2) and np.array_equal(a1, a)


def test_local_order_bad_input():
    pos = np.arange(12.0).reshape(4, 3)
    m, h = np.ones(4), np.ones(4)
    for kw in (dict(local_order=3, multipole_order=4), dict(local_order=6),
               dict(local_order=6, multipole_order=4, pair_softening="max"),
               dict(local_order=6, multipole_order=4, criterion="relative")):
        with pytest.raises(InputError, match="local_order"):
            accelerations(pos, m, h, **kw)
    with pytest.raises(InputError, match="theta_cell"):
        accelerations(pos, m, h, multipole_order=4, local_order=6, theta_cell=1.5)
    with pytest.raises(InputError, match="near_block"):
        accelerations(pos, m, h, multipole_order=4, local_order=6, near_block=-1)
    with pytest.raises(InputError, match="gravity.local_order"):
        GravitySection(local_order=6)
    with pytest.raises(InputError, match="gravity.local_order"):
        GravitySection(local_order=6, multipole_order=4, opening="error")
    assert GravitySection(local_order=6, multipole_order=4).local_order == 6


def test_run_with_local_order():
    """``[gravity] local_order = 6`` reaches the solver in a run (the stepper's kept tree,
    leaf size 8, active masks): forces against the direct sum to the bound of the order-4 run
    test (4e-4), and different from the order-4 walk's without it (the key took effect)."""
    import dataclasses

    import cloudsph

    sim = cloudsph.Simulation.from_preset(
        "evrard", n_gas=3000, overrides={"gravity.multipole_order": 4, "gravity.theta": 0.9,
                                         "gravity.local_order": 6})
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
    a4, _ = accelerations(pos, mass, h, theta=0.9, active=active, leaf_size=8, multipole_order=4)
    assert not np.array_equal(a4[idx], acc[idx])
    a6, _ = accelerations(pos, mass, h, theta=0.9, active=active, leaf_size=8, multipole_order=4,
                          local_order=6)
    np.testing.assert_allclose(acc[idx], a6[idx], rtol=1e-12, atol=1e-12 * np.abs(a6).max())
