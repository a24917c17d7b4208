"""Scenarios: a model, its initial data, design parameters and simulation settings.

``load_preset("paper")`` is the application of Sec. VI: Table I, the printed constants, the open
choices of :class:`~thermobeam.model.blade.OpenChoices` at their recommended defaults, the printed
initial data, and the design parameters (c1bar = 10 printed; the others, which the paper does
not give, documented in ``docs/choices.md``).  ``load_config(path)`` reads the same from a TOML
file, either a full description or a preset plus overrides::

    preset = "paper"
    [scenario]      # Sec. VI constants (k1, k2, Q1, Q2, kappa, q, Ad, c, omega_d)
    k1 = 0.5
    [simulation]
    nx = 64

Sections: ``blade`` (Table I, SI), ``scenario``, ``choices``, ``damping`` (structural
damping of the blade, :class:`~thermobeam.model.blade.StructuralDamping`), ``flow`` (the flow in
physical units, :class:`~thermobeam.model.flow.FlowConditions`: it sets ``[scenario]`` k1, k2, Q1,
Q2 by piston theory, docs/theory/flow.md, and cannot be given with them), ``initial``,
``design``, ``simulation``, ``model``.  An unknown section or key is an error that names it
(with the closest valid name), never silently ignored.

``[model]`` (:class:`ModelSettings`) says which plant a run simulates: the slender model the
paper designs on (``kind = "slender"``, the default: rotary inertia mu = 0), or the full
Timoshenko blade (``kind = "timoshenko"``, :mod:`thermobeam.plant.timoshenko`) with the slender
design on it (``mu``, ``root_damping``, ``u1_source``; blade scenarios only)::

    [model]
    kind = "timoshenko"
    mu = 0.343          # rotary inertia rho I, dimensionless (default: the blade's own)
    root_damping = 0.0  # K of the root damper, Phi_x(1) = u1 - K Phi_t(1)
    u1_source = "state" # the root moment u1 from the state or (output feedback) the estimate

Initial profiles may be given as expressions in ``x`` (the whitelist grammar of
:mod:`thermobeam._core.expressions`: numbers, ``x``, arithmetic, comparisons, conditionals and a
named set of numpy functions; nothing is executed), e.g. ``xi0 = "2*sin(2*pi*x)"``, or, from Python,
as callables.  For the blade, ``xi0`` and ``eta0`` are in the beam's Riemann variables (eta, not
eta_g = eta/r0).

Every value is checked when the scenario is built, before any work, and an error names the key
as the user wrote it: ``[initial] X0``, ``[design] observer_nx``, ``[blade] E``.

**Your own system.**  Instead of a preset, a ``[system]`` section describes any member of the
general class (gsz)–(gxd) by the paper's names (the fields of
:class:`~thermobeam.model.system.MixedSystem`); ``[initial]``, ``[design]`` and ``[simulation]``
work as for a preset, ``preset``, ``[blade]``, ``[scenario]`` and ``[choices]`` are refused with
it::

    [system]
    eps1 = 0.8                  # constants: eps1, eps2, kappa0, q0, q1 (required), c0, cz
    eps2 = 1.25                 #   (numbers or constant expressions such as "pi/2")
    kappa0 = 0.4
    q0 = 1.1
    q1 = 0.9
    A = [[0, 1], [1, -0.5]]     # matrices A (n x n), B (n x 1), C, p2 (1 x n), q (1 x m),
    B = [[0], [1]]              #   Ad (m x m) (required); entries numbers or constant
    C = [[1, 0.5]]              #   expressions
    p2 = [[0.7, -0.3]]
    q = [[1, 0.5]]
    Ad = [[0, "pi"], ["-pi", 0]]
    c1 = "0.8 + 0.4*x"          # c1, c2, g1, g2, mu1, mu2: number or expression in x
    D1 = ["0.2*x", -0.1]        # D1, D2 (n entries), G1, G2 (m entries): one per entry
    f22 = "0.25*exp(-(x - y))"  # f11 ... f23: number or expression in x, y

Left out: c0, cz, every coefficient function = 0.  :func:`system_from_table` builds the
MixedSystem, :func:`general_scenario` the scenario with the defaults of a general system
(:func:`general_initial`, :func:`general_design`), and :meth:`Scenario.check_design` checks
the assumptions a loop's design needs, naming ``[system]`` and ``[design]`` keys.
"""

from __future__ import annotations

import difflib
import numbers
import tomllib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from thermobeam._core import validation as check
from thermobeam._core.expressions import Expression, compile_expression
from thermobeam._core.loop import LOOPS, Loop
from thermobeam.design.kernels.observer import default_L_d_poles, default_L_x_poles
from thermobeam.errors import ConfigError, ParameterError
from thermobeam.model.blade import (
    Blade,
    BladeParameters,
    BladeScenario,
    OpenChoices,
    StructuralDamping,
)
from thermobeam.model.flow import FlowConditions, piston_coefficients, real_blade_flow
from thermobeam.model.system import (
    CONSTANT_FIELDS,
    KERNEL_FUNCTIONS,
    MATRIX_FIELDS,
    ROW_FUNCTIONS,
    SCALAR_FUNCTIONS,
    MixedSystem,
    place_gain,
)
from thermobeam.numerics.grid import GridKind
from thermobeam.numerics.simulate import METHODS
from thermobeam.plant.timoshenko import ROOTS, check_mu

#: Points on which a profile is evaluated when the scenario is built, so that an expression
#: that fails (log(x) at 0, a wrong shape) is reported before any work.
_PROBE_X = np.linspace(0.0, 1.0, 65)


def profile(name: str, spec: Any) -> Callable[[np.ndarray], np.ndarray]:
    """A vectorised real function of x from a number, an expression string or a callable.

    The expression string is whitelisted
    (:func:`thermobeam._core.expressions.compile_expression`).

    Parameters
    ----------
    name : str
        The key the profile was given as (e.g. ``[initial] xi0``), named by its errors.
    spec : float, str or callable
        A real number (a constant profile), an expression in ``x``, or a callable of x whose
        values are checked (real, finite, of the shape of x) when it is called.

    Returns
    -------
    callable
        ``f(x) -> ndarray`` of the shape of x.

    Raises
    ------
    ParameterError
        Naming ``name``, if ``spec`` is not a real number, a valid expression or a callable.
    """
    if callable(spec):
        return _CheckedProfile(name, spec)
    if isinstance(spec, str):
        return compile_expression(spec, name)
    value = check.real(name, spec)
    return lambda x: np.full(np.shape(x), value)


