"""Expert iteration against the planner: labels from the states the student visits, and the fit.

- :class:`WarmPlanner`: ``planner-full`` (it plans on each episode's own model: its physics and
  failed legs) whose sampling is centred on the student's own chunk. Its candidates are the
  student's chunk continued by the teacher's previous best plan (shifted to now), that previous
  plan alone, and Gaussian knot perturbations of the first; each label is the best of them, so it
  is the student's chunk plus the planner's best improvement on it.
- :func:`collect`: one body's episodes driven by the student (DAgger) or by the teacher (the first
  round, when the student knows nothing yet); every ``label_every`` control steps each live
  episode's state is labelled. Every ``repeat_every``-th label the teacher plans a second time
  from the same state with another stream: the two chunks' agreement is the labels' repeatability,
  the ceiling of any fit.
- :func:`fit`: Adam on the chunk's squared error plus the auxiliary heads' losses (failed legs:
  cross-entropy; friction: squared error), minibatches of one body each.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from codesign.control.planner import Planner, PlannerSettings
from codesign.control.student import StudentAgent, StudentArch, StudentFeatures, build_network
from codesign.errors import UserError
from codesign.sim.tasks import sample_episodes

__all__ = ["WarmPlanner", "Labels", "collect", "fit", "r_squared", "FRICTION_CENTRE", "FRICTION_SCALE"]

#: Friction targets are standardised with these (the middle and half width of the task's range).
FRICTION_CENTRE, FRICTION_SCALE = 0.45, 0.35


class WarmPlanner(Planner):
    """Predictive sampling centred on a given chunk (module docs). ``cfg``: planner-full's settings
    (its ``samples``, ``noise``, ``knots``, ``horizon_s``; no policy candidates)."""

    def __init__(self, session, runner, cfg: PlannerSettings, *, seed: int = 0, nthread: int | None = None) -> None:
        if cfg.candidates:
            raise UserError("the warm-started teacher takes no policy candidates (the student's chunk is its own)")
        super().__init__(session, runner, cfg, None, seed=seed, nthread=nthread)
        self.previous = np.zeros((session.size, self.n_plan, self.n))
        self.made_at = np.full(session.size, -1)  # control step of each episode's previous plan

    def centre(self, e: int, chunk: np.ndarray | None, k: int) -> tuple[np.ndarray, np.ndarray | None]:
        """(the student's chunk continued by the previous plan shifted to step ``k``, that shifted
        plan or None) for episode ``e``; ``chunk`` (T, n) in metres, None for no student."""
        base = None
        if self.made_at[e] >= 0:
            shift = np.clip(np.arange(self.n_plan) + k - self.made_at[e], 0, self.n_plan - 1)
            base = self.previous[e, shift]
        if chunk is None:
            return (base if base is not None else np.zeros((self.n_plan, self.n))), None
        t = min(chunk.shape[0], self.n_plan)
        centre = np.repeat(chunk[t - 1:t], self.n_plan, axis=0) if base is None else base.copy()
        centre[:t] = chunk[:t]
        return centre, base

    def propose(self, e: int, chunk: np.ndarray | None, k: int, rng: np.random.Generator) -> tuple[np.ndarray, int]:
        """(best plan (n_plan, n) in metres, which candidate: 0 the centre, 1 the previous plan, 2 a
        perturbation) from episode ``e``'s current state; nothing is committed."""
        cfg, h = self.cfg, self.h
        state = self.session.mujoco_state(e)
        centre, base = self.centre(e, chunk, k)
        fixed = [centre] + ([base] if base is not None else [])
        count = max(cfg.samples - len(fixed), 1)
        knots = cfg.noise * h * rng.standard_normal((count, cfg.knots, self.n))
        plans = np.clip(np.concatenate([np.stack(fixed), centre[None] + np.einsum("tk,skn->stn", self.interp, knots)]),
                        -h, h)
        scores = self._score(e, plans, state)
        best = int(np.argmax(scores))
        return plans[best], min(best, 2) if base is not None else (0 if best == 0 else 2)

    def commit(self, e: int, plan: np.ndarray, k: int) -> None:
        """Make ``plan`` episode ``e``'s previous plan, made at control step ``k``."""
        self.previous[e] = plan
        self.made_at[e] = k


@dataclass
class Labels:
    """One body's labelled states. Arrays: ``tokens`` (N, n, F) float32, ``chunks`` (N, n, T) the
    teacher's targets in half strokes, ``student`` (N, n, T) the student's chunk at that state,
    ``failed`` (N, n), ``friction`` (N,), ``episode`` (N,) the episode's position in the batch;
    ``repeat`` (M, 2, n, T) pairs of the teacher's chunks from one state; counters besides."""

    tokens: np.ndarray
    chunks: np.ndarray
    student: np.ndarray
    failed: np.ndarray
    friction: np.ndarray
    episode: np.ndarray
    repeat: np.ndarray
    picks: np.ndarray
    sim_steps: int
    core_seconds: float
    tracking_error_mps: np.ndarray

    def save(self, path) -> None:
        np.savez_compressed(path, **{k: np.asarray(v) for k, v in self.__dict__.items()})

    @classmethod
    def load(cls, path) -> "Labels":
        with np.load(path, allow_pickle=False) as d:
            values = {k: d[k] for k in d.files}
        values["sim_steps"] = int(values["sim_steps"])
        values["core_seconds"] = float(values["core_seconds"])
        return cls(**values)


