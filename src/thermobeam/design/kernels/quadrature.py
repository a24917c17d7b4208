"""Vectorised high-order quadratures on the triangle D and along grid lines.

All rules are the composite interval rule of :mod:`.stencils` (degree ``p`` Lagrange on clipped
centred stencils, order p + 1 for smooth integrands).  Arrays on D are stored as full
``(N+1, N+1)`` arrays ``g[i, j] = g(x_i, y_j)`` with zeros above the diagonal (j > i).

* :func:`row_cumulative` — ``int_0^{t_m}`` along rows of variable length (rows of D, diagonals).
* :class:`VolterraOperator` — the kernel-equation integrals ``int_y^x F(z, y) g(x, z) dz`` on D
  for several coefficient kernels F at once, and the row integrals ``int_0^x g(x, y) f(y) dy``:
  two BLAS products per call.  The row rule of row i minus the "lower" cumulative rule at y_j
  (:func:`.stencils.lower_cumulative_weights`) is the composite rule on [y_j, x_i]; stencils
  below y_j use nodes z < y_j, where F (defined on the whole square, C^1 by the paper's
  assumption) and g(x_i, .) (defined on [0, x_i]) both exist.
* The singular end y = x_i of every row (k ~ (x - y)^{3/2}, ...;
  docs/theory/controller_kernels.md §6) is integrated with the end corrections of
  :mod:`.singular`; rows and intervals too short for them use the minimum-norm moment rules of
  the same span.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np

from thermobeam._core.readonly import readonly
from thermobeam.design.kernels.singular import EXPONENTS, K_END, end_correction, moment_rule
from thermobeam.design.kernels.stencils import (
    centre,
    composite_weights,
    lower_cumulative_weights,
    omega_table,
)


@lru_cache(maxsize=32)
def _cumulative_plan(lengths_key: bytes, p: int):
    lengths = np.frombuffer(lengths_key, dtype=np.int64)
    R = lengths.size
    Lmax = max(int(lengths.max()), 1)
    IDX = np.zeros((R, Lmax, p + 1), dtype=np.int64)
    WT = np.zeros((R, Lmax, p + 1))
    for L in np.unique(lengths):
        L = int(L)
        if L == 0:
            continue
        rows = np.nonzero(lengths == L)[0]
        deg = min(p, L)
        om = omega_table(deg)
        q = np.arange(L)
        st = np.clip(q - centre(deg), 0, L - deg)
        IDX[rows[:, None], q[None, :], :deg + 1] = (st[:, None] + np.arange(deg + 1))[None]
        WT[rows[:, None], q[None, :], :deg + 1] = om[q - st][None]
    IDX.setflags(write=False)
    WT.setflags(write=False)
    return IDX, WT


def row_cumulative(values: np.ndarray, lengths: np.ndarray, p: int) -> np.ndarray:
    """``C[r, m] = int_0^m values[r, .]`` (index units) for m <= lengths[r]; 0 beyond.

    Row r is a function sampled at nodes 0..lengths[r]; every interval uses the clipped centred
    stencil of degree ``min(p, lengths[r])`` inside that range.

    Parameters
    ----------
    values : numpy.ndarray
        The samples, shape (rows, columns); row r is used on nodes 0..lengths[r].
    lengths : numpy.ndarray of int
        The number of intervals of each row, shape (rows,), each < columns.
    p : int
        The polynomial degree of the interval rule.

    Returns
    -------
    numpy.ndarray
        C, the shape of ``values``.
    """
    lengths = np.ascontiguousarray(lengths, dtype=np.int64)
    IDX, WT = _cumulative_plan(lengths.tobytes(), p)
    G = values[np.arange(IDX.shape[0])[:, None, None], IDX]  # one gather of every stencil
    I = np.zeros(IDX.shape[:2])
    for s in range(p + 1):
        I += WT[:, :, s] * G[:, :, s]
    C = np.zeros(values.shape)
    C[:, 1:IDX.shape[1] + 1] = np.cumsum(I, axis=1)
    C[np.arange(values.shape[1])[None, :] > lengths[:, None]] = 0.0
    return C


#: Overhang (nodes beyond a regular end) used by the short-range singular rules.
_OVERHANG = 6


def _singular_rows_start(p: int) -> int:
    """First row whose rule is 'regular left pattern + corrected singular end' (no overlap)."""
    return K_END + p + 3


@lru_cache(maxsize=8)
def singular_row_weights(N: int, p: int) -> np.ndarray:
    """``Q[i, m]``: weights of ``int_0^{x_i} g(x_i, y) dy`` for g(x_i, .) with an end-point
    expansion in powers of (x_i - y) from :data:`.singular.EXPONENTS` at y = x_i (the diagonal of
    D) and smooth at y = 0.  Index units; zero for m > i.

    Parameters
    ----------
    N : int
        The number of intervals (nodes 0..N).
    p : int
        The polynomial degree of the regular composite rule.

    Returns
    -------
    numpy.ndarray
        Q, shape (N + 1, N + 1), read-only.
    """
    Q = np.zeros((N + 1, N + 1))
    R0 = _singular_rows_start(p)
    a = end_correction()
    for i in range(1, N + 1):
        if i >= R0:
            w = np.array(composite_weights(i + 1, p))
            w[i - K_END + 1:] = 1.0 + a[::-1]
        else:
            w = moment_rule(tuple(float(t) for t in range(i, -1, -1)), 0.0, float(i))
        Q[i, : i + 1] = w
    Q.setflags(write=False)
    return Q


@lru_cache(maxsize=8)
def singular_line_weights(N: int, p: int) -> np.ndarray:
    """``W[i, m]``: weights of ``int_0^{x_i} f(s) ds`` for f known on all nodes with an expansion
    in powers of s from :data:`.singular.EXPONENTS` at s = 0 (gamma, Upsilon:
    docs/theory/controller_kernels.md §6).  Rows x_i < (K + p + 3) h use nodes beyond x_i.
    Index units.

    Parameters
    ----------
    N : int
        The number of intervals (nodes 0..N).
    p : int
        The polynomial degree of the regular composite rule.

    Returns
    -------
    numpy.ndarray
        W, shape (N + 1, N + 1), read-only.
    """
    W = np.zeros((N + 1, N + 1))
    R0 = _singular_rows_start(p)
    a = end_correction()
    nmin = len(EXPONENTS) + _OVERHANG
    for i in range(1, N + 1):
        if i >= R0:
            w = np.array(composite_weights(i + 1, p))
            w[:K_END] = 1.0 + a
            W[i, : i + 1] = w
        else:
            P = min(N, max(i, nmin))
            W[i, : P + 1] = moment_rule(tuple(float(t) for t in range(P + 1)), 0.0, float(i))
    W.setflags(write=False)
    return W


@lru_cache(maxsize=8)
def _short_interval_rules(N: int, p: int):
    """Rules for ``int_{y_j}^{x_i}`` that the Q - C formula does not cover (index units).

    Returns (rows_long, table, corner): ``table[L]`` = (offsets, weights) for rows i >= R0 and
    L = i - j < K + 3 (nodes i - offsets), ``corner`` = list of (i, j, nodes, weights) for
    p <= i < R0.
    """
    R0 = _singular_rows_start(p)
    table = {}
    for L in range(1, K_END + 3):
        off = np.arange(L + _OVERHANG + 1)
        table[L] = (off, moment_rule(tuple(float(t) for t in off), 0.0, float(L)))
    corner = []
    for i in range(1, min(R0, N + 1)):
        for j in range(i):
            m0 = max(0, j - _OVERHANG)
            nodes = np.arange(m0, i + 1)
            w = moment_rule(tuple(float(i - m) for m in nodes), 0.0, float(i - j))
            corner.append((i, j, nodes, w))
    return R0, readonly(table), readonly(corner)


@lru_cache(maxsize=8)
def _short_interval_gather(N: int, p: int):
    """All entries (i, j) the Q - C formula does not cover, as one gather: V[R, Cc] =
    h sum_s Wt[:, s] F[Mi[:, s], Cc] g[R, Mi[:, s]] (padding has weight 0)."""
    R0, table, corner = _short_interval_rules(N, p)
    width = max([len(w) for _, (off, w) in table.items()] + [len(c[2]) for c in corner] + [1])
    Rs, Cs, Ms, Ws = [], [], [], []
    i_long = np.arange(R0, N + 1)
    for L, (off, w) in table.items():
        ii = i_long[i_long - L - off[-1] >= 0]
        if ii.size == 0:
            continue
        m = np.zeros((ii.size, width), dtype=np.int64)
        wt = np.zeros((ii.size, width))
        m[:, : off.size] = ii[:, None] - off[None, :]
        wt[:, : off.size] = w
        Rs.append(ii)
        Cs.append(ii - L)
        Ms.append(m)
        Ws.append(wt)
    if corner:
        m = np.zeros((len(corner), width), dtype=np.int64)
        wt = np.zeros((len(corner), width))
        for r_, (_, _, nodes, w) in enumerate(corner):
            m[r_, : nodes.size] = nodes
            wt[r_, : nodes.size] = w
        Rs.append(np.array([c[0] for c in corner]))
        Cs.append(np.array([c[1] for c in corner]))
        Ms.append(m)
        Ws.append(wt)
    out = (np.concatenate(Rs), np.concatenate(Cs), np.concatenate(Ms), np.concatenate(Ws))
    for a in out:
        a.setflags(write=False)
    return out


class VolterraOperator:
    """Integrals on D with coefficient kernels ``F_list`` (callables of (z, y)) and row weights.

    ``volterra(g)`` returns ``[int_{y_j}^{x_i} F(z, y_j) g(x_i, z) dz for F in F_list]`` on D;
    ``rows(g)`` returns ``int_0^{x_i} g(x_i, y) f(y) dy`` for the columns of ``f_list``
    (callables of y returning (..., k)), stacked as (N+1, sum k).
    """

    def __init__(self, N: int, p: int, F_list: Sequence[Callable], f_list: Sequence[Callable] = (),
                 X: float = 1.0):
        self.N, self.p, self.h = N, p, X / N
        x = np.linspace(0.0, X, N + 1)
        Z, Y = np.meshgrid(x, x, indexing="ij")
        Fs = [np.broadcast_to(np.asarray(F(Z, Y), dtype=float), Z.shape) for F in F_list]
        self.nF = len(Fs)
        self.Q = singular_row_weights(N, p)
        C = lower_cumulative_weights(N, p)
        self._gR, self._gC, self._gM, self._gW = _short_interval_gather(N, p)
        self.F = np.concatenate(Fs, axis=1) if Fs else np.zeros((N + 1, 0))
        self.FC = np.concatenate([F * C for F in Fs], axis=1) if Fs else np.zeros((N + 1, 0))
        # the coefficients at the short-interval rules' nodes, gathered once
        self._gF = [F[self._gM, self._gC[:, None]] for F in Fs]
        self._upper = np.triu(np.ones((N + 1, N + 1), dtype=bool), 1)
        # f functions for the row integrals
        cols = [np.asarray(f(x), dtype=float).reshape(N + 1, -1) for f in f_list]
        self.f = np.concatenate(cols, axis=1) if cols else np.zeros((N + 1, 0))
        # shared through the heat solver's table cache: nothing writes into them
        readonly((self.F, self.FC, self._gF, self._upper, self.f))

    def volterra(self, g: np.ndarray) -> list[np.ndarray]:
        """``int_{y_j}^{x_i} F(z, y_j) g(x_i, z) dz`` on D for every F of ``F_list``.

        Parameters
        ----------
        g : numpy.ndarray
            The function on D, ``g[i, j] = g(x_i, y_j)``, shape (N+1, N+1) (used for j <= i).

        Returns
        -------
        list of numpy.ndarray
            One (N+1, N+1) array per F, zero on and above the diagonal.
        """
        N, h = self.N, self.h
        A = (g * self.Q) @ self.F
        A -= g @ self.FC
        A *= h
        out = [A[:, k * (N + 1):(k + 1) * (N + 1)] for k in range(self.nF)]
        R, Cc, Mi, Wt = self._gR, self._gC, self._gM, self._gW
        gw = Wt * g[R[:, None], Mi]
        for V, gF in zip(out, self._gF, strict=True):
            V[R, Cc] = h * np.sum(gw * gF, axis=1)
            V[self._upper] = 0.0
            V[np.arange(N + 1), np.arange(N + 1)] = 0.0
        return out

    def rows(self, g: np.ndarray, gQ: np.ndarray | None = None) -> np.ndarray:
        """``int_0^{x_i} g(x_i, y) f(y) dy`` for the stacked columns of f_list, shape (N+1, K).

        Parameters
        ----------
        g : numpy.ndarray
            The function on D, ``g[i, j] = g(x_i, y_j)``, shape (N+1, N+1), zero for j > i.
        gQ : numpy.ndarray, optional
            ``g * self.Q`` if the caller has it already; None (default) computes it.

        Returns
        -------
        numpy.ndarray
            The integrals, shape (N+1, K), K the total number of columns of ``f_list``.
        """
        gQ = g * self.Q if gQ is None else gQ
        return self.h * (gQ @ self.f)