class _CheckedProfile:
    """A user callable of x whose values are checked: real, finite, of the shape of x."""

    def __init__(self, name: str, f: Callable):
        self.name, self._f = name, f

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        try:
            v = np.asarray(self._f(x))
        except ParameterError:
            raise
        except Exception as exc:  # the user's function failed: say which one
            raise ParameterError(self.name, f"the function raised {type(exc).__name__}: "
                                 f"{exc}") from exc
        if v.dtype.kind not in "iufb" or v.dtype.kind == "b":
            raise ParameterError(self.name, f"must return real numbers, returned dtype {v.dtype}")
        try:
            v = np.broadcast_to(v, x.shape).astype(float)
        except ValueError:
            raise ParameterError(self.name, f"must return an array of the shape of x {x.shape}, "
                                 f"returned {v.shape}") from None
        if not np.all(np.isfinite(v)):
            raise ParameterError(self.name, "must be finite on [0, 1]")
        return v


#: Largest magnitude of an initial value.  The loops are linear, so the data's scale is free,
#: but the simulations stop at a state entry of 1e150 (``blowup_threshold``) and a closed loop
#: may amplify its data by many orders first: beyond 1e100 a run would stop at t = 0 with a
#: message about the state instead of the key.
INITIAL_MAX = 1e100


def _check_initial_size(key: str, values: Any, spec: Any) -> None:
    """Refuse initial ``values`` beyond :data:`INITIAL_MAX`, naming ``key``."""
    values = np.asarray(values, dtype=float)
    if values.size and np.abs(values).max() > INITIAL_MAX:
        raise ParameterError(key, f"must have magnitude <= {INITIAL_MAX:.0e} (the simulations "
                             "stop at a state of 1e150; the loops are linear, so scale the "
                             "data down)", spec)


def _check_profile(key: str, spec: Any, *, keywords: tuple[str, ...] = ()) -> None:
    """A profile spec is a keyword of ``keywords``, a number, an expression or a callable that
    evaluates to finite reals on [0, 1] within :data:`INITIAL_MAX`."""
    if isinstance(spec, str) and spec in keywords:
        return
    if not (callable(spec) or isinstance(spec, str)):
        _check_initial_size(key, check.real(key, spec), spec)
        return
    _check_initial_size(key, profile(key, spec)(_PROBE_X), spec)


def _check_vector(key: str, spec: Any, size: int | None, *, keywords: tuple[str, ...] = ()) -> None:
    if isinstance(spec, str) and spec in keywords:
        return
    if isinstance(spec, str):
        hint = f" or one of {list(keywords)}" if keywords else ""
        raise ParameterError(key, f"must be a list of numbers{hint}", spec)
    v = check.real_array(key, spec)
    if v.ndim > 1:
        raise ParameterError(key, "must be a list of numbers (a vector)", spec)
    if size is not None and v.size != size:
        raise ParameterError(key, f"must have {size} entries, has {v.size}", spec)
    _check_initial_size(key, v, spec)


@dataclass(frozen=True)
class InitialData:
    """Initial data of plant and observer (Sec. VI).

    ``u0 = "compatible"`` is the linear profile (q d(0) + p2 X(0)) (1 - x), which satisfies both
    heat boundary conditions (the paper gives no u(x, 0); docs/theory/blade_model.md §6).
    ``d0 = "S0"`` means [S0, S0].  The observer's initial data are the plant's plus the
    ``*_hat_offset`` values (Sec. VI: d_hat(0) = d(0) + [S0, S0], X_hat(0) = X(0) + 1,
    xi_hat = xi + sin(2 pi x), ...).  These defaults are the blade's (n = 1, m = 2, S0 = 7400);
    a general system's, sized to its n and m, are :func:`general_initial` (``"S0"`` means 1
    there).
    """

    z0: float = 1.0
    X0: tuple = (2.0,)
    xi0: Any = "2*sin(2*pi*x)"
    eta0: Any = "2*sin(2*pi*x)"
    u0: Any = "compatible"
    d0: Any = "S0"
    z_hat_offset: float = 0.0
    X_hat_offset: tuple = (1.0,)
    xi_hat_offset: Any = "sin(2*pi*x)"
    eta_hat_offset: Any = "sin(2*pi*x)"
    u_hat_offset: Any = 0.0
    d_hat_offset: Any = "S0"

    def __post_init__(self) -> None:
        for name in ("z0", "z_hat_offset"):
            value = getattr(self, name)
            _check_initial_size(f"[initial] {name}", check.real(f"[initial] {name}", value),
                                value)
        for name in ("X0", "X_hat_offset"):
            _check_vector(f"[initial] {name}", getattr(self, name), None)
        for name in ("d0", "d_hat_offset"):
            _check_vector(f"[initial] {name}", getattr(self, name), None, keywords=("S0",))
        for name in ("xi0", "eta0", "xi_hat_offset", "eta_hat_offset", "u_hat_offset"):
            _check_profile(f"[initial] {name}", getattr(self, name))
        _check_profile("[initial] u0", self.u0, keywords=("compatible",))


