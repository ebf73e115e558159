"""``wnchl params``: the paper's Table 1 (parameter counts) plus memory to store."""

from __future__ import annotations

import argparse

from wnchl.commands.flags import add_json, emit_json
from wnchl.errors import WnchlError
from wnchl.limits import check_mw
from wnchl.nets import PAPER_TABLE1, param_counts, table1
from wnchl.outputs import check_output_file

# The paper's own memory figure for Ant high (values), quoted beside ours.
PAPER_ANT_HIGH_NCHL_VALUES = 43452


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "params",
        help="parameter counts and memory (the paper's Table 1)",
        description="Print the paper's Table 1 networks with HL / NcHL parameter counts and "
        "the memory each model needs to store (values and bytes).",
    )
    p.add_argument("--mw", type=int, default=2, help="WNcHL window length M_w (default 2)")
    p.add_argument(
        "--bytes",
        type=int,
        default=4,
        dest="bytes_per_value",
        help="bytes per stored value (default 4: float32)",
    )
    p.add_argument("--sizes", help="count one custom net instead, e.g. 28-64-8")
    p.add_argument("--fixed-eta", action="store_true", help="with --sizes: η fixed, not evolved")
    add_json(p, "the table")
    p.set_defaults(func=run)


def _trunc2(x: float) -> str:
    """Two decimals, truncated, as the paper prints its ratios (120/46 -> 2.60)."""
    return f"{int(x * 100) / 100:.2f}"


def _kb(b: int) -> str:
    return f"{b / 1000:.1f} kB"  # SI kB, as the export's memory report and docs/results.md


def run(args: argparse.Namespace) -> int:
    check_mw(args.mw, "--mw")  # the same bound as train / export
    if args.bytes_per_value < 1:
        raise WnchlError(f"--bytes must be >= 1, got {args.bytes_per_value}")
    if args.sizes:
        try:
            sizes = tuple(int(s) for s in args.sizes.split("-"))
        except ValueError:
            raise WnchlError(f"--sizes must look like 28-64-8, got {args.sizes!r}") from None
        rows = [
            param_counts(
                sizes,
                args.fixed_eta,
                name=args.sizes,
                mw=args.mw,
                bytes_per_value=args.bytes_per_value,
            )
        ]
    else:
        rows = table1(mw=args.mw, bytes_per_value=args.bytes_per_value)
    if args.json is not None:
        dest = args.json if args.json == "-" else check_output_file(args.json, "--json")
        out = []
        for r in rows:
            d = r.as_dict()
            if r.name in PAPER_TABLE1:
                d["paper_hl"], d["paper_nchl"] = PAPER_TABLE1[r.name]
            out.append(d)
        emit_json(dest, out)
        if dest == "-":
            return 0
    head = (
        f"{'network':<17} {'sizes':<14} {'HL':>7} {'NcHL':>6} {'nominal':>8} "
        f"{'effect.':>8} {'ratio':>6} | {'HL mem':>16} {'NcHL mem':>16} "
        f"{'WNcHL mem (Mw=' + str(args.mw) + ')':>22}"
    )
    print(
        "Parameters to optimise (HL, NcHL as the paper counts; nominal = 5N or 4N with η "
        "fixed; effective = genome length) and values to store"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r.name:<17} {'-'.join(map(str, r.sizes)):<14} {r.hl:>7} {r.nchl_paper:>6} "
            f"{r.nchl_nominal:>8} {r.nchl_effective:>8} {_trunc2(r.ratio):>6} | "
            f"{r.mem_hl_values:>7} {_kb(r.mem_hl_bytes):>8} "
            f"{r.mem_nchl_values:>7} {_kb(r.mem_nchl_bytes):>8} "
            f"{r.mem_wnchl_values:>12} {_kb(r.mem_wnchl_bytes):>9}"
        )
    if not args.sizes:
        print()
        print(
            "The paper's VSR NcHL counts equal 3N + n_L (no public code explains them); ours: "
            "nominal 4N, effective 4N - n_0 - n_L."
        )
        print(
            f"Memory: HL = W + 5W, NcHL = W + 5N, WNcHL = 5N + M_w*N values, "
            f"{args.bytes_per_value} B each. Paper: Ant high NcHL ~{PAPER_ANT_HIGH_NCHL_VALUES} "
            "values ~170 kB, WNcHL M_w=2 ~11 kB."
        )
    return 0
