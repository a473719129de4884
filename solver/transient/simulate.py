r"""Full-order simulation at fixed ``(dT, lambda)`` and the full-order flutter onset.

* :func:`simulate_full`: the FE static state ``W_s(dT, lambda)``, a small perturbation
  along a seeded combination of the lowest modes, integration by
  :class:`~solver.transient.newmark.FullOrderIntegrator`, then the analysis of
  :func:`solver.rom.simulate.simulate` (its growth-rate fit and regime classifier,
  applied to the nodal deflections): the same result fields (status, regime, growth rate,
  LCO amplitude, notes) plus the Newton and energy diagnostics.
* :func:`full_order_onset`: the flutter onset ``lambda`` by bisection on the growth of a
  small perturbation (what :func:`solver.rom.certificate.time_domain_onset` does for the
  ROM), compared with the FE eigen boundary by ``smahc validate --order full``.

Units: physical seconds; amplitudes are deflections from the initial shape over ``h``
at the nodes (``lco_amplitude_075`` at the node nearest ``(0.75 a, 0.5 b)``, the ROM's
rule).
"""

from __future__ import annotations

import types
from dataclasses import dataclass, field

import numpy as np

from solver.errors import SmahcInputError

__all__ = ["FullOrderResult", "FullOnset", "full_static_state", "perturbation_shape",
           "simulate_full", "full_order_onset", "dominant_frequency"]

from solver.rom.simulate import DEFAULT_DT  # the ROM's default step (s), shared


@dataclass(frozen=True)
class FullOrderResult:
    """One full-order simulation at fixed ``(dT, lambda)`` (fields of the ROM's result).

    Attributes
    ----------
    dT, lam : float
    t : ndarray, shape (m,)
        Recorded times (s).
    w_nodes : ndarray, shape (m, ny + 1, nx + 1)
        ``w / h`` at the nodes.
    w_075 : ndarray, shape (m,)
        ``w / h`` at the node nearest ``(0.75 a, 0.5 b)``.
    W_static : ndarray, shape (n,)
        The FE static state the perturbation was added to.
    static_converged : bool
    wmax_over_h, growth_rate, lco_amplitude_over_h, lco_amplitude_075 : float
        As :class:`solver.rom.simulate.SimulationResult`.
    lco_location : tuple of float
    frequency_hz : float
        Dominant frequency of ``w_075`` over the settled part (NaN when stable/static).
    regime : str
        One of :data:`solver.rom.simulate.REGIMES`.
    status : str
        Integrator status (:data:`solver.transient.newmark.STATUSES`).
    steps : int
    dt : float
    notes : tuple of str
    diagnostics : dict
        :meth:`TransientRun.diagnostics` (Newton iterations, factorisations, residual,
        energy balance).
    W_end : ndarray, shape (n,)
    V_end : ndarray, shape (n_b,)
    energy : ndarray, shape (m,)
        ``KE + potential`` (J) at the records.
    """

    dT: float
    lam: float
    t: np.ndarray
    w_nodes: np.ndarray
    w_075: np.ndarray
    W_static: np.ndarray
    static_converged: bool
    wmax_over_h: float
    growth_rate: float
    lco_amplitude_over_h: float
    lco_amplitude_075: float
    lco_location: tuple
    frequency_hz: float
    regime: str
    status: str
    steps: int
    dt: float
    notes: tuple = field(default=())
    diagnostics: dict = field(default_factory=dict)
    W_end: np.ndarray | None = None
    V_end: np.ndarray | None = None
    energy: np.ndarray | None = None


def full_static_state(model, dT: float, lam: float = 0.0, W0=None):
    """FE static state at ``(dT, lambda)``: continuation in ``dT`` (seeded) then in ``lambda``.

    Steps of at most 5 C and 50 in ``lambda`` from the unloaded state (or from ``W0`` at
    ``(dT, 0)`` when given: then only the ``lambda`` march).

    Returns
    -------
    W : ndarray, shape (n,)
        The state (zeros when it did not converge).
    converged : bool
    log : list of str
    """
    from solver.static import static_path

    log: list[str] = []
    if W0 is None:
        n = max(1, int(np.ceil(abs(dT) / 5.0)))
        path = static_path(model, np.linspace(0.0, dT, n + 1), "dT")
        log.extend(path.log)
        st = path.states[-1]
    else:
        st = None
    W = np.asarray(W0, float) if st is None else st.W
    ok = st is None or st.converged
    if ok and lam != 0.0:
        n_l = max(1, int(np.ceil(abs(lam) / 50.0)))
        p2 = static_path(model, np.linspace(0.0, lam, n_l + 1), "lam", dT=dT, W0=W, seed=False)
        log.extend(p2.log)
        st = p2.states[-1]
        ok, W = st.converged, st.W
    if not ok:
        return model.zeros(), False, log + [f"FE static state at dT = {dT:g}, lambda = {lam:g} "
                                             f"did not converge (status {st.status})"]
    return np.array(W), True, log


