"""A single controller's step time in several source trees, side by side.

    git worktree add /tmp/before 556780d          # any versions to compare
    python tools/controller_step_ab.py /tmp/before . --rounds 5
    python tools/controller_step_ab.py /tmp/before . --model wnchl --mw 97 --batch 8

Each round runs every tree in a fresh process (the trees alternating, so a load that
comes and goes hits them alike); a process builds the controller from the same random
rules, warms it up on 50 observations, then times 15 passes over 200 observations and
reports the median µs per step (``--batch P``: a batch_controller of P policies, µs per
controller). Prints each tree's median over the rounds and its ratio to the first tree.
One BLAS thread, as training workers run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

_CHILD = """
import json, sys, time, statistics
sys.path.insert(0, sys.argv[1])
import numpy as np
from threadpoolctl import threadpool_limits
threadpool_limits(1)
import wnchl
sizes = tuple(int(x) for x in sys.argv[2].split("-"))
model, mw, batch = sys.argv[3], (int(sys.argv[4]) or None), int(sys.argv[5])
rng = np.random.default_rng(0)
from wnchl.nets import Net
shape = Net(sizes).table_shape(model)
policies = [
    wnchl.make_policy(model, sizes, rng.uniform(-0.1, 0.1, shape), mw=mw)
    for _ in range(max(batch, 1))
]
if batch:
    ctrl = wnchl.batch_controller(policies)
    obs = rng.uniform(-1, 1, (200, batch, sizes[0]))
else:
    ctrl = policies[0].controller()
    obs = rng.uniform(-1, 1, (200, sizes[0]))
for o in obs[:50]:
    ctrl.step(o)
times = []
for _ in range(15):
    t = time.perf_counter()
    for o in obs:
        ctrl.step(o)
    times.append((time.perf_counter() - t) / len(obs) / max(batch, 1) * 1e6)
print(json.dumps({"us": statistics.median(times), "file": wnchl.__file__}))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trees", nargs="+", help="source trees (each holds wnchl/)")
    ap.add_argument("--sizes", default="28-256-128-8")
    ap.add_argument("--model", default="nchl", choices=("hl", "nchl", "wnchl"))
    ap.add_argument("--mw", type=int, default=0, help="WNcHL window (model wnchl)")
    ap.add_argument("--batch", type=int, default=0, help="P > 0: a batch of P controllers")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    if args.batch < 0:
        ap.error("--batch must be >= 0")
    if (args.model == "wnchl") != (args.mw > 0):
        ap.error("--mw M goes with --model wnchl (and wnchl needs it)")
    trees = [str(Path(t).resolve()) for t in args.trees]
    for t in trees:
        if not (Path(t) / "wnchl" / "__init__.py").exists():
            print(f"controller_step_ab: {t} holds no wnchl/", file=sys.stderr)
            return 2
    got: dict[str, list[float]] = {t: [] for t in trees}
    for _ in range(args.rounds):
        for t in trees:
            cmd = [sys.executable, "-c", _CHILD, t, args.sizes, args.model, str(args.mw)]
            cmd.append(str(args.batch))
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0:
                print(f"controller_step_ab: {t}:\n{done.stderr}", file=sys.stderr)
                return 1
            out = json.loads(done.stdout)
            if not out["file"].startswith(t):
                print(f"controller_step_ab: {t} imported {out['file']}", file=sys.stderr)
                return 2
            got[t].append(out["us"])
    first = statistics.median(got[trees[0]])
    what = f"{args.model} {args.sizes}" + (f" M_w={args.mw}" if args.mw else "")
    per = f" per controller of {args.batch}" if args.batch else ""
    print(f"{what}: µs per step{per}, median of {args.rounds} rounds")
    for t in trees:
        m = statistics.median(got[t])
        runs = " ".join(f"{v:.1f}" for v in got[t])
        print(f"  {m:8.1f}  x{m / first:5.2f}  {t}  ({runs})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
