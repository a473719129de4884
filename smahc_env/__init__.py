"""smahc_env: the ``smahc`` command line and (later) the Gymnasium flutter-suppression benchmark.

Importing this package is light: it imports neither gymnasium nor the solver's FE modules.

Modules
-------
``smahc_env.cli``        the ``smahc`` command (``main(argv) -> int``)
``smahc_env.commands``   its subcommands and shared argument helpers
"""

__all__: list[str] = []

# --- Gymnasium environment registration ------------------------------------------------
# RESERVED: the environment's owner registers the Gymnasium ids here, e.g.
#     from gymnasium.envs.registration import register
#     register(id="smahc/PanelFlutter-v0", entry_point="smahc_env.env:PanelFlutterEnv")
# Keep gymnasium imports inside this block so that the CLI stays fast to start.
# --- end of registration ----------------------------------------------------------------
