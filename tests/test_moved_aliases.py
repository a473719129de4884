"""The deprecated old paths of the application modules (issue 35, for one release).

Each old path (``smahc_env.cli``, ``smahc_env.commands.fe``, ``smahc_env.reproduce.report``,
... : :data:`smahc_env._moved.MOVED`) still imports, holds the new module's names as the
same objects, and emits exactly one :class:`DeprecationWarning` whose text names the new
path, attributed to the line that imported it (so Python's default filters show it when
that line is a user's script). The old packages warn on first use of a name, and
``import smahc_env.commands.fe`` warns once, for the submodule. ``python -m smahc_env.cli``
and ``python -m smahc`` run the command. The expected values are the new modules
themselves (identity), not copies of the aliases' output.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from smahc_env._moved import MOVED

ROOT = Path(__file__).resolve().parents[1]
_OWN = {"__name__", "__file__", "__spec__", "__loader__", "__package__", "__path__",
        "__builtins__", "__cached__", "__doc__", "__qualname__"}


@pytest.fixture
def fresh_aliases():
    """Forget the imported aliases, so that importing one runs it (and warns) again."""
    saved = {m: sys.modules.pop(m) for m in list(sys.modules) if m in MOVED}
    yield
    for m in [m for m in sys.modules if m in MOVED]:
        del sys.modules[m]
    sys.modules.update(saved)


def _deprecations(caught):
    return [w for w in caught if issubclass(w.category, DeprecationWarning)
            and "issue 35" in str(w.message)]


@pytest.mark.parametrize("old", sorted(o for o in MOVED
                                       if o not in ("smahc_env.commands",
                                                    "smahc_env.reproduce")))
def test_module_alias(old, fresh_aliases):
    """Importing a module alias: one warning naming the new path, from this file; every
    name of the new module is there, the same object."""
    new = importlib.import_module(MOVED[old])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        alias = importlib.import_module(old)
    dep = _deprecations(caught)
    assert len(dep) == 1, [str(w.message) for w in dep]
    msg = str(dep[0].message)
    assert msg.startswith(f"{old} is deprecated: it moved to {MOVED[old]} ")
    assert f"import {MOVED[old]} instead" in msg
    assert dep[0].filename == __file__
    names = [k for k in vars(new) if k not in _OWN]
    assert names and all(getattr(alias, k) is getattr(new, k) for k in names)
    assert getattr(alias, "__all__", None) == getattr(new, "__all__", None)


@pytest.mark.parametrize("old", ["smahc_env.commands", "smahc_env.reproduce"])
def test_package_alias(old, fresh_aliases):
    """An old package imports without a warning; its first name warns once (naming the new
    path), later ones do not; a missing name raises AttributeError silently; a submodule
    comes through its own alias (one warning, for the submodule only)."""
    new = importlib.import_module(MOVED[old])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pkg = importlib.import_module(old)
        assert not _deprecations(caught)
        public = list(new.__all__)
        assert all(getattr(pkg, k) is getattr(new, k) for k in public)
        assert not hasattr(pkg, "no_such_name_here")
    dep = _deprecations(caught)
    assert len(dep) == 1 and str(dep[0].message).startswith(
        f"{old} is deprecated: it moved to {MOVED[old]} "), [str(w.message) for w in dep]
    assert dep[0].filename == __file__
    sub = {"smahc_env.commands": "fe", "smahc_env.reproduce": "report"}[old]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mod = importlib.import_module(f"{old}.{sub}")
    dep = _deprecations(caught)
    assert [str(w.message).split(" is deprecated")[0] for w in dep] == [f"{old}.{sub}"]
    new_sub = importlib.import_module(f"{MOVED[old]}.{sub}")
    names = [k for k in vars(new_sub) if k not in _OWN]
    assert names and all(getattr(mod, k) is getattr(new_sub, k) for k in names)


def test_old_paths_as_a_user_script_sees_them(tmp_path):
    """In a user's script (``__main__``), Python's default filters show the warning, once
    per old path, pointing at the script's line; ``python -m smahc_env.cli`` and
    ``python -m smahc`` both run the command."""
    script = tmp_path / "user.py"
    script.write_text("from smahc_env.commands.rom import load_rom\n"
                      "import smahc_env.sweep\n"
                      "from smahc_env import reproduce\n"
                      "reproduce.TARGETS\n"
                      "import smahc.commands.rom as new\n"
                      "assert load_rom is new.load_rom\n")
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = [x for x in r.stderr.splitlines() if "DeprecationWarning" in x]
    assert [x.split(": DeprecationWarning")[0] for x in lines] == [
        f"{script}:1", f"{script}:2", f"{script}:4"], r.stderr
    assert "it moved to smahc.commands.rom" in lines[0]
    for argv in (["-m", "smahc", "--version"], ["-m", "smahc_env.cli", "--version"]):
        r = subprocess.run([sys.executable, *argv], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and r.stdout.startswith("smahc "), (argv, r.stderr)
