"""Exact equality of two trees' outputs: a move of code that must change no result (issue 35).

::

    python scripts/check_move_equality.py --base TREE_A --branch TREE_B [--work DIR]
        [--only cli,env,agents,rrd,reproduce] [--json]

Each check runs the same thing in both trees (``PYTHONPATH=<tree>``, the interpreter running
this script, each tree with its own fresh ``SMAHC_CACHE_DIR`` and working directory, so
both compute from scratch) and compares the outputs for exact equality after normalising
what legitimately differs between two runs:

``cli``
    the ``--json`` output (and exit status) of every ``smahc`` command on a small case (a
    4 x 4 SMAHC panel, short simulations, a 4 x 4 environment); keys that hold wall times
    (:data:`TIMING_KEYS`) are dropped and the trees' working directories replaced by
    ``<work>``. The command is ``python -m smahc.cli`` in a tree that has ``smahc/cli.py``,
    else ``python -m smahc_env.cli``.
``env``
    the stdout of ``scripts/env_hashes.py`` and ``scripts/rollout_hash.py`` (sha256 of seeded
    rollouts), each tree running its own copy.
``agents``
    ``smahc evaluate`` of the shipped PPO agent and of the oracle on a few seeds of the tiny
    environment (per-episode results, normalised as for ``cli``).
``rrd``
    the ``.rrd`` recordings of ``simulate``, ``flutter``, ``time-map`` and ``evaluate``, read
    back with rerun's reader (``rerun.chunk.RrdReader``): every chunk of the recording and of
    the blueprint, as Python values, with the row ids, the ``log_time`` timeline, the
    recording's start time and the recording and blueprint store ids dropped, and every
    UUID (the blueprint's container and view ids) renamed by its order of appearance.
``reproduce``
    ``smahc reproduce --quick --jobs 1``: its ``results.json`` (timings dropped) and its
    ``report.md`` (the wall times in it replaced by ``<time>``, its section of timings per
    job dropped), the JSON it prints and the names of the figures.
``controls``
    negative controls: the branch runs a slightly different case, and the comparison must
    come out DIFFERENT (the normalisation hides no real difference).

Prints one line per comparison (``EQUAL`` / ``DIFFERENT`` and the first differences) and
exits 1 when any comparison is not as expected. Requires rerun-sdk for ``rrd``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

TINY_TOML = """name = "tiny-smahc"
[panel]
a = 0.381
b = 0.305
h = 0.0013
[laminate]
layup = [0, -45, 45, 90, 90, 45, -45, 0]
material = "graphite_epoxy"
[sma]
volume_fraction = 0.10
prestrain = 0.03
[mesh]
nx = 4
ny = 4
"""
TINY_ENV = json.dumps({"config_overrides": {"mesh.nx": 4, "mesh.ny": 4},
                       "table": {"dT": [0.0, 10.0, 20.0]}, "T_max": 41.0,
                       "episode_time": 1.0})

#: ``smahc`` commands of the ``cli`` check: (name, arguments); ``tiny.toml`` is the 4 x 4
#: SMAHC panel written in the working directory, ``{env}`` the tiny environment's JSON.
CLI_CASES: tuple[tuple[str, list[str]], ...] = (
    ("presets", ["presets"]),
    ("show", ["show", "tiny.toml"]),
    ("laminate", ["laminate", "tiny.toml", "--dT", "40"]),
    ("modes", ["modes", "tiny.toml", "--dT", "10"]),
    ("buckle", ["buckle", "tiny.toml"]),
    ("static", ["static", "tiny.toml", "--dT", "0:60:20"]),
    ("flutter", ["flutter", "tiny.toml", "--dT", "0,10,20"]),
    ("stability-map", ["stability-map", "tiny.toml", "--dT", "0,20", "--lam-max", "1200"]),
    ("sma", ["sma", "tiny.toml", "--T-path", "21:90:10,90:21:-10"]),
    ("simulate", ["simulate", "tiny.toml", "--dT", "0", "--lam", "600", "--t-end", "0.05"]),
    ("simulate-full", ["simulate", "tiny.toml", "--dT", "0", "--lam", "600", "--t-end",
                       "0.01", "--order", "full"]),
    ("validate", ["validate", "tiny.toml", "--dT", "0", "--t-end", "0.2"]),
    ("rom", ["rom", "tiny.toml", "--dT", "0,20"]),
    ("lco", ["lco", "tiny.toml", "--dT", "0", "--lam", "700,900", "--t-end", "0.1"]),
    ("time-map", ["time-map", "tiny.toml", "--dT", "0,20", "--lam", "300,900",
                  "--t-end", "0.05"]),
    ("sweep", ["sweep", "tiny.toml", "--param", "sma.volume_fraction=0.05,0.1", "--dT",
               "0,20", "--out", "sweep.csv", "--serial"]),
    ("evaluate-scheduled", ["evaluate", "--controller", "scheduled", "--episodes", "2",
                            "--seed", "7", "--env", "{env}"]),
    ("benchmark", ["benchmark", "--out", "bench", "--controllers", "none,scheduled",
                   "--episodes", "2", "--seed", "7", "--env", "{env}", "--no-causal-bound"]),
    ("train", ["train", "--algo", "ppo", "--out", "train", "--timesteps", "256", "--seed",
               "3", "--n-envs", "2", "--no-progress", "--serial"]),
    ("compile", ["compile", "--jobs", "1"]),
)
AGENT_CASES: tuple[tuple[str, list[str]], ...] = (
    ("evaluate-ppo-default", ["evaluate", "--controller", "ppo-default", "--episodes", "3",
                              "--seed", "11", "--env", "{env}"]),
    ("evaluate-oracle", ["evaluate", "--controller", "oracle", "--episodes", "3", "--seed",
                         "11", "--env", "{env}"]),
)
RRD_CASES: tuple[tuple[str, list[str]], ...] = (
    ("simulate.rrd", ["simulate", "tiny.toml", "--dT", "0", "--lam", "600", "--t-end",
                      "0.05", "--rrd", "simulate.rrd"]),
    ("flutter.rrd", ["flutter", "tiny.toml", "--dT", "0,20", "--rrd", "flutter.rrd"]),
    ("time-map.rrd", ["time-map", "tiny.toml", "--dT", "0,20", "--lam", "300,900",
                      "--t-end", "0.05", "--rrd", "time-map.rrd", "--rrd-point", "0,900"]),
    ("evaluate.rrd", ["evaluate", "--controller", "scheduled", "--episodes", "1", "--seed",
                      "7", "--env", "{env}", "--rrd", "evaluate.rrd"]),
)

#: keys whose values are wall times or the checkout's commit (dropped before comparing;
#: every key dropped is listed at the end of the run)
TIMING_KEYS = re.compile(r"^(seconds|seconds_\w+|\w+_seconds|wall_time|run_wall_time|"
                         r"solve_time|timings|elapsed|git_commit|git_dirty)$")
DROPPED: set[str] = set()
UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")


# ------------------------------------------------------------------------------- running
class Tree:
    """One tree under comparison: its path, label, working directory and cache."""

    def __init__(self, label: str, path: Path, work: Path):
        self.label, self.path = label, path.resolve()
        self.work = work / label
        if self.work.exists():
            shutil.rmtree(self.work)
        self.work.mkdir(parents=True)
        (self.work / "tiny.toml").write_text(TINY_TOML)
        self.cache = self.work / "cache"
        self.cache.mkdir()
        new = (self.path / "smahc" / "cli.py").exists()
        self.cli = [sys.executable, "-m", "smahc.cli" if new else "smahc_env.cli"]

    def env(self) -> dict:
        env = dict(os.environ)
        env.update(PYTHONPATH=str(self.path), SMAHC_CACHE_DIR=str(self.cache),
                   OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg", PYTHONHASHSEED="0")
        env.pop("SMAHC_BLAS_THREADS", None)
        return env

    def run(self, argv: list[str], timeout: float = 1800) -> subprocess.CompletedProcess:
        return subprocess.run(argv, cwd=self.work, env=self.env(), capture_output=True,
                              text=True, timeout=timeout)

    def smahc(self, args: list[str], timeout: float = 1800) -> subprocess.CompletedProcess:
        return self.run(self.cli + [a.replace("{env}", TINY_ENV) for a in args], timeout)


def normalise(x, works: tuple[tuple[str, str], ...]):
    """``x`` with timing keys dropped, the paths of the trees (``works``: ``(path, label)``
    pairs, longest first) replaced by their labels and floats kept exact (NaN as the string
    ``"nan"``)."""
    if isinstance(x, dict):
        DROPPED.update(str(k) for k in x if TIMING_KEYS.search(str(k)))
        return {k: (_log_times(normalise(v, works)) if k == "log" else normalise(v, works))
                for k, v in sorted(x.items()) if not TIMING_KEYS.search(str(k))}
    if isinstance(x, list | tuple):
        return [normalise(v, works) for v in x]
    if isinstance(x, str):
        for path, label in works:
            x = x.replace(path, label)
        return x
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return x


_SECONDS = re.compile(r"\b\d+(\.\d+)? s\b")


def _log_times(lines):
    """A command's ``log`` lines with their wall times (``0.4 s``) replaced by ``<t> s``."""
    if isinstance(lines, list):
        return [_SECONDS.sub("<t> s", x) if isinstance(x, str) else x for x in lines]
    return lines


