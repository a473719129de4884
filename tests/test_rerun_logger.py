"""Tests of the rerun logging layer (``smahc_env.viz``).

Recordings are written to ``tmp_path`` and read back with rerun's own reader
(``rerun.chunk.RrdReader``; rerun 0.41 no longer has ``rerun.dataframe.load_recording``),
so every check compares what rerun stored with what the test logged, computed in the
test from the documented display rules, not from the logger's own output.

Tests that need rerun-sdk are skipped with a reason when it is absent; the numpy-only
helpers and the lazy-import check run regardless.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from smahc_env.viz import (
    RERUN_MISSING_MESSAGE,
    PanelRecorder,
    default_z_per_h,
    diverging_rgba,
    grid_triangles,
    pack_rgba,
    rerun_available,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
needs_rerun = pytest.mark.skipif(
    not rerun_available() or os.environ.get("RERUN", "").lower() in ("0", "off", "false", "no"),
    reason="rerun-sdk is not installed (optional 'smahc[viz]' extra) or disabled by RERUN=off",
)

# Synthetic panel: the paper's plate size, a 4 x 3 element grid, a 1.1 h cylindrical rise.
NX, NY = 4, 3
A, B, H = 0.381, 0.305, 0.0013
Z_PER_H = 0.02  # display metres per h, explicit so expected values do not use the default


def _panel():
    x = np.linspace(0.0, A, NX + 1)
    y = np.linspace(0.0, B, NY + 1)
    xx, yy = np.meshgrid(x, y)  # (NY+1, NX+1)
    w0 = 4.0 * 1.1 * H * xx * (A - xx) / A**2  # Eq. 4: w_o = 4 H x (a - x) / a^2
    return x, y, xx, yy, w0


def _travelling_wave(n=50):
    """``w = h sin(pi x / a) sin(2 pi (x / a - f t))``: zero on x = 0 and x = a."""
    _, _, xx, _, _ = _panel()
    t = np.arange(n) * 1.0e-3
    w = (
        H
        * np.sin(np.pi * xx / A)[None]
        * np.sin(2 * np.pi * (xx[None] / A - 20.0 * t[:, None, None]))
    )
    return t, w


# ----------------------------------------------------------------------------- readback
def _chunks(path, entity):
    from rerun.chunk import RrdReader

    want = "/" + entity
    return [c for c in RrdReader(path).store().stream() if c.entity_path == want]


def _temporal(path, entity, component, timeline="time"):
    """Rows of ``component`` on ``entity`` sorted by ``timeline``: (int64 times, row arrays)."""
    times, rows = [], []
    for c in _chunks(path, entity):
        if c.is_static:
            continue
        rb = c.to_record_batch()
        if component not in rb.schema.names or timeline not in rb.schema.names:
            continue
        tcol = rb.column(timeline).to_numpy()
        tcol = tcol.astype("int64") if tcol.dtype.kind == "m" else tcol.astype(np.int64)
        col = rb.column(component)
        for r in range(rb.num_rows):
            cell = col[r].values
            if cell is None:
                continue
            flat = cell.flatten() if hasattr(cell, "flatten") else cell
            times.append(tcol[r])
            rows.append(np.asarray(flat.to_numpy(zero_copy_only=False)))
    order = np.argsort(np.array(times), kind="stable")
    return np.array(times)[order], [rows[i] for i in order]


def _static_components(path, entity):
    names = set()
    for c in _chunks(path, entity):
        if c.is_static:
            names.update(n for n in c.to_record_batch().schema.names if ":" in n)
    return names


def _entity_paths(path):
    from rerun.chunk import RrdReader

    return {c.entity_path.lstrip("/") for c in RrdReader(path).store().stream()}


def _ns(t):
    return np.rint(np.asarray(t) * 1e9).astype(np.int64)


def _expected_positions(w, w0, xx, yy):
    """Display rule: true x, y; z = (z_per_h / h) (w_o + w), stored as float32."""
    z = (Z_PER_H / H) * (w0 + w)
    return np.stack([xx.ravel(), yy.ravel(), z.ravel()], axis=1).astype(np.float32)


# ----------------------------------------------------------------------------- helpers (numpy only)
def test_grid_triangles_tile_the_rectangle_counter_clockwise():
    """Two CCW triangles per cell tile [0, a] x [0, b] exactly.

    Analytic reference: the triangle areas sum to a * b (rel. 1e-12) and every signed area
    is positive (counter-clockwise seen from +z); each cell's two triangles use exactly its
    four corner nodes. Also a 1 x 1 grid gives the two triangles written out by hand.
    """
    tri = grid_triangles(NX, NY)
    assert tri.shape == (2 * NX * NY, 3) and tri.dtype == np.uint32
    x, y, xx, yy, _ = _panel()
    px, py = xx.ravel(), yy.ravel()
    p0, p1, p2 = tri[:, 0], tri[:, 1], tri[:, 2]
    signed = 0.5 * ((px[p1] - px[p0]) * (py[p2] - py[p0]) - (px[p2] - px[p0]) * (py[p1] - py[p0]))
    assert np.all(signed > 0.0)
    assert math.isclose(signed.sum(), A * B, rel_tol=1e-12)
    for c in range(NX * NY):
        j, i = divmod(c, NX)
        corners = {
            j * (NX + 1) + i,
            j * (NX + 1) + i + 1,
            (j + 1) * (NX + 1) + i,
            (j + 1) * (NX + 1) + i + 1,
        }
        assert set(tri[2 * c]) | set(tri[2 * c + 1]) == corners
    np.testing.assert_array_equal(grid_triangles(1, 1), [[0, 1, 3], [0, 3, 2]])
    with pytest.raises(ValueError, match="nx"):
        grid_triangles(0, 2)


def test_diverging_colormap_matches_coolwarm_and_is_symmetric():
    """Colour map anchors and symmetry.

    Reference: Moreland's cool-to-warm map (ISVC 2009; matplotlib's "coolwarm"): -c ->
    (59, 76, 192), 0 -> (221, 221, 221), +c -> (180, 4, 38) exactly (its 8-bit end and
    centre samples); values beyond +-c clip to the ends; in between, within 1/255 per
    channel of matplotlib's coolwarm resampled to 65536 entries (when matplotlib is
    installed). Warm (red > blue) for w > 0, cool (blue > red) for w < 0.
    """
    c = 2.0
    rgba = diverging_rgba(np.array([-c, 0.0, c, -10 * c, 10 * c]), c)
    np.testing.assert_array_equal(
        rgba[:, :3], [[59, 76, 192], [221, 221, 221], [180, 4, 38], [59, 76, 192], [180, 4, 38]]
    )
    assert np.all(rgba[:, 3] == 255)
    v = np.linspace(-c, c, 401)
    out = diverging_rgba(v, c).astype(int)
    assert np.all(out[v > 0.2 * c, 0] > out[v > 0.2 * c, 2])
    assert np.all(out[v < -0.2 * c, 2] > out[v < -0.2 * c, 0])
    assert np.all(diverging_rgba(np.array([np.nan]), c)[0] == [0, 0, 0, 255])
    with pytest.raises(ValueError, match="limit"):
        diverging_rgba(v, 0.0)
    # The recorder's 4097-entry table look-up agrees with the direct map to one level.
    from smahc_env.viz.geometry import deflection_colors as _deflection_colors

    packed = _deflection_colors(v, c)
    lut = np.stack([(packed >> s) & 0xFF for s in (24, 16, 8)], axis=1).astype(int)
    assert np.max(np.abs(lut - out[:, :3])) <= 1
    assert _deflection_colors(np.array([0.0]), c)[0] == pack_rgba(np.array([221, 221, 221, 255]))
    mpl = pytest.importorskip(
        "matplotlib", reason="matplotlib absent: reference colormap unavailable"
    )
    cmap = mpl.colormaps["coolwarm"].resampled(65536)
    ref = np.rint(np.array(cmap(0.5 + 0.5 * v / c))[:, :3] * 255)
    assert np.max(np.abs(out[:, :3] - ref)) <= 1


def test_pack_rgba_is_rrggbbaa():
    """rerun's packed colour is 0xRRGGBBAA: (59, 76, 192, 255) -> 0x3B4CC0FF (hand-computed)."""
    packed = pack_rgba(
        np.array([[59, 76, 192, 255], [0, 0, 0, 0], [255, 255, 255, 255]], dtype=np.uint8)
    )
    np.testing.assert_array_equal(packed, np.array([0x3B4CC0FF, 0, 0xFFFFFFFF], dtype=np.uint32))
    with pytest.raises(ValueError, match="rgba"):
        pack_rgba(np.zeros((3, 3)))


