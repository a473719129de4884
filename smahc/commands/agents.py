"""Controller commands: ``smahc train``, ``smahc evaluate``, ``smahc benchmark``.

``smahc train --algo ppo|sac|ppo-lagrangian --out DIR [--timesteps N] [--seed S]
[--config FILE.toml] [--n-envs K] [--time-limit MIN] [--structure direct|standby]
[--parallel | --serial] [--no-progress] [--json]``
    Train a stable-baselines3 agent on the native vector environment
    (:func:`agents.sb3.train`): hyperparameters from ``FILE.toml`` (default
    ``agents/hyperparams/<algo>.toml``), command-line values override it; ``N`` counts
    environment control steps summed over the panels; ``--time-limit 0`` removes the
    file's wall-clock limit. Writes ``DIR/final``, ``DIR/best``, ``DIR/checkpoints/``
    (each: ``model.zip``, ``vecnormalize.pkl``, ``obs_norm.json``, ``agent.json``) and
    ``DIR/evaluations.json`` (``ppo-lagrangian``: also ``DIR/lagrangian.json``, the
    multiplier and the cost per rollout); a tqdm bar on stderr.

``smahc evaluate --controller NAME|PATH [--episodes K] [--seed S] [--rrd FILE]
[--env-id ID] [--env JSON] [--randomization R] [--threshold A] [--transient T] [--json]``
    Run ``K`` episodes from seeds ``S, S + 1, ...`` (:func:`agents.evaluate.evaluate`) of
    ``ID`` (default ``smahc/PanelFlutter-v1``; ``--env`` on top of its parameters):
    ``{"flutter_free_fraction", "mean_amplitude_over_h", "max_amplitude_over_h",
    "heating_energy", "time_beyond_lambda_cr", "episodes", ..., "heating_over_oracle"
    (mean of the per-episode ratios), "oracle_heating_energy", "flutter_free_ci95"}``.
    ``NAME``: ``none``, ``max``, ``scheduled``, ``scheduled-standby``, ``feedback``,
    ``oracle``, ``mpc``, ``mpc-perfect``, ``mpc-structure``, ``ppo-default``,
    ``sac-default``, ``ppo-lagrangian``; ``PATH``: a training directory or its
    ``agent.json``. ``--rrd`` records the first episode.
    ``--randomization train|test|train-actuator|test-actuator``: per-episode domain
    randomisation (``test``: the held-out distribution of lag, ``T_amb`` offset and panel,
    :mod:`smahc_env.disturbance`); the summary's ``randomization`` says which.

``smahc benchmark --out DIR [--episodes K] [--seed S] [--controllers A,B,...] [--env-id ID]
[--env JSON] [--randomization R] [--rrd RRD_DIR] [--no-causal-bound] [--json]``
    Every controller on the same seeds; ``DIR/benchmark.md``, ``benchmark.json`` and
    plots (temperature, ``lambda`` with ``lambda_cr(T(t))``, amplitude); ``--rrd``
    records the first episode of each to ``RRD_DIR/benchmark.rrd`` (one viewer).
    With ``--randomization`` every row says so (``mpc (randomised: test)``). The table
    ends with the row ``causal bound`` (:mod:`agents.causal_bound`).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace

from smahc.commands import add_command, finite_float, int_at_least, positive_float

__all__ = ["register"]


def _nonneg(text: str) -> float:
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {text!r})")
    return v


def _env_json(text: str) -> dict:
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not valid JSON ({exc.msg})") from None
    if not isinstance(d, dict):
        raise argparse.ArgumentTypeError("must be a JSON object of environment parameters")
    return d


def _criteria(args):
    from agents.evaluate import FlutterCriteria

    return FlutterCriteria(amplitude_threshold=args.threshold, transient=args.transient)


# ----------------------------------------------------------------------------- train
def _train(args) -> dict:
    from agents.sb3 import load_train_config, train

    tl = args.time_limit
    over = {"timesteps": args.timesteps, "seed": args.seed, "n_envs": args.n_envs,
            "structure": args.structure}
    cfg = load_train_config(args.config, algo=args.algo, **over)
    if tl is not None:  # 0: no wall-clock limit
        cfg = replace(cfg, time_limit_minutes=tl if tl > 0 else None)
    if args.parallel is not None:
        cfg = cfg.replace(parallel=args.parallel)
    res = train(cfg, args.out, progress=not args.no_progress)
    d = res.to_dict()
    d["algo"] = cfg.algo
    return d


def _human_train(r: dict) -> str:
    lines = [f"trained {r['algo']}: {r['timesteps']} control steps in {r['wall_time']:.0f} s "
             f"(stopped by {r['stopped_by']})", f"final model: {r['final_dir']}"]
    if r.get("best"):
        b = r["best"]
        lines.append(f"best ({r['best_dir']}): flutter-free {b['flutter_free_fraction']:.2f}, "
                     f"heating {b['heating_energy']:.1f} C s at {b['timesteps']} steps")
    lines.append(f"reproduce: {r['reproduce']}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- evaluate
def _evaluate(args) -> dict:
    from agents.evaluate import evaluate

    res = evaluate(args.controller, episodes=args.episodes, seed=args.seed,
                   env_kwargs=_env_kwargs(args), criteria=_criteria(args), rrd=args.rrd,
                   progress=not args.json, env_id=args.env_id)
    d = res.summary()
    if res.rrd is not None:
        d["rrd"] = res.rrd
    return d


def _word(v, fmt: str, none: str = "n/a") -> str:
    """``v`` formatted, or the word ``none`` for a missing (None / NaN) value."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return format(v, fmt)


