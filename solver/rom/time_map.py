r"""The time-domain map: the certified ROM integrated at every point of a ``(dT, lambda)`` grid.

Contract
--------
* :func:`time_map_rom`: a certified ROM over a temperature range (one
  :func:`solver.rom.reduce.reduce_model` call, disk-cached) with the certificate at the
  map temperatures it serves; :func:`solver.rom.temperature_family.rom_family` splits the
  map's temperatures into ranges, one such ROM each, bisecting a range whose certificate
  fails (``smahc time-map`` uses the family).
* :func:`time_map`: at each ``(dT, lambda)`` (with a family: the member serving ``dT``)
  the ROM's aerostatic state ``q_s`` (continued
  along ``lambda`` at each ``dT``), a perturbation of size ``perturbation`` along the fixed
  seeded direction of :func:`solver.rom.simulate.simulate`, the Newmark integration of all
  ``lambda`` of one ``dT`` (by default each panel's record in one call of the serial
  kernel, the panels shared among threads; or, ``engine="lanes"``, as one batch of the
  lane kernel :mod:`solver.rom.lanes`, one panel per SIMD lane), then the analysis of
  :func:`solver.rom.simulate.simulate` (growth rate, limit-cycle amplitude, its
  classifier) mapped onto :data:`REGIMES`. Returns a :class:`TimeMap`.
* :func:`eigen_at`: what the frequency-domain stability map
  (:func:`solver.flutter.stability_map`) says at the same points under the damped
  criterion (:data:`EIGEN_LABELS`), with the real part of its least stable root
  ``sigma = max Re(Omega)`` (1/s).
* :func:`agreement`: the two compared point by point, off the band where
  ``|sigma| t_end < BAND_EFOLDS`` (the record cannot resolve the sign of the growth;
  docs/validation.md, "The time-domain map"), with each disagreement and its distance to
  the nearest interval end; the temperatures no ROM could be certified at (a flagged
  member of a family) counted apart.

Regimes (:data:`REGIMES`)
-------------------------
``stable``
    The perturbation decays (simulate's ``stable``; or a slow oscillation whose peaks fall
    steadily with a negative growth rate).
``flutter``
    A limit cycle (simulate's ``flutter_lco``) or an oscillation still growing at
    ``t_end`` (positive growth rate, rising peaks).
``chaotic``
    Settled, not periodic.
``snap``
    The panel settled on another static state (simulate's ``buckled_static``).
``diverged``
    The integration failed or ``|w| > 50 h``.

Units: seconds, ``w/h``; ``growth_rate`` in 1/s; ``lco_amplitude`` the largest ``|w|/h``
over the nodes in the settled part (NaN unless a limit cycle).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numba
import numpy as np

from solver.errors import SmahcInputError

__all__ = ["REGIMES", "EIGEN_LABELS", "BAND_EFOLDS", "TimeMap", "EigenAt", "Agreement",
           "time_map_rom", "time_map", "eigen_at", "fe_check_beyond_fold", "agreement",
           "check_grid"]

REGIMES = ("stable", "flutter", "chaotic", "snap", "diverged")
EIGEN_LABELS = ("stable", "flutter", "beyond_fold", "divergence", "unknown")

#: the band: a point whose least stable root has ``|Re Omega| t_end`` below this many
#: e-foldings is not resolved by the record (derivation in docs/validation.md)
BAND_EFOLDS = 1.0

#: simulate's regime -> the time map's
_FROM_SIMULATE = {"stable": "stable", "flutter_lco": "flutter", "buckled_static": "snap",
                  "chaotic": "chaotic", "diverged": "diverged"}


# ----------------------------------------------------------------------------- input
def check_grid(dTs, lams, t_end: float, dt: float, perturbation: float, *,
               max_steps: int | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Validate a time-map grid before anything is built.

    Parameters
    ----------
    dTs, lams : array_like
        Temperature rises (deg C) and dynamic pressures ``lambda >= 0``; non-empty, finite.
    t_end, dt : float
        Record length and physical time step (s), positive.
    perturbation : float
        Initial perturbation (~ ``w/h``), positive.
    max_steps : int, optional
        Limit on the total time steps (default :data:`solver.limits.MAX_STEPS`).

    Returns
    -------
    dTs, lams : ndarray
    steps : int
        Time steps of one point, ``ceil(t_end / dt)``.

    Raises
    ------
    SmahcInputError
        Naming the field (``--dT``, ``--lam``, ``--t-end``, ``--dt``, ``--perturbation``).
    """
    from solver import limits

    dTs = np.asarray(dTs, dtype=float).ravel()
    lams = np.asarray(lams, dtype=float).ravel()
    if dTs.size == 0 or not np.all(np.isfinite(dTs)):
        raise SmahcInputError("--dT", "must be a non-empty list of finite temperatures")
    if lams.size == 0 or not np.all(np.isfinite(lams)):
        raise SmahcInputError("--lam", "must be a non-empty list of finite values")
    if np.any(lams < 0):
        raise SmahcInputError("--lam", f"must be >= 0 (got {float(lams.min()):g})")
    for v in lams:
        limits.check_lambda(float(v), "--lam")
    for v in dTs:
        limits.check_temperature_rise(float(v), "--dT")
    for name, v in (("--t-end", t_end), ("--dt", dt), ("--perturbation", perturbation)):
        if isinstance(v, bool) or not np.isfinite(v) or v <= 0:
            raise SmahcInputError(name, f"must be a positive finite number (got {v!r})")
    if len(np.unique(dTs)) != dTs.size:
        raise SmahcInputError("--dT", "has repeated temperatures")
    if len(np.unique(lams)) != lams.size:
        raise SmahcInputError("--lam", "has repeated values")
    limits.check_steps(t_end, dt, runs=dTs.size * lams.size,
                       max_steps=limits.MAX_STEPS if max_steps is None else int(max_steps))
    return dTs, lams, int(np.ceil(t_end / dt))


