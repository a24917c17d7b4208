"""Test plants for the tests (``from plants import ...``), and a per-session cache of solves.

The plants and their design data live in the package (:mod:`thermobeam.examples.plants`, with
what each is for); this module re-exports them and adds :func:`solved`, which lets the kernel
tests share the expensive solves.
"""

from __future__ import annotations

from thermobeam.examples.plants import (
    CONSTANT_K,
    CONSTANT_REFERENCE,
    GENERIC_C1BAR,
    GENERIC_K,
    blade_plant,
    constant_plant,
    f23_only_plant,
    generic_output_feedback_scenario,
    mu2_only_K,
    mu2_only_plant,
)
from thermobeam.examples.plants import generic_test_plant as generic_plant

__all__ = [
    "CONSTANT_K",
    "CONSTANT_REFERENCE",
    "GENERIC_C1BAR",
    "GENERIC_K",
    "blade_plant",
    "constant_plant",
    "f23_only_plant",
    "generic_output_feedback_scenario",
    "generic_plant",
    "mu2_only_K",
    "mu2_only_plant",
    "small_blade_config",
    "solved",
]

#: The paper's blade on small grids (plant nx 24, kernels on 48, observer on 8): seconds per
#: CLI run; its loops are unstable there (a grid mode), which tests of numbers do not mind.
SMALL_BLADE_CONFIG = "[design]\nkernel_nx = 48\nobserver_nx = 8\n[simulation]\nnx = 24\n"


def small_blade_config(tmp_path_factory):
    """A config file of :data:`SMALL_BLADE_CONFIG` (for a module-scoped fixture)."""
    path = tmp_path_factory.mktemp("config") / "small.toml"
    path.write_text(SMALL_BLADE_CONFIG)
    return path


_CACHE: dict = {}


def solved(name: str, nx: int, **options):
    """Kernels of a named test plant, solved once per session (tests share the expensive solves;
    the kernels' arrays are read-only, so no test can change what another one sees)."""
    from thermobeam.design.kernels import solve_controller_kernels

    key = (name, nx, tuple(sorted(options.items())))
    if key not in _CACHE:
        system, K = {
            "generic": lambda: (generic_plant(), GENERIC_K),
            "constant": lambda: (constant_plant(), CONSTANT_K),
            "blade": blade_plant,
            "mu2": lambda: (mu2_only_plant(), mu2_only_K()),
            "f23": lambda: (f23_only_plant(), mu2_only_K()),
        }[name]()
        _CACHE[key] = solve_controller_kernels(system, K, nx=nx, **options)
    return _CACHE[key]
