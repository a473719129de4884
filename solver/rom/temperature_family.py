r"""A family of certified ROMs over a temperature range (issue 31: "the certified ROM at
that ``dT``, a family over ``dT``, built once, cached").

One ROM certified at every temperature of a wide range can fail its certificate where a
ROM certified over part of the range passes: the certificate's enrichment
(:func:`solver.rom.reduce.build_reduced_model`) adds the FE flutter and aerostatic shapes
of each failing temperature, three columns a temperature, until the basis reaches
``max_basis``; over many failing temperatures it runs out of room first.

Rule (:func:`rom_family`)
-------------------------
Start with one range holding every requested temperature (sorted). Build its ROM
(:func:`solver.rom.time_map.time_map_rom`: one :func:`~solver.rom.reduce.reduce_model`
call, the certificate at every temperature of the range, disk-cached under a key that
holds those temperatures). If the certificate passes, the range is a member. If it fails
and the range holds more than one temperature, bisect it by count (the lower part takes
the first ``ceil(n / 2)`` temperatures) and apply the rule to each part. A single
temperature whose ROM still fails is a member too, *flagged* (:attr:`FamilyMember.flagged`):
its ROM is the best the enrichment built (the largest basis), it is used, and what is
computed with it is reported apart from the certified points.

Every member's ROM has the same coefficient grid (the one :func:`time_map_rom` sets for
the whole range), so its static continuation from ``dT = 0`` is the same as a single
ROM's; only the basis differs. The members share the FE model, hence the process memo of
the FE flutter boundaries (:func:`solver.rom.basis.fe_boundary`): a temperature's FE
boundary is computed once however often its range is bisected.
"""

from __future__ import annotations

import contextlib
import io
import sys
from dataclasses import dataclass

import numpy as np

from solver.errors import SmahcInputError

__all__ = ["FamilyMember", "RomFamily", "rom_family", "warn_if_flagged"]


@dataclass(frozen=True)
class FamilyMember:
    """One ROM of a :class:`RomFamily` and the temperatures it serves.

    Attributes
    ----------
    dT : tuple of float
        The map temperatures (deg C, sorted) it was certified at and serves.
    rom : ReducedModel
    passed : bool
        Its certificate passed at every temperature of ``dT``.
    """

    dT: tuple
    rom: object
    passed: bool

    @property
    def dT_lo(self) -> float:
        return float(self.dT[0])

    @property
    def dT_hi(self) -> float:
        return float(self.dT[-1])

    @property
    def N(self) -> int:
        return int(self.rom.N)

    @property
    def flagged(self) -> bool:
        """A single temperature whose ROM cannot be certified (the rule's end)."""
        return (not self.passed) and len(self.dT) == 1

    def failing_dT(self) -> list[float]:
        """Temperatures at which the stored certificate failed."""
        return [float(e["dT"]) for e in (self.rom.certificate or {}).get("entries", ())
                if not e.get("passed", False)]

    def to_dict(self) -> dict:
        cert = self.rom.certificate or {}
        return {"dT_lo": self.dT_lo, "dT_hi": self.dT_hi, "dT": [float(x) for x in self.dT],
                "N": self.N, "certificate_passed": bool(self.passed),
                "worst_rel_diff": cert.get("worst_rel_diff"),
                "failing_dT": self.failing_dT(), "flagged": bool(self.flagged),
                "rom_key": self.rom.key}


