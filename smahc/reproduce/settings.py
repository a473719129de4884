"""Grids and solver options of a reproduction run, and its outcome.

Contract
--------
:class:`ReproduceSettings` (``quick()`` / ``full()``) fixes every grid, mesh and flutter
option of a run and is recorded in ``results.json``; :class:`ReproduceResult` holds the
computed series, every row's check, the timings and the jobs that raised.

Why a module of its own: both the job plan (:mod:`smahc.reproduce.jobs`) and the report
(:mod:`smahc.reproduce.report`) read these frozen dataclasses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


def _grid(start: float, stop: float, step: float) -> tuple[float, ...]:
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    return tuple(float(round(start + i * step, 9)) for i in range(n))


@dataclass(frozen=True)
class MapMesh:
    """One mesh (one column) of the stability maps of Figs. 10-11.

    Attributes
    ----------
    key : str
        ``"preset"`` (the paper's 8 x 8 mesh, bilinear membrane) or ``"converged"``; part of
        the series names (``map_<series>_<key>``).
    title : str
        Column title of the figures and the report.
    overrides : tuple of (str, object)
        Dotted-key overrides on top of each series' spec (empty: the preset as it is).
    dT_plate, dT : tuple of float
        Temperatures of the map (C): composite plate, and every other series (empty: this
        mesh is not mapped at this level).
    """

    key: str
    title: str
    overrides: tuple = ()
    dT_plate: tuple[float, ...] = ()
    dT: tuple[float, ...] = ()


#: the converged mesh of the maps (the ``shell-563`` row converges there, issue 20's case)
CONVERGED_OVERRIDES = (("mesh.nx", 12), ("mesh.ny", 12), ("mesh.membrane", "bicubic"))


@dataclass(frozen=True)
class ReproduceSettings:
    """Grids and solver options of a reproduction run.

    Use :meth:`quick` (coarse grids, the README's main job: about 2 minutes on 2 cores; the
    maps of Figs. 10-11 on the preset meshes only, at 3 temperatures) or :meth:`full` (the
    maps on the preset meshes every 5-10 C and on the converged 12 x 12 bicubic meshes at
    5-6 temperatures, kept in the cache). Every field is recorded in ``results.json``.

    Attributes
    ----------
    level : {"quick", "full"}
    dT_fig4, dT_fig5, dT_fig6 : tuple of float
        Static-path temperature grids (C).
    dT_plate, dT_boundary : tuple of float
        Flutter-boundary grids: composite plate (Fig. 10) and the SMAHC plates and all
        shells (Figs. 10-11).
    n_lambda_fig7, n_lambda_fig9 : int
        Dynamic pressures of Figs. 7-8 and of the Fig. 9 sweep.
    n_modes : int
        Lowest eigenvalues the flutter criteria look at. 4 rather than the library's 6:
        at ``dT = 10 C`` the paper plate's modes 5-6 merge weakly at ``lambda = 38.7``
        (formulation sec. 6's trap) while modes 1-2 (the paper's pair) merge at 430.
    criterion : str
        ``"coalescence"`` (the paper's ``lambda_cr``); the damped boundary is always
        reported beside it.
    lam_step, lam_max, tol : float
        Bracketing grid and bisection tolerance of :func:`solver.flutter.flutter_boundary`.
    shell563_meshes : tuple of int
        Bicubic-membrane meshes ``n x n`` for the converged ``lambda_cr`` of paper-shell-1.
    shell563_min_meshes : int
        At least this many of them are computed; then refinement stops when
        ``lambda_cr`` changes by less than ``shell563_rel_change``.
    shell563_rel_change : float
    shell563_bilinear_meshes : tuple of int
        Extra bilinear meshes (locking study; empty in quick mode).
    refine_modes_meshes, refine_flutter_meshes : tuple of int
        Meshes of the refinement study (isotropic SS square plate).
    refine_tol : float
        Bisection tolerance of the refinement study's ``lambda_cr``.
    newmark_steps_per_period, newmark_periods : int
    map_meshes : tuple of MapMesh
        The meshes of the stability maps of Figs. 10-11 (:func:`solver.flutter.stability_map`
        at each temperature, every interval up to ``map_lam_max``), side by side.
    map_lam_max, map_dlam_max : float
        End of the maps' scans and their largest step in ``lambda``.
    map_cache : bool
        Keep each map temperature on disk (:mod:`smahc.reproduce.maps`) and reuse it.
    timemap_meshes : tuple of MapMesh
        The meshes of the time-domain maps of the Figs. 10-11 series (stage ``timemap``,
        :mod:`smahc.reproduce.timemap`) and their temperatures (empty: not mapped).
    timemap_lam : tuple of float
        Their ``lambda`` grid.
    timemap_t_end : float
        Record length (s) of each point.
    timemap_modes : int
        In-vacuo modes of the ROM basis (the certificate may add more).
    jobs : int
        Worker processes (1: in this process).
    """

    level: str
    dT_fig4: tuple[float, ...]
    dT_fig5: tuple[float, ...]
    dT_fig6: tuple[float, ...]
    dT_plate: tuple[float, ...]
    dT_boundary: tuple[float, ...]
    n_lambda_fig7: int
    n_lambda_fig9: int
    n_modes: int = 4
    criterion: str = "coalescence"
    lam_step: float = 50.0
    lam_max: float = 3000.0
    tol: float = 0.1
    shell563_meshes: tuple[int, ...] = (8, 12, 16)
    shell563_min_meshes: int = 2
    shell563_rel_change: float = 0.005
    shell563_bilinear_meshes: tuple[int, ...] = ()
    refine_modes_meshes: tuple[int, ...] = (2, 4, 8, 16)
    refine_flutter_meshes: tuple[int, ...] = (4, 6, 8)
    refine_tol: float = 1e-3
    newmark_steps_per_period: int = 64
    newmark_periods: int = 1000
    map_meshes: tuple = ()
    map_lam_max: float = 1200.0
    map_dlam_max: float = 25.0
    map_cache: bool = False
    timemap_meshes: tuple = ()
    timemap_lam: tuple[float, ...] = _grid(0, 1200, 100)
    timemap_t_end: float = 0.3
    timemap_modes: int = 8
    jobs: int = 1

    @classmethod
    def quick(cls, jobs: int = 1) -> ReproduceSettings:
        """Coarse grids: about 2 minutes on 2 cores (``jobs=2``); the time maps on the
        preset meshes at the maps' 3 temperatures, 13 values of ``lambda``, 0.3 s each."""
        return cls(level="quick", dT_fig4=_grid(0, 100, 10), dT_fig5=_grid(0, 100, 10),
                   dT_fig6=_grid(0, 200, 10), dT_plate=_grid(0, 80, 10),
                   dT_boundary=_grid(0, 200, 10), n_lambda_fig7=5, n_lambda_fig9=40,
                   map_meshes=(MapMesh("preset", "preset mesh (8 x 8, bilinear membrane)",
                                       dT_plate=(0.0, 40.0, 80.0), dT=(0.0, 100.0, 200.0)),
                               MapMesh("converged", "converged mesh (12 x 12, bicubic)",
                                       CONVERGED_OVERRIDES)),
                   # the maps' 3 temperatures: a ROM certified at one temperature only
                   # (N 10-12) disagrees at 2-3 times as many points (docs/validation.md)
                   timemap_meshes=(MapMesh("preset", "preset mesh (8 x 8, bilinear membrane)",
                                           dT_plate=(0.0, 40.0, 80.0),
                                           dT=(0.0, 100.0, 200.0)),),
                   jobs=jobs)

    @classmethod
    def full(cls, jobs: int = 1) -> ReproduceSettings:
        """Fine grids, three bicubic meshes and a bilinear locking study."""
        return cls(level="full", dT_fig4=_grid(0, 100, 5), dT_fig5=_grid(0, 100, 5),
                   dT_fig6=_grid(0, 200, 5), dT_plate=_grid(0, 150, 2.5),
                   dT_boundary=_grid(0, 200, 5), n_lambda_fig7=7, n_lambda_fig9=80,
                   shell563_min_meshes=3, shell563_bilinear_meshes=(12, 16),
                   refine_flutter_meshes=(4, 6, 8, 12),
                   map_meshes=(MapMesh("preset", "preset mesh (8 x 8, bilinear membrane)",
                                       dT_plate=_grid(0, 100, 5), dT=_grid(0, 200, 10)),
                               MapMesh("converged", "converged mesh (12 x 12, bicubic)",
                                       CONVERGED_OVERRIDES, dT_plate=_grid(0, 80, 20),
                                       dT=_grid(0, 200, 50))),
                   map_cache=True,
                   timemap_meshes=(MapMesh("preset", "preset mesh (8 x 8, bilinear membrane)",
                                           dT_plate=_grid(0, 80, 20), dT=_grid(0, 200, 50)),
                                   MapMesh("converged", "converged mesh (12 x 12, bicubic)",
                                           CONVERGED_OVERRIDES, dT_plate=_grid(0, 80, 40),
                                           dT=_grid(0, 200, 100))),
                   timemap_lam=_grid(0, 1200, 50), timemap_t_end=0.5, jobs=jobs)

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)

    @property
    def flutter_kw(self) -> dict:
        """Keyword arguments for :func:`solver.flutter.flutter_boundary`."""
        return {"criterion": self.criterion, "n_modes": self.n_modes, "lam_step": self.lam_step,
                "lam_max": self.lam_max, "tol": self.tol}


@dataclass(frozen=True)
class ReproduceResult:
    """Outcome of :func:`run_reproduction`.

    Attributes
    ----------
    settings : ReproduceSettings
    stages : tuple of str
        Stages that were run.
    data : dict
        Job name -> JSON-able output (the computed series).
    rows : tuple of RowResult
        Every :data:`TARGETS` row (``"not computed"`` where a needed stage was not run).
    timings : dict
        Job name -> wall seconds; ``"total"``.
    errors : dict
        Job name -> ``{"error", "traceback"}`` for jobs that raised (their rows are
        ``"error"``; nothing of theirs is in ``data``).
    """

    settings: ReproduceSettings
    stages: tuple
    data: dict
    rows: tuple
    timings: dict
    errors: dict = field(default_factory=dict)

    def counts(self) -> dict:
        """Number of rows per outcome."""
        out: dict[str, int] = {}
        for r in self.rows:
            out[r.check.outcome] = out.get(r.check.outcome, 0) + 1
        return out
