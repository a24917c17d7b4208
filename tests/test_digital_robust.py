"""The robust digital controller (thermobeam.digital.robust, thermobeam.digital.run).

Independent truths: the smoothed radius's gradient against central finite differences; its
per-loop radii against the loop assembled by thermobeam.digital.reduced.reduced_closed_loop
(a second assembly); the canonical modal basis against an orthogonal change of the design
coordinates (the reduced model must not move); the stored design against the eigenvalues of
its loops on plants it was not designed on (a finer grid) and against a time simulation of
the sampled loop (the energy, not an eigenvalue).
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from thermobeam.cli import main
from thermobeam.digital import lqg as dg
from thermobeam.digital import reduced as dr
from thermobeam.digital import robust as rb
from thermobeam.errors import ParameterError
from thermobeam.robustness.implemented import full_model
from thermobeam.runs.scenario import load_preset

SMALL = rb.RobustSettings(nx=16, training=(rb.Perturbation(), rb.Perturbation(E=1.05)),
                          betas=(1e3,), iterations=4)


@pytest.fixture(scope="module")
def blade():
    return load_preset("real-blade")


@pytest.fixture(scope="module")
def small_start(blade):
    rp, c0 = rb._start(blade, SMALL)
    return rp, c0, rb.training_blocks(blade, c0.model, SMALL)


def test_gradient_matches_central_differences(small_start):
    _, c0, blocks = small_start
    F, L = np.array(c0.F), np.array(c0.L)
    _, dF, dL, _ = rb.smoothed_radius(c0.model, blocks, F, L, 1e3)
    rng = np.random.default_rng(3)
    for _ in range(3):
        eF, eL = rng.standard_normal(F.shape), rng.standard_normal(L.shape)
        step = 1e-7 / max(np.abs(eF).max(), np.abs(eL).max())
        fp = rb.smoothed_radius(c0.model, blocks, F + step * eF, L + step * eL, 1e3)[0]
        fm = rb.smoothed_radius(c0.model, blocks, F - step * eF, L - step * eL, 1e3)[0]
        fd = (fp - fm) / (2 * step)
        exact = float((dF * eF).sum() + (dL * eL).sum())
        assert fd == pytest.approx(exact, rel=1e-5, abs=1e-9)


def test_loop_radii_equal_the_reduced_closed_loop(blade, small_start):
    # _loop (the affine form differentiated) against reduced_closed_loop (built block by
    # block): the same spectral radius for every training plant.
    _, c0, blocks = small_start
    radii = rb.smoothed_radius(c0.model, blocks, np.array(c0.F), np.array(c0.L), 1e3)[3]
    table = rb.rates_on(c0, blade, SMALL.training, SMALL.nx)
    np.testing.assert_allclose(np.log(radii) / SMALL.period, table.rates, rtol=1e-9,
                               atol=1e-12)


def test_smoothing_bounds_the_maximum(small_start):
    _, c0, blocks = small_start
    f, _, _, radii = rb.smoothed_radius(c0.model, blocks, np.array(c0.F), np.array(c0.L),
                                        1e3)
    assert radii.max() <= f <= radii.max() + np.log(200) / 1e3


def test_design_lowers_the_worst_training_rate(blade):
    design = rb.design_robust(blade, SMALL)
    assert design.training_rates.max() < design.start_rates.max() - 1e-4
    assert np.isnan(design.controller.lqr_residual)


def test_canonical_basis_is_independent_of_the_design_coordinates(blade):
    cp = dg.continuous_plant(full_model(blade), 16, inputs="disk-torque+root-moment")
    Q, _ = np.linalg.qr(np.random.default_rng(0).standard_normal((cp.n, cp.n)))
    rotated = replace(cp, A=Q.T @ cp.A @ Q, B=Q.T @ cp.B, C=cp.C @ Q, lift=cp.lift @ Q,
                      restrict=Q.T @ cp.restrict, energy=Q.T @ cp.energy @ Q,
                      heat=Q.T @ cp.heat @ Q)
    a, b = dr.reduce_plant(cp), dr.reduce_plant(rotated)
    # A random rotation undoes the balancing of the stiff heat rows, so the eigenvectors are
    # computed less accurately there (a 1e-13 relative perturbation in the native
    # coordinates moves B_r by 5e-9). The neutral mode's read-outs (lambda = 0, the angular
    # momentum) are the least accurate, to about 1e-5: C is compared to STORED_TOLERANCE.
    np.testing.assert_allclose(b.plant.B, a.plant.B, atol=1e-5 * np.abs(a.plant.B).max())
    np.testing.assert_allclose(b.plant.C, a.plant.C,
                               atol=rb.STORED_TOLERANCE * np.abs(a.plant.C).max())
    # A_r = P A T is block diagonal up to the rounding the projector amplifies (1e-6 here)
    np.testing.assert_allclose(b.plant.A, a.plant.A, atol=1e-5 * np.abs(a.plant.A).max())


def test_perturbations_are_validated():
    with pytest.raises(ParameterError, match=r"perturbation\.E"):
        rb.Perturbation(E=-1.0)
    with pytest.raises(ParameterError, match=r"settings\.input_delay"):
        rb.RobustSettings(input_delay=0.2)
    assert rb.Perturbation(E=1.05, input_delay=0.01).label == "E x1.05, input_delay +0.01"


# --- the stored design of the real-blade preset ------------------------------------------------

@pytest.fixture(scope="module")
def stored(blade):
    design = rb.load_design(blade)
    assert design is not None, "the stored design does not apply to the real-blade preset"
    return design


def test_stored_design_holds_its_training_set(blade, stored):
    table = rb.rates_on(stored.controller, blade, stored.settings.training, stored.settings.nx)
    assert all(table.stable), dict(zip(table.labels, table.rates, strict=True))
    np.testing.assert_allclose(table.rates, stored.training_rates, rtol=1e-4, atol=1e-6)


def test_stored_design_holds_held_out_points_of_the_five_percent_lines_on_a_finer_grid(
        blade, stored):
    # plants in no training set (midpoints of the adaptive refinement's line scans of E, G
    # and rho alone over +-5 %), on nx 48, not the design's nx 32
    held_out = [rb.Perturbation(**{k: v}) for k in ("E", "G", "rho")
                for v in (0.95125, 0.97375, 0.99125, 1.00875, 1.02625, 1.04875)]
    assert not set(held_out) & set(stored.settings.training)
    table = rb.rates_on(stored.controller, blade, held_out, 48)
    assert max(table.rates) < -0.002, dict(zip(table.labels, table.rates, strict=True))


def test_stored_design_holds_a_finer_plant_and_decays_in_time(blade, stored):
    ctrl = stored.controller
    cp = dg.continuous_plant(full_model(blade), 48, inputs=ctrl.model.plant.inputs)
    sp = dg.sample(cp, ctrl.period, input_delay=ctrl.model.input_delay,
                   measurement_delay=ctrl.model.measurement_delay)
    rate = dr.reduced_loop_rate(ctrl, sp).rate
    assert rate < -0.005
    run = dg.simulate(ctrl, dg.low_mode_state(cp, tip=1e-3), 100.0, plant=cp, substeps=10)
    # the energy falls at about twice the loop rate once the transient has passed
    assert run.E[-1] / run.E[0] < np.exp(rate * 60.0)
    assert np.abs(run.X).max() < 10 * abs(run.X[0])


def test_stored_design_does_not_apply_to_another_blade(blade):
    other = blade.with_overrides({"blade": {"E": blade.blade.params.E * 1.01}})
    assert rb.load_design(other) is None
    assert rb.load_design(blade, replace(rb.RobustSettings(), period=0.09)) is None


def test_cli_runs_the_real_blade_output_feedback(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--preset", "real-blade", "--loop", "output-feedback",
                 "--control-period", "0.1", "--input-delay", "0.05", "--nx", "48",
                 "--t-final", "20", "--out", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    doc = json.loads((out / "summary.json").read_text())["summary"]
    assert doc["stored_design"] and doc["loop_rate"] < 0 and doc["plant_nx"] == 48
    assert doc["peak_tip_ratio"] < 10
    assert {p.name for p in out.iterdir()} >= {"results.nc", "summary.json", "digital_run.png"}


@pytest.mark.parametrize("extra, message", [
    (["--u-max", "1"], "parameter '--u-max': is not an option of the robust digital"),
    (["--measurement-delay", "0.2"], "parameter '--measurement-delay': must be <= the control"),
    (["--control-period", "-1"], "argument --control-period: must be > 0"),
])
def test_cli_refuses_what_the_digital_controller_does_not_take(tmp_path, capsys, extra,
                                                               message):
    code = main(["simulate", "--preset", "real-blade", "--loop", "output-feedback",
                 "--out", str(tmp_path / "r"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err, err
    assert not (tmp_path / "r").exists()
