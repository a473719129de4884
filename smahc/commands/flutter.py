"""Flutter command: ``smahc flutter``.

``smahc flutter CONFIG --dT 0,10,20 [--criterion coalescence|damped] [--plot FILE.png]
[--csv FILE] [--sweep-plot PREFIX] [--rrd FILE.rrd] [--json]``
    Frequency-domain flutter boundary at each temperature rise:
    ``{"dT": [...], "lambda_cr": [...], "lambda_cr_coalescence": [...],
    "lambda_cr_damped": [...], "omega_cr": [...], "status": [...]}`` (null where no
    boundary was found; ``status`` says why). ``lambda_cr`` (and ``omega_cr``, ``pair``,
    ``status``) belong to the first instability under ``--criterion``; both criteria's
    boundaries are reported by name beside it (docs/stability.md).
    ``--plot`` draws the boundary against ``dT``; ``--sweep-plot PREFIX`` draws, for the
    first temperature, the eigenvalue-vs-lambda coalescence curve (Fig. 9) and the V-g
    style damping curve as ``PREFIX_coalescence.png`` and ``PREFIX_damping.png``; ``--rrd``
    records that sweep for the rerun viewer: the V-g and V-f diagrams (``Re(Omega)`` and
    ``Im(Omega)`` over ``omega_0`` of the tracked modes against ``lambda``, the
    coalescence marked) and the paths of the eigenvalues ``kbar`` in the complex plane.
    ``lambda_cr_coalescence`` / ``lambda_cr_damped`` are the first instability of any kind
    (flutter, fold, divergence) under each criterion; ``intervals`` lists, per temperature, every
    unstable interval found (``{"kind", "criterion", "start", "end", "pair", ...}``, ``end``
    null when open at ``lam_max``) up to where the scan stopped (``lambda_scanned``: once
    both criteria have an interval, or ``lam_max`` with ``--complete``); ``lambda_fold`` the
    first fold of the aerostatic branch.

``smahc stability-map CONFIG --dT 0:120:5 [--lam-max L] [--criterion ...] [--jobs N] [--plot F.png]
[--csv F] [--json]``
    Every unstable interval of ``lambda`` in ``[0, lam_max]`` at each temperature
    (:func:`solver.flutter.stability_map`): ``{"dT", "intervals", "lambda_cr",
    "lambda_cr_coalescence", "lambda_cr_damped", "lambda_fold", "status", ...}``;
    ``--plot`` draws the ``(dT, lambda)`` plane (stable, flutter under each criterion,
    divergence, beyond a fold), ``--csv`` writes one row per interval.
"""

from __future__ import annotations

import numpy as np

from smahc.commands import (
    add_command,
    add_config_argument,
    config_from_args,
    finite_float,
    int_at_least,
    positive_float,
    require_converged,
    temperature_spec_arg,
)
from solver.errors import SmahcInputError

__all__ = ["register"]