def first_differences(a, b, path="", out=None, limit=5):
    """Up to ``limit`` paths where ``a`` and ``b`` differ, with both values."""
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'branch' if k in b else 'base'}")
            else:
                first_differences(a[k], b[k], f"{path}/{k}", out, limit)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (u, v) in enumerate(zip(a, b, strict=True)):
            first_differences(u, v, f"{path}[{i}]", out, limit)
    elif a != b:
        out.append(f"{path}: {str(a)[:120]!r} != {str(b)[:120]!r}")
    return out[:limit]


def _json_out(r: subprocess.CompletedProcess):
    try:
        return json.loads(r.stdout)
    except json.JSONDecodeError:
        return {"stdout_not_json": r.stdout[-500:]}


def _digest(x) -> str:
    return hashlib.sha256(json.dumps(x, sort_keys=True).encode()).hexdigest()[:16]


class Report:
    """The comparisons made: (check, name, command, equal, detail)."""

    def __init__(self):
        self.rows: list[dict] = []

    def add(self, check, name, command, a, b, note="", expect_equal=True):
        equal = a == b
        diff = [] if equal else first_differences(a, b)
        self.rows.append({"check": check, "name": name, "command": command, "equal": equal,
                          "expected": "equal" if expect_equal else "different",
                          "ok": equal == expect_equal,
                          "digest": _digest(a) if equal else None, "differences": diff,
                          "note": note})
        status = "EQUAL    " if equal else "DIFFERENT"
        if not expect_equal:
            status += " (expected)" if not equal else " (a control must differ: FAIL)"
        print(f"{status} {check:10s} {name:22s} {note}", flush=True)
        for d in diff[: 5 if expect_equal else 1]:
            print(f"          {d}", flush=True)


