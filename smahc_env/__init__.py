"""smahc_env: the ``smahc`` command line and (later) the Gymnasium flutter-suppression benchmark.

Importing this package is light: it imports neither gymnasium nor the solver's FE modules.

Modules
-------
``smahc_env.cli``        the ``smahc`` command (``main(argv) -> int``)
``smahc_env.commands``   its subcommands and shared argument helpers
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
