"""The general class of mixed hyperbolic–parabolic–ODE systems, eqs. (gsz)–(gxd) of the paper.

.. math::

    \\dot z &= c_0 z + c_z \\xi(1) + U                                         && (gsz)\\\\
    \\varepsilon_1 \\eta_t &= -\\eta_x + c_1 \\xi + D_1 X + \\int_0^x f_{12}\\xi
        + g_1 \\xi(0) + \\int_0^x f_{11} \\eta + \\mu_1 u + \\int_0^x f_{13} u
        + G_1 d  && (gseta)\\\\
    \\varepsilon_2 \\xi_t &= \\xi_x + c_2 \\eta + D_2 X + \\int_0^x f_{22}\\xi
        + g_2 \\xi(0) + \\int_0^x f_{21} \\eta + \\mu_2 u + \\int_0^x f_{23} u
        + G_2 d  && (gsxi)\\\\
    \\xi(1) &= -q_1 \\eta(1) + q_0 z,\\qquad \\eta(0) = \\xi(0) + C X  && (gsxib, gsetab)\\\\
    \\dot X &= A X + B \\xi(0),\\qquad u_t = \\kappa_0 u_{xx}                     && (gsx, gxu)\\\\
    u(0) &= q d + \\acute p_2 X,\\quad u(1) = 0,\\qquad \\dot d = A_d d           && (gxub, gxd)

Names follow the paper except where it reuses a symbol: the scalar ``c_1`` of (gsz) is ``cz``
(the function c_1(x) keeps the name ``c1``), and acute p_2 is ``p2``.  Index convention of the
f_ij: row 1 is the eta-equation, row 2 the xi-equation; column 1 multiplies eta, 2 xi, 3 u.

Shapes (the paper's row/column conventions): X in R^n, d in R^m; ``A`` (n, n), ``B`` (n, 1),
``C`` and ``p2`` (1, n), each ``D_i(x)`` (1, n), ``Ad`` (m, m), ``q`` and each ``G_i(x)`` (1, m).

Coefficient functions may be given as callables (vectorised in x, or in (x, y) for the f_ij) or
as constants; one left out is zero.  The constructor checks structure only: every constant and
matrix real (complex values, strings and bools are refused, never truncated or cast), of the
paper's shape, finite; every coefficient function finite and of the right shape on a probe
grid; and each later call of a coefficient callable must return real numbers of the right
shape.  Each design step checks the assumption it needs (:meth:`MixedSystem.check_gain`,
:meth:`MixedSystem.require_controllable`, ...).  :meth:`MixedSystem.fingerprint` hashes the
content, the key of every design cache (:func:`thermobeam.model.fingerprint.design_key`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from thermobeam._core.gridops import chebyshev_lobatto
from thermobeam._core.validation import COEFFICIENT_MAX, real, real_array
from thermobeam._core.validation import poles as valid_poles
from thermobeam.errors import ParameterError

ScalarFn = Callable[[np.ndarray], np.ndarray]
KernelFn = Callable[[np.ndarray, np.ndarray], np.ndarray]

SCALAR_FUNCTIONS = ("c1", "c2", "g1", "g2", "mu1", "mu2")
ROW_FUNCTIONS = {"D1": "n", "D2": "n", "G1": "m", "G2": "m"}
KERNEL_FUNCTIONS = ("f11", "f12", "f13", "f21", "f22", "f23")
CONSTANT_FIELDS = ("eps1", "eps2", "kappa0", "q0", "q1", "c0", "cz")
MATRIX_FIELDS = ("A", "B", "C", "p2", "q", "Ad")

_PROBE_X = np.linspace(0.0, 1.0, 17)


#: Probe set of :meth:`MixedSystem.fingerprint`: Chebyshev–Lobatto points, which contain both
#: ends (where the boundary conditions act) and cluster there; the f_ij on the tensor set.
FINGERPRINT_X = chebyshev_lobatto(128)
FINGERPRINT_XY = tuple(np.meshgrid(chebyshev_lobatto(32), chebyshev_lobatto(32), indexing="ij"))

_KIND_NAMES = {"c": "complex values", "b": "booleans", "U": "strings", "S": "strings",
               "O": "non-numeric objects"}


def _real_values(name: str, out: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A coefficient callable's result as a float array of ``shape``.

    Complex, boolean, string or object results are refused rather than cast (a cast would drop
    the imaginary part without a word); a result that does not broadcast to ``shape`` names the
    shape it had.
    """
    try:
        a = np.asarray(out)
    except ValueError:  # ragged nested sequences
        raise ParameterError(name, "callable must return real numbers, returned a ragged "
                             "sequence") from None
    if a.dtype.kind not in "iuf":
        what = _KIND_NAMES.get(a.dtype.kind, f"values of dtype {a.dtype}")
        raise ParameterError(name, f"callable must return real numbers, returned {what}")
    try:
        return np.array(np.broadcast_to(a, shape), dtype=float)
    except ValueError:
        raise ParameterError(name, f"callable must return shape {shape} (or one that "
                             f"broadcasts to it), returned shape {a.shape}") from None


