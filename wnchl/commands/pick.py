"""``wnchl pick``: score several policies on the same validation episodes, keep the best.

Runs of the same recipe under different seeds end far apart on the Ant (a stalled seed
scores half what a good one does), so two shorter runs and the better of them can beat
one long run (docs/results.md, "Picking the final solution"). ``pick`` makes that choice
on episodes of their own: seeds of a validation stream that no training, ``wnchl eval``
rollout or held-out test uses, the same for every policy. The episodes count as
evaluations spent on the search; the held-out tests then score the pick fairly.

POLICY is a policy file, a run directory (its ``best.policy``; pass
``RUN/recommended.policy`` for the run's recommended solution) or ``zoo:NAME``. All must
be for the same task with the same task options. ``--out FILE`` writes a copy of the
picked policy file; ties go to the policy named first.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from wnchl.commands.flags import add_json, add_progress, emit_json
from wnchl.errors import WnchlError
from wnchl.limits import MAX_EPISODES, check_seed, check_workers, integer
from wnchl.outputs import check_output_file


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pick",
        help="keep the best of several policies on validation episodes",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "policies", metavar="POLICY", nargs="+", help="policy files, run dirs or zoo:NAME"
    )
    p.add_argument(
        "--episodes", type=int, default=10, help="validation episodes a policy (default 10)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the episode seeds (default 0)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (1)")
    p.add_argument("--out", default=None, help="write a copy of the picked policy file here")
    add_json(p, "the scores and the pick")
    add_progress(p)
    p.set_defaults(func=run)


def _load(spec: str) -> tuple[Path, Any]:
    """(file, policy) of a POLICY argument, read as ``wnchl eval`` reads it."""
    from wnchl.commands.eval import load_agent
    from wnchl.zoo import policy_file, resolve

    path = policy_file(resolve(spec), note=False)
    if not path.exists():  # also a baseline spec: pick compares policy files
        raise WnchlError(f"{spec}: no such policy file or run directory")
    pol, _ = load_agent(spec, None)
    return path, pol


def run(args: argparse.Namespace) -> int:
    from wnchl.fileio import atomic_write
    from wnchl.selection import pick_table, validation_pick

    integer("--episodes", args.episodes, lo=1, hi=MAX_EPISODES)
    check_workers(args.workers, "--workers")
    check_seed(args.seed, "--seed")
    if len(args.policies) < 2:
        raise WnchlError("pick needs two or more policies to choose from")
    out = None if args.out is None else check_output_file(args.out, "--out")
    dest = args.json if args.json in (None, "-") else check_output_file(args.json, "--json")
    loaded = [_load(s) for s in args.policies]
    result = validation_pick(
        [(str(path), pol) for path, pol in loaded],
        episodes=args.episodes,
        seed=args.seed,
        workers=args.workers,
        progress=args.progress,
    )
    best = result["picked_index"]
    for row, spec, (path, _) in zip(result["policies"], args.policies, loaded, strict=True):
        row["policy"], row["file"] = spec, str(path)  # as the user named them
    result["picked"] = args.policies[best]
    if dest != "-":
        for line in pick_table(result):
            print(line)
    if out is not None:
        atomic_write(out, loaded[best][0].read_bytes())
        if dest != "-":
            print(f"picked policy written to {out}")
    if dest is not None:
        emit_json(dest, result)
    return 0
