"""smahc_env: the Gymnasium flutter-suppression benchmark (the environments and what they need).

Importing this package registers ``smahc/PanelFlutter-v0``, ``smahc/PanelFlutter-v1`` and
``smahc/PanelFlutter-v2`` (SMA hysteresis, :mod:`smahc_env.env_v2`) with Gymnasium (it imports
``gymnasium.envs.registration``, about 60 ms); numba, the solver, torch and
stable-baselines3 load only on ``gym.make``.

Modules
-------
``smahc_env.env``          ``PanelFlutterEnv`` (the env docstring has spaces, reward, versions)
``smahc_env.env_v2``       ``PanelFlutterV2Env``: v1's panel with the SMA plant (``sma_plant``)
``smahc_env.vector_env``   the native vector env (``PanelFlutterVectorEnv``)
``smahc_env.batch``        its batch of panels (``PanelBatch``) and the kernels' warm-up
``smahc_env.kernel``       the numba step kernel shared by the single and the vector env
``smahc_env.kernel_members`` its variant for a vector env whose panels run different members
``smahc_env.physics``      the panel's ROM, flutter table and kernel arrays (``load_physics``)
``smahc_env.layout``       the column layout of the per-panel arrays
``smahc_env.disturbance``  v1's excitation, sensor noise and domain randomisation
``smahc_env.family``       the panel family of that randomisation (one FE panel per V_s, prestrain)
``smahc_env.sb3``          a stable-baselines3 ``VecEnv`` over it
``smahc_env.viz``          rerun recordings (optional ``rerun-sdk``)

The ``smahc`` command, the reproduction, the sweeps and the figures are the application
package :mod:`smahc` (issue 35). Their old paths here (``smahc_env.cli``,
``smahc_env.commands``, ``smahc_env.reproduce``, ``smahc_env.sweep``, ...) are deprecated
aliases for one release (:mod:`smahc_env._moved`); this ``__init__`` imports none of them.
"""

__all__: list[str] = ["DEFAULT_ENV_ID", "ENV_VERSIONS", "V2_ENV_ID", "env_version_kwargs"]

#: Keyword arguments that make each registered version (``gym.make`` merges them with the
#: caller's): v1 = v0's panel with the persistent excitation and the sensor noise of
#: :mod:`smahc_env.disturbance` (see the env docstring's version history).
ENV_VERSIONS: dict[str, dict] = {
    "smahc/PanelFlutter-v0": {},
    "smahc/PanelFlutter-v1": {"excitation": "default", "sensor_noise": "default"},
}
#: The SMA-hysteresis version (issue 34): its own class, :class:`smahc_env.env_v2.
#: PanelFlutterV2Env`, so it is not in :data:`ENV_VERSIONS` (whose versions are
#: ``PanelFlutterEnv`` keyword sets).
V2_ENV_ID = "smahc/PanelFlutter-v2"
#: The benchmark's environment.
DEFAULT_ENV_ID = "smahc/PanelFlutter-v1"


def env_version_kwargs(env_id: str | None = None, kwargs=None) -> dict:
    """The keyword arguments of ``env_id`` (default :data:`DEFAULT_ENV_ID`) updated by ``kwargs``.

    Raises
    ------
    solver.errors.SmahcInputError
        ``env_id`` is not a version of the panel-flutter environment.
    """
    eid = DEFAULT_ENV_ID if env_id is None else str(env_id)
    if eid not in ENV_VERSIONS:
        from solver.errors import SmahcInputError

        raise SmahcInputError("env_id", f"unknown environment {eid!r}; choose from "
                              f"{sorted(ENV_VERSIONS)}")
    out = dict(ENV_VERSIONS[eid])
    out.update(dict(kwargs or {}))
    return out


# --- Gymnasium environment registration ------------------------------------------------
# ``smahc/PanelFlutter-v0`` (entry points are strings: nothing heavy is imported here; the
# env modules, numba and the solver load on ``gym.make``). Registered only when gymnasium
# is installed; ``max_episode_steps`` = the default episode (4 s at 10 ms).
def _register_envs() -> None:
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # pragma: no cover - gymnasium is a dependency of the env only
        return
    if "smahc/PanelFlutter-v0" not in registry:
        register(
            id="smahc/PanelFlutter-v0",
            entry_point="smahc_env.env:PanelFlutterEnv",
            vector_entry_point="smahc_env.vector_env:PanelFlutterVectorEnv",
            max_episode_steps=400,
        )
    if "smahc/PanelFlutter-v1" not in registry:
        register(
            id="smahc/PanelFlutter-v1",
            entry_point="smahc_env.env:PanelFlutterEnv",
            vector_entry_point="smahc_env.vector_env:PanelFlutterVectorEnv",
            max_episode_steps=400,
            kwargs=dict(ENV_VERSIONS["smahc/PanelFlutter-v1"]),
        )
    if V2_ENV_ID not in registry:
        register(
            id=V2_ENV_ID,
            entry_point="smahc_env.env_v2:PanelFlutterV2Env",
            max_episode_steps=400,
        )


_register_envs()
# --- end of registration ----------------------------------------------------------------
