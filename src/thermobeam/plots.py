"""Figures of a run (matplotlib, Agg backend, imported lazily: nothing in the core needs it).

3-D surfaces of xi, eta, u over (x, t) and line plots of X, z, U and the energy.  Series that
span many orders of magnitude (the open loop grows like e^{7t}) are drawn on a log axis of
their absolute value, and such surfaces as asinh(value) (labelled so on the axis), with the
peak printed in the title.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _subsample(t: np.ndarray, max_points: int = 160) -> np.ndarray:
    step = max(1, int(np.ceil(t.size / max_points)))
    idx = np.arange(0, t.size, step)
    if idx[-1] != t.size - 1:
        idx = np.append(idx, t.size - 1)
    return idx


def surface(path: Path, t: np.ndarray, x: np.ndarray, Z: np.ndarray, title: str,
            zlabel: str) -> Path:
    """A 3-D surface of ``Z(t, x)`` saved to ``path``."""
    plt = _plt()
    idx = _subsample(t)
    T, Xg = np.meshgrid(t[idx], x, indexing="ij")
    Zs = Z[idx]
    peak = np.abs(Zs).max()
    early = np.abs(Zs[: max(2, len(idx) // 10)]).max()
    # A field growing by many decades (the open loop) would show only its last instants:
    # draw asinh(Z), linear near 0 and logarithmic for large |Z|, and say so on the axis.
    squash = peak > 1e4 * max(early, 1e-300)
    if squash:
        Zs = np.arcsinh(Zs)
        zlabel = f"asinh({zlabel})"
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(Xg, T, Zs, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel("x")
    ax.set_ylabel("t")
    ax.set_zlabel(zlabel)
    ax.set_title(f"{title}  (max |.| = {np.abs(Z).max():.3g})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def lines(path: Path, t: np.ndarray, series: dict[str, np.ndarray], title: str, ylabel: str,
          log_if_spread: bool = True) -> Path:
    """Line plot of several series; log scale of |.| when they span > 4 decades."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    values = np.concatenate([np.abs(np.ravel(v)) for v in series.values()])
    positive = values[values > 0]
    use_log = (log_if_spread and positive.size > 0
               and positive.max() / max(positive.min(), 1e-300) > 1e4)
    for label, y in series.items():
        ax.plot(t, np.abs(y) if use_log else y, label=f"|{label}|" if use_log else label)
    if use_log:
        ax.set_yscale("log")
    ax.set_xlabel("t (dimensionless, t* omega0*)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_results(results, out_dir: str | Path) -> list[Path]:
    """The standard figures of a run, written to ``out_dir``."""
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
        names = [n for n in ("energy", "E_bending", "E_shear", "E_kinetic", "E_disk") if n in ds]
        written.append(lines(out / "energy.png", t, {n: ds[n].values for n in names},
                             f"energy of the physical model [{tag}]",
                             "energy (units of E* I*/L*)"))
    return written


def kernel_surfaces(out_dir: str | Path, x: np.ndarray, kernels: dict[str, np.ndarray]) -> list[Path]:
    """Surfaces of kernels on (x, y) (NaN where a kernel is not defined)."""
    plt = _plt()
    out = Path(out_dir)
    written = []
    X, Y = np.meshgrid(x, x, indexing="ij")
    for name, Z in kernels.items():
        fig = plt.figure(figsize=(6.5, 5))
        ax = fig.add_subplot(projection="3d")
        ax.plot_surface(X, Y, np.ma.masked_invalid(Z), cmap="viridis", linewidth=0)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel(name)
        ax.set_title(f"{name}(x, y)  (max |.| = {np.nanmax(np.abs(Z)):.3g})")
        fig.tight_layout()
        path = out / f"kernel_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
