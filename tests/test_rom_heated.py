"""The ROM commands at heated temperatures (issue 30): simulate, validate, lco and rom.

Until issue 30 every ROM command at ``dT != 0`` ended in ``0 C is outside the ROM's
temperature grid [dT, dT] C``: the certificate's static track walked the enrichment's
trial ROM (built at the certified temperatures only) from ``dT = 0``. And at a fold (a
flat plate past buckling, where the aerostatic branch ends at a limit point) the basis'
aerostatic shape was taken exactly at the limit point, where Newton cannot converge.

References are independent of the ROM: the FE frequency-domain boundary
(:func:`solver.flutter.flutter_boundary`, full FE eigenproblems) and the FE static state.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fe_fixtures import tiny_panel_toml
from fuzz_support import run_cli

PLAIN = tiny_panel_toml("tiny-plain")


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """A 4 x 4 cross-ply plate (no SMA): flat to ~24 C, postbuckled above."""
    d = tmp_path_factory.mktemp("heated")
    (d / "plain.toml").write_text(PLAIN)
    return d


@pytest.fixture(autouse=True)
def _cache(plain, monkeypatch):
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(plain / "cache"))


def _json(argv):
    rc, out, err = run_cli(argv)
    assert rc == 0, f"{argv}: exit {rc}\n{err}"
    return json.loads(out)


def test_trial_rom_at_one_temperature_is_certified(plain):
    """A ROM built and certified at one heated temperature only (grid ``[20, 20]``).

    Reference: the FE damped boundary at 20 C (full FE eigenproblem driver); the ROM's own
    boundary must be within the certificate's 0.5 %, and its static state at
    ``(20 C, 0)`` must be the FE one (centre deflection within 1e-6 h: both flat).
    """
    from solver.config import load_config
    from solver.flutter import flutter_boundary
    from solver.model import build_model
    from solver.rom.reduce import build_reduced_model

    model = build_model(load_config(str(plain / "plain.toml")))
    shapes = [("flutter", 20.0), ("aerostatic", 20.0)]
    rom = build_reduced_model(model, 6, [20.0], static_shapes=shapes, certify_dT=[20.0])
    fe = flutter_boundary(model, 20.0, criterion="damped")
    e = rom.certificate["entries"][0]
    assert rom.certificate["passed"], rom.certificate
    assert abs(e["rom"]["lambda_damped"] / fe.lambda_cr_damped - 1) <= 5e-3
    q = np.zeros(rom.N)  # flat below buckling: the FE and the ROM state are q = 0
    from solver.rom.certificate import _static_branch

    tr = _static_branch(rom, 20.0, model)
    assert tr.ok and np.max(np.abs(rom.deflection_over_h(tr.at(0.0) - q))) <= 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("dT", [10.0, 30.0], ids=["prebuckled", "postbuckled"])
def test_rom_journey_at_heated_temperature(plain, tmp_path, dT):
    """``rom``, ``validate``, ``simulate`` (``--plot``, ``--rrd``) and ``lco`` at a heated
    ``dT`` on the 4 x 4 plate, before and after thermal buckling (buckling near 24 C).

    Checks, each against the FE boundary ``lambda_fe`` from ``smahc flutter`` (full FE
    eigenproblems, damped criterion): the certificate passes; validate's three numbers agree
    (ROM within 0.5 % of FE, time-domain onset within 0.1 % of the ROM); a perturbation
    decays at ``0.9 lambda_fe`` and grows at ``1.2 lambda_fe``; where the FE instability is
    oscillatory (flutter) the limit-cycle amplitude at ``1.2`` and ``1.4 lambda_fe`` is
    positive and rises with ``lambda``; where it is a real eigenvalue through zero
    (the postbuckled plate's static divergence) the panel leaves its static state.
    """
    cfg = str(plain / "plain.toml")
    fe = _json(["flutter", cfg, "--dT", str(dT), "--criterion", "damped", "--json"])
    lam_fe = fe["lambda_cr_damped"][0]
    assert np.isfinite(lam_fe) and lam_fe > 0
    rom = _json(["rom", cfg, "--dT", str(dT), "--modes", "6", "--json"])
    assert rom["certificate"]["passed"], rom["certificate"]
    val = _json(["validate", cfg, "--dT", str(dT), "--modes", "6", "--json"])
    assert all(val["checks"].values()), val["checks"]
    assert abs(val["fe"]["lambda_cr"] / lam_fe - 1) <= 1e-9
    png, rrd = tmp_path / "s.png", tmp_path / "s.rrd"
    below = _json(["simulate", cfg, "--dT", str(dT), "--lam", f"{0.9 * lam_fe:.6g}",
                   "--modes", "6", "--t-end", "0.3", "--json", "--plot", str(png),
                   "--rrd", str(rrd)])
    assert below["static_converged"] and below["growth_rate"] < 0, below
    assert below["regime"] in ("stable", "buckled_static"), below
    assert png.stat().st_size > 0 and rrd.stat().st_size > 0
    above = _json(["simulate", cfg, "--dT", str(dT), "--lam", f"{1.2 * lam_fe:.6g}",
                   "--modes", "6", "--t-end", "0.3", "--json"])
    assert above["growth_rate"] > 0, above
    first = min((i for i in fe["intervals"][0] if i["criterion"] == "damped"),
                key=lambda i: i["start"])
    if not first["frequency"]:
        # a real eigenvalue through zero (static divergence of the postbuckled plate): the
        # perturbed panel leaves its state (for another static one, or a cycle about it)
        assert above["regime"] != "stable", above
        return
    assert above["lco_amplitude_over_h"] > 0.05, above
    lco = _json(["lco", cfg, "--dT", str(dT), "--modes", "6", "--t-end", "0.4",
                 "--lam", f"{1.2 * lam_fe:.6g},{1.4 * lam_fe:.6g}", "--json"])
    a = lco["lco_amplitude_over_h"]
    assert 0 < a[0] < a[1], lco


@pytest.mark.slow
def test_rom_certificate_at_a_fold():
    """``smahc rom paper-plate --dT 0,30``: at 30 C the flat plate's aerostatic branch ends
    at a fold (FE, :mod:`solver.flutter.stability`, lambda ~ 138.5). The ROM's own branch
    must fold there too (within the certificate's 0.5 %), its basis built with the FE
    shapes (no shape dropped for a Newton failure at the limit point), certificate passed.
    """
    d = _json(["rom", "paper-plate", "--dT", "0,30", "--json"])
    errors = [s for s in d["basis"]["enrichment"] if "error" in s]
    assert not errors, errors
    e30 = next(e for e in d["certificate"]["entries"] if e["dT"] == 30.0)
    assert e30["fe"]["status"] == "fold" and e30["rom"]["status"] == "fold", e30
    assert abs(e30["rel_diff_damped"]) <= 5e-3
    assert d["certificate"]["passed"], d["certificate"]


FIG4_4X4 = """name = "fig4-4x4"
[panel]
a = 0.356
b = 0.254
h = 0.001
Rx_over_a = 40.0
boundary = "simply_supported"
[laminate]
layup = [0, -45, 45, 90, 90, 45, -45, 0]
[mesh]
nx = 4
ny = 4
membrane = "bilinear"
gauss = 4
"""


@pytest.mark.slow
def test_rom_branch_ends_at_the_fold_instead_of_jumping(plain):
    """The paper's Fig. 4 shell (``R_x / a = 40``, simply supported) on 4 x 4 at 30 C: the
    FE aerostatic branch folds at lambda ~ 159.7 and snaps onto a remote branch of opposite
    sign (``smahc flutter --complete``: ``w/h = -1.28`` there). The ROM's
    :class:`solver.rom.static.StaticBranch` must end within 0.5 % of the FE fold, where a
    continuation that accepts any Newton solution (``rom_static_state_at``) lands on a
    state of opposite sign past it (the jump it refuses), and the certificate must report
    the fold (was: flutter on the remote branch, 8 % high on the 8 x 8 preset).
    """
    from smahc.commands.rom import load_rom
    from solver.config import load_config
    from solver.rom.static import StaticBranch, rom_static_state_at

    (plain / "fig4.toml").write_text(FIG4_4X4)
    cfg = load_config(str(plain / "fig4.toml"))
    fe = _json(["flutter", str(plain / "fig4.toml"), "--dT", "30", "--complete", "--json"])
    fold = next(i for i in fe["intervals"][0] if i["kind"] == "fold")["start"]
    rom = load_rom(cfg, 8, 30.0)
    br = StaticBranch(rom, 30.0)
    assert br.at(0.9 * fold) is not None and rom.w_center_over_h(br.at(0.9 * fold)) > 0
    assert br.at(1.03 * fold) is None
    end = br.last_below(1.03 * fold)[0]
    assert abs(end / fold - 1) <= 5e-3, (end, fold)
    jumped, _ = rom_static_state_at(rom, 30.0, 1.03 * fold)
    assert jumped.converged and rom.w_center_over_h(jumped.q) < 0
    e = rom.certificate["entries"][0]
    assert e["fe"]["status"] == "fold" and e["rom"]["status"] == "fold", e
    assert abs(e["rel_diff_damped"]) <= 5e-3 and rom.certificate["passed"]
