"""``wnchl export``: write a policy as a fixed-size C99 controller plus its memory report.

Output in DIR: NAME.h (sizes, state struct, API), NAME.c (rule table as static const,
NAME_init, NAME_step), wnchl_kernel_float.h + wnchl_math.h (the hand-written step and its
helpers), CMakeLists.txt (a static library target NAME: ``cmake -S DIR -B build``, or
``add_subdirectory(DIR)``) with zephyr/module.yml + zephyr/Kconfig (a Zephyr module),
NAME.memory.json / .txt.
``--model wnchl --mw M`` converts an NcHL policy to WNcHL first (and back with nchl).
``--target T`` (host, cortex-m4, cortex-m0plus, atmega328p, atmega2560) cross-compiles
a minimal firmware, reports flash / RAM / stack from the toolchain (NAME.T.json) and
fails when the controller does not fit the chip; without T's toolchain it says which
packages to install. ``--activation-dtype int8|int16`` stores activations as Q7 / Q15.
``--arithmetic fixed`` exports the integer controller (wnchl_kernel_fixed.h: Q7 / Q15
activations, integer rules and sums, float only for the observations in and actions
out), bit-identical to ``policy.controller(arithmetic="fixed")``; a policy trained with
``--arithmetic fixed`` exports that way by default.
``--arduino [BOARD]`` also writes an Arduino / PlatformIO library DIR/NAME/ whose example
sketch reads each input as the policy's task scales it, and checks the state against
BOARD's RAM (uno, the default; nano, mega, zero): a warning when it does not fit.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from wnchl.commands.flags import (
    add_activation_dtype,
    add_arithmetic,
    add_dtype,
    add_model_conversion,
    add_target,
)
from wnchl.limits import check_mw
from wnchl.outputs import check_output_dir
from wnchl.vocab import ARDUINO_BOARDS

if TYPE_CHECKING:
    from wnchl.tasks.base import Task


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="write a policy as C (NAME.h / NAME.c) + memory report",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "policy", metavar="POLICY", help="policy file, run directory (best.policy) or zoo:NAME"
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--name", default="policy", help="C prefix and file stem (default: policy)")
    add_model_conversion(p)
    add_dtype(p, "C real type (default float32)")
    add_activation_dtype(
        p,
        "stored activations: the real type (float, default) or Q15 (int16) / Q7 (int8); "
        "int8 with --arithmetic fixed",
    )
    add_arithmetic(p, "float or fixed (integer) arithmetic (default: the policy's own, else float)")
    add_target(p, "cross-compile for a microcontroller and check the fit")
    p.add_argument(
        "--arduino",
        nargs="?",
        const="uno",
        default=None,
        choices=ARDUINO_BOARDS,
        metavar="BOARD",
        help="also write an Arduino / PlatformIO library in DIR/NAME/ and check the state "
        f"against BOARD's RAM ({', '.join(ARDUINO_BOARDS)}; default uno)",
    )
    p.add_argument(
        "--no-measure",
        action="store_true",
        help="do not compile on the host to measure sizeof / object sizes",
    )
    p.set_defaults(func=run)


def _task_of(policy: object) -> Task | None:
    """The policy's task (for the Arduino example's signals), or None if it has none."""
    from wnchl.errors import WnchlError
    from wnchl.tasks.base import task_for_policy

    if not getattr(policy, "task", None):
        return None
    try:
        return task_for_policy(policy)
    except WnchlError:  # a plugin task not registered here, gymnasium missing, ...
        return None


def run(args: argparse.Namespace) -> int:
    import wnchl
    from wnchl.c_runtime import runtime_headers
    from wnchl.export import check_name, export_arduino, export_policy
    from wnchl.policy import arithmetic_of

    if args.mw is not None:
        check_mw(args.mw, "--mw")
    check_name(args.name)
    target = None
    if args.target:
        from wnchl.targets import check_cmodel, check_dtype, get_target, require

        target = get_target(args.target)
        check_dtype(args.dtype, target)  # before writing anything, as the toolchain is
        require(target)  # no toolchain: say which packages, before writing anything
    from wnchl.zoo import policy_file

    policy = wnchl.load_policy(policy_file(args.policy))
    arith, adt = arithmetic_of(policy, args.arithmetic, args.activation_dtype)
    written = [f"{args.name}.{ext}" for ext in ("h", "c", "memory.json", "memory.txt")]
    written += [*runtime_headers(arith), f"{args.name}.{args.target}.json", args.name]
    written += ["CMakeLists.txt", "zephyr"]
    check_output_dir(args.out, "--out", written)
    if adt in ("int8", "int16") and policy.input_activation == "identity":
        print(
            f"note: with input_activation=identity, {adt} storage clips observations to "
            "[-1, 1): scale them into that range in your firmware"
        )
    res = export_policy(
        policy,
        args.out,
        name=args.name,
        dtype=args.dtype,
        model=args.model,
        mw=args.mw,
        measure=not args.no_measure,
        activation_dtype=adt,
        arithmetic=arith,
    )
    for p in res.paths:
        print(f"wrote {p}")
    print(res.memory.to_text())
    if args.arduino:
        from wnchl.targets.boards import board_fit

        task = _task_of(policy)
        for p in export_arduino(res.cmodel, args.out, task=task, board=args.arduino):
            print(f"wrote {p}")
        if task is None:
            print("note: the policy names no known task: the example's inputs are by index only")
        fit = board_fit(res.cmodel, args.arduino)
        warning = fit.warning()
        print(warning or fit.line(), file=sys.stderr if warning else sys.stdout)
    if target is not None:
        import json

        from wnchl.targets import check_fit, fit_hints, measure

        check_cmodel(res.cmodel, target)
        ts = measure(res.cmodel, target)
        pj = Path(args.out) / f"{args.name}.{target.name}.json"
        pj.write_text(json.dumps(ts.as_dict(), indent=2) + "\n", encoding="utf-8")
        print(f"wrote {pj}")
        print(ts.to_text())
        check_fit(ts, fit_hints(res.cmodel, ts))
    return 0
