"""The atlas pipeline end to end on the generic test plant (small grids), and its contract:
the JSON keys of the issue per loop, margins that are consistent with the loop's own rate at
the reported value (a second evaluation, not the search's), and the report's table.

The paper's blade is the subject of ``thermobeam atlas --preset paper``
(docs/robustness.md); its numbers are too slow for the suite.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from thermobeam.examples.plants import generic_output_feedback_scenario
from thermobeam.robustness.loops import LinearLoop
from thermobeam.robustness.margins import period_implementation
from thermobeam.runs.run import build_plant, design_loop, state_feedback_design
from thermobeam.studies.atlas import AtlasSettings, run_atlas

KEYS = ("max_control_period", "input_delay_margin", "mismatch_margins", "saturation_amplitude",
        "nominal_rightmost_eigenvalue")


@pytest.fixture(scope="module")
def atlas(tmp_path_factory):
    sc = generic_output_feedback_scenario()
    settings = AtlasSettings(nx=(20, 24), designs=("state-feedback", "output-feedback",
                                                   "output-feedback-applied-predictor", "lqg"),
                             mismatch=("c0",), t_check=40.0)
    out = tmp_path_factory.mktemp("atlas") / "run"
    run_atlas(sc, out, settings)
    return sc, out, json.loads((out / "atlas.json").read_text())


def test_atlas_has_every_key_per_loop_and_a_report(atlas):
    _, out, a = atlas
    for name in ("state-feedback", "output-feedback", "output-feedback-applied-predictor",
                 "lqg"):
        e = a["loops"][name]
        for k in KEYS:
            assert k in e
    of = a["loops"]["output-feedback"]
    for k in ("max_measurement_period", "measurement_delay_margin"):
        assert k in of
    assert "c0" in of["mismatch_margins"] and len(of["mismatch_margins"]["c0"]) == 2
    mc = a["loops"]["state-feedback"]["monte_carlo"]
    assert mc["n"] == 20 and 0.0 <= mc["fraction_stable"] <= 1.0
    assert len(mc["samples"]["rates"]) == 20
    report = (out / "report.md").read_text()
    assert "| state-feedback |" in report and (out / "margins.png").stat().st_size > 0
    # The diagnostic of the plant: the generic plant's chain from its q1 (closed form).
    sc = atlas[0]
    (chain,) = a["diagnostic"]["slender"]["chains"]
    assert chain["gain"] == pytest.approx(abs(sc.system.q1))
    assert chain["abscissa"] == pytest.approx(
        np.log(abs(sc.system.q1)) / (sc.system.eps1 + sc.system.eps2))
    assert "## Can a delay-robust design exist?" in report and "chain transverse" in report


def test_reported_period_margin_separates_stable_from_unstable(atlas):
    """Recompute the state-feedback loop's rate at 0.9x and 1.1x the reported h*."""
    sc, _, a = atlas
    h = a["loops"]["state-feedback"]["max_control_period"]
    assert isinstance(h, float)
    d = state_feedback_design(design_loop(sc, "output-feedback", build_plant(sc, nx=24)))
    lp = LinearLoop.from_design(d)
    assert lp.rate(period_implementation("control", 0.9 * h)) < 0
    assert lp.rate(period_implementation("control", 1.1 * h)) > 0


def test_existing_atlas_is_not_overwritten(atlas, tmp_path):
    from thermobeam.errors import ParameterError

    sc, out, _ = atlas
    with pytest.raises(ParameterError, match="--out"):
        run_atlas(sc, out, AtlasSettings(nx=(20, 24), designs=("state-feedback",),
                                          mismatch=()))


def test_store_holds_the_margins_of_the_json(atlas):
    # Truth: atlas.json (written from the same Margin records by another path, to_json).
    import xarray as xr

    _, out, a = atlas
    ds = xr.open_zarr(out / "store.zarr").load()
    assert list(ds.grid.values) == [20, 24]
    for name, e in a["loops"].items():
        assert ds.nominal_rightmost_eigenvalue.sel(loop=name, grid=24).item() == \
            pytest.approx(e["nominal_rightmost_eigenvalue"], rel=1e-15)
        for key in ("max_control_period", "input_delay_margin"):
            v = e.get(key)
            if isinstance(v, float):
                assert ds[key].sel(loop=name, grid=24).item() == pytest.approx(v, rel=1e-15)
        for p, pair in e.get("mismatch_margins", {}).items():
            for s, v in zip((-1, 1), pair, strict=True):
                got = ds.mismatch_margin.sel(loop=name, grid=24, parameter=p, sign=s).item()
                assert (np.isnan(got) if not isinstance(v, float)
                        else got == pytest.approx(v, rel=1e-15))
    sf = a["loops"]["state-feedback"]["monte_carlo"]["samples"]
    assert np.allclose(ds.monte_carlo_rate.sel(loop="state-feedback").values, sf["rates"])


def test_atlas_on_a_dask_cluster_gives_the_margins_of_the_serial_run(atlas, tmp_path):
    # Truth: the serial run of the module's fixture (its tasks one after the other, in this
    # process); here a local cluster of two worker processes (one BLAS thread each, so the
    # last digits may differ) runs the state feedback's two grids.
    sc, _, a = atlas
    settings = AtlasSettings(nx=(20, 24), designs=("state-feedback",), mismatch=("c0",),
                             t_check=40.0)
    b = run_atlas(sc, tmp_path / "dask", settings, workers=2)
    assert b["workers"] == 2
    serial, dask = a["loops"]["state-feedback"], b["loops"]["state-feedback"]
    for key in ("nominal_rightmost_eigenvalue", "max_control_period", "input_delay_margin",
                "input_delay_margin_spectrum", "saturation_amplitude"):
        assert isinstance(serial[key], float)
        assert dask[key] == pytest.approx(serial[key], rel=1e-6), key
    for p, pair in serial["mismatch_margins"].items():  # a number or its bound (exact)
        for x, y in zip(pair, dask["mismatch_margins"][p], strict=True):
            assert y == (pytest.approx(x, rel=1e-6) if isinstance(x, float) else x)
    assert dask["cross_checks"].keys() == serial["cross_checks"].keys()


def test_one_pair_of_simulations_checks_both_input_delay_margins(atlas):
    # The two methods' margins (loop transfer; transport-line spectrum) agree, so one pair of
    # simulations at 0.8x the smaller and 1.25x the larger checks both.
    _, _, a = atlas
    e = a["loops"]["state-feedback"]
    pair = [e["input_delay_margin"], e["input_delay_margin_spectrum"]]
    assert max(pair) / min(pair) <= 1.05
    c, s = e["cross_checks"]["input_delay_margin"], e["cross_checks"][
        "input_delay_margin_spectrum"]
    assert s["shared_with"] == "input_delay_margin" and s["below"] == c["below"]
    assert c["below"] == pytest.approx(0.8 * min(pair)) and c["above"] == pytest.approx(
        1.25 * max(pair))
    assert c["passed"] and c["below_rate"] < 0 <= c["above_rate"]


def test_every_simulated_cross_check_of_the_fixture_passes(atlas):
    # Truth: simulations (thermobeam.robustness.loops.simulate_loop, not the spectra that found the
    # margins) decaying at 0.8x and not decaying at 1.25x each margin, over 40 time units.
    _, _, a = atlas
    simulated = 0
    for name, e in a["loops"].items():
        for key, c in e["cross_checks"].items():
            if "skipped" not in c:
                simulated += 1
                assert c["passed"], (name, key, c)
    assert simulated >= 8