def collect(morphology, task, seed: int, indices, *, student: StudentAgent | None, arch: StudentArch,
            teacher: PlannerSettings, drive: str = "student", label_every: int = 2, repeat_every: int = 10,
            rng_seed: int = 0, nthread: int = 1, split: str = "train") -> Labels:
    """Label one body's episodes ``indices`` of ``split`` (module docs). ``drive``: ``"student"``
    (DAgger: the student's first target each step) or ``"teacher"`` (the teacher's plan)."""
    from codesign.sim.runner import EpisodeRunner

    if drive not in ("student", "teacher"):
        raise UserError(f"drive must be student or teacher, got {drive!r}")
    if drive == "student" and student is None:
        raise UserError("a student-driven collection needs a student")
    c0 = time.process_time()
    runner = EpisodeRunner(morphology, nthread=nthread, backend="loop")
    batch = sample_episodes(task, morphology.n_legs, seed, indices, split)
    session = runner.start(batch, reward=False)
    planner = WarmPlanner(session.view(True), runner, teacher, seed=rng_seed, nthread=nthread)
    rng, rng2 = np.random.default_rng([rng_seed, 34, 1]), np.random.default_rng([rng_seed, 34, 2])
    features = StudentFeatures(arch)
    h, n, t_chunk = runner.config.half_stroke_m, morphology.n_legs, arch.chunk
    out = {k: [] for k in ("tokens", "chunks", "student", "failed", "friction", "episode", "picks")}
    repeat = []
    count = 0
    while not session.done:
        k = session.k
        tokens = features.update(session.observe())
        chunk = student.predict(tokens)[0] if student is not None else None  # (B, n, T) half strokes
        targets = np.zeros((session.size, n)) if chunk is None else h * chunk[:, :, 0]
        for e in np.flatnonzero(session.alive):
            warm = None if chunk is None else h * chunk[e].T
            if k % label_every == 0:
                plan, pick = planner.propose(e, warm, k, rng)
                planner.commit(e, plan, k)
                out["tokens"].append(tokens[e])
                out["chunks"].append(plan[:t_chunk].T / h)
                out["student"].append(np.zeros((n, t_chunk)) if chunk is None else chunk[e])
                out["failed"].append(batch.disabled[e].astype(np.float32))
                out["friction"].append(float(batch.friction[e]))
                out["episode"].append(e)
                out["picks"].append(pick)
                if repeat_every and count % repeat_every == 0:
                    again, _ = planner.propose(e, warm, k, rng2)
                    repeat.append(np.stack([plan[:t_chunk].T, again[:t_chunk].T]) / h)
                count += 1
            if drive == "teacher":
                step = min(k - planner.made_at[e], planner.n_plan - 1)
                targets[e] = planner.previous[e, step]
        session.step(session.targets_to_actions(targets))
    res = session.results()
    return Labels(tokens=np.asarray(out["tokens"], dtype=np.float32), chunks=np.asarray(out["chunks"], dtype=np.float32),
                  student=np.asarray(out["student"], dtype=np.float32), failed=np.asarray(out["failed"], dtype=np.float32),
                  friction=np.asarray(out["friction"], dtype=np.float32), episode=np.asarray(out["episode"], dtype=int),
                  repeat=np.asarray(repeat, dtype=np.float32).reshape(-1, 2, n, t_chunk),
                  picks=np.asarray(out["picks"], dtype=int), sim_steps=int(res.sim_steps + planner.sim_steps),
                  core_seconds=time.process_time() - c0, tracking_error_mps=res.tracking_error_mps)


def r_squared(label: np.ndarray, pred: np.ndarray) -> float:
    """1 - SSE / SST of ``pred`` against ``label`` over every element (pooled)."""
    label, pred = np.asarray(label, float).ravel(), np.asarray(pred, float).ravel()
    sst = float(((label - label.mean()) ** 2).sum())
    return float("nan") if sst == 0 else 1.0 - float(((label - pred) ** 2).sum()) / sst


def fit(weights: dict[str, np.ndarray], arch: StudentArch, data: list[Labels], *, epochs: int = 20, batch: int = 64,
        lr: float = 1e-3, aux: float = 0.1, seed: int = 0, progress=None) -> tuple[dict[str, np.ndarray], list[float]]:
    """Train from ``weights`` on ``data`` (one :class:`Labels` per body); (new weights, mean loss per epoch)."""
    import torch

    g = np.random.default_rng([seed, 34, 3])
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = build_network(arch)
    net.load_state_dict({k: torch.from_numpy(np.asarray(v).copy()) for k, v in weights.items()})
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    tensors = [tuple(torch.from_numpy(np.ascontiguousarray(a)) for a in
                     (d.tokens, d.chunks, d.failed, (d.friction - FRICTION_CENTRE) / FRICTION_SCALE)) for d in data
               if len(d.tokens)]
    if not tensors:
        raise UserError("no labels to fit")
    bce = torch.nn.BCEWithLogitsLoss()
    losses = []
    for epoch in range(epochs):
        batches = [(i, idx) for i, t in enumerate(tensors) for idx in np.array_split(
            g.permutation(len(t[0])), max(1, -(-len(t[0]) // batch)))]
        order = g.permutation(len(batches))
        total, seen = 0.0, 0
        for j in order:
            i, idx = batches[j]
            x, y, f, mu = (t[torch.from_numpy(idx)] for t in tensors[i])
            chunk, failed, friction = net(x)
            loss = ((chunk - y) ** 2).mean() + aux * (bce(failed, f) + ((friction - mu) ** 2).mean())
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
            seen += len(idx)
        losses.append(total / seen)
        if progress is not None:
            progress(f"epoch {epoch + 1}/{epochs}: loss {losses[-1]:.4f}")
    return {k: v.detach().numpy().copy() for k, v in net.state_dict().items()}, losses
