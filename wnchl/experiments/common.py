"""What every experiment shares: budgets, the grid of training runs, test scores, files.

Layout of an experiment directory ``OUT``::

    OUT/runs/<task>/<model>-<es>[-w0<init>]/seed<k>/   one `wnchl train` run directory each
    OUT/<rq>/                                          tables (.md, .json) and figures (.png)

A run directory that already holds a finished run with the same settings is
reused (so RQ3 reuses RQ1's Ant runs, and an interrupted experiment continues
where it stopped: a partial run is resumed exactly from its checkpoint).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wnchl.errors import WnchlError
from wnchl.train import CHECKPOINT, CONFIG_JSON, EXECUTION_KEYS, make_config, read_log, resume

if TYPE_CHECKING:
    from wnchl.tasks.runner import Controller, ControllerSource

VSR_TASKS = tuple(f"vsr-{b}-{lvl}" for b in ("worm", "biped") for lvl in ("low", "medium", "high"))
ANT_TASKS = ("ant-medium", "ant-high")


@dataclass(frozen=True)
class Budget:
    """How much compute one experiment spends.

    Attributes:
        runs: independent ES runs per (task, model) (paper: 10).
        es1_pop, es1_gens: ES1 population and generations (paper: 40, 500).
        es2_pop, es2_gens: ES2 population (even) and generations (paper: 500, 500).
        vsr_steps: VSR episode length in control steps (paper: 3600 = 60 s).
        ant_steps: Ant episode limit in RQ1 / RQ3 (paper: 1000).
        rq2_steps: Ant episode limit in RQ2; M_w grid values above it act like it.
        vsr_test: validation terrains the best VSR policies are scored on (paper: 5).
        ant_test: test rollouts of each best Ant policy (paper: 100).
        rq2_test: rollouts per (policy, M_w) in the RQ2 conversion (and RQ2 scores).
        mw_grid: RQ2 window lengths for the NcHL -> WNcHL conversion (paper: 2..1000).
        pca_rollouts: RQ3 rollouts per policy (paper: 3).
        random_policies: RQ3 random baselines per model (paper: 10).
    """

    name: str
    runs: int
    es1_pop: int
    es1_gens: int
    es2_pop: int
    es2_gens: int
    vsr_steps: int
    ant_steps: int
    rq2_steps: int
    vsr_test: int
    ant_test: int
    rq2_test: int
    mw_grid: tuple[int, ...]
    pca_rollouts: int
    random_policies: int

    def describe(self) -> str:
        return (
            f"budget {self.name}: {self.runs} runs; ES1 pop {self.es1_pop} x "
            f"{self.es1_gens} gens; ES2 pop {self.es2_pop} x {self.es2_gens} gens; "
            f"episodes: VSR {self.vsr_steps} steps, Ant {self.ant_steps} "
            f"(RQ2 {self.rq2_steps}); test: VSR {self.vsr_test} terrains, "
            f"Ant {self.ant_test} rollouts"
        )


def _log_grid(lo: int, hi: int, n: int) -> tuple[int, ...]:
    return tuple(sorted({int(round(v)) for v in np.geomspace(lo, hi, n)}))


BUDGETS: dict[str, Budget] = {
    # The smoke-test budget: seconds, not results.
    "tiny": Budget(
        "tiny",
        runs=2,
        es1_pop=4,
        es1_gens=2,
        es2_pop=4,
        es2_gens=2,
        vsr_steps=20,
        ant_steps=20,
        rq2_steps=20,
        vsr_test=2,
        ant_test=2,
        rq2_test=2,
        mw_grid=(2, 5, 20),
        pca_rollouts=2,
        random_policies=2,
    ),
    # Under an hour per RQ on 2 free cores (docs/results.md has the measured times).
    "small": Budget(
        "small",
        runs=3,
        es1_pop=16,
        es1_gens=20,
        es2_pop=24,
        es2_gens=12,
        vsr_steps=400,
        ant_steps=500,
        rq2_steps=1000,
        vsr_test=5,
        ant_test=10,
        rq2_test=3,
        mw_grid=_log_grid(2, 1000, 10),
        pca_rollouts=3,
        random_policies=3,
    ),
    # The paper's setting; meant for a cluster through --backend ray.
    "paper": Budget(
        "paper",
        runs=10,
        es1_pop=40,
        es1_gens=500,
        es2_pop=500,
        es2_gens=500,
        vsr_steps=3600,
        ant_steps=1000,
        rq2_steps=1000,
        vsr_test=5,
        ant_test=100,
        rq2_test=20,
        mw_grid=_log_grid(2, 1000, 20),
        pca_rollouts=3,
        random_policies=10,
    ),
}


def get_budget(name: str, *, runs: int | None = None) -> Budget:
    """The named budget, optionally with fewer/more runs (``--runs``)."""
    if name not in BUDGETS:
        raise WnchlError(f"unknown budget {name!r} (known: {', '.join(BUDGETS)})")
    b = BUDGETS[name]
    if runs is not None:
        if runs < 1:
            raise WnchlError(f"--runs must be >= 1, got {runs}")
        b = Budget(**{**b.__dict__, "runs": int(runs)})
    return b


class RunTracker:
    """The experiment's progress display (:class:`wnchl.progress.Progress`): generations of
    its planned training runs (a reused run counts as done at once), or other units of work
    for experiments that train nothing (memory: exports measured)."""

    def __init__(self, mode: str) -> None:
        self.mode = mode
        self.bar: Any = None

    def start(self, total: int, *, desc: str, unit: str) -> None:
        from wnchl.progress import Progress

        self.close()
        self.bar = Progress(total, desc=desc, unit=unit, mode=self.mode)

    def plan(self, runs: Sequence[dict[str, Any]], desc: str) -> None:
        """Expect these runs (``train_values`` dicts; the same run twice counts once)."""
        unique = {run_key(v): int(v["gens"]) for v in runs}
        self.start(sum(unique.values()), desc=desc, unit="gen")

    def update(self, n: int = 1) -> None:
        if self.bar is not None:
            self.bar.update(n)

    @property
    def shows_bar(self) -> bool:
        """A bar is on screen: the runs' own per-generation display stays off under it."""
        return self.bar is not None and self.bar.mode == "bar"

    def write(self, msg: str) -> bool:
        if self.shows_bar:
            self.bar.write(msg)
            return True
        return False

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


