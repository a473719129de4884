"""Reduced-order-model commands: ``smahc simulate``, ``validate``, ``rom``, ``lco``.

``smahc simulate CONFIG --dT X --lam L [--t-end S] [--dt S] [--modes N] [--plot FILE.png] [--json]``
    (``--order full``: the full FE model, :mod:`smahc.commands.full_order`)
    ``{"wmax_over_h", "growth_rate", "lco_amplitude_over_h", "regime", ...}``
    (regime: stable | flutter_lco | buckled_static | chaotic | diverged).
``smahc validate CONFIG --dT X [--modes N] [--order rom|full] [--json]``
    Three numbers, each with the pair that drives it: the FE damped boundary
    (``fe``), the certified ROM's own linear boundary over its whole basis (``rom``)
    and the time-domain onset of the Newmark kernels (``time``: bisection on the growth
    of a small perturbation above ``growth_tol``, its pair the ROM eigenpair of the
    measured frequency); ``rel_rom_fe`` (a check of the basis, <= 0.5 %) and
    ``rel_time_rom`` (a check of the integrator, <= 0.1 %) in ``checks``.
``smahc rom CONFIG --dT 0,30 [--modes N] [--nonlinear [--factors 1.1,1.3,1.5] [--t-end S]
[--max-modes M]] [--json]``
    Build or load the certified ROM and print its certificate (FE and ROM boundaries
    per temperature, their relative difference, ROM instabilities below the FE one).
    ``--nonlinear``: also its limit cycles against the full FE model at those factors of
    the FE damped boundary (:mod:`solver.transient.certificate`; the basis is enriched
    with in-vacuo modes while the amplitude differs by more than 3 %, else the ROM is
    flagged: one line on stderr), in ``nonlinear_certificate``; the other keys then
    describe the final ROM. Cached beside the ROMs.
``smahc lco CONFIG --dT X --lam 400:1200:50 [--plot FILE.png] [--json]``
    Limit-cycle amplitude against lambda (bifurcation diagram).
"""

from __future__ import annotations

import argparse

import numpy as np

from smahc.commands import (
    add_command,
    add_config_argument,
    config_from_args,
    finite_float,
    int_at_least,
    nonnegative_float,
    parse_temperature_spec,
    positive_float,
)

__all__ = ["register", "load_rom"]

DEFAULT_MODES = 8


def load_rom(cfg, n_modes: int, flutter_dT=None, *, certify: bool = True, grid=None):
    """The (disk-cached) certified reduced model of a configuration.

    The basis is the ``n_modes`` lowest in-vacuo modes plus, at each temperature of
    ``flutter_dT`` (a number or a sequence) where the panel flutters, the real and
    imaginary parts of the FE critical flutter mode and the FE aerostatic state at the
    FE boundary (:func:`solver.rom.basis.modal_basis`); with ``certify`` the ROM's
    linear flutter boundaries are certified there against the FE ones and the basis
    enriched while the certificate fails (:mod:`solver.rom.certificate`; a ROM that
    still fails is returned with a warning on stderr). ``grid``: the temperature grid
    (default :func:`solver.rom.reduce.default_dT_grid`; the nonlinear certificate's trials
    use the certified temperatures alone, not cached).
    """
    from solver.errors import ConvergenceError, SmahcInputError
    from solver.rom.reduce import default_dT_grid, reduce_model

    temps = [] if flutter_dT is None else [float(x) for x in np.atleast_1d(flutter_dT)]
    cache = grid is None
    full = default_dT_grid(cfg)
    for x in temps:
        if not full[0] <= x <= full[-1]:
            raise SmahcInputError("--dT", f"{x:g} C is outside the ROM's temperature grid "
                                  f"[{full[0]:g}, {full[-1]:g}] C")
    grid = full if grid is None else np.unique(np.asarray(grid, float))
    kw = {"certify_dT": temps} if (certify and temps) else {}
    kw.update(cache=cache, dT_grid=None if cache else grid)
    if temps:
        shapes = [(kind, d) for d in temps for kind in ("flutter", "aerostatic")]
        try:
            return reduce_model(cfg, n_modes=n_modes, static_shapes=shapes, **kw)
        except ConvergenceError:
            pass
    return reduce_model(cfg, n_modes=n_modes, **kw)


