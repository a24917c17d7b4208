"""Figures of merit (thermobeam.runs.metrics) and the run summary they go into.

Independent truths: closed forms for the rate fit and the threshold time; every metric of a
run recomputed here by hand from the dataset's arrays (Clenshaw–Curtis weights taken from the
grid, norms written out); the vocabulary table of the metrics docstring against the record's
fields (the documentation and the code name the same quantities); summary.json against the
record it is the JSON of.
"""

from __future__ import annotations

import json
import re
from dataclasses import fields

import numpy as np
import pytest

import thermobeam.runs.metrics as M
from plants import generic_output_feedback_scenario
from thermobeam import load_preset
from thermobeam.runs.metrics import (
    ObserverErrorMetrics,
    PhysicalMetrics,
    RunMetrics,
    fitted_rate,
    run_metrics,
    time_below,
)
from thermobeam.runs.results import RunSummary
from thermobeam.runs.run import simulate_scenario


def test_fitted_rate_of_exact_exponentials():
    t = np.linspace(0.0, 4.0, 81)
    assert fitted_rate(t, 3.0 * np.exp(-1.7 * t)) == pytest.approx(-1.7, rel=1e-12)
    # |y| is fitted: the sign of an oscillation-free series does not matter.
    assert fitted_rate(t, -0.5 * np.exp(0.4 * t)) == pytest.approx(0.4, rel=1e-12)
    # Only the second half: a change of rate at t = 1 is not seen.
    y = np.where(t < 1.0, np.exp(-5.0 * t), np.exp(-5.0) * np.exp(-(t - 1.0)))
    assert fitted_rate(t, y) == pytest.approx(-1.0, rel=1e-10)
    assert np.isnan(fitted_rate(t, np.zeros_like(t)))


def test_time_below_closed_forms():
    t = np.linspace(0.0, 4.0, 5)
    assert time_below(t, np.array([5.0, 2.0, 0.5, 2.0, 0.1]), 1.0) == 4.0
    assert time_below(t, np.array([5.0, -2.0, -0.5, 0.2, -0.1]), 1.0) == 2.0
    assert time_below(t, np.array([5.0, 2.0, 0.5, 0.2, 3.0]), 1.0) is None
    assert time_below(t, np.full(5, 0.1), 1.0) == 0.0


def _l2(field, w):
    return np.sqrt(np.array([np.sum(w * row**2) for row in field]))


@pytest.fixture(scope="module")
def generic_run():
    """Output feedback on the generic plant (n = m = 2, an observer, no blade)."""
    sc = generic_output_feedback_scenario(t_final=2.0, dt_out=0.05, d0=(0.4, -0.3))
    return simulate_scenario(sc, "output-feedback")


@pytest.fixture(scope="module")
def blade_run():
    """The blade's open loop (physical units, no observer), on a coarse grid."""
    return simulate_scenario(load_preset("paper"), "open", nx=16, t_final=1.0, dt_out=0.05)


def test_run_metrics_recomputed_by_hand_from_the_dataset(generic_run):
    res = generic_run
    ds, w = res.dataset, res.plant.grid.w
    m = run_metrics(res, X_threshold=0.05)
    t = ds["t"].values
    X = ds["X"].values
    assert X.shape[1] == 2
    Xn = np.sqrt(X[:, 0] ** 2 + X[:, 1] ** 2)  # the Euclidean norm for n > 1
    assert (m.X_initial, m.X_peak, m.X_final) == pytest.approx((Xn[0], Xn.max(), Xn[-1]),
                                                                rel=1e-14)
    assert m.t_final == t[-1] == 2.0 and m.X_threshold == 0.05
    k = np.flatnonzero(Xn >= 0.05)
    assert m.time_to_X_below_threshold == (None if k[-1] == t.size - 1 else t[k[-1] + 1])
    U = ds["U"].values
    assert (m.U_peak, m.U_final) == (np.abs(U).max(), abs(U[-1]))
    assert m.d_initial == pytest.approx(np.hypot(0.4, -0.3), rel=1e-14)
    xe = np.sqrt(_l2(ds["xi"].values, w) ** 2 + _l2(ds["eta"].values, w) ** 2)
    assert m.xi_eta_norm_peak == pytest.approx(xe.max(), rel=1e-12)
    assert m.xi_eta_norm_final == pytest.approx(xe[-1], rel=1e-12)
    total = (_l2(ds["xi"].values, w) ** 2 + _l2(ds["eta"].values, w) ** 2
             + _l2(ds["u"].values, w) ** 2 + ds["z"].values ** 2 + (X**2).sum(axis=1))
    full = np.sqrt(total + (ds["d"].values ** 2).sum(axis=1))
    assert m.state_norm_initial == pytest.approx(full[0], rel=1e-12)
    assert m.state_norm_final == pytest.approx(full[-1], rel=1e-12)
    assert m.state_norm_without_d_final == pytest.approx(np.sqrt(total[-1]), rel=1e-12)
    assert m.state_norm_rate_fit == pytest.approx(
        np.polyfit(t[20:], np.log(full[20:]), 1)[0], rel=1e-10)
    # The observer error e = S_hat - S: its state norm and (xi, eta) part.
    o = m.observer
    err = np.sqrt(_l2(ds["xi_err"].values, w) ** 2 + _l2(ds["eta_err"].values, w) ** 2
                  + _l2(ds["u_err"].values, w) ** 2 + ds["z_err"].values ** 2
                  + (ds["X_err"].values ** 2).sum(axis=1) + (ds["d_err"].values ** 2).sum(axis=1))
    assert o.error_initial == pytest.approx(err[0], rel=1e-12)
    assert o.error_ratio == pytest.approx(err[-1] / err[0], rel=1e-12)
    # The Sec. VI-style offsets of this scenario: X_hat(0) - X(0) = (0.5, 0.2), d: (0.3, -0.2).
    assert o.error_initial >= np.sqrt(0.5**2 + 0.2**2 + 0.3**2 + 0.2**2) - 1e-12
    assert m.physical is None  # not the blade
    assert res.metrics == run_metrics(res)  # Results.metrics: the same function, default level


