"""Grid operators against closed-form derivatives and integrals of analytic functions."""

import dataclasses

import numpy as np
import pytest

from thermobeam import ParameterError, make_grid
from thermobeam.errors import ResourceError
from thermobeam.numerics import grid as grid_module


def f(x):
    return np.exp(np.sin(3 * x))


def df(x):
    return 3 * np.cos(3 * x) * f(x)


def d2f(x):
    return (9 * np.cos(3 * x) ** 2 - 9 * np.sin(3 * x)) * f(x)


def F_exact(x):
    # int_0^x e^{sin 3y} dy by 60-point Gauss-Legendre per node (independent of the grid).
    g, w = np.polynomial.legendre.leggauss(60)
    x = np.atleast_1d(x)
    y = 0.5 * x[:, None] * (g[None, :] + 1)
    return 0.5 * x * (f(y) @ w)


def test_chebyshev_operators_converge_spectrally():
    # Truth: closed-form derivatives and Gauss-Legendre integrals of e^{sin 3x}.
    errs = []
    for N in (8, 16, 32):
        g = make_grid("chebyshev", N)
        v = f(g.x)
        errs.append(max(abs(g.D @ v - df(g.x)).max() / 10, abs(g.Q @ v - F_exact(g.x)).max(),
                        abs(g.w @ v - F_exact(np.array([1.0]))[0])))
    assert errs[0] > 1e-4 and errs[1] < 1e-5 and errs[2] < 1e-12
    g = make_grid("chebyshev", 32)
    assert abs(g.D2 @ f(g.x) - d2f(g.x)).max() < 1e-8
    xq = np.array([0.013, 0.37, 0.999])
    assert abs(g.interpolate(f(g.x), xq) - f(xq)).max() < 1e-13


def test_upwind_operators_are_first_order_and_trapezoid_second_order():
    # Truth: the same closed forms; observed orders from two grids.
    e = {}
    for N in (100, 200):
        g = make_grid("upwind", N)
        v = f(g.x)
        inner = slice(1, N)
        e[N] = (abs(g.D_left[inner] @ v - df(g.x[inner])).max(),
                abs(g.D_right[inner] @ v - df(g.x[inner])).max(),
                abs(g.Q @ v - F_exact(g.x)).max(),
                abs(g.D2[inner] @ v - d2f(g.x[inner])).max())
    orders = np.log2(np.array(e[100]) / np.array(e[200]))
    assert orders[0] == pytest.approx(1.0, abs=0.1)
    assert orders[1] == pytest.approx(1.0, abs=0.1)
    assert orders[2] == pytest.approx(2.0, abs=0.1)
    assert orders[3] == pytest.approx(2.0, abs=0.1)


def test_volterra_matrix_applies_kernel():
    # Truth: int_0^x cos(x - y) y dy = 1 - cos x (closed form).
    g = make_grid("chebyshev", 24)
    V = g.volterra(lambda x, y: np.cos(x - y))
    assert abs(V @ g.x - (1 - np.cos(g.x))).max() < 1e-13


@pytest.mark.parametrize("kind, nx", [("chebyshev", 3), ("chebyshev", 401), ("upwind", 2),
                                      ("chebyshev", 10.5), ("spectral", 16)])
def test_bad_grid_arguments(kind, nx):
    with pytest.raises(ParameterError) as info:
        make_grid(kind, nx)
    assert info.value.parameter in ("nx", "discretisation")


@pytest.mark.parametrize("kind, N, tol", [("chebyshev", 24, 1e-13), ("upwind", 400, 2e-6)])
def test_triangle_and_kinked_rules(kind, N, tol):
    # Truth: int_0^x cos(x - y) y dy = 1 - cos x, with the kernel poisoned (NaN) above the
    # diagonal so any use of y > x shows; int_0^1 G0(x, y) dy = x (1 - x)/2 for the kinked
    # Green's function G0 = y (1 - x) (y <= x), x (1 - y) (y > x).
    g = make_grid(kind, N)
    V = g.volterra_lower(lambda x, y: np.where(y <= x, np.cos(x - y), np.nan))
    assert np.all(np.isfinite(V))
    assert abs(V @ g.x - (1 - np.cos(g.x))).max() < tol
    S = g.split_integral(lambda x, y: np.where(y <= x, y * (1 - x), x * (1 - y)))
    assert abs(S @ np.ones(N + 1) - g.x * (1 - g.x) / 2).max() < tol


