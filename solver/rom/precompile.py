r"""Warm numba's on-disk cache of the Newmark engines, compiling them in parallel processes.

numba compiles a kernel when it is first called with new argument types, and holds one
process-wide lock while it does: in one process the two engines of
:class:`~solver.rom.integrator.NewmarkStepper` compile one after the other (``"serial"``:
:func:`~solver.rom.newmark.panels_run` and its callees, then ``"lanes"``:
:func:`~solver.rom.lanes.lanes_run`; tens of seconds each from an empty cache, measured in
``docs/performance.md``). :func:`precompile` splits that work over two processes, in two
phases:

1. here, ``"shared"``: the functions more than one part calls (the per-panel coefficients,
   the linearised predictor's setup, the packed coefficients' interpolation, ``E(q)`` and
   the nonlinear force);
   meanwhile a worker process (``python -m solver.rom.precompile``) compiles
   ``"helpers"``: the kernels' callees that call no shared function (the lane kernel's
   helpers, the serial kernel's runs of linear steps);
2. here, the first engine's kernel; meanwhile the worker compiles the other engine's
   kernel.

Each phase waits for both processes (a line on the worker's stdout, one on its stdin), so
every callee is in numba's cache (``cache=True``) before a kernel that calls it compiles,
and every function is compiled by one process only: the processes write disjoint cache
files. After the worker ends its parts load here from the cache in well under a second,
and any process (a sweep, the CLI) loads both engines from it (``NUMBA_CACHE_DIR`` when
set, else next to the sources). Further warm-ups (``extra``) then run here, once every
engine is in the cache: ``smahc compile`` adds the environments' kernel
(:func:`smahc_env.batch.warm_kernels`, which calls the serial engine; this package does
not import the environments itself). The FE model has no numba kernels.

``smahc compile [--engines serial,lanes] [--no-env] [--jobs N] --json`` is the command-line
form.

With ``jobs=1``, or when numba has no writable cache (nothing could be handed over), every
engine compiles in this process, one after the other.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solver.errors import SmahcInputError

__all__ = ["PRECOMPILE_ENGINES", "PrecompileResult", "WarmupPart", "precompile"]

#: the engines :func:`precompile` can warm, in their default order (the first compiles in
#: this process, the other in the worker)
PRECOMPILE_ENGINES: tuple[str, ...] = ("serial", "lanes")


@dataclass(frozen=True)
class WarmupPart:
    """One part of :func:`precompile`.

    Attributes
    ----------
    part : str
        The part: ``"shared"`` (functions more than one part calls), ``"helpers"`` (the
        kernels' callees that call no shared function), ``"serial"`` or ``"lanes"`` (the
        engine's kernel), or the name of one of :func:`precompile`'s ``extra`` parts.
    process : str
        ``"this"`` or ``"worker"`` (where it compiled).
    seconds : float
        Wall time of the part in the process that ran it (s), imports not included.
    compiled : tuple of str
        The numba functions compiled in that part (``module.qualname``); empty when all
        came from the cache.
    load_seconds : float
        For a worker's part: the time to load it here from the cache afterwards (s); 0
        otherwise.
    load_compiled : tuple of str
        Functions that had to be compiled here after all, in that load (empty when the
        cache handed the worker's work over).
    """

    part: str
    process: str
    seconds: float
    compiled: tuple[str, ...]
    load_seconds: float = 0.0
    load_compiled: tuple[str, ...] = ()


@dataclass(frozen=True)
class PrecompileResult:
    """Result of :func:`precompile`.

    Attributes
    ----------
    parts : tuple of WarmupPart
        ``"shared"``, ``"helpers"``, then the engines in the order given, then the
        ``extra`` parts.
    wall_seconds : float
        From the call to the last part loaded here (s).
    jobs : int
        Processes used: 1, or 2 (this one and a worker).
    cache_dir : str or None
        numba's cache directory of the kernels; None when numba cannot cache them (then
        ``jobs`` is 1).
    """

    parts: tuple[WarmupPart, ...]
    wall_seconds: float
    jobs: int
    cache_dir: str | None

    @property
    def compiled_any(self) -> bool:
        """True when some part compiled a function (the cache was not already warm)."""
        return any(p.compiled or p.load_compiled for p in self.parts)


# ------------------------------------------------------------------------------ warm-ups
def _tiny_system():
    """A 3-mode ROM with two temperature nodes: the kernels' argument types, no physics."""
    from solver.rom.system import CubicSystem

    n = 3
    K3 = np.zeros((2, n, n, n, n))
    K3[:, 0, 0, 0, 0] = 1.0
    return CubicSystem(np.eye(n), np.zeros((n, n)), np.zeros(n), [0.0, 1.0],
                       np.stack([np.eye(n)] * 2), None, K3, None)


def _warm_shared(system) -> None:
    """Compile the functions that more than one part calls, with the kernels' own work
    arrays (:meth:`~solver.rom.integrator.NewmarkStepper._work`, the rows the kernels pass):
    the per-panel coefficients, the linearised predictor's setup, the packed coefficients'
    interpolation, ``E(q)`` and the nonlinear force (the serial kernel's, and
    :meth:`~solver.rom.system.CubicSystem.residual_jacobian`'s, which
    :meth:`~solver.rom.system.CubicSystem.consistent_acceleration` calls).

    ``tests/test_precompile.py`` checks that the kernels then compile none of these again:
    a drift of the types here from the kernels' would show there.
    """
    from solver.rom import interp, packed
    from solver.rom import newmark as nm
    from solver.rom.integrator import NewmarkStepper

    n = system.N
    T_grid, K1g, r0g, Kstg, Kbg, M, Aq, pq = system.kernel_arrays()
    kst, A0T, QT, LU, _, A0iT, piv0, vecN, vecX = NewmarkStepper(system, 0.01)._work(0)
    idx, theta, _ = interp.linear_coefficients(0.5, 0.0, 0.0, 0.01, T_grid, K1g, r0g, M, Aq,
                                               pq, A0T, QT, vecN[0])
    nm.linearised_setup(A0T, M, vecN[0], Kbg, idx, theta, LU, piv0, vecN[1], A0iT, vecN[2],
                        QT, vecN[3])
    interp.interpolate_packed(idx, theta, Kstg, kst)
    q = np.ones(n)
    packed.packed_E(kst, q, vecX[0], vecX[1], vecX[2])
    packed.nonlinear_force(kst, A0T, q, vecX[0], vecX[1], vecX[2], vecN[4], vecN[5])
    system.consistent_acceleration(q, np.zeros(n), 0.5)  # compiles nothing more


def _warm_helpers(system) -> None:
    """The kernels' callees that call no shared function: the lane kernel's helpers and the
    serial kernel's runs of linear steps (the worker compiles them while the shared part
    compiles here), with the kernels' own work arrays
    (:meth:`~solver.rom.integrator.NewmarkStepper._lanes_work`, ``_work``)."""
    from solver.rom import lanes as L
    from solver.rom import newmark as nm
    from solver.rom.integrator import NewmarkStepper

    n = system.N
    st = NewmarkStepper(system, 0.01)
    LV, LM, LP, LX, LK, LS, LI, LR = st._lanes_work(0)
    LM[:] = np.eye(n)[:, :, None]  # every matrix the identity: a regular factorisation
    LP[:] = np.arange(n)[:, None]  # no row swaps
    LV[:] = 1.0
    L._interpolate_lanes(LI[L._I_IDX], LS[L._S_TH], system.kernel_arrays()[3], LK, LR)
    L._packed_E_lanes(LK, LV[L._Q], LX[L._X], LX[L._E], LX[L._G2])
    L._residual_lanes(LM[L._A0T], LV[L._D], LX[L._E], LV[L._U], LV[L._QK], LV[L._R])
    L._factor_lanes(LM[L._A0T], LX[L._E], LX[L._G2], LM[L._JT], LP[L._PIVT], LV[L._DINVT],
                    LI[L._I_LUST], LS[L._S_AMAX])
    L._solve_lanes(LM[L._LU], LP[L._PIV], LV[L._DINV], LV[L._R])
    L._linear_step_lanes(LM[L._QT], LV[L._W], LV[L._Q], LV[L._GNEG], LV[L._U])
    _, _, QT, _, _, _, _, vecN, _ = st._work(0)
    rec = np.zeros((1, n))
    nm._linear_steps(vecN[0], vecN[1], vecN[2], QT, vecN[3], vecN[4], vecN[5], 1.0, 1.0,
                     0.01, 1e-10, 1.0, 0.0, 0.0, 1, 0, 0, rec, rec)


def _warm_serial(system) -> None:
    """The serial engine: one-panel integration (recorded), a batch."""
    from solver.rom.integrator import NewmarkStepper

    n = system.N
    st = NewmarkStepper(system, 0.01, engine="serial")
    st.integrate(np.ones(n), np.zeros(n), 0.5, 0.0, 0.0, 3, a0=np.zeros(n), record_every=1)
    st.advance(np.ones((4, n)), np.zeros((4, n)), np.zeros((4, n)), 0.5, 0.0, 0.0, 3)


def _warm_lanes(system) -> None:
    """The lane engine: one group of ``LANES`` panels."""
    from solver.rom.integrator import NewmarkStepper
    from solver.rom.lanes import LANES

    n = system.N
    st = NewmarkStepper(system, 0.01, engine="lanes")
    st.advance(np.ones((LANES, n)), np.zeros((LANES, n)), np.zeros((LANES, n)), 0.5, 0.0,
               0.0, 3)


_WARMUPS: dict[str, Callable] = {"shared": _warm_shared, "helpers": _warm_helpers,
                                 "serial": _warm_serial, "lanes": _warm_lanes}


def _timed(fn: Callable[[], object]) -> tuple[float, tuple[str, ...]]:
    """Run ``fn()`` here: (wall seconds, functions numba compiled meanwhile)."""
    from numba.core import event

    compiled: list[str] = []

    class _Names(event.Listener):
        def on_start(self, ev):
            pass

        def on_end(self, ev):
            f = ev.data["dispatcher"].py_func
            compiled.append(f"{f.__module__}.{f.__qualname__}")

    t0 = time.perf_counter()
    with event.install_listener("numba:compile", _Names()):
        fn()
    return time.perf_counter() - t0, tuple(dict.fromkeys(compiled))


def _timed_part(part: str, system) -> tuple[float, tuple[str, ...]]:
    """:func:`_timed` of the registered warm-up ``part`` on ``system``."""
    return _timed(lambda: _WARMUPS[part](system))


def _cache_dir() -> str | None:
    """numba's cache directory of the Newmark kernels, None if it cannot cache them."""
    from solver.rom import lanes, newmark

    paths = []
    for k in (newmark.panels_run, lanes.lanes_run):
        path = getattr(getattr(k, "_cache", None), "cache_path", None)
        if path is None:
            return None
        paths.append(path)
    try:
        for p in paths:
            Path(p).mkdir(parents=True, exist_ok=True)
            if not os.access(p, os.W_OK):
                return None
    except OSError:
        return None
    return str(paths[0])


# ------------------------------------------------------------------------------ workers
#: in a worker's part list: report the parts before it done (a line on stdout), then wait
#: for a line on stdin (the shared part is in the cache) before the parts after it
BARRIER = ":"


def _start_worker(early: Sequence[str], late: Sequence[str]) -> subprocess.Popen:
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return subprocess.Popen([sys.executable, "-m", "solver.rom.precompile", *early, BARRIER,
                             *late], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _worker_error(proc: subprocess.Popen, err: str, what: str) -> RuntimeError:
    tail = "\n".join((err or "").strip().splitlines()[-15:])
    return RuntimeError(f"precompile: the worker compiling {what} failed (exit status "
                        f"{proc.returncode}):\n{tail}")


def _release(proc: subprocess.Popen, what: str) -> dict:
    """Let the worker go on past its barrier, once it has reported its early parts."""
    line = proc.stdout.readline()
    if not line.strip():  # it died before: its stderr says why
        if proc.poll() is None:
            proc.kill()
        raise _worker_error(proc, proc.communicate()[1], what)
    try:
        proc.stdin.write("go\n")
        proc.stdin.flush()
    except OSError:  # it has died: reported at the end
        pass
    return json.loads(line)


def _finish_worker(proc: subprocess.Popen, what: str) -> dict:
    out, err = proc.communicate()
    lines = out.strip().splitlines()
    if proc.returncode != 0 or not lines:
        raise _worker_error(proc, err, what)
    return json.loads(lines[-1])


def _run_parts(parts: Sequence[str], system) -> list[dict]:
    out = []
    for part in parts:
        secs, compiled = _timed_part(part, system)
        out.append({"part": part, "seconds": secs, "compiled": list(compiled)})
    return out


def _worker_main(argv: Sequence[str]) -> int:
    """``python -m solver.rom.precompile EARLY ... : LATE ...``: one JSON line on stdout
    after the early parts (then wait for a line on stdin), one after the late ones."""
    argv = list(argv)
    if argv.count(BARRIER) != 1 or any(p not in _WARMUPS for p in argv if p != BARRIER):
        print(f"usage: python -m solver.rom.precompile PART ... {BARRIER} PART ... "
              f"(PART in {', '.join(_WARMUPS)})", file=sys.stderr)
        return 2
    cut = argv.index(BARRIER)
    system = _tiny_system()
    print(json.dumps({"parts": _run_parts(argv[:cut], system)}), flush=True)
    sys.stdin.readline()  # EOF (the parent died) also goes on
    print(json.dumps({"parts": _run_parts(argv[cut + 1:], system)}), flush=True)
    return 0


# ------------------------------------------------------------------------------ entry
def precompile(engines: Sequence[str] = PRECOMPILE_ENGINES, *, jobs: int | None = None,
               progress: Callable[[str], None] | None = None,
               extra: Sequence[tuple[str, Callable[[], object]]] = ()) -> PrecompileResult:
    """Compile the Newmark engines into numba's cache, in parallel processes.

    With two processes: here ``"shared"`` (the functions more than one part calls) while a
    worker compiles ``"helpers"`` (the kernels' callees that call no shared function); then
    here the first engine's kernel while the worker compiles the other's, which then loads
    here from the cache. With one: all of them here, in that order. Then, here, the
    ``extra`` warm-ups (e.g. ``smahc compile``'s environment kernels, which call the serial
    engine: :func:`smahc_env.batch.warm_kernels`), once every engine is in the cache.

    Parameters
    ----------
    engines : sequence of str
        A non-empty subset of :data:`PRECOMPILE_ENGINES`; the first compiles here.
    jobs : int, optional
        Processes, at least 1 (default: ``min(len(engines), os.cpu_count())``; at most
        ``min(2, len(engines))`` are used).
    progress : callable, optional
        Called with a one-line message as each part starts and ends.
    extra : sequence of (str, callable), optional
        Further parts ``(name, fn)``: ``fn()`` runs here after the engines, in order, each
        reported as a part ``name`` (distinct names, none of the engines' or ``"shared"``,
        ``"helpers"``).

    Returns
    -------
    PrecompileResult
        Per part, where it compiled, its time and the functions compiled (empty tuples
        everywhere when the cache was already warm).

    Raises
    ------
    SmahcInputError
        An unknown or repeated engine, an empty list, ``jobs < 1``, or an ``extra`` entry
        that is not a (new name, callable) pair.
    RuntimeError
        The worker process failed (its last lines of stderr are in the message).
    """
    engines = (engines,) if isinstance(engines, str) else tuple(engines)
    bad = [e for e in engines if e not in PRECOMPILE_ENGINES]
    if not engines or bad or len(set(engines)) != len(engines):
        raise SmahcInputError("engines", f"expected distinct names among "
                                         f"{', '.join(PRECOMPILE_ENGINES)}, got "
                                         f"{list(engines)}")
    if jobs is None:
        jobs = min(len(engines), os.cpu_count() or 1)
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise SmahcInputError("jobs", f"expected an integer >= 1, got {jobs!r}")
    extra = tuple(extra)
    extra_names = [e[0] if isinstance(e, tuple) and len(e) == 2 and isinstance(e[0], str)
                   and callable(e[1]) else None for e in extra]
    if (None in extra_names or len(set(extra_names)) != len(extra_names)
            or set(extra_names) & set(_WARMUPS)):
        raise SmahcInputError("extra", f"expected (name, callable) pairs with distinct names "
                                       f"other than {', '.join(_WARMUPS)}, got {list(extra)!r}")
    say = progress or (lambda msg: None)

    t0 = time.perf_counter()
    system = _tiny_system()  # imports the kernels' modules: their cache checks run here
    cache = _cache_dir()
    jobs = 1 if cache is None else int(min(jobs, 2, len(engines)))
    if jobs == 1:
        local, early, late = ["shared", "helpers", *engines], [], []
    else:
        local, early, late = ["shared", engines[0]], ["helpers"], list(engines[1:])
    proc = None
    what = " + ".join(early + late)
    if early:
        say(f"{' + '.join(early)}, then {' + '.join(late)}: compiling in a worker process")
        proc = _start_worker(early, late)
    done: list[WarmupPart] = []
    remote: list[dict] = []
    try:
        for i, part in enumerate(local):
            say(f"{part}: compiling here")
            secs, names = _timed_part(part, system)
            done.append(WarmupPart(part, "this", secs, names))
            say(f"{part}: done in {secs:.1f} s")
            if i == 0 and proc is not None:  # shared is in the cache; wait for the helpers
                remote += _release(proc, what)["parts"]
                say(f"{' + '.join(early)}: done in the worker")
        if proc is not None:
            remote += _finish_worker(proc, what)["parts"]
            say(f"{' + '.join(late)}: done in the worker; loading here")
            for r in remote:
                load, load_names = _timed_part(r["part"], system)
                done.append(WarmupPart(r["part"], "worker", float(r["seconds"]),
                                       tuple(r["compiled"]), load, load_names))
        for name, fn in extra:  # every engine is in the cache now
            say(f"{name}: compiling here")
            secs, compiled = _timed(fn)
            done.append(WarmupPart(name, "this", secs, compiled))
            say(f"{name}: done in {secs:.1f} s")
    finally:
        if proc is not None and proc.poll() is None:  # after an error: leave no worker
            proc.kill()
            proc.communicate()
    order = {e: i for i, e in enumerate(("shared", "helpers", *engines, *extra_names))}
    done.sort(key=lambda p: order[p.part])
    return PrecompileResult(tuple(done), time.perf_counter() - t0, jobs, cache)


if __name__ == "__main__":
    sys.exit(_worker_main(sys.argv[1:]))
