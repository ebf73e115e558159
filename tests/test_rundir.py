"""The run directory: one process at a time, a kill at any write leaves a restartable or
resumable directory, the log never loses a checkpointed generation, nothing foreign is
overwritten."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np
import pytest
from test_es_toytask import register_toy

import wnchl
from wnchl import rundir
from wnchl.checkpoint import read_checkpoint
from wnchl.cli import main
from wnchl.errors import ConfigError, RunDirError
from wnchl.rundir import CRASH_ENV, CRASH_EXIT, RunDir, status
from wnchl.train import make_config, read_log, resume, train

register_toy()
TESTS = str(Path(__file__).parent)
ENV = {**os.environ, "PYTHONPATH": TESTS + os.pathsep + os.environ.get("PYTHONPATH", "")}
CLI = "import sys; from wnchl.cli import main; sys.exit(main(sys.argv[1:]))"


def _cfg(out: Path, **kw):
    base = dict(
        task="toy-target",
        model="nchl",
        es="es1",
        pop=6,
        gens=4,
        checkpoint_every=2,
        out=str(out),
        plugins=["test_es_toytask"],
    )
    return make_config({**base, **kw})


def _strip(log: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("gen_time", "wall_time")} for r in log]


def _in_child(fn, crash_at: int | None) -> int:
    """Run ``fn`` in a forked child (killed by the crash hook at write ``crash_at``)."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 1
        try:
            if crash_at is not None:
                os.environ[CRASH_ENV] = str(crash_at)
            rundir._writes = 0
            fn()
            code = 0
        except BaseException:
            traceback.print_exc()
        finally:
            os._exit(code)
    _, st = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(st)


def _recover(run: Path, cfg) -> None:
    """What a user does after a crash: resume what can be resumed, else start again."""
    st = status(run)
    if st in (rundir.RUN, rundir.UNSTARTED):
        resume(run, progress="off")
    else:
        assert st in (rundir.MISSING, rundir.EMPTY), st
        train(cfg, progress="off")


def _assert_same_run(run: Path, ref: Path) -> None:
    assert _strip(read_log(run)) == _strip(read_log(ref))
    assert read_checkpoint(run).state.generation == read_checkpoint(ref).state.generation
    a = wnchl.load_policy(run / "best.policy")
    b = wnchl.load_policy(ref / "best.policy")
    assert np.array_equal(a.rules, b.rules) and a.meta == b.meta
    assert json.loads((run / "config.json").read_text()) == {
        **json.loads((ref / "config.json").read_text()),
        "out": str(run),
    }
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp")]


def test_a_kill_at_every_write_leaves_a_restartable_or_resumable_directory(tmp_path: Path):
    ref = tmp_path / "ref"
    train(_cfg(ref), progress="off")
    points = 0
    for k in range(1, 100):
        run = tmp_path / f"k{k}"
        code = _in_child(lambda run=run: train(_cfg(run), progress="off"), crash_at=k)
        if code == 0:  # fewer than k writes: every crash point was visited
            break
        assert code == CRASH_EXIT
        points += 1
        _recover(run, _cfg(run))
        _assert_same_run(run, ref)
    # config x2, checkpoint 0, log, 4 log lines, checkpoints 2 and 4, best.policy >= once
    assert points >= 11


def test_a_kill_at_every_write_of_a_resume_leaves_it_resumable(tmp_path: Path):
    ref = tmp_path / "ref"
    train(_cfg(ref, gens=5), progress="off")
    # Killed just before checkpoint 2: the log holds generations 0-1 past checkpoint 0,
    # best.policy is ahead of it.
    for k in range(1, 20):
        base = tmp_path / f"base{k}"
        assert _in_child(lambda b=base: train(_cfg(b, gens=5), progress="off"), k) == CRASH_EXIT
        if (base / "log.jsonl").exists() and len(read_log(base)) == 2:
            break
    assert read_checkpoint(base).state.generation == 0 and (base / "best.policy").exists()
    points = 0
    for k in range(1, 100):
        run = tmp_path / f"r{k}"
        subprocess.run(["cp", "-a", str(base), str(run)], check=True)
        code = _in_child(lambda run=run: resume(run, progress="off"), crash_at=k)
        if code == 0:
            break
        assert code == CRASH_EXIT
        points += 1
        resume(run, progress="off")
        _assert_same_run(run, ref)
    assert points >= 8  # drop best, cut the log, 5 lines, checkpoints 2, 4, 5, best


