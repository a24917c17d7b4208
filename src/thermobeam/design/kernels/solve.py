"""The entry point of the controller-kernel solvers: :func:`solve_controller_kernels`.

It checks the method and the option names and hands over to the grid method
(:func:`.controller.solve_grid`) or to the paper's power series
(:func:`.power_series.solve_power_series`).  Kept apart from both so that the power-series
module, which builds on the grid method's setup, and the grid method import in one direction
only (``solve -> power_series -> controller``).
"""

from __future__ import annotations

from typing import Any

from thermobeam._core.validation import one_of
from thermobeam.design.kernels.controller import ControllerKernels, solve_grid
from thermobeam.design.kernels.power_series import solve_power_series
from thermobeam.errors import ParameterError
from thermobeam.model.system import MixedSystem

#: Methods of :func:`solve_controller_kernels`.
METHODS = ("grid", "power-series")
#: Options of each method (anything else is refused by name).
OPTIONS = {"grid": ("order", "tol", "max_iter", "n_modes", "n_modes_delta", "corner_levels",
                    "anderson", "sweep_order", "_variant"),
           "power-series": ("degree", "bc_weight", "order")}


def solve_controller_kernels(system: MixedSystem, K, nx: int = 96, method: str = "grid",
                             **options: Any) -> ControllerKernels:
    """Solve the controller kernels (kerK)–(kerPUpb), corrected as in
    docs/theory/controller_kernels.md §4.

    Parameters
    ----------
    system : MixedSystem
        The plant (gsz)–(gxd).
    K : array (1, n)
        Gain with the paper's convention gamma(0) = -K (kerLGmab), i.e. beta(0) = xi(0) - K X;
        A + B K must be Hurwitz, as the target ODE (gstx) requires (checked: a K that is not
        is refused, with the eigenvalues of A + B K in the message).
    nx : int
        Grid intervals of the uniform kernel grid (nx + 1 nodes per direction), an integer in
        [4 p + 4, 1024].  For the corner refinement nx needs a divisor in [24, nx/2] (e.g. 48,
        72, 96, 100, 128).
    method : {"grid", "power-series"}
        ``"grid"``: characteristics + sine-mode heat solver + fixed point (module docstring).
        ``"power-series"``: the paper's total-degree-N polynomials for k, l, gamma by
        least-squares collocation, p from the grid heat solver inside the fixed point
        (:mod:`thermobeam.design.kernels.power_series`).
    **options
        grid: ``order`` (polynomial degree p: 3, 5 or 7; default 5), ``tol`` (1e-12, relative
        sup-change of (k, l, gamma) between sweeps), ``max_iter`` (400), ``n_modes`` (sine
        modes of the H source, 2 nx, at most 15 nx), ``n_modes_delta`` (modes of the point
        source, 8 nx), ``corner_levels`` (3), ``anderson`` (0: depth of Anderson mixing of the
        sweeps), ``sweep_order`` (``"gauss-seidel"``: l from the new k within a sweep, and a
        level whose change, after its first four sweeps, grows beyond twice its smallest goes
        on in ``"jacobi"`` order, every kernel from the last iterate; ``info["jacobi_from"]``
        says where, per level).
        power-series: ``degree`` (10), ``bc_weight`` (30), ``order``; see
        :func:`thermobeam.design.kernels.power_series.solve_power_series`.  Any other option is
        refused by name.

    The result's ``info["system_fingerprint"]`` is ``system.fingerprint()`` at solve time, so
    that a law built on another system can refuse these kernels.

    Raises
    ------
    ParameterError
        naming the parameter or option that is invalid (all checked before any work).
    KernelConvergenceError
        if the fixed point does not converge (names method, nx, iterations, last change).
    """
    method = one_of("method", method, METHODS)
    for name in options:
        if name not in OPTIONS[method]:
            raise ParameterError(name, f"is not an option of method {method!r} (options: "
                                 f"{', '.join(OPTIONS[method])})")
    if method == "power-series":
        return solve_power_series(system, K, nx, **options)
    return solve_grid(system, K, nx, **options)
