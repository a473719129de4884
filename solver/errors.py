"""Exceptions of smahc.

Every bad input raises exactly one exception whose message names the offending field and the
reason, e.g. ``config key 'panel.h': must be a positive finite number (got -0.001)``.

Classes
-------
SmahcError
    Common base of all smahc exceptions (catch this to catch them all).
ConfigError
    Invalid configuration (TOML file, dict, preset name, user table).
SmahcInputError
    Invalid non-configuration input (CLI argument, action, temperature, array shape).
MissingDependencyError
    An optional package (rerun, torch, stable-baselines3, dask, xarray) is not installed;
    the message names the extra that installs it.
ConvergenceError
    A solver was asked for a value it could not compute to the requested tolerance.
    Library results should normally *report* non-convergence in their diagnostics; this
    exception is for call sites that cannot return a result object.
"""

from __future__ import annotations

__all__ = [
    "SmahcError",
    "ConfigError",
    "SmahcInputError",
    "MissingDependencyError",
    "ConvergenceError",
]


class SmahcError(Exception):
    """Base class of all smahc exceptions."""


class ConfigError(SmahcError, ValueError):
    """Invalid configuration value.

    Parameters
    ----------
    key : str
        Dotted configuration key, e.g. ``"panel.h"`` or ``"laminate.layup[3]"``; an empty
        string for errors about a whole source (a missing file, a TOML syntax error).
    reason : str
        Why the value is refused, e.g. ``"must be a positive finite number (got -0.001)"``.
    source : str, optional
        Where the configuration came from (a file path or a preset name), prefixed to the
        message when given.

    Attributes
    ----------
    key, reason, source : str or None
        As given.
    """

    def __init__(self, key: str, reason: str, *, source: str | None = None) -> None:
        self.key = key
        self.reason = reason
        self.source = source
        super().__init__(key, reason)

    def __str__(self) -> str:
        prefix = f"{self.source}: " if self.source else ""
        if self.key:
            return f"{prefix}config key '{self.key}': {self.reason}"
        return f"{prefix}{self.reason}"

    def with_source(self, source: str) -> ConfigError:
        """Return a copy of this error that names its `source` (a file or preset)."""
        return ConfigError(self.key, self.reason, source=source)


class SmahcInputError(SmahcError, ValueError):
    """Invalid input that is not a configuration (CLI argument, action, temperature).

    Parameters
    ----------
    field : str
        Name of the offending input, e.g. ``"--dT"`` or ``"action"``.
    reason : str
        Why it is refused, e.g. ``"must be a finite number (got 'abc')"``.

    Attributes
    ----------
    field, reason : str
        As given.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(field, reason)

    def __str__(self) -> str:
        return f"input '{self.field}': {self.reason}"


class MissingDependencyError(SmahcInputError):
    """An optional dependency needed by the requested input is not installed.

    Parameters
    ----------
    field : str
        The input that needs it (``"--rrd"``), or ``""``.
    reason : str
        E.g. ``"needs the optional package rerun-sdk, which is not installed: pip install
        'smahc[viz]'"``.
    module, extra : str, optional
        The missing top-level module and the extra of ``pyproject.toml`` that installs it.
    """

    def __init__(self, field: str, reason: str, *, module: str | None = None,
                 extra: str | None = None) -> None:
        super().__init__(field, reason)
        self.module = module
        self.extra = extra

    def __str__(self) -> str:
        return f"input '{self.field}': {self.reason}" if self.field else self.reason


class ConvergenceError(SmahcError, RuntimeError):
    """A solver did not converge where the caller required a converged value.

    Parameters
    ----------
    what : str
        What failed to converge, e.g. ``"static Newton-Raphson at T = 66 C"``.
    reason : str
        Diagnostic summary, e.g. ``"residual 3.1e-2 after 50 iterations"``.
    diagnostics : dict, optional
        Machine-readable details (iterations, residual, status).
    """

    def __init__(self, what: str, reason: str, diagnostics: dict | None = None) -> None:
        self.what = what
        self.reason = reason
        self.diagnostics = dict(diagnostics or {})
        super().__init__(what, reason)

    def __str__(self) -> str:
        return f"{self.what}: {self.reason}"


def real_number(name: str, value, *, positive: bool = False, nonnegative: bool = False) -> float:
    """``value`` as a finite float, else one :class:`SmahcInputError` naming ``name``.

    ``bool`` is not a number; ``positive`` requires ``> 0``, ``nonnegative`` ``>= 0``.
    """
    import math

    if isinstance(value, bool):
        raise SmahcInputError(name, f"must be a real number, not a bool ({value!r})")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise SmahcInputError(name, f"must be a real number (got {value!r})") from None
    if not math.isfinite(x):
        raise SmahcInputError(name, f"must be finite (got {x})")
    if positive and not x > 0.0:
        raise SmahcInputError(name, f"must be > 0 (got {x:g})")
    if nonnegative and x < 0.0:
        raise SmahcInputError(name, f"must be >= 0 (got {x:g})")
    return x
