"""State-feedback closed loops on the blade and on the generic test plant (issue: Sec. III).

Independent truths: the target system's spectrum (eig(A + B K), -c1bar, the heat eigenvalues
-kappa0 n^2 pi^2 — beta and eta are nilpotent transports), the design rate
max(eig(A + B K), -c1bar), and the exact solution beta(1, t) = beta(1, 0) e^{-c1bar t} of the
dynamic boundary (eq:beta1).
"""

import numpy as np
import pytest

from mms import generic_test_plant
from thermobeam import SemiDiscretePlant, load_preset, make_grid, propagate
from thermobeam.design.control import design_K, direct_state_feedback
from thermobeam.design.kernels import solve_controller_kernels
from thermobeam.runs.run import rightmost_eigenvalue, simulate_scenario

PAPER = load_preset("paper")


def closed_loop_spectrum(law):
    p = law.plant
    keep = np.r_[0 : p.layout.d.start]
    lam = np.linalg.eigvals(law.A_cl[np.ix_(keep, keep)])
    return lam[np.argsort(-lam.real)]


@pytest.fixture(scope="module")
def blade_design():
    sy = PAPER.system
    d = PAPER.design
    K = design_K(sy, poles=d.K_poles)
    kernels = solve_controller_kernels(sy, K, nx=d.kernel_nx)
    return sy, K, kernels


def test_blade_default_design_meets_the_design_rate(blade_design):
    sy, K, kernels = blade_design
    rights = {}
    for N in (PAPER.simulation.nx, 192):
        law = direct_state_feedback(SemiDiscretePlant(sy, make_grid("chebyshev", N)), kernels, K,
                                    PAPER.design.c1bar)
        lam = closed_loop_spectrum(law)
        assert np.all(lam.real < 0)
        # eigvals alone is off by up to ~1e-2 here (the eigenvalue's condition number is
        # ~4e10: kernels that differ by 2e-13 moved it from -1.0018 to -1.0003 at nx 160, from
        # -1.0030 to -1.0134 at 192); the refined value is what a design reports
        keep = np.r_[0 : law.plant.layout.d.start]
        rights[N] = rightmost_eigenvalue(law.A_cl[np.ix_(keep, keep)])
        assert rights[N] == pytest.approx(law.design_rate, rel=0.05)
    assert law.design_rate == pytest.approx(-1.0)
    # Converged in nx: the finer grid moves the rightmost eigenvalue by < 1 %.
    assert rights[192] == pytest.approx(rights[PAPER.simulation.nx], rel=0.01)


def test_blade_low_order_variant_fails(blade_design):
    # The reason for the Chebyshev default: with the same kernels and law, the first-order
    # upwind plant's closed loop is unstable (docs/theory/numerical_methods.md §1: gains of
    # 1e4-1e5 turn O(1/nx) operator errors into O(1) eigenvalue shifts).
    sy, K, kernels = blade_design
    law = direct_state_feedback(SemiDiscretePlant(sy, make_grid("upwind", 200)), kernels, K,
                                PAPER.design.c1bar)
    assert closed_loop_spectrum(law)[0].real > 1.0


def test_blade_exact_boundary_route_has_unstable_zero_dynamics(blade_design):
    # docs/control_study.md: beta(1) decays exactly, but the discrete zeros of beta(1) include
    # high-frequency modes with Re > 0, which is why 'pde' is the default route.
    sy, K, kernels = blade_design
    law = direct_state_feedback(SemiDiscretePlant(sy, make_grid("chebyshev", 128)), kernels, K,
                                PAPER.design.c1bar, route="exact-boundary")
    top = closed_loop_spectrum(law)[0]
    assert top.real > 0 and abs(top.imag) > 100


