"""The stability map: the scan along ``lambda`` at each temperature (the ``(dT, lambda)`` plane).

Contract: :func:`stability_map` runs
:func:`solver.flutter.stability.stability_along_lambda` at each ``dT`` (the ``lambda = 0``
state continued in ``dT``) and returns a :class:`StabilityMap` (one
:class:`~solver.flutter.intervals.StabilityScan` per temperature, None where the static
state at ``lambda = 0`` did not converge), with its JSON form and table rows. The figure of
the map is application code (:mod:`smahc.stability_plot`).

Why a module: the map is a loop over temperature around the single-temperature driver,
like :func:`solver.flutter.boundary_over_temperature`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SmahcInputError
from ..flutter_kernels import blas_threads
from ..model import PanelModel
from .aerostatic import _is_postbuckled
from .criteria import CRITERIA
from .stability import stability_along_lambda


# ----------------------------------------------------------------------------- over dT
@dataclass(frozen=True)
class StabilityMap:
    """Stability over the ``(dT, lambda)`` plane: one :class:`StabilityScan` per ``dT``.

    Attributes
    ----------
    dT : ndarray, shape (m,)
        Temperature rises (deg C), in continuation order.
    lam_max : float
    scans : tuple of StabilityScan or None
        None where the static state at ``lambda = 0`` did not converge.
    log : tuple of str
    """

    dT: np.ndarray
    lam_max: float
    scans: tuple
    log: tuple = ()

    def lambda_cr(self, criterion: str) -> np.ndarray:
        """First instability under ``criterion`` at each ``dT`` (NaN when none)."""
        return np.array([np.nan if s is None else s.lambda_cr(criterion) for s in self.scans])

    @property
    def lambda_fold(self) -> np.ndarray:
        return np.array([np.nan if s is None else s.lambda_fold for s in self.scans])

    def to_dict(self) -> dict:
        """JSON-ready: per ``dT`` the intervals, first boundaries, fold and status."""
        out = {"dT": [float(t) for t in self.dT], "lam_max": self.lam_max,
               "intervals": [[] if s is None else [i.to_dict() for i in s.intervals]
                             for s in self.scans],
               "status": ["static_not_converged" if s is None else s.status
                          for s in self.scans],
               "static_failure": ["static state at lambda = 0 did not converge" if s is None
                                  else s.static_failure for s in self.scans],
               "lambda_fold": [_num(v) for v in self.lambda_fold]}
        for c in CRITERIA:
            out[f"lambda_cr_{c}"] = [_num(v) for v in self.lambda_cr(c)]
        return out

    def rows(self) -> list[tuple]:
        """``(dT, kind, criterion, start, end, pair, frequency, branch)`` per interval."""
        rows = []
        for t, s in zip(self.dT, self.scans, strict=True):
            for i in (() if s is None else s.intervals):
                rows.append((float(t), i.kind, i.criterion, i.start, i.end, i.pair,
                             i.frequency, i.branch))
        return rows


def _num(v):
    return None if v is None or not np.isfinite(v) else float(v)


def stability_map(model: PanelModel, dTs, *, lam_max: float = 1200.0, progress=None,
                  jobs: int = 1, **kwargs) -> StabilityMap:
    """:func:`stability_along_lambda` at each temperature (the ``(dT, lambda)`` plane).

    Each temperature's state at ``lambda = 0`` is continued from the previous one's (steps
    of at most 5 C, as :func:`solver.flutter.boundary_over_temperature` does), so the
    postbuckled branch is kept along the sweep. These states are found first (in order);
    the scans along ``lambda`` are then independent of each other, and with ``jobs > 1``
    run in that many forked worker processes (one BLAS thread each; the result is the same
    and in the same order as with ``jobs = 1``; serial where ``fork`` is not available).

    Parameters
    ----------
    model : PanelModel
    dTs : array_like, shape (m,)
        Temperature rises (deg C), in continuation order, finite, at least one.
    lam_max : float
    progress : callable, optional
        Called with the number of temperatures done.
    jobs : int
        Worker processes for the scans (1: in this process).
    **kwargs
        Passed to :func:`stability_along_lambda`.

    Returns
    -------
    StabilityMap
    """
    from ..static import static_path

    dTs = np.asarray(dTs, dtype=float).ravel()
    if dTs.size == 0 or not np.all(np.isfinite(dTs)):
        raise SmahcInputError("dT", "must be a non-empty list of finite numbers")
    if isinstance(lam_max, bool) or not np.isfinite(lam_max) or lam_max <= 0:
        raise SmahcInputError("lam_max", f"must be a positive finite number (got {lam_max!r})")
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise SmahcInputError("jobs", f"must be an integer >= 1 (got {jobs!r})")
    log, starts = [], []
    W, prev = None, 0.0
    with blas_threads(1):
        for dT in dTs:
            values = np.linspace(prev, dT, max(1, int(np.ceil(abs(dT - prev) / 5.0))) + 1)
            st = static_path(model, values, "dT", W0=W).states[-1]
            if st.converged:
                W, prev = st.W, float(dT)
                starts.append(st.W)
            else:
                starts.append(None)
                log.append(f"dT = {dT:g}: static state at lambda = 0 did not converge")
    todo = [i for i, w in enumerate(starts) if w is not None]
    scans = [None] * len(dTs)
    done = [len(dTs) - len(todo)]

    def finish(i, s):
        if _is_postbuckled(model, starts[i]) and not s.postbuckled:
            from dataclasses import replace

            s = replace(s, postbuckled=True)
        scans[i] = s
        done[0] += 1
        if progress is not None:
            progress(done[0])

    ctx = _fork_context() if jobs > 1 and len(todo) > 1 else None
    if ctx is None:
        with blas_threads(1):
            for i in todo:
                finish(i, stability_along_lambda(model, float(dTs[i]), lam_max=lam_max,
                                                 W0=starts[i], **kwargs))
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        _WORK["args"] = (model, dTs, starts, float(lam_max), kwargs)
        try:
            with ProcessPoolExecutor(min(int(jobs), len(todo)), mp_context=ctx) as ex:
                futs = [ex.submit(_scan_one, i) for i in reversed(todo)]  # hardest last dT first
                for f in as_completed(futs):
                    finish(*f.result())
        finally:
            _WORK.clear()
    return StabilityMap(dTs, float(lam_max), tuple(scans), tuple(log))


#: what the forked workers of :func:`stability_map` read (set in the parent before the fork)
_WORK: dict = {}


def _fork_context():
    import multiprocessing

    try:
        return multiprocessing.get_context("fork")
    except ValueError:
        return None


def _scan_one(i):
    model, dTs, starts, lam_max, kwargs = _WORK["args"]
    with blas_threads(1):
        return i, stability_along_lambda(model, float(dTs[i]), lam_max=lam_max, W0=starts[i],
                                         **kwargs)
