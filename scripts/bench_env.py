"""Benchmark ``smahc/PanelFlutter-v0`` (or ``--env-id``) against Gymnasium's CartPole measured in
the same run.

Cases (each the median of ``--repeats`` timed runs after a warm-up that compiles/loads):

* ``single``: the raw environment (``PanelFlutterEnv``) and the ``gym.make`` one (with
  Gymnasium's wrappers), env-steps/s and real-time factor (simulated s per wall s =
  env-steps/s x control_dt); the Python overhead per step beyond the kernel (the steps'
  wall time minus that of the same episodes replayed with the kernel called directly:
  same seeds, resets and action, hence the same states) and the kernel
  call's own fixed cost (dispatch and argument unboxing: the call with the panel
  skipped);
* ``vector``: the native vector environment at ``--envs`` (default 1, 64, 1024)
  sub-environments, env-steps/s (sub-environment steps per wall second) over steps
  ``--warm .. --warm + --window`` after a seeded reset, aggregate real-time factor,
  ratio to the single env timed over the same steps of its episodes (the cost of a step
  depends on the phase: Newton iterations, flutter), the two timed round-robin and the ratio
  the median of per-repeat ratios (with its range); and the largest batch on one thread (the
  serial kernel), which separates the gain of batching from that of threading (on a
  2-core machine threading gives at most 2x);
* ``cartpole``: ``gym.make("CartPole-v1")`` and ``gym.make_vec("CartPole-v1", num_envs=N,
  vectorization_mode="vector_entry_point")``, the yardstick; ratios panel / cartpole;
* ``ppo``: a short stable-baselines3 PPO training on :class:`smahc_env.sb3.SB3VecEnv`
  (SB3's default hyperparameters, minibatch 64 for the target, and 256 as the shipped
  agents use); fraction of the wall time spent stepping/resetting the environment.

Targets (printed PASS/FAIL): single env >= 50x real time with <= 5 us Python overhead per
step; vector env at 1024 envs >= 3x the single env's env-steps/s; env <= 20 % of PPO wall.
The machine's load is printed: on a shared 2-core machine absolute numbers vary by 2-3x;
ratios measured in the same run vary less.

* ``--profile`` (alone): one step taken apart, v0 and v1 in the same process, the cases
  round-robin, medians of ``--repeats``: the step, the kernel call (the same episodes
  replayed), each Python part of v1's step (the info dict, the measured temperatures, the
  cost, the noisy observation) timed at a fixed state, the reset per step of an episode
  (v1 draws the episode's excitation kicks and noise there), and the kernel's Newton
  iterations per Newmark step. Two controls separate the excitation from the rest: v1
  without the excitation (the sensor noise alone) and v1 with kicks of rms ``1e-9`` (the
  excitation's code path, no motion to speak of).

Run: ``python scripts/bench_env.py [--env-id smahc/PanelFlutter-v1] [--repeats 5] [--envs 1 64
1024] [--mesh 8] [--json]``, ``python scripts/bench_env.py --profile [--repeats 7]``
(``--mesh 4`` for a quick run on a 4 x 4 panel). Past runs' figures: ``docs/performance.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np


def _median_rate(fn, repeats: int) -> tuple[float, list[float]]:
    """Median of ``fn()`` -> (count, seconds) rates over repeats."""
    rates = []
    for _ in range(repeats):
        n, s = fn()
        rates.append(n / s)
    return statistics.median(rates), rates



def _kernel_replay(env, act, ends, s0) -> float:
    """Seconds to replay the same steps (``ends``: where an episode ended) as bare kernel
    calls on ``env``, from ``reset(seed=s0)``: the step's cost without its Python."""
    env.reset(seed=s0)
    kernel, kargs = env._kernel, env._kernel_args
    kargs[0][0] = float(act[0])
    t0 = time.perf_counter()
    for e in ends:
        kernel(*kargs)
        if e:
            env.reset()
    return time.perf_counter() - t0

