"""Fitness retention of integer fixed-point controllers (issue 13, item 2).

For one task and a small budget: train a float WNcHL policy and a fixed-point one
(``wnchl train --arithmetic fixed``: the integer controller is evolved directly), then
score on the same fresh episodes:

- float-trained, float arithmetic (the reference);
- float-trained, converted to fixed point (what an int8 export of it does);
- fixed-trained, fixed point (what was evolved is what runs on the chip).

Prints the retention (fixed score / float score) and writes a JSON file.

    python tools/fixed_retention.py --task ant-medium --pop 20 --gens 25 --max-steps 300 \\
        --episodes 20 --workers 2 --out runs/retention-ant
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import wnchl
from wnchl.evaluate import eval_seeds, evaluate_policy
from wnchl.policy import Deployment
from wnchl.train import make_config, train


def _train(args: argparse.Namespace, arithmetic: str) -> Path:
    out = Path(args.out) / arithmetic
    if (out / "best.policy").exists():  # resumable: a finished arm is not retrained
        return out / "best.policy"
    cfg = make_config(
        dict(
            task=args.task,
            model="wnchl",
            mw=args.mw,
            es=args.es,
            pop=args.pop,
            gens=args.gens,
            max_steps=args.max_steps,
            seed=args.seed,
            workers=args.workers,
            arithmetic=arithmetic,
            activation_dtype=args.activation_dtype if arithmetic == "fixed" else None,
            out=str(out),
        )
    )
    train(cfg, progress="off")
    return out / "best.policy"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="ant-medium")
    ap.add_argument("--mw", type=int, default=2)
    ap.add_argument("--es", default="es1")
    ap.add_argument("--pop", type=int, default=20)
    ap.add_argument("--gens", type=int, default=25)
    ap.add_argument("--max-steps", type=int, default=300)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--activation-dtype", default="int8")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    t0 = time.time()
    p_float = wnchl.load_policy(_train(args, "float"))
    p_fixed = wnchl.load_policy(_train(args, "fixed"))
    t_train = time.time() - t0
    task = wnchl.make_task(args.task)
    seeds = eval_seeds(1000 + args.seed, args.episodes)  # not the training episodes
    arms = {
        "float-trained, float": Deployment(p_float, "float"),
        f"float-trained, fixed {args.activation_dtype}": Deployment(
            p_float, "fixed", args.activation_dtype
        ),
        f"fixed-trained, fixed {args.activation_dtype}": Deployment(
            p_fixed, "fixed", args.activation_dtype
        ),
    }
    scores = {}
    for name, agent in arms.items():
        scores[name] = evaluate_policy(
            agent, task, seeds, workers=args.workers, max_steps=args.max_steps
        )
    ref = float(np.mean(scores["float-trained, float"]))
    report = {
        "task": args.task,
        "budget": dict(
            es=args.es, pop=args.pop, gens=args.gens, max_steps=args.max_steps, mw=args.mw
        ),
        "episodes": args.episodes,
        "train_seconds": round(t_train, 1),
        "arms": {
            k: dict(mean=float(np.mean(v)), std=float(np.std(v)), scores=v.tolist())
            for k, v in scores.items()
        },
        "retention": {k: float(np.mean(v)) / ref for k, v in scores.items() if ref != 0},
    }
    out = Path(args.out) / "retention.json"
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"{args.task}, budget {report['budget']}, {args.episodes} eval episodes:")
    for k, v in scores.items():
        ret = f"{100 * np.mean(v) / ref:6.1f} %" if ref != 0 else "   n/a"
        print(f"  {k:32} mean {np.mean(v):9.4g} ± {np.std(v):8.3g}   retention {ret}")
    print(f"wrote {out} (training {t_train:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
