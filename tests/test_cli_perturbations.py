"""``thermobeam simulate`` with the implementation perturbations: a held command, delays, an
actuator limit (thermobeam.robustness.implemented through
thermobeam.robustness.loops.simulate_loop).

Each test names its independent truth: the rate of the one-period map of the sampled loop or
the rightmost root of the delay-line discretisation (:meth:`LinearLoop.rate`, spectra, not
the time stepping), the ideal run of ``simulate`` (another propagator), the unsaturated run,
the atlas's torque scaling, and for the bad inputs the flag the user wrote.

The plant grid is small (nx 24, kernels on 48, observer on 8: seconds per run).  On it the
paper's loops are unstable already without any perturbation (the rightmost root +2.135 is a
grid mode, docs/convergence.md), which suits these tests: a growing mode dominates the run
within its horizon, so that the fitted rate is the loop's rate (a decaying loop started from
the smooth initial data shows its slow smooth mode instead within a short run).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from plants import small_blade_config
from thermobeam.cli import main
from thermobeam.robustness.loops import Implementation, LinearLoop
from thermobeam.runs.results import open_results
from thermobeam.runs.run import design_loop
from thermobeam.runs.scenario import load_config


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    return small_blade_config(tmp_path_factory)


@pytest.fixture(scope="module")
def loops(config):
    """The two loops of the same scenario as the CLI designs them, built here from Python."""
    sc = load_config(config)
    return {loop: LinearLoop.from_design(design_loop(sc, loop))
            for loop in ("state-feedback", "output-feedback")}


def simulate(tmp_path, config, name, *flags):
    """Run ``simulate`` on the small scenario; (exit status, summary or None, out dir)."""
    out = tmp_path / name
    rc = main(["simulate", "--config", str(config), "--method", "expm", "--quiet",
               "--no-figures", "--out", str(out), *flags])
    summary = out / "summary.json"
    return rc, (json.loads(summary.read_text()) if summary.exists() else None), out


def test_control_period_rate_is_the_one_period_maps(tmp_path, config, loops):
    """Truth: log(rho)/h of the one-period map of the output-feedback loop with command and
    measurements on one clock, an eigenvalue computation; the CLI's rate is fitted to the
    simulated ||z||.  The hold moves the rate from +2.14 to +3.64: agreement within 0.5 %
    tells the two apart."""
    h = 1e-3
    rc, s, out = simulate(tmp_path, config, "of", "--loop", "output-feedback",
                          "--t-final", "20", "--dt-out", "0.05", "--control-period", str(h))
    assert rc == 0
    truth = loops["output-feedback"].rate(Implementation(control_period=h,
                                                         measurement_period=h))
    imp = s["implementation"]
    assert imp["rate_fit"] == pytest.approx(truth, rel=5e-3)
    assert abs(truth - loops["output-feedback"].rate()) > 1.0
    assert imp["loop_rate"] == pytest.approx(truth, rel=1e-9)
    assert (imp["control_period"], imp["measurement_period"], imp["step"]) == (h, h, h)
    assert imp["blew_up"] is False and imp["saturated_fraction"] == 0.0
    assert s["completed"] and s["time_method"] == "expm-zoh"
    # The same quantities under the same names as an ideal run, and the loop's own norm.
    with open_results(out / "results.nc") as ds:
        for name in ("X", "U", "xi", "xi_err", "X_hat", "energy", "loop_state_norm"):
            assert name in ds, name
        assert json.loads(ds.attrs["implementation_json"]) == imp
        assert ds.sizes["t"] == 401 and s["metrics"]["t_final"] == 20.0


def test_state_feedback_holds_its_command(tmp_path, config, loops):
    """Truth: the one-period map of the state feedback with its command held (the atlas's
    "control"), and the hold itself: with h = 5 dt_out the applied U(t) in results.nc is
    constant over each period (U at t_i is the input over the step ending there)."""
    h = 0.05
    rc, s, out = simulate(tmp_path, config, "sf", "--loop", "state-feedback", "--t-final",
                          "20", "--dt-out", "0.01", "--control-period", str(h))
    assert rc == 0
    truth = loops["state-feedback"].rate(Implementation(control_period=h))
    assert s["implementation"]["rate_fit"] == pytest.approx(truth, rel=5e-3)
    assert s["implementation"]["measurement_period"] is None
    with open_results(out / "results.nc") as ds:
        periods = ds["U"].values[1:].reshape(-1, 5)  # one row per period
    held = periods[:, :1]
    assert np.all(periods == held) and np.all(held[1:] != held[:-1])


def test_input_delay_rate_is_the_delay_lines(tmp_path, config, loops):
    """Truth: the rightmost root of the delay as a Chebyshev transport line (24 intervals),
    while the simulation reads the delayed command from its stored history (method of steps):
    two discretisations of the delay that share nothing but the loop's matrices."""
    tau = 0.01
    rc, s, _ = simulate(tmp_path, config, "delay", "--loop", "state-feedback", "--t-final",
                        "20", "--dt-out", "0.05", "--input-delay", str(tau))
    assert rc == 0
    truth = loops["state-feedback"].rate(Implementation(input_delay=tau))
    imp = s["implementation"]
    assert imp["rate_fit"] == pytest.approx(truth, rel=5e-3)
    assert abs(truth - loops["state-feedback"].rate()) > 0.2
    assert imp["input_delay"] == tau and imp["step"] == pytest.approx(tau / 20, rel=1e-12)
    assert s["time_method"] == "expm-delay"


