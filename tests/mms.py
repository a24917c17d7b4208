"""The manufactured solution and the open-loop oracles, for the tests (``from mms import ...``).

They live in the package (:mod:`thermobeam.examples.manufactured`,
:mod:`thermobeam.examples.open_loop`, :mod:`thermobeam.examples.plants`), where the scripts and
benchmarks import them from too; this module only re-exports them.
"""

from thermobeam.examples.manufactured import (
    ONE,
    ONE_MINUS_X,
    Fn,
    ManufacturedSolution,
    SpaceFn,
    TimeFn,
    gauss_volterra,
    mms_error,
    observed_orders,
)
from thermobeam.examples.open_loop import blade_open_loop_growth, blade_rightmost
from thermobeam.examples.plants import (
    blade_paper_initial_state,
    generic_test_plant,
    generic_test_plant_coefficients,
)

__all__ = [
    "ONE",
    "ONE_MINUS_X",
    "Fn",
    "ManufacturedSolution",
    "SpaceFn",
    "TimeFn",
    "blade_open_loop_growth",
    "blade_paper_initial_state",
    "blade_rightmost",
    "gauss_volterra",
    "generic_test_plant",
    "generic_test_plant_coefficients",
    "mms_error",
    "observed_orders",
]
