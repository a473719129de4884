"""Parameter sweeps of flutter boundaries and static states, on dask.distributed.

A sweep is the Cartesian product of dotted configuration parameters
(``sma.volume_fraction``, ``sma.prestrain``, ``panel.H_over_h``, ``panel.boundary``, ...)
times a list of temperature rises. For every parameter combination one **task** computes
the whole boundary over ``dT`` with :func:`solver.series.boundary_series`: the static
state at ``lambda = 0`` is continued in ``dT`` from one temperature to the next, which
keeps the postbuckled branch of a flat panel and makes each point cheap (one short
continuation instead of a path from ``dT = 0``). Independent points would each redo that
path and could land on a different branch, so the unit of work is the combination, not
the point: its results depend only on the task definition, whatever the scheduler.

Execution
---------
``scheduler="serial"``
    In this process, one task after the other (reference; no dask needed).
``scheduler="local"`` (default)
    A ``distributed.LocalCluster`` of ``workers`` processes with one thread each (the
    nanny sets ``OPENBLAS_NUM_THREADS=1``; the task also caps BLAS threads).
``scheduler="tcp://HOST:PORT"``
    An existing scheduler (``dask scheduler`` / ``dask worker``, or a LocalCluster's
    ``scheduler_address``); its workers must be able to import ``smahc``.

Journal and resume
------------------
Each finished task is written at once, atomically, to ``FILE.parts/<key>.json`` with
``key = sha256(config_hash + task definition)`` (the definition: the parameter values, the
``dT`` list, the flutter options and :data:`SWEEP_FORMAT`). Each part carries the sha256
of its own canonical JSON (:func:`part_checksum`). A rerun loads every part whose checksum,
key, definition and result types check, and computes only the missing tasks; a part that
fails any check (a digit changed, truncated, wrong types) is recomputed, with one line in
the log and on stderr. The result records both counts (``computed_tasks``,
``resumed_tasks``). The final ``FILE`` is written atomically
at the end: netCDF (``.nc``, engine ``h5netcdf``, needs ``h5py``) or a tidy CSV (``.csv``).

Results
-------
Variables over (one dimension per parameter, in the given order, then ``dT``):
``lambda_cr`` (the first instability under the sweep's ``criterion``, as in every
command: docs/stability.md), ``lambda_cr_coalescence``, ``lambda_cr_damped`` (both
criteria by name), ``lambda_div``, ``omega_cr`` (the coalescence pair's frequency),
``wmax_over_h`` (signed static deflection at ``lambda = 0``), ``lambda_static_limit``,
``lambda_fold`` (first fold of the aerostatic branch), ``status`` (string:
:class:`solver.flutter.FlutterResult` statuses) and ``intervals`` (string: the JSON list of
every unstable interval found at the point, ``{"kind", "criterion", "start", "end", "pair",
...}``, :mod:`solver.flutter.stability`). NaN wherever a point has no such value; ``status`` says
why.

Only this module imports dask, and only inside the functions that need it.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from solver.errors import ConfigError, SmahcInputError, real_number

__all__ = [
    "SWEEP_FORMAT",
    "VARIABLES",
    "SweepParameter",
    "SweepTask",
    "SweepPlan",
    "SweepResult",
    "parse_param",
    "plan_sweep",
    "run_task",
    "run_sweep",
    "parts_dir",
    "part_checksum",
    "write_result",
    "read_result",
    "check_output_path",
]

#: Version of the task definition and part-file layout (enters every task key).
SWEEP_FORMAT = 4
#: Numeric result variables (each with dims ``(*parameters, "dT")``).
VARIABLES = ("lambda_cr", "lambda_cr_coalescence", "lambda_cr_damped", "lambda_div",
             "omega_cr", "wmax_over_h", "lambda_static_limit", "lambda_fold")
_PART_RE = re.compile(r"^[0-9a-f]{64}\.json$")
_FLUTTER_DEFAULTS = {"criterion": "damped", "n_modes": 4, "lam_step": 50.0, "lam_max": 3000.0,
                     "tol": 0.1}


# ======================================================================================
# Parameters and plan
# ======================================================================================
@dataclass(frozen=True)
class SweepParameter:
    """One swept configuration key.

    Attributes
    ----------
    key : str
        Dotted configuration key (``"sma.prestrain"``).
    values : tuple
        Values in sweep order (float, int or str, by the key's type).
    """

    key: str
    values: tuple


@dataclass(frozen=True)
class SweepTask:
    """One parameter combination: the whole boundary over ``dT``.

    Attributes
    ----------
    index : tuple of int
        Position of the combination in the parameter grid.
    overrides : dict
        ``{key: value}`` applied to the base configuration.
    config : PanelConfig
        The validated configuration of the combination.
    dT : tuple of float
        Temperature rises (C), in continuation order.
    flutter : dict
        ``criterion, n_modes, lam_step, lam_max, tol`` for the boundary.
    key : str
        sha256 (hex) of ``config_hash`` and the definition (the journal's file name).
    """

    index: tuple
    overrides: dict
    config: Any
    dT: tuple
    flutter: dict
    key: str

    def definition(self) -> dict:
        """The JSON-able task definition that the key hashes (with the config hash)."""
        return {"format": SWEEP_FORMAT, "config_hash": self.config.config_hash(),
                "overrides": self.overrides, "dT": list(self.dT), "flutter": self.flutter}


@dataclass(frozen=True)
class SweepPlan:
    """A validated sweep: base configuration, parameters, ``dT`` grid and the tasks.

    Attributes
    ----------
    base : PanelConfig
    params : tuple of SweepParameter
    dT : tuple of float
    flutter : dict
    tasks : tuple of SweepTask
        Row-major over the parameters (the last one varies fastest).
    """

    base: Any
    params: tuple
    dT: tuple
    flutter: dict
    tasks: tuple

    @property
    def shape(self) -> tuple:
        """``(*len(values) per parameter, len(dT))``."""
        return tuple(len(p.values) for p in self.params) + (len(self.dT),)


@dataclass(frozen=True)
class SweepResult:
    """Outcome of :func:`run_sweep`.

    Attributes
    ----------
    plan : SweepPlan
    results : tuple of dict
        Per task (plan order): lists over ``dT`` of every variable and ``status``, plus
        ``seconds`` and ``log``.
    computed : int
        Tasks computed in this run.
    resumed : int
        Tasks loaded from the journal.
    scheduler : str
    out : str or None
        The file written.
    log : tuple of str
    """

    plan: SweepPlan
    results: tuple
    computed: int
    resumed: int
    scheduler: str
    out: str | None = None
    log: tuple = field(default=())

    def array(self, name: str) -> np.ndarray:
        """Variable ``name`` on the grid, shape :attr:`SweepPlan.shape` (NaN for missing)."""
        shape = self.plan.shape
        if name == "status":
            return np.array([r["status"] for r in self.results], dtype=str).reshape(shape)
        if name == "intervals":  # JSON text per point
            return np.array([[json.dumps(v) for v in r.get("intervals") or [[]] * len(r["status"])]
                             for r in self.results], dtype=str).reshape(shape)
        vals = [[np.nan if v is None else float(v) for v in r[name]] for r in self.results]
        return np.asarray(vals, dtype=float).reshape(shape)

    def attrs(self) -> dict:
        """Metadata (netCDF attributes): counts, options, hashes, version."""
        from solver import __version__

        p = self.plan
        return {"config_name": p.base.name, "config_hash": p.base.config_hash(),
                "parameters": json.dumps([q.key for q in p.params]),
                "criterion": p.flutter["criterion"], "n_modes": int(p.flutter["n_modes"]),
                "lam_step": float(p.flutter["lam_step"]), "lam_max": float(p.flutter["lam_max"]),
                "tol": float(p.flutter["tol"]), "n_tasks": len(p.tasks),
                "computed_tasks": int(self.computed), "resumed_tasks": int(self.resumed),
                "scheduler": self.scheduler, "sweep_format": SWEEP_FORMAT,
                "smahc_version": __version__,
                "description": "smahc sweep: flutter boundaries (lambda_cr under the "
                               "criterion; lambda_cr_coalescence, lambda_cr_damped) and "
                               "static w_max/h at lambda = 0; dT in C above T_ref"}

    def to_dataset(self):
        """The result as an ``xarray.Dataset`` (imports xarray)."""
        import xarray as xr

        p = self.plan
        dims = tuple(q.key for q in p.params) + ("dT",)
        coords = {q.key: _coord(q.values) for q in p.params}
        coords["dT"] = np.asarray(p.dT, dtype=float)
        data = {v: (dims, self.array(v)) for v in VARIABLES}
        data["status"] = (dims, self.array("status"))
        data["intervals"] = (dims, self.array("intervals"))
        ds = xr.Dataset(data, coords=coords, attrs=self.attrs())
        names = {"lambda_cr": f"first instability under the {p.flutter['criterion']} "
                              "criterion, lambda = 2 q a^3 / (beta D110)",
                 "lambda_cr_coalescence": "coalescence flutter boundary (paper's lambda_cr)",
                 "lambda_cr_damped": "damped flutter boundary (Re Omega > 0)",
                 "wmax_over_h": "signed largest |w|/h of the static state at lambda = 0",
                 "lambda_static_limit": "end of the aerostatic branch below any boundary",
                 "lambda_fold": "first fold of the aerostatic branch (snap-through)",
                 "intervals": "JSON list of the unstable intervals of lambda at the point"}
        for k, v in names.items():
            ds[k].attrs["long_name"] = v
        ds["dT"].attrs["units"] = "degC (rise above T_ref)"
        return ds

    def rows(self) -> list[dict]:
        """Tidy rows: one per (combination, dT) with the parameter values as columns."""
        out = []
        for task, res in zip(self.plan.tasks, self.results, strict=True):
            for j, t in enumerate(self.plan.dT):
                row = dict(task.overrides)
                row["dT"] = t
                for v in VARIABLES:
                    row[v] = res[v][j]
                row["status"] = res["status"][j]
                row["intervals"] = json.dumps((res.get("intervals") or [[]] * (j + 1))[j])
                out.append(row)
        return out


def _coord(values: Sequence) -> np.ndarray:
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        if all(isinstance(v, int) for v in values):
            return np.asarray(values, dtype=np.int64)
        return np.asarray(values, dtype=float)
    return np.asarray([str(v) for v in values], dtype=str)


def _lookup(d: Mapping, key: str):
    node: Any = d
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None, False
        node = node[part]
    return node, True


def _reference_types() -> list[dict]:
    from solver.config import load_config

    return [load_config("paper-smahc-plate").to_dict()]


def _coerce(key: str, token: str, example: Any) -> Any:
    tok = token.strip()
    field_ = f"--param {key}"
    if isinstance(example, bool):
        raise SmahcInputError(field_, "boolean keys cannot be swept")
    if isinstance(example, int):
        try:
            return int(tok)
        except ValueError:
            raise SmahcInputError(field_, f"value {tok!r} is not an integer") from None
    if isinstance(example, float):
        try:
            v = float(tok)
        except ValueError:
            raise SmahcInputError(field_, f"value {tok!r} is not a number") from None
        if not math.isfinite(v):
            raise SmahcInputError(field_, f"value {tok!r} is not finite")
        return v
    if isinstance(example, str):
        return tok
    if isinstance(example, list | tuple | Mapping):
        raise SmahcInputError(field_, f"{type(example).__name__}-valued keys cannot be swept")
    for conv in (int, float):  # unknown key: guess (the config validates it)
        try:
            v = conv(tok)
        except ValueError:
            continue
        if isinstance(v, float) and not math.isfinite(v):
            raise SmahcInputError(field_, f"value {tok!r} is not finite")
        return v
    return tok


def parse_param(text: str, base) -> SweepParameter:
    """Parse ``KEY=V1,V2,...`` with values typed by the key's type in `base`.

    The type comes from the key's current value in `base` (``float``, ``int`` or ``str``);
    a key the base does not have (``sma.*`` on a composite) takes the type it has in the
    ``paper-smahc-plate`` preset, else int / float / str by the text.

    Parameters
    ----------
    text : str
    base : PanelConfig

    Returns
    -------
    SweepParameter

    Raises
    ------
    SmahcInputError
        Missing ``=``, empty key or values, duplicate values, untyped values.
    """
    if not isinstance(text, str) or "=" not in text:
        raise SmahcInputError("--param", f"expected KEY=V1,V2,... (got {text!r})")
    key, _, vals = text.partition("=")
    key = key.strip()
    if not key or any(not p for p in key.split(".")):
        raise SmahcInputError("--param",
                              f"expected a dotted key like 'sma.prestrain' (got {key!r})")
    toks = vals.split(",")
    if not vals.strip() or any(not t.strip() for t in toks):
        raise SmahcInputError(f"--param {key}", f"empty value in {vals!r}")
    example, found = _lookup(base.to_dict(), key)
    if not found:
        for ref in _reference_types():
            example, found = _lookup(ref, key)
            if found:
                break
    values = tuple(_coerce(key, t, example if found else None) for t in toks)
    if len(set(map(repr, values))) != len(values):
        raise SmahcInputError(f"--param {key}", f"duplicate values in {vals!r}")
    return SweepParameter(key, values)


def _task_key(definition: Mapping) -> str:
    payload = json.dumps(definition, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()


def plan_sweep(config, params: Sequence, dT: Sequence[float], **flutter) -> SweepPlan:
    """Validate every combination and build the tasks.

    Parameters
    ----------
    config : PanelConfig, preset name, TOML path or mapping
    params : sequence of str or SweepParameter
        ``"KEY=V1,V2"`` strings (:func:`parse_param`) or parameters.
    dT : sequence of float
        Temperature rises (C).
    **flutter
        ``criterion`` (default ``"damped"``: the robust criterion for automatic use,
        formulation sec. 6), ``n_modes`` (4), ``lam_step`` (50), ``lam_max`` (3000),
        ``tol`` (0.1).

    Returns
    -------
    SweepPlan

    Raises
    ------
    ConfigError
        A combination is invalid (the message names the key), before any work.
    SmahcInputError
        Bad parameter syntax, duplicate keys, empty or non-finite ``dT``, bad options.
    """
    from solver.config import load_config, with_overrides

    base = load_config(config)
    ps = [p if isinstance(p, SweepParameter) else parse_param(p, base) for p in params]
    keys = [p.key for p in ps]
    if len(set(keys)) != len(keys):
        raise SmahcInputError("--param", f"a key is given twice ({', '.join(keys)})")
    if "dT" in keys:
        raise SmahcInputError("--param", "'dT' is the temperature axis: use --dT")
    if isinstance(dT, str | bytes) or not isinstance(dT, Sequence | np.ndarray):
        raise SmahcInputError("--dT", f"expected a sequence of temperatures (got {dT!r})")
    dTs = tuple(real_number("--dT", t) for t in dT)
    if not dTs:
        raise SmahcInputError("--dT", "needs at least one finite temperature")
    opts = dict(_FLUTTER_DEFAULTS)
    for k, v in flutter.items():
        if k not in opts:
            raise SmahcInputError(k, f"unknown flutter option (known: {', '.join(opts)})")
        if v is not None:
            opts[k] = v
    if opts["criterion"] not in ("coalescence", "damped"):
        raise SmahcInputError("--criterion", f"must be 'coalescence' or 'damped' (got "
                              f"{opts['criterion']!r})")
    nm = opts["n_modes"]
    if isinstance(nm, bool) or not isinstance(nm, int | np.integer):
        raise SmahcInputError("--n-modes", f"must be an integer (got {nm!r})")
    opts["n_modes"] = int(nm)
    for k in ("lam_step", "lam_max", "tol"):
        opts[k] = real_number(f"--{k.replace('_', '-')}", opts[k], positive=True)
    if opts["n_modes"] < 2:
        raise SmahcInputError("--n-modes", f"must be >= 2 (got {opts['n_modes']})")
    tasks = []
    for index in itertools.product(*(range(len(p.values)) for p in ps)):
        over = {p.key: p.values[i] for p, i in zip(ps, index, strict=True)}
        try:
            cfg = with_overrides(base, over) if over else base
        except ConfigError as exc:
            combo = ", ".join(f"{k}={v!r}" for k, v in over.items())
            raise ConfigError(exc.key, f"{exc.reason} (in combination {combo})") from None
        t = SweepTask(tuple(index), over, cfg, dTs, dict(opts), "")
        tasks.append(SweepTask(t.index, over, cfg, dTs, dict(opts), _task_key(t.definition())))
    return SweepPlan(base, tuple(ps), dTs, opts, tuple(tasks))


# ======================================================================================
# Tasks and journal
# ======================================================================================
def run_task(task: SweepTask) -> dict:
    """Compute one task (runs on a worker): the boundary series over ``dT``.

    Returns
    -------
    dict
        JSON-able: ``key``, one list over ``dT`` per variable of :data:`VARIABLES` (None for
        NaN), ``status``, ``pair``, ``intervals`` (per ``dT`` a list of interval dicts),
        ``seconds``, ``pid``, ``log``.
    """
    from solver.flutter_kernels import limit_blas_threads
    from solver.io import to_jsonable
    from solver.series import boundary_series

    limit_blas_threads(1)
    t0 = time.perf_counter()
    s = boundary_series(task.config, task.dT, label=task.config.name, **task.flutter)
    out = {v: _series_variable(s, v) for v in VARIABLES}
    out.update(key=task.key, status=list(s.status), pair=[list(p) if p else None for p in s.pair],
               intervals=[list(v) for v in s.intervals] or [[] for _ in s.status],
               seconds=time.perf_counter() - t0, pid=os.getpid(), log=list(s.log))
    return to_jsonable(out)


def _series_variable(s, v: str):
    """Variable ``v`` of a :class:`solver.series.BoundarySeries`: ``lambda_cr`` is its
    boundary under its criterion, ``lambda_cr_coalescence`` its field ``lambda_cr``."""
    if v == "lambda_cr":
        return s.boundary()
    if v == "lambda_cr_coalescence":
        return s.lambda_cr
    return getattr(s, v)


def parts_dir(out: str | Path) -> Path:
    """The journal directory of output ``out``: ``out.parts`` beside it."""
    out = Path(out)
    return out.with_name(out.name + ".parts")


def part_checksum(doc: Mapping) -> str:
    """sha256 (hex) of a journal part's canonical JSON (sorted keys, no spaces), without
    its ``checksum`` field."""
    body = {k: v for k, v in doc.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _write_part(parts: Path, task: SweepTask, result: dict) -> Path:
    from solver.io import dumps_json, to_jsonable, write_atomic

    doc = to_jsonable({"format": SWEEP_FORMAT, "key": task.key, "task": task.definition(),
                       "result": result})
    doc["checksum"] = part_checksum(doc)
    return write_atomic(parts / f"{task.key}.json", dumps_json(doc) + "\n")


def _is_num(v) -> bool:
    return v is None or (isinstance(v, int | float) and not isinstance(v, bool)
                         and math.isfinite(v))


def _result_problem(res: Any, n: int) -> str | None:
    """Why a part's ``result`` is not what :func:`run_task` returns for ``n`` temperatures
    (None if it is): the types and lengths of every field the sweep reads."""
    if not isinstance(res, dict):
        return "result is not an object"
    for v in VARIABLES:
        col = res.get(v)
        if not isinstance(col, list) or len(col) != n:
            return f"{v}: not a list of {n} values"
        if not all(_is_num(x) for x in col):
            return f"{v}: a value is not a finite number or null"
    st = res.get("status")
    if not isinstance(st, list) or len(st) != n or not all(isinstance(x, str) for x in st):
        return f"status: not a list of {n} strings"
    iv = res.get("intervals")
    if iv is not None and (not isinstance(iv, list) or len(iv) != n
                           or not all(isinstance(x, list) and all(isinstance(d, dict) for d in x)
                                      for x in iv)):
        return f"intervals: not a list of {n} lists of objects"
    pair = res.get("pair")
    if pair is not None and (not isinstance(pair, list) or len(pair) != n):
        return f"pair: not a list of {n} entries"
    if not isinstance(res.get("log", []), list):
        return "log: not a list"
    return None


def _part_problem(doc: Any, key: str, task: SweepTask, n: int) -> str | None:
    """Why a parsed part cannot be resumed (None if it can): layout, checksum, key, task
    definition, result types."""
    if not isinstance(doc, dict):
        return "not a JSON object"
    if doc.get("format") != SWEEP_FORMAT:
        return f"format {doc.get('format')!r} is not {SWEEP_FORMAT}"
    if doc.get("key") != key:
        return "key does not match the file name"
    want = json.dumps(json.loads(json.dumps(task.definition())), sort_keys=True)
    if json.dumps(doc.get("task"), sort_keys=True) != want:
        return "it does not match its task definition"
    if not isinstance(doc.get("checksum"), str):
        return "no checksum"
    try:
        if doc["checksum"] != part_checksum(doc):
            return "checksum mismatch (corrupt or edited)"
    except (TypeError, ValueError) as exc:
        return f"not canonical JSON ({exc})"
    return _result_problem(doc.get("result"), n)


def _load_parts(parts: Path, plan: SweepPlan, log: list[str]) -> dict[str, dict]:
    """The resumable parts of ``parts`` by task key; every part of this plan that is
    refused adds one line to `log` (its task is then recomputed)."""
    found: dict[str, dict] = {}
    if not parts.is_dir():
        return found
    wanted = {t.key: t for t in plan.tasks}
    for f in sorted(parts.iterdir()):
        if not _PART_RE.match(f.name):
            continue  # temporary files of an interrupted write, foreign files
        key = f.name[:-5]
        task = wanted.get(key)
        if task is None:
            continue  # another sweep's part (different parameters or options)
        try:
            doc = json.loads(f.read_bytes().decode("utf-8"))
        except (OSError, ValueError, RecursionError) as exc:
            log.append(f"recomputing task {key[:12]}: part {f.name} is unreadable ({exc})")
            continue
        why = _part_problem(doc, key, task, len(plan.dT))
        if why is not None:
            log.append(f"recomputing task {key[:12]}: part {f.name} refused ({why})")
            continue
        found[key] = doc["result"]
    return found


# ======================================================================================
# Running
# ======================================================================================
def _execute_serial(todo, on_done):
    for task in todo:
        on_done(task, run_task(task))


def _execute_dask(todo, on_done, scheduler: str, workers: int, log: list[str]):
    import logging
    import multiprocessing as mp

    from distributed import Client, LocalCluster, as_completed

    cluster = client = None
    keep = frozenset(p.pid for p in mp.active_children())  # not the cluster's to stop
    if scheduler == "local":
        try:
            cluster = LocalCluster(n_workers=0, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            _spawn_workers(cluster, workers)
            client = Client(cluster)
            client.wait_for_workers(workers, timeout=120)
        except BaseException:  # Ctrl-C while the cluster starts
            _stop_dask(client, cluster, [], local=True, keep=keep)
            raise
        log.append(f"LocalCluster: {workers} worker processes x 1 thread "
                   f"({cluster.scheduler_address})")
    else:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise SmahcInputError("--scheduler", f"cannot reach scheduler {scheduler!r}: {exc}"
                                  ) from None
        n = len(client.scheduler_info().get("workers", {}))
        if n == 0:
            try:
                client.wait_for_workers(1, timeout=60)
            except TimeoutError:
                client.close()
                raise SmahcInputError("--scheduler", f"scheduler {scheduler!r} has no workers "
                                      "(waited 60 s)") from None
            n = len(client.scheduler_info().get("workers", {}))
        log.append(f"scheduler {scheduler}: {n} worker(s)")
    futures: list = []
    try:
        by_key = {task.key: task for task in todo}
        futures = [client.submit(run_task, task, key=f"smahc-sweep-{task.key}", pure=False)
                   for task in todo]
        for fut in as_completed(futures):
            res = fut.result()
            on_done(by_key[res["key"]], res)
    except BaseException:  # Ctrl-C (or a failed task): stop now, not after the running tasks
        _stop_dask(client, cluster, futures, local=scheduler == "local", keep=keep)
        raise
    client.close()
    if cluster is not None:
        cluster.close()


def _spawn_workers(cluster, n: int, timeout: float = 30.0) -> None:
    """Start the LocalCluster's ``n`` worker processes ignoring SIGINT (Ctrl-C is this
    process's to handle, :mod:`smahc.processes`): the block lasts until the processes
    exist, not until they are ready."""
    import multiprocessing as mp

    from smahc.processes import children_ignore_sigint

    before = len(mp.active_children())
    with children_ignore_sigint():
        cluster.scale(n)
        deadline = time.monotonic() + timeout
        while len(mp.active_children()) < before + n and time.monotonic() < deadline:
            time.sleep(0.01)


def _stop_dask(client, cluster, futures, *, local: bool, keep: frozenset = frozenset()
               ) -> None:
    """Stop a sweep at once: its futures cancelled and the client closed; for a
    LocalCluster, its nannies told not to restart their workers, the worker processes
    (the children of this process not in ``keep``, the pids of those it had before the
    cluster; they compute :func:`run_task`, which writes nothing) killed, and the cluster
    closed. Finished tasks are already journaled (atomically, by this
    process): nothing is left half-written. A remote cluster's workers finish the task
    they run (dask cannot interrupt it) and take no other. The loggers of dask, tornado
    and asyncio are silenced: the shutdown's expected errors would print tracebacks."""
    import logging
    import multiprocessing as mp

    for name in [*logging.root.manager.loggerDict, "distributed", "tornado", "asyncio"]:
        if name.split(".")[0] in ("distributed", "tornado", "asyncio"):
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    if client is not None:
        for step in (lambda: client.cancel(futures, force=True),
                     lambda: client.close(timeout=1)):
            try:
                step()
            except Exception:  # already closing: the cluster goes anyway
                pass
    if not local:
        return
    from distributed.core import Status

    def ours():  # the cluster's worker processes: every child started since `keep`
        return [p for p in mp.active_children() if p.pid not in keep]

    try:  # a nanny restarts a worker that dies unless it is closing (distributed.nanny)
        for nanny in (getattr(cluster, "workers", None) or {}).values():
            if getattr(nanny, "status", None) not in (Status.closing, Status.closed):
                nanny.status = Status.closing_gracefully
    except Exception:  # another distributed: the second kill below still ends them
        pass
    for p in ours():
        p.kill()
    try:
        if cluster is not None:
            cluster.close(timeout=1)
    except Exception:  # a cluster interrupted while it started: it may not close cleanly
        pass
    for p in ours():  # a worker restarted meanwhile
        p.kill()
        p.join(1.0)
    if cluster is not None and getattr(cluster, "status", None) != Status.closed:
        cluster.shutdown_on_close = False  # its workers are gone: no 10 s close at exit


def run_sweep(plan: SweepPlan, out: str | Path | None = None, *, scheduler: str = "local",
              workers: int = 2, resume: bool = True, progress: bool = True,
              on_task: Callable[[SweepTask, dict], None] | None = None) -> SweepResult:
    """Run the missing tasks of a plan, journal each, and write the result.

    Parameters
    ----------
    plan : SweepPlan
    out : str or Path, optional
        ``.nc`` or ``.csv`` file; its journal is :func:`parts_dir` (``out.parts``). Without
        `out` nothing is written (and nothing resumed).
    scheduler : str
        ``"serial"``, ``"local"`` (LocalCluster) or a scheduler address.
    workers : int
        LocalCluster worker processes.
    resume : bool
        Load finished parts of the journal (False: recompute every task, overwrite parts).
    progress : bool
        tqdm bar on stderr (quiet when stderr is not a terminal).
    on_task : callable, optional
        Called as ``on_task(task, result)`` after each task is journaled.

    Returns
    -------
    SweepResult

    Notes
    -----
    The serial scheduler caps this process's BLAS threads at 1
    (:func:`solver.flutter_kernels.limit_blas_threads`): the FE matrices are small, and the
    thread pool only slows them down.
    """
    log: list[str] = []
    if workers < 1:
        raise SmahcInputError("--workers", f"must be >= 1 (got {workers})")
    if out is not None:
        check_output_path(out)
    parts = parts_dir(out) if out is not None else None
    done: dict[str, dict] = {}
    if parts is not None and resume:
        done = _load_parts(parts, plan, log)
        for line in log:  # refused parts: one line each, also on stderr
            print(f"sweep: {line}", file=sys.stderr)
    resumed = len(done)
    todo = [t for t in plan.tasks if t.key not in done]
    if resumed:
        log.append(f"resumed {resumed} of {len(plan.tasks)} task(s) from {parts}")
    if parts is not None and todo:
        parts.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    bar = tqdm(total=len(plan.tasks), initial=resumed, desc="sweep", unit="task",
               file=sys.stderr, disable=None if progress else True, leave=False)
    computed = [0]

    def on_done(task, res):
        if parts is not None:
            _write_part(parts, task, res)
        done[task.key] = res
        computed[0] += 1
        bar.update(1)
        if on_task is not None:
            on_task(task, res)

    t0 = time.perf_counter()
    try:
        if todo:
            if scheduler == "serial":
                from solver.flutter_kernels import limit_blas_threads

                limit_blas_threads(1)
                _execute_serial(todo, on_done)
            else:
                _execute_dask(todo, on_done, scheduler, workers, log)
    finally:
        bar.close()
    log.append(f"computed {computed[0]} task(s) in {time.perf_counter() - t0:.1f} s")
    results = tuple(done[t.key] for t in plan.tasks)
    res = SweepResult(plan, results, computed[0], resumed, scheduler,
                      str(out) if out is not None else None, tuple(log))
    if out is not None:
        write_result(res, out)
    return res


# ======================================================================================
# Output
# ======================================================================================
def check_output_path(out: str | Path) -> Path:
    """Validate an output path up front (suffix, directory, writer available).

    Raises
    ------
    SmahcInputError
        Suffix not ``.nc`` / ``.csv``, missing directory, or netCDF libraries missing.
    """
    p = Path(out)
    if p.suffix not in (".nc", ".csv"):
        raise SmahcInputError("--out", f"must end in .nc (netCDF) or .csv (got '{p}')")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise SmahcInputError("--out", f"directory '{parent}' does not exist")
    if p.exists() and p.is_dir():
        raise SmahcInputError("--out", f"'{p}' is a directory")
    if p.suffix == ".nc":
        try:
            import h5netcdf  # noqa: F401
            import h5py  # noqa: F401
            import xarray  # noqa: F401
        except ImportError as exc:
            raise SmahcInputError("--out", f"writing netCDF needs xarray, h5netcdf and h5py "
                                  f"({exc}); install them or write .csv") from None
    return p


def write_result(result: SweepResult, out: str | Path) -> Path:
    """Write the result atomically: netCDF (``.nc``, h5netcdf) or tidy CSV (``.csv``)."""
    from solver.io import write_atomic

    p = check_output_path(out)
    if p.suffix == ".csv":
        buf = io.StringIO()
        cols = [q.key for q in result.plan.params] + ["dT", *VARIABLES, "status", "intervals"]
        w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for row in result.rows():
            w.writerow({k: ("" if v is None else (repr(v) if isinstance(v, float) else v))
                        for k, v in row.items()})
        return write_atomic(p, buf.getvalue())
    import tempfile

    from solver.io import install_file, write_target

    ds = result.to_dataset()
    target = write_target(p)  # a symlink's target, or a device / FIFO written through
    tmpdir = target.path.parent if target.atomic else None
    fd, tmp = tempfile.mkstemp(prefix=f".{target.path.name}.", suffix=".tmp", dir=tmpdir)
    os.close(fd)
    try:
        ds.to_netcdf(tmp, engine="h5netcdf")
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return install_file(tmp, p)


def read_result(path: str | Path):
    """Read a sweep file: an ``xarray.Dataset`` for ``.nc``, a list of dict rows for ``.csv``."""
    p = Path(path)
    if p.suffix == ".nc":
        import xarray as xr

        with xr.open_dataset(p, engine="h5netcdf") as ds:
            return ds.load()
    with open(p, newline="") as fh:
        return list(csv.DictReader(fh))