def _flutter(args) -> dict:
    from solver.flutter import boundary_over_temperature
    from solver.model import build_model

    cfg = _with_sigma_r(config_from_args(args), args.sigma_r)
    model = build_model(cfg)
    dTs = np.asarray(args.dT, dtype=float)
    res = boundary_over_temperature(model, dTs, criterion=args.criterion, tol=args.tol,
                                    lam_max=args.lam_max, n_modes=args.modes,
                                    complete=args.complete)
    out = {
        "dT": dTs,
        # lambda_cr: the boundary under --criterion; both criteria by name beside it
        "lambda_cr": [r.boundary() for r in res],
        "lambda_cr_coalescence": [r.lambda_cr for r in res],
        "lambda_cr_damped": [r.lambda_cr_damped for r in res],
        "lambda_div": [r.lambda_div for r in res],
        "omega_cr": [r.frequency() for r in res],
        "omega_cr_coalescence": [r.omega_cr for r in res],
        "omega_cr_damped": [r.omega_cr_damped for r in res],
        "status": [r.status for r in res],
        "pair": [_pair(r) for r in res],
        "lambda_fold": [r.lambda_fold for r in res],
        "lambda_flutter": [r.lambda_flutter for r in res],
        "lambda_scanned": [r.lambda_scanned for r in res],
        "intervals": [[i.to_dict() for i in r.intervals] for r in res],
        "static_failure": [r.static_failure for r in res],
        "criterion": args.criterion,
        "tol": args.tol,
        "n_modes": args.modes,
        "mu_over_M": cfg.aero.mu_over_M,
        "log": [list(r.log) for r in res],
        "sigma_r": args.sigma_r,
    }
    if args.csv:
        from solver.io import write_atomic

        lines = ["dT,criterion,lambda_cr,lambda_cr_coalescence,lambda_cr_damped,omega_cr,"
                 "status"]
        for i in range(len(dTs)):
            vals = [out["lambda_cr"][i], out["lambda_cr_coalescence"][i],
                    out["lambda_cr_damped"][i], out["omega_cr"][i]]
            txt = ",".join("" if not np.isfinite(v) else f"{v:.6g}" for v in vals)
            lines.append(f"{dTs[i]:g},{args.criterion},{txt},{out['status'][i]}")
        write_atomic(args.csv, "\n".join(lines) + "\n")
        out["csv"] = str(args.csv)
    if args.plot:
        from smahc.plots import plot_lines

        plot_lines(args.plot, dTs, {"coalescence": np.array(out["lambda_cr_coalescence"],
                                                            float),
                                    "damped": np.array(out["lambda_cr_damped"], float)},
                   xlabel=r"$\Delta T$ (C)", ylabel=r"$\lambda_{cr}$",
                   title=f"{cfg.name or args.config}: flutter boundary")
        out["plot"] = str(args.plot)
    if args.sweep_plot or args.rrd:
        sw = _sweep(model, float(dTs[0]), res[0], args)
        if args.sweep_plot:
            out["sweep_plots"] = _sweep_plots(sw, res[0], args)
        if args.rrd:
            out["rrd"] = _sweep_rrd(args.rrd, sw, res[0])
    bad = [f"dT = {d:g} ({r.status}: {_why(r)})" for d, r in zip(dTs, res, strict=True)
           if r.status in NOT_CONVERGED]
    return require_converged(out, bad, f"flutter boundary ({args.criterion})")


#: statuses of a boundary that a solver failed to deliver (exit status 1); the others
#: (flutter, flutter_postbuckled, fold, divergence, unstable_at_zero,
#: no_flutter_below_lam_max) are answers
NOT_CONVERGED = ("not_converged", "static_not_converged")


def _why(r) -> str:
    if r.static_failure:
        return r.static_failure
    if r.status == "not_converged":
        return "the full eigenproblem did not confirm the bracket"
    return r.log[-1] if r.log else r.status


def _pair(r):
    """Sorted indices of the pair at the start of the first flutter interval under the
    result's criterion (None when that interval is no flutter)."""
    if r.criterion == "coalescence":
        return list(r.pair) if r.pair else None
    first = min((i for i in r.intervals_for() if np.isfinite(i.start)),
                key=lambda i: i.start, default=None)
    if first is None or first.kind != "flutter" or first.pair_at_start is None:
        return None
    return list(first.pair_at_start)


def _with_sigma_r(cfg, sigma_r_MPa):
    """`cfg` with the recovery-stress state ``sma.sigma_r`` (``--sigma-r``, MPa), if given."""
    if sigma_r_MPa is None:
        return cfg
    if cfg.sma is None:
        raise SmahcInputError("--sigma-r", "needs a panel with SMA fibres (an [sma] section)")
    if not 0.0 <= sigma_r_MPa <= 2000.0:
        raise SmahcInputError("--sigma-r", f"must be in [0, 2000] MPa (got {sigma_r_MPa:g}; "
                                           f"no Nitinol fibre holds more than 2 GPa)")
    from solver.config import with_overrides

    return with_overrides(cfg, {"sma.sigma_r": sigma_r_MPa * 1e6})


def _sweep(model, dT, result, args):
    from solver.flutter import flutter_sweep

    lam_end = result.lambda_cr if np.isfinite(result.lambda_cr) else args.lam_max / 3
    lams = np.linspace(0.0, 1.3 * lam_end, 80)
    return flutter_sweep(model, dT, lams, n_modes=args.modes)


def _sweep_rrd(path, sw, result) -> dict:
    """The sweep ``sw`` as a rerun recording (blueprint ``sweep``); its summary."""
    from smahc_env.viz import PanelRecorder

    coal = None
    if np.isfinite(result.lambda_cr) and np.isfinite(result.omega_cr):
        coal = (result.lambda_cr, result.omega_cr)
    with PanelRecorder(path, application_id="smahc-flutter") as rec:
        # ticks of the lambda timeline: lambda itself (rounded) unless points are closer
        step = float(np.min(np.diff(sw.lam))) if sw.lam.size > 1 else 1.0
        res = 1.0 if step >= 1.5 else 10.0 ** np.floor(np.log10(step / 1.5))
        rec.log_flutter_eigenvalues(sw.lam, sw.frequency, sw.growth, coalescence=coal,
                                    lambda_resolution=res)
        focus = max(result.pair) + 2 if result.pair else None  # the pair and the next mode
        rec.log_eigenvalue_paths(sw.lam, sw.kbar, lambda_resolution=res,
                                 focus_modes=None if focus is None
                                 else min(focus, sw.kbar.shape[1]))
        rec.send_default_blueprint(kind="sweep")
    s = rec.close()
    return {"path": s.path, "status": s.status, "size_bytes": s.size_bytes, "dT": sw.dT}


