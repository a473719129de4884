"""Shared pytest fixtures and settings for the smahc test suite.

Fixtures
--------
repo_root : Path
    The repository root (the directory holding ``pyproject.toml``).
shared_dir : Path
    The project's read-only ``shared/`` folder (paper, spec, data), beside the repository
    (``../shared``) or at ``/work/shared``; tests may read it, the package never does.
paper_plate, paper_smahc_plate : PanelConfig
    The paper's clamped composite and SMAHC flat panels (presets).
isotropic_material : dict
    An isotropic aluminium-like ``[materials.alu]`` section (E = 71 GPa, nu = 0.3).
heating_scenario, heating_kw : dict
    The tiny heating panel of the oracle, MPC and causal-bound tests: its random scenario
    and its environment keywords.

Hypothesis runs without deadlines (numba compilation and caches make first calls slow). Its
seed (:func:`fuzz_seed`) is ``$SMAHC_FUZZ_SEED`` when set and, under CI (``CI`` set), derived
from the commit: each commit explores new inputs, and a failure replays exactly with the
seed printed in the run's header.
"""

from __future__ import annotations

import os

# One BLAS thread: the suite's matrices are small, and on 2 cores a threaded OpenBLAS
# (oversubscribed by numba's threads and other processes) runs up to 10x slower.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def fuzz_seed() -> int | None:
    """The hypothesis seed of this run: ``$SMAHC_FUZZ_SEED`` when set; under CI (``CI``
    set) one derived from the commit (``git rev-parse HEAD``, its first 8 hex digits), so
    that each commit explores new inputs and a failure replays with the same seed; else
    None (hypothesis draws its own and prints it on failure)."""
    env = os.environ.get("SMAHC_FUZZ_SEED", "").strip()
    if env:
        return int(env, 0)
    if not os.environ.get("CI"):
        return None
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        return int(head[:8], 16)
    except (OSError, ValueError, subprocess.SubprocessError):
        return 0


FUZZ_SEED = fuzz_seed()

try:
    from hypothesis import core as _hypothesis_core
    from hypothesis import settings

    # derandomize=False: hypothesis itself derandomizes under CI (its "ci" profile), and
    # this suite wants the commit-derived seed instead
    settings.register_profile("smahc", deadline=None, print_blob=True, derandomize=False)
    settings.load_profile("smahc")
    if FUZZ_SEED is not None:
        # what `pytest --hypothesis-seed=N` sets (an explicit option still wins: the plugin
        # sets the same global after this module is imported)
        _hypothesis_core.global_force_seed = FUZZ_SEED
except ImportError:  # pragma: no cover - hypothesis is a test dependency
    pass


def pytest_report_header(config):
    if FUZZ_SEED is not None:
        return [f"smahc fuzz seed: {FUZZ_SEED} (replay: SMAHC_FUZZ_SEED={FUZZ_SEED} "
                "python -m pytest ...)"]
    return []


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    for cand in (REPO_ROOT.parent / "shared", Path("/work/shared")):
        if (cand / "data").is_dir():
            return cand
    pytest.fail("shared/ not found beside the repository (expected ../shared)")


@pytest.fixture(scope="session")
def paper_plate():
    from solver.config import load_config

    return load_config("paper-plate")


@pytest.fixture(scope="session")
def paper_smahc_plate():
    from solver.config import load_config

    return load_config("paper-smahc-plate")


@pytest.fixture
def isotropic_material() -> dict:
    return {"E1": 71e9, "nu12": 0.3, "rho": 2700.0, "alpha1": 22.5e-6}


@pytest.fixture(scope="session")
def heating_scenario() -> dict:
    """A short random piecewise scenario (climbs to [1.15, 1.45] ``lambda_ref``, 0.2-0.6 s
    segments, ``T_amb`` 21-23 C) for the tiny heating panel."""
    return {"kind": "random", "levels": [[1.15, 1.45], [0.5, 1.0]], "start": [0.5, 0.9],
            "first_hold": [0.4, 0.6], "hold": [0.2, 0.5], "ramp": [0.2, 0.5],
            "T_amb_range": [21.0, 23.0]}


@pytest.fixture(scope="module")
def heating_kw(tmp_path_factory, heating_scenario) -> dict:
    """Environment keywords of the tiny heating panel: 4 x 4 mesh, flutter table at dT = 0,
    10, 20 C, ``T_max`` 41 C, lag 0.5 s, episodes of 2 s, :func:`heating_scenario`, a cache
    shared by the suite's run."""
    d = tmp_path_factory.getbasetemp() / "smahc_env_cache"
    d.mkdir(exist_ok=True)
    return dict(config_overrides={"mesh.nx": 4, "mesh.ny": 4}, table={"dT": (0.0, 10.0, 20.0)},
                T_max=41.0, episode_time=2.0, thermal_tau=0.5, scenario=heating_scenario,
                cache=str(d))
