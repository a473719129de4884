"""agents: controllers for the smahc flutter-suppression environment (baselines, RL).

Importing this package imports nothing heavy (no gymnasium, torch or stable-baselines3).

Modules
-------
``agents.base``       the :class:`~agents.base.Controller` protocol (``reset(seed, info)``,
                      ``act(obs, info) -> action``) and action/temperature helpers
``agents.baselines``  ``none``, ``max``, ``scheduled`` (boundary-table gain scheduling with
                      lag anticipation), ``feedback`` (bang-bang on the sensor amplitude);
                      the registry of controller names (:data:`~agents.baselines.BASELINES`)
``agents.oracle``     ``oracle``: the least heating that safety allows, an LP per episode
                      with the future known (HiGHS)
``agents.mpc``        ``mpc`` / ``mpc-perfect``: receding horizon on the oracle's LP with a
                      causal (or a perfect) forecast of ``lambda``
``agents.causal_bound``  the least heating of any causal controller safe on every episode
                      (a lower bound, from the scenario's admissible continuations)
``agents.evaluate``   fixed-seed evaluation (flutter-free fraction, amplitudes, heating
                      energy, time beyond ``lambda_cr``)
``agents.benchmark``  several controllers on the same seeds: the table, JSON and plots
``agents.saved``      a saved agent as a controller (``agent.json``, observation
                      statistics, the policy): ``ppo-default``, ``sac-default``,
                      ``ppo-lagrangian`` in ``agents/models`` or a run directory of
                      ``smahc train``
``agents.sb3``        PPO / SAC / PPO-Lagrangian training on the native vector env (writes
                      saved agents)
``agents.lagrangian``  PPO-Lagrangian's dual side: the penalised reward ``r - nu c`` on
                      ``info["cost"]`` and the multiplier's projected step per rollout
``agents.hyperparams``  default TOML hyperparameters (``ppo.toml``, ``sac.toml``,
                      ``ppo-lagrangian.toml``)
"""
