"""Roll-profile features: does the shared-leg policy gain from knowing how the body's height changes
as it rolls?

A body that is not round rolls in lurches: it must lift its centre over an edge, then falls off
it. The rolling profile ``H(theta)``, the height of the core centre above flat ground after
rolling the body by ``theta`` about ``e2`` (forward), follows from what the actor already
observes (base rotation, leg encoders) and the body's leg directions:
``H(theta) = max_i (L + q_i) (a1_i sin theta - a3_i cos theta) + r_foot``. For a sphere it is
flat. The features are ``(H(theta) - H(0)) / 0.05 m`` for ``theta`` in ``THETAS_DEG`` (forward
and backward) and sideways, each added as one more global modulator (times the 9 harmonics).

Usage:
  python experiments/roll_profile.py headroom TRIAL [SIM_STEPS] [roll|linear]   # one body, all weights searched
  python experiments/roll_profile.py prior roll|linear GENERATIONS OUT.npy [SIGMA0]  # across bodies, from the prior
  python experiments/roll_profile.py panel [BODY,BODY,...]  # per-body training: gains+rule, full, roll full
Searches start from the shipped prior (the roll weights at zero); bodies are scored on 32 val
episodes of seed 99 (tracking error / relative distance error / success). Measured 2026-12-17:
see ``experiments/README.md`` (negative: no gain per body at the study budget, none as a prior).
"""
from __future__ import annotations

import contextlib
import sys

import numpy as np

import provenance

import codesign.control.training as training
from codesign.results.reader import load, morphology_of
from codesign.control.policy import N_HARMONICS, N_MODULATORS, N_OWN, FeatureMap, SharedLegPolicy
from codesign.control.prior import load_prior_policy
from codesign.morphology import parse
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes

THETAS_DEG = (15.0, 30.0, -15.0)
SIDE_DEG = 15.0
FOOT_CENTRE_M, FOOT_RADIUS_M = 0.52, 0.06
H_SCALE_M = 0.05
N_ROLL = len(THETAS_DEG) + 2  # forward/back profile, sideways (left - right), 1 - H(0)


def roll_modulators(leg_pos: np.ndarray, a1: np.ndarray, a2: np.ndarray, a3: np.ndarray) -> list[np.ndarray]:
    """(B,) roll-profile modulators from the (B, n) leg extensions and leg axes in the command frame."""
    reach = FOOT_CENTRE_M + leg_pos

    def height(c: float, s: float, lateral: bool = False) -> np.ndarray:
        tilt = a2 if lateral else a1
        return (reach * (tilt * s - a3 * c)).max(axis=1) + FOOT_RADIUS_M

    h0 = height(1.0, 0.0)
    mods = []
    for deg in THETAS_DEG:
        t = np.radians(deg)
        mods.append((height(np.cos(t), np.sin(t)) - h0) / H_SCALE_M)
    t = np.radians(SIDE_DEG)
    left = height(np.cos(t), np.sin(t), lateral=True) - h0
    right = height(np.cos(t), -np.sin(t), lateral=True) - h0
    mods.append((left - right) / H_SCALE_M)
    mods.append((FOOT_CENTRE_M + FOOT_RADIUS_M - h0) / H_SCALE_M)
    return mods


class RollFeatureMap(FeatureMap):
    """The package's features, then ``N_ROLL`` more modulator blocks of 9 harmonics each."""

    def __call__(self, obs) -> np.ndarray:
        base = super().__call__(obs)
        # The first modulator block is the constant one, so its columns are the package's harmonics of
        # each leg axis in the command frame, and columns 1-3 the axis itself: the same frame and
        # harmonics as the policy's own features, without re-deriving them.
        harm = base[..., :N_HARMONICS]
        a1, a2, a3 = harm[..., 1], harm[..., 2], harm[..., 3]
        extra = [harm[..., k] * m[:, None] for m in roll_modulators(obs.leg_pos, a1, a2, a3) for k in range(N_HARMONICS)]
        return np.concatenate([base, np.stack(extra, axis=-1)], axis=-1)


