"""A reduced-order digital LQG of the real blade: modal truncation, exact sampling, spillover.

The full-order LQG of :mod:`thermobeam.digital.lqg` models every mode of the Kelvin–Voigt blade,
including the lightly damped high-frequency ones (damping ratio tau w / 2), and acts on them
through a predictor that must know their phase per sample exactly.  This module designs the
same kind of controller on a modal truncation of the plant, and measures it on the FULL plant.

**Reduction** (:func:`reduce_plant`).  The open-loop eigen-decomposition of the design plant
``zeta' = A zeta + B u`` (restricted, balanced coordinates of :func:`thermobeam.digital.lqg.
continuous_plant`), right eigenvectors V and left eigenvectors W (scipy's ``eig(left=True)``).
The kept set is every eigenvalue with ``|lambda| <= cutoff`` (default 1.5 x the largest
unstable |lambda|) plus every unstable one.  The kept right eigenvectors are written in real
form ``T = [Re v, Im v]`` per conjugate pair (one column per real mode), each v scaled so
that its tip displacement is 1 (a canonical basis: the same modal coordinates on every
machine and every grid that resolves the modes, so that gains on them can be stored and
carried to another grid); the left ones ``S = [Re w, Im w]`` (their scale does not
matter).  The projector
``P = (S^T T)^-1 S^T`` (biorthogonal: ``P T = I``, and P annihilates every dropped right
eigenvector, since left and right eigenvectors of distinct eigenvalues are orthogonal) gives

    A_r = P A T,  B_r = P B,  C_r = C T,  q = P zeta   (the modal coordinates).

``A_r`` is block diagonal up to rounding (2x2 blocks [[a, b], [-b, a]] for the pairs), and its
eigenvalues are the kept eigenvalues of A.  The reduced model is a :class:`~thermobeam.
digital.ContinuousPlant` whose lift is ``lift T`` and whose restrict is ``P restrict`` (so the
energy ``T^T Q_E T``, the heat form, the tip row ``lift[X] T`` and the state noise
``P diag(1/w) P^T`` are the full plant's forms restricted to the kept modes), so
:func:`thermobeam.digital.lqg.sample` and :func:`thermobeam.digital.lqg.design_lqg` apply unchanged:
the sampled reduced model is exact for the reduced continuous model (same delay handling).

**Design** (:func:`design_reduced`).  The LQG of :func:`thermobeam.digital.lqg.design_lqg` on the
sampled reduced model: LQR weight = modal energy + q_tip X^2 (+ q_Y Y^2), input weight R, and
the Kalman predictor with input-disturbance and white state noise.  Defaults
(:data:`REDUCED_WEIGHTS`, :data:`REDUCED_NOISE`): R = 100 (1e4 x the full-order 1e-2) and input
noise 1e-2 (10 x), so that the control is close to the minimum-energy stabilisation of the
unstable modes and the predictor, which trusts the model less, keeps its bandwidth near the
cutoff; sensor noise as in the full design.

**Closed loop with the full plant** (:func:`reduced_closed_loop`).  The controller's state is
its own ``(q_hat, m)``; it reads the FULL sampled plant's measurements y and its command u
drives the full plant: on ``(x, m, q_hat)``::

    x+ = Phi x + Gamma1 m + Gamma0 u,   m+ = u,   u = F_q q_hat + F_m m
    y+ = Cx x + Cm m + D u
    q_hat+ = Phi_r q_hat + Gamma1_r m + Gamma0_r u + L (y+ - Cx_r q_hat - Cm_r m - D_r u)

Its spectral radius is the spillover check: the dropped modes are excited by u (control
spillover) and seen in y (observation spillover), and nothing in the design accounts for them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg

from thermobeam._core import validation as check
from thermobeam._core.readonly import readonly
from thermobeam.digital import lqg as dg
from thermobeam.errors import ParameterError

#: Default LQR weights of the reduced design (module docstring): R 1e4 x the full-order one.
REDUCED_WEIGHTS = dg.DigitalWeights(tip=100.0, tip_rotation=1.0, heat=0.0, input=100.0)
#: Default Kalman noise of the reduced design: input disturbance 10 x the full-order one.
REDUCED_NOISE = dg.SensorNoise(input=1e-2)


@dataclass(frozen=True, eq=False)
class ReducedPlant:
    """A modal truncation of a :class:`~thermobeam.digital.lqg.ContinuousPlant` (module docstring).

    Parameters
    ----------
    plant : ContinuousPlant
        The reduced model (A_r, B_r, C_r, forms on the modal coordinates q).
    full : ContinuousPlant
        The plant it was taken from.
    T : ndarray, (n, r)
        Real right modal basis: ``zeta ~ T q``.
    P : ndarray, (r, n)
        Biorthogonal projector: ``q = P zeta``, ``P T = I``.
    eigenvalues : ndarray, (r,)
        The kept eigenvalues of ``full.A``.
    cutoff : float
        The |lambda| cutoff used.
    """

    plant: dg.ContinuousPlant
    full: dg.ContinuousPlant
    T: np.ndarray
    P: np.ndarray
    eigenvalues: np.ndarray
    cutoff: float

    @property
    def r(self) -> int:
        return self.T.shape[1]


def _canonical(v: np.ndarray, cp: dg.ContinuousPlant) -> np.ndarray:
    """The right eigenvector ``v`` (design coordinates zeta) scaled so that a physical
    read-out of it is 1: its tip displacement X, or where the mode barely moves the tip, the
    largest of its measurements (tip, disk speed, root strain).  These are values of the
    continuum solution, independent of the basis of ker W^T that zeta is written in and
    converging with the grid, so the modal coordinates, and a controller's gains on them, are
    the same on every machine up to rounding (LAPACK returns eigenvectors with an arbitrary
    phase and scale) and on every grid that resolves the mode up to the discretisation
    error."""
    v = v / np.linalg.norm(v)
    read = np.r_[cp.tip(v), np.asarray(cp.C) @ v]
    # the tip unless it is small next to the measurements (relative to the rows' norms)
    scaled = read / np.r_[np.linalg.norm(cp.lift[cp.index["X"]]),
                          np.linalg.norm(cp.C, axis=1)]
    j = 0 if abs(scaled[0]) >= 1e-3 * np.abs(scaled).max() else int(np.argmax(np.abs(scaled)))
    return v / read[j]


def reduce_plant(cp: dg.ContinuousPlant, cutoff: float | None = None, *,
                 factor: float = 1.5) -> ReducedPlant:
    """The modal truncation of ``cp`` (module docstring).

    Every mode with |lambda| <= ``cutoff`` (default ``factor`` x the largest unstable
    |lambda|) and every unstable mode.

    Parameters
    ----------
    cp : ContinuousPlant
        The design plant (:func:`thermobeam.digital.lqg.continuous_plant`).
    cutoff : float, optional
        The |lambda| cutoff (1/time units), > 0; default ``factor`` x the largest unstable
        |lambda|.
    factor : float
        The multiple of the largest unstable |lambda| used when ``cutoff`` is omitted.

    Returns
    -------
    ReducedPlant
        The reduced model, its modal basis, projector and kept eigenvalues.

    Raises
    ------
    ParameterError
        Naming ``cutoff``, when it is omitted and the plant has no unstable mode, or when a
        cluster of repeated eigenvalues cannot be separated.
    """
    check.instance("cp", cp, dg.ContinuousPlant, "a ContinuousPlant (continuous_plant)")
    A = np.asarray(cp.A)
    lam, Wl, Vr = scipy.linalg.eig(A, left=True, right=True)
    unstable = lam.real > 0
    if cutoff is None:
        if not np.any(unstable):
            raise ParameterError("cutoff", "the plant has no unstable mode: give a cutoff")
        cutoff = float(factor * np.abs(lam[unstable]).max())
    cutoff = check.real("cutoff", cutoff, positive=True)
    keep = (np.abs(lam) <= cutoff) | unstable
    # Conjugate pairs: the Im > 0 member gives the 2x2 block.  A cluster of (numerically)
    # repeated eigenvalues (the U-only plant's double zero is a Jordan block: its two
    # eigenvectors are parallel) is kept as one block spanned by its right and left invariant
    # subspaces (ordered real Schur forms of A and A^T), not by eigenvectors.
    idx = np.flatnonzero(keep)
    idx = idx[np.argsort(np.abs(lam[idx]), kind="stable")]
    scale = max(float(np.abs(lam).max()), 1.0)
    tol = 1e-8 * scale
    cols_T, cols_S, kept, done = [], [], [], set()
    for i in idx:
        li = lam[i]
        if i in done or li.imag < -tol:
            continue
        cluster = [j for j in idx if abs(lam[j] - li) < 1e-6 * max(abs(li), 1.0)
                   or abs(lam[j] - np.conj(li)) < 1e-6 * max(abs(li), 1.0)]
        done.update(cluster)
        if len(cluster) > (1 if abs(li.imag) <= tol else 2):
            # the radius that separates the cluster: half the distance to the nearest other
            # eigenvalue (a Jordan block's computed eigenvalues spread like sqrt(eps))
            others = np.delete(lam, cluster)
            rad = 0.5 * float(min(np.abs(others - li).min(), np.abs(others - np.conj(li)).min()))

            def near(x, y=None, li=li, rad=rad):
                z = x if y is None else x + 1j * y
                return abs(z - li) < rad or abs(z - np.conj(li)) < rad
            _, Zr, sdim = scipy.linalg.schur(A, output="real", sort=near)
            _, Zl, sdim2 = scipy.linalg.schur(A.T, output="real", sort=near)
            if sdim != len(cluster) or sdim2 != len(cluster):
                raise ParameterError("cutoff", f"could not separate the eigenvalue cluster "
                                     f"at {li:.3g} ({len(cluster)}, {sdim}, {sdim2})")
            cols_T += list(Zr[:, :sdim].T)
            cols_S += list(Zl[:, :sdim].T)
            kept += [lam[j] for j in cluster]
        elif abs(li.imag) <= tol:                                 # real mode
            v, w = _canonical(Vr[:, i], cp).real, Wl[:, i].real
            cols_T.append(v)
            cols_S.append(w / np.linalg.norm(w))
            kept.append(li.real)
        else:                                                     # a pair: 2x2 block
            v, w = _canonical(Vr[:, i], cp), Wl[:, i]
            w = w / np.linalg.norm(w)
            cols_T += [v.real, v.imag]
            cols_S += [w.real, w.imag]
            kept += [li, np.conj(li)]
    T = np.array(cols_T).T
    S = np.array(cols_S).T
    P = np.linalg.solve(S.T @ T, S.T)
    Ar = P @ A @ T
    Br = P @ np.asarray(cp.B)
    Cr = np.asarray(cp.C) @ T
    lift = np.asarray(cp.lift) @ T
    restrict = P @ np.asarray(cp.restrict)
    red = replace(cp, A=readonly(Ar), B=readonly(Br), C=readonly(Cr),
                  energy=readonly(T.T @ cp.energy @ T), heat=readonly(T.T @ cp.heat @ T),
                  lift=readonly(lift), restrict=readonly(restrict))
    return ReducedPlant(red, cp, readonly(T), readonly(P), np.array(kept), float(cutoff))


def design_reduced(rp: ReducedPlant, period: float = 0.1, *, input_delay: float = 0.05,
                   measurement_delay: float = 0.05,
                   weights: dg.DigitalWeights = REDUCED_WEIGHTS,
                   noise: dg.SensorNoise = REDUCED_NOISE) -> dg.DigitalController:
    """The LQG on the exactly sampled reduced model (module docstring).

    A :class:`~thermobeam.digital.lqg.DigitalController` whose model is the reduced sampled
    plant (its state is (q_hat, m)).

    Parameters
    ----------
    rp : ReducedPlant
        The reduced plant (:func:`reduce_plant`).
    period : float
        The controller period h > 0 (time units 1/omega0).
    input_delay : float
        delta_u in [0, h].
    measurement_delay : float
        delta_y in [0, h].
    weights : DigitalWeights
        LQR weights (default :data:`REDUCED_WEIGHTS`).
    noise : SensorNoise
        Kalman noise levels (default :data:`REDUCED_NOISE`).

    Returns
    -------
    DigitalController
        The controller on the reduced model.
    """
    check.instance("rp", rp, ReducedPlant, "a ReducedPlant (reduce_plant)")
    sp = dg.sample(rp.plant, period, input_delay=input_delay,
                   measurement_delay=measurement_delay)
    return dg.design_lqg(sp, weights, noise)


def reduced_closed_loop(ctrl: dg.DigitalController, plant: dg.SampledPlant) -> np.ndarray:
    """The sampled loop of the (reduced) controller ``ctrl`` with the sampled ``plant``.

    The plant of full order, any grid or parameters; the loop on ``(x, m, q_hat)`` (module
    docstring).

    Parameters
    ----------
    ctrl : DigitalController
        The reduced controller (:func:`design_reduced`).
    plant : SampledPlant
        The sampled full plant, with the controller's inputs and sensors.

    Returns
    -------
    numpy.ndarray
        The one-step matrix, (n + n_u + r) square.

    Raises
    ------
    ParameterError
        If ``plant`` has other inputs or sensors than the controller.
    """
    c = ctrl.model
    pp = plant.plant
    if pp.inputs != c.plant.inputs or pp.sensors != c.plant.sensors:
        raise ParameterError("plant", "must have the controller's inputs and sensors")
    n, k, r = pp.n, pp.n_u, c.plant.n
    ny = plant.Cx.shape[0]
    Fq, Fm = ctrl.F[:, :r], ctrl.F[:, r:]
    L = ctrl.L
    N = n + k + r
    sx, sm, sq = slice(0, n), slice(n, n + k), slice(n + k, N)
    # u as a row block on the loop state
    U = np.zeros((k, N))
    U[:, sm] = Fm
    U[:, sq] = Fq
    M = np.zeros((N, N))
    M[sx, sx] = plant.Phi
    M[sx, sm] = plant.Gamma1
    M[sx] += plant.Gamma0 @ U
    M[sm] = U
    Y = np.zeros((ny, N))          # y_{k+1} of the full plant
    Y[:, sx] = plant.Cx
    Y[:, sm] = plant.Cm
    Y += plant.D @ U
    Yh = np.zeros((ny, N))         # the controller's prediction of it
    Yh[:, sq] = c.Cx
    Yh[:, sm] = c.Cm
    Yh += c.D @ U
    M[sq, sq] = c.Phi
    M[sq, sm] += c.Gamma1
    M[sq] += c.Gamma0 @ U + L @ (Y - Yh)
    return M


def reduced_loop_rate(ctrl: dg.DigitalController, plant: dg.SampledPlant) -> dg.LoopRate:
    """Spectral radius and rate ``log(rho) / h`` (the plant's period) of
    :func:`reduced_closed_loop`.

    Parameters
    ----------
    ctrl : DigitalController
        The reduced controller.
    plant : SampledPlant
        The sampled full plant.

    Returns
    -------
    LoopRate
        The spectral radius, the rate, stability and the plant's period.
    """
    ev = np.linalg.eigvals(reduced_closed_loop(ctrl, plant))
    rho = float(np.abs(ev).max())
    return dg.LoopRate(rho, float(np.log(rho) / plant.period), bool(rho < 1.0), plant.period)


def extra_delay_margin(ctrl: dg.DigitalController, plant: dg.ContinuousPlant, *,
                       tol: float = 2e-3) -> float:
    """The largest extra input delay the controller survives on the full ``plant``.

    By bisection on [0, h - delta_u]; the limit when stable throughout, -inf when unstable at
    zero.

    Parameters
    ----------
    ctrl : DigitalController
        The reduced controller (its period and design delays are kept).
    plant : ContinuousPlant
        The full continuous plant, sampled at each delay tried.
    tol : float
        The bisection's width (time units 1/omega0).

    Returns
    -------
    float
        The extra input delay, in [0, h - delta_u], or -inf.
    """
    c = ctrl.model
    h, du, dy = c.period, c.input_delay, c.measurement_delay

    def stable(e):
        return reduced_loop_rate(ctrl, dg.sample(plant, h, input_delay=du + e,
                                                 measurement_delay=dy)).stable

    return dg.largest_stable(stable, h - du, tol)


__all__ = [
    "REDUCED_NOISE",
    "REDUCED_WEIGHTS",
    "ReducedPlant",
    "design_reduced",
    "extra_delay_margin",
    "reduce_plant",
    "reduced_closed_loop",
    "reduced_loop_rate",
]
