"""RQ1: does NcHL perform like HL, with 3-100x fewer parameters to optimize?

1. For every task, train HL and NcHL ``budget.runs`` times with W0 ~ U(-0.1, 0.1):
   ES1 on the six VSR configurations, ES2 on ant-medium / ant-high (the paper's split).
2. Score each run's best policy: VSR on the validation terrains, Ant as the mean of
   ``budget.ant_test`` rollouts (the paper: 100).
3. TOST equivalence of the HL and NcHL scores, bound 10 % of their pooled mean
   (H0 = not equivalent: p < 0.05 shows equivalence).

Output in ``OUT/rq1/``: ``rq1.md``, ``rq1.json``, ``rq1_{vsr,ant}_curves.png``,
``rq1_{vsr,ant}_boxes.png``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import WnchlError
from wnchl.experiments import plots
from wnchl.experiments.common import (
    ANT_TASKS,
    VSR_TASKS,
    Budget,
    Execution,
    curves,
    ensure_run,
    fmt,
    md_table,
    test_score,
    train_values,
    write_json,
    write_report,
)
from wnchl.experiments.stats import mannwhitneyu, mean_std, tost_relative
from wnchl.tasks.base import fitness_label

# The paper's TOST p-values (Figs. rq1-bp-vsr / rq1-bp-ant), for the report.
PAPER_TOST = {
    "vsr-worm-low": 0.39,
    "vsr-worm-medium": 0.07,
    "vsr-worm-high": 0.20,
    "vsr-biped-low": 0.79,
    "vsr-biped-medium": 0.30,
    "vsr-biped-high": 0.96,
    "ant-medium": 0.26,
    "ant-high": 0.66,
}
PAPER_ANT_NCHL = {"ant-medium": "1148 ± 98", "ant-high": "1216 ± 149"}
UNITS = {"vsr": "m", "ant": "progress"}  # Task.fitness_unit of each kind of task


@dataclass(frozen=True)
class Settings:
    tasks: tuple[str, ...] = VSR_TASKS + ANT_TASKS
    vsr_es: str = "es1"
    ant_es: str = "es2"
    w0: str = "uniform"  # U(-0.1, 0.1) in RQ1 / RQ3
    bound: float = 0.1  # TOST bound, fraction of the pooled mean


def run_values(
    budget: Budget, settings: Settings, task: str, model: str, seed: int
) -> dict[str, Any]:
    """The training run of ``model`` on ``task`` with ``seed`` (ES1 on VSR, ES2 on the Ant)."""
    es = settings.vsr_es if task.startswith("vsr") else settings.ant_es
    return train_values(budget, task, model, es, seed=seed, w0=settings.w0)


def planned_runs(budget: Budget, settings: Settings) -> list[dict[str, Any]]:
    return [
        run_values(budget, settings, task, model, k)
        for task in settings.tasks
        for model in ("hl", "nchl")
        for k in range(budget.runs)
    ]


def run(budget: Budget, out: Path, ex: Execution, settings: Settings = Settings()) -> Path:
    """Run RQ1 at ``budget`` into ``out``; returns the report path."""
    t0 = time.perf_counter()
    res_dir = Path(out) / "rq1"
    ex.say(f"RQ1 ({budget.describe()})")
    ex.plan(planned_runs(budget, settings), "rq1 training")
    results: dict[str, Any] = {"budget": budget.__dict__, "tasks": {}}
    panels: dict[str, dict[str, dict[str, np.ndarray]]] = {"vsr": {}, "ant": {}}
    groups: dict[str, dict[str, dict[str, np.ndarray]]] = {"vsr": {}, "ant": {}}
    pvals: dict[str, dict[str, float | None]] = {"vsr": {}, "ant": {}}
    rows = []
    for task in settings.tasks:
        kind = "vsr" if task.startswith("vsr") else "ant"
        es = settings.vsr_es if kind == "vsr" else settings.ant_es
        scores, task_curves, dirs_out = {}, {}, {}
        for model, label in (("hl", "HL"), ("nchl", "NcHL")):
            dirs = [
                ensure_run(run_values(budget, settings, task, model, k), out, ex)
                for k in range(budget.runs)
            ]
            task_curves[label] = curves(dirs)
            scores[label] = np.array([test_score(d, task, budget, ex) for d in dirs])
            dirs_out[label] = [str(d) for d in dirs]
        try:
            tr = tost_relative(scores["HL"], scores["NcHL"], settings.bound)
            p_tost, bound = tr.pvalue, tr.bound
        except WnchlError:  # a zero pooled mean or < 2 runs: no test
            p_tost, bound = None, None
        p_mwu = mannwhitneyu(scores["HL"], scores["NcHL"]).pvalue
        name = task.replace("vsr-", "")
        panels[kind][name] = task_curves
        groups[kind][name] = scores
        pvals[kind][name] = p_tost
        (mh, sh), (mn, sn) = mean_std(scores["HL"]), mean_std(scores["NcHL"])
        rows.append(
            [
                task,
                es,
                f"{fmt(mh)} ± {fmt(sh)}",
                f"{fmt(mn)} ± {fmt(sn)}",
                fmt(bound) if bound is not None else "-",
                fmt(p_tost) if p_tost is not None else "-",
                fmt(p_mwu),
                PAPER_TOST[task],
                PAPER_ANT_NCHL.get(task, "-"),
            ]
        )
        results["tasks"][task] = {
            "es": es,
            "scores": {k: v.tolist() for k, v in scores.items()},
            "tost_p": p_tost,
            "tost_bound": bound,
            "mwu_p": p_mwu,
            "runs": dirs_out,
            "final_best_so_far": {k: v[:, -1].tolist() for k, v in task_curves.items()},
        }
    write_json(res_dir / "rq1.json", results)
    figs = []
    for kind, title in (("vsr", "VSR (ES1)"), ("ant", "Ant (ES2)")):
        if not panels[kind]:
            continue
        unit = fitness_label(UNITS[kind])
        figs.append(
            plots.curve_grid(
                panels[kind],
                res_dir / f"rq1_{kind}_curves.png",
                ylabel=f"best so far: {unit}",
                title=f"RQ1 {title}: best fitness in training, mean ± std over {budget.runs} runs",
            ).name
        )
        figs.append(
            plots.boxes(
                groups[kind],
                pvals[kind],
                res_dir / f"rq1_{kind}_boxes.png",
                ylabel=f"test score: {unit}",
                ptitle="TOST p",
                title=f"RQ1 {title}: test scores of the best policies",
            ).name
        )
    sections = [
        "## Test scores of the best policies (mean ± std over runs)",
        "",
        "VSR: displacement (m) on the validation terrains; Ant: mean progress over the test "
        "rollouts. TOST: H0 = the means differ by more than the bound (10 % of the pooled "
        "mean), so p < 0.05 shows equivalence; the paper reports p > 0.05 everywhere.",
        "",
        md_table(
            [
                "task",
                "ES",
                "HL",
                "NcHL",
                "TOST bound",
                "TOST p",
                "MWU p",
                "paper TOST p",
                "paper NcHL",
            ],
            rows,
        ),
        *(f"![{f}]({f})" for f in figs),
        "",
    ]
    return write_report(
        res_dir / "rq1.md", "RQ1: NcHL vs HL", budget, sections, time.perf_counter() - t0
    )
