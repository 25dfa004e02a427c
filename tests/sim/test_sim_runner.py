"""Closed-loop episodes: scripted locomotion, determinism, batch vs loop, payload, failed legs,
divergence handling, observations and the action filter."""

from __future__ import annotations

import dataclasses
import re

import mujoco
import numpy as np
import pytest

from codesign.errors import UserError
from codesign.morphology import ARGUS, parse
from codesign.sim import scripted
from codesign.sim.runner import EpisodeResults, EpisodeRunner
from codesign.sim.tasks import default_config, sample_episodes

N = 20
H = 0.105
RESULT_ARRAYS = ("indices", "tracking_error_mps", "relative_distance_error", "success", "cot",
                 "stabilization_distance_m", "distance_m", "displacement_m", "positive_work_j", "diverged")
NOMINAL = {"enabled": False}


@pytest.fixture(scope="module")
def runner(dodeca):
    return EpisodeRunner(dodeca, nthread=2)


@pytest.fixture(scope="module")
def loop_runner(dodeca):
    return EpisodeRunner(dodeca, nthread=1, backend="loop")


def _task(name: str, **overrides):
    return default_config(name).replace(**overrides)


def _assert_same_results(a: EpisodeResults, b: EpisodeResults, atol: float = 0.0) -> None:
    for name in RESULT_ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        if atol and x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=0, atol=atol, err_msg=name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert a.reasons == b.reasons
    assert a.steps == b.steps


def _along(res: EpisodeResults, episodes) -> np.ndarray:
    u = episodes.command_mps / np.linalg.norm(episodes.command_mps, axis=1, keepdims=True)
    return np.einsum("bi,bi->b", res.displacement_m, u)


def _pulse(obs):
    """Every leg pushed out and in at 2.5 Hz: loads the actuators whatever the orientation."""
    sign = 1.0 if int(round(obs.time_s / 0.2)) % 2 == 0 else -1.0
    return np.full(obs.leg_pos.shape, sign)


# -- locomotion with the scripted controller ----------------------------------------------

def test_scripted_controller_rolls_forward(runner):
    episodes = sample_episodes(default_config("flat"), N, 0, range(8))
    res = runner.run(episodes, scripted.roll_toward_command)
    assert not res.diverged.any()
    along = _along(res, episodes)
    assert (along > 0.5).all(), along
    assert res.success.mean() >= 0.75
    assert res.summary()["success_rate"] == res.success.mean()
    assert np.isfinite(res.cot).all() and (res.cot > 0).all()
    assert (res.distance_m >= np.linalg.norm(res.displacement_m, axis=1) - 1e-12).all()


def test_scripted_controller_rolls_a_twelve_leg_robot_too(icosa):
    episodes = sample_episodes(_task("flat", duration_s=3.0), 12, 0, range(4))
    res = EpisodeRunner(icosa, nthread=2).run(episodes, scripted.roll_toward_command)
    assert (_along(res, episodes) > 0.3).all()


def test_passive_robot_does_not_succeed(runner):
    episodes = sample_episodes(default_config("flat"), N, 0, range(8))
    res = runner.run(episodes, scripted.passive)
    assert not res.diverged.any()
    assert not res.success.any()
    assert (np.abs(_along(res, episodes)) < 0.5).all()
    # Standing still against a 0.8 m/s command: error ~0.8 m/s, relative distance error ~1.
    np.testing.assert_allclose(res.tracking_error_mps, 0.8, atol=0.1)
    np.testing.assert_allclose(res.relative_distance_error, 1.0, atol=0.15)


def test_passive_drop_settles(runner):
    task = _task("stabilization", drop_lin_vel_mps=0.0, drop_ang_vel_rps=0.0, randomization=NOMINAL, duration_s=3.0)
    episodes = sample_episodes(task, N, 0, range(4))
    res = runner.run(episodes, scripted.passive, record=True)
    assert not res.diverged.any()
    assert res.success.all()  # came to rest
    assert (res.stabilization_distance_m < 0.5).all()
    z = res.trajectories["qpos"][:, :, 2]
    assert (z.max(axis=1) <= z[:, 0] + 1e-9).all()  # never above the release height
    assert (z[:, -1] < z[:, 0] - 0.4).all()  # fell the 0.5 m
    np.testing.assert_array_equal(res.relative_distance_error, np.nan)  # no command, no distance metrics
    np.testing.assert_array_equal(res.cot, np.nan)


