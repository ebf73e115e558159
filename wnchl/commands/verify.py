"""``wnchl verify``: prove that the exported C controller does what the Python one does.

Lockstep: the Python controller drives the task and every observation is also fed to
the C controller; reports max |Δaction|. Closed loop: the C controller alone drives
the task; reports its fitness beside Python's. Tolerances: float64 lockstep <= 1e-9
and fitness equal to 1e-6 relative; float32 lockstep <= 1e-4 (fitness reported).
Exit code 1 when a tolerance fails.

``--target T`` instead runs the export on an emulated microcontroller (simavr for AVR,
qemu mps2 for Cortex-M): a recorded observation sequence from a Python episode of the
task (``--max-steps``, default 200, fewer when the chip's flash is small) is replayed
on the target and its actions are compared with the Python model's; reports the cost
per step (cycles on simavr, instructions on qemu) and the stack high-water mark.
"""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from wnchl.errors import WnchlError
from wnchl.limits import MAX_EPISODES, check_mw, check_seed, integer
from wnchl.outputs import check_output_file, write_output
from wnchl.vocab import ACTIVATION_DTYPES, DTYPES, MODELS

if TYPE_CHECKING:
    from wnchl.policy import Policy


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "verify",
        help="check the C export against Python on a task",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "policy", metavar="POLICY", help="policy file, run directory (best.policy) or zoo:NAME"
    )
    p.add_argument("--task", help="task preset (default: the policy's task)")
    p.add_argument("--episodes", type=int, default=1, help="episodes K (default 1)")
    p.add_argument(
        "--dtype",
        choices=DTYPES,
        default=None,
        help="precision of both controllers (default float64; float32 with --target)",
    )
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default 0)")
    p.add_argument("--max-steps", type=int, help="episode length limit (default: the task's)")
    p.add_argument("--model", choices=MODELS, help="convert the policy first")
    p.add_argument("--mw", type=int, help="window length M_w for --model wnchl")
    p.add_argument("--name", default="policy", help="C prefix of the export (default: policy)")
    p.add_argument("--json", metavar="FILE", help="also write the report as JSON")
    p.add_argument(
        "--target",
        help="run on an emulated microcontroller (host, cortex-m4, "
        "cortex-m0plus, atmega328p, atmega2560); default dtype float32",
    )
    p.add_argument(
        "--activation-dtype",
        choices=ACTIVATION_DTYPES,
        default="float",
        help="stored activations of the --target export (default float)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import wnchl
    from wnchl.checks.verify import verify
    from wnchl.commands.export import policy_path

    integer("--episodes", args.episodes, lo=1, hi=MAX_EPISODES)
    check_seed(args.seed, "--seed")
    if args.mw is not None:
        check_mw(args.mw, "--mw")
    args.json = check_output_file(args.json, "--json") if args.json is not None else None
    if args.max_steps is not None and args.max_steps < 1:
        raise WnchlError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.activation_dtype != "float" and not args.target:
        raise WnchlError(
            "--activation-dtype applies to a --target run; add --target host "
            "to check a quantised export on this machine"
        )
    policy = wnchl.load_policy(policy_path(args.policy))
    if args.target:
        return _run_target(args, policy)
    rep = verify(
        policy,
        args.task,
        episodes=args.episodes,
        dtype=args.dtype or "float64",
        seed=args.seed,
        max_steps=args.max_steps,
        model=args.model,
        mw=args.mw,
        name=args.name,
    )
    print(rep.to_text())
    if args.json:
        write_output(args.json, json.dumps(rep.as_dict(), indent=2) + "\n")
    return 0 if rep.passed else 1


def _run_target(args: argparse.Namespace, policy: Policy) -> int:
    from wnchl.checks.on_target import record_observations, verify_on_target
    from wnchl.export import to_cmodel
    from wnchl.targets import get_target, replay_steps

    target = get_target(args.target)
    dtype = args.dtype or "float32"
    if args.model is not None or args.mw is not None:
        policy = policy.with_model(args.model or policy.model, mw=args.mw)
    task = args.task or getattr(policy, "task", None)
    if task is None:
        raise WnchlError("no task given and the policy names none (use --task)")
    cm = to_cmodel(policy, name=args.name, dtype=dtype, activation_dtype=args.activation_dtype)
    wanted = args.max_steps or 200
    steps = replay_steps(cm, target, wanted)
    if steps < wanted:
        print(f"note: {target.name}'s flash holds {steps} of {wanted} recorded steps")
    obs = record_observations(policy, task, steps=steps, seed=args.seed)
    chk = verify_on_target(
        policy,
        target,
        observations=obs,
        name=args.name,
        dtype=dtype,
        activation_dtype=args.activation_dtype,
        rec_source=f"{task}, seed {args.seed}",
    )
    print(chk.to_text())
    if args.json:
        write_output(args.json, json.dumps(chk.as_dict(), indent=2, default=float) + "\n")
    return 0 if chk.passed else 1
