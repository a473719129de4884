"""Time-domain validation of the stability map: ``smahc time-map``.

``smahc time-map CONFIG --dT SPEC --lam SPEC [--t-end S] [--dt S] [--modes N]
[--perturbation A] [--large-perturbation A] [--record-every K] [--engine serial|lanes]
[--max-steps N] [--jobs N]
[--plot F.png] [--csv F] [--json]``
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
    with the regimes as markers over it; ``--csv`` writes one row per point.
"""

from __future__ import annotations

import argparse

import numpy as np

from smahc_env.commands import (
    add_command,
    add_config_argument,
    config_from_args,
    int_at_least,
    parse_temperature_spec,
    positive_float,
    temperature_spec_arg,
)

__all__ = ["register", "run_time_map"]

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
    return out


def plot_time_map(path, out: dict, smap):
    """PNG: the eigen map (intervals, folds; :func:`smahc_env.stability_plot.draw_stability_map`)
    with the time-domain regimes as markers over it (open markers: in the band)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from smahc_env.plots import save_figure
    from smahc_env.stability_plot import draw_stability_map

    fig, ax = plt.subplots(figsize=(7.4, 4.8))
    draw_stability_map(ax, smap.dT, smap.to_dict()["intervals"], smap.lam_max,
                       lambda_cr=smap.lambda_cr("damped"), criterion="damped",
                       missing=[s is None for s in smap.scans])
    dT = np.array(out["dT"])
    lam = np.array(out["lam"])
    reg = np.array(out["regime"], dtype=object)
    band = np.array(out["in_band"], dtype=bool)
    for name, (mk, col) in _STYLE.items():
        for inb in (False, True):
            sel = (reg == name) & (band == inb)
            if not sel.any():
                continue
            ii, jj = np.nonzero(sel)
            style = ({"c": col} if mk == "x" else
                     {"facecolors": "none" if inb else col, "edgecolors": col if inb else "k"})
            ax.scatter(dT[ii], lam[jj], marker=mk, s=22, zorder=5, linewidths=0.6, **style,
                       label=f"time: {name}" if not inb else None)
    ag = out["agreement"]
    frac = ag["fraction_off_band"]
    ax.set_xlabel(r"$\Delta T$ (C)")
    ax.set_ylabel(r"$\lambda$")
    ax.set_title(f"{out['config']}: time domain over the eigen map "
                 f"(off-band agreement {'-' if frac is None else f'{100 * frac:.1f} %'})",
                 fontsize=9)
    ax.legend(fontsize=7, loc="upper left", framealpha=0.8)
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
    return "\n".join(lines)


def register(subparsers) -> None:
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
    p.add_argument("--csv", default=None, help="write one row per point as CSV")
