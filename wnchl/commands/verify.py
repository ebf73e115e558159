"""``wnchl verify``: prove that the exported C controller does what the Python one does.

Lockstep: the Python controller drives the task and every observation is also fed to
the C controller; reports max |Δaction|. Closed loop: the C controller alone drives
the task; reports its fitness beside Python's. Tolerances: float64 lockstep <= 1e-9
and fitness equal to 1e-6 relative; float32 lockstep <= 1e-4 and fitness to 1e-4.
Exit code 1 when a tolerance fails.

``--dtype`` defaults to float32, the export's own default: what ships is what is
checked. The float32 closed loop is held to 1e-4 relative fitness (chaotic episodes to
the TOST below); float32 rounding is what the simulators amplify, so a float32 check on
the host also checks the float64 build of the same export (lockstep <= 1e-9,
closed-loop fitness to 1e-6): the semantics stay gated. ``--dtype float64`` runs the
float64 check alone.

``--arithmetic fixed`` checks the integer export (``--activation-dtype int8|int16``;
default: the arithmetic the policy was trained with): every action must be bit-identical
to Python's and every closed-loop episode must end with exactly Python's fitness and
step count. Float exports: the float64 lockstep bound is the larger of 1e-9 and 4x the
policy's measured rounding floor; chaotic closed loops are judged by a TOST over the
episodes (inconclusive with fewer than 20).

``--target T`` instead runs the export on an emulated microcontroller (simavr for AVR,
qemu mps2 for Cortex-M): a recorded observation sequence from a Python episode of the
task (``--max-steps``, default 200, fewer when the chip's flash is small) is replayed
on the target and its actions are compared with the Python model's; reports the cost
per step (cycles on simavr, instructions on qemu) and the stack high-water mark.
``--live`` runs the firmware on the emulator inside the simulator loop instead
(observations in, actions out, one step at a time), for ``--episodes`` episodes.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from wnchl.commands.flags import (
    add_activation_dtype,
    add_arithmetic,
    add_dtype,
    add_json,
    add_model_conversion,
    add_progress,
    add_target,
    emit_json,
)
from wnchl.errors import WnchlError
from wnchl.limits import MAX_EPISODES, check_mw, check_seed, integer
from wnchl.outputs import check_output_file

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
    add_dtype(
        p,
        "precision of both controllers (default float32, as export; on the host the float64 "
        "build is checked in closed loop too)",
    )
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default 0)")
    p.add_argument("--max-steps", type=int, help="episode length limit (default: the task's)")
    add_model_conversion(p)
    p.add_argument("--name", default="policy", help="C prefix of the export (default: policy)")
    add_json(p, "the report")
    add_target(p, "run on an emulated microcontroller")
    add_activation_dtype(
        p,
        "stored activations of the export (default float; int8 with fixed; a float "
        "export with int8 / int16 storage is checked with --target)",
    )
    add_arithmetic(p, "float or fixed (integer) export (default: the policy's own, else float)")
    p.add_argument(
        "--live",
        action="store_true",
        help="with --target: run the firmware on the emulator inside the simulator loop",
    )
    add_progress(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import wnchl
    from wnchl.zoo import policy_file

    integer("--episodes", args.episodes, lo=1, hi=MAX_EPISODES)
    check_seed(args.seed, "--seed")
    if args.mw is not None:
        check_mw(args.mw, "--mw")
    if args.json not in (None, "-"):
        args.json = check_output_file(args.json, "--json")
    if args.max_steps is not None and args.max_steps < 1:
        raise WnchlError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.live and not args.target:
        raise WnchlError("--live runs the firmware on an emulated chip: give --target T")
    policy = wnchl.load_policy(policy_file(args.policy))
    from wnchl.policy import arithmetic_of

    args.arithmetic, args.activation_dtype = arithmetic_of(
        policy, args.arithmetic, args.activation_dtype
    )
    fixed = args.arithmetic == "fixed"
    if fixed and args.dtype == "float64":
        raise WnchlError("a fixed-point export has a float32 interface: drop --dtype float64")
    if args.activation_dtype != "float" and not fixed and not args.target:
        raise WnchlError(
            "--activation-dtype with float arithmetic applies to a --target run; add "
            "--target host to check a quantised export on this machine"
        )
    if args.target:
        return _run_target(args, policy)
    # fixed point: one integer export, judged bit for bit (no float64 twin to gate)
    dtypes = ["float32", "float64"] if args.dtype == "float32" and not fixed else [args.dtype]
    reports = _verify_host(args, policy, dtypes)
    if args.json != "-":
        for rep in reports:
            print(rep.to_text())
    if args.json:
        data = reports[0].as_dict()
        if len(reports) > 1:
            data["float64_build"] = reports[1].as_dict()
        emit_json(args.json, data)
    return 0 if all(r.passed for r in reports) else 1


def _verify_host(args: argparse.Namespace, policy: Policy, dtypes: list[str]) -> list[Any]:
    """One report per dtype, under one progress display (control steps of all runs)."""
    from wnchl.checks.verify import verify
    from wnchl.progress import Progress
    from wnchl.tasks.base import make_task

    task = args.task or getattr(policy, "task", None)
    steps = args.max_steps
    if steps is None and task is not None:
        steps = make_task(task).max_steps
    total = len(dtypes) * 2 * args.episodes * (steps or 1)
    desc = f"verify {'+'.join(dtypes)}" if args.arithmetic != "fixed" else "verify fixed"
    with Progress(total, desc=desc, unit="step", mode=args.progress) as bar:
        return [
            verify(
                policy,
                args.task,
                episodes=args.episodes,
                dtype=dt,
                seed=args.seed,
                max_steps=args.max_steps,
                model=args.model,
                mw=args.mw,
                name=args.name,
                arithmetic=args.arithmetic,
                activation_dtype=args.activation_dtype,
                progress=bar,
            )
            for dt in dtypes
        ]


def _run_target(args: argparse.Namespace, policy: Policy) -> int:
    from wnchl.checks.on_target import record_episode, verify_live, verify_on_target
    from wnchl.export import to_cmodel
    from wnchl.targets import get_target, replay_steps

    target = get_target(args.target)
    dtype = args.dtype
    if args.model is not None or args.mw is not None:
        policy = policy.with_model(args.model or policy.model, mw=args.mw)
    task = args.task or getattr(policy, "task", None)
    if task is None:
        raise WnchlError("no task given and the policy names none (use --task)")
    adt, arith = args.activation_dtype, args.arithmetic
    if args.live:
        chk = verify_live(
            policy,
            target,
            task,
            episodes=args.episodes,
            seed=args.seed,
            max_steps=args.max_steps,
            name=args.name,
            dtype=dtype,
            activation_dtype=adt,
            arithmetic=arith,
        )
    else:
        cm = to_cmodel(policy, name=args.name, dtype=dtype, activation_dtype=adt, arithmetic=arith)
        wanted = args.max_steps or 200
        steps = replay_steps(cm, target, wanted)
        if steps < wanted:
            print(f"note: {target.name}'s flash holds {steps} of {wanted} recorded steps")
        obs, fit, n = record_episode(
            policy, task, steps=steps, seed=args.seed, activation_dtype=adt, arithmetic=arith
        )
        chk = verify_on_target(
            policy,
            target,
            observations=obs,
            name=args.name,
            dtype=dtype,
            activation_dtype=adt,
            rec_source=f"{task}, seed {args.seed}",
            arithmetic=arith,
            seed=args.seed,
            fitness_python=fit,
            steps_python=n,
        )
    if args.json != "-":
        print(chk.to_text())
    if args.json:
        emit_json(args.json, chk.as_dict())
    return 0 if chk.passed else 1
