"""Reduced-order-model commands: ``smahc simulate``, ``smahc validate``, ``smahc lco``.

``smahc simulate CONFIG --dT X --lam L [--t-end S] [--dt S] [--modes N] [--plot FILE.png] [--json]``
    ``{"wmax_over_h", "growth_rate", "lco_amplitude_over_h", "regime", ...}``
    (regime: stable | flutter_lco | buckled_static | chaotic | diverged).
``smahc validate CONFIG --dT X [--modes N] [--json]``
    Time-domain flutter onset (bisection on the sign of the growth rate of a small
    perturbation) against the damped frequency-domain boundary of the FE model:
    ``{"lambda_cr_eigen_damped", "lambda_cr_time", "rel_diff", ...}``.
``smahc lco CONFIG --dT X --lam 400:1200:50 [--plot FILE.png] [--json]``
    Limit-cycle amplitude against lambda (bifurcation diagram).
"""

from __future__ import annotations

import argparse

import numpy as np

from smahc_env.commands import (
    add_command,
    add_config_argument,
    config_from_args,
    finite_float,
    int_at_least,
    parse_temperature_spec,
    positive_float,
)

__all__ = ["register", "load_rom"]

DEFAULT_MODES = 8


def load_rom(cfg, n_modes: int, flutter_dT: float | None = None):
    """The (disk-cached) reduced model of a configuration.

    The basis is the ``n_modes`` lowest in-vacuo modes plus, when ``flutter_dT`` is
    given and the panel flutters there, the real and imaginary parts of the FE
    critical flutter mode at that temperature (see
    :func:`solver.rom.reduce._fe_flutter_shapes`: this makes the ROM's flutter
    boundary accurate to ~0.3 % with few modes).
    """
    from solver.errors import ConvergenceError
    from solver.rom.reduce import reduce_model

    if flutter_dT is not None:
        try:
            return reduce_model(cfg, n_modes=n_modes, static_shapes=[("flutter", flutter_dT)],
                                cache=True)
        except ConvergenceError:
            pass
    return reduce_model(cfg, n_modes=n_modes, cache=True)








def _simulate(args) -> dict:
    from solver.rom.simulate import simulate

    cfg = config_from_args(args)
    rom = load_rom(cfg, args.modes, args.dT)
    r = simulate(rom, args.dT, args.lam, t_end=args.t_end, dt=args.dt,
                 perturbation=args.perturbation)
    out = {"dT": args.dT, "lam": args.lam, "wmax_over_h": r.wmax_over_h,
           "growth_rate": r.growth_rate, "lco_amplitude_over_h": r.lco_amplitude_over_h,
           "lco_amplitude_075": r.lco_amplitude_075, "lco_location": list(r.lco_location),
           "regime": r.regime, "status": r.status, "static_converged": r.static_converged,
           "steps": r.steps, "dt": r.dt, "n_modes": rom.N, "notes": list(r.notes)}
    if args.plot:
        from smahc_env.plots import plot_lines

        plot_lines(args.plot, r.t, {"w/h at (0.75a, 0.5b)": r.w_075}, xlabel="t (s)",
                   ylabel="w / h", title=f"{cfg.name or args.config}: dT = {args.dT:g} C, "
                   f"lambda = {args.lam:g} ({r.regime})")
        out["plot"] = str(args.plot)
    if args.rrd:
        out["rrd"] = _write_rrd(args.rrd, rom, r)
    return out


