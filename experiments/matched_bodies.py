"""Is the powered study's leg-count effect at equal eta the bodies' or our controller's?

For each target eta, the body of each leg count of `results/redundancy-powered` whose eta is
nearest (within 0.015), on one task: the predictive-sampling reference (the audit's default
planner) and the study's stored policy, on the same first 4 evaluation episodes of the study's
evaluation seed. Prints one line per body and, per target, the leg-count differences under both.

Usage: python experiments/matched_bodies.py TASK LEGS ETA[,ETA...] [EPISODES]
  e.g. python experiments/matched_bodies.py flat 12,20,32 0.62,0.68,0.74,0.80
       python experiments/matched_bodies.py --summary LOG [LOG...]   # pooled over the logs' bodies
The summary gives, per leg-count step, the median and mean difference over eta targets (tracking
error, m/s) of the study's scores (32 episodes), of the stored policy and of the planner (the
same 4 episodes), and on how many targets the planner's difference is the smaller; then, for the
planner, the mean difference with its 95% t interval over the pairs and on how many pairs the
extra legs score better, with a two-sided sign test. A (target, leg count) found in several logs
counts once (the last log's line), so logs that repeat a body do not double it.
"""
from __future__ import annotations

import sys
import time

import numpy as np
import provenance

from codesign.results.reader import load, morphology_of, sampled, with_designs
from codesign.control.io import load_policy
from codesign.control.base import evaluate_agent
from codesign.control.registry import make_controller
from codesign.control.pipeline import task_config
from codesign.control.training import evaluate
from codesign.results.paths import policy_path
from codesign.sim.runner import EpisodeRunner
from codesign.study.spec import load_spec

ROOT = "results/redundancy-powered"


def main(task: str, legs: list[int], etas: list[float], episodes: int) -> None:
    spec = load_spec(f"{ROOT}/spec.yaml")
    trials, evaluations = load(ROOT)
    ev = sampled(with_designs(trials, evaluations))[evaluations.columns]
    ev = ev[ev.task == task]
    tcfg = task_config(task, (spec.task_overrides or {}).get(task))
    for target in etas:
        got = {}
        for n in legs:
            pool = ev[ev.n_legs == n]
            row = pool.iloc[int(np.argmin(np.abs(pool.eta.to_numpy() - target)))]
            if abs(row.eta - target) > 0.015:
                print(f"eta {target}: no {n}-leg body within 0.015", flush=True)
                continue
            trial = int(row.trial)
            morph = morphology_of(trials[trials.trial == trial].iloc[0])
            t0 = time.perf_counter()
            agent = make_controller("planner-full").learn(morph, tcfg, seed=0, nthread=1).agent
            mpc = evaluate_agent(agent, morph, tcfg, episodes=episodes, seed=int(row.eval_seed), split="eval",
                                 nthread=1).summary()
            saved = load_policy(policy_path(ROOT, trial, task))
            pol = evaluate(morph, tcfg, saved.params, episodes=episodes, seed=int(row.eval_seed), hidden=saved.hidden,
                           branch=saved.branch, observation=saved.observation,
                           runner=EpisodeRunner(morph, nthread=1)).summary()
            got[n] = (mpc, pol)
            print(f"eta {target:.2f}  trial {trial:4d}  {n:2d} legs  eta {row.eta:.3f}  "
                  f"study (32 ep) te {row.tracking_error_mps:.3f} rde {row.relative_distance_error:.3f}  |  "
                  f"same {episodes} ep: policy te {pol['tracking_error_mps']:.3f} rde {pol['relative_distance_error']:.3f} "
                  f"succ {pol['success_rate']:.2f}  MPC te {mpc['tracking_error_mps']:.3f} "
                  f"rde {mpc['relative_distance_error']:.3f} succ {mpc['success_rate']:.2f}  "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
        ns = sorted(got)
        for a, b in zip(ns[:-1], ns[1:]):
            for metric in ("tracking_error_mps", "relative_distance_error"):
                d_pol = got[b][1][metric] - got[a][1][metric]
                d_mpc = got[b][0][metric] - got[a][0][metric]
                print(f"eta {target:.2f}  {b} - {a} legs  {metric}: policy {d_pol:+.3f}  MPC {d_mpc:+.3f}", flush=True)


def summary(paths: list[str]) -> None:
    import re

    pat = re.compile(r"eta (\S+)\s+trial\s+(\d+)\s+(\d+) legs .*?study \(32 ep\) te (\S+) rde (\S+) .*?policy te (\S+) "
                     r"rde (\S+) .*?MPC te (\S+) rde (\S+)")
    rows = {}
    for path in paths:
        for line in open(path):
            m = pat.search(line)
            if m:
                target, _, legs, *values = m.groups()
                rows[(float(target), int(legs))] = tuple(float(v) for v in values)
    targets = sorted({t for t, _ in rows})
    legs = sorted({n for _, n in rows})
    for a, b in zip(legs[:-1], legs[1:]):
        pairs = [t for t in targets if (t, a) in rows and (t, b) in rows]
        if not pairs:
            continue
        # columns: study te, rde; policy te, rde; MPC te, rde
        diffs = np.array([[rows[(t, b)][k] - rows[(t, a)][k] for k in range(6)] for t in pairs])
        for offset, metric in ((0, "tracking error (m/s)"), (1, "relative distance error")):
            d = diffs[:, offset::2]
            med, mean = np.median(d, axis=0), d.mean(axis=0)
            print(f"{b} - {a} legs, {len(d)} eta targets, {metric}: median / mean difference: study {med[0]:+.3f} / "
                  f"{mean[0]:+.3f}, policy (same episodes) {med[1]:+.3f} / {mean[1]:+.3f}, MPC {med[2]:+.3f} / "
                  f"{mean[2]:+.3f}; the MPC's difference is smaller in size than the study's on "
                  f"{int((np.abs(d[:, 2]) < np.abs(d[:, 0])).sum())} of {len(d)}")
            print(f"    MPC: {interval(d[:, 2])}")


def interval(d: np.ndarray) -> str:
    """Mean of the paired differences with its 95% t interval, and a sign test of "more legs better"."""
    from scipy.stats import binomtest, t as student_t

    n, mean = len(d), float(np.mean(d))
    if n < 2:
        return f"mean {mean:+.3f} (one pair: no interval)"
    half = float(student_t.ppf(0.975, n - 1) * np.std(d, ddof=1) / np.sqrt(n))
    better = int((d < 0).sum())
    p = binomtest(better, int((d != 0).sum()), 0.5).pvalue if (d != 0).any() else 1.0
    return (f"mean {mean:+.3f}, 95% interval [{mean - half:+.3f}, {mean + half:+.3f}] over {n} pairs; more legs "
            f"better on {better} of {n} (sign test p = {p:.2f})")


if __name__ == "__main__":
    provenance.announce()
    if sys.argv[1] == "--summary":
        summary(sys.argv[2:])
        sys.exit(0)
    main(sys.argv[1], [int(v) for v in sys.argv[2].split(",")], [float(v) for v in sys.argv[3].split(",")],
         int(sys.argv[4]) if len(sys.argv) > 4 else 4)
