"""Stability margins of a :class:`~thermobeam.robustness.loops.LinearLoop`: how much sampling,
delay, parameter error and actuator limit it survives.

Every margin is one :class:`Margin` record (value, :class:`MarginStatus`, bounds,
:class:`MarginMethod`, its JSON and store forms).  A scan margin is the parameter value where
the loop's exponential rate (:meth:`LinearLoop.rate`: the refined rightmost real part, or
``log(spectral radius) / h`` of the one-period map) first reaches 0 when the parameter grows
from its ideal value, found by a geometric scan (``factor`` per step) and bisection to a
relative width ``rtol``.  Only the first crossing is reported: the loop may become stable
again further on (a window), which the ``rates`` list shows.  A Nyquist margin
(:func:`delay_margin_nyquist`) is the smallest delay at which the loop transfer crosses.

* :func:`max_period` — the largest sampling period h* (control and measurements, or one alone).
* :func:`delay_margin` — the largest input or measurement delay.
* :func:`parameter_margin` — the largest relative error |delta| of one parameter (one sign).
* :func:`saturation_amplitude` — the largest multiple of the initial data that the loop with
  ``|U| <= u_max`` still brings to rest, by bisection on simulations.

:func:`cross_check` simulates the loop at 0.8x and 1.25x a margin (decaying below, not
decaying above) with :func:`~thermobeam.robustness.loops.simulate_loop`, which does not use the
delay discretisation; :func:`grid_agreement` compares a margin on two grids (5 % by default).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
import scipy.linalg

from thermobeam._core.validation import integer, one_of, real
from thermobeam.errors import ParameterError
from thermobeam.io.records import Record
from thermobeam.robustness.loops import Implementation, LinearLoop, _command_row, simulate_loop

#: Search range of periods and delays (time units).
SEARCH_FROM, SEARCH_TO = 1e-6, 1.0
#: Smallest sampling period searched (time units).  :meth:`LinearLoop.rate` takes the rate of
#: the one-period map I + h W_h from the eigenvalues of W_h, formed without subtracting I, so
#: it stays resolved as h -> 0; a rate taken from the map itself, log(rho)/h, carries the
#: map's rounding next to 1 times the eigenvalue condition number over h, which left it
#: unresolved below the earlier floor of 1e-5 on the blade (docs/robustness.md, "Sampling
#: margins below 1e-5").  The floor only bounds the search (a loop unstable at it
#: is reported as below it); 1e-5 / 2^10, about 1e-8, so that the geometric scan (factor 2)
#: passes through 1e-5 and meets the same periods above it as a scan started there.
PERIOD_FROM = 1e-5 / 2**10


class MarginStatus(StrEnum):
    """How a margin search ended.

    ``FOUND``: bracketed (``value`` between ``lower`` and ``upper``, or a Nyquist crossing);
    ``STABLE_THROUGHOUT``: no crossing up to ``lower``, the end of the search (the margin
    exceeds it); ``UNSTABLE_AT_START``: unstable already at the first value tried, ``upper``
    (the margin is below it); ``UNSTABLE_NOMINAL``: the ideal loop itself is not stable;
    ``NO_CROSSING``: the loop transfer has no crossing in the band scanned (Nyquist);
    ``UNRESOLVED``: the smallest crossing's tau moves by more than :data:`NYQUIST_RESOLUTION`
    with the rounding of the loop transfer (Nyquist, :func:`delay_margin_nyquist`; ``upper`` is
    that tau as computed).
    """

    FOUND = "found"
    STABLE_THROUGHOUT = "stable-throughout"
    UNSTABLE_AT_START = "unstable-at-start"
    UNSTABLE_NOMINAL = "unstable-nominal"
    NO_CROSSING = "no-crossing"
    UNRESOLVED = "unresolved"


class MarginMethod(StrEnum):
    """How a margin was found: ``RATE_SCAN``, the loop's rate on a geometric scan and
    bisection (:func:`stability_boundary`); ``NYQUIST``, the crossings of the loop transfer
    (:func:`delay_margin_nyquist`)."""

    RATE_SCAN = "rate-scan"
    NYQUIST = "nyquist"


#: A margin not computed for a loop (the measurement margins of state feedback), as stored.
NOT_COMPUTED = "not computed"


@dataclass(frozen=True)
class Margin(Record):
    """A stability margin in ``parameter``: the one record of every margin.

    Parameters
    ----------
    parameter : str
        What the margin bounds (``"control_period"``, ``"input_delay"``, ``"mu"``, ``"E:-1"``
        for the negative error of E, ...).
    value : float or None
        The margin when ``status`` is ``FOUND`` (the geometric mean of ``lower`` and
        ``upper`` for a scan, the smallest crossing for Nyquist); None otherwise.
    status : MarginStatus
        How the search ended.
    lower : float or None
        The largest value found stable (None if none, and for Nyquist).
    upper : float or None
        The smallest value found unstable (None if none, and for Nyquist; an unresolved
        Nyquist margin: the smallest crossing's tau as computed).
    method : MarginMethod
        How it was found.
    rates : tuple of (float, float)
        A scan's every ``(value, rate)`` evaluated, in order (empty for Nyquist).
    frequency : float or None
        Nyquist: the frequency w of the crossing (None otherwise).
    crossings : tuple of (float, float)
        Nyquist: every ``(w, tau)`` found.
    w_range : tuple of (float, float) or None
        Nyquist: the band of frequencies scanned.
    resolution : float or None
        Nyquist: the largest relative change of the smallest crossing's tau over other
        factorisations of the loop (:func:`delay_margin_nyquist`; at most
        :data:`NYQUIST_RESOLUTION` for a found margin; None: not checked).
    """

    parameter: str
    value: float | None
    status: MarginStatus
    lower: float | None
    upper: float | None
    method: MarginMethod = MarginMethod.RATE_SCAN
    rates: tuple[tuple[float, float], ...] = ()
    frequency: float | None = None
    crossings: tuple[tuple[float, float], ...] = ()
    w_range: tuple[float, float] | None = None
    resolution: float | None = None

    #: The margin's variables in a store: ``<name>``, ``<name>_status``, ``_lower``, ``_upper``.
    STORED = (("", "value", float), ("_status", "status", str), ("_lower", "lower", float),
              ("_upper", "upper", float))

    @property
    def found(self) -> bool:
        """Whether the margin is bracketed (``value`` is a number)."""
        return self.status == MarginStatus.FOUND

    def to_json(self) -> float | dict[str, Any]:
        """The margin in ``atlas.json``: its value, or the bound it is known by
        (``{"above": lower}``, ``{"below": upper}``, ``{"unstable": True}``,
        ``{"above": "no crossing found"}`` for a Nyquist scan without a crossing, or
        ``{"unresolved": upper}``, the computed tau of a crossing that rounding moves)."""
        if self.found:
            return self.value
        if self.status == MarginStatus.UNRESOLVED:
            return {"unresolved": self.upper}
        if self.status == MarginStatus.STABLE_THROUGHOUT:
            return {"above": self.lower}
        if self.status == MarginStatus.UNSTABLE_AT_START:
            return {"below": self.upper}
        if self.status == MarginStatus.NO_CROSSING:
            return {"above": "no crossing found"}
        return {"unstable": True}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Margin:
        """The margin of its field-by-field form (:func:`dataclasses.asdict`, or JSON of it).

        Parameters
        ----------
        d : dict
            ``{field: value}``, the pairs as lists or tuples.
        """
        pairs = {name: tuple(tuple(x) for x in d[name]) for name in ("rates", "crossings")}
        return cls(d["parameter"], d["value"], MarginStatus(d["status"]), d["lower"],
                   d["upper"], MarginMethod(d["method"]), frequency=d["frequency"],
                   w_range=None if d["w_range"] is None else tuple(d["w_range"]),
                   resolution=d.get("resolution"), **pairs)

    @staticmethod
    def stored(margin: Margin | None) -> dict[str, float | str]:
        """``{suffix: value}`` of :data:`STORED` for a store (NaN for a missing number).

        Parameters
        ----------
        margin : Margin or None
            The margin; None: not computed for the loop (status :data:`NOT_COMPUTED`).
        """
        if margin is None:
            return {"": np.nan, "_status": NOT_COMPUTED, "_lower": np.nan, "_upper": np.nan}
        return {suffix: (str(getattr(margin, name)) if kind is str else
                         np.nan if getattr(margin, name) is None else float(getattr(margin, name)))
                for suffix, name, kind in Margin.STORED}


def stability_boundary(rate: Callable[[float], float], parameter: str, *,
                       start: float = SEARCH_FROM, stop: float = SEARCH_TO,
                       factor: float = 2.0, rtol: float = 0.01,
                       nominal_rate: float | None = None) -> Margin:
    """First value in ``[start, stop]`` where ``rate(value) >= 0``: scan ``start * factor^k``
    and bisect geometrically to ``upper / lower <= 1 + rtol``.

    Parameters
    ----------
    rate : callable
        ``rate(value)``: the loop's exponential rate (1/time; negative: decaying) at that
        value of the parameter; a value whose rate is not negative counts as unstable.
    parameter : str
        What the margin bounds (:attr:`Margin.parameter`).
    start : float
        The first value tried (> 0).
    stop : float
        The end of the search (> 0): the scan stops there, the last step shortened to it.
    factor : float
        The ratio of two successive values of the scan.
    rtol : float
        Relative width of the final bracket, ``upper / lower <= 1 + rtol``.
    nominal_rate : float, optional
        The ideal loop's rate: if given and not negative, nothing is searched (status
        ``UNSTABLE_NOMINAL``).  None: not checked.

    Returns
    -------
    Margin
        Method ``RATE_SCAN``, with every ``(value, rate)`` evaluated in ``rates``.
    """
    start, stop = real("start", start, positive=True), real("stop", stop, positive=True)
    rates: list[tuple[float, float]] = []
    if nominal_rate is not None and not nominal_rate < 0:
        return Margin(parameter, None, MarginStatus.UNSTABLE_NOMINAL, None, None)

    def ev(v: float) -> float:
        r = float(rate(v))
        rates.append((v, r))
        return r

    lower, v = None, start
    while True:
        if not ev(v) < 0:
            upper = v
            break
        lower = v
        if v >= stop:
            return Margin(parameter, None, MarginStatus.STABLE_THROUGHOUT, lower, None,
                          rates=tuple(rates))
        v = min(v * factor, stop)
    if lower is None:
        return Margin(parameter, None, MarginStatus.UNSTABLE_AT_START, None, upper,
                      rates=tuple(rates))
    while upper / lower > 1 + rtol:
        mid = float(np.sqrt(lower * upper))
        if ev(mid) < 0:
            lower = mid
        else:
            upper = mid
    return Margin(parameter, float(np.sqrt(lower * upper)), MarginStatus.FOUND, lower, upper,
                  rates=tuple(rates))


PERIODS = ("both", "control", "measurement")


def period_implementation(which: str, h: float) -> Implementation:
    """The digital implementation with period ``h``: both the command and the measurements
    held (``"both"``), or only one of them.

    Parameters
    ----------
    which : str
        One of :data:`PERIODS`: ``"both"``, ``"control"`` (the command held) or
        ``"measurement"`` (the measurements sampled and held).
    h : float
        The sampling period (time units, > 0).

    Returns
    -------
    Implementation
    """
    which = one_of("which", which, PERIODS)
    return Implementation(control_period=h if which in ("both", "control") else None,
                          measurement_period=h if which in ("both", "measurement") else None)


def max_period(loop: LinearLoop, which: str = "both", **search) -> Margin:
    """h*: the largest period of zero-order hold (``which``: ``"both"``, ``"control"``,
    ``"measurement"``) below which the sampled loop is stable (state feedback: only
    ``"control"``, the state being measured); searched from :data:`PERIOD_FROM`.

    Parameters
    ----------
    loop : LinearLoop
        The designed loop.
    which : str
        What is sampled and held, one of :data:`PERIODS` (:func:`period_implementation`);
        a state feedback takes only ``"control"`` (ParameterError otherwise).
    **search
        Passed to :func:`stability_boundary` (``start``, default :data:`PERIOD_FROM`;
        ``stop``, ``factor``, ``rtol``).

    Returns
    -------
    Margin
        Named ``"control_period"`` (``"both"``), ``"control_only_period"`` or
        ``"measurement_period"``.
    """
    which = one_of("which", which, PERIODS)
    if not loop.has_observer and which != "control":
        raise ParameterError("which", "state feedback samples only its command: 'control'",
                             which)
    name = {"both": "control_period", "control": "control_only_period",
            "measurement": "measurement_period"}[which]
    search.setdefault("start", PERIOD_FROM)
    return stability_boundary(lambda h: loop.rate(period_implementation(which, h)), name,
                              nominal_rate=loop.rate(), **search)


CHANNELS = ("input", "measurement")


def delay_implementation(channel: str, tau: float, delay_nodes: int) -> Implementation:
    """The continuous loop with a delay ``tau`` of one channel.

    Parameters
    ----------
    channel : str
        One of :data:`CHANNELS`: ``"input"`` (``U_a(t) = U_c(t - tau)``) or
        ``"measurement"`` (every measurement delayed by the same tau).
    tau : float
        The delay (time units, >= 0).
    delay_nodes : int
        Intervals of the delay's Chebyshev transport line (4 to 400:
        :func:`~thermobeam.robustness.loops.delay_line`).

    Returns
    -------
    Implementation
    """
    channel = one_of("channel", channel, CHANNELS)
    key = "input_delay" if channel == "input" else "measurement_delay"
    return Implementation(delay_nodes=delay_nodes, **{key: tau})


def delay_margin(loop: LinearLoop, channel: str = "input", *, delay_nodes: int = 24,
                 **search) -> Margin:
    """The largest delay of the input or of the measurements (each channel by the same tau)
    below which the loop is stable, with the delay as a Chebyshev transport line of
    ``delay_nodes`` intervals (:mod:`thermobeam.robustness.loops`).

    Parameters
    ----------
    loop : LinearLoop
        The designed loop.
    channel : str
        The delayed channel, one of :data:`CHANNELS` (``"measurement"`` needs an observer).
    delay_nodes : int
        Intervals of the transport line (4 to 400:
        :func:`~thermobeam.robustness.loops.delay_line`).
    **search
        Passed to :func:`stability_boundary` (``start``, ``stop``: default
        :data:`SEARCH_FROM`, :data:`SEARCH_TO`; ``factor``, ``rtol``).

    Returns
    -------
    Margin
        Named ``"input_delay"`` or ``"measurement_delay"``.
    """
    channel = one_of("channel", channel, CHANNELS)
    return stability_boundary(
        lambda tau: loop.rate(delay_implementation(channel, tau, delay_nodes)),
        f"{channel}_delay", nominal_rate=loop.rate(), **search)


def parameter_margin(loop_at: Callable[[float], LinearLoop], parameter: str, sign: int, *,
                     start: float = 1e-3, stop: float = 0.9, **search) -> Margin:
    """The largest relative error ``|delta|`` of one sign (``sign`` = +1 or -1) with the loop
    still stable, ``loop_at(delta)`` the loop whose plant has the parameter scaled by
    ``1 + delta`` (the design nominal).  ``stop`` bounds the search (0.9: the parameter
    stays positive).

    Parameters
    ----------
    loop_at : callable
        ``loop_at(delta)``: the loop with the parameter scaled by ``1 + delta``;
        ``loop_at(0.0)`` is the nominal loop.
    parameter : str
        The parameter's name; the margin is named ``"<parameter>:+1"`` or
        ``"<parameter>:-1"``.
    sign : int
        +1 or -1: the sign of the errors searched.
    start : float
        The smallest ``|delta|`` tried (> 0).
    stop : float
        The largest ``|delta|`` searched.
    **search
        Passed to :func:`stability_boundary` (``factor``, ``rtol``).

    Returns
    -------
    Margin
    """
    if sign not in (1, -1):
        raise ParameterError("sign", "must be +1 or -1", sign)
    return stability_boundary(lambda a: loop_at(sign * a).rate(), f"{parameter}:{sign:+d}",
                              start=start, stop=stop, nominal_rate=loop_at(0.0).rate(),
                              **search)


@dataclass(frozen=True)
class SaturationResult(Record):
    """The largest multiple ``amplitude`` of the initial data for which the loop with
    ``|U| <= u_max`` decays (``status`` as for :class:`Margin`; ``amplitudes``: each
    amplitude tried with its fitted rate and final/peak norm ratio)."""

    u_max: float
    amplitude: float | None
    lower: float | None
    upper: float | None
    status: MarginStatus
    amplitudes: tuple[tuple[float, float, float], ...]


def saturation_amplitude(loop: LinearLoop, impl: Implementation, z0: np.ndarray, u_max: float,
                         t_final: float, *, start: float = 1.0, stop: float = 1e4,
                         factor: float = 2.0, rtol: float = 0.02) -> SaturationResult:
    """Bisection on simulations (:func:`~thermobeam.robustness.loops.simulate_loop`, exact between
    control updates, period ``impl.control_period``): an amplitude converges when the final
    norm is below 1e-2 of the run's peak norm and the fitted rate is negative; the loop is linear
    below saturation, so amplitude 1 with ``u_max`` above its peak input is the unsaturated
    loop.  A run stopped by a blow-up does not converge.

    Parameters
    ----------
    loop : LinearLoop
        The designed loop.
    impl : Implementation
        Its implementation; needs a ``control_period`` (the held command is clipped).
    z0 : numpy.ndarray
        The initial loop state at amplitude 1 (``[S0; e0]`` or ``[S0]``, then ``f0`` with a
        filter: :func:`~thermobeam.robustness.loops.simulate_loop`).
    u_max : float
        The actuator limit ``|U| <= u_max`` (> 0).
    t_final : float
        The length of each simulation (time units).
    start, stop : float
        The smallest and the largest amplitude tried.
    factor : float
        The ratio of two successive amplitudes of the scan.
    rtol : float
        Relative width of the final bracket of the amplitude.

    Returns
    -------
    SaturationResult
    """
    u_max = real("u_max", u_max, positive=True)
    tried: list[tuple[float, float, float]] = []

    def rate(a: float) -> float:
        tr = simulate_loop(loop, impl, a * np.asarray(z0, dtype=float), t_final, u_max=u_max)
        # From its peak, not its start: the blade's loops amplify their data ~1e5 first.
        ratio = float(tr.norm[-1] / tr.norm.max()) if tr.complete else float("inf")
        tried.append((a, tr.rate, ratio))
        return -1.0 if (ratio < 1e-2 and tr.rate < 0) else 1.0

    b = stability_boundary(rate, "amplitude", start=start, stop=stop, factor=factor, rtol=rtol)
    return SaturationResult(u_max, b.value, b.lower, b.upper, b.status, tuple(tried))


@dataclass(frozen=True)
class CrossCheck(Record):
    """Simulations at ``below`` (0.8x the margin) and ``above`` (1.25x): their fitted rates
    of the loop state's norm, and ``passed`` (decaying below, not decaying above)."""

    below: float
    below_rate: float
    above: float
    above_rate: float
    passed: bool


