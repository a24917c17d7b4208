"""A robust digital output feedback of the real blade: one reduced-order controller tuned to
hold a whole set of plants (simultaneous stabilisation).

**Why.**  The LQG of :mod:`thermobeam.digital.reduced` holds its own plant, but a 5 % error in
the blade's stiffness or density destabilises it: E and rho set the time scale omega0 ~
sqrt(E/rho), and the controller predicts the phase per sample of lightly damped modes from the
nominal time scale (docs/digital_control.md §8).  The cure is to design against the error
itself: one controller that stabilises every plant of a training set spanning the parameter
box, the delays and the flow.

**Structure.**  The controller of :func:`thermobeam.digital.reduced.design_reduced`: a
predictor on the canonical modal truncation of the design plant (:func:`~thermobeam.
digital_reduced.reduce_plant`), state ``(q_hat, m)``, with the exact sampled-data model of the
truncation (period h, input delay delta_u, measurement delay delta_y) and two free gains::

    u_k = F (q_hat_k, m_k),   q_hat_{k+1} = Phi_r q_hat + Gamma1_r m + Gamma0_r u
                                            + L (y_{k+1} - Cx_r q_hat - Cm_r m - D_r u)

Inputs and sensors are the design plant's (default: disk torque and root moment; tip
displacement, disk speed and root strain, :data:`thermobeam.digital.lqg.SENSORS`).

**Synthesis** (:func:`design_robust`).  F and L start from the reduced LQG and minimise the
largest spectral radius of the closed loops of the controller with every sampled FULL plant of
the training set (:class:`Perturbation`: blade E, G, rho and flow-density factors, extra input
and measurement delays; each plant in the controller's units, :func:`thermobeam.digital.lqg.
plant_in_units_of`).  That maximum is nonsmooth, so it is smoothed as ``f = r_max + log(sum_i
exp(beta (r_i - r_max))) / beta`` over the eigenvalue moduli r_i within ``window`` of the
largest of each plant, and minimised by BFGS for an increasing sequence of beta (the approach
of HIFOO: Burke, Henrion, Lewis & Overton, "HIFOO - a MATLAB package for fixed-order controller
design and H-infinity optimization", IFAC ROCOND 2006; and of multi-model fixed-order design,
Gumussoy, Henrion, Millstone & Overton, "Multiobjective robust control with HIFOO 2.0", IFAC
ROCOND 2009).  The gradient is exact: for a simple eigenvalue lambda of the loop M with right
and left eigenvectors v, w, ``d|lambda| = Re(conj(lambda) / |lambda| w^H dM v / (w^H v))``,
and M is affine in F and L but for the product L (D - D_r) F (:func:`smoothed_radius`).

A training set is not a guarantee for the box it samples: ``scripts/robust_study.py``
measures every margin on plants outside the training set and on finer grids.

**Stored design.**  The ``real-blade`` preset's controller is designed once
(``scripts/robust_study.py --design``) and stored with the package
(:data:`STORED_DESIGN`: F and L on the canonical modal coordinates, the kept eigenvalues and the
settings); :func:`preset_controller` rebuilds the reduced model (a second), checks that its
eigenvalues, input and output columns are the stored ones, and uses the stored gains, or
designs afresh (minutes) for any other configuration.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize

from thermobeam._core import validation as check
from thermobeam._core.readonly import readonly
from thermobeam.digital import lqg as dg
from thermobeam.digital import reduced as dr
from thermobeam.errors import ParameterError
from thermobeam.io.records import Record
from thermobeam.robustness.implemented import full_model

#: The stored design of the ``real-blade`` preset (module docstring).
STORED_DESIGN = Path(__file__).resolve().parents[1] / "data" / "real_blade_robust.json"


@dataclass(frozen=True)
class Perturbation(Record):
    """One plant of a training or test set: the blade and flow changed by factors, the delays
    by extra amounts.

    Parameters
    ----------
    E, G, rho : float
        Factors (> 0) on the blade's Young's modulus, shear modulus and density ([blade] E, G,
        rho): E and rho change omega0, so the plant runs on another time scale, in which the
        controller's period and delays are converted.
    flow_density : float
        Factor (> 0) on the flow's density ([flow] density): the aerodynamic damping k1.
    input_delay, measurement_delay : float
        Extra delays (time units 1/omega0 of the design blade) added to the design's; the
        sums must stay in [0, h].
    """

    E: float = 1.0
    G: float = 1.0
    rho: float = 1.0
    flow_density: float = 1.0
    input_delay: float = 0.0
    measurement_delay: float = 0.0

    def __post_init__(self) -> None:
        for k in ("E", "G", "rho", "flow_density"):
            check.real(f"perturbation.{k}", getattr(self, k), positive=True)
        for k in ("input_delay", "measurement_delay"):
            check.real(f"perturbation.{k}", getattr(self, k))

    @property
    def label(self) -> str:
        """A short name: the factors and delays that differ from nominal."""
        parts = [f"{k} x{getattr(self, k):g}" for k in ("E", "G", "rho", "flow_density")
                 if getattr(self, k) != 1.0]
        parts += [f"{k} {getattr(self, k):+g}" for k in ("input_delay", "measurement_delay")
                  if getattr(self, k) != 0.0]
        return ", ".join(parts) or "nominal"


def _corners() -> tuple[Perturbation, ...]:
    return tuple(Perturbation(E=e, G=g, rho=r) for e in (0.95, 1.05) for g in (0.95, 1.05)
                 for r in (0.95, 1.05))


#: The plants added by the adaptive refinement (``scripts/robust_study.py --adapt``): each the
#: least stable point of a line scan of E, G or rho alone over [0.95, 1.05] (step 0.0025)
#: of the design of the time, added until every scanned point was stable (docs/real_blade.md
#: §4).  Chosen to make the design work: the atlas's scans and the held-out points measure it.
REFINEMENT_TRAINING: tuple[Perturbation, ...] = (
    Perturbation(E=1.045), Perturbation(G=1.015), Perturbation(rho=0.965),
    Perturbation(E=1.0425), Perturbation(rho=0.95), Perturbation(G=0.97))

#: The default training set: nominal, the 8 corners of the +-5 % box in (E, G, rho), G alone
#: at +-5 %, the delays around the design's, the flow density at +-20 %, and
#: :data:`REFINEMENT_TRAINING`.  A training set only samples the box: the atlas measures what
#: holds between its points.  The delays
#: include samples taken after the command's update (measurement delay below, or input delay
#: below, the design's 0.05 = h - delta_y): the root strain then already carries the new root
#: moment (the Kelvin–Voigt strain follows a moment step within a few tau = 1e-4), a
#: feedthrough the nominal loop does not have, switched on within a few tau after the update
#: (1e-4 to 1e-3 here); without these plants a design failed 1e-4 after its sampling
#: instant.
DEFAULT_TRAINING: tuple[Perturbation, ...] = (
    Perturbation(), *_corners(), Perturbation(G=0.95), Perturbation(G=1.05),
    Perturbation(input_delay=0.01), Perturbation(measurement_delay=0.01),
    Perturbation(measurement_delay=-1e-4), Perturbation(measurement_delay=-3e-4),
    Perturbation(measurement_delay=-1e-3), Perturbation(measurement_delay=-0.002),
    Perturbation(measurement_delay=-0.01), Perturbation(input_delay=-0.01),
    Perturbation(flow_density=0.8), Perturbation(flow_density=1.2), *REFINEMENT_TRAINING)


@dataclass(frozen=True)
class RobustSettings(Record):
    """What :func:`design_robust` designs.

    Parameters
    ----------
    nx : int
        Grid of the design plant and of the training plants.
    period, input_delay, measurement_delay : float
        The controller's period h and delays delta_u, delta_y (time units 1/omega0; the
        targets 0.1, 0.05, 0.05 are 34, 17 and 17 microseconds on the paper's blade).
    inputs : str
        :data:`thermobeam.digital.lqg.INPUTS`.
    training : tuple of Perturbation
        The plants the controller must hold together (nominal first, by convention).
    betas : tuple of float
        The smoothing sequence (module docstring).
    iterations : int
        BFGS iterations per beta.
    window : float
        Eigenvalue moduli within this of a plant's largest enter the smoothed maximum.
    """

    nx: int = 32
    period: float = 0.1
    input_delay: float = 0.05
    measurement_delay: float = 0.05
    inputs: str = "disk-torque+root-moment"
    training: tuple[Perturbation, ...] = DEFAULT_TRAINING
    betas: tuple[float, ...] = (1e3, 3e3, 1e4)
    iterations: int = 150
    window: float = 0.01

    @property
    def problem(self) -> tuple:
        """What the gains solve (grid, clock, inputs, training set), without how they were
        optimised (betas, iterations, window): a stored design applies to the same problem."""
        return (self.nx, self.period, self.input_delay, self.measurement_delay, self.inputs,
                self.training)

    def __post_init__(self) -> None:
        check.integer("settings.nx", self.nx, minimum=8)
        h = check.real("settings.period", self.period, positive=True)
        for k in ("input_delay", "measurement_delay"):
            v = check.real(f"settings.{k}", getattr(self, k), nonnegative=True)
            if v > h:
                raise ParameterError(f"settings.{k}", f"must be <= the period {h:g}", v)
        check.one_of("settings.inputs", self.inputs, dg.INPUTS)
        if not self.training:
            raise ParameterError("settings.training", "must hold at least one plant")
        for p in self.training:
            check.instance("settings.training", p, Perturbation, "a tuple of Perturbation")
        if not self.betas:
            raise ParameterError("settings.betas", "must not be empty")
        for b in self.betas:
            check.real("settings.betas", b, positive=True)
        check.integer("settings.iterations", self.iterations, minimum=0)
        check.real("settings.window", self.window, positive=True)


def perturbed_plant(scenario: Any, perturbation: Perturbation, nx: int, *, period: float,
                    input_delay: float, measurement_delay: float,
                    inputs: str = "disk-torque+root-moment") -> dg.SampledPlant:
    """The sampled full plant of ``scenario`` changed by ``perturbation``, in the units of
    ``scenario`` (:func:`thermobeam.digital.lqg.plant_in_units_of`), for a controller of
    ``period`` and delays (the design blade's time units, converted to the plant's).

    Parameters
    ----------
    scenario : Scenario
        The design scenario (a blade on the full Timoshenko model).
    perturbation : Perturbation
    nx : int
        The plant's grid.
    period, input_delay, measurement_delay : float
        The controller's clock and nominal delays (the perturbation's extra delays are added).
    inputs : str
        :data:`thermobeam.digital.lqg.INPUTS`.
    """
    check.instance("perturbation", perturbation, Perturbation, "a Perturbation")
    p = perturbation
    b = scenario.blade.params
    over: dict[str, dict[str, float]] = {}
    if (p.E, p.G, p.rho) != (1.0, 1.0, 1.0):
        over["blade"] = {"E": b.E * p.E, "G": b.G * p.G, "rho": b.rho * p.rho}
    if p.flow_density != 1.0:
        if scenario.flow is None:
            raise ParameterError("perturbation.flow_density", "needs a scenario with [flow]")
        over["flow"] = {"density": scenario.flow.density * p.flow_density}
    changed = scenario.with_overrides(over) if over else scenario
    plant, ratio = dg.plant_in_units_of(changed, scenario, nx, inputs=inputs)
    return dg.sample(plant, period * ratio, input_delay=(input_delay + p.input_delay) * ratio,
                     measurement_delay=(measurement_delay + p.measurement_delay) * ratio)


@dataclass(frozen=True, eq=False)
class _LoopBlocks:
    """The closed loop of a reduced controller with one sampled plant, as the affine parts
    that :func:`smoothed_radius` differentiates (see :func:`thermobeam.digital.reduced.
    reduced_closed_loop` for the loop)."""

    M0: np.ndarray       # the loop with F = 0, L = 0
    E0: np.ndarray       # y_{k+1} - its prediction, with u = 0: (Y0 - Yh0)
    dD: np.ndarray       # D - D_r: the part of the prediction error that u drives
    G0: np.ndarray       # the plant's Gamma0
    n: int               # plant states
    N: int               # loop states


def _blocks(model: dg.SampledPlant, plant: dg.SampledPlant) -> _LoopBlocks:
    k, r = model.plant.n_u, model.plant.n
    ny = model.Cx.shape[0]
    n = plant.plant.n
    N = n + k + r
    sx, sm, sq = slice(0, n), slice(n, n + k), slice(n + k, N)
    M0 = np.zeros((N, N))
    M0[sx, sx] = plant.Phi
    M0[sx, sm] = plant.Gamma1
    M0[sq, sq] = model.Phi
    M0[sq, sm] += model.Gamma1
    Y0 = np.zeros((ny, N))
    Y0[:, sx] = plant.Cx
    Y0[:, sm] = plant.Cm
    Yh0 = np.zeros((ny, N))
    Yh0[:, sq] = model.Cx
    Yh0[:, sm] = model.Cm
    return _LoopBlocks(M0, Y0 - Yh0, plant.D - model.D, np.asarray(plant.Gamma0), n, N)


def _loop(model: dg.SampledPlant, b: _LoopBlocks, F: np.ndarray, L: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """The loop matrix and the prediction error rows Z (y_{k+1} minus its prediction)."""
    k, r = model.plant.n_u, model.plant.n
    n, N = b.n, b.N
    U = np.zeros((k, N))
    U[:, n:n + k] = F[:, r:]
    U[:, n + k:] = F[:, :r]
    M = b.M0.copy()
    M[:n] += b.G0 @ U
    M[n:n + k] = U
    Z = b.E0 + b.dD @ U
    M[n + k:] += model.Gamma0 @ U + L @ Z
    return M, Z


def smoothed_radius(model: dg.SampledPlant, blocks: Sequence[_LoopBlocks], F: np.ndarray,
                    L: np.ndarray, beta: float, window: float = 0.01
                    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The smoothed largest spectral radius over the loops (module docstring), its exact
    gradient in F and L, and each loop's spectral radius.

    Parameters
    ----------
    model : SampledPlant
        The controller's sampled reduced model.
    blocks : sequence of _LoopBlocks
        One per plant (:func:`_blocks`).
    F : ndarray, (n_u, r + n_u)
    L : ndarray, (r, n_y)
    beta : float
        Smoothing (> 0): the result exceeds the true maximum by at most log(count) / beta.
    window : float
        Moduli within ``window`` of each loop's largest enter the sum.

    Returns
    -------
    f : float
    dF, dL : ndarray
        df/dF, df/dL.
    radii : ndarray
        The spectral radius of each loop.
    """
    k, r = model.plant.n_u, model.plant.n
    terms, radii = [], []
    for b in blocks:
        M, Z = _loop(model, b, F, L)
        lam, W, V = scipy.linalg.eig(M, left=True, right=True)
        a = np.abs(lam)
        radii.append(a.max())
        for i in np.flatnonzero(a > a.max() - window):
            terms.append((a[i], lam[i], W[:, i], V[:, i], b, Z))
    top = max(t[0] for t in terms)
    weights = np.array([np.exp(beta * (t[0] - top)) for t in terms])
    total = weights.sum()
    f = top + np.log(total) / beta
    dF, dL = np.zeros_like(F), np.zeros_like(L)
    for wt, (_, li, w, v, b, Z) in zip(weights / total, terms, strict=True):
        coef = np.conj(li) / abs(li) / (np.conj(w) @ v)
        G = np.real(coef * np.outer(np.conj(w), v))      # d|lambda| / dM (entrywise)
        n = b.n
        Gq = G[n + k:]
        GU = b.G0.T @ G[:n] + G[n:n + k] + model.Gamma0.T @ Gq + (L @ b.dD).T @ Gq
        dF[:, r:] += wt * GU[:, n:n + k]
        dF[:, :r] += wt * GU[:, n + k:]
        dL += wt * Gq @ Z.T
    return float(f), dF, dL, np.array(radii)


