"""Multipole moments to hexadecapole order (p = 4) for the walk's ``multipole_order=4``.

Raw Cartesian moments about each node's centre of mass ``z`` (the one of ``moments.node_moments``),

    M_abc = sum_k m_k y_x^a y_y^b y_z^c,     y = x_k - z,     a + b + c <= 4,

computed bottom-up: leaves from their particles, internal nodes by shifting their children's raw
moments to the parent's centre of mass with the binomial theorem,
``M_alpha(z_p) = sum_{beta <= alpha} C(alpha, beta) M_beta(z_c) (z_c - z_p)^(alpha - beta)``.

The exterior field of a node truncated after order p is (G = 1; the Taylor series of 1/|x - y| in
y, whose n-th derivative tensor of 1/r is traceless, so only the traceless part T^(n) of M^(n)
contributes; e.g. Dehnen 2014, Comput. Astrophys. Cosmol. 1, 1, eqs. 2-6; Applequist 1989,
J. Phys. A 22, 4303 for the detracer)

    Phi(x) = - sum_{n=0}^{p} P_n(x) / r^(2n+1),     P_n(x) = (2n-1)!!/n! T^(n)[x^n],
    T^(n)[x^n] = sum_k (-1)^k (2n-2k-1)!!/(2n-1)!! C(n, 2k) (2k-1)!! r^(2k) (tr^k M^(n))[x^(n-2k)]

with x = target - z, P_0 = M, P_1 = 0 about the centre of mass, and P_2 = Q[x, x]/2 the
quadrupole term of eq. 3.21 (Q of eq. 3.20 is 3 T^(2)). The acceleration is

    a(x) = - grad Phi = sum_n [ grad P_n / r^(2n+1) - (2n+1) P_n x / r^(2n+3) ],
    P_n = x . grad P_n / n    (Euler: P_n is homogeneous of degree n).

Each node stores the coefficients of grad P_n for n = 2, 3, 4 on the monomials of degree n - 1
(3 x (3 + 6 + 10) = 57 numbers, ``GRAD_TABLE``), which are linear in the raw moments; the map is
derived here at import time in exact rational arithmetic.
"""

from __future__ import annotations

from fractions import Fraction
from math import comb, factorial

import numpy as np
from numba import njit

from cloudsph.gravity._moment_kernels import grad_add, leaf_add, shift_add


def _dfact(k):
    r = 1
    while k > 1:
        r *= k
        k -= 2
    return r


def _midx(n):
    """Multi-indices (a, b, c) with a + b + c = n, in the fixed order of the tables."""
    return [(a, b, n - a - b) for a in range(n, -1, -1) for b in range(n - a, -1, -1)]


#: raw moments layout: orders 0..4, 35 multi-indices
RAW = [mi for n in range(5) for mi in _midx(n)]
_RIDX = {mi: i for i, mi in enumerate(RAW)}
NRAW = len(RAW)
#: gradient coefficients per node: (order n, component d, monomial beta of degree n - 1)
GRAD_ROWS = [(n, d, beta) for n in (2, 3, 4) for d in range(3) for beta in _midx(n - 1)]
NGRAD = len(GRAD_ROWS)  # 57


def _trk(beta, k):
    """(tr^k M)_beta as {raw index: coefficient}."""
    if k == 0:
        return {_RIDX[beta]: Fraction(1)}
    out = {}
    for d in range(3):
        b = list(beta)
        b[d] += 2
        for kk, v in _trk(tuple(b), k - 1).items():
            out[kk] = out.get(kk, 0) + v
    return out