def test_a_delay_that_does_not_divide_dt_out_keeps_the_output_grid(tmp_path, config):
    """Truth: the dt_out grid, 0, 0.1, ..., 2 (a lag of 0.06 does not divide 0.1: the
    simulation's blocks of a lag must still end at every output, or the states would be
    paired with wrong times; the run checks the pairing and fails otherwise)."""
    rc, s, out = simulate(tmp_path, config, "odd", "--loop", "state-feedback", "--t-final",
                          "2", "--dt-out", "0.1", "--input-delay", "0.06")
    assert rc == 0 and s["time_method"] == "expm-delay"
    with open_results(out / "results.nc") as r:
        assert np.allclose(r["t"].values, np.linspace(0.0, 2.0, 21), rtol=0, atol=1e-12)
        assert r["X"].shape[0] == r["U"].shape[0] == 21


def test_measurement_delay_rate_is_the_delay_lines(tmp_path, config, loops):
    """Truth: as above, the three measurement channels each a transport line."""
    tau = 0.01
    rc, s, _ = simulate(tmp_path, config, "mdelay", "--loop", "output-feedback",
                        "--t-final", "10", "--dt-out", "0.05", "--measurement-delay", str(tau))
    assert rc == 0
    truth = loops["output-feedback"].rate(Implementation(measurement_delay=tau))
    assert s["implementation"]["rate_fit"] == pytest.approx(truth, rel=1e-2)
    assert truth > loops["output-feedback"].rate() + 10


def test_no_perturbation_is_the_ideal_run(tmp_path, config):
    """Truth: the ideal ``simulate`` (thermobeam.numerics.simulate's exponential propagator on the
    designed operator).  ``--input-delay 0`` takes the implemented path with nothing to
    implement: the reconstructed fields, input, energies and observer errors are the ideal
    run's, to 1e-6 of each series' peak (measured: up to 1.3e-7, the two exponentials of
    this stiff, growing loop differing by round-off amplified ~1e4 times by t = 2; a wrong
    input or a mixed-up observer error would differ at order one)."""
    common = ("--loop", "output-feedback", "--t-final", "2", "--dt-out", "0.05")
    assert simulate(tmp_path, config, "ideal", *common)[0] == 0
    rc, s, _ = simulate(tmp_path, config, "zero", *common, "--input-delay", "0")
    assert rc == 0 and s["time_method"] == "expm" and s["implementation"]["step"] == 0.05
    with open_results(tmp_path / "ideal" / "results.nc") as a, \
            open_results(tmp_path / "zero" / "results.nc") as b:
        for name in ("X", "U", "xi", "eta", "u", "d", "xi_err", "X_hat", "energy"):
            x, y = a[name].values, b[name].values
            assert np.abs(x - y).max() <= 1e-6 * np.abs(x).max(), name


