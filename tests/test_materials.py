"""Tests of solver.materials: Table 1, Nitinol tables, hybrid micromechanics."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from solver.config import from_dict, load_config
from solver.errors import ConfigError, SmahcInputError
from solver.materials import (
    GRAPHITE_EPOXY,
    NITINOL,
    MaterialSpec,
    builtin_modulus_table,
    builtin_recovery_table,
    hybrid_ply_properties,
    nitinol_modulus,
    ply_properties,
    read_modulus_table,
    read_recovery_table,
    recovery_stress,
)


def _read_csv(path):
    rows = [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    return list(csv.DictReader(rows))


# --------------------------------------------------------------------------------------
# Graphite-epoxy (paper Table 1)
# --------------------------------------------------------------------------------------
def test_graphite_epoxy_at_T_ref_is_table1():
    """At T_ref = 21 C the properties equal the paper's Table 1 values (tolerance 1e-15 rel)."""
    p = ply_properties(GRAPHITE_EPOXY, 21.0)
    expected = dict(E1=155e9, E2=8.07e9, G12=4.55e9, nu12=0.22, rho=1550.0, alpha1=-0.07e-6,
                    alpha2=30.6e-6)  # fmt: skip
    for k, v in expected.items():
        assert getattr(p, k) == pytest.approx(v, rel=1e-15), k


def test_graphite_epoxy_temperature_law():
    """Table 1 at dT = 100 C, evaluated by hand: E1 = 155 (1 - 0.0635) GPa, E2 = 8.07 (1 - 0.0769),
    G12 = 4.55 (1 - 0.109), alpha1 = -0.07e-6 (1 - 0.069), alpha2 = 30.6e-6 (1 + 0.0028)."""
    p = ply_properties(GRAPHITE_EPOXY, 121.0)
    assert p.E1 == pytest.approx(155e9 * 0.9365, rel=1e-14)
    assert p.E2 == pytest.approx(8.07e9 * 0.9231, rel=1e-14)
    assert p.G12 == pytest.approx(4.55e9 * 0.891, rel=1e-14)
    assert p.alpha1 == pytest.approx(-0.07e-6 * 0.931, rel=1e-14)
    assert p.alpha2 == pytest.approx(30.6e-6 * 1.0028, rel=1e-14)
    assert p.nu12 == 0.22 and p.rho == 1550.0


def test_ply_properties_vectorised_matches_scalar():
    """Array input gives the element-wise scalar results (same shape)."""
    T = np.array([[0.0, 21.0], [80.0, 150.0]])
    pa = ply_properties(GRAPHITE_EPOXY, T)
    for idx in np.ndindex(T.shape):
        ps = ply_properties(GRAPHITE_EPOXY, float(T[idx]))
        for k in ("E1", "E2", "G12", "nu12", "rho", "alpha1", "alpha2"):
            assert getattr(pa, k).shape == T.shape
            assert getattr(pa, k)[idx] == getattr(ps, k)


def test_ply_properties_refuses_extrapolation_to_zero_modulus():
    """G12 = 4.55 (1 - 1.09e-3 dT) vanishes at dT = 917 C: asking beyond it is an input error."""
    with pytest.raises(SmahcInputError) as ei:
        ply_properties(GRAPHITE_EPOXY, 21.0 + 1000.0)
    assert ei.value.field == "T" and "G12" in ei.value.reason
    with pytest.raises(SmahcInputError):
        ply_properties(GRAPHITE_EPOXY, float("nan"))


# --------------------------------------------------------------------------------------
# Nitinol tables
# --------------------------------------------------------------------------------------
def test_package_tables_equal_shared_data(repo_root, shared_dir):
    """The packaged tables are byte-for-byte copies of shared/data (their provenance)."""
    for name in ("nitinol_modulus.csv", "nitinol_recovery_stress.csv"):
        assert (repo_root / "solver" / "data" / name).read_bytes() == (
            shared_dir / "data" / name
        ).read_bytes()


