"""Helpers of the fuzz, limits and concurrency tests (not a test module).

``run_cli(argv)`` calls :func:`smahc.cli.main` in this process with captured
stdout/stderr; ``check_outcome(...)`` asserts the CLI's robustness property on one run;
``fuzz_settings(n)`` is a hypothesis ``settings`` with ``n`` examples, scaled by
``$SMAHC_FUZZ_SCALE`` (default 1; e.g. 20 for the long run in docs/reliability.md);
``COUNTS`` collects inputs tried per target (printed at the end of the session by
``tests/test_fuzz_*``).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

from hypothesis import HealthCheck, settings

REPO_ROOT = Path(__file__).resolve().parents[1]

#: target -> inputs tried, outcome -> count (ok, error, converge)
COUNTS: dict[str, Counter] = {}

_NOTICE = re.compile(r"^smahc [a-z-]+: (numba is compiling|compiled )")


def fuzz_scale() -> float:
    try:
        return max(0.05, float(os.environ.get("SMAHC_FUZZ_SCALE", "1")))
    except ValueError:
        return 1.0


def fuzz_settings(n: int, **kw) -> settings:
    """``settings`` with ``max(1, round(n * SMAHC_FUZZ_SCALE))`` examples, no deadline."""
    return settings(max_examples=max(1, round(n * fuzz_scale())), deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much,
                                           HealthCheck.function_scoped_fixture], **kw)


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``main(argv)`` in process: ``(exit status, stdout, stderr)``.

    An exception escaping ``main`` is returned as status ``-1`` with its traceback text on
    stderr (so the property fails with the traceback shown).
    """
    from smahc.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except BaseException:
            import traceback

            traceback.print_exc(file=err)
            rc = -1
    return rc, out.getvalue(), err.getvalue()


def _no_nonfinite(text: str) -> None:
    def bad(tok):
        raise AssertionError(f"non-finite JSON token {tok}")

    json.loads(text, parse_constant=bad)


def check_outcome(target: str, argv, rc: int, out: str, err: str, *,
                  files_before: set | None = None, workdir: Path | None = None) -> str:
    """Assert the property on one CLI run and count it under ``target``.

    Works (status 0, with ``--json`` one strict JSON object without NaN/inf) or fails in
    one line (status 2, or 1 for non-convergence) naming the command, ``--json`` stdout
    empty (status 1: empty, or the complete result as one strict JSON object), no
    traceback, and no temporary file (``*.tmp`` of :func:`solver.io.write_atomic`,
    ``*.partial`` of the rerun recorder) left in ``workdir``.
    """
    lines = [ln for ln in err.splitlines() if ln.strip() and not _NOTICE.match(ln)
             and "\r" not in ln]
    assert "Traceback" not in err, f"{argv}: traceback\n{err}"
    assert rc in (0, 1, 2), f"{argv}: exit status {rc}\n{err}"
    if rc == 0:
        outcome = "ok"
        if "--json" in argv:
            _no_nonfinite(out)
    else:
        outcome = "error" if rc == 2 else "converge"
        assert len(lines) == 1, f"{argv}: expected one stderr line, got {lines}"
        assert re.match(r"^smahc( [a-z-]+)?: (error: )?", lines[0]), lines[0]
        if "--json" in argv and out:
            # exit 1 may print the complete result first (docs/reliability.md, "Exit status")
            assert rc == 1, f"{argv}: stdout not empty on failure: {out!r}"
            _no_nonfinite(out)
    if workdir is not None:
        tmp = [p.name for pat in ("*.tmp", "*.partial") for p in Path(workdir).rglob(pat)]
        assert not tmp, f"{argv}: temporary files left: {tmp}"
    COUNTS.setdefault(target, Counter())[outcome] += 1
    return outcome


def run_subprocess(argv: list[str], *, env_extra: dict | None = None, pre: str = "",
                   cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """The real ``smahc`` entry point in a new interpreter; ``pre`` is Python code run
    first (e.g. ``sys.modules['rerun'] = None`` to simulate a missing extra)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO_ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(env_extra or {})
    code = f"import sys\n{pre}\nfrom smahc.cli import main\nsys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *map(str, argv)], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def finite_json(text: str):
    """Parse strict JSON (no NaN/inf)."""
    _no_nonfinite(text)
    return json.loads(text)


def report_counts() -> str:
    rows = [f"{t}: {sum(c.values())} inputs ({', '.join(f'{k} {v}' for k, v in sorted(c.items()))})"
            for t, c in sorted(COUNTS.items())]
    return "\n".join(rows)


__all__ = ["COUNTS", "run_cli", "check_outcome", "fuzz_settings", "run_subprocess",
           "finite_json", "report_counts", "math"]


def write_counts_if_asked() -> None:
    """Append :func:`report_counts` to ``$SMAHC_FUZZ_REPORT`` when it is set."""
    path = os.environ.get("SMAHC_FUZZ_REPORT")
    if path and COUNTS:
        with open(path, "a") as fh:
            fh.write(report_counts() + "\n")
        COUNTS.clear()
