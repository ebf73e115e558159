"""Two ways to pick a run's final solution, estimated from the held-out marks on disk.

Every learning-study run scores its recommended solution at each test mark on the same
20 held-out episodes (`test_scores.jsonl`). Splitting those episodes into two halves
gives an unbiased estimate of two picks a recipe could make within its budget, with one
half as the validation set and the other as the test set (then the halves swapped, and
the two estimates averaged):

- **validated mark**: the run's mark with the best validation mean up to the budget,
  scored on the test half, against the budget's own solution on the same half;
- **best of two**: two independent runs of half the budget each (two seeds of the same
  arm at the mark nearest half the budget), the one with the better validation mean,
  scored on the test half; every pair of the arm's seeds. A second table does the same
  for k = 2, 3, 4 runs of a k-th of the budget each.

A real recipe would draw its validation episodes apart and count them in its budget (10
episodes a mark: 1 % of 25 000 at a mark every 1 000); this reuses the marks' episodes,
so it needs no new evaluation.

``--validate M`` does the best-of-two pick with episodes of their own instead: every run's
kept solution at mark M (``marks/M.policy``; a ``wnchl train --test-every`` run whose
last mark is M: its ``recommended.policy``) is scored on ``--episodes`` validation
episodes (`wnchl pick`'s seeds, apart from the held-out and the zoo's fresh ones), and
each pair's better-validated run is scored by its full 20 held-out episodes at M. Runs
``seed2s`` and ``seed2s+1`` are also picked as ``wnchl train --portfolio 2 --seed s``
picks its two searches (the same runs, on seed s's validation episodes): the
"portfolios" column.

``--race K [--race-at M]`` estimates a race (``wnchl train --portfolio K --race-at M``):
of every K runs, the one best-validated at mark M, continued to ``--budget``'s mark.

Prints a Markdown table; ``--json FILE`` keeps it. Usage (docs/results.md, "Picking the
final solution"):

    python tools/selection_from_marks.py experiments/learning/runs/ant-medium/nchl \
        [--arms es1-reeval,es1-reeval-mean] [--budget 25000] [--json FILE]
    python tools/selection_from_marks.py experiments/learning/runs/ant-medium/nchl \
        --validate 10000 [--episodes 10] [--workers 2] [--json FILE] [--plot FILE.png]
    python tools/selection_from_marks.py experiments/learning/portfolio --budget 12500 \
        --race 4 --race-at 4000 [--json FILE]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np

HALVES = ((slice(0, 10), slice(10, 20)), (slice(10, 20), slice(0, 10)))


def read_marks(run: Path) -> dict[int, np.ndarray]:
    """mark -> the 20 held-out episode scores of the run's solution at that mark."""
    marks: dict[int, np.ndarray] = {}
    for line in (run / "test_scores.jsonl").read_text().splitlines():
        if line.strip():
            rec = json.loads(line)
            marks[int(rec["mark"])] = np.asarray(rec["scores"], dtype=float)
    return marks


def validated_mark(marks: dict[int, np.ndarray], budget: int) -> tuple[float, float]:
    """(test mean of the validated mark, test mean of the budget's solution), both halves."""
    ms = [m for m in sorted(marks) if m <= budget and len(marks[m]) == 20]
    picked, final = [], []
    for val, test in HALVES:
        best = max(ms, key=lambda m: (marks[m][val].mean(), -m))  # ties: the earlier mark
        picked.append(marks[best][test].mean())
        final.append(marks[budget][test].mean())
    return float(np.mean(picked)), float(np.mean(final))


def best_of_k(runs: list[dict[int, np.ndarray]], mark: int, k: int) -> list[float]:
    """Test means of the best-validated of every k runs at ``mark``, both halves (ties:
    the first run)."""
    at = [r[mark] for r in runs if mark in r and len(r[mark]) == 20]
    out = []
    for group in itertools.combinations(at, k):
        for val, test in HALVES:
            pick = max(group, key=lambda a: a[val].mean())
            out.append(float(pick[test].mean()))
    return out


def best_of_two(runs: list[dict[int, np.ndarray]], mark: int) -> list[float]:
    """Test means of the better-validated of each pair of runs at ``mark``, both halves."""
    return best_of_k(runs, mark, 2)


