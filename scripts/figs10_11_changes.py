"""What changed in Figs. 10-11 with the stability driver (issue 20): the table of
``docs/changes/issue-20.md``.

For every boundary series of ``smahc reproduce --quick`` (:mod:`smahc.reproduce`: the
paper's presets, the coalescence criterion over the lowest 4 eigenvalues, ``lam_step`` 50,
``lam_max`` 3000, ``tol`` 0.1, the quick temperature grids) the boundary of the former driver
(``flutter_boundary(scan="grid")``, kept in the library) is compared with the current default
(``scan="intervals"``, :func:`solver.flutter.stability_along_lambda`); the points whose
status changed or whose ``lambda_cr`` moved by more than 0.05 are printed as a Markdown
table, with every interval of the current driver there.

Run: ``python scripts/figs10_11_changes.py [--now results.json] [--out table.md]``;
``--now`` reads the current driver's series from a ``smahc reproduce --quick`` run's
``results.json`` instead of recomputing them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _series(settings, scan: str) -> dict:
    """Every Figs. 10-11 boundary series with ``flutter_boundary(scan=scan)``."""
    import solver.flutter as F
    from smahc.reproduce.jobs import _FIG10, _FIG11
    from solver.io import dumps_json, to_jsonable
    from solver.series import boundary_series

    real = F.flutter_boundary
    out = {}
    try:
        if scan != "intervals":
            F.flutter_boundary = lambda *a, **kw: real(*a, scan=scan, **kw)
        for name, (spec, label) in {**_FIG10, **_FIG11}.items():
            dts = settings.dT_plate if name == "fig10_plate" else settings.dT_boundary
            t0 = time.perf_counter()
            out[name] = json.loads(dumps_json(to_jsonable(
                boundary_series(spec, dts, label=label, spec=spec,
                                **settings.flutter_kw).to_dict())))
            print(f"{scan}: {name} {time.perf_counter() - t0:.1f} s", file=sys.stderr,
                  flush=True)
    finally:
        F.flutter_boundary = real
    return out


def _f(v) -> float:
    return math.nan if v is None else float(v)


def _point(ser: dict, j: int) -> str:
    v, st = _f(ser["lambda_cr"][j]), ser["status"][j]
    if math.isfinite(v):
        return f"{v:.1f} {st}"
    lim = _f((ser.get("lambda_static_limit") or [None] * (j + 1))[j])
    return f"- {st}" + (f" (>{lim:.1f})" if math.isfinite(lim) else "")


def _intervals(ivs) -> str:
    short = {"coalescence": "c", "damped": "d"}
    return "; ".join(
        f"{i['kind']}{'/' + short[i['criterion']] if i.get('criterion') else ''} "
        f"[{_f(i['start']):.1f}, {'open' if i.get('end') is None else format(_f(i['end']), '.1f')}]"
        for i in ivs) or "none"


def changes(before: dict, now: dict, atol: float = 0.05) -> list[str]:
    """Markdown rows ``| series | dT | before | now | intervals now |`` of changed points."""
    rows = []
    for name, b in before.items():
        n = now[name]
        for j, t in enumerate(b["dT"]):
            vb, vn = _f(b["lambda_cr"][j]), _f(n["lambda_cr"][j])
            same_v = (math.isnan(vb) and math.isnan(vn)) or abs(vb - vn) <= atol
            if same_v and b["status"][j] == n["status"][j]:
                continue
            cfg = b.get("config") or {}
            preset = cfg.get("preset", name) + "".join(
                f" ({k} = {v})" for k, v in (cfg.get("overrides") or {}).items())
            rows.append(f"| {preset} | {t:g} | {_point(b, j)} | {_point(n, j)} | "
                        f"{_intervals(n['intervals'][j])} |")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--now", default=None, help="results.json of a reproduce --quick run")
    ap.add_argument("--out", default=None)
    ap.add_argument("--before", default=None,
                    help="JSON file of the former driver's series (read if it exists, else "
                         "computed and written)")
    args = ap.parse_args(argv)
    from smahc.reproduce import ReproduceSettings
    from solver.flutter_kernels import blas_threads

    s = ReproduceSettings.quick()
    with blas_threads(1):
        if args.before and Path(args.before).exists():
            before = json.loads(Path(args.before).read_text())
        else:
            before = _series(s, "grid")
            if args.before:
                Path(args.before).write_text(json.dumps(before))
        if args.now:
            data = json.loads(Path(args.now).read_text())["series"]
            now = {k: data[k] for k in before}
        else:
            now = _series(s, "intervals")
    lines = ["| series | dT | before | now | intervals now |", "|---|---|---|---|---|"]
    lines += changes(before, now)
    text = "\n".join(lines) + "\n"
    if args.out:
        Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
