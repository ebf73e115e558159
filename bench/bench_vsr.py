"""VSR: seconds per 3600-step episode of vsr-biped-high with an NcHL controller, one core.

Also splits the step into physics, sensing and controller, measured side by side.
"""

from __future__ import annotations

import time

import numpy as np

import wnchl
from bench.common import Row
from wnchl.tasks import Task, make_task, rollout

TARGET_S = 0.8


def _policy(task: Task) -> wnchl.Policy:
    rules = np.random.default_rng(0).normal(0.0, 0.3, (sum(task.sizes), 5))
    return wnchl.make_policy("nchl", task.sizes, rules, eta=0.1)


def run() -> list[Row]:
    task = make_task("vsr-biped-high", terrain="hilly-3-30-0")
    pol = _policy(task)
    env = task.make_env(0)
    rollout(pol, task, seed=0, env=env, max_steps=200)  # warm up
    wall, cpu = [], []
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        rollout(pol, task, seed=0, env=env)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    episode = float(np.median(wall))
    # Component split over 600 steps of the same episode.
    ctrl = pol.controller()
    ctrl.reset()
    obs, _ = env.reset(seed=0)
    n = 600
    t_phys = t_sense = t_ctrl = t_total = 0.0
    for _ in range(n):
        t0 = time.perf_counter()
        a = ctrl.step(obs)
        t1 = time.perf_counter()
        obs, *_ = env.step(a)
        t_total += time.perf_counter() - t0
        t_ctrl += t1 - t0
    for _ in range(n):
        t0 = time.perf_counter()
        env._advance()
        t1 = time.perf_counter()
        env.sensors.sense()
        t_phys += t1 - t0
        t_sense += time.perf_counter() - t1
    us = 1e6 / n
    return [
        Row("vsr", "biped-high episode (3600 steps, NcHL)", episode, "s", f"<= {TARGET_S}",
            episode <= TARGET_S),
        Row("vsr", "biped-high episode CPU time", float(np.median(cpu)), "s"),
        Row("vsr", "per step: total", t_total * us, "us"),
        Row("vsr", "per step: physics", t_phys * us, "us"),
        Row("vsr", "per step: sensors", t_sense * us, "us"),
        Row("vsr", "per step: NcHL controller", t_ctrl * us, "us"),
    ]
