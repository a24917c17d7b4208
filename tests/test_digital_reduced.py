"""The reduced-order digital LQG of thermobeam.digital.reduced, each check against a truth.

* the reduced model's eigenvalues are the kept eigenvalues of the full plant (numpy's eig of
  the full A), to 1e-9 relative;
* its transfer at low frequency: the error G - G_r of a biorthogonal truncation is exactly
  the dropped modes' part, sum_i (C v_i)(w_i^H B) / (s - lambda_i), so |G - G_r| is bounded
  entrywise by sum_i |C v_i| |w_i^H B| / |s - lambda_i| (computed from the full plant's own
  eigenvectors); on the tip and speed rows that is below 1 % for w <= 1;
* with a cutoff that keeps every mode, the reduced design is the full design in modal
  coordinates: the loop assembled here has digital.closed_loop's spectrum (the full-order
  design on the same plant, independent matrices);
* the real blade's reduced design (U + u1, nx 48) is stable on its nx 48 full plant and on the
  nx 72 plant.
"""

from __future__ import annotations

import numpy as np
import pytest

from thermobeam.digital import lqg as dg
from thermobeam.digital import reduced as dr
from thermobeam.robustness.implemented import full_model
from thermobeam.runs.scenario import load_preset


@pytest.fixture(scope="module")
def model():
    return full_model(load_preset("real-blade"))


@pytest.fixture(scope="module")
def blade48(model):
    cp = dg.continuous_plant(model, 48, inputs="disk-torque+root-moment")
    return cp, dr.reduce_plant(cp)


def test_reduced_eigenvalues_are_the_kept_ones(blade48):
    cp, rp = blade48
    lam = np.linalg.eigvals(np.asarray(cp.A))
    unst = lam[lam.real > 0]
    assert rp.cutoff == pytest.approx(1.5 * np.abs(unst).max())
    truth = lam[(np.abs(lam) <= rp.cutoff) | (lam.real > 0)]
    got = np.linalg.eigvals(np.asarray(rp.plant.A))
    assert got.size == truth.size == rp.r
    for lt in truth:
        assert np.min(np.abs(got - lt)) <= 1e-9 * max(abs(lt), 1.0)
    assert np.allclose(rp.P @ rp.T, np.eye(rp.r), atol=1e-9)


def test_reduced_transfer_at_low_frequency(blade48):
    cp, rp = blade48
    A, B, C = np.asarray(cp.A), np.asarray(cp.B), np.asarray(cp.C)
    import scipy.linalg
    lam, W, V = scipy.linalg.eig(A, left=True)
    W = W / np.conj(np.sum(np.conj(W) * V, axis=0))[None, :]     # w_i^H v_i = 1
    drop = ~((np.abs(lam) <= rp.cutoff) | (lam.real > 0))
    CV, WB = C @ V[:, drop], np.conj(W[:, drop]).T @ B
    for w in (0.1, 0.5, 1.0):
        s = 1j * w
        G = C @ np.linalg.solve(s * np.eye(cp.n) - A, B)
        Ar, Br, Cr = (np.asarray(m) for m in (rp.plant.A, rp.plant.B, rp.plant.C))
        Gr = Cr @ np.linalg.solve(s * np.eye(rp.r) - Ar, Br)
        bound = (np.abs(CV) / np.abs(s - lam[drop])[None, :]) @ np.abs(WB)
        assert np.all(np.abs(G - Gr) <= 1.001 * bound + 1e-10 * np.abs(G).max())
        # the tip and speed rows: below 1 % (the dropped modes have |lambda| > 19.7)
        assert np.all(np.abs(G - Gr)[:2] <= 1e-2 * np.abs(G[:2]).max(axis=1, keepdims=True))


@pytest.mark.parametrize("inputs", dg.INPUTS)
def test_full_cutoff_reproduces_the_full_order_loop(model, inputs):
    cp = dg.continuous_plant(model, 8, inputs=inputs)
    rp = dr.reduce_plant(cp, cutoff=1e300)
    assert rp.r == cp.n
    sp = dg.sample(cp, 0.1, input_delay=0.05, measurement_delay=0.05)
    truth = np.linalg.eigvals(dg.closed_loop(dg.design_lqg(sp)))
    ctrl = dr.design_reduced(rp, weights=dg.DigitalWeights(), noise=dg.SensorNoise())
    got = np.linalg.eigvals(dr.reduced_closed_loop(ctrl, sp))
    assert got.size == truth.size
    # the Jordan block (double zero) of the U-only plant is split like sqrt(eps): 1e-5 there
    tol = 1e-5
    for lt in truth:
        assert np.min(np.abs(got - lt)) <= tol
    assert abs(np.abs(got).max() - np.abs(truth).max()) <= 1e-9


def test_real_blade_reduced_design_is_stable_on_nx48_and_nx72(model, blade48):
    cp, rp = blade48
    ctrl = dr.design_reduced(rp)
    assert rp.r < cp.n / 5
    r48 = dr.reduced_loop_rate(ctrl, dg.sample(cp, 0.1, input_delay=0.05,
                                               measurement_delay=0.05))
    assert r48.stable
    # the controller's own model and digital.closed_loop of the same controller on the full
    # plant agree with the loop assembled here
    ref = np.abs(np.linalg.eigvals(dg.closed_loop(
        ctrl, dg.sample(cp, 0.1, input_delay=0.05, measurement_delay=0.05)))).max()
    assert r48.radius == pytest.approx(ref, abs=1e-10)
    fine = dg.with_plant(cp, model, 72)
    r72 = dr.reduced_loop_rate(ctrl, dg.sample(fine, 0.1, input_delay=0.05,
                                               measurement_delay=0.05))
    assert r72.stable
