"""Fuzz: the CLI tells valid input from invalid (issue 30).

Two properties, on random command lines of the FE and ROM commands:

- **Inside the documented domain every command succeeds.** Panels drawn inside the
  domain of docs/configuration.md (thin: ``min(a, b) / h >= 100``; shallow:
  ``H / min(a, b) <= 0.02``; ``V_s < 0.15``) on a 4 x 4 mesh, ``dT`` inside the ROM's
  temperature grid, ``lambda`` below every fold of these panels, and the options users
  combine (``--json``, ``--plot``, ``--csv``, ``--rrd``, ``--complete``, ``--criterion``):
  exit status 0 and one strict JSON object (no NaN or inf), every file asked for written.
- **Outside it, one line.** The same command line with exactly one value made invalid
  (a non-finite or out-of-range number, an unknown choice, a directory that does not
  exist) ends with exit status 2 and one stderr line that names that option.

The general robustness property (any junk: works or one line, never a traceback) is
``tests/test_fuzz_cli.py``; this file says which of the two outcomes is right.
"""

from __future__ import annotations

import json

import pytest
from fuzz_support import check_outcome, fuzz_settings, run_cli, write_counts_if_asked
from hypothesis import given
from hypothesis import strategies as st

pytestmark = pytest.mark.fuzz

LAYUPS = ("[0, 90, 90, 0]", "[0, -45, 45, 90, 90, 45, -45, 0]", "[45, -45, -45, 45]")


@st.composite
def panels(draw) -> str:
    """A TOML panel inside the documented domain (4 x 4 bilinear mesh)."""
    a = draw(st.floats(0.2, 0.5))
    b = draw(st.floats(0.2, 0.5))
    h = draw(st.floats(0.0008, 0.002))
    rise = draw(st.sampled_from([0.0, 0.0, 1.0, 2.0]))
    vs = draw(st.sampled_from([0.0, 0.05, 0.1]))
    layup = draw(st.sampled_from(LAYUPS))
    bc = draw(st.sampled_from(["clamped", "simply_supported"]))
    return (f'name = "domain"\n[panel]\na = {a:.4f}\nb = {b:.4f}\nh = {h:.6f}\n'
            f'H_over_h = {rise}\nboundary = "{bc}"\n[laminate]\nlayup = {layup}\n'
            f'[sma]\nvolume_fraction = {vs}\n'
            '[mesh]\nnx = 4\nny = 4\nmembrane = "bilinear"\ngauss = 3\n')


def _dT(draw, lo=-10.0, hi=80.0) -> str:
    return f"{draw(st.floats(lo, hi)):.2f}"


@st.composite
def valid_lines(draw, cmd: str, tmp) -> list[str]:
    """A valid ``smahc CMD`` command line and the files it must write."""
    path = tmp / f"p{draw(st.integers(0, 10**9))}.toml"
    path.write_text(draw(panels()))
    argv = [cmd, str(path)]
    files = []

    def out(opt, suffix):
        f = tmp / f"o{draw(st.integers(0, 10**9))}{suffix}"
        argv.extend([opt, str(f)])
        files.append(f)

    if cmd == "laminate":
        argv += ["--dT", _dT(draw)]
    elif cmd == "modes":
        argv += ["--dT", _dT(draw, 0, 15), "--lam", f"{draw(st.floats(0, 100)):.1f}"]
    elif cmd == "static":
        lo = draw(st.floats(0, 30))
        argv += ["--dT", f"{lo:.1f}:{lo + 20:.1f}:10"]
    elif cmd == "flutter":
        argv += ["--dT", ",".join(_dT(draw) for _ in range(draw(st.integers(1, 2))))]
        argv += ["--criterion", draw(st.sampled_from(["damped", "coalescence"]))]
        if draw(st.booleans()):
            argv.append("--complete")
        if draw(st.booleans()):
            out("--csv", ".csv")
    elif cmd == "stability-map":
        argv += ["--dT", f"{draw(st.floats(0, 20)):.1f}", "--lam-max", "900"]
        argv += ["--criterion", draw(st.sampled_from(["damped", "coalescence"]))]
        if draw(st.booleans()):
            out("--plot", ".png")
    elif cmd in ("simulate", "validate", "rom", "lco"):
        argv += ["--dT", _dT(draw), "--modes", str(draw(st.integers(3, 6)))]
        if cmd == "simulate":
            argv += ["--lam", f"{draw(st.floats(0, 1500)):.1f}", "--t-end", "0.03"]
            if draw(st.booleans()):
                out("--plot", ".png")
            if draw(st.booleans()):
                out("--rrd", ".rrd")
        elif cmd == "lco":
            lam = draw(st.floats(100, 1200))
            argv += ["--lam", f"{lam:.1f},{lam + 100:.1f}", "--t-end", "0.03"]
    argv.append("--json")
    return argv, files


