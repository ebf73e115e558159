"""``wnchl experiment learning --stage rq2``: the paper's RQ2 over the study's runs.

For each Ant task and arm of the learning study, at each report mark (5k / 10k / 25k
evaluations) its runs reached, three scores on the study's held-out test episodes:

- F NcHL: each NcHL run's recommended solution at the mark (its test score);
- F converted: that same solution run as WNcHL with M_w = 2 (scored here once per run
  and mark, cached in ``RUN/converted.json``);
- F trained: each run of WNcHL M_w = 2 trained with the same arm (its test score).

The F ratios are ratios of means over runs, as the paper's (and ``wnchl experiment
rq2``'s): the directly trained runs are not paired with the NcHL runs. A Mann-Whitney
U test compares the NcHL runs' scores with the trained WNcHL runs'. Nothing is trained
here: the stage scores what the screen, confirm and transfer stages left on disk, so
its table grows as they do. Writes ``OUT/rq2.md`` / ``rq2.json`` / ``rq2.png``.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import WnchlError
from wnchl.experiments.learning import (
    ARMS,
    STAGES,
    Execution,
    RunSpec,
    StudyBudget,
    parse_arm,
    reported_specs,
)
from wnchl.experiments.marks import HeldOut, heldout_task, read_scores, solution_at
from wnchl.fileio import atomic_write

MW = 2  # the paper's RQ2 window
CONVERTED = "converted.json"
# The paper's F ratios (converted, trained directly): ES1, W0 = 0, 10 runs, 20 000 evaluations.
PAPER_RATIOS = {"ant-medium": (0.14, 0.83), "ant-high": (0.11, 0.64)}


def study_runs(out: Path, budget: StudyBudget) -> list[RunSpec]:
    """The study's Ant runs of NcHL and of WNcHL M_w = 2: those its stage reports list,
    and those of a named arm found on disk (a stage under way has not reported yet)."""
    found: dict[Path, RunSpec] = {}
    for stage in STAGES:
        for s in reported_specs(stage, out, budget):
            found.setdefault(s.run_dir(out), s)
    for seed_dir in sorted(Path(out).glob("runs/ant-*/*/*/seed*")):
        task, net, key = seed_dir.parts[-4:-1]
        m = re.fullmatch(r"seed(\d+)", seed_dir.name)
        if seed_dir in found or m is None or key not in ARMS or net not in ("nchl", f"wnchl{MW}"):
            continue
        model, mw = ("nchl", None) if net == "nchl" else ("wnchl", MW)
        seed = int(m.group(1))
        found[seed_dir] = RunSpec(task, model, mw, parse_arm(key), seed, 0)
    return [
        s
        for s in found.values()
        if s.task.startswith("ant") and (s.model, s.mw) in (("nchl", None), ("wnchl", MW))
    ]


def _content_digest(path: Path) -> str:
    """A policy file's content (rules and metadata), not its bytes: npz archives carry
    the time they were written."""
    from wnchl.policyfile import read_policy_file

    meta, rules = read_policy_file(path)
    h = hashlib.sha256(json.dumps(meta, sort_keys=True).encode())
    h.update(np.ascontiguousarray(rules, dtype=np.float64).tobytes())
    return h.hexdigest()


def converted_scores(
    run_dir: Path,
    mark: int,
    test: HeldOut,
    *,
    workers: int = 1,
    evaluate: bool = True,
    say: Callable[[str], None] | None = None,
) -> dict[str, Any] | None:
    """The NcHL run's solution at ``mark`` run as WNcHL M_w = 2 on the held-out episodes:
    from the run's cache, else scored now (unless not ``evaluate``; ``say`` gets a line
    when it is). None when the run kept no solution for that mark."""
    cache = Path(run_dir) / CONVERTED
    try:
        data = json.loads(cache.read_text()) if cache.exists() else {}
    except ValueError:
        data = {}  # a damaged cache is scored again, never trusted
    key = f"{int(mark)}:mw{MW}"
    rec = data.get(key)
    path = solution_at(run_dir, mark)  # checked against the mark's test record
    digest = None if path is None else _content_digest(path)
    if (
        rec
        and rec["episodes"] == test.episodes
        and rec["max_steps"] == test.max_steps
        and digest in (None, rec.get("sha256"))  # the very solution it converted
    ):
        return rec
    if not evaluate or path is None:
        return None
    import wnchl
    from wnchl.evaluate import evaluate_policy

    policy = wnchl.load_policy(path)
    if policy.model != "nchl" or policy.task is None:
        raise WnchlError(f"{path}: not an NcHL policy of a task ({policy.model})")
    task, seeds = heldout_task(policy.task, dict(policy.meta.get("task_kwargs", {})), test)
    s = evaluate_policy(
        policy.with_model("wnchl", mw=MW),
        task,
        seeds,
        workers=min(workers, len(seeds)),
        max_steps=test.max_steps,
    )
    rec = {
        "mark": int(mark),
        "mw": MW,
        "episodes": len(seeds),
        "max_steps": test.max_steps,
        "w0": policy.w0,
        "solution": path.name,
        "sha256": digest,
        "nchl_mean": policy.meta.get("test_mean"),
        "scores": [float(v) for v in s],
        "mean": float(s.mean()),
        "std": float(s.std()),
    }
    data[key] = rec
    atomic_write(cache, (json.dumps(data, indent=1, sort_keys=True) + "\n").encode())
    if say is not None:
        say(f"rq2 {run_dir} @ {mark}: as WNcHL M_w = {MW} {rec['mean']:.1f} ± {rec['std']:.1f}")
    return rec


def _ratio(num: Sequence[float], den: Sequence[float]) -> float | None:
    """Ratio of means over runs; None (JSON null) without runs or against an NcHL that
    does not walk forward."""
    if not num or not den or np.mean(den) <= 0:
        return None
    return float(np.mean(num) / np.mean(den))


def tabulate(
    out: Path,
    budget: StudyBudget,
    *,
    arms: Sequence[str] | None = None,
    tasks: Sequence[str] | None = None,
    workers: int = 1,
    evaluate: bool = True,
    say: Callable[[str], None] = print,
) -> list[dict[str, Any]]:
    """One row per (task, arm, report mark) with NcHL or WNcHL runs there."""
    from wnchl.experiments.stats import mannwhitneyu

    specs = study_runs(out, budget)
    if arms:
        specs = [s for s in specs if s.arm.name in arms]
    if tasks:
        specs = [s for s in specs if s.task in tasks]
    groups: dict[tuple[str, str], list[RunSpec]] = {}
    for s in sorted(specs, key=lambda s: (s.task, s.arm.name, s.model, s.seed)):
        groups.setdefault((s.task, s.arm.name), []).append(s)
    rows = []
    for (task, arm), runs in groups.items():
        for mark in budget.report_marks:
            nchl, direct, missing = [], [], []
            for s in runs:
                rec = read_scores(s.run_dir(out)).get(mark)
                if rec is None:
                    continue
                run = dict(seed=s.seed, evaluations=rec["evaluations"], mean=rec["mean"])
                if s.model == "wnchl":
                    direct.append(run)
                    continue
                c = converted_scores(
                    s.run_dir(out), mark, budget.test, workers=workers, evaluate=evaluate, say=say
                )
                if c is None:
                    missing.append(s.seed)
                conv_mean = None if c is None else c["mean"]
                nchl.append({**run, "converted": conv_mean, "w0": None if c is None else c["w0"]})
            if not nchl and not direct:
                continue
            f_n = [r["mean"] for r in nchl]
            f_d = [r["mean"] for r in direct]
            # The converted ratio pairs each conversion with its own run's NcHL score.
            paired = [r for r in nchl if r["converted"] is not None]
            conv = [r["converted"] for r in paired]
            mwu = mannwhitneyu(f_n, f_d) if f_n and f_d else None
            rows.append(
                dict(
                    task=task,
                    arm=arm,
                    mark=mark,
                    nchl=nchl,
                    trained=direct,
                    unconverted=missing,
                    ratio_converted=_ratio(conv, [r["mean"] for r in paired]),
                    ratio_trained=_ratio(f_d, f_n),
                    mwu_p=None if mwu is None else mwu.pvalue,
                    mwu_method=None if mwu is None else mwu.method,
                    paper=PAPER_RATIOS.get(task),
                )
            )
    return rows


def _ms(values: Sequence[float]) -> str:
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.0f} (1 run)"
    return f"{np.mean(values):.0f} ± {np.std(values):.0f}"


def _num(v: float | None, digits: int = 2) -> str:
    return "-" if v is None or math.isnan(v) else f"{v:.{digits}f}"


def write_report(rows: Sequence[dict[str, Any]], out: Path, budget: StudyBudget) -> Path:
    """``OUT/rq2.md`` / ``.json`` / ``.png`` from :func:`tabulate`'s rows."""
    head = "| task | arm | mark | NcHL runs | F NcHL | F converted | ratio converted "
    head += "| WNcHL runs | F trained | ratio trained | MWU p | paper (conv. / trained) |"
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    per_run = ["| task | arm | mark | run | evaluations | F NcHL | F as WNcHL M_w = 2 |"]
    per_run.append("|---|---|---:|---|---:|---:|---:|")
    for r in rows:
        f_n = [x["mean"] for x in r["nchl"]]
        f_c = [x["converted"] for x in r["nchl"] if x["converted"] is not None]
        f_d = [x["mean"] for x in r["trained"]]
        paper = r["paper"]
        lines.append(
            f"| {r['task']} | `{r['arm']}` | {r['mark']} | {len(f_n)} | {_ms(f_n)} | "
            f"{_ms(f_c)} | {_num(r['ratio_converted'])} | {len(f_d)} | {_ms(f_d)} | "
            f"{_num(r['ratio_trained'])} | {_num(r['mwu_p'], 3)} | "
            + (f"{paper[0]:.2f} / {paper[1]:.2f} |" if paper else "- |")
        )
        for x in r["nchl"]:
            per_run.append(
                f"| {r['task']} | `{r['arm']}` | {r['mark']} | NcHL seed{x['seed']} | "
                f"{x['evaluations']} | {x['mean']:.1f} | "
                + ("-" if x["converted"] is None else f"{x['converted']:.1f}")
                + " |"
            )
        for x in r["trained"]:
            per_run.append(
                f"| {r['task']} | `{r['arm']}` | {r['mark']} | WNcHL M_w = {MW} "
                f"seed{x['seed']} | {x['evaluations']} | | {x['mean']:.1f} |"
            )
    notes = []
    if any(x["w0"] not in (None, "zeros") for r in rows for x in r["nchl"]):
        notes.append(
            "Some NcHL runs start from random weights (W0 ≠ 0): their conversion drops W0, "
            "as WNcHL's weights start at 0 by definition."
        )
    if any(r["unconverted"] for r in rows):
        notes.append(
            "F converted -: the run kept no solution at that mark (scored before runs kept "
            "their marks' solutions), or `--report-only` found no conversion scored yet; the "
            "converted ratio is over the runs converted."
        )
    text = [
        f"# Learning study: RQ2, WNcHL M_w = {MW} against NcHL (budget {budget.name})",
        "",
        f"F = mean progress over the study's {budget.test.episodes} held-out test episodes; "
        "per column, mean ± std over runs. F converted: each NcHL run's solution at the "
        f"mark run as WNcHL with M_w = {MW}. F trained: WNcHL M_w = {MW} trained with the "
        "same arm. Ratios are ratios of means over runs, as the paper's; MWU p: "
        "Mann-Whitney U test of the NcHL runs against the trained WNcHL runs (p < 0.05 "
        "shows a difference; with few runs it cannot). The paper's ratios: ES1, W0 = 0, "
        "10 runs of 20 000 evaluations.",
        "",
        *lines,
        "",
        *per_run,
        "",
        *notes,
        "" if notes else "",
        "![RQ2 over the study's runs](rq2.png)",
        "",
    ]
    path = Path(out) / "rq2.md"
    path.write_text("\n".join(text))
    (Path(out) / "rq2.json").write_text(
        json.dumps({"budget": budget.name, "mw": MW, "rows": list(rows)}, indent=1) + "\n"
    )
    groups, pvalues = {}, {}
    for r in rows:
        mark = f"{r['mark'] / 1000:g}k" if r["mark"] >= 1000 else str(r["mark"])
        name = f"{r['task']}\n{r['arm']}\n@ {mark}"  # a line each: narrow groups do not overlap
        models = {
            "NcHL": [x["mean"] for x in r["nchl"]],
            "WNcHL converted": [x["converted"] for x in r["nchl"] if x["converted"] is not None],
            "WNcHL trained": [x["mean"] for x in r["trained"]],
        }
        groups[name] = {k: v for k, v in models.items() if v}
        pvalues[name] = r["mwu_p"]
    if groups:
        try:
            from wnchl.experiments.plots import boxes

            boxes(
                groups,
                pvalues,
                Path(out) / "rq2.png",
                ylabel="test score (mean progress)",
                ptitle="MWU p",
                title=f"RQ2 at the study's budget: NcHL vs WNcHL (M_w = {MW})",
            )
        except WnchlError as exc:  # no matplotlib: the tables are still written
            print(f"no figure: {exc}")
    return path


def run(
    budget: StudyBudget,
    out: Path,
    ex: Execution,
    *,
    arms: Sequence[str] | None = None,
    tasks: Sequence[str] | None = None,
    report_only: bool = False,
) -> Path:
    """Score the conversions not cached yet (unless ``report_only``) and write the report."""
    rows = tabulate(
        out,
        budget,
        arms=arms,
        tasks=tasks,
        workers=ex.workers,
        evaluate=not report_only,
        say=ex.say,
    )
    if not rows:
        raise WnchlError(
            f"{out}: no Ant run of NcHL or WNcHL M_w = {MW} with a test score at "
            f"{', '.join(map(str, budget.report_marks))} evaluations: run the study's stages first"
        )
    return write_report(rows, out, budget)
