"""The Ant and VSR envs as Gymnasium environments: every registered id passes Gymnasium's
own checker, seeding goes through ``np_random`` with the streams of before, and
registering costs the command line nothing."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import wnchl
from wnchl.gym_envs import ANT_ID, ENV_IDS, VSR_IDS


def test_the_ids_are_registered() -> None:
    assert set(ENV_IDS) <= set(gym.registry)
    assert len(VSR_IDS) == 6 and "wnchl/VSR-worm-high-v0" in VSR_IDS


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes_on_every_registered_id(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any complaint of the checker fails the test
        env = gym.make(env_id, render_mode="rgb_array", disable_env_checker=True)
        try:
            check_env(env.unwrapped)
            env.reset(seed=0)
            frame = env.render()
            assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
        finally:
            env.close()


def _stream(env, seed: int | None, steps: int, rng_seed: int) -> np.ndarray:
    rng = np.random.default_rng(rng_seed)
    obs, _ = env.reset(seed=seed)
    out = [np.asarray(obs, dtype=np.float64)]
    for _ in range(steps):
        obs, *_ = env.step(
            rng.uniform(-1, 1, env.action_space.shape).astype(env.action_space.dtype)
        )
        out.append(np.asarray(obs, dtype=np.float64))
    return np.concatenate(out)


def test_registered_envs_are_the_task_envs_bit_for_bit() -> None:
    ant = gym.make(ANT_ID)
    task_env = wnchl.make_task("ant-medium").make_env(0)
    try:
        np.testing.assert_array_equal(_stream(ant, 3, 30, 1), _stream(task_env, 3, 30, 1))
    finally:
        ant.close()
        task_env.close()
    vsr = gym.make("wnchl/VSR-biped-high-v0", terrain="validation")
    task_env = wnchl.make_task("vsr-biped-high", terrain="validation").make_env(0)
    np.testing.assert_array_equal(_stream(vsr, 2, 20, 5), _stream(task_env, 2, 20, 5))


def test_seeding_keeps_the_streams_of_before() -> None:
    from wnchl.tasks.ant import AntEnv
    from wnchl.tasks.vsr import VSREnv, preset_robot

    env = AntEnv(7)
    try:
        _, info = env.reset()  # the constructor's seed: the generator default_rng(7) was
        np.testing.assert_array_equal(info["qpos"], np.random.default_rng(7).uniform(-0.1, 0.1, 8))
        _, info = env.reset(seed=11)
        np.testing.assert_array_equal(info["qpos"], np.random.default_rng(11).uniform(-0.1, 0.1, 8))
        assert env.np_random_seed == 11
    finally:
        env.close()
    v = VSREnv(preset_robot("worm", "low"), terrain="validation", seed=4)
    _, info = v.reset()  # the episode seed drawn from default_rng(4): validation terrain seed % 5
    drawn = int(np.random.default_rng(4).integers(2**31))
    assert info["terrain"] == f"hilly-3-30-{drawn % 5}"


def test_kwargs_set_terrain_and_episode_length() -> None:
    env = gym.make("wnchl/VSR-worm-medium-v0", terrain="flat", episode_steps=5)
    _, info = env.reset(seed=0)
    assert info["terrain"] == "flat"
    flags = [env.step(env.action_space.sample())[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    ant = gym.make(ANT_ID, max_steps=3)
    try:
        ant.reset(seed=0)
        flags = [ant.step(np.zeros(8, np.float32))[3] for _ in range(3)]
        assert flags == [False, False, True]
    finally:
        ant.close()
    with pytest.raises(wnchl.WnchlError, match="render_mode"):
        gym.make(ANT_ID, render_mode="human")


@pytest.mark.parametrize("order", ["wnchl first", "gymnasium first"])
def test_importing_wnchl_registers_in_either_order(order: str) -> None:
    imports = "import wnchl, gymnasium" if order == "wnchl first" else "import gymnasium, wnchl"
    make = "env = gymnasium.make('wnchl/VSR-worm-low-v0')"
    code = f"{imports}\n{make}\nprint(env.reset(seed=0)[0].shape)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "(3,)"  # the low worm: area sensors on 3 voxels


def test_the_command_line_does_not_import_gymnasium() -> None:
    code = "import sys, wnchl.cli; print('gymnasium' in sys.modules, 'numpy' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.stdout.split() == ["False", "False"], res.stderr


@pytest.mark.parametrize(
    "env_id,kwargs,message",
    [
        (ANT_ID, {"max_steps": 0}, "max_steps must be >= 1"),  # truncated every step
        (ANT_ID, {"max_steps": "3"}, "max_steps must be an integer"),  # was coerced
        (VSR_IDS[2], {"episode_steps": -1}, "episode_steps must be >= 1"),
        (VSR_IDS[2], {"terrain": None}, "terrain must be a string"),
        (VSR_IDS[2], {"terrain": "nope"}, "unknown terrain"),
    ],
)
def test_bad_env_kwargs_are_the_errors_make_task_gives(env_id, kwargs, message) -> None:
    with pytest.raises(wnchl.WnchlError, match=message):
        gym.make(env_id, **kwargs)


def test_rollout_takes_numpy_seeds_and_actions_are_the_callers_to_keep() -> None:
    # gymnasium refuses a numpy integer seed; seeds drawn with rng.integers are one.
    task = wnchl.make_task("vsr-worm-high", episode_steps=30)
    rng = np.random.default_rng(0)
    pol = wnchl.make_policy("nchl", task.sizes, rng.uniform(-1, 1, (sum(task.sizes), 5)), eta=0.1)
    assert wnchl.rollout(pol, task, seed=np.int64(3)) == wnchl.rollout(pol, task, seed=3)
    # An action clipped in place by the caller must not edit the recorded activations.
    ctrl = pol.controller()
    ctrl.reset()
    act = ctrl.step(np.ones(task.sizes[0]))
    kept = ctrl.activations[-1].copy()
    act[:] = 123.0
    assert np.array_equal(ctrl.activations[-1], kept)
    # zoo:NAME is a policy path in the API too, as on the command line.
    assert wnchl.load_policy("zoo:vsr-worm-high-nchl").task == "vsr-worm-high"