@dataclass(frozen=True, eq=False)
class RobustDesign:
    """A robust digital controller (:func:`design_robust`) and how it was obtained.

    Parameters
    ----------
    controller : DigitalController
        The controller (its model the sampled reduced model; ``weights`` and ``noise`` those
        of the LQG it started from; its DARE residuals NaN, since F and L do not solve them;
        ``lqr_radius``, ``kalman_radius`` of the nominal reduced model with the new gains).
    start : DigitalController
        The reduced LQG it started from.
    reduced : ReducedPlant
        The modal truncation of the design plant.
    settings : RobustSettings
    start_rates, training_rates : ndarray
        log(spectral radius) / h of each training loop before and after.
    seconds : float
        Design time.
    stored : bool
        Whether the gains were read from :data:`STORED_DESIGN` rather than designed.
    """

    controller: dg.DigitalController
    start: dg.DigitalController
    reduced: dr.ReducedPlant
    settings: RobustSettings
    start_rates: np.ndarray
    training_rates: np.ndarray
    seconds: float
    stored: bool = False


def _controller(start: dg.DigitalController, F: np.ndarray, L: np.ndarray
                ) -> dg.DigitalController:
    s = start.model
    r_c = float(np.abs(np.linalg.eigvals(s.Ad + s.Bd @ F)).max())
    r_o = float(np.abs(np.linalg.eigvals(s.Phi - L @ s.Cx)).max())
    return replace(start, F=readonly(np.array(F)), L=readonly(np.array(L)),
                   lqr_residual=float("nan"), kalman_residual=float("nan"),
                   lqr_radius=r_c, kalman_radius=r_o)


