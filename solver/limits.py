"""Resource limits: what a command accepts, checked before anything is allocated.

Every limit is named in its error with its value and, where it can be raised, how
(:data:`LIMITS` lists them; ``docs/reliability.md`` explains the choices).

=====================  ===========  =======================================================
limit                  default      raise it with
=====================  ===========  =======================================================
mesh elements nx * ny  4096         ``[mesh] max_elements = N`` in the TOML (then the
                                    memory estimate, :func:`fe_memory_estimate`, decides)
time steps t_end / dt  2 000 000    ``--max-steps N`` (``simulate``, ``validate``, ``lco``)
``|lambda|``           1e5          fixed: far beyond any flutter boundary (~500-3000)
``|dT|`` (degC)        1000         fixed: beyond every material table
absolute ``T``         >= -273.15   fixed: absolute zero
FE modes (``--n``)     500          fixed
``lam_max / lam_step`` 100 000      fixed (a sweep's lambda marching points)
processes              64           fixed (``--workers``, ``--jobs``)
``--tol`` (lambda)     >= 1e-8      fixed (bisections; float resolution is ~1e-13 lambda)
``--rtol``             >= 1e-12     fixed
env amplitudes         1000 h       fixed (``amplitude_limit``, ``perturbation``,
                                    ``disturbance``; the perturbation <= the limit)
env reward weights     1e6          fixed (with the above, every reward is finite)
env episode steps      2 000 000    fixed (``episode_time / dt``)
env temperatures       +-1000 C     fixed (``T_max``, ``T_init``)
config file            1 MiB,       fixed (:func:`check_config_document`; a panel's TOML is
                       depth 32     ~1 kB, nested two or three tables deep)
=====================  ===========  =======================================================

The domain of validity
----------------------
:func:`check_domain` refuses (``ConfigError``) or warns about (:class:`DomainWarning`)
a configuration outside the theory the FE model implements (``docs/configuration.md``
gives the sources):

=====================================  =========  =========  ==============================
quantity                               warn       refuse     theory
=====================================  =========  =========  ==============================
rise ``H / min(a, b)``                 > 1/8      > 1/5      Marguerre shallow shell
span/thickness ``min(a, b) / h``       < 20       < 10       Kirchhoff (classical) plate
``a``, ``b`` (m)                                  outside    magnitudes (no under/overflow)
                                                  [1e-3,
                                                  100]
``h`` (m)                                         < 1e-6     magnitudes
moduli ``E1, E2, G12`` (Pa)                       outside    magnitudes
                                                  [1e3,
                                                  1e13]
density ``rho`` (kg/m^3)                          outside    magnitudes
                                                  [1e-2,
                                                  1e5]
``|alpha1|, |alpha2|`` (1/C)                      > 1e-2     magnitudes
``|X_tc|`` (1/C)                                  > 1        magnitudes
``T_ref``, ``A_s`` (C)                            outside    absolute zero, table range
                                                  [-273.15,
                                                  1000]
``mu/M``, ``mach``                                > 1e3      magnitudes
``D110`` override (N m)                           outside    magnitudes
                                                  0 or
                                                  [1e-9,
                                                  1e12]
user moduli at ``T_ref``                          <= 0       a positive-definite lamina
=====================================  =========  =========  ==============================

The FE model (:func:`solver.model.build_model`) also estimates the memory of its
assembly, banded Newton solves and dense eigenproblems (:func:`fe_memory_estimate`) and
refuses a mesh that would not fit in the machine's available memory
(:func:`available_memory`).
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass

from solver.errors import ConfigError, SmahcInputError

__all__ = [
    "MAX_ELEMENTS",
    "MAX_STEPS",
    "MAX_LAMBDA",
    "MAX_ABS_DT",
    "ABSOLUTE_ZERO",
    "MAX_FE_MODES",
    "MAX_LAMBDA_POINTS",
    "MAX_PROCESSES",
    "MIN_LAMBDA_TOL",
    "MIN_RTOL",
    "MAX_AMPLITUDE_OVER_H",
    "MAX_THERMAL_TAU",
    "MAX_REWARD_WEIGHT",
    "LIMITS",
    "MemoryEstimate",
    "available_memory",
    "fe_memory_estimate",
    "check_fe_memory",
    "check_lambda",
    "check_temperature_rise",
    "check_steps",
    "SHALLOW_RISE_WARN",
    "SHALLOW_RISE_MAX",
    "THIN_SPAN_WARN",
    "THIN_SPAN_MIN",
    "SPAN_RANGE",
    "MIN_THICKNESS",
    "MODULUS_RANGE",
    "DENSITY_RANGE",
    "MAX_ABS_ALPHA",
    "MAX_ABS_TC",
    "MAX_AERO",
    "D110_RANGE",
    "MAX_CONFIG_BYTES",
    "MAX_CONFIG_DEPTH",
    "DomainWarning",
    "check_domain",
    "check_config_document",
    "domain_notes",
]

#: largest ``nx * ny`` a configuration accepts by default (``[mesh] max_elements`` raises it)
MAX_ELEMENTS = 4096
#: largest number of time steps ``ceil(t_end / dt)`` (summed over the runs of one command)
MAX_STEPS = 2_000_000
#: largest ``|lambda|`` (nondimensional dynamic pressure)
MAX_LAMBDA = 1.0e5
#: largest ``|dT|`` (degC) of a temperature rise
MAX_ABS_DT = 1000.0
#: lowest absolute temperature (degC)
ABSOLUTE_ZERO = -273.15
#: largest number of FE eigenvalues/modes a command computes
MAX_FE_MODES = 500
#: largest ``lam_max / lam_step`` of a lambda march
MAX_LAMBDA_POINTS = 100_000
#: largest number of worker processes
MAX_PROCESSES = 64
#: smallest bisection tolerance in lambda (``--tol``; float resolution is ~1e-13 lambda)
MIN_LAMBDA_TOL = 1.0e-8
#: smallest relative bisection tolerance (``--rtol``)
MIN_RTOL = 1.0e-12
#: largest amplitude (units of h) of the environment's limit, perturbation and kicks
MAX_AMPLITUDE_OVER_H = 1.0e3
#: largest thermal lag of the environment (s): the interval mean of the first-order lag,
#: ``(tau / dt) (1 - exp(-dt / tau))``, overflows to inf * 0 near 1e308 s
MAX_THERMAL_TAU = 1.0e6
#: largest reward weight of the environment (rewards stay finite: see docs/reliability.md)
MAX_REWARD_WEIGHT = 1.0e6

#: shallow-shell (Marguerre) rise ``H / min(a, b)``: warning above (max slope ``4 H / a`` = 0.5)
SHALLOW_RISE_WARN = 1.0 / 8.0
#: shallow-shell rise: refused above (Vlasov's rise/span <= 1/5)
SHALLOW_RISE_MAX = 1.0 / 5.0
#: thin-plate (Kirchhoff) span/thickness ``min(a, b) / h``: warning below
THIN_SPAN_WARN = 20.0
#: thin-plate span/thickness: refused below
THIN_SPAN_MIN = 10.0
#: panel sides ``a``, ``b`` (m)
SPAN_RANGE = (1.0e-3, 100.0)
#: smallest thickness ``h`` (m)
MIN_THICKNESS = 1.0e-6
#: elastic moduli ``E1, E2, G12`` of a user material (Pa)
MODULUS_RANGE = (1.0e3, 1.0e13)
#: density of a user material (kg/m^3)
DENSITY_RANGE = (1.0e-2, 1.0e5)
#: largest ``|alpha1|, |alpha2|`` (1/C)
MAX_ABS_ALPHA = 1.0e-2
#: largest ``|X_tc|`` temperature coefficient (1/C)
MAX_ABS_TC = 1.0
#: largest ``mu/M`` and Mach number
MAX_AERO = 1.0e3
#: the ``D110`` override (N m), when not 0
D110_RANGE = (1.0e-9, 1.0e12)
#: largest configuration file (bytes)
MAX_CONFIG_BYTES = 1 << 20
#: deepest nesting of tables and arrays in a configuration document
MAX_CONFIG_DEPTH = 32

#: name -> (value, how to raise it or None)
LIMITS: dict[str, tuple[float, str | None]] = {
    "mesh elements (nx * ny)": (MAX_ELEMENTS, "[mesh] max_elements in the TOML"),
    "time steps (t_end / dt)": (MAX_STEPS, "--max-steps"),
    "|lambda|": (MAX_LAMBDA, None),
    "|dT| (degC)": (MAX_ABS_DT, None),
    "FE modes": (MAX_FE_MODES, None),
    "lam_max / lam_step": (MAX_LAMBDA_POINTS, None),
    "processes": (MAX_PROCESSES, None),
    "bisection --tol (lambda), lowest": (MIN_LAMBDA_TOL, None),
    "bisection --rtol, lowest": (MIN_RTOL, None),
    "env amplitudes (units of h)": (MAX_AMPLITUDE_OVER_H, None),
    "env reward weights": (MAX_REWARD_WEIGHT, None),
    "env steps (episode_time / dt)": (MAX_STEPS, None),
    "config file size (bytes)": (MAX_CONFIG_BYTES, None),
    "config nesting depth": (MAX_CONFIG_DEPTH, None),
}


# --------------------------------------------------------------------------------------
# memory
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class MemoryEstimate:
    """Peak working memory of an FE model (bytes), by phase.

    Attributes
    ----------
    n_b, n_m : int
        Free bending and membrane DOFs (upper bounds: constraints not removed).
    assembly : int
        Strain operators, scatter maps and one tangent assembly (element arrays).
    banded : int
        LAPACK band storage of the Newton solves (``n x (2 l + u + 1)``, twice).
    dense : int
        Dense eigenproblems (modes, buckling, flutter, ROM reduction): ``K_bar``,
        ``M_b``, the eigen workspace (``~5 n_b^2``) and the dense ``K_mm`` solve
        (``n_m^2 + n_m n_b``), 8 bytes each.
    """

    n_b: int
    n_m: int
    assembly: int
    banded: int
    dense: int

    @property
    def peak(self) -> int:
        """The largest phase plus the model's resident arrays (the assembly)."""
        return self.assembly + max(self.banded, self.dense)