def _simulate(args) -> dict:
    from solver.rom.simulate import simulate

    cfg = config_from_args(args)
    if args.order == "full":  # issue 32: the full FE model integrated in time
        from smahc.commands.full_order import simulate_command

        return simulate_command(args, cfg)
    rom = load_rom(cfg, args.modes, args.dT)
    r = simulate(rom, args.dT, args.lam, t_end=args.t_end, dt=args.dt,
                 perturbation=args.perturbation)
    out = {"dT": args.dT, "lam": args.lam, "wmax_over_h": r.wmax_over_h,
           "growth_rate": r.growth_rate, "lco_amplitude_over_h": r.lco_amplitude_over_h,
           "lco_amplitude_075": r.lco_amplitude_075, "lco_location": list(r.lco_location),
           "regime": r.regime, "status": r.status, "static_converged": r.static_converged,
           "steps": r.steps, "dt": r.dt, "n_modes": rom.N, "notes": list(r.notes)}
    if args.plot:
        from smahc.plots import plot_lines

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
    from solver.rom.certificate import pair_of_frequency, time_domain_onset

    cfg = config_from_args(args)
    rom = load_rom(cfg, args.modes, args.dT)
    ent = rom.certificate["entries"][0] if rom.certificate else None
    if ent is None:  # cannot happen with certify=True; kept for a clear message
        raise RuntimeError("validate: the ROM carries no certificate")
    fe, ro = ent["fe"], ent["rom"]
    lam_fe, lam_rom = fe["lambda_damped"], ro["lambda_damped"]
    out = {"dT": args.dT, "n_modes": rom.N,
           "fe": {"lambda_cr": lam_fe, "pair": fe["pair"], "status": fe["status"],
                  "omega_cr": fe["omega_cr_damped"], "criterion": "damped"},
           "rom": {"lambda_cr": lam_rom, "pair": ro["pair_damped"], "kbar": ro["kbar_damped"],
                   "status": ro["status"], "criterion": "damped"},
           "time": {"lambda_cr": None, "pair": None},
           "rel_rom_fe": ent["rel_diff_damped"], "rel_time_rom": None, "rel_time_fe": None,
           "certificate_passed": ent["passed"], "certificate_reasons": ent["reasons"],
           "below_fe": ent["below_fe"],
           # the previous output's names
           "lambda_cr_eigen_damped": lam_fe, "eigen_status": fe["status"],
           "lambda_cr_time": None, "rel_diff": None}
    ref = lam_rom if lam_rom is not None else lam_fe
    if ref is None:
        out["note"] = "neither the FE nor the ROM has a damped boundary below lambda_max"
        return out
    if ref <= 1e-6:
        out["note"] = ("the static state is unstable from lambda = 0 on: no onset to find in "
                       "the time domain")
        return out
    on = time_domain_onset(rom, args.dT, 0.85 * ref, _upper_bracket(rom, args.dT, ref),
                           rtol=args.rtol,
                           tau_end=args.tau_end, steps_per_period=args.steps_per_period,
                           sigma_at=1.001 * ref)
    out["time"] = {"lambda_cr": _f(on.lambda_cr), "bracket": list(on.bracket),
                   "growth_at_bracket": list(on.growth), "growth_tol": on.growth_tol,
                   "frequency": _f(on.frequency), "simulations": on.simulations,
                   "tau_end": on.tau_end, "dtau": on.dtau, "pair": None}
    if np.isfinite(on.lambda_cr):
        lt = on.lambda_cr
        if np.isfinite(on.frequency):
            out["time"]["pair"] = pair_of_frequency(rom, args.dT, on.bracket[1],
                                                    on.frequency)["pair"]
        out["lambda_cr_time"] = lt
        if lam_rom is not None:
            out["rel_time_rom"] = (lt - lam_rom) / lam_rom
        if lam_fe is not None:
            out["rel_time_fe"] = out["rel_diff"] = (lt - lam_fe) / lam_fe
    out["checks"] = {
        "integrator (|time - rom| <= 0.1 %)": out["rel_time_rom"] is not None
        and abs(out["rel_time_rom"]) <= 1e-3,
        "basis (|rom - fe| <= 0.5 %)": out["rel_rom_fe"] is not None
        and abs(out["rel_rom_fe"]) <= 5e-3}
    return out


