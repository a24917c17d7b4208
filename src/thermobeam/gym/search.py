"""Augmented random search of a linear policy, in NumPy (the learning example of docs/gym.md).

The policy is :class:`~thermobeam.gym.policies.LinearPolicy`, ``u = u_max * (K (y / s))`` on
the measurements normalised by their scales ``s`` (``model.measurement_scale``), K of shape
(n_u, n_y), starting at K = 0 (the zero policy).  One iteration of ARS (Mania, Guy and Recht,
*Simple random search provides a competitive approach to reinforcement learning*, 2018,
version V1-t: fixed normalisation, the best directions kept):

1. draw ``directions`` Gaussian directions delta_j of K's shape;
2. run ``K + nu delta_j`` and ``K - nu delta_j`` on the same ``episodes_per_direction``
   seeded episodes (fresh seeds every iteration: the pair sees the same plant sample,
   initial state and noise), all 2 x directions x episodes episodes in one batched vector
   environment, each sub-environment with its own gain;
3. keep the ``top`` directions with the largest max(R+, R-), and step
   ``K += alpha / (top sigma_R) sum_j (R+_j - R-_j) delta_j`` with sigma_R the standard
   deviation of the kept returns.

Returns are those of the environment (minus the time integral of the weighted energy and
effort, with the blow-up penalty), averaged over the episodes of a direction.  The search is
deterministic given ``seed``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from thermobeam._core.validation import integer, real
from thermobeam.errors import ParameterError
from thermobeam.gym.model import SampledModel
from thermobeam.gym.policies import LinearPolicy
from thermobeam.gym.vector import BladeVectorEnv
from thermobeam.io.records import Record


@dataclass(frozen=True)
class ARSSettings(Record):
    """Settings of the random search (module docstring).

    Parameters
    ----------
    iterations : int
        Updates of K, >= 1.
    directions : int
        Directions per iteration, >= 1.
    top : int
        Directions kept, in [1, directions].
    step_size : float
        alpha > 0.
    exploration : float
        nu > 0 (in units of the normalised gain).
    episodes_per_direction : int
        Episodes each perturbed gain runs, >= 1.
    seed_offset : int
        Training episodes use seeds from here on (>= 0; keep them apart from evaluation
        seeds).
    """

    iterations: int = 40
    directions: int = 8
    top: int = 4
    step_size: float = 0.02
    exploration: float = 0.05
    episodes_per_direction: int = 1
    seed_offset: int = 1_000_000

    def __post_init__(self) -> None:
        integer("iterations", self.iterations, minimum=1)
        integer("directions", self.directions, minimum=1)
        integer("top", self.top, minimum=1)
        if self.top > self.directions:
            raise ParameterError("top", f"must be <= directions = {self.directions}", self.top)
        real("step_size", self.step_size, positive=True)
        real("exploration", self.exploration, positive=True)
        integer("episodes_per_direction", self.episodes_per_direction, minimum=1)
        integer("seed_offset", self.seed_offset, minimum=0)


@dataclass(frozen=True, eq=False)
class ARSResult:
    """The outcome of a search.

    Parameters
    ----------
    K : ndarray, (n_u, n_y)
        The final normalised gain.
    history : ndarray, (iterations,)
        The mean return of the kept directions' pairs at each iteration.
    settings : ARSSettings
        The settings used.
    policy : LinearPolicy
        The final policy (name ``"ars-linear"``).
    """

    K: np.ndarray
    history: np.ndarray
    settings: ARSSettings
    policy: LinearPolicy


def _returns(model: SampledModel, gains: np.ndarray, seeds: list[int]) -> np.ndarray:
    """The return of each gain (batch, n_u, n_y) on its seed: one vector environment."""
    venv = BladeVectorEnv(len(seeds), sampled=model)
    pol = LinearPolicy(gains, model.measurement_scale, np.asarray(model.config.u_max))
    obs, _ = venv.reset(seed=seeds)
    N = len(seeds)
    ret = np.zeros(N)
    alive = np.ones(N, dtype=bool)
    for _ in range(model.config.horizon_steps):
        obs, r, term, trunc, _ = venv.step(pol.act(obs))
        ret[alive] += r[alive]
        alive &= ~(term | trunc)
        if not alive.any():
            break
    return ret


def augmented_random_search(model: SampledModel, settings: ARSSettings = ARSSettings(), *,
                            seed: int = 0, log: Callable[[str], None] | None = None
                            ) -> ARSResult:
    """Train a linear policy by augmented random search (module docstring).

    Parameters
    ----------
    model : SampledModel
        The environment's model (measurement observations).
    settings : ARSSettings
        The search's settings.
    seed : int
        Seed of the directions and of the training episodes (>= 0).
    log : callable, optional
        Called with one line per iteration.

    Returns
    -------
    ARSResult
    """
    seed = integer("seed", seed, minimum=0)
    if model.config.observation.value != "measurements":
        raise ParameterError("model", "the linear policy reads the measurements: build the "
                             "environment with observation='measurements'")
    s = settings
    rng = np.random.default_rng(seed)
    K = np.zeros((model.n_u, model.n_y))
    history = []
    e = s.episodes_per_direction
    for it in range(s.iterations):
        delta = rng.standard_normal((s.directions, *K.shape))
        gains = np.concatenate([K + s.exploration * delta, K - s.exploration * delta])
        gains = np.repeat(gains, e, axis=0)
        base = s.seed_offset + (seed * s.iterations + it) * s.directions * e
        ep_seeds = [base + j * e + i for j in range(s.directions) for i in range(e)]
        R = _returns(model, gains, ep_seeds + ep_seeds).reshape(2, s.directions, e).mean(axis=2)
        Rp, Rm = R
        order = np.argsort(-np.maximum(Rp, Rm))[: s.top]
        sigma = float(np.std(np.r_[Rp[order], Rm[order]]))
        if sigma > 0:
            K = K + s.step_size / (s.top * sigma) * np.tensordot(Rp[order] - Rm[order],
                                                                  delta[order], axes=1)
        history.append(float(np.mean(np.r_[Rp[order], Rm[order]])))
        if log is not None:
            log(f"iteration {it + 1}/{s.iterations}: mean return of the kept directions "
                f"{history[-1]:.4g}, |K| {np.linalg.norm(K):.3g}")
    policy = LinearPolicy(K, model.measurement_scale, np.asarray(model.config.u_max),
                          name="ars-linear")
    return ARSResult(K, np.array(history), s, policy)


__all__ = ["ARSResult", "ARSSettings", "augmented_random_search"]