def test_stabilization_with_random_velocities(runner):
    episodes = sample_episodes(_task("stabilization", duration_s=3.0), N, 0, range(4))
    res = runner.run(episodes, scripted.passive)
    assert not res.diverged.any()
    assert np.isfinite(res.stabilization_distance_m).all() and (res.stabilization_distance_m >= 0).all()


# -- determinism and the two backends -----------------------------------------------------

def test_two_runs_are_identical(dodeca):
    task = _task("leg_failure", duration_s=1.6)
    a = EpisodeRunner(dodeca, nthread=2).run(sample_episodes(task, N, 5, range(4)), scripted.roll_toward_command,
                                             record=True)
    b = EpisodeRunner(dodeca, nthread=1).run(sample_episodes(task, N, 5, range(4)), scripted.roll_toward_command,
                                             record=True)
    _assert_same_results(a, b)
    for key in a.trajectories:
        np.testing.assert_array_equal(a.trajectories[key], b.trajectories[key], err_msg=key)


def test_running_the_same_batch_twice_is_identical(runner):
    episodes = sample_episodes(_task("flat", duration_s=1.6), N, 2, range(3))
    _assert_same_results(runner.run(episodes, scripted.roll_toward_command),
                         runner.run(episodes, scripted.roll_toward_command))


def test_an_episode_is_the_same_alone_or_in_a_batch(runner):
    task = _task("flat", duration_s=1.6)
    batch = runner.run(sample_episodes(task, N, 9, range(4)), scripted.roll_toward_command)
    alone = runner.run(sample_episodes(task, N, 9, [2]), scripted.roll_toward_command)
    for name in RESULT_ARRAYS:
        np.testing.assert_array_equal(getattr(batch, name)[2], getattr(alone, name)[0], err_msg=name)


def test_different_seeds_give_different_episodes(runner):
    task = _task("flat", duration_s=1.6)
    a = runner.run(sample_episodes(task, N, 0, range(2)), scripted.roll_toward_command)
    b = runner.run(sample_episodes(task, N, 1, range(2)), scripted.roll_toward_command)
    assert not np.array_equal(a.displacement_m, b.displacement_m)


@pytest.mark.parametrize(("name", "overrides"), [
    ("flat", {"duration_s": 1.6}),
    ("stabilization", {"duration_s": 1.2}),
    ("terrain", {"duration_s": 1.6, "terrain_blocks": 6, "terrain_corridor_m": (1.0, 0.5)}),
])
def test_batch_backend_agrees_with_the_loop_reference(runner, loop_runner, name, overrides):
    task = _task(name, **overrides)
    ref = loop_runner.run(sample_episodes(task, N, 1, range(3)), scripted.roll_toward_command, record=True,
                          reward=True)
    fast = runner.run(sample_episodes(task, N, 1, range(3)), scripted.roll_toward_command, record=True, reward=True)
    _assert_same_results(fast, ref, atol=1e-9)
    np.testing.assert_allclose(fast.returns, ref.returns, rtol=0, atol=1e-9)
    for key in ref.trajectories:
        np.testing.assert_allclose(fast.trajectories[key], ref.trajectories[key], rtol=0, atol=1e-9, err_msg=key)
    assert fast.sim_steps == ref.sim_steps == 3 * ref.steps * 8


# -- results, records, rewards ------------------------------------------------------------

