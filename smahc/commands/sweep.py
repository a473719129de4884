"""Sweep command: ``smahc sweep``.

``smahc sweep CONFIG --param KEY=V1,V2,... [--param ...] --dT SPEC --out FILE
[--scheduler ADDRESS | --serial] [--workers N] [--criterion damped|coalescence]
[--n-modes N] [--tol T] [--lam-step S] [--lam-max L] [--no-resume] [--json]``
    Flutter boundaries and static states over the Cartesian product of the parameters
    (dotted configuration keys; values typed by the key) times the temperature rises
    ``SPEC`` (``0:150:10``, ``0,20,40``). Every combination is validated before any work.
    Runs on a dask.distributed LocalCluster (``--workers`` processes, one thread each) by
    default, on an existing scheduler with ``--scheduler tcp://HOST:PORT``, or in this
    process with ``--serial`` (``--scheduler serial``). Each finished task is journaled in
    ``FILE.parts/``; a rerun computes only the missing ones (``--no-resume`` recomputes all).
    ``FILE`` (``.nc`` netCDF via h5netcdf, or ``.csv`` tidy) is written atomically at the end.
    See :mod:`smahc.sweep`.
"""

from __future__ import annotations

from smahc.commands import (
    add_command,
    add_config_argument,
    config_from_args,
    int_at_least,
    positive_float,
    temperature_spec_arg,
)

__all__ = ["register"]








def _sweep(args) -> dict:
    from smahc.sweep import check_output_path, parts_dir, plan_sweep, run_sweep
    from solver.errors import SmahcInputError

    scheduler = "serial" if args.serial else (args.scheduler or "local")
    if args.serial and args.scheduler not in (None, "serial"):
        raise SmahcInputError("--serial", "conflicts with --scheduler " + repr(args.scheduler))
    check_output_path(args.out)
    if scheduler != "serial":
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise SmahcInputError("--scheduler", "dask.distributed is not installed: "
                                  "install smahc[sweep] or use --serial") from None
    plan = plan_sweep(config_from_args(args), args.param or [], args.dT,
                      criterion=args.criterion, n_modes=args.n_modes, tol=args.tol,
                      lam_step=args.lam_step, lam_max=args.lam_max)
    res = run_sweep(plan, args.out, scheduler=scheduler, workers=args.workers,
                    resume=not args.no_resume)
    status = res.array("status").ravel().tolist()
    counts: dict[str, int] = {}
    for s in status:
        counts[s] = counts.get(s, 0) + 1
    return {"out": res.out, "parts": str(parts_dir(args.out)), "scheduler": scheduler,
            "n_tasks": len(plan.tasks), "computed": res.computed, "resumed": res.resumed,
            "parameters": {p.key: list(p.values) for p in plan.params}, "dT": list(plan.dT),
            "shape": list(plan.shape), "criterion": plan.flutter["criterion"],
            "status_counts": counts, "log": list(res.log)}


def _human(r: dict) -> str:
    lines = [f"sweep written to {r['out']} ({r['n_tasks']} task(s): {r['computed']} computed, "
             f"{r['resumed']} resumed; scheduler {r['scheduler']})",
             "parameters: " + "; ".join(f"{k} = {v}" for k, v in r["parameters"].items()),
             f"dT: {r['dT']}",
             "status: " + ", ".join(f"{k} {v}" for k, v in sorted(r["status_counts"].items()))]
    return "\n".join(lines)


def register(subparsers) -> None:
    p = add_command(subparsers, "sweep", func=_sweep, human=_human,
                    help="flutter boundaries over a parameter grid (dask.distributed)")
    add_config_argument(p)
    p.add_argument("--param", action="append", metavar="KEY=V1,V2,...",
                   help="swept dotted config key and its values (repeatable)")
    p.add_argument("--dT", type=temperature_spec_arg("--dT"), required=True,
                   help="temperature rises: '0:150:10', '0,20,40' or '40'")
    p.add_argument("--out", required=True, help="result file: .nc (netCDF) or .csv")
    p.add_argument("--scheduler", default=None,
                   help="dask scheduler address (default: a LocalCluster; 'serial': in process)")
    p.add_argument("--serial", action="store_true", help="run in this process (no dask)")
    p.add_argument("--workers", type=int_at_least(1), default=2,
                   help="LocalCluster worker processes (default 2)")
    p.add_argument("--criterion", choices=("damped", "coalescence"), default="damped",
                   help="criterion of lambda_cr and of each point's status (both "
                   "boundaries kept by name: lambda_cr_coalescence, lambda_cr_damped)")
    p.add_argument("--n-modes", dest="n_modes", type=int_at_least(2), default=4,
                   help="lowest eigenvalues the criteria look at (default 4)")
    p.add_argument("--tol", type=positive_float, default=0.1, help="tolerance in lambda")
    p.add_argument("--lam-step", dest="lam_step", type=positive_float, default=50.0)
    p.add_argument("--lam-max", dest="lam_max", type=positive_float, default=3000.0)
    p.add_argument("--no-resume", dest="no_resume", action="store_true",
                   help="ignore the journal and recompute every task")
