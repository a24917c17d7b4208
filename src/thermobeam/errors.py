"""Exceptions raised by thermobeam.

Every error names the parameter (or state) at fault and the condition that was violated, so a
user never has to read a traceback from inside numpy to learn what went wrong.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only: errors.py imports nothing of thermobeam at run time
    from thermobeam.numerics.simulate import Trajectory
    from thermobeam.runs.results import Results

#: Longest excerpt of a user's value echoed in an error message.
EXCERPT_LIMIT = 60


def excerpt(value: object, limit: int = EXCERPT_LIMIT) -> str:
    """``repr(value)``, cut to at most ``limit`` characters (a long value is shown by its head
    and its length, so an error message stays one readable line).

    Parameters
    ----------
    value : object
        The value to show (a value whose ``repr`` fails is shown as ``<TypeName>``).
    limit : int, default EXCERPT_LIMIT
        The longest text returned, in characters.

    Returns
    -------
    str
        The ``repr`` on one line (newlines as spaces), cut to ``limit`` characters.
    """
    try:
        text = repr(value)
    except Exception:  # a user object whose repr fails must not hide the real error
        text = f"<{type(value).__name__}>"
    text = text.replace("\n", " ")
    if len(text) <= limit:
        return text
    return f"{text[: limit - 20]}... ({len(text)} characters)"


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
            msg += f" (got {excerpt(value)})"
        super().__init__(msg)


@contextmanager
def renamed_parameters(names: Mapping[str, str]) -> Iterator[None]:
    """Inside the block, a :class:`ParameterError` about a parameter in ``names`` is raised
    again naming it ``names[parameter]`` (the caller's name for a value it passed on: a
    command-line flag, a field of a request), with the same condition and value.

    Parameters
    ----------
    names
        ``{the callee's name: the caller's name}``.
    """
    try:
        yield
    except ParameterError as exc:
        if exc.parameter not in names:
            raise
        raise ParameterError(names[exc.parameter], exc.condition, exc.value) from None


class ConfigError(ThermobeamError, ValueError):
    """A configuration file or preset override is malformed (unknown key, wrong type)."""


class ResourceError(ThermobeamError, MemoryError):
    """A requested computation would need more memory than the machine has (estimated before
    any large array is allocated)."""


class Interrupted(KeyboardInterrupt):
    """The process received SIGINT or SIGTERM; ``signum`` says which.  A KeyboardInterrupt (not
    a ThermobeamError), so that no ``except Exception`` swallows it."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")


class TimeStepError(ThermobeamError, ValueError):
    """A time step exceeds the stability limit of an explicit integrator."""


class SimulationBlowUp(ThermobeamError, FloatingPointError):
    """A simulated state became non-finite or exceeded the blow-up threshold.

    ``time`` is the first output time at which it happened, ``state`` names the component,
    ``value`` is its value there and ``threshold`` the bound it passed.  What was computed
    before is kept: ``partial``, the trajectory recorded up to the last good output time (set
    by :func:`thermobeam.numerics.simulate.propagate`),
    and ``results``, the same run as :class:`thermobeam.runs.results.Results` marked with the error
    (set by :func:`thermobeam.runs.run.simulate_scenario` and the implemented runs of
    :mod:`thermobeam.robustness.implemented`), so a caller can save it.  Either is
    None where nothing had been recorded.
    """

    partial: Trajectory | None
    results: Results | None

    def __init__(self, time: float, state: str, value: float, threshold: float,
                 partial: Trajectory | None = None, results: Results | None = None):
        self.time = time
        self.state = state
        self.value = value
        self.threshold = threshold
        self.partial = partial
        self.results = results
        super().__init__(
            f"simulation blew up at t = {time:.6g}: {state} = {value:.3e} "
            f"(threshold |.| <= {threshold:.1e} and finite)"
        )
