r"""The stability maps of Figs. 10-11: every unstable interval over ``(dT, lambda)``.

Contract
--------
Each series of Figs. 10-11 (the composite and SMAHC plates, the shells H/h = 1, 3) is mapped
on each :class:`~smahc.reproduce.settings.MapMesh` of the settings (the paper's preset
mesh and the converged 12 x 12 bicubic one, side by side) with
:func:`solver.flutter.stability_map`: at every temperature the aerostatic state is scanned
along ``lambda`` up to ``map_lam_max`` and every interval where it is unstable is kept
(``flutter`` under each criterion, ``fold``, ``divergence``; issue 20).

One job per ``(series, mesh, dT)`` (:func:`map_point`, named by :func:`part_name`): the
bicubic temperatures take minutes each, so the process pool balances them and the progress
bar moves per temperature. :func:`merge_maps` gathers the parts of each map into one
JSON-able series ``map_<series>_<mesh>`` (:func:`map_key`) with the layout of
:meth:`solver.flutter.stability_map.StabilityMap.to_dict` plus the label, the mesh, the
seconds per temperature and the temperatures whose job raised. :func:`map_rows` flattens a
map into its intervals (the report lists every one). :data:`PAPER_MARKS` are the values the
paper's text gives for these figures (its curves are not available as numbers).

Cache
-----
With ``cache=True`` each temperature is kept as ``stability-scan-<key>.json`` in
``$SMAHC_CACHE_DIR`` (or ``~/.cache/smahc/stability``), ``key`` the sha256 of the
configuration hash (:func:`solver.config.config_hash`: physics and mesh), the temperature
(exact float bits), the scan options, :data:`FORMAT_VERSION`, ``solver.__version__`` and
:func:`solver.rom.cache.fe_code_fingerprint` (the FE and flutter sources): a cached scan never
outlives the code that computed it. Files are written atomically and validated on load
(format, key, checksum); an invalid file is recomputed and overwritten.

Why a module of its own: the maps are the largest computation of the full reproduction
(minutes per bicubic temperature) and have their own job layout, merge and cache.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

FORMAT_VERSION = 1

#: what the paper's text gives for Figs. 10-11 (Sec. IV): ``(kind, dT, lambda, text)``;
#: ``lambda`` None for a temperature mark (a vertical line)
PAPER_MARKS: dict[str, tuple] = {
    "fig10_plate": (("dT", 22.5, None, "paper: buckling 22.5 C"),
                    ("dT", 45.0, None, "paper: Newton-Raphson fails (45 C)")),
    "fig10_smahc3": (("dT", 137.0, None, "paper: buckling about 137 C"),),
    "fig11_shell1": (("point", 0.0, 563.0, "paper: lambda_cr = 563 (8 x 8 bilinear)"),),
}


def map_key(series: str, mesh: str) -> str:
    """Name of a merged map in the run's data: ``map_<series>_<mesh>``."""
    return f"map_{series}_{mesh}"


def part_name(series: str, mesh: str, dT: float) -> str:
    """Name of the job of one map temperature: ``map/<series>/<mesh>/<dT>``."""
    return f"map/{series}/{mesh}/{float(dT):g}"


def part_units(overrides: Sequence) -> int:
    """Progress units of one map temperature: about its cost relative to the preset mesh.

    ``((nx + 1)(ny + 1) / 81 * (2 if bicubic))^2``, at least 1 (measured: 12 x 12 bicubic
    about 20 times the preset 8 x 8 bilinear mesh, issue 20's benchmark).
    """
    o = dict(overrides)
    nx, ny = int(o.get("mesh.nx", 8)), int(o.get("mesh.ny", 8))
    f = (nx + 1) * (ny + 1) / 81.0 * (2.0 if o.get("mesh.membrane") == "bicubic" else 1.0)
    return max(1, round(f * f))


def _config(spec: Mapping, overrides: Sequence):
    from solver.config import with_overrides
    from solver.series import make_config

    cfg = make_config(spec)
    return with_overrides(cfg, dict(overrides)) if overrides else cfg


