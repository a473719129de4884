"""``--order full`` of ``smahc simulate`` and ``smahc validate`` (issue 32).

``smahc simulate CONFIG --dT X --lam L --order full [--t-end S] [--dt S] [--plot F] [--rrd F]``
    The full FE model integrated in time (:func:`solver.transient.simulate.simulate_full`),
    with the ROM run's JSON keys (``n_modes`` is null) plus ``order``, ``n_dofs``,
    ``frequency_hz`` and the integrator's ``diagnostics``.
``smahc validate CONFIG --dT X --order full``
    Adds ``full``, the full-order time-domain onset
    (:func:`solver.transient.simulate.full_order_onset`, bisection from +-2 % of the FE
    damped boundary), ``rel_full_fe`` and its check (<= 0.5 %) beside the FE and ROM ones.

A mesh with more free DOFs than :data:`solver.transient.newmark.MAX_FULL_ORDER_DOFS` is
refused (``SmahcInputError`` naming ``mesh``: one line on stderr, exit 2).
"""

from __future__ import annotations

import numpy as np

__all__ = ["ORDERS", "add_order_argument", "full_model", "simulate_command", "add_full_onset"]

ORDERS = ("rom", "full")
#: relative bisection tolerance of ``validate --order full`` (each trial is a full run)
FULL_ONSET_RTOL = 1e-3
#: Newmark steps a flutter period of each onset trial (the average-acceleration rule keeps
#: the linear stability boundary exact for any step; --steps-per-period is the ROM's)
FULL_ONSET_STEPS = 10


def add_order_argument(parser) -> None:
    """``--order {rom,full}`` (default ``rom``)."""
    parser.add_argument("--order", choices=ORDERS, default="rom",
                        help="rom (default): the certified reduced-order model; full: the full "
                        "FE model integrated in time (issue 32; small meshes)")


def full_model(cfg):
    """The FE model of ``cfg`` for full-order integration, refusing meshes past the limit.

    The interior nodes alone bound the free DOFs from below, so an oversized mesh is
    refused before it is assembled; the exact count is checked after.
    """
    from solver.errors import SmahcInputError
    from solver.model import build_model
    from solver.transient.newmark import MAX_FULL_ORDER_DOFS, check_full_order_size

    ms = cfg.mesh
    per_node = 4 + (2 if ms.membrane == "bilinear" else 8)
    lower = max(ms.nx - 1, 0) * max(ms.ny - 1, 0) * per_node
    if lower > MAX_FULL_ORDER_DOFS:
        raise SmahcInputError("mesh", f"{ms.nx} x {ms.ny} {ms.membrane} has more than {lower} "
                              f"free DOFs, past the full-order limit {MAX_FULL_ORDER_DOFS} "
                              "(use --order rom)")
    model = build_model(cfg)
    check_full_order_size(model)
    return model


def simulate_command(args, cfg) -> dict:
    """``smahc simulate --order full``: the ROM run's keys for the full FE model."""
    from solver.transient.simulate import simulate_full

    model = full_model(cfg)
    r = simulate_full(model, args.dT, args.lam, t_end=args.t_end, dt=args.dt,
                      perturbation=args.perturbation)
    out = {"dT": args.dT, "lam": args.lam, "wmax_over_h": r.wmax_over_h,
           "growth_rate": r.growth_rate, "lco_amplitude_over_h": r.lco_amplitude_over_h,
           "lco_amplitude_075": r.lco_amplitude_075, "lco_location": list(r.lco_location),
           "regime": r.regime, "status": r.status, "static_converged": r.static_converged,
           "steps": r.steps, "dt": r.dt, "n_modes": None, "notes": list(r.notes),
           "order": "full", "n_dofs": int(model.n), "frequency_hz": r.frequency_hz,
           "diagnostics": r.diagnostics}
    if getattr(args, "plot", None):
        from smahc.plots import plot_lines

        plot_lines(args.plot, r.t, {"w/h at (0.75a, 0.5b)": r.w_075}, xlabel="t (s)",
                   ylabel="w / h", title=f"{cfg.name or args.config} (full order): dT = "
                   f"{args.dT:g} C, lambda = {args.lam:g} ({r.regime})")
        out["plot"] = str(args.plot)
    if getattr(args, "rrd", None):
        out["rrd"] = _write_rrd(args.rrd, model, r)
    return out


def _write_rrd(path, model, r) -> str:
    from smahc_env.viz import PanelRecorder

    ny1, nx1 = r.w_nodes.shape[1:]
    x = np.linspace(0, model.a, nx1)
    y = np.linspace(0, model.b, ny1)
    w0 = np.broadcast_to(model.initial_shape(x), (ny1, nx1))
    with PanelRecorder(path) as rec:
        rec.log_panel_topology(x, y, w0, model.a, model.b, model.h)
        rec.log_deflection_frames(r.t, r.w_nodes * model.h, every=max(1, len(r.t) // 2000))
        rec.log_static_shape(model.nodal_deflection(r.W_static))
        rec.log_time_series(r.t, {"w_075": r.w_075})
        wdot = np.gradient(r.w_075, r.t) if len(r.t) > 1 else np.zeros_like(r.w_075)
        rec.log_phase_portrait(r.w_075, wdot, h=1.0)
        rec.send_default_blueprint()
    return str(path)


def add_full_onset(args, model, out: dict) -> dict:
    """Add the full-order time-domain onset of ``model`` (:func:`full_model`) to
    ``smahc validate``'s result ``out``."""
    from solver.transient.simulate import full_order_onset

    lam_fe = out.get("fe", {}).get("lambda_cr")
    out["full"] = {"lambda_cr": None, "n_dofs": int(model.n)}
    out["rel_full_fe"] = None
    if lam_fe is None:
        out["full"]["note"] = "no FE damped boundary to bracket the full-order onset"
    else:
        on = full_order_onset(model, args.dT, 0.98 * lam_fe, 1.02 * lam_fe,
                              rtol=FULL_ONSET_RTOL, sigma_at=1.001 * lam_fe,
                              steps_per_period=FULL_ONSET_STEPS)
        out["full"].update(on.to_dict())
        if np.isfinite(on.lambda_cr):
            out["rel_full_fe"] = (on.lambda_cr - lam_fe) / lam_fe
    checks = out.setdefault("checks", {})
    checks["full order (|full - fe| <= 0.5 %)"] = (out["rel_full_fe"] is not None
                                                   and abs(out["rel_full_fe"]) <= 5e-3)
    return out