def _both(trees, fn):
    return [fn(t) for t in trees]


def _paths(trees) -> tuple[tuple[str, str], ...]:
    """What :func:`normalise` replaces: each tree's working directory by ``<work>`` and its
    source tree by ``<tree>``, longest first."""
    pairs = [(str(t.work), "<work>") for t in trees] + [(str(t.path), "<tree>") for t in trees]
    return tuple(sorted(pairs, key=lambda p: -len(p[0])))


def check_cli(trees, rep: Report, cases=CLI_CASES, check="cli"):
    works = _paths(trees)
    for name, args in cases:
        t0 = time.perf_counter()
        rs = _both(trees, lambda t, a=args: t.smahc(a + ["--json"]))
        outs = [{"exit": r.returncode, "json": normalise(_json_out(r), works)} for r in rs]
        rep.add(check, name, "smahc " + " ".join(args).replace(TINY_ENV, "'<tiny env>'")
                + " --json", outs[0], outs[1],
                f"exit {rs[0].returncode}/{rs[1].returncode}, "
                f"{time.perf_counter() - t0:.0f} s")
        if name == "sweep":
            files = [normalise((t.work / "sweep.csv").read_text().splitlines()
                               if (t.work / "sweep.csv").exists() else None, works)
                     for t in trees]
            rep.add(check, "sweep.csv", "the file written by smahc sweep", files[0], files[1])
        if name == "benchmark":
            files = [_tree_json(t.work / "bench", works) for t in trees]
            rep.add(check, "benchmark files", "every JSON file under --out", files[0],
                    files[1])


def _tree_json(d: Path, works):
    out = {}
    for p in sorted(d.rglob("*.json")) if d.exists() else []:
        out[str(p.relative_to(d))] = normalise(json.loads(p.read_text()), works)
    return out


def check_env(trees, rep: Report):
    for script in ("env_hashes.py", "rollout_hash.py"):
        t0 = time.perf_counter()
        rs = _both(trees, lambda t, s=script: t.run([sys.executable,
                                                    str(t.path / "scripts" / s), "--cache",
                                                    str(t.cache)]))
        outs = [{"exit": r.returncode, "stdout": r.stdout} for r in rs]
        rep.add("env", script, f"python scripts/{script} --cache DIR", outs[0], outs[1],
                f"{time.perf_counter() - t0:.0f} s")


