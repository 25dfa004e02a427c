"""``codesign render``: videos (.mp4, .gif) and frame strips (.png), of a morphology or a study's trial."""

from __future__ import annotations

import numpy as np
import pytest

from codesign.cli.main import main
from fake_study import make_study, write_policies


@pytest.fixture(scope="module")
def gl():
    from codesign.control.render import opengl_available

    if not opengl_available():
        pytest.skip("no OpenGL backend for offscreen rendering here (tried MUJOCO_GL=egl)")


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = make_study(tmp_path_factory.mktemp("render"), n_trials=6)
    write_policies(folder, tasks=("flat",))
    return folder


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory):
    from codesign.control.io import save_policy
    from codesign.control.policy import SharedLegPolicy

    path = tmp_path_factory.mktemp("policy") / "octa.npz"
    params = 0.05 * np.random.default_rng(1).standard_normal(SharedLegPolicy(()).n_params)
    from codesign.control.io import morphology_fingerprint
    from codesign.morphology import parse

    morph = {"name": "octahedron", "n_legs": 6, "fingerprint": morphology_fingerprint(parse("octahedron"))}
    return save_policy(path, params, (), {"task": "flat", "morphology": morph})


@pytest.mark.parametrize("argv, message", [
    (["render", "octahedron", "--output", "clip.avi"],
     "codesign render: error: --output: expected a .mp4, .gif or .png file, got clip.avi"),
    (["render", "octahedron", "--size", "big", "-o", "c.gif"],
     "codesign render: error: --size: expected WIDTHxHEIGHT, e.g. 480x360, got 'big'"),
    (["render", "octahedron", "--size", "321x240", "-o", "c.gif"],
     "codesign render: error: --size: expected even WIDTHxHEIGHT between 32x32 and 1920x1080, got 321x240"),
    (["render", "octahedron", "--fps", "50", "-o", "c.mp4"],
     "codesign render: error: --fps: expected an integer from 1 to 25 (the policy rate), got 50"),
    (["render", "octahedron", "--policy", "missing.npz", "-o", "c.gif"],
     "codesign render: error: missing.npz: no such policy file"),
    (["render", "nowhere", "--trial", "3", "-o", "c.gif"],
     "codesign render: error: nowhere: --trial needs a study's results folder, got no such folder"),
])
def test_user_errors_are_one_line_and_write_nothing(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert capsys.readouterr().err.strip() == message
    assert list(tmp_path.iterdir()) == []


def test_png_strip(gl, policy_file, tmp_path, capsys):
    out = tmp_path / "strip.png"
    assert main(["render", "octahedron", "--policy", str(policy_file), "--frames", "3", "-o", str(out)]) == 0
    assert capsys.readouterr().err == ""  # the policy was trained on this body and task: no note
    from PIL import Image

    with Image.open(out) as im:
        assert im.format == "PNG" and im.size == (3 * 320, 240)


def test_gif_follows_the_robot_and_draws_the_command(gl, policy_file, tmp_path):
    from PIL import Image

    out = tmp_path / "clip.gif"
    assert main(["render", "octahedron", "--policy", str(policy_file), "--fps", "5", "--size", "96x72",
                 "-o", str(out)]) == 0
    with Image.open(out) as im:
        assert im.format == "GIF" and im.size == (96, 72)
        assert im.n_frames == 26  # 5 s at 5 frames per second, both ends included
        assert im.info["duration"] == 200
        im.seek(10)
        frame = np.asarray(im.convert("RGB")).astype(int)
    # The command arrow is the only saturated green in the scene.
    green = (frame[..., 1] > 120) & (frame[..., 1] > frame[..., 0] + 60) & (frame[..., 1] > frame[..., 2] + 60)
    assert green.sum() > 5
    assert not list(tmp_path.glob(".clip*"))  # no temporary file left


def test_mp4_with_the_packaged_ffmpeg(gl, policy_file, tmp_path):
    import subprocess

    import imageio_ffmpeg

    out = tmp_path / "clip.mp4"
    assert main(["render", "octahedron", "--policy", str(policy_file), "--fps", "5", "--size", "96x72",
                 "-o", str(out)]) == 0
    info = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(out)], capture_output=True, text=True).stderr
    assert "Video: h264" in info and "96x72" in info and "Duration: 00:00:05.2" in info


def test_study_trial_from_its_stored_policy(gl, study, tmp_path, capsys):
    import pandas as pd

    trial = int(pd.read_parquet(study / "trials.parquet").query("state == 'COMPLETE'")["trial"].iloc[0])
    out = tmp_path / "trial.gif"
    assert main(["render", str(study), "--trial", str(trial), "--fps", "2", "--size", "64x48", "-o", str(out)]) == 0
    line = capsys.readouterr().out.strip()
    ev = pd.read_parquet(study / "evaluations.parquet").query(f"trial == {trial} and task == 'flat'")
    # The episode the study measured the trial on: its held-out seed, not the default 0.
    assert line.startswith(f"wrote {out} (trial {trial}, flat, ")
    assert line.endswith(f"eval seed {int(ev['eval_seed'].iloc[0])}, episode 0)")
    assert out.read_bytes()[:6] == b"GIF89a"


def test_study_trial_without_a_policy_names_the_expected_file(study, tmp_path, capsys):
    import pandas as pd

    df = pd.read_parquet(study / "trials.parquet")
    pruned = int(df.query("state == 'PRUNED'")["trial"].iloc[0])
    out = tmp_path / "x.gif"
    assert main(["render", str(study), "--trial", str(pruned), "-o", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"codesign render: error: {study}: no stored policy for trial {pruned} (expected "
        f"{study}/policies/trial-{pruned:05d}-flat.npz); the study keeps policies of completed trials only, "
        f"in {study}/policies")
    complete = int(df.query("state == 'COMPLETE'")["trial"].iloc[0])
    assert main(["render", str(study), "--trial", str(complete), "--task", "payload", "-o", str(out)]) == 2
    assert capsys.readouterr().err.strip().endswith(f"; trial {complete} has trial-{complete:05d}-flat.npz")
    assert not out.exists()


def test_policy_path_convention(tmp_path):
    from codesign.results.paths import policy_path

    assert policy_path(tmp_path, 42, "flat") == tmp_path / "policies" / "trial-00042-flat.npz"
