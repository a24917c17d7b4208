"""Backstepping kernels of the paper's Sec. III (controller) and their inverses.

* :func:`solve_controller_kernels` — k, l, gamma, p, Upsilon of (cxi2bt) from the corrected
  kernel system (kerK)–(kerPUpb) (control-audit §1.3); methods ``"grid"`` (default, high order)
  and ``"power-series"`` (the paper's polynomials for k, l, gamma).
* :func:`inverse_kernels` — rho, sigma, lambda, varrho, vartheta of (cbt2xi) by the Volterra
  resolvent (control-audit §2.1).
"""

from .controller import ControllerKernels, KernelConvergenceError, solve_controller_kernels
from .resolvent import InverseKernels, inverse_kernels

__all__ = [
    "ControllerKernels",
    "InverseKernels",
    "KernelConvergenceError",
    "inverse_kernels",
    "solve_controller_kernels",
]
