"""Shared-leg policy: shapes for several leg counts, features, save/load and mismatch errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from codesign.control.io import FEATURE_VERSION, check_policy, load_policy, morphology_fingerprint, save_policy
from codesign.control.policy import N_HARMONICS, N_MODULATORS, N_OWN, SharedLegPolicy, leg_features
from codesign.errors import UserError
from codesign.morphology import parse
from codesign.sim.runner import Observation


def _obs(b: int, n: int, rng: np.random.Generator, command=None) -> Observation:
    d = rng.standard_normal((n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rot = np.repeat(np.eye(3)[None], b, axis=0)
    return Observation(
        time_s=0.0, rotation=rot, gravity_body=np.tile([0.0, 0.0, -1.0], (b, 1)),
        lin_vel=rng.standard_normal((b, 3)), ang_vel=rng.standard_normal((b, 3)),
        leg_axis=np.einsum("bij,nj->bni", rot, d), leg_pos=rng.uniform(-0.1, 0.1, (b, n)),
        leg_vel=rng.standard_normal((b, n)), contact=(rng.random((b, n)) < 0.3).astype(float),
        command=rng.uniform(-0.8, 0.8, (b, 2)) if command is None else np.tile(command, (b, 1)),
        prev_action=rng.uniform(-1, 1, (b, n)), leg_dirs=d)


@pytest.mark.parametrize("n", [6, 12, 20, 32])
@pytest.mark.parametrize("hidden", [(), (8,), (4, 4)])
def test_actions_have_one_value_per_leg_for_any_leg_count(n, hidden):
    rng = np.random.default_rng(n)
    arch = SharedLegPolicy(hidden)
    feats = leg_features(_obs(5, n, rng))
    assert feats.shape == (5, n, N_HARMONICS * N_MODULATORS + N_OWN) == (5, n, arch.n_inputs)
    params = arch.init_params(rng)
    assert params.shape == (arch.n_params,)
    a = arch.act(params, feats)
    assert a.shape == (5, n)
    assert np.all(np.abs(a) <= 1.0)
    pop = np.stack([params, 2 * params, params + 0.5])
    many = arch.act(pop, np.stack([feats] * 3))
    assert many.shape == (3, 5, n)
    np.testing.assert_allclose(many[0], a)
    assert not np.allclose(many[0], many[2])


def test_parameter_count_of_a_linear_and_a_hidden_policy():
    f = N_HARMONICS * N_MODULATORS + N_OWN
    assert SharedLegPolicy(()).n_params == f + 1
    assert SharedLegPolicy((8,)).n_params == f * 8 + 8 + 8 + 1


def test_bad_parameters_and_feature_shapes_are_refused_with_a_message():
    arch = SharedLegPolicy(())
    feats = np.zeros((2, 4, arch.n_inputs))
    with pytest.raises(UserError, match=f"policy expects {arch.n_params} parameters, got 3"):
        arch.act(np.zeros(3), feats)
    with pytest.raises(UserError, match=r"features must have shape \(K, E, n, 59\) for K = 1 policies, got \(1, 2, 4, 5\)"):
        arch.act(np.zeros(arch.n_params), np.zeros((2, 4, 5)))
    with pytest.raises(UserError, match="hidden layer sizes must be positive integers, got \\(0,\\)"):
        SharedLegPolicy((0,))


def test_features_are_invariant_to_a_rotation_about_the_vertical():
    """The command frame makes a yawed world look the same to every leg."""
    rng = np.random.default_rng(3)
    obs = _obs(4, 10, rng, command=[0.8, 0.0])
    c, s = np.cos(0.7), np.sin(0.7)
    yaw = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    turned = Observation(**{**obs.__dict__, "lin_vel": obs.lin_vel @ yaw.T, "ang_vel": obs.ang_vel @ yaw.T,
                            "leg_axis": obs.leg_axis @ yaw.T, "command": obs.command @ yaw[:2, :2].T})
    np.testing.assert_allclose(leg_features(turned), leg_features(obs), atol=1e-12)


def test_save_load_round_trip(tmp_path):
    arch = SharedLegPolicy(())
    params = np.random.default_rng(0).standard_normal(arch.n_params)
    morph = parse("dodecahedron")
    meta = {"morphology": {"name": morph.name, "n_legs": 20, "fingerprint": morphology_fingerprint(morph)},
            "task": "flat", "seed": 3, "budget_s": 90.0}
    path = save_policy(tmp_path / "p.npz", params, (), meta)
    saved = load_policy(path)
    np.testing.assert_array_equal(saved.params, params)
    assert saved.hidden == ()
    assert saved.meta["task"] == "flat" and saved.meta["seed"] == 3 and "package_version" in saved.meta
    assert check_policy(saved, morph, "flat") == []
    assert not list(tmp_path.glob(".*.tmp"))


def test_check_policy_says_what_does_not_match(tmp_path):
    arch = SharedLegPolicy(())
    morph = parse("dodecahedron")
    meta = {"morphology": {"name": morph.name, "n_legs": 20, "fingerprint": morphology_fingerprint(morph)},
            "task": "flat"}
    saved = load_policy(save_policy(tmp_path / "p.npz", np.zeros(arch.n_params), (), meta))
    assert check_policy(saved, parse("icosahedron"), "payload") == [
        "trained on 20 legs, used on 12", "trained for task 'flat', used for 'payload'"]
    assert check_policy(saved, parse("thomson:20")) == ["trained on morphology 'dodecahedron', used on 'thomson-20'"]


def test_load_refuses_files_it_cannot_run(tmp_path):
    with pytest.raises(UserError, match="no such policy file"):
        load_policy(tmp_path / "missing.npz")
    bad = tmp_path / "other.npz"
    np.savez(bad, x=np.zeros(3))
    with pytest.raises(UserError, match="not a codesign policy \\(missing features, hidden, meta, params\\)"):
        load_policy(bad)
    old = tmp_path / "old.npz"
    np.savez(old, params=np.zeros(60), hidden=np.zeros(0, dtype=np.int64), features=np.int64(FEATURE_VERSION - 1),
             meta=np.array(json.dumps({})))
    with pytest.raises(UserError, match=f"feature version {FEATURE_VERSION - 1} does not match this codesign "
                                        f"\\({FEATURE_VERSION}\\); retrain"):
        load_policy(old)
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, params=np.zeros(7), hidden=np.zeros(0, dtype=np.int64), features=np.int64(FEATURE_VERSION),
             meta=np.array(json.dumps({})))
    with pytest.raises(UserError, match=r"7 parameters do not fit hidden=\(\) \(60 expected\)"):
        load_policy(wrong)
    with pytest.raises(UserError, match="policy files must end in .npz"):
        save_policy(tmp_path / "p.bin", np.zeros(60), (), {})


def test_the_default_actor_does_not_see_linear_velocity_or_contact():
    """Paper, "Observations": the actor reads proprioception only; linear velocity is a critic state."""
    from codesign.control.policy import FeatureMap
    from codesign.control.training import population_policy

    rng = np.random.default_rng(7)
    obs = _obs(4, 12, rng)
    other = Observation(**{**obs.__dict__, "lin_vel": obs.lin_vel + rng.standard_normal((4, 3)) * 2.0,
                           "contact": 1.0 - obs.contact})
    np.testing.assert_array_equal(FeatureMap()(obs), FeatureMap()(other))
    arch = SharedLegPolicy(())
    params = arch.init_params(rng)
    np.testing.assert_array_equal(population_policy(arch, params[None], 4)(obs),
                                  population_policy(arch, params[None], 4)(other))
    # The privileged mode does read them (and a study records which mode it used).
    assert not np.allclose(FeatureMap("privileged")(obs), FeatureMap("privileged")(other))


def test_the_proprioceptive_velocity_estimate_comes_from_a_three_frame_angular_velocity_history():
    from codesign.control.policy import ROLL_RADIUS_M, FeatureMap

    rng = np.random.default_rng(8)
    fm = FeatureMap()
    frames = []
    for k in range(4):
        o = _obs(2, 6, rng, command=[0.8, 0.0])
        frames.append(Observation(**{**o.__dict__, "time_s": 0.04 * k}))
        f = fm(frames[-1])
    w = np.mean([fr.ang_vel for fr in frames[-3:]], axis=0)
    # Command along x: e1 = x, e2 = y; rolling forward at v = r w_y.
    speed_error = (ROLL_RADIUS_M * w[:, 1] - 0.8) / 0.8
    np.testing.assert_allclose(f[:, 0, 2 * 9], speed_error)  # modulator 2 on the constant harmonic
    # A new episode (time 0) starts a fresh history.
    fresh = FeatureMap()(frames[0])
    np.testing.assert_allclose(fm(frames[0]), fresh)


# -- the nonlinear branch ---------------------------------------------------------------------

def test_a_silent_branch_acts_exactly_as_the_network_without_it():
    from codesign.control.policy import BRANCH_INPUTS

    rng = np.random.default_rng(11)
    feats = leg_features(_obs(3, 20, rng))
    lin, res = SharedLegPolicy(()), SharedLegPolicy((), branch=16)
    base = lin.init_params(rng)
    params = res.with_branch(base, rng)
    assert params.shape == (res.n_params,) == (lin.n_params + 16 * (len(BRANCH_INPUTS) + 2),)
    np.testing.assert_array_equal(res.act(params, feats), lin.act(base, feats))
    with pytest.raises(UserError, match=r"a network of hidden=\(\) has 60 parameters, got shape \(3,\)"):
        res.with_branch(np.zeros(3), rng)


@pytest.mark.parametrize("hidden", [(), (4,)])
def test_branch_output_matches_a_per_leg_reference(hidden):
    """Fast path (batched einsum over a population) against a loop over policies, episodes and legs."""
    from codesign.control.policy import BRANCH_INPUTS

    rng = np.random.default_rng(12)
    arch = SharedLegPolicy(hidden, branch=5)
    pop = np.stack([arch.init_params(rng) + 0.3 * rng.standard_normal(arch.n_params) for _ in range(3)])
    feats = np.stack([leg_features(_obs(2, 7, rng)) for _ in range(3)])
    fast = arch.act(pop, feats)
    net = SharedLegPolicy(hidden)
    r, h, off = len(BRANCH_INPUTS), 5, net.n_network_params
    for k in range(3):
        u = pop[k, off:off + r * h].reshape(r, h)
        c, v = pop[k, off + r * h:off + r * h + h], pop[k, off + r * h + h:]
        for e in range(2):
            for leg in range(7):
                x = feats[k, e, leg]
                pre = np.arctanh(net.act(pop[k, :off], x[None, None])[0, 0])
                slow = np.tanh(pre + v @ np.tanh(x[list(BRANCH_INPUTS)] @ u + c))
                assert fast[k, e, leg] == pytest.approx(slow, abs=1e-9)


def test_branch_inputs_are_the_raw_geometry_modulators_and_own_state():
    """The branch reads a1, a2, a3 (constant modulator), each other modulator (constant harmonic)
    and the five own inputs: a change of any one of those 13 columns changes a live branch."""
    from codesign.control.policy import BRANCH_INPUTS

    assert len(BRANCH_INPUTS) == 13 == len(set(BRANCH_INPUTS))
    assert BRANCH_INPUTS[:3] == (1, 2, 3) and BRANCH_INPUTS[-N_OWN:] == tuple(range(54, 59))
    assert all(i % N_HARMONICS == 0 for i in BRANCH_INPUTS[3:8])


def test_policy_files_keep_the_branch_and_old_files_have_none(tmp_path):
    arch = SharedLegPolicy((), branch=4)
    params = arch.init_params(np.random.default_rng(0)) + 0.1
    save_policy(tmp_path / "b.npz", params, (), {"task": "flat"}, branch=4)
    saved = load_policy(tmp_path / "b.npz")
    assert saved.branch == 4 and saved.architecture == arch
    np.testing.assert_array_equal(saved.params, params)
    save_policy(tmp_path / "a.npz", np.zeros(60), (), {})
    with np.load(tmp_path / "a.npz") as z:
        assert "branch" not in z.files  # branchless files are written as before this option existed
    assert load_policy(tmp_path / "a.npz").branch == 0
    with pytest.raises(UserError, match=r"b.npz: 120 parameters expected for hidden=\(\), branch=4, got \(60,\)"):
        save_policy(tmp_path / "b.npz", np.zeros(60), (), {}, branch=4)
    with pytest.raises(UserError, match="branch must be an integer >= 0"):
        SharedLegPolicy((), branch=-1)
