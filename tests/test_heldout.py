"""`wnchl train --test-every`: held-out tests while a run trains, the same numbers as the
learning study's mark-by-mark runs, exact across Ctrl-C and resume, clear config errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_es_toytask import register_toy

import wnchl
import wnchl.heldout as heldout
from wnchl.cli import main
from wnchl.errors import ConfigError
from wnchl.experiments.marks import advance
from wnchl.heldout import BEST_TESTED, HeldOut, next_mark, read_scores
from wnchl.train import make_config, resume, train

register_toy()
TIMING = ("wall_time", "test_time")


def _values(**kw) -> dict:
    base = dict(
        task="toy-target",
        model="nchl",
        es="es1",
        pop=6,
        elite_reeval=True,
        max_steps=12,
        plugins=["test_es_toytask"],
    )
    return {**base, **kw}


def _tested(out: Path, **kw) -> object:
    return make_config(
        _values(**{"max_evals": 40, "test_every": 12, "test_episodes": 3, **kw}, out=str(out))
    )


def _records(run: Path) -> dict[int, dict]:
    return {m: {k: v for k, v in r.items() if k not in TIMING} for m, r in read_scores(run).items()}


def test_marks_are_the_multiples_and_the_budget() -> None:
    assert (next_mark(12, 40, 37), next_mark(1000, 8, 1), next_mark(10, 30, 31)) == (40, 8, None)
    for every, budget in [(3, 10), (5, 5), (7, 50), (1, 4), (12, 40)]:  # the naive set
        naive = sorted({*range(every, budget + 1, every), budget})
        for lo in range(budget + 2):
            want = [m for m in naive if m >= lo]
            assert next_mark(every, budget, lo) == (want[0] if want else None)
    # A run finds its marks one at a time: a huge budget costs nothing up front.
    assert next_mark(40, 10**15, 10**14 + 1) == 10**14 + 40


@pytest.mark.parametrize("es", ["es1", "es2"])
def test_tests_while_training_equal_the_studys_mark_by_mark_run(tmp_path: Path, es: str) -> None:
    kw = {} if es == "es1" else dict(es="es2", elite_reeval=None)
    res = train(_tested(tmp_path / "loop", **kw), progress="off")
    assert not res.interrupted
    # The study trains to each mark in its own call, then scores the checkpoint's solution.
    advance(
        tmp_path / "study",
        _values(**kw),
        [12, 24, 36, 40],
        test=HeldOut(3, 12),
        say=lambda s: None,
    )
    loop, study = _records(tmp_path / "loop"), _records(tmp_path / "study")
    assert sorted(loop) == [12, 24, 36, 40] and loop == study
    assert {r["solution"] for r in loop.values()} == {"elite" if es == "es1" else "mean"}
    assert all(r["evaluations"] <= m for m, r in loop.items())
    a = wnchl.load_policy(tmp_path / "loop" / BEST_TESTED)
    b = wnchl.load_policy(tmp_path / "study" / BEST_TESTED)
    assert np.array_equal(a.rules, b.rules) and a.meta == b.meta
    best = max(loop, key=lambda m: (loop[m]["mean"], -m))
    assert a.meta["mark"] == best and a.meta["test_mean"] == loop[best]["mean"]


def test_a_run_stopped_in_training_or_in_a_test_resumes_to_the_same_scores(
    tmp_path: Path, monkeypatch
) -> None:
    train(_tested(tmp_path / "full"), progress="off")

    def stop(rec: dict) -> None:
        if rec["gen"] == 3:
            raise KeyboardInterrupt

    part = train(_tested(tmp_path / "part"), progress="off", callback=stop)
    assert part.interrupted and sorted(read_scores(tmp_path / "part")) == [12]
    # Stopped again, this time inside the test of the next mark.
    real = heldout.score_mark
    calls = []

    def stop_in_test(*args, **kwargs):
        calls.append(kwargs["mark"])
        if len(calls) == 1:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(heldout, "score_mark", stop_in_test)
    assert resume(tmp_path / "part", progress="off").interrupted
    assert sorted(read_scores(tmp_path / "part")) == [12]
    assert not resume(tmp_path / "part", progress="off").interrupted
    assert calls == [24, 24, 36, 40]
    assert _records(tmp_path / "part") == _records(tmp_path / "full")


def test_tests_added_on_resume_score_the_marks_still_ahead(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    train(make_config(_values(out=str(run), max_evals=20)), progress="off")
    assert not (run / heldout.SCORES).exists()
    resume(run, overrides=dict(max_evals=40, test_every=12, test_episodes=3), progress="lines")
    assert sorted(read_scores(run)) == [24, 36, 40]
    captured = capsys.readouterr()
    assert "1 test mark(s) below 18 evaluations" in captured.err
    assert captured.out.count("held-out episodes (elite") == 3


@pytest.mark.parametrize(
    "extra,message",
    [
        (dict(max_evals=None), "test_every counts evaluations"),
        (dict(test_every=-1), r"test_every must be >= 0 \(0: no tests\)"),
        (dict(test_every=5), r"test_every 5 is less than one generation \(6 evaluations\)"),
        (dict(test_episodes=0), "test_episodes must be in"),
    ],
)
def test_bad_test_settings_are_refused_before_the_run_starts(
    tmp_path: Path, extra: dict, message: str
) -> None:
    cfg = _values(out=str(tmp_path / "run"), max_evals=40, test_every=12)
    with pytest.raises(ConfigError, match=message):
        train(make_config({**cfg, **extra}), progress="off")
    assert not (tmp_path / "run").exists()


def test_the_command_names_the_best_tested_solution(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    args = ["train", "--task", "toy-target", "--plugin", "test_es_toytask", "--pop", "6"]
    args += ["--max-evals", "24", "--max-steps", "12", "--test-every", "12"]
    args += ["--test-episodes", "3", "--out", str(run), "--progress", "off"]
    assert main(args) == 0
    out = capsys.readouterr().out
    meta = wnchl.load_policy(run / BEST_TESTED).meta
    assert f"best-tested solution (elite at {meta['mark']} evaluations" in out
    assert f"over 3 held-out episodes, which picked it): {run / BEST_TESTED}" in out
    # --test-every 0 switches a recipe's tests off; a --gens limit stops before the marks.
    assert main([*args[:-4], "--out", str(tmp_path / "b"), "--test-every", "0"]) == 0
    assert not (tmp_path / "b" / heldout.SCORES).exists()
    assert main([*args[:-4], "--out", str(tmp_path / "c"), "--gens", "3"]) == 0
    assert sorted(read_scores(tmp_path / "c")) == [12]
    capsys.readouterr()
    assert main([*args[:7], "--test-every", "12", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "give the budget as --max-evals" in err


def test_plot_draws_the_test_curve_of_tested_runs(tmp_path: Path, capsys) -> None:
    pytest.importorskip("matplotlib")
    from wnchl.commands.plot import group_runs

    runs = []
    for seed in (0, 1):
        runs.append(str(tmp_path / f"s{seed}"))
        train(_tested(tmp_path / f"s{seed}", seed=seed), progress="off")
    g = group_runs(runs, "test", "evaluations")
    (curve,) = g.values()
    means = [[r["mean"] for _, r in sorted(read_scores(Path(run)).items())] for run in runs]
    assert list(curve["x"]) == [12, 24, 36, 40] and int(curve["n"]) == 2
    assert np.allclose(curve["mean"], np.mean(means, axis=0))
    assert np.allclose(curve["std"], np.std(means, axis=0))
    png = tmp_path / "t.png"
    assert main(["plot", *runs, "--metric", "test", "--x", "evaluations", "--out", str(png)]) == 0
    assert png.stat().st_size > 1000
    untested = tmp_path / "plain"
    train(make_config(_values(out=str(untested), max_evals=12)), progress="off")
    capsys.readouterr()
    assert main(["plot", str(untested), "--metric", "test", "--out", str(png)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no held-out test scores" in err and "--test-every" in err


def test_a_gens_stop_on_a_mark_tests_it_and_the_episodes_stay_the_runs(tmp_path: Path) -> None:
    train(_tested(tmp_path / "budget", max_evals=24), progress="off")
    # Four generations of six are exactly the budget: the last mark is reached and tested.
    train(_tested(tmp_path / "gens", max_evals=24, gens=4), progress="off")
    assert sorted(read_scores(tmp_path / "gens")) == [12, 24]
    assert _records(tmp_path / "gens") == _records(tmp_path / "budget")
    with pytest.raises(ConfigError, match=r"tested on 3 episodes; resume with --test-episodes 3"):
        resume(tmp_path / "gens", overrides=dict(gens=6, test_episodes=5), progress="off")
    assert sorted(read_scores(tmp_path / "gens")) == [12, 24]  # nothing was run


def test_zoo_add_takes_a_tested_run_and_refuses_a_best_mark_without_its_record(
    tmp_path: Path, capsys
) -> None:
    import json

    run = tmp_path / "random"
    train(_tested(run, es="random", elite_reeval=None), progress="off")
    assert not (run / "recommended.policy").exists()  # random search recommends nothing
    zoo = ["zoo", "add", "toy-random", str(run), "--dir", str(tmp_path / "zoo")]
    assert main([*zoo, "--fresh", "0"]) == 0
    (entry,) = json.loads((tmp_path / "zoo" / "index.json").read_text())
    best = wnchl.load_policy(run / BEST_TESTED).meta
    assert (entry["test_mean"], entry["evaluations"]) == (best["test_mean"], best["evaluations"])
    # A kill between best_tested.policy and the scores file, then the record lost.
    scores = read_scores(run)
    del scores[best["mark"]]
    heldout.write_scores(run, scores)
    capsys.readouterr()
    assert main([*zoo, "--fresh", "0", "--replace"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"its mark ({best['mark']}) has no record" in err
