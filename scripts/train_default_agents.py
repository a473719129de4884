"""Train the shipped agents (``ppo-default``, ``sac-default``, ``ppo-lagrangian``) and install them.

Usage::

    python scripts/train_default_agents.py                 # both, default budgets
    python scripts/train_default_agents.py --algo ppo      # one
    python scripts/train_default_agents.py --algo ppo --no-ship
    python scripts/train_default_agents.py --algo ppo-lagrangian   # the constrained baseline

Each algorithm is trained with its default hyperparameters
(``agents/hyperparams/<algo>.toml``: 15 min wall-clock limit, seed 0) exactly as
``smahc train --algo <algo> --out out/default-agents/<algo>`` would; the model selected
by the periodic evaluation on the held-out seeds 5000.. (``best/``) is then copied into
``agents/models/<algo>-default.{zip,norm.json,json}`` (``ppo-lagrangian``:
``agents/models/ppo-lagrangian.*``; its budget is the default PPO run's 721 920 steps with
no wall-clock limit, ``agents/hyperparams/ppo-lagrangian.toml``). The JSON records the training run,
the selected checkpoint, the wall time and the command that reproduces it (with the
steps the time limit allowed: a time-limited run is reproduced by that step count, without
the limit).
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


def ship(run_dir: Path, algo: str, models_dir: Path, script_cmd: str) -> Path:
    """Copy ``run_dir/best`` (or ``final``) to ``models_dir/<name>.*`` (:func:`shipped_name`);
    the json path."""
    from agents.sb3 import TrainConfig, reproduce_command

    src = run_dir / "best" if (run_dir / "best" / "agent.json").is_file() else run_dir / "final"
    meta = json.loads((src / "agent.json").read_text())
    train_res = json.loads((run_dir / "train_result.json").read_text())
    name = shipped_name(algo)
    models_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / "model.zip", models_dir / f"{name}.zip")
    shutil.copyfile(src / "obs_norm.json", models_dir / f"{name}.norm.json")
    meta.update({
        "name": name, "model": f"{name}.zip", "obs_norm": f"{name}.norm.json",
        "selected": src.name, "reproduce_script": script_cmd,
        "reproduce_note": ("'reproduce' reruns the same steps without the wall-clock limit "
                           "(deterministic on CPU with the same code: see git_commit, "
                           "rom_key); 'reproduce_script' reruns the default 15-minute "
                           "budget, whose step count depends on the machine"),
        "reproduce": reproduce_command(
            TrainConfig(**meta["config"]), f"out/default-agents/{algo}",
            train_res["timesteps"] if train_res["stopped_by"] == "time_limit" else None)
        + f"  # then take {src.name}/",
        "run": {k: train_res[k] for k in ("timesteps", "requested_timesteps", "stopped_by",
                                          "wall_time", "best")},
    })
    if (run_dir / "lagrangian.json").is_file():  # the multiplier over the whole run
        meta["lagrangian_run"] = json.loads((run_dir / "lagrangian.json").read_text())
    meta.pop("vecnormalize", None)
    out = models_dir / f"{name}.json"
    out.write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return out


def shipped_name(algo: str) -> str:
    """``ppo-default``, ``sac-default``; the constrained baseline keeps its algorithm's name."""
    return algo if algo == "ppo-lagrangian" else f"{algo}-default"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--algo", nargs="+", choices=("ppo", "sac", "ppo-lagrangian"),
                    default=["ppo", "sac"])
    ap.add_argument("--out-root", default=str(REPO / "out" / "default-agents"))
    ap.add_argument("--models-dir", default=str(REPO / "agents" / "models"))
    ap.add_argument("--no-ship", action="store_true", help="train only")
    ap.add_argument("--ship-only", action="store_true", help="install existing runs only")
    args = ap.parse_args(argv)

    from agents.sb3 import load_train_config, train

    for algo in args.algo:
        run_dir = Path(args.out_root) / algo
        if not args.ship_only:
            cfg = load_train_config(algo=algo)
            res = train(cfg, run_dir, progress=True)
            print(json.dumps({"algo": algo, "timesteps": res.timesteps,
                              "stopped_by": res.stopped_by, "wall_time": res.wall_time,
                              "best": res.best}, indent=1), flush=True)
        if not args.no_ship:
            script_cmd = f"python scripts/train_default_agents.py --algo {algo}"
            print("shipped", ship(run_dir, algo, Path(args.models_dir), script_cmd), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
