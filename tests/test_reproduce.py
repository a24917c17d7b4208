"""``thermobeam reproduce`` (reduced), its figures of merit, the report and the design study.

Independent truths: the spectrum recomputed here from the written plant operator
(np.linalg.eigvals on A and on A + B F), the data files themselves (every number of
summary.json is recomputed from results.nc), hand-made series for the metrics, and the
identity "observer started on the true state => output feedback = state feedback".
"""

import json
import os
import re
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse.linalg
import xarray as xr

from references import BLADE_LAMBDA
from thermobeam.cli import main
from thermobeam.errors import ParameterError
from thermobeam.numerics.spectra import rightmost_eigenvalues
from thermobeam.runs.metrics import time_below
from thermobeam.runs.provenance import TIME_ATTRIBUTES
from thermobeam.runs.run import build_plant, design_loop, simulate_scenario
from thermobeam.runs.scenario import load_preset
from thermobeam.runs.study import OK, StudyCase, _scaled_offsets, run_study
from thermobeam.studies.reproduce import RUN_NAMES, ReproduceSettings, d0_scenario, reproduce

PAPER = load_preset("paper")
FIGURES = ("fig3_open_loop_xi_eta", "fig4_output_feedback_xi_eta", "fig5_observer_errors",
           "fig6_u_open_vs_closed", "fig7_U_of_delta_omega", "fig8_tip_displacement",
           "fig9_energy", "fig10_d0_decay", "fig11_physical_units")


def reduced() -> object:
    """The blade on a coarse but closed-loop-stable grid (nx 128, kernels on 48)."""
    return PAPER.with_overrides({"design": {"kernel_nx": 48, "observer_nx": 16}})


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    rc = main(["reproduce", "--quick", "--out", str(out), "--quiet"])
    assert rc == 0
    return out


def test_quick_reproduce_writes_every_figure_and_file(quick_run):
    out = quick_run
    for name in FIGURES:
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000, name
    for run in RUN_NAMES:
        assert (out / run / "results.nc").exists() and (out / run / "summary.json").exists()
    report = (out / "report.md").read_text()
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert set(linked) == {f"{n}.png" for n in FIGURES}  # every figure embedded, none missing
    assert all((out / f).exists() for f in linked)
    # The quick run's open loop grows (+7.2), so Fig. 3 is confirmed; its 6-unit closed loop
    # does not get X below 1e-3, so Theorem 3 must be reported as not reached.
    fig3 = report.split("## Fig. 3")[1].split("## Fig. 4")[0]
    assert "*Verdict:* Confirmed: |X| grows at the fitted rate +7." in fig3
    fig8 = report.split("## Fig. 8")[1].split("## Fig. 9")[0]
    assert "*Verdict:* NOT confirmed:" in fig8 and "NOT reached within the horizon" in fig8


def test_quick_reproduce_summary_matches_the_data_files(quick_run):
    s = json.loads((quick_run / "summary.json").read_text())
    run = s["runs"]["output-feedback"]
    assert run["nx"] == 128 and run["design"]["controller"]["kernel_nx"] == 48
    assert run["design"]["observer"]["observer_nx"] == 16
    assert s["settings"]["t_closed"] == 6.0 and not s["settings"]["study"]
    assert s["study"] is None
    assert all(s["timing"][k] > 0 for k in ("design_s", "simulation_s", "output_s", "total_s",
                                            "data_files_s"))
    assert s["timing"]["data_files_s"] < s["timing"]["output_s"]
    # One record everywhere: each run's own summary.json is the reproduce summary's entry.
    for name in RUN_NAMES:
        own = json.loads((quick_run / name / "summary.json").read_text())
        assert own == s["runs"][name], name
    of = run["metrics"]
    ds = xr.open_dataset(quick_run / "output-feedback" / "results.nc")
    X = ds["X"].values
    assert of["X_peak"] == pytest.approx(np.abs(X).max(), rel=1e-12)
    assert of["X_final"] == pytest.approx(abs(X[-1]), rel=1e-12)
    assert of["U_peak"] == pytest.approx(np.abs(ds["U"].values).max(), rel=1e-12)
    E = ds["energy"].values
    ph = of["physical"]
    assert ph["energy_ratio"] == pytest.approx(E[-1] / E[0], rel=1e-12)
    assert ph["disk_torque_peak_Nm"] == pytest.approx(np.abs(ds["disk_torque"].values).max())
    assert ds.attrs["rightmost_eigenvalue"] == run["design"]["spectrum"]["rightmost_eigenvalue"]
    # Provenance: the same scenario hash and code revision in the file and the summaries.
    assert ds.attrs["configuration_sha256"] == run["configuration_sha256"]
    assert ds.attrs["git_revision"] == run["git_revision"] == s["git_revision"]
    # The command line's words, or the API call (thermobeam.studies.reproduce.reproduce).
    assert ds.attrs["history"].startswith(ds.attrs["date_created"] + ": ")
    assert "reproduce" in ds.attrs["history"]
    # The observer error starts at the printed offsets: X_hat(0) - X(0) = 1.
    assert ds["X_err"].values[0] == pytest.approx(1.0)
    assert ds["d_err"].values[0] == pytest.approx([7400.0, 7400.0])
    ds.close()
    d0 = xr.open_dataset(quick_run / "output-feedback-d0" / "results.nc")
    assert np.all(d0["d"].values == 0.0)  # no disturbance in the plant
    d0.close()


