"""The restrained-recovery hysteresis figure of docs/numerics.md (issue 34):
``docs/img/sma-hysteresis.png``.

Left: the model (:mod:`solver.sma`, built-in tables and parameters, 3 % prestrain) along
the major loop 21 -> 120 -> 21 C and two partial loops (120 -> 30 -> 120 C: partial
cooling; 21 -> 50 -> 22 -> 50 C: partial heating), with the table's heating curve. Right: a
schematic of the shape the literature describes for restrained recovery of prestrained
NiTi (drawn from the verbal description, not from data or a copied figure; see the caption
in docs/numerics.md).

Run: ``python scripts/figure_sma_hysteresis.py [--out docs/img/sma-hysteresis.png]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _seg(a: float, b: float, d: float = 0.5) -> np.ndarray:
    n = int(round(abs(b - a) / d))
    return np.linspace(a, b, n + 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "img" / "sma-hysteresis.png"))
    args = ap.parse_args(argv)

    from smahc.plots import _plt, save_figure
    from solver.materials import recovery_stress
    from solver.sma import recovery_model, recovery_path

    m = recovery_model(prestrain=0.03)
    up = recovery_path(m, _seg(21.0, 120.0))
    down = recovery_path(m, _seg(120.0, 21.0), state=up.final)
    top = up.final
    p1 = recovery_path(m, np.r_[_seg(120.0, 30.0), _seg(30.0, 120.0)[1:]], state=top)
    lo = recovery_path(m, _seg(21.0, 50.0))
    p2 = recovery_path(m, np.r_[_seg(50.0, 22.0), _seg(22.0, 50.0)[1:]], state=lo.final)

    plt = _plt()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    T = np.linspace(21, 120, 200)
    ax.plot(T, recovery_stress(T, 0.03) / 1e6, color="0.75", lw=5, label="table (heating)")
    ax.plot(up.T, up.sigma_r / 1e6, "C3", label="model: heating 21 -> 120 C")
    ax.plot(down.T, down.sigma_r / 1e6, "C0", label="model: cooling 120 -> 21 C")
    ax.plot(p1.T, p1.sigma_r / 1e6, "C2--", label="partial loop 120 -> 30 -> 120 C")
    ax.plot(p2.T, p2.sigma_r / 1e6, "C1--", label="partial loop 50 -> 22 -> 50 C")
    ax.set_xlabel("T (C)")
    ax.set_ylabel(r"$\sigma_r$ (MPa)")
    ax.set_title("model (Brinson 1993, calibrated), prestrain 3 %")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")

    # schematic of the reported shape (no data): rise after A_s, slow growth, plateau on
    # cooling until the stress-shifted M_s, steep drop, residual stress at the lower end
    Th = np.linspace(0, 1, 100)
    bx.plot(20 + 80 * Th, 1 - np.exp(-4 * Th), "C3", label="heating")
    Tc = np.linspace(1, 0, 100)
    drop = 0.45 + 0.25 * np.tanh((20 + 80 * Tc - 40) / 8)
    bx.plot(20 + 80 * Tc, np.minimum(1 - np.exp(-4), drop + 0.28), "C0", label="cooling")
    bx.annotate("stress held on cooling", (70, 1.0), xytext=(45, 1.07), fontsize=8,
                arrowprops={"arrowstyle": "->"})
    bx.annotate("martensite re-forms\n(stress-shifted M_s)", (40, 0.72), xytext=(55, 0.45),
                fontsize=8, arrowprops={"arrowstyle": "->"})
    bx.annotate("recovery starts at A_s", (22, 0.05), xytext=(35, 0.12), fontsize=8,
                arrowprops={"arrowstyle": "->"})
    bx.set_xlabel("T (schematic)")
    bx.set_ylabel(r"$\sigma_r$ (schematic)")
    bx.set_ylim(0, 1.2)
    bx.set_xticks([])
    bx.set_yticks([])
    bx.set_title("shape reported for restrained NiTi (schematic)")
    bx.legend(fontsize=8, loc="lower right")
    save_figure(fig, args.out)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
