"""Is the audit's predictive-sampling yardstick itself the ceiling on the bodies the prior fails on?

The v2 audit's reference (16 plans, 0.6 s horizon, 4 knots) improves on the prior by a median of
only 0.071 m/s on the 19 audited bodies with zero-shot flat tracking error above 0.5 m/s. If a
planner with 4x the plans and a longer horizon does much better, the bodies have headroom the
yardstick missed; if not, the 0.15 m/s training-gain goal asks for more than these bodies can do.
Everything is on `val` episodes (seed 99) of the flat task: prior zero shot, the audit's planner,
and two stronger planners, on the same episodes.

Usage: python experiments/mpc_strength.py EPISODES TRIAL [TRIAL ...]

Measured (`python experiments/mpc_strength.py 6 172 94 23 213 49 120`, stopped before trial 120;
flat tracking error, m/s, 6 val episodes; seconds per planner for 6 episodes on one busy core):

| trial | legs | eta | prior | 16 plans, 0.6 s | 64 plans, 0.6 s | 64 plans, 1.2 s |
|---|---|---|---|---|---|---|
| 172 | 12 | 0.52 | 0.743 | 0.585 | 0.524 | 0.419 |
| 94 | 12 | 0.64 | 0.710 | 0.608 | 0.544 | 0.421 |
| 23 | 12 | 0.70 | 0.734 | 0.505 | 0.424 | 0.280 |
| 213 | 20 | 0.49 | 0.753 | 0.626 | 0.553 | 0.516 |
| 49 | 20 | 0.55 | 0.769 | 0.652 | 0.543 | 0.477 |

Median gain over the prior: 0.127 (the audit's planner then), 0.219, 0.292 m/s; the 1.2 s planner
costs 8-9 times the 0.6 s one with 16 plans (224-360 s against 27-46 s). On trial 172, 4 of those
episodes: 64 plans over 1.2 s 0.508, 128 plans 0.502, 64 plans over 2 s (8 knots) 0.474.
"""
import json
import sys
import time


from codesign.analysis.io import load, morphology_of
from codesign.control.mpc import MPCConfig, run_mpc
from codesign.control.pipeline import task_config
from codesign.control.prior import load_prior
from codesign.control.policy import SharedLegPolicy
from codesign.control.training import evaluate
from codesign.study.spec import load_spec

R = "results/redundancy-small-v2"
episodes = int(sys.argv[1])
wanted = [int(t) for t in sys.argv[2:]]
spec = load_spec(f"{R}/spec.yaml")
trials, _ = load(R)
tcfg = task_config("flat", (spec.task_overrides or {}).get("flat"))
prior = load_prior(SharedLegPolicy(()))
planners = {"mpc16": MPCConfig(nthread=1),
            "mpc64": MPCConfig(samples=64, nthread=1),
            "mpc64_long": MPCConfig(samples=64, horizon_s=1.2, knots=6, nthread=1)}
for trial in wanted:
    row = trials[trials.trial == trial].iloc[0]
    morph = morphology_of(row)
    out = {"trial": trial, "n_legs": int(row.n_legs), "eta": float(row.eta)}
    s = evaluate(morph, tcfg, prior, episodes=episodes, seed=99, split="val", nthread=1).summary()
    out["prior"] = s["tracking_error_mps"]
    out["prior_success"] = s["success_rate"]
    for name, cfg in planners.items():
        t0 = time.perf_counter()
        s = run_mpc(morph, tcfg, episodes=episodes, seed=99, split="val", config=cfg).summary()
        out[name] = s["tracking_error_mps"]
        out[name + "_success"] = s["success_rate"]
        out[name + "_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out), flush=True)