def test_resume_drops_a_torn_last_line_but_stops_at_a_bad_line_in_the_middle(tmp_path: Path):
    ref, run = tmp_path / "ref", tmp_path / "run"
    train(_cfg(ref, gens=6, checkpoint_every=1), progress="off")
    train(_cfg(run, gens=3, checkpoint_every=1), progress="off")
    with open(run / "log.jsonl", "a") as fh:
        fh.write('{"gen": 3, "best": -0.')  # a kill in the middle of a write
    assert [r["gen"] for r in read_log(run)] == [0, 1, 2]
    resume(run, overrides={"gens": 6}, progress="off")
    assert _strip(read_log(run)) == _strip(read_log(ref))

    # One bad byte in generation 4's line: an error naming line 5, and nothing changed.
    log = run / "log.jsonl"
    lines = log.read_bytes().split(b"\n")
    lines[4] = lines[4].replace(b'"best"', b'"be\xffst"', 1)
    log.write_bytes(b"\n".join(lines))
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    with pytest.raises(RunDirError, match=r"log\.jsonl, line 5: not a log record"):
        resume(run, overrides={"gens": 8}, progress="off")
    with pytest.raises(RunDirError, match="line 5"):
        read_log(run)
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before


def test_a_log_that_lost_checkpointed_generations_is_an_error(tmp_path: Path):
    run = tmp_path / "run"
    train(_cfg(run, gens=3, checkpoint_every=1), progress="off")
    log = run / "log.jsonl"
    log.write_text("".join(line + "\n" for line in log.read_text().splitlines()[:2]))
    with pytest.raises(RunDirError, match="ends at generation 1 but the checkpoint is at 3: the"):
        resume(run, overrides={"gens": 4}, progress="off")


def test_a_log_replaced_under_a_running_run_stops_it_before_a_gap(tmp_path: Path):
    # `git stash` (or a sync tool) rewrites log.jsonl as a new file while the run holds
    # the old one open: the run stops before its next checkpoint and resumes with no gap.
    run, full = tmp_path / "run", tmp_path / "full"
    at = [1]  # the generation after whose record the log is replaced

    def replace_log(rec: dict) -> None:
        if rec["gen"] == at[0]:
            log = run / "log.jsonl"
            text = log.read_bytes()
            log.unlink()
            log.write_bytes(text)

    def strip(d: Path) -> list[dict]:
        return [{k: v for k, v in r.items() if "time" not in k} for r in read_log(d)]

    train(_cfg(full, gens=5, checkpoint_every=1), progress="off")
    with pytest.raises(RunDirError, match="log.jsonl was replaced or removed .* while the run"):
        train(_cfg(run, gens=5, checkpoint_every=1), progress="off", callback=replace_log)
    assert len(read_log(run)) == 2  # generations 0 and 1; the checkpoint is at 2
    resume(run, progress="off")
    assert strip(run) == strip(full)
    # Replaced after the last record: the final checkpoint is refused too, so the one on
    # disk (generation 0) and the log still agree.
    shutil.rmtree(run)
    at[0] = 4
    with pytest.raises(RunDirError, match="replaced or removed"):
        train(_cfg(run, gens=5, checkpoint_every=10), progress="off", callback=replace_log)
    resume(run, progress="off")
    assert strip(run) == strip(full)


def test_the_log_is_on_disk_before_each_checkpoint(tmp_path: Path, monkeypatch):
    run = tmp_path / "run"
    events: list[tuple[str, int]] = []
    real_fsync, real_write = os.fsync, rundir.atomic_write

    def log_size() -> int:
        return (run / "log.jsonl").stat().st_size if (run / "log.jsonl").exists() else 0

    def fsync(fd: int) -> None:
        if os.path.basename(os.readlink(f"/proc/self/fd/{fd}")) == "log.jsonl":
            events.append(("fsync log", os.fstat(fd).st_size))
        real_fsync(fd)

    def write(path, data):
        if Path(path).name == "checkpoint.npz":
            events.append(("checkpoint", log_size()))
        return real_write(path, data)

    monkeypatch.setattr(rundir.os, "fsync", fsync)
    monkeypatch.setattr(rundir, "atomic_write", write)
    train(_cfg(run, gens=4, checkpoint_every=2), progress="off")
    lines = (run / "log.jsonl").read_bytes().split(b"\n")
    two = sum(len(line) + 1 for line in lines[:2])
    full = log_size()
    # checkpoint 0 (no log yet), then at generations 2 and 4, each after the log's fsync.
    assert events == [
        ("checkpoint", 0),
        ("fsync log", two),
        ("checkpoint", two),
        ("fsync log", full),
        ("checkpoint", full),
    ]


def test_train_out_refuses_a_foreign_directory_and_an_empty_name(tmp_path: Path, capsys):
    d = tmp_path / "mine"
    d.mkdir()
    (d / "best.policy").write_bytes(b"precious")
    (d / "config.toml").write_text("task = 'mine'\n")
    args = ["train", "--task", "toy-target", "--plugin", "test_es_toytask", "--gens", "1"]
    assert main([*args, "--out", str(d), "--progress", "off"]) == 2
    err = capsys.readouterr().err
    assert "is not empty and holds no run (best.policy, config.toml)" in err
    assert err.count("\n") == 1
    assert (d / "best.policy").read_bytes() == b"precious" and sorted(os.listdir(d)) == [
        "best.policy",
        "config.toml",
    ]
    assert main([*args, "--out", "", "--progress", "off"]) == 2
    assert "out must name a directory" in capsys.readouterr().err
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(RunDirError, match="not a directory"):
        train(_cfg(f), progress="off")