def perturbation_shape(model, W_s, dT: float, n_modes: int = 6, seed: int = 0) -> np.ndarray:
    """A seeded random combination of the lowest ``n_modes`` modes of ``Kbar(W_s)``.

    The modes of the membrane-condensed tangent at the static state (``lambda = 0``,
    symmetric part), ``M_b``-orthonormal, combined with standard-normal weights and
    scaled to ``max |w| = 1`` at the nodes; the membrane part is the
    condensed (quasi-static) response. Free vector (n,), in metres per unit ``w``.
    """
    import scipy.linalg as sla

    from solver.model import internal_force
    from solver.static import condensed_tangent

    _, K = internal_force(model, np.asarray(W_s, float), dT)
    Kbar = condensed_tangent(model, K)
    Kbar = 0.5 * (Kbar + Kbar.T)
    k = min(int(n_modes), model.n_b)
    _, V = sla.eigh(Kbar, model.M_b.toarray(), subset_by_index=[0, k - 1])
    nb = model.n_b
    Kd = K.toarray()
    d = np.random.default_rng(seed).standard_normal(k)
    out = np.zeros(model.n)
    # eigh's modes are M_b-orthonormal: each then has an RMS deflection of
    # 1 / sqrt(rho h a b) (a mode's nodal values can all be ~0 on a coarse mesh, so its
    # nodal maximum is no scale)
    out[:nb] = V @ d
    if model.n_m:
        out[nb:] = -sla.solve(Kd[nb:, nb:], Kd[nb:, :nb] @ out[:nb], assume_a="sym")
    w = model.nodal_deflection(out).ravel()
    return out / max(np.max(np.abs(w)), 1e-300)


def _node_075(model) -> tuple[int, int]:
    ny1, nx1 = model.mesh.ny + 1, model.mesh.nx + 1
    return int(round(0.5 * (ny1 - 1))), int(round(0.75 * (nx1 - 1)))


