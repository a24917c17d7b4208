"""The simulated plant with parameters in error while the design stays nominal.

For the blade, a physical parameter of Table I or Sec. VI (:data:`BLADE_PARAMETERS`) is
scaled by ``1 + delta``; the perturbed blade's general form is discretised on the design's
grid and expressed in the design's units:

* time: the perturbed blade has its own time unit 1/omega0 (the Euler–Bernoulli time scale
  depends on E, I, rho, A, L); in the design's time ``d/dt = theta d/dt_p``,
  ``theta = omega0_p / omega0``, so its operator is ``theta A_p``;
* input: the controller's ``U_g`` is the disk torque over ``J* omega0^2`` (U_g = U/J in the
  scaled units), so the torque it commands reaches the perturbed plant as
  ``U_g,p = U_g (J* omega0^2) / (J*_p omega0_p^2)``;
* measurements: the sensors deliver the plant's tip signals ``xi(0)``, ``X`` and the root
  temperature ``u(0)`` in the state layout shared by both models, and the controller forms
  ``C X`` with its nominal ``C`` (``LinearLoop.C``).

What is identified, not transformed: the plant's Riemann variables (xi, eta) and the
rescaling eta_g = eta / r0 are those of the perturbed blade, taken as the same state
coordinates as the design's.  This is exact for parameters that leave the Riemann form's
weights alone (``c``, ``J``, ``R``, ``kappa``, ``S0``, ``beta``) and an approximation for the
others (E, G, rho, k_shear change sqrt(eps); k1, k2 the weights phi1, phi2; Q2 the scale r0).
For a general system, :func:`general_plant` scales a coefficient of (gsz)–(gxd) directly, in
the design's coordinates.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from thermobeam._core.validation import real
from thermobeam.errors import ParameterError
from thermobeam.model.system import MixedSystem
from thermobeam.numerics.grid import Grid
from thermobeam.plant.semidiscrete import SemiDiscretePlant
from thermobeam.robustness.loops import LinearLoop
from thermobeam.runs.scenario import Scenario

#: Blade parameters that a mismatch may scale: Table I (SI) and Sec. VI constants.
BLADE_PARAMETERS = ("E", "G", "rho", "k_shear", "J", "R", "kappa", "k1", "k2", "Q1", "Q2",
                    "c", "S0")
#: Coefficients of the general form that a mismatch may scale (constants and matrices).
GENERAL_COEFFICIENTS = ("eps1", "eps2", "kappa0", "q0", "q1", "c0", "cz", "A", "B", "C", "p2",
                        "q")


@dataclass(frozen=True, eq=False)
class PlantModel:
    """A simulated plant on the design's grid and units: ``A`` (size x size), ``B``
    (size x 1); ``theta`` the time-unit ratio and ``input_scale`` the input ratio used."""

    A: np.ndarray
    B: np.ndarray
    theta: float = 1.0
    input_scale: float = 1.0


def _deltas(deltas: Mapping[str, float], allowed: tuple[str, ...]) -> dict[str, float]:
    out = {}
    for name, d in deltas.items():
        if name not in allowed:
            raise ParameterError(f"mismatch.{name}", f"is not a parameter that can be "
                                 f"perturbed; choose from {', '.join(allowed)}")
        d = real(f"mismatch.{name}", d)
        if not d > -1:
            raise ParameterError(f"mismatch.{name}", "must be > -1 (the parameter scaled by "
                                 "1 + delta keeps its sign)", d)
        out[name] = d
    return out


def blade_plant(scenario: Scenario, grid: Grid, deltas: Mapping[str, float]) -> PlantModel:
    """The blade with ``parameter -> delta`` applied (module docstring), on ``grid``.

    Parameters
    ----------
    scenario : Scenario
        A blade scenario (its ``blade`` is the nominal one).
    grid : Grid
        The design's grid.
    deltas : mapping of str to float
        ``{parameter: delta}``: each a name of :data:`BLADE_PARAMETERS`, scaled by
        ``1 + delta`` (delta > -1).

    Returns
    -------
    PlantModel
        In the design's time and input units (``theta``, ``input_scale``).
    """
    if scenario.blade is None:
        raise ParameterError("mismatch", "blade parameters need the blade; for a general "
                             "system perturb its coefficients (general_plant)")
    deltas = _deltas(deltas, BLADE_PARAMETERS)
    nominal = scenario.blade
    values = {}
    for name, d in deltas.items():
        group = nominal.params if name in nominal.params.__dataclass_fields__ \
            else nominal.scenario
        values[name] = getattr(group, name) * (1.0 + d)
    blade = nominal.with_(**values) if values else nominal
    plant = SemiDiscretePlant(blade.mixed_system(), grid)
    theta = blade.omega0 / nominal.omega0
    input_scale = (nominal.params.J * nominal.omega0**2) / (blade.params.J * blade.omega0**2)
    return PlantModel(theta * plant.A, theta * input_scale * plant.B, theta, input_scale)


def general_plant(system: MixedSystem, grid: Grid, deltas: Mapping[str, float]) -> PlantModel:
    """A general system with coefficients scaled by ``1 + delta`` (constants and matrices
    entrywise), in the design's coordinates, on ``grid``.

    Parameters
    ----------
    system : MixedSystem
        The nominal system.
    grid : Grid
        The design's grid.
    deltas : mapping of str to float
        ``{coefficient: delta}``: each a name of :data:`GENERAL_COEFFICIENTS`, scaled by
        ``1 + delta`` (delta > -1).

    Returns
    -------
    PlantModel
        ``theta`` and ``input_scale`` 1.
    """
    deltas = _deltas(deltas, GENERAL_COEFFICIENTS)
    scaled = {k: (1.0 + d) * np.asarray(getattr(system, k), dtype=float)
              if k in ("A", "B", "C", "p2", "q") else (1.0 + d) * float(getattr(system, k))
              for k, d in deltas.items()}
    plant = SemiDiscretePlant(replace(system, **scaled) if scaled else system, grid)
    return PlantModel(plant.A, plant.B)


def mismatched_loop(loop: LinearLoop, scenario: Scenario, grid: Grid,
                    deltas: Mapping[str, float]) -> LinearLoop:
    """``loop`` (designed on ``scenario`` at ``grid``) with its plant in error by ``deltas``:
    blade parameters for the blade, general coefficients otherwise.

    Parameters
    ----------
    loop : LinearLoop
        The designed loop.
    scenario : Scenario
        The scenario of the design: a blade (:func:`blade_plant`) or a general system
        (:func:`general_plant`).
    grid : Grid
        The design's grid.
    deltas : mapping of str to float
        ``{parameter: delta}``; empty: ``loop`` itself.

    Returns
    -------
    LinearLoop
        The controller on the mismatched plant (:meth:`LinearLoop.with_plant`; the design's
        ``C``).
    """
    if not deltas:
        return loop
    model = (blade_plant(scenario, grid, deltas) if scenario.blade is not None
             else general_plant(scenario.system, grid, deltas))
    return loop.with_plant(model.A, model.B)
