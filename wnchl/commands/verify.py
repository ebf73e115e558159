"""``wnchl verify``: prove that the exported C controller does what the Python one does.

Lockstep: the Python controller drives the task and every observation is also fed to
the C controller; reports max |Δaction|. Closed loop: the C controller alone drives
the task; reports its fitness beside Python's. Tolerances: float64 lockstep <= 1e-9
and fitness equal to 1e-6 relative; float32 lockstep <= 1e-4 (fitness reported).
Exit code 1 when a tolerance fails.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from wnchl.errors import WnchlError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify", help="check the C export against Python on a task",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policy", metavar="POLICY", help="policy file or run directory (best.policy)")
    p.add_argument("--task", help="task preset (default: the policy's task)")
    p.add_argument("--episodes", type=int, default=1, help="episodes K (default 1)")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float64",
                   help="precision of both controllers (default float64)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default 0)")
    p.add_argument("--max-steps", type=int, help="episode length limit (default: the task's)")
    p.add_argument("--model", choices=("hl", "nchl", "wnchl"), help="convert the policy first")
    p.add_argument("--mw", type=int, help="window length M_w for --model wnchl")
    p.add_argument("--name", default="policy", help="C prefix of the export (default: policy)")
    p.add_argument("--json", metavar="FILE", help="also write the report as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import wnchl
    from wnchl.commands.export import policy_path
    from wnchl.verify import verify

    if args.episodes < 1:
        raise WnchlError(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_steps is not None and args.max_steps < 1:
        raise WnchlError(f"--max-steps must be >= 1, got {args.max_steps}")
    policy = wnchl.load_policy(policy_path(args.policy))
    rep = verify(policy, args.task, episodes=args.episodes, dtype=args.dtype, seed=args.seed,
                 max_steps=args.max_steps, model=args.model, mw=args.mw, name=args.name)
    print(rep.to_text())
    if args.json:
        Path(args.json).write_text(json.dumps(rep.as_dict(), indent=2) + "\n")
    return 0 if rep.passed else 1
