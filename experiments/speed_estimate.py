"""How the packaged prior's speed and the actor's speed estimate behave on symmetric bodies.

For each body: the prior (zero shot) on 16 val episodes of seed 99, flat ground at 0.8 m/s; the
true speed along the command per half second, the estimate ``ROLL_RADIUS_M (w x e3)`` along the
command, and the least-squares ratio true / estimate after the first second.

Measured 2026-12-17 (`python experiments/speed_estimate.py dodecahedron thomson:32 icosahedron`):
- dodecahedron: tracking error 0.245 m/s; true speed along the command 0.90-0.97 m/s from 1.4 s on
  (commanded 0.8): the prior overshoots. The estimate's mean is 1.175 against a true 0.914; ratio
  0.756 (correlation 0.79).
- Thomson 32: ratio 0.774; icosahedron 0.732. The core rides lower than 0.58 m while it rolls, so
  the estimate reads about 30% fast; the prior's weights were trained with it.
- The overshoot is what the training score asks for: the relative distance error counts the whole
  episode from rest, so a policy that is slow for the first second and then too fast scores well;
  the tracking error (from 1 s) does not. Per-body training of the dodecahedron with
  ``fitness=val_metric="tracking_error"`` (default protocol otherwise, 32 val episodes of seed 99):
  0.248 -> 0.239 m/s; with the default relative distance error 0.248 -> 0.248.
- `python experiments/speed_estimate.py --scale dodecahedron`: the prior's constant, command-speed
  and speed-error modulator blocks each scaled by 0.6, 0.8, 1.2 and 1.5 (16 val episodes of seed
  99): tracking error 0.255-0.313 m/s against the prior's 0.245; none removes the overshoot.
"""
import sys

import numpy as np
import provenance

from codesign.control.policy import ROLL_RADIUS_M, FeatureMap, SharedLegPolicy
from codesign.control.training import TrainConfig, start_params
from codesign.morphology import parse
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes

task = default_config("flat")
lin = SharedLegPolicy(())
prior = start_params(lin, TrainConfig())[0]


def logged_policy(true_along: list, est_along: list):
    """The prior, recording the true and estimated speed along the command at every step."""
    fm = FeatureMap()

    def policy(obs):
        w = obs.ang_vel
        est = ROLL_RADIUS_M * np.stack([w[:, 1], -w[:, 0]], axis=1)
        u = obs.command / np.linalg.norm(obs.command, axis=1, keepdims=True)
        true_along.append((obs.lin_vel[:, :2] * u).sum(axis=1))
        est_along.append((est * u).sum(axis=1))
        return lin.act(prior, fm(obs))

    return policy


def scaled(name: str) -> None:
    from codesign.control.policy import N_HARMONICS
    from codesign.control.training import evaluate

    m = parse(name)
    runner = EpisodeRunner(m, nthread=1)
    base = evaluate(m, "flat", prior, episodes=16, seed=99, runner=runner, split="val").summary()
    print(f"{name}: prior tracking error {base['tracking_error_mps']:.3f} m/s", flush=True)
    for block, label in ((0, "constant"), (1, "command speed"), (2, "speed error")):
        for factor in (0.6, 0.8, 1.2, 1.5):
            p = prior.copy()
            p[block * N_HARMONICS:(block + 1) * N_HARMONICS] *= factor
            s = evaluate(m, "flat", p, episodes=16, seed=99, runner=runner, split="val").summary()
            print(f"  {label} block x{factor}: tracking error {s['tracking_error_mps']:.3f} m/s, "
                  f"distance error {s['relative_distance_error']:.3f}", flush=True)


provenance.announce()
if sys.argv[1:2] == ["--scale"]:
    for name in sys.argv[2:] or ["dodecahedron"]:
        scaled(name)
    sys.exit(0)
for name in sys.argv[1:] or ["dodecahedron"]:
    m = parse(name)
    runner = EpisodeRunner(m, nthread=1)
    batch = sample_episodes(task, m.n_legs, 99, range(16), "val")
    true_along, est_along = [], []
    res = runner.run(batch, logged_policy(true_along, est_along), reward=True)
    tv, ev = np.array(true_along), np.array(est_along)  # (T, B)
    steps = int(round(0.5 / 0.04))
    profile = " ".join(f"{tv[k:k + steps].mean():.2f}" for k in range(0, len(tv), steps))
    late = slice(int(round(1.0 / 0.04)), None)
    ratio = float((tv[late] * ev[late]).sum() / (ev[late] ** 2).sum())
    print(f"{name}: tracking error {res.summary()['tracking_error_mps']:.3f} m/s; true speed along the command per "
          f"0.5 s: {profile}; after 1 s true {tv[late].mean():.3f}, estimate {ev[late].mean():.3f}, "
          f"ratio {ratio:.3f}, correlation {np.corrcoef(tv[late].ravel(), ev[late].ravel())[0, 1]:.2f}", flush=True)