def _validate_order(args) -> dict:
    if args.order != "full":
        return _validate(args)
    # issue 32: the full-order onset beside the FE and ROM ones (mesh checked first)
    from smahc.commands.full_order import add_full_onset, full_model

    model = full_model(config_from_args(args))
    return add_full_onset(args, model, _validate(args))


def _upper_bracket(rom, dT: float, ref: float) -> float:
    """Upper end of the time-domain bisection: ``1.15 ref``, or the middle of
    ``[ref, end]`` when the ROM's first damped interval closes before that (a window of
    instability: above it the panel is stable again)."""
    from solver.rom.certificate import rom_linear_boundary

    step = max(ref / 200.0, 0.05)
    if 1.2 * ref <= 2 * step:
        return 1.15 * ref
    rb = rom_linear_boundary(rom, dT, "damped", lam_max=1.2 * ref, lam_step=step,
                             tol=max(step / 10, 0.01))
    iv = next((i for i in rb.intervals if i["lam_hi"] >= ref), None)
    if iv is not None and iv["lam_hi"] < 1.15 * ref - step:
        return 0.5 * (ref + iv["lam_hi"] + 0.5 * step)
    return 1.15 * ref


def _f(x):
    return float(x) if x is not None and np.isfinite(x) else None


def _rom(args) -> dict:
    cfg = config_from_args(args)
    nl = None
    if args.nonlinear:  # issue 32: limit cycles against full order (mesh checked first)
        from smahc.commands.full_order import full_model
        from solver.transient.certificate import nonlinear_certificate, warn_if_failed

        model = full_model(cfg)
        rom, nl = nonlinear_certificate(
            model, lambda n: load_rom(cfg, n, args.dT, grid=args.dT), args.modes, args.dT,
            factors=args.factors, t_end=args.nl_t_end, max_modes=args.max_modes,
            final=lambda n: load_rom(cfg, n, args.dT))
        warn_if_failed(nl)
    else:
        rom = load_rom(cfg, args.modes, args.dT)
    out = {"config": cfg.name or args.config, "key": rom.key, "N": rom.N,
           "n_modes": rom.n_modes, "dT_grid": [float(rom.dT_grid[0]), float(rom.dT_grid[-1])],
           "basis": {k: rom.basis_info.get(k) for k in
                     ("kind", "requested_n_modes", "static_shapes", "dropped", "enrichment",
                      "max_basis")},
           "certificate": rom.certificate}
    if nl is not None:
        out["nonlinear_certificate"] = nl.to_dict()
    return out


def _lco(args) -> dict:
    from solver.rom.simulate import lco_diagram

    cfg = config_from_args(args)
    rom = load_rom(cfg, args.modes, args.dT)
    d = lco_diagram(rom, args.dT, np.asarray(args.lam, float), t_end=args.t_end, dt=args.dt)
    out = {"dT": args.dT, "lam": d.lam, "lco_amplitude_over_h": d.amplitude_over_h,
           "lco_amplitude_075": d.amplitude_075, "regime": list(d.regime), "n_modes": rom.N}
    if args.plot:
        from smahc.plots import plot_lines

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


def _factor_list(text: str):
    """``--factors``: comma-separated multiples of the boundary, each in (1, 3]."""
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be numbers separated by commas (got {text!r})"
                                         ) from None
    if not vals or not all(np.isfinite(v) and 1.0 < v <= 3.0 for v in vals):
        raise argparse.ArgumentTypeError(f"each factor must lie in (1, 3] (got {text!r})")
    return vals


def _nl_t_end(text: str) -> float:
    """``rom --t-end``: in [0.1, 1] s (0.1: ~25 periods at 250 Hz, for the motion to
    settle; 1: a bound on each full-order run, 10 000 steps at 1e-4 s)."""
    v = positive_float(text)
    if not 0.1 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"must lie in [0.1, 1] s (got {text!r})")
    return v


