r"""The layout of the per-panel arrays of the panel batch and its kernel.

Contract
--------
Column indices and sizes of the arrays that :class:`smahc_env.batch.PanelBatch` holds and
the kernel :func:`smahc_env.kernel._step` reads and writes, one row per panel:

* ``pan`` (B, :data:`N_PAN`): the per-panel float state, ``P_*`` (temperature, step
  count, last command, skip/done flags, the cached static-state key, the episode's
  thermal lag ``P_TAU``);
* ``out`` (B, :data:`N_OUT`): the last step's outputs, ``O_*``; the numeric info keys
  :data:`INFO_NAMES` are its first :data:`N_INFO` columns, in that order
  (:data:`INFO_KEYS` pairs each name with its column);
* ``prm`` (:data:`N_PRM`,): the kernel parameters, ``PRM_*``;

and the info dict of one panel built from its ``out`` row (:func:`info_dict`), with the
names of the derived keys (:data:`STATUS_NAMES`, the regimes).

Why a module of its own: the layout is what the kernel, the batch, the environments and
the renderer share. Kept in a leaf module (numpy only, for the object arrays of names), it
lets each of them import it without importing the others (the renderer no longer imports
the vector environment, which imports the renderer). The kernels read these constants as
globals, which numba freezes at compile time.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "INFO_KEYS",
    "INFO_NAMES",
    "N_INFO",
    "N_OUT",
    "N_PAN",
    "N_PRM",
    "STATUS_NAMES",
    "info_dict",
]

# per-panel float state `pan` (B, N_PAN)
P_T, P_K, P_TCMD, P_SKIP, P_DONE, P_QS_DT, P_QS_LAM, P_TAU = range(8)
N_PAN = 8
# per-panel outputs `out` (B, N_OUT): the info numbers first, in INFO_KEYS order
(O_TIME, O_LAM, O_T, O_TCMD, O_TAMB, O_LAMCR, O_MARGIN, O_R_MOTION, O_R_HEAT, O_R_TERM,
 O_MOTION, O_HEATING, O_AMPLITUDE, O_MOTION_PEAK, O_NEWTON, O_REWARD, O_STATUS, O_TERMINATED,
 O_TRUNCATED, O_STATIC) = range(20)
N_OUT = 20

#: numeric info keys, the columns ``0 .. N_INFO - 1`` of ``out`` (``regime``,
#: ``integration_status`` and ``static_converged`` are derived)
INFO_NAMES = ("time", "lambda", "T", "T_cmd", "T_amb", "lambda_cr", "flutter_margin",
              "reward_motion", "reward_heating", "reward_termination", "motion", "heating",
              "amplitude", "motion_peak", "newton_iterations")
N_INFO = len(INFO_NAMES)
INFO_KEYS = tuple((k, c) for c, k in enumerate(INFO_NAMES))
# kernel parameters `prm`
(PRM_H, PRM_NSUB, PRM_TAU, PRM_CDT, PRM_TMAX, PRM_LIMIT, PRM_WM, PRM_WH, PRM_WTERM, PRM_NEP,
 PRM_TREF, PRM_TOL, PRM_QSCALE, PRM_MAXIT, PRM_MODE, PRM_RHO, PRM_MU, PRM_STOL, PRM_SMAXIT,
 PRM_NS, PRM_PRED, PRM_STOP) = range(22)
PRM_OFLAGS = 22  # 5 observation flags
PRM_OSCALES = 27  # 5 observation scales
PRM_DIST = 32  # disturbance on (> 0): rows 2.. of SC hold the velocity kicks
N_PRM = 33
STATUS_NAMES = ("ok", "newton_not_converged", "nonfinite")
_STATUS_OBJ = np.array(STATUS_NAMES, dtype=object)
_REGIMES = np.array(["stable", "flutter", "unknown", "diverged"], dtype=object)
#: info_batch's numeric keys then their masks, in the order of (*columns, *masks)
_INFO_BATCH_KEYS = (*INFO_NAMES, *("_" + k for k in INFO_NAMES))


def info_dict(o: list) -> dict:
    """The info dict of one panel from its ``out`` row as a list (``out[b].tolist()``).

    The keys are :data:`INFO_NAMES` in order, then ``regime`` (``"diverged"`` when the
    integration failed, else ``"stable"`` / ``"flutter"`` from the margin ``lambda_cr(T) /
    lambda``, ``"unknown"`` where the table has no boundary), ``integration_status`` and
    ``static_converged``. Written as one dict display (about
    twice as fast as ``dict(zip(...))`` plus three insertions: this is most of the single
    environment's Python time per step).
    """
    (t, lam, T, T_cmd, T_amb, lam_cr, margin, r_motion, r_heat, r_term, motion, heat, amp,
     motion_peak, newton, _reward, status, _terminated, _truncated, static) = o
    return {"time": t, "lambda": lam, "T": T, "T_cmd": T_cmd, "T_amb": T_amb,
            "lambda_cr": lam_cr, "flutter_margin": margin, "reward_motion": r_motion,
            "reward_heating": r_heat, "reward_termination": r_term, "motion": motion,
            "heating": heat, "amplitude": amp, "motion_peak": motion_peak,
            "newton_iterations": newton,
            "regime": ("diverged" if status != 0.0 else "unknown" if margin != margin
                       else "stable" if margin >= 1.0 else "flutter"),
            "integration_status": STATUS_NAMES[int(status)],
            "static_converged": static == 0.0}
