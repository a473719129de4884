"""FE commands: ``smahc modes``, ``smahc buckle``, ``smahc static``.

``smahc modes CONFIG [--dT X] [--lam L] [--n N] [--json]``
    In-vacuo natural frequencies about the static state at ``dT`` (thermal and
    recovery prestress and the static deflection included):
    ``{"omega_nondim": [...], "omega_hz": [...], "omega2_nondim": [...],
    "static_converged": ...}`` with ``omega_nondim = omega a^2 sqrt(rho h / D110)``
    (null, "none" in the text, for a mode with ``omega^2 < 0``: ``omega2_nondim`` keeps
    its value). The static state at ``(dT, lam)`` is the one ``smahc flutter`` uses
    (:func:`static_state_at`); when there is none (past a fold) the command exits 1.
``smahc buckle CONFIG [--json]``
    Linear thermal buckling temperature rise of a flat panel: ``{"dT_cr": ...}``.
    A curved panel is an error (exit 2): it has no distinct buckling temperature.
``smahc static CONFIG --dT 0:150:5 [--lam L] [--plot FILE.png] [--json]``
    Static aerothermal path: ``{"dT": [...], "wmax_over_h": [...],
    "w_center_over_h": [...], "converged": [...]}``; ``wmax_over_h`` is the largest
    ``|w|/h`` with its sign, null where Newton did not converge. At ``--lam 0`` the states
    are continued along ``dT``; with ``--lam`` each point is the state modes and flutter
    use there (:func:`static_state_at`), none past a fold. Exit status 1 when a point has
    no converged state (the result is printed first).
"""

from __future__ import annotations

import numpy as np

from smahc.commands import (
    add_command,
    add_config_argument,
    config_from_args,
    finite_float,
    int_at_least,
    nonnegative_float,
    require_converged,
    temperature_spec_arg,
)

__all__ = ["register", "static_state_at"]





def static_state_at(model, dT: float, lam: float = 0.0, max_step: float = 5.0):
    """Static state at ``(dT, lam)``: the state ``smahc flutter`` and ``stability-map`` use.

    Continuation in ``dT`` at ``lambda = 0`` from the unloaded state (steps <=
    ``max_step``: the path of :func:`solver.flutter.aerostatic.initial_static_state`),
    then in ``lambda`` by the flutter scan's static tracker
    (:class:`solver.flutter.aerostatic._StaticTracker`: secant predictor, steps <= 10,
    a Newton solution that jumped to another equilibrium refused, and for a flat panel the
    flat state where the buckled branch rejoined it and the flat state is stable). Past a
    fold of that branch there is no state on it: the result is then not converged, with
    status ``"no_static_state"`` (``smahc flutter`` reports the fold; beyond a
    snap-through it maps the remote branch, which this continuation does not reach).

    Returns
    -------
    state : solver.static.StaticState
    log : list of str
    """
    from solver.static import make_state, solve_static, static_path

    n = max(1, int(np.ceil(abs(dT) / max_step)))
    values = np.linspace(0.0, dT, n + 1)
    path = static_path(model, values, "dT")
    st = path.states[-1]
    log = list(path.log)
    if lam == 0.0 or not st.converged:
        return st, log
    from solver.flutter.aerostatic import _StaticTracker

    tracker = _StaticTracker(model, dT, st.W, log, stable=_stable_at(model, dT),
                             min_step=0.05)
    W = tracker.state(float(lam))
    if W is None:
        log.append(f"no static state at lambda = {lam:g} on the branch continued from "
                   f"lambda = 0 (last converged state at lambda = {tracker.last_ok:.6g}: "
                   "a fold; see smahc flutter)")
        return make_state(model, st.W, dT, lam, 0.0, False, 0, float("nan"), float("nan"),
                          "no_static_state"), log
    return solve_static(model, dT, float(lam), W0=W), log


def _stable_at(model, dT):
    """``stable(W, lam)`` of the flutter scan: no criterion flags at the dense full
    problem (the test under which the tracker takes a flat panel's flat state)."""
    from solver.flutter import aero_damping, aeroelastic_eigs
    from solver.flutter.criteria import _KEYS, indicators

    def stable(W, lam):
        k = aeroelastic_eigs(model, W, dT, lam, k=9)
        r = indicators(k, lam, aero_damping(model, lam), 6, 1e-6)
        bad = [key for key in _KEYS if r.flag(key)]
        return (not bad), ("stable" if not bad else ", ".join(bad))

    return stable


def _modes(args) -> dict:
    from solver.buckling import natural_modes
    from solver.model import build_model

    model = build_model(config_from_args(args))
    st, log = static_state_at(model, args.dT, args.lam)
    out = {"dT": args.dT, "lam": args.lam, "static_converged": st.converged,
           "static_status": st.status, "wmax_over_h": st.wmax_over_h, "log": list(log)}
    if not st.converged:
        out.update(omega_nondim=None, omega_hz=None)
        return require_converged(out, [f"dT = {args.dT:g}, lambda = {args.lam:g} "
                                       f"({st.status})"], "static state")
    if args.lam != 0.0:
        out["note"] = "in-vacuo modes about the aerostatic state (A_a not included)"
    mr = natural_modes(model, args.dT, st.W, args.n)
    out.update(omega_nondim=mr.omega_nondim, omega_hz=mr.omega_hz, omega0=model.omega0,
               omega2_nondim=mr.eigenvalues / model.omega0**2)
    return out


