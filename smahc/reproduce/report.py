"""The ``report.md`` of a reproduction run.

Contract
--------
:func:`report_markdown` turns a :class:`~smahc.reproduce.settings.ReproduceResult` into
Markdown: every target row with value, tolerance, computed value and outcome, then the 563
table, the flutter boundaries of Figs. 10-11 (with every unstable interval), every interval
of every stability map of Figs. 10-11 (each series on each mesh), the Fig. 6 crossovers,
the Figs. 7-8 peaks, the certified-ROM family, the jobs that raised and the timings.

Why a module of its own: the report is text formatting only; it reads the result and
computes nothing.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from smahc.reproduce.fullorder import fullorder_markdown
from smahc.reproduce.romfamily import family_markdown
from smahc.reproduce.settings import ReproduceResult
from smahc.reproduce.targets import PAPER_563, _f, _pct, _rel
from smahc.reproduce.timemap import timemap_markdown


def _cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _fmt_lam(v, status: str, lim=None, switch: bool = False) -> str:
    v = _f(v)
    if np.isfinite(v):
        return f"{v:.1f}" + ("*" if switch else "") + ("pb" if status == "flutter_postbuckled"
                                                      else "f" if status == "fold" else "")
    if status == "static_not_converged":
        lim = _f(lim)
        return f"snc(>{lim:.0f})" if np.isfinite(lim) else "snc"
    return {"divergence": "div", "no_flutter_below_lam_max": "none",
            "unstable_at_zero": "unst0"}.get(status, status)


def _interval_lines(d: Mapping, keys: Sequence[str]) -> list[str]:
    """Every interval of each Figs. 10-11 series, one line per temperature (issue 20)."""
    lines: list[str] = []
    for k in keys:
        ser = d[k]
        ivs = ser.get("intervals") or []
        if not ivs:
            continue
        lines += ["", f"- {ser['label']}:"]
        for t, row in zip(ser["dT"], ivs, strict=False):
            txt = "; ".join(_iv_text(i) for i in row) or "none"
            lines.append(f"  - dT = {float(t):g}: {txt}")
    return lines


def _iv_text(i: Mapping) -> str:
    end = "open" if i.get("end") is None else format(_f(i["end"]), ".1f")
    return (f"{i['kind']}{'/' + i['criterion'] if i.get('criterion') else ''} "
            f"[{_f(i['start']):.1f}, {end}]"
            + (f" pair {tuple(i['pair'])}" if i.get("pair") else "")
            + (f" (branch {i['branch']})" if i.get("branch") else ""))


def _map_lines(d: Mapping, settings=None) -> list[str]:
    """Every interval of every stability map of Figs. 10-11, both meshes (issue 20)."""
    from smahc.reproduce.maps import map_seconds

    keys = [k for k in d if k.startswith("map_") and isinstance(d[k], Mapping)
            and "intervals" in d[k]]
    if not keys:
        return []
    order = {"preset": 0, "converged": 1}
    keys.sort(key=lambda k: (d[k]["series"], order.get(d[k]["mesh"], 2), d[k]["mesh"]))
    lines = ["", "## Stability maps (Figs. 10-11)", "",
             "`solver.flutter.stability_map` at each temperature: every interval of lambda in "
             "[0, lam_max] where the aerostatic state is unstable (flutter under each "
             "criterion, fold, divergence; `open`: still unstable at lam_max, or no state "
             "found beyond a fold; `pair`: mode labels tracked by MAC; `branch`: the static "
             "branch after a snap-through). `fig10.png` and `fig11.png` draw them, the "
             "preset mesh beside the converged one."]
    if settings is not None and settings.map_meshes:
        lines += ["", f"Level {settings.level}: lambda <= {settings.map_lam_max:g}, largest step "
                  f"{settings.map_dlam_max:g}, lowest {settings.n_modes} eigenvalues, cache "
                  f"{'on' if settings.map_cache else 'off'}; "
                  + "; ".join(f"{m.title}: {len(m.dT_plate)} temperatures (composite plate), "
                              f"{len(m.dT)} (the others)" for m in settings.map_meshes) + "."]
    for k in keys:
        m = d[k]
        n = len(m["dT"])
        if not n:
            lines += ["", f"### {m['label']}: {m['title']}", "",
                      "Not computed at this level (the full run maps it)."]
            continue
        cached = sum(bool(c) for c in m.get("cached") or [])
        lines += ["", f"### {m['label']}: {m['title']}", "",
                  f"{n} temperature{'s' if n != 1 else ''}, lambda <= {_f(m['lam_max']):g}, "
                  f"{m.get('dofs')} DOFs, {map_seconds(m):.0f} s of computation"
                  + (f" ({cached} read from the cache)" if cached else "") + ".", "",
                  "| dT (C) | intervals (kind/criterion [start, end] pair) | status |",
                  "|---|---|---|"]
        for t, ivs, st, why in zip(m["dT"], m["intervals"], m["status"],
                                   m.get("static_failure") or [""] * n, strict=True):
            txt = "; ".join(_iv_text(i) for i in ivs) or {
                "error": "not computed", "complete": "none (stable up to lam_max)"}.get(st, "none")
            stt = st if st == "complete" or not why else f"{st}: {why}"
            lines.append(f"| {float(t):g} | {_cell(txt)} | {_cell(stt)} |")
    return lines


def report_markdown(result: ReproduceResult) -> str:
    """The ``report.md`` text: every target row with value, tolerance and outcome.

    Parameters
    ----------
    result : ReproduceResult

    Returns
    -------
    str
        Markdown.
    """
    from solver import __version__

    s = result.settings
    counts = result.counts()
    lines = [
        "# smahc reproduce: the paper's Sec. IV and the validation targets",
        "",
        f"smahc {__version__}; level **{s.level}** ({s.jobs} process(es)); stages: "
        f"{', '.join(result.stages)}; wall time {result.timings.get('total', float('nan')):.0f} s.",
        "Flutter: criterion "
        f"`{s.criterion}` over the lowest {s.n_modes} eigenvalues, bracketing step "
        f"{s.lam_step:g}, tolerance {s.tol:g} in lambda; the damped boundary (mu/M of each "
        "configuration, 0.01 for the paper's panels) is in `results.json`.",
        "",
        "Outcomes: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + ".",
        "",
        "## Validation targets (every row of `reference/targets.md`)",
        "",
        "| # | group | case | quantity | target | tolerance | computed | outcome "
        "| checked / note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(result.rows, 1):
        t, c = r.target, r.check
        note = c.criterion + (f". **{c.note}**" if c.note else "")
        lines.append("| " + " | ".join(_cell(x) for x in (
            i, t.group, t.case, t.quantity, t.value, t.tolerance or "-", c.computed,
            f"**{c.outcome}**", note)) + " |")
    d = result.data
    s563 = d.get("shell563")
    if s563:
        lines += ["", "## The paper's lambda_cr = 563 (paper-shell-1, dT = 0)", "",
                  "| discretisation | mesh | DOFs | lambda_cr | vs 563 | status |",
                  "|---|---|---|---|---|---|"]
        rows = [("bilinear u, v (the paper's)", s563["paper"])]
        rows += [("bicubic u, v", r) for r in s563["bicubic"]]
        rows += [("bilinear u, v", r) for r in s563["bilinear"]]
        for lab, r in rows:
            v = _f(r["lambda_cr"])
            lines.append(f"| {lab} | {r['n']} x {r['n']} | {r.get('dofs', '')} | {v:.1f} | "
                         f"{_pct(_rel(v, PAPER_563))} | {r['status']} |")
        lines += ["",
                  "The paper's bilinear in-plane interpolation cannot represent the membrane "
                  "strain `w_o,x w,x` of a curved panel (linear times cubic in x) with a "
                  "bilinear `u`: the element locks in membrane action and is too stiff, which "
                  "moves lambda_cr. The bicubic membrane converges (mesh change below "
                  f"{s563['rel_change']:.1%}: {'yes' if s563['converged'] else 'NO'}). Neither "
                  "discretisation gives 563; the value is reported, not tuned toward."]
    fl = [k for k in ("fig10_plate", "fig10_smahc3", "fig10_smahc5", "fig11_shell1",
                      "fig11_shell3", "fig11_smahc_shell1", "fig11_smahc_shell3") if k in d]
    if fl:
        grid = sorted({float(t) for k in fl for t in d[k]["dT"]})
        lines += ["", "## Flutter boundaries lambda_cr(dT) (Figs. 10-11)", "",
                  "`pb`: postbuckled at lambda = 0; `f`: the first instability is a fold of "
                  "the aerostatic branch (snap-through); `*`: boundary on the flat branch "
                  "after the aerostatic branch ended; `snc(>L)`: no stable aerostatic state beyond "
                  "lambda = L (snap-through); `snc`: static state at lambda = 0 not converged.",
                  "", "| dT (C) | " + " | ".join(d[k]["label"] for k in fl) + " |",
                  "|---" * (len(fl) + 1) + "|"]
        for t in grid:
            cells = []
            for k in fl:
                ser = d[k]
                try:
                    j = [float(x) for x in ser["dT"]].index(t)
                except ValueError:
                    cells.append("")
                    continue
                cells.append(_fmt_lam(ser["lambda_cr"][j], ser["status"][j],
                                      (ser.get("lambda_static_limit") or [None] * (j + 1))[j],
                                      bool((ser.get("branch_switch") or [False] * (j + 1))[j])))
            lines.append(f"| {t:g} | " + " | ".join(cells) + " |")
        more = _interval_lines(d, fl)
        if more:
            lines += ["", "### Every unstable interval (issue 20)", "",
                      "Per temperature, each interval of lambda where the aerostatic state is "
                      "unstable (flutter under each criterion, fold, divergence; `open`: "
                      "still unstable where the scan stopped), up to the first boundaries "
                      "of both criteria (`smahc stability-map` scans to lam_max)."] + more
    lines += _map_lines(d, s)
    lines += timemap_markdown(d, s)
    f6 = d.get("fig6")
    if f6:
        lines += ["", "## SMAHC static crossovers (Fig. 6)", "",
                  f"- H/h = 1: centre deflection changes sign at dT = "
                  f"{_f(f6['shell1'].get('crossover_dT')):.2f} C",
                  f"- H/h = 3: at dT = {_f(f6['shell3'].get('crossover_dT')):.2f} C "
                  "(paper: about 103 C)"]
    f7 = d.get("fig7")
    if f7:
        lines += ["", "## Aerothermal centreline (Figs. 7-8)", "",
                  f"paper-shell-1 at dT = {f7['dT']:g} C (lambda_cr there "
                  f"{_f(f7.get('lambda_cr_at_dT')):.1f}); peak of (w_o + w)/h at x/a = "
                  + ", ".join(f"{_f(p):.3f} (lambda {lam:.0f})"
                              for lam, p in zip(f7["lam"], f7["peak_x_over_a"], strict=True))]
    lines += family_markdown([d[k] for k in sorted(d) if k.startswith("romfamily_")])
    lines += fullorder_markdown([d[k] for k in sorted(d) if k.startswith("fullorder_")])
    if result.errors:
        lines += ["", "## Jobs that raised", ""]
        lines += [f"- `{k}`: {_cell(v['error'])}" for k, v in result.errors.items()]
    tm = {k: v for k, v in result.timings.items() if k != "total"}
    if tm:
        lines += ["", "## Timings (s, per job)", "",
                  ", ".join(f"{k} {v:.1f}" for k, v in sorted(tm.items(), key=lambda x: -x[1]))]
    return "\n".join(lines) + "\n"
