"""ROM certificate (issue 21): the ROM's own linear flutter boundary against the FE one.

References are independent computations: the full dense FE eigenproblem
(:func:`solver.flutter.flutter_boundary`, its final bracket is always the full problem's),
a brute-force scan of the ROM's eigenvalues on a fine ``lambda`` grid, analytic signals
for the growth estimator, and time integration with the Newmark kernels.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from solver.config import load_config
from solver.model import build_model
from solver.rom.certificate import (
    Certificate,
    certify,
    linear_growth,
    rom_linear_boundary,
    rom_linear_eigs,
    time_domain_onset,
)
from solver.rom.family import default_shapes, family_cases, family_config, run_case
from solver.rom.reduce import reduce_model

ALU = {"name": "alu-ss", "panel": {"a": 0.6, "b": 0.3, "h": 0.001,
                                   "boundary": "simply_supported", "inplane": "immovable"},
       "laminate": {"layup": [0.0], "material": "aluminium"},
       "materials": {"aluminium": {"E1": 71e9, "nu12": 0.3, "rho": 2700.0, "alpha1": 22.5e-6}},
       "mesh": {"nx": 8, "ny": 8, "membrane": "bilinear"}, "aero": {"mu_over_M": 0.0}}


@pytest.fixture(scope="module")
def alu_small():
    """The issue's plate on a 4 x 4 mesh: FE model and its certified ROM at dT = 0."""
    cfg = dict(ALU, mesh={"nx": 4, "ny": 4, "membrane": "bilinear"})
    model = build_model(load_config(cfg))
    rom = reduce_model(model, n_modes=6, dT_grid=[0.0, 1.0], static_shapes=default_shapes([0.0]),
                       certify_dT=[0.0], cache=False)
    return model, rom


def test_linear_growth_neutral_beats_and_exponential():
    """Analytic signals: two close undamped frequencies (beats, neutral) give |rate| < 1e-4;
    ``e^{0.01 t}`` times the same beats gives 0.01 within 2 %; a decay gives a negative rate."""
    t = np.linspace(0.0, 150.0, 60001)
    beats = np.abs(np.cos(40.0 * t) + 0.9 * np.cos(41.1 * t)) + 1e-3
    g, crossed = linear_growth(t, beats)
    assert abs(g) < 1e-4 and not crossed
    g, _ = linear_growth(t, beats * np.exp(0.01 * t))
    assert g == pytest.approx(0.01, rel=0.02)
    g, _ = linear_growth(t, beats * np.exp(-0.01 * t))
    assert g < -0.005
    g, crossed = linear_growth(t, beats * np.exp(0.2 * t))
    assert crossed and g > 0.1


def test_rom_boundary_matches_brute_force_scan(alu_small):
    """rom_linear_boundary (grid + bisection) equals a scan of eig(Mq^-1 (K1 + lam Aq)) on a
    0.01 grid (flat unheated plate: q_s = 0), to the scan's spacing."""
    _, rom = alu_small
    rb = rom_linear_boundary(rom, 0.0, "damped", tol=0.01)
    lams = np.arange(rb.lambda_cr - 2.0, rb.lambda_cr + 2.0, 0.01)
    Minv = np.linalg.inv(rom.Mq)
    first = next(lam for lam in lams
                 if np.any(np.abs(np.linalg.eigvals(Minv @ (rom.K1[0] + lam * rom.Aq)).imag)
                           > 1e-6 * 1e3))
    assert abs(rb.lambda_cr - first) <= 0.02
    assert rb.pair == (0, 1)
    k = rom_linear_eigs(rom, 0.0, rb.bracket[1])
    assert abs(k[0].imag) > 0 and k[0] == pytest.approx(np.conj(k[1]))


def test_certificate_of_the_issue_plate_small_mesh(alu_small):
    """The certified ROM's damped boundary is within 0.5 % of the full FE one (same mesh),
    with no spurious instability below it; the certificate round-trips through a dict."""
    model, rom = alu_small
    cert = Certificate.from_dict(rom.certificate)
    assert cert.passed, cert.summary()
    e = cert.entries[0]
    assert abs(e["rel_diff_damped"]) <= 5e-3
    assert not any(b["spurious"] for b in e["below_fe"])
    assert e["fe"]["converged"] and e["fe"]["pair"] == [0, 1]
    again = certify(rom, model, [0.0])
    assert again.entries[0]["rom"]["lambda_damped"] == e["rom"]["lambda_damped"]


