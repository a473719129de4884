"""The job plan of the reproduction and its run (in this process or a process pool).

Contract
--------
:func:`plan_jobs` turns :class:`~smahc.reproduce.settings.ReproduceSettings` and the
selected stages into independent :class:`_Job` s (a function named by string, its keyword
arguments, a size in progress units); :func:`run_reproduction` runs them, records a job
that raises in ``errors`` (its rows are ``"error"``), and evaluates every row:
:class:`~smahc.reproduce.settings.ReproduceResult`.

Why a module of its own: the jobs are pickled into a ``spawn`` process pool and resolved by
name in :func:`_run_job`, so every job function is importable from here.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# the classical job functions are resolved by name (``_Job.func``) in _run_job
from smahc.reproduce.classical import (  # noqa: F401
    classical_buckling,
    classical_flutter,
    classical_modes,
    newmark_energy_drift,
    refinement_study,
)
from smahc.reproduce.maps import (  # map_point is resolved by name in _run_job
    map_key,
    map_point,  # noqa: F401
    merge_maps,
    part_name,
    part_units,
)
from smahc.reproduce.paper import (
    centreline_deflections,
    coalescence_curve,
    crossing,
    membrane_locking_study,
    refine_crossing,
)
from smahc.reproduce.rows import evaluate_rows
from smahc.reproduce.settings import ReproduceResult, ReproduceSettings
from smahc.reproduce.targets import STAGES, normalise_stages
from smahc.reproduce.timemap import (  # time_map_job is resolved by name in _run_job
    time_map_job,  # noqa: F401
    timemap_key,
)
from solver.flutter_kernels import limit_blas_threads
from solver.series import _static_at, boundary_series, make_config, static_series


@dataclass(frozen=True)
class _Job:
    name: str
    stage: str
    func: str
    kwargs: dict
    units: int = 1
    meta: dict | None = field(default=None)  # a map temperature: what merge_maps needs


_P = "preset"
_FIG10 = {
    "fig10_plate": ({_P: "paper-plate"}, "composite plate"),
    "fig10_smahc3": ({_P: "paper-smahc-plate"}, "SMAHC plate, 3 % prestrain"),
    "fig10_smahc5": ({_P: "paper-smahc-plate", "overrides": {"sma.prestrain": 0.05}},
                     "SMAHC plate, 5 % prestrain"),
}


_FIG11 = {
    "fig11_shell1": ({_P: "paper-shell-1"}, "composite shell H/h = 1"),
    "fig11_shell3": ({_P: "paper-shell-3"}, "composite shell H/h = 3"),
    "fig11_smahc_shell1": ({_P: "paper-smahc-shell-1"}, "SMAHC shell H/h = 1"),
    "fig11_smahc_shell3": ({_P: "paper-smahc-shell-3"}, "SMAHC shell H/h = 3"),
}


def plan_jobs(settings: ReproduceSettings, stages: Sequence[str]) -> list[_Job]:
    """The jobs of the selected stages (independent of each other; any order)."""
    s = settings
    fk = s.flutter_kw
    jobs: list[_Job] = []
    want = set(stages)
    if "classical" in want:
        jobs += [_Job("classical_modes", "classical", "classical_modes", {}),
                 _Job("classical_buckling", "classical", "classical_buckling", {}),
                 _Job("classical_flutter", "classical", "classical_flutter", {})]
    if "refinement" in want:
        jobs.append(_Job("refinement", "refinement", "refinement_study",
                         {"modes_meshes": s.refine_modes_meshes,
                          "flutter_meshes": s.refine_flutter_meshes, "tol": s.refine_tol}))
    if "newmark" in want:
        jobs.append(_Job("newmark", "newmark", "newmark_energy_drift",
                         {"steps_per_period": s.newmark_steps_per_period,
                          "periods": s.newmark_periods}))
    if "buckling" in want:
        jobs.append(_Job("paper_buckling", "buckling", "_paper_buckling", {}))
    # issue 21: the certified ROM on the validation family (level full, or asked for)
    if "romfamily" in want and not (s.level == "quick" and want == set(STAGES)):
        from solver.rom.family import family_cases

        jobs += [_Job(f"romfamily_{i:02d}", "romfamily", "_rom_family_job", {"index": i}, 2)
                 for i in range(len(family_cases()))]
    if "fullorder" in want:  # issue 32: ROM against full order (one small case when quick)
        from smahc.reproduce.fullorder import job_specs

        jobs += [_Job(n, "fullorder", "_full_order_job", kw, u) for n, kw, u in job_specs(s.level)]
    if "fig4" in want:
        jobs.append(_Job("fig4", "fig4", "_static_job",
                         {"spec": {_P: "fig4-shell"}, "dTs": s.dT_fig4, "label": "fig4-shell"}))
    if "fig5" in want:
        for name, preset in (("plate", "paper-plate"), ("shell1", "paper-shell-1"),
                             ("shell3", "paper-shell-3")):
            jobs.append(_Job(f"fig5_{name}", "fig5", "_static_job",
                             {"spec": {_P: preset}, "dTs": s.dT_fig5, "label": preset}))
    if "fig6" in want:
        jobs.append(_Job("fig6", "fig6", "_fig6_job", {"dTs": s.dT_fig6}))
    if "fig7" in want:
        jobs.append(_Job("fig7", "fig7", "_fig7_job",
                         {"n_lambda": s.n_lambda_fig7, "flutter_kw": fk}))
    if "fig9" in want:
        jobs.append(_Job("fig9", "fig9", "_fig9_job",
                         {"n_lambda": s.n_lambda_fig9, "flutter_kw": fk}))
    for stage, table, grid_of in (("fig10", _FIG10, lambda k: s.dT_plate if k == "fig10_plate"
                                   else s.dT_boundary),
                                  ("fig11", _FIG11, lambda k: s.dT_boundary)):
        if stage in want:
            for name, (spec, label) in table.items():
                dts = grid_of(name)
                jobs.append(_Job(name, stage, "_boundary_job",
                                 {"spec": spec, "dTs": dts, "label": label, "flutter_kw": fk},
                                 units=len(dts)))
                jobs += _map_jobs(s, stage, name, spec, label)
    if "timemap" in want:
        jobs += _timemap_jobs(s)
    if "shell563" in want:
        fk563 = {k: v for k, v in fk.items() if k != "criterion"}
        jobs.append(_Job("shell563", "shell563", "_shell563_job",
                         {"meshes": s.shell563_meshes, "min_meshes": s.shell563_min_meshes,
                          "rel_change": s.shell563_rel_change,
                          "bilinear_meshes": s.shell563_bilinear_meshes,
                          "flutter_kw": fk563}, units=4))
    return jobs


def _map_jobs(s: ReproduceSettings, stage: str, series: str, spec: dict, label: str
              ) -> list[_Job]:
    """One job per temperature of each map of ``series`` (issue 20; Figs. 10-11).

    A mesh without temperatures at this level gets a placeholder job (``func`` empty,
    never run, no progress units) so that its map is reported as not computed.
    """
    out = []
    for mesh in s.map_meshes:
        dts = mesh.dT_plate if series == "fig10_plate" else mesh.dT
        over = [list(o) for o in mesh.overrides]
        meta = {"series": series, "mesh": mesh.key, "label": label, "title": mesh.title,
                "spec": spec, "overrides": over}
        if not dts:
            out.append(_Job(map_key(series, mesh.key), stage, "", {}, 0, meta))
        for t in dts:
            out.append(_Job(part_name(series, mesh.key, t), stage, "map_point",
                            {"spec": spec, "overrides": over, "dT": float(t),
                             "lam_max": s.map_lam_max, "n_modes": s.n_modes, "tol": s.tol,
                             "dlam_max": s.map_dlam_max, "cache": s.map_cache},
                            units=part_units(mesh.overrides), meta={**meta, "dT": float(t)}))
    return out


def _timemap_jobs(s: ReproduceSettings) -> list[_Job]:
    """One job per series of Figs. 10-11 and time-map mesh (issue 31): the ROM is built
    once over the temperatures of the series, so the temperatures are not split."""
    out = []
    for mesh in s.timemap_meshes:
        for name, (spec, label) in {**_FIG10, **_FIG11}.items():
            dts = mesh.dT_plate if name == "fig10_plate" else mesh.dT
            if not dts:
                continue
            out.append(_Job(timemap_key(name, mesh.key), "timemap", "time_map_job",
                            {"spec": spec, "overrides": [list(o) for o in mesh.overrides],
                             "dTs": list(dts), "lams": list(s.timemap_lam),
                             "t_end": s.timemap_t_end, "n_modes": s.timemap_modes,
                             "label": label, "series": name, "mesh": mesh.key,
                             "title": mesh.title},
                            units=len(dts) * part_units(mesh.overrides)))
    return out


def _static_job(spec, dTs, label):
    return static_series(spec, dTs, label, spec).to_dict()


def _boundary_job(spec, dTs, label, flutter_kw):
    return boundary_series(spec, dTs, label=label, spec=spec, **flutter_kw).to_dict()


def _paper_buckling():
    from solver.buckling import buckling_temperature
    from solver.model import build_model

    out = {}
    for key, preset in (("plate", "paper-plate"), ("smahc_plate", "paper-smahc-plate")):
        r = buckling_temperature(build_model(preset))
        out[key] = {"preset": preset, "dT_cr": r.dT_cr if r.converged else float("nan"),
                    "converged": r.converged, "message": r.message}
    return out


def _fig6_job(dTs):
    out = {}
    for key, preset in (("plate", "paper-smahc-plate"), ("shell1", "paper-smahc-shell-1"),
                        ("shell3", "paper-smahc-shell-3")):
        ser = static_series({_P: preset}, dTs, preset, {_P: preset}).to_dict()
        if key != "plate":
            x = crossing(ser["dT"], ser["w_center_over_h"])
            if np.isfinite(x):
                d = np.asarray(ser["dT"])
                lo = float(d[d <= x].max())
                hi = float(d[d >= x].min())
                x = refine_crossing({_P: preset}, lo, hi) if hi > lo else x
            ser["crossover_dT"] = x
        out[key] = ser
    return out


def _fig7_job(n_lambda, flutter_kw, dT=20.0):
    from solver.model import build_model

    spec = {_P: "paper-shell-1"}
    model = build_model(make_config(spec))
    st = _static_at(model, dT)
    from solver.flutter import flutter_boundary

    r = flutter_boundary(model, dT, W0=st.W, **flutter_kw) if st.converged else None
    top = r.lambda_cr if r is not None and np.isfinite(r.lambda_cr) else 500.0
    top = 10.0 * math.floor(0.95 * top / 10.0)
    lams = np.linspace(0.0, top, n_lambda)
    out = centreline_deflections(model, dT, lams)
    out["lambda_cr_at_dT"] = r.lambda_cr if r is not None else float("nan")
    out["config"] = spec
    return out


def _fig9_job(n_lambda, flutter_kw):
    kw = {k: v for k, v in flutter_kw.items() if k != "n_modes"}
    out = coalescence_curve({_P: "paper-shell-1"}, 0.0, n_modes=flutter_kw["n_modes"],
                            n_lambda=n_lambda, flutter_kw=kw)
    out["config"] = {_P: "paper-shell-1"}
    return out


def _shell563_job(meshes, min_meshes, rel_change, bilinear_meshes, flutter_kw):
    return membrane_locking_study({_P: "paper-shell-1"}, 0.0, meshes=meshes,
                                  min_meshes=min_meshes, rel_change=rel_change,
                                  bilinear_meshes=bilinear_meshes, flutter_kw=flutter_kw)


def _rom_family_job(**kw):
    from solver.rom.family import family_job

    return family_job(**kw)


def _full_order_job(**kw):
    from smahc.reproduce.fullorder import run_case

    return run_case(**kw)


class _Terminated(BaseException):
    """Raised in a pool worker by SIGTERM while it runs a job (the pool is being stopped)."""


_IN_JOB = [False]  # whether this worker process is inside a job (SIGTERM handler)


def _run_job(job: _Job) -> tuple[str, Any, float]:
    """Run one job (top level: picklable for the process pool)."""
    from solver.io import to_jsonable

    t0 = time.perf_counter()
    fn = globals()[job.func]
    _IN_JOB[0] = True
    try:
        out = to_jsonable(fn(**job.kwargs))
    except _Terminated:  # the `finally` clauses (temporary files) have run: leave now
        os._exit(143)
    except Exception as exc:  # reported in the rows, never as a number
        import traceback

        out = {"error": f"{type(exc).__name__}: {exc}",
               "traceback": traceback.format_exc(limit=6)}
    finally:
        _IN_JOB[0] = False
    return job.name, out, time.perf_counter() - t0


def _on_sigterm(signum, frame):
    if _IN_JOB[0]:
        raise _Terminated
    os._exit(143)


def _worker_init():
    """Pool worker setup: one BLAS thread; Ctrl-C (SIGINT to the terminal's process group)
    is the parent's to handle (it stops the pool, :func:`_stop_pool`; the workers are
    spawned ignoring SIGINT, :func:`smahc.processes.children_ignore_sigint`, and
    ignore it here too); SIGTERM ends the worker at once, after the cleanup of an atomic
    write in progress."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_sigterm)
    limit_blas_threads(1)


