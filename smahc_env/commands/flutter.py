"""Flutter command: ``smahc flutter``.

``smahc flutter CONFIG --dT 0,10,20 [--criterion coalescence|damped] [--plot FILE.png]
[--csv FILE] [--sweep-plot PREFIX] [--rrd FILE.rrd] [--json]``
    Frequency-domain flutter boundary at each temperature rise:
    ``{"dT": [...], "lambda_cr": [...], "lambda_cr_damped": [...], "omega_cr": [...],
    "status": [...]}`` (null where no boundary was found; ``status`` says why).
    ``--plot`` draws the boundary against ``dT``; ``--sweep-plot PREFIX`` draws, for the
    first temperature, the eigenvalue-vs-lambda coalescence curve (Fig. 9) and the V-g
    style damping curve as ``PREFIX_coalescence.png`` and ``PREFIX_damping.png``; ``--rrd``
    records that sweep for the rerun viewer: the V-g and V-f diagrams (``Re(Omega)`` and
    ``Im(Omega)`` over ``omega_0`` of the tracked modes against ``lambda``, the
    coalescence marked) and the paths of the eigenvalues ``kbar`` in the complex plane.
"""

from __future__ import annotations

import numpy as np

from smahc_env.commands import (
    add_command,
    add_config_argument,
    config_from_args,
    int_at_least,
    positive_float,
    temperature_spec_arg,
)

__all__ = ["register"]


def _flutter(args) -> dict:
    from solver.flutter import boundary_over_temperature
    from solver.model import build_model

    cfg = config_from_args(args)
    model = build_model(cfg)
    dTs = np.asarray(args.dT, dtype=float)
    res = boundary_over_temperature(model, dTs, criterion=args.criterion, tol=args.tol,
                                    lam_max=args.lam_max, n_modes=args.modes)
    out = {
        "dT": dTs,
        "lambda_cr": [r.lambda_cr for r in res],
        "lambda_cr_damped": [r.lambda_cr_damped for r in res],
        "lambda_div": [r.lambda_div for r in res],
        "omega_cr": [r.omega_cr for r in res],
        "status": [r.status for r in res],
        "pair": [list(r.pair) if r.pair else None for r in res],
        "criterion": args.criterion,
        "tol": args.tol,
        "n_modes": args.modes,
        "mu_over_M": cfg.aero.mu_over_M,
        "log": [list(r.log) for r in res],
    }
    if args.csv:
        from solver.io import write_atomic

        lines = ["dT,lambda_cr,lambda_cr_damped,omega_cr,status"]
        for i in range(len(dTs)):
            vals = [out["lambda_cr"][i], out["lambda_cr_damped"][i], out["omega_cr"][i]]
            txt = ",".join("" if not np.isfinite(v) else f"{v:.6g}" for v in vals)
            lines.append(f"{dTs[i]:g},{txt},{out['status'][i]}")
        write_atomic(args.csv, "\n".join(lines) + "\n")
        out["csv"] = str(args.csv)
    if args.plot:
        from smahc_env.plots import plot_lines

        plot_lines(args.plot, dTs, {"coalescence": np.array(out["lambda_cr"], float),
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
    return out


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
    from smahc_env.plots import plot_lines

    dT, lams = sw.dT, sw.lam
    freq = np.sqrt(np.abs(sw.kbar.real)) * np.sign(sw.kbar.real)
    marks = {}
    if np.isfinite(result.lambda_cr):
        marks[f"lambda_cr = {result.lambda_cr:.1f}"] = (result.lambda_cr, result.omega_cr)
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
    lines = [f"criterion: {r['criterion']} (tol {r['tol']:g}), lowest {r['n_modes']} modes",
             "   dT    lambda_cr  lambda_cr_damped  omega_cr  status"]
    for d, a, b, w, s in zip(r["dT"], r["lambda_cr"], r["lambda_cr_damped"], r["omega_cr"],
                             r["status"], strict=True):
        f = lambda v: "      -" if not np.isfinite(v) else f"{v:9.2f}"  # noqa: E731
        lines.append(f"{d:6.1f}  {f(a)}  {f(b):>16}  {f(w):>8}  {s}")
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
