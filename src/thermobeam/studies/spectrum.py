"""The rightmost eigenvalues of a scenario's loop on a list of grids (``thermobeam spectrum``).

:func:`loop_spectra` designs the loop on each grid (the controller kernels, which do not depend
on the plant grid, solved once) and returns a :class:`SpectraReport`: per grid the rightmost
eigenvalues of the d-off loop operator (:func:`thermobeam.numerics.spectra.rightmost_eigenvalues`,
with the method used and the largest residual), the design rate of a state-feedback law and,
for ``[model] kind = "timoshenko"``, the full plant the slender design runs on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thermobeam._core.loop import LOOPS, Loop
from thermobeam._core.validation import integer, one_of
from thermobeam.numerics.spectra import rightmost_eigenvalues
from thermobeam.plant.timoshenko import TimoshenkoModel, full_timoshenko_plant
from thermobeam.robustness.implemented import full_loop, full_model
from thermobeam.runs.run import build_plant, design_loop
from thermobeam.runs.scenario import Scenario


@dataclass(frozen=True)
class GridSpectrum:
    """The rightmost eigenvalues on one grid: ``nx``, ``eigenvalues`` (rightmost first),
    the ``method`` that found them and their largest relative ``residual``."""

    nx: int
    eigenvalues: tuple[complex, ...]
    method: str
    residual: float


@dataclass(frozen=True)
class SpectraReport:
    """What :func:`loop_spectra` found: the ``loop``, the ``discretisation``, the full plant's
    ``model`` (None: the slender plant), the state-feedback law's ``design_rate`` (None for the
    other loops) and one :class:`GridSpectrum` per grid."""

    scenario: str
    loop: str
    discretisation: str
    model: TimoshenkoModel | None
    design_rate: float | None
    grids: tuple[GridSpectrum, ...]


def loop_spectra(scenario: Scenario, loop: str, nxs: list[int] | tuple[int, ...], *,
                 count: int = 6, discretisation: str | None = None) -> SpectraReport:
    """The rightmost eigenvalues of the ``loop`` operator (d switched off) on each grid.

    Parameters
    ----------
    scenario : Scenario
        The scenario; ``[model] kind = "timoshenko"`` puts the slender design on the full
        plant.
    loop : str
        ``"open"`` or ``"state-feedback"`` (a law whose operator is the plant's; the output
        feedback's loop has the observer's states too: ``thermobeam simulate``).
    nxs : sequence of int
        The plant grids (intervals), each checked before the first is computed.
    count : int
        How many eigenvalues per grid.
    discretisation : str, optional
        ``"chebyshev"`` or ``"upwind"`` (default: the scenario's).

    Returns
    -------
    SpectraReport
    """
    loop = one_of("loop", loop, LOOPS[:2])
    scenario.check_model(loop)
    count = integer("count", count, minimum=1)
    for nx in nxs:  # every grid checked before the first is computed
        scenario.with_overrides({"simulation": {"nx": nx}})
    model = full_model(scenario) if scenario.model.kind == "timoshenko" else None
    cache: dict = {}  # the controller kernels do not depend on the plant grid: solved once
    grids, rate = [], None
    for nx in nxs:
        plant = build_plant(scenario, nx=nx, discretisation=discretisation)
        A, keep = plant.operator, np.r_[0:plant.layout.d.start]  # sparse on an upwind grid
        if loop == Loop.STATE_FEEDBACK:
            design = design_loop(scenario, loop, plant=plant, cache=cache)
            A = design.controller.A_cl
            rate = design.controller.design_rate if rate is None else rate  # the first grid's
            if model is not None:  # the loop on the full plant, on its d-off states
                A, keep = full_loop(design, model).generator(), None
        elif model is not None:
            full = full_timoshenko_plant(model, plant.grid)
            A, keep = full.A, full.keep
        spec = rightmost_eigenvalues(A, count, keep=keep)
        grids.append(GridSpectrum(nx, tuple(complex(v) for v in spec.eigenvalues), spec.method,
                                  float(spec.residuals.max())))
    return SpectraReport(scenario.name, loop,
                         discretisation or scenario.simulation.discretisation, model, rate,
                         tuple(grids))


__all__ = ["GridSpectrum", "SpectraReport", "loop_spectra"]
