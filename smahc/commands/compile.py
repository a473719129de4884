"""``smahc compile [--engines serial,lanes] [--no-env] [--jobs N] [--json]``: warm numba's cache.

Compiles the Newmark engines (:func:`solver.rom.precompile.precompile`): the shared
functions and the first engine here, the other engine's helpers and kernel in a worker
process at the same time; then here the environments' kernel
(:func:`smahc_env.batch.warm_kernels`, part ``env``; ``--no-env`` skips it), which
calls the serial engine. Afterwards every process loads them from numba's cache
(``NUMBA_CACHE_DIR`` when set). Progress lines go to stderr; the result (per part: where,
seconds, functions compiled) to stdout.
"""

from __future__ import annotations

import argparse
import sys

from smahc.commands import add_command, int_at_least

__all__ = ["register"]


def _engines_arg(text: str) -> tuple[str, ...]:
    """``serial,lanes`` -> ``("serial", "lanes")`` (checked by ``precompile``)."""
    return tuple(t.strip() for t in text.split(",") if t.strip())


def _compile(args: argparse.Namespace) -> dict:
    from solver.rom.precompile import precompile

    def progress(msg: str) -> None:
        print(f"smahc compile: {msg}", file=sys.stderr, flush=True)

    extra = ()
    if args.env:
        from smahc_env.batch import warm_kernels

        extra = (("env", warm_kernels),)
    res = precompile(args.engines, jobs=args.jobs, progress=progress, extra=extra)
    return {
        "wall_seconds": res.wall_seconds,
        "jobs": res.jobs,
        "cache_dir": res.cache_dir,
        "compiled_any": res.compiled_any,
        "parts": [{"part": p.part, "process": p.process, "seconds": p.seconds,
                   "compiled": list(p.compiled), "load_seconds": p.load_seconds,
                   "load_compiled": list(p.load_compiled)} for p in res.parts],
    }


def _human(result: dict) -> str:
    lines = [f"{'part':<9} {'process':<7} {'seconds':>8}  functions compiled"]
    for p in result["parts"]:
        extra = f" (+{p['load_seconds']:.2f} s to load here)" if p["process"] == "worker" else ""
        lines.append(f"{p['part']:<9} {p['process']:<7} {p['seconds']:8.2f}  "
                     f"{len(p['compiled'])}{extra}")
    state = "compiled" if result["compiled_any"] else "already in the cache"
    lines.append(f"{state}: {result['wall_seconds']:.1f} s in all, {result['jobs']} "
                 f"process(es); cache {result['cache_dir']}")
    return "\n".join(lines)


def register(subparsers) -> None:
    p = add_command(subparsers, "compile", func=_compile, human=_human,
                    help="compile the Newmark engines and the environments' kernel into "
                         "numba's cache (parallel)")
    p.add_argument("--engines", type=_engines_arg, default=("serial", "lanes"),
                   help="comma-separated, among serial,lanes (default both)")
    p.add_argument("--no-env", dest="env", action="store_false",
                   help="skip the environments' kernel (smahc_env)")
    p.add_argument("--jobs", type=int_at_least(1), default=None,
                   help="processes (default: one per engine, at most the CPU count)")
