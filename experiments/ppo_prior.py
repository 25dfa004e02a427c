"""Can a gradient method improve the packaged prior across bodies where CMA-ES could not?

PPO (own implementation in torch, CPU) on the flat task across the README's train-prior bodies
(48 search-space draws plus the Thomson layouts of 6-40 legs), starting from the shipped prior.
The actor is exactly the package's ``SharedLegPolicy((), branch)``: the prior's 60 linear weights
plus a silent nonlinear branch, so the result loads into the package with no torch at run time.
The critic is privileged (the paper's asymmetric actor-critic): mean- and max-pooled per-leg
embeddings plus the true base velocity in the command frame and the episode's time. Training
episodes are the train stream (4 s, 0.8 m/s in a random heading, as the study's training); every
``val_every`` iterations the deterministic actor is scored on the train-prior validation bodies
(val stream, seed 0), against the prior on the same episodes, and the best is kept.

Usage: python experiments/ppo_prior.py ITERATIONS BRANCH OUT.npy [SEED]
"""
import json
import math
import sys
import time
from types import SimpleNamespace

import numpy as np
import torch
from torch import nn

from codesign.cli.train_cmd import _pool
from codesign.control.policy import BRANCH_INPUTS, FeatureMap, SharedLegPolicy
from codesign.control.prior import load_prior
from codesign.control.training import TrainConfig, _train_episodes, _train_task, evaluate
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config

iterations, H, out_path = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
seed = int(sys.argv[4]) if len(sys.argv) > 4 else 0
BODIES_PER_IT, EPISODES, VAL_EVERY, VAL_EPISODES = 4, 24, 10, 16
GAMMA, LAM, CLIP, EPOCHS, MINI = 0.98, 0.95, 0.2, 4, 1024
torch.set_num_threads(1)
torch.manual_seed(seed)
rng = np.random.default_rng(seed)

train_bodies, val_bodies = _pool(SimpleNamespace(search_space="search_spaces/redundancy.yaml", seed=0, bodies=48,
                                                 val_bodies=6, thomson="6-40:2"))
task = default_config("flat")
train_task = _train_task(task, TrainConfig())
runners = {}


def runner_of(m):
    if m.spec not in runners:
        runners[m.spec] = EpisodeRunner(m, nthread=1)
    return runners[m.spec]


arch = SharedLegPolicy((), H)
prior = load_prior(arch, "proprio", np.random.default_rng(seed))
NF = arch.n_inputs
BI = torch.tensor(BRANCH_INPUTS)


class Actor(nn.Module):
    def __init__(self, p):
        super().__init__()
        p = torch.tensor(p, dtype=torch.float64)
        r = len(BRANCH_INPUTS)
        self.w, self.b = nn.Parameter(p[:NF]), nn.Parameter(p[NF:NF + 1])
        off = NF + 1
        self.U = nn.Parameter(p[off:off + r * H].reshape(r, H))
        self.c = nn.Parameter(p[off + r * H:off + r * H + H])
        self.v = nn.Parameter(p[off + r * H + H:])
        self.log_std = nn.Parameter(torch.tensor(math.log(0.25), dtype=torch.float64))

    def mean(self, f):
        pre = f @ self.w + self.b + torch.tanh(f[..., BI] @ self.U + self.c) @ self.v
        return torch.tanh(pre)

    def flat(self):
        return torch.cat([self.w, self.b, self.U.reshape(-1), self.c, self.v]).detach().numpy().copy()


class Critic(nn.Module):
    def __init__(self):
        super().__init__()
        self.leg = nn.Sequential(nn.Linear(NF, 48), nn.Tanh(), nn.Linear(48, 48), nn.Tanh())
        self.head = nn.Sequential(nn.Linear(96 + 8, 128), nn.Tanh(), nn.Linear(128, 1))

    def forward(self, f, g):
        e = self.leg(f)
        return self.head(torch.cat([e.mean(-2), e.amax(-2), g], -1))[..., 0]


actor, critic = Actor(prior), Critic()
opt_a = torch.optim.Adam(actor.parameters(), lr=1e-4)
opt_c = torch.optim.Adam(critic.parameters(), lr=1e-3)


def globals_of(obs, k, n_ctrl):
    """Privileged critic inputs: true velocity in the command frame, angular velocity, time."""
    c = obs.command / np.linalg.norm(obs.command, axis=1, keepdims=True)
    v, w = obs.lin_vel, obs.ang_vel
    b = len(v)
    return np.column_stack([v[:, 0] * c[:, 0] + v[:, 1] * c[:, 1], -v[:, 0] * c[:, 1] + v[:, 1] * c[:, 0], v[:, 2],
                            w / 3.0, np.full(b, k / n_ctrl), np.full(b, 1.0)])


