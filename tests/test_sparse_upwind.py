"""The sparse upwind plant and its sparse Radau propagation against independent truths.

* the grid's CSR matrices and O(N) cumulative trapezoid against the dense stencils and Q
  written out here;
* the kernels' cross approximation against the kernels evaluated on the whole square;
* the sparse plant (differences + cumulative-trapezoid blocks of the factored kernels) against
  the dense assembly with ``Q * f(x_i, y_j)`` (the separable path switched off);
* sparse Radau against the dense ``radau_propagator`` on the same plant (round-off), its
  input term against Radau IIA's stage equations solved as one Kronecker system, and the
  open-loop growth against the rightmost eigenvalue;
* the documented upwind range (nx = 1600) runs without the dense operator ever being formed.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import thermobeam as tb
from thermobeam._core.gridops import cumulative_trapezoid_transpose
from thermobeam.examples import blade_paper_initial_state, generic_test_plant
from thermobeam.model.blade import Blade
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.operator import SparseOperator
from thermobeam.numerics.simulate import RADAU_A, RADAU_C, SparseRadau, propagate
from thermobeam.numerics.spectra import rightmost_eigenvalues
from thermobeam.plant import semidiscrete
from thermobeam.plant.physics import FIELD_MAPS, SCALAR_MAPS, Reconstruction
from thermobeam.plant.semidiscrete import SemiDiscretePlant
from thermobeam.runs.run import simulate_scenario

BLADE = Blade()


def _dense_stencils(N: int) -> dict[str, np.ndarray]:
    """The upwind matrices as documented (docs/numerics.md), written out densely."""
    h, n = 1.0 / N, N + 1
    DL = (np.eye(n, k=1) - np.eye(n)) / h
    DL[-1, -2:] = [-1 / h, 1 / h]
    DR = (np.eye(n) - np.eye(n, k=-1)) / h
    DR[0, :2] = [-1 / h, 1 / h]
    Dc = (np.eye(n, k=1) - np.eye(n, k=-1)) / (2 * h)
    Dc[0, :3] = np.array([-3, 4, -1]) / (2 * h)
    Dc[-1, -3:] = np.array([1, -4, 3]) / (2 * h)
    D2 = (np.eye(n, k=1) - 2 * np.eye(n) + np.eye(n, k=-1)) / h**2
    D2[0], D2[-1] = D2[1], D2[-2]
    Q = np.array([[0.0 if i == 0 else (h / 2 if j in (0, i) else (h if j < i else 0.0))
                   for j in range(n)] for i in range(n)])
    return {"D_left": DL, "D_right": DR, "D": Dc, "D2": D2, "Q": Q}


def test_upwind_grid_is_sparse_and_equals_the_stencils():
    N = 9
    g = make_grid("upwind", N)
    ref = _dense_stencils(N)
    for name in ("D_left", "D_right", "D", "D2"):
        M = getattr(g, name)
        assert sp.issparse(M) and M.format == "csr" and M.nnz <= 3 * (N + 1)
        assert np.array_equal(M.toarray(), ref[name]), name
    v = np.random.default_rng(1).standard_normal((3, N + 1))
    assert np.abs(g.cumulative(v) - v @ ref["Q"].T).max() < 1e-15
    assert np.abs(g.cumulative(v.T, axis=0) - ref["Q"] @ v.T).max() < 1e-15
    assert np.abs(cumulative_trapezoid_transpose(v, g.h) - v @ ref["Q"]).max() < 1e-15
    assert "Q" not in g._rules  # none of this formed the dense Q ...
    assert np.abs(g.Q - ref["Q"]).max() == 0.0  # ... which is built on request


def test_cross_approximation_reproduces_the_kernels():
    g = make_grid("upwind", 300)
    X, Y = np.meshgrid(g.x, g.x, indexing="ij")
    b = 2.7
    # cosh(b(x-y)) phi(y)/phi(x) and sinh(b(x-y)): rank 2 each, sharing the y-factors of
    # one field only up to the stacking (rank 4 stacked); a Gaussian: numerically low rank.
    fs = [lambda x, y: np.cosh(b * (x - y)) * np.exp(0.3 * (y - x)),
          lambda x, y: np.sinh(b * (x - y)) / (1 + x)]
    sep = g.separable(fs)
    assert sep.rank == 4
    for f, a in zip(fs, sep.a, strict=True):
        F = f(X, Y)
        assert np.abs(a @ sep.b.T - F).max() <= 1e-13 * np.abs(F).max()
    gauss = g.separable([lambda x, y: np.exp(-30 * (x - y) ** 2)])
    G = np.exp(-30 * (X - Y) ** 2)
    assert 8 <= gauss.rank <= 30 and np.abs(gauss.a[0] @ gauss.b.T - G).max() < 1e-12
    # |x - y| has a kink: no low-rank form to round-off; the caller must go dense.
    assert g.separable([lambda x, y: np.abs(x - y)]) is None


@pytest.mark.parametrize("system", ["blade", "generic", "kinked", "no-kernels"])
def test_sparse_plant_equals_the_dense_assembly(system, monkeypatch):
    """Truth: the same plant assembled densely with grid.volterra (Q * f on the square), i.e.
    with the sparse path switched off.  The kinked kernel |x - y| has no low-rank form, so
    that plant is dense itself."""
    N = 48
    if system == "blade":
        sy = BLADE.mixed_system()
    elif system == "generic":
        sy = generic_test_plant()
    else:
        kernel = {"f22": lambda x, y: np.abs(x - y)} if system == "kinked" else {}
        sy = tb.MixedSystem(eps1=0.8, eps2=1.25, kappa0=0.4, q0=1.1, q1=0.9, A=[[0.0]], B=[[1.0]],
                            C=[[0.5]], p2=[[0.2]], q=[[1.0]], Ad=[[0.0]],
                            c2=lambda x: 1 + x, **kernel)
    plant = SemiDiscretePlant(sy, make_grid("upwind", N))
    with monkeypatch.context() as mp:
        mp.setattr(semidiscrete, "_upwind_volterra_blocks", lambda system, grid: None)
        dense = SemiDiscretePlant(sy, make_grid("upwind", N))
    assert not dense.is_sparse
    assert plant.is_sparse == (system != "kinked")
    if system == "no-kernels":
        assert plant.A_sparse.blocks == 0  # a plain CSR matrix
    for name in ("A", "E_xi", "E_eta", "E_u", "E_z", "E_X", "E_d", "R_xi", "R_eta"):
        a, d = getattr(plant, name), getattr(dense, name)
        assert np.abs(a - d).max() <= 1e-13 * max(np.abs(d).max(), 1.0), name
    S = np.random.default_rng(2).standard_normal((5, plant.layout.size))
    fp, fd = plant.fields(S), dense.fields(S)
    assert all(np.abs(fp[k] - fd[k]).max() < 1e-13 for k in fd)
    assert np.abs(plant.apply(S) - S @ dense.A.T).max() <= 1e-13 * np.abs(S @ dense.A.T).max()


def test_sparse_operator_products_solves_and_restriction():
    plant = SemiDiscretePlant(BLADE.mixed_system(), make_grid("upwind", 30))
    op, A = plant.A_sparse, plant.A
    assert op.blocks == 6  # three fields, rank 2 each (cosh/sinh of b(x - y))
    rng = np.random.default_rng(3)
    v, y = rng.standard_normal(A.shape[0]), rng.standard_normal((A.shape[0], 2))
    scale = np.abs(A).max() * np.abs(v).max()
    assert np.abs(op @ v - A @ v).max() < 1e-14 * scale
    assert np.abs(op.rmatvec(y) - A.T @ y).max() < 1e-14 * np.abs(A).max() * np.abs(y).max()
    keep = np.r_[0: plant.layout.d.start]
    sub = op[np.ix_(keep, keep)]
    assert np.array_equal(sub.toarray(), op.toarray()[np.ix_(keep, keep)])
    for shift in (3.6, 2.7 + 3.1j):
        x = op.factor(0.005, shift).solve(v)
        xd = np.linalg.solve(0.005 * A - shift * np.eye(A.shape[0]), v)
        assert np.abs(x - xd).max() < 1e-13 * np.abs(xd).max()
    assert op.onenorm() == pytest.approx(np.abs(A).sum(axis=0).max(), rel=1e-6)


def test_sparse_radau_agrees_with_the_dense_propagator():
    """Truth: the dense radau_propagator (balanced dense LU solves, then squaring) on the same
    plant; the same rational map, so they agree to round-off (the blade grows by e^7 here)."""
    plant = SemiDiscretePlant(BLADE.mixed_system(), make_grid("upwind", 24))
    S0 = blade_paper_initial_state(plant, BLADE)
    a = propagate(plant.operator, plant.B, S0, 1.0, 0.01, method="radau")
    d = propagate(plant.A, plant.B, S0, 1.0, 0.01, method="radau")
    assert a.method == "radau-sparse" and d.method == "radau"
    err = np.abs(a.S - d.S).max(axis=1) / np.abs(d.S).max(axis=1)
    assert err.max() < 1e-12, err.max()


def test_sparse_radau_input_is_the_radau_iia_stage_solution():
    """Truth: one Radau IIA step of S' = A S + B U(t) from its stage equations
    (I - h A_rk (x) A) Z = h (A_rk (x) I) (1 (x) A S0 + U(t + c h) (x) B), S1 = S0 + Z_3, solved
    as one dense Kronecker system."""
    rng = np.random.default_rng(4)
    n, h = 6, 0.1
    A = rng.standard_normal((n, n)) - 2 * np.eye(n)
    B = rng.standard_normal((n, 1))
    S0 = rng.standard_normal(n)

    def U(t):
        return np.cos(2 * t) + t

    R = SparseRadau(sp.csr_array(A), h, h, B=B)
    F = np.concatenate([A @ S0 + B[:, 0] * U(0.3 + c * h) for c in RADAU_C])
    K = np.eye(3 * n) - h * np.kron(RADAU_A, A)
    Z = np.linalg.solve(K, h * np.kron(RADAU_A, np.eye(n)) @ F)
    assert np.abs(R.advance(0.3, S0, U) - (S0 + Z[2 * n:])).max() < 1e-14


def test_sparse_radau_with_input_converges_to_the_exact_forced_solution():
    # Truth: expm with first-order hold on a fine internal step (1e-4: error ~6e-9 for this
    # smooth U) on the generic plant, from rest so that only the input drives it; Radau's
    # global error falls by about 2^5 per halving of its step.
    plant = SemiDiscretePlant(generic_test_plant(), make_grid("upwind", 48))
    assert plant.is_sparse
    S0 = np.zeros(plant.layout.size)

    def U(t):
        return np.sin(3 * t)

    ref = propagate(plant.A, plant.B, S0, 1.0, 0.1, U=U, method="expm", options={"dt": 1e-4}).S
    errs = [np.abs(propagate(plant.operator, plant.B, S0, 1.0, 0.1, U=U, method="radau",
                             options={"dt": dt}).S - ref).max() / np.abs(ref).max()
            for dt in (0.05, 0.025)]
    assert errs[1] < 1e-7 and 4.0 < np.log2(errs[0] / errs[1]) < 5.5, errs


def test_sparse_open_loop_grows_at_the_rightmost_eigenvalue():
    """Truth: the rightmost eigenvalue of the same operator (shift-invert, residual checked);
    docs/convergence.md reports the fitted rate 7.22471223 at upwind nx = 100."""
    plant = SemiDiscretePlant(BLADE.mixed_system(), make_grid("upwind", 100))
    S0 = blade_paper_initial_state(plant, BLADE)
    tr = propagate(plant.operator, plant.B, S0, 10.0, 0.05, method="radau")
    X = tr.S[:, plant.layout.X][:, 0]
    late = tr.t >= 5.0 - 1e-12
    rate = np.polyfit(tr.t[late], np.log(np.abs(X[late])), 1)[0]
    lam = rightmost_eigenvalues(plant.operator, 1).eigenvalues[0].real
    assert rate == pytest.approx(lam, rel=1e-7) and lam == pytest.approx(7.2247122, abs=1e-6)
    assert not plant.dense_built


def test_documented_upwind_range_runs_sparse():
    # nx = 1600 (docs/numerics.md): the open loop runs on the SparseOperator; the dense A
    # (4803^2) is never formed.  The rightmost eigenvalue is the shift-invert one.
    res = simulate_scenario(tb.load_preset("paper"), "open", nx=1600, discretisation="upwind",
                            t_final=0.5, dt_out=0.05)
    plant = res.plant
    assert res.trajectory.method == "radau-sparse" and not plant.dense_built
    assert isinstance(res.operator, SparseOperator)
    assert res.rightmost_eigenvalue == pytest.approx(7.2262150, abs=2e-6)
    assert np.all(np.isfinite(res.trajectory.S)) and not plant.dense_built


def test_sparse_open_loop_with_an_input_signal_in_simulate_scenario():
    # The same U through the sparse stage equations and through expm (dense, first-order
    # hold): agreement at Radau's time accuracy.
    sc = tb.load_preset("paper")

    def U(t):
        return 0.1 * np.sin(2 * t)

    a = simulate_scenario(sc, "open", nx=40, discretisation="upwind", t_final=0.5, dt_out=0.05,
                          U=U)
    b = simulate_scenario(sc, "open", nx=40, discretisation="upwind", t_final=0.5, dt_out=0.05,
                          U=U, method="expm")
    assert a.trajectory.method == "radau-sparse" and b.trajectory.method == "expm"
    assert np.abs(a.trajectory.S - b.trajectory.S).max() < 1e-5 * np.abs(b.trajectory.S).max()
    assert pytest.approx(U(a.t)) == a.trajectory.U


def test_reconstruction_of_a_sparse_plant_equals_the_dense_maps():
    """Truth: the dense maps (grid.volterra of cosh/sinh, Q @ varpi_x) built on request on the
    same upwind plant; the field-wise path uses cumulative trapezoids of exponentials."""
    plant = SemiDiscretePlant(BLADE.mixed_system(), make_grid("upwind", 40))
    rec = Reconstruction(BLADE, plant)
    rng = np.random.default_rng(5)
    S, dS = rng.standard_normal((3, plant.layout.size)), rng.standard_normal((3, plant.layout.size))
    got = {name: rec.apply(name, S) for name in FIELD_MAPS + SCALAR_MAPS}
    rate = rec.energy_rate(S, dS)
    assert not plant.dense_built
    for name, value in got.items():
        M = rec.maps[name]
        want = S @ M.T if M.ndim == 2 else S @ M
        assert np.abs(value - want).max() <= 1e-13 * max(np.abs(want).max(), 1.0), name
    want = 2.0 * np.sum((S @ rec.energy_matrix) * dS, axis=-1)
    assert rate == pytest.approx(want, rel=1e-12)
