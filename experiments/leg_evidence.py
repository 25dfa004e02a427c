"""The leg detector's evidence, leg by leg: what threshold would separate failed legs from working ones.

    python experiments/leg_evidence.py SEED BODIES EPISODES LEGS... [--setting KEY=VALUE ...] | tee LOG

The episodes of ``codesign bench estimation --bodies BODIES --episodes EPISODES --seed SEED`` (``val``
leg-failure episodes of 1 s, each body's own, perturbed Fibonacci bodies), played by the planner with
its defaults (``--setting`` changes one) the way :func:`codesign.control.base.evaluate_agent` plays them,
reading the estimator's evidence after every control step. One line per body, episode and leg: whether
the leg failed, its largest evidence within the detection deadline (``PROBE_S``, 0.1 s) and after it, and when it
was flagged; then, per leg count and candidate threshold, the share of failed legs whose evidence
passed it in time and the share of working legs whose evidence ever did. Evidence after a flag
follows the threshold that ran (100 by default), so the shares for other thresholds read the
deadline exactly only where no other leg of the episode was flagged first.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from codesign.config import parse_assignments
from codesign.control.planner import PROBE_S
from codesign.control.registry import make_controller
from codesign.morphology import fibonacci, perturbed
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import body_stream, default_config, sample_episodes

from provenance import announce

CANDIDATES = (100.0, 70.0, 50.0, 30.0, 20.0)
DEADLINE_S = PROBE_S  # the legs' detection deadline, s, as the planner defines it


def _body(morph, task, settings: dict, episodes: int, seed: int) -> list[tuple]:
    agent = make_controller("planner", settings).learn(morph, task, seed=seed).agent
    runner = EpisodeRunner(morph, nthread=1, backend=agent.backend)
    batch = sample_episodes(task, morph.n_legs, seed, range(episodes), "val", body_stream(morph))
    session = runner.start(batch, reward=True)
    view = session.view(agent.true_state)
    agent.begin(view, runner)
    window = np.zeros((episodes, morph.n_legs))
    after = np.zeros((episodes, morph.n_legs))
    while not session.done:
        k = session.k
        action = agent.act(view)  # the estimator reads this step's measured state first
        est = agent.planner.estimator
        ev = est.evidence
        if k * est.dt < DEADLINE_S - 1e-9:
            window = np.maximum(window, ev)
        else:
            after = np.maximum(after, ev)
        session.step(action)
    disabled = session.results().disabled
    flagged_at = agent.planner.estimator.flagged_at_s
    return [(e, i, bool(disabled[e, i]), float(window[e, i]), float(after[e, i]), float(flagged_at[e, i]))
            for e in range(episodes) for i in range(morph.n_legs)]


def main(argv: list[str]) -> int:
    announce()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("seed", type=int)
    p.add_argument("bodies", type=int)
    p.add_argument("episodes", type=int)
    p.add_argument("legs", type=int, nargs="+")
    p.add_argument("--setting", action="append", default=[], metavar="KEY=VALUE", help="planner setting")
    a = p.parse_args(argv[1:])
    seed, bodies, episodes, legs = a.seed, a.bodies, a.episodes, a.legs
    settings = parse_assignments(a.setting, "--setting")
    task = default_config("leg_failure")
    task = task.replace(duration_s=1.0, metric_start_s=min(task.metric_start_s, 0.5))  # the bench's episodes
    print("n_legs body episode leg failed evidence_in_time evidence_after flagged_at_s")
    summary = []
    for n in legs:
        rows = []
        for b in range(bodies):
            morph = perturbed(fibonacci(n), 0.15, seed=seed * 1000 + b)  # the bench's bodies
            for e, i, failed, win, aft, at in _body(morph, task, settings, episodes, seed):
                print(n, b, e, i, int(failed), f"{win:.2f}", f"{aft:.2f}", f"{at:.2f}", flush=False)
                rows.append((failed, win, max(win, aft), at))
        failed = np.array([r for r in rows if r[0]])
        working = np.array([r for r in rows if not r[0]])
        in_time = np.mean(failed[:, 3] <= DEADLINE_S + 1e-9) if len(failed) else float("nan")  # NaN (never) is False
        line = [f"# {n} legs: {len(failed)} failed, {len(working)} working; flagged in time as run {100 * in_time:.1f}%"]
        for t in CANDIDATES:
            f_ok = np.mean(failed[:, 1] > t) if len(failed) else float("nan")
            w_bad = np.mean(working[:, 2] > t) if len(working) else float("nan")
            line.append(f"#   threshold {t:g}: failed legs past it in time {100 * f_ok:.1f}%, working legs ever past it "
                        f"{100 * w_bad:.2f}%")
        summary += line
        print("\n".join(line), flush=True)
    print("# summary\n" + "\n".join(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