@dataclass(frozen=True)
class Execution:
    """How runs are executed (never changes results): backend, workers, progress output."""

    backend: str = "process"
    workers: int = 1
    address: str | None = None
    progress: str = "auto"  # wnchl.vocab.PROGRESS
    log: Any = None  # callable(str) for experiment-level messages; None = print
    tracker: RunTracker = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "tracker", RunTracker(self.progress))

    def say(self, msg: str) -> None:
        if self.log is None and self.tracker.write(msg):
            return
        (self.log or (lambda m: print(m, flush=True)))(msg)

    def plan(self, runs: Sequence[dict[str, Any]], desc: str) -> None:
        """Show progress over these training runs (see :class:`RunTracker`)."""
        self.tracker.plan(runs, desc)

    def run_progress(self) -> str:
        """The ``progress`` mode of one training run under this experiment's display."""
        return "off" if self.tracker.shows_bar else self.progress


# --- the grid of training runs -------------------------------------------------------


def train_values(
    budget: Budget,
    task: str,
    model: str,
    es: str,
    *,
    seed: int,
    mw: int | None = None,
    w0: str = "zeros",
    max_steps: int | None = None,
) -> dict[str, Any]:
    """The `wnchl train` config of one run of an experiment."""
    pop, gens = (
        (budget.es1_pop, budget.es1_gens) if es == "es1" else (budget.es2_pop, budget.es2_gens)
    )
    if max_steps is None:
        max_steps = budget.vsr_steps if task.startswith("vsr") else budget.ant_steps
    return dict(
        task=task,
        model=model,
        mw=mw,
        es=es,
        pop=pop,
        gens=gens,
        seed=seed,
        max_steps=max_steps,
        w0=w0,
    )


def run_key(values: dict[str, Any]) -> str:
    """Directory of a run under ``OUT/runs``: task/model-es[-w0...]/seed<k>."""
    model = values["model"] + (f"{values['mw']}" if values.get("mw") else "")
    w0 = "" if values.get("w0", "zeros") == "zeros" else f"-w0{values['w0']}"
    return f"{values['task']}/{model}-{values['es']}{w0}/seed{values['seed']}"


def _same_settings(saved: dict[str, Any], wanted: dict[str, Any]) -> bool:
    skip = set(EXECUTION_KEYS)
    return all(saved.get(k) == v for k, v in wanted.items() if k not in skip)


