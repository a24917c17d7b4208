"""Inverse kernels of (cbt2xi) by the Volterra resolvent (docs/theory/inverse_kernels.md).

Independent truths: the round trip xi -> beta -> xi (the identity; beta by quadrature of the
forward kernels, xi back by quadrature of the inverse ones); the *second* resolvent identity
rho = k + int rho(x, s) k(s, y) ds, which the solver does not use; the boundary values implied
by the formulas (rho(x, x) = k(x, x), sigma(x, x) = l(x, x), lambda(0) = -K, vartheta(0) = 0,
varrho(0, y) = varrho(x, 0) = varrho(x, 1) = 0).
"""

from __future__ import annotations

import numpy as np
import pytest

from plants import GENERIC_K, solved
from thermobeam.design.kernels import inverse_kernels
from thermobeam.design.kernels.checks import round_trip


@pytest.fixture(scope="module")
def generic_inverse():
    return {nx: inverse_kernels(solved("generic", nx)) for nx in (48, 96)}


def test_round_trip_is_identity_to_discretisation_error(generic_inverse):
    # truth: (cbt2xi) o (cxi2bt) = identity
    err = {nx: np.abs(round_trip(solved("generic", nx), inv)["error"]).max()
           for nx, inv in generic_inverse.items()}
    # measured 3.5e-5, 1.4e-6 (nx = 48, 96; 3.3e-7 at 144): order ~3-4, the largest errors next
    # to x = 0 where the resolvent, unlike the forward solver, has no corner refinement
    assert err[96] < 5e-6
    assert err[48] < 1e-4
    assert err[48] > 5.0 * err[96]


def test_resolvent_identities_and_boundary_values(generic_inverse):
    inv = generic_inverse[96]
    fw = inv.forward
    x = np.linspace(0.0, 1.0, 11)
    assert np.abs(inv.rho(x, x) - fw.k(x, x)).max() < 1e-12
    assert np.abs(inv.sigma(x, x) - fw.l(x, x)).max() < 1e-12
    assert np.abs(inv.lambda_(0.0) + GENERIC_K[0]).max() < 1e-14
    assert np.abs(inv.vartheta(0.0)).max() < 1e-14
    assert np.abs(inv.varrho(0 * x, x)).max() < 1e-14
    assert np.abs(inv.varrho(x, 0 * x)).max() < 1e-14
    assert np.abs(inv.varrho(x, 1 + 0 * x)).max() < 1e-14
    # second resolvent identity by Gauss quadrature (y-substitution for the end behaviour)
    u, w = np.polynomial.legendre.leggauss(40)
    t, w = 0.5 * (u + 1), 0.5 * w
    pts = [(0.9, 0.1), (0.6, 0.3), (1.0, 0.0), (0.75, 0.7)]
    for xx, yy in pts:
        s = xx - (xx - yy) * t**2  # s in [y, x], dense at s = x
        ws = (xx - yy) * 2 * t * w
        integral = np.sum(ws * inv.rho(xx, s) * fw.k(s, yy))
        assert abs(inv.rho(xx, yy) - fw.k(xx, yy) - integral) < 1e-6
