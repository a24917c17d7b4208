"""The digital LQG of thermobeam.digital.lqg, each check against an independent truth.

* the sampled-data model against a Radau integration of the continuous plant (scipy's
  solve_ivp, tight tolerances), input switched at t_k + delta_u, the measurement read at
  t_{k+1} - delta_y from the integrated trajectory;
* the sampled-data model of a scalar system with delay against its closed form;
* the LQR and Kalman gains of a small system against python-control's dlqr / dlqe;
* the closed loop on the real blade at nx 32, stable, and stable on a finer plant (nx 48)
  that the controller reads only through its grid-independent measurements; the simulated
  loop (measurements read from the simulated trajectory) against the closed-loop matrix;
* the loop's spectrum depends on the delays only through their sum (the time-shift
  argument of the module docstring);
* bad inputs raise ParameterError naming the key.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.integrate

from thermobeam.digital import lqg as dg
from thermobeam.errors import ParameterError
from thermobeam.robustness.implemented import full_model
from thermobeam.runs.scenario import load_preset


@pytest.fixture(scope="module")
def model():
    return full_model(load_preset("real-blade"))


@pytest.fixture(scope="module")
def blade32(model):
    """The U-only design at nx 32 for the targets h = 0.1, delta_u = delta_y = 0.05."""
    cp = dg.continuous_plant(model, 32)
    ctrl = dg.design_lqg(dg.sample(cp, 0.1, input_delay=0.05, measurement_delay=0.05))
    return cp, ctrl


def _integrate(A, B, x0, pieces, t_read):
    """x at the end of piecewise-constant inputs ``pieces = [(duration, u), ...]`` by Radau
    (Jacobian A, rtol 1e-12), and x at time ``t_read`` (on a piece boundary)."""
    x, t, read = np.array(x0, float), 0.0, None
    for dur, u in pieces:
        if dur == 0:
            continue
        f = B @ u
        sol = scipy.integrate.solve_ivp(lambda _t, y, f=f: A @ y + f, (0.0, dur), x,
                                        method="Radau", jac=A, rtol=1e-12,
                                        atol=1e-14 * max(1.0, np.abs(x).max()))
        assert sol.success
        x, t = sol.y[:, -1], t + dur
        if abs(t - t_read) < 1e-12:
            read = x.copy()
    return x, read


@pytest.mark.parametrize("du, dy", [(0.05, 0.05), (0.03, 0.02), (0.0, 0.1), (0.1, 0.0)])
def test_sampled_model_matches_radau_integration(model, du, dy):
    # Truth: a stiff ODE integration of the continuous plant (design coordinates, root moment
    # as an input: two input columns), not the exponentials the model is built from.
    cp = dg.continuous_plant(model, 16, inputs="disk-torque+root-moment")
    h = 0.1
    sp = dg.sample(cp, h, input_delay=du, measurement_delay=dy)
    rng = np.random.default_rng(1)
    x0 = rng.standard_normal(cp.n)
    m, u = rng.standard_normal(2), rng.standard_normal(2)
    sigma = h - dy
    # pieces: m over [0, du), u over [du, h), split at sigma to read the measurement
    cuts = sorted({0.0, du, sigma, h})
    pieces = [(b - a, m if a < du else u) for a, b in itertools.pairwise(cuts)]
    x1, xs = _integrate(cp.A, cp.B, x0, pieces, sigma)
    if sigma == 0.0:
        xs = x0
    x1_model = sp.Phi @ x0 + sp.Gamma1 @ m + sp.Gamma0 @ u
    y_model = sp.Cx @ x0 + sp.Cm @ m + sp.D @ u
    assert np.linalg.norm(x1_model - x1) <= 1e-8 * np.linalg.norm(x1)
    y = cp.C @ xs
    assert np.linalg.norm(y_model - y) <= 1e-8 * np.linalg.norm(y)


def test_sampled_model_of_the_nodal_plant_matches_radau(model):
    # The unreduced nodal plant (first integrals kept): the same truth on the raw states.
    cp = dg.continuous_plant(model, 12, reduce=False)
    sp = dg.sample(cp, 0.1, input_delay=0.05, measurement_delay=0.05)
    rng = np.random.default_rng(2)
    x0 = rng.standard_normal(cp.n)
    m, u = rng.standard_normal(1), rng.standard_normal(1)
    x1, xs = _integrate(cp.A, cp.B, x0, [(0.05, m), (0.05, u)], 0.05)
    assert np.linalg.norm(sp.Phi @ x0 + sp.Gamma1 @ m + sp.Gamma0 @ u - x1) \
        <= 1e-8 * np.linalg.norm(x1)
    assert np.linalg.norm(sp.Cx @ x0 + sp.Cm @ m - cp.C @ xs) <= 1e-8 * np.linalg.norm(cp.C @ xs)
    assert cp.first_integrals.shape[1] == 0


@pytest.mark.parametrize("a", [-0.7, 1.3])
@pytest.mark.parametrize("h, delta", [(0.1, 0.05), (0.1, 0.0), (0.1, 0.1), (0.3, 0.07)])
def test_scalar_delay_model_matches_closed_form(a, h, delta):
    # Truth: x' = a x + b u, input delay delta: Phi = e^{ah},
    # Gamma_1 = (e^{a delta} - 1) e^{a (h - delta)} b / a, Gamma_0 = (e^{a (h - delta)} - 1) b / a;
    # the measurement delay dy: y_{k+1} = c x(t_k + h - dy).
    b, c, dy = 2.0, 0.5, 0.04
    Phi, G0, G1, Cx, Cm, D, Gh = dg.sampled_matrices(np.array([[a]]), np.array([[b]]),
                                                     np.array([[c]]), h, delta, dy)
    e = np.exp
    assert Phi[0, 0] == pytest.approx(e(a * h), rel=1e-13)
    assert G1[0, 0] == pytest.approx((e(a * delta) - 1) * e(a * (h - delta)) * b / a,
                                     rel=1e-12, abs=1e-15)
    assert G0[0, 0] == pytest.approx((e(a * (h - delta)) - 1) * b / a, rel=1e-12, abs=1e-15)
    assert Gh[0, 0] == pytest.approx((e(a * h) - 1) * b / a, rel=1e-12)
    s = h - dy
    s1 = min(s, delta)
    assert Cx[0, 0] == pytest.approx(c * e(a * s), rel=1e-13)
    assert Cm[0, 0] == pytest.approx(c * e(a * (s - s1)) * (e(a * s1) - 1) * b / a, rel=1e-12,
                                     abs=1e-15)
    assert D[0, 0] == pytest.approx(c * (e(a * (s - s1)) - 1) * b / a, rel=1e-12, abs=1e-15)


def test_lqr_and_kalman_match_python_control():
    # Truth: python-control's dlqr and dlqe (SLICOT-free scipy path).
    control = pytest.importorskip("control")
    rng = np.random.default_rng(3)
    n = 6
    A = rng.standard_normal((n, n)) * 0.6
    A[0, 0] = 1.4  # unstable
    B = rng.standard_normal((n, 2))
    C = rng.standard_normal((2, n))
    Q = np.diag(rng.uniform(0.5, 2, n))
    R = np.diag([0.3, 2.0])
    F, _, res = dg.dlqr(A, B, Q, R)
    K, _, _ = control.dlqr(A, B, Q, R)
    np.testing.assert_allclose(F, -np.asarray(K), rtol=1e-9, atol=1e-12)
    assert res < 1e-13
    G = rng.standard_normal((n, 2))
    QN, RN = np.diag([1.0, 0.5]), np.diag([0.1, 0.2])
    L = -dg.dlqr(A.T, C.T, G @ QN @ G.T, RN)[0].T
    Lc, _, _ = control.dlqe(A, G, C, QN, RN)
    np.testing.assert_allclose(L, np.asarray(Lc), rtol=1e-9, atol=1e-12)


def test_real_blade_loop_is_stable_at_nx32_and_on_a_finer_plant(model, blade32):
    # Truth: the spectral radius of the sampled loop, on its own plant (nx 32) and on the
    # nx 48 plant the controller reads only through X, z and the root strain.
    cp, ctrl = blade32
    assert ctrl.lqr_residual < 1e-10 and ctrl.kalman_residual < 1e-9
    assert ctrl.lqr_radius < 1 and ctrl.kalman_radius < 1
    nominal = dg.loop_rate(ctrl)
    assert nominal.stable and nominal.rate < -1e-3
    # separation: nominal loop spectrum = LQR's and Kalman's
    assert nominal.radius == pytest.approx(max(ctrl.lqr_radius, ctrl.kalman_radius), rel=1e-8)
    # the open loop it stabilises is unstable (15 modes on the converged grids; 17 at nx 32)
    assert np.sum(np.linalg.eigvals(cp.A).real > 1e-9) >= 15
    fine = dg.with_plant(cp, model, 48)
    fine_sampled = dg.sample(fine, 0.1, input_delay=0.05, measurement_delay=0.05)
    # U only: nx 32 does not resolve the blade (two spurious unstable modes): its design
    # destabilises the nx 48 plant -- the cross-check catches a grid-bound controller.
    assert not dg.loop_rate(ctrl, fine_sampled).stable
    # U and the root moment: the nx 32 design holds the nx 48 plant at the same rate.
    cp2 = dg.continuous_plant(model, 32, inputs="disk-torque+root-moment")
    ctrl2 = dg.design_lqg(dg.sample(cp2, 0.1, input_delay=0.05, measurement_delay=0.05))
    own = dg.loop_rate(ctrl2)
    fine2 = dg.sample(dg.with_plant(cp2, model, 48), 0.1, input_delay=0.05,
                      measurement_delay=0.05)
    cross = dg.loop_rate(ctrl2, fine2)
    assert own.stable and cross.stable and cross.rate < -1e-3
    assert cross.rate == pytest.approx(own.rate, rel=0.05)


def test_simulated_loop_matches_the_closed_loop_matrix(blade32):
    # Truth: the simulation reads y from the simulated trajectory at t_{k+1} - delta_y and
    # steps the plant by sub-steps; the matrix uses C_x, C_m, D of the sampled model.
    cp, ctrl = blade32
    x0 = dg.low_mode_state(cp, count=4, tip=1e-3)
    assert cp.tip(x0) == pytest.approx(1e-3)
    run = dg.simulate(ctrl, x0, 2.0, substeps=10)
    M = dg.closed_loop(ctrl)
    Z = np.concatenate([x0, np.zeros(cp.n_u), np.zeros(cp.n)])
    for _ in range(20):
        Z = M @ Z
    X_matrix = cp.tip(Z[: cp.n])
    assert run.X[-1] == pytest.approx(X_matrix, rel=1e-7, abs=1e-12)


def test_delays_enter_the_spectrum_through_their_sum(blade32):
    # Truth: shifting the plant's time origin by delta_y (module docstring): an extra input
    # delay and an extra measurement delay of the same size give the same loop spectrum.
    cp, ctrl = blade32
    a = dg.loop_rate(ctrl, dg.sample(cp, 0.1, input_delay=0.07, measurement_delay=0.05))
    b = dg.loop_rate(ctrl, dg.sample(cp, 0.1, input_delay=0.05, measurement_delay=0.07))
    assert a.radius == pytest.approx(b.radius, rel=1e-9)


def test_bad_inputs_name_the_key(model):
    cp = dg.continuous_plant(model, 12)
    cases = [
        (lambda: dg.sample(cp, 0.1, input_delay=0.2), "input_delay"),
        (lambda: dg.sample(cp, 0.1, measurement_delay=0.11), "measurement_delay"),
        (lambda: dg.sample(cp, 0.1, input_delay=-0.01), "input_delay"),
        (lambda: dg.sample(cp, 0.0), "period"),
        (lambda: dg.continuous_plant(model, 12, inputs="root-moment"), "inputs"),
        (lambda: dg.continuous_plant(model, 12, sensors=("tip", "strain")), "sensors"),
        (lambda: dg.continuous_plant(model, 12, sensors=()), "sensors"),
        (lambda: dg.DigitalWeights(input=0.0), "weights.input"),
        (lambda: dg.DigitalWeights(tip=-1.0), "weights.tip"),
        (lambda: dg.SensorNoise(tip=0.0), "noise.tip"),
        (lambda: dg.DigitalWeights(input=(1.0,)).R(2), "weights.input"),
        (lambda: dg.simulate(dg.design_lqg(dg.sample(cp, 0.1, input_delay=0.05)),
                             np.zeros(cp.n), 1.0, substeps=3), "substeps"),
    ]
    for call, key in cases:
        with pytest.raises(ParameterError) as err:
            call()
        assert err.value.parameter == key, (key, err.value)
