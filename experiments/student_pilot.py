"""Pilot of the universal student (issue 34, "The pilot and its gate"), with its gate fixed here.

Usage (from the repository root; resumable: each round's labels and weights are kept and a rerun
does only what is missing):

    nohup python experiments/student_pilot.py > experiments/output/student_pilot/log.txt 2>&1 &

1. 24 training bodies drawn from the search spaces (``search_spaces/*.yaml``, through
   :func:`codesign.study.search_space.load_search_space`, Optuna's random sampler) with seed
   ``BODY_SEED``, which no study uses; none of them may be a panel body.
2. 3 rounds of expert iteration, 8 ``train`` episodes per body and round (seed ``BODY_SEED``,
   episodes ``8 r .. 8 r + 7``), flat ground, ``DURATION_S`` long. The teacher is ``planner-full``
   (it plans on each episode's own model) warm-started from the student's chunk
   (:class:`codesign.control.distill.WarmPlanner`); round 0 is driven by the teacher, rounds 1 and
   2 by the student (DAgger). Every ``LABEL_EVERY`` control steps each live episode's state is
   labelled; after each round the student is fitted on every label so far.
3. ``replan_every`` of the student chosen on ``val`` episodes of the training bodies.
4. Scored zero shot on the v2 calibration panel (``results/redundancy-small-v2/audit.parquet``:
   24 bodies, its ``mpc_*`` columns are ``planner-full`` on the study's ``eval`` seed, first 4
   episodes), flat ground, on the same episodes, with the prior on them too.

The gate (fixed before the pilot ran, :data:`GATE`): Spearman with planner-full at least 0.9 within
each leg count; median gap (student minus planner-full tracking error) at most 0.05 m/s; better
than the prior on at least 20 of the 24 bodies.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import provenance

from codesign.control.base import evaluate_agent
from codesign.control.controllers import FULL_PLANNER_DEFAULTS
from codesign.control.distill import Labels, collect, fit, r_squared
from codesign.control.pipeline import task_config
from codesign.control.planner import PlannerSettings
from codesign.control.registry import make_controller
from codesign.control.student import StudentAgent, StudentArch, load_weights, random_weights, save_weights
from codesign.morphology import Morphology
from codesign.sim.tasks import default_config

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "experiments" / "output" / "student_pilot"
PANEL = ROOT / "results" / "redundancy-small-v2"

#: The gate, fixed before the pilot ran (issue 34). Do not change it after a run.
GATE = {"spearman_min_per_leg_count": 0.9, "median_gap_max_mps": 0.05, "better_than_prior_min_bodies": 20}
#: Seed of the training bodies and their train/val episodes: no study uses it (studies use 0, 7, 11, 2026, 2027).
BODY_SEED = 3434
#: Training bodies per search space (24 in all; the redundancy space is the panel's).
SPACES = (("redundancy.yaml", 12), ("codesign.yaml", 8), ("quick.yaml", 2), ("symmetric.yaml", 2))
ROUNDS, EPISODES = 3, 8
#: Sized so that the labels fit about 60 min on 2 shared cores (about 1 core free) at the 0.5-1.4 core-s per label
#: measured before the run (12-32 legs, on this shared machine).
DURATION_S, LABEL_EVERY, REPEAT_EVERY = 2.4, 8, 20
EPOCHS = 30
REPLAN_CHOICES = (1, 2, 4)
VAL_EPISODES = 8


def training_bodies() -> list[Morphology]:
    """The 24 training bodies (module docs), each redrawn until its feet keep apart."""
    import optuna

    from codesign.study.search_space import load_search_space

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    bodies = []
    for s, (name, count) in enumerate(SPACES):
        space = load_search_space(ROOT / "search_spaces" / name)
        study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=BODY_SEED * 10 + s))
        j = 0
        while sum(b.name.startswith(name) for b in bodies) < count:
            trial = study.ask()
            m = space.sample(trial, seed=BODY_SEED * 1000 + s * 100 + j)
            j += 1
            if np.degrees(m.min_leg_angle_rad()) < space.constraints.min_leg_angle_deg:
                continue
            bodies.append(Morphology(m.directions, m.force_limits, name=f"{name}:{j - 1}", generator=m.generator,
                                   params=dict(m.params), seed=m.seed))
    return bodies


def panel() -> tuple[list, list[Morphology], list]:
    """(audit rows, their bodies, their task configs) of the v2 calibration panel."""
    import pandas as pd

    from codesign.results.reader import load, morphology_of
    from codesign.study.spec import load_spec

    audit = pd.read_parquet(PANEL / "audit.parquet")
    spec = load_spec(PANEL / "spec.yaml")
    trials, _ = load(PANEL)
    rows = [r for r in audit.itertuples() if str(r.task) == "flat" and np.isfinite(float(r.mpc_tracking_error_mps))]
    morphs = [morphology_of(trials[trials.trial == r.trial].iloc[0]) for r in rows]
    tasks = [task_config("flat", (spec.task_overrides or {}).get("flat")) for _ in rows]
    return rows, morphs, tasks


def audit_episodes(config: str) -> int:
    """Episodes the audit's planner-full ran (``mpc=N`` in the row's config)."""
    match = re.search(r"(?:^|,)mpc=(\d+)(?:,|$)", str(config))
    if match is None:
        sys.exit(f"audit row config {config!r} does not say how many episodes planner-full ran")
    return int(match.group(1))


def _collect_job(args) -> str:
    """One body's labels for one round (a worker process): written to ``path``."""
    import torch

    torch.set_num_threads(1)
    r, b, (directions, limits, name), weights_path, path, duration_s, episodes = args
    morph = Morphology(directions, limits, name=name)  # a Morphology does not pickle: rebuilt here
    weights, arch, _ = load_weights(weights_path)
    student = StudentAgent(weights, arch)
    task = default_config("flat").replace(duration_s=duration_s)
    labels = collect(morph, task, BODY_SEED, range(r * episodes, (r + 1) * episodes), student=student, arch=arch,
                     teacher=PlannerSettings(**FULL_PLANNER_DEFAULTS), drive="teacher" if r == 0 else "student",
                     label_every=LABEL_EVERY, repeat_every=REPEAT_EVERY, rng_seed=BODY_SEED * 100 + r * 30 + b)
    tmp = Path(str(path) + ".tmp.npz")
    labels.save(tmp)
    os.replace(tmp, path)
    return (f"round {r} body {b} ({morph.n_legs} legs): {len(labels.tokens)} labels, "
            f"{labels.core_seconds / max(len(labels.tokens), 1):.2f} core-s per label, "
            f"tracking {np.nanmean(labels.tracking_error_mps):.3f} m/s")


