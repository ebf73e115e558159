"""VSR episode time of several source trees, side by side (one figure that load can't fake).

    git archive main | tar -x -C /tmp/vsr_a        # any versions to compare
    python tools/vsr_speed_ab.py /tmp/vsr_a . --rounds 3

Runs one 3600-step vsr-biped-high episode with NcHL (the ``bench vsr`` episode) in a
fresh process per tree, the trees alternating, ``--rounds`` times; each process warms
up, then times ``--episodes`` episodes and reports its minimum wall and CPU time.
Prints the median of those minima per tree and each tree's ratio to the first, and the
fitness bits (the same bits mean the same simulation).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

_CHILD = """
import json, time, numpy as np, wnchl
from wnchl.tasks import make_task, rollout
task = make_task("vsr-biped-high", terrain="hilly-3-30-0")
rules = np.random.default_rng(0).normal(0.0, 0.3, (sum(task.sizes), 5))
pol = wnchl.make_policy("nchl", task.sizes, rules, eta=0.1)
env = task.make_env(0)
rollout(pol, task, seed=0, env=env, max_steps=200)
wall, cpu = [], []
for _ in range({episodes}):
    t0, c0 = time.perf_counter(), time.process_time()
    f = rollout(pol, task, seed=0, env=env)
    wall.append(time.perf_counter() - t0)
    cpu.append(time.process_time() - c0)
print(json.dumps({{"wall": min(wall), "cpu": min(cpu), "fitness": f.hex()}}))
"""


def _run(tree: Path, episodes: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run(
        [sys.executable, "-c", _CHILD.format(episodes=episodes)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("trees", nargs="+", type=Path, help="source trees (the first is the base)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=2, help="timed episodes per process")
    args = ap.parse_args(argv)
    trees = [t.resolve() for t in args.trees]
    res: dict[Path, list[dict]] = {t: [] for t in trees}
    for r in range(args.rounds):
        for t in trees:
            res[t].append(_run(t, args.episodes))
            print(f"round {r + 1}: {t}: {res[t][-1]}", flush=True)
    base = {k: statistics.median(x[k] for x in res[trees[0]]) for k in ("wall", "cpu")}
    print(f"\n{'tree':<40} {'wall s':>7} {'cpu s':>7} {'cpu / first':>11}  fitness")
    for t in trees:
        wall = statistics.median(x["wall"] for x in res[t])
        cpu = statistics.median(x["cpu"] for x in res[t])
        fits = sorted({x["fitness"] for x in res[t]})
        print(f"{str(t):<40} {wall:7.3f} {cpu:7.3f} {cpu / base['cpu']:11.2f}  {', '.join(fits)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
