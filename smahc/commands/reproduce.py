"""Reproduction command: ``smahc reproduce``.

``smahc reproduce [--out DIR] [--quick] [--jobs N] [--json]``
    Computes the paper's Figs. 4-11 and every row of the validation targets with the
    reproduction (:mod:`smahc.reproduce`) and writes, atomically, under ``DIR`` (default
    ``./smahc-reproduce``): ``fig04.png`` ... ``fig11.png`` (Figs. 10-11 drawn from stability
    maps, the preset mesh beside the converged 12 x 12 bicubic one; their boundary lines in
    ``fig10-boundaries.png``, ``fig11-boundaries.png``), ``results.json`` (every computed
    series, the settings, the rows and the timings) and ``report.md`` (a table of every
    target row: computed value, tolerance, outcome, and one line of explanation where it
    fails or differs; every interval of every map). ``--quick`` uses coarse grids (about 2
    minutes on 2 cores with the default ``--jobs 2``; the maps on the preset meshes only, at
    3 temperatures); the full run takes longer (the report states its wall time; the
    converged maps take minutes per temperature and are kept in the cache,
    ``$SMAHC_CACHE_DIR``).
    A progress bar goes to stderr (quiet when stderr is not a terminal). With ``--json``:
    one object with the paths, the outcome counts and the rows.

A hidden ``--only STAGE[,STAGE...]`` runs a subset of the stages
(:data:`smahc.reproduce.STAGES`, e.g. ``fig4,fig9``); the report still lists every row,
the others as ``not computed``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from smahc.commands import add_command

__all__ = ["register", "reproduce"]


def _jobs(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer (got {text!r})") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer (got {text!r})")
    return v


def reproduce(out: str | Path = "smahc-reproduce", *, quick: bool = False,
              only: str | None = None, jobs: int | None = None, progress: bool = True) -> dict:
    """Run the reproduction and write figures, ``results.json`` and ``report.md``.

    Parameters
    ----------
    out : str or Path
        Output directory (created).
    quick : bool
        Coarse grids (:meth:`smahc.reproduce.ReproduceSettings.quick`).
    only : str, optional
        Comma-separated stages.
    jobs : int, optional
        Worker processes (default ``min(2, cpu_count)``).
    progress : bool
        tqdm bar on stderr (disabled anyway when stderr is not a terminal).

    Returns
    -------
    dict
        ``out``, ``files``, ``counts`` (outcome -> rows), ``rows`` (id, outcome, computed,
        note), ``level``, ``stages``, ``jobs``, ``seconds``, ``errors`` (job -> message of
        a job that raised; its rows are ``"error"``).

    Raises
    ------
    solver.errors.SmahcInputError
        Unknown stage, or ``out`` exists and is not a directory.
    """
    from smahc.figures import write_figures
    from smahc.reproduce import (
        ReproduceSettings,
        normalise_stages,
        plan_jobs,
        report_markdown,
        run_reproduction,
    )
    from solver.errors import SmahcInputError
    from solver.io import dumps_json, write_atomic

    outdir = Path(out)
    if outdir.exists() and not outdir.is_dir():
        raise SmahcInputError("--out", f"'{outdir}' exists and is not a directory")
    stage_list = [s for s in only.split(",") if s.strip()] if only else None
    if only is not None and not stage_list:
        raise SmahcInputError("--only", "empty stage list")
    stages = normalise_stages(stage_list)
    n_jobs = jobs if jobs is not None else max(1, min(2, os.cpu_count() or 1))
    settings = (ReproduceSettings.quick if quick else ReproduceSettings.full)(jobs=n_jobs)
    outdir.mkdir(parents=True, exist_ok=True)
    total = sum(j.units for j in plan_jobs(settings, stages))

    from tqdm import tqdm

    with tqdm(total=total, desc="reproduce", unit="pt", file=sys.stderr,
              disable=None if progress else True, leave=False) as bar:
        def tick(units: int, name: str) -> None:
            bar.update(units)
            bar.set_postfix_str(name, refresh=True)

        result = run_reproduction(settings, stages, progress=tick)
    files = [str(p) for p in write_figures(outdir, result.data)]
    payload = {"settings": settings.to_dict(), "stages": list(result.stages),
               "timings": result.timings, "counts": result.counts(),
               "rows": [r.to_dict() for r in result.rows], "errors": result.errors,
               "series": result.data}
    files.append(str(write_atomic(outdir / "results.json", dumps_json(payload, indent=1) + "\n")))
    files.append(str(write_atomic(outdir / "report.md", report_markdown(result))))
    return {"out": str(outdir), "files": files, "level": settings.level,
            "stages": list(result.stages), "jobs": n_jobs, "counts": result.counts(),
            "seconds": result.timings.get("total"),
            "errors": {k: v["error"] for k, v in result.errors.items()},
            "rows": [{"id": r.target.id, "outcome": r.check.outcome,
                      "computed": r.check.computed, "note": r.check.note}
                     for r in result.rows]}


def _run(args) -> dict:
    return reproduce(args.out, quick=args.quick, only=args.only, jobs=args.jobs)


def _human(r: dict) -> str:
    lines = [f"smahc reproduce ({r['level']}, {r['jobs']} process(es)): "
             f"{r['seconds']:.0f} s, outputs in {r['out']}",
             "outcomes: " + ", ".join(f"{v} {k}" for k, v in sorted(r["counts"].items()))]
    for row in r["rows"]:
        lines.append(f"  {row['outcome']:>13}  {row['id']:<24} {row['computed']}")
    for job, err in r.get("errors", {}).items():
        lines.append(f"  job {job} raised: {err}")
    return "\n".join(lines)


def register(subparsers) -> None:
    p = add_command(subparsers, "reproduce", func=_run, human=_human, kernels=True,
                    help="compute the paper's Figs. 4-11 and the validation report")
    p.add_argument("--out", default="smahc-reproduce",
                   help="output directory (default ./smahc-reproduce)")
    p.add_argument("--quick", action="store_true",
                   help="coarse grids: about 2 minutes on 2 cores")
    p.add_argument("--jobs", type=_jobs, default=None,
                   help="worker processes (default min(2, CPU count))")
    p.add_argument("--only", default=None, help=argparse.SUPPRESS)
