"""Checks of the independent Timoshenko frequency reference against independent truths.

The reference (``tests/timoshenko_reference.py``) is itself tested here, so that it can be
trusted as the yardstick for the high-order Timoshenko simulator:

1. the closed-form determinant and the transfer matrix expm(M) agree (and a Chebyshev
   collocation eigenproblem, a third method, agrees too), above and below the cut-off and
   at a frequency placed exactly on it;
2. the slender limit converges to Euler–Bernoulli at first order in the slenderness lam;
3. Huang's (1961) clamped-free frequency equation, written here in his variables, has the
   same roots; and mu = 0, b2 -> infinity gives Euler–Bernoulli;
4. computed mode shapes are orthogonal in the mass inner product.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from timoshenko_reference import (
    _find_roots,
    _minors,
    additive_compound,
    characteristic_determinant,
    euler_bernoulli_betas,
    euler_bernoulli_frequencies,
    frequencies,
    frequencies_transfer_matrix,
    mode_shape,
)

# The paper blade (a = eps * b2 = 12.3623...; cut-off omega_c = sqrt(b2 / mu) = 4.647).
BLADE = (1.66843, 0.343080, 2.72205**2)
# A stiffer second set whose first modes lie below its cut-off sqrt(40) = 6.32, the rest above.
SECOND = (1.0, 0.5, 20.0)
ROOTS = ("clamped", "hinged")
BETA1 = 1.8751040687119611


def _cutoff(eps: float, mu: float, b2: float) -> float:
    return float(np.sqrt(b2 / mu))


@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("params", [BLADE, SECOND], ids=["blade", "second"])
def test_closed_form_and_transfer_matrix_agree(params: tuple[float, float, float], root: str):
    f = frequencies(*params, root=root, count=6)
    g = frequencies_transfer_matrix(*params, root=root, count=6)
    assert np.all(f > 0) and np.all(np.diff(f) > 0)
    np.testing.assert_allclose(g, f, rtol=1e-10, atol=0)
    if params is SECOND:
        # The set is meant to straddle the cut-off, where s1 changes sign.
        wc = _cutoff(*params)
        assert f[0] < wc < f[-1]


@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("lam", [1e-2, 1e-4])
def test_robust_transfer_matrix_agrees_in_the_slender_regime(lam: float, root: str):
    """Shear-force variables + compound matrices: 1e-12 even where the plain expm fails."""
    eps0, mu0, b20 = BLADE
    params = (lam * eps0, lam * mu0, b20 / lam)
    f = frequencies(*params, root=root, count=8)
    g = frequencies_transfer_matrix(*params, root=root, count=8, robust=True)
    np.testing.assert_allclose(g, f, rtol=1e-12, atol=0)


def test_additive_compound_is_the_exterior_square_of_expm():
    rng = np.random.default_rng(0)
    m, y = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    lhs = scipy.linalg.expm(additive_compound(m)) @ _minors(y)
    np.testing.assert_allclose(lhs, _minors(scipy.linalg.expm(m) @ y), atol=1e-13)


def _cheb(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Trefethen's Chebyshev differentiation matrix on [-1, 1] (x_0 = 1)."""
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.r_[2.0, np.ones(n - 1), 2.0] * (-1.0) ** np.arange(n + 1)
    dx = x[:, None] - x[None, :]
    d = np.outer(c, 1.0 / c) / (dx + np.eye(n + 1))
    return d - np.diag(d.sum(axis=1)), x