def bench_single(kwargs: dict, steps: int, repeats: int,
                 env_id: str = "smahc/PanelFlutter-v0") -> dict:
    import gymnasium as gym

    from smahc_env import ENV_VERSIONS
    from smahc_env.env import PanelFlutterEnv
    from smahc_env.layout import P_SKIP

    env = PanelFlutterEnv(**kwargs)
    env.reset(seed=0)
    act = np.array([0.0], dtype=np.float32)
    for _ in range(20):
        env.step(act)
    core = env.core
    per_step, per_kernel = [], []
    seed = [1]

    def run():
        # env.step over `steps` steps, then the same episodes again with the kernel called
        # directly (the same seeds, resets and action: the same panel states, bit for bit);
        # the Python overhead is the difference
        s0 = seed[0]
        seed[0] += 1
        env.reset(seed=s0)
        ends = []
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, te, tr, _ = env.step(act)
            e = te or tr
            ends.append(e)
            if e:
                env.reset()
        s = time.perf_counter() - t0
        per_kernel.append(_kernel_replay(env, act, ends, s0) / steps)
        per_step.append(s / steps)
        return steps, s

    rate, _ = _median_rate(run, repeats)
    overhead = statistics.median(a - b for a, b in zip(per_step, per_kernel, strict=True))
    # fixed cost of the kernel call (dispatch/unboxing + an empty loop): panel skipped
    core.pan[0, P_SKIP] = 1.0
    calls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(2000):
            env._kernel(*env._kernel_args)
        calls.append((time.perf_counter() - t0) / 2000)
    core.pan[0, P_SKIP] = 0.0
    wrapped = gym.make(env_id, **{k: v for k, v in kwargs.items()
                                  if k not in ENV_VERSIONS.get(env_id, {})})
    wrapped.reset(seed=0)

    def run_wrapped():
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, te, tr, _ = wrapped.step(act)
            if te or tr:
                wrapped.reset()
        return steps, time.perf_counter() - t0

    run_wrapped()
    rate_w, _ = _median_rate(run_wrapped, repeats)
    cdt = env.params.control_dt
    return {
        "steps_per_s": rate, "real_time_factor": rate * cdt,
        "wrapped_steps_per_s": rate_w, "wrapped_real_time_factor": rate_w * cdt,
        "step_us": statistics.median(per_step) * 1e6,
        "kernel_call_us": statistics.median(per_kernel) * 1e6,
        "python_overhead_us": overhead * 1e6,
        "kernel_fixed_cost_us": statistics.median(calls) * 1e6,
        "substeps": env.params.substeps, "n_modes": env.rom.N, "control_dt": cdt,
    }


PROFILE_CASES = {  # name -> (env id, keyword arguments on top of its registered ones)
    "v0": ("smahc/PanelFlutter-v0", {}),
    "v1": ("smahc/PanelFlutter-v1", {}),
    "v1, no excitation (noise only)": ("smahc/PanelFlutter-v1", {"excitation": None}),
    "v1, kicks of rms 1e-9": ("smahc/PanelFlutter-v1", {"excitation": {"rms": 1e-9}}),
}


def _profile_case(kwargs: dict, steps: int):
    """``run() -> dict`` of per-step times (us) of one env, its parts taken apart."""
    from smahc_env.env import PanelFlutterEnv
    from smahc_env.layout import O_LAM, O_T, info_dict

    env = PanelFlutterEnv(**kwargs)
    core = env.core
    act = np.array([0.0], dtype=np.float32)
    env.reset(seed=0)
    for _ in range(50):
        env.step(act)
    seed = [1]
    n_part = 2000

    def part(fn) -> float:
        t0 = time.perf_counter()
        for _ in range(n_part):
            fn()
        return (time.perf_counter() - t0) / n_part * 1e6

    def run() -> dict:
        s0 = seed[0]
        seed[0] += 1
        env.reset(seed=s0)
        ends, newton = [], []
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, te, tr, info = env.step(act)
            newton.append(info["newton_iterations"])
            e = te or tr
            ends.append(e)
            if e:
                env.reset()
        step = (time.perf_counter() - t0) / steps * 1e6
        kern = _kernel_replay(env, act, ends, s0) / steps * 1e6
        n_reset = 20
        t0 = time.perf_counter()
        for i in range(n_reset):
            env.reset(seed=10_000 + i)
        reset_us = (time.perf_counter() - t0) / n_reset * 1e6
        env.reset(seed=s0)
        for _ in range(100):  # a state inside the episode for the parts
            env.step(act)
        o = env._out.tolist()
        out = {"step_us": step, "kernel_us": kern, "python_us": step - kern,
               "reset_us": reset_us, "reset_per_step_us": reset_us / core.n_episode,
               "info_dict_us": part(lambda: info_dict(env._out.tolist())),
               "newton_per_newmark_step": float(np.mean(newton))}
        if env._noisy:
            out["measured_us"] = part(lambda: core.measured(0))
            out["observed_us"] = part(lambda: core.observed((0,))[0])
        if env._costed:
            st = env._safety
            out["cost_us"] = part(lambda: 0.0 if o[O_LAM] <= st.at(o[O_T]) else 1.0)
        return out

    return run


