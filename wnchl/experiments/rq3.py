"""RQ3: do HL and NcHL solutions behave alike? PCA trajectories on the Ant.

1. Train HL and NcHL with ES2, W0 ~ U(-0.1, 0.1) (the RQ1 Ant runs; reused when RQ1
   ran into the same OUT), and draw HL-Random / NcHL-Random policies (every rule
   parameter, η included, U(-1, 1)).
2. Record ``pca_rollouts`` rollouts of each policy: per step the observation
   (28), the last layer's pre-activations (8) and post-activations (8).
3. Per layer, fit one 2-D PCA on the points of all four models together (shared
   axes), project every trajectory, and average the projections per step over the
   trajectories of each model (a trajectory that ended early stops contributing).

Output in ``OUT/rq3/``: ``rq3.md``, ``rq3.json``, ``rq3_pca_<task>.png``.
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
    ensure_run,
    md_table,
    train_values,
    write_json,
    write_report,
)

if TYPE_CHECKING:
    from wnchl.policy import Policy
    from wnchl.tasks.base import Task

LAYERS = ("Input", "Pre-synaptic last layer", "Post-synaptic last layer")
MODELS = ("HL", "NcHL", "HL-Random", "NcHL-Random")


@dataclass(frozen=True)
class Settings:
    tasks: tuple[str, ...] = ANT_TASKS
    es: str = "es2"  # the RQ1 Ant setting
    w0: str = "uniform"  # U(-0.1, 0.1), as in RQ1 / RQ3
    rollout_seed: int = 777  # base seed of the recorded rollouts
    random_seed: int = 2024  # base seed of the random baselines


def random_policy(model: str, task: Task, seed: int) -> Policy:
    """HL-Random / NcHL-Random: every rule parameter (η too) U(-1, 1), W0 uniform."""
    import wnchl
    from wnchl.nets import Net

    net = Net(task.sizes)
    rows = net.n_synapses if model == "hl" else net.n_neurons
    rules = np.random.default_rng(seed).uniform(-1.0, 1.0, (rows, 5))
    return wnchl.make_policy(
        model, task.sizes, rules, eta=task.fixed_eta, w0="uniform", seed=seed, task=task.name
    )


def record(
    policies: list[Any], task: Any, rollouts: int, max_steps: int, base_seed: int
) -> list[list[np.ndarray]]:
    """Per trajectory: [observations (T, n_0), pre (T, n_L), post (T, n_L)]."""
    from wnchl.tasks.runner import rollout

    env = task.make_env(0)
    out = []
    try:
        for p in policies:
            for k in range(rollouts):
                _, res = rollout(
                    p, task, seed=base_seed + k, record=True, env=env, max_steps=max_steps
                )
                tr = res.trajectory
                assert tr is not None  # record=True
                pre = tr.preactivations[-1]
                assert pre is not None  # only layer 0 has none
                out.append([tr.observations, pre, tr.activations[-1]])
    finally:
        env.close()
    return out


def pca_fit(points: np.ndarray, k: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, components (k, d), explained (k,)) of the principal axes of ``points`` (rows);
    ``explained[i]`` is the fraction of the points' total variance along component i."""
    mean = points.mean(0)
    _, sv, vt = np.linalg.svd(points - mean, full_matrices=False)
    comp = vt[:k]
    total = float(np.sum(sv**2))
    ev = (sv[:k] ** 2 / total) if total > 0 else np.zeros(min(k, len(sv)))
    if comp.shape[0] < k:  # fewer dimensions than components: pad with zeros
        comp = np.vstack([comp, np.zeros((k - comp.shape[0], points.shape[1]))])
        ev = np.concatenate([ev, np.zeros(k - len(ev))])
    return mean, comp, ev


def mean_trajectory(trajs: list[np.ndarray]) -> np.ndarray:
    """Per-step mean over trajectories of different lengths (those still running)."""
    t = max(len(a) for a in trajs)
    s = np.zeros((t, trajs[0].shape[1]))
    c = np.zeros((t, 1))
    for a in trajs:
        s[: len(a)] += a
        c[: len(a)] += 1
    return s / c


