"""LQR and Kalman baselines on the semi-discrete plant: what a control engineer would pick
instead of backstepping, with the same input U and the same measurements xi(0), C X, u(0).

Plant and conventions.  ``dS/dt = A S + B U`` is the method-of-lines plant of
:class:`~thermobeam.plant.semidiscrete.SemiDiscretePlant` (the general class (gsz)–(gxd) on
x in [0, 1]; xi on the nodes x_0..x_{N-1}, eta on x_1..x_N, u on x_1..x_{N-1}, then z, X, d).
``U`` enters (gsz) with + (B is the z row), so a law ``U = F S`` must make ``A + B F``
Hurwitz, the sign convention of (gstx); an observer injects ``-L (C_y S_hat - y)`` with
``y = C_y S`` (:func:`~thermobeam.design.observer.measurement_map`), so its error ``e = S_hat - S``
(hat minus true, (widSt)) obeys ``e' = (A - L C_y) e``.

Prescribed degree of stability.  The LQR of the shifted pair ``(A + alpha I, B)`` makes
``A + alpha I + B F`` Hurwitz: every eigenvalue of ``A + B F`` has real part < -alpha
(Anderson and Moore, *Optimal Control: Linear Quadratic Methods*, the degree-of-stability
problem).  The observer is its dual, the LQR of ``(A^T + alpha I, C^T)`` with ``L = -F^T``
(the Kalman–Bucy filter of the shifted plant).  The CAREs are solved by python-control's
``lqr`` with ``method="scipy"`` (scipy's ``solve_continuous_are``; slycot, which python-control
would prefer, is not a dependency, and the results must not change with it).

Why not one CARE on the whole plant (``method="care"``, kept to show it).  On the paper's
blade the heat rows of ``A`` reach 7e12 (Chebyshev D2; u(0) = q d + p2 X eliminated with
p2 = -8.2e4) and the hyperbolic part is a chain of ~1.3 nx unstable modes near Re = +1.1
(the reflection q1 = 17).  That Hamiltonian is too badly scaled for the Schur-vector CARE
solver (docs/robustness.md has the numbers): the CARE residual is 1.6e-2 at nx = 80 and
0.16 at nx = 160, and at nx = 240 the gain is destabilising (residual 1, P indefinite).

What works (``method="schur"``, the default: Varga's Schur method for pole assignment, with
an LQR on the block to be moved).  ``A`` is balanced by an exact diagonal similarity
``A_b = D^-1 A D`` (powers of 2: the 7e12 becomes ~1e8), its real Schur form ordered so that
the modes with Re >= -alpha come last, ``A_b [Z1 Z2] = [Z1 Z2] [[T11, T12], [0, T22]]``.
The span of ``D Z1`` is invariant, so the coordinates ``x2 = Z2^T D^-1 S`` of the modes to
move obey ``x2' = T22 x2 + B2 U`` by themselves, and ``F = F2 Z2^T D^-1`` with the LQR gain F2
of ``(T22 + alpha I, B2)`` leaves T11 (the heat modes and the already fast ones) as it is:
eig(A + B F) = eig(T11) U eig(T22 + B2 F2), all with Re < -alpha.  The weight of x2 is the
quotient norm ``x2^T Q2 x2 = min ||S||_Q^2`` over the states S with those coordinates (S mod
the kept invariant subspace), so the design depends on neither the balancing nor the Schur
basis: a similarity S = T S' of the plant maps F to F T.  Its limit on the blade (nx = 160):
the gain grows like e^(2.7 alpha) (about the round trip eps1 + eps2 = 2.58 of the waves), the
small CARE degrades with it, and alpha = 4 is refused for the law and for the observer
(alpha <= 3 is met).

Default weights (grid independent).  ``Q = M = diag(w)``: the grid's quadrature weights
(``plant.grid.w``) on the field nodes and 1 on z, X, d, so that ``S^T M S`` approximates the
state-space norm ``int_0^1 xi^2 + eta^2 + u^2 dx + z^2 + |X|^2 + |d|^2`` and the discrete
problems approximate one continuum problem as nx grows (an identity weight counts nodes:
the fields weighted by ~nx, and on Chebyshev nodes more near the ends).  The observer's
process noise ``W = M^-1`` is the nodal covariance of a spatially white noise of unit
intensity (the dual of the same inner product); measurement noise ``V = I`` (3 x 3).

The law is designed with the disturbance d switched off (``np.r_[0:d.start]``): d is an
exosystem on the imaginary axis that U cannot reach, so no shift of it is stabilisable, and
F is zero on the d columns.  The observer keeps d: d is observable through u(0) = q d + p2 X,
and an observer without it would have its error on the states the law uses forced by d
(d enters through u(0) and G1, G2); d_hat needs only the measurements, as in (obd).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg

from thermobeam._core.readonly import readonly
from thermobeam._core.validation import instance, one_of, real, real_array
from thermobeam.design.observer import measurement_map
from thermobeam.errors import ParameterError
from thermobeam.numerics.spectra import rightmost_eigenvalues
from thermobeam.plant.semidiscrete import SemiDiscretePlant

METHODS = ("schur", "care")


@dataclass(frozen=True)
class BaselineGain:
    """A baseline design.

    ``kind``: ``"lqr"`` (``gain`` is F, (inputs, states), U = F S, A + B F Hurwitz) or
    ``"kalman"`` (``gain`` is L, (states, outputs), injection -L (y_hat - y), A - L C
    Hurwitz).  ``decay_rate``: the requested alpha.  ``rightmost``: the rightmost eigenvalue
    of the design's closed loop (for :func:`lqr_feedback` on the d-off states), refined by
    inverse iteration (:func:`thermobeam.numerics.spectra.rightmost_eigenvalues`), with its backward
    error ``rightmost_residual``.  ``weight``, ``input_weight``: Q and R of the law, or W and
    V of the observer, as used.  ``method``: ``"schur"`` or ``"care"``; ``moved``: how many
    modes the CARE acted on (all for ``"care"``).  ``care_residual``:
    ``||Ã^T P + P Ã - P G P + Q̃||_1`` over the sum of the terms' norms for the CARE solved
    (Ã the shifted design matrix, G = B R^-1 B^T); ``riccati_min_eigenvalue``: min eig(P)
    over max |P| (P is positive semi-definite: a clearly negative value says the CARE is
    inaccurate).  ``time_s``: wall time of the design (s).
    """

    kind: str
    gain: np.ndarray
    decay_rate: float
    rightmost: complex
    rightmost_residual: float
    weight: np.ndarray
    input_weight: np.ndarray
    method: str
    moved: int
    care_residual: float
    riccati_min_eigenvalue: float
    time_s: float

    @property
    def F(self) -> np.ndarray:
        """The state-feedback gain of an ``"lqr"`` design."""
        if self.kind != "lqr":
            raise ParameterError("gain", f"a '{self.kind}' design has no state feedback F")
        return self.gain

    @property
    def L(self) -> np.ndarray:
        """The output-injection gain of a ``"kalman"`` design."""
        if self.kind != "kalman":
            raise ParameterError("gain", f"a '{self.kind}' design has no observer gain L")
        return self.gain

    @property
    def peak_gain(self) -> float:
        """max |entry| of the gain."""
        return float(np.abs(self.gain).max())

    @property
    def meets_decay_rate(self) -> bool:
        """Whether Re(rightmost) <= -decay_rate (to 1e-9 relative)."""
        return self.rightmost.real <= -self.decay_rate + 1e-9 * max(1.0, self.decay_rate)


# --- validation ---------------------------------------------------------------------------------

def _square(key: str, value: Any) -> np.ndarray:
    a = real_array(key, value, ndim=2)
    if a.shape[0] != a.shape[1] or a.shape[0] == 0:
        raise ParameterError(key, f"must be a non-empty square matrix, has shape {a.shape}")
    return a


def _columns(key: str, value: Any, n: int) -> np.ndarray:
    a = real_array(key, value)
    a = a.reshape(n, 1) if a.shape == (n,) else a
    if a.ndim != 2 or a.shape[0] != n or a.shape[1] == 0:
        raise ParameterError(key, f"must have shape ({n}, k) with k >= 1, has shape {a.shape}")
    return a


def _weight(key: str, value: Any, n: int, *, definite: bool = False) -> np.ndarray:
    """A symmetric positive semi-definite (n, n) weight, given as such, as its diagonal (n,) or
    (``definite``: positive definite; then also a positive number c for c I)."""
    if definite and np.ndim(value) == 0:
        return real(key, value, positive=True) * np.eye(n)
    a = real_array(key, value)
    a = np.diag(a) if a.shape == (n,) else a
    if a.shape != (n, n):
        raise ParameterError(key, f"must have shape ({n}, {n}) or ({n},), has shape {a.shape}")
    scale = float(np.abs(a).max())
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * scale):
        raise ParameterError(key, "must be symmetric")
    lmin = float(np.linalg.eigvalsh(a).min()) if scale > 0 else 0.0
    if (definite and not lmin > 1e-12 * scale) or lmin < -1e-12 * scale:
        raise ParameterError(key, f"must be positive {'' if definite else 'semi-'}definite "
                             f"(smallest eigenvalue {lmin:.3g})")
    return a


# --- the designs on matrices --------------------------------------------------------------------

def _care_diagnostics(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                      P: np.ndarray) -> tuple[float, float]:
    """Normalised residual of ``A^T P + P A - P B R^-1 B^T P + Q = 0``; min eig(P) / max|P|."""
    PB = P @ B
    G = PB @ np.linalg.solve(R, PB.T)
    AP = A.T @ P
    den = 2 * np.linalg.norm(AP, 1) + np.linalg.norm(G, 1) + np.linalg.norm(Q, 1)
    res = float(np.linalg.norm(AP + AP.T - G + Q, 1) / den) if den > 0 else 0.0
    pmax = float(np.abs(P).max())
    return res, float(np.linalg.eigvalsh(0.5 * (P + P.T)).min()) / pmax if pmax > 0 else 0.0


def _lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
         alpha: float) -> tuple[np.ndarray, float, float]:
    """python-control's LQR of ``(A + alpha I, B)``: F with A + B F (its K is A - B K), the
    CARE diagnostics."""
    import control

    shifted = A + alpha * np.eye(A.shape[0])
    try:
        K, P, _ = control.lqr(shifted, B, Q, R, method="scipy")
    except Exception as exc:  # python-control / scipy: ValueError, LinAlgError, ...
        raise ParameterError("decay_rate", f"the CARE of the pair shifted by {alpha:g} has no "
                             f"stabilising solution: {exc}", alpha) from exc
    return -np.asarray(K, dtype=float), *_care_diagnostics(shifted, B, Q, R,
                                                            np.asarray(P, dtype=float))


def _quotient_weight(Q: np.ndarray, kept: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """Q2 with ``x2^T Q2 x2 = min over x1 of ||kept x1 + moved x2||_Q^2`` (module docstring):
    ``H^T H`` with H the part of ``Q^(1/2) moved`` orthogonal to the range of
    ``Q^(1/2) kept``, whose numerical rank a pivoted QR decides (a singular Q is allowed)."""
    lam, U = np.linalg.eigh(Q)
    root = np.sqrt(np.clip(lam, 0.0, None))[:, None] * U.T
    M1, M2 = root @ kept, root @ moved
    if M1.shape[1]:
        Qr, Rr, _ = scipy.linalg.qr(M1, mode="economic", pivoting=True)
        d = np.abs(np.diag(Rr))
        Qr = Qr[:, : int(np.sum(d > 1e-13 * d[0]))] if d[0] > 0 else Qr[:, :0]
        M2 = M2 - Qr @ (Qr.T @ M2)
    H = M2.T @ M2
    return 0.5 * (H + H.T)


def _shifted_lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, alpha: float,
                 method: str) -> tuple[np.ndarray, int, float, float]:
    """F with eig(A + B F) in Re < -alpha (module docstring), the number of modes moved and
    the CARE diagnostics."""
    n = A.shape[0]
    if method == "care":
        F, res, pmin = _lqr(A, B, Q, R, alpha)
        return F, n, res, pmin
    Ab, (s, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    # Kept modes (Re < -alpha) first: then span(Z1) is invariant and x2 = Z2^T D^-1 S is not
    # driven by the kept coordinates.
    T, Z, k = scipy.linalg.schur(Ab, output="real", sort=lambda re, im: re < -alpha)
    if k == n:
        return np.zeros((B.shape[1], n)), 0, 0.0, 0.0
    Z2 = Z[:, k:]
    Q2 = _quotient_weight(Q, s[:, None] * Z[:, :k], s[:, None] * Z2)
    F2, res, pmin = _lqr(T[k:, k:], Z2.T @ (B / s[:, None]), Q2, R, alpha)
    return (F2 @ Z2.T) / s[None, :], n - k, res, pmin


def _design(kind: str, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
            alpha: float, method: str, start: float) -> BaselineGain:
    """The gain (F of (A, B), or L = -F^T of the dual pair given as (A^T, C^T)), its refined
    closed-loop rightmost eigenvalue, and the refusal of a gain that misses alpha."""
    F, moved, res, pmin = _shifted_lqr(A, B, Q, R, alpha, method)
    closed = A + B @ F  # for the dual, the transpose of A - L C: the same spectrum
    spec = rightmost_eigenvalues(closed, 1, dense_limit=closed.shape[0])  # all eigenvalues
    gain = F if kind == "lqr" else -F.T
    out = BaselineGain(kind, readonly(np.ascontiguousarray(gain)), alpha, spec.rightmost,
                       float(spec.residuals[0]), readonly(Q), readonly(R), method, moved, res,
                       pmin, time.perf_counter() - start)
    if not out.meets_decay_rate:
        raise ParameterError("method", f"the {kind} design '{method}' misses the decay rate "
                             f"{alpha:g}: rightmost eigenvalue {out.rightmost:.6g}, CARE "
                             f"residual {res:.2g}, min eig(P)/max|P| {pmin:.2g}", method)
    return out


def lqr_gain(A: Any, B: Any, *, decay_rate: float, Q: Any, R: Any = 1.0,
             method: str = "schur") -> BaselineGain:
    """LQR state feedback F (inputs, n) for ``x' = A x + B u``, ``u = F x``, with every
    eigenvalue of ``A + B F`` in Re < -``decay_rate`` (> 0): the LQR of
    ``(A + decay_rate I, B)`` with weights ``Q`` (symmetric positive semi-definite, (n, n) or
    its diagonal) and ``R`` (positive definite, or a number c for c I).

    ``method``: ``"schur"`` (default; only the modes with Re >= -decay_rate are moved, the
    others left exactly; module docstring) or ``"care"`` (one CARE on all of A).  A gain whose
    refined rightmost eigenvalue misses the rate is refused (ParameterError naming
    ``method``, with the numbers).

    Parameters
    ----------
    A : array_like
        The system matrix, (n, n).
    B : array_like
        The input matrix, (n, inputs), or (n,) for one input.
    decay_rate : float
        alpha > 0: every closed-loop eigenvalue in Re < -alpha.
    Q : array_like
        The state weight, (n, n) or its diagonal (n,).
    R : array_like or float
        The input weight, (inputs, inputs), its diagonal, or a number c for c I.
    method : str
        One of :data:`METHODS`.

    Returns
    -------
    BaselineGain
        Of kind ``"lqr"``.
    """
    start = time.perf_counter()
    A = _square("A", A)
    n = A.shape[0]
    B = _columns("B", B, n)
    alpha = real("decay_rate", decay_rate, positive=True)
    method = one_of("method", method, METHODS)
    return _design("lqr", A, B, _weight("Q", Q, n), _weight("R", R, B.shape[1], definite=True),
                   alpha, method, start)


def kalman_gain(A: Any, C: Any, *, decay_rate: float, W: Any, V: Any = 1.0,
                method: str = "schur") -> BaselineGain:
    """Kalman-type observer gain L (n, outputs) for ``x' = A x``, ``y = C x`` with every
    eigenvalue of ``A - L C`` in Re < -``decay_rate`` (> 0): the dual LQR of
    ``(A^T + decay_rate I, C^T)`` with the process-noise intensity ``W`` (symmetric positive
    semi-definite, (n, n) or its diagonal) and the measurement-noise intensity ``V`` (positive
    definite, or a number c for c I); ``method`` as in :func:`lqr_gain`.

    Parameters
    ----------
    A : array_like
        The system matrix, (n, n).
    C : array_like
        The output matrix, (outputs, n), or (n,) for one output.
    decay_rate : float
        alpha > 0: every eigenvalue of ``A - L C`` in Re < -alpha.
    W : array_like
        The process-noise intensity, (n, n) or its diagonal (n,).
    V : array_like or float
        The measurement-noise intensity, (outputs, outputs), its diagonal, or a number c
        for c I.
    method : str
        One of :data:`METHODS`.

    Returns
    -------
    BaselineGain
        Of kind ``"kalman"``.
    """
    start = time.perf_counter()
    A = _square("A", A)
    n = A.shape[0]
    C = real_array("C", C)
    C = C.reshape(1, n) if C.shape == (n,) else C
    if C.ndim != 2 or C.shape[1] != n or C.shape[0] == 0:
        raise ParameterError("C", f"must have shape (k, {n}) with k >= 1, has shape {C.shape}")
    alpha = real("decay_rate", decay_rate, positive=True)
    method = one_of("method", method, METHODS)
    return _design("kalman", A.T, np.ascontiguousarray(C.T), _weight("W", W, n),
                   _weight("V", V, C.shape[0], definite=True), alpha, method, start)


# --- the designs on the plant -------------------------------------------------------------------

def energy_weights(plant: SemiDiscretePlant) -> np.ndarray:
    """The diagonal of M (size,): the grid's quadrature weights on the state nodes (xi at
    x_0..x_{N-1}, eta at x_1..x_N, u at x_1..x_{N-1}) and 1 on z, X, d, so that
    ``S^T diag(M) S`` ~ the state-space norm squared (module docstring).

    Parameters
    ----------
    plant : SemiDiscretePlant
        The plant: its grid's quadrature weights ``grid.w`` and its layout.

    Returns
    -------
    numpy.ndarray
        (size,).
    """
    plant = instance("plant", plant, SemiDiscretePlant, "a SemiDiscretePlant")
    L, w = plant.layout, plant.grid.w
    return np.r_[w[: L.N], w[1:], w[1: L.N], 1.0, np.ones(L.n), np.ones(L.m)]


def lqr_feedback(plant: SemiDiscretePlant, *, decay_rate: float, R: Any = 1.0, Q: Any = None,
                 method: str = "schur") -> BaselineGain:
    """LQR state feedback ``U = F S`` (F of shape (1, size), zero on the d columns) with every
    eigenvalue of ``A + B F`` on the d-off states in Re < -``decay_rate``
    (:func:`lqr_gain` on ``np.r_[0:plant.layout.d.start]``).

    ``Q``: on the d-off states, (k, k) or its diagonal (k,); default the quadrature weights
    (:func:`energy_weights`).  ``R``: the input weight, > 0.  ``method``: ``"schur"``
    (default) or ``"care"``, which fails on the blade (module docstring).

    Parameters
    ----------
    plant : SemiDiscretePlant
        The plant ``(A, B)``.
    decay_rate : float
        alpha > 0: every eigenvalue of ``A + B F`` on the d-off states in Re < -alpha.
    R : array_like or float
        The input weight (> 0).
    Q : array_like, optional
        The state weight on the d-off states, (k, k) or (k,); default the quadrature
        weights.
    method : str
        One of :data:`METHODS`.

    Returns
    -------
    BaselineGain
        Of kind ``"lqr"``, its gain (1, size) with zeros on the d columns.
    """
    plant = instance("plant", plant, SemiDiscretePlant, "a SemiDiscretePlant")
    keep = np.r_[0: plant.layout.d.start]
    Q = energy_weights(plant)[keep] if Q is None else Q
    gain = lqr_gain(plant.A[np.ix_(keep, keep)], plant.B[keep], decay_rate=decay_rate, Q=Q,
                    R=R, method=method)
    F = np.zeros((1, plant.layout.size))
    F[:, keep] = gain.F
    return replace(gain, gain=readonly(F))


def kalman_observer(plant: SemiDiscretePlant, *, decay_rate: float, W: Any = None,
                    V: Any = None, method: str = "schur") -> BaselineGain:
    """Kalman-type observer gain L (size, 3) on ``y = C_y S`` = (xi(0), C X, u(0))
    (:func:`~thermobeam.design.observer.measurement_map`) with every eigenvalue of ``A - L C_y``
    (d included) in Re < -``decay_rate``: :func:`kalman_gain` on the plant.  The observer is
    ``S_hat' = A S_hat + B U - L (C_y S_hat - y)``.

    ``W``: (size, size) or its diagonal; default the inverse quadrature weights.  ``V``: (3, 3),
    its diagonal or a number; default the identity.  ``method`` as in :func:`lqr_feedback`.

    Parameters
    ----------
    plant : SemiDiscretePlant
        The plant ``A`` and its measurement map ``C_y``.
    decay_rate : float
        alpha > 0: every eigenvalue of ``A - L C_y`` in Re < -alpha.
    W : array_like, optional
        The process-noise intensity, (size, size) or (size,); default the inverse
        quadrature weights (``1 / energy_weights(plant)``).
    V : array_like or float, optional
        The measurement-noise intensity, (3, 3), (3,) or a number; default 1 (the
        identity).
    method : str
        One of :data:`METHODS`.

    Returns
    -------
    BaselineGain
        Of kind ``"kalman"``, its gain (size, 3).
    """
    plant = instance("plant", plant, SemiDiscretePlant, "a SemiDiscretePlant")
    W = 1.0 / energy_weights(plant) if W is None else W
    return kalman_gain(plant.A, measurement_map(plant), decay_rate=decay_rate, W=W,
                       V=1.0 if V is None else V, method=method)


def _of_kind(key: str, value: Any, kind: str) -> BaselineGain:
    gain = instance(key, value, BaselineGain, f"a BaselineGain of kind '{kind}'")
    if gain.kind != kind:
        raise ParameterError(key, f"must be a '{kind}' design, is a '{gain.kind}' one")
    return gain


def loop_operator(plant: SemiDiscretePlant, law: BaselineGain,
                  observer: BaselineGain | None = None) -> np.ndarray:
    """The closed loop on the plant state, ``A + B F`` (d included), or with the observer in
    error coordinates ``[S; e]``, ``e = S_hat - S``, fed by the ideal measurements (the
    separation principle): ``S' = (A + B F) S + B F e``, ``e' = (A - L C_y) e``.

    Parameters
    ----------
    plant : SemiDiscretePlant
        The plant ``(A, B)`` and its measurement map ``C_y``.
    law : BaselineGain
        An ``"lqr"`` design with a (1, size) gain F (:func:`lqr_feedback`).
    observer : BaselineGain, optional
        A ``"kalman"`` design with a (size, 3) gain L (:func:`kalman_observer`); None: state
        feedback.

    Returns
    -------
    numpy.ndarray
        (size, size), or (2 size, 2 size) with the observer.
    """
    plant = instance("plant", plant, SemiDiscretePlant, "a SemiDiscretePlant")
    F = _of_kind("law", law, "lqr").gain
    size = plant.layout.size
    if F.shape != (1, size):
        raise ParameterError("law", f"must have a (1, {size}) gain F, has {F.shape}")
    A_cl = plant.A + plant.B @ F
    if observer is None:
        return A_cl
    L = _of_kind("observer", observer, "kalman").gain
    C = measurement_map(plant)
    if L.shape != (size, C.shape[0]):
        raise ParameterError("observer", f"must have a ({size}, {C.shape[0]}) gain L, has "
                             f"{L.shape}")
    return np.block([[A_cl, plant.B @ F], [np.zeros((size, size)), plant.A - L @ C]])
