r"""The cached flutter boundary ``lambda_cr(T)`` of a panel on a temperature grid.

The environment reports the frequency-domain boundary at the panel's current
temperature (``info["lambda_cr"]``) and the flutter margin ``lambda_cr(T) / lambda``.
Computing it costs an FE static solve and eigen solves per ``lambda`` (seconds per
temperature at 8 x 8), so it is tabulated once per configuration and cached on disk.

Source of the numbers
---------------------
:func:`solver.flutter.boundary_over_temperature` on :func:`solver.model.build_model`
of the configuration (formulation sec. 6), by default with the **damped** criterion
``Im(kbar)^2 > g_a^2 Re(kbar)`` (the robust one for anything automatic, and what a time
integration sees). The coalescence boundary is stored too. Where a temperature's status
is not flutter the table holds NaN (``divergence``, ``static_not_converged``,
``no_flutter_below_lam_max``) or 0 (``unstable_at_zero``: unstable for every ``lambda``);
the status strings are kept.

Interpolation
-------------
Linear in ``dT = T - T_ref`` between grid points; NaN outside the grid or next to a NaN
entry (never extrapolated). With the default 2.5 C spacing on the SMAHC plate (second
difference of ``lambda_cr`` about 1 per C^2 below ``dT = 20 C``) the interpolation error
is about ``h^2 f'' / 8 ~ 1`` in ``lambda`` (0.1 %).

Cache
-----
One JSON file per key ``sha256(config_hash, grid bits, criterion, options, format)``
in ``$SMAHC_CACHE_DIR`` (or ``~/.cache/smahc/flutter``), named
``flutter-table-<key>.json``, written atomically (:func:`solver.io.write_atomic`). The
file also records :func:`solver.rom.cache.fe_code_fingerprint` (the FE source files and
material data). On load the format, key, code fingerprint, lengths, statuses, values and a
sha256 checksum of the content are validated; a stale (other FE code) or corrupt file
warns (:class:`FlutterTableWarning`) and is rebuilt.
Tables are also memoised in the process.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solver.errors import SmahcInputError

__all__ = [
    "FORMAT_VERSION",
    "FLUTTER_STATUSES",
    "FlutterTable",
    "FlutterTableWarning",
    "RecoveryFlutterTable",
    "compute_flutter_table",
    "default_table_grid",
    "flutter_table",
    "recovery_flutter_table",
    "rom_flutter_boundary",
    "table_cache_dir",
    "table_key",
]

FORMAT_VERSION = 1
#: Statuses whose boundary is a flutter boundary.
FLUTTER_STATUSES = ("flutter", "flutter_postbuckled")

_MEMO: dict = {}


class FlutterTableWarning(UserWarning):
    """A cached table file was rejected and the table recomputed."""


# ----------------------------------------------------------------------------- the table
@dataclass(frozen=True, eq=False)
class FlutterTable:
    """``lambda_cr(T)`` on a grid of temperature rises (arrays read-only).

    Attributes
    ----------
    config_hash : str
        :func:`solver.config.config_hash` of the panel.
    config_name : str
        Label only.
    criterion : str
        ``"damped"`` or ``"coalescence"``: which boundary :attr:`lambda_cr` holds.
    T_ref : float
        Reference temperature (deg C); ``T = T_ref + dT``.
    dT : ndarray, shape (n,)
        Temperature rises (deg C), strictly increasing.
    lambda_cr : ndarray, shape (n,)
        Boundary of ``criterion``: the value for flutter statuses, 0 for
        ``unstable_at_zero``, NaN otherwise.
    lambda_cr_damped, lambda_cr_coalescence, lambda_div : ndarray, shape (n,)
        Both boundaries and the divergence boundary as computed (NaN when not found).
    omega_cr : ndarray, shape (n,)
        Nondimensional frequency ``omega / omega0`` of the unstable root at the damped
        boundary (NaN when not found).
    status : tuple of str
        Status per temperature (:class:`solver.flutter.FlutterResult`).
    options : dict
        ``tol``, ``lam_step``, ``lam_max``, ``n_modes`` of the boundary search.
    key : str
        Cache key.
    """

    config_hash: str
    config_name: str
    criterion: str
    T_ref: float
    dT: np.ndarray
    lambda_cr: np.ndarray
    lambda_cr_damped: np.ndarray
    lambda_cr_coalescence: np.ndarray
    lambda_div: np.ndarray
    omega_cr: np.ndarray
    status: tuple
    options: dict = field(default_factory=dict)
    key: str = ""

    def __post_init__(self):
        names = ("dT", "lambda_cr", "lambda_cr_damped", "lambda_cr_coalescence", "lambda_div",
                 "omega_cr")
        n = None
        for name in names:
            arr = np.array(getattr(self, name), dtype=np.float64).ravel()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise ValueError(f"FlutterTable.{name}: expected {n} values, got {arr.size}")
        if n < 1:
            raise ValueError("FlutterTable.dT: needs at least one temperature")
        if not np.all(np.isfinite(self.dT)) or np.any(np.diff(self.dT) <= 0):
            raise ValueError("FlutterTable.dT: must be finite and strictly increasing")
        object.__setattr__(self, "status", tuple(str(s) for s in self.status))
        if len(self.status) != n:
            raise ValueError(f"FlutterTable.status: expected {n} entries, got {len(self.status)}")
        object.__setattr__(self, "T_ref", float(self.T_ref))
        object.__setattr__(self, "options", dict(self.options))

    # ---- evaluation ----------------------------------------------------------------
    @property
    def T(self) -> np.ndarray:
        """Absolute temperatures of the grid (deg C), shape (n,)."""
        return self.T_ref + self.dT

    def at_dT(self, dT):
        """``lambda_cr`` at temperature rises ``dT`` (deg C), linear, NaN off the grid.

        Parameters
        ----------
        dT : float or array_like

        Returns
        -------
        float or ndarray
            NaN outside ``[dT[0], dT[-1]]`` and on intervals with a NaN end.
        """
        x = np.asarray(dT, dtype=float)
        out = _interp(self.dT, self.lambda_cr, x.ravel()).reshape(x.shape)
        return float(out) if out.ndim == 0 else out

    def __call__(self, T):
        """``lambda_cr`` at absolute temperatures ``T`` (deg C); see :meth:`at_dT`."""
        return self.at_dT(np.asarray(T, dtype=float) - self.T_ref)

    def best_temperature(self) -> tuple[float, float]:
        """``(T, lambda_cr)`` of the largest finite grid value (deg C).

        Raises
        ------
        ValueError
            No finite value in the table.
        """
        vals = np.where(np.isfinite(self.lambda_cr), self.lambda_cr, -np.inf)
        k = int(np.argmax(vals))
        if not np.isfinite(vals[k]):
            raise ValueError("FlutterTable: no finite lambda_cr in the table")
        return float(self.T[k]), float(self.lambda_cr[k])

    def to_dict(self) -> dict:
        """JSON-able content (NaN as None), without the checksum."""
        def lst(a):
            return [None if not math.isfinite(x) else float(x) for x in a]

        return {
            "format": FORMAT_VERSION, "key": self.key, "config_hash": self.config_hash,
            "config_name": self.config_name, "criterion": self.criterion, "T_ref": self.T_ref,
            "options": self.options, "dT": [float(x) for x in self.dT],
            "lambda_cr": lst(self.lambda_cr), "lambda_cr_damped": lst(self.lambda_cr_damped),
            "lambda_cr_coalescence": lst(self.lambda_cr_coalescence),
            "lambda_div": lst(self.lambda_div), "omega_cr": lst(self.omega_cr),
            "status": list(self.status),
        }


def _interp(xg: np.ndarray, yg: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``yg(xg)`` at ``x``; NaN outside or next to NaN."""
    out = np.full(x.shape, np.nan)
    if xg.size == 1:
        out[x == xg[0]] = yg[0]
        return out
    inside = (x >= xg[0]) & (x <= xg[-1])
    i = np.clip(np.searchsorted(xg, x[inside], side="right") - 1, 0, xg.size - 2)
    t = (x[inside] - xg[i]) / (xg[i + 1] - xg[i])
    y0, y1 = yg[i], yg[i + 1]
    val = np.where(t == 0.0, y0, np.where(t == 1.0, y1, (1.0 - t) * y0 + t * y1))
    out[inside] = val
    return out


