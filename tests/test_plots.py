"""The 3-D surfaces of thermobeam.reports.plots draw one face per pair of neighbouring samples.

matplotlib's own striding (rcount/ccount below the data's size) leaves ragged faces at the
edges, whose unused vertices it keeps in an uninitialised array and projects: that made a
figure's drawing raise numpy's overflow warning at random (seen once in a full suite). The
truth here is the contract that prevents it, read from the calls plot_surface receives.
"""

from __future__ import annotations

import numpy as np
import pytest
from mpl_toolkits.mplot3d import Axes3D

from thermobeam.reports import plots


@pytest.fixture
def surface_calls(monkeypatch):
    calls = []
    original = Axes3D.plot_surface

    def record(self, X, Y, Z, *args, **kwargs):
        calls.append((np.shape(X), kwargs.get("rcount"), kwargs.get("ccount")))
        return original(self, X, Y, Z, *args, **kwargs)

    monkeypatch.setattr(Axes3D, "plot_surface", record)
    return calls


def test_kernel_surfaces_draw_every_sample_they_keep(tmp_path, surface_calls):
    x = np.linspace(0.0, 1.0, 101)  # 100 intervals: matplotlib's default stride 3 is ragged
    X, Y = np.meshgrid(x, x, indexing="ij")
    k = np.where(Y <= X, np.sin(X - Y), np.nan)
    files = plots.kernel_surfaces(tmp_path, x, {"k": k, "p": np.cos(X * Y)})
    assert [f.name for f in files] == ["kernel_k.png", "kernel_p.png"]
    assert len(surface_calls) == 2
    for shape, rcount, ccount in surface_calls:
        assert shape[0] <= 51 and shape[1] <= 51
        assert (rcount, ccount) == shape


def test_a_run_surface_draws_every_sample_it_keeps(tmp_path, surface_calls):
    t, x = np.linspace(0.0, 3.0, 301), np.linspace(0.0, 1.0, 161)
    plots.surface(tmp_path / "s.png", t, x, np.outer(np.exp(-t), np.sin(np.pi * x)), "u", "u")
    [(shape, rcount, ccount)] = surface_calls
    assert shape[0] <= 51 and shape[1] <= 51 and (rcount, ccount) == shape
