"""Controller kernels of Sec. III (grid method): definition-based residual, closed forms, blade.

Independent truths used (each test names its own):

* Definition-based residual (docs/theory/controller_kernels.md §7): beta and beta_t from the
  definition (cxi2bt) with the plant right-hand sides, by Gauss quadrature of the kernel callables
  (:mod:`thermobeam.design.kernels.checks`); no kernel equation is used.
* Constant c1, c2: exact successive approximations in polynomial arithmetic
  (:func:`thermobeam.design.kernels.references.constant_case_picard`, our own derivation) and the
  exact rational values of ``scripts/constant_case_exact.py`` (docs/theory/controller_kernels.md
  §7).
* Point source alone / step source alone: closed-form sine modes with the quasi-static part
  subtracted, 2e5 modes (:mod:`thermobeam.design.kernels.references`,
  docs/theory/controller_kernels.md
  §7).
* Blade: self-convergence between grids and the magnitudes from an independent second-order
  solver (``python scripts/independent_controller.py --blade``).
"""

from __future__ import annotations

import numpy as np
import pytest

from plants import CONSTANT_REFERENCE, GENERIC_K, blade_plant, generic_plant, solved
from thermobeam.design.kernels import KernelConvergenceError, solve_controller_kernels
from thermobeam.design.kernels.checks import definition_residual
from thermobeam.design.kernels.references import (
    constant_case_picard,
    point_source_series,
    step_source_series,
)
from thermobeam.errors import ParameterError


# ------------------------------------------------------------------ definition-based residual
def test_definition_residual_converges_on_generic_plant():
    # truth: eps2 beta_t = beta_x for ANY valid kernels (transport of the target system); beta,
    # beta_t from (cxi2bt) and the plant, nothing from the kernel equations
    res = {nx: definition_residual(solved("generic", nx)) for nx in (48, 96)}
    r48, r96 = (np.abs(res[n]["residual"]).max() for n in (48, 96))
    scale = np.abs(res[96]["beta"]).max()  # |beta| ~ 7.6 (docs/kernels.md)
    assert 5.0 < scale < 10.0
    assert r96 < 1e-6 * scale  # far below second order (docs/theory/numerical_methods.md §2)
    assert r48 > 3.0 * r96  # falls under refinement (measured 1.3e-6 -> 9e-8, docs/kernels.md)
    for n in (48, 96):
        assert abs(res[n]["beta0_defect"]) < 1e-12  # beta(0) = xi(0) - K X exactly


@pytest.mark.parametrize("variant, floor", [("printed-kerGma", 0.3), ("printed-kerUp", 0.5)])
def test_printed_equations_do_not_converge(variant, floor):
    # truth: the same definition-based residual; the printed (kerGma) repeats three terms, the
    # printed (kerUp) misses -int k G2 - r int l G1 (docs/theory/controller_kernels.md §4): O(1),
    # not converging
    r = [np.abs(definition_residual(solved("generic", nx, _variant=variant))["residual"]).max()
         for nx in (48, 96)]
    assert min(r) > floor
    assert abs(r[0] - r[1]) < 1e-3 * r[0]  # no convergence (measured 0.56 and 0.84)


# ------------------------------------------------------------------ closed forms
def test_constant_case_against_picard_and_exact_rationals():
    # truths: (a) our exact Picard iteration in the characteristic variables s = x - y,
    # w = r x + y (polynomial arithmetic, independent of the solver); (b) the exact rational
    # values of scripts/constant_case_exact.py (10 digits; k(1,1) = -40/41)
    kf, lf, gf, change = constant_case_picard(0.8, 1.25, 1.5, -1.0, 1.0, 0.5, -2.0)
    assert change < 1e-15
    ref = CONSTANT_REFERENCE
    assert abs(kf(1.0, 0.0) - ref["k(1,0)"]) < 1e-10
    assert abs(lf(1.0, 0.0) - ref["l(1,0)"]) < 1e-10
    assert abs(kf(1.0, 1.0) - ref["k(1,1)"]) < 1e-10
    assert abs(gf(1.0) - ref["gamma(1)"]) < 1e-10
    xs = np.linspace(0.0, 1.0, 21)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    m = Y <= X
    errs = {}
    for nx in (48, 96):
        ck = solved("constant", nx)
        errs[nx] = max(np.abs(ck.k(X[m], Y[m]) - kf(X[m], Y[m])).max(),
                       np.abs(ck.l(X[m], Y[m]) - lf(X[m], Y[m])).max(),
                       np.abs(ck.gamma(xs)[:, 0] - gf(xs)).max())
    assert errs[96] < 2e-10  # measured 7e-11 (docs/kernels.md)
    assert errs[48] < 1e-7  # measured 2.4e-8
    ck = solved("constant", 96)
    for key, val in (("k(1,0)", ck.k(1.0, 0.0)), ("l(1,0)", ck.l(1.0, 0.0)),
                     ("k(1,1)", ck.k(1.0, 1.0)), ("gamma(1)", ck.gamma(1.0)[0])):
        assert abs(val - ref[key]) < 1e-9, key