# ----------------------------------------------------------------------------- the ROM
def time_map_rom(config, dTs, n_modes: int = 8, *, cache=True, certify_dT=None,
                 max_basis: int | None = None, dT_grid=None):
    """The certified ROM of a time map: one :func:`reduce_model` call over the range of ``dTs``.

    The coefficient grid is :func:`solver.rom.reduce.default_dT_grid` (-20 .. 200 C, the
    one every ROM command uses) widened to cover ``dTs``; the certificate is taken at
    every temperature of ``dTs`` (its enrichment adds the FE flutter and aerostatic shapes
    where it fails, then in-vacuo modes, up to ``max_basis``).

    Parameters
    ----------
    config : PanelConfig or str or PanelModel
    dTs : array_like
    n_modes : int
        In-vacuo modes requested.
    cache : bool or path
    certify_dT : array_like, optional
        Certify at these temperatures instead (default: every one of ``dTs``).
    max_basis : int, optional
        Largest basis of the enrichment (default
        :data:`solver.rom.reduce.DEFAULT_MAX_BASIS`).
    dT_grid : array_like, optional
        The coefficient grid instead of the default (it must contain every ``dT``
        certified; a coarse grid builds faster and interpolates the coefficients over
        wider intervals).

    Returns
    -------
    ReducedModel
    """
    from solver.rom.reduce import default_dT_grid, reduce_model

    dTs = np.asarray(dTs, dtype=float).ravel()
    cfg = getattr(config, "config", config)
    if isinstance(cfg, str):
        from solver.config import load_config

        cfg = load_config(cfg)
    lo = min(-20.0, float(np.floor(dTs.min() / 2.5) * 2.5) - 2.5)
    hi = max(200.0, float(np.ceil(dTs.max() / 2.5) * 2.5) + 2.5)
    grid = None if (lo == -20.0 and hi == 200.0) else default_dT_grid(cfg, lo, hi)
    if dT_grid is not None:
        grid = np.asarray(dT_grid, dtype=float)
    kw = {} if max_basis is None else {"max_basis": int(max_basis)}
    return reduce_model(config, n_modes=n_modes, dT_grid=grid, cache=cache,
                        certify_dT=sorted(float(x) for x in
                                          (dTs if certify_dT is None else certify_dT)), **kw)


# ----------------------------------------------------------------------------- result
@dataclass(frozen=True)
class TimeMap:
    """Time-domain regimes of the ROM over a ``(dT, lambda)`` grid.

    Attributes
    ----------
    dT : ndarray, shape (m,)
        Temperature rises (deg C).
    lam : ndarray, shape (k,)
        Dynamic pressures ``lambda``.
    regime : tuple of tuple of str, shape (m, k)
        One of :data:`REGIMES` per point.
    growth_rate : ndarray, shape (m, k)
        Exponential growth rate of the perturbation (1/s) from the peaks while it is
        below ``0.1 h`` (:func:`solver.rom.simulate.growth_rate_of`); NaN with fewer than
        4 peaks.
    lco_amplitude : ndarray, shape (m, k)
        Largest ``|w|/h`` over the nodes in the settled part; NaN unless a limit cycle.
    static_converged : ndarray of bool, shape (m, k)
        The ROM aerostatic state converged (else the panel started from rest).
    status : tuple of tuple of str, shape (m, k)
        Integrator status per point (``ok``, ``newton_not_converged``, ``nonfinite``).
    t_end, dt, perturbation : float
        Record length (s), time step (s), initial perturbation (~ ``w/h``).
    n_modes : int
        ROM basis size ``N`` (the largest over the family's members).
    notes : tuple of str
        What happened at particular points (static state not converged, ...).
    member : ndarray of int, shape (m,), optional
        Index of the :class:`~solver.rom.temperature_family.RomFamily` member that served
        each ``dT`` (0 for a single ROM).
    n_modes_dT : ndarray of int, shape (m,), optional
        Basis size of the ROM at each ``dT``.
    certified : ndarray of bool, shape (m,), optional
        The ROM at each ``dT`` passed its certificate (there); False marks a flagged
        member's temperatures (:func:`agreement` counts them apart).
    """

    dT: np.ndarray
    lam: np.ndarray
    regime: tuple
    growth_rate: np.ndarray
    lco_amplitude: np.ndarray
    static_converged: np.ndarray
    status: tuple
    t_end: float
    dt: float
    perturbation: float
    n_modes: int
    notes: tuple = field(default=())
    member: np.ndarray | None = None
    n_modes_dT: np.ndarray | None = None
    certified: np.ndarray | None = None


