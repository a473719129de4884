"""Material properties: host composite, Nitinol fibres, SMA hybrid lamina.

Pure functions of temperature; all values SI (Pa, kg/m^3, 1/degC), temperatures in degC.

Symbols (paper, Table 1 and Eq. 5; formulation.md sec. 2)
----------------------------------------------------------
============  ====================================================  =========
symbol        meaning                                               unit
============  ====================================================  =========
E1, E2        lamina Young moduli along / across the fibres          Pa
G12           in-plane shear modulus                                Pa
nu12          major Poisson ratio                                   -
rho           density                                               kg/m^3
alpha1/2      thermal expansion coefficients along / across fibres  1/degC
T_ref         reference temperature (21 degC in the paper)           degC
E_s(T)        Young modulus of trained Nitinol (paper Fig. 2)        Pa
sigma_r(T)    recovery stress of restrained Nitinol (paper Fig. 3)   Pa
G_s, nu_s     Nitinol shear modulus and Poisson ratio (Table 1)     Pa, -
rho_s         Nitinol density                                       kg/m^3
alpha_s       Nitinol expansion coefficient                         1/degC
V_s, V_m      SMA and host volume fractions, V_m = 1 - V_s          -
A_s           austenite start temperature                           degC
============  ====================================================  =========

Host composite
--------------
``graphite_epoxy`` is Table 1 of the paper with ``dT = T - 21 C``:
``E1 = 155 (1 - 6.35e-4 dT) GPa``, ``E2 = 8.07 (1 - 7.69e-4 dT) GPa``,
``G12 = 4.55 (1 - 1.09e-3 dT) GPa``, ``nu12 = 0.22``, ``rho = 1550 kg/m^3``,
``alpha1 = -0.07e-6 (1 - 0.69e-3 dT) /C``, ``alpha2 = 30.6e-6 (1 + 0.28e-4 dT) /C``.
User materials follow the same linear law ``X(T) = X (1 + X_tc (T - T_ref))``.

Nitinol tables: provenance
--------------------------
The built-in tables ``solver/data/nitinol_modulus.csv`` (``E_s(T)``, paper Fig. 2) and
``solver/data/nitinol_recovery_stress.csv`` (``sigma_r(T, prestrain)``, paper Fig. 3) are
**representative curves, not measured data**. The paper plots the curves of Turner's NASA
measurements (its Ref. 23) but prints no numbers. The tables follow the published shape of
such curves (recovery starts at ``A_s = 21 C``, rises steeply over about 40 C, then slowly;
the 5 % curve rises more slowly than the 3 % curve between 21 and 43 C and lies above it at
high temperature; the austenite modulus 66.6 GPa equals ``2 G_s (1 + nu_s)``). The magnitudes
of the 3 % curve were calibrated so that a force balance on the paper's clamped
``[0/-45/45/90]s``, ``V_s = 0.1`` panel gives the paper's two temperatures: SMA tension
balances the host's thermal force at ``dT ~ 103 C`` and the plate buckles at ``dT ~ 137 C``.
Results depending on these curves compare with the paper in trend and in those two
temperatures only. See ``solver/data/README.md``.

Tables are interpolated with :class:`scipy.interpolate.PchipInterpolator` (monotone, no
overshoot) in temperature, with flat extrapolation outside the table; recovery stress is
interpolated linearly between prestrain columns and a prestrain outside the columns is
refused. Tables are read once (cached) from the package data via :mod:`importlib.resources`.

SMA hybrid lamina (formulation sec. 2, rule of mixtures, Schapery)
------------------------------------------------------------------
``E1 = E_m1 V_m + E_s V_s``, ``E2 = E_m2 E_s / (E_m2 V_s + E_s V_m)``,
``G12 = G_m12 G_s / (G_m12 V_s + G_s V_m)``, ``nu12 = nu_m V_m + nu_s V_s``,
``rho = rho_m V_m + rho_s V_s``,
``alpha1 = (E_m1 alpha_m1 V_m + E_s alpha_s V_s) / E1``,
``alpha2 = (1 + nu_m) alpha_m2 V_m + (1 + nu_s) alpha_s V_s - alpha1 nu12``.
"""

