"""The stability maps of Figs. 10-11 in ``smahc reproduce`` (issue 20, deliverable 3).

Small meshes (4 x 4, bilinear and bicubic membranes) keep each test at a few seconds: the
maps are built from :func:`solver.flutter.stability_map` results (compared with a direct,
independent call), every interval of every map reaches ``report.md``, the figures are drawn
from the maps with both meshes side by side, a temperature whose job raises is reported as
an error (never as numbers) and the on-disk cache is validated.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from smahc import reproduce as R
from smahc.reproduce import maps as M
from smahc.reproduce.settings import MapMesh

SMALL = (("mesh.nx", 4), ("mesh.ny", 4))
SMALL_BICUBIC = SMALL + (("mesh.membrane", "bicubic"),)


def _settings(**kw):
    s = R.ReproduceSettings.quick(jobs=1)
    meshes = (MapMesh("preset", "4 x 4 bilinear", SMALL, (0.0, 30.0), (0.0,)),
              MapMesh("converged", "4 x 4 bicubic", SMALL_BICUBIC, (0.0, 30.0), (0.0,)))
    return replace(s, dT_plate=(0.0,), dT_boundary=(0.0,), map_meshes=meshes, **kw)


@pytest.fixture(scope="module")
def fig10_run():
    return R.run_reproduction(_settings(), ["fig10"])


def test_maps_are_stability_map_results_and_every_interval_reaches_the_report(fig10_run,
                                                                              tmp_path):
    """Each merged map equals an independent direct ``stability_map`` call on the same mesh
    (continued 0 -> 30 C in one map, while the reproduction runs one job per temperature
    from rest): same intervals (kind, criterion, pair, branch), ends within the driver's
    ``tol`` = 0.1. The composite plate (4 x 4) flutters at dT = 0 (coalescence below the
    damped boundary, both open at lam_max) and folds at 30 C (above the buckling
    temperature, 22.5 C in the paper). Every interval appears in report.md; fig10.png is
    drawn from the maps and the boundary plot moves to fig10-boundaries.png."""
    from smahc.figures import write_figures
    from solver.config import with_overrides
    from solver.flutter import stability_map
    from solver.io import dumps_json
    from solver.model import build_model

    res = fig10_run
    assert not res.errors
    data = json.loads(dumps_json(res.data))  # what results.json holds
    for mesh, over in (("preset", SMALL), ("converged", SMALL_BICUBIC)):
        m = data[M.map_key("fig10_plate", mesh)]
        assert m["dT"] == [0.0, 30.0] and m["status"] == ["complete", "complete"]
        ref = stability_map(build_model(with_overrides("paper-plate", dict(over))),
                            [0.0, 30.0], lam_max=1200.0, n_modes=4, tol=0.1, dlam_max=25.0)
        got, want = M.map_rows(m), ref.rows()
        assert len(got) == len(want) > 0
        for g, w in zip(got, want, strict=True):
            assert g[:3] == w[:3] and g[5] == (None if w[5] is None else tuple(w[5]))
            assert g[6] == w[7]
            assert abs(g[3] - w[3]) <= 0.1
            assert (g[4] is None) == (w[4] is None)
            if g[4] is not None:
                assert abs(g[4] - w[4]) <= 0.1
        kinds = {(r[0], r[1], r[2]) for r in got}
        assert {(0.0, "flutter", "coalescence"), (0.0, "flutter", "damped"),
                (30.0, "fold", None)} <= kinds
        lc = np.asarray(m["lambda_cr_coalescence"], float)
        assert np.allclose(lc, ref.lambda_cr("coalescence"), atol=0.1)
        assert 400 < lc[0] < 700 and 100 < lc[1] < 200
    for s in ("fig10_smahc3", "fig10_smahc5"):
        assert M.map_key(s, "preset") in data and M.map_key(s, "converged") in data
    assert not [k for k in data if k.startswith("map/")]  # parts merged away
    report = R.report_markdown(replace(res, data=data))
    section = report[report.index("## Stability maps (Figs. 10-11)"):]
    n = 0
    for key in (k for k in data if k.startswith("map_")):
        m = data[key]
        assert f"### {m['label']}: {m['title']}" in section
        for t, ivs in zip(m["dT"], m["intervals"], strict=True):
            line = next(ln for ln in section.splitlines()
                        if ln.startswith(f"| {t:g} |") and all(
                            f"[{i['start']:.1f}," in ln for i in ivs))
            for i in ivs:
                end = "open" if i["end"] is None else f"{i['end']:.1f}"
                crit = f"/{i['criterion']}" if i["criterion"] else ""
                assert f"{i['kind']}{crit} [{i['start']:.1f}, {end}]" in line
                n += 1
    assert n == sum(len(M.map_rows(data[k])) for k in data if k.startswith("map_"))
    paths = {p.name for p in write_figures(tmp_path, data)}
    assert {"fig10.png", "fig10-boundaries.png"} <= paths
    assert (tmp_path / "fig10.png").stat().st_size > 10_000


def test_map_units_and_level_settings():
    """Quick maps the preset meshes only, at 3 temperatures per series (21 jobs, the
    converged column says it is not computed); full maps the converged 12 x 12 bicubic
    meshes too, each of its temperatures worth ~20 preset ones in the progress units."""
    q, f = R.ReproduceSettings.quick(), R.ReproduceSettings.full()
    qparts = [j for j in R.plan_jobs(q, ("fig10", "fig11")) if j.name.startswith("map/")]
    assert len(qparts) == 21 and {j.meta["mesh"] for j in qparts} == {"preset"}
    conv = [m for m in f.map_meshes if m.key == "converged"][0]
    assert dict(conv.overrides) == {"mesh.nx": 12, "mesh.ny": 12, "mesh.membrane": "bicubic"}
    fparts = [j for j in R.plan_jobs(f, ("fig11",)) if j.meta and j.meta["mesh"] == "converged"]
    assert len(fparts) == 4 * len(conv.dT) and all(j.units == 17 for j in fparts)
    assert M.part_units(()) == 1
    assert f.map_cache and not q.map_cache


def test_a_map_temperature_that_raises_is_an_error_temperature(monkeypatch):
    """A map temperature whose job raises is ``"error"`` in its map (no intervals, the
    message kept, listed under the jobs that raised); the other temperatures and the rows
    of the stage are unaffected (the rows read the boundary series)."""
    real = M.map_point

    def flaky(spec, overrides, dT, **kw):
        if dT == 30.0:
            raise RuntimeError("synthetic map failure")
        return real(spec, overrides, dT, **kw)

    monkeypatch.setattr("smahc.reproduce.jobs.map_point", flaky)  # resolved by name
    s = _settings()
    s = replace(s, map_meshes=s.map_meshes[:1])
    res = R.run_reproduction(s, ["fig10"])
    m = res.data[M.map_key("fig10_plate", "preset")]
    assert m["status"] == ["complete", "error"] and m["intervals"][1] == []
    assert "synthetic map failure" in m["errors"]["30"]
    assert m["lambda_cr_coalescence"][1] is None
    assert any("synthetic map failure" in v["error"] for v in res.errors.values())
    rows = {r.target.id: r.check for r in res.rows}
    assert rows["plate-flutter-trend"].outcome != "error"
    report = R.report_markdown(res)
    assert "| 30 | not computed | error: RuntimeError: synthetic map failure |" in report


def test_map_cache_is_reused_and_validated(tmp_path):
    """With ``cache=True`` a map temperature is written once (the directory created) and
    read back (same content, ``cached`` True); a file whose content no longer matches its
    checksum is recomputed and overwritten; the key changes with the mesh."""
    kw = {"lam_max": 800.0, "n_modes": 4, "tol": 0.1, "dlam_max": 25.0, "cache": True,
          "cache_directory": tmp_path / "new" / "dir"}  # created on first write
    cdir = kw["cache_directory"]
    spec = {"preset": "paper-plate"}
    a = M.map_point(spec, SMALL, 0.0, **kw)
    files = list(cdir.glob("stability-scan-*.json"))
    assert not a["cached"] and len(files) == 1
    b = M.map_point(spec, SMALL, 0.0, **kw)
    assert b["cached"] and b["intervals"] == a["intervals"]
    body = json.loads(files[0].read_text())
    body["map"]["intervals"][0][0]["start"] = 1.0  # tampered: checksum no longer matches
    files[0].write_text(json.dumps(body))
    c = M.map_point(spec, SMALL, 0.0, **kw)
    assert not c["cached"] and c["intervals"] == a["intervals"]
    assert M.map_point(spec, SMALL, 0.0, **{**kw, "cache": False})["cached"] is False
    M.map_point(spec, SMALL_BICUBIC, 0.0, **kw)
    assert len(list(cdir.glob("stability-scan-*.json"))) == 2
