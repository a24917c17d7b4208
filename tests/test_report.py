"""The verdicts of ``report.md`` (thermobeam.reports.report.verdicts) and the report's formatting.

Independent truth: synthetic figures of merit built here, on both sides of each threshold
(the criteria documented in report.verdicts), and the report text written from a synthetic
summary.  No simulation runs here.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from thermobeam.reports.report import DECAY_FACTOR, FLOOR_FACTOR, verdicts, write_report
from thermobeam.runs.metrics import ObserverErrorMetrics, PhysicalMetrics, RunMetrics
from thermobeam.runs.results import RunSummary
from thermobeam.runs.run import ControllerRecord, DesignRecord, LoopSpectrum, ObserverRecord
from thermobeam.studies.reproduce import ReproduceSettings, ReproduceSummary, ReproduceTiming

BELOW, ABOVE = 0.5 * DECAY_FACTOR, 2.0 * DECAY_FACTOR  # either side of the decay criterion

OBSERVER = ObserverErrorMetrics(error_initial=10.0, error_final=10.0 * BELOW,
                                error_ratio=BELOW, error_rate_fit=-2.0,
                                xi_eta_error_initial=1.0, xi_eta_error_peak=3.0,
                                xi_eta_error_final=BELOW)
PHYSICAL = PhysicalMetrics(
    energy_initial=1.0, energy_peak=1e6, energy_final=1e6 * BELOW, energy_ratio=1e6 * BELOW,
    energy_rate_fit=-2.0, energy_initial_J=10.0, energy_peak_J=1e7, energy_final_J=1e7 * BELOW,
    U_beam_peak=5.0, tip_displacement_peak_m=7.0, tip_displacement_final_m=7.0 * BELOW,
    delta_omega_peak_rad_s=3.0, delta_omega_final_rad_s=3.0 * BELOW, root_moment_peak_Nm=4.0,
    root_moment_final_Nm=4.0 * BELOW, disk_torque_peak_Nm=9.0, disk_torque_final_Nm=9.0 * BELOW,
    delta_T_peak_K=2.0, delta_T_final_K=1.0, time_unit_s=1e-3, t_final_s=0.04,
    length_unit_m=1.0, energy_unit_J=10.0)
# A run that meets every criterion (output feedback with d != 0, X well below the threshold).
GOOD = RunMetrics(
    t_final=40.0, X_initial=2.0, X_peak=1e5, X_final=1e-6, X_rate_fit=-1.0, X_threshold=1e-3,
    time_to_X_below_threshold=25.0, U_peak=1e4, U_final=1e-3, d_initial=1e4,
    xi_eta_norm_initial=2.0, xi_eta_norm_peak=1e6, xi_eta_norm_final=1e6 * BELOW,
    xi_eta_norm_rate_fit=-0.5, state_norm_initial=1e5, state_norm_peak=1e9,
    state_norm_final=1e5 * BELOW, state_norm_rate_fit=-1.0, state_norm_without_d_final=1.0,
    state_norm_without_d_rate_fit=-1.0, observer=OBSERVER, physical=PHYSICAL)


def runs(**changes: dict) -> dict[str, RunMetrics]:
    """The four runs of reproduce: an open loop growing at +7, GOOD for the closed loops; each
    keyword (a run name with '_' for '-') replaces fields of that run."""
    out = {"open-loop": replace(GOOD, X_rate_fit=7.0, observer=None),
           "output-feedback": GOOD, "output-feedback-d0": replace(GOOD, d_initial=0.0),
           "state-feedback": replace(GOOD, observer=None)}
    for name, fields in changes.items():
        key = name.replace("_", "-")
        out[key] = replace(out[key], **fields)
    return out


def by_key(rs: dict) -> dict:
    return {v.key: v for v in verdicts(rs)}


def test_a_run_meeting_every_criterion_confirms_every_claim():
    v = by_key(runs())
    assert list(v) == ["fig3", "fig4", "fig5", "fig7", "fig8", "fig9", "d0"]
    assert all(x.passed for x in v.values()), {k: x.reason for k, x in v.items()}
    assert v["fig3"].measured == 7.0 and v["fig3"].threshold == 0.0
    assert v["fig4"].measured == pytest.approx(BELOW) and v["fig4"].threshold == DECAY_FACTOR
    assert "transient growth to 5e+05 times" in v["fig4"].reason  # peak 1e6 from 2
    assert v["fig8"].measured == 1e-6 and "floor" not in v["fig8"].reason


def test_fig3_open_loop_growth():
    assert by_key(runs(open_loop={"X_rate_fit": 0.1}))["fig3"].passed is True
    v = by_key(runs(open_loop={"X_rate_fit": -0.1}))["fig3"]
    assert v.passed is False and v.status == "NOT confirmed" and "the open loop decays" in v.reason
    v = by_key(runs(open_loop={"X_rate_fit": math.nan}))["fig3"]
    assert v.passed is None and v.status == "Not tested"


@pytest.mark.parametrize("ratio, passed", [(BELOW, True), (ABOVE, False)])
def test_fig4_decay_from_the_peak(ratio, passed):
    v = by_key(runs(output_feedback={"xi_eta_norm_final": 1e6 * ratio}))["fig4"]
    assert v.passed is passed and v.measured == pytest.approx(ratio)
    # No transient note when the peak is the initial value.
    v = by_key(runs(output_feedback={"xi_eta_norm_peak": 2.0, "xi_eta_norm_final": 2 * ratio}))
    assert v["fig4"].passed is passed and "transient" not in v["fig4"].reason


@pytest.mark.parametrize("ratio, passed", [(BELOW, True), (ABOVE, False)])
def test_fig5_observer_error(ratio, passed):
    obs = replace(OBSERVER, xi_eta_error_final=ratio)
    assert by_key(runs(output_feedback={"observer": obs}))["fig5"].passed is passed
    zero = replace(OBSERVER, xi_eta_error_initial=0.0, xi_eta_error_final=0.0)
    v = by_key(runs(output_feedback={"observer": zero}))["fig5"]
    assert v.passed is None and "not applicable" in v.reason


@pytest.mark.parametrize("omega, torque, passed", [(BELOW, BELOW, True), (ABOVE, BELOW, False),
                                                   (BELOW, ABOVE, False)])
def test_fig7_delta_omega_and_torque(omega, torque, passed):
    ph = replace(PHYSICAL, delta_omega_final_rad_s=3.0 * omega, disk_torque_final_Nm=9.0 * torque)
    assert by_key(runs(output_feedback={"physical": ph}))["fig7"].passed is passed


def test_fig8_theorem_3_on_both_sides_of_the_threshold_and_the_floor():
    thr = GOOD.X_threshold
    v = by_key(runs(output_feedback={"X_final": 2 * thr}))["fig8"]
    assert v.passed is False and "NOT reached within the horizon" in v.reason
    v = by_key(runs(output_feedback={"X_final": 0.5 * thr}))["fig8"]
    assert v.passed is True and v.measured == 0.5 * thr and v.threshold == thr
    # Below the threshold but FLOOR_FACTOR above the d = 0 run: a floor, said so.
    d0 = GOOD.X_final
    v = by_key(runs(output_feedback={"X_final": 2 * FLOOR_FACTOR * d0}))["fig8"]
    assert v.passed is True and "floor" in v.reason
    v = by_key(runs(output_feedback={"X_final": 0.5 * FLOOR_FACTOR * d0}))["fig8"]
    assert v.passed is True and "floor" not in v.reason
    v = by_key(runs(output_feedback={"d_initial": 0.0}))["fig8"]
    assert v.passed is None and "d(0) = 0" in v.reason


@pytest.mark.parametrize("ratio, passed", [(BELOW, True), (ABOVE, False)])
def test_fig9_energy_and_d0_state(ratio, passed):
    ph = replace(PHYSICAL, energy_final=1e6 * ratio)
    assert by_key(runs(output_feedback={"physical": ph}))["fig9"].passed is passed
    v = by_key(runs(output_feedback_d0={"state_norm_final": 1e5 * ratio}))["d0"]
    assert v.passed is passed and v.measured == pytest.approx(ratio)


def test_a_general_system_has_no_physical_verdicts():
    general = {k: replace(m, physical=None) for k, m in runs().items()}
    v = by_key(general)
    assert v["fig7"].passed is None and v["fig9"].passed is None
    assert v["fig3"].passed and v["fig8"].passed


# --- the report text --------------------------------------------------------------------------
def _run_summary(name: str, loop: str, metrics: RunMetrics) -> RunSummary:
    closed = loop != "open"
    spectrum = LoopSpectrum(-1.0 if closed else 7.0, -1.0 if closed else None,
                            -2.0 if loop == "output-feedback" else None,
                            controller_design_rate=-1.0 if closed else None,
                            observer_design_rate=-2.0 if loop == "output-feedback" else None)
    controller = ControllerRecord([[-1.25]], 10.0, 20.0, "pde", 96, "grid", 12, 1e-14)
    observer = ObserverRecord(6.5, [7.5], [3.1, 1.9], 11.6, 24)
    design = DesignRecord(loop, controller if closed else None,
                          observer if loop == "output-feedback" else None, spectrum, 1.0)
    return RunSummary("0", "paper", loop, True, None, "chebyshev", 160, 0.02, metrics.t_final,
                      "radau", "radau", 0.005, (), design, metrics, 1.0, 2.0)


def _summary(rs: dict[str, RunMetrics]) -> ReproduceSummary:
    loops = {"open-loop": "open", "output-feedback": "output-feedback",
             "output-feedback-d0": "output-feedback", "state-feedback": "state-feedback"}
    return ReproduceSummary("0", "paper", {}, ReproduceSettings(),
                            {n: _run_summary(n, loops[n], m) for n, m in rs.items()}, None,
                            ReproduceTiming(1.0, 2.0))


def _section(text: str, title: str) -> str:
    return text.split(f"## {title}")[1].split("\n## ")[0]


def test_the_report_prints_each_verdict_in_its_section(tmp_path):
    good = write_report(tmp_path / "a.md", _summary(runs()), {}).read_text()
    for title in ("Fig. 3", "Fig. 4", "Fig. 5", "Fig. 7", "Fig. 8", "Fig. 9", "No disturbance"):
        assert "*Verdict:* Confirmed:" in _section(good, title), title
    # One metric across its threshold flips exactly that section's verdict.
    bad = write_report(tmp_path / "b.md", _summary(runs(output_feedback={"X_final": 1.0})),
                       {}).read_text()
    assert "*Verdict:* NOT confirmed:" in _section(bad, "Fig. 8")
    assert "NOT confirmed" not in bad.replace(_section(bad, "Fig. 8"), "")
    # The numbers come from the summary: a distinctive value appears where it belongs.
    odd = write_report(tmp_path / "c.md", _summary(runs(output_feedback={"X_peak": 123457.0})),
                       {}).read_text()
    assert "peaks at 1.23e+05" in _section(odd, "Fig. 8")
    assert "design 1.00 s, simulation 2.00 s" in odd  # the timing, as given


def test_the_report_of_a_general_system(tmp_path):
    general = {k: replace(m, physical=None) for k, m in runs().items()}
    text = write_report(tmp_path / "g.md", _summary(general), {}).read_text()
    assert "## Fig. 9" not in text and "## Physical units" not in text
    assert "*Verdict:* Not tested: the system is not the blade." in _section(text, "Fig. 7")
