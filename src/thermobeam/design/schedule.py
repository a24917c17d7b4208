"""Gains scheduled over a box of operating parameters: the law and the observer's gains of
designs made at the nodes of a tensor Chebyshev grid, evaluated anywhere in the box by
interpolation.

Domain: a box ``[low_1, high_1] x ... x [low_d, high_d]`` of operating parameters (each a
scenario key, e.g. ``scenario.Q1`` or ``blade.E``: :class:`ScheduleAxis`), with
``nodes_i`` Chebyshev–Lobatto points per axis (``x_j = low + (high - low) (1 - cos(pi j /
(n - 1))) / 2``, both ends included).  Discretisation: at each node the loop is designed
directly (kernels, law, observer); :class:`GainSchedule` holds the gains there and evaluates
them at a point ``theta`` of the box as the tensor-product polynomial interpolant,
``G(theta) = sum_j l_j1(theta_1) ... l_jd(theta_d) G_j``, with the Lagrange basis ``l`` of each
axis in barycentric form (:class:`scipy.interpolate.BarycentricInterpolator`, given the
closed-form weights of the Chebyshev–Lobatto points, ``(-1)^j``, halved at both ends: Berrut
and Trefethen, SIAM Review 46 (2004), so that no weight depends on a random ordering).  For gains
analytic in the parameters the error falls geometrically with the nodes (Trefethen,
*Approximation Theory and Approximation Practice*, ch. 8); it is measured on points the table
was not built on (:func:`thermobeam.studies.schedule.check_schedule`), never assumed.

Sign conventions are the design's: ``U = F S`` (``F`` the law row on the plant's grid,
:class:`~thermobeam.design.control.StateFeedback`), ``gamma(0) = -K``; the observer is
``S_hat' = A_o S_hat + B_y y + B_U U`` with ``A_o = A - B_y C_y``
(:class:`~thermobeam.design.observer.ObserverDynamics`).  The plant at the point (its ``A``,
``B``, ``C_y``) is the user's model of the current operating point: only the gains are
scheduled.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BarycentricInterpolator

from thermobeam._core import validation as check
from thermobeam._core.gridops import chebyshev_lobatto
from thermobeam._core.readonly import readonly
from thermobeam.errors import ParameterError

#: The nodes an axis may have: at least the two ends, at most what a table stays small with.
MIN_NODES, MAX_NODES = 2, 65
#: A point this far outside the box (relative to an axis's width) counts as on its edge.
EDGE_TOLERANCE = 1e-12


@dataclass(frozen=True)
class ScheduleAxis:
    """One operating parameter of a schedule: the scenario ``key`` (``section.name``, as a
    campaign's axes name it), its range ``[low, high]`` and the number of Chebyshev–Lobatto
    ``nodes`` on it.

    Parameters
    ----------
    key : str
        The scenario key, ``"section.name"`` (e.g. ``"scenario.Q1"``).
    low, high : float
        The range, finite, ``low < high``.
    nodes : int
        Chebyshev–Lobatto nodes on the range, :data:`MIN_NODES` to :data:`MAX_NODES`.
    """

    key: str
    low: float
    high: float
    nodes: int

    def __post_init__(self) -> None:
        if not isinstance(self.key, str) or self.key.count(".") != 1 or not all(
                self.key.split(".")):
            raise ParameterError("axis", "must name a scenario key as 'section.name' (e.g. "
                                 "'scenario.Q1')", self.key)
        low = check.real(f"{self.key} low", self.low)
        high = check.real(f"{self.key} high", self.high)
        if not low < high:
            raise ParameterError(f"{self.key} high", f"must exceed low = {low:g}", high)
        if not np.isfinite(high - low):
            raise ParameterError(f"{self.key} high", "the range's width must be finite", high)
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        object.__setattr__(self, "nodes", check.integer(f"{self.key} nodes", self.nodes,
                                                        minimum=MIN_NODES, maximum=MAX_NODES))
        if not np.all(np.diff(self.points()) > 0):
            raise ParameterError(f"{self.key} high", f"the range [{low:g}, {high:g}] is too "
                                 f"narrow for {self.nodes} distinct nodes at this magnitude",
                                 high)

    @property
    def section(self) -> str:
        """The scenario section of the key (``"scenario"`` of ``"scenario.Q1"``)."""
        return self.key.split(".")[0]

    @property
    def name(self) -> str:
        """The key's name in its section (``"Q1"`` of ``"scenario.Q1"``)."""
        return self.key.split(".")[1]

    def points(self) -> np.ndarray:
        """The axis's Chebyshev–Lobatto nodes, ascending, ``low`` and ``high`` exactly."""
        x = self.low + (self.high - self.low) * chebyshev_lobatto(self.nodes - 1)
        x[-1] = self.high  # exact, whatever the rounding of low + (high - low)
        return x

    def weights(self) -> np.ndarray:
        """The barycentric weights of :meth:`points`: ``(-1)^j``, halved at both ends."""
        w = (-1.0) ** np.arange(self.nodes)
        w[[0, -1]] *= 0.5
        return w


@dataclass(frozen=True)
class ScheduledGains:
    """The gains at one point: ``F`` (1, size) the law ``U = F S``, ``K`` (1, n) the ODE
    gain (``gamma(0) = -K``), ``B_y`` (size, 3) the observer's injection (None for state
    feedback)."""

    F: np.ndarray
    K: np.ndarray
    B_y: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class GainSchedule:
    """Gains at the nodes of a tensor Chebyshev grid over ``axes`` and their interpolant
    (module docstring).

    Parameters
    ----------
    axes : tuple of ScheduleAxis
        The operating parameters, in the order of the node arrays' leading dimensions.
    F : numpy.ndarray
        The law at the nodes, shape ``(*nodes, 1, size)``.
    K : numpy.ndarray
        The ODE gain at the nodes, shape ``(*nodes, 1, n)``.
    B_y : numpy.ndarray, optional
        The observer's injection at the nodes, shape ``(*nodes, size, 3)`` (output feedback).
    discretisation, nx : str and int, optional
        The plant grid the gains act on (``"chebyshev"`` or ``"upwind"``, its intervals), for
        a user to check against the plant; None: not recorded.
    """

    axes: tuple[ScheduleAxis, ...]
    F: np.ndarray
    K: np.ndarray
    B_y: np.ndarray | None = None
    discretisation: str | None = None
    nx: int | None = None
    _basis: tuple[BarycentricInterpolator, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        axes = tuple(self.axes)
        if not axes or not all(isinstance(a, ScheduleAxis) for a in axes):
            raise ParameterError("axes", "must be one or more ScheduleAxis")
        keys = [a.key for a in axes]
        if len(set(keys)) != len(keys):
            raise ParameterError("axes", f"name a key twice: {keys}")
        shape = tuple(a.nodes for a in axes)
        F = np.asarray(self.F, dtype=float)
        size = F.shape[-1] if F.ndim == len(shape) + 2 else None
        blocks = {"F": (1, size), "K": (1, None), "B_y": (size, 3)}
        for name, (rows, cols) in blocks.items():
            v = getattr(self, name)
            if v is None and name == "B_y":
                continue
            v = np.asarray(v, dtype=float)
            ok = (v.ndim == len(shape) + 2 and v.shape[:len(shape)] == shape
                  and v.shape[-2] == (rows or v.shape[-2])
                  and v.shape[-1] == (cols or v.shape[-1]))
            want = f"(*{shape}, {rows or 'rows'}, {cols or 'cols'})"
            if not ok:
                raise ParameterError(name, f"must have shape {want}, has {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ParameterError(name, "must be finite at every node")
            object.__setattr__(self, name, readonly(v))
        object.__setattr__(self, "axes", axes)
        # The Lagrange basis of each axis: the interpolant of the identity's columns.
        object.__setattr__(self, "_basis", tuple(
            BarycentricInterpolator(a.points(), np.eye(a.nodes), wi=a.weights()) for a in axes))

    @property
    def loop(self) -> str:
        """``"output-feedback"`` with an observer's injection, else ``"state-feedback"``."""
        return "state-feedback" if self.B_y is None else "output-feedback"

    @property
    def nodes(self) -> tuple[int, ...]:
        """The nodes per axis."""
        return tuple(a.nodes for a in self.axes)

    def point(self, theta: Mapping[str, float] | Sequence[float]) -> np.ndarray:
        """``theta`` as the vector of the axes' values, checked to lie in the box.

        Parameters
        ----------
        theta : mapping or sequence
            ``{key: value}`` for every axis, or the values in the axes' order.

        Returns
        -------
        numpy.ndarray
            The values, one per axis.
        """
        if isinstance(theta, Mapping):
            unknown = set(theta) - {a.key for a in self.axes}
            if unknown:
                raise ParameterError("point", f"names keys the schedule has no axis for: "
                                     f"{sorted(unknown)}")
            missing = [a.key for a in self.axes if a.key not in theta]
            if missing:
                raise ParameterError("point", f"needs a value for {missing}")
            values = [theta[a.key] for a in self.axes]
        else:
            values = list(theta)
            if len(values) != len(self.axes):
                raise ParameterError("point", f"needs {len(self.axes)} values (one per axis "
                                     f"{[a.key for a in self.axes]}), has {len(values)}")
        out = np.empty(len(self.axes))
        for i, (a, v) in enumerate(zip(self.axes, values, strict=True)):
            v = check.real(a.key, v)
            slack = EDGE_TOLERANCE * (a.high - a.low)
            if not a.low - slack <= v <= a.high + slack:
                raise ParameterError(a.key, f"lies outside the schedule's range [{a.low:g}, "
                                     f"{a.high:g}] (no extrapolation)", v)
            out[i] = min(max(v, a.low), a.high)
        return out

    def at(self, theta: Mapping[str, float] | Sequence[float]) -> ScheduledGains:
        """The gains at ``theta`` (module docstring): one tensor contraction per axis.

        Parameters
        ----------
        theta : mapping or sequence
            The operating point (:meth:`point`).

        Returns
        -------
        ScheduledGains
        """
        x = self.point(theta)
        weights = [b(v) for b, v in zip(self._basis, x, strict=True)]

        def contract(values: np.ndarray) -> np.ndarray:
            for w in weights:  # contracts the leading axis each time
                values = np.tensordot(w, values, axes=(0, 0))
            return values

        return ScheduledGains(contract(self.F), contract(self.K),
                              None if self.B_y is None else contract(self.B_y))


__all__ = ["MAX_NODES", "MIN_NODES", "GainSchedule", "ScheduleAxis", "ScheduledGains"]
