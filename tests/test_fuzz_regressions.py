"""Regression tests of the failures the fuzz suite found (issue 24; docs/reliability.md).

Each test names the fuzz target that found it and the input, shrunk.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

pytestmark = pytest.mark.fuzz


def test_onset_bisection_stops_at_float_resolution(monkeypatch):
    """cli: validate, ``--rtol 1e-300``: the bisection of
    :func:`solver.rom.simulate.time_domain_onset` looped forever once the bracket
    reached float resolution (``mid`` equal to an end). With a stand-in ``simulate``
    whose growth rate is ``lam - 500`` it now stops after at most ~60 halvings of
    [400, 600] (the float spacing near 500 is 1.1e-13: 2^-51 of the bracket), with
    the onset within one spacing of 500."""
    from solver.rom import simulate as sim

    def fake(rom, dT, lam, **kw):
        return types.SimpleNamespace(growth_rate=lam - 500.0, regime="stable")

    class Stepper:
        def __init__(self, *a, **k):
            pass

    monkeypatch.setattr(sim, "simulate", fake)
    monkeypatch.setattr("solver.rom.integrator.NewmarkStepper", Stepper)
    rom = types.SimpleNamespace(cubic_system=lambda: None, omega0=1.0)
    r = sim.time_domain_onset(rom, 0.0, 400.0, 600.0, rtol=1e-300)
    assert r.simulations <= 2 + 60
    assert abs(r.lambda_cr_time - 500.0) <= 2 * np.spacing(500.0)


# ---------------------------------------------------------------------- environment
@pytest.fixture(scope="module")
def env():
    from smahc_env.env import PanelFlutterEnv

    e = PanelFlutterEnv(episode_time=0.5)
    e.reset(seed=0)
    return e


@pytest.mark.parametrize("action", [np.array([None], dtype=object), np.array(["x"]),
                                    np.array([1 + 2j]), 1j])
def test_env_action_of_wrong_dtype(env, action):
    """env: actions, ``np.array([None], dtype=object)``: the fast path of ``step`` took
    any array of shape (1,) and ``math.isfinite`` raised TypeError; string and complex
    arrays too. Now SmahcInputError naming ``action``, and a real (1,) action still
    steps."""
    from solver.errors import SmahcInputError

    with pytest.raises(SmahcInputError, match="action"):
        env.step(action)
    obs, *_ = env.step(np.array([0.0], np.float32))
    assert np.all(np.isfinite(obs))
    for ok in (np.array([1], np.int64), np.array([True]), np.array([0.5], np.float32)):
        env.step(ok)


@pytest.mark.parametrize("seed", [0.0, -1, "3", np.int64(2) * 1.5, True])
def test_env_reset_seed_not_an_integer(env, seed):
    """env: resets, ``seed=0.0``: gymnasium's own ``gymnasium.error.Error`` (not a smahc
    error). Now SmahcInputError naming ``seed``."""
    from solver.errors import SmahcInputError

    with pytest.raises(SmahcInputError, match="seed"):
        env.reset(seed=seed)
    env.reset(seed=3)


@pytest.mark.parametrize("options, field", [
    ({"perturbation": ""}, "perturbation"), ({"T_init": ""}, "T_init"),
    ({"perturbation": 1.4e154}, "perturbation"), ({"T_init": 1e300}, "T_init"),
])
def test_env_reset_options(env, options, field):
    """env: resets, ``options={'perturbation': ''}`` (ValueError from float) and
    ``{'perturbation': 1.4e154}`` (reward -inf, info motion inf): now SmahcInputError;
    the perturbation is at most ``amplitude_limit`` (3 h)."""
    from solver.errors import SmahcInputError

    with pytest.raises(SmahcInputError, match=field):
        env.reset(options=options)
    obs, _ = env.reset(options={"perturbation": 3.0})
    assert np.all(np.isfinite(obs))
    _, r, *_ = env.step(np.zeros(1, np.float32))
    assert np.isfinite(r)


@pytest.mark.parametrize("kw, field", [
    ({"control_dt": 3.6e304}, "dt"), ({"perturbation": 1e154}, "perturbation"),
    ({"amplitude_limit": 1e200}, "amplitude_limit"), ({"disturbance": 1e300}, "disturbance"),
    ({"w_motion": 1e308}, "reward.motion"), ({"episode_time": 1e300}, "episode_time"),
    ({"T_max": 1e6}, "T_max"),
])
def test_env_params_bounded(kw, field):
    """env: params, ``control_dt = 3.6e304``: OverflowError from ``round(inf)``; and
    amplitudes or weights whose rewards overflow (``motion * amplitude_limit^2``), an
    episode whose arrays do not fit: now SmahcInputError naming the field and the
    :mod:`solver.limits` bound."""
    from smahc_env.params import make_params
    from solver.errors import SmahcInputError

    with pytest.raises(SmahcInputError, match=field.split(".")[-1]):
        make_params(**kw)


# ---------------------------------------------------------------------- agents, outputs
def test_agent_json_not_utf8(tmp_path):
    """files: damaged agent, agent.json garbled into invalid UTF-8: UnicodeDecodeError
    traceback from ``AgentSpec.load``; ``action_repeat = "x"``: ValueError. Now one
    SmahcInputError naming ``controller``."""
    from agents.saved import AgentSpec
    from solver.errors import SmahcInputError

    p = tmp_path / "agent.json"
    p.write_bytes(b'{"algo": "ppo", "x": "\x80\x81"}')
    with pytest.raises(SmahcInputError, match="controller"):
        AgentSpec.load(p)
    p.write_text('{"algo": "ppo", "model": "m.zip", "obs_norm": "n.json", '
                 '"action_repeat": "x", "observation": ["sensors"]}')
    with pytest.raises(SmahcInputError, match="action_repeat"):
        AgentSpec.load(p)


def test_output_in_unwritable_file_system_refused_up_front():
    """files: .rrd targets, ``--rrd /proc/F.rrd``: root passes ``os.access`` there, the
    recording failed after the simulation with a message about a hidden temporary file.
    Now the preflight writes a probe file and refuses in one line naming ``--rrd``."""
    from fuzz_support import run_cli

    rc, out, err = run_cli(["simulate", "paper-plate", "--lam", "300", "--rrd",
                            "/proc/F.rrd", "--json"])
    assert rc == 2 and out == "" and "--rrd" in err and "/proc" in err


def test_rom_cache_with_garbled_npy_header(tmp_path):
    """files: corrupt ROM cache (long run, SMAHC_FUZZ_SCALE=4): null bytes written into
    an ``.npy`` header inside the ``.npz`` made numpy's header parser raise
    ``tokenize.TokenError`` (a SyntaxError first), which ``load_rom`` let through, so
    that ``load_or_build`` could not rebuild. Now RomCacheError; the cache rebuilds."""
    import warnings

    from solver.config import load_config
    from solver.rom.cache import RomCacheError, RomCacheWarning, load_rom
    from solver.rom.reduce import reduce_model

    cfg = load_config({"panel": {"a": 0.3, "b": 0.25, "h": 1e-3},
                       "laminate": {"layup": [0, 90, 90, 0]},
                       "mesh": {"nx": 4, "ny": 4, "membrane": "bilinear", "gauss": 3}})
    rom = reduce_model(cfg, n_modes=3, cache=str(tmp_path))
    (path,) = tmp_path.glob("rom-*.npz")
    import re

    raw = path.read_bytes()
    kinds = []
    for m in re.finditer(rb"'fortran_order': False,", raw):  # every array's header
        bad = bytearray(raw)
        bad[m.end():m.end() + 11] = b"\x00" * 11  # " 'shape': (" -> nulls
        path.write_bytes(bytes(bad))
        with pytest.raises(RomCacheError, match="unreadable") as ei:
            load_rom(path, expected_key=rom.key)
        kinds.append("TokenError" in str(ei.value))
    assert any(kinds)  # the multi-dimensional shapes: numpy's tokenize error
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        again = reduce_model(cfg, n_modes=3, cache=str(tmp_path))
    assert any(issubclass(x.category, RomCacheWarning) for x in w)
    assert np.array_equal(again.K3, rom.K3)
    load_rom(path, expected_key=rom.key)


@pytest.mark.parametrize("flag, message", [(1 << 5, "NotImplementedError"),
                                           (1 << 0, "RuntimeError")])
def test_rom_cache_with_garbled_zip_flags(tmp_path, flag, message):
    """files: corrupt ROM cache (long run, SMAHC_FUZZ_SCALE=8): a bit flipped in a zip
    member's general-purpose flags made ``zipfile`` raise NotImplementedError
    ("compressed patched data") or RuntimeError ("encrypted"), which ``load_rom`` let
    through. Now every parse failure is RomCacheError (the cache rebuilds)."""
    from solver.config import load_config
    from solver.rom.cache import RomCacheError, load_rom
    from solver.rom.reduce import reduce_model

    cfg = load_config({"panel": {"a": 0.3, "b": 0.25, "h": 1e-3},
                       "laminate": {"layup": [0, 90, 90, 0]},
                       "mesh": {"nx": 4, "ny": 4, "membrane": "bilinear", "gauss": 3}})
    rom = reduce_model(cfg, n_modes=3, cache=str(tmp_path))
    (path,) = tmp_path.glob("rom-*.npz")
    raw = bytearray(path.read_bytes())
    i = raw.index(b"PK\x01\x02")  # the first central-directory entry; flags at offset 8
    raw[i + 8] |= flag
    path.write_bytes(bytes(raw))
    with pytest.raises(RomCacheError, match=message):
        load_rom(path, expected_key=rom.key)


def test_train_config_not_utf8(tmp_path):
    """config: train hyperparameters, a file of bytes ``00 00 00 80``:
    ``load_train_config`` raised UnicodeDecodeError. Now SmahcInputError naming
    ``config``; through the CLI, one line and exit 2."""
    from fuzz_support import run_cli

    from agents.sb3 import load_train_config
    from solver.errors import SmahcInputError

    p = tmp_path / "h.toml"
    p.write_bytes(b"\x00\x00\x00\x80")
    with pytest.raises(SmahcInputError, match="config"):
        load_train_config(p)
    rc, out, err = run_cli(["train", "--algo", "ppo", "--config", str(p), "--out",
                            str(tmp_path / "run"), "--json"])
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("value", [[], "x", {"a": 1}, float("nan"), -1.0])
def test_train_config_time_limit_type(tmp_path, value):
    """config: train hyperparameters (long run, SMAHC_FUZZ_SCALE=10),
    ``time_limit_minutes = []``: TypeError from ``float()`` in TrainConfig. Now
    SmahcInputError naming the key."""
    from agents.sb3 import load_train_config
    from solver.errors import SmahcInputError

    with pytest.raises(SmahcInputError, match="time_limit_minutes"):
        load_train_config(None, algo="ppo", time_limit_minutes=value)


@pytest.mark.parametrize("kw", [{"thermal_tau": 1e308},
                                {"randomization": {"thermal_tau": (1.0, 1e308)}}],
                         ids=["thermal_tau", "randomised lag"])
def test_env_thermal_lag_bounded(kw):
    """env: params (the commit-seeded CI fuzz run of issue 30), ``thermal_tau = 1e308``:
    the interval mean of the lag, ``(tau / dt)(1 - exp(-dt / tau))``, was ``inf * 0``, so
    the first step's reward was NaN. Now a lag above 1e6 s is a SmahcInputError naming
    the field (a realistic lag is 1-5 s, environment.md)."""
    from smahc_env.params import make_params
    from solver.errors import SmahcInputError

    with pytest.raises(SmahcInputError, match="thermal_tau"):
        make_params(**kw)
    assert make_params(thermal_tau=1e6).thermal_tau == 1e6
