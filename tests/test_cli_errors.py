"""The command line: a user mistake is one line and exit 2 (never a traceback), run files
are never overwritten by an output flag, Ctrl-C is "interrupted" and exit 130, and a
killed run's workers leave quietly."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_es_toytask import register_toy

from wnchl.cli import main
from wnchl.limits import WORKERS_PER_CORE, cores
from wnchl.rundir import RunDir
from wnchl.train import make_config, read_log, to_toml, train

register_toy()
TESTS = str(Path(__file__).parent)
ENV = {**os.environ, "PYTHONPATH": TESTS + os.pathsep + os.environ.get("PYTHONPATH", "")}
TOY = ["--task", "toy-target", "--plugin", "test_es_toytask", "--progress", "off"]


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "run"
    cfg = dict(task="toy-target", model="nchl", es="es1", pop=6, gens=2, out=str(out))
    train(make_config({**cfg, "plugins": ["test_es_toytask"]}), progress="off")
    return out


def _error(capsys, argv: list[str]) -> str:
    """Run the CLI, expect exit 2 and exactly one line on stderr; return it."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"wnchl {argv[0]}: error: "), err
    return err


def test_issue_cases_are_one_line_errors(run: Path, tmp_path: Path, capsys) -> None:
    o = str(tmp_path / "o")
    policy = str(run / "best.policy")
    cases = [
        (["train", *TOY, "--pop", "1000000000000", "--out", o], "pop must be <= 100000"),
        (
            ["train", "--task", "toy-target", "--plugin", "no_such_mod", "--out", o],
            "plugin 'no_such_mod' cannot be imported",
        ),
        (["verify", policy, "--seed", "-1"], "--seed must be >= 0, got -1"),
        (["render", policy, "--seed", "-1", "--out", f"{o}.gif"], "--seed must be >= 0"),
        (["render", policy, "--seconds", "inf", "--out", f"{o}.gif"], "--seconds must be in"),
        (["render", policy, "--seconds", "nan", "--out", f"{o}.gif"], "--seconds must be in"),
        (["plot", str(run), "--out", "x.xyz"], "unknown image format '.xyz' (supported:"),
        (["train", *TOY, "--config", "/dev/zero", "--out", o], "larger than 1048576 bytes"),
        (
            ["export", policy, "--model", "wnchl", "--mw", "1000000000", "--out", o],
            "--mw must be in [1, 10000]",
        ),
        (["export", policy, "--name", "startup", "--out", o], "collides with a runtime file"),
        (["eval", policy, "--workers", "100000"], "--workers must be in [1, "),
        # Found by hand (2026-12-24): each used to fail late, or not at all.
        (["export", policy, "--name", "wnchl", "--out", o], "belongs to the C runtime"),
        (
            ["export", policy, "--dtype", "float64", "--target", "cortex-m4", "--out", o],
            "float64 is not available on cortex-m4",
        ),
        (["train", *TOY, "--pop", "6", "--max-evals", "5", "--out", o], "less than one gen"),
        (["params", "--mw", "10001"], "--mw must be in [1, 10000]"),
        (["train", *TOY, "--address", "1.2.3.4:1", "--out", o], "goes with backend ray"),
        (["eval", str(tmp_path)], "a directory without best.policy"),
        (["export", policy, "--out", f"{policy}/sub"], "is not a directory"),  # a file on the way
        (["export", str(tmp_path), "--out", o], "a directory without best.policy"),
        (
            ["train", "--task", "gym:Pendulum-v1", "--task-arg", "hidden=true", "--out", o],
            "hidden must be an int or a list of ints, got True",
        ),
    ]
    if Path("/proc/self").exists():  # a directory no file can be made in, before the work
        cases.append((["eval", policy, "--json", "/proc/x"], "cannot write in /proc"))
        cases.append((["export", policy, "--out", "/proc/x/y"], "cannot write in /proc"))
    for argv, message in cases:
        assert message in _error(capsys, argv), argv
    # A usage error names its command (argparse exits itself), extra arguments too.
    with pytest.raises(SystemExit) as stop:
        main(["eval", policy, policy])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err == f"wnchl eval: error: unrecognized arguments: {policy}\n"
    assert not os.path.exists(o)
    cap = WORKERS_PER_CORE * cores()
    err = _error(capsys, ["train", *TOY, "--workers", "100000", "--out", o])
    assert f"workers must be in [1, {cap}] ({WORKERS_PER_CORE} x the {cores()} cores" in err