def test_blade_beta_at_one_decays_at_c1bar(blade_design):
    # Compatible smooth data: xi(1) = -q1 eta(1) + q0 z, eta(0) = xi(0) + C X, u(0) = p2 X.
    sy, K, kernels = blade_design
    C, q0, X0, z0 = sy.C[0, 0], sy.q0, 2.0, 1.0
    devs = {}
    for N in (96, 192):
        plant = SemiDiscretePlant(sy, make_grid("chebyshev", N))
        S0 = plant.initial_state(lambda x: q0 * z0 * x + 0.5 * np.sin(2 * np.pi * x),
                                 lambda x: C * X0 * (1 - x) + 0.5 * np.sin(np.pi * x),
                                 lambda x: sy.p2[0, 0] * X0 * (1 - x), z0, [X0], [0.0, 0.0])
        for route in ("pde", "exact-boundary"):
            law = direct_state_feedback(plant, kernels, K, 10.0, route=route)
            tr = propagate(law.A_cl, plant.B, S0, 3.0, 0.05)
            b1 = tr.S @ law.T[-1]
            terms = np.abs(tr.S * law.T[-1]).sum(axis=1)  # size of what cancels in beta(1)
            dev = np.abs(b1 - b1[0] * np.exp(-10.0 * tr.t))
            devs[N, route] = dev.max() / abs(b1[0])
            if route == "exact-boundary":
                # Exact up to the propagator's rounding on the cancelling terms.
                assert (dev / terms).max() < 1e-8
    # 'pde': exact only to discretisation error, which falls with nx (measured ~ nx^-3).
    assert devs[192, "pde"] < 0.25 * devs[96, "pde"] and devs[192, "pde"] < 5e-3


@pytest.mark.parametrize("d0", [(0.0, 0.0), "S0"])
def test_blade_X_decays_at_the_design_rate(d0):
    sc = PAPER.with_overrides({"initial": {"d0": d0}})
    res = simulate_scenario(sc, loop="state-feedback", t_final=16.0, dt_out=0.05)
    sp, m = res.summary.design.spectrum, res.metrics
    assert sp.rightmost_eigenvalue == pytest.approx(sp.design_rate, rel=0.05)
    assert sp.design_rate == sp.controller_design_rate == res.controller.design_rate
    # Fitted on the second half, past the transient (peak |X| ~ 2e4 with the paper's data).
    assert m.X_rate_fit == pytest.approx(sp.design_rate, rel=0.05)
    assert m.X_final < 1e-2 * m.X_initial
    E = res.dataset["energy"].values
    if d0 == (0.0, 0.0):
        assert E[-1] < 1e-6 * E.max()  # everything decays without disturbance
    else:
        assert E[-1] < 1e-4 * E.max()  # bounded by the heat-flux disturbance (UUB)
    assert "beta" in res.dataset and res.dataset["beta"].dims == ("t", "x")


def test_generic_plant_closed_loop_is_the_target_spectrum():
    # eps1 != eps2, n = m = 2, every coefficient non-zero; K places eig(A+BK) at -1, -2.
    sy = generic_test_plant()
    K = design_K(sy, poles=[-1.0, -2.0])
    kernels = solve_controller_kernels(sy, K, nx=100)
    law = direct_state_feedback(SemiDiscretePlant(sy, make_grid("chebyshev", 32)), kernels, K,
                                c1bar=3.0)
    lam = closed_loop_spectrum(law)
    assert lam[:4] == pytest.approx([-1.0, -2.0, -3.0, -sy.kappa0 * np.pi**2], abs=1e-3)
    assert law.design_rate == pytest.approx(-1.0)


def test_blade_output_feedback_converges():
    # Theorem 3: X -> 0 and everything bounded with d != 0; the observer error decays.  The
    # composite's spectrum must lie in the open left half-plane and, in error coordinates
    # (separation: eig(A + B F) and eig(A_o)), at the slower of the two design rates.
    res = simulate_scenario(PAPER, loop="output-feedback", t_final=30.0, dt_out=0.05)
    sp = res.summary.design.spectrum
    assert sp.rightmost_eigenvalue < 0
    assert sp.observer_design_rate == pytest.approx(-2.0)
    assert sp.design_rate == max(sp.controller_design_rate, sp.observer_design_rate)
    assert sp.rightmost_eigenvalue == pytest.approx(sp.design_rate, rel=0.05)
    X = res.dataset["X"].values
    assert abs(X[-1]) < 1e-7 * np.abs(X).max()
    err = np.abs(res.dataset["xi_err"].values).max(axis=1)
    assert err[-1] < 1e-6 * err.max()
    assert np.abs(res.dataset["d_err"].values[-1]).max() < 1e-6 * 7400
