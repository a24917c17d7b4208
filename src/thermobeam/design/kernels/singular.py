"""Quadrature weights that stay high order for integrands with half-integer power expansions.

Why: the moving point source of (kerP) crosses the Dirichlet wall at the corner (0, 0), so
p_y(x, 0) = c0 + c1 sqrt(x) + c2 x + ... (docs/theory/controller_kernels.md §6).  Through
(kerGma) and (kerKb) this gives gamma, k(x, 0), hence k(x, y) ~ (x - y)^{3/2},
l ~ (x - y)^{5/2}, H ~ (x - y)^{3/2} along the diagonal of D and x^{3/2}, x^{5/2}, ... at x = 0
in every 1-D quantity.  A polynomial-based rule integrates t^{3/2} near an end point with an
O(h^{5/2}) error (Navot's generalised Euler–Maclaurin expansion), which on the blade
(p2 mu2(0) = -10, growth e^7) limited the whole solver to order ~2.2.

Remedy (universal weights, no knowledge of the coefficients): at an end point where the
integrand behaves like ``sum_beta c_beta t^beta`` with beta in :data:`EXPONENTS` =
{0, 1, 3/2, 2, 5/2, 3, 7/2, 4, 5}, replace the end pattern of the composite rule by weights
``1 + a_m`` (m = 0..K-1 nodes from the end) with

    sum_m a_m m^beta = -zeta(-beta)      (beta > 0),      sum_m a_m = -1/2      (beta = 0),

the minimum-norm solution for K = 13 nodes (Navot / Lyness end corrections; for integer beta
these are the Gregory conditions).  Rules on short ranges are the minimum-norm weights exact on
the same span.  All tables are computed once in 40-digit decimal arithmetic, in a local
decimal context (:func:`decimal_context`: the caller's decimal settings are never changed), and
handed out read-only.
"""

from __future__ import annotations

from decimal import Context, Decimal, localcontext
from functools import cache

import numpy as np
from scipy.special import zeta

#: Exponents of the end-point expansion that the corrected rules integrate exactly.
EXPONENTS = (0.0, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0)
#: Nodes carrying the end correction.
K_END = 13

#: Digits of the decimal arithmetic of the tables.
DECIMAL_PRECISION = 40
_CONTEXT = Context(prec=DECIMAL_PRECISION)


def decimal_context():
    """``with decimal_context(): ...`` runs the block in a copy of the tables' decimal context
    (:data:`DECIMAL_PRECISION` digits, the default rounding); the thread's own context is
    restored on exit."""
    return localcontext(_CONTEXT)


def decimal_pow(a: Decimal, b: float) -> Decimal:
    """``a ** b`` for a >= 0 in the tables' precision (cached).

    Parameters
    ----------
    a : decimal.Decimal
        The base, >= 0.
    b : float
        The exponent (``0 ** 0`` is 1; half-integer powers by an exact square root).

    Returns
    -------
    decimal.Decimal
        ``a ** b`` to :data:`DECIMAL_PRECISION` digits.
    """
    return _pow_cached(str(a), float(b))


@cache
def _pow_cached(a: str, b: float) -> Decimal:
    with decimal_context():
        a = Decimal(a)
        if a == 0:
            return Decimal(1) if b == 0 else Decimal(0)
        if b == int(b):
            return a ** int(b)
        if 2 * b == int(2 * b):  # half-integer powers: exact square root
            return a ** int(b - 0.5) * a.sqrt()
        return (a.ln() * Decimal(repr(b))).exp()


def _decimal_solve(M: list[list[Decimal]], rhs: list[list[Decimal]]) -> list[list[Decimal]]:
    """X with M X = rhs (M: n x n, rhs: n x r) by Gauss-Jordan with partial pivoting in decimal
    arithmetic (call it inside :func:`decimal_context`)."""
    n, r = len(M), len(rhs[0])
    A = [M[i][:] + rhs[i][:] for i in range(n)]
    for i in range(n):
        piv = max(range(i, n), key=lambda rr: abs(A[rr][i]))
        A[i], A[piv] = A[piv], A[i]
        for rr in range(n):
            if rr != i and A[rr][i] != 0:
                f = A[rr][i] / A[i][i]
                A[rr] = [A[rr][k] - f * A[i][k] for k in range(n + r)]
    return [[A[i][n + j] / A[i][i] for j in range(r)] for i in range(n)]


def decimal_min_norm(V: list[list[Decimal]], c: list[Decimal]) -> list[Decimal]:
    """Minimum-norm solution of V a = c (V: n x K, n <= K) in decimal arithmetic (call it inside
    :func:`decimal_context`): a = V^T y with (V V^T) y = c.

    Parameters
    ----------
    V : list of list of decimal.Decimal
        The n x K matrix (rows of length K), of full row rank.
    c : list of decimal.Decimal
        The right-hand side, n entries.

    Returns
    -------
    list of decimal.Decimal
        a, K entries.
    """
    n, K = len(V), len(V[0])
    G = [[sum(V[i][k] * V[j][k] for k in range(K)) for j in range(n)] for i in range(n)]
    y = [row[0] for row in _decimal_solve(G, [[ci] for ci in c])]
    return [sum(V[i][k] * y[i] for i in range(n)) for k in range(K)]


