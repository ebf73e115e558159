"""Why an Ant policy's weak held-out episodes are weak: falls, stalls or turns.

For each of the study's held-out episodes (the same seeds as the marks), the policy is
run once and the episode described: its progress score, steps, how it ended (a fall,
the early stop, or the 1000-step limit), the distance walked along x, the heading
(the observation's sin of the angle from the torso's yaw to the target) at the end, and
the controller's state at step 100 (the largest |w| of its layers, the share of hidden
units saturated at |a| > 0.99). Usage (docs/results.md, "Why some episodes score low"):

    python tools/ant_episode_causes.py POLICY [--episodes 20] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import wnchl
from wnchl.heldout import heldout_seeds


def describe(policy: wnchl.Policy, seed: int, probe: int = 100) -> dict:
    task = wnchl.make_task(policy.task or "ant-medium")
    env = task.make_env(0)
    fitness = task.make_fitness()
    ctrl = policy.controller()
    ctrl.reset()
    obs, info = env.reset(seed=seed)
    fitness.start(info)
    state: dict = {}
    steps, terminated, early = 0, False, False
    for steps in range(1, task.max_steps + 1):
        obs, reward, terminated, truncated, info = env.step(ctrl.step(obs))
        early = fitness.update(reward, info)
        if steps == probe and hasattr(ctrl, "weights"):
            state["max_abs_w"] = float(max(np.abs(w).max() for w in ctrl.weights))
            hidden = ctrl.activations[1:-1]
            state["saturated"] = float(np.mean(np.concatenate([np.abs(a) > 0.99 for a in hidden])))
        if terminated or truncated or early:
            break
    env.close()
    end = "fall" if terminated else ("early stop" if early else "limit")
    return {
        "seed": seed,
        "score": float(fitness.value),
        "steps": steps,
        "end": end,
        "x": float(info["x"]),
        "heading_sin": float(obs[1]),
        **state,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("policy", type=Path)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if not args.policy.is_file():
        print(f"ant_episode_causes: {args.policy}: no such policy file", file=sys.stderr)
        return 2
    pol = wnchl.load_policy(args.policy)
    if not (pol.task or "").startswith("ant"):
        print(f"ant_episode_causes: {args.policy} is not an Ant policy", file=sys.stderr)
        return 2
    rows = [describe(pol, s) for s in heldout_seeds(args.episodes)]
    cols = "episode | score | steps | end | x (m) | heading sin at end"
    cols += " | max abs w @100 | saturated @100"
    print(f"| {cols} |")
    print("|---:|---:|---:|---|---:|---:|---:|---:|")
    for k, r in enumerate(rows):
        print(
            f"| {k} | {r['score']:.0f} | {r['steps']} | {r['end']} | {r['x']:.1f} "
            f"| {r['heading_sin']:+.2f} | {r.get('max_abs_w', float('nan')):.0f} "
            f"| {r.get('saturated', float('nan')):.2f} |"
        )
    ends = {e: sum(r["end"] == e for r in rows) for e in ("fall", "early stop", "limit")}
    print(f"ends: {ends}; mean score {np.mean([r['score'] for r in rows]):.1f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