def fe_memory_estimate(nx: int, ny: int, membrane: str = "bicubic",
                       gauss: int = 4) -> MemoryEstimate:
    """Estimate the memory an FE model of an ``nx x ny`` mesh needs (no allocation).

    The per-element constants are measured peaks (tracemalloc, 16 x 16 and 32 x 32
    meshes, ``docs/reliability.md``), rounded up: 180 kB per element (bicubic
    membrane) or 90 kB (bilinear) at 4 x 4 Gauss points, scaled with the number of
    points; the banded and dense parts are exact array sizes.

    Parameters
    ----------
    nx, ny : int
        Elements streamwise and spanwise.
    membrane : {"bicubic", "bilinear"}
    gauss : int
        Gauss points per direction.

    Returns
    -------
    MemoryEstimate
    """
    nx, ny, gauss = int(nx), int(ny), int(gauss)
    nodes = (nx + 1) * (ny + 1)
    per_node_m = 8 if membrane == "bicubic" else 2
    n_b, n_m = 4 * nodes, per_node_m * nodes
    per_elem = (180_000 if membrane == "bicubic" else 90_000) * max(1.0, gauss * gauss / 16)
    assembly = int(per_elem * nx * ny)
    n = n_b + n_m
    bw = (min(nx, ny) + 2) * (4 + per_node_m)
    banded = 2 * 8 * n * (3 * bw + 1)
    dense = 8 * (5 * n_b * n_b + n_m * n_m + n_m * n_b)
    return MemoryEstimate(n_b, n_m, assembly, banded, dense)


