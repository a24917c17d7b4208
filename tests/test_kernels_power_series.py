"""The paper's power-series method (docs/theory/numerical_methods.md §2) against the grid solver
and closed forms.

Independent truths: the exact Picard polynomials of the constant case (our derivation) and the
exact rational values of scripts/constant_case_exact.py; elsewhere the grid solver (whose own
checks are in test_kernels_controller.py) and the residuals of the fitted polynomials at points
not used for collocation.
"""

from __future__ import annotations

import numpy as np
import pytest

from plants import (
    CONSTANT_K,
    CONSTANT_REFERENCE,
    GENERIC_K,
    blade_plant,
    constant_plant,
    generic_plant,
    solved,
)
from thermobeam.design.kernels import solve_controller_kernels
from thermobeam.design.kernels.references import constant_case_picard

_PTS = np.linspace(0.0, 1.0, 11)
_X, _Y = np.meshgrid(_PTS, _PTS, indexing="ij")
_M = _Y <= _X


def _rel_diff(ps, grid):
    k = np.abs(ps.k(_X[_M], _Y[_M]) - grid.k(_X[_M], _Y[_M])).max() / np.abs(grid.k_grid).max()
    l = np.abs(ps.l(_X[_M], _Y[_M]) - grid.l(_X[_M], _Y[_M])).max() / np.abs(grid.l_grid).max()
    g = np.abs(ps.gamma(_PTS) - grid.gamma(_PTS)).max() / np.abs(grid.gamma_grid).max()
    return k, l, g


def test_constant_case_degree_10():
    # truth: exact Picard polynomials (references.constant_case_picard) and the exact rational
    # values (scripts/constant_case_exact.py); analytic data, so the degree-10 fit is spectrally
    # accurate (docs/kernels.md: 1e-11)
    ps = solve_controller_kernels(constant_plant(), CONSTANT_K, nx=48, method="power-series")
    kf, lf, gf, _ = constant_case_picard(0.8, 1.25, 1.5, -1.0, 1.0, 0.5, -2.0)
    assert np.abs(ps.k(_X[_M], _Y[_M]) - kf(_X[_M], _Y[_M])).max() < 1e-9
    assert np.abs(ps.l(_X[_M], _Y[_M]) - lf(_X[_M], _Y[_M])).max() < 1e-9
    assert np.abs(ps.gamma(_PTS)[:, 0] - gf(_PTS)).max() < 1e-10
    assert abs(ps.k(1.0, 0.0) - CONSTANT_REFERENCE["k(1,0)"]) < 1e-9
    res = ps.info["residual"]
    assert max(res["kerK"], res["kerL"], res["kerGma"]) < 1e-9
    assert ps.method == "power-series"


def test_generic_plant_agrees_with_grid_to_the_heat_limited_accuracy():
    # truth: the grid solver; the heat coupling gives gamma a sqrt-type term (p_y(x, 0) jumps at
    # x = 0) that polynomials cannot follow: algebraic convergence (docs/kernels.md: 7e-6 at N = 10)
    grid = solved("generic", 96)
    diffs = {}
    for deg in (6, 10):
        ps = solve_controller_kernels(generic_plant(), GENERIC_K, nx=48, method="power-series",
                                      degree=deg)
        diffs[deg] = max(_rel_diff(ps, grid))
        res = ps.info["residual"]
        assert res["gamma(0)+K"] < 1e-10
    assert diffs[10] < 2e-5  # measured 7.6e-6
    assert diffs[6] > 2.0 * diffs[10]
    # the (kerGma) residual is where the polynomial fails: p_y(x, 0) jumps at x = 0
    assert res["kerGma"] > 1e-4


@pytest.mark.slow
def test_blade_degree_10_does_not_reproduce_the_kernels():
    # truth: the grid solver (converged to ~1e-8 there).  The paper's N = 10 power series cannot
    # represent the blade's kernels (docs/kernels.md, "Power series"): record the disagreement and
    # the residuals
    s, K = blade_plant()
    grid = solved("blade", 96)
    ps = solve_controller_kernels(s, K, nx=48, method="power-series", degree=10)
    k, l, g = _rel_diff(ps, grid)
    assert max(k, l, g) > 1e-2  # measured ~0.75: no agreement
    assert ps.info["residual"]["kerGma"] > 1.0
