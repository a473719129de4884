"""Tests of ``smahc reproduce`` and :mod:`smahc.reproduce`.

The pipeline smoke test runs a reduced subset (hidden ``--only fig4,fig9``, 3-5 s). The
whole ``--quick`` run (2-4 minutes on the shared 2 cores since issue 20's driver and maps) is
marked slow and checks the classical rows against their published values. Trend checks and
helpers are tested on analytic series.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from smahc import reproduce as R
from smahc.cli import main


def _targets_md_rows(shared_dir):
    """Table rows (cells) of shared/reference/targets.md, header and rule lines excluded."""
    rows = []
    for line in (shared_dir / "reference" / "targets.md").read_text().splitlines():
        if not line.startswith("|") or re.match(r"^\|[-| ]+\|$", line):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] == "case":
            continue
        rows.append(cells)
    return rows


def test_targets_cover_every_row_of_targets_md(shared_dir):
    """TARGETS holds every row of reference/targets.md, case / quantity / value verbatim,
    and nothing else (the source is the file itself)."""
    md = _targets_md_rows(shared_dir)
    assert len(md) == len(R.TARGETS) == 17
    mine = {(t.case, t.quantity, t.value) for t in R.TARGETS}
    for cells in md:
        assert (cells[0], cells[1], cells[2]) in mine, cells
    assert len({t.id for t in R.TARGETS}) == len(R.TARGETS)
    assert all(set(t.stages) <= set(R.STAGES) for t in R.TARGETS)


def test_observed_order_recovers_analytic_rates():
    """v(n) = L + C n^-p gives p exactly (to 1e-8) from three meshes of any ratio, and from
    the errors when L is given; a non-monotone sequence gives NaN."""
    n = np.array([4.0, 6.0, 8.0, 12.0])
    for p in (2.0, 4.0):
        v = 512.6 - 30.0 * n**-p
        np.testing.assert_allclose(R.observed_order(n, v), p, rtol=1e-8)
        np.testing.assert_allclose(R.observed_order(n, v, exact=512.6), p, rtol=1e-10)
    assert np.isnan(R.observed_order([1, 2, 3], [1.0, 2.0, 1.5])[0])


def test_crossing_is_exact_for_a_linear_function():
    """The sign change of y = 2 (x - 103.3) on a 10-point grid is 103.3 (linear
    interpolation is exact for a linear function; 1e-12)."""
    x = np.arange(0.0, 200.0, 10.0)
    assert R.crossing(x, 2 * (x - 103.3)) == pytest.approx(103.3, abs=1e-12)
    assert math.isnan(R.crossing(x, x + 1.0))


def test_closed_forms():
    """ss_rect_buckling_exact is pi^2 h^2 (1 + (a/b)^2) / (12 (1 + nu) alpha a^2) and
    biaxial_parameter inverts N = E h alpha dT / (1 - nu): for a square, dT_cr of the SS
    formula gives N_cr a^2 / (pi^2 D) = 2 (the SS square's biaxial buckling load, exact)."""
    a, h = 0.3, 1e-3
    dT = R.ss_rect_buckling_exact(a, a, h)
    nu, alpha = R.ISOTROPIC["nu12"], R.ISOTROPIC["alpha1"]
    assert dT == pytest.approx(math.pi**2 * h**2 * 2 / (12 * (1 + nu) * alpha * a**2), rel=1e-14)
    assert R.biaxial_parameter(dT, a, h) == pytest.approx(2.0, rel=1e-12)


def test_classical_buckling_against_closed_form():
    """Isotropic SS 0.4 x 0.3 plate, immovable edges, 8 x 8: dT_cr within 1 % of the closed
    form (targets.md); clamped square N_cr a^2 / (pi^2 D) within 1 % of 5.30 (Timoshenko &
    Gere)."""
    r = R.classical_buckling()
    assert r["ss_rect"]["dT_cr"] == pytest.approx(r["ss_rect"]["exact"], rel=0.01)
    assert r["clamped_square"]["N_cr_param"] == pytest.approx(5.30, rel=0.01)


def test_check_fig4_shape_accepts_a_postbuckling_curve_and_rejects_a_bifurcation():
    """A sqrt-like monotone curve from 0 passes; the same curve delayed by a bifurcation
    (zero up to 30 C) fails the no-bifurcation criterion."""
    dT = np.arange(0.0, 101.0, 10.0)
    ok = R.check_fig4_shape(dT, 0.25 * np.sqrt(dT))
    assert ok.outcome == "pass"
    w = np.where(dT > 30, 0.3 * np.sqrt(np.clip(dT - 30, 0, None)), 0.0)
    bad = R.check_fig4_shape(dT, w)
    assert bad.outcome == "fail" and not bad.values["no_bifurcation"]


def test_check_smahc_crossover_logic():
    """Synthetic inward-then-outward paths crossing at 103 C pass; a crossover at 120 C
    (outside 5 %) fails; a shallower H/h = 3 path fails the 'deeper' criterion."""
    dT = np.arange(0.0, 201.0, 10.0)
    w1 = 0.002 * (dT - 103.0) * np.where(dT < 103, dT / 103.0, 1.0)
    w3 = 1.6 * w1
    assert R.check_smahc_crossover(dT, w1, w3, 103.0, 103.0).outcome == "pass"
    assert R.check_smahc_crossover(dT, w1, w3, 120.0, 103.0).outcome == "fail"
    c = R.check_smahc_crossover(dT, w1, 0.5 * w1, 103.0, 103.0)
    assert c.outcome == "fail" and not c.values["H3_deeper_below"]


def test_check_plate_boundary_trend():
    """Decreasing below dT_cr with the first static failure at 45 C passes; the same with
    the first failure at 30 C fails and says where."""
    dT = [0.0, 10.0, 20.0, 30.0, 40.0, 45.0]
    lam = [537.0, 430.0, 294.0, 150.0, 160.0, float("nan")]
    st = ["flutter"] * 5 + ["static_not_converged"]
    assert R.check_plate_boundary_trend(dT, lam, st, 22.4).outcome == "pass"
    st2 = ["flutter"] * 3 + ["static_not_converged"] * 3
    c = R.check_plate_boundary_trend(dT, lam[:3] + [float("nan")] * 3, st2, 22.4)
    assert c.outcome == "fail" and c.values["first_static_failure"] == 30.0


def _classical_data(f):
    """Stage data holding each classical target's reference value times ``f(tol)``."""
    ex = math.pi**2 * np.array([2.0, 5.0, 5.0])
    r = R.ss_rect_buckling_exact(0.4, 0.3, 1e-3)
    return {
        "classical_modes": {"ss": ex * f(0.005), "clamped": np.array([35.99, 73.39]) * f(0.005)},
        "classical_buckling": {
            "ss_rect": {"dT_cr": r * f(0.01), "exact": r, "a": 0.4, "b": 0.3, "h": 1e-3},
            "clamped_square": {"N_cr_param": 5.30 * f(0.01), "dT_cr": 1.0}},
        "classical_flutter": {"ss": {"lambda_cr": 512.6 * f(0.01)},
                              "clamped": {"lambda_cr": 850.0 * f(0.015)},
                              "span": [{"lambda_cr": 343.3 * f(0.01), "b_over_a": 10.0,
                                        "ny": 80}],
                              "span_extrapolated": 343.3},
        "paper_buckling": {"plate": {"dT_cr": 22.5 * f(0.03)},
                           "smahc_plate": {"dT_cr": 137.0 * f(0.05)}},
    }


CLASSICAL_ROWS = ("ss-modes", "clamped-modes", "ss-rect-buckling", "clamped-biaxial",
                  "ss-flutter", "clamped-flutter", "2d-flutter", "plate-buckling",
                  "smahc-plate-buckling")


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_every_valued_row_fails_just_outside_its_tolerance(sign):
    """Negative controls of the valued rows: each published value (targets.md: exact SS
    frequencies, Leissa's clamped ones, the closed-form buckling rise, Timoshenko & Gere's
    5.30, Dowell's 512.6 and 343.3, 850, the paper's 22.5 and 137 C) passes at half its
    tolerance off and fails at 1.5 times it, on either side; a NaN fails."""
    from smahc.reproduce.rows import _row_checks

    inside = _row_checks(_classical_data(lambda tol: 1.0 + sign * 0.5 * tol))
    outside = _row_checks(_classical_data(lambda tol: 1.0 + sign * 1.5 * tol))
    nan = _row_checks(_classical_data(lambda tol: float("nan")))
    for rid in CLASSICAL_ROWS:
        assert inside[rid].outcome == "pass", (rid, inside[rid])
        assert outside[rid].outcome == "fail", (rid, outside[rid])
        assert nan[rid].outcome == "fail", (rid, nan[rid])


def test_newmark_and_trend_rows_fail_on_a_wrong_input():
    """The Newmark row fails an energy error of 2e-6 (criterion < 1e-6) and a failed run;
    Fig. 5's check fails a shell that bifurcates (no deflection at the first step) and an
    H/h order that is reversed; Figs. 10-11's fails a SMAHC plate only 1.2 x the composite
    (criterion 1.5 x) and an H/h = 3 shell below the H/h = 1 one."""
    from smahc.reproduce.rows import _row_checks

    def nm(err, status="ok"):
        return {"newmark": {"available": True, "periods": 1000, "steps_per_period": 64,
                            "runs": [{"status": status, "max_rel_error": err,
                                      "amplitude_w_over_h": 1e-3}]}}

    assert _row_checks(nm(1e-8))["newmark"].outcome == "pass"
    assert _row_checks(nm(2e-6))["newmark"].outcome == "fail"
    assert _row_checks(nm(1e-8, "nonfinite"))["newmark"].outcome == "fail"
    dT = np.arange(0.0, 101.0, 20.0)
    wp = np.where(dT > 30, 0.5 * np.sqrt(np.clip(dT - 30, 0, None)), 0.0)
    w1, w3 = 0.3 * np.sqrt(dT), 0.2 * np.sqrt(dT)
    assert R.check_shells_no_buckling(dT, wp, w1, w3).outcome == "pass"
    assert R.check_shells_no_buckling(dT, wp, wp, w3).outcome == "fail"  # shell bifurcates
    assert R.check_shells_no_buckling(dT, wp, w3, w1).outcome == "fail"  # H/h order reversed

    def ser(lam):
        return {"dT": [0.0, 50.0, 100.0], "lambda_cr": lam, "status": ["flutter"] * 3}

    plate = ser([500.0, 200.0, 150.0])
    shells = {"composite": (ser([600.0, 500.0, 400.0]), ser([900.0, 800.0, 700.0]))}
    good = R.check_smahc_flutter_trend(plate, [ser([600.0, 900.0, 800.0])], shells, 20.0, 137.0)
    assert good.outcome == "pass"
    low = R.check_smahc_flutter_trend(plate, [ser([600.0, 240.0, 800.0])], shells, 20.0, 137.0)
    assert low.outcome == "fail" and not low.values["A_far_above"]
    flip = {"composite": shells["composite"][::-1]}
    c = R.check_smahc_flutter_trend(plate, [ser([600.0, 900.0, 800.0])], flip, 20.0, 137.0)
    assert c.outcome == "fail" and not c.values["B_larger_H_more_stable"]


def test_check_plate_boundary_trend_counts_a_fold_as_the_lost_state():
    """Regression (issue 20 turned the plate's Newton failures into folds): a fold at 30 C is
    where the aerostatic state is first lost (fail, said with the fold's lambda), not
    "nowhere ... Newton did not converge at lambda = 0"; a first fold at 45 C passes."""
    dT = [0.0, 10.0, 20.0, 30.0, 40.0, 45.0]
    lam = [537.0, 430.0, 294.0, 138.5, 150.1, 155.0]
    st = ["flutter"] * 3 + ["fold"] * 3
    c = R.check_plate_boundary_trend(dT, lam, st, 22.4, fold=[None] * 3 + [138.5, 150.1, 155.0])
    assert c.outcome == "fail" and c.values["first_static_failure"] == 30.0
    assert "folds at lambda = 138.5" in c.computed and "between 20 and 30 C" in c.note
    assert "lambda = 0" not in c.note
    st2 = ["flutter"] * 5 + ["fold"]
    assert R.check_plate_boundary_trend(dT, lam, st2, 22.4).outcome == "pass"


def test_unknown_stage_is_refused():
    """--only with an unknown stage: exit 2, the message names --only (no traceback)."""
    assert main(["reproduce", "--only", "fig99", "--out", "x"]) == 2


def test_out_must_be_a_directory(tmp_path, capsys):
    """--out naming an existing file: exit 2 and a one-line error naming --out."""
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert main(["reproduce", "--quick", "--only", "fig4", "--out", str(f)]) == 2
    assert "--out" in capsys.readouterr().err


def test_report_lists_every_row_even_when_nothing_was_computed(shared_dir):
    """With no stage run, every row is 'not computed' and report.md still has a table line
    for each row of targets.md (case text verbatim, pipes escaped)."""
    rows = R.evaluate_rows({}, ())
    assert [r.check.outcome for r in rows] == ["not computed"] * 17
    res = R.ReproduceResult(R.ReproduceSettings.quick(), (), {}, tuple(rows), {"total": 0.0})
    text = R.report_markdown(res)
    table = [ln for ln in text.splitlines() if re.match(r"^\| \d+ \|", ln)]
    assert len(table) == 17
    for cells in _targets_md_rows(shared_dir):
        assert cells[0] in text


def test_reproduce_pipeline_subset(tmp_path, capsys, shared_dir):
    """`smahc reproduce --quick --only fig4,fig9 --json`: the two figures, results.json and
    report.md are written; the report has a row for every row of targets.md (the rows not
    computed say so); results.json parses and holds the series; the JSON summary is one
    object with the row outcomes. Fig. 4's shell path passes its trend (the paper's Fig. 4:
    a curved panel deflects from the first degree, monotonically, flattening at high
    ``dT``; docs/validation.md row 17), and the check is not a constant: the same series
    with its last point lowered below the previous one fails it."""
    out = tmp_path / "rep"
    rc = main(["reproduce", "--quick", "--only", "fig4,fig9", "--jobs", "1", "--out",
               str(out), "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert (out / "fig04.png").stat().st_size > 1000
    assert (out / "fig09.png").stat().st_size > 1000
    assert not (out / "fig10.png").exists()
    report = (out / "report.md").read_text()
    for cells in _targets_md_rows(shared_dir):
        assert cells[0] in report, cells[0]
    table = [ln for ln in report.splitlines() if re.match(r"^\| \d+ \|", ln)]
    assert len(table) == 17
    res = json.loads((out / "results.json").read_text())
    assert len(res["rows"]) == 17 and set(res["series"]) == {"fig4", "fig9"}
    by_id = {r["id"]: r for r in summary["rows"]}
    assert by_id["fig4-shape"]["outcome"] == "pass"
    f4 = res["series"]["fig4"]
    w_bad = list(f4["wmax_over_h"])
    w_bad[-1] = w_bad[-2] - 1e-3  # a fall at the top of the range: not monotone
    assert R.check_fig4_shape(f4["dT"], w_bad).outcome == "fail"
    assert by_id["ss-modes"]["outcome"] == "not computed"
    # Fig. 9: the marked coalescence is the pair (0, 1) (the paper's aerostatic modes 1-2),
    # and the tracked modes 1 and 2 are real and distinct at lambda = 0
    f9 = res["series"]["fig9"]
    assert f9["pair"] == [0, 1]
    assert f9["freq"][0][0] < f9["freq"][0][1]
    assert 0 < f9["lambda_cr"] < f9["lam"][-1]
    # no partial files left behind by the atomic writes
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


@pytest.mark.slow
def test_reproduce_quick_full_run(tmp_path, capsys):
    """The README's main job, `smahc reproduce --quick` (2 processes; 2-4 minutes on 2
    shared cores since issue 20's driver; here without the time maps): every row is
    evaluated, all eight figures are
    written (Figs. 10-11 from the stability maps), and the classical rows pass
    their published values and tolerances (targets.md: exact SS frequencies, Leissa,
    closed-form buckling, Timoshenko & Gere 5.30, Dowell 512.6, ~850, Hedgepeth 343.3,
    O(h^4) refinement, Newmark energy < 1e-6); the paper's buckling temperatures pass
    (22.5 C +- 3 %, 137 C +- 5 %); the 563 row is compared, not matched, with the
    bilinear (locking) value above the converged bicubic one."""
    out = tmp_path / "q"
    # every stage but the time maps (issue 31: a minute of CPU on their own, tested on a
    # 4 x 4 mesh in tests/test_reproduce_timemap.py)
    stages = ",".join(s for s in R.STAGES if s not in ("timemap", "romfamily"))
    assert main(["reproduce", "--quick", "--only", stages, "--jobs", "2", "--out", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    for k in range(4, 12):
        assert (out / f"fig{k:02d}.png").exists()
    rows = {r["id"]: r for r in summary["rows"]}
    assert "not computed" not in {r["outcome"] for r in rows.values()}
    for rid in ("ss-modes", "clamped-modes", "ss-rect-buckling", "clamped-biaxial",
                "ss-flutter", "clamped-flutter", "2d-flutter", "refinement", "newmark",
                "plate-buckling", "smahc-plate-buckling"):
        assert rows[rid]["outcome"] == "pass", (rid, rows[rid])
    assert rows["shell-563"]["outcome"] == "differs"
    res = json.loads((out / "results.json").read_text())
    s563 = res["series"]["shell563"]
    assert s563["converged"]
    assert s563["paper"]["lambda_cr"] > s563["lambda_converged"]
    # Figs. 10-11 from the stability maps: the preset meshes at 3 temperatures, the converged
    # meshes not computed at this level; every interval of every map in the report
    maps = {k: v for k, v in res["series"].items() if k.startswith("map_")}
    assert len(maps) == 14
    for k, m in maps.items():
        assert len(m["dT"]) == (3 if m["mesh"] == "preset" else 0), k
    report = (out / "report.md").read_text()
    assert "## Stability maps (Figs. 10-11)" in report
    assert (out / "fig10-boundaries.png").exists() and (out / "fig11-boundaries.png").exists()


def test_a_job_that_raises_is_reported_not_returned_as_numbers(monkeypatch):
    """A stage whose job raises marks its rows 'error' with the message, keeps nothing of
    it in the data, and the other jobs of the run still complete."""
    def boom(**kw):
        raise RuntimeError("synthetic failure")

    monkeypatch.setattr("smahc.reproduce.jobs.classical_modes", boom)  # resolved by name
    res = R.run_reproduction(R.ReproduceSettings.quick(jobs=1), ["buckling", "classical"])
    rows = {r.target.id: r.check for r in res.rows}
    assert rows["ss-modes"].outcome == "error" and "synthetic failure" in rows["ss-modes"].note
    assert "classical_modes" in res.errors and "classical_modes" not in res.data
    assert rows["plate-buckling"].outcome == "pass"  # 22.41 C vs 22.5 C +- 3 % (paper)
    assert rows["ss-flutter"].outcome == "pass"  # same stage, another job: 512.6 +- 1 %
