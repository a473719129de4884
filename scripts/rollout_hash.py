"""sha256 of seeded rollouts of the default observations (a bit-identity check across commits).

Usage::

    python scripts/rollout_hash.py [--cache DIR]

The 4 x 4 panel of ``tests/conftest.py`` (``heating_kw``'s mesh and table), for v0, v1, v1
``test-actuator`` and v1 ``test``: 2 episodes (seeds 0, 1) x 50 steps of uniformly random
actions (numpy generator seed 0), hashing the observations, rewards, terminated, truncated
flags and every info key but ``cost`` (sorted, ``repr`` of floats); then 60 steps of a 2-env
vector env of v1 (``reset(seed=0)``). Prints one line per case: its name and digest.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def _kw(cache):
    return dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4},
                table={"dT": (0.0, 10.0, 20.0)}, cache=cache)


def _upd(h, x):
    import numpy as np

    if isinstance(x, np.ndarray) and x.dtype == object:
        h.update(repr(x.tolist()).encode())
    elif isinstance(x, np.ndarray):
        h.update(np.ascontiguousarray(x).tobytes())
    elif isinstance(x, dict):
        for k in sorted(x):
            if k == "cost" or k == "_cost":
                continue
            h.update(k.encode())
            _upd(h, x[k])
    else:
        h.update(repr(x).encode())


def single(env_id: str, extra: dict, cache) -> str:
    import gymnasium as gym
    import numpy as np

    import smahc_env  # noqa: F401  (registers the ids)

    env = gym.make(env_id, **_kw(cache), **extra).unwrapped
    rng = np.random.default_rng(0)
    h = hashlib.sha256()
    for ep in range(2):
        obs, info = env.reset(seed=ep)
        _upd(h, obs)
        _upd(h, info)
        for _ in range(50):
            obs, r, te, tr, info = env.step(rng.uniform(-1, 1, size=1))
            for x in (obs, r, te, tr, info):
                _upd(h, x)
            if te or tr:
                break
    env.close()
    return h.hexdigest()


def vector(cache) -> str:
    import numpy as np

    from smahc_env import env_version_kwargs
    from smahc_env.vector_env import PanelFlutterVectorEnv

    kw = env_version_kwargs("smahc/PanelFlutter-v1", _kw(cache))
    env = PanelFlutterVectorEnv(num_envs=2, **kw)
    rng = np.random.default_rng(0)
    h = hashlib.sha256()
    obs, info = env.reset(seed=0)
    _upd(h, obs)
    for _ in range(60):
        obs, r, te, tr, info = env.step(rng.uniform(-1, 1, size=(2, 1)))
        for x in (obs, r, te, tr):
            _upd(h, x)
        _upd(h, {k: v for k, v in info.items() if k not in ("final_obs", "final_info")})
    env.close()
    return h.hexdigest()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cache", default=None)
    a = ap.parse_args(argv)
    cache = a.cache if a.cache else True
    for name, env_id, extra in (("v0", "smahc/PanelFlutter-v0", {}),
                                ("v1", "smahc/PanelFlutter-v1", {}),
                                ("v1 test-actuator", "smahc/PanelFlutter-v1",
                                 {"randomization": "test-actuator"}),
                                ("v1 test", "smahc/PanelFlutter-v1", {"randomization": "test"})):
        print(f"{name}: {single(env_id, extra, cache)}", flush=True)
    print(f"v1 vector (2 envs): {vector(cache)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