def _start(scenario: Any, settings: RobustSettings
           ) -> tuple[dr.ReducedPlant, dg.DigitalController]:
    cp = dg.continuous_plant(full_model(scenario), settings.nx, inputs=settings.inputs)
    rp = dr.reduce_plant(cp)
    c0 = dr.design_reduced(rp, settings.period, input_delay=settings.input_delay,
                           measurement_delay=settings.measurement_delay)
    return rp, c0


def training_blocks(scenario: Any, model: dg.SampledPlant, settings: RobustSettings
                    ) -> list[_LoopBlocks]:
    """The loop blocks of every training plant (:func:`perturbed_plant`) of ``settings``.

    Parameters
    ----------
    scenario : Scenario
        The design scenario (a blade on the full Timoshenko model).
    model : SampledPlant
        The controller's sampled reduced model.
    settings : RobustSettings
        The grid, clock, inputs and training set.

    Returns
    -------
    list of _LoopBlocks
        One per training plant, in the order of ``settings.training``.
    """
    return [_blocks(model, perturbed_plant(
        scenario, p, settings.nx, period=settings.period, input_delay=settings.input_delay,
        measurement_delay=settings.measurement_delay, inputs=settings.inputs))
        for p in settings.training]


def design_robust(scenario: Any, settings: RobustSettings = RobustSettings(), *,
                  initial: RobustDesign | None = None,
                  log: Callable[[str], None] | None = None) -> RobustDesign:
    """The robust controller of ``scenario`` (module docstring).

    Parameters
    ----------
    scenario : Scenario
        A blade scenario on the full Timoshenko model (``[model] kind = "timoshenko"``) with
        Kelvin–Voigt damping (the digital plant's; :func:`thermobeam.digital.lqg.
        continuous_plant`).
    settings : RobustSettings
    initial : RobustDesign, optional
        Gains to start from instead of the reduced LQG: an earlier design whose reduced model
        has the same kept modes (eigenvalues within :data:`CONTINUATION_TOLERANCE`), on this
        grid or another (a continuation in the grid: the canonical modal coordinates of the
        same modes on two grids are the same up to the discretisation error).
    log : callable, optional
        Called with one line per smoothing stage.

    Returns
    -------
    RobustDesign
    """
    check.instance("settings", settings, RobustSettings, "RobustSettings")
    t0 = time.perf_counter()
    rp, c0 = _start(scenario, settings)
    model = c0.model
    blocks = training_blocks(scenario, model, settings)
    k, r = model.plant.n_u, model.plant.n
    ny = model.Cx.shape[0]
    nF = k * (r + k)

    def split(theta):
        return theta[:nF].reshape(k, r + k), theta[nF:].reshape(r, ny)

    theta = np.r_[np.ravel(c0.F), np.ravel(c0.L)]
    if initial is not None:
        check.instance("initial", initial, RobustDesign, "a RobustDesign")
        a, b = initial.reduced.eigenvalues, rp.eigenvalues
        if a.shape != b.shape or np.abs(a - b).max() > CONTINUATION_TOLERANCE * np.abs(b).max():
            raise ParameterError("initial", "was designed on a reduced model with other modes "
                                 "(another scenario, or a grid too coarse to resolve them)")
        theta = np.r_[np.ravel(initial.controller.F), np.ravel(initial.controller.L)]
    h = settings.period
    start_radii = smoothed_radius(model, blocks, *split(theta), settings.betas[0],
                                  settings.window)[3]
    for beta in settings.betas:
        def fun(th, beta=beta):
            f, dF, dL, _ = smoothed_radius(model, blocks, *split(th), beta, settings.window)
            return f, np.r_[dF.ravel(), dL.ravel()]

        res = scipy.optimize.minimize(fun, theta, jac=True, method="BFGS",
                                      options={"maxiter": settings.iterations, "gtol": 1e-12})
        theta = res.x
        if log is not None:
            radii = smoothed_radius(model, blocks, *split(theta), beta, settings.window)[3]
            log(f"beta {beta:g}: {res.nit} iterations, worst training rate "
                f"{np.log(radii.max()) / h:+.5f}")
    F, L = split(theta)
    radii = smoothed_radius(model, blocks, F, L, settings.betas[-1], settings.window)[3]
    return RobustDesign(_controller(c0, F, L), c0, rp, settings,
                        readonly(np.log(start_radii) / h), readonly(np.log(radii) / h),
                        time.perf_counter() - t0)


