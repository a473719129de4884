"""The ``smahc`` command line.

``smahc [--version] COMMAND [args] [--json]``

Every subcommand prints human-readable text, or with ``--json`` exactly one JSON object on
stdout (NaN and inf as ``null``). Bad input (a configuration error, a bad argument, a missing
file, a value beyond a :mod:`solver.limits` limit, a missing optional dependency, an
output directory that does not exist) prints one line on stderr and exits with status 2,
without a traceback (:func:`smahc.commands.preflight` checks the arguments of every
command before it runs); a solver that
could not deliver a required converged value (:class:`~solver.errors.ConvergenceError`)
exits with status 1 the same way; a result computed in full but holding such a value
(:class:`smahc.commands.NotConvergedResult`) is printed first (docs/reliability.md,
"Exit status").

Adding a command (one line here)
--------------------------------
1. Write a module ``smahc/commands/<name>.py`` with::

       from smahc.commands import (
           add_command, add_config_argument, config_from_args, temperature_spec_arg,
       )

       def _run(args) -> dict:             # the command: args -> JSON-able dict
           cfg = config_from_args(args)
           return {"name": cfg.name}

       def _human(result: dict) -> str:    # optional: text output without --json
           return f"panel {result['name']}"

       def register(subparsers) -> None:
           p = add_command(subparsers, "mycmd", func=_run, human=_human, help="one line")
           add_config_argument(p)
           p.add_argument("--T", type=temperature_spec_arg("--T"), default=(21.0,))

2. Add ``"smahc.commands.<name>"`` to :data:`COMMAND_MODULES` below.

``add_command`` adds ``--json``; a module that calls ``subparsers.add_parser`` directly gets
``--json`` added by :func:`build_parser` and must ``set_defaults(func=...)`` itself. Keep
commands thin: parse, call the library, return plain data (:func:`solver.io.to_jsonable` is
applied to the result). Raise :class:`~solver.errors.SmahcInputError` /
:class:`~solver.errors.ConfigError` for bad input; report solver non-convergence in the
result (``"converged": false, "status": ...``).
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence

from solver import __version__
from solver.errors import ConfigError, ConvergenceError, SmahcInputError

__all__ = ["COMMAND_MODULES", "build_parser", "main"]

#: Command modules, each with ``register(subparsers)``. Add one line per module.
COMMAND_MODULES: tuple[str, ...] = ("smahc.commands.info", "smahc.commands.fe",
                                   "smahc.commands.flutter",
                                   "smahc.commands.sma",
                                   "smahc.commands.rom",
                                   "smahc.commands.time_map",
                                   "smahc.commands.reproduce",
                                   "smahc.commands.sweep",
                                   "smahc.commands.agents",
                                   "smahc.commands.compile")


def _blas_threads():
    """Limit BLAS to ``$SMAHC_BLAS_THREADS`` threads (default 1) while a command runs.

    The panel matrices are small: a threaded OpenBLAS, oversubscribed by numba's
    threads or other processes, runs them 10-30x slower (measured on 2 cores: a
    196 x 196 eigen-solve 0.37 s threaded, 0.038 s with one thread).
    """
    import os

    from threadpoolctl import threadpool_limits

    n = os.environ.get("SMAHC_BLAS_THREADS", "1")
    return threadpool_limits(limits=int(n) if n.isdigit() else 1, user_api="blas")


def _kernel_notice(prog: str, enabled: bool):
    """:func:`smahc.commands.kernel_compile_notice` for a command that runs numba
    kernels; nothing otherwise (the other commands do not import numba)."""
    import contextlib

    if not enabled:
        return contextlib.nullcontext()
    from smahc.commands import kernel_compile_notice

    return kernel_compile_notice(prog)


class _UsageError(Exception):
    """An argparse usage error, turned into one stderr line and exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        raise _UsageError(f"{self.prog}: error: {message}")


_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


