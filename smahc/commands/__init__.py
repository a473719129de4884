"""Subcommands of the ``smahc`` CLI and the helpers they share.

A command module has one function ``register(subparsers)`` that adds its subcommands with
:func:`add_command` and is listed in :data:`smahc.cli.COMMAND_MODULES`. See the
:mod:`smahc.cli` docstring for the pattern.

Helpers
-------
``add_command(subparsers, name, func=..., help=..., human=..., kernels=...)``
    A subparser with ``--json`` and the ``func`` / ``human`` / ``kernels`` defaults set.
``kernel_compile_notice(prog)``
    Context manager: reports on stderr each of the project's numba kernels compiled while
    the command runs (the CLI enters it for commands added with ``kernels=True``).
``add_config_argument(parser)`` / ``config_from_args(args)``
    The ``CONFIG`` positional (a preset name or a TOML path) and its loading.
``finite_float``
    ``argparse`` type: a finite float, with a clear error.
``parse_temperature_spec(text, field)`` / ``temperature_spec_arg(field)``
    ``"0:150:5"`` (start:stop:step, stop included when it lands on it), ``"0,10,20"`` or
    ``"40"`` -> tuple of floats; the second form is an ``argparse`` type.
``format_human(result)``
    Default human-readable rendering of a result dict.
``require_converged(result, failures, what)`` / ``NotConvergedResult``
    Exit status 1 for a result holding a value that did not converge: the CLI still prints
    the result (non-converged values null, their status saying why), then one line on
    stderr naming what did not converge (docs/reliability.md, "Exit status").
``preflight(args)``
    The checks the CLI runs on every command's arguments before the command itself
    (:mod:`solver.limits` limits, optional dependencies named by the arguments, output
    directories), so that a bad input fails in one line before any work.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any, TextIO

from solver.errors import ConvergenceError, SmahcInputError

__all__ = [
    "add_command",
    "add_config_argument",
    "config_from_args",
    "finite_float",
    "parse_temperature_spec",
    "temperature_spec_arg",
    "format_human",
    "kernel_compile_notice",
    "KERNEL_PACKAGES",
    "MAX_TEMPERATURES",
    "preflight",
    "NotConvergedResult",
    "require_converged",
]

#: Largest number of temperatures a spec may expand to.
MAX_TEMPERATURES = 100_000


class NotConvergedResult(ConvergenceError):
    """A command's complete result in which a required value did not converge.

    :func:`smahc.cli.main` prints ``result`` as it prints any result (text, or the JSON
    object with ``--json``), then one line on stderr (``smahc CMD: error: WHAT: REASON``),
    and exits with status 1.

    Parameters
    ----------
    result : dict
        The command's result (what ``func`` would have returned).
    what, reason : str
        What did not converge, and where / why (one line).
    """

    def __init__(self, result: dict, what: str, reason: str) -> None:
        super().__init__(what, reason)
        self.result = result


def require_converged(result: dict, failures: list[str], what: str) -> dict:
    """``result`` when ``failures`` is empty; else raise :class:`NotConvergedResult`.

    Parameters
    ----------
    result : dict
    failures : list of str
        One entry per value that did not converge (e.g. ``"dT = 30: no_static_state"``).
    what : str
        The solver or quantity, e.g. ``"static state"``.
    """
    if failures:
        shown = "; ".join(failures[:5]) + (f"; ... ({len(failures)} in all)"
                                           if len(failures) > 5 else "")
        raise NotConvergedResult(result, what, f"did not converge at {shown}")
    return result


def add_command(
    subparsers: argparse._SubParsersAction,
    name: str,
    *,
    func: Callable[[argparse.Namespace], dict],
    help: str,
    human: Callable[[dict], str] | None = None,
    description: str | None = None,
    kernels: bool = False,
) -> argparse.ArgumentParser:
    """Add subcommand `name` with a ``--json`` flag.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What :func:`smahc.cli.build_parser` passes to ``register``.
    name : str
        Subcommand name.
    func : callable
        ``args -> dict``: the command; returns the JSON-able result.
    help : str
        One-line help.
    human : callable, optional
        ``result -> str`` for the non-JSON output (default :func:`format_human`).
    description : str, optional
        Longer help text.
    kernels : bool, optional
        The command runs numba kernels (time integration, environments): the CLI reports
        those it has to compile (:func:`kernel_compile_notice`). Default False.

    Returns
    -------
    argparse.ArgumentParser
        The subparser, to add the command's own arguments to.
    """
    p = subparsers.add_parser(name, help=help, description=description or help)
    p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    p.set_defaults(func=func, human=human, kernels=kernels)
    return p


#: packages whose numba kernels :func:`kernel_compile_notice` reports
KERNEL_PACKAGES: tuple[str, ...] = ("solver", "smahc_env")


def _compile_failed(ev) -> bool:
    """Whether numba's compile END event ``ev`` carries an exception.

    Not ``ev.is_failed``: in numba 0.68 it returns ``exc_details is None``, i.e. True for a
    successful compilation.
    """
    exc = getattr(ev, "_exc_details", None)
    return isinstance(exc, tuple) and bool(exc) and exc[0] is not None


@contextlib.contextmanager
def kernel_compile_notice(prog: str, stream: TextIO | None = None) -> Iterator[None]:
    """Report on ``stream`` each kernel of :data:`KERNEL_PACKAGES` numba compiles meanwhile.

    numba compiles a kernel on its first call with new argument types and caches it on
    disk; from an empty or stale cache (a new install, a changed source) that takes tens of
    seconds, which would otherwise pass in silence. The first compilation prints one line
    saying so, then each kernel called from Python prints its name and time when done
    (its callees compile within it). Kernels loaded from the cache print nothing. Lines go
    through ``tqdm.write``, so they land above a command's progress bars.

    Parameters
    ----------
    prog : str
        Prefix of every line (``"smahc simulate"``).
    stream : text stream, optional
        Where to write (default ``sys.stderr``, so ``--json`` output stays clean).
    """
    from numba.core import event
    from tqdm import tqdm

    out = sys.stderr if stream is None else stream
    open_compiles: list[tuple[str, float] | None] = []  # innermost last
    announced = False

    def say(line: str) -> None:
        tqdm.write(line, file=out)  # above a command's progress bars, which it redraws
        out.flush()

    def ours(ev) -> str | None:
        f = ev.data["dispatcher"].py_func
        top = f.__module__.split(".", 1)[0]
        return f"{f.__module__}.{f.__qualname__}" if top in KERNEL_PACKAGES else None

    class _Notice(event.Listener):
        def on_start(self, ev):
            nonlocal announced
            name = ours(ev) if not open_compiles else None  # called from Python
            open_compiles.append(None if name is None else (name, time.perf_counter()))
            if name is not None and not announced:
                announced = True
                say(f"{prog}: numba is compiling kernels into its cache (once per install "
                    f"or source change; `smahc compile` does it ahead, in two processes)")

        def on_end(self, ev):
            top = open_compiles.pop() if open_compiles else None
            if top is not None:
                name, t0 = top
                done = "failed after" if _compile_failed(ev) else "in"
                say(f"{prog}: compiled {name} {done} {time.perf_counter() - t0:.1f} s")

    with event.install_listener("numba:compile", _Notice()):
        yield


def add_config_argument(parser: argparse.ArgumentParser, dest: str = "config") -> None:
    """Add the ``CONFIG`` positional: a preset name (``smahc presets``) or a TOML path."""
    parser.add_argument(
        dest, metavar="CONFIG", help="preset name (see `smahc presets`) or path to a TOML file"
    )


def config_from_args(args: argparse.Namespace, dest: str = "config"):
    """Load the :class:`~solver.config.PanelConfig` named by ``args.<dest>``.

    Raises
    ------
    solver.errors.ConfigError
        Unknown preset, missing file, invalid content (the CLI exits with status 2).
    """
    from solver.config import load_config

    return load_config(getattr(args, dest))


def finite_float(text: str) -> float:
    """``argparse`` type for a finite float (``nan``, ``inf`` and non-numbers refused)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number (got {text!r})") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number (got {text!r})")
    return v


