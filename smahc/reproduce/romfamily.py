"""The ``report.md`` section of the certified-ROM validation family (issue 21).

Contract
--------
:func:`family_markdown` turns the outputs of the ``romfamily`` jobs
(:func:`solver.rom.family.family_job`: per case, one row per temperature) into the report's
table: the FE, ROM and time-domain boundaries, their relative differences, the spurious ROM
instabilities and each case's outcome, or the error of a job that raised.

Why here: the family's computation is the library's (:mod:`solver.rom.family`); its report
text belongs with the rest of the reproduction's report.
"""

from __future__ import annotations

from solver.rom.family import TOL_ROM, TOL_TIME


def family_markdown(results: list[dict]) -> list[str]:
    """The ``report.md`` section of the family (one line per case and temperature)."""
    rows = [r for res in results for r in res.get("rows", [])]
    errors = [res for res in results if "error" in res]
    if not rows and not errors:
        return []
    n_ok = sum(1 for r in rows if r["passed"])

    def num(x, fmt):
        return "-" if x is None else format(x, fmt)

    def pct(x):
        return "-" if x is None else f"{100 * x:+.3f} %"

    out = ["", "## Certified ROM: the validation family (issue 21)", "",
           f"{n_ok} of {len(rows)} cases pass (ROM vs FE damped boundary <= "
           f"{100 * TOL_ROM:g} %, time-domain onset vs ROM <= {100 * TOL_TIME:g} %, no spurious "
           "damped ROM instability below the FE boundary); basis: 8 in-vacuo modes + FE "
           "flutter mode (re, im) + FE aerostatic state at each certified dT, enriched while "
           "the certificate fails. Pairs: eigenvalue indices in Re(kbar) order. "
           "`(FE window)`: the ROM's earlier instability is in the full FE eigenproblem too "
           "(confirmed at its mid-point); the FE driver's window of the lowest 6 eigenvalues "
           "leaves it out, so the FE boundary quoted is not the FE model's first "
           "instability.", "",
           "| case | dT (C) | N | FE lambda (pair) | ROM lambda (pair) | time onset | ROM vs FE "
           "| time vs ROM | spurious (damped / coalescence) | outcome |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(
            f"| {r['case']} | {r['dT']:g} | {r['N']} | {num(r['lambda_fe'], '.2f')} "
            f"({r['pair_fe']}) | {num(r['lambda_rom'], '.2f')} ({r['pair_rom']}) | "
            f"{num(r.get('lambda_time'), '.2f')} | {pct(r['rel_rom_fe'])} | "
            f"{pct(r.get('rel_time_rom'))} | {r['spurious']} / "
            f"{r.get('spurious_coalescence', 0)} | "
            f"**{'pass' if r['passed'] else 'fail'}**"
            f"{' (FE window)' if r.get('fe_window_missed') else ''} |")
    for e in errors:
        out.append(f"| {e.get('case', '?')} | - | - | - | - | - | - | - | - | **error**: "
                   f"{e['error']} |")
    return out
