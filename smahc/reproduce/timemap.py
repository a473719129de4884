r"""The time-domain maps of the Figs. 10-11 series (issue 31) in the reproduction.

Contract
--------
:func:`time_map_job` is one job of the ``timemap`` stage: one series of Figs. 10-11 on one
mesh (:class:`~smahc.reproduce.settings.MapMesh`), the certified ROM family over its
temperatures (:func:`solver.rom.temperature_family.rom_family`, disk-cached), the time map
(:func:`solver.rom.time_map.time_map`), the eigen map at the same points
(:func:`solver.flutter.stability_map`, damped criterion, with the FE's verdict past a fold
where its scan has no state: :func:`solver.rom.time_map.fe_check_beyond_fold`, as the
command does) and their agreement off the band
(:func:`solver.rom.time_map.agreement`), as JSON-able data. :func:`timemap_rows` gives the
report's agreement rows (series, mesh, points off the band, agreeing, fraction, whether
the 98 % of the issue is met); :func:`timemap_markdown` the report's section.

Why here: ``smahc time-map`` (the command) runs the same computation on one configuration;
the reproduction runs it on every series and mesh of Figs. 10-11 and reports the agreement
per series, beside the stability maps of the same figures.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

#: the issue's target: agreement off the band on every preset series of Figs. 10-11
TARGET_FRACTION = 0.98


def timemap_key(series: str, mesh: str) -> str:
    """Name of a time-map job in the run's data: ``timemap_<series>_<mesh>``."""
    return f"timemap_{series}_{mesh}"


def time_map_job(spec: Mapping, overrides: Sequence, dTs: Sequence[float],
                 lams: Sequence[float], *, t_end: float, n_modes: int, label: str,
                 series: str, mesh: str, title: str, eigen_modes: int = 6,
                 tol: float = 0.1) -> dict:
    """The time map of one series on one mesh and its agreement with the eigen map.

    Parameters
    ----------
    spec : Mapping
        Panel spec (:func:`solver.series.make_config`).
    overrides : sequence of (str, object)
        Mesh overrides (:attr:`MapMesh.overrides`).
    dTs, lams : sequence of float
        The grid: temperature rises (C) and ``lambda``.
    t_end : float
        Record length (s) of each point (the band is ``|Re Omega| t_end < 1``).
    n_modes : int
        In-vacuo modes of the ROM basis (the certificate may add more).
    label, series, mesh, title : str
        Names carried into the output.
    eigen_modes, tol : int, float
        Lowest eigenvalues and ``lambda`` tolerance of the eigen map's scan.

    Returns
    -------
    dict
        ``series``, ``mesh``, ``label``, ``title``, ``dT``, ``lam``, ``regime``,
        ``eigen``, ``in_band``, ``agreement`` (:meth:`Agreement.to_dict`), ``n_modes``
        (the largest ``N`` of the ROM family's ``members``), ``certificate_passed`` (every
        member's), ``t_end``, ``intervals``,
        ``lambda_cr_damped``, ``lam_max``, ``seconds``.
    """
    from smahc.reproduce.maps import _config
    from solver.flutter import stability_map
    from solver.model import build_model
    from solver.rom.temperature_family import rom_family
    from solver.rom.time_map import agreement, eigen_at, fe_check_beyond_fold, time_map

    t0 = time.perf_counter()
    cfg = _config(spec, overrides)
    rom = rom_family(cfg, dTs, n_modes)  # what `smahc time-map` builds
    tm = time_map(rom, dTs, lams, t_end=t_end)
    model = build_model(cfg)
    lam_max = max(1.0, 1.02 * float(max(lams)))
    smap = stability_map(model, tm.dT, lam_max=lam_max, n_modes=eigen_modes, tol=tol)
    eig = eigen_at(smap, tm.lam, mu_over_M=float(cfg.aero.C_a), omega0=float(model.omega0))
    eig, _ = fe_check_beyond_fold(eig, rom, model, tm.dT, tm.lam, tm=tm)
    ag = agreement(tm, eig)
    d = smap.to_dict()
    return {"series": series, "mesh": mesh, "label": label, "title": title,
            "dT": [float(x) for x in tm.dT], "lam": [float(x) for x in tm.lam],
            "regime": [list(r) for r in tm.regime], "eigen": [list(r) for r in eig.label],
            "in_band": ag.in_band.tolist(), "agreement": ag.to_dict(),
            "n_modes": max(int(m.N) for m in rom.members),
            "members": len(rom.members), "certificate_passed": bool(rom.passed),
            "t_end": float(t_end), "intervals": d["intervals"],
            "lambda_cr_damped": d["lambda_cr_damped"], "lam_max": float(lam_max),
            "seconds": time.perf_counter() - t0}


