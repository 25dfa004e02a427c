"""Render one episode with MuJoCo's offscreen renderer: an ``.mp4`` or ``.gif`` video, or a ``.png`` strip.

The camera is the robot's ``track`` camera (it follows the centre of mass); the velocity command
is drawn as a green arrow above the robot and the frame carries a caption with the time, the
commanded and the actual speed. The renderer needs an OpenGL backend; without a display MuJoCo
uses EGL or OSMesa, chosen with ``MUJOCO_GL`` (default here: ``egl``). ``.mp4`` goes through the
ffmpeg binary that the ``imageio-ffmpeg`` wheel ships; ``.gif`` and ``.png`` need only Pillow.
"""

from __future__ import annotations

import copy
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codesign.errors import UserError
from codesign.fileio import atomic_path
from codesign.control.prior import load_prior_policy
from codesign.sim.scripted import passive
from codesign.sim.tasks import sample_episodes

__all__ = ["SUFFIXES", "PRIOR", "RecordedEpisode", "record_episode", "render_episode", "render_frames", "opengl_available", "check_output"]

#: Output kinds, by file suffix.
SUFFIXES = (".mp4", ".gif", ".png")
#: ``policy_path`` value that means the packaged warm-start prior.
PRIOR = "prior"

_COMMAND_RGBA = (0.1, 0.75, 0.2, 1.0)
# The default 4096 shadow map and 4x multisampling make llvmpipe (software EGL) spend ~0.1 s a
# frame whatever the size; a 1024 map looks the same at video sizes and is about 20% faster.
_SHADOW_SIZE = 1024


def _setup_gl() -> None:
    # MuJoCo reads MUJOCO_GL once, when first imported.
    if "mujoco" not in sys.modules and not os.environ.get("DISPLAY"):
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


def check_output(output: str | Path) -> str:
    """The output kind (suffix) of ``output``, or a :class:`UserError` naming what is expected."""
    suffix = Path(output).suffix.lower()
    if suffix not in SUFFIXES:
        raise UserError(f"--output: expected a .mp4, .gif or .png file, got {output}")
    return suffix


def _command_arrow(scene, com: np.ndarray, command: np.ndarray, lift: float) -> None:
    """Append the velocity command (1 s of travel) to ``scene`` as an arrow ``lift`` above the centre of mass."""
    import mujoco

    speed = float(np.hypot(*command))
    if speed < 1e-6 or scene.ngeom >= scene.maxgeom:
        return
    start = np.array([com[0], com[1], com[2] + lift])
    end = start + np.array([command[0], command[1], 0.0])
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(_COMMAND_RGBA, dtype=np.float32))
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.04, start, end)
    scene.ngeom += 1


def render_frames(model, qpos: np.ndarray, width: int = 480, height: int = 360, camera: str = "track",
                  commands: np.ndarray | None = None, captions: list[str] | None = None) -> np.ndarray:
    """(T, H, W, 3) uint8 frames of the states ``qpos`` (T, nq).

    ``commands`` (T, 2) world-frame velocity commands are drawn as arrows; ``captions`` (T strings)
    are written in the top-left corner of frames at least 200 pixels wide.
    """
    _setup_gl()
    import mujoco

    # A copy, so that enlarging the offscreen buffer does not change the caller's model.
    model = copy.copy(model)
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    model.vis.quality.shadowsize = _SHADOW_SIZE
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001 - MuJoCo raises several types for a missing backend
        backend = os.environ.get("MUJOCO_GL", "default")
        raise UserError(f"no OpenGL backend for offscreen rendering (MUJOCO_GL={backend}): {exc}; "
                        "install EGL or OSMesa, or set MUJOCO_GL") from None
    data = mujoco.MjData(model)
    lift = 0.6 * float(model.stat.extent)
    frames = np.empty((len(qpos), height, width, 3), dtype=np.uint8)
    try:
        for k, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            if commands is not None:
                _command_arrow(renderer.scene, q[:3], commands[k], lift)  # the core's free joint comes first
            frames[k] = renderer.render()
    finally:
        renderer.close()
    if captions is not None and width >= 200:  # below that the text would cover the robot
        _caption(frames, captions)
    return frames


