r"""The controller interface of the flutter-suppression benchmark.

A controller maps what the panel reports after each control interval to the next action
of ``smahc/PanelFlutter-v0``::

    ctrl.reset(seed, info)                  # at the start of an episode (reset's info)
    action = ctrl.act(obs, info)            # every control interval, shape (1,), in [-1, 1]

``obs`` is the environment's observation vector (float32, shape ``(dim,)``) and ``info``
its info dict (``lambda``, ``T``, ``T_amb``, ``lambda_cr``, ``time``, ...; see
:class:`smahc_env.env.PanelFlutterEnv`): model-free controllers use ``obs`` only,
model-based ones may read the measured flight condition from ``info``. The action ``a``
commands the SMA activation temperature ``T_cmd = T_amb + (a + 1)/2 (T_max - T_amb)``
(deg C).

``env_overrides`` lists the environment keyword arguments a controller needs that do not
change the physics (only ``observation`` is allowed: e.g. an RL agent trained on the
``lambda_rate`` group); the evaluator builds its environment with them, so every
controller sees the same scenario and initial state for the same seed.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from solver.errors import SmahcInputError

__all__ = [
    "OBSERVATION_ONLY_KEYS",
    "Controller",
    "action_for_temperature",
    "as_action",
    "check_env_overrides",
    "temperature_for_action",
]

#: Environment keyword arguments that change what the controller sees, not the panel.
OBSERVATION_ONLY_KEYS = ("observation",)


@runtime_checkable
class Controller(Protocol):
    """Observation (and info) -> action, with per-episode state.

    Attributes
    ----------
    name : str
        Short label used in tables and plots.
    env_overrides : Mapping
        Environment keyword arguments the controller needs (keys among
        :data:`OBSERVATION_ONLY_KEYS`); empty for the default observation.
    """

    name: str
    env_overrides: Mapping

    def reset(self, seed: int | None = None, info: Mapping | None = None) -> None:
        """Forget the previous episode; ``info`` is the one ``env.reset`` returned."""

    def act(self, obs: np.ndarray, info: Mapping) -> np.ndarray:
        """Action for the next control interval.

        Parameters
        ----------
        obs : ndarray, shape (dim,)
            Current observation.
        info : Mapping
            Current info dict (after ``reset`` or the last ``step``).

        Returns
        -------
        ndarray, shape (1,), float32
            In ``[-1, 1]``.
        """


def as_action(x: float) -> np.ndarray:
    """``x`` clipped to ``[-1, 1]`` as a float32 array of shape (1,).

    Raises
    ------
    SmahcInputError
        ``x`` is not finite (naming ``action``).
    """
    v = float(x)
    if not np.isfinite(v):
        raise SmahcInputError("action", f"controller produced a non-finite action ({v})")
    return np.array([min(max(v, -1.0), 1.0)], dtype=np.float32)


def action_for_temperature(T_cmd: float, T_amb: float, T_max: float) -> float:
    """The action that commands ``T_cmd`` (deg C): ``2 (T_cmd - T_amb)/(T_max - T_amb) - 1``.

    Clipped to ``[-1, 1]``; ``-1`` when ``T_max <= T_amb`` (no heating available).
    """
    span = float(T_max) - float(T_amb)
    if not span > 0.0:
        return -1.0
    return min(max(2.0 * (float(T_cmd) - float(T_amb)) / span - 1.0, -1.0), 1.0)


def temperature_for_action(a: float, T_amb: float, T_max: float) -> float:
    """The temperature (deg C) the action ``a`` commands: ``T_amb + (a + 1)/2 (T_max - T_amb)``
    (``a`` clipped to ``[-1, 1]``; ``T_amb`` when ``T_max <= T_amb``): the inverse of
    :func:`action_for_temperature`."""
    a = min(max(float(a), -1.0), 1.0)
    return float(T_amb) + 0.5 * (a + 1.0) * max(float(T_max) - float(T_amb), 0.0)


def check_env_overrides(overrides: Mapping | None) -> dict:
    """Validate a controller's ``env_overrides`` (only observation-side keys).

    Returns
    -------
    dict
        A plain copy (sequences as tuples).

    Raises
    ------
    SmahcInputError
        A key that would change the physics, scenario or reward.
    """
    if not overrides:
        return {}
    out: dict[str, Any] = {}
    for k, v in dict(overrides).items():
        if k not in OBSERVATION_ONLY_KEYS:
            raise SmahcInputError("env_overrides", f"key {k!r} changes the environment, not only "
                                  f"the observation; allowed: {OBSERVATION_ONLY_KEYS}")
        out[k] = tuple(v) if isinstance(v, list | tuple) else v
    return out
