"""Backstepping kernels of the paper's Sec. III (controller) and their inverses.

* :func:`solve_controller_kernels` — k, l, gamma, p, Upsilon of (cxi2bt) from the corrected
  kernel system (kerK)–(kerPUpb) (docs/theory/controller_kernels.md §4); methods ``"grid"``
  (default, high order) and ``"power-series"`` (the paper's polynomials for k, l, gamma).
* :func:`inverse_kernels` — rho, sigma, lambda, varrho, vartheta of (cbt2xi) by the Volterra
  resolvent (docs/theory/inverse_kernels.md).
* :func:`design_observer` — Sec. IV: the observer kernels phi, psi, M
  (:func:`solve_observer_kernels`, eqs. phi–K0b corrected), the gains Gamma^z, Gamma^eta,
  Gamma^xi (:func:`observer_gains`) and L_x, L_d by pole placement, with the observability and
  Assumption 1 checks.

Modules, in import order (each imports only those above it): :mod:`.stencils`,
:mod:`.singular` (end corrections, decimal tables), :mod:`.quadrature`, :mod:`.interpolate`,
:mod:`.characteristics`, :mod:`.heat` (the sine-mode solver of p) -> :mod:`.controller` (the
grid method, :class:`ControllerKernels`) -> :mod:`.power_series` -> :mod:`.solve` (the entry
point :func:`solve_controller_kernels`); :mod:`.resolvent` (inverse kernels), :mod:`.observer`,
:mod:`.checks` (definition-based residuals), :mod:`.references` (closed-form solutions).  Every
cached table is read-only.
"""

from thermobeam.design.kernels.controller import ControllerKernels, KernelConvergenceError
from thermobeam.design.kernels.observer import (
    ObserverKernelConvergenceError,
    ObserverKernels,
    design_observer,
    observer_gains,
    solve_observer_kernels,
)
from thermobeam.design.kernels.resolvent import InverseKernels, inverse_kernels
from thermobeam.design.kernels.solve import solve_controller_kernels

__all__ = [
    "ControllerKernels",
    "InverseKernels",
    "KernelConvergenceError",
    "ObserverKernelConvergenceError",
    "ObserverKernels",
    "design_observer",
    "inverse_kernels",
    "observer_gains",
    "solve_controller_kernels",
    "solve_observer_kernels",
]
