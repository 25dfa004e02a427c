"""Render one episode with MuJoCo's offscreen renderer: an .mp4 video or a .png strip.

The renderer needs an OpenGL backend; without a display MuJoCo uses EGL or OSMesa, chosen
with ``MUJOCO_GL`` (default here: ``egl``). Video needs ``ffmpeg`` on the PATH (matplotlib's
writer); a ``.png`` strip needs nothing else.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from codesign.errors import UserError
from codesign.fileio import atomic_path

__all__ = ["render_episode", "render_frames", "opengl_available"]


def _setup_gl() -> None:
    if "mujoco" not in __import__("sys").modules and not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "egl")


def opengl_available() -> bool:
    """Whether an offscreen OpenGL context can be made here."""
    _setup_gl()
    try:
        import mujoco

        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
        mujoco.Renderer(model, 16, 16).close()
        return True
    except Exception:  # noqa: BLE001 - any failure means "no usable backend"
        return False


def render_frames(model, qpos: np.ndarray, width: int = 480, height: int = 360, camera: str = "track") -> np.ndarray:
    """(T, H, W, 3) uint8 frames of the states ``qpos`` (T, nq)."""
    _setup_gl()
    import mujoco

    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001 - MuJoCo raises several types for a missing backend
        backend = os.environ.get("MUJOCO_GL", "default")
        raise UserError(f"no OpenGL backend for offscreen rendering (MUJOCO_GL={backend}): {exc}; "
                        "install EGL or OSMesa, or set MUJOCO_GL") from None
    data = mujoco.MjData(model)
    frames = np.empty((len(qpos), height, width, 3), dtype=np.uint8)
    try:
        for k, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            frames[k] = renderer.render()
    finally:
        renderer.close()
    return frames


def render_episode(spec: str, output: str | Path, *, policy_path: str | None = None, task: str = "flat", seed: int = 0,
                   episode: int = 0, frames: int = 8, fps: int = 25) -> Path:
    """Run episode ``episode`` of the eval stream of ``seed`` and write it to ``output``."""
    _setup_gl()  # before anything imports mujoco
    from codesign.control.io import load_policy
    from codesign.control.pipeline import task_config
    from codesign.control.training import population_policy
    from codesign.morphology import parse
    from codesign.sim.runner import EpisodeRunner
    from codesign.sim.scripted import passive
    from codesign.sim.tasks import sample_episodes

    out = Path(output)
    suffix = out.suffix.lower()
    if suffix not in (".mp4", ".png"):
        raise UserError(f"--output: expected a .mp4 or .png file, got {output}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise UserError("writing .mp4 needs ffmpeg on the PATH; write a .png strip instead")
    if frames < 1:
        raise UserError(f"--frames must be >= 1, got {frames}")
    morph = parse(spec)
    runner = EpisodeRunner(morph, nthread=1)
    batch = sample_episodes(task_config(task), morph.n_legs, seed, [episode], "eval")
    if policy_path:
        saved = load_policy(policy_path)
        policy = population_policy(saved.architecture, saved.params[None], 1)
    else:
        policy = passive
    res = runner.run(batch, policy, record=True)
    model = runner.episode_models(batch)[0]
    qpos = res.trajectories["qpos"][0]
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png":
        pick = np.linspace(0, len(qpos) - 1, frames).round().astype(int)
        imgs = render_frames(model, qpos[pick], 320, 240)
        strip = np.concatenate(list(imgs), axis=1)
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.image as mpimg

        with atomic_path(out) as tmp:
            mpimg.imsave(tmp, strip)
        return out
    imgs = render_frames(model, qpos)
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter

    fig = plt.figure(figsize=(imgs.shape[2] / 100, imgs.shape[1] / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.axis("off")
    im = ax.imshow(imgs[0])
    writer = FFMpegWriter(fps=fps)
    with atomic_path(out) as tmp:
        with writer.saving(fig, str(tmp), dpi=100):
            for frame in imgs:
                im.set_data(frame)
                writer.grab_frame()
    plt.close(fig)
    return out
