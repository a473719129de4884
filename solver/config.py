"""Panel configuration: TOML files, dicts and presets validated into frozen dataclasses.

Entry points
------------
``load_config(source)``
    `source` is a preset name (:mod:`solver.presets`), a path to a TOML file, a mapping in
    the TOML layout, or a :class:`PanelConfig` (returned as is).
``panel_config(**sections)``
    Keyword form, e.g. ``panel_config(panel={"a": 0.3, "b": 0.3, "h": 1e-3},
    laminate={"layup": [0, 90, 90, 0]})``.
``with_overrides(cfg, {"sma.volume_fraction": 0.2, "panel.H_over_h": 3})``
    Dotted-key overrides, re-validated (sweeps).

TOML layout (SI units, temperatures in degC)
-------------------------------------------
::

    name = "my-panel"              # optional
    description = ""               # optional
    [panel]
    a = 0.381                      # streamwise length (m), > 0
    b = 0.305                      # spanwise width (m), > 0
    h = 0.0013                     # thickness (m), > 0
    H_over_h = 1.0                 # rise H of the initial shape over h, >= 0 (default 0: flat)
    # Rx_over_a = 40               # alternative: radius R_x / a (> 0); H = a^2 / (8 R_x)
    boundary = "clamped"           # or "simply_supported"
    inplane = "immovable"          # or "movable"
    [laminate]
    layup = [0, -45, 45, 90, 90, 45, -45, 0]   # degrees, bottom (z = -h/2) to top, plies h/n
    material = "graphite_epoxy"    # built-in, or a name under [materials]
    [sma]                          # optional: absent = plain composite
    volume_fraction = 0.10         # V_s in [0, 1)
    prestrain = 0.03               # covered by the recovery table columns (default 0.03)
    A_s = 21.0                     # austenite start (degC), default 21
    # modulus_table = "Es.csv"     # user tables (relative to the TOML file); see materials
    # recovery_table = "sr.csv"
    # sigma_r = 2.5e8              # recovery-stress state (Pa) instead of the table, T >= A_s
    [materials.aluminium]          # user materials, SI; X(T) = X (1 + X_tc (T - T_ref))
    E1 = 71e9                      # required: E1, nu12, rho, alpha1
    nu12 = 0.3                     # optional: E2, G12, alpha2 (isotropic defaults),
    rho = 2700                     #   E1_tc, E2_tc, G12_tc, alpha1_tc, alpha2_tc (default 0;
    alpha1 = 22.5e-6               #   E2_tc, G12_tc, alpha2_tc default to E1_tc, E1_tc,
                                   #   alpha1_tc when E2, G12, alpha2 are omitted),
                                   #   T_ref (default [temperature].T_ref)
    [mesh]
    nx = 8                         # elements streamwise, >= 1
    ny = 8                         # elements spanwise, >= 1; nx * ny <= max_elements
    # max_elements = 4096          # the limit on nx * ny (solver.limits.MAX_ELEMENTS)
    membrane = "bicubic"           # or "bilinear" (the paper's; presets use it)
    gauss = 4                      # Gauss points per direction, 2..10
    [aero]
    mu_over_M = 0.01               # mu/M >= 0 (C_a = mu/M for M >> 1)
    mach = 0                       # 0: C_a = mu/M; > sqrt(2): full C_a (formulation sec. 3)
    D110 = 0                       # N m; 0 = computed (solver.laminate.d110)
    [temperature]
    T_ref = 21.0                   # degC

Validation: unknown sections or keys, wrong types (``bool`` is not a number; ``int`` is
accepted for ``float``), non-positive sizes, empty layups, ``V_s`` outside ``[0, 1)``,
uncovered prestrains, unknown materials or presets, NaN or inf anywhere, missing files, bad
enum values, and both ``H_over_h`` and ``Rx_over_a``: each raises one
:class:`~solver.errors.ConfigError` naming the dotted key and the reason. Then the domain
of validity (:func:`solver.limits.check_domain`: shallow shell, thin plate, magnitudes)
refuses or warns (:class:`solver.limits.DomainWarning`); a TOML file is read with the
document limits (:func:`read_toml_document`: size, nesting depth).

Symbols
-------
=========  =========================================  ====
symbol     meaning                                    unit
=========  =========================================  ====
a, b, h    panel length (streamwise), width, thickness  m
H          rise of the initial shape ``w_o``           m
R_x        streamwise radius, ``H = a^2 / (8 R_x)``    m
V_s        SMA volume fraction                         -
A_s        austenite start temperature                 degC
mu/M       aerodynamic damping parameter ``C_a``       -
D110       reference bending stiffness                 N m
T_ref      reference temperature                       degC
=========  =========================================  ====
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import math
import numbers
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from solver.errors import ConfigError
from solver.limits import (
    MAX_CONFIG_BYTES,
    MAX_CONFIG_DEPTH,
    MAX_ELEMENTS,
    check_config_document,
    check_domain,
)
from solver.materials import (
    BUILTIN_MATERIALS,
    MaterialSpec,
    SMASpec,
    builtin_modulus_table,
    builtin_recovery_table,
    check_prestrain_covered,
    read_modulus_table,
    read_recovery_table,
)
from solver.presets import PRESETS, preset_dict

__all__ = [
    "PanelGeometry",
    "LaminateSpec",
    "SMASpec",
    "MaterialSpec",
    "MeshSpec",
    "AeroSpec",
    "PanelConfig",
    "load_config",
    "panel_config",
    "from_dict",
    "with_overrides",
    "config_hash",
    "read_toml_document",
    "BOUNDARIES",
    "INPLANE",
    "MEMBRANES",
]

BOUNDARIES = ("clamped", "simply_supported")
INPLANE = ("immovable", "movable")
MEMBRANES = ("bicubic", "bilinear")

_SECTIONS = ("panel", "laminate", "sma", "materials", "mesh", "aero", "temperature")
_TOP_SCALARS = ("name", "description")
_PANEL_KEYS = ("a", "b", "h", "H_over_h", "Rx_over_a", "boundary", "inplane")
_LAMINATE_KEYS = ("layup", "material")
_SMA_KEYS = ("volume_fraction", "prestrain", "A_s", "modulus_table", "recovery_table",
             "sigma_r")
_MATERIAL_KEYS = (
    "E1", "E2", "G12", "nu12", "rho", "alpha1", "alpha2",
    "E1_tc", "E2_tc", "G12_tc", "alpha1_tc", "alpha2_tc", "T_ref",
)  # fmt: skip
_MESH_KEYS = ("nx", "ny", "membrane", "gauss", "max_elements")
_AERO_KEYS = ("mu_over_M", "mach", "D110")
_TEMPERATURE_KEYS = ("T_ref",)


# --------------------------------------------------------------------------------------
# Dataclasses
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class PanelGeometry:
    """Panel dimensions, initial shape and boundary conditions.

    Attributes
    ----------
    a, b, h : float
        Streamwise length, spanwise width, thickness (m).
    H : float
        Rise of the initial cylindrical shape ``w_o = 4 H x (a - x) / a^2`` (m).
    H_over_h : float
        ``H / h`` (-).
    Rx_over_a : float or None
        ``R_x / a`` when the shape was given by its radius (``H = a^2 / (8 R_x)``), else None.
    boundary : str
        ``"clamped"`` or ``"simply_supported"`` (all four edges).
    inplane : str
        ``"immovable"`` or ``"movable"`` in-plane edges.
    """

    a: float
    b: float
    h: float
    H: float
    H_over_h: float
    Rx_over_a: float | None
    boundary: str
    inplane: str

    def to_dict(self) -> dict:
        d: dict = {"a": self.a, "b": self.b, "h": self.h}
        if self.Rx_over_a is not None:
            d["Rx_over_a"] = self.Rx_over_a
        else:
            d["H_over_h"] = self.H_over_h
        d["boundary"] = self.boundary
        d["inplane"] = self.inplane
        return d


@dataclass(frozen=True, slots=True)
class LaminateSpec:
    """Stacking sequence.

    Attributes
    ----------
    layup : tuple of float, shape (n_plies,)
        Ply angles ``theta_k`` (degrees), bottom (``z = -h/2``) to top; equal thickness ``h/n``.
    material : str
        Host material name (built-in or user).
    """

    layup: tuple[float, ...]
    material: str

    @property
    def n_plies(self) -> int:
        """Number of plies."""
        return len(self.layup)

    def to_dict(self) -> dict:
        return {"layup": list(self.layup), "material": self.material}


@dataclass(frozen=True, slots=True)
class MeshSpec:
    """Finite-element mesh.

    Attributes
    ----------
    nx, ny : int
        Elements streamwise and spanwise (>= 1).
    membrane : str
        In-plane interpolation, ``"bicubic"`` or ``"bilinear"`` (the paper's).
    gauss : int
        Gauss points per direction (2..10).
    max_elements : int
        Largest ``nx * ny`` accepted (a limit, not physics: not part of the config
        hash); default :data:`solver.limits.MAX_ELEMENTS`.
    """

    nx: int
    ny: int
    membrane: str
    gauss: int
    max_elements: int = MAX_ELEMENTS

    def to_dict(self) -> dict:
        d = {"nx": self.nx, "ny": self.ny, "membrane": self.membrane, "gauss": self.gauss}
        if self.max_elements != MAX_ELEMENTS:
            d["max_elements"] = self.max_elements
        return d


@dataclass(frozen=True, slots=True)
class AeroSpec:
    """Piston-theory aerodynamics (formulation sec. 3).

    Attributes
    ----------
    mu_over_M : float
        Aerodynamic damping parameter ``mu/M`` (-), ``mu = rho_a a / (rho h)``.
    mach : float
        Mach number ``M``; 0 means "use ``C_a = mu/M``", otherwise ``> sqrt(2)``.
    D110 : float
        Override of the reference stiffness ``D110`` (N m); 0 means computed.
    """

    mu_over_M: float
    mach: float
    D110: float

    @property
    def C_a(self) -> float:
        """Aerodynamic damping coefficient ``C_a`` (-).

        ``mu/M`` when ``mach == 0``; otherwise
        ``C_a = (M^2 - 2)^2 / (M^2 - 1)^2 * mu / beta`` with ``mu = (mu/M) M`` and
        ``beta = sqrt(M^2 - 1)``.
        """
        if self.mach == 0.0:
            return self.mu_over_M
        M = self.mach
        beta = math.sqrt(M * M - 1.0)
        mu = self.mu_over_M * M
        return (M * M - 2.0) ** 2 / (M * M - 1.0) ** 2 * mu / beta

    def to_dict(self) -> dict:
        return {"mu_over_M": self.mu_over_M, "mach": self.mach, "D110": self.D110}


@dataclass(frozen=True, slots=True)
class PanelConfig:
    """A validated panel configuration.

    Attributes
    ----------
    name, description : str
        Label and one-line description (not part of :meth:`config_hash`).
    panel : PanelGeometry
    laminate : LaminateSpec
    sma : SMASpec or None
        None for a plain composite.
    materials : tuple of (str, MaterialSpec)
        User materials (``[materials.X]`` sections), sorted by name.
    mesh : MeshSpec
    aero : AeroSpec
    T_ref : float
        Reference temperature (degC).
    """

    name: str
    description: str
    panel: PanelGeometry
    laminate: LaminateSpec
    sma: SMASpec | None
    materials: tuple[tuple[str, MaterialSpec], ...]
    mesh: MeshSpec
    aero: AeroSpec
    T_ref: float

    @property
    def host_material(self) -> MaterialSpec:
        """The laminate's host :class:`MaterialSpec` (user materials shadow nothing)."""
        return _resolve_material(self.laminate.material, dict(self.materials))

    def to_dict(self) -> dict:
        """Configuration dict in the TOML layout; ``from_dict(cfg.to_dict()) == cfg``."""
        d: dict = {"name": self.name, "description": self.description}
        d["panel"] = self.panel.to_dict()
        d["laminate"] = self.laminate.to_dict()
        if self.sma is not None:
            d["sma"] = self.sma.to_dict()
        if self.materials:
            d["materials"] = {n: m.to_dict() for n, m in self.materials}
        d["mesh"] = self.mesh.to_dict()
        d["aero"] = self.aero.to_dict()
        d["temperature"] = {"T_ref": self.T_ref}
        return d

    def config_hash(self) -> str:
        """Stable sha256 (hex) of the physical content; see :func:`config_hash`."""
        return config_hash(self)

    def with_overrides(self, overrides: Mapping[str, Any]) -> PanelConfig:
        """Shorthand for :func:`with_overrides`."""
        return with_overrides(self, overrides)


# --------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------
_REQUIRED = object()


def _fmt(v: Any) -> str:
    return repr(v) if isinstance(v, str) else str(v)


def _check_keys(sec: Mapping, allowed: tuple[str, ...], prefix: str) -> None:
    if not isinstance(sec, Mapping):
        raise ConfigError(prefix, f"must be a table/section (got {type(sec).__name__})")
    for k in sec:
        if not isinstance(k, str):
            raise ConfigError(f"{prefix}.{k}", "keys must be strings")
        if k not in allowed:
            raise ConfigError(f"{prefix}.{k}", f"unknown key (known: {', '.join(allowed)})")


def _number(sec: Mapping, key: str, prefix: str, default: Any = _REQUIRED) -> float:
    dotted = f"{prefix}.{key}" if prefix else key
    if key not in sec:
        if default is _REQUIRED:
            raise ConfigError(dotted, "is required")
        return default
    v = sec[key]
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise ConfigError(dotted, f"must be a number (got {_fmt(v)} of type {type(v).__name__})")
    f = float(v)
    if not math.isfinite(f):
        raise ConfigError(dotted, f"must be a finite number (got {f})")
    return f


def _positive(sec: Mapping, key: str, prefix: str, default: Any = _REQUIRED) -> float:
    f = _number(sec, key, prefix, default)
    if not f > 0.0:
        raise ConfigError(f"{prefix}.{key}", f"must be a positive finite number (got {f:g})")
    return f


def _nonneg(sec: Mapping, key: str, prefix: str, default: Any = _REQUIRED) -> float:
    f = _number(sec, key, prefix, default)
    if f < 0.0:
        raise ConfigError(f"{prefix}.{key}", f"must be a non-negative finite number (got {f:g})")
    return f


def _integer(sec: Mapping, key: str, prefix: str, lo: int, hi: int | None, default: int) -> int:
    dotted = f"{prefix}.{key}"
    v = sec.get(key, default)
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise ConfigError(dotted, f"must be an integer (got {_fmt(v)} of type {type(v).__name__})")
    i = int(v)
    if i < lo or (hi is not None and i > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ConfigError(dotted, f"must be an integer {rng} (got {i})")
    return i


def _string(sec: Mapping, key: str, prefix: str, default: Any = _REQUIRED) -> str:
    dotted = f"{prefix}.{key}" if prefix else key
    if key not in sec:
        if default is _REQUIRED:
            raise ConfigError(dotted, "is required")
        return default
    v = sec[key]
    if not isinstance(v, str):
        raise ConfigError(dotted, f"must be a string (got {_fmt(v)} of type {type(v).__name__})")
    return v


def _enum(sec: Mapping, key: str, prefix: str, choices: tuple[str, ...], default: str) -> str:
    v = _string(sec, key, prefix, default)
    if v not in choices:
        raise ConfigError(
            f"{prefix}.{key}", f"must be one of {', '.join(map(repr, choices))} (got {v!r})"
        )
    return v


def _section(d: Mapping, name: str, required: bool) -> Mapping | None:
    if name not in d or d[name] is None:
        if required:
            raise ConfigError(name, "section is required")
        return None
    sec = d[name]
    if not isinstance(sec, Mapping):
        raise ConfigError(name, f"must be a table/section (got {type(sec).__name__})")
    return sec


# --------------------------------------------------------------------------------------
# Section parsers
# --------------------------------------------------------------------------------------
def _parse_panel(sec: Mapping) -> PanelGeometry:
    _check_keys(sec, _PANEL_KEYS, "panel")
    a = _positive(sec, "a", "panel")
    b = _positive(sec, "b", "panel")
    h = _positive(sec, "h", "panel")
    if "H_over_h" in sec and "Rx_over_a" in sec:
        raise ConfigError(
            "panel.Rx_over_a", "H_over_h and Rx_over_a are mutually exclusive: give one"
        )
    rx: float | None = None
    if "Rx_over_a" in sec:
        rx = _positive(sec, "Rx_over_a", "panel")
        H = a / (8.0 * rx)  # H = a^2 / (8 R_x), R_x = rx * a
        H_over_h = H / h
    else:
        H_over_h = _nonneg(sec, "H_over_h", "panel", 0.0)
        H = H_over_h * h
    return PanelGeometry(
        a=a,
        b=b,
        h=h,
        H=H,
        H_over_h=H_over_h,
        Rx_over_a=rx,
        boundary=_enum(sec, "boundary", "panel", BOUNDARIES, "clamped"),
        inplane=_enum(sec, "inplane", "panel", INPLANE, "immovable"),
    )


def _parse_laminate(sec: Mapping) -> LaminateSpec:
    _check_keys(sec, _LAMINATE_KEYS, "laminate")
    if "layup" not in sec:
        raise ConfigError("laminate.layup", "is required")
    lay = sec["layup"]
    if isinstance(lay, str | bytes | Mapping) or not hasattr(lay, "__iter__"):
        raise ConfigError(
            "laminate.layup", f"must be a list of ply angles in degrees (got {_fmt(lay)})"
        )
    lay = list(lay)
    if not lay:
        raise ConfigError("laminate.layup", "must not be empty (give at least one ply angle)")
    out = []
    for i, v in enumerate(lay):
        key = f"laminate.layup[{i}]"
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise ConfigError(key, f"must be a number (got {_fmt(v)} of type {type(v).__name__})")
        if not math.isfinite(float(v)):
            raise ConfigError(key, f"must be a finite number (got {float(v)})")
        out.append(float(v))
    angles = tuple(out)
    material = _string(sec, "material", "laminate", "graphite_epoxy")
    return LaminateSpec(layup=angles, material=material)


def _parse_material(name: str, sec: Mapping, T_ref: float) -> MaterialSpec:
    p = f"materials.{name}"
    _check_keys(sec, _MATERIAL_KEYS, p)
    E1 = _positive(sec, "E1", p)
    nu12 = _number(sec, "nu12", p)
    if not nu12 > -1.0:
        raise ConfigError(f"{p}.nu12", f"must be > -1 (got {nu12:g})")
    rho = _positive(sec, "rho", p)
    alpha1 = _number(sec, "alpha1", p)
    E1_tc = _number(sec, "E1_tc", p, 0.0)
    alpha1_tc = _number(sec, "alpha1_tc", p, 0.0)
    E2 = _positive(sec, "E2", p, E1)
    E2_tc = _number(sec, "E2_tc", p, E1_tc if "E2" not in sec else 0.0)
    G12 = _positive(sec, "G12", p, E1 / (2.0 * (1.0 + nu12)))
    G12_tc = _number(sec, "G12_tc", p, E1_tc if "G12" not in sec else 0.0)
    alpha2 = _number(sec, "alpha2", p, alpha1)
    alpha2_tc = _number(sec, "alpha2_tc", p, alpha1_tc if "alpha2" not in sec else 0.0)
    if nu12 * nu12 * E2 / E1 >= 1.0:
        raise ConfigError(
            f"{p}.nu12", f"nu12^2 E2/E1 must be < 1 for a positive-definite lamina (got {nu12:g})"
        )
    return MaterialSpec(
        name=name,
        E1=E1,
        E2=E2,
        G12=G12,
        nu12=nu12,
        rho=rho,
        alpha1=alpha1,
        alpha2=alpha2,
        E1_tc=E1_tc,
        E2_tc=E2_tc,
        G12_tc=G12_tc,
        alpha1_tc=alpha1_tc,
        alpha2_tc=alpha2_tc,
        T_ref=_number(sec, "T_ref", p, T_ref),
    )


def _parse_materials(sec: Mapping | None, T_ref: float) -> tuple[tuple[str, MaterialSpec], ...]:
    if sec is None:
        return ()
    out = []
    for name in sorted(sec, key=str):
        if not isinstance(name, str) or not name:
            raise ConfigError(f"materials.{name}", "material names must be non-empty strings")
        if name in BUILTIN_MATERIALS:
            raise ConfigError(
                f"materials.{name}", "clashes with a built-in material; choose another name"
            )
        m = sec[name]
        if not isinstance(m, Mapping):
            raise ConfigError(f"materials.{name}", "must be a table of material constants")
        out.append((name, _parse_material(name, m, T_ref)))
    return tuple(out)


def _resolve_material(name: str, user: Mapping[str, MaterialSpec]) -> MaterialSpec:
    if name in user:
        return user[name]
    if name in BUILTIN_MATERIALS:
        return BUILTIN_MATERIALS[name]
    known = ", ".join(sorted(set(BUILTIN_MATERIALS) | set(user)))
    raise ConfigError("laminate.material", f"unknown material {name!r} (known: {known})")


def _table_path(v: Any, key: str, base_dir: Path | None) -> Path:
    if not isinstance(v, str | Path) or not str(v):
        raise ConfigError(key, f"must be a file path string (got {_fmt(v)})")
    p = Path(v).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    return p


def _parse_sma(sec: Mapping | None, base_dir: Path | None) -> SMASpec | None:
    if sec is None:
        return None
    _check_keys(sec, _SMA_KEYS, "sma")
    vs = _number(sec, "volume_fraction", "sma")
    if not 0.0 <= vs < 1.0:
        raise ConfigError("sma.volume_fraction", f"must be in [0, 1) (got {vs:g})")
    prestrain = _nonneg(sec, "prestrain", "sma", 0.03)
    A_s = _number(sec, "A_s", "sma", 21.0)
    mod_path = rec_path = None
    if "modulus_table" in sec:
        p = _table_path(sec["modulus_table"], "sma.modulus_table", base_dir)
        modulus = read_modulus_table(p, "sma.modulus_table")
        mod_path = modulus.source
    else:
        modulus = builtin_modulus_table()
    if "recovery_table" in sec:
        p = _table_path(sec["recovery_table"], "sma.recovery_table", base_dir)
        recovery = read_recovery_table(p, "sma.recovery_table")
        rec_path = recovery.source
    else:
        recovery = builtin_recovery_table()
    check_prestrain_covered(recovery, prestrain)
    # recovery-stress state (Pa), replacing the table's sigma_r(T) at T >= A_s (issue 34)
    sigma_r = None if sec.get("sigma_r") is None else _nonneg(sec, "sigma_r", "sma")
    return SMASpec(
        volume_fraction=vs,
        prestrain=prestrain,
        A_s=A_s,
        modulus=modulus,
        recovery=recovery,
        modulus_table_path=mod_path,
        recovery_table_path=rec_path,
        sigma_r=sigma_r,
    )


def _parse_mesh(sec: Mapping | None) -> MeshSpec:
    sec = {} if sec is None else sec
    _check_keys(sec, _MESH_KEYS, "mesh")
    nx = _integer(sec, "nx", "mesh", 1, None, 8)
    ny = _integer(sec, "ny", "mesh", 1, None, 8)
    max_elements = _integer(sec, "max_elements", "mesh", 1, None, MAX_ELEMENTS)
    if nx * ny > max_elements:
        raise ConfigError(
            "mesh.nx", f"a {nx} x {ny} mesh has {nx * ny} elements, above the limit of "
            f"{max_elements} (raise it with [mesh] max_elements = N; the memory estimate "
            f"still refuses what does not fit)")
    return MeshSpec(
        nx=nx,
        ny=ny,
        membrane=_enum(sec, "membrane", "mesh", MEMBRANES, "bicubic"),
        gauss=_integer(sec, "gauss", "mesh", 2, 10, 4),
        max_elements=max_elements,
    )


def _parse_aero(sec: Mapping | None) -> AeroSpec:
    sec = {} if sec is None else sec
    _check_keys(sec, _AERO_KEYS, "aero")
    mach = _nonneg(sec, "mach", "aero", 0.0)
    if 0.0 < mach <= math.sqrt(2.0):
        raise ConfigError(
            "aero.mach",
            f"must be 0 (use C_a = mu/M) or > sqrt(2) for piston theory (got {mach:g})",
        )
    return AeroSpec(
        mu_over_M=_nonneg(sec, "mu_over_M", "aero", 0.01),
        mach=mach,
        D110=_nonneg(sec, "D110", "aero", 0.0),
    )


def from_dict(
    d: Mapping[str, Any],
    *,
    name: str = "panel",
    base_dir: str | Path | None = None,
) -> PanelConfig:
    """Validate a configuration mapping (TOML layout) into a :class:`PanelConfig`.

    Parameters
    ----------
    d : Mapping
        Sections as in the module docstring. Missing optional sections take defaults.
    name : str
        Default ``name`` when `d` has none.
    base_dir : str or Path, optional
        Directory against which relative table paths are resolved (the TOML file's).

    Returns
    -------
    PanelConfig

    Raises
    ------
    ConfigError
        On the first invalid value, naming its dotted key.
    """
    if not isinstance(d, Mapping):
        raise ConfigError("", f"a configuration must be a mapping (got {type(d).__name__})")
    for k in d:
        if k not in _SECTIONS and k not in _TOP_SCALARS:
            raise ConfigError(
                str(k),
                f"unknown section or key (known: {', '.join(_TOP_SCALARS + _SECTIONS)})",
            )
    cfg_name = _string(d, "name", "", name)
    description = _string(d, "description", "", "")
    tsec = _section(d, "temperature", required=False) or {}
    _check_keys(tsec, _TEMPERATURE_KEYS, "temperature")
    T_ref = _number(tsec, "T_ref", "temperature", 21.0)
    panel = _parse_panel(_section(d, "panel", required=True))
    laminate = _parse_laminate(_section(d, "laminate", required=True))
    msec = _section(d, "materials", required=False)
    materials = _parse_materials(msec, T_ref)
    _resolve_material(laminate.material, dict(materials))
    sma = _parse_sma(_section(d, "sma", required=False), Path(base_dir) if base_dir else None)
    cfg = PanelConfig(
        name=cfg_name,
        description=description,
        panel=panel,
        laminate=laminate,
        sma=sma,
        materials=materials,
        mesh=_parse_mesh(_section(d, "mesh", required=False)),
        aero=_parse_aero(_section(d, "aero", required=False)),
        T_ref=T_ref,
    )
    check_domain(cfg)
    return cfg


def read_toml_document(path: Path, *, what: str = "configuration file") -> dict:
    """Parse a TOML file with the document limits of :mod:`solver.limits`: at most
    :data:`~solver.limits.MAX_CONFIG_BYTES` bytes, UTF-8, nested at most
    :data:`~solver.limits.MAX_CONFIG_DEPTH` deep.

    Raises
    ------
    ConfigError
        Missing or unreadable file, too large, not UTF-8, a TOML syntax error, too deep
        (a ``RecursionError`` of the parser included); the message names the file.
    """
    src = str(path)
    try:
        with open(path, "rb") as fh:
            text = fh.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError("", f"no such {what} '{src}'") from None
    except OSError as exc:  # a directory, no permission
        raise ConfigError("", f"cannot read {what} '{src}': {exc}") from None
    if len(text) > MAX_CONFIG_BYTES:
        raise ConfigError("", f"{what} is larger than the limit of {MAX_CONFIG_BYTES} bytes "
                          "(a configuration is a few kB)", source=src)
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError("", f"TOML syntax error: {exc}", source=src) from None
    except RecursionError:
        raise ConfigError("", f"nested too deep to parse (the limit is {MAX_CONFIG_DEPTH} "
                          "levels)", source=src) from None
    try:
        check_config_document(data)
    except ConfigError as exc:
        raise exc.with_source(src) from None
    return data


def _load_toml(path: Path) -> PanelConfig:
    src = str(path)
    data = read_toml_document(path)
    try:
        return from_dict(data, name=path.stem, base_dir=path.resolve().parent)
    except ConfigError as exc:
        raise exc.with_source(src) from None


def load_config(source: str | Path | Mapping[str, Any] | PanelConfig) -> PanelConfig:
    """Load a configuration from a preset name, a TOML path, a mapping or a PanelConfig.

    Parameters
    ----------
    source : str, Path, Mapping or PanelConfig
        A string is first looked up among the presets (:func:`solver.presets.list_presets`),
        then taken as a file path.

    Returns
    -------
    PanelConfig

    Raises
    ------
    ConfigError
        Unknown preset (the message lists the known ones), missing file, TOML syntax error
        (naming the file) or any invalid value (naming the dotted key and the file).
    """
    if isinstance(source, PanelConfig):
        return source
    if isinstance(source, Mapping):
        return from_dict(source)
    if isinstance(source, str | Path):
        s = str(source)
        if isinstance(source, str) and s in PRESETS:
            return from_dict(preset_dict(s), name=s)
        p = Path(s).expanduser()
        if p.is_file():
            return _load_toml(p)
        known = ", ".join(PRESETS)
        if p.exists():
            raise ConfigError("", f"configuration '{s}' is not a file")
        if p.suffix or "/" in s or "\\" in s:
            raise ConfigError("", f"no such configuration file '{s}' (presets: {known})")
        raise ConfigError(
            "", f"unknown preset {s!r} and no file of that name (known presets: {known})"
        )
    raise ConfigError(
        "",
        f"a configuration source must be a preset name, a TOML path, a mapping or a "
        f"PanelConfig (got {type(source).__name__})",
    )


def panel_config(**sections: Any) -> PanelConfig:
    """Keyword form of :func:`from_dict`: ``panel_config(panel={...}, laminate={...})``."""
    return from_dict(sections)


# --------------------------------------------------------------------------------------
# Hashing and overrides
# --------------------------------------------------------------------------------------
def _hash_payload(cfg: PanelConfig) -> dict:
    d = cfg.to_dict()
    d.pop("name", None)
    d.pop("description", None)
    d["mesh"].pop("max_elements", None)  # a limit, not physics
    if cfg.sma is not None:
        d["sma"].pop("modulus_table", None)
        d["sma"].pop("recovery_table", None)
        d["sma"]["modulus_table_sha256"] = cfg.sma.modulus.digest()
        d["sma"]["recovery_table_sha256"] = cfg.sma.recovery.digest()
    return d


@functools.lru_cache(maxsize=1024)
def _config_hash_cached(cfg: PanelConfig) -> str:
    payload = json.dumps(_hash_payload(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()


def config_hash(cfg: PanelConfig) -> str:
    """Stable sha256 (hex) of a configuration's physical content.

    The canonical JSON (sorted keys) of :meth:`PanelConfig.to_dict` without ``name`` and
    ``description`` (labels do not change physics), with the SMA table paths replaced by
    sha256 digests of the table *contents* (built-in or user), so that editing a user table
    changes the hash and moving it does not.
    """
    return _config_hash_cached(cfg)


def with_overrides(cfg: PanelConfig | Mapping | str, overrides: Mapping[str, Any]) -> PanelConfig:
    """A copy of `cfg` with dotted-key `overrides` applied, re-validated.

    Parameters
    ----------
    cfg : PanelConfig, Mapping or str
        Base configuration (anything :func:`load_config` accepts).
    overrides : Mapping[str, Any]
        ``{"sma.volume_fraction": 0.2, "panel.H_over_h": 3, "mesh.nx": 12}``. A missing
        section is created (``{"sma.volume_fraction": 0.1}`` turns a composite into a SMAHC
        panel with default prestrain and ``A_s``); a value of None deletes the key or section
        (``{"sma": None}``). Setting ``panel.H_over_h`` drops ``panel.Rx_over_a`` and
        vice versa.

    Returns
    -------
    PanelConfig

    Raises
    ------
    ConfigError
        Naming the dotted key, for an invalid path or value.
    """
    base = load_config(cfg)
    d = copy.deepcopy(base.to_dict())
    for key, value in overrides.items():
        if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
            raise ConfigError(str(key), "override keys must be dotted names like 'panel.h'")
        parts = key.split(".")
        node = d
        for i, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                if value is None:
                    break
                nxt = node[part] = {}
            elif not isinstance(nxt, dict):
                raise ConfigError(
                    ".".join(parts[: i + 1]), f"is not a section (in override {key!r})"
                )
            node = nxt
        else:
            last = parts[-1]
            if value is None:
                node.pop(last, None)
            else:
                node[last] = value
                if parts[0] == "panel" and len(parts) == 2:
                    if last == "H_over_h":
                        node.pop("Rx_over_a", None)
                    elif last == "Rx_over_a":
                        node.pop("H_over_h", None)
    return from_dict(d, name=base.name)