def available_memory() -> int | None:
    """Memory the machine can give now (bytes): ``MemAvailable`` of ``/proc/meminfo``,
    else the physical memory (``sysconf``), else None (unknown: no check)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def check_fe_memory(nx: int, ny: int, membrane: str = "bicubic", gauss: int = 4, *,
                    available: int | None = None) -> MemoryEstimate:
    """Refuse an FE mesh whose estimated peak memory exceeds the available memory.

    Raises
    ------
    ConfigError
        Naming ``mesh``, the estimate and the available memory.
    """
    est = fe_memory_estimate(nx, ny, membrane, gauss)
    avail = available_memory() if available is None else available
    if avail is not None and est.peak > avail:
        raise ConfigError(
            "mesh", f"a {nx} x {ny} mesh ({membrane}, {gauss} x {gauss} Gauss points) needs "
            f"about {_gib(est.peak)} of memory, more than the {_gib(avail)} available: use a "
            f"coarser mesh")
    return est


# --------------------------------------------------------------------------------------
# scalar inputs
# --------------------------------------------------------------------------------------
def check_lambda(value: float, field: str = "--lam") -> float:
    """``value`` if ``|value| <= MAX_LAMBDA``, else :class:`SmahcInputError`."""
    v = float(value)
    if not math.isfinite(v) or abs(v) > MAX_LAMBDA:
        raise SmahcInputError(field, f"lambda {v:g} is beyond the limit |lambda| <= "
                              f"{MAX_LAMBDA:g} (flutter boundaries are ~500-3000)")
    return v


def check_temperature_rise(value: float, field: str = "--dT") -> float:
    """``value`` if ``|value| <= MAX_ABS_DT`` degC, else :class:`SmahcInputError`."""
    v = float(value)
    if not math.isfinite(v) or abs(v) > MAX_ABS_DT:
        raise SmahcInputError(field, f"temperature rise {v:g} C is beyond the limit "
                              f"|dT| <= {MAX_ABS_DT:g} C")
    return v


def check_temperature(value: float, field: str = "--T") -> float:
    """An absolute temperature (degC) in ``[ABSOLUTE_ZERO, MAX_ABS_DT]``."""
    v = float(value)
    if not math.isfinite(v) or v < ABSOLUTE_ZERO or v > MAX_ABS_DT:
        raise SmahcInputError(field, f"temperature {v:g} C is outside [{ABSOLUTE_ZERO:g}, "
                              f"{MAX_ABS_DT:g}] C")
    return v


def check_steps(t_end: float, dt: float, *, runs: int = 1, max_steps: int = MAX_STEPS,
                field: str = "--t-end/--dt") -> int:
    """Number of time steps ``runs * ceil(t_end / dt)``, refused above ``max_steps``.

    Raises
    ------
    SmahcInputError
        Naming the fields, the step count, the limit and ``--max-steps``.
    """
    ratio = float(t_end) / float(dt)
    n = ratio * max(1, int(runs))
    if not math.isfinite(n) or n > max_steps:
        what = f"{runs} runs x " if runs > 1 else ""
        raise SmahcInputError(field, f"t_end / dt = {float(t_end):g} / {float(dt):g} gives "
                              f"{what}{ratio:.3g} time steps, above the limit of {max_steps} "
                              f"(raise it with --max-steps N)")
    return int(math.ceil(n))


# --------------------------------------------------------------------------------------
# configuration documents and the domain of validity
# --------------------------------------------------------------------------------------
class DomainWarning(UserWarning):
    """A configuration inside the accepted domain but near the edge of the theory
    (a moderately deep shell, a moderately thick plate); the results are less accurate."""


_NOTES: contextvars.ContextVar[list[str] | None] = contextvars.ContextVar("smahc_domain_notes",
                                                                          default=None)


@contextlib.contextmanager
def domain_notes() -> Iterator[list[str]]:
    """Collect the :class:`DomainWarning` messages raised inside the block (each once),
    instead of printing them (the CLI prints them as ``warning:`` lines and adds them to
    ``notes`` of ``--json``)."""
    notes: list[str] = []
    token = _NOTES.set(notes)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DomainWarning)
            yield notes
    finally:
        _NOTES.reset(token)


def _warn(message: str) -> None:
    notes = _NOTES.get()
    if notes is not None and message not in notes:
        notes.append(message)
    warnings.warn(message, DomainWarning, stacklevel=4)


def _depth(obj) -> int:
    """Nesting depth of dicts and lists (iterative: no recursion on hostile input)."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, dict):
            deepest = max(deepest, d)
            stack.extend((v, d + 1) for v in node.values())
        elif isinstance(node, list):
            deepest = max(deepest, d)
            stack.extend((v, d + 1) for v in node)
    return deepest


