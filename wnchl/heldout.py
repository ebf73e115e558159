"""Held-out tests of a run's solution: the episodes, the score records and the files.

A *mark* is a number of evaluations. At a mark the strategy's recommended solution (the
distribution mean of ES2 / PGPE / OpenAI-ES / CMA-ES, ES1's elite, else the best sample)
is scored on held-out episodes whose seeds come from a stream of their own
(:data:`wnchl.seeding.STREAM_TEST`), the same for every run and never counted in the
budget. ``wnchl train --test-every N`` scores a run every N evaluations as it trains;
the learning study (:mod:`wnchl.experiments.marks`) trains its runs mark by mark. Both
write the same files and get the same numbers for the same run:

- ``RUN/test_scores.jsonl``: one record per mark (rewritten atomically);
- ``RUN/best_tested.policy``: the solution of the mark with the best test mean so far
  (a noisy strategy's later marks can score lower than an earlier one).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wnchl.fileio import atomic_write
from wnchl.seeding import STREAM_TEST, STREAM_VALIDATION, seed_for

if TYPE_CHECKING:
    from wnchl.policy import Policy
    from wnchl.train import TrainConfig

SCORES = "test_scores.jsonl"
BEST_TESTED = "best_tested.policy"


@dataclass(frozen=True)
class HeldOut:
    """A held-out test: episodes (Ant: seeds of STREAM_TEST; VSR: the validation
    terrains 0..n-1) and their step limit (None = the task's own)."""

    episodes: int = 20
    max_steps: int | None = None


def heldout_seeds(n: int) -> list[int]:
    """The seeds of the first ``n`` held-out test episodes (the same for every run)."""
    return [seed_for(0, STREAM_TEST, k) for k in range(n)]


def fresh_seeds(n: int) -> list[int]:
    """Seeds of ``n`` Ant episodes that no mark has seen: `wnchl zoo add` scores a
    best-tested solution there, because it was picked on the held-out episodes."""
    return [seed_for(1, STREAM_TEST, k) for k in range(n)]


def validation_seeds(n: int, seed: int = 0) -> list[int]:
    """Seeds of ``n`` validation episodes (``wnchl pick``): a stream of their own, apart
    from training, ``wnchl eval``, the held-out tests and the fresh episodes, so picking
    among solutions on them leaves the held-out score of the pick unbiased."""
    return [seed_for(seed, STREAM_VALIDATION, k) for k in range(n)]


def heldout_task(name: str, task_kwargs: dict[str, Any], test: HeldOut) -> tuple[Any, list[int]]:
    """The task of a held-out test and its episode seeds."""
    from wnchl.tasks.base import make_task

    if name.startswith("vsr"):  # episode seed k -> validation terrain k
        return make_task(name, **{**task_kwargs, "terrain": "validation"}), list(
            range(test.episodes)
        )
    return make_task(name, **task_kwargs), heldout_seeds(test.episodes)


def read_scores(run_dir: Path) -> dict[int, dict[str, Any]]:
    """The run's test records by mark (a torn last line, from a kill, is ignored)."""
    path = Path(run_dir) / SCORES
    out: dict[int, dict[str, Any]] = {}
    if not path.exists():
        return out
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            break
        out[int(rec["mark"])] = rec
    return out


def write_scores(run_dir: Path, scores: dict[int, dict[str, Any]]) -> None:
    text = "".join(json.dumps(scores[m]) + "\n" for m in sorted(scores))
    atomic_write(Path(run_dir) / SCORES, text.encode())


def is_new_best(mark: int, scores: dict[int, dict[str, Any]]) -> bool:
    """Whether ``mark``'s test mean beats every other mark's. Ties keep the earlier mark
    (ES1's elite often stands unchanged from mark to mark): its evaluations are the ones
    it took to find that solution."""
    mean = scores[mark]["mean"]
    return all(mean > r["mean"] for m, r in scores.items() if m != mark)


def solution(strategy: Any, state: Any, book: dict[str, Any]) -> tuple[np.ndarray | None, str]:
    """(the solution a mark scores, what it is): the strategy's recommended one, else the
    best sample of the run (random search)."""
    x = strategy.recommended(state)
    if x is None:
        return book["best_genome"], "best sample"
    return x, strategy.recommended_kind()


def score_mark(
    cfg: TrainConfig,
    genome: np.ndarray,
    kind: str,
    *,
    mark: int,
    generation: int,
    book: dict[str, Any],
    test: HeldOut,
    workers: int = 1,
    held: tuple[Any, list[int]] | None = None,
) -> tuple[dict[str, Any], Policy]:
    """Score ``genome`` (the run's solution at ``mark``) on the held-out test: its
    record and its policy, whose metadata carries the test. ``held``: the test's task
    and seeds, when already built (:func:`heldout_task`)."""
    import wnchl
    from wnchl.evaluate import evaluate_policy

    spec = cfg.eval_spec()
    task, seeds = held or heldout_task(cfg.task, dict(cfg.task_kwargs), test)
    policy = wnchl.policy_from_genome(genome, **spec.policy_kwargs(task))
    t0 = time.perf_counter()
    s = evaluate_policy(
        policy, task, seeds, workers=min(workers, len(seeds)), max_steps=test.max_steps
    )
    rec = {
        "mark": int(mark),
        "evaluations": int(book["evaluations"]),
        "generation": int(generation),
        "env_steps": int(book["env_steps"]),
        "wall_time": float(book["wall_time"]),
        "solution": kind,
        "episodes": len(seeds),
        "scores": [float(v) for v in s],
        "mean": float(s.mean()),
        "std": float(s.std()),
        "test_time": time.perf_counter() - t0,
    }
    meta = {
        "es": cfg.es,
        "solution": kind,
        "evaluations": rec["evaluations"],
        "train_seed": cfg.seed,
        "test_mean": rec["mean"],
        "test_std": rec["std"],
        "test_episodes": len(seeds),
        "task_kwargs": dict(cfg.task_kwargs),
        "mark": int(mark),
    }
    return rec, dataclasses.replace(policy, meta=meta)


def record_mark(
    run_dir: Path, scores: dict[int, dict[str, Any]], rec: dict[str, Any], tested: Policy
) -> bool:
    """Add ``rec`` to ``scores`` and the run's files; True when it is the best mark so far
    (its solution is then ``RUN/best_tested.policy``)."""
    mark = int(rec["mark"])
    scores[mark] = rec
    best = is_new_best(mark, scores)
    if best:
        tested.save(Path(run_dir) / BEST_TESTED)
    write_scores(run_dir, scores)
    return best


def next_mark(test_every: int, budget: int, lo: int) -> int | None:
    """The first mark at or above ``lo`` of a run tested every ``test_every``
    evaluations up to ``budget`` (the multiples, and the budget itself); None past it."""
    if lo > budget:
        return None
    m = max(test_every, -(-lo // test_every) * test_every)
    return min(m, budget)