# ----------------------------------------------------------------------------- grid & key
def default_table_grid(T_lo: float, T_hi: float, T_ref: float = 21.0, step: float = 2.5
                       ) -> np.ndarray:
    """Temperature rises covering ``[T_lo, T_hi]`` (deg C) every ``step``, on multiples of it.

    Returns
    -------
    ndarray
        ``dT`` from ``step * floor((T_lo - T_ref) / step)`` to ``step * ceil((T_hi - T_ref)
        / step)`` (deg C), at least two points.
    """
    for name, v in (("T_lo", T_lo), ("T_hi", T_hi), ("T_ref", T_ref), ("step", step)):
        if not math.isfinite(float(v)):
            raise SmahcInputError(name, f"must be finite (got {v})")
    if not step > 0:
        raise SmahcInputError("step", f"must be > 0 (got {step})")
    if T_hi < T_lo:
        raise SmahcInputError("T_hi", f"must be >= T_lo (got {T_hi:g} < {T_lo:g})")
    lo = step * math.floor((T_lo - T_ref) / step + 1e-9)
    hi = step * math.ceil((T_hi - T_ref) / step - 1e-9)
    if hi <= lo:
        hi = lo + step
    n = int(round((hi - lo) / step))
    return np.round(lo + step * np.arange(n + 1), 9)