def _write_rrd(path, rom, r) -> str:
    from smahc_env.viz import PanelRecorder

    ny1, nx1, _ = rom.w_nodes.shape
    x = np.linspace(0, rom.a, nx1)
    y = np.linspace(0, rom.b, ny1)
    # PanelRecorder takes metres; the ROM's w_nodes are w/h per unit q
    w0 = np.broadcast_to(4 * rom.H * x * (rom.a - x) / rom.a**2, (ny1, nx1))
    w = np.einsum("ijn,mn->mij", rom.w_nodes, r.q) * rom.h
    with PanelRecorder(path) as rec:
        rec.log_panel_topology(x, y, w0, rom.a, rom.b, rom.h)
        rec.log_deflection_frames(r.t, w, every=max(1, len(r.t) // 2000))
        rec.log_static_shape(np.einsum("ijn,n->ij", rom.w_nodes, r.q_static) * rom.h)
        rec.log_time_series(r.t, {"w_075": r.w_075})
        wdot = np.gradient(r.w_075, r.t) if len(r.t) > 1 else np.zeros_like(r.w_075)
        rec.log_phase_portrait(r.w_075, wdot, h=1.0)
        rec.send_default_blueprint()
    return str(path)


def _validate(args) -> dict:
    from solver.flutter import flutter_boundary
    from solver.model import build_model
    from solver.rom.simulate import time_domain_onset

    cfg = config_from_args(args)
    fe = flutter_boundary(build_model(cfg), args.dT, criterion="damped")
    out = {"dT": args.dT, "lambda_cr_eigen_damped": fe.lambda_cr_damped,
           "eigen_status": fe.status, "lambda_cr_time": None, "rel_diff": None}
    if not np.isfinite(fe.lambda_cr_damped):
        out["note"] = "no damped frequency-domain boundary to compare with"
        return out
    rom = load_rom(cfg, args.modes, args.dT)
    lam = fe.lambda_cr_damped
    on = time_domain_onset(rom, args.dT, 0.85 * lam, 1.15 * lam, rtol=args.rtol, dt=args.dt)
    out.update(lambda_cr_time=on.lambda_cr_time, bracket=list(on.bracket),
               growth_at_bracket=list(on.growth), simulations=on.simulations,
               n_modes=rom.N, dt=args.dt,
               rel_diff=(on.lambda_cr_time - lam) / lam if np.isfinite(on.lambda_cr_time)
               else None)
    return out


def _lco(args) -> dict:
    from solver.rom.simulate import lco_diagram

    cfg = config_from_args(args)
    rom = load_rom(cfg, args.modes, args.dT)
    d = lco_diagram(rom, args.dT, np.asarray(args.lam, float), t_end=args.t_end, dt=args.dt)
    out = {"dT": args.dT, "lam": d.lam, "lco_amplitude_over_h": d.amplitude_over_h,
           "lco_amplitude_075": d.amplitude_075, "regime": list(d.regime), "n_modes": rom.N}
    if args.plot:
        from smahc_env.plots import plot_lines

        plot_lines(args.plot, d.lam, {"max |w|/h": d.amplitude_over_h,
                                      "|w|/h at (0.75a, 0.5b)": d.amplitude_075},
                   xlabel=r"$\lambda$", ylabel="LCO amplitude / h",
                   title=f"{cfg.name or args.config}: limit cycles, dT = {args.dT:g} C")
        out["plot"] = str(args.plot)
    return out


def _lam_spec(text: str):
    from solver.errors import SmahcInputError

    try:
        return parse_temperature_spec(text, "--lam")
    except SmahcInputError as exc:
        raise argparse.ArgumentTypeError(exc.reason) from None


def _common(p, *, t_end=1.0):
    add_config_argument(p)
    p.add_argument("--dT", type=finite_float, default=0.0, help="temperature rise (C)")
    p.add_argument("--modes", type=int_at_least(1, 48), default=DEFAULT_MODES,
                   help=f"in-vacuo modes in the ROM basis (default {DEFAULT_MODES}; two flutter "
                   "shapes at dT are added)")
    p.add_argument("--dt", type=positive_float, default=1e-4, help="time step (s), default 1e-4")
    p.add_argument("--t-end", dest="t_end", type=positive_float, default=t_end,
                   help=f"simulated time (s), default {t_end:g}")


def register(subparsers) -> None:
    p = add_command(subparsers, "simulate", func=_simulate, kernels=True,
                    help="time integration of the reduced-order model at (dT, lambda)")
    _common(p)
    p.add_argument("--lam", type=finite_float, required=True, help="dynamic pressure lambda")
    p.add_argument("--perturbation", type=positive_float, default=1e-2,
                   help="initial perturbation about the static state (~w/h)")
    p.add_argument("--plot", default=None, help="PNG of w/h at (0.75a, 0.5b) against time")
    from smahc_env.viz import rrd_file_arg

    p.add_argument("--rrd", default=None, type=rrd_file_arg,
                   help="write a rerun recording (.rrd)")

    p = add_command(subparsers, "validate", func=_validate, kernels=True,
                    help="time-domain flutter onset against the damped eigen boundary")
    _common(p)
    p.add_argument("--rtol", type=positive_float, default=1e-3, help="relative bisection tolerance")

    p = add_command(subparsers, "lco", func=_lco, kernels=True,
                    help="limit-cycle amplitude against lambda")
    _common(p)
    p.add_argument("--lam", type=_lam_spec, required=True, help="e.g. 400:1200:50")
    p.add_argument("--plot", default=None, help="PNG of the bifurcation diagram")