def race_of_k(runs: list[dict[int, np.ndarray]], k: int, race_at: int, final: int) -> list[float]:
    """A race (``wnchl train --portfolio k --race-at race_at``): of every k runs, the one
    best-validated at ``race_at``, scored by its test half at ``final`` (both halves)."""
    at = [r for r in runs if all(m in r and len(r[m]) == 20 for m in (race_at, final))]
    out = []
    for group in itertools.combinations(at, k):
        for val, test in HALVES:
            pick = max(group, key=lambda r: r[race_at][val].mean())
            out.append(float(pick[final][test].mean()))
    return out


def nearest_mark(runs: list[dict[int, np.ndarray]], target: float) -> int:
    """The latest mark at or below ``target`` (k runs of it stay within the budget)."""
    marks = {m for r in runs for m in r}
    return max((m for m in marks if m <= target), default=min(marks))


def arm_marks(root: Path, arms: list[str] | None) -> list[tuple[Path, list[dict]]]:
    """Per arm directory under ``root`` (``arms`` only, if given): its seed runs' marks."""
    out = []
    for arm_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        if arms and arm_dir.name not in arms:
            continue
        seeds = sorted(arm_dir.glob("seed*"))
        out.append((arm_dir, [read_marks(d) for d in seeds if (d / "test_scores.jsonl").exists()]))
    return out


def study(root: Path, arms: list[str] | None, budget: int) -> list[dict]:
    rows = []
    for arm_dir, runs in arm_marks(root, arms):
        full = [r for r in runs if budget in r]
        if not full:
            continue
        picks = [validated_mark(r, budget) for r in full]
        half_mark = nearest_mark(runs, budget / 2)
        pairs = best_of_two(runs, half_mark)
        groups = []
        for k in (2, 3, 4):  # k runs of budget / k each, the best-validated kept
            mark = nearest_mark(runs, budget / k)
            if sum(mark in r for r in runs) >= k:
                groups.append({"k": k, "mark": mark, "scores": best_of_k(runs, mark, k)})
        rows.append(
            {
                "arm": arm_dir.name,
                "runs": len(full),
                "final": [p[1] for p in picks],
                "validated": [p[0] for p in picks],
                "half_mark": half_mark,
                "half_runs": sum(half_mark in r for r in runs),
                "single_at_half": [float(r[half_mark].mean()) for r in runs if half_mark in r],
                "best_of_two": pairs,
                "best_of_k": groups,
            }
        )
    return rows


