r"""The classical validation rows, the mesh refinement study and the Newmark energy check.

Contract
--------
Isotropic plates (:data:`ISOTROPIC`, :func:`isotropic_config`) against closed forms and
published values: frequency parameters (:func:`classical_modes`), thermal buckling
(:func:`classical_buckling`, :func:`ss_rect_buckling_exact`, :func:`biaxial_parameter`),
coalescence flutter (:func:`classical_flutter`); the observed convergence order of a mesh
sequence (:func:`observed_order`, :func:`refinement_study`); and the energy drift of the
Newmark integrator without aerodynamics (:func:`newmark_energy_drift`). Every function
returns a JSON-able dict (the stages ``classical``, ``refinement``, ``newmark``).

Why here: these are the reproduction's checks of the library against independent
references, not part of the library's computation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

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
