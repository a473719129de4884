"""Fuzz: random command lines for every ``smahc`` command (issue 24).

Property (:func:`fuzz_support.check_outcome`): each command line works or ends in one
stderr line and exit status 2 (1 for a required value that did not converge), ``--json``
stdout then empty, no traceback, no NaN/inf in the JSON, no temporary file left. Options
get random numbers (NaN, inf, huge, tiny, unicode digits, junk), ranges ``a:b:c``, lists
and paths (missing directories, directories, unicode, no suffix).

The FE and ROM commands run for real on a 4 x 4 bilinear panel (ROMs cached in a
temporary ``$SMAHC_CACHE_DIR``); ``reproduce``, ``train``, ``evaluate``, ``benchmark``,
``compile`` and a ``sweep`` without ``--serial`` run everything up to the command itself
(parsing and :func:`smahc.commands.preflight`), then a stub: their work takes minutes.
Examples per command: ``EXAMPLES`` times ``$SMAHC_FUZZ_SCALE``.
"""

from __future__ import annotations

import pytest
from fuzz_support import check_outcome, fuzz_settings, run_cli, write_counts_if_asked
from hypothesis import given
from hypothesis import strategies as st

pytestmark = pytest.mark.fuzz

TINY = """name = "tiny"
[panel]
a = 0.3
b = 0.25
h = 0.001
[laminate]
layup = [0, 90, 90, 0]
[sma]
volume_fraction = 0.1
[mesh]
nx = 4
ny = 4
membrane = "bilinear"
gauss = 3
"""

STUBBED = ("reproduce", "train", "evaluate", "benchmark", "compile")
EXAMPLES = {"presets": 5, "show": 15, "laminate": 25, "modes": 25, "buckle": 8,
            "static": 15, "flutter": 10, "stability-map": 6, "rom": 3, "simulate": 20,
            "validate": 4, "lco": 20, "sma": 20, "time-map": 5,
            "sweep": 20, "reproduce": 15, "train": 20, "evaluate": 20, "benchmark": 15,
            "compile": 10}

num = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**6), 10**6).map(str),
    st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "1e-308", "5e-324", "1e999",
                     "0", "-0", "1_000", "abc", "", " 5", "0x10", "\u0661\u0662", "1e5",
                     "0.001", "0.01", "0.05", "10", "50", "300", "600", "-5", "2", "4",
                     "1e-9", "1e-300"]),
)
small = st.sampled_from(["0", "5", "10", "20", "-10", "40", "0.5", "1", "2", "3", "nan"])
rng = st.builds(lambda a, b, c: f"{a}:{b}:{c}", small, small,
                st.sampled_from(["1", "5", "10", "-5", "0", "1e-300", "x", "nan", "20"]))
lst = st.lists(st.one_of(small, num), min_size=0, max_size=4).map(",".join)
temps = st.one_of(small, rng, lst, num)


def _paths(tmp):
    return st.sampled_from([str(tmp / "out.png"), str(tmp / "missing" / "x.png"),
                            "/proc/smahc-fuzz.png", str(tmp), "", str(tmp / "\u00e9.png"),
                            str(tmp / "noext"), str(tmp / "x.rrd"), str(tmp / "x.csv"),
                            str(tmp / "x.nc"), str(tmp / "sub"), str(tmp / "x.txt")])


def _option_values(tmp):
    paths = _paths(tmp)
    junk = st.one_of(num, st.text(max_size=10))
    return {
        "--dT": temps, "--T-path": temps, "--T": num, "--lam": st.one_of(num, rng, lst), "--n": num,
        "--modes": st.one_of(st.sampled_from(["1", "2", "3", "4", "6"]), num),
        "--dt": st.one_of(st.sampled_from(["1e-4", "2e-4", "1e-3"]), num),
        "--t-end": st.one_of(st.sampled_from(["0.01", "0.05", "0.1"]), num),
        "--max-steps": num, "--perturbation": num, "--rtol": num, "--tol": num,
        "--lam-max": num, "--lam-step": num, "--workers": num, "--jobs": num,
        "--n-modes": num, "--episodes": num, "--seed": num, "--timesteps": num,
        "--n-envs": num, "--time-limit": num, "--threshold": num, "--transient": num,
        "--criterion": st.sampled_from(["damped", "coalescence", "x", ""]),
        "--algo": st.sampled_from(["ppo", "sac", "dqn"]),
        "--structure": st.sampled_from(["direct", "standby", "?"]),
        "--controller": st.sampled_from(["none", "max", "scheduled", "feedback", "ppo-default",
                                         "nope", str(tmp), str(tmp / "agent.json")]),
        "--controllers": st.one_of(st.sampled_from(["none,max", "none,,x", ""]), junk),
        "--env": st.sampled_from(['{"episode_time": 0.1}', "{}", "[1]", "nan", "{",
                                  '{"dt": -1}', '{"bogus": 1}', '{"episode_time": 1e308}',
                                  '{"n_modes": "x"}']),
        "--engines": st.sampled_from(["serial", "lanes", "serial,lanes", "x", ""]),
        "--only": st.sampled_from(["fig4", "fig4,fig9", "", "nope", ","]),
        "--param": st.builds(lambda k, v: f"{k}={v}", st.sampled_from(
            ["sma.volume_fraction", "panel.h", "mesh.nx", "panel.H_over_h", "nope.x", "panel",
             "", "aero.mu_over_M"]), st.one_of(lst, small)),
        "--scheduler": st.sampled_from(["serial", "tcp://127.0.0.1:1", "local", "x"]),
        "--plot": paths, "--csv": paths, "--rrd": paths, "--sweep-plot": paths,
        "--out": paths, "--config": st.one_of(paths, st.just(str(tmp / "tiny.toml"))),
    }