def table_key(config_hash: str, dT, criterion: str, options: dict) -> str:
    """sha256 (hex) of what a table depends on (grid keyed by its exact float bits)."""
    grid = np.ascontiguousarray(np.asarray(dT, dtype=np.float64))
    payload = json.dumps({"format": FORMAT_VERSION, "config_hash": config_hash,
                          "grid": [float(x).hex() for x in grid], "criterion": criterion,
                          "options": options}, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()


def table_cache_dir(directory=None) -> Path:
    """``directory``, else ``$SMAHC_CACHE_DIR``, else ``~/.cache/smahc/flutter``."""
    if directory is not None:
        return Path(directory)
    env = os.environ.get("SMAHC_CACHE_DIR")
    if env:
        return Path(env)
    return Path.home() / ".cache" / "smahc" / "flutter"


def _checksum(d: dict) -> str:
    return hashlib.sha256(json.dumps(d, sort_keys=True, allow_nan=False).encode()).hexdigest()


def _options(tol, lam_step, lam_max, n_modes) -> dict:
    return {"tol": float(tol), "lam_step": float(lam_step), "lam_max": float(lam_max),
            "n_modes": int(n_modes)}


# ----------------------------------------------------------------------------- compute
def _values(results, criterion: str) -> np.ndarray:
    out = np.full(len(results), np.nan)
    for i, r in enumerate(results):
        if r.status in FLUTTER_STATUSES:
            out[i] = r.boundary(criterion)
        elif r.status == "unstable_at_zero":
            out[i] = 0.0
    return out


def compute_flutter_table(config, dT, *, criterion: str = "damped", tol: float = 0.5,
                          lam_step: float = 50.0, lam_max: float = 3000.0, n_modes: int = 6,
                          progress=None) -> FlutterTable:
    """Compute a :class:`FlutterTable` (no cache) with the FE flutter solver.

    Parameters
    ----------
    config : PanelConfig or str or Mapping
        Anything :func:`solver.config.load_config` accepts.
    dT : array_like, shape (n,)
        Temperature rises (deg C), strictly increasing (continuation runs along it).
    criterion : {"damped", "coalescence"}
    tol, lam_step, lam_max, n_modes
        Passed to :func:`solver.flutter.flutter_boundary`.
    progress : callable, optional
        Called with the number of temperatures done.

    Returns
    -------
    FlutterTable
    """
    from solver.config import config_hash, load_config
    from solver.flutter import boundary_over_temperature
    from solver.model import build_model

    if criterion not in ("damped", "coalescence"):
        raise SmahcInputError("criterion", f"must be 'damped' or 'coalescence' (got {criterion!r})")
    cfg = load_config(config)
    grid = _check_grid(dT)
    opts = _options(tol, lam_step, lam_max, n_modes)
    model = build_model(cfg)
    res = boundary_over_temperature(model, grid, criterion=criterion, progress=progress,
                                    tol=opts["tol"], lam_step=opts["lam_step"],
                                    lam_max=opts["lam_max"], n_modes=opts["n_modes"])
    ch = config_hash(cfg)
    return FlutterTable(
        config_hash=ch, config_name=str(getattr(cfg, "name", "")), criterion=criterion,
        T_ref=float(cfg.T_ref), dT=grid, lambda_cr=_values(res, criterion),
        lambda_cr_damped=[r.lambda_cr_damped for r in res],
        lambda_cr_coalescence=[r.lambda_cr for r in res],
        lambda_div=[r.lambda_div for r in res], omega_cr=[r.omega_cr_damped for r in res],
        status=[r.status for r in res], options=opts, key=table_key(ch, grid, criterion, opts))


def _check_grid(dT) -> np.ndarray:
    try:
        g = np.array(dT, dtype=float).ravel()
    except (TypeError, ValueError):
        raise SmahcInputError("dT", "must be an array of numbers") from None
    if g.size < 1 or not np.all(np.isfinite(g)):
        raise SmahcInputError("dT", "must be a non-empty array of finite numbers")
    if np.any(np.diff(g) <= 0):
        raise SmahcInputError("dT", "must be strictly increasing")
    return g


# ----------------------------------------------------------------------------- cache
def _load(path: Path, key: str) -> FlutterTable:
    """Read and validate a cache file (ValueError saying which check failed)."""
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"unreadable ({exc})") from None
    if not isinstance(d, dict):
        raise ValueError("not a JSON object")
    checksum = d.pop("checksum", None)
    if d.get("format") != FORMAT_VERSION:
        raise ValueError(f"format {d.get('format')!r} != {FORMAT_VERSION}")
    if d.get("key") != key:
        raise ValueError("key mismatch")
    if checksum != _checksum(d):
        raise ValueError("checksum mismatch (corrupt or edited)")
    from solver.rom.cache import fe_code_fingerprint

    if d.get("fe_code") != fe_code_fingerprint():
        raise ValueError("built by other FE code (stale)")
    n = len(d["dT"])
    for name in ("lambda_cr", "lambda_cr_damped", "lambda_cr_coalescence", "lambda_div",
                 "omega_cr", "status"):
        if len(d[name]) != n:
            raise ValueError(f"{name}: {len(d[name])} entries for {n} temperatures")

    def arr(name):
        vals = [np.nan if v is None else float(v) for v in d[name]]
        return np.array(vals)

    return FlutterTable(
        config_hash=d["config_hash"], config_name=d["config_name"], criterion=d["criterion"],
        T_ref=d["T_ref"], dT=arr("dT"), lambda_cr=arr("lambda_cr"),
        lambda_cr_damped=arr("lambda_cr_damped"),
        lambda_cr_coalescence=arr("lambda_cr_coalescence"), lambda_div=arr("lambda_div"),
        omega_cr=arr("omega_cr"), status=d["status"], options=d["options"], key=d["key"])


