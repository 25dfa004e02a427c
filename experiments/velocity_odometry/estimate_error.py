"""RMS error of base-velocity estimates against the true velocity on 16 val episodes of the shipped prior.
Usage: python experiments/velocity_odometry/estimate_error.py dodecahedron
"""
import sys, numpy as np
from codesign.morphology.generators import parse as parse_morphology
from codesign.control.policy import FeatureMap, SharedLegPolicy, ROLL_RADIUS_M
from codesign.control.training import TrainConfig, start_params
from codesign.sim.runner import EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes
spec = sys.argv[1]; taskname = sys.argv[2] if len(sys.argv) > 2 else "flat"
m = parse_morphology(spec); task = default_config(taskname)
arch = SharedLegPolicy(()); prior = start_params(arch, TrainConfig())[0]
fmap = FeatureMap("proprio"); rec = []; st = {}
DT = 0.04
def rotvec(Rrel):
    # (B,3,3) -> (B,3) axis*angle
    c = np.clip((np.trace(Rrel, axis1=1, axis2=2) - 1) / 2, -1, 1); th = np.arccos(c)
    v = np.stack([Rrel[:, 2, 1] - Rrel[:, 1, 2], Rrel[:, 0, 2] - Rrel[:, 2, 0], Rrel[:, 1, 0] - Rrel[:, 0, 1]], 1)
    s = np.sin(th); k = np.where(s > 1e-6, th / (2 * np.where(s > 1e-6, s, 1)), 0.5)
    return v * k[:, None]
def odom(axis, ext, extrate, w, tau=0.01, rf=0.06):
    p = axis * (0.52 + ext)[..., None]; pz = p[..., 2]
    wt = np.exp(-(pz - pz.min(axis=1, keepdims=True)) / tau); wt /= wt.sum(axis=1, keepdims=True)
    r = p + np.array([0, 0, -rf])
    v_i = -np.cross(w[:, None, :], r) - axis * extrate[..., None]
    return np.einsum("bn,bni->bi", wt, v_i)
def pol(obs):
    f = fmap(obs)
    if obs.time_s == 0: st.clear()
    est = {}
    est["odom_noisy_w"] = odom(obs.leg_axis, obs.leg_pos, obs.leg_vel, obs.ang_vel)
    if "R" in st:
        w_rot = rotvec(obs.rotation @ np.transpose(st["R"], (0, 2, 1))) / DT
        rate = (obs.leg_pos - st["q"]) / DT
        # mid-interval geometry
        ax = 0.5 * (obs.leg_axis + st["ax"]); ext = 0.5 * (obs.leg_pos + st["q"])
        est["odom_rot_w"] = odom(ax, ext, obs.leg_vel, w_rot)
        est["odom_rot_w_dq"] = odom(ax, ext, rate, w_rot)
        est["roll_rot_w"] = ROLL_RADIUS_M * np.stack([w_rot[:, 1], -w_rot[:, 0], 0 * w_rot[:, 0]], 1)
        # true mid-interval velocity for fairness with interval averages
        rec.append((obs.lin_vel[:, :2].copy(), {k: v[:, :2] for k, v in est.items()}, obs.time_s))
    st["R"], st["q"], st["ax"] = obs.rotation.copy(), obs.leg_pos.copy(), obs.leg_axis.copy()
    return arch.act(prior, f)
r = EpisodeRunner(m, nthread=2)
batch = sample_episodes(task, m.n_legs, 99, range(16), "val")
s = r.run(batch, pol, reward=True).summary()
print(spec, taskname, f"te {s['tracking_error_mps']:.3f}")
true = np.concatenate([x[0] for x in rec if x[2] > 0.5])
for name in rec[0][1]:
    est = np.concatenate([x[1][name] for x in rec if x[2] > 0.5]); err = np.linalg.norm(est - true, axis=1)
    print(f"{name}: rms {np.sqrt((err**2).mean()):.3f} median {np.median(err):.3f}")