def _modes_human(r: dict) -> str:
    if r["omega_nondim"] is None:
        return (f"no static state at dT = {r['dT']:g}, lambda = {r['lam']:g} "
                f"({r['static_status']})")
    lines = [f"dT = {r['dT']:g} C, w_max/h = {r['wmax_over_h']:.4g}",
             " mode   omega a^2 sqrt(rho h/D110)   f (Hz)"]
    for i, (wn, hz) in enumerate(zip(r["omega_nondim"], r["omega_hz"], strict=True), 1):
        if wn is None or not np.isfinite(wn):  # a negative omega^2: the state is unstable
            lines.append(f"{i:5d}   {'none (omega^2 < 0)':>26}   {'none':>8}")
            continue
        lines.append(f"{i:5d}   {wn:26.4f}   {hz:8.2f}")
    if r.get("note"):
        lines.append(f"note: {r['note']}")
    return "\n".join(lines)


def _buckle(args) -> dict:
    from solver.buckling import buckling_temperature
    from solver.errors import SmahcInputError
    from solver.model import build_model

    model = build_model(config_from_args(args))
    try:
        r = buckling_temperature(model)
    except ValueError as exc:
        raise SmahcInputError("CONFIG", str(exc).removeprefix("buckle: ")) from None
    out = {"dT_cr": r.dT_cr if r.converged else None, "converged": r.converged,
           "iterations": r.iterations, "xtol": r.xtol, "message": r.message}
    return require_converged(out, [] if r.converged else [f"{r.message}"],
                             "buckling temperature")


def _static(args) -> dict:
    from solver.model import build_model
    from solver.static import static_path

    cfg = config_from_args(args)
    model = build_model(cfg)
    dT = np.asarray(args.dT, dtype=float)
    if args.lam != 0.0:
        # each point the state modes and flutter use there (heated at lambda = 0, then
        # continued in lambda): past a fold all three say that no state exists
        states, log = [], []
        for d in dT:
            st, lg = static_state_at(model, float(d), args.lam)
            states.append(st)
            log += [f"dT={d:g}: {m}" for m in lg]
    else:
        # from the unloaded state in steps <= 5 C through every requested dT (the path
        # smahc flutter takes): a lone '--dT 30' is reached by continuation, not by
        # Newton from the flat panel at 30 C (which a curved panel does not survive)
        values, picks, prev = [0.0], [], 0.0
        for d in dT:
            n = max(1, int(np.ceil(abs(float(d) - prev) / 5.0)))
            values += list(np.linspace(prev, float(d), n + 1)[1:]) if d != prev else []
            picks.append(len(values) - 1)
            prev = float(d)
        path = static_path(model, np.asarray(values), "dT")
        states, log = [path.states[i] for i in picks], list(path.log)
    out = {"dT": dT, "lam": args.lam,
           "wmax_over_h": np.array([s.wmax_over_h for s in states]),
           "w_center_over_h": np.array([s.w_center_over_h for s in states]),
           "converged": np.array([s.converged for s in states]),
           "iterations": [s.iterations for s in states],
           "status": [s.status for s in states], "log": log}
    if args.plot:
        from smahc.plots import plot_static_path

        plot_static_path(args.plot, dT, {"w_max/h": out["wmax_over_h"],
                                         "w_centre/h": out["w_center_over_h"]},
                         title=f"{cfg.name or args.config}: static path, lambda = {args.lam:g}")
        out["plot"] = str(args.plot)
    bad = [f"dT = {d:g} ({s.status})" for d, s in zip(dT, states, strict=True)
           if not s.converged]
    return require_converged(out, bad, f"static state at lambda = {args.lam:g}")


def _static_human(r: dict) -> str:
    lines = ["   dT    w_max/h   w_centre/h  converged"]
    f = lambda v, n: f"{v:{n}.4f}" if np.isfinite(v) else f"{'none':>{n}}"  # noqa: E731
    for d, w, c, ok, st in zip(r["dT"], r["wmax_over_h"], r["w_center_over_h"],
                               r["converged"], r["status"], strict=True):
        lines.append(f"{d:6.1f}  {f(w, 9)}  {f(c, 10)}  {ok}" + ("" if ok else f" ({st})"))
    lines += [f"note: {m}" for m in r["log"]]
    return "\n".join(lines)


def register(subparsers) -> None:
    p = add_command(subparsers, "modes", func=_modes, human=_modes_human,
                    help="natural frequencies about the static state at dT")
    add_config_argument(p)
    p.add_argument("--dT", type=finite_float, default=0.0, help="temperature rise (C)")
    p.add_argument("--lam", type=nonnegative_float, default=0.0, help="dynamic pressure lambda")
    p.add_argument("--n", type=int_at_least(1), default=6, help="number of modes")

    p = add_command(subparsers, "buckle", func=_buckle,
                    help="linear thermal buckling temperature of a flat panel")
    add_config_argument(p)

    p = add_command(subparsers, "static", func=_static, human=_static_human,
                    help="static aerothermal path over temperature")
    add_config_argument(p)
    p.add_argument("--dT", type=temperature_spec_arg("--dT"), required=True,
                   help="temperature rises: '0:150:5', '0,10,20' or '40'")
    p.add_argument("--lam", type=nonnegative_float, default=0.0, help="dynamic pressure lambda")
    p.add_argument("--plot", default=None, help="write the path as a PNG figure")
