"""Grid arrays that several layers share: the Chebyshev–Lobatto nodes, and the cumulative
trapezoids of the uniform (upwind) grid.

Private: :mod:`thermobeam.numerics.grid` builds its grids from them, and
:mod:`thermobeam.model.system` (fingerprint probes), the observer kernels' tensor grid,
:mod:`thermobeam.plant.semidiscrete` and :mod:`thermobeam.plant.physics` use them without needing a
:class:`~thermobeam.numerics.grid.Grid` (pure functions of arrays, no imports of thermobeam).
"""

from __future__ import annotations

import numpy as np


def chebyshev_lobatto(N: int) -> np.ndarray:
    """The N + 1 Chebyshev–Lobatto nodes of [0, 1], ascending: ``x_j = (1 - cos(pi j / N)) / 2``,
    ``j = 0, ..., N`` (``x_0 = 0`` and ``x_N = 1`` exactly)."""
    return 0.5 * (1.0 - np.cos(np.pi * np.arange(N + 1) / N))


def cumulative_trapezoid(v: np.ndarray, h: float, axis: int = -1) -> np.ndarray:
    """``w_0 = 0``, ``w_i = w_{i-1} + h (v_{i-1} + v_i) / 2`` along ``axis``: the upwind grid's
    ``Q @ v`` (uniform spacing h)."""
    v = np.moveaxis(np.asarray(v), axis, -1)
    out = np.zeros(v.shape, dtype=np.result_type(v.dtype, float))
    np.cumsum(0.5 * h * (v[..., 1:] + v[..., :-1]), axis=-1, out=out[..., 1:])
    return np.moveaxis(out, -1, axis)


def cumulative_trapezoid_transpose(g: np.ndarray, h: float, axis: int = -1) -> np.ndarray:
    """``Q.T @ g`` for the upwind Q along ``axis``: ``(Q.T g)_j = sum_{i >= j} Q_ij g_i``."""
    g = np.moveaxis(np.asarray(g), axis, -1)
    s = np.cumsum(g[..., ::-1], axis=-1)[..., ::-1]  # s_j = sum_{i >= j} g_i
    out = np.zeros(g.shape, dtype=np.result_type(g.dtype, float))
    # Q_jj = h/2 (j >= 1), Q_ij = h (i > j > 0), Q_i0 = h/2: (Q.T g)_j = h/2 s_j [j >= 1]
    # + h/2 s_{j+1} [j < N].
    out[..., 1:] += 0.5 * h * s[..., 1:]
    out[..., :-1] += 0.5 * h * s[..., 1:]
    return np.moveaxis(out, -1, axis)
