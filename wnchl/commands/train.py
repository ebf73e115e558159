"""``wnchl train``: evolve a policy on a task (or ``--resume`` a run).

Every flag has a config key of the same name (dashes -> underscores); precedence is
defaults < ``--recipe NAME`` < ``--config run.toml`` < flags. A recipe is a config shipped
with the package (``--recipe list`` shows them). The run directory keeps the resolved
config. ``--portfolio K`` runs K searches sharing ``--max-evals`` and keeps the best on
validation episodes (:mod:`wnchl.portfolio`; ``--race-at EVALS``: the pick is made at EVALS
and the picked search goes on alone); ``--resume`` continues either kind.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from wnchl.commands.flags import add_task_arg, parse_task_args
from wnchl.errors import ConfigError
from wnchl.es import STRATEGIES
from wnchl.heldout import BEST_TESTED
from wnchl.parallel import BACKENDS
from wnchl.rundir import RECOMMENDED
from wnchl.train import PORTFOLIO_KEYS, load_config_file, make_config, resume, train
from wnchl.vocab import (
    ACTIVATION_DTYPES,
    ARITHMETICS,
    ES1_RECOMMEND,
    INPUT_ACTIVATIONS,
    MODELS,
    PROGRESS,
    W0_INITS,
)

# (flag, type, help); the config key is the flag without dashes.
_FLAGS: list[tuple[str, Any, str]] = [
    ("--task", str, "task preset, e.g. ant-medium, vsr-worm-high, gym:Pendulum-v1"),
    ("--model", str, f"controller model: {', '.join(MODELS)} (default nchl)"),
    ("--mw", int, "WNcHL window length M_w"),
    ("--es", str, f"strategy: {', '.join(STRATEGIES)} (default es1)"),
    ("--pop", int, "population size (es1 40, es2 500, pgpe / openai-es 100, cmaes 4+3 ln D)"),
    ("--gens", int, "generations (default 500; no limit under --max-evals)"),
    (
        "--max-evals",
        int,
        "budget in evaluations (one episode each; K per genome with --episodes K): "
        "the run stops before a generation that would exceed it",
    ),
    (
        "--sigma",
        float,
        "mutation / noise std (es1 0.35, es2 / openai-es 0.1, cmaes 0.35, pgpe 15·max_speed/√D)",
    ),
    ("--lr", float, "learning rate (es2 0.2, openai-es Adam 0.01, pgpe ClipUp max_speed/2)"),
    ("--lr-decay", float, "es2 lr decay per generation (0.995)"),
    ("--sigma-decay", float, "σ decay per generation (es2 0.999; es1 / openai-es 1 = none)"),
    ("--lr-min", float, "es2: lr decays while above this (0.001)"),
    ("--sigma-min", float, "es2 / es1 / openai-es: σ decays while above this (0.01 / 0 / 0)"),
    ("--parents", int, "es1: how many of the best are averaged (pop // 4)"),
    (
        "--recommend",
        str,
        "es1: the solution the run recommends and tests: elite (the paper's) or mean "
        "(the mean of the n best; the steadier walker on the Ant)",
    ),
    ("--init-range", float, "es1/random: generation 0 is U(-r, r) (1.0); cmaes start mean"),
    (
        "--init-std",
        float,
        "es2 / pgpe / openai-es (1.0), cmaes (0: use init-range): start mean N(0, s²·I)",
    ),
    ("--max-speed", float, "pgpe: ClipUp's largest step of the centre, L2 (0.15)"),
    ("--momentum", float, "pgpe: ClipUp's momentum (0.9)"),
    ("--sigma-lr", float, "pgpe: learning rate of the per-coordinate σ (0.1)"),
    ("--sigma-max-change", float, "pgpe: largest relative σ change per generation (0.2)"),
    ("--weight-decay", float, "openai-es: L2 pull of the mean towards 0 (0.001)"),
    ("--beta1", float, "openai-es: Adam β1 (0.9)"),
    ("--beta2", float, "openai-es: Adam β2 (0.999)"),
    ("--seed", int, "run seed: all noise and episode seeds derive from it (0)"),
    ("--episodes", int, "episodes per evaluation K; fitness is their mean (1)"),
    ("--max-steps", int, "episode length limit (the task's own by default)"),
    ("--eta", float, "fixed η for every rule (the task's own setting by default)"),
    ("--input-activation", str, "φ on observations: tanh or identity (tanh)"),
    (
        "--init-policy",
        str,
        "warm start: the search starts at this policy's genome (a policy file, run dir or "
        "zoo:NAME of the same net; NcHL and WNcHL start each other)",
    ),
    ("--w0", str, "initial weights of hl/nchl: zeros or uniform (zeros)"),
    ("--arithmetic", str, f"controller arithmetic: {', '.join(ARITHMETICS)} (float)"),
    (
        "--activation-dtype",
        str,
        f"stored activations: {', '.join(ACTIVATION_DTYPES)} (float; int8 with fixed)",
    ),
    ("--workers", int, "evaluation workers (1)"),
    ("--backend", str, f"evaluation backend: {', '.join(BACKENDS)} (process)"),
    ("--address", str, "ray cluster address (default: start a local Ray)"),
    ("--out", str, "run directory (runs/run)"),
    ("--checkpoint-every", int, "write the checkpoint every N generations (1)"),
    (
        "--test-every",
        int,
        "score the recommended solution on held-out episodes every N evaluations and at "
        "the budget (needs --max-evals; not counted in it; 0: no tests): "
        "RUN/test_scores.jsonl, RUN/best_tested.policy",
    ),
    ("--test-episodes", int, "held-out episodes per test (20)"),
]


# The value sets argparse shows and checks (a config file's values are checked by make_config).
_CHOICES: dict[str, tuple[str, ...]] = {
    "--model": MODELS,
    "--es": tuple(STRATEGIES),
    "--backend": BACKENDS,
    "--input-activation": INPUT_ACTIVATIONS,
    "--w0": W0_INITS,
    "--recommend": ES1_RECOMMEND,
    "--arithmetic": ARITHMETICS,
    "--activation-dtype": ACTIVATION_DTYPES,
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="evolve a policy on a task",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", metavar="FILE", help="run config (TOML or JSON)")
    p.add_argument(
        "--recipe",
        metavar="NAME",
        help="start from a shipped recipe, e.g. ant-fast (`--recipe list` shows them)",
    )
    p.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR exactly")
    p.add_argument(
        "--portfolio",
        type=int,
        default=None,
        metavar="K",
        help="run K searches (seeds K·seed .. K·seed+K-1) that share --max-evals, and keep "
        "the best on validation episodes: OUT/search<i>/, OUT/pick.json, "
        "OUT/recommended.policy",
    )
    p.add_argument(
        "--pick-episodes",
        type=int,
        default=None,
        metavar="N",
        help="--portfolio: validation episodes a search's solution plays (10; in the budget)",
    )
    p.add_argument(
        "--race-at",
        type=int,
        default=None,
        metavar="EVALS",
        help="--portfolio: a race: every search runs to EVALS evaluations, the pick is made "
        "there, and the picked search alone goes on with the rest of --max-evals",
    )
    for flag, typ, help_ in _FLAGS:
        p.add_argument(flag, type=typ, default=None, help=help_, choices=_CHOICES.get(flag))
    p.add_argument(
        "--tensorboard",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also log each generation to RUN/tensorboard (pip install 'wnchl[tensorboard]')",
    )
    p.add_argument(
        "--wandb",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also log each generation to Weights & Biases (pip install 'wnchl[wandb]'; "
        "WANDB_MODE=offline keeps it in RUN/wandb)",
    )
    p.add_argument(
        "--elite-reeval",
        action="store_true",
        default=None,
        help="es1: evaluate the elite again every generation (mean of its evaluations)",
    )
    p.add_argument(
        "--no-retry",
        dest="retry",
        action="store_false",
        default=None,
        help="fail at the first bad evaluation instead of retrying it once",
    )
    p.add_argument(
        "--plugin",
        dest="plugins",
        action="append",
        default=None,
        metavar="MODULE",
        help="module to import in every worker (registers your own tasks)",
    )
    add_task_arg(p, "keyword argument for the task factory")
    p.add_argument(
        "--progress",
        choices=PROGRESS,
        default="auto",
        help="progress display (auto: a bar on a terminal, lines otherwise)",
    )
    p.set_defaults(func=run)


def cli_values(args: argparse.Namespace) -> dict[str, Any]:
    keys = [f[0][2:].replace("-", "_") for f in _FLAGS] + ["retry", "plugins", "elite_reeval"]
    keys += ["tensorboard", "wandb"]
    vals = {k: getattr(args, k) for k in keys if getattr(args, k) is not None}
    if args.task_kwargs is not None:
        vals["task_kwargs"] = parse_task_args(args.task_kwargs)
    return vals


def _list_recipes() -> int:
    from wnchl.recipes import description, recipe_names

    for name in recipe_names():
        print(f"{name}: {description(name)}")
    return 0


def _merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    """``top`` over ``base``; their ``task_kwargs`` tables are merged key by key."""
    out = {**base, **top}
    if "task_kwargs" in base and "task_kwargs" in top:
        out["task_kwargs"] = {**base["task_kwargs"], **top["task_kwargs"]}
    return out


def run(args: argparse.Namespace) -> int:
    if args.recipe == "list":
        return _list_recipes()
    from wnchl import portfolio

    flags = cli_values(args)
    several = {k: getattr(args, k) for k in PORTFOLIO_KEYS if getattr(args, k) is not None}
    if args.resume:
        if args.config or args.recipe:
            which = "--config" if args.config else "--recipe"
            raise ConfigError(f"--resume takes its settings from the run; drop {which}")
        if portfolio.is_portfolio(args.resume):
            flags.update(several)  # refused: a portfolio keeps its searches
            return _report_portfolio(
                portfolio.resume_portfolio(args.resume, overrides=flags, progress=args.progress)
            )
        if several:
            raise ConfigError(f"{args.resume} is a single run, not a portfolio; drop --portfolio")
        result = resume(args.resume, overrides=flags, progress=args.progress)
    else:
        values: dict[str, Any] = {}
        if args.recipe:
            from wnchl.recipes import load_recipe

            values = load_recipe(args.recipe)
        if args.config:
            values = _merge(values, load_config_file(args.config))
        values = _merge(values, {**flags, **several})
        several = {k: values.pop(k) for k in PORTFOLIO_KEYS if k in values}
        source = args.config or (f"recipe {args.recipe}" if args.recipe else "command line")
        cfg = make_config(values, source=source)
        if "portfolio" in several:
            episodes = several.get("pick_episodes", portfolio.DEFAULT_PICK_EPISODES)
            return _report_portfolio(
                portfolio.train_portfolio(
                    cfg,
                    several["portfolio"],
                    episodes,
                    race_at=several.get("race_at"),
                    progress=args.progress,
                )
            )
        if several:
            raise ConfigError(f"{next(iter(several))} goes with --portfolio K")
        result = train(cfg, progress=args.progress)
    if result.interrupted:
        print(
            f"interrupted after {result.generations} generation(s); checkpoint written. "
            f"Continue with: wnchl train --resume {result.run_dir}",
            file=sys.stderr,
        )
        return 130
    print(
        f"done: {result.generations} generations, best fitness {result.best_fitness:.6g} "
        f"(generation {result.best_generation}); policy: {result.run_dir / 'best.policy'}"
    )
    recommended = result.run_dir / RECOMMENDED
    if recommended.exists():
        # The best single episode is often a lucky one; the strategy's own pick is the
        # one the learning study scores on held-out episodes.
        kind = _solution_kind(recommended)
        print(f"recommended solution ({kind}): {recommended}")
    tested = result.run_dir / BEST_TESTED
    if tested.exists():
        print(_best_tested_line(tested))
    return 0


def _report_portfolio(result: Any) -> int:
    """The portfolio's outcome: how to go on, or its pick and what it spent."""
    from wnchl.heldout import read_scores
    from wnchl.rundir import RECOMMENDED
    from wnchl.selection import pick_table

    if result.interrupted:
        print(
            f"interrupted in {result.stopped_in}; its "
            "checkpoint is written. "
            f"Continue with: wnchl train --resume {result.run_dir}",
            file=sys.stderr,
        )
        return 130
    pick = result.pick
    for line in pick_table(pick):
        print(line)
    if pick.get("race_at"):
        print(
            f"a race: picked at {pick['race_at']} evaluations; {pick['picked']} went on to "
            f"{pick['final_evals']}"
        )
    chosen = result.run_dir / pick["picked"]
    scores = read_scores(chosen)
    if scores:  # the searches' own held-out tests, at its last mark
        last = scores[max(scores)]
        print(
            f"{pick['picked']}'s held-out test at {last['mark']} evaluations: "
            f"{last['mean']:.1f} ± {last['std']:.1f} over {len(last['scores'])} episodes"
        )
    print(
        f"done: {len(result.searches)} searches, {pick['search_evaluations']} evaluations "
        f"+ {pick['evaluations']} for the pick = {pick['total_evaluations']}; "
        f"recommended solution ({pick['picked']}'s): {result.run_dir / RECOMMENDED}"
    )
    return 0


def _best_tested_line(path: Path) -> str:
    from wnchl.policyfile import read_policy_file

    meta = read_policy_file(path)[0].get("meta", {})
    return (
        f"best-tested solution ({meta.get('solution', 'recommended')} at "
        f"{meta.get('mark')} evaluations, {meta.get('test_mean', float('nan')):.1f} ± "
        f"{meta.get('test_std', float('nan')):.1f} over {meta.get('test_episodes')} held-out "
        f"episodes, which picked it): {path}"
    )


def _solution_kind(path: Path) -> str:
    from wnchl.policyfile import read_policy_file

    return str(read_policy_file(path)[0].get("meta", {}).get("solution", "recommended"))
