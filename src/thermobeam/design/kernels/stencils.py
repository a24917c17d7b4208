"""Local Lagrange stencils on a uniform grid: interpolation and quadrature weights.

Everything here works in *index units* (node spacing 1); callers multiply integrals by the
grid step h.  The basic object is the **composite interval rule**: the integral over each
interval [q, q+1] is that of the degree-``p`` Lagrange polynomial through ``p + 1`` consecutive
nodes, chosen as centred as the available nodes allow ("clipped centred stencil").  For odd
``p`` the interior node weights are exactly 1 (partition of unity), so the rule is the
trapezoid rule with end corrections of width ~p, of order ``p + 1`` for smooth integrands.

``p = 5`` (six-point stencils, sixth order) is the default of the kernel solver.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from thermobeam._core.readonly import readonly

#: Gauss–Legendre nodes/weights on [-1, 1] used to integrate Lagrange polynomials exactly.
_GL_U, _GL_W = np.polynomial.legendre.leggauss(8)


def centre(p: int) -> int:
    """Offset of the interval [q, q+1] inside its centred (p+1)-node stencil (nodes q-c..q-c+p).

    Parameters
    ----------
    p : int
        The polynomial degree of the stencil.

    Returns
    -------
    int
        c = (p - 1) // 2.
    """
    return (p - 1) // 2


def lagrange_point_weights(nodes: np.ndarray, x: np.ndarray, valid: np.ndarray | None = None
                           ) -> np.ndarray:
    """Weights ``w[..., k] = l_k(x)`` of the Lagrange basis on ``nodes[..., :]`` at ``x[...]``.

    ``valid`` (same shape as ``nodes``) masks nodes that do not take part (their weight is 0 and
    they are left out of every product); masked nodes must still hold distinct finite numbers.

    Parameters
    ----------
    nodes : numpy.ndarray
        The interpolation nodes, shape (..., P), distinct along the last axis.
    x : numpy.ndarray
        The evaluation points, shape (...) (broadcast against ``nodes[..., 0]``).
    valid : numpy.ndarray of bool, optional
        Mask of the nodes taking part, the shape of ``nodes``; None (default): all.

    Returns
    -------
    numpy.ndarray
        The weights, shape (..., P) (the broadcast shape).
    """
    nodes = np.asarray(nodes, dtype=float)
    x = np.asarray(x, dtype=float)
    P = nodes.shape[-1]
    shape = np.broadcast_shapes(nodes.shape, x.shape + (P,))
    W = np.ones(shape)
    for k in range(P):
        for m in range(P):
            if m == k:
                continue
            fac = (x - nodes[..., m]) / (nodes[..., k] - nodes[..., m])
            if valid is not None:
                fac = np.where(valid[..., m], fac, 1.0)
            W[..., k] *= fac
    if valid is not None:
        W = np.where(valid, W, 0.0)
    return W


def lagrange_derivative_weights(nodes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Weights of ``d/dx`` of the Lagrange interpolant on ``nodes[..., :]`` at ``x[...]``.

    Parameters
    ----------
    nodes : numpy.ndarray
        The interpolation nodes, shape (..., P), distinct along the last axis.
    x : numpy.ndarray
        The evaluation points, shape (...) (broadcast against ``nodes[..., 0]``).

    Returns
    -------
    numpy.ndarray
        The weights ``l_k'(x)``, shape (..., P) (the broadcast shape).
    """
    nodes = np.asarray(nodes, dtype=float)
    x = np.asarray(x, dtype=float)
    P = nodes.shape[-1]
    shape = np.broadcast_shapes(nodes.shape, x.shape + (P,))
    D = np.zeros(shape)
    for k in range(P):
        denom = np.ones(np.broadcast_shapes(nodes.shape[:-1], x.shape))
        for m in range(P):
            if m != k:
                denom = denom * (nodes[..., k] - nodes[..., m])
        acc = np.zeros_like(denom)
        for a in range(P):
            if a == k:
                continue
            prod = np.ones_like(denom)
            for m in range(P):
                if m != k and m != a:
                    prod = prod * (x - nodes[..., m])
            acc = acc + prod
        D[..., k] = acc / denom
    return D


