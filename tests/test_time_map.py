"""``smahc time-map`` (issue 31): the ROM's time-domain regimes over ``(dT, lambda)``.

References are independent of the time map: single ``smahc simulate`` runs (each on its own
ROM, certified at its own temperature, integrated one panel at a time by the serial kernel
and analysed on every step) and the intervals of ``smahc stability-map`` (full FE
eigenproblems along ``lambda``, damped criterion). Never the time map's own earlier output.

The panel: the 4 x 4 cross-ply plate of ``tests/test_rom_heated.py`` at 30 C, postbuckled
(buckling near 24 C). Its eigen map has a window there: a damped-unstable interval (a real
root through zero, static divergence, with a flutter pair) that opens near lambda = 158 and
closes near 290, stable again until flutter from about 349.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fe_fixtures import tiny_panel_toml
from fuzz_support import run_cli

PLAIN = tiny_panel_toml("tiny-plain")

DT = 30.0
T_END = 0.3


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    d = tmp_path_factory.mktemp("timemap")
    (d / "plain.toml").write_text(PLAIN)
    return d


@pytest.fixture(autouse=True)
def _cache(plain, monkeypatch):
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(plain / "cache"))


def _json(argv):
    rc, out, err = run_cli(argv)
    assert rc == 0, f"{argv}: exit {rc}\n{err}"
    return json.loads(out)


@pytest.fixture(scope="module")
def eigen(plain):
    """``smahc stability-map`` at 30 C: the window (first damped interval with an end) and
    the next damped interval's start."""
    mp = pytest.MonkeyPatch()
    mp.setenv("SMAHC_CACHE_DIR", str(plain / "cache"))
    try:
        d = _json(["stability-map", str(plain / "plain.toml"), "--dT", str(DT),
                   "--lam-max", "800", "--json"])
    finally:
        mp.undo()
    damped = sorted((i for i in d["intervals"][0] if i["criterion"] in ("damped", None)),
                    key=lambda i: i["start"])
    windows = [i for i in damped if i["end"] is not None and i["kind"] != "fold"]
    assert windows, f"no window of instability at {DT} C: {damped}"
    win = windows[0]
    later = [i["start"] for i in damped if i["start"] > win["end"]]
    return {"intervals": damped, "window": (win["start"], win["end"]),
            "next": min(later) if later else None}


@pytest.fixture(scope="module")
def tmap(plain, eigen):
    """One time map at 30 C: just below the window, two points inside it, just above it,
    and well inside the flutter region beyond."""
    a, b = eigen["window"]
    w = b - a
    nxt = eigen["next"]
    lams = [a - 0.1 * w, a + 0.3 * w, a + 0.7 * w, b + 0.1 * w]
    if nxt is not None:
        lams.append(1.6 * nxt)
    spec = ",".join(f"{x:.6g}" for x in lams)
    mp = pytest.MonkeyPatch()
    mp.setenv("SMAHC_CACHE_DIR", str(plain / "cache"))
    try:
        d = _json(["time-map", str(plain / "plain.toml"), "--dT", str(DT), "--lam", spec,
                   "--modes", "6", "--t-end", str(T_END), "--json"])
    finally:
        mp.undo()
    return d


@pytest.mark.slow
def test_window_grows_inside_decays_outside(tmap, eigen):
    """Inside the eigen map's window (``smahc stability-map``, FE damped criterion) the
    perturbation grows (positive growth rate, the panel leaves its state); 10 % of the
    window's width outside either end it decays (``stable``, negative growth rate).

    Every one of these points is off the band (``|Re Omega| t_end >= 1``), so the sign of
    the growth must be resolved: the test fails if the time map mislabels any of them.
    """
    reg, g = tmap["regime"][0], tmap["growth_rate"][0]
    assert not any(tmap["in_band"][0][:4]), tmap["in_band"]
    for j in (1, 2):
        assert reg[j] != "stable" and g[j] is not None and g[j] > 0, (j, reg, g)
    for j in (0, 3):
        assert reg[j] == "stable" and g[j] is not None and g[j] < 0, (j, reg, g)