class _Scalar:
    """A scalar coefficient function of x, vectorised, from a callable or a constant."""

    def __init__(self, name: str, f: Any):
        self.name = name
        self.constant = None if callable(f) else real(name, f)
        self._f = f

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.constant is not None:
            return np.full(x.shape, self.constant)
        return _real_values(self.name, self._f(x), x.shape)

    def __repr__(self) -> str:
        return f"{self.name}={self.constant if self.constant is not None else self._f!r}"


class _Row:
    """A row-vector coefficient function x -> (..., k), from a callable or a constant."""

    def __init__(self, name: str, f: Any, k: int):
        self.name = name
        self.k = k
        self.constant = None if callable(f) else real_array(name, f, (1, k))[0]
        self._f = f

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.constant is not None:
            return np.broadcast_to(self.constant, x.shape + (self.k,)).copy()
        out = self._f(x)
        if self.k == 1 and np.shape(out) == x.shape:
            out = np.asarray(out)[..., None]
        return _real_values(self.name, out, x.shape + (self.k,))


class _Kernel:
    """A coefficient kernel (x, y) -> scalar, vectorised, from a callable or a constant."""

    def __init__(self, name: str, f: Any):
        self.name = name
        self.constant = None if callable(f) else real(name, f)
        self._f = f

    def __call__(self, x, y) -> np.ndarray:
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        if self.constant is not None:
            return np.full(x.shape, self.constant)
        return _real_values(self.name, self._f(x, y), x.shape)


def _square(name: str, value: Any) -> np.ndarray:
    """A real square matrix (a scalar is (1, 1))."""
    a = np.atleast_2d(real_array(name, value, coefficient=True))
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] < 1:
        raise ParameterError(name, "must be a square real matrix of size >= 1", value)
    return a


def format_eigenvalues(lam: np.ndarray) -> str:
    """Eigenvalues as a short list for an error message (real ones without "+0j").

    Parameters
    ----------
    lam : array_like
        The eigenvalues (real or complex).

    Returns
    -------
    str
        ``"[a, b+cj, ...]"``, each number to 6 significant digits.
    """
    parts = [f"{z.real:.6g}" if z.imag == 0 else f"{z.real:.6g}{z.imag:+.6g}j"
             for z in np.asarray(lam, dtype=complex)]
    return "[" + ", ".join(parts) + "]"