#: one invalid value per option (exit 2, the message names the option)
INVALID = {
    "--dT": ["nan", "abc", "1e999"], "--lam": ["nan", "-5", "x"],
    "--t-end": ["0", "-1", "nan"], "--modes": ["0", "-2", "x"],
    "--criterion": ["bogus"], "--plot": ["/nonexistent-dir/x.png"],
    "--csv": ["/nonexistent-dir/x.csv"], "--rrd": ["/nonexistent-dir/x.rrd"],
    "--lam-max": ["-1", "nan"],
}

ROM_COMMANDS = ("simulate", "validate", "rom", "lco")
COMMANDS = ("laminate", "modes", "static", "flutter", "stability-map", "simulate",
            "validate", "rom", "lco")
EXAMPLES = {"laminate": 6, "modes": 5, "static": 4, "flutter": 4, "stability-map": 2,
            "simulate": 4, "validate": 2, "rom": 2, "lco": 2}


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzzdomain")


@pytest.fixture(autouse=True)
def _cache(work, monkeypatch):
    monkeypatch.setenv("SMAHC_CACHE_DIR", str(work / "cache"))


def _strict_json(text: str) -> dict:
    def bad(tok):
        raise AssertionError(f"non-finite JSON token {tok}")

    return json.loads(text, parse_constant=bad)


def _make_valid(cmd: str):
    @fuzz_settings(EXAMPLES[cmd])
    @given(data=st.data())
    def test(data, work):
        argv, files = data.draw(valid_lines(cmd, work))
        rc, out, err = run_cli(argv)
        assert rc == 0, f"valid input refused: smahc {' '.join(argv)}\nexit {rc}\n{err}"
        _strict_json(out)
        for f in files:
            assert f.exists() and f.stat().st_size > 0, f"{argv}: {f} not written"
        check_outcome(f"domain valid: {cmd}", argv, rc, out, err, workdir=work)

    test.__name__ = f"test_valid_{cmd.replace('-', '_')}"
    return test


def _make_invalid(cmd: str):
    @fuzz_settings(EXAMPLES[cmd])
    @given(data=st.data())
    def test(data, work):
        argv, _ = data.draw(valid_lines(cmd, work))
        opts = [i for i, a in enumerate(argv) if a in INVALID and i + 1 < len(argv)]
        if not opts:  # a command line without a value option: add one that it takes
            argv[-1:-1] = ["--dT", "0"]
            opts = [len(argv) - 3]
        i = data.draw(st.sampled_from(opts))
        opt = argv[i]
        bad = INVALID[opt]
        if opt == "--dT" and cmd in ROM_COMMANDS:
            bad = [*bad, "500", "-30"]  # outside the ROM's temperature grid [-20, 200] C
        argv[i + 1] = data.draw(st.sampled_from(bad))
        if cmd == "lco" and opt == "--lam":
            argv[i + 1] = argv[i + 1] + ",500"
        rc, out, err = run_cli(argv)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert rc == 2, f"invalid {opt} {argv[i + 1]!r} not refused: exit {rc}\n{err}"
        assert out == "", out
        assert len(lines) == 1, lines
        name = opt.lstrip("-")
        assert any(k in lines[0] for k in (name, name.replace("-", "_"), opt)), \
            f"the message does not name {opt}: {lines[0]}"
        check_outcome(f"domain invalid: {cmd}", argv, rc, out, err, workdir=work)

    test.__name__ = f"test_invalid_{cmd.replace('-', '_')}"
    return test


for _cmd in COMMANDS:
    globals()[f"test_valid_{_cmd.replace('-', '_')}"] = _make_valid(_cmd)
    globals()[f"test_invalid_{_cmd.replace('-', '_')}"] = _make_invalid(_cmd)


def teardown_module(module):
    write_counts_if_asked()
