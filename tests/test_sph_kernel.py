"""M4 kernel (thesis §3.1.4): normalisation, derivatives, Thomas & Couchman gradient."""

import math

import numpy as np
from scipy.integrate import quad

from cloudsph.sph.kernel import (
    dw_shape,
    dw_shape_tc,
    kernel,
    kernel_derivative,
    kernel_dwdh,
    w_shape,
)


def test_normalisation_integral_is_one():
    for h in (0.3, 1.0, 2.7):
        val, _ = quad(lambda r, h=h: 4 * math.pi * r * r * kernel(r, h), 0, 2 * h, points=[h])
        assert abs(val - 1.0) < 1e-12


def test_compact_support_and_continuity():
    assert w_shape(2.0) == 0.0 and w_shape(2.5) == 0.0 and w_shape(0.0) == 1.0
    assert abs(w_shape(1.0 - 1e-12) - w_shape(1.0 + 1e-12)) < 1e-10
    assert abs(dw_shape(1.0 - 1e-12) - dw_shape(1.0 + 1e-12)) < 1e-10


def test_gradient_matches_finite_differences():
    h = 0.7
    r = np.linspace(0.01, 1.99 * h, 97)
    eps = 1e-6
    fd = (kernel(r + eps, h) - kernel(r - eps, h)) / (2 * eps)
    assert np.max(np.abs(kernel_derivative(r, h) - fd)) < 1e-7
    # dW/dh against finite differences
    fdh = (kernel(r, h + eps) - kernel(r, h - eps)) / (2 * eps)
    assert np.max(np.abs(np.array([kernel_dwdh(x, h) for x in r]) - fdh)) < 1e-7


def test_thomas_couchman_printed_form():
    """The thesis prints dW/ds = -1/(4 pi) {4; 3s(4-3s); 3(2-s)^2}; it must equal C w'(s)
    (C = 1/pi) for s >= 2/3 and the constant -1/pi below."""
    for s in np.linspace(0.0, 2.2, 221):
        if s <= 2 / 3:
            printed = -4.0 / (4 * math.pi)
        elif s <= 1:
            printed = -3 * s * (4 - 3 * s) / (4 * math.pi)
        elif s <= 2:
            printed = -3 * (2 - s) ** 2 / (4 * math.pi)
        else:
            printed = 0.0
        assert abs(dw_shape_tc(s) / math.pi - printed) < 1e-14
        if s >= 2 / 3:
            assert abs(dw_shape(s) - dw_shape_tc(s)) < 1e-14
    # the TC gradient magnitude is maximal (=1) for all s <= 2/3 and decreases beyond
    s = np.linspace(0, 2, 401)
    mag = np.array([-dw_shape_tc(x) for x in s])
    assert np.all(mag[s <= 2 / 3] == 1.0)
    assert np.all(mag[s > 2 / 3] <= 1.0 + 1e-15)
    h = 1.3
    assert np.allclose(kernel_derivative(0.5 * h, h, thomas_couchman=True), -1 / (math.pi * h**4))


def test_select_forms_of_the_kernel_are_the_branch_forms_bitwise():
    """The vectorisable select forms of w(s), w'(s) and the Thomas & Couchman w'(s) used in the
    density and force pair loops equal the branch forms of sph/kernel.py to the bit, on a fine
    grid of s and at the piece boundaries 2/3, 1 and 2 (and their neighbouring doubles)."""
    from numba import njit

    from cloudsph.sph import density as dmod
    from cloudsph.sph import forces as fmod
    from cloudsph.sph.kernel import dw_shape, dw_shape_tc, w_shape

    @njit
    def evaluate(s):
        out = np.empty((6, s.shape[0]))
        for k in range(s.shape[0]):
            out[0, k] = w_shape(s[k])
            out[1, k] = dmod._w_select(s[k])
            out[2, k] = dw_shape(s[k])
            out[3, k] = dmod._dw_select(s[k])
            out[4, k] = dw_shape_tc(s[k])
            out[5, k] = fmod._dw_select(s[k], True)
        return out

    edges = np.array([0.0, 2.0 / 3.0, 1.0, 2.0])
    near = np.concatenate([np.nextafter(edges, -1.0), edges, np.nextafter(edges, 3.0)])
    s = np.concatenate([np.linspace(0.0, 2.5, 100_001), np.abs(near)])
    out = evaluate(s)
    assert np.array_equal(out[0], out[1])
    assert np.array_equal(out[2], out[3])
    assert np.array_equal(out[4], out[5])
    true_form = np.array([fmod._dw_select(x, False) for x in s[::50]])
    assert np.array_equal(true_form, out[2, ::50])
