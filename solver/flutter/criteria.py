"""Flutter criteria on the eigenvalues and the flutter result at one temperature.

Contract: :func:`indicators` turns the lowest ``n_modes`` eigenvalues ``kbar`` at one
``lambda`` into :class:`Indicators` (coalescence, damped and divergence flags and their
smooth margins, positive when unstable); :class:`FlutterResult` is what
:func:`solver.flutter.flutter_boundary` returns (boundaries, status, brackets, diagnostics).
``CRITERIA`` names the criteria that can set a result's status.

Why a module: the criteria are the definitions the boundary driver, the interval scan and
the tests share; keeping them apart from the drivers makes clear that both drivers locate
the sign change of the same margins.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

CRITERIA = ("coalescence", "damped")
_KEYS = ("coalescence", "damped", "divergence")
# ----------------------------------------------------------------------------- criteria
@dataclass(frozen=True)
class Indicators:
    """Stability indicators at one ``lambda`` (lowest ``n_modes`` eigenvalues).

    Attributes
    ----------
    lam : float
    kbar : ndarray of complex, shape (k,)
        The eigenvalues the criteria looked at (``k = n_modes``, or one fewer when the
        ``n_modes``-th is complex and its conjugate is not among them).
    g_a : float
    coalesced, damped_unstable, divergent : bool
        The three criteria (each ``margin > 0``).
    pair : tuple of int or None
        0-based indices of the first complex pair.
    coalescence_margin, damped_margin, divergence_margin : float
        Smooth margins (see the module docstring), positive exactly when the
        criterion holds.
    pair_margins : ndarray, shape (k - 1,)
        ``-Re[(k_{j+1} - k_j)^2] / (|k_j| + |k_{j+1}|)^2 - im_tol^2`` per adjacent pair.
    damped_margins : ndarray, shape (k,)
        ``(Im k_j^2 - g_a^2 Re k_j) / |k_j|^2 - im_tol^2`` per eigenvalue.
    pair_damped_margins : ndarray, shape (k - 1,)
        ``[-Re((k_{j+1} - k_j)^2) / 4 - g_a^2 Re(k_j + k_{j+1}) / 2] / ((|k_j| +
        |k_{j+1}|) / 2)^2 - im_tol^2`` per adjacent pair: equal to ``damped_margins``
        of a merged pair ``a +- i b`` and continuous (smooth) through the merge, so a
        root finder can follow the pair from below the coalescence to the damped
        boundary.
    """

    lam: float
    kbar: np.ndarray
    g_a: float
    coalesced: bool
    damped_unstable: bool
    divergent: bool
    pair: tuple[int, int] | None
    coalescence_margin: float = float("nan")
    damped_margin: float = float("nan")
    divergence_margin: float = float("nan")
    pair_margins: np.ndarray = field(default=None, repr=False)
    damped_margins: np.ndarray = field(default=None, repr=False)
    pair_damped_margins: np.ndarray = field(default=None, repr=False)

    def margin(self, key: str, ref: int | None = None) -> float:
        """Margin of ``"coalescence"``, ``"damped"`` or ``"divergence"``.

        With ``ref`` (the index of the pair, or of the eigenvalue, that crosses), the
        margin of that one alone, a smooth function of ``lambda`` through the
        crossing; it is replaced by the overall margin whenever their signs differ
        (another pair crossed), so its sign is always the criterion's.
        """
        overall = {"coalescence": self.coalescence_margin, "damped": self.damped_margin,
                   "divergence": self.divergence_margin}[key]
        local = None
        if ref is not None and key == "coalescence" and self.pair_margins is not None \
                and ref < len(self.pair_margins):
            local = float(self.pair_margins[ref])
        elif ref is not None and key == "damped" and self.pair_damped_margins is not None \
                and ref < len(self.pair_damped_margins):
            local = float(self.pair_damped_margins[ref])
        if local is None or (local > 0) != (overall > 0):
            return overall
        return local

    def crossing(self, key: str) -> int | None:
        """Index to follow for ``margin(key, ref)``: the merged pair or the least
        damped eigenvalue (None when the criterion does not hold)."""
        if not self.flag(key):
            return None
        if key == "coalescence":
            return None if self.pair is None else self.pair[0]
        if key == "damped" and self.damped_margins is not None:
            j = int(np.argmax(self.damped_margins))
            k = self.kbar
            for i in (j - 1, j):  # the merged pair holding the least damped eigenvalue
                if 0 <= i < len(k) - 1 and abs(k[i + 1] - np.conj(k[i])) <= 1e-8 * abs(k[i]) \
                        and abs(k[i].imag) > 0:
                    return i
        return None

    def flag(self, key: str) -> bool:
        return {"coalescence": self.coalesced, "damped": self.damped_unstable,
                "divergence": self.divergent}[key]


def pair_frequency(kbar) -> float:
    """Nondimensional frequency ``omega / omega0`` of a merged pair ``kbar``.

    The motion of an eigenvalue ``kbar`` without aerodynamic damping is
    ``exp(Omega t)`` with ``Omega / omega0 = sqrt(-kbar)``; its frequency is
    ``|Im sqrt(-kbar)| = sqrt((|kbar| + Re kbar) / 2)``, the mean over the pair. At the
    merge (``Im kbar = 0``, ``Re kbar > 0``) it is the paper's ``sqrt(Re kbar)``; a pair
    that is complex with ``Re kbar < 0`` (a branch reached beyond a snap-through) still
    oscillates, at a frequency that ``sqrt(max(Re kbar, 0))`` would give as 0.

    Parameters
    ----------
    kbar : array_like of complex, shape (2,)

    Returns
    -------
    float
    """
    k = np.asarray(kbar, dtype=complex)
    return float(np.mean(np.abs(np.sqrt(-k).imag)))


def indicators(kbar: np.ndarray, lam: float, g_a: float, n_modes: int,
               im_tol: float = 1e-6) -> Indicators:
    """Evaluate the three criteria on the lowest ``n_modes`` eigenvalues (sorted by Re).

    Parameters
    ----------
    kbar : ndarray of complex, shape (>= n_modes,)
        Eigenvalues sorted by real part; pass at least ``n_modes + 1`` so that a
        conjugate pair split by the window can be recognised and left out.
    lam, g_a : float
        ``lambda`` and ``g_a = sqrt(lambda C_a)``.
    n_modes : int
    im_tol : float
        Relative ``|Im kbar| / |kbar|`` above which an eigenvalue counts as complex.

    Returns
    -------
    Indicators
    """
    kall = np.asarray(kbar, dtype=complex)
    n = int(min(n_modes, len(kall)))
    k = kall[:n]
    mag = np.maximum(np.abs(k), 1e-300)
    cplx = np.abs(k.imag) > im_tol * mag
    if n >= 1 and cplx[-1] and len(kall) > n:
        # the last one's partner lies outside the window: drop the split pair
        partner = kall[n]
        if abs(partner - np.conj(k[-1])) <= 1e-8 * mag[-1]:
            n -= 1
            k, mag, cplx = k[:n], mag[:n], cplx[:n]
    kr, ki = k.real, k.imag
    tol2, g2 = im_tol**2, g_a**2
    pair = None
    if n >= 2:
        d = k[1:] - k[:-1]
        dd = -(d * d).real
        s = mag[1:] + mag[:-1]
        pm = dd / s**2 - tol2
        c_margin = float(pm.max())
        if (pm > 0).any():
            conj = cplx[:-1] & cplx[1:] & (np.abs(k[1:] - np.conj(k[:-1])) <= 1e-8 * mag[:-1])
            hits = (conj & (pm > 0)).nonzero()[0]
            if hits.size:
                pair = (int(hits[0]), int(hits[0]) + 1)
        pdm = (dd / 4 - g2 * (kr[1:] + kr[:-1]) / 2) / (s / 2) ** 2 - tol2
    else:
        pm = pdm = np.zeros(0)
        c_margin = -1.0 - tol2
    if n >= 1:
        dm = (ki**2 - g2 * kr) / mag**2 - tol2
        d_margin = float(dm.max())
        real = ~cplx
        v_margin = float((-kr[real]).max() / mag.max()) if real.any() else -1.0
    else:
        dm = np.zeros(0)
        d_margin, v_margin = -1.0, -1.0
    return Indicators(float(lam), k, float(g_a), c_margin > 0, d_margin > 0, v_margin > 0,
                      pair, c_margin, d_margin, v_margin, pm, dm, pdm)


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class FlutterResult:
    """Flutter boundary at one temperature.

    Attributes
    ----------
    dT : float
        Temperature rise (deg C).
    lambda_cr : float
        Coalescence boundary (NaN when not found), whatever ``criterion`` is; the paper's
        ``lambda_cr`` (also :attr:`lambda_cr_coalescence`). With ``scan="intervals"``: the
        start of the first interval under the coalescence criterion, whatever its kind
        (flutter, fold or divergence). The boundary under the result's own ``criterion``
        is :meth:`boundary` (what the ``smahc`` commands print as ``lambda_cr``:
        docs/stability.md, "lambda_cr and --criterion").
    lambda_cr_damped : float
        Damped boundary ``Im(kbar)^2 > g_a^2 Re(kbar)`` (NaN when not found); with
        ``scan="intervals"`` the first interval under the damped criterion.
    lambda_div : float
        Divergence (real ``kbar < 0``) below the flutter boundary, else NaN.
    omega_cr : float
        Nondimensional flutter frequency ``sqrt(Re kbar)`` (``omega / omega0``) of the
        merged pair at ``lambda_cr``.
    omega_cr_damped : float
        ``Im(Omega)/omega0`` of the unstable root at ``lambda_cr_damped``.
    pair : tuple of int or None
        0-based indices (in ``Re kbar`` order) of the pair that merged at ``lambda_cr``
        (the tracked mode labels are in ``intervals``).
    status : str
        The kind of the first interval under ``criterion``: ``"flutter"``,
        ``"flutter_postbuckled"`` (the panel is postbuckled at ``lambda = 0``; its
        aerostatic state at ``lambda_cr`` may have returned to flat), ``"fold"`` (the
        aerostatic branch turns back: snap-through), ``"divergence"``; or
        ``"no_flutter_below_lam_max"``, ``"unstable_at_zero"``, ``"static_not_converged"``
        (no static state at ``lambda = 0``, or arc-length continuation failed before any
        interval: see ``static_failure``), ``"not_converged"`` (the full eigenproblem did
        not confirm the bracket). With ``scan="grid"`` (the former driver) a fold is
        reported ``"static_not_converged"`` with ``lambda_static_limit``.
    criterion : str
        The criterion used for ``status`` (``"coalescence"`` or ``"damped"``).
    tol : float
        Bracket width in ``lambda`` (the boundaries are within ``tol`` of the truth of
        the discretised problem).
    n_modes : int
        How many of the lowest eigenvalues the criteria look at.
    evaluations : int
        Eigen solves used (projected and full).
    log : tuple of str
    converged : bool
        The boundary of ``criterion`` was bracketed to ``tol`` by the full problem.
    bracket, bracket_damped : tuple of float
        Final full-problem brackets ``(lo, hi)`` of the two boundaries (NaN when none).
    full_evaluations : int
        Full (non-projected) eigen solves among ``evaluations``.
    lambda_static_limit : float
        Where the aerostatic branch ended (last converged ``lambda``, to ``tol``) when it
        ended below the boundary; NaN otherwise.
    wmax_over_h : float
        Signed largest aerostatic deflection ``w / h`` at ``lambda_cr`` (at
        ``lambda_cr_damped`` for the damped criterion).
    intervals : tuple of solver.flutter.intervals.StabilityInterval
        (``scan="intervals"``) every unstable interval found up to ``lambda_scanned``:
        flutter under each criterion, folds and divergence (:mod:`solver.flutter.stability`).
    lambda_fold : float
        First fold of the aerostatic branch (NaN when none was met).
    lambda_flutter : float
        Start of the first flutter interval under ``criterion`` (NaN when none).
    static_failure : str
        Why arc-length continuation failed (``status == "static_not_converged"``).
    lambda_scanned : float
        How far in ``lambda`` the scan went (it stops once both criteria have an
        interval unless ``complete``, and at a fold beyond which no state exists).
    """

    dT: float
    lambda_cr: float
    lambda_cr_damped: float
    lambda_div: float
    omega_cr: float
    omega_cr_damped: float
    pair: tuple[int, int] | None
    status: str
    criterion: str
    tol: float
    n_modes: int
    evaluations: int
    log: tuple = field(default=())
    converged: bool = False
    bracket: tuple = (float("nan"), float("nan"))
    bracket_damped: tuple = (float("nan"), float("nan"))
    full_evaluations: int = 0
    lambda_static_limit: float = float("nan")
    wmax_over_h: float = float("nan")
    intervals: tuple = ()
    lambda_fold: float = float("nan")
    lambda_flutter: float = float("nan")
    static_failure: str = ""
    lambda_scanned: float = float("nan")

    def intervals_for(self, criterion: str | None = None) -> tuple:
        """The intervals under ``criterion`` (default: the result's own)."""
        c = criterion or self.criterion
        return tuple(i for i in self.intervals if i.applies_to(c))

    @property
    def lambda_cr_coalescence(self) -> float:
        """The coalescence boundary (the field ``lambda_cr``), by its criterion's name."""
        return self.lambda_cr

    def boundary(self, criterion: str | None = None) -> float:
        """The boundary of ``criterion`` (default: the result's own): ``lambda_cr`` of the
        ``smahc`` commands."""
        c = criterion or self.criterion
        return self.lambda_cr if c == "coalescence" else self.lambda_cr_damped

    def frequency(self, criterion: str | None = None) -> float:
        """``omega / omega0`` at :meth:`boundary` (``omega_cr`` or ``omega_cr_damped``)."""
        c = criterion or self.criterion
        return self.omega_cr if c == "coalescence" else self.omega_cr_damped


