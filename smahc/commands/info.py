"""Information commands: ``smahc presets``, ``smahc show``, ``smahc laminate``.

``smahc presets [--json]``
    The presets with their one-line descriptions.
``smahc show CONFIG [--json]``
    The resolved configuration (TOML text, or a JSON object with ``config``, ``derived``
    and ``config_hash``).
``smahc laminate CONFIG (--dT X | --T X) [--json]``
    ``A, B, D, N_T, M_T, N_r, M_r, D110, rho_h, omega_0, regime`` at ``T = T_ref + dT``.
"""

from __future__ import annotations

import argparse

import numpy as np

from smahc.commands import add_command, add_config_argument, config_from_args, finite_float

__all__ = ["register"]


# --------------------------------------------------------------------------------------
# presets
# --------------------------------------------------------------------------------------
def _presets(args: argparse.Namespace) -> dict:
    from solver.presets import list_presets

    return {"presets": [{"name": n, "description": d} for n, d in list_presets()]}


def _presets_human(result: dict) -> str:
    rows = result["presets"]
    w = max(len(r["name"]) for r in rows)
    return "\n".join(f"{r['name']:<{w}}  {r['description']}" for r in rows)


# --------------------------------------------------------------------------------------
# show
# --------------------------------------------------------------------------------------
def _show(args: argparse.Namespace) -> dict:
    from solver.laminate import d110, laminate_state, reference_frequency

    cfg = config_from_args(args)
    st = laminate_state(cfg, cfg.T_ref)
    derived = {
        "H": cfg.panel.H,
        "H_over_h": cfg.panel.H_over_h,
        "Rx_over_a": cfg.panel.Rx_over_a,
        "n_plies": cfg.laminate.n_plies,
        "D110": d110(cfg),
        "rho_h": st.rho_h,
        "omega_0": reference_frequency(cfg),
        "C_a": cfg.aero.C_a,
    }
    return {"config": cfg.to_dict(), "derived": derived, "config_hash": cfg.config_hash()}


_DERIVED_UNITS = {"H": "m", "D110": "N m", "rho_h": "kg/m^2", "omega_0": "rad/s"}


def _show_human(result: dict) -> str:
    from solver.io import dumps_toml

    lines = [dumps_toml(result["config"]).rstrip("\n"), "", "# derived"]
    for k, v in result["derived"].items():
        if v is None:
            continue
        unit = f" {_DERIVED_UNITS[k]}" if k in _DERIVED_UNITS else ""
        val = f"{v:.6g}" if isinstance(v, float) else str(v)
        lines.append(f"# {k} = {val}{unit}")
    lines.append(f"# config_hash = {result['config_hash']}")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# laminate
# --------------------------------------------------------------------------------------
def _laminate(args: argparse.Namespace) -> dict:
    from solver.laminate import laminate_state, reference_frequency

    cfg = config_from_args(args)
    T = cfg.T_ref + args.dT if args.T is None else args.T
    st = laminate_state(cfg, T)
    return {
        "config": cfg.name,
        "config_hash": cfg.config_hash(),
        "T": st.T,
        "dT": st.dT,
        "T_ref": cfg.T_ref,
        "regime": st.regime,
        "A": st.A,
        "B": st.B,
        "D": st.D,
        "N_T": st.N_T,
        "M_T": st.M_T,
        "N_r": st.N_r,
        "M_r": st.M_r,
        "D110": st.D110,
        "rho_h": st.rho_h,
        "h": st.h,
        "omega_0": reference_frequency(cfg),
        "units": {
            "T": "degC", "A": "N/m", "B": "N", "D": "N m", "N_T": "N/m", "M_T": "N",
            "N_r": "N/m", "M_r": "N", "D110": "N m", "rho_h": "kg/m^2", "h": "m",
            "omega_0": "rad/s",
        },
    }  # fmt: skip


def _mat(name: str, M, unit: str) -> list[str]:
    M = np.asarray(M, dtype=float)
    rows = ["  " + "  ".join(f"{x:13.5e}" for x in r) for r in np.atleast_2d(M)]
    return [f"{name} ({unit}):", *rows]


def _laminate_human(r: dict) -> str:
    u = r["units"]
    out = [
        f"panel {r['config']}: T = {r['T']:g} C (dT = {r['dT']:g} C, T_ref = {r['T_ref']:g} C), "
        f"regime {r['regime']}",
    ]
    for k in ("A", "B", "D"):
        out += _mat(k, r[k], u[k])
    out.append("vectors (x, y, xy):")
    for k in ("N_T", "M_T", "N_r", "M_r"):
        vals = "  ".join(f"{x:13.5e}" for x in np.asarray(r[k], dtype=float))
        out.append(f"  {k:<4} {vals}  {u[k]}")
    out.append(
        f"D110 = {r['D110']:.6g} N m, rho_h = {r['rho_h']:.6g} kg/m^2, h = {r['h']:.6g} m, "
        f"omega_0 = {r['omega_0']:.6g} rad/s"
    )
    return "\n".join(out)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``presets``, ``show`` and ``laminate``."""
    add_command(
        subparsers, "presets", func=_presets, human=_presets_human,
        help="list the built-in panel presets",
    )  # fmt: skip
    p = add_command(
        subparsers, "show", func=_show, human=_show_human,
        help="print the resolved configuration of a preset or TOML file",
    )  # fmt: skip
    add_config_argument(p)
    p = add_command(
        subparsers, "laminate", func=_laminate, human=_laminate_human,
        help="laminate stiffness and thermal / SMA recovery resultants at a temperature",
    )  # fmt: skip
    add_config_argument(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--dT", type=finite_float, help="temperature rise above T_ref (degC)")
    g.add_argument("--T", type=finite_float, help="absolute temperature (degC)")
