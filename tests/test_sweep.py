"""Tests of ``smahc sweep`` and :mod:`smahc.sweep` (dask.distributed orchestration).

Tiny meshes (``mesh.nx = mesh.ny = 4``) on the flat SMAHC plate keep each task well under
a second. What is checked: typing and up-front validation of the parameters, task keys,
identical results from the serial run, a LocalCluster of 2 worker processes and an
external scheduler, and resume after a killed run (only the missing tasks recomputed, the
final file equal to an uninterrupted run's).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from smahc import sweep as S
from smahc.cli import main
from solver.errors import ConfigError, SmahcInputError

BASE = "paper-smahc-plate"
TINY = ["mesh.nx=4", "mesh.ny=4"]
DT = [0.0, 20.0, 40.0]


def _plan(params=("sma.prestrain=0.03,0.05",), dT=DT, **kw):
    return S.plan_sweep(BASE, [*TINY, *params], dT, **kw)


def _same(a: S.SweepResult, b: S.SweepResult) -> None:
    for v in S.VARIABLES:
        np.testing.assert_array_equal(a.array(v), b.array(v), err_msg=v)  # NaN == NaN here
    assert (a.array("status") == b.array("status")).all()


# ------------------------------------------------------------------------- parameters
def test_parse_param_types_follow_the_keys():
    """Values are typed by the key: int for mesh.nx, float for panel.H_over_h, str for
    panel.boundary; sma.* on a composite base takes the SMA preset's (float) type."""
    from solver.config import load_config

    comp = load_config("paper-plate")
    assert S.parse_param("mesh.nx=4,8", comp).values == (4, 8)
    p = S.parse_param("panel.H_over_h=0,1,3", comp)
    assert p.values == (0.0, 1.0, 3.0) and all(isinstance(v, float) for v in p.values)
    assert S.parse_param("panel.boundary=clamped,simply_supported", comp).values == (
        "clamped", "simply_supported")
    v = S.parse_param("sma.volume_fraction=0,0.1", comp).values
    assert v == (0.0, 0.1) and isinstance(v[0], float)


@pytest.mark.parametrize("text, field", [
    ("mesh.nx", "--param"),                 # no '='
    ("mesh.nx=4.5", "--param mesh.nx"),     # not an integer
    ("panel.H_over_h=1,,2", "--param panel.H_over_h"),
    ("panel.H_over_h=1,1", "--param panel.H_over_h"),
    ("panel.H_over_h=nan", "--param panel.H_over_h"),
    ("laminate.layup=0,90", "--param laminate.layup"),
])
def test_parse_param_refuses_bad_input(text, field):
    """Each malformed parameter raises one SmahcInputError naming the field."""
    from solver.config import load_config

    with pytest.raises(SmahcInputError) as exc:
        S.parse_param(text, load_config(BASE))
    assert exc.value.field == field


@pytest.mark.parametrize("dT, flutter, field", [
    (["a"], {}, "--dT"),                      # not a number
    ([0.0, float("nan")], {}, "--dT"),        # not finite
    ([], {}, "--dT"),                         # empty
    ("10", {}, "--dT"),                       # a string, not a sequence
    ([0.0], {"n_modes": 2.5}, "--n-modes"),   # not an integer
    ([0.0], {"lam_step": -50}, "--lam-step"),
    ([0.0], {"lam_max": "x"}, "--lam-max"),
    ([0.0], {"tol": 0}, "--tol"),
])
def test_plan_sweep_refuses_bad_temperatures_and_options(dT, flutter, field):
    """Bad temperatures and flutter options raise one SmahcInputError naming the field
    (Python API: the CLI's argparse types never get this far), before any work."""
    with pytest.raises(SmahcInputError) as exc:
        S.plan_sweep(BASE, ["panel.H_over_h=0,1"], dT, **flutter)
    assert exc.value.field == field


def test_every_combination_is_validated_before_any_work(tmp_path, capsys):
    """A prestrain that no recovery table covers fails in plan_sweep (ConfigError naming
    sma.prestrain and the combination); the CLI exits 2 and writes nothing."""
    with pytest.raises(ConfigError) as exc:
        _plan(("sma.prestrain=0.03,0.9",))
    assert exc.value.key == "sma.prestrain" and "0.9" in str(exc.value)
    out = tmp_path / "x.nc"
    rc = main(["sweep", BASE, *sum((["--param", p] for p in TINY), []), "--param",
               "sma.prestrain=0.03,0.9", "--dT", "0", "--out", str(out), "--serial"])
    assert rc == 2
    assert "sma.prestrain" in capsys.readouterr().err
    assert not out.exists() and not S.parts_dir(out).exists()


