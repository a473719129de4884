"""Parallel warm-up of numba's cache (solver.rom.precompile, ``smahc compile``).

The reference for "warm" is numba's own compile events (numba.core.event): after
``smahc compile``, a fresh process running the usual workflows (consistent acceleration,
one-panel integration, a small batch on the serial engine, a large one on the lane engine,
the single environment and a threaded vector environment) must compile none of the
project's functions. The parts (here and in the worker) must
compile disjoint sets of functions (so no two processes write one cache file).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from smahc.cli import main
from solver.errors import SmahcInputError
from solver.rom.precompile import precompile

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("engines, jobs, field", [
    ((), None, "engines"),
    (("serial", "bogus"), None, "engines"),
    (("lanes", "lanes"), None, "engines"),
    (("serial",), 0, "jobs"),
    (("serial",), True, "jobs"),
    (("serial",), 1.5, "jobs"),
])
def test_precompile_rejects_bad_input(engines, jobs, field):
    """Validation happens before anything compiles: one error naming the field."""
    with pytest.raises(SmahcInputError) as e:
        precompile(engines, jobs=jobs)
    assert e.value.field == field


@pytest.mark.parametrize("extra", [
    [("env", print, "x")],  # not a pair
    [(3, print)],  # name not a str
    [("env", "print")],  # not callable
    [("env", print), ("env", print)],  # repeated
    [("serial", print)],  # an engine's name
    [("shared", print)],  # a built-in part's name
    ["env"],
])
def test_precompile_rejects_bad_extra_parts(extra):
    """``extra`` must be (new name, callable) pairs; checked before anything compiles (the
    callables here would fail the test if run)."""
    def boom():
        raise AssertionError("ran")

    extra = [tuple(boom if x is print else x for x in e) if isinstance(e, tuple) else e
             for e in extra]
    with pytest.raises(SmahcInputError) as e:
        precompile(("serial",), jobs=1, extra=extra)
    assert e.value.field == "extra"


@pytest.mark.parametrize("argv", [["--engines", "serial,bogus"], ["--engines", ""],
                                  ["--jobs", "0"], ["--engines", "lanes,lanes"]])
def test_compile_cli_bad_arguments(capsys, argv):
    """Exit status 2, one stderr line, nothing on stdout."""
    assert main(["compile", *argv, "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and len(cap.err.strip().splitlines()) == 1


_WORKFLOW = textwrap.dedent("""
    import json, sys
    import numpy as np
    from numba.core import event
    compiled = []

    class Names(event.Listener):
        def on_start(self, ev):
            pass

        def on_end(self, ev):
            f = ev.data["dispatcher"].py_func
            compiled.append(f.__module__ + "." + f.__qualname__)

    event.register("numba:compile", Names())
    from solver.rom.integrator import NewmarkStepper
    from solver.rom.system import CubicSystem
    n, nT = 6, 4
    rng = np.random.default_rng(0)
    K1 = np.stack([np.diag(30.0 * np.arange(1, n + 1) ** 1.3) ** 2] * nT)
    K3 = np.zeros((nT, n, n, n, n)); K3[:, 0, 0, 0, 0] = 50.0
    s = CubicSystem(np.eye(n), 0.1 * rng.standard_normal((n, n)), np.zeros(n),
                    np.linspace(20.0, 80.0, nT), K1, None, K3, None)
    st = NewmarkStepper(s, 0.004)
    res = st.integrate(0.1 * np.ones(n), np.zeros(n), 37.0, 100.0, 0.01, 50, record_every=5)
    for B in (4, 64):  # auto: serial engine below 64 panels, lanes from 64
        q = 0.1 * rng.standard_normal((B, n)); v = np.zeros((B, n))
        a = s.consistent_acceleration(q, v, 37.0, 100.0, 0.01)
        info = st.advance(q, v, a, 37.0, 100.0, 0.01, 50)
    import smahc_env  # noqa: F401
    from smahc_env.env import PanelFlutterEnv
    from smahc_env.vector_env import PanelFlutterVectorEnv
    kw = dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, table={"dT": (0.0, 20.0)},
              T_max=35.0, episode_time=0.1, cache=False)
    single = PanelFlutterEnv(**kw)
    single.reset(seed=0)
    single.step(np.array([0.5], dtype=np.float32))
    vec = PanelFlutterVectorEnv(num_envs=3, **kw)  # threaded
    vec.reset(seed=0)
    for _ in range(3):
        vec.step(np.zeros((3, 1), dtype=np.float32))
    ok = bool(res.converged and info.all_ok and vec.core.parallel)
    print(json.dumps({"compiled": compiled, "ok": ok}))