def _ratio_text(r: dict) -> str:
    """The heating ratio to the oracle, or why there is none."""
    o = r.get("oracle_heating_energy")
    if o is None or (isinstance(o, float) and not math.isfinite(o)):
        return "n/a (no oracle)"
    v = r.get("heating_over_oracle")
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a (oracle heats nothing)" if o == 0 else "n/a"
    ci = r.get("heating_over_oracle_ci95") or [None, None]
    txt = f"{v:.2f} (mean of episodes"
    if all(isinstance(x, float) and math.isfinite(x) for x in ci):
        txt += f"; 95 % CI [{ci[0]:.2f}, {ci[1]:.2f}]"
    return txt + ")"


def _human_evaluate(r: dict) -> str:
    s = (f"{r['controller']}: {r['episodes']} episodes from seed {r['seed']}\n"
         f"  flutter-free fraction  {_word(r['flutter_free_fraction'], '.3f')}\n"
         f"  mean amplitude / h     {_word(r['mean_amplitude_over_h'], '.4g')}\n"
         f"  max amplitude / h      {_word(r['max_amplitude_over_h'], '.4g')}\n"
         f"  heating energy         {_word(r['heating_energy'], '.2f')} C s\n"
         f"  oracle heating         "
         f"{_word(r['oracle_heating_energy'], '.2f', 'n/a (no oracle)')}"
         f"{'' if not _finite(r['oracle_heating_energy']) else ' C s'}\n"
         f"  heating / oracle       {_ratio_text(r)}\n"
         f"  time beyond lambda_cr  {_word(r['time_beyond_lambda_cr'], '.3f')} s\n"
         f"  episode ends           {r['ends']}")
    if r.get("rrd"):
        s += f"\n  recording              {r['rrd']['path']}"
    return s


def _finite(v) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)


# ----------------------------------------------------------------------------- benchmark
def _benchmark(args) -> dict:
    from agents.benchmark import benchmark

    names = [c.strip() for c in args.controllers.split(",") if c.strip()] \
        if args.controllers else None
    return benchmark(names, out_dir=args.out, episodes=args.episodes, seed=args.seed,
                     env_kwargs=_env_kwargs(args), criteria=_criteria(args),
                     progress=not args.json, rrd=args.rrd, env_id=args.env_id,
                     causal_bound=not args.no_causal_bound)


def _human_benchmark(r: dict) -> str:
    files = r["files"] + ([r["rrd"]] if r.get("rrd") else [])
    notes = "".join(f"\n{n}" for n in r.get("notes", ()))
    return f"{r['table']}{notes}\n\nwrote {', '.join(files)}"