def build_parser() -> argparse.ArgumentParser:
    """The ``smahc`` parser with every module of :data:`COMMAND_MODULES` registered."""
    parser = _Parser(
        prog="smahc",
        description="Thermal buckling and supersonic flutter of SMA hybrid composite panels.",
    )
    parser.add_argument("--version", action="version", version=f"smahc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for modname in COMMAND_MODULES:
        importlib.import_module(modname).register(sub)
    for p in (parser, *set(sub.choices.values())):
        # a value that starts with "-" and a digit is a value, not an option: argparse's
        # own test takes only "-5" and "-0.5", so "--dT -10,0,10" or "--dT -10:30:10" would
        # end in "expected one argument" (no smahc option starts with "-" and a digit)
        p._negative_number_matcher = _NEGATIVE_VALUE
    for p in set(sub.choices.values()):
        if "--json" not in p._option_string_actions:
            p.add_argument("--json", action="store_true", help="print one JSON object")
        _add_limit_options(p)
    return parser


def _add_limit_options(p: argparse.ArgumentParser) -> None:
    """``--max-steps`` on every command with ``--t-end`` and ``--dt`` (time integration)."""
    from smahc.commands import int_at_least
    from solver.limits import MAX_STEPS

    opts = p._option_string_actions
    if "--dt" in opts and "--t-end" in opts and "--max-steps" not in opts:
        p.add_argument("--max-steps", dest="max_steps", type=int_at_least(1), default=MAX_STEPS,
                       help=f"largest number of time steps t_end / dt accepted "
                       f"(default {MAX_STEPS})")


def _add_notes(prog: str, result, notes: list[str]) -> None:
    """Domain-of-validity warnings (:class:`solver.limits.DomainWarning`): one
    ``warning:`` line each on stderr, and in the result's ``notes`` list."""
    for n in notes:
        print(_one_line(f"{prog}: warning: {n}"), file=sys.stderr)
    if notes and isinstance(result, dict):
        have = result.get("notes")
        if have is None:
            result["notes"] = list(notes)
        elif isinstance(have, list):
            have.extend(n for n in notes if n not in have)


def _one_line(msg: str) -> str:
    return " ".join(str(msg).split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (``sys.argv[1:]`` by default).

    Returns
    -------
    int
        0 on success, 2 for bad input, 1 for a required value that did not converge.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except _UsageError as exc:
        print(_one_line(str(exc)), file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    prog = f"smahc {args.command}"
    try:
        from smahc.commands import preflight

        preflight(args)
        from solver.limits import domain_notes

        with _blas_threads(), _kernel_notice(prog, getattr(args, "kernels", False)), \
                domain_notes() as notes:
            result = args.func(args)
        _add_notes(prog, result, notes)
    except (ConfigError, SmahcInputError) as exc:
        print(_one_line(f"{prog}: error: {exc}"), file=sys.stderr)
        return 2
    except ImportError as exc:  # an optional dependency missing deep inside: name its extra
        from solver.optional import missing_dependency

        missing = missing_dependency(exc)
        if missing is None:
            raise
        print(_one_line(f"{prog}: error: {missing}"), file=sys.stderr)
        return 2
    except MemoryError as exc:
        print(_one_line(f"{prog}: error: out of memory ({exc or 'MemoryError'}): use a "
                        f"coarser mesh, fewer modes or fewer steps"), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as exc:
        where = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
        print(_one_line(f"{prog}: error: {exc.strerror or exc}{where}"), file=sys.stderr)
        return 2
    except ConvergenceError as exc:
        # a complete result with a value that did not converge (NotConvergedResult) is
        # printed first; then one line and exit status 1
        result = getattr(exc, "result", None)
        if result is not None:
            _emit(args, result)
        print(_one_line(f"{prog}: error: {exc}"), file=sys.stderr)
        return 1
    _emit(args, result)
    return 0


def _emit(args, result) -> None:
    """Print a command's result on stdout (JSON with ``--json``, else its text)."""
    from solver.io import dumps_json

    try:
        if getattr(args, "json", False):
            sys.stdout.write(dumps_json(result) + "\n")
        else:
            human = getattr(args, "human", None)
            if human is None:
                from smahc.commands import format_human

                human = format_human
            sys.stdout.write(human(result).rstrip("\n") + "\n")
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. `smahc presets | head -1`
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