class RollPolicy(SharedLegPolicy):
    @property
    def n_inputs(self) -> int:
        return N_HARMONICS * N_MODULATORS + N_OWN + N_HARMONICS * N_ROLL

    def from_linear(self, p: np.ndarray) -> np.ndarray:
        """The linear prior's 60 parameters with zero weights on the roll features."""
        base = N_HARMONICS * N_MODULATORS + N_OWN
        return np.concatenate([p[:base], np.zeros(N_HARMONICS * N_ROLL), p[base:]])


@contextlib.contextmanager
def _patched(fmap_cls, arch):
    """Run training with another feature map and architecture (experiment only)."""
    saved = training.FeatureMap, training.SharedLegPolicy
    training.FeatureMap = fmap_cls
    training.SharedLegPolicy = lambda hidden=(), branch=0: arch
    try:
        yield
    finally:
        training.FeatureMap, training.SharedLegPolicy = saved


def _body(name: str):
    """(label, morphology, study training seed, eta) of a `redundancy-small-v2` trial number or a named body."""
    if not str(name).isdigit():
        return name, parse(name), 0, float("nan")
    trials, evaluations = load("results/redundancy-small-v2")
    by = trials.set_index("trial")
    seeds = {int(r.trial): int(r.train_seed) for r in evaluations[evaluations["task"] == "flat"].itertuples()}
    t = int(name)
    return f"trial {t}", morphology_of(by.loc[t].to_dict() | {"trial": t}), seeds[t], float(by.loc[t].eta)


def _val_setting(m):
    """A one-thread runner for ``m`` and its 32 flat val episodes of seed 99."""
    return EpisodeRunner(m, nthread=1), sample_episodes(default_config("flat"), m.n_legs, 99, range(32), "val")


def headroom(t: int, steps: int, which: str = "roll") -> None:
    _, m, _, eta = _body(str(t))
    task = default_config("flat")
    runner, batch = _val_setting(m)

    def score(arch, fmap_cls, p):
        s = _run(runner, batch, arch, fmap_cls, p)
        return f"te {s['tracking_error_mps']:.3f} rde {s['relative_distance_error']:.3f} succ {s['success_rate']:.2f}"

    lin = SharedLegPolicy(())
    prior = training.start_params(lin, training.TrainConfig())[0]
    print(t, m.n_legs, f"eta {eta:.2f}", "prior", score(lin, FeatureMap, prior), flush=True)
    cfg = training.TrainConfig(sim_steps=steps, max_wall_s=None, population=16, adapt="full", nthread=1, seed=0)
    if which == "linear":
        res = training.train(m, task, cfg, init_params=prior, runner=runner)
        print("linear full", res.generations, "gens", score(lin, FeatureMap, res.params),
              f"val {res.init_val:.3f}->{res.val:.3f} chosen {res.chosen_generation}", f"{res.core_seconds:.0f} core-s",
              flush=True)
        return
    roll = RollPolicy(())
    p0 = roll.from_linear(prior)
    print("roll features, zero weights", score(roll, RollFeatureMap, p0), flush=True)
    with _patched(RollFeatureMap, roll):
        res = training.train(m, task, cfg, init_params=p0, runner=runner)
    print("roll full", res.generations, "gens", score(roll, RollFeatureMap, res.params),
          f"val {res.init_val:.3f}->{res.val:.3f} chosen {res.chosen_generation}", f"{res.core_seconds:.0f} core-s",
          flush=True)


