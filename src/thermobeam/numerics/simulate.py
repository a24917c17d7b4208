"""Time integration of a semi-discrete linear model ``dS/dt = A S + B U(t) [+ f(t)]``.

:func:`propagate` takes a ``method`` and that method's own ``options`` (a dict), the way
``scipy.integrate.solve_ivp`` takes a method and its options.  :data:`METHOD_OPTIONS` lists
each method's options with their defaults; every method also takes the options of
:data:`COMMON_OPTIONS`.  An option the method does not take is an error naming it.

Methods (``method=``; the default, :data:`DEFAULT_METHOD`, is ``"radau"`` here, in the
scenario's ``[simulation] method`` and on the command line):

``radau`` (default; options ``dt``, the internal step, default 0.005)
    The L-stable rational propagator ``R(A h)^m`` with ``R`` the stability function of the
    3-stage Radau IIA method (Pade (2,3), order 5), built once as a dense matrix from two
    shifted LU solves in balanced coordinates (:func:`radau_propagator`), ``h = dt_out / m``
    with ``m`` the smallest power of two with ``h <= dt``.  For the blade's stiff, very
    non-normal closed loops it is far more accurate than ``expm``, whose scaling and squaring
    (~40 squarings for norms ~1e13) amplifies round-off into a visible error of X(t)
    (docs/expm_accuracy.md).  The dense propagator takes no input signal: with ``U(t)`` on a
    dense operator ``radau`` is replaced by ``expm`` with a :class:`MethodSwitchWarning`, and
    the trajectory records both (``method="expm"``, ``method_requested="radau"``).
``radau`` on a sparse operator (recorded as ``"radau-sparse"``)
    When ``A`` is a :class:`~thermobeam.numerics.operator.SparseOperator` or a scipy.sparse matrix
    (the upwind plant, ``plant.operator``), the same rational map is applied to the state
    vector at every internal step, ``R(hA) v = sum_i r_i (hA - rho_i I)^-1 v``, with one
    sparse LU per pole (the real pole and one of the complex pair, taking twice the real
    part): :class:`SparseRadau`.  An input signal U(t) is allowed there: Radau IIA's stage
    equations for ``S' = A S + B U`` add ``sum_j gamma_j U(t + c_j h)`` with three fixed
    vectors gamma_j from the same factorisations.  No dense matrix is formed.
``expm`` (options ``dt``: the internal step of an input signal, default ``dt_out``)
    Exact for the LTI semi-discrete system: the propagator ``expm(A h)`` is built once for the
    output step ``h`` and applied at the output cadence.  With a time-varying input U(t) the
    input is held first-order (linear between internal steps) and the step is exact for such
    input (Van Loan augmented exponential), so there is no stability limit on the step.
``rk4`` (options ``dt``: the internal step, default ``dt_out``)
    Classical explicit Runge–Kutta 4.  Its stability limit ``dt * max|lambda(A)| <= 2.78``
    is checked before the run (:class:`TimeStepError`); accepts state feedback
    ``U = feedback(t, S)`` of any form.
``ivp`` (options ``rtol``, ``atol``, ``ivp_method``: one of :data:`IVP_METHODS`)
    scipy's ``solve_ivp`` on the same operator (method of lines, default ``Radau`` with the exact
    Jacobian ``A``); used as a baseline and for forced (manufactured-solution) runs.

A sparse operator given to ``expm``, ``rk4`` or ``ivp`` is made dense first (memory-guarded);
every dense propagator and the trajectory buffer are memory-guarded too
(:mod:`thermobeam._core.resources`).

Every matrix exponential is taken after a diagonal balancing similarity (:func:`expm_balanced`):
the blade's semi-discrete operator has entries from 1 to 7e12 (the heat boundary u(0) = q d +
p2 X eliminated into D2), and the plain scaling-and-squaring expm then loses 3 digits over a
closed-loop transient; balanced, the loss is 10-300 times smaller (docs/numerics.md).

Only the output times are stored.  After every output step the state is checked: a non-finite
entry or one exceeding the option ``blowup_threshold`` raises :class:`SimulationBlowUp`,
naming the time and the state component, with the trajectory recorded so far attached
(``exc.partial``).  Everything a caller passes is checked first and refused with a
:class:`ParameterError` naming it: the operator, ``B``, ``S0`` (1-D, of the operator's size),
the values ``U(t)`` and ``feedback(t, S)`` return (one real finite number), ``forcing(t)`` (a
finite vector), every option (``dt``, ``rtol``, ``atol``, ``blowup_threshold``: finite, > 0;
``ivp_method``) and ``propagator``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from thermobeam._core.resources import (
    expm_propagator_bytes,
    radau_propagator_bytes,
    require_memory,
    trajectory_bytes,
)
from thermobeam._core.validation import real
from thermobeam.errors import ParameterError, SimulationBlowUp, TimeStepError
from thermobeam.numerics.operator import SparseOperator


class TimeMethod(StrEnum):
    """The time integrators of :func:`propagate` (module docstring): a string enumeration, so
    ``TimeMethod.RADAU == "radau"`` and either may be given."""

    EXPM = "expm"
    RADAU = "radau"
    RK4 = "rk4"
    IVP = "ivp"


#: Every integrator's name, in the order of :class:`TimeMethod`.
METHODS: tuple[str, ...] = tuple(m.value for m in TimeMethod)
#: The one default integrator (propagate, the scenario's [simulation] method, the CLI).
DEFAULT_METHOD = TimeMethod.RADAU.value
#: The integrators of scipy.integrate.solve_ivp (``ivp_method``).
IVP_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")
RK4_STABILITY_LIMIT = 2.78  # |lambda h| on the negative real axis; 2.83 on the imaginary axis
#: Internal step of the Radau IIA propagator (dimensionless time).
RADAU_DEFAULT_DT = 0.005
#: Each method's own options and their defaults (``propagate(..., options=...)``); ``dt`` is
#: the internal step (None: one step per output step ``dt_out``).
METHOD_OPTIONS: dict[str, dict[str, Any]] = {
    "radau": {"dt": RADAU_DEFAULT_DT},
    "expm": {"dt": None},
    "rk4": {"dt": None},
    "ivp": {"rtol": 1e-10, "atol": 1e-12, "ivp_method": "Radau"},
}
#: Options every method takes: a state entry beyond ``blowup_threshold`` (or non-finite)
#: stops the run with :class:`~thermobeam.errors.SimulationBlowUp`.
COMMON_OPTIONS: dict[str, Any] = {"blowup_threshold": 1e150}
# Keyword arguments of the former signature, folded into ``options`` with a warning.


class MethodSwitchWarning(UserWarning):
    """A requested integrator cannot do what was asked and another one is used instead (the
    trajectory records both: ``Trajectory.method`` and ``Trajectory.method_requested``)."""


@dataclass
class Trajectory:
    """States at the output times: ``t`` (K,), ``S`` (K, size), ``U`` (K,).

    ``method`` is the integrator actually used (``"radau-sparse"`` for the sparse Radau
    path; the implemented loops record theirs, e.g. ``"expm-zoh"`` for held samples),
    ``method_requested`` the one asked for (equal unless a :class:`MethodSwitchWarning` said
    why not), ``dt`` the internal step (dimensionless time; NaN for the adaptive ``ivp``),
    ``options`` the method's options as used (defaults filled in), ``info`` what the method
    adds (function counts, steps)."""

    t: np.ndarray
    S: np.ndarray
    U: np.ndarray
    method: str
    dt: float
    info: dict = field(default_factory=dict)
    method_requested: str | None = None
    options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.method_requested is None:
            self.method_requested = self.method


def output_times(t_final: float, dt_out: float) -> np.ndarray:
    """Output grid 0, dt_out, ..., t_final (t_final must be a multiple of dt_out).

    Parameters
    ----------
    t_final : float
        The final time (> 0).
    dt_out : float
        The output cadence (> 0); at most 1e7 output steps.

    Returns
    -------
    numpy.ndarray
        The K + 1 output times, ``K = t_final / dt_out``.
    """
    t_final = real("t_final", t_final, positive=True)
    dt_out = real("dt_out", dt_out, positive=True)
    K = round(t_final / dt_out)
    if K < 1 or abs(K * dt_out - t_final) > 1e-9 * max(1.0, t_final):
        raise ParameterError("dt_out", f"must divide t_final = {t_final} into whole steps", dt_out)
    if K > 10_000_000:
        raise ParameterError("dt_out", "gives more than 1e7 output times", dt_out)
    return np.linspace(0.0, t_final, K + 1)


def spectral_radius(A: np.ndarray) -> float:
    """The largest eigenvalue modulus of ``A`` (dense eigenvalues).

    Parameters
    ----------
    A : numpy.ndarray
        A square matrix.

    Returns
    -------
    float
    """
    return float(np.abs(np.linalg.eigvals(A)).max())


def rk4_step_limit(A: np.ndarray) -> float:
    """Largest RK4 step with all ``lambda h`` inside the stability region (real-axis bound).

    Parameters
    ----------
    A : numpy.ndarray
        The (dense) operator.

    Returns
    -------
    float
        :data:`RK4_STABILITY_LIMIT` over the spectral radius of ``A``.
    """
    return RK4_STABILITY_LIMIT / spectral_radius(A)


def as_sparse_operator(A) -> SparseOperator | None:
    """``A`` as a :class:`SparseOperator` if it is one or a scipy.sparse matrix, else None.

    Parameters
    ----------
    A
        An operator of any form (a dense one gives None).

    Returns
    -------
    SparseOperator or None
    """
    if isinstance(A, SparseOperator):
        return A
    if sp.issparse(A):
        return SparseOperator(A)
    return None


def dense_operator(A, what: str = "the operator") -> np.ndarray:
    """``A`` as a dense float ndarray (a sparse one formed, memory-guarded), checked square,
    real and finite (ParameterError 'A').

    Parameters
    ----------
    A
        A dense array (or array_like), a scipy.sparse matrix or a :class:`SparseOperator`.
    what : str
        What the operator is, for the memory guard's message when a sparse one is formed.

    Returns
    -------
    numpy.ndarray
        Square, float.
    """
    op = as_sparse_operator(A)
    if op is not None:
        return op.toarray(f"{what} made dense")
    if isinstance(A, (str, bytes)):
        raise ParameterError("A", "must be a square real matrix", A)
    try:
        M = np.asarray(A)
    except (TypeError, ValueError):
        raise ParameterError("A", "must be a square real matrix", A) from None
    if M.ndim != 2 or M.shape[0] != M.shape[1] or M.shape[0] == 0:
        raise ParameterError("A", f"must be a square matrix, has shape {M.shape}")
    if M.dtype.kind not in "iuf":
        raise ParameterError("A", f"must be a real matrix (dtype {M.dtype})")
    M = M.astype(float, copy=False)
    if not np.all(np.isfinite(M)):
        raise ParameterError("A", "must be finite (contains NaN or inf)")
    return M


def _state_vector(key: str, S0, size: int) -> np.ndarray:
    """A 1-D real finite state of ``size`` entries (a column (size, 1) is refused)."""
    try:
        a = np.asarray(S0)
    except (TypeError, ValueError):
        raise ParameterError(key, "must be a 1-D real array", S0) from None
    if a.dtype.kind not in "iuf":
        raise ParameterError(key, f"must be a 1-D real array (dtype {a.dtype})", S0)
    if a.ndim != 1:
        hint = (f"; pass a 1-D array ({key}.ravel())" if a.size == size else "")
        raise ParameterError(key, f"must be a 1-D array of {size} entries, has shape "
                             f"{a.shape}{hint}")
    if a.size != size:
        raise ParameterError(key, f"size {a.size} does not match the operator ({size} states)")
    a = a.astype(float)
    if not np.all(np.isfinite(a)):
        raise ParameterError(key, "must be finite (contains NaN or inf)")
    return a


def _input_matrix(B, size: int) -> np.ndarray:
    try:
        b = np.asarray(B)
    except (TypeError, ValueError):
        raise ParameterError("B", "must be a real (size, 1) column", B) from None
    if b.dtype.kind not in "iuf" or b.size != size or (b.ndim == 2 and b.shape[1] != 1) \
            or b.ndim > 2:
        raise ParameterError("B", f"must be a real ({size}, 1) column, has shape {b.shape} "
                             f"(dtype {b.dtype})")
    b = b.astype(float).reshape(size, 1)
    if not np.all(np.isfinite(b)):
        raise ParameterError("B", "must be finite (contains NaN or inf)")
    return b


def scalar_input(key: str, value, t: float) -> float:
    """The value of an input callable at time t: one real finite number (a 1-element array is
    accepted), else ParameterError(key).

    Parameters
    ----------
    key : str
        The callable's name in the error (``"U"``, ``"feedback"``).
    value
        What the callable returned at ``t``.
    t : float
        The time it was called at (in the error).

    Returns
    -------
    float
    """
    where = f"{key}(t) at t = {t:.6g}"
    if isinstance(value, (str, bytes)):
        raise ParameterError(key, f"{where} returned a string, not a number", value)
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        raise ParameterError(key, f"{where} must return one real number", value) from None
    if a.size != 1:
        raise ParameterError(key, f"{where} must return one real number, returned shape "
                             f"{a.shape}", value)
    if a.dtype.kind == "c":
        raise ParameterError(key, f"{where} returned a complex number", value)
    if a.dtype.kind not in "iufb" or a.dtype.kind == "b":
        raise ParameterError(key, f"{where} must return one real number", value)
    v = float(a.reshape(()))
    if not np.isfinite(v):
        raise ParameterError(key, f"{where} returned a non-finite value", value)
    return v


def _positive(key: str, value) -> float:
    return real(key, value, positive=True)


def _callable(key: str, f) -> None:
    if f is not None and not callable(f):
        raise ParameterError(key, "must be callable or None", f)


def method_options(method: str, options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``method``'s options with its defaults filled in, each value checked: a key the method
    does not take, or a bad value, is a :class:`ParameterError` naming the option.

    Parameters
    ----------
    method : str
        One of :data:`METHODS`.
    options : mapping, optional
        The options given (:data:`METHOD_OPTIONS` of ``method``, :data:`COMMON_OPTIONS`);
        None: none.

    Returns
    -------
    dict
        Every option of the method and the common ones, checked.
    """
    if not isinstance(method, str) or method not in METHODS:
        raise ParameterError("method", f"must be one of {METHODS}", method)
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise ParameterError("options", "must be a dict of the method's options",
                             type(options).__name__)
    allowed = {**METHOD_OPTIONS[method], **COMMON_OPTIONS}
    for key in options:
        if key not in allowed:
            raise ParameterError(str(key), f"is not an option of method '{method}' (its "
                                 f"options: {', '.join(sorted(allowed))})")
    out = {**allowed, **options}
    if out.get("dt") is not None:
        out["dt"] = _positive("dt", out["dt"])
    if method == "ivp":
        out["rtol"], out["atol"] = _positive("rtol", out["rtol"]), _positive("atol", out["atol"])
        if not isinstance(out["ivp_method"], str) or out["ivp_method"] not in IVP_METHODS:
            raise ParameterError("ivp_method", f"must be one of {IVP_METHODS}",
                                 out["ivp_method"])
    out["blowup_threshold"] = _positive("blowup_threshold", out["blowup_threshold"])
    return out