def _static_states(rom, dT: float, lams: np.ndarray):
    """ROM aerostatic states at ``(dT, lams)``: the ``dT`` path of
    :func:`rom_static_state_at`, then one ``lambda`` path through the sorted ``lams`` in
    steps of at most 50 (as at a single point). A point the path misses (past a fold of
    the ROM's branch) is not solved again from ``lambda = 0`` as :func:`simulate` would:
    that continuation takes 0.5-1 s a point and, past a fold, fails the same way (the
    panel then starts from rest, as in :func:`simulate`)."""
    from solver.rom.static import rom_static_path, rom_static_state_at

    N = rom.N
    qs = np.zeros((lams.size, N))
    ok = np.zeros(lams.size, dtype=bool)
    st0, _ = rom_static_state_at(rom, dT, 0.0)
    if not st0.converged:
        return qs, ok
    order = np.argsort(lams)
    pts = [0.0]
    where = {}
    for i in order:
        lam = float(lams[i])
        if lam == 0.0:
            qs[i], ok[i] = st0.q, True
            continue
        n = max(1, int(np.ceil((lam - pts[-1]) / 50.0)))
        pts += list(np.linspace(pts[-1], lam, n + 1)[1:])
        where[len(pts) - 1] = i
    if len(pts) > 1:
        path = rom_static_path(rom, np.array(pts), "lam", dT=dT, q0=st0.q, seed=False)
        for j, i in where.items():
            s = path.states[j]
            if s.converged:
                qs[i], ok[i] = s.q, True
    return qs, ok


def _peak_values(y: np.ndarray) -> np.ndarray:
    """The local maxima of a sampled ``y``, each refined by the parabola through it and its
    two neighbours (a sine sampled 10 times a period: within 0.5 % instead of 5 %)."""
    from solver.rom.simulate import _peaks

    p = _peaks(y)
    if len(p) == 0:
        return np.zeros(0)
    y0, y1, y2 = y[p - 1], y[p], y[p + 1]
    curv = y0 - 2 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        vert = y1 - (y0 - y2) ** 2 / (8 * curv)
    return np.where(curv < 0, np.maximum(vert, y1), y1)


