"""Codes and record layouts shared by the Newmark kernels and their wrappers.

Contract
--------
Plain integers, read by the numba kernels as globals (frozen at compile time) and by the
Python wrappers: the per-panel status codes (``STATUS_*``), the Jacobian policies
(``MODE_*``), the predictors (``PREDICTOR_*``), the stopping tests (``STOP_*``) with their
two constants (``REMEASURE_EVERY``, ``NOISE_FLOOR``), the layout of the per-panel integer
info record (``INFO_*``, ``INFO_SIZE`` entries) and the row counts of the vector work
arrays (``N_VEC_N``, ``N_VEC_X``). What each code means is in :mod:`solver.rom.newmark`.

Why a module of its own: the serial kernel (:mod:`solver.rom.newmark`), the lane kernel
(:mod:`solver.rom.lanes`), the wrappers (:mod:`solver.rom.integrator`) and the
environment's kernel share them; a change here changes every kernel (their numba caches are
flushed through :func:`solver.rom.kernel_cache.flush_if_stale`).
"""

from __future__ import annotations

__all__ = [
    "INFO_CLAMPED",
    "INFO_ITER_MAX",
    "INFO_ITER_TOTAL",
    "INFO_REFRESHES",
    "INFO_SIZE",
    "INFO_STATUS",
    "INFO_STEPS",
    "MODE_ADAPTIVE",
    "MODE_FULL",
    "MODE_PREDICTOR",
    "MODE_REUSE",
    "NOISE_FLOOR",
    "N_VEC_N",
    "N_VEC_X",
    "PREDICTOR_ADAPTIVE",
    "PREDICTOR_CONSTANT",
    "PREDICTOR_EXTRAPOLATED",
    "PREDICTOR_LINEARISED",
    "REMEASURE_EVERY",
    "STATUS_NEWTON",
    "STATUS_NONFINITE",
    "STATUS_OK",
    "STOP_CONTRACTION",
    "STOP_PLAIN",
    "STOP_PREDICTED",
]

STATUS_OK = 0
STATUS_NEWTON = 1
STATUS_NONFINITE = 2

MODE_FULL = 0
MODE_PREDICTOR = 1
MODE_REUSE = 2
MODE_ADAPTIVE = 3

PREDICTOR_CONSTANT = 0  # a_{n+1} ~ a_n
PREDICTOR_EXTRAPOLATED = 1  # a_{n+1} ~ 2 a_n - a_{n-1}
PREDICTOR_ADAPTIVE = 2  # per coordinate, whichever of the two was better at the last step
PREDICTOR_LINEARISED = 3  # linear part solved exactly, nonlinear force extrapolated

STOP_PLAIN = 0  # ||du_k|| <= tol (q_scale + ||q||) only
STOP_CONTRACTION = 1  # ... or the contraction estimate of the remaining error
STOP_PREDICTED = 2  # ... or, after one Newton step, the Newton constant of a recent step

#: with ``STOP_PREDICTED``, at least every this many steps one step takes a second
#: iteration, which re-measures the Newton constant used for the one-iteration test
REMEASURE_EVERY = 8
#: the Newton constant is measured as max(||du_2||, NOISE_FLOOR * bound) / ||du_1||^2, so a
#: second correction lost in round-off cannot make the estimate arbitrarily small
NOISE_FLOOR = 0.01

# layout of the per-panel integer info record (int64, INFO_SIZE,)
INFO_STATUS = 0
INFO_STEPS = 1
INFO_ITER_MAX = 2
INFO_ITER_TOTAL = 3
INFO_REFRESHES = 4
INFO_CLAMPED = 5
INFO_SIZE = 6

# number of rows in the (.., N) and (.., N + P) vector work arrays
N_VEC_N = 16
N_VEC_X = 3