def validated_pairs(root: Path, arms: list[str] | None, mark: int, episodes: int, workers: int):
    """Per arm: each run's validation mean and held-out mean at ``mark``, and the held-out
    means of the better-validated run of every pair."""
    import wnchl
    from wnchl.evaluate import evaluate_policy
    from wnchl.heldout import validation_seeds

    rows = []
    for arm_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        if arms and arm_dir.name not in arms:
            continue
        runs = []
        for d in sorted(arm_dir.glob("seed*")):
            pol_path = d / "marks" / f"{mark}.policy"
            marks = read_marks(d) if (d / "test_scores.jsonl").exists() else {}
            held = marks.get(mark)
            if not pol_path.exists() and held is not None and mark == max(marks):
                # a `wnchl train --test-every` run keeps no marks/: its last mark is the
                # state it stopped in, its recommended.policy
                pol_path = d / "recommended.policy"
            if not pol_path.exists() or held is None:
                continue
            pol = wnchl.load_policy(pol_path)
            task = wnchl.make_task(pol.task)
            if task.name.startswith("vsr"):
                raise SystemExit("selection_from_marks: --validate is for Ant runs")
            conf = d / "config.json"  # a `wnchl train` run: its episodes' length
            steps = json.loads(conf.read_text()).get("max_steps") if conf.exists() else None
            val = evaluate_policy(
                pol, task, validation_seeds(episodes), workers=workers, max_steps=steps
            )
            run = {"run": d.name, "validation": float(val.mean()), "heldout": float(held.mean())}
            j = int(d.name[4:]) if d.name[4:].isdigit() else None
            if j is not None:  # as search j % 2 of `train --portfolio 2 --seed j // 2`
                own = val if j // 2 == 0 else None
                if own is None:
                    seeds = validation_seeds(episodes, j // 2)
                    own = evaluate_policy(pol, task, seeds, workers=workers, max_steps=steps)
                run["seed"], run["portfolio_validation"] = j, float(own.mean())
            runs.append(run)
            print(
                f"  {arm_dir.name} {d.name}: validation {val.mean():.0f}, "
                f"held-out {held.mean():.0f}",
                file=sys.stderr,
                flush=True,
            )
        if len(runs) < 2:
            continue
        picks = [
            (a if a["validation"] >= b["validation"] else b)["heldout"]
            for a, b in itertools.combinations(runs, 2)
        ]
        by_seed = {r["seed"]: r for r in runs if "seed" in r}
        portfolios = [  # pairs (2s, 2s + 1) picked on seed s's episodes; ties to the first
            (a if a["portfolio_validation"] >= b["portfolio_validation"] else b)["heldout"]
            for a, b in (
                (by_seed[2 * s], by_seed[2 * s + 1])
                for s in range(len(by_seed))
                if 2 * s in by_seed and 2 * s + 1 in by_seed
            )
        ]
        rows.append(
            {
                "arm": arm_dir.name,
                "mark": mark,
                "runs": runs,
                "best_of_two": picks,
                "portfolio": portfolios,
            }
        )
    return rows


def plot_pairs(root: Path, vrows: list[dict], out: Path) -> None:
    """Each arm's runs' held-out curves up to the mark (left) and, at the mark, one run
    against the better-validated of two (right): what ``--validate`` printed, drawn."""
    from wnchl.experiments.plots import pyplot

    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4), width_ratios=(2, 1), layout="constrained")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ticks = []
    for a, r in enumerate(vrows):
        c = colors[a % len(colors)]
        for i, run in enumerate(r["runs"]):
            marks = read_marks(root / r["arm"] / run["run"])
            xs = [m for m in sorted(marks) if m <= r["mark"]]
            label = f"{r['arm']}: one run per seed" if i == 0 else None
            ax.plot(xs, [marks[m].mean() for m in xs], color=c, lw=1, alpha=0.7, label=label)
        columns = [("one run", [x["heldout"] for x in r["runs"]]), ("best of 2", r["best_of_two"])]
        if r["portfolio"]:
            columns.append(("--portfolio 2", r["portfolio"]))
        for name, ys in columns:
            x = len(ticks)
            ticks.append(name)  # the arm is the colour, as on the left
            jitter = np.linspace(-0.12, 0.12, len(ys)) if len(ys) > 1 else [0.0]
            bx.scatter(x + np.asarray(jitter), ys, color=c, s=18, alpha=0.8)
            bx.hlines(np.mean(ys), x - 0.3, x + 0.3, color="k", lw=2)
    ax.set_xlabel("evaluations")
    ax.set_ylabel("held-out mean (20 episodes)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    bx.set_xticks(range(len(ticks)), ticks, fontsize=8, rotation=25, ha="right")
    bx.set_ylabel(f"held-out mean at {vrows[0]['mark']} (bar: mean)")
    bx.grid(alpha=0.3, axis="y")
    where = "/".join(root.resolve().parts[-2:])
    fig.suptitle(f"{where}: one run, or the better of two by validation episodes", fontsize=10)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)