def _refine(regime: str, t: np.ndarray, dev: np.ndarray, growth: float, w_tail: np.ndarray,
            amp: float) -> tuple[str, float]:
    """simulate's regime and LCO amplitude -> :data:`REGIMES` and the amplitude.

    simulate's test of a settled cycle (the peaks of the last 30 % within 5 %) sees every
    sample; on a record of every few steps the sampled peaks scatter by up to
    ``1 - cos(pi / n)`` (n samples a period), so its ``chaotic`` is re-tested on the peaks
    refined by :func:`_peak_values` (a cycle: ``flutter`` with the refined amplitude).
    Then an unsettled ``chaotic`` whose peaks rise (fall) steadily with a positive
    (negative) growth rate is a growing oscillation (a slow decay): ``flutter``
    (``stable``).
    """
    out = _FROM_SIMULATE[regime]
    if out not in ("chaotic", "flutter"):
        return out, float("nan")
    m = len(dev)
    pk = _peak_values(dev[int(0.7 * m):])
    k = int(np.argmax(np.max(np.abs(w_tail), axis=0)))
    wk = np.abs(w_tail[:, k])
    peaks_k = _peak_values(wk)
    amp_ref = float(max(np.max(peaks_k), np.max(wk))) if len(peaks_k) else amp
    if out == "flutter":
        return out, amp_ref
    if len(pk) >= 3 and (pk.max() - pk.min()) / max(pk.max(), 1e-300) < 0.05:
        return "flutter", amp_ref
    if not np.isfinite(growth):
        return out, float("nan")
    half = _peak_values(dev[m // 2:])
    if len(half) < 4:
        return out, float("nan")
    r = np.diff(np.log(np.maximum(half, 1e-300)))
    if growth > 0 and np.mean(r > 0) >= 0.9:
        return "flutter", float("nan")
    if growth < 0 and np.mean(r < 0) >= 0.9:
        return "stable", float("nan")
    return out, float("nan")


def _serial_records(steppers, q0, dT, lams, n_steps, record_every, rec, last, stat):
    """Each panel's record in one :meth:`NewmarkStepper.integrate` call, the panels dealt
    out to ``len(steppers)`` threads (one stepper each: they are not thread-safe). A panel
    whose Newton iterations fail is integrated again at a quarter of the step (the same
    instants recorded). Returns the panels so retried."""
    from solver.rom.integrator import NewmarkStepper, run_chunks

    k, N = q0.shape
    n = len(steppers)

    fine: dict = {}

    def chunk(s):
        for b in range(s, k, n):
            one = steppers[s].integrate(q0[b], np.zeros(N), float(dT), float(lams[b]),
                                        n_steps=n_steps, record_every=record_every)
            if one.status != "ok":
                # Newton failed: the step is too coarse for this motion; once more at a
                # quarter of it, recording the same instants
                st = fine.get(s)
                if st is None:
                    st = fine[s] = NewmarkStepper(steppers[s].system, steppers[s].dt / 4,
                                                  n_slots=1)
                one = st.integrate(q0[b], np.zeros(N), float(dT), float(lams[b]),
                                   n_steps=4 * n_steps, record_every=4 * record_every)
                retried.append(b)
            m1 = len(one.q_recorded)
            rec[:m1, b, :] = one.q_recorded
            last[b], stat[b] = m1 - 1, one.status

    retried: list[int] = []
    run_chunks(chunk, n)
    return sorted(retried)


def time_map(rom, dTs, lams, *, t_end: float = 0.5, dt: float = 1e-4,
             perturbation: float = 1e-2, seed: int = 0, record_every: int = 1,
             max_steps: int | None = None, engine: str = "serial",
             progress=None) -> TimeMap:
    """Integrate the ROM from a perturbed aerostatic state at every ``(dT, lambda)``.

    Parameters
    ----------
    rom : ReducedModel or RomFamily
        Its grid must contain every ``dT`` (:func:`time_map_rom`). A
        :class:`~solver.rom.temperature_family.RomFamily`: each ``dT`` is integrated with
        the member serving it (:meth:`RomFamily.member_index`), the member's rows of the
        map computed as with that ROM alone.
    dTs : array_like, shape (m,)
        Temperature rises (deg C).
    lams : array_like, shape (k,)
        ``lambda >= 0``.
    t_end, dt : float
        Record length and time step (s); the integrator works in ``tau = omega0 t``.
    perturbation : float
        Size of the initial perturbation (2-norm in ``q``, ~ ``w/h``) along the seeded
        direction of :func:`solver.rom.simulate.simulate` (the same ``seed``).
    seed : int
    record_every : int
        Steps between recorded states, the steps of one batched call (1: every step, as
        :func:`simulate`; each call re-packs the coefficients of every panel, so 1 costs
        several times more).
    max_steps : int, optional
        Limit on ``m k ceil(t_end / dt)`` (default :data:`solver.limits.MAX_STEPS`).
    engine : {"serial", "lanes"}
        ``"serial"`` (default): each panel's whole record in one call of the serial kernel
        (:meth:`NewmarkStepper.integrate`, as :func:`simulate`), the panels of one ``dT``
        shared among ``numba.get_num_threads()`` threads. ``"lanes"``: all panels of one
        ``dT`` as one batch of the lane kernel (:meth:`NewmarkStepper.advance`), one call
        per recorded state. Both record the same states; the batch re-packs every panel's
        coefficients at each call and restarts the predictor's history, which makes it
        several times slower when recording every step (docs/performance.md).
    progress : callable, optional
        Called with the number of temperatures done.

    Returns
    -------
    TimeMap
    """
    dTs, lams, n_steps = check_grid(dTs, lams, t_end, dt, perturbation, max_steps=max_steps)
    if isinstance(record_every, bool) or int(record_every) != record_every or record_every < 1:
        raise SmahcInputError("record_every", f"must be an integer >= 1 (got {record_every!r})")
    if engine not in ("serial", "lanes"):
        raise SmahcInputError("engine", f"must be 'serial' or 'lanes' (got {engine!r})")
    kw = {"t_end": t_end, "dt": dt, "perturbation": perturbation, "seed": seed,
          "record_every": int(record_every), "n_steps": n_steps, "engine": engine}
    members = getattr(rom, "members", None)
    if members is None:
        tm = _time_map_one(rom, dTs, lams, progress=progress, **kw)
        cert = bool((rom.certificate or {}).get("passed", True))
        return replace(tm, member=np.zeros(dTs.size, dtype=int),
                       n_modes_dT=np.full(dTs.size, tm.n_modes, dtype=int),
                       certified=np.full(dTs.size, cert))
    idx = np.array([rom.member_index(float(d)) for d in dTs], dtype=int)
    parts = {}
    done = [0]
    for i in sorted(set(idx.tolist())):
        rows = np.flatnonzero(idx == i)

        def step(n, base=done[0]):
            if progress is not None:
                progress(base + n)

        parts[i] = (rows, _time_map_one(members[i].rom, dTs[rows], lams, progress=step, **kw))
        done[0] += rows.size
    m, k = dTs.size, lams.size
    regime, status = [None] * m, [None] * m
    growth, lco = np.full((m, k), np.nan), np.full((m, k), np.nan)
    conv = np.zeros((m, k), dtype=bool)
    notes: list[str] = []
    for _i, (rows, tm) in parts.items():
        for r_local, r in enumerate(rows):
            regime[r], status[r] = tm.regime[r_local], tm.status[r_local]
        growth[rows], lco[rows], conv[rows] = tm.growth_rate, tm.lco_amplitude, tm.static_converged
        notes += list(tm.notes)
    nN = np.array([members[i].N for i in idx], dtype=int)
    cert = np.array([members[i].passed for i in idx], dtype=bool)
    return TimeMap(dTs, lams, tuple(regime), growth, lco, conv, tuple(status), float(t_end),
                   float(dt), float(perturbation), int(nN.max()), tuple(notes), idx, nN, cert)


def _time_map_one(rom, dTs, lams, *, t_end, dt, perturbation, seed, record_every, n_steps,
                  engine, progress) -> TimeMap:
    """:func:`time_map` with one ROM (arguments checked)."""
    from solver.rom.integrator import NewmarkStepper
    from solver.rom.simulate import _classify, _node_index, growth_rate_of

    for d in dTs:
        rom.locate(float(d))  # inside the ROM's grid (raises naming dT otherwise)
    m, k, N = dTs.size, lams.size, rom.N
    system = rom.cubic_system()
    stepper = NewmarkStepper(system, rom.omega0 * dt, engine="lanes")
    serial = NewmarkStepper(system, rom.omega0 * dt, n_slots=1)
    serials = [serial] + [NewmarkStepper(system, rom.omega0 * dt, n_slots=1)
                          for _ in range(max(0, min(lams.size, numba.get_num_threads()) - 1))]
    d0 = np.random.default_rng(seed).standard_normal(N)
    d0 = perturbation * d0 / np.linalg.norm(d0)
    n_rec = n_steps // record_every
    n_steps = n_rec * record_every
    wn = rom.w_nodes.reshape(-1, N)
    j75, i75 = _node_index(rom, 0.75 * rom.a, 0.5 * rom.b)
    w75 = rom.w_nodes[j75, i75, :]
    regime = [[""] * k for _ in range(m)]
    status = [["ok"] * k for _ in range(m)]
    growth = np.full((m, k), np.nan)
    lco = np.full((m, k), np.nan)
    conv = np.zeros((m, k), dtype=bool)
    notes: list[str] = []
    rec = np.empty((n_rec + 1, k, N))
    info = stepper.make_info(k)
    t_all = np.arange(n_rec + 1) * (record_every * dt)
    for a_i, dT in enumerate(dTs):
        qs, ok = _static_states(rom, float(dT), lams)
        conv[a_i] = ok
        for b in np.flatnonzero(~ok):
            notes.append(f"dT = {dT:g}, lambda = {lams[b]:g}: the ROM static state did not "
                         "converge: started from rest")
        q = np.ascontiguousarray(qs + d0[None, :])
        q0 = q.copy()
        v = np.zeros((k, N))
        T = np.full(k, float(dT))
        a = np.ascontiguousarray(system.consistent_acceleration(q, v, T, lams))
        rec[0] = q
        last = np.full(k, n_rec)  # last valid record row per panel
        stat = ["ok"] * k
        live = np.ones(k, dtype=bool)
        if engine == "serial":
            for b in _serial_records(serials, q0, dT, lams, n_steps, record_every, rec, last,
                                     stat):
                notes.append(f"dT = {dT:g}, lambda = {lams[b]:g}: Newton failed at dt = "
                             f"{dt:g} s; integrated at dt / 4 ({stat[b]})")
        for r in range(1, n_rec + 1) if engine == "lanes" else ():
            res = stepper.advance(q, v, a, T, lams, n_steps=record_every, info=info)
            bad = live & ((res.status_code != 0) | ~np.all(np.abs(q) < 1e6, axis=1))
            if bad.any():
                for b in np.flatnonzero(bad):
                    stat[b] = res.status[b] if res.status_code[b] != 0 else "ok"
                    last[b] = r - 1
                    live[b] = False
                    # park the panel at its (finite) static state: ignored from here on
                    q[b], v[b] = qs[b], 0.0
                    a[b] = system.consistent_acceleration(qs[b], np.zeros(N), dT, lams[b])
            rec[r] = q
            if not live.any():
                break
        for b in [i for i, x in enumerate(stat) if x != "ok" and engine == "lanes"]:
            # the batch restarts the predictor's history at every call (q_{n-1} is not part
            # of the state it carries), which can fail in violent motion where one call of
            # the serial kernel over the whole record, as simulate makes, converges
            one = serial.integrate(q0[b], np.zeros(N), float(dT), float(lams[b]),
                                   n_steps=n_steps, record_every=record_every)
            m1 = len(one.q_recorded)
            rec[:m1, b, :] = one.q_recorded
            last[b], stat[b] = m1 - 1, one.status
            notes.append(f"dT = {dT:g}, lambda = {lams[b]:g}: batched integration "
                         f"failed; rerun in one serial call "
                         f"({one.status})")
        for b in range(k):
            n = last[b] + 1
            t = t_all[:n]
            qb = rec[:n, b, :]
            w_all = qb @ wn.T
            dev = np.max(np.abs(w_all - (wn @ qs[b])[None, :]), axis=1)
            g = growth_rate_of(t, dev, limit=0.1) if n > 4 else float("nan")
            st = stat[b]
            if n < n_rec + 1 and st == "ok":
                st = "nonfinite"
            pn: list[str] = []
            reg, amp, _, _ = _classify(rom, st, t, dev, w_all, qb @ w75, g, pn)
            regime[a_i][b], lco[a_i, b] = _refine(reg, t, dev, g, w_all[int(0.7 * n):],
                                                  amp)
            status[a_i][b] = st
            growth[a_i, b] = g
        if progress is not None:
            progress(a_i + 1)
    return TimeMap(dTs, lams, tuple(tuple(r) for r in regime), growth, lco, conv,
                   tuple(tuple(s) for s in status), float(t_end), float(dt),
                   float(perturbation), int(N), tuple(notes))


# ----------------------------------------------------------------------------- eigen side
@dataclass(frozen=True)
class EigenAt:
    """The frequency-domain map at the time map's points (damped criterion).

    Attributes
    ----------
    label : tuple of tuple of str, shape (m, k)
        :data:`EIGEN_LABELS`: ``stable``; ``flutter`` (inside a damped flutter
        interval); ``divergence``; ``beyond_fold`` (past the first fold of the aerostatic
        branch); ``unknown`` where the scan has no state (the static state at
        ``lambda = 0`` did not converge, or the scan stopped before ``lambda``:
        ``static_not_converged``).
    sigma : ndarray, shape (m, k)
        ``max_j Re(Omega_j)`` (1/s) of the least stable root, interpolated linearly in
        ``lambda`` between the scan's states of the branch the point lies on (``Omega``
        solves ``Omega^2 + g_a Omega + kbar = 0`` in ``omega0`` units); beyond a fold on
        the branch the scan continued on (NaN where it has none).
    ends : tuple of tuple of float, shape (m, *)
        Every interval end (start and finite end, any kind under the damped criterion)
        at each ``dT``.
    remote : tuple of tuple of str, shape (m, k)
        At a ``beyond_fold`` point, the stability of the branch the scan continued on
        after the snap-through (``stable``, ``flutter``, ``divergence``; ``none`` when
        the scan found no state there); ``""`` elsewhere.
    """

    label: tuple
    sigma: np.ndarray
    ends: tuple
    remote: tuple = ()


def _sigma_of_scan(scan, mu_over_M: float, omega0: float):
    """``(lam, branch, sigma)`` of the scan's states (sigma in 1/s)."""
    lam = np.asarray(scan.lam, float)
    kb = np.asarray(scan.kbar, complex)
    if lam.size == 0:
        return lam, np.zeros(0, int), np.zeros(0)
    g = np.sqrt(np.maximum(lam, 0.0) * mu_over_M)[:, None]
    root = np.sqrt(g**2 - 4 * kb + 0j)
    re = np.maximum((-g + root).real, (-g - root).real) / 2
    return lam, np.asarray(scan.branch, int), omega0 * np.max(re, axis=1)


def eigen_at(smap, lams, *, mu_over_M: float, omega0: float) -> EigenAt:
    """What the stability map says at ``(smap.dT, lams)`` under the damped criterion.

    Parameters
    ----------
    smap : StabilityMap
    lams : array_like, shape (k,)
    mu_over_M : float
        ``mu / M`` (``g_a = sqrt(lambda mu / M)``).
    omega0 : float
        Reference frequency (rad/s) of ``kbar`` (``PanelModel.omega0``).

    Returns
    -------
    EigenAt
    """
    lams = np.asarray(lams, float).ravel()
    labels, sig, ends = [], np.full((len(smap.scans), lams.size), np.nan), []
    remote = []
    for a_i, scan in enumerate(smap.scans):
        if scan is None:
            labels.append(("unknown",) * lams.size)
            remote.append(("",) * lams.size)
            ends.append(())
            continue
        ivs = scan.intervals_for("damped")
        fold = scan.lambda_fold if np.isfinite(scan.lambda_fold) else np.inf
        sl, br, ss = _sigma_of_scan(scan, mu_over_M, omega0)
        row, rrow = [], []
        for i, lam in enumerate(lams):
            j = 0 if lam < fold else _branch_at(sl, br, lam)
            lab = "stable" if j is not None else "none"
            for iv in ivs:
                if iv.branch != j or iv.kind == "fold":
                    continue
                end = np.inf if iv.end is None else iv.end
                if iv.start <= lam <= end:
                    lab = "flutter" if iv.kind == "flutter" else "divergence"
                    if lab == "divergence":
                        break
            if j is not None:
                on = br == j
                x, y = sl[on], ss[on]
                o = np.argsort(x)
                sig[a_i, i] = np.interp(lam, x[o], y[o])
            if lam >= fold:
                row.append("beyond_fold")
                rrow.append(lab)
            elif np.isfinite(scan.lam_scanned) and lam > scan.lam_scanned:
                row.append("unknown")
                rrow.append("")
                sig[a_i, i] = np.nan
            else:
                row.append(lab)
                rrow.append("")
        labels.append(tuple(row))
        remote.append(tuple(rrow))
        e = sorted({float(x) for iv in ivs for x in (iv.start, iv.end)
                    if x is not None and np.isfinite(x)})
        ends.append(tuple(e))
    return EigenAt(tuple(labels), sig, tuple(ends), tuple(remote))


def fe_check_beyond_fold(eig: EigenAt, rom, model, dTs, lams, *, tm=None,
                         im_tol: float = 1e-6) -> tuple[EigenAt, tuple]:
    """The FE's verdict where the eigen map's scan has no state past a fold.

    At a ``beyond_fold`` point with ``remote == "none"`` (the scan's continuation found no
    branch there) the ROM's aerostatic state ``q_s`` (continued along ``lambda``, the
    state the time domain starts from) is taken to the FE: Newton
    (:func:`solver.static.solve_static`) from ``W_b = Phi q_s`` with the membrane DOFs
    that solve ``f_m = 0`` for it (linear in ``W_m``). When it converges, the
    FE eigenvalues there (:func:`solver.flutter.aeroelastic_eigs`, all of them) decide:
    ``sigma = max Re Omega`` (1/s) of ``Omega^2 + g_a Omega + kbar = 0``; ``stable``
    when ``sigma <= 0``, else ``divergence`` (that root real, ``kbar < 0``) or ``flutter``.
    The point keeps its label ``beyond_fold``; ``remote`` and ``sigma`` become the FE's (so
    the band applies to it). Where Newton fails the point is left as it was.

    Parameters
    ----------
    eig : EigenAt
    rom : ReducedModel or RomFamily
        What the time map integrated (the member serving each ``dT``).
    model : PanelModel
        The FE model of the eigen map.
    dTs, lams : array_like
        The map's grid.
    tm : TimeMap, optional
        Only the points where the time map says ``stable`` are checked when given (a
        point that leaves its state agrees with ``none`` already).
    im_tol : float
        ``|Im kbar| <= im_tol |kbar|`` counts as real.

    Returns
    -------
    EigenAt
    notes : tuple of str
        One line per point checked: the ROM's and the FE state's ``max |w| / h`` and the
        FE verdict.
    """
    import scipy.sparse.linalg as spla

    from solver.flutter import aeroelastic_eigs
    from solver.model import residual
    from solver.static import solve_static

    dTs = np.asarray(dTs, float).ravel()
    lams = np.asarray(lams, float).ravel()
    remote = [list(r) for r in (eig.remote or [("",) * lams.size] * dTs.size)]
    sigma = np.array(eig.sigma, dtype=float, copy=True)
    notes = []
    mu = float(model.config.aero.C_a)
    for a_i, dT in enumerate(dTs):
        pts = [b for b in range(lams.size) if eig.label[a_i][b] == "beyond_fold"
               and remote[a_i][b] == "none"
               and (tm is None or tm.regime[a_i][b] == "stable")]
        if not pts:
            continue
        r = rom.rom_at(float(dT)) if hasattr(rom, "rom_at") else rom
        qs, ok = _static_states(r, float(dT), lams)
        for b in pts:
            lam = float(lams[b])
            if not ok[b]:
                continue
            W0 = model.zeros()
            W0[: model.n_b] = r.basis @ qs[b]
            # the membrane DOFs of that bending state (f_m is linear in W_m: one solve),
            # so that Newton starts next to the ROM's equilibrium, not across a branch
            psi, J = residual(model, W0, float(dT), lam)
            nb = model.n_b
            W0[nb:] += spla.spsolve(J[nb:, nb:].tocsc(), -psi[nb:])
            st = solve_static(model, float(dT), lam, W0=W0)
            if not st.converged:
                notes.append(f"dT = {dT:g}, lambda = {lam:g}: past the fold, no scan state; "
                             f"FE Newton from the ROM state did not converge ({st.status})")
                continue
            kb = aeroelastic_eigs(model, st.W, float(dT), lam)
            g = np.sqrt(lam * mu)
            root = np.sqrt(g**2 - 4 * kb + 0j)
            re = np.maximum((-g + root).real, (-g - root).real) / 2
            j = int(np.argmax(re))
            sig = float(model.omega0 * re[j])
            real = abs(kb[j].imag) <= im_tol * abs(kb[j])
            verdict = ("stable" if sig <= 0 else
                       "divergence" if real and kb[j].real < 0 else "flutter")
            remote[a_i][b], sigma[a_i, b] = verdict, sig
            notes.append(f"dT = {dT:g}, lambda = {lam:g}: past the fold, no scan state; FE "
                         f"state from the ROM's (max |w|/h {r.wmax_over_h(qs[b]):.3g} ROM, "
                         f"{st.wmax_over_h:.3g} FE): {verdict} (sigma {sig:.4g} /s)")
    return (replace(eig, sigma=sigma, remote=tuple(tuple(x) for x in remote)),
            tuple(notes))


def _branch_at(lam_states, branch, lam):
    """The first branch after the fold (1, 2, ...) whose scanned states span ``lam``
    (None when none does)."""
    for j in sorted({int(b) for b in branch if b > 0}):
        x = lam_states[branch == j]
        if x.size and x.min() <= lam <= x.max():
            return j
    return None


# ----------------------------------------------------------------------------- agreement
@dataclass(frozen=True)
class Agreement:
    """Time domain against frequency domain, point by point.

    Attributes
    ----------
    points, band_points, unknown_points, off_band_points, off_band_agree : int
        Over the certified temperatures. ``unknown_points``: where the eigen map has no
        state (not compared, not in the band);
        ``off_band_points = points - band_points - unknown_points``.
    fraction_off_band : float
        ``off_band_agree / off_band_points`` (NaN with no point off the band).
    disagreements : tuple of dict
        Off the band: ``{"dT", "lam", "regime", "eigen", "sigma", "distance"}`` with
        ``distance`` the ``lambda`` distance to the nearest interval end at that ``dT``
        (None when there is none).
    band_efolds : float
        The band: ``|sigma| t_end < band_efolds``.
    in_band : ndarray of bool, shape (m, k)
    agree : ndarray of bool, shape (m, k)
    uncertified : dict
        The points at the temperatures of a flagged family member (no ROM certified there,
        :attr:`TimeMap.certified`), counted apart and left out of every figure above:
        ``dT``, ``points``, ``band_points``, ``unknown_points``, ``off_band_points``,
        ``off_band_agree``, ``disagreements`` (the same fields). Empty counts when every
        temperature is certified.
    """

    points: int
    band_points: int
    unknown_points: int
    off_band_points: int
    off_band_agree: int
    fraction_off_band: float
    disagreements: tuple
    band_efolds: float
    in_band: np.ndarray
    agree: np.ndarray
    uncertified: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"points": self.points, "band_points": self.band_points,
                "unknown_points": self.unknown_points,
                "off_band_points": self.off_band_points, "off_band_agree": self.off_band_agree,
                "fraction_off_band": (None if not np.isfinite(self.fraction_off_band)
                                      else float(self.fraction_off_band)),
                "band_efolds": self.band_efolds, "disagreements": list(self.disagreements),
                "uncertified": dict(self.uncertified)}


def agrees(eigen: str, regime: str, remote: str = "") -> bool:
    """Whether a time-domain regime is what the eigen label predicts: ``stable`` decays;
    ``flutter`` grows into a cycle (periodic or not); ``divergence`` leaves the state in
    any way. Beyond a fold the ROM's aerostatic state, continued along ``lambda``, is on
    the branch the panel snaps onto (or, where the ROM finds none, the panel starts from
    rest): what the eigen map says of that branch (``remote``) applies, a jump to another
    state (``snap``) included; with no remote branch, anything but ``stable``."""
    if eigen == "beyond_fold" and remote in ("stable", "flutter", "divergence"):
        return regime == "snap" or agrees(remote, regime)
    if eigen == "stable":
        return regime == "stable"
    if eigen == "flutter":
        return regime in ("flutter", "chaotic")
    if eigen in ("divergence", "beyond_fold"):
        return regime != "stable"
    return False


def agreement(tm: TimeMap, eig: EigenAt, *, band_efolds: float = BAND_EFOLDS) -> Agreement:
    """Compare :class:`TimeMap` with :class:`EigenAt` off the band ``|sigma| t_end < band_efolds``.

    A point with the eigen label ``unknown`` is not compared (``unknown_points``). The
    rows of temperatures where the ROM is not certified (``tm.certified`` False: a
    flagged member of a ROM family) are counted apart (:attr:`Agreement.uncertified`).
    """
    m, k = tm.growth_rate.shape
    cert = (np.ones(m, dtype=bool) if tm.certified is None
            else np.asarray(tm.certified, dtype=bool))
    in_band = np.zeros((m, k), dtype=bool)
    unknown = np.array([[lab == "unknown" for lab in row] for row in eig.label], dtype=bool)
    ok = np.zeros((m, k), dtype=bool)
    dis = []
    for a_i in range(m):
        for b in range(k):
            lab, reg, s = eig.label[a_i][b], tm.regime[a_i][b], eig.sigma[a_i, b]
            rem = eig.remote[a_i][b] if eig.remote else ""
            ok[a_i, b] = agrees(lab, reg, rem)
            in_band[a_i, b] = (not unknown[a_i, b] and np.isfinite(s)
                               and abs(s) * tm.t_end < band_efolds)
            if not in_band[a_i, b] and not unknown[a_i, b] and not ok[a_i, b]:
                ends = eig.ends[a_i]
                lam = float(tm.lam[b])
                dist = min(abs(lam - e) for e in ends) if ends else None
                dis.append({"dT": float(tm.dT[a_i]), "lam": lam, "regime": reg, "eigen": lab,
                            "remote": rem or None,
                            "sigma": None if not np.isfinite(s) else float(s),
                            "growth_rate": (None if not np.isfinite(tm.growth_rate[a_i, b])
                                            else float(tm.growth_rate[a_i, b])),
                            "distance": dist})
    off = ~in_band & ~unknown
    rows = cert[:, None] & np.ones((1, k), dtype=bool)
    n_off = int((off & rows).sum())
    n_ok = int((ok & off & rows).sum())
    bad = set(tm.dT[~cert].tolist())
    unc = {"dT": sorted(float(x) for x in bad), "points": int((~rows).sum()),
           "band_points": int((in_band & ~rows).sum()),
           "unknown_points": int((unknown & ~rows).sum()),
           "off_band_points": int((off & ~rows).sum()),
           "off_band_agree": int((ok & off & ~rows).sum()),
           "disagreements": [d for d in dis if d["dT"] in bad]}
    return Agreement(int(rows.sum()), int((in_band & rows).sum()),
                     int((unknown & rows).sum()), n_off, n_ok,
                     n_ok / n_off if n_off else float("nan"),
                     tuple(d for d in dis if d["dT"] not in bad), float(band_efolds),
                     in_band, ok, unc)