@cache
def end_correction(exponents: tuple = EXPONENTS, K: int = K_END) -> np.ndarray:
    """``a[m]``, m = 0..K-1 (m counted from the singular end): weights there are ``1 + a[m]``.

    Parameters
    ----------
    exponents : tuple of float, default EXPONENTS
        The exponents beta of the span {t^beta}.
    K : int, default K_END
        The number of nodes carrying the correction (K >= len(exponents)).

    Returns
    -------
    numpy.ndarray
        a, shape (K,), read-only.
    """
    with decimal_context():
        m = [Decimal(i) for i in range(K)]
        V = [[decimal_pow(mm, b) for mm in m] for b in exponents]
        c = [Decimal("-0.5") if b == 0 else Decimal(repr(float(-zeta(-b)))) for b in exponents]
        a = decimal_min_norm(V, c)
        out = np.array([float(v) for v in a])
        out.setflags(write=False)
        return out


@cache
def moment_rule(positions: tuple, a: float, b: float, exponents: tuple = EXPONENTS) -> np.ndarray:
    """Min-norm weights on ``positions`` (distances t >= 0 from the singular point) such that
    ``sum_k w_k t_k^beta = int_a^b t^beta dt`` for the exponents (truncated to len(positions)).

    Parameters
    ----------
    positions : tuple of float
        The nodes' distances t >= 0 from the singular point (distinct).
    a, b : float
        The limits of integration, distances >= 0 from the singular point.
    exponents : tuple of float, default EXPONENTS
        The exponents beta of the span {t^beta}.

    Returns
    -------
    numpy.ndarray
        The weights, shape (len(positions),), read-only.
    """
    with decimal_context():
        ex = exponents[: len(positions)]
        t = [Decimal(repr(float(v))) for v in positions]
        A, B = Decimal(repr(float(a))), Decimal(repr(float(b)))
        V = [[decimal_pow(tk, e) for tk in t] for e in ex]
        c = [(decimal_pow(B, e + 1) - decimal_pow(A, e + 1)) / Decimal(repr(e + 1.0)) for e in ex]
        w = decimal_min_norm(V, c)
        out = np.array([float(v) for v in w])
        out.setflags(write=False)
        return out


def foot_correction(g: np.ndarray, list_weights: np.ndarray, upper: np.ndarray,
                    exponents: tuple = EXPONENTS) -> np.ndarray:
    """Correction ``dw`` (C, K) of the first K weights of characteristic rules with nodes
    u_0 = 0 (the foot, the singular point), u_k = g + k - 1 (k >= 1) for ``int_0^upper``:
    ``list_weights`` (C, T) is polynomially exact; with ``dw`` added the rule is also exact for
    u^beta, beta in ``exponents``.  The defect is evaluated directly in the scaled variable
    u / upper (values O(1), defects O(h^{beta+1}), no cancellation problem), and dw is the
    minimum-norm solution (QR, batched over rows).

    Parameters
    ----------
    g : numpy.ndarray
        The first gap of each rule, shape (C,), in (0, 1].
    list_weights : numpy.ndarray
        The polynomially exact weights, shape (C, T), on the nodes u_0..u_{T-1}.
    upper : numpy.ndarray
        The upper limit of each integral, shape (C,), > 0.
    exponents : tuple of float, default EXPONENTS
        The exponents beta of the span {t^beta}.

    Returns
    -------
    numpy.ndarray
        dw, shape (C, min(K_END, T)).
    """
    g = np.asarray(g, dtype=float)
    upper = np.asarray(upper, dtype=float)
    C, T = list_weights.shape
    K = min(K_END, T)
    ex = np.array(exponents)
    u = np.concatenate([np.zeros((C, 1)), g[:, None] + np.arange(T - 1)[None, :]], axis=1)
    v = u / upper[:, None]
    V = v[:, None, :] ** ex[None, :, None]  # (C, n, T); 0^0 = 1
    e = 1.0 / (ex + 1.0) - np.einsum("cnt,ct->cn", V, list_weights) / upper[:, None]
    A = V[:, :, :K]
    Qm, R = np.linalg.qr(np.transpose(A, (0, 2, 1)))  # (C, K, n), (C, n, n)
    z = np.linalg.solve(np.transpose(R, (0, 2, 1)), e[..., None])[..., 0]
    return np.einsum("ckn,cn->ck", Qm, z) * upper[:, None]


