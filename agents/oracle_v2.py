r"""The oracle on v2: the least electrical energy (or heating) that safety allows, by a
dynamic program over the plant's state, with the SMA's history-dependent recovery stress.

Why not the v1 linear program
-----------------------------
Under v1 the safe set at each instant is an interval of the one temperature, and the lag is
linear, so the least heating is a linear program (:mod:`agents.oracle`). Under v2 the
boundary is ``lambda_s(T, sigma_r)``, and ``sigma_r`` follows the restrained-recovery model
of :mod:`solver.sma`: it rises on heating, stays up on cooling until martensite forms again
at ``M_s + sigma_r / C_M``, and falls then along the martensite line. The safe set in
``(T_f, T_h, xi)`` is not convex and the dynamics of ``xi`` are a hysteresis operator, so a
linear (or convex) program does not describe it. A mixed-integer program would need the
hysteresis written as piecewise-linear constraints with binaries for the branch and the
dead zones, over every interval: the transformation kinetics are nonlinear (a calibrated
PCHIP and a cosine), so the MIP would solve a linearisation of the plant, not the plant. A
dynamic program needs only the plant's step as a black box and gives a plan that the plant
itself played (below), so it is the DP.

The dynamic program
-------------------
Stages are the control instants (or blocks of ``hold`` of them, the command held over the
block). A node is an exact state of the plant after some command sequence: fibre and host
temperatures ``(T_f, T_h)``, the full SMA state (:class:`solver.sma.SmaState`, with its
open reversals), the energy so far and a pointer to its parent. Each node is expanded by
every command of the action set (activation temperatures; the plant turns each into power,
bounded by ``P_max``) through the plant's own step, and a child is kept only if
``lambda(t_k) <= lambda_s(T_k, sigma_r,k)`` at every control instant of the block. The
children are then *aggregated* on a grid: the cell of a state is

``(floor(T_f / dT_f), floor(T_h / dT_h), floor(sigma_r / d_sigma), direction)``

and each cell keeps its cheapest node (Bellman's principle on the grid). The plan is the
command sequence of the cheapest node at the last stage, traced back.

The reduction of the SMA state, and what it loses. The plant's SMA state is the fraction
``xi`` with the stack of open reversal points (return-point memory). The grid keys it by
``sigma_r`` (a function of ``xi`` alone: ``Theta = 0``, :mod:`solver.sma`) and the branch
direction. Two facts make this the state that matters: the boundary depends on the SMA
state only through ``sigma_r``; and as long as the fibres never cool below the martensite
start line ``M_s + sigma_r / C_M`` the whole memory is one number (the transformation stays
on the major heating branch, ``sigma_r`` is the table's value at the highest temperature
reached, and any reheating is in the dead zone until that temperature), so ``(sigma_r,
direction)`` is then exact. After a forward transformation an inner loop is open and the
future also depends on its reversal points, which the cell does not see: two nodes in one
cell with different open loops are merged and the dearer one's future is lost. The node
itself still carries its exact state, so nothing is approximated in what is *played*:

- every plan the DP returns was simulated by the plant's step and checked against the
  boundary at every control instant: it is safe on the plant and its energy is the plant's;
- so the DP's optimum is an upper bound on the least energy over the action set, equal to
  it when no two distinct states share a cell (on small cases: the brute-force
  enumeration of every command sequence, ``tests/test_oracle_v2.py``), and approaching it
  as the cells shrink (docs/benchmark.md, "The v2 oracle": the grid's convergence).

The action set is a few absolute commands (off: the ambient, and ``T_max``) and a few
offsets from the node's fibre temperature (``T_f - 2, T_f, T_f + 2`` C by default): the
heater is power-limited (30 kW/m^2 moves the fibres by a few degrees per 0.2 s stage), so
commands around ``T_f`` resolve the reachable ones. The environment's rule is part of the
step (:class:`V2Plant` with ``T_max``: the action's round trip, the heater off at
``a = -1``, the interval's mean ambient), so a plan replays in ``smahc/PanelFlutter-v2``
bit for bit.

Objectives: the electrical energy ``a b sum P dt`` (J) or, separately, the heating
``dt sum_k (T_k - T_amb,k)`` (C s, v1's measure, with the plant's temperature of the
laminate). What the oracle assumes, as in v1: the whole episode known (``lambda`` and
``T_amb`` at every control instant), the plant's state exact, safety at the control
instants, the boundary as the truth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from solver.errors import SmahcInputError

__all__ = [
    "DEFAULT_DP",
    "DPResult",
    "OracleV2Controller",
    "V2Plant",
    "episode_from_env",
    "oracle_v2_controller",
    "enumerate_plans",
    "play_plan",
    "solve_dp",
]

OBJECTIVES = ("energy", "heating")


# --------------------------------------------------------------------------------------
# The plant: smahc_env.sma_plant.plant_step, with the recovery model's knots hashed once
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class V2Plant:
    """The v2 actuator (:func:`smahc_env.sma_plant.plant_step`) with a boundary, as the DP
    plays it.

    :meth:`plant_step` is :func:`~smahc_env.sma_plant.plant_step` itself, called with the
    recovery model's knots in tuples that hash once (:func:`solver.sma._pchip`'s cache
    hashes them at every evaluation of the heating kinetics: a third of a step's time);
    ``tests/test_oracle_v2.py`` checks that the two agree bit for bit.

    Attributes
    ----------
    params : smahc_env.sma_plant.PlantParams
    boundary : callable
        ``boundary(T_lam, sigma_r) -> lambda`` (deg C, Pa; floats): the safety rule's
        boundary at the laminate's state (NaN: none, unsafe).
    T_max : float or None
        None: the plant alone (the command as given, the ambient at the interval's start
        held over it). A float: the environment's rule (:class:`smahc_env.env_v2`): the
        command becomes the action ``a`` of :func:`agents.base.action_for_temperature` with
        the interval's starting ambient and ``T_max``, the environment turns ``a`` back into
        its command, switches the heater off at ``a = -1``, and steps the plant with the
        interval's mean ambient; the same operations, so a plan replays bit for bit.
    """

    params: object
    boundary: Callable[[float, float], float]
    T_max: float | None = None
    _params: object = field(default=None, repr=False)

    def __post_init__(self):
        import dataclasses

        object.__setattr__(self, "_params", dataclasses.replace(
            self.params, model=_fast_model(self.params.model)))

    def initial(self, T: float):
        """:func:`smahc_env.sma_plant.plant_initial_state`."""
        from smahc_env.sma_plant import plant_initial_state

        return plant_initial_state(self.params, T)

    @staticmethod
    def temperature(s) -> float:
        """The laminate's temperature ``T_lam`` (deg C): what the boundary and the heating
        in C s see."""
        return float(s.T_lam)

    @staticmethod
    def sigma(s) -> float:
        """Recovery stress (Pa)."""
        return float(s.sma.sigma)

    def lambda_s(self, s) -> float:
        """The boundary at the state."""
        return float(self.boundary(s.T_lam, float(s.sma.sigma)))

    def step(self, s, T_cmd: float, ta0: float, ta1: float, dt: float):
        """One control interval from ambient ``ta0`` to ``ta1`` (deg C): ``(state, power)``
        (power in W, the whole panel), by the rule of :attr:`T_max`."""
        if self.T_max is None:
            return self.plant_step(s, T_cmd, ta0, dt)
        from smahc_env.sma_plant import interval_command

        from .base import action_for_temperature

        x = min(max(action_for_temperature(float(T_cmd), ta0, self.T_max), -1.0), 1.0)
        _, command, ta_h = interval_command(x, ta0, ta1, self.T_max)
        return self.plant_step(s, command, ta_h, dt)

    def plant_step(self, s, T_cmd: float, T_amb: float, dt: float):
        """:func:`~smahc_env.sma_plant.plant_step` itself, on the same parameters with the
        recovery model's knots hashed once (equal values: the same numbers, faster)."""
        from smahc_env.sma_plant import plant_step

        return plant_step(self._params, s, float(T_cmd), float(T_amb), float(dt))