# ----------------------------------------------------------------------------- register
def _eval_args(p, default_episodes: int) -> None:
    from agents.evaluate import DEFAULT_EVAL_SEED

    p.add_argument("--episodes", type=int_at_least(1), default=default_episodes,
                   help=f"episodes (default {default_episodes})")
    p.add_argument("--seed", type=int_at_least(0), default=DEFAULT_EVAL_SEED,
                   help=f"first seed (default {DEFAULT_EVAL_SEED})")
    p.add_argument("--env", type=_env_json, default=None, metavar="JSON",
                   help='environment parameters, e.g. \'{"episode_time": 1.0}\'')
    p.add_argument("--threshold", type=positive_float, default=0.1,
                   help="flutter-free amplitude threshold (units of h, default 0.1)")
    p.add_argument("--transient", type=_nonneg, default=0.5,
                   help="initial time not counted in the amplitude (s, default 0.5)")
    from smahc_env import DEFAULT_ENV_ID, ENV_VERSIONS

    p.add_argument("--env-id", default=DEFAULT_ENV_ID, choices=sorted(ENV_VERSIONS),
                   dest="env_id", help=f"environment version (default {DEFAULT_ENV_ID})")
    p.add_argument("--randomization", default=None,
                   choices=("train", "test", "train-actuator", "test-actuator"),
                   help="domain randomisation of the lag, T_amb and the panel (V_s, "
                   "prestrain); test: the held-out distribution (smahc_env.disturbance)")


def _env_kwargs(args) -> dict | None:
    """``--env`` with ``--randomization`` on top."""
    if args.randomization is None:
        return args.env
    return {**(args.env or {}), "randomization": args.randomization}


def register(subparsers) -> None:
    p = add_command(subparsers, "train", func=_train, human=_human_train, kernels=True,
                    help="train a PPO/SAC agent (stable-baselines3) on the vector env")
    p.add_argument("--algo", choices=("ppo", "sac", "ppo-lagrangian"), required=True,
                   help="ppo-lagrangian: PPO on r - nu * info['cost'] with the dual step per "
                   "rollout (agents.lagrangian)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--timesteps", type=int_at_least(1), default=None,
                   help="environment control steps over all panels (default: the config's)")
    p.add_argument("--seed", type=int_at_least(0), default=None)
    p.add_argument("--config", default=None, help="hyperparameter TOML (default: "
                   "agents/hyperparams/<algo>.toml)")
    p.add_argument("--n-envs", type=int_at_least(1), default=None, dest="n_envs")
    p.add_argument("--time-limit", type=_nonneg, default=None, dest="time_limit",
                   help="wall-clock limit in minutes (0: none; default: the config's)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--parallel", dest="parallel", action="store_const", const=True,
                   default=None, help="threaded vector kernel")
    g.add_argument("--serial", dest="parallel", action="store_const", const=False,
                   help="single-threaded vector kernel")
    p.add_argument("--structure", choices=("direct", "standby"), default=None,
                   help="direct: the policy commands the temperature; standby: it commands "
                   "the stand-by temperature of the model-based scheduler (default: the "
                   "config's, else direct)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = add_command(subparsers, "evaluate", func=_evaluate, human=_human_evaluate,
                    kernels=True,
                    help="evaluate a controller on fixed seeds")
    p.add_argument("--controller", required=True,
                   help="none, max, scheduled, scheduled-standby, feedback, oracle, mpc, "
                   "mpc-perfect, mpc-structure, ppo-default, sac-default, ppo-lagrangian, or a "
                   "training directory / agent.json")
    _eval_args(p, 20)
    from smahc_env.viz import rrd_dir_arg, rrd_file_arg

    p.add_argument("--rrd", default=None, type=rrd_file_arg,
                   help="record the first episode to this .rrd")

    p = add_command(subparsers, "benchmark", func=_benchmark, human=_human_benchmark,
                    kernels=True,
                    help="every controller on the same seeds: table and plots")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--controllers", default=None,
                   help="comma-separated names/paths (default: all baselines and shipped agents)")
    _eval_args(p, 20)
    p.add_argument("--rrd", default=None, metavar="DIR", type=rrd_dir_arg,
                   help="record the first episode of every controller (same seed) to "
                   "DIR/benchmark.rrd, side by side in one viewer")
    p.add_argument("--no-causal-bound", action="store_true", dest="no_causal_bound",
                   help="leave out the row 'causal bound' (the least heating of any causal "
                   "controller safe on every episode; ~2 s per episode)")
