"""Writes never clobber what is not a regular file (issue 30, item 5; ``solver/io.py``).

The rule (``solver.io`` docstring): a symlink is followed and its target written
atomically (the temporary file in the target's directory, the link kept); a character
device, a FIFO or a descriptor (``/dev/stdout``) is written through, never replaced; a
failed write (``ENOSPC`` of ``/dev/full``) is one :class:`~solver.io.WriteError` (one
line and exit status 2 in the CLI). On today's main before the fix ``write_atomic``
renamed its temporary file over whatever the path named: the device tests below fail
there with the node replaced by a regular file.

The device nodes are private copies made with ``mknod`` in the test's directory (same
major/minor numbers as ``/dev/null`` (1, 3) and ``/dev/full`` (1, 7); the tests run as
root, as CI does), so that a regression clobbers a copy, never the machine's ``/dev``.
"""

from __future__ import annotations

import json
import os
import stat
import threading
from pathlib import Path

import pytest
from fe_fixtures import tiny_panel_toml
from fuzz_support import run_cli, run_subprocess

from solver.errors import SmahcInputError
from solver.io import WriteError, write_atomic, write_target

TINY = tiny_panel_toml("tiny-writes")


def _chardev(path: Path, minor: int) -> Path:
    """A character device node ``(1, minor)`` at `path` (1, 3: null; 1, 7: full)."""
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, minor))
    except (PermissionError, OSError) as exc:  # not root, or a nodev mount
        pytest.skip(f"cannot create a device node ({exc}); CI runs as root")
    return path


def _is_chardev(path: Path) -> bool:
    return stat.S_ISCHR(os.lstat(path).st_mode)


def _no_temporaries(d: Path) -> list[str]:
    return [p.name for p in d.iterdir() if p.name.endswith((".tmp", ".partial"))]


def test_dev_null_written_through(tmp_path):
    """A character device (a copy of /dev/null) is written through and stays a device
    node (before the fix it became a regular file holding the data)."""
    dev = _chardev(tmp_path / "null", 3)
    assert not write_target(dev).atomic
    write_atomic(dev, "x,y\n1,2\n")
    assert _is_chardev(dev)
    assert _no_temporaries(tmp_path) == []


def test_dev_full_write_error(tmp_path):
    """A write into a copy of /dev/full fails with ENOSPC as one WriteError naming the
    path (also an OSError), and the node stays a device."""
    dev = _chardev(tmp_path / "full", 7)
    with pytest.raises(WriteError) as ei:
        write_atomic(dev, b"data")
    assert ei.value.errno == 28 and isinstance(ei.value, OSError)
    assert str(dev) in str(ei.value) and "No space left" in str(ei.value)
    assert _is_chardev(dev)


def test_fifo_written_through(tmp_path):
    """A FIFO is opened and written (a reader thread gets every byte) and is still a FIFO
    afterwards (before the fix: replaced by a regular file, the reader starved)."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    payload = ("0123456789" * 20000).encode()  # 200 kB: more than a pipe buffer
    got = bytearray()

    def reader():
        with open(fifo, "rb") as fh:
            got.extend(fh.read())

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    write_atomic(fifo, payload)
    t.join(10)
    assert not t.is_alive()
    assert bytes(got) == payload
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert _no_temporaries(tmp_path) == []


def test_symlink_followed_target_replaced(tmp_path):
    """A symlink (relative, into another directory) is kept; its target gets the new
    content by an atomic replacement in the target's directory (a new inode), with the
    target's mode kept."""
    (tmp_path / "real").mkdir()
    (tmp_path / "links").mkdir()
    target = tmp_path / "real" / "out.csv"
    target.write_text("old\n")
    target.chmod(0o640)
    inode = target.stat().st_ino
    link = tmp_path / "links" / "out.csv"
    link.symlink_to(Path("..") / "real" / "out.csv")
    written = write_atomic(link, "new\n")
    assert link.is_symlink() and os.readlink(link) == os.path.join("..", "real", "out.csv")
    assert written == target.resolve()
    assert target.read_text() == "new\n"
    assert target.stat().st_ino != inode  # replaced atomically, not rewritten in place
    assert target.stat().st_mode & 0o777 == 0o640
    assert _no_temporaries(tmp_path / "real") == [] and _no_temporaries(tmp_path / "links") == []


def test_dangling_symlink_creates_target(tmp_path):
    """A symlink to a file that does not exist yet: the target is created, the link kept."""
    link = tmp_path / "l.json"
    link.symlink_to("t.json")
    write_atomic(link, "{}\n")
    assert link.is_symlink() and (tmp_path / "t.json").read_text() == "{}\n"


def test_write_error_no_directory(tmp_path):
    """A missing directory is a WriteError (one line in the CLI), no traceback type."""
    with pytest.raises(WriteError, match="No such file"):
        write_atomic(tmp_path / "missing" / "f.txt", "x")


def test_cli_csv_to_dev_full_and_null(tmp_path):
    """``smahc flutter CONFIG --dT 0 --csv FULL`` on the 4 x 4 panel: one stderr line,
    exit 2, the node kept (the issue: exit 0 and /dev/full replaced); into a /dev/null
    copy: exit 0, the node kept."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    full = _chardev(tmp_path / "full", 7)
    rc, out, err = run_cli(["flutter", cfg, "--dT", "0", "--csv", full, "--json"])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and out == "", err
    assert len(lines) == 1 and "No space left on device" in lines[0], lines
    assert _is_chardev(full)
    null = _chardev(tmp_path / "null", 3)
    rc, out, err = run_cli(["flutter", cfg, "--dT", "0", "--csv", null, "--json"])
    assert rc == 0, err
    assert json.loads(out)
    assert _is_chardev(null) and _no_temporaries(tmp_path) == []


def test_cli_csv_to_dev_stdout(tmp_path):
    """``--csv /dev/stdout`` (a real subprocess, stdout a pipe): the CSV arrives on
    stdout, before the human report."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    r = run_subprocess(["flutter", cfg, "--dT", "0", "--csv", "/dev/stdout"], cwd=tmp_path,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    first = r.stdout.splitlines()[0]
    assert first.startswith("dT"), r.stdout[:300]
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)  # never touched: sanity of the host



def test_preflight_checks_the_device_not_its_directory(tmp_path, monkeypatch):
    """The CLI's preflight accepts ``--csv`` on a device in a directory where no file can
    be created (as for a user who cannot write in /dev; simulated: the probe file raises
    EACCES there), and still refuses a regular file in such a directory (control).
    Before: the device was refused, "cannot write in directory"."""
    import tempfile as tf

    from smahc.commands import _check_output_file

    dev = _chardev(tmp_path / "null", 3)
    real = tf.TemporaryFile

    def no_files_here(*a, **kw):
        if str(kw.get("dir")) == str(tmp_path):
            raise PermissionError(13, "Permission denied")
        return real(*a, **kw)

    monkeypatch.setattr(tf, "TemporaryFile", no_files_here)
    _check_output_file(dev, "--csv")
    with pytest.raises(SmahcInputError, match="cannot write in directory"):
        _check_output_file(tmp_path / "f.csv", "--csv")