def test_point_source_kernel_against_fourier_series():
    # truth: closed-form sine modes of the point source (docs/theory/controller_kernels.md §7),
    # 2e5 modes, with
    # the quasi-static part -(mu2/Dh) G0 subtracted
    mu2, Dh = 0.7, 0.5
    ck = solved("mu2", 48)
    assert np.abs(ck.k_grid).max() == 0.0 and np.abs(ck.l_grid).max() == 0.0
    # at grid nodes (x = 1/24 lies in the corner layer, finer levels), then anywhere for x >= 0.2
    xs = np.array([2, 6, 24, 47, 48]) / 48.0
    ys = np.arange(49) / 48.0
    p_ref, f_ref = point_source_series(mu2, Dh, xs, ys)
    assert np.abs(ck.p(xs[:, None], ys[None, :]) - p_ref).max() < 1e-9
    assert np.abs(ck.p_y0(xs) - f_ref).max() < 1e-8
    xs = np.array([0.2, 0.37, 0.61, 0.93])
    ys = np.linspace(0.0, 1.0, 23) + 0.013
    ys[-1] = 1.0
    p_ref, f_ref = point_source_series(mu2, Dh, xs, ys)
    assert np.abs(ck.p(xs[:, None], ys[None, :]) - p_ref).max() < 5e-7  # interpolation, 1.4e-7
    assert np.abs(ck.p_y0(xs) - f_ref).max() < 1e-7
    # p_y(0+, 0) = -mu2/Dh (not p_y(0, 0) = 0) and the sqrt(x) law of
    # docs/theory/controller_kernels.md §6
    assert abs(ck.p_y0(0.0) + mu2 / Dh) < 1e-12
    x = 1e-6
    slope = (ck.p_y0(x) - ck.p_y0(0.0)) / np.sqrt(x)
    assert abs(slope - 2 / np.sqrt(np.pi) * mu2 * Dh**-1.5) < 1e-2 * mu2 * Dh**-1.5
    # jump of p_y across y = x equals mu2(x)/Dh
    h = 1e-4
    for xx in (0.3, 0.7):
        jump = ck.p_y(xx, xx + h) - ck.p_y(xx, xx - h)
        assert abs(jump - mu2 / Dh) < 1e-3 * mu2 / Dh


def test_heat_tables_of_one_diffusivity_do_not_leak_into_another():
    # The Filon tables are shared by every diffusivity Dh (they depend on the grid only), the
    # march tables are not: solves at Dh = 0.8, then 0.5, then 0.8 again on one nx each match
    # their own closed form (the point-source series, docs/theory/controller_kernels.md §7).
    from thermobeam.examples.plants import mu2_only_K, mu2_only_plant

    mu2, xs, ys = 0.7, np.array([6, 24, 40]) / 40.0, np.arange(41) / 40.0
    for Dh in (0.8, 0.5, 0.8):
        ck = solve_controller_kernels(mu2_only_plant(mu2, Dh), mu2_only_K(), nx=40)
        p_ref, f_ref = point_source_series(mu2, Dh, xs, ys)
        assert np.abs(ck.p(xs[:, None], ys[None, :]) - p_ref).max() < 1e-9
        assert np.abs(ck.p_y0(xs) - f_ref).max() < 1e-8


def test_step_source_kernel_against_fourier_series():
    # truth: closed-form sine modes for the source H = -f23 on y < x (k = l = 0)
    ck = solved("f23", 48)
    xs = np.array([0.1, 0.4, 1.0])
    ys = np.linspace(0.0, 1.0, 17)
    p_ref, f_ref = step_source_series(0.3, 0.5, xs, ys)
    assert np.abs(ck.p(xs[:, None], ys[None, :]) - p_ref).max() < 1e-8  # measured 3.8e-9
    assert np.abs(ck.p_y0(xs) - f_ref).max() < 1e-7


# ------------------------------------------------------------------ boundary conditions, API
def test_boundary_conditions_hold_on_generic_plant():
    # truth: (kerLGmab), (kerPb), (kerPUpb) as stated in the paper
    s = generic_plant()
    ck = solved("generic", 48)
    x = np.linspace(0.0, 1.0, 13)
    assert np.abs(ck.gamma(0.0) + GENERIC_K[0]).max() < 1e-14
    assert np.abs(ck.Upsilon(0.0)).max() < 1e-14
    assert np.abs(ck.l(x, x) + s.eps1 * s.c2(x) / (s.eps1 + s.eps2)).max() < 1e-10
    assert np.abs(ck.p(x, 0.0 * x)).max() < 1e-14 and np.abs(ck.p(x, 1.0 + 0.0 * x)).max() < 1e-14
    assert np.abs(ck.p(0.0 * x, x)).max() < 1e-14
    assert ck.gamma(np.zeros((3, 4))).shape == (3, 4, 2)
    assert ck.Upsilon(np.zeros(5)).shape == (5, 2)
    assert ck.k(np.ones((2, 3)), np.zeros((2, 3))).shape == (2, 3)
    with pytest.raises(ParameterError):
        ck.k(0.5, 0.6)  # outside D