@dataclass(frozen=True)
class DesignParameters:
    """Design parameters of Sec. III–IV.  Only ``c1bar = 10`` is printed in the paper.

    ``K_poles``: desired eig(A + B K) (pole placement; K may be given directly as ``K``);
    ``kernel_nx``, ``kernel_method``: the controller-kernel solver; ``law_route``: 'pde' or
    'exact-boundary' (thermobeam.design.control).  The blade's defaults (K at -1, c1bar = 10, kernel
    nx = 96, Chebyshev nx = 160) are the design that meets the closed-loop requirement
    (docs/control.md);
    ``L_x_poles``: eig(A - L_x C); ``L_d_poles``: eig(A_d - L_d q); ``L_z_margin``: L_z = c0 +
    margin (eq:Lz needs L_z > c0).  Conventions: U enters (gsz) with +, gamma(0) = -K.
    """

    c1bar: float = 10.0
    K: Any = None
    K_poles: tuple = (-1.0,)
    kernel_nx: int = 96
    kernel_method: str = "grid"
    law_route: str = "pde"
    L_x_poles: tuple = tuple(default_L_x_poles(1).tolist())
    L_d_poles: tuple = tuple(default_L_d_poles(2).tolist())
    L_z_margin: float = 5.0
    observer_nx: int = 24

    def __post_init__(self) -> None:
        check.real("[design] c1bar", self.c1bar, positive=True)
        if self.K is not None:
            check.real_array("[design] K", self.K)
        for name in ("K_poles", "L_x_poles", "L_d_poles"):
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not np.iterable(value):
                raise ParameterError(f"[design] {name}", "must be a list of poles", value)
            if len(value) == 0:  # X and d have at least one component each
                raise ParameterError(f"[design] {name}", "must not be empty (one pole per "
                                     "state)", value)
            if not all(isinstance(v, numbers.Number) and not isinstance(v, (bool, np.bool_))
                       for v in value):  # nested lists, strings, booleans: not poles
                raise ParameterError(f"[design] {name}", "must be a list of numbers", value)
            p = check.poles(f"[design] {name}", value, len(value))
            # eig(A + B K) (target (gstx)), eig(A - L_x C), eig(A_d - L_d q): the design's
            # exponential stability needs each in the open left half plane.
            if np.any(np.real(p) >= 0):
                raise ParameterError(f"[design] {name}", "must have negative real parts (the "
                                     "design places these eigenvalues of a loop that must "
                                     "decay)", value)
        # The kernel grid needs 4 p + 4 = 24 intervals (order-5 stencils); its cost grows like
        # nx^3 (1 s at 96 on one core), so 1024 is already hours.
        check.integer("[design] kernel_nx", self.kernel_nx, minimum=24, maximum=1024)
        check.one_of("[design] kernel_method", self.kernel_method, ("grid", "power-series"))
        check.one_of("[design] law_route", self.law_route, ("pde", "exact-boundary"))
        check.real("[design] L_z_margin", self.L_z_margin, positive=True)  # (eq:Lz): L_z > c0
        # The observer kernels' map is six (nx+1)^2 x (nx+1)^2 factors: 280 MB at 48.
        check.integer("[design] observer_nx", self.observer_nx, minimum=4, maximum=48)


@dataclass(frozen=True)
class SimulationSettings:
    """Discretisation and output cadence (the full internal history is not kept)."""

    discretisation: str = "chebyshev"
    nx: int = 160
    t_final: float = 10.0
    dt_out: float = 0.01
    method: str = "radau"

    def __post_init__(self) -> None:
        check.one_of("[simulation] discretisation", self.discretisation,
                     [k.value for k in GridKind])
        # The grids' own ranges (thermobeam.numerics.grid.make_grid).
        top = 400 if self.discretisation == GridKind.CHEBYSHEV.value else 20000
        check.integer("[simulation] nx", self.nx, minimum=4, maximum=top)
        t_final = check.real("[simulation] t_final", self.t_final, positive=True)
        dt_out = check.real("[simulation] dt_out", self.dt_out, positive=True)
        k = t_final / dt_out
        if k > 10_000_000:
            raise ParameterError("[simulation] dt_out", f"gives {k:.3g} output times for "
                                 f"t_final = {t_final:g} (at most 1e7)", self.dt_out)
        if k < 1 - 1e-9 or abs(k - round(k)) > 1e-9 * max(1.0, k):
            raise ParameterError("[simulation] dt_out", f"must divide t_final = {t_final:g} "
                                 "into whole steps", self.dt_out)
        check.one_of("[simulation] method", self.method, METHODS)


#: The plants a run can simulate: the slender model of the paper (mu = 0) and the full
#: Timoshenko blade (thermobeam.plant.timoshenko).
MODEL_KINDS = ("slender", "timoshenko")
#: Where the full plant's root moment u1 is computed from (thermobeam.robustness.full_plant uses
# it).
U1_SOURCES = ("state", "estimate")
#: The output feedback a full-plant run uses: the paper's design on the slender model, or the
#: robust digital controller of :mod:`thermobeam.digital.robust` (the real blade's).
OUTPUT_FEEDBACKS = ("slender-design", "robust-digital")


@dataclass(frozen=True)
class ModelSettings:
    """Which plant a run simulates (``[model]``), and on the full plant which output feedback.

    ``kind``: ``"slender"`` (the paper's model, mu = 0: the default, every run as before) or
    ``"timoshenko"`` (the full blade, rotary inertia kept, the slender design on it:
    :func:`thermobeam.robustness.full_plant.full_plant_loop`).  The other keys are the full model's
    and refused with ``"slender"``: ``mu`` the dimensionless rotary inertia rho I (> 0, in the
    scenario's time scale; None: the blade's own, ``Blade.mu_phys``, 0.343 for the paper's);
    ``root_damping`` K >= 0 of a root damper, Phi_x(1) = u1 - K Phi_t(1) (it removes energy for K >
    0); ``root``: the root moment's law, :data:`thermobeam.plant.timoshenko.ROOTS` (``"paper"``: the
    paper's u1 functional of the state, the default; ``"free-moment"``: u1 = 0; ``"clamped"``:
    Phi(1) = 0, a blade held in its disk slot); ``u1_source``: the paper's root moment u1 computed
    from the true state (``"state"``) or from the observer's estimate (``"estimate"``, output
    feedback only: :meth:`Scenario.check_model`); ``output_feedback``: what ``--loop
    output-feedback`` runs on the full plant, :data:`OUTPUT_FEEDBACKS` (``"slender-design"``: the
    paper's observer-based design, the default; ``"robust-digital"``: the digital controller of
    :mod:`thermobeam.digital.robust`, sampled with its own period and delays, the ``real-blade``
    preset's; ignored by the slender model, whose output feedback is the paper's).
    """

    kind: str = "slender"
    mu: float | None = None
    root_damping: float = 0.0
    u1_source: str = "state"
    root: str = "paper"
    output_feedback: str = "slender-design"

    def __post_init__(self) -> None:
        check.one_of("[model] kind", self.kind, MODEL_KINDS)
        check.one_of("[model] output_feedback", self.output_feedback, OUTPUT_FEEDBACKS)
        check.one_of("[model] root", self.root, ROOTS)
        if self.mu is not None:
            check_mu(self.mu)
        check.real("[model] root_damping", self.root_damping, nonnegative=True)
        check.one_of("[model] u1_source", self.u1_source, U1_SOURCES)
        if self.kind == "slender":
            # Keys of the full model that the slender one would silently ignore.
            # (output_feedback is a preset's choice for its full plant, kept when a campaign
            # or a config switches the kind: the slender model's output feedback is the paper's)
            given = {"mu": self.mu is not None, "root_damping": self.root_damping != 0,
                     "u1_source": self.u1_source != "state", "root": self.root != "paper"}
            for key, value in given.items():
                if value:
                    raise ParameterError(f"[model] {key}", "is a setting of the full "
                                         'model: given with kind = "slender" (the full model '
                                         'is kind = "timoshenko")', getattr(self, key))


