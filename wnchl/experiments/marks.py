"""Train a run to evaluation marks and score its recommended solution at each one.

A run is advanced mark by mark: ``wnchl train --max-evals MARK`` (a fresh run, or a
``--resume`` of the run directory with the budget raised), so the state at a mark is
exactly that of a run trained straight to it (a generation never crosses a budget).
At each mark the strategy's *recommended* solution (the distribution mean for
ES2 / PGPE / OpenAI-ES / CMA-ES, the elite for ES1, the best sample for random
search) is scored on held-out test episodes with seeds of their own stream
(:data:`wnchl.seeding.STREAM_TEST`); those episodes are not counted in the budget.
Scores go to ``RUN/test_scores.jsonl`` (one line per mark, rewritten atomically), the
solution of the last mark to ``RUN/recommended.policy`` and, for the marks a study
keeps (its report marks), to ``RUN/marks/<mark>.policy``, which later analyses (RQ2's
conversion) score again. A killed run continues from its last checkpoint, and a mark
already scored is never scored again. The test itself and its files are
:mod:`wnchl.heldout`'s, which ``wnchl train --test-every`` shares: the same run gets the
same scores either way.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.checkpoint import CHECKPOINT, read_checkpoint
from wnchl.errors import WnchlError
from wnchl.fileio import atomic_write
from wnchl.heldout import (  # noqa: F401 - the study's names for them
    BEST_TESTED,
    SCORES,
    HeldOut,
    fresh_seeds,
    heldout_seeds,
    heldout_task,
    is_new_best,
    read_scores,
    record_mark,
    score_mark,
    solution,
    write_scores,
)
from wnchl.rundir import RECOMMENDED
from wnchl.train import (
    CONFIG_JSON,
    EXECUTION_KEYS,
    LIMIT_KEYS,
    TrainConfig,
    first_generation_cost,
    make_config,
    resume,
    train,
)

MARKS_DIR = "marks"  # RUN/marks/<mark>.policy: the solution scored at a kept mark
# The best-tested solution scored again on fresh episodes: the held-out ones picked it,
# so their score for it is optimistic (a validation score), the fresh one is not.
BEST_FRESH = "best_tested_fresh.json"


def fresh_score(
    source: Path, episodes: int, workers: int = 1, max_steps: int | None = None
) -> np.ndarray:
    """The scores of policy file ``source`` over ``episodes`` episodes no mark has scored
    (Ant: :func:`fresh_seeds`; VSR: its deterministic validation terrains, as held out),
    of at most ``max_steps`` steps (None: the task's own)."""
    import wnchl
    from wnchl.evaluate import evaluate_policy

    policy = wnchl.load_policy(source)
    if policy.task is None:
        raise WnchlError(f"{source}: the policy names no task to score it on")
    kwargs = dict(policy.meta.get("task_kwargs") or {})
    task, seeds = heldout_task(policy.task, kwargs, HeldOut(episodes))
    if not policy.task.startswith("vsr"):
        seeds = fresh_seeds(episodes)
    return evaluate_policy(policy, task, seeds, workers=min(workers, episodes), max_steps=max_steps)


def best_fresh(
    run_dir: Path, test: HeldOut, *, workers: int = 1, compute: bool = False
) -> dict[str, Any] | None:
    """The run's best-tested solution on fresh episodes, as many and as long as ``test``'s:
    from ``RUN/best_tested_fresh.json`` when it is of that solution's mark and that test,
    else scored now and cached (``compute``) or None."""
    run_dir = Path(run_dir)
    source = run_dir / BEST_TESTED
    if not source.exists():
        return None
    from wnchl.policyfile import read_policy_file

    mark = read_policy_file(source)[0].get("meta", {}).get("mark")
    cache = run_dir / BEST_FRESH
    if cache.exists():
        try:
            rec = json.loads(cache.read_text())
        except ValueError:
            rec = None  # damaged: scored again
        if isinstance(rec, dict) and (
            (rec.get("mark"), rec.get("episodes"), rec.get("max_steps"))
            == (mark, test.episodes, test.max_steps)
        ):
            return rec
    if not compute or not isinstance(mark, int):
        return None
    s = fresh_score(source, test.episodes, workers, test.max_steps)
    rec = {
        "mark": mark,
        "episodes": test.episodes,
        "max_steps": test.max_steps,
        "scores": [float(v) for v in s],
        "mean": float(s.mean()),
        "std": float(s.std()),
    }
    atomic_write(cache, (json.dumps(rec) + "\n").encode())
    return rec


def mark_policy_path(run_dir: Path, mark: int) -> Path:
    """Where a kept mark's solution lives."""
    return Path(run_dir) / MARKS_DIR / f"{int(mark)}.policy"


def solution_at(run_dir: Path, mark: int) -> Path | None:
    """The file of the solution scored at ``mark``: the kept one, else the recommended or
    best-tested file when that mark was theirs (runs scored before marks were kept);
    None when no file holds it. A file whose test mean is not the mark's is refused."""
    from wnchl.policyfile import read_policy_file

    run_dir = Path(run_dir)
    rec = read_scores(run_dir).get(int(mark))
    if rec is None:
        return None
    for path in (mark_policy_path(run_dir, mark), run_dir / RECOMMENDED, run_dir / BEST_TESTED):
        if not path.exists():
            continue
        meta = read_policy_file(path)[0].get("meta", {})
        if meta.get("mark") != int(mark):
            continue
        if meta.get("test_mean") != rec["mean"]:
            raise WnchlError(
                f"{path}: its test mean {meta.get('test_mean')} is not the score recorded "
                f"at {mark} evaluations ({rec['mean']}): the file is not that mark's solution"
            )
        return path
    return None


def _keep_saved(run_dir: Path, keep: Sequence[int]) -> None:
    """Copy a kept mark's solution out of the recommended / best-tested file before the
    run moves on and replaces them (runs scored before marks were kept)."""
    for mark in keep:
        dest = mark_policy_path(run_dir, mark)
        if not dest.exists():
            src = solution_at(run_dir, mark)
            if src is not None:
                atomic_write(dest, src.read_bytes())


def recommended_genome(cfg: TrainConfig, ck: Any) -> tuple[np.ndarray | None, str]:
    """(the strategy's recommended solution in checkpoint ``ck``, what it is)."""
    from wnchl.es import make_strategy

    strategy = make_strategy(cfg.es, dim=ck.state.dim, **cfg.strategy_params())
    return solution(strategy, ck.state, ck.book)


def _same_settings(saved: dict[str, Any], wanted: dict[str, Any]) -> bool:
    skip = set(EXECUTION_KEYS) | set(LIMIT_KEYS)
    return all(saved.get(k) == v for k, v in wanted.items() if k not in skip)


def advance(
    run_dir: Path,
    values: dict[str, Any],
    marks: Sequence[int],
    *,
    test: HeldOut,
    workers: int = 1,
    backend: str = "process",
    address: str | None = None,
    say: Callable[[str], None] = print,
    label: str = "",
    callback: Callable[[dict[str, Any]], None] | None = None,
    keep: Sequence[int] = (),
) -> dict[int, dict[str, Any]]:
    """Train ``values`` (a `wnchl train` config without limits) in ``run_dir`` through
    every mark (evaluations, increasing) and score it at each; returns the records.
    ``callback`` gets each generation's log record (as `wnchl.train.train`'s does); the
    solutions of the marks in ``keep`` are kept in ``RUN/marks/``."""

    run_dir = Path(run_dir)
    execution = dict(workers=workers, backend=backend, address=address, out=str(run_dir))
    scores = read_scores(run_dir)
    _check_run_dir(run_dir, values)
    _keep_saved(run_dir, keep)
    first = first_generation_cost(
        make_config({**values, **execution, "max_evals": None, "gens": None}, source=str(run_dir))
    )
    if any(m < first for m in marks):  # an --arms override with a large population
        say(f"{label}: marks below one generation ({first} evaluations) are skipped")
        marks = [m for m in marks if m >= first]
    for mark in marks:
        if mark in scores:
            continue
        cfg = make_config(
            {**values, **execution, "max_evals": int(mark), "gens": None},
            source=f"study run {run_dir}",
        )
        if (run_dir / CHECKPOINT).exists():
            overrides = {k: v for k, v in execution.items() if k != "out"}
            res = resume(
                run_dir,
                overrides={**overrides, "max_evals": int(mark)},
                progress="off",
                callback=callback,
            )
        else:
            res = train(cfg, progress="off", callback=callback)
        if res.interrupted:  # Ctrl-C: the checkpoint is written; stop the whole stage
            raise KeyboardInterrupt
        ck = read_checkpoint(run_dir)
        genome, kind = recommended_genome(cfg, ck)
        if genome is None:
            raise WnchlError(f"{run_dir}: no solution to score at {mark} evaluations")
        rec, tested = score_mark(
            cfg,
            genome,
            kind,
            mark=int(mark),
            generation=int(ck.state.generation),
            book=ck.book,
            test=test,
            workers=workers,
        )
        tested.save(run_dir / RECOMMENDED)
        if int(mark) in keep:
            tested.save(mark_policy_path(run_dir, mark))
        record_mark(run_dir, scores, rec, tested)
        say(
            f"{label}{rec['evaluations']}/{marks[-1]} evaluations (gen {rec['generation']}, "
            f"{rec['wall_time']:.0f} s{_eta(rec, marks[-1])}): "
            f"test {rec['mean']:.1f} ± {rec['std']:.1f} ({kind})"
        )
    return scores


def _eta(rec: dict[str, Any], budget: int) -> str:
    """The ", ~N min left" of a progress line: the run's own pace so far (training wall
    time per evaluation)."""
    left = budget - rec["evaluations"]
    if left <= 0 or rec["evaluations"] <= 0:
        return ""
    minutes = left * rec["wall_time"] / rec["evaluations"] / 60.0
    return f", ~{minutes:.0f} min left"


def _check_run_dir(run_dir: Path, values: dict[str, Any]) -> None:
    """Refuse a run directory that holds a run with other settings (a run stopped before
    its first checkpoint is started again by `wnchl train`, see :mod:`wnchl.rundir`)."""
    if (run_dir / CONFIG_JSON).exists() and (run_dir / CHECKPOINT).exists():
        saved = json.loads((run_dir / CONFIG_JSON).read_text())
        if not _same_settings(saved, values):
            diff = sorted(k for k, v in values.items() if saved.get(k) != v)
            raise WnchlError(
                f"{run_dir} holds a run with other settings ({', '.join(diff)}); "
                "choose another --out or delete it"
            )