from __future__ import annotations

import csv
import functools
import hashlib
import io
import math
import re
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from solver.errors import ConfigError, SmahcInputError

__all__ = [
    "MaterialSpec",
    "PlyProperties",
    "NitinolConstants",
    "NITINOL",
    "ModulusTable",
    "RecoveryTable",
    "SMASpec",
    "GRAPHITE_EPOXY",
    "BUILTIN_MATERIALS",
    "ply_properties",
    "hybrid_ply_properties",
    "nitinol_modulus",
    "recovery_stress",
    "builtin_modulus_table",
    "builtin_recovery_table",
    "read_modulus_table",
    "read_recovery_table",
    "check_prestrain_covered",
]

#: Reference temperature of the paper's Table 1 (degC).
TABLE1_T_REF = 21.0


# --------------------------------------------------------------------------------------
# Data classes
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class MaterialSpec:
    """Orthotropic lamina material, values at ``T_ref`` plus linear temperature coefficients.

    ``X(T) = X * (1 + X_tc * (T - T_ref))`` for ``X`` in ``E1, E2, G12, alpha1, alpha2``;
    ``nu12`` and ``rho`` are constant.

    Attributes
    ----------
    name : str
        Material name.
    E1, E2 : float
        Young moduli along and across the fibres at ``T_ref`` (Pa).
    G12 : float
        In-plane shear modulus at ``T_ref`` (Pa).
    nu12 : float
        Major Poisson ratio (-).
    rho : float
        Density (kg/m^3).
    alpha1, alpha2 : float
        Thermal expansion coefficients at ``T_ref`` (1/degC).
    E1_tc, E2_tc, G12_tc, alpha1_tc, alpha2_tc : float
        Relative linear temperature coefficients (1/degC).
    T_ref : float
        Temperature at which the values above hold (degC).
    """

    name: str
    E1: float
    E2: float
    G12: float
    nu12: float
    rho: float
    alpha1: float
    alpha2: float
    E1_tc: float = 0.0
    E2_tc: float = 0.0
    G12_tc: float = 0.0
    alpha1_tc: float = 0.0
    alpha2_tc: float = 0.0
    T_ref: float = TABLE1_T_REF

    def to_dict(self) -> dict:
        """Plain dict of the constants (without ``name``), as in a ``[materials.X]`` section."""
        d = asdict(self)
        d.pop("name")
        return d


@dataclass(frozen=True, slots=True)
class PlyProperties:
    """Lamina properties at a temperature (scalars, or arrays of the shape of ``T``).

    Attributes
    ----------
    E1, E2, G12 : float or ndarray
        Moduli (Pa).
    nu12 : float or ndarray
        Major Poisson ratio (-).
    rho : float or ndarray
        Density (kg/m^3).
    alpha1, alpha2 : float or ndarray
        Expansion coefficients along / across the fibres (1/degC).
    """

    E1: float | np.ndarray
    E2: float | np.ndarray
    G12: float | np.ndarray
    nu12: float | np.ndarray
    rho: float | np.ndarray
    alpha1: float | np.ndarray
    alpha2: float | np.ndarray


@dataclass(frozen=True, slots=True)
class NitinolConstants:
    """Temperature-independent Nitinol fibre constants (paper Table 1).

    Attributes
    ----------
    G : float
        Shear modulus ``G_s`` (Pa).
    rho : float
        Density ``rho_s`` (kg/m^3).
    nu : float
        Poisson ratio ``nu_s`` (-).
    alpha : float
        Expansion coefficient ``alpha_s`` (1/degC).
    """

    G: float = 25.6e9
    rho: float = 6450.0
    nu: float = 0.3
    alpha: float = 10.26e-6


#: Nitinol constants of the paper's Table 1.
NITINOL = NitinolConstants()


