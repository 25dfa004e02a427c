"""The prior with a small nonlinear branch: tanh(linear prior + v . tanh(U raw + c)) per leg.

The branch reads 13 raw inputs (leg axis a1 a2 a3 in the command frame, the five non-constant
global modulators, the five own-state inputs) so that its hidden units can gate pushing on load
and geometry, which the linear class cannot. It starts at the shipped prior (v = 0), so the
search can only keep or improve the prior's validation score. Trained with the README's
train-prior protocol (same bodies, validation bodies and fitness), all parameters searched.

Usage: python experiments/residual_prior.py HIDDEN GENERATIONS SIGMA0 OUT.npy
"""
import argparse
import sys

import numpy as np

import codesign.control.training as training
from codesign.control.policy import SharedLegPolicy
from codesign.control.prior import load_prior

RAW = [1, 2, 3, 9, 18, 27, 36, 45, 54, 55, 56, 57, 58]


class ResidualLegPolicy:
    def __init__(self, h):
        self.h, self.lin = h, SharedLegPolicy(())
        self.hidden = ("residual", h)
        self.n_inputs = self.lin.n_inputs
        self.n_params = self.lin.n_params + len(RAW) * h + 2 * h

    def act(self, params, features):
        params = np.asarray(params, dtype=float)
        single = params.ndim == 1
        if single:
            params, features = params[None], features[None]
        k, nl, h, r = params.shape[0], self.lin.n_params, self.h, len(RAW)
        w, b = params[:, :nl - 1], params[:, nl - 1]
        U = params[:, nl:nl + r * h].reshape(k, r, h)
        c = params[:, nl + r * h:nl + r * h + h]
        v = params[:, nl + r * h + h:]
        lin = np.einsum("kenf,kf->ken", features, w) + b[:, None, None]
        hid = np.tanh(np.einsum("kenf,kfh->kenh", features[..., RAW], U) + c[:, None, None, :])
        out = np.tanh(lin + np.einsum("kenh,kh->ken", hid, v))
        return out[0] if single else out

    def initial(self, rng):
        prior = load_prior(self.lin)
        U = rng.standard_normal(len(RAW) * self.h) * 1.5 / np.sqrt(len(RAW))
        return np.concatenate([prior, U, np.zeros(self.h), np.zeros(self.h)])


if __name__ == "__main__":
    h, gens, sigma, out = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    arch = ResidualLegPolicy(h)
    training.SharedLegPolicy = lambda hidden=(): arch  # train_prior builds its arch from cfg.hidden
    from codesign.cli.train_cmd import _pool
    args = argparse.Namespace(search_space="search_spaces/redundancy.yaml", seed=0, bodies=48, val_bodies=6,
                              thomson="6-40:2")
    train_bodies, val_bodies = _pool(args)
    cfg = training.TrainConfig(generations=gens, sim_steps=None, max_wall_s=None, population=16, val_every=5,
                               sigma0=sigma, warm_start=False, adapt="full", seed=0)
    x0 = arch.initial(np.random.default_rng(0))
    res = training.train_prior(train_bodies, "flat", cfg, 4, val_morphologies=val_bodies, init_params=x0,
                               progress=lambda s: print(s, flush=True))
    np.save(out, res.params)
    print(f"val {res.init_val:+.4f} -> {res.val:+.4f} (gen {res.chosen_generation}); {res.core_seconds:.0f} core-s")
