"""Two ``codesign robot-eval`` folders' controllers on the episodes both ran (matched by body,
protocol, level and episode index; a level's episode i is the same draw whatever ``--episodes``).

    python experiments/robot_eval_matched.py DIR_A DIR_B [PROTOCOL] [--controller NAME ...] | tee LOG

For every body and level of PROTOCOL (default ``legs_off``) that both folders hold, each controller's
retention (velocity kept against the protocol's first level on the same episodes, 95% interval;
:func:`codesign.posthoc.robot_eval.retention`) on the shared episodes only, and its mean
along-track speed there (m/s); for a protocol measured by success (terrain), each controller's
success rate on the shared episodes (95% Wilson interval,
:func:`codesign.sim.metrics.rate_interval`) instead of the retention; for one measured by a mean
(flat ground's tracking error, a push's distance to rest), each controller's mean there (95% t
interval, :func:`codesign.sim.metrics.mean_interval`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.posthoc.robot_eval import protocol, retention
from codesign.sim.metrics import mean_interval, rate_interval

from provenance import announce

EPISODES = "robot_eval_episodes.parquet"


def _along(df: pd.DataFrame, level: float, episodes: np.ndarray, column: str = "along_mps") -> np.ndarray:
    """``column`` (default the along-track speed, m/s) of ``episodes`` at ``level``, in that order."""
    return df[df.level == level].set_index("episode").loc[episodes, column].to_numpy(float)


def main(argv: list[str]) -> int:
    announce()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a", type=Path)
    p.add_argument("b", type=Path)
    p.add_argument("protocol", nargs="?", default="legs_off")
    p.add_argument("--controller", action="append", default=None, help="only these controllers (repeatable)")
    args = p.parse_args(argv[1:])
    a = pd.read_parquet(args.a / EPISODES)
    b = pd.read_parquet(args.b / EPISODES)
    a, b = a[a.protocol == args.protocol], b[b.protocol == args.protocol]
    if args.controller:
        a, b = a[a.controller.isin(args.controller)], b[b.controller.isin(args.controller)]
    key = ["body", "level", "episode"]
    proto = protocol(args.protocol)
    success = proto.measure == "success"
    mean = not success and not proto.retention  # flat ground, a push: one level, a mean
    for body in sorted(set(a.body) & set(b.body)):
        for ca in sorted(set(a[a.body == body].controller)):
            for cb in sorted(set(b[b.body == body].controller)):
                ea = a[(a.body == body) & (a.controller == ca)]
                eb = b[(b.body == body) & (b.controller == cb)]
                shared = ea[key].merge(eb[key], on=key)
                if mean:
                    eps = shared.episode.unique()
                    ma = mean_interval(ea.set_index("episode").loc[eps, proto.measure].to_numpy(float))
                    mb = mean_interval(eb.set_index("episode").loc[eps, proto.measure].to_numpy(float))
                    print(f"{body}, {args.protocol}: {ca} ({args.a}) against {cb} ({args.b}), {len(eps)} shared episodes")
                    print(f"{proto.measure} ({proto.unit}) | {ca} {ma[0]:.3f} [{ma[1]:.3f}, {ma[2]:.3f}] | "
                          f"{cb} {mb[0]:.3f} [{mb[1]:.3f}, {mb[2]:.3f}]")
                    continue
                first = min(shared.level)
                ref = shared[shared.level == first].episode.unique()
                what = "success" if success else "retention"
                print(f"{body}, {args.protocol}: {ca} ({args.a}) against {cb} ({args.b}), {len(ref)} shared episodes a level")
                print(f"level | {ca} {what} | {cb} {what} | mean along-track speed, m/s: {ca} / {cb}")
                for level in sorted(shared.level.unique()):
                    eps = np.intersect1d(shared[shared.level == level].episode, ref)

                    if success:
                        ra = rate_interval(_along(ea, level, eps, "success").astype(bool))
                        rb = rate_interval(_along(eb, level, eps, "success").astype(bool))
                    else:
                        ra = retention(_along(ea, level, eps), _along(ea, first, eps))
                        rb = retention(_along(eb, level, eps), _along(eb, first, eps))
                    print(f"{level:g} | {ra[0]:.3f} [{ra[1]:.3f}, {ra[2]:.3f}] | {rb[0]:.3f} [{rb[1]:.3f}, {rb[2]:.3f}] | "
                          f"{_along(ea, level, eps).mean():.3f} / {_along(eb, level, eps).mean():.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
