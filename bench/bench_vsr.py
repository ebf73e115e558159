"""VSR: seconds per 3600-step episode of vsr-biped-high with an NcHL controller, one core.

Two implementations of the per-step work around the physics step (sensing, the
springs' per-step dyn4j parameters, dyn4j's continuous collision pass) give the
same bits: the compiled kernel (``vsr_kernel.c``) and the numpy / pure-Python
fallback used when there is no C compiler. Both are timed here, interleaved in
rounds so that the machine's load hits them alike.

The machine is shared, so the episode figure is a minimum over repeats (the run
least disturbed by other processes), with the median alongside. The fallback is
~15x slower, so it is timed on the first 600 steps, beside the kernel on the same
600 steps. ``env.step`` is one call into the kernel (``vsr_step``: rest lengths,
chipmunk's step, the CCD pass, sensing + springs) with a little Python around it; the
split times each part alone (physics: one 1/60 s chipmunk step, 10 iterations) and
the controller, in batches at a mid-episode state.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

import wnchl
from bench.common import Row
from wnchl.tasks import Task, make_task, rollout
from wnchl.tasks.vsr.env import VSREnv

TARGET_S = 0.8
SEGMENT = 600  # steps of the kernel / fallback comparison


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


@contextmanager
def _fallback(env: VSREnv) -> Iterator[None]:
    """The env's fallback paths on its current state (both paths share the buffers)."""
    saved = env._kernel, env._ccd._kernel
    env._kernel = env.sensors.kernel = env._ccd._kernel = None
    try:
        yield
    finally:
        env._kernel, env._ccd._kernel = saved
        env.sensors.kernel = env._kernel


def _timed_rollout(pol: wnchl.Policy, task: Task, env: VSREnv, steps: int | None) -> float:
    t0 = time.perf_counter()
    rollout(pol, task, seed=0, env=env, max_steps=steps)
    return time.perf_counter() - t0


def run() -> list[Row]:
    task = make_task("vsr-biped-high", terrain="hilly-3-30-0")
    pol = _policy(task)
    env = task.make_env(0)
    slow = task.make_env(0)
    slow.use_kernel = False  # instance attribute: the fallback for every episode
    rollout(pol, task, seed=0, env=env, max_steps=200)  # warm up (and build the kernel)
    env.reset(seed=0)
    if env._kernel is None:
        raise SystemExit("bench vsr: the C kernel did not build (no C compiler?)")
    wall, cpu, seg_fast, seg_slow = [], [], [], []
    for r in range(5):
        t0, c0 = time.perf_counter(), time.process_time()
        rollout(pol, task, seed=0, env=env)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        if r < 3:
            seg_fast.append(_timed_rollout(pol, task, env, SEGMENT))
            seg_slow.append(_timed_rollout(pol, task, slow, SEGMENT))
    episode = min(wall)
    fast, slow_s = float(np.median(seg_fast)), float(np.median(seg_slow))
    # Component split at a mid-episode state (contacts, full sensor windows).
    ctrl = pol.controller()
    ctrl.reset()
    obs, _ = env.reset(seed=0)
    for _ in range(1500):
        obs, *_ = env.step(ctrl.step(obs))
    action = ctrl.step(obs)
    rows = env.sensors._cs
    sensors = env.sensors
    kern = env._kernel
    t_ctrl = _min_us(lambda: ctrl.step(obs), 100)
    t_step = _min_us(lambda: env.step(action), 30)
    t_call = _min_us(lambda: kern.step(sensors, False), 30)
    t_phys = _min_us(env._advance, 30)
    t_ccd = _min_us(lambda: env._ccd.events(rows), 100)
    t_sense = _min_us(lambda: sensors.sense(predicted=True), 100)
    with _fallback(env):
        t_ccd_py = _min_us(lambda: env._ccd.events(rows.tolist()), 5, repeat=5)
        t_sense_py = _min_us(lambda: (sensors.sense(predicted=True), env._update_springs()), 20)
    return [
        Row(
            "vsr",
            "biped-high episode (3600 steps, NcHL), kernel, min of 5",
            episode,
            "s",
            f"<= {TARGET_S}",
            episode <= TARGET_S,
        ),
        Row("vsr", "biped-high episode, kernel, median of 5", float(np.median(wall)), "s"),
        Row("vsr", "biped-high episode CPU time, kernel, min of 5", min(cpu), "s"),
        Row("vsr", f"first {SEGMENT} steps, kernel, median of 3", fast, "s"),
        Row("vsr", f"first {SEGMENT} steps, fallback (no C), median of 3", slow_s, "s"),
        Row("vsr", "fallback / kernel (same steps, interleaved)", slow_s / fast, "x"),
        Row("vsr", "per step: env.step (kernel)", t_step, "us"),
        Row("vsr", "per step: the one kernel call (vsr_step)", t_call, "us"),
        Row("vsr", "per step: physics (1 step, 10 iterations)", t_phys, "us"),
        Row("vsr", "per step: CCD pass, kernel", t_ccd, "us"),
        Row("vsr", "per step: sensing + springs, kernel", t_sense, "us"),
        Row(
            "vsr",
            "per step: rest of vsr_step (reads, rest lengths)",
            t_call - t_phys - t_ccd - t_sense,
            "us",
        ),
        Row("vsr", "per step: Python around the call (env.step - vsr_step)", t_step - t_call, "us"),
        Row("vsr", "per step: CCD pass, fallback", t_ccd_py, "us"),
        Row("vsr", "per step: sensing + springs, fallback", t_sense_py, "us"),
        Row("vsr", "per step: NcHL controller", t_ctrl, "us"),
        Row("vsr", "controller share of an episode step", t_ctrl / (t_ctrl + t_step), ""),
    ]
