"""The block exponential of [[A, B], [0, 0]] (thermobeam.numerics.exponential).

Independent truths: scipy.linalg.expm of the whole 2n x 2n matrix (Al-Mohy and Higham's
algorithm, not the one implemented here); closed forms for diagonal A, e^a and
expm1(a) / a b, from the standard library's math.expm1; and the squaring identity
exp(2 X) = exp(X)^2 of the exact exponential.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import scipy.linalg

from thermobeam.errors import ParameterError
from thermobeam.numerics.exponential import (
    PADE,
    THETA,
    block_exponential,
    pade_degree_and_scaling,
    square,
)


def _full(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = A.shape[0]
    X = np.zeros((2 * n, 2 * n))
    X[:n, :n], X[:n, n:] = A, B
    E = scipy.linalg.expm(X)
    assert np.array_equal(E[n:, :n], np.zeros((n, n))) and np.allclose(E[n:, n:], np.eye(n))
    return E[:n, :n], E[:n, n:]


def _heat_like(n: int) -> np.ndarray:
    """A stiff, non-normal matrix: second differences (eigenvalues down to -4 n^2) plus an
    upwind transport and a dense rank-one coupling, like the loops' generators."""
    D2 = (np.diag(np.full(n - 1, 1.0), -1) - 2 * np.eye(n) + np.diag(np.full(n - 1, 1.0), 1))
    T = np.eye(n) - np.diag(np.ones(n - 1), -1)
    rng = np.random.default_rng(3)
    return n * n * D2 - 5 * n * T + np.outer(rng.standard_normal(n), rng.standard_normal(n))


@pytest.mark.parametrize("norm", [1e-3, 0.1, 0.5, 1.5, 5.0, 1e3, 1e8])
def test_random_blocks_agree_with_scipys_expm_of_the_whole_matrix(norm):
    # every degree (3, 5, 7, 9 unscaled; 13 unscaled and scaled): to rounding
    rng = np.random.default_rng(int(np.log10(norm) * 10) + 100)
    n = 30
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    scale = norm / max(np.abs(A).sum(axis=0).max(), np.abs(B).sum(axis=0).max())
    A, B = A * scale, B * scale
    if norm >= 1e3:  # a decaying A, so that exp(X) stays representable
        A = A - 1.05 * np.abs(A).sum(axis=0).max() * np.eye(n)
    E, F = block_exponential(A, B)
    E_ref, F_ref = _full(A, B)
    for got, ref in ((E, E_ref), (F, F_ref)):
        assert np.abs(got - ref).max() <= 1e-13 * max(np.abs(ref).max(), 1e-300)


@pytest.mark.parametrize("h", [1e-8, 1e-6, 1e-4, 1e-2])
def test_a_stiff_non_normal_block_agrees_with_scipy(h):
    # ||X||_1 from ~1e-2 to ~1e5 (up to 17 squarings); the heat-like rows decay to zero
    n = 60
    M = _heat_like(n)
    A, B = h * M, h * (M + np.ones((n, n)))
    E, F = block_exponential(A, B)
    E_ref, F_ref = _full(A, B)
    assert np.abs(E - E_ref).max() <= 1e-13 * np.abs(E_ref).max()
    assert np.abs(F - F_ref).max() <= 1e-13 * np.abs(F_ref).max()


def test_a_diagonal_block_is_the_closed_form():
    # e^a and phi1(a) b = expm1(a) / a b, with a from -50 to 3 and one a = 1e-12 (where
    # e^a - 1 formed as a difference would lose everything but 4 digits)
    a = np.array([-50.0, -3.0, -0.4, 1e-12, 0.02, 1.0, 3.0])
    b = np.array([1.0, -2.0, 0.5, 3.0, 1.0, -1.0, 2.0])
    E, F = block_exponential(np.diag(a), np.diag(b))
    np.testing.assert_allclose(np.diag(E), np.exp(a), rtol=1e-14)
    phi1_b = [math.expm1(x) / x * y for x, y in zip(a, b, strict=True)]
    np.testing.assert_allclose(np.diag(F), phi1_b, rtol=1e-14)
    assert np.count_nonzero(E - np.diag(np.diag(E))) == 0


def test_one_more_squaring_doubles_the_argument():
    n = 40
    M = _heat_like(n)
    A, B = 1e-4 * M, 1e-4 * (M - 3 * np.eye(n))
    E2, F2 = square(*block_exponential(A, B))
    E_ref, F_ref = block_exponential(2 * A, 2 * B)
    assert np.abs(E2 - E_ref).max() <= 1e-13 * np.abs(E_ref).max()
    assert np.abs(F2 - F_ref).max() <= 1e-13 * np.abs(F_ref).max()


#: Higham (2005), Table 2.3, written here from the paper (not read from the module).
HIGHAM_THETA = {3: 1.495585217958292e-2, 5: 2.539398330063230e-1, 7: 9.504178996162932e-1,
                9: 2.097847961257068e0, 13: 5.371920351148152e0}


def test_the_degree_and_scaling_follow_highams_thresholds():
    eye = np.eye(2)
    assert THETA == HIGHAM_THETA
    assert pade_degree_and_scaling(0 * eye, 0 * eye) == (3, 0)
    for lower, m in zip((3, 5, 7, 9), (5, 7, 9, 13), strict=True):
        t = HIGHAM_THETA[lower]
        assert pade_degree_and_scaling(t * eye, 0 * eye) == (lower, 0)
        assert pade_degree_and_scaling(0 * eye, t * eye) == (lower, 0)  # ||X||_1 sees B
        assert pade_degree_and_scaling(1.001 * t * eye, 0 * eye) == (m, 0)
    t13 = HIGHAM_THETA[13]
    assert pade_degree_and_scaling(t13 * eye, 0 * eye) == (13, 0)
    assert pade_degree_and_scaling(1.01 * t13 * eye, 0 * eye) == (13, 1)
    assert pade_degree_and_scaling(2**20 * t13 * eye, 0 * eye) == (13, 20)
    with pytest.raises(ParameterError, match="finite"):
        pade_degree_and_scaling(np.full((2, 2), np.nan), 0 * eye)


@pytest.mark.parametrize("m", [3, 5, 7, 9, 13])
def test_the_pade_coefficients_are_the_closed_form(m):
    # b_j proportional to (2m - j)! m! / ((2m)! j! (m - j)!) (Higham 2005, (2.8)), b_m = 1:
    # exact rationals against the module's floats (all integers below 2^53)
    c = [Fraction(math.factorial(2 * m - j) * math.factorial(m),
                  math.factorial(2 * m) * math.factorial(j) * math.factorial(m - j))
         for j in range(m + 1)]
    assert [Fraction(v) for v in PADE[m]] == [cj / c[m] for cj in c]