def test_results_and_records(runner):
    task = _task("flat", duration_s=1.6)
    episodes = sample_episodes(task, N, 0, [4, 7])
    res = runner.run(episodes, scripted.roll_toward_command, record=True)
    assert res.task == "flat" and res.split == "eval" and res.seed == 0
    np.testing.assert_array_equal(res.indices, [4, 7])
    assert res.steps == 40 and res.sim_steps == 2 * 40 * 8
    t = res.trajectories
    assert t["qpos"].shape == (2, 41, 7 + N)
    assert t["action"].shape == t["ctrl"].shape == (2, 40, N)
    assert t["positions"].shape == (2, 41, 2) and t["vel_xy"].shape == (2, 40, 2)
    np.testing.assert_array_equal(t["positions"], t["qpos"][:, :, :2])
    np.testing.assert_allclose(res.displacement_m, t["qpos"][:, -1, :2] - t["qpos"][:, 0, :2])
    assert np.abs(t["ctrl"]).max() <= H
    summary = res.summary()
    assert summary["episodes"] == 2 and summary["diverged_episodes"] == 0
    assert {"tracking_error_mps", "relative_distance_error", "success_rate", "cot",
            "stabilization_distance_m"} <= set(summary)
    np.testing.assert_array_equal(res.returns, np.nan)  # rewards not asked for
    assert runner.run(episodes, scripted.roll_toward_command).trajectories is None


def test_rewards_are_finite_when_asked_for(runner):
    episodes = sample_episodes(_task("flat", duration_s=1.6), N, 0, range(2))
    res = runner.run(episodes, scripted.roll_toward_command, reward=True)
    assert np.isfinite(res.returns).all()


# -- observations and the action filter ---------------------------------------------------

def test_observations(runner, dodeca):
    task = _task("flat", duration_s=1.6, randomization=NOMINAL)
    episodes = sample_episodes(task, N, 0, range(3))
    seen = []
    rng = np.random.default_rng(0)

    def policy(obs):
        seen.append(obs)
        return rng.uniform(-1, 1, obs.leg_pos.shape)

    res = runner.run(episodes, policy, record=True)
    assert len(seen) == res.steps == 40
    np.testing.assert_allclose([o.time_s for o in seen], np.arange(40) * 0.04)
    first = seen[0]
    np.testing.assert_allclose(first.rotation, episodes.rotation, atol=1e-12)
    np.testing.assert_array_equal(first.leg_dirs, dodeca.directions)
    np.testing.assert_array_equal(first.prev_action, 0.0)
    np.testing.assert_array_equal(first.leg_pos, 0.0)  # nominal: no offsets, no noise
    np.testing.assert_array_equal(first.contact, 0.0)  # released 5 mm above the ground
    for k, o in enumerate(seen):
        np.testing.assert_array_equal(o.command, episodes.command_mps)
        np.testing.assert_allclose(o.gravity_body, np.einsum("bji,j->bi", o.rotation, [0, 0, -1.0]), atol=1e-12)
        np.testing.assert_allclose(o.leg_axis, np.einsum("bij,nj->bni", o.rotation, dodeca.directions), atol=1e-12)
        if k:
            np.testing.assert_array_equal(o.prev_action, res.trajectories["action"][:, k - 1])
    last = seen[-1]
    assert last.contact.sum(axis=1).min() >= 1  # standing on something by the end
    np.testing.assert_allclose(last.leg_pos, res.trajectories["qpos"][:, -2, 7:], atol=1e-12)


def test_observation_delay(runner):
    task = _task("flat", duration_s=1.6, randomization=NOMINAL)
    episodes = dataclasses.replace(sample_episodes(task, N, 0, range(3)), obs_delay_s=np.array([0.0, 0.02, 0.04]))
    seen = []

    def policy(obs):
        seen.append(obs.leg_pos.copy())
        return np.sin(obs.time_s * 7.0 + np.arange(N))[None, :].repeat(3, axis=0)

    res = runner.run(episodes, policy, record=True)
    q = res.trajectories["qpos"][:, :, 7:]  # state at each control step
    for k in range(1, res.steps):
        np.testing.assert_array_equal(seen[k][0], q[0, k])  # no delay: the current state
        np.testing.assert_array_equal(seen[k][2], q[2, k - 1])  # 40 ms: one control period old
    # 20 ms = 4 substeps: between the two, and not equal to either once the legs move.
    assert not np.array_equal(seen[20][1], q[1, 20]) and not np.array_equal(seen[20][1], q[1, 19])


