"""The ``fullorder`` stage: the ROM against full order in the nonlinear range (issue 32).

Contract
--------
:func:`job_specs` lists the stage's jobs at a level (``quick``: one small case; ``full``:
the family of ``docs/validation.md``), each a ``(name, kwargs, units)`` that
:func:`run_case` computes (JSON-able); :func:`fullorder_markdown` turns their outputs into
the report's section, one row per compared point with its tolerance and pass/fail.

Cases (``kind``):

* ``lco``: :func:`solver.transient.certificate.nonlinear_certificate` on a panel at
  factors of its FE damped boundary: the default ROM (8 in-vacuo modes + the FE flutter
  shapes) enriched with in-vacuo modes until its limit cycles are within 3 % of the full
  order's (amplitude; 2 % on frequency), or flagged;
* ``snap``: :func:`solver.transient.compare.snap_through_row`, the snap-through
  ``lambda`` from a slow sweep in time (ROM and full) against the stability driver's fold;
* ``window``: :func:`solver.transient.compare.window_rows`, inside and just outside a
  heated shell's window of damped flutter (grows / decays, ROM and full).

Why a module of its own: the computation is the library's (``solver.transient``); the
stage's cases and report text belong with the reproduction, apart from the other stages
(the shared stage list, job plan and report each call it in one place).
"""

from __future__ import annotations

#: the stage's cases: name -> (kind, spec); ``panel`` a family panel (boundary, a/b,
#: material) on ``mesh``, ``preset`` a preset with mesh overrides
CASES = {
    "cl-alu-4x4-quick": ("lco", {"panel": ("clamped", 1.0, "aluminium"), "mesh": (4, 4),
                                 "dT": 0.0, "factors": (1.5,), "t_end": 0.3}),
    "ss-alu-4x4": ("lco", {"panel": ("simply_supported", 1.0, "aluminium"), "mesh": (4, 4),
                           "dT": 0.0}),
    "cl-alu-4x4": ("lco", {"panel": ("clamped", 1.0, "aluminium"), "mesh": (4, 4), "dT": 0.0}),
    "ss-alu-ab2-4x4": ("lco", {"panel": ("simply_supported", 2.0, "aluminium"),
                               "mesh": (4, 4), "dT": 0.0}),
    "cl-lam-4x4": ("lco", {"panel": ("clamped", 1.0, "laminate"), "mesh": (4, 4), "dT": 0.0}),
    "paper-plate": ("lco", {"preset": "paper-plate", "dT": 0.0}),
    "paper-smahc-plate-40C": ("lco", {"preset": "paper-smahc-plate", "dT": 40.0,
                                      "factors": (1.1, 1.3)}),
    "paper-plate-12x12-bicubic": ("lco", {"preset": "paper-plate", "dT": 0.0,
                                          "overrides": {"nx": 12, "ny": 12,
                                                        "membrane": "bicubic"}}),
    "paper-plate-snap-30C": ("snap", {"preset": "paper-plate", "dT": 30.0}),
    "paper-shell-3-window-100C": ("window", {"preset": "paper-shell-3", "dT": 100.0}),
}
QUICK = ("cl-alu-4x4-quick",)


def job_specs(level: str) -> list[tuple[str, dict, int]]:
    """``(job name, run_case kwargs, progress units)`` of the stage at ``level``."""
    names = QUICK if level == "quick" else tuple(k for k in CASES if k not in QUICK)
    return [(f"fullorder_{k}", {"case": k, "cache": level != "quick"},
             1 if k in QUICK else 4) for k in names]


def _model(spec):
    from solver.config import load_config
    from solver.model import build_model
    from solver.rom.family import FamilyCase, family_config

    if "panel" in spec:
        bc, ab, mat = spec["panel"]
        nx, ny = spec["mesh"]
        return build_model(load_config(family_config(FamilyCase(bc, ab, mat, 0.0, 0.01),
                                                     nx, ny)))
    return build_model(spec["preset"], **spec.get("overrides", {}))


def run_case(case: str, cache: bool = False) -> dict:
    """Compute one case of :data:`CASES` (JSON-able; ``kind``, ``case`` and its rows)."""
    from solver.transient.compare import default_rom, snap_through_row, window_rows

    kind, spec = CASES[case]
    model = _model(spec)
    dT = float(spec["dT"])
    mesh = f"{model.config.mesh.nx} x {model.config.mesh.ny} {model.config.mesh.membrane}"
    out = {"case": case, "kind": kind, "dT": dT, "mesh": mesh, "n_dofs": int(model.n)}
    if kind == "lco":
        from solver.transient.certificate import DEFAULT_FACTORS, nonlinear_certificate

        def build(n):
            return default_rom(model, n, dT, dT_grid=[dT, dT + 1.0], cache=cache)

        _, cert = nonlinear_certificate(model, build, 8, [dT],
                                        factors=spec.get("factors", DEFAULT_FACTORS),
                                        t_end=spec.get("t_end", 0.4), cache=cache)
        out["certificate"] = cert.to_dict()
    elif kind == "snap":
        out["snap"] = snap_through_row(model, dT, lambda_fold=spec.get("lambda_fold"))
    else:
        out["window"] = window_rows(model, dT, window=spec.get("window"))
    return out


