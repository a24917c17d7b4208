"""results.nc: CF/ACDD metadata on every variable, provenance, lossless compressed storage.

Independent truths: the CF rules themselves (every variable and coordinate has ``units`` and
``long_name``, units are ones udunits reads), SHA-256 of the stored text recomputed here, the
file read back with plain ``xarray.open_dataset`` against the run's in-memory dataset (bit for
bit), the estimate identity ``*_hat = * + *_err``, and the configuration loaded back through
the package's own TOML entry points (``with_overrides``, ``system_from_table``).
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import replace

import numpy as np
import pytest
import xarray as xr

from thermobeam.io.records import jsonable
from thermobeam.runs.provenance import CONVENTIONS, REFERENCES, scenario_configuration
from thermobeam.runs.results import COMPLEVEL, ESTIMATES, file_form, open_results, with_estimates
from thermobeam.runs.run import simulate_scenario
from thermobeam.runs.scenario import general_scenario, load_config, load_preset, system_from_table

# Units a CF reader (udunits) understands; the energies' unit E* I*/L* as a number of J, the
# power terms' as a number of W.
UNITS = re.compile(r"^(1|m|rad|rad/s|K|N m|[0-9.e+-]+ (J|W))$")
GLOBAL = ("Conventions", "title", "summary", "source", "references", "thermobeam_version",
          "git_revision", "git_status", "configuration_json", "configuration_sha256")
SYSTEM = """\
[system]
eps1 = 0.8
eps2 = 1.25
kappa0 = 0.4
q0 = 1.1
q1 = 0.9
c0 = 0.6
A = [[0, 1], [1, -0.5]]
B = [[0], [1]]
C = [[1, 0.5]]
p2 = [[0.7, -0.3]]
q = [[1, 0.5]]
Ad = [[0, "pi"], ["-pi", 0]]
c1 = "0.8 + 0.4*x"
D1 = ["0.2*x", -0.1]
f22 = "0.25*exp(-(x - y))"
[design]
kernel_nx = 48
observer_nx = 16
[simulation]
nx = 24
"""


@pytest.fixture(scope="module")
def blade_run():
    sc = load_preset("paper", design={"kernel_nx": 48, "observer_nx": 16},
                     simulation={"nx": 128})
    return simulate_scenario(sc, "output-feedback", t_final=0.5, dt_out=0.05)


@pytest.fixture(scope="module")
def general_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("general") / "mine.toml"
    path.write_text(SYSTEM)
    return simulate_scenario(load_config(path), "output-feedback", t_final=0.5, dt_out=0.05)


@pytest.fixture(params=["blade", "general"])
def run(request, blade_run, general_run):
    return {"blade": blade_run, "general": general_run}[request.param]


def test_every_variable_has_cf_units_and_a_long_name(run, tmp_path):
    run.save(tmp_path / "run")
    with open_results(tmp_path / "run" / "results.nc") as stored:
        for ds in (run.dataset, stored):
            for name, var in ds.variables.items():
                assert var.attrs.get("long_name"), name
                assert UNITS.match(var.attrs.get("units", "")), (name, var.attrs.get("units"))
    if run.scenario.blade is not None:
        energy = run.dataset["energy"].attrs
        assert energy["units"] == f"{energy['unit_J']!r} J"  # E* I*/L* = EI/L joules


def test_global_attributes_carry_the_conventions_and_provenance(run, tmp_path):
    attrs = run.dataset.attrs
    assert set(GLOBAL) <= set(attrs)
    assert attrs["Conventions"] == CONVENTIONS == "CF-1.10, ACDD-1.3"
    assert attrs["references"] == REFERENCES and "arXiv:2503.21281" in REFERENCES
    assert attrs["source"] == f"thermobeam {attrs['thermobeam_version']}"
    assert re.fullmatch(r"[0-9a-f]{40}|unknown", attrs["git_revision"])
    # The hash is of the stored text itself: a reader can check it.
    text = attrs["configuration_json"]
    assert hashlib.sha256(text.encode()).hexdigest() == attrs["configuration_sha256"]
    assert json.loads(text) == jsonable(scenario_configuration(run.scenario))
    assert run.summary.configuration_sha256 == attrs["configuration_sha256"]
    assert "implementation_json" not in attrs  # an ideal run
    # The file adds when and by what it was made; the in-memory dataset has no time in it.
    assert not {"date_created", "history"} & set(attrs)
    run.save(tmp_path / "run")
    with xr.open_dataset(tmp_path / "run" / "results.nc") as ds:
        created = ds.attrs["date_created"]
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", created)
        assert ds.attrs["history"].startswith(f"{created}: ")
        assert "Results.write" in ds.attrs["history"]  # the API call (no command line here)
        assert {k: ds.attrs[k] for k in GLOBAL} == {k: attrs[k] for k in GLOBAL}


def test_the_file_is_compressed_lossless_and_rebuilds_the_estimates(run, tmp_path):
    ds = run.dataset
    run.save(tmp_path / "run")
    path = tmp_path / "run" / "results.nc"
    with xr.open_dataset(path) as raw:
        hats = {f"{n}_hat" for n in ESTIMATES}
        assert hats <= set(ds) and not hats & set(raw.variables)
        assert raw.attrs["estimates_omitted"].split() == [f"{n}_hat" for n in ESTIMATES]
        for name, var in raw.variables.items():
            assert np.array_equal(var.values, ds[name].values), name  # lossless, bit for bit
            assert var.encoding["zlib"] and var.encoding["shuffle"], name
            assert var.encoding["complevel"] == COMPLEVEL, name
        assert raw["xi"].encoding["chunksizes"] == (ds.sizes["t"], ds.sizes["x"])  # whole rows
        assert raw["xi"].dims == ("t", "x")
    with open_results(path) as full:
        assert set(full.variables) == set(ds.variables)
        for n in ESTIMATES:
            got, want = full[f"{n}_hat"].values, ds[f"{n}_hat"].values
            if n == "eta":  # r0 (eta_g + e) in the run, eta + r0 e rebuilt: one rounding
                assert np.abs(got - want).max() <= 4e-16 * np.abs(want).max()
            else:
                assert np.array_equal(got, want), n
    # The run's own dataset is left as it was: all variables, no storage encoding.
    assert hats <= set(run.dataset) and not run.dataset["xi"].encoding


def test_file_form_leaves_a_dataset_without_estimates_alone():
    ds = xr.Dataset({"xi": (("t", "x"), np.ones((3, 2)), {"units": "1", "long_name": "xi"}),
                     "xi_hat": (("t", "x"), np.ones((3, 2)))})
    out = file_form(ds, created="2026-01-01T00:00:00Z")
    assert "xi_hat" in out and "estimates_omitted" not in out.attrs  # no xi_err: kept
    assert out.attrs["date_created"] == "2026-01-01T00:00:00Z"
    assert with_estimates(ds) is ds
    empty = xr.Dataset({"X": (("t",), np.zeros(0))})
    assert "chunksizes" not in file_form(empty)["X"].encoding  # HDF5 needs chunks > 0


def test_the_configuration_loads_back_as_the_same_blade_scenario():
    sc = load_preset("paper", scenario={"k1": 0.5}, choices={"I0_convention": "hamilton"},
                     initial={"xi0": "x*(1 - x)"}, design={"K": [[-1.5]]},
                     simulation={"nx": 64})
    config = scenario_configuration(sc)
    assert set(config) == {"name", "blade", "scenario", "choices", "initial", "design",
                           "simulation"}
    assert config["design"]["K"] == [[-1.5]] and config["choices"]["I0_convention"] == "hamilton"
    # Every section and key as a TOML file writes them (a file without a preset is the paper
    # preset plus its sections).
    again = replace(load_preset("paper").with_overrides(
        {k: v for k, v in config.items() if k != "name"}), name=config["name"])
    assert again == sc
    assert "K" not in scenario_configuration(load_preset("paper"))["design"]  # None: not set


def test_the_configuration_loads_back_as_the_same_general_system(general_run):
    sc = general_run.scenario
    config = scenario_configuration(sc)
    system = config["system"]
    assert system["c1"] == "0.8 + 0.4*x" and system["D1"] == ["0.2*x", -0.1]
    assert system["f22"] == "0.25*exp(-(x - y))" and system["c2"] == 0.0 and system["c0"] == 0.6
    rebuilt = general_scenario(system_from_table(system, config["name"]), config["name"],
                               **{k: config[k] for k in ("initial", "design", "simulation")})
    assert rebuilt.system.fingerprint() == sc.system.fingerprint()
    assert scenario_configuration(rebuilt) == config


def test_complex_poles_have_a_json_form():
    assert jsonable((complex(-1, 2), np.complex128(-1 - 2j))) == [
        {"real": -1.0, "imag": 2.0}, {"real": -1.0, "imag": -2.0}]
    assert jsonable(np.array([1 + 1j])) == [{"real": 1.0, "imag": 1.0}]


def test_summary_json_has_no_nan_or_infinity():
    # JSON has no NaN/inf (json.dumps would write the invalid token NaN): a rate that cannot be
    # fitted is stored as null.  Independent truth: the strict parser of the standard library.
    import json
    import math

    from thermobeam.io.records import jsonable

    data = {"X_rate_fit": math.nan, "peak": [1.0, math.inf], "z": complex(1.0, -math.inf)}
    text = json.dumps(jsonable(data), allow_nan=False)
    assert json.loads(text) == {"X_rate_fit": None, "peak": [1.0, None],
                                "z": {"real": 1.0, "imag": None}}