def _save(path: Path, table: FlutterTable) -> None:
    from solver.io import write_atomic
    from solver.rom.cache import fe_code_fingerprint

    d = table.to_dict()
    d["fe_code"] = fe_code_fingerprint()
    d["checksum"] = _checksum(d)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(d, sort_keys=True, indent=1, allow_nan=False))


def flutter_table(config, dT=None, *, criterion: str = "damped", tol: float = 0.5,
                  lam_step: float = 50.0, lam_max: float = 3000.0, n_modes: int = 6,
                  cache=True, progress=None) -> FlutterTable:
    """The :class:`FlutterTable` of a configuration, from the memo or disk cache when valid.

    Parameters
    ----------
    config : PanelConfig or str or Mapping
    dT : array_like, optional
        Temperature rises (deg C); default :func:`default_table_grid` over 21-60 C.
    criterion, tol, lam_step, lam_max, n_modes
        See :func:`compute_flutter_table`.
    cache : bool or str or Path
        True: :func:`table_cache_dir`; a directory; False: compute, no disk I/O.
    progress : callable, optional

    Returns
    -------
    FlutterTable
    """
    from solver.config import config_hash, load_config

    cfg = load_config(config)
    grid = default_table_grid(21.0, 60.0, float(cfg.T_ref)) if dT is None else _check_grid(dT)
    opts = _options(tol, lam_step, lam_max, n_modes)
    key = table_key(config_hash(cfg), grid, criterion, opts)
    if key in _MEMO:
        return _MEMO[key]
    path = None
    if cache is not False and cache is not None:
        path = table_cache_dir(None if cache is True else cache) / f"flutter-table-{key}.json"
        if path.exists():
            try:
                table = _load(path, key)
            except (ValueError, KeyError, TypeError) as exc:
                warnings.warn(f"flutter table cache {path} rejected ({exc}); recomputing",
                              FlutterTableWarning, stacklevel=2)
            else:
                _MEMO[key] = table
                return table
    table = compute_flutter_table(cfg, grid, criterion=criterion, progress=progress, **opts)
    if path is not None:
        try:
            _save(path, table)
        except OSError as exc:  # read-only cache: keep going, say so
            warnings.warn(f"could not write the flutter table cache {path} ({exc})",
                          FlutterTableWarning, stacklevel=2)
    _MEMO[key] = table
    return table


