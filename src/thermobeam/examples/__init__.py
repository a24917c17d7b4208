"""Example plants and test oracles shared by the tests, the scripts and the benchmarks.

Nothing in the library imports this package; it is the one place where the small plants the
documentation refers to, and the reference computations the documentation's tables are built
from, are defined (docs/theory/numerical_methods.md §5, "Reference problems"):

* :mod:`.plants` — the generic test plant of docs/theory/numerical_methods.md §5 (every
  coefficient non-zero, eps1 != eps2) with its design data, the closed-form cases of
  docs/theory/controller_kernels.md §7 (constant c1, c2; the point source mu2; the step source
  f23), the blade with a simple gain, and the paper's Sec. VI initial data;
* :mod:`.manufactured` — the manufactured solution of the full general form (gsz)–(gxd) and the
  error of one forced run (the measured orders of docs/convergence.md);
* :mod:`.open_loop` — the blade's open loop: rightmost eigenvalues and simulated growth
  (docs/convergence.md);
* :mod:`.observer_checks` — the definition-based residual of the observer kernels (O1)–(O5)
  and the check of the target error system (tgY)–(tgalbtb) (docs/theory/observer.md §3,
  docs/observer.md).

The names of :mod:`.plants` are importable from here directly.
"""

from thermobeam.examples.plants import (
    CONSTANT_K,
    CONSTANT_REFERENCE,
    GENERIC_C1BAR,
    GENERIC_K,
    blade_paper_initial_state,
    blade_plant,
    constant_plant,
    f23_only_plant,
    generic_output_feedback_scenario,
    generic_test_plant,
    generic_test_plant_coefficients,
    mu2_only_K,
    mu2_only_plant,
)

__all__ = [
    "CONSTANT_K",
    "CONSTANT_REFERENCE",
    "GENERIC_C1BAR",
    "GENERIC_K",
    "blade_paper_initial_state",
    "blade_plant",
    "constant_plant",
    "f23_only_plant",
    "generic_output_feedback_scenario",
    "generic_test_plant",
    "generic_test_plant_coefficients",
    "mu2_only_K",
    "mu2_only_plant",
]