@pytest.mark.parametrize("kind, N, tol", [("chebyshev", 24, 1e-13), ("upwind", 400, 2e-6)])
def test_triangle_and_kinked_rules_on_some_rows(kind, N, tol):
    # The same closed forms as above on three rows only, and those rows of the whole matrices
    # (the rows' own rules: the same points and weights, so the same numbers)
    g = make_grid(kind, N)
    rows = [0, N // 3, -1]
    f = lambda x, y: np.where(y <= x, np.cos(x - y), np.nan)
    V = g.volterra_lower(f, rows=rows)
    assert V.shape == (3, N + 1) and np.array_equal(V, g.volterra_lower(f)[rows])
    assert abs(V @ g.x - (1 - np.cos(g.x[rows]))).max() < tol
    G0 = lambda x, y: np.where(y <= x, y * (1 - x), x * (1 - y))
    S = g.split_integral(G0, rows=rows)
    assert S.shape == (3, N + 1) and np.array_equal(S, g.split_integral(G0)[rows])
    assert abs(S @ np.ones(N + 1) - g.x[rows] * (1 - g.x[rows]) / 2).max() < tol


def test_large_upwind_grid_is_sparse_and_its_dense_matrices_are_guarded(monkeypatch):
    # nx = 20000: three-diagonal CSR differences (O(N)); the dense Q or a kernel matrix on the
    # square (3.2 GB each) is refused before allocation under a 100 MiB limit.
    g = make_grid("upwind", 20000)
    assert g.D2.nnz <= 3 * 20001 and g.D_left.nnz <= 2 * 20001
    v = np.cos(g.x)
    assert abs(g.cumulative(v) - np.sin(g.x)).max() < 1e-9  # trapezoid, O(h^2)
    monkeypatch.setenv("THERMOBEAM_MEMORY_LIMIT", "100M")
    with pytest.raises(ResourceError, match="Volterra matrix"):
        g.Q  # noqa: B018
    with pytest.raises(ResourceError, match="volterra_lower"):
        g.volterra_lower(lambda x, y: x + y)
    # a few rows are no square matrix: not refused (the last row: int_0^1 (1 + y) dy = 3/2)
    last = g.volterra_lower(lambda x, y: x + y, rows=[-1])
    assert last.shape == (1, 20001) and last.sum() == pytest.approx(1.5, rel=1e-8)


def test_chebyshev_lobatto_nodes_are_numpys_chebyshev_points_of_the_second_kind():
    """The one construction of the Chebyshev–Lobatto nodes (grids, fingerprint probes, the
    observer kernels' tensor grid) against numpy.polynomial.chebyshev.chebpts2 on [-1, 1]."""
    from numpy.polynomial.chebyshev import chebpts2

    from thermobeam._core.gridops import chebyshev_lobatto

    for N in (4, 7, 24, 128):
        x = chebyshev_lobatto(N)
        assert x[0] == 0.0 and x[-1] == 1.0 and np.all(np.diff(x) > 0)
        assert np.allclose(x, 0.5 * (chebpts2(N + 1) + 1.0), rtol=0, atol=1e-15)
        assert np.array_equal(make_grid("chebyshev", N).x, x)


def test_mapped_rules_are_shared_between_grids_up_to_their_size_limit(monkeypatch):
    # A new plant (another operating point) builds a new grid: its rules are the first grid's
    # own arrays, and the integral matrices are the same as with rules built from its nodes.
    f = lambda x, y: np.cos(x - 2 * y)
    a, b = make_grid("chebyshev", 24), make_grid("chebyshev", 24)
    Va, Vb = a.volterra_lower(f), b.volterra_lower(f)
    assert a._rules[(0.0, 25, True)] is b._rules[(0.0, 25, True)]
    monkeypatch.setattr(grid_module, "SHARED_RULE_BYTES", 0)  # every rule its grid's own
    c = make_grid("chebyshev", 24)
    Vc = c.volterra_lower(f)
    assert c._rules[(0.0, 25, True)] is not a._rules[(0.0, 25, True)]
    np.testing.assert_array_equal(Va, Vb)
    np.testing.assert_array_equal(Va, Vc)
    # and both are the integral: int_0^x cos(x - 2y) dy = (sin(x) + sin(x)) / 2 = sin(x)
    np.testing.assert_allclose(Va @ np.ones(25), np.sin(a.x), atol=1e-13)
    # a grid with other nodes (built by hand) never takes the shared rules of its N
    monkeypatch.setattr(grid_module, "SHARED_RULE_BYTES", 48 * 2**20)
    odd = dataclasses.replace(a, x=np.sqrt(a.x))
    odd.volterra_lower(f)
    assert odd._rules[(0.0, 25, True)] is not a._rules[(0.0, 25, True)]
