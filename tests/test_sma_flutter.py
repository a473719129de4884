"""The flutter side takes the SMA state: ``sma.sigma_r`` / ``smahc flutter --sigma-r``.

The override is a second path beside the table's ``sigma_r(T)``; the default path must stay
bit-identical. References: the default path itself (an override equal to the table's value
must give the same floats), the linearity of the recovery resultants in ``sigma_r``
(formulation sec. 2: ``N_r = V_s sigma_r sum_k int {c^2, s^2, sc} dz``), and the paper's
trend that recovery tension raises the flutter boundary (its Fig. 10: the SMAHC plate's
``lambda_cr`` rises with temperature while the fibres' tension grows).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from smahc.cli import main
from solver.config import config_hash, from_dict, load_config, with_overrides
from solver.errors import ConfigError
from solver.flutter import boundary_over_temperature
from solver.laminate import laminate_state
from solver.materials import recovery_stress
from solver.model import build_model
from solver.sma import recovery_model, recovery_path

TOML = """name = "sma-flutter-4x4"
[panel]
a = 0.381
b = 0.305
h = 0.0013
boundary = "clamped"
inplane = "immovable"
[laminate]
layup = [0, -45, 45, 90, 90, 45, -45, 0]
material = "graphite_epoxy"
[sma]
volume_fraction = 0.1
prestrain = 0.03
[mesh]
nx = 4
ny = 4
membrane = "bilinear"
[aero]
mu_over_M = 0.01
"""


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    p = tmp_path_factory.mktemp("sma_flutter") / "smahc4.toml"
    p.write_text(TOML)
    return p, load_config(p)


def _states(T: float) -> tuple[float, float]:
    """sigma_r at T on heating (the table) and on cooling from 120 C (the model)."""
    m = recovery_model(prestrain=0.03)
    down = recovery_path(m, np.r_[np.arange(21.0, 120.0), np.arange(120.0, T - 0.5, -1.0)])
    assert down.T[-1] == T
    return float(recovery_stress(T, 0.03)), float(down.sigma_r[-1])


def test_config_key_and_default_path(small):
    """No key, no change: ``to_dict`` (hence ``config_hash``) has no ``sigma_r`` entry; the
    key round-trips, changes the hash and is validated (non-negative, finite)."""
    _, cfg = small
    assert "sigma_r" not in cfg.to_dict()["sma"] and cfg.sma.sigma_r is None
    s = with_overrides(cfg, {"sma.sigma_r": 2.2e8})
    assert s.sma.sigma_r == 2.2e8 and from_dict(s.to_dict()) == s
    assert config_hash(s) != config_hash(cfg)
    for bad in (-1.0, float("nan"), "x"):
        with pytest.raises(ConfigError, match="sma.sigma_r"):
            with_overrides(cfg, {"sma.sigma_r": bad})


@pytest.mark.parametrize("T", [35.0, 70.0])
def test_laminate_override_bit_identical_and_linear(small, T):
    """An override equal to the table's value gives the same floats as the default path;
    another value scales ``N_r``, ``M_r`` linearly and leaves A, B, D, N_T untouched."""
    _, cfg = small
    ref = laminate_state(cfg, T)
    sig = recovery_stress(T, 0.03)
    same = laminate_state(with_overrides(cfg, {"sma.sigma_r": sig}), T)
    for name in ("A", "B", "D", "N_T", "M_T", "N_r", "M_r"):
        assert np.array_equal(getattr(same, name), getattr(ref, name)), name
    other = laminate_state(with_overrides(cfg, {"sma.sigma_r": 2.0 * sig}), T)
    np.testing.assert_allclose(other.N_r, 2.0 * ref.N_r, rtol=1e-14)
    for name in ("A", "D", "N_T"):
        assert np.array_equal(getattr(other, name), getattr(ref, name)), name


def test_lambda_cr_on_cooling_differs_from_heating(small):
    """At T = 35 C the fibres hold 115 MPa on heating and 249 MPa on cooling from 120 C;
    the larger recovery tension raises ``lambda_cr`` (the paper's Fig. 10 trend), and the
    heating state through the override equals the default path (1e-9 relative).

    On this 4 x 4 mesh: heating and cooling boundaries differ by more than 30 %
    (measured on the 8 x 8 preset: 831.5 against 1398.4, docs/validation.md).
    """
    _, cfg = small
    heat, cool = _states(35.0)
    assert heat == pytest.approx(115e6, abs=1.0) and cool > 2.0 * heat
    base = boundary_over_temperature(build_model(cfg), [14.0], n_modes=6)[0]
    h = boundary_over_temperature(build_model(with_overrides(cfg, {"sma.sigma_r": heat})),
                                  [14.0], n_modes=6)[0]
    c = boundary_over_temperature(build_model(with_overrides(cfg, {"sma.sigma_r": cool})),
                                  [14.0], n_modes=6)[0]
    assert base.status == h.status == c.status == "flutter"
    # same laminate at 35 C; the static march from T_ref sees the constant override on the
    # way, so the converged state (and lambda_cr) agree to the solvers' tolerance only
    assert h.lambda_cr == pytest.approx(base.lambda_cr, rel=1e-9)
    assert c.lambda_cr > 1.3 * h.lambda_cr


def test_cli_sigma_r(small, capsys):
    """``smahc flutter --sigma-r S`` (MPa) equals the library with ``sma.sigma_r = S e6``;
    bad uses are one line and exit 2."""
    path, cfg = small
    rc = main(["flutter", str(path), "--dT", "14", "--sigma-r", "249.4", "--json"])
    r = json.loads(capsys.readouterr().out)
    assert rc == 0 and r["sigma_r"] == 249.4
    lib = boundary_over_temperature(build_model(with_overrides(cfg, {"sma.sigma_r": 249.4e6})),
                                    [14.0], n_modes=6)[0]
    assert r["lambda_cr"][0] == lib.lambda_cr
    for argv in (["paper-plate", "--sigma-r", "100"], [str(path), "--sigma-r", "-5"]):
        rc = main(["flutter", *argv, "--json"])
        err = capsys.readouterr().err
        assert rc == 2 and len(err.strip().splitlines()) == 1 and "--sigma-r" in err


def test_recovery_flutter_table(small, tmp_path, monkeypatch):
    """The 2-D table ``lambda_cr(dT, sigma_r)``: its nodes are the damped boundaries of the
    override configurations (same computation, exact), between the sigma_r columns it is
    within 2 % of a direct computation (brute force at the middle state), and a second
    build reads every column from the disk cache (checksummed) without recomputing."""
    import smahc_env.flutter_table as ft

    _, cfg = small
    grid_s, grid_T = [100e6, 250e6], [0.0, 14.0, 28.0]
    kw = {"criterion": "damped", "tol": 0.5, "cache": tmp_path}
    tab = ft.recovery_flutter_table(cfg, grid_s, grid_T, **kw)
    assert tab.lambda_cr.shape == (2, 3) and np.all(np.isfinite(tab.lambda_cr))
    direct = boundary_over_temperature(build_model(with_overrides(cfg, {"sma.sigma_r": 250e6})),
                                       [14.0], criterion="damped", tol=0.5, n_modes=6)[0]
    assert tab.at(14.0, 250e6) == direct.lambda_cr_damped
    mid = boundary_over_temperature(build_model(with_overrides(cfg, {"sma.sigma_r": 175e6})),
                                    [14.0], criterion="damped", tol=0.5, n_modes=6)[0]
    assert tab.at(14.0, 175e6) == pytest.approx(mid.lambda_cr_damped, rel=0.02)
    assert np.isnan(tab.at(14.0, 300e6)) and np.isnan(tab.at(40.0, 200e6))
    assert tab.at(7.0, 100e6) == pytest.approx(0.5 * (tab.lambda_cr[0, 0] + tab.lambda_cr[0, 1]))
    ft._MEMO.clear()

    def boom(*a, **k):
        raise AssertionError("recomputed a cached column")

    monkeypatch.setattr(ft, "compute_flutter_table", boom)
    again = ft.recovery_flutter_table(cfg, grid_s, grid_T, **kw)
    assert np.array_equal(again.lambda_cr, tab.lambda_cr) and again.key == tab.key
