"""Factories of the registered environments (:data:`thermobeam.gym.ids.ENV_IDS`) without
Gymnasium's wrappers, and their shared models."""

from __future__ import annotations

from typing import Any

from thermobeam.errors import ParameterError
from thermobeam.gym.env import BladeEnv
from thermobeam.gym.ids import ENV_IDS
from thermobeam.gym.model import SampledModel, cached_model


def id_options(env_id: str, **options: Any) -> dict[str, Any]:
    """The options of a registered id with ``options`` over them.

    Parameters
    ----------
    env_id : str
        A key of :data:`thermobeam.gym.ENV_IDS`.
    **options
        Overrides (:func:`~thermobeam.gym.config.env_config`).

    Returns
    -------
    dict
    """
    ids = ENV_IDS
    if env_id not in ids:
        raise ParameterError("env", f"must be one of {', '.join(ids)}", env_id)
    return {**ids[env_id], **options}


def make_model(env_id: str, **options: Any) -> SampledModel:
    """The :class:`~thermobeam.gym.model.SampledModel` of a registered id (with overrides),
    to share between environments (``BladeEnv(sampled=...)``, ``BladeVectorEnv(n, sampled=...)``).

    Parameters
    ----------
    env_id : str
        A registered id.
    **options
        Overrides of its options.

    Returns
    -------
    SampledModel
    """
    return cached_model(id_options(env_id, **options))


def make(env_id: str, **options: Any) -> BladeEnv:
    """A :class:`~thermobeam.gym.env.BladeEnv` of a registered id without Gymnasium's
    wrappers (``gymnasium.make`` adds the order-enforcing and checking wrappers).

    Parameters
    ----------
    env_id : str
        A registered id.
    **options
        Overrides of its options (``render_mode`` included).

    Returns
    -------
    BladeEnv
    """
    render_mode = options.pop("render_mode", None)
    return BladeEnv(render_mode=render_mode, **id_options(env_id, **options))


__all__ = ["id_options", "make", "make_model"]
