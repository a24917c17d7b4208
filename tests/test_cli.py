"""End-to-end command line: files, contents, errors (each checked against what it must contain)."""

import json

import numpy as np
import pytest
import xarray as xr

from thermobeam.cli import main

REQUIRED_SUMMARY = ("loop", "t_final", "nx", "discretisation", "X_initial", "X_final",
                    "max_abs_U", "energy_initial", "energy_final", "rightmost_eigenvalue")


def test_simulate_writes_results_summary_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["simulate", "--preset", "paper", "--loop", "open", "--t-final", "1", "--nx", "16",
               "--dt-out", "0.05", "--out", str(out), "--quiet"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert all(k in summary for k in REQUIRED_SUMMARY)
    assert summary["nx"] == 16 and summary["loop"] == "open" and summary["X_initial"] == 2.0
    # The open loop's rightmost eigenvalue (~7.2263, docs/convergence.md) and growth.
    assert summary["rightmost_eigenvalue"] == pytest.approx(7.2263, abs=1e-3)
    ds = xr.open_dataset(out / "results.nc")
    for name, dims in (("xi", ("t", "x")), ("eta", ("t", "x")), ("u", ("t", "x")), ("X", ("t",)),
                       ("z", ("t",)), ("d", ("t", "m")), ("U", ("t",)), ("energy", ("t",))):
        assert ds[name].dims == dims, name
        assert "units" in ds[name].attrs
    assert ds.sizes["t"] == 21 and ds.sizes["x"] == 17
    assert ds.attrs["nx"] == 16 and json.loads(ds.attrs["open_choices_json"])["omega0"] == "euler-bernoulli"
    # eta in the file is the beam's eta = r0 eta_g: at t = 0 it is the printed 2 sin(2 pi x).
    x = ds["x"].values
    assert ds["eta"].values[0, 1:] == pytest.approx(2 * np.sin(2 * np.pi * x[1:]), abs=1e-12)
    assert ds["X"].values[-1] == pytest.approx(summary["X_final"])
    for png in ("xi_surface", "eta_surface", "u_surface", "X", "z", "U", "energy"):
        assert (out / f"{png}.png").stat().st_size > 10_000
    ds.close()


def test_params_and_spectrum(capsys):
    assert main(["params", "--preset", "paper"]) == 0
    text = capsys.readouterr().out
    assert "q1" in text and "17.0403" in text and "2959.71" in text and "rad/s" in text
    assert main(["spectrum", "--preset", "paper", "--nx", "16", "24", "--count", "2"]) == 0
    text = capsys.readouterr().out
    assert text.count("+7.226288") == 2


def test_bad_input_is_one_clear_line(tmp_path, capsys):
    cfg = tmp_path / "typo.toml"
    cfg.write_text("[simulation]\nnx_points = 20\n")
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'nx_points' in [simulation]" in err and "Traceback" not in err
    assert main(["simulate", "--preset", "paper", "--nx", "2", "--out", str(tmp_path / "o")]) == 2
    assert "parameter '--nx'" in capsys.readouterr().err  # the flag the user wrote
    assert main(["simulate", "--preset", "papr", "--out", str(tmp_path / "o")]) == 2
    assert "did you mean 'paper'" in capsys.readouterr().err


@pytest.mark.parametrize("argv, flag", [
    (["simulate", "--t-final", "nan"], "--t-final"),
    (["simulate", "--t-final", "inf"], "--t-final"),
    (["simulate", "--dt-out", "0"], "--dt-out"),
    (["simulate", "--nx", "0"], "--nx"),
    (["simulate", "--sample-period", "-1"], "--sample-period"),
    (["simulate", "--noise-std", "nan"], "--noise-std"),
    (["simulate", "--seed", "-1"], "--seed"),
    (["spectrum", "--count", "0"], "--count"),
    (["reproduce", "--t-open", "inf"], "--t-open"),
])
def test_every_number_is_checked_before_any_work(tmp_path, capsys, argv, flag):
    out = [] if argv[0] == "spectrum" else ["--out", str(tmp_path / "o")]
    assert main([*argv, *out]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"thermobeam: error: argument {flag}:")
    assert "Traceback" not in err and not (tmp_path / "o").exists()


def test_blow_up_saves_the_partial_run(tmp_path, capsys):
    # e^{7.23 t} passes the blow-up threshold 1e150 near t = ln(1e150)/7.23 = 48 (minus the
    # log of the state's size): the run must stop with a clear error naming the time and the
    # state, and keep what it had computed.
    out = tmp_path / "blow"
    rc = main(["simulate", "--preset", "paper", "--t-final", "120", "--dt-out", "1", "--nx", "12",
               "--out", str(out), "--quiet", "--no-figures"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "blew up at t =" in err and "partial results" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is False and "blew up" in summary["error"]
    status = json.loads((out / "status.json").read_text())  # published marked incomplete
    assert status["complete"] is False and "blew up" in status["reason"]
    assert 40 < summary["t_final"] < 48
    assert xr.open_dataset(out / "results.nc").sizes["t"] == int(summary["t_final"]) + 1


def test_kernels_command_writes_kernels_and_residual_report(tmp_path, capsys):
    out = tmp_path / "kern"
    assert main(["kernels", "--preset", "paper", "--nx", "96", "--out", str(out)]) == 0
    report = json.loads((out / "kernels_report.json").read_text())
    assert report["converged"] and report["kernel_nx"] == 96
    # The definition-based residual (no kernel equation used) is small relative to beta.
    assert report["definition_residual_relative"] < 1e-5  # measured 1.7e-6 at nx = 96
    ds = xr.open_dataset(out / "kernels.nc")
    assert np.isnan(ds["k"].values[0, -1]) and np.isfinite(ds["k"].values[-1, 0])
    assert ds["gamma"].values[0, 0] == pytest.approx(-report["K"][0][0])  # gamma(0) = -K
    ds.close()
    for name in ("k", "l", "p"):
        assert (out / f"kernel_{name}.png").stat().st_size > 10_000


def test_state_feedback_run_reports_design_rate(tmp_path):
    out = tmp_path / "sf"
    cfg = tmp_path / "sf.toml"
    cfg.write_text("[design]\nkernel_nx = 48\n[simulation]\nnx = 96\n")
    assert main(["simulate", "--config", str(cfg), "--loop", "state-feedback", "--t-final", "2",
                 "--dt-out", "0.05", "--out", str(out), "--quiet", "--no-figures"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["loop"] == "state-feedback" and s["design_rate"] == pytest.approx(-1.0)
    assert isinstance(s["rightmost_eigenvalue"], float) and s["rightmost_eigenvalue"] < 0
    ds = xr.open_dataset(out / "results.nc")
    assert "beta" in ds and abs(ds["U"].values).max() > 0
    ds.close()


def test_simulate_with_sampled_noisy_measurement(tmp_path):
    """The CLI's measurement options reach the observer: the summary records the model, and
    the same seed repeats the run while another seed changes it."""
    def run(seed, name):
        out = tmp_path / name
        rc = main(["simulate", "--preset", "paper", "--loop", "output-feedback", "--t-final",
                   "0.2", "--nx", "24", "--dt-out", "0.02", "--sample-period", "0.01",
                   "--noise-std", "1e-3", "0", "0", "--seed", str(seed), "--out", str(out),
                   "--quiet", "--no-figures"])
        assert rc == 0
        return json.loads((out / "summary.json").read_text()), xr.open_dataset(out / "results.nc")

    s1, d1 = run(1, "a")
    s2, d2 = run(1, "b")
    _, d3 = run(2, "c")
    assert s1["measurement"] == {"model": "SampledMeasurement", "period": 0.01,
                                 "noise_std": [1e-3, 0.0, 0.0]}
    assert s1["time_method"] == "expm-zoh"  # held samples need the exponential with hold
    assert np.array_equal(d1["X_hat"].values, d2["X_hat"].values)
    assert not np.array_equal(d1["xi_hat"].values, d3["xi_hat"].values)
    for d in (d1, d2, d3):
        d.close()


def test_measurement_options_need_output_feedback(tmp_path, capsys):
    rc = main(["simulate", "--preset", "paper", "--loop", "open", "--t-final", "0.1", "--nx",
               "16", "--noise-std", "0.1", "--out", str(tmp_path / "x"), "--quiet"])
    assert rc == 2
    assert "--sample-period/--noise-std" in capsys.readouterr().err