def propagate(
    A: np.ndarray | SparseOperator,
    B: np.ndarray,
    S0: np.ndarray,
    t_final: float,
    dt_out: float,
    *,
    U: Callable[[float], float] | None = None,
    feedback: Callable[[float, np.ndarray], float] | None = None,
    forcing: Callable[[float], np.ndarray] | None = None,
    method: TimeMethod | str = DEFAULT_METHOD,
    options: Mapping[str, Any] | None = None,
    name_of: Callable[[int], str] | None = None,
    progress: Callable[[int, int], None] | None = None,
    propagator: np.ndarray | SparseRadau | None = None,
) -> Trajectory:
    """Integrate ``dS/dt = A S + B U + forcing(t)`` from ``S0`` and record at ``dt_out``.

    ``A`` is a dense (S, S) array, a scipy.sparse matrix or a
    :class:`~thermobeam.numerics.operator.SparseOperator` (``plant.operator``); a sparse one is
    propagated by ``method='radau'`` without forming it (module docstring) and made dense
    (memory-guarded) for the other methods.  ``S0`` is a 1-D array of the operator's size.
    ``U(t)`` is an open-loop input signal, ``feedback(t, S)`` a state feedback (rk4, ivp); each
    must return one real finite number.  A linear state feedback ``U = F S`` is best folded
    into ``A`` (exact with expm and radau).

    ``method`` and its ``options`` (:data:`METHOD_OPTIONS`, :data:`COMMON_OPTIONS`; e.g.
    ``method="ivp", options={"rtol": 1e-12}``).  ``radau`` with an input signal on a dense
    operator runs ``expm`` instead (a :class:`MethodSwitchWarning`; an explicit ``dt`` is kept
    as the internal step of the input's first-order hold); the returned trajectory records
    the method used and the one requested.  ``propagator``: a precomputed ``expm(A dt_out)``
    or ``radau_propagator(A, dt_out)`` (dense, no input signal), or a :class:`SparseRadau` of
    the same sparse operator and ``dt_out``, so that several runs of one operator build it
    once.

    Parameters
    ----------
    A
        The operator (dense, scipy.sparse or :class:`~thermobeam.numerics.operator.SparseOperator`).
    B
        The input matrix (S,) or (S, 1).
    S0
        The initial state, a 1-D array of the operator's size.
    t_final, dt_out
        Final time and output cadence (``t_final`` a whole number of ``dt_out``).
    U
        An open-loop input signal ``U(t)``.
    feedback
        A state feedback ``U = feedback(t, S)`` (rk4, ivp).
    forcing
        A forcing ``forcing(t)`` of the state's shape (rk4, ivp).
    method
        The integrator: a :class:`TimeMethod` or its name (:data:`STEPPERS` says how each
        steps).
    options
        The method's options (:data:`METHOD_OPTIONS`, :data:`COMMON_OPTIONS`).
    name_of
        ``name_of(i)``: the name of state i in a blow-up's message.
    progress
        ``progress(k, K)`` after each of the K output steps.
    propagator
        A prebuilt one-step propagator (above).

    Returns
    -------
    Trajectory
        The states and inputs at the output times, the method used and the one requested.
    """
    if options is not None and not isinstance(options, Mapping):
        raise ParameterError("options", "must be a dict of the method's options",
                             type(options).__name__)
    t = output_times(t_final, dt_out)
    dt_out = float(dt_out)
    opts = method_options(method, options)
    method = requested = TimeMethod(method).value  # a member or its name: the name from here
    sparse = as_sparse_operator(A)
    if sparse is None:
        A = dense_operator(A)
    size = A.shape[0]
    B = _input_matrix(B, size)
    S0 = _state_vector("S0", S0, size)
    for key, f in (("U", U), ("feedback", feedback), ("forcing", forcing),
                   ("name_of", name_of), ("progress", progress)):
        _callable(key, f)
    if U is not None and feedback is not None:
        raise ParameterError("U", "give either an input signal U(t) or a feedback, not both")
    if method in ("expm", "radau") and (feedback is not None or forcing is not None):
        raise ParameterError("method", f"'{method}' takes no feedback/forcing callables: fold a "
                             "linear feedback into A, or use 'rk4' / 'ivp'", method)
    if method == "radau" and U is not None and sparse is None:
        # The dense rational propagator is for the autonomous system; the exponential with a
        # first-order hold is exact for the input between internal steps.
        warnings.warn("method 'radau' takes an input signal U(t) only on a sparse operator; "
                      "integrating with 'expm' (first-order hold of U) instead; pass "
                      "method='expm' to choose it", MethodSwitchWarning, stacklevel=2)
        method = "expm"
        given = {k: v for k, v in (options or {}).items() if k in ("dt", "blowup_threshold")}
        opts = method_options(method, given)
    sparse_radau = sparse is not None and method == "radau"
    if propagator is not None:
        _check_propagator(propagator, size, dt_out, sparse_radau, method, U)
    name_of = name_of or (lambda i: f"state[{i}]")
    threshold, dt = opts["blowup_threshold"], opts.get("dt")
    K = t.size - 1
    require_memory(f"the trajectory buffer ({K + 1} output times x {size} states)",
                   trajectory_bytes(K + 1, size), key="t_final/dt_out")
    if sparse is not None and not sparse_radau:
        A = sparse.toarray(f"the operator (made dense for method '{method}')")

    def input_at(tk: float, Sk: np.ndarray) -> float:
        if U is not None:
            return scalar_input("U", U(tk), tk)
        if feedback is not None:
            return scalar_input("feedback", feedback(tk, Sk), tk)
        return 0.0

    Uout = np.zeros(K + 1)
    Uout[0] = input_at(0.0, S0)
    _check(S0, 0.0, threshold, name_of, None)

    if method == "ivp":
        traj = _ivp_run(A, B, S0, t, input_at, _checked_forcing(forcing, size), opts["rtol"],
                        opts["atol"], opts["ivp_method"], threshold, name_of, progress)
        traj.options = opts
        return traj
    stepper, h, label = STEPPERS[method](_Setup(
        A=A, B=B, dt_out=dt_out, dt=dt, U=U, input_at=input_at,
        forcing=_checked_forcing(forcing, size), sparse=sparse if sparse_radau else None,
        propagator=propagator))

    def record(k: int) -> Trajectory:
        """The trajectory up to output index k (inclusive)."""
        return Trajectory(t[: k + 1], S[: k + 1], Uout[: k + 1], label, h,
                          method_requested=requested, options=opts)

    S = np.empty((K + 1, size))
    S[0] = S0
    for k in range(K):
        S[k + 1] = stepper(t[k], t[k + 1], S[k])
        Uout[k + 1] = input_at(t[k + 1], S[k + 1])
        _check(S[k + 1], t[k + 1], threshold, name_of, Uout[k + 1], partial=lambda k=k: record(k))
        if progress is not None:
            progress(k + 1, K)
    return record(K)