def _collocation_frequencies(eps: float, mu: float, b2: float, root: str, n: int = 60):
    """A third method: omega^2 from a Chebyshev collocation generalised eigenproblem."""
    d, _ = _cheb(n)
    d = 2.0 * d  # map [-1, 1] -> [0, 1]; index 0 is x = 1 (root), index n is x = 0 (tip)
    d2, eye, zero, m = d @ d, np.eye(n + 1), np.zeros((n + 1, n + 1)), n + 1
    stiff = np.block([[-d2, d], [-b2 * d, -d2 + b2 * eye]])
    mass = np.block([[eps * eye, zero], [zero, mu * eye]])
    # Boundary rows replace the equations (and carry no mass): tip, then root.
    stiff[n], mass[n] = np.r_[d[n], -eye[n]], 0.0
    stiff[m + n], mass[m + n] = np.r_[np.zeros(m), d[n]], 0.0
    stiff[0], mass[0] = np.r_[eye[0], np.zeros(m)], 0.0
    stiff[m], mass[m] = np.r_[np.zeros(m), eye[0] if root == "clamped" else d[0]], 0.0
    ev = scipy.linalg.eigvals(stiff, mass)
    ev = ev[np.isfinite(ev)]
    ev = ev[np.abs(ev.imag) < 1e-6].real
    # Drop the hinged rigid rotation (omega^2 = 0 up to rounding) and spurious values.
    return np.sqrt(np.sort(ev[ev > 1e-6 / (eps * b2)]))


@pytest.mark.parametrize("root", ROOTS)
def test_chebyshev_collocation_agrees(root: str):
    f = frequencies(*BLADE, root=root, count=6)
    # Collocation matrices of size 122 are conditioned ~1e5: agreement to ~1e-11 is the best.
    np.testing.assert_allclose(_collocation_frequencies(*BLADE, root)[:6], f, rtol=1e-9)


def test_frequency_exactly_on_the_cut_off():
    """Choose mu so that omega_c = sqrt(b2/mu) is itself a clamped eigenfrequency (s1 = 0)."""
    eps, b2 = 1.0, 20.0

    def det_at_cutoff(mu: float) -> float:
        return characteristic_determinant(eps, mu, b2, np.sqrt(b2 / mu), "clamped")

    # det_at_cutoff changes sign between these (found on a scan): the lowest such omega_c.
    mu = scipy.optimize.brentq(det_at_cutoff, 0.6, 1.0, xtol=1e-15, rtol=1e-15)
    wc = np.sqrt(b2 / mu)
    f = frequencies(eps, mu, b2, "clamped", count=6)
    g = frequencies_transfer_matrix(eps, mu, b2, "clamped", count=6)
    k = int(np.argmin(np.abs(f - wc)))
    assert 0 < k < 5  # modes below and above it as well
    assert abs(f[k] - wc) <= 1e-12 * wc
    np.testing.assert_allclose(g, f, rtol=1e-10, atol=0)
    # The determinant is continuous through the cut-off (entire in omega^2: no branch jump).
    dw = 1e-9 * wc
    values = [characteristic_determinant(eps, mu, b2, wc + h, "clamped") for h in (-dw, dw)]
    assert abs(values[1] - values[0]) < 1e-6


def test_euler_bernoulli_roots():
    # Textbook values of beta_n L (e.g. Blevins, Formulas for natural frequency, table 8-1).
    clamped_free = [1.87510407, 4.69409113, 7.85475744, 10.99554073, 14.13716839]
    pinned_free = [3.92660231, 7.06858275, 10.21017612, 13.35176878, 16.49336143]
    np.testing.assert_allclose(euler_bernoulli_betas("clamped", 5), clamped_free, atol=1e-8)
    np.testing.assert_allclose(euler_bernoulli_betas("hinged", 5), pinned_free, atol=1e-8)
    assert euler_bernoulli_betas("clamped", 1)[0] == pytest.approx(BETA1, rel=1e-15)
    assert euler_bernoulli_frequencies(BETA1**4, "clamped", 1)[0] == pytest.approx(1.0, 1e-15)
    # Residuals relative to cosh(beta): the unscaled cos*cosh + 1 amplifies a 1e-16 error in
    # beta by cosh(beta) ~ 1e13 at the tenth root, so it is no test of the root itself.
    betas = euler_bernoulli_betas("clamped", 10)
    assert np.all(np.abs(np.cos(betas) * np.cosh(betas) + 1.0) / np.cosh(betas) < 1e-14)
    betas = euler_bernoulli_betas("hinged", 10)
    residual = np.sin(betas) * np.cosh(betas) - np.cos(betas) * np.sinh(betas)
    assert np.all(np.abs(residual) / np.cosh(betas) < 1e-14)


