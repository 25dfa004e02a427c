"""Memory of one batch of episodes against ``codesign.limits.batch_bytes`` (the constants there are
rounded up from this): ``python experiments/batch_memory.py N_LEGS EPISODES [TASK]``, e.g. ``20 64``
(68 MiB measured, 83 MiB estimated), ``32 256`` (305 and 377 MiB), ``20 64 leg_failure`` (71 MiB)."""

from __future__ import annotations

import resource
import sys
import time

from codesign.limits import batch_bytes
from codesign.morphology import parse
from codesign.sim import scripted
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes


def main(argv: list[str]) -> int:
    n_legs, episodes = int(argv[0]), int(argv[1])
    task = default_config(argv[2] if len(argv) > 2 else "flat")
    runner = EpisodeRunner(parse(f"fibonacci:{n_legs}"), nthread=1)
    runner.run(sample_episodes(task, n_legs, 0, range(1)), scripted.roll_toward_command)  # compile, warm caches
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.time()
    runner.run(sample_episodes(task, n_legs, 0, range(episodes)), scripted.roll_toward_command)
    grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) / 1024
    estimate = batch_bytes(episodes, n_legs, int(task.duration_s / 0.04)) / 2**20
    print(f"{n_legs} legs, {episodes} episodes of {task.duration_s:g} s: measured {grown:.1f} MiB, "
          f"estimate {estimate:.1f} MiB ({time.time() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