def test_bad_gain_and_non_convergence_raise():
    s = generic_plant()
    with pytest.raises(ParameterError):
        solve_controller_kernels(s, [[1.0, 2.0, 3.0]], nx=48)
    with pytest.raises(KernelConvergenceError) as info:
        solve_controller_kernels(s, GENERIC_K, nx=48, max_iter=2, corner_levels=0)
    msg = str(info.value)
    assert "grid" in msg and "nx=48" in msg and "2 iterations" in msg


# ------------------------------------------------------------------ sweep orders
@pytest.mark.parametrize("name", ["generic", "blade"])
def test_gauss_seidel_and_jacobi_sweeps_reach_one_fixed_point(name):
    # truth: the Jacobi order (every kernel from the last iterate) solves the same discrete
    # equations by another iteration; a Gauss-Seidel sweep that formed a term wrongly would
    # converge elsewhere or not at all (one that only took the old k somewhere would not: the
    # sweep counts below catch that)
    gs, jac = solved(name, 48), solved(name, 48, sweep_order="jacobi")
    assert gs.info["sweep_order"] == "gauss-seidel" and jac.info["sweep_order"] == "jacobi"
    assert gs.info["jacobi_from"] == (None,) * 4  # no level fell back
    for a, b in ((gs.k_grid, jac.k_grid), (gs.l_grid, jac.l_grid),
                 (gs.gamma_grid, jac.gamma_grid), (gs.p_grid, jac.p_grid),
                 (gs.Upsilon_grid, jac.Upsilon_grid)):
        assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max()
    assert gs.iterations < jac.iterations


def test_a_diverging_gauss_seidel_level_goes_on_in_jacobi_order():
    # the blade on 26 intervals has no corner refinement: there Gauss-Seidel sweeps diverge
    # (measured: the change grows to ~1.6 by sweep 60) while Jacobi sweeps converge; truth: the
    # Jacobi-order solve from zero
    with pytest.warns(UserWarning, match="no corner refinement"):
        s, K = blade_plant()
        ck = solve_controller_kernels(s, K, nx=26)
        jac = solve_controller_kernels(s, K, nx=26, sweep_order="jacobi")
    assert ck.info["jacobi_from"][0] is not None and ck.info["corner_levels"] == 0
    assert jac.info["jacobi_from"] == (None,)
    for a, b in ((ck.k_grid, jac.k_grid), (ck.gamma_grid, jac.gamma_grid)):
        assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max()
    with pytest.raises(ParameterError, match="sweep_order"):
        solve_controller_kernels(s, K, nx=48, sweep_order="red-black")


# ------------------------------------------------------------------ blade
@pytest.mark.slow
def test_blade_kernels_magnitudes_and_convergence():
    # truths: the magnitudes from the independent second-order solver (gamma(1) = 2.0645e4,
    # k(1,0) = -7.1513e4, l(1,0) = 1.9911e4 for A + B K = -2;
    # python scripts/independent_controller.py --blade) and self-convergence; eps1 = eps2 for
    # the blade, so the generic-plant tests above carry the eps1/eps2 checks
    s, K = blade_plant()
    assert abs(float(s.A[0, 0] + s.B[0, 0] * K[0, 0]) + 2.0) < 1e-12
    vals = {}
    for nx in (48, 96):
        ck = solved("blade", nx)
        vals[nx] = np.array([ck.gamma(1.0)[0], ck.k(1.0, 0.0), ck.l(1.0, 0.0)])
    g1, k10, l10 = np.abs(vals[96])
    assert 1.5e4 < g1 < 3e4 and 5e4 < k10 < 1e5 and 1.5e4 < l10 < 3e4
    rel = np.abs(vals[48] - vals[96]) / np.abs(vals[96])
    assert rel.max() < 3e-5  # measured 1.5e-5 (48 vs 96) and 2e-8 (96 vs 128), docs/kernels.md
    r = definition_residual(solved("blade", 96))
    assert np.abs(r["residual"]).max() < 1e-5 * np.abs(r["beta"]).max()
    # the Gauss-Seidel order of the sweeps (l from the new k): 14 sweeps on the outer level
    # measured, where taking every kernel from the last iterate needed 27
    assert solved("blade", 96).iterations <= 16