@dataclass(frozen=True, slots=True)
class ModulusTable:
    """Nitinol Young modulus table ``E_s(T)``.

    Attributes
    ----------
    T : tuple of float, shape (n,)
        Strictly increasing temperatures (degC), ``n >= 2``.
    E : tuple of float, shape (n,)
        Young modulus at ``T`` (Pa), positive.
    source : str
        ``"builtin"`` or the file path it was read from.
    """

    T: tuple[float, ...]
    E: tuple[float, ...]
    source: str = "builtin"

    def digest(self) -> str:
        """sha256 of the numbers (not of the source), for configuration hashes."""
        return _digest((self.T, self.E))


@dataclass(frozen=True, slots=True)
class RecoveryTable:
    """Nitinol recovery-stress table ``sigma_r(T, prestrain)``.

    Attributes
    ----------
    T : tuple of float, shape (n,)
        Strictly increasing temperatures (degC), ``n >= 2``.
    prestrains : tuple of float, shape (m,)
        Strictly increasing prestrains of the columns (-, e.g. 0.03 for 3 %), ``m >= 1``.
    stress : tuple of tuple of float, shape (m, n)
        Recovery stress for each prestrain column at ``T`` (Pa), non-negative.
    source : str
        ``"builtin"`` or the file path it was read from.
    """

    T: tuple[float, ...]
    prestrains: tuple[float, ...]
    stress: tuple[tuple[float, ...], ...]
    source: str = "builtin"

    def digest(self) -> str:
        """sha256 of the numbers (not of the source), for configuration hashes."""
        return _digest((self.T, self.prestrains, self.stress))


@dataclass(frozen=True, slots=True)
class SMASpec:
    """SMA fibre embedding of every ply (fibres along the ply's fibres).

    Attributes
    ----------
    volume_fraction : float
        ``V_s`` in ``[0, 1)``.
    prestrain : float
        Fibre prestrain (-), covered by ``recovery.prestrains``.
    A_s : float
        Austenite start temperature (degC).
    modulus : ModulusTable
        ``E_s(T)`` table (built-in unless a user table was given).
    recovery : RecoveryTable
        ``sigma_r(T, prestrain)`` table.
    modulus_table_path, recovery_table_path : str or None
        Absolute paths of user tables, ``None`` for the built-in ones.
    sigma_r : float or None
        Recovery-stress state (Pa): when set, the laminate uses this value instead of the
        table's ``sigma_r(T)`` at ``T >= A_s`` (the fibres' state after a temperature
        history, e.g. from :mod:`solver.sma` on cooling). ``None`` (default): the table.
    """

    volume_fraction: float
    prestrain: float
    A_s: float
    modulus: ModulusTable
    recovery: RecoveryTable
    modulus_table_path: str | None = None
    recovery_table_path: str | None = None
    sigma_r: float | None = None

    def to_dict(self) -> dict:
        """The ``[sma]`` section (table paths only when user tables were given)."""
        d: dict = {
            "volume_fraction": self.volume_fraction,
            "prestrain": self.prestrain,
            "A_s": self.A_s,
        }
        if self.modulus_table_path is not None:
            d["modulus_table"] = self.modulus_table_path
        if self.recovery_table_path is not None:
            d["recovery_table"] = self.recovery_table_path
        if self.sigma_r is not None:
            d["sigma_r"] = self.sigma_r
        return d


def _digest(obj) -> str:
    return hashlib.sha256(repr(obj).encode()).hexdigest()


# --------------------------------------------------------------------------------------
# Host composite
# --------------------------------------------------------------------------------------
#: Graphite-epoxy of the paper's Table 1.
GRAPHITE_EPOXY = MaterialSpec(
    name="graphite_epoxy",
    E1=155e9,
    E2=8.07e9,
    G12=4.55e9,
    nu12=0.22,
    rho=1550.0,
    alpha1=-0.07e-6,
    alpha2=30.6e-6,
    E1_tc=-6.35e-4,
    E2_tc=-7.69e-4,
    G12_tc=-1.09e-3,
    alpha1_tc=-0.69e-3,
    alpha2_tc=0.28e-4,
    T_ref=TABLE1_T_REF,
)