@dataclass(frozen=True)
class Scenario:
    """A complete, reproducible run description."""

    name: str
    blade: Blade | None = None
    general: MixedSystem | None = None
    initial: InitialData = field(default_factory=InitialData)
    design: DesignParameters = field(default_factory=DesignParameters)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    model: ModelSettings = field(default_factory=ModelSettings)
    flow: FlowConditions | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ParameterError("name", "must be a string", self.name)
        if (self.blade is None) == (self.general is None):
            raise ParameterError("scenario", "needs exactly one of a blade and a general system")
        if self.model.kind != "slender" and self.blade is None:
            raise ParameterError("[model] kind", f'"{self.model.kind}" is the full Timoshenko '
                                 "blade: it exists only for a blade scenario, not for a "
                                 "[system] of your own")
        if self.flow is not None and self.blade is None:
            raise ParameterError("[flow]", "sets a blade's flow coefficients: it needs a blade "
                                 "scenario, not a [system]")
        sy = self.system
        n, m = sy.n, sy.m
        ini, d = self.initial, self.design
        try:
            # Sizes that depend on the system: each names the key the user wrote.
            for name, size, keywords in (("X0", n, ()), ("X_hat_offset", n, ()),
                                         ("d0", m, ("S0",)), ("d_hat_offset", m, ("S0",))):
                _check_vector(f"[initial] {name}", getattr(ini, name), size, keywords=keywords)
            if d.K is not None:
                check.real_array("[design] K", d.K, (1, n))
            for name, size in (("K_poles", n), ("L_x_poles", n), ("L_d_poles", m)):
                check.poles(f"[design] {name}", getattr(d, name), size)
        except ParameterError as exc:
            defaults = {f"[{section}] {f.name}": f.default
                        for section, cls in (("initial", InitialData), ("design", DesignParameters))
                        for f in fields(cls)}
            default = defaults.get(exc.parameter)
            # (type first: a user's ndarray must not be compared elementwise)
            if self.general is None or not (type(exc.value) is type(default)
                                            and exc.value == default):
                raise
            # A dataclass default, which is the blade's (n = 1, m = 2): say where sized ones are.
            raise ParameterError(exc.parameter, f"{exc.condition} (the blade's default); "
                                 "general_scenario(system) gives defaults of the system's "
                                 f"sizes n = {n}, m = {m}", exc.value) from None

    @property
    def system(self) -> MixedSystem:
        """The general-form system (gsz)–(gxd) of this scenario."""
        if self.blade is not None:
            return self.blade.mixed_system()
        if self.general is None:
            raise ParameterError("scenario", "has neither a blade nor a general system")
        return self.general

    @property
    def eta_scale(self) -> float:
        """eta = eta_scale * eta_g (r0 for the blade, 1 for a general system)."""
        return self.blade.r0 if self.blade is not None else 1.0

    def initial_values(self) -> dict[str, Any]:
        """General-form initial data: callables xi0, eta0 (= eta_g), u0 and vectors z0, X0, d0."""
        sy = self.system
        ini = self.initial
        S0 = self.blade.params.S0 if self.blade is not None else 1.0
        d0 = _vector_or_S0("[initial] d0", ini.d0, sy.m, S0)
        X0 = np.asarray(ini.X0, dtype=float).ravel()
        if X0.size != sy.n:
            raise ParameterError("[initial] X0", f"must have n = {sy.n} entries", ini.X0)
        xi = profile("[initial] xi0", ini.xi0)
        eta = profile("[initial] eta0", ini.eta0)
        scale = self.eta_scale
        if isinstance(ini.u0, str) and ini.u0 == "compatible":
            u_left = float(sy.q[0] @ d0 + sy.p2[0] @ X0)
            u = lambda x: u_left * (1.0 - np.asarray(x, dtype=float))
        else:
            u = profile("[initial] u0", ini.u0)
        return {"xi0": xi, "eta0": lambda x: eta(x) / scale, "u0": u,
                "z0": float(ini.z0), "X0": X0, "d0": d0}

    def with_overrides(self, overrides: dict[str, dict[str, Any]]) -> Scenario:
        """Apply ``{section: {key: value}}`` overrides; unknown names raise ConfigError.

        Parameters
        ----------
        overrides : dict
            ``{section: {key: value}}`` with the sections and keys of a config file
            (``blade``, ``scenario``, ``choices``, ``damping``, ``flow``, ``initial``,
            ``design``, ``simulation``, ``model``).

        Returns
        -------
        Scenario
            A new, checked scenario (this one is unchanged).

        Raises
        ------
        ConfigError
            For an unknown section or key, or a conflict ([flow] with [scenario] k1, k2, Q1,
            Q2).
        ParameterError
            For a value that is not valid, naming its key.
        """
        return _apply(self, overrides, source="overrides")

    def check_design(self, loop: str) -> None:
        """Check, before any work, the assumptions the design of ``loop`` needs; each error
        names the key the user wrote (``[design] K_poles``, ``[system] A, B``).

        ``state-feedback`` (Sec. III): a given ``[design] K`` with A + B K Hurwitz (gstx), or
        (A, B) controllable (Assumption 2) and ``K_poles`` placeable (n distinct poles in the
        open left half-plane).  ``output-feedback`` (Sec. IV) also: Assumption 1 (Ad
        diagonalisable, eigenvalues on the imaginary axis, (obd)), (A, C) and (Ad, q) observable
        (Assumption 2), ``L_x_poles`` and ``L_d_poles`` placeable; L_z = c0 + L_z_margin > c0
        (eq:Lz) holds since the margin is > 0.  ``open`` needs nothing.

        Parameters
        ----------
        loop : str
            The loop to be designed: ``"open"``, ``"state-feedback"`` or
            ``"output-feedback"``.

        Raises
        ------
        ParameterError
            Naming the key whose assumption fails (or ``loop``, if it is not a loop).
        """
        check.one_of("loop", loop, LOOPS)
        if loop == Loop.OPEN:
            return
        sy, d = self.system, self.design
        with _named_keys(self.general is not None):
            if d.K is not None:
                sy.check_gain(d.K, "[design] K")
            else:
                sy.require_controllable()
                place_gain("[design] K_poles", sy.A, sy.B, d.K_poles)
            if loop == Loop.OUTPUT_FEEDBACK:
                sy.require_assumption1()
                sy.require_observable()
                place_gain("[design] L_x_poles", sy.A.T, sy.C.T, d.L_x_poles)
                place_gain("[design] L_d_poles", sy.Ad.T, sy.q.T, d.L_d_poles)

    def check_model(self, loop: str) -> None:
        """Check, before any work, that ``[model]`` fits the ``loop`` run.

        The root moment from the estimate (``u1_source = "estimate"``) needs the observer of
        the output feedback; the slender plant cannot carry Kelvin–Voigt damping
        (:meth:`require_slender_plant`).

        Parameters
        ----------
        loop : str
            The loop to be run: ``"open"``, ``"state-feedback"`` or ``"output-feedback"``.

        Raises
        ------
        ParameterError
            Naming ``[model] u1_source`` or ``[damping] loss_factor`` (or ``loop``, if it is
            not a loop).
        """
        check.one_of("loop", loop, LOOPS)
        if self.model.kind == "slender":
            self.require_slender_plant()
        if self.model.u1_source == "estimate" and loop != Loop.OUTPUT_FEEDBACK:
            raise ParameterError("[model] u1_source", "'estimate' is the observer's estimate: "
                                 f"only with the output-feedback loop, not {loop}",
                                 self.model.u1_source)

    def require_slender_plant(self, key: str = "[model] kind") -> None:
        """Refuse to run the slender plant of a blade with Kelvin–Voigt damping.

        The slender plant would silently drop it (it makes the beam's principal part
        parabolic: only the full plant carries it).  The slender *design* model may omit it;
        a simulated plant may not.  ``key`` names what asked for the slender plant.

        Parameters
        ----------
        key : str
            What asked for the slender plant, quoted in the error.

        Raises
        ------
        ParameterError
            Naming ``[damping] loss_factor``, for a blade with ``loss_factor > 0``.
        """
        if self.blade is not None and self.blade.damping.loss_factor > 0:
            raise ParameterError("[damping] loss_factor", "is Kelvin-Voigt damping, which only "
                                 f'the full plant carries: {key} asks for the slender plant '
                                 '(its slender limit is the full plant, kind = "timoshenko", '
                                 "with a small mu; or set loss_factor = 0)",
                                 self.blade.damping.loss_factor)

    def describe(self) -> list[str]:
        """A general scenario as readable lines (``thermobeam params``): the system's constants,
        matrices and coefficient functions (expression sources), design, initial data and
        simulation settings."""
        sy = self.system
        info = sy.summary()
        lines = [f"# scenario '{self.name}': a general system (gsz)-(gxd), X in R^{sy.n}, "
                 + f"d in R^{sy.m}"]
        lines.append("## constants")
        lines += [f"  {k:8s} {_show(info[k])}" for k in CONSTANT_FIELDS]
        lines.append("## matrices")
        lines += [f"  {k:8s} {_show(info[k])}" for k in MATRIX_FIELDS]
        lines.append("## coefficient functions (numbers are constants; 0 = left out)")
        lines += [f"  {k:8s} {_show(v)}" for k, v in info["functions"].items()]
        for title, part in (("design parameters", self.design), ("initial data", self.initial),
                            ("simulation", self.simulation)):
            lines.append(f"## {title}")
            lines += [f"  {k:16s} {_show(v)}" for k, v in vars(part).items()]
        return lines


