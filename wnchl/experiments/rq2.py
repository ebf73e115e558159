"""RQ2: does WNcHL (no stored weights) perform like NcHL?

1. Train NcHL with W0 = 0 (ES1) on ant-medium / ant-high.
2. Convert each best NcHL policy to WNcHL for every M_w in the budget's grid and
   score it: performance ratio F_WNcHL / F_NcHL and memory ratio M_w·N / W
   against M_w (the paper's Fig. "approxTrend").
3. Train WNcHL with M_w = 2 directly (ES1) and compare its test scores with NcHL's
   (Mann-Whitney U; the paper: p = 0.009 / 0.008, F_ratio 0.14 -> 0.83 / 0.11 -> 0.64).

Output in ``OUT/rq2/``: ``rq2.md``, ``rq2.json``, ``rq2_approx_trend.png``,
``rq2_fitness_trend.png``, ``rq2_boxes.png``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wnchl.experiments import plots
from wnchl.experiments.common import (
    ANT_TASKS,
    Budget,
    Execution,
    curves,
    ensure_run,
    fmt,
    md_table,
    read_json,
    score_policy,
    train_values,
    write_json,
    write_report,
)
from wnchl.experiments.stats import mannwhitneyu, mean_std
from wnchl.tasks.base import fitness_label

if TYPE_CHECKING:
    from wnchl.policy import Policy


@dataclass(frozen=True)
class Settings:
    tasks: tuple[str, ...] = ANT_TASKS
    es: str = "es1"  # the paper switched to ES1 for RQ2 (12.5x smaller population)
    w0: str = "zeros"  # NcHL starts from W = 0, like WNcHL by construction
    mw_direct: int = 2
    direct: bool = True  # also train WNcHL directly (step 3)


def _scores(policy: Policy, task: str, budget: Budget, ex: Execution) -> np.ndarray:
    """RQ2's test scores: budget.rq2_test rollouts at the RQ2 episode limit."""
    from dataclasses import replace

    return score_policy(
        policy, task, replace(budget, ant_test=budget.rq2_test), ex, max_steps=budget.rq2_steps
    )


def convert_curve(run_dir: Path, task: str, budget: Budget, ex: Execution) -> dict[str, Any]:
    """F_NcHL and F_WNcHL(M_w) of one run's best policy (cached in the run directory)."""
    import wnchl

    spec = {"mw": list(budget.mw_grid), "episodes": budget.rq2_test, "steps": budget.rq2_steps}
    cache = Path(run_dir) / "rq2_conversion.json"
    if cache.exists() and read_json(cache).get("spec") == spec:
        return read_json(cache)
    pol = wnchl.load_policy(Path(run_dir) / "best.policy")
    f_nchl = _scores(pol, task, budget, ex)
    f_w = [_scores(pol.with_model("wnchl", mw=mw), task, budget, ex) for mw in budget.mw_grid]
    out = {"spec": spec, "nchl": f_nchl.tolist(), "wnchl": [f.tolist() for f in f_w]}
    write_json(cache, out)
    return out


def run_values(
    budget: Budget, settings: Settings, task: str, model: str, seed: int
) -> dict[str, Any]:
    """NcHL (W0 = 0) or WNcHL (M_w = ``mw_direct``) on ``task``, RQ2's episode length."""
    mw = settings.mw_direct if model == "wnchl" else None
    w0 = settings.w0 if model == "nchl" else "zeros"
    return train_values(
        budget, task, model, settings.es, seed=seed, mw=mw, w0=w0, max_steps=budget.rq2_steps
    )


def planned_runs(budget: Budget, settings: Settings) -> list[dict[str, Any]]:
    models = ("nchl", "wnchl") if settings.direct else ("nchl",)
    return [
        run_values(budget, settings, task, model, k)
        for task in settings.tasks
        for model in models
        for k in range(budget.runs)
    ]


