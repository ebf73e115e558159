"""Throughput of training evaluation against the raw physics rate, side by side in one run.

One population of ant-medium NcHL genomes (P = 100, U(-1, 1): episodes from 20 steps
(falls) through 232 (the earliest early stop) to 1000) is scored through the training
path (``evaluate_population`` with the serial backend and with a 2-worker pool). Its
episodes' actions are recorded once and replayed as bare physics, i.e. what an episode
costs pybullet alone: ``setJointMotorControlArray`` with the episode's torques and
``stepSimulation``, from the same reset state. The replay runs in one process and in a
2-worker pool (both cores at once), so the table separates

- the software's share: evaluation / raw, both in one process;
- the hardware's share: raw with 2 processes at once / (2 x raw in one);
- the pool's share: 2-worker evaluation / 2-process raw.

Rounds interleave the four measurements; medians over rounds. Target (issue 11):
evaluation >= 85 % of raw x workers. ``WNCHL_BENCH_THROUGHPUT=all`` adds ant-high
NcHL and ant-medium WNcHL M_w = 2 (1 worker vs raw, and 2 workers vs 2-process raw).
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from bench.common import Row

SECTION = "throughput"
POP = int(os.environ.get("WNCHL_BENCH_POP", "100"))
ROUNDS = 3
TARGET = 0.85


class _Replayer:
    """A worker's bare-physics replayer: one Ant world, the env's own physics calls only."""

    def __init__(self, task_name: str) -> None:
        import wnchl

        self.env = wnchl.make_task(task_name).make_env(0)

    def __call__(self, item: tuple[int, np.ndarray]) -> int:
        from wnchl.tasks.ant import _REV, POWER, pb

        seed, actions = item
        env = self.env
        env.reset(seed=seed)
        cid, robot = env.client, env.robot
        for f in (POWER * np.clip(actions, -1.0, 1.0)).tolist():
            pb.setJointMotorControlArray(
                robot, _REV, pb.TORQUE_CONTROL, forces=f, physicsClientId=cid
            )
            pb.stepSimulation(physicsClientId=cid)
        return len(actions)


def _replay(replayer: _Replayer, item: tuple[int, np.ndarray]) -> int:
    return replayer(item)


def _episodes(spec: Any, genomes: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(episode seed, actions) of every genome's training episode, recorded once."""
    from wnchl.evaluate import Evaluator, episode_seeds
    from wnchl.tasks.runner import run_episode

    ev = Evaluator(spec)
    out = []
    for i, g in enumerate(genomes):
        (seed,) = episode_seeds(0, 0, i, 1)
        res = run_episode(
            ev.policy(g).controller(),
            ev.env,
            ev.task.make_fitness(),
            seed=seed,
            max_steps=ev.task.max_steps,
            record=True,
        )
        out.append((seed, res.trajectory.actions))
    ev.close()
    return out


def _measure(task_name: str, model: str, mw: int | None, both: bool) -> list[Row]:
    import wnchl
    from wnchl.evaluate import EvalSpec, evaluate_population
    from wnchl.parallel import make_backend
    from wnchl.pool import WorkerPool

    task = wnchl.make_task(task_name)
    spec = EvalSpec(task=task_name, model=model, mw=mw)
    dim = wnchl.genome_size(model, task.sizes, task.fixed_eta is not None)
    genomes = np.random.default_rng(0).uniform(-1, 1, (POP, dim))
    episodes = _episodes(spec, genomes)
    steps = sum(len(a) for _, a in episodes)
    label = f"{task_name} {model}{'' if mw is None else f' Mw={mw}'}"
    print(f"{label}: {POP} genomes, {steps} env steps per generation", flush=True)

    serial = make_backend("serial", spec)
    pool = make_backend("process", spec, 2)
    replay1 = _Replayer(task_name)
    replay2 = WorkerPool(2, _Replayer, task_name)
    clock = time.perf_counter

    def eval_rate(backend: Any) -> float:
        t0 = clock()
        _, n, _ = evaluate_population(backend, genomes, seed=0, generation=0, episodes=1)
        assert n == steps, (n, steps)  # the replay is of exactly these episodes
        return n / (clock() - t0)

    def raw1() -> float:
        t0 = clock()
        n = sum(replay1(e) for e in episodes)
        return n / (clock() - t0)

    def raw2() -> float:
        t0 = clock()
        n = sum(replay2.map(_replay, episodes))
        return n / (clock() - t0)

    rates: dict[str, list[float]] = {"raw1": [], "raw2": [], "eval1": [], "eval2": []}
    try:
        replay2.map(_replay, episodes[:4])  # warm the workers
        evaluate_population(pool, genomes[:4], seed=0, generation=0, episodes=1)
        for r in range(ROUNDS):
            for key, fn in (
                ("raw1", raw1),
                ("eval1", lambda: eval_rate(serial)),
                ("raw2", raw2),
                ("eval2", lambda: eval_rate(pool)),
            ):
                rates[key].append(fn())
            print(
                f"  round {r}: "
                + ", ".join(f"{k} {v[-1]:.0f}" for k, v in rates.items())
                + " steps/s",
                flush=True,
            )
    finally:
        serial.close()
        pool.close()
        replay1.env.close()
        replay2.close()
    m = {k: float(np.median(v)) for k, v in rates.items()}
    sw = m["eval1"] / m["raw1"]
    hw = m["raw2"] / (2 * m["raw1"])
    on2 = m["eval2"] / m["raw2"]
    total = m["eval2"] / (2 * m["raw1"])
    rows = [
        Row(SECTION, f"{label}: raw physics, 1 process", m["raw1"], "steps/s"),
        Row(SECTION, f"{label}: raw physics, 2 processes at once", m["raw2"], "steps/s"),
        Row(SECTION, f"{label}: evaluation, 1 worker", m["eval1"], "steps/s"),
        Row(SECTION, f"{label}: evaluation, 2 workers", m["eval2"], "steps/s"),
        Row(SECTION, f"{label}: eval 1 worker / raw", sw, "", ">= 0.85", sw >= TARGET),
        Row(SECTION, f"{label}: eval 2 workers / 2-process raw", on2, "", ">= 0.85", on2 >= TARGET),
        Row(SECTION, f"{label}: 2-process raw / (2 x raw) (hardware)", hw),
    ]
    if both:
        rows.append(
            Row(
                SECTION,
                f"{label}: eval 2 workers / (2 x raw)",
                total,
                "",
                ">= 0.85",
                total >= TARGET,
            )
        )
    return rows


def run() -> list[Row]:
    rows = _measure("ant-medium", "nchl", None, both=True)
    if os.environ.get("WNCHL_BENCH_THROUGHPUT") == "all":
        rows += _measure("ant-high", "nchl", None, both=True)
        rows += _measure("ant-medium", "wnchl", 2, both=True)
    else:
        print("(ant-high and WNcHL skipped: set WNCHL_BENCH_THROUGHPUT=all to run them)")
    return rows
