"""Resource limits and missing optional dependencies: one line, exit status 2 (issue 24).

The three probes of the issue run through the real entry point (a new interpreter, its
real exit status); the rest in process (:func:`fuzz_support.run_cli`).
"""

from __future__ import annotations

import json

import pytest
from fuzz_support import check_outcome, run_cli, run_subprocess

from solver import limits
from solver.config import load_config
from solver.errors import ConfigError, MissingDependencyError, SmahcInputError

BIG_MESH = """name = "big"
[panel]
a = 0.3
b = 0.3
h = 0.001
[laminate]
layup = [0, 90, 90, 0]
material = "graphite_epoxy"
[mesh]
nx = {nx}
ny = {ny}
{extra}
"""


def _one_error_line(proc) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1, proc.stderr
    return lines[0]


# ---------------------------------------------------------------------- the issue's cases
def test_issue_case_huge_lambda_subprocess():
    """``smahc simulate paper-plate --dT 0 --lam 1e308 --json``: was a numpy ValueError
    traceback from linspace (exit 1)."""
    p = run_subprocess(["simulate", "paper-plate", "--dT", "0", "--lam", "1e308", "--json"])
    assert p.returncode == 2
    assert p.stdout == ""
    line = _one_error_line(p)
    assert "--lam" in line and "100000" in line


def test_issue_case_huge_mesh_subprocess(tmp_path):
    """``[mesh] nx = ny = 100000`` under ``smahc modes``: was a 74.5 GiB MemoryError."""
    cfg = tmp_path / "big.toml"
    cfg.write_text(BIG_MESH.format(nx=100000, ny=100000, extra=""))
    p = run_subprocess(["modes", cfg, "--json"])
    assert p.returncode == 2 and p.stdout == ""
    line = _one_error_line(p)
    assert "mesh.nx" in line and "max_elements" in line and str(limits.MAX_ELEMENTS) in line


def test_issue_case_rrd_without_viz_subprocess(tmp_path):
    """``smahc simulate ... --rrd F.rrd`` without the viz extra (``rerun`` blocked in
    ``sys.modules``): was an ImportError traceback; now the extra is named, nothing is
    computed and no file is written."""
    out = tmp_path / "F.rrd"
    p = run_subprocess(["simulate", "paper-plate", "--lam", "300", "--rrd", out],
                       pre="sys.modules['rerun'] = None")
    assert p.returncode == 2
    line = _one_error_line(p)
    assert "--rrd" in line and "pip install 'smahc[viz]'" in line
    assert not out.exists() and list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------- mesh and memory
def test_mesh_limit_can_be_raised_by_config_key():
    base = json.loads(json.dumps({"panel": {"a": 0.3, "b": 0.3, "h": 1e-3},
                                  "laminate": {"layup": [0, 90, 90, 0]}}))
    with pytest.raises(ConfigError, match=r"mesh.nx.*4097 elements.*max_elements"):
        load_config({**base, "mesh": {"nx": 4097, "ny": 1}})
    cfg = load_config({**base, "mesh": {"nx": 4097, "ny": 1, "max_elements": 5000}})
    assert cfg.mesh.nx * cfg.mesh.ny == 4097
    # a limit, not physics: the hash ignores it
    small = load_config({**base, "mesh": {"nx": 4, "ny": 4}})
    raised = load_config({**base, "mesh": {"nx": 4, "ny": 4, "max_elements": 10**6}})
    assert small.config_hash() == raised.config_hash()
    assert raised.to_dict()["mesh"]["max_elements"] == 10**6
    assert "max_elements" not in small.to_dict()["mesh"]
    with pytest.raises(ConfigError, match="mesh.max_elements"):
        load_config({**base, "mesh": {"max_elements": 0}})


def test_memory_estimate_refuses_what_does_not_fit(tmp_path):
    """A raised mesh limit still meets the memory check, before any allocation (the
    1000 x 1000 mesh would need ~1e6 GiB; the message names both figures)."""
    cfg = tmp_path / "big.toml"
    cfg.write_text(BIG_MESH.format(nx=1000, ny=1000, extra="max_elements = 1000000"))
    rc, out, err = run_cli(["modes", cfg, "--json"])
    check_outcome("limits", ["--json"], rc, out, err)
    assert rc == 2 and "GiB of memory" in err and "available" in err


