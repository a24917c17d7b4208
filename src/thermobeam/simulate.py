"""Time integration of a semi-discrete linear model ``dS/dt = A S + B U(t) [+ f(t)]``.

Methods (``method=``):

``expm`` (default)
    Exact for the LTI semi-discrete system: the propagator ``expm(A h)`` is built once for the
    output step ``h`` and applied at the output cadence.  With a time-varying input U(t) the
    input is held first-order (linear between internal steps) and the step is exact for such
    input (Van Loan augmented exponential), so there is no stability limit on the step.
``radau``
    The L-stable rational propagator ``R(A h)^m`` with ``R`` the stability function of the
    3-stage Radau IIA method (Pade (2,3), order 5), built once as a dense matrix from two
    shifted LU solves in balanced coordinates (:func:`radau_propagator`), ``h = dt_out / m``
    with ``m`` a power of two (internal step ``dt``, default 0.005).  For the blade's stiff,
    very non-normal closed loops it is far more accurate than ``expm``, whose scaling and
    squaring (~40 squarings for norms ~1e13) amplifies round-off into a visible error of
    X(t) (3e-4 at nx = 160, 16 % at nx = 240; docs/expm_accuracy.md).  No input signal.
``rk4``
    Classical explicit Runge–Kutta 4 with internal step ``dt``.  Its stability limit
    ``dt * max|lambda(A)| <= 2.78`` is checked before the run (:class:`TimeStepError`);
    accepts state feedback ``U = feedback(t, S)`` of any form.
``ivp``
    scipy's ``solve_ivp`` on the same operator (method of lines, default ``Radau`` with the exact
    Jacobian ``A``); used as a baseline and for forced (manufactured-solution) runs.

Every matrix exponential is taken after a diagonal balancing similarity (:func:`expm_balanced`):
the blade's semi-discrete operator has entries from 1 to 7e12 (the heat boundary u(0) = q d +
p2 X eliminated into D2), and the plain scaling-and-squaring expm then loses 3 digits over a
closed-loop transient; balanced, the loss is 10-300 times smaller (docs/numerics.md).

Only the output times are stored.  After every output step the state is checked: a non-finite
entry or one exceeding ``blowup_threshold`` raises :class:`SimulationBlowUp`, naming the time
and the state component, with the trajectory recorded so far attached (``exc.partial``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.integrate
import scipy.linalg

from .errors import ParameterError, SimulationBlowUp, TimeStepError

METHODS = ("expm", "radau", "rk4", "ivp")
RK4_STABILITY_LIMIT = 2.78  # |lambda h| on the negative real axis; 2.83 on the imaginary axis


@dataclass
class Trajectory:
    """States at the output times: ``t`` (K,), ``S`` (K, size), ``U`` (K,)."""

    t: np.ndarray
    S: np.ndarray
    U: np.ndarray
    method: str
    dt: float
    info: dict = field(default_factory=dict)


def output_times(t_final: float, dt_out: float) -> np.ndarray:
    """Output grid 0, dt_out, ..., t_final (t_final must be a multiple of dt_out)."""
    if not (np.isfinite(t_final) and t_final > 0):
        raise ParameterError("t_final", "must be finite and > 0", t_final)
    if not (np.isfinite(dt_out) and dt_out > 0):
        raise ParameterError("dt_out", "must be finite and > 0", dt_out)
    K = int(round(t_final / dt_out))
    if K < 1 or abs(K * dt_out - t_final) > 1e-9 * max(1.0, t_final):
        raise ParameterError("dt_out", f"must divide t_final = {t_final} into whole steps", dt_out)
    if K > 10_000_000:
        raise ParameterError("dt_out", "gives more than 1e7 output times", dt_out)
    return np.linspace(0.0, t_final, K + 1)


def spectral_radius(A: np.ndarray) -> float:
    return float(np.abs(np.linalg.eigvals(A)).max())


def rk4_step_limit(A: np.ndarray) -> float:
    """Largest RK4 step with all ``lambda h`` inside the stability region (real-axis bound)."""
    return RK4_STABILITY_LIMIT / spectral_radius(A)


def propagate(
    A: np.ndarray,
    B: np.ndarray,
    S0: np.ndarray,
    t_final: float,
    dt_out: float,
    *,
    U: Callable[[float], float] | None = None,
    feedback: Callable[[float, np.ndarray], float] | None = None,
    forcing: Callable[[float], np.ndarray] | None = None,
    method: str = "expm",
    dt: float | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    ivp_method: str = "Radau",
    blowup_threshold: float = 1e150,
    name_of: Callable[[int], str] | None = None,
    progress: Callable[[int, int], None] | None = None,
    propagator: np.ndarray | None = None,
) -> Trajectory:
    """Integrate ``dS/dt = A S + B U + forcing(t)`` from ``S0`` and record at ``dt_out``.

    ``U(t)`` is an open-loop input signal, ``feedback(t, S)`` a state feedback (rk4, ivp);
    a linear state feedback ``U = F S`` is best folded into ``A`` (exact with expm).
    ``propagator``: a precomputed ``expm(A dt_out)`` (method expm, no input signal), so that
    several runs of one operator build it once (:func:`expm_propagator`).
    """
    t = output_times(t_final, dt_out)
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(-1, 1)
    S0 = np.asarray(S0, dtype=float)
    if A.shape != (S0.size, S0.size) or B.shape[0] != S0.size:
        raise ParameterError("S0", f"size {S0.size} does not match the operator {A.shape}")
    if U is not None and feedback is not None:
        raise ParameterError("U", "give either an input signal U(t) or a feedback, not both")
    if method not in METHODS:
        raise ParameterError("method", f"must be one of {METHODS}", method)
    if method in ("expm", "radau") and (feedback is not None or forcing is not None):
        raise ParameterError("method", f"'{method}' takes no feedback/forcing callables: fold a "
                             "linear feedback into A, or use 'rk4' / 'ivp'", method)
    if method == "radau" and U is not None:
        raise ParameterError("method", "'radau' takes no input signal U(t): use 'expm'", method)
    name_of = name_of or (lambda i: f"state[{i}]")
    K = t.size - 1
    S = np.empty((K + 1, S0.size))
    Uout = np.zeros(K + 1)
    S[0] = S0

    def input_at(tk: float, Sk: np.ndarray) -> float:
        if U is not None:
            return float(U(tk))
        if feedback is not None:
            return float(feedback(tk, Sk))
        return 0.0

    Uout[0] = input_at(0.0, S0)
    _check(S0, 0.0, blowup_threshold, name_of, None)

    if method == "ivp":
        return _ivp_run(A, B, S0, t, input_at, forcing, rtol, atol, ivp_method,
                        blowup_threshold, name_of, progress)
    if method in ("expm", "radau") and propagator is not None and U is None:
        P = np.asarray(propagator, dtype=float)
        if P.shape != A.shape:
            raise ParameterError("propagator", f"must have the operator's shape {A.shape}")
        stepper, h = (lambda tk, tb, Sk: P @ Sk), dt_out
    elif method == "radau":
        P = radau_propagator(A, dt_out, dt)
        stepper, h = (lambda tk, tb, Sk: P @ Sk), dt_out
    elif method == "expm":
        stepper, h = _expm_stepper(A, B, dt_out, dt, U)
    else:
        stepper, h = _rk4_stepper(A, B, dt_out, dt, input_at, forcing)

    for k in range(K):
        S[k + 1] = stepper(t[k], t[k + 1], S[k])
        Uout[k + 1] = input_at(t[k + 1], S[k + 1])
        try:
            _check(S[k + 1], t[k + 1], blowup_threshold, name_of, Uout[k + 1])
        except SimulationBlowUp as exc:
            exc.partial = Trajectory(t[: k + 1], S[: k + 1], Uout[: k + 1], method, h)
            raise
        if progress is not None:
            progress(k + 1, K)
    return Trajectory(t, S, Uout, method, h)


def expm_balanced(M: np.ndarray) -> np.ndarray:
    """``expm(M)`` computed as ``T expm(T^-1 M T) T^-1`` with the diagonal (power-of-two, so
    exact) balancing ``T`` of LAPACK's gebal: the same matrix in exact arithmetic, far less
    round-off for badly scaled M."""
    M = np.asarray(M, dtype=float)
    Bm, (scale, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    return (scale[:, None] * scipy.linalg.expm(Bm)) / scale[None, :]


def expm_propagator(A: np.ndarray, dt_out: float) -> np.ndarray:
    """``expm(A dt_out)``: the exact one-step propagator of ``dS/dt = A S`` (balanced)."""
    return expm_balanced(np.asarray(A, dtype=float) * dt_out)


# Radau IIA (3 stages) stability function R(z) = P(z)/Q(z), Pade (2,3), in partial fractions
# R(z) = sum_i r_i / (z - rho_i): one real pole and a complex pair (Hairer & Wanner, IV.5).
_RADAU_Q = np.array([-1.0 / 60.0, 3.0 / 20.0, -3.0 / 5.0, 1.0])
_RADAU_P = np.array([1.0 / 20.0, 2.0 / 5.0, 1.0])
_RADAU_RHO = np.roots(_RADAU_Q)
_RADAU_RES = np.polyval(_RADAU_P, _RADAU_RHO) / np.polyval(np.polyder(_RADAU_Q), _RADAU_RHO)
RADAU_DEFAULT_DT = 0.005


def radau_propagator(A: np.ndarray, dt_out: float, dt: float | None = None) -> np.ndarray:
    """``R(A h)^m`` (see the module docstring), ``m`` the smallest power of two with
    ``dt_out / m <= dt`` (default :data:`RADAU_DEFAULT_DT`).

    Each resolvent ``(A h - rho I)^-1`` is a backward-stable LU solve, whose error acts like a
    relative perturbation of A (harmless), unlike the repeated squaring inside expm.
    """
    A = np.asarray(A, dtype=float)
    if not (np.isfinite(dt_out) and dt_out > 0):
        raise ParameterError("dt_out", "must be finite and > 0", dt_out)
    dt = RADAU_DEFAULT_DT if dt is None else dt
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError("dt", "must be finite and > 0", dt)
    m = 1
    while dt_out / m > dt * (1 + 1e-12):
        m *= 2
    Bm, (scale, _) = scipy.linalg.matrix_balance(A * (dt_out / m), permute=False, separate=True)
    n = A.shape[0]
    eye = np.eye(n)
    ir = int(np.argmin(np.abs(_RADAU_RHO.imag)))
    ic = next(i for i in range(3) if i != ir and _RADAU_RHO[i].imag > 0)
    P = _RADAU_RES[ir].real * scipy.linalg.solve(Bm - _RADAU_RHO[ir].real * eye, eye)
    P += 2.0 * (_RADAU_RES[ic] * scipy.linalg.solve(Bm - _RADAU_RHO[ic] * eye,
                                                    eye.astype(complex))).real
    while m > 1:
        P = P @ P
        m //= 2
    return (scale[:, None] * P) / scale[None, :]


def propagate_sampled(
    A: np.ndarray,
    G: np.ndarray,
    measure: Callable[[float, np.ndarray], np.ndarray],
    S0: np.ndarray,
    t_final: float,
    dt_out: float,
    period: float,
    *,
    blowup_threshold: float = 1e150,
    name_of: Callable[[int], str] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Trajectory:
    """Integrate ``dS/dt = A S + G y_k`` on ``[t_k, t_k + period)`` with the sample
    ``y_k = measure(t_k, S(t_k))`` held constant (zero-order hold), exactly (Van Loan:
    ``expm([[A, G], [0, 0]] h)``), and record at ``dt_out``.

    One of ``period`` and ``dt_out`` must be a whole multiple of the other.  ``Trajectory.info``
    keeps the samples (``y``) and their times (``t_y``).
    """
    t = output_times(t_final, dt_out)
    A = np.asarray(A, dtype=float)
    G = np.asarray(G, dtype=float)
    S0 = np.asarray(S0, dtype=float)
    if G.ndim != 2 or G.shape[0] != S0.size or A.shape != (S0.size, S0.size):
        raise ParameterError("S0", f"size {S0.size} does not match the operator {A.shape} / "
                             f"injection {G.shape}")
    if not (np.isfinite(period) and period > 0):
        raise ParameterError("period", "must be finite and > 0", period)
    h = min(period, dt_out)
    ratio = max(period, dt_out) / h
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ParameterError("period", f"and dt_out = {dt_out} must be whole multiples of one "
                             "another", period)
    per_sample = int(round(period / h))
    per_output = int(round(dt_out / h))
    n, p = A.shape[0], G.shape[1]
    M = np.zeros((n + p, n + p))
    M[:n, :n] = A * h
    M[:n, n:] = G * h
    E = expm_balanced(M)
    P, Gam = E[:n, :n], E[:n, n:]
    name_of = name_of or (lambda i: f"state[{i}]")
    K = t.size - 1
    S = np.empty((K + 1, n))
    S[0] = S0
    _check(S0, 0.0, blowup_threshold, name_of, None)
    x = S0.copy()
    ys, tys = [], []
    n_steps = K * per_output
    y = None
    for j in range(n_steps):
        if j % per_sample == 0:
            tj = j * h
            y = np.asarray(measure(tj, x), dtype=float)
            if y.size != p:
                raise ParameterError("measurement", f"returned {y.size} values at t = {tj:.6g}; "
                                     f"the observer takes {p}")
            y = y.reshape(p)
            if not np.all(np.isfinite(y)):
                raise ParameterError("measurement", f"returned a non-finite sample at t = {tj:.6g}")
            ys.append(y)
            tys.append(tj)
        x = P @ x + Gam @ y
        if (j + 1) % per_output == 0:
            k = (j + 1) // per_output
            S[k] = x
            try:
                _check(x, t[k], blowup_threshold, name_of, None)
            except SimulationBlowUp as exc:
                exc.partial = Trajectory(t[: k], S[: k], np.zeros(k), "expm-zoh", h)
                raise
            if progress is not None:
                progress(k, K)
    info = {"y": np.array(ys), "t_y": np.array(tys), "period": period}
    return Trajectory(t, S, np.zeros(K + 1), "expm-zoh", h, info)


def _check(Sk, tk, threshold, name_of, Uk) -> None:
    bad = ~np.isfinite(Sk) | (np.abs(Sk) > threshold)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise SimulationBlowUp(float(tk), name_of(i), float(Sk[i]), threshold)
    if Uk is not None and not (np.isfinite(Uk) and abs(Uk) <= threshold):
        raise SimulationBlowUp(float(tk), "U", float(Uk), threshold)


def _substeps(dt_out: float, dt: float | None) -> int:
    if dt is None:
        return 1
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError("dt", "must be finite and > 0", dt)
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
            ua, ub = float(U(ta)), float(U(ta + h))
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
            f"(= {RK4_STABILITY_LIMIT} / max|eig(A)|, max|eig(A)| = {RK4_STABILITY_LIMIT / limit:.3e}); "
            "use method='expm' or a smaller dt"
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
    sol = scipy.integrate.solve_ivp(f, (t[0], t[-1]), S0, method=ivp_method, t_eval=t,
                                    rtol=rtol, atol=atol, jac=jac, events=too_large)
    S = sol.y.T
    U = np.array([input_at(tk, Sk) for tk, Sk in zip(sol.t, S)])
    traj = Trajectory(sol.t, S, U, "ivp", float("nan"), {"nfev": int(sol.nfev)})
    if sol.status != 0 or sol.t.size < t.size:
        t_bad = float(sol.t_events[0][0]) if sol.status == 1 else float(sol.t[-1] if sol.t.size else 0)
        if sol.status == 1:
            x_bad = sol.y_events[0][0]
            i = int(np.argmax(np.abs(x_bad)))
            exc = SimulationBlowUp(t_bad, name_of(i), float(x_bad[i]), threshold)
        else:
            exc = SimulationBlowUp(t_bad, f"solve_ivp ({sol.message})", float("nan"), threshold)
        exc.partial = traj
        raise exc
    for k in range(1, t.size):
        _check(S[k], t[k], threshold, name_of, U[k])
    if progress is not None:
        progress(t.size - 1, t.size - 1)
    return traj