def _vector_or_S0(name: str, spec: Any, m: int, S0: float) -> np.ndarray:
    if isinstance(spec, str):
        if spec != "S0":
            raise ParameterError(name, "must be a vector or the string 'S0'", spec)
        return np.full(m, S0)
    v = np.asarray(spec, dtype=float).ravel()
    if v.size != m:
        raise ParameterError(name, f"must have m = {m} entries", spec)
    return v


@contextmanager
def _named_keys(general: bool) -> Iterator[None]:
    """Name a design-step error by the key the user wrote: the MixedSystem's checks name bare
    fields ('(A, B)', 'Ad'), which are ``[system]`` keys for a general system and ``[scenario]``
    keys for the blade (Ad, q; and Q1, whose C = 2 s Q1/(s + Q2) is the measured output of
    the tip ODE)."""
    try:
        yield
    except ParameterError as exc:
        if exc.parameter.startswith("["):
            raise
        names = exc.parameter.strip("()")
        if general:
            key = f"[system] {names}"
        elif names in ("Ad", "Ad, q"):
            key = f"[scenario] {names}"
        elif names == "A, C":  # C = 2 s Q1/(s + Q2): the tip ODE's output
            raise ParameterError("[scenario] Q1", f"{exc.condition}: the measured C X has "
                                 "C = 2 s Q1/(s + Q2), zero for Q1 = 0 (the paper's observer "
                                 "then does not see the tip displacement)", exc.value) from None
        else:
            raise
        raise ParameterError(key, exc.condition, exc.value) from None