def lagrange_integral_weights(nodes: np.ndarray, a: np.ndarray, b: np.ndarray,
                              valid: np.ndarray | None = None) -> np.ndarray:
    """``w[..., k] = int_a^b l_k(t) dt`` for the Lagrange basis on ``nodes[..., :]``.

    Exact (Gauss–Legendre with 8 points integrates degree <= 15).

    Parameters
    ----------
    nodes : numpy.ndarray
        The interpolation nodes, shape (..., P), distinct along the last axis.
    a, b : numpy.ndarray
        The limits of integration, shape (...) (broadcast together).
    valid : numpy.ndarray of bool, optional
        Mask of the nodes taking part, the shape of ``nodes``; None (default): all.

    Returns
    -------
    numpy.ndarray
        The weights, shape (..., P).
    """
    nodes = np.asarray(nodes, dtype=float)
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    half = 0.5 * (b - a)
    mid = 0.5 * (b + a)
    out = 0.0
    for u, w in zip(_GL_U, _GL_W, strict=True):
        t = mid + half * u
        out = out + (w * half)[..., None] * lagrange_point_weights(nodes, t, valid)
    return np.asarray(out)


@cache
def omega_table(p: int) -> np.ndarray:
    """``Omega[t, s] = int_t^{t+1} l_s(u) du`` for nodes 0..p (interval at position t in the
    stencil).

    Parameters
    ----------
    p : int
        The polynomial degree (p + 1 nodes, p intervals).

    Returns
    -------
    numpy.ndarray
        Omega, shape (p, p + 1), read-only.
    """
    nodes = np.arange(p + 1, dtype=float)
    out = np.empty((p, p + 1))
    for t in range(p):
        out[t] = lagrange_integral_weights(nodes, np.float64(t), np.float64(t + 1))
    out.setflags(write=False)
    return out


def stencil_start(q: np.ndarray, lo: np.ndarray, hi: np.ndarray, p: int) -> np.ndarray:
    """First node of the clipped centred (p+1)-node stencil of interval [q, q+1] within [lo, hi].

    Parameters
    ----------
    q : numpy.ndarray
        The intervals' left nodes (integers).
    lo, hi : numpy.ndarray
        The first and last node available (integers, broadcast against ``q``).
    p : int
        The polynomial degree of the stencil.

    Returns
    -------
    numpy.ndarray
        The first node of each stencil, ``q - centre(p)`` clipped into [lo, max(hi - p, lo)].
    """
    return np.clip(np.asarray(q) - centre(p), lo, np.maximum(np.asarray(hi) - p, lo))


@cache
def composite_weights(n_nodes: int, p: int) -> np.ndarray:
    """Node weights (index units) of ``int_0^{n_nodes-1}`` by the composite interval rule.

    Degree ``min(p, n_nodes - 1)``; for ``n_nodes <= p`` this is the closed Newton–Cotes rule.

    Parameters
    ----------
    n_nodes : int
        The number of nodes 0..n_nodes-1.
    p : int
        The polynomial degree of the interval rule.

    Returns
    -------
    numpy.ndarray
        The weights, shape (n_nodes,), read-only (zero when ``n_nodes < 2``).
    """
    w = np.zeros(n_nodes)
    if n_nodes < 2:
        return readonly(w)
    if n_nodes - 1 < p:
        nodes = np.arange(n_nodes, dtype=float)
        w[:] = lagrange_integral_weights(nodes, np.float64(0.0), np.float64(n_nodes - 1))
        return readonly(w)
    om = omega_table(p)
    q = np.arange(n_nodes - 1)
    st = stencil_start(q, 0, n_nodes - 1, p)
    for s in range(p + 1):
        np.add.at(w, st + s, om[q - st, s])
    w.setflags(write=False)
    return w


