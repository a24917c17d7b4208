"""Interpolation of the kernels' grid values (thermobeam.design.kernels.interpolate).

Independent truths: polynomials of total degree p, which the degree-p lattice reproduces
exactly, and (x - y)^{3/2}, which lies in the mixed-power span of the fit next to the diagonal
and is constant along the grid's diagonals; the interpolation plans kept between calls are
compared with plans built afresh.
"""

from __future__ import annotations

import numpy as np
import pytest

from thermobeam.design.kernels import interpolate
from thermobeam.design.kernels.interpolate import TriangleInterpolant

N, P = 48, 5


def _poly(x, y):
    return 1.0 - 2.0 * x + 0.5 * y + 3.0 * x * y - x**3 + 0.7 * x**2 * y**3 - 0.2 * y**5


def _points(rng, n):
    x = rng.uniform(0.0, 1.0, n)
    return x, x * rng.uniform(0.0, 1.0, n)


@pytest.fixture
def fresh_plans(monkeypatch):
    monkeypatch.setattr(interpolate, "_PLANS", type(interpolate._PLANS)())
    return interpolate._PLANS


def test_total_degree_p_is_reproduced_and_a_kept_plan_changes_nothing(fresh_plans):
    g = np.linspace(0.0, 1.0, N + 1)
    X, Y = np.meshgrid(g, g, indexing="ij")
    f = TriangleInterpolant(np.where(Y <= X, _poly(X, Y), np.nan), P)
    rng = np.random.default_rng(3)
    x, y = _points(rng, 2000)
    first = f(x, y)
    assert len(fresh_plans) == 1
    np.testing.assert_allclose(first, _poly(x, y), rtol=0, atol=1e-12)
    assert np.array_equal(f(x, y), first)  # from the kept plan
    fresh_plans.clear()
    assert np.array_equal(f(x, y), first)  # built again
    # other points of the same number: another plan, not the kept one
    x2, y2 = _points(rng, 2000)
    np.testing.assert_allclose(f(x2, y2), _poly(x2, y2), rtol=0, atol=1e-12)
    assert len(fresh_plans) == 2
    # another grid at the same points has its own plan
    g2 = np.linspace(0.0, 1.0, N // 2 + 1)
    X2, Y2 = np.meshgrid(g2, g2, indexing="ij")
    coarse = TriangleInterpolant(np.where(Y2 <= X2, _poly(X2, Y2), np.nan), P)
    np.testing.assert_allclose(coarse(x, y), _poly(x, y), rtol=0, atol=1e-12)
    assert len(fresh_plans) == 3
    # a derivative has its own plan: d/dx of the polynomial
    dpx = -2.0 + 3.0 * y - 3.0 * x**2 + 1.4 * x * y**3
    np.testing.assert_allclose(f(x, y, dx=1), dpx, rtol=0, atol=1e-9)


def test_the_fit_next_to_the_diagonal_reproduces_a_three_halves_power(fresh_plans):
    g = np.linspace(0.0, 1.0, N + 1)
    X, Y = np.meshgrid(g, g, indexing="ij")
    exact = lambda x, y: np.maximum(x - y, 0.0) ** 1.5
    f = TriangleInterpolant(np.where(Y <= X, exact(X, Y), np.nan), P, singular_diagonal=True)
    rng = np.random.default_rng(4)
    x = rng.uniform(0.3, 1.0, 500)
    y = x - rng.uniform(0.0, 3.5 / N, 500)  # within 4 nodes of the diagonal
    first = f(x, y)
    np.testing.assert_allclose(first, exact(x, y), rtol=0, atol=1e-12)
    assert np.array_equal(f(x, y), first)
    # without the fit, polynomial interpolation misses the singular power by far more
    plain = TriangleInterpolant(f.values, P)
    assert np.abs(plain(x, y) - exact(x, y)).max() > 1e3 * np.abs(first - exact(x, y)).max()


def test_the_kept_plans_stay_within_their_bound(fresh_plans, monkeypatch):
    monkeypatch.setattr(interpolate, "PLAN_CACHE_BYTES", 2 * 2**20)
    f = TriangleInterpolant(np.tril(np.ones((N + 1, N + 1))), P)
    rng = np.random.default_rng(5)
    for _ in range(8):
        x, y = _points(rng, 3000)  # ~1.5 MB of indices and weights each
        np.testing.assert_allclose(f(x, y), 1.0, rtol=0, atol=1e-12)
        kept = sum(a.nbytes for v in fresh_plans.values() for a in (*v[:3], *(v[3] or ())))
        assert kept <= interpolate.PLAN_CACHE_BYTES
    assert len(fresh_plans) == 1
