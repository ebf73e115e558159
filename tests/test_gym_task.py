"""``gym:`` tasks: any Gymnasium env with flat Box spaces through the shared runner."""

from __future__ import annotations

import pickle
import sys

import numpy as np
import pytest

import wnchl
from wnchl.errors import WnchlError
from wnchl.tasks.gym import GymEnv

gymnasium = pytest.importorskip("gymnasium")


class _Skewed(gymnasium.Env):
    """Tiny env with asymmetric and unbounded action dims; reward = last action's first entry."""

    def __init__(self):
        self.observation_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), dtype=np.float64)
        self.action_space = gymnasium.spaces.Box(
            np.array([0.0, -3.0, -np.inf]), np.array([10.0, 1.0, np.inf]), dtype=np.float64
        )
        self.last = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.np_random.uniform(-1, 1, 2), {}

    def step(self, action):
        self.last = np.array(action)
        return np.zeros(2), float(action[0]), False, False, {}


gymnasium.register("WnchlSkewed-v0", entry_point=_Skewed, max_episode_steps=7)


def _policy(sizes, seed=0):
    rules = np.random.default_rng(seed).uniform(-1, 1, (sum(sizes), 5))
    return wnchl.make_policy("nchl", sizes, rules, eta=0.05, w0="uniform", seed=seed)


def test_pendulum_task_sizes_and_episode():
    task = wnchl.make_task("gym:Pendulum-v1", hidden=16)
    assert task.sizes == (3, 16, 1) and task.fixed_eta is None
    assert task.max_steps == 200 and task.dt == pytest.approx(0.05)
    assert wnchl.make_task("gym:Pendulum-v1", hidden=(8, 4)).sizes == (3, 8, 4, 1)
    assert wnchl.make_task("gym:Pendulum-v1", hidden=0).sizes == (3, 1)
    clone = pickle.loads(pickle.dumps(task))
    assert clone.make_env(0).observation_size == 3
    policy = _policy(task.sizes)
    fit, res = wnchl.rollout(policy, task, seed=3, record=True)
    assert res.steps == 200 and res.truncated and not res.terminated
    assert fit == pytest.approx(res.trajectory.rewards.sum())
    assert -16.3 * 200 <= fit <= 0.0  # Pendulum's reward is in [-16.27, 0] per step
    assert res.extras["env_return"] == fit
    assert wnchl.rollout(policy, task, seed=3) == fit  # same seed, same episode


def test_rollout_reuses_env_and_matches_direct_gymnasium():
    task = wnchl.make_task("gym:Pendulum-v1", hidden=4)
    ctrl = _policy(task.sizes, seed=1).controller()
    env = task.make_env(5)
    fit = wnchl.rollout(ctrl, task, seed=5, env=env)
    # The same loop by hand on a raw gymnasium env: scale tanh outputs to [-2, 2].
    raw = gymnasium.make("Pendulum-v1")
    ctrl.reset()
    obs, _ = raw.reset(seed=5)
    total = 0.0
    for _ in range(200):
        a = ctrl.step(np.asarray(obs, dtype=np.float64))
        obs, r, term, trunc, _ = raw.step((2.0 * np.clip(a, -1, 1)).astype(np.float32))
        total += r
        if term or trunc:
            break
    raw.close()
    assert fit == pytest.approx(total, rel=1e-12)
    env.close()


def test_action_scaling_to_box_bounds():
    env = GymEnv("WnchlSkewed-v0", seed=0)
    np.testing.assert_allclose(env.scale_action(np.array([-1.0, -1.0, 7.5])), [0.0, -3.0, 7.5])
    np.testing.assert_allclose(env.scale_action(np.array([1.0, 1.0, -2.0])), [10.0, 1.0, -2.0])
    np.testing.assert_allclose(env.scale_action(np.array([0.0, 0.5, 0.0])), [5.0, 0.0, 0.0])
    np.testing.assert_allclose(env.scale_action(np.array([3.0, -9.0, 0.0])), [10.0, -3.0, 0.0])
    env.reset()
    _, reward, *_ = env.step(np.array([0.2, 0.0, 0.0]))
    assert reward == pytest.approx(6.0)
    with pytest.raises(WnchlError, match="shape"):
        env.step(np.zeros(2))
    env.close()


def test_env_seed_is_used_by_first_reset():
    a, b = GymEnv("WnchlSkewed-v0", seed=9), GymEnv("WnchlSkewed-v0", seed=9)
    np.testing.assert_array_equal(a.reset()[0], b.reset()[0])
    assert wnchl.make_task("gym:WnchlSkewed-v0").max_steps == 7


def test_unsupported_spaces_and_ids_raise():
    with pytest.raises(WnchlError, match="Box"):
        wnchl.make_task("gym:CartPole-v1")  # Discrete actions
    with pytest.raises(WnchlError, match="gym:NoSuchEnv-v0"):
        wnchl.make_task("gym:NoSuchEnv-v0")
    with pytest.raises(WnchlError, match="environment id"):
        wnchl.make_task("gym:")


def test_missing_gymnasium_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # import now raises ModuleNotFoundError
    with pytest.raises(WnchlError, match="pip install gymnasium"):
        wnchl.make_task("gym:Pendulum-v1")