def _sweep_plots(sw, result, args) -> list[str]:
    from smahc.plots import plot_lines

    dT, lams = sw.dT, sw.lam
    freq = np.sqrt(np.abs(sw.kbar.real)) * np.sign(sw.kbar.real)
    marks = {}
    if np.isfinite(result.lambda_cr):
        marks[f"coalescence at lambda = {result.lambda_cr:.1f}"] = (result.lambda_cr,
                                                                    result.omega_cr)
    p1 = f"{args.sweep_plot}_coalescence.png"
    plot_lines(p1, lams, {f"mode {j + 1}": freq[:, j] for j in range(min(4, freq.shape[1]))},
               xlabel=r"$\lambda$", ylabel=r"$\sqrt{\mathrm{Re}\,\bar k}$ ($\omega/\omega_0$)",
               title=f"coalescence curve, dT = {dT:g} C", markers=marks)
    p2 = f"{args.sweep_plot}_damping.png"
    plot_lines(p2, lams, {f"mode {j + 1}": sw.growth[:, j] for j in range(min(4, freq.shape[1]))},
               xlabel=r"$\lambda$", ylabel=r"Re$(\Omega)/\omega_0$",
               title=f"damping (V-g style), dT = {dT:g} C")
    return [p1, p2]


def _human(r: dict) -> str:
    lines = [f"criterion: {r['criterion']} (tol {r['tol']:g}), lowest {r['n_modes']} modes; "
             f"lambda_cr is the first instability under {r['criterion']}",
             "   dT  lambda_cr  coalescence     damped  omega_cr  status"]
    for d, a, c, b, w, s in zip(r["dT"], r["lambda_cr"], r["lambda_cr_coalescence"],
                                r["lambda_cr_damped"], r["omega_cr"], r["status"],
                                strict=True):
        f = lambda v: "none" if not np.isfinite(v) else f"{v:.2f}"  # noqa: E731
        lines.append(f"{d:5.1f}  {f(a):>9}  {f(c):>11}  {f(b):>9}  {f(w):>8}  {s}")
    return "\n".join(lines)


def _fmt(v) -> str:
    return "open" if v is None else f"{v:.2f}"


def _stability_map(args) -> dict:
    from smahc.stability_plot import plot_stability_map
    from solver.flutter import stability_map
    from solver.model import build_model

    if args.lam_max is None or not np.isfinite(args.lam_max) or args.lam_max <= 0:
        raise SmahcInputError("--lam-max", f"must be a positive finite number (got "
                              f"{args.lam_max!r})")
    cfg = config_from_args(args)
    model = build_model(cfg)
    dTs = np.asarray(args.dT, dtype=float)
    bar = None
    if not args.json:
        from tqdm import tqdm

        bar = tqdm(total=len(dTs), desc="stability-map", unit="dT", leave=False)
    try:
        smap = stability_map(model, dTs, lam_max=args.lam_max, tol=args.tol,
                             n_modes=args.modes, jobs=args.jobs,
                             progress=None if bar is None else (lambda i: bar.update(1)))
    finally:
        if bar is not None:
            bar.close()
    out = smap.to_dict()
    out.update(config=cfg.name or str(args.config), criterion=args.criterion, tol=args.tol,
               n_modes=args.modes, mu_over_M=cfg.aero.mu_over_M,
               lambda_cr=out[f"lambda_cr_{args.criterion}"])
    if args.csv:
        from solver.io import write_atomic

        lines = ["dT,kind,criterion,start,end,pair,frequency,branch"]
        for t, kind, crit, a, b, pair, freq, br in smap.rows():
            pr = "" if pair is None else f"{pair[0]}-{pair[1]}"
            fq = "" if not np.isfinite(freq) else f"{freq:.6g}"
            lines.append(f"{t:g},{kind},{crit or ''},{a:.6g},{'' if b is None else f'{b:.6g}'},"
                         f"{pr},{fq},{br}")
        write_atomic(args.csv, "\n".join(lines) + "\n")
        out["csv"] = str(args.csv)
    if args.plot:
        plot_stability_map(smap, args.plot, criterion=args.criterion,
                           title=f"{cfg.name or args.config}: stability map "
                                 f"(mu/M = {cfg.aero.mu_over_M:g})")
        out["plot"] = str(args.plot)
    bad = []
    for t, scan in zip(dTs, smap.scans, strict=True):
        if scan is None or scan.status != "complete":
            why = "static state at lambda = 0" if scan is None else (scan.static_failure
                                                                      or scan.status)
            bad.append(f"dT = {t:g} ({why})")
            continue
        first = scan.first(args.criterion)
        if first is not None and not first.verified:
            bad.append(f"dT = {t:g} (first {args.criterion} boundary {first.start:.6g} not "
                       "confirmed by the full eigenproblem)")
    return require_converged(out, bad, f"stability map ({args.criterion})")