def test_modulus_interpolation_reproduces_nodes(shared_dir):
    """E_s(T) reproduces every node of shared/data/nitinol_modulus.csv (1e-14 rel)."""
    rows = _read_csv(shared_dir / "data" / "nitinol_modulus.csv")
    T = np.array([float(r["T_C"]) for r in rows])
    E = np.array([float(r["E_GPa"]) for r in rows]) * 1e9
    np.testing.assert_allclose(nitinol_modulus(T), E, rtol=1e-14)
    assert nitinol_modulus(100.0) == pytest.approx(66.6e9, rel=1e-14)


def test_recovery_interpolation_reproduces_nodes(shared_dir):
    """sigma_r(T, 3 %) and sigma_r(T, 5 %) reproduce the nodes of the recovery table."""
    rows = _read_csv(shared_dir / "data" / "nitinol_recovery_stress.csv")
    T = np.array([float(r["T_C"]) for r in rows])
    for col, p in (("prestrain_3pct_MPa", 0.03), ("prestrain_5pct_MPa", 0.05)):
        s = np.array([float(r[col]) for r in rows]) * 1e6
        np.testing.assert_allclose(recovery_stress(T, p), s, rtol=1e-14, atol=1e-6)


def test_tables_monotone_and_flat_outside():
    """PCHIP keeps the monotone tables monotone (no overshoot) on a fine grid, and the
    extrapolation is flat: E_s = 26.3 GPa below 21 C, 66.6 GPa above 250 C, sigma_r(3 %) =
    330 MPa above 250 C, 0 below 21 C (table end values)."""
    T = np.linspace(-50.0, 400.0, 4501)
    E = nitinol_modulus(T)
    assert np.all(np.diff(E) >= 0.0)
    assert E.min() == pytest.approx(26.3e9) and E.max() == pytest.approx(66.6e9)
    for p in (0.03, 0.04, 0.05):
        s = recovery_stress(T, p)
        assert np.all(np.diff(s) >= -1e-6)
        assert s[0] == 0.0
    assert recovery_stress(300.0, 0.03) == pytest.approx(330e6)
    assert nitinol_modulus(-10.0) == pytest.approx(26.3e9)


