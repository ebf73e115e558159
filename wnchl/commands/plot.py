"""``wnchl plot``: fitness curves of one or more runs, mean ± std over runs.

Runs are grouped by (task, task options, model, M_w, strategy) from their config; each
group is one curve (the mean over its runs, cut to its shortest run, which is said, with
a ± std band when there are several); a run given twice is refused. Fitness values of
different units (VSR: metres, the Ant: its progress reward, Gymnasium: the env's return)
never share an axis: each unit gets its own panel, labelled with it.
``--metric test`` plots the held-out test mean at each mark instead (runs trained with
``--test-every N``, and the learning study's: ``RUN/test_scores.jsonl``).
Portfolio directories (``wnchl train --portfolio K``, the recipes ``ant-fast-pair`` and
``ant-fast-race``) get one panel each: every search's held-out test curve against its
evaluations, each search's validation mean where the pick was made, and the picked
search's last score (``--metric`` and ``--x`` do not apply to them).
Needs matplotlib (``pip install 'wnchl[plot]'``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import WnchlError
from wnchl.outputs import check_output_file

METRICS = ("best_so_far", "best", "mean", "test")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="plot fitness curves of runs",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("runs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", default="fitness.png", help="image file (default fitness.png)")
    p.add_argument(
        "--metric",
        choices=METRICS,
        default="best_so_far",
        help="per-generation value to plot (default best_so_far), or test: the held-out "
        "test mean at each mark of a run trained with --test-every",
    )
    p.add_argument("--x", choices=("gen", "evaluations"), default="gen", help="x axis")
    p.add_argument("--title", help="figure title")
    p.set_defaults(func=run)


def fitness_unit(cfg: dict[str, Any]) -> str:
    """The fitness unit of a run's task; a task that cannot be built here (a plugin's, a
    gym env not installed) is a unit of its own, so it shares an axis with no other."""
    from wnchl.tasks.base import make_task

    try:
        kwargs = cfg.get("task_kwargs") or {}
        return make_task(cfg["task"], **(kwargs if isinstance(kwargs, dict) else {})).fitness_unit
    except WnchlError:
        return f"{cfg['task']} fitness"


def group_runs(runs: list[str], metric: str, x: str) -> dict[str, dict[str, Any]]:
    """{label: {"x": (T,), "mean": (T,), "std": (T,), "n": runs, "unit": fitness unit}},
    truncated to the shortest run."""
    from wnchl.train import CONFIG_JSON, read_log

    groups: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    units: dict[str, str] = {}
    _refuse_twice(runs)  # one run twice would be a band of "2 runs" with no spread
    for run in runs:
        cfg_path = Path(run) / CONFIG_JSON
        if not cfg_path.exists():
            raise WnchlError(f"{run}: not a run directory (no {CONFIG_JSON})")
        try:
            cfg: dict[str, Any] = json.loads(cfg_path.read_text(encoding="utf-8"))
            model = cfg["model"] + (f" mw={cfg['mw']}" if cfg.get("mw") else "")
            label = f"{cfg['task']} {model} {cfg['es']}"
            # ES1 settings that change what a run is (its search, or the solution tested).
            label += "-reeval" if cfg.get("elite_reeval") else ""
            label += "-mean" if cfg.get("recommend") == "mean" else ""
            options = cfg.get("task_kwargs") or {}
            if options:  # runs on other episodes or nets are not one curve
                label += " (" + ", ".join(f"{k}={v}" for k, v in sorted(options.items())) + ")"
        except (ValueError, KeyError, TypeError) as exc:
            raise WnchlError(f"{cfg_path}: not a run config ({type(exc).__name__})") from None
        if metric == "test":
            xs, ys = _test_curve(run, x)
            if label in groups:  # one curve needs the same marks (the shortest run's)
                first = groups[label][0][0]
                n = min(len(first), len(xs))
                if x == "evaluations" and not np.array_equal(first[:n], xs[:n]):
                    raise WnchlError(f"{run}: tested at other marks than {label}'s other runs")
        else:
            log = read_log(run)
            if not log:
                raise WnchlError(f"{run}: the log is empty")
            xs = _column(log, x, run)
            ys = _column(log, metric, run)
        groups.setdefault(label, []).append((xs, ys))
        units.setdefault(label, fitness_unit(cfg))
    out = {}
    for label, curves in groups.items():
        t = min(len(c[1]) for c in curves)
        ys = np.stack([c[1][:t] for c in curves])
        longest = max(len(c[1]) for c in curves)
        if longest > t:
            print(f"note: {label}: cut to its shortest run's {t} points (longest {longest})")
        out[label] = {
            "x": curves[0][0][:t],
            "mean": ys.mean(axis=0),
            "std": ys.std(axis=0),
            "n": np.array(len(curves)),
            "unit": units[label],
        }
    return out


def check_image_format(fig: Any, out: Path) -> None:
    """A one-line error when ``out``'s suffix is no format the figure can be saved as."""
    formats = fig.canvas.get_supported_filetypes()
    if out.suffix[1:].lower() not in formats:
        raise WnchlError(
            f"--out {out}: unknown image format {out.suffix or '(none)'!r} "
            f"(supported: {', '.join(sorted(formats))})"
        )