def ensure_run(values: dict[str, Any], out: Path, ex: Execution) -> Path:
    """Train the run ``values`` into ``out/runs/<key>``, or reuse / resume it if it is there."""
    from wnchl.train import train

    run_dir = Path(out) / "runs" / run_key(values)

    def tick(record: dict[str, Any]) -> None:
        ex.tracker.update(1)

    exec_vals = dict(backend=ex.backend, workers=ex.workers, address=ex.address, out=str(run_dir))
    cfg = make_config({**values, **exec_vals}, source=f"experiment run {run_key(values)}")
    if (run_dir / CONFIG_JSON).exists() and (run_dir / CHECKPOINT).exists():
        saved = json.loads((run_dir / CONFIG_JSON).read_text())
        if not _same_settings(saved, values):
            raise WnchlError(
                f"{run_dir} holds a run with other settings; choose another --out or delete it"
            )
        done = len(read_log(run_dir))
        if cfg.gens is not None:  # (a budget in evaluations: train knows when it is spent)
            ex.tracker.update(min(done, cfg.gens))
            if done >= cfg.gens:
                return run_dir
        ex.say(f"  resuming {run_key(values)} at generation {done}")
        overrides = {k: v for k, v in exec_vals.items() if k != "out"}
        resume(run_dir, overrides=overrides, progress=ex.run_progress(), callback=tick)
        return run_dir
    ex.say(f"  training {run_key(values)}: {cfg.model} {cfg.es} pop {cfg.pop} x {cfg.gens}")
    t0 = time.perf_counter()
    res = train(cfg, progress=ex.run_progress(), callback=tick)
    ex.say(
        f"  done {run_key(values)}: best {res.best_fitness:.4g} ({time.perf_counter() - t0:.0f} s)"
    )
    return run_dir


def curves(run_dirs: Sequence[Path], key: str = "best_so_far") -> np.ndarray:
    """(runs, generations) of a log column."""
    rows = [[r[key] for r in read_log(d)] for d in run_dirs]
    n = min(len(r) for r in rows)
    return np.array([r[:n] for r in rows], dtype=np.float64)


# --- test scores ------------------------------------------------------------------------


def test_task(
    task: str, budget: Budget, max_steps: int | None = None
) -> tuple[Any, list[int], int]:
    """(task object, episode seeds, step limit) the best policies are scored with.

    VSR: the validation terrains ``hilly-3-30-0..`` (episode seed k -> terrain k).
    Ant: ``budget.ant_test`` rollouts from the evaluation seed stream.
    """
    from wnchl.evaluate import eval_seeds
    from wnchl.tasks.base import make_task

    if task.startswith("vsr"):
        limit = max_steps or budget.vsr_steps
        return make_task(task, terrain="validation"), list(range(budget.vsr_test)), limit
    limit = max_steps or budget.ant_steps
    return make_task(task), eval_seeds(12345, budget.ant_test), limit


def score_policy(
    policy: ControllerSource | Controller,
    task: str,
    budget: Budget,
    ex: Execution,
    *,
    max_steps: int | None = None,
) -> np.ndarray:
    """Fitness of ``policy`` on each test episode of ``task``."""
    from wnchl.evaluate import evaluate_policy

    t, seeds, limit = test_task(task, budget, max_steps)
    return evaluate_policy(policy, t, seeds, workers=min(ex.workers, len(seeds)), max_steps=limit)


def test_score(
    run_dir: Path, task: str, budget: Budget, ex: Execution, *, max_steps: int | None = None
) -> float:
    """Mean test fitness of a run's best policy (cached in ``run_dir/test_score.json``)."""
    import wnchl

    _, seeds, limit = test_task(task, budget, max_steps)
    spec = {"task": task, "seeds": [int(s) for s in seeds], "max_steps": limit}
    cache = Path(run_dir) / "test_score.json"
    if cache.exists():
        saved = json.loads(cache.read_text())
        if saved.get("spec") == spec:
            return float(saved["mean"])
    scores = score_policy(
        wnchl.load_policy(Path(run_dir) / "best.policy"), task, budget, ex, max_steps=max_steps
    )
    write_json(cache, {"spec": spec, "scores": scores.tolist(), "mean": float(scores.mean())})
    return float(scores.mean())


# --- files --------------------------------------------------------------------------------


def write_json(path: Path, data: Any) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    return path


def read_json(path: Path) -> Any:
    return json.loads(Path(path).read_text())


def fmt(v: float | None, digits: int = 3) -> str:
    """A number for a table: 3 significant digits, '-' for None/NaN."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, int) or (isinstance(v, float) and v.is_integer() and abs(v) >= 100):
        return f"{int(v)}"
    return f"{v:.{digits}g}"


def md_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub Markdown table (numbers right-aligned)."""

    def cell(v: Any) -> str:
        return fmt(v) if isinstance(v, float) else str(v)

    body = [[cell(v) for v in r] for r in rows]
    num = [
        all(isinstance(r[i], int | float) for r in rows) if rows else False
        for i in range(len(headers))
    ]
    lines = [
        "| " + " | ".join(headers) + " |",
        "|" + "|".join("---:" if n else "---" for n in num) + "|",
    ]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines) + "\n"


def write_report(
    path: Path, title: str, budget: Budget, sections: Sequence[str], elapsed: float
) -> Path:
    """``path`` = a Markdown report: title, budget line, sections, wall time."""
    text = [
        f"# {title}",
        "",
        budget.describe(),
        "",
        *sections,
        "",
        f"Wall time: {elapsed:.0f} s.",
        "",
    ]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(text))
    return path