def test_spurious_detector_fires_on_a_perturbed_aerodynamic_matrix(alu_small):
    """Negative control built from an exact scaling: on the flat unheated plate the ROM's
    problem is ``Mq^-1 (K1 + lambda Aq)``, so a ROM whose ``Aq`` is multiplied by 1.25 has
    its boundary at exactly ``lambda_rom / 1.25`` (checked within the bisection's 0.05),
    20 % below the FE one (the good ROM is within 0.5 % of it). The full FE eigenproblem has
    nothing there: the interval is flagged spurious, the certificate fails with both
    reasons. The same certificate of the unperturbed ROM has no interval below the FE
    boundary at all, so nothing to flag."""
    import dataclasses

    model, rom = alu_small
    good = certify(rom, model, [0.0]).entries[0]
    assert good["below_fe"] == [] and good["passed"]
    bad_rom = dataclasses.replace(rom, Aq=1.25 * rom.Aq, certificate={})
    cert = certify(bad_rom, model, [0.0])
    e = cert.entries[0]
    assert not cert.passed and not e["passed"]
    assert e["rom"]["lambda_damped"] == pytest.approx(good["rom"]["lambda_damped"] / 1.25,
                                                      abs=0.05)
    assert e["rel_diff_damped"] == pytest.approx(1 / 1.25 - 1, abs=6e-3)
    damped = [b for b in e["below_fe"] if b["criterion"] == "damped"]
    assert len(damped) == 1 and damped[0]["spurious"]
    assert any("spurious" in r for r in e["reasons"])
    assert any("damped boundary differs" in r for r in e["reasons"])
    # mu/M = 0: the two criteria coincide, so the interval is flagged under both
    assert "FAILED" in cert.summary() and "2 spurious instabilities" in cert.summary()


def test_fe_window_missed_is_reported_not_failed(alu_small):
    """The converse of the spurious detector: a ROM instability below the FE boundary that
    the full FE eigenproblem confirms. Built by handing the certificate an FE result whose
    boundaries are 10 % too high (what the FE driver reports when its window of lowest
    modes misses an earlier merge): the good ROM then flutters 9.1 % "below" it, at
    the true boundary, where the full FE problem does have the same unstable eigenvalue.
    So the interval is not spurious, ``fe_window_missed`` says so, and the certificate
    passes. Handed the true FE result, the window is not missed."""
    import dataclasses

    from solver.rom.basis import fe_boundary

    model, rom = alu_small
    fe = fe_boundary(model, 0.0)
    high = dataclasses.replace(fe, lambda_cr_damped=1.1 * fe.lambda_cr_damped,
                               lambda_cr=1.1 * fe.lambda_cr)
    cert = certify(rom, model, [0.0], fe_results={0.0: high})
    e = cert.entries[0]
    assert e["rel_diff_damped"] == pytest.approx(1 / 1.1 - 1, abs=6e-3)
    damped = [b for b in e["below_fe"] if b["criterion"] == "damped"]
    assert len(damped) == 1 and not damped[0]["spurious"]
    assert e["fe_window_missed"]["damped"] and e["passed"] and cert.passed
    true = certify(rom, model, [0.0], fe_results={0.0: fe}).entries[0]
    assert not true["fe_window_missed"]["damped"] and true["passed"]


def test_certificate_fails_a_rom_that_flutters_where_the_fe_does_not(alu_small):
    """Negative control of the 'FE has no boundary' branch: handed an FE result with no
    boundary up to its limit (status ``stable``, NaN boundaries), the good ROM, which
    flutters at ~1091, must fail with that reason; with no FE boundary there is no
    relative difference to report."""
    import dataclasses

    from solver.rom.basis import fe_boundary

    model, rom = alu_small
    fe = fe_boundary(model, 0.0)
    none = dataclasses.replace(fe, lambda_cr_damped=float("nan"), lambda_cr=float("nan"),
                               status="stable")
    cert = certify(rom, model, [0.0], fe_results={0.0: none})
    e = cert.entries[0]
    assert not cert.passed and e["rel_diff_damped"] is None
    assert any(r.startswith("the FE has no damped boundary (status stable)")
               for r in e["reasons"]), e["reasons"]