def dominant_frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Frequency (Hz) of ``y(t)`` from its mean crossings (NaN with fewer than 3)."""
    y = np.asarray(y, float) - np.mean(y)
    sgn = np.signbit(y)
    cross = np.flatnonzero(sgn[1:] != sgn[:-1])
    if len(cross) < 3:
        return float("nan")
    return float((len(cross) - 1) / (2.0 * (t[cross[-1]] - t[cross[0]])))


def simulate_full(model, dT: float, lam: float, *, t_end: float = 1.0, dt: float = DEFAULT_DT,
                  perturbation: float = 1e-2, record_every: int = 1, W0=None, V0=None,
                  W_static=None, alpha: float = 0.0, solver: str = "banded", seed: int = 0,
                  integrator=None, **newton) -> FullOrderResult:
    """Simulate the full FE model at fixed ``(dT, lambda)`` from its static state plus a
    perturbation (the contract of :func:`solver.rom.simulate.simulate`).

    Parameters
    ----------
    model : PanelModel
    dT, lam : float
    t_end, dt : float
        Duration and time step (s).
    perturbation : float
        Size (``max |w| / h``) of the initial perturbation along
        :func:`perturbation_shape` (seeded).
    record_every : int
    W0, V0 : ndarray, optional
        Start from this state instead (``W_static`` is still used for the analysis).
    W_static : ndarray, optional
        Precomputed static state.
    alpha : float
        HHT parameter (0: average acceleration).
    solver : str
    seed : int
    integrator : FullOrderIntegrator, optional
        Reused (same model, ``dT``, ``lambda`` and ``dt``).
    **newton
        Tolerances passed to :class:`FullOrderIntegrator`.

    Returns
    -------
    FullOrderResult
    """
    from solver.errors import real_number
    from solver.limits import MAX_STEPS
    from solver.rom.simulate import _classify, growth_rate_of
    from solver.transient.newmark import FullOrderIntegrator, check_full_order_size

    check_full_order_size(model)
    t_end = real_number("t_end", t_end, positive=True)
    dt = real_number("dt", dt, positive=True)
    perturbation = real_number("perturbation", perturbation, nonnegative=True)
    n_steps = int(np.ceil(t_end / dt - 1e-9))
    if n_steps > MAX_STEPS:
        raise SmahcInputError("t_end", f"t_end / dt = {n_steps} steps exceeds {MAX_STEPS}")
    notes: list[str] = []
    if W_static is None:
        Ws, ok, log = full_static_state(model, dT, lam)
        if not ok:
            notes.append(log[-1] + ": started from the undeformed shape")
    else:
        Ws, ok = np.asarray(W_static, float), True
    if integrator is None:
        integrator = FullOrderIntegrator(model, dT, lam, dt, alpha=alpha, solver=solver,
                                         **newton)
    if W0 is None:
        W0 = Ws + perturbation * model.h * perturbation_shape(model, Ws, dT, seed=seed)
    run = integrator.run(np.asarray(W0, float), V0, n_steps, record_every=record_every)
    if run.message:
        notes.append(run.message)
    t = run.t
    w_all = run.w_nodes.reshape(len(t), -1)
    ws = integrator.w_over_h(Ws).ravel()
    j, i = _node_075(model)
    w075 = run.w_nodes[:, j, i]
    dev = np.max(np.abs(w_all - ws[None, :]), axis=1) if len(t) else np.zeros(0)
    if len(t):
        k = int(np.argmax(np.max(np.abs(w_all), axis=0)))
        wmax = float(w_all[int(np.argmax(np.abs(w_all[:, k]))), k])
    else:
        wmax = float("nan")
    growth = growth_rate_of(t, dev, limit=0.1) if len(t) > 4 else float("nan")
    # the ROM's classifier, on the nodal grid of the FE mesh
    grid = types.SimpleNamespace(w_nodes=np.empty(run.w_nodes.shape[1:] + (0,)), a=model.a,
                                 b=model.b)
    status = run.status if run.status != "amplitude_limit" else "diverged"
    regime, lco, lco075, loc = _classify(grid, status, t, dev, w_all, w075, growth, notes)
    freq = float("nan")
    if regime in ("flutter_lco", "chaotic"):
        tail = slice(int(0.7 * len(t)), len(t))
        freq = dominant_frequency(t[tail], w075[tail])
    return FullOrderResult(float(dT), float(lam), t, run.w_nodes, w075, Ws, bool(ok), wmax,
                           growth, lco, lco075, loc, freq, regime, run.status, run.steps,
                           float(dt), tuple(notes), run.diagnostics(), run.W_end, run.V_end,
                           run.energy)


# ----------------------------------------------------------------------------- onset
@dataclass(frozen=True)
class FullOnset:
    """Full-order time-domain flutter onset (bisection on the growth of a small perturbation).

    Attributes
    ----------
    dT, lambda_cr : float
        ``lambda_cr`` NaN when the bracket was not stable / unstable at its ends.
    bracket : tuple of float
    growth : tuple of float
        Growth rates (per unit ``tau = omega0 t``) at the bracket's ends.
    growth_tol : float
        Growth per unit ``tau`` counted as unstable.
    simulations : int
    tau_end, dtau : float
    statuses : tuple of str
        Integrator status of each trial.
    """

    dT: float
    lambda_cr: float
    bracket: tuple
    growth: tuple
    growth_tol: float
    simulations: int
    tau_end: float
    dtau: float
    statuses: tuple = ()

    def to_dict(self) -> dict:
        def num(x):
            return float(x) if x is not None and np.isfinite(x) else None

        return {"dT": self.dT, "lambda_cr": num(self.lambda_cr),
                "bracket": [num(x) for x in self.bracket],
                "growth_at_bracket": [num(x) for x in self.growth],
                "growth_tol": self.growth_tol, "simulations": self.simulations,
                "tau_end": self.tau_end, "dtau": self.dtau, "statuses": list(self.statuses)}


def full_order_onset(model, dT: float, lam_lo: float, lam_hi: float, *, rtol: float = 1e-3,
                     steps_per_period: int = 10, perturbation: float = 1e-6,
                     growth_tol: float = 1e-3, tau_end: float = 150.0,
                     sigma_at: float | None = None, max_tau: float = 1500.0,
                     seed: int = 0, newton_rtol: float = 1e-6) -> FullOnset:
    """Flutter onset of the full FE model in the time domain.

    Each trial integrates (average acceleration) from the FE static state at ``lambda``
    plus a perturbation of ``max |w| / h = perturbation`` (:func:`perturbation_shape`)
    with ``dtau = 2 pi / (steps_per_period omega_hint)``; its growth per unit ``tau`` is
    :func:`solver.rom.certificate.linear_growth` of the ``M_b``-norm of ``W_b - W_s``;
    unstable when above ``growth_tol`` (or the run diverges). The FE eigenvalues at
    ``sigma_at`` (default ``lam_hi``) set the record and threshold as the ROM's onset does:
    ``tau_end = 12 / sigma`` clipped to ``[30, max_tau]`` and ``growth_tol = sigma / 4``;
    the decision is the integration's. Because the average-acceleration rule is the
    trapezoidal rule of the first-order system, its stability boundary is the linearised
    FE system's exactly, for any step: the bisection tests the integrator, the static
    state and the assembled operators, not the step size.

    Parameters
    ----------
    model : PanelModel
    dT : float
    lam_lo, lam_hi : float
        Must be stable and unstable (else ``lambda_cr`` is NaN; the growths say why).
    rtol : float
        Stop when ``hi - lo <= rtol hi``.
    steps_per_period, perturbation, growth_tol, tau_end, sigma_at, max_tau, seed
        As :func:`solver.rom.certificate.time_domain_onset` (``perturbation`` in
        ``max |w| / h``: far below the limit-cycle amplitude just above the boundary,
        which grows like the square root of the distance to it).
    newton_rtol : float
        Newton's relative residual tolerance of each trial (the residual acts as a
        force of that relative size: it moves the growth rate by far less than
        ``growth_tol``).

    Returns
    -------
    FullOnset
    """
    from solver.errors import real_number
    from solver.flutter import aero_damping, aeroelastic_eigs, growth_rates
    from solver.rom.certificate import linear_growth
    from solver.transient.newmark import FullOrderIntegrator, check_full_order_size

    check_full_order_size(model)
    lam_lo = real_number("lam_lo", lam_lo, nonnegative=True)
    lam_hi = real_number("lam_hi", lam_hi, positive=True)
    if not lam_lo < lam_hi:
        raise SmahcInputError("lam_lo", f"need 0 <= lam_lo < lam_hi (got {lam_lo}, {lam_hi})")
    real_number("rtol", rtol, positive=True)
    statics: dict = {}

    def static(lam):
        if lam not in statics:
            Ws, ok, _ = full_static_state(model, dT, lam)
            statics[lam] = (Ws, ok)
        return statics[lam]

    lam_s = float(lam_hi if sigma_at is None else sigma_at)
    Ws, ok = static(lam_s)
    k = aeroelastic_eigs(model, Ws, dT, lam_s)
    re, im = growth_rates(k, aero_damping(model, lam_s))
    j = int(np.argmax(re))
    omega_hint = float(max(im[j], 1.0))
    sigma = float(re[j])
    if sigma > 0:
        lo_tau = tau_end if model.config.aero.C_a == 0.0 else 30.0
        tau_end = float(np.clip(12.0 / sigma, lo_tau, max(lo_tau, max_tau)))
        growth_tol = float(min(growth_tol, 0.25 * sigma))
    dtau = 2 * np.pi / (steps_per_period * omega_hint)
    dt = dtau / model.omega0
    n_steps = int(np.ceil(tau_end / dtau))
    every = max(1, steps_per_period // 20)
    Mb = model.M_b
    nb = model.n_b
    count = [0]
    statuses: list[str] = []

    def rate(lam):
        count[0] += 1
        Ws, ok = static(lam)
        integ = FullOrderIntegrator(model, dT, lam, dt, rtol=newton_rtol)
        W0 = Ws + perturbation * model.h * perturbation_shape(model, Ws, dT, seed=seed)
        run = integ.run(W0, None, n_steps, record_every=every, energy=False,
                        record_state=True)
        statuses.append(run.status)
        if run.status not in ("ok",) or run.W is None or len(run.t) < 16:
            return np.inf if run.status in ("amplitude_limit", "nonfinite") else np.nan
        d = run.W[:, :nb] - Ws[:nb]
        e = np.sqrt(np.maximum(np.einsum("ti,ti->t", d, (Mb @ d.T).T), 0.0))
        g, _ = linear_growth(run.t * model.omega0, e)
        return g

    g_lo, g_hi = rate(lam_lo), rate(lam_hi)
    nan = float("nan")
    if not (g_lo <= growth_tol < g_hi):
        return FullOnset(float(dT), nan, (lam_lo, lam_hi), (float(g_lo), float(g_hi)),
                         growth_tol, count[0], tau_end, dtau, tuple(statuses))
    lo, hi = lam_lo, lam_hi
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        g = rate(mid)
        if not np.isfinite(g) and not g == np.inf:
            return FullOnset(float(dT), nan, (lo, hi), (float(g_lo), float(g_hi)), growth_tol,
                             count[0], tau_end, dtau, tuple(statuses))
        if g > growth_tol:
            hi, g_hi = mid, g
        else:
            lo, g_lo = mid, g
    return FullOnset(float(dT), 0.5 * (lo + hi), (lo, hi), (float(g_lo), float(g_hi)),
                     growth_tol, count[0], tau_end, dtau, tuple(statuses))
