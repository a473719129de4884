"""The validation targets, the stages of the reproduction and the outcome of a check.

Contract
--------
:data:`TARGETS` holds every row of ``shared/reference/targets.md`` (case and quantity
verbatim) with the stages that compute it; :data:`STAGES` the stages in report order
(:func:`normalise_stages` validates a user's selection); :class:`Check` and
:class:`RowResult` the outcome of one row. ``_f``, ``_rel``, ``_pct``, ``_within`` format
and compare the JSON values the checks read.

Why a module of its own: the rows, the trend checks, the job plan and the report all name
the targets and stages; keeping them in a leaf module lets each of those import them
without importing each other.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

PAPER_563 = 563.0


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
    "fig10", "fig11", "timemap", "shell563", "romfamily", "fullorder",
)


_STAGE_ALIASES = {"fig8": "fig7", "563": "shell563", "row563": "shell563",
                  "time-map": "timemap"}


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
