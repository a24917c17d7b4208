"""Convergence of the semi-discrete plant: manufactured solutions, open-loop spectrum, growth.

Independent truths used here (each test names its own):

* MMS: a smooth manufactured solution of the full general form (gsz)–(gxd) on the generic test
  plant of docs/theory/numerical_methods.md §5 (thermobeam.examples.manufactured); its forcing is
  built from hand-coded analytic derivatives and Gauss–Legendre Volterra integrals, never from
  thermobeam's grid matrices.
* Spectrum: no closed form exists for the blade; the Chebyshev value is checked for
  self-consistency across resolutions and serves as the limit for the upwind scheme.
* Growth: the slope of log|X(t)| of a simulated trajectory against the rightmost eigenvalue
  computed by LAPACK (two different computations of the same number).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate

from mms import (
    ManufacturedSolution,
    blade_open_loop_growth,
    blade_rightmost,
    gauss_volterra,
    generic_test_plant,
    generic_test_plant_coefficients,
    mms_error,
    observed_orders,
)
from references import BLADE_LAMBDA
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.simulate import propagate
from thermobeam.plant.semidiscrete import SemiDiscretePlant


@pytest.fixture(scope="module")
def coeffs():
    return generic_test_plant_coefficients()


@pytest.fixture(scope="module")
def solution(coeffs):
    return ManufacturedSolution(coeffs)


# --- the manufactured solution itself ---------------------------------------------------------
def test_generic_plant_builds():
    sy = generic_test_plant()
    assert (sy.n, sy.m) == (2, 2)
    assert sy.eps1 != sy.eps2
    sy.require_controllable()
    sy.require_observable()
    sy.require_assumption1()


@pytest.mark.parametrize("t", [0.0, 0.37, 1.0, 2.5])
def test_manufactured_solution_satisfies_boundary_conditions(solution, t):
    # Truth: the four boundary conditions (gsxib), (gsetab), (gxub) evaluated on the closed form.
    defects = solution.boundary_defects(t)
    assert max(abs(v) for v in defects.values()) < 1e-13, defects


def test_manufactured_derivatives_match_finite_differences(solution):
    # Truth: 4th-order central differences of the closed forms (catches a mistyped derivative).
    x = np.linspace(0.05, 0.95, 7)
    h = 1e-3

    def fd(f, s):
        return (-f(s + 2 * h) + 8 * f(s + h) - 8 * f(s - h) + f(s - 2 * h)) / (12 * h)

    for phi, a in solution.xi_terms + solution.eta_terms + solution.u_terms:
        np.testing.assert_allclose(phi.df(x), fd(phi.f, x), atol=1e-9)
        np.testing.assert_allclose(phi.d2f(x), fd(phi.df, x), atol=1e-9)
        for t in (0.2, 0.9):
            assert abs(a.df(t) - fd(a.f, t)) < 1e-9
    for fn in (solution.Xfn, solution.dfn, solution.zfn, solution.Ufn):
        for t in (0.2, 0.9):
            np.testing.assert_allclose(fn.df(t), fd(fn.f, t), atol=1e-9)


def test_gauss_volterra_matches_quad(coeffs, solution):
    # Truth: adaptive scipy.integrate.quad of the same integrand.
    x = np.array([0.0, 0.13, 0.5, 0.871, 1.0])
    for kname, terms in (("f22", solution.xi_terms), ("f11", solution.eta_terms),
                         ("f23", solution.u_terms)):
        kern = coeffs[kname]
        for phi, _ in terms:
            got = gauss_volterra(kern, phi.f, x)
            ref = [scipy.integrate.quad(lambda y, xi=xi, kern=kern, phi=phi:
                                        float(kern(xi, y) * phi.f(np.array(y))),
                                        0.0, xi, epsabs=1e-14, epsrel=1e-13)[0] for xi in x]
            np.testing.assert_allclose(got, ref, atol=1e-13, rtol=1e-12)


def test_forcing_is_zero_in_d_rows_and_finite(coeffs, solution):
    plant = SemiDiscretePlant(generic_test_plant(), make_grid("chebyshev", 12))
    F = solution.forcing(plant.layout, plant.grid.x)(0.4)
    assert np.all(np.isfinite(F))
    assert np.all(F[plant.layout.d] == 0.0)
    assert np.abs(F).max() > 0.1  # the manufactured state is not a free solution


# --- MMS convergence ----------------------------------------------------------------------------
@pytest.mark.slow
def test_chebyshev_mms_converges_exponentially():
    # Truth: the manufactured solution at the nodes at t = T (ivp, rtol 1e-12).
    nxs = [8, 16, 24, 32]
    errs = [mms_error("chebyshev", nx)["error"] for nx in nxs]
    assert errs[0] > 1e-5  # the test is not trivially resolved at nx = 8
    assert errs[1] < 1e-3 * errs[0]  # orders of magnitude per 8 more nodes ...
    assert errs[2] < 1e-2 * errs[1] or errs[2] < 1e-13  # ... until rounding is reached
    assert errs[2] < 1e-8 and errs[3] < 1e-8
    assert max(errs[2:]) < 1e-12


@pytest.mark.slow
def test_upwind_mms_converges_first_order():
    # Truth: the manufactured solution at the nodes; time error (rtol 1e-9) << spatial error.
    nxs = [25, 50, 100, 200]
    errs = [mms_error("upwind", nx, rtol=1e-9, atol=1e-11)["error"] for nx in nxs]
    orders = observed_orders(nxs, errs)
    assert all(0.8 < p < 1.3 for p in orders), (errs, orders)


def test_input_channel_in_mms():
    # Truth: the manufactured solution; U(t) enters (gsz) with a + sign through the plant's B.
    with_u = mms_error("chebyshev", 16, with_U=True)
    without_u = mms_error("chebyshev", 16, with_U=False)
    assert with_u["error"] < 1e-9 and without_u["error"] < 1e-9
    # Control: if U is fed through B *and* kept in the forcing, z (and everything downstream)
    # must be wrong by O(|U|): the channel is really exercised.
    coeffs = generic_test_plant_coefficients()
    plant = SemiDiscretePlant(generic_test_plant(), make_grid("chebyshev", 16))
    ms = ManufacturedSolution(coeffs)
    S0 = ms.exact_state(plant.layout, plant.grid.x, 0.0)
    F = ms.forcing(plant.layout, plant.grid.x, with_U=False)
    tr = propagate(plant.A, plant.B, S0, 1.0, 1.0, U=ms.U, forcing=F, method="ivp",
                   options={"rtol": 1e-10, "atol": 1e-12})
    assert abs(tr.S[-1, plant.layout.z] - ms.z(1.0)) > 0.1


def test_expm_first_order_hold_input_converges_second_order():
    # Truth: scipy Radau at rtol 1e-12 on the same operator (a different integrator); the
    # Van Loan first-order hold of U(t) is exact for piecewise linear U, so its error is O(dt^2).
    plant = SemiDiscretePlant(generic_test_plant(), make_grid("chebyshev", 10))
    ms = ManufacturedSolution(generic_test_plant_coefficients())
    S0 = ms.exact_state(plant.layout, plant.grid.x, 0.0)
    ref = propagate(plant.A, plant.B, S0, 1.0, 0.5, U=ms.U, method="ivp",
                    options={"rtol": 1e-12, "atol": 1e-13})
    errs = []
    for dt in (0.1, 0.05, 0.025):
        tr = propagate(plant.A, plant.B, S0, 1.0, 0.5, U=ms.U, method="expm", options={"dt": dt})
        errs.append(np.abs(tr.S[-1] - ref.S[-1]).max())
    orders = observed_orders([1 / 0.1, 1 / 0.05, 1 / 0.025], errs)
    assert all(1.8 < p < 2.2 for p in orders), (errs, orders)


# --- the blade's open-loop spectrum -------------------------------------------------------------
def test_blade_spectrum_chebyshev_converged():
    # Truth: self-consistency across resolutions (no closed form for the blade).
    lam = [blade_rightmost("chebyshev", nx, k=1)[0] for nx in (24, 48, 96)]
    assert all(abs(v.imag) < 1e-9 for v in lam)
    re = np.array([v.real for v in lam])
    assert np.ptp(re) < 1e-6, re
    assert abs(re[0] - BLADE_LAMBDA) < 1e-6


@pytest.mark.slow
def test_blade_spectrum_upwind_first_order():
    # Truth: the Chebyshev limit (test above) as the exact value of the semi-discrete limit.
    nxs = [100, 200, 400]
    lam_ref = blade_rightmost("chebyshev", 48, k=1)[0].real
    errs = [abs(blade_rightmost("upwind", nx, k=1)[0].real - lam_ref) for nx in nxs]
    assert errs[-1] < 1e-3
    orders = observed_orders(nxs, errs)
    assert all(0.9 < p < 1.5 for p in orders), (errs, orders)
    assert orders[-1] < orders[0]  # pre-asymptotic order decreasing towards 1


# --- the paper's open loop grows ---------------------------------------------------------------
def test_blade_open_loop_grows_at_rightmost_eigenvalue():
    # Truth: LAPACK's rightmost eigenvalue of the same operator vs the slope of log|X| of an
    # exact-in-time (expm) trajectory from the paper's initial data.
    res = blade_open_loop_growth("chebyshev", 48, T=10.0)
    assert abs(res["rel_diff"]) < 1e-2, res["rel_diff"]
    assert abs(res["eigenvalue"] - BLADE_LAMBDA) < 1e-6
    X = np.abs(res["X"])
    late = res["t"] >= 5.0
    assert np.all(np.diff(X[late]) > 0)  # monotone growth, no decay
    assert X[-1] > 1e25