def _dT_list(text: str):
    from solver.errors import SmahcInputError

    try:
        return parse_temperature_spec(text, "--dT")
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


def _tau_end(text: str) -> float:
    """``--tau-end``: a record length in ``[30, 1e5]`` (30: the floor of the automatic
    record; 1e5: a bound on the length of each trial)."""
    v = positive_float(text)
    if not 30.0 <= v <= 1e5:
        raise argparse.ArgumentTypeError(f"must lie in [30, 1e5] (got {text!r})")
    return v


def register(subparsers) -> None:
    from smahc.commands.full_order import add_order_argument

    p = add_command(subparsers, "simulate", func=_simulate, kernels=True,
                    help="time integration of the reduced-order model at (dT, lambda)")
    _common(p)
    add_order_argument(p)
    p.add_argument("--lam", type=nonnegative_float, required=True, help="dynamic pressure lambda")
    p.add_argument("--perturbation", type=positive_float, default=1e-2,
                   help="initial perturbation about the static state (~w/h)")
    p.add_argument("--plot", default=None, help="PNG of w/h at (0.75a, 0.5b) against time")
    from smahc_env.viz import rrd_file_arg

    p.add_argument("--rrd", default=None, type=rrd_file_arg,
                   help="write a rerun recording (.rrd)")

    p = add_command(subparsers, "validate", func=_validate_order, kernels=True,
                    help="FE boundary, the ROM's linear boundary and the time-domain onset")
    _common(p)
    add_order_argument(p)
    p.add_argument("--rtol", type=positive_float, default=2e-4,
                   help="relative bisection tolerance of the time-domain onset")
    p.add_argument("--tau-end", dest="tau_end", type=_tau_end, default=None,
                   help="record length of each trial in tau = omega0 t, in [30, 1e5] "
                   "(default: 12 e-foldings of the growth the ROM predicts 0.1 %% above its "
                   "boundary, in [30, 1500])")
    p.add_argument("--steps-per-period", dest="steps_per_period", type=int_at_least(8),
                   default=40, help="Newmark steps per flutter period (validate ignores --dt)")

    p = add_command(subparsers, "rom", func=_rom,
                    help="build (or load) a certified ROM and print its certificate")
    add_config_argument(p)
    p.add_argument("--dT", type=_dT_list, default=(0.0,),
                   help="temperature rises to certify, e.g. 0,30 or 0:40:10 (default 0)")
    p.add_argument("--modes", type=int_at_least(1, 48), default=DEFAULT_MODES,
                   help=f"in-vacuo modes requested (default {DEFAULT_MODES})")
    from solver.transient.certificate import DEFAULT_FACTORS, DEFAULT_MAX_MODES

    p.add_argument("--nonlinear", action="store_true",
                   help="also certify the limit cycles against the full FE model integrated "
                   "in time (seconds to minutes; small meshes), adding in-vacuo modes while "
                   "the LCO amplitude differs by more than 3 %%")
    p.add_argument("--factors", type=_factor_list, default=DEFAULT_FACTORS,
                   help="with --nonlinear: multiples of the FE damped boundary compared, each "
                   "in (1, 3] (default " + ",".join(f"{f:g}" for f in DEFAULT_FACTORS) + ")")
    p.add_argument("--t-end", dest="nl_t_end", type=_nl_t_end, default=0.4,
                   help="with --nonlinear: simulated time of each run (s), in [0.1, 1] "
                   "(default 0.4: a limit cycle needs tens of periods to settle)")
    p.add_argument("--max-modes", dest="max_modes", type=int_at_least(1, 48),
                   default=DEFAULT_MAX_MODES, help="with --nonlinear: largest number of "
                   f"in-vacuo modes the enrichment tries (default {DEFAULT_MAX_MODES})")

    p = add_command(subparsers, "lco", func=_lco, kernels=True,
                    help="limit-cycle amplitude against lambda")
    _common(p)
    p.add_argument("--lam", type=_lam_spec, required=True, help="e.g. 400:1200:50")
    p.add_argument("--plot", default=None, help="PNG of the bifurcation diagram")
