"""LQR / Kalman baselines (thermobeam.robustness.baselines) against independent truths.

Truths: the closed forms of the scalar shifted LQR and Kalman gain (derived in the tests);
scipy.linalg.solve_continuous_are called here on the shifted pair; numpy's eigen-decomposition
of the open loop (the Schur method must leave the kept eigenvalues and annihilate their
eigenvectors); the coordinate invariance of LQR (a similarity S = T S' maps F to F T); the
exact integral of smooth fields (the default weight is the state-space norm); the textbook
plant + observer loop in (S, S_hat) coordinates; and the refined spectrum
(thermobeam.numerics.spectra) of the closed loops built here from the returned gains.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy.linalg import expm

from mms import generic_test_plant
from thermobeam import ParameterError, SemiDiscretePlant, make_grid
from thermobeam.design.observer import measurement_map
from thermobeam.numerics.spectra import rightmost_eigenvalues
from thermobeam.robustness.baselines import (
    BaselineGain,
    energy_weights,
    kalman_gain,
    kalman_observer,
    loop_operator,
    lqr_feedback,
    lqr_gain,
)
from thermobeam.runs.run import build_plant
from thermobeam.runs.scenario import load_preset


def _rightmost(A: np.ndarray) -> complex:
    return rightmost_eigenvalues(A, 1, dense_limit=A.shape[0]).rightmost


@pytest.fixture(scope="module")
def blade20() -> SemiDiscretePlant:
    return build_plant(load_preset("paper"), nx=20)


# --- scalar closed forms -----------------------------------------------------------------------

@pytest.mark.parametrize("method", ["schur", "care"])
@pytest.mark.parametrize("a, b, q, r, alpha", [(3.4, 2.0, 1.5, 0.3, 1.0),
                                               (-0.5, -1.0, 2.0, 4.0, 2.0)])
def test_scalar_lqr_closed_form(method, a, b, q, r, alpha):
    # x' = a x + b u, cost int q x^2 + r u^2 on (a + alpha): the CARE
    # 2 (a + alpha) p - b^2 p^2 / r + q = 0 has the positive root
    # p = r (a + alpha + sqrt((a + alpha)^2 + b^2 q / r)) / b^2, and u = F x with F = -b p / r,
    # so a + b F = -alpha - sqrt((a + alpha)^2 + b^2 q / r).
    root = np.sqrt((a + alpha) ** 2 + b * b * q / r)
    g = lqr_gain([[a]], [[b]], decay_rate=alpha, Q=[[q]], R=r, method=method)
    assert g.F[0, 0] == pytest.approx(-(a + alpha + root) / b, rel=1e-12)
    assert g.rightmost == pytest.approx(-alpha - root, rel=1e-12)
    assert g.moved == 1 and g.meets_decay_rate and g.care_residual < 1e-14


@pytest.mark.parametrize("a, c, w, v, alpha", [(1.2, 0.5, 3.0, 0.2, 2.0),
                                               (-0.3, -2.0, 1.0, 1.0, 0.5)])
def test_scalar_kalman_closed_form(a, c, w, v, alpha):
    # x' = a x + noise (intensity w), y = c x + noise (intensity v), shifted by alpha: the
    # filter CARE 2 (a + alpha) p - c^2 p^2 / v + w = 0, L = p c / v
    # = (a + alpha + sqrt((a + alpha)^2 + c^2 w / v)) / c, a - L c = -alpha - sqrt(...).
    root = np.sqrt((a + alpha) ** 2 + c * c * w / v)
    g = kalman_gain([[a]], [[c]], decay_rate=alpha, W=[[w]], V=v)
    assert g.L[0, 0] == pytest.approx((a + alpha + root) / c, rel=1e-12)
    assert g.rightmost == pytest.approx(-alpha - root, rel=1e-12)


def test_scalar_mode_already_fast_enough_is_left_alone():
    # a = -5 < -alpha: nothing to move, F = 0 and the loop keeps -5; the full CARE still
    # returns the closed form (a + alpha = -4 < 0: F = -(-4 + sqrt(16 + b^2 q / r)) / b).
    g = lqr_gain([[-5.0]], [[1.0]], decay_rate=1.0, Q=[[2.0]])
    assert g.moved == 0 and g.F[0, 0] == 0.0 and g.rightmost == pytest.approx(-5.0)
    full = lqr_gain([[-5.0]], [[1.0]], decay_rate=1.0, Q=[[2.0]], method="care")
    assert full.F[0, 0] == pytest.approx(-(-4.0 + np.sqrt(18.0)), rel=1e-12)


# --- small ODE systems --------------------------------------------------------------------------

def _unstable_system(n=6, m=2, p=2, seed=3):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) + 1.5 * np.eye(n)
    B, C = rng.standard_normal((n, m)), rng.standard_normal((p, n))
    G = rng.standard_normal((n, n))
    return A, B, C, G @ G.T + 0.1 * np.eye(n), np.diag([1.0, 3.0][:m])


@pytest.mark.parametrize("method", ["schur", "care"])
def test_lqr_and_kalman_match_scipy_care(method):
    A, B, C, Q, R = _unstable_system()
    alpha = 0.7
    assert np.linalg.eigvals(A).real.min() > -alpha  # every mode is moved: the full LQR
    As = A + alpha * np.eye(6)
    P = scipy.linalg.solve_continuous_are(As, B, Q, R)
    g = lqr_gain(A, B, decay_rate=alpha, Q=Q, R=R, method=method)
    assert np.abs(g.F + np.linalg.solve(R, B.T @ P)).max() < 1e-9 * np.abs(g.F).max()
    assert g.moved == 6 and g.rightmost.real < -alpha
    # The filter: A P + P A^T - P C^T V^-1 C P + W = 0 is the CARE of (A^T, C^T).
    W, V = Q, np.array([[0.5, 0.1], [0.1, 2.0]])
    Pf = scipy.linalg.solve_continuous_are(As.T, C.T, W, V)
    k = kalman_gain(A, C, decay_rate=alpha, W=W, V=V, method=method)
    L = Pf @ C.T @ np.linalg.inv(V)
    assert np.abs(k.L - L).max() < 1e-9 * np.abs(L).max()
    assert _rightmost(A - k.L @ C).real < -alpha


def test_schur_method_keeps_the_fast_modes_exactly():
    rng = np.random.default_rng(11)
    n, alpha = 8, 1.0
    lam = np.array([2.0, 0.5, -0.2, -3.0, -4.0, -6.0, -8.0, -9.0])
    V = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    A = V @ np.diag(lam) @ np.linalg.inv(V)
    B = rng.standard_normal((n, 1))
    g = lqr_gain(A, B, decay_rate=alpha, Q=np.eye(n))
    assert g.moved == 3
    closed = np.sort_complex(np.linalg.eigvals(A + B @ g.F))
    for kept in lam[3:]:  # to the eigenvalues' condition (V is not orthogonal)
        assert np.abs(closed - kept).min() < 1e-7
    # F annihilates the kept eigenvectors (numpy's decomposition of A, not the Schur form).
    w, vecs = np.linalg.eig(A)
    for i in np.flatnonzero(w.real < -alpha):
        assert abs(g.F @ vecs[:, i]) < 1e-10 * np.abs(g.F).max()
    assert np.sort(closed.real)[-1] < -alpha


def test_schur_method_is_coordinate_invariant():
    # LQR does not depend on the coordinates: with S = T S', (T^-1 A T, T^-1 B, T^T Q T) has
    # the gain F T.  The quotient weight makes the partial LQR so too (balancing, Schur basis).
    rng = np.random.default_rng(5)
    n = 7
    lam = np.array([1.0, 0.3, -0.6, -2.5, -3.0, -5.0, -7.0])
    V = np.eye(n) + 0.4 * rng.standard_normal((n, n))
    A = V @ np.diag(lam) @ np.linalg.inv(V)
    B = rng.standard_normal((n, 1))
    Q = np.diag(rng.uniform(0.5, 2.0, n))
    T = np.diag(2.0 ** rng.integers(-6, 7, n)) @ (np.eye(n) + 0.2 * rng.standard_normal((n, n)))
    Ti = np.linalg.inv(T)
    g = lqr_gain(A, B, decay_rate=1.0, Q=Q)
    h = lqr_gain(Ti @ A @ T, Ti @ B, decay_rate=1.0, Q=T.T @ Q @ T)
    assert g.moved == h.moved == 3
    assert np.abs(h.F - g.F @ T).max() < 1e-8 * np.abs(g.F @ T).max()


def test_uncontrollable_slow_mode_is_refused():
    # The mode -0.5 is not reached by B: with alpha = 1 it must be moved and cannot be.
    with pytest.raises(ParameterError) as err:
        lqr_gain(np.diag([1.0, -0.5]), [[1.0], [0.0]], decay_rate=1.0, Q=np.eye(2))
    assert err.value.parameter == "decay_rate"


# --- the semi-discrete plants -------------------------------------------------------------------

def test_default_weight_is_the_state_space_norm():
    plant = SemiDiscretePlant(generic_test_plant(), make_grid("chebyshev", 32))
    S = plant.initial_state(np.sin, np.cos, lambda x: x * (1 - x), z0=0.5, X0=[1.0, -2.0],
                            d0=[0.3, 0.4])
    # int_0^1 sin^2 + cos^2 + x^2 (1 - x)^2 dx = 1 + 1/30; the boundary nodes left out weigh
    # w_0 = w_N = 1 / (N^2 - 1).
    exact = 1.0 + 1.0 / 30.0 + 0.25 + 5.0 + 0.25
    assert S @ (energy_weights(plant) * S) == pytest.approx(exact, abs=2.0 / (32**2 - 1))


@pytest.mark.parametrize("alpha_law, alpha_obs", [(1.0, 2.0), (0.5, 3.0)])
def test_prescribed_decay_rate_on_the_blade(blade20, alpha_law, alpha_obs):
    plant = blade20
    keep = np.r_[0: plant.layout.d.start]
    law = lqr_feedback(plant, decay_rate=alpha_law)
    assert law.F.shape == (1, plant.layout.size)
    assert np.all(law.F[0, plant.layout.d] == 0.0)  # d is not used (nor reachable)
    closed = (plant.A + plant.B @ law.F)[np.ix_(keep, keep)]
    assert _rightmost(closed).real < -alpha_law
    assert law.rightmost == pytest.approx(_rightmost(closed), abs=1e-9)
    obs = kalman_observer(plant, decay_rate=alpha_obs)
    assert obs.L.shape == (plant.layout.size, 3)
    assert _rightmost(plant.A - obs.L @ measurement_map(plant)).real < -alpha_obs
    assert np.abs(obs.L[plant.layout.d]).max() > 0  # d_hat is estimated from u(0)
    # the reduced CAREs (on the ~1.5 nx modes moved) are solved accurately
    assert law.care_residual < 1e-6 and obs.care_residual < 1e-4


def test_generic_plant_state_and_output_feedback():
    plant = SemiDiscretePlant(generic_test_plant(), make_grid("chebyshev", 12))
    law = lqr_feedback(plant, decay_rate=1.5, R=0.5)
    obs = kalman_observer(plant, decay_rate=2.5, V=[1.0, 2.0, 0.5])
    assert law.rightmost.real < -1.5 and obs.rightmost.real < -2.5
    # The loop in error coordinates against the textbook loop in (S, S_hat):
    # S' = A S + B F S_hat, S_hat' = A S_hat + B F S_hat - L (C S_hat - C S).
    A, B, C, F, L = plant.A, plant.B, measurement_map(plant), law.F, obs.L
    size = plant.layout.size
    textbook = np.block([[A, B @ F], [L @ C, A + B @ F - L @ C]])
    rng = np.random.default_rng(0)
    S0, Sh0 = rng.standard_normal(size), rng.standard_normal(size)
    x = expm(0.7 * textbook) @ np.r_[S0, Sh0]
    y = expm(0.7 * loop_operator(plant, law, obs)) @ np.r_[S0, Sh0 - S0]
    assert np.abs(y[:size] - x[:size]).max() < 1e-8 * np.abs(x).max()
    assert np.abs(y[size:] - (x[size:] - x[:size])).max() < 1e-8 * np.abs(x).max()
    state = loop_operator(plant, law)
    assert np.abs(state - (A + B @ F)).max() == 0.0


# --- errors -------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, key", [
    (dict(decay_rate=0.0), "decay_rate"),
    (dict(decay_rate=-1.0), "decay_rate"),
    (dict(decay_rate="1"), "decay_rate"),
    (dict(decay_rate=float("nan")), "decay_rate"),
    (dict(decay_rate=1.0, method="lqe"), "method"),
    (dict(decay_rate=1.0, R=0.0), "R"),
    (dict(decay_rate=1.0, R=-2.0), "R"),
    (dict(decay_rate=1.0, Q=np.ones(3)), "Q"),
    (dict(decay_rate=1.0, Q="diag"), "Q"),
])
def test_lqr_feedback_errors_name_the_argument(blade20, kwargs, key):
    with pytest.raises(ParameterError) as err:
        lqr_feedback(blade20, **kwargs)
    assert err.value.parameter == key


def test_weight_errors_name_the_argument(blade20):
    k = blade20.layout.d.start
    asym = np.eye(k)
    asym[0, 1] = 1.0
    indefinite = -np.eye(k)
    for Q, what in ((asym, "symmetric"), (indefinite, "semi-definite")):
        with pytest.raises(ParameterError, match=what) as err:
            lqr_feedback(blade20, decay_rate=1.0, Q=Q)
        assert err.value.parameter == "Q"
    for kwargs, key in ((dict(V=np.diag([1.0, 0.0, 1.0])), "V"), (dict(V=np.eye(2)), "V"),
                        (dict(W=np.ones(5)), "W"), (dict(method=None), "method")):
        with pytest.raises(ParameterError) as err:
            kalman_observer(blade20, decay_rate=2.0, **kwargs)
        assert err.value.parameter == key
    with pytest.raises(ParameterError) as err:
        lqr_feedback("plant", decay_rate=1.0)
    assert err.value.parameter == "plant"


def test_matrix_and_loop_errors_name_the_argument(blade20):
    for args, key in ((([[1.0, 2.0]], [[1.0]]), "A"), ((np.eye(2), [[1.0]]), "B")):
        with pytest.raises(ParameterError) as err:
            lqr_gain(*args, decay_rate=1.0, Q=np.eye(2))
        assert err.value.parameter == key
    with pytest.raises(ParameterError) as err:
        kalman_gain(np.eye(2), [[1.0, 2.0, 3.0]], decay_rate=1.0, W=np.eye(2))
    assert err.value.parameter == "C"
    law = lqr_feedback(blade20, decay_rate=1.0)
    obs = kalman_observer(blade20, decay_rate=2.0)
    assert isinstance(law, BaselineGain)
    for args, key in (((obs,), "law"), ((law, law), "observer"), (("F",), "law")):
        with pytest.raises(ParameterError) as err:
            loop_operator(blade20, *args)
        assert err.value.parameter == key
    other = build_plant(load_preset("paper"), nx=16)
    with pytest.raises(ParameterError) as err:
        loop_operator(other, law)
    assert err.value.parameter == "law"
    with pytest.raises(ParameterError) as err:
        law.L  # noqa: B018
    assert err.value.parameter == "gain"