def test_action_filter_and_scale(runner):
    task = _task("flat", duration_s=1.6, randomization=NOMINAL)
    episodes = sample_episodes(task, N, 0, range(2))
    res = runner.run(episodes, lambda obs: np.ones(obs.leg_pos.shape), record=True)
    a = res.trajectories["ctrl"] / H  # the filtered action, as no offsets are drawn
    assert np.allclose(a, a[:, :, :1])  # same for every leg
    a = a[:, :, 0]
    prev = np.concatenate([np.zeros((2, 1)), a[:, :-1]], axis=1)
    # a* = alpha a + (1 - alpha) a*_prev with a = 1; after 8 steps a* is within rounding of 1.
    alpha = (a[:, :8] - prev[:, :8]) / (1.0 - prev[:, :8])
    assert (alpha >= 0.5 - 1e-9).all() and (alpha <= 0.9 + 1e-9).all()
    assert np.std(alpha) > 0.02  # drawn per step, not fixed
    assert (np.diff(a, axis=1) >= 0).all() and a[:, -1].min() > 0.999


def test_actions_are_clipped_and_nan_is_refused(runner):
    episodes = sample_episodes(_task("flat", duration_s=1.6, randomization=NOMINAL), N, 0, range(2))
    big = runner.run(episodes, lambda obs: np.full(obs.leg_pos.shape, 7.0), record=True)
    one = runner.run(episodes, lambda obs: np.ones(obs.leg_pos.shape), record=True)
    np.testing.assert_array_equal(big.trajectories["ctrl"], one.trajectories["ctrl"])
    with pytest.raises(UserError, match=r"^policy returned non-finite actions \(NaN or inf\)$"):
        runner.run(episodes, lambda obs: np.full(obs.leg_pos.shape, np.nan))


# -- payload, failed legs, terrain --------------------------------------------------------

def test_payload_changes_total_mass(runner):
    task = _task("payload", duration_s=1.6, randomization=NOMINAL)
    episodes = sample_episodes(task, N, 0, range(4))
    assert (episodes.payload_kg > 0).all()
    models = runner.episode_models(episodes)
    for m, pay in zip(models, episodes.payload_kg):
        assert m.body_mass.sum() == pytest.approx(ARGUS.total_kg(N) + pay, rel=1e-12)
        assert m.body_mass[1] == pytest.approx(ARGUS.core_kg(N) + pay, rel=1e-12)
    assert runner.base_model().body_mass.sum() == pytest.approx(23.0, rel=1e-12)  # the template is untouched


def test_payload_offset_moves_the_centre_of_mass(runner):
    task = _task("payload", randomization=NOMINAL, payload_offset_m=0.2)
    episodes = sample_episodes(task, N, 0, range(3))
    for e, m in enumerate(runner.episode_models(episodes)):
        pay = episodes.payload_kg[e]
        core = ARGUS.core_kg(N)
        np.testing.assert_allclose(m.body_ipos[1], pay * episodes.payload_offset_m[e] / (core + pay), atol=1e-12)
        inertia = np.zeros(9)
        mujoco.mju_quat2Mat(inertia, m.body_iquat[1])
        r = inertia.reshape(3, 3)
        full = r @ np.diag(m.body_inertia[1]) @ r.T
        # Parallel-axis check: the payload point mass adds mu * (|o|^2 I - o o^T), mu the reduced mass.
        o = episodes.payload_offset_m[e]
        mu = core * pay / (core + pay)
        expected = np.diag(ARGUS.core_inertia_kgm2(N)) + mu * (o @ o * np.eye(3) - np.outer(o, o))
        np.testing.assert_allclose(full, expected, atol=1e-9)