# ------------------------------------------------------------------------------ recordings
def _chunks(reader, store) -> list[dict]:
    """The chunks of one store as plain values: entity, static flag, row count, columns
    (the row ids, the ``log_time`` timeline and the recording's start time dropped). A UUID
    held as 16 bytes (e.g. ``ViewportBlueprint:root_container``) becomes its string form
    when that string names an entity of the store."""
    chunks = list(reader.stream(store=store))
    named = {u for c in chunks for u in UUID.findall(c.entity_path)}

    def value(v):
        if isinstance(v, bytes):
            return v.hex()
        if (isinstance(v, list) and len(v) == 16
                and all(isinstance(b, int) and 0 <= b < 256 for b in v)
                and str(uuid.UUID(bytes=bytes(v))) in named):
            return str(uuid.UUID(bytes=bytes(v)))
        if isinstance(v, list | tuple):
            return [value(u) for u in v]
        if isinstance(v, dict):
            return {k: value(u) for k, u in v.items()}
        if isinstance(v, float) and math.isnan(v):
            return "nan"
        return v if v is None or isinstance(v, str | int | float | bool) else repr(v)

    out = []
    for c in chunks:
        rb = c.to_record_batch()
        cols = {name: value(rb.column(name).to_pylist()) for name in rb.schema.names
                if name not in ("rerun.controls.RowId", "log_time", "RecordingInfo:start_time")}
        out.append({"entity": c.entity_path, "static": c.is_static, "rows": rb.num_rows,
                    "columns": cols})
    return out


def _rename_uuids(chunks: list[dict], rounds: int = 4) -> list[dict]:
    """``chunks`` with every UUID (the blueprint's view and container ids, random per run)
    renamed by what it names, and sorted: a UUID's signature is the hash of the chunks that
    mention it, its own occurrences masked and the other UUIDs replaced by their signature
    of the previous round (a container is known by its children); UUIDs are then numbered
    in the order of their signatures. The order of the chunks in the file is not compared
    (rerun's batcher does not keep it from run to run)."""
    text = [json.dumps(c, sort_keys=True) for c in chunks]
    ids = sorted({u for t in text for u in UUID.findall(t)})
    sig = dict.fromkeys(ids, "")

    def masked(t: str, me: str, previous: dict[str, str]) -> str:
        return UUID.sub(lambda m: "<self>" if m.group(0) == me else previous[m.group(0)], t)

    for _ in range(rounds):
        sig = {u: hashlib.sha256("\n".join(sorted(masked(t, u, sig) for t in text if u in t))
                                 .encode()).hexdigest()[:16] for u in ids}
    # UUIDs that no content tells apart keep the order of their strings (a tie)
    order = {u: f"<uuid{i}>" for i, u in enumerate(sorted(ids, key=lambda u: (sig[u], u)))}
    renamed = [UUID.sub(lambda m: order[m.group(0)], t) for t in text]
    return [json.loads(t) for t in sorted(renamed)]


