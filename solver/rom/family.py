"""The validation family of issue 21: ROM certificate and time-domain onset on simple panels.

Every combination of

* boundary: simply supported, clamped (in-plane immovable);
* aspect ratio ``a/b``: 1, 2 (``b`` fixed);
* material: isotropic aluminium (E 71 GPa, nu 0.3, rho 2700, alpha 22.5e-6, ``b = 0.3``,
  ``h = 1 mm``) and the paper's ``[0/-45/45/90]s`` graphite-epoxy laminate (``b = 0.305``,
  ``h = 1.3 mm``);
* rise ``H/h``: 0 (flat), 1;
* ``mu/M``: 0, 0.01;
* ``dT``: 0 and one heated state, half the buckling temperature rise of the flat panel
  of the same plan form (so that the heated flat panel stays flat and the shell's static
  state is on its unique branch);

is built as an FE model on a small mesh, reduced (:func:`solver.rom.reduce.reduce_model`
with the default basis: ``n_modes`` in-vacuo modes plus the FE flutter shapes at the
certified temperatures, enriched when the certificate asks), certified
(:mod:`solver.rom.certificate`) and its ROM boundary checked in the time domain: stable
at ``(1 - tol_time) lambda_rom`` and unstable at ``(1 + tol_time) lambda_rom``
(``bracket`` check), or by a full bisection from ``+-2 %`` (``bisect``).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["FamilyCase", "family_cases", "family_config", "run_case", "heated_dT"]

ALUMINIUM = {"E1": 71e9, "nu12": 0.3, "rho": 2700.0, "alpha1": 22.5e-6}
PAPER_LAYUP = [0.0, -45.0, 45.0, 90.0, 90.0, 45.0, -45.0, 0.0]
TOL_TIME = 1e-3
TOL_ROM = 5e-3


@dataclass(frozen=True)
class FamilyCase:
    """One panel of the family (both temperatures are certified on one ROM)."""

    boundary: str
    aspect: float
    material: str
    H_over_h: float
    mu_over_M: float

    @property
    def name(self) -> str:
        bc = "ss" if self.boundary == "simply_supported" else "cl"
        return (f"{bc}-ab{self.aspect:g}-{self.material[:3]}-H{self.H_over_h:g}-"
                f"mu{self.mu_over_M:g}")


def family_cases() -> list[FamilyCase]:
    """The 32 panels (x 2 temperatures = 64 cases)."""
    return [FamilyCase(*c) for c in itertools.product(
        ("simply_supported", "clamped"), (1.0, 2.0), ("aluminium", "laminate"), (0.0, 1.0),
        (0.0, 0.01))]


def family_config(case: FamilyCase, nx: int = 6, ny: int = 6) -> dict:
    """The TOML-layout mapping of ``case`` on an ``nx x ny`` mesh."""
    if case.material == "aluminium":
        b, h = 0.3, 0.001
        lam = {"layup": [0.0], "material": "aluminium"}
        mats = {"aluminium": dict(ALUMINIUM)}
    else:
        b, h = 0.305, 0.0013
        lam = {"layup": list(PAPER_LAYUP), "material": "graphite_epoxy"}
        mats = {}
    d = {"name": case.name,
         "panel": {"a": case.aspect * b, "b": b, "h": h, "H_over_h": case.H_over_h,
                   "boundary": case.boundary, "inplane": "immovable"},
         "laminate": lam,
         "mesh": {"nx": nx, "ny": ny, "membrane": "bilinear", "gauss": 4},
         "aero": {"mu_over_M": case.mu_over_M, "mach": 0.0},
         "temperature": {"T_ref": 21.0}}
    if mats:
        d["materials"] = mats
    return d


def heated_dT(case: FamilyCase, nx: int = 6, ny: int = 6) -> float:
    """Half the buckling temperature rise of the flat panel of ``case`` (deg C, 3 digits)."""
    from solver.buckling import buckling_temperature
    from solver.config import load_config
    from solver.model import build_model

    flat = FamilyCase(case.boundary, case.aspect, case.material, 0.0, 0.0)
    r = buckling_temperature(build_model(load_config(family_config(flat, nx, ny))))
    return float(np.round(0.5 * r.dT_cr, 3))


def default_shapes(temps) -> list:
    """The certified basis's shapes: FE flutter mode and aerostatic state at each ``dT``."""
    return [(kind, float(d)) for d in temps for kind in ("flutter", "aerostatic")]


