"""Is the grid fine enough?  Flags for resolutions below what the methods were verified at.

A run on a too-coarse grid still runs (a user may want to see what happens), but its summary
and the command line say so.  The thresholds are the resolutions at which this repository's
convergence studies show the quantity converged; below them nothing was checked:

* Chebyshev plant ``nx >= 16``: the blade's open-loop spectrum is converged to 6 digits at
  nx = 16 (docs/convergence.md); a closed loop needs ``nx >= 64`` (the law's boundary terms
  differentiate the state; the blade's closed loops were checked at nx = 128-240,
  docs/control.md, docs/grid_independence.md).
* upwind plant ``nx >= 100``: first order; the rightmost open-loop eigenvalue is off by 1.6e-3 at
  nx = 100 and 1.3e-2 at nx = 25 (docs/convergence.md).
* controller kernels ``kernel_nx >= 48``: below, the grid solver has no corner refinement
  (thermobeam.design.kernels.controller) and the heat-coupled kernels lose their order.
* observer kernels ``observer_nx >= 16``: the observer gains converge exponentially in nx and
  were checked at 16-40 (docs/observer.md).
"""

from __future__ import annotations

from dataclasses import dataclass

from thermobeam._core.loop import Loop
from thermobeam.numerics.grid import GridKind

#: Verified minimum resolutions (see the module docstring for the evidence).
PLANT_MINIMUM = {GridKind.CHEBYSHEV.value: 16, GridKind.UPWIND.value: 100}
CLOSED_LOOP_CHEBYSHEV_MINIMUM = 64
KERNEL_MINIMUM = 48
OBSERVER_MINIMUM = 16


@dataclass(frozen=True)
class GridWarning:
    """One resolution below its verified minimum: the key, its value, the minimum, why."""

    key: str
    value: int
    minimum: int
    reason: str

    def __str__(self) -> str:
        return (f"{self.key} = {self.value} is below {self.minimum}, the coarsest resolution "
                f"at which {self.reason}: the results may not be converged")


def grid_warnings(discretisation: str, nx: int, loop: str, kernel_nx: int,
                  observer_nx: int) -> list[GridWarning]:
    """Warnings for a run of ``loop`` on a ``discretisation`` plant grid of ``nx`` intervals.

    Parameters
    ----------
    discretisation : str
        The plant grid's kind, ``"chebyshev"`` or ``"upwind"`` (a key of
        :data:`PLANT_MINIMUM`).
    nx : int
        The number of intervals of the plant grid.
    loop : str
        The loop, ``'open'``, ``'state-feedback'`` or ``'output-feedback'``.
    kernel_nx : int
        The resolution of the controller-kernel grid (checked for closed loops only).
    observer_nx : int
        The resolution of the observer-kernel grid (checked for output feedback only).

    Returns
    -------
    list of GridWarning
        One per resolution below its verified minimum; empty if none.
    """
    out = []
    minimum = PLANT_MINIMUM[discretisation]
    closed = loop != Loop.OPEN
    if discretisation == GridKind.CHEBYSHEV.value and closed:
        minimum = CLOSED_LOOP_CHEBYSHEV_MINIMUM
    if nx < minimum:
        what = "closed-loop" if closed else "open-loop"
        out.append(GridWarning("[simulation] nx", nx, minimum,
                               f"the {what} spectrum was checked converged on a "
                               f"{discretisation} grid"))
    if closed and kernel_nx < KERNEL_MINIMUM:
        out.append(GridWarning("[design] kernel_nx", kernel_nx, KERNEL_MINIMUM,
                               "the controller-kernel solver has its corner refinement"))
    if loop == Loop.OUTPUT_FEEDBACK and observer_nx < OBSERVER_MINIMUM:
        out.append(GridWarning("[design] observer_nx", observer_nx, OBSERVER_MINIMUM,
                               "the observer gains were checked converged"))
    return out