@pytest.mark.slow
def test_time_map_against_eigen_intervals(tmap, eigen):
    """Each point off the band: unstable in the time domain exactly when it lies in a damped
    interval of ``smahc stability-map`` (intervals read from that command's own JSON); the
    ``agreement`` block counts what it lists."""
    ag = tmap["agreement"]
    for j, lam in enumerate(tmap["lam"]):
        if tmap["in_band"][0][j]:
            continue
        inside = any(i["start"] <= lam <= (np.inf if i["end"] is None else i["end"])
                     for i in eigen["intervals"])
        assert (tmap["regime"][0][j] != "stable") == inside, (lam, tmap["regime"][0][j])
    assert ag["points"] == len(tmap["lam"])
    assert ag["band_points"] + ag["unknown_points"] + ag["off_band_points"] == ag["points"]
    assert ag["off_band_agree"] == ag["off_band_points"] - len(ag["disagreements"])
    assert ag["fraction_off_band"] == 1.0, ag


@pytest.mark.slow
@pytest.mark.parametrize("j", [1, 3, 4], ids=["window", "above-window", "flutter"])
def test_time_map_point_matches_simulate(plain, tmap, j):
    """A time-map point against one ``smahc simulate`` run at the same ``(dT, lambda)``.

    ``simulate`` builds its own ROM (basis with the FE shapes at 30 C, certified there), so
    the two ROMs differ within their certificates (boundaries within 0.5 % of the FE one);
    it integrates one panel with the serial kernel. Expected: the same regime (simulate's
    ``flutter_lco`` is the map's ``flutter``, ``buckled_static`` its ``snap``), the same sign
    of the growth rate and its value within 15 % (the peak fit's scatter on 0.3 s of record,
    measured ~5 % between the two ROMs), and a limit cycle's amplitude within 5 %.
    """
    lam = tmap["lam"][j]
    s = _json(["simulate", str(plain / "plain.toml"), "--dT", str(DT), "--lam", f"{lam!r}",
               "--modes", "6", "--t-end", str(T_END), "--json"])
    names = {"flutter_lco": "flutter", "buckled_static": "snap"}
    reg = tmap["regime"][0][j]
    sim = names.get(s["regime"], s["regime"])
    # a cycle that simulate finds not quite periodic is still a cycle
    assert reg == sim or {reg, sim} <= {"flutter", "chaotic"}, (lam, reg, s)
    g, gs = tmap["growth_rate"][0][j], s["growth_rate"]
    assert g is not None and gs is not None and np.sign(g) == np.sign(gs), (g, gs)
    assert abs(g - gs) <= 0.15 * abs(gs), (g, gs)
    amp = tmap["lco_amplitude"][0][j]
    if reg == "flutter" and s["regime"] == "flutter_lco" and amp is not None:
        assert abs(amp / s["lco_amplitude_over_h"] - 1) <= 0.05, (amp, s)


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("argv, field", [
    (["--dT", "0", "--lam", ""], "--lam"),
    (["--dT", "0", "--lam", "100", "--t-end", "0"], "--t-end"),
    (["--dT", "0", "--lam", "100", "--t-end", "-1"], "--t-end"),
    (["--dT", "0", "--lam", "-100,100"], "--lam"),
    (["--dT", "0:200:1", "--lam", "0:1200:1", "--t-end", "1"], "--t-end/--dt"),
    # 191 points of 10 000 steps pass alone (1.91e6), not run twice (3.82e6)
    (["--dT", "0", "--lam", "0:1900:10", "--t-end", "1", "--large-perturbation", "0.5"],
     "--t-end/--dt"),
    (["--dT", "0", "--lam", "100", "--rrd", "no/such/dir/map.rrd"], "--rrd"),
    (["--dT", "0", "--lam", "100", "--rrd-point", "30"], "--rrd-point"),
])
def test_bad_input_one_line_exit_2(plain, tmp_path, monkeypatch, argv, field):
    """Bad input is refused before any model is built: exit 2, one line naming the field.

    The grid past the limit is 201 x 1201 points of 10 000 steps, 2.4e9 steps against the
    2 000 000 of :data:`solver.limits.MAX_STEPS`; with ``--large-perturbation`` every
    point counts twice."""
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(tmp_path / "cache"))
    rc, out, err = run_cli(["time-map", str(plain / "plain.toml"), *argv, "--json"])
    assert rc == 2, (rc, out, err)
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert len(lines) == 1 and field in lines[0], err
    assert not (tmp_path / "cache").exists()  # refused before any ROM was built