def analyse(
    trajs: dict[str, list[list[np.ndarray]]],
) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, float]], dict[str, list[float]]]:
    """Per layer: the mean projected trajectory of each model, each model's spread, and the
    fraction of the layer's variance the two shared components explain."""
    panels: dict[str, dict[str, np.ndarray]] = {}
    spread: dict[str, dict[str, float]] = {}
    explained: dict[str, list[float]] = {}
    for li, layer in enumerate(LAYERS):
        pts = np.concatenate([t[li] for m in trajs for t in trajs[m]])
        mean, comp, ev = pca_fit(pts)
        explained[layer] = [float(v) for v in ev]
        panels[layer], spread[layer] = {}, {}
        for m, ts in trajs.items():
            proj = [(t[li] - mean) @ comp.T for t in ts]
            panels[layer][m] = mean_trajectory(proj)
            # Explored behaviour: total variance of the projected points of the model.
            spread[layer][m] = float(np.concatenate(proj).var(0).sum())
    return panels, spread, explained


def run_values(
    budget: Budget, settings: Settings, task: str, model: str, seed: int
) -> dict[str, Any]:
    return train_values(budget, task, model, settings.es, seed=seed, w0=settings.w0)


def planned_runs(budget: Budget, settings: Settings) -> list[dict[str, Any]]:
    return [
        run_values(budget, settings, task, model, k)
        for task in settings.tasks
        for model in ("hl", "nchl")
        for k in range(budget.runs)
    ]


def run(budget: Budget, out: Path, ex: Execution, settings: Settings = Settings()) -> Path:
    """Run RQ3 at ``budget`` into ``out``; returns the report path."""
    import wnchl

    t0 = time.perf_counter()
    res_dir = Path(out) / "rq3"
    ex.say(f"RQ3 ({budget.describe()})")
    ex.plan(planned_runs(budget, settings), "rq3 training")
    results: dict[str, Any] = {"budget": budget.__dict__, "tasks": {}}
    rows, figs = [], []
    for task_name in settings.tasks:
        task = wnchl.make_task(task_name)
        pols: dict[str, list[Any]] = {}
        for model, label in (("hl", "HL"), ("nchl", "NcHL")):
            dirs = [
                ensure_run(run_values(budget, settings, task_name, model, k), out, ex)
                for k in range(budget.runs)
            ]
            pols[label] = [wnchl.load_policy(d / "best.policy") for d in dirs]
            pols[f"{label}-Random"] = [
                random_policy(model, task, settings.random_seed + k)
                for k in range(budget.random_policies)
            ]
        trajs = {
            m: record(pols[m], task, budget.pca_rollouts, budget.ant_steps, settings.rollout_seed)
            for m in MODELS
        }
        panels, spread, explained = analyse(trajs)
        fig = plots.pca_trajectories(
            panels,
            res_dir / f"rq3_pca_{task_name}.png",
            title=f"RQ3 {task_name}: mean PCA trajectory ({budget.pca_rollouts} rollouts per "
            f"policy; {budget.runs} trained / {budget.random_policies} random per model)",
            explained=explained,
        )
        figs.append(fig.name)
        steps = {m: float(np.mean([len(t[0]) for t in trajs[m]])) for m in MODELS}
        for layer in LAYERS:
            rows.append([task_name, layer, *(spread[layer][m] for m in MODELS)])
        results["tasks"][task_name] = {
            "spread": spread,
            "explained_variance": explained,
            "mean_steps": steps,
            "mean_trajectories": {
                layer: {m: v.tolist() for m, v in d.items()} for layer, d in panels.items()
            },
        }
        rows.append([task_name, "mean episode steps", *(steps[m] for m in MODELS)])
    write_json(res_dir / "rq3.json", results)
    sections = [
        "## Behaviour spread (total variance of the 2-D PCA projection, per model)",
        "",
        "Larger = the model's trajectories cover more of the shared PCA plane.",
        "",
        md_table(["task", "layer", *MODELS], rows),
        *(f"![pca]({f})" for f in figs),
        "",
    ]
    return write_report(
        res_dir / "rq3.md",
        "RQ3: PCA trajectories of HL, NcHL and random baselines",
        budget,
        sections,
        time.perf_counter() - t0,
    )
