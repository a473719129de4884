r"""Static paths and flutter boundaries over the temperature rise ``dT``.

Contract
--------
:func:`static_series` and :func:`boundary_series` take a panel (a
:class:`~solver.model.PanelModel`, a :class:`~solver.config.PanelConfig`, a preset name or
a JSON-able spec of :func:`make_config`) and a grid of ``dT`` (C) and return the frozen
:class:`StaticSeries` (``w/h`` at ``lambda = 0``, Figs. 4-6) and :class:`BoundarySeries`
(``lambda_cr``, the damped boundary, divergence, the static state, a status and every
unstable interval per point, Figs. 10-11). The static state is continued in ``dT`` (steps of
at most 5 C); a point whose static state fails is reported, never returned as a number.

Why here: the series are pure computation used by the reproduction
(:mod:`smahc.reproduce`) and by ``smahc sweep`` (:mod:`smahc.sweep`) alike, so they
belong to the library; the figures, target checks and report built on them do not.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["StaticSeries", "BoundarySeries", "make_config", "static_series",
           "boundary_series"]


@dataclass(frozen=True)
class StaticSeries:
    """Static path at ``lambda = 0`` over ``dT`` (Figs. 4-6).

    Attributes
    ----------
    label : str
    config : dict
        ``{"preset": ..., "overrides": {...}}`` or ``{"config": <TOML-layout dict>}``.
    dT : ndarray, shape (m,)
        Temperature rises (C).
    wmax_over_h : ndarray, shape (m,)
        Signed largest ``|w|/h`` (NaN where Newton did not converge).
    w_center_over_h : ndarray, shape (m,)
        ``w/h`` at ``(a/2, b/2)`` (NaN where not converged).
    converged : ndarray of bool, shape (m,)
    log : tuple of str
    """

    label: str
    config: dict
    dT: np.ndarray
    wmax_over_h: np.ndarray
    w_center_over_h: np.ndarray
    converged: np.ndarray
    log: tuple

    def to_dict(self) -> dict:
        return {"label": self.label, "config": self.config, "dT": self.dT,
                "wmax_over_h": self.wmax_over_h, "w_center_over_h": self.w_center_over_h,
                "converged": self.converged, "log": list(self.log)}


@dataclass(frozen=True)
class BoundarySeries:
    """Flutter boundary over ``dT`` with the static state and a status per point.

    Attributes
    ----------
    label : str
    config : dict
    dT : ndarray, shape (m,)
    lambda_cr, lambda_cr_damped, lambda_div, omega_cr : ndarray, shape (m,)
        Coalescence boundary, damped boundary, divergence below flutter and the
        nondimensional flutter frequency (NaN where not found).
    wmax_over_h : ndarray, shape (m,)
        Signed largest ``|w|/h`` of the static state at ``lambda = 0`` (NaN if failed).
    status : tuple of str
        Per point: :class:`solver.flutter.FlutterResult` statuses
        (``"flutter"``, ``"flutter_postbuckled"``, ``"divergence"``,
        ``"static_not_converged"``, ``"no_flutter_below_lam_max"``, ``"unstable_at_zero"``).
    pair : tuple
        Per point, the 0-based pair of eigenvalues that merged (or None).
    lambda_static_limit : ndarray, shape (m,)
        Where the aerostatic branch ended below any boundary (a fold: snap-through), the
        point then being ``"static_not_converged"``; NaN otherwise (and with a
        :mod:`solver.flutter` that does not report it).
    branch_switch : ndarray of bool, shape (m,)
        The aerostatic branch ended and the flat state was taken (:mod:`solver.flutter`
        log): the boundary there lies on the flat branch.
    criterion : str
    n_modes : int
    log : tuple of str
    intervals : tuple of list of dict
        Per point, every unstable interval of ``lambda`` found (issue 20:
        :meth:`solver.flutter.StabilityInterval.to_dict`, flutter under each criterion,
        folds, divergence), up to where the scan stopped.
    lambda_fold : ndarray, shape (m,)
        First fold of the aerostatic branch (NaN when none).
    """

    label: str
    config: dict
    dT: np.ndarray
    lambda_cr: np.ndarray
    lambda_cr_damped: np.ndarray
    lambda_div: np.ndarray
    omega_cr: np.ndarray
    wmax_over_h: np.ndarray
    status: tuple
    pair: tuple
    lambda_static_limit: np.ndarray
    branch_switch: np.ndarray
    criterion: str
    n_modes: int
    log: tuple
    intervals: tuple = ()
    lambda_fold: np.ndarray | None = None

    def boundary(self, criterion: str | None = None) -> np.ndarray:
        """``lambda_cr`` or ``lambda_cr_damped`` (default: the series' criterion)."""
        c = criterion or self.criterion
        return self.lambda_cr if c == "coalescence" else self.lambda_cr_damped

    def to_dict(self) -> dict:
        return {"label": self.label, "config": self.config, "dT": self.dT,
                "lambda_cr": self.lambda_cr, "lambda_cr_damped": self.lambda_cr_damped,
                "lambda_div": self.lambda_div, "omega_cr": self.omega_cr,
                "wmax_over_h": self.wmax_over_h, "status": list(self.status),
                "pair": [list(p) if p else None for p in self.pair],
                "lambda_static_limit": self.lambda_static_limit,
                "branch_switch": self.branch_switch, "criterion": self.criterion,
                "n_modes": self.n_modes, "log": list(self.log),
                "intervals": [list(row) for row in self.intervals],
                "lambda_fold": self.lambda_fold}


def make_config(spec: Mapping[str, Any]):
    """A :class:`~solver.config.PanelConfig` from a JSON-able spec.

    Parameters
    ----------
    spec : Mapping
        ``{"preset": NAME, "overrides": {dotted: value}}`` or ``{"config": dict}`` (the
        TOML layout) with optional ``"overrides"``.
    """
    from solver.config import from_dict, load_config, with_overrides

    base = load_config(spec["preset"]) if "preset" in spec else from_dict(spec["config"])
    over = spec.get("overrides") or {}
    return with_overrides(base, over) if over else base


def _model(source):
    from solver.model import PanelModel, build_model

    if isinstance(source, PanelModel):
        return source
    if isinstance(source, Mapping) and ("preset" in source or "config" in source):
        return build_model(make_config(source))
    return build_model(source)


def static_series(source, dTs: Sequence[float], label: str = "",
                  spec: Mapping | None = None) -> StaticSeries:
    """Static path at ``lambda = 0`` over ``dT`` (continuation, postbuckled seed for plates).

    Parameters
    ----------
    source : PanelModel, PanelConfig, preset name or spec mapping (:func:`make_config`)
    dTs : sequence of float, shape (m,)
        Increasing temperature rises (C), starting at 0 for a path from rest.
    label : str
    spec : Mapping, optional
        Recorded as the series' ``config`` (default: `source` when it is a mapping).

    Returns
    -------
    StaticSeries
    """
    from solver.static import static_path

    model = _model(source)
    dT = np.asarray(dTs, dtype=float)
    path = static_path(model, dT, "dT")
    return StaticSeries(label, dict(spec or (source if isinstance(source, Mapping) else {})), dT,
                        path.wmax_over_h, path.w_center_over_h, path.converged, path.log)


def boundary_series(source, dTs: Sequence[float], *, label: str = "",
                    spec: Mapping | None = None, criterion: str = "coalescence",
                    n_modes: int = 4, lam_step: float = 50.0, lam_max: float = 3000.0,
                    tol: float = 0.1, progress: Callable[[int], None] | None = None,
                    complete: bool = False) -> BoundarySeries:
    """Flutter boundary and static state over ``dT`` (paper Figs. 10-11).

    The static state at ``lambda = 0`` is continued in ``dT`` from one point to the next
    (steps of at most 5 C, the postbuckled branch of a flat panel seeded), as
    :func:`solver.flutter.boundary_over_temperature` does; a point whose static state does
    not converge is reported ``"static_not_converged"`` with NaN boundaries, and the next
    point continues from the last converged state.

    Parameters
    ----------
    source : PanelModel, PanelConfig, preset name or spec mapping
    dTs : sequence of float, shape (m,)
        Increasing temperature rises (C).
    label : str
    spec : Mapping, optional
        Recorded as ``config``.
    criterion, n_modes, lam_step, lam_max, tol, complete
        As :func:`solver.flutter.flutter_boundary` (``complete``: every interval up to
        ``lam_max``, the stability map, instead of stopping at the first boundaries).
    progress : callable, optional
        Called with the number of points done.

    Returns
    -------
    BoundarySeries
    """
    from solver.flutter import flutter_boundary
    from solver.static import static_path

    model = _model(source)
    dT = np.asarray(dTs, dtype=float)
    m = len(dT)
    nan = np.full(m, np.nan)
    lam_cr, lam_d, lam_div, om, wmax, lim, fold = (nan.copy() for _ in range(7))
    intervals: list[list] = []
    status: list[str] = []
    pairs: list = []
    switch = np.zeros(m, dtype=bool)
    log: list[str] = []
    W = None
    prev = 0.0
    postbuckled = False
    for i, t in enumerate(dT):
        n = max(1, int(math.ceil(abs(t - prev) / 5.0)))
        path = static_path(model, np.linspace(prev, t, n + 1), "dT", W0=W)
        log.extend(f"dT={t:g}: {s}" for s in path.log)
        st = path.states[-1]
        if not st.converged:
            status.append("static_not_converged")
            pairs.append(None)
            intervals.append([])
            log.append(f"dT={t:g}: static state at lambda = 0 did not converge ({st.status})")
        else:
            W, prev = st.W, float(t)
            wmax[i] = st.wmax_over_h
            postbuckled = bool(model.is_flat and np.max(np.abs(model.nodal_deflection(W)))
                               > 1e-3 * model.h)
            r = flutter_boundary(model, float(t), criterion=criterion, W0=W, n_modes=n_modes,
                                 lam_step=lam_step, lam_max=lam_max, tol=tol,
                                 complete=complete)
            intervals.append([i.to_dict() for i in getattr(r, "intervals", ())])
            fold[i] = getattr(r, "lambda_fold", np.nan)
            s = r.status
            if postbuckled and s == "flutter":
                s = "flutter_postbuckled"
            status.append(s)
            pairs.append(tuple(int(k) for k in r.pair) if r.pair else None)
            lam_cr[i], lam_d[i], lam_div[i], om[i] = (r.lambda_cr, r.lambda_cr_damped,
                                                      r.lambda_div, r.omega_cr)
            lim[i] = getattr(r, "lambda_static_limit", np.nan)
            switch[i] = any("took the flat state" in s_ for s_ in r.log)
            log.extend(f"dT={t:g}: {s_}" for s_ in r.log)
        if progress is not None:
            progress(i + 1)
    return BoundarySeries(label, dict(spec or (source if isinstance(source, Mapping) else {})),
                          dT, lam_cr, lam_d, lam_div, om, wmax, tuple(status), tuple(pairs),
                          lim, switch, criterion, int(n_modes), tuple(log), tuple(intervals),
                          fold)


def _static_at(model, dT: float, W0=None):
    """Static state at ``(dT, lambda = 0)`` by continuation from ``dT = 0`` (<= 5 C steps)."""
    from solver.static import static_path

    n = max(1, int(math.ceil(abs(dT) / 5.0)))
    return static_path(model, np.linspace(0.0, dT, n + 1), "dT", W0=W0).states[-1]
