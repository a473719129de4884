"""SMA command: ``smahc sma``.

``smahc sma CONFIG --T-path 21:120:1,120:21:-1 [--prestrain P] [--plot F.png] [--csv F]
[--json]``
    The recovery stress of the panel's restrained Nitinol fibres along a temperature path
    (heating, cooling, partial cycles), from the state model :mod:`solver.sma` calibrated to
    the configuration's recovery table: ``{"T": [...], "sigma_r": [...] (MPa), "xi": [...],
    "E_s": [...] (GPa), "converged", "status", ...}``. The path is a comma-separated list
    of segments, each ``start:stop:step`` (the step's sign must lead from start to stop) or
    a single temperature; a segment's first value is dropped when it repeats the previous
    one. ``--plot`` draws ``sigma_r`` against ``T`` along the path.
"""

from __future__ import annotations

from smahc.commands import (
    add_command,
    add_config_argument,
    config_from_args,
    finite_float,
    parse_temperature_spec,
)
from solver.errors import SmahcInputError

__all__ = ["register", "parse_temperature_path"]


def parse_temperature_path(text: str, field: str = "--T-path") -> tuple[float, ...]:
    """Parse ``"21:120:1,120:21:-1"`` into the temperatures of the path (degC).

    Parameters
    ----------
    text : str
        Comma-separated segments ``start:stop:step`` or single numbers.
    field : str
        Name of the input in error messages.

    Returns
    -------
    tuple of float

    Raises
    ------
    SmahcInputError
        An empty segment, a zero step or a step of the wrong sign (naming the segment),
        non-numbers.
    """
    if not isinstance(text, str) or not text.strip():
        raise SmahcInputError(field, "empty temperature path")
    out: list[float] = []
    for k, seg in enumerate(text.split(",")):
        if not seg.strip():
            raise SmahcInputError(field, f"segment {k + 1} of {text.strip()!r} is empty")
        try:
            vals = parse_temperature_spec(seg, field)
        except SmahcInputError as exc:
            raise SmahcInputError(field, f"segment {k + 1} ({seg.strip()!r}): {exc.reason}"
                                  ) from None
        if out and vals[0] == out[-1]:
            vals = vals[1:]
        out.extend(vals)
    return tuple(out)


def _sma(args) -> dict:
    from solver.sma import calibrate, recovery_path

    cfg = config_from_args(args)
    if cfg.sma is None:
        raise SmahcInputError("CONFIG", f"{cfg.name or args.config!r} has no [sma] section "
                                        f"(a plain composite has no SMA fibres)")
    prestrain = cfg.sma.prestrain if args.prestrain is None else args.prestrain
    model = calibrate(cfg.sma.recovery, cfg.sma.modulus, prestrain)
    T = parse_temperature_path(args.T_path)
    bad = [t for t in T if not model.T0 <= t <= model.T_max]
    if bad:
        raise SmahcInputError("--T-path", f"{bad[0]:g} C is outside the recovery table "
                                          f"[{model.T0:g}, {model.T_max:g}] C")
    path = recovery_path(model, T)
    p = model.params
    out = {
        "config": cfg.name or str(args.config),
        "prestrain": prestrain,
        "T": path.T,
        "sigma_r": path.sigma_r / 1e6,
        "xi": path.xi,
        "E_s": path.E_s / 1e9,
        "converged": path.converged,
        "status": path.status,
        "iterations": path.iterations,
        "max_residual": path.max_residual,
        "units": {"T": "C", "sigma_r": "MPa", "xi": "-", "E_s": "GPa"},
        "model": {"name": "Brinson 1993, heating kinetics calibrated to the recovery table",
                  "C_M_MPa_per_C": p.C_M / 1e6, "C_A_MPa_per_C": p.C_A / 1e6,
                  "M_s": p.M_s, "M_f": p.M_f, "Theta_MPa_per_C": p.Theta / 1e6,
                  "eps_L": p.eps_L, "E_M_GPa": model.E_M / 1e9, "E_A_GPa": model.E_A / 1e9,
                  "T_range": [model.T0, model.T_max]},
    }
    if args.csv:
        from solver.io import write_atomic

        lines = ["T_C,sigma_r_MPa,xi,E_s_GPa"]
        lines += [f"{t:g},{s / 1e6:.6f},{x:.9f},{e / 1e9:.6f}"
                  for t, s, x, e in zip(path.T, path.sigma_r, path.xi, path.E_s, strict=True)]
        write_atomic(args.csv, "\n".join(lines) + "\n")
        out["csv"] = str(args.csv)
    if args.plot:
        from smahc.plots import plot_lines

        plot_lines(args.plot, path.T, {f"prestrain {prestrain * 100:g} %": path.sigma_r / 1e6},
                   xlabel="T (C)", ylabel=r"$\sigma_r$ (MPa)",
                   title=f"{out['config']}: restrained recovery along the path")
        out["plot"] = str(args.plot)
    return out


def _human(r: dict) -> str:
    lines = [f"{r['config']}: restrained recovery, prestrain {r['prestrain'] * 100:g} % "
             f"({r['status']})", "      T  sigma_r (MPa)      xi  E_s (GPa)"]
    T = list(r["T"])
    idx = range(len(T)) if len(T) <= 40 else sorted(set(
        list(range(0, len(T), max(1, len(T) // 30))) + [len(T) - 1]))
    for i in idx:
        lines.append(f"{T[i]:7.2f}  {r['sigma_r'][i]:13.2f}  {r['xi'][i]:.4f}  "
                     f"{r['E_s'][i]:9.2f}")
    return "\n".join(lines)


def register(subparsers) -> None:
    p = add_command(subparsers, "sma", func=_sma, human=_human,
                    help="recovery stress of the SMA fibres along a temperature path "
                         "(hysteresis, partial cycles)")
    add_config_argument(p)
    p.add_argument("--T-path", dest="T_path", default="21:120:1,120:21:-1",
                   help="temperature path, segments start:stop:step or T, comma-separated "
                        "(default 21:120:1,120:21:-1)")
    p.add_argument("--prestrain", type=finite_float, default=None,
                   help="fibre prestrain (-, e.g. 0.05); default the configuration's")
    p.add_argument("--plot", default=None, help="PNG of sigma_r against T along the path")
    p.add_argument("--csv", default=None, help="write T, sigma_r, xi, E_s as CSV")
