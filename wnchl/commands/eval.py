"""``wnchl eval``: score a policy (or a baseline) over many episodes.

POLICY is a policy file, a run directory (its ``best.policy``), a shipped policy
``zoo:NAME`` (``wnchl zoo`` lists them), or a baseline spec such as
``phasesin:f=1,phi=0.5`` (VSR). The paper reports the mean over 100
rollouts; ``--model wnchl --mw M`` converts an NcHL policy to WNcHL first (RQ2).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from wnchl.commands.flags import (
    add_activation_dtype,
    add_arithmetic,
    add_json,
    add_model_conversion,
    add_progress,
    add_task_arg,
    emit_json,
    parse_task_args,
)
from wnchl.errors import WnchlError
from wnchl.limits import MAX_EPISODES, check_mw, check_seed, check_workers, integer
from wnchl.outputs import check_output_file


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval",
        help="score a policy over many episodes",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "policy", metavar="POLICY", help="policy file, run dir, zoo:NAME or baseline spec"
    )
    p.add_argument("--task", help="task preset (default: the task the policy was trained on)")
    p.add_argument("--episodes", type=int, default=100, help="rollouts (default 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of the episode seeds (default 0)")
    add_model_conversion(p)
    p.add_argument("--max-steps", type=int, help="episode length limit (the task's own)")
    add_task_arg(p, "task option over the policy's own (e.g. episode_steps=3600)")
    add_arithmetic(
        p, "controller arithmetic (default: the one the policy was trained with, else float)"
    )
    add_activation_dtype(p, "stored activations (default: the policy's; float, or int8 with fixed)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (1)")
    add_json(p, "the scores")
    add_progress(p)
    p.set_defaults(func=run)


def load_agent(spec: str, task_name: str | None) -> tuple[Any, str]:
    """(policy or baseline, task name) from a POLICY argument."""
    import wnchl
    from wnchl.zoo import policy_file, resolve

    spec = resolve(spec)  # zoo:NAME -> its file
    path = policy_file(spec)  # a run directory -> its best.policy
    if path.exists():
        pol = wnchl.load_policy(path)
        name = task_name or pol.task
        if not name:
            raise WnchlError(f"{path} does not record its task; pass --task")
        return pol, name
    if ":" in spec:
        if not task_name:
            raise WnchlError(f"baseline {spec!r} needs --task")
        try:
            from wnchl.tasks.vsr.phasesin import make_baseline
        except ModuleNotFoundError as exc:
            raise WnchlError(f"baselines are not available ({exc.name} missing)") from None
        from wnchl.tasks.base import make_task

        return make_baseline(spec, make_task(task_name)), task_name
    raise WnchlError(f"{spec}: no such policy file or run directory")


def run(args: argparse.Namespace) -> int:
    from wnchl.evaluate import eval_seeds, evaluate_policy
    from wnchl.tasks.base import make_task, policy_task_kwargs, task_for_policy

    integer("--episodes", args.episodes, lo=1, hi=MAX_EPISODES)
    check_workers(args.workers, "--workers")
    check_seed(args.seed, "--seed")
    if args.max_steps is not None and args.max_steps < 1:
        raise WnchlError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.model == "wnchl" and args.mw is None:
        raise WnchlError("--model wnchl needs --mw M (the window length)")
    if args.model not in (None, "wnchl") and args.mw is not None:
        raise WnchlError(f"--mw goes with --model wnchl, not {args.model}")
    if args.model == "wnchl":
        check_mw(args.mw, "--mw")
    out = args.json if args.json in (None, "-") else check_output_file(args.json, "--json")
    agent, task_name = load_agent(args.policy, args.task)
    if args.model is not None:
        if not hasattr(agent, "with_model"):
            raise WnchlError("--model converts a policy file, not a baseline")
        agent = agent.with_model(args.model, mw=args.mw)
    elif args.mw is not None:
        raise WnchlError("--mw goes with --model wnchl")
    arith = adt = None
    if hasattr(agent, "with_model"):
        from wnchl.policy import Deployment, arithmetic_of

        arith, adt = arithmetic_of(agent, args.arithmetic, args.activation_dtype)
        agent = Deployment(agent, arith, adt)
    elif args.arithmetic is not None or args.activation_dtype is not None:
        raise WnchlError("--arithmetic / --activation-dtype apply to a policy, not a baseline")
    overrides = parse_task_args(args.task_kwargs)
    if hasattr(agent, "sizes"):
        kwargs = policy_task_kwargs(agent, task_name, overrides)
        task = task_for_policy(agent, task_name, overrides)
    else:
        kwargs = overrides
        task = make_task(task_name, **kwargs)
    seeds = eval_seeds(args.seed, args.episodes)
    from wnchl.progress import Progress

    with Progress(len(seeds), desc=f"eval {task_name}", unit="ep", mode=args.progress) as bar:
        scores = evaluate_policy(
            agent, task, seeds, workers=args.workers, max_steps=args.max_steps, progress=bar
        )
    label = getattr(agent, "model", args.policy)
    if getattr(agent, "mw", None):
        label += f" (mw={agent.mw})"
    if arith == "fixed" or adt not in (None, "float"):
        label += f" [{arith}, activations {adt}]"
    if kwargs:  # e.g. a policy trained on short episodes is scored on short episodes
        trained = getattr(getattr(agent, "policy", agent), "meta", None) or {}
        trained = trained.get("task_kwargs") or {}
        shown = ", ".join(
            f"{k}={v!r}" + (" (as trained)" if k not in overrides and k in trained else "")
            for k, v in kwargs.items()
        )
        print(f"task options: {shown}", file=sys.stderr if out == "-" else sys.stdout)
    if out != "-":
        print(
            f"{task_name} {label}: mean {scores.mean():.6g} ± {scores.std():.3g} over "
            f"{len(scores)} episodes (median {np.median(scores):.6g}, min {scores.min():.6g}, "
            f"max {scores.max():.6g})"
        )
    if out is not None:
        emit_json(
            out,
            {
                "policy": args.policy,
                "task": task_name,
                "task_kwargs": kwargs,
                "model": getattr(agent, "model", None),
                "mw": getattr(agent, "mw", None),
                "arithmetic": arith,
                "activation_dtype": adt,
                "seed": args.seed,
                "seeds": seeds,
                "scores": scores.tolist(),
                "mean": float(scores.mean()),
                "std": float(scores.std()),
                "median": float(np.median(scores)),
            },
        )
    return 0