@dataclass(frozen=True)
class RomFamily:
    """Certified ROMs over contiguous sub-ranges of the map temperatures.

    Attributes
    ----------
    members : tuple of FamilyMember
        In increasing ``dT``; their ``dT`` sets partition the requested temperatures.
    builds : int
        ROMs built or loaded on the way (the members and the ranges that were bisected).
    rule : str
        The bisection rule, stated.
    """

    members: tuple
    builds: int
    rule: str = ("one ROM per range, certified at every map temperature of the range; a "
                 "range whose certificate fails is bisected by count (lower part: the first "
                 "ceil(n/2) temperatures); a single temperature that still fails is a "
                 "flagged member")

    @property
    def passed(self) -> bool:
        """Every member's certificate passed."""
        return all(m.passed for m in self.members)

    @property
    def flagged(self) -> tuple:
        return tuple(m for m in self.members if m.flagged)

    @property
    def dT(self) -> np.ndarray:
        return np.array([d for m in self.members for d in m.dT], dtype=float)

    def member_index(self, dT: float) -> int:
        """Index of the member serving ``dT``: the one certified at it, else the one whose
        ``[dT_lo, dT_hi]`` holds it, else the nearest range.

        Raises
        ------
        SmahcInputError
            ``dT`` not finite.
        """
        dT = float(dT)
        if not np.isfinite(dT):
            raise SmahcInputError("dT", f"must be finite (got {dT!r})")
        for i, m in enumerate(self.members):
            if dT in m.dT:
                return i
        for i, m in enumerate(self.members):
            if m.dT_lo <= dT <= m.dT_hi:
                return i
        dist = [min(abs(dT - m.dT_lo), abs(dT - m.dT_hi)) for m in self.members]
        return int(np.argmin(dist))

    def rom_at(self, dT: float):
        """The ROM serving ``dT`` (:meth:`member_index`)."""
        return self.members[self.member_index(dT)].rom

    def to_dict(self) -> list[dict]:
        return [m.to_dict() for m in self.members]


def rom_family(config, dTs, n_modes: int = 8, *, cache=True, max_basis: int | None = None,
               dT_grid=None, warn: bool = True) -> RomFamily:
    """Build (or load from the cache) the certified ROM family over ``dTs`` (module rule).

    Parameters
    ----------
    config : PanelConfig or str or PanelModel
    dTs : array_like
        Map temperatures (deg C); duplicates are dropped.
    n_modes : int
        In-vacuo modes requested of every member (the enrichment may add more).
    cache : bool or path
        As :func:`solver.rom.reduce.reduce_model`.
    max_basis : int, optional
        Largest basis of the enrichment (default
        :data:`solver.rom.reduce.DEFAULT_MAX_BASIS`).
    dT_grid : array_like, optional
        Coefficient grid of every member (default: :func:`time_map_rom`'s).
    warn : bool
        Print one line on stderr per flagged member (:func:`warn_if_flagged`). The
        certificates of bisected ranges are not warned about: their failure is what the
        rule resolves.

    Returns
    -------
    RomFamily
    """
    from solver.model import PanelModel, build_model
    from solver.rom.time_map import time_map_rom

    temps = sorted({float(x) for x in np.asarray(dTs, dtype=float).ravel()})
    if not temps or not all(np.isfinite(temps)):
        raise SmahcInputError("--dT", "must be a non-empty list of finite temperatures")
    model = config
    if not isinstance(model, PanelModel):
        cfg = config
        if isinstance(cfg, str):
            from solver.config import load_config

            cfg = load_config(cfg)
        model = build_model(cfg)
    kw = {} if max_basis is None else {"max_basis": int(max_basis)}
    members: list[FamilyMember] = []
    builds = [0]

    def build(rng: list[float]) -> None:
        with contextlib.redirect_stderr(io.StringIO()):
            # a failing range's warning is not the family's: the rule resolves it
            rom = time_map_rom(model, temps, n_modes, cache=cache, certify_dT=rng,
                               dT_grid=dT_grid, **kw)
        builds[0] += 1
        passed = bool((rom.certificate or {}).get("passed", False))
        if passed or len(rng) == 1:
            members.append(FamilyMember(tuple(rng), rom, passed))
            return
        h = (len(rng) + 1) // 2
        build(rng[:h])
        build(rng[h:])

    build(temps)
    fam = RomFamily(tuple(members), builds[0])
    if warn:
        warn_if_flagged(fam)
    return fam


def warn_if_flagged(family: RomFamily, what: str = "smahc rom family") -> None:
    """One line on stderr per flagged member (a temperature no ROM could be certified at)."""
    for m in family.flagged:
        cert = m.rom.certificate or {}
        w = cert.get("worst_rel_diff")
        print(f"{what}: warning: no ROM certified at dT = {m.dT_lo:g} C (N = {m.N}, "
              f"worst |lambda_rom - lambda_fe| / lambda_fe = "
              f"{'n/a' if w is None else f'{100 * w:.3g} %'}): its points are reported "
              "apart from the certified ones", file=sys.stderr)