def _caption(frames: np.ndarray, captions: list[str]) -> None:
    from PIL import Image, ImageDraw, ImageFont

    height = frames.shape[1]
    try:
        font = ImageFont.load_default(size=max(10, height // 22))
    except TypeError:  # Pillow < 10.1 has one fixed-size bitmap font
        font = ImageFont.load_default()
    pad = max(3, height // 80)
    for k, text in enumerate(captions):
        img = Image.fromarray(frames[k])
        draw = ImageDraw.Draw(img)
        box = draw.textbbox((pad, pad), text, font=font)
        draw.rectangle((box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad), fill=(255, 255, 255))
        draw.text((pad, pad), text, fill=(20, 20, 20), font=font)
        frames[k] = np.asarray(img)


def _load(policy_path: str | Path):
    from codesign.control.io import load_policy

    if str(policy_path) == PRIOR and not Path(policy_path).exists():

        saved = load_prior_policy("proprio")
        if saved is None:
            raise UserError("--policy prior: this installation ships no prior (run codesign train-prior)")
        return saved
    return load_policy(policy_path)


@dataclass(frozen=True, eq=False)
class RecordedEpisode:
    """One episode of a robot under a controller: the episode's MuJoCo model (terrain included),
    ``qpos`` (T, nq) per control step of ``dt_s`` seconds, the CoM velocity (T, 2) in m/s and the
    commanded velocity (2,) in m/s."""

    model: object
    qpos: np.ndarray
    vel_xy_mps: np.ndarray
    command_mps: np.ndarray
    dt_s: float


def record_episode(spec, *, policy_path: str | Path | None = None, task: str = "flat", seed: int = 0,
                   episode: int = 0, task_overrides: dict | None = None,
                   warn: Callable[[str], None] | None = None) -> RecordedEpisode:
    """Run episode ``episode`` of the eval stream of ``seed`` under a policy (see :func:`render_episode`)."""
    from codesign.control.io import check_policy
    from codesign.control.pipeline import task_config
    from codesign.control.training import population_policy
    from codesign.morphology import Morphology, parse
    from codesign.sim.runner import EpisodeRunner

    morph = spec if isinstance(spec, Morphology) else parse(spec)
    config = task_config(task, task_overrides)
    saved = _load(policy_path) if policy_path else None
    if saved is not None and warn is not None and str(policy_path) != PRIOR:  # the prior spans many bodies
        for note in check_policy(saved, morph, task):
            warn(f"{policy_path}: {note}")
    runner = EpisodeRunner(morph, nthread=1)
    batch = sample_episodes(config, morph.n_legs, seed, [episode], "eval")
    policy = population_policy(saved.architecture, saved.params[None], 1, saved.observation) if saved is not None else passive
    res = runner.run(batch, policy, record=True)
    return RecordedEpisode(runner.episode_models(batch)[0], res.trajectories["qpos"][0], res.trajectories["vel_xy"][0],
                           np.asarray(batch.command_mps[0], dtype=float), float(runner.config.control_dt_s))


def render_episode(spec, output: str | Path, *, policy_path: str | Path | None = None, task: str = "flat",
                   seed: int = 0, episode: int = 0, frames: int = 8, fps: int = 25, size: tuple[int, int] = (480, 360),
                   task_overrides: dict | None = None, warn: Callable[[str], None] | None = None) -> Path:
    """Run episode ``episode`` of the eval stream of ``seed`` and write it to ``output``.

    Args:
      spec: a morphology spec, file or :class:`~codesign.morphology.Morphology`.
      output: ``.mp4`` or ``.gif`` (every ``25 / fps``-th control step, played in real time) or ``.png``
        (a strip of ``frames`` evenly spaced frames).
      policy_path: a saved policy, ``"prior"`` for the packaged prior, or ``None`` for the passive robot.
      size: (width, height) in pixels of a video frame (even numbers; a strip's frames are 320 x 240).
      warn: called with each note of :func:`~codesign.control.io.check_policy`.
    """
    _setup_gl()  # before anything imports mujoco
    from codesign.morphology import Morphology, parse
    from codesign.sim.runner import EpisodeRunner

    out = Path(output)
    suffix = check_output(out)
    if frames < 1:
        raise UserError(f"--frames: expected an integer >= 1, got {frames}")
    width, height = size
    if not (32 <= width <= 1920 and 32 <= height <= 1080 and width % 2 == 0 and height % 2 == 0):
        raise UserError(f"--size: expected even WIDTHxHEIGHT between 32x32 and 1920x1080, got {width}x{height}")
    morph = spec if isinstance(spec, Morphology) else parse(spec)
    rate = 1.0 / EpisodeRunner(morph, nthread=1).config.control_dt_s
    if not 1 <= fps <= rate:
        raise UserError(f"--fps: expected an integer from 1 to {rate:g} (the policy rate), got {fps}")
    writer = _mp4_writer() if suffix == ".mp4" else None  # a missing ffmpeg should fail before the slow part
    rec = record_episode(morph, policy_path=policy_path, task=task, seed=seed, episode=episode,
                         task_overrides=task_overrides, warn=warn)
    model, qpos, vel, command = rec.model, rec.qpos, rec.vel_xy_mps, rec.command_mps
    dt = 1.0 / rate
    if suffix == ".png":
        pick = np.linspace(0, len(qpos) - 1, frames).round().astype(int)
        w, h = 320, 240
    else:
        pick = np.unique(np.round(np.arange(0.0, (len(qpos) - 1) * dt + 1e-9, 1.0 / fps) / dt).astype(int))
        w, h = width, height
    captions = [f"{task} | t {k * dt:3.1f} s | command {np.hypot(*command):.2f} m/s | "
                f"speed {np.hypot(*vel[max(k - 1, 0)]) if k else 0.0:.2f} m/s" for k in pick]
    imgs = render_frames(model, qpos[pick], w, h, commands=np.repeat(command[None], len(pick), axis=0),
                         captions=captions)
    if suffix == ".png":
        from PIL import Image

        with atomic_path(out) as tmp:
            Image.fromarray(np.concatenate(list(imgs), axis=1)).save(tmp, format="PNG")
    elif suffix == ".gif":
        _write_gif(out, imgs, fps)
    else:
        writer(out, imgs, fps)
    return out


def _write_gif(out: Path, imgs: np.ndarray, fps: int) -> None:
    from PIL import Image

    # One palette for the whole clip, from a few frames: per-frame palettes flicker and weigh a
    # third more; no dithering, whose noise changes every frame and compresses badly.
    pick = np.unique(np.linspace(0, len(imgs) - 1, min(6, len(imgs))).round().astype(int))
    palette = Image.fromarray(np.concatenate([imgs[k] for k in pick], axis=0)).quantize(
        colors=256, method=Image.Quantize.MEDIANCUT)
    pics = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in imgs]
    # GIF delays are whole centiseconds.
    delay = int(round(100.0 / fps)) * 10
    with atomic_path(out) as tmp:
        pics[0].save(tmp, format="GIF", save_all=True, append_images=pics[1:], duration=delay, loop=0, optimize=True)


def _mp4_writer() -> Callable[[Path, np.ndarray, int], None]:
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as exc:
        raise UserError(f"writing .mp4 needs the imageio-ffmpeg package and its ffmpeg binary ({exc}); "
                        "pip install imageio-ffmpeg, or write a .gif or .png") from None

    def write(out: Path, imgs: np.ndarray, fps: int) -> None:
        height, width = imgs.shape[1:3]
        with atomic_path(out) as tmp:
            # macro_block_size=2: H.264 in yuv420p needs even sizes only; the default 16 would rescale.
            gen = imageio_ffmpeg.write_frames(str(tmp), (width, height), fps=fps, codec="libx264", quality=7,
                                              macro_block_size=2, output_params=["-movflags", "+faststart"])
            gen.send(None)
            try:
                for frame in imgs:
                    gen.send(np.ascontiguousarray(frame))
            finally:
                gen.close()

    return write
