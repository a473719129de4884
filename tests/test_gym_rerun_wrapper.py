"""Tests of the rerun Gymnasium wrapper (``smahc_env.viz.gym_wrapper``).

Episodes of a tiny panel (4 x 4 FE mesh, 6 modes, 50 ms episodes) are recorded and the
``.rrd`` read back with rerun's own reader (``rerun.chunk.RrdReader``, as in
``tests/test_rerun_logger.py``); expected values come from the environment's own
state captured by the test at every step and the documented display rule
``z = (z_per_h / h) (w_o + w)``, not from the wrapper.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from smahc_env.viz import rerun_available

pytestmark = pytest.mark.skipif(
    not rerun_available() or os.environ.get("RERUN", "").lower() in ("0", "off", "false", "no"),
    reason="rerun-sdk is not installed (optional 'smahc[viz]' extra) or disabled by RERUN=off",
)

TINY = {"config_overrides": {"mesh.nx": 4, "mesh.ny": 4}, "n_modes": 6, "episode_time": 0.05,
        "perturbation": 0.3}
Z_PER_H = 0.02


def _chunks(path, entity):
    from rerun.chunk import RrdReader

    return [c for c in RrdReader(path).store().stream() if c.entity_path == "/" + entity]


def _rows(path, entity, component, timeline="step"):
    """(timeline values, row arrays) of a temporal component, sorted by ``timeline``."""
    keys, rows = [], []
    for c in _chunks(path, entity):
        if c.is_static:
            continue
        rb = c.to_record_batch()
        if component not in rb.schema.names:
            continue
        tcol = rb.column(timeline).to_numpy().astype(np.int64)
        col = rb.column(component)
        for r in range(rb.num_rows):
            cell = col[r].values
            if cell is None:
                continue
            flat = cell.flatten() if hasattr(cell, "flatten") else cell
            keys.append(int(tcol[r]))
            rows.append(np.asarray(flat.to_numpy(zero_copy_only=False)))
    order = np.argsort(keys, kind="stable")
    return np.array(keys)[order], [rows[i] for i in order]


def _run(tmp_path, *, episodes=2, mesh_every=1, name="run.rrd"):
    from smahc_env.env import PanelFlutterEnv
    from smahc_env.viz.gym_wrapper import RerunRecorderWrapper

    env = PanelFlutterEnv(**TINY)
    rom = env.rom
    path = tmp_path / name
    wrapped = RerunRecorderWrapper(env, path, mesh_every=mesh_every, z_per_h=Z_PER_H,
                                   color_limit=0.5 * rom.h)
    seen = {"T": [], "lambda": [], "w": [], "episode": []}

    def record(info, ep):
        seen["T"].append(info["T"])
        seen["lambda"].append(info["lambda"])
        seen["w"].append(env.core.deflection(0) * rom.h)
        seen["episode"].append(ep)

    for ep in range(episodes):
        _, info = wrapped.reset(seed=ep)
        record(info, ep)
        done = False
        while not done:
            _, _, term, trunc, info = wrapped.step(np.array([0.5], dtype=np.float32))
            record(info, ep)
            done = term or trunc
    summary = wrapped.finish()
    wrapped.close()
    return path, summary, seen, rom


def test_wrapper_writes_frames_series_and_paths(tmp_path):
    """Two 5-step episodes: 2 x (1 reset + 5 steps) = 12 mesh frames on ``panel/deformed``
    and 12 rows of every series; the entity paths are the documented ones; the step
    timeline runs 0..11 and the episode timeline is 0 then 1.

    Reference values: the temperatures and ``lambda`` the environment reported (exact, as
    float64 scalars) and the vertex heights ``z = (z_per_h / h) (w_o + w)`` of the
    deflection the environment held at each step (``w_o = 0``: flat plate), float32.
    """
    path, summary, seen, rom = _run(tmp_path)
    assert summary.status == "written" and path.is_file()
    assert summary.n_mesh_frames == 12
    from rerun.chunk import RrdReader

    paths = {c.entity_path.lstrip("/") for c in RrdReader(path).store().stream()}
    expected = {"panel", "panel/deformed", "panel/initial_shape", "panel/legend"} | {
        f"series/{k}" for k in ("T", "T_cmd", "T_amb", "lambda", "lambda_cr",
                                "flutter_margin", "amplitude", "heating", "action", "reward")}
    assert expected <= paths
    steps, vals = _rows(path, "series/T", "Scalars:scalars")
    np.testing.assert_array_equal(steps, np.arange(12))
    np.testing.assert_array_equal(np.concatenate(vals), seen["T"])
    _, lam = _rows(path, "series/lambda", "Scalars:scalars")
    np.testing.assert_array_equal(np.concatenate(lam), seen["lambda"])
    eps, _ = _rows(path, "series/T", "Scalars:scalars", timeline="episode")
    np.testing.assert_array_equal(np.sort(eps), seen["episode"])
    _, act = _rows(path, "series/action", "Scalars:scalars")
    assert len(act) == 10 and np.allclose(np.concatenate(act), 0.5)  # steps only

    msteps, pos = _rows(path, "panel/deformed", "Mesh3D:vertex_positions")
    np.testing.assert_array_equal(msteps, np.arange(12))
    assert rom.H == 0.0
    for k, p in enumerate(pos):
        z = p.reshape(-1, 3)[:, 2]
        np.testing.assert_allclose(z, ((Z_PER_H / rom.h) * seen["w"][k]).ravel()
                                   .astype(np.float32), rtol=1e-6, atol=1e-9)
    assert np.max(np.abs(pos[0].reshape(-1, 3)[:, 2])) > 0  # the perturbation shows


def test_mesh_every_decimates_frames_not_series(tmp_path):
    """``mesh_every = 2``: mesh frames on even steps only (6 of 12), series on every step."""
    path, summary, _, _ = _run(tmp_path, mesh_every=2)
    assert summary.n_mesh_frames == 6
    msteps, _ = _rows(path, "panel/deformed", "Mesh3D:vertex_positions")
    np.testing.assert_array_equal(msteps, np.arange(0, 12, 2))
    steps, _ = _rows(path, "series/lambda", "Scalars:scalars")
    assert steps.size == 12


def test_abort_leaves_nothing_and_steps_after_finish_are_ignored(tmp_path):
    """``abort()`` writes nothing at ``path``; after ``finish()`` the env still steps."""
    from smahc_env.env import PanelFlutterEnv
    from smahc_env.viz.gym_wrapper import RerunRecorderWrapper

    env = PanelFlutterEnv(**TINY)
    path = tmp_path / "aborted.rrd"
    w = RerunRecorderWrapper(env, path)
    w.reset(seed=0)
    w.step(np.array([0.0], dtype=np.float32))
    assert w.abort().status == "aborted"
    assert not path.exists()
    assert not any(p.name.startswith(".aborted.rrd") for p in tmp_path.iterdir())
    w.reset(seed=1)
    w.step(np.array([0.0], dtype=np.float32))  # no recording, no error
    import gymnasium as gym

    with pytest.raises(ValueError, match="env"):
        RerunRecorderWrapper(gym.make("CartPole-v1"), tmp_path / "x.rrd")
