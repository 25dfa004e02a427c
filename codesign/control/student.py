"""The universal student: one network for every body, a token per leg, attention across legs.

A controller that acts like the planner and costs what a policy costs (issue 34). Every control
step (25 Hz) each leg becomes a token (:class:`StudentFeatures`):

- the leg's direction in the body frame (3);
- its own state over the last ``history`` control steps, newest first: extension / 0.105 m,
  velocity / 0.5 m/s, foot contact, previous action (4 per step);
- the body's state over the same steps, broadcast to every token: gravity in the body frame and
  angular velocity / 3 rad/s (6 per step);
- the command in the body frame / 0.8 m/s (3) and the leg count / 32 (1).

The base linear velocity is not read (the paper's actor does not observe it). A small
transformer encoder (:class:`StudentArch`: width 64, 2 layers, 4 heads) mixes the tokens, and
per leg a head outputs a *chunk*: target extensions (units of the half stroke, through tanh) for
the next ``chunk`` control steps. The agent predicts a chunk every ``replan_every`` control
steps and follows it in between; the session inverts the action filter
(:meth:`~codesign.sim.runner.Session.targets_to_actions`), as for the planners. Two auxiliary
heads estimate, from the same history, whether each leg has failed (a logit per token) and the
episode's friction (from the mean token); they are trained against the episode's truth and never
act.

The weights are an ``.npz`` (:func:`save_weights`): the network's tensors and its architecture
as JSON. torch is needed to run the network (``pip install codesign[learn]``) and is imported only
where it is used. Training (expert iteration against the planner) is :mod:`codesign.control.distill`.
"""

from __future__ import annotations

import io
import json
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from codesign import __version__
from codesign.control.base import Agent, Controller, ControllerSettings, Learned, register_controller
from codesign.errors import UserError
from codesign.fileio import atomic_write_bytes

__all__ = ["StudentArch", "StudentFeatures", "StudentSettings", "StudentAgent", "StudentController", "STUDENT_FILE",
           "build_network", "save_weights", "load_weights", "random_weights", "packaged_student"]

#: The packaged student's resource name (``codesign/data``); absent until a pilot passes its gate.
STUDENT_FILE = "student.npz"
_EXT_SCALE = 0.105
_VEL_SCALE = 0.5
_ANG_SCALE = 3.0
_CMD_SCALE = 0.8
_LEG_SCALE = 32.0
LEG_FRAME = 4
BODY_FRAME = 6