@cache
def row_weights(N: int, p: int) -> np.ndarray:
    """``Q[i, m]``: weights of ``int_0^{x_i}`` on nodes 0..i (index units), zero for m > i.

    Parameters
    ----------
    N : int
        The number of intervals (nodes 0..N).
    p : int
        The polynomial degree of the composite interval rule.

    Returns
    -------
    numpy.ndarray
        Q, shape (N + 1, N + 1), read-only.
    """
    Q = np.zeros((N + 1, N + 1))
    for i in range(1, N + 1):
        Q[i, : i + 1] = composite_weights(i + 1, p)
    Q.setflags(write=False)
    return Q


@cache
def lower_cumulative_weights(N: int, p: int) -> np.ndarray:
    """``C[m, j]``: weights of ``int_0^{y_j}`` by centred stencils clipped at 0 only.

    This is the part of the row rule of :func:`row_weights` that lies below ``y_j`` whenever the
    row ``i`` satisfies ``i >= p`` and ``i - j >= 2`` (then the row's clipping at ``i`` does not
    reach the intervals below ``j``), so ``Q[i] - C[:, j]`` integrates over ``[y_j, x_i]``.
    Columns that could never be used (``j > N - 2``) are zero.

    Parameters
    ----------
    N : int
        The number of intervals (nodes 0..N).
    p : int
        The polynomial degree of the interval rule.

    Returns
    -------
    numpy.ndarray
        C, shape (N + 1, N + 1), read-only.
    """
    C = np.zeros((N + 1, N + 1))
    om = omega_table(p)
    for j in range(1, N - 1):
        q = np.arange(j)
        st = np.maximum(q - centre(p), 0)
        st = np.minimum(st, N - p)
        for s in range(p + 1):
            np.add.at(C[:, j], st + s, om[q - st, s])
    C.setflags(write=False)
    return C


