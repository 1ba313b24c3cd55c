"""Sink time steps (thesis §3.4.1 criteria carried over to sinks), G = 1 default.

A sink takes the smallest of

* ``dt_gas``: the smallest step of the gas within ``neighbourhood * R_sink`` of it (the sink is
  integrated with the gas that it swallows and that orbits it);
* ``dt_a = C_a sqrt(h_s / |a_s|)``: the force criterion of eq. 3.49 with the sink softening length
  h_s in place of the smoothing length;
* ``dt_orb = eta * min_k t_orb(s, k)`` over the other sinks k, with

      t_orb = 1 / sqrt(G (m_s + m_k) phi'(r, h_sk) / r)                  (= sqrt(r^3 / (G (m_s+m_k))))

  the inverse orbital angular frequency of a circular orbit in the softened pair potential; for
  r >= 2 h_sk it is exactly ``sqrt(r^3 / (G (m_1 + m_2)))`` (an orbital period is 2 pi t_orb), and
  inside the kernel it stays finite (``>= sqrt(3 h^3 / (4 G M))``). Default eta = 0.02
  (~ 314 steps per circular orbit; the leapfrog binary test keeps the energy to < 1e-3 over
  10 orbits with it, see docs/numerics/sinks.md).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import cgutils, types
from numba.extending import intrinsic

from cloudsph.boundaries import Box
from cloudsph.errors import InputError
from cloudsph.gravity.softening import force_over_r
from cloudsph.sinks.gravity import PAIR_RULES
from cloudsph.tree.neighbours import ball_neighbours

ETA_ORBIT = 0.02
FORCE_FACTOR = 0.25


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (IEEE 754 fused multiply-add, LLVM's ``llvm.fma.f64``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                            "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True, fastmath=False)
def norm3(dx, dy, dz):
    """|d| with the bits of ``np.linalg.norm`` of a 3-vector here: numpy's ``x.dot(x)`` goes to
    OpenBLAS's ``ddot``, whose short-vector loop is the fused chain
    ``fma(dz, dz, fma(dy, dy, dx * dx))`` (checked bit for bit on 10^5 random vectors in
    tests/test_sinks_subcycle.py), then the square root."""
    return np.sqrt(_fma(dz, dz, _fma(dy, dy, dx * dx)))


@njit(cache=True, fastmath=False)
def norm3_einsum(ax, ay, az):
    """|a| with the bits of ``np.sqrt(np.einsum("ij,ij->i", a, a))`` for 3-vectors here
    (numpy's two-lane sum: ``(ax^2 + az^2) + ay^2``; checked in tests/test_sinks_subcycle.py)."""
    return np.sqrt((ax * ax + az * az) + ay * ay)


@njit(cache=True, fastmath=False)
def min_inner_timestep(pos, m, h, acc, eta, force_factor):
    """``min_s min(eta t_orb(s), C_a sqrt(h_s / |a_s|))``: the minimum of
    :func:`orbit_timesteps` (pair rule "mean", G = 1) and :func:`acceleration_timesteps` with the
    same arithmetic, compiled (no Python per sink pair); inf when neither bounds the step, 0 when
    two unsoftened sinks coincide."""
    s = pos.shape[0]
    dt = np.inf
    for a in range(s):
        for b in range(s):
            if a == b:
                continue
            r = norm3(pos[a, 0] - pos[b, 0], pos[a, 1] - pos[b, 1], pos[a, 2] - pos[b, 2])
            hab = 0.5 * (h[a] + h[b])
            if r == 0.0 and hab == 0.0:
                return 0.0
            w2 = (m[a] + m[b]) * force_over_r(r, hab)
            if w2 > 0:
                dt = min(dt, eta / np.sqrt(w2))
    for a in range(s):
        am = norm3_einsum(acc[a, 0], acc[a, 1], acc[a, 2])
        if am > 0:
            dt = min(dt, force_factor * np.sqrt(h[a] / am))
    return dt


def orbit_timesteps(positions, masses, softening, eta=ETA_ORBIT, pair_softening="mean", G=1.0):
    """``eta * min_k t_orb`` for each sink (inf for a single sink); see module docstring."""
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    s = pos.shape[0]
    m = np.asarray(masses, dtype=np.float64)
    h = np.broadcast_to(np.asarray(softening, dtype=np.float64), (s,))
    if not (float(eta) > 0):
        raise InputError(f"eta_orbit: got {eta}; allowed: > 0")
    if pair_softening not in PAIR_RULES:
        raise InputError(f"pair_softening: got {pair_softening!r}; allowed: {sorted(PAIR_RULES)}")
    dt = np.full(s, np.inf)
    for a in range(s):
        for b in range(s):
            if a == b:
                continue
            r = float(np.linalg.norm(pos[a] - pos[b]))
            hab = 0.5 * (h[a] + h[b]) if pair_softening == "mean" else max(h[a], h[b])
            if r == 0.0 and hab == 0.0:
                return np.zeros(s)
            w2 = G * (m[a] + m[b]) * force_over_r(r, hab)
            if w2 > 0:
                dt[a] = min(dt[a], float(eta) / np.sqrt(w2))
    return dt


def acceleration_timesteps(accelerations, softening, force_factor=FORCE_FACTOR):
    """``C_a sqrt(h_s / |a_s|)`` (eq. 3.49 with the sink softening length); inf where a = 0."""
    a = np.sqrt(np.einsum("ij,ij->i", np.asarray(accelerations, dtype=np.float64).reshape(-1, 3),
                          np.asarray(accelerations, dtype=np.float64).reshape(-1, 3)))
    h = np.broadcast_to(np.asarray(softening, dtype=np.float64), a.shape)
    with np.errstate(divide="ignore"):
        return np.where(a > 0, float(force_factor) * np.sqrt(h / np.where(a > 0, a, 1.0)), np.inf)


def gas_timesteps(sink_positions, sink_radii, gas_positions, gas_dt, neighbourhood=2.0,
                  box: Box | None = None):
    """The smallest gas step within ``neighbourhood * R_sink`` of each sink (inf if none)."""
    sp = np.asarray(sink_positions, dtype=np.float64).reshape(-1, 3)
    gdt = np.asarray(gas_dt, dtype=np.float64)
    dt = np.full(sp.shape[0], np.inf)
    if sp.shape[0] == 0 or gdt.size == 0:
        return dt
    off, idx = ball_neighbours(gas_positions, sp, float(neighbourhood) * np.asarray(sink_radii),
                               box=box)
    for k in range(sp.shape[0]):
        sel = idx[off[k]:off[k + 1]]
        if sel.size:
            dt[k] = float(gdt[sel].min())
    return dt


def sink_timesteps(sink_positions, sink_masses, sink_radii, softening, *, accelerations=None,
                   gas_positions=None, gas_dt=None, eta=ETA_ORBIT, force_factor=FORCE_FACTOR,
                   neighbourhood=2.0, pair_softening="mean", box: Box | None = None, G=1.0):
    """Per-sink step: min(dt_gas, dt_a, dt_orb) (module docstring); criteria whose inputs are
    not given are left out."""
    dt = orbit_timesteps(sink_positions, sink_masses, softening, eta, pair_softening, G)
    if accelerations is not None:
        dt = np.minimum(dt, acceleration_timesteps(accelerations, softening, force_factor))
    if gas_positions is not None and gas_dt is not None:
        dt = np.minimum(dt, gas_timesteps(sink_positions, sink_radii, gas_positions, gas_dt,
                                          neighbourhood, box))
    return dt
