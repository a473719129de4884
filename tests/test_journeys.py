"""Acceptance suite: user journeys across panels and temperatures (issue 30).

Each case runs :func:`journeys.journey` at one ``(CONFIG, dT)``: every command of the
README's CLI table that speaks of one temperature, with the options users combine, and
checks that their answers agree (see that module's docstring for the checks, each against
an independent computation: the FE eigen boundary for the ROM, the time integration for the
eigen boundary, the stability map for ``flutter``).

Two levels (docs/reliability.md, "User journeys"):

- default (CI): 4 x 4 panels, flat and curved, with and without SMA, at ``dT = 0``, before
  thermal buckling, after it, and above ``A_s``; and one preset at its own 8 x 8 mesh
  where a window of instability opens and closes (``paper-shell-1`` at 40 C);
- ``SMAHC_JOURNEYS=full`` (``make journeys``): every preset at ``dT = 0``, a pre-buckling
  ``dT``, a postbuckled one (above ``A_s`` for SMAHC panels), and a converged 12 x 12
  shell.
"""

from __future__ import annotations

import os

import pytest
from fe_fixtures import tiny_panel_toml
from journeys import journey

FULL = os.environ.get("SMAHC_JOURNEYS", "").lower() == "full"

TINY = {"plain": tiny_panel_toml("tiny-plain"),
        "smahc": tiny_panel_toml("tiny-smahc", volume_fraction=0.1),
        "shell": tiny_panel_toml("tiny-shell", H_over_h=1.0)}

#: (config, dT): the CI level
CI_CASES = [("plain", 0.0), ("plain", 10.0), ("plain", 30.0), ("smahc", 60.0),
            ("shell", 20.0), ("paper-shell-1", 40.0)]

#: the full level: every preset, dT = 0 / pre-buckling / postbuckled (above A_s for SMAHC)
FULL_CASES = [
    ("paper-plate", 0.0), ("paper-plate", 10.0), ("paper-plate", 30.0),
    ("paper-smahc-plate", 0.0), ("paper-smahc-plate", 60.0), ("paper-smahc-plate", 160.0),
    ("paper-shell-1", 0.0), ("paper-shell-1", 40.0), ("paper-shell-1", 80.0),
    ("paper-shell-3", 0.0), ("paper-shell-3", 60.0), ("paper-shell-3", 110.0),
    ("paper-smahc-shell-1", 0.0), ("paper-smahc-shell-1", 60.0),
    ("paper-smahc-shell-1", 120.0), ("paper-smahc-shell-3", 0.0),
    ("paper-smahc-shell-3", 60.0), ("paper-smahc-shell-3", 120.0),
    ("fig4-shell", 0.0), ("fig4-shell", 30.0), ("shell-1-12x12", 80.0),
]


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("journeys")
    for name, text in TINY.items():
        (d / f"{name}.toml").write_text(text)
    from solver.config import load_config

    # the paper's shell H/h = 1 on the converged 12 x 12 mesh (docs/validation.md)
    cfg = load_config("paper-shell-1").to_dict()
    lines = [f'name = "shell-1-12x12"\n[panel]\na = {cfg["panel"]["a"]}\n'
             f'b = {cfg["panel"]["b"]}\nh = {cfg["panel"]["h"]}\n'
             f'H_over_h = {cfg["panel"]["H_over_h"]}\n'
             f'boundary = "{cfg["panel"]["boundary"]}"\n[laminate]\n'
             f'layup = {list(cfg["laminate"]["layup"])}\n'
             f'material = "{cfg["laminate"]["material"]}"\n'
             '[mesh]\nnx = 12\nny = 12\nmembrane = "bilinear"\ngauss = 4\n']
    (d / "shell-1-12x12.toml").write_text("".join(lines))
    return d


@pytest.fixture(autouse=True)
def _cache(work, monkeypatch):
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(work / "cache"))


def _config(work, name: str) -> str:
    p = work / f"{name}.toml"
    return str(p) if p.exists() else name


@pytest.mark.slow
@pytest.mark.parametrize("name,dT", FULL_CASES if FULL else CI_CASES,
                         ids=lambda v: f"{v:g}" if isinstance(v, float) else v)
def test_journey(work, tmp_path, name, dT):
    """One user journey (module docstring); every command exits 0 and agrees."""
    journey(_config(work, name), dT, tmp_path, modes=6 if name in TINY else 8)
