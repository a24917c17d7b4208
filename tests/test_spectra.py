"""Rightmost eigenvalues (thermobeam.numerics.spectra) against closed forms and against dense
LAPACK.

Truths: the eigenvalues of a non-symmetric tridiagonal Toeplitz matrix,
``a + 2 sqrt(b c) cos(k pi / (n + 1))``, and of a similarity transform of 2x2 rotation blocks
``alpha +- i omega`` (both in closed form); dense ``np.linalg.eigvals`` on the blade's upwind
open loop at moderate nx, where it is reliable to ~1e-7 (docs/convergence.md reports the
rightmost eigenvalue 7.22471 at nx = 100 and 7.22598 at nx = 400; recomputed here).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from thermobeam.errors import ParameterError
from thermobeam.model.blade import Blade
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.spectra import refine_eigenvalue, rightmost_eigenvalues
from thermobeam.plant.semidiscrete import SemiDiscretePlant


def test_tridiagonal_toeplitz_closed_form_sparse():
    # Sub-, super-diagonals b, c (b c > 0: real spectrum).  b != c makes it non-normal; b / c
    # is kept near 1 because the eigenvector scaling (b/c)^(k/2) makes the eigenvalues
    # ill-conditioned beyond any method for b / c far from 1 at this n.
    n, a, b, c = 2000, -2.0, 1.0, 0.995
    A = sp.diags_array([np.full(n - 1, b), np.full(n, a), np.full(n - 1, c)], offsets=[-1, 0, 1],
                       format="csr")
    k = np.arange(1, 5)
    exact = a + 2 * np.sqrt(b * c) * np.cos(k * np.pi / (n + 1))
    res = rightmost_eigenvalues(A, 4)
    assert res.method == "shift-invert"
    assert np.abs(res.eigenvalues - exact).max() < 1e-10
    assert np.all(res.residuals < 1e-12) and res.info["cross_check"] < 1e-8


@pytest.mark.parametrize("dense_limit", [2000, 0])
def test_rotation_blocks_closed_form_dense_and_shift_invert(dense_limit):
    rng = np.random.default_rng(7)
    m = 150
    alpha, omega = -np.linspace(0.2, 40.0, m), np.linspace(0.5, 9.0, m)
    T = np.zeros((2 * m, 2 * m))
    for i in range(m):
        T[2 * i: 2 * i + 2, 2 * i: 2 * i + 2] = [[alpha[i], omega[i]], [-omega[i], alpha[i]]]
    V = np.eye(2 * m) + 0.2 * np.triu(rng.standard_normal((2 * m, 2 * m)), 1)
    A = V @ T @ np.linalg.inv(V)
    res = rightmost_eigenvalues(A, 4, dense_limit=dense_limit)
    exact = np.array([alpha[0] + 1j * omega[0], alpha[0] - 1j * omega[0],
                      alpha[1] + 1j * omega[1], alpha[1] - 1j * omega[1]])
    assert res.method == ("dense+refined" if dense_limit else "shift-invert")
    assert np.abs(res.eigenvalues - exact).max() < 1e-9
    assert np.all(res.residuals < 1e-13)


def test_refine_eigenvalue_improves_a_perturbed_value():
    A = np.diag([-1.0, -3.0, -7.0]) + np.triu(np.ones((3, 3)), 1)
    # Inverse iteration at -1.001 contracts by |(-1) - (-1.001)| / |(-3) - (-1.001)| = 5e-4
    # per step: four steps give the vector, hence the Rayleigh quotient, to ~1e-13.
    r = refine_eigenvalue(A, -1.001, iterations=4)
    assert r.eigenvalue == pytest.approx(-1.0, abs=1e-11) and r.residual < 1e-12
    kept = refine_eigenvalue(A, -1.001, update=False)
    assert kept.eigenvalue == -1.001 and kept.residual > 1e-5  # the backward error of -1.001


def test_a_shift_at_an_exact_eigenvalue_is_moved_off_it_without_a_warning(monkeypatch):
    # A - (-3) I of this triangular matrix has an exact zero pivot: the solve is shifted by
    # 1e-12 relative and inverse iteration converges to -3 all the same.  Truth: the
    # eigenvalue -3 (triangular), and the warnings machinery made to fail if used (its
    # filters are process-wide, and a worker's threads share them).
    import warnings

    def used(*args, **kwargs):
        raise AssertionError("the warnings module's state was touched")

    for name in ("catch_warnings", "simplefilter", "filterwarnings"):
        monkeypatch.setattr(warnings, name, used)
    A = np.diag([-1.0, -3.0, -7.0]) + np.triu(np.ones((3, 3)), 1)
    r = refine_eigenvalue(A, -3.0, iterations=3)
    assert r.eigenvalue == pytest.approx(-3.0, abs=1e-10) and r.residual < 1e-10


def test_refinement_goes_on_until_the_rayleigh_quotient_stalls():
    # truth: the eigenvalue -1 of a triangular matrix; at -1.1 a solve contracts the vector's
    # error by |(-1) - (-1.1)| / |(-1.5) - (-1.1)| = 1/4, so two solves leave the quotient off
    # by a few per cent and the iteration must go on
    A = np.diag([-1.0, -1.5, -7.0]) + np.triu(np.ones((3, 3)), 1)
    two = refine_eigenvalue(A, -1.1, iterations=2, max_iterations=2)
    assert abs(two.eigenvalue + 1.0) > 1e-2 and not two.converged and two.steps == 2
    r = refine_eigenvalue(A, -1.1)
    assert r.converged and 2 < r.steps < 30 and abs(r.eigenvalue + 1.0) < 1e-8
    # a defective eigenvalue (a 12 x 12 Jordan block at 0): inverse iteration creeps towards
    # it and the quotient does not stall within the limit; truth: the only eigenvalue is 0
    J = np.eye(12, k=1)
    drift = refine_eigenvalue(J, 0.3)
    assert not drift.converged and drift.steps == 30 and abs(drift.eigenvalue) > 1e-2
    # a real shift at the real part of a complex pair stalls there, far from any eigenvalue
    # (truth: -1 +- 5i and -9); the pair's residual says so
    P = np.zeros((3, 3))
    P[:2, :2] = [[-1.0, 5.0], [-5.0, -1.0]]
    P[2, 2] = -9.0
    assert not refine_eigenvalue(P, -1.0).converged
    assert refine_eigenvalue(P, -1.0 + 5j).eigenvalue == pytest.approx(-1.0 + 5j, abs=1e-12)
    with pytest.raises(ParameterError, match="max_iterations"):
        refine_eigenvalue(A, -1.1, iterations=3, max_iterations=2)
    assert refine_eigenvalue(A, -1.1, iterations=40).steps == 40  # at least the solves asked


@pytest.mark.parametrize("nx, documented", [(100, 7.22471), (200, 7.22562)])
def test_blade_upwind_open_loop_shift_invert_against_dense(nx, documented):
    plant = SemiDiscretePlant(Blade().mixed_system(), make_grid("upwind", nx))
    keep = np.r_[0: plant.layout.d.start]
    sparse = rightmost_eigenvalues(plant.operator, 4, keep=keep)
    dense = rightmost_eigenvalues(plant.A, 4, keep=keep)
    assert sparse.method == "shift-invert" and dense.method == "dense+refined"
    # eigvals' forward error here is ~1e-8 relative (eigenvalue condition numbers ~1e5-1e6);
    # the shift-invert values carry residuals ~1e-21 of ||A||_1 ~ 1e11.
    assert np.abs(sparse.eigenvalues - dense.eigenvalues).max() < 1e-6
    assert sparse.eigenvalues[0].real == pytest.approx(documented, abs=1e-5)
    assert abs(sparse.eigenvalues[0].imag) == 0.0 and np.all(sparse.residuals < 1e-18)
    # The complex pair comes next, its upper member first; the disk mode 2c/J is exact.
    assert sparse.eigenvalues[1] == pytest.approx(np.conj(sparse.eigenvalues[2]))
    assert sparse.eigenvalues[1].imag > 0
    sy = plant.system
    assert sparse.eigenvalues[3].real == pytest.approx(sy.c0, rel=1e-9)


@pytest.mark.parametrize("kw", [{"count": 0}, {"count": 10**6}, {"keep": [10**6]},
                                {"keep": "all"}, {"shift": float("nan")}])
def test_bad_arguments_are_named(kw):
    A = -np.eye(5) + np.diag(np.ones(4), 1)
    args = {"count": 2}
    args.update(kw)
    with pytest.raises(ParameterError) as info:
        rightmost_eigenvalues(A, **args)
    assert info.value.parameter in ("count", "keep", "shift")


def test_probes_find_a_weakly_damped_mode_far_up_the_imaginary_axis():
    """Truth: a block matrix with known eigenvalues: -1, a cluster -3 +- i k (k = 1..40) and
    -0.5 +- 200 i, the rightmost pair, farther from any real shift than the nev eigenvalues
    nearest it.  Without probes shift-invert misses the pair (the documented limitation); the
    sweep up the imaginary axis finds it."""
    blocks = [np.array([[-1.0]])]
    blocks += [np.array([[-3.0, k], [-k, -3.0]]) for k in range(1, 41)]
    blocks += [np.array([[-0.5, 200.0], [-200.0, -0.5]])]
    n = sum(b.shape[0] for b in blocks)
    T, i = np.zeros((n, n)), 0
    for b in blocks:
        T[i: i + b.shape[0], i: i + b.shape[0]] = b
        i += b.shape[0]
    rng = np.random.default_rng(8)
    V = np.eye(n) + 0.05 * np.triu(rng.standard_normal((n, n)), 1)
    A = V @ T @ np.linalg.inv(V)
    plain = rightmost_eigenvalues(A, 3, dense_limit=0)
    assert plain.eigenvalues[0] == pytest.approx(-1.0)  # missed the pair: only a local search
    swept = rightmost_eigenvalues(A, 3, dense_limit=0, probes=12)
    assert swept.eigenvalues[:2] == pytest.approx([-0.5 + 200j, -0.5 - 200j], abs=1e-9)
    assert swept.eigenvalues[2] == pytest.approx(-1.0, abs=1e-10)
    assert swept.info["imag_covered"] > 200 and np.all(swept.residuals < 1e-13)
