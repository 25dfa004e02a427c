"""Is the audit's predictive-sampling yardstick itself the ceiling on the bodies the prior fails on?

The v2 audit's reference (16 plans, 0.6 s horizon, 4 knots) improves on the prior by a median of
only 0.071 m/s on the 19 audited bodies with zero-shot flat tracking error above 0.5 m/s. If a
planner with 4x the plans and a longer horizon does much better, the bodies have headroom the
yardstick missed; if not, the 0.15 m/s training-gain goal asks for more than these bodies can do.
Everything is on `val` episodes (seed 99) of the flat task: prior zero shot, the audit's planner,
and two stronger planners, on the same episodes.

Usage: python experiments/mpc_strength.py [--converge | --nominal] EPISODES TRIAL [TRIAL ...]

``--converge``: 64 plans over 1.2 s against 128 plans over 1.2 s and 64 plans over 2 s (8 knots).
``--nominal``: 64 plans over 1.2 s planning on the episode's own model (its friction, masses,
motor and PD draws, as the audit does) against planning on the nominal model: how much of the
planner's lead comes from knowing each episode's physics, which no policy can.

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
episodes (`python experiments/mpc_strength.py --converge 4 172`): 64 plans over 1.2 s 0.508, 128
plans 0.502, 64 plans over 2 s (8 knots) 0.474.

How much of the lead is knowing each episode's physics (`python experiments/mpc_strength.py
--nominal 4 23 172 218`, then `... --nominal 4 94 382`; 4 val episodes, 64 plans over 1.2 s),
flat tracking error in m/s:

| trial | legs | episode's model | nominal model | prior |
|---|---|---|---|---|
| 23 | 12 | 0.350 | 0.540 | 0.752 |
| 172 | 12 | 0.508 | 0.736 | 0.754 |
| 94 | 12 | 0.507 | 0.845 | 0.727 |
| 218 | 20 | 0.309 | 0.510 | 0.721 |
| 382 | 32 | 0.394 | 0.305 | 0.676 |

Median gain over the prior: 0.28 on the episode's model, 0.21 on the nominal one (-0.12 to
+0.37). Without the episode's friction (drawn in [0.1, 0.8]), masses and gains the planner loses
0.19-0.34 m/s on four bodies and gains 0.09 on the fifth (4 episodes of a random planner).
"""
import json
import sys
import time

import provenance

from codesign.results.reader import load, morphology_of
from codesign.control.base import evaluate_agent
from codesign.control.registry import make_controller
from codesign.control.controllers import FULL_PLANNER_DEFAULTS
from codesign.control.planner import Planner, PlannerSettings
from codesign.control.pipeline import task_config
from codesign.control.prior import load_prior
from codesign.control.policy import SharedLegPolicy
from codesign.control.training import evaluate
from codesign.study.spec import load_spec

provenance.announce()
R = "results/redundancy-small-v2"
mode = sys.argv[1] if sys.argv[1].startswith("--") else ""
args = sys.argv[2:] if mode else sys.argv[1:]
episodes = int(args[0])
wanted = [int(t) for t in args[1:]]
spec = load_spec(f"{R}/spec.yaml")
trials, _ = load(R)
tcfg = task_config("flat", (spec.task_overrides or {}).get("flat"))
prior = load_prior(SharedLegPolicy(()))
# planner-full settings of each variant (threads: one per run unless said otherwise).
planners = {"mpc16": dict(samples=16, horizon_s=0.6, knots=4),
            "mpc64": dict(samples=64, horizon_s=0.6, knots=4),
            "mpc64_long": dict(samples=64, horizon_s=1.2, knots=6)}
nthread = 1
if mode == "--converge":
    planners = {"mpc64_long": planners["mpc64_long"],
                "mpc128_long": dict(samples=128, horizon_s=1.2, knots=6),
                "mpc64_2s": dict(samples=64, horizon_s=2.0, knots=8)}
elif mode == "--nominal":
    planners = {"mpc64_long": dict(samples=64, horizon_s=1.2, knots=6), "mpc64_long_nominal": None}
    nthread = None


def run_nominal(morph, episodes):
    """The planner rolling its candidates out on the nominal model instead of the episode's."""
    from codesign.sim.runner import EpisodeRunner
    from codesign.sim.tasks import sample_episodes

    runner = EpisodeRunner(morph, backend="loop")
    session = runner.start(sample_episodes(tcfg, morph.n_legs, 99, range(episodes), "val"), reward=True)
    planner = Planner(session, runner, PlannerSettings(**{**FULL_PLANNER_DEFAULTS, "samples": 64, "horizon_s": 1.2, "knots": 6}))
    nominal = runner.base_model(0)
    while not session.done:
        own = session.backend.models
        session.backend.models = [nominal] * len(own)  # only while planning: the episode steps its own
        try:
            targets = planner.plan()
        finally:
            session.backend.models = own
        session.step(planner.action(targets))
    return session.results()


for trial in wanted:
    row = trials[trials.trial == trial].iloc[0]
    morph = morphology_of(row)
    out = {"trial": trial, "n_legs": int(row.n_legs), "eta": float(row.eta)}
    s = evaluate(morph, tcfg, prior, episodes=episodes, seed=99, split="val", nthread=1).summary()
    out["prior"] = s["tracking_error_mps"]
    out["prior_success"] = s["success_rate"]
    for name, cfg in planners.items():
        t0 = time.perf_counter()
        if cfg is None:
            s = run_nominal(morph, episodes).summary()
        else:
            agent = make_controller("planner-full", **cfg).learn(morph, tcfg, seed=0, nthread=nthread).agent
            s = evaluate_agent(agent, morph, tcfg, episodes=episodes, seed=99, split="val", nthread=nthread).summary()
        out[name] = s["tracking_error_mps"]
        out[name + "_success"] = s["success_rate"]
        out[name + "_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out), flush=True)