def test_physical_metrics_recomputed_from_the_dataset(blade_run):
    res = blade_run
    ds = res.dataset
    p = res.metrics.physical
    E, unit = ds["energy"].values, ds["energy"].attrs["unit_J"]
    assert (p.energy_initial, p.energy_peak, p.energy_final) == (E[0], E.max(), E[-1])
    assert p.energy_ratio == E[-1] / E[0] and p.energy_final_J == E[-1] * unit
    tip = ds["tip_displacement"].values
    assert (p.tip_displacement_peak_m, p.tip_displacement_final_m) == (np.abs(tip).max(),
                                                                        abs(tip[-1]))
    dT = np.abs(ds["delta_T"].values).max(axis=1)
    assert (p.delta_T_peak_K, p.delta_T_final_K) == (dT.max(), dT[-1])
    blade = res.scenario.blade
    assert p.time_unit_s == pytest.approx(1.0 / blade.omega0, rel=1e-14)
    assert p.t_final_s == pytest.approx(1.0 / blade.omega0, rel=1e-14)  # t_final = 1
    assert p.length_unit_m == blade.params.L and p.energy_unit_J == unit
    # The open loop: no observer, no input; the energy grows at twice the state's rate.
    assert res.metrics.observer is None and res.metrics.U_peak == 0.0
    assert p.energy_rate_fit == pytest.approx(2 * res.metrics.X_rate_fit, rel=0.05)


def _documented_names() -> set[str]:
    """The names in the first column of the vocabulary table of the metrics docstring, with
    ``a_{b,c}_d`` expanded to ``a_b_d``, ``a_c_d``."""
    names = set()
    lines = M.__doc__.splitlines()
    rules = [i for i, line in enumerate(lines) if line.startswith("====")]
    assert len(rules) == 3  # top, below the header, bottom
    width = lines[rules[0]].index(" ")
    for line in lines[rules[1] + 1: rules[2]]:
        if not line.startswith("``"):
            continue  # not a row (or a row's continuation)
        for entry in re.findall(r"``([^`]+)``", line[:width]):
            head, brace, tail = entry.partition("{")
            if not brace:
                names.add(head)
                continue
            options, _, rest = tail.partition("}")
            names.update(head + o + rest for o in options.split(","))
    return names


def test_the_vocabulary_table_lists_every_field_and_nothing_else():
    documented = _documented_names()
    table = {f.name for f in fields(RunMetrics)} - {"observer", "physical"}
    table |= {f"observer.{f.name}" for f in fields(ObserverErrorMetrics)}
    table |= {f"physical.{f.name}" for f in fields(PhysicalMetrics)}
    assert documented == table, (documented ^ table)


def test_summary_json_is_the_record(generic_run, tmp_path):
    res = generic_run
    files = res.save(tmp_path / "run")
    assert [f.name for f in files] == ["results.nc", "summary.json"]  # no figures in save
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    # every field of the record, but the parts an ideal run on the slender plant has not
    assert set(s) == {f.name for f in fields(RunSummary)} - {"implementation", "model"}
    assert s["metrics"] == json.loads(json.dumps(res.metrics.to_dict()))
    assert s["metrics"]["observer"]["error_ratio"] == res.metrics.observer.error_ratio
    assert s["design"]["observer"]["L_x"] == np.ravel(res.design.observer.L_x).tolist()
    assert s["completed"] is True and s["error"] is None
    assert s["time_method"] == res.trajectory.method == "radau"
