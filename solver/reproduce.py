r"""Reproduction of the paper's Sec. IV (Figs. 4-11) and of the validation targets.

Everything here is computation: pure functions of configurations that return frozen
dataclasses or plain (JSON-able) dicts; figures and files are the command's business
(:mod:`smahc_env.commands.reproduce`, :mod:`smahc_env.figures`).

Pieces
------
:data:`TARGETS`
    Every row of ``shared/reference/targets.md`` (case and quantity verbatim), with the
    stages that compute it. The package never reads ``shared/`` at run time.
:func:`solver.series.static_series`, :func:`solver.series.boundary_series`
    Static path ``w/h`` vs ``dT`` (Figs. 4-6) and the flutter boundary vs ``dT`` with the
    static state and a status per point (Figs. 10-11, ``smahc sweep``): in the library.
:func:`centreline_deflections`, :func:`coalescence_curve`, :func:`membrane_locking_study`
    Figs. 7-8, Fig. 9 and the ``lambda_cr = 563`` row.
Classical checks
    :func:`isotropic_config`, :func:`classical_modes`, :func:`classical_buckling`,
    :func:`classical_flutter`, :func:`refinement_study`, :func:`newmark_energy_drift`.
Trend checks
    :func:`check_fig4_shape`, :func:`check_shells_no_buckling`, :func:`check_smahc_crossover`,
    :func:`check_plate_boundary_trend`, :func:`check_smahc_flutter_trend`: pure functions of
    the computed series returning :class:`Check` (outcome and the criterion applied).
:func:`run_reproduction`
    Runs the selected stages (optionally on a process pool) and evaluates every row:
    :class:`ReproduceResult`.
:func:`solver.flutter_kernels.limit_blas_threads`
    Caps OpenBLAS threads at run time (the FE matrices are small: multi-threaded BLAS is
    10-30x *slower* on a shared 2-core machine).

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

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from solver.flutter_kernels import limit_blas_threads
from solver.series import _model, _static_at, boundary_series, make_config, static_series

__all__ = [
    "TARGETS",
    "STAGES",
    "Target",
    "Check",
    "RowResult",
    "ReproduceSettings",
    "ReproduceResult",
    "isotropic_config",
    "centreline_deflections",
    "coalescence_curve",
    "membrane_locking_study",
    "classical_modes",
    "classical_buckling",
    "classical_flutter",
    "refinement_study",
    "newmark_energy_drift",
    "observed_order",
    "crossing",
    "check_fig4_shape",
    "check_shells_no_buckling",
    "check_smahc_crossover",
    "check_plate_boundary_trend",
    "check_smahc_flutter_trend",
    "plan_jobs",
    "run_reproduction",
    "evaluate_rows",
    "report_markdown",
]

PAPER_563 = 563.0


# ======================================================================================
# Targets (every row of shared/reference/targets.md)
# ======================================================================================
@dataclass(frozen=True)
class Target:
    """One row of ``reference/targets.md``.

    Attributes
    ----------
    id : str
        Short identifier used in ``results.json``.
    group : {"classical", "paper"}
    case, quantity, value, tolerance, source : str
        The row's cells, verbatim.
    stages : tuple of str
        Stages of :func:`run_reproduction` whose results the row needs.
    """

    id: str
    group: str
    case: str
    quantity: str
    value: str
    tolerance: str
    source: str
    stages: tuple[str, ...]


TARGETS: tuple[Target, ...] = (
    Target("ss-modes", "classical", "isotropic square plate, simply supported",
           "frequency parameters, modes 1-3", "19.739, 49.348, 49.348", "0.5 % at 8 x 8",
           "exact `pi^2 (m^2 + n^2)`", ("classical",)),
    Target("clamped-modes", "classical", "isotropic square plate, clamped",
           "frequency parameters, modes 1-2", "35.99, 73.39", "0.5 %", "Leissa (NASA SP-160)",
           ("classical",)),
    Target("ss-rect-buckling", "classical",
           "isotropic rectangular plate, simply supported, immovable edges", "`dT_cr`",
           "`pi^2 h^2 (1 + (a/b)^2) / (12 (1 + nu) alpha a^2)`", "1 %", "closed form",
           ("classical",)),
    Target("clamped-biaxial", "classical",
           "isotropic square plate, clamped, equal biaxial compression", "`N_cr a^2 / (pi^2 D)`",
           "5.30", "1 %", "Timoshenko & Gere", ("classical",)),
    Target("ss-flutter", "classical", "isotropic square plate, simply supported",
           "`lambda_cr` (coalescence)", "512.6", "1 %", "Dowell; Galerkin converged",
           ("classical",)),
    Target("clamped-flutter", "classical", "isotropic square plate, clamped", "`lambda_cr`",
           "about 850", "1.5 %", "Mei-group FE, Ritz", ("classical",)),
    Target("2d-flutter", "classical", "2-D simply supported panel (b >> a)", "`lambda_cr`",
           "343.3", "1 %", "Hedgepeth, Dowell", ("classical",)),
    Target("refinement", "classical", "mesh refinement, any smooth case",
           "convergence of frequencies and `lambda_cr`", "monotone, at the BFS element's order",
           "slope within a stated range", "", ("refinement",)),
    Target("newmark", "classical", "Newmark, no aero, no damping",
           "energy drift over 1,000 periods", "`< 1e-6` relative", "",
           "average acceleration is conservative", ("newmark",)),
    Target("plate-buckling", "paper", "composite plate (H/h = 0)", "buckling temperature rise",
           "22.5 C", "3 %", "Sec. IV, Fig. 5 and 10 discussion", ("buckling",)),
    Target("plate-flutter-trend", "paper", "composite plate", "flutter boundary vs `dT`",
           "decreases from `dT = 0`; Newton fails near `dT = 45 C`", "trend", "Fig. 10",
           ("fig10", "buckling")),
    Target("shell-563", "paper", "composite shell H/h = 1, `dT = 0`",
           "`lambda_cr` (coalescence of aerostatic modes 1 and 2)",
           "563 with the paper's 8 x 8 bilinear-membrane discretization; the converged value "
           "is well below (membrane locking, see the FE issue)",
           "compare and explain, do not tune", "Fig. 9", ("shell563",)),
    Target("shells-no-buckling", "paper", "composite shells",
           "no distinct buckling temperature; larger H/h gives smaller postbuckling deflection "
           "at high `dT`", "trend", "", "Fig. 5", ("fig5",)),
    Target("smahc-plate-buckling", "paper", "SMAHC plate, `V_s = 0.1`, 3 % prestrain",
           "buckling temperature rise", "about 137 C",
           "5 % (calibrated, see `../data/README.md`)", "Fig. 6 discussion", ("buckling",)),
    Target("smahc-shells-crossover", "paper", "SMAHC shells H/h = 1, 3",
           "inward deflection (height decreases) below `dT ~ 103 C`, outward above; H/h = 3 "
           "deflects more than H/h = 1 below 103 C", "trend, crossover 5 %", "", "Fig. 6",
           ("fig6",)),
    Target("smahc-flutter-trend", "paper", "SMAHC plates and shells",
           "flutter boundaries far above the composite ones at elevated `dT`; larger H/h more "
           "stable", "trend", "", "Figs. 10-11", ("fig10", "fig11", "buckling")),
    Target("fig4-shape", "paper", "shell `0.356 x 0.254 x 0.001 m`, `Rx/a = 40`, simply supported",
           "postbuckling deflection vs `dT`", "shape of Fig. 4", "trend", "Fig. 4", ("fig4",)),
)

#: Stages of :func:`run_reproduction`, in report order (``fig8`` is computed with ``fig7``).
STAGES: tuple[str, ...] = (
    "classical", "refinement", "newmark", "buckling", "fig4", "fig5", "fig6", "fig7", "fig9",
    "fig10", "fig11", "shell563", "romfamily",
)
_STAGE_ALIASES = {"fig8": "fig7", "563": "shell563", "row563": "shell563"}


# ======================================================================================
# Result containers
# ======================================================================================
@dataclass(frozen=True)
class Check:
    """Outcome of one target check.

    Attributes
    ----------
    outcome : {"pass", "fail", "differs", "not available", "not computed", "error"}
        ``"differs"``: a compare-and-explain row whose value is not the target's.
    computed : str
        The computed value(s), formatted.
    criterion : str
        What was checked, with the tolerance applied.
    note : str
        One line of explanation where the row fails or differs (else empty).
    values : dict
        The numbers behind ``computed`` (JSON-able).
    """

    outcome: str
    computed: str
    criterion: str
    note: str = ""
    values: dict = field(default_factory=dict)


@dataclass(frozen=True)
class RowResult:
    """A :class:`Target` with its :class:`Check`."""

    target: Target
    check: Check

    def to_dict(self) -> dict:
        t, c = self.target, self.check
        return {"id": t.id, "group": t.group, "case": t.case, "quantity": t.quantity,
                "target": t.value, "tolerance": t.tolerance, "source": t.source,
                "computed": c.computed, "criterion": c.criterion, "outcome": c.outcome,
                "note": c.note, "values": c.values}


def _grid(start: float, stop: float, step: float) -> tuple[float, ...]:
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    return tuple(float(round(start + i * step, 9)) for i in range(n))


@dataclass(frozen=True)
class ReproduceSettings:
    """Grids and solver options of a reproduction run.

    Use :meth:`quick` (coarse grids, the README's main job: about 2 minutes on 2 cores) or
    :meth:`full`. Every field is recorded in ``results.json``.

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
    jobs: int = 1

    @classmethod
    def quick(cls, jobs: int = 1) -> ReproduceSettings:
        """Coarse grids: about 2 minutes on 2 cores (``jobs=2``)."""
        return cls(level="quick", dT_fig4=_grid(0, 100, 10), dT_fig5=_grid(0, 100, 10),
                   dT_fig6=_grid(0, 200, 10), dT_plate=_grid(0, 80, 10),
                   dT_boundary=_grid(0, 200, 10), n_lambda_fig7=5, n_lambda_fig9=40,
                   jobs=jobs)

    @classmethod
    def full(cls, jobs: int = 1) -> ReproduceSettings:
        """Fine grids, three bicubic meshes and a bilinear locking study."""
        return cls(level="full", dT_fig4=_grid(0, 100, 5), dT_fig5=_grid(0, 100, 5),
                   dT_fig6=_grid(0, 200, 5), dT_plate=_grid(0, 150, 2.5),
                   dT_boundary=_grid(0, 200, 5), n_lambda_fig7=7, n_lambda_fig9=80,
                   shell563_min_meshes=3, shell563_bilinear_meshes=(12, 16),
                   refine_flutter_meshes=(4, 6, 8, 12), jobs=jobs)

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


# ======================================================================================
# Configurations
# ======================================================================================
#: Isotropic aluminium-like material without temperature coefficients (classical rows).
ISOTROPIC = {"E1": 71e9, "nu12": 0.3, "rho": 2700.0, "alpha1": 22.5e-6}


def isotropic_config(a: float = 0.3, b: float = 0.3, h: float = 1e-3, *,
                     boundary: str = "simply_supported", nx: int = 8, ny: int = 8,
                     membrane: str = "bilinear", mu_over_M: float = 0.0):
    """A flat isotropic plate (one ply of :data:`ISOTROPIC`), immovable in-plane edges.

    Parameters
    ----------
    a, b, h : float
        Length, width, thickness (m).
    boundary : {"simply_supported", "clamped"}
    nx, ny : int
        Elements.
    membrane : {"bilinear", "bicubic"}
        The membrane interpolation does not enter a flat plate's linear problems (the
        membrane DOFs decouple at ``W_b = 0`` and the uniform prebuckling state is exact in
        both), so the cheaper bilinear one is the default.
    mu_over_M : float
        Aerodynamic damping parameter (0: the classical undamped boundary).

    Returns
    -------
    PanelConfig
    """
    from solver.config import from_dict

    return from_dict({
        "name": f"isotropic-{boundary}-{a:g}x{b:g}",
        "panel": {"a": a, "b": b, "h": h, "boundary": boundary, "inplane": "immovable"},
        "laminate": {"layup": [0.0], "material": "alu"},
        "materials": {"alu": dict(ISOTROPIC)},
        "mesh": {"nx": nx, "ny": ny, "membrane": membrane, "gauss": 4},
        "aero": {"mu_over_M": mu_over_M},
    })


def centreline_deflections(source, dT: float, lams: Sequence[float], n_points: int = 81
                           ) -> dict:
    """Aerothermal centreline deflection ``w(x, b/2)`` for several ``lambda`` (Figs. 7-8).

    Parameters
    ----------
    source : model, config or spec
    dT : float
        Temperature rise (C).
    lams : sequence of float
        Increasing dynamic pressures, from 0 (continuation in ``lambda`` at fixed ``dT``).
    n_points : int
        Stations along ``0 <= x <= a``.

    Returns
    -------
    dict
        ``x_over_a (n_points,)``, ``lam (k,)``, ``w_over_h (k, n_points)`` (NaN rows where
        the static state failed), ``geometry_over_h (k, n_points)`` = ``(w_o + w)/h``,
        ``w0_over_h (n_points,)`` = ``w_o/h``, ``converged (k,)``, ``peak_x_over_a (k,)``
        (position of the largest ``w_o + w``), ``log``.
    """
    from solver.static import static_path

    model = _model(source)
    lams = np.asarray(lams, dtype=float)
    x = np.linspace(0.0, model.a, n_points)
    y = np.full_like(x, model.b / 2)
    st0 = _static_at(model, dT)
    k = len(lams)
    w = np.full((k, n_points), np.nan)
    log: list[str] = []
    conv = np.zeros(k, dtype=bool)
    if st0.converged:
        path = static_path(model, lams, "lam", dT=dT, W0=st0.W, seed=False)
        log.extend(path.log)
        S = model.deflection_matrix(x, y)
        nbf = 4 * model.mesh.n_nodes
        for i, st in enumerate(path.states):
            conv[i] = st.converged
            if st.converged:
                w[i] = S @ model.full_vector(st.W)[:nbf] / model.h
    else:
        log.append(f"static state at dT = {dT:g} did not converge")
    w0 = model.initial_shape(x) / model.h
    geom = w + w0[None, :]
    peak = np.array([x[np.nanargmax(g)] / model.a if np.all(np.isfinite(g)) else np.nan
                     for g in geom])
    return {"dT": float(dT), "x_over_a": x / model.a, "lam": lams, "w_over_h": w,
            "geometry_over_h": geom, "w0_over_h": w0, "converged": conv,
            "peak_x_over_a": peak, "log": log}


def coalescence_curve(source, dT: float, lams: Sequence[float] | None = None, *,
                      n_modes: int = 4, n_lambda: int = 40, flutter_kw: Mapping | None = None
                      ) -> dict:
    """Fig. 9: tracked aeroelastic eigenvalues vs ``lambda`` and the coalescence point.

    Parameters
    ----------
    source : model, config or spec
    dT : float
    lams : sequence of float, optional
        Default ``linspace(0, 1.3 lambda_cr, n_lambda)``.
    n_modes : int
        Modes tracked and looked at by the criterion.
    n_lambda : int
    flutter_kw : Mapping, optional
        Extra arguments of :func:`solver.flutter.flutter_boundary`.

    Returns
    -------
    dict
        ``lam (m,)``, ``freq (m, n_modes)`` = ``sign(Re kbar) sqrt(|Re kbar|)``,
        ``kbar_real``, ``kbar_imag (m, n_modes)``, ``growth (m, n_modes)``,
        ``lambda_cr``, ``lambda_cr_damped``, ``omega_cr``, ``pair``, ``status``.
    """
    from solver.flutter import flutter_boundary, flutter_sweep

    model = _model(source)
    kw = dict(flutter_kw or {})
    kw["n_modes"] = n_modes
    st = _static_at(model, dT)
    if not st.converged:
        return {"dT": float(dT), "status": "static_not_converged", "lam": [], "freq": [],
                "lambda_cr": None}
    r = flutter_boundary(model, dT, W0=st.W, **kw)
    if lams is None:
        end = r.lambda_cr if np.isfinite(r.lambda_cr) else 1000.0
        lams = np.linspace(0.0, 1.3 * end, n_lambda)
    sw = flutter_sweep(model, dT, lams, n_modes=n_modes, W0=st.W)
    kb = sw.kbar
    freq = np.sign(kb.real) * np.sqrt(np.abs(kb.real))
    return {"dT": float(dT), "lam": sw.lam, "freq": freq, "kbar_real": kb.real,
            "kbar_imag": kb.imag, "growth": sw.growth, "wmax_over_h": sw.wmax_over_h,
            "lambda_cr": r.lambda_cr, "lambda_cr_damped": r.lambda_cr_damped,
            "omega_cr": r.omega_cr, "pair": list(r.pair) if r.pair else None,
            "status": r.status, "log": list(sw.log) + list(r.log)}


def membrane_locking_study(spec: Mapping, dT: float, *, meshes: Sequence[int] = (8, 12, 16),
                           min_meshes: int = 2, rel_change: float = 0.005,
                           bilinear_meshes: Sequence[int] = (),
                           flutter_kw: Mapping | None = None) -> dict:
    """``lambda_cr`` of a curved panel: the paper's 8 x 8 bilinear membrane vs converged.

    The paper interpolates ``u, v`` bilinearly. On a curved panel the membrane strain
    contains ``w_o,x w,x`` (linear x cubic in ``x``), which bilinear ``u`` cannot balance:
    the element locks in membrane action, i.e. adds spurious stiffness coupling, and moves
    ``lambda_cr``. The bicubic (Hermite) membrane removes it; refining the mesh
    converges it.

    Parameters
    ----------
    spec : Mapping
        Panel spec (:func:`make_config`), e.g. ``{"preset": "paper-shell-1"}``.
    dT : float
    meshes : sequence of int
        Bicubic ``n x n`` meshes, in refinement order.
    min_meshes : int
        Compute at least this many; then stop when ``lambda_cr`` changes by less than
        ``rel_change`` (relative) between consecutive meshes.
    rel_change : float
    bilinear_meshes : sequence of int
        Extra bilinear meshes beyond the paper's 8 x 8 (locking shrinks slowly with h).
    flutter_kw : Mapping, optional

    Returns
    -------
    dict
        ``paper`` (8 x 8 bilinear: ``lambda_cr``, ``status``, ``pair``), ``bicubic``
        (list of ``{n, lambda_cr, status, pair, change}``), ``bilinear`` (refined list),
        ``converged`` (bool), ``lambda_converged`` (last bicubic value).
    """
    from solver.config import with_overrides
    from solver.flutter import flutter_boundary
    from solver.model import build_model

    kw = dict(flutter_kw or {})
    base = make_config(spec)

    def run(n, membrane):
        cfg = with_overrides(base, {"mesh.nx": n, "mesh.ny": n, "mesh.membrane": membrane})
        model = build_model(cfg)
        st = _static_at(model, dT)
        t0 = time.perf_counter()
        if not st.converged:
            return {"n": n, "membrane": membrane, "lambda_cr": float("nan"),
                    "status": "static_not_converged", "pair": None, "dofs": model.n}
        r = flutter_boundary(model, dT, W0=st.W, **kw)
        return {"n": n, "membrane": membrane, "lambda_cr": r.lambda_cr,
                "lambda_cr_damped": r.lambda_cr_damped, "status": r.status,
                "pair": list(r.pair) if r.pair else None, "dofs": model.n,
                "seconds": time.perf_counter() - t0}

    paper = run(8, "bilinear")
    bic: list[dict] = []
    converged = False
    for n in meshes:
        row = run(n, "bicubic")
        if bic and np.isfinite(row["lambda_cr"]) and np.isfinite(bic[-1]["lambda_cr"]):
            row["change"] = abs(row["lambda_cr"] - bic[-1]["lambda_cr"]) / bic[-1]["lambda_cr"]
            converged = row["change"] < rel_change
        else:
            row["change"] = None
        bic.append(row)
        if converged and len(bic) >= min_meshes:
            break
    bil = [run(n, "bilinear") for n in bilinear_meshes]
    return {"dT": float(dT), "paper": paper, "bicubic": bic, "bilinear": bil,
            "converged": bool(converged), "rel_change": rel_change,
            "lambda_converged": bic[-1]["lambda_cr"] if bic else float("nan"),
            "paper_value": PAPER_563}


# ======================================================================================
# Classical checks
# ======================================================================================
def _iso_D(h: float) -> float:
    E, nu = ISOTROPIC["E1"], ISOTROPIC["nu12"]
    return E * h**3 / (12.0 * (1.0 - nu * nu))


def ss_rect_buckling_exact(a: float, b: float, h: float) -> float:
    """``dT_cr = pi^2 h^2 (1 + (a/b)^2) / (12 (1 + nu) alpha a^2)`` (C), SS, immovable."""
    nu, alpha = ISOTROPIC["nu12"], ISOTROPIC["alpha1"]
    return math.pi**2 * h**2 * (1 + (a / b) ** 2) / (12 * (1 + nu) * alpha * a**2)


def biaxial_parameter(dT_cr: float, a: float, h: float) -> float:
    """``N_cr a^2 / (pi^2 D)`` of an isotropic immovable plate buckling thermally at ``dT_cr``.

    Restrained uniform expansion gives the equal biaxial force
    ``N = E h alpha dT / (1 - nu)`` (exact for immovable edges: the membrane displacements
    vanish).
    """
    E, nu, alpha = ISOTROPIC["E1"], ISOTROPIC["nu12"], ISOTROPIC["alpha1"]
    N = E * h * alpha * dT_cr / (1 - nu)
    return N * a**2 / (math.pi**2 * _iso_D(h))


def classical_modes(n: int = 8) -> dict:
    """Frequency parameters of the isotropic square plate, SS and clamped, ``n x n``.

    Returns
    -------
    dict
        ``ss`` (modes 1-3) and ``clamped`` (modes 1-2): ``omega a^2 sqrt(rho h / D)``.
    """
    from solver.buckling import natural_modes
    from solver.model import build_model

    out = {}
    for bc, k in (("simply_supported", 3), ("clamped", 2)):
        model = build_model(isotropic_config(boundary=bc, nx=n, ny=n))
        out["ss" if bc == "simply_supported" else "clamped"] = natural_modes(
            model, 0.0, n=k).omega_nondim
    out["mesh"] = n
    return out


def classical_buckling(n: int = 8) -> dict:
    """Thermal buckling of isotropic plates: SS rectangle ``0.4 x 0.3`` and clamped square.

    Returns
    -------
    dict
        ``ss_rect`` (``dT_cr``, ``exact``, ``a, b, h``) and ``clamped_square``
        (``dT_cr`` and ``N_cr a^2 / (pi^2 D)``).
    """
    from solver.buckling import buckling_temperature
    from solver.model import build_model

    a, b, h = 0.4, 0.3, 1e-3
    r = buckling_temperature(build_model(isotropic_config(a, b, h, nx=n, ny=n)))
    rc = buckling_temperature(build_model(isotropic_config(0.3, 0.3, h, boundary="clamped",
                                                           nx=n, ny=n)))
    return {
        "ss_rect": {"a": a, "b": b, "h": h, "dT_cr": r.dT_cr if r.converged else float("nan"),
                    "exact": ss_rect_buckling_exact(a, b, h), "message": r.message},
        "clamped_square": {"a": 0.3, "h": h,
                           "dT_cr": rc.dT_cr if rc.converged else float("nan"),
                           "N_cr_param": (biaxial_parameter(rc.dT_cr, 0.3, h) if rc.converged
                                          else float("nan")), "message": rc.message},
        "mesh": n,
    }


def classical_flutter(n: int = 8, *, span_ratios: Sequence[float] = (10.0, 20.0),
                      ny_span: int = 2, n_modes_span: int = 10, tol: float = 0.01) -> dict:
    """Coalescence ``lambda_cr`` of isotropic SS and clamped squares and of a long SS panel.

    The 2-D (``b >> a``) value is approximated by SS panels with ``b/a`` in
    `span_ratios` at ``ny_span`` spanwise elements (the spanwise half-wave needs few), with
    ``n_modes_span`` modes in the criterion (the spanwise overtones ``(1, n)`` lie below
    mode ``(2, 1)``). The finite span adds ``2 (a/b)^2 m^2`` to the modal stiffness, a
    tension-like term: ``lambda_cr`` is linear in ``(a/b)^2`` to first order, and the two
    ratios give the extrapolation to ``b/a -> inf``.

    Returns
    -------
    dict
        ``ss``, ``clamped`` (``lambda_cr``, ``pair``, ``status``), ``span`` (list of
        ``{b_over_a, lambda_cr}``) and ``span_extrapolated``.
    """
    from solver.flutter import flutter_boundary
    from solver.model import build_model

    out: dict[str, Any] = {"mesh": n}
    for bc in ("simply_supported", "clamped"):
        r = flutter_boundary(build_model(isotropic_config(boundary=bc, nx=n, ny=n)), 0.0,
                             tol=tol, n_modes=4)
        out["ss" if bc == "simply_supported" else "clamped"] = {
            "lambda_cr": r.lambda_cr, "pair": list(r.pair) if r.pair else None,
            "status": r.status}
    span = []
    for ratio in span_ratios:
        model = build_model(isotropic_config(0.3, 0.3 * ratio, nx=n, ny=ny_span))
        r = flutter_boundary(model, 0.0, tol=tol, n_modes=n_modes_span)
        span.append({"b_over_a": float(ratio), "lambda_cr": r.lambda_cr, "status": r.status,
                     "ny": ny_span})
    out["span"] = span
    if len(span) >= 2:
        (r1, l1), (r2, l2) = ((1 / s["b_over_a"] ** 2, s["lambda_cr"]) for s in span[:2])
        out["span_extrapolated"] = l2 - (l1 - l2) * r2 / (r1 - r2)
    return out


def observed_order(n: Sequence[float], values: Sequence[float], exact: float | None = None
                   ) -> np.ndarray:
    """Observed convergence orders ``p`` of a mesh sequence (error ``~ C n^-p``).

    Parameters
    ----------
    n : sequence of float, shape (k,)
        Elements per side, increasing.
    values : sequence of float, shape (k,)
    exact : float, optional
        Known limit: ``p_i = log(e_i / e_{i+1}) / log(n_{i+1} / n_i)`` (k - 1 orders).
        Without it, each triple of consecutive meshes gives ``p`` from
        ``(v_1 - v_2) / (v_2 - v_3) = (n_1^-p - n_2^-p) / (n_2^-p - n_3^-p)`` (k - 2 orders).

    Returns
    -------
    ndarray
        NaN where the differences do not have one sign (non-monotone).
    """
    from scipy.optimize import brentq

    n = np.asarray(n, dtype=float)
    v = np.asarray(values, dtype=float)
    if exact is not None:
        e = np.abs(v - exact)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log(e[:-1] / e[1:]) / np.log(n[1:] / n[:-1])
    out = []
    for i in range(len(v) - 2):
        d1, d2 = v[i] - v[i + 1], v[i + 1] - v[i + 2]
        if d1 == 0 or d2 == 0 or np.sign(d1) != np.sign(d2):
            out.append(np.nan)
            continue
        ratio = d1 / d2
        n1, n2, n3 = n[i:i + 3]

        def f(p, n1=n1, n2=n2, n3=n3, ratio=ratio):
            return (n1**-p - n2**-p) / (n2**-p - n3**-p) - ratio

        try:
            out.append(brentq(f, 0.05, 30.0))
        except ValueError:
            out.append(np.nan)
    return np.array(out)


def refinement_study(modes_meshes: Sequence[int] = (2, 4, 8, 16),
                     flutter_meshes: Sequence[int] = (4, 6, 8), tol: float = 1e-3) -> dict:
    """Mesh convergence of frequencies and ``lambda_cr`` (isotropic SS square plate).

    Frequencies against the exact ``pi^2 (m^2 + n^2)``; ``lambda_cr`` (coalescence, lowest 4
    modes, bisected to `tol`) by the three-mesh order estimate of :func:`observed_order`.
    The BFS element is bicubic (complete to degree 3 in each direction): the eigenvalue
    error of a conforming plate element of degree ``k = 3`` is ``O(h^(2 (k + 1 - m)))`` with
    ``m = 2``, i.e. order 4 in ``h``.

    Returns
    -------
    dict
        ``modes``: ``{n, values (k, 3), exact (3,), orders (k-1, 3)}``;
        ``flutter``: ``{n, lambda_cr, orders}``.
    """
    from solver.buckling import natural_modes
    from solver.flutter import flutter_boundary
    from solver.model import build_model

    exact = math.pi**2 * np.array([2.0, 5.0, 8.0])
    vals = []
    for n in modes_meshes:
        om = natural_modes(build_model(isotropic_config(nx=n, ny=n)), 0.0, n=4).omega_nondim
        vals.append([om[0], om[1], om[3]])  # modes (1,1), (1,2), (2,2)
    vals = np.array(vals)
    orders = np.column_stack([observed_order(modes_meshes, vals[:, j], exact[j])
                              for j in range(3)])
    lam = []
    for n in flutter_meshes:
        r = flutter_boundary(build_model(isotropic_config(nx=n, ny=n)), 0.0, tol=tol, n_modes=4)
        lam.append(r.lambda_cr)
    return {"modes": {"n": list(modes_meshes), "labels": ["(1,1)", "(1,2)", "(2,2)"],
                      "values": vals, "exact": exact, "orders": orders},
            "flutter": {"n": list(flutter_meshes), "lambda_cr": np.array(lam),
                        "orders": observed_order(flutter_meshes, lam), "tol": tol}}


def newmark_energy_drift(*, n_modes: int = 4, steps_per_period: int = 64,
                         periods: int = 1000, amplitudes: Sequence[float] = (1e-3, 1.0)
                         ) -> dict:
    """Energy drift of the Newmark integrator without aerodynamics or damping.

    The cubic ROM (:mod:`solver.rom`) of the isotropic SS square plate (8 x 8, `n_modes`
    modes, ``dT = 0``) is released from rest at ``w/h`` = each of `amplitudes` at the centre
    (mode 1, plus 30 % of mode 2) and integrated over `periods` periods of mode 1 with
    ``lambda = 0, c = 0``. Average acceleration is exactly conservative for a linear system
    (the small amplitude); for the cubic restoring force the trapezoidal rule is not, and
    the energy error is bounded and ``O(dt^2)`` (the large amplitude, reported only).

    Returns
    -------
    dict
        ``available`` (False when :mod:`solver.rom.integrator` is missing), and per
        amplitude ``max_rel_error``, ``end_rel_error``, ``status``, ``steps``.
    """
    try:
        from solver.rom.integrator import integrate
        from solver.rom.reduce import reduce_model
    except ImportError as exc:  # pragma: no cover - depends on the ROM package
        return {"available": False, "message": f"solver.rom.integrator not importable: {exc}"}
    rom = reduce_model(isotropic_config(nx=8, ny=8), n_modes=n_modes, dT_grid=[0.0], cache=False)
    system = rom.cubic_system()
    omega1 = float(rom.basis_info["omega_nondim"][0])
    period = 2 * math.pi / omega1
    dt = period / steps_per_period
    n_steps = steps_per_period * periods
    runs = []
    for amp in amplitudes:
        q0 = np.zeros(rom.N)
        q0[0] = amp / rom.w_center[0]
        if rom.N > 1:
            q0[1] = 0.3 * q0[0]
        v0 = np.zeros(rom.N)
        res = integrate(system, q0, v0, T=0.0, dt=dt, n_steps=n_steps, lam=0.0, c=0.0,
                        record_every=steps_per_period, tol=1e-12)
        E = np.asarray(system.total_energy(res.q_recorded, res.v_recorded, 0.0))
        err = np.abs(E - E[0]) / abs(E[0])
        runs.append({"amplitude_w_over_h": amp, "status": res.status,
                     "steps": int(res.steps_done), "max_rel_error": float(np.max(err)),
                     "end_rel_error": float(err[-1]),
                     "newton_iterations_mean": res.newton_iterations_mean})
    return {"available": True, "n_modes": n_modes, "steps_per_period": steps_per_period,
            "periods": periods, "dt": dt, "runs": runs}


# ======================================================================================
# Trend checks
# ======================================================================================
def crossing(x: Sequence[float], y: Sequence[float]) -> float:
    """First ``x`` where ``y`` changes sign (linear interpolation), NaN if none."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    for i in range(len(y) - 1):
        if y[i] == 0.0 and i > 0:
            return float(x[i])
        if y[i] * y[i + 1] < 0:
            return float(x[i] - y[i] * (x[i + 1] - x[i]) / (y[i + 1] - y[i]))
    return float("nan")


def refine_crossing(source, dT_lo: float, dT_hi: float, xtol: float = 0.01) -> float:
    """``dT`` where the centre deflection ``w(a/2, b/2)`` changes sign, by Brent's method.

    Each evaluation continues the static state from ``dT = 0``; the bracket
    ``[dT_lo, dT_hi]`` must contain one sign change.
    """
    from scipy.optimize import brentq

    model = _model(source)
    st_lo = _static_at(model, dT_lo)
    if not st_lo.converged:
        return float("nan")
    from solver.static import solve_static

    def wc(t):
        st = solve_static(model, t, W0=st_lo.W)
        if not st.converged:
            st = _static_at(model, t)
        return st.w_center_over_h

    try:
        return float(brentq(wc, dT_lo, dT_hi, xtol=xtol))
    except ValueError:
        return float("nan")


def check_fig4_shape(dT, wmax) -> Check:
    """Fig. 4 shape: ``w/h`` starts at 0, grows monotonically without a bifurcation (a
    curved panel deflects from the first degree), and flattens (concave) at high ``dT``.

    Criteria: ``w(0) = 0``; all increments ``> 0``; ``w > 0.01 h`` at the first ``dT > 0``;
    mean second difference over the upper half of the grid ``< 0``.
    """
    dT = np.asarray(dT, float)
    w = np.asarray(wmax, float)
    if not np.all(np.isfinite(w)):
        return Check("fail", "static path did not converge everywhere", "converged path",
                     "Newton failed at some dT", {})
    d = np.diff(w)
    half = len(w) // 2
    d2 = np.diff(w[half:], 2) if len(w) - half >= 3 else np.array([np.nan])
    ok = {"starts_at_zero": bool(abs(w[0]) < 1e-9), "monotone": bool(np.all(d > 0)),
          "no_bifurcation": bool(w[1] > 0.01), "concave_upper_half": bool(np.mean(d2) < 0)}
    comp = (f"w/h = {w[1]:.3f} at {dT[1]:g} C, {w[len(w) // 2]:.3f} at {dT[len(w) // 2]:g} C, "
            f"{w[-1]:.3f} at {dT[-1]:g} C")
    passed = all(ok.values())
    note = "" if passed else "failed: " + ", ".join(k for k, v in ok.items() if not v)
    return Check("pass" if passed else "fail", comp,
                 "w(0) = 0, monotone increase, w > 0.01 h at the first step (no bifurcation), "
                 "concave over the upper half of the dT range", note, ok)


def check_shells_no_buckling(dT, w_plate, w_shell1, w_shell3, high_dT: float = 80.0) -> Check:
    """Fig. 5: curved panels deflect from the first heating step (no bifurcation) and, at
    high ``dT``, the deflection decreases with ``H/h`` (plate > H/h = 1 > H/h = 3).

    Criteria: at the first ``dT > 0``, the shells' ``|w|/h > 0.01`` while the plate's
    ``< 1e-6``; at every grid ``dT >= high_dT``, ``w_plate > w_1 > w_3``.
    """
    dT = np.asarray(dT, float)
    wp, w1, w3 = (np.asarray(v, float) for v in (w_plate, w_shell1, w_shell3))
    first = 1
    prompt = bool(abs(w1[first]) > 0.01 and abs(w3[first]) > 0.01 and abs(wp[first]) < 1e-6)
    hi = dT >= high_dT
    ordered = bool(np.any(hi) and np.all((wp[hi] > w1[hi]) & (w1[hi] > w3[hi])))
    k = len(dT) - 1
    comp = (f"at {dT[first]:g} C: w/h = {wp[first]:.2g} (plate), {w1[first]:.3f} (H/h=1), "
            f"{w3[first]:.3f} (H/h=3); at {dT[k]:g} C: {wp[k]:.3f}, {w1[k]:.3f}, {w3[k]:.3f}")
    passed = prompt and ordered
    note = "" if passed else ("shells do not deflect promptly" if not prompt
                              else f"deflection not decreasing with H/h for dT >= {high_dT:g} C")
    return Check("pass" if passed else "fail", comp,
                 f"prompt shell deflection at the first step (> 0.01 h, plate < 1e-6 h); "
                 f"w(plate) > w(H/h=1) > w(H/h=3) for dT >= {high_dT:g} C", note,
                 {"prompt": prompt, "ordered_at_high_dT": ordered})


def check_smahc_crossover(dT, w1, w3, x1: float, x3: float, target: float = 103.0,
                          rtol: float = 0.05) -> Check:
    """Fig. 6: inward (``w_center < 0``) below the crossover, outward above; crossover
    within ``rtol`` of ``target``; H/h = 3 deflects more than H/h = 1 below it.

    Parameters
    ----------
    dT : sequence, shape (m,)
    w1, w3 : sequence, shape (m,)
        Centre deflections ``w/h`` of the SMAHC shells H/h = 1 and 3.
    x1, x3 : float
        Their sign-change temperatures (C), refined.
    """
    dT = np.asarray(dT, float)
    w1, w3 = np.asarray(w1, float), np.asarray(w3, float)
    xs = np.array([_f(x1), _f(x3)])
    found = bool(np.all(np.isfinite(xs)))
    cross_ok = bool(found and np.all(np.abs(xs - target) <= rtol * target))
    if found:
        below = (dT > 0) & (dT < min(xs.min(), target))
        above = dT > max(xs.max(), target)
    else:
        below = above = np.zeros(dT.shape, dtype=bool)
    inward = bool(np.any(below) and np.all(w1[below] < 0) and np.all(w3[below] < 0))
    outward = bool(np.any(above) and np.all(w1[above] > 0) and np.all(w3[above] > 0))
    # both deflections vanish at the (common) crossover: compare away from it
    away = below & (dT <= 0.9 * (xs.min() if found else 0.0))
    more = bool(np.any(away) and np.all(np.abs(w3[away]) > np.abs(w1[away]))
                and np.min(w3[below]) < np.min(w1[below]))
    passed = cross_ok and inward and outward and more
    comp = f"crossover {xs[0]:.1f} C (H/h=1), {xs[1]:.1f} C (H/h=3)"
    if np.any(below):
        j = int(np.flatnonzero(below)[len(np.flatnonzero(below)) // 2])
        comp += f"; at {dT[j]:g} C w/h = {w1[j]:.3f} (H/h=1), {w3[j]:.3f} (H/h=3)"
    fails = [k for k, v in (("crossover", cross_ok), ("inward below", inward),
                            ("outward above", outward), ("H/h=3 deeper", more)) if not v]
    if np.any(below):
        comp += (f"; inward peak {np.min(w1[below]):.3f} (H/h=1), {np.min(w3[below]):.3f} "
                 "(H/h=3)")
    return Check("pass" if passed else "fail", comp,
                 f"w_center < 0 below and > 0 above the crossover, crossover within "
                 f"{rtol:.0%} of {target:g} C; |w(H/h=3)| > |w(H/h=1)| at every grid dT up to "
                 f"0.9 x the crossover (both vanish at it) and a deeper inward peak",
                 "" if passed else "failed: " + ", ".join(fails),
                 {"crossover_1": xs[0], "crossover_3": xs[1], "inward": inward, "outward": outward,
                  "H3_deeper_below": more, "crossover_within_tol": cross_ok})


def check_plate_boundary_trend(dT, lam, status, dT_cr: float, fail_target: float = 45.0,
                               fail_tol: float = 5.0, static_limit=None) -> Check:
    """Fig. 10, composite plate: ``lambda_cr`` decreases from ``dT = 0`` (up to the
    buckling temperature) and the static Newton first fails within ``fail_tol`` of
    ``fail_target``.

    Parameters
    ----------
    dT, lam, status : sequences, shape (m,)
        The boundary series.
    dT_cr : float
        Buckling temperature rise of the plate (C).
    fail_target, fail_tol : float
        The paper's 45 C and the tolerance of "near" (C).
    static_limit : sequence, shape (m,), optional
        ``lambda_static_limit`` per point (where the aerostatic branch ended).
    """
    dT = np.asarray(dT, float)
    lam = np.asarray(lam, float)
    pre = (dT <= dT_cr) & np.isfinite(lam)
    dec = bool(np.count_nonzero(pre) >= 2 and np.all(np.diff(lam[pre]) < 0))
    lim = (np.full(len(dT), np.nan) if static_limit is None
           else np.asarray(static_limit, dtype=float))
    failed = [i for i, s in enumerate(status) if s == "static_not_converged"]
    first = float(dT[failed[0]]) if failed else float("nan")
    fail_ok = bool(np.isfinite(first) and abs(first - fail_target) <= fail_tol)
    comp = (", ".join(f"{t:g}: {v:.0f}" for t, v in zip(dT[pre], lam[pre], strict=True))
            + f"; first static failure at dT = {first:g} C")
    if failed and np.isfinite(lim[failed[0]]):
        comp += f" (aerostatic branch ends at lambda = {lim[failed[0]]:.1f})"
    note = ""
    if not fail_ok:
        prev = dT[failed[0] - 1] if failed and failed[0] > 0 else float("nan")
        where = (f"between {prev:g} and {first:g} C (grid)" if np.isfinite(first)
                 else "nowhere on the grid")
        why = ("the postbuckled aerostatic branch folds (no stable state beyond "
               "lambda_static_limit: snap-through) below any flutter boundary"
               if failed and np.isfinite(lim[failed[0]])
               else "Newton did not converge at lambda = 0")
        note = f"the static state first fails {where}, not near 45 C: {why}"
    if not dec:
        note = "lambda_cr does not decrease up to the buckling temperature; " + note
    passed = dec and fail_ok
    return Check("pass" if passed else "fail", comp,
                 f"lambda_cr strictly decreasing for dT <= dT_cr = {dT_cr:.1f} C; first "
                 f"static_not_converged within {fail_tol:g} C of {fail_target:g} C", note,
                 {"decreasing_below_dT_cr": dec, "first_static_failure": first})


def check_smahc_flutter_trend(plate: Mapping, smahc: Sequence[Mapping], shells: Mapping,
                              dT_lo: float, dT_hi: float, factor: float = 1.5) -> Check:
    """Figs. 10-11: SMAHC boundaries far above the composite ones at elevated ``dT``, and
    larger ``H/h`` more stable.

    Parameters
    ----------
    plate : Mapping
        Composite plate series (``dT``, ``lambda_cr``, ``status``).
    smahc : sequence of Mapping
        SMAHC plate series (3 % and 5 % prestrain).
    shells : Mapping
        ``{"composite": (H/h=1 series, H/h=3 series), "smahc": (...)}``.
    dT_lo, dT_hi : float
        The elevated range: above the composite plate's buckling temperature and up to the
        SMAHC plate's (where the SMA tension acts; above it both plates are postbuckled).
    factor : float
        "Far above": ``lambda_SMAHC >= factor * lambda_composite`` where the composite has a
        boundary, or the composite has no static state / no boundary there.

    Criteria: part A over every common grid ``dT`` in ``(dT_lo, dT_hi]``; part B at every
    common ``dT`` where both shells have a boundary: ``lambda(H/h=3) > lambda(H/h=1)``.
    """
    def series(s):
        lam = np.asarray(s["lambda_cr"], dtype=float).tolist()
        pts = zip(lam, s["status"], strict=True)
        return dict(zip(np.asarray(s["dT"], dtype=float).tolist(), pts, strict=True))

    p = series(plate)
    a_ok, ratios = True, []
    for s in smahc:
        for t, (lam_s, _) in series(s).items():
            if not (dT_lo < t <= dT_hi) or t not in p:
                continue
            lam_p, st_p = p[t]
            if not np.isfinite(lam_s):
                a_ok = False
                ratios.append((t, float("nan")))
            elif np.isfinite(lam_p):
                ratios.append((t, lam_s / lam_p))
                a_ok &= lam_s >= factor * lam_p
            else:
                ratios.append((t, float("inf")))  # composite: no static state / boundary
    b_res = {}
    for kind, (s1, s3) in shells.items():
        d1, d3 = series(s1), series(s3)
        common = [t for t in d1 if t in d3 and np.isfinite(d1[t][0]) and np.isfinite(d3[t][0])]
        wins = [t for t in common if d3[t][0] > d1[t][0]]
        b_res[kind] = (len(wins), len(common), [t for t in common if t not in wins])
    b_ok = all(w == c and c > 0 for w, c, _ in b_res.values())
    finite = [r for _, r in ratios if np.isfinite(r)]
    n_none = sum(1 for _, r in ratios if r == float("inf"))
    comp = f"{len(ratios)} SMAHC-composite comparisons in ({dT_lo:.1f}, {dT_hi:.1f}] C: "
    comp += (f"ratio min {min(finite):.2f}" if finite else "no composite boundary")
    comp += f", composite without a boundary at {n_none}"
    comp += "; H/h=3 > H/h=1 at " + ", ".join(f"{w}/{c} dT ({k})" for k, (w, c, _) in b_res.items())
    notes = []
    if not a_ok:
        notes.append(f"SMAHC not >= {factor:g}x composite everywhere in the elevated range")
    for k, (w, c, bad) in b_res.items():
        if w != c:
            notes.append(f"{k}: H/h=3 below H/h=1 at dT = " + ", ".join(f"{t:g}" for t in bad))
    passed = a_ok and b_ok
    return Check("pass" if passed else "fail", comp,
                 f"A: lambda_SMAHC >= {factor:g} lambda_composite (or composite without a "
                 f"boundary) for {dT_lo:.1f} < dT <= {dT_hi:.1f} C; B: lambda(H/h=3) > "
                 f"lambda(H/h=1) at every common dT", "; ".join(notes),
                 {"A_far_above": a_ok, "B_larger_H_more_stable": b_ok,
                  "ratios": [[t, r] for t, r in ratios],
                  "B": {k: {"wins": w, "common": c, "exceptions": bad}
                        for k, (w, c, bad) in b_res.items()}})


# ======================================================================================
# Jobs and the run
# ======================================================================================
@dataclass(frozen=True)
class _Job:
    name: str
    stage: str
    func: str
    kwargs: dict
    units: int = 1


_P = "preset"
_FIG10 = {
    "fig10_plate": ({_P: "paper-plate"}, "composite plate"),
    "fig10_smahc3": ({_P: "paper-smahc-plate"}, "SMAHC plate, 3 % prestrain"),
    "fig10_smahc5": ({_P: "paper-smahc-plate", "overrides": {"sma.prestrain": 0.05}},
                     "SMAHC plate, 5 % prestrain"),
}
_FIG11 = {
    "fig11_shell1": ({_P: "paper-shell-1"}, "composite shell H/h = 1"),
    "fig11_shell3": ({_P: "paper-shell-3"}, "composite shell H/h = 3"),
    "fig11_smahc_shell1": ({_P: "paper-smahc-shell-1"}, "SMAHC shell H/h = 1"),
    "fig11_smahc_shell3": ({_P: "paper-smahc-shell-3"}, "SMAHC shell H/h = 3"),
}


def plan_jobs(settings: ReproduceSettings, stages: Sequence[str]) -> list[_Job]:
    """The jobs of the selected stages (independent of each other; any order)."""
    s = settings
    fk = s.flutter_kw
    jobs: list[_Job] = []
    want = set(stages)
    if "classical" in want:
        jobs += [_Job("classical_modes", "classical", "classical_modes", {}),
                 _Job("classical_buckling", "classical", "classical_buckling", {}),
                 _Job("classical_flutter", "classical", "classical_flutter", {})]
    if "refinement" in want:
        jobs.append(_Job("refinement", "refinement", "refinement_study",
                         {"modes_meshes": s.refine_modes_meshes,
                          "flutter_meshes": s.refine_flutter_meshes, "tol": s.refine_tol}))
    if "newmark" in want:
        jobs.append(_Job("newmark", "newmark", "newmark_energy_drift",
                         {"steps_per_period": s.newmark_steps_per_period,
                          "periods": s.newmark_periods}))
    if "buckling" in want:
        jobs.append(_Job("paper_buckling", "buckling", "_paper_buckling", {}))
    # issue 21: the certified ROM on the validation family (level full, or asked for)
    if "romfamily" in want and not (s.level == "quick" and want == set(STAGES)):
        from solver.rom.family import family_cases

        jobs += [_Job(f"romfamily_{i:02d}", "romfamily", "_rom_family_job", {"index": i}, 2)
                 for i in range(len(family_cases()))]
    if "fig4" in want:
        jobs.append(_Job("fig4", "fig4", "_static_job",
                         {"spec": {_P: "fig4-shell"}, "dTs": s.dT_fig4, "label": "fig4-shell"}))
    if "fig5" in want:
        for name, preset in (("plate", "paper-plate"), ("shell1", "paper-shell-1"),
                             ("shell3", "paper-shell-3")):
            jobs.append(_Job(f"fig5_{name}", "fig5", "_static_job",
                             {"spec": {_P: preset}, "dTs": s.dT_fig5, "label": preset}))
    if "fig6" in want:
        jobs.append(_Job("fig6", "fig6", "_fig6_job", {"dTs": s.dT_fig6}))
    if "fig7" in want:
        jobs.append(_Job("fig7", "fig7", "_fig7_job",
                         {"n_lambda": s.n_lambda_fig7, "flutter_kw": fk}))
    if "fig9" in want:
        jobs.append(_Job("fig9", "fig9", "_fig9_job",
                         {"n_lambda": s.n_lambda_fig9, "flutter_kw": fk}))
    for stage, table, grid_of in (("fig10", _FIG10, lambda k: s.dT_plate if k == "fig10_plate"
                                   else s.dT_boundary),
                                  ("fig11", _FIG11, lambda k: s.dT_boundary)):
        if stage in want:
            for name, (spec, label) in table.items():
                dts = grid_of(name)
                jobs.append(_Job(name, stage, "_boundary_job",
                                 {"spec": spec, "dTs": dts, "label": label, "flutter_kw": fk},
                                 units=len(dts)))
    if "shell563" in want:
        fk563 = {k: v for k, v in fk.items() if k != "criterion"}
        jobs.append(_Job("shell563", "shell563", "_shell563_job",
                         {"meshes": s.shell563_meshes, "min_meshes": s.shell563_min_meshes,
                          "rel_change": s.shell563_rel_change,
                          "bilinear_meshes": s.shell563_bilinear_meshes,
                          "flutter_kw": fk563}, units=4))
    return jobs


def _static_job(spec, dTs, label):
    return static_series(spec, dTs, label, spec).to_dict()


def _boundary_job(spec, dTs, label, flutter_kw):
    return boundary_series(spec, dTs, label=label, spec=spec, **flutter_kw).to_dict()


def _paper_buckling():
    from solver.buckling import buckling_temperature
    from solver.model import build_model

    out = {}
    for key, preset in (("plate", "paper-plate"), ("smahc_plate", "paper-smahc-plate")):
        r = buckling_temperature(build_model(preset))
        out[key] = {"preset": preset, "dT_cr": r.dT_cr if r.converged else float("nan"),
                    "converged": r.converged, "message": r.message}
    return out


def _fig6_job(dTs):
    out = {}
    for key, preset in (("plate", "paper-smahc-plate"), ("shell1", "paper-smahc-shell-1"),
                        ("shell3", "paper-smahc-shell-3")):
        ser = static_series({_P: preset}, dTs, preset, {_P: preset}).to_dict()
        if key != "plate":
            x = crossing(ser["dT"], ser["w_center_over_h"])
            if np.isfinite(x):
                d = np.asarray(ser["dT"])
                lo = float(d[d <= x].max())
                hi = float(d[d >= x].min())
                x = refine_crossing({_P: preset}, lo, hi) if hi > lo else x
            ser["crossover_dT"] = x
        out[key] = ser
    return out


def _fig7_job(n_lambda, flutter_kw, dT=20.0):
    from solver.model import build_model

    spec = {_P: "paper-shell-1"}
    model = build_model(make_config(spec))
    st = _static_at(model, dT)
    from solver.flutter import flutter_boundary

    r = flutter_boundary(model, dT, W0=st.W, **flutter_kw) if st.converged else None
    top = r.lambda_cr if r is not None and np.isfinite(r.lambda_cr) else 500.0
    top = 10.0 * math.floor(0.95 * top / 10.0)
    lams = np.linspace(0.0, top, n_lambda)
    out = centreline_deflections(model, dT, lams)
    out["lambda_cr_at_dT"] = r.lambda_cr if r is not None else float("nan")
    out["config"] = spec
    return out


def _fig9_job(n_lambda, flutter_kw):
    kw = {k: v for k, v in flutter_kw.items() if k != "n_modes"}
    out = coalescence_curve({_P: "paper-shell-1"}, 0.0, n_modes=flutter_kw["n_modes"],
                            n_lambda=n_lambda, flutter_kw=kw)
    out["config"] = {_P: "paper-shell-1"}
    return out


def _shell563_job(meshes, min_meshes, rel_change, bilinear_meshes, flutter_kw):
    return membrane_locking_study({_P: "paper-shell-1"}, 0.0, meshes=meshes,
                                  min_meshes=min_meshes, rel_change=rel_change,
                                  bilinear_meshes=bilinear_meshes, flutter_kw=flutter_kw)


def _rom_family_job(**kw):
    from solver.rom.family import family_job

    return family_job(**kw)


def _run_job(job: _Job) -> tuple[str, Any, float]:
    """Run one job (top level: picklable for the process pool)."""
    from solver.io import to_jsonable

    t0 = time.perf_counter()
    fn = globals()[job.func]
    try:
        out = to_jsonable(fn(**job.kwargs))
    except Exception as exc:  # reported in the rows, never as a number
        import traceback

        out = {"error": f"{type(exc).__name__}: {exc}",
               "traceback": traceback.format_exc(limit=6)}
    return job.name, out, time.perf_counter() - t0


def _worker_init():
    limit_blas_threads(1)


def normalise_stages(only: Sequence[str] | None) -> tuple[str, ...]:
    """Validated stage names (aliases resolved), in :data:`STAGES` order.

    Raises
    ------
    solver.errors.SmahcInputError
        For an unknown stage.
    """
    from solver.errors import SmahcInputError

    if not only:
        return STAGES
    want = set()
    for s in only:
        s = _STAGE_ALIASES.get(s.strip(), s.strip())
        if s not in STAGES:
            raise SmahcInputError("--only", f"unknown stage {s!r} (known: {', '.join(STAGES)}, "
                                  "fig8)")
        want.add(s)
    return tuple(s for s in STAGES if s in want)


def run_reproduction(settings: ReproduceSettings, only: Sequence[str] | None = None, *,
                     progress: Callable[[int, str], None] | None = None) -> ReproduceResult:
    """Run the selected stages and evaluate every target row.

    Parameters
    ----------
    settings : ReproduceSettings
    only : sequence of str, optional
        Stages to run (:data:`STAGES`, ``fig8`` = ``fig7``); default all (at level
        ``quick``, all but ``romfamily``: the certified-ROM family of issue 21 runs at
        level ``full`` or when named).
    progress : callable, optional
        ``progress(units_done, job_name)`` after each job; the total is
        ``sum(job.units for job in plan_jobs(...))``.

    Returns
    -------
    ReproduceResult

    Notes
    -----
    With ``settings.jobs <= 1`` the jobs run in this process, whose BLAS threads are capped
    at 1 (:func:`limit_blas_threads`); otherwise in a ``spawn`` process pool (the caller's
    main module must be import-safe: ``if __name__ == "__main__":``). A job that raises
    is recorded in ``errors`` and its rows are ``"error"``; the other jobs complete.
    """
    stages = normalise_stages(only)
    jobs = plan_jobs(settings, stages)
    data: dict[str, Any] = {}
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    units = {j.name: j.units for j in jobs}
    if settings.jobs <= 1 or len(jobs) <= 1:
        limit_blas_threads(1)
        for job in jobs:
            name, out, dt = _run_job(job)
            data[name], timings[name] = out, dt
            if progress is not None:
                progress(units[name], name)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # heaviest first keeps the pool busy to the end
        order = sorted(jobs, key=lambda j: -j.units)
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=settings.jobs, mp_context=ctx,
                                 initializer=_worker_init) as pool:
            futs = [pool.submit(_run_job, j) for j in order]
            for fut in as_completed(futs):
                name, out, dt = fut.result()
                data[name], timings[name] = out, dt
                if progress is not None:
                    progress(units[name], name)
    timings["total"] = time.perf_counter() - t0
    stage_of = {j.name: j.stage for j in jobs}
    errors = {k: v for k, v in data.items() if isinstance(v, dict) and "error" in v}
    good = {k: v for k, v in data.items() if k not in errors}
    failed = {stage_of[k]: f"{k}: {v['error']}" for k, v in errors.items()}
    rows = evaluate_rows(good, stages, failed)
    return ReproduceResult(settings, stages, good, tuple(rows), timings, errors)


# ======================================================================================
# Row evaluation
# ======================================================================================
def _f(x) -> float:
    """A float from a JSON value (None -> NaN)."""
    return float("nan") if x is None else float(x)


def _rel(x: float, ref: float) -> float:
    return (_f(x) - ref) / ref


def _pct(x: float) -> str:
    return f"{100 * x:+.2f} %"


def _within(value: float, ref: float, tol: float) -> str:
    value = _f(value)
    return "pass" if np.isfinite(value) and abs(_rel(value, ref)) <= tol else "fail"


def _row_checks(data: Mapping[str, Any]) -> dict[str, Check]:
    out: dict[str, Check] = {}
    cm = data.get("classical_modes")
    if cm is not None:
        ss = np.asarray(cm["ss"])
        ex = math.pi**2 * np.array([2.0, 5.0, 5.0])
        err = ss / ex - 1
        out["ss-modes"] = Check(
            "pass" if np.all(np.abs(err) <= 0.005) else "fail",
            ", ".join(f"{v:.3f}" for v in ss) + " (" + ", ".join(_pct(e) for e in err) + ")",
            "|error| <= 0.5 % each, 8 x 8", values={"omega_nondim": ss, "exact": ex})
        cl = np.asarray(cm["clamped"])
        ref = np.array([35.99, 73.39])
        err = cl / ref - 1
        out["clamped-modes"] = Check(
            "pass" if np.all(np.abs(err) <= 0.005) else "fail",
            ", ".join(f"{v:.3f}" for v in cl) + " (" + ", ".join(_pct(e) for e in err) + ")",
            "|error| <= 0.5 % each, 8 x 8", values={"omega_nondim": cl, "reference": ref})
    cb = data.get("classical_buckling")
    if cb is not None:
        r = cb["ss_rect"]
        e = _rel(_f(r["dT_cr"]), r["exact"])
        out["ss-rect-buckling"] = Check(
            _within(_f(r["dT_cr"]), r["exact"], 0.01),
            f"{_f(r['dT_cr']):.5f} C vs exact {_f(r['exact']):.5f} C ({_pct(e)}), "
            f"a x b x h = {r['a']:g} x {r['b']:g} x {r['h']:g} m",
            "|error| <= 1 %, 8 x 8", values=r)
        c = cb["clamped_square"]
        out["clamped-biaxial"] = Check(
            _within(_f(c["N_cr_param"]), 5.30, 0.01),
            f"{_f(c['N_cr_param']):.4f} ({_pct(_rel(_f(c['N_cr_param']), 5.30))}; thermal dT_cr = "
            f"{_f(c['dT_cr']):.4f} C, N = E h alpha dT / (1 - nu))", "|error| <= 1 %, 8 x 8",
            values=c)
    cf = data.get("classical_flutter")
    if cf is not None:
        v = _f(cf["ss"]["lambda_cr"])
        out["ss-flutter"] = Check(_within(v, 512.6, 0.01), f"{v:.2f} ({_pct(_rel(v, 512.6))})",
                                  "|error| <= 1 %, 8 x 8, lowest 4 modes, mu/M = 0",
                                  values=cf["ss"])
        v = _f(cf["clamped"]["lambda_cr"])
        out["clamped-flutter"] = Check(_within(v, 850.0, 0.015),
                                       f"{v:.2f} ({_pct(_rel(v, 850.0))})",
                                       "|error| <= 1.5 % of 850, 8 x 8", values=cf["clamped"])
        sp = cf["span"][0]
        ext = _f(cf.get("span_extrapolated"))
        v = _f(sp["lambda_cr"])
        out["2d-flutter"] = Check(
            _within(v, 343.3, 0.01),
            f"{v:.2f} at b/a = {sp['b_over_a']:g} ({_pct(_rel(v, 343.3))});"
            f" extrapolated to b/a -> inf: {ext:.2f} ({_pct(_rel(ext, 343.3))})",
            f"|error| <= 1 % at b/a = {sp['b_over_a']:g} (8 x {sp['ny']} elements)",
            values={"span": cf["span"], "extrapolated": ext})
    rf = data.get("refinement")
    if rf is not None:
        vals = np.asarray(rf["modes"]["values"], float)
        ords = np.asarray(rf["modes"]["orders"], float)
        mono_f = bool(np.all(np.diff(vals, axis=0) < 0))
        ord_f = ords[1:] if len(ords) > 1 else ords  # asymptotic range: drop the coarsest pair
        ok_f = bool(np.all((ord_f >= 3.5) & (ord_f <= 4.5)))
        lam = np.asarray(rf["flutter"]["lambda_cr"], float)
        lo = np.asarray(rf["flutter"]["orders"], float)
        mono_l = bool(np.all(np.diff(lam) > 0))
        ok_l = bool(len(lo) > 0 and np.all((lo >= 3.0) & (lo <= 5.0)))
        passed = mono_f and ok_f and mono_l and ok_l
        comp = (f"frequency orders {', '.join(f'{o:.2f}' for o in ord_f.ravel())} "
                f"(n = {rf['modes']['n'][1:]}); lambda_cr "
                + ", ".join(f"{v:.3f}" for v in lam) + f" (n = {rf['flutter']['n']}), orders "
                + ", ".join(f"{o:.2f}" for o in lo))
        notes = [k for k, v in (("frequencies not monotone", mono_f), ("frequency order", ok_f),
                                ("lambda_cr not monotone", mono_l), ("lambda_cr order", ok_l))
                 if not v]
        out["refinement"] = Check(
            "pass" if passed else "fail", comp,
            "isotropic SS square: frequencies decrease monotonically (conforming) with observed "
            "order in [3.5, 4.5] (h^4 for the bicubic BFS element) over n >= 4; lambda_cr "
            "increases monotonically with three-mesh order in [3, 5]", "; ".join(notes),
            values={"frequency_orders": ord_f, "lambda_orders": lo})
    nm = data.get("newmark")
    if nm is not None:
        if not nm.get("available"):
            out["newmark"] = Check("not available", "not available", "",
                                   nm.get("message", "solver.rom.integrator missing"))
        else:
            lin, *rest = nm["runs"]
            ok = lin["status"] == "ok" and lin["max_rel_error"] < 1e-6
            comp = (f"max |E - E0|/E0 = {lin['max_rel_error']:.2e} at w/h = "
                    f"{lin['amplitude_w_over_h']:g} ({nm['periods']} periods, "
                    f"{nm['steps_per_period']} steps/period)")
            if rest:
                comp += (f"; {rest[0]['max_rel_error']:.2e} at w/h = "
                         f"{rest[0]['amplitude_w_over_h']:g} (cubic ROM: bounded O(dt^2) error, "
                         "not a drift)")
            out["newmark"] = Check("pass" if ok else "fail", comp,
                                   "max relative energy error < 1e-6 over 1,000 periods in the "
                                   "linear range (4-mode ROM, lambda = 0, c = 0)",
                                   "" if ok else "energy not conserved to 1e-6", values=nm)
    pb = data.get("paper_buckling")
    if pb is not None:
        v = _f(pb["plate"]["dT_cr"])
        out["plate-buckling"] = Check(_within(v, 22.5, 0.03), f"{v:.2f} C ({_pct(_rel(v, 22.5))})",
                                      "|error| <= 3 %, paper-plate 8 x 8", values=pb["plate"])
        v = _f(pb["smahc_plate"]["dT_cr"])
        out["smahc-plate-buckling"] = Check(
            _within(v, 137.0, 0.05), f"{v:.2f} C ({_pct(_rel(v, 137.0))})",
            "|error| <= 5 %, paper-smahc-plate 8 x 8", values=pb["smahc_plate"])
    f10 = data.get("fig10_plate")
    if f10 is not None and pb is not None:
        c = check_plate_boundary_trend(f10["dT"], f10["lambda_cr"], f10["status"],
                                       _f(pb["plate"]["dT_cr"]),
                                       static_limit=f10.get("lambda_static_limit"))
        bs = [t for t, b in zip(f10["dT"], f10["branch_switch"], strict=True) if b]
        if bs:
            c = Check(c.outcome, c.computed + "; branch-switch points at dT = "
                      + ", ".join(f"{t:g}" for t in bs), c.criterion,
                      (c.note + "; " if c.note else "") + "there the aerostatic postbuckled "
                      "branch rejoins the flat state below the boundary",
                      c.values)
        out["plate-flutter-trend"] = c
    s563 = data.get("shell563")
    if s563 is not None:
        paper = _f(s563["paper"]["lambda_cr"])
        conv = _f(s563["lambda_converged"])
        bic = s563["bicubic"]
        comp = (f"8 x 8 bilinear (paper's): {paper:.1f} ({_pct(_rel(paper, PAPER_563))} vs 563); "
                "bicubic " + ", ".join(f"{r['n']}x{r['n']}: {_f(r['lambda_cr']):.1f}" for r in bic)
                + f" -> converged {conv:.1f} ({_pct(_rel(conv, PAPER_563))} vs 563)")
        if s563["bilinear"]:
            comp += "; bilinear " + ", ".join(f"{r['n']}x{r['n']}: {_f(r['lambda_cr']):.1f}"
                                              for r in s563["bilinear"])
        lock = _rel(paper, conv)
        note = (f"membrane locking of the bilinear u, v on the curved panel stiffens it: the "
                f"8 x 8 bilinear value is {_pct(lock)} above the converged bicubic one; both are "
                f"below 563, which this formulation does not reproduce (not tuned)")
        out["shell-563"] = Check("differs", comp,
                                 f"compared, not tuned; converged = bicubic mesh change "
                                 f"< {s563['rel_change']:.1%}"
                                 + ("" if s563["converged"] else " (NOT reached)"), note,
                                 values={"paper_discretisation": paper, "converged": conv,
                                         "locking": lock})
    f5 = [data.get(k) for k in ("fig5_plate", "fig5_shell1", "fig5_shell3")]
    if all(v is not None for v in f5):
        out["shells-no-buckling"] = check_shells_no_buckling(
            f5[0]["dT"], f5[0]["wmax_over_h"], f5[1]["wmax_over_h"], f5[2]["wmax_over_h"])
    f6 = data.get("fig6")
    if f6 is not None:
        out["smahc-shells-crossover"] = check_smahc_crossover(
            f6["shell1"]["dT"], f6["shell1"]["w_center_over_h"], f6["shell3"]["w_center_over_h"],
            f6["shell1"]["crossover_dT"], f6["shell3"]["crossover_dT"])
    need = ["fig10_plate", "fig10_smahc3", "fig10_smahc5", "fig11_shell1", "fig11_shell3",
            "fig11_smahc_shell1", "fig11_smahc_shell3"]
    if all(k in data for k in need) and pb is not None:
        out["smahc-flutter-trend"] = check_smahc_flutter_trend(
            data["fig10_plate"], [data["fig10_smahc3"], data["fig10_smahc5"]],
            {"composite": (data["fig11_shell1"], data["fig11_shell3"]),
             "SMAHC": (data["fig11_smahc_shell1"], data["fig11_smahc_shell3"])},
            _f(pb["plate"]["dT_cr"]), _f(pb["smahc_plate"]["dT_cr"]))
    f4 = data.get("fig4")
    if f4 is not None:
        out["fig4-shape"] = check_fig4_shape(f4["dT"], f4["wmax_over_h"])
    return out


def evaluate_rows(data: Mapping[str, Any], stages: Sequence[str] = STAGES,
                  failed: Mapping[str, str] | None = None) -> list[RowResult]:
    """A :class:`RowResult` for every :data:`TARGETS` row.

    Rows whose stages were not all run are ``"not computed"``; rows that could not be
    evaluated because a job of one of their stages raised (`failed`: stage -> message)
    are ``"error"``.
    """
    failed = dict(failed or {})
    checks = _row_checks(data)
    rows = []
    for t in TARGETS:
        c = checks.get(t.id)
        errs = [failed[s] for s in t.stages if s in failed]
        if c is None and errs:
            c = Check("error", "error", f"needs stage(s) {', '.join(t.stages)}",
                      "; ".join(errs))
        elif c is None or not set(t.stages) <= set(stages):
            c = Check("not computed", "not computed",
                      f"needs stage(s) {', '.join(t.stages)}", "not run in this invocation")
        rows.append(RowResult(t, c))
    return rows


# ======================================================================================
# Report
# ======================================================================================
def _cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _fmt_lam(v, status: str, lim=None, switch: bool = False) -> str:
    v = _f(v)
    if np.isfinite(v):
        return f"{v:.1f}" + ("*" if switch else "") + ("pb" if status == "flutter_postbuckled"
                                                      else "f" if status == "fold" else "")
    if status == "static_not_converged":
        lim = _f(lim)
        return f"snc(>{lim:.0f})" if np.isfinite(lim) else "snc"
    return {"divergence": "div", "no_flutter_below_lam_max": "none",
            "unstable_at_zero": "unst0"}.get(status, status)


def _interval_lines(d: Mapping, keys: Sequence[str]) -> list[str]:
    """Every interval of each Figs. 10-11 series, one line per temperature (issue 20)."""
    lines: list[str] = []
    for k in keys:
        ser = d[k]
        ivs = ser.get("intervals") or []
        if not ivs:
            continue
        lines += ["", f"- {ser['label']}:"]
        for t, row in zip(ser["dT"], ivs, strict=False):
            txt = "; ".join(
                f"{i['kind']}{'/' + i['criterion'] if i.get('criterion') else ''} "
                f"[{_f(i['start']):.1f}, "
                f"{'open' if i.get('end') is None else format(_f(i['end']), '.1f')}]"
                + (f" pair {tuple(i['pair'])}" if i.get("pair") else "")
                + (f" (branch {i['branch']})" if i.get("branch") else "")
                for i in row) or "none"
            lines.append(f"  - dT = {float(t):g}: {txt}")
    return lines


def report_markdown(result: ReproduceResult) -> str:
    """The ``report.md`` text: every target row with value, tolerance and outcome.

    Parameters
    ----------
    result : ReproduceResult

    Returns
    -------
    str
        Markdown.
    """
    from solver import __version__

    s = result.settings
    counts = result.counts()
    lines = [
        "# smahc reproduce: the paper's Sec. IV and the validation targets",
        "",
        f"smahc {__version__}; level **{s.level}** ({s.jobs} process(es)); stages: "
        f"{', '.join(result.stages)}; wall time {result.timings.get('total', float('nan')):.0f} s.",
        "Flutter: criterion "
        f"`{s.criterion}` over the lowest {s.n_modes} eigenvalues, bracketing step "
        f"{s.lam_step:g}, tolerance {s.tol:g} in lambda; the damped boundary (mu/M of each "
        "configuration, 0.01 for the paper's panels) is in `results.json`.",
        "",
        "Outcomes: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + ".",
        "",
        "## Validation targets (every row of `reference/targets.md`)",
        "",
        "| # | group | case | quantity | target | tolerance | computed | outcome "
        "| checked / note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(result.rows, 1):
        t, c = r.target, r.check
        note = c.criterion + (f". **{c.note}**" if c.note else "")
        lines.append("| " + " | ".join(_cell(x) for x in (
            i, t.group, t.case, t.quantity, t.value, t.tolerance or "-", c.computed,
            f"**{c.outcome}**", note)) + " |")
    d = result.data
    s563 = d.get("shell563")
    if s563:
        lines += ["", "## The paper's lambda_cr = 563 (paper-shell-1, dT = 0)", "",
                  "| discretisation | mesh | DOFs | lambda_cr | vs 563 | status |",
                  "|---|---|---|---|---|---|"]
        rows = [("bilinear u, v (the paper's)", s563["paper"])]
        rows += [("bicubic u, v", r) for r in s563["bicubic"]]
        rows += [("bilinear u, v", r) for r in s563["bilinear"]]
        for lab, r in rows:
            v = _f(r["lambda_cr"])
            lines.append(f"| {lab} | {r['n']} x {r['n']} | {r.get('dofs', '')} | {v:.1f} | "
                         f"{_pct(_rel(v, PAPER_563))} | {r['status']} |")
        lines += ["",
                  "The paper's bilinear in-plane interpolation cannot represent the membrane "
                  "strain `w_o,x w,x` of a curved panel (linear times cubic in x) with a "
                  "bilinear `u`: the element locks in membrane action and is too stiff, which "
                  "moves lambda_cr. The bicubic membrane converges (mesh change below "
                  f"{s563['rel_change']:.1%}: {'yes' if s563['converged'] else 'NO'}). Neither "
                  "discretisation gives 563; the value is reported, not tuned toward."]
    fl = [k for k in ("fig10_plate", "fig10_smahc3", "fig10_smahc5", "fig11_shell1",
                      "fig11_shell3", "fig11_smahc_shell1", "fig11_smahc_shell3") if k in d]
    if fl:
        grid = sorted({float(t) for k in fl for t in d[k]["dT"]})
        lines += ["", "## Flutter boundaries lambda_cr(dT) (Figs. 10-11)", "",
                  "`pb`: postbuckled at lambda = 0; `f`: the first instability is a fold of "
                  "the aerostatic branch (snap-through); `*`: boundary on the flat branch "
                  "after the aerostatic branch ended; `snc(>L)`: no stable aerostatic state beyond "
                  "lambda = L (snap-through); `snc`: static state at lambda = 0 not converged.",
                  "", "| dT (C) | " + " | ".join(d[k]["label"] for k in fl) + " |",
                  "|---" * (len(fl) + 1) + "|"]
        for t in grid:
            cells = []
            for k in fl:
                ser = d[k]
                try:
                    j = [float(x) for x in ser["dT"]].index(t)
                except ValueError:
                    cells.append("")
                    continue
                cells.append(_fmt_lam(ser["lambda_cr"][j], ser["status"][j],
                                      (ser.get("lambda_static_limit") or [None] * (j + 1))[j],
                                      bool((ser.get("branch_switch") or [False] * (j + 1))[j])))
            lines.append(f"| {t:g} | " + " | ".join(cells) + " |")
        more = _interval_lines(d, fl)
        if more:
            lines += ["", "### Every unstable interval (issue 20)", "",
                      "Per temperature, each interval of lambda where the aerostatic state is "
                      "unstable (flutter under each criterion, fold, divergence; `open`: "
                      "still unstable where the scan stopped), up to the first boundaries "
                      "of both criteria (`smahc stability-map` scans to lam_max)."] + more
    f6 = d.get("fig6")
    if f6:
        lines += ["", "## SMAHC static crossovers (Fig. 6)", "",
                  f"- H/h = 1: centre deflection changes sign at dT = "
                  f"{_f(f6['shell1'].get('crossover_dT')):.2f} C",
                  f"- H/h = 3: at dT = {_f(f6['shell3'].get('crossover_dT')):.2f} C "
                  "(paper: about 103 C)"]
    f7 = d.get("fig7")
    if f7:
        lines += ["", "## Aerothermal centreline (Figs. 7-8)", "",
                  f"paper-shell-1 at dT = {f7['dT']:g} C (lambda_cr there "
                  f"{_f(f7.get('lambda_cr_at_dT')):.1f}); peak of (w_o + w)/h at x/a = "
                  + ", ".join(f"{_f(p):.3f} (lambda {lam:.0f})"
                              for lam, p in zip(f7["lam"], f7["peak_x_over_a"], strict=True))]
    from solver.rom.family import family_markdown

    lines += family_markdown([d[k] for k in sorted(d) if k.startswith("romfamily_")])
    if result.errors:
        lines += ["", "## Jobs that raised", ""]
        lines += [f"- `{k}`: {_cell(v['error'])}" for k, v in result.errors.items()]
    tm = {k: v for k, v in result.timings.items() if k != "total"}
    if tm:
        lines += ["", "## Timings (s, per job)", "",
                  ", ".join(f"{k} {v:.1f}" for k, v in sorted(tm.items(), key=lambda x: -x[1]))]
    return "\n".join(lines) + "\n"