def test_check_grid_counts_the_whole_grid():
    """The step limit counts every point of the grid (``m k ceil(t_end / dt)``): 2 x 2 points
    of 0.5 s at 1e-4 s is 20 000 steps, refused under a limit of 19 999, accepted at
    20 000."""
    from solver.errors import SmahcInputError
    from solver.rom.time_map import check_grid

    with pytest.raises(SmahcInputError, match="--t-end/--dt"):
        check_grid([0, 10], [100, 200], 0.5, 1e-4, 1e-2, max_steps=19_999)
    _, _, steps = check_grid([0, 10], [100, 200], 0.5, 1e-4, 1e-2, max_steps=20_000)
    assert steps == 5000


def test_eigen_labels_from_intervals():
    """:func:`eigen_at` on a hand-built scan: the labels follow the intervals (flutter
    between 100 and 200, a fold at 500), and ``sigma`` is ``max Re Omega`` of
    ``Omega^2 + g Omega + kbar = 0`` (``g = sqrt(lambda mu/M)``), checked by solving that
    quadratic with numpy.roots at one state."""
    from solver.flutter.intervals import StabilityInterval, StabilityScan
    from solver.flutter.stability_map import StabilityMap
    from solver.rom.time_map import eigen_at

    lam = np.array([0.0, 150.0, 300.0, 450.0])
    kb = np.array([[1.0 + 0j, 4.0], [2.0 + 0.5j, 2.0 - 0.5j], [3.0, 5.0], [0.5, 6.0]])
    ivs = (StabilityInterval("flutter", "damped", 100.0, 200.0),
           StabilityInterval("flutter", "coalescence", 90.0, 210.0),
           StabilityInterval("fold", None, 500.0, None, verified=True))
    scan = StabilityScan(10.0, 600.0, ivs, "complete", "", lam, np.zeros(4, int),
                         {}, kb, np.zeros(4), 500.0)
    smap = StabilityMap(np.array([10.0]), 600.0, (scan,))
    e = eigen_at(smap, [50.0, 150.0, 250.0, 550.0], mu_over_M=0.01, omega0=2.0)
    assert e.label[0] == ("stable", "flutter", "stable", "beyond_fold")
    g = np.sqrt(150.0 * 0.01)
    ref = max(max(np.roots([1, g, k]).real) for k in kb[1])
    assert abs(e.sigma[0, 1] - 2.0 * ref) <= 1e-12 * abs(ref)
    assert np.isnan(e.sigma[0, 3]) and e.ends[0] == (100.0, 200.0, 500.0)


def test_beyond_fold_reads_the_branch_the_scan_continued_on():
    """Past a fold at 200 the scan continued on branch 1 (states from 200 to 400, flutter
    there from 300): a point at 250 is ``beyond_fold`` with the remote branch ``stable``
    (and its sigma from branch 1's states), at 350 remote ``flutter``, at 450 (no state)
    ``none``. The agreement follows the remote branch: ``stable`` (or a ``snap``) agrees at
    250, ``stable`` does not at 350; past every branch anything but ``stable`` agrees."""
    from solver.flutter.intervals import StabilityInterval, StabilityScan
    from solver.flutter.stability_map import StabilityMap
    from solver.rom.time_map import agrees, eigen_at

    lam = np.array([0.0, 100.0, 200.0, 300.0, 400.0])
    kb = np.array([[1.0, 4.0], [1.0, 4.0], [2.0, 5.0], [2.0, 5.0], [2.0, 5.0]], complex)
    ivs = (StabilityInterval("fold", None, 200.0, None, verified=True),
           StabilityInterval("flutter", "damped", 300.0, None, branch=1))
    scan = StabilityScan(10.0, 500.0, ivs, "complete", "", lam, np.array([0, 0, 1, 1, 1]),
                         {}, kb, np.zeros(5), 200.0)
    e = eigen_at(StabilityMap(np.array([10.0]), 500.0, (scan,)), [250.0, 350.0, 450.0],
                 mu_over_M=0.01, omega0=1.0)
    assert e.label[0] == ("beyond_fold",) * 3
    assert e.remote[0] == ("stable", "flutter", "none")
    # kbar real > g^2/4: Re Omega = -g/2 at each state, interpolated between 200 and 300
    ref = -(np.sqrt(200.0 * 0.01) + np.sqrt(300.0 * 0.01)) / 4
    assert abs(e.sigma[0, 0] - ref) <= 1e-12
    assert np.isnan(e.sigma[0, 2])
    assert agrees("beyond_fold", "stable", "stable") and agrees("beyond_fold", "snap", "stable")
    assert not agrees("beyond_fold", "stable", "flutter")
    assert agrees("beyond_fold", "chaotic", "none") and not agrees("beyond_fold", "stable", "none")


