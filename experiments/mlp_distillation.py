"""DAgger from the MPC reference into a shared-leg MLP (hidden tanh layers), on one body.

Usage: python experiments/mlp_distillation.py TRIAL [EPISODES] [HIDDEN e.g. 64,64] [LABELS action|target]
Scores on 32 `val` episodes of seed 99 (never `eval`). Figures: see the issue note.
"""
import sys
import time
from pathlib import Path

import numpy as np
import provenance
import torch
from mpc_distillation import collect as _collect  # the script's folder is on sys.path when it is run

from codesign.results.reader import load, morphology_of
from codesign.control.policy import SharedLegPolicy
from codesign.control.training import TrainConfig, evaluate, start_params
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config

torch.set_num_threads(1)
OUT = Path(__file__).resolve().parent / "output" / "mlp_distillation"


def collect(*args, **kw):
    return _collect(*args, nthread=1, **kw)


def fit(arch, X, Y, epochs=60, seed=0, x0=None):
    """Adam on the MSE of tanh outputs; parameters in SharedLegPolicy's flat layout."""
    g = torch.Generator().manual_seed(seed)
    shapes = arch.shapes()
    if x0 is None:
        x0 = arch.init_params(np.random.default_rng(seed), scale=1.0)
    layers, off = [], 0
    for a, b in shapes:
        w = torch.tensor(x0[off:off + a * b].reshape(a, b), requires_grad=True)
        off += a * b
        c = torch.tensor(x0[off:off + b], requires_grad=True)
        off += b
        layers.append((w, c))
    params = [p for layer in layers for p in layer]
    opt = torch.optim.Adam(params, lr=3e-3)
    Xt, Yt = torch.tensor(X), torch.tensor(Y)
    n = len(Xt)
    for _ in range(epochs):
        perm = torch.randperm(n, generator=g)
        for i in range(0, n, 512):
            idx = perm[i:i + 512]
            h = Xt[idx]
            for d, (w, c) in enumerate(layers):
                h = h @ w + c
                if d < len(layers) - 1:
                    h = torch.tanh(h)
            loss = ((torch.tanh(h[:, 0]) - Yt[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    flat = np.concatenate([p.detach().numpy().ravel() for layer in layers for p in layer])
    pred = arch.act(flat, X[None])[0]
    r2 = 1 - ((pred - Y) ** 2).mean() / Y.var()
    return flat, float(r2)


if __name__ == "__main__":
    provenance.announce()
    t = int(sys.argv[1])
    n_ep = int(sys.argv[2]) if len(sys.argv) > 2 else 8
    hidden = tuple(int(h) for h in sys.argv[3].split(",")) if len(sys.argv) > 3 else (64, 64)
    labels = sys.argv[4] if len(sys.argv) > 4 else "action"
    rounds = int(sys.argv[5]) if len(sys.argv) > 5 else 4
    trials, ev = load("results/redundancy-small-v2")
    by = trials.set_index("trial")
    m = morphology_of(by.loc[t].to_dict() | {"trial": t})
    task = default_config("flat")
    arch = SharedLegPolicy(hidden)
    prior = start_params(SharedLegPolicy(()), TrainConfig())[0]
    r = EpisodeRunner(m, nthread=1)

    def val(p, h):
        s = evaluate(m, task, p, episodes=32, seed=99, runner=r, split="val", hidden=h).summary()
        return f"te {s['tracking_error_mps']:.3f} rde {s['relative_distance_error']:.3f} succ {s['success_rate']:.2f}"

    print(t, m.n_legs, "prior", val(prior, ()), flush=True)
    t0 = time.perf_counter()
    X, Y = collect(m, task, 5, range(n_ep), "train", labels=labels)
    w, r2 = fit(arch, X, Y)
    print("BC", X.shape, f"r2 {r2:.2f}", val(w, hidden), f"{time.perf_counter()-t0:.0f}s", flush=True)
    for it in range(rounds):
        X2, Y2 = collect(m, task, 5, range(100 + it * n_ep, 100 + (it + 1) * n_ep), "train", student=w, arch=arch,
                         beta=0.5 if it == 0 else 0.0, rng_seed=it + 1, labels=labels)
        X, Y = np.concatenate([X, X2]), np.concatenate([Y, Y2])
        w, r2 = fit(arch, X, Y, x0=w, epochs=40)
        print("DAgger", it, X.shape, f"r2 {r2:.2f}", val(w, hidden), f"{time.perf_counter()-t0:.0f}s", flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    out = OUT / f"mlp_dagger_{t}_{'-'.join(map(str, hidden))}_{labels}.npy"
    np.save(out, w)
    provenance.stamp(out)
