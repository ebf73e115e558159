"""One command line: `--version`, the same flag names / value sets / defaults across
commands, one-line usage errors, and one progress helper for every long command."""

from __future__ import annotations

import argparse
import io
import json
import re
import subprocess
import sys
import time
from dataclasses import MISSING, fields
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest
from test_es_toytask import register_toy

import wnchl
from wnchl.cli import build_parser, main
from wnchl.progress import Progress, Ticking, resolve
from wnchl.train import TrainConfig

register_toy()
DOCS = Path(__file__).resolve().parents[1] / "docs" / "cli.md"
# Flags whose default differs between commands on purpose: docs/cli.md says why.
DIFFERENT_ON_PURPOSE = ("--arithmetic", "--episodes", "--model", "--mw", "--out")


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _effective_default(command: str, action: argparse.Action) -> object:
    """What a flag means when not given: train's flags default to None on the command
    line (so a config file can set them) and take TrainConfig's defaults."""
    if command == "train" and action.default is None:
        cfg = {
            f.name: f.default_factory() if f.default is MISSING else f.default  # type: ignore[misc]
            for f in fields(TrainConfig)
        }
        value = cfg.get(action.dest)
        empty = value in ("", None) or (isinstance(value, dict | list) and not value)
        return None if empty else value  # (an empty table of task options: none given)
    return action.default


def _shared_flags() -> dict[str, list[tuple[str, argparse.Action]]]:
    uses: dict[str, list[tuple[str, argparse.Action]]] = {}
    for name, p in _commands().items():
        for a in p._actions:
            for opt in a.option_strings:
                if opt not in ("-h", "--help"):
                    uses.setdefault(opt, []).append((name, a))
    return {k: v for k, v in uses.items() if len(v) > 1}


def test_version_is_the_package_version(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"wnchl {wnchl.__version__}"
    assert wnchl.__version__ == version("wnchl")  # pyproject.toml and the package agree


def test_a_shared_flag_has_one_value_set_and_one_default() -> None:
    shared = _shared_flags()
    for flag in ("--progress", "--dtype", "--json", "--model", "--target", "--workers"):
        assert flag in shared, flag
    for flag, uses in shared.items():
        choices = {n: tuple(a.choices) if a.choices else None for n, a in uses}
        assert len(set(choices.values())) == 1, (flag, choices)
        kinds = {n: (type(a).__name__, a.nargs, a.const, a.type or str) for n, a in uses}
        assert len(set(kinds.values())) == 1, (flag, kinds)
        if flag in DIFFERENT_ON_PURPOSE:
            continue
        defaults = {n: _effective_default(n, a) for n, a in uses}
        assert len(set(map(repr, defaults.values()))) == 1, (flag, defaults)


def test_every_default_that_differs_is_explained_in_docs() -> None:
    text = DOCS.read_text(encoding="utf-8")
    section = text.split("## Defaults that differ on purpose", 1)[1].split("\n## ", 1)[0]
    for flag in DIFFERENT_ON_PURPOSE:
        assert f"`{flag}`" in section, flag
    shared = _shared_flags()
    for flag in DIFFERENT_ON_PURPOSE:  # still shared and still different: else drop it here
        uses = shared[flag]
        assert len({repr(_effective_default(n, a)) for n, a in uses}) > 1, flag


def test_progress_is_the_same_everywhere_and_long_commands_have_it() -> None:
    cmds = _commands()
    for name in ("train", "eval", "verify", "render", "experiment"):
        opt = {o: a for a in cmds[name]._actions for o in a.option_strings}["--progress"]
        assert tuple(opt.choices) == ("auto", "bar", "lines", "off") and opt.default == "auto"


def test_usage_errors_are_one_line() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "wnchl.cli", "export", "p.policy", "--out", "x", "--dtype", "f16"],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1, res.stderr
    assert res.stderr.startswith("wnchl export: error: argument --dtype: invalid choice")


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_modes() -> None:
    assert resolve("auto", io.StringIO()) == "off"  # not a terminal: quiet
    assert resolve("auto", _Tty()) == "bar"
    with pytest.raises(wnchl.WnchlError, match="unknown progress mode"):
        resolve("fancy")
    # lines: one line per tenth of the work, each with N/M and an ETA
    out = io.StringIO()
    with Progress(20, desc="job", unit="ep", mode="lines", stream=out) as p:
        for _ in range(20):
            p.update()
    lines = out.getvalue().splitlines()
    assert len(lines) == 10
    assert lines[0].startswith("job: 2/20 ep (10 %)") and "ETA " in lines[0]
    assert lines[-1].startswith("job: 20/20 ep (100 %)")
    # the bar shows N/M and elapsed<remaining
    out = _Tty()
    with Progress(5, desc="job", unit="ep", mode="bar", stream=out) as p:
        p.update(1)
        time.sleep(0.3)  # past the bar's redraw interval
        p.update(1)
    assert re.search(r"2/5 \[\d\d:\d\d<\d\d:\d\d", out.getvalue()), out.getvalue()
    # off / auto off a terminal: nothing at all
    out = io.StringIO()
    with Progress(5, desc="job", unit="ep", mode="auto", stream=out) as p:
        p.update(5)
    assert out.getvalue() == ""


def test_ticking_counts_steps_and_is_otherwise_the_controller() -> None:
    rules = np.random.default_rng(0).uniform(-1, 1, (9, 5))
    pol = wnchl.make_policy("nchl", (3, 4, 2), rules)
    ref = pol.controller()
    ref.reset()
    out = io.StringIO()
    x = np.array([0.3, -0.2, 0.9])
    with Progress(7, desc="t", unit="step", mode="lines", stream=out) as p:
        t = Ticking(pol.controller(), p)
        assert t.controller() is t and t.n_in == 3
        t.reset()
        for _ in range(7):
            assert np.array_equal(t.step(x), ref.step(x))  # the same plastic controller
        assert all(
            np.array_equal(a, b) for a, b in zip(t.activations, ref.activations, strict=True)
        )
    assert p.n == 7 and out.getvalue().splitlines()[-1].startswith("t: 7/7 step")


def test_eval_with_workers_reports_every_episode(tmp_path: Path, capsys) -> None:
    from wnchl.train import make_config, train

    run = tmp_path / "run"
    cfg = dict(task="toy-target", model="nchl", es="es1", pop=4, gens=1, out=str(run))
    train(make_config({**cfg, "plugins": ["test_es_toytask"]}), progress="off")
    args = ["eval", str(run), "--episodes", "6", "--workers", "2", "--progress", "lines"]
    assert main(args) == 0
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.startswith("eval toy-target")]
    assert lines[-1].startswith("eval toy-target: 6/6 ep (100 %)"), captured.err
    assert len(lines) == 6  # one per tenth: every one of 6 episodes crosses a tenth
    # --json without a file: only the JSON on stdout
    assert main(["eval", str(run), "--episodes", "3", "--json", "--progress", "off"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["scores"]) == 3
