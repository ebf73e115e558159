"""``wnchl zoo``: the trained policies shipped with the package.

``wnchl zoo`` lists them (``--json [FILE]``: a list of objects with keys name, task, model,
mw, strategy, evaluations, test_mean, test_std); ``zoo:NAME`` works wherever a policy
path does (``wnchl eval zoo:ant-medium-nchl``, ``export``, ``verify``, ``render``).
``wnchl zoo add NAME RUN_DIR`` adds a learning-study run's (``wnchl experiment
learning``) best-tested solution (its mark with the best held-out score). That pick was
made on the held-out episodes, so its score there is optimistic: on the Ant the entry's
``test_mean`` / ``test_std`` come from ``--fresh N`` (default 20) further episodes that no
mark has seen (``--fresh 0``: the mark's own score). A VSR episode is deterministic on
its validation terrains, so a VSR entry keeps the mark's score.

A ``wnchl train`` run (no held-out marks) adds its recommended solution, scored on
``--fresh N`` episodes (Ant: the same fresh seeds; VSR: the first N validation terrains);
a ``--portfolio`` directory adds its pick the same way, with every search's evaluations
and the pick's.
Its ``evaluations`` count the run's and, for a warm start (``--init-policy``), those
that found the start, when its file records them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from wnchl import limits
from wnchl.commands.flags import add_json, emit_json
from wnchl.errors import WnchlError
from wnchl.outputs import check_output_file


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "zoo",
        help="list the shipped policies (zoo:NAME), or add one",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_json(p, "the list")
    acts = p.add_subparsers(dest="action", metavar="ACTION")
    a = acts.add_parser("add", help="add a study or training run's recommended policy")
    a.add_argument("name", help="zoo name, e.g. ant-medium-nchl")
    a.add_argument(
        "run_dir", help="a run directory of `wnchl experiment learning` or `wnchl train`"
    )
    a.add_argument("--dir", default=None, help="zoo directory (default: the package's)")
    a.add_argument("--replace", action="store_true", help="replace an entry of the same name")
    a.add_argument(
        "--fresh",
        type=int,
        default=20,
        metavar="N",
        help="Ant: score on N episodes no mark has seen (default 20; 0: the mark's score, "
        "for a study run, which has marks)",
    )
    a.add_argument("--workers", type=int, default=1, help="workers for --fresh (default 1)")
    p.set_defaults(func=run)


def _add(args: argparse.Namespace) -> int:
    import wnchl
    from wnchl import zoo
    from wnchl.experiments.marks import BEST_TESTED, RECOMMENDED, read_scores

    # The name and the place first: scoring afresh can take minutes.
    zoo.check_add(args.name, Path(args.dir) if args.dir else None, replace=args.replace)
    run = Path(args.run_dir)
    from wnchl.portfolio import is_portfolio

    if is_portfolio(run):
        return _add_portfolio(args, run)
    scores = read_scores(run)
    if not scores and (run / "config.json").exists() and (run / "checkpoint.npz").exists():
        return _add_train_run(args, run)
    solution = (run / RECOMMENDED).exists() or (run / BEST_TESTED).exists()  # random: no mean
    if not scores or not solution or not (run / "config.json").exists():
        raise WnchlError(
            f"{run}: not a run directory of `wnchl experiment learning` or `wnchl train`"
        )
    cfg = json.loads((run / "config.json").read_text())
    # The best-tested mark's solution where the run keeps one (else the last mark's).
    source = run / BEST_TESTED if (run / BEST_TESTED).exists() else run / RECOMMENDED
    mark = wnchl.load_policy(source).meta.get("mark")
    rec = scores.get(mark) if isinstance(mark, int) else None
    if rec is None and source.name == BEST_TESTED:
        raise WnchlError(
            f"{source}: its mark ({mark}) has no record in {run / 'test_scores.jsonl'} "
            "(the run was stopped inside a test); `wnchl train --resume` tests it again"
        )
    rec = rec or scores[max(scores)]  # a run scored before marks were recorded in files
    mean, std, episodes = rec["mean"], rec["std"], rec["episodes"]
    fresh = limits.integer("--fresh", args.fresh, lo=0)
    workers = limits.check_workers(args.workers, "--workers")  # the same cap as everywhere
    if fresh and not str(cfg.get("task", "")).startswith("vsr"):
        mean, std, episodes = _fresh_score(source, fresh, workers)
        print(
            f"zoo add: picked at {rec['evaluations']} evaluations with {rec['mean']:.1f} "
            f"± {rec['std']:.1f} on the held-out episodes; {mean:.1f} ± {std:.1f} on "
            f"{episodes} fresh ones"
        )
    return _index(args, source, cfg, rec["evaluations"], (mean, std, episodes))


def _add_train_run(args: argparse.Namespace, run: Path) -> int:
    """``zoo add`` of a ``wnchl train`` run: its recommended solution, scored afresh."""
    import wnchl
    from wnchl import zoo
    from wnchl.rundir import RECOMMENDED, START

    cfg = json.loads((run / "config.json").read_text())
    source = run / RECOMMENDED if (run / RECOMMENDED).exists() else run / "best.policy"
    if not source.exists():
        raise WnchlError(f"{run}: the run has written no policy yet")
    fresh = limits.integer("--fresh", args.fresh, lo=1)  # a train run has no held-out score
    workers = limits.check_workers(args.workers, "--workers")
    evaluations = int(wnchl.load_policy(source).meta.get("evaluations") or 0)
    start = cfg.get("init_policy")
    before = 0
    if start:
        kept = run / START  # the run's own copy, else the file its config names
        try:  # the start's own search, when its file says how long it took
            where = kept if kept.exists() else zoo.policy_file(start, note=False)
            before = int(wnchl.load_policy(where).meta["evaluations"])
        except (WnchlError, KeyError, TypeError, ValueError):
            print(f"note: the start {start} records no evaluations here; counting this run's only")
    mean, std, episodes = _fresh_score(source, fresh, workers)
    what = f"{evaluations} evaluations" + (f" after a start found in {before}" if start else "")
    print(f"zoo add: {what}; {mean:.1f} ± {std:.1f} on {episodes} fresh episodes")
    return _index(args, source, cfg, evaluations + before, (mean, std, episodes), start)


def _add_portfolio(args: argparse.Namespace, root: Path) -> int:
    """``zoo add`` of a ``wnchl train --portfolio`` directory: its pick, scored afresh,
    with the evaluations of every search and of the pick."""
    from wnchl.portfolio import PICK, read_manifest
    from wnchl.rundir import RECOMMENDED

    manifest = read_manifest(root)
    if not (root / PICK).exists() or not (root / RECOMMENDED).exists():
        raise WnchlError(f"{root}: the portfolio has not picked yet; wnchl train --resume {root}")
    pick = json.loads((root / PICK).read_text(encoding="utf-8"))
    fresh = limits.integer("--fresh", args.fresh, lo=1)
    workers = limits.check_workers(args.workers, "--workers")
    mean, std, episodes = _fresh_score(root / RECOMMENDED, fresh, workers)
    spent = int(pick["total_evaluations"])
    print(
        f"zoo add: {pick['picked']} of {manifest['searches']} searches, {spent} evaluations "
        f"with the pick's; {mean:.1f} ± {std:.1f} on {episodes} fresh episodes"
    )
    return _index(args, root / RECOMMENDED, manifest["config"], spent, (mean, std, episodes))


def _index(
    args: argparse.Namespace,
    source: Path,
    cfg: dict,
    evaluations: int,
    score: tuple[float, float, int],
    start: str | None = None,
) -> int:
    """Copy ``source`` into the zoo with its score, and say so."""
    from wnchl import zoo

    e = zoo.add(
        args.name,
        source,
        strategy=str(cfg.get("es")),
        evaluations=evaluations,
        test_mean=score[0],
        test_std=score[1],
        test_episodes=score[2],
        start=start,
        directory=Path(args.dir) if args.dir else None,
    )
    print(f"added zoo:{e['name']} ({e['task']} {e['model']}, test {e['test_mean']:.1f})")
    return 0


def _fresh_score(source: Path, episodes: int, workers: int) -> tuple[float, float, int]:
    """Mean, std and count over ``episodes`` episodes no study mark has scored (Ant:
    :func:`~wnchl.experiments.marks.fresh_seeds`; VSR: the validation terrains)."""
    from wnchl.experiments.marks import fresh_score

    s = fresh_score(source, episodes, workers)
    return float(s.mean()), float(s.std()), episodes


def run(args: argparse.Namespace) -> int:
    from wnchl import zoo

    if args.action == "add":
        return _add(args)
    items = zoo.entries()
    if args.json is not None:
        dest = args.json if args.json == "-" else check_output_file(args.json, "--json")
        emit_json(dest, [zoo.public(e) for e in items])
        if dest == "-":
            return 0
    if not items:
        print("the zoo is empty")
        return 0
    from wnchl.tasks.base import make_task

    for e in items:
        model = f"{e['model']} M_w={e['mw']}" if e["mw"] else e["model"]
        unit = make_task(e["task"]).fitness_unit  # Ant: progress reward; VSR: metres
        n = e.get("test_episodes")
        over = f" ({n} episodes)" if n else ""
        warm = "; warm start" if e.get("start") else ""  # evaluations include the start's
        print(
            f"zoo:{e['name']:<22} {e['task']:<16} {model:<13} {e['strategy']:<10} "
            f"{e['evaluations']:>7} evaluations  test {e['test_mean']:.1f} ± {e['test_std']:.1f} "
            f"{unit}{over}{warm}"
        )
    return 0
