"""The README's claims about the shipped agents (``agents/models/``), re-measured.

The README's benchmark table gives, for ``ppo-default`` and ``sac-default`` on the 100
held-out episodes of the default v1 environment (seeds 1000-1099), the flutter-free fraction
and the mean per-episode heating over the oracle's, the oracle's mean heating (12.7 C s under
the safety rule of issue 33), and says the best agent heats 1.27 x the causal bound
(31.27 C s, docs/benchmark.md sec. 5).
Those numbers are read from the README's text and checked against a fresh evaluation of the
same episodes: what the README says is what the shipped files do. The other agent numbers
(the v0 rows, measured with the former v0 agents; the held-out columns, whose six members'
ROMs and tables take minutes to build, measured by `smahc benchmark --randomization test`)
are not re-run here.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from agents.evaluate import evaluate

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
BENCHMARK_MD = (Path(__file__).resolve().parents[1] / "docs" / "benchmark.md").read_text()
AGENTS = ("sac-default", "ppo-default")


def _row(name: str) -> list[str]:
    """The cells of the README benchmark table's row ``name``."""
    for line in README.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0].replace("*", "") == name:
            return cells
    raise AssertionError(f"no README benchmark row {name!r}")


@pytest.fixture(scope="module")
def measured():
    """Both agents and the oracle on the README's 100 episodes (the oracle solved once)."""
    out = {}
    for k, name in enumerate(AGENTS):
        out[name] = evaluate(name, episodes=100, seed=1000, oracle=(k == 0))
    oracle = np.array([e.oracle_heating_energy for e in out[AGENTS[0]].episodes])
    return out, oracle


def test_readme_table_and_text_state_what_the_benchmark_measured():
    """The rows exist with the v1 and held-out columns filled, and the README's 'x above it'
    is the best agent's heating over the causal bound as docs/benchmark.md states both (39.6
    and 31.27 C s): the README quotes the docs consistently (the measurement is the next
    test)."""
    for name in AGENTS:
        cells = _row(name)
        assert len(cells) == 7 and all(cells[3:7]), cells
    bound = float(re.search(r"heats less than \*\*([0-9.]+) C s", BENCHMARK_MD).group(1))
    ratio = float(re.search(r"agent is ([0-9.]+) x above it", README).group(1))
    sac_docs = float(re.search(r"`sac-default` \(([0-9.]+) C s\) is", BENCHMARK_MD).group(1))
    assert f"{sac_docs / bound:.2f}" == f"{ratio:.2f}"


@pytest.mark.slow
def test_shipped_agents_reproduce_the_readme_benchmark_rows(measured):
    """Re-evaluated on seeds 1000-1099 (v1, default panel and scenario, 20-30 s an agent on
    2 shared cores), each shipped agent's flutter-free fraction and mean per-episode heating
    ratio round to the README's v1 cells (2 decimals), the oracle's mean heating to its
    v1 cell (12.7 C s), and the cheaper agent's heating over the documented causal bound
    (31.27 C s) to the README's 1.27 x. The ratio is recomputed here as the mean of the per-episode
    ratios to the oracle (the benchmark's definition, tests/test_oracle.py)."""
    res, oracle = measured
    v1_oracle = re.search(r"\(([0-9.]+) C s\)", _row("oracle")[4]).group(1)
    assert v1_oracle == f"{oracle.mean():.1f}"
    heat = {}
    for name in AGENTS:
        cells = _row(name)
        eps = res[name].episodes
        assert [e.seed for e in eps] == list(range(1000, 1100))
        free = np.mean([e.flutter_free for e in eps])
        h = np.array([e.heating_energy for e in eps])
        heat[name] = h.mean()
        assert f"{free:.2f}" == cells[3], (name, free, cells)
        assert f"{np.mean(h / oracle):.2f}" == cells[4], (name, np.mean(h / oracle), cells)
    bound = float(re.search(r"heats less than \*\*([0-9.]+) C s", BENCHMARK_MD).group(1))
    ratio = re.search(r"agent is ([0-9.]+) x above it", README).group(1)
    assert f"{min(heat.values()) / bound:.2f}" == ratio
