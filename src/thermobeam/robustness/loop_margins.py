"""Every margin of one loop, by one function: :func:`compute_margins`.

The robustness atlas (:mod:`thermobeam.studies.atlas`) and the campaign kind ``margins``
(:mod:`thermobeam.campaigns.cases`) both call :func:`compute_margins`; :class:`MarginSettings`
says which margins and how finely, and :class:`LoopMargins` holds them, one
:class:`~thermobeam.robustness.margins.Margin` per name (the names of ``atlas.json`` and of
the stores):

``max_control_period``             h*: command held and measurements sampled (one clock);
                                   state feedback: its command held
``max_measurement_period``         h*: measurements only sampled (output feedback)
``max_control_only_period``        h*: command only held (output feedback)
``input_delay_margin``             tau* of the input (loop transfer, Nyquist)
``input_delay_margin_spectrum``    the same from the transport-line spectrum (state feedback)
``measurement_delay_margin``       tau* of the three measurements (Nyquist)
``mismatch_margins``               per parameter, the largest negative and positive error
``slenderness_margin``             the largest rotary inertia mu with the loop stable on the
                                   full Timoshenko plant (a blade); ``slenderness_margin_damped``
                                   the same with the matched root damper

A loop whose ideal rate is not negative has every margin ``UNSTABLE_NOMINAL``: there is no
margin to search for, and that is the finding.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, fields
from typing import Any

from thermobeam.errors import ParameterError
from thermobeam.io.records import Record
from thermobeam.plant.semidiscrete import SemiDiscretePlant
from thermobeam.plant.timoshenko import TimoshenkoModel
from thermobeam.robustness.full_plant import slenderness_margin
from thermobeam.robustness.loops import LinearLoop
from thermobeam.robustness.margins import (
    Margin,
    MarginStatus,
    delay_margin,
    delay_margin_nyquist,
    max_period,
    parameter_margin,
)
from thermobeam.robustness.mismatch import mismatched_loop
from thermobeam.runs.scenario import Scenario

#: The mismatch search: from a relative error of 1e-6, x4 per step, to 5 %.
MISMATCH_SEARCH = {"start": 1e-6, "factor": 4.0, "rtol": 0.05}
#: The slenderness search: from mu = 1e-12, x10 per step, to 5 %.
SLENDERNESS_SEARCH = {"start": 1e-12, "factor": 10.0, "rtol": 0.05}
#: The slenderness margins: name -> with the matched root damper.
SLENDERNESS = {"slenderness_margin": False, "slenderness_margin_damped": True}


@dataclass(frozen=True)
class MarginSettings:
    """Which margins :func:`compute_margins` searches, and how finely.

    Parameters
    ----------
    period_rtol : float
        Relative width to which the sampling margins are bisected.
    nyquist_points : int
        Frequencies of the log scan of the Nyquist delay margins (densified around the
        loop's poles).
    control_only : bool
        Output feedback: also h* of the command held alone (``max_control_only_period``).
    spectrum_delay : bool
        State feedback: also the input delay margin from the transport-line spectrum, a
        second method beside Nyquist (``input_delay_margin_spectrum``).
    mismatch : tuple of str
        The parameters whose relative errors of each sign are searched (a blade's physical
        parameters or a general system's coefficients, :mod:`thermobeam.robustness.mismatch`).
    slenderness : bool
        For a blade: the slenderness margins on the full Timoshenko plant.
    measurement_delay : bool
        Output feedback: also the measurement delay margin (``measurement_delay_margin``).
    """

    period_rtol: float = 0.02
    nyquist_points: int = 1500
    control_only: bool = True
    spectrum_delay: bool = True
    mismatch: tuple[str, ...] = ()
    slenderness: bool = True
    measurement_delay: bool = True


@dataclass(frozen=True)
class MismatchMargin(Record):
    """The largest relative errors of ``parameter`` with the loop still stable: ``negative``
    (delta < 0) and ``positive`` (delta > 0), each a :class:`Margin` of ``|delta|``."""

    parameter: str
    negative: Margin
    positive: Margin


@dataclass(frozen=True)
class LoopMargins(Record):
    """The margins of one loop (names in the module docstring); None where a margin is not
    defined for the loop (a measurement margin of state feedback) or not asked for."""

    nominal_rightmost_eigenvalue: float
    max_control_period: Margin
    max_measurement_period: Margin | None = None
    max_control_only_period: Margin | None = None
    input_delay_margin: Margin | None = None
    input_delay_margin_spectrum: Margin | None = None
    measurement_delay_margin: Margin | None = None
    mismatch_margins: tuple[MismatchMargin, ...] = ()
    slenderness_margin: Margin | None = None
    slenderness_margin_damped: Margin | None = None

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LoopMargins:
        """The margins of their field-by-field form (:func:`dataclasses.asdict`, or JSON of it).

        Parameters
        ----------
        d : dict
            ``{field: value}``, each margin as :meth:`Margin.from_dict` reads it.
        """
        margins = {f.name: None if d[f.name] is None else Margin.from_dict(d[f.name])
                   for f in fields(cls)
                   if f.name not in ("nominal_rightmost_eigenvalue", "mismatch_margins")}
        mismatch = tuple(MismatchMargin(m["parameter"], Margin.from_dict(m["negative"]),
                                        Margin.from_dict(m["positive"]))
                         for m in d["mismatch_margins"])
        return cls(d["nominal_rightmost_eigenvalue"], mismatch_margins=mismatch, **margins)

    def single(self) -> Iterator[tuple[str, Margin]]:
        """``(name, margin)`` of each computed margin but the mismatch ones, in field order."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Margin):
                yield f.name, value

    def get(self, name: str) -> Margin | None:
        """The margin called ``name`` (None: not computed for this loop).

        Parameters
        ----------
        name : str
            A margin's name (module docstring), e.g. ``"max_control_period"``.
        """
        value = getattr(self, name, None)
        return value if isinstance(value, Margin) else None

    def mismatch_of(self, parameter: str) -> MismatchMargin | None:
        """The mismatch margins of ``parameter`` (None: not searched).

        Parameters
        ----------
        parameter : str
            The parameter in error, as in :attr:`MarginSettings.mismatch`.
        """
        return next((m for m in self.mismatch_margins if m.parameter == parameter), None)


def _unstable(parameter: str) -> Margin:
    return Margin(parameter, None, MarginStatus.UNSTABLE_NOMINAL, None, None)


def _parameters(observer: bool) -> dict[str, str]:
    """Each margin's ``parameter``, as its search names it (:mod:`thermobeam.robustness.margins`,
    :func:`~thermobeam.robustness.full_plant.slenderness_margin`)."""
    return {"max_control_period": "control_period" if observer else "control_only_period",
            "max_measurement_period": "measurement_period",
            "max_control_only_period": "control_only_period",
            "input_delay_margin": "input_delay", "input_delay_margin_spectrum": "input_delay",
            "measurement_delay_margin": "measurement_delay", "slenderness_margin": "mu",
            "slenderness_margin_damped": "mu"}


def compute_margins(loop: LinearLoop, settings: MarginSettings = MarginSettings(), *,
                    scenario: Scenario | None = None, plant: SemiDiscretePlant | None = None,
                    log: Callable[[str], None] = lambda message: None) -> LoopMargins:
    """The margins of ``loop`` that ``settings`` asks for.

    Parameters
    ----------
    loop : LinearLoop
        The loop (its ideal implementation: continuous, no delay).
    settings : MarginSettings
        Which margins, and the searches' resolution.
    scenario : Scenario, optional
        The scenario the loop was designed for: needed for the mismatch margins (the plant in
        error) and, for a blade, the slenderness margins.
    plant : SemiDiscretePlant, optional
        The slender plant the loop runs on (its grid for the mismatched plants, the state for
        the full plant); needed with ``scenario``.
    log : callable
        Receives one line per margin found.

    Returns
    -------
    LoopMargins
        Each margin as a :class:`Margin`; all ``UNSTABLE_NOMINAL`` when the ideal loop is not
        stable.
    """
    obs = loop.has_observer
    blade = scenario is not None and scenario.blade is not None and settings.slenderness
    names = {"max_control_period": True, "max_measurement_period": obs,
             "max_control_only_period": obs and settings.control_only,
             "input_delay_margin": True,
             "input_delay_margin_spectrum": not obs and settings.spectrum_delay,
             "measurement_delay_margin": obs and settings.measurement_delay,
             "slenderness_margin": blade,
             "slenderness_margin_damped": blade}
    for key, value, needed in (("scenario", scenario, bool(settings.mismatch) or blade),
                               ("plant", plant, bool(settings.mismatch) or blade)):
        if needed and value is None:
            raise ParameterError(key, "is needed for the mismatch and slenderness margins")
    rate = loop.rate()
    if not rate < 0:
        parameter = _parameters(obs)
        return LoopMargins(
            rate, **{n: _unstable(parameter[n]) for n, wanted in names.items() if wanted},
            mismatch_margins=tuple(MismatchMargin(p, _unstable(f"{p}:-1"), _unstable(f"{p}:+1"))
                           for p in settings.mismatch))
    rtol, points = settings.period_rtol, settings.nyquist_points
    # Each margin's search, in the order they run (the slenderness ones after the mismatch).
    searches: dict[str, Callable[[], Margin]] = {
        "max_control_period": lambda: max_period(loop, "both" if obs else "control", rtol=rtol),
        "max_measurement_period": lambda: max_period(loop, "measurement", rtol=rtol),
        "max_control_only_period": lambda: max_period(loop, "control", rtol=rtol),
        "input_delay_margin": lambda: delay_margin_nyquist(loop, "input", points=points),
        "input_delay_margin_spectrum": lambda: delay_margin(loop, "input", rtol=rtol),
        "measurement_delay_margin": lambda: delay_margin_nyquist(loop, "measurement",
                                                                 points=points)}
    found = {name: search() for name, search in searches.items() if names[name]}
    for name, m in found.items():
        log(f"  {name}: {m.to_json()}")
    mismatch = []
    if settings.mismatch:
        for p in settings.mismatch:
            pair = [parameter_margin(
                lambda dlt, p=p: mismatched_loop(loop, scenario, plant.grid, {p: dlt}), p, sign,
                **MISMATCH_SEARCH) for sign in (-1, 1)]
            mismatch.append(MismatchMargin(p, *pair))
            log(f"  mismatch {p}: {pair[0].to_json()}, {pair[1].to_json()}")
    if blade:
        model = TimoshenkoModel.from_blade(scenario.blade)
        for name, damped in SLENDERNESS.items():
            found[name] = slenderness_margin(loop, plant, model, matched_damper=damped,
                                             **SLENDERNESS_SEARCH)
            log(f"  {name}: {found[name].to_json()}")
    return LoopMargins(rate, **found, mismatch_margins=tuple(mismatch))


__all__ = ["LoopMargins", "MarginSettings", "MismatchMargin", "compute_margins"]
