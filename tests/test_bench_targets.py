"""The speed-target summary of ``scripts/bench_newmark.py`` (issue #5's targets).

The benchmark's own numbers are not tested (they depend on the shared host); this checks
that its summary reads the right figures and labels them correctly.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_newmark",
                                                  REPO / "scripts" / "bench_newmark.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _single(numpy_us, default_us):
    return {"rows": {"numpy": {"us_per_step": numpy_us}, "dense": {"us_per_step": 3.0},
                     "default (auto: adaptive)": {"us_per_step": default_us}}}


def _results(compile_=True):
    lanes = {"serial, 2": {"panel_steps_per_s": 9e9}, "lanes, 2": {"panel_steps_per_s": 2e6}}
    res = {"single": {6: _single(30.0, 1.5), 12: _single(100.0, 6.5)},
           "batch": {"N=6,B=1024": lanes, "N=12,B=64": {"lanes, 2": {"panel_steps_per_s": 1e9}}},
           "compile": None}
    if compile_:
        res["compile"] = {"precompile": {"total": 20.0}, "cold": {"total": 30.5},
                          "cached": {"total": 1.0}}
    return res


def test_targets_read_the_default_kernel_and_engine_and_compare_inclusively(bench):
    """A value equal to its threshold meets it; the single-step rows are the default
    kernel's (not the dense or numpy rows); the numpy ratio is numpy / default; the batch
    rows are the lane engine's on 2 threads (not the serial engine's); the N = 12 batch of
    B = 1024 was not run, so it has no row (the B = 64 case does not stand in for it)."""
    rows = {r["target"]: r for r in bench.target_rows(_results())}
    got = {k: (round(r["measured"], 9), r["met"]) for k, r in rows.items()}
    assert got == {
        "one step, N = 6 (us)": (1.5, True),
        "one step, N = 12 (us)": (6.5, False),
        "against the numpy step, N = 6 (x)": (20.0, True),
        "batched N = 6, B = 1024, 2 threads (M panel-steps/s)": (2.0, True),
        "cold compile, smahc compile / precompile(jobs=2) (s)": (20.0, True),
        "cold compile, one process (s)": (30.5, False),
        "cached load, imports included (s)": (1.0, True),
    }


def test_a_run_without_compile_timing_has_no_compile_rows(bench):
    targets = [r["target"] for r in bench.target_rows(_results(compile_=False))]
    assert targets and not any("compile" in t or "cached" in t for t in targets)
