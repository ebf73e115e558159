"""The Ant task: observation layout, determinism, world reuse, early stop, falls, rendering."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pybullet as pb
import pytest

import wnchl
from wnchl.errors import WnchlError
from wnchl.tasks.ant import AntEnv, AntFitness, _sum8, _sum22, pairwise_sum

REV = (1, 3, 6, 8, 11, 13, 16, 18)
# Joint limits of pybullet_data's mjcf/ant.xml (hips ±40°, ankles 30°..100° mirrored).
HIP = (-math.radians(40), math.radians(40))
ANKLE_POS = (math.radians(30), math.radians(100))
ANKLE_NEG = (-math.radians(100), -math.radians(30))
LIMITS = [HIP, ANKLE_POS, HIP, ANKLE_NEG, HIP, ANKLE_NEG, HIP, ANKLE_POS]


@pytest.fixture(scope="module")
def env():
    e = AntEnv(seed=0)
    yield e
    e.close()


def _actions(seed: int, n: int, scale: float = 1.0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-scale, scale, (n, 8))


def _body_mean_xy(e: AntEnv) -> tuple[float, float]:
    """Naive: mean over base + 20 link COMs + the floor's origin (the original's 22 parts)."""
    pts = [pb.getBasePositionAndOrientation(e.robot, physicsClientId=e.client)[0]]
    for link in range(20):
        pts.append(pb.getLinkState(e.robot, link, physicsClientId=e.client)[0])
    pts.append((0.0, 0.0, 0.0))
    arr = np.array(pts)
    return float(arr[:, 0].mean()), float(arr[:, 1].mean())


def test_reset_observation_layout(env):
    q = np.array([0.05, 1.0, -0.05, -1.0, 0.02, -0.7, -0.02, 0.7])
    obs, info = env.reset(options={"qpos": q})
    assert obs.shape == (28,) and obs.dtype == np.float32
    np.testing.assert_array_equal(env.joint_positions(), q)
    assert obs[0] == 0.0  # height relative to the start
    assert obs[2] == pytest.approx(1.0, abs=1e-6)  # facing the target at (1000, 0)
    assert obs[1] ** 2 + obs[2] ** 2 == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_array_equal(obs[3:8], 0.0)  # at rest, level
    expected = [
        2 * (qi - 0.5 * (lo + hi)) / (hi - lo) for qi, (lo, hi) in zip(q, LIMITS, strict=True)
    ]
    np.testing.assert_allclose(obs[8:24:2], expected, atol=1e-6)
    np.testing.assert_array_equal(obs[9:24:2], 0.0)  # zero joint velocity
    np.testing.assert_array_equal(obs[24:], 0.0)  # no contact seen yet
    assert info["qpos"].tolist() == q.tolist()


def test_step_observation_matches_naive_reading(env):
    env.reset(seed=3)
    acts = _actions(1, 60, 0.8)
    x0, y0 = _body_mean_xy(env)
    z0 = pb.getBasePositionAndOrientation(env.robot, physicsClientId=env.client)[0][2]
    for a in acts:
        obs, reward, term, trunc, info = env.step(a)
        assert np.all(np.abs(obs) <= 5.0)
        pos, orn = pb.getBasePositionAndOrientation(env.robot, physicsClientId=env.client)
        roll, pitch, yaw = pb.getEulerFromQuaternion(orn)
        v = pb.getBaseVelocity(env.robot, physicsClientId=env.client)[0]
        vx = math.cos(yaw) * v[0] + math.sin(yaw) * v[1]  # world velocity in the body's heading
        vy = -math.sin(yaw) * v[0] + math.cos(yaw) * v[1]
        x, y = _body_mean_xy(env)
        ang = math.atan2(-y, 1000 - x) - yaw
        naive = [
            pos[2] - z0,
            math.sin(ang),
            math.cos(ang),
            0.3 * vx,
            0.3 * vy,
            0.3 * v[2],
            roll,
            pitch,
        ]
        np.testing.assert_allclose(obs[:8], np.clip(naive, -5, 5), atol=2e-6)
        # Progress = decrease of the distance to the target, per second.
        d_old, d_new = math.hypot(1000 - x0, y0), math.hypot(1000 - x, y)
        assert info["progress"] == pytest.approx((d_old - d_new) / 0.0165, rel=1e-6, abs=1e-8)
        parts = [
            info[k]
            for k in ("alive", "progress", "electricity", "joints_at_limit", "feet_collision")
        ]
        assert reward == pytest.approx(sum(parts), abs=1e-12)
        assert set(np.unique(obs[24:])) <= {0.0, 1.0}
        x0, y0 = x, y
        if term:
            break


def test_same_seed_same_episode_and_reuse_equals_fresh_world(env):
    acts = _actions(5, 120)

    def episode(e: AntEnv, seed: int) -> np.ndarray:
        o, _ = e.reset(seed=seed)
        out = [o]
        for a in acts:
            o, *_ = e.step(a)
            out.append(o)
        return np.array(out)

    first = episode(env, 11)
    episode(env, 12)  # a different episode in between
    again = episode(env, 11)
    fresh = AntEnv()
    try:
        fresh_run = episode(fresh, 11)
    finally:
        fresh.close()
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, fresh_run)
    assert not np.array_equal(first, episode(env, 12))


def test_fall_terminates(env):
    env.reset(seed=0)
    steps = 0
    for _ in range(200):
        obs, reward, term, trunc, info = env.step(np.zeros(8))  # limp legs: the torso drops
        steps += 1
        if term:
            break
    assert term and not trunc and steps < 200
    assert info["alive"] == -1.0
    assert env.torso_position()[2] <= 0.26 + 1e-6


def test_time_limit_truncates():
    e = AntEnv(seed=0, max_steps=5)
    try:
        e.reset()
        flags = [e.step(np.full(8, 0.1))[2:4] for _ in range(5)]
    finally:
        e.close()
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def test_bad_inputs_raise(env):
    env.reset(seed=0)
    with pytest.raises(WnchlError, match="shape"):
        env.step(np.zeros(7))
    with pytest.raises(WnchlError, match="non-finite"):
        env.step(np.array([np.nan] + [0.0] * 7))
    with pytest.raises(WnchlError, match="qpos"):
        env.reset(options={"qpos": [0.0] * 3})


def _naive_early_stop(progress: list[float]) -> int | None:
    """Steps taken when the rule fires: the reference loop (ndr09/NCHL task.py) verbatim.

    ``t`` counts from 0 and is incremented after the check, as there.
    """
    neg_count = 0
    t = 0
    for rew in progress:
        if t > 200:
            neg_count = neg_count + 1 if rew < 0.0 else 0
            if neg_count > 30:
                return t + 1
        t += 1
    return None


@pytest.mark.parametrize(
    "progress",
    [
        [-1.0] * 400,  # negative from the start: the first 201 steps do not count
        [1.0] * 210 + [-1.0] * 30 + [0.0] + [-1.0] * 31 + [1.0] * 50,  # zero breaks the run
        [1.0] * 250 + [-0.5] * 30 + [1.0] * 100,  # exactly 30: never stops
        list(np.random.default_rng(0).normal(-0.8, 1.0, 1000)),
    ],
)
def test_early_stop_rule(progress):
    fit = AntFitness()
    fit.start({"x": 0.0})
    stopped = None
    for t, p in enumerate(progress, start=1):
        if fit.update(2.0 * p, {"progress": p, "x": 0.01 * t}):
            stopped = t
            break
    assert stopped == _naive_early_stop(progress)
    n = stopped or len(progress)
    assert fit.value == pytest.approx(sum(progress[:n]))
    assert fit.extras()["env_return"] == pytest.approx(2.0 * sum(progress[:n]))
    assert fit.extras()["steps"] == n


def test_early_stop_fires_after_232_steps_at_the_earliest():
    assert _naive_early_stop([-1.0] * 400) == 232
    fit = AntFitness()
    fit.start({})
    stops = [fit.update(0.0, {"progress": -1.0}) for _ in range(232)]
    assert stops[-1] and not any(stops[:-1])


def test_pairwise_sum_equals_numpy():
    rng = np.random.default_rng(2)
    for n in list(range(0, 140)) * 5:
        x = rng.standard_normal(n) * 10.0 ** rng.integers(-8, 8, n)
        assert pairwise_sum(x.tolist()) == float(np.add.reduce(x))
    for _ in range(2000):  # the unrolled forms the env uses per step
        x = rng.standard_normal(22) * 10.0 ** rng.integers(-8, 8, 22)
        assert _sum22(x.tolist()) == float(np.add.reduce(x))
        assert _sum8(x[:8].tolist()) == float(np.add.reduce(x[:8]))


def test_presets_and_rollout_with_trajectory():
    medium, high = wnchl.make_task("ant-medium"), wnchl.make_task("ant-high")
    assert medium.sizes == (28, 128, 64, 8) and high.sizes == (28, 256, 128, 8)
    assert medium.fixed_eta is None and high.fixed_eta is None
    assert medium.max_steps == 1000
    clone = pickle.loads(pickle.dumps(medium))  # process-pool workers receive tasks pickled
    assert clone.sizes == medium.sizes and isinstance(clone.make_fitness(), AntFitness)
    with pytest.raises(WnchlError, match="unknown option"):
        wnchl.make_task("ant-medium", colour="red")
    sizes = medium.sizes
    rules = np.random.default_rng(0).uniform(-1, 1, (sum(sizes), 5))
    rules[:, 0] = 0.02
    policy = wnchl.make_policy("nchl", sizes, rules, seed=0, task="ant-medium")
    fit, res = wnchl.rollout(policy, medium, seed=4, record=True, max_steps=40)
    assert res.steps == res.trajectory.observations.shape[0] <= 40
    tr = res.trajectory
    assert [a.shape[1] for a in tr.activations] == list(sizes)
    assert tr.preactivations[0] is None and tr.preactivations[-1].shape == (res.steps, 8)
    assert fit == pytest.approx(res.extras["progress"])
    assert "env_return" in res.extras
    assert wnchl.rollout(policy, "ant-medium", seed=4, max_steps=40) == fit


def test_render_frames_and_gif(tmp_path):
    from PIL import Image

    from wnchl.tasks.ant import render_policy

    sizes = (28, 128, 64, 8)
    rules = np.random.default_rng(1).uniform(-1, 1, (sum(sizes), 5))
    policy = wnchl.make_policy("nchl", sizes, rules, eta=0.01, task="ant-medium")
    out = tmp_path / "ant.gif"
    frames = render_policy(policy, "ant-medium", out, seconds=0.1, seed=0, width=64, height=48)
    assert frames == 4  # reset frame + one every 2 of the 6 steps
    with Image.open(out) as im:
        assert im.size == (64, 48) and im.n_frames == frames
        rgb = np.asarray(im.convert("RGB"))
    assert rgb.std() > 1.0  # a scene, not a blank frame


def test_render_command(tmp_path, capsys):
    from wnchl.cli import main

    sizes = (28, 128, 64, 8)
    rules = np.random.default_rng(2).uniform(-1, 1, (sum(sizes), 5))
    path = tmp_path / "p.policy"
    wnchl.make_policy("nchl", sizes, rules, eta=0.01, task="ant-medium").save(path)
    out = tmp_path / "walk.gif"
    assert main(["render", str(path), "--out", str(out), "--seconds", "0.05"]) == 0
    assert out.stat().st_size > 0 and "walk.gif" in capsys.readouterr().out
    # No task recorded and none given; a task with no renderer; a non-GIF output.
    bare = tmp_path / "bare.policy"
    wnchl.make_policy("nchl", sizes, rules, eta=0.01).save(bare)
    assert main(["render", str(bare), "--out", str(out)]) == 2
    assert "does not record its task" in capsys.readouterr().err
    assert main(["render", str(path), "--out", str(out), "--task", "gym:Pendulum-v1"]) == 2
    assert "no renderer" in capsys.readouterr().err
    assert main(["render", str(path), "--out", str(tmp_path / "x.png")]) == 2
    assert ".gif" in capsys.readouterr().err


def test_ant_step_before_reset_after_close_and_with_strings_are_clear_errors() -> None:
    # Before: a step before reset ran from the saved world and scored -60605; after
    # close it was pybullet's "Not connected"; strings were numpy's ValueError.
    from wnchl.errors import WnchlError
    from wnchl.gym_envs import make_ant_env

    env = make_ant_env()
    with pytest.raises(WnchlError, match="step called before reset"):
        env.step(np.zeros(8))
    env.reset(seed=0)
    with pytest.raises(WnchlError, match="action must be 8 real numbers"):
        env.step(np.array(["a"] * 8))
    env.step(np.zeros(8))
    env.close()
    with pytest.raises(WnchlError, match="AntEnv is closed"):
        env.step(np.zeros(8))
