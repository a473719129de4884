"""Screenshot test of smahc's recordings in the real rerun viewer (slow; needs Xvfb).

Each recording kind (simulation, episode, vector-env batch, flutter sweep) is written by
the code the CLI uses (``smahc.commands.rom._write_rrd``, the Gymnasium wrappers,
``smahc.commands.flutter._sweep_rrd``) on a tiny 4 x 4 panel, checked with
``rerun rrd verify``, and opened with ``rerun FILE --screenshot-to PNG --window-size
1280x720`` under Xvfb (Mesa's software Vulkan driver). The image is then checked where the
recording's own blueprint puts each view (its containers and shares, walked by
:func:`view_rects`):

* a panel (3-D) view: at least ``PANEL_MAP_FRACTION`` of its pixels have colours of the
  coolwarm deflection map (the colour bar alone covers a third of that: the deflected
  mesh must be drawn) and it holds both ends of the map (the colour bar, its scale
  stated in ``w/h``);
* every plot (time series, phase portrait, eigenvalue paths): at least
  ``PLOT_INK_FRACTION`` of its pixels are saturated colours (curves; axes, grid lines and
  labels are grey).

:func:`test_checks_fail_on_empty_views` proves the checks can fail: a recording whose
blueprint adds a panel view and a plot view of entities that hold no data must be
reported as failing for exactly those two views.

The thresholds were set from screenshots of the real recordings (panel views: 15-40 %
map pixels, colour bar alone 2-5 %; plots: 0.6-8 % saturated pixels, an empty plot
0.00-0.05 %): ``PANEL_MAP_FRACTION = 0.05`` and ``PLOT_INK_FRACTION = 0.002``.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smahc_env.viz import rerun_available

RERUN_BIN = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not rerun_available() or not Path(RERUN_BIN).exists() or shutil.which("Xvfb") is None,
        reason="needs rerun-sdk (viewer binary) and Xvfb (apt-get install xvfb "
        "mesa-vulkan-drivers)",
    ),
]

TINY = {"config_overrides": {"mesh.nx": 4, "mesh.ny": 4}, "n_modes": 6, "episode_time": 0.3,
        "perturbation": 0.3}
WINDOW = (1280, 720)
PANEL_MAP_FRACTION = 0.05
PLOT_INK_FRACTION = 0.002
MAX_EPISODE_RRD_BYTES = 1_000_000
"""Limit on a whole benchmark episode's recording at the default decimation (400 steps,
a mesh frame per control step, 8 x 8 panel): measured 0.53 MB (none and sac-default, seed 1000)."""

# viewport of the viewer's window, as fractions of the image: below the top bar, above
# the collapsed time panel (both fixed heights in logical points at 1280 x 720)
TOP, BOTTOM = 44 / 720, 682 / 720
INSET = 0.06  # fraction of a view's size left out at its edges (gaps)
PLOT_LEFT, PLOT_BOTTOM = 0.13, 0.12  # ... and the axis tick labels of a plot
TITLE = 28 / 720  # title bar height, as a fraction of the image height


# ----------------------------------------------------------------------------- viewer
@pytest.fixture(scope="module")
def display():
    """A private Xvfb display (``-displayfd`` picks a free number); killed after."""
    r, w = os.pipe()
    proc = subprocess.Popen(
        # a screen much larger than the window: the pointer starts at the screen's centre,
        # outside the window (no hover tool-tip in the screenshot)
        ["Xvfb", "-displayfd", str(w), "-screen", "0", "6000x4000x24", "-nolisten", "tcp"],
        pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    os.close(w)
    with os.fdopen(r) as f:
        num = f.readline().strip()
    try:
        if not num:
            pytest.skip("Xvfb did not start")
        yield f":{num}"
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def _open_viewers(display: str, jobs: dict[str, tuple[Path, Path]]) -> dict[str, str]:
    """Run one new viewer per job at once; ``{key: stderr}`` of those that saved no PNG."""
    procs = {}
    for key, (rrd, png) in jobs.items():
        env = dict(os.environ, DISPLAY=display, RUST_LOG="error",
                   XDG_RUNTIME_DIR=str(png.parent))
        procs[key] = subprocess.Popen(
            [RERUN_BIN, str(rrd), "--new", "--screenshot-to", str(png),
             "--window-size", f"{WINDOW[0]}x{WINDOW[1]}"],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    errors = {}
    try:
        for key, proc in procs.items():
            _, err = proc.communicate(timeout=240)
            if proc.returncode != 0 or not jobs[key][1].is_file():
                errors[key] = f"exit {proc.returncode}: {err[-1500:]}"
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return errors


def screenshots(display: str, jobs: dict[str, tuple[Path, Path]]) -> dict[str, np.ndarray]:
    """Open each ``rrd`` in its own new viewer (``--new``: never an already running one),
    all at once (the viewer idles most of its ~20 s before it saves the screenshot), and
    return ``{key: (H, W, 3) image}``; each PNG is also copied to ``$SMAHC_SCREENSHOT_DIR``
    when that is set (e.g. to refresh ``docs/screenshots``).

    A viewer that exits without a screenshot is started once more, alone: in the full
    suite on 2 cores, two of five concurrent software-rendered viewers once exited without
    saving (each passed alone). The retry only repeats the screenshot; every check of the
    image still applies, and a second failure is an error."""
    from PIL import Image

    errors = _open_viewers(display, jobs)
    for key in list(errors):
        again = _open_viewers(display, {key: jobs[key]})
        if again:
            errors[key] += " | again: " + again[key]
        else:
            del errors[key]
    assert not errors, errors
    images = {}
    for key, (_, png) in jobs.items():
        keep = os.environ.get("SMAHC_SCREENSHOT_DIR")
        if keep:
            shutil.copy(png, Path(keep) / png.name)
        images[key] = np.asarray(Image.open(png).convert("RGB"))
    return images


def verify(rrd: Path) -> None:
    out = subprocess.run([RERUN_BIN, "rrd", "verify", str(rrd)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]


# ----------------------------------------------------------------------------- layout
def view_rects(blueprint) -> list[tuple[object, tuple[float, float, float, float]]]:
    """Views of a blueprint and their rectangles ``(x0, y0, x1, y1)`` (image fractions).

    Walks the containers: ``Horizontal`` splits by ``column_shares``, ``Vertical`` by
    ``row_shares`` (equal by default), ``Grid`` into ``grid_columns`` equal columns and as
    many equal rows as needed (the viewer's egui_tiles layout, gaps aside).
    """
    out = []

    def walk(node, x0, y0, x1, y1):
        kind = getattr(node, "kind", None)
        if kind is None:  # a view
            out.append((node, (x0, y0, x1, y1)))
            return
        items = list(node.contents)
        n = len(items)
        kind = str(kind)
        if "Grid" in kind:
            cols = node.grid_columns or int(np.ceil(np.sqrt(n)))
            rows = int(np.ceil(n / cols))
            for k, it in enumerate(items):
                r, c = divmod(k, cols)
                walk(it, x0 + (x1 - x0) * c / cols, y0 + (y1 - y0) * r / rows,
                     x0 + (x1 - x0) * (c + 1) / cols, y0 + (y1 - y0) * (r + 1) / rows)
            return
        horizontal = "Horizontal" in kind
        shares = node.column_shares if horizontal else node.row_shares
        w = np.asarray(shares if shares is not None else [1.0] * n, float)
        edges = np.concatenate([[0.0], np.cumsum(w) / w.sum()])
        for k, it in enumerate(items):
            if horizontal:
                walk(it, x0 + (x1 - x0) * edges[k], y0, x0 + (x1 - x0) * edges[k + 1], y1)
            else:
                walk(it, x0, y0 + (y1 - y0) * edges[k], x1, y0 + (y1 - y0) * edges[k + 1])

    walk(blueprint.root_container, 0.0, TOP, 1.0, BOTTOM)
    return out


def crop(img: np.ndarray, rect, *, plot: bool = False) -> np.ndarray:
    """The inside of a view: its title bar, a margin and, for a plot, the axis labels
    (left ``PLOT_LEFT`` and bottom ``PLOT_BOTTOM`` of the view) left out."""
    h, w, _ = img.shape
    x0, y0, x1, y1 = rect
    y0 += TITLE
    left = PLOT_LEFT if plot else INSET
    bottom = PLOT_BOTTOM if plot else INSET
    xa, xb = x0 + left * (x1 - x0), x1 - INSET / 2 * (x1 - x0)
    ya, yb = y0 + INSET / 2 * (y1 - y0), y1 - bottom * (y1 - y0)
    return img[int(ya * h):int(yb * h), int(xa * w):int(xb * w)]


def map_fraction(region: np.ndarray) -> tuple[float, bool]:
    """Fraction of pixels on the coolwarm map; whether both its ends are present."""
    from smahc_env.viz import diverging_rgba

    cmap = diverging_rgba(np.linspace(-1.0, 1.0, 129), 1.0)[:, :3].astype(np.int16)
    px = region.reshape(-1, 3).astype(np.int16)
    px = px[:: max(1, px.shape[0] // 20000)]
    d = np.abs(px[:, None, :] - cmap[None, :, :]).max(axis=2)  # (n, 129)
    near = d.min(axis=1) <= 12
    nearest = d.argmin(axis=1)[near]
    ends = bool(np.any(nearest <= 6) and np.any(nearest >= 122))
    return float(near.mean()), ends


def ink_fraction(region: np.ndarray) -> float:
    """Fraction of drawn pixels: saturated (``max - min`` of RGB above 60) or near white
    (every channel above 200: the white and grey curves); the viewer's grid lines are dark
    grey, its axis labels are cropped off."""
    px = region.reshape(-1, 3).astype(np.int16)
    ink = ((px.max(axis=1) - px.min(axis=1)) > 60) | (px.min(axis=1) > 200)
    return float(ink.mean())


def view_metrics(img: np.ndarray, blueprint) -> dict[str, tuple[str, float, bool]]:
    """``{view name: (kind, measure, colour-map ends present)}`` of every view."""
    out = {}
    for view, rect in view_rects(blueprint):
        kind = str(view.class_identifier)
        region = crop(img, rect, plot=kind != "3D")
        if kind == "3D":
            out[str(view.name)] = (kind, *map_fraction(region))
        else:
            out[str(view.name)] = (kind, ink_fraction(region), True)
    return out


def check_views(img: np.ndarray, blueprint) -> dict[str, str]:
    """``{view name: failure}`` of the image checks (empty when every view passes)."""
    bad = {}
    for name, (kind, value, ends) in view_metrics(img, blueprint).items():
        if kind == "3D" and (value < PANEL_MAP_FRACTION or not ends):
            bad[name] = f"colour-map pixels {value:.3f} (both ends of the map: {ends})"
        elif kind != "3D" and value < PLOT_INK_FRACTION:
            bad[name] = f"drawn pixels {value:.4f}"
    return bad


# ----------------------------------------------------------------------------- recordings
def _episode(path: Path):
    from smahc_env.env import PanelFlutterEnv
    from smahc_env.viz.gym_wrapper import RerunRecorderWrapper

    env = RerunRecorderWrapper(PanelFlutterEnv(**TINY), path)
    env.reset(seed=3)
    done, k = False, 0
    while not done:
        _, _, term, trunc, _ = env.step(np.array([np.sin(0.2 * k)], np.float32))
        done, k = term or trunc, k + 1
    env.close()



def _batch(path: Path):
    from smahc_env.vector_env import PanelFlutterVectorEnv
    from smahc_env.viz.gym_wrapper import RerunVectorRecorderWrapper

    env = RerunVectorRecorderWrapper(PanelFlutterVectorEnv(3, **TINY), path, panels=3)
    env.reset(seed=5)
    for k in range(30):
        env.step(np.array([[np.sin(0.2 * k + b)] for b in range(3)], np.float32))
    env.close()


def _simulation(path: Path):
    from smahc.commands.rom import _write_rrd
    from smahc_env.env import PanelFlutterEnv
    from solver.rom.simulate import simulate

    rom = PanelFlutterEnv(**TINY).rom
    r = simulate(rom, 0.0, 700.0, t_end=0.03, dt=1e-4, perturbation=0.05)
    _write_rrd(path, rom, r)


def _sweep(path: Path):
    from types import SimpleNamespace

    from smahc.commands.flutter import _sweep, _sweep_rrd
    from solver.config import load_config
    from solver.flutter import flutter_boundary
    from solver.model import build_model

    model = build_model(load_config("paper-plate"), nx=4, ny=4)
    result = flutter_boundary(model, 0.0)
    sw = _sweep(model, 0.0, result, SimpleNamespace(lam_max=3000.0, modes=6))
    _sweep_rrd(path, sw, result)


KINDS = {"simulation": _simulation, "episode": _episode, "batch": _batch, "sweep": _sweep}


def _empty_views(path: Path):
    """A recording of three panels (``batch`` blueprint) in which only the first is
    complete: ``bare`` has its topology, wireframe and colour bar but no deflection frame,
    ``ghost`` nothing at all, and the ``lambda_cr`` plot has no data."""
    from smahc_env.viz import PanelRecorder
    from smahc_env.viz.blueprints import PanelLayout, build_blueprint

    t = np.linspace(0.0, 1.0, 200)
    x, y = np.linspace(0, 0.381, 5), np.linspace(0, 0.305, 5)
    with PanelRecorder(path) as rec:
        rec.log_panel_topology(x, y, np.zeros((5, 5)), 0.381, 0.305, 0.0013)
        shape = np.outer(np.sin(np.pi * y / 0.305), np.sin(np.pi * x / 0.381))
        rec.log_deflection_frames(t, 0.0013 * np.cos(2 * np.pi * t)[:, None, None] * shape)
        rec.log_time_series(t, {"T": 20 + 30 * t, "T_amb": 20 + 0 * t,
                                "action": np.cos(9 * t)})
        bare = rec.child("bare")
        bare.log_panel_topology(x, y, np.zeros((5, 5)), 0.381, 0.305, 0.0013, color_limit=0.0013)
        g = rec.grid
        panels = [PanelLayout(r, g.a, g.b, 0.14 * g.b, 1.0) for r in ("", "bare", "ghost")]
        entities = set(rec.entity_paths) | set(bare.entity_paths) | {
            "ghost/panel/deformed", "series/lambda_cr"}
        blueprint = build_blueprint("batch", entities, panels)
        rec.recording.send_blueprint(blueprint, make_active=True, make_default=True)
    return blueprint


@pytest.fixture(scope="module")
def shots(display, tmp_path_factory):
    """Every recording kind and the empty-views recording: written, verified (``rerun rrd
    verify``) and screenshotted; ``{kind: (image, blueprint)}``."""
    from smahc_env.viz import PanelRecorder

    d = tmp_path_factory.mktemp("rerun_screenshots")
    seen = []
    build = PanelRecorder.build_blueprint

    def spy(self):  # the blueprint a recorder sends (on close) is the last it builds
        seen.append(build(self))
        return seen[-1]

    import time

    t0 = time.perf_counter()
    blueprints = {}
    mp = pytest.MonkeyPatch()
    mp.setattr(PanelRecorder, "build_blueprint", spy)
    try:
        for kind, write in KINDS.items():
            write(d / f"{kind}.rrd")
            blueprints[kind] = seen[-1]
    finally:
        mp.undo()
    blueprints["empty_views"] = _empty_views(d / "empty_views.rrd")
    for kind in blueprints:
        verify(d / f"{kind}.rrd")
    t1 = time.perf_counter()
    images = screenshots(display, {k: (d / f"{k}.rrd", d / f"{k}.png") for k in blueprints})
    print(f"recordings {t1 - t0:.1f} s, screenshots {time.perf_counter() - t1:.1f} s")
    return {k: (images[k], blueprints[k]) for k in blueprints}


@pytest.mark.parametrize("kind", list(KINDS))
def test_recording_reads_in_the_viewer(kind, shots):
    """Every view of each recording kind shows data: the checks of the module docstring
    (the recording also passed ``rerun rrd verify``)."""
    img, blueprint = shots[kind]
    views = view_rects(blueprint)
    assert len(views) >= 2
    if kind != "sweep":
        assert any(v.class_identifier == "3D" for v, _ in views)
    print(kind, {n: round(v[1], 4) for n, v in view_metrics(img, blueprint).items()})
    assert check_views(img, blueprint) == {}


def test_checks_fail_on_empty_views(shots):
    """The panel views without deflection data (one with its colour bar) and the plot
    without data fail the checks, and only they: the test above can fail."""
    img, blueprint = shots["empty_views"]
    names = {str(v.name) for v, _ in view_rects(blueprint)}
    bad = check_views(img, blueprint)
    print("empty_views", {n: round(v[1], 4) for n, v in view_metrics(img, blueprint).items()})
    empty = {n for n in names if n.startswith(("bare", "ghost", "lambda"))}
    assert len(empty) == 3 and set(bad) == empty, (bad, names)


def test_benchmark_episode_recording_size(tmp_path):
    """A whole benchmark episode at the default decimation stays under
    ``MAX_EPISODE_RRD_BYTES``.

    The default episode: 4 s at ``control_dt = 10 ms`` (400 steps and the reset), a mesh
    frame every step (``mesh_every = 1``, the default of ``smahc evaluate --rrd``) of the
    8 x 8 element panel (81 nodes), and the wrapper's 15 series (``SERIES_KEYS``,
    ``action``, ``reward``, 3 sensors, the threshold) every step. The recording is made
    with the recorder calls the wrapper makes, on noisy data (compresses worse than an
    episode's smooth fields); the real one, ``smahc evaluate --controller sac-default
    --episodes 1 --rrd``, measured 0.53 MB."""
    from smahc_env.viz import PanelRecorder
    from smahc_env.viz.gym_wrapper import SERIES_KEYS

    rng = np.random.default_rng(0)
    x, y = np.linspace(0, 0.381, 9), np.linspace(0, 0.305, 9)
    shape = np.outer(np.sin(np.pi * y / 0.305), np.sin(np.pi * x / 0.381))
    names = [*SERIES_KEYS, "action", "reward", "sensor_0", "sensor_1", "sensor_2",
             "flutter_free_threshold"]
    path = tmp_path / "episode.rrd"
    with PanelRecorder(path) as rec:
        rec.log_panel_topology(x, y, 0 * shape, 0.381, 0.305, 0.0013, color_limit=0.0013)
        for k in range(401):
            w = 0.0013 * (np.sin(0.3 * k) * shape + 0.01 * rng.standard_normal(shape.shape))
            rec.log_step(0.01 * k, w, {n: float(rng.standard_normal()) for n in names})
        rec.send_default_blueprint()
    s = rec.close()
    assert s.n_mesh_frames == 401
    print("episode recording", s.size_bytes, "bytes")
    assert 0 < s.size_bytes < MAX_EPISODE_RRD_BYTES, s.size_bytes