def test_a_run_stopped_before_its_first_checkpoint_can_be_started_or_resumed(tmp_path: Path):
    ref = tmp_path / "ref"
    train(_cfg(ref), progress="off")
    for how in ("train", "resume"):
        run = tmp_path / how
        # Killed after config.json, before config.toml: only the lock and one config.
        assert _in_child(lambda run=run: train(_cfg(run), progress="off"), 2) == CRASH_EXIT
        assert sorted(os.listdir(run)) == ["config.json", "run.lock"]
        assert status(run) == rundir.UNSTARTED
        if how == "train":
            train(_cfg(run), progress="off")
        else:
            resume(run, progress="off")
        _assert_same_run(run, ref)


def test_resume_with_fewer_gens_is_refused_and_changes_nothing(tmp_path: Path, capsys):
    run = tmp_path / "run"
    train(_cfg(run, gens=3), progress="off")
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    assert main(["train", "--resume", str(run), "--gens", "1", "--progress", "off"]) == 2
    err = capsys.readouterr().err
    assert "has completed 3 generations; --gens 1 would undo them" in err
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before
    # The same number is a no-op that rewrites nothing.
    assert main(["train", "--resume", str(run), "--gens", "3", "--progress", "off"]) == 0
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.name != "run.lock"} == {
        k: v for k, v in before.items() if k != "run.lock"
    }
    with pytest.raises(ConfigError, match="would undo"):
        resume(run, overrides={"gens": 2})


def _hold_lock(path: Path, mode: str) -> subprocess.Popen:
    code = (
        "import sys, time; from wnchl.rundir import RunDir; "
        f"r = RunDir.{mode}(sys.argv[1]); print('locked', flush=True); time.sleep(60)"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE, text=True, env=ENV
    )
    assert proc.stdout.readline().strip() == "locked"
    return proc


def test_a_locked_run_is_refused_naming_the_holder(tmp_path: Path, capsys):
    run = tmp_path / "run"
    train(_cfg(run, gens=2), progress="off")
    holder = _hold_lock(run, "open")
    try:
        before = {p.name: p.read_bytes() for p in run.iterdir()}
        assert main(["train", "--resume", str(run), "--gens", "4", "--progress", "off"]) == 2
        err = capsys.readouterr().err
        assert f"in use by another wnchl process (PID {holder.pid})" in err
        assert err.count("\n") == 1
        assert {p.name: p.read_bytes() for p in run.iterdir()} == before
    finally:
        holder.kill()
        holder.wait()
    fresh = tmp_path / "fresh"
    holder = _hold_lock(fresh, "create")
    try:
        with pytest.raises(RunDirError, match=f"PID {holder.pid}"):
            train(_cfg(fresh), progress="off")
    finally:
        holder.kill()
        holder.wait()
    # The kill released both locks.
    resume(run, overrides={"gens": 3}, progress="off")
    train(_cfg(fresh), progress="off")
    assert len(read_log(run)) == 3 and len(read_log(fresh)) == 4


def test_two_trainings_started_together_give_one_run(tmp_path: Path):
    ref, run = tmp_path / "ref", tmp_path / "run"
    flags = ["--task", "toy-target", "--task-arg", "steps=100", "--plugin", "test_es_toytask"]
    flags += ["--pop", "8", "--gens", "6", "--progress", "off"]
    assert main(["train", *flags, "--out", str(ref)]) == 0
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", CLI, "train", *flags, "--out", str(run)],
            env=ENV,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    results = sorted((p.wait(), p.stderr.read()) for p in procs)
    assert [rc for rc, _ in results] == [0, 2]
    refusal = results[1][1]
    assert refusal.count("\n") == 1
    assert "in use by another wnchl process (PID" in refusal or "already holds a run" in refusal
    assert _strip(read_log(run)) == _strip(read_log(ref))


def test_forked_workers_do_not_keep_the_lock(tmp_path: Path):
    run = RunDir.create(tmp_path / "run")
    r, w = os.pipe()
    try:
        pid = os.fork()
        if pid == 0:  # pragma: no cover - a worker that outlives the parent's lock
            os.write(w, b"up")  # the at-fork hook has run by now
            time.sleep(5)
            os._exit(0)
        assert os.read(r, 2) == b"up"
        run.close()
        try:
            RunDir.create(tmp_path / "run").close()  # not refused: the child holds nothing
        finally:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
    finally:
        run.close()
        os.close(r)
        os.close(w)


def test_resume_refuses_what_holds_no_run(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(RunDirError, match="holds no run to resume .*; start one with"):
        resume(tmp_path / "empty")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    with pytest.raises(RunDirError, match="not a run directory"):
        resume(tmp_path / "foreign")
    with pytest.raises(RunDirError, match="no such run directory"):
        resume(tmp_path / "missing")
    # Nothing was created in any of them (no lock file left in someone's directory).
    assert os.listdir(tmp_path / "empty") == [] and os.listdir(tmp_path / "foreign") == [
        "notes.txt"
    ]
