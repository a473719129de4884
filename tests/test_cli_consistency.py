"""The flutter, stability-map, static and modes commands agree with each other (issue 30).

Each test names the inconsistency it guards against and the independent reference it is
checked with.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fe_fixtures import ss_aluminium_toml

from smahc.cli import main
from solver.config import load_config
from solver.model import build_model


def _run(capsys, argv):
    """``smahc ARGV`` in process: (exit status, stdout, stderr)."""
    try:
        rc = main(list(argv))
    except SystemExit as e:  # argparse errors and explicit exits
        rc = e.code
    out, err = capsys.readouterr()
    return (0 if rc is None else int(rc)), out, err


# ----------------------------------------------------------------- 1. shell-3, dT = 110
@pytest.fixture(scope="module")
def shell3():
    return build_model(load_config("paper-shell-3"))


def _brute_force_coalescence(model, dT, lam_lo, lam_hi, dlam):
    """First merge of the two lowest ``kbar`` of the dense full problem on a fine grid.

    Independent of the scan: the static state by plain Newton (:func:`solve_static`)
    continued in ``lambda`` (steps of 5 from ``lambda = 0``, then ``dlam``), the full
    condensed eigenproblem (dense, all eigenvalues) at every grid point, the start where
    the lowest pair first turns complex (linear interpolation of ``Re k1 - Re k0`` is not
    used: the end of the last real point and the first complex point bracket it).
    """
    from solver.flutter import aeroelastic_eigs
    from solver.static import solve_static

    st = solve_static(model, dT, 0.0)
    for d in np.linspace(0.0, dT, int(np.ceil(dT / 5.0)) + 1)[1:]:
        st = solve_static(model, float(d), 0.0, W0=st.W)
        assert st.converged
    W = st.W
    for lam in np.arange(0.0, lam_lo, 5.0)[1:]:
        st = solve_static(model, dT, float(lam), W0=W)
        assert st.converged, lam
        W = st.W
    prev = None
    for lam in np.arange(lam_lo, lam_hi + 1e-9, dlam):
        st = solve_static(model, dT, float(lam), W0=W)
        assert st.converged, lam
        W = st.W
        k = aeroelastic_eigs(model, W, dT, float(lam), k=4)
        merged = abs(k[0].imag) > 1e-6 * abs(k[0])
        if merged:
            return prev, float(lam)
        prev = float(lam)
    return prev, None


@pytest.mark.slow
def test_shell3_dT110_default_flutter_is_the_verified_boundary(shell3, capsys):
    """``smahc flutter paper-shell-3 --dT 110`` (default, early-stopping scan) gives the
    verified boundary of ``--complete``, not a projected estimate marked not_converged.

    On main it gave 238.77 ``not_converged``: the projected problem merged the lowest pair
    at 238.96 (full problem: k0 = 240.7, k1 = 405, real), the scan stopped there, and the
    full problem's search for the crossing asked the static tracker for lambda = 240.45,
    which its march never reached (after a failed step it bisected towards the failed
    point forever without trying it again). Reference: the dense full eigenproblem on a
    grid of 0.05 in ``lambda`` from 238 to 241 on Newton-continued static states (this
    file's ``_brute_force_coalescence``); the boundary must lie in its bracket widened by
    ``tol = 0.1``.
    """
    lo, hi = _brute_force_coalescence(shell3, 110.0, 238.0, 241.0, 0.05)
    assert lo is not None and hi is not None
    rc, out, _ = _run(capsys, ["flutter", "paper-shell-3", "--dT", "110", "--json"])
    assert rc == 0
    d = json.loads(out)
    assert d["status"] == ["flutter"]
    lam = d["lambda_cr"][0]
    assert lo - 0.1 <= lam <= hi + 0.1, (lam, lo, hi)
    first = min((i for i in d["intervals"][0] if i["criterion"] == "coalescence"),
                key=lambda i: i["start"])
    assert first["verified"]
    # the scan went at least as far as the boundary it reports
    assert d["lambda_scanned"][0] >= lam
    rc, out, _ = _run(capsys, ["flutter", "paper-shell-3", "--dT", "110", "--complete",
                               "--json"])
    assert rc == 0
    dc = json.loads(out)
    assert abs(dc["lambda_cr"][0] - lam) <= 0.1
    assert abs(dc["lambda_cr_damped"][0] - d["lambda_cr_damped"][0]) <= 0.1


def test_static_tracker_march_retries_the_failed_target():
    """``_StaticTracker._march`` reaches a target that fails from far away but succeeds
    from close by (main bisected towards the failed target and gave up within
    ``min_step`` of it). Analytic stand-in: a one-DOF "Newton" that converges only over
    steps of at most 0.3 in ``lambda``; the march from 0 to 1 must return the state at 1.
    """
    from solver.flutter.aerostatic import _StaticTracker

    tr = _StaticTracker.__new__(_StaticTracker)
    tr.points, tr.min_step, tr.max_step, tr.first_fail, tr.last_ok = [], 0.05, 10.0, np.inf, 0.0
    calls = []

    def continued(lam, lam_from, W_from, branch):
        calls.append(lam)
        return None if abs(lam - lam_from) > 0.3 else np.array([lam])

    tr._continued = continued
    W = tr._march(0.0, np.array([0.0]), 1.0, "initial")
    assert W is not None and W[0] == 1.0
    assert len(calls) < 20


# ----------------------------------------------------------------- 2. one lambda_cr
PLATE_TOML = ss_aluminium_toml("consistency-plate")


@pytest.fixture(scope="module")
def plate_toml(tmp_path_factory):
    p = tmp_path_factory.mktemp("consistency") / "plate.toml"
    p.write_text(PLATE_TOML)
    return str(p)


@pytest.mark.parametrize("criterion", ["coalescence", "damped"])
def test_lambda_cr_is_the_boundary_under_the_criterion_in_every_command(capsys, plate_toml,
                                                                       criterion):
    """One rule (docs/stability.md): ``lambda_cr`` is the first instability under
    ``--criterion``; ``lambda_cr_coalescence`` and ``lambda_cr_damped`` name both.

    On main ``flutter --criterion damped`` printed the coalescence value as ``lambda_cr``
    while ``stability-map`` printed the damped one. References: the Python API
    (``flutter_boundary(..., criterion=...).boundary()``, its fields ``lambda_cr`` =
    coalescence and ``lambda_cr_damped``) and the stability map of the same point, within
    the bracket tolerance 0.1 of both; on this 4 x 4 plate at dT = 0 the damped boundary
    lies above the coalescence one (the damped criterion needs ``Im kbar`` beyond the
    aerodynamic damping), so the two are told apart.
    """
    from solver.flutter import flutter_boundary

    model = build_model(load_config(plate_toml))
    api = flutter_boundary(model, 0.0, criterion=criterion)
    assert api.lambda_cr_damped > api.lambda_cr + 0.5
    assert api.lambda_cr_coalescence == api.lambda_cr
    want = api.lambda_cr if criterion == "coalescence" else api.lambda_cr_damped
    assert api.boundary() == want

    rc, out, _ = _run(capsys, ["flutter", plate_toml, "--criterion", criterion, "--json"])
    assert rc == 0
    f = json.loads(out)
    assert f["lambda_cr"][0] == pytest.approx(want, abs=1e-9)
    assert f["lambda_cr_coalescence"][0] == pytest.approx(api.lambda_cr, abs=1e-9)
    assert f["lambda_cr_damped"][0] == pytest.approx(api.lambda_cr_damped, abs=1e-9)
    assert f["omega_cr"][0] == pytest.approx(api.frequency(), abs=1e-9)

    rc, out, _ = _run(capsys, ["stability-map", plate_toml, "--dT", "0", "--lam-max", "1200",
                               "--criterion", criterion, "--json"])
    assert rc == 0
    m = json.loads(out)
    assert m["lambda_cr"][0] == pytest.approx(want, abs=0.1)
    assert m["lambda_cr_coalescence"][0] == pytest.approx(api.lambda_cr, abs=0.1)
    assert m["lambda_cr_damped"][0] == pytest.approx(api.lambda_cr_damped, abs=0.1)

    # the text of both commands prints the same lambda_cr (2 decimals)
    rc, out, _ = _run(capsys, ["flutter", plate_toml, "--criterion", criterion])
    assert rc == 0 and f"lambda_cr is the first instability under {criterion}" in out
    row = out.strip().splitlines()[-1].split()
    assert float(row[1]) == pytest.approx(want, abs=0.006)
    rc, out, _ = _run(capsys, ["stability-map", plate_toml, "--dT", "0", "--criterion",
                               criterion])
    assert rc == 0
    row = out.strip().splitlines()[-1].split()
    assert float(row[1]) == pytest.approx(want, abs=0.1)


# ----------------------------------------------------------------- 3. remote-branch flutter
@pytest.mark.slow
def test_remote_branch_flutter_has_the_frequency_of_its_complex_pair():
    """Beyond the snap-through of paper-shell-1 at dT = 45 (preset mesh) the remote branch
    is unstable from its start under both criteria; main labelled its coalescence interval
    ``flutter`` with frequency 0.0 (``sqrt(max(Re kbar, 0))`` of a pair with
    ``Re kbar < 0``).

    The label is right: independently, the dense full eigenproblem at the branch's first
    state has a complex pair (``|Im kbar| > 0.1 |kbar|``), not a real ``kbar < 0``
    (divergence). The frequency was wrong: it must be the oscillation of that pair,
    ``|Im sqrt(-kbar)|`` (``Omega = sqrt(-kbar)`` without damping), within 1 %, and agree
    with the damped interval's ``Im(Omega)`` (with ``g_a``) there within 5 %.
    """
    from solver.flutter import aeroelastic_eigs, stability_along_lambda

    model = build_model(load_config("paper-shell-1"))
    st = stability_along_lambda(model, 45.0, lam_max=240.0)
    flutter = [i for i in st.intervals if i.kind == "flutter"]
    assert flutter and all(np.isfinite(i.frequency) and i.frequency > 0 for i in flutter)
    remote = [i for i in flutter if i.branch == 1 and i.criterion == "coalescence"]
    damped = [i for i in flutter if i.branch == 1 and i.criterion == "damped"]
    assert len(remote) == 1 and len(damped) == 1
    iv = remote[0]
    lam, W = st.state_near(iv.start, 1)
    assert abs(lam - iv.start) < 1e-6
    k = aeroelastic_eigs(model, W, 45.0, lam, k=6)
    i, j = iv.pair_at_start
    pair = k[[i, j]]
    assert np.all(np.abs(pair.imag) > 0.1 * np.abs(pair)), pair
    assert np.all(pair.real < 0)  # the case that gave 0.0
    expect = float(np.mean(np.abs(np.sqrt(-pair).imag)))
    assert iv.frequency == pytest.approx(expect, rel=0.01)
    assert iv.frequency == pytest.approx(damped[0].frequency, rel=0.05)


# ----------------------------------------------------------------- 4. past a fold; exit 1
@pytest.mark.slow
def test_past_a_fold_static_modes_and_flutter_agree(capsys, plate_toml, tmp_path):
    """The 4 x 4 plate heated to dT = 2 C (buckled: dT_cr = 0.70) folds at lambda ~ 218.5
    (``flutter``: kind ``fold``, no state beyond it). On main ``static --lam 230`` restarted
    from the undeformed shape and reported the unstable flat state ``converged True``
    while ``modes`` said no static state. Now both use the state flutter uses and say none
    exists there (exit 1, the contract of docs/reliability.md), and below the fold they
    report the same state.

    Independent reference for the fold: plain Newton (:func:`solve_static`) continued in
    ``lambda`` in steps of 10 to 200, then of 1, from the heated state: it converges up to
    218 and not at 219 (or jumps by more than 0.2 h); the fold lies within 1 of flutter's.
    """
    from solver.static import solve_static

    rc, out, _ = _run(capsys, ["flutter", plate_toml, "--dT", "2", "--json"])
    assert rc == 0
    f = json.loads(out)
    assert f["status"] == ["fold"]
    lam_fold = f["lambda_fold"][0]

    from smahc.commands.fe import static_state_at

    model = build_model(load_config(plate_toml))
    st, _ = static_state_at(model, 2.0, 0.0)  # the heated (buckled) state at lambda = 0
    W, w0, last = st.W, st.wmax_over_h, 0.0
    for lam in [*np.arange(10.0, 201.0, 10.0), *np.arange(201.0, 240.0, 1.0)]:
        s = solve_static(model, 2.0, float(lam), W0=W)
        if not s.converged or abs(s.wmax_over_h - w0) > 0.2:
            break
        W, w0, last = s.W, s.wmax_over_h, float(lam)
    assert abs(last - lam_fold) <= 1.0, (last, lam_fold)

    for cmd in ("static", "modes"):
        rc, out, err = _run(capsys, [cmd, plate_toml, "--dT", "2", "--lam",
                                     f"{lam_fold + 12:g}", "--json"])
        assert rc == 1, (cmd, out, err)
        assert len(err.strip().splitlines()) == 1 and "did not converge" in err
        d = json.loads(out)
        if cmd == "static":
            assert d["converged"] == [False] and d["wmax_over_h"] == [None]
            assert d["status"] == ["no_static_state"]
        else:
            assert d["static_converged"] is False and d["omega_nondim"] is None
    below = f"{lam_fold - 18:g}"
    png = tmp_path / "static.png"
    rc, out, _ = _run(capsys, ["static", plate_toml, "--dT", "2", "--lam", below, "--plot",
                               str(png), "--json"])
    assert rc == 0 and png.stat().st_size > 1000
    ws = json.loads(out)["wmax_over_h"][0]
    rc, out, _ = _run(capsys, ["modes", plate_toml, "--dT", "2", "--lam", below, "--json"])
    assert rc == 0
    assert json.loads(out)["wmax_over_h"] == pytest.approx(ws, abs=1e-9)


def test_flutter_and_map_exit_1_when_a_boundary_did_not_converge(capsys, plate_toml,
                                                                  monkeypatch):
    """docs/reliability.md, "Exit status": a result holding a value that did not converge is
    printed (JSON on stdout, the status saying why), then one line on stderr, exit 1. On
    main ``flutter`` exited 0 with ``not_converged``. The solver is replaced by one that
    returns ``not_converged`` (the plumbing is what is tested; the physics that produced
    it is item 1's test)."""
    import solver.flutter as sf
    from solver.flutter import FlutterResult

    nan = float("nan")

    def fake(model, dTs, criterion="coalescence", **kw):
        return [FlutterResult(float(d), 300.0, nan, nan, 20.0, nan, (0, 1), "not_converged",
                              criterion, 0.1, 6, 1, ("projected estimate kept",))
                for d in dTs]

    monkeypatch.setattr(sf, "boundary_over_temperature", fake)
    rc, out, err = _run(capsys, ["flutter", plate_toml, "--dT", "0,5", "--json"])
    assert rc == 1
    assert json.loads(out)["status"] == ["not_converged"] * 2
    assert len(err.strip().splitlines()) == 1
    assert err.startswith("smahc flutter: error: flutter boundary") and "dT = 5" in err
    rc, out, err = _run(capsys, ["flutter", plate_toml, "--dT", "0"])
    assert rc == 1 and "not_converged" in out and len(err.strip().splitlines()) == 1


def test_answers_that_are_not_failures_exit_0(capsys, plate_toml):
    """A fold, or no boundary below ``lam_max``, is an answer: exit 0 (the 4 x 4 plate at
    dT = 2 folds at ~218.5; with ``--lam-max 100`` nothing is found below 100)."""
    rc, out, _ = _run(capsys, ["flutter", plate_toml, "--dT", "2", "--lam-max", "100",
                               "--json"])
    assert rc == 0 and json.loads(out)["status"] == ["no_flutter_below_lam_max"]
    rc, out, _ = _run(capsys, ["stability-map", plate_toml, "--dT", "2", "--lam-max", "300",
                               "--json"])
    assert rc == 0
    assert [i["kind"] for i in json.loads(out)["intervals"][0]] == ["fold"]
    # no instability below lam_max: the text says "none" (main printed "open")
    rc, out, _ = _run(capsys, ["stability-map", plate_toml, "--dT", "2", "--lam-max", "100"])
    assert rc == 0 and out.strip().splitlines()[-1].split()[1:] == ["none", "stable"]


# ----------------------------------------------------------------- 5. no nan in text
@pytest.mark.slow
def test_modes_text_prints_a_word_for_a_negative_omega_squared(capsys):
    """``smahc modes paper-shell-1 --dT 40 --lam 220`` printed ``nan`` for mode 1: the
    in-vacuo tangent about that aerostatic state has ``omega^2 < 0`` (independently: the
    JSON's ``omega2_nondim[0] < 0`` and ``omega_nondim[0]`` null). The text says "none"."""
    argv = ["modes", "paper-shell-1", "--dT", "40", "--lam", "220"]
    rc, out, _ = _run(capsys, argv)
    assert rc == 0 and "nan" not in out.lower()
    assert "none (omega^2 < 0)" in out.splitlines()[2]
    rc, js, _ = _run(capsys, [*argv, "--json"])
    d = json.loads(js)
    assert d["omega_nondim"][0] is None and d["omega2_nondim"][0] < 0
    assert all(w is not None and w > 0 for w in d["omega_nondim"][1:])


def test_evaluate_text_says_why_there_is_no_heating_ratio():
    """``smahc evaluate`` text printed "heating / oracle nan" when the oracle heats
    nothing; now a word, and the JSON keeps null. Checked on the text of summaries that
    differ only in the oracle's heating (0, absent, and 2.0 with a ratio)."""
    from smahc.commands.agents import _human_evaluate

    base = {"controller": "max", "episodes": 3, "seed": 0, "flutter_free_fraction": 1.0,
            "mean_amplitude_over_h": 0.01, "max_amplitude_over_h": float("nan"),
            "heating_energy": 5.0, "time_beyond_lambda_cr": 0.0, "ends": {"truncated": 3}}
    zero = _human_evaluate({**base, "oracle_heating_energy": 0.0,
                            "heating_over_oracle": float("nan")})
    none = _human_evaluate({**base, "oracle_heating_energy": float("nan"),
                            "heating_over_oracle": float("nan")})
    some = _human_evaluate({**base, "oracle_heating_energy": 2.0, "heating_over_oracle": 2.5,
                            "heating_over_oracle_ci95": [2.1, 2.9]})
    for txt in (zero, none, some):
        assert "nan" not in txt.lower()
    assert "n/a (oracle heats nothing)" in zero
    assert "n/a (no oracle)" in none
    assert "2.50 (mean of episodes; 95 % CI [2.10, 2.90])" in some


def test_heating_ratio_interval_is_positive_and_agrees_with_the_normal_one_when_it_can():
    """``ratio_statistics``: the mean's 95 % interval of per-episode heating ratios. On
    main it was ``mean -+ 1.96 s / sqrt(n)``, negative for a few spread-out ratios
    (``[0.01, 0.02, 3.0]``: lower end -0.94). Now a percentile bootstrap with a fixed
    seed: inside ``[min, max]`` of the ratios, the same in every run, and, where the normal
    interval is valid (400 log-normal ratios, central limit theorem), equal to it within
    10 % of its half-width (reference: the normal interval itself)."""
    from agents.evaluate import ratio_statistics

    few = ratio_statistics([0.01, 0.02, 3.0], "q")
    lo, hi = few["q_ci95"]
    assert 0.01 <= lo < few["q"] < hi <= 3.0
    assert ratio_statistics([0.01, 0.02, 3.0], "q") == few  # deterministic

    r = np.random.default_rng(7).lognormal(0.0, 0.5, 400)
    st = ratio_statistics(r, "q")
    half = 1.959963984540054 * r.std(ddof=1) / np.sqrt(r.size)
    assert st["q_ci95"][0] == pytest.approx(r.mean() - half, abs=0.1 * half)
    assert st["q_ci95"][1] == pytest.approx(r.mean() + half, abs=0.1 * half)
    one = ratio_statistics([1.5], "q")
    assert one["q"] == 1.5 and all(np.isnan(one["q_ci95"]))


# ----------------------------------------------------------------- 6. validate --tau-end
@pytest.mark.slow
def test_validate_tau_end_takes_effect(capsys, plate_toml):
    """``smahc validate --tau-end`` was replaced by the automatic record ``12 / sigma``
    (95.2 on this 4 x 4 plate at dT = 0) whatever its value; now a given value is the
    record length of every trial (``time.tau_end`` in the JSON, and the onset is still
    found: a record of 60 holds ~400 periods of the flutter frequency 42.8 omega0)."""
    rc, out, err = _run(capsys, ["validate", plate_toml, "--dT", "0", "--tau-end", "60",
                                 "--json"])
    assert rc == 0, err
    t = json.loads(out)["time"]
    assert t["tau_end"] == 60.0
    assert t["lambda_cr"] is not None


@pytest.mark.parametrize("value", ["10", "1e6", "nan"])
def test_validate_tau_end_outside_its_range_is_one_line_exit_2(capsys, plate_toml, value):
    """Outside ``[30, 1e5]`` ``--tau-end`` is refused in one line, exit 2, before any
    work."""
    rc, out, err = _run(capsys, ["validate", plate_toml, "--tau-end", value, "--json"])
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "--tau-end" in err


@pytest.mark.slow
def test_shell1_dT65_boundary_next_to_a_fold_is_verified(capsys):
    """paper-shell-1 at dT = 65 (preset mesh): modes 2 and 3 merge at ~233.81, 0.01 below
    the fold at 233.825. The scan's bracket [233.812, 233.820] was narrower than ``tol``
    and the full problem had already merged at its lower end; main then kept the projected
    estimate (``not_converged``), because the symmetric search around it stepped beyond
    the fold, where no state exists. Now the bracket is walked down from its lower end.

    Reference: Newton-continued static states (steps of 5 to 230, 0.5 to 233.5, then 0.01)
    and the dense full problem's lowest 4 ``kbar`` at each: the first state with a merged
    pair; the boundary must lie within ``tol = 0.1`` of it.
    """
    from smahc.commands.fe import static_state_at
    from solver.flutter import aeroelastic_eigs
    from solver.static import solve_static

    model = build_model(load_config("paper-shell-1"))
    st, _ = static_state_at(model, 65.0, 0.0)
    W, merged_at = st.W, None
    grid = [*np.arange(5.0, 230.1, 5.0), *np.arange(230.5, 233.51, 0.5),
            *np.arange(233.51, 233.821, 0.01)]
    for lam in grid:
        s = solve_static(model, 65.0, float(lam), W0=W)
        assert s.converged, lam
        W = s.W
        k = aeroelastic_eigs(model, W, 65.0, float(lam), k=4)
        if lam > 233.0 and np.any(np.abs(k.imag) > 1e-6 * np.abs(k)):
            merged_at = float(lam)
            break
    assert merged_at is not None
    rc, out, err = _run(capsys, ["flutter", "paper-shell-1", "--dT", "65", "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert d["status"] == ["flutter"]
    assert abs(d["lambda_cr"][0] - merged_at) <= 0.1, (d["lambda_cr"], merged_at)
    assert d["lambda_cr"][0] < d["lambda_fold"][0]


def test_sweep_file_lambda_cr_follows_the_criterion(tmp_path):
    """``smahc sweep``'s file: ``lambda_cr`` is the boundary under ``--criterion`` (damped
    by default), both criteria by name, as in ``flutter`` and ``stability-map`` (main
    stored the coalescence value as ``lambda_cr``). Reference: the direct
    ``boundary_series`` call of the same configuration (its ``lambda_cr`` field is the
    coalescence value, ``lambda_cr_damped`` the damped one)."""
    from smahc import sweep as S
    from solver.series import boundary_series

    for crit in ("damped", "coalescence"):
        plan = S.plan_sweep("paper-smahc-plate", ["mesh.nx=4", "mesh.ny=4"], [0.0],
                            criterion=crit)
        res = S.run_sweep(plan, tmp_path / f"{crit}.csv", scheduler="serial", progress=False)
        direct = boundary_series(plan.tasks[0].config, [0.0], criterion=crit, n_modes=4)
        assert direct.lambda_cr_damped[0] > direct.lambda_cr[0]
        want = direct.lambda_cr_damped if crit == "damped" else direct.lambda_cr
        np.testing.assert_array_equal(res.array("lambda_cr").ravel(), want)
        np.testing.assert_array_equal(res.array("lambda_cr_coalescence").ravel(),
                                      direct.lambda_cr)
        np.testing.assert_array_equal(res.array("lambda_cr_damped").ravel(),
                                      direct.lambda_cr_damped)
