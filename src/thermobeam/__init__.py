"""thermobeam: output-feedback PDE-backstepping boundary control of thermally and flow-induced
vibrations in slender Timoshenko beams (Wang & Wang), on any member of the general class of
mixed hyperbolic–parabolic–ODE systems (gsz)–(gxd).

The package is a stack of subpackages, each importing only those before it: ``_core`` ->
``io`` -> ``model`` -> ``numerics`` -> ``plant`` -> ``design`` -> ``runs`` -> ``examples`` ->
``robustness`` -> ``digital`` -> ``reports`` -> ``campaigns`` -> ``studies`` -> ``gym`` ->
``cli`` (README.md, "Layout").  The names below are importable from here directly.
"""

__version__ = "0.1.0"

import importlib

# Public names and the module each lives in, imported on first use (PEP 562): ``import
# thermobeam.cli`` stays light, so the command line installs its signal handlers before scipy
# and xarray are loaded.
_EXPORTS = {
    "Blade": "model.blade", "BladeParameters": "model.blade", "BladeScenario": "model.blade",
    "OpenChoices": "model.blade",
    "ConfigError": "errors", "ParameterError": "errors", "ResourceError": "errors",
    "SimulationBlowUp": "errors", "ThermobeamError": "errors", "TimeStepError": "errors",
    "Grid": "numerics.grid", "make_grid": "numerics.grid", "Loop": "_core.loop",
    "Scenario": "runs.scenario", "load_config": "runs.scenario", "load_preset": "runs.scenario",
    "SemiDiscretePlant": "plant.semidiscrete",
    "propagate": "numerics.simulate", "TimeMethod": "numerics.simulate",
    "MixedSystem": "model.system",
    "simulate_scenario": "runs.run",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'thermobeam' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
