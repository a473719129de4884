"""FE commands: ``smahc modes``, ``smahc buckle``, ``smahc static``.

``smahc modes CONFIG [--dT X] [--lam L] [--n N] [--json]``
    In-vacuo natural frequencies about the static state at ``dT`` (thermal and
    recovery prestress and the static deflection included):
    ``{"omega_nondim": [...], "omega_hz": [...], "static_converged": ...}`` with
    ``omega_nondim = omega a^2 sqrt(rho h / D110)``.
``smahc buckle CONFIG [--json]``
    Linear thermal buckling temperature rise of a flat panel: ``{"dT_cr": ...}``.
    A curved panel is an error (exit 2): it has no distinct buckling temperature.
``smahc static CONFIG --dT 0:150:5 [--lam L] [--plot FILE.png] [--json]``
    Static aerothermal path: ``{"dT": [...], "wmax_over_h": [...],
    "w_center_over_h": [...], "converged": [...]}``; ``wmax_over_h`` is the largest
    ``|w|/h`` with its sign, null where Newton did not converge.
"""

from __future__ import annotations

import numpy as np

from smahc_env.commands import (
    add_command,
    add_config_argument,
    config_from_args,
    finite_float,
    int_at_least,
    nonnegative_float,
    temperature_spec_arg,
)

__all__ = ["register", "static_state_at"]





def static_state_at(model, dT: float, lam: float = 0.0, max_step: float = 5.0):
    """Static state at ``(dT, lam)`` by continuation from ``dT = 0`` (steps <= ``max_step``).

    Returns the last :class:`~solver.static.StaticState` and the path's log.
    """
    from solver.static import static_path

    n = max(1, int(np.ceil(abs(dT) / max_step)))
    values = np.linspace(0.0, dT, n + 1)
    path = static_path(model, values, "dT")
    st = path.states[-1]
    if lam != 0.0 and st.converged:
        n_l = max(1, int(np.ceil(abs(lam) / 50.0)))
        path_l = static_path(model, np.linspace(0.0, lam, n_l + 1), "lam", dT=dT, W0=st.W,
                             seed=False)
        return path_l.states[-1], path.log + path_l.log
    return st, path.log


def _modes(args) -> dict:
    from solver.buckling import natural_modes
    from solver.model import build_model

    model = build_model(config_from_args(args))
    st, log = static_state_at(model, args.dT, args.lam)
    out = {"dT": args.dT, "lam": args.lam, "static_converged": st.converged,
           "static_status": st.status, "wmax_over_h": st.wmax_over_h, "log": list(log)}
    if not st.converged:
        out.update(omega_nondim=None, omega_hz=None)
        return out
    if args.lam != 0.0:
        out["note"] = "in-vacuo modes about the aerostatic state (A_a not included)"
    mr = natural_modes(model, args.dT, st.W, args.n)
    out.update(omega_nondim=mr.omega_nondim, omega_hz=mr.omega_hz, omega0=model.omega0)
    return out


def _modes_human(r: dict) -> str:
    if r["omega_nondim"] is None:
        return f"static state at dT={r['dT']:g} did not converge ({r['static_status']})"
    lines = [f"dT = {r['dT']:g} C, w_max/h = {r['wmax_over_h']:.4g}",
             " mode   omega a^2 sqrt(rho h/D110)   f (Hz)"]
    for i, (wn, hz) in enumerate(zip(r["omega_nondim"], r["omega_hz"], strict=True), 1):
        lines.append(f"{i:5d}   {wn:26.4f}   {hz:8.2f}")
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
    return {"dT_cr": r.dT_cr if r.converged else None, "converged": r.converged,
            "iterations": r.iterations, "xtol": r.xtol, "message": r.message}


def _static(args) -> dict:
    from solver.model import build_model
    from solver.static import static_path

    cfg = config_from_args(args)
    model = build_model(cfg)
    dT = np.asarray(args.dT, dtype=float)
    W0 = None
    log: tuple = ()
    if args.lam != 0.0:
        st0, log = static_state_at(model, float(dT[0]), args.lam)
        W0 = st0.W if st0.converged else None
    path = static_path(model, dT, "dT", lam=args.lam, W0=W0)
    out = {"dT": dT, "lam": args.lam, "wmax_over_h": path.wmax_over_h,
           "w_center_over_h": path.w_center_over_h, "converged": path.converged,
           "iterations": [s.iterations for s in path.states],
           "status": [s.status for s in path.states], "log": list(log) + list(path.log)}
    if args.plot:
        from smahc_env.plots import plot_static_path

        plot_static_path(args.plot, dT, {"w_max/h": path.wmax_over_h,
                                         "w_centre/h": path.w_center_over_h},
                         title=f"{cfg.name or args.config}: static path, lambda = {args.lam:g}")
        out["plot"] = str(args.plot)
    return out


def _static_human(r: dict) -> str:
    lines = ["   dT    w_max/h   w_centre/h  converged"]
    for d, w, c, ok in zip(r["dT"], r["wmax_over_h"], r["w_center_over_h"], r["converged"],
                             strict=True):
        lines.append(f"{d:6.1f}  {w:9.4f}  {c:10.4f}  {ok}")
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
