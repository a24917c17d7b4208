"""thermobeam: output-feedback PDE-backstepping boundary control of thermally and flow-induced
vibrations in slender Timoshenko beams (Wang & Wang), on any member of the general class of
mixed hyperbolic–parabolic–ODE systems (gsz)–(gxd).

Layout (data flows one way): ``blade`` (Table I, scaling, Riemann form) -> ``system``
(MixedSystem) -> ``grid`` (nodes, differentiation, quadrature) -> ``semidiscrete`` (the
plant's operator) -> ``simulate`` (time integration) -> ``physics`` (reconstruction, energy)
-> ``results`` / ``plots`` -> ``cli``.
"""

__version__ = "0.1.0"

from .blade import Blade, BladeParameters, BladeScenario, OpenChoices  # noqa: E402
from .errors import (  # noqa: E402
    ConfigError,
    ParameterError,
    SimulationBlowUp,
    ThermobeamError,
    TimeStepError,
)
from .grid import Grid, make_grid  # noqa: E402
from .scenario import Scenario, load_config, load_preset  # noqa: E402
from .semidiscrete import SemiDiscretePlant  # noqa: E402
from .simulate import propagate  # noqa: E402
from .system import MixedSystem  # noqa: E402


def simulate_scenario(*args, **kwargs):
    """See :func:`thermobeam.runs.simulate_scenario` (imported lazily: it pulls in xarray)."""
    from .runs import simulate_scenario as _run

    return _run(*args, **kwargs)


__all__ = [
    "Blade", "BladeParameters", "BladeScenario", "OpenChoices", "ConfigError", "ParameterError",
    "SimulationBlowUp", "ThermobeamError", "TimeStepError", "Grid", "make_grid", "Scenario",
    "load_config", "load_preset", "SemiDiscretePlant", "propagate", "MixedSystem",
    "simulate_scenario",
]