def test_quick_reproduce_spectrum_is_the_operators(quick_run):
    """The summary's eigenvalues against freshly built operators (the open loop's against
    shift-invert ARPACK, a second method; eigvals alone agrees only to ~1e-8 there)."""
    s = json.loads((quick_run / "summary.json").read_text())
    spectra = {name: r["design"]["spectrum"] for name, r in s["runs"].items()}
    sc = reduced()
    plant = build_plant(sc, nx=128)
    keep = np.r_[0: plant.layout.d.start]
    ol = spectra["open-loop"]["rightmost_eigenvalue"]
    arpack = rightmost_eigenvalues(plant.A, 1, keep=keep, dense_limit=0).eigenvalues[0]
    assert ol == pytest.approx(arpack.real, abs=1e-9)
    assert ol == pytest.approx(np.linalg.eigvals(plant.A[np.ix_(keep, keep)]).real.max(),
                               abs=1e-7)
    assert ol == pytest.approx(BLADE_LAMBDA, abs=1e-3)
    des = design_loop(sc, "state-feedback", plant=plant)
    # The loop's rightmost (a high-frequency pair) is ill-conditioned: eigvals' estimate moves
    # by ~1e-6 under a permutation of the states, so it is refined by a second method,
    # shift-invert Arnoldi at the estimate
    A = des.operator[np.ix_(keep, keep)]
    lam = np.linalg.eigvals(A)
    estimate = lam[np.argmax(lam.real)]
    sf = float(scipy.sparse.linalg.eigs(A.astype(complex), k=1, sigma=estimate,
                                        return_eigenvectors=False)[0].real)
    assert sf == pytest.approx(estimate.real, abs=1e-5)
    of = spectra["output-feedback"]
    assert spectra["state-feedback"]["rightmost_eigenvalue"] == pytest.approx(sf, abs=1e-8)
    assert of["state_feedback_rightmost"] == pytest.approx(sf, abs=1e-8)
    assert of["rightmost_eigenvalue"] == pytest.approx(max(sf, of["observer_error_rightmost"]),
                                                       abs=1e-8)
    assert of["rightmost_eigenvalue"] < 0 and spectra["output-feedback-d0"] == of
    assert of["design_rate"] == max(of["controller_design_rate"], of["observer_design_rate"])


def test_time_below_and_bad_settings():
    t = np.linspace(0.0, 4.0, 5)
    assert time_below(t, np.array([5.0, 2.0, 0.5, 2.0, 0.1]), 1.0) == 4.0
    assert time_below(t, np.array([5.0, 2.0, 0.5, 0.2, 0.1]), 1.0) == 2.0
    assert time_below(t, np.array([5.0, 2.0, 0.5, 0.2, 3.0]), 1.0) is None
    assert time_below(t, np.full(5, 0.1), 1.0) == 0.0
    with pytest.raises(ParameterError, match="t_closed"):
        ReproduceSettings(t_closed=-1.0)


def test_cli_reproduce_reports_bad_input(tmp_path, capsys):
    rc = main(["reproduce", "--out", str(tmp_path / "x"), "--t-closed", "0", "--quiet"])
    assert rc == 2
    assert "--t-closed" in capsys.readouterr().err


def test_zero_observer_error_makes_output_feedback_the_state_feedback():
    """Study case 'observer_error_scale = 0': the observer starts on the true state, its error
    stays 0 (e' = A_o e), so U_of = F S_hat = F S and the run is the state-feedback run."""
    sc = replace(reduced(), simulation=replace(PAPER.simulation, nx=128))
    zero = _scaled_offsets(sc, 0.0)
    of = simulate_scenario(zero, "output-feedback", t_final=4.0, dt_out=0.05)
    sf = simulate_scenario(zero, "state-feedback", t_final=4.0, dt_out=0.05)
    assert np.abs(of.dataset["xi_err"].values).max() == 0.0
    # Equal in exact arithmetic; the two propagators (expm of the 2n and of the n operator)
    # differ by round-off, amplified ~1e4 by the transient (docs/numerics.md: 1e-4 relative
    # at t = 4 with the balanced expm, 1e-3 without).
    X_of, X_sf = of.dataset["X"].values, sf.dataset["X"].values
    assert np.abs(X_of - X_sf).max() < 1e-3 * np.abs(X_sf).max()


