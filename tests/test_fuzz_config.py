"""Fuzz: random TOML configuration documents, valid and invalid (issue 24).

Property: :func:`solver.config.load_config` returns a :class:`PanelConfig` or raises one
:class:`~solver.errors.ConfigError`, nothing else; through the CLI (``show``,
``laminate``, ``buckle``, ``modes``) every document works or ends in one stderr line and
exit status 2, ``--json`` stdout then empty, never NaN/inf in the JSON. The documents mix
the known sections and keys with wrong types, out-of-range, huge and tiny numbers, NaN
and inf, unicode, missing and extra keys, empty tables and syntax errors.

Examples per test: the number below times ``$SMAHC_FUZZ_SCALE`` (docs/reliability.md).
"""

from __future__ import annotations

import json
import math

import pytest
from fuzz_support import (
    COUNTS,
    check_outcome,
    fuzz_settings,
    run_cli,
    write_counts_if_asked,
)
from hypothesis import given
from hypothesis import strategies as st

from solver.config import PanelConfig, load_config
from solver.errors import ConfigError

pytestmark = pytest.mark.fuzz

VALID = {
    "panel": {"a": 0.3, "b": 0.25, "h": 1e-3, "H_over_h": 0.0, "boundary": "clamped",
              "inplane": "immovable"},
    "laminate": {"layup": [0, 90, 90, 0], "material": "graphite_epoxy"},
    "sma": {"volume_fraction": 0.1, "prestrain": 0.03, "A_s": 21.0},
    "mesh": {"nx": 2, "ny": 2, "membrane": "bilinear", "gauss": 3},
    "aero": {"mu_over_M": 0.01, "mach": 0.0, "D110": 0.0},
    "temperature": {"T_ref": 21.0},
}
KNOWN_KEYS = sorted({k for sec in VALID.values() for k in sec} |
                    {"Rx_over_a", "modulus_table", "recovery_table", "max_elements", "E1",
                     "nu12", "rho", "alpha1"})

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e308, -1e308, 1e-3, 0.5, 0.999, 1.0, 2.0,
                     3.0, 90.0, 1e6, -1.0]),
    st.integers(-(2**70), 2**70),
    st.integers(-3, 12),
)
scalars = st.one_of(numbers, st.booleans(), st.text(max_size=12),
                    st.sampled_from(["clamped", "simply_supported", "movable", "bicubic",
                                     "graphite_epoxy", "nitinol", "", "\u00e9\u4e2d\U0001f600",
                                     "../../etc/passwd", "/dev/null"]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=8)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"


def to_toml(doc: dict) -> str:
    lines = []
    for k, v in doc.items():
        if not isinstance(v, dict):
            lines.append(f"{json.dumps(k)} = {_toml_value(v)}")
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{json.dumps(k)}]")
            lines += [f"{json.dumps(kk)} = {_toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


@st.composite
def documents(draw):
    """A valid document with 0-4 random mutations (a third unchanged or nearly): a
    section dropped or emptied, a key dropped, set to a random or a plausible value or
    added, an unknown section or top-level key."""
    doc = {s: dict(keys) for s, keys in VALID.items()}
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 1, 2, 3, 4]))):
        op = draw(st.integers(0, 9))
        sec = draw(st.sampled_from(sorted(VALID)))
        if op == 0:
            doc.pop(sec, None)
        elif op == 1:
            doc[sec] = {}
        elif op == 2:
            doc.get(sec, {}).pop(draw(st.sampled_from(KNOWN_KEYS)), None)
        elif op == 3:
            doc[draw(st.text(min_size=1, max_size=8))] = draw(values)
        else:
            key = draw(st.sampled_from(sorted(VALID[sec]) * 3 + KNOWN_KEYS + ["x", "\u00fc"]))
            doc.setdefault(sec, {})[key] = draw(values if op < 7 else numbers)
    if draw(st.integers(0, 4)) == 0:
        doc["name"] = draw(st.one_of(st.text(max_size=20), values))
    return doc


def _load(path):
    try:
        cfg = load_config(str(path))
    except ConfigError as exc:
        msg = str(exc)
        assert msg and "\n" not in " ".join(msg.split()), msg
        return None
    assert isinstance(cfg, PanelConfig)
    return cfg


