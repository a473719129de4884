"""smahc solver: FE model, laminate, flutter and reduced-order model of SMAHC panels.

Thermal buckling and supersonic flutter of shape-memory-alloy hybrid composite panels after
Ibrahim, Yoo & Lee. This package imports numpy, scipy and numba only; importing it is cheap
(submodules are imported on demand: ``from solver.config import load_config``).

Modules (foundation)
--------------------
``solver.errors``     exceptions (``ConfigError``, ``SmahcInputError``, ``ConvergenceError``)
``solver.config``     TOML / dict configuration validated into frozen dataclasses
``solver.presets``    the paper's panels as named presets
``solver.materials``  host composite, Nitinol tables, SMA hybrid micromechanics
``solver.laminate``   A, B, D, thermal and recovery resultants as pure functions of T
``solver.io``         JSON conversion and atomic file writes
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