def cross_check(loop: LinearLoop, impl_at: Callable[[float], Implementation],
                margin: float, z0: np.ndarray, t_final: float, *,
                factors: tuple[float, float] = (0.8, 1.25), substeps: int = 4,
                loop_at: Callable[[float], LinearLoop] | None = None) -> CrossCheck:
    """Simulate at ``factors[0] * margin`` and ``factors[1] * margin`` (``impl_at(value)``
    the implementation, or ``loop_at(value)`` the loop for a parameter margin); a delay is
    stepped with ``substeps`` steps per delay (first-order hold of the history), a sampled
    loop with one step per period.  ``t_final`` must be long enough for a growing mode to
    outgrow the decaying ones from ``z0``: on non-normal loops a mode's share of generic data
    can be 1e-10 (about 25 / (1 + rate) time units).

    Parameters
    ----------
    loop : LinearLoop
        The loop simulated (unless ``loop_at`` is given).
    impl_at : callable
        ``impl_at(value)``: the implementation at that value of the margin's parameter (not
        called when ``loop_at`` is given).
    margin : float
        The margin's value.
    z0 : numpy.ndarray
        The initial loop state (:func:`~thermobeam.robustness.loops.simulate_loop`).
    t_final : float
        The length of each simulation (time units).
    factors : tuple of (float, float)
        The multiples of ``margin`` simulated: below (must decay) and above (must not).
    substeps : int
        Steps per delay: the step is the smallest delay over ``substeps``.  A loop without
        delay is stepped once per period if sampled, else with ``t_final / 2000``.
    loop_at : callable, optional
        ``loop_at(value)``: the loop at that value, for a parameter margin (then run with the
        ideal :class:`Implementation`).

    Returns
    -------
    CrossCheck
    """
    rates = []
    for f in factors:
        v = f * margin
        lp = loop_at(v) if loop_at is not None else loop
        impl = impl_at(v) if loop_at is None else Implementation()
        delays = [d for d in (impl.input_delay, impl.measurement_delay) if d > 0]
        step = None
        if delays:
            step = min(delays) / substeps
        elif not impl.sampled:
            step = t_final / 2000
        tr = simulate_loop(lp, impl, z0, t_final, step=step)
        rates.append(tr.rate)
    return CrossCheck(factors[0] * margin, rates[0], factors[1] * margin, rates[1],
                      bool(rates[0] < 0 <= rates[1]))