# --------------------------------------------------- lambda_cr(T, sigma_r): SMA state (issue 34)
@dataclass(frozen=True, eq=False)
class RecoveryFlutterTable:
    """``lambda_cr(T, sigma_r)``: one :class:`FlutterTable` per recovery-stress state.

    Column ``j`` is the table of the configuration with ``sma.sigma_r = sigma_r[j]`` (the
    fibres holding that stress at every temperature above ``A_s``), so each column is
    cached and checksummed like any table. Bilinear: linear in ``dT`` within a column
    (:meth:`FlutterTable.at_dT`), linear in ``sigma_r`` between columns; NaN outside either
    grid or next to a NaN entry.

    Attributes
    ----------
    sigma_r : ndarray, shape (m,)
        Recovery-stress states (Pa), strictly increasing.
    tables : tuple of FlutterTable, length m
        The columns, on one common ``dT`` grid.
    key : str
        sha256 of the columns' cache keys.
    """

    sigma_r: np.ndarray
    tables: tuple
    key: str = ""

    def __post_init__(self):
        s = np.array(self.sigma_r, dtype=np.float64).ravel()
        s.setflags(write=False)
        object.__setattr__(self, "sigma_r", s)
        object.__setattr__(self, "tables", tuple(self.tables))
        if s.size < 1 or s.size != len(self.tables):
            raise ValueError("RecoveryFlutterTable: one table per sigma_r value")
        if not np.all(np.isfinite(s)) or np.any(np.diff(s) <= 0):
            raise ValueError("RecoveryFlutterTable.sigma_r: finite and strictly increasing")
        if any(not np.array_equal(t.dT, self.tables[0].dT) for t in self.tables):
            raise ValueError("RecoveryFlutterTable: the columns need one dT grid")

    @property
    def dT(self) -> np.ndarray:
        """Temperature rises of the grid (deg C), shape (n,)."""
        return self.tables[0].dT

    @property
    def lambda_cr(self) -> np.ndarray:
        """Grid values, shape (m, n): ``lambda_cr[j, i]`` at ``sigma_r[j]``, ``dT[i]``."""
        return np.stack([t.lambda_cr for t in self.tables])

    def at(self, dT, sigma_r):
        """``lambda_cr`` at temperature rise `dT` (deg C) and recovery stress `sigma_r` (Pa).

        Parameters
        ----------
        dT, sigma_r : float or array_like
            Broadcast together.

        Returns
        -------
        float or ndarray
            NaN outside the grids and where a corner of the cell is NaN.
        """
        x, s = np.broadcast_arrays(np.asarray(dT, dtype=float), np.asarray(sigma_r, dtype=float))
        cols = np.stack([np.asarray(t.at_dT(x.ravel()), dtype=float).reshape(-1)
                         for t in self.tables])  # (m, k)
        out = np.full(x.size, np.nan)
        sg = self.sigma_r
        for k, sk in enumerate(s.ravel()):
            if not (sg[0] <= sk <= sg[-1]):
                continue
            if sg.size == 1:
                out[k] = cols[0, k]
                continue
            j = min(int(np.searchsorted(sg, sk, side="right")) - 1, sg.size - 2)
            w = (sk - sg[j]) / (sg[j + 1] - sg[j])
            out[k] = cols[j, k] if w == 0.0 else (1.0 - w) * cols[j, k] + w * cols[j + 1, k]
        out = out.reshape(x.shape)
        return float(out) if out.ndim == 0 else out