def collect(m, it):
    runner = runner_of(m)
    eps = _train_episodes(train_task, m.n_legs, seed, range(it * EPISODES, (it + 1) * EPISODES), "eval")
    s = runner.start(eps, reward=True)
    fmap = FeatureMap("proprio")
    F, G, A, LP, R, ALIVE = [], [], [], [], [], []
    std = float(actor.log_std.detach().exp())
    while not s.done:
        obs = s.observe()
        f = fmap(obs)
        with torch.no_grad():
            mu = actor.mean(torch.from_numpy(f)).numpy()
        a = mu + std * rng.standard_normal(mu.shape)
        logp = (-0.5 * ((a - mu) / std) ** 2 - math.log(std) - 0.5 * math.log(2 * math.pi)).sum(-1)
        G.append(globals_of(obs, s.k, s.n_ctrl))
        ALIVE.append(s.alive.copy())
        F.append(f)
        A.append(a)
        LP.append(logp)
        R.append(s.step(np.clip(a, -1.0, 1.0)))
    F, G, A = np.stack(F), np.stack(G), np.stack(A)  # (T, B, ...)
    LP, R, ALIVE = np.stack(LP), np.stack(R), np.stack(ALIVE)
    with torch.no_grad():
        V = critic(torch.from_numpy(F).float(), torch.from_numpy(G).float()).double().numpy()
    adv = np.zeros_like(R)
    last = np.zeros(R.shape[1])
    for t in reversed(range(len(R))):
        nv = V[t + 1] if t + 1 < len(R) else 0.0
        delta = R[t] + GAMMA * nv * ALIVE[t] - V[t]
        last = delta + GAMMA * LAM * last * (ALIVE[t + 1] if t + 1 < len(R) else 0.0)
        adv[t] = last
    ret = adv + V
    keep = ALIVE.reshape(-1)
    T, B = R.shape
    return dict(F=F.reshape(T * B, *F.shape[2:])[keep], G=G.reshape(T * B, -1)[keep], A=A.reshape(T * B, -1)[keep],
                LP=LP.reshape(-1)[keep], ADV=adv.reshape(-1)[keep], RET=ret.reshape(-1)[keep],
                mean_return=float(R.sum(0).mean()))


def update(batches, actor_on=True):
    allv = np.concatenate([b["ADV"] for b in batches])
    mu_a, sd_a = allv.mean(), allv.std() + 1e-8
    kls = []
    for _ in range(EPOCHS):
        for b in batches:
            idx = rng.permutation(len(b["ADV"]))
            for s in range(0, len(idx), MINI):
                j = idx[s:s + MINI]
                f, g = torch.from_numpy(b["F"][j]), torch.from_numpy(b["G"][j])
                v = critic(f.float(), g.float())
                loss_c = ((v - torch.from_numpy(b["RET"][j]).float()) ** 2).mean()
                opt_c.zero_grad()
                loss_c.backward()
                opt_c.step()
                if not actor_on:
                    continue
                mu = actor.mean(f)
                std = actor.log_std.exp()
                a = torch.from_numpy(b["A"][j])
                logp = (-0.5 * ((a - mu) / std) ** 2 - actor.log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
                ratio = torch.exp(logp - torch.from_numpy(b["LP"][j]))
                adv = torch.from_numpy((b["ADV"][j] - mu_a) / sd_a)
                loss_a = -torch.min(ratio * adv, torch.clamp(ratio, 1 - CLIP, 1 + CLIP) * adv).mean()
                opt_a.zero_grad()
                loss_a.backward()
                nn.utils.clip_grad_norm_(actor.parameters(), 0.5)
                opt_a.step()
                with torch.no_grad():
                    actor.log_std.clamp_(math.log(0.05), math.log(0.5))
                    kls.append(float((torch.from_numpy(b["LP"][j]) - logp).mean()))
    return float(np.mean(kls)) if kls else 0.0


def val_score(params):
    rde, te = [], []
    for m in val_bodies:
        s = evaluate(m, task, params, episodes=VAL_EPISODES, seed=0, split="val", runner=runner_of(m),
                     branch=H).summary()
        rde.append(s["relative_distance_error"])
        te.append(s["tracking_error_mps"])
    return float(np.mean(rde)), float(np.mean(te))


t0 = time.perf_counter()
best = val_score(prior)
print(json.dumps({"it": 0, "val_rde": best[0], "val_te": best[1], "prior": True}), flush=True)
best_params, best_it = prior.copy(), 0
for it in range(iterations):
    picks = rng.choice(len(train_bodies), BODIES_PER_IT, replace=False)
    batches = [collect(train_bodies[i], it) for i in picks]
    kl = update(batches, actor_on=it >= 3)  # the critic first learns the prior's values
    row = {"it": it + 1, "return": float(np.mean([b["mean_return"] for b in batches])), "kl": kl,
           "std": float(actor.log_std.exp()), "s": round(time.perf_counter() - t0)}
    if (it + 1) % VAL_EVERY == 0:
        p = actor.flat()
        row["val_rde"], row["val_te"] = val_score(p)
        if row["val_rde"] < best[0]:
            best, best_params, best_it = (row["val_rde"], row["val_te"]), p, it + 1
            np.save(out_path, best_params)
    print(json.dumps(row), flush=True)
np.save(out_path.replace(".npy", "-last.npy"), actor.flat())
print(json.dumps({"best_it": best_it, "best_val_rde": best[0], "best_val_te": best[1]}), flush=True)