@dataclass
class MixedSystem:
    """A member of the class (gsz)–(gxd); see the module docstring for the equations.

    Parameters are the paper's names (``cz`` is the scalar c_1 of (gsz), ``p2`` is acute p_2).
    """

    eps1: float
    eps2: float
    kappa0: float
    q0: float
    q1: float
    A: Any
    B: Any
    C: Any
    p2: Any
    q: Any
    Ad: Any
    c0: float = 0.0
    cz: float = 0.0
    c1: Any = 0.0
    c2: Any = 0.0
    g1: Any = 0.0
    g2: Any = 0.0
    mu1: Any = 0.0
    mu2: Any = 0.0
    D1: Any = None
    D2: Any = None
    G1: Any = None
    G2: Any = None
    f11: Any = 0.0
    f12: Any = 0.0
    f13: Any = 0.0
    f21: Any = 0.0
    f22: Any = 0.0
    f23: Any = 0.0
    name: str = "mixed system"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # (gsz)–(gxd): eps1, eps2, kappa0 > 0 and q1 != 0 (the paper's standing assumptions)
        self.eps1 = real("eps1", self.eps1, positive=True, coefficient=True)
        self.eps2 = real("eps2", self.eps2, positive=True, coefficient=True)
        self.kappa0 = real("kappa0", self.kappa0, positive=True, coefficient=True)
        self.q0 = real("q0", self.q0, coefficient=True)
        self.q1 = real("q1", self.q1, nonzero=True, coefficient=True)
        self.c0 = real("c0", self.c0, coefficient=True)
        self.cz = real("cz", self.cz, coefficient=True)
        self.A = _square("A", self.A)
        n = self.A.shape[0]
        self.B = real_array("B", self.B, (n, 1), coefficient=True)
        self.C = real_array("C", self.C, (1, n), coefficient=True)
        self.p2 = real_array("p2", self.p2, (1, n), coefficient=True)
        self.Ad = _square("Ad", self.Ad)
        m = self.Ad.shape[0]
        self.q = real_array("q", self.q, (1, m), coefficient=True)
        for name in SCALAR_FUNCTIONS:
            setattr(self, name, _Scalar(name, getattr(self, name)))
        dims = {"n": n, "m": m}
        for name, dim in ROW_FUNCTIONS.items():
            value = getattr(self, name)
            setattr(self, name, _Row(name, np.zeros(dims[dim]) if value is None else value,
                                     dims[dim]))
        for name in KERNEL_FUNCTIONS:
            setattr(self, name, _Kernel(name, getattr(self, name)))
        self._probe()

    @property
    def n(self) -> int:
        """Dimension of X."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Dimension of d."""
        return self.Ad.shape[0]

    def _probe(self) -> None:
        """Evaluate every coefficient function on a probe grid: shape and finiteness.

        Scalar and row functions are also called with a 2-D x, as the kernel solvers do."""
        x = _PROBE_X
        X, Y = np.meshgrid(x, x, indexing="ij")
        dims = {"n": self.n, "m": self.m}
        for name in SCALAR_FUNCTIONS:
            for arg in (x, X):
                _check_values(name, getattr(self, name), (arg,), arg.shape)
        for name, dim in ROW_FUNCTIONS.items():
            for arg in (x, X):
                _check_values(name, getattr(self, name), (arg,), arg.shape + (dims[dim],))
        for name in KERNEL_FUNCTIONS:
            _check_values(name, getattr(self, name), (X, Y), X.shape)

    def fingerprint(self) -> str:
        """SHA-256 (hex) of the system's content: what every design step depends on.

        Hashed, as float64 bytes in a fixed order: n, m, the constants eps1 ... cz, the matrices
        A, B, C, p2, q, Ad, and every coefficient function sampled on a fixed probe set
        (:data:`FINGERPRINT_X`, 129 Chebyshev–Lobatto points, for c_i, g_i, mu_i, D_i, G_i;
        the 33 x 33 tensor set :data:`FINGERPRINT_XY` for the f_ij).  So two systems built
        separately from equal data have equal fingerprints, and any change of a coefficient
        (even one that leaves the gain K unchanged, such as f22 or mu1) changes it.  ``name``
        and ``meta`` are labels and are left out.  Two coefficient functions that agree at
        every probe point but differ between them are not told apart.  The fingerprint is a
        cache key within one installation (numpy's elementary functions may differ in the last
        bit between builds), not a persistent identifier.
        """
        h = hashlib.sha256(b"thermobeam.MixedSystem.fingerprint/1")

        def put(name: str, values: Any) -> None:
            # + 0.0 turns -0.0 into 0.0: equal numbers, equal bytes
            a = np.asarray(values, dtype=float) + 0.0
            h.update(f"\0{name}{a.shape}".encode())
            h.update(a.astype("<f8").tobytes())

        put("n,m", [self.n, self.m])
        for name in CONSTANT_FIELDS + MATRIX_FIELDS:
            put(name, getattr(self, name))
        x = FINGERPRINT_X
        dims = {"n": self.n, "m": self.m}
        for name in SCALAR_FUNCTIONS:
            put(name, _check_values(name, getattr(self, name), (x,), x.shape))
        for name, dim in ROW_FUNCTIONS.items():
            put(name, _check_values(name, getattr(self, name), (x,), x.shape + (dims[dim],)))
        X, Y = FINGERPRINT_XY
        for name in KERNEL_FUNCTIONS:
            put(name, _check_values(name, getattr(self, name), (X, Y), X.shape))
        return h.hexdigest()

    # --- assumptions needed by later design steps -------------------------------------------
    def require_controllable(self) -> None:
        """Assumption 2, first part: (A, B) controllable (needed by pole placement of K)."""
        _require_rank("(A, B)", "controllable", _ctrb(self.A, self.B), self.n)

    def require_observable(self) -> None:
        """Assumption 2, second part: (A, C) and (Ad, q) observable (needed by the observer)."""
        _require_rank("(A, C)", "observable", _ctrb(self.A.T, self.C.T), self.n)
        _require_rank("(Ad, q)", "observable", _ctrb(self.Ad.T, self.q.T), self.m)

    def check_gain(self, K: Any, key: str = "K") -> np.ndarray:
        """K as a real (1, n) row with A + B K Hurwitz, as the target ODE (gstx)
        ``Xdot = (A + B K) X + B beta(0)`` needs (sign convention gamma(0) = -K, (kerLGmab)).

        A vector of n entries is accepted for (1, n); complex, NaN, inf, strings and other
        shapes are refused, naming ``key``.

        Parameters
        ----------
        K : array_like
            The gain, shape (1, n) or n entries.
        key : str, default "K"
            How errors name ``K``.

        Returns
        -------
        numpy.ndarray
            K as a float array, shape (1, n).

        Raises
        ------
        ParameterError
            If K is not a real finite (1, n) row or A + B K is not Hurwitz.
        """
        K = real_array(key, K, (1, self.n))
        lam = np.linalg.eigvals(self.A + self.B @ K)
        if not np.all(lam.real < 0):
            raise ParameterError(key, "A + B K must be Hurwitz (gstx); eig(A + B K) = "
                                 f"{format_eigenvalues(lam)}")
        return K

    def require_assumption1(self, tol: float = 1e-9) -> None:
        """Assumption 1 (asm ``d(t)``): Ad diagonalisable with all eigenvalues on the imaginary
        axis (needed by the observer of d, (obd)).

        Parameters
        ----------
        tol : float, default 1e-9
            An eigenvalue counts as off the imaginary axis when its real part exceeds ``tol``
            times max(1, the largest eigenvalue modulus).

        Raises
        ------
        ParameterError
            If an eigenvalue of Ad is off the imaginary axis, or its eigenvectors are
            numerically dependent (condition number above 1e10).
        """
        lam, V = np.linalg.eig(self.Ad)
        off = np.abs(lam.real) > tol * max(1.0, np.abs(lam).max())
        if np.any(off):
            raise ParameterError(
                "Ad", "Assumption 1 needs all eigenvalues on the imaginary axis; "
                f"eigenvalues {format_eigenvalues(lam)}")
        if np.linalg.cond(V) > 1e10:
            raise ParameterError("Ad", "Assumption 1 needs Ad diagonalisable (eigenvectors are "
                                 "numerically dependent)")

    def summary(self) -> dict[str, Any]:
        """Constant parameters as plain Python values (for printing and attributes), and under
        ``"functions"`` every coefficient function as :meth:`coefficient_sources` gives it."""
        return {
            "eps1": self.eps1, "eps2": self.eps2, "kappa0": self.kappa0, "q0": self.q0,
            "q1": self.q1, "c0": self.c0, "cz": self.cz, "n": self.n, "m": self.m,
            "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(),
            "p2": self.p2.tolist(), "q": self.q.tolist(), "Ad": self.Ad.tolist(),
            "functions": self.coefficient_sources(),
        }

    def coefficient_sources(self) -> dict[str, Any]:
        """Each coefficient function c1 ... mu2, D1 ... G2, f11 ... f23 as plain values: a
        constant as its number (a row as a list), an expression as its text (anything with a
        ``source``, e.g. a :class:`thermobeam._core.expressions.Expression`; a row of them as a
        list), any other callable as ``"<python function NAME>"``."""
        out: dict[str, Any] = {}
        for name in (*SCALAR_FUNCTIONS, *ROW_FUNCTIONS, *KERNEL_FUNCTIONS):
            fn = getattr(self, name)
            if fn.constant is not None:
                out[name] = np.asarray(fn.constant).tolist()
                continue
            source = getattr(fn._f, "source", None)
            if isinstance(source, str):
                out[name] = source
            elif isinstance(source, (tuple, list)):
                out[name] = [s if isinstance(s, str) else float(s) for s in source]
            else:
                label = getattr(fn._f, "__qualname__", type(fn._f).__name__)
                out[name] = f"<python function {label}>"
        return out