def int_at_least(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """``argparse`` type for an integer in ``[lo, hi]`` (``1_000`` accepted)."""

    def parse(text: str) -> int:
        try:
            v = int(text.replace("_", ""))
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer (got {text!r})") from None
        if v < lo or (hi is not None and v > hi):
            rng = f">= {lo}" if hi is None else f"between {lo} and {hi}"
            raise argparse.ArgumentTypeError(f"must be an integer {rng} (got {text!r})")
        return v

    parse.__name__ = "integer"
    return parse


def positive_float(text: str) -> float:
    """``argparse`` type for a finite float > 0."""
    v = finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0 (got {text!r})")
    return v


def nonnegative_float(text: str) -> float:
    """``argparse`` type for a finite float >= 0 (a dynamic pressure ``lambda``)."""
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {text!r})")
    return v


def _num(tok: str, field: str, what: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise SmahcInputError(field, f"{what} {tok.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise SmahcInputError(field, f"{what} {tok.strip()!r} is not finite")
    return v


def parse_temperature_spec(text: str, field: str = "T") -> tuple[float, ...]:
    """Parse a temperature list.

    Parameters
    ----------
    text : str
        ``"start:stop:step"`` (inclusive of ``stop`` when it lands on the grid, within
        ``1e-9 step``; ``step`` may be negative for a descending range), ``"a,b,c"`` or a
        single number.
    field : str
        Name of the input in error messages (e.g. ``"--dT"``).

    Returns
    -------
    tuple of float
        At least one value, at most :data:`MAX_TEMPERATURES`.

    Raises
    ------
    SmahcInputError
        Empty text, non-numbers, non-finite values, a zero step, a step pointing away from
        ``stop``, or too many values.
    """
    if not isinstance(text, str) or not text.strip():
        raise SmahcInputError(field, "empty temperature specification")
    s = text.strip()
    if ":" in s:
        parts = s.split(":")
        if len(parts) != 3:
            raise SmahcInputError(field, f"range must be start:stop:step (got {s!r})")
        start = _num(parts[0], field, "start")
        stop = _num(parts[1], field, "stop")
        step = _num(parts[2], field, "step")
        if step == 0.0:
            raise SmahcInputError(field, f"step must be non-zero (got {s!r})")
        span = (stop - start) / step
        if span < -1e-9:
            raise SmahcInputError(
                field, f"step {step:g} does not lead from {start:g} to {stop:g} (got {s!r})"
            )
        n = int(math.floor(span + 1e-9)) + 1
        if n > MAX_TEMPERATURES:
            raise SmahcInputError(field, f"{s!r} gives {n} values (at most {MAX_TEMPERATURES})")
        vals = [start + i * step for i in range(n)]
        if abs(vals[-1] - stop) <= 1e-9 * abs(step):
            vals[-1] = stop
        return tuple(vals)
    toks = s.split(",")
    if len(toks) > MAX_TEMPERATURES:
        raise SmahcInputError(field, f"too many values (at most {MAX_TEMPERATURES})")
    if any(not t.strip() for t in toks):
        raise SmahcInputError(field, f"empty item in list {s!r}")
    return tuple(_num(t, field, "value") for t in toks)


def temperature_spec_arg(field: str) -> Callable[[str], tuple[float, ...]]:
    """``argparse`` type wrapping :func:`parse_temperature_spec` (errors keep their reason)."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            return parse_temperature_spec(text, field)
        except SmahcInputError as exc:
            raise argparse.ArgumentTypeError(exc.reason) from None

    parse.__name__ = "temperature specification"
    return parse


def _fmt_scalar(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if v is None:
        return "null"
    return str(v)


def format_human(result: Any, indent: int = 0) -> str:
    """Default human rendering: ``key: value`` lines, nested mappings indented."""
    pad = "  " * indent
    if isinstance(result, Mapping):
        lines = []
        for k, v in result.items():
            if isinstance(v, Mapping):
                lines.append(f"{pad}{k}:")
                lines.append(format_human(v, indent + 1))
            elif isinstance(v, list | tuple) and v and isinstance(v[0], Mapping):
                lines.append(f"{pad}{k}:")
                lines.extend(format_human(x, indent + 1) for x in v)
            elif isinstance(v, list | tuple):
                lines.append(f"{pad}{k}: [" + ", ".join(_fmt_scalar(x) for x in v) + "]")
            else:
                lines.append(f"{pad}{k}: {_fmt_scalar(v)}")
        return "\n".join(lines)
    return pad + _fmt_scalar(result)


# --------------------------------------------------------------------------------------
# preflight: limits, optional dependencies, output paths (one place for every command)
# --------------------------------------------------------------------------------------
#: argument dest -> option string, for the messages
_OPTION = {"lam": "--lam", "lam_max": "--lam-max", "lam_step": "--lam-step", "dT": "--dT",
           "T": "--T", "n": "--n", "modes": "--modes", "n_modes": "--n-modes",
           "workers": "--workers", "jobs": "--jobs", "rrd": "--rrd", "plot": "--plot",
           "csv": "--csv", "sweep_plot": "--sweep-plot"}

#: controllers of ``smahc evaluate`` / ``benchmark`` that need no stable-baselines3
_BASELINES = ("none", "max", "scheduled", "scheduled-standby", "feedback")


def _values(v) -> tuple:
    return tuple(v) if isinstance(v, list | tuple) else (v,)


def _check_output_file(path, field: str, *, prefix: bool = False) -> None:
    """The directory of an output file exists and is writable; the file is not a directory."""
    import os
    from pathlib import Path

    p = Path(str(path)).expanduser()
    if not str(path).strip():
        raise SmahcInputError(field, "empty path")
    if not prefix and p.is_dir():
        raise SmahcInputError(field, f"'{p}' is a directory")
    parent = p.parent
    if not prefix:  # solver.io's rule: where the write lands
        from solver.io import write_target

        wt = write_target(p)
        if not wt.atomic:  # a device, FIFO or descriptor: written through, no directory
            if wt.fd is None and not os.access(p, os.W_OK):
                raise SmahcInputError(field, f"'{p}' is not writable")
            return
        parent = wt.path.parent  # a symlink's target directory
    if not parent.is_dir():
        raise SmahcInputError(field, f"directory '{parent}' does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SmahcInputError(field, f"directory '{parent}' is not writable")
    import tempfile

    try:  # the definitive test (root passes os.access; read-only file systems)
        with tempfile.TemporaryFile(dir=parent, prefix=".smahc-probe-"):
            pass
    except OSError as exc:
        raise SmahcInputError(field, f"cannot write in directory '{parent}' "
                              f"({exc.strerror or exc})") from None


def preflight(args: argparse.Namespace) -> None:
    """Check a parsed command line before the command runs (see the module docstring).

    Raises
    ------
    SmahcInputError
        A value beyond a :mod:`solver.limits` limit (naming the option, the limit and
        ``--max-steps`` where it applies), an output directory that is missing or not
        writable.
    solver.errors.MissingDependencyError
        An option that needs an optional package that is not installed.
    """
    from solver import limits
    from solver.optional import require

    get = lambda name: getattr(args, name, None)  # noqa: E731
    for name in ("lam", "lam_max"):
        for v in _values(get(name)):
            if v is not None:
                limits.check_lambda(v, _OPTION[name])
    if get("lam_max") is not None and get("lam_step") is not None:
        pts = get("lam_max") / get("lam_step")
        if pts > limits.MAX_LAMBDA_POINTS:
            raise SmahcInputError("--lam-step", f"--lam-max / --lam-step = {pts:.3g} lambda "
                                  f"points, above the limit of {limits.MAX_LAMBDA_POINTS}")
    for v in _values(get("dT")):
        if v is not None:
            limits.check_temperature_rise(v, "--dT")
    if get("T") is not None:
        limits.check_temperature(get("T"), "--T")
    for name in ("n", "modes", "n_modes"):
        v = get(name)
        if isinstance(v, int) and v > limits.MAX_FE_MODES:
            raise SmahcInputError(_OPTION[name], f"{v} modes is above the limit of "
                                  f"{limits.MAX_FE_MODES}")
    for name in ("workers", "jobs"):
        v = get(name)
        if isinstance(v, int) and v > limits.MAX_PROCESSES:
            raise SmahcInputError(_OPTION[name], f"{v} processes is above the limit of "
                                  f"{limits.MAX_PROCESSES}")
    if get("tol") is not None and get("tol") < limits.MIN_LAMBDA_TOL:
        raise SmahcInputError("--tol", f"{get('tol'):g} is below the limit of "
                              f"{limits.MIN_LAMBDA_TOL:g} (lambda units; a bisection cannot "
                              f"resolve less)")
    if get("rtol") is not None and get("rtol") < limits.MIN_RTOL:
        raise SmahcInputError("--rtol", f"{get('rtol'):g} is below the limit of "
                              f"{limits.MIN_RTOL:g}")
    if get("t_end") is not None and get("dt") is not None:
        runs = len(get("lam")) if isinstance(get("lam"), tuple) else 1
        limits.check_steps(get("t_end"), get("dt"), runs=runs,
                           max_steps=get("max_steps") or limits.MAX_STEPS)

    # optional dependencies, before any work
    command = get("command")
    if get("rrd") is not None:
        require("rerun", "--rrd", "writing a rerun recording")
    if command == "train":
        require(("torch", "stable_baselines3"), "--algo", "training an agent")
    if command == "evaluate" and get("controller") not in _BASELINES:
        require(("torch", "stable_baselines3"), "--controller",
                f"the controller {get('controller')!r}")
    if command == "benchmark":
        names = [c.strip() for c in (get("controllers") or "").split(",") if c.strip()]
        if not names or any(n not in _BASELINES for n in names):
            require(("torch", "stable_baselines3"), "--controllers",
                    "benchmarking trained agents (the default set includes them; "
                    "--controllers none,max,scheduled,feedback needs no extra)")
    if command == "sweep":
        if not get("serial") and get("scheduler") not in (None, "serial"):
            require(("dask", "distributed"), "--scheduler", "a dask sweep")
        elif not get("serial") and get("scheduler") is None:
            require(("dask", "distributed"), "--scheduler",
                    "a parallel sweep (or run it with --serial)")
        if str(get("out") or "").endswith(".nc"):
            require(("xarray", "h5netcdf", "h5py"), "--out", "writing netCDF (or write .csv)")

    # output files: their directory must exist and be writable
    for name in ("rrd", "plot", "csv"):
        if get(name) is not None:
            _check_output_file(get(name), _OPTION[name])
    if get("sweep_plot") is not None:
        _check_output_file(get("sweep_plot"), "--sweep-plot", prefix=True)
    if command in ("reproduce", "train", "benchmark") and get("out") is not None:
        _check_output_dir(get("out"), "--out")


def _check_output_dir(path, field: str) -> None:
    """An output directory: not an existing file; its nearest existing ancestor writable
    (the command creates what is missing)."""
    from pathlib import Path

    p = Path(str(path)).expanduser()
    if not str(path).strip():
        raise SmahcInputError(field, "empty path")
    if p.exists() and not p.is_dir():
        raise SmahcInputError(field, f"'{p}' exists and is not a directory")
    anc = p if p.exists() else next((a for a in p.absolute().parents if a.exists()), None)
    if anc is None or not anc.is_dir():
        raise SmahcInputError(field, f"no directory to create '{p}' in")
    _check_output_file(anc / ".probe", field)