def _observed_rates(x: np.ndarray, errors: np.ndarray) -> np.ndarray:
    """log(e_i / e_{i+1}) / log(x_i / x_{i+1}), per mode (columns)."""
    return np.log(errors[:-1] / errors[1:]) / np.log(x[:-1] / x[1:])[:, None]


@pytest.mark.parametrize("root", ROOTS)
def test_slender_limit_is_euler_bernoulli_at_first_order(root: str):
    """eps -> lam eps, mu -> lam mu, b2 = a / (lam eps): a fixed, Timoshenko -> EB as lam -> 0."""
    eps0, mu0, _ = BLADE
    a = BETA1**4  # the blade's a (12.3624) rounded so that the EB clamped first mode is 1
    eb = euler_bernoulli_frequencies(a, root, 6)
    lams = np.array([1e-2, 1e-3, 1e-4])
    errors = np.array(
        [
            np.abs(frequencies(lam * eps0, lam * mu0, a / (lam * eps0), root, 6) - eb) / eb
            for lam in lams
        ]
    )
    rates = _observed_rates(lams, errors)
    print(f"\n{root}: relative error vs EB (rows lam = {lams}):\n{errors}\nrates:\n{rates}")
    assert np.all(np.diff(errors, axis=0) < 0)
    assert np.all((rates > 0.8) & (rates < 1.2))
    if root == "clamped":
        assert eb[0] == pytest.approx(1.0, rel=1e-15)
        assert errors[-1, 0] < 1e-4


@pytest.mark.parametrize("root", ROOTS)
def test_no_rotary_inertia_rigid_shear_limit_is_euler_bernoulli(root: str):
    """mu = 0 (supported by the closed form: no cut-off) and b2 -> inf with a = eps b2 fixed."""
    a = BLADE[0] * BLADE[2]
    eb = euler_bernoulli_frequencies(a, root, 6)
    b2s = np.array([1e3, 1e4, 1e5])
    errors = np.array([np.abs(frequencies(a / b2, 0.0, b2, root, 6) - eb) / eb for b2 in b2s])
    rates = _observed_rates(1.0 / b2s, errors)
    assert np.all((rates > 0.8) & (rates < 1.2))
    np.testing.assert_allclose(
        frequencies_transfer_matrix(*BLADE[:1], 0.0, BLADE[2], root, 6),
        frequencies(*BLADE[:1], 0.0, BLADE[2], root, 6),
        rtol=1e-10,
    )


def _huang_clamped_free(bb: float, r2: float, s2: float) -> float:
    """Huang (1961), cantilever Timoshenko beam, divided by cosh(b alpha) below the cut-off:

    2 + [b^2 (r^2 - s^2)^2 + 2] cosh(b alpha) cos(b beta)
      - b (r^2 + s^2) / sqrt(1 - b^2 r^2 s^2) sinh(b alpha) sin(b beta) = 0,
    alpha, beta = (1/sqrt 2) {∓(r^2 + s^2) + [(r^2 - s^2)^2 + 4 / b^2]^(1/2)}^(1/2),

    with b^2 = rho A L^4 omega^2 / (E I), r^2 = I / (A L^2), s^2 = E I / (k A G L^2). Above
    the cut-off (b^2 r^2 s^2 > 1) alpha is imaginary: cosh -> cos, sinh / sqrt(1 - ...) ->
    sin / sqrt(... - 1), with alpha' = {(r^2 + s^2) - [...]^(1/2)}^(1/2) / sqrt 2.
    """
    root = np.sqrt((r2 - s2) ** 2 + 4.0 / bb**2)
    beta = np.sqrt(0.5 * ((r2 + s2) + root))
    g = bb**2 * (r2 - s2) ** 2 + 2.0
    x = 1.0 - bb**2 * r2 * s2
    if x > 0:
        alpha = np.sqrt(0.5 * (root - (r2 + s2)))
        ch = np.cosh(bb * alpha)
        return float(
            2.0 / ch
            + g * np.cos(bb * beta)
            - bb * (r2 + s2) / np.sqrt(x) * np.tanh(bb * alpha) * np.sin(bb * beta)
        )
    alpha = np.sqrt(0.5 * ((r2 + s2) - root))
    return float(
        2.0
        + g * np.cos(bb * alpha) * np.cos(bb * beta)
        - bb * (r2 + s2) / np.sqrt(-x) * np.sin(bb * alpha) * np.sin(bb * beta)
    )