def _refuse_twice(runs: list[str]) -> None:
    seen: dict[Path, str] = {}
    for run in runs:
        real = Path(run).resolve()
        if real in seen:
            raise WnchlError(f"{run}: given twice (also as {seen[real]})")
        seen[real] = run


def _portfolios(runs: list[str]) -> bool:
    """True when every directory is a portfolio's, False when none is; a mix is an error,
    as is a directory given twice."""
    from wnchl.portfolio import is_portfolio

    _refuse_twice(runs)
    kinds = {is_portfolio(r) for r in runs}
    if len(kinds) > 1:
        raise WnchlError(
            "portfolio directories are drawn one panel each, runs as curves: give either "
            "portfolios or runs, not both"
        )
    return kinds == {True}


def _test_curve(run: str, x: str) -> tuple[np.ndarray, np.ndarray]:
    """(x, held-out test mean) at each of the run's marks; x is the mark (evaluations)
    or the generation the mark's solution came from."""
    from wnchl.heldout import SCORES, read_scores

    scores = read_scores(Path(run))
    if not scores:
        raise WnchlError(
            f"{run}: no held-out test scores ({SCORES}); train with --test-every N, "
            "or plot another --metric"
        )
    marks = sorted(scores)
    xs = [m if x == "evaluations" else scores[m]["generation"] for m in marks]
    return np.array(xs, dtype=float), np.array([scores[m]["mean"] for m in marks])


def _column(log: list[dict[str, Any]], key: str, run: str) -> np.ndarray:
    """One number per generation; a record without it is an error naming the line."""
    for i, r in enumerate(log):
        v = r.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise WnchlError(
                f"{Path(run) / 'log.jsonl'}, line {i + 1}: no number {key!r} "
                f"(got {v!r}); plot another --metric or --x"
            )
    return np.array([r[key] for r in log], dtype=float)


def run(args: argparse.Namespace) -> int:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise WnchlError("plotting needs matplotlib: pip install 'wnchl[plot]'") from None
    from wnchl.tasks.base import fitness_label

    out = check_output_file(args.out, "--out")
    if _portfolios(args.runs):
        from wnchl.commands.plot_portfolio import figure

        print(figure(args.runs, out, args.title))
        return 0
    try:
        groups = group_runs(args.runs, args.metric, args.x)
    except BaseException:
        plt.close("all")
        raise
    units = list(dict.fromkeys(g["unit"] for g in groups.values()))
    fig, axes = plt.subplots(1, len(units), figsize=(6.4 * len(units), 4.0), dpi=120, squeeze=False)
    try:
        check_image_format(fig, out)
    except WnchlError:
        plt.close(fig)
        raise
    from matplotlib.ticker import MaxNLocator

    for ax, unit in zip(axes[0], units, strict=True):
        for label, g in groups.items():
            if g["unit"] != unit:
                continue
            n = int(g["n"])
            (line,) = ax.plot(g["x"], g["mean"], label=f"{label} (n={n})")
            if n > 1:
                ax.fill_between(
                    g["x"],
                    g["mean"] - g["std"],
                    g["mean"] + g["std"],
                    color=line.get_color(),
                    alpha=0.2,
                    linewidth=0,
                )
        ax.set_xlabel("generation" if args.x == "gen" else "evaluations (episodes)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # no "generation 0.25"
        what = "held-out test mean" if args.metric == "test" else args.metric.replace("_", " ")
        ax.set_ylabel(f"{what}: {fitness_label(unit)}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    if args.title:
        fig.suptitle(args.title)
    fig.tight_layout()
    fig.savefig(args.out)
    plt.close(fig)
    split = f"; one panel per fitness unit ({', '.join(units)})" if len(units) > 1 else ""
    print(f"wrote {args.out} ({len(groups)} curve(s) from {len(args.runs)} run(s){split})")
    return 0