class _HashedTuple(tuple):
    """A tuple that computes its hash once (the knots of the heating kinetics are hashed at
    every evaluation by :func:`solver.sma._pchip`'s cache; equal values, equal results)."""

    __slots__ = ()
    _hashes: dict = {}

    def __hash__(self):
        h = _HashedTuple._hashes.get(id(self))
        if h is None:
            h = _HashedTuple._hashes[id(self)] = tuple.__hash__(self)
        return h


def _fast_model(model):
    """The same :class:`solver.sma.RecoveryModel` (equal fields, so the same numbers) with
    knots that hash once."""
    import dataclasses

    return dataclasses.replace(model, u_knots=_HashedTuple(model.u_knots),
                               xi_knots=_HashedTuple(model.xi_knots))


# --------------------------------------------------------------------------------------
# The dynamic program
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DPResult:
    """The DP's plan and its diagnostics.

    Attributes
    ----------
    feasible : bool
        Some command sequence keeps every control instant safe.
    status : str
        ``"optimal on the grid"`` or why not (the stage at which every node failed).
    T_cmd : ndarray, shape (n,)
        Commands per control interval (deg C); empty if infeasible.
    energy_J, heating_Cs : float
        The plan's electrical energy (J) and heating (C s), from the plant's own step.
    objective : str
        ``"energy"`` or ``"heating"``.
    nodes : ndarray of int, shape (stages + 1,)
        Nodes kept per stage (after aggregation).
    expansions : int
        Plant blocks simulated.
    min_margin : float
        ``min_k (lambda_s,k - lambda_k)`` along the plan (>= 0 when feasible).
    solve_time : float
        Seconds.
    cells : tuple of float
        ``(dT_f, dT_h, d_sigma)`` (deg C, deg C, Pa); zeros: no aggregation.
    hold : int
        Control intervals per stage.
    """

    feasible: bool
    status: str
    T_cmd: np.ndarray
    energy_J: float
    heating_Cs: float
    objective: str
    nodes: np.ndarray
    expansions: int
    min_margin: float
    solve_time: float
    cells: tuple
    hold: int

    def to_dict(self) -> dict:
        return {"feasible": self.feasible, "status": self.status, "energy_J": self.energy_J,
                "heating_Cs": self.heating_Cs, "objective": self.objective,
                "max_nodes": int(self.nodes.max()) if self.nodes.size else 0,
                "expansions": self.expansions, "min_margin": self.min_margin,
                "solve_time": self.solve_time, "cells": list(self.cells), "hold": self.hold}