#: Built-in materials by name.
BUILTIN_MATERIALS: dict[str, MaterialSpec] = {"graphite_epoxy": GRAPHITE_EPOXY}


def _out(x: np.ndarray, scalar: bool):
    return float(x) if scalar else x


def ply_properties(material: MaterialSpec, T) -> PlyProperties:
    """Lamina properties of `material` at temperature `T`.

    Parameters
    ----------
    material : MaterialSpec
        Host material.
    T : float or array_like
        Temperature (degC), any shape.

    Returns
    -------
    PlyProperties
        Floats for scalar `T`, arrays of the shape of `T` otherwise.

    Raises
    ------
    SmahcInputError
        If `T` is not finite, or a modulus becomes non-positive (or the lamina loses
        positive definiteness, ``nu12^2 E2 / E1 >= 1``) at `T`: the linear law was
        extrapolated too far.
    """
    Ta = np.asarray(T, dtype=float)
    scalar = Ta.ndim == 0
    if not np.all(np.isfinite(Ta)):
        raise SmahcInputError("T", f"must be finite (got {T!r})")
    dT = Ta - material.T_ref
    E1 = material.E1 * (1.0 + material.E1_tc * dT)
    E2 = material.E2 * (1.0 + material.E2_tc * dT)
    G12 = material.G12 * (1.0 + material.G12_tc * dT)
    a1 = material.alpha1 * (1.0 + material.alpha1_tc * dT)
    a2 = material.alpha2 * (1.0 + material.alpha2_tc * dT)
    for label, val in (("E1", E1), ("E2", E2), ("G12", G12)):
        if np.any(val <= 0.0):
            bad = float(np.ravel(Ta)[np.argmin(np.ravel(val))])
            raise SmahcInputError(
                "T",
                f"material '{material.name}': {label} is not positive at T = {bad:g} C "
                f"(linear temperature law extrapolated too far)",
            )
    if np.any(material.nu12**2 * E2 / E1 >= 1.0):
        raise SmahcInputError(
            "T", f"material '{material.name}': nu12^2 E2/E1 >= 1 (lamina not positive definite)"
        )
    nu = np.full_like(Ta, material.nu12)
    rho = np.full_like(Ta, material.rho)
    return PlyProperties(
        E1=_out(E1, scalar),
        E2=_out(E2, scalar),
        G12=_out(G12, scalar),
        nu12=_out(nu, scalar),
        rho=_out(rho, scalar),
        alpha1=_out(a1, scalar),
        alpha2=_out(a2, scalar),
    )


# --------------------------------------------------------------------------------------
# Nitinol tables
# --------------------------------------------------------------------------------------
_RECOVERY_COL = re.compile(r"^prestrain_(\d+(?:\.\d+)?)pct_MPa$")


def _read_rows(text: str, key: str, source: str) -> tuple[list[str], list[list[float]]]:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ConfigError(key, f"table '{source}' is empty")
    reader = csv.reader(io.StringIO("\n".join(lines)))
    header = [h.strip() for h in next(reader)]
    rows: list[list[float]] = []
    for lineno, row in enumerate(reader, start=2):
        if len(row) != len(header):
            raise ConfigError(
                key,
                f"table '{source}' data row {lineno - 1} has {len(row)} columns, "
                f"header has {len(header)}",
            )
        try:
            vals = [float(c) for c in row]
        except ValueError:
            raise ConfigError(
                key, f"table '{source}' data row {lineno - 1} is not numeric: {row!r}"
            ) from None
        if not all(math.isfinite(v) for v in vals):
            raise ConfigError(key, f"table '{source}' data row {lineno - 1} has NaN or inf")
        rows.append(vals)
    if len(rows) < 2:
        raise ConfigError(key, f"table '{source}' needs at least 2 data rows (got {len(rows)})")
    T = [r[0] for r in rows]
    if any(t1 <= t0 for t0, t1 in zip(T, T[1:], strict=False)):
        raise ConfigError(key, f"table '{source}': column T_C must be strictly increasing")
    return header, rows


