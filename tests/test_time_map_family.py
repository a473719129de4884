"""The family of certified ROMs over ``dT`` behind ``smahc time-map`` (issue 31).

``solver.rom.temperature_family.rom_family`` splits the map temperatures into ranges, one
ROM each, certified at every temperature of its range; a range whose certificate fails is
bisected. The panel: the suite's 4 x 4 cross-ply panel as a cylindrical shell ``H/h = 3``
heated to 0, 100 and 200 C, with the enrichment capped at 12 columns: one ROM certified at
all three temperatures fails its certificate there, the family ([0, 100] C and [200] C)
passes.

References are independent of the family's own bookkeeping: the FE damped flutter boundary
(:func:`solver.flutter.flutter_boundary`) against each member ROM's own linear boundary
(:func:`solver.rom.certificate.rom_linear_boundary`), and single
:func:`solver.rom.simulate.simulate` runs (the path of ``smahc simulate``: its own static
state, one panel, the serial kernel) on the member ROM, never the time map's earlier output.
"""

from __future__ import annotations

import numpy as np
import pytest
from fe_fixtures import tiny_panel_toml

TEMPS = [0.0, 100.0, 200.0]
#: a coarse coefficient grid (the test builds 3 ROMs; the certificate is exact at grid points)
GRID = [0.0, 50.0, 100.0, 150.0, 200.0]
MAX_BASIS = 12
N_MODES = 6
T_END = 0.2


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The FE model, the family and the single ROM over all three temperatures (from the
    family's cache: the family built it first, as the range it then bisected)."""
    from solver.config import load_config
    from solver.model import build_model
    from solver.rom.temperature_family import rom_family
    from solver.rom.time_map import time_map_rom

    d = tmp_path_factory.mktemp("family")
    (d / "shell.toml").write_text(tiny_panel_toml("tiny-shell3", H_over_h=3.0))
    model = build_model(load_config(str(d / "shell.toml")))
    fam = rom_family(model, TEMPS, N_MODES, cache=d / "cache", max_basis=MAX_BASIS,
                     dT_grid=GRID)
    single = time_map_rom(model, TEMPS, N_MODES, cache=d / "cache", max_basis=MAX_BASIS,
                          dT_grid=GRID)
    return model, fam, single


@pytest.mark.slow
def test_single_rom_fails_members_pass_their_certificate(built):
    """One ROM certified at 0, 100 and 200 C fails (its enrichment stops at 12 columns); the
    family's members each pass at every temperature of their range, checked here against
    the FE directly: the member ROM's own damped boundary (all its eigenvalues along
    ``lambda``, bracket 0.1) within the certificate's 0.5 % of the FE damped boundary
    (``flutter_boundary``, full FE eigenproblem), and no damped instability of the ROM
    below 0.995 of the FE boundary (the certificate's two conditions)."""
    from solver.flutter import flutter_boundary
    from solver.rom.certificate import rom_linear_boundary

    model, fam, single = built
    assert not single.certificate["passed"], single.certificate
    # [0, 100, 200] failed -> [0, 100] and [200] (bisection by count), both certified
    assert [m.dT for m in fam.members] == [(0.0, 100.0), (200.0,)] and fam.builds == 3
    assert fam.passed and not fam.flagged
    for m in fam.members:
        assert m.N <= MAX_BASIS
        for dT in m.dT:
            fe = flutter_boundary(model, dT, criterion="damped").lambda_cr_damped
            assert np.isfinite(fe), (dT, fe)
            rb = rom_linear_boundary(m.rom, dT, "damped", lam_max=1.25 * fe,
                                     lam_step=min(10.0, fe / 20), tol=0.1)
            assert rb.status == "flutter", (dT, rb)
            assert abs(rb.lambda_cr / fe - 1) <= 5e-3, (m.dT, dT, rb.lambda_cr, fe)
            assert all(iv["lam_lo"] >= 0.995 * fe - 0.1 for iv in rb.intervals), rb.intervals


@pytest.mark.slow
def test_time_map_point_equals_simulate_with_the_member_rom(built):
    """Time-map points at 100 C and 200 C (two members) against single
    :func:`solver.rom.simulate.simulate` runs with the member ROM serving that ``dT``: the
    same ROM, step, perturbation direction (seed 0) and record, so the growth rates agree
    to 1e-6 relative (the two paths' static states differ at Newton's tolerance only) and
    the regimes are the same (simulate's names mapped). The other member's ROM (another
    basis, another perturbation direction) gives a growth rate off by more than that:
    the test sees which ROM served the point."""
    from solver.rom.simulate import simulate
    from solver.rom.time_map import _FROM_SIMULATE, time_map

    _, fam, _ = built
    # below the ROM branch's fold at 200 C (near 458): simulate's static state is the
    # map's; decay at 150, flutter at 200 (200 C) and 300
    lams = [150.0, 200.0, 300.0]
    tm = time_map(fam, [100.0, 200.0], lams, t_end=T_END, dt=1e-4)
    assert tm.member.tolist() == [fam.member_index(100.0), fam.member_index(200.0)]
    assert tm.member[0] != tm.member[1]
    assert tm.n_modes_dT.tolist() == [fam.members[i].N for i in tm.member]
    assert tm.certified.all()
    for a, dT in enumerate((100.0, 200.0)):
        own = fam.members[tm.member[a]].rom
        other = fam.members[tm.member[1 - a]].rom
        for b, lam in enumerate(lams):
            s = simulate(own, dT, lam, t_end=T_END, dt=1e-4)
            assert s.status == "ok", (dT, lam, s.status)
            g = tm.growth_rate[a, b]
            assert np.isfinite(g) == np.isfinite(s.growth_rate), (dT, lam, g, s.growth_rate)
            if np.isfinite(g):  # NaN: fewer than 4 peaks below 0.1 h (fast growth)
                assert abs(g - s.growth_rate) <= 1e-6 * abs(s.growth_rate), (dT, lam, g, s)
            reg, got = _FROM_SIMULATE[s.regime], tm.regime[a][b]
            # the map re-tests simulate's "chaotic" on refined peaks: a steady decay is
            # "stable", a steady growth (or a cycle) "flutter"; the growth's sign says which
            assert got == reg or (reg == "chaotic" and got == ("stable" if g < 0
                                                               else "flutter")), (
                dT, lam, got, s.regime)
            if b == 0:
                s2 = simulate(other, dT, lam, t_end=T_END, dt=1e-4)
                assert abs(g - s2.growth_rate) > 1e-6 * abs(s.growth_rate), (g, s2.growth_rate)


class _FakeRom:
    def __init__(self, rng, passed):
        self.N = 4 + 2 * len(rng)
        self.key = "k" + "-".join(f"{x:g}" for x in rng)
        self.certificate = {"passed": passed, "worst_rel_diff": 0.0 if passed else 0.02,
                            "entries": [{"dT": x, "passed": passed} for x in rng]}


def test_bisection_rule_and_flagged_member(monkeypatch, capsys, tmp_path):
    """The rule on a stand-in ROM builder (no FE): a range passes when it holds at most two
    temperatures and not 200 C. From 0, 50, 100, 150, 200 C the bisection by count gives
    [0, 50, 100] (fails) -> [0, 50], [100]; [150, 200] (fails) -> [150], [200]; 200 C fails
    alone: a flagged member, one stderr line naming it. Seven builds; the member serving
    each temperature is the one certified at it (125 C, between ranges: the nearest)."""
    import solver.rom.time_map as tmod
    from solver.config import load_config
    from solver.rom.temperature_family import rom_family

    calls = []

    def fake(model, temps, n_modes, *, cache, certify_dT, dT_grid, **kw):
        calls.append(list(certify_dT))
        rng = list(certify_dT)
        return _FakeRom(rng, len(rng) <= 2 and 200.0 not in rng)

    monkeypatch.setattr(tmod, "time_map_rom", fake)
    (tmp_path / "p.toml").write_text(tiny_panel_toml("tiny"))
    fam = rom_family(load_config(str(tmp_path / "p.toml")), [200, 0, 50, 100, 150, 100], 8)
    assert [m.dT for m in fam.members] == [(0.0, 50.0), (100.0,), (150.0,), (200.0,)]
    assert calls[0] == [0.0, 50.0, 100.0, 150.0, 200.0] and fam.builds == len(calls) == 7
    assert [m.passed for m in fam.members] == [True, True, True, False]
    assert [m.dT for m in fam.flagged] == [(200.0,)] and not fam.passed
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(err) == 1 and "dT = 200 C" in err[0], err
    assert [fam.member_index(x) for x in (0, 50, 100, 150, 200, 110, 140)] == [0, 0, 1, 2, 3,
                                                                                 1, 2]
    d = fam.to_dict()
    assert d[3]["flagged"] and d[3]["failing_dT"] == [200.0] and not d[2]["flagged"]


def test_agreement_counts_flagged_temperatures_apart():
    """:func:`agreement` on a hand-built map of two temperatures, the second served by a
    flagged member (``certified`` False): its points leave every main count and go to
    ``uncertified`` (3 off-band points, 1 agreeing), the fraction is the certified row's."""
    from solver.rom.time_map import EigenAt, TimeMap, agreement

    reg = (("stable", "flutter", "stable"), ("stable", "stable", "flutter"))
    tm = TimeMap(np.array([0.0, 200.0]), np.array([100.0, 200.0, 300.0]), reg,
                 np.full((2, 3), -1.0), np.full((2, 3), np.nan), np.ones((2, 3), bool),
                 (("ok",) * 3,) * 2, 0.5, 1e-4, 1e-2, 10, (), np.array([0, 1]),
                 np.array([10, 12]), np.array([True, False]))
    eig = EigenAt((("stable", "flutter", "flutter"), ("flutter", "stable", "stable")),
                  np.full((2, 3), 10.0), ((150.0,), (250.0,)), (("",) * 3,) * 2)
    ag = agreement(tm, eig)
    assert (ag.points, ag.off_band_points, ag.off_band_agree) == (3, 3, 2)
    assert ag.fraction_off_band == pytest.approx(2 / 3)
    assert [(x["dT"], x["lam"]) for x in ag.disagreements] == [(0.0, 300.0)]
    u = ag.uncertified
    assert (u["dT"], u["points"], u["off_band_points"], u["off_band_agree"]) == ([200.0], 3,
                                                                                3, 1)
    assert [(x["dT"], x["lam"]) for x in u["disagreements"]] == [(200.0, 100.0),
                                                                 (200.0, 300.0)]


@pytest.mark.slow
def test_fe_check_gives_the_eigen_maps_verdict_at_the_rom_state(built):
    """:func:`fe_check_beyond_fold` (FE Newton from the ROM's aerostatic state, then all FE
    eigenvalues) at points the eigen map itself resolves, handed over as if its scan had
    no state there (``beyond_fold``, remote ``none``): at 200 C, ``lambda`` = 100 (stable)
    and 200 (unstable: a real root, ``divergence``), below the ROM branch's fold.
    Reference: ``stability_map`` at 200 C (its own arc-length tracker and eigenproblems),
    read by :func:`eigen_at`: the same verdict, and ``sigma`` within 2 % (the map
    interpolates ``sigma`` linearly between its scan states) or 1 /s."""
    from solver.flutter import stability_map
    from solver.rom.time_map import EigenAt, eigen_at, fe_check_beyond_fold

    model, fam, _ = built
    lams = [100.0, 200.0]
    ref = eigen_at(stability_map(model, [200.0], lam_max=260.0), lams,
                   mu_over_M=float(model.config.aero.C_a), omega0=float(model.omega0))
    assert ref.label[0][0] == "stable" and ref.label[0][1] != "stable", ref.label
    fake = EigenAt((("beyond_fold",) * 2,), np.full((1, 2), np.nan), ((),), (("none",) * 2,))
    got, notes = fe_check_beyond_fold(fake, fam, model, [200.0], lams)
    assert got.remote[0] == ref.label[0] and len(notes) == 2, (got.remote, ref.label, notes)
    assert np.all(np.abs(got.sigma[0] - ref.sigma[0])
                  <= np.maximum(0.02 * np.abs(ref.sigma[0]), 1.0)), (got.sigma, ref.sigma)