def test_enrichment_warns_when_max_basis_is_too_small(capsys):
    """Four in-vacuo modes of the 4 x 4 square plate miss the FE boundary by more than 0.5 %
    (measured: the ROM boundary converges only once the fifth streamwise mode is in); with
    max_basis = 4 the build cannot enrich and must say so on stderr, with the figure.

    Negative control of the spurious-instability detector: that truncated ROM goes unstable
    (coalescence of its modes 1-2) far below the square SS plate's converged boundary,
    512.6 (targets.md, Dowell; 1 %), so its damped interval below the FE boundary must be
    flagged spurious and fail the certificate. Independently, the full dense FE
    eigenproblem at five points of that interval (flat plate, ``W = 0``) has no complex
    eigenvalue (``|Im k| <= 1e-6 |k|``)."""
    from solver.flutter import aeroelastic_eigs

    case = family_cases()[0]  # ss, a/b = 1, aluminium, flat, mu = 0
    model = build_model(load_config(family_config(case, 4, 4)))
    rom = reduce_model(model, n_modes=4, dT_grid=[0.0, 1.0], certify_dT=[0.0], cache=False,
                       max_basis=4)
    err = capsys.readouterr().err
    assert not rom.certificate["passed"]
    assert "ROM certificate FAILED (N = 4)" in err and "%" in err
    w = rom.certificate["worst_rel_diff"]
    assert w is not None and w > 5e-3
    e = rom.certificate["entries"][0]
    lam_rom = e["rom"]["lambda_damped"]
    assert lam_rom < 0.99 * 512.6
    spur = [b for b in e["below_fe"] if b["criterion"] == "damped"]
    assert len(spur) == 1 and spur[0]["spurious"]
    assert spur[0]["lam_lo"] == pytest.approx(lam_rom, abs=0.05)
    assert "spurious ROM instability below the FE boundary" in e["reasons"]
    assert not e["fe_window_missed"]["damped"]
    assert "2 spurious instabilities" in err  # damped and coalescence (mu/M = 0)
    for lam in np.linspace(lam_rom, 0.99 * 512.6, 5):
        k = aeroelastic_eigs(model, np.zeros(model.n_b + model.n_m), 0.0, float(lam))
        assert np.max(np.abs(k.imag) / np.abs(k)) <= 1e-6, lam
    # and with room to enrich it passes
    rom2 = reduce_model(model, n_modes=4, dT_grid=[0.0, 1.0], certify_dT=[0.0], cache=False)
    assert rom2.certificate["passed"] and rom2.N > 4
    assert rom2.basis_info["enrichment"][0]["N"] == 4


@pytest.mark.slow
def test_issue_plate_time_domain_matches_rom_and_fe():
    """The issue's plate (8 x 8, mu/M = 0): time-domain onset within 0.1 % of the ROM's linear
    boundary and the ROM's within 0.5 % of the FE's (the issue saw -7.5 % for the onset: the
    sign of a growth rate fitted over 7.5 tau of a neutral record is noise)."""
    model = build_model(load_config(ALU))
    rom = reduce_model(model, n_modes=8, static_shapes=default_shapes([0.0]),
                       dT_grid=[0.0, 1.0], certify_dT=[0.0], cache=False)
    e = rom.certificate["entries"][0]
    lam_fe, lam_rom = e["fe"]["lambda_damped"], e["rom"]["lambda_damped"]
    assert abs(lam_rom - lam_fe) / lam_fe <= 5e-3
    on = time_domain_onset(rom, 0.0, 0.98 * lam_rom, 1.02 * lam_rom)
    assert np.isfinite(on.lambda_cr)
    assert abs(on.lambda_cr - lam_rom) / lam_rom <= 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("case", family_cases(), ids=lambda c: c.name)