@pytest.mark.parametrize("args, field", [
    (["--out", "x.txt", "--serial"], "--out"),
    (["--out", "no/such/dir/x.nc", "--serial"], "--out"),
    (["--out", "x.nc", "--serial", "--scheduler", "tcp://127.0.0.1:1"], "--serial"),
])
def test_cli_refuses_bad_outputs_and_schedulers(args, field, capsys, tmp_path, monkeypatch):
    """Bad suffix, missing directory, conflicting scheduler options: exit 2, one line
    naming the option."""
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", BASE, "--param", "mesh.nx=4", "--dT", "0", *args]) == 2
    err = capsys.readouterr().err
    assert field in err and err.count("\n") == 1


def test_task_keys_hash_the_physics_and_the_definition():
    """Keys are deterministic, differ between tasks and with the dT list or the flutter
    options, and do not depend on the configuration's name (config_hash excludes it)."""
    a, b = _plan(), _plan()
    assert [t.key for t in a.tasks] == [t.key for t in b.tasks]
    assert len({t.key for t in a.tasks}) == len(a.tasks) == 2
    assert not ({t.key for t in _plan(dT=[0.0, 20.0]).tasks} & {t.key for t in a.tasks})
    assert not ({t.key for t in _plan(tol=0.2).tasks} & {t.key for t in a.tasks})
    from solver.config import load_config, with_overrides

    renamed = load_config({**load_config(BASE).to_dict(), "name": "other"})
    c = S.plan_sweep(with_overrides(renamed, {}), [*TINY, "sma.prestrain=0.03,0.05"], DT)
    assert [t.key for t in c.tasks] == [t.key for t in a.tasks]


# ------------------------------------------------------------------------- execution
def test_serial_sweep_matches_the_library_and_writes_csv(tmp_path):
    """Each task equals a direct solver.series.boundary_series call on the same
    configuration (consistency); the CSV is tidy: one row per (combination, dT)."""
    from solver.series import boundary_series

    plan = _plan()
    res = S.run_sweep(plan, tmp_path / "s.csv", scheduler="serial", progress=False)
    assert res.computed == 2 and res.resumed == 0
    direct = boundary_series(plan.tasks[1].config, DT, criterion="damped", n_modes=4)
    np.testing.assert_array_equal(res.array("lambda_cr_damped")[0, 0, 1], direct.lambda_cr_damped)
    assert tuple(res.array("status")[0, 0, 1]) == direct.status
    rows = S.read_result(tmp_path / "s.csv")
    assert len(rows) == 2 * len(DT)
    assert list(rows[0]) == ["mesh.nx", "mesh.ny", "sma.prestrain", "dT", *S.VARIABLES,
                             "status", "intervals"]
    # issue 20: each point's intervals (JSON) are those of the direct call
    assert [json.loads(r["intervals"]) for r in rows[len(DT):]] == [list(v) for v in
                                                                    direct.intervals]


@pytest.mark.slow
def test_local_cluster_gives_the_serial_results(tmp_path):
    """A LocalCluster with 2 worker processes (1 thread each) gives bit-identical results
    to the serial run, computed in other processes; the netCDF file carries the
    coordinates and the counters."""
    plan = _plan(("sma.prestrain=0.03,0.05", "sma.volume_fraction=0.1,0.15"))
    ser = S.run_sweep(plan, tmp_path / "serial.nc", scheduler="serial", progress=False)
    dist = S.run_sweep(plan, tmp_path / "local.nc", scheduler="local", workers=2,
                       progress=False)
    _same(ser, dist)
    assert {r["pid"] for r in dist.results}.isdisjoint({os.getpid()})
    ds = S.read_result(tmp_path / "local.nc")
    assert ds.sizes == {"mesh.nx": 1, "mesh.ny": 1, "sma.prestrain": 2,
                        "sma.volume_fraction": 2, "dT": 3}
    np.testing.assert_array_equal(ds["lambda_cr"].values, ser.array("lambda_cr"))
    assert ds.attrs["computed_tasks"] == 4 and ds.attrs["resumed_tasks"] == 0
    assert ds.attrs["scheduler"] == "local"


