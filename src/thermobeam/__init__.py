"""thermobeam: output-feedback PDE-backstepping boundary control of thermally and flow-induced
vibrations in slender Timoshenko beams (Wang & Wang), on any member of the general class of
mixed hyperbolic–parabolic–ODE systems (gsz)–(gxd).

Layout (data flows one way): ``blade`` (Table I, scaling, Riemann form) -> ``system``
(MixedSystem) -> ``grid`` (nodes, differentiation, quadrature) -> ``semidiscrete`` (the
plant's operator) -> ``simulate`` (time integration) -> ``physics`` (reconstruction, energy)
-> ``results`` / ``plots`` -> ``cli``.
"""

__version__ = "0.1.0"

import importlib

# Public names and the module each lives in, imported on first use (PEP 562): ``import
# thermobeam.cli`` stays light, so the command line installs its signal handlers before scipy
# and xarray are loaded.
_EXPORTS = {
    "Blade": "blade", "BladeParameters": "blade", "BladeScenario": "blade",
    "OpenChoices": "blade",
    "ConfigError": "errors", "ParameterError": "errors", "ResourceError": "errors",
    "SimulationBlowUp": "errors", "ThermobeamError": "errors", "TimeStepError": "errors",
    "Grid": "grid", "make_grid": "grid",
    "Scenario": "scenario", "load_config": "scenario", "load_preset": "scenario",
    "SemiDiscretePlant": "semidiscrete",
    "propagate": "simulate",
    "MixedSystem": "system",
    "simulate_scenario": "runs",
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
