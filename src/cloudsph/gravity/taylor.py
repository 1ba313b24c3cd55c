"""Cartesian Taylor (local) expansions of order p of the gravitational potential, G = 1.

Used by ``walkfmm.py`` (the walk's ``local_order`` option). Multi-index notation: for
``k = (a, b, c)``, ``|k| = a + b + c``, ``k! = a! b! c!``, ``x^k = x^a y^b z^c``,
``D_k(R) = d^|k| (1/|R|) / dR_x^a dR_y^b dR_z^c``.

Multipole to local (M2L). A source of raw moments ``M_n = sum_j m_j s_j^n`` about its centre of
mass ``z`` (moments4.py, ``|n| <= 4``, ``M_n = 0`` for ``|n| = 1``) has at ``x = c + delta`` the
potential ``Phi = -sum_j m_j / |R + delta - s_j|`` with ``R = c - z``; the Taylor series of
``1/|R + u|`` in ``u = delta - s`` and the multinomial theorem give (Dehnen 2000, ApJ 536, L39,
eqs. 3-6; Dehnen 2002, J. Comput. Phys. 179, 27, §2.1)

    Phi(c + delta) = sum_k L_k delta^k / k!,
    L_k = - sum_n (-1)^|n| (M_n / n!) D_(k+n)(R),                |k| + |n| <= p        (T1)

truncated at total order p (the error of the truncation is of relative order
``((r_A + b_B) / |R|)^(p+1)`` in the potential and ``^p`` in the acceleration, r_A the radius of
the targets about c, b_B the source's about z).

Derivative tensors of 1/r. With ``r^2 d_i f = -R_i f`` for ``f = 1/r`` and Leibniz's rule applied
by ``d^m'`` (``m = m' + e_i``, i the first axis with ``m_i > 0``):

    r^2 D_m = -(1 + 2 m'_i) R_i D_m' - sum_(j != i) 2 m'_j R_j D_(m - e_j)
              - m'_i^2 D_(m' - e_i) - sum_(j != i) m'_j (m'_j - 1) D_(m - 2 e_j)          (T2)

(e.g. ``D_xx = 3 x^2 / r^5 - 1 / r^3``), evaluated order by order from ``D_0 = 1/r``.

Local to local (L2L). Re-centring at ``c' = c + t``: ``L'_j = sum_(k >= j) L_k t^(k-j) / (k-j)!``
(exact for the polynomial; T3). Evaluation at ``delta``: ``Phi = sum_k L_k delta^k / k!``,
``a_i = -dPhi/d delta_i = -sum_(|k| <= p-1) L_(k+e_i) delta^k / k!`` (T4).

All sums run over fixed index tables (built here at import in exact integer arithmetic), in a
fixed order, without reassociation: results are bitwise reproducible.
"""

from __future__ import annotations

from functools import cache
from math import factorial

import numpy as np
from numba import njit

from cloudsph.gravity.moments4 import RAW

#: local orders supported (D tensors up to this order)
ORDERS = (3, 4, 5, 6, 7, 8)


def _midx(n):
    """Multi-indices of total order n in the order of moments4 (a descending, then b)."""
    return [(a, b, n - a - b) for a in range(n, -1, -1) for b in range(n - a, -1, -1)]


def multi_indices(p):
    """All multi-indices with ``|k| <= p``, by order (the layout of L and D arrays)."""
    return [mi for n in range(p + 1) for mi in _midx(n)]


def _fact(k):
    return factorial(k[0]) * factorial(k[1]) * factorial(k[2])