def canonical_rrd(path: Path) -> dict:
    """Every chunk of an ``.rrd`` (recordings and blueprints) as normalised Python values:
    the store ids dropped, the UUIDs renamed by content (:func:`_rename_uuids`), the chunks
    sorted."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    out = {}
    for kind, stores in (("recording", reader.recordings()), ("blueprint", reader.blueprints())):
        for i, store in enumerate(stores):
            out[f"{kind}[{i}]"] = {"application_id": store.application_id,
                                   "chunks": _rename_uuids(_chunks(reader, store))}
    return out


def check_rrd(trees, rep: Report):
    for name, args in RRD_CASES:
        t0 = time.perf_counter()
        rs = _both(trees, lambda t, a=args: t.smahc(a + ["--json"]))
        if any(r.returncode != 0 for r in rs):
            rep.add("rrd", name, "smahc " + " ".join(args),
                    {"exit": rs[0].returncode, "err": rs[0].stderr[-300:]},
                    {"exit": rs[1].returncode, "err": rs[1].stderr[-300:]})
            continue
        recs = [canonical_rrd(t.work / name) for t in trees]
        n = sum(len(s["chunks"]) for s in recs[0].values())
        rep.add("rrd", name, "smahc " + " ".join(args).replace(TINY_ENV, "'<tiny env>'"),
                recs[0], recs[1], f"{n} chunks, {time.perf_counter() - t0:.0f} s")


# ------------------------------------------------------------------------------ reproduce
_REPORT_TIME = re.compile(r"(\d+(\.\d+)?\s*(s|min|seconds|minutes)\b|\d{4}-\d\d-\d\dT[\d:.]+Z?)")


def check_reproduce(trees, rep: Report):
    t0 = time.perf_counter()
    args = ["reproduce", "--quick", "--jobs", "1", "--out", "out"]
    rs = _both(trees, lambda t: t.smahc(args + ["--json"], timeout=3600))
    compare_reproduce(trees, rep, rs, f"{time.perf_counter() - t0:.0f} s")


def compare_reproduce(trees, rep: Report, rs, note=""):
    """Compare what ``smahc reproduce`` printed (``rs``; None: not compared) and wrote under
    ``<work>/out``."""
    works = _paths(trees)
    if rs is not None:
        outs = [{"exit": r.returncode, "json": normalise(_json_out(r), works)} for r in rs]
        rep.add("reproduce", "stdout --json", "smahc reproduce --quick --jobs 1 --json",
                outs[0], outs[1], note)
    res = [normalise(json.loads((t.work / "out" / "results.json").read_text()), works)
           if (t.work / "out" / "results.json").exists() else None for t in trees]
    rep.add("reproduce", "results.json", "out/results.json, timings dropped", res[0], res[1])
    reports = []
    for t in trees:
        p = t.work / "out" / "report.md"
        text = p.read_text() if p.exists() else ""
        for path, label in works:
            text = text.replace(path, label)
        # the section of wall times per job (sorted by time): its lines dropped
        text = re.sub(r"(## Timings[^\n]*\n)(.*?)(?=\n## |\Z)", r"\1<timings>\n", text,
                      flags=re.S)
        reports.append([_REPORT_TIME.sub("<time>", line) if re.search(
            r"wall|took|time|seconds|minutes|computation", line, re.I) else line
            for line in text.splitlines()])
    rep.add("reproduce", "report.md", "out/report.md, wall-time lines normalised",
            reports[0], reports[1])
    figs = [sorted(p.name for p in (t.work / "out").glob("*.png")) for t in trees]
    rep.add("reproduce", "figure files", "the names of out/*.png", figs[0], figs[1])


def check_controls(trees, rep: Report):
    """Negative controls: the normalisation does not hide a real difference. The branch
    runs a slightly different case (``lambda`` 601 instead of 600, ``dT`` 21 instead of 20);
    each comparison must come out DIFFERENT."""
    works = _paths(trees)
    base, branch = trees
    a = base.smahc(["flutter", "tiny.toml", "--dT", "0,10,20", "--json"])
    b = branch.smahc(["flutter", "tiny.toml", "--dT", "0,10,21", "--json"])
    rep.add("control", "flutter dT 20 vs 21", "smahc flutter tiny.toml --dT 0,10,20 | 0,10,21",
            normalise(_json_out(a), works), normalise(_json_out(b), works),
            expect_equal=False)
    for t, lam in ((base, "600"), (branch, "601")):
        t.smahc(["simulate", "tiny.toml", "--dT", "0", "--lam", lam, "--t-end", "0.05",
                 "--rrd", "control.rrd", "--json"])
    rep.add("control", "simulate.rrd lam 600 vs 601", "smahc simulate ... --rrd (lam 600 | 601)",
            canonical_rrd(base.work / "control.rrd"), canonical_rrd(branch.work / "control.rrd"),
            expect_equal=False)


CHECKS = {"cli": check_cli, "env": check_env,
          "agents": lambda trees, rep: check_cli(trees, rep, AGENT_CASES, "agents"),
          "rrd": check_rrd, "reproduce": check_reproduce, "controls": check_controls}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, type=Path, help="the tree before the change")
    ap.add_argument("--branch", required=True, type=Path, help="the tree after it")
    ap.add_argument("--work", type=Path, default=None,
                    help="working directory (default: a new temporary one)")
    ap.add_argument("--only", default=",".join(CHECKS),
                    help=f"comma-separated checks among {','.join(CHECKS)}")
    ap.add_argument("--json", default=None, help="also write the comparisons to this file")
    args = ap.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="smahc-equality-"))
    only = [c for c in args.only.split(",") if c]
    unknown = sorted(set(only) - set(CHECKS))
    if unknown:
        ap.error(f"unknown checks {unknown}")
    trees = [Tree("base", args.base, work), Tree("branch", args.branch, work)]
    print(f"base {trees[0].path}  branch {trees[1].path}  work {work}", flush=True)
    rep = Report()
    for name in only:
        CHECKS[name](trees, rep)
    print("keys dropped as wall times or commits:", ", ".join(sorted(DROPPED)) or "none")
    n_bad = sum(not r["ok"] for r in rep.rows)
    n_eq = sum(r["equal"] for r in rep.rows)
    print(f"{n_eq} equal, {len(rep.rows) - n_eq} different; {n_bad} not as expected",
          flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rep.rows, indent=1) + "\n")
    return 1 if n_bad else 0


if __name__ == "__main__":
    sys.exit(main())