# --- the stored design ------------------------------------------------------------------------

def save_design(design: RobustDesign, path: str | Path, *, scenario_name: str) -> None:
    """Write ``design``'s gains, kept eigenvalues, reduced input and output columns and
    settings to ``path`` (JSON; :data:`STORED_DESIGN` for the preset).

    Parameters
    ----------
    design : RobustDesign
        The design to store (its training rates and design time are written too).
    path : str or Path
        The JSON file written (overwritten if it exists).
    scenario_name : str
        The name of the design's scenario, recorded in the file.
    """
    c = design.controller
    red = design.reduced.plant
    doc = {"scenario": scenario_name, "settings": design.settings.to_dict(),
           "F": np.asarray(c.F).tolist(), "L": np.asarray(c.L).tolist(),
           "eigenvalues": [[float(z.real), float(z.imag)] for z in design.reduced.eigenvalues],
           "B_r": np.asarray(red.B).tolist(), "C_r": np.asarray(red.C).tolist(),
           "training_rates": np.asarray(design.training_rates).tolist(),
           "design_seconds": design.seconds}
    Path(path).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def _settings_from(doc: dict[str, Any]) -> RobustSettings:
    s = dict(doc)
    s["training"] = tuple(Perturbation(**p) for p in s["training"])
    s["betas"] = tuple(s["betas"])
    return RobustSettings(**s)