def _stop_pool(pool, grace: float = 1.0) -> None:
    """Stop a process pool now: pending jobs cancelled, running workers sent SIGTERM, and
    SIGKILL after ``grace`` seconds (a worker inside a long compiled call)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + grace
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
    for p in procs:
        if p.is_alive():
            p.kill()
            p.join(1.0)


def run_reproduction(settings: ReproduceSettings, only: Sequence[str] | None = None, *,
                     progress: Callable[[int, str], None] | None = None) -> ReproduceResult:
    """Run the selected stages and evaluate every target row.

    Parameters
    ----------
    settings : ReproduceSettings
    only : sequence of str, optional
        Stages to run (:data:`STAGES`, ``fig8`` = ``fig7``); default all (at level
        ``quick``, all but ``romfamily``: the certified-ROM family of issue 21 runs at
        level ``full`` or when named).
    progress : callable, optional
        ``progress(units_done, job_name)`` after each job; the total is
        ``sum(job.units for job in plan_jobs(...))``.

    Returns
    -------
    ReproduceResult

    Notes
    -----
    With ``settings.jobs <= 1`` the jobs run in this process, whose BLAS threads are capped
    at 1 (:func:`limit_blas_threads`); otherwise in a ``spawn`` process pool (the caller's
    main module must be import-safe: ``if __name__ == "__main__":``). A job that raises
    is recorded in ``errors`` and its rows are ``"error"``; the other jobs complete.

    The per-temperature jobs of the stability maps of Figs. 10-11 are merged into one series
    per map (:func:`smahc.reproduce.maps.merge_maps`: ``map_<series>_<mesh>``, timings
    summed); a temperature whose job raised is an ``"error"`` temperature of its map (listed
    in ``errors``), which does not make the rows of its stage ``"error"``.
    """
    stages = normalise_stages(only)
    planned = plan_jobs(settings, stages)
    jobs = [j for j in planned if j.func]  # without the placeholders of maps not computed
    data: dict[str, Any] = {}
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    units = {j.name: j.units for j in jobs}
    if settings.jobs <= 1 or len(jobs) <= 1:
        limit_blas_threads(1)
        for job in jobs:
            name, out, dt = _run_job(job)
            data[name], timings[name] = out, dt
            if progress is not None:
                progress(units[name], name)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # heaviest first keeps the pool busy to the end
        order = sorted(jobs, key=lambda j: -j.units)
        from smahc.processes import children_ignore_sigint

        ctx = mp.get_context("spawn")
        pool = ProcessPoolExecutor(max_workers=settings.jobs, mp_context=ctx,
                                   initializer=_worker_init)
        try:
            with children_ignore_sigint():  # the workers are spawned by the submits
                futs = [pool.submit(_run_job, j) for j in order]
            for fut in as_completed(futs):
                name, out, dt = fut.result()
                data[name], timings[name] = out, dt
                if progress is not None:
                    progress(units[name], name)
        except BaseException:  # Ctrl-C, a broken pool: stop now, not after the queue
            _stop_pool(pool)
            raise
        pool.shutdown()
    timings["total"] = time.perf_counter() - t0
    stage_of = {j.name: j.stage for j in jobs}
    errors = {k: v for k, v in data.items() if isinstance(v, dict) and "error" in v}
    good = {k: v for k, v in data.items() if k not in errors}
    # a map temperature that raised is an "error" temperature of its map, not of the rows
    failed = {stage_of[k]: f"{k}: {v['error']}" for k, v in errors.items()
              if not k.startswith("map/")}
    parts = [dict(j.meta, name=j.name) for j in planned if j.meta is not None]
    if parts:
        maps = merge_maps(parts, good, errors)
        for p in (p for p in parts if "dT" in p):
            good.pop(p["name"], None)
            mk = map_key(p["series"], p["mesh"])
            timings[mk] = timings.get(mk, 0.0) + timings.pop(p["name"], 0.0)
        good.update(maps)
    rows = evaluate_rows(good, stages, failed)
    return ReproduceResult(settings, stages, good, tuple(rows), timings, errors)
