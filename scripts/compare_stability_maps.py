"""Compare the stability map of ``paper-shell-1`` computed by two versions of the code.

A measurement (not a test): the intervals of two maps computed by different source trees
(e.g. the main branch and a speed branch) must agree: at every temperature the same number
of intervals of each kind and criterion, every end within ``--tol`` (0.5).

Two steps, each run with the source tree to measure first on the path::

    PYTHONPATH=/path/to/old python scripts/compare_stability_maps.py dump old.json
    PYTHONPATH=/path/to/new python scripts/compare_stability_maps.py dump new.json
    python scripts/compare_stability_maps.py compare old.json new.json [--tol 0.5]

``dump`` computes :func:`~solver.flutter.stability_map` of ``paper-shell-1`` (preset mesh)
at 25 temperatures (0, 5, ..., 120 C) up to ``lambda = 1200`` and writes its JSON form
with the wall time, the load average and each scan's log; ``compare`` prints one line per
temperature and exits 1 when any differs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def dump(out: str, config: str, jobs: int) -> int:
    import numpy as np

    from solver.flutter import stability_map
    from solver.model import build_model

    m = build_model(config)
    dTs = np.arange(0.0, 121.0, 5.0)
    stability_map(m, [3.0], lam_max=100.0)  # warm-up: caches
    load0 = os.getloadavg()
    t = time.perf_counter()
    kw = {} if jobs == 1 else {"jobs": jobs}
    smap = stability_map(m, dTs, lam_max=1200.0, **kw)
    d = smap.to_dict()
    d.update(seconds=time.perf_counter() - t, load=[load0, os.getloadavg()],
             log=[[] if s is None else list(s.log) for s in smap.scans],
             branch=[[] if s is None else [i.branch for i in s.intervals] for s in smap.scans])
    tmp = out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(d, f, indent=1, default=float)
    os.replace(tmp, out)
    print(f"{out}: {d['seconds']:.1f} s (load {[round(v, 2) for v in load0]} -> "
          f"{[round(v, 2) for v in os.getloadavg()]})")
    return 0


def _label(i) -> str:
    end = "open" if i["end"] is None else f"{i['end']:.2f}"
    return f"{i['kind']}/{i['criterion']} [{i['start']:.2f}, {end}]"


def compare(a_path: str, b_path: str, tol: float) -> int:
    with open(a_path) as f:
        a = json.load(f)
    with open(b_path) as f:
        b = json.load(f)
    if a["dT"] != b["dT"]:
        print("the two maps have different temperatures", file=sys.stderr)
        return 2
    bad, worst = 0, 0.0
    for t, ia, ib in zip(a["dT"], a["intervals"], b["intervals"], strict=True):
        def key(i):
            return (i["kind"], str(i["criterion"]), i["start"])

        la, lb = sorted(ia, key=key), sorted(ib, key=key)
        same = [(i["kind"], i["criterion"]) for i in la] == [(i["kind"], i["criterion"])
                                                             for i in lb]
        why = []
        dmax = 0.0
        if same:
            for x, y in zip(la, lb, strict=True):
                for end in ("start", "end"):
                    u, v = x[end], y[end]
                    if (u is None) != (v is None):
                        why.append(f"{_label(x)} vs {_label(y)}")
                    elif u is not None:
                        dmax = max(dmax, abs(u - v))
                        if abs(u - v) > tol:
                            why.append(f"{_label(x)} vs {_label(y)}")
        else:
            why.append(f"{len(la)} vs {len(lb)} intervals: {'; '.join(map(_label, la))} | "
                       f"{'; '.join(map(_label, lb))}")
        if why:
            bad += 1
        else:
            worst = max(worst, dmax)
        print(f"dT = {t:5g}: {len(la):2d} / {len(lb):2d} intervals, largest end difference "
              f"{dmax:.3g}{'' if not why else '  DIFFERENT: ' + ' | '.join(why)}")
    print(f"{a_path}: {a.get('seconds', float('nan')):.1f} s; {b_path}: "
          f"{b.get('seconds', float('nan')):.1f} s")
    print(f"temperatures that differ: {bad} of {len(a['dT'])}; largest end difference where "
          f"they agree: {worst:.3g} (tolerance {tol})")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump")
    d.add_argument("out")
    d.add_argument("--config", default="paper-shell-1")
    d.add_argument("--jobs", type=int, default=1)
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    c.add_argument("--tol", type=float, default=0.5)
    args = ap.parse_args(argv)
    if args.cmd == "dump":
        return dump(args.out, args.config, args.jobs)
    return compare(args.a, args.b, args.tol)


if __name__ == "__main__":
    sys.exit(main())
