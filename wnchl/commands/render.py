"""``wnchl render``: a GIF of a policy at work, drawn headless.

The task (from ``--task`` or the policy file's own ``task`` field) picks the
renderer: ``ant*`` tasks use pybullet's software renderer
(:func:`wnchl.tasks.ant.render_policy`), ``vsr*`` tasks the VSR drawing code
(:func:`wnchl.tasks.vsr.render.render_policy`). Both are imported only when used.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from wnchl.commands.flags import add_progress
from wnchl.errors import WnchlError
from wnchl.limits import MAX_RENDER_SECONDS, check_seed
from wnchl.outputs import check_output_file

# Task-name prefix -> module exposing render_policy(policy, task, out, *, seconds, seed).
RENDERERS = {
    "ant": "wnchl.tasks.ant",
    "vsr": "wnchl.tasks.vsr.render",
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render",
        help="draw a policy's episode to a GIF (headless)",
        description="Run POLICY on its task and write an animated GIF, without a display.",
    )
    p.add_argument("policy", help="policy file, run directory or zoo:NAME")
    p.add_argument(
        "--out",
        required=True,
        help="output GIF, e.g. ant.gif (VSR tasks: also .png for the last frame)",
    )
    p.add_argument("--task", help="task name (default: the task recorded in the policy file)")
    p.add_argument(
        "--seconds", type=float, default=5.0, help="simulated seconds to draw (default 5)"
    )
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    add_progress(p)
    p.set_defaults(func=run)


def renderer_for(task_name: str) -> str:
    """The module that draws ``task_name``; WnchlError when no renderer exists."""
    for prefix, module in RENDERERS.items():
        if task_name.startswith(prefix):
            return module
    known = ", ".join(f"{p}*" for p in RENDERERS)
    raise WnchlError(f"render: no renderer for task {task_name!r} (renderable: {known})")


def run(args: argparse.Namespace) -> int:
    import wnchl

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".png"):
        raise WnchlError(f"render: --out must be a .gif (or, for VSR, .png) file, got {args.out!r}")
    check_output_file(out, "--out")
    if not 0 < args.seconds <= MAX_RENDER_SECONDS:  # false for nan too
        raise WnchlError(
            f"render: --seconds must be in (0, {MAX_RENDER_SECONDS:g}], got {args.seconds}"
        )
    check_seed(args.seed, "--seed")
    from wnchl.commands.eval import load_agent
    from wnchl.tasks.base import task_for_policy

    policy, task_name = load_agent(args.policy, args.task)  # a file, a run dir or a baseline
    module = importlib.import_module(renderer_for(task_name))
    if out.suffix.lower() == ".png" and not task_name.startswith("vsr"):
        raise WnchlError(f"render: {task_name} renders to .gif only, got {args.out!r}")
    task = (
        task_for_policy(policy, task_name)
        if hasattr(policy, "sizes")
        else wnchl.make_task(task_name)
    )
    from wnchl.progress import Progress, Ticking

    ctrl = policy.controller() if hasattr(policy, "controller") else policy
    steps = max(1, round(args.seconds / task.dt))
    with Progress(steps, desc=f"render {task_name}", unit="step", mode=args.progress) as bar:
        frames = module.render_policy(
            Ticking(ctrl, bar), task, out, seconds=args.seconds, seed=args.seed
        )
    print(f"wrote {out} ({frames} frames)" if isinstance(frames, int) else f"wrote {out}")
    return 0
