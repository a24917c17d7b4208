"""The slender design on the full Timoshenko plant: is the paper's loop stable on the physics
it neglected (docs/timoshenko.md)?

A state- or output-feedback :class:`~thermobeam.robustness.loops.LinearLoop` designed on the slender
plant (mu = 0) is put on the :class:`~thermobeam.plant.timoshenko.TimoshenkoPlant` of the same grid:
the law and the observer see the slender variables of the full state (``S = Pi P``,
:meth:`~thermobeam.plant.timoshenko.TimoshenkoPlant.slender_projection`), the measurements
``xi(0), C X, u(0)`` are computed from the full state, and the root moment u1 (eq:Phi1) is the
paper's functional of

* the true state (``u1_source="state"``, the default: as in the slender model, where u1 is
  part of the open loop and the design assumes it exact; this isolates the effect of mu), or
* the observer's estimate (``"estimate"``, output feedback only: what an implementation without
  a full-state sensor would do; the estimate is of the slender variables, so u1 also misses
  the full model's Phi(0)).

:func:`slenderness_margin` is the largest mu below which the loop is stable (scan and
bisection on the refined rightmost eigenvalue,
:func:`~thermobeam.robustness.margins.stability_boundary`).
Every margin of :mod:`thermobeam.robustness.margins` applies to the returned loops unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from thermobeam._core.validation import one_of, real
from thermobeam.errors import ParameterError
from thermobeam.plant.physics import Reconstruction
from thermobeam.plant.semidiscrete import SemiDiscretePlant
from thermobeam.plant.timoshenko import (
    KelvinVoigtPlant,
    TimoshenkoModel,
    TimoshenkoPlant,
    full_timoshenko_plant,
    slender_u1_row,
)
from thermobeam.robustness.loops import LinearLoop, SimulatedPlant
from thermobeam.robustness.margins import Margin, stability_boundary
from thermobeam.runs.scenario import U1_SOURCES  # where the root moment u1 is computed from


def full_plant_loop(loop: LinearLoop, slender_plant: SemiDiscretePlant,
                    model: TimoshenkoModel, *, u1_source: str = "state") -> LinearLoop:
    """``loop`` (designed on ``slender_plant``) on the full plant of ``model`` on the same
    grid (module docstring).

    Parameters
    ----------
    loop : LinearLoop
        The state- or output-feedback loop designed on ``slender_plant``.
    slender_plant : SemiDiscretePlant
        The slender plant of the design: its grid is the full plant's, and the loop must
        have its number of states.
    model : TimoshenkoModel
        The full model.
    u1_source : str
        Where the root moment u1 is computed from (:data:`~thermobeam.runs.scenario.U1_SOURCES`):
        ``"state"`` or ``"estimate"`` (needs an observer and the paper's root, ``model.root ==
        "paper"``).

    Returns
    -------
    LinearLoop
        The same controller on the full plant (:meth:`LinearLoop.on_plant`).
    """
    one_of("u1_source", u1_source, U1_SOURCES)
    if u1_source == "estimate" and not loop.has_observer:
        raise ParameterError("u1_source", "'estimate' needs an observer (state feedback "
                             "computes u1 from the true state)")
    if u1_source == "estimate" and model.root != "paper":
        raise ParameterError("u1_source", f"'estimate' needs the paper's root moment, the "
                             f"model has root = {model.root!r}")
    plant = full_timoshenko_plant(model, slender_plant.grid)
    Pi = plant.slender_projection(slender_plant.system.n)
    if Pi.shape[0] != loop.size:
        raise ParameterError("slender_plant", f"has {Pi.shape[0]} states on this grid, the "
                             f"loop {loop.size}: design and plant must share the grid")
    C_y = plant.measurements(float(np.asarray(slender_plant.system.C)[0, 0]))
    A_p, from_error = plant.A, None
    if u1_source == "estimate":
        K_s = slender_u1_row(slender_plant, model)[None, :]
        A_p = plant.A_free + plant.B_u1 @ (K_s @ Pi)
        from_error = plant.B_u1 @ K_s
    sim = SimulatedPlant(A_p, plant.B, C_y, projection=Pi, keep=plant.keep,
                         from_error=from_error)
    return loop.on_plant(sim)


def model_at(model: TimoshenkoModel, mu: float, *, matched_damper: bool = False
             ) -> TimoshenkoModel:
    """``model`` with rotary inertia ``mu``; ``matched_damper``: with the root damper
    k = sqrt(mu), which makes the root non-reflecting for the rotation wave (its reflection
    coefficient (1 - k/sqrt(mu)) / (1 + k/sqrt(mu)) is 0; docs/timoshenko.md §2).

    Parameters
    ----------
    model : TimoshenkoModel
        The full model.
    mu : float
        The rotary inertia (> 0).
    matched_damper : bool
        Whether the root damping becomes sqrt(mu) (else the model's is kept).

    Returns
    -------
    TimoshenkoModel
    """
    mu = real("mu", mu, positive=True)
    return model.with_(mu=mu, root_damping=float(np.sqrt(mu)) if matched_damper
                       else model.root_damping)


def slenderness_margin(loop: LinearLoop, slender_plant: SemiDiscretePlant,
                       model: TimoshenkoModel, *, u1_source: str = "state",
                       matched_damper: bool = False, start: float = 1e-6,
                       stop: float | None = None, factor: float = 4.0,
                       rtol: float = 0.02) -> Margin:
    """The largest mu (searched from ``start`` up to ``stop``, default the model's mu) with
    ``loop`` on the full plant still stable (``matched_damper``: :func:`model_at`).

    Parameters
    ----------
    loop : LinearLoop
        The loop designed on ``slender_plant`` (its rate on the slender plant is the
        nominal one).
    slender_plant : SemiDiscretePlant
        The slender plant of the design.
    model : TimoshenkoModel
        The full model; mu is varied.
    u1_source : str
        Where u1 is computed from (:func:`full_plant_loop`).
    matched_damper : bool
        Whether every mu tried has the matched root damper sqrt(mu) (:func:`model_at`).
    start : float
        The first mu tried (> 0).
    stop : float, optional
        The end of the search (> 0); default the model's mu.
    factor : float
        The ratio of two successive values of the scan.
    rtol : float
        Relative width of the final bracket of mu.

    Returns
    -------
    Margin
        Named ``"mu"``.
    """
    stop = model.mu if stop is None else real("stop", stop, positive=True)
    return stability_boundary(
        lambda mu: full_plant_loop(loop, slender_plant,
                                   model_at(model, mu, matched_damper=matched_damper),
                                   u1_source=u1_source).rate(),
        "mu", start=start, stop=stop, factor=factor, rtol=rtol, nominal_rate=loop.rate())


def full_state_from_slender(S: np.ndarray, slender_plant: SemiDiscretePlant, blade: Any,
                            plant: TimoshenkoPlant | KelvinVoigtPlant) -> np.ndarray:
    """The full plant's state with the physical fields of the slender state ``S``:
    varpi_t, varpi_x and DeltaT as they are, Phi_x the slender model's quasi-static
    curvature (docs/theory/blade_model.md §3), Phi_t = 0 and Y = Phi(0) = 0 (what the
    slender u1 enforces).

    Parameters
    ----------
    S : numpy.ndarray
        The slender state (size of ``slender_plant``); its z, X[0] and d are carried over.
    slender_plant : SemiDiscretePlant
        The slender plant of ``S``, built from ``blade``.
    blade : Blade
        The blade (:class:`~thermobeam.plant.physics.Reconstruction` of the fields).
    plant : TimoshenkoPlant or KelvinVoigtPlant
        The full plant whose state is made.

    Returns
    -------
    numpy.ndarray
        The full plant's state.
    """
    rec = Reconstruction(blade, slender_plant)
    L = slender_plant.layout
    return plant.initial_state(rec.varpi_t(S), rec.varpi_x(S), 0.0, rec.Phi_x(S),
                               rec.delta_T(S), float(S[L.z]), float(S[L.X][0]), 0.0, S[L.d])
