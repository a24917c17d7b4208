"""Exceptions raised by thermobeam.

Every error names the parameter (or state) at fault and the condition that was violated, so a
user never has to read a traceback from inside numpy to learn what went wrong.
"""

from __future__ import annotations


class ThermobeamError(Exception):
    """Base class of all thermobeam errors."""


class ParameterError(ThermobeamError, ValueError):
    """A parameter violates a structural or modelling condition.

    ``parameter`` is the name of the offending parameter, ``condition`` the violated condition.
    """

    def __init__(self, parameter: str, condition: str, value: object | None = None):
        self.parameter = parameter
        self.condition = condition
        self.value = value
        msg = f"parameter '{parameter}': {condition}"
        if value is not None:
            msg += f" (got {value!r})"
        super().__init__(msg)


class ConfigError(ThermobeamError, ValueError):
    """A configuration file or preset override is malformed (unknown key, wrong type)."""


class TimeStepError(ThermobeamError, ValueError):
    """A time step exceeds the stability limit of an explicit integrator."""


class SimulationBlowUp(ThermobeamError, FloatingPointError):
    """A simulated state became non-finite or exceeded the blow-up threshold.

    ``time`` is the first output time at which it happened, ``state`` names the component, and
    ``partial`` (if not None) holds the trajectory recorded up to the last good output time.
    """

    def __init__(self, time: float, state: str, value: float, threshold: float, partial=None):
        self.time = time
        self.state = state
        self.value = value
        self.threshold = threshold
        self.partial = partial
        super().__init__(
            f"simulation blew up at t = {time:.6g}: {state} = {value:.3e} "
            f"(threshold |.| <= {threshold:.1e} and finite)"
        )
