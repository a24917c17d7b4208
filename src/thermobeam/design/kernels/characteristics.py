"""Integration of (kerK) and (kerL) along their characteristics on the uniform grid of D.

With the right-hand sides R_k, R_l of (kerK), (kerL) (everything but the transport terms):

* ``k`` is transported along x - y = const (grid diagonals) from its data k(x, 0) of (kerKb):
  ``k(x, y) = k(x - y, 0) + int_{x-y}^{x} R_k(s, s - x + y) ds``;
* ``l`` along dy/dx = -eps2/eps1 =: -r from its data l(x, x) of (kerLGmab) on the diagonal:
  ``l(x, y) = l(x0, x0) + int_{x0}^{x} R_l(s, y + r (x - s)) ds``,
  ``x0 = (r x + y)/(1 + r)`` (docs/theory/controller_kernels.md §5).

The diagonal integrals use the grid values directly (composite interval rule of degree p along
each diagonal).  The l-characteristics are sampled where they cross the grid columns (values
interpolated along the column with degree-p stencils inside D; exact nodes when r is such that
they hit nodes, e.g. r = 1 for the blade), at the foot on the diagonal (interpolated along the
diagonal) and, for the stencils of the last intervals, at up to p - 1 crossings beyond the node
(still in D).  Characteristics with fewer than p + 1 samples (next to the corners of D) and
diagonals shorter than p steps are integrated by Gauss–Legendre with R interpolated on
total-degree-p lattices inside D.  The resulting linear maps are cached per (N, r, p).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from thermobeam._core.readonly import readonly
from thermobeam.design.kernels.quadrature import row_cumulative
from thermobeam.design.kernels.singular import (
    EXPONENTS,
    K_END,
    K_FIT,
    foot_correction,
    moment_rule_batched,
    muntz_fit_weights,
)
from thermobeam.design.kernels.stencils import (
    centre,
    lagrange_integral_weights,
    lattice_weights,
    omega_table,
    uniform_interp_stencil,
)

_GU, _GW = np.polynomial.legendre.leggauss(10)


def _gauss_segment_entries(N: int, p: int, X0, Y0, X1, Y1):
    """Entries (point-major) of ``int`` along straight segments (index units) of a lattice-
    interpolated grid function: returns (seg, flat_node, weight) with weights in index units
    of the x-parameter (caller multiplies by h)."""
    X0, Y0, X1, Y1 = (np.asarray(v, dtype=float) for v in (X0, Y0, X1, Y1))
    t = 0.5 * (_GU + 1.0)
    w = 0.5 * _GW
    Xg = X0[:, None] + (X1 - X0)[:, None] * t
    Yg = Y0[:, None] + (Y1 - Y0)[:, None] * t
    I, J, W = lattice_weights(N, p, Xg, Yg)
    nlat = I.shape[1]
    length = (X1 - X0)[:, None]  # integrate in the x-parameter
    W = W.reshape(Xg.shape + (nlat,)) * (length * w)[..., None]
    seg = np.broadcast_to(np.arange(X0.size)[:, None, None], W.shape)
    flat = (I * (N + 1) + J).reshape(W.shape)
    return seg.ravel(), flat.ravel(), W.ravel()


@lru_cache(maxsize=8)
def diagonal_plan(N: int, p: int):
    """Index maps between (i, j) and diagonal layout (d = i - j, m = j), short-diagonal fix.

    Parameters
    ----------
    N : int
        The number of intervals of the grid (nodes 0..N on each axis).
    p : int
        The polynomial degree of the composite rule along the diagonals.

    Returns
    -------
    tuple
        ``(flat, mask, lengths, tg, S)``, read-only: ``flat[d, m]`` the flat index
        ``i (N+1) + j`` of node (d + m, m) where ``mask[d, m]`` (m <= N - d), ``lengths[d]`` =
        N - d the steps of diagonal d; ``tg`` rows (i, j, d) of the nodes on diagonals with
        fewer than p steps and ``S`` the sparse Gauss–Legendre map (index units) from the
        flattened R to their integrals (None if there are none).
    """
    d = np.arange(N + 1)[:, None]
    m = np.arange(N + 1)[None, :]
    mask = m <= N - d
    flat = np.where(mask, (d + m) * (N + 1) + m, 0)
    lengths = N - np.arange(N + 1)
    # diagonals with fewer than p steps: Gauss–Legendre on each partial segment
    targets = []
    for dd in range(max(N - p + 1, 1), N):
        L = N - dd
        for mm in range(1, L + 1):
            targets.append((dd + mm, mm, dd))
    if targets:
        tg = np.array(targets)
        seg, fl, w = _gauss_segment_entries(N, p, tg[:, 2], 0 * tg[:, 2], tg[:, 0], tg[:, 1])
        S = sp.csr_matrix((w, (seg, fl)), shape=(len(targets), (N + 1) ** 2))
        S.sum_duplicates()
    else:
        tg = np.zeros((0, 3), dtype=np.int64)
        S = None
    return readonly((flat, mask, lengths, tg, S))


def integrate_diagonals(R: np.ndarray, k0: np.ndarray, p: int, h: float) -> np.ndarray:
    """k on D from its values k0 = k(x_d, 0) and the right-hand side R_k on D (kerK).

    Parameters
    ----------
    R : numpy.ndarray
        R_k on D, ``R[i, j] = R_k(x_i, y_j)``, shape (N+1, N+1).
    k0 : numpy.ndarray
        The data k(x_d, 0) of (kerKb), d = 0..N, shape (N+1,).
    p : int
        The polynomial degree of the composite rule.
    h : float
        The grid step.

    Returns
    -------
    numpy.ndarray
        k on D, shape (N+1, N+1), zero above the diagonal.
    """
    return _integrate_diagonals(R, k0, p, h)[0]


def _integrate_diagonals(R: np.ndarray, k0: np.ndarray, p: int, h: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`integrate_diagonals`, and the cumulative integrals ``C[d, m]`` along diagonal d
    (nodes (d + m, m)) that it added to k0."""
    N = R.shape[0] - 1
    flat, mask, lengths, tg, S = diagonal_plan(N, p)
    Rf = R.ravel()
    Rd = np.where(mask, Rf[flat], 0.0)
    C = row_cumulative(Rd, lengths, p) * h
    kd = k0[:, None] + C
    out = np.zeros((N + 1) * (N + 1))
    out[flat[mask]] = kd[mask]
    out = out.reshape(N + 1, N + 1)
    if S is not None:
        out[tg[:, 0], tg[:, 1]] = k0[tg[:, 2]] + (S @ Rf) * h
    return out, C


