"""The old paths of the modules that moved to the application package :mod:`smahc` (issue 35).

Contract: each old path in :data:`MOVED` is a small alias module in ``smahc_env`` that
imports its new module, copies the new module's names (the same objects) and emits one
:class:`DeprecationWarning` naming the new path, attributed to the code that imported it.
The two old packages (``smahc_env.commands``, ``smahc_env.reproduce``) import nothing on
their own: their names load (and warn) on first access, and their submodules are aliases
themselves, so ``import smahc_env.commands.fe`` warns once, for ``smahc_env.commands.fe``.
The aliases go in the next release. ``smahc_env/__init__.py`` imports none of them, and
nothing in the project does (``tests/test_layers.py``).

Why: the command line, the reproduction, the sweeps and the figures use the environments and
the agents, so they sit above both (``docs/architecture.md``); user code written against the
old paths keeps working for one release and is told where the module went.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from types import ModuleType
from typing import Any

__all__ = ["MOVED", "deprecation_message", "package_getattr", "reexport"]

_APP_MODULES = (
    "cli", "sweep", "figures", "plots", "stability_plot", "processes",
    "commands", "commands.agents", "commands.compile", "commands.fe", "commands.flutter",
    "commands.full_order", "commands.info", "commands.reproduce", "commands.rom",
    "commands.sma", "commands.sweep", "commands.time_map",
    "reproduce", "reproduce.classical", "reproduce.fullorder", "reproduce.jobs",
    "reproduce.maps", "reproduce.paper", "reproduce.report", "reproduce.romfamily",
    "reproduce.rows", "reproduce.settings", "reproduce.targets", "reproduce.timemap",
    "reproduce.trends",
)

#: Old module path -> new module path, one entry per alias module.
MOVED: dict[str, str] = {f"smahc_env.{m}": f"smahc.{m}" for m in _APP_MODULES}

# module attributes that belong to the alias itself, not to the module it stands for
_OWN = frozenset({"__name__", "__qualname__", "__file__", "__spec__", "__loader__",
                  "__package__", "__path__", "__builtins__", "__cached__", "__doc__",
                  "__getattr__", "__dir__"})


def deprecation_message(old: str) -> str:
    """The warning text of the alias ``old`` (it names the new path)."""
    new = MOVED[old]
    return (f"{old} is deprecated: it moved to {new} (issue 35); import {new} instead. "
            f"The old path goes in the next release.")


def _skipped(frame) -> bool:
    """Whether ``frame`` is an alias, this module or ``importlib.import_module``."""
    name = frame.f_globals.get("__name__", "")
    return name == __name__ or name in MOVED or name == "importlib"


def _internal(frame) -> bool:
    """Whether ``frame`` is one of importlib's bootstrap frames, which :func:`warnings.warn`
    skips without counting them in ``stacklevel``."""
    filename = frame.f_code.co_filename
    return "importlib" in filename and "_bootstrap" in filename


def _warn(old: str) -> None:
    """Warn, attributing the warning to the first frame outside the aliases and importlib."""
    level, frame = 1, sys._getframe(0)
    while frame is not None and _skipped(frame):
        frame = frame.f_back
        while frame is not None and _internal(frame):
            frame = frame.f_back
        level += 1
    warnings.warn(deprecation_message(old), DeprecationWarning, stacklevel=level)


def _copy(old: str, new: ModuleType, namespace: dict[str, Any]) -> None:
    for key, value in vars(new).items():
        # a submodule with an alias of its own stays that alias (imported on access)
        if key not in _OWN and f"{old}.{key}" not in MOVED:
            namespace[key] = value


def reexport(old: str, new: ModuleType, namespace: dict[str, Any]) -> None:
    """Make the alias module ``old`` (its ``globals()``: ``namespace``) hold ``new``'s names.

    Parameters
    ----------
    old : str
        The alias's dotted name (a key of :data:`MOVED`).
    new : module
        The module it stands for (``MOVED[old]``).
    namespace : dict
        The alias's ``globals()``; every name of ``new`` except the module's own dunders is
        copied into it (the same objects), ``__all__`` included.
    """
    if MOVED.get(old) != new.__name__:
        raise ValueError(f"{old} is not an alias of {new.__name__}")
    _copy(old, new, namespace)
    _warn(old)


def package_getattr(old: str, new: ModuleType, namespace: dict[str, Any], name: str) -> Any:
    """Module ``__getattr__`` of an old package: ``name`` of the new package ``new``.

    A submodule that has an alias (``old.name`` in :data:`MOVED`) is imported through its
    alias (which warns for itself). Any other name of ``new`` makes the package warn once
    and copy all of ``new``'s names into ``namespace``. A name ``new`` lacks raises
    :class:`AttributeError` without a warning (``hasattr`` probes stay silent).
    """
    sub = f"{old}.{name}"
    if sub in MOVED:
        return importlib.import_module(sub)
    if not hasattr(new, name):
        raise AttributeError(f"module {old!r} has no attribute {name!r}")
    if not namespace.get("_smahc_moved_warned"):
        namespace["_smahc_moved_warned"] = True
        _copy(old, new, namespace)
        _warn(old)
    return getattr(new, name)
