"""The result of the stability scan along ``lambda``: intervals of instability.

Contract: :class:`StabilityInterval` is one interval of ``lambda`` where the aerostatic
state is unstable (``kind`` in :data:`KINDS`: flutter under one criterion, divergence, or a
fold; its ends, the brackets and verification of each end, the merging pair, its
frequency, the branch); :class:`StabilityScan` is what
:func:`solver.flutter.stability.stability_along_lambda` returns at one temperature (every
interval, the fold, the evaluated states and the diagnostics of the scan).

Why a module: these frozen records flow from the driver to the boundary summary
(:func:`solver.flutter.result_from_scan`), the stability map and the applications (JSON,
figures, the flutter table), none of which needs the driver itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

KINDS = ("flutter", "fold", "divergence")


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class StabilityInterval:
    """One interval of ``lambda`` where the aerostatic state is unstable.

    Attributes
    ----------
    kind : {"flutter", "fold", "divergence"}
    criterion : {"coalescence", "damped"} or None
        The flutter criterion; None for a fold or divergence (they count under both).
    start, end : float
        Ends in ``lambda``; ``end`` None when the interval is still open at ``lam_max``
        (or, for a fold, when no state was found beyond it).
    pair : tuple of int or None
        Mode labels (0-based, in ``Re kbar`` order at the start of the branch, followed
        by MAC) of the pair that merged (flutter) or of the mode whose ``kbar`` crossed
        zero (divergence: ``(j, j)``).
    frequency : float
        ``omega / omega0`` at ``start``: ``sqrt(Re kbar)`` of the merged pair
        (coalescence), ``Im(Omega) / omega0`` of the unstable root (damped); NaN for a
        fold or divergence.
    start_bracket, end_bracket : tuple of float
        Brackets ``(lo, hi)`` of the ends (full problem, width ``<= tol``; for a fold
        the last converged ``lambda`` on the branch and the fold); NaN when open.
    verified : bool
        Both ends confirmed by the full condensed eigenproblem (a fold: by the
        arc-length path's limit point).
    branch : int
        Static branch (0 from ``lambda = 0``; 1, 2, ... after each fold).
    note : str
    pair_at_start : tuple of int or None
        The same pair as 0-based indices in ``Re kbar`` order at ``start`` (what
        :attr:`solver.flutter.FlutterResult.pair` reports).
    """

    kind: str
    criterion: str | None
    start: float
    end: float | None
    pair: tuple | None = None
    frequency: float = float("nan")
    start_bracket: tuple = (float("nan"), float("nan"))
    end_bracket: tuple = (float("nan"), float("nan"))
    verified: bool = False
    branch: int = 0
    note: str = ""
    pair_at_start: tuple | None = None

    def applies_to(self, criterion: str) -> bool:
        """True when the interval counts under ``criterion``."""
        return self.criterion is None or self.criterion == criterion

    def to_dict(self) -> dict:
        """JSON-ready ``{"kind", "criterion", "start", "end", "pair", ...}``."""
        def num(v):
            return None if v is None or not np.isfinite(v) else float(v)
        return {"kind": self.kind, "criterion": self.criterion, "start": num(self.start),
                "end": num(self.end), "pair": None if self.pair is None else list(self.pair),
                "frequency": num(self.frequency), "branch": self.branch,
                "verified": bool(self.verified),
                "start_bracket": [num(v) for v in self.start_bracket],
                "end_bracket": [num(v) for v in self.end_bracket], "note": self.note}


@dataclass(frozen=True)
class StabilityScan:
    """Stability of one panel at one temperature along ``lambda`` in ``[0, lam_max]``.

    Attributes
    ----------
    dT, lam_max : float
    intervals : tuple of StabilityInterval
        Every unstable interval found, sorted by start.
    status : str
        ``"complete"`` (scanned to ``lam_max``, or to a fold beyond which no state was
        found), ``"static_not_converged"`` (arc-length continuation failed: see
        ``static_failure``), ``"no_initial_state"``.
    static_failure : str
        Why the continuation failed ("" otherwise).
    lam : ndarray, shape (m,)
        ``lambda`` of every evaluated converged state, in scan order (sorted within a
        branch).
    branch : ndarray of int, shape (m,)
    margins : dict of str to ndarray, shape (m,)
        ``"coalescence"``, ``"damped"``, ``"divergence"`` margins (positive: unstable) at
        each state (projected problem).
    kbar : ndarray of complex, shape (m, n_modes)
        Lowest eigenvalues at each state (projected problem), sorted by ``Re``.
    wmax_over_h : ndarray, shape (m,)
    lambda_fold : float
        First fold (NaN when none).
    fold_path : object or None
        The :class:`solver.static.ArcLengthPath` through the first fold.
    tol, margin_res, dlam_max, dlam_min, mac_min : float
    n_modes : int
    evaluations, full_evaluations, refused_steps, forced_steps, inserted : int
    log : tuple of str
    postbuckled : bool
        The panel is flat and buckled at ``lambda = 0``.
    lam_scanned : float
        Largest ``lambda`` scanned (``lam_max`` unless the scan ended at a fold, failed,
        or stopped early: ``stop_after``).
    states : tuple of ndarray
        Static state ``W`` at each of ``lam``.
    """

    dT: float
    lam_max: float
    intervals: tuple
    status: str
    static_failure: str
    lam: np.ndarray
    branch: np.ndarray
    margins: dict
    kbar: np.ndarray
    wmax_over_h: np.ndarray
    lambda_fold: float
    fold_path: object = field(default=None, repr=False)
    tol: float = 0.1
    margin_res: float = 0.02
    dlam_max: float = 10.0
    dlam_min: float = 0.05
    mac_min: float = 0.9
    n_modes: int = 6
    evaluations: int = 0
    full_evaluations: int = 0
    refused_steps: int = 0
    forced_steps: int = 0
    inserted: int = 0
    log: tuple = ()
    postbuckled: bool = False
    lam_scanned: float = float("nan")
    states: tuple = field(default=(), repr=False)

    def state_near(self, lam: float, branch: int = 0):
        """The evaluated static state of ``branch`` nearest to ``lam`` (``(lam_i, W_i)``)."""
        idx = np.flatnonzero(self.branch == branch)
        if idx.size == 0:
            return None
        i = idx[np.argmin(np.abs(self.lam[idx] - lam))]
        return float(self.lam[i]), self.states[i]

    def intervals_for(self, criterion: str) -> tuple:
        """The intervals that count under ``criterion`` (its flutter, every fold/divergence)."""
        return tuple(i for i in self.intervals if i.applies_to(criterion))

    def lambda_cr(self, criterion: str) -> float:
        """Start of the first interval under ``criterion``, whatever its kind (NaN if none)."""
        s = [i.start for i in self.intervals_for(criterion)]
        return float(min(s)) if s else float("nan")

    def first(self, criterion: str):
        """The first interval under ``criterion`` (None if none).

        Where the branch folds and the panel snaps onto a branch that is unstable from its
        start, the remote branch's interval opens at the fold's ``lambda``; when the first
        interval ties with a confirmed fold (the same ``lambda`` to 1e-9), the fold is
        first, whether that interval could be bracketed or not: the loss of stability is
        the snap-through, the remote interval applies after it (both stay listed)."""
        iv = self.intervals_for(criterion)
        if not iv:
            return None
        f = min(iv, key=lambda i: i.start)
        fold = next((i for i in iv if i.kind == "fold" and i.verified
                     and abs(i.start - f.start) <= 1e-9 * max(1.0, abs(f.start))), None)
        return f if fold is None else fold

    def lambda_flutter(self, criterion: str) -> float:
        s = [i.start for i in self.intervals if i.kind == "flutter" and i.criterion == criterion]
        return float(min(s)) if s else float("nan")

    @property
    def lambda_div(self) -> float:
        s = [i.start for i in self.intervals if i.kind == "divergence"]
        return float(min(s)) if s else float("nan")

    def unstable(self, criterion: str, lam) -> np.ndarray:
        """Whether ``lam`` (array) lies in an interval under ``criterion`` (beyond an open
        fold counts as unstable)."""
        lam = np.asarray(lam, dtype=float)
        out = np.zeros(lam.shape, dtype=bool)
        for i in self.intervals_for(criterion):
            end = np.inf if i.end is None else i.end
            out |= (lam >= i.start) & (lam <= end)
        return out


