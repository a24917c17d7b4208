"""End-to-end command line: files, contents, errors (each checked against what it must contain)."""

import json

import numpy as np
import pytest
import xarray as xr

from references import BLADE_LAMBDA
from thermobeam.cli import main
from thermobeam.runs.results import open_results

REQUIRED_SUMMARY = ("scenario", "loop", "completed", "error", "discretisation", "nx", "dt_out",
                    "t_final_requested", "time_method", "time_method_requested", "time_step",
                    "grid_warnings", "design", "metrics", "simulation_time_s",
                    "total_time_s")


def test_simulate_writes_results_summary_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["simulate", "--preset", "paper", "--loop", "open", "--t-final", "1", "--nx", "16",
               "--dt-out", "0.05", "--out", str(out), "--quiet"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(REQUIRED_SUMMARY) <= set(summary)
    m = summary["metrics"]
    assert summary["nx"] == 16 and summary["loop"] == "open" and m["X_initial"] == 2.0
    assert summary["time_method"] == summary["time_method_requested"] == "radau"
    # The open loop's rightmost eigenvalue (at nx 16: 1e-3) and growth.
    assert summary["design"]["spectrum"]["rightmost_eigenvalue"] == pytest.approx(BLADE_LAMBDA,
                                                                                  abs=1e-3)
    assert summary["design"]["controller"] is None and m["observer"] is None
    # What simulate prints: a digest of the summary under the same names.
    printed = json.loads(capsys.readouterr().out.split("\nwrote ")[0])
    assert printed["X_final"] == m["X_final"] and printed["time_method"] == "radau"
    assert printed["physical.energy_final"] == m["physical"]["energy_final"]
    ds = xr.open_dataset(out / "results.nc")
    for name, dims in (("xi", ("t", "x")), ("eta", ("t", "x")), ("u", ("t", "x")), ("X", ("t",)),
                       ("z", ("t",)), ("d", ("t", "m")), ("U", ("t",)), ("energy", ("t",))):
        assert ds[name].dims == dims, name
        assert "units" in ds[name].attrs
    assert ds.sizes["t"] == 21 and ds.sizes["x"] == 17
    assert ds.attrs["nx"] == 16
    assert json.loads(ds.attrs["open_choices_json"])["omega0"] == "euler-bernoulli"
    # eta in the file is the beam's eta = r0 eta_g: at t = 0 it is the printed 2 sin(2 pi x).
    x = ds["x"].values
    assert ds["eta"].values[0, 1:] == pytest.approx(2 * np.sin(2 * np.pi * x[1:]), abs=1e-12)
    # Every metric recomputed from the data file (the run's own truth).
    X = ds["X"].values
    assert m["X_final"] == pytest.approx(abs(X[-1]), rel=1e-12)
    assert m["X_peak"] == pytest.approx(np.abs(X).max(), rel=1e-12)
    assert m["t_final"] == ds.attrs["t_final"] == 1.0
    assert ds.attrs["time_method"] == summary["time_method"]
    assert m["physical"]["energy_final"] == pytest.approx(ds["energy"].values[-1], rel=1e-12)
    for png in ("xi_surface", "eta_surface", "u_surface", "X", "z", "U", "energy"):
        assert (out / f"{png}.png").stat().st_size > 10_000
    ds.close()


def test_params_and_spectrum(capsys):
    assert main(["params", "--preset", "paper"]) == 0
    text = capsys.readouterr().out
    assert "q1" in text and "17.0403" in text and "2959.71" in text and "rad/s" in text
    assert main(["spectrum", "--preset", "paper", "--nx", "16", "24", "--count", "2"]) == 0
    text = capsys.readouterr().out
    assert text.count(f"{BLADE_LAMBDA:+.6f}") == 2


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
    t_final = summary["metrics"]["t_final"]
    assert 40 < t_final < 48 and summary["t_final_requested"] == 120
    with xr.open_dataset(out / "results.nc") as ds:
        assert ds.sizes["t"] == int(t_final) + 1


def test_kernels_command_writes_kernels_and_residual_report(tmp_path, capsys):
    out = tmp_path / "kern"
    assert main(["kernels", "--preset", "paper", "--nx", "96", "--out", str(out)]) == 0
    report = json.loads((out / "kernels_report.json").read_text())
    assert report["final_change"] <= report["tol"] and report["kernel_nx"] == 96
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
    sp = s["design"]["spectrum"]
    assert s["loop"] == "state-feedback" and sp["design_rate"] == pytest.approx(-1.0)
    assert sp["controller_design_rate"] == sp["design_rate"] and sp["observer_design_rate"] is None
    assert isinstance(sp["rightmost_eigenvalue"], float) and sp["rightmost_eigenvalue"] < 0
    assert s["design"]["controller"]["kernel_nx"] == 48 and s["design"]["observer"] is None
    ds = xr.open_dataset(out / "results.nc")
    assert "beta" in ds and abs(ds["U"].values).max() > 0
    ds.close()


def test_simulate_with_sampled_noisy_measurement(tmp_path, capsys):
    """The CLI's measurement options reach the observer as an implementation: the summary
    records the sampling and the noise, and the same seed repeats the run while another seed
    changes it."""
    def run(seed, name):
        out = tmp_path / name
        rc = main(["simulate", "--preset", "paper", "--loop", "output-feedback", "--t-final",
                   "0.2", "--nx", "24", "--dt-out", "0.02", "--sample-period", "0.01",
                   "--noise-std", "1e-3", "0", "0", "--seed", str(seed), "--out", str(out),
                   "--quiet", "--no-figures"])
        assert rc == 0
        return json.loads((out / "summary.json").read_text()), open_results(out / "results.nc")

    s1, d1 = run(1, "a")
    err = capsys.readouterr().err
    assert "thermobeam: warning: an implemented loop is integrated exactly" in err
    _, d2 = run(1, "b")
    _, d3 = run(2, "c")
    imp = s1["implementation"]
    assert (imp["control_period"], imp["measurement_period"]) == (None, 0.01)
    assert (imp["noise_std"], imp["noise_seed"]) == ([1e-3, 0.0, 0.0], 1)
    assert imp["blew_up"] is False and imp["u_max"] is None
    # Held samples need the exponential with hold: the switch from the default is recorded.
    assert (s1["time_method"], s1["time_method_requested"]) == ("expm-zoh", "radau")
    assert d1.attrs["time_method_requested"] == "radau"
    assert np.array_equal(d1["X_hat"].values, d2["X_hat"].values)
    assert not np.array_equal(d1["xi_hat"].values, d3["xi_hat"].values)
    for d in (d1, d2, d3):
        d.close()


def test_measurement_options_need_output_feedback(tmp_path, capsys):
    rc = main(["simulate", "--preset", "paper", "--loop", "open", "--t-final", "0.1", "--nx",
               "16", "--noise-std", "0.1", "--out", str(tmp_path / "x"), "--quiet"])
    assert rc == 2
    assert ("parameter '--noise-std': feeds the observer: only with --loop output-feedback"
            in capsys.readouterr().err)


def test_figures_leave_pyplot_and_the_backend_alone(tmp_path):
    """Truth: a fresh interpreter with a backend of its own choosing (MPLBACKEND=svg): after
    thermobeam draws and writes figures, pyplot is still not imported and the backend is the
    user's, so plotting here changes nothing for a caller's own pyplot figures."""
    import os
    import subprocess
    import sys

    code = (
        "import sys, numpy as np, matplotlib\n"
        "from pathlib import Path\n"
        "from thermobeam.reports import plots\n"
        "out = Path(sys.argv[1])\n"
        "t = np.linspace(0, 1, 11); x = np.linspace(0, 1, 5)\n"
        "plots.lines(out / 'a.png', t, {'y': np.exp(-t)}, 'title', 'y')\n"
        "plots.surface(out / 'b.png', t, x, np.outer(t, x), 'title', 'z')\n"
        "plots.panels(out / 'c.png', [{'series': {'y': (t, t)}, 'ylabel': 'y'}], 's')\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
        "print(matplotlib.get_backend())\n")
    env = {**os.environ, "MPLBACKEND": "svg"}
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                          text=True, env=env, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "svg"
    for name in ("a", "b", "c"):
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
