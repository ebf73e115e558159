"""The shared episode runner on a tiny deterministic env (no simulator needed)."""

from __future__ import annotations

import numpy as np
import pytest

import wnchl
from wnchl.tasks.base import ReturnFitness, Task
from wnchl.tasks.runner import run_episode, run_population


class DriftEnv:
    """obs = position (2,), reward = -|pos - target|; ends after `length` steps or when far."""

    observation_size = 2
    action_size = 2

    def __init__(self, length: int = 25) -> None:
        self.length = length

    def reset(self, *, seed=None, options=None):
        rng = np.random.default_rng(seed)
        self.pos = rng.uniform(-1, 1, 2)
        self.t = 0
        return self.pos.copy(), {"start": self.pos.copy()}

    def step(self, action):
        self.pos = self.pos + 0.1 * np.asarray(action)
        self.t += 1
        reward = -float(np.abs(self.pos - 0.5).sum())
        far = bool(np.abs(self.pos).max() > 3)
        return self.pos.copy(), reward, far, self.t >= self.length, {"t": self.t}

    def close(self):
        pass


class StopAfter(ReturnFitness):
    def __init__(self, n: int) -> None:
        super().__init__()
        self.n, self.k = n, 0

    def start(self, info):
        super().start(info)
        self.k = 0

    def update(self, reward, info):
        super().update(reward, info)
        self.k += 1
        return self.k >= self.n


def _task(length: int = 25) -> Task:
    return Task(
        name="drift",
        sizes=(2, 4, 2),
        fixed_eta=None,
        env_factory=lambda seed: DriftEnv(length),
        max_steps=100,
    )


def _policy(seed: int, model: str = "nchl") -> wnchl.Policy:
    rng = np.random.default_rng(seed)
    return wnchl.make_policy(
        model, (2, 4, 2), rng.uniform(-1, 1, (8, 5)), mw=2 if model == "wnchl" else None
    )


def test_fitness_is_the_sum_of_rewards_and_recording_is_complete() -> None:
    task = _task()
    fit, res = wnchl.rollout(_policy(0), task, seed=3, record=True)
    traj = res.trajectory
    assert res.steps == 25 and res.truncated and not res.terminated
    assert fit == pytest.approx(traj.rewards.sum())
    assert traj.observations.shape == (25, 2) and traj.actions.shape == (25, 2)
    assert [a.shape for a in traj.activations] == [(25, 2), (25, 4), (25, 2)]
    assert traj.preactivations[0] is None
    np.testing.assert_allclose(traj.activations[0], np.tanh(traj.observations))
    np.testing.assert_allclose(np.tanh(traj.preactivations[-1]), traj.actions)
    # Replaying the recorded observations through a fresh controller gives the actions.
    ctrl = _policy(0).controller()
    ctrl.reset()
    replay = np.stack([ctrl.step(o) for o in traj.observations])
    np.testing.assert_array_equal(replay, traj.actions)


def test_same_seed_same_episode_and_early_stop() -> None:
    task = _task()
    a = wnchl.rollout(_policy(1), task, seed=5)
    b = wnchl.rollout(_policy(1), task, seed=5)
    c = wnchl.rollout(_policy(1), task, seed=6)
    assert a == b and a != c
    env = task.make_env(0)
    res = run_episode(_policy(1).controller(), env, StopAfter(7), seed=5)
    assert res.steps == 7 and res.early_stopped


@pytest.mark.parametrize("model", ["nchl", "wnchl"])
def test_population_run_equals_single_runs(model: str) -> None:
    task = _task(length=30)
    policies = [_policy(s, model) for s in range(5)]
    seeds = [10, 11, 12, 13, 14]
    # Episodes of different lengths: finished rows keep stepping, their results must not move.
    lengths = [12, 30, 7, 21, 30]
    envs = [DriftEnv(n) for n in lengths]
    results = run_population(
        wnchl.batch_controller(policies), envs, [task.make_fitness() for _ in seeds], seeds=seeds
    )
    for p, s, n, r in zip(policies, seeds, lengths, results, strict=True):
        single = run_episode(p.controller(), DriftEnv(n), task.make_fitness(), seed=s)
        assert r.fitness == pytest.approx(single.fitness, abs=1e-12)
        assert r.steps == single.steps == n


def test_unknown_task_is_a_clear_error() -> None:
    with pytest.raises(wnchl.WnchlError, match="unknown task 'no-such-task'"):
        wnchl.make_task("no-such-task")


def test_a_factory_that_returns_no_task_is_a_clear_error() -> None:
    from wnchl.tasks import base

    wnchl.register_task("returns-none", lambda name, **kw: None)
    try:
        with pytest.raises(wnchl.WnchlError, match="its factory returned NoneType, not a Task"):
            wnchl.make_task("returns-none")  # make_task returned None before
    finally:
        base._EXACT.pop("returns-none", None)


@pytest.mark.parametrize(
    "args,kwargs,message",
    [
        ((None, [0]), {}, "expected a policy or a controller"),
        (("P", 3), {}, "seeds must be a list of ints"),
        (("P", [-1]), {}, "seed must be >= 0"),  # gymnasium's own error before
        (("P", [0.5]), {}, "seed must be an integer"),  # silently seed 0 before
        (("P", [0]), {"max_steps": 0}, "max_steps must be >= 1"),  # scored 0.0 before
        (("P", [0]), {"workers": "2"}, "workers must be an integer"),
    ],
)
def test_evaluate_policy_checks_its_arguments_as_rollout_does(args, kwargs, message) -> None:
    from wnchl.evaluate import evaluate_policy

    task = wnchl.make_task("gym:Pendulum-v1")
    pol = wnchl.make_policy("nchl", task.sizes, np.zeros((sum(task.sizes), 5)))
    agent, seeds = args
    with pytest.raises(wnchl.WnchlError, match=message):
        evaluate_policy(pol if agent == "P" else agent, task, seeds, **kwargs)
    # A task name works as in rollout, with the same score.
    by_name = evaluate_policy(pol, "gym:Pendulum-v1", [0], max_steps=5)
    assert by_name[0] == wnchl.rollout(pol, task, seed=0, max_steps=5)
