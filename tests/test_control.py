"""State-feedback law on the semi-discrete plant, with closed-form kernels.

Independent truth: when only A, B (and the BC/ODE constants) are non-zero, the kernel system
(kerK)-(kerPUpb) has the closed form l = 0, p = 0, Upsilon = 0, gamma(x) = -K e^{eps2 A x},
k(x, y) = eps2 K e^{eps2 A (x - y)} B (k transported along x - y from (kerKb)), and the target
system's spectrum is eig(A + B K), -c1bar and the heat eigenvalues -kappa0 n^2 pi^2 (beta and
eta are nilpotent transports)."""

from types import SimpleNamespace

import numpy as np
import pytest

from thermobeam import MixedSystem, ParameterError, SemiDiscretePlant, make_grid
from thermobeam.design.control import (
    LAW_ROWS,
    c1bar_sufficient_bound,
    design_K,
    direct_state_feedback,
    kernel_integrals,
    transformation_rows,
)

E1, E2, A, B = 0.8, 1.25, 1.5, 0.7


def plant_and_kernels(kind="chebyshev", N=32, poles=(-2.0,)):
    sy = MixedSystem(eps1=E1, eps2=E2, kappa0=0.4, q0=1.1, q1=0.9, c0=0.6, cz=0.4, A=[[A]],
                     B=[[B]], C=[[0.5]], p2=[[0.0]], q=[[1, 0.5]], Ad=[[0, np.pi], [-np.pi, 0]])
    K = design_K(sy, poles=poles)
    k0 = float(K[0, 0])
    ker = SimpleNamespace(
        k=lambda x, y: E2 * k0 * B * np.exp(E2 * A * (x - y)),
        l=lambda x, y: np.zeros(np.broadcast(x, y).shape),
        p=lambda x, y: np.zeros(np.broadcast(x, y).shape),
        gamma=lambda x: (-k0 * np.exp(E2 * A * np.asarray(x)))[..., None],
        Upsilon=lambda x: np.zeros(np.shape(x) + (2,)))
    return SemiDiscretePlant(sy, make_grid(kind, N)), ker, K


@pytest.mark.parametrize("route", ["pde", "exact-boundary"])
def test_closed_loop_spectrum_is_the_target_spectrum(route):
    plant, ker, K = plant_and_kernels(N=48)
    assert K[0, 0] == pytest.approx((-2.0 - A) / B)
    sf = direct_state_feedback(plant, ker, K, c1bar=3.0, route=route)
    lam = np.linalg.eigvals(plant.without_d() + (plant.B @ sf.F)[:-2, :-2])
    lam = lam[np.argsort(-lam.real)]
    assert lam[0] == pytest.approx(-2.0, abs=1e-8)
    assert lam[1] == pytest.approx(-3.0, abs=1e-8)
    assert lam[2] == pytest.approx(-0.4 * np.pi**2, abs=1e-8)
    assert sf.design_rate == pytest.approx(-2.0)


def test_beta_at_one_decays_exactly_at_c1bar():
    # beta(1, t) e^{c1bar t} is constant along the discrete closed loop (exact propagator).
    from thermobeam import propagate

    plant, ker, K = plant_and_kernels(N=24)
    sf = direct_state_feedback(plant, ker, K, c1bar=3.0, route="exact-boundary")
    x = plant.grid.x
    S0 = plant.initial_state(np.sin(np.pi * x), np.cos(2 * x), np.sin(np.pi * x), 0.3, [1.0],
                             [1.0, 0.0])
    tr = propagate(sf.A_cl, plant.B, S0, 2.0, 0.1)
    b1 = tr.S @ sf.T[-1]
    assert b1 * np.exp(3.0 * tr.t) == pytest.approx(np.full(tr.t.size, b1[0]), rel=1e-9)


@pytest.fixture(scope="module")
def generic_kernels():
    """The generic plant (every coupling non-zero: l, p, Upsilon too) with its solved kernels."""
    from thermobeam.design.kernels import solve_controller_kernels
    from thermobeam.examples.plants import generic_output_feedback_scenario

    sy = generic_output_feedback_scenario().system
    K = design_K(sy, poles=[-1.0, -2.0][: sy.n])
    return sy, solve_controller_kernels(sy, K, nx=48), K