def check_config_document(data, field: str = "") -> None:
    """Refuse a parsed configuration document nested deeper than :data:`MAX_CONFIG_DEPTH`.

    Raises
    ------
    ConfigError
        Naming `field` (``""``: the whole document).
    """
    d = _depth(data)
    if d > MAX_CONFIG_DEPTH:
        raise ConfigError(field, f"nested {d} levels deep, above the limit of "
                          f"{MAX_CONFIG_DEPTH} (a configuration is a few tables deep)")


def _in_range(v: float, lo: float, hi: float, key: str, unit: str, why: str) -> None:
    if not lo <= v <= hi:
        raise ConfigError(key, f"{v:g} {unit} is outside [{lo:g}, {hi:g}] {unit} ({why})")


def check_domain(cfg) -> None:
    """Refuse a configuration outside the domain of validity; warn near its edge.

    See the module docstring's table and ``docs/configuration.md``.

    Parameters
    ----------
    cfg : PanelConfig

    Raises
    ------
    ConfigError
        Naming the key (``panel.H_over_h``, ``panel.h``, ``materials.X.E1``, ...).

    Warns
    -----
    DomainWarning
        Rise above 1/8 of the shorter side, span/thickness below 20.
    """
    p = cfg.panel
    mags = "magnitudes beyond this range under- or overflow the nondimensional scales"
    for k in ("a", "b"):
        _in_range(getattr(p, k), *SPAN_RANGE, f"panel.{k}", "m", mags)
    if p.h < MIN_THICKNESS:
        raise ConfigError("panel.h", f"{p.h:g} m is below {MIN_THICKNESS:g} m ({mags})")
    span = min(p.a, p.b)
    ratio = span / p.h
    if ratio < THIN_SPAN_MIN:
        raise ConfigError("panel.h", f"min(a, b) / h = {ratio:.3g} is below {THIN_SPAN_MIN:g}: "
                          "a thick plate, outside classical (Kirchhoff) laminate theory, "
                          "which neglects transverse shear (docs/configuration.md)")
    if ratio < THIN_SPAN_WARN:
        _warn(f"config '{cfg.name}': min(a, b) / h = {ratio:.3g} is below {THIN_SPAN_WARN:g}: "
              "transverse shear, which classical laminate theory neglects, is no longer "
              "negligible (frequencies and boundaries are overestimated)")
    rise = p.H / span
    key = "panel.Rx_over_a" if p.Rx_over_a is not None else "panel.H_over_h"
    if rise > SHALLOW_RISE_MAX:
        raise ConfigError(key, f"the rise H = {p.H:.4g} m is {rise:.3g} of the shorter side "
                          f"min(a, b) = {span:.4g} m, above {SHALLOW_RISE_MAX:g}: not a "
                          "shallow shell (Marguerre theory), see docs/configuration.md")
    if rise > SHALLOW_RISE_WARN:
        _warn(f"config '{cfg.name}': the rise H is {rise:.3g} of the shorter side, above "
              f"{SHALLOW_RISE_WARN:g}: at the edge of shallow-shell (Marguerre) theory "
              "(slopes of the initial shape are no longer small)")
    for name, m in cfg.materials:
        pre = f"materials.{name}"
        for k in ("E1", "E2", "G12"):
            _in_range(getattr(m, k), *MODULUS_RANGE, f"{pre}.{k}", "Pa", mags)
        _in_range(m.rho, *DENSITY_RANGE, f"{pre}.rho", "kg/m^3", mags)
        for k in ("alpha1", "alpha2"):
            if abs(getattr(m, k)) > MAX_ABS_ALPHA:
                raise ConfigError(f"{pre}.{k}", f"|{getattr(m, k):g}| 1/C is above "
                                  f"{MAX_ABS_ALPHA:g} 1/C ({mags})")
        for k in ("E1_tc", "E2_tc", "G12_tc", "alpha1_tc", "alpha2_tc"):
            if abs(getattr(m, k)) > MAX_ABS_TC:
                raise ConfigError(f"{pre}.{k}", f"|{getattr(m, k):g}| 1/C is above "
                                  f"{MAX_ABS_TC:g} 1/C ({mags})")
        _in_range(m.T_ref, ABSOLUTE_ZERO, MAX_ABS_DT, f"{pre}.T_ref", "C", "absolute zero to "
                  "the temperature limit")
    _in_range(cfg.T_ref, ABSOLUTE_ZERO, MAX_ABS_DT, "temperature.T_ref", "C",
              "absolute zero to the temperature limit")
    if cfg.sma is not None:
        _in_range(cfg.sma.A_s, ABSOLUTE_ZERO, MAX_ABS_DT, "sma.A_s", "C",
                  "absolute zero to the temperature limit")
    a = cfg.aero
    for k in ("mu_over_M", "mach"):
        if getattr(a, k) > MAX_AERO:
            raise ConfigError(f"aero.{k}", f"{getattr(a, k):g} is above {MAX_AERO:g} ({mags})")
    if a.D110 != 0.0:
        _in_range(a.D110, *D110_RANGE, "aero.D110", "N m", mags)
    for name, m in cfg.materials:  # the moduli at T_ref: positive, a definite lamina
        at = {k: getattr(m, k) * (1.0 + getattr(m, f"{k}_tc") * (cfg.T_ref - m.T_ref))
              for k in ("E1", "E2", "G12")}
        for k, v in at.items():
            if not v > 0.0:
                raise ConfigError(f"materials.{name}.{k}_tc", f"gives {k} = {v:g} Pa at "
                                  f"T_ref = {cfg.T_ref:g} C: not positive")
        if m.nu12 * m.nu12 * at["E2"] / at["E1"] >= 1.0:
            raise ConfigError(f"materials.{name}.nu12", "nu12^2 E2/E1 >= 1 at T_ref: not a "
                              "positive-definite lamina")