def _parse_modulus(text: str, key: str, source: str) -> ModulusTable:
    header, rows = _read_rows(text, key, source)
    if header != ["T_C", "E_GPa"]:
        raise ConfigError(key, f"table '{source}' must have columns T_C,E_GPa (got {header})")
    E = [r[1] * 1e9 for r in rows]
    if any(e <= 0.0 for e in E):
        raise ConfigError(key, f"table '{source}': E_GPa must be positive")
    return ModulusTable(T=tuple(r[0] for r in rows), E=tuple(E), source=source)


def _parse_recovery(text: str, key: str, source: str) -> RecoveryTable:
    header, rows = _read_rows(text, key, source)
    if header[0] != "T_C" or len(header) < 2:
        raise ConfigError(
            key,
            f"table '{source}' must have columns T_C,prestrain_<N>pct_MPa,... (got {header})",
        )
    prestrains = []
    for name in header[1:]:
        m = _RECOVERY_COL.match(name)
        if m is None:
            raise ConfigError(
                key, f"table '{source}': column '{name}' is not named prestrain_<N>pct_MPa"
            )
        prestrains.append(float(m.group(1)) / 100.0)
    order = np.argsort(prestrains)
    if len(set(prestrains)) != len(prestrains):
        raise ConfigError(key, f"table '{source}': duplicate prestrain columns")
    cols = [tuple(r[j + 1] * 1e6 for r in rows) for j in order]
    if any(s < 0.0 for c in cols for s in c):
        raise ConfigError(key, f"table '{source}': recovery stress must be non-negative")
    return RecoveryTable(
        T=tuple(r[0] for r in rows),
        prestrains=tuple(prestrains[j] for j in order),
        stress=tuple(cols),
        source=source,
    )


def _read_text(path: str | Path, key: str) -> tuple[str, str]:
    from solver.limits import MAX_CONFIG_BYTES

    p = Path(path).expanduser()
    try:
        if p.stat().st_size > MAX_CONFIG_BYTES:
            raise ConfigError(key, f"table '{path}' is larger than the limit of "
                              f"{MAX_CONFIG_BYTES} bytes (a table is a few kB)")
        return p.read_text(encoding="utf-8"), str(p.resolve())
    except FileNotFoundError:
        raise ConfigError(key, f"no such file '{path}'") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise ConfigError(key, f"cannot read '{path}': {exc}") from None


@functools.lru_cache(maxsize=64)
def _read_modulus_cached(path: str, mtime_ns: int, key: str) -> ModulusTable:
    text, src = _read_text(path, key)
    return _parse_modulus(text, key, src)


@functools.lru_cache(maxsize=64)
def _read_recovery_cached(path: str, mtime_ns: int, key: str) -> RecoveryTable:
    text, src = _read_text(path, key)
    return _parse_recovery(text, key, src)


def _mtime(path: str | Path, key: str) -> tuple[str, int]:
    p = Path(path).expanduser()
    try:
        st = p.stat()
    except FileNotFoundError:
        raise ConfigError(key, f"no such file '{path}'") from None
    if not p.is_file():
        raise ConfigError(key, f"'{path}' is not a file")
    return str(p.resolve()), st.st_mtime_ns


def read_modulus_table(path: str | Path, key: str = "sma.modulus_table") -> ModulusTable:
    """Read a user ``E_s(T)`` table (CSV with columns ``T_C,E_GPa``; ``#`` lines skipped).

    Parameters
    ----------
    path : str or Path
        CSV file.
    key : str
        Configuration key named in error messages.

    Returns
    -------
    ModulusTable

    Raises
    ------
    ConfigError
        Missing file, bad columns, non-numeric, non-finite, non-increasing or non-positive data.
    """
    rp, mt = _mtime(path, key)
    return _read_modulus_cached(rp, mt, key)