def _check_values(name: str, fn, args, shape) -> np.ndarray:
    """``fn(*args)`` with the shape ``shape`` and finite, or a ParameterError naming ``name``."""
    try:
        with np.errstate(all="ignore"):
            v = fn(*args)
    except ParameterError:
        raise
    except Exception as exc:  # a user callable failed: report which one
        raise ParameterError(name, f"evaluating the coefficient function failed: {exc}") from exc
    v = np.asarray(v)
    if v.shape != shape:
        raise ParameterError(name, f"must evaluate to shape {shape} on the probe grid, "
                             f"got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ParameterError(name, "must be finite on [0, 1] (NaN or inf on the probe grid)")
    if v.size and np.abs(v).max() > COEFFICIENT_MAX:
        raise ParameterError(name, f"must have magnitude <= {COEFFICIENT_MAX:.0e} on [0, 1] "
                             f"(reaches {np.abs(v).max():.3g} on the probe grid; the model is "
                             "dimensionless in the blade's scales, and a larger coefficient is "
                             "outside what its grids and double precision resolve)")
    return v


def place_gain(key: str, A: np.ndarray, B: np.ndarray, poles: Any) -> np.ndarray:
    """G with eig(A - B G) = ``poles`` (python-control's ``place``), for a single-input B.

    ``poles`` (named ``key`` in every error) must be n finite, distinct numbers, complex ones in
    conjugate pairs (:func:`thermobeam._core.validation.poles`), in the open left half-plane (every
    closed loop of the paper must be Hurwitz: A + B K (gstx), A - L_x C and A_d - L_d q (eq:Lz)).
    An exception of python-control / scipy becomes a ParameterError naming ``key``, and so
    does a placement whose eigenvalues miss the requested ones by more than 1e-6 (relative).

    Parameters
    ----------
    key : str
        How errors name ``poles``.
    A : numpy.ndarray
        The (n, n) matrix.
    B : numpy.ndarray
        The (n, 1) input matrix.
    poles : array_like
        The n requested eigenvalues of A - B G.

    Returns
    -------
    numpy.ndarray
        G, shape (1, n).
    """
    import control

    p = valid_poles(key, poles, A.shape[0])
    if np.any(p.real >= 0):
        raise ParameterError(key, "must lie in the open left half-plane (the closed loop must be "
                             "Hurwitz)", poles)
    try:
        G = np.asarray(control.place(A, B, p), dtype=float)
    except Exception as exc:  # python-control / scipy: ValueError, LinAlgError, ...
        raise ParameterError(key, f"pole placement failed: {exc}", poles) from exc
    lam = np.linalg.eigvals(A - B @ G)
    dist = np.abs(lam[:, None] - p[None, :])
    miss = max(dist.min(axis=0).max(), dist.min(axis=1).max())
    if not miss <= 1e-6 * max(1.0, float(np.abs(p).max())):
        raise ParameterError(key, f"pole placement is inaccurate: placed {format_eigenvalues(lam)}",
                             poles)
    return G


def _ctrb(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    import control

    return np.asarray(control.ctrb(A, B))


def _require_rank(pair: str, prop: str, M: np.ndarray, n: int) -> None:
    s = np.linalg.svd(M, compute_uv=False)
    rank = int(np.sum(s > 1e-10 * max(1.0, s[0])))
    if rank < n:
        raise ParameterError(pair, f"must be {prop} (rank {rank} < {n})")