def test_u_max_limits_the_applied_input(tmp_path, config):
    """Truths: a limit far above the peak clips nothing, so the run is the unsaturated one bit
    for bit; a limit below it clips (saturated_fraction > 0) and |U| never exceeds it; the limit
    in N m of disk torque is the same run with u_max = 2 NM / (J* omega0*^2) (U = 2 tau_m)."""
    common = ("--loop", "state-feedback", "--t-final", "2", "--dt-out", "0.05",
              "--control-period", "0.01")
    rc, free, _ = simulate(tmp_path, config, "free", *common)
    assert rc == 0
    peak = free["metrics"]["U_peak"]
    rc, wide, _ = simulate(tmp_path, config, "wide", *common, "--u-max", repr(1e6 * peak))
    assert rc == 0 and wide["implementation"]["saturated_fraction"] == 0.0
    with open_results(tmp_path / "free" / "results.nc") as a, \
            open_results(tmp_path / "wide" / "results.nc") as b:
        for name in ("X", "U", "xi", "energy"):
            assert np.array_equal(a[name].values, b[name].values), name
    u_max = 0.1 * peak
    rc, tight, _ = simulate(tmp_path, config, "tight", *common, "--u-max", repr(u_max))
    assert rc == 0
    imp = tight["implementation"]
    assert 0 < imp["saturated_fraction"] < 1 and imp["u_max"] == u_max
    with open_results(tmp_path / "tight" / "results.nc") as ds:
        U = np.abs(ds["U"].values)
    assert U.max() == pytest.approx(u_max, rel=1e-12)
    sc = load_config(config)
    # (st3): U = 2 (tau_m + c omega_d) = J U_g with omega_d = 0, J* omega0^2 per unit of U
    torque = float(0.5 * u_max * sc.blade.params.J * sc.blade.omega0**2)
    assert imp["u_max_Nm"] == pytest.approx(torque, rel=1e-12)
    rc, nm, _ = simulate(tmp_path, config, "nm", *common, "--u-max-torque", repr(torque))
    assert rc == 0 and nm["implementation"]["u_max"] == pytest.approx(u_max, rel=1e-12)
    assert nm["implementation"]["saturated_fraction"] == imp["saturated_fraction"]


def test_blow_up_is_saved_marked_incomplete(tmp_path, config):
    """Truth: the ideal run's convention (a blow-up saves the part computed, marked
    incomplete, exit 2): the loop at h = 5e-3 grows at +10.7, past 1e150 before t = 40."""
    rc, s, out = simulate(tmp_path, config, "blow", "--loop", "output-feedback", "--t-final",
                          "40", "--dt-out", "0.1", "--control-period", "5e-3")
    assert rc == 2
    assert s["implementation"]["blew_up"] is True and s["completed"] is False
    assert "blew up" in s["error"] and s["metrics"]["t_final"] < 40
    assert json.loads((out / "status.json").read_text())["complete"] is False
    assert s["implementation"]["rate_fit"] > 5


@pytest.mark.parametrize("flags, flag", [
    (["--loop", "state-feedback", "--measurement-delay", "1e-3"], "--measurement-delay"),
    (["--loop", "state-feedback", "--u-max", "1"], "--u-max"),
    (["--loop", "state-feedback", "--u-max-torque", "1e5"], "--u-max-torque"),
    (["--loop", "state-feedback", "--u-max", "1", "--u-max-torque", "1", "--control-period",
      "1e-3"], "--u-max-torque"),
    (["--loop", "state-feedback", "--control-period", "1e-3", "--input-delay", "1e-3"],
     "--input-delay"),
    (["--loop", "output-feedback", "--control-period", "1e-3", "--measurement-delay", "1e-3"],
     "--measurement-delay"),
    (["--loop", "output-feedback", "--sample-period", "1e-3", "--input-delay", "1e-3"],
     "--input-delay"),
    (["--loop", "output-feedback", "--noise-std", "0.1", "--input-delay", "1e-3"],
     "--input-delay"),
    (["--loop", "output-feedback", "--sample-period", "2e-3", "--control-period", "1e-3"],
     "--sample-period"),
    (["--loop", "state-feedback", "--noise-std", "0.1", "--control-period", "1e-3"],
     "--noise-std"),
    (["--loop", "open", "--control-period", "1e-3"], "--control-period"),
    (["--loop", "state-feedback", "--control-period", "4.86e-4", "--dt-out", "0.01"],
     "--control-period"),
    (["--loop", "state-feedback", "--control-period", "1e-7", "--t-final", "10"],
     "--control-period"),
    (["--loop", "state-feedback", "--input-delay", "1e-9"], "--input-delay"),
])
def test_a_combination_the_model_does_not_cover_is_refused(tmp_path, config, patch_everywhere,
                                                            capsys, flags, flag):
    """Truth: the flag the user wrote, named in one line, exit 2, before any design (the
    design would raise here) and with nothing written."""
    import thermobeam.robustness.implemented
    import thermobeam.runs.run

    def no_design(*args, **kwargs):
        raise AssertionError("designed before the flags were checked")

    patch_everywhere(thermobeam.robustness.implemented, "design_loop", no_design)
    patch_everywhere(thermobeam.runs.run, "design_loop", no_design)
    rc, _, out = simulate(tmp_path, config, "o", *flags)
    err = capsys.readouterr().err
    assert rc == 2, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("thermobeam: error: parameter") and f"'{flag}'" in last, last
    assert "Traceback" not in err and not out.exists()


