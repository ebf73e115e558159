"""``wnchl train``: evolve a policy on a task (or ``--resume`` a run).

Every flag has a config key of the same name (dashes -> underscores); precedence is
defaults < ``--config run.toml`` < flags. The run directory keeps the resolved config.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from typing import Any

from wnchl.errors import ConfigError
from wnchl.es import STRATEGIES
from wnchl.parallel import BACKENDS
from wnchl.train import load_config_file, make_config, resume, train
from wnchl.vocab import ACTIVATION_DTYPES, ARITHMETICS, MODELS

# (flag, type, help); the config key is the flag without dashes.
_FLAGS: list[tuple[str, Any, str]] = [
    ("--task", str, "task preset, e.g. ant-medium, vsr-worm-high, gym:Pendulum-v1"),
    ("--model", str, f"controller model: {', '.join(MODELS)} (default nchl)"),
    ("--mw", int, "WNcHL window length M_w"),
    ("--es", str, f"strategy: {', '.join(STRATEGIES)} (default es1)"),
    ("--pop", int, "population size (es1 40, es2 500, cmaes 4+3 ln D)"),
    ("--gens", int, "generations (default 500)"),
    ("--sigma", float, "mutation / noise std (es1 0.35, es2 0.1, cmaes 0.35)"),
    ("--lr", float, "es2 learning rate (0.2)"),
    ("--lr-decay", float, "es2 lr decay per generation (0.995)"),
    ("--sigma-decay", float, "es2 σ decay per generation (0.999)"),
    ("--lr-min", float, "es2: lr decays while above this (0.001)"),
    ("--sigma-min", float, "es2: σ decays while above this (0.01)"),
    ("--parents", int, "es1: how many of the best are averaged (pop // 4)"),
    ("--init-range", float, "es1/random: generation 0 is U(-r, r) (1.0); cmaes start mean"),
    ("--seed", int, "run seed: all noise and episode seeds derive from it (0)"),
    ("--episodes", int, "episodes per evaluation K; fitness is their mean (1)"),
    ("--max-steps", int, "episode length limit (the task's own by default)"),
    ("--eta", float, "fixed η for every rule (the task's own setting by default)"),
    ("--input-activation", str, "φ on observations: tanh or identity (tanh)"),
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
]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="evolve a policy on a task",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", metavar="FILE", help="run config (TOML or JSON)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR exactly")
    for flag, typ, help_ in _FLAGS:
        p.add_argument(flag, type=typ, default=None, help=help_)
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
    p.add_argument(
        "--task-arg",
        dest="task_kwargs",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help="keyword argument for the task factory",
    )
    p.add_argument(
        "--progress",
        choices=("auto", "bar", "lines", "off"),
        default="auto",
        help="progress display (auto: a bar on a terminal, lines otherwise)",
    )
    p.set_defaults(func=run)


def _parse_task_args(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--task-arg wants KEY=VALUE, got {item!r}")
        try:  # TOML syntax for the value (numbers, true/false, "strings"); bare words stay str
            out[key] = tomllib.loads(f"v = {val}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = val
    return out


def cli_values(args: argparse.Namespace) -> dict[str, Any]:
    keys = [f[0][2:].replace("-", "_") for f in _FLAGS] + ["retry", "plugins"]
    vals = {k: getattr(args, k) for k in keys if getattr(args, k) is not None}
    if args.task_kwargs is not None:
        vals["task_kwargs"] = _parse_task_args(args.task_kwargs)
    return vals


def run(args: argparse.Namespace) -> int:
    flags = cli_values(args)
    if args.resume:
        if args.config:
            raise ConfigError("--resume takes its settings from the run; drop --config")
        result = resume(args.resume, overrides=flags, progress=args.progress)
    else:
        values = load_config_file(args.config) if args.config else {}
        if "task_kwargs" in values and "task_kwargs" in flags:
            flags["task_kwargs"] = {**values["task_kwargs"], **flags["task_kwargs"]}
        values.update(flags)
        cfg = make_config(values, source=args.config or "command line")
        result = train(cfg, progress=args.progress)
    if result.interrupted:
        print(
            f"interrupted after generation {result.generations}; checkpoint written. "
            f"Continue with: wnchl train --resume {result.run_dir}",
            file=sys.stderr,
        )
        return 130
    print(
        f"done: {result.generations} generations, best fitness {result.best_fitness:.6g} "
        f"(generation {result.best_generation}); policy: {result.run_dir / 'best.policy'}"
    )
    return 0