def recovery_flutter_table(config, sigma_r, dT=None, **kwargs) -> RecoveryFlutterTable:
    """The :class:`RecoveryFlutterTable` of an SMA configuration (columns cached on disk).

    Parameters
    ----------
    config : PanelConfig or str or Mapping
        Must have an ``[sma]`` section.
    sigma_r : array_like, shape (m,)
        Recovery-stress states (Pa), strictly increasing, non-negative.
    dT : array_like, optional
        Temperature rises (deg C); :func:`flutter_table`'s default grid otherwise.
    **kwargs
        ``criterion``, ``tol``, ``lam_step``, ``lam_max``, ``n_modes``, ``cache``,
        ``progress`` of :func:`flutter_table`, for every column.

    Returns
    -------
    RecoveryFlutterTable

    Raises
    ------
    SmahcInputError
        No SMA fibres, or a bad ``sigma_r`` grid.
    """
    from solver.config import load_config, with_overrides

    cfg = load_config(config)
    if cfg.sma is None:
        raise SmahcInputError("sigma_r", "the configuration has no SMA fibres ([sma] section)")
    s = np.asarray(sigma_r, dtype=float).ravel()
    if s.size < 1 or not np.all(np.isfinite(s)) or np.any(s < 0) or np.any(np.diff(s) <= 0):
        raise SmahcInputError("sigma_r", "must be finite, non-negative and strictly increasing")
    tables = tuple(flutter_table(with_overrides(cfg, {"sma.sigma_r": float(v)}), dT, **kwargs)
                   for v in s)
    key = hashlib.sha256("|".join(t.key for t in tables).encode()).hexdigest()
    return RecoveryFlutterTable(sigma_r=s, tables=tables, key=key)


