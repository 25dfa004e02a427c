"""Physics backends of :class:`~codesign.sim.runner.EpisodeRunner`: B episodes stepped together.

Two backends produce identical records (``tests/sim/test_sim_runner.py`` checks it): ``"batch"``
(fast: all episodes in one ``mujoco.batch.Batch`` on a thread pool, the GIL released while MuJoCo
steps) and ``"loop"`` (one ``MjData`` per episode stepped with ``mj_step`` from Python, the slow
reference). Both expose ``qpos``, ``qvel`` and ``ctrl`` as (B, dim) arrays, ``forward()``,
``warnings()`` (B, number of MuJoCo warning kinds) and ``rollout(nstep, alive, out)``, which fills
``out[key]`` (len(alive), nstep, dim) for every key of :data:`RECORD` and returns the positions in
``alive`` whose step failed.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BACKENDS", "BatchBackend", "LoopBackend", "RECORD"]

#: What a rollout records at every substep.
RECORD = ("qpos", "qvel", "actuator_force", "actuator_velocity", "sensordata")


class BatchBackend:
    """All episodes in one ``mujoco.batch.Batch`` on ``nthread`` threads."""

    def __init__(self, models, nthread: int):
        from mujoco import batch as mjb

        self._mjb = mjb
        self.batch = mjb.Batch(models[0], nsim=len(models), nthread=nthread)
        self.batch.set_models(models)
        self.batch.reset()
        self.qpos = self.batch.bind("qpos")
        self.qvel = self.batch.bind("qvel")
        self.ctrl = self.batch.bind("ctrl")

    def forward(self) -> None:
        self.batch.forward()

    def warnings(self) -> np.ndarray:
        return self.batch.warning[:, :, 0].copy()

    def rollout(self, nstep: int, alive: np.ndarray, out: dict) -> np.ndarray:
        """Step the alive episodes; return the positions (in ``alive``) that MuJoCo failed."""
        try:
            self.batch.rollout(nstep, record=RECORD, ids=alive, out=out)
        except self._mjb.SimulationError as exc:
            return np.searchsorted(alive, exc.ids)
        return np.zeros(0, dtype=int)


class LoopBackend:
    """Reference: one ``MjData`` per episode, ``mj_step`` called from Python."""

    def __init__(self, models, nthread: int):
        import mujoco

        self._mujoco = mujoco
        self.models = models
        self.datas = [mujoco.MjData(m) for m in models]
        self.qpos = np.zeros((len(models), models[0].nq))
        self.qvel = np.zeros((len(models), models[0].nv))
        self.ctrl = np.zeros((len(models), models[0].nu))
        for k, (m, d) in enumerate(zip(models, self.datas)):
            mujoco.mj_resetData(m, d)
            self.qpos[k] = d.qpos
            self.qvel[k] = d.qvel

    def forward(self) -> None:
        for k, (m, d) in enumerate(zip(self.models, self.datas)):
            d.qpos[:] = self.qpos[k]
            d.qvel[:] = self.qvel[k]
            d.ctrl[:] = self.ctrl[k]
            self._mujoco.mj_forward(m, d)

    def warnings(self) -> np.ndarray:
        return np.array([[w.number for w in d.warning] for d in self.datas])

    def rollout(self, nstep: int, alive: np.ndarray, out: dict) -> np.ndarray:
        # mj_step never raises; trouble shows as a MuJoCo warning, which the session checks after
        # the period for both backends. So this backend has no failures of its own to return.
        for pos, k in enumerate(alive):
            m, d = self.models[k], self.datas[k]
            d.ctrl[:] = self.ctrl[k]
            before = sum(w.number for w in d.warning)
            for s in range(nstep):
                self._mujoco.mj_step(m, d)
                if sum(w.number for w in d.warning) > before:
                    # As the batch does: stop stepping, repeat the last records.
                    for key in RECORD:
                        out[key][pos, s:] = out[key][pos, s - 1] if s else getattr(d, key)
                    break
                for key in RECORD:
                    out[key][pos, s] = getattr(d, key)
            self.qpos[k] = d.qpos
            self.qvel[k] = d.qvel
        return np.zeros(0, dtype=int)


#: The physics backends by name (``EpisodeRunner(backend=...)``).
BACKENDS = {"batch": BatchBackend, "loop": LoopBackend}