#: values that make a command line work (the other half of the inputs)
PLAUSIBLE = {
    "--dT": ["0", "10", "0:20:10", "0,5", "-5"], "--lam": ["0", "300", "700", "-50"],
    ("lco", "--lam"): ["300:700:200", "500", "400,800"], "--t-end": ["0.01", "0.05"],
    "--dt": ["1e-4", "2e-4", "5e-4"], "--modes": ["2", "4"], "--n": ["2", "4", "50"],
    "--perturbation": ["0.01", "1", "1e-9"], "--rtol": ["0.02"], "--tol": ["1", "5"],
    "--lam-max": ["1000", "3000"], "--lam-step": ["50", "100"], "--T": ["30", "-40"],
    "--max-steps": ["100000", "10"], "--plot": ["TMP/p.png", "TMP/sub/q.png"],
    "--csv": ["TMP/f.csv"], "--rrd": ["TMP/r.rrd"], "--sweep-plot": ["TMP/sp"],
    "--out": ["TMP/s.csv", "TMP/outdir"], ("sweep", "--out"): ["TMP/s.csv", "TMP/s.nc"],
    "--param": ["sma.volume_fraction=0,0.1", "panel.h=0.001", "mesh.nx=2,3"],
    "--n-modes": ["2", "4"], "--workers": ["1", "2"], "--jobs": ["1", "2"],
    "--episodes": ["1", "3"], "--seed": ["0", "7"], "--threshold": ["0.1"],
    "--transient": ["0", "0.5"], "--timesteps": ["100"], "--n-envs": ["1", "2"],
    "--time-limit": ["0", "1"],
    "--T-path": ["21:60:5,60:30:-5", "30", "25:40:5,40:25:-5,30"],
    "--prestrain": ["0.03", "0.05"], "--sigma-r": ["100", "250"],
}


def _parser_options():
    from smahc.cli import build_parser

    p = build_parser()
    sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    out = {}
    for name, sp in sub.choices.items():
        opts, positional = [], False
        for a in sp._actions:
            if a.dest in ("help", "json"):
                continue
            if not a.option_strings:
                positional = True
            else:
                opts.append((a.option_strings[0], a.nargs == 0))
        out[name] = (positional, opts)
    return out


OPTIONS = _parser_options()


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzcli")
    (d / "tiny.toml").write_text(TINY)
    (d / "sub").mkdir()
    (d / "agent.json").write_text('{"algo": "ppo"')  # truncated
    return d


@pytest.fixture(autouse=True)
def _env(work, monkeypatch):
    import smahc.cli as cli
    from smahc.commands import format_human

    monkeypatch.setenv("SMAHC_CACHE_DIR", str(work / "cache"))
    monkeypatch.chdir(work / "sub")
    orig = cli.build_parser

    def stubbed():
        p = orig()
        sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
        for name in STUBBED:
            sub.choices[name].set_defaults(func=lambda args: {"stub": True}, human=None)
        sw = sub.choices["sweep"]
        real = sw.get_default("func")
        human = sw.get_default("human")
        sw.set_defaults(func=lambda args: real(args) if args.serial else {"stub": True},
                        human=lambda r: format_human(r) if "stub" in r else human(r))
        return p

    monkeypatch.setattr(cli, "build_parser", stubbed)


@st.composite
def command_lines(draw, cmd: str, tmp):
    positional, opts = OPTIONS[cmd]
    values = _option_values(tmp)
    argv = [cmd]
    if positional:
        argv.append(draw(st.sampled_from([str(tmp / "tiny.toml")] * 6 + [
            "paper-plate" if cmd in ("show", "laminate") else str(tmp / "tiny.toml"),
            "nope", str(tmp / "missing.toml"), str(tmp), "", "\u00e9"])))
    chosen = draw(st.lists(st.sampled_from(opts), max_size=min(5, len(opts)), unique=True)) \
        if opts else []
    required = {"static": ["--dT"], "simulate": ["--lam"], "lco": ["--lam"],
                "sweep": ["--dT", "--out"], "train": ["--algo", "--out"],
                "evaluate": ["--controller"], "benchmark": ["--out"]}.get(cmd, [])
    names = [o for o, _ in chosen]
    for r in required:
        if r not in names and draw(st.integers(0, 9)) > 0:
            chosen.append((r, False))
    if cmd == "sweep" and draw(st.booleans()):
        chosen.append(("--serial", True))
    if cmd == "laminate" and "--dT" not in names and "--T" not in names:
        chosen.append(("--dT", False))
    plausible = draw(st.booleans())  # half the command lines: values from working sets
    for opt, flag in chosen:
        argv.append(opt)
        if not flag:
            good = PLAUSIBLE.get((cmd, opt)) or PLAUSIBLE.get(opt)
            if plausible and good:
                argv.append(draw(st.sampled_from(good)).replace("TMP", str(tmp)))
            else:
                argv.append(draw(values.get(opt, num)))
    if draw(st.integers(0, 19)) == 0:
        argv.append(draw(st.sampled_from(["--bogus", "-x", "extra", "--dT"])))
    if draw(st.integers(0, 9)) < 7:
        argv.append("--json")
    return argv


def _make_test(cmd: str):
    @fuzz_settings(EXAMPLES[cmd])
    @given(data=st.data())
    def test(data, work):
        argv = data.draw(command_lines(cmd, work))
        rc, out, err = run_cli(argv)
        check_outcome(f"cli: {cmd}", argv, rc, out, err, workdir=work)

    test.__name__ = f"test_fuzz_cli_{cmd}"
    return test


for _cmd in OPTIONS:
    globals()[f"test_fuzz_cli_{_cmd}"] = _make_test(_cmd)


def teardown_module(module):
    write_counts_if_asked()
