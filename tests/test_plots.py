"""The 3-D surfaces of thermobeam.reports.plots draw one face per pair of neighbouring samples.

matplotlib's own striding (rcount/ccount below the data's size) leaves ragged faces at the
edges, whose unused vertices it keeps in an uninitialised array and projects: that made a
figure's drawing raise numpy's overflow warning at random (seen once in a full suite). The
truth here is the contract that prevents it, read from the calls plot_surface receives.

The line-plot panels are laid out on fixed margins (no layout engine); the truth for them is
the renderer's own extents of what is drawn (tick labels, axis labels, titles), which must lie
inside the figure without overlapping each other, for the widest labels a run can give.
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


def _extents(fig):
    """The drawn extents (display units) of each visible axes with its tick labels, axis
    labels, offset text and title, and of the figure's title."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    axes = [ax.get_tightbbox(renderer) for ax in fig.axes if ax.get_visible()]
    return axes, fig._suptitle.get_window_extent(renderer), fig.bbox


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


#: Panels with the widest labels a run can give: linear axes of order 1e5 (negative too),
#: of small values (1e-4) and of a large mean with a small variation (an offset), log axes
#: over 16+ decades, titles as long as reproduce's, two series (a legend), a dashed level.
T = np.linspace(0.0, 40.0, 2001)
KINDS = [
    {"series": {"a": (T, 2e5 * np.sin(T) * np.exp(-0.1 * T) - 0.2e5)}, "ylabel": "m",
     "title": "tip displacement X(t)"},
    {"series": {"a": (T, 1e14 * np.exp(-T)), "b": (T, 1e20 * np.exp(-2 * T))},
     "ylabel": "|X| (m)", "log": True, "title": "temperature change max_x |Delta T(x, t)|"},
    {"series": {"a": (T, -1.5e-4 * np.cos(T))}, "ylabel": "U_of (dimensionless)",
     "title": "U_of = J U_g (input of (st3))", "hlines": (1e-4,)},
    {"series": {"a": (T, 1234.5 + 1e-3 * np.sin(T))}, "ylabel": "rad/s",
     "title": "disk angular-velocity error Delta omega*"},
    {"series": {"a": (T, -3.5e5 * np.abs(np.sin(T)))}, "ylabel": "N m",
     "title": "root moment u1* = E I Phi_x(1) / L"},
    {"series": {"a": (T, 1e-8 + np.exp(-20 * T))}, "ylabel": "norm (dimensionless)",
     "log": True, "title": "d = 0: every part of the state decays"},
]
LONG_TITLE = "Fig. 9: total energy of the physical model (1 time unit = 0.338 ms)"


@pytest.mark.parametrize("rows, ncols", [
    ([0], None), ([3], None), ([0, 1], None), ([2, 3, 4], None), ([0, 1, 2, 3], 2),
    ([4, 5, 3], 2), ([1, 0, 5, 4, 2, 3], 3), ([3, 0, 1, 2, 4, 5], 1)])
def test_panels_on_fixed_margins_fit_the_figure_and_do_not_overlap(rows, ncols):
    fig = plots.panel_figure([KINDS[i] for i in rows], LONG_TITLE, ncols)
    axes, title, page = _extents(fig)
    assert len(axes) == len(rows)
    inside = [page.x0 <= b.x0 and b.x1 <= page.x1 and page.y0 <= b.y0 and b.y1 <= page.y1
              for b in (*axes, title)]
    assert all(inside), (inside, axes, title, page)
    for i, box in enumerate(axes):
        assert not _overlap(box, title), (i, box, title)
        for j, other in enumerate(axes[:i]):
            assert not _overlap(box, other), (i, j, box, other)