def profile_step(mesh: int, steps: int, repeats: int) -> dict:
    """:data:`PROFILE_CASES` round-robin in one process; per case the median of each figure."""
    from smahc_env import env_version_kwargs

    runs = {}
    for name, (env_id, extra) in PROFILE_CASES.items():
        kw = {**env_version_kwargs(env_id), **extra}
        if mesh != 8:
            kw["config_overrides"] = {"mesh.nx": mesh, "mesh.ny": mesh}
        runs[name] = _profile_case(kw, steps)
    for fn in runs.values():  # warm-up
        fn()
    rows: dict = {name: [] for name in runs}
    for _ in range(repeats):
        for name, fn in runs.items():
            rows[name].append(fn())
    return {name: {k: statistics.median(r[k] for r in rs) for k in rs[0]}
            for name, rs in rows.items()}


def _print_profile(prof: dict, load) -> None:
    print(f"one step taken apart (us per step, medians; load average {load})")
    keys = ("step_us", "kernel_us", "python_us", "info_dict_us", "measured_us", "observed_us",
            "cost_us", "reset_per_step_us", "newton_per_newmark_step")
    print("| case | " + " | ".join(keys) + " |")
    for name, r in prof.items():
        cells = [f"{r[k]:.2f}" if k in r else "" for k in keys]
        print(f"| {name} | " + " | ".join(cells) + " |")


def _interleaved_rates(cases: dict, repeats: int) -> dict:
    """``cases``: name -> ``fn() -> (count, seconds)``. The cases run round-robin, once
    each per repeat, so that a slow phase of the shared machine hits all of them alike.
    Returns name -> list of rates (one per repeat)."""
    rates: dict = {name: [] for name in cases}
    for _ in range(repeats):
        for name, fn in cases.items():
            n, sec = fn()
            rates[name].append(n / sec)
    return rates


def window_single_case(kwargs: dict, warm: int, window: int, episodes: int):
    """A timed run: single env steps over steps ``warm .. warm + window`` of ``episodes``
    episodes (the same phase of the episodes as :func:`vector_case` times)."""
    from smahc_env.env import PanelFlutterEnv

    env = PanelFlutterEnv(**kwargs)
    act = np.array([0.0], dtype=np.float32)
    seed = [100]

    def run():
        total = 0.0
        for _ in range(episodes):
            env.reset(seed=seed[0])
            seed[0] += 1
            for _ in range(warm):
                env.step(act)
            t0 = time.perf_counter()
            for _ in range(window):
                env.step(act)
            total += time.perf_counter() - t0
        return episodes * window, total

    return run


def vector_case(kwargs: dict, n_envs: int, warm: int, window: int,
                parallel: bool | None = None):
    """A timed run: vector env env-steps over steps ``warm .. warm + window`` after a
    seeded reset; returns ``(run, venv)``."""
    from smahc_env.vector_env import PanelFlutterVectorEnv

    venv = PanelFlutterVectorEnv(num_envs=n_envs, parallel=parallel, **kwargs)
    acts = np.zeros((n_envs, 1), dtype=np.float32)
    seed = [0]

    def run():
        venv.reset(seed=seed[0])
        seed[0] += n_envs
        for _ in range(warm):
            venv.step(acts)
        t0 = time.perf_counter()
        for _ in range(window):
            venv.step(acts)
        return window * n_envs, time.perf_counter() - t0

    return run, venv