#: Relative agreement of the kept eigenvalues for a design to start from another's gains.
CONTINUATION_TOLERANCE = 1e-2
#: Relative agreement of a rebuilt reduced model with the stored one for its gains to be used.
#: Not tighter: the neutral mode (lambda = 0, the blade and disk's angular momentum, conserved
#: with no disk damping) is computed to about 1e-5 of the largest read-out only: its read-outs
#: moved by 7e-6 between one and two BLAS threads, every other entry by 1e-10.
STORED_TOLERANCE = 1e-4


def load_design(scenario: Any, settings: RobustSettings = RobustSettings(),
                path: str | Path = STORED_DESIGN) -> RobustDesign | None:
    """The stored design at ``path`` for ``scenario`` and ``settings``, or None when it does
    not apply: the stored settings must pose ``settings``'s problem
    (:attr:`RobustSettings.problem`: the optimiser's settings may differ), and the reduced
    model rebuilt from
    ``scenario`` must have the stored kept eigenvalues, input and output columns (relative
    :data:`STORED_TOLERANCE`).

    Parameters
    ----------
    scenario : Scenario
        The design scenario (a blade on the full Timoshenko model).
    settings : RobustSettings
        The problem the design must solve.
    path : str or Path
        The stored design (JSON written by :func:`save_design`).

    Returns
    -------
    RobustDesign or None
        The design with the stored gains (``stored=True``, start rates NaN), or None.
    """
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    if _settings_from(doc["settings"]).problem != settings.problem:
        return None
    rp, c0 = _start(scenario, settings)
    lam = np.array([complex(a, b) for a, b in doc["eigenvalues"]])
    red = rp.plant
    for have, want in ((rp.eigenvalues, lam), (np.asarray(red.B), np.array(doc["B_r"])),
                       (np.asarray(red.C), np.array(doc["C_r"]))):
        if have.shape != want.shape or (np.abs(have - want).max()
                                        > STORED_TOLERANCE * max(np.abs(want).max(), 1.0)):
            return None
    F, L = np.array(doc["F"]), np.array(doc["L"])
    rates = np.array(doc["training_rates"])
    return RobustDesign(_controller(c0, F, L), c0, rp, settings,
                        readonly(np.full(rates.shape, np.nan)), readonly(rates),
                        float(doc["design_seconds"]), stored=True)