def test_default_exaggeration_makes_one_h_visible():
    """A 1-h amplitude on the 0.381 m x 0.305 m panel is drawn 5 % of 0.381 m = 0.01905 m high
    (design rule of the display, exact to 1e-15)."""
    assert math.isclose(default_z_per_h(A, B), 0.05 * 0.381, rel_tol=1e-15)
    assert math.isclose(default_z_per_h(B, A), 0.05 * 0.381, rel_tol=1e-15)


# ----------------------------------------------------------------------------- lazy import
def _run(code: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), env.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


@needs_rerun
def test_importing_viz_does_not_import_rerun(tmp_path):
    """``import smahc_env.viz`` keeps rerun out of ``sys.modules``; a recorder loads it."""
    out = tmp_path / "x.rrd"
    proc = _run(
        f"""
        import sys
        import smahc_env.viz as viz
        assert "rerun" not in sys.modules, "rerun imported by smahc_env.viz"
        loaded = sorted(m for m in sys.modules if m.startswith("rerun"))
        assert not loaded, loaded
        rec = viz.PanelRecorder({str(out)!r})
        assert "rerun" in sys.modules
        rec.close()
        print("OK")
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert "OK" in proc.stdout


def test_missing_rerun_gives_install_hint(tmp_path):
    """With rerun made unimportable, creating a recorder raises ImportError with the pip hint."""
    proc = _run(
        f"""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name == "rerun" or name.startswith("rerun.") or name.startswith("rerun_"):
                    raise ImportError("blocked for the test")
                return None
        sys.meta_path.insert(0, Block())
        import smahc_env.viz as viz
        try:
            viz.PanelRecorder({str(tmp_path / "y.rrd")!r})
        except ImportError as exc:
            print("MSG:" + str(exc))
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert f"MSG:{RERUN_MISSING_MESSAGE}" in proc.stdout
    assert RERUN_MISSING_MESSAGE == "rerun-sdk is not installed: pip install 'smahc[viz]'"
    assert not (tmp_path / "y.rrd").exists()


# ----------------------------------------------------------------------------- round trip
@needs_rerun
def test_rrd_roundtrip_mesh_frames_series_and_topology(tmp_path):
    """Write a recording, close it, read it back with rerun's reader.

    Checks (exact unless stated): entity paths; ceil(50 / 5) = 10 mesh frames at the
    decimated times (ns-rounded); the topology appears once, as static data, never in a
    temporal chunk; frame vertex positions equal float32 of (x, y, (z_per_h / h)(w_o + w))
    computed here; colours use the symmetric limit max|w| over all 50 frames (w = 0 on the
    x = 0, a edges -> the map's centre (221, 221, 221); the peak node -> a map end); series
    values equal the logged float32 / float64 values exactly.
    """
    x, y, xx, yy, w0 = _panel()
    t, w = _travelling_wave(50)
    w[15] *= 1.05  # the largest |w| on a logged frame (every 5th): its peak is a map end
    s32 = (20.0 + 40.0 * np.sin(t)).astype(np.float32)
    s64 = np.cos(7.0 * t) * 1e-3
    path = tmp_path / "run.rrd"
    with PanelRecorder(path) as rec:
        grid = rec.log_panel_topology(x, y, w0, A, B, H, z_per_h=Z_PER_H)
        assert rec.log_deflection_frames(t, w, every=5) == 10
        rec.log_time_series(t, {"T": s32, "w_sensor_0": s64, "reward/total": -s64})
        rec.send_default_blueprint()
    summary = rec.close()  # idempotent: the summary of the close done by the `with` exit
    assert summary.status == "written" and summary.n_mesh_frames == 10
    assert path.exists() and not list(tmp_path.glob("*.partial"))
    assert path.stat().st_mode & 0o777 == 0o644  # as write_atomic (not mkstemp's 0600)

    paths = _entity_paths(path)
    for p in (
        "panel",
        "panel/deformed",
        "panel/initial_shape",
        "series/T",
        "series/w_sensor_0",
        "series/reward/total",
    ):
        assert p in paths, p

    times, pos_rows = _temporal(path, "panel/deformed", "Mesh3D:vertex_positions")
    assert len(pos_rows) == math.ceil(50 / 5)
    np.testing.assert_array_equal(times, _ns(t[::5]))
    for k in (0, 3, 9):
        np.testing.assert_array_equal(
            pos_rows[k].reshape(-1, 3), _expected_positions(w[5 * k], w0, xx, yy)
        )

    # Topology: static only, the expected triangles, never re-sent with the frames.
    assert "Mesh3D:triangle_indices" in _static_components(path, "panel/deformed")
    for c in _chunks(path, "panel/deformed"):
        if not c.is_static:
            assert "Mesh3D:triangle_indices" not in c.to_record_batch().schema.names
        else:
            tri = (
                c.to_record_batch().column("Mesh3D:triangle_indices")[0].values.flatten().to_numpy()
            )
            assert tri.size == 3 * 2 * NX * NY and tri.max() == (NX + 1) * (NY + 1) - 1
    assert grid.n_nodes == (NX + 1) * (NY + 1)

    _, col_rows = _temporal(path, "panel/deformed", "Mesh3D:vertex_colors")
    limit = np.max(np.abs(w))
    assert rec.color_limit == limit
    centre = 221 << 24 | 221 << 16 | 221 << 8 | 255
    at_limit = 0
    for k, cols in enumerate(col_rows):
        cols = cols.reshape(NY + 1, NX + 1)
        assert np.all(cols[:, 0] == centre) and np.all(cols[:, -1] == centre)
        wk = w[5 * k]
        peak = np.unravel_index(np.argmax(np.abs(wk)), wk.shape)
        if abs(wk[peak]) == limit:
            at_limit += 1
            end = (
                (180 << 24 | 4 << 16 | 38 << 8 | 255)
                if wk[peak] > 0
                else (59 << 24 | 76 << 16 | 192 << 8 | 255)
            )
            assert cols[peak] == end
    assert at_limit == 1  # frame 15 (k = 3): the colour map's end is checked

    for name, values in (("T", s32), ("w_sensor_0", s64), ("reward/total", -s64)):
        st, rows = _temporal(path, f"series/{name}", "Scalars:scalars")
        np.testing.assert_array_equal(st, _ns(t))
        np.testing.assert_array_equal(np.concatenate(rows), values.astype(np.float64))

    from rerun.chunk import RrdReader

    assert len(RrdReader(path).blueprints()) == 1


@needs_rerun
def test_columns_and_rows_modes_store_the_same_frames(tmp_path):
    """Invariant: columnar ``send_columns`` and per-frame partial updates store identical
    vertex positions and colours at identical times (exact)."""
    x, y, _, _, w0 = _panel()
    t, w = _travelling_wave(12)
    stored = {}
    for mode in ("columns", "rows"):
        path = tmp_path / f"{mode}.rrd"
        with PanelRecorder(path, mesh_mode=mode) as rec:
            rec.log_panel_topology(x, y, w0, A, B, H, z_per_h=Z_PER_H, color_limit=H)
            rec.log_deflection_frames(t, w, every=3)
        tp, pos = _temporal(path, "panel/deformed", "Mesh3D:vertex_positions")
        tc, col = _temporal(path, "panel/deformed", "Mesh3D:vertex_colors")
        stored[mode] = (tp, np.stack(pos), tc, np.stack(col))
    for a_, b_ in zip(stored["columns"], stored["rows"], strict=True):
        np.testing.assert_array_equal(a_, b_)
    assert stored["columns"][1].shape[0] == 4


@needs_rerun
def test_incremental_log_step_buffers_and_decimates(tmp_path):
    """Env-wrapper API: 50 steps, mesh every 5, flushed every 7 steps and on close.

    Expected (by construction): 10 mesh frames on steps 0, 5, ..., 45 with the positions of
    those steps; a series logged every step has 50 exact values on steps 0..49; a series
    logged on even steps only has 25 rows; a second episode continues the step count.
    The recorder copies ``w_nodes``, so reusing the caller's buffer does not alter frames.
    """
    x, y, xx, yy, w0 = _panel()
    t, w = _travelling_wave(50)
    path = tmp_path / "env.rrd"
    buf = np.empty_like(w[0])
    with PanelRecorder(path, mesh_every=5, flush_every=7) as rec:
        rec.log_panel_topology(x, y, w0, A, B, H, z_per_h=Z_PER_H, color_limit=H)
        for k in range(50):
            buf[...] = w[k]
            scalars = {"T": 20.0 + 0.5 * k, "reward/total": -0.01 * k}
            if k % 2 == 0:
                scalars["lambda"] = 100.0 + k
            rec.log_step(t[k], buf, scalars)
        assert rec.start_episode() == 1
        rec.log_step(0.0, None, {"T": 99.0})
    steps, pos = _temporal(path, "panel/deformed", "Mesh3D:vertex_positions", timeline="step")
    np.testing.assert_array_equal(steps, np.arange(0, 50, 5))
    for k in (0, 4, 9):
        np.testing.assert_array_equal(
            pos[k].reshape(-1, 3), _expected_positions(w[5 * k], w0, xx, yy)
        )
    st, rows = _temporal(path, "series/T", "Scalars:scalars", timeline="step")
    np.testing.assert_array_equal(st, np.arange(51))
    np.testing.assert_array_equal(np.concatenate(rows), np.r_[20.0 + 0.5 * np.arange(50), 99.0])
    ep, _ = _temporal(path, "series/T", "Scalars:scalars", timeline="episode")
    assert np.count_nonzero(ep == 1) == 1 and np.count_nonzero(ep == 0) == 50
    sl, rows = _temporal(path, "series/lambda", "Scalars:scalars", timeline="step")
    np.testing.assert_array_equal(sl, np.arange(0, 50, 2))
    np.testing.assert_array_equal(np.concatenate(rows), 100.0 + np.arange(0, 50, 2))


@needs_rerun
def test_flutter_curves_on_lambda_timeline(tmp_path):
    """Frequency/damping per mode against lambda: exact values at ticks round(lambda / res);
    NaN (untracked) entries are skipped; the coalescence marker sits at lambda_cr; two
    lambdas on one tick are refused."""
    lams = np.array([0.0, 125.0, 250.0, 375.0, 500.0])
    freq = np.array([[1.0, 4.0], [1.2, 3.8], [1.6, 3.4], [2.2, 2.9], [2.5, np.nan]])
    damp = -0.1 * freq
    path = tmp_path / "flutter.rrd"
    with PanelRecorder(path) as rec:
        rec.log_flutter_eigenvalues(
            lams, freq, damp, coalescence=(512.5, 2.6), lambda_resolution=0.5
        )
        with pytest.raises(ValueError, match="lams"):
            rec.log_flutter_eigenvalues([1.0, 1.2], [[1.0], [2.0]], lambda_resolution=1.0)
    for j in range(2):
        ok = np.isfinite(freq[:, j])
        tk, rows = _temporal(
            path, f"flutter/frequency/mode_{j}", "Scalars:scalars", timeline="lambda"
        )
        np.testing.assert_array_equal(tk, (lams[ok] / 0.5).astype(np.int64))
        np.testing.assert_array_equal(np.concatenate(rows), freq[ok, j])
        _, rows = _temporal(path, f"flutter/damping/mode_{j}", "Scalars:scalars", timeline="lambda")
        np.testing.assert_array_equal(np.concatenate(rows), damp[ok, j])
    tk, rows = _temporal(
        path, "flutter/frequency/coalescence", "Scalars:scalars", timeline="lambda"
    )
    np.testing.assert_array_equal(tk, [1025])
    np.testing.assert_array_equal(np.concatenate(rows), [2.6])
    _, rows = _temporal(path, "flutter/lambda", "Scalars:scalars", timeline="lambda")
    np.testing.assert_array_equal(np.concatenate(rows), lams)


@needs_rerun
def test_phase_portrait_and_static_shape(tmp_path):
    """Phase portrait of w = h sin(omega t): with omega_ref = omega the points are
    (sin, cos) on the unit circle (analytic, float32 storage: 1e-6); the state marker has
    one row per sample; the static shape is a static wireframe of the display rule."""
    omega = 2 * np.pi * 200.0
    t = np.linspace(0.0, 0.01, 201)
    wp, vp = H * np.sin(omega * t), H * omega * np.cos(omega * t)
    x, y, xx, yy, w0 = _panel()
    path = tmp_path / "phase.rrd"
    with PanelRecorder(path) as rec:
        rec.log_panel_topology(x, y, w0, A, B, H, z_per_h=Z_PER_H)
        assert rec.log_phase_portrait(wp, vp, t=t, omega_ref=omega) == omega
        rec.log_static_shape(0.3 * H * np.ones((NY + 1, NX + 1)))
        with pytest.raises(ValueError, match="t:"):
            rec.log_static_shape(np.zeros((NY + 1, NX + 1)), t=0.1)
    (strip_chunk,) = [
        c
        for c in _chunks(path, "phase/w")
        if "LineStrips2D:strips" in c.to_record_batch().schema.names
    ]
    pts = (
        strip_chunk.to_record_batch()
        .column("LineStrips2D:strips")[0]
        .values.flatten()
        .flatten()
        .to_numpy()
    )
    pts = pts.reshape(-1, 2)
    np.testing.assert_allclose(pts[:, 0], np.sin(omega * t), atol=1e-6)
    np.testing.assert_allclose(pts[:, 1], np.cos(omega * t), atol=1e-6)
    ts, _ = _temporal(path, "phase/w/state", "Points2D:positions")
    np.testing.assert_array_equal(ts, _ns(t))
    assert "LineStrips3D:strips" in _static_components(path, "panel/static_shape")
    (shape_chunk,) = [
        c
        for c in _chunks(path, "panel/static_shape")
        if "LineStrips3D:strips" in c.to_record_batch().schema.names
    ]
    z = (
        shape_chunk.to_record_batch()
        .column("LineStrips3D:strips")[0]
        .values.flatten()
        .flatten()
        .to_numpy()
    )
    z = z.reshape(-1, 3)[: NX + 1, 2]  # first strip: the y = 0 grid line
    np.testing.assert_array_equal(z, ((Z_PER_H / H) * (w0[0] + 0.3 * H)).astype(np.float32))


# ----------------------------------------------------------------------------- atomicity, errors
@needs_rerun
def test_exception_in_context_leaves_no_partial_rrd(tmp_path):
    """An exception inside ``with`` deletes the temporary file: nothing new at ``path``, no
    ``*.partial`` left, and a pre-existing file at ``path`` keeps its exact bytes."""
    x, y, _, _, w0 = _panel()
    t, w = _travelling_wave(10)
    path = tmp_path / "boom.rrd"
    with pytest.raises(ZeroDivisionError):
        with PanelRecorder(path) as rec:
            rec.log_panel_topology(x, y, w0, A, B, H)
            rec.log_deflection_frames(t, w)
            rec.flush()
            assert list(tmp_path.glob(".boom.rrd.*.partial"))  # data really were being written
            raise ZeroDivisionError("simulated failure mid-run")
    assert not path.exists()
    assert os.listdir(tmp_path) == []
    assert rec.abort().status == "aborted"

    path.write_bytes(b"previous run")
    with pytest.raises(RuntimeError, match="stop"):
        with PanelRecorder(path) as rec:
            rec.log_time_series(t, {"T": t})
            raise RuntimeError("stop")
    assert path.read_bytes() == b"previous run"
    assert sorted(os.listdir(tmp_path)) == ["boom.rrd"]


@needs_rerun
def test_bad_input_raises_one_clear_error(tmp_path):
    """Bad input raises ValueError/RuntimeError naming the field; closed recorders refuse data."""
    x, y, _, _, w0 = _panel()
    with pytest.raises(ValueError, match="path"):
        PanelRecorder()
    with pytest.raises(ValueError, match="path"):
        PanelRecorder(tmp_path / "missing_dir" / "x.rrd")
    with pytest.raises(ValueError, match="mesh_every"):
        PanelRecorder(tmp_path / "x.rrd", mesh_every=0)
    rec = PanelRecorder(tmp_path / "x.rrd")
    with pytest.raises(RuntimeError, match="log_panel_topology"):
        rec.log_deflection_frames([0.0], np.zeros((1, NY + 1, NX + 1)))
    with pytest.raises(ValueError, match="w0"):
        rec.log_panel_topology(x, y, w0.T, A, B, H)
    with pytest.raises(ValueError, match="x_nodes"):
        rec.log_panel_topology(x * 2, y, w0, A, B, H)
    with pytest.raises(ValueError, match="h"):
        rec.log_panel_topology(x, y, w0, A, B, -1.0)
    rec.log_panel_topology(x, y, w0, A, B, H)
    with pytest.raises(RuntimeError, match="already"):
        rec.log_panel_topology(x, y, w0, A, B, H)
    with pytest.raises(ValueError, match=r"w: must have shape"):
        rec.log_deflection_frames([0.0, 1.0], np.zeros((2, NX + 1, NY + 1)))
    with pytest.raises(ValueError, match=r"series\['T'\]"):
        rec.log_time_series([0.0, 1.0], {"T": [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match="bad name"):
        rec.log_time_series([0.0], {"bad name": [1.0]})
    with pytest.raises(ValueError, match=r"scalars\['T'\]"):
        rec.log_step(0.0, None, {"T": "hot"})
    with pytest.raises(ValueError, match="t"):
        rec.log_step(float("nan"))
    first = rec.close()
    assert rec.close() is first and first.status == "written"
    with pytest.raises(RuntimeError, match="closed"):
        rec.log_step(0.0)


# ----------------------------------------------------------------------------- blueprints
def test_series_groups_one_plot_per_quantity_scale():
    """The episode's series go to the issue's plots (lambda with lambda_cr; T, T_cmd,
    T_amb; the sensors; the amplitude with the threshold; heating and reward; the action),
    empty groups are dropped and an unknown name gets a plot of its own."""
    from smahc_env.viz.blueprints import series_groups

    names = ["T", "T_cmd", "T_amb", "lambda", "lambda_cr", "sensor_0", "sensor_1",
             "amplitude", "motion_peak", "flutter_free_threshold", "heating", "reward",
             "action", "mystery"]
    groups = dict(series_groups(names))
    members = sorted(sorted(v) for v in groups.values())
    assert members == sorted([["lambda", "lambda_cr"], ["T", "T_amb", "T_cmd"],
                              ["amplitude", "sensor_0", "sensor_1"],
                              ["flutter_free_threshold", "motion_peak"],
                              ["heating", "reward"], ["action"], ["mystery"]])
    assert groups["mystery"] == ["mystery"]
    assert series_groups([]) == []


def test_panel_eye_is_oblique_and_frames_the_panel():
    """Geometry of the fixed eye: it looks at the panel centre (shifted by half the colour
    bar), from the given elevation and azimuth, at the given multiple of the diagonal."""
    from smahc_env.viz.blueprints import panel_eye

    pos, target = panel_eye(A, B, elevation_deg=40.0, azimuth_deg=-75.0, distance=1.25,
                            bar_offset=0.1)
    assert target == pytest.approx((A / 2, (B - 0.1) / 2, 0.0))
    d = np.subtract(pos, target)
    r = np.linalg.norm(d)
    assert r == pytest.approx(1.25 * math.hypot(A, B))
    assert math.degrees(math.asin(d[2] / r)) == pytest.approx(40.0)
    assert math.degrees(math.atan2(d[1], d[0])) == pytest.approx(-75.0)


def _views(node):
    kind = getattr(node, "kind", None)
    if kind is None:
        return [node]
    return [v for c in node.contents for v in _views(c)]


@needs_rerun
def test_blueprint_has_a_view_only_for_logged_data(tmp_path):
    """A simulation with a panel and one series: a 3-D view on the panel with the eye set,
    one plot, no flutter or phase views; adding a phase portrait adds its view."""
    x, y, _, _, w0 = _panel()
    t, w = _travelling_wave(10)
    with PanelRecorder(tmp_path / "a.rrd") as rec:
        rec.log_panel_topology(x, y, w0, A, B, H, z_per_h=Z_PER_H)
        rec.log_deflection_frames(t, w)
        rec.log_time_series(t, {"w_075": w[:, 1, 3] / H})
        views = _views(rec.build_blueprint().root_container)
        kinds = sorted(v.class_identifier for v in views)
        assert kinds == ["3D", "TimeSeries"]
        panel = next(v for v in views if v.class_identifier == "3D")
        assert str(panel.origin) == "panel"
        rec.log_phase_portrait(w[:, 1, 3], np.gradient(w[:, 1, 3], t))
        kinds = sorted(v.class_identifier for v in _views(rec.build_blueprint().root_container))
        assert kinds == ["2D", "3D", "TimeSeries"]
        assert rec.blueprint_kind() == "simulation"
        rec.send_default_blueprint()
    from rerun.chunk import RrdReader

    assert len(RrdReader(tmp_path / "a.rrd").blueprints()) == 1


@needs_rerun
def test_child_recorders_share_one_recording(tmp_path):
    """Two child panels are written under their roots in the parent's file, their series
    labelled with the root; closing a child does not write the file; the parent's
    blueprint (``batch``) has one 3-D view per panel and overlays their series."""
    x, y, _, _, w0 = _panel()
    t, w = _travelling_wave(6)
    path = tmp_path / "batch.rrd"
    rec = PanelRecorder(path)
    for name, sign in (("left", 1.0), ("right", -1.0)):
        c = rec.child(name)
        c.log_panel_topology(x, y, w0, A, B, H, z_per_h=Z_PER_H, color_limit=H)
        for k in range(t.size):
            c.log_step(t[k], sign * w[k], {"T": 20.0 + k, "lambda": 500.0})
        assert c.close().status == "shared"
    assert not path.exists()
    with pytest.raises(ValueError, match="already used"):
        rec.child("left")
    assert rec.blueprint_kind() == "batch"
    views = _views(rec.build_blueprint().root_container)
    assert sorted(str(v.origin) for v in views if v.class_identifier == "3D") == [
        "left/panel", "right/panel"]
    rec.send_default_blueprint()
    assert rec.close().status == "written"
    paths = _entity_paths(path)
    assert {"left/panel/deformed", "right/panel/deformed", "left/series/T",
            "right/series/T", "left/panel/colour_scale"} <= paths
    ts, rows = _temporal(path, "right/series/T", "Scalars:scalars", timeline="step")
    np.testing.assert_array_equal(np.concatenate(rows), 20.0 + np.arange(t.size))
    _, pos = _temporal(path, "right/panel/deformed", "Mesh3D:vertex_positions", timeline="step")
    zexp = (Z_PER_H / H) * (w0 - w)  # z = g (w_o + w) with w -> -w
    for k, p in enumerate(pos):
        np.testing.assert_allclose(p.reshape(-1, 3)[:, 2], zexp[k].ravel().astype(np.float32),
                                   rtol=1e-6, atol=1e-9)
    names = _static_components(path, "left/series/T")
    assert any("SeriesLines:names" in n for n in names)


@needs_rerun
def test_eigenvalue_paths_in_the_complex_plane(tmp_path):
    """Two eigenvalues that coalesce (kbar = 1 -+ sqrt(1 - lambda), real for lambda < 1,
    a complex pair beyond): each mode's strip holds (Re, Im) at every lambda in order, and
    the current points are on the lambda timeline."""
    lam = np.linspace(0.0, 2.0, 21)
    s = np.sqrt((1.0 - lam).astype(complex))
    kbar = np.stack([1.0 - s, 1.0 + s], axis=1)
    path = tmp_path / "eig.rrd"
    with PanelRecorder(path) as rec:
        rec.log_eigenvalue_paths(lam, kbar, lambda_resolution=0.1)
        # no panel logged, only the flutter entities: a sweep (and the converse: the
        # same paths on a recording that holds a panel lay out as a simulation)
        assert rec.grid is None and rec.blueprint_kind() == "sweep"
    x, y, _, _, w0 = _panel()
    with PanelRecorder(tmp_path / "eig-panel.rrd") as rec2:
        rec2.log_panel_topology(x, y, w0, A, B, H, z_per_h=Z_PER_H)
        rec2.log_eigenvalue_paths(lam, kbar, lambda_resolution=0.1)
        assert rec2.grid is not None and rec2.blueprint_kind() == "simulation"
    for j in range(2):
        comps = [c.to_record_batch() for c in _chunks(path, f"flutter/eigenvalues/mode_{j}")]
        rb = next(r for r in comps if "LineStrips2D:strips" in r.schema.names)
        arr = rb.column("LineStrips2D:strips")[0].values  # the strips of the row
        while hasattr(arr, "flatten"):
            arr = arr.flatten()
        strip = np.asarray(arr.to_numpy(zero_copy_only=False)).reshape(-1, 2)
        # rerun stores 2-D positions as float32: compare with the rounded values, exactly
        np.testing.assert_array_equal(strip[:, 0], kbar[:, j].real.astype(np.float32))
        np.testing.assert_array_equal(strip[:, 1], kbar[:, j].imag.astype(np.float32))
    ticks, rows = _temporal(path, "flutter/eigenvalues/current", "Points2D:positions",
                            timeline="lambda")
    np.testing.assert_array_equal(ticks, np.rint(lam / 0.1))
    assert all(r.size == 4 for r in rows)  # two points (x, y) per lambda


@pytest.mark.parametrize("argv, reason", [
    (["flutter", "paper-plate", "--rrd", "{missing}/x.rrd"], "does not exist"),
    (["simulate", "paper-plate", "--lam", "600", "--rrd", "{tmp}"], "is a directory"),
    (["evaluate", "--controller", "none", "--rrd", "{missing}/x.rrd"], "does not exist"),
    (["benchmark", "--out", "{tmp}/out", "--rrd", "{file}"], "is a file"),
])
def test_bad_rrd_option_one_line_exit_2(argv, reason, tmp_path, capsys):
    """A ``--rrd`` that cannot be written: exit 2, one stderr line naming ``--rrd`` and
    the reason, nothing computed or written."""
    from smahc.cli import main

    (tmp_path / "f.txt").write_text("x")
    argv = [a.format(missing=tmp_path / "nope", tmp=tmp_path, file=tmp_path / "f.txt")
            for a in argv]
    code = main([*argv, "--json"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "--rrd" in err[0] and reason in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]