@pytest.mark.slow
def test_lane_engine_matches_serial_engine(plain, tmap):
    """The two integration engines of :func:`time_map` on the same ROM and points: the lane
    kernel (one SIMD batch, one call per recorded step) against the serial kernel (one call
    per point). Both stop Newton at ``1e-10`` relative, but the batch restarts the
    predictor at each call, so the records differ at that level only: the same regimes and
    the growth rates within 1e-6 relative (measured 6e-14 to 1.3e-7 at these points)."""
    from solver.config import load_config
    from solver.rom.time_map import time_map, time_map_rom

    rom = time_map_rom(load_config(str(plain / "plain.toml")), [DT], 6)
    lams = tmap["lam"]
    a = time_map(rom, [DT], lams, t_end=0.1, engine="serial")
    b = time_map(rom, [DT], lams, t_end=0.1, engine="lanes")
    assert a.regime == b.regime
    ga, gb = a.growth_rate[0], b.growth_rate[0]
    ok = np.isfinite(ga)
    assert np.array_equal(ok, np.isfinite(gb))
    assert np.all(np.abs(ga[ok] - gb[ok]) <= 1e-6 * np.abs(ga[ok])), (ga, gb)


@pytest.mark.slow
def test_json_reports_the_rom_family(tmap):
    """The JSON names the ROM family (issue 31: "a family over dT"): its members' ranges
    cover the map's temperatures, each temperature's ``member``, ``n_modes_dT`` and
    ``certified`` are that member's, and the points of no flagged member are set apart
    (``agreement.uncertified`` empty when every member passed)."""
    fam = tmap["family"]
    assert fam and all({"dT_lo", "dT_hi", "N", "certificate_passed", "flagged"} <= set(m)
                       for m in fam)
    assert sorted(d for m in fam for d in m["dT"]) == sorted(tmap["dT"])
    for d, i, n, c in zip(tmap["dT"], tmap["member"], tmap["n_modes_dT"], tmap["certified"],
                          strict=True):
        assert d in fam[i]["dT"] and n == fam[i]["N"] and c == fam[i]["certificate_passed"]
    assert tmap["certificate_passed"] == all(m["certificate_passed"] for m in fam)
    unc = tmap["agreement"]["uncertified"]
    assert unc["points"] == sum(len(tmap["lam"]) for m in fam if m["flagged"]
                                for _ in m["dT"])


# ----------------------------------------------------------------------------- bistable, views
BISTABLE_LAM, MONOSTABLE_LAM = 50.0, 100.0
LARGE = 0.5
T_LONG = 1.0


@pytest.fixture(scope="module")
def bistable(plain, tmp_path_factory):
    """``time-map --large-perturbation 0.5`` at 30 C, lambda = 50 and 100, 1 s of flight,
    with ``--rrd`` and ``--plot-amplitude``: the JSON and the paths."""
    d = tmp_path_factory.mktemp("views")
    rrd, png = d / "map.rrd", d / "amp.png"
    mp = pytest.MonkeyPatch()
    mp.setenv("SMAHC_CACHE_DIR", str(plain / "cache"))
    try:
        out = _json(["time-map", str(plain / "plain.toml"), "--dT", str(DT), "--lam",
                     f"{BISTABLE_LAM:g},{MONOSTABLE_LAM:g}", "--modes", "6", "--t-end",
                     str(T_LONG), "--large-perturbation", str(LARGE), "--rrd", str(rrd),
                     "--plot-amplitude", str(png), "--json"])
    finally:
        mp.undo()
    return out, rrd, png


