"""Convergence of the cubic ROM's static deflection in the number of basis vectors N.

For each case (preset, dT) the FE static state (solver.static.static_path from dT = 0 in
5 C steps, postbuckled seed for the flat plate) is compared with the ROM's
(solver.rom.static.rom_static_state_at, the same continuation) for N = 4, 8, 12, 16
in-vacuo modes ("modes"), and for the same modes plus static-deflection shapes
("modes+static": FE static W_b at ``--static-dT`` temperatures that are *not* the test
temperatures, so the test states are not in the basis). The table gives ``w_max/h``
(signed largest nodal ``|w|/h``) and the relative error against FE; the summary names
the smallest N whose errors stay within 1 % for every case of a preset.

Cases (the issue's): paper-plate (postbuckled) at dT = 40, 60 C; paper-shell-1 at
dT = 20, 60 C. Mesh: the presets' 8 x 8 bilinear-membrane mesh (``--nx`` to change).
ROM coefficients on the default dT grid (``--grid path`` uses 0..60 C every 5 C instead:
the static path's own temperatures, no interpolation).

``--interp`` also prints the interpolation error of r(q) in dT on the default grid
(solver.rom.reduce.interpolation_error) for the given presets at N = 12.

Flutter columns: ``lambda_cr`` (FE and ROM) are left as ``None`` until the lead's
solver.flutter is in place: see ``flutter_columns`` below (clearly marked).

Run: ``python scripts/rom_convergence.py [--N 4 8 12 16] [--json] [--interp]``.
OpenBLAS is limited to one thread unless ``OPENBLAS_NUM_THREADS`` is set: the products
here are small and threads only contend on a shared 2-core machine (10x slower measured).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import time

import numpy as np

CASES = {"paper-plate": (40.0, 60.0), "paper-shell-1": (20.0, 60.0)}
TOL = 0.01


def flutter_columns(model, rom, dT):
    """PLACEHOLDER: flutter lambda_cr of the FE model and of the ROM at ``dT``.

    # --- FLUTTER COLUMNS (to be filled from solver.flutter, the lead's module) ---
    # FE:  solver.flutter.flutter_boundary(model, dT, criterion="coalescence").lambda_cr
    # ROM: the same criterion on the ROM's linearisation at its static state,
    #      K1 + 2 K2(q_s) + 3 K3(q_s, q_s) + lam Aq against Mq (solver.rom.static).
    Returns ``{"lambda_cr_fe": None, "lambda_cr_rom": None}`` until then.
    """
    return {"lambda_cr_fe": None, "lambda_cr_rom": None}


def fe_states(model, dTs):
    from solver.static import static_path

    top = max(dTs)
    values = np.linspace(0.0, top, int(round(top / 5.0)) + 1)
    path = static_path(model, values, "dT")
    out = {}
    for d in dTs:
        st = path.states[int(np.argmin(np.abs(values - d)))]
        out[d] = st.wmax_over_h if st.converged else float("nan")
    return out, list(path.log)


def run(presets, Ns, nx, static_dT, grid_kind):
    from solver.model import build_model
    from solver.rom.reduce import reduce_model
    from solver.rom.static import rom_static_state_at

    rows, summary = [], {}
    for preset in presets:
        dTs = CASES[preset]
        model = build_model(preset, nx=nx, ny=nx) if nx else build_model(preset)
        t0 = time.perf_counter()
        fe, fe_log = fe_states(model, dTs)
        t_fe = time.perf_counter() - t0
        grid = None if grid_kind == "default" else np.arange(0.0, max(dTs) + 0.1, 5.0)
        variants = {"modes": ()}
        if static_dT:
            variants["modes+static"] = tuple((float(d), 0.0) for d in static_dT)
        for vname, shapes in variants.items():
            for N in Ns:
                t0 = time.perf_counter()
                rom = reduce_model(model, n_modes=N, dT_grid=grid, static_shapes=shapes,
                                   cache=False)
                t_build = time.perf_counter() - t0
                for d in dTs:
                    st, log = rom_static_state_at(rom, d)
                    w = st.wmax_over_h if st.converged else float("nan")
                    row = {"preset": preset, "dT": d, "basis": vname, "n_modes": N,
                           "N": rom.N, "wmax_over_h_fe": fe[d], "wmax_over_h_rom": w,
                           "rel_error": w / fe[d] - 1.0, "rom_converged": st.converged,
                           "build_s": t_build, "fe_s": t_fe}
                    row.update(flutter_columns(model, rom, d))
                    rows.append(row)
        for vname in variants:
            ok = {N: all(abs(r["rel_error"]) <= TOL for r in rows
                         if r["preset"] == preset and r["basis"] == vname
                         and r["n_modes"] == N) for N in Ns}
            first = next((N for N in Ns if all(ok[M] for M in Ns if M >= N)), None)
            summary[f"{preset}/{vname}"] = {"within_1pct": ok, "smallest_N_staying_within": first}
        summary[f"{preset}/fe_log"] = fe_log
    return rows, summary


def interp_table(presets, nx, N=12):
    from solver.model import build_model
    from solver.rom.reduce import interpolation_error, reduce_model

    out = {}
    for preset in presets:
        model = build_model(preset, nx=nx, ny=nx) if nx else build_model(preset)
        rom = reduce_model(model, n_modes=N, cache=False)
        ie = interpolation_error(rom, model)
        d, per = ie["dT"], ie["per_point"]
        away = (d < 0) | (d > 30)
        out[preset] = {"N": N, "max_rel_error": ie["max_rel_error"], "at_dT": ie["at_dT"],
                       "max_rel_error_outside_0_30C": float(per[away].max())}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--presets", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--N", nargs="+", type=int, default=[4, 8, 12, 16])
    ap.add_argument("--nx", type=int, default=None, help="elements per side (default: preset)")
    ap.add_argument("--static-dT", nargs="*", type=float, default=[30.0, 90.0],
                    help="temperatures of the static shapes of the modes+static variant")
    ap.add_argument("--grid", choices=["default", "path"], default="default")
    ap.add_argument("--interp", action="store_true", help="also the interpolation-error table")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    rows, summary = run(args.presets, sorted(args.N), args.nx, args.static_dT, args.grid)
    result = {"rows": rows, "summary": summary, "tolerance": TOL}
    if args.interp:
        result["interpolation_error"] = interp_table(args.presets + ["paper-smahc-plate",
                                                                     "paper-smahc-shell-1"],
                                                     args.nx)
    if args.json:
        from solver.io import dumps_json

        print(dumps_json(result, indent=1))
        return 0
    print(f"{'preset':14s} {'dT':>5s} {'basis':13s} {'N':>3s} {'FE wmax/h':>10s} "
          f"{'ROM wmax/h':>10s} {'error':>9s}  lambda_cr FE/ROM")
    for r in rows:
        lam = "(solver.flutter: TODO)"
        print(f"{r['preset']:14s} {r['dT']:5.0f} {r['basis']:13s} {r['N']:3d} "
              f"{r['wmax_over_h_fe']:10.5f} {r['wmax_over_h_rom']:10.5f} "
              f"{100 * r['rel_error']:+8.3f}%  {lam}")
    print()
    for k, v in summary.items():
        if k.endswith("fe_log"):
            continue
        print(f"{k:28s} within 1 %: {v['within_1pct']}  -> smallest N (staying within): "
              f"{v['smallest_N_staying_within']}")
    if args.interp:
        print("\ninterpolation error of r(q) on the default dT grid (|q_i| <= 1):")
        for p, v in result["interpolation_error"].items():
            print(f"  {p:22s} N={v['N']}: max {v['max_rel_error']:.2e} at dT = {v['at_dT']:g} C; "
                  f"outside 0..30 C {v['max_rel_error_outside_0_30C']:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