# ----------------------------------------------------------------------------- ROM check
def rom_flutter_boundary(rom, dT: float, *, q_s=None, lam_max: float = 3000.0,
                         lam_step: float = 10.0, tol: float = 0.05) -> float:
    r"""Damped flutter boundary of the reduced-order model linearised about ``q_s``.

    Eigenvalues ``kbar`` of ``Mq^-1 (dr/dq(q_s; dT) + lam Aq)``; unstable when some
    ``Im(kbar)^2 > g_a^2 Re(kbar)`` (``g_a^2 = lam mu/M``) or ``Re(kbar) < 0``
    (formulation sec. 6, in modal coordinates). ``q_s`` fixed (default 0: the flat
    panel below buckling, whose static state is 0 at every ``lambda``).

    Parameters
    ----------
    rom : ReducedModel
    dT : float
        Temperature rise (deg C).
    q_s : ndarray (N,), optional
    lam_max, lam_step, tol : float
        Bracketing grid and bisection tolerance in ``lambda``.

    Returns
    -------
    float
        The boundary; NaN when none is found below ``lam_max``.
    """
    n = rom.N
    q = np.zeros(n) if q_s is None else np.asarray(q_s, dtype=float)
    J = rom.tangent(q, float(dT))
    Minv = np.linalg.inv(rom.Mq)

    def unstable(lam):
        k = np.linalg.eigvals(Minv @ (J + lam * rom.Aq))
        return bool(np.any(k.imag**2 > lam * rom.mu_over_M * k.real) or np.any(k.real < 0))

    if unstable(0.0):
        return 0.0
    lo = 0.0
    lam = lam_step
    while lam <= lam_max:
        if unstable(lam):
            hi = lam
            while hi - lo > tol:
                mid = 0.5 * (lo + hi)
                if unstable(mid):
                    hi = mid
                else:
                    lo = mid
            return 0.5 * (lo + hi)
        lo = lam
        lam += lam_step
    return float("nan")


# ----------------------------------------------------------------------------- ROM certificate
#: Stated tolerance of the environment's ROM check (relative boundary difference).
ENV_ROM_TOLERANCE = 0.02


class RomCertificateError(SmahcInputError):
    """The environment's ROM fails its certificate against the flutter table."""


def table_certificate(rom, table, *, tolerance: float = ENV_ROM_TOLERANCE) -> dict:
    """The ROM's linear damped boundary against the FE table at every table temperature.

    At each ``dT`` of ``table`` (inside the ROM's grid) where the FE boundary is finite,
    :func:`solver.rom.certificate.rom_linear_boundary` (whole basis, damped criterion,
    ROM static state continued in ``lambda``) is compared with ``table.lambda_cr``; a ROM
    instability below the FE boundary shows as a negative difference.

    Returns
    -------
    dict
        ``tolerance``, ``passed``, ``worst_rel_diff``, ``at_dT`` and ``entries``
        (``dT, lambda_fe, lambda_rom, rel_diff, pair``).
    """
    from solver.rom.certificate import rom_linear_boundary

    entries = []
    g = rom.dT_grid
    for dT, lf in zip(table.dT, table.lambda_cr, strict=True):
        if not (np.isfinite(lf) and lf > 0 and g[0] <= dT <= g[-1]):
            continue
        rb = rom_linear_boundary(rom, float(dT), "damped", lam_max=1.25 * float(lf),
                                 lam_step=25.0, tol=0.05)
        lr = rb.lambda_cr
        rel = (lr - lf) / lf if np.isfinite(lr) else None
        entries.append({"dT": float(dT), "lambda_fe": float(lf),
                        "lambda_rom": float(lr) if np.isfinite(lr) else None,
                        "rel_diff": None if rel is None else float(rel),
                        "pair": None if rb.pair is None else list(rb.pair)})
    worst = max(entries, key=lambda e: math.inf if e["rel_diff"] is None else abs(e["rel_diff"]),
                default=None)
    w = None if worst is None else worst["rel_diff"]
    passed = worst is None or (w is not None and abs(w) <= tolerance)
    return {"tolerance": float(tolerance), "passed": bool(passed), "worst_rel_diff": w,
            "at_dT": None if worst is None else worst["dT"], "entries": entries}


