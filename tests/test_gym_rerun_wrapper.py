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


def test_sensor_and_amplitude_series(tmp_path):
    """``series/sensor_k`` is ``w/h`` of the environment's deflection at sensor ``k``'s
    nearest FE node (the env's own ``sensor_positions``), ``series/motion_peak`` the env's
    ``info["motion_peak"]`` and ``series/flutter_free_threshold`` the constant 0.1."""
    from smahc_env.env import PanelFlutterEnv
    from smahc_env.viz.gym_wrapper import RerunRecorderWrapper

    env = PanelFlutterEnv(**TINY)
    rom = env.rom
    path = tmp_path / "sensors.rrd"
    wrapped = RerunRecorderWrapper(env, path)
    ny1, nx1, _ = rom.w_nodes.shape
    x, y = np.linspace(0, rom.a, nx1), np.linspace(0, rom.b, ny1)
    nodes = [(int(np.argmin(abs(y - sy))), int(np.argmin(abs(x - sx))))
             for sx, sy in env.sensor_positions]
    seen, peaks = [], []
    _, info = wrapped.reset(seed=2)
    seen.append([env.core.deflection(0)[j, i] for j, i in nodes])
    for _ in range(5):
        _, _, _, _, info = wrapped.step(np.array([0.0], dtype=np.float32))
        seen.append([env.core.deflection(0)[j, i] for j, i in nodes])
        peaks.append(info["motion_peak"])
    wrapped.close()
    seen = np.array(seen)
    for k in range(len(nodes)):
        _, vals = _rows(path, f"series/sensor_{k}", "Scalars:scalars")
        np.testing.assert_array_equal(np.concatenate(vals), seen[:, k])
    _, mp = _rows(path, "series/motion_peak", "Scalars:scalars")
    np.testing.assert_array_equal(np.concatenate(mp)[-5:], peaks)
    _, thr = _rows(path, "series/flutter_free_threshold", "Scalars:scalars")
    assert np.all(np.concatenate(thr) == 0.1)


def test_vector_wrapper_records_each_panel(tmp_path):
    """Three panels of a vector env: ``env_<i>/`` entities for the first two
    (``panels=2``), every vector step on the ``step`` timeline, ``series/T`` of panel ``i``
    equal to the vector env's ``T`` of panel ``i``; the blueprint lays out two panels."""
    from smahc_env.vector_env import PanelFlutterVectorEnv
    from smahc_env.viz.gym_wrapper import RerunVectorRecorderWrapper

    venv = PanelFlutterVectorEnv(3, **TINY)
    path = tmp_path / "vec.rrd"
    wrapped = RerunVectorRecorderWrapper(venv, path, panels=2)
    T = []
    _, info = wrapped.reset(seed=4)
    T.append(np.array(info["T"]))
    for k in range(4):
        _, _, _, _, info = wrapped.step(np.full((3, 1), 0.5 * (k % 2), np.float32))
        T.append(np.array(info["T"]))
    summary = wrapped.finish()
    wrapped.close()
    assert summary.status == "written"
    from rerun.chunk import RrdReader

    paths = {c.entity_path.lstrip("/") for c in RrdReader(path).store().stream()}
    assert {"env_0/panel/deformed", "env_1/panel/deformed", "env_1/series/T"} <= paths
    assert not any(p.startswith("env_2") for p in paths)
    T = np.array(T)
    for i in range(2):
        steps, vals = _rows(path, f"env_{i}/series/T", "Scalars:scalars")
        np.testing.assert_array_equal(steps, np.arange(5))
        np.testing.assert_array_equal(np.concatenate(vals), T[:, i])
    assert len(RrdReader(path).blueprints()) == 1


def test_wrapper_into_a_child_recorder(tmp_path):
    """``recorder=`` (or a child passed as ``path``, as ``evaluate(rrd=...)`` does): the
    wrapper logs under the child's root and the parent writes the file."""
    from smahc_env.env import PanelFlutterEnv
    from smahc_env.viz import PanelRecorder
    from smahc_env.viz.gym_wrapper import RerunRecorderWrapper

    path = tmp_path / "two.rrd"
    parent = PanelRecorder(path)
    for name in ("a", "b"):
        w = RerunRecorderWrapper(PanelFlutterEnv(**TINY), parent.child(name))
        w.reset(seed=0)
        w.step(np.array([0.0], dtype=np.float32))
        assert w.finish().status == "shared"
    assert not path.exists()
    parent.send_default_blueprint()
    assert parent.close().status == "written"
    for name in ("a", "b"):
        steps, _ = _rows(path, f"{name}/series/T", "Scalars:scalars")
        np.testing.assert_array_equal(steps, [0, 1])


def test_benchmark_records_every_controller_on_the_same_seed(tmp_path):
    """``benchmark(rrd=DIR)`` (``smahc benchmark --rrd DIR``): one file
    ``DIR/benchmark.rrd`` with the first episode of each controller under its name; the
    same seed gives the same flight ``lambda(t)`` for both, the controllers' actions
    differ (``none``: -1, ``max``: +1)."""
    from agents.benchmark import benchmark
    from agents.evaluate import FlutterCriteria

    crit = FlutterCriteria(amplitude_threshold=0.1, transient=0.01)
    out = benchmark(["none", "max"], out_dir=tmp_path / "b", episodes=2, seed=7,
                    env_kwargs=TINY, criteria=crit, rrd=tmp_path / "rec")
    path = tmp_path / "rec" / "benchmark.rrd"
    assert out["rrd"] == str(path) and path.is_file()
    _, lam_none = _rows(path, "none/series/lambda", "Scalars:scalars")
    _, lam_max = _rows(path, "max/series/lambda", "Scalars:scalars")
    np.testing.assert_array_equal(np.concatenate(lam_none), np.concatenate(lam_max))
    assert len(lam_none) == 6  # one episode (reset + 5 steps), not two
    _, a_none = _rows(path, "none/series/action", "Scalars:scalars")
    _, a_max = _rows(path, "max/series/action", "Scalars:scalars")
    assert np.all(np.concatenate(a_none) == -1.0) and np.all(np.concatenate(a_max) == 1.0)


def test_benchmark_rrd_not_a_directory(tmp_path):
    """``--rrd`` naming a file: one clear error naming ``rrd``, nothing written."""
    from agents.benchmark import benchmark
    from solver.errors import SmahcInputError

    f = tmp_path / "file.rrd"
    f.write_text("x")
    with pytest.raises(SmahcInputError, match="rrd"):
        benchmark(["none"], out_dir=tmp_path / "out", episodes=1, env_kwargs=TINY, rrd=f)
    assert not (tmp_path / "out").exists() and f.read_text() == "x"