def timemap_rows(data: Mapping[str, Any]) -> list[dict]:
    """One agreement row per time map in ``data`` (keys ``timemap_*``), series then mesh.

    Returns
    -------
    list of dict
        ``label``, ``mesh``, ``title``, ``points``, ``band_points``, ``off_band_points``,
        ``off_band_agree``, ``fraction`` (None with no point off the band), ``meets``
        (``fraction >= TARGET_FRACTION``), ``n_modes``, ``certificate_passed``,
        ``disagreements``, ``seconds``.
    """
    order = {"preset": 0, "converged": 1}
    keys = sorted((k for k in data if k.startswith("timemap_") and "agreement" in data[k]),
                  key=lambda k: (data[k]["series"], order.get(data[k]["mesh"], 2)))
    rows = []
    for k in keys:
        m = data[k]
        ag = m["agreement"]
        n_off, n_ok = int(ag["off_band_points"]), int(ag["off_band_agree"])
        frac = n_ok / n_off if n_off else None
        rows.append({"label": m["label"], "mesh": m["mesh"], "title": m["title"],
                     "points": int(ag["points"]), "band_points": int(ag["band_points"]),
                     "off_band_points": n_off, "off_band_agree": n_ok, "fraction": frac,
                     "meets": frac is not None and frac >= TARGET_FRACTION,
                     "n_modes": m["n_modes"], "certificate_passed": m["certificate_passed"],
                     "disagreements": list(ag["disagreements"]),
                     "seconds": m.get("seconds")})
    return rows


def timemap_markdown(data: Mapping[str, Any], settings=None) -> list[str]:
    """The report's section: the agreement per series and mesh, each disagreement."""
    rows = timemap_rows(data)
    if not rows:
        return []
    n_meet = sum(r["meets"] for r in rows)
    grid = ""
    if settings is not None:
        grid = (f" Grid: lambda {settings.timemap_lam[0]:g}..{settings.timemap_lam[-1]:g} "
                f"({len(settings.timemap_lam)} values), t_end {settings.timemap_t_end:g} s, "
                f"{settings.timemap_modes} in-vacuo modes; temperatures per mesh: "
                + "; ".join(f"{m.title}: {len(m.dT_plate)} (composite plate), {len(m.dT)} "
                            "(the others)" for m in settings.timemap_meshes) + ".")
    out = ["", "## Time-domain maps of the Figs. 10-11 series (issue 31)", "",
           "`solver.rom.time_map`: at every (dT, lambda) the certified ROM integrated from "
           "its aerostatic state plus 0.01 (about w/h) and classified, against the eigen map "
           "(damped criterion) at the same points, off the band `|Re Omega| t_end < 1` "
           f"where the record cannot resolve the growth. Target: {100 * TARGET_FRACTION:g} % "
           f"agreement off the band on every series; {n_meet} of {len(rows)} maps meet it."
           + grid, "",
           "| series | mesh | ROM N, certificate | points | in the band | off the band | "
           "agree | fraction | >= 98 % |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        frac = "-" if r["fraction"] is None else f"{100 * r['fraction']:.1f} %"
        out.append(f"| {r['label']} | {r['mesh']} | {r['n_modes']}, "
                   f"{'passed' if r['certificate_passed'] else '**failed**'} | {r['points']} | "
                   f"{r['band_points']} | {r['off_band_points']} | {r['off_band_agree']} | "
                   f"{frac} | {'yes' if r['meets'] else '**no**'} |")
    dis = [(r, x) for r in rows for x in r["disagreements"]]
    if dis:
        out += ["", "Disagreements off the band (docs/validation.md explains the causes "
                "found: ROM truncation where the certificate fails, the eigen scan's gap past "
                "a fold):", ""]
        for r, x in dis:
            dist = "-" if x.get("distance") is None else f"{x['distance']:.1f}"
            sig = "-" if x.get("sigma") is None else f"{x['sigma']:.3g} /s"
            out.append(f"- {r['label']} ({r['mesh']}), dT {x['dT']:g}, lambda {x['lam']:g}: "
                       f"time {x['regime']}, eigen {x['eigen']}"
                       + (f" (remote branch {x['remote']})" if x.get("remote") else "")
                       + f", sigma {sig}, distance to an interval end {dist}")
    return out
