"""The run loop: run directory contents, learning on the toy task, resume == uninterrupted,
Ctrl-C, config errors, and the train / eval / plot commands."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from test_es_toytask import register_toy

import wnchl
from wnchl.checkpoint import read_checkpoint
from wnchl.cli import main
from wnchl.errors import ConfigError, WnchlError
from wnchl.es import STRATEGIES
from wnchl.train import (
    load_config_file,
    make_config,
    read_log,
    resume,
    to_toml,
    train,
)

register_toy()
TESTS = str(Path(__file__).parent)


def _cfg(out: Path, **kw) -> object:
    base = dict(
        task="toy-target",
        model="nchl",
        es="es1",
        pop=12,
        gens=6,
        out=str(out),
        plugins=["test_es_toytask"],
    )
    return make_config({**base, **kw})


def _strip(log: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("gen_time", "wall_time")} for r in log]


def test_run_dir_holds_config_log_best_policy_and_checkpoint(tmp_path: Path) -> None:
    res = train(_cfg(tmp_path / "run", gens=4), progress="off")
    run = tmp_path / "run"
    assert res.generations == 4 and not res.interrupted
    cfg_toml = tomllib.loads((run / "config.toml").read_text())
    cfg_json = json.loads((run / "config.json").read_text())
    assert cfg_toml == {k: v for k, v in cfg_json.items() if v is not None}
    assert cfg_json["pop"] == 12 and cfg_json["sigma"] == 0.35 and cfg_json["parents"] == 3
    log = read_log(run)
    assert [r["gen"] for r in log] == [0, 1, 2, 3]
    for key in ("best", "mean", "std", "min", "sigma", "evaluations", "env_steps", "wall_time"):
        assert key in log[0]
    assert [r["evaluations"] for r in log] == [12, 23, 34, 45]  # elite not re-evaluated
    assert log[-1]["env_steps"] == 45 * 8
    best = max(r["best"] for r in log)
    assert res.best_fitness == best == log[-1]["best_so_far"]
    pol = wnchl.load_policy(run / "best.policy")
    assert pol.model == "nchl" and pol.task == "toy-target" and pol.meta["fitness"] == best
    assert read_checkpoint(run).state.generation == 4
    # The resolved config is itself a valid config for a new run.
    assert make_config({**load_config_file(run / "config.toml"), "out": str(tmp_path / "b")})


def test_training_raises_the_best_fitness(tmp_path: Path) -> None:
    # Learning itself is tested per strategy in test_es.py; this checks the loop's plumbing.
    train(_cfg(tmp_path / "r", gens=12, pop=16), progress="off")
    log = read_log(tmp_path / "r")
    assert log[-1]["best_so_far"] > log[0]["best"] + 0.3
    assert all(
        b >= a
        for a, b in zip(
            [r["best_so_far"] for r in log], [r["best_so_far"] for r in log[1:]], strict=False
        )
    )


@pytest.mark.parametrize("es", [*STRATEGIES, "es1-reeval"])
def test_interrupted_and_resumed_equals_uninterrupted(tmp_path: Path, es: str) -> None:
    kw = dict(es=es, pop=10, gens=6)
    if es == "es1-reeval":
        kw.update(es="es1", elite_reeval=True)
    train(_cfg(tmp_path / "full", **kw), progress="off")

    def stop(rec: dict) -> None:
        if rec["gen"] == 2:
            raise KeyboardInterrupt

    part = train(_cfg(tmp_path / "part", **kw), progress="off", callback=stop)
    assert part.interrupted and part.generations == 3
    assert len(read_log(tmp_path / "part")) == 3
    done = resume(tmp_path / "part", progress="off")
    assert done.generations == 6 and not done.interrupted
    assert _strip(read_log(tmp_path / "part")) == _strip(read_log(tmp_path / "full"))
    a = wnchl.load_policy(tmp_path / "full" / "best.policy")
    b = wnchl.load_policy(tmp_path / "part" / "best.policy")
    assert np.array_equal(a.rules, b.rules)
    # The strategy's own pick is written beside the best sample, and it is the
    # checkpoint's: ES1's elite, the others' distribution mean (random search: none).
    ck = read_checkpoint(tmp_path / "part")
    field = {"es1": "elite", "es1-reeval": "elite", "es2": "theta", "openai-es": "theta"}
    field |= {"pgpe": "center", "cmaes": "mean", "sep-cmaes": "mean"}
    rec = tmp_path / "part" / "recommended.policy"
    if es == "random":
        assert not rec.exists()
        return
    got = wnchl.load_policy(rec)
    assert got.meta["generation"] == 6 and got.meta["evaluations"] == ck.book["evaluations"]
    assert np.array_equal(got.genome(), getattr(ck.state, field[es]))
    full = wnchl.load_policy(tmp_path / "full" / "recommended.policy")
    assert np.array_equal(full.rules, got.rules) and full.meta == got.meta


@pytest.mark.parametrize("es,pop,episodes", [("es1", 8, 1), ("es2", 6, 2), ("pgpe", 4, 3)])
def test_max_evals_is_a_budget_in_episodes(
    tmp_path: Path, es: str, pop: int, episodes: int
) -> None:
    budget = 50
    res = train(
        _cfg(tmp_path / "r", es=es, pop=pop, gens=None, max_evals=budget, episodes=episodes),
        progress="off",
    )
    log = read_log(tmp_path / "r")
    evals = [r["evaluations"] for r in log]
    # Every genome costs `episodes` evaluations (ES1 re-asks m - 1 after generation 0).
    sizes = [pop] + [pop - 1 if es == "es1" else pop] * (len(log) - 1)
    assert evals == list(np.cumsum(sizes) * episodes)
    next_size = (pop - 1 if es == "es1" else pop) * episodes
    assert evals[-1] <= budget < evals[-1] + next_size  # stopped before exceeding it
    assert res.generations == len(log) == read_checkpoint(tmp_path / "r").state.generation
    assert log[-1]["env_steps"] == evals[-1] * 8  # toy episodes are 8 steps
    assert all(b["wall_time"] >= a["wall_time"] for a, b in zip(log, log[1:], strict=False))
    cfg = json.loads((tmp_path / "r" / "config.json").read_text())
    assert cfg["max_evals"] == budget and cfg["gens"] is None


def test_a_budget_below_one_generation_is_refused_before_the_run_exists(
    tmp_path: Path,
) -> None:
    # pop 6 x 2 episodes = 12 evaluations: 11 would stop before generation 0, with nothing
    # trained and no best.policy, yet "done".
    with pytest.raises(ConfigError, match=r"max_evals 11 is less than one generation.*= 12"):
        train(_cfg(tmp_path / "r", pop=6, gens=None, max_evals=11, episodes=2), progress="off")
    assert not (tmp_path / "r").exists()
    train(_cfg(tmp_path / "r", pop=6, gens=None, max_evals=12, episodes=2), progress="off")
    assert len(read_log(tmp_path / "r")) == 1


def test_a_budget_extended_on_resume_equals_the_larger_budget(tmp_path: Path) -> None:
    train(_cfg(tmp_path / "full", es="pgpe", pop=6, gens=None, max_evals=60), progress="off")
    train(_cfg(tmp_path / "part", es="pgpe", pop=6, gens=None, max_evals=25), progress="off")
    assert read_log(tmp_path / "part")[-1]["evaluations"] == 24
    resume(tmp_path / "part", overrides={"max_evals": 60}, progress="off")
    assert _strip(read_log(tmp_path / "part")) == _strip(read_log(tmp_path / "full"))
    # Both limits: whichever comes first.
    train(_cfg(tmp_path / "both", es="pgpe", pop=6, gens=3, max_evals=60), progress="off")
    assert len(read_log(tmp_path / "both")) == 3


def test_new_strategies_take_their_flags_and_record_resolved_defaults(tmp_path: Path) -> None:
    run = tmp_path / "pgpe"
    flags = ["--task", "toy-target", "--plugin", "test_es_toytask", "--progress", "off"]
    assert main(["train", *flags, "--es", "pgpe", "--pop", "6", "--gens", "2",
                 "--max-speed", "0.2", "--out", str(run)]) == 0  # fmt: skip
    cfg = json.loads((run / "config.json").read_text())
    dim = wnchl.genome_size("nchl", (3, 4, 2), False)
    assert cfg["max_speed"] == 0.2 and cfg["lr"] == 0.1 and cfg["momentum"] == 0.9
    assert np.isclose(cfg["sigma"], 15 * 0.2 / np.sqrt(dim)) and cfg["init_std"] == 1.0
    run = tmp_path / "oes"
    assert main(["train", *flags, "--es", "openai-es", "--pop", "4", "--gens", "1",
                 "--weight-decay", "0", "--beta2", "0.99", "--out", str(run)]) == 0  # fmt: skip
    cfg = json.loads((run / "config.json").read_text())
    assert (cfg["weight_decay"], cfg["beta1"], cfg["beta2"], cfg["lr"]) == (0.0, 0.9, 0.99, 0.01)
    run = tmp_path / "es1"
    assert main(["train", *flags, "--pop", "4", "--gens", "2", "--elite-reeval",
                 "--out", str(run)]) == 0  # fmt: skip
    assert json.loads((run / "config.json").read_text())["elite_reeval"] is True
    assert [r["evaluations"] for r in read_log(run)] == [4, 8]  # the elite is evaluated again
    run = tmp_path / "es1-mean"
    assert main(["train", *flags, "--pop", "4", "--gens", "2", "--recommend", "mean",
                 "--out", str(run)]) == 0  # fmt: skip
    ck = read_checkpoint(run)
    got = wnchl.load_policy(run / "recommended.policy")
    assert got.meta["solution"] == "mean" and np.array_equal(got.genome(), ck.state.mean)
    # Its search is the elite's: the same log as the default run's, bit for bit.
    assert main(["train", *flags, "--pop", "4", "--gens", "2", "--out", str(tmp_path / "e")]) == 0
    assert _strip(read_log(run)) == _strip(read_log(tmp_path / "e"))
    assert json.loads((tmp_path / "e" / "config.json").read_text())["recommend"] == "elite"
    with pytest.raises(ConfigError, match="strategy es2 does not take max_speed"):
        train(_cfg(tmp_path / "bad", es="es2", max_speed=0.1), progress="off")


def test_a_warm_start_begins_at_the_policy_and_resumes_without_its_file(tmp_path: Path) -> None:
    train(_cfg(tmp_path / "a", gens=6), progress="off")
    start = tmp_path / "start.policy"
    start.write_bytes((tmp_path / "a" / "best.policy").read_bytes())
    x0 = wnchl.load_policy(start).genome()
    # σ tiny: every genome of the first generation is the start, to rounding.
    kw = dict(gens=1, sigma=1e-9, init_policy=str(start))
    train(_cfg(tmp_path / "b", **kw), progress="off")
    got = wnchl.load_policy(tmp_path / "b" / "best.policy").genome()
    assert np.abs(got - x0).max() < 1e-7
    train(_cfg(tmp_path / "cold", gens=1, sigma=1e-9), progress="off")  # without: U(-1, 1)
    assert np.abs(wnchl.load_policy(tmp_path / "cold" / "best.policy").genome() - x0).max() > 0.1
    # NcHL -> WNcHL (the same rule table), on the CLI; a run directory names its best.policy.
    flags = ["--task", "toy-target", "--plugin", "test_es_toytask", "--progress", "off"]
    assert main(["train", *flags, "--model", "wnchl", "--mw", "2", "--pop", "4", "--gens", "1",
                 "--sigma", "1e-9", "--init-policy", str(tmp_path / "a"),
                 "--out", str(tmp_path / "w")]) == 0  # fmt: skip
    assert np.abs(wnchl.load_policy(tmp_path / "w" / "best.policy").genome() - x0).max() < 1e-7

    # The start lives in the checkpoint: a resume never reads the file again.
    kw = dict(gens=5, init_policy=str(start))
    train(_cfg(tmp_path / "full", **kw), progress="off")

    def stop(rec: dict) -> None:
        if rec["gen"] == 1:
            raise KeyboardInterrupt

    train(_cfg(tmp_path / "part", **kw), progress="off", callback=stop)
    # The run keeps its copy of the start beside its config.
    kept = wnchl.load_policy(tmp_path / "part" / "start.policy")
    assert np.array_equal(kept.rules, wnchl.load_policy(start).rules)
    start.unlink()
    resume(tmp_path / "part", progress="off")
    assert _strip(read_log(tmp_path / "part")) == _strip(read_log(tmp_path / "full"))
    # Stopped before its first checkpoint, a run starts again from its own copy.
    train(_cfg(tmp_path / "again", gens=5, init_policy=str(tmp_path / "a")), progress="off")
    (tmp_path / "again" / "checkpoint.npz").unlink()
    (tmp_path / "again" / "log.jsonl").unlink()
    (tmp_path / "again" / "best.policy").unlink()
    (tmp_path / "again" / "recommended.policy").unlink()
    (tmp_path / "a" / "best.policy").rename(tmp_path / "a-best.policy")
    resume(tmp_path / "again", progress="off")
    assert _strip(read_log(tmp_path / "again")) == _strip(read_log(tmp_path / "full"))
    with pytest.raises(WnchlError, match="no such policy file"):
        train(_cfg(tmp_path / "gone", **kw), progress="off")
    assert not (tmp_path / "gone").exists()  # a bad start writes no run directory


@pytest.mark.parametrize(
    "kw,message",
    [
        (dict(model="hl"), "a nchl policy cannot start a hl run"),
        (dict(es="random"), "random has no start point"),
        (dict(task="toy-target-eta"), "its η is evolved, this run's is fixed at"),
    ],
)
def test_a_warm_start_that_cannot_apply_is_a_config_error(
    tmp_path: Path, kw: dict, message: str
) -> None:
    train(_cfg(tmp_path / "a", gens=1), progress="off")
    with pytest.raises(ConfigError, match=message):
        train(_cfg(tmp_path / "b", init_policy=str(tmp_path / "a"), **kw), progress="off")
    assert not (tmp_path / "b").exists()


def test_resume_can_extend_a_finished_run(tmp_path: Path) -> None:
    train(_cfg(tmp_path / "full", gens=5), progress="off")
    train(_cfg(tmp_path / "short", gens=3), progress="off")
    resume(tmp_path / "short", overrides={"gens": 5, "workers": 2}, progress="off")
    assert _strip(read_log(tmp_path / "short")) == _strip(read_log(tmp_path / "full"))
    assert json.loads((tmp_path / "short" / "config.json").read_text())["gens"] == 5


def test_resume_refuses_result_changing_overrides(tmp_path: Path) -> None:
    train(_cfg(tmp_path / "r", gens=2), progress="off")
    with pytest.raises(ConfigError, match="cannot change 'sigma' when resuming"):
        resume(tmp_path / "r", overrides={"sigma": 0.2})
    with pytest.raises(WnchlError, match="already holds a run"):
        train(_cfg(tmp_path / "r", gens=2), progress="off")
    with pytest.raises(WnchlError, match="no such run directory"):
        resume(tmp_path / "nothing")


def test_resuming_an_old_pickle_run_is_refused_in_one_line(tmp_path: Path, capsys) -> None:
    run = tmp_path / "old"
    train(_cfg(run, gens=1), progress="off")
    (run / "checkpoint.npz").rename(run / "checkpoint.pkl")  # what an older wnchl left
    assert main(["train", "--resume", str(run), "--progress", "off"]) == 2
    err = capsys.readouterr().err
    assert "pickle checkpoint of an older wnchl" in err and err.count("\n") == 1


def test_resume_drops_log_lines_written_after_the_checkpoint(tmp_path: Path) -> None:
    # A crash (not Ctrl-C: no final checkpoint) after logging generation 2, with the last
    # checkpoint at generation 2 (gens 0-1 done), and a torn line from the kill.
    train(_cfg(tmp_path / "full", gens=5), progress="off")

    def crash(rec: dict) -> None:
        if rec["gen"] == 2:
            raise RuntimeError("power cut")

    with pytest.raises(RuntimeError):
        train(_cfg(tmp_path / "r", gens=5, checkpoint_every=2), progress="off", callback=crash)
    run = tmp_path / "r"
    with open(run / "log.jsonl", "a") as fh:
        fh.write('{"gen": 3, "torn')
    assert len(read_log(run)) == 3 and read_checkpoint(run).state.generation == 2
    resume(run, progress="off")
    assert _strip(read_log(run)) == _strip(read_log(tmp_path / "full"))


@pytest.mark.slow
def test_sigkill_then_resume_equals_uninterrupted(tmp_path: Path) -> None:
    args = [
        "train",
        "--task",
        "toy-target",
        "--task-arg",
        "steps=400",
        "--model",
        "nchl",
        "--es",
        "es2",
        "--pop",
        "16",
        "--gens",
        "8",
        "--plugin",
        "test_es_toytask",
        "--progress",
        "off",
    ]
    env = {**os.environ, "PYTHONPATH": TESTS + os.pathsep + os.environ.get("PYTHONPATH", "")}
    code = "import sys; from wnchl.cli import main; sys.exit(main(sys.argv[1:]))"
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *args, "--out", str(out)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 60
    while time.time() < deadline:
        if (out / "log.jsonl").exists() and len(read_log(out)) >= 3:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_before = len(read_log(out))
    assert 3 <= n_before < 8, "the run finished before it could be killed"
    assert main(["train", "--resume", str(out), "--progress", "off"]) == 0
    assert main([*args, "--out", str(tmp_path / "full")]) == 0
    assert _strip(read_log(out)) == _strip(read_log(tmp_path / "full"))


def test_cli_train_eval_plot_end_to_end(tmp_path: Path, capsys) -> None:
    run = tmp_path / "cli"
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        to_toml(
            {
                "task": "toy-target",
                "model": "wnchl",
                "mw": 2,
                "es": "es1",
                "pop": 8,
                "gens": 3,
                "plugins": ["test_es_toytask"],
                "task_kwargs": {"steps": 5},
            }
        )
    )
    assert (
        main(["train", "--config", str(cfg), "--gens", "2", "--out", str(run), "--progress", "off"])
        == 0
    )
    out = capsys.readouterr().out
    assert "done: 2 generations" in out
    assert json.loads((run / "config.json").read_text())["gens"] == 2  # flag beats file
    assert len(read_log(run)) == 2
    assert main(["eval", str(run), "--episodes", "3", "--json", str(tmp_path / "s.json")]) == 0
    scores = json.loads((tmp_path / "s.json").read_text())
    pol = wnchl.load_policy(run / "best.policy")
    task = wnchl.make_task("toy-target", steps=5)  # the trained task options
    want = [wnchl.rollout(pol, task, seed=s) for s in scores["seeds"]]
    assert scores["scores"] == want and "wnchl (mw=2): mean" in capsys.readouterr().out
    assert main(["eval", str(run), "--episodes", "2", "--model", "wnchl", "--mw", "4"]) == 0
    import shutil

    shutil.copytree(run, tmp_path / "cli2")  # a second run for a band (one run twice: refused)
    assert main(["plot", str(run), str(tmp_path / "cli2"), "--out", str(tmp_path / "f.png")]) == 0
    assert (tmp_path / "f.png").stat().st_size > 1000


@pytest.mark.parametrize(
    "text,message",
    [
        ("task = 'toy-target'\npopsize = 4\n", "unknown key 'popsize' (did you mean 'pop'?)"),
        ("task = 'toy-target'\nepisodes = 'ten'\n", "'episodes' must be int, got 'ten'"),
        ("task = 'toy-target'\nes = 'es3'\n", "es must be one of"),
        ("task = 'toy-target'\nmodel = 'wnchl'\n", "model wnchl needs --mw"),
        ("task = 'toy-target'\nmodel = 'wnchl'\nmw = 2\nw0 = 'uniform'\n", "wnchl has no weights"),
        ("task = 'toy-target'\nsigma = true\n", "'sigma' must be float"),
        ("task = 'toy-target'\nes = 'es1'\nlr = 0.1\n", "strategy es1 does not take lr"),
        ("task = 'toy-target\n", "invalid config file"),
        ("task = 'no-such-task'\n", "unknown task 'no-such-task'"),
    ],
)
def test_bad_config_gives_a_one_line_error(tmp_path: Path, capsys, text: str, message: str) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text + "plugins = ['test_es_toytask']\n")
    assert (
        main(
            [
                "train",
                "--config",
                str(cfg),
                "--out",
                str(tmp_path / "o"),
                "--gens",
                "1",
                "--progress",
                "off",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and err.startswith("wnchl train: error:")


def test_bad_task_arg_and_eval_errors(capsys, tmp_path: Path) -> None:
    assert (
        main(["train", "--task", "toy-target", "--task-arg", "steps", "--out", str(tmp_path / "x")])
        == 2
    )
    assert "KEY=VALUE" in capsys.readouterr().err
    assert main(["eval", str(tmp_path / "none.policy"), "--task", "toy-target"]) == 2
    assert "no such policy file" in capsys.readouterr().err


def test_one_generation_on_a_real_preset(tmp_path: Path) -> None:
    names = wnchl.task_names()
    preset = next((n for n in ("vsr-worm-high", "ant-medium") if n in names), None)
    if preset is None:
        pytest.skip("no physics preset registered yet (vsr-worm-high / ant-medium)")
    model = dict(model="wnchl", mw=2)
    cfg = make_config(
        dict(
            task=preset, es="es1", pop=4, gens=1, max_steps=30, out=str(tmp_path / "real"), **model
        )
    )
    res = train(cfg, progress="off")
    assert res.generations == 1 and np.isfinite(res.best_fitness)
    assert read_log(tmp_path / "real")[0]["env_steps"] <= 4 * 30


def test_a_resumed_es1_keeps_its_sigma_schedule(tmp_path: Path) -> None:
    # σ lives in the checkpoint: a resume continues the schedule, not the config's start.
    kw = dict(sigma=0.4, sigma_decay=0.9, sigma_min=0.2)
    train(_cfg(tmp_path / "a", gens=3, **kw), progress="off")
    resume(tmp_path / "a", overrides={"gens": 8}, progress="off")
    train(_cfg(tmp_path / "b", gens=8, **kw), progress="off")
    a, b = read_log(tmp_path / "a"), read_log(tmp_path / "b")
    assert _strip(a) == _strip(b)
    assert [r["sigma"] for r in a] == pytest.approx(
        [0.4, 0.36, 0.324, 0.2916, 0.26244, 0.236196, 0.2125764, 0.2]
    )


def test_a_hand_edited_config_toml_is_noted_on_resume_and_the_checkpoint_wins(
    tmp_path: Path, capsys
) -> None:
    run = tmp_path / "r"
    train(_cfg(run, gens=2), progress="off")
    toml = run / "config.toml"
    toml.write_text(toml.read_text().replace("pop = 12", "pop = 6"))
    resume(run, overrides={"gens": 3}, progress="off")
    err = capsys.readouterr().err
    assert "config.toml was edited (pop = 6 there, 12 here)" in err, err
    assert "pop = 12" in toml.read_text()  # rewritten from the checkpoint
    toml.write_text(toml.read_text() + "garbage = [\n")
    resume(run, overrides={"gens": 4}, progress="off")
    assert "config.toml is not valid TOML" in capsys.readouterr().err
    resume(run, overrides={"gens": 5}, progress="off")  # an untouched file: nothing said
    assert capsys.readouterr().err == ""
    # A run that began before a key existed lacks it: not an edit (nor for a strategy
    # without that key).
    text = toml.read_text()
    for line in ('recommend = "elite"\n', "sigma_decay = 1.0\n", "sigma_min = 0.0\n"):
        assert line in text
        text = text.replace(line, "")
    toml.write_text(text)
    resume(run, overrides={"gens": 5}, progress="off")
    assert capsys.readouterr().err == ""
    # Present with another value, it is an edit.
    toml.write_text(toml.read_text().replace("sigma_decay = 1.0\n", "sigma_decay = 0.5\n"))
    resume(run, overrides={"gens": 5}, progress="off")
    assert "(sigma_decay = 0.5 there, 1.0 here)" in capsys.readouterr().err
    train(_cfg(tmp_path / "es2", es="es2", pop=6, gens=1), progress="off")
    assert "recommend" not in (tmp_path / "es2" / "config.toml").read_text()
    resume(tmp_path / "es2", overrides={"gens": 2}, progress="off")
    assert capsys.readouterr().err == ""
    train(_cfg(tmp_path / "full", gens=5), progress="off")
    assert _strip(read_log(run)) == _strip(read_log(tmp_path / "full"))