def test_domain_randomization_reaches_the_models(runner):
    episodes = sample_episodes(_task("flat", duration_s=1.6), N, 0, range(3))
    for e, m in enumerate(runner.episode_models(episodes)):
        np.testing.assert_allclose(m.geom_friction[:, 0], episodes.friction[e])
        s = episodes.link_mass_scale[e]
        expected = (ARGUS.core_kg(N) + episodes.core_mass_delta_kg[e]) * s[0] + ARGUS.leg_moving_kg * s[1:].sum()
        assert m.body_mass.sum() == pytest.approx(expected, rel=1e-12)
        np.testing.assert_allclose(m.body_ipos[1], episodes.core_com_m[e], atol=1e-15)
        np.testing.assert_allclose(m.actuator_forcerange[:, 1], 375.0 * episodes.motor_strength[e], rtol=1e-12)
        np.testing.assert_allclose(m.actuator_gainprm[:, 4], 2000.0 * episodes.pd_scale[e], rtol=1e-12)
        np.testing.assert_allclose(m.actuator_gainprm[:, 6], 100.0 * episodes.pd_scale[e], rtol=1e-12)
    base = runner.base_model()
    assert base.geom_friction[0, 0] == pytest.approx(0.7)
    np.testing.assert_allclose(base.actuator_gainprm[:, 4], 2000.0)


def test_heavier_payload_sits_lower(runner):
    task = _task("payload", duration_s=2.0, randomization=NOMINAL, random_orientation=False)
    episodes = sample_episodes(task, N, 0, range(2))
    episodes = dataclasses.replace(episodes, payload_kg=np.array([0.0, 20.0]))
    res = runner.run(episodes, scripted.passive, record=True)
    z = res.trajectories["qpos"][:, -1, 2]
    assert z[1] < z[0] - 0.005  # 196 N more on the same PD springs


def test_disabled_legs_exert_no_force(runner):
    task = _task("leg_failure", duration_s=1.6, leg_failure_prob=0.4, randomization=NOMINAL)
    episodes = sample_episodes(task, N, 3, range(2))
    assert episodes.disabled.any(axis=1).all() and not episodes.disabled.all(axis=1).any()
    res = runner.run(episodes, _pulse, record=True)
    # Replay the recorded commands on the episode models and read the actuator forces.
    for e, m in enumerate(runner.episode_models(episodes)):
        np.testing.assert_array_equal(m.actuator_forcerange[episodes.disabled[e]], 0.0)
        d = mujoco.MjData(m)
        d.qpos[:] = res.trajectories["qpos"][e, 0]
        mujoco.mj_forward(m, d)
        forces = []
        for k in range(res.steps):
            d.ctrl[:] = res.trajectories["ctrl"][e, k]
            for _ in range(8):
                mujoco.mj_step(m, d)
                forces.append(d.actuator_force.copy())
            np.testing.assert_allclose(d.qpos, res.trajectories["qpos"][e, k + 1], atol=1e-9)
        forces = np.array(forces)
        off = episodes.disabled[e]
        np.testing.assert_array_equal(forces[:, off], 0.0)
        assert (np.abs(forces[:, ~off]).max(axis=0) > 50.0).all()


def test_disabled_legs_collapse_under_load(runner):
    task = _task("leg_failure", duration_s=2.0, randomization=NOMINAL, random_orientation=False)
    episodes = sample_episodes(task, N, 0, range(2))
    episodes = dataclasses.replace(episodes, disabled=np.array([np.zeros(N, bool), np.ones(N, bool)]))
    res = runner.run(episodes, scripted.passive, record=True)
    q_end = res.trajectories["qpos"][:, -1, 7:]
    # 23 kg on the two feet of an edge compresses the PD springs by ~5 cm; without force the
    # loaded legs are pushed in to the stop.
    assert q_end[0].min() > -0.07
    assert q_end[1].min() < -0.1


def test_terrain_models_carry_the_episode_blocks(runner):
    task = _task("terrain", duration_s=1.6, terrain_blocks=5)
    episodes = sample_episodes(task, N, 0, range(2))
    models = runner.episode_models(episodes)
    for e, m in enumerate(models):
        for k, (x, y, hx, hy, height, _yaw) in enumerate(episodes.blocks[e]):
            g = m.geom(f"block{k}")
            np.testing.assert_allclose(g.size, [hx, hy, height / 2], rtol=1e-12)
            np.testing.assert_allclose(g.pos, [x, y, height / 2], rtol=1e-12, atol=1e-12)
            assert m.geom_contype[g.id] == 1 and m.geom_conaffinity[g.id] == 1
    assert not np.allclose(models[0].geom("block0").pos, models[1].geom("block0").pos)


