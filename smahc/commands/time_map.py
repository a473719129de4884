"""Time-domain validation of the stability map: ``smahc time-map``.

``smahc time-map CONFIG --dT SPEC --lam SPEC [--t-end S] [--dt S] [--modes N]
[--perturbation A] [--large-perturbation A] [--record-every K] [--engine serial|lanes]
[--max-steps N] [--jobs N]
[--plot F.png] [--plot-amplitude F.png] [--csv F] [--rrd F.rrd] [--rrd-point DT,LAM]
[--json]``
    At every ``(dT, lambda)`` of the grid the certified ROM of that ``dT`` (a family over
    the ``dT`` range, :func:`solver.rom.temperature_family.rom_family`, cached) is
    integrated from its aerostatic state plus a small perturbation
    (:func:`solver.rom.time_map.time_map`: each point's record in one serial-kernel call,
    the points shared among threads; ``--engine lanes``: one lane-kernel batch per ``dT``) and
    classified; the frequency-domain map (:func:`solver.flutter.stability_map`, damped
    criterion) is evaluated at the same points and the two compared off the band where the
    record cannot resolve the growth (:func:`solver.rom.time_map.agreement`).
    JSON: ``dT``, ``lam``, ``regime[dT][lam]``, ``growth_rate[dT][lam]`` (1/s),
    ``lco_amplitude[dT][lam]`` (``w/h``), ``eigen[dT][lam]``, ``sigma[dT][lam]`` (the eigen
    map's ``max Re Omega``, 1/s), ``agreement`` (``points``, ``band_points``,
    ``off_band_points``, ``off_band_agree``, ``fraction_off_band``, ``disagreements``), the
    ROM family (``family``: per member its ``dT`` range, ``N``, certificate status,
    ``flagged``; ``member``, ``n_modes_dT``, ``certified`` per ``dT``; ``agreement.
    uncertified``: the points of flagged members, counted apart), the eigen map's
    intervals. ``--large-perturbation A`` runs
    every point again from a perturbation ``A`` (e.g. 0.5 h) and adds ``regime_large`` and
    ``bistable[dT][lam]`` (the two regimes differ: a subcritical limit cycle, a snap
    between branches; no frequency-domain tool shows these). ``--plot`` draws the eigen map
    with the regimes as markers over it (bistable points ringed); ``--plot-amplitude`` the
    limit-cycle amplitude over the plane (both runs side by side with a large
    perturbation); ``--csv`` writes one row per point; ``--rrd`` a rerun recording of the
    map and of the motion at one point per regime, the bistable points and the
    ``--rrd-point`` s (:func:`write_time_map_rrd`; JSON ``rrd``: path, size, points per
    regime, the motions and their regimes when simulated again).
"""

from __future__ import annotations

import argparse

import numpy as np

from smahc.commands import (
    add_command,
    add_config_argument,
    config_from_args,
    int_at_least,
    parse_temperature_spec,
    positive_float,
    temperature_spec_arg,
)

__all__ = ["register", "run_time_map", "plot_time_map", "plot_amplitude_map",
           "write_time_map_rrd", "choose_points"]

DEFAULT_MODES = 8

#: marker and colour of each regime on the plot
_STYLE = {"stable": ("o", "tab:green"), "flutter": ("^", "gold"),
          "chaotic": ("*", "tab:orange"), "snap": ("s", "tab:blue"),
          "diverged": ("x", "black")}


def _lam_spec(text: str):
    from solver.errors import SmahcInputError

    try:
        return parse_temperature_spec(text, "--lam")
    except SmahcInputError as exc:
        raise argparse.ArgumentTypeError(exc.reason) from None