def read_recovery_table(path: str | Path, key: str = "sma.recovery_table") -> RecoveryTable:
    """Read a user ``sigma_r(T, prestrain)`` table.

    CSV with columns ``T_C,prestrain_<N>pct_MPa,...`` (``N`` the prestrain in percent);
    ``#`` lines are skipped.

    Parameters
    ----------
    path : str or Path
        CSV file.
    key : str
        Configuration key named in error messages.

    Returns
    -------
    RecoveryTable

    Raises
    ------
    ConfigError
        Missing file, bad columns, non-numeric, non-finite, non-increasing or negative data.
    """
    rp, mt = _mtime(path, key)
    return _read_recovery_cached(rp, mt, key)


def _package_text(name: str) -> str:
    return resources.files("solver").joinpath("data", name).read_text(encoding="utf-8")


@functools.cache
def builtin_modulus_table() -> ModulusTable:
    """The built-in representative ``E_s(T)`` table (``solver/data/nitinol_modulus.csv``)."""
    return _parse_modulus(_package_text("nitinol_modulus.csv"), "sma.modulus_table", "builtin")


@functools.cache
def builtin_recovery_table() -> RecoveryTable:
    """The built-in representative ``sigma_r`` table (``data/nitinol_recovery_stress.csv``)."""
    return _parse_recovery(
        _package_text("nitinol_recovery_stress.csv"), "sma.recovery_table", "builtin"
    )


@functools.lru_cache(maxsize=256)
def _pchip(x: tuple[float, ...], y: tuple[float, ...]) -> PchipInterpolator:
    return PchipInterpolator(np.asarray(x), np.asarray(y), extrapolate=False)


def _interp_flat(x: tuple[float, ...], y: tuple[float, ...], T: np.ndarray) -> np.ndarray:
    """Monotone PCHIP interpolation, flat (constant) extrapolation outside ``[x0, xn]``."""
    return _pchip(x, y)(np.clip(T, x[0], x[-1]))


def nitinol_modulus(T, table: ModulusTable | None = None):
    """Young modulus ``E_s(T)`` of the trained Nitinol fibre (paper Fig. 2).

    Parameters
    ----------
    T : float or array_like
        Temperature (degC).
    table : ModulusTable, optional
        Table to interpolate; the built-in representative table by default.

    Returns
    -------
    float or ndarray
        ``E_s`` (Pa), shape of `T`. PCHIP in ``T``, flat outside the table.
    """
    tab = builtin_modulus_table() if table is None else table
    Ta = np.asarray(T, dtype=float)
    out = _interp_flat(tab.T, tab.E, Ta)
    return float(out) if Ta.ndim == 0 else out


def check_prestrain_covered(table: RecoveryTable, prestrain: float) -> None:
    """Raise :class:`ConfigError` (key ``sma.prestrain``) unless the table covers `prestrain`.

    Parameters
    ----------
    table : RecoveryTable
        Recovery-stress table.
    prestrain : float
        Prestrain (-); covered if it equals a column or lies between two columns.
    """
    lo, hi = table.prestrains[0], table.prestrains[-1]
    tol = 1e-12
    if not (lo - tol <= prestrain <= hi + tol):
        cols = ", ".join(f"{p:g}" for p in table.prestrains)
        raise ConfigError(
            "sma.prestrain",
            f"no recovery-stress table covers prestrain {prestrain:g} "
            f"(table columns: {cols}; values between columns are interpolated)",
        )


