"""The library behind ``thermobeam simulate`` (thermobeam.studies.simulation).

Truths: the command line's own run directory (``thermobeam simulate`` with the same settings,
compared variable by variable, bit for bit); the engines each scenario and request must pick
(docs/usage.md: the full plant for ``[model] kind = "timoshenko"``, the implemented loop for a
control period, sampled or noisy measurements or a delay, the ideal loop otherwise; the
documented default sampling period of noise alone); and errors that name the request's field
from Python and the flag from the command line.
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from thermobeam.cli import main
from thermobeam.errors import ParameterError
from thermobeam.runs.scenario import load_preset
from thermobeam.studies.simulation import (
    Engine,
    SimulationRequest,
    check_request,
    simulate_run,
)


@pytest.fixture(scope="module")
def small():
    return load_preset("paper").with_overrides({
        "simulation": {"nx": 24, "t_final": 0.5, "dt_out": 0.05, "method": "expm"},
        "design": {"kernel_nx": 48, "observer_nx": 12}})


def _same_data(a, b):
    with xr.open_dataset(a) as x, xr.open_dataset(b) as y:
        assert set(x.variables) == set(y.variables)
        for name in x.variables:
            assert np.array_equal(x[name].values, y[name].values), name


@pytest.mark.parametrize("request_, flags", [
    (SimulationRequest(loop="output-feedback", sample_period=0.05, noise_std=1e-3, seed=3),
     ["--loop", "output-feedback", "--sample-period", "0.05", "--noise-std", "0.001",
      "--seed", "3"]),
    (SimulationRequest(loop="state-feedback", control_period=0.05),
     ["--loop", "state-feedback", "--control-period", "0.05"]),
])
def test_a_run_from_python_is_the_command_lines_run(tmp_path, small, request_, flags):
    config = tmp_path / "small.toml"
    config.write_text('preset = "paper"\n[simulation]\nnx = 24\nt_final = 0.5\ndt_out = 0.05\n'
                      'method = "expm"\n[design]\nkernel_nx = 48\nobserver_nx = 12\n')
    outcome = simulate_run(small, SimulationRequest(**{**vars(request_), "figures": False}),
                           tmp_path / "api")
    assert main(["simulate", "--config", str(config), *flags, "--out", str(tmp_path / "cli"),
                 "--no-figures", "--quiet"]) == 0
    assert sorted(p.name for p in outcome.files) == ["results.nc", "summary.json"]
    _same_data(tmp_path / "api" / "results.nc", tmp_path / "cli" / "results.nc")
    assert outcome.summary.loop == request_.loop


def test_each_scenario_and_request_picks_its_engine(small):
    full = small.with_overrides({"model": {"kind": "timoshenko"}})
    assert check_request(small, SimulationRequest()).engine is Engine.IDEAL
    noisy = check_request(small, SimulationRequest(loop="output-feedback", noise_std=1e-3))
    assert noisy.engine is Engine.IMPLEMENTED
    # noise alone is on samples at the output cadence, or at the controller's clock
    assert noisy.implementation.measurement_period == small.simulation.dt_out
    assert noisy.implementation.control_period is None
    clocked = check_request(small, SimulationRequest(loop="output-feedback", noise_std=1e-3,
                                                     control_period=0.05)).implementation
    assert clocked.measurement_period == clocked.control_period == 0.05
    # no noise and no sampling: the ideal loop (as an Implementation reads zero noise)
    assert check_request(small, SimulationRequest(loop="output-feedback", noise_std=0.0)
                         ).engine is Engine.IDEAL
    assert check_request(small, SimulationRequest(loop="state-feedback", input_delay=0.01)
                         ).engine is Engine.IMPLEMENTED
    assert check_request(full, SimulationRequest(loop="state-feedback")
                         ).engine is Engine.FULL_PLANT
    digital = load_preset("real-blade")
    assert check_request(digital, SimulationRequest(loop="output-feedback")
                         ).engine is Engine.DIGITAL
    assert check_request(digital, SimulationRequest(loop="state-feedback")
                         ).engine is Engine.FULL_PLANT


@pytest.mark.parametrize("request_, field", [
    (SimulationRequest(loop="open", control_period=0.1), "control_period"),
    (SimulationRequest(loop="state-feedback", noise_std=1e-3), "noise_std"),
    (SimulationRequest(loop="open", sample_period=0.01, noise_std=1e-3),
     "sample_period/noise_std"),
    (SimulationRequest(loop="state-feedback", control_period=0.1, input_delay=0.01),
     "input_delay"),
    (SimulationRequest(loop="state-feedback", u_max=1.0), "u_max"),
    # no common step with dt_out fine enough for the exact propagator
    (SimulationRequest(loop="output-feedback", sample_period=0.03 * 2**0.5), "sample_period"),
    (SimulationRequest(loop="output-feedback", sample_period=0.0), "sample_period"),
])
def test_errors_name_the_requests_field_from_python_and_the_flag_from_the_cli(
        tmp_path, small, request_, field):
    with pytest.raises(ParameterError) as info:
        check_request(small, request_)
    assert info.value.parameter == field
    flags = {"control_period": "--control-period", "input_delay": "--input-delay",
             "u_max": "--u-max", "sample_period": "--sample-period",
             "noise_std": "--noise-std", "loop": "--loop"}
    with pytest.raises(ParameterError) as info:
        check_request(small, request_, names=flags)
    assert info.value.parameter == "/".join(flags[f] for f in field.split("/"))
    assert not (tmp_path / "out").exists()