def _check_episode(lam, T_amb, hold: int):
    lam = np.asarray(lam, dtype=float).ravel()
    ta = np.asarray(T_amb, dtype=float).ravel()
    if lam.size < 2 or lam.size != ta.size:
        raise SmahcInputError("lam", "lambda and T_amb need the same length n + 1 >= 2")
    if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(ta))):
        raise SmahcInputError("lam", "lambda and T_amb must be finite")
    if isinstance(hold, bool) or not isinstance(hold, int) or hold < 1:
        raise SmahcInputError("hold", f"must be an integer >= 1 (got {hold!r})")
    return lam, ta


def _block(plant, s, T_cmd, lam, ta, k0, k1, dt, objective):
    """Play ``T_cmd`` over intervals ``k0 .. k1 - 1``; (state, energy J, heating C s,
    least margin) or None at the first unsafe instant."""
    E = H = 0.0
    worst = math.inf
    for k in range(k0, k1):
        s, P = plant.step(s, T_cmd, float(ta[k]), float(ta[k + 1]), dt)
        ls = plant.lambda_s(s)
        m = ls - lam[k + 1]
        if not m >= 0.0:  # also NaN: no boundary there
            return None
        worst = min(worst, m)
        E += P * dt
        H += dt * (plant.temperature(s) - ta[k + 1])
    return s, E, H, worst


