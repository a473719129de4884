r"""The ROM's nonlinear certificate: its limit cycles against full order (issue 32, item 3).

The linear certificate (:mod:`solver.rom.certificate`) checks a ROM's flutter *boundary*
against the FE eigenproblem. This one checks what the ROM predicts past it: at each
certified temperature ``dT`` and each factor ``f`` of the FE damped boundary
``lambda_fe(dT)`` (default 1.1, 1.3, 1.5), the ROM and the full FE model
(:func:`solver.transient.simulate.simulate_full`) are integrated at
``(dT, f lambda_fe)`` with the same step, duration and perturbation size, and their
settled motions compared (:func:`compare_point`):

* the regimes (:data:`solver.rom.simulate.REGIMES`) must be the same;
* for an oscillating regime (``flutter_lco`` or ``chaotic``) the amplitude
  ``lco_amplitude_over_h`` (largest ``|w|/h`` over the nodes and the settled part) must
  differ by at most ``tolerance`` (default :data:`NONLINEAR_TOLERANCE`, 3 %, the issue's)
  and the frequency of ``w(0.75 a, 0.5 b)`` (mean crossings over the settled part) by at
  most ``frequency_tolerance`` (default :data:`FREQUENCY_TOLERANCE`, 2 %).

Enrichment
----------
:func:`nonlinear_certificate` takes a ROM builder ``build(n_modes)`` (the caller's
basis: in-vacuo modes plus its static shapes) and, while a point fails, rebuilds with
``mode_step`` more in-vacuo modes, up to ``max_modes`` (capped by the bending DOFs of
the mesh); the full-order references are computed once. The measured remedy
(docs/validation.md): at large amplitude the membrane stretching couples the flutter
pair to higher bending modes, so more in-vacuo modes bring the amplitude within 3 %
where the default 8 modes miss by 5-13 %. A ROM that still fails at ``max_modes`` is
*flagged* (status ``flagged``; :func:`warn_if_failed` prints one line on stderr).

Result
------
:class:`NonlinearCertificate` (JSON-able: :meth:`~NonlinearCertificate.to_dict`): status
(``passed``: the first ROM held; ``enriched``: a larger one holds; ``flagged``; or
``not_applicable`` when a temperature has no FE damped boundary, or a full-order run did
not end ``ok``: nothing to compare with), the points with their errors, ``N`` and
``n_modes`` before and after, every trial of the enrichment and the seconds spent.

Cache
-----
Full order costs seconds to minutes, so :func:`nonlinear_certificate` keeps its result
as ``nonlinear-<key>.json`` beside the ROM cache (:func:`solver.rom.cache.cache_dir`),
written atomically; ``key`` is the sha256 of the first ROM's key (configuration, basis,
grid, versions), the certified temperatures and every option, :data:`VERSION`, the FE
code fingerprint and the sources of this package and of the ROM's time integration. A
file whose recorded key differs is recomputed. Each full-order reference is cached too
(``full-<key>.json``: the configuration hash, the point, the run options, the code), so
that another certificate of the same panel (other options, another basis) reuses it.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solver.errors import SmahcInputError

__all__ = ["NONLINEAR_TOLERANCE", "FREQUENCY_TOLERANCE", "DEFAULT_FACTORS", "DEFAULT_MAX_MODES",
           "NonlinearCertificate", "full_order_reference", "compare_point",
           "nonlinear_certificate", "warn_if_failed"]

#: allowed relative difference of the ROM's LCO amplitude from the full order's (issue 32)
NONLINEAR_TOLERANCE = 0.03
#: allowed relative difference of the LCO frequency (the family's frequencies agree within
#: 1 % at N = 10, docs/validation.md; 2 % guards against another branch of motion)
FREQUENCY_TOLERANCE = 0.02
#: factors of the FE damped boundary at which the limit cycles are compared
DEFAULT_FACTORS = (1.1, 1.3, 1.5)
#: largest number of in-vacuo modes the enrichment tries (N = 26-27 with the flutter
#: shapes: within 1 % on the family, docs/validation.md)
DEFAULT_MAX_MODES = 24
#: version of the certificate's contents and of its cache file
VERSION = 1
OSCILLATING = ("flutter_lco", "chaotic")
STATUSES = ("passed", "enriched", "flagged", "not_applicable")


def _num(x):
    return float(x) if x is not None and np.isfinite(x) else None


def _rel(a, b):
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)) or b == 0:
        return None
    return float((a - b) / b)


@dataclass(frozen=True)
class NonlinearCertificate:
    """ROM against full order on limit cycles past the boundary (module docstring).

    Attributes
    ----------
    status : str
        One of :data:`STATUSES`.
    passed : bool
        ``status`` is ``passed`` or ``enriched``.
    tolerance, frequency_tolerance : float
        Relative amplitude and frequency tolerances.
    dT : tuple of float
        Certified temperatures (deg C).
    lambda_fe : tuple of float or None
        FE damped boundary at each (None: none).
    factors : tuple of float
    points : tuple of dict
        The final ROM's comparison at every ``(dT, factor)``: :func:`compare_point`.
    N_before, N_after, n_modes_before, n_modes_after : int
        Basis size (all columns) and in-vacuo modes of the first and the final ROM.
    rom_key : str
        Cache key of the final ROM.
    trials : tuple of dict
        Every ROM tried: ``N, n_modes, passed, worst_rel_amp``, and per point
        ``rel_amp`` and ``amp_rom``.
    reasons : tuple of str
        Why the final ROM fails (empty when it passes).
    options : dict
        ``t_end, dt, perturbation, max_modes, mode_step`` (s, s, ``w/h``, -, -).
    seconds_full, seconds_rom : float
        Wall time of the full-order runs and of the ROM builds and runs.
    cached : bool
        Read from the cache file.
    """

    status: str
    passed: bool
    tolerance: float
    frequency_tolerance: float
    dT: tuple
    lambda_fe: tuple
    factors: tuple
    points: tuple
    N_before: int
    N_after: int
    n_modes_before: int
    n_modes_after: int
    rom_key: str
    trials: tuple = ()
    reasons: tuple = ()
    options: dict = field(default_factory=dict)
    seconds_full: float = 0.0
    seconds_rom: float = 0.0
    cached: bool = False

    @property
    def worst_rel_amp(self) -> float | None:
        """Largest ``|rel_amp|`` over the final points (None when none compared)."""
        v = [abs(p["rel_amp"]) for p in self.points if p.get("rel_amp") is not None]
        return max(v) if v else None

    def summary(self) -> str:
        """One line: status, N before/after, the worst amplitude error."""
        w = self.worst_rel_amp
        err = "" if w is None else f", worst LCO amplitude error {100 * w:.2f} %"
        head = (f"nonlinear certificate {self.status}: N = {self.N_before} -> {self.N_after}"
                f"{err} (tolerance {100 * self.tolerance:g} %) at lambda / lambda_fe = "
                f"{', '.join(f'{f:g}' for f in self.factors)}, dT = "
                f"{', '.join(f'{d:g}' for d in self.dT)} C")
        return head + (f": {self.reasons[0]}" if self.reasons else "")

    def to_dict(self) -> dict:
        """JSON-able (the ``nonlinear_certificate`` of ``smahc rom --json``)."""
        return {"version": VERSION, "status": self.status, "passed": self.passed,
                "tolerance": self.tolerance, "frequency_tolerance": self.frequency_tolerance,
                "dT": list(self.dT), "lambda_fe": list(self.lambda_fe),
                "factors": list(self.factors), "points": [dict(p) for p in self.points],
                "N_before": self.N_before, "N_after": self.N_after,
                "n_modes_before": self.n_modes_before, "n_modes_after": self.n_modes_after,
                "rom_key": self.rom_key, "trials": [dict(t) for t in self.trials],
                "reasons": list(self.reasons), "options": dict(self.options),
                "worst_rel_amp": self.worst_rel_amp, "seconds_full": self.seconds_full,
                "seconds_rom": self.seconds_rom, "cached": self.cached}

    @classmethod
    def from_dict(cls, d: dict, cached: bool = False) -> NonlinearCertificate:
        return cls(d["status"], bool(d["passed"]), float(d["tolerance"]),
                   float(d["frequency_tolerance"]), tuple(d["dT"]), tuple(d["lambda_fe"]),
                   tuple(d["factors"]), tuple(d["points"]), int(d["N_before"]),
                   int(d["N_after"]), int(d["n_modes_before"]), int(d["n_modes_after"]),
                   str(d["rom_key"]), tuple(d["trials"]), tuple(d["reasons"]),
                   dict(d["options"]), float(d["seconds_full"]), float(d["seconds_rom"]),
                   cached)


# ----------------------------------------------------------------------------- comparison
def full_order_reference(model, dT: float, lam: float, *, t_end: float = 0.4,
                         dt: float = 1e-4, perturbation: float = 1e-2, solver: str = "banded"
                         ) -> dict:
    """The full-order run a point is compared with (JSON-able).

    :func:`solver.transient.simulate.simulate_full` at ``(dT, lam)`` from the FE static
    state plus a perturbation of ``perturbation h``.

    Returns
    -------
    dict
        ``dT, lam, regime, status, amp, amp075, freq`` (``h``, ``h``, Hz; None when not
        an oscillating regime), ``n_dofs``, ``seconds``, ``notes``, ``diagnostics``.
    """
    from solver.transient.simulate import simulate_full

    t0 = time.perf_counter()
    q = simulate_full(model, dT, lam, t_end=t_end, dt=dt, perturbation=perturbation,
                      solver=solver)
    osc = q.regime in OSCILLATING
    return {"dT": float(dT), "lam": float(lam), "regime": q.regime, "status": q.status,
            "amp": _num(q.lco_amplitude_over_h) if osc else None,
            "amp075": _num(q.lco_amplitude_075) if osc else None,
            "freq": _num(q.frequency_hz) if osc else None, "n_dofs": int(model.n),
            "seconds": time.perf_counter() - t0, "notes": list(q.notes),
            "diagnostics": q.diagnostics}


def compare_point(rom, ref: dict, *, t_end: float = 0.4, dt: float = 1e-4,
                  perturbation: float = 1e-2, tolerance: float = NONLINEAR_TOLERANCE,
                  frequency_tolerance: float = FREQUENCY_TOLERANCE) -> dict:
    """The ROM at the point of a full-order reference (:func:`full_order_reference`).

    Returns
    -------
    dict
        ``dT, lam, N, regime_rom, regime_full, amp_rom, amp_full, rel_amp, amp075_rom,
        amp075_full, freq_rom, freq_full, rel_freq, passed, reason, seconds_rom``.
    """
    from solver.rom.simulate import simulate
    from solver.transient.simulate import dominant_frequency

    t0 = time.perf_counter()
    r = simulate(rom, ref["dT"], ref["lam"], t_end=t_end, dt=dt, perturbation=perturbation)
    osc = r.regime in OSCILLATING
    f_rom = float("nan")
    if osc:
        tail = slice(int(0.7 * len(r.t)), len(r.t))
        f_rom = dominant_frequency(r.t[tail], r.w_075[tail])
    amp = _num(r.lco_amplitude_over_h) if osc else None
    rel_a = _rel(amp, ref["amp"])
    rel_f = _rel(_num(f_rom), ref["freq"])
    reason = ""
    if r.regime != ref["regime"]:
        reason = f"regime {r.regime} (ROM) against {ref['regime']} (full order)"
    elif osc:
        if rel_a is None:
            reason = "no amplitude to compare"
        elif abs(rel_a) > tolerance:
            reason = f"LCO amplitude differs by {100 * rel_a:+.2f} %"
        elif rel_f is None or abs(rel_f) > frequency_tolerance:
            reason = ("no frequency to compare" if rel_f is None
                      else f"LCO frequency differs by {100 * rel_f:+.2f} %")
    return {"dT": ref["dT"], "lam": ref["lam"], "N": int(rom.N), "regime_rom": r.regime,
            "regime_full": ref["regime"], "amp_rom": amp, "amp_full": ref["amp"],
            "rel_amp": rel_a, "amp075_rom": _num(r.lco_amplitude_075) if osc else None,
            "amp075_full": ref["amp075"], "freq_rom": _num(f_rom), "freq_full": ref["freq"],
            "rel_freq": rel_f, "passed": not reason, "reason": reason,
            "seconds_rom": time.perf_counter() - t0}


# ----------------------------------------------------------------------------- cache
def _code_fingerprint() -> str:
    """sha256 of the FE code fingerprint and the sources the comparison runs."""
    from solver.rom.cache import fe_code_fingerprint

    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256(fe_code_fingerprint().encode())
    for p in sorted(list((root / "transient").glob("*.py"))
                    + [root / "rom" / n for n in ("simulate.py", "integrator.py", "newmark.py",
                                                  "static.py", "system.py")]):
        if p.is_file():
            h.update(p.name.encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def _cache_key(rom0, temps, factors, opts) -> str:
    payload = {"version": VERSION, "rom_key": rom0.key, "dT": list(temps),
               "factors": list(factors), "options": opts, "code": _code_fingerprint()}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _reference(model, dT, lam, kw, directory, say):
    """:func:`full_order_reference`, from its own cache file when ``directory`` is set
    (``full-<key>.json``: the configuration hash, the point, the run options, the code)."""
    from solver.config import config_hash
    from solver.io import write_atomic

    path = key = None
    if directory is not None:
        payload = {"version": VERSION, "config": config_hash(model.config), "dT": float(dT),
                   "lam": float(lam).hex(), "run": {k: float(v) for k, v in kw.items()},
                   "code": _code_fingerprint()}
        key = hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()
        path = directory / f"full-{key}.json"
        try:
            d = json.loads(path.read_text())
            if d.get("key") == key:
                return d["reference"], True
        except (OSError, ValueError, KeyError, TypeError):
            pass
    ref = full_order_reference(model, dT, lam, **kw)
    say(f"full order dT = {dT:g}, lambda = {lam:.6g}: {ref['regime']} ({ref['seconds']:.1f} s)")
    if path is not None:
        from solver.io import to_jsonable

        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps({"key": key, "reference": to_jsonable(ref)}))
    return ref, False


def _read_cached(path: Path, key: str):
    try:
        d = json.loads(path.read_text())
        if d.get("key") != key or d.get("version") != VERSION:
            return None
        return NonlinearCertificate.from_dict(d["certificate"], cached=True)
    except (OSError, ValueError, KeyError, TypeError):
        return None


# ----------------------------------------------------------------------------- certificate
def _check(temps, factors, tolerance, frequency_tolerance, max_modes, mode_step, t_end, dt,
           perturbation):
    from solver.errors import real_number

    try:
        temps = [float(x) for x in np.atleast_1d(np.asarray(temps, dtype=float))]
        factors = [float(x) for x in np.atleast_1d(np.asarray(factors, dtype=float))]
    except (TypeError, ValueError):
        raise SmahcInputError("factors", "dT and factors must be numbers") from None
    if not temps or not all(np.isfinite(temps)):
        raise SmahcInputError("dT", "needs at least one finite temperature rise")
    if not factors or not all(np.isfinite(f) and 1.0 < f <= 3.0 for f in factors):
        raise SmahcInputError("factors", f"each factor of the boundary must lie in (1, 3] "
                              f"(got {factors})")
    for name, v in (("tolerance", tolerance), ("frequency_tolerance", frequency_tolerance)):
        v = real_number(name, v, positive=True)
        if v >= 1:
            raise SmahcInputError(name, f"must be in (0, 1) (got {v:g})")
    if not (isinstance(max_modes, int | np.integer) and max_modes >= 1):
        raise SmahcInputError("max_modes", f"must be a positive integer (got {max_modes!r})")
    if not (isinstance(mode_step, int | np.integer) and mode_step >= 1):
        raise SmahcInputError("mode_step", f"must be a positive integer (got {mode_step!r})")
    real_number("t_end", t_end, positive=True)
    real_number("dt", dt, positive=True)
    real_number("perturbation", perturbation, positive=True)
    return temps, factors


def _lambda_fe(rom, model, dT: float):
    """The FE damped boundary at ``dT``: from the ROM's linear certificate when it has the
    temperature, else :func:`solver.rom.basis.fe_boundary`."""
    for e in (rom.certificate or {}).get("entries", []):
        if float(e["dT"]) == float(dT):
            return e["fe"]["lambda_damped"]
    from solver.rom.basis import fe_boundary

    return _num(fe_boundary(model, float(dT)).lambda_cr_damped)


def nonlinear_certificate(model, build, n_modes: int, dT=(0.0,), *, factors=DEFAULT_FACTORS,
                          tolerance: float = NONLINEAR_TOLERANCE,
                          frequency_tolerance: float = FREQUENCY_TOLERANCE,
                          max_modes: int = DEFAULT_MAX_MODES, mode_step: int = 2,
                          t_end: float = 0.4, dt: float = 1e-4, perturbation: float = 1e-2,
                          cache=True, progress=None, final=None):
    """Certify a ROM's limit cycles against full order, enriching its basis while they fail.

    Parameters
    ----------
    model : PanelModel
        The FE model (the full order; the ROMs' mesh). At most
        :data:`solver.transient.newmark.MAX_FULL_ORDER_DOFS` free DOFs.
    build : callable
        ``build(n_modes) -> ReducedModel``: the ROM with that many in-vacuo modes (plus
        the caller's static shapes), reduced from ``model``'s configuration; the trials
        of the enrichment (a ROM on the certified temperatures only is enough: it is
        exact there).
    final : callable, optional
        ``final(n_modes) -> ReducedModel``: the ROM to deliver (e.g. on the whole
        temperature grid, from the ROM cache), built once for the last trial's
        ``n_modes`` and compared again at every point (those are the reported points;
        a failure there flags it). Default: the last trial itself.
    n_modes : int
        In-vacuo modes of the first ROM.
    dT : sequence of float
        Certified temperatures (deg C).
    factors : sequence of float
        Multiples of the FE damped boundary, each in ``(1, 3]``.
    tolerance, frequency_tolerance : float
        Relative amplitude and frequency tolerances.
    max_modes, mode_step : int
        The enrichment: ``mode_step`` more in-vacuo modes a trial, up to ``max_modes``
        (and at most the bending DOFs of the mesh minus 4).
    t_end, dt, perturbation : float
        Every run (ROM and full): duration (s), step (s), initial perturbation (``w/h``).
    cache : bool or path
        True: the ROM cache directory; a path: that directory; False: no file.
    progress : callable, optional
        Called with a line of text after each full-order run and ROM trial.

    Returns
    -------
    rom : ReducedModel
        The final ROM (the first that passes, else the largest tried).
    certificate : NonlinearCertificate
    """
    from solver.io import write_atomic
    from solver.rom.cache import cache_dir
    from solver.transient.newmark import check_full_order_size

    check_full_order_size(model)
    temps, factors = _check(dT, factors, tolerance, frequency_tolerance, max_modes,
                            mode_step, t_end, dt, perturbation)
    say = progress or (lambda s: None)
    top = int(min(max_modes, model.n_b - 4))
    opts = {"t_end": float(t_end), "dt": float(dt), "perturbation": float(perturbation),
            "max_modes": int(max_modes), "mode_step": int(mode_step),
            "tolerance": float(tolerance), "frequency_tolerance": float(frequency_tolerance)}
    rom0 = build(int(n_modes))
    path = directory = None
    if cache is not False and cache is not None:
        directory = cache_dir(None if cache is True else cache)
        key = _cache_key(rom0, temps, factors, opts)
        path = directory / f"nonlinear-{key}.json"
        hit = _read_cached(path, key)
        if hit is not None:
            if final is not None:
                return final(hit.n_modes_after), hit
            return (rom0 if hit.n_modes_after == int(n_modes) else build(hit.n_modes_after),
                    hit)
    lam_fe = [_lambda_fe(rom0, model, d) for d in temps]
    kw = {"t_end": t_end, "dt": dt, "perturbation": perturbation}
    refs, reasons, t_full = [], [], 0.0
    for d, lf in zip(temps, lam_fe, strict=True):
        if lf is None or lf <= 0:
            reasons.append(f"no FE damped boundary at dT = {d:g} C: no limit cycle to compare")
            continue
        for f in factors:
            ref, hit = _reference(model, d, f * lf, kw, directory, say)
            t_full += 0.0 if hit else ref["seconds"]
            if ref["status"] != "ok":
                reasons.append(f"the full-order run at dT = {d:g}, lambda = {f * lf:.6g} "
                               f"ended {ref['status']}: no reference")
            refs.append(ref)
    trials, t_rom = [], 0.0
    rom, m, points = rom0, int(n_modes), []
    status = "not_applicable" if reasons else "flagged"
    while not reasons:
        t0 = time.perf_counter()
        points = [compare_point(rom, ref, tolerance=tolerance,
                                frequency_tolerance=frequency_tolerance, **kw) for ref in refs]
        t_rom += time.perf_counter() - t0
        ok = all(p["passed"] for p in points)
        errs = [p["rel_amp"] for p in points]
        finite = [abs(e) for e in errs if e is not None]
        trials.append({"N": int(rom.N), "n_modes": m, "passed": ok,
                       "worst_rel_amp": max(finite) if finite else None, "rel_amp": errs,
                       "amp_rom": [p["amp_rom"] for p in points]})
        say(f"ROM N = {rom.N}: {'passes' if ok else 'fails'}"
            + (f" (worst amplitude error {100 * max(finite):.2f} %)" if finite else ""))
        if ok:
            status = "passed" if len(trials) == 1 else "enriched"
            break
        if m + mode_step > top:
            break
        m += int(mode_step)
        t0 = time.perf_counter()
        rom = build(m)
        t_rom += time.perf_counter() - t0
    if final is not None and not reasons:
        t0 = time.perf_counter()
        rom = final(m)
        points = [compare_point(rom, ref, tolerance=tolerance,
                                frequency_tolerance=frequency_tolerance, **kw) for ref in refs]
        t_rom += time.perf_counter() - t0
        if status != "flagged" and not all(p["passed"] for p in points):
            status = "flagged"
    if status == "flagged":
        bad = [p for p in points if not p["passed"]]
        reasons = [f"at dT = {p['dT']:g}, lambda = {p['lam']:.6g}: {p['reason']}" for p in bad]
        reasons.append(f"no basis up to {m} in-vacuo modes (N = {rom.N}) holds" if
                       not trials[-1]["passed"] else "the delivered ROM (its whole "
                       "temperature grid) fails where its trial on the certified "
                       "temperatures passed")
    cert = NonlinearCertificate(
        status, status in ("passed", "enriched"), float(tolerance), float(frequency_tolerance),
        tuple(temps), tuple(lam_fe), tuple(factors), tuple(points), int(rom0.N), int(rom.N),
        int(n_modes), m, str(rom.key), tuple(trials), tuple(reasons), opts, t_full, t_rom)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps({"version": VERSION, "key": key,
                                       "certificate": cert.to_dict()}, indent=1))
    return rom, cert


def warn_if_failed(cert: NonlinearCertificate, what: str = "smahc rom") -> None:
    """One line on stderr unless the certificate passed (never silent)."""
    if not cert.passed:
        print(f"{what}: warning: {cert.summary()}", file=sys.stderr)
