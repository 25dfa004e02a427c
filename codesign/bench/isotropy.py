"""``codesign bench isotropy``: morphologies per second for the batch API on one core.

Baseline: the paper's formula written the straightforward way with numpy einsum,
``a = einsum('bkn,bn->bk', |einsum('kc,bnc->bkn', U, D)|, F)``, on all K directions, in chunks
of 64 morphologies so that its memory stays reasonable. Measured in the same run, on the same
random batch, best of ``--repeat`` runs; the report gives rates and the ratios.
"""

from __future__ import annotations

import argparse
import json
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--legs", type=int, default=20, help="legs per morphology (default 20)")
    p.add_argument("--directions", type=int, default=2048, metavar="K", help="sampled directions (default 2048)")
    p.add_argument("--batch", type=int, default=4000, help="morphologies per timed call (default 4000)")
    p.add_argument("--repeat", type=int, default=3, help="timed repetitions, best kept (default 3)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(single_thread=True)


def baseline_eta(directions, force_limits, lattice, chunk: int = 64):
    """The paper's eta, straightforwardly: every direction, every leg, einsum."""
    import numpy as np

    out = np.empty(len(directions))
    for s in range(0, len(directions), chunk):
        c = np.einsum("kc,bnc->bkn", lattice, directions[s:s + chunk])
        a = np.einsum("bkn,bn->bk", np.abs(c), force_limits[s:s + chunk])
        out[s:s + chunk] = a.min(axis=1) / a.max(axis=1)
    return out


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from codesign.errors import UserError
    from codesign.isotropy import direction_lattice, dynamic_isotropy_batch

    if args.legs < 4 or args.batch < 1 or args.repeat < 1:
        raise UserError("--legs must be >= 4, --batch and --repeat >= 1")
    rng = np.random.default_rng(args.seed)
    d = rng.standard_normal((args.batch, args.legs, 3))
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    f = np.full((args.batch, args.legs), 375.0)
    lattice = np.asarray(direction_lattice(args.directions))

    def best(fn):
        times, out = [], None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
        return min(times), out

    t_base, eta_base = best(lambda: baseline_eta(d, f, lattice))
    t_samp, eta_samp = best(lambda: dynamic_isotropy_batch(d, "sampled", args.directions, f))
    t_exact, eta_exact = best(lambda: dynamic_isotropy_batch(d, "exact", force_limits=f))
    result = {
        "legs": args.legs,
        "directions": args.directions,
        "batch": args.batch,
        "threads": "1 (OPENBLAS/OMP/MKL_NUM_THREADS=1)",
        "baseline_per_s": args.batch / t_base,
        "sampled_per_s": args.batch / t_samp,
        "exact_per_s": args.batch / t_exact,
        "sampled_speedup": t_base / t_samp,
        "exact_speedup": t_base / t_exact,
        "sampled_max_abs_diff_vs_baseline": float(np.max(np.abs(eta_samp - eta_base))),
        "exact_le_sampled": bool(np.all(eta_exact <= eta_samp + 1e-12)),
        "mean_eta_sampled": float(eta_samp.mean()),
        "mean_eta_exact": float(eta_exact.mean()),
    }
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"isotropy batch: {args.batch} random {args.legs}-leg morphologies, K = {args.directions}, one thread, best of {args.repeat}")
    print(f"  baseline einsum   {result['baseline_per_s']:10.0f} /s")
    print(f"  sampled (batch)   {result['sampled_per_s']:10.0f} /s   {result['sampled_speedup']:5.1f}x   "
          f"max |d eta| vs baseline {result['sampled_max_abs_diff_vs_baseline']:.1e}")
    print(f"  exact   (batch)   {result['exact_per_s']:10.0f} /s   {result['exact_speedup']:5.1f}x   "
          f"exact <= sampled: {result['exact_le_sampled']}")
    return 0