@dataclass(frozen=True)
class _Setup:
    """What a method's stepper is built from (:data:`STEPPERS`): the operator (dense, or
    ``sparse`` for the sparse Radau map), the input matrix, the output and internal steps, the
    input signal or the input of a state (``input_at``), the checked forcing and a prebuilt
    propagator (or None)."""

    A: Any
    B: np.ndarray
    dt_out: float
    dt: float | None
    U: Callable | None
    input_at: Callable[[float, np.ndarray], float]
    forcing: Callable | None
    sparse: SparseOperator | None
    propagator: Any


def _u_between(U: Callable | None) -> Callable[[float], float] | None:
    return None if U is None else (lambda tt: scalar_input("U", U(tt), tt))


def _radau_steps(s: _Setup):
    if s.sparse is not None:  # the sparse Radau map, the input at its stages
        R = s.propagator if s.propagator is not None else SparseRadau(s.sparse, s.dt_out, s.dt,
                                                                      B=s.B)
        u_stage = _u_between(s.U)
        return (lambda tk, tb, Sk: R.advance(tk, Sk, u_stage)), R.h, "radau-sparse"
    P = s.propagator if s.propagator is not None else radau_propagator(s.A, s.dt_out, s.dt)
    # A given propagator's internal step is the one its dt_out and the default dt give.
    return (lambda tk, tb, Sk: P @ Sk), s.dt_out / _radau_substeps(s.dt_out, s.dt), "radau"