@cache
def tables(p):
    """Index tables of order p: (D recursion: ptr, src, axis, coef), (M2L: k, n, kn),
    (L2L / monomials: src, axis, div), (evaluation: kx, ky, kz of the k with |k| <= p-1),
    the number of coefficients."""
    if p not in ORDERS:
        raise ValueError(p)
    idx = multi_indices(p)
    pos = {k: i for i, k in enumerate(idx)}
    nk = len(idx)
    # (T2)
    ptr = [0, 0]
    src, axis, coef = [], [], []
    for m in idx[1:]:
        i = next(d for d in range(3) if m[d] > 0)
        mp = list(m)
        mp[i] -= 1
        terms = [(pos[tuple(mp)], i, -(1 + 2 * mp[i]))]
        for j in range(3):
            if j != i and mp[j] > 0:
                mj = list(m)
                mj[j] -= 1
                terms.append((pos[tuple(mj)], j, -2 * mp[j]))
        if mp[i] > 0:
            mm = list(mp)
            mm[i] -= 1
            terms.append((pos[tuple(mm)], 3, -mp[i] * mp[i]))
        for j in range(3):
            if j != i and mp[j] > 1:
                mj = list(m)
                mj[j] -= 2
                terms.append((pos[tuple(mj)], 3, -mp[j] * (mp[j] - 1)))
        for s, a, c in terms:
            src.append(s)
            axis.append(a)
            coef.append(float(c))
        ptr.append(len(src))
    dtab = (np.array(ptr, dtype=np.int64), np.array(src, dtype=np.int64),
            np.array(axis, dtype=np.int64), np.array(coef))
    # (T1): source moments in the RAW layout of moments4 (orders 0..4, order 1 left out)
    mk, mn, mkn = [], [], []
    for ik, k in enumerate(idx):
        for q, n in enumerate(RAW):
            if sum(n) == 1 or sum(n) + sum(k) > p:
                continue
            mk.append(ik)
            mn.append(q)
            mkn.append(pos[(k[0] + n[0], k[1] + n[1], k[2] + n[2])])
    m2l = (np.array(mk, dtype=np.int64), np.array(mn, dtype=np.int64),
           np.array(mkn, dtype=np.int64))
    # monomials t^k / k!: T_k = T_(k - e_i) t_i / k_i, i the first axis with k_i > 0
    msrc, maxis, mdiv = [0], [0], [1.0]
    for m in idx[1:]:
        i = next(d for d in range(3) if m[d] > 0)
        mp = list(m)
        mp[i] -= 1
        msrc.append(pos[tuple(mp)])
        maxis.append(i)
        mdiv.append(1.0 / m[i])
    mono = (np.array(msrc, dtype=np.int64), np.array(maxis, dtype=np.int64), np.array(mdiv))
    # (T3): L'_j += L_k T_(k-j)
    lj, lk, lkj = [], [], []
    for ij, j in enumerate(idx):
        for ik, k in enumerate(idx):
            if all(k[d] >= j[d] for d in range(3)):
                lj.append(ij)
                lk.append(ik)
                lkj.append(pos[(k[0] - j[0], k[1] - j[1], k[2] - j[2])])
    l2l = (np.array(lj, dtype=np.int64), np.array(lk, dtype=np.int64),
           np.array(lkj, dtype=np.int64))
    # (T4)
    nlow = len(multi_indices(p - 1))
    ev = np.empty((3, nlow), dtype=np.int64)
    for ik, k in enumerate(idx[:nlow]):
        for d in range(3):
            kk = list(k)
            kk[d] += 1
            ev[d, ik] = pos[tuple(kk)]
    return dtab, m2l, mono, l2l, ev, nk


#: the factors ``(-1)^|n| / n!`` of the raw moments M_n (moments4's RAW layout) in (T1)
SOURCE_FACTORS = np.array([(-1.0) ** sum(n) / _fact(n) for n in RAW])


def source_coefficients(raw):
    """``(-1)^|n| M_n / n!`` of every node (rows of raw moments in moments4's RAW layout), the
    source factors of (T1)."""
    return np.ascontiguousarray(raw * SOURCE_FACTORS[None, :])


@njit(cache=True, fastmath=False, inline="always")
def derivatives(D, rx, ry, rz, ptr, src, axis, coef):
    """``D_m(R)`` for all ``|m| <= p`` (T2) into ``D``."""
    ri2 = 1.0 / (rx * rx + ry * ry + rz * rz)
    D[0] = np.sqrt(ri2)
    for mi in range(1, ptr.shape[0] - 1):
        s = 0.0
        for t in range(ptr[mi], ptr[mi + 1]):
            a = axis[t]
            if a == 0:
                w = rx
            elif a == 1:
                w = ry
            elif a == 2:
                w = rz
            else:
                w = 1.0
            s += coef[t] * w * D[src[t]]
        D[mi] = s * ri2