def test_plot_names_a_log_record_without_the_metric(run: Path, tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(run, bad)
    log = bad / "log.jsonl"
    recs = [{k: v for k, v in r.items() if k != "best_so_far"} for r in read_log(bad)]
    log.write_text("".join(json.dumps(r) + "\n" for r in recs))
    err = _error(capsys, ["plot", str(bad), "--out", str(tmp_path / "f.png")])
    assert "log.jsonl, line 1: no number 'best_so_far'" in err
    assert main(["plot", str(bad), "--metric", "best", "--out", str(tmp_path / "f.png")]) == 0


def test_output_flags_never_overwrite_run_files(run: Path, tmp_path: Path, capsys) -> None:
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    policy = str(run / "best.policy")
    disguised = tmp_path / "scores.json"  # a policy file under another name
    shutil.copyfile(run / "best.policy", disguised)
    cases = [
        (["eval", str(run), "--episodes", "1", "--json", policy], "would overwrite a policy file"),
        (["eval", str(run), "--episodes", "1", "--json", str(disguised)], "a policy file"),
        (["verify", policy, "--json", str(run / "checkpoint.npz")], "would overwrite a checkpoint"),
        (["verify", policy, "--json", str(run / "log.jsonl")], "would overwrite a run log"),
        (["verify", policy, "--json", str(run / "config.json")], "the run's config.json"),
        (["plot", str(run), "--out", str(run / "log.jsonl")], "would overwrite a run log"),
        (["eval", str(run), "--episodes", "1", "--json", str(run)], "is a directory"),
    ]
    for argv, message in cases:
        assert message in _error(capsys, argv), argv
    link = tmp_path / "link.json"
    link.symlink_to(run / "checkpoint.npz")
    assert "a checkpoint" in _error(capsys, ["eval", str(run), "--json", str(link)])
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before
    assert disguised.read_bytes() == before["best.policy"]
    # An ordinary file is still written, atomically and in full.
    assert main(["eval", str(run), "--episodes", "2", "--json", str(tmp_path / "s.json")]) == 0
    assert len(json.loads((tmp_path / "s.json").read_text())["scores"]) == 2


def test_config_values_config_toml_cannot_hold_are_refused(tmp_path: Path, capsys) -> None:
    base = dict(task="toy-target", plugins=["test_es_toytask"], out=str(tmp_path / "r"))
    bad = [
        ({"task_kwargs": {"steps": None}}, "null values are not supported"),
        ({"task_kwargs": {"steps": 2**64}}, "out of the 64-bit integer range"),
        ({"gens": 2**70}, "out of the 64-bit integer range"),
        ({"task": "toy\ud800"}, "not valid Unicode"),
    ]
    for extra, message in bad:
        cfg = tmp_path / "c.json"
        cfg.write_text(json.dumps({**base, **extra}))
        assert message in _error(capsys, ["train", "--config", str(cfg), "--progress", "off"])
    # Keys and strings that need TOML's own escaping are written so they read back.
    import tomllib

    odd = {"task": 'toy"\\\x7f\x01é😀', "task_kwargs": {"a b": 1, "x.y": "\t", "": [1, 2]}}
    assert tomllib.loads(to_toml(odd)) == odd


def test_ctrl_c_early_is_interrupted_exit_130(tmp_path: Path) -> None:
    # SIGINT to the whole process group (as a terminal's Ctrl-C), at moments from the first
    # instruction of wnchl's CLI on: while the command modules import, while the run starts.
    # An interval timer in this process (not a thread, whose start the main thread would wait
    # for inside the harness) fires the group-wide SIGINT once main() is running.
    # SIGINT as a terminal gives it: a suite started in the background by a shell without
    # job control inherits it ignored, and Python keeps an ignored SIGINT ignored.
    code = (
        "import os, signal, sys\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "from wnchl.cli import main\n"
        "signal.signal(signal.SIGALRM, lambda *_: os.killpg(0, signal.SIGINT))\n"
        "signal.setitimer(signal.ITIMER_REAL, float(sys.argv[1]))\n"
        "sys.exit(main(sys.argv[2:]))\n"
    )
    for k, delay in enumerate((0.001, 0.03, 0.1, 0.3, 0.6)):
        out = tmp_path / f"r{k}"
        argv = ["train", *TOY, "--gens", "400", "--workers", "2", "--out", str(out)]
        proc = subprocess.run(
            [sys.executable, "-c", code, str(delay), *argv],
            env=ENV,
            capture_output=True,
            text=True,
            start_new_session=True,
            timeout=120,
        )
        assert proc.returncode == 130, (delay, proc.stderr)
        assert proc.stderr.count("\n") == 1 and "interrupted" in proc.stderr, proc.stderr


def _running(argv: list[str], out: Path, logged: int) -> subprocess.Popen:
    """`wnchl ARGV --workers 2 --out OUT` in a child process, once it has logged
    ``logged`` generations (stderr piped, as text)."""
    code = "import sys; from wnchl.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *argv, "--workers", "2", "--out", str(out)],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    while not ((out / "log.jsonl").exists() and len(read_log(out)) >= logged):
        assert time.time() < deadline and proc.poll() is None, "the run did not get going"
        time.sleep(0.05)
    return proc


@pytest.mark.slow
def test_killing_a_run_ends_its_workers_quietly(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["train", *TOY, "--task-arg", "steps=1500", "--pop", "16", "--gens", "50"]
    proc = _running(argv, out, logged=1)
    time.sleep(0.3)  # the workers are in the middle of generation 1
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    t0 = time.time()
    err = proc.stderr.read()  # EOF once every process holding stderr (the workers) is gone
    assert time.time() - t0 < 5, "the workers outlived their parent"
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    RunDir.open(out).close()  # and nobody holds the run's lock


def test_sigterm_stops_a_run_as_ctrl_c_does_exit_143(tmp_path: Path) -> None:
    # kill, timeout and batch schedulers stop with SIGTERM: the run writes its checkpoint
    # (every logged generation in it), says how to resume, its workers end, and the
    # resumed run logs exactly what an uninterrupted one does.
    from wnchl.checkpoint import read_checkpoint

    out = tmp_path / "run"
    argv = ["train", *TOY, "--task-arg", "steps=1500", "--pop", "16", "--gens", "40"]
    proc = _running(argv, out, logged=2)
    proc.send_signal(signal.SIGTERM)
    t0 = time.time()
    err = proc.stderr.read()  # EOF once the parent and its workers are gone
    assert proc.wait(timeout=30) == 143, err
    assert time.time() - t0 < 10, "the stop waited for the run (or the workers lingered)"
    assert "Traceback" not in err and "Continue with: wnchl train --resume" in err, err
    logged = len(read_log(out))
    assert 2 <= logged < 40
    # The checkpoint holds every logged generation, or all but the last when the signal
    # came between the log line and the commit (the resume then redoes that one, exactly).
    assert read_checkpoint(out).state.generation in (logged - 1, logged)
    RunDir.open(out).close()  # the lock is released
    gens = str(logged + 2)
    assert main(["train", "--resume", str(out), "--gens", gens, "--progress", "off"]) == 0
    full = tmp_path / "full"
    assert main([*argv, "--gens", gens, "--out", str(full)]) == 0
    strip = ("wall_time", "gen_time")
    assert [{k: v for k, v in r.items() if k not in strip} for r in read_log(out)] == [
        {k: v for k, v in r.items() if k not in strip} for r in read_log(full)
    ], "the resumed run differs from an uninterrupted one"


def test_eval_says_which_task_options_it_uses_and_takes_others(tmp_path: Path, capsys) -> None:
    # A policy trained on short episodes used to be scored on short episodes without a
    # word, and eval had no way to ask for others.
    run = tmp_path / "short"
    assert main(["train", *TOY, "--task-arg", "steps=3", "--pop", "4", "--gens", "1",
                 "--out", str(run)]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["eval", str(run), "--episodes", "1"]) == 0
    assert "task options: steps=3 (as trained)" in capsys.readouterr().out
    assert main(["eval", str(run), "--episodes", "1", "--task-arg", "steps=5", "--json", "-"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["task_kwargs"] == {"steps": 5}
    assert "task options: steps=5\n" in cap.err  # the JSON alone on stdout


def test_a_ctrl_c_python_swallows_is_delivered_again() -> None:
    # A KeyboardInterrupt raised inside a weakref callback (as a Ctrl-C landing in
    # importlib's module-lock callback) is printed and dropped by Python; main() sends
    # the signal again, so the command still stops with exit 130 and one line.
    code = (
        "import signal, sys, time, weakref\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "import wnchl.cli as cli\n"
        "class O: pass\n"
        "held = [O()]\n"
        "def cb(_): raise KeyboardInterrupt\n"
        "ref = weakref.ref(held[0], cb)\n"
        "run = cli._run\n"
        "def slow(argv, name):\n"
        "    held.clear()  # the callback's KeyboardInterrupt is unraisable here\n"
        "    time.sleep(2)\n"
        "    return run(argv, name)\n"
        "cli._run = slow\n"
        "sys.exit(cli.main(['zoo']))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], env=ENV, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr == "wnchl: interrupted\n", proc.stderr


def test_a_stop_wrapped_by_python_is_still_a_stop(monkeypatch, capsys) -> None:
    # Python 3.11 wraps a Ctrl-C that lands in a class's __set_name__ (while a module
    # imports) in a RuntimeError; the CLI reports the stop, and other errors still raise.
    from wnchl import cli

    def wrapped(argv, name):
        raise RuntimeError("Error calling __set_name__") from KeyboardInterrupt()

    monkeypatch.setattr(cli, "_run", wrapped)
    assert cli.main(["params"]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "interrupted" in err

    def other(argv, name):
        raise RuntimeError("a bug") from ValueError()

    monkeypatch.setattr(cli, "_run", other)
    with pytest.raises(RuntimeError, match="a bug"):
        cli.main(["params"])
