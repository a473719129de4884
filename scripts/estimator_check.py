"""The flutter-margin estimator against the true decay rate (docs/benchmark.md, section 12).

Usage::

    python scripts/estimator_record.py --episodes 24 --controller floor \
        --out out/estimator/test-floor.npz
    python scripts/estimator_record.py --episodes 24 --controller none \
        --out out/estimator/test-none.npz
    python scripts/estimator_check.py out/estimator/test-floor.npz out/estimator/test-none.npz

For every recording: the estimator of the ``"damping"`` feature
(:func:`smahc_env.observations.damping_estimator`) run on the recorded noisy sensors, its
error against the linearisation's ``alpha`` of the episode's member after the first second
(bias, standard deviation, per member; the standard deviation of its 300-instant mean; the
error's autocorrelation), the calibration of its own ``sd_alpha`` (the spread of the
standardised error), and, where the true ``alpha`` falls below 0 (flutter onset), the lag
until the estimate falls below ``--onset`` (1/s).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def estimates(W):
    import numpy as np

    from smahc_env.observations import damping_estimator

    E = np.full(W.shape[:2], np.nan)
    S = np.full(W.shape[:2], np.nan)
    for e in range(W.shape[0]):
        est = damping_estimator(W.shape[2] // 2, 0.01)
        for k in range(W.shape[1]):
            if not np.isfinite(W[e, k, 0]):
                break
            r = est.update(W[e, k])
            E[e, k], S[e, k] = r.alpha, r.sd_alpha
    return E, S


def check(path: str, onset: float, k0: int = 100) -> dict:
    import numpy as np

    d = np.load(path)
    W, A, mem = d["w"], d["alpha"], d["member"]
    E, S = estimates(W)
    dt = float(d["control_dt"])
    out = {"file": path, "episodes": int(W.shape[0]), "members": sorted(set(mem.tolist()))}
    stable = np.isfinite(A) & (A > 0)
    # steady part: the episodes whose true alpha stays positive after k0
    steady = np.array([bool(np.all(stable[e, k0:][np.isfinite(A[e, k0:])]))
                       for e in range(A.shape[0])])
    out["steady_episodes"] = int(steady.sum())
    if steady.any():
        err = (E - A)[steady, k0:]
        m = np.isfinite(err)
        out["alpha_true_median"] = float(np.nanmedian(A[steady, k0:]))
        out["alpha_true_p5_p95"] = [float(x) for x in np.nanpercentile(A[steady, k0:], [5, 95])]
        out["bias"] = float(np.mean(err[m]))
        out["sd"] = float(np.std(err[m]))
        out["sd_of_300_mean"] = float(np.nanstd(np.nanmean(err, axis=1)))
        z = (err / S[steady, k0:])[m & np.isfinite(S[steady, k0:])]
        out["z_sd"] = float(np.std(z))
        x = err - np.nanmean(err)
        acf = {}
        for L in (1, 10, 25, 50, 100):
            a, b = x[:, :-L].ravel(), x[:, L:].ravel()
            mm = np.isfinite(a) & np.isfinite(b)
            acf[L] = float(np.corrcoef(a[mm], b[mm])[0, 1])
        out["acf"] = acf
        per = {}
        for mb in sorted(set(mem[steady].tolist())):
            rows = steady & (mem == mb)
            e2 = (E - A)[rows, k0:]
            mm = np.isfinite(e2)
            per[int(mb)] = {"episodes": int(rows.sum()), "alpha_true": float(np.nanmean(
                A[rows, k0:])), "estimate": float(np.nanmean(E[rows, k0:])),
                "bias": float(np.mean(e2[mm])), "sd": float(np.std(e2[mm]))}
        out["per_member"] = per
    lags = []
    for e in range(A.shape[0]):
        kt = np.flatnonzero(np.isfinite(A[e]) & (A[e] < 0.0))
        if kt.size == 0:
            continue
        ke = np.flatnonzero(np.isfinite(E[e, kt[0]:]) & (E[e, kt[0]:] < onset))
        lags.append(float(ke[0] * dt) if ke.size else float("inf"))
    if lags:
        out["onsets"] = len(lags)
        out["onset_lag_s"] = {"median": float(np.median(lags)), "max": float(np.max(lags)),
                              "min": float(np.min(lags))}
    return out


def step_response(seeds: int = 20) -> dict:
    """The estimator's lag on a step of the damping: the synthetic process of
    ``tests/test_estimator.py`` (a 35 Hz mode and a 60 1/s mode at 230 Hz, 6 noisy
    channels), its mode's decay rate stepped from 30 to 12 1/s at instant 1000, the mean
    over ``seeds`` runs: the instants to 50 % and 90 % of the step, and the levels read
    before (700-1000) and 3-6 s after (1300-1600)."""
    import numpy as np

    sys.path.insert(0, str(REPO / "tests"))
    from test_estimator import _sampled_modes

    from smahc_env.observations import damping_estimator

    runs = []
    for s in range(seeds):
        rng = np.random.default_rng(100 + s)
        y = np.vstack([_sampled_modes([30.0, 60.0], [35.0, 230.0], 1000, 0.01, rng),
                       _sampled_modes([12.0, 60.0], [35.0, 230.0], 600, 0.01, rng)])
        est = damping_estimator(3, 0.01)
        runs.append([est.update(r).alpha for r in y])
    m = np.nanmean(np.array(runs), axis=0)
    before, after = float(np.mean(m[700:1000])), float(np.mean(m[1300:1600]))
    k50 = int(np.flatnonzero(m[1000:] < 0.5 * (before + after))[0])
    k90 = int(np.flatnonzero(m[1000:] < before - 0.9 * (before - after))[0])
    return {"true_before": 30.0, "true_after": 12.0, "read_before": before,
            "read_after": after, "instants_to_50pct": k50, "instants_to_90pct": k90}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="*")
    ap.add_argument("--onset", type=float, default=5.0)
    ap.add_argument("--step", action="store_true", help="the synthetic step response")
    a = ap.parse_args(argv)
    if a.step:
        print(json.dumps(step_response(), indent=1), flush=True)
    for f in a.files:
        print(json.dumps(check(f, a.onset), indent=1), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
