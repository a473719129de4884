"""sha256 of seeded v0 / v1 rollouts on the 4 x 4 panel (bit-identity across commits).

Usage::

    PYTHONPATH=<tree> python scripts/env_hashes.py [--cache DIR]

Per version: 2 episodes (seeds 3, 4) x 50 steps of uniform random actions
(``np.random.default_rng(1)``), hashing the observations, rewards, terminated, truncated
and every info item (sorted ``repr``), on the tiny panel of tests/test_env_v1.py (4 x 4,
table dT = 0, 10, 20 C, ``T_max`` 41 C). Run it with ``PYTHONPATH`` on two trees to
compare them; prints one JSON object.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile

import numpy as np


def rollout_hash(env, seeds=(3, 4), n=50) -> str:
    h = hashlib.sha256()
    for s in seeds:
        rng = np.random.default_rng(1)
        obs, info = env.reset(seed=s)
        h.update(np.asarray(obs).tobytes())
        h.update(repr(sorted(info.items())).encode())
        for _ in range(n):
            obs, r, te, tr, info = env.step(rng.uniform(-1, 1, 1))
            h.update(np.asarray(obs).tobytes())
            h.update(np.float64(r).tobytes())
            h.update(bytes([bool(te), bool(tr)]))
            h.update(repr(sorted(info.items())).encode())
            if te or tr:
                break
    return h.hexdigest()


def main(argv=None) -> int:
    import smahc_env
    from smahc_env.env import PanelFlutterEnv

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default=None, help="cache directory (default: a new temporary one)")
    a = ap.parse_args(argv)
    cache = a.cache or tempfile.mkdtemp(prefix="smahc-hash-")
    tiny = dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, table={"dT": (0.0, 10.0, 20.0)},
                T_max=41.0, episode_time=0.5, cache=cache)
    out = {}
    for vid in ("smahc/PanelFlutter-v0", "smahc/PanelFlutter-v1"):
        env = PanelFlutterEnv(**smahc_env.env_version_kwargs(vid, tiny))
        out[vid] = rollout_hash(env)
        env.close()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
