"""The ROM's nonlinear certificate against full order (issue 32, item 3).

:func:`lco_comparison` runs the ROM (:func:`solver.rom.simulate.simulate`) and the full FE
model (:func:`solver.transient.simulate.simulate_full`) at the same ``(dT, lambda)``,
same time step and perturbation size, past the flutter boundary, and compares the
limit cycles: amplitude ``lco_amplitude_over_h`` (largest ``|w|/h`` over the nodes and
the settled part), the amplitude at ``(0.75 a, 0.5 b)`` and the frequency of ``w_075``
(mean crossings over the settled part). A row *passes* when both settle on a limit cycle
and the amplitude differs by at most ``tolerance`` (default 3 %, the issue's).

:func:`family_rows` runs it over the flat panels of the family at ``dT = 0`` (what the
table in ``docs/validation.md`` reports).
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["LCO_TOLERANCE", "lco_comparison", "family_rows", "FLAT_FAMILY"]

#: allowed relative difference of the ROM's LCO amplitude from the full order's
LCO_TOLERANCE = 0.03
#: the flat panels at dT = 0 of the family (issue 21's, mu/M = 0.01): (name, FamilyCase args)
FLAT_FAMILY = (("simply_supported", 1.0, "aluminium"), ("clamped", 1.0, "aluminium"),
               ("simply_supported", 2.0, "aluminium"), ("clamped", 1.0, "laminate"))


def _rel(a, b):
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)) or b == 0:
        return None
    return float((a - b) / b)


def lco_comparison(rom, model, dT: float, lam_cr: float, factors=(1.1, 1.3, 1.5), *,
                   t_end: float = 0.4, dt: float = 1e-4, perturbation: float = 1e-2,
                   tolerance: float = LCO_TOLERANCE, name: str = "") -> list[dict]:
    """ROM against full order on limit cycles at ``factor * lam_cr``.

    Parameters
    ----------
    rom : ReducedModel
    model : PanelModel
        The FE model the ROM was reduced from (same mesh).
    dT : float
    lam_cr : float
        The boundary the factors multiply (the FE damped one).
    factors : sequence of float
    t_end, dt, perturbation : float
        Both runs (s, s, ``~ w/h``).
    tolerance : float
    name : str
        Case name in the rows.

    Returns
    -------
    list of dict
        Per factor: ``case, dT, lam, factor, N, n_dofs, regime_rom, regime_full,
        amp_rom, amp_full, rel_amp, amp075_rom, amp075_full, freq_rom, freq_full,
        rel_freq, passed, seconds_rom, seconds_full, notes``.
    """
    from solver.rom.simulate import simulate
    from solver.transient.simulate import dominant_frequency, simulate_full

    rows = []
    for f in factors:
        lam = float(f) * float(lam_cr)
        t0 = time.perf_counter()
        r = simulate(rom, dT, lam, t_end=t_end, dt=dt, perturbation=perturbation)
        t1 = time.perf_counter()
        q = simulate_full(model, dT, lam, t_end=t_end, dt=dt, perturbation=perturbation)
        t2 = time.perf_counter()
        tail = slice(int(0.7 * len(r.t)), len(r.t))
        f_rom = (dominant_frequency(r.t[tail], r.w_075[tail])
                 if r.regime in ("flutter_lco", "chaotic") else float("nan"))
        lco = r.regime == "flutter_lco" and q.regime == "flutter_lco"
        rel = _rel(r.lco_amplitude_over_h, q.lco_amplitude_over_h)
        rows.append({
            "case": name, "dT": float(dT), "lam": lam, "factor": float(f), "N": int(rom.N),
            "n_dofs": int(model.n), "regime_rom": r.regime, "regime_full": q.regime,
            "amp_rom": _num(r.lco_amplitude_over_h), "amp_full": _num(q.lco_amplitude_over_h),
            "rel_amp": rel, "amp075_rom": _num(r.lco_amplitude_075),
            "amp075_full": _num(q.lco_amplitude_075), "freq_rom": _num(f_rom),
            "freq_full": _num(q.frequency_hz), "rel_freq": _rel(f_rom, q.frequency_hz),
            "passed": bool(lco and rel is not None and abs(rel) <= tolerance)
            or (r.regime == q.regime and r.regime in ("stable", "buckled_static")),
            "seconds_rom": t1 - t0, "seconds_full": t2 - t1,
            "notes": list(r.notes) + list(q.notes)})
    return rows


def _num(x):
    return float(x) if x is not None and np.isfinite(x) else None


def family_rows(nx: int = 4, ny: int = 4, factors=(1.1, 1.3, 1.5), *, n_modes: int = 8,
                cases=FLAT_FAMILY, t_end: float = 0.4, dt: float = 1e-4,
                progress=None) -> list[dict]:
    """:func:`lco_comparison` over the flat family panels at ``dT = 0`` (mu/M = 0.01).

    Each panel's ROM is :func:`solver.rom.reduce.reduce_model` with ``n_modes`` in-vacuo
    modes plus the FE flutter and aerostatic shapes at ``dT = 0``, certified there (the
    default basis of ``smahc rom``), not cached.
    """
    from solver.config import load_config
    from solver.model import build_model
    from solver.rom.basis import fe_boundary
    from solver.rom.family import FamilyCase, default_shapes, family_config
    from solver.rom.reduce import reduce_model

    rows = []
    for bc, ab, mat in cases:
        case = FamilyCase(bc, ab, mat, 0.0, 0.01)
        model = build_model(load_config(family_config(case, nx, ny)))
        lam_cr = fe_boundary(model, 0.0).lambda_cr_damped
        rom = reduce_model(model, n_modes=n_modes, dT_grid=[0.0, 1.0], cache=False,
                           static_shapes=default_shapes([0.0]), certify_dT=[0.0])
        rows += lco_comparison(rom, model, 0.0, lam_cr, factors, t_end=t_end, dt=dt,
                               name=f"{case.name} {nx}x{ny}")
        if progress is not None:
            progress(rows)
    return rows
