r"""The flutter-suppression benchmark: several controllers on the same seeds, a table, plots.

``benchmark(["none", "scheduled", "ppo-default"], out_dir="out/bench")`` (or ``smahc
benchmark``) runs :func:`agents.evaluate.evaluate` for every controller on episodes
``seed .. seed + episodes - 1`` (paired: the same scenarios and perturbations), with the
oracle's heating of each episode, and writes ``benchmark.md`` (:func:`markdown_table` of
the summaries, with the definitions), ``benchmark.json`` (summaries and per-episode
results), three figures of the first episode (``temperature.png`` with the oracle's
trajectory, ``lambda.png``, ``amplitude.png``) and, with ``rrd``, one rerun recording of
every controller's first episode side by side.

Why a module of its own: the evaluation (:mod:`agents.evaluate`: episodes, metrics, the
controller names) is what training, the CLI and the tests use; the benchmark is its
report (markdown, JSON, matplotlib, rerun), one layer up. matplotlib and rerun are
imported only inside the functions that draw or record.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from solver.errors import SmahcInputError

from .evaluate import (
    DEFAULT_EVAL_SEED,
    EvaluationResult,
    FlutterCriteria,
    controller_names,
    evaluate,
)

__all__ = [
    "benchmark",
    "default_benchmark_controllers",
    "markdown_table",
]


#: the benchmark table's row of :mod:`agents.causal_bound` (not a controller)
CAUSAL_BOUND_ROW = "causal bound"

_TABLE_COLUMNS = (
    ("flutter_free_fraction", "flutter-free", "{:.2f}"),
    ("flutter_free_ci95", "95 % CI", "[{:.2f}, {:.2f}]"),
    ("mean_amplitude_over_h", "mean A/h", "{:.3g}"),
    ("max_amplitude_over_h", "max A/h", "{:.3g}"),
    ("heating_energy", "heating (C s)", "{:.1f}"),
    ("heating_over_oracle", "heating / oracle", "{:.2f}"),
    ("heating_over_oracle_ci95", "mean's 95 % CI", "[{:.2f}, {:.2f}]"),
    ("heating_over_oracle_range95", "95 % of episodes", "[{:.2f}, {:.2f}]"),
    ("time_beyond_lambda_cr", "beyond lambda_cr (s)", "{:.3f}"),
)


def default_benchmark_controllers() -> tuple[str, ...]:
    """``none``, ``max``, ``scheduled``, ``feedback`` and the shipped agents present."""
    return controller_names()


def markdown_table(summaries: Mapping[str, dict]) -> str:
    """A markdown table of evaluation summaries (one row per controller)."""
    head = "| controller | " + " | ".join(c[1] for c in _TABLE_COLUMNS) + " | ends |"
    sep = "|---|" + "---:|" * len(_TABLE_COLUMNS) + "---|"
    rows = [head, sep]
    for name, s in summaries.items():
        cells = []
        for key, _, fmt in _TABLE_COLUMNS:
            v = s.get(key)
            if isinstance(v, list | tuple):
                bad = any(not isinstance(x, int | float) or math.isnan(x) for x in v)
                cells.append("n/a" if bad else fmt.format(*v))
                continue
            cells.append("n/a" if v is None or (isinstance(v, float) and math.isnan(v))
                         else fmt.format(v))
        ends = ", ".join(f"{k} {v}" for k, v in sorted(s.get("ends", {}).items()))
        label = name if not s.get("randomization") else \
            f"{name} (randomised: {s['randomization']})"
        rows.append(f"| {label} | " + " | ".join(cells) + f" | {ends} |")
    return "\n".join(rows)


def _bound_notes(bound: dict) -> list[str]:
    """What the ``causal bound`` row leaves out (:func:`agents.causal_bound.evaluate_bound`):
    one sentence if some episodes admit no safe causal controller or no safe oracle."""
    n = bound["episodes"]
    n_oracle = n - bound["feasible_episodes"]
    n_causal = bound["causally_infeasible_episodes"]
    if not (n_oracle or n_causal):
        return []
    return [f"{CAUSAL_BOUND_ROW}: over {n - n_oracle - n_causal} of {n} episodes; on "
            f"{n_causal} no causal controller can keep lambda <= lambda_cr against every "
            "flight the scenario could still draw (a thermal lag slower than the panel's "
            f"critical lag, agents.causal_bound.critical_lag), on {n_oracle} not even the "
            "oracle, which knows the flight"]


def _plots(results: Mapping[str, EvaluationResult], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = {n: r.episodes[0].traces for n, r in results.items()
             if r.episodes and r.episodes[0].traces is not None}
    if not first:
        return []
    seed = next(iter(results.values())).seed
    files = []
    fig, ax = plt.subplots(figsize=(8, 4.5))
    amb = None
    for n, tr in first.items():
        if n == "oracle":
            continue
        ax.plot(tr["t"], tr["T"], label=f"T, {n}")
        amb = tr
    otr = next((r.episodes[0].oracle_traces for r in results.values()
                if r.episodes and r.episodes[0].oracle_traces is not None), None)
    if otr is not None:
        ax.plot(otr["t"], otr["T"], color="k", lw=2.2, alpha=0.8,
                label="T, oracle (least safe heating)")
    if amb is not None:
        ax.plot(amb["t"], amb["T_amb"], "k--", lw=1, label="T_amb")
    ax.set(xlabel="t (s)", ylabel="temperature (C)",
           title=f"Panel temperature, episode seed {seed}")
    files.append(_save_figure(plt, fig, ax, out / "temperature.png"))

    fig, ax = plt.subplots(figsize=(8, 4.5))
    lam = next(iter(first.values()))
    ax.plot(lam["t"], lam["lambda"], "k", lw=2, label="lambda (flight)")
    for n, tr in first.items():
        ax.plot(tr["t"], tr["lambda_cr"], label=f"lambda_cr(T), {n}")
    ax.set(xlabel="t (s)", ylabel="nondimensional dynamic pressure",
           title=f"lambda and the boundary lambda_cr(T(t)), episode seed {seed}")
    files.append(_save_figure(plt, fig, ax, out / "lambda.png"))

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for n, tr in first.items():
        ax.semilogy(tr["t"], np.maximum(tr["amplitude"], 1e-12), label=n)
    thr = next(iter(results.values())).criteria.amplitude_threshold
    ax.axhline(thr, color="k", ls="--", lw=1, label=f"threshold {thr:g} h")
    ax.set(xlabel="t (s)", ylabel="sensor amplitude about static state, A/h",
           title=f"Amplitude, episode seed {seed}", ylim=(1e-12, 10))
    files.append(_save_figure(plt, fig, ax, out / "amplitude.png"))
    return files


def _save_figure(plt, fig, ax, path) -> str:
    """Legend, grid and layout of a benchmark figure; written to ``path`` and closed."""
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(str(path), dpi=110)
    plt.close(fig)
    return str(path)


def benchmark(controllers=None, *, out_dir, episodes: int = 20,
              seed: int = DEFAULT_EVAL_SEED, env_kwargs: Mapping | None = None,
              criteria: FlutterCriteria | None = None, progress: bool = False,
              rrd=None, env_id: str | None = None, causal_bound: bool = True) -> dict:
    """Evaluate several controllers on the same seeds; write a table, JSON and plots.

    Parameters
    ----------
    controllers : sequence, optional
        Names / paths / controllers; default :func:`default_benchmark_controllers`.
    out_dir : str or Path
        Receives ``benchmark.md``, ``benchmark.json``, ``temperature.png``,
        ``lambda.png`` (``lambda`` and ``lambda_cr(T(t))``), ``amplitude.png`` (first
        episode of each controller).
    episodes, seed, env_kwargs, criteria, progress, env_id
        As :func:`evaluate`. Every controller's heating is also given as a ratio to the
        oracle's on the same episode (:mod:`agents.oracle`); ``temperature.png`` shows the
        oracle's trajectory of the first episode beside each controller's.
    rrd : str or Path, optional
        Directory: ``rrd/benchmark.rrd`` records the first episode (seed ``seed``) of every
        controller, each under ``<controller>/``, side by side in one viewer
        (:meth:`smahc_env.viz.PanelRecorder.child`).

    Returns
    -------
    dict
        ``{"controllers": {name: summary}, "table", "files", "episodes", "seed"}``.
    """
    from solver.io import dumps_json, write_atomic

    out = Path(out_dir)
    rec = _benchmark_recorder(rrd)  # checks rrd before anything is written
    out.mkdir(parents=True, exist_ok=True)
    names = list(controllers) if controllers else list(default_benchmark_controllers())
    results: dict[str, EvaluationResult] = {}
    try:
        for c in names:
            sub = None if rec is None else rec.child(re.sub(r"[^A-Za-z0-9_.\-]", "_", str(c)))
            r = evaluate(c, episodes=episodes, seed=seed, env_kwargs=env_kwargs,
                         criteria=criteria, keep_traces=True, progress=progress, rrd=sub,
                         env_id=env_id)
            results[r.controller] = r
        if rec is not None:
            rec.send_default_blueprint(kind="batch", timeline="time")
            rec.close()
    except BaseException:
        if rec is not None:
            rec.abort()
        raise
    summaries = {n: r.summary() for n, r in results.items()}
    bound = None
    if causal_bound:
        from .causal_bound import evaluate_bound

        bound = evaluate_bound(episodes=episodes, seed=seed, env_kwargs=env_kwargs,
                               env_id=env_id, progress=progress)
    bound_summary = None if bound is None else {k: v for k, v in bound.items()
                                                if k != "per_episode"}
    notes = [] if bound is None else _bound_notes(bound)
    crit = criteria or FlutterCriteria()
    table = markdown_table(summaries if bound is None
                           else {**summaries, CAUSAL_BOUND_ROW: bound_summary})
    from smahc_env import DEFAULT_ENV_ID

    eid = env_id or DEFAULT_ENV_ID
    from .evaluate import randomization_label

    rz = randomization_label(env_kwargs)
    rz_text = "" if rz is None else (
        f" Domain randomisation `{rz}` (smahc_env.disturbance): every episode draws its "
        "thermal lag, `T_amb` offset and panel (`V_s`, prestrain); the oracle knows the "
        "episode's panel, the other controllers only the nominal one.")
    md = (f"# Flutter-suppression benchmark\n\n{episodes} episodes, seeds {seed}.."
          f"{seed + episodes - 1}, `{eid}`, parameters "
          f"{dict(env_kwargs or {}) or 'default'}.{rz_text}\n\n"
          f"{table}\n\nflutter-free: not terminated and sensor amplitude about the static "
          f"state below {crit.amplitude_threshold:g} h after {crit.transient:g} s; heating: "
          "integral of (T - T_amb) dt (C s); beyond lambda_cr: time with lambda > "
          "lambda_cr(T(t)) (s); means over episodes (max A/h: the largest); 95 % CI of "
          "the flutter-free fraction: Wilson; heating / oracle: mean of the per-episode "
          "ratios to the oracle's least safe heating (agents.oracle), the mean's 95 % "
          "percentile bootstrap interval (fixed seed) and the 2.5-97.5 percentiles of the "
          "episodes."
          + (f" {CAUSAL_BOUND_ROW}: not a controller; no causal controller that keeps "
             "lambda <= lambda_cr at every instant of every episode the scenario can draw "
             "heats less on these episodes (agents.causal_bound)." if bound else "")
          + "".join(f"\n\n**{n}**" for n in notes) + "\n")
    write_atomic(out / "benchmark.md", md)
    files = [str(out / "benchmark.md"), str(out / "benchmark.json")] + _plots(results, out)
    payload = {"controllers": summaries, "episodes": episodes, "seed": seed, "env_id": eid,
               "randomization": rz,
               "env_kwargs": dict(env_kwargs or {}), "table": table, "files": files,
               "per_episode": {n: [e.to_dict() for e in r.episodes]
                               for n, r in results.items()}}
    if bound is not None:
        payload["causal_bound"] = bound_summary
        payload["notes"] = notes
        payload["per_episode"][CAUSAL_BOUND_ROW] = bound["per_episode"]
    if rec is not None:
        payload["rrd"] = str(rec.path)
    write_atomic(out / "benchmark.json", dumps_json(payload, indent=1))
    payload.pop("per_episode")
    return payload


def _benchmark_recorder(rrd):
    """``PanelRecorder`` at ``rrd/benchmark.rrd`` (the directory is created), or None."""
    if rrd is None:
        return None
    from smahc_env.viz import PanelRecorder

    d = Path(rrd)
    if d.exists() and not d.is_dir():
        raise SmahcInputError("rrd", f"{d} is not a directory")
    d.mkdir(parents=True, exist_ok=True)
    return PanelRecorder(d / "benchmark.rrd", application_id="smahc-benchmark")