@pytest.mark.parametrize("flags, flag", [
    (["--control-period", "-1"], "--control-period"),
    (["--control-period", "0"], "--control-period"),
    (["--input-delay", "-1e-3"], "--input-delay"),
    (["--measurement-delay", "nan"], "--measurement-delay"),
    (["--u-max", "0"], "--u-max"),
    (["--u-max-torque", "-5"], "--u-max-torque"),
])
def test_negative_values_are_refused(tmp_path, config, capsys, flags, flag):
    rc, _, out = simulate(tmp_path, config, "o", "--loop", "output-feedback", *flags)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert err.startswith(f"thermobeam: error: argument {flag}:") and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("key, impl", [
    ("control_period", Implementation(control_period=1e300)),
    ("input_delay", Implementation(input_delay=1e300)),
    ("measurement_delay", Implementation(measurement_delay=2.0)),
])
def test_periods_and_delays_beyond_t_final_are_refused_before_any_work(key, impl):
    # Before: an extreme period reached the step arithmetic as a ZeroDivisionError.
    from thermobeam.errors import ParameterError
    from thermobeam.robustness.implemented import check_implemented
    from thermobeam.runs.scenario import load_preset

    sc = load_preset("paper", simulation={"t_final": 1.0})
    with pytest.raises(ParameterError, match="must not exceed t_final") as info:
        check_implemented(sc, "output-feedback", impl)
    assert info.value.parameter == key


def test_noisy_samples_run_with_a_held_command(tmp_path, config):
    """Truth: the same run without noise (noise 0 is that run, bit for bit; noise changes the
    trajectory but not the loop's rate, a property of the noise-free loop), and the noise
    record in the summary.  (With a limit the command may sit at it throughout, and the plant
    not see the noise: no limit here.)"""
    flags = ("--loop", "output-feedback", "--control-period", "0.05", "--t-final", "2")
    rc0, clean, out0 = simulate(tmp_path, config, "clean", *flags)
    rcz, zero, outz = simulate(tmp_path, config, "zero", *flags, "--noise-std", "0")
    rcn, noisy, outn = simulate(tmp_path, config, "noisy", *flags, "--noise-std", "1e-3",
                                "--seed", "7")
    rcs, same, outs = simulate(tmp_path, config, "same", *flags, "--noise-std", "1e-3",
                               "--seed", "7", "--sample-period", "0.05")
    assert (rc0, rcz, rcn, rcs) == (0, 0, 0, 0)
    X = {name: open_results(out / "results.nc")["X"].values
         for name, out in (("clean", out0), ("zero", outz), ("noisy", outn), ("same", outs))}
    assert np.array_equal(X["clean"], X["zero"]) and np.array_equal(X["noisy"], X["same"])
    assert not np.array_equal(X["clean"], X["noisy"])
    imp = noisy["implementation"]
    assert imp["noise_std"] == 1e-3 and imp["noise_seed"] == 7
    assert clean["implementation"]["noise_std"] == zero["implementation"]["noise_std"] == 0.0
    assert same["implementation"] == imp
    assert imp["loop_rate"] == clean["implementation"]["loop_rate"]
