"""The goal's second half from finished races: WNcHL's score over NcHL's, seed by seed.

Issue 11 asks that WNcHL M_w = 2 "trained the same way" keep >= 0.83 of NcHL's score.
The goal's figure comes from races (``wnchl train --recipe ant-fast-race``); the learning
study runs the same recipe on WNcHL with the same seeds (experiments/learning/continue.sh,
steps 5e and 5f). Each finished race's score is its picked search's held-out test at its
last mark (20 episodes, the figure ``wnchl train`` prints at the end). This prints one
row a seed that both models finished, and the ratio of the means over those seeds.

    python tools/race_ratio.py experiments/learning/portfolio/ant-fast-race \
        experiments/learning/portfolio/ant-fast-race-wnchl2
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from wnchl.heldout import read_scores  # noqa: E402
from wnchl.portfolio import PICK, search_dir  # noqa: E402


def race_scores(root: Path) -> dict[int, tuple[float, float, int]]:
    """{seed: (held-out mean, std, evaluations of the mark)} of the finished races under
    ``root`` (``seed<s>/`` directories with a pick.json)."""
    out = {}
    for d in sorted(root.glob("seed*")):
        pick = d / PICK
        if not d.name[4:].isdigit() or not pick.is_file():
            continue
        made = json.loads(pick.read_text(encoding="utf-8"))
        scores = read_scores(search_dir(d, int(made["picked_index"])))
        if not scores:
            continue
        last = max(scores)
        out[int(d.name[4:])] = (float(scores[last]["mean"]), float(scores[last]["std"]), last)
    return out


def table(nchl: dict, wnchl: dict) -> str:
    both = sorted(set(nchl) & set(wnchl))
    rows = ["| seed | NcHL | WNcHL M_w = 2 | WNcHL / NcHL |", "|---:|---:|---:|---:|"]
    for s in both:
        (a, sa, _), (b, sb, _) = nchl[s], wnchl[s]
        rows.append(f"| {s} | {a:.1f} ± {sa:.1f} | {b:.1f} ± {sb:.1f} | {b / a:.2f} |")
    if both:
        a = [nchl[s][0] for s in both]
        b = [wnchl[s][0] for s in both]
        spread = lambda v: f" ± {statistics.stdev(v):.0f}" if len(v) > 1 else ""  # noqa: E731
        rows.append(
            f"| mean of {len(both)} | {statistics.mean(a):.0f}{spread(a)} | "
            f"{statistics.mean(b):.0f}{spread(b)} | "
            f"**{statistics.mean(b) / statistics.mean(a):.2f}** |"
        )
    only = sorted(set(nchl) ^ set(wnchl))
    note = f"\n\nFinished by one model only: seeds {', '.join(map(str, only))}." if only else ""
    return "\n".join(rows) + note


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("nchl", type=Path, help="the NcHL races' directory (seed<s>/ inside)")
    p.add_argument("wnchl", type=Path, help="the WNcHL races' directory")
    args = p.parse_args(argv)
    for d in (args.nchl, args.wnchl):
        if not d.is_dir():
            p.error(f"{d}: not a directory")
    print(table(race_scores(args.nchl), race_scores(args.wnchl)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
