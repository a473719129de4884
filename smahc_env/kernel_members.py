r"""The batch kernel of a panel family: each panel steps on its own member's arrays.

Contract
--------
:func:`_step_members` is :func:`smahc_env.kernel._step` for a batch whose panels run on
different members of a panel family (:mod:`smahc_env.family`, domain randomisation of
``V_s`` and the prestrain): the physics arrays carry a leading member axis (``T_grid[m]``,
``K1g[m]``, ... ``W[m]``, ``tab[m]``, ``prm[m]``) and ``member[b]`` says which member
panel ``b`` runs; each panel's arithmetic is :func:`smahc_env.kernel._panel_step` on its
member's arrays, the same as the single environment's on that member (bit for bit). The
threading (chunks from an atomic counter) is :func:`~smahc_env.kernel._step`'s.

Why a module of its own: the default kernel (:mod:`smahc_env.kernel`, its cache and its
speed) stays untouched; this one is compiled (tens of seconds, then cached) only when a
vector environment of several panels randomises the panel.
"""

from __future__ import annotations

from pathlib import Path

from numba import njit

from solver.rom.kernel_cache import flush_if_stale

from . import kernel as _k
from .kernel import _COUNTER_AT, _carve, _fetch_add, _panel_step
from .layout import PRM_NS, PRM_NSUB

__all__ = ["_step_members"]


@njit(cache=True, nogil=True)
def _step_members(act, X, SC, pan, out, obs, T_grid, K1g, r0g, Kstg, Kbg, K2d, K3d, MA, pq, W,
                  tab, prm, member, wf, wi, counter, slot, size):
    """:func:`smahc_env.kernel._step` with per-member arrays (module docstring).

    Parameters
    ----------
    act, X, SC, pan, out, obs, wf, wi, counter, slot, size
        As :func:`smahc_env.kernel._step`.
    T_grid, K1g, r0g, Kstg, Kbg, K2d, K3d, MA, pq, W, tab, prm : ndarray
        The members' arrays stacked on a leading axis of length ``n_members``.
    member : ndarray (B,) int64
        Member of each panel.
    """
    B, _, n = X.shape
    p0 = prm[0]
    wk = _carve(wf[slot], wi[slot], n, Kstg.shape[2], Kstg.shape[3], int(p0[PRM_NSUB]),
                max(obs.shape[1], int(p0[PRM_NS])))
    n_chunks = (B + size - 1) // size
    cnt = counter[_COUNTER_AT:]
    ch = 0 if n_chunks == 1 else _fetch_add(cnt, 1)
    while ch < n_chunks:
        b1 = min(B, (ch + 1) * size)
        for b in range(ch * size, b1):
            m = member[b]
            _panel_step(b, act, X, SC, pan, out, obs, T_grid[m], K1g[m], r0g[m], Kstg[m],
                        Kbg[m], K2d[m], K3d[m], MA[m], pq[m], W[m], tab[m], prm[m], wk)
        if n_chunks == 1:
            break
        ch = _fetch_add(cnt, 1)


flush_if_stale((_step_members,), (Path(_k.__file__), *_k._DEPENDENCIES),
               "smahc_env_kernel_members.deps")