@pytest.mark.slow
def test_large_perturbation_finds_the_mirror_buckled_state(plain, bistable):
    """A bistable point shown independently: the flat 4 x 4 plate at 30 C is postbuckled,
    and its equations are odd in ``w`` (no initial shape: the cubic stiffness and the
    linear piston-theory load change sign with ``w``), so with ``q_s`` the mirror state
    ``-q_s`` is a static state too, with the same (stable) spectrum. Two
    :func:`solver.rom.simulate.simulate` runs at lambda = 50: from 0.01 the panel stays
    at ``q_s`` (``stable``); from 0.5 it settles, within 1 s, on the mirror state (the
    largest static deflection reversed, within 2 %). The time map's two runs give the
    same regimes and mark the point ``bistable``; at lambda = 100 the large perturbation
    returns to ``q_s`` (measured) and the point is not bistable.

    (simulate's classifier calls the settled mirror state ``flutter_lco``: its test of a
    cycle sees a constant deviation from ``q_s``; reported in docs/validation.md.)"""
    from solver.config import load_config
    from solver.rom.simulate import simulate
    from solver.rom.time_map import time_map_rom

    out, _, _ = bistable
    rom = time_map_rom(load_config(str(plain / "plain.toml")), [DT], 6)  # the cached ROM
    names = {"flutter_lco": "flutter", "buckled_static": "snap"}
    wn = rom.w_nodes.reshape(-1, rom.N)
    for j, lam in enumerate(out["lam"]):
        small = simulate(rom, DT, lam, t_end=T_LONG, perturbation=0.01)
        large = simulate(rom, DT, lam, t_end=T_LONG, perturbation=LARGE)
        assert out["regime"][0][j] == names.get(small.regime, small.regime), (lam, small.regime)
        assert out["regime_large"][0][j] == names.get(large.regime, large.regime), \
            (lam, large.regime)
        ws = wn @ small.q_static
        k = int(np.argmax(np.abs(ws)))
        end_small = float(np.mean((small.q[-200:] @ wn.T)[:, k]))
        end_large = float(np.mean((large.q[-200:] @ wn.T)[:, k]))
        assert small.regime == "stable" and abs(end_small / ws[k] - 1) < 0.02, (lam, end_small)
        mirror = abs(end_large / ws[k] + 1) < 0.02
        back = abs(end_large / ws[k] - 1) < 0.02
        assert mirror or back, (lam, end_large, ws[k])
        assert out["bistable"][0][j] == mirror, (lam, out["bistable"], end_large, ws[k])
    assert out["bistable"][0] == [True, False], out["bistable"]


def _rrd_points(path):
    """``{entity path: (n, 2) positions}`` of every static Points2D, read back by rerun."""
    from rerun.chunk import RrdReader

    pts = {}
    for c in RrdReader(path).store().stream():
        rb = c.to_record_batch()
        if "Points2D:positions" in rb.schema.names:
            v = rb.column("Points2D:positions")[0].values
            pts[c.entity_path.lstrip("/")] = np.asarray(
                v.flatten().to_numpy(zero_copy_only=False)).reshape(-1, 2)
    return pts


