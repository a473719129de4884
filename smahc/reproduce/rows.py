"""Every validation row evaluated from the computed series.

Contract
--------
:func:`evaluate_rows` takes the run's data (job name -> JSON-able output) and returns a
:class:`~smahc.reproduce.targets.RowResult` for every row of
:data:`~smahc.reproduce.targets.TARGETS`: ``"pass"``, ``"fail"``, ``"differs"``,
``"not available"``, or ``"not computed"`` / ``"error"`` where a needed stage was not run or
raised.

Why a module of its own: the row checks read the series only (never the solvers), so the
report can be re-evaluated from a ``results.json`` without recomputing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from smahc.reproduce.targets import (
    PAPER_563,
    STAGES,
    TARGETS,
    Check,
    RowResult,
    _f,
    _pct,
    _rel,
    _within,
)
from smahc.reproduce.trends import (
    check_fig4_shape,
    check_plate_boundary_trend,
    check_shells_no_buckling,
    check_smahc_crossover,
    check_smahc_flutter_trend,
)


def _row_checks(data: Mapping[str, Any]) -> dict[str, Check]:
    out: dict[str, Check] = {}
    cm = data.get("classical_modes")
    if cm is not None:
        ss = np.asarray(cm["ss"])
        ex = math.pi**2 * np.array([2.0, 5.0, 5.0])
        err = ss / ex - 1
        out["ss-modes"] = Check(
            "pass" if np.all(np.abs(err) <= 0.005) else "fail",
            ", ".join(f"{v:.3f}" for v in ss) + " (" + ", ".join(_pct(e) for e in err) + ")",
            "|error| <= 0.5 % each, 8 x 8", values={"omega_nondim": ss, "exact": ex})
        cl = np.asarray(cm["clamped"])
        ref = np.array([35.99, 73.39])
        err = cl / ref - 1
        out["clamped-modes"] = Check(
            "pass" if np.all(np.abs(err) <= 0.005) else "fail",
            ", ".join(f"{v:.3f}" for v in cl) + " (" + ", ".join(_pct(e) for e in err) + ")",
            "|error| <= 0.5 % each, 8 x 8", values={"omega_nondim": cl, "reference": ref})
    cb = data.get("classical_buckling")
    if cb is not None:
        r = cb["ss_rect"]
        e = _rel(_f(r["dT_cr"]), r["exact"])
        out["ss-rect-buckling"] = Check(
            _within(_f(r["dT_cr"]), r["exact"], 0.01),
            f"{_f(r['dT_cr']):.5f} C vs exact {_f(r['exact']):.5f} C ({_pct(e)}), "
            f"a x b x h = {r['a']:g} x {r['b']:g} x {r['h']:g} m",
            "|error| <= 1 %, 8 x 8", values=r)
        c = cb["clamped_square"]
        out["clamped-biaxial"] = Check(
            _within(_f(c["N_cr_param"]), 5.30, 0.01),
            f"{_f(c['N_cr_param']):.4f} ({_pct(_rel(_f(c['N_cr_param']), 5.30))}; thermal dT_cr = "
            f"{_f(c['dT_cr']):.4f} C, N = E h alpha dT / (1 - nu))", "|error| <= 1 %, 8 x 8",
            values=c)
    cf = data.get("classical_flutter")
    if cf is not None:
        v = _f(cf["ss"]["lambda_cr"])
        out["ss-flutter"] = Check(_within(v, 512.6, 0.01), f"{v:.2f} ({_pct(_rel(v, 512.6))})",
                                  "|error| <= 1 %, 8 x 8, lowest 4 modes, mu/M = 0",
                                  values=cf["ss"])
        v = _f(cf["clamped"]["lambda_cr"])
        out["clamped-flutter"] = Check(_within(v, 850.0, 0.015),
                                       f"{v:.2f} ({_pct(_rel(v, 850.0))})",
                                       "|error| <= 1.5 % of 850, 8 x 8", values=cf["clamped"])
        sp = cf["span"][0]
        ext = _f(cf.get("span_extrapolated"))
        v = _f(sp["lambda_cr"])
        out["2d-flutter"] = Check(
            _within(v, 343.3, 0.01),
            f"{v:.2f} at b/a = {sp['b_over_a']:g} ({_pct(_rel(v, 343.3))});"
            f" extrapolated to b/a -> inf: {ext:.2f} ({_pct(_rel(ext, 343.3))})",
            f"|error| <= 1 % at b/a = {sp['b_over_a']:g} (8 x {sp['ny']} elements)",
            values={"span": cf["span"], "extrapolated": ext})
    rf = data.get("refinement")
    if rf is not None:
        vals = np.asarray(rf["modes"]["values"], float)
        ords = np.asarray(rf["modes"]["orders"], float)
        mono_f = bool(np.all(np.diff(vals, axis=0) < 0))
        ord_f = ords[1:] if len(ords) > 1 else ords  # asymptotic range: drop the coarsest pair
        ok_f = bool(np.all((ord_f >= 3.5) & (ord_f <= 4.5)))
        lam = np.asarray(rf["flutter"]["lambda_cr"], float)
        lo = np.asarray(rf["flutter"]["orders"], float)
        mono_l = bool(np.all(np.diff(lam) > 0))
        ok_l = bool(len(lo) > 0 and np.all((lo >= 3.0) & (lo <= 5.0)))
        passed = mono_f and ok_f and mono_l and ok_l
        comp = (f"frequency orders {', '.join(f'{o:.2f}' for o in ord_f.ravel())} "
                f"(n = {rf['modes']['n'][1:]}); lambda_cr "
                + ", ".join(f"{v:.3f}" for v in lam) + f" (n = {rf['flutter']['n']}), orders "
                + ", ".join(f"{o:.2f}" for o in lo))
        notes = [k for k, v in (("frequencies not monotone", mono_f), ("frequency order", ok_f),
                                ("lambda_cr not monotone", mono_l), ("lambda_cr order", ok_l))
                 if not v]
        out["refinement"] = Check(
            "pass" if passed else "fail", comp,
            "isotropic SS square: frequencies decrease monotonically (conforming) with observed "
            "order in [3.5, 4.5] (h^4 for the bicubic BFS element) over n >= 4; lambda_cr "
            "increases monotonically with three-mesh order in [3, 5]", "; ".join(notes),
            values={"frequency_orders": ord_f, "lambda_orders": lo})
    nm = data.get("newmark")
    if nm is not None:
        if not nm.get("available"):
            out["newmark"] = Check("not available", "not available", "",
                                   nm.get("message", "solver.rom.integrator missing"))
        else:
            lin, *rest = nm["runs"]
            ok = lin["status"] == "ok" and lin["max_rel_error"] < 1e-6
            comp = (f"max |E - E0|/E0 = {lin['max_rel_error']:.2e} at w/h = "
                    f"{lin['amplitude_w_over_h']:g} ({nm['periods']} periods, "
                    f"{nm['steps_per_period']} steps/period)")
            if rest:
                comp += (f"; {rest[0]['max_rel_error']:.2e} at w/h = "
                         f"{rest[0]['amplitude_w_over_h']:g} (cubic ROM: bounded O(dt^2) error, "
                         "not a drift)")
            out["newmark"] = Check("pass" if ok else "fail", comp,
                                   "max relative energy error < 1e-6 over 1,000 periods in the "
                                   "linear range (4-mode ROM, lambda = 0, c = 0)",
                                   "" if ok else "energy not conserved to 1e-6", values=nm)
    pb = data.get("paper_buckling")
    if pb is not None:
        v = _f(pb["plate"]["dT_cr"])
        out["plate-buckling"] = Check(_within(v, 22.5, 0.03), f"{v:.2f} C ({_pct(_rel(v, 22.5))})",
                                      "|error| <= 3 %, paper-plate 8 x 8", values=pb["plate"])
        v = _f(pb["smahc_plate"]["dT_cr"])
        out["smahc-plate-buckling"] = Check(
            _within(v, 137.0, 0.05), f"{v:.2f} C ({_pct(_rel(v, 137.0))})",
            "|error| <= 5 %, paper-smahc-plate 8 x 8", values=pb["smahc_plate"])
    f10 = data.get("fig10_plate")
    if f10 is not None and pb is not None:
        c = check_plate_boundary_trend(f10["dT"], f10["lambda_cr"], f10["status"],
                                       _f(pb["plate"]["dT_cr"]),
                                       static_limit=f10.get("lambda_static_limit"),
                                       fold=f10.get("lambda_fold"))
        bs = [t for t, b in zip(f10["dT"], f10["branch_switch"], strict=True) if b]
        if bs:
            c = Check(c.outcome, c.computed + "; branch-switch points at dT = "
                      + ", ".join(f"{t:g}" for t in bs), c.criterion,
                      (c.note + "; " if c.note else "") + "there the aerostatic postbuckled "
                      "branch rejoins the flat state below the boundary",
                      c.values)
        out["plate-flutter-trend"] = c
    s563 = data.get("shell563")
    if s563 is not None:
        paper = _f(s563["paper"]["lambda_cr"])
        conv = _f(s563["lambda_converged"])
        bic = s563["bicubic"]
        comp = (f"8 x 8 bilinear (paper's): {paper:.1f} ({_pct(_rel(paper, PAPER_563))} vs 563); "
                "bicubic " + ", ".join(f"{r['n']}x{r['n']}: {_f(r['lambda_cr']):.1f}" for r in bic)
                + f" -> converged {conv:.1f} ({_pct(_rel(conv, PAPER_563))} vs 563)")
        if s563["bilinear"]:
            comp += "; bilinear " + ", ".join(f"{r['n']}x{r['n']}: {_f(r['lambda_cr']):.1f}"
                                              for r in s563["bilinear"])
        lock = _rel(paper, conv)
        note = (f"membrane locking of the bilinear u, v on the curved panel stiffens it: the "
                f"8 x 8 bilinear value is {_pct(lock)} above the converged bicubic one; both are "
                f"below 563, which this formulation does not reproduce (not tuned)")
        out["shell-563"] = Check("differs", comp,
                                 f"compared, not tuned; converged = bicubic mesh change "
                                 f"< {s563['rel_change']:.1%}"
                                 + ("" if s563["converged"] else " (NOT reached)"), note,
                                 values={"paper_discretisation": paper, "converged": conv,
                                         "locking": lock})
    f5 = [data.get(k) for k in ("fig5_plate", "fig5_shell1", "fig5_shell3")]
    if all(v is not None for v in f5):
        out["shells-no-buckling"] = check_shells_no_buckling(
            f5[0]["dT"], f5[0]["wmax_over_h"], f5[1]["wmax_over_h"], f5[2]["wmax_over_h"])
    f6 = data.get("fig6")
    if f6 is not None:
        out["smahc-shells-crossover"] = check_smahc_crossover(
            f6["shell1"]["dT"], f6["shell1"]["w_center_over_h"], f6["shell3"]["w_center_over_h"],
            f6["shell1"]["crossover_dT"], f6["shell3"]["crossover_dT"])
    need = ["fig10_plate", "fig10_smahc3", "fig10_smahc5", "fig11_shell1", "fig11_shell3",
            "fig11_smahc_shell1", "fig11_smahc_shell3"]
    if all(k in data for k in need) and pb is not None:
        out["smahc-flutter-trend"] = check_smahc_flutter_trend(
            data["fig10_plate"], [data["fig10_smahc3"], data["fig10_smahc5"]],
            {"composite": (data["fig11_shell1"], data["fig11_shell3"]),
             "SMAHC": (data["fig11_smahc_shell1"], data["fig11_smahc_shell3"])},
            _f(pb["plate"]["dT_cr"]), _f(pb["smahc_plate"]["dT_cr"]))
    f4 = data.get("fig4")
    if f4 is not None:
        out["fig4-shape"] = check_fig4_shape(f4["dT"], f4["wmax_over_h"])
    return out


def evaluate_rows(data: Mapping[str, Any], stages: Sequence[str] = STAGES,
                  failed: Mapping[str, str] | None = None) -> list[RowResult]:
    """A :class:`RowResult` for every :data:`TARGETS` row.

    Rows whose stages were not all run are ``"not computed"``; rows that could not be
    evaluated because a job of one of their stages raised (`failed`: stage -> message)
    are ``"error"``.
    """
    failed = dict(failed or {})
    checks = _row_checks(data)
    rows = []
    for t in TARGETS:
        c = checks.get(t.id)
        errs = [failed[s] for s in t.stages if s in failed]
        if c is None and errs:
            c = Check("error", "error", f"needs stage(s) {', '.join(t.stages)}",
                      "; ".join(errs))
        elif c is None or not set(t.stages) <= set(stages):
            c = Check("not computed", "not computed",
                      f"needs stage(s) {', '.join(t.stages)}", "not run in this invocation")
        rows.append(RowResult(t, c))
    return rows