# -- divergence and errors ----------------------------------------------------------------

def _corrupt(episodes, field, row0):
    value = getattr(episodes, field).copy()
    value[0] = row0
    return dataclasses.replace(episodes, **{field: value})


@pytest.mark.parametrize(("field", "row0", "reason"), [
    ("lin_vel_mps", [1e6, 0.0, 0.0], r"state blow-up \(non-finite or > 100 m/s\) at t=0\.00 s"),
    ("ang_vel_rps", [1e6, 0.0, 0.0], r"MuJoCo warning BADQACC at t=0\.00 s"),
], ids=["huge-linear-velocity", "huge-angular-velocity"])
@pytest.mark.parametrize("backend", ["batch", "loop"])
def test_a_diverging_episode_is_failed_with_a_reason(dodeca, backend, field, row0, reason):
    r = EpisodeRunner(dodeca, nthread=2, backend=backend)
    task = _task("flat", duration_s=1.6)
    clean = r.run(sample_episodes(task, N, 0, range(3)), scripted.roll_toward_command)
    res = r.run(_corrupt(sample_episodes(task, N, 0, range(3)), field, row0), scripted.roll_toward_command)
    np.testing.assert_array_equal(res.diverged, [True, False, False])
    assert re.fullmatch(reason, res.reasons[0]), res.reasons[0]
    assert res.reasons[1:] == ["", ""]
    assert not res.success[0]
    for name in ("tracking_error_mps", "relative_distance_error", "cot"):
        assert np.isnan(getattr(res, name)[0]), name
    assert np.isfinite(res.displacement_m).all() and np.isfinite(res.distance_m).all()
    for name in RESULT_ARRAYS:  # the others are untouched
        np.testing.assert_array_equal(getattr(res, name)[1:], getattr(clean, name)[1:], err_msg=name)
    s = res.summary()
    assert s["diverged_episodes"] == 1 and s["episodes"] == 3
    assert s["success_rate"] == pytest.approx(res.success.mean())  # a diverged episode is a failure
    assert res.sim_steps < clean.sim_steps


@pytest.mark.parametrize("backend", ["batch", "loop"])
def test_a_late_divergence_freezes_the_episode_where_it_stopped(dodeca, backend):
    """Near-massless legs (1e-4 of 0.3 kg) blow up a few hundred ms in, after contact."""
    r = EpisodeRunner(dodeca, nthread=2, backend=backend)
    task = _task("flat", duration_s=1.6)
    clean = r.run(sample_episodes(task, N, 0, range(2)), scripted.roll_toward_command)
    bad = _corrupt(sample_episodes(task, N, 0, range(2)), "link_mass_scale", np.r_[1.0, np.full(N, 1e-4)])
    res = r.run(bad, scripted.roll_toward_command, record=True)
    assert res.diverged.tolist() == [True, False]
    match = re.fullmatch(r"(MuJoCo warning \S+|state blow-up \(non-finite or > 100 m/s\)) at t=(\d+\.\d\d) s",
                         res.reasons[0])
    assert match, res.reasons[0]
    k = round(float(match.group(2)) / 0.04)
    assert 0 < k < res.steps
    pos = res.trajectories["positions"][0]
    assert np.isfinite(pos).all()
    np.testing.assert_array_equal(pos[k:], np.broadcast_to(pos[k], pos[k:].shape))  # frozen from the stop
    assert not np.array_equal(pos[k], pos[0])  # it had moved before
    np.testing.assert_array_equal(res.displacement_m[0], pos[-1] - pos[0])
    np.testing.assert_array_equal(res.displacement_m[1], clean.displacement_m[1])
    assert res.sim_steps == (res.steps + k + 1) * 8


