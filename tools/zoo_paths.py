"""Top view of where the Ant zoo policies walk: torso paths on fresh episodes.

    python tools/zoo_paths.py --episodes 5 --out docs/figures/zoo_ant_paths.png

Runs every Ant entry of the zoo, and a random NcHL policy (rules drawn as ES1 draws its
first population) for comparison, on ``--episodes`` episodes that no test mark has seen
(``marks.fresh_seeds``), each for the full 1000 steps: the paper's early stop is off,
so a policy that stops making progress is seen standing or drifting. The target is
1 km down +x. Prints each policy's mean distance along x and its mean fitness (with the
early stop, as trained and tested).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def _paths(policy, task, seeds: list[int]) -> tuple[list[np.ndarray], list[float]]:  # noqa: ANN001
    """Per episode: the torso's x, y at every step of the whole 1000 steps, and the
    fitness as trained and tested (the task's fitness, which stops at its early stop;
    the walk goes on past it), from one run."""
    paths, fits = [], []
    for seed in seeds:
        env = task.make_env(seed)
        try:
            ctrl = policy.controller()
            ctrl.reset()
            obs, info = env.reset(seed=seed)
            fitness = task.make_fitness()
            fitness.start(info)
            scoring = True
            xy = [(info["x"], info["y"])] if "x" in info else []
            for _ in range(task.max_steps):
                obs, reward, terminated, truncated, info = env.step(ctrl.step(obs))
                xy.append((info["x"], info["y"]))
                if scoring:
                    scoring = not fitness.update(reward, info)
                if terminated or truncated:
                    break
        finally:
            env.close()
        paths.append(np.array(xy))
        fits.append(float(fitness.value))
    return paths, fits


def main(argv: list[str]) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import wnchl
    from wnchl import zoo
    from wnchl.experiments.marks import fresh_seeds
    from wnchl.tasks import make_task

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--task", default="ant-medium", help="the zoo entries of this task")
    ap.add_argument("--out", type=Path, default=Path("zoo_ant_paths.png"))
    args = ap.parse_args(argv)
    entries = [e for e in zoo.entries() if e["task"] == args.task]
    if not entries:
        print(f"zoo_paths: the zoo has no {args.task} entry", file=sys.stderr)
        return 1
    task = make_task(args.task)
    seeds = fresh_seeds(args.episodes)
    rng = np.random.default_rng(0)
    rules = rng.normal(0.0, 1.0, (sum(task.sizes), 5))
    runs = [(f"zoo:{e['name']}", wnchl.load_policy(zoo.path_of(e["name"]))) for e in entries]
    runs.append(("random NcHL", wnchl.make_policy("nchl", task.sizes, rules)))

    fig, ax = plt.subplots(figsize=(8, 4.2))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for (label, pol), color in zip(runs, colors, strict=False):
        paths, fit = _paths(pol, task, seeds)
        dx = np.mean([p[-1, 0] - p[0, 0] for p in paths])
        print(f"{label:24s} x walked {dx:6.2f} m (mean), fitness {np.mean(fit):7.1f}")
        for k, p in enumerate(paths):
            name = f"{label}: {dx:.1f} m" if k == 0 else None
            ax.plot(p[:, 0], p[:, 1], color=color, lw=1.2, label=name)
            ax.plot(p[-1, 0], p[-1, 1], "o", color=color, ms=3)
    ax.set_xlabel("x (m): the target is 1 km this way")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{args.task}: torso paths over 1000 steps (16.5 s), {len(seeds)} fresh episodes")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