@pytest.mark.parametrize("route", ["pde", "exact-boundary"])
@pytest.mark.parametrize("kind, N", [("chebyshev", 20), ("upwind", 120)])
def test_the_law_from_its_last_rows_equals_the_law_from_every_row(generic_kernels, kind, N,
                                                                   route):
    # The law reads only beta(1): from kernel_integrals' LAW_ROWS it is the law from the whole
    # matrices, and T, formed when read, is transformation_rows.  To rounding, amplified by the
    # kernels' interpolation stencils: the kernels at a batch of points round by its layout
    # (numpy's sums by their memory alignment), 3e-13 relative in the last row on Chebyshev
    # N = 20 (bit for bit on N = 24 and on the upwind grid)
    sy, ker, K = generic_kernels
    plant = SemiDiscretePlant(sy, make_grid(kind, N))
    full = kernel_integrals(plant, ker)
    last = kernel_integrals(plant, ker, rows=LAW_ROWS)
    assert full.rows is None and last.rows == LAW_ROWS
    for a, b in ((full.Vk, last.Vk), (full.Vl, last.Vl), (full.Vp, last.Vp)):
        scale = np.abs(b).max()
        assert scale > 0 and np.abs(a[-1:] - b).max() <= 1e-11 * scale
    a = direct_state_feedback(plant, ker, K, c1bar=3.0, route=route, integrals=full)
    b = direct_state_feedback(plant, ker, K, c1bar=3.0, route=route, integrals=last)
    c = direct_state_feedback(plant, ker, K, c1bar=3.0, route=route)
    assert np.abs(a.F - b.F).max() <= 1e-11 * np.abs(a.F).max() and np.array_equal(b.F, c.F)
    T = transformation_rows(plant, ker)
    assert c._T is None and np.array_equal(c.T, T) and c.T is c.T and not c.T.flags.writeable


def test_integrals_of_rows_that_are_not_nodes_are_refused_naming_rows(generic_kernels):
    sy, ker, _ = generic_kernels
    plant = SemiDiscretePlant(sy, make_grid("chebyshev", 20))
    for bad in ([21], [-22], [], [0.5]):
        with pytest.raises(ParameterError, match="rows") as info:
            kernel_integrals(plant, ker, rows=bad)
        assert info.value.parameter == "rows"


def test_the_law_refuses_integrals_of_other_rows(generic_kernels):
    sy, ker, K = generic_kernels
    plant = SemiDiscretePlant(sy, make_grid("chebyshev", 20))
    for bad in (kernel_integrals(plant, ker, rows=[3]), kernel_integrals(plant, ker, rows=[0, -1]),
                tuple(kernel_integrals(plant, ker).Vk for _ in range(3))):
        with pytest.raises(ParameterError, match="LAW_ROWS"):
            direct_state_feedback(plant, ker, K, c1bar=3.0, integrals=bad)


def test_a_law_whose_transformation_would_not_fit_is_refused_before_any_work(monkeypatch):
    # T (read by the results) needs the integrals on every row; on a large upwind grid they
    # do not fit a 100 MiB limit: refused at the design, not after a simulation
    from thermobeam.errors import ResourceError

    plant, ker, K = plant_and_kernels(kind="upwind", N=20000)
    monkeypatch.setenv("THERMOBEAM_MEMORY_LIMIT", "100M")
    with pytest.raises(ResourceError, match="transformation T"):
        direct_state_feedback(plant, ker, K, c1bar=3.0)


def test_design_errors():
    plant, ker, K = plant_and_kernels()
    with pytest.raises(ParameterError, match="Hurwitz"):
        design_K(plant.system, K=[[0.0]])
    with pytest.raises(ParameterError, match="left half-plane"):
        design_K(plant.system, poles=[1.0])
    with pytest.raises(ParameterError, match="c1bar"):
        direct_state_feedback(plant, ker, K, c1bar=-1.0)
    sy0 = MixedSystem(eps1=1, eps2=1, kappa0=1, q0=1, q1=1, A=[[1.0]], B=[[0.0]], C=[[1]],
                      p2=[[0]], q=[[1]], Ad=[[0]])
    with pytest.raises(ParameterError, match=r"\(A, B\).*controllable"):
        design_K(sy0, poles=[-1.0])


def test_paper_bound_for_c1bar_scalar_case():
    # Closed form for n = 1, Q1 = 1: P1 = 1/(2 a_X), bound = (e/2)(4 P1^2 B^2 + 1) + 1/2.
    plant, _, K = plant_and_kernels()
    aX = 2.0
    P1 = 1 / (2 * aX)
    assert c1bar_sufficient_bound(plant.system, K) == pytest.approx(
        np.e / 2 * (4 * P1**2 * B**2 + 1) + 0.5)