def _expm_steps(s: _Setup):
    if s.propagator is not None and s.U is None:
        P = s.propagator
        return (lambda tk, tb, Sk: P @ Sk), s.dt_out, "expm"
    stepper, h = _expm_stepper(s.A, s.B, s.dt_out, s.dt, _u_between(s.U))
    return stepper, h, "expm"


def _rk4_steps(s: _Setup):
    stepper, h = _rk4_stepper(s.A, s.B, s.dt_out, s.dt, s.input_at, s.forcing)
    return stepper, h, "rk4"


#: How each method of :data:`METHODS` steps from one output time to the next (like
#: ``scipy.integrate.solve_ivp``'s table of methods): ``STEPPERS[method](setup)`` gives
#: ``(stepper, internal step, label)``; ``'ivp'`` integrates the whole run in one call instead.
STEPPERS: dict[str, Callable[[_Setup], tuple[Callable, float, str]]] = {
    "expm": _expm_steps, "radau": _radau_steps, "rk4": _rk4_steps}


def _check_propagator(P, size: int, dt_out: float, sparse_radau: bool, method: str, U) -> None:
    if sparse_radau:
        if not isinstance(P, SparseRadau):
            raise ParameterError("propagator", "for a sparse operator must be a SparseRadau",
                                 type(P).__name__)
        if P.size != size or abs(P.dt_out - dt_out) > 1e-12 * dt_out:
            raise ParameterError("propagator", f"was built for {P.size} states and dt_out = "
                                 f"{P.dt_out}, not {size} and {dt_out}")
        if U is not None and P.gamma is None:
            raise ParameterError("propagator", "was built without B: it takes no input U(t)")
        return
    if method not in ("expm", "radau"):
        raise ParameterError("propagator", f"is for methods 'expm' and 'radau', not '{method}'")
    if not isinstance(P, np.ndarray) or P.shape != (size, size) or P.dtype.kind != "f":
        raise ParameterError("propagator", f"must be a real ndarray of the operator's shape "
                             f"{(size, size)}", getattr(P, "shape", type(P).__name__))


