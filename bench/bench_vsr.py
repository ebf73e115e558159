"""VSR: seconds per 3600-step episode of vsr-biped-high with an NcHL controller, one core.

The machine is shared, so every figure is a minimum over repeats (the run least
disturbed by other processes); the median episode is reported alongside. The
step is split into physics (one 1/60 s pymunk step, 10 iterations), the springs'
per-step dyn4j stiffness and damping (computed and written), sensing, the rest of
``env.step`` and the controller, each timed in batches at a mid-episode state.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

import wnchl
from bench.common import Row
from wnchl.tasks import Task, make_task, rollout

TARGET_S = 0.8


def _policy(task: Task) -> wnchl.Policy:
    rules = np.random.default_rng(0).normal(0.0, 0.3, (sum(task.sizes), 5))
    return wnchl.make_policy("nchl", task.sizes, rules, eta=0.1)


def _min_us(fn: Callable[[], object], number: int, repeat: int = 15) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best * 1e6


def run() -> list[Row]:
    task = make_task("vsr-biped-high", terrain="hilly-3-30-0")
    pol = _policy(task)
    env = task.make_env(0)
    rollout(pol, task, seed=0, env=env, max_steps=200)  # warm up
    wall, cpu = [], []
    for _ in range(5):
        t0, c0 = time.perf_counter(), time.process_time()
        rollout(pol, task, seed=0, env=env)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    episode = min(wall)
    # Component split at a mid-episode state (contacts, full sensor windows).
    ctrl = pol.controller()
    ctrl.reset()
    obs, _ = env.reset(seed=0)
    for _ in range(1500):
        obs, *_ = env.step(ctrl.step(obs))
    action = ctrl.step(obs)
    t_ctrl = _min_us(lambda: ctrl.step(obs), 100)
    t_step = _min_us(lambda: env.step(action), 30)
    t_phys = _min_us(env._advance, 30)
    t_springs = _min_us(env._update_springs, 100)
    t_sense = _min_us(env.sensors.sense, 100)
    return [
        Row(
            "vsr",
            "biped-high episode (3600 steps, NcHL), min of 5",
            episode,
            "s",
            f"<= {TARGET_S}",
            episode <= TARGET_S,
        ),
        Row("vsr", "biped-high episode, median of 5", float(np.median(wall)), "s"),
        Row("vsr", "biped-high episode CPU time, min of 5", min(cpu), "s"),
        Row("vsr", "per step: env.step", t_step, "us"),
        Row("vsr", "per step: physics (1 step, 10 iterations)", t_phys, "us"),
        Row("vsr", "per step: spring stiffness / damping", t_springs, "us"),
        Row("vsr", "per step: sensors", t_sense, "us"),
        Row("vsr", "per step: other env work", t_step - t_phys - t_springs - t_sense, "us"),
        Row("vsr", "per step: NcHL controller", t_ctrl, "us"),
    ]
