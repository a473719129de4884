"""smahc_env: the Gymnasium flutter-suppression benchmark and the ``smahc`` command line.

Importing this package registers ``smahc/PanelFlutter-v0`` with Gymnasium (it imports
``gymnasium.envs.registration``, about 60 ms); numba, the solver, torch and
stable-baselines3 load only on ``gym.make``.

Modules
-------
``smahc_env.env``          ``PanelFlutterEnv`` (the env docstring has spaces, reward, versions)
``smahc_env.vector_env``   the native vector env on the batched Newmark kernel
``smahc_env.sb3``          a stable-baselines3 ``VecEnv`` over it
``smahc_env.cli``          the ``smahc`` command (``main(argv) -> int``)
``smahc_env.commands``     its subcommands and shared argument helpers
``smahc_env.viz``          rerun recordings (optional ``rerun-sdk``)
"""

__all__: list[str] = []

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


_register_envs()
# --- end of registration ----------------------------------------------------------------
