r"""The panel family of domain randomisation: one FE panel per ``(V_s, prestrain)`` pair.

Contract
--------
:func:`panel_family` returns the members of an environment's panel randomisation
(``randomization`` with ``volume_fraction`` or ``prestrain`` values,
:class:`smahc_env.disturbance.Randomization`), ``V_s`` major, or None without it. Each
member is the nominal configuration with its SMA volume fraction and prestrain changed
(:func:`member_overrides`), built by :func:`smahc_env.physics.load_physics`: its own ROM,
kernel arrays and flutter table, cached on disk under the member's configuration hash like
the nominal panel's (and memoised in the process). :class:`smahc_env.batch.PanelBatch`
draws one per episode from the environment's generator and runs the episode on it.

The flight condition stays the nominal panel's
-----------------------------------------------
``lambda = 2 q a^3 / (beta D110)`` and the aerodynamic damping ``g_a = sqrt(lambda mu/M)``,
``mu = rho_air a / (rho h)``, are nondimensionalised by the panel's own ``D110`` and mass;
``V_s`` changes both (``D110`` by -0.8 % and ``rho h`` by +2.4 % per +0.01 of ``V_s`` on
the default panel: the Nitinol fibres are softer across and much denser than the
graphite-epoxy). So that one scenario ``lambda(t)`` is one flight (one dynamic pressure
``q(t)``, one air density) for every member, a member with another ``V_s`` keeps the
nominal ``D110`` (``aero.D110``, which sets ``lambda`` and ``omega0 = sqrt(D110/(rho h
a^4))``) and scales ``mu/M`` by ``(rho h)_nominal / (rho h)_member`` (``aero.mu_over_M``):
the same physical piston-theory load on a panel of another stiffness and mass. The
prestrain changes neither (only the recovery stress).

The scenario stays relative to the nominal ``lambda_ref`` (the nominal panel's unheated
boundary), and so does the observed ``lambda / lambda_ref``: a weaker member (less SMA,
less prestrain) meets the same flight with a lower boundary, so it is really at risk, and
the observation does not reveal the member (an agent must read the panel's response).

Why a module of its own: which panels a randomisation means, and how a member's
configuration is derived from the nominal one, is a question of the configuration, apart
from building one panel (:mod:`smahc_env.physics`) and stepping it (:mod:`smahc_env.batch`).
"""

from __future__ import annotations

from dataclasses import dataclass

from solver.errors import SmahcInputError

__all__ = [
    "PanelMember",
    "member_overrides",
    "panel_family",
]


@dataclass(frozen=True, eq=False)
class PanelMember:
    """One panel of the family.

    Attributes
    ----------
    volume_fraction : float
        SMA volume fraction ``V_s`` (-).
    prestrain : float
        SMA prestrain (-).
    overrides : tuple of (str, value)
        Configuration overrides on top of the environment's (:func:`member_overrides`;
        empty for the nominal panel).
    physics : PanelPhysics
        Its ROM, kernel arrays and flutter table (:func:`smahc_env.physics.load_physics`).
    """

    volume_fraction: float
    prestrain: float
    overrides: tuple
    physics: object


def member_overrides(cfg, volume_fraction: float, prestrain: float) -> dict:
    """Configuration overrides that make the member ``(V_s, prestrain)`` of ``cfg``.

    ``sma.volume_fraction`` and ``sma.prestrain`` where they differ from ``cfg``'s; with
    another ``V_s`` also ``aero.D110`` (the nominal ``D110``) and ``aero.mu_over_M``
    (scaled by ``(rho h)_nominal / (rho h)_member``), so that ``lambda`` and the
    aerodynamic damping mean the nominal flight (module docstring). Empty for the nominal
    panel itself (the member *is* the nominal configuration, bit for bit).

    Parameters
    ----------
    cfg : PanelConfig
        The nominal configuration (with an ``sma`` section).
    volume_fraction, prestrain : float

    Returns
    -------
    dict
        Dotted keys of :func:`solver.config.with_overrides`.
    """
    from solver.config import with_overrides
    from solver.laminate import d110, laminate_state

    out: dict = {}
    sma = cfg.sma
    if float(prestrain) != float(sma.prestrain):
        out["sma.prestrain"] = float(prestrain)
    if float(volume_fraction) != float(sma.volume_fraction):
        mcfg = with_overrides(cfg, {"sma.volume_fraction": float(volume_fraction)})
        rho_h = laminate_state(cfg, cfg.T_ref).rho_h
        rho_h_m = laminate_state(mcfg, cfg.T_ref).rho_h
        out["sma.volume_fraction"] = float(volume_fraction)
        out["aero.D110"] = float(d110(cfg))
        out["aero.mu_over_M"] = float(cfg.aero.mu_over_M) * rho_h / rho_h_m
    return out


def panel_family(params) -> tuple[PanelMember, ...] | None:
    """The members of ``params.randomization``'s panel family (``V_s`` major), or None.

    Raises
    ------
    SmahcInputError
        ``randomization.volume_fraction`` / ``randomization.prestrain`` when the panel has
        no SMA, a prestrain is outside the recovery table's columns, or a member's shapes
        (modes, temperature grid) differ from the nominal panel's.
    """
    r = params.randomization
    if r is None or not r.randomizes_panel:
        return None
    from solver.errors import ConfigError
    from solver.materials import check_prestrain_covered

    from .physics import _resolve_config, load_physics

    cfg = _resolve_config(params)
    if cfg.sma is None:
        raise SmahcInputError("randomization.volume_fraction",
                              "the panel has no SMA layer to randomise (give a SMAHC config)")
    vs_values = r.volume_fraction if r.volume_fraction is not None \
        else (float(cfg.sma.volume_fraction),)
    ps_values = r.prestrain if r.prestrain is not None else (float(cfg.sma.prestrain),)
    for ps in ps_values:
        try:
            check_prestrain_covered(cfg.sma.recovery, ps)
        except ConfigError as e:
            raise SmahcInputError("randomization.prestrain", e.reason) from None
    base = dict(params.config_overrides)
    members = []
    for vs in vs_values:
        for ps in ps_values:
            ov = member_overrides(cfg, vs, ps)
            p = params if not ov else \
                params.replace(config_overrides=tuple(sorted({**base, **ov}.items())))
            members.append(PanelMember(float(vs), float(ps), tuple(sorted(ov.items())),
                                       load_physics(p)))
    return tuple(members)