def bench_cartpole(n_envs_list, steps: int, repeats: int) -> dict:
    import gymnasium as gym

    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    acts = np.random.default_rng(0).integers(0, 2, size=steps)

    def run():
        t0 = time.perf_counter()
        for a in acts:
            _, _, te, tr, _ = env.step(int(a))
            if te or tr:
                env.reset()
        return steps, time.perf_counter() - t0

    run()
    single, _ = _median_rate(run, repeats)
    out = {"single_steps_per_s": single, "vector": {}}
    for n in n_envs_list:
        venv = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
        venv.reset(seed=0)
        va = np.random.default_rng(0).integers(0, 2, size=(steps, n))
        vs = max(20, steps // max(1, n // 16))

        def run_v(venv=venv, va=va, vs=vs, n=n):
            t0 = time.perf_counter()
            for k in range(vs):
                venv.step(va[k % steps])
            return vs * n, time.perf_counter() - t0

        run_v()
        out["vector"][n], _ = _median_rate(run_v, repeats)
    return out


def bench_ppo(kwargs: dict, n_envs: int, n_steps: int, rollouts: int,
              batch_size: int = 64) -> dict:
    """PPO (stable-baselines3 defaults: MlpPolicy 64 x 64, n_epochs 10, ``batch_size`` 64
    unless given) for ``rollouts`` rollouts of ``n_envs x n_steps`` transitions on the
    native vector env; the env's share of the wall time."""
    from stable_baselines3 import PPO

    from smahc_env.sb3 import SB3VecEnv

    venv = SB3VecEnv(num_envs=n_envs, **kwargs)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=batch_size, n_epochs=10, seed=0,
                device="cpu", verbose=0)
    venv.env_time = 0.0
    t0 = time.perf_counter()
    model.learn(total_timesteps=n_envs * n_steps * rollouts)
    wall = time.perf_counter() - t0
    return {"num_envs": n_envs, "n_steps": n_steps, "rollouts": rollouts,
            "batch_size": batch_size, "wall_s": wall,
            "env_s": venv.env_time, "env_fraction": venv.env_time / wall,
            "torch_threads": _torch_threads()}