def test_memory_estimate_against_measured_peak():
    """The estimate is an upper bound of the measured peak (tracemalloc) of building a
    16 x 16 model and one tangent assembly, and within 20x of it (not absurd)."""
    import tracemalloc

    from solver.model import build_model, internal_force

    tracemalloc.start()
    try:
        m = build_model("paper-plate", nx=16, ny=16)
        internal_force(m, m.zeros(), 10.0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    est = limits.fe_memory_estimate(16, 16, "bicubic", 4)
    assert peak < est.assembly + est.banded < 20 * peak
    assert est.n_b >= m.n_b and est.n_m >= m.n_m


def test_check_fe_memory_with_given_available():
    limits.check_fe_memory(8, 8, available=2**30)
    with pytest.raises(ConfigError, match="mesh.*GiB"):
        limits.check_fe_memory(8, 8, available=1000)


# ---------------------------------------------------------------------- scalar limits
@pytest.mark.parametrize("argv, field", [
    (["simulate", "paper-plate", "--lam", "2e5"], "--lam"),
    (["modes", "paper-plate", "--lam", "-1e6"], "--lam"),
    (["lco", "paper-plate", "--lam", "0:1e6:1e5"], "--lam"),
    (["flutter", "paper-plate", "--lam-max", "1e9"], "--lam-max"),
    (["sweep", "paper-plate", "--dT", "0", "--out", "x.csv", "--serial", "--lam-step",
      "1e-3"], "--lam-step"),
    (["modes", "paper-plate", "--dT", "5000"], "--dT"),
    (["static", "paper-plate", "--dT", "0,10,1e4"], "--dT"),
    (["laminate", "paper-plate", "--T", "-300"], "--T"),
    (["modes", "paper-plate", "--n", "100000"], "--n"),
    (["flutter", "paper-plate", "--modes", "1000"], "--modes"),
    (["sweep", "paper-plate", "--dT", "0", "--out", "x.csv", "--workers", "1000"],
     "--workers"),
    (["reproduce", "--jobs", "1000"], "--jobs"),
    (["flutter", "paper-plate", "--tol", "1e-300"], "--tol"),
    (["validate", "paper-plate", "--rtol", "1e-300"], "--rtol"),
    (["simulate", "paper-plate", "--lam", "100", "--t-end", "1e4"], "--max-steps"),
    (["lco", "paper-plate", "--lam", "0:1000:1", "--t-end", "10"], "--max-steps"),
    (["simulate", "paper-plate", "--lam", "100", "--t-end", "1", "--dt", "1e-8",
      "--max-steps", "1000"], "--max-steps"),
])
def test_limits_one_line_exit_2(argv, field, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run_cli([*argv, "--json"])
    check_outcome("limits", [*argv, "--json"], rc, out, err, workdir=tmp_path)
    assert rc == 2, err
    assert field in err, err
    assert list(tmp_path.iterdir()) == []


def test_max_steps_raises_the_limit():
    """``--max-steps`` is accepted by the time-integration commands (the preflight then
    lets 3e6 steps through; the command itself is not run here)."""
    from smahc.cli import build_parser
    from smahc.commands import preflight

    args = build_parser().parse_args(["simulate", "paper-plate", "--lam", "100", "--t-end",
                                      "300", "--max-steps", "3000001"])
    preflight(args)
    args.max_steps = 2_999_999
    with pytest.raises(SmahcInputError, match="--max-steps"):
        preflight(args)
    assert limits.check_steps(1.0, 1e-4) == 10_000


# ---------------------------------------------------------------------- optional deps
@pytest.mark.parametrize("argv, blocked, extra", [
    (["simulate", "paper-plate", "--lam", "300", "--rrd", "x.rrd"], "rerun", "viz"),
    (["evaluate", "--controller", "none", "--episodes", "1", "--rrd", "x.rrd"], "rerun",
     "viz"),
    (["train", "--algo", "ppo", "--out", "d"], "torch", "rl"),
    (["train", "--algo", "sac", "--out", "d"], "stable_baselines3", "rl"),
    (["evaluate", "--controller", "ppo-default", "--episodes", "1"], "torch", "rl"),
    (["benchmark", "--out", "b", "--episodes", "1"], "torch", "rl"),
    (["benchmark", "--out", "b", "--controllers", "none,sac-default"], "stable_baselines3",
     "rl"),
    (["sweep", "paper-plate", "--dT", "0", "--out", "s.csv"], "distributed", "sweep"),
    (["sweep", "paper-plate", "--dT", "0", "--out", "s.nc", "--serial"], "xarray", "sweep"),
    (["sweep", "paper-plate", "--dT", "0", "--out", "s.nc", "--serial"], "h5netcdf", "sweep"),
])
def test_missing_extra_one_line(argv, blocked, extra, tmp_path, monkeypatch):
    """Each option that needs an extra, with the extra's module blocked in sys.modules."""
    import sys

    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, blocked, None)
    rc, out, err = run_cli([*argv, "--json"])
    check_outcome("limits", [*argv, "--json"], rc, out, err, workdir=tmp_path)
    assert rc == 2 and f"pip install 'smahc[{extra}]'" in err, err
    assert list(tmp_path.iterdir()) == []


def test_import_error_deep_inside_names_the_extra(monkeypatch):
    """An ImportError of an optional module raised while a command runs (past the
    preflight), directly or wrapped (the viz package's message), is one line and exit 2;
    an ImportError of any other module is a bug and still propagates."""
    from solver.optional import missing_dependency

    def wrapped():  # as smahc_env.viz does: a message of its own, the cause chained
        inner = ModuleNotFoundError("No module named 'rerun'", name="rerun")
        raise ImportError("rerun-sdk is not installed: pip install 'smahc[viz]'") from inner

    with pytest.raises(ImportError) as ei:
        wrapped()
    m = missing_dependency(ei.value)
    assert isinstance(m, MissingDependencyError) and m.extra == "viz"
    assert missing_dependency(ModuleNotFoundError("x", name="numpyy")) is None

    def boom(args):
        raise ModuleNotFoundError("No module named 'torch'", name="torch")

    import smahc.cli as cli

    parser = cli.build_parser()
    parser._subparsers._group_actions[0].choices["presets"].set_defaults(func=boom)
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    rc, out, err = run_cli(["presets", "--json"])
    assert rc == 2 and "smahc[rl]" in err and out == ""

    def bug(args):
        raise ModuleNotFoundError("No module named 'numpyy'", name="numpyy")

    parser._subparsers._group_actions[0].choices["presets"].set_defaults(func=bug)
    rc, out, err = run_cli(["presets"])
    assert rc == -1 and "numpyy" in err  # a traceback: not hidden


def test_output_directory_checked_before_work(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for argv, field in [
        (["simulate", "paper-plate", "--lam", "300", "--rrd", "no/such/dir/F.rrd"], "--rrd"),
        (["static", "paper-plate", "--dT", "0", "--plot", "missing/p.png"], "--plot"),
        (["flutter", "paper-plate", "--csv", "missing/f.csv"], "--csv"),
        (["flutter", "paper-plate", "--sweep-plot", "missing/pre"], "--sweep-plot"),
        (["static", "paper-plate", "--dT", "0", "--plot", "."], "--plot"),
    ]:
        rc, out, err = run_cli([*argv, "--json"])
        check_outcome("limits", [*argv, "--json"], rc, out, err, workdir=tmp_path)
        assert rc == 2 and field in err, (argv, err)
    assert list(tmp_path.iterdir()) == []


def test_output_directories_of_reproduce_train_benchmark(tmp_path, monkeypatch):
    """``--out DIR`` of the commands that create a directory: an existing file, or a place
    where nothing can be created (``/proc``), is refused before any work."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("x")
    for argv in (["reproduce", "--out", "file"], ["train", "--algo", "ppo", "--out", "file"],
                 ["benchmark", "--out", "/proc/smahc-bench", "--controllers", "none"]):
        rc, out, err = run_cli([*argv, "--json"])
        check_outcome("limits", [*argv, "--json"], rc, out, err, workdir=tmp_path)
        assert rc == 2 and "--out" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_memory_error_and_interrupt_are_one_line(monkeypatch):
    """A MemoryError past every check: one line, exit 2; Ctrl-C: one line, exit 130."""
    import smahc.cli as cli

    parser = cli.build_parser()
    sub = parser._subparsers._group_actions[0].choices["presets"]
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    for exc, code, text in ((MemoryError("Unable to allocate 74.5 GiB"), 2, "out of memory"),
                            (KeyboardInterrupt(), 130, "interrupted")):
        def boom(args, exc=exc):
            raise exc

        sub.set_defaults(func=boom)
        rc, out, err = run_cli(["presets", "--json"])
        assert rc == code and out == "" and text in err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
