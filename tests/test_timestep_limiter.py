"""The Saitoh & Makino (2009) neighbour limiter's gather (integrate/timestep.py) against a
brute-force evaluation over the pair neighbours (r_ij < h_i + h_j, or 2 max(h_i, h_j))."""

import numpy as np
import pytest

from cloudsph.integrate.timestep import neighbour_limiter
from cloudsph.tree.neighbours import MODE_HYBRID, MODE_MAX, pair_neighbours
from cloudsph.tree.octree import build_octree, node_max


@pytest.mark.parametrize("mode", [MODE_HYBRID, MODE_MAX])
@pytest.mark.parametrize("frac", [1.0, 0.3, 0.02])
def test_limiter_levels_equal_a_brute_force_evaluation(mode, frac):
    """Final level of every active particle = max(tentative, max_j level_j - nlim) over its pair
    neighbours (active ones with their tentative level, inactive ones with their current level);
    the required level of the inactive neighbours of a particle whose final level exceeds one of
    its inactive neighbours' by more than nlim = max over such particles of final - nlim (-1:
    no constraint). Clustered points with h varying by 10x; all, 30 % and 2 %
    active (the last reads through tree.order)."""
    rng = np.random.default_rng(11)
    n = 3000
    pos = rng.normal(size=(n, 3)) * np.where(rng.random((n, 1)) < 0.3, 0.1, 1.0)
    h = 0.15 * np.exp(rng.uniform(-1.2, 1.2, n))
    level = rng.integers(3, 12, n)
    active = np.sort(rng.choice(n, max(int(frac * n), 1), replace=False))
    tentative = level.copy()
    tentative[active] = rng.integers(0, 16, active.size)
    nlim = 2
    tree = build_octree(pos, 32)
    final, required = neighbour_limiter(tree, pos, h, node_max(tree, h), np.zeros(3), mode,
                                        active, tentative, level, nlim)
    off, nb = pair_neighbours(pos, h, mode=mode)
    is_active = np.zeros(n, dtype=bool)
    is_active[active] = True
    lev_used = np.where(is_active, tentative, level)
    want_req = np.full(n, -1)
    for i in active:
        js = nb[off[i]:off[i + 1]]
        fin = max(int(tentative[i]), int(np.max(lev_used[js])) - nlim)
        assert final[i] == fin
        inact = js[~is_active[js]]
        if inact.size and fin - nlim > np.min(level[inact]):
            for j in inact:
                want_req[j] = max(want_req[j], fin - nlim)
    assert np.array_equal(required, want_req)
