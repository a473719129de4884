"""The ROM's nonlinear certificate against full order (issue 32, item 3).

:func:`lco_comparison` runs the ROM (:func:`solver.rom.simulate.simulate`) and the full FE
model (:func:`solver.transient.simulate.simulate_full`) at the same ``(dT, lambda)``,
same time step and perturbation size, past the flutter boundary, and compares the
limit cycles: amplitude ``lco_amplitude_over_h`` (largest ``|w|/h`` over the nodes and
the settled part), the amplitude at ``(0.75 a, 0.5 b)`` and the frequency of ``w_075``
(mean crossings over the settled part). A row *passes* when both settle on a limit cycle
and the amplitude differs by at most ``tolerance`` (default 3 %, the issue's).

:func:`family_rows` runs it over the flat panels of the family at ``dT = 0``. The
certificate built on this comparison, with its enrichment, is
:mod:`solver.transient.certificate`.

Beyond the flat plates: :func:`snap_through_row` (the snap-through ``lambda`` of a slow
sweep in time, ROM and full order, :mod:`solver.transient.sweep`, against the static fold
of the stability driver) and :func:`window_rows` (inside a heated shell's window of damped
flutter the perturbation grows, just outside it decays, in both models);
:func:`default_rom` is ``smahc rom``'s basis for a model. ``docs/validation.md`` and the
``fullorder`` stage of ``smahc reproduce`` report them.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["LCO_TOLERANCE", "lco_comparison", "family_rows", "FLAT_FAMILY", "default_rom",
           "snap_through_row", "window_rows"]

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


# ----------------------------------------------------------------------------- beyond flat
def default_rom(model, n_modes: int, dT: float, *, dT_grid=None, cache=True):
    """The default basis of ``smahc rom`` for ``model`` at ``dT``: ``n_modes`` in-vacuo
    modes plus the FE flutter mode and aerostatic state at ``dT`` (modes only when those
    do not exist, e.g. past a fold), certified at ``dT``."""
    from solver.errors import ConvergenceError
    from solver.rom.reduce import reduce_model

    kw = {"n_modes": int(n_modes), "cache": cache, "certify_dT": [float(dT)]}
    if dT_grid is not None:
        kw["dT_grid"] = dT_grid
    try:
        return reduce_model(model, static_shapes=[("flutter", float(dT)),
                                                  ("aerostatic", float(dT))], **kw)
    except ConvergenceError:
        return reduce_model(model, **kw)


#: tolerances of the rows beyond the flat plates (docs/validation.md)
SNAP_TOLERANCE_ROM = 0.01  # snap lambda, ROM against full order (same sweep)
SNAP_TOLERANCE_FOLD = 0.02  # snap lambda of the full order against the static fold


def snap_through_row(model, dT: float, *, lambda_fold: float | None = None,
                     rate: float = 50.0, n_modes: int = 8, span=(0.95, 1.06),
                     dt: float = 1e-4, rom=None, lam_max: float = 240.0) -> dict:
    """The snap-through ``lambda`` from a slow sweep in time, ROM and full order, against
    the static fold of the stability driver.

    Parameters
    ----------
    model : PanelModel
    dT : float
    lambda_fold : float, optional
        The fold (default: :func:`solver.flutter.stability.stability_along_lambda`'s
        ``lambda_fold`` at ``dT``, scanned up to ``lam_max``).
    rate, dt : float
        Sweep rate (1/s) and step (s) (:mod:`solver.transient.sweep`).
    n_modes : int
        In-vacuo modes of the ROM (:func:`default_rom`), unless ``rom`` is given.
    span : tuple of float
        The sweep runs from ``span[0]`` to ``span[1]`` times the fold.

    Returns
    -------
    dict
        ``dT, lambda_fold, rate, N, snap_full, snap_rom, rel_full_fold, rel_rom_full,
        passed, reasons, seconds_full, seconds_rom, full, rom`` (the sweeps' scalars).
    """
    from solver.transient.sweep import sweep_full, sweep_rom

    t0 = time.perf_counter()
    if lambda_fold is None:
        from solver.flutter.stability import stability_along_lambda

        scan = stability_along_lambda(model, dT, lam_max=lam_max)
        lambda_fold = float(scan.lambda_fold)
    t_fold = time.perf_counter() - t0
    if not np.isfinite(lambda_fold):
        return {"dT": float(dT), "lambda_fold": None, "passed": False,
                "reasons": ["the stability driver finds no fold"], "seconds_fold": t_fold}
    lam0, lam1 = span[0] * lambda_fold, span[1] * lambda_fold
    if rom is None:
        rom = default_rom(model, n_modes, dT)
    t1 = time.perf_counter()
    sr = sweep_rom(rom, dT, lam0, lam1, rate=rate, dt=dt)
    t2 = time.perf_counter()
    sf = sweep_full(model, dT, lam0, lam1, rate=rate, dt=dt)
    t3 = time.perf_counter()
    rel_ff = _rel(sf.snap_lambda, lambda_fold)
    rel_rf = _rel(sr.snap_lambda, sf.snap_lambda)
    reasons = []
    if rel_ff is None or not 0.0 <= rel_ff <= SNAP_TOLERANCE_FOLD:
        reasons.append("full-order snap not within "
                       f"[0, +{100 * SNAP_TOLERANCE_FOLD:g} %] of the fold")
    if rel_rf is None or abs(rel_rf) > SNAP_TOLERANCE_ROM:
        reasons.append(f"ROM snap not within {100 * SNAP_TOLERANCE_ROM:g} % of the full order's")
    return {"dT": float(dT), "lambda_fold": float(lambda_fold), "rate": float(rate),
            "N": int(rom.N), "n_dofs": int(model.n), "snap_full": _num(sf.snap_lambda),
            "snap_rom": _num(sr.snap_lambda), "rel_full_fold": rel_ff, "rel_rom_full": rel_rf,
            "passed": not reasons, "reasons": reasons, "seconds_fold": t_fold,
            "seconds_rom": t2 - t1, "seconds_full": t3 - t2, "full": sf.to_dict(),
            "rom": sr.to_dict()}


def window_rows(model, dT: float, *, window=None, outside: float = 0.03, n_modes: int = 8,
                t_end: float = 0.4, dt: float = 1e-4, perturbation: float = 1e-2,
                lam_max: float = 600.0, rom=None) -> dict:
    """Inside and just outside a window of damped flutter: ROM and full order.

    A *window* is an interval of damped flutter of the stability driver that closes again
    (``end`` finite). At its middle the perturbation must grow into an oscillation
    (``flutter_lco`` or ``chaotic``), at ``(1 - outside) start`` and ``(1 + outside) end``
    decay (``stable``), in both models.

    Parameters
    ----------
    model : PanelModel
    dT : float
    window : tuple of float, optional
        ``(start, end)`` (default: the first closed damped-flutter interval of
        :func:`solver.flutter.stability.stability_along_lambda` up to ``lam_max``).
    outside : float
        Relative distance of the outer points from the window's ends.
    n_modes, t_end, dt, perturbation, rom
        The ROM (:func:`default_rom`) and the runs (both models).

    Returns
    -------
    dict
        ``dT, window, N, points`` (per point: ``where, lam, regime_rom, regime_full,
        expected, amp_rom, amp_full, rel_amp, passed``), ``passed``, ``seconds_*``.
    """
    from solver.rom.simulate import simulate
    from solver.transient.simulate import simulate_full

    t0 = time.perf_counter()
    intervals = None
    if window is None:
        from solver.flutter.stability import stability_along_lambda

        scan = stability_along_lambda(model, dT, lam_max=lam_max)
        intervals = [i.to_dict() for i in scan.intervals]
        closed = [i for i in scan.intervals if i.kind == "flutter" and i.criterion == "damped"
                  and i.end is not None]
        if not closed:
            return {"dT": float(dT), "window": None, "passed": False, "intervals": intervals,
                    "reasons": ["the stability driver finds no closed window of damped "
                                "flutter"], "seconds_scan": time.perf_counter() - t0}
        window = (closed[0].start, closed[0].end)
    t_scan = time.perf_counter() - t0
    lo, hi = float(window[0]), float(window[1])
    if rom is None:
        rom = default_rom(model, n_modes, dT)
    pts = [("below", (1 - outside) * lo, "stable"), ("inside", 0.5 * (lo + hi), "grows"),
           ("above", (1 + outside) * hi, "stable")]
    rows, t_rom, t_full = [], 0.0, 0.0
    for where, lam, expect in pts:
        t1 = time.perf_counter()
        r = simulate(rom, dT, lam, t_end=t_end, dt=dt, perturbation=perturbation)
        t2 = time.perf_counter()
        q = simulate_full(model, dT, lam, t_end=t_end, dt=dt, perturbation=perturbation)
        t3 = time.perf_counter()
        t_rom, t_full = t_rom + t2 - t1, t_full + t3 - t2

        osc = expect == "grows"
        want = ("flutter_lco", "chaotic") if osc else ("stable",)
        rows.append({"where": where, "lam": float(lam), "expected": expect,
                     "regime_rom": r.regime, "regime_full": q.regime,
                     "growth_rom": _num(r.growth_rate), "growth_full": _num(q.growth_rate),
                     "amp_rom": _num(r.lco_amplitude_over_h) if osc else None,
                     "amp_full": _num(q.lco_amplitude_over_h) if osc else None,
                     "rel_amp": _rel(r.lco_amplitude_over_h, q.lco_amplitude_over_h)
                     if osc else None, "status_full": q.status,
                     "passed": r.regime in want and q.regime in want})
    return {"dT": float(dT), "window": [lo, hi], "N": int(rom.N), "n_dofs": int(model.n),
            "intervals": intervals, "points": rows, "passed": all(p["passed"] for p in rows),
            "reasons": [f"{p['where']} ({p['lam']:.1f}): ROM {p['regime_rom']}, full "
                        f"{p['regime_full']}, expected {p['expected']}"
                        for p in rows if not p["passed"]],
            "seconds_scan": t_scan, "seconds_rom": t_rom, "seconds_full": t_full}