@dataclass(frozen=True)
class GridAgreement(Record):
    """A margin on two grids (``nx``, ``values``) and whether they agree within ``rtol``
    (``relative_difference``; None when either is not a found margin)."""

    nx: tuple[int, int]
    values: tuple[float | None, float | None]
    relative_difference: float | None
    converged: bool


def grid_agreement(nx: tuple[int, int], a: Margin | None, b: Margin | None,
                   rtol: float = 0.05) -> GridAgreement:
    """Compare two margins (None: not computed on that grid).

    Parameters
    ----------
    nx : tuple of (int, int)
        The two grids (recorded).
    a, b : Margin or None
        The margin on each grid.
    rtol : float
        The largest relative difference ``|a - b| / max(|a|, |b|)`` that agrees.

    Returns
    -------
    GridAgreement
        ``converged`` False when either margin is missing or not found.
    """
    va, vb = (None if m is None else m.value for m in (a, b))
    if va is None or vb is None:
        return GridAgreement(nx, (va, vb), None, False)
    rel = abs(va - vb) / max(abs(va), abs(vb))
    return GridAgreement(nx, (va, vb), float(rel), bool(rel <= rtol))



# --- delay margins from the loop transfer (Nyquist), robust to ill-conditioned spectra --------

def _channel(loop: LinearLoop, channel: str, measurements: tuple[int, ...] | None = None):
    """``(b, k)`` on the ideal loop's d-off states: the columns ``b`` where the
    delayed signal enters and rows ``k`` that read the undelayed one: the input
    (``U_a``: ``b = [B_p; -B_p]``, ``k`` = the command) or the measurements (``y_u``:
    ``b = [0; L]``, ``k = [C_p, 0]``)."""
    s = loop.system(Implementation())
    keep, nz, pt = s.keep, s.M.shape[0], loop._plant_terms()
    Sb, eb, C_p = s.blocks["S"], s.blocks["e"], pt.C_p
    if channel == "input":
        b = np.zeros((nz, 1))
        b[Sb] = pt.B_p
        if loop.has_observer:
            b[eb] = pt.dB if loop.observer_input == "applied" else -pt.PB
        k = _command_row(loop, s)[None, :]
    else:
        if not loop.has_observer:
            raise ParameterError("channel", "state feedback has no measurement channel")
        b = np.zeros((nz, C_p.shape[0]))
        b[eb] = loop.L
        k = np.zeros((C_p.shape[0], nz))
        k[:, Sb] = C_p
        if measurements is not None:
            sel = list(measurements)
            if not sel or any(not 0 <= i < C_p.shape[0] for i in sel):
                raise ParameterError("measurements", f"must be indices of the {C_p.shape[0]} "
                                     "measurements", measurements)
            b, k = b[:, sel], k[sel]
    return b[keep], k[:, keep]