def _stages(n: int, hold: int) -> list[tuple[int, int]]:
    return [(k, min(k + hold, n)) for k in range(0, n, hold)]


def _commands(actions, offsets, s, ta_k: float, T_max: float) -> list[float]:
    """The action set at a state: the absolute commands and the fibre temperature plus each
    offset, clipped to ``[T_amb, T_max]``, deduplicated, ascending."""
    top = max(T_max, ta_k)
    c = [float(a) for a in actions] + [s.T_f + float(o) for o in offsets]
    return sorted({min(max(v, ta_k), top) for v in c})


def solve_dp(plant, s0, lam, T_amb, dt: float, actions: Sequence[float], T_max: float, *,
             offsets: Sequence[float] = (), hold: int = 1,
             cells: tuple[float, float, float] = (0.5, 0.25, 2e6),
             objective: str = "energy", max_nodes: int = 200_000) -> DPResult:
    """The least-``objective`` safe command sequence (module docstring).

    Parameters
    ----------
    plant : LumpedSmaPlant or any object with ``step``, ``lambda_s``, ``temperature``,
        ``sigma`` and ``area`` (the same meanings)
    s0 : PlantState
        State at ``t_0``.
    lam, T_amb : array_like, shape (n + 1,)
        ``lambda`` and the ambient (deg C) at the control instants ``t_0 .. t_n``.
    dt : float
        Control interval (s).
    actions : sequence of float
        Activation temperatures (deg C) to try; each is clipped to ``[T_amb,k, T_max]``.
    T_max : float
        Largest command (deg C).
    offsets : sequence of float
        Commands relative to the node's fibre temperature (deg C), tried too (the heater
        is power-limited: a fibre moves a few degrees per stage, so a grid around it
        resolves the reachable commands better than an absolute one).
    hold : int
        Control intervals per stage (the command held over them).
    cells : (float, float, float)
        Cell widths ``(dT_f, dT_h, d_sigma)`` (deg C, deg C, Pa) of the aggregation; a width
        of 0 keys that coordinate exactly (all zeros: no two distinct states merge, the
        exhaustive search of the action set).
    objective : {"energy", "heating"}
    max_nodes : int
        Refuse a stage with more nodes than this (``SmahcInputError``: a coarser grid).

    Returns
    -------
    DPResult
    """
    if objective not in OBJECTIVES:
        raise SmahcInputError("objective", f"must be one of {OBJECTIVES} (got {objective!r})")
    lam, ta = _check_episode(lam, T_amb, hold)
    if len(cells) != 3 or not all(math.isfinite(c) and c >= 0 for c in cells):
        raise SmahcInputError("cells", f"three finite widths >= 0 (got {cells!r})")
    if not (math.isfinite(dt) and dt > 0):
        raise SmahcInputError("dt", f"must be positive (got {dt!r})")
    n = lam.size - 1
    t0 = time.perf_counter()
    idx = 0 if objective == "energy" else 1

    def key(s):
        f = (s.T_f, s.T_h, plant.sigma(s))
        q = tuple(v / c if c > 0 else v for v, c in zip(f, cells, strict=True))
        q = tuple(math.floor(v) if c > 0 else v for v, c in zip(q, cells, strict=True))
        return (*q, int(s.sma.direction))

    # node: (cost (E, H), worst margin, state, parent index, command)
    layers: list[list[tuple]] = [[((0.0, 0.0), math.inf, s0, -1, math.nan)]]
    counts = [1]
    expansions = 0
    for j, (k0, k1) in enumerate(_stages(n, hold)):
        best: dict = {}
        for i, (cost, worst, s, _, _) in enumerate(layers[-1]):
            for u in _commands(actions, offsets, s, float(ta[k0]), T_max):
                r = _block(plant, s, u, lam, ta, k0, k1, dt, objective)
                expansions += 1
                if r is None:
                    continue
                s1, dE, dH, w = r
                c1 = (cost[0] + dE, cost[1] + dH)
                kk = key(s1)
                old = best.get(kk)
                if old is None or c1[idx] < old[0][idx] or (
                        c1[idx] == old[0][idx] and c1[1 - idx] < old[0][1 - idx]):
                    best[kk] = (c1, min(worst, w), s1, i, u)
        if not best:
            return DPResult(feasible=False, status=f"no safe command at stage {j} "
                            f"(t = {k0 * dt:.3g} s)", T_cmd=np.empty(0), energy_J=math.nan,
                            heating_Cs=math.nan, objective=objective, nodes=np.array(counts),
                            expansions=expansions, min_margin=math.nan,
                            solve_time=time.perf_counter() - t0, cells=tuple(cells),
                            hold=hold)
        if len(best) > max_nodes:
            raise SmahcInputError("cells", f"{len(best)} nodes at stage {j}, above max_nodes "
                                  f"= {max_nodes}: use coarser cells")
        layers.append(list(best.values()))
        counts.append(len(best))
    last = layers[-1]
    ib = min(range(len(last)), key=lambda i: (last[i][0][idx], last[i][0][1 - idx]))
    cmds_stage = []
    i = ib
    for layer in reversed(layers[1:]):
        node = layer[i]
        cmds_stage.append(node[4])
        i = node[3]
    cmds_stage.reverse()
    T_cmd = np.concatenate([np.full(k1 - k0, u) for (k0, k1), u in
                            zip(_stages(n, hold), cmds_stage, strict=True)])
    cost, worst = last[ib][0], last[ib][1]
    return DPResult(feasible=True, status="optimal on the grid", T_cmd=T_cmd,
                    energy_J=float(cost[0]), heating_Cs=float(cost[1]), objective=objective,
                    nodes=np.array(counts), expansions=expansions, min_margin=float(worst),
                    solve_time=time.perf_counter() - t0, cells=tuple(cells), hold=hold)