def run(budget: Budget, out: Path, ex: Execution, settings: Settings = Settings()) -> Path:
    """Run RQ2 at ``budget`` into ``out``; returns the report path."""
    import wnchl

    t0 = time.perf_counter()
    out = Path(out)
    res_dir = out / "rq2"
    ex.say(f"RQ2 ({budget.describe()})")
    ex.plan(planned_runs(budget, settings), "rq2 training")
    results: dict[str, Any] = {"budget": budget.__dict__, "tasks": {}}
    trend_panels, curve_panels, box_groups, pvals = {}, {}, {}, {}
    rows, direct_rows = [], []
    for task in settings.tasks:
        sizes = wnchl.make_task(task).sizes
        net = wnchl.nets.Net(sizes)
        n, w = net.n_neurons, net.n_synapses
        nchl_dirs = [
            ensure_run(run_values(budget, settings, task, "nchl", k), out, ex)
            for k in range(budget.runs)
        ]
        conv = [convert_curve(d, task, budget, ex) for d in nchl_dirs]
        f_nchl = np.array([np.mean(c["nchl"]) for c in conv])
        f_w = np.array([[np.mean(v) for v in c["wnchl"]] for c in conv])  # (runs, |grid|)
        # A ratio is only meaningful against a policy that walks forward.
        ratio = np.where(
            f_nchl[:, None] > 0, f_w / np.where(f_nchl > 0, f_nchl, 1)[:, None], np.nan
        )
        mem_ratio = [mw * n / w for mw in budget.mw_grid]
        trend_panels[task] = {"mw": list(budget.mw_grid), "ratio": ratio, "memory_ratio": mem_ratio}
        task_res: dict[str, Any] = {
            "neurons": n,
            "synapses": w,
            "mw": list(budget.mw_grid),
            "f_nchl": f_nchl.tolist(),
            "f_wnchl": f_w.tolist(),
            "ratio": ratio.tolist(),
            "memory_ratio": mem_ratio,
            "runs": [str(d) for d in nchl_dirs],
        }
        for j, mw in enumerate(budget.mw_grid):
            m, s = np.nanmean(ratio[:, j]), np.nanstd(ratio[:, j])
            rows.append(
                [task, mw, float(np.mean(f_w[:, j])), float(m), float(s), float(mem_ratio[j])]
            )
        curve_panels[task] = {"NcHL": curves(nchl_dirs)}
        if settings.direct:
            wd = [
                ensure_run(run_values(budget, settings, task, "wnchl", k), out, ex)
                for k in range(budget.runs)
            ]
            f_direct = np.array(
                [
                    np.mean(_scores(wnchl.load_policy(d / "best.policy"), task, budget, ex))
                    for d in wd
                ]
            )
            curve_panels[task]["WNcHL"] = curves(wd)
            j2 = (
                list(budget.mw_grid).index(settings.mw_direct)
                if (settings.mw_direct in budget.mw_grid)
                else None
            )
            mwu = mannwhitneyu(f_nchl, f_direct)
            mn, sn = mean_std(f_nchl)
            md, sd = mean_std(f_direct)
            # Both as a ratio of means over runs: the directly trained runs are not paired
            # with the NcHL runs, so a per-run ratio exists only for the converted ones.
            conv_ratio = (
                float(np.mean(f_w[:, j2]) / mn) if j2 is not None and mn > 0 else float("nan")
            )
            direct_ratio = md / mn if mn > 0 else float("nan")
            box_groups[task] = {"NcHL": f_nchl, "WNcHL": f_direct}
            pvals[task] = mwu.pvalue
            direct_rows.append(
                [
                    task,
                    f"{fmt(mn)} ± {fmt(sn)}",
                    f"{fmt(md)} ± {fmt(sd)}",
                    conv_ratio,
                    direct_ratio,
                    mwu.pvalue,
                    mwu.method,
                ]
            )
            task_res.update(
                f_wnchl_direct=f_direct.tolist(),
                mwu_p=mwu.pvalue,
                mwu_u=mwu.statistic,
                ratio_converted=conv_ratio,
                ratio_direct=direct_ratio,
                direct_runs=[str(d) for d in wd],
            )
        results["tasks"][task] = task_res
    write_json(res_dir / "rq2.json", results)
    plots.approx_trend(trend_panels, res_dir / "rq2_approx_trend.png")
    plots.curve_grid(
        curve_panels,
        res_dir / "rq2_fitness_trend.png",
        ylabel=f"best so far: {fitness_label('progress')}",
        title=f"RQ2: best fitness in training (W0 = 0, {settings.es})",
    )
    sections = [
        "## NcHL -> WNcHL conversion (performance and memory ratio vs M_w)",
        "",
        f"Mean over {budget.runs} runs; each F is the mean of {budget.rq2_test} rollouts "
        f"of at most {budget.rq2_steps} steps. Ratios are NaN for runs whose NcHL policy "
        "does not walk forward (F_NcHL <= 0).",
        "",
        md_table(["task", "M_w", "F_WNcHL", "F ratio", "± std", "memory ratio M_w·N/W"], rows),
        "![approx trend](rq2_approx_trend.png)",
        "",
    ]
    if settings.direct:
        plots.boxes(
            box_groups,
            pvals,
            res_dir / "rq2_boxes.png",
            ylabel=f"test score: {fitness_label('progress')}",
            ptitle="MWU p",
            title=f"RQ2: NcHL vs WNcHL (M_w = {settings.mw_direct}) test scores",
        )
        sections += [
            f"## WNcHL trained directly with M_w = {settings.mw_direct}",
            "",
            "F ratios are ratios of means over runs (F_WNcHL mean / F_NcHL mean), for the "
            "converted and the directly trained WNcHL alike.",
            "",
            md_table(
                [
                    "task",
                    "F NcHL",
                    "F WNcHL",
                    "F ratio converted",
                    "F ratio trained",
                    "Mann-Whitney p",
                    "method",
                ],
                direct_rows,
            ),
            "![fitness trend](rq2_fitness_trend.png) ![boxes](rq2_boxes.png)",
            "",
        ]
    return write_report(
        res_dir / "rq2.md", "RQ2: WNcHL vs NcHL", budget, sections, time.perf_counter() - t0
    )
