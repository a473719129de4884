"""The flutter boundary over the SMA state, ``lambda_cr(T, sigma_r)`` (issue 34):
``docs/img/sma-lambda-map.png`` and the numbers behind it (``--json``).

:func:`smahc_env.flutter_table.recovery_flutter_table` of ``paper-smahc-plate`` (8 x 8,
damped criterion as the environment uses, ``tol`` 0.5, the lowest 6 eigenvalues) on
``dT = 0:60:5`` and ``sigma_r = 0:300:25 MPa``; the columns are cached like the
environment's tables. Drawn: contours of ``lambda_cr`` in the ``(T, sigma_r)`` plane with
the states the fibres pass through, the heating branch (the table) and cooling from 120 C
(:mod:`solver.sma`). At a fixed ``lambda`` the panel is stable below the contour of that
value; the two branches cross different contours at the same ``T``.

Run: ``python scripts/figure_sma_lambda_map.py [--config paper-smahc-plate] [--out PNG]
[--json FILE]`` (about 1-3 min on the shared 2-core machine with a cold cache).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="paper-smahc-plate")
    ap.add_argument("--out", default=str(ROOT / "docs" / "img" / "sma-lambda-map.png"))
    ap.add_argument("--json", default=None, help="write the grid and the branches as JSON")
    args = ap.parse_args(argv)

    from smahc.plots import _plt, save_figure
    from smahc_env.flutter_table import recovery_flutter_table
    from solver.config import load_config
    from solver.materials import recovery_stress
    from solver.sma import recovery_model, recovery_path

    cfg = load_config(args.config)
    dT = np.arange(0.0, 60.0 + 1e-9, 5.0)
    sig = np.arange(0.0, 300e6 + 1.0, 25e6)
    t0 = time.perf_counter()
    tab = recovery_flutter_table(cfg, sig, dT, criterion="damped", tol=0.5)
    wall = time.perf_counter() - t0
    T = cfg.T_ref + dT
    m = recovery_model(cfg.sma.recovery, cfg.sma.modulus, cfg.sma.prestrain)
    Th = np.linspace(T[0], T[-1], 200)
    heat = recovery_stress(Th, cfg.sma.prestrain, cfg.sma.recovery)
    up = recovery_path(m, np.arange(T[0], 120.0 + 1e-9, 1.0))
    down = recovery_path(m, np.arange(120.0, T[0] - 1e-9, -1.0), state=up.final)
    keep = down.T <= T[-1]
    lam_h = tab.at(Th - cfg.T_ref, heat)
    lam_c = tab.at(down.T[keep] - cfg.T_ref, down.sigma_r[keep])

    plt = _plt()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.4))
    fig.subplots_adjust(wspace=0.45)
    L = tab.lambda_cr
    ax.set_facecolor("0.85")  # NaN cells: no flutter boundary (fold, postbuckled)
    cs = ax.contourf(T, sig / 1e6, L, levels=14, cmap="viridis")
    ax.contour(T, sig / 1e6, L, levels=cs.levels, colors="k", linewidths=0.3)
    fig.colorbar(cs, ax=ax, label=r"$\lambda_{cr}$ (damped)")
    ax.plot(Th, heat / 1e6, "C3", lw=2, label="heating (table)")
    ax.plot(down.T[keep], down.sigma_r[keep] / 1e6, "C1", lw=2, label="cooling from 120 C")
    ax.set_xlabel("T (C)")
    ax.set_ylabel(r"$\sigma_r$ (MPa)")
    ax.set_title(f"{cfg.name}: " + r"$\lambda_{cr}(T, \sigma_r)$")
    ax.text(T[-1] - 1, 8, "grey: fold / postbuckled,\nno table value", ha="right",
            va="bottom", fontsize=7)
    ax.legend(fontsize=8, loc="upper left")
    bx.plot(Th, lam_h, "C3", label="heating")
    bx.plot(down.T[keep], lam_c, "C1", label="cooling from 120 C")
    bx.set_xlabel("T (C)")
    bx.set_ylabel(r"$\lambda_{cr}$ (damped, interpolated)")
    bx.set_title("the boundary along the two branches")
    bx.grid(alpha=0.3)
    bx.legend(fontsize=8)
    save_figure(fig, args.out)
    print(f"{args.out}  ({wall:.1f} s for the table, {sig.size} x {dT.size} boundaries)")
    if args.json:
        from solver.io import to_jsonable, write_atomic

        write_atomic(args.json, json.dumps(to_jsonable({
            "config": cfg.name, "dT": dT, "sigma_r_MPa": sig / 1e6, "lambda_cr": L,
            "status": [list(t.status) for t in tab.tables], "key": tab.key,
            "wall_s": wall}), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