def recovery_stress(T, prestrain: float, table: RecoveryTable | None = None):
    """Recovery stress ``sigma_r(T, prestrain)`` of the restrained Nitinol fibre (Fig. 3).

    Parameters
    ----------
    T : float or array_like
        Temperature (degC).
    prestrain : float
        Fibre prestrain (-, 0.03 for 3 %). Linear interpolation between table columns.
    table : RecoveryTable, optional
        Table to interpolate; the built-in representative table by default.

    Returns
    -------
    float or ndarray
        ``sigma_r`` (Pa, tension positive), shape of `T`. PCHIP in ``T``, flat outside.

    Raises
    ------
    ConfigError
        If no column pair covers `prestrain` (key ``sma.prestrain``).
    """
    tab = builtin_recovery_table() if table is None else table
    check_prestrain_covered(tab, prestrain)
    Ta = np.asarray(T, dtype=float)
    ps = tab.prestrains
    if len(ps) == 1 or prestrain <= ps[0]:
        out = _interp_flat(tab.T, tab.stress[0], Ta)
    elif prestrain >= ps[-1]:
        out = _interp_flat(tab.T, tab.stress[-1], Ta)
    else:
        j = int(np.searchsorted(ps, prestrain, side="right")) - 1
        w = (prestrain - ps[j]) / (ps[j + 1] - ps[j])
        s0 = _interp_flat(tab.T, tab.stress[j], Ta)
        if w == 0.0:
            out = s0
        else:
            out = (1.0 - w) * s0 + w * _interp_flat(tab.T, tab.stress[j + 1], Ta)
    return float(out) if Ta.ndim == 0 else out


# --------------------------------------------------------------------------------------
# SMA hybrid lamina
# --------------------------------------------------------------------------------------
def hybrid_ply_properties(material: MaterialSpec, sma: SMASpec, T) -> PlyProperties:
    """Properties of the SMA hybrid lamina (host `material` + Nitinol fibres) at `T`.

    Rule of mixtures for the moduli, Poisson ratio and density, and Schapery's expansion
    coefficients (formulation sec. 2), with ``E_s(T)`` from ``sma.modulus``:

    ``E1 = E_m1 V_m + E_s V_s``, ``E2 = E_m2 E_s / (E_m2 V_s + E_s V_m)``,
    ``G12 = G_m12 G_s / (G_m12 V_s + G_s V_m)``, ``nu12 = nu_m V_m + nu_s V_s``,
    ``rho = rho_m V_m + rho_s V_s``, ``alpha1 = (E_m1 alpha_m1 V_m + E_s alpha_s V_s) / E1``,
    ``alpha2 = (1 + nu_m) alpha_m2 V_m + (1 + nu_s) alpha_s V_s - alpha1 nu12``.

    The expansion coefficients are the Schapery ones at every `T`; they are what the
    laminate uses below ``A_s``. At ``T >= A_s`` the laminate's thermal resultants use the
    host only (``V_m Qbar_m alpha_m``) and add the recovery stress instead
    (:func:`solver.laminate.laminate_state`).

    Schapery's transverse formula was derived for isotropic phases; applied, as the
    formulation does, to an orthotropic host it does not reduce to the host at ``V_s = 0``:
    it gives ``alpha2 = (1 + nu_m) alpha_m2 - nu_m alpha_m1`` (37.3e-6 instead of 30.6e-6 /C
    for Table 1). The formulation is followed as written; all other properties reduce to the
    host's.

    Parameters
    ----------
    material : MaterialSpec
        Host composite (subscript ``m``).
    sma : SMASpec
        Fibre embedding (``V_s``, ``E_s`` table).
    T : float or array_like
        Temperature (degC).

    Returns
    -------
    PlyProperties
        Floats for scalar `T`, arrays of the shape of `T` otherwise.
    """
    m = ply_properties(material, T)
    Es = nitinol_modulus(T, sma.modulus)
    Vs = sma.volume_fraction
    Vm = 1.0 - Vs
    Gs, nus, als, rhos = NITINOL.G, NITINOL.nu, NITINOL.alpha, NITINOL.rho
    E1 = m.E1 * Vm + Es * Vs
    E2 = m.E2 * Es / (m.E2 * Vs + Es * Vm)
    G12 = m.G12 * Gs / (m.G12 * Vs + Gs * Vm)
    nu12 = m.nu12 * Vm + nus * Vs
    rho = m.rho * Vm + rhos * Vs
    a1 = (m.E1 * m.alpha1 * Vm + Es * als * Vs) / E1
    a2 = (1.0 + m.nu12) * m.alpha2 * Vm + (1.0 + nus) * als * Vs - a1 * nu12
    return PlyProperties(E1=E1, E2=E2, G12=G12, nu12=nu12, rho=rho, alpha1=a1, alpha2=a2)