def _human_map(r: dict) -> str:
    lines = [f"{r['config']}: stability along lambda in [0, {r['lam_max']:g}] "
             f"(first instability under {r['criterion']})",
             "   dT  lambda_cr  intervals"]
    for t, lc, ivs, st in zip(r["dT"], r["lambda_cr"], r["intervals"], r["status"],
                              strict=True):
        txt = "; ".join(f"{i['kind']}{'/' + i['criterion'] if i['criterion'] else ''} "
                        f"[{_fmt(i['start'])}, {_fmt(i['end'])}]" for i in ivs) or "stable"
        if st != "complete":
            txt += f" ({st})"
        lines.append(f"{t:6.1f}  {'none' if lc is None else _fmt(lc):>9}  {txt}")
    return "\n".join(lines)


def register(subparsers) -> None:
    p = add_command(subparsers, "flutter", func=_flutter, human=_human,
                    help="frequency-domain flutter boundary lambda_cr(dT)")
    add_config_argument(p)
    p.add_argument("--dT", type=temperature_spec_arg("--dT"), default=(0.0,),
                   help="temperature rises: '0,10,20', '0:60:10' or '40' (default 0)")
    p.add_argument("--criterion", choices=("coalescence", "damped"), default="coalescence")
    p.add_argument("--tol", type=positive_float, default=0.1, help="bisection tolerance in lambda")
    p.add_argument("--lam-max", dest="lam_max", type=positive_float, default=3000.0)
    p.add_argument("--modes", type=int_at_least(2), default=6,
                   help="lowest eigenvalues the criteria consider (default 6)")
    p.add_argument("--plot", default=None, help="PNG of the boundary against dT")
    p.add_argument("--csv", default=None, help="write the boundary as CSV")
    p.add_argument("--sweep-plot", dest="sweep_plot", default=None,
                   help="PREFIX for the coalescence and damping plots at the first dT")
    from smahc_env.viz import rrd_file_arg

    p.add_argument("--rrd", default=None, type=rrd_file_arg,
                   help="rerun recording (.rrd) of the sweep at the first dT: V-g, V-f "
                   "diagrams and eigenvalue paths")
    p.add_argument("--sigma-r", dest="sigma_r", type=finite_float, default=None,
                   help="recovery-stress state of the SMA fibres (MPa) instead of the "
                        "table's heating curve (e.g. a cooling value from smahc sma)")
    p.add_argument("--complete", action="store_true",
                   help="scan all of [0, lam-max] (every interval), not only up to the first "
                        "boundaries")

    q = add_command(subparsers, "stability-map", func=_stability_map, human=_human_map,
                    help="every unstable interval of lambda over a range of dT (stability map)")
    add_config_argument(q)
    q.add_argument("--dT", type=temperature_spec_arg("--dT"), default=(0.0,),
                   help="temperature rises: '0:120:5', '0,10,20' or '40' (default 0)")
    q.add_argument("--lam-max", dest="lam_max", type=positive_float, default=1200.0,
                   help="end of the scan in lambda (default 1200)")
    q.add_argument("--criterion", choices=("coalescence", "damped"), default="coalescence",
                   help="criterion of lambda_cr and of the plot's line")
    q.add_argument("--tol", type=positive_float, default=0.1,
                   help="bracket width of the interval ends in lambda")
    q.add_argument("--modes", type=int_at_least(2), default=6,
                   help="lowest eigenvalues the criteria consider (default 6)")
    q.add_argument("--jobs", type=int_at_least(1), default=1,
                   help="worker processes for the scans along lambda (default 1; the same "
                        "result, in the same order, with any number)")
    q.add_argument("--plot", default=None, help="PNG of the (dT, lambda) plane")
    q.add_argument("--csv", default=None, help="write one row per interval as CSV")