@njit(cache=True, fastmath=False)
def m2l(L, mt, rx, ry, rz, D, ptr, src, axis, coef, mk, mn, mkn):
    """Add a source (``mt`` = its ``source_coefficients`` row) at ``R = c - z`` to the local
    expansion ``L`` about c (T1)."""
    derivatives(D, rx, ry, rz, ptr, src, axis, coef)
    for t in range(mk.shape[0]):
        L[mk[t]] -= mt[mn[t]] * D[mkn[t]]


@njit(cache=True, fastmath=False, inline="always")
def monomials(T, tx, ty, tz, msrc, maxis, mdiv):
    """``T_k = t^k / k!`` for all ``|k| <= p``."""
    T[0] = 1.0
    for k in range(1, T.shape[0]):
        a = maxis[k]
        w = tx if a == 0 else (ty if a == 1 else tz)
        T[k] = T[msrc[k]] * w * mdiv[k]


@njit(cache=True, fastmath=False)
def l2l(Lc, Lp, tx, ty, tz, T, msrc, maxis, mdiv, lj, lk, lkj):
    """``Lc`` = the expansion ``Lp`` re-centred by ``t`` (T3); ``Lc`` is overwritten."""
    monomials(T, tx, ty, tz, msrc, maxis, mdiv)
    for q in range(Lc.shape[0]):
        Lc[q] = 0.0
    for t in range(lj.shape[0]):
        Lc[lj[t]] += Lp[lk[t]] * T[lkj[t]]


@njit(cache=True, fastmath=False, inline="always")
def local_field(L, dx, dy, dz, T, msrc, maxis, mdiv, ev):
    """Potential and acceleration at offset delta from the expansion centre (T4)."""
    monomials(T, dx, dy, dz, msrc, maxis, mdiv)
    phi = 0.0
    for k in range(T.shape[0]):
        phi += L[k] * T[k]
    gx = 0.0
    gy = 0.0
    gz = 0.0
    for k in range(ev.shape[1]):
        gx -= L[ev[0, k]] * T[k]
        gy -= L[ev[1, k]] * T[k]
        gz -= L[ev[2, k]] * T[k]
    return phi, gx, gy, gz


# ---- straight-line kernels ----------------------------------------------------------------
# The table-driven loops above run at ~3 ns per term (every term a load-modify-store through
# the index tables); the same sums written out as expressions keep the D tensor and the
# monomials in registers. ``kernel_source`` writes them (the same terms, in the same order of
# the tables, fixed left-to-right sums), into ``_taylor_kernels.py`` (generated, checked by
# tests/test_gravity_taylor.py): ``python -m cloudsph.gravity.taylor > _taylor_kernels.py``.

KERNEL_ORDERS = (4, 5, 6)


def _expr_sum(terms):
    return " + ".join(terms) if terms else "0.0"