def _poly_p(n):
    """P_n(x) as {monomial: {raw index: coefficient}} (module docstring)."""
    tot = {}
    for k in range(n // 2 + 1):
        coef = Fraction((-1) ** k * _dfact(2 * n - 2 * k - 1) * comb(n, 2 * k) * _dfact(2 * k - 1),
                        factorial(n))
        poly = {}
        for beta in _midx(n - 2 * k):
            mult = Fraction(factorial(n - 2 * k),
                            factorial(beta[0]) * factorial(beta[1]) * factorial(beta[2]))
            poly[beta] = {kk: coef * mult * v for kk, v in _trk(beta, k).items()}
        for _ in range(k):  # times r^2k
            new = {}
            for mono, lin in poly.items():
                for d in range(3):
                    mm = list(mono)
                    mm[d] += 2
                    dd = new.setdefault(tuple(mm), {})
                    for kk, v in lin.items():
                        dd[kk] = dd.get(kk, 0) + v
            poly = new
        for mono, lin in poly.items():
            dd = tot.setdefault(mono, {})
            for kk, v in lin.items():
                dd[kk] = dd.get(kk, 0) + v
    return tot


def _grad_table():
    """(row, raw index, coefficient) triples of the linear map raw moments -> grad P_n."""
    polys = {n: _poly_p(n) for n in (2, 3, 4)}
    out = []
    for row, (n, d, beta) in enumerate(GRAD_ROWS):
        b = list(beta)
        b[d] += 1
        for kk, v in sorted(polys[n].get(tuple(b), {}).items()):
            c = (beta[d] + 1) * v
            if c != 0:
                out.append((row, kk, float(c)))
    return (np.array([r for r, _, _ in out], dtype=np.int64),
            np.array([k for _, k, _ in out], dtype=np.int64),
            np.array([c for _, _, c in out]))


GRAD_TABLE = _grad_table()


def _shift_table():
    """(alpha, beta, binomial, exponent of the shift (3)) of the binomial shift of raw moments;
    beta of order 1 is left out (zero about a centre of mass)."""
    rows = []
    for ia, al in enumerate(RAW):
        if sum(al) < 2:
            continue
        for ib, be in enumerate(RAW):
            if sum(be) == 1 or any(be[d] > al[d] for d in range(3)):
                continue
            c = comb(al[0], be[0]) * comb(al[1], be[1]) * comb(al[2], be[2])
            rows.append((ia, ib, float(c), al[0] - be[0], al[1] - be[1], al[2] - be[2]))
    a = np.array(rows)
    return (a[:, 0].astype(np.int64), a[:, 1].astype(np.int64), a[:, 2].copy(),
            a[:, 3:6].astype(np.int64))


SHIFT_TABLE = _shift_table()
_EXP = np.array(RAW, dtype=np.int64)


def moment_kernel_source():
    """Python source of ``leaf_add(raw, i, m, y0, y1, y2)`` (a particle's moments about node i's
    centre of mass) and ``shift_add(raw, i, c, y0, y1, y2)`` (child c's moments shifted by y,
    eq. (3) of the shift table) written out as straight-line code: the terms and the order of
    the sums of the table loops of ``_raw_moments_tables`` (bitwise the same results), without
    the index-table loads (``python -m cloudsph.gravity.moments4 > _moment_kernels.py``)."""
    s_a, s_b, s_c, s_e = SHIFT_TABLE
    out = ['"""Generated by ``python -m cloudsph.gravity.moments4`` (moments4.py); do not edit."""',
           "# ruff: noqa: E501", "", "from numba import njit", ""]

    def powers():
        lines = []
        for d in range(3):
            lines.append(f"    p{d}1 = y{d}")
            for e in range(2, 5):
                lines.append(f"    p{d}{e} = p{d}{e - 1} * y{d}")
        return lines

    def pw(d, e):
        return "1.0" if e == 0 else f"p{d}{e}"

    out += ["", "@njit(cache=True, fastmath=False, inline=\"always\")",
            "def leaf_add(raw, i, m, y0, y1, y2):",
            '    """raw[i, q] += m y^n_q for the moments of order 2..4."""']
    out += powers()
    for q in range(4, len(RAW)):
        e = RAW[q]
        out.append(f"    raw[i, {q}] += m * {pw(0, e[0])} * {pw(1, e[1])} * {pw(2, e[2])}")
    out += ["", "", "@njit(cache=True, fastmath=False, inline=\"always\")",
            "def shift_add(raw, i, c, y0, y1, y2):",
            '    """raw[i] += child c\'s moments shifted by y (binomial shift)."""']
    out += powers()
    for t in range(s_a.shape[0]):
        e = s_e[t]
        out.append(f"    raw[i, {s_a[t]}] += {float(s_c[t])!r} * raw[c, {s_b[t]}] * {pw(0, e[0])} * "
                   f"{pw(1, e[1])} * {pw(2, e[2])}")
    g_row, g_raw, g_c = GRAD_TABLE
    out += ["", "", "@njit(cache=True, fastmath=False, inline=\"always\")",
            "def grad_add(out, raw, i):",
            '    """out[i] += the gradient coefficients of node i\'s raw moments (GRAD_TABLE)."""']
    for t in range(g_row.shape[0]):
        out.append(f"    out[i, {g_row[t]}] += {float(g_c[t])!r} * raw[i, {g_raw[t]}]")
    return "\n".join(out) + "\n"


@njit(cache=True, fastmath=False)
def _grad_coeffs_gen(raw, ngrad):
    """``_grad_coeffs`` with the generated kernel (bitwise the same)."""
    out = np.zeros((raw.shape[0], ngrad))
    for i in range(raw.shape[0]):
        grad_add(out, raw, i)
    return out


@njit(cache=True, fastmath=False)
def _raw_moments(tree, pos, mass, nmass, ncom):
    """``_raw_moments_tables`` with the generated straight-line kernels (bitwise the same)."""
    m_nodes = tree.node_start.shape[0]
    raw = np.zeros((m_nodes, NRAW))
    for i in range(m_nodes - 1, -1, -1):
        raw[i, 0] = nmass[i]
        if nmass[i] == 0.0:
            continue
        if tree.node_is_leaf[i]:
            b = tree.node_start[i]
            for k in range(b, b + tree.node_count[i]):
                p = tree.order[k]
                leaf_add(raw, i, mass[p], pos[p, 0] - ncom[i, 0], pos[p, 1] - ncom[i, 1],
                         pos[p, 2] - ncom[i, 2])
        else:
            c = i + 1
            end = tree.node_skip[i]
            while c < end:
                shift_add(raw, i, c, ncom[c, 0] - ncom[i, 0], ncom[c, 1] - ncom[i, 1],
                          ncom[c, 2] - ncom[i, 2])
                c = tree.node_skip[c]
    return raw


@njit(cache=True, fastmath=False)
def _raw_moments_tables(tree, pos, mass, nmass, ncom, s_a, s_b, s_c, s_e, exps):
    """The raw moments by the index tables (the reference of the generated kernels)."""
    m_nodes = tree.node_start.shape[0]
    raw = np.zeros((m_nodes, exps.shape[0]))
    pw = np.empty((3, 5))
    for i in range(m_nodes - 1, -1, -1):
        raw[i, 0] = nmass[i]
        if nmass[i] == 0.0:
            continue
        if tree.node_is_leaf[i]:
            b = tree.node_start[i]
            for k in range(b, b + tree.node_count[i]):
                p = tree.order[k]
                for d in range(3):
                    y = pos[p, d] - ncom[i, d]
                    pw[d, 0] = 1.0
                    for e in range(1, 5):
                        pw[d, e] = pw[d, e - 1] * y
                for q in range(4, exps.shape[0]):
                    raw[i, q] += mass[p] * pw[0, exps[q, 0]] * pw[1, exps[q, 1]] * pw[2, exps[q, 2]]
        else:
            c = i + 1
            end = tree.node_skip[i]
            while c < end:
                for d in range(3):
                    y = ncom[c, d] - ncom[i, d]
                    pw[d, 0] = 1.0
                    for e in range(1, 5):
                        pw[d, e] = pw[d, e - 1] * y
                for t in range(s_a.shape[0]):
                    raw[i, s_a[t]] += (s_c[t] * raw[c, s_b[t]] * pw[0, s_e[t, 0]]
                                       * pw[1, s_e[t, 1]] * pw[2, s_e[t, 2]])
                c = tree.node_skip[c]
    return raw


@njit(cache=True, fastmath=False)
def _grad_coeffs(raw, g_row, g_raw, g_c, ngrad):
    out = np.zeros((raw.shape[0], ngrad))
    for i in range(raw.shape[0]):
        for t in range(g_row.shape[0]):
            out[i, g_row[t]] += g_c[t] * raw[i, g_raw[t]]
    return out


def raw_moments4(tree, pos, mass, nmass, ncom):
    """Raw moments ``M_abc`` (a + b + c <= 4, layout ``RAW``) of every node about its centre of
    mass ``ncom`` (from ``moments.node_moments``); ``pos``, ``mass`` in the caller's order."""
    return _raw_moments(tree, pos, mass, nmass, ncom)


@njit(cache=True, fastmath=False)
def raw_moments4_sorted(tree, spos, smass, nmass, ncom):
    """:func:`raw_moments4` from ``spos = pos[tree.order]``, ``smass = mass[tree.order]`` (the
    copies in tree order that the solver holds): the same sums in the same order, bitwise the
    same moments, but the leaves read their particles contiguously instead of through
    ``tree.order`` (3-4x less time at N = 1e5: the gathers were most of it, and a sub-step
    pays this pass over all N)."""
    m_nodes = tree.node_start.shape[0]
    raw = np.zeros((m_nodes, NRAW))
    for i in range(m_nodes - 1, -1, -1):
        raw[i, 0] = nmass[i]
        if nmass[i] == 0.0:
            continue
        if tree.node_is_leaf[i]:
            b = tree.node_start[i]
            for k in range(b, b + tree.node_count[i]):
                leaf_add(raw, i, smass[k], spos[k, 0] - ncom[i, 0], spos[k, 1] - ncom[i, 1],
                         spos[k, 2] - ncom[i, 2])
        else:
            c = i + 1
            end = tree.node_skip[i]
            while c < end:
                shift_add(raw, i, c, ncom[c, 0] - ncom[i, 0], ncom[c, 1] - ncom[i, 1],
                          ncom[c, 2] - ncom[i, 2])
                c = tree.node_skip[c]
    return raw


def gradient_coefficients4(raw):
    """The 57 coefficients of grad P_n (n = 2, 3, 4; layout ``GRAD_ROWS``) of every node."""
    return _grad_coeffs_gen(raw, NGRAD)


if __name__ == "__main__":
    print(moment_kernel_source(), end="")