def _checked_forcing(forcing, size: int):
    """``forcing`` wrapped so that each value is checked: a finite real vector of ``size``."""
    if forcing is None:
        return None

    def f(tt: float) -> np.ndarray:
        v = np.asarray(forcing(tt))
        if v.shape != (size,) or v.dtype.kind not in "iuf" or not np.all(np.isfinite(v)):
            raise ParameterError("forcing", f"forcing(t) at t = {tt:.6g} must return a finite "
                                 f"real vector of shape ({size},), returned shape {v.shape} "
                                 f"(dtype {v.dtype})")
        return v

    return f


def expm_balanced(M: np.ndarray) -> np.ndarray:
    """``expm(M)`` computed as ``T expm(T^-1 M T) T^-1`` with the diagonal (power-of-two, so
    exact) balancing ``T`` of LAPACK's gebal: the same matrix in exact arithmetic, far less
    round-off for badly scaled M.

    Parameters
    ----------
    M : numpy.ndarray
        A square real matrix (memory-guarded).

    Returns
    -------
    numpy.ndarray
    """
    M = np.asarray(M, dtype=float)
    require_memory(f"the matrix exponential of a {M.shape[0]} x {M.shape[0]} operator",
                   expm_propagator_bytes(M.shape[0]))
    Bm, (scale, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    return (scale[:, None] * scipy.linalg.expm(Bm)) / scale[None, :]


def expm_propagator(A: np.ndarray | SparseOperator, dt_out: float) -> np.ndarray:
    """``expm(A dt_out)``: the exact one-step propagator of ``dS/dt = A S`` (balanced).

    Parameters
    ----------
    A : numpy.ndarray or SparseOperator
        The operator (a sparse one is made dense, memory-guarded).
    dt_out : float
        The step (> 0).

    Returns
    -------
    numpy.ndarray
    """
    dt_out = real("dt_out", dt_out, positive=True)
    return expm_balanced(dense_operator(A) * dt_out)


# Radau IIA (3 stages) stability function R(z) = P(z)/Q(z), Pade (2,3), in partial fractions
# R(z) = sum_i r_i / (z - rho_i): one real pole and a complex pair (Hairer & Wanner, IV.5).
_RADAU_Q = np.array([-1.0 / 60.0, 3.0 / 20.0, -3.0 / 5.0, 1.0])
_RADAU_P = np.array([1.0 / 20.0, 2.0 / 5.0, 1.0])
_RADAU_RHO = np.roots(_RADAU_Q)
_RADAU_RES = np.polyval(_RADAU_P, _RADAU_RHO) / np.polyval(np.polyder(_RADAU_Q), _RADAU_RHO)
_IR = int(np.argmin(np.abs(_RADAU_RHO.imag)))
_IC = next(i for i in range(3) if i != _IR and _RADAU_RHO[i].imag > 0)
# The Radau IIA tableau (nodes c, matrix A_rk; Hairer & Wanner IV.5, Table 5.6): its inverse
# has the poles rho_i as eigenvalues, and its eigenvectors give the input weights.
_S6 = np.sqrt(6.0)
RADAU_C = np.array([(4.0 - _S6) / 10.0, (4.0 + _S6) / 10.0, 1.0])
RADAU_A = np.array([[(88.0 - 7.0 * _S6) / 360.0, (296.0 - 169.0 * _S6) / 1800.0,
                     (-2.0 + 3.0 * _S6) / 225.0],
                    [(296.0 + 169.0 * _S6) / 1800.0, (88.0 + 7.0 * _S6) / 360.0,
                     (-2.0 - 3.0 * _S6) / 225.0],
                    [(16.0 - _S6) / 36.0, (16.0 + _S6) / 36.0, 1.0 / 9.0]])


def _radau_substeps(dt_out: float, dt: float | None) -> int:
    """The smallest power of two m with ``dt_out / m <= dt`` (default RADAU_DEFAULT_DT)."""
    dt_out = real("dt_out", dt_out, positive=True)
    dt = RADAU_DEFAULT_DT if dt is None else real("dt", dt, positive=True)
    m = 1
    while dt_out / m > dt * (1 + 1e-12):
        m *= 2
    return m


def radau_propagator(A: np.ndarray | SparseOperator, dt_out: float,
                     dt: float | None = None) -> np.ndarray:
    """``R(A h)^m`` (see the module docstring), ``m`` the smallest power of two with
    ``dt_out / m <= dt`` (default :data:`RADAU_DEFAULT_DT`).  Dense (a sparse ``A`` is made
    dense, memory-guarded); :class:`SparseRadau` applies the same map without forming it.

    Each resolvent ``(A h - rho I)^-1`` is a backward-stable LU solve, whose error acts like a
    relative perturbation of A (harmless), unlike the repeated squaring inside expm.

    Parameters
    ----------
    A : numpy.ndarray or SparseOperator
        The operator.
    dt_out : float
        The output step the propagator advances by (> 0).
    dt : float, optional
        The largest internal step (> 0); default :data:`RADAU_DEFAULT_DT`.

    Returns
    -------
    numpy.ndarray
        The dense propagator over ``dt_out``.
    """
    m = _radau_substeps(dt_out, dt)
    A = dense_operator(A)
    n = A.shape[0]
    require_memory(f"the radau propagator of a {n} x {n} operator", radau_propagator_bytes(n))
    Bm, (scale, _) = scipy.linalg.matrix_balance(A * (dt_out / m), permute=False, separate=True)
    eye = np.eye(n)
    P = _RADAU_RES[_IR].real * scipy.linalg.solve(Bm - _RADAU_RHO[_IR].real * eye, eye)
    P += 2.0 * (_RADAU_RES[_IC] * scipy.linalg.solve(Bm - _RADAU_RHO[_IC] * eye,
                                                     eye.astype(complex))).real
    while m > 1:
        P = P @ P
        m //= 2
    return (scale[:, None] * P) / scale[None, :]


class SparseRadau:
    """The Radau IIA rational map applied to vectors, for a sparse operator (no dense matrix).

    Over one output step ``dt_out`` it takes ``m`` internal steps ``h = dt_out / m`` (``m`` as
    in :func:`radau_propagator`, so both give the same map ``R(hA)^m`` up to round-off)::

        S <- sum_i r_i (hA - rho_i I)^-1 S  [+ sum_j gamma_j U(t + c_j h)]

    with one sparse LU (:meth:`SparseOperator.factor`) for the real pole and one for the
    complex pole with Im > 0 (its conjugate's term is the complex conjugate).  With ``B``
    given, the input enters as Radau IIA's stage equations prescribe for ``S' = A S + B U``:
    with ``A_rk^-1 = T diag(rho) T^-1``, ``gamma_j = -h sum_k T_3k (T^-1)_kj
    (hA - rho_k I)^-1 B`` (real; three vectors computed once).
    """

    def __init__(self, A, dt_out: float, dt: float | None = None, *, B: np.ndarray | None = None):
        op = as_sparse_operator(A)
        if op is None:
            raise ParameterError("A", "SparseRadau needs a SparseOperator or a scipy.sparse "
                                 "matrix (use radau_propagator for a dense one)",
                                 type(A).__name__)
        self.m = _radau_substeps(dt_out, dt)
        self.dt_out = float(dt_out)
        self.h = self.dt_out / self.m
        self.size = op.shape[0]
        self._real = op.factor(self.h, float(_RADAU_RHO[_IR].real))
        self._cplx = op.factor(self.h, complex(_RADAU_RHO[_IC]))
        self._r_real, self._r_cplx = float(_RADAU_RES[_IR].real), complex(_RADAU_RES[_IC])
        self.gamma = None if B is None else self._input_weights(_input_matrix(B, self.size))

    def _input_weights(self, B: np.ndarray) -> np.ndarray:
        lam, T = np.linalg.eig(np.linalg.inv(RADAU_A))
        Tinv = np.linalg.inv(T)
        g_real, g_cplx = self._real.solve(B[:, 0]), self._cplx.solve(B[:, 0])
        gamma = np.zeros((3, self.size), dtype=complex)
        for k in range(3):
            if abs(lam[k].imag) < 1e-8:
                g = g_real
            else:
                g = g_cplx if lam[k].imag > 0 else np.conj(g_cplx)
            for j in range(3):
                gamma[j] += T[2, k] * Tinv[k, j] * g
        return -self.h * gamma.real

    def step(self, S: np.ndarray) -> np.ndarray:
        """One internal step of the autonomous system: ``R(hA) S``.

        Parameters
        ----------
        S : numpy.ndarray
            The state, (size,).

        Returns
        -------
        numpy.ndarray
        """
        return self._r_real * self._real.solve(S).real + 2.0 * (
            self._r_cplx * self._cplx.solve(S)).real

    def advance(self, t0: float, S: np.ndarray, U: Callable[[float], float] | None = None
                ) -> np.ndarray:
        """The state at ``t0 + dt_out`` from ``S`` at ``t0``, with input ``U(t)`` if given.

        Parameters
        ----------
        t0 : float
            The start time (the input is evaluated at the stages' times after it).
        S : numpy.ndarray
            The state at ``t0``, (size,).
        U : callable, optional
            The input signal ``U(t)`` (needs the map built with ``B``: ParameterError
            otherwise); None: the autonomous system.

        Returns
        -------
        numpy.ndarray
        """
        if U is not None and self.gamma is None:
            raise ParameterError("U", "this SparseRadau was built without B")
        for j in range(self.m):
            tj = t0 + j * self.h
            S = self.step(S)
            if U is not None:
                S = S + sum(U(tj + c * self.h) * g
                            for c, g in zip(RADAU_C, self.gamma, strict=True))
        return S


def _check(Sk, tk, threshold, name_of, Uk,
           partial: Callable[[], Trajectory] | None = None) -> None:
    """Raise :class:`SimulationBlowUp` if the state ``Sk`` (or the input ``Uk``) at ``tk`` is
    non-finite or beyond ``threshold``, with ``partial()`` (the run recorded before) attached."""
    bad = ~np.isfinite(Sk) | (np.abs(Sk) > threshold)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise SimulationBlowUp(float(tk), name_of(i), float(Sk[i]), threshold,
                               partial=partial() if partial is not None else None)
    if Uk is not None and not (np.isfinite(Uk) and abs(Uk) <= threshold):
        raise SimulationBlowUp(float(tk), "U", float(Uk), threshold,
                               partial=partial() if partial is not None else None)


def _substeps(dt_out: float, dt: float | None) -> int:
    if dt is None:
        return 1
    dt = real("dt", dt, positive=True)
    return max(1, int(np.ceil(dt_out / dt - 1e-9)))


def _expm_stepper(A, B, dt_out, dt, U):
    if U is None:
        P = expm_propagator(A, dt_out)
        return (lambda tk, tb, Sk: P @ Sk), dt_out
    m = _substeps(dt_out, dt)
    h = dt_out / m
    # Van Loan: expm([[A, B, 0], [0, 0, 1], [0, 0, 0]] h) gives the first-order-hold response.
    S = A.shape[0]
    M = np.zeros((S + 2, S + 2))
    M[:S, :S] = A * h
    M[:S, S] = B[:, 0] * h
    M[S, S + 1] = 1.0
    E = expm_balanced(M)
    P, G0, G1 = E[:S, :S], E[:S, S], E[:S, S + 1]  # G1: response to a unit ramp over the step

    def step(tk, tb, Sk):
        x = Sk
        for j in range(m):
            ta = tk + j * h
            ua, ub = U(ta), U(ta + h)
            x = P @ x + G0 * ua + G1 * (ub - ua)
        return x

    return step, h


def _rk4_stepper(A, B, dt_out, dt, input_at, forcing):
    m = _substeps(dt_out, dt)
    h = dt_out / m
    limit = rk4_step_limit(A)
    if h > limit:
        raise TimeStepError(
            f"parameter 'dt': RK4 step {h:.3e} exceeds the stability limit {limit:.3e} "
            f"(= {RK4_STABILITY_LIMIT} / max|eig(A)|, "
            f"max|eig(A)| = {RK4_STABILITY_LIMIT / limit:.3e}); "
            "use method='expm' or a smaller options['dt']"
        )
    b = B[:, 0]

    def f(t, x):
        r = A @ x + b * input_at(t, x)
        if forcing is not None:
            r = r + forcing(t)
        return r

    def step(tk, tb, Sk):
        x = Sk
        for j in range(m):
            ta = tk + j * h
            k1 = f(ta, x)
            k2 = f(ta + h / 2, x + h / 2 * k1)
            k3 = f(ta + h / 2, x + h / 2 * k2)
            k4 = f(ta + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    return step, h


def _ivp_run(A, B, S0, t, input_at, forcing, rtol, atol, ivp_method, threshold, name_of,
             progress) -> Trajectory:
    """One solve_ivp call over the whole horizon (step-size history kept), output at ``t``;
    a terminal event stops it when the state passes the blow-up threshold."""
    b = B[:, 0]
    jac = A if ivp_method in ("Radau", "BDF", "LSODA") else None

    def f(tt, x):
        r = A @ x + b * input_at(tt, x)
        if forcing is not None:
            r = r + forcing(tt)
        return r

    def too_large(tt, x):
        return threshold - np.abs(x).max()

    too_large.terminal = True
    import scipy.integrate  # only this method needs it: a worker spared its import time

    sol = scipy.integrate.solve_ivp(f, (t[0], t[-1]), S0, method=ivp_method, t_eval=t,
                                    rtol=rtol, atol=atol, jac=jac, events=too_large)
    S = sol.y.T
    U = np.array([input_at(tk, Sk) for tk, Sk in zip(sol.t, S, strict=True)])
    traj = Trajectory(sol.t, S, U, "ivp", float("nan"), {"nfev": int(sol.nfev)})
    if sol.status != 0 or sol.t.size < t.size:
        t_bad = (float(sol.t_events[0][0]) if sol.status == 1
                 else float(sol.t[-1] if sol.t.size else 0))
        if sol.status == 1:
            x_bad = sol.y_events[0][0]
            i = int(np.argmax(np.abs(x_bad)))
            raise SimulationBlowUp(t_bad, name_of(i), float(x_bad[i]), threshold, partial=traj)
        raise SimulationBlowUp(t_bad, f"solve_ivp ({sol.message})", float("nan"), threshold,
                               partial=traj)
    for k in range(1, t.size):
        _check(S[k], t[k], threshold, name_of, U[k],
               partial=lambda k=k: Trajectory(sol.t[:k], S[:k], U[:k], "ivp", float("nan")))
    if progress is not None:
        progress(t.size - 1, t.size - 1)
    return traj