def prior(which: str, generations: int, out: str, sigma0: float = 0.1) -> None:
    """Continue the shipped prior across the README's train-prior bodies, with (``roll``) or without
    (``linear``, the control arm: same start, budget and seed) the roll features."""
    bodies, val_bodies = prior_bodies()
    lin = SharedLegPolicy(())
    p_lin = training.start_params(lin, training.TrainConfig())[0]
    cfg = training.TrainConfig(generations=generations, max_wall_s=None, population=12, val_every=5, sigma0=sigma0,
                               adapt="full", nthread=1, seed=0, warm_start=False)
    log = lambda s: print(s, flush=True)  # noqa: E731
    if which == "linear":
        res = training.train_prior(bodies, "flat", cfg, 4, val_morphologies=val_bodies, init_params=p_lin, progress=log)
    else:
        roll = RollPolicy(())
        with _patched(RollFeatureMap, roll):
            res = training.train_prior(bodies, "flat", cfg, 4, val_morphologies=val_bodies,
                                       init_params=roll.from_linear(p_lin), progress=log)
    print(f"{which}: {res.generations} gens, {res.sim_steps} steps, {res.core_seconds:.0f} core-s, val "
          f"{res.init_val:.4f} -> {res.val:.4f} (generation {res.chosen_generation})", flush=True)
    np.save(out, res.params)


def prior_bodies() -> tuple[list, list]:
    """(training bodies, validation bodies) of the README's train-prior command, as the shipped prior
    recorded them (its meta lists every body's spec; parsing them gives the same layouts)."""
    meta = load_prior_policy().meta["morphology"]
    return [parse(s) for s in meta["train_bodies"]], [parse(s) for s in meta["val_bodies"]]


PANEL = (33, 31, 40, 15, 49, 47, 128, 139, 382, 123, 218)  # bench protocol's failure panel of v2, then 123, 218
NAMED = ("dodecahedron", "icosahedron", "thomson:32")


def _run(runner, batch, arch, fmap_cls, params) -> dict:
    fm = fmap_cls()
    return runner.run(batch, lambda obs: arch.act(params, fm(obs)), reward=True).summary()


def panel(bodies: str = "") -> None:
    """Per-body training at the study budget from the shipped prior: the default protocol (``gains+rule``),
    all linear weights (``full``, population 16) and all weights with the roll features (same search;
    the roll weights start at zero). 32 val episodes of seed 99, flat: tracking error / RDE / success."""
    task = default_config("flat")
    lin, roll = SharedLegPolicy(()), RollPolicy(())
    p_lin = training.start_params(lin, training.TrainConfig())[0]
    for name in [b for b in bodies.split(",") if b] or [*PANEL, *NAMED]:
        label, m, seed, eta = _body(str(name))
        runner, batch = _val_setting(m)

        def fmt(s: dict) -> str:
            return f"{s['tracking_error_mps']:.3f}/{s['relative_distance_error']:.3f}/{s['success_rate']:.2f}"

        out = [f"{label:14s} {m.n_legs:2d} legs eta {eta:.2f}", "zero " + fmt(_run(runner, batch, lin, FeatureMap, p_lin))]
        res = training.train(m, task, training.TrainConfig(seed=seed, nthread=1), runner=runner)
        out.append("gains+rule " + fmt(_run(runner, batch, lin, FeatureMap, res.params)))
        full = training.TrainConfig(seed=seed, nthread=1, adapt="full", population=16)
        res = training.train(m, task, full, init_params=p_lin, runner=runner)
        out.append("full " + fmt(_run(runner, batch, lin, FeatureMap, res.params)))
        with _patched(RollFeatureMap, roll):
            res = training.train(m, task, full, init_params=roll.from_linear(p_lin), runner=runner)
        out.append(f"roll full {fmt(_run(runner, batch, roll, RollFeatureMap, res.params))} ({res.sim_steps} steps)")
        print("  ".join(out), flush=True)


if __name__ == "__main__":
    provenance.announce()
    if sys.argv[1] == "headroom":
        headroom(int(sys.argv[2]), int(sys.argv[3]) if len(sys.argv) > 3 else 5_736_000,
                 sys.argv[4] if len(sys.argv) > 4 else "roll")
    elif sys.argv[1] == "prior":
        prior(sys.argv[2], int(sys.argv[3]), sys.argv[4], float(sys.argv[5]) if len(sys.argv) > 5 else 0.1)
    elif sys.argv[1] == "panel":
        panel(sys.argv[2] if len(sys.argv) > 2 else "")