def test_validation_family(case):
    """Issue 21's family on a 4 x 4 mesh, dT = 0 and half the flat panel's buckling rise: the
    certificate passes (ROM vs FE <= 0.5 %, no spurious damped instability below the FE
    boundary) and the Newmark integration is stable at (1 - 0.1 %) and unstable at
    (1 + 0.1 %) of the ROM boundary (so the time-domain onset is within 0.1 % of it)."""
    rows = run_case(case, nx=4, ny=4, time_check="bracket")
    for r in rows:
        assert r["cert_passed"], r
        assert r["rel_rom_fe"] is not None and abs(r["rel_rom_fe"]) <= 5e-3, r
        assert r["spurious"] == 0, r
        assert r["time_ok"], r


def test_cli_rom_json_prints_certificate(tmp_path):
    """`smahc rom CONFIG --dT 0 --json` prints the certificate (FE and ROM boundaries)."""
    cfg = tmp_path / "alu.toml"
    cfg.write_text(
        'name = "alu"\n[panel]\na = 0.3\nb = 0.3\nh = 0.001\nboundary = "simply_supported"\n'
        '[laminate]\nlayup = [0]\nmaterial = "al"\n[materials.al]\nE1 = 71e9\nnu12 = 0.3\n'
        'rho = 2700\nalpha1 = 22.5e-6\n[mesh]\nnx = 4\nny = 4\nmembrane = "bilinear"\n'
        '[aero]\nmu_over_M = 0.0\n')
    env = {"SMAHC_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(_root()),
           "OPENBLAS_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    p = subprocess.run([sys.executable, "-m", "smahc.cli", "rom", str(cfg), "--dT", "0",
                        "--modes", "6", "--json"], capture_output=True, text=True, env=env,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    c = out["certificate"]
    assert c["passed"] and c["entries"][0]["dT"] == 0.0
    assert abs(c["entries"][0]["rel_diff_damped"]) <= 5e-3
    bad = subprocess.run([sys.executable, "-m", "smahc.cli", "rom", str(cfg), "--dT", "x"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode == 2 and "--dT" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.slow
def test_cli_validate_reports_three_numbers_with_pairs(tmp_path):
    """`smahc validate` (SS square aluminium, 4 x 4, mu/M = 0): the FE boundary, the ROM's
    linear boundary and the time-domain onset, each with its pair; ROM vs FE within 0.5 %
    and time vs ROM within 0.1 % (the checks it prints)."""
    cfg = tmp_path / "alu.toml"
    cfg.write_text(
        'name = "alu"\n[panel]\na = 0.3\nb = 0.3\nh = 0.001\nboundary = "simply_supported"\n'
        '[laminate]\nlayup = [0]\nmaterial = "al"\n[materials.al]\nE1 = 71e9\nnu12 = 0.3\n'
        'rho = 2700\nalpha1 = 22.5e-6\n[mesh]\nnx = 4\nny = 4\nmembrane = "bilinear"\n'
        '[aero]\nmu_over_M = 0.0\n')
    env = {"SMAHC_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(_root()),
           "OPENBLAS_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    p = subprocess.run([sys.executable, "-m", "smahc.cli", "validate", str(cfg), "--dT", "0",
                        "--modes", "6", "--json"], capture_output=True, text=True, env=env,
                       timeout=900)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    for k in ("fe", "rom", "time"):
        assert out[k]["lambda_cr"] is not None and out[k]["pair"] == [0, 1], out[k]
    assert abs(out["rel_rom_fe"]) <= 5e-3 and abs(out["rel_time_rom"]) <= 1e-3
    assert all(out["checks"].values())


def _root():
    from pathlib import Path

    return Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def poor_rom_and_table():
    """A 2-mode ROM of the family's first 4 x 4 panel and a one-point table holding its FE
    damped boundary: the ROM misses that boundary by more than 0.1 %."""
    from solver.flutter import flutter_boundary

    case = family_cases()[0]
    model = build_model(load_config(family_config(case, 4, 4)))
    rom = reduce_model(model, n_modes=2, dT_grid=[0.0, 1.0], cache=False)
    fe = flutter_boundary(model, 0.0, criterion="damped")

    class Table:
        dT = np.array([0.0])
        lambda_cr = np.array([fe.lambda_cr_damped])

    return rom, Table


def test_env_refuses_a_failing_rom(poor_rom_and_table):
    """check_env_rom raises on a ROM whose boundary is off by more than the tolerance, and
    only warns with allow_uncertified=True (the table here is the FE boundary itself)."""
    from smahc_env.flutter_table import RomCertificateError, check_env_rom

    rom, Table = poor_rom_and_table
    with pytest.raises(RomCertificateError) as exc:
        check_env_rom(rom, Table(), tolerance=1e-3)
    assert "allow_uncertified_rom" in str(exc.value)
    cert = check_env_rom(rom, Table(), tolerance=1e-3, allow_uncertified=True)
    assert not cert["passed"]


def test_env_rom_check_without_disk_and_with_a_forged_certificate(poor_rom_and_table,
                                                                 tmp_path):
    """Regression (found by the env warm-up, ``cache=False``): the check then touches no disk
    instead of raising TypeError; a certificate file that is damaged or forged (a bare
    ``{"passed": true}``) is recomputed, never trusted."""
    from smahc_env.flutter_table import RomCertificateError, check_env_rom

    rom, Table = poor_rom_and_table
    cert = check_env_rom(rom, Table(), tolerance=1e-3, allow_uncertified=True, cache=False)
    assert not cert["passed"]
    check_env_rom(rom, Table(), tolerance=1e-3, allow_uncertified=True, cache=tmp_path)
    files = list(tmp_path.glob("rom-certificate-*.json"))
    assert len(files) == 1
    for text in ('{"passed": true}', "{not json", "\udcff"):
        files[0].write_text(text, errors="surrogateescape")
        with pytest.raises(RomCertificateError):
            check_env_rom(rom, Table(), tolerance=1e-3, cache=tmp_path)


def test_env_rom_certificate_cache_is_keyed_by_the_code(poor_rom_and_table, tmp_path,
                                                        monkeypatch):
    """A cached certificate never outlives the code that computed it: with another FE/ROM
    code fingerprint the same ROM and table map to another file (recomputed), and the
    current code finds its own file again."""
    import solver.rom.cache as C
    from smahc_env.flutter_table import cached_table_certificate

    rom, Table = poor_rom_and_table
    cached_table_certificate(rom, Table(), tolerance=1e-3, cache=tmp_path)
    first = {p.name for p in tmp_path.glob("rom-certificate-*.json")}
    assert len(first) == 1
    cached_table_certificate(rom, Table(), tolerance=1e-3, cache=tmp_path)
    assert {p.name for p in tmp_path.glob("rom-certificate-*.json")} == first
    monkeypatch.setattr(C, "fe_code_fingerprint", lambda root=None: "0" * 64)
    cached_table_certificate(rom, Table(), tolerance=1e-3, cache=tmp_path)
    assert len({p.name for p in tmp_path.glob("rom-certificate-*.json")} - first) == 1


def test_reproduce_stage_is_registered_and_reported():
    """`romfamily` is a reproduce stage (32 jobs, one per panel), left out of the default
    quick run, and its table lists every row with its outcome."""
    import smahc.reproduce as R
    from smahc.reproduce.romfamily import family_markdown

    assert "romfamily" in R.STAGES
    jobs = R.plan_jobs(R.ReproduceSettings.quick(), ("romfamily",))
    assert len(jobs) == len(family_cases()) == 32
    row = {"case": "x", "dT": 0.0, "N": 10, "lambda_fe": 500.0, "lambda_rom": 500.1,
           "lambda_time": 500.2, "rel_rom_fe": 2e-4, "rel_time_rom": 2e-4, "spurious": 0,
           "spurious_coalescence": 0, "pair_fe": [0, 1], "pair_rom": [0, 1], "passed": False}
    text = "\n".join(family_markdown([{"case": "x", "rows": [row]}]))
    assert "0 of 1 cases pass" in text and "| x | 0 | 10 | 500.00" in text and "**fail**" in text
