"""Flags shared by several commands, each defined once: one name, one value set, one default.

``tests/test_cli_consistency.py`` checks that every flag used by more than one command
has the same choices and default everywhere (docs/cli.md lists the few whose default
differs on purpose, and why).
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from typing import Any

from wnchl.vocab import ACTIVATION_DTYPES, ARITHMETICS, DTYPES, MODELS, PROGRESS, TARGET_NAMES

# export writes float32 (what a microcontroller runs); verify checks that same export and,
# on the host, its float64 build in closed loop too (see wnchl.commands.verify).
DEFAULT_DTYPE = "float32"


def add_task_arg(p: argparse.ArgumentParser, help_: str) -> None:
    p.add_argument(
        "--task-arg",
        dest="task_kwargs",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help=help_,
    )


def parse_task_args(items: list[str] | None) -> dict[str, Any]:
    """``--task-arg`` values: TOML syntax for the value (numbers, true/false, "strings");
    bare words stay strings."""
    from wnchl.errors import ConfigError

    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--task-arg wants KEY=VALUE, got {item!r}")
        try:
            out[key] = tomllib.loads(f"v = {val}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = val
    return out


def add_progress(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--progress",
        choices=PROGRESS,
        default="auto",
        help="progress display: auto (a bar on a terminal, default), bar, lines, off",
    )


def add_json(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--json",
        nargs="?",
        const="-",
        default=None,
        metavar="FILE",
        help=f"also write {what} as JSON to FILE; without FILE (or -): print only the JSON",
    )


def add_dtype(p: argparse.ArgumentParser, help_: str) -> None:
    p.add_argument("--dtype", choices=DTYPES, default=DEFAULT_DTYPE, help=help_)


def add_activation_dtype(p: argparse.ArgumentParser, help_: str) -> None:
    # None: the arithmetic's own (float; int8 with --arithmetic fixed; eval: the policy's)
    p.add_argument("--activation-dtype", choices=ACTIVATION_DTYPES, default=None, help=help_)


def add_arithmetic(p: argparse.ArgumentParser, help_: str) -> None:
    # None: the policy's own (the one it was trained with), else float; train: float
    p.add_argument("--arithmetic", choices=ARITHMETICS, default=None, help=help_)


def add_model_conversion(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", choices=MODELS, help="convert the policy to this model first")
    p.add_argument("--mw", type=int, help="window length M_w of --model wnchl")


def add_target(p: argparse.ArgumentParser, help_: str) -> None:
    p.add_argument("--target", choices=TARGET_NAMES, help=f"{help_} ({', '.join(TARGET_NAMES)})")


def json_to_stdout(args: argparse.Namespace) -> bool:
    """``--json`` without a file: the JSON replaces the text report on stdout."""
    return getattr(args, "json", None) == "-"


def emit_json(dest: Any, data: Any) -> None:
    """Write ``data`` as JSON to ``dest`` (a checked output path) or stdout (``"-"``)."""
    from wnchl.outputs import write_output

    text = json.dumps(data, indent=2, default=float) + "\n"
    if dest == "-":
        sys.stdout.write(text)
    else:
        write_output(dest, text)