""")


def _run(args, env, timeout=600):
    p = subprocess.run(args, env=env, capture_output=True, text=True, timeout=timeout,
                       cwd=REPO)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def _ours(names):
    return {n for n in names if n.startswith(("solver.", "smahc_env."))}


@pytest.mark.slow
def test_compile_warms_every_engine_for_a_fresh_process(tmp_path):
    """``smahc compile --json`` on an empty cache (``NUMBA_CACHE_DIR`` = a new directory):

    * it compiles, in two processes; the parts' sets of project functions are disjoint,
      and the engines' parts compile their kernel only (``panels_run``, ``lanes_run``):
      the shared and helper parts compiled every callee with the argument types the
      kernels pass (else a kernel would compile its own specialisation, possibly in both
      processes at once); loading the worker's parts here compiles nothing; the
      environments' part (``env``, here, last) compiles their kernel ``_step`` and its
      own callees but no Newmark function: the environment calls the serial engine with
      the engine's own argument types (one specialisation for both);
    * a fresh process running the usual workflows then compiles none of the project's
      functions (the warm-up produced exactly the specialisations they use);
    * a second ``smahc compile`` finds everything in the cache; ``--no-env`` leaves the
      environments' part out.
    """
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"),
               PYTHONPATH=os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH"))
                                          if p))
    cli = [sys.executable, "-m", "smahc.cli", "compile", "--jobs", "2", "--json"]
    first = _run(cli, env)
    assert first["compiled_any"] and first["jobs"] == 2
    parts = {p["part"]: p for p in first["parts"]}
    assert list(parts) == ["shared", "helpers", "serial", "lanes", "env"]
    assert parts["shared"]["process"] == parts["serial"]["process"] == "this"
    assert parts["env"]["process"] == "this"
    assert parts["helpers"]["process"] == parts["lanes"]["process"] == "worker"
    sets = {k: _ours(p["compiled"]) for k, p in parts.items()}
    for a in sets:
        for b in sets:
            assert a == b or not (sets[a] & sets[b]), (a, b, sets[a] & sets[b])
    assert sets["serial"] == {"solver.rom.newmark.panels_run"}
    assert sets["lanes"] == {"solver.rom.lanes.lanes_run"}
    assert "smahc_env.kernel._step" in sets["env"]
    assert all(n.startswith("smahc_env.") for n in sets["env"]), sets["env"]
    assert all(not _ours(p["load_compiled"]) for p in first["parts"])

    work = _run([sys.executable, "-c", _WORKFLOW], env)
    assert work["ok"]
    assert not _ours(work["compiled"]), work["compiled"]

    again = _run(cli, env)
    assert not again["compiled_any"]
    assert [p["part"] for p in _run([*cli, "--no-env"], env)["parts"]][-1] == "lanes"


def test_a_failing_worker_is_reported(monkeypatch):
    """A worker that dies (here: exits 3 after writing to stderr) gives one RuntimeError
    with its exit status and stderr, not a hang or a JSON error; nothing is left running."""
    import solver.rom.precompile as pc

    started = []

    def dying_worker(early, late):
        p = subprocess.Popen([sys.executable, "-c",
                              "import sys; sys.stderr.write('worker boom\\n'); sys.exit(3)"],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        started.append(p)
        return p

    monkeypatch.setattr(pc, "_start_worker", dying_worker)
    monkeypatch.setattr(pc, "_cache_dir", lambda: "somewhere")  # as if numba could cache
    with pytest.raises(RuntimeError, match=r"(?s)exit status 3.*worker boom"):
        pc.precompile(jobs=2)
    assert started and started[0].poll() == 3