def _point_arg(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected DT,LAM (two numbers), got {text!r}") \
            from None
    if not (np.isfinite(a) and np.isfinite(b)):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return a, b


def run_time_map(cfg, dTs, lams, *, t_end=0.5, dt=1e-4, n_modes=DEFAULT_MODES,
                 perturbation=1e-2, record_every=1, max_steps=None, eigen_modes=6,
                 tol=0.1, jobs=1, large_perturbation=None, engine="serial",
                 progress=None) -> tuple[dict, object, object]:
    """The time map, the eigen map at its points and their agreement, as JSON-able data.

    Returns
    -------
    out : dict
    tm : solver.rom.time_map.TimeMap
    smap : solver.flutter.StabilityMap
    """
    from solver import limits
    from solver.flutter import stability_map
    from solver.model import build_model
    from solver.rom.temperature_family import rom_family
    from solver.rom.time_map import (
        agreement,
        check_grid,
        eigen_at,
        fe_check_beyond_fold,
        time_map,
    )

    dTs, lams, _ = check_grid(dTs, lams, t_end, dt, perturbation, max_steps=max_steps)
    if large_perturbation is not None:
        limits.check_steps(t_end, dt, runs=2 * dTs.size * lams.size,
                           max_steps=limits.MAX_STEPS if max_steps is None else max_steps)
    rom = rom_family(cfg, dTs, n_modes)
    tm = time_map(rom, dTs, lams, t_end=t_end, dt=dt, perturbation=perturbation,
                  record_every=record_every, max_steps=max_steps, engine=engine,
                  progress=progress)
    model = build_model(cfg)
    lam_max = max(1.0, 1.02 * float(lams.max()))
    smap = stability_map(model, dTs, lam_max=lam_max, n_modes=eigen_modes, tol=tol, jobs=jobs)
    eig = eigen_at(smap, lams, mu_over_M=float(cfg.aero.C_a), omega0=float(model.omega0))
    # past a fold where the scan found no state: the FE's verdict at the ROM's state
    eig, fe_notes = fe_check_beyond_fold(eig, rom, model, dTs, lams, tm=tm)
    ag = agreement(tm, eig)
    num = lambda a: [[None if not np.isfinite(x) else float(x) for x in r] for r in a]  # noqa: E731
    worst = [m.to_dict()["worst_rel_diff"] for m in rom.members]
    out = {"config": cfg.name, "dT": [float(x) for x in dTs], "lam": [float(x) for x in lams],
           "regime": [list(r) for r in tm.regime], "growth_rate": num(tm.growth_rate),
           "lco_amplitude": num(tm.lco_amplitude), "eigen": [list(r) for r in eig.label],
           "sigma": num(eig.sigma), "agreement": ag.to_dict(),
           "in_band": ag.in_band.tolist(), "static_converged": tm.static_converged.tolist(),
           "status": [list(r) for r in tm.status], "t_end": tm.t_end, "dt": tm.dt,
           "perturbation": tm.perturbation, "record_every": int(record_every),
           "n_modes": tm.n_modes, "rom_key": [m.rom.key for m in rom.members],
           "certificate_passed": rom.passed,
           "certificate_worst_rel_diff": max((w for w in worst if w is not None),
                                             default=None),
           "family": rom.to_dict(), "family_rule": rom.rule,
           "member": tm.member.tolist(), "n_modes_dT": tm.n_modes_dT.tolist(),
           "certified": tm.certified.tolist(),
           "intervals": smap.to_dict()["intervals"],
           "lambda_fold": smap.to_dict()["lambda_fold"], "criterion": "damped",
           "eigen_status": smap.to_dict()["status"],
           "lam_scanned": [None if s is None or not np.isfinite(s.lam_scanned)
                           else float(s.lam_scanned) for s in smap.scans],
           "remote": [list(r) for r in eig.remote],
           "notes": list(tm.notes) + list(smap.log) + list(fe_notes)}
    if large_perturbation is not None:
        # issue 31 item 3: a second, large perturbation; where the regimes differ the panel
        # has two attractors (a subcritical cycle, another static branch)
        big = time_map(rom, dTs, lams, t_end=t_end, dt=dt, perturbation=large_perturbation,
                       record_every=record_every, max_steps=max_steps, engine=engine)
        out["large_perturbation"] = float(large_perturbation)
        out["regime_large"] = [list(r) for r in big.regime]
        out["lco_amplitude_large"] = num(big.lco_amplitude)
        out["bistable"] = [[a != b for a, b in zip(r1, r2, strict=True)]
                           for r1, r2 in zip(tm.regime, big.regime, strict=True)]
        out["notes"] += list(big.notes)
    return out, tm, smap


def _time_map(args) -> dict:
    cfg = config_from_args(args)
    bar = None
    if not args.json:
        from tqdm import tqdm

        bar = tqdm(total=len(args.dT), desc="time-map", unit="dT", leave=False)
    try:
        out, tm, smap = run_time_map(
            cfg, args.dT, args.lam, t_end=args.t_end, dt=args.dt, n_modes=args.modes,
            perturbation=args.perturbation, record_every=args.record_every,
            max_steps=args.max_steps, jobs=args.jobs,
            large_perturbation=args.large_perturbation, engine=args.engine,
            progress=None if bar is None else (lambda i: bar.update(1)))
    finally:
        if bar is not None:
            bar.close()
    out["config"] = cfg.name or str(args.config)
    if args.csv:
        from solver.io import write_atomic

        lines = ["dT,lam,regime,growth_rate,lco_amplitude,eigen,sigma,in_band"]
        for i, d in enumerate(out["dT"]):
            for j, lam in enumerate(out["lam"]):
                g, a, s = (out[k][i][j] for k in ("growth_rate", "lco_amplitude", "sigma"))
                f = lambda v: "" if v is None else f"{v:.6g}"  # noqa: E731
                lines.append(f"{d:g},{lam:g},{out['regime'][i][j]},{f(g)},{f(a)},"
                             f"{out['eigen'][i][j]},{f(s)},{int(out['in_band'][i][j])}")
        write_atomic(args.csv, "\n".join(lines) + "\n")
        out["csv"] = str(args.csv)
    if args.plot:
        out["plot"] = str(plot_time_map(args.plot, out, smap))
    if args.plot_amplitude:
        out["plot_amplitude"] = str(plot_amplitude_map(args.plot_amplitude, out, smap))
    if args.rrd:
        out["rrd"] = write_time_map_rrd(args.rrd, cfg, out, smap, n_modes=args.modes,
                                        points=args.rrd_point)
    return out


#: most motions recorded in a ``--rrd`` (each a panel view)
MAX_MOTIONS = 4


def choose_points(out: dict, extra=(), max_points: int = MAX_MOTIONS) -> list[dict]:
    """The points whose motion ``--rrd`` records: ``extra`` (``(dT, lambda)`` asked for,
    each moved to the nearest grid point), then one per regime found (off the band where
    it has such points: the one nearest the centre of that regime's points, in units of
    the grid's spans), then the bistable points (their motion from the large
    perturbation); at most ``max_points``.

    Returns
    -------
    list of dict
        ``{"dT", "lam", "i", "j", "regime", "perturbation", "name"}`` (``name``: the
        entity root ``motion/<tag>_<regime>_dT<dT>_lam<lambda>[_large]``, ``tag`` A, B,
        ... the map's label of the point).
    """
    dT, lam = np.array(out["dT"]), np.array(out["lam"])
    reg = np.array(out["regime"], dtype=object)
    band = np.array(out["in_band"], dtype=bool)
    span = np.array([max(np.ptp(dT), 1e-9), max(np.ptp(lam), 1e-9)])
    picks: list[tuple[int, int, float]] = []
    for a, b in extra:
        picks.append((int(np.argmin(np.abs(dT - a))), int(np.argmin(np.abs(lam - b))),
                      out["perturbation"]))
    for name in ("stable", "flutter", "chaotic", "snap", "diverged"):
        sel = reg == name
        if (sel & ~band).any():
            sel = sel & ~band
        if not sel.any():
            continue
        ii, jj = np.nonzero(sel)
        xy = np.stack([dT[ii], lam[jj]], axis=1) / span
        c = np.argmin(np.sum((xy - xy.mean(axis=0)) ** 2, axis=1))
        picks.append((int(ii[c]), int(jj[c]), out["perturbation"]))
    if "bistable" in out:
        for i, j in zip(*np.nonzero(np.array(out["bistable"], dtype=bool)), strict=True):
            picks.append((int(i), int(j), out["large_perturbation"]))
    seen, chosen = set(), []
    for i, j, p in picks:
        if (i, j, p) in seen or len(chosen) >= max_points:
            continue
        seen.add((i, j, p))
        large = p != out["perturbation"]
        r = out["regime_large"][i][j] if large else out["regime"][i][j]
        tag = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"[len(chosen) % 26]
        name = f"motion/{tag}_{r}_dT{dT[i]:g}_lam{lam[j]:g}" + ("_large" if large else "")
        chosen.append({"dT": float(dT[i]), "lam": float(lam[j]), "i": i, "j": j,
                       "regime": r, "perturbation": float(p), "name": name})
    return chosen


def write_time_map_rrd(path, cfg, out: dict, smap, *, n_modes: int = DEFAULT_MODES,
                       points=()) -> dict:
    """The time map as a rerun recording (blueprint ``time_map``, written atomically).

    The map (:meth:`smahc_env.viz.PanelRecorder.log_regime_map`: the eigen map's damped
    regions, folds and ``lambda_cr``, the regimes as coloured points, the disagreements
    off the band and the bistable points as rings) and the motion at the points of
    :func:`choose_points`: rerun's native viewer has no selection callback into Python,
    so a click cannot choose what is shown; each chosen point is simulated again
    (:func:`solver.rom.simulate.simulate` on the ROM family's member at that ``dT``, the
    same perturbation and seed) and recorded as a child ``motion/<name>`` (the panel, ``w/h`` at
    ``(0.75 a, 0.5 b)``, the static state).

    Returns
    -------
    dict
        ``path``, ``size_bytes``, ``entity_paths`` (count), ``points`` (per regime),
        ``motions``: per chosen point ``dT``, ``lam``, ``name``, ``regime`` (the map's)
        and ``regime_simulate`` (the rerun's).
    """
    from smahc_env.viz import PanelRecorder
    from solver.rom.simulate import simulate
    from solver.rom.temperature_family import rom_family

    chosen = choose_points(out, points)
    # the map's ROM family (the same cached members): each motion on its dT's member
    family = rom_family(cfg, out["dT"], n_modes) if chosen else None
    d = smap.to_dict()
    ag = out["agreement"]
    bad = {(x["dT"], x["lam"]) for x in ag["disagreements"]}
    agree = [[(t, lam) not in bad for lam in out["lam"]] for t in out["dT"]]
    frac = ag["fraction_off_band"]
    motions = []
    with PanelRecorder(path, application_id="smahc-time-map") as rec:
        summary = rec.log_regime_map(
            out["dT"], out["lam"], out["regime"], intervals=d["intervals"],
            lam_max=smap.lam_max, lambda_cr=smap.lambda_cr("damped"),
            in_band=out["in_band"], agree=agree, bistable=out.get("bistable"),
            lco_amplitude=out["lco_amplitude"], missing=[s is None for s in smap.scans],
            selected=[(c["dT"], c["lam"], c["name"]) for c in chosen],
            title=f"{out['config']}: off-band agreement "
                  f"{'-' if frac is None else f'{100 * frac:.1f} %'}")
        for c in chosen:
            rom = family.rom_at(c["dT"])
            ny1, nx1, _ = rom.w_nodes.shape
            r = simulate(rom, c["dT"], c["lam"], t_end=out["t_end"], dt=out["dt"],
                         perturbation=c["perturbation"])
            x = np.linspace(0, rom.a, nx1)
            y = np.linspace(0, rom.b, ny1)
            w0 = np.broadcast_to(4 * rom.H * x * (rom.a - x) / rom.a**2, (ny1, nx1))
            w = np.einsum("ijn,mn->mij", rom.w_nodes, r.q) * rom.h
            ch = rec.child(c["name"])
            ch.log_panel_topology(x, y, w0, rom.a, rom.b, rom.h)
            ch.log_deflection_frames(r.t, w, every=max(1, len(r.t) // 500))
            ch.log_static_shape(np.einsum("ijn,n->ij", rom.w_nodes, r.q_static) * rom.h)
            ch.log_time_series(r.t, {"w_075": r.w_075})
            ch.close()
            motions.append({k: c[k] for k in ("dT", "lam", "name", "regime", "perturbation")}
                           | {"regime_simulate": r.regime})
        rec.send_default_blueprint(kind="time_map")
    s = rec.close()
    return {"path": s.path, "size_bytes": s.size_bytes, "entity_paths": len(s.entity_paths),
            "points": summary["points"], "motions": motions}


def plot_time_map(path, out: dict, smap):
    """PNG: the eigen map (intervals, folds; :func:`smahc.stability_plot.draw_stability_map`)
    with the time-domain regimes as markers over it (open markers: in the band) and, with
    ``--large-perturbation``, the bistable points ringed in magenta."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from smahc.plots import save_figure
    from smahc.stability_plot import draw_stability_map

    fig, ax = plt.subplots(figsize=(7.4, 4.8))
    draw_stability_map(ax, smap.dT, smap.to_dict()["intervals"], smap.lam_max,
                       lambda_cr=smap.lambda_cr("damped"), criterion="damped",
                       missing=[s is None for s in smap.scans])
    regions = ax.get_legend()  # moved outside the axes (it hid points at the right edge)
    if regions is not None:
        regions.remove()
        regions = ax.legend(handles=regions.legend_handles,
                            labels=[t.get_text() for t in regions.get_texts()], fontsize=7,
                            loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.8)
    dT = np.array(out["dT"])
    lam = np.array(out["lam"])
    reg = np.array(out["regime"], dtype=object)
    band = np.array(out["in_band"], dtype=bool)
    handles = []  # the regimes' legend: these markers only (the regions have their own)
    for name, (mk, col) in _STYLE.items():
        for inb in (False, True):
            sel = (reg == name) & (band == inb)
            if not sel.any():
                continue
            ii, jj = np.nonzero(sel)
            style = ({"c": col} if mk == "x" else
                     {"facecolors": "none" if inb else col, "edgecolors": col if inb else "k"})
            h = ax.scatter(dT[ii], lam[jj], marker=mk, s=70 if mk == "*" else 30, zorder=5,
                           linewidths=0.7, **style, label=f"time: {name}" if not inb else None)
            if not inb:
                handles.append(h)
    if "bistable" in out and np.any(out["bistable"]):
        ii, jj = np.nonzero(np.array(out["bistable"], dtype=bool))
        handles.append(ax.scatter(
            dT[ii], lam[jj], marker="o", s=90, facecolors="none", edgecolors="magenta",
            linewidths=1.3, zorder=6,
            label=f"bistable (from {out['perturbation']:g} and {out['large_perturbation']:g})"))
    ag = out["agreement"]
    frac = ag["fraction_off_band"]
    ax.set_xlabel(r"$\Delta T$ (C)")
    ax.set_ylabel(r"$\lambda$")
    ax.set_title(f"{out['config']}: time domain over the eigen map "
                 f"(off-band agreement {'-' if frac is None else f'{100 * frac:.1f} %'})",
                 fontsize=9)
    if handles:
        ax.legend(handles=handles, fontsize=7, loc="lower left", bbox_to_anchor=(1.01, 0.0),
                  framealpha=0.8)
    if regions is not None:
        ax.add_artist(regions)
    p = save_figure(fig, path)
    plt.close(fig)
    return p


def plot_amplitude_map(path, out: dict, smap):
    """PNG: the limit-cycle amplitude ``max |w|/h`` over ``(dT, lambda)``
    (:func:`smahc.stability_plot.draw_amplitude_map`) with the eigen map's first
    instability (damped) as a line; with ``--large-perturbation`` the amplitude from the
    small and from the large perturbation side by side, the bistable points ringed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from smahc.plots import save_figure
    from smahc.stability_plot import draw_amplitude_map

    runs = [("perturbation", out["perturbation"], out["regime"], out["lco_amplitude"])]
    if "regime_large" in out:
        runs.append(("large perturbation", out["large_perturbation"], out["regime_large"],
                     out["lco_amplitude_large"]))
    fig, axes = plt.subplots(1, len(runs), figsize=(6.2 * len(runs), 4.6), squeeze=False,
                             sharey=True)
    top = max(float(smap.lam_max), max(out["lam"]))
    amp_max = max([v for _, _, _, a in runs for r in a for v in r if v is not None] or [1.0])
    for ax, (what, size, reg, amp) in zip(axes[0], runs, strict=True):
        draw_amplitude_map(ax, out["dT"], out["lam"], amp, reg, lam_max=top,
                           lambda_cr=smap.lambda_cr("damped"), vmax=amp_max,
                           bistable=out.get("bistable"))
        ax.set_title(f"{out['config']}: limit-cycle amplitude, {what} {size:g}", fontsize=9)
    p = save_figure(fig, path)
    plt.close(fig)
    return p


def _human(r: dict) -> str:
    ag = r["agreement"]
    frac = ag["fraction_off_band"]
    cert = "passed" if r["certificate_passed"] else "FAILED"
    pct = "-" if frac is None else f"{100 * frac:.1f} %"
    fam = "; ".join(f"{m['dT_lo']:g}-{m['dT_hi']:g} C: N = {m['N']}"
                    + ("" if m["certificate_passed"] else " (FAILED)") for m in r["family"])
    lines = [f"{r['config']}: {len(r['dT'])} x {len(r['lam'])} points, t_end {r['t_end']:g} s, "
             f"ROM family of {len(r['family'])} (certificate {cert}): {fam}",
             f"agreement off the band (|Re Omega| t_end < {ag['band_efolds']:g}): "
             f"{ag['off_band_agree']}/{ag['off_band_points']} ({pct}), "
             f"{ag['band_points']} in the band"]
    unc = ag.get("uncertified") or {}
    if unc.get("points"):
        lines.append(f"not certified (dT = {unc['dT']} C, counted apart): "
                     f"{unc['off_band_agree']}/{unc['off_band_points']} off the band agree")
    abbrev = {"stable": ".", "flutter": "F", "chaotic": "C", "snap": "S", "diverged": "X"}
    lines.append("regimes (rows dT, columns lambda; lower case: disagrees with the eigen map):")
    for i, d in enumerate(r["dT"]):
        row = []
        for j in range(len(r["lam"])):
            c = abbrev[r["regime"][i][j]]
            bad = any(x["dT"] == d and x["lam"] == r["lam"][j]
                      for x in ag["disagreements"] + unc.get("disagreements", []))
            row.append(c.lower() if bad and c != "." else ("o" if bad else c))
        lines.append(f"{d:7.1f}  {''.join(row)}")
    for x in ag["disagreements"] + unc.get("disagreements", []):
        dist = "-" if x["distance"] is None else f"{x['distance']:.1f}"
        lines.append(f"  dT {x['dT']:g}, lambda {x['lam']:g}: time {x['regime']}, eigen "
                     f"{x['eigen']} (distance to an interval end {dist})")
    if "bistable" in r:
        pts = [(d, lam, r["regime"][i][j], r["regime_large"][i][j])
               for i, d in enumerate(r["dT"]) for j, lam in enumerate(r["lam"])
               if r["bistable"][i][j]]
        lines.append(f"bistable (perturbation {r['perturbation']:g} vs "
                     f"{r['large_perturbation']:g}): {len(pts)} points")
        lines += [f"  dT {d:g}, lambda {lam:g}: {a} / {b}" for d, lam, a, b in pts]
    for key in ("plot", "plot_amplitude", "csv"):
        if key in r:
            lines.append(f"{key.replace('_', ' ')}: {r[key]}")
    if "rrd" in r:
        mo = r["rrd"]["motions"]
        lines.append(f"rrd: {r['rrd']['path']} (the map and {len(mo)} motion(s): "
                     + ", ".join(m["name"].split("/", 1)[1] for m in mo) + ")")
    return "\n".join(lines)


def register(subparsers) -> None:
    from smahc_env.viz import rrd_file_arg

    p = add_command(subparsers, "time-map", func=_time_map, human=_human, kernels=True,
                    help="time-domain regimes of the ROM over (dT, lambda) against the eigen map")
    add_config_argument(p)
    p.add_argument("--dT", type=temperature_spec_arg("--dT"), required=True,
                   help="temperature rises: '0:200:10', '0,40' or '20'")
    p.add_argument("--lam", type=_lam_spec, required=True,
                   help="dynamic pressures: '0:1200:30' or '300,600'")
    p.add_argument("--t-end", dest="t_end", type=positive_float, default=0.5,
                   help="simulated time per point (s), default 0.5")
    p.add_argument("--dt", type=positive_float, default=1e-4, help="time step (s), default 1e-4")
    p.add_argument("--modes", type=int_at_least(1, 48), default=DEFAULT_MODES,
                   help=f"in-vacuo modes of the ROM basis (default {DEFAULT_MODES}; the "
                   "certificate may add more)")
    p.add_argument("--perturbation", type=positive_float, default=1e-2,
                   help="initial perturbation about the aerostatic state (~w/h), default 0.01")
    p.add_argument("--large-perturbation", dest="large_perturbation", type=positive_float,
                   default=None, help="also run every point from this perturbation (e.g. "
                   "0.5): where the regimes differ the panel is bistable (JSON 'bistable')")
    p.add_argument("--record-every", dest="record_every", type=int_at_least(1), default=1,
                   help="time steps between the states the analysis sees (default 1: every "
                   "step, as simulate; more is faster, but the classifier needs ~10 samples "
                   "a half period)")
    p.add_argument("--engine", choices=("serial", "lanes"), default="serial",
                   help="serial: each point's record in one call of the serial kernel, "
                   "points shared among threads (default, faster when recording every "
                   "step); lanes: one lane-kernel batch per dT")
    p.add_argument("--max-steps", dest="max_steps", type=int_at_least(1), default=None,
                   help="limit on the total time steps (default 2 000 000)")
    p.add_argument("--jobs", type=int_at_least(1), default=1,
                   help="worker processes of the eigen map (default 1)")
    p.add_argument("--plot", default=None, help="PNG of the eigen map with the regimes over it")
    p.add_argument("--plot-amplitude", dest="plot_amplitude", default=None,
                   help="PNG of the limit-cycle amplitude max |w|/h over (dT, lambda) above "
                   "the boundary (with --large-perturbation: both runs side by side)")
    p.add_argument("--csv", default=None, help="write one row per point as CSV")
    p.add_argument("--rrd", type=rrd_file_arg, default=None,
                   help="rerun recording: the map (eigen regions, regimes as points) and the "
                   "panel's motion at one point per regime found (and at --rrd-point)")
    p.add_argument("--rrd-point", dest="rrd_point", type=_point_arg, action="append",
                   default=[], metavar="DT,LAM",
                   help="also record the motion at this grid point (repeatable; the "
                   "nearest grid point)")