def cache_dir(directory=None) -> Path:
    """``directory``, else ``$SMAHC_CACHE_DIR``, else ``~/.cache/smahc/stability``."""
    if directory is not None:
        return Path(directory)
    env = os.environ.get("SMAHC_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "smahc" / "stability"


def scan_key(config_hash: str, dT: float, options: Mapping) -> str:
    """sha256 (hex) of everything one map temperature depends on (module docstring)."""
    from solver import __version__
    from solver.rom.cache import fe_code_fingerprint

    payload = json.dumps({"format": FORMAT_VERSION, "config_hash": config_hash,
                          "dT": float(dT).hex(), "options": dict(options),
                          "version": __version__, "code": fe_code_fingerprint()},
                         sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()


def _checksum(d: Mapping) -> str:
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def _load(path: Path, key: str) -> dict | None:
    """The cached map of `key` at `path`, or None (missing, unreadable, not an object,
    another format or key, checksum mismatch): it is then recomputed."""
    try:
        d = json.loads(path.read_bytes().decode("utf-8"))
        ok = (isinstance(d, dict) and d.get("format") == FORMAT_VERSION
              and d.get("key") == key and isinstance(d.get("map"), dict)
              and d.get("checksum") == _checksum(d["map"]))
    except (OSError, ValueError, KeyError, TypeError, RecursionError):
        return None
    return d["map"] if ok else None


def map_point(spec: Mapping, overrides: Sequence, dT: float, *, lam_max: float,
              n_modes: int, tol: float, dlam_max: float, cache: bool = False,
              cache_directory=None) -> dict:
    """The stability map of one series at one temperature (one job).

    Parameters
    ----------
    spec : Mapping
        Panel spec (:func:`solver.series.make_config`).
    overrides : sequence of (str, object)
        Mesh overrides (:attr:`MapMesh.overrides`).
    dT : float
        Temperature rise (C); the state at ``lambda = 0`` is continued from ``dT = 0`` in
        steps of at most 5 C (:func:`solver.flutter.stability_map`).
    lam_max, n_modes, tol, dlam_max : float, int, float, float
        Passed to :func:`solver.flutter.stability_along_lambda`.
    cache : bool
        Reuse / keep the result on disk (module docstring).
    cache_directory : str or Path, optional

    Returns
    -------
    dict
        :meth:`StabilityMap.to_dict` of the one temperature plus ``dofs``, ``seconds``
        (of the computation, also when read from the cache) and ``cached``.
    """
    from solver.config import config_hash
    from solver.io import write_atomic

    cfg = _config(spec, overrides)
    options = {"lam_max": float(lam_max), "n_modes": int(n_modes), "tol": float(tol),
               "dlam_max": float(dlam_max)}
    key = scan_key(config_hash(cfg), dT, options)
    path = cache_dir(cache_directory) / f"stability-scan-{key}.json"
    if cache:
        got = _load(path, key)
        if got is not None:
            return {**got, "cached": True}
    from solver.flutter import stability_map
    from solver.model import build_model

    t0 = time.perf_counter()
    model = build_model(cfg)
    smap = stability_map(model, [float(dT)], lam_max=lam_max, n_modes=n_modes, tol=tol,
                         dlam_max=dlam_max)
    out = smap.to_dict()
    out.update(dofs=int(model.n), seconds=time.perf_counter() - t0, log=list(smap.log))
    if cache:
        body = {"format": FORMAT_VERSION, "key": key, "map": out,
                "checksum": _checksum(out)}
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, json.dumps(body, sort_keys=True) + "\n")
        except OSError as exc:  # the result stands; only its reuse is lost
            out["log"].append(f"not cached: {type(exc).__name__}: {exc}")
    return {**out, "cached": False}


_PER_DT = ("intervals", "status", "static_failure", "lambda_fold", "lambda_cr_coalescence",
           "lambda_cr_damped")


def merge_maps(parts: Sequence[Mapping], data: Mapping[str, Any],
               errors: Mapping[str, Any]) -> dict[str, dict]:
    """Gather the per-temperature jobs of each map into one series per map.

    Parameters
    ----------
    parts : sequence of Mapping
        One per job: ``name`` (:func:`part_name`), ``series``, ``mesh``, ``dT``,
        ``label``, ``title`` (the mesh's), ``overrides``, ``spec``; without ``dT``: a map
        with no temperature at this level (empty, reported as not computed).
    data : Mapping
        Job name -> output (:func:`map_point`) of the jobs that completed.
    errors : Mapping
        Job name -> ``{"error", ...}`` of the jobs that raised.

    Returns
    -------
    dict
        :func:`map_key` -> ``{"series", "mesh", "label", "title", "config", "overrides",
        "lam_max", "dT", "intervals", "status", "static_failure", "lambda_fold",
        "lambda_cr_coalescence", "lambda_cr_damped", "seconds", "dofs", "cached",
        "errors"}``, temperatures in increasing order; a temperature whose job raised has
        status ``"error"``, no intervals and its message in ``errors``.
    """
    groups: dict[str, list[Mapping]] = {}
    for p in parts:
        groups.setdefault(map_key(p["series"], p["mesh"]), []).append(p)
    out: dict[str, dict] = {}
    for key, ps in groups.items():
        first = ps[0]
        ps = sorted((p for p in ps if "dT" in p), key=lambda p: float(p["dT"]))
        m: dict[str, Any] = {"series": first["series"], "mesh": first["mesh"],
                             "label": first["label"], "title": first["title"],
                             "config": first["spec"], "overrides": list(first["overrides"]),
                             "lam_max": None, "dT": [], "seconds": [], "dofs": None,
                             "cached": [], "errors": {}}
        m.update({k: [] for k in _PER_DT})
        for p in ps:
            t = float(p["dT"])
            m["dT"].append(t)
            r = data.get(p["name"])
            if r is None:
                err = errors.get(p["name"], {}).get("error", "not computed")
                m["errors"][f"{t:g}"] = err
                for k in _PER_DT:
                    m[k].append([] if k == "intervals" else None)
                m["status"][-1] = "error"
                m["static_failure"][-1] = err
                m["seconds"].append(None)
                m["cached"].append(False)
                continue
            m["lam_max"] = r["lam_max"]
            m["dofs"] = r.get("dofs")
            for k in _PER_DT:
                m[k].append(r[k][0])
            m["seconds"].append(r.get("seconds"))
            m["cached"].append(bool(r.get("cached")))
        out[key] = m
    return out


def map_rows(m: Mapping) -> list[tuple]:
    """Every interval of a merged map: ``(dT, kind, criterion, start, end, pair, branch)``.

    ``end`` None: still unstable at ``lam_max`` (or no state found beyond a fold).
    """
    rows = []
    for t, ivs in zip(m["dT"], m["intervals"], strict=True):
        for i in ivs:
            rows.append((float(t), i["kind"], i.get("criterion"), i["start"], i.get("end"),
                         None if i.get("pair") is None else tuple(i["pair"]),
                         int(i.get("branch") or 0)))
    return rows


def map_seconds(m: Mapping) -> float:
    """Total seconds of computation of a merged map (cached temperatures included)."""
    return float(sum(s for s in m["seconds"] if s is not None and math.isfinite(s)))
