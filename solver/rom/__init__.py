"""Exact cubic reduced-order model (ROM) of the FE panel (formulation sec. 7).

Modules
-------
``solver.rom.reduce``
    :func:`reduce_model` -> :class:`ReducedModel`: the temperature grid, the (certified)
    build, through the cache; its pieces are ``solver.rom.basis`` (modal basis and FE
    shapes), ``solver.rom.coefficients`` (exact membrane condensation, the cubic
    coefficients ``r0, K1, K2, K3`` at one temperature) and ``solver.rom.model``
    (:class:`ReducedModel`, ``ALGORITHM_VERSION``).
``solver.rom.static``
    :func:`rom_static_state`, :func:`rom_static_path`, :func:`rom_static_state_at`:
    Newton and continuation on the ROM's static equations.
``solver.rom.cache``
    On-disk cache of reduced models (validated ``.npz``).
``solver.rom.newmark``, ``solver.rom.lanes``, ``solver.rom.integrator``
    Numba Newmark kernels (serial and lane engines) and their wrappers (time integration);
    the serial kernel's pieces are ``solver.rom.codes`` (status codes and record layouts),
    ``solver.rom.interp`` (temperature interpolation), ``solver.rom.dense_lu`` and
    ``solver.rom.packed`` (the cubic product); ``solver.rom.system`` holds
    :class:`~solver.rom.system.CubicSystem`, the ROM as the kernels take it.
``solver.rom.precompile``
    :func:`precompile`: numba's cache of both engines warmed in two processes
    (``smahc compile``).

This package stays light: importing it imports nothing (no numba); the names below
are resolved lazily on first access.
"""

from __future__ import annotations

import importlib

__all__ = [
    "ReducedModel",
    "reduce_model",
    "rom_static_state",
    "rom_static_path",
    "rom_static_state_at",
    "precompile",
]

_LAZY = {
    "ReducedModel": "solver.rom.model",
    "reduce_model": "solver.rom.reduce",
    "rom_static_state": "solver.rom.static",
    "rom_static_path": "solver.rom.static",
    "rom_static_state_at": "solver.rom.static",
    "precompile": "solver.rom.precompile",
}


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'solver.rom' has no attribute {name!r}")
    return getattr(importlib.import_module(mod), name)


def __dir__():
    return sorted(list(globals()) + list(_LAZY))
