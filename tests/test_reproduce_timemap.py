"""The time-domain maps of the Figs. 10-11 series in ``smahc reproduce`` (issue 31).

The stage's job is run on the composite plate's preset on a 4 x 4 mesh at 0 C and two
values of ``lambda`` placed from an independent FE flutter boundary (damped criterion, the
same mesh): half of it, and 1.3 times it. The agreement rows and the report
section are checked against the job's per-point data and, with a synthetic disagreement,
shown able to fail the 98 % target.
"""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from smahc import reproduce as R
from smahc.reproduce import timemap as TM
from smahc.reproduce.settings import MapMesh

SMALL = (("mesh.nx", 4), ("mesh.ny", 4))


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    d = tmp_path_factory.mktemp("rep-timemap")
    mp = pytest.MonkeyPatch()
    mp.setenv("SMAHC_CACHE_DIR", str(d / "cache"))
    yield d
    mp.undo()


@pytest.fixture(scope="module")
def boundary(cache):
    """The FE damped flutter boundary (:func:`solver.flutter.flutter_boundary`) of the
    4 x 4 paper plate at 0 C."""
    from solver.config import load_config, with_overrides
    from solver.flutter import flutter_boundary
    from solver.model import build_model

    cfg = with_overrides(load_config("paper-plate"), dict(SMALL))
    r = flutter_boundary(build_model(cfg), 0.0, criterion="damped")
    assert r.converged and r.lambda_cr > 0, r.status
    return float(r.lambda_cr)


@pytest.fixture(scope="module")
def run(cache, boundary):
    lams = (0.5 * boundary, 1.3 * boundary)
    s = replace(R.ReproduceSettings.quick(jobs=1),
                timemap_meshes=(MapMesh("preset", "4 x 4 bilinear", SMALL, (0.0,), ()),),
                timemap_lam=lams, timemap_t_end=0.3, timemap_modes=6)
    return s, R.run_reproduction(s, ["timemap"])


@pytest.mark.slow
def test_timemap_stage_agrees_with_the_flutter_boundary(run, boundary):
    """The stage runs one job per series with temperatures (here the composite plate
    only): below the FE damped boundary of ``flutter_boundary`` (an independent
    frequency-domain computation) the time domain is ``stable``, above it it flutters;
    both points are off the band, so the row reads 2 of 2, 100 %, meeting 98 %; the
    report has the section and the row."""
    s, res = run
    key = TM.timemap_key("fig10_plate", "preset")
    assert {k for k in res.data if k.startswith("timemap_")} == {key}
    m = res.data[key]
    assert m["regime"][0][0] == "stable" and m["regime"][0][1] in ("flutter", "chaotic"), m
    assert m["in_band"] == [[False, False]], m["in_band"]
    (row,) = TM.timemap_rows(res.data)
    assert (row["off_band_points"], row["off_band_agree"], row["meets"]) == (2, 2, True)
    text = R.report_markdown(res)
    assert "## Time-domain maps of the Figs. 10-11 series (issue 31)" in text
    assert "| composite plate | preset |" in text and "| 100.0 % | yes |" in text


def test_rows_fail_the_target_with_a_disagreement():
    """A synthetic map of 50 points off the band with one disagreement: 49/50 = 98 %
    meets the target; with two (48/50 = 96 %) it does not, and the report lists both."""
    def data(n_bad):
        dis = [{"dT": 0.0, "lam": 100.0 * i, "regime": "stable", "eigen": "flutter",
                "remote": None, "sigma": 5.0, "growth_rate": -1.0, "distance": 3.0}
               for i in range(n_bad)]
        ag = {"points": 55, "band_points": 5, "unknown_points": 0, "off_band_points": 50,
              "off_band_agree": 50 - n_bad, "fraction_off_band": (50 - n_bad) / 50,
              "band_efolds": 1.0, "disagreements": dis}
        return {"timemap_fig11_shell1_preset": {
            "series": "fig11_shell1", "mesh": "preset", "label": "composite shell H/h = 1",
            "title": "preset", "agreement": ag, "n_modes": 20, "certificate_passed": True,
            "regime": [], "seconds": 1.0}}

    (ok,) = TM.timemap_rows(data(1))
    (bad,) = TM.timemap_rows(data(2))
    assert ok["fraction"] == 0.98 and ok["meets"]
    assert bad["fraction"] == 0.96 and not bad["meets"]
    text = "\n".join(TM.timemap_markdown(data(2)))
    assert "| 96.0 % | **no** |" in text and text.count("time stable, eigen flutter") == 2
    assert json.dumps(bad)  # JSON-able, as results.json needs
