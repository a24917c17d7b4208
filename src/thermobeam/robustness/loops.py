"""A designed loop as one linear system, and what an implementation does to it.

A :class:`LinearLoop` is a plant ``S' = A_p S + B_p U_a`` with measurements ``y = C_p S`` and a
controller designed on the model ``(A, B, C)``: either state feedback on the true state,
``U = F S``, or an observer ``S_hat' = A S_hat + B U + L (y - C S_hat)`` with ``U = F S_hat``
(the observer of Sec. IV: ``L`` is ``B_y`` of :class:`~thermobeam.design.observer.ObserverDynamics`,
``A_o = A - L C``; an LQG baseline has the same form).  Sign convention: ``U`` enters with +,
``A + B F`` Hurwitz.  A :class:`~thermobeam.runs.run.LoopDesign` gives one
(:meth:`LinearLoop.from_design`); the simulated plant may differ from the design model
(parameter mismatch, :meth:`LinearLoop.with_plant`), or even have another state
(:meth:`LinearLoop.on_plant`: a :class:`SimulatedPlant` ``P' = A_p P + B_p U_a``, ``y = C_p P``
whose design-model state is ``S = Pi P``, e.g. the full Timoshenko blade under the slender
design, :mod:`thermobeam.plant.timoshenko`); the command may pass a first-order low-pass filter
(``filter_bandwidth``, a robustified law).

**Error coordinates.**  The loop is written in ``z = [S; e; f]`` with ``e = S_hat - S`` (and
``f`` the filter state), never in ``(S, S_hat)``: the heat rows of the blade's ``A`` reach
7e12, and ``S_hat - S`` formed from two such states loses every digit of ``e``
(docs/observer.md).  With ``y_u`` the measurement the observer uses and ``U_c`` the command it
issues (which it knows), ``U_a`` the input the plant receives:

    e' = A_o e + (A - A_p) S + L (y_u - C S) + B U_c - B_p U_a,

and the terms that vanish for the ideal, nominal loop are formed as differences
(``(C_p - C) S``, ``(B - B_p) U_c``), so that they are exactly zero there.  On a plant with
its own state ``P`` (``S = Pi P``, ``e = S_hat - Pi P``) the same equation reads
``e' = A_o e + (A Pi - Pi A_p) P + L (y_u - C Pi P) + B U_c - Pi B_p U_a - Pi G_e e``, where
``G_e e`` is what the plant receives from the estimate besides ``U`` (``from_error``: the
root moment u1 computed by the observer).

**Implementation** (:class:`Implementation`): the command held for a period ``h`` (zero-order
hold, ``control_period``), the measurements sampled and held (``measurement_period``; both
together: one clock, equal periods), an input delay ``U_a(t) = U_c(t - tau_u)`` and a
measurement delay ``y_u(t) = y(t - tau_y)`` (each channel).  A delay is a transport equation
``w_t = -w_s / tau`` on ``s in [0, 1]`` with ``w(0, t)`` the delayed signal's present value
and ``w(1, t)`` its value ``tau`` ago, discretised by Chebyshev collocation on ``delay_nodes``
intervals (the infinitesimal-generator discretisation of the delay; its eigenvalues converge
spectrally in ``delay_nodes`` for ``|lambda| tau`` below about ``delay_nodes``).

What the loop gives: :meth:`LinearLoop.generator` (the continuous loop, delays included, as a
matrix on the d-off states), :meth:`LinearLoop.one_period_map` (the sampled-data loop over one
period), :meth:`LinearLoop.rate` (the exponential rate: the rightmost real part, refined, or
``log(spectral radius) / h``) and :func:`simulate_loop` (time stepping that does not use the
delay discretisation: the delayed signal is read from the stored history).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from thermobeam._core.validation import integer, one_of, real
from thermobeam.design.observer import MEASUREMENTS, measurement_map
from thermobeam.errors import ParameterError, SimulationBlowUp
from thermobeam.numerics.exponential import block_exponential, pade_degree_and_scaling, square
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.spectra import refine_eigenvalue, rightmost_eigenvalues
from thermobeam.runs.metrics import fitted_rate

if TYPE_CHECKING:
    from thermobeam.runs.run import LoopDesign

#: An implementation's noise set aside: the loop's structure and rate do not depend on it.
_NOISELESS = {"noise_std": 0.0, "noise_seed": 0}
#: Delay-line intervals used unless a loop asks for more.
DEFAULT_DELAY_NODES = 24
#: What the observer is fed as input: the command it issues, or the input the plant receives
#: (a measured actuator torque: delays and limits of the actuator then reach the observer).
OBSERVER_INPUTS = ("command", "applied")
#: How sampled measurements feed the observer between samples: held (zero-order), or as the
#: held innovation with the observer's own prediction, y_k + C (S_hat(t) - S_hat(t_k)).
MEASUREMENT_HOLDS = ("zero-order", "predictor")


@dataclass(frozen=True)
class Implementation:
    """How the designed law is implemented: sampling and hold, delays (time units of the
    scenario), and noise on the sampled measurements.  ``None`` periods, zero delays and no
    noise are the ideal continuous loop.

    ``measurement_period`` alone (no ``control_period``): the observer's measurements are
    sampled and held with that period while the command stays continuous (the law applied to
    the observer's state at every instant).

    ``noise_std``: the standard deviation of white Gaussian noise added to each sample of the
    measurements (one value, or one per signal in the order of
    :data:`thermobeam.design.observer.MEASUREMENTS`; needs ``measurement_period``): sample k
    gets ``noise_std * rng.standard_normal(3)``, the k-th draw of
    ``rng = numpy.random.default_rng(noise_seed)``, restarted at every simulation (a run is
    reproducible).  The noise enters :func:`simulate_loop` only: the rate and the margins are
    of the noise-free loop (the noise is an input, not a change of the loop).
    """

    control_period: float | None = None
    measurement_period: float | None = None
    input_delay: float = 0.0
    measurement_delay: float = 0.0
    delay_nodes: int = DEFAULT_DELAY_NODES
    noise_std: float | tuple[float, ...] = 0.0
    noise_seed: int = 0

    def __post_init__(self) -> None:
        self._check_noise()
        for name in ("control_period", "measurement_period"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, real(name, v, positive=True))
        for name in ("input_delay", "measurement_delay"):
            object.__setattr__(self, name, real(name, getattr(self, name), nonnegative=True))
        object.__setattr__(self, "delay_nodes",
                           integer("delay_nodes", self.delay_nodes, minimum=4, maximum=400))
        h = (self.control_period, self.measurement_period)
        if self.sampled and (self.input_delay > 0 or self.measurement_delay > 0):
            raise ParameterError("input_delay" if self.input_delay > 0 else
                                 "measurement_delay", "a delay together with sampling is not "
                                 "modelled: give one perturbation at a time")
        if None not in h and h[0] != h[1]:
            raise ParameterError("measurement_period", "a digital controller has one clock: "
                                 f"must equal control_period = {h[0]:.6g}", h[1])

    def _check_noise(self) -> None:
        try:
            std = np.atleast_1d(np.asarray(self.noise_std, dtype=float)).ravel()
        except (TypeError, ValueError):
            raise ParameterError("noise_std", "must be numbers", self.noise_std) from None
        if std.size not in (1, len(MEASUREMENTS)) or not np.all(np.isfinite(std) & (std >= 0)):
            raise ParameterError("noise_std", f"must be one or {len(MEASUREMENTS)} finite values "
                                 f">= 0 (one per signal {MEASUREMENTS})", self.noise_std)
        integer("noise_seed", self.noise_seed, minimum=0)
        if not np.any(std):  # no noise: the ideal measurement, equal to the default
            object.__setattr__(self, "noise_std", 0.0)
            return
        if self.measurement_period is None:
            raise ParameterError("noise_std", "is noise on the sampled measurements: needs "
                                 "measurement_period (an observer's samples)", self.noise_std)
        object.__setattr__(self, "noise_std", tuple(float(v) for v in std) if std.size > 1
                           else float(std[0]))

    @property
    def noise(self) -> np.ndarray | None:
        """The noise's standard deviation per measured signal (None: no noise)."""
        if not np.any(self.noise_std):
            return None
        return np.broadcast_to(np.asarray(self.noise_std, dtype=float),
                               (len(MEASUREMENTS),)).copy()

    @property
    def period(self) -> float | None:
        """The sampling period (None: continuous)."""
        return self.control_period or self.measurement_period

    @property
    def sampled(self) -> bool:
        return self.period is not None


@dataclass(frozen=True, eq=False)
class SimulatedPlant:
    """The plant a loop runs on: ``P' = A P + B U_a + from_error e``, ``y = C P``.

    ``projection`` ``Pi`` (design size x plant size) gives the design model's state
    ``S = Pi P`` (None: the plant has the design model's state, ``Pi = I``); ``keep`` the
    plant states of the d-off subspace (None: the loop's); ``from_error`` (plant size x design
    size) what the plant receives from the observer's estimate error besides U (None: nothing).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    projection: np.ndarray | None = None
    keep: np.ndarray | None = None
    from_error: np.ndarray | None = None

    @property
    def size(self) -> int:
        return self.A.shape[0]


@dataclass(frozen=True)
class _PlantTerms:
    """The plant's matrices as the loop assembly uses them (module docstring): ``n_p``, the
    law and measurement map over P (``FS = F Pi``, ``CS = C Pi``), the defects ``dA = A Pi -
    Pi A_p``, ``dB = B - Pi B_p``, ``dC = C_p - C Pi``, ``PB = Pi B_p``, ``G_e``, ``keep``."""

    A_p: np.ndarray
    B_p: np.ndarray
    C_p: np.ndarray
    n_p: int
    FS: np.ndarray
    CS: np.ndarray
    dA: np.ndarray | None
    dB: np.ndarray
    dC: np.ndarray
    PB: np.ndarray
    G_e: np.ndarray | None
    PG_e: np.ndarray | None
    keep: np.ndarray


@dataclass(frozen=True, eq=False)
class LinearLoop:
    """A plant and a linear controller designed on a model of it (module docstring).

    ``A``, ``B``, ``C``: the design model (size x size, size x 1, ny x size); ``F`` (1 x size)
    the law; ``L`` (size x ny) and ``A_o = A - L C`` the observer (None: state feedback on the
    true state); ``keep`` the plant states of the d-off subspace (the exosystem d is
    autonomous, so d = 0 is invariant); ``plant`` the simulated plant
    (:class:`SimulatedPlant`; default: the model); ``filter_bandwidth`` omega_f of
    ``U_c' = omega_f (F S_hat - U_c)``
    (None: no filter); ``observer_input`` (:data:`OBSERVER_INPUTS`) and
    ``measurement_hold`` (:data:`MEASUREMENT_HOLDS`) how the observer is fed; ``name`` for
    reports.
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    F: np.ndarray
    keep: np.ndarray
    L: np.ndarray | None = None
    A_o: np.ndarray | None = None
    plant: SimulatedPlant | None = None
    filter_bandwidth: float | None = None
    observer_input: str = "command"
    measurement_hold: str = "zero-order"
    _cache: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        n = self.A.shape[0]
        if self.A.shape != (n, n) or self.B.shape != (n, 1) or self.C.shape[1] != n \
                or self.F.shape != (1, n):
            raise ParameterError("loop", f"inconsistent shapes A {self.A.shape}, B "
                                 f"{self.B.shape}, C {self.C.shape}, F {self.F.shape}")
        if (self.L is None) != (self.A_o is None):
            raise ParameterError("loop", "an observer needs both L and A_o")
        if self.L is not None and self.L.shape != (n, self.C.shape[0]):
            raise ParameterError("L", f"must have shape {(n, self.C.shape[0])}")
        one_of("observer_input", self.observer_input, OBSERVER_INPUTS)
        one_of("measurement_hold", self.measurement_hold, MEASUREMENT_HOLDS)
        if self.filter_bandwidth is not None:
            object.__setattr__(self, "filter_bandwidth",
                               real("filter_bandwidth", self.filter_bandwidth, positive=True))

    # --- construction ----------------------------------------------------------------------
    @classmethod
    def from_design(cls, design: LoopDesign, *, name: str | None = None,
                    filter_bandwidth: float | None = None) -> LinearLoop:
        """The loop of a state- or output-feedback :class:`~thermobeam.runs.run.LoopDesign`.

        Parameters
        ----------
        design : LoopDesign
            The design: its plant is the model (``A``, ``B``, the measurement map ``C``), its
            controller's ``F`` the law and, for output feedback, its observer dynamics ``L``
            (``B_y``) and ``A_o``; the open loop (no controller) is refused.
        name : str, optional
            The loop's name in reports (default: the design's loop).
        filter_bandwidth : float, optional
            omega_f of the command's low-pass filter (None: no filter).

        Returns
        -------
        LinearLoop
            On the design model itself (no :class:`SimulatedPlant`), ``keep`` the design's
            d-off plant states.
        """
        if design.controller is None:
            raise ParameterError("design", f"the {design.loop} loop has no controller")
        p = design.plant
        C = measurement_map(p)
        L = A_o = None
        if design.observer_dynamics is not None:
            L, A_o = design.observer_dynamics.B_y, design.observer_dynamics.A_o
        return cls(name or design.loop, p.A, p.B, C, np.asarray(design.controller.F), design.keep
                   [design.keep < p.layout.size], L=L, A_o=A_o,
                   filter_bandwidth=filter_bandwidth)

    def with_plant(self, A_p: np.ndarray, B_p: np.ndarray, C_p: np.ndarray | None = None
                   ) -> LinearLoop:
        """The same controller on another plant (same state layout): parameter mismatch.

        Parameters
        ----------
        A_p : numpy.ndarray
            The plant's matrix, of the design model's shape (size x size).
        B_p : numpy.ndarray
            Its input column (size x 1).
        C_p : numpy.ndarray, optional
            Its measurement map (ny x size); default the design model's ``C``.

        Returns
        -------
        LinearLoop
        """
        C_p = self.C if C_p is None else C_p
        if A_p.shape != self.A.shape or B_p.shape != self.B.shape or C_p.shape != self.C.shape:
            raise ParameterError("plant", "must have the design model's shapes")
        return replace(self, plant=SimulatedPlant(A_p, B_p, C_p))

    def on_plant(self, plant: SimulatedPlant) -> LinearLoop:
        """The same controller on a plant with its own state (``S = Pi P``).

        Parameters
        ----------
        plant : SimulatedPlant
            The plant; its ``B``, ``C`` and ``projection`` must fit the design model's states
            and measurements, and a ``from_error`` needs an observer (ParameterError).

        Returns
        -------
        LinearLoop
        """
        n, n_p, ny = self.size, plant.size, self.C.shape[0]
        Pi = np.eye(n) if plant.projection is None else plant.projection
        if plant.B.shape != (n_p, 1) or plant.C.shape != (ny, n_p) or Pi.shape != (n, n_p):
            raise ParameterError("plant", f"inconsistent shapes A {plant.A.shape}, B "
                                 f"{plant.B.shape}, C {plant.C.shape}, projection {Pi.shape} "
                                 f"(design model: {n} states, {ny} measurements)")
        if plant.from_error is not None and (not self.has_observer
                                             or plant.from_error.shape != (n_p, n)):
            raise ParameterError("from_error", f"needs an observer and shape {(n_p, n)}")
        return replace(self, plant=plant)

    def _plant_terms(self) -> _PlantTerms:
        """The plant's matrices for the assembly (cached)."""
        if "terms" in self._cache:
            return self._cache["terms"]
        A, B, C, F = self.A, self.B, self.C, self.F
        p = self.plant
        if p is None:
            z = np.zeros_like(B)
            terms = _PlantTerms(A, B, C, self.size, F, C, None, z, np.zeros_like(C), B, None,
                                None, np.asarray(self.keep, dtype=int))
        else:
            Pi = p.projection
            if Pi is None:
                dA, PB, CS, FS = A - p.A, p.B, C, F
            else:
                dA, PB, CS, FS = A @ Pi - Pi @ p.A, Pi @ p.B, C @ Pi, F @ Pi
            G_e = p.from_error
            PG_e = None if G_e is None else (G_e if Pi is None else Pi @ G_e)
            keep = np.asarray(self.keep if p.keep is None else p.keep, dtype=int)
            terms = _PlantTerms(p.A, p.B, p.C, p.size, FS, CS, dA, B - PB, p.C - CS, PB,
                                G_e, PG_e, keep)
        self._cache["terms"] = terms
        return terms

    def with_filter(self, bandwidth: float | None) -> LinearLoop:
        """The same loop with the command passed through a first-order low-pass filter.

        Parameters
        ----------
        bandwidth : float or None
            omega_f of ``U_c' = omega_f (F S_hat - U_c)`` (> 0); None: no filter.

        Returns
        -------
        LinearLoop
        """
        return replace(self, filter_bandwidth=bandwidth)

    def with_options(self, **options) -> LinearLoop:
        """The same loop with ``observer_input``, ``measurement_hold`` or ``filter_bandwidth``
        changed (robustified implementations of the same design)."""
        return replace(self, **options)

    @property
    def size(self) -> int:
        return self.A.shape[0]

    @property
    def has_observer(self) -> bool:
        return self.L is not None

    @property
    def nominal(self) -> bool:
        return self.plant is None

    # --- the augmented system --------------------------------------------------------------
    def system(self, impl: Implementation = Implementation()) -> LoopSystem:
        """The loop under ``impl`` as ``z' = M z + G w`` with ``w = W z(t_k)`` the held signals
        (none for a continuous loop) and ``keep`` the d-off states of ``z``.

        Parameters
        ----------
        impl : Implementation
            The implementation (default: the ideal continuous loop).  A period enters only
            as which signals are held (its value is the one-period map's); the delays and
            ``delay_nodes`` enter as the transport lines.

        Returns
        -------
        LoopSystem
        """
        # One system per structure: the period enters only the one-period map, so a search
        # over periods does not keep a copy of M per period.
        key = ("system", _structure(impl))
        if key not in self._cache:
            self._cache[key] = _assemble(self, impl)
        return self._cache[key]

    def generator(self, impl: Implementation = Implementation()) -> np.ndarray:
        """The continuous loop's matrix on the d-off states (delays as transport lines).

        Parameters
        ----------
        impl : Implementation
            A continuous implementation, its delays if any (default: the ideal loop); a
            sampled one is refused (ParameterError: it has a one-period map).

        Returns
        -------
        numpy.ndarray
        """
        if impl.sampled:
            raise ParameterError("impl", "a sampled loop has a one-period map, not a generator")
        s = self.system(impl)
        return s.M[np.ix_(s.keep, s.keep)]

    def schur(self, order: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """The complex Schur form ``(T, Z)``, ``M = Z T Z^H``, of the ideal loop's generator
        on its d-off states (computed once per loop and order: the delay margins of every
        channel evaluate their loop transfer from it).

        Parameters
        ----------
        order : int, default 0
            0: the factorisation of ``M`` itself; k >= 1: of ``M`` with its states in the
            permutation of seed k, ``Z``'s rows put back in the states' order (the same
            ``M = Z T Z^H``, rounded differently).

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            ``T`` upper triangular and ``Z`` unitary, complex, with ``M = Z T Z^H``.
        """
        order = integer("order", order, minimum=0)
        key = ("schur", order)
        if key not in self._cache:
            M = self.generator().astype(complex)
            if order == 0:
                self._cache[key] = scipy.linalg.schur(M, output="complex")
            else:
                p = np.random.default_rng(order).permutation(M.shape[0])
                T, Zp = scipy.linalg.schur(M[np.ix_(p, p)], output="complex")
                Z = np.empty_like(Zp)
                Z[p] = Zp  # M[p][:, p] = Zp T Zp^H, so M = Z T Z^H
                self._cache[key] = (T, Z)
        return self._cache[key]

    def one_period_map(self, impl: Implementation) -> np.ndarray:
        """The sampled-data loop over one period h on the d-off states:
        ``z(t_k + h) = Phi_h z(t_k)`` with ``Phi_h = e^{M h} + (int_0^h e^{M s} ds) G W``
        (exact zero-order hold), formed as ``I + h W_h`` (:meth:`_sampled_generator`).

        Parameters
        ----------
        impl : Implementation
            A sampled implementation (a ``control_period`` or a ``measurement_period``; else
            ParameterError); its period is h.

        Returns
        -------
        numpy.ndarray
            ``Phi_h`` on the d-off states.
        """
        W, scale = self._sampled_generator(impl)
        return np.eye(W.shape[0]) + impl.period * (scale[:, None] * W / scale[None, :])

    def _autonomous_error(self, impl: Implementation) -> tuple[np.ndarray, float] | None:
        """Where the observer error e evolves on its own under ``impl``: the other states of
        ``z`` and the rate of e (the refined rightmost real part of its block of ``M``, on
        e's kept states: all of them, the estimate's error of d included); None where it does
        not.

        e is autonomous when no other state enters its rows of ``M`` and no held signal its
        rows of ``G`` (checked on the assembled system, entry by entry: the command held
        alone, the measurements continuous, on the design plant).  The one-period map is
        then block triangular, ``Phi_h = [[Phi_11, *], [0, e^{M_ee h}]]``: its spectrum is
        that of ``Phi_11``, the sampled loop without e, and ``e^{h eig(M_ee)}``.
        """
        key = ("autonomous error", _structure(impl))
        if key not in self._cache:
            s = self.system(impl)
            e = np.zeros(s.M.shape[0], dtype=bool)
            e[s.blocks["e"]] = True
            split = None
            if e.any() and not np.any(s.M[np.ix_(e, ~e)]) and not np.any(s.G[e]):
                kept = np.zeros_like(e)
                kept[s.keep] = True
                Mee = s.M[np.ix_(e & kept, e & kept)]
                r = rightmost_eigenvalues(Mee, 1, dense_limit=Mee.shape[0]).eigenvalues[0].real
                split = (np.nonzero(~e)[0], float(r))
            self._cache[key] = split
        return self._cache[key]

    def _sampled_generator(self, impl: Implementation, part: np.ndarray | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
        """``W_h = (Phi_h - I) / h = phi1(h M) (M + G W)`` on the d-off states, with
        ``phi1(z) = (e^z - 1) / z``, computed without forming ``Phi_h - I``; returned balanced,
        as ``(T^-1 W_h T, t)`` with ``T = diag(t)``.

        Over one period ``z(t_k + s) = e^{M s} z_k + (int_0^s e^{M r} dr) G W z_k``, and
        ``e^{M h} - I = h phi1(h M) M``, so ``Phi_h - I = h phi1(h M) (M + G W)``: the top-right
        block of ``exp([[M, M + G W], [0, 0]] h)``, which the exponential's scaling and squaring
        forms as ``(I + E) X``, never as a difference with I.  ``T`` is LAPACK's diagonal
        balancing of ``M`` (powers of two: exact), applied to both blocks: unbalanced, the
        exponential's round-off, relative to its largest (the heat) rows, reaches the slow
        modes, whose eigenvalues are badly conditioned on the blade (docs/robustness.md).  The
        restriction to the d-off states is taken afterwards, as for the map itself (the
        exosystem d is autonomous: its rows of ``M`` read only d and ``G`` does not reach it,
        so the d-off block of ``W_h`` is the sampled loop's on ``d = 0``).  ``M + G W`` is the
        loop with the held signals read continuously, the limit of ``W_h`` as h -> 0.
        ``part`` (the states of :meth:`_autonomous_error`): the same for the loop on those
        states of ``z`` alone.
        """
        if not impl.sampled:
            raise ParameterError("impl", "needs a control_period or a measurement_period")
        s = self.system(impl)
        h = impl.period
        structure = (_structure(impl), part is not None)  # a loop has at most one part
        M, G, Wz, keep = s.M, s.G, s.W, s.keep
        if part is not None:
            M, G, Wz = M[np.ix_(part, part)], G[part], Wz[:, part]
            keep = np.nonzero(np.isin(part, keep))[0]
        if ("balance", structure) not in self._cache:  # the same for every period
            _, (t, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
            self._cache[("balance", structure)] = t
        t = self._cache[("balance", structure)]
        # exp(X) = [[E, F], [0, I]] by blocks (thermobeam.numerics.exponential: a quarter of
        # the work of a 2n x 2n expm).  A search's scan doubles the period: once X is scaled
        # (degree 13, s >= 1) and 2 X takes s + 1, 2 X scales to the same X / 2^s, so
        # exp(2 h X) is the last exponential squared once, bit for bit what a new one gives.
        # (Unscaled, a new one may use another approximant: squaring would add error.)
        A = M * (h / t[:, None]) * t[None, :]
        B = (M + G @ Wz) * (h / t[:, None]) * t[None, :]
        _, scaling = pade_degree_and_scaling(A, B)
        last = self._cache.get("exponential")  # one: a search keeps one structure
        if last is not None and last[0] == structure and h == last[1]:
            E, F = last[3], last[4]
        elif (last is not None and last[0] == structure and h == 2.0 * last[1]
              and last[2] >= 1 and scaling == last[2] + 1):
            E, F = square(last[3], last[4])
        else:
            E, F = block_exponential(A, B)
        self._cache["exponential"] = (structure, h, scaling, E, F)
        W = F / h
        return W[np.ix_(keep, keep)], t[keep]

    def rate(self, impl: Implementation = Implementation()) -> float:
        """Exponential rate of the loop (1/time; negative: decaying): the refined rightmost real
        part of the generator, or ``log(rho) / h`` with rho the spectral radius of the one-period
        map ``Phi_h = I + h W_h``.

        The sampled rate is ``log|1 + h mu| / h`` for the eigenvalue mu of ``W_h`` (balanced,
        :meth:`_sampled_generator`) that maximises ``|1 + h mu|``, refined by inverse iteration
        on ``W_h`` (kept if it converged and its residual is below 1e-8), with ``log|1 + h mu|``
        formed from ``2 Re mu + h |mu|^2`` (:func:`_log_abs_1p`).  Neither ``Phi_h`` nor
        ``1 + h mu`` is formed: their rounding alone would cost eps / h in the rate.  Where the
        observer error evolves on its own (:meth:`_autonomous_error`: the command held alone),
        the map is block triangular and the rate is the larger of the sampled loop's without
        e and e's own.

        Parameters
        ----------
        impl : Implementation
            The implementation (default: the ideal continuous loop); sampled: the rate of
            the one-period map, else of the generator (delays as transport lines).

        Returns
        -------
        float
            The rate (kept per ``impl``: asked again, it is not recomputed).
        """
        impl = replace(impl, **_NOISELESS)  # the noise is an input: the rate is the loop's
        key = ("rate", impl)  # kept: every margin's search asks for the ideal loop's
        if key in self._cache:
            return self._cache[key]

        if impl.sampled:
            h = impl.period
            split = self._autonomous_error(impl)
            W, _ = self._sampled_generator(impl, None if split is None else split[0])
            mu = np.linalg.eigvals(W)
            # (|1 + h mu|^2 - 1) / h, increasing in |1 + h mu|, without the rounding of 1 + h mu
            # (which would tie every mu within eps / h in real part).
            mu0 = mu[np.argmax(2.0 * mu.real + h * np.abs(mu) ** 2)]
            ref = refine_eigenvalue(W, mu0)
            r = _log_abs_1p(h * (ref.eigenvalue if ref.converged and ref.residual < 1e-8
                                 else mu0)) / h
            if split is not None:
                r = max(r, split[1])
        else:
            M = self.generator(impl)
            r = float(rightmost_eigenvalues(M, 1, dense_limit=M.shape[0]).eigenvalues[0].real)
        self._cache[key] = r
        return r


def _structure(impl: Implementation) -> Implementation:
    """``impl`` without what only the one-period map sees (the periods' values, as 1) and
    without the noise: the key of the loop's system."""
    unit = {k: 1.0 for k in ("control_period", "measurement_period")
            if getattr(impl, k) is not None}
    return replace(impl, **unit, **_NOISELESS)


def _log_abs_1p(w: complex) -> float:
    """``log|1 + w|`` as ``log1p(2 Re w + |w|^2) / 2``, accurate for small ``w`` (where
    ``1 + w`` would round); for ``|1 + w|^2 <= 1/2`` the modulus itself, which does not round
    away."""
    s = w.real * (2.0 + w.real) + w.imag**2
    return float(0.5 * np.log1p(s) if s > -0.5 else np.log(abs(1.0 + w)))


@dataclass(frozen=True, eq=False)
class LoopSystem:
    """``z' = M z + G w``, ``w = W z(t_k)`` held (columns of G: the command if held, then the
    measurements if held), ``keep`` the d-off states; ``blocks`` the slices of ``z``
    (``S``, ``e``, ``f``, ``line_u``, ``line_y``); ``held`` names the held signals."""

    M: np.ndarray
    G: np.ndarray
    W: np.ndarray
    keep: np.ndarray
    blocks: dict[str, slice]
    held: tuple[str, ...]


def delay_line(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev collocation of ``w_t = -w_s`` on ``s in [0, 1]`` (divide by tau): returns
    ``(D11, D10)`` with ``w' = -(D11 w + D10 v) / tau`` for the nodes ``s_1..s_N`` (``s_N = 1``,
    the delayed output) and ``v = w(0)`` the input.

    Parameters
    ----------
    nodes : int
        Intervals N of the Chebyshev–Lobatto grid on [0, 1] (4 to 400:
        :func:`~thermobeam.numerics.grid.make_grid`).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``D11`` (N x N) and ``D10`` (N x 1): the rows of ``s_1..s_N`` of the Chebyshev
        differentiation matrix, its columns of ``s_1..s_N`` and its column of ``s_0 = 0``.
    """
    g = make_grid("chebyshev", nodes)
    D = np.asarray(g.D)
    return D[1:, 1:], D[1:, :1]


def _assemble(loop: LinearLoop, impl: Implementation) -> LoopSystem:
    n, ny = loop.size, loop.C.shape[0]
    B, C, F = loop.B, loop.C, loop.F
    pt = loop._plant_terms()
    A_p, B_p, C_p, n_p = pt.A_p, pt.B_p, pt.C_p, pt.n_p
    obs, filt = loop.has_observer, loop.filter_bandwidth is not None
    Nd = impl.delay_nodes
    tau_u, tau_y = impl.input_delay, impl.measurement_delay
    if tau_y > 0 and not obs:
        raise ParameterError("measurement_delay", "needs an observer (state feedback uses the "
                             "true state; its delay is an input delay)")
    # Block layout of z.
    sizes = [("S", n_p), ("e", n if obs else 0), ("f", 1 if filt else 0),
             ("line_u", Nd if tau_u > 0 else 0), ("line_y", ny * Nd if tau_y > 0 else 0)]
    blocks, start = {}, 0
    for name, k in sizes:
        blocks[name] = slice(start, start + k)
        start += k
    N = start
    Sb, eb, fb, ub, yb = (blocks[k] for k in ("S", "e", "f", "line_u", "line_y"))
    M = np.zeros((N, N))

    def row(vals: dict[str, np.ndarray], width: int) -> np.ndarray:
        """A linear read-out of z from its blocks."""
        R = np.zeros((width, N))
        for b, v in vals.items():
            R[:, blocks[b]] = v
        return R

    # The law's own signal F S_hat (state feedback: F S) and the command U_c.
    law = row({"S": pt.FS, "e": F} if obs else {"S": pt.FS}, 1)
    U_c = row({"f": np.ones((1, 1))}, 1) if filt else law
    # The measurement now, y = C_p S.
    y_now = row({"S": C_p}, ny)
    D11, D10 = delay_line(Nd)
    out = np.zeros((1, Nd))
    out[0, -1] = 1.0
    # Signals that feed the loop: U_a (applied), y_u (used); held ones become inputs.
    held: list[str] = []
    G_cols: list[np.ndarray] = []
    W_rows: list[np.ndarray] = []

    # --- the command: held or instantaneous ---
    if impl.control_period is not None:
        held.append("U_c")
        W_rows.append(U_c)
        u_src = None  # the held value enters through G
    else:
        u_src = U_c
    # Input delay line: w(0) = U_c (a continuous loop: no held signal).
    if tau_u > 0:
        M[ub, ub] = -D11 / tau_u
        M[ub] += -D10 / tau_u @ u_src
        U_a = row({"line_u": out}, 1)
    else:
        U_a = None  # = U_c
    # Plant: S' = A_p S + B_p U_a.
    M[Sb, Sb] = A_p
    g_u = np.zeros((N, 1))  # where a held U_c enters directly (no input delay)
    if U_a is not None:
        M[Sb] += B_p @ U_a
    elif u_src is not None:
        M[Sb] += B_p @ u_src
    else:
        g_u[Sb] = B_p
    # Filter: f' = omega_f (F S_hat - f).
    if filt:
        w = loop.filter_bandwidth
        M[fb] += w * (law - row({"f": np.ones((1, 1))}, 1))
    # Observer error: e' = A_o e + (A - A_p) S + L (y_u - C S) + B U_c - B_p U_a
    # (module docstring; on a plant with its own state every S is Pi P).
    g_y = None
    if obs:
        L = loop.L
        M[eb, eb] = loop.A_o
        if pt.dA is not None:
            M[eb, Sb] += pt.dA
        if pt.G_e is not None:  # the plant fed by the estimate: P' += G_e e, e' -= Pi G_e e
            M[Sb, eb] += pt.G_e
            M[eb, eb] -= pt.PG_e
        # Input terms; an observer fed the applied input sees B U_a instead of B U_c.
        applied = loop.observer_input == "applied"
        dB = pt.dB
        if U_a is not None and applied:
            M[eb] += dB @ U_a
        elif U_a is None:
            if u_src is not None:
                if loop.plant is not None:
                    M[eb] += dB @ u_src
            else:
                g_u[eb] = dB
        else:
            M[eb] += B @ u_src - pt.PB @ U_a
        # Measurement terms: y_u is y(t - tau_y) and/or held.
        if tau_y > 0:
            for i in range(ny):
                li = slice(yb.start + i * Nd, yb.start + (i + 1) * Nd)
                M[li, li] = -D11 / tau_y
                M[li] += -D10 / tau_y @ y_now[i:i + 1]
            y_line = np.zeros((ny, N))
            for i in range(ny):
                y_line[i, yb.start + (i + 1) * Nd - 1] = 1.0
        if impl.measurement_period is not None and loop.measurement_hold == "predictor":
            # y_u - C S = C e + i_k, i_k = y_k - C S_hat_k held: e' = A e + ... + L i_k.
            held.append("y")
            W_rows.append(row({"S": pt.dC, "e": -C}, ny))
            M[eb, eb] = loop.A
            if pt.G_e is not None:
                M[eb, eb] -= pt.PG_e
            g_y = np.zeros((N, ny))
            g_y[eb] = L
        elif impl.measurement_period is not None:
            held.append("y")
            W_rows.append(y_now)
            M[eb, Sb] -= L @ pt.CS
            g_y = np.zeros((N, ny))
            g_y[eb] = L
        elif tau_y > 0:
            M[eb, Sb] -= L @ pt.CS
            M[eb] += L @ y_line
        elif loop.plant is not None:
            M[eb, Sb] += L @ pt.dC
    if "U_c" in held:
        G_cols.insert(0, g_u)
    if g_y is not None:
        G_cols.append(g_y)
    G = np.hstack(G_cols) if G_cols else np.zeros((N, 0))
    W = np.vstack(W_rows) if W_rows else np.zeros((0, N))
    keep = np.r_[pt.keep, np.arange(n_p, N)]
    return LoopSystem(M, G, W, keep, blocks, tuple(held))


# --- simulation, independent of the delay-line discretisation --------------------------------

@dataclass(frozen=True)
class LoopTrajectory:
    """``t`` (output times), ``z`` (the loop state at them: S, then e, then f), ``U`` (the
    applied input at them), ``norm`` (||z|| on the d-off states), ``rate`` (fitted exponential
    rate of ``norm`` over the second half, 1/time; for a run stopped by ``blow_up``, its mean
    growth rate up to the stop), ``saturated_fraction`` (of the control updates that hit
    ``u_max``) and ``blow_up``: None when the run reached ``t_final``, else the
    :class:`~thermobeam.errors.SimulationBlowUp` that stopped it (its time, the norm there and
    the threshold; its last output is that state), which a caller may raise (the scenario
    runs do, with the part before it) or read as the finding that the loop grows (the margin
    checks)."""

    t: np.ndarray
    z: np.ndarray
    U: np.ndarray
    norm: np.ndarray
    rate: float
    saturated_fraction: float = 0.0
    blow_up: SimulationBlowUp | None = None

    @property
    def complete(self) -> bool:
        """Whether the run reached ``t_final`` (no blow-up)."""
        return self.blow_up is None


@dataclass(frozen=True)
class _BlockMap:
    """``length`` = L steps of ``z_{i+1} = Phi z_i + G0 w_i + G1 (w_{i+1} - w_i)`` as one map:
    ``z_L = P z_0 + Qh h + Qd a``, with ``w = [h, u, y]``: ``h`` the held inputs (constant),
    ``a = [u_0..u_L, y_0..y_L]`` the delayed input and measurements at the step times 0..L
    (``ku`` and ``ky`` entries each); the signals ``O z_m`` inside the block (m = 1..L-1) are
    ``(R z_0 + S a + Sh h)``, m by m, ``O.shape[0]`` entries each."""

    P: np.ndarray
    Qh: np.ndarray
    Qd: np.ndarray
    R: np.ndarray
    S: np.ndarray
    Sh: np.ndarray

    @classmethod
    def build(cls, Phi: np.ndarray, G0: np.ndarray, G1: np.ndarray, sizes: tuple[int, int, int],
              O: np.ndarray, length: int) -> _BlockMap:
        kh, ku, ky = sizes
        nz, L = Phi.shape[0], length
        H0, H1 = G0 - G1, G1

        def cols(m: int) -> tuple[slice, slice]:  # the entries of a at step time m
            return slice(m * ku, (m + 1) * ku), slice((L + 1) * ku + m * ky,
                                                       (L + 1) * ku + (m + 1) * ky)

        Qh, Qd = np.zeros((nz, kh)), np.zeros((nz, (L + 1) * (ku + ky)))
        rows, R, S, Sh = O, [], [], []
        for m in range(L):
            Qh = Phi @ Qh + G0[:, :kh]
            Qd = Phi @ Qd
            for H, t in ((H0, m), (H1, m + 1)):
                cu, cy = cols(t)
                Qd[:, cu] += H[:, kh:kh + ku]
                Qd[:, cy] += H[:, kh + ku:]
            if m + 1 < L:
                rows = rows @ Phi
                R.append(rows)
                S.append(O @ Qd)
                Sh.append(O @ Qh)
        no = O.shape[0]
        empty = np.zeros((0, nz)), np.zeros((0, Qd.shape[1])), np.zeros((0, kh))
        R, S, Sh = (np.vstack(x) if x and no else e for x, e in zip((R, S, Sh), empty,
                                                                      strict=True))
        return cls(np.linalg.matrix_power(Phi, L), Qh, Qd, R, S, Sh)


def simulate_loop(loop: LinearLoop, impl: Implementation, z0: np.ndarray, t_final: float, *,
                  step: float | None = None, u_max: float | None = None,
                  blow_up: float = 1e12, outputs: int = 400) -> LoopTrajectory:
    """Simulate the loop from ``z0`` (``[S0; e0]`` or ``[S0]``, then ``f0`` with a filter) to
    ``t_final`` with exact exponential steps of length ``step``.

    Sampling: the held signals are updated every period (``step`` divides it; default: the
    period).  Delays: by the method of steps, not by the transport line of
    :meth:`LinearLoop.system`: the delayed signal over a step is the linear interpolant of its
    stored history (first-order hold, second order in ``step`` for a smooth history; the
    history is zero before t = 0, and the jump of the delayed signal at t = tau is smeared
    over one step, first order there; default step: a twentieth of the smallest delay, which
    must be a multiple of ``step``).  Steps are taken in blocks whose inputs are known at
    their start (a lag, a period, an output interval), each one matrix-vector product.
    ``u_max``: the actuator limit ``|U| <= u_max``; the controller clips its held command and
    its observer sees the clipped value (needs ``control_period``).  The run stops early once
    ``||z||`` exceeds ``blow_up`` times its start (from rest: ``blow_up`` itself).  Noise on
    the sampled measurements (``impl.noise_std``) is added to each held sample.  ``outputs``:
    about how many states are kept.

    Parameters
    ----------
    loop : LinearLoop
        The loop.
    impl : Implementation
        Its implementation: sampling and hold, delays (each a whole number of steps).
    z0 : numpy.ndarray
        The initial loop state, ``[S0; e0]`` (output feedback) or ``[S0]``, then ``f0`` with
        a filter (S the plant's own state on a :class:`SimulatedPlant` with a projection).
    t_final : float
        The final time (time units, > 0).
    step : float, optional
        The exact step (> 0); default the period, else a twentieth of the smallest delay,
        else ``t_final / outputs``.
    u_max : float, optional
        The actuator limit ``|U| <= u_max`` (> 0; needs ``impl.control_period``); None: none.
    blow_up : float
        The factor on the start's ``||z||`` (d-off states) past which the run stops.
    outputs : int
        About how many output times are kept (one every ``steps // outputs`` steps).

    Returns
    -------
    LoopTrajectory
    """
    t_final = real("t_final", t_final, positive=True)
    if u_max is not None:
        u_max = real("u_max", u_max, positive=True)
        if impl.control_period is None:
            raise ParameterError("u_max", "needs a held command (control_period)")
    s = loop.system(replace(impl, input_delay=0.0, measurement_delay=0.0))
    nz, n = s.M.shape[0], loop._plant_terms().n_p
    z = np.array(z0, dtype=float).ravel()
    if z.shape != (nz,):
        raise ParameterError("z0", f"must have {nz} entries (S, e, f of the loop)")
    delays = [d for d in (impl.input_delay, impl.measurement_delay) if d > 0]
    if step is None:
        step = impl.period or (min(delays) / 20 if delays else t_final / outputs)
    step = real("step", step, positive=True)

    def multiple(key: str, value: float) -> int:
        k = round(value / step)
        if k < 1 or abs(k * step - value) > 1e-9 * value:
            raise ParameterError(key, f"must be a multiple of the step {step:.6g}", value)
        return k

    per = multiple("period", impl.period) if impl.sampled else 1
    lag_u = multiple("input_delay", impl.input_delay) if impl.input_delay > 0 else 0
    lag_y = multiple("measurement_delay", impl.measurement_delay) \
        if impl.measurement_delay > 0 else 0
    steps = int(np.ceil(t_final / step - 1e-9))
    # The loop with the held signals, then the delayed U_a and y_u, as inputs (columns of G).
    M, G = _delay_inputs(loop, s, lag_u > 0, lag_y > 0)
    k = G.shape[1]
    # The exponential of the balanced T^-1 M T (heat rows of M reach 1e12 against O(1) ones):
    # more accurate, and the same step as the environments' (thermobeam.gym.model).
    _, (t, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    aug = np.zeros((nz + 2 * k, nz + 2 * k))
    aug[:nz, :nz] = M * (step / t[:, None]) * t[None, :]
    aug[:nz, nz:nz + k] = G * (step / t[:, None])
    aug[nz:nz + k, nz + k:] = np.eye(k)
    E = scipy.linalg.expm(aug)
    Phi = E[:nz, :nz] * t[:, None] / t[None, :]
    G0, G1 = E[:nz, nz:nz + k] * t[:, None], E[:nz, nz + k:] * t[:, None]
    command = _command_row(loop, s)
    C_p = loop._plant_terms().C_p
    ny, kh = C_p.shape[0], s.G.shape[1]
    # One step, inputs w_i at the step times: z_{i+1} = Phi z_i + G0 w_i + G1 (w_{i+1} - w_i)
    # (the held part of w constant).  A block of steps whose inputs are all known at its
    # start (a period of a held signal; a delay's lag of a delayed one; the output interval of
    # a continuous loop) is one linear map of its start state and inputs (_BlockMap).
    every = max(1, steps // outputs)
    lags = [lag for lag in (lag_u, lag_y) if lag]
    block = per if s.held else min([*lags, every])
    O = np.vstack([command[None, :], np.c_[C_p, np.zeros((ny, nz - n))]])
    sizes = (kh, 1 if lag_u else 0, ny if lag_y else 0)
    maps: dict[int, _BlockMap] = {}
    # The histories of U_c and y, shifted by their lag (zeros before t = 0): entry i of
    # hist_u is U_c at step time i - lag_u, the delayed input U_a at time i.
    hist_u = np.zeros(steps + 1 + lag_u)
    hist_y = np.zeros((steps + 1 + lag_y, ny))
    ts, zs, Us = [0.0], [z.copy()], []
    held = np.zeros(kh)
    # Noise on the sampled measurements: the held y block (after the held command, if any).
    noise = impl.noise if "y" in s.held else None
    rng = np.random.default_rng(impl.noise_seed) if noise is not None else None
    first_y = 1 if "U_c" in s.held else 0
    y_held = slice(first_y, first_y + ny)
    # blow_up is relative to the start; from rest (a run driven by noise alone) absolute
    norm0 = float(np.linalg.norm(z[s.keep])) or 1.0
    hits = updates = 0
    j = 0
    exceeded = False
    while j < steps:
        if s.held and j % per == 0:
            held = s.W @ z
            if rng is not None:
                held[y_held] += noise * rng.standard_normal(ny)
            if u_max is not None:
                updates += 1
                hits += abs(held[0]) > u_max
                held[0] = np.clip(held[0], -u_max, u_max)
        U_j = held[0] if "U_c" in s.held else command @ z
        if j == 0:
            U_0 = U_j
        # A block ends at the next output, and at the next update of a held signal.
        length = min(block, steps - j, every - j % every)
        if s.held:
            length = min(length, per - j % per)
        if length not in maps:
            maps[length] = _BlockMap.build(Phi, G0, G1, sizes, O if lags else O[:0], length)
        bm = maps[length]
        parts = []
        if lag_u:
            hist_u[j + lag_u] = U_j
            parts.append(hist_u[j:j + length + 1])
        if lag_y:
            hist_y[j + lag_y] = C_p @ z[:n]
            parts.append(hist_y[j:j + length + 1].ravel())
        if parts:
            a = np.concatenate(parts) if len(parts) > 1 else parts[0]
            if length > 1:  # the signals inside the block, for later blocks' delays
                inside = (bm.R @ z + bm.S @ a + bm.Sh @ held).reshape(length - 1, -1)
                if lag_u:
                    hist_u[j + 1 + lag_u:j + length + lag_u] = inside[:, 0]
                if lag_y:
                    hist_y[j + 1 + lag_y:j + length + lag_y] = inside[:, 1:]
        z = bm.P @ z + bm.Qh @ held
        if parts:
            z += bm.Qd @ a
        j += length
        # U at the block's end: the delayed input there, the held command (its value over the
        # step), or the continuous law at the new state.
        if lag_u:
            U_now = float(hist_u[j])
        elif "U_c" in s.held:
            U_now = held[0]
        else:
            U_now = float(command @ z)
        if j % every == 0 or j == steps:
            ts.append(j * step)
            zs.append(z.copy())
            Us.append(U_now)
            if not np.all(np.isfinite(z)) or np.linalg.norm(z[s.keep]) > blow_up * norm0:
                exceeded = True
                break
    t, Z = np.asarray(ts), np.asarray(zs)
    norm = np.linalg.norm(Z[:, s.keep], axis=1)
    U = np.r_[0.0 if lag_u else U_0, Us]
    if j < steps:
        # Stopped by blow_up: the average growth rate up to the last finite state.
        ok = np.flatnonzero(np.isfinite(norm))
        rate = float(np.log(norm[ok[-1]] / norm0) / t[ok[-1]]) if ok[-1] > 0 else np.inf
    else:
        rate = fitted_rate(t, norm)
    # Past the threshold before t_final: stopped there (a state past it at t_final itself
    # ends a run that reached t_final, as the rate above counts it).
    stopped = (SimulationBlowUp(float(t[-1]), "the loop state's norm ||z|| (without d)",
                                float(norm[-1]), blow_up * norm0)
               if exceeded and j < steps else None)
    return LoopTrajectory(t, Z, U, norm, rate, hits / updates if updates else 0.0, stopped)


def _command_row(loop: LinearLoop, s: LoopSystem) -> np.ndarray:
    """U_c as a row over z: F S_hat = F (S + e) (state feedback: F S), or the filter state."""
    nz, pt = s.M.shape[0], loop._plant_terms()
    r = np.zeros(nz)
    if loop.filter_bandwidth is not None:
        r[s.blocks["f"].start] = 1.0
        return r
    r[s.blocks["S"]] = pt.FS[0]
    if loop.has_observer:
        r[s.blocks["e"]] = loop.F[0]
    return r


def _delay_inputs(loop: LinearLoop, s: LoopSystem, delay_u: bool, delay_y: bool
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The continuous loop ``s`` (no delays) with the delayed input ``U_a`` and/or the delayed
    measurements ``y_u`` turned into external inputs, appended after the held signals:
    ``(M, G)``.  An input delay replaces ``B_p U_c`` in S and ``(B - B_p) U_c`` in e by
    ``B_p U_a`` and ``B U_c - B_p U_a``; a measurement delay replaces ``L (C_p - C) S`` in e by
    ``L (y_u - C S)``."""
    M, G = s.M.copy(), s.G.copy()
    nz, B, C, pt = s.M.shape[0], loop.B, loop.C, loop._plant_terms()
    Sb, e = s.blocks["S"], s.blocks["e"]
    cols = []
    if delay_u:
        law = _command_row(loop, s)[None, :]
        M[Sb] -= pt.B_p @ law
        g = np.zeros((nz, 1))
        g[Sb] = pt.B_p
        if loop.has_observer:
            if loop.plant is not None:
                M[e] -= pt.dB @ law
            if loop.observer_input == "applied":
                g[e] = pt.dB
            else:
                M[e] += B @ law
                g[e] = -pt.PB
        cols.append(g)
    if delay_y:
        if not loop.has_observer:
            raise ParameterError("measurement_delay", "needs an observer (state feedback "
                                 "uses the true state)")
        if loop.plant is not None:
            M[e, Sb] -= loop.L @ pt.dC
        M[e, Sb] -= loop.L @ pt.CS
        g = np.zeros((nz, C.shape[0]))
        g[e] = loop.L
        cols.append(g)
    return M, (np.hstack([G, *cols]) if cols else G)
