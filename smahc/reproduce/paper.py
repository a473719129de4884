r"""The paper's Figs. 7-9 and the ``lambda_cr = 563`` row, and the Fig. 6 crossover.

Contract
--------
:func:`centreline_deflections` (Figs. 7-8: ``w(x, b/2)`` for several ``lambda``),
:func:`coalescence_curve` (Fig. 9: tracked aeroelastic eigenvalues vs ``lambda``),
:func:`membrane_locking_study` (the 563 row: the paper's 8 x 8 bilinear membrane vs the
converged bicubic one), :func:`crossing` and :func:`refine_crossing` (where the centre
deflection changes sign, Fig. 6). Each returns a JSON-able dict or a float (NaN where not
found). Figs. 4-6 and 10-11 are :mod:`solver.series` calls.

Why here: these assemble the library's static and flutter solvers into the paper's
figures; they are the reproduction's, not the library's.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence

import numpy as np

from smahc.reproduce.targets import PAPER_563
from solver.series import _model, _static_at, make_config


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
