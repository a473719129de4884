"""Optional dependencies: which extra installs which module, and one clear error.

``rerun`` (``smahc[viz]``), ``torch`` and ``stable_baselines3`` (``smahc[rl]``), ``dask``,
``distributed``, ``xarray``, ``h5netcdf`` and ``h5py`` (``smahc[sweep]``) are imported only
at the edges. :func:`require` checks one up front (without importing it);
:func:`missing_dependency` turns an :class:`ImportError` caught anywhere into a
:class:`~solver.errors.MissingDependencyError` naming the extra (the CLI does this for
every command: one line, exit status 2).
"""

from __future__ import annotations

import importlib.util
import sys

from solver.errors import MissingDependencyError

__all__ = ["EXTRAS", "PACKAGES", "require", "is_available", "missing_dependency"]

#: importable top-level module -> extra of ``pyproject.toml`` that installs it
EXTRAS: dict[str, str] = {
    "rerun": "viz",
    "torch": "rl",
    "stable_baselines3": "rl",
    "dask": "sweep",
    "distributed": "sweep",
    "xarray": "sweep",
    "h5netcdf": "sweep",
    "h5py": "sweep",
}

#: importable module -> distribution name (where they differ)
PACKAGES: dict[str, str] = {"rerun": "rerun-sdk", "stable_baselines3": "stable-baselines3"}


def is_available(module: str) -> bool:
    """Whether ``module`` can be imported (found on the path, not blocked in
    ``sys.modules``), without importing it."""
    if module in sys.modules:
        return sys.modules[module] is not None
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def _error(module: str, field: str, feature: str | None) -> MissingDependencyError:
    top = module.split(".", 1)[0]
    extra = EXTRAS.get(top)
    dist = PACKAGES.get(top, top)
    what = f"{feature} needs" if feature else "needs"
    hint = f"pip install 'smahc[{extra}]'" if extra else f"pip install {dist}"
    return MissingDependencyError(field, f"{what} the optional package {dist}, which is not "
                                  f"installed: {hint}", module=top, extra=extra)


def require(modules: str | tuple[str, ...], field: str, feature: str | None = None) -> None:
    """Raise :class:`MissingDependencyError` unless every module can be imported.

    Parameters
    ----------
    modules : str or tuple of str
        Top-level module names (keys of :data:`EXTRAS`).
    field : str
        The input that asked for it (``"--rrd"``), named in the message.
    feature : str, optional
        What needs it (``"writing a rerun recording"``).
    """
    for m in (modules,) if isinstance(modules, str) else modules:
        if not is_available(m):
            raise _error(m, field, feature)


def missing_dependency(exc: BaseException, field: str = "") -> MissingDependencyError | None:
    """The :class:`MissingDependencyError` an :class:`ImportError` stands for, or None.

    The import error itself, or one in its ``__cause__`` / ``__context__`` chain (a
    wrapper such as the viz package's), must name a module of :data:`EXTRAS`; an import
    error of any other module (a bug or a broken install) gives None.
    """
    seen = 0
    e: BaseException | None = exc
    while e is not None and seen < 10:
        if isinstance(e, MissingDependencyError):
            return e
        if isinstance(e, ImportError):
            name = (getattr(e, "name", None) or "").split(".", 1)[0]
            if name in EXTRAS:
                return _error(name, field, None)
        e = e.__cause__ or e.__context__
        seen += 1
    return None