def test_prestrain_interpolated_linearly_between_columns():
    """sigma_r at 4 % is the mean of the 3 % and 5 % values at every node (linear in prestrain);
    at 3.5 %, 3/4 and 1/4 weights."""
    tab = builtin_recovery_table()
    T = np.asarray(tab.T)
    s3, s5 = np.asarray(tab.stress[0]), np.asarray(tab.stress[1])
    np.testing.assert_allclose(recovery_stress(T, 0.04), 0.5 * (s3 + s5), rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(recovery_stress(T, 0.035), 0.75 * s3 + 0.25 * s5, rtol=1e-12,
                               atol=1e-6)  # fmt: skip


def test_uncovered_prestrain_refused():
    """Prestrains outside [3 %, 5 %] are refused with a message naming sma.prestrain."""
    for p in (0.02, 0.051):
        with pytest.raises(ConfigError) as ei:
            recovery_stress(50.0, p)
        assert ei.value.key == "sma.prestrain" and "0.03, 0.05" in ei.value.reason


def test_builtin_table_provenance_and_columns():
    """Built-in tables are parsed with the documented columns and SI units."""
    m, r = builtin_modulus_table(), builtin_recovery_table()
    assert m.source == "builtin" and r.source == "builtin"
    assert r.prestrains == (0.03, 0.05)
    assert m.E[0] == 26.3e9 and r.stress[0][-1] == 330e6


def test_user_tables(tmp_path):
    """User tables are read with the same columns (prestrain_<N>pct_MPa, any number of columns),
    interpolated the same way; bad tables raise ConfigError naming the key."""
    f = tmp_path / "Es.csv"
    f.write_text("# comment\nT_C,E_GPa\n0,20\n100,60\n")
    tab = read_modulus_table(f)
    assert nitinol_modulus(50.0, tab) == pytest.approx(40e9, rel=1e-12)  # PCHIP of 2 points: linear
    g = tmp_path / "sr.csv"
    g.write_text("T_C,prestrain_4pct_MPa,prestrain_2pct_MPa\n0,0,0\n100,200,100\n")
    rt = read_recovery_table(g)
    assert rt.prestrains == (0.02, 0.04)
    assert recovery_stress(100.0, 0.03, rt) == pytest.approx(150e6, rel=1e-12)
    bad = {
        "T_C,E\n0,1\n1,2\n": "columns",
        "T_C,E_GPa\n0,1\n": "at least 2",
        "T_C,E_GPa\n0,1\n0,2\n": "strictly increasing",
        "T_C,E_GPa\n0,1\n1,x\n": "not numeric",
        "T_C,E_GPa\n0,1\n1,nan\n": "NaN",
        "T_C,E_GPa\n0,1\n1,-2\n": "positive",
    }
    for i, (text, frag) in enumerate(bad.items()):
        p = tmp_path / f"bad{i}.csv"
        p.write_text(text)
        with pytest.raises(ConfigError) as ei:
            read_modulus_table(p)
        assert ei.value.key == "sma.modulus_table" and frag in ei.value.reason, text
    p = tmp_path / "badrec.csv"
    p.write_text("T_C,strain3\n0,0\n1,1\n")
    with pytest.raises(ConfigError) as ei:
        read_recovery_table(p)
    assert ei.value.key == "sma.recovery_table" and "prestrain_<N>pct_MPa" in ei.value.reason


# --------------------------------------------------------------------------------------
# Hybrid micromechanics (formulation sec. 2)
# --------------------------------------------------------------------------------------
def _sma_cfg(vs: float, material: dict | None = None):
    d = {
        "panel": {"a": 0.3, "b": 0.3, "h": 0.001},
        "laminate": {"layup": [0]},
        "sma": {"volume_fraction": vs},
    }
    if material is not None:
        d["materials"] = {"m": material}
        d["laminate"]["material"] = "m"
    return from_dict(d)


def test_hybrid_at_zero_fraction():
    """V_s = 0: the rule-of-mixtures moduli, nu12, rho and Schapery's alpha1 reduce to the host's.
    Schapery's transverse formula (formulation sec. 2) does not: it gives
    alpha2 = (1 + nu_m) alpha_m2 - nu_m alpha_m1 (37.3e-6 instead of 30.6e-6 /C for Table 1),
    because it was derived for isotropic phases; the formulation is followed as written."""
    cfg = _sma_cfg(0.0)
    for T in (0.0, 21.0, 60.0, 150.0):
        h = hybrid_ply_properties(cfg.host_material, cfg.sma, T)
        m = ply_properties(cfg.host_material, T)
        for k in ("E1", "E2", "G12", "nu12", "rho", "alpha1"):
            assert getattr(h, k) == pytest.approx(getattr(m, k), rel=1e-14, abs=1e-30), k
        a2 = (1 + m.nu12) * m.alpha2 - m.nu12 * m.alpha1
        assert h.alpha2 == pytest.approx(a2, rel=1e-14)


@given(vs=st.floats(0.0, 0.9), T=st.floats(-20.0, 260.0))
def test_hybrid_of_identical_phases_is_the_phase(vs, T):
    """A host identical to Nitinol in austenite (E = 66.6 GPa, G = 25.6 GPa, nu = 0.3,
    alpha = 10.26e-6, rho = 6450), at T >= 100 C where E_s = 66.6 GPa: every mixture rule
    returns the common value for any V_s (invariant of the micromechanics). Tolerance 1e-12."""
    mat = {"E1": 66.6e9, "E2": 66.6e9, "G12": 25.6e9, "nu12": 0.3, "rho": 6450.0,
           "alpha1": 10.26e-6, "alpha2": 10.26e-6}  # fmt: skip
    cfg = _sma_cfg(vs, mat)
    T = max(T, 100.0)
    h = hybrid_ply_properties(cfg.host_material, cfg.sma, T)
    for k, v in dict(E1=66.6e9, E2=66.6e9, G12=25.6e9, nu12=0.3, rho=6450.0, alpha1=10.26e-6,
                     alpha2=10.26e-6).items():  # fmt: skip
        assert getattr(h, k) == pytest.approx(v, rel=1e-12), k


def test_hybrid_values_by_hand():
    """V_s = 0.1 at T = 21 C (E_s = 26.3 GPa, table node), formulation sec. 2 evaluated by hand:
    E1 = 0.9*155 + 0.1*26.3 = 142.13 GPa; E2 = 8.07*26.3/(8.07*0.1 + 26.3*0.9) GPa;
    G12 = 4.55*25.6/(4.55*0.1 + 25.6*0.9) GPa; nu12 = 0.9*0.22 + 0.1*0.3 = 0.228;
    rho = 0.9*1550 + 0.1*6450 = 2040 kg/m^3 (spec/environment.md: about 2040);
    alpha1 = (155*(-0.07) *0.9 + 26.3*10.26*0.1)/142.13 * 1e-6;
    alpha2 = 1.22*30.6e-6*0.9 + 1.3*10.26e-6*0.1 - alpha1*0.228. Tolerance 1e-13 rel."""
    cfg = load_config("paper-smahc-plate")
    h = hybrid_ply_properties(cfg.host_material, cfg.sma, 21.0)
    a1 = (155 * -0.07 * 0.9 + 26.3 * 10.26 * 0.1) / 142.13 * 1e-6
    assert h.E1 == pytest.approx(142.13e9, rel=1e-13)
    assert h.E2 == pytest.approx(8.07 * 26.3 / (0.807 + 23.67) * 1e9, rel=1e-13)
    assert h.G12 == pytest.approx(4.55 * 25.6 / (0.455 + 23.04) * 1e9, rel=1e-13)
    assert h.nu12 == pytest.approx(0.228, rel=1e-13)
    assert h.rho == pytest.approx(2040.0, rel=1e-13)
    assert h.alpha1 == pytest.approx(a1, rel=1e-12)
    assert h.alpha2 == pytest.approx(1.22 * 30.6e-6 * 0.9 + 1.3 * 10.26e-6 * 0.1 - a1 * 0.228,
                                     rel=1e-12)  # fmt: skip


def test_hybrid_stiffens_with_temperature():
    """Trend: E1 of the hybrid lamina rises from 21 C to 100 C as E_s goes from 26.3 to 66.6 GPa
    (Fig. 2), although the host softens (Table 1): 0.1*40.3 GPa gain vs 0.9*155*0.0502 GPa loss."""
    cfg = load_config("paper-smahc-plate")
    lo = hybrid_ply_properties(cfg.host_material, cfg.sma, 21.0).E1
    hi = hybrid_ply_properties(cfg.host_material, cfg.sma, 100.0).E1
    expected = 0.9 * 155e9 * (1 - 6.35e-4 * 79) + 0.1 * 66.6e9
    assert hi == pytest.approx(expected, rel=1e-13) and hi < lo


def test_material_spec_is_frozen_and_nitinol_constants():
    """Table 1 Nitinol constants; MaterialSpec frozen."""
    assert (NITINOL.G, NITINOL.rho, NITINOL.nu, NITINOL.alpha) == (25.6e9, 6450.0, 0.3, 10.26e-6)
    m = MaterialSpec("x", 1e9, 1e9, 0.4e9, 0.25, 1000.0, 1e-6, 1e-6)
    with pytest.raises(AttributeError):
        m.E1 = 2.0  # type: ignore[misc]
