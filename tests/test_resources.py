"""Memory guards (thermobeam._core.resources): the limit, the refusal, and the estimates against
tracemalloc.

Truths: /proc/meminfo read here independently; the peak of numpy's allocations measured by
tracemalloc while each builder runs (estimates must lie within a factor of 2 of it); a refused
request must leave the traced peak far below the estimate, i.e. be refused before any large
array exists.
"""

from __future__ import annotations

import gc
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import thermobeam as tb
from thermobeam._core import resources as R
from thermobeam.errors import ParameterError, ResourceError
from thermobeam.model.blade import Blade
from thermobeam.numerics.grid import _shared_mapped_points, make_grid
from thermobeam.numerics.simulate import expm_propagator, propagate, radau_propagator
from thermobeam.plant.physics import Reconstruction
from thermobeam.plant.semidiscrete import SemiDiscretePlant
from thermobeam.runs.run import design_loop, simulate_scenario

BLADE = Blade()


def traced_peak(f):
    """(result, peak bytes of traced allocations while f runs)."""
    gc.collect()
    tracemalloc.start()
    try:
        out = f()
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("text, expect", [("123", 123), ("2G", 2 * 2**30), ("1.5GiB", 3 * 2**29),
                                          ("512 MB", 512 * 2**20), ("4k", 4096),
                                          ("1e9", 10**9)])
def test_parse_bytes(text, expect):
    assert R.parse_bytes("key", text) == expect


@pytest.mark.parametrize("text", ["", "lots", "-1G", "2X", "0", "1.5.2G"])
def test_bad_memory_limit_names_the_variable(monkeypatch, text):
    monkeypatch.setenv(R.ENV_VAR, text if text else "  x")
    with pytest.raises(ParameterError) as info:
        R.available_memory_bytes()
    assert info.value.parameter == R.ENV_VAR


def test_limit_is_at_most_memavailable_and_the_variable_overrides(monkeypatch):
    monkeypatch.delenv(R.ENV_VAR, raising=False)
    meminfo = Path("/proc/meminfo")
    limit, source = R.memory_limit()
    if meminfo.exists():
        line = next(v for v in meminfo.read_text().splitlines() if v.startswith("MemAvailable"))
        avail = int(line.split()[1]) * 1024
        # MemAvailable moves while the test runs: allow 5 %.
        assert limit <= 1.05 * avail and source in ("MemAvailable", "cgroup limit")
    else:
        assert limit == R.FALLBACK_BYTES
    monkeypatch.setenv(R.ENV_VAR, "3M")
    assert R.memory_limit() == (3 * 2**20, R.ENV_VAR)


def test_refusal_message_names_what_estimate_limit_and_key(monkeypatch):
    monkeypatch.setenv(R.ENV_VAR, "1G")
    R.require_memory("a small thing", 2**29)  # fits: no error
    with pytest.raises(ResourceError) as info:
        R.require_memory("the big thing", 3 * 2**30, key="nx")
    msg = str(info.value)
    assert "the big thing" in msg and "3 GiB" in msg and "1 GiB" in msg and "'nx'" in msg
    assert "\n" not in msg and isinstance(info.value, MemoryError)
    assert info.value.estimate == 3 * 2**30 and info.value.limit == 2**30


def test_upwind_closed_loop_at_nx_20000_is_refused_before_allocating():
    # The dense state-feedback loop has 60003 states: S^2 alone is 29 GB; the refusal must come
    # before the plant, the kernels or any (N+1)^2 array (traced peak below 1 MB).
    sc = tb.load_preset("paper")

    def run():
        with pytest.raises(ResourceError) as info:
            simulate_scenario(sc, "state-feedback", nx=20000, discretisation="upwind",
                              t_final=1.0)
        return info.value

    exc, peak = traced_peak(run)
    assert "'nx'" in str(exc) and "state-feedback" in str(exc)
    assert exc.estimate > 8 * 60003**2 and peak < 2**20