def _num_or_none(v) -> bool:
    return v is None or (isinstance(v, int | float) and not isinstance(v, bool)
                         and math.isfinite(v))


def cached_table_certificate(rom, table, *, tolerance: float = ENV_ROM_TOLERANCE,
                             cache=True) -> dict:
    """:func:`table_certificate`, kept as ``rom-certificate-<key>.json`` in the table
    cache directory (``cache``: True the default one, a path, False none); a damaged or
    foreign file is recomputed. The key covers the ROM's key, the tolerance, the table
    and the code that computes the certificate (the FE/ROM sources'
    :func:`~solver.rom.cache.fe_code_fingerprint` and this module), so a certificate never
    outlives that code. It costs seconds to minutes to compute."""
    from solver.io import write_atomic
    from solver.rom.cache import fe_code_fingerprint

    h = hashlib.sha256()
    h.update(f"{rom.key}|{tolerance!r}|v1".encode())
    # the code that computes the certificate: the FE/ROM sources and this module
    h.update(fe_code_fingerprint().encode())
    h.update(Path(__file__).read_bytes())
    h.update(np.ascontiguousarray(table.dT, "<f8").tobytes())
    h.update(np.ascontiguousarray(table.lambda_cr, "<f8").tobytes())
    use_disk = bool(rom.key) and cache is not False and cache is not None
    path = None
    if use_disk:  # cache=False: no disk at all (table_cache_dir takes a directory or None)
        name = f"rom-certificate-{h.hexdigest()}.json"
        path = table_cache_dir(None if cache is True else cache) / name
    cert = None
    if use_disk and path.exists():
        try:
            cert = json.loads(path.read_text())
        except (OSError, ValueError, RecursionError):  # ValueError: JSON, UTF-8
            cert = None
        stored = cert.pop("checksum", None) if isinstance(cert, dict) else None
        if not (isinstance(cert, dict) and stored == _checksum(cert)
                and isinstance(cert.get("passed"), bool)
                and all(k in cert and _num_or_none(cert[k]) for k in ("worst_rel_diff",
                                                                      "at_dT"))):
            cert = None  # damaged, edited or foreign: recompute, never trust it
    if cert is None:
        from solver.io import to_jsonable

        cert = to_jsonable(table_certificate(rom, table, tolerance=tolerance))
        if use_disk:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                write_atomic(path, json.dumps({**cert, "checksum": _checksum(cert)}).encode())
            except OSError:
                pass
    return cert


def check_env_rom(rom, table, *, tolerance: float = ENV_ROM_TOLERANCE,
                  allow_uncertified: bool = False, cache=True, cert: dict | None = None) -> dict:
    """Refuse (raise :class:`RomCertificateError`) a ROM whose table certificate fails.

    With ``allow_uncertified`` the failure is reported on stderr instead. ``cert``: the
    certificate already computed (:func:`cached_table_certificate`, else computed here).
    """
    import sys

    if cert is None:
        cert = cached_table_certificate(rom, table, tolerance=tolerance, cache=cache)
    if not cert["passed"]:
        w = cert["worst_rel_diff"]
        fig = "no ROM boundary" if w is None else f"{100 * w:+.3g} %"
        msg = (f"the ROM's flutter boundary differs from the FE table by {fig} at dT = "
               f"{cert['at_dT']:g} C (N = {rom.N}, tolerance {100 * tolerance:g} %): enlarge "
               "n_modes / rom_flutter_shapes_dT, or pass allow_uncertified_rom=True")
        if not allow_uncertified:
            raise RomCertificateError("rom", msg)
        print(f"smahc env: warning: {msg}", file=sys.stderr)
    return cert
