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

Hypothesis runs without deadlines (numba compilation and caches make first calls slow) and,
under CI (``CI`` set), derandomized so that a run is reproducible.
"""

from __future__ import annotations

import os

# One BLAS thread: the suite's matrices are small, and on 2 cores a threaded OpenBLAS
# (oversubscribed by numba's threads and other processes) runs up to 10x slower.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pathlib import Path

import pytest

try:
    from hypothesis import settings

    settings.register_profile("smahc", deadline=None, print_blob=True)
    settings.register_profile("smahc-ci", deadline=None, print_blob=True, derandomize=True)
    settings.load_profile("smahc-ci" if os.environ.get("CI") else "smahc")
except ImportError:  # pragma: no cover - hypothesis is a test dependency
    pass

REPO_ROOT = Path(__file__).resolve().parents[1]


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
