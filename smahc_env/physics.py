r"""The physics of one panel configuration: its ROM, kernel arrays and flutter table.

Contract
--------
:func:`load_physics` returns the :class:`PanelPhysics` of an environment's parameters
(:class:`smahc_env.params.EnvParams`): the reduced-order model
(:func:`solver.rom.reduce.reduce_model`), the arrays the kernel reads
(:meth:`solver.rom.cubic.CubicSystem.kernel_arrays`), the nodal deflection map and the
flutter table (:func:`smahc_env.flutter_table.flutter_table`), memoised in the process
(the disk caches lie below). :func:`table_grid_for` is the table's temperature grid.

Why a module of its own: building the physics is the slow, cached, configuration-keyed
part of making an environment; it is shared read-only by every batch of the same
configuration and knows nothing of the batch's state or the kernel's stepping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernel import STATIC_OK, static_newton

__all__ = [
    "PanelPhysics",
    "load_physics",
    "table_grid_for",
]


_PHYSICS: dict = {}


@dataclass(frozen=True, eq=False)
class PanelPhysics:
    """The reduced-order model, its kernel arrays and the flutter table of one panel.

    Shared (read-only) by every environment of the same configuration in a process.

    Attributes
    ----------
    config : PanelConfig
    rom : ReducedModel
    system : CubicSystem
    table : FlutterTable
    T_ref : float
        Reference temperature (deg C).
    T_grid, K1g, r0g, Kstg, Kbg, pq : ndarray
        Kernel arrays (:meth:`CubicSystem.kernel_arrays`; ``T_grid`` holds ``dT``).
    MA : ndarray, shape (2, N, N)
        ``[Mq, Aq]``.
    W_nodes : ndarray, shape (n_nodes, N)
        ``w/h`` at every FE node per unit ``q``.
    tab : ndarray, shape (2, n_tab)
        Table ``(dT, lambda_cr)`` for the kernels.
    """

    config: object
    rom: object
    system: object
    table: object
    T_ref: float
    T_grid: np.ndarray
    K1g: np.ndarray
    r0g: np.ndarray
    Kstg: np.ndarray
    Kbg: np.ndarray
    pq: np.ndarray
    MA: np.ndarray
    W_nodes: np.ndarray
    tab: np.ndarray
    _anchors: dict

    @property
    def N(self) -> int:
        return int(self.MA.shape[1])

    def static_state(self, dT: float, lam: float) -> tuple[np.ndarray, bool]:
        """ROM static state at ``(dT, lam)`` and whether it converged.

        ``q = 0`` when the residual there is round-off
        (:func:`smahc_env.kernel.static_newton`'s test: the flat panel below buckling, kept
        exactly zero). Otherwise
        :func:`solver.rom.static.rom_static_state` from an anchor state at
        ``(round(dT), 25 * round(lam / 25))``, itself computed once by
        :func:`solver.rom.static.rom_static_state_at` (continuation from ``dT = 0`` with
        the postbuckled seed) and memoised.
        """
        from solver.rom.static import rom_static_state, rom_static_state_at

        n = self.N
        q = np.zeros(n)
        r, J = np.zeros(n), np.zeros((n, n))
        st, it = static_newton(q, float(dT), float(lam), self.T_grid, self.K1g, self.rom.K2,
                               self.rom.K3, self.r0g, self.MA[1], self.pq, 1e-10, 1, r, J,
                               np.zeros(n, dtype=np.int64), np.zeros(n))
        if st == STATIC_OK and not np.any(q):
            return q, True
        key = (float(np.round(dT)), float(25.0 * np.round(lam / 25.0)))
        q0 = self._anchors.get(key)
        if q0 is None:
            st, _ = rom_static_state_at(self.rom, key[0], key[1])
            q0 = np.array(st.q) if st.converged else np.zeros(n)
            self._anchors[key] = q0
        st = rom_static_state(self.rom, float(dT), float(lam), q0=q0)
        if st.converged:
            return np.array(st.q, dtype=np.float64), True
        st = rom_static_state(self.rom, float(dT), float(lam))
        if st.converged:
            return np.array(st.q, dtype=np.float64), True
        return np.zeros(n), False


def _resolve_config(params):
    from solver.config import load_config, with_overrides

    cfg = load_config(params.config)
    if params.config_overrides:
        cfg = with_overrides(cfg, dict(params.config_overrides))
    return cfg


def table_grid_for(params, T_ref: float) -> np.ndarray:
    """Temperature rises of the flutter table the environment needs (deg C)."""
    from .flutter_table import default_table_grid
    from .scenarios import make_scenario

    if params.table.dT is not None:
        return np.asarray(params.table.dT, dtype=float)
    lo, hi = make_scenario(params.scenario).T_amb_bounds()
    if params.randomization is not None:
        hi += params.randomization.max_T_amb_offset
    T_lo = min(lo, T_ref)
    T_hi = max(hi, params.T_max)
    if params.T_init is not None:
        T_lo, T_hi = min(T_lo, params.T_init), max(T_hi, params.T_init)
    return default_table_grid(T_lo, T_hi, T_ref)


#: Flutter-shape temperatures the environment may add to its ROM's basis.
MAX_ENV_SHAPE_ENRICHMENT = 3


def _certified_env_rom(cfg, params, table):
    """The environment's ROM and its table certificate (:func:`smahc_env.flutter_table.
    cached_table_certificate`).

    The basis is ``n_modes`` in-vacuo modes plus the FE flutter shapes at
    ``rom_flutter_shapes_dT``; while the certificate fails, the FE flutter shapes and
    aerostatic state at its worst temperature are added (at most
    :data:`MAX_ENV_SHAPE_ENRICHMENT` times), so a panel whose boundary the default shapes
    miss gets a ROM fitted to its own table.
    Returns the last ROM built and its certificate (passed or not).
    """
    from solver.errors import ConvergenceError
    from solver.rom.reduce import reduce_model

    from .flutter_table import cached_table_certificate

    shapes = [("flutter", float(d)) for d in params.rom_flutter_shapes_dT]
    rom = cert = None
    for _ in range(MAX_ENV_SHAPE_ENRICHMENT + 1):
        try:
            trial = reduce_model(cfg, n_modes=params.n_modes, basis_dT=params.rom_basis_dT,
                                 static_shapes=shapes, cache=params.cache)
        except ConvergenceError:
            if rom is None:
                raise
            break
        rom = trial
        cert = cached_table_certificate(rom, table, cache=params.cache)
        at = cert.get("at_dT")
        if cert["passed"] or at is None or ("aerostatic", float(at)) in shapes:
            break
        shapes += [s for s in (("flutter", float(at)), ("aerostatic", float(at)))
                   if s not in shapes]
    return rom, cert


def load_physics(params) -> PanelPhysics:
    """The :class:`PanelPhysics` of ``params`` (memoised in the process; disk caches below).

    Builds (or loads) the ROM (:func:`solver.rom.reduce.reduce_model`, ``n_modes``, the
    default temperature grid) and the flutter table (:func:`smahc_env.flutter_table.
    flutter_table`).
    """
    from solver.config import config_hash

    from .flutter_table import check_env_rom, flutter_table

    cfg = _resolve_config(params)
    T_ref = float(cfg.T_ref)
    grid = table_grid_for(params, T_ref)
    tb = params.table
    key = (config_hash(cfg), params.n_modes, params.rom_basis_dT, params.rom_flutter_shapes_dT,
           tuple(float(x).hex() for x in grid), tb.criterion, tb.tol, tb.lam_step, tb.lam_max,
           tb.n_modes, str(params.cache), params.allow_uncertified_rom)
    ph = _PHYSICS.get(key)
    if ph is not None:
        return ph
    table = flutter_table(cfg, grid, criterion=tb.criterion, tol=tb.tol, lam_step=tb.lam_step,
                          lam_max=tb.lam_max, n_modes=tb.n_modes, cache=params.cache)
    rom, cert = _certified_env_rom(cfg, params, table)
    check_env_rom(rom, table, allow_uncertified=params.allow_uncertified_rom,  # issue 21
                  cache=params.cache, cert=cert)
    system = rom.cubic_system()
    T_grid, K1g, r0g, Kstg, Kbg, M, Aq, pq = system.kernel_arrays()
    MA = np.ascontiguousarray(np.stack([M, Aq]))
    MA.setflags(write=False)
    Wn = np.ascontiguousarray(rom.w_nodes.reshape(-1, rom.N))
    tab = np.ascontiguousarray(np.stack([table.dT, table.lambda_cr]))
    tab.setflags(write=False)
    ph = PanelPhysics(cfg, rom, system, table, T_ref, T_grid, K1g, r0g, Kstg, Kbg, pq, MA, Wn,
                      tab, {})
    _PHYSICS[key] = ph
    return ph
