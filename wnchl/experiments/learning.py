"""``wnchl experiment learning``: which strategy learns the Ant fastest (issue 11).

Stages (each resumable: a killed stage continues exactly where it stopped):

``screen``    ant-medium NcHL: every arm of :data:`SCREEN_ARMS` (the paper's ES1 and
              ES2, ES1 re-evaluating its elite, ES2 at pop 100, each new strategy,
              and raw vs tanh inputs) to the
              screen budget (10 000 evaluations) x 2 seeds.
``confirm``   the two best screen arms (by the mean test score at the screen budget;
              or ``--arms``) to 25 000 evaluations x 3 seeds. Seeds 0 and 1 continue
              the screen's run directories (resumed, not restarted).
``transfer``  the confirm winner (or ``--arms``) on ant-high NcHL, WNcHL M_w = 2 on
              both Ant nets, and NcHL on two VSR presets. The winner: the best mean
              at the confirm budget among confirm's arms scored there on every seed.

Every run is scored at fixed evaluation marks (every ``mark_every`` evaluations plus
5k / 10k / 25k) by its recommended solution on held-out test episodes
(:mod:`wnchl.experiments.marks`). Each stage writes ``OUT/<stage>.md`` (a table of the
score at 5k / 10k / 25k and the wall time), ``OUT/<stage>.json`` and
``OUT/<stage>.png`` (test score vs evaluations, mean ± std over seeds); runs live in
``OUT/runs/<task>/<model>/<arm>/seed<k>/``.

An arm is a name from :data:`ARMS`, optionally with overrides of its `wnchl train`
settings: ``pgpe[max_speed=0.3,pop=50]`` (its run directory name carries them).
"""

from __future__ import annotations

import json
import math
import re
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import WnchlError
from wnchl.experiments.marks import HeldOut, advance, best_fresh, read_scores
from wnchl.progress import Progress
from wnchl.rundir import LOG, parse_log

STAGES = ("screen", "confirm", "transfer")

# The arms: `wnchl train` settings on top of the task's. Paper settings for ES1 / ES2;
# the new strategies with the defaults chosen by the pilots (docs/strategies.md).
ARMS: dict[str, dict[str, Any]] = {
    "es1": dict(es="es1", pop=40, sigma=0.35),
    "es1-reeval": dict(es="es1", pop=40, sigma=0.35, elite_reeval=True),
    # The paper's ES1 on raw observations (the authors' code feeds the Ant's unsquashed):
    # the tanh-against-raw comparison for the strategy that leads the screen.
    "es1-raw": dict(es="es1", pop=40, sigma=0.35, input_activation="identity"),
    # The same search; the run recommends (and the marks score) ES1's mean of the n best
    # instead of its elite (docs/results.md, "ES1's mean"). Not screened: its search is
    # es1-reeval's, so it goes straight to confirm.
    "es1-reeval-mean": dict(es="es1", pop=40, sigma=0.35, elite_reeval=True, recommend="mean"),
    # The same with σ shrinking 0.35 -> 0.1 (0.21 at 10k, 0.1 at 25k): the mean's
    # late steps get smaller, so a walker it has reached is less often stepped off.
    "es1-reeval-mean-decay": dict(
        es="es1",
        pop=40,
        sigma=0.35,
        elite_reeval=True,
        recommend="mean",
        sigma_decay=0.998,
        sigma_min=0.1,
    ),
    "es2-500": dict(es="es2", pop=500),
    "es2-100": dict(es="es2", pop=100),
    # ES2 at the NCHL reference code's effective step: it updates with θ + σε instead of
    # ε (σ = 0.1 times the step) and rescales the ranks to unit std (x 3.46), i.e. 0.35 x
    # Najarro's step, as lr 0.07 would give (0.2 x 0.346) at the start.
    "es2-100-ref": dict(es="es2", pop=100, lr=0.07),
    "pgpe": dict(es="pgpe", pop=100),
    "pgpe-raw": dict(es="pgpe", pop=100, input_activation="identity"),
    "openai-es": dict(es="openai-es", pop=100),
    "openai-es-raw": dict(es="openai-es", pop=100, input_activation="identity"),
    "sep-cmaes": dict(es="sep-cmaes", sigma=0.1, init_std=1.0),
}
SCREEN_ARMS = (
    "es1",
    "es1-reeval",  # the "re-evaluation of the elite where it helps"
    "es2-500",
    "es2-100",
    "pgpe",
    "openai-es",
    "sep-cmaes",
    "pgpe-raw",
    "es1-raw",
)
# The screen and confirm task; transfer targets: (task, model, mw).
STUDY_TASK = ("ant-medium", "nchl", None)
# The paper's test scores (ES2, 500 x 500 = 250 000 evaluations), drawn on the curves.
PAPER = {
    "ant-medium nchl": (1148.0, "paper, ES2 250k evals: 1148"),
    "ant-high nchl": (1216.0, "paper, ES2 250k evals: 1216"),
}
TRANSFER = (
    ("ant-high", "nchl", None),
    ("ant-medium", "wnchl", 2),
    ("ant-high", "wnchl", 2),
    ("vsr-worm-high", "nchl", None),
    ("vsr-biped-high", "nchl", None),
)