#: Factorisations of the loop with which :func:`delay_margin_nyquist` evaluates its smallest
#: crossing: its states in their own order and in this many - 1 seeded permutations (each
#: rounds differently).
NYQUIST_ORDERINGS = 6
#: The largest relative change of a resolved crossing's tau over those factorisations.
NYQUIST_RESOLUTION = 0.05


def delay_margin_nyquist(loop: LinearLoop, channel: str = "input", *,
                         measurements: tuple[int, ...] | None = None,
                         w_min: float = 1e-3, w_max: float = 1e9, points: int = 4000,
                         orderings: int = NYQUIST_ORDERINGS) -> Margin:
    """tau* of ``channel`` by scanning ``G(i w)`` on a log grid (``points``) densified around
    every pole's frequency, and refining each crossing by bisection.  ``G`` is evaluated
    from the complex Schur form of the ideal loop (one O(n^3) factorisation, then a
    triangular solve per frequency): a resolvent,
    whose accuracy does not suffer from the eigenvalue condition numbers (~1e10) that make
    dense eigenvalues of the blade's perturbed loops unreliable.  The ideal loop must be
    stable (checked on its spectrum).  ``measurements``: the indices of the delayed
    measurements (default: all; ``thermobeam.design.observer.MEASUREMENTS`` names them).

    The margin is the smallest ``tau > 0`` with ``det(I - (e^{-i w tau} - 1) G(i w)) = 0``
    for some ``w`` (``G`` 1x1 for the input, 3x3 for the measurements), i.e. an eigenvalue
    ``mu`` of ``G(i w)`` with ``|1 + 1/mu| = 1`` and ``tau = -arg(1 + 1/mu) / w`` (mod
    ``2 pi / w``).  The :class:`Margin` (method ``NYQUIST``) carries tau* as ``value``
    (status ``NO_CROSSING`` when none is in ``[w_min, w_max]``), its ``frequency``, every
    crossing ``(w, tau)`` found (each refined to a relative width 1e-9 in w; two crossings
    closer than the scan's spacing are missed) and the band ``w_range``.

    Resolution: where the loop gain ``|mu|`` is far above 1 at a crossing (a tiny phase
    ``w tau``), the rounding of ``G`` moves the crossing, or makes or removes one.  The
    smallest crossing is found again in its bracket of the scan from ``orderings - 1`` more
    Schur forms of the same loop, its states in seeded permutations
    (:meth:`LinearLoop.schur`: the same matrix, rounded differently); ``resolution`` is the
    largest relative change of its tau (infinite where a factorisation has no crossing in the
    bracket).  Above :data:`NYQUIST_RESOLUTION` the status is ``UNRESOLVED``: no value,
    ``upper`` the crossing's tau as computed.  Only the smallest crossing is examined: a
    crossing the scan missed, or one that rounding could bring below it, is not seen.

    Parameters
    ----------
    loop : LinearLoop
        The designed loop; its ideal loop must be stable (ParameterError otherwise).
    channel : str
        The delayed channel, one of :data:`CHANNELS` (``"measurement"`` needs an observer).
    measurements : tuple of int, optional
        The measurement channel: the indices of the delayed measurements (default: all).
    w_min, w_max : float
        The band of frequencies scanned (1/time).
    points : int
        Points of the log grid over the band, before the points added around the poles.
    orderings : int, default NYQUIST_ORDERINGS
        The factorisations that evaluate the smallest crossing (>= 1; 1: the states' own
        order alone, no resolution checked: ``resolution`` None).

    Returns
    -------
    Margin
        Named ``"input_delay"`` or ``"measurement_delay"``.
    """
    channel = one_of("channel", channel, CHANNELS)
    orderings = integer("orderings", orderings, minimum=1)
    if not loop.rate() < 0:
        raise ParameterError("loop", "the ideal loop is not stable: no delay margin")
    b, k = _channel(loop, channel, measurements)
    found = _LoopTransfer(*loop.schur(), b, k).scan(w_min, w_max, points)
    crossings = tuple((w, t) for w, t, _ in found)
    name = f"{channel}_delay"
    if not crossings:
        return Margin(name, None, MarginStatus.NO_CROSSING, None, None, MarginMethod.NYQUIST,
                      w_range=(w_min, w_max))
    w, t, (lo, hi) = min(found, key=lambda c: c[1])
    resolution = None
    if orderings > 1:
        resolution = 0.0
        for order in range(1, orderings):
            other = _LoopTransfer(*loop.schur(order), b, k)
            c_lo = other.inside(lo)
            if other.inside(hi) == c_lo:  # no crossing there in this factorisation
                resolution = np.inf
                break
            resolution = max(resolution, abs(other.tau(other.refine(lo, hi, c_lo)) - t) / t)
        resolution = float(resolution)
        if not resolution <= NYQUIST_RESOLUTION:
            return Margin(name, None, MarginStatus.UNRESOLVED, None, t, MarginMethod.NYQUIST,
                          frequency=w, crossings=crossings, w_range=(w_min, w_max),
                          resolution=resolution)
    return Margin(name, t, MarginStatus.FOUND, None, None, MarginMethod.NYQUIST, frequency=w,
                  crossings=crossings, w_range=(w_min, w_max), resolution=resolution)