def moment_rule_batched(U: np.ndarray, b: np.ndarray, exponents: tuple = EXPONENTS
                        ) -> np.ndarray:
    """Batched min-norm weights ``w[c, k]`` with ``sum_k w u_k^beta = int_0^b u^beta du``.

    ``U`` (C, T): node distances from the singular point (u >= 0, distinct), ``b`` (C,): upper
    limit.  Exponents are truncated to T.  Rows are scaled by the largest distance and solved
    by QR (backward stable) in double precision.

    Parameters
    ----------
    U : numpy.ndarray
        The node distances from the singular point, shape (C, T).
    b : numpy.ndarray
        The upper limits, shape (C,).
    exponents : tuple of float, default EXPONENTS
        The exponents beta of the span {t^beta}.

    Returns
    -------
    numpy.ndarray
        w, shape (C, T).
    """
    U = np.asarray(U, dtype=float)
    b = np.asarray(b, dtype=float)
    _, T = U.shape
    ex = np.array(exponents[:T])
    scale = np.max(U, axis=1)
    Us = U / scale[:, None]
    A = Us[:, None, :] ** ex[None, :, None]  # (C, n, T)
    bs = b / scale
    rhs = bs[:, None] ** (ex + 1.0) / (ex + 1.0)  # int_0^{b/scale} v^beta dv
    Qm, R = np.linalg.qr(np.transpose(A, (0, 2, 1)))
    z = np.linalg.solve(np.transpose(R, (0, 2, 1)), rhs[..., None])[..., 0]
    return np.einsum("ckn,cn->ck", Qm, z) * scale[:, None]


@cache
def muntz_inverse(exponents: tuple = EXPONENTS) -> np.ndarray:
    """``Minv`` with ``w(t) = Minv @ phi(t)`` the interpolation weights on nodes t = 0..n-1
    for the span {t^beta}, phi(t) = (t^beta)_beta (decimal inversion, then float).

    Parameters
    ----------
    exponents : tuple of float, default EXPONENTS
        The exponents beta of the span {t^beta}.

    Returns
    -------
    numpy.ndarray
        Minv, shape (n, n) with n = len(exponents) (rows beta, columns nodes), read-only.
    """
    with decimal_context():
        n = len(exponents)
        M = [[decimal_pow(Decimal(k), e) for e in exponents] for k in range(n)]  # M[k][beta]
        # I(t) = phi(t)^T M^{-1} f: store M^{-1} (rows beta, columns nodes)
        eye = [[Decimal(int(i == j)) for j in range(n)] for i in range(n)]
        out = np.array([[float(v) for v in row] for row in _decimal_solve(M, eye)])
        out.setflags(write=False)
        return out


#: Nodes of the least-squares fit used for interpolation next to a singular line.
K_FIT = 14


@cache
def muntz_pinv(exponents: tuple = EXPONENTS, K: int = K_FIT) -> np.ndarray:
    """Pseudo-inverse ``(M^T M)^{-1} M^T`` (beta x K) of M[k, beta] = k^beta, k = 0..K-1.

    Parameters
    ----------
    exponents : tuple of float, default EXPONENTS
        The exponents beta of the span {t^beta}.
    K : int, default K_FIT
        The number of nodes of the fit (K >= len(exponents)).

    Returns
    -------
    numpy.ndarray
        The pseudo-inverse, shape (len(exponents), K), read-only.
    """
    with decimal_context():
        n = len(exponents)
        M = [[decimal_pow(Decimal(k), e) for e in exponents] for k in range(K)]
        G = [[sum(M[k][a] * M[k][b] for k in range(K)) for b in range(n)] for a in range(n)]
        A = [G[i][:] + [M[k][i] for k in range(K)] for i in range(n)]
        for i in range(n):
            piv = max(range(i, n), key=lambda rr: abs(A[rr][i]))
            A[i], A[piv] = A[piv], A[i]
            for rr in range(n):
                if rr != i and A[rr][i] != 0:
                    f = A[rr][i] / A[i][i]
                    A[rr] = [A[rr][k] - f * A[i][k] for k in range(n + K)]
        out = np.array([[float(A[i][n + k] / A[i][i]) for k in range(K)] for i in range(n)])
        out.setflags(write=False)
        return out


def muntz_fit_weights(t: np.ndarray, exponents: tuple = EXPONENTS, K: int = K_FIT) -> np.ndarray:
    """Weights (..., K) on the nodes 0..K-1 (distances from a singular line) of the least-squares
    fit in the span {t^beta} evaluated at distance t: exact on the span, Lebesgue constant ~20
    (interpolation on n = 9 nodes would have ~250).

    Parameters
    ----------
    t : numpy.ndarray
        The distances from the singular line at which to evaluate (negative ones count as 0).
    exponents : tuple of float, default EXPONENTS
        The exponents beta of the span {t^beta}.
    K : int, default K_FIT
        The number of nodes of the fit.

    Returns
    -------
    numpy.ndarray
        The weights, shape ``t.shape + (K,)``.
    """
    t = np.asarray(t, dtype=float)
    ex = np.array(exponents)
    phi = np.where(ex == 0, 1.0, np.maximum(t, 0.0)[..., None] ** ex)
    return phi @ muntz_pinv(exponents, K)