def test_policy_with_the_wrong_shape(runner):
    episodes = sample_episodes(_task("flat", duration_s=1.6), N, 0, range(4))
    with pytest.raises(UserError, match=r"^policy returned actions of shape \(4, 19\), expected \(4, 20\)$"):
        runner.run(episodes, lambda obs: np.zeros((4, 19)))
    with pytest.raises(UserError, match=r"^policy returned actions of shape \(20,\), expected \(4, 20\)$"):
        runner.run(episodes, lambda obs: np.zeros(20))


def test_runner_argument_errors(dodeca):
    with pytest.raises(UserError, match=r"^unknown backend 'gpu'; expected batch or loop$"):
        EpisodeRunner(dodeca, backend="gpu")
    with pytest.raises(UserError, match=r"^nthread must be a positive integer, got 0$"):
        EpisodeRunner(dodeca, nthread=0)
    episodes = sample_episodes(_task("flat", duration_s=1.6), 12, 0, range(2))
    with pytest.raises(UserError, match=r"^episodes were drawn for 12 legs, the robot has 20$"):
        EpisodeRunner(dodeca, nthread=1).run(episodes, scripted.passive)


def test_other_leg_counts_run(icosa):
    morph = parse("thomson:32")
    for m in (icosa, morph):
        episodes = sample_episodes(_task("flat", duration_s=1.2), m.n_legs, 0, range(2))
        res = EpisodeRunner(m, nthread=2).run(episodes, scripted.roll_toward_command)
        assert not res.diverged.any()


# -- step-by-step sessions ----------------------------------------------------------------

def test_a_session_stepped_by_hand_matches_run(runner):
    task = _task("flat", duration_s=1.6)
    ref = runner.run(sample_episodes(task, N, 0, range(3)), scripted.roll_toward_command, reward=True)
    session = runner.start(sample_episodes(task, N, 0, range(3)), reward=True)
    rewards = []
    while not session.done:
        r = session.step(scripted.roll_toward_command(session.observe()))
        assert r.shape == (3,) and np.isfinite(r).all()
        rewards.append(r)
    assert len(rewards) == 40
    res = session.results()
    _assert_same_results(res, ref)
    np.testing.assert_allclose(np.mean(rewards, axis=0), res.returns, rtol=1e-12)
    with pytest.raises(UserError, match=r"^the episodes are over; start a new session$"):
        session.step(np.zeros((3, N)))


def test_a_session_without_rewards_returns_none(runner):
    session = runner.start(sample_episodes(_task("flat", duration_s=1.2), N, 0, range(2)))
    assert session.step(scripted.passive(session.observe())) is None
    with pytest.raises(UserError, match=r"^policy returned actions of shape \(3, 20\), expected \(2, 20\)$"):
        session.step(np.zeros((3, N)))


def test_diverged_episodes_get_zero_reward(runner):
    episodes = _corrupt(sample_episodes(_task("flat", duration_s=1.2), N, 0, range(2)), "lin_vel_mps",
                        [1e6, 0.0, 0.0])
    session = runner.start(episodes, reward=True)
    first = session.step(scripted.passive(session.observe()))
    assert first[0] == 0.0 and first[1] != 0.0
    np.testing.assert_array_equal(session.step(scripted.passive(session.observe()))[0], 0.0)


def test_a_session_turns_targets_into_actions_and_hands_out_copies_of_the_mujoco_state(loop_runner, runner):
    task = _task("flat", duration_s=0.4, metric_start_s=0.1)
    session = loop_runner.start(sample_episodes(task, loop_runner.n, 0, range(2), "eval"))
    h = loop_runner.config.half_stroke_m
    rng = np.random.default_rng(0)
    for _ in range(3):
        targets = rng.uniform(-0.2 * h, 0.2 * h, (session.size, session.n))
        session.step(session.targets_to_actions(targets))
        # The filter, inverted with the step's own coefficient, lands the command on the targets.
        np.testing.assert_allclose(session.backend.ctrl, targets, atol=1e-12)
    state = session.mujoco_state(1)
    state[:] = 0.0  # a copy: the episode is untouched
    assert np.abs(session.mujoco_state(1)).max() > 0
    batch = runner.start(sample_episodes(task, runner.n, 0, range(1), "eval"))
    with pytest.raises(UserError, match="loop backend"):
        batch.mujoco_state(0)
