"""Train SAC / PPO with the shield in the loop and the estimated damping in the observation.

Usage::

    python scripts/train_identifying_agents.py --algo sac          # 319,920 steps
    python scripts/train_identifying_agents.py --algo ppo          # 721,920 steps
    python scripts/train_identifying_agents.py --algo sac --ship-only

The algorithm's shipped hyperparameters (``agents/hyperparams/<algo>.toml``, seed 0) with:
``randomization = "train"``, the observation of the default agent plus ``"damping"``
(:mod:`agents.estimator`), ``shield = true`` (every control interval's action raised to the
member-robust floor's, :mod:`agents.shielded`), the default agents' step counts (what 15
minutes gave them on the idle machine) and no wall-clock limit (``--time-limit 0``: the
result does not depend on the machine's load); the periodic evaluation on 10 episodes (seeds
5000.., ``train`` panels, shielded) every ``--eval-freq`` steps selects ``best/``. The model
is installed as ``agents/models/<algo>-shield-damping.{zip,norm.json,json}``; its JSON records
the seeds, hyperparameters, the run and the command that reproduces it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

#: the default agents' step counts (agents/models/<algo>-default.json, "run.timesteps")
STEPS = {"sac": 319_920, "ppo": 721_920}


def config(algo: str, timesteps: int | None = None, eval_freq: int = 40_000,
           eval_episodes: int = 10, n_envs: int | None = None, env_extra: dict | None = None,
           structure: str | None = None, time_limit_minutes: float | None = None):
    from agents.sb3 import load_train_config

    base = load_train_config(algo=algo)
    env = dict(base.env)
    env["observation"] = [*env.get("observation", ["sensors", "temperature", "lambda"]),
                          "damping"]
    env["randomization"] = "train"
    env.update(env_extra or {})
    from dataclasses import replace

    cfg = base.replace(timesteps=int(timesteps or STEPS[algo]), env=env, shield=True,
                       n_envs=n_envs, structure=structure,
                       eval={"freq": int(eval_freq), "episodes": int(eval_episodes),
                             "seed": 5000},
                       checkpoint={"freq": int(eval_freq)})
    # TrainConfig.replace skips None values: no wall-clock limit unless one is asked for
    return replace(cfg, time_limit_minutes=time_limit_minutes)


def ship(run_dir: Path, algo: str, models_dir: Path, cmd: str, name: str | None = None) -> Path:
    src = run_dir / "best" if (run_dir / "best" / "agent.json").is_file() else run_dir / "final"
    meta = json.loads((src / "agent.json").read_text())
    res = json.loads((run_dir / "train_result.json").read_text())
    name = name or f"{algo}-shield-damping"
    models_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / "model.zip", models_dir / f"{name}.zip")
    shutil.copyfile(src / "obs_norm.json", models_dir / f"{name}.norm.json")
    meta.update({"name": name, "model": f"{name}.zip", "obs_norm": f"{name}.norm.json",
                 "selected": src.name, "reproduce": cmd + f"  # then take {src.name}/",
                 "evaluate_with": "Shield(agent, FloorController.from_env(env)) "
                                  "(scripts/evaluate_identifying.py)",
                 "run": {k: res[k] for k in ("timesteps", "requested_timesteps", "stopped_by",
                                             "wall_time", "best")}})
    meta.pop("vecnormalize", None)
    out = models_dir / f"{name}.json"
    out.write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--algo", choices=("ppo", "sac"), default="sac")
    ap.add_argument("--timesteps", type=int, default=None)
    ap.add_argument("--eval-freq", type=int, default=40_000)
    ap.add_argument("--out-root", default=str(REPO / "out" / "identifying-agents"))
    ap.add_argument("--models-dir", default=str(REPO / "agents" / "models"))
    ap.add_argument("--structure", choices=("direct", "standby"), default=None,
                    help="default: the algorithm's TOML (standby)")
    ap.add_argument("--time-limit", type=float, default=None,
                    help="minutes (default: none; exploratory runs only)")
    ap.add_argument("--name", default=None, help="run and model name (default <algo>)")
    ap.add_argument("--ship-only", action="store_true")
    ap.add_argument("--no-ship", action="store_true")
    a = ap.parse_args(argv)
    import torch

    from agents.sb3 import train

    torch.set_num_threads(1)
    run_dir = Path(a.out_root) / (a.name or a.algo)
    cmd = f"python scripts/train_identifying_agents.py --algo {a.algo}"
    if a.structure:
        cmd += f" --structure {a.structure}"
    if a.time_limit:
        cmd += f" --time-limit {a.time_limit:g}"
    if a.name:
        cmd += f" --name {a.name}"
    if a.timesteps:
        cmd += f" --timesteps {a.timesteps}"
    if a.eval_freq != 40_000:
        cmd += f" --eval-freq {a.eval_freq}"
    if not a.ship_only:
        cfg = config(a.algo, a.timesteps, a.eval_freq, structure=a.structure,
                     time_limit_minutes=a.time_limit)
        res = train(cfg, run_dir, progress=True)
        print(json.dumps({"timesteps": res.timesteps, "wall_time": res.wall_time,
                          "best": res.best}, indent=1), flush=True)
    if not a.no_ship:
        name = f"{a.name}-shield-damping" if a.name else None
        print("shipped", ship(run_dir, a.algo, Path(a.models_dir), cmd, name), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
