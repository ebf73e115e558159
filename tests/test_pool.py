"""The worker pool: state built once per worker and reused, results in item order, one
BLAS thread per worker; ``evaluate_policy`` in a pool equals its serial loop."""

from __future__ import annotations

import os
import time

import numpy as np
from test_es_toytask import register_toy
from threadpoolctl import threadpool_info

import wnchl
from wnchl.evaluate import eval_seeds, evaluate_policy
from wnchl.pool import WorkerPool

register_toy()


def _counter() -> dict[str, int]:
    return {"calls": 0}


def _visit(state: dict[str, int], item: float) -> tuple[float, int, int]:
    time.sleep(item)  # uneven items: later ones may finish first
    state["calls"] += 1
    return item, os.getpid(), state["calls"]


def _blas_threads(state: object, item: int) -> list[int]:
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_results_come_back_in_item_order_and_worker_state_is_kept() -> None:
    items = [0.05, 0.0, 0.03, 0.0, 0.01, 0.0]
    with WorkerPool(2, _counter) as pool:
        first = pool.map(_visit, items)
        second = pool.map(_visit, items)
    assert [r[0] for r in first] == items and [r[0] for r in second] == items
    # Each worker counts its own calls across both map calls: state built once, not per call.
    counts: dict[int, list[int]] = {}
    for _, pid, calls in first + second:
        counts.setdefault(pid, []).append(calls)
    assert sum(len(c) for c in counts.values()) == 2 * len(items)
    for c in counts.values():
        assert sorted(c) == list(range(1, len(c) + 1))


def test_workers_run_blas_on_one_thread() -> None:
    with WorkerPool(2, _counter) as pool:
        for threads in pool.map(_blas_threads, range(4)):
            assert threads and all(n == 1 for n in threads)


def test_evaluate_policy_in_a_pool_equals_the_serial_loop_and_naive_rollouts() -> None:
    task = wnchl.make_task("toy-target")
    rules = np.random.default_rng(3).uniform(-1, 1, (sum(task.sizes), 5))
    policy = wnchl.make_policy("nchl", task.sizes, rules, task="toy-target")
    seeds = eval_seeds(7, 6)
    serial = evaluate_policy(policy, task, seeds)
    pooled = evaluate_policy(policy, task, seeds, workers=2)
    naive = [wnchl.rollout(policy, task, seed=s) for s in seeds]
    assert np.array_equal(serial, pooled) and np.array_equal(serial, naive)
    assert len(set(serial.tolist())) == len(seeds)  # the seeds do change the episodes