def test_low_limit_refuses_a_dense_plant_before_assembly(monkeypatch):
    # Chebyshev nx = 200: the estimate is ~23 MB; with a 4 MiB limit nothing large is built.
    monkeypatch.setenv(R.ENV_VAR, "4M")
    g = make_grid("chebyshev", 200)  # the grid itself (~3 MB) fits

    def build():
        with pytest.raises(ResourceError, match="dense plant operator"):
            SemiDiscretePlant(BLADE.mixed_system(), g)

    _, peak = traced_peak(build)
    assert peak < 2**20


def test_low_limit_refuses_the_trajectory_buffer(monkeypatch):
    monkeypatch.setenv(R.ENV_VAR, "1M")
    with pytest.raises(ResourceError, match="trajectory"):
        propagate(-np.eye(200), np.zeros((200, 1)), np.ones(200), 10.0, 0.01)


def test_estimates_match_traced_peaks():
    """Each estimate within a factor of 2 of the traced peak of what it estimates."""
    sy = BLADE.mixed_system()
    N = 150
    g = make_grid("chebyshev", N)
    plant, peak = traced_peak(lambda: SemiDiscretePlant(sy, g))
    S = plant.layout.size
    checks = {"dense plant (Chebyshev)": (R.dense_plant_bytes(N, 1, 2), peak)}
    checks["radau propagator"] = (R.radau_propagator_bytes(S),
                                  traced_peak(lambda: radau_propagator(plant.A, 0.01))[1])
    checks["expm propagator"] = (R.expm_propagator_bytes(S),
                                 traced_peak(lambda: expm_propagator(plant.A, 0.01))[1])
    checks["reconstruction maps"] = (R.reconstruction_maps_bytes(N, S),
                                     traced_peak(lambda: Reconstruction(BLADE, plant))[1])
    Nu = 1200
    up, peak = traced_peak(lambda: SemiDiscretePlant(sy, make_grid("upwind", Nu)))
    Su = up.layout.size
    checks["sparse upwind plant"] = (R.sparse_plant_bytes(Nu, 1, 2, up.A_sparse.blocks), peak)
    rec = Reconstruction(BLADE, up)
    traj = np.random.default_rng(0).standard_normal((100, Su))
    checks["field-wise series"] = (R.reconstruction_series_bytes(Nu, 100, dense=False),
                                   traced_peak(lambda: rec.series(traj, None, np.zeros(100)))[1])
    small = SemiDiscretePlant(sy, make_grid("upwind", 300))
    checks["dense A of a sparse plant"] = (
        R.dense_from_sparse_bytes(small.layout.size, 301), traced_peak(lambda: small.A)[1])
    for name, (est, got) in checks.items():
        assert got / 2 <= est <= 2 * got, (name, est, got)


def test_closed_loop_estimate_matches_the_traced_design():
    # State feedback on Chebyshev nx = 96: dense plant, law (its (N+1)^3 quadrature tensors),
    # A + B F, spectrum and the radau propagator.  The controller kernels (on their own grid,
    # not part of the estimate) are solved first and reused from the cache.
    sc = tb.load_preset("paper").with_overrides(
        {"design": {"kernel_nx": 48}, "simulation": {"nx": 96, "discretisation": "chebyshev"}})
    cache: dict = {}
    design_loop(sc, "state-feedback", cache=cache)

    def design():
        # only the kernels reused: the law's quadrature tensors (the kernels' integrals, a
        # design part of their own, and the grid's mapped rules) are computed here, as in a
        # first design
        kernels = {k: v for k, v in cache.items() if k[0] == "kernels"}
        _shared_mapped_points.cache_clear()  # the grid's rules too, shared between grids
        d = design_loop(sc, "state-feedback", cache=kernels)
        d.rightmost_eigenvalue  # noqa: B018 - part of what the estimate covers
        return d.propagator(0.01, "radau")

    _, peak = traced_peak(design)
    est = R.closed_loop_bytes(96, 1, 2, "state-feedback", "radau", "chebyshev")
    assert peak / 2 <= est <= 2 * peak, (est, peak)


def test_a_memory_limit_that_overflows_float_is_a_named_error():
    from thermobeam._core.resources import parse_bytes
    from thermobeam.errors import ParameterError

    with pytest.raises(ParameterError, match="THERMOBEAM_MEMORY_LIMIT"):
        parse_bytes("THERMOBEAM_MEMORY_LIMIT", "1e400")