@pytest.mark.slow
def test_external_scheduler_address(tmp_path, capsys):
    """A real scheduler with 2 worker processes started here (distributed.LocalCluster),
    its address passed to the CLI as --scheduler: the sweep runs there and equals the
    serial run."""
    import logging

    from distributed import LocalCluster

    plan = _plan()
    ser = S.run_sweep(plan, None, scheduler="serial", progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        out = tmp_path / "ext.nc"
        rc = main(["sweep", BASE, *sum((["--param", p] for p in TINY), []), "--param",
                   "sma.prestrain=0.03,0.05", "--dT", "0,20,40", "--out", str(out),
                   "--scheduler", cluster.scheduler_address, "--json"])
        assert rc == 0
        summary = json.loads(capsys.readouterr().out)
        from distributed import Client

        with Client(cluster) as client:
            worker_pids = set(client.run(os.getpid).values())
    assert summary["computed"] == 2 and summary["scheduler"] == cluster.scheduler_address
    ds = S.read_result(out)
    for v in S.VARIABLES:
        np.testing.assert_array_equal(ds[v].values, ser.array(v))
    parts = [json.loads(p.read_text()) for p in S.parts_dir(out).glob("*.json")]
    assert {p["result"]["pid"] for p in parts} <= worker_pids


def test_resume_loads_parts_and_ignores_bad_ones(tmp_path):
    """A rerun loads every finished part (nothing recomputed); a corrupt part and a part
    whose content does not match its task are recomputed; temporary files are ignored."""
    plan = _plan()
    out = tmp_path / "r.nc"
    first = S.run_sweep(plan, out, scheduler="serial", progress=False)
    again = S.run_sweep(plan, out, scheduler="serial", progress=False)
    assert (again.computed, again.resumed) == (0, 2)
    _same(first, again)
    parts = S.parts_dir(out)
    k0, k1 = (t.key for t in plan.tasks)
    (parts / f"{k0}.json").write_text("{not json")
    doc = json.loads((parts / f"{k1}.json").read_text())
    doc["task"]["dT"] = [0.0]
    (parts / f"{k1}.json").write_text(json.dumps(doc))
    (parts / f".{k0}.json.abc.tmp").write_text("partial")
    third = S.run_sweep(plan, out, scheduler="serial", progress=False)
    assert (third.computed, third.resumed) == (2, 0)
    assert any("unreadable" in m for m in third.log)
    assert any("does not match" in m for m in third.log)
    _same(first, third)
    fresh = S.run_sweep(plan, out, scheduler="serial", progress=False, resume=False)
    assert fresh.computed == 2


@pytest.mark.slow
def test_killed_sweep_resumes_with_only_the_missing_tasks(tmp_path):
    """Run the CLI in a subprocess, SIGKILL it after the first part file appears, rerun:
    the counters show that exactly the missing tasks were computed (computed = n - k,
    resumed = k) and the final file equals an uninterrupted run's."""
    params = [*TINY, "sma.prestrain=0.03,0.05", "sma.volume_fraction=0.1,0.15,0.2"]
    out = tmp_path / "k.nc"
    args = ["sweep", BASE, *sum((["--param", p] for p in params), []), "--dT", "0,20,40",
            "--out", str(out), "--serial", "--json"]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "smahc.cli", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            cwd=Path(__file__).resolve().parents[1])
    parts = S.parts_dir(out)

    def finished():
        return sorted(p for p in parts.glob("*.json") if not p.name.startswith("."))

    deadline = time.monotonic() + 120
    try:
        while not finished() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    k = len(finished())
    n = 6
    assert 1 <= k < n, f"{k} of {n} parts before the kill"
    assert not out.exists()
    plan = S.plan_sweep(BASE, params, [0.0, 20.0, 40.0])
    resumed = S.run_sweep(plan, out, scheduler="serial", progress=False)
    assert (resumed.computed, resumed.resumed) == (n - k, k)
    ds = S.read_result(out)
    assert (ds.attrs["computed_tasks"], ds.attrs["resumed_tasks"]) == (n - k, k)
    clean = S.run_sweep(plan, tmp_path / "clean.nc", scheduler="serial", progress=False)
    _same(clean, resumed)
    ds_clean = S.read_result(tmp_path / "clean.nc")
    for v in (*S.VARIABLES, "status"):
        np.testing.assert_array_equal(ds[v].values, ds_clean[v].values)
