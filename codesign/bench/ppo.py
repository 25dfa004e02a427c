"""PPO (stable-baselines3) on the same robot and task: the peer a user would otherwise pick.

Optional: needs ``pip install -e '.[bench]'`` (stable-baselines3, CPU torch). The environment
is a stable-baselines3 ``VecEnv`` over one :class:`~codesign.sim.runner.Session` of
``n_envs`` training episodes; all episodes have the same length, so they end together and the
whole batch restarts on the next training episodes. Observation: core rotation matrix (9),
angular velocity (3), linear velocity (3), command (2), leg extensions / 0.105 m, leg
velocities, contacts, previous actions (4 n): the paper's proprioceptive inputs plus the
command. Reward: Table S3 per control step.
"""

from __future__ import annotations

import time

import numpy as np

from codesign.errors import UserError
from codesign.sim.tasks import sample_episodes

__all__ = ["train_ppo", "ppo_policy", "observation_vector"]


def observation_vector(obs) -> np.ndarray:
    b = obs.leg_pos.shape[0]
    return np.concatenate([obs.rotation.reshape(b, 9), obs.ang_vel, obs.lin_vel, obs.command,
                           obs.leg_pos / 0.105, obs.leg_vel, obs.contact, obs.prev_action], axis=1).astype(np.float32)


def _require_sb3():
    try:
        import gymnasium  # noqa: F401
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        raise UserError("--ppo needs stable-baselines3 and torch: pip install -e '.[bench]'") from None


def _make_env(runner, task, n_envs: int, seed: int):
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecEnv


    n = runner.n

    class ArgusVecEnv(VecEnv):
        def __init__(self):
            dim = 17 + 4 * n
            super().__init__(n_envs, gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32),
                             gym.spaces.Box(-1.0, 1.0, (n,), np.float32))
            self._batch = 0
            self._session = None
            self._actions = None

        def _new_session(self):
            eps = sample_episodes(task, n, seed, range(self._batch * n_envs, (self._batch + 1) * n_envs), "train")
            self._batch += 1
            self._session = runner.start(eps, reward=True)
            return observation_vector(self._session.observe())

        def reset(self):
            return self._new_session()

        def step_async(self, actions):
            self._actions = np.asarray(actions, dtype=float)

        def step_wait(self):
            s = self._session
            rew = s.step(self._actions).astype(np.float32)
            if s.done:
                terminal = observation_vector(s.observe())
                obs = self._new_session()
                dones = np.ones(n_envs, dtype=bool)
                infos = [{"terminal_observation": terminal[i], "TimeLimit.truncated": True} for i in range(n_envs)]
            else:
                obs = observation_vector(s.observe())
                dones = np.zeros(n_envs, dtype=bool)
                infos = [{} for _ in range(n_envs)]
            return obs, rew, dones, infos

        def close(self):
            self._session = None

        def get_attr(self, attr_name, indices=None):
            return [getattr(self, attr_name)] * n_envs

        def set_attr(self, attr_name, value, indices=None):
            setattr(self, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [None] * n_envs

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * n_envs

        def seed(self, seed=None):
            return [seed] * n_envs

    return ArgusVecEnv()


def train_ppo(runner, task, *, budget_s: float, seed: int = 0, n_envs: int = 32):
    """PPO with stable-baselines3 defaults for ``budget_s`` wall seconds; returns the model."""
    _require_sb3()
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)  # the simulator already uses every core

    class WallClock(BaseCallback):
        def __init__(self):
            super().__init__()
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            return time.perf_counter() - self.t0 < budget_s

    env = _make_env(runner, task, n_envs, seed)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=512, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=10**9, callback=WallClock())
    return model


def ppo_policy(model):
    def policy(obs):
        action, _ = model.predict(observation_vector(obs), deterministic=True)
        return np.asarray(action, dtype=float)

    return policy
