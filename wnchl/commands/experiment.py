"""``wnchl experiment rq1|rq2|rq3|memory|learning``: rerun the paper's experiments, or
the learning study, at a budget.

Budgets of rq1-rq3 / memory: ``tiny`` (a smoke test, seconds), ``small`` (under an
hour per RQ on two cores; results are indicative only), ``paper`` (the paper's
setting: 10 runs, ES1 pop 40 x 500 gens, ES2 pop 500 x 500 gens; meant for
``--backend ray`` on a cluster). Training runs land in ``OUT/runs/`` and are reused
or resumed when the command is run again; tables and figures land in
``OUT/<experiment>/``.

``learning`` (issue 11: which strategy learns the Ant fastest) runs one ``--stage``
(screen, confirm, transfer) at budget ``tiny``, ``small`` (pilots) or ``study``
(default: screen 10k evaluations x 2 seeds, confirm 25k x 3); ``--arms`` picks the
arms (e.g. ``pgpe,pgpe[max_speed=0.3]``; ``winner``: the confirm winner, as transfer
picks it), ``--runs N`` the seeds per arm of the stage,
``--until N`` a pause point (each run stops at its last test mark at or below N
evaluations; the same command without it continues, exactly).
``--stage rq2`` trains nothing: it scores the paper's RQ2 over the Ant runs the other
stages left on disk (each NcHL run's solution at 5k / 10k / 25k converted to WNcHL
M_w = 2, beside the WNcHL M_w = 2 runs of the same arm) into ``OUT/rq2.md``.
Its reports land in ``OUT/<stage>.md``; see :mod:`wnchl.experiments.learning`.

``--progress`` (default auto): on a terminal, one bar over the generations of the
experiment's training runs (a reused run counts as done); off a terminal, each run's
per-generation lines. ``learning`` prints one ``[i/N]`` line per run and mark, and
``--progress`` adds a display over the stage's evaluations (evaluations already on
disk count as done): a bar under those lines on a terminal (auto, bar), a line at
every tenth with the ETA (lines), or nothing (off, and auto off a terminal).
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from wnchl.commands.flags import add_progress
from wnchl.errors import WnchlError
from wnchl.limits import check_workers
from wnchl.parallel import BACKENDS

EXPERIMENTS = ("rq1", "rq2", "rq3", "memory", "learning")


def add_parser(sub: argparse._SubParsersAction) -> None:
    from wnchl.experiments.common import BUDGETS
    from wnchl.experiments.learning import BUDGETS as STUDY_BUDGETS
    from wnchl.experiments.learning import STAGES

    budgets = tuple(dict.fromkeys([*BUDGETS, *STUDY_BUDGETS]))
    p = sub.add_parser(
        "experiment",
        help="reproduce the paper's experiments (RQ1-RQ3, memory), run the learning study",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("name", choices=EXPERIMENTS, help="which experiment")
    p.add_argument(
        "--budget",
        choices=budgets,
        default=None,
        help="compute budget (default small; learning: study)",
    )
    p.add_argument(
        "--stage",
        choices=(*STAGES, "rq2"),
        help="learning: which stage to run (rq2: RQ2 over the study's runs, trains nothing)",
    )
    p.add_argument(
        "--arms",
        metavar="A,B",
        help="learning: the arms (default: the stage's own choice; 'winner': the confirm winner)",
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="learning: write the stage's report from the runs on disk now, train nothing "
        "(a study still under way: each run's marks so far; rq2: the conversions scored "
        "before)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="experiment directory")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="process",
        help="evaluation backend of the training runs (default process)",
    )
    p.add_argument("--workers", type=int, default=1, help="evaluation workers (default 1)")
    p.add_argument("--address", default=None, help="ray cluster address (default: local Ray)")
    p.add_argument("--runs", type=int, default=None, help="override the budget's runs per arm")
    p.add_argument(
        "--until",
        type=int,
        default=None,
        metavar="N",
        help="learning: a pause point: each run stops at its last test mark at or below N "
        "evaluations this time (the same command without --until continues it)",
    )
    p.add_argument(
        "--tasks",
        default=None,
        metavar="T1,T2",
        help="only these tasks (comma-separated presets of the experiment; learning: "
        "the transfer targets on them, or one target as task/net: ant-high/wnchl2)",
    )
    p.add_argument(
        "--no-direct",
        action="store_true",
        help="rq2: only the conversion curve, skip training WNcHL directly",
    )
    add_progress(p)
    p.set_defaults(func=run)


def _run_learning(args: argparse.Namespace) -> int:
    from wnchl.experiments import learning

    if args.no_direct:
        raise WnchlError("--no-direct does not apply to learning")
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()] if args.tasks else None
    if tasks and args.stage not in ("transfer", "rq2"):
        raise WnchlError("learning: --tasks chooses transfer targets (--stage transfer) or rq2's")
    if tasks and args.stage == "rq2" and any("/" in t for t in tasks):
        raise WnchlError("rq2: --tasks takes tasks (ant-medium, ant-high), not task/net")
    if args.stage is None:
        raise WnchlError(f"learning needs --stage ({', '.join(learning.STAGES)}, rq2)")
    name = args.budget or "study"
    if name not in learning.BUDGETS:
        raise WnchlError(f"learning budgets: {', '.join(learning.BUDGETS)}; got {name!r}")
    out = Path(args.out)
    arms = None
    if args.arms and args.arms.strip() == learning.WINNER:
        if args.stage == "screen":
            raise WnchlError("--arms winner (the confirm winner) does not apply to the screen")
        arms = [learning.confirm_winner(out, learning.BUDGETS[name], print)]
    elif args.arms:
        arms = [learning.parse_arm(a) for a in _split_arms(args.arms)]
        if not arms:
            raise WnchlError(f"--arms {args.arms!r} names no arm")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise WnchlError(f"--out {args.out}: {exc.strerror}") from None
    if args.until is not None and (args.stage == "rq2" or args.report_only):
        raise WnchlError("--until pauses training: it does not apply to rq2 or --report-only")
    if args.until is not None and args.until < 1:
        raise WnchlError(f"--until must be >= 1 evaluation, got {args.until}")
    ex = learning.Execution(
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        progress=args.progress,
        until=args.until,
    )
    budget = learning.BUDGETS[name]
    if args.stage == "rq2":
        from wnchl.experiments import learning_rq2

        if args.runs is not None:
            raise WnchlError("--runs does not apply to rq2: it scores every run on disk")
        report = learning_rq2.run(
            budget,
            out,
            ex,
            arms=[a.name for a in arms] if arms else None,
            tasks=tasks,
            report_only=args.report_only,
        )
        print(f"report: {report}")
        return 0
    if args.runs is not None:  # seeds per arm of this stage
        if args.runs < 1:
            raise WnchlError(f"--runs must be >= 1, got {args.runs}")
        budget = learning.with_seeds(budget, args.stage, args.runs)
    if args.report_only:
        report = learning.report(args.stage, budget, out, arms, tasks)
    else:
        report = learning.run(args.stage, budget, out, ex, arms, tasks)
    print(f"report: {report}")
    return 0


def _split_arms(text: str) -> list[str]:
    """Split on commas outside brackets: ``a,b[x=1,y=2]`` -> [``a``, ``b[x=1,y=2]``]."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += ch == "["
        depth -= ch == "]"
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    return [a.strip() for a in [*out, cur] if a.strip()]


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from wnchl.experiments.common import Execution, get_budget

    check_workers(args.workers, "--workers", remote=args.backend == "ray" and bool(args.address))
    if args.name == "learning":
        return _run_learning(args)
    if args.stage or args.arms or args.until is not None:
        raise WnchlError("--stage, --arms and --until only apply to learning")
    if args.budget not in (None, "tiny", "small", "paper"):
        raise WnchlError(f"{args.name} budgets: tiny, small, paper; got {args.budget!r}")
    budget = get_budget(args.budget or "small", runs=args.runs)
    ex = Execution(
        backend=args.backend, workers=args.workers, address=args.address, progress=args.progress
    )
    mod = importlib.import_module(f"wnchl.experiments.{args.name}")
    settings = mod.Settings()
    if args.tasks:
        tasks = tuple(t.strip() for t in args.tasks.split(",") if t.strip())
        if not tasks:
            raise WnchlError(f"--tasks {args.tasks!r} names no task")
        known = getattr(settings, "tasks", None)
        if known is None:
            raise WnchlError(f"{args.name} has no task list; drop --tasks")
        bad = [t for t in tasks if t not in known]
        if bad:
            raise WnchlError(f"{args.name}: unknown task(s) {bad} (known: {', '.join(known)})")
        settings = replace(settings, tasks=tasks)
    if args.no_direct:
        if not hasattr(settings, "direct"):
            raise WnchlError("--no-direct only applies to rq2")
        settings = replace(settings, direct=False)
    out = Path(args.out)
    try:  # fail now, not after hours of training, if the results cannot be written
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise WnchlError(f"--out {args.out}: {exc.strerror}") from None
    try:
        report = mod.run(budget, out, ex, settings)
    finally:
        ex.tracker.close()
    print(f"report: {report}")
    return 0