def play_plan(plant, s0, T_cmd, lam, T_amb, dt: float) -> dict:
    """Replay commands through the plant (one per control interval): ``states`` (n + 1),
    ``power`` (n,), ``energy_J``, ``heating_Cs``, ``margin`` (n,) ``lambda_s - lambda`` at
    ``t_1 .. t_n``, ``safe`` (every margin >= 0)."""
    lam, ta = _check_episode(lam, T_amb, 1)
    u = np.asarray(T_cmd, dtype=float).ravel()
    if u.size != lam.size - 1:
        raise SmahcInputError("T_cmd", f"needs {lam.size - 1} commands (got {u.size})")
    s = s0
    states, P, margin = [s0], np.empty(u.size), np.empty(u.size)
    H = 0.0
    for k in range(u.size):
        s, P[k] = plant.step(s, float(u[k]), float(ta[k]), float(ta[k + 1]), dt)
        states.append(s)
        margin[k] = plant.lambda_s(s) - lam[k + 1]
        H += dt * (plant.temperature(s) - ta[k + 1])
    return {"states": states, "power": P, "energy_J": float(dt * P.sum()),
            "heating_Cs": float(H), "margin": margin,
            "safe": bool(np.all(margin >= 0.0))}


def enumerate_plans(plant, s0, lam, T_amb, dt: float, actions: Sequence[float],
                    T_max: float, *, offsets: Sequence[float] = (), hold: int = 1,
                    objective: str = "energy") -> tuple[float, tuple | None, int]:
    """Brute force: every sequence of the action set over the stages, each sequence played
    from ``s0`` by :func:`play_plan` (one command per interval, independent of the DP's
    bookkeeping). With ``offsets`` the set depends on the state at the stage's start, so
    the sequences are enumerated as a tree (each prefix played to find the next set).
    Returns the least objective (inf if no sequence is safe), its stage commands and the
    number of complete sequences."""
    lam, ta = _check_episode(lam, T_amb, hold)
    n = lam.size - 1
    stages = _stages(n, hold)
    best, arg, count = math.inf, None, 0

    def states_after(seq):
        u = np.concatenate([np.full(k1 - k0, c) for (k0, k1), c in
                            zip(stages[:len(seq)], seq, strict=True)])
        lam_p, ta_p = lam[:u.size + 1], ta[:u.size + 1]
        return play_plan(plant, s0, u, lam_p, ta_p, dt)

    def visit(seq, s):
        nonlocal best, arg, count
        j = len(seq)
        if j == len(stages):
            count += 1
            r = states_after(seq)
            if r["safe"]:
                v = r["energy_J"] if objective == "energy" else r["heating_Cs"]
                if v < best:
                    best, arg = v, tuple(seq)
            return
        for c in _commands(actions, offsets, s, float(ta[stages[j][0]]), T_max):
            nxt = seq + [c]
            visit(nxt, states_after(nxt)["states"][-1])

    visit([], s0)
    return best, arg, count