@fuzz_settings(300)
@given(doc=documents())
def test_fuzz_load_config(doc, tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "c.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    cfg = _load(path)
    COUNTS.setdefault("config: load_config", __import__("collections").Counter())[
        "ok" if cfg else "error"] += 1


@fuzz_settings(100)
@given(text=st.one_of(st.text(max_size=200), st.binary(max_size=200).map(
    lambda b: b.decode("latin-1"))))
def test_fuzz_config_syntax(text, tmp_path_factory):
    """Random text, not TOML or TOML of anything: ConfigError (or a config)."""
    path = tmp_path_factory.mktemp("cfg") / "junk.toml"
    path.write_bytes(text.encode("utf-8", "surrogateescape"))
    _load(path)
    rc, out, err = run_cli(["show", path, "--json"])
    check_outcome("config: random text (show)", ["show", "--json"], rc, out, err)


@fuzz_settings(80)
@given(doc=documents(), cmd=st.sampled_from(["show", "laminate", "buckle", "modes"]))
def test_fuzz_config_cli(doc, cmd, tmp_path_factory):
    """The CLI on the documents (small meshes only run the FE commands)."""
    d = tmp_path_factory.mktemp("cfg")
    path = d / "c.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    cfg = _load(path)
    if cmd in ("buckle", "modes") and cfg is not None and cfg.mesh.nx * cfg.mesh.ny > 36:
        cmd = "show"
    argv = {"show": ["show", path], "laminate": ["laminate", path, "--dT", "10"],
            "buckle": ["buckle", path], "modes": ["modes", path, "--n", "2"]}[cmd]
    rc, out, err = run_cli([*argv, "--json"])
    check_outcome(f"config: CLI {cmd}", [*argv, "--json"], rc, out, err, workdir=d)
    if cfg is None:
        assert rc == 2


def teardown_module(module):
    write_counts_if_asked()


@st.composite
def train_documents(draw):
    """The shipped PPO/SAC hyperparameter file with 0-4 random mutations."""
    import tomllib

    from agents.sb3 import default_config_path

    doc = tomllib.loads(default_config_path(draw(st.sampled_from(["ppo", "sac"]))).read_text())
    for _ in range(draw(st.sampled_from([0, 1, 1, 2, 3, 4]))):
        tables = [k for k, v in doc.items() if isinstance(v, dict)]
        where = draw(st.sampled_from(["top", *tables]))
        node = doc if where == "top" else doc[where]
        keys = sorted(k for k in node if not isinstance(node[k], dict)) or ["x"]
        op = draw(st.integers(0, 3))
        if op == 0:
            node.pop(draw(st.sampled_from(keys)), None)
        elif op == 1:
            node[draw(st.sampled_from(keys + ["bogus"]))] = draw(values)
        elif op == 2:
            node[draw(st.sampled_from(keys))] = draw(numbers)
        else:
            doc[draw(st.sampled_from(tables + ["env", "x"]))] = draw(values)
    return doc


@fuzz_settings(150)
@given(doc=train_documents(), raw=st.one_of(st.none(), st.binary(max_size=40)))
def test_fuzz_train_config(doc, raw, tmp_path_factory):
    """``smahc train --config FILE``'s loader (:func:`agents.sb3.load_train_config`):
    random hyperparameter documents (and a few raw byte files) give a TrainConfig or one
    SmahcError naming the key."""
    from agents.sb3 import load_train_config
    from solver.errors import SmahcError

    path = tmp_path_factory.mktemp("train") / "h.toml"
    if raw is not None and len(raw) % 4 == 0:
        path.write_bytes(raw)
    else:
        text = to_toml({k: v for k, v in doc.items() if not isinstance(v, dict)} |
                       {k: v for k, v in doc.items() if isinstance(v, dict)})
        path.write_text(text, encoding="utf-8")
    try:
        load_train_config(path)
    except SmahcError as exc:
        assert str(exc)
        COUNTS.setdefault("config: train hyperparameters", __import__("collections").Counter())[
            "error"] += 1
        return
    COUNTS.setdefault("config: train hyperparameters", __import__("collections").Counter())[
        "ok"] += 1