def uniform_interp_stencil(pos: np.ndarray, lo: np.ndarray, hi: np.ndarray, p: int
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centred clipped interpolation stencil at fractional index ``pos`` among nodes lo..hi.

    Returns ``(idx, w, valid)`` of shape (..., p+1): node indices (clipped into [lo, hi]),
    Lagrange weights, and the mask of nodes taking part (fewer than p+1 when hi - lo < p).

    Parameters
    ----------
    pos : numpy.ndarray
        The fractional node indices to interpolate at.
    lo, hi : numpy.ndarray
        The first and last node available (integers, broadcast to the shape of ``pos``).
    p : int
        The polynomial degree of the stencil.

    Returns
    -------
    idx : numpy.ndarray of int
        The node indices, shape ``pos.shape + (p + 1,)``.
    w : numpy.ndarray
        The Lagrange weights (0 at masked nodes), the same shape.
    valid : numpy.ndarray of bool
        The nodes taking part, the same shape.
    """
    pos = np.asarray(pos, dtype=float)
    lo = np.broadcast_to(np.asarray(lo), pos.shape)
    hi = np.broadcast_to(np.asarray(hi), pos.shape)
    start = np.floor(pos).astype(np.int64) - centre(p)
    start = np.clip(start, lo, np.maximum(hi - p, lo))
    off = np.arange(p + 1)
    idx = start[..., None] + off
    valid = idx <= hi[..., None]
    # masked nodes get distinct dummy positions far away (never coincide with real nodes)
    nodes = np.where(valid, idx, 10.0**6 + off).astype(float)
    w = lagrange_point_weights(nodes, pos, valid)
    idx = np.where(valid, idx, lo[..., None])
    return idx, w, valid


def _lattice_factor(t: np.ndarray, alpha: int) -> np.ndarray:
    out = np.ones_like(t)
    for m in range(alpha):
        out = out * (t - m) / (m + 1)
    return out


def _lattice_factor_derivative(t: np.ndarray, alpha: int) -> np.ndarray:
    out = np.zeros_like(t)
    for mp in range(alpha):
        term = np.full_like(t, 1.0 / (mp + 1))
        for m in range(alpha):
            if m != mp:
                term = term * (t - m) / (m + 1)
        out = out + term
    return out


@cache
def _lattice_multi_indices(p: int):
    a, b = np.meshgrid(np.arange(p + 1), np.arange(p + 1), indexing="ij")
    keep = b <= a
    return readonly((a[keep], b[keep]))


def lattice_weights(N: int, p: int, X: np.ndarray, Y: np.ndarray, dx: int = 0, dy: int = 0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Total-degree-p interpolation weights at points (X, Y) (index units) of D = {Y <= X}.

    For each point a triangular principal lattice of grid nodes ``(i0 + a, j0 + b)``,
    ``0 <= b <= a <= p`` (legs on grid lines, hypotenuse parallel to the diagonal, all nodes in
    D) that contains the point is chosen.  Returns ``(I, J, W)`` of shape (npts, (p+1)(p+2)/2):
    node indices and weights (of the value, or of d/dX, d/dY in index units if requested).

    Parameters
    ----------
    N : int
        The number of intervals (nodes 0..N on each axis).
    p : int
        The total degree of the interpolant (N >= p).
    X, Y : numpy.ndarray
        The points, in index units, with Y <= X (flattened).
    dx, dy : int, default 0
        Give the weights of d/dX (``dx=1``) or d/dY (``dy=1``) instead of the value; at most
        one first derivative.

    Returns
    -------
    I, J : numpy.ndarray of int
        The lattice nodes' row and column indices, shape (npts, (p+1)(p+2)/2).
    W : numpy.ndarray
        The weights, the same shape.

    Raises
    ------
    ValueError
        If a derivative of order higher than one is requested.
    """
    X = np.asarray(X, dtype=float).ravel()
    Y = np.asarray(Y, dtype=float).ravel()
    j0 = np.clip(np.floor(Y).astype(np.int64) - centre(p), 0, N - p)
    lo = np.maximum(np.ceil(X - p - 1e-9), j0)
    hi = np.floor(X - Y + j0 + 1e-9)
    i0 = np.clip(np.floor(0.5 * (lo + hi)).astype(np.int64), j0, N - p)
    l3 = (Y - j0) / p
    l2 = (X - i0 - (Y - j0)) / p
    l1 = 1.0 - l2 - l3
    a, b = _lattice_multi_indices(p)
    al = (p - a, a - b, b)
    t = [p * l for l in (l1, l2, l3)]
    f = [np.stack([_lattice_factor(tk, k) for k in range(p + 1)], axis=1)[:, alk]
         for tk, alk in zip(t, al, strict=True)]
    if dx == 0 and dy == 0:
        W = f[0] * f[1] * f[2]
    elif dx + dy == 1:
        g = [np.stack([_lattice_factor_derivative(tk, k) for k in range(p + 1)], axis=1)[:, alk]
             for tk, alk in zip(t, al, strict=True)]
        # d(p l1)/dX = -1, d(p l2)/dX = +1, d(p l2)/dY = -1, d(p l3)/dY = +1
        if dx:
            W = -g[0] * f[1] * f[2] + f[0] * g[1] * f[2]
        else:
            W = -f[0] * g[1] * f[2] + f[0] * f[1] * g[2]
    else:
        raise ValueError("only first derivatives are available")
    return i0[:, None] + a[None, :], j0[:, None] + b[None, :], W


@cache
def line_weights(N: int, p: int) -> np.ndarray:
    """``Q1[i, m]``: weights of ``int_0^{x_i}`` for functions of one variable known on all nodes.

    Like :func:`row_weights`, but the rows i < p use the degree-p polynomial on nodes 0..p (the
    function is known beyond x_i), so every row has the full order.

    Parameters
    ----------
    N : int
        The number of intervals (nodes 0..N).
    p : int
        The polynomial degree of the rule.

    Returns
    -------
    numpy.ndarray
        Q1, shape (N + 1, N + 1), read-only.
    """
    Q = np.array(row_weights(N, p))
    nodes = np.arange(min(p, N) + 1, dtype=float)
    for i in range(1, min(p, N + 1)):
        Q[i] = 0.0
        Q[i, : nodes.size] = lagrange_integral_weights(nodes, np.float64(0.0), np.float64(i))
    Q.setflags(write=False)
    return Q