@dataclass(frozen=True)
class StudentArch:
    """The network's shape: ``history`` control steps of each token's state, a chunk of ``chunk``
    control steps, a transformer encoder of ``layers`` layers of width ``width`` and ``heads`` heads."""

    history: int = 12
    chunk: int = 8
    width: int = 64
    layers: int = 2
    heads: int = 4

    def __post_init__(self) -> None:
        for key in ("history", "chunk", "width", "layers", "heads"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise UserError(f"student {key} must be an integer >= 1, got {v!r}")
        if self.width % self.heads:
            raise UserError(f"student width ({self.width}) must be a multiple of heads ({self.heads})")

    @property
    def n_inputs(self) -> int:
        """Inputs per token."""
        return 3 + self.history * (LEG_FRAME + BODY_FRAME) + 3 + 1


class StudentFeatures:
    """Tokens (B, n, :attr:`StudentArch.n_inputs`) from a session's observations, one call per
    control step (:meth:`update`); the first observation fills the whole history."""

    def __init__(self, arch: StudentArch) -> None:
        self.arch = arch
        self.legs: np.ndarray | None = None  # (B, H, n, 4), newest first
        self.body: np.ndarray | None = None  # (B, H, 6)

    def update(self, obs) -> np.ndarray:
        leg = np.stack([obs.leg_pos / _EXT_SCALE, obs.leg_vel / _VEL_SCALE, obs.contact, obs.prev_action], axis=-1)
        body = np.concatenate([obs.gravity_body, obs.ang_vel / _ANG_SCALE], axis=-1)
        if self.legs is None or self.legs.shape[0] != leg.shape[0]:
            self.legs = np.repeat(leg[:, None], self.arch.history, axis=1)
            self.body = np.repeat(body[:, None], self.arch.history, axis=1)
        else:
            self.legs = np.concatenate([leg[:, None], self.legs[:, :-1]], axis=1)
            self.body = np.concatenate([body[:, None], self.body[:, :-1]], axis=1)
        b, n = leg.shape[0], leg.shape[1]
        cmd = np.zeros((b, 3))
        cmd[:, :2] = obs.command
        cmd_body = np.einsum("bji,bj->bi", obs.rotation, cmd) / _CMD_SCALE  # R^T c: world to body
        per_body = np.concatenate([self.body.reshape(b, -1), cmd_body, np.full((b, 1), n / _LEG_SCALE)], axis=-1)
        tokens = np.concatenate([
            np.broadcast_to(np.asarray(obs.leg_dirs, dtype=float)[None], (b, n, 3)),
            self.legs.transpose(0, 2, 1, 3).reshape(b, n, -1),
            np.broadcast_to(per_body[:, None], (b, n, per_body.shape[-1])),
        ], axis=-1)
        return tokens.astype(np.float32)


def build_network(arch: StudentArch):
    """The torch module of ``arch``: ``forward(tokens (B, n, F)) -> (chunk (B, n, T) in [-1, 1],
    failed-leg logits (B, n), friction (B,))``."""
    import torch
    from torch import nn

    class StudentNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            d = arch.width
            self.embed = nn.Sequential(nn.Linear(arch.n_inputs, d), nn.GELU(), nn.Linear(d, d))
            layer = nn.TransformerEncoderLayer(d, arch.heads, dim_feedforward=2 * d, dropout=0.0, batch_first=True,
                                               norm_first=True)
            self.encoder = nn.TransformerEncoder(layer, arch.layers, enable_nested_tensor=False)
            self.norm = nn.LayerNorm(d)
            self.chunk = nn.Linear(d, arch.chunk)
            self.failed = nn.Linear(d, 1)
            self.friction = nn.Linear(d, 1)

        def forward(self, x: "torch.Tensor"):
            z = self.norm(self.encoder(self.embed(x)))
            return torch.tanh(self.chunk(z)), self.failed(z)[..., 0], self.friction(z.mean(dim=1))[..., 0]

    return StudentNet()


def random_weights(arch: StudentArch, seed: int) -> dict[str, np.ndarray]:
    """A freshly initialised network's tensors (torch's default initialisation, seeded)."""
    import torch

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        net = build_network(arch)
    return {k: v.detach().numpy().copy() for k, v in net.state_dict().items()}


def save_weights(path: str | Path, weights: dict[str, np.ndarray], arch: StudentArch,
                 meta: dict[str, Any] | None = None) -> Path:
    """Write the network's tensors and architecture to ``path`` (``.npz``), atomically."""
    path = Path(path)
    if path.suffix != ".npz":
        raise UserError(f"{path}: student weights are an .npz file")
    info = {"arch": asdict(arch), "package_version": __version__, **(meta or {})}
    buf = io.BytesIO()
    np.savez(buf, __student__=np.array(json.dumps(info, sort_keys=True)), **{f"w:{k}": v for k, v in weights.items()})
    return atomic_write_bytes(path, buf.getvalue())


def load_weights(path: str | Path) -> tuple[dict[str, np.ndarray], StudentArch, dict[str, Any]]:
    """(tensors, architecture, the rest of the record) of weights :func:`save_weights` wrote."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            if "__student__" not in data:
                raise UserError(f"{path}: not student weights (no __student__ record)")
            info = json.loads(str(data["__student__"]))
            weights = {k[2:]: data[k].copy() for k in data.files if k.startswith("w:")}
    except FileNotFoundError:
        raise UserError(f"{path}: no such student weights") from None
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: student weights (.npz), got {exc}") from None
    arch = StudentArch(**info.pop("arch"))
    return weights, arch, info


def packaged_student() -> Path | None:
    """The packaged student's path, or None where this installation ships none."""
    path = resources.files("codesign") / "data" / STUDENT_FILE
    return Path(str(path)) if path.is_file() else None


class StudentAgent(Agent):
    """The student acting in a session: a chunk every ``replan_every`` control steps, followed in between."""

    def __init__(self, weights: dict[str, np.ndarray], arch: StudentArch, replan_every: int = 1,
                 meta: dict[str, Any] | None = None) -> None:
        if isinstance(replan_every, bool) or not isinstance(replan_every, int) or not 1 <= replan_every <= arch.chunk:
            raise UserError(f"student replan_every must be an integer in [1, {arch.chunk}], got {replan_every!r}")
        self.weights, self.arch, self.replan_every = weights, arch, int(replan_every)
        self.meta = dict(meta or {})
        self._net = None
        self._features: StudentFeatures | None = None
        self._chunk: np.ndarray | None = None
        self._since = 0
        self._h = 0.0

    @property
    def network(self):
        """The torch module with these weights (built on first use)."""
        if self._net is None:
            import torch

            net = build_network(self.arch)
            net.load_state_dict({k: torch.from_numpy(np.asarray(v)) for k, v in self.weights.items()})
            net.eval()
            self._net = net
        return self._net

    def predict(self, tokens: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(chunk (B, n, T) in half strokes, failed-leg probabilities (B, n), friction (B,)) for tokens."""
        import torch

        with torch.no_grad():
            chunk, failed, friction = self.network(torch.from_numpy(np.ascontiguousarray(tokens)))
        return chunk.numpy().astype(float), torch.sigmoid(failed).numpy().astype(float), friction.numpy().astype(float)

    def begin(self, session, runner) -> None:
        self._features = StudentFeatures(self.arch)
        self._chunk, self._since, self._h = None, self.replan_every, runner.config.half_stroke_m

    def targets(self, session) -> np.ndarray:
        """(B, n) target extensions (m) for this control step."""
        tokens = self._features.update(session.observe())
        if self._since >= self.replan_every or self._chunk is None:
            self._chunk, _, _ = self.predict(tokens)
            self._since = 0
        out = self._h * self._chunk[:, :, self._since]
        self._since += 1
        return out

    def act(self, session) -> np.ndarray:
        return session.targets_to_actions(self.targets(session))

    def save(self, path: str | Path) -> Path:
        return save_weights(path, self.weights, self.arch, {"replan_every": self.replan_every, **self.meta})

    @classmethod
    def load(cls, path: str | Path, replan_every: int | None = None) -> "StudentAgent":
        weights, arch, info = load_weights(path)
        every = int(info.pop("replan_every", 1)) if replan_every is None else replan_every
        info.pop("package_version", None)
        return cls(weights, arch, every, info)

    def describe(self) -> dict[str, Any]:
        return {"replan_every": self.replan_every, "arch": asdict(self.arch)}


@dataclass(frozen=True)
class StudentSettings(ControllerSettings):
    """Which student and how it acts.

    Attributes:
      weights: ``"packaged"`` (the student that ships with the package), ``"random"`` (a freshly
        initialised network of the default architecture, seeded by ``seed``: for tests and as the
        start of training) or the path of an ``.npz`` that :func:`save_weights` wrote.
      replan_every: control steps between chunks (1: a new chunk every step, its first target taken).
      seed: seeds the ``"random"`` network.
    """

    weights: str = "packaged"
    replan_every: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.weights, str) or not self.weights:
            raise UserError(f"student weights must be 'packaged', 'random' or a path, got {self.weights!r}")
        if isinstance(self.replan_every, bool) or not isinstance(self.replan_every, int) or self.replan_every < 1:
            raise UserError(f"student replan_every must be an integer >= 1, got {self.replan_every!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise UserError(f"student seed must be an integer >= 0, got {self.seed!r}")


@register_controller
class StudentController(Controller):
    """The universal student, zero shot (module docs)."""

    name = "student"
    Settings = StudentSettings
    description = "one network for every body, taught by the planner (zero shot; needs torch)"

    def agent(self) -> StudentAgent:
        """The agent these settings name."""
        s = self.settings
        if s.weights == "random":
            arch = StudentArch()
            return StudentAgent(random_weights(arch, s.seed), arch, s.replan_every, {"weights": "random", "seed": s.seed})
        path = packaged_student() if s.weights == "packaged" else Path(s.weights)
        if path is None:
            raise UserError("this installation ships no student (codesign/data/student.npz); give weights: PATH")
        return StudentAgent.load(path, s.replan_every)

    def learn(self, morphology, task, *, seed, sim_steps=None, nthread=None, progress=None) -> Learned:
        return Learned(self.agent())

    def load(self, path) -> StudentAgent:
        return StudentAgent.load(path)
