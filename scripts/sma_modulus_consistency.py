"""Why the calibrated martensite fraction gives a fibre modulus far below the modulus table
(issue 34, item 1's doubt; docs/numerics.md, "What the calibration implies").

Prints, at a few temperatures on the 3 % (and 5 %) heating branch:

1. the calibrated ``xi`` (:func:`solver.sma.initial_state`) against an independent inversion
   of Brinson's law ``sigma = E(xi) eps_r (1 - xi)`` (a closed-form quadratic in ``1 - xi``),
   and the modulus of the phase mix, Voigt (Brinson's ``E_A + xi (E_M - E_A)``) and Reuss;
2. the modulus table ``E_s(T)`` and the fraction it implies for a stress-free fibre,
   ``xi_E = (E_A - E_s) / (E_A - E_M)`` (Voigt), also read at the stress-shifted
   temperature ``T - sigma_r / C_A`` (Brinson's austenite line);
3. the recovery stress of a rigidly restrained fibre whose heating kinetics were the modulus
   table's: the root of ``sigma = E(xi) eps_r (1 - xi)`` with ``xi = xi_E(T - sigma / C_A)``
   (Brinson's law and stress-shifted transformation, the table read as the stress-free
   kinetics), and the restrained strain that would make the table's ``sigma_r``
   consistent with full austenite (``sigma_r / E_A``).

Run: ``python scripts/sma_modulus_consistency.py [--json]``.
"""

from __future__ import annotations

import argparse
import json
import math


def _consistent(T, eps, EM, EA, CA, tab) -> float:
    """Root of ``f(s) = E(xi) eps (1 - xi) - s``, ``xi = xi_E(T - s / C_A)`` (decreasing
    in ``s``: more stress, a lower effective temperature, more martensite)."""
    from scipy.optimize import brentq

    from solver.materials import nitinol_modulus

    def f(s):
        xi = (EA - float(nitinol_modulus(float(T) - s / CA, tab))) / (EA - EM)
        return (EA + xi * (EM - EA)) * eps * (1.0 - xi) - s

    return float(brentq(f, 0.0, EA * eps, xtol=1e3))


def rows(prestrain: float, temps) -> list[dict]:
    from solver.materials import builtin_modulus_table, nitinol_modulus, recovery_stress
    from solver.sma import initial_state, recovery_model

    m = recovery_model(prestrain=prestrain)
    EM, EA, CA = m.E_M, m.E_A, m.params.C_A
    tab = builtin_modulus_table()
    out = []
    for T in temps:
        st = initial_state(m, float(T))
        s_tab = float(recovery_stress(float(T), prestrain))
        q = s_tab / prestrain  # (E_M + y (E_A - E_M)) y = q, y = 1 - xi
        d = EA - EM
        y = (-EM + math.sqrt(EM * EM + 4.0 * d * q)) / (2.0 * d)
        xi = 1.0 - y
        Es = float(nitinol_modulus(float(T), tab))
        Es_shift = float(nitinol_modulus(float(T) - s_tab / CA, tab))
        xiE = (EA - Es) / (EA - EM)
        xiE_shift = (EA - Es_shift) / (EA - EM)
        out.append({
            "prestrain": prestrain, "T": float(T), "sigma_r_table_MPa": s_tab / 1e6,
            "xi_model": st.xi, "xi_closed_form": xi,
            "E_voigt_GPa": (EA + xi * (EM - EA)) / 1e9,
            "E_reuss_GPa": 1e-9 / (xi / EM + (1.0 - xi) / EA),
            "E_table_GPa": Es / 1e9, "xi_of_table": xiE,
            "xi_of_table_stress_shifted": xiE_shift,
            "sigma_if_xi_of_table_MPa": _consistent(T, prestrain, EM, EA, CA, tab) / 1e6,
            "strain_for_full_austenite_pct": 100.0 * s_tab / EA,
        })
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    res = rows(0.03, (30, 43, 55, 60, 90, 120, 250)) + rows(0.05, (60, 120, 250))
    if a.json:
        print(json.dumps(res, indent=1))
        return 0
    cols = ("prestrain", "T", "sigma_r_table_MPa", "xi_model", "xi_closed_form", "E_voigt_GPa",
            "E_reuss_GPa", "E_table_GPa", "xi_of_table_stress_shifted",
            "sigma_if_xi_of_table_MPa", "strain_for_full_austenite_pct")
    print(" | ".join(cols))
    for r in res:
        print(" | ".join(f"{r[c]:.4g}" for c in cols))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