def _ms(xs: list[float]) -> str:
    return f"{np.mean(xs):.0f} ± {np.std(xs):.0f}" if len(xs) > 1 else f"{xs[0]:.0f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("root", type=Path, help="a task/net directory of runs: ARM/seedK/")
    ap.add_argument("--arms", default=None, help="comma-separated arm directories (default all)")
    ap.add_argument("--budget", type=int, default=25_000)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--validate", type=int, default=None, metavar="MARK")
    ap.add_argument("--episodes", type=int, default=10, help="--validate: episodes a run")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--plot", type=Path, default=None, help="--validate: draw it here (PNG)")
    ap.add_argument("--race", type=int, default=None, metavar="K", help="a race of K runs")
    ap.add_argument("--race-at", type=int, default=4000, help="--race: the mark of the pick")
    args = ap.parse_args(argv)
    if args.race is not None and not (2 <= args.race and 0 < args.race_at < args.budget):
        ap.error("--race needs K >= 2 and 0 < --race-at < --budget")
    if not args.root.is_dir():
        print(f"selection_from_marks: {args.root} is not a directory", file=sys.stderr)
        return 2
    arms = [a.strip() for a in args.arms.split(",")] if args.arms else None
    if args.race is not None:
        return _race_table(args.root, arms, args.race, args.race_at, args.budget, args.json)
    if args.validate is not None:
        vrows = validated_pairs(args.root, arms, args.validate, args.episodes, args.workers)
        if not vrows:
            print(
                f"selection_from_marks: no two runs keep a solution at {args.validate}",
                file=sys.stderr,
            )
            return 2
        print(
            f"| arm | runs at {args.validate} | one run (held-out) | better of two by "
            f"{args.episodes} validation episodes (held-out) | pairs | as `--portfolio 2` "
            "(seeds 2s, 2s+1; held-out) | portfolios |"
        )
        print("|---|---:|---:|---:|---:|---:|---:|")
        for r in vrows:
            one = [x["heldout"] for x in r["runs"]]
            pf = _ms(r["portfolio"]) if r["portfolio"] else "-"
            print(
                f"| `{r['arm']}` | {len(one)} | {_ms(one)} | {_ms(r['best_of_two'])} "
                f"| {len(r['best_of_two'])} | {pf} | {len(r['portfolio'])} |"
            )
        if args.json:
            args.json.write_text(json.dumps(vrows, indent=1) + "\n")
        if args.plot:
            from wnchl.errors import WnchlError

            try:
                plot_pairs(args.root, vrows, args.plot)
            except WnchlError as exc:  # no matplotlib: the table is still written
                print(f"selection_from_marks: no figure ({exc})", file=sys.stderr)
        return 0
    rows = study(args.root, arms, args.budget)
    if not rows:
        print(f"selection_from_marks: no run in {args.root} reached {args.budget}", file=sys.stderr)
        return 2
    print(
        f"| arm | runs at {args.budget} | budget's solution | validated mark "
        "| half-budget mark | runs there | one run | best of two |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        two = _ms(r["best_of_two"]) if r["best_of_two"] else "-"
        print(
            f"| `{r['arm']}` | {r['runs']} | {_ms(r['final'])} | {_ms(r['validated'])} "
            f"| {r['half_mark']} | {r['half_runs']} | {_ms(r['single_at_half'])} | {two} |"
        )
    print()
    print("| arm | k runs | at mark | evaluations | best-validated of k |")
    print("|---|---:|---:|---:|---:|")
    for r in rows:
        for g in r["best_of_k"]:
            print(
                f"| `{r['arm']}` | {g['k']} | {g['mark']} | {g['k'] * g['mark']} "
                f"| {_ms(g['scores'])} |"
            )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


def _race_table(
    root: Path, arms: list[str] | None, k: int, race_at: int, final: int, out: Path | None
) -> int:
    """Races of k runs picked at race_at and continued to final, beside the better of two
    runs at final, from the marks on disk."""
    rows = []
    for arm_dir, runs in arm_marks(root, arms):
        race = race_of_k(runs, k, race_at, final)
        if not race:
            continue
        full = [r[final] for r in runs if final in r and len(r[final]) == 20]
        rows.append(
            {
                "arm": arm_dir.name,
                "runs": len(full),
                "k": k,
                "race_at": race_at,
                "final": final,
                "evaluations": k * race_at + final - race_at,
                "race": race,
                "best_of_two": best_of_two(runs, final),
                "one_run": [float(x.mean()) for x in full],
            }
        )
    if not rows:
        print(f"selection_from_marks: no {k} runs reach {race_at} and {final}", file=sys.stderr)
        return 2
    print(
        "| arm | runs | race of | picked at | continued to | evaluations | race (test half) "
        "| better of two at the same mark (2 x its evaluations) | one run |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| `{r['arm']}` | {r['runs']} | {k} | {race_at} | {final} | {r['evaluations']} "
            f"| {_ms(r['race'])} | {_ms(r['best_of_two'])} | {_ms(r['one_run'])} |"
        )
    if out:
        out.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
