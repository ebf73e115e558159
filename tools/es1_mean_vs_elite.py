"""ES1's two candidate solutions side by side: the elite and the mean of the n best.

For each ES1 run directory given, both solutions of its checkpoint (the state at the
run's last generation) are scored on the learning study's 20 held-out episodes and on
20 fresh ones (the seeds `wnchl zoo add` uses), each episode as long as the task's. The
search is the same whichever one a run recommends (`wnchl train --recommend`), so
this compares the two choices on the same runs. Prints a Markdown table; ``--json FILE``
keeps the scores. Usage (docs/results.md, "ES1's mean"):

    python tools/es1_mean_vs_elite.py experiments/learning/runs/ant-medium/nchl/es1*/seed* \
        [--episodes 20] [--workers 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import wnchl
from wnchl.checkpoint import read_checkpoint
from wnchl.errors import WnchlError
from wnchl.evaluate import evaluate_policy
from wnchl.heldout import HeldOut, fresh_seeds, heldout_task
from wnchl.train import CONFIG_JSON, make_config


def score_run(run: Path, episodes: int, workers: int) -> dict:
    cfg = make_config({**json.loads((run / CONFIG_JSON).read_text()), "out": str(run)})
    if cfg.es != "es1":
        raise WnchlError(f"{run}: an {cfg.es} run; ES1 runs only")
    ck = read_checkpoint(run)
    task, held = heldout_task(cfg.task, dict(cfg.task_kwargs), HeldOut(episodes))
    fresh = held if cfg.task.startswith("vsr") else fresh_seeds(episodes)
    kw = cfg.eval_spec().policy_kwargs(task)
    out: dict = {"run": str(run), "evaluations": int(ck.book["evaluations"])}
    for name in ("elite", "mean"):
        policy = wnchl.policy_from_genome(getattr(ck.state, name), **kw)
        for where, seeds in (("held-out", held), ("fresh", fresh)):
            s = evaluate_policy(policy, task, seeds, workers=min(workers, episodes))
            out[f"{name} {where}"] = [float(v) for v in s]
    return out


def _ms(v: list[float]) -> str:
    return f"{np.mean(v):.0f} ± {np.std(v):.0f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="ES1 run directories")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--json", type=Path, help="write the scores here")
    args = p.parse_args(argv)
    rows = []
    print("| run | evaluations | elite, held-out | mean, held-out | elite, fresh | mean, fresh |")
    print("|---|---:|---:|---:|---:|---:|")
    for run in args.runs:
        try:
            r = score_run(run, args.episodes, args.workers)
        except WnchlError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        rows.append(r)
        keys = ("elite held-out", "mean held-out", "elite fresh", "mean fresh")
        cells = [_ms(r[k]) for k in keys]
        print(f"| {run} | {r['evaluations']} | " + " | ".join(cells) + " |", flush=True)
    for where in ("held-out", "fresh"):
        e = np.array([np.mean(r[f"elite {where}"]) for r in rows])
        m = np.array([np.mean(r[f"mean {where}"]) for r in rows])
        print(
            f"{where}: elite {e.mean():.0f} ± {e.std():.0f}, mean {m.mean():.0f} ± {m.std():.0f} "
            f"over {len(rows)} runs; the mean scores higher in {int((m > e).sum())}"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
