"""Picking among solutions on validation episodes (``wnchl pick``, ``train --portfolio``).

Every candidate plays the same episodes, seeds of :data:`wnchl.seeding.STREAM_VALIDATION`
(:func:`wnchl.heldout.validation_seeds`), which no training, ``wnchl eval`` rollout or
held-out test uses: the held-out score of the pick stays unbiased. The highest mean
wins; a tie goes to the candidate named first.
"""

from __future__ import annotations

from typing import Any

from wnchl.errors import WnchlError


def describe_task(task: str, kwargs: dict[str, Any]) -> str:
    return task + "".join(f" {k}={v!r}" for k, v in kwargs.items())


def check_same_task(items: list[tuple[str, Any]]) -> tuple[str, dict[str, Any]]:
    """The one task (and options) that the (label, policy) pairs share, or a one-line error."""
    from wnchl.tasks.base import policy_task_kwargs

    first_label, first = items[0]
    name, kwargs = first.task, policy_task_kwargs(first, first.task, {})
    for label, pol in items[1:]:
        kw = policy_task_kwargs(pol, pol.task, {})
        if pol.task != name or kw != kwargs:
            raise WnchlError(
                f"{label} is for {describe_task(pol.task, kw)}, {first_label} for "
                f"{describe_task(name, kwargs)}: a pick compares policies on one task"
            )
    return name, kwargs


def validation_pick(
    items: list[tuple[str, Any]],
    *,
    episodes: int,
    seed: int,
    workers: int = 1,
    max_steps: int | None = None,
    progress: str = "auto",
) -> dict[str, Any]:
    """Score every (label, policy) on the same ``episodes`` validation episodes of ``seed``
    (``max_steps``: their length limit; None = the task's own).

    Returns ``{"task", "seed", "seeds", "evaluations", "policies": [{"policy", "scores",
    "mean", "std"}, ...], "picked": label, "picked_index": i}``; ``evaluations`` counts the
    episodes the pick spent.
    """
    from wnchl.evaluate import evaluate_policy
    from wnchl.heldout import validation_seeds
    from wnchl.progress import Progress
    from wnchl.tasks.base import task_for_policy

    if len(items) < 2:
        raise WnchlError("a pick needs two or more policies to choose from")
    task_name, _ = check_same_task(items)
    seeds = validation_seeds(episodes, seed)
    rows = []
    with Progress(
        len(seeds) * len(items), desc=f"pick {task_name}", unit="ep", mode=progress
    ) as bar:
        for label, pol in items:
            task = task_for_policy(pol, task_name, {})
            s = evaluate_policy(
                pol, task, seeds, workers=workers, max_steps=max_steps, progress=bar
            )
            rows.append(
                {
                    "policy": label,
                    "scores": s.tolist(),
                    "mean": float(s.mean()),
                    "std": float(s.std()),
                }
            )
    best = max(range(len(rows)), key=lambda i: (rows[i]["mean"], -i))
    return {
        "task": task_name,
        "seed": seed,
        "seeds": seeds,
        "evaluations": len(seeds) * len(rows),
        "policies": rows,
        "picked": rows[best]["policy"],
        "picked_index": best,
    }


def pick_table(result: dict[str, Any]) -> list[str]:
    """The pick as lines: every candidate's mean ± std, the picked one marked."""
    rows = result["policies"]
    width = max(len(r["policy"]) for r in rows)
    lines = [
        f"{r['policy']:<{width}}  {r['mean']:10.4g} ± {r['std']:.3g}"
        + ("  <- picked" if i == result["picked_index"] else "")
        for i, r in enumerate(rows)
    ]
    lines.append(
        f"{result['task']}: {len(result['seeds'])} validation episodes a policy "
        f"(seed {result['seed']}), {result['evaluations']} in all"
    )
    return lines
