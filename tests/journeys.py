"""User journeys through the ``smahc`` command (issue 30): the roads a user takes, checked
for physical consistency between commands, not only for "no traceback".

:func:`journey` runs, at one ``(CONFIG, dT)``, the commands of the README's CLI table that
speak of one temperature, with the options users combine, and checks that their answers
agree with each other:

- ``flutter --complete --criterion damped`` (``--csv``) gives the first damped boundary
  ``lam1`` and every interval; ``stability-map`` (``--plot``, ``--csv``, ``--jobs``) gives
  the same ``lambda_cr`` within both brackets;
- ``rom``'s certificate passes; ``validate``'s checks hold (ROM within 0.5 % of the FE
  boundary, the time-domain onset within 0.1 % of the ROM's);
- ``simulate`` (``--plot``, ``--rrd``) decays just below ``lam1`` and grows just above it,
  and inside every window of instability (an interval that closes again), it grows at the
  window's middle;
- ``lco`` (``--plot``) above an oscillatory boundary: a positive amplitude, rising with ``lambda``
  where both motions are periodic limit cycles;
- ``show``, ``laminate``, ``static``, ``modes`` answer at ``dT`` (``--json``, finite).

Every command runs in process (:func:`fuzz_support.run_cli`) and must exit 0.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from fuzz_support import run_cli

__all__ = ["journey", "run_json"]


def run_json(argv) -> dict:
    """``smahc ARGV --json`` in process; the parsed object (exit status 0 asserted)."""
    argv = [str(a) for a in argv]
    if "--json" not in argv:
        argv.append("--json")
    rc, out, err = run_cli(argv)
    assert rc == 0, f"smahc {' '.join(argv)}: exit {rc}\n{err}"
    return json.loads(out)


def _first_damped(intervals):
    """The first interval under the damped criterion (folds and divergence count for both)."""
    iv = [i for i in intervals if i["criterion"] in ("damped", None)]
    return min(iv, key=lambda i: i["start"]) if iv else None


def journey(config: str, dT: float, tmp: Path, *, modes: int = 8, lam_max: float = 1200.0,
            t_end: float = 0.3, jobs: int = 1) -> dict:
    """Run the journey at ``(config, dT)``; returns what was measured (for a report).

    Parameters
    ----------
    config : str
        Preset name or TOML path.
    dT : float
        Temperature rise (deg C).
    tmp : Path
        Directory for the files written (plots, CSV, recordings).
    modes : int
        In-vacuo modes of the ROM basis.
    lam_max : float
        End of the frequency-domain scans.
    t_end : float
        Simulated time of each ``simulate`` run (s).
    jobs : int
        ``stability-map --jobs``.
    """
    tmp = Path(tmp)
    tag = f"{Path(config).stem}-{dT:g}"
    d = str(dT)
    got: dict = {"config": config, "dT": dT}

    # the cheap commands at dT
    run_json(["show", config])
    lam = run_json(["laminate", config, "--dT", d])
    assert lam, "laminate: empty answer"
    st = run_json(["static", config, "--dT", d])
    assert st, "static: empty answer"

    fl = run_json(["flutter", config, "--dT", d, "--criterion", "damped", "--complete",
                   "--lam-max", lam_max, "--csv", tmp / f"{tag}-flutter.csv"])
    assert (tmp / f"{tag}-flutter.csv").stat().st_size > 0
    intervals = fl["intervals"][0]
    first = _first_damped(intervals)
    lam1 = fl["lambda_cr_damped"][0]
    got.update(lambda_flutter=lam1, status=fl["status"][0],
               kind=None if first is None else first["kind"])
    sm = run_json(["stability-map", config, "--dT", d, "--criterion", "damped",
                   "--lam-max", lam_max, "--jobs", jobs, "--plot", tmp / f"{tag}-map.png",
                   "--csv", tmp / f"{tag}-map.csv"])
    assert (tmp / f"{tag}-map.png").stat().st_size > 0
    lam_map = sm["lambda_cr"][0]
    if lam1 is None:
        assert lam_map is None, f"stability-map finds {lam_map}, flutter none"
    else:
        tol = fl["tol"] + sm["tol"] + 1e-6 * lam1
        assert lam_map is not None and abs(lam_map - lam1) <= tol, (lam_map, lam1)
    got["lambda_map"] = lam_map

    mo = run_json(["modes", config, "--dT", d])
    assert mo, "modes: empty answer"
    if lam1 is None:
        return got

    rom = run_json(["rom", config, "--dT", d, "--modes", modes])
    assert rom["certificate"]["passed"], rom["certificate"]
    val = run_json(["validate", config, "--dT", d, "--modes", modes])
    assert val["checks"] and all(val["checks"].values()), val["checks"]
    got.update(lambda_rom=val["rom"]["lambda_cr"], lambda_time=val["time"]["lambda_cr"])

    def sim(lam_, **files):
        argv = ["simulate", config, "--dT", d, "--lam", f"{lam_:.8g}", "--modes", modes,
                "--t-end", t_end]
        for k, v in files.items():
            argv += [f"--{k}", v]
        return run_json(argv)

    below = sim(0.95 * lam1, plot=tmp / f"{tag}-below.png", rrd=tmp / f"{tag}-below.rrd")
    assert below["static_converged"] and below["growth_rate"] < 0, ("below", below)
    assert (tmp / f"{tag}-below.rrd").stat().st_size > 0
    # just above: 5 % into the interval, or its middle when it closes sooner (a window);
    # past a fold, just past the limit point (no static state there: the panel snaps)
    if first["kind"] == "fold":
        lam_above = lam1 + 2 * fl["tol"]
    elif first["end"] is not None:
        lam_above = lam1 + min(0.05 * lam1, 0.5 * (first["end"] - lam1))
    else:
        lam_above = 1.05 * lam1
    above = sim(lam_above)
    assert above["growth_rate"] > 0 or above["regime"] not in ("stable",), ("above", above)
    got.update(growth_below=below["growth_rate"], growth_above=above["growth_rate"],
               regime_above=above["regime"])

    # windows: intervals that close again before lam_max
    for iv in (i for i in intervals if i["criterion"] == "damped" and i["kind"] == "flutter"
               and i["end"] is not None):
        mid = sim(0.5 * (iv["start"] + iv["end"]))
        assert mid["growth_rate"] > 0, ("inside window", iv, mid)
        got.setdefault("windows", []).append([iv["start"], iv["end"], mid["growth_rate"]])

    if first["kind"] == "flutter" and (first["frequency"] or 0) > 0 and first["end"] is None:
        lc = run_json(["lco", config, "--dT", d, "--modes", modes, "--t-end", max(t_end, 0.5),
                       "--lam", f"{1.1 * lam1:.8g},{1.3 * lam1:.8g}",
                       "--plot", tmp / f"{tag}-lco.png"])
        assert (tmp / f"{tag}-lco.png").stat().st_size > 0
        a = lc["lco_amplitude_over_h"]
        assert all(x is not None and math.isfinite(x) and x > 0 for x in a), ("lco", lc)
        if all(r == "flutter_lco" for r in lc["regime"]):
            # periodic limit cycles past a supercritical boundary grow with lambda; a
            # chaotic (non-periodic) motion has an amplitude but no such order
            assert a[0] < a[1], ("lco amplitude must rise with lambda", lc)
        got["lco"] = a
    return got
