"""Figures of a run (matplotlib, imported lazily: nothing in the core needs it).

Every figure is a :class:`matplotlib.figure.Figure` with its own Agg canvas
(``FigureCanvasAgg``): pyplot and its global state (the backend, the current figure, the
figure manager) are never touched, so plotting here changes nothing for a caller who uses
pyplot, and needs no display.

3-D surfaces of xi, eta, u over (x, t) and line plots of X, z, U and the energy.  Series that
span many orders of magnitude (the open loop grows like e^{7t}) are drawn on a log axis of
their absolute value, and such surfaces as asinh(value) (labelled so on the axis), with the
peak printed in the title.  Every figure is written atomically (a complete PNG or none).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from thermobeam.io.output import atomic_savefig
from thermobeam.runs.metrics import state_norm
from thermobeam.runs.study import OK

if TYPE_CHECKING:  # matplotlib is imported only to draw
    from matplotlib.figure import Figure


def _figure(**kwargs):
    """A new figure drawn on its own Agg canvas (``kwargs`` go to ``Figure``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def _subsample(t: np.ndarray, max_points: int = 160) -> np.ndarray:
    step = max(1, int(np.ceil(t.size / max_points)))
    idx = np.arange(0, t.size, step)
    if idx[-1] != t.size - 1:
        idx = np.append(idx, t.size - 1)
    return idx


def surface(path: Path, t: np.ndarray, x: np.ndarray, Z: np.ndarray, title: str,
            zlabel: str) -> Path:
    """A 3-D surface of ``Z(t, x)`` saved to ``path``.

    Drawn on at most 51 x 51 samples (one face per pair of neighbours: matplotlib's own
    striding leaves ragged faces at the edges, whose unused vertices it keeps uninitialised
    and projects); a field growing by many decades is drawn as asinh(Z).

    Parameters
    ----------
    path : Path
        The image file written (PNG), atomically.
    t : numpy.ndarray
        The output times (K,).
    x : numpy.ndarray
        The nodes (N+1,).
    Z : numpy.ndarray
        The field (K, N+1).
    title : str
        The figure's title (the peak |Z| is appended).
    zlabel : str
        The label of the z axis.

    Returns
    -------
    Path
        ``path``.
    """
    idx, ix = _subsample(t, 50), _subsample(x, 50)
    T, Xg = np.meshgrid(t[idx], x[ix], indexing="ij")
    Zs = Z[np.ix_(idx, ix)]
    peak = np.abs(Zs).max()
    early = np.abs(Zs[: max(2, len(idx) // 10)]).max()
    # A field growing by many decades (the open loop) would show only its last instants:
    # draw asinh(Z), linear near 0 and logarithmic for large |Z|, and say so on the axis.
    squash = peak > 1e4 * max(early, 1e-300)
    if squash:
        Zs = np.arcsinh(Zs)
        zlabel = f"asinh({zlabel})"
    fig = _figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(Xg, T, Zs, cmap="viridis", linewidth=0, antialiased=True,
                    rcount=len(idx), ccount=len(ix))
    ax.set_xlabel("x")
    ax.set_ylabel("t")
    ax.set_zlabel(zlabel)
    ax.set_title(f"{title}  (max |.| = {np.abs(Z).max():.3g})")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    return path


def lines(path: Path, t: np.ndarray, series: dict[str, np.ndarray], title: str, ylabel: str,
          log_if_spread: bool = True) -> Path:
    """Line plot of several series; log scale of |.| when they span > 4 decades.

    Parameters
    ----------
    path : Path
        The image file written (PNG), atomically.
    t : numpy.ndarray
        The output times (K,).
    series : dict of str to numpy.ndarray
        The series (K,) by legend label.
    title : str
        The figure's title.
    ylabel : str
        The label of the y axis.
    log_if_spread : bool
        Whether a spread above 4 decades switches to a log axis of |.| (False: always
        linear).

    Returns
    -------
    Path
        ``path``.
    """
    fig = _figure(figsize=(7, 4))
    ax = fig.subplots()
    values = np.concatenate([np.abs(np.ravel(v)) for v in series.values()])
    positive = values[values > 0]
    use_log = (log_if_spread and positive.size > 0
               and positive.max() / max(positive.min(), 1e-300) > 1e4)
    for label, y in series.items():
        ax.plot(t, np.abs(y) if use_log else y, label=f"|{label}|" if use_log else label)
    if use_log:
        ax.set_yscale("log")
        # matplotlib's log locator fails on ~300 decades: show the top 250 (a run that
        # grows like e^{7t} spans that by t ~ 80)
        ax.set_ylim(bottom=max(ax.get_ylim()[0], positive.max() * 1e-250))
    ax.set_xlabel("t (dimensionless, t* omega0*)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    return path


def plot_results(results, out_dir: str | Path) -> list[Path]:
    """The standard figures of a run, written to ``out_dir``.

    Parameters
    ----------
    results : Results
        The run (its dataset, scenario name and loop).
    out_dir : str or Path
        The directory the figures are written to.

    Returns
    -------
    list of Path
        The files written: surfaces of xi, eta, u, line plots of X, z, U and, for the blade,
        the energy.
    """
    out = Path(out_dir)
    ds = results.dataset
    t, x = ds["t"].values, ds["x"].values
    tag = f"{results.scenario.name}, {results.loop} loop"
    written = [
        surface(out / "xi_surface.png", t, x, ds["xi"].values, f"xi(x,t) [{tag}]", "xi"),
        surface(out / "eta_surface.png", t, x, ds["eta"].values, f"eta(x,t) [{tag}]", "eta"),
        surface(out / "u_surface.png", t, x, ds["u"].values, f"u(x,t) = Delta T [{tag}]", "u"),
    ]
    X = ds["X"].values
    Xs = {"X": X} if X.ndim == 1 else {f"X[{i}]": X[:, i] for i in range(X.shape[1])}
    written.append(lines(out / "X.png", t, Xs, f"distal ODE state X(t) [{tag}]", "X"))
    written.append(lines(out / "z.png", t, {"z": ds["z"].values}, f"z(t) [{tag}]", "z"))
    written.append(lines(out / "U.png", t, {"U_g": ds["U"].values}, f"input U(t) [{tag}]", "U",
                         log_if_spread=False))
    if "energy" in ds:
        names = [n for n in ("energy", "E_bending", "E_shear", "E_kinetic", "E_rotary",
                             "E_disk") if n in ds]
        written.append(lines(out / "energy.png", t, {n: ds[n].values for n in names},
                             f"energy of the physical model [{tag}]",
                             "energy (units of E* I*/L*)"))
    return written


def kernel_surfaces(out_dir: str | Path, x: np.ndarray,
                    kernels: dict[str, np.ndarray]) -> list[Path]:
    """Surfaces of kernels on (x, y) (NaN where a kernel is not defined), drawn on at most
    51 x 51 nodes, one face per pair of neighbours (as :func:`surface`).

    Parameters
    ----------
    out_dir : str or Path
        The directory the figures are written to (``kernel_<name>.png``).
    x : numpy.ndarray
        The nodes (N+1,), used for both x and y.
    kernels : dict of str to numpy.ndarray
        The kernels' values (N+1, N+1) on the nodes, by name.

    Returns
    -------
    list of Path
        The files written, one per kernel.
    """
    out = Path(out_dir)
    written = []
    ix = _subsample(x, 50)
    X, Y = np.meshgrid(x[ix], x[ix], indexing="ij")
    for name, Z in kernels.items():
        fig = _figure(figsize=(6.5, 5))
        ax = fig.add_subplot(projection="3d")
        ax.plot_surface(X, Y, np.ma.masked_invalid(Z[np.ix_(ix, ix)]), cmap="viridis",
                        linewidth=0, rcount=len(ix), ccount=len(ix))
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel(name)
        ax.set_title(f"{name}(x, y)  (max |.| = {np.nanmax(np.abs(Z)):.3g})")
        fig.tight_layout()
        path = out / f"kernel_{name}.png"
        atomic_savefig(fig, path, dpi=110)
        written.append(path)
    return written


# --- The figures of Sec. VI (thermobeam reproduce) -------------------------------------------

def _squash(Z: np.ndarray, label: str) -> tuple[np.ndarray, str]:
    """asinh(Z) for a field spanning many decades (labelled), else Z."""
    peak = np.abs(Z).max()
    early = np.abs(Z[: max(2, Z.shape[0] // 10)]).max()
    if peak > 1e4 * max(early, 1e-300):
        return np.arcsinh(Z), f"asinh({label})"
    return Z, label


def surfaces(path: Path, panels: list[tuple[np.ndarray, np.ndarray, np.ndarray, str, str]],
             suptitle: str, max_t: int = 120, max_x: int = 60) -> Path:
    """Side-by-side 3-D surfaces; each panel is ``(t, x, Z(t, x), title, zlabel)``.

    The surfaces are drawn on at most ``max_t`` x ``max_x`` samples (the data file keeps all).

    Parameters
    ----------
    path : Path
        The image file written (PNG), atomically.
    panels : list of tuple
        One ``(t, x, Z, title, zlabel)`` per panel, Z of shape (t.size, x.size).
    suptitle : str
        The figure's title.
    max_t : int
        Most time samples drawn per panel.
    max_x : int
        Most x samples drawn per panel.

    Returns
    -------
    Path
        ``path``.
    """
    fig = _figure(figsize=(6.2 * len(panels), 4.8))
    for i, (t, x, Z, title, zlabel) in enumerate(panels):
        it = _subsample(t, max_t)
        ix = _subsample(x, max_x)
        T, Xg = np.meshgrid(t[it], x[ix], indexing="ij")
        Zs, zl = _squash(Z[np.ix_(it, ix)], zlabel)
        ax = fig.add_subplot(1, len(panels), i + 1, projection="3d")
        ax.plot_surface(Xg, T, Zs, cmap="viridis", linewidth=0, antialiased=False,
                        rcount=len(it), ccount=len(ix))
        ax.set_xlabel("x")
        ax.set_ylabel("t")
        ax.set_zlabel(zl)
        ax.set_title(f"{title}\nmax |.| = {np.abs(Z).max():.3g}", fontsize=10)
    fig.suptitle(suptitle)
    # Fixed margins: tight_layout on 3-D axes costs more than drawing them.
    fig.subplots_adjust(left=0.02, right=0.95, bottom=0.05, top=0.85, wspace=0.1)
    atomic_savefig(fig, path, dpi=100)
    return path


#: Margins of :func:`panel_figure` (inches): left of the first column (its tick labels and
#: axis label), right, bottom (tick labels and x label), top (the figure's and the axes'
#: titles), and the gaps between columns (the next column's y labels) and between rows.  They
#: hold because a linear axis writes its ticks in full only when the largest is of magnitude
#: 0.01 to 9999, otherwise with the power in the axis's offset text (:data:`PANEL_SCILIMITS`).
PANEL_LEFT_IN, PANEL_RIGHT_IN, PANEL_BOTTOM_IN, PANEL_TOP_IN = 0.9, 0.2, 0.6, 0.75
PANEL_WGAP_IN, PANEL_HGAP_IN = 1.0, 1.0
#: ``scilimits`` of a linear y axis of :func:`panel_figure` (matplotlib's ScalarFormatter).
PANEL_SCILIMITS = (-3, 4)
#: The figure's title: its top below the figure's top edge, and its smallest margin to either
#: side (inches); a longer title is drawn smaller.
SUPTITLE_TOP_IN, SUPTITLE_SIDE_IN = 0.08, 0.1


def panels(path: Path, rows: list[dict], suptitle: str, ncols: int | None = None) -> Path:
    """:func:`panel_figure` saved to ``path`` (PNG, atomically).

    Parameters
    ----------
    path : Path
        The image file written.
    rows : list of dict
        The panels (:func:`panel_figure`).
    suptitle : str
        The figure's title.
    ncols : int, optional
        Panels per row of the figure; default all in one row.

    Returns
    -------
    Path
        ``path``.
    """
    atomic_savefig(panel_figure(rows, suptitle, ncols), path, dpi=100)
    return path


def panel_figure(rows: list[dict], suptitle: str, ncols: int | None = None) -> Figure:
    """Line-plot panels, one per row of ``rows`` (``log``: a semilog plot of |y|), on fixed
    margins (:data:`PANEL_LEFT_IN` and the others).

    Parameters
    ----------
    rows : list of dict
        One per panel: ``series`` (``{label: (t, y)}``) and ``ylabel`` required; ``title``,
        ``log``, ``xlabel`` and ``hlines`` (levels drawn as dashed lines) optional.
    suptitle : str
        The figure's title, one line (drawn smaller if too long for the figure).
    ncols : int, optional
        Panels per row of the figure; default all in one row.

    Returns
    -------
    matplotlib.figure.Figure
        The figure, on its own Agg canvas.
    """
    ncols = ncols or len(rows)
    nrows = int(np.ceil(len(rows) / ncols))
    width, height = 5.6 * ncols, 3.8 * nrows
    fig = _figure(figsize=(width, height))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    # Fixed margins in inches: a layout engine measures every tick label's extent before the
    # draw measures it again.
    axes_w = (width - PANEL_LEFT_IN - PANEL_RIGHT_IN - (ncols - 1) * PANEL_WGAP_IN) / ncols
    axes_h = (height - PANEL_TOP_IN - PANEL_BOTTOM_IN - (nrows - 1) * PANEL_HGAP_IN) / nrows
    fig.subplots_adjust(left=PANEL_LEFT_IN / width, right=1 - PANEL_RIGHT_IN / width,
                        bottom=PANEL_BOTTOM_IN / height, top=1 - PANEL_TOP_IN / height,
                        wspace=PANEL_WGAP_IN / axes_w, hspace=PANEL_HGAP_IN / axes_h)
    for ax, row in zip(axes.ravel(), rows, strict=False):  # spare axes hidden below
        for label, (t, y) in row["series"].items():
            y = np.asarray(y, dtype=float)
            if row.get("log"):
                ax.semilogy(t, np.maximum(np.abs(y), 1e-300), label=label)
            else:
                ax.plot(t, y, label=label)
        if row.get("log"):
            lo = min(np.abs(np.asarray(y)).max() for _, y in row["series"].values())
            ax.set_ylim(bottom=max(ax.get_ylim()[0], lo * 1e-16))
        else:
            ax.ticklabel_format(axis="y", style="sci", scilimits=PANEL_SCILIMITS)
        for level in row.get("hlines", ()):
            ax.axhline(level, color="gray", lw=0.8, ls="--")
        ax.set_xlabel(row.get("xlabel", "t (dimensionless)"))
        ax.set_ylabel(row["ylabel"])
        ax.set_title(row.get("title", ""), fontsize=10)
        ax.grid(True, alpha=0.3)
        if len(row["series"]) > 1:
            ax.legend(fontsize=8)
    for ax in axes.ravel()[len(rows):]:
        ax.set_visible(False)
    title = fig.suptitle(suptitle, y=1 - SUPTITLE_TOP_IN / height, va="top")
    room = (width - 2 * SUPTITLE_SIDE_IN) * fig.dpi
    drawn = title.get_window_extent(fig.canvas.get_renderer()).width
    if drawn > room:
        title.set_fontsize(title.get_fontsize() * room / drawn)
    return fig


def reproduce_figures(runs: dict, out_dir: str | Path, study_rows: list | None = None
                      ) -> dict[str, Path]:
    """The figures of Sec. VI (Figs. 3–9 equivalents) and the extra ones of ``reproduce``.

    Parameters
    ----------
    runs : dict
        The runs' results by name: ``open-loop``, ``output-feedback`` and
        ``output-feedback-d0`` required, ``state-feedback`` optional.
    out_dir : str or Path
        The directory the figures are written to.
    study_rows : list of StudyRow, optional
        The design study's rows; given, its figure (``fig12_design_study``) is added.

    Returns
    -------
    dict of str to Path
        The files written by figure name (e.g. ``"fig3_open_loop_xi_eta"``).
    """
    out = Path(out_dir)
    ol, of, of0 = runs["open-loop"], runs["output-feedback"], runs["output-feedback-d0"]
    sf = runs.get("state-feedback")
    d_ol, d_of, d_of0 = ol.dataset, of.dataset, of0.dataset
    x = d_of["x"].values
    blade = "energy" in d_of
    unit_s = d_of.attrs.get("time_unit_s")
    tnote = f" (1 time unit = {1e3 * unit_s:.3g} ms)" if unit_s else ""
    figs: dict[str, Path] = {}

    def surf(name, a, b, suptitle):
        figs[name] = surfaces(out / f"{name}.png", [a, b], suptitle)

    t_ol, t_of = d_ol["t"].values, d_of["t"].values
    surf("fig3_open_loop_xi_eta", (t_ol, x, d_ol["xi"].values, "xi(x,t)", "xi"),
         (t_ol, x, d_ol["eta"].values, "eta(x,t)", "eta"), "Fig. 3: open loop (U = 0)")
    surf("fig4_output_feedback_xi_eta", (t_of, x, d_of["xi"].values, "xi(x,t)", "xi"),
         (t_of, x, d_of["eta"].values, "eta(x,t)", "eta"),
         "Fig. 4: output feedback U = U_of (the scenario's d(0))")
    surf("fig5_observer_errors", (t_of, x, d_of["xi_err"].values, "xi_hat - xi", "error"),
         (t_of, x, d_of["eta_err"].values, "eta_hat - eta", "error"),
         "Fig. 5: observer errors under output feedback")
    surf("fig6_u_open_vs_closed", (t_ol, x, d_ol["u"].values, "u(x,t), open loop", "u"),
         (t_of, x, d_of["u"].values, "u(x,t), output feedback", "u"),
         "Fig. 6: heat state u = Delta T (dimensionless)")

    def series(ds, name, scale=1.0):
        return ds["t"].values, scale * np.asarray(ds[name].values)

    if blade:
        rows = [{"series": {"disk torque": series(d_of, "disk_torque")}, "ylabel": "N m",
                 "title": "U_of as the disk torque tau_m* (N m)"},
                {"series": {"U_of": series(d_of, "U_beam")}, "ylabel": "U_of (dimensionless)",
                 "title": "U_of = J U_g (input of (st3))"},
                {"series": {"Delta omega": series(d_of, "delta_omega")}, "ylabel": "rad/s",
                 "title": "disk angular-velocity error Delta omega*"}]
    else:
        rows = [{"series": {"U_of": series(d_of, "U")}, "ylabel": "U_of", "title": "U_of"},
                {"series": {"z": series(d_of, "z")}, "ylabel": "z", "title": "z(t)"}]
    figs["fig7_U_of_delta_omega"] = panels(out / "fig7_U_of_delta_omega.png", rows,
                                           "Fig. 7: output-feedback input and disk error" + tnote)

    X_key = "tip_displacement" if blade else "X"
    X_unit = "m" if blade else "1"
    log_series = {"output feedback": series(d_of, X_key), "output feedback, d = 0":
                  series(d_of0, X_key)}
    if sf is not None:
        log_series["state feedback"] = series(sf.dataset, X_key)
    rows = [{"series": {"output feedback": series(d_of, X_key)}, "ylabel": X_unit,
             "title": "tip displacement X(t)"},
            {"series": log_series, "ylabel": f"|X| ({X_unit})", "log": True,
             "title": "|X(t)| (log scale)"}]
    figs["fig8_tip_displacement"] = panels(out / "fig8_tip_displacement.png", rows,
                                           "Fig. 8: tip vibration displacement" + tnote)

    if blade:
        unit = float(d_of["energy"].attrs["unit_J"])
        E = {"open loop": series(d_ol, "energy", unit), "output feedback":
             series(d_of, "energy", unit), "output feedback, d = 0": series(d_of0, "energy", unit)}
        if sf is not None:
            E["state feedback"] = series(sf.dataset, "energy", unit)
        figs["fig9_energy"] = panels(out / "fig9_energy.png", [
            {"series": E, "ylabel": "J", "log": True,
             "title": "bending + shear + transverse kinetic + disk energy"}],
            "Fig. 9: total energy of the physical model" + tnote)

    t0 = d_of0["t"].values
    decay = {"plant state": (t0, state_norm(of0)), "observer error":
             (t0, state_norm(of0, suffix="_err")), "|X|": series(d_of0, "X"),
             "|U_of|": series(d_of0, "U")}
    rows = [{"series": decay, "ylabel": "norm (dimensionless)", "log": True,
             "title": "d = 0: every part of the state decays"}]
    if blade:
        rows.append({"series": {"d = 0": series(d_of0, "energy", unit),
                                "scenario d(0)": series(d_of, "energy", unit)},
                     "ylabel": "J", "log": True, "title": "energy with and without disturbance"})
    figs["fig10_d0_decay"] = panels(out / "fig10_d0_decay.png", rows,
                                    "No disturbance: exponential decay of the whole state")

    if blade:
        dT = d_of["delta_T"].values
        rows = [{"series": {"root moment": series(d_of, "root_moment")}, "ylabel": "N m",
                 "title": "root moment u1* = E I Phi_x(1) / L"},
                {"series": {"disk torque": series(d_of, "disk_torque")}, "ylabel": "N m",
                 "title": "disk torque tau_m*", "log": True},
                {"series": {"tip": series(d_of, "tip_displacement")}, "ylabel": "m",
                 "title": "tip displacement", "log": True},
                {"series": {"max_x |Delta T|": (t_of, np.abs(dT).max(axis=1))}, "ylabel": "K",
                 "title": "temperature change max_x |Delta T(x, t)|"}]
        figs["fig11_physical_units"] = panels(out / "fig11_physical_units.png", rows,
                                              "Output feedback in physical units" + tnote, ncols=2)
    if study_rows:
        figs["fig12_design_study"] = study_figure(out / "fig12_design_study.png", study_rows)
    return figs


def study_figure(path: Path, rows: list) -> Path:
    """Horizontal bars per case (:class:`~thermobeam.runs.study.StudyRow`).

    Peak |X|, peak |U_of| and the time to |X| < threshold.

    Parameters
    ----------
    path : Path
        The image file written (PNG), atomically.
    rows : list of StudyRow
        The study's rows (a case that is not OK is drawn in red).

    Returns
    -------
    Path
        ``path``.
    """
    labels = [f"{r.parameter} = {r.value}" + (" *" if r.default else "") for r in rows]
    metrics = [("X_peak", "peak |X|", True), ("U_peak", "peak |U_of| (U_g)", True),
               ("time_to_X_below_threshold", "time to |X| < threshold", False)]
    fig = _figure(figsize=(15, 0.32 * len(rows) + 1.8))
    axes = fig.subplots(1, 3, sharey=True)
    y = np.arange(len(rows))
    ok = np.array([r.status == OK for r in rows])
    for ax, (key, title, log) in zip(axes, metrics, strict=True):
        got = [None if r.metrics is None else getattr(r.metrics, key) for r in rows]
        vals = np.array([np.nan if v is None else v for v in got], dtype=float)
        ax.barh(y[ok], vals[ok], color="tab:blue")
        ax.barh(y[~ok], np.nan_to_num(vals[~ok], nan=0.0), color="tab:red")
        for yi, v, good in zip(y, vals, ok, strict=True):
            if not np.isfinite(v) or not good:
                ax.text(0.02, yi, "not reached" if good else "unstable / failed",
                        transform=ax.get_yaxis_transform(), va="center", fontsize=7, color="red")
        if log:
            ax.set_xscale("log")
        ax.set_title(title, fontsize=10)
        ax.grid(True, axis="x", alpha=0.3)
    axes[0].set_yticks(y, labels, fontsize=8)
    axes[0].invert_yaxis()
    fig.suptitle("Design study (one parameter at a time; * = default design)")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=100)
    return path


def plot_envelope(ds, path: str | Path) -> Path:
    """The envelope (:func:`thermobeam.robustness.diagnostic.envelope_grid` of a ``diagnostic``
    campaign
    store) at a glance: one panel per mu, flow scale across, loss factor up; a cell where a
    delay-robust design can exist is coloured by log10 of the bandwidth its unstable part needs and
    labelled with it ("none": no unstable mode); the others are blank, labelled "no" (a chain's gain
    >= 1) or "n.c." (every chain strongly stable, the unstable spectrum not
    converged on the grids used).

    Parameters
    ----------
    ds : xarray.Dataset
        The envelope grid: dims ``mu``, ``flow_scale``, ``loss_factor`` and variables
        ``possible``, ``bandwidth``, ``converged`` and ``round_trip_gain``.
    path : str or Path
        The image file written, atomically.

    Returns
    -------
    Path
        ``path``.
    """
    mus = ds["mu"].values
    fig = _figure(figsize=(4.2 * len(mus) + 1.0, 3.6), layout="constrained")
    axes = fig.subplots(1, len(mus), squeeze=False)[0]
    bw = np.log10(ds["bandwidth"].where(ds["possible"] == 1))
    any_bw = bool(np.isfinite(bw).any())
    vmin = float(np.nanmin(bw)) if any_bw else 0.0
    vmax = float(np.nanmax(bw)) if any_bw else 1.0
    fs, lf = ds["flow_scale"].values, ds["loss_factor"].values
    image = None
    for ax, mu in zip(axes, mus, strict=True):
        cell = ds.sel(mu=mu)
        grid = np.full((lf.size, fs.size), np.nan)
        for i, f in enumerate(fs):
            for j, e in enumerate(lf):
                c = cell.sel(flow_scale=f, loss_factor=e)
                if int(c["possible"]) == 1:
                    grid[j, i] = float(np.log10(c["bandwidth"])) if np.isfinite(
                        float(c["bandwidth"])) else vmin
        image = ax.imshow(grid, cmap="viridis", vmin=vmin, vmax=vmax, origin="lower",
                          aspect="auto")
        for i, f in enumerate(fs):
            for j, e in enumerate(lf):
                c = cell.sel(flow_scale=f, loss_factor=e)
                label = (f"{float(c['bandwidth']):.3g}" if int(c["possible"]) == 1
                         and np.isfinite(float(c["bandwidth"])) else
                         "none" if int(c["possible"]) == 1 else
                         "n.c." if int(c["converged"]) == 0 and c["round_trip_gain"] < 1
                         else "no")
                ax.text(i, j, label, ha="center", va="center", fontsize=7)
        ax.set_xticks(range(fs.size), [f"{v:g}" for v in fs])
        ax.set_yticks(range(lf.size), [f"{v:g}" for v in lf])
        ax.set_xlabel("flow scale (k1 = k2 = Q1 = Q2; 1 = paper)")
        ax.set_ylabel("loss factor eta (Kelvin-Voigt)")
        ax.set_title(f"mu = {mu:g}")
    fig.colorbar(image, ax=list(axes), label="log10 bandwidth |lambda| needed")
    fig.suptitle("where a delay-robust design can exist (cell: bandwidth; no: a chain "
                 "gain >= 1; n.c.: not converged)", fontsize=9)
    return atomic_savefig(fig, path, dpi=120)


def plot_digital_run(run, out_dir: str | Path) -> list[Path]:
    """``digital_run.png``: a digital run's (:class:`thermobeam.digital.run.DigitalRun`) tip
    displacement [mm], commands [N m] and max |DeltaT| [K] against time [ms].

    Parameters
    ----------
    run : DigitalRun
        The run (its transient, summary and units).
    out_dir : str or Path
        The directory ``digital_run.png`` is written to.

    Returns
    -------
    list of Path
        The file written.
    """
    tr, s = run.transient, run.summary
    t_ms = tr.t / run.omega0 * 1e3
    fig = _figure(figsize=(8.0, 7.5))
    ax = fig.subplots(3, 1, sharex=True)
    ax[0].plot(t_ms, tr.X * 1e3, lw=0.8)
    ax[0].set_ylabel("tip X [mm]")
    ax[0].set_title(f"{s.scenario}: robust digital output feedback, h = {s.period_us:.0f} us, "
                    f"delays {s.input_delay_us:.0f} / {s.measurement_delay_us:.0f} us; "
                    f"plant nx {s.plant_nx}, rate {s.loop_rate:+.4f}", fontsize=9)
    ax[1].plot(t_ms, tr.u[:, 0] * run.torque_unit_Nm, lw=0.8, label="disk torque")
    if tr.u.shape[1] > 1:
        ax[1].plot(t_ms, tr.u[:, 1] * run.moment_unit_Nm, lw=0.8, label="root moment")
    ax[1].set_ylabel("command [N m]")
    ax[1].legend(fontsize=8)
    ax[2].plot(t_ms, tr.T_max, lw=0.8)
    ax[2].set_ylabel("max |DeltaT| [K]")
    ax[2].set_xlabel("t [ms]")
    for a in ax:
        a.grid(alpha=0.3)
    path = Path(out_dir) / "digital_run.png"
    atomic_savefig(fig, path, dpi=100)
    return [path]