# --------------------------------------------------------------------------------------
# On the environment
# --------------------------------------------------------------------------------------
#: The DP's settings for the benchmark (docs/benchmark.md, "The v2 oracle", has their
#: convergence): stages of 0.2 s, commands {off, T_max, T_f - 2, T_f, T_f + 2}, cells
#: 2 C x 1 C x 10 MPa.
DEFAULT_DP = {"hold": 20, "offsets": (-2.0, 0.0, 2.0), "cells": (2.0, 1.0, 10e6)}


def episode_from_env(env):
    """``(plant, s0, lam, T_amb, dt, T_max)`` of the episode a v2 environment was just reset
    to: the plant with the environment's rule and boundary (:meth:`PanelFlutterV2Env.lambda_s`),
    its initial plant state, ``lambda`` and the true ambient at the control instants."""
    base = env.unwrapped
    if not hasattr(base, "plant_state") or not hasattr(base, "lambda_s"):
        raise SmahcInputError("env", "the v2 oracle needs smahc/PanelFlutter-v2")
    p = base.params
    core = base.core
    ta = getattr(base, "T_amb_trace", None)
    ta = np.array(base._Tamb if ta is None else ta, dtype=float)
    plant = V2Plant(base.plant, base.lambda_s, T_max=float(p.T_max))
    return (plant, base.plant_state, np.array(core.SC[0, 0], dtype=float), ta,
            float(p.control_dt), float(p.T_max))


class OracleV2Controller:
    """Plays the v2 oracle's plan open-loop (it reads the episode from the environment at
    each reset and solves :func:`solve_dp`).

    Parameters
    ----------
    env : gymnasium.Env
        A ``smahc/PanelFlutter-v2`` environment (the one it is run on).
    objective : {"energy", "heating"}
    name : str
    **dp
        :func:`solve_dp` options (default :data:`DEFAULT_DP`).
    """

    def __init__(self, env, *, objective: str = "energy", name: str = "oracle", **dp):
        self.env = env
        self.objective = objective
        self.dp = {**DEFAULT_DP, **dp}
        self.name = name
        self.env_overrides = {}
        self.result: DPResult | None = None
        self._k = 0

    def reset(self, seed=None, info=None) -> None:
        plant, s0, lam, ta, dt, T_max = episode_from_env(self.env)
        self._ta, self._T_max = ta, T_max
        self.result = solve_dp(plant, s0, lam, ta, dt, [float(ta.min()), T_max], T_max,
                               objective=self.objective, **self.dp)
        self._k = 0

    def act(self, obs, info) -> np.ndarray:
        from .base import action_for_temperature

        r = self.result
        if not r.feasible:  # no safe plan: full heating, the least unsafe guess
            return np.array([1.0], dtype=np.float64)
        k = min(self._k, r.T_cmd.size - 1)
        self._k += 1
        return np.array([action_for_temperature(float(r.T_cmd[k]), float(self._ta[k]),
                                                self._T_max)], dtype=np.float64)


def oracle_v2_controller(env, **kwargs) -> OracleV2Controller:
    """``oracle`` on v2 bound to ``env`` (:class:`OracleV2Controller`)."""
    return OracleV2Controller(env, **kwargs)
