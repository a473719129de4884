"""The stability map: the scan along ``lambda`` at each temperature (the ``(dT, lambda)`` plane).

Contract: :func:`stability_map` runs
:func:`solver.flutter.stability.stability_along_lambda` at each ``dT`` (the ``lambda = 0``
state continued in ``dT``) and returns a :class:`StabilityMap` (one
:class:`~solver.flutter.intervals.StabilityScan` per temperature, None where the static
state at ``lambda = 0`` did not converge), with its JSON form and table rows. The figure of
the map is application code (:mod:`smahc_env.stability_plot`).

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
                  **kwargs) -> StabilityMap:
    """:func:`stability_along_lambda` at each temperature (the ``(dT, lambda)`` plane).

    Each temperature's state at ``lambda = 0`` is continued from the previous one's (steps
    of at most 5 C, as :func:`solver.flutter.boundary_over_temperature` does), so the
    postbuckled branch is kept along the sweep.

    Parameters
    ----------
    model : PanelModel
    dTs : array_like, shape (m,)
        Temperature rises (deg C), in continuation order, finite, at least one.
    lam_max : float
    progress : callable, optional
        Called with the number of temperatures done.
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
    scans, log = [], []
    W, prev = None, 0.0
    with blas_threads(1):
        for i, dT in enumerate(dTs):
            values = np.linspace(prev, dT, max(1, int(np.ceil(abs(dT - prev) / 5.0))) + 1)
            path = static_path(model, values, "dT", W0=W)
            st = path.states[-1]
            if st.converged:
                W, prev = st.W, float(dT)
                s = stability_along_lambda(model, float(dT), lam_max=lam_max, W0=st.W,
                                           **kwargs)
                if _is_postbuckled(model, W) and not s.postbuckled:
                    from dataclasses import replace

                    s = replace(s, postbuckled=True)
                scans.append(s)
            else:
                scans.append(None)
                log.append(f"dT = {dT:g}: static state at lambda = 0 did not converge")
            if progress is not None:
                progress(i + 1)
    return StabilityMap(dTs, float(lam_max), tuple(scans), tuple(log))