class _LoopTransfer:
    """The loop transfer ``G(i w) = k (i w - M)^-1 b`` from a Schur form ``M = Z T Z^H``, and
    its crossings ``|1 + 1/mu| = 1`` (:func:`delay_margin_nyquist`)."""

    def __init__(self, T: np.ndarray, Z: np.ndarray, b: np.ndarray, k: np.ndarray):
        self.Zb, self.kZ = Z.conj().T @ b, k @ Z
        # i w I - T, its diagonal rewritten per frequency: no n x n matrix made per evaluation.
        self.shifted, self.lam = -T, np.diag(T).copy()
        self.diagonal = np.diag_indices(T.shape[0])

    def gains(self, w: float) -> np.ndarray:
        """The eigenvalues mu of G(i w)."""
        self.shifted[self.diagonal] = 1j * w - self.lam
        X = scipy.linalg.solve_triangular(self.shifted, self.Zb, check_finite=False)
        return np.linalg.eigvals(self.kZ @ X)

    def inside(self, w: float) -> int:
        """How many eigenvalues mu of G(i w) have |1 + 1/mu| < 1 (mu = 0: none)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return int(np.sum(np.abs(1.0 + 1.0 / self.gains(w)) < 1.0))

    def tau(self, w: float) -> float:
        """The delay of the crossing at w: the phase of the ``1 + 1/mu`` nearest the unit
        circle, over w."""
        with np.errstate(divide="ignore", invalid="ignore"):
            z = 1.0 + 1.0 / self.gains(w)
        d = np.abs(np.abs(z) - 1.0)
        j = int(np.argmin(np.where(np.isfinite(d), d, np.inf)))
        phase = -np.angle(z[j])  # e^{-i w tau} = z
        phase = phase if phase > 0 else phase + 2 * np.pi
        return float(phase / w)

    def refine(self, lo: float, hi: float, c_lo: int) -> float:
        """The crossing in [lo, hi] (``inside(lo) = c_lo != inside(hi)``), bisected to a
        relative width 1e-9 in w."""
        while hi / lo > 1 + 1e-9:
            mid = np.sqrt(lo * hi)
            if self.inside(mid) == c_lo:
                lo = mid
            else:
                hi = mid
        return float(np.sqrt(lo * hi))

    def scan(self, w_min: float, w_max: float, points: int
             ) -> list[tuple[float, float, tuple[float, float]]]:
        """Every crossing in ``[w_min, w_max]``: ``(w, tau, (lo, hi))``, (lo, hi) the scan's
        bracket of it."""
        lam = self.lam
        # Crossings sit near lightly damped poles, narrower than any log grid: add points at
        # each pole's frequency and a few of its half-widths on either side.
        poles = lam[(lam.imag >= 0) & (np.abs(lam.real) < np.abs(lam.imag))]  # one per pair
        near = [abs(p.imag) + f * abs(p.real) for p in poles for f in (-2, -0.5, 0, 0.5, 2)]
        ws = np.unique(np.r_[np.geomspace(w_min, w_max, points), near])
        ws = ws[(ws >= w_min) & (ws <= w_max)]
        counts = [self.inside(w) for w in ws]
        found = []
        for j in range(ws.size - 1):
            if counts[j] != counts[j + 1]:
                w = self.refine(ws[j], ws[j + 1], counts[j])
                found.append((w, self.tau(w), (float(ws[j]), float(ws[j + 1]))))
        return found


@dataclass(frozen=True)
class JointMismatch(Record):
    """A seeded Monte Carlo of joint parameter errors: every parameter of ``parameters``
    scaled by ``1 + delta``, ``delta`` uniform in ``[-spread, spread]``, independently, for
    ``n`` samples (``seed``).  Per sample: ``deltas`` (n x parameters), ``rates`` (the loop's
    rate), ``X_peaks`` and ``U_peaks`` (of a simulation from ``z0`` over ``t_final``; NaN
    when not simulated); ``fraction_stable`` of the samples with a negative rate."""

    parameters: tuple[str, ...]
    spread: float
    n: int
    seed: int
    fraction_stable: float
    deltas: tuple[tuple[float, ...], ...]
    rates: tuple[float, ...]
    X_peaks: tuple[float, ...]
    U_peaks: tuple[float, ...]


def joint_mismatch(loop_at: Callable[[dict[str, float]], LinearLoop],
                   parameters: tuple[str, ...], spread: float, n: int, seed: int, *,
                   z0: np.ndarray | None = None, t_final: float = 10.0,
                   X_index: np.ndarray | None = None) -> JointMismatch:
    """The Monte Carlo of :class:`JointMismatch`; ``loop_at(deltas)`` the loop with its plant
    in error by ``{parameter: delta}`` (e.g.
    :func:`thermobeam.robustness.mismatch.mismatched_loop`).
    With ``z0``, each sample is also simulated (exact exponential steps of the continuous
    loop) for its peaks: ``X_index`` the plant states whose norm is |X|, the input U.

    Parameters
    ----------
    loop_at : callable
        ``loop_at(deltas)``: the loop with its plant in error by ``{parameter: delta}``.
    parameters : tuple of str
        The parameters in error, each in every sample.
    spread : float
        The half-width of the uniform distribution of each delta (0 < spread < 1).
    n : int
        The number of samples.
    seed : int
        The seed of the random generator (``numpy.random.default_rng``).
    z0 : numpy.ndarray, optional
        The initial loop state of the simulations
        (:func:`~thermobeam.robustness.loops.simulate_loop`); None: rates only, the peaks NaN.
    t_final : float
        The length of each simulation (time units; 400 steps).
    X_index : numpy.ndarray, optional
        Indices into the loop state of the plant states whose norm is |X| (None: ``X_peaks``
        NaN).

    Returns
    -------
    JointMismatch
    """
    spread = real("spread", spread, positive=True)
    if not spread < 1:
        raise ParameterError("spread", "must be < 1 (a parameter keeps its sign)", spread)
    rng = np.random.default_rng(seed)
    D = rng.uniform(-spread, spread, size=(n, len(parameters)))
    rates, xs, us = [], [], []
    for row in D:
        lp = loop_at(dict(zip(parameters, row.tolist(), strict=True)))
        rates.append(lp.rate())
        if z0 is None:
            xs.append(np.nan)
            us.append(np.nan)
            continue
        tr = simulate_loop(lp, Implementation(), z0, t_final, step=t_final / 400)
        X = tr.z[:, X_index] if X_index is not None else tr.z[:, :0]
        xs.append(float(np.linalg.norm(X, axis=1).max()) if X.size else np.nan)
        us.append(float(np.abs(tr.U).max()))
    r = np.asarray(rates)
    return JointMismatch(tuple(parameters), spread, n, seed, float(np.mean(r < 0)),
                         tuple(map(tuple, D.tolist())), tuple(r.tolist()), tuple(xs),
                         tuple(us))