def _pct(x):
    return "-" if x is None else f"{100 * x:+.2f} %"


def _f(x, fmt=".3f"):
    return "-" if x is None else format(x, fmt)


def fullorder_markdown(results: list[dict]) -> list[str]:
    """The ``report.md`` section of the stage (empty when it did not run)."""
    if not results:
        return []
    from solver.transient.certificate import FREQUENCY_TOLERANCE, NONLINEAR_TOLERANCE
    from solver.transient.compare import SNAP_TOLERANCE_FOLD, SNAP_TOLERANCE_ROM

    out = ["", "## The ROM against full order in the nonlinear range (issue 32)", "",
           "The full FE model integrated in time is the reference. `lco`: limit cycles at "
           "factors of the FE damped boundary, ROM (8 in-vacuo modes + the FE flutter "
           "shapes, enriched with in-vacuo modes while it fails) against full order; pass: "
           f"same regime, amplitude within {100 * NONLINEAR_TOLERANCE:g} %, frequency within "
           f"{100 * FREQUENCY_TOLERANCE:g} %. `snap`: the snap-through lambda of a slow "
           "sweep in time; pass: full order within "
           f"[0, +{100 * SNAP_TOLERANCE_FOLD:g} %] of the static fold (the sweep delays "
           f"the jump), ROM within {100 * SNAP_TOLERANCE_ROM:g} % of full order. `window`: "
           "inside a window of damped flutter the perturbation grows, just outside it "
           "decays, in both models.", "",
           "| case | mesh | dT (C) | point | ROM | full order | error | tolerance | outcome |",
           "|---|---|---|---|---|---|---|---|---|"]
    for res in results:
        case = res.get("case", "?")
        if "error" in res:
            out.append(f"| {case} | - | - | - | - | - | - | - | **error**: {res['error']} |")
            continue
        head = f"| {case} | {res['mesh']} | {res['dT']:g} |"
        if res["kind"] == "lco":
            c = res["certificate"]
            lf = c["lambda_fe"][0]
            if not c["points"]:
                out.append(f"{head} - | - | - | - | - | **{c['status']}**: "
                           f"{'; '.join(c['reasons'])} |")
                continue
            for p in c["points"]:
                fac = p["lam"] / lf if lf else float("nan")
                out.append(
                    f"{head} {fac:.2f} x lambda_fe, N = {c['N_before']} -> {p['N']} | "
                    f"{p['regime_rom']}, {_f(p['amp_rom'])} h, {_f(p['freq_rom'], '.1f')} Hz | "
                    f"{p['regime_full']}, {_f(p['amp_full'])} h, {_f(p['freq_full'], '.1f')} "
                    f"Hz | {_pct(p['rel_amp'])} / {_pct(p['rel_freq'])} | "
                    f"{100 * c['tolerance']:g} % / {100 * c['frequency_tolerance']:g} % | "
                    f"**{'pass' if p['passed'] else 'fail'}** ({c['status']}) |")
        elif res["kind"] == "snap":
            s = res["snap"]
            out.append(
                f"{head} snap-through lambda (fold {_f(s.get('lambda_fold'), '.2f')}, rate "
                f"{s.get('rate', 0):g}/s, N = {s.get('N', '-')}) | "
                f"{_f(s.get('snap_rom'), '.2f')} | "
                f"{_f(s.get('snap_full'), '.2f')} | {_pct(s.get('rel_rom_full'))} vs full, "
                f"{_pct(s.get('rel_full_fold'))} full vs fold | {100 * SNAP_TOLERANCE_ROM:g} % / "
                f"[0, {100 * SNAP_TOLERANCE_FOLD:g} %] | **{'pass' if s['passed'] else 'fail'}** |")
        else:
            w = res["window"]
            if w.get("window") is None:
                out.append(f"{head} - | - | - | - | - | **fail**: {'; '.join(w['reasons'])} |")
                continue
            lo, hi = w["window"]
            for p in w["points"]:
                out.append(
                    f"{head} {p['where']} the window [{lo:.1f}, {hi:.1f}]: lambda = "
                    f"{p['lam']:.1f}, N = {w['N']} | {p['regime_rom']} | {p['regime_full']} | "
                    f"{_pct(p['rel_amp'])} | expected: {p['expected']} | "
                    f"**{'pass' if p['passed'] else 'fail'}** |")
    return out