def test_study_rows_and_shared_designs():
    sc = replace(reduced(), simulation=replace(PAPER.simulation, nx=128))
    cases = [StudyCase("observer_error_scale", "1", sc, True),
             StudyCase("observer_error_scale", "2", _scaled_offsets(sc, 2.0)),
             StudyCase("L_z_margin", "2", replace(sc, design=replace(sc.design, L_z_margin=2.0)))]
    designs: dict = {}
    rows = run_study(sc, cases, t_final=4.0, dt_out=0.05, designs=designs)
    assert len(designs) == 2  # the two offset cases share one design
    assert [r.status for r in rows] == [OK] * 3
    assert rows[0].default and not rows[1].default
    # Linear in the initial error: doubling the offsets doubles the observer error, so the
    # error ratio is unchanged.
    r0, r1 = rows[0].metrics.observer, rows[1].metrics.observer
    assert r1.error_ratio == pytest.approx(r0.error_ratio, rel=1e-6)
    assert r1.error_initial == pytest.approx(2 * r0.error_initial, rel=1e-12)
    assert rows[2].spectrum.rightmost_eigenvalue < 0
    assert rows[0].spectrum is rows[1].spectrum  # the shared design's
    assert rows[2].to_dict()["metrics"]["X_peak"] == rows[2].metrics.X_peak


def test_d0_scenario_keeps_the_observer_offset():
    sc = d0_scenario(PAPER)
    ini = sc.initial_values()
    assert np.all(ini["d0"] == 0.0) and sc.initial.d_hat_offset == "S0"


def test_reproduce_keeps_a_blown_up_run(tmp_path):
    """The open loop grows like e^{7.2 t}: over 60 time units it passes the blow-up threshold
    (1e150) near t = 48. reproduce must save what was computed before reporting."""
    from thermobeam.errors import SimulationBlowUp

    with pytest.raises(SimulationBlowUp) as info:
        reproduce(reduced(), tmp_path, ReproduceSettings(t_open=60.0, t_closed=1.0, dt_out=0.05,
                                                         nx=128, study=False))
    ds = xr.open_dataset(tmp_path / "open-loop" / "results.nc")
    assert 40.0 < float(ds["t"].values[-1]) < 60.0
    ds.close()
    assert "error" in json.loads((tmp_path / "summary.json").read_text())
    run_summary = json.loads((tmp_path / "open-loop" / "summary.json").read_text())
    assert run_summary["error"] == str(info.value) and not run_summary["completed"]


def test_settings_cadence_must_divide_the_horizons():
    with pytest.raises(ParameterError, match="dt_out"):
        ReproduceSettings(t_open=3.0, dt_out=0.07)


#: Summary keys that are wall times: the only entries two runs of the same inputs may differ in.
WALL_TIMES = {"timing", "design_time_s", "simulation_time_s", "total_time_s"}


def _without_wall_times(obj):
    if isinstance(obj, dict):
        return {k: _without_wall_times(v) for k, v in obj.items() if k not in WALL_TIMES}
    if isinstance(obj, list):
        return [_without_wall_times(v) for v in obj]
    return obj


def test_two_reproduce_runs_of_the_same_inputs_give_identical_data(tmp_path):
    """Truth: a second run in a fresh interpreter (another hash seed, no cache shared with this
    process): every variable bit for bit, every attribute but the creation time and history,
    every summary but its wall times, the report but its timing line."""
    argv = ["reproduce", "--quick", "--no-figures", "--no-study", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    done = subprocess.run([sys.executable, "-c", "import sys; from thermobeam.cli import main; "
                           "sys.exit(main(sys.argv[1:]))", *argv, "--out", str(tmp_path / "b")],
                          env=env, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    a, b = tmp_path / "a", tmp_path / "b"
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert sum(f.name == "results.nc" for f in files) == len(RUN_NAMES)
    for f in files:
        if f.suffix == ".nc":
            with xr.open_dataset(a / f) as da, xr.open_dataset(b / f) as db:
                assert list(da.variables) == list(db.variables), f
                for name, var in da.variables.items():
                    other = db.variables[name]
                    assert var.dims == other.dims and var.attrs == other.attrs, (f, name)
                    assert var.dtype == other.dtype, (f, name)
                    assert np.array_equal(var.values, other.values, equal_nan=True), (f, name)
                times = set(TIME_ATTRIBUTES)
                assert times <= set(da.attrs) and da.attrs["date_created"] <= db.attrs[
                    "date_created"]
                assert ({k: v for k, v in da.attrs.items() if k not in times}
                        == {k: v for k, v in db.attrs.items() if k not in times}), f
        elif f.suffix == ".json":
            ja, jb = (json.loads((d / f).read_text()) for d in (a, b))
            assert _without_wall_times(ja) == _without_wall_times(jb), f
        else:  # report.md: the same text up to its timing line
            ta, tb = ((d / f).read_text().split("## Timing")[0] for d in (a, b))
            assert ta == tb, f