@pytest.mark.parametrize(
    "params", [BLADE, SECOND, (1e-2 * 1.66843, 1e-2 * 0.34308, 12.3624 / (1e-2 * 1.66843))]
)
def test_huang_frequency_equation(params: tuple[float, float, float]):
    """Huang's variables: b = sqrt(a) omega, r^2 = mu / a, s^2 = 1 / b2 (x = L xi, w = L varpi)."""
    eps, mu, b2 = params
    a = eps * b2
    r2, s2 = mu / a, 1.0 / b2
    f = frequencies(eps, mu, b2, "clamped", 6)
    # Bracket each root of Huang's equation independently on a fine grid in b.
    grid = np.linspace(1e-3, 1.05 * np.sqrt(a) * f[-1], 4000)
    vals = np.array([_huang_clamped_free(bb, r2, s2) for bb in grid])
    idx = np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))
    bs = [
        scipy.optimize.brentq(_huang_clamped_free, grid[i], grid[i + 1], (r2, s2), xtol=1e-14)
        for i in idx
    ]
    np.testing.assert_allclose(np.array(bs[:6]) / np.sqrt(a), f, rtol=1e-11)


@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("params", [BLADE, SECOND], ids=["blade", "second"])
def test_mode_shapes_are_mass_orthogonal(params: tuple[float, float, float], root: str):
    """∫ (eps b2 W_m W_n + mu P_m P_n) dx = 0, m != n (first equation multiplied by b2).

    The weight of P P is mu, not mu b2: the operator is self-adjoint for
    diag(eps b2, mu) against the strain energy ∫ P'^2 + b2 (W' - P)^2.
    """
    eps, mu, b2 = params
    x, wq = np.polynomial.legendre.leggauss(200)
    x, wq = 0.5 * (x + 1.0), 0.5 * wq
    omegas = frequencies(eps, mu, b2, root, 6)
    shapes = [mode_shape(eps, mu, b2, w, x, root) for w in omegas]
    gram = np.array(
        [
            [np.sum(wq * (eps * b2 * wm * wn + mu * pm * pn)) for wn, pn in shapes]
            for wm, pm in shapes
        ]
    )
    norms = np.sqrt(np.diag(gram))
    assert np.max(np.abs(gram / np.outer(norms, norms) - np.eye(6))) < 1e-8
    # The shapes satisfy the geometric root conditions (relative to their size).
    for w, (wm, _) in zip(omegas, shapes, strict=True):
        w1, p1 = mode_shape(eps, mu, b2, w, np.array([1.0]), root)
        assert abs(w1[0]) < 1e-10 * np.max(np.abs(wm))
        if root == "clamped":
            assert abs(p1[0]) < 1e-10 * np.max(np.abs(wm))


def test_hinged_rigid_rotation_is_excluded():
    # D(omega) -> 0 as omega -> 0 for the hinged root (rigid rotation), not for the clamped.
    assert abs(characteristic_determinant(*BLADE, 1e-7, "hinged")) < 1e-6
    assert abs(characteristic_determinant(*BLADE, 1e-7, "clamped")) > 1.0
    f = frequencies(*BLADE, "hinged", 6)
    assert f[0] > 1.0


def test_root_finder_handles_close_and_touching_roots():
    # A double root (touching zero) and two roots closer than one scan step (0.065 here).
    touching = _find_roots(lambda w: (w - 1.3) ** 2, lambda w: 1.0, 2, 0.1)
    np.testing.assert_allclose(touching, [1.3, 1.3], atol=1e-7)
    close = _find_roots(lambda w: (w - 1.3) * (w - 1.301), lambda w: 1.0, 2, 0.1)
    np.testing.assert_allclose(close, [1.3, 1.301], atol=1e-13)
