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
=====================  ===========  =======================================================

The FE model (:func:`solver.model.build_model`) also estimates the memory of its
assembly, banded Newton solves and dense eigenproblems (:func:`fe_memory_estimate`) and
refuses a mesh that would not fit in the machine's available memory
(:func:`available_memory`).
"""

from __future__ import annotations

import math
import os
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
    "MAX_REWARD_WEIGHT",
    "LIMITS",
    "MemoryEstimate",
    "available_memory",
    "fe_memory_estimate",
    "check_fe_memory",
    "check_lambda",
    "check_temperature_rise",
    "check_steps",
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
#: largest reward weight of the environment (rewards stay finite: see docs/reliability.md)
MAX_REWARD_WEIGHT = 1.0e6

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