@dataclass(frozen=True)
class StudyBudget:
    """How much one study spends (evaluations are episodes).

    Attributes:
        screen_evals, screen_seeds: per screen run.
        confirm_evals, confirm_seeds: per confirm run (seeds 0.. continue the screen's).
        transfer_evals, vsr_transfer_evals, transfer_seeds: per transfer run.
        mark_every: the test marks' spacing; 5k / 10k / 25k are always marks.
        test: the held-out test (episodes, step limit).
        max_steps: training episode limit (None = the task's: Ant 1000, VSR 3600).
        pop: replaces every arm's population (the tiny budget), None = the arms'.
    """

    name: str
    screen_evals: int
    screen_seeds: int
    confirm_evals: int
    confirm_seeds: int
    transfer_evals: int
    vsr_transfer_evals: int
    transfer_seeds: int
    mark_every: int
    test: HeldOut
    max_steps: int | None = None
    pop: int | None = None
    report_marks: tuple[int, ...] = (5000, 10000, 25000)


BUDGETS = {
    # A smoke test: seconds (4-genome populations, 20-step episodes).
    "tiny": StudyBudget(
        name="tiny",
        screen_evals=16,
        screen_seeds=2,
        confirm_evals=24,
        confirm_seeds=3,
        transfer_evals=16,
        vsr_transfer_evals=16,
        transfer_seeds=1,
        mark_every=8,
        test=HeldOut(episodes=2, max_steps=20),
        max_steps=20,
        pop=4,
        report_marks=(8, 16, 24),
    ),
    # Pilots: 2000 evaluations, one seed (on 2 free cores about 15 min per Ant run).
    "small": StudyBudget(
        name="small",
        screen_evals=2000,
        screen_seeds=1,
        confirm_evals=4000,
        confirm_seeds=1,
        transfer_evals=2000,
        vsr_transfer_evals=1000,
        transfer_seeds=1,
        mark_every=500,
        test=HeldOut(episodes=10),
        report_marks=(1000, 2000, 4000),
    ),
    # The study: screen 10k x 2 seeds, confirm 25k x 3 seeds, transfer 25k x 3
    # (VSR 5k: its 3600-step episodes cost ~3.6x an Ant episode).
    "study": StudyBudget(
        name="study",
        screen_evals=10_000,
        screen_seeds=2,
        confirm_evals=25_000,
        confirm_seeds=3,
        transfer_evals=25_000,
        vsr_transfer_evals=5_000,
        transfer_seeds=3,
        mark_every=1000,
        test=HeldOut(episodes=20),
    ),
}


def with_seeds(budget: StudyBudget, stage: str, seeds: int) -> StudyBudget:
    """``budget`` with ``seeds`` runs per arm in ``stage`` (``--runs``)."""
    if stage == "screen":
        return replace(budget, screen_seeds=int(seeds))
    if stage == "confirm":
        return replace(budget, confirm_seeds=int(seeds))
    return replace(budget, transfer_seeds=int(seeds))