def _foot(N: int, r: float, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    xi0 = (r * i + j) / (1.0 + r)
    near = np.abs(xi0 - np.round(xi0)) < 1e-9
    return np.where(near, np.round(xi0), xi0)


@lru_cache(maxsize=8)
def l_characteristic_operator(N: int, r: float, p: int):
    """Sparse map R_l (flattened (N+1)^2) -> int_{x0}^{x} R_l ds at every node of D (j < i).

    Returns ``(Lop, x0)`` with ``x0[i, j]`` the abscissa of the foot on the diagonal (index
    units; NaN on and above the diagonal).  ``Lop`` is in index units (multiply by h).

    Parameters
    ----------
    N : int
        The number of intervals of the grid (nodes 0..N on each axis).
    r : float
        The slope ratio r = eps2/eps1 of the l-characteristics dy/dx = -r.
    p : int
        The polynomial degree of the rules and interpolation stencils.

    Returns
    -------
    Lop : scipy.sparse.csr_matrix
        Shape ((N+1)^2, (N+1)^2), read-only.
    x0 : numpy.ndarray
        Shape (N+1, N+1), read-only.
    """
    h = 1.0
    c = centre(p)
    ii, jj = np.nonzero(np.tril(np.ones((N + 1, N + 1), dtype=bool), -1))
    xi0 = _foot(N, r, ii, jj)
    i_f = np.floor(xi0).astype(np.int64) + 1
    M = ii - i_f + 1  # column crossings in (x0, x_i]
    Fmax = len(EXPONENTS) + 2  # forward crossings (still in D) for short characteristics
    Fav = np.minimum.reduce([np.full(ii.shape, Fmax), N - ii,
                             np.floor((jj + 1e-9) / r).astype(np.int64)])
    T = 1 + M + Fav
    rows_all, cols_all, vals_all = [], [], []
    node_flat = ii * (N + 1) + jj
    good = p + 1 <= T
    gi = np.nonzero(good)[0]
    Mg, Tg, gg = M[gi], T[gi], (i_f - xi0)[gi]  # gg: first gap, in (0, 1]
    Tmax = int(Tg.max()) if gi.size else 1
    Wq = np.zeros((gi.size, Tmax))
    om = omega_table(p)
    # uniform intervals (stencil not touching the foot): one pattern per (M, T)
    key = Mg * (Tmax + 1) + Tg
    for kval in np.unique(key):
        sel = np.nonzero(key == kval)[0]
        m_, t_ = int(Mg[sel[0]]), int(Tg[sel[0]])
        ks = np.arange(m_)
        st = np.clip(ks - c, 0, t_ - 1 - p)
        uni = st >= 1
        pattern = np.zeros(Tmax)
        for s_ in range(p + 1):
            np.add.at(pattern, st[uni] + s_, om[ks[uni] - st[uni], s_])
        Wq[sel] += pattern
    # intervals whose stencil contains the foot: list positions -g, 0, 1, ..., p-1
    for k in range(c + 1):
        sel = np.nonzero(Mg > k)[0]
        if sel.size == 0:
            continue
        g = gg[sel]
        pos = np.concatenate([-g[:, None],
                              np.broadcast_to(np.arange(p, dtype=float), (sel.size, p))], axis=1)
        a_ = -g if k == 0 else np.full(sel.size, float(k - 1))
        b_ = np.zeros(sel.size) if k == 0 else np.full(sel.size, float(k))
        Wq[sel, : p + 1] += lagrange_integral_weights(pos, a_, b_)
    # the integrand behaves like (s - x0)^beta at the foot (the diagonal of D, where k, l have
    # their (x - y)^{3/2}, ... terms): singular end correction (long) or moment rule (short)
    long_ = np.nonzero(Tg >= K_END + 2)[0]
    for t_ in np.unique(Tg[long_]):
        sel = long_[Tg[long_] == t_]
        t_ = int(t_)
        Wq[sel, :K_END] += foot_correction(gg[sel], Wq[sel, :t_], gg[sel] + Mg[sel] - 1.0)
    short = np.nonzero(Tg < K_END + 2)[0]
    for t_ in np.unique(Tg[short]):
        sel = short[Tg[short] == t_]
        t_ = int(t_)
        U = np.concatenate([np.zeros((sel.size, 1)), gg[sel][:, None] + np.arange(t_ - 1)[None, :]],
                           axis=1)
        Wq[sel] = 0.0
        Wq[sel, :t_] = moment_rule_batched(U, gg[sel] + Mg[sel] - 1.0)
    # sample points: t_0 the foot on the diagonal (interpolated along the diagonal nodes (m, m)),
    # t_k (k >= 1) the crossing of column i_f + k - 1 (interpolated along that column)
    idx, w, _ = uniform_interp_stencil(xi0[gi], 0, N, p)
    rows_all.append(np.repeat(node_flat[gi], p + 1))
    cols_all.append((idx * (N + 1) + idx).ravel())
    vals_all.append((h * Wq[:, :1] * w).ravel())
    chunk = max(1, 2_000_000 // (Tmax * (p + 1)))
    for c0 in range(0, gi.size, chunk):
        sl = slice(c0, c0 + chunk)
        nodes = gi[sl]
        cols_ip = i_f[nodes][:, None] + np.arange(Tmax - 1)[None, :]
        live = np.arange(Tmax - 1)[None, :] < (T[nodes] - 1)[:, None]
        cols_ip = np.where(live, cols_ip, np.minimum(cols_ip, N))
        eta = jj[nodes][:, None] + r * (ii[nodes][:, None] - cols_ip)
        eta = np.where(np.abs(eta - np.round(eta)) < 1e-9, np.round(eta), eta)
        eta = np.clip(eta, 0.0, cols_ip)
        idx, w, valid = uniform_interp_stencil(eta, 0, cols_ip, p)
        # next to the diagonal R_l ~ (x - y)^{3/2}: least-squares fit in the mixed-power span on
        # the top K_FIT nodes of the column instead of a polynomial (r != 1 only: for r = 1 the
        # crossings are nodes)
        tdist = cols_ip - eta
        sing = live & (tdist < 4.0) & (np.abs(tdist - np.round(tdist)) > 1e-9) & (cols_ip >= K_FIT)
        if np.any(sing):
            wf = muntz_fit_weights(tdist[sing])  # (ns, K_FIT)
            pad = K_FIT - (p + 1)
            idx = np.concatenate([idx, np.zeros(idx.shape[:2] + (pad,), dtype=idx.dtype)], axis=2)
            w = np.concatenate([w, np.zeros(w.shape[:2] + (pad,))], axis=2)
            valid = np.concatenate([valid, np.zeros(valid.shape[:2] + (pad,), dtype=bool)], axis=2)
            idx[sing] = cols_ip[sing][:, None] - np.arange(K_FIT)[None, :]
            w[sing] = wf
            valid[sing] = True
        vv = h * Wq[sl, 1:, None] * w
        keep = (vv != 0.0) & valid & live[..., None]
        rows_all.append(np.broadcast_to(node_flat[nodes][:, None, None], vv.shape)[keep])
        cols_all.append((cols_ip[:, :, None] * (N + 1) + idx)[keep])
        vals_all.append(vv[keep])
    # --- short characteristics: Gauss–Legendre with lattice interpolation
    bad = np.nonzero(~good)[0]
    if bad.size:
        seg, fl, w = _gauss_segment_entries(N, p, xi0[bad], xi0[bad], ii[bad].astype(float),
                                            jj[bad].astype(float))
        rows_all.append(node_flat[bad][seg])
        cols_all.append(fl)
        vals_all.append(h * w)
    rows = np.concatenate(rows_all) if rows_all else np.zeros(0, dtype=np.int64)
    cols = np.concatenate(cols_all) if cols_all else np.zeros(0, dtype=np.int64)
    vals = np.concatenate(vals_all) if vals_all else np.zeros(0)
    Lop = sp.csr_matrix((vals, (rows, cols)), shape=((N + 1) ** 2, (N + 1) ** 2))
    Lop.sum_duplicates()
    x0 = np.full((N + 1, N + 1), np.nan)
    x0[ii, jj] = xi0
    return readonly((Lop, x0))


def integrate_diagonals_from(R: np.ndarray, k0: np.ndarray, p: int, h: float, istar: int,
                             k_frozen: np.ndarray) -> np.ndarray:
    """As :func:`integrate_diagonals`, but diagonals starting in the frozen region x <= x_istar
    restart from their frozen node on column istar:
    ``k(x, y) = k(x*, x* - d) + int_{x*}^{x} R_k(s, s - d) ds`` (d = x - y < x*).

    Parameters
    ----------
    R : numpy.ndarray
        R_k on D, ``R[i, j] = R_k(x_i, y_j)``, shape (N+1, N+1).
    k0 : numpy.ndarray
        The data k(x_d, 0) of (kerKb), d = 0..N, shape (N+1,).
    p : int
        The polynomial degree of the composite rule.
    h : float
        The grid step.
    istar : int
        The column index of x* (the frozen region is x <= x_istar).
    k_frozen : numpy.ndarray
        k on D, shape (N+1, N+1), whose column ``istar`` gives the restart values.

    Returns
    -------
    numpy.ndarray
        k on D, shape (N+1, N+1), zero above the diagonal.
    """
    N = R.shape[0] - 1
    out, C = _integrate_diagonals(R, k0, p, h)
    d = np.arange(istar)
    mb = istar - d  # frozen node on column istar
    m = np.arange(N + 1)[None, :]
    sel = (m >= mb[:, None]) & (m <= (N - d)[:, None])
    start = k_frozen[istar, istar - d]  # k(x*, x* - d)
    vals = start[:, None] + C[d] - C[d, mb][:, None]
    dd, mm = np.nonzero(sel)
    out[dd + mm, mm] = vals[dd, mm]
    return out


@lru_cache(maxsize=8)
def l_restart_operator(N: int, r: float, p: int, istar: int):
    """Characteristics of nodes x_i > x_istar whose foot lies in the frozen region x0 < x_istar:
    ``l(x, y) = l(x*, y_b) + int_{x*}^{x} R_l(s, y + r (x - s)) ds``, y_b = y + r (x - x*).

    Returns ``(nodes_i, nodes_j, yb, Lop)``: the restart nodes, the crossing height y_b (index
    units) on column istar, and the sparse map (index units) of R_l to the integral.  The list
    nodes are the columns istar..i (uniform) plus forward crossings; composite rule (both ends
    regular), samples interpolated along the columns as in :func:`l_characteristic_operator`.

    Parameters
    ----------
    N : int
        The number of intervals of the grid (nodes 0..N on each axis).
    r : float
        The slope ratio r = eps2/eps1 of the l-characteristics dy/dx = -r.
    p : int
        The polynomial degree of the rules and interpolation stencils.
    istar : int
        The column index of x* (the frozen region is x < x_istar).

    Returns
    -------
    tuple
        ``(nodes_i, nodes_j, yb, Lop)``, read-only; ``Lop`` of shape ((N+1)^2, (N+1)^2) with
        rows at the flat indices ``i (N+1) + j`` of the restart nodes.
    """
    ii, jj = np.nonzero(np.tril(np.ones((N + 1, N + 1), dtype=bool), -1))
    xi0 = _foot(N, r, ii, jj)
    sel = (ii > istar) & (xi0 < istar)
    ii, jj = ii[sel], jj[sel]
    yb = jj + r * (ii - istar)
    M = ii - istar  # intervals in [x*, x]
    Fmax = p
    Fav = np.minimum.reduce([np.full(ii.shape, Fmax), N - ii,
                             np.floor((jj + 1e-9) / r).astype(np.int64)])
    # backward crossings (columns < istar, the characteristic still below the diagonal) so that
    # the first intervals have centred stencils
    Bav = np.minimum(p, np.floor((istar - yb) / (1.0 + r) + 1e-9).astype(np.int64))
    Bav = np.minimum(Bav, istar)
    T = Bav + M + 1 + Fav
    rows_all, cols_all, vals_all = [], [], []
    node_flat = ii * (N + 1) + jj
    key = (T * 1000 + M) * 100 + Bav
    for t_ in np.unique(key):
        s_ = np.nonzero(key == t_)[0]
        Tg, Mg, Bg = int(T[s_[0]]), int(M[s_[0]]), int(Bav[s_[0]])
        deg = min(p, Tg - 1)
        om = omega_table(deg)
        ks = Bg + np.arange(Mg)  # list intervals inside [x*, x]
        st = np.clip(ks - centre(deg), 0, Tg - 1 - deg)
        w = np.zeros(Tg)
        for q in range(deg + 1):
            np.add.at(w, st + q, om[ks - st, q])
        cols_ip = istar - Bg + np.arange(Tg)[None, :] + 0 * s_[:, None]
        eta = jj[s_][:, None] + r * (ii[s_][:, None] - cols_ip)
        eta = np.where(np.abs(eta - np.round(eta)) < 1e-9, np.round(eta), eta)
        eta = np.clip(eta, 0.0, cols_ip)
        idx, wi, valid = uniform_interp_stencil(eta, 0, cols_ip, p)
        tdist = cols_ip - eta
        sing = (tdist < 4.0) & (np.abs(tdist - np.round(tdist)) > 1e-9) & (cols_ip >= K_FIT)
        if np.any(sing):
            pad = K_FIT - (p + 1)
            idx = np.concatenate([idx, np.zeros(idx.shape[:2] + (pad,), dtype=idx.dtype)], axis=2)
            wi = np.concatenate([wi, np.zeros(wi.shape[:2] + (pad,))], axis=2)
            valid = np.concatenate([valid, np.zeros(valid.shape[:2] + (pad,), dtype=bool)], axis=2)
            idx[sing] = cols_ip[sing][:, None] - np.arange(K_FIT)[None, :]
            wi[sing] = muntz_fit_weights(tdist[sing])
            valid[sing] = True
        vv = w[None, :, None] * wi
        keep = (vv != 0.0) & valid
        rows_all.append(np.broadcast_to(node_flat[s_][:, None, None], vv.shape)[keep])
        cols_all.append((cols_ip[:, :, None] * (N + 1) + idx)[keep])
        vals_all.append(vv[keep])
    rows = np.concatenate(rows_all) if rows_all else np.zeros(0, dtype=np.int64)
    cols = np.concatenate(cols_all) if cols_all else np.zeros(0, dtype=np.int64)
    vals = np.concatenate(vals_all) if vals_all else np.zeros(0)
    Lop = sp.csr_matrix((vals, (rows, cols)), shape=((N + 1) ** 2, (N + 1) ** 2))
    Lop.sum_duplicates()
    return readonly((ii, jj, yb, Lop))
