r"""Reproduction of the paper's Sec. IV (Figs. 4-11) and of the validation targets.

Contract
--------
:func:`run_reproduction` runs the selected :data:`STAGES` with
:class:`ReproduceSettings` (``quick()`` or ``full()``) and evaluates every row of
:data:`TARGETS` (``shared/reference/targets.md``): :class:`ReproduceResult`;
:func:`report_markdown` writes its ``report.md``. ``smahc reproduce``
(:mod:`smahc.commands.reproduce`) writes that report, ``results.json`` and the figures
(:mod:`smahc.figures`).

Why here and not in the library: the stages, target checks, job plan and report are the
application of the solver to the paper, not the solver. The pure computation they share with
``smahc sweep`` stays in :mod:`solver.series` (the static and boundary series over ``dT``).

Modules, by stage
-----------------
:mod:`~smahc.reproduce.targets`
    :data:`TARGETS`, :data:`STAGES`, :class:`Check`, :class:`RowResult`.
:mod:`~smahc.reproduce.settings`
    :class:`ReproduceSettings`, :class:`ReproduceResult`.
:mod:`~smahc.reproduce.classical`
    The isotropic rows, the refinement study and the Newmark energy check.
:mod:`~smahc.reproduce.paper`
    Figs. 7-9, the 563 row and the Fig. 6 crossover.
:mod:`~smahc.reproduce.trends`
    The trend checks (``check_*``).
:mod:`~smahc.reproduce.maps`
    The stability maps of Figs. 10-11 (every interval over ``(dT, lambda)``, the preset and
    the converged meshes), one job per temperature, merged; their cache.
:mod:`~smahc.reproduce.timemap`
    The time-domain maps of the Figs. 10-11 series (issue 31) and their agreement with the
    eigen maps, per series and mesh.
:mod:`~smahc.reproduce.rows`
    :func:`evaluate_rows`.
:mod:`~smahc.reproduce.jobs`
    :func:`plan_jobs`, :func:`run_reproduction`.
:mod:`~smahc.reproduce.report`
    :func:`report_markdown`.

Symbols
-------
==============  ==================================================================  =====
symbol          meaning                                                             unit
==============  ==================================================================  =====
``dT``          temperature rise above ``T_ref = 21 C``                             C
``w/h``         deflection from the initial shape ``w_o`` over the thickness        -
``w_o``         initial shape ``4 H x (a - x) / a^2`` (Eq. 4)                       m
``lambda``      nondimensional dynamic pressure ``2 q a^3 / (beta D110)``           -
``lambda_cr``   coalescence flutter boundary (the paper's); ``_damped``: with g_a   -
``kbar``        aeroelastic eigenvalue ``kappa / omega0^2`` (Eq. 27)                -
``Omega_n``     frequency parameter ``omega a^2 sqrt(rho h / D)``                   -
``N_cr``        critical equal biaxial in-plane force                               N/m
``D``           isotropic bending stiffness ``E h^3 / (12 (1 - nu^2))``             N m
==============  ==================================================================  =====
"""

from __future__ import annotations

from smahc.reproduce.classical import (
    ISOTROPIC,
    biaxial_parameter,
    classical_buckling,
    classical_flutter,
    classical_modes,
    isotropic_config,
    newmark_energy_drift,
    observed_order,
    refinement_study,
    ss_rect_buckling_exact,
)
from smahc.reproduce.jobs import plan_jobs, run_reproduction
from smahc.reproduce.paper import (
    centreline_deflections,
    coalescence_curve,
    crossing,
    membrane_locking_study,
    refine_crossing,
)
from smahc.reproduce.report import report_markdown
from smahc.reproduce.rows import evaluate_rows
from smahc.reproduce.settings import MapMesh, ReproduceResult, ReproduceSettings
from smahc.reproduce.targets import (
    STAGES,
    TARGETS,
    Check,
    RowResult,
    Target,
    normalise_stages,
)
from smahc.reproduce.trends import (
    check_fig4_shape,
    check_plate_boundary_trend,
    check_shells_no_buckling,
    check_smahc_crossover,
    check_smahc_flutter_trend,
)

__all__ = [
    "TARGETS",
    "STAGES",
    "Target",
    "Check",
    "RowResult",
    "ReproduceSettings",
    "ReproduceResult",
    "MapMesh",
    "ISOTROPIC",
    "isotropic_config",
    "centreline_deflections",
    "coalescence_curve",
    "membrane_locking_study",
    "classical_modes",
    "classical_buckling",
    "classical_flutter",
    "biaxial_parameter",
    "ss_rect_buckling_exact",
    "refinement_study",
    "newmark_energy_drift",
    "observed_order",
    "crossing",
    "refine_crossing",
    "check_fig4_shape",
    "check_shells_no_buckling",
    "check_smahc_crossover",
    "check_plate_boundary_trend",
    "check_smahc_flutter_trend",
    "normalise_stages",
    "plan_jobs",
    "run_reproduction",
    "evaluate_rows",
    "report_markdown",
]