@dataclass(frozen=True)
class Arm:
    """A named set of `wnchl train` settings."""

    name: str
    values: dict[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return re.sub(r"[^A-Za-z0-9_.=-]+", "-", self.name).strip("-").replace("=", "")


def parse_arm(spec: str) -> Arm:
    """``NAME`` or ``NAME[key=value,...]`` (values in TOML syntax) -> :class:`Arm`."""
    m = re.fullmatch(r"\s*([A-Za-z0-9_.-]+)\s*(?:\[(.*)\])?\s*", spec)
    if not m or m.group(1) not in ARMS:
        known = ", ".join(ARMS)
        raise WnchlError(f"unknown arm {spec!r} (known: {known}; overrides as NAME[key=value])")
    values = dict(ARMS[m.group(1)])
    for item in filter(None, (m.group(2) or "").split(",")):
        k, sep, v = item.partition("=")
        if not sep or not k.strip():
            raise WnchlError(f"arm {spec!r}: an override must be key=value, got {item!r}")
        try:
            values[k.strip()] = tomllib.loads(f"v = {v.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            values[k.strip()] = v.strip()
    return Arm(spec.strip(), values)


@dataclass(frozen=True)
class RunSpec:
    task: str
    model: str
    mw: int | None
    arm: Arm
    seed: int
    max_evals: int

    @property
    def net(self) -> str:
        return self.model + (str(self.mw) if self.mw else "")

    def values(self, budget: StudyBudget) -> dict[str, Any]:
        v = dict(task=self.task, model=self.model, mw=self.mw, seed=self.seed, **self.arm.values)
        if budget.max_steps is not None:
            v["max_steps"] = budget.max_steps
        if budget.pop is not None:
            v["pop"] = budget.pop
        return {k: x for k, x in v.items() if x is not None}

    def run_dir(self, out: Path) -> Path:
        return Path(out) / "runs" / self.task / self.net / self.arm.key / f"seed{self.seed}"


def marks_for(max_evals: int, budget: StudyBudget) -> list[int]:
    every = budget.mark_every
    marks = {k * every for k in range(1, max_evals // every + 1)}
    marks |= {m for m in budget.report_marks if m <= max_evals}
    return sorted(marks | {max_evals})


def kept_marks(max_evals: int, budget: StudyBudget) -> list[int]:
    """The marks whose solutions a run keeps (RQ2 converts them): the report marks it
    reaches and its own budget."""
    return sorted({m for m in budget.report_marks if m <= max_evals} | {max_evals})


@dataclass(frozen=True)
class Execution:
    workers: int = 1
    backend: str = "process"
    address: str | None = None
    progress: str = "off"  # a bar over the stage's evaluations (see `wnchl.progress`)
    until: int | None = None  # a pause point: no run goes past this many evaluations now

    def say(self, msg: str) -> None:
        print(msg, flush=True)


def run_all(
    specs: Sequence[RunSpec],
    out: Path,
    budget: StudyBudget,
    ex: Execution,
    progress: Progress,
) -> None:
    """Advance every run to its budget, one after another (each spread over the workers).
    With ``ex.until``, a run stops at its last mark at or below that many evaluations
    (the same command without it continues). ``progress`` counts the stage's evaluations
    (each run up to its budget, or its pause point); the mark lines go through it, above
    its bar."""
    total = len(specs)
    say = progress.write
    # Evaluations each run holds (up to its budget or pause point): the bar counts all of
    # them, so runs that are further on than the one being trained (a confirm stage's
    # later seeds, screened already) count from the start, not when their turn comes.
    held = [evaluations_done([s], out, ex.until) for s in specs]
    for i, spec in enumerate(specs, 1):
        label = f"[{i}/{total}] {spec.task} {spec.net} {spec.arm.name} seed{spec.seed}: "
        run_dir = spec.run_dir(out)
        done = read_scores(run_dir)
        marks = paused_marks(marks_for(spec.max_evals, budget), ex.until)
        if not marks:
            say(f"{label}skipped (its first mark is past --until {ex.until})")
        elif all(m in done for m in marks):
            last = done[marks[-1]]
            where = "done" if marks[-1] == spec.max_evals else f"paused at mark {marks[-1]}"
            say(f"{label}{where} ({last['evaluations']} evaluations, test {last['mean']:.1f})")
        else:

            def seen(
                rec: dict[str, Any], k: int = i - 1, cap: int = stop_at(spec, ex.until)
            ) -> None:
                held[k] = max(held[k], min(int(rec["evaluations"]), cap))
                progress.set(sum(held))

            advance(
                run_dir,
                spec.values(budget),
                marks,
                test=budget.test,
                workers=ex.workers,
                backend=ex.backend,
                address=ex.address,
                say=say,
                label=label,
                callback=seen,
                keep=kept_marks(spec.max_evals, budget),
            )
        held[i - 1] = stop_at(spec, ex.until)
        progress.set(sum(held))
        score_fresh([spec], out, budget, ex, say)  # as each run reaches its budget


def paused_marks(marks: Sequence[int], until: int | None) -> list[int]:
    """The marks a run goes through this time: all of them, or those up to ``until``."""
    return list(marks) if until is None else [m for m in marks if m <= until]


def stop_at(spec: RunSpec, until: int | None) -> int:
    """Evaluations ``spec`` stops at this time: its budget, or the pause point."""
    return spec.max_evals if until is None else min(spec.max_evals, int(until))


def evaluations_done(specs: Sequence[RunSpec], out: Path, until: int | None = None) -> int:
    """Evaluations the stage's runs hold now, each counted up to its budget or the pause
    point ``until`` (from the last record of its log; a run not started counts 0)."""
    n = 0
    for s in specs:
        log = s.run_dir(out) / LOG
        if log.exists():
            records = parse_log(log)[0]
            if records:
                n += min(int(records[-1].get("evaluations", 0)), stop_at(s, until))
    return n


# --- stages ----------------------------------------------------------------------------


Target = tuple[str, str, int | None]  # (task, model, mw)


def _specs(arms: Sequence[Arm], targets: Sequence[Target], seeds: int, evals: int) -> list[RunSpec]:
    return [
        RunSpec(task, model, mw, arm, seed, evals)
        for (task, model, mw) in targets
        for arm in arms
        for seed in range(seeds)
    ]


def _ranking(
    specs: Sequence[RunSpec], out: Path, mark: int, *, unfinished: list[str] | None = None
) -> list[tuple[float, Arm]]:
    """Arms by the mean over seeds of the test score at ``mark`` (best first).

    A run without a score at ``mark`` is an error, unless ``unfinished`` is given: then
    arms with such a run are left out of the ranking and described in it (an arm a
    stage's report keeps from an earlier choice, or one still under way)."""
    by_arm: dict[str, list[float]] = {}
    arms: dict[str, Arm] = {}
    missing: dict[str, int] = {}
    for s in specs:
        rec = read_scores(s.run_dir(out)).get(mark)
        arms[s.arm.name] = s.arm
        if rec is None:
            if unfinished is None:
                raise WnchlError(
                    f"{s.arm.name} seed{s.seed} has no test score at {mark} evaluations: "
                    "finish the previous stage first (or name the arms with --arms)"
                )
            missing[s.arm.name] = missing.get(s.arm.name, 0) + 1
            continue
        by_arm.setdefault(s.arm.name, []).append(rec["mean"])
    if missing:
        assert unfinished is not None
        seeds = {k: sum(s.arm.name == k for s in specs) for k in missing}
        unfinished += [f"{k} ({seeds[k] - n} of {seeds[k]} runs there)" for k, n in missing.items()]
        if len(missing) == len(arms):
            raise WnchlError(
                f"no arm has all its runs scored at {mark} evaluations "
                f"({', '.join(unfinished)}): finish the previous stage first "
                "(or name the arms with --arms)"
            )
    ranked = sorted(
        ((float(np.mean(v)), arms[k]) for k, v in by_arm.items() if k not in missing),
        key=lambda t: -t[0],
    )
    return ranked


def _stage_arms(out: Path, stage: str, default: Sequence[str]) -> list[Arm]:
    """The arms a finished stage ran (from its report), else ``default``."""
    path = Path(out) / f"{stage}.json"
    if path.exists():
        rows = json.loads(path.read_text())["rows"]
        return [parse_arm(a) for a in dict.fromkeys(r["arm"] for r in rows)]
    return [parse_arm(a) for a in default]


WINNER = "winner"  # --arms winner: the confirm winner, as transfer picks it


def confirm_winner(
    out: Path,
    budget: StudyBudget,
    say: Callable[[str], None] | None = None,
    *,
    default: Sequence[str] | None = None,
) -> Arm:
    """The best arm of confirm: the highest mean over its ``confirm_seeds`` seeds at the
    confirm budget, among the arms of ``confirm.json`` (else ``default``) scored there on
    every seed. ``say`` gets one line naming it and any arm left out."""
    names = default
    if names is None:
        if not (Path(out) / "confirm.json").exists():
            raise WnchlError(f"no confirm report in {out}: run --stage confirm first")
        names = []
    confirm_arms = _stage_arms(out, "confirm", names)
    confirm = _specs(confirm_arms, [STUDY_TASK], budget.confirm_seeds, budget.confirm_evals)
    unfinished: list[str] = []
    score, best = _ranking(confirm, out, budget.confirm_evals, unfinished=unfinished)[0]
    if say is not None:
        left = "; not ranked, as not every seed is there yet: "
        say(
            f"the confirm winner is {best.name} "
            f"({score:.1f} at {budget.confirm_evals} evaluations, the mean over "
            f"{budget.confirm_seeds} seeds"
            + (left + ", ".join(unfinished) if unfinished else "")
            + ")"
        )
    return best


def stage_specs(
    stage: str,
    budget: StudyBudget,
    out: Path,
    arms: Sequence[Arm] | None,
    tasks: Sequence[str] | None = None,
    say: Callable[[str], None] | None = None,
) -> list[RunSpec]:
    """The runs of ``stage``; without ``arms``, confirm takes the two best arms of the
    screen (by the mean test score at the screen budget) and transfer the best of confirm
    among the arms scored at the confirm budget on every seed (``say`` tells which).
    ``tasks`` keeps only the transfer targets on those tasks (``ant-medium``: its WNcHL), or
    names one as task/net (``ant-high/wnchl2``)."""
    if stage not in STAGES:
        raise WnchlError(f"unknown stage {stage!r} (known: {', '.join(STAGES)})")
    if stage == "screen":
        arms = list(arms) if arms else [parse_arm(a) for a in SCREEN_ARMS]
        return _specs(arms, [STUDY_TASK], budget.screen_seeds, budget.screen_evals)
    if not arms:
        if stage == "transfer" and (Path(out) / "confirm.json").exists():
            arms = []  # the confirm report names its arms: the screen is not needed
        else:
            screen_arms = _stage_arms(out, "screen", SCREEN_ARMS)
            screen = _specs(screen_arms, [STUDY_TASK], budget.screen_seeds, budget.screen_evals)
            arms = [a for _, a in _ranking(screen, out, budget.screen_evals)[:2]]
        if stage == "transfer":
            arms = [confirm_winner(out, budget, say, default=[a.name for a in arms])]
    if stage == "confirm":
        return _specs(arms, [STUDY_TASK], budget.confirm_seeds, budget.confirm_evals)
    targets: tuple[Target, ...] = TRANSFER
    if tasks:
        targets = _chosen_targets(tasks)
    specs = []
    for target in targets:
        evals = _stage_evals(stage, target[0], budget)
        specs += _specs(arms, [target], budget.transfer_seeds, evals)
    return specs


def _target_name(target: Target) -> str:
    task, model, mw = target
    return f"{task}/{model}{mw or ''}"


def _chosen_targets(tasks: Sequence[str]) -> tuple[Target, ...]:
    """The transfer targets named by ``tasks``: a task (all its targets) or task/net, the
    run directory's two levels (``ant-high/wnchl2``); in TRANSFER's order."""
    known_tasks = {t[0] for t in TRANSFER}
    names = {_target_name(t) for t in TRANSFER}
    unknown = sorted(t for t in tasks if t not in known_tasks and t not in names)
    if unknown:
        known = ", ".join(dict.fromkeys(t[0] for t in TRANSFER))
        nets = ", ".join(_target_name(t) for t in TRANSFER)
        raise WnchlError(
            f"transfer has no task {', '.join(unknown)} (its tasks: {known}; or one target: {nets})"
        )
    return tuple(t for t in TRANSFER if t[0] in tasks or _target_name(t) in tasks)


# --- reports ---------------------------------------------------------------------------


def collect(specs: Sequence[RunSpec], out: Path) -> dict[str, dict[str, Any]]:
    """Per (task, net, arm): the test records of every seed, aligned on the marks."""
    groups: dict[str, dict[str, Any]] = {}
    for s in specs:
        key = f"{s.task} {s.net} {s.arm.name}"
        g = groups.setdefault(
            key, dict(task=s.task, model=s.net, arm=s.arm.name, values=s.arm.values, seeds={})
        )
        recs = read_scores(s.run_dir(out))
        g["seeds"][s.seed] = [recs[m] for m in sorted(recs) if m <= s.max_evals]
    return groups


def _at(records: list[dict[str, Any]], mark: int) -> dict[str, Any] | None:
    return next((r for r in records if r["mark"] == mark), None)


def fresh_scores(
    specs: Sequence[RunSpec], out: Path, budget: StudyBudget
) -> dict[tuple[str, int], Any]:
    """Per (group key, seed): the cached fresh-episode score of the run's best-tested
    solution (:func:`~wnchl.experiments.marks.best_fresh`), when its mark is within the
    spec's budget (a screen run that confirm took further may have a later best)."""
    got = {}
    for s in specs:
        rec = best_fresh(s.run_dir(out), budget.test)
        if rec is not None and rec["mark"] <= s.max_evals:
            got[(f"{s.task} {s.net} {s.arm.name}", s.seed)] = rec
    return got


def score_fresh(
    specs: Sequence[RunSpec],
    out: Path,
    budget: StudyBudget,
    ex: Execution,
    say: Callable[[str], None] | None = None,
) -> None:
    """Score the best-tested solution of every run at its budget on fresh episodes (once:
    cached in the run directory); ``say`` (default ``ex.say``) reports each new score."""
    for s in specs:
        run_dir = s.run_dir(out)
        if s.max_evals not in read_scores(run_dir):
            continue
        known = best_fresh(run_dir, budget.test)
        rec = known or best_fresh(run_dir, budget.test, workers=ex.workers, compute=True)
        if rec is not None and known is None:
            (say or ex.say)(
                f"{s.task} {s.net} {s.arm.name} seed{s.seed}: best-tested (mark {rec['mark']}) "
                f"on {rec['episodes']} fresh episodes {rec['mean']:.1f} ± {rec['std']:.1f}"
            )


def summarise(
    groups: dict[str, dict[str, Any]],
    marks: Sequence[int],
    fresh: dict[tuple[str, int], Any] | None = None,
) -> list[dict[str, Any]]:
    fresh = fresh or {}
    rows = []
    for key, g in groups.items():
        row: dict[str, Any] = dict(task=g["task"], model=g["model"], arm=g["arm"])
        row["seeds"] = sum(1 for recs in g["seeds"].values() if recs)  # with a test record
        for m in marks:
            vals = [r["mean"] for recs in g["seeds"].values() if (r := _at(recs, m))]
            row[f"test@{m}"] = (
                (float(np.mean(vals)), float(np.std(vals)), len(vals)) if vals else None
            )
        finals = [recs[-1] for recs in g["seeds"].values() if recs]
        row["evaluations"] = max((r["evaluations"] for r in finals), default=0)
        row["wall_time"] = float(np.mean([r["wall_time"] for r in finals])) if finals else math.nan
        row["solution"] = finals[0]["solution"] if finals else "-"
        vals = [fresh[(key, seed)]["mean"] for seed in g["seeds"] if (key, seed) in fresh]
        row["best_fresh"] = (float(np.mean(vals)), float(np.std(vals)), len(vals)) if vals else None
        rows.append(row)
    return rows


def per_run_lines(
    groups: dict[str, dict[str, Any]],
    marks: Sequence[int],
    fresh: dict[tuple[str, int], Any] | None = None,
) -> list[str]:
    """A markdown table with one row per run: its own test score (mean ± std over the
    held-out episodes) at each mark, its best mark so far, that solution on fresh
    episodes, evaluations and wall time."""
    fresh = fresh or {}
    head = ["task", "net", "arm", "seed", *[f"test @ {m}" for m in marks]]
    head += ["best mark", "best, fresh episodes", "evaluations", "train wall time"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 4 + "---:|" * (len(head) - 4)]
    for key, g in groups.items():
        for seed in sorted(g["seeds"]):
            recs = g["seeds"][seed]
            if not recs:
                continue
            cells = [g["task"], g["model"], f"`{g['arm']}`", str(seed)]
            for m in marks:
                r = _at(recs, m)
                cells.append("-" if r is None else f"{r['mean']:.0f} ± {r['std']:.0f}")
            best = max(recs, key=lambda r: r["mean"])
            cells.append(f"{best['mean']:.0f} ± {best['std']:.0f} @ {best['mark']}")
            f = fresh.get((key, seed))
            cells.append("-" if f is None else f"{f['mean']:.0f} ± {f['std']:.0f} @ {f['mark']}")
            last = recs[-1]
            cells += [str(last["evaluations"]), f"{last['wall_time'] / 60:.0f} min"]
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def _cell(v: tuple[float, float, int] | None) -> str:
    if v is None:
        return "-"
    mean, std, n = v
    return f"{mean:.0f} ± {std:.0f}" if n > 1 else f"{mean:.0f} (1 run)"


def _progress_line(specs: Sequence[RunSpec], out: Path, elapsed: float | None) -> str:
    done = 0
    spent = 0
    for s in specs:
        recs = read_scores(s.run_dir(out))
        done += int(s.max_evals in recs)
        spent += max((r["evaluations"] for r in recs.values()), default=0)
    total = sum(s.max_evals for s in specs)
    line = (
        f"Runs at their budget: {done} of {len(specs)}; evaluations spent (at the last "
        f"test mark of each run): {spent} of {total}."
    )
    if elapsed is None:
        return line + " Written with `--report-only` while the stage is under way."
    return line + f" Stage wall time (this invocation): {elapsed:.0f} s."


def _stage_evals(stage: str, task: str, budget: StudyBudget) -> int:
    """A run's budget in ``stage`` on ``task``."""
    if stage == "screen":
        return budget.screen_evals
    if stage == "confirm":
        return budget.confirm_evals
    return budget.vsr_transfer_evals if task.startswith("vsr") else budget.transfer_evals


def _report_order(s: RunSpec) -> tuple[int, int, str, int]:
    """Rows in the study's own order: targets as TRANSFER lists them (the study task
    first), arms as SCREEN_ARMS does (others after, by name), then seeds."""
    targets = [STUDY_TASK, *TRANSFER]
    target = (s.task, s.model, s.mw)
    t = targets.index(target) if target in targets else len(targets)
    a = SCREEN_ARMS.index(s.arm.name) if s.arm.name in SCREEN_ARMS else len(SCREEN_ARMS)
    return (t, a, s.arm.name, s.seed)


def reported_specs(stage: str, out: Path, budget: StudyBudget) -> list[RunSpec]:
    """The runs the stage's last report (``OUT/<stage>.json``, same budget) covered and
    whose directories still exist. A report written before the JSON listed its runs
    ("specs") gives them from its groups."""
    path = Path(out) / f"{stage}.json"
    if not path.exists():
        return []
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return []  # a damaged report is rewritten from this invocation's runs
    if not isinstance(data, dict) or data.get("budget") != budget.name:
        return []
    specs = []
    if "specs" in data:
        for d in data["specs"]:
            arm = parse_arm(d["arm"])
            specs.append(RunSpec(d["task"], d["model"], d["mw"], arm, d["seed"], d["max_evals"]))
    else:
        for g in data.get("groups", {}).values():
            m = re.fullmatch(r"([a-z]+?)(\d*)", str(g["model"]))
            if m is None:
                continue
            model, mw = m.group(1), int(m.group(2)) if m.group(2) else None
            evals = _stage_evals(stage, g["task"], budget)
            for seed in g["seeds"]:
                specs.append(RunSpec(g["task"], model, mw, parse_arm(g["arm"]), int(seed), evals))
    return [s for s in specs if s.run_dir(out).exists()]


def write_report(
    stage: str,
    specs: Sequence[RunSpec],
    out: Path,
    budget: StudyBudget,
    elapsed: float | None,
) -> Path:
    """Write ``OUT/<stage>.md`` / ``.json`` / ``.png`` over ``specs`` and the runs the
    stage's previous report covered: a stage run in pieces (``--arms``, ``--tasks``,
    ``--runs``) keeps one report of all its runs."""
    merged = {s.run_dir(out): s for s in reported_specs(stage, out, budget)}
    merged.update({s.run_dir(out): s for s in specs})
    specs = sorted(merged.values(), key=_report_order)
    groups = collect(specs, out)
    marks = budget.report_marks
    fresh = fresh_scores(specs, out, budget)
    rows = summarise(groups, marks, fresh)
    head = ["task", "net", "arm", "solution", "seeds", *[f"test @ {m}" for m in marks]]
    head += ["best-tested, fresh", "evaluations", "train wall time"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 5 + "---:|" * (len(head) - 5)]
    for r in rows:
        cells = [r["task"], r["model"], f"`{r['arm']}`", r["solution"], str(r["seeds"])]
        cells += [_cell(r[f"test@{m}"]) for m in marks]
        bf = r["best_fresh"]
        cell = _cell(bf)
        if bf is not None and 1 < bf[2] < r["seeds"]:  # say when some seeds have none yet
            cell += f" ({bf[2]} of {r['seeds']} runs)"
        cells.append(cell)
        wall = r["wall_time"]
        cells += [str(r["evaluations"]), "-" if math.isnan(wall) else f"{wall / 60:.0f} min"]
        lines.append("| " + " | ".join(cells) + " |")
    drop = ("task", "model", "mw", "seed")
    arms = {s.arm.name: {k: v for k, v in s.values(budget).items() if k not in drop} for s in specs}
    text = [
        f"# Learning study: {stage} (budget {budget.name})",
        "",
        f"Test score = mean progress of the recommended solution over {budget.test.episodes} "
        "held-out episodes (their own seed stream; not counted in the budget); mean ± std over "
        "seeds. The solution is the distribution mean (ES2, PGPE, OpenAI-ES, CMA-ES), the "
        "elite (ES1) or ES1's mean of its best (`recommend = mean`). Wall time: training "
        "only, per run, mean over seeds.",
        "",
        *lines,
        "",
        "Per run (test = mean ± std over the held-out episodes; best mark = the highest "
        "test mean within this stage's budget; `wnchl zoo add` takes the run's best over "
        "all its marks). Best-tested, fresh: the run's best-tested solution (picked on the "
        "held-out episodes, so their score for it is optimistic) scored on as many "
        "episodes no mark has seen (VSR: the validation terrains again; they are "
        "deterministic), once the run is at its budget:",
        "",
        *per_run_lines(groups, marks, fresh),
        "",
        "Arms (`wnchl train` settings on top of the task's):",
        "",
        *[f"- `{k}`: {json.dumps(v, sort_keys=True)}" for k, v in arms.items()],
        "",
        f"![test score vs evaluations]({stage}.png)",
        "",
        _progress_line(specs, out, elapsed),
        "",
    ]
    path = Path(out) / f"{stage}.md"
    path.write_text("\n".join(text))
    (Path(out) / f"{stage}.json").write_text(
        json.dumps(
            {
                "budget": budget.name,
                "rows": rows,
                "groups": groups,
                "specs": [
                    dict(
                        task=s.task,
                        model=s.model,
                        mw=s.mw,
                        arm=s.arm.name,
                        seed=s.seed,
                        max_evals=s.max_evals,
                    )
                    for s in specs
                ],
            },
            indent=1,
        )
        + "\n"
    )
    try:
        from wnchl.experiments.plots import score_curves

        score_curves(
            groups, Path(out) / f"{stage}.png", title=f"learning study: {stage}", refs=PAPER
        )
    except WnchlError as exc:  # no matplotlib: the tables are still written
        print(f"no figure: {exc}")
    return path


def report(
    stage: str,
    budget: StudyBudget,
    out: Path,
    arms: Sequence[Arm] | None = None,
    tasks: Sequence[str] | None = None,
) -> Path:
    """Write the stage's report from what its runs hold now (a study under way)."""
    specs = stage_specs(stage, budget, out, arms, tasks, say=print)
    return write_report(stage, specs, out, budget, None)


def run(
    stage: str,
    budget: StudyBudget,
    out: Path,
    ex: Execution,
    arms: Sequence[Arm] | None = None,
    tasks: Sequence[str] | None = None,
) -> Path:
    """Run (or continue) one stage and write its report; returns the report's path."""
    t0 = time.perf_counter()
    specs = stage_specs(stage, budget, out, arms, tasks, say=ex.say)
    names = sorted({s.arm.name for s in specs})
    total = sum(stop_at(s, ex.until) for s in specs)
    pause = "" if ex.until is None else f" (each paused at {ex.until} at most)"
    ex.say(f"{stage}: {len(specs)} runs ({', '.join(names)}), {total} evaluations in all{pause}")
    # The stage's evaluations as --progress says (auto: a bar on a terminal); the per-run
    # mark lines print above the bar and are the log when no terminal is attached.
    done = evaluations_done(specs, out, ex.until)
    with Progress(
        total, desc=f"learning {stage}", unit="eval", mode=ex.progress, initial=done
    ) as bar:
        run_all(specs, out, budget, ex, bar)
    return write_report(stage, specs, out, budget, time.perf_counter() - t0)