def run_case(case: FamilyCase, *, nx: int = 6, ny: int = 6, n_modes: int = 8,
             time_check: str = "bracket", dT_heated: float | None = None) -> list[dict]:
    """Certificate and time-domain check of one panel at ``dT = 0`` and the heated state.

    Returns
    -------
    list of dict
        One row per temperature: ``case, dT, lambda_fe, lambda_rom, lambda_time``
        (bisection only), ``rel_rom_fe``, ``time_ok`` (onset within ``TOL_TIME`` of the
        ROM boundary), ``spurious`` (damped ROM instabilities below the FE boundary that
        the full FE problem does not have), ``spurious_coalescence`` (the same for the
        coalescence criterion: reported, not a failure), ``passed``, ``N``, ``pairs`` and
        ``seconds``.
    """
    from solver.config import load_config
    from solver.model import build_model
    from solver.rom.certificate import time_domain_onset
    from solver.rom.reduce import reduce_model

    t0 = time.perf_counter()
    cfg = load_config(family_config(case, nx, ny))
    model = build_model(cfg)
    dTh = heated_dT(case, nx, ny) if dT_heated is None else float(dT_heated)
    temps = [0.0, dTh]
    rom = reduce_model(model, n_modes=n_modes, dT_grid=temps, cache=False,
                       static_shapes=default_shapes(temps), certify_dT=temps)
    cert = rom.certificate
    rows = []
    for e in cert["entries"]:
        dT = e["dT"]
        lr, lf = e["rom"]["lambda_damped"], e["fe"]["lambda_damped"]
        row = {"case": case.name, "dT": dT, "N": rom.N, "lambda_fe": lf, "lambda_rom": lr,
               "rel_rom_fe": e["rel_diff_damped"],
               "spurious": sum(1 for b in e["below_fe"]
                               if b["spurious"] and b["criterion"] == "damped"),
               "spurious_coalescence": sum(1 for b in e["below_fe"]
                                           if b["spurious"] and b["criterion"] == "coalescence"),
               "pair_fe": e["fe"]["pair"], "pair_rom": e["rom"]["pair_damped"],
               "cert_passed": e["passed"], "lambda_time": None, "rel_time_rom": None,
               "fe_window_missed": bool(e.get("fe_window_missed", {}).get("damped")),
               "time_ok": False}
        if lr is not None:
            if time_check == "bracket":
                on = time_domain_onset(rom, dT, (1 - TOL_TIME) * lr, (1 + TOL_TIME) * lr,
                                       rtol=1.0, steps_per_period=20)
                row["time_ok"] = bool(np.isfinite(on.lambda_cr))
                row["growth_at_bracket"] = list(on.growth)
            else:
                on = time_domain_onset(rom, dT, 0.98 * lr, 1.02 * lr,
                                       sigma_at=(1 + TOL_TIME) * lr)
                if np.isfinite(on.lambda_cr):
                    row["lambda_time"] = on.lambda_cr
                    row["rel_time_rom"] = (on.lambda_cr - lr) / lr
                    row["time_ok"] = abs(row["rel_time_rom"]) <= TOL_TIME
        row["passed"] = bool(e["passed"] and row["time_ok"])
        rows.append(row)
    dt = time.perf_counter() - t0
    for r in rows:
        r["seconds"] = dt / len(rows)
    return rows


# ----------------------------------------------------------------------------- reproduce stage
def family_job(index: int, nx: int = 6, ny: int = 6, time_check: str = "bisect") -> dict:
    """One reproduce job: :func:`run_case` of ``family_cases()[index]`` (JSON-able)."""
    case = family_cases()[int(index)]
    return {"case": case.name, "rows": run_case(case, nx=nx, ny=ny, time_check=time_check)}
