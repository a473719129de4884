"""Time-domain simulation of the reduced-order model and its analysis.

* :func:`simulate`: the ROM's static state ``q_s(dT, lambda)``, a small
  perturbation, Newmark integration (:class:`solver.rom.integrator.NewmarkStepper`),
  then the analysis: growth rate of the perturbation, limit-cycle amplitude and a
  regime label (``stable``, ``flutter_lco``, ``buckled_static``, ``chaotic``,
  ``diverged``).
* :func:`time_domain_onset`: the flutter onset ``lambda`` found by bisection on the
  sign of the growth rate of a small perturbation (what :command:`smahc validate`
  compares with the damped frequency-domain boundary).
* :func:`lco_diagram`: limit-cycle amplitude against ``lambda`` (bifurcation
  diagram), each ``lambda`` started from the previous one's final state.

Units: the integrator works in ``tau = omega0 t``; this module takes and returns
physical seconds. Amplitudes are deflections from the initial shape over ``h``
(formulation sec. 7): ``lco_amplitude_over_h`` is the largest ``|w|/h`` over the
nodes and the settled cycles, ``lco_amplitude_075`` the largest ``|w|/h`` at
``(0.75 a, 0.5 b)`` (the point the panel-flutter literature plots).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

REGIMES = ("stable", "flutter_lco", "buckled_static", "chaotic", "diverged")

#: default physical time step (s): ~40 steps a period at 250 Hz (environment.md)
DEFAULT_DT = 1.0e-4


@dataclass(frozen=True)
class SimulationResult:
    """One simulation of the ROM at fixed ``(dT, lambda)``.

    Attributes
    ----------
    dT, lam : float
    t : ndarray, shape (m,)
        Recorded times (s).
    q : ndarray, shape (m, N)
        Recorded modal coordinates.
    w_075 : ndarray, shape (m,)
        ``w/h`` at ``(0.75 a, 0.5 b)`` (or the nearest node).
    q_static : ndarray, shape (N,)
        The ROM static state the perturbation was added to.
    static_converged : bool
    wmax_over_h : float
        Signed largest ``|w|/h`` over the nodes and the whole record.
    growth_rate : float
        Exponential growth rate of the perturbation (1/s) fitted while it is small;
        negative when it decays.
    lco_amplitude_over_h : float
        Largest ``|w|/h`` over the nodes in the settled part (NaN unless ``flutter_lco``).
    lco_amplitude_075 : float
        Largest ``|w|/h`` at ``(0.75 a, 0.5 b)`` in the settled part (NaN unless LCO).
    lco_location : tuple of float
        ``(x, y)`` (m) of the node where ``lco_amplitude_over_h`` occurs.
    regime : str
        One of :data:`REGIMES`.
    status : str
        Integrator status (``"ok"``, ``"newton_not_converged"``, ``"nonfinite"``).
    steps : int
    dt : float
        Physical time step (s).
    """

    dT: float
    lam: float
    t: np.ndarray
    q: np.ndarray
    w_075: np.ndarray
    q_static: np.ndarray
    static_converged: bool
    wmax_over_h: float
    growth_rate: float
    lco_amplitude_over_h: float
    lco_amplitude_075: float
    lco_location: tuple
    regime: str
    status: str
    steps: int
    dt: float
    notes: tuple = field(default=())


def rom_static(rom, dT: float, lam: float = 0.0):
    """ROM static state at ``(dT, lambda)`` by continuation from rest.

    Returns
    -------
    q : ndarray, shape (N,)
    converged : bool
    """
    from solver.rom.static import rom_static_state_at

    st, _ = rom_static_state_at(rom, dT, lam)
    return np.asarray(st.q), bool(st.converged)


def branch_static(rom, dT: float, lam: float = 0.0):
    """The static state of the branch continued from ``lambda = 0`` at ``(dT, lambda)``.

    :class:`solver.rom.static.StaticBranch` (the branch the frequency-domain analysis
    follows: no jump to a remote branch). Past the branch's end (a fold: no equilibrium
    nearby, the panel snaps away) the branch's last state below ``lambda`` is returned with
    ``converged`` False and a note.

    Returns
    -------
    q : ndarray, shape (N,)
    converged : bool
    note : str
        Empty when the state is the branch's at ``lambda``.
    """
    from solver.rom.static import StaticBranch

    br = StaticBranch(rom, dT)
    q = br.at(lam)
    if q is not None:
        return np.asarray(q), True, ""
    end = br.last_below(lam)
    if end is None:
        return np.zeros(rom.N), False, "the ROM static state did not converge: started from rest"
    return (np.asarray(end[1]), False,
            f"no static state on the branch at lambda = {lam:g}: it ends (a fold) above "
            f"{end[0]:.6g}; started from its last state there (the panel snaps away)")


def _node_index(rom, x, y):
    ny1, nx1, _ = rom.w_nodes.shape
    i = int(round(x / rom.a * (nx1 - 1)))
    j = int(round(y / rom.b * (ny1 - 1)))
    return j, i


def _peaks(y: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of ``y`` (strict on the left)."""
    if len(y) < 3:
        return np.zeros(0, dtype=int)
    return np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1


