"""Baseline policies: the project's designs as batched controllers of the blade environments.

A policy maps a batch of observations (num_envs, obs_dim) to a batch of actions (num_envs, n_u)
and may keep a state per environment (an observer's estimate), reset by :meth:`Policy.reset`.
Each is built by :func:`make_policy` on the environment's *nominal* plant (its design model),
whatever plant an episode runs on (mismatch).

Kinds (:class:`PolicyKind`):

* ``zero``: u = 0 (the open loop).
* ``state-feedback``: the backstepping law of Sec. III, ``U = F S`` on the true state
  (:func:`thermobeam.runs.run.design_loop`), held over the period; slender plant only.
* ``output-feedback``: the paper's observer (Sec. IV-V) as the policy's state, ``U = F S_hat``,
  the observer run between samples on the held command and measurements (``hold``, below);
  slender plant only.
* ``lqr``: LQR state feedback: slender, :func:`thermobeam.robustness.baselines.lqr_feedback` (decay
  rate 1, as the atlas); full blade, the discrete LQR of :func:`thermobeam.digital.lqg.design_lqg`
  on the true state (and the delayed input).
* ``lqg``: slender, the LQR with the Kalman observer of :func:`thermobeam.robustness.baselines.
  kalman_observer` (decay rate 2, V = diag(1, 1, p2^2), as the atlas) as an observer policy;
  full blade, :func:`thermobeam.digital.lqg.design_lqg` (the Kalman predictor and LQR on the
  exact sampled-data model with the environment's period and delays).
* ``best``: the project's best design for the plant: on the full blade the robust digital
  controller of :mod:`thermobeam.digital.robust` where its stored design applies (the
  ``real-blade`` scenario at its design clock, period 0.1 and delays 0.05, both inputs and all
  three sensors: :func:`robust_digital`), else the digital LQG (docs/digital_control.md); on the
  slender plant the paper's output feedback with the inter-sample prediction
  (``hold="predictor"``), the implementation of docs/robustness.md §4 that keeps the state
  feedback's sampling margin.

**Observer policies on the sampled loop** (slender).  Between samples the observer sees the
held command U_k and the held measurement y_k.  ``hold="zero-order"`` (what ``thermobeam
simulate --control-period`` runs): ``S_hat' = A_o S_hat + B U_k + L y_k``, so
``S_hat_{k+1} = e^{A_o h} S_hat_k + Gamma_o(h) [B, L] (U_k, y_k)``.  ``hold="predictor"``
(``LinearLoop.measurement_hold = "predictor"``): the held innovation,
``S_hat' = A S_hat + B U_k + L (y_k - C S_hat_k)``, so ``S_hat_{k+1} = e^{A h} S_hat_k +
Gamma(h) [B U_k + L (y_k - C S_hat_k)]``.  Both exact (the exponentials of the balanced
matrices, :func:`thermobeam.digital.lqg.hold_response`).  ``U_k = F S_hat_k`` is computed from the
estimate before the measurement y_k is used, as in the continuous loop.  The estimate starts
at ``S_hat_0`` (default 0).  With an input delay the observer is fed the command (it does not
model the delay).

**The digital LQG** (full blade) is :func:`thermobeam.digital.lqg.simulate`'s predictor: its state
is ``(x_hat_k, m_k)``, both zero at the start, ``u_0 = 0``, and for k >= 1 ``x_hat_k`` is
predicted from ``(x_hat_{k-1}, m_{k-1}, u_{k-1})`` and corrected by ``y_k``; ``u_k = F
(x_hat_k, m_k)`` with ``m_k = u_{k-1}``.  The robust controller has the same predictor on its
reduced (modal) model, so it is the same policy class.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from thermobeam._core.validation import one_of
from thermobeam.design.observer import measurement_map
from thermobeam.digital import lqg as dg
from thermobeam.digital import robust as rb
from thermobeam.errors import ParameterError
from thermobeam.gym.config import ObservationKind, PlantKind
from thermobeam.gym.model import SampledModel
from thermobeam.robustness.baselines import kalman_observer, lqr_feedback
from thermobeam.runs.run import design_loop


class PolicyKind(enum.Enum):
    """The baseline policies (module docstring)."""

    ZERO = "zero"
    STATE_FEEDBACK = "state-feedback"
    OUTPUT_FEEDBACK = "output-feedback"
    LQR = "lqr"
    LQG = "lqg"
    BEST = "best"


#: The observer holds (module docstring).
HOLDS = ("zero-order", "predictor")


class Policy(ABC):
    """A batched policy (module docstring).

    Attributes
    ----------
    name : str
        Its name in tables.
    observation : ObservationKind
        What it reads: the measurements or the full state.
    n_u : int
        Number of inputs.
    """

    name: str
    observation: ObservationKind
    n_u: int

    def reset(self, num_envs: int) -> None:  # noqa: B027 - stateless policies keep nothing
        """Start ``num_envs`` episodes (clear the policy's state).

        Parameters
        ----------
        num_envs : int
            The batch size of the following :meth:`act` calls.
        """

    @abstractmethod
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions (num_envs, n_u) for observations (num_envs, obs_dim).

        Parameters
        ----------
        obs : ndarray
            A batch of observations (one row per environment).

        Returns
        -------
        ndarray, (num_envs, n_u)
            The actions (the project's sign: u enters the plant with +).
        """

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """One environment: :meth:`act` of a single observation (after ``reset(1)``).

        Parameters
        ----------
        obs : ndarray, (obs_dim,)
            The observation.

        Returns
        -------
        ndarray, (n_u,)
        """
        return self.act(np.asarray(obs, dtype=float)[None, :])[0]


class ZeroPolicy(Policy):
    """u = 0.

    Parameters
    ----------
    n_u : int
        Number of inputs.
    """

    def __init__(self, n_u: int) -> None:
        self.name, self.observation, self.n_u = "zero", ObservationKind.MEASUREMENTS, n_u

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Zero actions, one row per observation.

        Parameters
        ----------
        obs : ndarray
            A batch of observations (one row per environment); only its length is used.

        Returns
        -------
        ndarray, (num_envs, n_u)
            Zeros.
        """
        return np.zeros((np.shape(obs)[0], self.n_u))


class StateFeedbackPolicy(Policy):
    """``u = F s`` on the observed state s (plant state, and the delayed input when carried).

    Parameters
    ----------
    F : ndarray, (n_u, obs_dim)
        The gain (the project's sign: u enters with +, ``A + B F`` Hurwitz or Schur).
    name : str
        Its name.
    """

    def __init__(self, F: np.ndarray, name: str) -> None:
        self.F_T = np.ascontiguousarray(np.asarray(F, dtype=float).T)
        self.name, self.observation, self.n_u = name, ObservationKind.STATE, self.F_T.shape[1]

    def act(self, obs: np.ndarray) -> np.ndarray:
        """``u = F s`` for each observed state.

        Parameters
        ----------
        obs : ndarray, (num_envs, obs_dim)
            A batch of state observations (one row per environment).

        Returns
        -------
        ndarray, (num_envs, n_u)
            The actions.
        """
        return np.asarray(obs) @ self.F_T


class ObserverPolicy(Policy):
    """An observer-based output feedback on the sampled loop (module docstring): the state
    ``S_hat`` (num_envs, n); ``u_k = F S_hat_k``, ``S_hat_{k+1} = E S_hat_k + G_u u_k + G_y
    y_k``.

    Parameters
    ----------
    E : ndarray, (n, n)
        The estimate's transition over one period.
    G_u : ndarray, (n, n_u)
        Its input columns.
    G_y : ndarray, (n, n_y)
        Its measurement columns.
    F : ndarray, (n_u, n)
        The law on the estimate.
    name : str
        Its name.
    initial : ndarray, (n,), optional
        S_hat_0 (default 0).
    """

    def __init__(self, E: np.ndarray, G_u: np.ndarray, G_y: np.ndarray, F: np.ndarray,
                 name: str, initial: np.ndarray | None = None) -> None:
        self.n = E.shape[0]
        self.M_T = np.ascontiguousarray(np.hstack([E, G_u, G_y]).T)
        self.F_T = np.ascontiguousarray(np.asarray(F, dtype=float).T)
        self.name, self.observation, self.n_u = name, ObservationKind.MEASUREMENTS, \
            self.F_T.shape[1]
        self.initial = np.zeros(self.n) if initial is None else np.asarray(initial, float)
        self._W = np.zeros((1, self.M_T.shape[0]))

    @classmethod
    def sampled(cls, A: np.ndarray, B: np.ndarray, C: np.ndarray, L: np.ndarray,
                F: np.ndarray, period: float, *, hold: str = "predictor", name: str,
                initial: np.ndarray | None = None) -> ObserverPolicy:
        """The observer ``S_hat' = A S_hat + B U + L (y - C S_hat)`` with the law ``U = F
        S_hat`` on the sampled loop of ``period`` (module docstring).

        Parameters
        ----------
        A, B, C : ndarray
            The design model (n x n, n x n_u, n_y x n).
        L : ndarray, (n, n_y)
            The observer gain (``A - L C`` Hurwitz).
        F : ndarray, (n_u, n)
            The law.
        period : float
            h > 0.
        hold : str
            ``"zero-order"`` or ``"predictor"`` (:data:`HOLDS`).
        name : str
            Its name.
        initial : ndarray, optional
            S_hat_0.
        """
        hold = one_of("hold", hold, HOLDS)
        A_hat = A - L @ C if hold == "zero-order" else A
        E, G = dg.hold_response(A_hat, np.hstack([B, L]), period)
        k = B.shape[1]
        G_u, G_y = G[:, :k], G[:, k:]
        if hold == "predictor":
            E = E - G_y @ C
        return cls(E, G_u, G_y, F, name, initial)

    def reset(self, num_envs: int) -> None:
        """Start ``num_envs`` episodes: every estimate set to ``initial`` (S_hat_0).

        Parameters
        ----------
        num_envs : int
            The batch size of the following :meth:`act` calls.
        """
        self._W = np.zeros((num_envs, self.M_T.shape[0]))
        self._W[:, : self.n] = self.initial

    def act(self, obs: np.ndarray) -> np.ndarray:
        """``u_k = F S_hat_k``, then the estimates advanced to ``S_hat_{k+1}`` with ``y_k``.

        Parameters
        ----------
        obs : ndarray, (num_envs, n_y)
            The measurements y_k (one row per environment; the batch of the last
            :meth:`reset`).

        Returns
        -------
        ndarray, (num_envs, n_u)
            The actions u_k.
        """
        W, n, k = self._W, self.n, self.n_u
        u = W[:, :n] @ self.F_T
        W[:, n:n + k] = u
        W[:, n + k:] = obs
        W[:, :n] = W @ self.M_T
        return u


class DigitalLQGPolicy(Policy):
    """:func:`thermobeam.digital.lqg.design_lqg`'s controller as a policy (module docstring).

    Parameters
    ----------
    ctrl : DigitalController
        The design (its own sampled model: period and delays).
    name : str
        Its name.
    """

    def __init__(self, ctrl: dg.DigitalController, name: str = "lqg") -> None:
        s = ctrl.model
        n, k = s.plant.n, s.plant.n_u
        self.n, self.n_u = n, k
        # x_hat_k = P (x_hat, m, u)_{k-1} + L y_k: P = [Phi - L Cx, Gamma1 - L Cm, Gamma0 - L D]
        P = np.hstack([s.Phi - ctrl.L @ s.Cx, s.Gamma1 - ctrl.L @ s.Cm,
                       s.Gamma0 - ctrl.L @ s.D])
        self.P_T = np.ascontiguousarray(np.hstack([P, ctrl.L]).T)
        self.F_T = np.ascontiguousarray(np.asarray(ctrl.F).T)
        self.ctrl = ctrl
        self.name, self.observation = name, ObservationKind.MEASUREMENTS
        self._W = np.zeros((1, n + 2 * k + ctrl.L.shape[1]))
        self._first = True

    def reset(self, num_envs: int) -> None:
        """Start ``num_envs`` episodes: estimate and memory zero, so that ``u_0 = 0``.

        Parameters
        ----------
        num_envs : int
            The batch size of the following :meth:`act` calls.
        """
        self._W = np.zeros((num_envs, self.P_T.shape[0]))
        self._first = True

    def act(self, obs: np.ndarray) -> np.ndarray:
        """``u_k = F (x_hat_k, m_k)``, the estimate corrected by ``y_k`` (not at k = 0).

        Parameters
        ----------
        obs : ndarray, (num_envs, n_y)
            The measurements y_k (one row per environment; the batch of the last
            :meth:`reset`); the first call after a reset does not use them.

        Returns
        -------
        ndarray, (num_envs, n_u)
            The actions u_k.
        """
        W, n, k = self._W, self.n, self.n_u
        if not self._first:
            W[:, n + 2 * k:] = obs
            x_hat = W @ self.P_T
            W[:, n:n + k] = W[:, n + k:n + 2 * k]   # m_k = u_{k-1}
            W[:, :n] = x_hat
        self._first = False
        u = W[:, :n + k] @ self.F_T
        W[:, n + k:n + 2 * k] = u
        return u


class LinearPolicy(Policy):
    """A static linear output feedback on normalised measurements, ``u = u_scale * (K (y /
    y_scale))`` (the policy of the random search, :mod:`thermobeam.gym.search`); a batch of
    gains (one per environment) is allowed.

    Parameters
    ----------
    K : ndarray, (n_u, n_y) or (num_envs, n_u, n_y)
        The gain(s) on the normalised measurements.
    y_scale : ndarray, (n_y,)
        The measurement scales (the environment's ``model.measurement_scale``).
    u_scale : ndarray, (n_u,)
        The input scales (the action bounds u_max).
    name : str
        Its name.
    """

    def __init__(self, K: np.ndarray, y_scale: np.ndarray, u_scale: np.ndarray,
                 name: str = "linear") -> None:
        self.K = np.asarray(K, dtype=float)
        self.y_scale = np.asarray(y_scale, dtype=float)
        self.u_scale = np.asarray(u_scale, dtype=float)
        self.name, self.observation = name, ObservationKind.MEASUREMENTS
        self.n_u = self.K.shape[-2]

    def act(self, obs: np.ndarray) -> np.ndarray:
        """``u = u_scale * (K (y / y_scale))`` for each measurement row.

        Parameters
        ----------
        obs : ndarray, (num_envs, n_y)
            The measurements y (one row per environment; with a batch of gains, one row
            per gain).

        Returns
        -------
        ndarray, (num_envs, n_u)
            The actions.
        """
        y = np.asarray(obs) / self.y_scale
        if self.K.ndim == 2:
            return (y @ self.K.T) * self.u_scale
        return np.einsum("eij,ej->ei", self.K, y) * self.u_scale


def _slender_policy(kind: PolicyKind, model: SampledModel, hold: str | None,
                    initial: np.ndarray | None) -> Policy:
    cfg = model.config
    sc = cfg.scenario
    plant = model.plant
    h = cfg.control_period
    A, B = model.nominal.A, model.nominal.B
    C = measurement_map(plant)
    if kind is PolicyKind.STATE_FEEDBACK:
        d = _cached(model, ("design", "state-feedback"), lambda: design_loop(sc, "state-feedback"))
        return StateFeedbackPolicy(_pad(np.asarray(d.controller.F), model), "state-feedback")
    if kind in (PolicyKind.OUTPUT_FEEDBACK, PolicyKind.BEST):
        d = _cached(model, ("design", "output-feedback"),
                    lambda: design_loop(sc, "output-feedback"))
        od = d.observer_dynamics
        L = np.asarray(od.B_y)
        if not np.allclose(od.A_o, A - L @ C, rtol=0, atol=1e-9 * np.abs(A).max()):
            raise ParameterError("policy", "the observer's A_o is not A - L C on this plant")
        hold = "predictor" if hold is None else hold
        name = "best" if kind is PolicyKind.BEST else "output-feedback"
        return ObserverPolicy.sampled(A, B, C, L, np.asarray(d.controller.F), h, hold=hold,
                                      name=name, initial=initial)
    law = _cached(model, ("lqr",), lambda: lqr_feedback(plant, decay_rate=1.0))
    if kind is PolicyKind.LQR:
        return StateFeedbackPolicy(_pad(law.F, model), "lqr")
    p2 = float(np.asarray(plant.system.p2)[0, 0]) if plant.system.n == 1 else 1.0
    V = [1.0] * (C.shape[0] - 1) + [p2**2 or 1.0]
    obs = _cached(model, ("kalman",), lambda: kalman_observer(plant, decay_rate=2.0, V=V))
    return ObserverPolicy.sampled(A, B, C, obs.L, law.F, h,
                                  hold="predictor" if hold is None else hold, name="lqg",
                                  initial=initial)


def _cached(model: SampledModel, key: tuple, build: Callable[[], Any]) -> Any:
    """``build()`` once per ``key`` on the model's nominal plant (``model.designs``)."""
    if key not in model.designs:
        model.designs[key] = build()
    return model.designs[key]


def _pad(F: np.ndarray, model: SampledModel) -> np.ndarray:
    """A gain on the plant state padded with zeros on the delayed input (the state
    observation's m)."""
    return np.hstack([F, np.zeros((F.shape[0], model.n_m))])


def digital_lqg(model: SampledModel, weights: dg.DigitalWeights | None = None,
                noise: dg.SensorNoise | None = None) -> dg.DigitalController:
    """The digital LQG of the full blade on the environment's nominal plant, period and delays.

    Parameters
    ----------
    model : SampledModel
        A full-blade environment's model.
    weights : DigitalWeights, optional
        LQR weights (default: the digital study's, ``DigitalWeights()``).
    noise : SensorNoise, optional
        Kalman noise levels; default the study's, with each sensor's level raised to the
        environment's ``noise_std`` where that is larger.

    Returns
    -------
    DigitalController
    """
    cfg = model.config
    if cfg.plant is not PlantKind.TIMOSHENKO:
        raise ParameterError("policy", "the digital LQG is designed on the full blade "
                             "(model='timoshenko')")
    if noise is None:
        base = dg.SensorNoise()
        lev = dict(zip(cfg.sensors, cfg.noise_std, strict=True))
        noise = replace(base, **{s: max(getattr(base, s), lev.get(s, 0.0))
                                 for s in cfg.sensors})
    weights = dg.DigitalWeights() if weights is None else weights
    key = ("digital-lqg", cfg.control_period, cfg.input_delay, cfg.measurement_delay, weights,
           noise)

    def design() -> dg.DigitalController:
        sampled = dg.sample(model.plant, cfg.control_period, input_delay=cfg.input_delay,
                            measurement_delay=cfg.measurement_delay)
        return dg.design_lqg(sampled, weights, noise)

    return _cached(model, key, design)


def robust_digital(model: SampledModel) -> dg.DigitalController | None:
    """The stored robust digital controller (:func:`thermobeam.digital.robust.load_design`)
    when it applies to the environment: its scenario's reduced model, the control period,
    delays and inputs of the stored design, and all three sensors; else None.

    Parameters
    ----------
    model : SampledModel
        A full-blade environment's model.

    Returns
    -------
    DigitalController or None
    """
    cfg = model.config
    stored = rb.RobustSettings()
    if (cfg.plant is not PlantKind.TIMOSHENKO or tuple(cfg.sensors) != dg.SENSORS
            or (cfg.control_period, cfg.input_delay, cfg.measurement_delay, cfg.inputs)
            != (stored.period, stored.input_delay, stored.measurement_delay, stored.inputs)):
        return None
    design = _cached(model, ("robust-digital",), lambda: rb.load_design(cfg.scenario, stored))
    return None if design is None else design.controller


def make_policy(kind: PolicyKind | str, model: SampledModel, *, hold: str | None = None,
                initial: np.ndarray | None = None) -> Policy:
    """A baseline policy (module docstring) designed on ``model``'s nominal plant.

    Parameters
    ----------
    kind : PolicyKind or str
        Which policy.
    model : SampledModel
        The environment's model (``env.model``).
    hold : str, optional
        Observer policies on the slender plant: ``"zero-order"`` or ``"predictor"``
        (default ``"predictor"``).
    initial : ndarray, optional
        Observer policies on the slender plant: the initial estimate S_hat_0 (default 0).

    Returns
    -------
    Policy

    Raises
    ------
    ParameterError
        naming ``policy`` for a design that does not exist for the plant.
    """
    if not isinstance(kind, PolicyKind):
        kind = PolicyKind(one_of("policy", kind, [k.value for k in PolicyKind]))
    if hold is not None:
        hold = one_of("hold", hold, HOLDS)
    cfg = model.config
    if kind is PolicyKind.ZERO:
        return ZeroPolicy(model.n_u)
    if cfg.plant is PlantKind.SLENDER:
        return _slender_policy(kind, model, hold, initial)
    if kind in (PolicyKind.STATE_FEEDBACK, PolicyKind.OUTPUT_FEEDBACK):
        raise ParameterError("policy", f"'{kind.value}' is the slender model's backstepping "
                             "design: on the full blade it is unstable at the physical mu "
                             "(docs/timoshenko.md) and acts on another state; use 'lqr', "
                             "'lqg' or 'best'", kind.value)
    if kind is PolicyKind.BEST:
        robust = robust_digital(model)
        if robust is not None:
            return DigitalLQGPolicy(robust, "best")
    ctrl = digital_lqg(model)
    if kind is PolicyKind.LQR:
        F = np.asarray(ctrl.F)
        return StateFeedbackPolicy(F if model.n_m else F[:, : model.n], "lqr")
    return DigitalLQGPolicy(ctrl, "best" if kind is PolicyKind.BEST else "lqg")


__all__ = [
    "HOLDS",
    "DigitalLQGPolicy",
    "LinearPolicy",
    "ObserverPolicy",
    "Policy",
    "PolicyKind",
    "StateFeedbackPolicy",
    "ZeroPolicy",
    "digital_lqg",
    "make_policy",
    "robust_digital",
]
