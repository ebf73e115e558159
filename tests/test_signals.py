"""Task signal descriptions (what each input / output is) against the tasks themselves."""

from __future__ import annotations

import math

import numpy as np
import pytest

import wnchl
from wnchl.errors import WnchlError
from wnchl.tasks.signals import Signal, evaluate, to_c


def test_scale_expressions_evaluate_and_print_as_c() -> None:
    assert evaluate("0.5 + 0.5 * tanh(4 * (x - 1))", 1.25) == 0.5 + 0.5 * math.tanh(1.0)
    assert evaluate("2 * (x + 1.5) / 3", 0.0) == 1.0
    assert to_c("0.5 + 0.5 * tanh(4 * (x - 1))") == "0.5f + 0.5f * tanhf(4.0f * (x - 1.0f))"
    assert to_c("x / 10", "double") == "x / 10.0"
    for bad in ("__import__('os')", "x ** 2", "y + 1", "x; 1", "open(x)"):
        with pytest.raises(WnchlError):
            Signal("s", "s", "", 0.0, 1.0, bad)


def test_every_preset_describes_each_input_and_output() -> None:
    from wnchl.experiments.common import ANT_TASKS, VSR_TASKS

    for name in (*ANT_TASKS, *VSR_TASKS):  # the presets (other test modules register toys)
        task = wnchl.make_task(name)
        obs, act = task.signals()
        assert len(obs) == task.n_in and len(act) == task.n_out, name
        assert task.observations and task.actions, name  # the task's own, not by index
        assert len({s.name for s in obs}) == len(obs), name  # names tell inputs apart
        for s in (*obs, *act):
            assert s.low < s.high and s.unit and s.what, (name, s)


def test_ant_scalings_are_the_env_observations() -> None:
    from wnchl.tasks import ant
    from wnchl.tasks.ant_signals import ACTIONS, JOINTS, OBSERVATIONS

    env = ant.AntEnv(0)
    try:
        rng = np.random.default_rng(5)
        env.reset(seed=3)
        for _ in range(40):
            obs, *_ = env.step(rng.uniform(-1, 1, 8))
        q = env.joint_positions()
        qd = [s[1] for s in ant.pb.getJointStates(env.robot, ant._REV, physicsClientId=env.client)]
        for k in range(8):
            pos, speed = OBSERVATIONS[8 + 2 * k], OBSERVATIONS[9 + 2 * k]
            assert pos.name == f"{JOINTS[k][0]}.angle"
            assert np.clip(evaluate(pos.scale, q[k]), -5, 5) == pytest.approx(
                obs[8 + 2 * k], abs=1e-6
            )
            assert np.clip(evaluate(speed.scale, qd[k]), -5, 5) == pytest.approx(
                obs[9 + 2 * k], abs=1e-6
            )
        assert set(obs[24:28].tolist()) <= {0.0, 1.0}  # foot contacts
    finally:
        env.close()
    assert all(evaluate(a.scale, 0.5) == 0.5 * ant.POWER for a in ACTIONS)
    assert obs[1] ** 2 + obs[2] ** 2 == pytest.approx(1.0, abs=1e-6)  # sin, cos of one angle


def test_vsr_signals_follow_the_observation_order_and_scale_the_area() -> None:
    from wnchl.tasks.vsr.sensors import observation_index

    task = wnchl.make_task("vsr-biped-high", terrain="flat")
    env = task.make_env(0)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(2)
    for _ in range(30):
        obs, *_ = env.step(rng.uniform(-1, 1, task.n_out))
    inputs, outputs = task.signals()
    kinds = {0: "area", 1: "touch", 2: "vx", 3: "vy", 4: "lidar1", 5: "lidar2", 6: "lidar3"}
    for k, flat in enumerate(observation_index(env.robot)):
        voxel, col = divmod(int(flat), 7)
        assert inputs[k].name == f"v{voxel}.{kinds[col]}"
        if col == 0:  # the area sensor from the voxel's area ratio
            ar = env.sensors.area_ratio[voxel]
            assert evaluate(inputs[k].scale, ar) == pytest.approx(obs[k], abs=1e-12)
    assert [s.name for s in outputs] == [f"v{i}.contract" for i in range(task.n_out)]
    assert all(0.0 <= v <= 1.0 for v in obs)  # the described range of every input