def growth_rate_of(t: np.ndarray, dev: np.ndarray, limit: float | None = None) -> float:
    """Exponential growth rate (1/[t]) of an oscillation from its peaks.

    Parameters
    ----------
    t : ndarray, shape (m,)
    dev : ndarray, shape (m,)
        A non-negative measure of the perturbation (e.g. ``|w - w_s|``).
    limit : float, optional
        Only peaks below this value enter the fit (the linear range).

    Returns
    -------
    float
        Slope of ``log(peak)`` against time, fitted over the second half of the
        peaks in range (after the initial transient); NaN with fewer than 4 peaks.
    """
    p = _peaks(dev)
    p = p[dev[p] > 0]
    if limit is not None:
        inside = dev[p] < limit
        if np.any(~inside):
            p = p[: np.argmin(inside)] if not inside[0] else p[: np.argmax(~inside)]
    if len(p) < 4:
        return float("nan")
    p = p[len(p) // 3:]
    slope = np.polyfit(t[p], np.log(dev[p]), 1)[0]
    return float(slope)


def simulate(rom, dT: float, lam: float, *, t_end: float = 1.0, dt: float = DEFAULT_DT,
             perturbation: float = 1e-2, record_every: int = 1, q0=None, v0=None,
             q_static=None, stepper=None, seed: int = 0) -> SimulationResult:
    """Simulate the ROM at fixed ``(dT, lambda)`` from its static state plus a perturbation.

    Parameters
    ----------
    rom : ReducedModel
    dT, lam : float
        Temperature rise (deg C) and nondimensional dynamic pressure.
    t_end : float
        Duration (s).
    dt : float
        Physical time step (s); the integrator uses ``omega0 dt``.
    perturbation : float
        Initial perturbation (in ``q``, i.e. about ``w/h``) added to the static state
        along a fixed seeded random combination of the basis (unit 2-norm).
    record_every : int
        Record every that many steps.
    q0, v0 : ndarray, optional
        Start from this state instead (``q_static`` is still used for the analysis).
    q_static : ndarray, optional
        Precomputed static state.
    stepper : NewmarkStepper, optional
        Reused integrator (its ``dt`` must be ``omega0 dt``).
    seed : int
        Seed of the perturbation direction.

    Returns
    -------
    SimulationResult
    """
    from solver.rom.integrator import NewmarkStepper

    notes: list[str] = []
    if q_static is None:
        qs, ok, note = branch_static(rom, dT, lam)
        if note:
            notes.append(note)
    else:
        qs, ok = np.asarray(q_static, float), True
    dtau = rom.omega0 * dt
    if stepper is None:
        stepper = NewmarkStepper(rom.cubic_system(), dtau, n_slots=1)
    if q0 is None:
        d = np.random.default_rng(seed).standard_normal(rom.N)
        q0 = qs + perturbation * d / np.linalg.norm(d)
    v0 = np.zeros(rom.N) if v0 is None else v0
    n_steps = int(np.ceil(t_end / dt))
    res = stepper.integrate(q0, v0, dT, lam, n_steps=n_steps, record_every=record_every)
    t = res.t_recorded / rom.omega0
    q = res.q_recorded
    wn = rom.w_nodes.reshape(-1, rom.N)
    j, i = _node_index(rom, 0.75 * rom.a, 0.5 * rom.b)
    w075 = q @ rom.w_nodes[j, i, :]
    w_all = q @ wn.T  # (m, n_nodes)
    ws_all = wn @ qs
    dev = np.max(np.abs(w_all - ws_all[None, :]), axis=1)
    k = np.argmax(np.max(np.abs(w_all), axis=0))
    kk = np.argmax(np.abs(w_all[:, k]))
    wmax = float(w_all[kk, k])
    growth = growth_rate_of(t, dev, limit=0.1) if len(t) > 4 else float("nan")
    regime, lco, lco075, loc = _classify(rom, res.status, t, dev, w_all, w075, growth, notes)
    return SimulationResult(float(dT), float(lam), t, q, w075, qs, ok, wmax, growth, lco,
                            lco075, loc, regime, res.status, res.steps_done, float(dt),
                            tuple(notes))


def _classify(rom, status, t, dev, w_all, w075, growth, notes):
    nan = float("nan")
    none = (nan, nan, (nan, nan))
    if status != "ok" or not np.all(np.isfinite(w_all)) or np.max(np.abs(w_all)) > 50:
        return ("diverged",) + none
    m = len(t)
    tail = slice(int(0.7 * m), m)
    dtail = dev[tail]
    start = dev[0] if dev[0] > 0 else np.max(dev[: max(2, m // 20)])
    if np.max(dtail) < 0.5 * start and (not np.isfinite(growth) or growth <= 0):
        return ("stable",) + none
    # settled motion: static (no oscillation) or periodic or irregular
    wt = w_all[tail]
    swing = np.max(wt, axis=0) - np.min(wt, axis=0)
    if np.max(swing) < 1e-3 and np.max(dtail) > 0.5 * start:
        notes.append("the perturbation settled on another static state")
        return ("buckled_static",) + none
    pk = _peaks(dtail)
    amps = dtail[pk] if len(pk) else np.array([np.max(dtail)])
    spread = (np.max(amps) - np.min(amps)) / max(np.max(amps), 1e-300)
    k = np.argmax(np.max(np.abs(wt), axis=0))
    ny1, nx1, _ = rom.w_nodes.shape
    jj, ii = divmod(int(k), nx1)
    loc = (ii / (nx1 - 1) * rom.a, jj / (ny1 - 1) * rom.b)
    lco = float(np.max(np.abs(wt[:, k])))
    lco075 = float(np.max(np.abs(w075[tail])))
    if spread < 0.05:
        return "flutter_lco", lco, lco075, loc
    notes.append(f"the settled peaks vary by {100 * spread:.0f} %: not periodic")
    return "chaotic", lco, lco075, loc


@dataclass(frozen=True)
class OnsetResult:
    """Time-domain flutter onset at one temperature.

    Attributes
    ----------
    dT : float
    lambda_cr_time : float
        Midpoint of the final bracket (NaN when no sign change was bracketed).
    bracket : tuple of float
        ``(lambda_stable, lambda_unstable)``.
    growth : tuple of float
        Growth rates (1/s) at the bracket ends.
    tol : float
        Relative bracket width reached.
    simulations : int
    """

    dT: float
    lambda_cr_time: float
    bracket: tuple
    growth: tuple
    tol: float
    simulations: int


def time_domain_onset(rom, dT: float, lam_lo: float, lam_hi: float, *, rtol: float = 1e-3,
                      periods: float = 60.0, dt: float = DEFAULT_DT,
                      perturbation: float = 1e-5) -> OnsetResult:
    """Flutter onset by bisection on the sign of the growth rate of a small perturbation.

    Parameters
    ----------
    rom : ReducedModel
    dT : float
    lam_lo, lam_hi : float
        A bracket: stable at ``lam_lo``, unstable at ``lam_hi`` (checked).
    rtol : float
        Stop when the bracket is narrower than ``rtol * lam``.
    periods : float
        Simulated duration in periods of the panel's flutter frequency
        (estimated from ``omega/omega0 ~ 50``); longer resolves slower growth.
    dt : float
        Physical time step (s).
    perturbation : float
        Size of the perturbation (small: the linear regime).

    Returns
    -------
    OnsetResult
    """
    from solver.rom.integrator import NewmarkStepper

    stepper = NewmarkStepper(rom.cubic_system(), rom.omega0 * dt, n_slots=1)
    count = [0]
    t_end = periods * 2 * np.pi / (50.0 * rom.omega0)

    def rate(lam):
        count[0] += 1
        r = simulate(rom, dT, lam, t_end=t_end, dt=dt, perturbation=perturbation,
                     stepper=stepper)
        return r.growth_rate if r.regime != "diverged" else np.inf

    g_lo, g_hi = rate(lam_lo), rate(lam_hi)
    nan = float("nan")
    if not (g_lo < 0 < g_hi):
        return OnsetResult(float(dT), nan, (lam_lo, lam_hi), (g_lo, g_hi), nan, count[0])
    lo, hi = lam_lo, lam_hi
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:  # the bracket is at float resolution (rtol below it)
            break
        g = rate(mid)
        if g > 0:
            hi, g_hi = mid, g
        else:
            lo, g_lo = mid, g
    return OnsetResult(float(dT), 0.5 * (lo + hi), (lo, hi), (g_lo, g_hi), (hi - lo) / hi,
                       count[0])


@dataclass(frozen=True)
class LCODiagram:
    """Limit-cycle amplitude against ``lambda``.

    Attributes
    ----------
    dT : float
    lam : ndarray, shape (m,)
    amplitude_over_h : ndarray, shape (m,)
        ``lco_amplitude_over_h`` (0 where stable, NaN where diverged/static).
    amplitude_075 : ndarray, shape (m,)
    regime : tuple of str
    """

    dT: float
    lam: np.ndarray
    amplitude_over_h: np.ndarray
    amplitude_075: np.ndarray
    regime: tuple


def lco_diagram(rom, dT: float, lams, *, t_end: float = 1.0, dt: float = DEFAULT_DT,
                perturbation: float = 1e-2, progress=None) -> LCODiagram:
    """Limit-cycle amplitude over ``lambda`` (each run continued from the previous state)."""
    from solver.rom.integrator import NewmarkStepper

    stepper = NewmarkStepper(rom.cubic_system(), rom.omega0 * dt, n_slots=1)
    lams = np.asarray(lams, float)
    amp = np.full(len(lams), np.nan)
    amp075 = np.full(len(lams), np.nan)
    regimes = []
    q_prev = v_prev = None
    for i, lam in enumerate(lams):
        qs, ok, _ = branch_static(rom, dT, lam)
        q0 = None
        if q_prev is not None:
            q0, v0 = q_prev, v_prev
        else:
            v0 = None
        r = simulate(rom, dT, lam, t_end=t_end, dt=dt, perturbation=perturbation, q0=q0, v0=v0,
                     q_static=qs if ok else None, stepper=stepper)
        regimes.append(r.regime)
        if r.regime == "stable":
            amp[i] = amp075[i] = 0.0
            q_prev = v_prev = None
        elif r.regime in ("flutter_lco", "chaotic"):
            amp[i], amp075[i] = r.lco_amplitude_over_h, r.lco_amplitude_075
            q_prev = r.q[-1].copy()
            v_prev = None
        if progress is not None:
            progress(i + 1)
    return LCODiagram(float(dT), lams, amp, amp075, tuple(regimes))
