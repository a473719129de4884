"""Named panel configurations (presets) from the paper.

A preset name is accepted wherever a configuration file is (``load_config("paper-plate")``,
``smahc show paper-plate``). Every preset is a plain dict in the TOML layout of
:mod:`solver.config`, validated like any user configuration.

==========================  =====================================================================
preset                      panel
==========================  =====================================================================
``paper-plate``             clamped composite flat panel 0.381 x 0.305 x 0.0013 m, [0/-45/45/90]s
``paper-shell-1``           the same, cylindrical shell H/h = 1
``paper-shell-3``           the same, H/h = 3
``paper-smahc-plate``       ``paper-plate`` with Nitinol fibres, V_s = 0.1, 3 % prestrain
``paper-smahc-shell-1``     ``paper-shell-1`` with the same fibres
``paper-smahc-shell-3``     ``paper-shell-3`` with the same fibres
``fig4-shell``              simply supported shell 0.356 x 0.254 x 0.001 m, R_x/a = 40 (Fig. 4)
==========================  =====================================================================

All use graphite-epoxy (Table 1), immovable in-plane edges, an 8 x 8 mesh with the paper's
bilinear membrane interpolation, 4 x 4 Gauss points, ``mu/M = 0.01`` and ``T_ref = 21 C``.
"""

from __future__ import annotations

import copy

__all__ = ["PRESETS", "list_presets", "preset_dict"]

_PAPER_LAYUP = [0.0, -45.0, 45.0, 90.0, 90.0, 45.0, -45.0, 0.0]


def _paper(name: str, description: str, H_over_h: float, sma: bool) -> dict:
    d: dict = {
        "name": name,
        "description": description,
        "panel": {
            "a": 0.381,
            "b": 0.305,
            "h": 0.0013,
            "H_over_h": H_over_h,
            "boundary": "clamped",
            "inplane": "immovable",
        },
        "laminate": {"layup": list(_PAPER_LAYUP), "material": "graphite_epoxy"},
        "mesh": {"nx": 8, "ny": 8, "membrane": "bilinear", "gauss": 4},
        "aero": {"mu_over_M": 0.01, "mach": 0.0, "D110": 0.0},
        "temperature": {"T_ref": 21.0},
    }
    if sma:
        d["sma"] = {"volume_fraction": 0.1, "prestrain": 0.03, "A_s": 21.0}
    return d


_CLAMPED = "clamped [0/-45/45/90]s graphite-epoxy panel 0.381 x 0.305 x 0.0013 m, 8 x 8"
_SMA = "Nitinol V_s = 0.1, 3 % prestrain"

PRESETS: dict[str, dict] = {
    "paper-plate": _paper("paper-plate", f"Flat {_CLAMPED} (paper Figs. 5, 10)", 0.0, False),
    "paper-shell-1": _paper(
        "paper-shell-1", f"Cylindrical shell H/h = 1, {_CLAMPED} (paper Figs. 5, 9, 11)", 1.0,
        False,
    ),
    "paper-shell-3": _paper(
        "paper-shell-3", f"Cylindrical shell H/h = 3, {_CLAMPED} (paper Figs. 5, 11)", 3.0, False
    ),
    "paper-smahc-plate": _paper(
        "paper-smahc-plate", f"Flat SMAHC plate, {_SMA}, {_CLAMPED} (paper Figs. 6, 10)", 0.0,
        True,
    ),
    "paper-smahc-shell-1": _paper(
        "paper-smahc-shell-1", f"SMAHC shell H/h = 1, {_SMA}, {_CLAMPED} (paper Figs. 6, 11)",
        1.0, True,
    ),
    "paper-smahc-shell-3": _paper(
        "paper-smahc-shell-3", f"SMAHC shell H/h = 3, {_SMA}, {_CLAMPED} (paper Figs. 6, 11)",
        3.0, True,
    ),
    "fig4-shell": {
        "name": "fig4-shell",
        "description": (
            "Simply supported [0/-45/45/90]s graphite-epoxy shell 0.356 x 0.254 x 0.001 m, "
            "R_x/a = 40, 8 x 8 (paper Fig. 4)"
        ),
        "panel": {
            "a": 0.356,
            "b": 0.254,
            "h": 0.001,
            "Rx_over_a": 40.0,
            "boundary": "simply_supported",
            "inplane": "immovable",
        },
        "laminate": {"layup": list(_PAPER_LAYUP), "material": "graphite_epoxy"},
        "mesh": {"nx": 8, "ny": 8, "membrane": "bilinear", "gauss": 4},
        "aero": {"mu_over_M": 0.01, "mach": 0.0, "D110": 0.0},
        "temperature": {"T_ref": 21.0},
    },
}


def list_presets() -> tuple[tuple[str, str], ...]:
    """Names and one-line descriptions of the presets.

    Returns
    -------
    tuple of (str, str)
        ``(name, description)`` pairs in definition order.
    """
    return tuple((name, d["description"]) for name, d in PRESETS.items())


def preset_dict(name: str) -> dict:
    """A deep copy of preset `name` as a configuration dict.

    Raises
    ------
    KeyError
        If `name` is not a preset (``solver.config.load_config`` turns this into a
        :class:`~solver.errors.ConfigError` listing the known presets).
    """
    return copy.deepcopy(PRESETS[name])