@pytest.mark.slow
def test_rrd_holds_the_map_and_the_motion(bistable):
    """``--rrd``, read back with rerun's own reader: one point per grid point at its
    ``(dT, lambda)``, under ``map/time/<regime>`` as the JSON says; the eigen map's raster;
    the bistable point ringed; and one panel (``motion/<name>/panel/deformed``, mesh
    frames) per recorded motion, each of which is the same regime when simulated again."""
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    out, rrd, png = bistable
    info = out["rrd"]
    ents = {c.entity_path.lstrip("/") for c in RrdReader(rrd).store().stream()}
    pts = _rrd_points(rrd)
    want: dict[str, set] = {}
    for i, t in enumerate(out["dT"]):
        for j, lam in enumerate(out["lam"]):
            want.setdefault(out["regime"][i][j], set()).add((t, lam))
    for reg, where in want.items():
        got = {tuple(map(float, p)) for p in pts[f"map/time/{reg}"]}
        assert got == where, (reg, got, where)
    assert sum(len(v) for k, v in pts.items() if k.startswith("map/time/")) == 2
    assert {tuple(map(float, p)) for p in pts["map/bistable"]} == {(DT, BISTABLE_LAM)}
    assert "map/eigen/regions" in ents and "map/axes" in ents
    motions = info["motions"]
    assert motions and len(pts["map/selected"]) == len(motions)
    for mo in motions:
        assert f"{mo['name']}/panel/deformed" in ents, mo
        names = {"flutter_lco": "flutter", "buckled_static": "snap"}
        assert names.get(mo["regime_simulate"], mo["regime_simulate"]) == mo["regime"], mo
    # one motion per regime found, plus the bistable point's large-perturbation motion
    assert {m["regime"] for m in motions if m["perturbation"] == 0.01} == set(want)
    assert any(m["perturbation"] == LARGE and m["lam"] == BISTABLE_LAM for m in motions)
    assert png.stat().st_size > 5000 and not [p for p in rrd.parent.iterdir()
                                              if p.name.startswith(".")]


def test_map_raster_follows_the_intervals():
    """:func:`smahc_env.viz.streams_map.map_raster` on hand-made intervals: two columns
    (10 and 30 C, half-width 10 C), damped flutter on [200, 400] at 10 C, a fold at 300 at
    30 C with divergence over it from 500; the coalescence interval is not drawn."""
    from smahc_env.viz.streams_map import map_raster

    ivs = [[{"kind": "flutter", "criterion": "damped", "start": 200.0, "end": 400.0},
            {"kind": "flutter", "criterion": "coalescence", "start": 100.0, "end": 450.0}],
           [{"kind": "fold", "criterion": None, "start": 300.0, "end": None},
            {"kind": "divergence", "criterion": None, "start": 500.0, "end": None}]]
    codes, (x0, dx, _, dlam) = map_raster([10.0, 30.0], ivs, 600.0, width_px=40,
                                          height_px=60)
    assert (x0, dx, dlam) == (0.0, 1.0, 10.0)

    def at(t, lam):
        return int(codes[int(lam / dlam), int((t - x0) / dx)])

    none, fold, damped, div = 0, 1, 2, 3
    assert [at(10, v) for v in (150, 250, 395, 450)] == [none, damped, damped, none]
    assert [at(30, v) for v in (250, 350, 550)] == [none, fold, div]


def test_choose_points_one_per_regime_off_the_band():
    """:func:`choose_points`: one point per regime, off the band when the regime has such
    points (the one nearest the regime's centre), the asked-for point first (moved to the
    nearest grid point), the bistable point's large-perturbation motion last."""
    from smahc.commands.time_map import choose_points

    out = {"dT": [0.0, 10.0], "lam": [0.0, 100.0, 200.0, 300.0],
           "regime": [["chaotic", "stable", "stable", "flutter"],
                      ["chaotic", "stable", "flutter", "flutter"]],
           "in_band": [[True, False, False, False], [True, False, True, False]],
           "perturbation": 0.01, "large_perturbation": 0.5,
           "regime_large": [["chaotic", "stable", "flutter", "flutter"],
                            ["chaotic", "stable", "flutter", "flutter"]],
           "bistable": [[False, False, True, False], [False, False, False, False]]}
    got = choose_points(out, [(9.0, 110.0)])
    assert [(c["dT"], c["lam"], c["regime"]) for c in got] == [
        (10.0, 100.0, "stable"), (0.0, 100.0, "stable"), (0.0, 300.0, "flutter"),
        (0.0, 0.0, "chaotic")]
    # ... capped at MAX_MOTIONS = 4; without the asked-for point the bistable one comes in
    got = choose_points(out)
    assert got[-1]["name"] == "motion/D_flutter_dT0_lam200_large"