def preset_controller(scenario: Any, settings: RobustSettings = RobustSettings(), *,
                      log: Callable[[str], None] | None = None) -> RobustDesign:
    """The robust design of ``scenario`` with ``settings``.

    The stored one where it applies (:func:`load_design`), else :func:`design_robust`
    (minutes).

    Parameters
    ----------
    scenario : Scenario
        The design scenario (a blade on the full Timoshenko model).
    settings : RobustSettings
        What to design.
    log : callable, optional
        Passed to :func:`design_robust` (one line per smoothing stage) when it designs.

    Returns
    -------
    RobustDesign
        The stored or the new design.
    """
    check.instance("settings", settings, RobustSettings, "RobustSettings")
    if STORED_DESIGN.exists():
        stored = load_design(scenario, settings)
        if stored is not None:
            return stored
    return design_robust(scenario, settings, log=log)


@dataclass(frozen=True)
class RateTable(Record):
    """Closed-loop rates of a controller on a set of plants: ``labels`` and ``rates``
    (log(spectral radius) / h), ``stable`` per plant."""

    labels: tuple[str, ...] = ()
    rates: tuple[float, ...] = ()
    stable: tuple[bool, ...] = field(default=())


def rates_on(ctrl: dg.DigitalController, scenario: Any, perturbations: Sequence[Perturbation],
             nx: int) -> RateTable:
    """The rate of the (reduced) controller ``ctrl`` on the full plant of ``scenario``.

    At grid ``nx`` under each perturbation (:func:`perturbed_plant` with the controller's
    clock).

    Parameters
    ----------
    ctrl : DigitalController
        The reduced controller (its period, delays and inputs are used).
    scenario : Scenario
        The design scenario (a blade on the full Timoshenko model).
    perturbations : sequence of Perturbation
        The plants to test.
    nx : int
        The plants' grid.

    Returns
    -------
    RateTable
        Per perturbation its label, the rate log(spectral radius) / h and stability.
    """
    c = ctrl.model
    out = []
    for p in perturbations:
        sp = perturbed_plant(scenario, p, nx, period=c.period, input_delay=c.input_delay,
                             measurement_delay=c.measurement_delay, inputs=c.plant.inputs)
        rho = float(np.abs(np.linalg.eigvals(dr.reduced_closed_loop(ctrl, sp))).max())
        out.append(float(np.log(rho) / c.period))
    return RateTable(tuple(p.label for p in perturbations), tuple(out),
                     tuple(bool(x < 0) for x in out))


__all__ = [
    "DEFAULT_TRAINING",
    "REFINEMENT_TRAINING",
    "STORED_DESIGN",
    "Perturbation",
    "RateTable",
    "RobustDesign",
    "RobustSettings",
    "design_robust",
    "load_design",
    "perturbed_plant",
    "preset_controller",
    "rates_on",
    "save_design",
    "smoothed_radius",
    "training_blocks",
]