def kernel_source(orders=KERNEL_ORDERS):
    """Python source of ``m2l_p(L, mt, rx, ry, rz)``, its batched form ``m2lb_p(L, mt, rx, ry, rz,
    nb)`` (sources in columns), ``l2l_p(Lc, Lp, tx, ty, tz)`` and
    ``field_p(L, dx, dy, dz) -> (phi, ax, ay, az)`` for each p (T1-T4)."""
    out = ['"""Generated by ``python -m cloudsph.gravity.taylor`` (taylor.py, T1-T4); do not edit."""',
           "# ruff: noqa: E501",
           "", "import numpy as np", "from numba import njit", "",
           "# fused multiply-adds allowed (no reassociation): deterministic per machine", "_FMK = {\"contract\"}",
           "# the batched m2l also reassociates its sums over the batch (vectorised; fixed grouping",
           "# per compiled code, deterministic and thread-independent, not bitwise a serial sum)",
           "_FMB = {\"reassoc\", \"contract\"}", ""]
    for p in orders:
        (ptr, src, axis, coef), (mk, mn, mkn), (msrc, maxis, mdiv), (lj, lk, lkj), ev, nk = tables(p)
        ax = ("rx", "ry", "rz")
        # m2l
        out += ["", "@njit(cache=True, fastmath=_FMK, error_model=\"numpy\")",
                f"def m2l{p}(L, mt, rx, ry, rz):",
                f'    """(T1) of order {p}: the source ``mt`` at R = (rx, ry, rz) into L."""',
                "    ri2 = 1.0 / (rx * rx + ry * ry + rz * rz)",
                "    d0 = np.sqrt(ri2)"]
        for mi in range(1, nk):
            terms = []
            for t in range(ptr[mi], ptr[mi + 1]):
                c = repr(float(coef[t]))
                w = "" if axis[t] == 3 else f" * {ax[axis[t]]}"
                terms.append(f"{c}{w} * d{src[t]}")
            out.append(f"    d{mi} = ({_expr_sum(terms)}) * ri2")
        used = sorted(set(int(q) for q in mn))
        for q in used:
            out.append(f"    m{q} = mt[{q}]")
        for k in range(nk):
            terms = [f"m{mn[t]} * d{mkn[t]}" for t in range(mk.shape[0]) if mk[t] == k]
            out.append(f"    L[{k}] -= {_expr_sum(terms)}")
        # m2l over a batch of sources (the same terms; sums over the batch reassociated)
        out += ["", "@njit(cache=True, fastmath=_FMB, error_model=\"numpy\")",
                f"def m2lb{p}(L, mt, rx, ry, rz, nb):",
                f'    """(T1) of order {p}, the sources ``mt[:, b]`` at R = (rx, ry, rz)[b], b < nb,'
                ' into L\n    (one column per source: the loop over b vectorises)."""']
        for k in range(nk):
            out.append(f"    l{k} = 0.0")
        out += ["    for b in range(nb):",
                "        x = rx[b]", "        y = ry[b]", "        z = rz[b]",
                "        ri2 = 1.0 / (x * x + y * y + z * z)",
                "        d0 = np.sqrt(ri2)"]
        bx = ("x", "y", "z")
        for mi in range(1, nk):
            terms = []
            for t in range(ptr[mi], ptr[mi + 1]):
                c = repr(float(coef[t]))
                w = "" if axis[t] == 3 else f" * {bx[axis[t]]}"
                terms.append(f"{c}{w} * d{src[t]}")
            out.append(f"        d{mi} = ({_expr_sum(terms)}) * ri2")
        for q in used:
            out.append(f"        m{q} = mt[{q}, b]")
        for k in range(nk):
            terms = [f"m{mn[t]} * d{mkn[t]}" for t in range(mk.shape[0]) if mk[t] == k]
            out.append(f"        l{k} += {_expr_sum(terms)}")
        for k in range(nk):
            out.append(f"    L[{k}] -= l{k}")

        def mono(names, nk=nk, msrc=msrc, maxis=maxis, mdiv=mdiv):
            lines = ["    t0 = 1.0"]
            for k in range(1, nk):
                lines.append(f"    t{k} = t{msrc[k]} * {names[maxis[k]]} * {float(mdiv[k])!r}")
            return lines
        out += ["", "@njit(cache=True, fastmath=_FMK, error_model=\"numpy\")",
                f"def l2l{p}(Lc, Lp, tx, ty, tz):",
                f'    """(T3) of order {p}: Lc = Lp re-centred by t (Lc overwritten)."""']
        out += mono(("tx", "ty", "tz"))
        for j in range(nk):
            terms = [f"Lp[{lk[t]}] * t{lkj[t]}" for t in range(lj.shape[0]) if lj[t] == j]
            out.append(f"    Lc[{j}] = {_expr_sum(terms)}")
        out += ["", "@njit(cache=True, fastmath=_FMK, error_model=\"numpy\", inline=\"always\")",
                f"def field{p}(L, dx, dy, dz):",
                f'    """(T4) of order {p}: (phi, a_x, a_y, a_z) at offset d."""']
        out += mono(("dx", "dy", "dz"))
        out.append(f"    phi = {_expr_sum([f'L[{k}] * t{k}' for k in range(nk)])}")
        for d, nm in enumerate(("gx", "gy", "gz")):
            out.append(f"    {nm} = -({_expr_sum([f'L[{ev[d, k]}] * t{k}' for k in range(ev.shape[1])])})")
        out.append("    return phi, gx, gy, gz")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(kernel_source(), end="")