def _torch_threads():
    try:
        import torch

        return torch.get_num_threads()
    except ImportError:  # pragma: no cover
        return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300, help="single-env steps per repeat")
    ap.add_argument("--envs", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--mesh", type=int, default=8, help="FE mesh (nx = ny) of the panel")
    ap.add_argument("--warm", type=int, default=40,
                    help="untimed steps after reset before the timed window (vector cases)")
    ap.add_argument("--window", type=int, default=10, help="timed steps (vector cases)")
    ap.add_argument("--ppo-envs", type=int, default=64)
    ap.add_argument("--ppo-steps", type=int, default=64)
    ap.add_argument("--ppo-rollouts", type=int, default=3)
    ap.add_argument("--ppo-batch-sizes", type=int, nargs="+", default=[64, 256],
                    help="PPO minibatch sizes (64: stable-baselines3's default, the target "
                         "case; 256: the shipped agents' setting)")
    ap.add_argument("--no-ppo", action="store_true")
    ap.add_argument("--env-id", default="smahc/PanelFlutter-v0",
                    help="the version benchmarked (its registered keywords; default v0)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--profile", action="store_true",
                    help="one step taken apart, v0 and v1 in the same process (nothing else)")
    args = ap.parse_args(argv)

    from smahc_env import env_version_kwargs

    if args.profile:
        load = os.getloadavg()
        prof = profile_step(args.mesh, args.steps, args.repeats)
        load = (load, os.getloadavg())
        if args.json:
            print(json.dumps({"profile": prof, "load": load, "mesh": args.mesh}, indent=1))
        else:
            _print_profile(prof, load)
        return 0
    kwargs: dict = env_version_kwargs(args.env_id)
    if args.mesh != 8:
        kwargs["config_overrides"] = {"mesh.nx": args.mesh, "mesh.ny": args.mesh}
    res: dict = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                             "load_before": os.getloadavg()}, "mesh": args.mesh,
           "env_id": args.env_id}
    res["single"] = single = bench_single(kwargs, args.steps, args.repeats, args.env_id)
    W, K = args.warm, args.window
    # the single env over the vector cases' window, and the vector cases, round-robin: the
    # ratios are medians of per-repeat ratios (the machine's speed drifts by 2x)
    cases = {"single": window_single_case(kwargs, W, K, max(5, 300 // K))}
    venvs = {}
    for n in args.envs:
        cases[n], venvs[n] = vector_case(kwargs, n, W, K)
    nmax = max(args.envs)
    if nmax > 1:  # the same batch on one thread: separates batching from threading
        cases["serial"], venvs["serial"] = vector_case(kwargs, nmax, W, K, parallel=False)
    for fn in cases.values():  # warm-up
        fn()
    rates = _interleaved_rates(cases, args.repeats)
    single["window_steps_per_s"] = statistics.median(rates["single"])

    def vector_result(name, n):
        r = rates[name]
        ratios = [a / b for a, b in zip(r, rates["single"], strict=True)]
        rate = statistics.median(r)
        return {"num_envs": n, "env_steps_per_s": rate, "threaded": venvs[name].core.parallel,
                "real_time_factor": rate * venvs[name].params.control_dt,
                "ratio_to_single": statistics.median(ratios),
                "ratio_to_single_range": [min(ratios), max(ratios)]}

    res["vector"] = [vector_result(n, n) for n in args.envs]
    if "serial" in cases:
        res["vector_serial"] = vector_result("serial", nmax)
    res["cartpole"] = cp = bench_cartpole(args.envs, 2000, args.repeats)
    if not args.no_ppo:
        res["ppo"] = [bench_ppo(kwargs, args.ppo_envs, args.ppo_steps, args.ppo_rollouts, bs)
                      for bs in args.ppo_batch_sizes]
    res["machine"]["load_after"] = os.getloadavg()

    for v in res["vector"] + ([res["vector_serial"]] if "vector_serial" in res else []):
        v["ratio_to_cartpole_vector"] = v["env_steps_per_s"] / cp["vector"][v["num_envs"]]
    single["ratio_to_cartpole"] = single["steps_per_s"] / cp["single_steps_per_s"]
    big = max(res["vector"], key=lambda v: v["num_envs"])
    res["targets"] = {
        "single_rtf_ge_50": single["real_time_factor"] >= 50.0,
        "single_overhead_le_5us": single["python_overhead_us"] <= 5.0,
        f"vector_{big['num_envs']}_ge_3x_single": big["ratio_to_single"] >= 3.0,
    }
    if "ppo" in res:
        res["targets"]["ppo_env_fraction_le_20pct"] = res["ppo"][0]["env_fraction"] <= 0.20

    if args.json:
        print(json.dumps(res, indent=1, default=float))
        return 0
    s = single
    print(f"{args.env_id}: load average {res['machine']['load_before']} -> "
          f"{res['machine']['load_after']}, mesh {args.mesh} x {args.mesh}, {s['n_modes']} "
          f"modes, {s['substeps']} Newmark steps per {s['control_dt'] * 1e3:g} ms")
    print(f"single env (raw)    {s['steps_per_s']:9.0f} steps/s  RTF {s['real_time_factor']:6.1f}"
          f"  ({s['ratio_to_cartpole']:.4f} x CartPole {cp['single_steps_per_s']:.0f}/s)")
    print(f"single env (make)   {s['wrapped_steps_per_s']:9.0f} steps/s  RTF "
          f"{s['wrapped_real_time_factor']:6.1f}")
    print(f"single env (raw), steps {args.warm}-{args.warm + args.window} of episodes: "
          f"{s['window_steps_per_s']:.0f} steps/s (the vector cases' phase; ratios below)")
    print(f"  step {s['step_us']:.1f} us = kernel call {s['kernel_call_us']:.1f} us + Python "
          f"{s['python_overhead_us']:.2f} us; kernel call fixed cost (dispatch, empty) "
          f"{s['kernel_fixed_cost_us']:.2f} us")
    for v in res["vector"]:
        print(f"vector {v['num_envs']:5d} envs  {v['env_steps_per_s']:9.0f} env-steps/s  RTF "
              f"{v['real_time_factor']:7.1f}  {v['ratio_to_single']:5.2f} x single "
              f"[{v['ratio_to_single_range'][0]:.2f}-{v['ratio_to_single_range'][1]:.2f}]  "
              f"({v['ratio_to_cartpole_vector']:.5f} x CartPole vector "
              f"{cp['vector'][v['num_envs']]:.0f}/s)")
    if "vector_serial" in res:
        v = res["vector_serial"]
        print(f"vector {v['num_envs']:5d} envs, one thread: {v['env_steps_per_s']:9.0f} "
              f"env-steps/s ({v['ratio_to_single']:.2f} x single "
              f"[{v['ratio_to_single_range'][0]:.2f}-{v['ratio_to_single_range'][1]:.2f}])")
    for p in res.get("ppo", []):
        print(f"PPO {p['num_envs']} envs x {p['n_steps']} steps x {p['rollouts']} rollouts, "
              f"batch {p['batch_size']}: wall {p['wall_s']:.2f} s, env {p['env_s']:.2f} s = "
              f"{100 * p['env_fraction']:.1f} % (torch threads {p['torch_threads']})")
    for k, ok in res["targets"].items():
        print(f"  target {k}: {'PASS' if ok else 'FAIL'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
