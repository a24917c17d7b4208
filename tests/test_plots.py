"""The 3-D surfaces of thermobeam.reports.plots draw one face per pair of neighbouring samples.

matplotlib's own striding (rcount/ccount below the data's size) leaves ragged faces at the
edges, whose unused vertices it keeps in an uninitialised array and projects: that made a
figure's drawing raise numpy's overflow warning at random (seen once in a full suite). The
truth here is the contract that prevents it, read from the calls plot_surface receives.

The line-plot panels are laid out on fixed margins (no layout engine); the truth for them is
the renderer's own extents of what is drawn (tick labels, axis labels, titles), which must lie
inside the figure without overlapping each other, for the widest labels reproduce draws.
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


@pytest.mark.parametrize("n, ncols", [(1, None), (2, None), (3, None), (4, 2), (3, 2)])
def test_panels_on_fixed_margins_fit_the_figure_and_do_not_overlap(n, ncols):
    # the widest labels reproduce draws: log axes over 16+ decades (10^-16 ...), linear ones
    # with an offset exponent (1e15) and negative 5-character ticks, two-line-free titles
    t = np.linspace(0.0, 40.0, 2001)
    kinds = [
        {"series": {"a": (t, -1.4e14 * np.sin(t) * np.exp(-0.3 * t))}, "ylabel": "N m",
         "title": "root moment u1* = E I Phi_x(1) / L"},
        {"series": {"a": (t, 1e14 * np.exp(-t)), "b": (t, 1e20 * np.exp(-2 * t))},
         "ylabel": "|X| (m)", "log": True, "title": "temperature change max_x |Delta T(x, t)|"},
        {"series": {"a": (t, -0.35 * np.cos(t))}, "ylabel": "U_of (dimensionless)",
         "title": "U_of = J U_g (input of (st3))", "hlines": (0.1,)},
        {"series": {"a": (t, 1e-8 + np.exp(-t))}, "ylabel": "norm (dimensionless)",
         "log": True, "title": "d = 0: every part of the state decays"},
    ]
    fig = plots.panel_figure(kinds[:n], "Fig. 7: output-feedback input and disk error "
                             "(1 time unit = 0.338 ms)", ncols)
    axes, title, page = _extents(fig)
    assert len(axes) == n
    for i, box in enumerate(axes):
        assert page.x0 <= box.x0 and box.x1 <= page.x1, (i, box, page)
        assert page.y0 <= box.y0 and box.y1 <= page.y1, (i, box, page)
        assert not _overlap(box, title), (i, box, title)
        for j, other in enumerate(axes[:i]):
            assert not _overlap(box, other), (i, j, box, other)
