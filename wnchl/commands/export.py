"""``wnchl export``: write a policy as a fixed-size C99 controller plus its memory report.

Output in DIR: NAME.h (sizes, state struct, API), NAME.c (rule table as static const,
NAME_init, NAME_step), wnchl_kernel_float.h + wnchl_math.h (the hand-written step and its
helpers), NAME.memory.json / .txt.
``--model wnchl --mw M`` converts an NcHL policy to WNcHL first (and back with nchl).
``--target T`` (host, cortex-m4, cortex-m0plus, atmega328p, atmega2560) cross-compiles
a minimal firmware, reports flash / RAM / stack from the toolchain (NAME.T.json) and
fails when the controller does not fit the chip. ``--activation-dtype int8|int16``
stores activations as Q7 / Q15. ``--arduino`` also writes an Arduino library DIR/NAME/.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from wnchl.limits import check_mw
from wnchl.outputs import check_output_dir
from wnchl.vocab import ACTIVATION_DTYPES, DTYPES, MODELS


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
    p.add_argument("--model", choices=MODELS, help="convert the policy first")
    p.add_argument("--mw", type=int, help="window length M_w of a wnchl export")
    p.add_argument(
        "--dtype",
        choices=DTYPES,
        default="float32",
        help="C real type (default float32)",
    )
    p.add_argument(
        "--activation-dtype",
        choices=ACTIVATION_DTYPES,
        default="float",
        help="stored activations: the real type (float, default) or Q15 / Q7",
    )
    p.add_argument(
        "--target",
        help="cross-compile for a microcontroller and check the fit "
        "(host, cortex-m4, cortex-m0plus, atmega328p, atmega2560)",
    )
    p.add_argument(
        "--arduino", action="store_true", help="also write an Arduino library layout in DIR/NAME/"
    )
    p.add_argument(
        "--no-measure",
        action="store_true",
        help="do not compile on the host to measure sizeof / object sizes",
    )
    p.set_defaults(func=run)


def policy_path(spec: str) -> Path:
    """A POLICY argument's file: a policy file, a run directory's best.policy, zoo:NAME."""
    from wnchl.zoo import resolve

    path = Path(resolve(spec))
    if path.is_dir() and (path / "best.policy").exists():
        return path / "best.policy"
    return path


def run(args: argparse.Namespace) -> int:
    import wnchl
    from wnchl.c_runtime import RUNTIME_HEADERS
    from wnchl.export import check_name, export_arduino, export_policy

    if args.mw is not None:
        check_mw(args.mw, "--mw")
    check_name(args.name)
    written = [f"{args.name}.{ext}" for ext in ("h", "c", "memory.json", "memory.txt")]
    written += [*RUNTIME_HEADERS, f"{args.name}.{args.target}.json", args.name]
    check_output_dir(args.out, "--out", written)
    adt = args.activation_dtype
    target = None
    if args.target:
        from wnchl.targets import check_cmodel, get_target

        target = get_target(args.target)
    policy = wnchl.load_policy(policy_path(args.policy))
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
    )
    for p in res.paths:
        print(f"wrote {p}")
    print(res.memory.to_text())
    if args.arduino:
        for p in export_arduino(res.cmodel, args.out):
            print(f"wrote {p}")
    if target is not None:
        import json

        from wnchl.targets import check_fit, measure

        check_cmodel(res.cmodel, target)
        ts = measure(res.cmodel, target)
        pj = Path(args.out) / f"{args.name}.{target.name}.json"
        pj.write_text(json.dumps(ts.as_dict(), indent=2) + "\n", encoding="utf-8")
        print(f"wrote {pj}")
        print(ts.to_text())
        check_fit(ts)
    return 0