def _score(agent, morph, task, episodes, seed, split="eval") -> float:
    return float(evaluate_agent(agent, morph, task, episodes=episodes, seed=seed, split=split, nthread=1)
                 .summary()["tracking_error_mps"])


def _spearman(a, b) -> float:
    from codesign.posthoc.agreement import spearman

    return float(spearman(np.asarray(a, float), np.asarray(b, float)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=ROUNDS, help="stop after this many rounds (a partial run; resumable)")
    ap.add_argument("--score", action="store_true",
                    help="score the last round's student even when --rounds stops before 3 (a deviation from the "
                         "pilot's protocol; the report says how many rounds ran)")
    ap.add_argument("--smoke", action="store_true", help="a minutes-long check of the whole pipeline (not the pilot)")
    args = ap.parse_args()
    global DURATION_S, EPISODES, EPOCHS, VAL_EPISODES
    if args.smoke:
        DURATION_S, EPISODES, EPOCHS, VAL_EPISODES = 1.2, 1, 2, 1
    import pandas as pd
    import torch

    torch.set_num_threads(1)
    out = args.out
    (out / "labels").mkdir(parents=True, exist_ok=True)
    header = provenance.announce()
    (out / "provenance.txt").open("a").write(header + "\n")
    t_start = time.time()
    arch = StudentArch()
    bodies = training_bodies()
    rows, panel_bodies, panel_tasks = panel()
    if args.smoke:
        bodies, rows, panel_bodies, panel_tasks = bodies[:2], rows[:2], panel_bodies[:2], panel_tasks[:2]
    for m in bodies:
        for p in panel_bodies:
            if m.n_legs == p.n_legs and np.allclose(m.directions, p.directions, atol=1e-6):
                sys.exit(f"training body {m.name} is panel body {p.name}")
    print("training bodies:", ", ".join(f"{m.name} ({m.n_legs} legs)" for m in bodies), flush=True)

    weights_path = out / "student_init.npz"
    if not weights_path.is_file():
        save_weights(weights_path, random_weights(arch, BODY_SEED), arch)
    report: dict = {"gate": GATE, "body_seed": BODY_SEED, "duration_s": DURATION_S, "label_every": LABEL_EVERY,
                    "rounds": [], "command": provenance.command(), "commit": provenance.commit()}
    ctx = get_context("spawn")
    for r in range(min(args.rounds, ROUNDS)):
        jobs = [(r, b, (np.asarray(m.directions), np.asarray(m.force_limits), m.name), weights_path, out / "labels" / f"r{r}_b{b:02d}.npz", DURATION_S, EPISODES) for b, m in enumerate(bodies)
                if not (out / "labels" / f"r{r}_b{b:02d}.npz").is_file()]
        t0 = time.time()
        with ProcessPoolExecutor(max_workers=args.workers, mp_context=ctx) as pool:
            for line in pool.map(_collect_job, jobs):
                print(f"[{time.time() - t_start:.0f} s] {line}", flush=True)
        data = [Labels.load(out / "labels" / f"r{q}_b{b:02d}.npz") for q in range(r + 1) for b in range(len(bodies))]
        fresh = data[-len(bodies):]
        n_labels = sum(len(d.tokens) for d in fresh)
        core = sum(d.core_seconds for d in fresh)
        rep = [d.repeat for d in fresh if len(d.repeat)]
        repeat_r2 = float(np.mean([r_squared(x[:, 0], x[:, 1]) for x in rep]))
        repeat_r2_first = float(np.mean([r_squared(x[:, 0, :, 0], x[:, 1, :, 0]) for x in rep]))
        pre_r2 = float(np.mean([r_squared(d.chunks, d.student) for d in fresh])) if r else float("nan")
        next_path = out / f"student_r{r}.npz"
        if next_path.is_file():
            weights, _, info = load_weights(next_path)
            losses = info["losses"]
        else:
            weights, losses = fit(load_weights(weights_path)[0], arch, data, epochs=EPOCHS, seed=BODY_SEED + r,
                                  progress=lambda s, r=r: print(f"  round {r} {s}", flush=True))
            save_weights(next_path, weights, arch, {"losses": losses, "round": r})
        agent = StudentAgent(weights, arch)
        fit_r2 = float(np.mean([r_squared(d.chunks, agent.predict(d.tokens)[0]) for d in data]))
        fit_r2_first = float(np.mean([r_squared(d.chunks[..., 0], agent.predict(d.tokens)[0][..., 0]) for d in data]))
        picks = np.bincount(np.concatenate([d.picks for d in fresh]), minlength=3)
        row = {"round": r, "labels": n_labels, "labels_total": sum(len(d.tokens) for d in data),
               "core_seconds": core, "core_seconds_per_label": core / max(n_labels, 1),
               "sim_steps": int(sum(d.sim_steps for d in fresh)), "wall_s": time.time() - t0,
               "repeatability_r2_chunk": repeat_r2, "repeatability_r2_first_step": repeat_r2_first,
               "fit_r2_chunk": fit_r2, "fit_r2_first_step": fit_r2_first, "pre_label_r2_chunk": pre_r2,
               "teacher_picks_centre_previous_sampled": picks.tolist(), "loss_first_last": [losses[0], losses[-1]],
               "rollout_tracking_error_median_mps": float(np.median([np.nanmean(d.tracking_error_mps) for d in fresh]))}
        report["rounds"].append(row)
        print(json.dumps(row), flush=True)
        weights_path = next_path
    report["rounds_run"] = min(args.rounds, ROUNDS)
    if args.rounds < ROUNDS and not args.score:
        return

    # replan_every on val episodes of the training bodies (5 s flat episodes, the task's own).
    flat = default_config("flat")
    val = {}
    for every in REPLAN_CHOICES:
        agent = make_controller("student", {"weights": str(weights_path), "replan_every": every}).learn(
            bodies[0], flat, seed=0).agent
        val[every] = float(np.median([_score(agent, m, flat, VAL_EPISODES, BODY_SEED, "val") for m in bodies]))
        print(f"val replan_every {every}: median tracking error {val[every]:.3f} m/s", flush=True)
    every = min(val, key=val.get)
    report["val_replan_every"] = val
    report["replan_every"] = every

    # Zero shot on the panel: the audit's planner-full episodes, the prior on them too.
    student = make_controller("student", {"weights": str(weights_path), "replan_every": every})
    prior = make_controller("prior")
    out_rows = []
    for r, m, task in zip(rows, panel_bodies, panel_tasks):
        episodes, seed = audit_episodes(r.config), int(r.eval_seed)
        c0 = time.process_time()
        te = _score(student.learn(m, task, seed=seed).agent, m, task, episodes, seed)
        core = time.process_time() - c0
        te32 = _score(student.learn(m, task, seed=seed).agent, m, task, 32, seed)
        pr = _score(prior.learn(m, task, seed=seed).agent, m, task, episodes, seed)
        out_rows.append({"trial": int(r.trial), "n_legs": int(r.n_legs), "eta": float(r.eta), "episodes": episodes,
                         "eval_seed": seed, "student_tracking_error_mps": te, "full_tracking_error_mps":
                         float(r.mpc_tracking_error_mps), "prior_tracking_error_mps": pr,
                         "student_tracking_error_32_mps": te32, "prior_tracking_error_32_mps":
                         float(r.prior_tracking_error_mps), "student_core_seconds": core})
        print(json.dumps(out_rows[-1]), flush=True)
    df = pd.DataFrame(out_rows)
    df.to_csv(out / "panel.csv", index=False)
    gap = df.student_tracking_error_mps - df.full_tracking_error_mps
    per_legs = {int(n): _spearman(g.student_tracking_error_mps, g.full_tracking_error_mps)
                for n, g in df.groupby("n_legs")}
    # Context, not the gate: how the prior ranks the same bodies.
    prior_legs = {int(n): _spearman(g.prior_tracking_error_mps, g.full_tracking_error_mps)
                  for n, g in df.groupby("n_legs")}
    better = int((df.student_tracking_error_mps < df.prior_tracking_error_mps).sum())
    verdict = {"spearman_per_leg_count": per_legs, "prior_spearman_per_leg_count": prior_legs, "median_gap_mps": float(np.median(gap)),
               "median_gap_per_leg_count": {int(n): float(np.median(g.student_tracking_error_mps
                                                                     - g.full_tracking_error_mps))
                                            for n, g in df.groupby("n_legs")},
               "better_than_prior_bodies": better, "bodies": len(df),
               "median_student_mps": float(df.student_tracking_error_mps.median()),
               "median_full_mps": float(df.full_tracking_error_mps.median()),
               "median_prior_mps": float(df.prior_tracking_error_mps.median())}
    verdict["passes"] = {
        "spearman": all(v >= GATE["spearman_min_per_leg_count"] for v in per_legs.values()),
        "median_gap": verdict["median_gap_mps"] <= GATE["median_gap_max_mps"],
        "better_than_prior": better >= GATE["better_than_prior_min_bodies"]}
    verdict["pass"] = all(verdict["passes"].values())
    report["panel"] = verdict
    report["wall_s"] = time.time() - t_start
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    provenance.stamp(out / "report.json")
    print(json.dumps(verdict, indent=2), flush=True)


if __name__ == "__main__":
    main()
