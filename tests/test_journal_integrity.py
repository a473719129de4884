"""Sweep journal parts are never resumed unverified (issue 30, item 4).

The reference is a fresh run of the same sweep (``smahc sweep --serial`` on the 4 x 4
panel, two tasks): whatever damage a part has, the resumed output must equal the fresh
output byte for byte, the damaged task must be the one recomputed, and its refusal must be
one log line (in ``--json``'s ``log`` and on stderr).

The first case is the failure the issue saw in ``tests/test_fuzz_files.py::
test_fuzz_sweep_journal_cut`` (randomised): a digit changed inside a number of a part
(``586.8`` -> ``486.8``), still valid JSON, was resumed as a result. On main before the
fix this test fails: ``computed == 0`` and the CSV differs from the fresh run.
"""

from __future__ import annotations

import json
import re
import shutil

import pytest
from fe_fixtures import tiny_panel_toml
from fuzz_support import run_cli

from smahc import sweep as S

TINY = tiny_panel_toml("tiny-journal")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A fresh two-task sweep: its CSV text and its parts (name -> bytes)."""
    d = tmp_path_factory.mktemp("journal")
    (d / "tiny.toml").write_text(TINY)
    argv = ["sweep", str(d / "tiny.toml"), "--param", "sma.volume_fraction=0,0.1",
            "--dT", "0,20", "--out", str(d / "ref.csv"), "--serial", "--json"]
    rc, out, err = run_cli(argv)
    assert rc == 0, err
    parts = sorted((d / "ref.csv.parts").glob("*.json"))
    assert len(parts) == 2
    return d, (d / "ref.csv").read_text(), {p.name: p.read_bytes() for p in parts}


def _resume(reference, tmp_path, damage):
    """Copy the parts, damage the first with ``damage(bytes) -> bytes``, resume."""
    d, ref_csv, parts = reference
    shutil.copy(d / "tiny.toml", tmp_path / "tiny.toml")
    jd = tmp_path / "s.csv.parts"
    jd.mkdir()
    names = sorted(parts)
    for name in names:
        (jd / name).write_bytes(parts[name])
    victim = names[0]
    (jd / victim).write_bytes(damage(parts[victim]))
    rc, out, err = run_cli(["sweep", str(tmp_path / "tiny.toml"), "--param",
                            "sma.volume_fraction=0,0.1", "--dT", "0,20", "--out",
                            str(tmp_path / "s.csv"), "--serial", "--json"])
    assert rc == 0, err
    res = json.loads(out)
    assert (tmp_path / "s.csv").read_text() == ref_csv  # equals the fresh run
    assert (res["computed"], res["resumed"]) == (1, 1)
    refused = [m for m in res["log"] if m.startswith("recomputing task")]
    assert len(refused) == 1 and victim in refused[0], res["log"]
    assert sum(1 for ln in err.splitlines() if victim in ln) == 1, err
    new, old = json.loads((jd / victim).read_bytes()), json.loads(parts[victim])
    for doc in (new, old):  # rewritten, valid again; only the timing and process differ
        assert doc.pop("checksum") == S.part_checksum(doc)
        doc["result"].pop("seconds"), doc["result"].pop("pid")
    assert new == old
    return refused[0]


def _change_digit(b: bytes) -> bytes:
    """The first digit of the first non-null ``lambda_cr`` value changed (valid JSON)."""
    text = b.decode()
    m = re.search(r'"lambda_cr": \[(null, )*(\d)', text)
    assert m, text[:200]
    i = m.start(2)
    digit = text[i]
    return (text[:i] + ("4" if digit != "4" else "5") + text[i + 1:]).encode()


def test_digit_changed_inside_a_part(reference, tmp_path):
    """The issue's case, deterministic: a digit of a flutter boundary changed in a part
    (still valid JSON) is refused by the checksum and recomputed."""
    line = _resume(reference, tmp_path, _change_digit)
    assert "checksum" in line


def test_truncated_part(reference, tmp_path):
    """A part cut in the middle (not JSON) is recomputed."""
    line = _resume(reference, tmp_path, lambda b: b[: len(b) // 2])
    assert "unreadable" in line


def test_wrong_types_with_a_valid_checksum(reference, tmp_path):
    """A part whose checksum is right but whose values have the wrong types (a boundary
    as a string, a status as a number), as a hand-edited part re-signed with
    :func:`smahc.sweep.part_checksum` would be, is refused by the type checks."""

    def retype(b):
        doc = json.loads(b)
        res = doc["result"]
        res["lambda_cr"] = [str(v) for v in res["lambda_cr"]]
        res["status"] = [0 for _ in res["status"]]
        doc["checksum"] = S.part_checksum(doc)
        return json.dumps(doc).encode()

    line = _resume(reference, tmp_path, retype)
    assert "lambda_cr" in line


def test_part_without_checksum(reference, tmp_path):
    """A part of the old layout (no checksum) is not trusted."""

    def strip(b):
        doc = json.loads(b)
        doc.pop("checksum")
        return json.dumps(doc).encode()

    line = _resume(reference, tmp_path, strip)
    assert "no checksum" in line


def test_clean_parts_all_resumed(reference, tmp_path):
    """Negative control: undamaged parts are all resumed, nothing recomputed, no refusal."""
    d, ref_csv, parts = reference
    shutil.copy(d / "tiny.toml", tmp_path / "tiny.toml")
    jd = tmp_path / "s.csv.parts"
    jd.mkdir()
    for name, b in parts.items():
        (jd / name).write_bytes(b)
    rc, out, err = run_cli(["sweep", str(tmp_path / "tiny.toml"), "--param",
                            "sma.volume_fraction=0,0.1", "--dT", "0,20", "--out",
                            str(tmp_path / "s.csv"), "--serial", "--json"])
    assert rc == 0, err
    res = json.loads(out)
    assert (res["computed"], res["resumed"]) == (0, 2)
    assert not any(m.startswith("recomputing") for m in res["log"])
    assert (tmp_path / "s.csv").read_text() == ref_csv
