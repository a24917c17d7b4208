"""Gymnasium environments of the blade, with the project's designs as baseline policies.

Needs the optional dependency Gymnasium (``pip install 'thermobeam[gym]'``); without it,
importing this package works (the command line registers ``gym-eval``) but every name below
raises a ``ModuleNotFoundError`` that names the extra.  docs/gym.md is the guide.

Registered ids (``gymnasium.make(id, **options)`` after ``import thermobeam.gym``; options of
:func:`~thermobeam.gym.config.env_config` override the id's):

* ``thermobeam/Blade-v0``: the paper's slender blade (preset ``paper``), h = 1e-4,
  the scenario's horizon (10) and grid (nx 160).
* ``thermobeam/RealBlade-v0``: the real blade on the full Timoshenko plant (preset
  ``real-blade``, Kelvin–Voigt damping, nx 48), disk torque and root moment, h = 0.1 with
  input and measurement delays of 0.05 (docs/digital_control.md's targets), sensor noise at
  the digital study's levels (1e-5), horizon 40.
* ``thermobeam/RealBladeRandomised-v0``: the same with E, G and rho each within +-1 % per
  episode (four precomputed plants).

``gymnasium.make_vec(id, num_envs, vectorization_mode="vector_entry_point")`` gives the batched
:class:`~thermobeam.gym.vector.BladeVectorEnv`.
"""

from __future__ import annotations

from typing import Any

from thermobeam.gym.ids import ENTRY_POINT, ENV_IDS, VECTOR_ENTRY_POINT

_PUBLIC = {
    "BladeEnv": "env", "StepInfo": "env", "Episode": "env", "draw_episode": "env",
    "BladeVectorEnv": "vector",
    "EnvConfig": "config", "env_config": "config", "PlantKind": "config",
    "ObservationKind": "config", "InitialKind": "config", "RewardWeights": "config",
    "SampledModel": "model", "PlantSample": "model", "Units": "model", "build_model": "model",
    "Policy": "policies", "PolicyKind": "policies", "make_policy": "policies",
    "ZeroPolicy": "policies", "StateFeedbackPolicy": "policies",
    "ObserverPolicy": "policies", "DigitalLQGPolicy": "policies",
    "LinearPolicy": "policies",
    "evaluate": "evaluate", "Evaluation": "evaluate", "PolicySummary": "evaluate",
    "EpisodeResult": "evaluate", "rollout": "evaluate",
    "ARSSettings": "search", "ARSResult": "search", "augmented_random_search": "search",
    "make": "registration", "make_model": "registration", "id_options": "registration",
}


def __getattr__(name: str) -> Any:
    """The public names, imported on first use (so that the command line can import
    :mod:`thermobeam.cli.gym_eval` without Gymnasium)."""
    if name not in _PUBLIC:
        raise AttributeError(f"module 'thermobeam.gym' has no attribute '{name}'")
    import importlib

    module = importlib.import_module(f".{_PUBLIC[name]}", __name__)
    return getattr(module, name)


def __dir__() -> list[str]:
    return sorted([*_PUBLIC, "ENV_IDS", "register_envs"])



def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` with Gymnasium (entry point
    :class:`~thermobeam.gym.env.BladeEnv`, vector entry point
    :class:`~thermobeam.gym.vector.BladeVectorEnv`; the environments truncate themselves, so
    no ``max_episode_steps``); idempotent.  Done on import when Gymnasium is installed."""
    import gymnasium

    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=ENTRY_POINT,
                               vector_entry_point=VECTOR_ENTRY_POINT, kwargs=dict(kwargs))


try:
    register_envs()
except ModuleNotFoundError as _exc:  # pragma: no cover - without gymnasium only
    if _exc.name != "gymnasium":
        raise

__all__ = sorted([*_PUBLIC, "ENV_IDS", "register_envs"])
