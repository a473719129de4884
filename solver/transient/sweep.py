r"""A slow sweep of ``lambda`` in time: the snap-through past a fold (issue 32, item 3).

The static analysis (:func:`solver.flutter.stability.stability_along_lambda`) finds where
the aerostatic branch ends, a fold ``lambda_fold`` (a limit point: a real eigenvalue of
the tangent reaches zero). In the time domain the panel is started on its static state
at ``lam0 < lambda_fold`` and ``lambda`` is raised at ``rate`` (1/s), piecewise constant
over ``segment`` steps, until ``lam1``. While the branch exists the panel follows it
quasi-statically; past the fold it has no equilibrium nearby and *snaps*: its deflection
leaves the branch on the time scale of its lowest frequencies.

:func:`sweep_full` integrates the full FE model (:class:`~solver.transient.newmark.
FullOrderIntegrator`, its ``lambda`` moved between segments), :func:`sweep_rom` the ROM
(:class:`solver.rom.integrator.NewmarkStepper`). Both record ``w/h`` at the node where the
static deflection at ``lam0`` is largest (``w_mon``). The snap is detected
(:func:`snap_time`) where ``w_mon`` first leaves a band of ``jump`` about its
quasi-static path, the path extrapolated from the record so far (a least-squares line in
``lambda`` over the last quarter of the sweep before that time); ``snap_lambda`` is
``lambda`` there. A finite sweep rate delays the jump past the fold: the lowest
frequency goes to zero like ``(lambda_fold - lambda)^(1/4)``, so the delay falls like
``rate^(2/3)`` (the dynamic-bifurcation scaling); ``docs/validation.md`` gives the rates
used and the delays measured.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from solver.errors import SmahcInputError

__all__ = ["LambdaSweep", "sweep_full", "sweep_rom", "snap_time"]


@dataclass(frozen=True)
class LambdaSweep:
    """One sweep of ``lambda`` in time.

    Attributes
    ----------
    order : {"full", "rom"}
    dT, lam0, lam1, rate, dt : float
        Temperature (C), start and end of ``lambda``, sweep rate (1/s), step (s).
    t, lam, w_mon : ndarray, shape (m,)
        Time (s), ``lambda`` and ``w/h`` at the monitored node, every step.
    node : tuple of int
        ``(j, i)`` of the monitored node.
    status : str
        ``ok`` or the integrator's failure status.
    snap_lambda, snap_t : float
        Where the snap was detected (NaN: none up to ``lam1``).
    jump : float
        The detection band (``h``).
    notes : tuple of str
    """

    order: str
    dT: float
    lam0: float
    lam1: float
    rate: float
    dt: float
    t: np.ndarray
    lam: np.ndarray
    w_mon: np.ndarray
    node: tuple
    status: str
    snap_lambda: float
    snap_t: float
    jump: float
    notes: tuple = field(default=())

    def to_dict(self) -> dict:
        """The scalars (JSON-able)."""
        def num(x):
            return float(x) if np.isfinite(x) else None

        after = self.w_mon[self.t >= self.snap_t] if np.isfinite(self.snap_t) else []
        rng = [float(np.min(after)), float(np.max(after))] if len(after) else None
        return {"order": self.order, "dT": self.dT, "lam0": self.lam0, "lam1": self.lam1,
                "rate": self.rate, "dt": self.dt, "status": self.status,
                "snap_lambda": num(self.snap_lambda), "snap_t": num(self.snap_t),
                "jump": self.jump, "w_start": float(self.w_mon[0]),
                "w_end": float(self.w_mon[-1]), "w_range_after_snap": rng,
                "notes": list(self.notes)}


def _check(lam0, lam1, rate, dt, segment, jump):
    from solver.errors import real_number

    lam0 = real_number("lam0", lam0, nonnegative=True)
    lam1 = real_number("lam1", lam1, positive=True)
    if not lam1 > lam0:
        raise SmahcInputError("lam1", f"must exceed lam0 (got {lam0:g}, {lam1:g})")
    rate = real_number("rate", rate, positive=True)
    dt = real_number("dt", dt, positive=True)
    if not (isinstance(segment, int | np.integer) and segment >= 1):
        raise SmahcInputError("segment", f"must be a positive integer (got {segment!r})")
    jump = real_number("jump", jump, positive=True)
    n_seg = int(np.ceil((lam1 - lam0) / (rate * dt * segment)))
    from solver.limits import MAX_STEPS

    if n_seg * segment > MAX_STEPS:
        raise SmahcInputError("rate", f"the sweep needs {n_seg * segment} steps, more than "
                              f"{MAX_STEPS}")
    return lam0, lam1, rate, dt, n_seg


def snap_time(t: np.ndarray, lam: np.ndarray, w: np.ndarray, jump: float) -> int | None:
    """Index of the first sample where ``w`` leaves its quasi-static path by ``> jump``.

    The path at sample ``k`` is the least-squares line of ``w`` against ``lambda`` over
    the samples before ``k`` in the last quarter of ``lambda``'s range so far (at least
    the last 20; refitted every ``len(w) // 2000`` samples); the first 20 samples are
    never a snap. None when ``w`` stays on its path.
    """
    n = len(w)
    step = max(1, n // 2000)
    c, refit = None, 0
    for k in range(20, n):
        if k >= refit:
            lo = lam[0] + 0.75 * (lam[k] - lam[0])
            sel = np.flatnonzero(lam[:k] >= lo)
            if len(sel) < 20:
                sel = np.arange(k - 20, k)
            c = (np.polyfit(lam[sel], w[sel], 1) if np.ptp(lam[sel]) > 0
                 else np.array([0.0, float(np.mean(w[sel]))]))
            refit = k + step
        if abs(w[k] - np.polyval(c, lam[k])) > jump:
            return k
    return None


def _monitor(w0: np.ndarray) -> tuple[int, int]:
    j, i = np.unravel_index(int(np.argmax(np.abs(w0))), w0.shape)
    return int(j), int(i)


def sweep_full(model, dT: float, lam0: float, lam1: float, *, rate: float = 50.0,
               dt: float = 1e-4, segment: int = 10, jump: float = 0.1, W0=None,
               **newton) -> LambdaSweep:
    """Sweep ``lambda`` from ``lam0`` to ``lam1`` at ``rate`` on the full FE model.

    Parameters
    ----------
    model : PanelModel
    dT, lam0, lam1 : float
    rate : float
        ``d lambda / dt`` (1/s).
    dt : float
        Time step (s).
    segment : int
        Steps at each value of ``lambda`` (it rises by ``rate dt segment`` between them).
    jump : float
        Detection band (``h``), :func:`snap_time`.
    W0 : ndarray, shape (n,), optional
        Static state at ``(dT, lam0)`` (default: :func:`~solver.transient.simulate.
        full_static_state`).
    **newton
        Tolerances of :class:`~solver.transient.newmark.FullOrderIntegrator`.

    Returns
    -------
    LambdaSweep
    """
    from solver.transient.newmark import FullOrderIntegrator, check_full_order_size
    from solver.transient.simulate import full_static_state

    check_full_order_size(model)
    lam0, lam1, rate, dt, n_seg = _check(lam0, lam1, rate, dt, segment, jump)
    notes = []
    if W0 is None:
        W0, ok, log = full_static_state(model, dT, lam0)
        if not ok:
            raise SmahcInputError("lam0", f"no FE static state at dT = {dT:g}, lambda = "
                                  f"{lam0:g}: {log[-1]}")
    integ = FullOrderIntegrator(model, dT, lam0, dt, **newton)
    W, V, A = np.asarray(W0, float), None, None
    w0 = integ.w_over_h(W)
    node = _monitor(w0)
    ts, ls, ws = [0.0], [lam0], [float(w0[node])]
    status = "ok"
    for k in range(n_seg):
        lam = min(lam1, lam0 + rate * dt * segment * (k + 1))
        integ.set_lambda(lam)
        run = integ.run(W, V, segment, energy=False, equilibrate=False, A0=A)
        t_base = k * segment * dt
        ts += list(t_base + run.t[1:])
        ls += [lam] * (len(run.t) - 1)
        ws += list(run.w_nodes[1:, node[0], node[1]])
        W, V, A = run.W_end, run.V_end, None
        if run.status != "ok":
            status = run.status
            notes.append(run.message)
            break
    return _finish("full", dT, lam0, lam1, rate, dt, ts, ls, ws, node, status, jump, notes)


def sweep_rom(rom, dT: float, lam0: float, lam1: float, *, rate: float = 50.0,
              dt: float = 1e-4, segment: int = 10, jump: float = 0.1, q0=None
              ) -> LambdaSweep:
    """:func:`sweep_full` for a ROM (its static state at ``lam0`` on its branch)."""
    from solver.rom.integrator import NewmarkStepper
    from solver.rom.simulate import branch_static

    lam0, lam1, rate, dt, n_seg = _check(lam0, lam1, rate, dt, segment, jump)
    notes = []
    if q0 is None:
        q0, ok, note = branch_static(rom, dT, lam0)
        if not ok:
            raise SmahcInputError("lam0", f"no ROM static state at dT = {dT:g}, lambda = "
                                  f"{lam0:g}: {note}")
    stepper = NewmarkStepper(rom.cubic_system(), rom.omega0 * dt, n_slots=1)
    wn = rom.w_nodes
    q, v = np.asarray(q0, float), np.zeros(rom.N)
    w0 = wn @ q
    node = _monitor(w0)
    row = wn[node[0], node[1], :]
    ts, ls, ws = [0.0], [lam0], [float(row @ q)]
    status = "ok"
    for k in range(n_seg):
        lam = min(lam1, lam0 + rate * dt * segment * (k + 1))
        res = stepper.integrate(q, v, dT, lam, n_steps=segment, record_every=1)
        t_base = k * segment * dt
        ts += list(t_base + res.t_recorded[1:] / rom.omega0)
        ls += [lam] * (len(res.t_recorded) - 1)
        ws += list(res.q_recorded[1:] @ row)
        q, v = res.q, res.v
        if res.status != "ok":
            status = res.status
            notes.append(f"the ROM integration ended {res.status} at lambda = {lam:g}")
            break
    return _finish("rom", dT, lam0, lam1, rate, dt, ts, ls, ws, node, status, jump, notes)


def _finish(order, dT, lam0, lam1, rate, dt, ts, ls, ws, node, status, jump, notes):
    t, lam, w = np.asarray(ts), np.asarray(ls), np.asarray(ws)
    k = snap_time(t, lam, w, jump)
    nan = float("nan")
    if k is None:
        notes.append(f"no snap up to lambda = {lam[-1]:g} (w left its path by <= {jump:g} h)")
    return LambdaSweep(order, float(dT), lam0, lam1, rate, dt, t, lam, w, node, status,
                       nan if k is None else float(lam[k]), nan if k is None else float(t[k]),
                       float(jump), tuple(notes))