def _show(value: Any) -> str:
    """A value for ``thermobeam params``: numbers in short form, nested lists as written in
    TOML, expression sources as they are."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, (int, float, np.floating, np.integer)):
        text = repr(float(value))  # the shortest text that reads back as the same number
        return text.removesuffix(".0")
    return str(value)


# --- your own system: the [system] section -------------------------------------------------
#: [system] keys that must be given; the others (c0, cz and every coefficient function)
#: default to 0.
SYSTEM_REQUIRED = ("eps1", "eps2", "kappa0", "q0", "q1", "A", "B", "C", "p2", "q", "Ad")
#: Every [system] key: the fields of MixedSystem by the paper's names.
SYSTEM_KEYS = (*CONSTANT_FIELDS, *MATRIX_FIELDS, *SCALAR_FUNCTIONS, *ROW_FUNCTIONS,
               *KERNEL_FUNCTIONS)


@dataclass(frozen=True)
class RowFunction:
    """A row-valued coefficient (D_i, G_i of (gseta), (gsxi)) from one number or
    :class:`~thermobeam._core.expressions.Expression` in x per entry: x -> array of shape
    ``x.shape + (k,)``.  Frozen, hashable and picklable (Expressions pickle as their text)."""

    entries: tuple

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return np.stack([np.broadcast_to(e(x) if isinstance(e, Expression) else e, x.shape)
                         for e in self.entries], axis=-1)

    @property
    def source(self) -> tuple:
        """The entries as written: expression texts and numbers."""
        return tuple(e.source if isinstance(e, Expression) else e for e in self.entries)


def _constant(key: str, value: Any) -> float:
    """A number or a constant expression (no variables, e.g. ``"pi/2"``)."""
    if isinstance(value, str):
        return float(compile_expression(value, key, variables=())())
    return check.real(key, value)


def _matrix(key: str, value: Any, depth: int = 0) -> Any:
    """Nested lists of numbers or constant expressions -> nested lists of floats (the shape is
    MixedSystem's check); each entry's error names it, e.g. ``[system] Ad[0][1]``."""
    if isinstance(value, (list, tuple)):
        if depth == 2:  # a matrix is a list of rows; deeper nesting is never meant
            raise ParameterError(key, "must be a matrix (a list of rows of numbers)", value)
        return [_matrix(f"{key}[{i}]", v, depth + 1) for i, v in enumerate(value)]
    return _constant(key, value)


def _function(key: str, value: Any, variables: tuple[str, ...]) -> float | Expression:
    """A coefficient function: a number (a constant) or an expression in ``variables``."""
    if isinstance(value, str):
        return compile_expression(value, key, variables)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(key, "must be a number or an expression in "
                             f"{', '.join(variables)} (a string)", value)
    return check.real(key, value)


def _row(key: str, value: Any, k: int, dim: str) -> np.ndarray | RowFunction:
    """A row coefficient: a list of k numbers or expressions in x (a 1 x k matrix and, for
    k = 1, a single entry are accepted)."""
    of = "X" if dim == "n" else "d"
    if isinstance(value, (list, tuple)) and len(value) == 1 and isinstance(value[0], (list, tuple)):
        value = value[0]  # written as a 1 x k matrix, like C or q
    if not isinstance(value, (list, tuple)):
        if k != 1:
            raise ParameterError(key, f"must be a list of {dim} = {k} entries (numbers or "
                                 f"expressions in x), one per component of {of}", value)
        value = [value]
    if any(isinstance(v, (list, tuple)) for v in value):
        raise ParameterError(key, f"must be one row: a list of {dim} = {k} numbers or "
                             "expressions in x, not a matrix", value)
    if len(value) != k:
        raise ParameterError(key, f"must have {dim} = {k} entries (one per component of {of}), "
                             f"has {len(value)}", value)
    parts = tuple(_function(f"{key}[{j}]", v, ("x",)) for j, v in enumerate(value))
    if all(isinstance(v, float) for v in parts):
        return np.array(parts)
    return RowFunction(parts)


@contextmanager
def _system_keys() -> Iterator[None]:
    """MixedSystem names its bare fields ('f22'); in a config they are ``[system] f22``."""
    try:
        yield
    except ParameterError as exc:
        if exc.parameter.startswith("["):
            raise
        raise ParameterError(f"[system] {exc.parameter}", exc.condition, exc.value) from None


def system_from_table(table: Any, name: str = "system") -> MixedSystem:
    """The MixedSystem of a ``[system]`` table (see the module docstring).

    Keys are the paper's names (:data:`SYSTEM_KEYS`), :data:`SYSTEM_REQUIRED` must be given.

    Constants and matrix entries: numbers or constant expressions; c_i, g_i, mu_i: numbers or
    expressions in x; D_i (n entries), G_i (m entries): lists of those; f_ij: numbers or
    expressions in x, y.  Unknown keys raise ConfigError (with the closest valid key); every
    other error is a ParameterError naming ``[system] <key>``.

    Parameters
    ----------
    table : dict
        The ``[system]`` table (``{key: value}``, as read from TOML).
    name : str
        The system's name.

    Returns
    -------
    MixedSystem
        The checked system.
    """
    if not isinstance(table, dict):
        raise ConfigError("[system] must be a table of key = value (a TOML section)")
    for key in table:
        if key not in SYSTEM_KEYS:
            raise _unknown_key("", "system", key, list(SYSTEM_KEYS))
    missing = [k for k in SYSTEM_REQUIRED if k not in table]
    if missing:
        raise ParameterError(f"[system] {missing[0]}", "is required (missing: "
                             f"{', '.join(missing)}; required: {', '.join(SYSTEM_REQUIRED)})")
    P = "[system] "
    kw: dict[str, Any] = {k: _constant(P + k, table[k]) for k in CONSTANT_FIELDS if k in table}
    kw.update({k: _matrix(P + k, table[k]) for k in MATRIX_FIELDS})
    with _system_keys():
        # Constants and matrices first: their errors come before any function's, and n, m
        # size the rows.
        base = MixedSystem(name=name, **kw)
    dims = {"n": base.n, "m": base.m}
    kw.update({k: _function(P + k, table[k], ("x",)) for k in SCALAR_FUNCTIONS if k in table})
    kw.update({k: _row(P + k, table[k], dims[dim], dim)
               for k, dim in ROW_FUNCTIONS.items() if k in table})
    kw.update({k: _function(P + k, table[k], ("x", "y")) for k in KERNEL_FUNCTIONS if k in table})
    with _system_keys():
        return MixedSystem(name=name, meta={"source": "[system]"}, **kw)


def general_initial(n: int, m: int) -> InitialData:
    """Default initial data of a general system (X in R^n, d in R^m).

    The pattern of Sec. VI with every vector entry repeated and S0 = 1:
    z0 = 1, X0 = (2, ..., 2), xi0 = eta0 = 2 sin(2 pi x), u0 the compatible linear profile
    (q d0 + p2 X0)(1 - x), d0 = (1, ..., 1); observer: X_hat(0) = X0 + 1, d_hat(0) = d0 + 1,
    xi_hat = xi + sin(2 pi x), eta_hat = eta + sin(2 pi x), z_hat = z, u_hat = u.  (For
    n = 1, m = 2 this is the blade's InitialData() with S0 = 1.)

    Parameters
    ----------
    n : int
        The dimension of X.
    m : int
        The dimension of d.

    Returns
    -------
    InitialData
        The default initial data of those sizes.
    """
    return InitialData(X0=(2.0,) * n, X_hat_offset=(1.0,) * n, d0=(1.0,) * m,
                       d_hat_offset=(1.0,) * m)


def general_design(n: int, m: int) -> DesignParameters:
    """Default design of a general system.

    K_poles = (-1, -2, ..., -n), L_x_poles = (-5, -6, ..., -(n + 4)) and
    L_d_poles = (-2, -3, ..., -(m + 1)) (those of
    :func:`~thermobeam.design.kernels.observer.design_observer`); c1bar = 10, kernel_nx = 96,
    observer_nx = 24, L_z_margin = 5 as :class:`DesignParameters`.  (For n = 1, m = 2 this is
    DesignParameters() itself, the blade's design.)

    Parameters
    ----------
    n : int
        The dimension of X.
    m : int
        The dimension of d.

    Returns
    -------
    DesignParameters
        The default design parameters of those sizes.
    """
    return DesignParameters(K_poles=tuple(-1.0 - k for k in range(n)),
                            L_x_poles=tuple(default_L_x_poles(n).tolist()),
                            L_d_poles=tuple(default_L_d_poles(m).tolist()))


def general_scenario(system: MixedSystem, name: str | None = None,
                     **overrides: dict[str, Any]) -> Scenario:
    """A scenario of any member of the class.

    ``system`` with the defaults of a general system (:func:`general_initial`,
    :func:`general_design`, :class:`SimulationSettings`) and optional section overrides,
    e.g. ``general_scenario(mine, simulation={"nx": 24})``.

    Parameters
    ----------
    system : MixedSystem
        The system (gsz)–(gxd).
    name : str, optional
        The scenario's name; default the system's.
    **overrides
        ``section={key: value}`` as in a config file's sections (:meth:`Scenario.with_overrides`).

    Returns
    -------
    Scenario
        The checked scenario.
    """
    if not isinstance(system, MixedSystem):
        raise ParameterError("system", "must be a MixedSystem", type(system).__name__)
    scenario = Scenario(name=name or system.name, general=system,
                        initial=general_initial(system.n, system.m),
                        design=general_design(system.n, system.m))
    return _apply(scenario, overrides, source="general_scenario") if overrides else scenario


def paper_scenario() -> Scenario:
    """Sec. VI: the paper's blade, initial data and c1bar = 10, recommended open choices."""
    return Scenario(name="paper", blade=Blade())


#: The real blade's material loss factor: the lower end of Ti-6Al-4V's (below 1e-4 aged, above
#: 1e-3 solution-treated and quenched; docs/choices.md, "real-blade"), the conservative end.
REAL_BLADE_LOSS_FACTOR = 1e-4


#: The real blade's run length: 100 time units (34 ms), two time constants of its robust
#: controller's slowest closed-loop mode (docs/real_blade.md §4); the paper's 10 would show
#: little of the decay.
REAL_BLADE_T_FINAL = 100.0


def real_blade_scenario() -> Scenario:
    """The paper's blade as a real one (docs/real_blade.md, every number's source in
    docs/choices.md): the full Timoshenko plant at the blade's own rotary inertia (mu = rho I,
    0.343), the flow of a fan tip at take-off by piston theory (:func:`thermobeam.model.flow.
    real_blade_flow`), the material loss factor :data:`REAL_BLADE_LOSS_FACTOR` (Kelvin–Voigt,
    at omega0), no disk damping (c = 0: the paper's c = 5 is an anti-damping chosen to make
    the scenario hard); Table I, the heat model and the initial data as in ``paper``."""
    flow = real_blade_flow()
    blade = Blade(scenario=BladeScenario(c=0.0),
                  damping=StructuralDamping(loss_factor=REAL_BLADE_LOSS_FACTOR))
    blade = blade.with_(**piston_coefficients(flow, blade).as_scenario())
    return Scenario(name="real-blade", blade=blade, flow=flow,
                    model=ModelSettings(kind="timoshenko", output_feedback="robust-digital"),
                    simulation=SimulationSettings(t_final=REAL_BLADE_T_FINAL))


PRESETS: dict[str, Callable[[], Scenario]] = {"paper": paper_scenario,
                                              "real-blade": real_blade_scenario}


def load_preset(name: str, **overrides: dict[str, Any]) -> Scenario:
    """A preset scenario by name, with optional section overrides, e.g.
    ``load_preset("paper", simulation={"nx": 64}, scenario={"k1": 0.5})``.

    Parameters
    ----------
    name
        The preset: ``"paper"`` (the blade of Sec. VI) or ``"real-blade"`` (the full blade with
        its flow, damping and actuators, docs/real_blade.md).
    **overrides
        ``section={key: value}`` as in a config file's sections (docs/usage.md).

    Returns
    -------
    Scenario
        The checked scenario.
    """
    if name not in PRESETS:
        hint = difflib.get_close_matches(name, PRESETS, n=1)
        raise ConfigError(f"unknown preset '{name}'"
                          + (f" (did you mean '{hint[0]}'?)" if hint else "")
                          + f"; available: {sorted(PRESETS)}")
    scenario = PRESETS[name]()
    return _apply(scenario, overrides, source="load_preset") if overrides else scenario


#: The [scenario] keys that [flow] sets (piston theory): given together they conflict.
FLOW_KEYS = ("k1", "k2", "Q1", "Q2")

_SECTIONS = {
    "blade": BladeParameters, "scenario": BladeScenario, "choices": OpenChoices,
    "damping": StructuralDamping, "flow": FlowConditions,
    "initial": InitialData, "design": DesignParameters, "simulation": SimulationSettings,
    "model": ModelSettings,
}


def _unknown_key(prefix: str, section: str, key: str, valid: list[str]) -> ConfigError:
    """The error for a key that ``[section]`` does not have, with the closest valid keys."""
    hint = difflib.get_close_matches(key, valid, n=3, cutoff=0.5)
    return ConfigError(f"{prefix}unknown key '{key}' in [{section}]"
                       + (" (did you mean " + " or ".join(f"'{h}'" for h in hint) + "?)"
                          if hint else "")
                       + f"; valid keys: {valid}")


def _apply(scenario: Scenario, overrides: dict[str, Any], source: str) -> Scenario:
    groups: dict[str, dict[str, Any]] = {}
    for section, values in overrides.items():
        if section not in _SECTIONS:
            hint = difflib.get_close_matches(section, _SECTIONS, n=1)
            raise ConfigError(f"{source}: unknown section [{section}]"
                              + (f" (did you mean [{hint[0]}]?)" if hint else "")
                              + f"; valid sections: {sorted(_SECTIONS)}")
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: section [{section}] must be a table of key = value")
        valid = [f.name for f in fields(_SECTIONS[section])]
        for key in values:
            if key not in valid:
                raise _unknown_key(f"{source}: ", section, key, valid)
        groups[section] = {k: _freeze(v) for k, v in values.items()}
    flow_table = groups.pop("flow", None)
    flow = scenario.flow
    explicit = sorted(set(groups.get("scenario", {})) & set(FLOW_KEYS))
    if flow_table is not None and explicit:
        raise ConfigError(f"{source}: [flow] sets {', '.join(FLOW_KEYS)} by piston theory; "
                          f"[scenario] {', '.join(explicit)} cannot be given with it")
    if explicit:
        flow = None  # the coefficients are the user's now, not the flow's
    blade_groups = {k: groups.pop(k) for k in ("blade", "scenario", "choices", "damping")
                    if k in groups}
    blade = scenario.blade
    if flow_table is not None:
        if blade is None:
            raise ConfigError(f"{source}: section [flow] needs a blade scenario")
        try:
            flow = (replace(flow, **flow_table) if flow is not None
                    else FlowConditions(**flow_table))
        except TypeError as exc:
            raise ConfigError(f"{source}: [flow] {exc} (mach, density, speed_of_sound, chord "
                              "and stagger are required)") from None
    if blade_groups:
        if blade is None:
            raise ConfigError(f"{source}: sections {sorted(blade_groups)} need a blade scenario")
        try:
            blade = Blade(replace(blade.params, **blade_groups.get("blade", {})),
                          replace(blade.scenario, **blade_groups.get("scenario", {})),
                          replace(blade.choices, **blade_groups.get("choices", {})),
                          replace(blade.damping, **blade_groups.get("damping", {})))
        except TypeError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    if flow is not None and (flow_table is not None or blade_groups):
        blade = blade.with_(**piston_coefficients(flow, blade).as_scenario())
    try:
        return replace(
            scenario,
            blade=blade,
            flow=flow,
            initial=replace(scenario.initial, **groups.get("initial", {})),
            design=replace(scenario.design, **groups.get("design", {})),
            simulation=replace(scenario.simulation, **groups.get("simulation", {})),
            model=replace(scenario.model, **groups.get("model", {})),
        )
    except TypeError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def _freeze(v: Any) -> Any:
    """TOML arrays -> tuples (scenario dataclasses are frozen and hashable)."""
    if isinstance(v, list):
        return tuple(_freeze(e) for e in v)
    return v


def read_text_file(path: Path, what: str) -> str:
    """The text of a file the user named (a config file, a campaign spec), UTF-8.

    Every way it cannot be read is a :class:`ConfigError` naming ``what`` and the path.

    Parameters
    ----------
    path : Path
        The file.
    what : str
        What the file is (e.g. ``"config file"``), for the error message.

    Returns
    -------
    str
        The file's text.

    Raises
    ------
    ConfigError
        If the file does not exist, is a directory, is not readable or is not UTF-8 text.
    """
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{what} '{path}' does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"{what} '{path}' is a directory, not a TOML file") from None
    except PermissionError:
        raise ConfigError(f"{what} '{path}' is not readable (permission denied)") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{what} '{path}' is not text (binary or not UTF-8)") from None
    except OSError as exc:
        raise ConfigError(f"{what} '{path}' cannot be read: {exc.strerror or exc}") from None


def load_config(path: str | Path) -> Scenario:
    """Read a scenario from a TOML file (``preset = "..."`` plus sections, see module doc).

    Parameters
    ----------
    path
        The config file (docs/usage.md); nothing in it is executed.

    Returns
    -------
    Scenario
        The checked scenario; an error names the key as written in the file.
    """
    path = Path(path)
    text = read_text_file(path, "config file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file '{path}' is not valid TOML: {exc}") from None
    return scenario_from_document(data, str(path), path.stem)


def scenario_from_document(data: dict[str, Any], source: str, default_name: str) -> Scenario:
    """The scenario of a config document already read.

    TOML data: ``preset``, ``name``, ``[system]`` and sections; ``source`` naming it in errors
    and ``default_name`` the name of a ``[system]`` left unnamed (:func:`load_config` uses the
    file's path and stem; a campaign spec's ``[base]`` table its own).

    Parameters
    ----------
    data : dict
        The document: optional ``preset`` and ``name`` strings, an optional ``[system]``
        table and section tables.
    source : str
        What the document is (a path, a table's name), prefixed to error messages.
    default_name : str
        The name of a ``[system]`` scenario when ``name`` is not given.

    Returns
    -------
    Scenario
        The checked scenario (the ``paper`` preset when neither ``preset`` nor ``[system]``
        is given).

    Raises
    ------
    ConfigError
        For an unknown or misplaced key or section, or conflicting ones.
    """
    data = dict(data)
    preset = data.pop("preset", None)
    name = data.pop("name", None)
    table = data.pop("system", None)
    if preset is not None and not isinstance(preset, str):
        raise ConfigError(f"{source}: 'preset' must be a string (the name of a preset), "
                          f"got {type(preset).__name__}")
    if name is not None and not isinstance(name, str):
        raise ConfigError(f"{source}: 'name' must be a string, got {type(name).__name__}")
    for key, value in data.items():
        if not isinstance(value, dict):
            hint = difflib.get_close_matches(key, ["preset", "name", "system", *_SECTIONS], n=1)
            raise ConfigError(f"{source}: unknown top-level key '{key}'"
                              + (f" (did you mean '{hint[0]}'?)" if hint else "")
                              + "; top-level keys are 'preset', 'name' and the sections "
                              f"{sorted(['system', *_SECTIONS])}")
    if table is None:
        scenario = load_preset(preset if preset is not None else "paper")
        scenario = _apply(scenario, data, source=source)
        return replace(scenario, name=name) if name else scenario
    # Your own system: no preset, and none of the blade's sections.
    if preset is not None:
        raise ConfigError(f"{source}: 'preset' and [system] exclude each other ([system] "
                          "describes the whole system; leave 'preset' out)")
    blade_sections = [f"[{k}]" for k in ("blade", "scenario", "choices", "damping")
                      if k in data]
    if blade_sections:
        raise ConfigError(f"{source}: {', '.join(blade_sections)} "
                          + ("describes" if len(blade_sections) == 1 else "describe")
                          + " the blade and cannot be combined with [system] (give the "
                          "system's coefficients in [system] instead)")
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: 'system' must be a section [system] of key = value")
    name = name or default_name
    return _apply(general_scenario(system_from_table(table, name), name), data,
                  source=source)
